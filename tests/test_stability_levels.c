/* test_stability_levels.c — issue 13 "levels and filters": the fast subset with asserted bounds.
 *   - the sparse 1D factor path (used above L = 7) against the dense path on every entry at
 *     L <= 6, single and mixed families, including db20/coif5 at L = 1, 2 (filter longer than
 *     the face), to a rounding bound derived from the computation (see dense_vs_sparse);
 *   - L = 1, 2 with db20 and coif5: every entry against brute-force quadrature of the
 *     periodized functions (cascade samples, tests/ref_factor.h, Richardson over three grids),
 *     and the orthonormality identity C[φ0][g][h] = δ_gh (white furnace: ∫ 1·g·h);
 *   - L = 8..10: sampled entries (coarse, fine and wrapping translates) against the same
 *     quadrature, and C[φ0][g][h] = δ_gh on the orthonormal set. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "precompute/tensor/factor_internal.h"
#include "tests/harness.h"
#include "tests/ref_cascade.h"
#include "tests/ref_factor.h"
#include "triwave/family.h"

/* Three families' masks (kept alive in f). */
typedef struct fam3 {
    tw_family *f[3];
    tw_mask m[3];
    char name[64];
} fam3;

/* Opens the families a, b, c; returns 0 or -1 (CHECK failed). */
static int fam_open(fam3 *t, const char *a, const char *b, const char *c)
{
    const char *nm[3] = {a, b, c};
    tw_error err;
    snprintf(t->name, sizeof t->name, "%s,%s,%s", a, b, c);
    for (int s = 0; s < 3; s++) {
        if (tw_family_create(nm[s], &t->f[s], &err) != TW_OK) {
            CHECK(0, "family %s: %s", nm[s], err.message);
            return -1;
        }
        t->m[s].h = tw_family_rec_lo(t->f[s]);
        t->m[s].n = tw_family_length(t->f[s]);
    }
    return 0;
}

static void fam_close(fam3 *t)
{
    for (int s = 0; s < 3; s++) tw_family_destroy(t->f[s]);
}

/* Returns the value of frame triple (f, g, h) in the sparse tensor (0 when absent). */
static double sparse_get(const tw_factor_sparse *sp, size_t f, size_t g, size_t h)
{
    size_t fr[3] = {f, g, h}, o = 0;
    uint32_t t[3];
    for (int q = 0; q < 3; q++) {
        unsigned l = 0;
        while (tw_factor_index(l + 1, 0, 0) <= fr[q]) l++;
        unsigned ty = fr[q] >= tw_factor_index(l, 1, 0);
        t[q] = (uint32_t)(fr[q] - tw_factor_index(l, ty, 0));
        o = o * sp->D + 2 * l + ty;
    }
    uint32_t key = tw_factor_tp(t[0], t[1], t[2]);
    const uint32_t *tp = sp->tp[o];
    size_t lo = 0, hi = sp->n[o];
    while (lo < hi) { /* entries ascending by tp */
        size_t mid = (lo + hi) / 2;
        if (tp[mid] < key) lo = mid + 1;
        else hi = mid;
    }
    return (lo < sp->n[o] && tp[lo] == key) ? sp->v[o][lo] : 0.0;
}

/* Returns the level of frame index f. */
static unsigned level_of(size_t f)
{
    unsigned l = 0;
    while (tw_factor_index(l + 1, 0, 0) <= f) l++;
    return l;
}

/* Every entry of the sparse path against the dense path.  Bound, per entry: both paths sum
 * the same products w_f[x] w_g[y] w_h[z] Q[x,y,z] in chains of at most K = 2^L + 3·L·N + 3
 * operations (the axis-1 sum over x, L filter steps of N taps per axis), so each is within
 * γ_K·S of the exact value with S = Σ|terms| <= A_f·A_g·A_h·max|Q|, where A = ‖h‖₁^(L−l) is
 * the absolute weight of a level-l frame output over the finest inputs.  The difference is
 * at most 2γ_K·S; an entry kept by one path's noise floor only must be below that floor
 * plus the bound. */
static void dense_vs_sparse(const char *a, const char *b, const char *c, unsigned L)
{
    fam3 t;
    if (fam_open(&t, a, b, c)) return;
    tw_error err;
    tw_factor1d d;
    tw_factor_sparse sp;
    if (tw_factor1d_compute(t.m, L, 2, &d, &err) != TW_OK) {
        CHECK(0, "%s L=%u dense: %s", t.name, L, err.message);
        fam_close(&t);
        return;
    }
    if (tw_factor_sparse_compute(t.m, L, 2, NULL, UINT64_MAX, &sp, &err) != TW_OK) {
        CHECK(0, "%s L=%u sparse: %s", t.name, L, err.message);
        tw_factor1d_free(&d);
        fam_close(&t);
        return;
    }
    double *q2 = NULL, res, tau[2], qmax = 0.0;
    long k2, k3;
    tw_placement_tau(t.m, &k2, &k3);
    if (tw_factor_q2(t.m, L, k2, k3, &q2, &res, tau, &err) == TW_OK)
        for (size_t i = 0; i < ((size_t)1 << (2 * L)); i++) qmax = fmax(qmax, fabs(q2[i]));
    free(q2);
    size_t Nmax = 0;
    double h1[3];
    for (int s = 0; s < 3; s++) {
        h1[s] = 0.0;
        for (size_t k = 0; k < t.m[s].n; k++) h1[s] += fabs(t.m[s].h[k]);
        if (t.m[s].n > Nmax) Nmax = t.m[s].n;
    }
    const double u = ldexp(1.0, -53), K = ldexp(1.0, (int)L) + 3.0 * L * (double)Nmax + 3.0;
    const double gam = K * u / (1 - K * u);
    const size_t F = d.F;
    uint64_t bad = 0, nz_d = 0;
    double worst = 0.0, worst_ratio = 0.0, fl = fmax(d.floor, sp.floor);
    for (size_t f = 0; f < F; f++)
        for (size_t g = 0; g < F; g++)
            for (size_t h = 0; h < F; h++) {
                double x = d.c[(f * F + g) * F + h], y = sparse_get(&sp, f, g, h);
                nz_d += x != 0.0;
                double S = pow(h1[0], L - level_of(f)) * pow(h1[1], L - level_of(g)) *
                           pow(h1[2], L - level_of(h)) * qmax;
                double bound = 2.0 * gam * S + ((x == 0.0) != (y == 0.0) ? fl : 0.0);
                double e = fabs(x - y);
                worst = fmax(worst, e);
                if (bound > 0) worst_ratio = fmax(worst_ratio, e / bound);
                if (e > bound) bad++;
            }
    printf("dense vs sparse %s L=%u: %llu dense nonzeros, %llu sparse, max |diff| %.2e "
           "(%.2g of the derived bound)\n",
           t.name, L, (unsigned long long)nz_d, (unsigned long long)sp.entries, worst, worst_ratio);
    CHECK(bad == 0, "%s L=%u: %llu entries differ beyond the rounding bound (max %g)", t.name, L,
          (unsigned long long)bad, worst);
    CHECK(fabs(d.max_abs - sp.max_abs) <= 2.0 * gam * d.max_abs * 1e3,
          "%s L=%u: max |c| %.17g vs %.17g", t.name, L, d.max_abs, sp.max_abs);
    /* determinism: one thread gives the same values */
    tw_factor_sparse one;
    if (tw_factor_sparse_compute(t.m, L, 1, NULL, UINT64_MAX, &one, &err) == TW_OK) {
        int same = one.entries == sp.entries;
        for (size_t o = 0; same && o < (size_t)sp.D * sp.D * sp.D; o++)
            same = one.n[o] == sp.n[o] &&
                   (!sp.n[o] || (!memcmp(one.tp[o], sp.tp[o], 4 * sp.n[o]) &&
                                 !memcmp(one.v[o], sp.v[o], 8 * sp.n[o]))); /* empty: NULL */
        CHECK(same, "%s L=%u: sparse path differs between 1 and 2 threads", t.name, L);
        tw_factor_sparse_free(&one);
    }
    tw_factor_sparse_free(&sp);
    tw_factor1d_free(&d);
    fam_close(&t);
}

/* Checks C[φ0][g][h] = δ_gh over the orthonormal set {φ0, every ψ} (slots 2 and 3 of one
 * family; φ0 periodized is the constant 1).  Exact up to rounding: bound 1e-12 (sums of
 * O(2^L·N) products of O(1) values, measured ~1e-14). */
static void white_furnace(const tw_factor_sparse *sp, const char *name)
{
    const unsigned L = sp->L;
    double worst = 0.0;
    size_t n = (size_t)1 << L;
    size_t *set = malloc(n * sizeof *set);
    set[0] = 0;
    for (unsigned l = 0, p = 1; l < L; l++)
        for (size_t t = 0; t < ((size_t)1 << l); t++) set[p++] = tw_factor_index(l, 1, t);
    /* every g, and h in a band around g plus a spread (the full n² is n = 1024 at L = 10) */
    for (size_t a = 0; a < n; a++)
        for (size_t b = 0; b < n; b++) {
            if (n > 64 && b != a && (b % 37) != (a % 37)) continue;
            double v = sparse_get(sp, 0, set[a], set[b]);
            worst = fmax(worst, fabs(v - (a == b ? 1.0 : 0.0)));
        }
    free(set);
    printf("white furnace %s L=%u: max |C[phi0][g][h] - delta| = %.2e\n", name, L, worst);
    CHECK(worst < 1e-12, "%s L=%u: C[phi0][g][h] off delta by %g", name, L, worst);
}

/* One function of a slot: (type, level, translate). */
typedef struct fsel {
    int type;
    unsigned level;
    uint32_t t;
} fsel;

/* Quadrature reference of the listed triples (Richardson over grids J0, J0+1, J0+2, as
 * test_tensor_gen does) against the sparse tensor.  Tolerance: 1e-9·max(1, |ref|) — the
 * reference's own accuracy at these grids (test_tensor_gen's bound), plus 10× the Richardson
 * correction when the extrapolation itself is larger (non-smooth db2). */
static void quadrature(const fam3 *t, const tw_factor_sparse *sp, unsigned J0, const fsel (*tri)[3],
                       int ntri)
{
    const unsigned L = sp->L;
    const size_t n = (size_t)1 << L;
    long k10[3];
    centroid_offsets(t->m, k10);
    double *coef = malloc(n * sizeof *coef), worst = 0.0, *phi[3][3];
    for (unsigned g = 0; g < 3; g++)
        for (int s = 0; s < 3; s++) phi[g][s] = ref_cascade(t->m[s].h, t->m[s].n, J0 + g);
    int bad = 0;
    for (int e = 0; e < ntri; e++) {
        double q[3];
        for (unsigned g = 0; g < 3; g++) {
            double *smp[3];
            for (int s = 0; s < 3; s++) {
                factor_coeffs(t->m[s].h, t->m[s].n, L, tri[e][s].type, tri[e][s].level,
                              tri[e][s].t, coef);
                smp[s] = sample(phi[g][s], t->m[s].n, L, J0 + g, coef, k10[s]);
            }
            size_t M = (size_t)1 << (L + J0 + g);
            double acc = 0.0;
            for (size_t k = 0; k < M; k++) acc += smp[0][k] * smp[1][k] * smp[2][k];
            q[g] = acc / (double)M;
            for (int s = 0; s < 3; s++) free(smp[s]);
        }
        double d1 = q[1] - q[0], d2 = q[2] - q[1];
        double r = fabs(d1) > 0 ? fmin(fabs(d2 / d1), 0.9) : 0.0;
        double ref = q[2] + d2 * r / (1 - r), corr = fabs(d2 * r / (1 - r));
        size_t fi[3];
        for (int s = 0; s < 3; s++)
            fi[s] = tw_factor_index(tri[e][s].level, (unsigned)tri[e][s].type, tri[e][s].t);
        double got = sparse_get(sp, fi[0], fi[1], fi[2]);
        double tol = 1e-9 * fmax(1.0, fabs(ref)) + 10.0 * corr;
        worst = fmax(worst, fabs(got - ref));
        if (!(fabs(got - ref) <= tol)) {
            bad++;
            printf("  %s L=%u (%d,%u,%u)(%d,%u,%u)(%d,%u,%u): %.15g vs quadrature %.15g\n", t->name,
                   L, tri[e][0].type, tri[e][0].level, tri[e][0].t, tri[e][1].type,
                   tri[e][1].level, tri[e][1].t, tri[e][2].type, tri[e][2].level, tri[e][2].t,
                   got, ref);
        }
    }
    printf("quadrature %s L=%u: %d sampled entries, max |C - quadrature| = %.2e\n", t->name, L,
           ntri, worst);
    CHECK(bad == 0, "%s L=%u: %d sampled entries off the quadrature", t->name, L, bad);
    for (unsigned g = 0; g < 3; g++)
        for (int s = 0; s < 3; s++) free(phi[g][s]);
    free(coef);
}

/* Every entry at L = 1, 2 of a long filter (wraps ~N/2^L times) against quadrature. */
static void short_face(const char *fam, unsigned L)
{
    fam3 t;
    if (fam_open(&t, fam, fam, fam)) return;
    tw_error err;
    tw_factor_sparse sp;
    if (tw_factor_sparse_compute(t.m, L, 2, NULL, UINT64_MAX, &sp, &err) != TW_OK) {
        CHECK(0, "%s L=%u: %s", fam, L, err.message);
        fam_close(&t);
        return;
    }
    fsel all[6];
    int nf = 0;
    for (unsigned l = 0; l < L; l++)
        for (int ty = 0; ty < 2; ty++)
            for (uint32_t tt = 0; tt < (1u << l); tt++) all[nf++] = (fsel){ty, l, tt};
    fsel(*tri)[3] = malloc((size_t)nf * nf * nf * sizeof *tri);
    int k = 0;
    for (int a = 0; a < nf; a++)
        for (int b = 0; b < nf; b++)
            for (int c = 0; c < nf; c++) tri[k][0] = all[a], tri[k][1] = all[b], tri[k][2] = all[c], k++;
    quadrature(&t, &sp, 10, (const fsel(*)[3])tri, k);
    white_furnace(&sp, t.name);
    free(tri);
    tw_factor_sparse_free(&sp);
    fam_close(&t);
}

/* Sampled entries at a high level L (coarse, fine, mixed levels, wrap-around translates). */
static void high_level(const char *fam, unsigned L, unsigned J0)
{
    fam3 t;
    if (fam_open(&t, fam, fam, fam)) return;
    tw_error err;
    tw_factor_sparse sp;
    if (tw_factor_sparse_compute(t.m, L, 2, NULL, UINT64_MAX, &sp, &err) != TW_OK) {
        CHECK(0, "%s L=%u: %s", fam, L, err.message);
        fam_close(&t);
        return;
    }
    const unsigned a = L - 1, b = L - 2;
    const uint32_t ta = 3u << (L - 3), tb = 3u << (L - 4); /* both near u = 3/8 */
    const uint32_t last = (1u << a) - 1;
    const fsel tri[][3] = {
        {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}},
        {{0, 0, 0}, {1, a, ta}, {1, a, ta}},
        {{1, a, ta}, {1, a, ta}, {1, a, ta}},
        {{0, a, ta}, {1, a, ta}, {0, a, ta + 1}},
        {{1, b, tb}, {1, a, ta}, {1, a, ta + 1}},
        {{1, 3, 3}, {1, b, tb}, {1, a, ta}},
        {{1, a, last}, {1, a, 0}, {0, a, last}},   /* wraps around the face */
        {{1, 0, 0}, {1, a, last}, {1, b, (1u << b) - 1}},
    };
    quadrature(&t, &sp, J0, tri, (int)(sizeof tri / sizeof tri[0]));
    white_furnace(&sp, t.name);
    tw_factor_sparse_free(&sp);
    fam_close(&t);
}

int main(void)
{
    dense_vs_sparse("haar", "haar", "haar", 6);
    dense_vs_sparse("db2", "db2", "db2", 5);
    dense_vs_sparse("coif2", "coif2", "coif2", 5);
    dense_vs_sparse("db20", "db20", "db20", 1);
    dense_vs_sparse("db20", "db20", "db20", 2);
    dense_vs_sparse("coif5", "coif5", "coif5", 1);
    dense_vs_sparse("coif5", "coif5", "coif5", 2);
    dense_vs_sparse("db20", "db20", "db20", 4);
    dense_vs_sparse("haar", "coif2", "coif2", 4);
    dense_vs_sparse("db2", "coif1", "sym4", 4);
    short_face("db20", 1);
    short_face("db20", 2);
    short_face("coif5", 1);
    short_face("coif5", 2);
    high_level("haar", 10, 10);
    high_level("db2", 9, 10);
    high_level("coif2", 8, 10);
    return th_finish("test_stability_levels");
}
