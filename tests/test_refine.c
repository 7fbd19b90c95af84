/* test_refine.c — the inverse problem's columns and the refinement against independent
 * references: brute-force quadrature of cascade-sampled basis functions (tensor columns),
 * the Haar closed form against a generated Haar tensor, the forward render with unit lights,
 * recovery of a light inside the span, the rank test against LAPACKE dgesvd of the full
 * matrix, Tikhonov's GCV against a closed-form SVD computation, the non-negative solve, and
 * thread-count independence.  Tensors come from the generator library (exact, ε = 0). */
#include "tests/harness.h"

#include <cblas.h>
#include <lapacke.h>
#include <unistd.h>

#include "tests/ref_cascade.h"
#include "tests/render_tensor_util.h"
#include "solver/render/bilinear_internal.h"
#include "solver/render/haar_internal.h"
#include "solver/refine/rank_internal.h"
#include "solver/refine/refine_internal.h"
#include "triwave/basis.h"
#include "triwave/dwt.h"

/* ---- a synthetic system ------------------------------------------------------------- */

/* V rows, ρ̃ rows per view and observations over one domain. */
typedef struct sys {
    tw_domain dom;      /* domain */
    size_t count;       /* faces·N² */
    size_t verts;       /* vertices */
    unsigned views;     /* views */
    tw_csr v;           /* V rows */
    tw_csr rho[4];      /* ρ̃ rows per view */
    const tw_csr *rp[4];/* pointers for the description */
    tw_obs obs;         /* observations */
    int rows_done_calls;/* calls of the rows_done hook (test_rows_done) */
} sys;

/* Builds a system on the cube at level L: verts vertices, `views` views, rows of nv / nr
 * entries, one observation per (vertex, view) with random RGB. */
static sys sys_make(unsigned L, size_t verts, unsigned views, size_t nv, size_t nr, uint64_t *st)
{
    sys s;
    memset(&s, 0, sizeof s);
    tw_domain_init(&s.dom, TW_DOMAIN_CUBE, L);
    s.count = tw_domain_texels(&s.dom);
    s.verts = verts;
    s.views = views;
    random_rows(&s.v, verts, nv, s.count, L, st);
    for (unsigned w = 0; w < views; w++) {
        random_rows(&s.rho[w], verts, nr, s.count, L, st);
        s.rp[w] = &s.rho[w];
    }
    size_t m = verts * views;
    s.obs.count = s.obs.cap = m;
    s.obs.vertex = malloc(m * sizeof *s.obs.vertex);
    s.obs.view = malloc(m * sizeof *s.obs.view);
    s.obs.rgb = malloc(3 * m * sizeof *s.obs.rgb);
    for (size_t x = 0; x < m; x++) {
        s.obs.view[x] = (uint32_t)(x / verts);
        s.obs.vertex[x] = (uint32_t)(x % verts);
        for (int c = 0; c < 3; c++) s.obs.rgb[3 * x + c] = th_rand_unit(st);
    }
    return s;
}

/* Frees a system (its observation arrays were malloc'd here). */
static void sys_free(sys *s)
{
    tw_csr_free(&s->v);
    for (unsigned w = 0; w < s->views; w++) tw_csr_free(&s->rho[w]);
    free(s->obs.vertex), free(s->obs.view), free(s->obs.rgb);
}

/* Creates a column builder for s through tensor t (NULL: Haar closed form). */
static tw_colsrc *sys_colsrc(sys *s, tw_tensor *t, unsigned threads, size_t cap)
{
    for (unsigned w = 0; w < s->views; w++) s->rp[w] = &s->rho[w];
    tw_system_desc d = {.dom = s->dom, .v = &s->v, .rho = s->rp, .views = s->views,
                        .obs = &s->obs, .tensor = t, .eps = 0, .cap_bytes = cap,
                        .threads = threads};
    tw_colsrc *cs = NULL;
    tw_error err;
    tw_result r = tw_colsrc_create(&d, &cs, &err);
    CHECK(r == TW_OK, "colsrc_create: %s", err.message);
    return cs;
}

/* Returns all columns (count × faces·N², column-major) of cs, malloc'd. */
static double *all_columns(tw_colsrc *cs, size_t count, size_t n)
{
    uint32_t *j = malloc(n * sizeof *j);
    for (size_t p = 0; p < n; p++) j[p] = (uint32_t)p;
    double *cols = malloc(n * count * sizeof *cols);
    tw_error err;
    tw_result r = tw_colsrc_columns(cs, j, n, cols, &err);
    CHECK(r == TW_OK, "columns: %s", err.message);
    free(j);
    return cols;
}

/* ---- (1) tensor columns against brute-force quadrature ------------------------------ */

/* The 1D functions of a full-depth face at level L: φ and ψ of levels 0..L−1, translates;
 * function q = 2·(2^l − 1 + t) + kind. */
static size_t fn1_index(unsigned l, unsigned kind, uint64_t t)
{
    return 2 * (((size_t)1 << l) - 1 + (size_t)t) + kind;
}

/* Samples u ↦ Σ_x coef[x] 2^{L/2} φ(2^L u − x) (periodized) at u = k/2^(L+J) shifted by
 * `shift` fine samples (the centroid placement), from cascade samples phi of a filter of
 * N taps. */
static double *sample_fn(const double *phi, size_t N, unsigned L, unsigned J, const double *coef,
                         long shift)
{
    size_t M = (size_t)1 << (L + J), per = (size_t)1 << J, len = (N - 1) * per + 1;
    double *f = calloc(M, sizeof *f), amp = sqrt(ldexp(1.0, (int)L));
    long Ml = (long)M;
    size_t o = (size_t)(((shift % Ml) + Ml) % Ml);
    for (size_t x = 0; x < ((size_t)1 << L); x++) {
        if (coef[x] == 0.0) continue;
        for (size_t i = 0; i < len; i++) f[(x * per + i + o) % M] += amp * coef[x] * phi[i];
    }
    return f;
}

/* Returns the centroid offset c = Σ k h_k/√2 − ½ of a filter (CONVENTIONS.md). */
static double centroid(const tw_family *f)
{
    const double *h = tw_family_rec_lo(f);
    double m1 = 0;
    for (size_t k = 0; k < tw_family_length(f); k++) m1 += (double)k * h[k];
    return m1 / sqrt(2.0) - 0.5;
}

/* The 1D triple integrals Q[a][b][c] = ∫ f_a g_b h_c over the periodic unit interval for
 * every 1D function of the three families at level L: Riemann sums of cascade samples on
 * three dyadic grids 2^-(L+J0+g), extrapolated with the measured geometric ratio.  Slots
 * 1, 2 are sampled shifted by the placement offsets rounded to 2^-10 texel, as the
 * generator defines them.  Returns malloc'd F³ values, F = 2(2^L − 1). */
static double *triple_1d(tw_family *const fam[3], unsigned L, unsigned J0, size_t *Fout)
{
    size_t F = 2 * (((size_t)1 << L) - 1), n = (size_t)1 << L;
    double *q[3];
    double *smp[3][3]; /* [grid][slot] → F × M samples */
    long k10[3];
    for (int s = 0; s < 3; s++) k10[s] = lround((centroid(fam[0]) - centroid(fam[s])) * 1024.0);
    double *work = malloc(tw_dwt_work_size(L) * 8), *coef = malloc(n * sizeof *coef);
    for (unsigned g = 0; g < 3; g++) {
        unsigned J = J0 + g;
        size_t M = (size_t)1 << (L + J);
        for (int s = 0; s < 3; s++) {
            double *phi = ref_cascade(tw_family_rec_lo(fam[s]), tw_family_length(fam[s]), J);
            smp[g][s] = malloc(F * M * sizeof(double));
            for (unsigned l = 0; l < L; l++)
                for (unsigned kind = 0; kind < 2; kind++)
                    for (uint64_t t = 0; t < ((uint64_t)1 << l); t++) {
                        memset(coef, 0, n * sizeof *coef);
                        coef[kind ? ((size_t)1 << l) + t : t] = 1.0;
                        tw_dwt1_inverse(fam[s], coef, L, L - l, work);
                        double *f = sample_fn(phi, tw_family_length(fam[s]), L, J, coef,
                                              k10[s] * (1L << (J - 10)));
                        memcpy(smp[g][s] + fn1_index(l, kind, t) * M, f, M * sizeof *f);
                        free(f);
                    }
            free(phi);
        }
        q[g] = malloc(F * F * F * sizeof(double));
        for (size_t a = 0; a < F; a++)
            for (size_t b = 0; b < F; b++)
                for (size_t c = 0; c < F; c++) {
                    const double *x = smp[g][0] + a * M, *y = smp[g][1] + b * M,
                                 *z = smp[g][2] + c * M;
                    double acc = 0;
                    for (size_t k = 0; k < M; k++) acc += x[k] * y[k] * z[k];
                    q[g][(a * F + b) * F + c] = acc / (double)M;
                }
        for (int s = 0; s < 3; s++) free(smp[g][s]);
    }
    double d1 = 0, d2 = 0;
    for (size_t e = 0; e < F * F * F; e++) {
        d1 = fmax(d1, fabs(q[1][e] - q[0][e]));
        d2 = fmax(d2, fabs(q[2][e] - q[1][e]));
    }
    double ratio = d1 > 0 ? fmin(d2 / d1, 0.9) : 0.0;
    for (size_t e = 0; e < F * F * F; e++) q[2][e] += (q[2][e] - q[1][e]) * ratio / (1 - ratio);
    free(q[0]), free(q[1]), free(work), free(coef);
    *Fout = F;
    return q[2];
}

/* 1D function indices (v, u) of face index b at level L. */
static void fn2(unsigned L, uint32_t b, size_t *fv, size_t *fu)
{
    unsigned lev, type, vk, uk;
    uint64_t tv, tu;
    tw_basis2_decode(L, b, &lev, &type, &tv, &tu);
    tw_basis2_factors(type, &vk, &uk);
    *fv = fn1_index(lev, vk, tv);
    *fu = fn1_index(lev, uk, tu);
}

/* Tensor columns = Σ_ik V_i ρ̃_k ∫ Ψ_i Ψ_j Ψ_k by quadrature of the cascade-sampled 2D basis
 * functions (separable: the 2D Riemann sum on the tensor grid is the product of the 1D
 * sums), cube at L = 2, every light index, to 1e-9. */
static void test_columns_quadrature(const char *dir, const char *families, unsigned J0,
                                    uint64_t *st)
{
    const unsigned L = 2;
    char name[64];
    snprintf(name, sizeof name, "q-%s.twt", families);
    for (char *p = name; *p; p++)
        if (*p == ',') *p = '_';
    char *path = make_tensor(dir, name, families, L, TW_TENSOR_SEPARABLE);
    tw_tensor *t = NULL;
    if (!path || tw_tensor_open(path, NULL, &t, NULL) != TW_OK) {
        CHECK(0, "tensor %s", families);
        free(path);
        return;
    }
    tw_family *fam[3];
    for (int s = 0; s < 3; s++) tw_family_create(tw_family_name(tw_tensor_family(t, s)), &fam[s], NULL);
    size_t F;
    double *Q = triple_1d(fam, L, J0, &F);
    sys s = sys_make(L, 5, 2, 20, 20, st);
    tw_colsrc *cs = sys_colsrc(&s, t, 1, (size_t)64 << 20);
    size_t m = s.obs.count, n = s.count, n2 = 16;
    double *cols = cs ? all_columns(cs, m, n) : NULL, worst = 0;
    for (size_t x = 0; cols && x < m; x++) {
        const tw_csr *R = &s.rho[s.obs.view[x]];
        size_t vx = s.obs.vertex[x];
        for (size_t j = 0; j < n; j++) {
            double want = 0;
            size_t jv, ju;
            fn2(L, (uint32_t)(j % n2), &jv, &ju);
            for (uint64_t a = s.v.off[vx]; a < s.v.off[vx + 1]; a++)
                for (uint64_t c = R->off[vx]; c < R->off[vx + 1]; c++) {
                    if (s.v.idx[a] / n2 != j / n2 || R->idx[c] / n2 != j / n2) continue;
                    size_t iv, iu, kv, ku;
                    fn2(L, s.v.idx[a] % n2, &iv, &iu);
                    fn2(L, R->idx[c] % n2, &kv, &ku);
                    want += (double)s.v.val[a] * R->val[c] * Q[(iv * F + jv) * F + kv] *
                            Q[(iu * F + ju) * F + ku];
                }
            double got = cols[j * m + x];
            worst = fmax(worst, fabs(got - want));
            CHECK_NEAR(got, want, 1e-9, "%s: column %zu observation %zu vs quadrature", families, j, x);
        }
    }
    printf("%s: tensor columns vs cascade quadrature (L = 2, J = %u..%u): max |diff| = %.2e\n",
           families, J0, J0 + 2, worst);
    free(cols);
    free(Q);
    tw_colsrc_destroy(cs);
    sys_free(&s);
    for (int k = 0; k < 3; k++) tw_family_destroy(fam[k]);
    tw_tensor_release(t);
    unlink(path);
    free(path);
}

/* ---- (2) Haar closed form = tensor path with a Haar tensor ------------------------- */

static void test_haar_vs_tensor(const char *dir, uint64_t *st)
{
    const unsigned L = 3;
    sys s = sys_make(L, 30, 2, 40, 40, st);
    size_t m = s.obs.count, n = s.count;
    tw_colsrc *h = sys_colsrc(&s, NULL, 2, (size_t)64 << 20);
    double *want = h ? all_columns(h, m, n) : NULL;
    /* rows cached by the sparse top-down product (large cap) and recomputed per request by
     * dense transforms (a cap the cache cannot fit): two algorithms, one answer to rounding */
    tw_colsrc *h0 = sys_colsrc(&s, NULL, 1, 1024);
    double *nocache = h0 ? all_columns(h0, m, n) : NULL;
    size_t diff = 0;
    for (size_t e = 0; want && nocache && e < m * n; e++)
        diff += !(fabs(want[e] - nocache[e]) <= 1e-14 * fmax(1.0, fabs(nocache[e])));
    CHECK(want && nocache && diff == 0,
          "haar: sparse cached rows = dense per-request transforms to 1e-14 (%zu differ)", diff);
    free(nocache);
    tw_colsrc_destroy(h0);
    const tw_tensor_form forms[2] = {TW_TENSOR_SEPARABLE, TW_TENSOR_MATERIALIZED};
    for (int fi = 0; fi < 2 && want; fi++) {
        char *path = make_tensor(dir, fi ? "haar-m.twt" : "haar-s.twt", "haar", L, forms[fi]);
        tw_tensor *t = NULL;
        if (!path || tw_tensor_open(path, NULL, &t, NULL) != TW_OK) {
            CHECK(0, "haar tensor");
            free(path);
            continue;
        }
        /* a small cap forces the batch to be split: same numbers */
        size_t caps[2] = {(size_t)64 << 20, (size_t)96 << 10};
        for (int c = 0; c < 2; c++) {
            tw_colsrc *cs = sys_colsrc(&s, t, 1, caps[c]);
            double *got = cs ? all_columns(cs, m, n) : NULL, worst = 0;
            for (size_t e = 0; got && e < m * n; e++) {
                worst = fmax(worst, fabs(got[e] - want[e]));
                CHECK_NEAR(got[e], want[e], 1e-10, "haar closed form vs %s tensor (cap %zu) at %zu",
                           fi ? "materialized" : "separable", caps[c], e);
            }
            tw_colsrc_stats cst;
            if (cs) tw_colsrc_get_stats(cs, &cst);
            if (cs)
                printf("haar closed form vs %s tensor, cap %zu: max |diff| %.2e, blocks %llu of "
                       "%llu\n", fi ? "materialized" : "separable", caps[c], worst,
                       (unsigned long long)cst.blocks_read, (unsigned long long)cst.blocks_total);
            free(got);
            tw_colsrc_destroy(cs);
        }
        /* only the blocks of the requested slot-1 level are decoded: a level-2 request
         * reads fewer blocks than the whole file */
        tw_colsrc *cs = sys_colsrc(&s, t, 1, (size_t)64 << 20);
        uint32_t j[2] = {4 * 8 + 5, 64 + 7 * 8 + 6}; /* level-2 wavelets on faces 0 and 1 */
        double *two = malloc(2 * m * sizeof *two);
        CHECK(cs && tw_colsrc_columns(cs, j, 2, two, NULL) == TW_OK, "level-2 columns");
        tw_colsrc_stats cst;
        tw_colsrc_get_stats(cs, &cst);
        CHECK(cst.blocks_read > 0 && cst.blocks_read < cst.blocks_total,
              "a level-2 request decodes %llu of %llu blocks", (unsigned long long)cst.blocks_read,
              (unsigned long long)cst.blocks_total);
        for (size_t x = 0; x < m; x++)
            for (int p = 0; p < 2; p++)
                CHECK_NEAR(two[p * m + x], want[j[p] * m + x], 1e-10, "level-2 column %u", j[p]);
        uint32_t bad = (uint32_t)n;
        tw_error err;
        CHECK(tw_colsrc_columns(cs, &bad, 1, two, &err) == TW_ERR_INVALID_ARGUMENT &&
                  strstr(err.message, "384"),
              "index out of range refused: %s", err.message);
        /* built columns are kept: asking again (as the next frame of a sequence does) serves
         * the same bits without decoding a block */
        double *again = malloc(2 * m * sizeof *again);
        tw_colsrc_stats before, after;
        tw_colsrc_get_stats(cs, &before);
        CHECK(again && tw_colsrc_columns(cs, j, 2, again, NULL) == TW_OK, "columns again");
        tw_colsrc_get_stats(cs, &after);
        CHECK(again && !memcmp(again, two, 2 * m * sizeof *two), "kept columns: same bits");
        CHECK(after.columns_reused == before.columns_reused + 2 &&
                  after.blocks_read == before.blocks_read &&
                  after.bytes_decoded == before.bytes_decoded,
              "kept columns: %llu reused, %llu blocks read after %llu",
              (unsigned long long)(after.columns_reused - before.columns_reused),
              (unsigned long long)after.blocks_read, (unsigned long long)before.blocks_read);
        free(again);
        free(two);
        tw_colsrc_destroy(cs);
        tw_tensor_release(t);
        unlink(path);
        free(path);
    }
    free(want);
    tw_colsrc_destroy(h);
    sys_free(&s);
}

/* ---- (3) columns = the forward render under unit lights ---------------------------- */


/* rows_done hook of test_rows_done: counts its calls and frees the system's V and ρ̃ rows,
 * as twsolve refine does, so a later read of them would crash or read garbage. */
static void rows_done_free(void *user)
{
    sys *s = user;
    s->rows_done_calls++;
    tw_csr_free(&s->v);
    for (unsigned w = 0; w < s->views; w++) tw_csr_free(&s->rho[w]);
}

/* (1c) The Haar cache's rows_done hook: called once, after the first request has cached
 * every column; the rows freed then, every later request (all columns, twice) still equals
 * the dense per-request transforms computed before (1e-14, as in (1b)).  Without room for
 * the cache the hook is never called. */
static void test_rows_done(uint64_t *st)
{
    const unsigned L = 3;
    sys s = sys_make(L, 30, 2, 40, 40, st);
    size_t m = s.obs.count, n = s.count;
    tw_colsrc *h0 = sys_colsrc(&s, NULL, 1, 1024);
    double *want = h0 ? all_columns(h0, m, n) : NULL;
    tw_colsrc_destroy(h0);
    for (unsigned w = 0; w < s.views; w++) s.rp[w] = &s.rho[w];
    tw_system_desc d = {.dom = s.dom, .v = &s.v, .rho = s.rp, .views = s.views, .obs = &s.obs,
                        .cap_bytes = (size_t)64 << 20, .threads = 2,
                        .rows_done = rows_done_free, .rows_user = &s};
    tw_colsrc *h = NULL;
    tw_error err;
    CHECK(tw_colsrc_create(&d, &h, &err) == TW_OK, "rows_done: create: %s", err.message);
    uint32_t one = 5;
    double *col = malloc(m * sizeof *col);
    CHECK(h && tw_colsrc_columns(h, &one, 1, col, &err) == TW_OK, "rows_done: first request");
    CHECK(s.rows_done_calls == 1 && !s.v.off && !s.rho[0].off,
          "rows_done: called once after the first request (%d calls), rows freed",
          s.rows_done_calls);
    for (int pass = 0; pass < 2 && h && want; pass++) {
        double *got = all_columns(h, m, n);
        size_t diff = 0;
        for (size_t e = 0; e < m * n; e++)
            diff += !(fabs(got[e] - want[e]) <= 1e-14 * fmax(1.0, fabs(want[e])));
        CHECK(diff == 0, "rows_done: pass %d after the rows are freed = dense transforms "
              "(%zu differ)", pass, diff);
        free(got);
    }
    CHECK(s.rows_done_calls == 1, "rows_done: still one call (%d)", s.rows_done_calls);
    tw_colsrc_destroy(h);
    free(col);
    free(want);
    /* no room for the cache: never called, rows kept */
    sys s2 = sys_make(L, 30, 2, 40, 40, st);
    for (unsigned w = 0; w < s2.views; w++) s2.rp[w] = &s2.rho[w];
    d = (tw_system_desc){.dom = s2.dom, .v = &s2.v, .rho = s2.rp, .views = s2.views,
                         .obs = &s2.obs, .cap_bytes = 1024, .threads = 1,
                         .rows_done = rows_done_free, .rows_user = &s2};
    h = NULL;
    CHECK(tw_colsrc_create(&d, &h, &err) == TW_OK, "rows_done: create (small cap)");
    double *got = h ? all_columns(h, s2.obs.count, s2.count) : NULL;
    CHECK(got && s2.rows_done_calls == 0 && s2.v.off, "rows_done: not called without the cache "
          "(%d calls)", s2.rows_done_calls);
    free(got);
    tw_colsrc_destroy(h);
    sys_free(&s2);
    sys_free(&s);
}

/* Compares columns j0, j1, j2 with the forward path's render of the light that is 1 on
 * coefficient j_c in channel c (the tensor contraction + bilinear form, or the Haar tree). */
static void test_forward(const char *dir, const char *families, uint64_t *st)
{
    const unsigned L = 3;
    sys s = sys_make(L, 20, 2, 30, 30, st);
    size_t m = s.obs.count;
    char *path = NULL;
    tw_tensor *t = NULL;
    if (families) {
        path = make_tensor(dir, "fwd.twt", families, L, TW_TENSOR_SEPARABLE);
        if (!path || tw_tensor_open(path, NULL, &t, NULL) != TW_OK) {
            CHECK(0, "tensor %s", families);
            free(path);
            sys_free(&s);
            return;
        }
    }
    tw_colsrc *cs = sys_colsrc(&s, t, 1, (size_t)64 << 20);
    for (int rep = 0; cs && rep < 4; rep++) {
        uint32_t j[3];
        for (int c = 0; c < 3; c++) j[c] = (uint32_t)(th_rand_u64(st) % s.count);
        if (rep == 0) j[0] = 0, j[1] = 64, j[2] = 1; /* φ0 of two faces, a level-0 wavelet */
        double *cols = malloc(3 * m * sizeof *cols);
        CHECK(tw_colsrc_columns(cs, j, 3, cols, NULL) == TW_OK, "columns");
        tw_light light = {.dom = s.dom, .faces = 6, .side = 8, .count = s.count};
        light.coef = calloc(3 * s.count, sizeof *light.coef);
        for (int c = 0; c < 3; c++) light.coef[3 * j[c] + c] = 1.0;
        tw_contracted con;
        tw_haar_light hl;
        memset(&con, 0, sizeof con);
        memset(&hl, 0, sizeof hl);
        tw_haar_rows hv, hr[2];
        if (!t) { /* the tensor path is contracted per view below */
            tw_haar_prepare(&light, &hl, NULL);
            tw_haar_pack(&hl, &s.v, 1, &hv, NULL);
            for (unsigned w = 0; w < 2; w++) tw_haar_pack(&hl, &s.rho[w], 1, &hr[w], NULL);
        }
        double worst = 0;
        for (unsigned w = 0; w < 2; w++) {
            if (t) tw_contract_light(t, &light, &s.v, &s.rho[w], 0, (size_t)64 << 20, &con, NULL);
            for (size_t x = 0; x < m; x++) {
                if (s.obs.view[x] != w) continue;
                size_t v = s.obs.vertex[x];
                double out[3];
                if (t) {
                    const tw_csr *R = &s.rho[w];
                    tw_contracted_eval(&con, s.v.idx + s.v.off[v], s.v.val + s.v.off[v],
                                       s.v.off[v + 1] - s.v.off[v], R->idx + R->off[v],
                                       R->val + R->off[v], R->off[v + 1] - R->off[v], out);
                } else {
                    tw_haar_eval(&hl, &hv, &hr[w], v, out);
                }
                for (int c = 0; c < 3; c++) {
                    worst = fmax(worst, fabs(cols[c * m + x] - out[c]));
                    CHECK_NEAR(cols[c * m + x], out[c], 1e-12, "%s: column %u vs unit-light "
                               "render, observation %zu", families ? families : "haar closed form",
                               j[c], x);
                }
            }
            if (t) tw_contracted_free(&con);
        }
        if (!t) {
            tw_haar_rows_free(&hv);
            for (unsigned w = 0; w < 2; w++) tw_haar_rows_free(&hr[w]);
            tw_haar_free(&hl);
        }
        if (rep == 0)
            printf("%s: columns vs unit-light forward render: max |diff| %.2e\n",
                   families ? families : "haar closed form", worst);
        free(light.coef);
        free(cols);
    }
    tw_colsrc_destroy(cs);
    tw_tensor_release(t);
    if (path) unlink(path);
    free(path);
    sys_free(&s);
}

/* ---- refinement ------------------------------------------------------------------- */

/* Writes into s->obs.rgb the forward render (Haar tree, or the tensor contraction and the
 * bilinear form) of the light with coefficients coef (3 per domain-wide index), plus
 * Gaussian noise of standard deviation sigma (Box–Muller on the harness generator). */
static void forward_obs(sys *s, tw_tensor *t, const double *coef, double sigma, uint64_t *st)
{
    tw_light light = {.dom = s->dom, .faces = tw_domain_faces(&s->dom),
                      .side = tw_domain_side(&s->dom), .count = s->count};
    light.coef = malloc(3 * s->count * sizeof *light.coef);
    memcpy(light.coef, coef, 3 * s->count * sizeof *light.coef);
    tw_haar_light hl;
    tw_haar_rows hv, hr;
    if (!t) {
        tw_haar_prepare(&light, &hl, NULL);
        tw_haar_pack(&hl, &s->v, 1, &hv, NULL);
    }
    for (unsigned w = 0; w < s->views; w++) {
        tw_contracted con;
        if (t) tw_contract_light(t, &light, &s->v, &s->rho[w], 0, (size_t)64 << 20, &con, NULL);
        else tw_haar_pack(&hl, &s->rho[w], 1, &hr, NULL);
        for (size_t x = 0; x < s->obs.count; x++) {
            if (s->obs.view[x] != w) continue;
            size_t v = s->obs.vertex[x];
            const tw_csr *R = &s->rho[w];
            double *out = s->obs.rgb + 3 * x;
            if (t)
                tw_contracted_eval(&con, s->v.idx + s->v.off[v], s->v.val + s->v.off[v],
                                   s->v.off[v + 1] - s->v.off[v], R->idx + R->off[v],
                                   R->val + R->off[v], R->off[v + 1] - R->off[v], out);
            else
                tw_haar_eval(&hl, &hv, &hr, v, out);
        }
        if (t) tw_contracted_free(&con);
        else tw_haar_rows_free(&hr);
    }
    if (!t) {
        tw_haar_rows_free(&hv);
        tw_haar_free(&hl);
    }
    for (size_t e = 0; sigma > 0 && e < 3 * s->obs.count; e++) {
        double u1 = th_rand_unit(st), u2 = th_rand_unit(st);
        s->obs.rgb[e] += sigma * sqrt(-2 * log(1 - u1)) * cos(2 * M_PI * u2);
    }
    free(light.coef);
}

/* Default options of a test run. */
static tw_refine_opts opts_of(tw_refine_method m, unsigned max_level, double tau)
{
    return (tw_refine_opts){.method = m, .max_level = max_level, .rank_tol = tau,
                            .tol_rule = TW_TOL_FIXED, .noise_sigma = -1, .lambda = -1,
                            .threads = 1, .mem_cap = (size_t)512 << 20};
}

/* Runs a refinement and checks it succeeded. */
static int run_ok(tw_colsrc *cs, const tw_refine_opts *o, tw_refine_result *res, const char *what)
{
    tw_error err;
    tw_result r = tw_refine_run(cs, o, res, &err);
    CHECK(r == TW_OK, "%s: %s", what, r ? err.message : "");
    return r == TW_OK;
}

/* A random light on all coefficients up to node level `lev` (others 0), coarse-biased. */
static double *rand_light(const sys *s, unsigned lev, uint64_t *st)
{
    size_t N = tw_domain_side(&s->dom), n2 = N * N, side = (size_t)2 << lev;
    double *c = calloc(3 * s->count, sizeof *c);
    for (size_t j = 0; j < s->count; j++) {
        size_t b = j % n2, row = b / N, col = b % N;
        if (row >= side || col >= side) continue;
        double sc = b == 0 ? 2.0 : 1.0 / (1 + (double)(row > col ? row : col));
        for (int k = 0; k < 3; k++) c[3 * j + k] = sc * (2 * th_rand_unit(st) - 1) + (b == 0);
    }
    return c;
}

/* (4) Noise-free observations of a light in the span at max_level, well posed (many random
 * rows): the rank method keeps every coefficient and recovers them to 1e-6 relative;
 * magnitude with the same budget and full agree; 1 and 2 threads give identical bits (8). */
static void test_recovery(const char *dir, const char *families, uint64_t *st)
{
    const unsigned L = 3, maxl = 1;
    sys s = sys_make(L, 700, 2, 48, 48, st);
    char *path = NULL;
    tw_tensor *t = NULL;
    if (families) {
        path = make_tensor(dir, "rec.twt", families, L, TW_TENSOR_SEPARABLE);
        if (!path || tw_tensor_open(path, NULL, &t, NULL) != TW_OK) {
            CHECK(0, "tensor %s", families);
            free(path);
            sys_free(&s);
            return;
        }
    }
    const char *what = families ? families : "haar closed form";
    double *truth = rand_light(&s, maxl, st);
    forward_obs(&s, t, truth, 0, st);
    tw_colsrc *c1 = sys_colsrc(&s, t, 1, (size_t)64 << 20), *c2 = sys_colsrc(&s, t, 2, (size_t)64 << 20);
    tw_refine_opts o = opts_of(TW_REFINE_RANK, maxl, 1e-3);
    tw_refine_result r1, r2, rf;
    int ok1 = c1 && run_ok(c1, &o, &r1, "rank");
    o.mem_cap = (size_t)3 << 20; /* small: candidates offered in several batches */
    int ok2 = c2 && run_ok(c2, &o, &r2, "rank, 2 threads, small memory cap");
    if (ok1) {
        size_t want = 6 * ((size_t)4 << (2 * maxl));
        CHECK(r1.n == want, "%s: rank kept %zu of %zu coefficients", what, r1.n, want);
        double e2 = 0, n2 = 0;
        for (size_t a = 0; a < r1.n; a++)
            for (int c = 0; c < 3; c++) {
                double d = r1.coef[3 * a + c] - truth[3 * r1.index[a] + c];
                e2 += d * d;
                n2 += truth[3 * r1.index[a] + c] * truth[3 * r1.index[a] + c];
            }
        double rel = sqrt(e2 / n2);
        printf("%s: noise-free recovery, %zu coefficients, cond %.3g, relative error %.2e, "
               "residual %.2e, %zu steps\n", what, r1.n, r1.cond, rel, r1.residual, r1.steps);
        CHECK(rel < 1e-6, "%s: recovered coefficients off by %.3g relative", what, rel);
        CHECK(r1.steps == maxl + 2 && r1.trace[0].offered == 6 && r1.trace[1].offered == 18,
              "%s: steps %zu, offered %zu, %zu", what, r1.steps, r1.trace[0].offered,
              r1.trace[1].offered);
        for (size_t a = 1; a < r1.n; a++) CHECK(r1.index[a - 1] < r1.index[a], "indices ascending");
    }
    if (ok1 && ok2)
        CHECK(r1.n == r2.n && !memcmp(r1.index, r2.index, r1.n * sizeof *r1.index) &&
                  !memcmp(r1.coef, r2.coef, 3 * r1.n * sizeof *r1.coef),
              "%s: 1 thread / large cap and 2 threads / small cap give identical results", what);
    o = opts_of(TW_REFINE_FULL, maxl, 0);
    if (ok1 && run_ok(c1, &o, &rf, "full")) {
        double worst = 0;
        for (size_t a = 0; a < rf.n; a++)
            for (int c = 0; c < 3; c++)
                worst = fmax(worst, fabs(rf.coef[3 * a + c] - truth[3 * rf.index[a] + c]));
        CHECK(worst < 1e-8 && rf.n == r1.n, "%s: full least squares recovers the light (%.2e)",
              what, worst);
        tw_refine_result_free(&rf);
    }
    /* a warm start from the result's own tree offers its coefficients in step 0 and ends
     * with the same kept set in fewer steps */
    o = opts_of(TW_REFINE_RANK, maxl, 1e-3);
    o.warm = ok1 ? &r1 : NULL;
    tw_refine_result rw;
    if (ok1 && run_ok(c1, &o, &rw, "warm start")) {
        CHECK(rw.n == r1.n && !memcmp(rw.index, r1.index, r1.n * sizeof *r1.index) &&
                  rw.trace[0].offered == r1.n && rw.steps < r1.steps,
              "%s: warm start keeps the same %zu coefficients (%zu) in %zu steps (cold %zu)", what,
              r1.n, rw.n, rw.steps, r1.steps);
        tw_refine_result_free(&rw);
    }
    if (ok1) tw_refine_result_free(&r1);
    if (ok2) tw_refine_result_free(&r2);
    tw_colsrc_destroy(c1);
    tw_colsrc_destroy(c2);
    free(truth);
    tw_tensor_release(t);
    if (path) unlink(path);
    free(path);
    sys_free(&s);
}

/* (4b) The data method follows the data: noisy observations (σ 1 % of the φ0 term) of a
 * light supported on levels ≤ lev, every level to 2 offered, well posed (1,400 rows for
 * 384 unknowns).  The rank test alone keeps all 384 whatever the light; the data method
 * keeps the light's own 6·4^(lev+1) coefficients (each a signal ≫ σ) and few others: a
 * node of noise alone passes the BIC gate (χ²(9) above 9 ln(3m) ≈ 75) with probability
 * ~1e-12, so a count within 6 more allows for rounding at the margin only. */
static void test_data_method(uint64_t *st)
{
    const unsigned L = 3, maxl = 2;
    sys s = sys_make(L, 700, 2, 48, 48, st);
    tw_colsrc *cs = sys_colsrc(&s, NULL, 1, (size_t)64 << 20);
    size_t all = 6 * ((size_t)4 << (2 * maxl));
    for (unsigned lev = 0; cs && lev <= 1; lev++) {
        double *truth = rand_light(&s, lev, st);
        forward_obs(&s, NULL, truth, 0, st);
        double ms = 0;
        for (size_t e = 0; e < 3 * s.obs.count; e++) ms += s.obs.rgb[e] * s.obs.rgb[e];
        double sigma = 0.01 * sqrt(ms / (3.0 * (double)s.obs.count));
        forward_obs(&s, NULL, truth, sigma, st);
        tw_refine_opts o = opts_of(TW_REFINE_RANK, maxl, 1e-3);
        tw_refine_result rr, rd;
        int ok = run_ok(cs, &o, &rr, "rank");
        o.method = TW_REFINE_DATA;
        ok = run_ok(cs, &o, &rd, "data") && ok;
        size_t own = 6 * ((size_t)4 << (2 * lev));
        if (ok) {
            size_t hit = 0;
            for (size_t a = 0; a < rd.n; a++) {
                size_t b = rd.index[a] % 64, side = (size_t)2 << lev;
                hit += b / 8 < side && b % 8 < side;
            }
            printf("data method, light to level %u: kept %zu (its own %zu of %zu), rank %zu of "
                   "%zu; sigma %.4g (true %.4g)\n", lev, rd.n, hit, own, rr.n, all, rd.sigma, sigma);
            CHECK(rr.n == all, "rank keeps all %zu (%zu)", all, rr.n);
            CHECK(hit == own && rd.n <= own + 6, "data keeps the light's %zu (%zu of them, %zu "
                  "in all)", own, hit, rd.n);
            CHECK(rd.sigma > 0.8 * sigma && rd.sigma < 1.25 * sigma, "data: sigma %.4g ~ %.4g",
                  rd.sigma, sigma);
        }
        if (ok) tw_refine_result_free(&rr), tw_refine_result_free(&rd);
        free(truth);
    }
    tw_colsrc_destroy(cs);
    sys_free(&s);
}

/* (5a) The rank test on known matrices: duplicated and dependent columns rejected, an
 * independent one kept, the tolerance at τ, R consistent with the kept columns. */
static void test_rank_known(uint64_t *st)
{
    const size_t m = 200;
    double *rgb = malloc(3 * m * sizeof *rgb), *K = malloc(8 * m * sizeof *K);
    for (size_t e = 0; e < 3 * m; e++) rgb[e] = th_rand_unit(st);
    double *a = malloc(m * sizeof *a), *b = malloc(m * sizeof *b), *c = malloc(m * sizeof *c),
           *e = malloc(m * sizeof *e);
    for (size_t x = 0; x < m; x++)
        a[x] = th_rand_unit(st) - 0.5, b[x] = th_rand_unit(st) - 0.5, c[x] = th_rand_unit(st) - 0.5,
        e[x] = th_rand_unit(st) - 0.5;
    /* e ⊥ span(a, b, c) by Gram–Schmidt in the test, unit norm */
    double *basis[3] = {a, b, c}, q[3][200];
    for (int k = 0; k < 3; k++) {
        memcpy(q[k], basis[k], m * sizeof *a);
        for (int p = 0; p < k; p++) {
            double d = 0;
            for (size_t x = 0; x < m; x++) d += q[p][x] * q[k][x];
            for (size_t x = 0; x < m; x++) q[k][x] -= d * q[p][x];
        }
        double nn = 0;
        for (size_t x = 0; x < m; x++) nn += q[k][x] * q[k][x];
        for (size_t x = 0; x < m; x++) q[k][x] /= sqrt(nn);
    }
    for (int pass = 0; pass < 2; pass++)
        for (int k = 0; k < 3; k++) {
            double d = 0;
            for (size_t x = 0; x < m; x++) d += q[k][x] * e[x];
            for (size_t x = 0; x < m; x++) e[x] -= d * q[k][x];
        }
    double ne = 0;
    for (size_t x = 0; x < m; x++) ne += e[x] * e[x];
    for (size_t x = 0; x < m; x++) e[x] /= sqrt(ne);
    double na = 0;
    for (size_t x = 0; x < m; x++) na += a[x] * a[x];
    na = sqrt(na);
    const double tau = 1e-3;
    tw_rank rk;
    CHECK(tw_rank_init(&rk, m, rgb, 0, NULL) == TW_OK, "rank init");
    /* batch 1: a, b, a again, a + 2b; batch 2: c; batch 3: a + δe with relative residual
     * 2τ (kept) and 0.5τ (rejected) against span(a, b, c) */
    unsigned char kept[8];
    size_t order[8], nacc;
    for (size_t x = 0; x < m; x++) {
        K[x] = a[x], K[m + x] = b[x], K[2 * m + x] = a[x], K[3 * m + x] = a[x] + 2 * b[x];
    }
    tw_rank_offer(&rk, K, 4, tau, 1e-12, 0, kept, order, &nacc, NULL);
    CHECK(nacc == 2 && kept[0] + kept[2] == 1 && kept[0] + kept[1] + kept[2] + kept[3] == 2,
          "a, b, a, a+2b: two kept (%zu: %d %d %d %d)", nacc, kept[0], kept[1], kept[2], kept[3]);
    memcpy(K, c, m * sizeof *c);
    tw_rank_offer(&rk, K, 1, tau, 1e-12, 0, kept, order, &nacc, NULL);
    CHECK(nacc == 1 && kept[0], "an independent column is kept");
    for (int k = 0; k < 2; k++) {
        double rel = k ? 0.5 * tau : 2 * tau; /* ‖δe‖/‖a + δe‖ = rel */
        double delta = rel * na / sqrt(1 - rel * rel);
        for (size_t x = 0; x < m; x++) K[k * m + x] = a[x] + delta * e[x];
    }
    /* the 0.5τ one first, alone in its batch against span(a, b, c): its residual is 0.25 of
     * the scaled threshold, a positive first pivot, which dpstrf itself never tests */
    double *half = malloc(m * sizeof *half);
    memcpy(half, K + m, m * sizeof *half);
    tw_rank_offer(&rk, K + m, 1, tau, 1e-12, 0, kept, order, &nacc, NULL);
    CHECK(nacc == 0, "relative residual τ/2 is rejected");
    tw_rank_offer(&rk, K, 1, tau, 1e-12, 0, kept, order, &nacc, NULL);
    CHECK(nacc == 1, "relative residual 2τ is kept");
    /* the 0.5τ column again, now in the span of the kept ones (a and a + 2τ-e): residual 0
     * up to cancellation noise of either sign */
    memcpy(K, half, m * sizeof *half);
    free(half);
    tw_rank_offer(&rk, K, 1, tau, 1e-12, 0, kept, order, &nacc, NULL);
    CHECK(nacc == 0, "a column in the span of the kept ones is rejected");
    memset(K, 0, m * sizeof *K);
    tw_rank_offer(&rk, K, 1, tau, 1e-12, 0, kept, order, &nacc, NULL);
    CHECK(nacc == 0, "a zero column is rejected");
    /* RᵀR = qᵀq */
    double worst = 0;
    for (size_t i = 0; i < rk.n; i++)
        for (size_t j = 0; j < rk.n; j++) {
            double g = 0, h = 0;
            for (size_t x = 0; x < m; x++) g += rk.q[i * m + x] * rk.q[j * m + x];
            for (size_t k = 0; k <= (i < j ? i : j); k++) h += rk.r[i * rk.cap + k] * rk.r[j * rk.cap + k];
            worst = fmax(worst, fabs(g - h));
        }
    double g00 = 0;
    for (size_t x = 0; x < m; x++) g00 += rk.q[x] * rk.q[x];
    CHECK(rk.n == 4 && worst < 1e-12 * g00, "4 kept, |RᵀR − qᵀq| = %.2e of %.2e", worst, g00);
    /* the solve equals a normal-equation solve done here */
    double x4[12];
    tw_rank_solve(&rk, 1, x4, NULL, NULL);
    double G[16] = {0}, rhs[12] = {0};
    for (size_t i = 0; i < 4; i++)
        for (size_t j = 0; j < 4; j++)
            for (size_t x = 0; x < m; x++)
                G[i * 4 + j] += rk.q[i * m + x] * rk.q[j * m + x] / (rk.scale[i] * rk.scale[j]);
    for (size_t i = 0; i < 4; i++)
        for (int ch = 0; ch < 3; ch++)
            for (size_t x = 0; x < m; x++) rhs[ch * 4 + i] += rk.q[i * m + x] / rk.scale[i] * rgb[3 * x + ch];
    for (int ch = 0; ch < 3; ch++) {
        double A[16], bb[4];
        memcpy(A, G, sizeof A);
        memcpy(bb, rhs + ch * 4, sizeof bb);
        ref_gauss_solve(A, bb, 4);
        for (int i = 0; i < 4; i++)
            CHECK_NEAR(x4[3 * i + ch], bb[i], 1e-6 * (1 + fabs(bb[i])), "solve coefficient %d", i);
    }
    tw_rank_free(&rk);
    free(rgb), free(K), free(a), free(b), free(c), free(e);
}

/* Returns Σ_c min_β ‖Xβ − b_c‖² for the p columns X (m × p, column-major) and b[3·x + c],
 * by the normal equations solved here (Gaussian elimination, ref_cascade.h). */
static double ref_rss_of(const double *X, size_t p, size_t m, const double *b)
{
    double G[64], total = 0;
    for (int ch = 0; ch < 3; ch++) {
        double A[64], v[8];
        for (size_t i = 0; i < p; i++) {
            v[i] = 0;
            for (size_t x = 0; x < m; x++) v[i] += X[i * m + x] * b[3 * x + ch];
            for (size_t j = 0; j < p; j++) {
                G[i * p + j] = 0;
                for (size_t x = 0; x < m; x++) G[i * p + j] += X[i * m + x] * X[j * m + x];
            }
        }
        memcpy(A, G, p * p * sizeof *A);
        double beta[8];
        memcpy(beta, v, p * sizeof *v);
        ref_gauss_solve(A, beta, p);
        for (size_t x = 0; x < m; x++) {
            double e = b[3 * x + ch];
            for (size_t i = 0; i < p; i++) e -= X[i * m + x] * beta[i];
            total += e * e;
        }
    }
    return total;
}

/* (5c) The data method's misfit gate: a group goes on when adding it alone lowers the
 * residual by more than thresh per member.  Against drops computed here by least squares:
 * with thresh 0.1 % above a noise group's drop per member it is turned away (marked 2) and
 * a signal group kept; 0.1 % below, both are kept. */
static void test_rank_gate(uint64_t *st)
{
    const size_t m = 300;
    double *X = malloc(4 * m * sizeof *X), *b = malloc(3 * m * sizeof *b), *K = malloc(3 * m * sizeof *K);
    for (size_t e = 0; e < 4 * m; e++) X[e] = th_rand_unit(st) - 0.5;
    /* b = 2a + 0.5w + noise (columns a, u, v, w = X 0..3) */
    for (size_t x = 0; x < m; x++)
        for (int c = 0; c < 3; c++)
            b[3 * x + c] = (2.0 + c) * X[x] + 0.5 * X[3 * m + x] + 0.05 * (th_rand_unit(st) - 0.5);
    double r_a = ref_rss_of(X, 1, m, b), r_auv = ref_rss_of(X, 3, m, b);
    double Xaw[2 * 300];
    memcpy(Xaw, X, m * sizeof *X);
    memcpy(Xaw + m, X + 3 * m, m * sizeof *X);
    double r_aw = ref_rss_of(Xaw, 2, m, b);
    double d_uv = r_a - r_auv, d_w = r_a - r_aw;
    CHECK(d_w > 10 * d_uv, "the signal column buys more than the noise pair (%.4g vs %.4g)", d_w, d_uv);
    const uint32_t label[3] = {7, 7, 9};
    for (int side = 0; side < 2; side++) {
        tw_rank rk;
        CHECK(tw_rank_init(&rk, m, b, 0, NULL) == TW_OK, "rank init");
        unsigned char kept[3];
        size_t order[3], nacc;
        memcpy(K, X, m * sizeof *K);
        tw_rank_offer(&rk, K, 1, 1e-3, 1e-12, 0, kept, order, &nacc, NULL);
        memcpy(K, X + m, 3 * m * sizeof *K);
        tw_rank_gate gate = {.group = label, .thresh = d_uv / 2 * (side ? 0.999 : 1.001)};
        tw_rank_offer_gated(&rk, K, 3, 1e-3, 1e-12, 0, &gate, kept, order, &nacc, NULL, NULL);
        if (!side)
            CHECK(nacc == 1 && kept[0] == 2 && kept[1] == 2 && kept[2] == 1,
                  "gate 0.1 %% above the pair's drop: pair turned away, signal kept (%d %d %d)",
                  kept[0], kept[1], kept[2]);
        else
            CHECK(nacc == 3 && kept[0] == 1 && kept[1] == 1 && kept[2] == 1,
                  "gate 0.1 %% below the pair's drop: all kept (%d %d %d)", kept[0], kept[1],
                  kept[2]);
        tw_rank_free(&rk);
    }
    free(X), free(b), free(K);
}

/* (5d) The prior of a re-offer (tw_rank_offer_prior, the one-pass τ's saving): 160
 * candidates rejected at τ = 0.01 (80 against 14 kept columns, 80 against 20), offered again
 * at τ = 0.002 after 10 more were kept, with their stored projections (two lengths, one
 * none, out of order), keep exactly what an offer without the prior keeps, and their
 * relative residuals match an independent least-squares residual (LAPACKE dgels against
 * every kept column). */
#define PRIOR_NC 160
static void test_rank_prior(uint64_t *st)
{
    const size_t m = 400, nc = PRIOR_NC, h = PRIOR_NC / 2;
    double *X = malloc(30 * m * sizeof *X), *b = malloc(3 * m * sizeof *b);
    double *C = malloc(nc * m * sizeof *C), *K = malloc(nc * m * sizeof *K);
    for (size_t e = 0; e < 30 * m; e++) X[e] = th_rand_unit(st) - 0.5;
    for (size_t e = 0; e < 3 * m; e++) b[e] = th_rand_unit(st);
    /* candidate c: kept column c mod 14 plus a random part of relative size 0.002–0.008
     * (rejected at 0.01), the odd ones along a later column too (their residual shrinks
     * once it is kept) */
    for (size_t c = 0; c < nc; c++) {
        double rel = 0.002 + 0.006 * (double)(c % 13) / 12.0, nn = 0, na = 0;
        double *k = C + c * m;
        const double *base = X + (c % 14) * m;
        for (size_t x = 0; x < m; x++) k[x] = th_rand_unit(st) - 0.5, nn += k[x] * k[x];
        for (size_t x = 0; x < m; x++) na += base[x] * base[x];
        for (size_t x = 0; x < m; x++) {
            k[x] = base[x] + rel * sqrt(na / nn) * k[x];
            if (c % 2) k[x] += 0.5 * rel * X[(14 + c % 16) * m + x];
        }
    }
    tw_rank ra, rb;
    CHECK(tw_rank_init(&ra, m, b, 0, NULL) == TW_OK && tw_rank_init(&rb, m, b, 0, NULL) == TW_OK,
          "rank init");
    unsigned char ka[PRIOR_NC], kb[PRIOR_NC];
    size_t oa[PRIOR_NC], ob[PRIOR_NC], na, nbk, zlen[PRIOR_NC], len[PRIOR_NC], rej = 0;
    double *zout = malloc(20 * nc * sizeof *zout), *z[PRIOR_NC];
    double rel_a[PRIOR_NC], rel_b[PRIOR_NC];
    /* 14 columns; candidates 0..h stored at n = 14; 6 columns; h..nc stored at 20; 10 more */
    for (size_t stage = 0; stage < 3; stage++) {
        size_t c0 = stage == 0 ? 0 : stage == 1 ? 14 : 20, cn = stage == 0 ? 14 : stage == 1 ? 6 : 10;
        for (int side = 0; side < 2; side++) {
            memcpy(K, X + c0 * m, cn * m * sizeof *K);
            tw_rank_offer(side ? &rb : &ra, K, cn, 0.01, 1e-12, 0, ka, oa, &na, NULL);
        }
        if (stage == 2) break;
        memcpy(K, C + stage * h * m, h * m * sizeof *K);
        tw_rank_prior pr = {.zout = zout, .zout_len = zlen};
        tw_rank_offer_prior(&rb, K, h, 0.01, 1e-12, 0, NULL, &pr, kb, ob, &nbk, NULL, NULL);
        for (size_t c = 0; c < h; c++) {
            size_t e = stage * h + c;
            rej += !kb[c];
            len[e] = zlen[c];
            z[e] = malloc((len[e] + 1) * sizeof *z[e]);
            memcpy(z[e], zout + c * zlen[c], len[e] * sizeof *z[e]);
        }
    }
    CHECK(rej == nc && ra.n == 30 && rb.n == 30 && len[0] == 14 && len[h] == 20,
          "every candidate rejected at 0.01 (%zu), 30 kept columns (%zu, %zu)", rej, ra.n, rb.n);
    len[3] = 0; /* one without a stored projection */
    /* re-offer, the stored-at-20 ones first (lengths not ascending) */
    size_t perm[PRIOR_NC], lp[PRIOR_NC];
    const double *zp[PRIOR_NC];
    for (size_t c = 0; c < nc; c++) {
        perm[c] = (c + h) % nc;
        memcpy(K + c * m, C + perm[c] * m, m * sizeof *K);
        zp[c] = z[perm[c]], lp[c] = len[perm[c]];
    }
    tw_rank_prior pr2 = {.len = lp, .z = zp};
    tw_rank_offer_prior(&rb, K, nc, 0.002, 1e-12, 0, NULL, &pr2, kb, ob, &nbk, rel_b, NULL);
    for (size_t c = 0; c < nc; c++) memcpy(K + c * m, C + perm[c] * m, m * sizeof *K);
    tw_rank_offer_gated(&ra, K, nc, 0.002, 1e-12, 0, NULL, ka, oa, &na, rel_a, NULL);
    int same = na == nbk && na > 0 && na < nc;
    for (size_t c = 0; c < nc; c++) same = same && ka[c] == kb[c];
    CHECK(same, "the prior keeps what the plain offer keeps (%zu, %zu of %zu)", na, nbk, nc);
    /* relres = ‖P⊥k‖/‖k‖ against the 30 kept columns, by dgels */
    double worst = 0;
    double *A = malloc(30 * m * sizeof *A), *y = malloc(m * sizeof *y);
    for (size_t c = 0; c < nc; c++) {
        double nk = 0, rr = 0;
        memcpy(A, X, 30 * m * sizeof *A);
        memcpy(y, C + perm[c] * m, m * sizeof *y);
        for (size_t x = 0; x < m; x++) nk += y[x] * y[x];
        LAPACKE_dgels(LAPACK_COL_MAJOR, 'N', (lapack_int)m, 30, 1, A, (lapack_int)m, y,
                      (lapack_int)m);
        for (size_t x = 30; x < m; x++) rr += y[x] * y[x];
        double ref = sqrt(rr / nk);
        worst = fmax(worst, fabs(rel_b[c] - ref) / ref);
    }
    /* the Gram path resolves relative residuals to ~1e-7 absolute (rank.c); these are
     * ≥ 1e-3, so 1e-3 relative is far above its rounding and far below a wrong projection */
    CHECK(worst < 1e-3, "relative residuals with the prior match dgels (worst relative %.2g)", worst);
    for (size_t c = 0; c < nc; c++) free(z[c]);
    tw_rank_free(&ra), tw_rank_free(&rb);
    free(X), free(b), free(C), free(K), free(zout), free(A), free(y);
}

/* Returns the singular values of the columns of cs for the indices idx by LAPACKE dgesvd
 * in a malloc'd array of min(m, n); *fro2 gets ‖M‖_F². */
static double *col_svd(tw_colsrc *cs, size_t m, const uint32_t *idx, size_t n, double *fro2)
{
    double *A = malloc(m * n * sizeof *A), *s = malloc(n * sizeof *s), *sup = malloc(n * sizeof *sup);
    tw_colsrc_columns(cs, idx, n, A, NULL);
    *fro2 = 0;
    for (size_t e = 0; e < m * n; e++) *fro2 += A[e] * A[e];
    LAPACKE_dgesvd(LAPACK_COL_MAJOR, 'N', 'N', (lapack_int)m, (lapack_int)n, A, (lapack_int)m, s,
                   NULL, 1, NULL, 1, sup);
    free(A), free(sup);
    return s;
}

/* (5b) Lambertian convex object (V ≡ 1, ρ̃ = cos⁺ of many normals): the rank method stops
 * at a low rank.  Bounds checked against dgesvd of the columns of every offered coefficient
 * (the offer rule re-derived here): every offered column k_j not kept has a residual of at
 * most max(τ‖k_j‖, τσ̂) ≤ τ·max(‖k_j‖, σ_1) against the kept span, so the rest of M after
 * projection has Frobenius norm B ≤ τ√(‖M‖_F² + |O|σ_1²) and #{σ_i > B} ≤ kept ≤
 * #{σ_i > 1e-10 σ_1}. */
static void test_lambertian(uint64_t *st)
{
    const unsigned L = 3;
    const size_t verts = 400, N = 8, n2 = 64, count = 384;
    tw_domain dom;
    tw_domain_init(&dom, TW_DOMAIN_CUBE, L);
    tw_family *haar = NULL;
    tw_family_create("haar", &haar, NULL);
    sys s;
    memset(&s, 0, sizeof s);
    s.dom = dom, s.count = count, s.verts = verts, s.views = 1;
    s.v.rows = s.rho[0].rows = verts;
    s.v.off = malloc((verts + 1) * 8), s.v.idx = malloc(6 * verts * 4), s.v.val = malloc(6 * verts * 4);
    s.rho[0].off = malloc((verts + 1) * 8);
    s.rho[0].idx = malloc(count * verts * 4), s.rho[0].val = malloc(count * verts * 4);
    double *tex = malloc(count * sizeof *tex), work[4096];
    size_t nr = 0;
    for (size_t v = 0; v < verts; v++) {
        s.v.off[v] = 6 * v;
        for (int f = 0; f < 6; f++) s.v.idx[6 * v + f] = (uint32_t)(f * n2), s.v.val[6 * v + f] = 1;
        double z = 2 * th_rand_unit(st) - 1, ph = 2 * M_PI * th_rand_unit(st), rr = sqrt(1 - z * z);
        double nrm[3] = {rr * cos(ph), rr * sin(ph), z};
        for (size_t t = 0; t < count; t++) {
            double d[3];
            tw_domain_texel_center(&dom, t, d);
            double c = d[0] * nrm[0] + d[1] * nrm[1] + d[2] * nrm[2];
            size_t f = t / n2, b = t % n2;
            tex[t] = c > 0 ? c / M_PI * tw_domain_texel_solid_angle(&dom, (unsigned)f,
                                                                   (unsigned)(b / N), (unsigned)(b % N)) * n2 : 0;
        }
        for (int f = 0; f < 6; f++) tw_dwt2_project(haar, tex + f * n2, L, work);
        s.rho[0].off[v] = nr;
        for (size_t t = 0; t < count; t++)
            if (tex[t] != 0) s.rho[0].idx[nr] = (uint32_t)t, s.rho[0].val[nr++] = (float)tex[t];
    }
    s.v.off[verts] = 6 * verts, s.rho[0].off[verts] = nr;
    s.obs.count = verts;
    s.obs.vertex = malloc(verts * 4), s.obs.view = calloc(verts, 4), s.obs.rgb = malloc(3 * verts * 8);
    for (size_t v = 0; v < verts; v++) s.obs.vertex[v] = (uint32_t)v;
    double *light = calloc(3 * count, sizeof *light);
    for (int f = 0; f < 6; f++)
        for (int c = 0; c < 3; c++) light[3 * f * n2 + c] = 1.0 + 0.1 * f;
    light[3 * 1] = 0.5; /* some structure beyond the constant */
    forward_obs(&s, NULL, light, 0, st);
    tw_colsrc *cs = sys_colsrc(&s, NULL, 1, (size_t)64 << 20);
    const double taus[2] = {0.05, 0.01};
    for (int k = 0; cs && k < 2; k++) {
        tw_refine_opts o = opts_of(TW_REFINE_RANK, L - 1, taus[k]);
        tw_refine_result r;
        if (!run_ok(cs, &o, &r, "lambertian")) continue;
        /* offered: the φ0s, the level-0 node of a kept φ0, the children of kept nodes */
        uint8_t *off = calloc(count, 1);
        uint32_t *O = malloc(count * sizeof *O);
        size_t no = 0;
        for (int f = 0; f < 6; f++) off[f * n2] = 1;
        for (size_t a = 0; a < r.n; a++) {
            size_t f = r.index[a] / n2, b = r.index[a] % n2;
            unsigned lev, type;
            uint64_t tv, tu;
            if (b == 0) {
                off[f * n2 + 1] = off[f * n2 + N] = off[f * n2 + N + 1] = 1;
                continue;
            }
            tw_basis2_decode(L, b, &lev, &type, &tv, &tu);
            if (lev + 1 >= L) continue;
            size_t sz = (size_t)2 << lev;
            for (size_t dy = 0; dy < 2; dy++)
                for (size_t dx = 0; dx < 2; dx++) {
                    size_t ty = 2 * tv + dy, tx = 2 * tu + dx;
                    off[f * n2 + ty * N + sz + tx] = off[f * n2 + (sz + ty) * N + tx] =
                        off[f * n2 + (sz + ty) * N + sz + tx] = 1;
                }
        }
        for (size_t j = 0; j < count; j++)
            if (off[j]) O[no++] = (uint32_t)j;
        double fro2, *sv = col_svd(cs, verts, O, no, &fro2);
        size_t lo = 0, hi = 0, mn = no < verts ? no : verts;
        double B = taus[k] * sqrt(fro2 + (double)no * sv[0] * sv[0]);
        for (size_t i = 0; i < mn; i++) {
            lo += sv[i] > B;
            hi += sv[i] > 1e-10 * sv[0];
        }
        printf("lambertian (V = 1, cos+ of %zu normals), tau %g: kept %zu of %zu offered; SVD: "
               "%zu above the bound B, %zu above 1e-10 (physics: ~9 SH dimensions)\n", verts,
               taus[k], r.n, no, lo, hi);
        CHECK(lo <= r.n && r.n <= hi, "lambertian tau %g: kept %zu outside [%zu, %zu]", taus[k],
              r.n, lo, hi);
        CHECK(r.n <= 40 && r.n < no / 2, "lambertian tau %g: low rank (%zu of %zu offered)", taus[k], r.n, no);
        free(sv), free(off), free(O);
        tw_refine_result_free(&r);
    }
    tw_colsrc_destroy(cs);
    free(tex), free(light);
    tw_family_destroy(haar);
    sys_free(&s);
}
/* The thin SVD of the columns of cs for every light index (dgesvd), with β = Uᵀb and
 * perp = ‖b‖² − ‖β‖², for the Tikhonov references. */
typedef struct svd_ref {
    size_t m, n;            /* rows, columns */
    double *U, *s, *Vt;     /* m × n, n, n × n */
    double *beta;           /* n × 3 */
    double perp;            /* ‖b‖² − ‖Uᵀb‖² */
} svd_ref;

static svd_ref svd_make(tw_colsrc *cs, const sys *s)
{
    svd_ref r = {.m = s->obs.count, .n = s->count};
    size_t m = r.m, n = r.n;
    double *A = all_columns(cs, m, n), *sup = malloc(n * sizeof *sup);
    r.U = malloc(m * n * sizeof *r.U), r.s = malloc(n * sizeof *r.s), r.Vt = malloc(n * n * sizeof *r.Vt);
    r.beta = calloc(3 * n, sizeof *r.beta);
    LAPACKE_dgesvd(LAPACK_COL_MAJOR, 'S', 'S', (lapack_int)m, (lapack_int)n, A, (lapack_int)m, r.s,
                   r.U, (lapack_int)m, r.Vt, (lapack_int)n, sup);
    double bb = 0, cc = 0;
    for (int c = 0; c < 3; c++)
        for (size_t x = 0; x < m; x++) bb += s->obs.rgb[3 * x + c] * s->obs.rgb[3 * x + c];
    for (size_t i = 0; i < n; i++)
        for (int c = 0; c < 3; c++) {
            double v = 0;
            for (size_t x = 0; x < m; x++) v += r.U[i * m + x] * s->obs.rgb[3 * x + c];
            r.beta[c * n + i] = v;
            cc += v * v;
        }
    r.perp = bb - cc;
    free(A), free(sup);
    return r;
}

static void svd_free(svd_ref *r)
{
    free(r->U), free(r->s), free(r->Vt), free(r->beta);
}

/* Σ_c ‖M L_λ − b_c‖² and the GCV function from the test's SVD. */
static double ref_rss(const svd_ref *r, double lam)
{
    double v = r->perp;
    for (size_t i = 0; i < r->n; i++) {
        double f = r->s[i] * r->s[i] / (r->s[i] * r->s[i] + lam);
        for (int c = 0; c < 3; c++) v += pow((1 - f) * r->beta[c * r->n + i], 2);
    }
    return v;
}

static double ref_gcv(const svd_ref *r, double lam)
{
    double tr = 0;
    for (size_t i = 0; i < r->n; i++) tr += r->s[i] * r->s[i] / (r->s[i] * r->s[i] + lam);
    return ref_rss(r, lam) / pow((double)r->m - tr, 2);
}

/* (6) Tikhonov's λ by GCV against a dense scan of the GCV function of the test's own SVD,
 * its coefficients against the closed form V diag(s/(s²+λ)) Uᵀb, the discrepancy λ
 * against ‖r‖² = 3mσ²; the rank method's discrepancy rule picks the largest τ of its grid
 * whose misfit is within the bound. */
static void test_tikhonov(uint64_t *st)
{
    const unsigned L = 2;
    sys s = sys_make(L, 150, 2, 20, 20, st);
    double *truth = rand_light(&s, 1, st), sigma = 0.02;
    forward_obs(&s, NULL, truth, sigma, st);
    tw_colsrc *cs = sys_colsrc(&s, NULL, 1, (size_t)64 << 20);
    svd_ref R = svd_make(cs, &s);
    double lo = log(R.s[R.n - 1] * R.s[R.n - 1] * 1e-4), hi = log(R.s[0] * R.s[0] * 1e2), bl = 0,
           bv = INFINITY;
    for (int k = 0; k <= 20000; k++) {
        double l = exp(lo + (hi - lo) * k / 20000), v = ref_gcv(&R, l);
        if (v < bv) bv = v, bl = l;
    }
    tw_refine_opts o = opts_of(TW_REFINE_TIKHONOV, L - 1, 0);
    tw_refine_result r;
    if (run_ok(cs, &o, &r, "tikhonov gcv")) {
        printf("tikhonov: GCV lambda %.6g (test scan %.6g), GCV %.8g vs %.8g\n", r.lambda, bl,
               ref_gcv(&R, r.lambda), bv);
        CHECK(ref_gcv(&R, r.lambda) <= bv * (1 + 1e-9) && fabs(log(r.lambda / bl)) < 0.01,
              "GCV lambda %g vs the test's %g", r.lambda, bl);
        CHECK(strstr(r.tol_reason, "cross-validation") != NULL, "reason: %s", r.tol_reason);
        double worst = 0, scale = 0;
        for (size_t a = 0; a < R.n; a++)
            for (int c = 0; c < 3; c++) {
                double v = 0;
                for (size_t i = 0; i < R.n; i++)
                    v += R.Vt[a * R.n + i] * R.s[i] / (R.s[i] * R.s[i] + r.lambda) * R.beta[c * R.n + i];
                worst = fmax(worst, fabs(r.coef[3 * a + c] - v));
                scale = fmax(scale, fabs(v));
            }
        CHECK(worst < 1e-8 * scale && r.n == R.n, "tikhonov coefficients vs the closed form (%.2e)",
              worst);
        tw_refine_result_free(&r);
    }
    o.noise_sigma = sigma;
    if (run_ok(cs, &o, &r, "tikhonov discrepancy")) {
        double want = 3.0 * (double)R.m * sigma * sigma, got = ref_rss(&R, r.lambda);
        CHECK(fabs(got - want) < 1e-6 * want, "discrepancy lambda %g: rss %.9g vs 3m sigma^2 %.9g",
              r.lambda, got, want);
        tw_refine_result_free(&r);
    }
    /* the rank method's discrepancy rule */
    static const double grid[] = {0.5, 0.3, 0.2, 0.1, 0.05, 0.03, 0.02, 0.01, 0.005, 0.002, 0.001, 1e-4};
    o = opts_of(TW_REFINE_RANK, L - 1, 0);
    o.tol_rule = TW_TOL_DISCREPANCY;
    o.noise_sigma = sigma;
    double bb = 0;
    for (size_t e = 0; e < 3 * s.obs.count; e++) bb += s.obs.rgb[e] * s.obs.rgb[e];
    double bound = 3.0 * (double)s.obs.count * sigma * sigma * (1 + 2 * sqrt(2.0 / (3.0 * (double)s.obs.count)));
    if (run_ok(cs, &o, &r, "rank discrepancy")) {
        double rss = r.residual * r.residual * bb;
        printf("rank, discrepancy: tau %g, %zu coefficients, misfit %.4f (bound %.4f): %s\n", r.tol,
               r.n, rss / (3.0 * s.obs.count * sigma * sigma), bound / (3.0 * s.obs.count * sigma * sigma),
               r.tol_reason);
        CHECK(rss <= bound * (1 + 1e-9), "discrepancy tau %g: rss %g over the bound %g", r.tol, rss, bound);
        /* τ is the grid point of the stage the chosen prefix ends in (refine.c): grid[g] ≤ τ
         * < grid[g − 1], and a refinement at grid[g − 1] must miss the bound */
        size_t g = 0;
        while (g < 12 && grid[g] > r.tol) g++;
        CHECK(g < 12 && r.tol >= grid[g] && (g == 0 || r.tol < grid[g - 1]),
              "tau %g within the grid's range", r.tol);
        if (g > 0 && g < 12) {
            tw_refine_opts f = opts_of(TW_REFINE_RANK, L - 1, grid[g - 1]);
            tw_refine_result rp;
            if (run_ok(cs, &f, &rp, "rank at the previous tau")) {
                double rp2 = rp.residual * rp.residual * bb;
                CHECK(rp2 > bound, "the larger tau %g does not fit: rss %g <= %g", grid[g - 1], rp2, bound);
                tw_refine_result_free(&rp);
            }
        }
        tw_refine_result_free(&r);
    }
    o.noise_sigma = -1; /* estimated */
    if (run_ok(cs, &o, &r, "rank discrepancy, sigma estimated")) {
        printf("rank, discrepancy with estimated sigma: sigma %.4g (true %.4g), tau %g, %zu coefficients\n",
               r.sigma, sigma, r.tol, r.n);
        CHECK(fabs(r.sigma - sigma) < 0.3 * sigma, "estimated sigma %g vs %g", r.sigma, sigma);
        /* a given σ ten times too small meets no stage's bound (the noise itself is above
         * it): the result says so and is the estimated-σ result, never the smallest τ's */
        tw_refine_result rs;
        o.noise_sigma = 0.1 * sigma;
        if (run_ok(cs, &o, &rs, "rank discrepancy, sigma too small")) {
            int same = rs.n == r.n && !memcmp(rs.index, r.index, r.n * sizeof *r.index) &&
                       !memcmp(rs.coef, r.coef, 3 * r.n * sizeof *r.coef);
            CHECK(rs.sigma_fallback && strstr(rs.tol_reason, "WARNING") && same &&
                  rs.sigma == r.sigma, "sigma too small: warned (%d), the estimated-sigma "
                  "light (%zu vs %zu coefficients): %s", rs.sigma_fallback, rs.n, r.n,
                  rs.tol_reason);
            tw_refine_result_free(&rs);
        }
        o.noise_sigma = -1;
        tw_refine_result_free(&r);
    }
    o.tol_rule = TW_TOL_KFOLD;
    o.kfold = 3;
    if (run_ok(cs, &o, &r, "rank kfold")) {
        CHECK(strstr(r.tol_reason, "kfold") && r.n > 0, "kfold: %s", r.tol_reason);
        tw_refine_result_free(&r);
    }
    o = opts_of(TW_REFINE_MAGNITUDE, L - 1, 0.05);
    o.max_coeffs = 40;
    if (run_ok(cs, &o, &r, "magnitude")) {
        CHECK(r.n <= 40 && r.n >= 20, "magnitude: %zu coefficients for a budget of 40", r.n);
        tw_refine_result_free(&r);
    }
    o = opts_of(TW_REFINE_GRADIENT, L - 1, 0.05);
    o.grad_steps = 20;
    o.grad_lr = 0.02;
    if (run_ok(cs, &o, &r, "gradient (dispatched to gradient.c)")) {
        CHECK(r.n > 0 && r.steps > 0, "gradient: %zu coefficients, %zu trace entries", r.n, r.steps);
        tw_refine_result_free(&r);
    }
    tw_error err;
    o = opts_of(TW_REFINE_RANK, L, 0.05);
    CHECK(tw_refine_run(cs, &o, &r, &err) == TW_ERR_INVALID_ARGUMENT && strstr(err.message, "max_level"),
          "max_level = L refused: %s", err.message);
    svd_free(&R);
    tw_colsrc_destroy(cs);
    free(truth);
    sys_free(&s);
}

/* Returns Σ ‖M x − b‖² over the observations of s for coefficients x on idx (n). */
static double direct_rss(tw_colsrc *cs, const sys *s, const uint32_t *idx, size_t n, const double *x)
{
    size_t m = s->obs.count;
    double *A = malloc(m * n * sizeof *A), rss = 0;
    tw_colsrc_columns(cs, idx, n, A, NULL);
    for (size_t xx = 0; xx < m; xx++)
        for (int c = 0; c < 3; c++) {
            double p = -s->obs.rgb[3 * xx + c];
            for (size_t a = 0; a < n; a++) p += A[a * m + xx] * x[3 * a + c];
            rss += p * p;
        }
    free(A);
    return rss;
}

/* (7) --nonneg: the texels of the result are ≥ 0, and its residual is no worse than that of
 * the unconstrained solution's texels clamped at 0, projected onto the kept coefficients
 * and lifted to feasibility by each face's φ0 (a feasible point built here). */
static void test_nonneg(uint64_t *st)
{
    const unsigned L = 3;
    sys s = sys_make(L, 300, 2, 40, 40, st);
    double *truth = rand_light(&s, 1, st);
    for (unsigned f = 0; f < 6; f++)
        for (int c = 0; c < 3; c++) truth[3 * f * 64 + c] = 0.3; /* dim: negative texels */
    forward_obs(&s, NULL, truth, 0.01, st);
    tw_colsrc *cs = sys_colsrc(&s, NULL, 1, (size_t)64 << 20);
    tw_family *haar = NULL;
    tw_family_create("haar", &haar, NULL);
    tw_refine_opts o = opts_of(TW_REFINE_RANK, 1, 1e-3);
    tw_refine_result u, nn;
    int ok = cs && run_ok(cs, &o, &u, "unconstrained");
    o.nonneg = 1;
    ok = ok && run_ok(cs, &o, &nn, "nonneg");
    if (ok) {
        size_t T = s.count;
        double *tex = malloc(3 * T * sizeof *tex), lo = 0, hi = 0, work[4096];
        tw_refine_texels(&nn, haar, tex, NULL);
        for (size_t e = 0; e < 3 * T; e++) lo = fmin(lo, tex[e]), hi = fmax(hi, fabs(tex[e]));
        printf("nonneg: unconstrained %zu negative texels (energy %.3g), nonneg %zu, min texel "
               "%.3g of %.3g; residual %.6g vs %.6g\n", u.negative_texels, u.negative_energy,
               nn.negative_texels, lo, hi, nn.residual, u.residual);
        CHECK(u.negative_texels > 0, "the test light has negative texels unconstrained");
        CHECK(lo >= -1e-12 * hi && nn.negative_texels == 0, "nonneg: min texel %g", lo);
        CHECK(nn.n == u.n && !memcmp(nn.index, u.index, u.n * sizeof *u.index), "same kept set");
        double bb = 0;
        for (size_t e = 0; e < 3 * s.obs.count; e++) bb += s.obs.rgb[e] * s.obs.rgb[e];
        double rn = direct_rss(cs, &s, nn.index, nn.n, nn.coef);
        CHECK_NEAR(sqrt(rn / bb), nn.residual, 1e-6, "nonneg residual as reported");
        /* the projected unconstrained solution, made feasible here */
        tw_refine_texels(&u, haar, tex, NULL);
        double *xp = malloc(3 * u.n * sizeof *xp), a[64];
        for (int c = 0; c < 3; c++)
            for (unsigned f = 0; f < 6; f++) {
                for (size_t t = 0; t < 64; t++) a[t] = fmax(tex[3 * (f * 64 + t) + c], 0);
                tw_dwt2_project(haar, a, L, work);
                for (size_t e = 0; e < u.n; e++)
                    if (u.index[e] / 64 == f) xp[3 * e + c] = a[u.index[e] % 64];
            }
        tw_refine_result pr = u;
        pr.coef = xp;
        tw_refine_texels(&pr, haar, tex, NULL);
        for (size_t e = 0; e < u.n; e++) {
            if (u.index[e] % 64) continue;
            unsigned f = u.index[e] / 64;
            for (int c = 0; c < 3; c++) {
                double m0 = 0;
                for (size_t t = 0; t < 64; t++) m0 = fmin(m0, tex[3 * (f * 64 + t) + c]);
                xp[3 * e + c] -= m0;
            }
        }
        double rp = direct_rss(cs, &s, u.index, u.n, xp);
        CHECK(rn <= rp * (1 + 1e-9), "nonneg rss %.9g no worse than the projected solution's %.9g",
              rn, rp);
        free(xp), free(tex);
    }
    if (ok) tw_refine_result_free(&u), tw_refine_result_free(&nn);
    tw_family_destroy(haar);
    tw_colsrc_destroy(cs);
    free(truth);
    sys_free(&s);
}

int main(void)
{
    uint64_t st = th_seed();
    char dir[256];
    snprintf(dir, sizeof dir, "/tmp/tw_test_refine.%d", (int)getpid());
    mkdir(dir, 0700);
    test_columns_quadrature(dir, "haar", 10, &st);
    test_columns_quadrature(dir, "db2", 13, &st);
    test_columns_quadrature(dir, "coif1", 14, &st);
    test_columns_quadrature(dir, "haar,coif1,coif1", 15, &st);
    test_haar_vs_tensor(dir, &st);
    test_rows_done(&st);
    test_forward(dir, NULL, &st);
    test_forward(dir, "coif1", &st);
    test_forward(dir, "haar,coif1,coif1", &st);
    test_rank_known(&st);
    test_rank_gate(&st);
    test_rank_prior(&st);
    test_data_method(&st);
    test_recovery(dir, NULL, &st);
    test_recovery(dir, "coif1", &st);
    test_lambertian(&st);
    test_tikhonov(&st);
    test_nonneg(&st);
    rmdir(dir);
    return th_finish("test_refine");
}
