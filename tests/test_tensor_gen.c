/* test_tensor_gen.c — the tensor generator against independent references:
 *   - Haar: every 2D entry for L <= 6 equals the closed form of the Haar tripling theorem
 *     (implemented here from the piecewise-constant functions), and the entry count equals
 *     the closed-form count (62,809 at L = 6);
 *   - 1D factor entries against brute-force quadrature of basis functions sampled by the
 *     cascade algorithm (synthesis and cascade written here), single and mixed triples;
 *     Σ c f g h for random f, g, h against the quadrature of the product;
 *   - orthonormality C[φ0][j][k] = δ_jk and symmetry for every built-in family;
 *   - pruned runs: kept/dropped counts and energies equal a brute-force split of the ε = 0
 *     entries; thread counts 1 and 2 give identical blocks;
 *   - mixed families (centroid placement): the cascade sampler places each slot at its own
 *     measured centroid; haar/coif2/coif2 and db2/sym4/coif1 at L = 5, projected texel data:
 *     Σ C f g h vs the texel sum of f g h (the plain placement is 30–50% off). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "precompute/tensor/generate_internal.h"
#include "tests/harness.h"
#include "tests/ref_cascade.h"
#include "tests/ref_factor.h"
#include "triwave/dwt.h"
#include "triwave/family.h"

/* ---- collecting sink -------------------------------------------------------------- */

typedef struct coll {
    size_t n, cap;        /* entries */
    uint32_t *idx;        /* 3 per entry */
    double *val;
    uint64_t *keys;       /* packed block key per entry */
    size_t blocks;        /* blocks received */
    uint64_t last_key;    /* for the order check */
    int order_ok;         /* 1 while keys strictly increase and entries are sorted */
    tw_prune_stats sum;   /* sum of block stats */
} coll;

/* Packs a block key as docs/FORMAT.md orders blocks (levels, then types). */
static uint64_t test_pack(const tw_tensor_block_key *k)
{
    return (uint64_t)k->dims << 48 | (uint64_t)k->level[0] << 40 | (uint64_t)k->level[1] << 32 |
           (uint64_t)k->level[2] << 24 | (uint64_t)k->type[0] << 16 | (uint64_t)k->type[1] << 8 |
           k->type[2];
}

/* Appends a block to the collector. */
static tw_result coll_sink(void *user, const tw_tensor_block_key *key, size_t n,
                           const uint32_t *idx, const double *value, const tw_prune_stats *st,
                           tw_error *err)
{
    (void)err;
    coll *c = user;
    uint64_t pk = test_pack(key);
    if (c->blocks && pk <= c->last_key) c->order_ok = 0;
    c->last_key = pk;
    c->blocks++;
    if (c->n + n > c->cap) {
        c->cap = (c->n + n) * 2 + 16;
        c->idx = realloc(c->idx, c->cap * 3 * sizeof *c->idx);
        c->val = realloc(c->val, c->cap * sizeof *c->val);
        c->keys = realloc(c->keys, c->cap * sizeof *c->keys);
    }
    for (size_t i = 0; i < n; i++) {
        if (i) {
            const uint32_t *a = idx + 3 * (i - 1), *b = idx + 3 * i;
            if (!(a[0] < b[0] || (a[0] == b[0] && (a[1] < b[1] ||
                                     (a[1] == b[1] && a[2] < b[2])))))
                c->order_ok = 0;
        }
        memcpy(c->idx + 3 * c->n, idx + 3 * i, 3 * sizeof *idx);
        c->val[c->n] = value[i];
        c->keys[c->n] = pk;
        c->n++;
    }
    c->sum.kept += st->kept;
    c->sum.dropped += st->dropped;
    c->sum.kept_energy += st->kept_energy;
    c->sum.dropped_energy += st->dropped_energy;
    if (st->max_dropped > c->sum.max_dropped) c->sum.max_dropped = st->max_dropped;
    c->sum.skipped += st->skipped;
    return TW_OK;
}

/* Frees a collector. */
static void coll_free(coll *c)
{
    free(c->idx);
    free(c->val);
    free(c->keys);
    memset(c, 0, sizeof *c);
}

/* Runs the generator for family names a,b,c; returns the result, filling *c and *s. */
static tw_result run_gen(const char *fa, const char *fb, const char *fc, unsigned L, double eps,
                         tw_tensor_form form, unsigned threads, coll *out, tw_gen_summary *s)
{
    tw_family *f[3] = {NULL, NULL, NULL};
    tw_error err;
    const char *nm[3] = {fa, fb, fc};
    for (int i = 0; i < 3; i++)
        if (tw_family_create(nm[i], &f[i], &err) != TW_OK) {
            fprintf(stderr, "family %s: %s\n", nm[i], err.message);
            return TW_ERR_NOT_FOUND;
        }
    tw_gen_job job;
    memset(&job, 0, sizeof job);
    for (int i = 0; i < 3; i++) {
        job.mask[i].h = tw_family_rec_lo(f[i]);
        job.mask[i].n = tw_family_length(f[i]);
    }
    job.levels = L;
    job.eps = eps;
    job.form = form;
    job.threads = threads;
    job.shard_count = 1;
    job.sink = coll_sink;
    job.sink_user = out;
    memset(out, 0, sizeof *out);
    out->order_ok = 1;
    tw_result r = tw_gen_run(&job, s, &err);
    if (r != TW_OK) fprintf(stderr, "generator: %s\n", err.message);
    for (int i = 0; i < 3; i++) tw_family_destroy(f[i]);
    return r;
}

/* ---- Haar closed form ------------------------------------------------------------- */

/* Decodes face index b at L into level, 2D type (1 ad, 2 da, 3 dd; 0 for b = 0), translates. */
static void haar_decode(unsigned L, uint32_t b, int *lev, int *type, uint32_t *tv, uint32_t *tu)
{
    uint32_t row = b >> L, col = b & ((1u << L) - 1);
    if (b == 0) {
        *lev = 0, *type = 0, *tv = 0, *tu = 0;
        return;
    }
    uint32_t m = row > col ? row : col;
    int l = 0;
    while ((2u << l) <= m) l++;
    uint32_t s = 1u << l;
    *lev = l;
    if (row < s) *type = 1, *tv = row, *tu = col - s;
    else if (col < s) *type = 2, *tv = row - s, *tu = col;
    else *type = 3, *tv = row - s, *tu = col - s;
}

/* Value of the 1D Haar function (0 φ, 1 ψ) at level l, translate t, at x in [0,1). */
static double haar1(int type, int l, uint32_t t, double x)
{
    double s = ldexp(1.0, l), y = x * s - t;
    if (y < 0 || y >= 1) return 0.0;
    double amp = sqrt(s);
    if (!type) return amp;
    return y < 0.5 ? amp : -amp;
}

/* Value of 2D Haar basis function b at (u, v). */
static double haar2(unsigned L, uint32_t b, double u, double v)
{
    int l, t;
    uint32_t tv, tu;
    haar_decode(L, b, &l, &t, &tv, &tu);
    if (b == 0) return 1.0;
    int vt = (t == 2 || t == 3), ut = (t == 1 || t == 3);
    return haar1(vt, l, tv, v) * haar1(ut, l, tu, u);
}

/* Closed-form C_ijk for i <= j <= k (Ng et al. 2004 tripling theorem). */
static double haar_closed(unsigned L, uint32_t i, uint32_t j, uint32_t k)
{
    uint32_t x[3] = {i, j, k};
    int lev[3], typ[3];
    uint32_t tv[3], tu[3];
    for (int q = 0; q < 3; q++) haar_decode(L, x[q], &lev[q], &typ[q], &tv[q], &tu[q]);
    int nphi = (i == 0) + (j == 0) + (k == 0);
    if (nphi == 3) return 1.0;
    if (nphi == 2) return 0.0;
    if (nphi == 1) return j == k ? 1.0 : 0.0; /* ∫ Ψ_j Ψ_k = δ */
    /* three wavelets: (a) same level & translate, three different types: 2^l */
    if (lev[0] == lev[1] && lev[1] == lev[2] && tv[0] == tv[1] && tv[1] == tv[2] &&
        tu[0] == tu[1] && tu[1] == tu[2] && typ[0] != typ[1] && typ[1] != typ[2] &&
        typ[0] != typ[2])
        return ldexp(1.0, lev[0]);
    /* (b) two equal wavelets, the third strictly coarser: its value on their support */
    for (int q = 0; q < 3; q++) {
        int a = (q + 1) % 3, b = (q + 2) % 3;
        if (x[a] != x[b] || lev[q] >= lev[a]) continue;
        double s = ldexp(1.0, -lev[a]);
        double u = (tu[a] + 0.5) * s, v = (tv[a] + 0.5) * s; /* centre of the support */
        return haar2(L, x[q], u, v);
    }
    return 0.0;
}

/* Counts closed-form nonzeros with i <= j <= k at L. */
static uint64_t haar_count(unsigned L)
{
    uint64_t c = 1 + (((uint64_t)1 << (2 * L)) - 1); /* (0,0,0) and (0,j,j) */
    for (unsigned l = 0; l < L; l++) c += ((uint64_t)3 << (2 * l)) * 3 * l + ((uint64_t)1 << (2 * l));
    return c;
}

static void test_haar(void)
{
    for (unsigned L = 1; L <= 6; L++) {
        coll c;
        tw_gen_summary s;
        if (run_gen("haar", "haar", "haar", L, 0.0, TW_TENSOR_MATERIALIZED, 2, &c, &s) != TW_OK) {
            CHECK(0, "haar L=%u failed", L);
            continue;
        }
        size_t bad = 0;
        double worst = 0.0;
        for (size_t e = 0; e < c.n; e++) {
            const uint32_t *x = c.idx + 3 * e;
            double want = haar_closed(L, x[0], x[1], x[2]);
            double d = fabs(c.val[e] - want);
            if (d > worst) worst = d;
            if (d > 1e-12 * fmax(1.0, fabs(want)) || want == 0.0) bad++;
        }
        printf("haar L=%u: %zu entries (closed form %llu), worst |C - closed form| %.2e, "
               "noise floor removed %llu values (max %.2e)\n",
               L, c.n, (unsigned long long)haar_count(L), worst, (unsigned long long)s.floored,
               s.max_floored);
        CHECK(bad == 0, "haar L=%u: %zu entries differ from the closed form", L, bad);
        CHECK(c.n == haar_count(L), "haar L=%u: %zu entries, closed form has %llu", L, c.n,
              (unsigned long long)haar_count(L));
        CHECK(c.order_ok, "haar L=%u: blocks or entries out of order", L);
        coll_free(&c);
    }
}

typedef struct fam3 {
    const char *name[3]; /* family names per slot */
} fam3;

/* Quadrature of 1D factor entries for a triple at L, Richardson over J0, J0+1, J0+2. */
static void test_quadrature(const fam3 *t, unsigned L, unsigned J0)
{
    tw_family *f[3];
    tw_error err;
    for (int s = 0; s < 3; s++)
        if (tw_family_create(t->name[s], &f[s], &err) != TW_OK) {
            CHECK(0, "family %s", t->name[s]);
            return;
        }
    tw_mask m[3];
    for (int s = 0; s < 3; s++) m[s].h = tw_family_rec_lo(f[s]), m[s].n = tw_family_length(f[s]);
    tw_factor1d fac;
    if (tw_factor1d_compute(m, L, 2, &fac, &err) != TW_OK) {
        CHECK(0, "factor tensor: %s", err.message);
        return;
    }
    long k10[3];
    centroid_offsets(m, k10);
    CHECK(fabs(fac.tau[0] - k10[1] / 1024.0) < 1e-15 && fabs(fac.tau[1] - k10[2] / 1024.0) < 1e-15,
          "%s,%s,%s: generator tau (%g, %g) vs measured (%g, %g)", t->name[0], t->name[1],
          t->name[2], fac.tau[0], fac.tau[1], k10[1] / 1024.0, k10[2] / 1024.0);
    /* functions tested per slot: (type, level, translate) */
    int sel[][3] = {{0, 0, 0}, {1, 0, 0}, {0, 2, 3}, {1, 1, 1}, {1, 3, 0}, {1, 3, 7}};
    const int ns = (int)(sizeof sel / sizeof sel[0]);
    size_t n = (size_t)1 << L;
    double *samp[3][3][6]; /* [grid][slot][function] */
    double *coef = malloc(n * sizeof *coef);
    for (int s = 0; s < 3; s++) {
        for (int q = 0; q < ns; q++) {
            factor_coeffs(m[s].h, m[s].n, L, sel[q][0], (unsigned)sel[q][1], (uint32_t)sel[q][2],
                          coef);
            for (unsigned g = 0; g < 3; g++) {
                double *phi = ref_cascade(m[s].h, m[s].n, J0 + g);
                samp[g][s][q] = sample(phi, m[s].n, L, J0 + g, coef, k10[s]);
                free(phi);
            }
        }
    }
    double worst = 0.0, d1 = 0.0, d2 = 0.0;
    static double q3[3][6][6][6];
    for (unsigned g = 0; g < 3; g++) {
        size_t M = (size_t)1 << (L + J0 + g);
        for (int a = 0; a < ns; a++)
            for (int b = 0; b < ns; b++)
                for (int c = 0; c < ns; c++) {
                    const double *x = samp[g][0][a], *y = samp[g][1][b], *z = samp[g][2][c];
                    double acc = 0.0;
                    for (size_t k = 0; k < M; k++) acc += x[k] * y[k] * z[k];
                    q3[g][a][b][c] = acc / (double)M;
                }
    }
    for (int a = 0; a < ns; a++)
        for (int b = 0; b < ns; b++)
            for (int c = 0; c < ns; c++) {
                d1 = fmax(d1, fabs(q3[1][a][b][c] - q3[0][a][b][c]));
                d2 = fmax(d2, fabs(q3[2][a][b][c] - q3[1][a][b][c]));
            }
    double ratio = d1 > 0 ? fmin(d2 / d1, 0.9) : 0.0;
    for (int a = 0; a < ns; a++)
        for (int b = 0; b < ns; b++)
            for (int c = 0; c < ns; c++) {
                double ref = q3[2][a][b][c] + (q3[2][a][b][c] - q3[1][a][b][c]) * ratio / (1 - ratio);
                size_t fi = tw_factor_index((unsigned)sel[a][1], (unsigned)sel[a][0], (size_t)sel[a][2]);
                size_t gi = tw_factor_index((unsigned)sel[b][1], (unsigned)sel[b][0], (size_t)sel[b][2]);
                size_t hi = tw_factor_index((unsigned)sel[c][1], (unsigned)sel[c][0], (size_t)sel[c][2]);
                double got = fac.c[(fi * fac.F + gi) * fac.F + hi];
                worst = fmax(worst, fabs(got - ref));
            }
    printf("quadrature %s,%s,%s L=%u (tau %.6f, %.6f): %d^3 entries, max |C - cascade| = %.2e "
           "(grid step %.1e)\n",
           t->name[0], t->name[1], t->name[2], L, k10[1] / 1024.0, k10[2] / 1024.0, ns, worst, d2);
    CHECK(worst < 1e-9, "%s,%s,%s: 1D entries differ from quadrature by %g", t->name[0],
          t->name[1], t->name[2], worst);
    /* Σ c a b c over the orthonormal full-depth subset vs quadrature of random products */
    uint64_t st = th_seed();
    double *rc[3], *rs[3][3];
    size_t *bidx = malloc(n * sizeof *bidx);
    bidx[0] = tw_factor_index(0, 0, 0);
    for (unsigned l = 0, p = 1; l < L; l++)
        for (size_t tt = 0; tt < ((size_t)1 << l); tt++) bidx[p++] = tw_factor_index(l, 1, tt);
    for (int s = 0; s < 3; s++) {
        rc[s] = malloc(n * sizeof(double));
        double *fin = calloc(n, sizeof(double)), *tmp = malloc(n * sizeof(double));
        for (size_t b = 0; b < n; b++) {
            rc[s][b] = 2.0 * th_rand_unit(&st) - 1.0;
            unsigned lv = 0;
            uint32_t tt = 0;
            int ty = 0;
            if (b) {
                while ((2u << lv) <= b) lv++;
                ty = 1;
                tt = (uint32_t)(b - (1u << lv));
            }
            factor_coeffs(m[s].h, m[s].n, L, ty, lv, tt, tmp);
            for (size_t x = 0; x < n; x++) fin[x] += rc[s][b] * tmp[x];
        }
        for (unsigned g = 0; g < 3; g++) {
            double *phi = ref_cascade(m[s].h, m[s].n, J0 + g);
            rs[g][s] = sample(phi, m[s].n, L, J0 + g, fin, k10[s]);
            free(phi);
        }
        free(fin);
        free(tmp);
    }
    double sumc = 0.0;
    for (size_t a = 0; a < n; a++)
        for (size_t b = 0; b < n; b++)
            for (size_t c = 0; c < n; c++)
                sumc += fac.c[(bidx[a] * fac.F + bidx[b]) * fac.F + bidx[c]] * rc[0][a] * rc[1][b] * rc[2][c];
    double qg[3];
    for (unsigned g = 0; g < 3; g++) {
        size_t M = (size_t)1 << (L + J0 + g);
        double acc = 0.0;
        for (size_t k = 0; k < M; k++) acc += rs[g][0][k] * rs[g][1][k] * rs[g][2][k];
        qg[g] = acc / (double)M;
    }
    double quad = qg[2] + (qg[2] - qg[1]) * ratio / (1 - ratio);
    printf("  sum C f g h = %.12f, quadrature %.12f\n", sumc, quad);
    CHECK(fabs(sumc - quad) < 1e-8 * fmax(1.0, fabs(quad)),
          "%s,%s,%s: sum C f g h %.15g vs quadrature %.15g", t->name[0], t->name[1], t->name[2],
          sumc, quad);
    for (int s = 0; s < 3; s++) {
        free(rc[s]);
        for (unsigned g = 0; g < 3; g++) free(rs[g][s]);
        for (int q = 0; q < ns; q++)
            for (unsigned g = 0; g < 3; g++) free(samp[g][s][q]);
        tw_family_destroy(f[s]);
    }
    free(bidx);
    free(coef);
    tw_factor1d_free(&fac);
}

/* ---- physical check: Σ C f g h of projected texel data vs the texel sum of f g h -------- */

/* Fraction of [x0, x1) covered by [lo, hi). */
static double cover(double x0, double x1, double lo, double hi)
{
    double a = fmax(x0, lo), b = fmin(x1, hi);
    return b > a ? (b - a) / (x1 - x0) : 0.0;
}

/* Σ_ijk C_ijk F_i G_j H_k with the 2D tensor C = c(v-factors)·c(u-factors) of the 1D tensor
 * fac (same masks on both axes) and 2D coefficient arrays p[3] (PyWavelets layout). */
static double tensor_contract(const tw_factor1d *fac, unsigned L, double *const p[3])
{
    size_t n = (size_t)1 << L, F = fac->F;
    double *hat[3], *A = calloc(F * F * F, sizeof *A), *B = calloc(F * F * F, sizeof *B);
    for (int s = 0; s < 3; s++) {
        hat[s] = calloc(F * F, sizeof(double));
        for (uint32_t b = 0; b < n * n; b++) {
            int lev, typ;
            uint32_t tv, tu;
            haar_decode(L, b, &lev, &typ, &tv, &tu);
            int vt = (typ == 2 || typ == 3), ut = (typ == 1 || typ == 3);
            size_t fv = tw_factor_index((unsigned)lev, (unsigned)vt, tv);
            size_t fu = tw_factor_index((unsigned)lev, (unsigned)ut, tu);
            hat[s][fv * F + fu] = p[s][b];
        }
    }
    const double *c = fac->c;
    /* A[fv][gu][hu] = Σ_fu hat0[fv][fu] c[fu][gu][hu] */
    for (size_t fv = 0; fv < F; fv++)
        for (size_t fu = 0; fu < F; fu++) {
            double w = hat[0][fv * F + fu];
            if (w == 0.0) continue;
            for (size_t gh = 0; gh < F * F; gh++) A[fv * F * F + gh] += w * c[fu * F * F + gh];
        }
    /* B[fv][gv][hu] = Σ_gu hat1[gv][gu] A[fv][gu][hu] */
    for (size_t fv = 0; fv < F; fv++)
        for (size_t gv = 0; gv < F; gv++)
            for (size_t gu = 0; gu < F; gu++) {
                double w = hat[1][gv * F + gu];
                if (w == 0.0) continue;
                for (size_t hu = 0; hu < F; hu++)
                    B[(fv * F + gv) * F + hu] += w * A[(fv * F + gu) * F + hu];
            }
    /* Σ c[fv][gv][hv] Σ_hu hat2[hv][hu] B[fv][gv][hu] */
    double sum = 0.0;
    for (size_t fg = 0; fg < F * F; fg++)
        for (size_t hv = 0; hv < F; hv++) {
            double t = 0.0;
            for (size_t hu = 0; hu < F; hu++) t += hat[2][hv * F + hu] * B[fg * F + hu];
            sum += c[fg * F + hv] * t;
        }
    for (int s = 0; s < 3; s++) free(hat[s]);
    free(A);
    free(B);
    return sum;
}

/* A box occluder (texel coverage) in slot 1, Gaussian bumps (texel-centre samples) in slots
 * 2 and 3, all well inside one face at L = 5: the tensor's Σ C f g h of the projections must
 * match the texel sum (1/N²) Σ f g h to `tol` relative; the plain placement (every family
 * at φ(2^L u − x)) is computed too and must be worse by more than 10×. */
static void test_physical(const char *fa, const char *fb, const char *fc, double tol)
{
    const unsigned L = 5;
    const size_t n = (size_t)1 << L;
    const char *nm[3] = {fa, fb, fc};
    tw_family *f[3];
    tw_error err;
    tw_mask m[3];
    for (int s = 0; s < 3; s++) {
        if (tw_family_create(nm[s], &f[s], &err) != TW_OK) {
            CHECK(0, "family %s", nm[s]);
            return;
        }
        m[s].h = tw_family_rec_lo(f[s]), m[s].n = tw_family_length(f[s]);
    }
    double *p[3], *wk = malloc(tw_dwt_work_size(L) * sizeof *wk), ref = 0.0;
    for (int s = 0; s < 3; s++) p[s] = malloc(n * n * sizeof(double));
    for (size_t y = 0; y < n; y++)
        for (size_t x = 0; x < n; x++) {
            double u0 = (double)x / n, u1 = (double)(x + 1) / n, v0 = (double)y / n,
                   v1 = (double)(y + 1) / n, u = (x + 0.5) / n, v = (y + 0.5) / n;
            double box = cover(u0, u1, 0.305, 0.617) * cover(v0, v1, 0.352, 0.708);
            double du = u - 0.46, dv = v - 0.53, eu = u - 0.56, ev = v - 0.44;
            double g = exp(-(du * du + dv * dv) / (2 * 0.09 * 0.09));
            double h = 0.3 + exp(-(eu * eu + 0.5 * ev * ev) / (2 * 0.1 * 0.1)) *
                                 (1.0 + 0.5 * sin(9.0 * u + 4.0 * v));
            h *= exp(-(pow(u - 0.5, 8) + pow(v - 0.5, 8)) * 2000.0); /* fades out before the edges */
            p[0][y * n + x] = box, p[1][y * n + x] = g, p[2][y * n + x] = h;
            ref += box * g * h;
        }
    ref /= (double)(n * n);
    for (int s = 0; s < 3; s++) tw_dwt2_project(f[s], p[s], L, wk);
    tw_factor1d cen, old;
    if (tw_factor1d_compute(m, L, 2, &cen, &err) != TW_OK ||
        tw_factor1d_compute_placed(m, L, 2, 0, 0, &old, &err) != TW_OK) {
        CHECK(0, "factor tensor %s,%s,%s: %s", fa, fb, fc, err.message);
        return;
    }
    double got = tensor_contract(&cen, L, p), got_old = tensor_contract(&old, L, p);
    double e = fabs(got - ref) / fabs(ref), e_old = fabs(got_old - ref) / fabs(ref);
    printf("physical %s,%s,%s L=%u: texel sum %.9f, centroid placement %.9f (rel. error %.2e, "
           "tau %.4f %.4f), plain placement %.9f (rel. error %.2e)\n",
           fa, fb, fc, L, ref, got, e, cen.tau[0], cen.tau[1], got_old, e_old);
    CHECK(e < tol, "%s,%s,%s: centroid placement off by %.3g (tolerance %.1g)", fa, fb, fc, e, tol);
    CHECK(e_old > 10.0 * e, "%s,%s,%s: plain placement %.3g not worse than centroid %.3g", fa,
          fb, fc, e_old, e);
    tw_factor1d_free(&cen);
    tw_factor1d_free(&old);
    for (int s = 0; s < 3; s++) free(p[s]), tw_family_destroy(f[s]);
    free(wk);
}

/* ---- the frame transform agrees with tw_dwt1_forward (PyWavelets layout) at every depth -- */

static void test_frame_vs_dwt(void)
{
    const char *names[] = {"haar", "db2", "coif2", "sym4", "db6"};
    uint64_t st = 12345;
    for (int q = 0; q < 5; q++) {
        tw_family *f;
        tw_error err;
        if (tw_family_create(names[q], &f, &err) != TW_OK) {
            CHECK(0, "%s", names[q]);
            continue;
        }
        tw_mask m = {tw_family_rec_lo(f), tw_family_length(f)};
        for (unsigned L = 1; L <= 6; L++) {
            size_t n = (size_t)1 << L, F = 2 * n - 2;
            double *x = malloc(n * sizeof *x), *y = malloc(n * sizeof *y),
                   *fr = malloc(F * sizeof *fr),
                   *dw = malloc(tw_dwt_work_size(L) * sizeof *dw);
            for (size_t i = 0; i < n; i++) x[i] = th_rand_unit(&st) - 0.5;
            tw_factor_frame(&m, L, x, fr);
            double worst = 0.0;
            for (unsigned d = 1; d <= L; d++) {
                memcpy(y, x, n * sizeof *y);
                if (tw_dwt1_forward(f, y, L, d, dw) != TW_OK) {
                    CHECK(0, "dwt1 %s L=%u d=%u", names[q], L, d);
                    continue;
                }
                size_t na = (size_t)1 << (L - d);
                for (size_t t = 0; t < na; t++)
                    worst = fmax(worst, fabs(y[t] - fr[tw_factor_index(L - d, 0, t)]));
                size_t at = na;
                for (unsigned k = d; k >= 1; k--) {
                    size_t nd = (size_t)1 << (L - k);
                    for (size_t t = 0; t < nd; t++)
                        worst = fmax(worst, fabs(y[at + t] - fr[tw_factor_index(L - k, 1, t)]));
                    at += nd;
                }
            }
            CHECK(worst < 1e-13, "%s L=%u: frame vs tw_dwt1_forward differ by %g", names[q], L, worst);
            free(x), free(y), free(fr), free(dw);
        }
        tw_family_destroy(f);
    }
}

/* ---- the 2D layout: inverse tw_dwt2 of a unit vector = v-factor ⊗ u-factor ------------ */

static void test_layout_2d(void)
{
    const unsigned L = 3;
    const size_t n = (size_t)1 << L;
    tw_family *f;
    tw_error err;
    if (tw_family_create("db3", &f, &err) != TW_OK) {
        CHECK(0, "db3");
        return;
    }
    const double *h = tw_family_rec_lo(f);
    size_t N = tw_family_length(f);
    double *a = malloc(n * n * sizeof *a), *wk = malloc(tw_dwt_work_size(L) * sizeof *wk),
           *v = malloc(n * sizeof *v), *u = malloc(n * sizeof *u);
    double worst = 0.0;
    for (uint32_t b = 0; b < n * n; b++) {
        memset(a, 0, n * n * sizeof *a);
        a[b] = 1.0;
        tw_dwt2_inverse(f, a, L, wk);
        int lev, typ;
        uint32_t tv, tu;
        haar_decode(L, b, &lev, &typ, &tv, &tu); /* layout decode, family independent */
        int vt = (typ == 2 || typ == 3), ut = (typ == 1 || typ == 3);
        factor_coeffs(h, N, L, vt, (unsigned)lev, tv, v);
        factor_coeffs(h, N, L, ut, (unsigned)lev, tu, u);
        for (size_t r = 0; r < n; r++)
            for (size_t c = 0; c < n; c++) worst = fmax(worst, fabs(a[r * n + c] - v[r] * u[c]));
    }
    CHECK(worst < 1e-13, "2D layout: inverse dwt2 differs from v (x) u by %g", worst);
    free(a), free(wk), free(v), free(u);
    tw_family_destroy(f);
}

/* ---- orthonormality and symmetry of every built-in family ------------------------- */

static void test_builtins(void)
{
    const unsigned L = 3;
    size_t nb = tw_family_builtin_count(), bad_fam = 0;
    for (size_t q = 0; q < nb; q++) {
        const char *name = tw_family_builtin_name(q);
        tw_family *f;
        tw_error err;
        if (tw_family_create(name, &f, &err) != TW_OK) {
            CHECK(0, "builtin %s: %s", name, err.message);
            continue;
        }
        tw_mask m[3];
        for (int s = 0; s < 3; s++) m[s].h = tw_family_rec_lo(f), m[s].n = tw_family_length(f);
        tw_factor1d fac;
        if (tw_factor1d_compute(m, L, 2, &fac, &err) != TW_OK) {
            CHECK(0, "builtin %s: %s", name, err.message);
            tw_family_destroy(f);
            continue;
        }
        size_t F = fac.F, n = (size_t)1 << L;
        size_t *bidx = malloc(n * sizeof *bidx);
        bidx[0] = tw_factor_index(0, 0, 0);
        for (unsigned l = 0, p = 1; l < L; l++)
            for (size_t t = 0; t < ((size_t)1 << l); t++) bidx[p++] = tw_factor_index(l, 1, t);
        double ortho = 0.0, sym = 0.0;
        for (size_t a = 0; a < n; a++)
            for (size_t b = 0; b < n; b++) {
                double v = fac.c[(bidx[0] * F + bidx[a]) * F + bidx[b]];
                ortho = fmax(ortho, fabs(v - (a == b ? 1.0 : 0.0)));
            }
        for (size_t x = 0; x < F; x++)
            for (size_t y = 0; y < F; y++)
                for (size_t z = 0; z < F; z++) {
                    double v = fac.c[(x * F + y) * F + z];
                    sym = fmax(sym, fabs(v - fac.c[(y * F + x) * F + z]));
                    sym = fmax(sym, fabs(v - fac.c[(x * F + z) * F + y]));
                    sym = fmax(sym, fabs(v - fac.c[(z * F + y) * F + x]));
                }
        /* the filters of the longest families are orthonormal only to ~1e-11 */
        if (ortho > 1e-10 || sym > 1e-12) {
            bad_fam++;
            fprintf(stderr, "FAIL %s: orthonormality error %g, symmetry error %g\n", name, ortho, sym);
        }
        free(bidx);
        tw_factor1d_free(&fac);
        tw_family_destroy(f);
    }
    printf("built-in families: %zu checked for C[phi0][j][k] = delta_jk and symmetry, %zu bad\n",
           nb, bad_fam);
    CHECK(nb >= 45 && bad_fam == 0, "%zu of %zu built-in families fail orthonormality/symmetry",
          bad_fam, nb);
}

/* ---- pruning against a brute-force split; thread independence --------------------- */

static void test_pruning(const char *fam, unsigned L, double eps)
{
    coll all, pr;
    tw_gen_summary s0, s1;
    if (run_gen(fam, fam, fam, L, 0.0, TW_TENSOR_MATERIALIZED, 2, &all, &s0) != TW_OK ||
        run_gen(fam, fam, fam, L, eps, TW_TENSOR_MATERIALIZED, 2, &pr, &s1) != TW_OK) {
        CHECK(0, "%s pruning runs failed", fam);
        return;
    }
    uint64_t kept = 0, dropped = 0;
    double ke = 0.0, de = 0.0, md = 0.0;
    for (size_t e = 0; e < all.n; e++) {
        double a = fabs(all.val[e]);
        if (a > eps) kept++, ke += a * a;
        else dropped++, de += a * a, md = fmax(md, a);
    }
    printf("prune %s L=%u eps=%g: kept %zu of %zu (brute force %llu), dropped energy %.6e "
           "(brute force %.6e), max dropped %.3e (%.3e), %u blocks skipped whole\n",
           fam, L, eps, pr.n, all.n, (unsigned long long)kept, pr.sum.dropped_energy, de,
           pr.sum.max_dropped, md, (unsigned)pr.sum.skipped);
    CHECK(pr.n == kept, "%s: kept %zu, brute force %llu", fam, pr.n, (unsigned long long)kept);
    CHECK(pr.sum.kept == kept && pr.sum.dropped == dropped, "%s: reported kept/dropped %llu/%llu",
          fam, (unsigned long long)pr.sum.kept, (unsigned long long)pr.sum.dropped);
    CHECK_NEAR(pr.sum.dropped_energy, de, 1e-9 * de + 1e-300, "%s dropped energy", fam);
    CHECK_NEAR(pr.sum.kept_energy, ke, 1e-12, "%s kept energy", fam);
    CHECK(pr.sum.max_dropped == md, "%s: max dropped %.17g vs %.17g", fam, pr.sum.max_dropped, md);
    CHECK(s0.total_2d.dropped == 0 && s0.total_2d.kept == all.n, "%s: eps=0 drops nothing", fam);
    /* every skipped block held nothing above eps: the kept entries all come from emitted
     * non-skipped blocks, and the eps=0 entries above eps are exactly the kept ones */
    size_t match = 0;
    for (size_t e = 0, f = 0; e < all.n && f < pr.n; e++) {
        if (!(fabs(all.val[e]) > eps)) continue;
        while (f < pr.n && (pr.keys[f] < all.keys[e] ||
                            (pr.keys[f] == all.keys[e] && memcmp(pr.idx + 3 * f, all.idx + 3 * e, 12) < 0)))
            f++;
        if (f < pr.n && pr.keys[f] == all.keys[e] && !memcmp(pr.idx + 3 * f, all.idx + 3 * e, 12) &&
            pr.val[f] == all.val[e])
            match++;
    }
    CHECK(match == kept, "%s: %zu of %llu kept entries identical to the eps=0 run", fam, match,
          (unsigned long long)kept);
    /* thread counts */
    coll one;
    tw_gen_summary s2;
    if (run_gen(fam, fam, fam, L, eps, TW_TENSOR_MATERIALIZED, 1, &one, &s2) == TW_OK) {
        CHECK(one.n == pr.n && !memcmp(one.idx, pr.idx, 12 * pr.n) &&
                  !memcmp(one.val, pr.val, 8 * pr.n),
              "%s: 1 and 2 threads differ", fam);
        coll_free(&one);
    }
    coll_free(&all);
    coll_free(&pr);
}

int main(void)
{
    test_haar();
    test_frame_vs_dwt();
    test_layout_2d();
    fam3 t1 = {{"db2", "db2", "db2"}}, t2 = {{"coif1", "coif1", "coif1"}},
         t3 = {{"sym4", "sym4", "sym4"}}, t4 = {{"db2", "coif1", "sym4"}},
         t5 = {{"haar", "coif2", "coif2"}};
    test_quadrature(&t1, 4, 13);
    test_quadrature(&t2, 4, 14);
    test_quadrature(&t3, 4, 10);
    test_quadrature(&t4, 4, 13);
    test_quadrature(&t5, 4, 15);
    test_physical("haar", "coif2", "coif2", 5e-3);
    test_physical("db2", "sym4", "coif1", 5e-3);
    test_builtins();
    test_pruning("db2", 4, 1e-3);
    test_pruning("coif1", 3, 1e-4);
    return th_finish("test_tensor_gen");
}
