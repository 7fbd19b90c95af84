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
#include "solver/bilinear_internal.h"
#include "solver/haar_internal.h"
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
} sys;

/* Draws `rows` rows of n distinct sorted indices below count, values coarse-biased in
 * [−1, 1]/(1 + level) (positive_first: the φ0 of each touched face gets |value| + 1). */
static void rand_rows(tw_csr *c, size_t rows, size_t n, size_t count, unsigned L, uint64_t *st)
{
    size_t n2 = (size_t)1 << (2 * L);
    if (n > count) n = count;
    c->rows = rows;
    c->off = malloc((rows + 1) * sizeof *c->off);
    c->idx = malloc(rows * n * sizeof *c->idx);
    c->val = malloc(rows * n * sizeof *c->val);
    for (size_t r = 0; r < rows; r++) {
        c->off[r] = r * n;
        uint32_t *ix = c->idx + r * n;
        size_t m = 0;
        while (m < n) {
            uint32_t x = (uint32_t)(th_rand_u64(st) % count);
            int dup = 0;
            for (size_t e = 0; e < m; e++) dup |= ix[e] == x;
            if (!dup) ix[m++] = x;
        }
        for (size_t a = 1; a < n; a++)
            for (size_t b = a; b > 0 && ix[b - 1] > ix[b]; b--) {
                uint32_t t = ix[b];
                ix[b] = ix[b - 1];
                ix[b - 1] = t;
            }
        for (size_t e = 0; e < n; e++) {
            unsigned b = (unsigned)(ix[e] % n2), row = b >> L, col = b & ((1u << L) - 1);
            unsigned lev = row > col ? row : col;
            c->val[r * n + e] = (float)((2 * th_rand_unit(st) - 1) / (1.0 + lev));
        }
    }
    c->off[rows] = rows * n;
}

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
    rand_rows(&s.v, verts, nv, s.count, L, st);
    for (unsigned w = 0; w < views; w++) {
        rand_rows(&s.rho[w], verts, nr, s.count, L, st);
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
    test_forward(dir, NULL, &st);
    test_forward(dir, "coif1", &st);
    test_forward(dir, "haar,coif1,coif1", &st);
    rmdir(dir);
    return th_finish("test_refine");
}
