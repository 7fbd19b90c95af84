/* test_connection.c — three-term connection coefficients Λ(l,m) against independent
 * references: brute-force quadrature of scaling functions sampled by the cascade algorithm
 * (with Richardson extrapolation over three dyadic grids), the published hat-function table,
 * partition of unity and symmetry, and the long filters (db20, sym20, coif5) for stability.
 *
 * The cascade reference here shares no code with precompute/tensor: φ at the integers comes
 * from a small Gaussian elimination on φ(n) = √2 Σ h_k φ(2n−k), then the refinement fills in
 * dyadic points down to 2^-J; Λ is a Riemann sum on that grid. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "precompute/tensor/connection_internal.h"
#include "precompute/tensor/factor_internal.h"
#include "tests/harness.h"
#include "tests/lapack_tol.h"
#include "tests/ref_cascade.h"

static const double f_db2[] = {0.48296291314453416, 0.83651630373780794, 0.22414386804201339,
                               -0.12940952255126037};
static const double f_db4[] = {0.23037781330889651, 0.71484657055291567, 0.63088076792985892,
                               -0.027983769416859854, -0.18703481171909309, 0.030841381835560764,
                               0.032883011666885197, -0.010597401785069032};
static const double f_sym4[] = {0.032223100604042702, -0.012603967262037833,
                                -0.099219543576847216, 0.29785779560527736,
                                0.80373875180591614, 0.49761866763201545,
                                -0.02963552764599851, -0.075765714789273325};
static const double f_haar[] = {0.70710678118654752, 0.70710678118654752};
static const double f_coif2[] = { /* pywt coif2 rec_lo (shared reference file × sqrt 2) */
    0.01638733646320364,
    -0.04146493678687178,
    -0.0673725547237256,
    0.3861100668227629,
    0.8127236354494135,
    0.4170051844232391,
    -0.07648859907828076,
    -0.05943441864643109,
    0.02368017194684777,
    0.005611434819368834,
    -0.0018232088709110323,
    -0.000720549445520347,
};
static const double f_coif1[] = {-0.07273261951252645, 0.33789766245748182, 0.85257202021160039,
                                 0.38486484686485778, -0.07273261951252645,
                                 -0.015655728135791993};

typedef struct filt {
    const char *name;
    const double *h;
    size_t n;
} filt;

/* Returns the Riemann sum of φ1(x)φ2(x−l)φ3(x−m) on the grid 2^-J from cascade samples. */
static double riemann(const double *v1, size_t N1, const double *v2, size_t N2,
                      const double *v3, size_t N3, unsigned J, long l, long m)
{
    long s = 1L << J, len1 = (long)(N1 - 1) * s + 1, len2 = (long)(N2 - 1) * s + 1,
         len3 = (long)(N3 - 1) * s + 1;
    double acc = 0.0;
    for (long i = 0; i < len1; i++) {
        long i2 = i - l * s, i3 = i - m * s;
        if (i2 < 0 || i2 >= len2 || i3 < 0 || i3 >= len3) continue;
        acc += v1[i] * v2[i2] * v3[i3];
    }
    return acc / (double)s;
}

/* Compares tw_cc3_compute for a triple against extrapolated cascade quadrature. */
static void check_against_cascade(const filt *a, const filt *b, const filt *c, double tol)
{
    tw_cc3 cc;
    tw_error err;
    tw_result r = tw_cc3_compute(a->h, a->n, b->h, b->n, c->h, c->n, &cc, &err);
    CHECK(r == TW_OK, "cc3 %s,%s,%s: %s", a->name, b->name, c->name, err.message);
    if (r != TW_OK) return;
    CHECK(cc.residual < 1e-12, "%s,%s,%s residual %g", a->name, b->name, c->name, cc.residual);
    const unsigned J = 16;
    double *s[3][3]; /* [grid][slot] */
    for (unsigned g = 0; g < 3; g++) {
        s[g][0] = ref_cascade(a->h, a->n, J - 2 + g);
        s[g][1] = ref_cascade(b->h, b->n, J - 2 + g);
        s[g][2] = ref_cascade(c->h, c->n, J - 2 + g);
    }
    long L = (long)(a->n + b->n + c->n);
    size_t cnt = (size_t)(2 * L + 1) * (size_t)(2 * L + 1);
    double *q[3];
    for (unsigned g = 0; g < 3; g++) q[g] = calloc(cnt, sizeof(double));
    double d1 = 0.0, d2 = 0.0, sum = 0.0, abs_sum = 0.0;
    for (long l = -L; l <= L; l++)
        for (long m = -L; m <= L; m++) {
            size_t at = (size_t)(l + L) * (size_t)(2 * L + 1) + (size_t)(m + L);
            for (unsigned g = 0; g < 3; g++)
                q[g][at] = riemann(s[g][0], a->n, s[g][1], b->n, s[g][2], c->n, J - 2 + g, l, m);
            d1 = fmax(d1, fabs(q[1][at] - q[0][at]));
            d2 = fmax(d2, fabs(q[2][at] - q[1][at]));
        }
    /* geometric error decay: extrapolate with the measured ratio (capped below 1) */
    double ratio = d1 > 0 ? fmin(d2 / d1, 0.9) : 0.0;
    double worst = 0.0;
    for (long l = -L; l <= L; l++)
        for (long m = -L; m <= L; m++) {
            size_t at = (size_t)(l + L) * (size_t)(2 * L + 1) + (size_t)(m + L);
            double ref = q[2][at] + (q[2][at] - q[1][at]) * ratio / (1.0 - ratio);
            double got = tw_cc3_get(&cc, l, m);
            sum += got;
            abs_sum += fabs(got);
            worst = fmax(worst, fabs(got - ref));
        }
    printf("cc3 %s,%s,%s: %zu unknowns, residual %.2e, rcond %.2e, grid step %.2e, "
           "ratio %.3f, max |Λ − cascade| = %.2e\n",
           a->name, b->name, c->name, cc.unknowns, cc.residual, cc.rcond, d2, ratio, worst);
    CHECK(worst < tol, "%s,%s,%s: max deviation from cascade quadrature %g >= %g", a->name,
          b->name, c->name, worst, tol);
    /* Σ Λ = 1 is row 0 of the solved system, so it holds to the residual of the solve, not to
     * its forward error: |Σ Λ − 1| ≤ n·u·Σ|Λ| (the γ_n bound of an LU solve's row residual,
     * Higham Thm 9.4, with the pivot growth taken as O(1) as in tests/lapack_tol.h), plus the
     * same again for this n-term sum. */
    double pu_tol = 2.0 * (double)cc.unknowns * (DBL_EPSILON / 2) * abs_sum;
    CHECK(fabs(sum - 1.0) <= pu_tol, "%s,%s,%s partition of unity: |sum - 1| = %g > %g", a->name,
          b->name, c->name, fabs(sum - 1.0), pu_tol);
    for (unsigned g = 0; g < 3; g++) {
        free(q[g]);
        for (unsigned k = 0; k < 3; k++) free(s[g][k]);
    }
    tw_cc3_free(&cc);
}

/* Riemann sum of φ1(x) φ2(x − t2) φ3(x − t3) on the grid 2^-J, offsets t = k/2^R (J >= R). */
static double riemann_frac(const double *v1, size_t N1, const double *v2, size_t N2,
                           const double *v3, size_t N3, unsigned J, unsigned R, long k2, long k3)
{
    long s = 1L << J, len1 = (long)(N1 - 1) * s + 1, len2 = (long)(N2 - 1) * s + 1,
         len3 = (long)(N3 - 1) * s + 1, f = 1L << (J - R);
    double acc = 0.0;
    for (long i = 0; i < len1; i++) {
        long i2 = i - k2 * f, i3 = i - k3 * f;
        if (i2 < 0 || i2 >= len2 || i3 < 0 || i3 >= len3) continue;
        acc += v1[i] * v2[i2] * v3[i3];
    }
    return acc / (double)s;
}

/* Centroid ∫ x φ(x) dx by the Riemann sum of cascade samples on the grid 2^-J. */
static double cascade_centroid(const double *v, size_t N, unsigned J)
{
    size_t len = (N - 1) * ((size_t)1 << J) + 1;
    double acc = 0.0, st = ldexp(1.0, -(int)J);
    for (size_t i = 0; i < len; i++) acc += (double)i * st * v[i];
    return acc * st;
}

/* Λ at the centroid-placement offsets τ2 = c1 − c2, τ3 = c1 − c3 (tw_cc3_shift) against
 * extrapolated cascade quadrature; the offsets come from tw_placement_tau and are checked
 * against centroids measured here by quadrature. */
static void check_shift_against_cascade(const filt *a, const filt *b, const filt *c, double tol)
{
    tw_cc3 cc, sh;
    tw_error err;
    tw_result r = tw_cc3_compute(a->h, a->n, b->h, b->n, c->h, c->n, &cc, &err);
    CHECK(r == TW_OK, "cc3 %s,%s,%s: %s", a->name, b->name, c->name, err.message);
    if (r != TW_OK) return;
    tw_mask m[3] = {{a->h, a->n}, {b->h, b->n}, {c->h, c->n}};
    long k2, k3;
    double terr = tw_placement_tau(m, &k2, &k3);
    const unsigned R = TW_PLACE_DEPTH, J = 16;
    double *s[3][3]; /* [grid][slot] */
    for (unsigned g = 0; g < 3; g++) {
        s[g][0] = ref_cascade(a->h, a->n, J - 2 + g);
        s[g][1] = ref_cascade(b->h, b->n, J - 2 + g);
        s[g][2] = ref_cascade(c->h, c->n, J - 2 + g);
    }
    /* the centroids by quadrature (slightly off at discontinuities; 1e-4 is plenty) */
    double m1[3];
    for (unsigned k = 0; k < 3; k++) m1[k] = cascade_centroid(s[2][k], m[k].n, J);
    double t2 = m1[0] - m1[1], t3 = m1[0] - m1[2], g = ldexp(1.0, -(int)R);
    CHECK(fabs(k2 * g - t2) <= 0.5 * g + 1e-4 && fabs(k3 * g - t3) <= 0.5 * g + 1e-4,
          "%s,%s,%s: tau (%g, %g) vs centroid differences (%.6f, %.6f)", a->name, b->name,
          c->name, k2 * g, k3 * g, t2, t3);
    CHECK(terr <= 0.5 * g, "%s,%s,%s: tau rounding %g > 2^-11", a->name, b->name, c->name, terr);
    r = tw_cc3_shift(a->h, a->n, b->h, b->n, c->h, c->n, &cc, k2, k3, R, &sh, &err);
    CHECK(r == TW_OK, "shift %s,%s,%s: %s", a->name, b->name, c->name, err.message);
    if (r != TW_OK) {
        tw_cc3_free(&cc);
        return;
    }
    long L = (long)(a->n + b->n + c->n), one = 1L << R;
    size_t cnt = (size_t)(2 * L + 1) * (size_t)(2 * L + 1);
    double *q[3];
    for (unsigned gg = 0; gg < 3; gg++) q[gg] = calloc(cnt, sizeof(double));
    double d1 = 0.0, d2 = 0.0;
    for (long l = -L; l <= L; l++)
        for (long mm = -L; mm <= L; mm++) {
            size_t at = (size_t)(l + L) * (size_t)(2 * L + 1) + (size_t)(mm + L);
            for (unsigned gg = 0; gg < 3; gg++)
                q[gg][at] = riemann_frac(s[gg][0], a->n, s[gg][1], b->n, s[gg][2], c->n,
                                         J - 2 + gg, R, l * one + k2, mm * one + k3);
            d1 = fmax(d1, fabs(q[1][at] - q[0][at]));
            d2 = fmax(d2, fabs(q[2][at] - q[1][at]));
        }
    double ratio = d1 > 0 ? fmin(d2 / d1, 0.9) : 0.0;
    double worst = 0.0, sum = 0.0, outside = 0.0;
    for (long l = -L; l <= L; l++)
        for (long mm = -L; mm <= L; mm++) {
            size_t at = (size_t)(l + L) * (size_t)(2 * L + 1) + (size_t)(mm + L);
            double ref = q[2][at] + (q[2][at] - q[1][at]) * ratio / (1.0 - ratio);
            double got = tw_cc3_get(&sh, l, mm);
            sum += got;
            worst = fmax(worst, fabs(got - ref));
        }
    /* nothing of the table lies outside the compared window */
    for (long l = sh.lmin; l <= sh.lmax; l++)
        for (long mm = sh.mmin; mm <= sh.mmax; mm++)
            if (l < -L || l > L || mm < -L || mm > L) outside = fmax(outside, fabs(tw_cc3_get(&sh, l, mm)));
    printf("cc3 shifted %s,%s,%s: tau = (%ld, %ld)/2^%u = (%.6f, %.6f) (centroids by "
           "quadrature: %.6f, %.6f), max |Lambda - cascade| = %.2e, sum - 1 = %.1e\n",
           a->name, b->name, c->name, k2, k3, R, sh.tau2, sh.tau3, t2, t3, worst, sum - 1.0);
    CHECK(k2 != 0 || k3 != 0, "%s,%s,%s: offsets are zero, test is vacuous", a->name, b->name,
          c->name);
    CHECK(worst < tol, "%s,%s,%s shifted: max deviation from cascade quadrature %g >= %g",
          a->name, b->name, c->name, worst, tol);
    CHECK_NEAR(sum, 1.0, 1e-12, "%s,%s,%s shifted partition of unity", a->name, b->name, c->name);
    CHECK(outside == 0.0, "%s,%s,%s: table value %g outside the window", a->name, b->name,
          c->name, outside);
    for (unsigned gg = 0; gg < 3; gg++) {
        free(q[gg]);
        for (unsigned k = 0; k < 3; k++) free(s[gg][k]);
    }
    tw_cc3_free(&sh);
    /* zero offsets reproduce the integer table bit for bit */
    if (tw_cc3_shift(a->h, a->n, b->h, b->n, c->h, c->n, &cc, 0, 0, R, &sh, &err) == TW_OK) {
        double d = 0.0;
        for (long l = -L; l <= L; l++)
            for (long mm = -L; mm <= L; mm++)
                d = fmax(d, fabs(tw_cc3_get(&sh, l, mm) - tw_cc3_get(&cc, l, mm)));
        CHECK(d == 0.0, "%s,%s,%s: zero shift differs by %g", a->name, b->name, c->name, d);
        tw_cc3_free(&sh);
    }
    tw_cc3_free(&cc);
}

/* One family: Λ(l,m) = Λ(m,l) = Λ(−l, m−l) (permuting the three factors). */
static void check_symmetry(const filt *f)
{
    tw_cc3 cc;
    tw_error err;
    if (tw_cc3_compute(f->h, f->n, f->h, f->n, f->h, f->n, &cc, &err) != TW_OK) {
        CHECK(0, "%s: %s", f->name, err.message);
        return;
    }
    double worst = 0.0, big = 0.0;
    for (long l = cc.lmin; l <= cc.lmax; l++)
        for (long m = cc.mmin; m <= cc.mmax; m++) {
            double v = tw_cc3_get(&cc, l, m);
            big = fmax(big, fabs(v));
            worst = fmax(worst, fabs(v - tw_cc3_get(&cc, m, l)));
            worst = fmax(worst, fabs(v - tw_cc3_get(&cc, -l, m - l)));
        }
    /* Λ(l,m) = Λ(m,l) is built into the reduced system, Λ(−l, m−l) is not: two entries of the
     * solution, each within the LU's forward-error bound (tests/lapack_tol.h) */
    double tol = th_lapack_tolerance(cc.unknowns, cc.rcond) * big;
    printf("cc3 %s symmetry: max violation %.2e (bound %.2e)\n", f->name, worst, tol);
    CHECK(worst <= tol, "%s: symmetry violated by %g > %g", f->name, worst, tol);
    tw_cc3_free(&cc);
}

/* Reads the shared pywt filter file and returns the filter NAME (malloc'd), or NULL. */
static double *load_pywt(const char *path, const char *name, size_t *n)
{
    FILE *fp = fopen(path, "r");
    if (!fp) return NULL;
    static char line[1 << 16];
    double *out = NULL;
    while (fgets(line, sizeof line, fp)) {
        if (line[0] == '#') continue;
        char nm[64];
        int len, used;
        if (sscanf(line, "%63s %d%n", nm, &len, &used) != 2 || strcmp(nm, name)) continue;
        out = malloc((size_t)len * sizeof *out);
        char *p = line + used;
        double scale = strncmp(name, "coif", 4) ? 1.0 : sqrt(2.0);
        for (int i = 0; i < len; i++) out[i] = strtod(p, &p) * scale;
        *n = (size_t)len;
        break;
    }
    fclose(fp);
    return out;
}

/* Published analytic table for the hat function (mask (1/2, 1, 1/2)/√2·√2/... sum √2). */
static void check_hat_table(void)
{
    char *path = th_data("reference/connection_coefficients/cc3_dd1_000.txt");
    if (!path) return;
    const double h[3] = {0.5 / sqrt(2.0), 1.0 / sqrt(2.0), 0.5 / sqrt(2.0)};
    tw_cc3 cc;
    tw_error err;
    tw_result r = tw_cc3_compute(h, 3, h, 3, h, 3, &cc, &err);
    CHECK(r == TW_OK, "hat: %s", err.message);
    FILE *fp = fopen(path, "r");
    char line[256];
    int rows = 0;
    while (r == TW_OK && fp && fgets(line, sizeof line, fp)) {
        if (line[0] == '#') continue;
        long l, m;
        char v[64];
        if (sscanf(line, "%ld %ld %63s", &l, &m, v) != 3) continue;
        double want;
        long num, den;
        if (sscanf(v, "%ld/%ld", &num, &den) == 2) want = (double)num / (double)den;
        else want = strtod(v, NULL);
        /* exact rationals against an LU solution: its forward-error bound (tests/lapack_tol.h) */
        double tol = r == TW_OK ? th_lapack_tolerance(cc.unknowns, cc.rcond) * fabs(want) : 0;
        CHECK(fabs(tw_cc3_get(&cc, l, m) - want) <= tol, "hat Λ(%ld,%ld) = %.17g, want %.17g (tol %g)",
              l, m, tw_cc3_get(&cc, l, m), want, tol);
        rows++;
    }
    CHECK(rows == 9, "hat table rows %d", rows);
    if (fp) fclose(fp);
    tw_cc3_free(&cc);
    free(path);
}

/* Longest built-in filters: the solve must succeed with a tiny residual. */
static void check_long_filters(void)
{
    char *path = th_data("reference/pywt_filters/scaling_filters_db_sym_coif.txt");
    if (!path) return;
    const char *names[] = {"db20", "sym20", "coif5"};
    for (int i = 0; i < 3; i++) {
        size_t n = 0;
        double *h = load_pywt(path, names[i], &n);
        CHECK(h != NULL, "filter %s in %s", names[i], path);
        if (!h) continue;
        tw_cc3 cc;
        tw_error err;
        tw_result r = tw_cc3_compute(h, n, h, n, h, n, &cc, &err);
        CHECK(r == TW_OK, "%s: %s", names[i], err.message);
        if (r == TW_OK) {
            double sum = 0.0, abs_sum = 0.0;
            for (long l = cc.lmin; l <= cc.lmax; l++)
                for (long m = cc.mmin; m <= cc.mmax; m++) {
                    sum += tw_cc3_get(&cc, l, m);
                    abs_sum += fabs(tw_cc3_get(&cc, l, m));
                }
            printf("cc3 %s: %zu unknowns, residual %.2e, rcond %.2e\n", names[i], cc.unknowns,
                   cc.residual, cc.rcond);
            CHECK(cc.residual < 1e-11, "%s residual %g", names[i], cc.residual);
            /* row 0 of the system: residual bound as in check_against_cascade */
            double pu_tol = 2.0 * (double)cc.unknowns * (DBL_EPSILON / 2) * abs_sum;
            CHECK(fabs(sum - 1.0) <= pu_tol, "%s partition of unity: |sum - 1| = %g > %g",
                  names[i], fabs(sum - 1.0), pu_tol);
            /* Λ(0,0) = ∫φ³ and the orthonormality row sums: Σ_m Λ(l,m) = δ_l (∫φ φ(·−l) Σφ(·−m)) */
            for (long l = cc.lmin; l <= cc.lmax; l++) {
                double row = 0.0;
                for (long m = cc.mmin; m <= cc.mmax; m++) row += tw_cc3_get(&cc, l, m);
                /* the stored sym20 digits are orthonormal only to ~1.5e-11 (reference/SOURCES.txt) */
                CHECK_NEAR(row, l == 0 ? 1.0 : 0.0, 1e-10, "%s row sum l=%ld", names[i], l);
            }
        }
        tw_cc3_free(&cc);
        free(h);
    }
    free(path);
}

/* Bad masks are refused with a message. */
static void check_refusals(void)
{
    tw_cc3 cc;
    tw_error err;
    const double bad[2] = {0.5, 0.5};
    CHECK(tw_cc3_compute(bad, 2, f_db2, 4, f_db2, 4, &cc, &err) == TW_ERR_INVALID_ARGUMENT,
          "mask with wrong sum accepted");
    CHECK(strstr(err.message, "mask 1") != NULL, "message names the mask: %s", err.message);
    /* φ = box on [0,2] (mask (1,0,1)/√2, not orthonormal): eigenvalue 1 of T is not simple */
    const double gap[3] = {1 / sqrt(2.0), 0.0, 1 / sqrt(2.0)};
    tw_result r = tw_cc3_compute(gap, 3, gap, 3, gap, 3, &cc, &err);
    printf("mask (1,0,1)/sqrt2: %s (%s)\n", tw_result_string(r), err.message);
    CHECK(r == TW_ERR_NUMERICAL, "degenerate mask (1,0,1)/sqrt2 accepted (rcond %g)", cc.rcond);
}

int main(void)
{
    filt db2 = {"db2", f_db2, 4}, db4 = {"db4", f_db4, 8}, sym4 = {"sym4", f_sym4, 8},
         coif1 = {"coif1", f_coif1, 6};
    check_against_cascade(&db2, &db2, &db2, 1e-9);
    check_against_cascade(&coif1, &coif1, &coif1, 1e-9);
    check_against_cascade(&sym4, &sym4, &sym4, 1e-9);
    check_against_cascade(&db4, &db4, &db4, 1e-9);
    check_against_cascade(&db2, &coif1, &sym4, 1e-9);
    check_against_cascade(&db4, &db2, &db2, 1e-9);
    filt haar = {"haar", f_haar, 2}, coif2 = {"coif2", f_coif2, 12};
    check_shift_against_cascade(&haar, &coif2, &coif2, 1e-9);
    check_shift_against_cascade(&db2, &db4, &coif1, 1e-9);
    check_shift_against_cascade(&coif2, &haar, &sym4, 1e-9);
    check_symmetry(&db2);
    check_symmetry(&sym4);
    check_hat_table();
    check_long_filters();
    check_refusals();
    return th_finish("test_connection");
}
