/* test_nnqp.c — solver/refine/nnqp.c, min ½xᵀHx − gᵀx subject to R x ≥ 0, and the light's
 * readings it is given by refine (solver/refine/nonneg_fine.c).
 *
 * References: (1) brute force on small random problems (n ≤ 5, ≤ 9 rows): the minimiser
 * under R_S x = 0 for every subset S of rows, the feasible one of least objective is the
 * optimum of the strictly convex QP — independent of any multiplier or pivoting; (2) the KKT
 * conditions on larger problems, to tolerances derived from the solver's stated feasibility
 * tolerance; (3) degenerate cases with closed forms; (4) the refine path against the same
 * solver fed a dense R built column by column from tw_dwt2_reconstruct and tw_synth_face
 * (the reading operator's rows, groups and adjoint checked against the forward readings). */
#include "tests/harness.h"

#include <lapacke.h>
#include <string.h>

#include "solver/refine/methods_internal.h"
#include "solver/refine/nnqp_internal.h"
#include "solver/render/light_synth_internal.h"
#include "triwave/dwt.h"
#include "triwave/family.h"

/* A dense reading operator: R m × n row-major, optional groups. */
typedef struct dense {
    size_t m, n, groups;
    const double *R;
    const size_t *grp;
} dense;

static void d_apply(void *ctx, const double *x, double *out)
{
    const dense *d = ctx;
    for (size_t j = 0; j < d->m; j++) {
        double v = 0;
        for (size_t a = 0; a < d->n; a++) v += d->R[j * d->n + a] * x[a];
        out[j] = v;
    }
}

static void d_row(void *ctx, size_t j, double *a)
{
    const dense *d = ctx;
    memcpy(a, d->R + j * d->n, d->n * sizeof *a);
}

static size_t d_group(void *ctx, size_t j)
{
    return ((const dense *)ctx)->grp[j];
}

static tw_nnqp_reader reader(dense *d)
{
    return (tw_nnqp_reader){.rows = d->m, .groups = d->groups, .ctx = d, .apply = d_apply,
                            .row = d_row, .group = d->groups ? d_group : NULL};
}

/* ½xᵀHx − gᵀx of channel c. */
static double objective(const double *H, const double *g, const double *x, size_t n, int c)
{
    double q = 0;
    for (size_t a = 0; a < n; a++) {
        double hx = 0;
        for (size_t b = 0; b < n; b++) hx += H[b * n + a] * x[3 * b + c];
        q += x[3 * a + c] * (0.5 * hx - g[3 * a + c]);
    }
    return q;
}

/* Brute force (file header): xr (n) for channel c. Returns the optimum's objective. */
static double brute(const double *H, const double *g, const double *R, size_t n, size_t m,
                    int c, double *xr)
{
    double bestv = INFINITY;
    size_t K = n + m;
    double *A = malloc(K * K * sizeof *A), *b = malloc(K * sizeof *b), *x3 = malloc(3 * n * sizeof *x3);
    lapack_int *piv = malloc(K * sizeof *piv);
    for (unsigned mask = 0; mask < 1u << m; mask++) {
        size_t s = 0, rows[16];
        for (size_t j = 0; j < m; j++)
            if (mask >> j & 1) rows[s++] = j;
        if (s > n) continue;
        size_t k = n + s;
        /* [H R_Sᵀ; R_S 0] [x; μ] = [g; 0] (column-major k × k) */
        memset(A, 0, k * k * sizeof *A);
        for (size_t a = 0; a < n; a++) {
            for (size_t bb = 0; bb < n; bb++) A[bb * k + a] = H[bb * n + a];
            b[a] = g[3 * a + c];
        }
        for (size_t i = 0; i < s; i++) {
            for (size_t a = 0; a < n; a++) A[(n + i) * k + a] = A[a * k + n + i] = R[rows[i] * n + a];
            b[n + i] = 0;
        }
        if (LAPACKE_dgesv(LAPACK_COL_MAJOR, (lapack_int)k, 1, A, (lapack_int)k, piv, b, (lapack_int)k) != 0)
            continue; /* dependent rows: another subset gives the same point */
        int feas = 1;
        for (size_t j = 0; j < m && feas; j++) {
            double v = 0;
            for (size_t a = 0; a < n; a++) v += R[j * n + a] * b[a];
            feas = v >= -1e-12;
        }
        if (!feas) continue;
        for (size_t a = 0; a < n; a++) x3[3 * a + c] = b[a];
        double ov = objective(H, g, x3, n, c);
        if (ov < bestv) {
            bestv = ov;
            memcpy(xr, b, n * sizeof *xr);
        }
    }
    free(A), free(b), free(x3), free(piv);
    return bestv;
}

/* H = BᵀB + I/4 (B n × n uniform in [−1, 1]): eigenvalues ≥ 1/4, cond ≤ ~4n². */
static void random_spd(size_t n, double *H, uint64_t *st)
{
    double *B = malloc(n * n * sizeof *B);
    for (size_t e = 0; e < n * n; e++) B[e] = 2 * th_rand_unit(st) - 1;
    for (size_t a = 0; a < n; a++)
        for (size_t b = 0; b < n; b++) {
            double v = a == b ? 0.25 : 0;
            for (size_t k = 0; k < n; k++) v += B[a * n + k] * B[b * n + k];
            H[b * n + a] = v;
        }
    free(B);
}

/* KKT residuals of x, λ (3·m) for channel c: stationarity relative to ‖g‖ + ‖H‖‖x‖, the most
 * negative reading and multiplier and the largest |λ_j r_j|, relative to the reading scale
 * and λ's. */
static void kkt(const double *H, const double *g, const dense *d, const double *x, const double *lam,
                int c, double out[4])
{
    size_t n = d->n, m = d->m;
    double stat = 0, gn = 0, hn = 0, xn = 0, rmin = 0, rmax = 0, lmin = 0, lmax = 0, comp = 0;
    double *r = malloc(m * sizeof *r), *xc = calloc(n, sizeof *xc);
    for (size_t a = 0; a < n; a++) xc[a] = x[3 * a + c], xn = fmax(xn, fabs(xc[a]));
    d_apply((void *)d, xc, r);
    for (size_t j = 0; j < m; j++) {
        rmin = fmin(rmin, r[j]), rmax = fmax(rmax, fabs(r[j]));
        lmin = fmin(lmin, lam[3 * j + c]), lmax = fmax(lmax, lam[3 * j + c]);
    }
    for (size_t j = 0; j < m; j++) comp = fmax(comp, fabs(lam[3 * j + c] * r[j]));
    for (size_t a = 0; a < n; a++) {
        double v = -g[3 * a + c];
        for (size_t b = 0; b < n; b++) v += H[b * n + a] * xc[b], hn = fmax(hn, fabs(H[b * n + a]));
        for (size_t j = 0; j < m; j++) v -= d->R[j * n + a] * lam[3 * j + c];
        stat = fmax(stat, fabs(v));
        gn = fmax(gn, fabs(g[3 * a + c]));
    }
    /* the readings' scale: the largest reading, or where x ≈ 0 a bound from g (H ≥ I/4) */
    double rs = 0;
    for (size_t j = 0; j < m; j++) {
        double v = 0;
        for (size_t a = 0; a < n; a++) v += fabs(d->R[j * n + a]);
        rs = fmax(rs, v);
    }
    rs = fmax(rmax, 1e-3 * rs * gn);
    out[0] = stat / (gn + (double)n * hn * xn + 1e-300);
    out[1] = -rmin / rs;
    out[2] = lmax > 0 ? -lmin / lmax : 0;
    out[3] = lmax > 0 ? comp / (rs * lmax) : 0;
    free(r), free(xc);
}

/* (1) brute force, n ≤ 5, m ≤ 9.  x agrees to 1e-6 of its size: the solver stops with every
 * reading ≥ −1e-9·scale, and an infeasibility δ moves the optimum by ≤ ‖H⁻¹‖‖R‖δ, with
 * ‖H⁻¹‖ ≤ 4 and ‖R‖ ≤ 3 here: ≤ 1.2e-8 relative, the bound kept two orders looser. */
static void test_brute(uint64_t *st)
{
    double worst = 0;
    for (int trial = 0; trial < 300; trial++) {
        size_t n = 1 + th_rand_u64(st) % 5, m = 1 + th_rand_u64(st) % 9;
        double H[25], g[15], R[45], x[15], xr[5], lam[27];
        random_spd(n, H, st);
        for (size_t e = 0; e < 3 * n; e++) g[e] = 2 * th_rand_unit(st) - 1;
        for (size_t e = 0; e < m * n; e++) R[e] = 2 * th_rand_unit(st) - 1;
        if (trial % 10 == 0 && m > 1) memcpy(R + n, R, n * sizeof *R); /* a repeated row */
        dense d = {.m = m, .n = n, .R = R};
        tw_nnqp_reader rd = reader(&d);
        tw_nnqp_stats s = {.lambda = lam};
        tw_error e = {0};
        tw_result res = tw_nnqp_solve(n, H, g, &rd, x, &s, &e);
        CHECK(res == TW_OK, "brute trial %d: %s", trial, e.message);
        for (int c = 0; c < 3; c++) {
            brute(H, g, R, n, m, c, xr);
            double xs = 1e-3, dx = 0;
            for (size_t a = 0; a < n; a++) xs = fmax(xs, fabs(xr[a])), dx = fmax(dx, fabs(x[3 * a + c] - xr[a]));
            worst = fmax(worst, dx / xs);
            CHECK(dx <= 1e-6 * xs, "brute trial %d (n %zu, m %zu) channel %d: |x - x_ref| %g of %g",
                  trial, n, m, c, dx, xs);
            double k4[4];
            kkt(H, g, &d, x, lam, c, k4);
            CHECK(k4[0] <= 1e-12 && k4[1] <= 1e-9 && k4[2] == 0 && k4[3] <= 1e-9,
                  "brute trial %d channel %d: KKT %g %g %g %g", trial, c, k4[0], k4[1], k4[2], k4[3]);
        }
    }
    printf("brute force: 300 random QPs (n <= 5, m <= 9, repeated rows): max |x - x_ref| %.2g relative\n", worst);
}

/* (2) many rows, few active, with groups: KKT on all rows.  Stationarity holds to the
 * rounding of the triangular solves (≤ 1e-12 relative at cond ≤ 4·30²); feasibility to the
 * solver's tolerance 1e-9; complementarity to the same tolerance times λ's scale. */
static void test_kkt(uint64_t *st)
{
    size_t n = 30, m = 3000;
    double *H = malloc(n * n * sizeof *H), *g = malloc(3 * n * sizeof *g), *R = malloc(m * n * sizeof *R),
           *x = malloc(3 * n * sizeof *x), *lam = malloc(3 * m * sizeof *lam);
    size_t *grp = malloc(m * sizeof *grp);
    random_spd(n, H, st);
    for (size_t e = 0; e < 3 * n; e++) g[e] = 2 * th_rand_unit(st) - 1 - (e % 3 == 0 ? 0.5 : 0);
    /* smooth rows: sampled cosines of the coefficients' "frequencies", groups of 10 neighbours */
    for (size_t j = 0; j < m; j++) {
        double t = (double)j / (double)m;
        for (size_t a = 0; a < n; a++) R[j * n + a] = cos(M_PI * (double)a * t) / (1.0 + (double)a);
        grp[j] = j / 10;
    }
    for (int gr = 0; gr < 2; gr++) {
        dense d = {.m = m, .n = n, .R = R, .groups = gr ? m / 10 : 0, .grp = grp};
        tw_nnqp_reader rd = reader(&d);
        tw_nnqp_stats s = {.lambda = lam};
        tw_error e = {0};
        CHECK(tw_nnqp_solve(n, H, g, &rd, x, &s, &e) == TW_OK, "kkt: %s", e.message);
        for (int c = 0; c < 3; c++) {
            double k4[4];
            kkt(H, g, &d, x, lam, c, k4);
            CHECK(k4[0] <= 1e-12 && k4[1] <= 1e-9 && k4[2] == 0 && k4[3] <= 1e-9,
                  "kkt (groups %d) channel %d: %g %g %g %g", gr, c, k4[0], k4[1], k4[2], k4[3]);
            if (c == 0)
                printf("KKT, n %zu, %zu rows%s: %u rounds, %zu active, working set %zu; stationarity "
                       "%.2g, infeasibility %.2g, complementarity %.2g\n", n, m,
                       gr ? " in groups of 10" : "", s.rounds, s.active, s.working, k4[0], k4[1], k4[3]);
        }
        CHECK(s.active > 0, "kkt: the test problem has active readings (%zu)", s.active);
    }
    free(H), free(g), free(R), free(x), free(lam), free(grp);
}

/* (2b) a cone with no interior: 4,000 random rows on 3 unknowns, so {x : R x ≥ 0} = {0} and
 * the optimum is x = 0 with many candidate readings; the working set outgrows 3n + 64 and
 * is pruned.  x = 0 to the rounding of the unconstrained light's scale (the tolerance's
 * floor, 1e-12 of it, nnqp.c), and the KKT conditions hold. */
static void test_cone(uint64_t *st)
{
    size_t n = 3, m = 4000;
    double H[9], g[9], x[9], *R = malloc(m * n * sizeof *R), *lam = malloc(3 * m * sizeof *lam);
    random_spd(n, H, st);
    for (size_t e = 0; e < 9; e++) g[e] = 2 * th_rand_unit(st) - 1;
    for (size_t e = 0; e < m * n; e++) R[e] = 2 * th_rand_unit(st) - 1;
    dense d = {.m = m, .n = n, .R = R};
    tw_nnqp_reader rd = reader(&d);
    tw_nnqp_stats s = {.lambda = lam};
    tw_error e = {0};
    CHECK(tw_nnqp_solve(n, H, g, &rd, x, &s, &e) == TW_OK, "cone: %s", e.message);
    double xm = 0, gm = 0;
    for (size_t a = 0; a < 9; a++) xm = fmax(xm, fabs(x[a])), gm = fmax(gm, fabs(g[a]));
    /* |x0| ≤ ‖H⁻¹‖|g| ≤ 4|g|·√3; readings of x0 ≤ 3·that: the floor is 1e-12 of ~20|g| */
    CHECK(xm <= 1e-10 * gm, "cone: x = 0 (max %g of g %g)", xm, gm);
    printf("cone: %zu rows on %zu unknowns: %u rounds, largest working set %zu, %zu active, |x| %.2g\n",
           m, n, s.rounds, s.working, s.active, xm);
    for (int c = 0; c < 3; c++) {
        double k4[4];
        kkt(H, g, &d, x, lam, c, k4);
        CHECK(k4[0] <= 1e-12 && k4[2] == 0, "cone channel %d: KKT %g %g", c, k4[0], k4[2]);
    }
    free(R), free(lam);
}

/* (3) degenerate cases with closed forms. */
static void test_degenerate(void)
{
    tw_error e = {0};
    double lam[3 * 4];
    /* n = 1, one row: x = max(g/h, 0) per channel */
    {
        double H[1] = {2}, g[3] = {3, -1, 0}, R[1] = {1}, x[3];
        dense d = {.m = 1, .n = 1, .R = R};
        tw_nnqp_reader rd = reader(&d);
        CHECK(tw_nnqp_solve(1, H, g, &rd, x, NULL, &e) == TW_OK, "n = 1: %s", e.message);
        CHECK(fabs(x[0] - 1.5) < 1e-15 && x[1] == 0 && x[2] == 0, "n = 1: %.17g %g %g", x[0], x[1], x[2]);
    }
    /* no row active: the unconstrained minimiser, exactly as the Cholesky solve gives it */
    {
        double H[4] = {2, 1, 1, 2}, g[6] = {3, 3, 3, 3, 3, 3}, R[4] = {1, 0, 0, 1}, x[6];
        dense d = {.m = 2, .n = 2, .R = R};
        tw_nnqp_reader rd = reader(&d);
        tw_nnqp_stats s = {0};
        CHECK(tw_nnqp_solve(2, H, g, &rd, x, &s, &e) == TW_OK, "none active: %s", e.message);
        CHECK(fabs(x[0] - 1) < 1e-15 && fabs(x[3] - 1) < 1e-15 && s.active == 0 && s.rounds == 3,
              "none active: %g %g, %zu active, %u rounds", x[0], x[3], s.active, s.rounds);
    }
    /* every row active, and a row repeated and one scaled (dependent readings): x = 0 */
    {
        double H[9] = {3, 1, 0, 1, 3, 1, 0, 1, 3}, g[9] = {-1, -2, -3, -1, -1, -1, -5, -1, -2};
        double R[12] = {1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 2}, x[9];
        dense d = {.m = 4, .n = 3, .R = R};
        tw_nnqp_reader rd = reader(&d);
        tw_nnqp_stats s = {.lambda = lam};
        CHECK(tw_nnqp_solve(3, H, g, &rd, x, &s, &e) == TW_OK, "all active: %s", e.message);
        double xm = 0;
        for (int i = 0; i < 9; i++) xm = fmax(xm, fabs(x[i]));
        CHECK(xm < 1e-14, "all active: x = 0 (max %g)", xm);
        /* g pushes every coefficient below 0 and H's coupling is positive: every reading
         * holds a multiplier, a repeated reading none beyond its first */
        CHECK(s.active >= 9, "all active: %zu multipliers > 0", s.active);
    }
    /* an infeasible-looking pull: g far below 0 on one coordinate, R = rows mixing both */
    {
        double H[4] = {1, 0, 0, 1}, g[6] = {-1e6, 1, -1e6, 1, -1e6, 1}, R[6] = {1, 0, 1, 1, 0, 1}, x[6];
        dense d = {.m = 3, .n = 2, .R = R};
        tw_nnqp_reader rd = reader(&d);
        CHECK(tw_nnqp_solve(2, H, g, &rd, x, NULL, &e) == TW_OK, "infeasible-looking: %s", e.message);
        /* min ½(x0² + x1²) + 1e6 x0 − x1, x0 ≥ 0, x1 ≥ 0: x = (0, 1) */
        CHECK(fabs(x[0]) < 1e-9 && fabs(x[1] - 1) < 1e-9, "infeasible-looking: %g %g", x[0], x[1]);
    }
    /* H singular along the constraint: H = diag(1, 0), g = (1, −1), x ≥ 0 → x = (1, 0); the
     * solver's ridge of 1e-12 of the mean diagonal moves x1 by nothing (active) */
    {
        double H[4] = {1, 0, 0, 0}, g[6] = {1, 1, 1, -1, -1, -1}, R[4] = {1, 0, 0, 1}, x[6];
        dense d = {.m = 2, .n = 2, .R = R};
        tw_nnqp_reader rd = reader(&d);
        tw_nnqp_stats s = {0};
        CHECK(tw_nnqp_solve(2, H, g, &rd, x, &s, &e) == TW_OK, "singular H: %s", e.message);
        CHECK(s.ridge == 1 && fabs(x[0] - 1) < 1e-9 && fabs(x[3]) < 1e-9,
              "singular H: ridge %d, x %g %g", s.ridge, x[0], x[3]);
    }
    /* a bad H: no positive diagonal at all */
    {
        double H[1] = {0}, g[3] = {1, 1, 1}, R[1] = {1}, x[3];
        dense d = {.m = 1, .n = 1, .R = R};
        tw_nnqp_reader rd = reader(&d);
        CHECK(tw_nnqp_solve(1, H, g, &rd, x, NULL, &e) == TW_ERR_INVALID_ARGUMENT &&
                  strstr(e.message, "H"), "zero H refused: %s", e.message);
    }
}

/* (4) refine's readings: tw_refine_nonneg_fine on a random problem equals the dense solve
 * over R built from the forward readings (each coefficient's unit light through
 * tw_dwt2_reconstruct and tw_synth_face), to the solvers' own tolerance. */
static void test_refine_readings(const char *family, unsigned L, unsigned Lf, uint64_t *st)
{
    tw_family *fam = NULL;
    tw_error e = {0};
    CHECK(tw_family_create(family, &fam, &e) == TW_OK, "family %s", family);
    tw_domain dom;
    tw_domain_init(&dom, TW_DOMAIN_CUBE, L);
    size_t N = (size_t)1 << L, n2 = N * N, Nf = (size_t)1 << Lf, nf2 = Nf * Nf, faces = 6;
    /* a subset of the coefficients: every φ0 and about half of the rest */
    uint32_t *idx = malloc(faces * n2 * sizeof *idx);
    size_t n = 0;
    for (size_t t = 0; t < faces * n2; t++)
        if (t % n2 == 0 || th_rand_unit(st) < 0.5) idx[n++] = (uint32_t)t;
    int fine = Lf > L;
    size_t m = faces * n2 + (fine ? faces * nf2 : 0);
    double *R = calloc(m * n, sizeof *R), *a = malloc(n2 * sizeof *a), *b = malloc(n2 * sizeof *b);
    tw_synth *syn = NULL;
    if (fine) tw_synth_create(fam, L, Lf, &syn, &e);
    double *work = malloc(((syn ? tw_synth_work_size(syn) : 0) + tw_dwt_work_size(L) + 1) * sizeof *work),
           *o = malloc(nf2 * sizeof *o);
    for (size_t k = 0; k < n; k++) {
        size_t f = idx[k] / n2;
        memset(a, 0, n2 * sizeof *a);
        a[idx[k] % n2] = 1;
        memcpy(b, a, n2 * sizeof *b);
        tw_dwt2_reconstruct(fam, a, L, work);
        for (size_t p = 0; p < n2; p++) R[(f * n2 + p) * n + k] = a[p];
        if (fine) {
            tw_synth_face(syn, b, o, work);
            for (size_t p = 0; p < nf2; p++) R[(faces * n2 + f * nf2 + p) * n + k] = o[p];
        }
    }
    /* a fit whose unconstrained light dips below 0: H = BᵀB + I, g from a light with a
     * negative dip */
    double *H = malloc(n * n * sizeof *H), *g = malloc(3 * n * sizeof *g), *x = malloc(3 * n * sizeof *x),
           *xd = malloc(3 * n * sizeof *xd);
    random_spd(n, H, st);
    for (size_t k = 0; k < n; k++)
        for (int c = 0; c < 3; c++)
            g[3 * k + c] = (idx[k] % n2 == 0 ? 0.5 * (double)n : 0) + 3 * (2 * th_rand_unit(st) - 1);
    unsigned rounds = 0;
    CHECK(tw_refine_nonneg_fine(&dom, fam, idx, n, H, g, x, Lf, &rounds, &e) == TW_OK,
          "%s refine readings: %s", family, e.message);
    dense d = {.m = m, .n = n, .R = R};
    tw_nnqp_reader rd = reader(&d);
    tw_nnqp_stats s = {0};
    CHECK(tw_nnqp_solve(n, H, g, &rd, xd, &s, &e) == TW_OK, "%s dense: %s", family, e.message);
    /* refine's x is the dense optimum plus a φ0 shift ≤ tol·scale per face: compare readings */
    double *r1 = malloc(m * sizeof *r1), *r2 = malloc(m * sizeof *r2), *xc = malloc(n * sizeof *xc);
    double diff = 0, scale = 0, lo = 0;
    for (int c = 0; c < 3; c++) {
        for (size_t k = 0; k < n; k++) xc[k] = x[3 * k + c];
        d_apply(&d, xc, r1);
        for (size_t k = 0; k < n; k++) xc[k] = xd[3 * k + c];
        d_apply(&d, xc, r2);
        for (size_t j = 0; j < m; j++)
            diff = fmax(diff, fabs(r1[j] - r2[j])), scale = fmax(scale, fabs(r2[j])), lo = fmin(lo, r1[j]);
    }
    printf("%s L %u Lf %u: %zu coefficients, %zu readings, %zu active, %u rounds, working set %zu; "
           "refine vs dense readings %.2g of %.3g, min reading %.2g\n", family, L, Lf, n, m, s.active,
           rounds, s.working, diff, scale, lo);
    CHECK(s.active > 0, "%s: the problem has active readings", family);
    /* the same with the working set pruned whenever it holds more than 8 readings (every
     * round): the same optimum */
    rd.hold = 8;
    tw_nnqp_stats s2 = {0};
    double *xh = malloc(3 * n * sizeof *xh), dh = 0;
    CHECK(tw_nnqp_solve(n, H, g, &rd, xh, &s2, &e) == TW_OK, "%s held: %s", family, e.message);
    for (int c = 0; c < 3; c++) {
        for (size_t k = 0; k < n; k++) xc[k] = xh[3 * k + c];
        d_apply(&d, xc, r1);
        for (size_t k = 0; k < n; k++) xc[k] = xd[3 * k + c];
        d_apply(&d, xc, r2);
        for (size_t j = 0; j < m; j++) dh = fmax(dh, fabs(r1[j] - r2[j]));
    }
    CHECK(dh <= 1e-6 * scale, "%s: pruned working set vs not: readings %g of %g", family, dh, scale);
    printf("  pruned above 8: %u rounds (%u), largest working set %zu (%zu); readings agree to %.2g\n",
           s2.rounds, s.rounds, s2.working, s.working, dh);
    free(xh);
    /* both stop within 1e-9·scale of feasibility; the optimum moves by at most cond-times that
     * (cond(H) ≤ 4n², n ≤ 100 here; measured 1e-11): 1e-6 of the scale */
    CHECK(diff <= 1e-6 * scale, "%s: refine vs dense readings %g of %g", family, diff, scale);
    CHECK(lo >= -1e-12 * scale, "%s: refine's readings >= 0 after the phi0 shift (%g)", family, lo);
    free(idx), free(R), free(a), free(b), free(work), free(o), free(H), free(g), free(x), free(xd);
    free(r1), free(r2), free(xc);
    tw_synth_destroy(syn);
    tw_family_destroy(fam);
}

int main(void)
{
    uint64_t st = th_seed();
    test_brute(&st);
    test_kkt(&st);
    test_cone(&st);
    test_degenerate();
    test_refine_readings("haar", 2, 2, &st);
    test_refine_readings("coif2", 2, 4, &st);
    test_refine_readings("db4", 1, 4, &st);
    return th_finish("test_nnqp");
}
