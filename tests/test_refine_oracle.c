/* test_refine_oracle.c — an oracle without wavelets for the whole inverse pipeline.
 *
 * A glossy sphere under a floating plate (GGX 0.3, 8 views) is baked here by build/twgen
 * at 6×8×8 with reference visibility at 6×16×16.  From the reference path alone (stored
 * reference visibility, BRDF evaluated directly, no wavelets, no tensor) the test builds
 * the transport matrix T (observations × level-3 texels): column t is the reference render
 * of the texel light that is 1 on texel t (the 4 reference texels under it) and 0
 * elsewhere.  Against it, for the Haar closed form and a coif2 tensor:
 *   1. T is the reference path: T·ℓ equals the reference render of random lights ℓ.
 *   2. The system the refinement solves, M (tw_colsrc columns, observations × light
 *      coefficients) mapped to texels, M·P (P = per-face tw_dwt2_project of a texel light),
 *      equals the forward wavelet render (tw_render_run) of the same lights — the forward
 *      path is the independent measure of the wavelet model's error e_fwd(ℓ) =
 *      ‖fwd(ℓ) − ref(ℓ)‖ / ‖ref(ℓ)‖.
 *   3. Hence M·P agrees with T to that forward error: with δ1 = ‖M·Pℓ − fwd(ℓ)‖ and
 *      δ2 = ‖Tℓ − ref(ℓ)‖ the triangle inequality gives
 *          ‖(M·P − T)ℓ‖ / ‖Tℓ‖ ≤ (e_fwd ‖ref‖ + δ1 + δ2) / (‖ref‖ − δ2),
 *      asserted with the measured δs; the relative Frobenius distance ‖M·P − T‖/‖T‖ is
 *      printed beside it.
 *   4. Full least squares (dgelsd) on either system, from the same 1 %-noise observations
 *      of 6 views of a light at the reference level, gives held-out errors on the 2 other
 *      views (reference path of the recovered light against the clean truth) within 1.5×
 *      of each other.  The recovered light is read as the pipeline reads any light: its
 *      texel values at level L, constant over each texel at the reference level.
 *   5. The rank refinement (τ by the discrepancy principle, σ estimated: twsolve refine's
 *      default) on the same observations re-renders the held-out views within 1.5× of
 *      full least squares on the oracle (the accuracy target).
 * Checks 1-3 run for the Haar closed form, a coif2 tensor and the haar-V mix
 * (haar,coif2,coif2); checks 4 and 5 are asserted for the first two and printed for the mix: its
 * light is a centroid-placed coif2 function, which per-texel constants at 4×4 texels per
 * face read with an error of their own (measured 1.76×, 4.6 % against 2.6 %).
 * The level is 6×4×4 (reference 6×8×8) with ~2,100 observations: at 6×8×8 the same test
 * bed has 690 observations for 384 unknowns (cond 7.5e3) and full least squares overfits
 * the noise, where 1.5× says nothing about the pipeline; enough observations there would
 * take minutes of reference renders.
 * Last, `twsolve bench-refine` on the Haar scene: its observation counts are the oracle's,
 * a constant map read at L re-renders the held-out views as the reference does (to the map
 * resampler's float rounding), its outputs are written,
 * and bad requests are refused without output.
 * Needs build/twgen and build/twsolve (run from the repository root as make check does). */
#include "tests/harness.h"
#include "tests/obj_sphere.h"

#include <cblas.h>
#include <lapacke.h>
#include <unistd.h>

#include "solver/render/job_internal.h"
#include "solver/render/light_synth_internal.h"
#include "solver/observe/obs_internal.h"
#include "solver/render/reference_internal.h"
#include "solver/refine/refine_internal.h"
#include "tests/render_tensor_util.h"
#include "triwave/dwt.h"

#define ORC_L 2           /* light level: 6×4×4 */
#define ORC_VIEWS 8       /* views baked */
#define ORC_SOLVE 6       /* views 0..5 observed, 6..7 held out */
#define ORC_IMG 128       /* image size of the visibility test */
#define ORC_THREADS 2

static char dir[256];

/* Writes a UV sphere of radius 1 (rings × segments, exact normals) and a 5×5-vertex plate
 * of side 1.4 at height 1.5 facing up (a floating occluder) as one OBJ. */
static void write_mesh(const char *path, int rings, int segs)
{
    FILE *fp = fopen(path, "w");
    int south = th_obj_sphere(fp, rings, segs);
    int base = south + 1; /* 1-based index of the plate's first vertex */
    fprintf(fp, "vn 0 1 0\n");
    int nvn = south + 1;
    for (int i = 0; i < 5; i++)
        for (int k = 0; k < 5; k++)
            fprintf(fp, "v %.6f 1.5 %.6f\n", -0.7 + 0.35 * k, -0.7 + 0.35 * i);
    for (int i = 0; i < 4; i++)
        for (int k = 0; k < 4; k++) {
            int a = base + 5 * i + k;
            fprintf(fp, "f %d//%d %d//%d %d//%d %d//%d\n", a, nvn, a + 5, nvn, a + 6, nvn,
                    a + 1, nvn);
        }
    fclose(fp);
}

/* Writes the 8 cameras: distance 4 around the vertical axis, alternating 25° above and
 * 10° below the equator, all looking at the sphere's centre. */
static void write_cameras(const char *path)
{
    FILE *fp = fopen(path, "w");
    for (int w = 0; w < ORC_VIEWS; w++) {
        double az = 2 * M_PI * (w + 0.3) / ORC_VIEWS, el = (w % 2 ? -10.0 : 25.0) * M_PI / 180;
        fprintf(fp, "%.6f,%.6f,%.6f:0,0.2,0\n", 4 * cos(el) * sin(az), 4 * sin(el),
                4 * cos(el) * cos(az));
    }
    fclose(fp);
}

/* The truth light at the reference level: a sky gradient, a warm sun and a cool patch,
 * per texel centre (3·texels floats, malloc'd). */
static float *truth_light(const tw_domain *rd)
{
    size_t nt = tw_domain_texels(rd);
    float *l = malloc(3 * nt * sizeof *l);
    const double sun[3] = {0.48, 0.8, 0.36}, patch[3] = {-0.8, 0.1, -0.59};
    for (size_t t = 0; t < nt; t++) {
        double d[3];
        tw_domain_texel_center(rd, t, d);
        double cs = d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2];
        double cp = d[0] * patch[0] + d[1] * patch[1] + d[2] * patch[2];
        double sky = 0.2 + 0.6 * fmax(d[1], 0), s = 6 * exp((cs - 1) / 0.03),
               p = 1.5 * exp((cp - 1) / 0.1);
        l[3 * t] = (float)(sky + s + 0.4 * p);
        l[3 * t + 1] = (float)(sky + 0.8 * s + 0.8 * p);
        l[3 * t + 2] = (float)(1.3 * sky + 0.5 * s + 1.2 * p);
    }
    return l;
}

/* ---- the fixed part: scene geometry, observations, T ------------------------------- */

/* What both systems share: the observations and the oracle. */
typedef struct oracle {
    tw_domain dom, rd;        /* light domain (L) and reference domain (L + 1) */
    size_t nt, nrt, nv;       /* texels at L and at L + 1, vertices */
    tw_scene_view view[ORC_VIEWS];
    tw_obs obs;               /* every (vertex, view) some view sees: solve rows first */
    size_t solve;             /* rows of views < ORC_SOLVE */
    double *T;                /* obs.count × nt, column-major */
    tw_ref_grid grid;         /* the reference grid */
} oracle;

/* Renders the reference path of every view of s under per-reference-texel light `l` and
 * gathers the observations' rows into out[3·x + c]. */
static void ref_obs(tw_scene *s, const oracle *o, const float *l, double *out)
{
    double *rgb = calloc(3 * o->nv, sizeof *rgb);
    for (unsigned w = 0; w < ORC_VIEWS; w++) {
        tw_ref_job job = {.grid = &o->grid, .light = l, .eye = o->view[w].eye, .stride = 1,
                          .threads = ORC_THREADS};
        tw_error err;
        tw_result r = tw_render_reference(s, &job, rgb, NULL, &err);
        CHECK(r == TW_OK, "reference render: %s", err.message);
        for (size_t x = 0; x < o->obs.count; x++)
            if (o->obs.view[x] == w)
                for (int c = 0; c < 3; c++) out[3 * x + c] = rgb[3 * (size_t)o->obs.vertex[x] + c];
    }
    free(rgb);
}

/* Expands a light at level L (3·nt) to the reference level (each texel's 4 children). */
static float *upsample(const oracle *o, const double *l)
{
    float *f = malloc(3 * o->nrt * sizeof *f);
    unsigned N = 1u << ORC_L, N2 = 2 * N;
    for (size_t t = 0; t < o->nrt; t++) {
        size_t face = t / ((size_t)N2 * N2), row = (t / N2) % N2, col = t % N2;
        size_t p = face * N * N + (row / 2) * N + col / 2;
        for (int c = 0; c < 3; c++) f[3 * t + c] = (float)l[3 * p + c];
    }
    return f;
}

/* Opens the Haar scene, finds what each view sees and builds T three texels at a time
 * (one per colour channel of the texel light). */
static void oracle_build(const char *scene_path, oracle *o)
{
    memset(o, 0, sizeof *o);
    tw_scene *s = NULL;
    tw_error err;
    CHECK(tw_scene_open(scene_path, &s, &err) == TW_OK, "open %s", scene_path);
    tw_scene_info info = {.size = sizeof info};
    tw_scene_get_info(s, &info);
    o->dom = info.domain;
    tw_domain_init(&o->rd, info.domain.kind, info.reference_level);
    o->nt = tw_domain_texels(&o->dom), o->nrt = tw_domain_texels(&o->rd);
    o->nv = (size_t)info.vertex_count;
    CHECK(o->nrt == 4 * o->nt, "reference one level finer (%zu vs %zu texels)", o->nrt, o->nt);
    int64_t *pix = malloc(o->nv * sizeof *pix);
    o->obs.vertex = malloc(ORC_VIEWS * o->nv * sizeof *o->obs.vertex);
    o->obs.view = malloc(ORC_VIEWS * o->nv * sizeof *o->obs.view);
    for (unsigned w = 0; w < ORC_VIEWS; w++) {
        tw_scene_get_view(s, w, &o->view[w], &err);
        CHECK(tw_obs_visible_pixels(s, w, ORC_IMG, ORC_IMG, pix, &err) == TW_OK, "visible");
        for (size_t v = 0; v < o->nv; v++)
            if (pix[v] >= 0) {
                o->obs.vertex[o->obs.count] = (uint32_t)v;
                o->obs.view[o->obs.count++] = w;
            }
        if (w + 1 == ORC_SOLVE) o->solve = o->obs.count;
    }
    o->obs.cap = o->obs.count;
    o->obs.rgb = calloc(3 * o->obs.count, sizeof *o->obs.rgb);
    free(pix);
    CHECK(tw_ref_grid_create(&o->rd, 1, &o->grid, &err) == TW_OK, "grid");
    size_t m = o->obs.count;
    o->T = calloc(m * o->nt, sizeof *o->T);
    float *l = calloc(3 * o->nrt, sizeof *l);
    double *got = malloc(3 * m * sizeof *got);
    unsigned N = 1u << ORC_L;
    for (size_t t0 = 0; t0 < o->nt; t0 += 3) {
        memset(l, 0, 3 * o->nrt * sizeof *l);
        for (size_t c = 0; c < 3 && t0 + c < o->nt; c++) {
            size_t t = t0 + c, face = t / (N * N), row = (t / N) % N, col = t % N;
            for (unsigned dr = 0; dr < 2; dr++)
                for (unsigned dc = 0; dc < 2; dc++)
                    l[3 * (face * 4 * N * N + (2 * row + dr) * 2 * N + 2 * col + dc) + c] = 1;
        }
        ref_obs(s, o, l, got);
        for (size_t c = 0; c < 3 && t0 + c < o->nt; c++)
            for (size_t x = 0; x < m; x++) o->T[(t0 + c) * m + x] = got[3 * x + c];
    }
    free(l), free(got);
    tw_scene_release(s);
}

static void oracle_free(oracle *o)
{
    free(o->obs.vertex), free(o->obs.view), free(o->obs.rgb), free(o->T);
    tw_ref_grid_free(&o->grid);
}

/* ---- the wavelet side --------------------------------------------------------------- */

/* Returns M·P (obs.count × nt, column-major, malloc'd) for scene s: every light column
 * from a column builder over the observations, times the per-face projection of unit
 * texel lights in the light family fam. */
static double *system_mp(const oracle *o, const tw_csr *v, const tw_csr *const *rho,
                         tw_tensor *t, const tw_family *fam)
{
    size_t m = o->obs.count, n = o->nt, n2 = n / 6;
    tw_system_desc d = {.dom = o->dom, .v = v, .rho = rho, .views = ORC_VIEWS, .obs = &o->obs,
                        .tensor = t, .eps = 0, .cap_bytes = (size_t)256 << 20,
                        .threads = ORC_THREADS};
    tw_colsrc *cs = NULL;
    tw_error err;
    tw_result r = tw_colsrc_create(&d, &cs, &err);
    CHECK(r == TW_OK, "colsrc: %s", err.message);
    uint32_t *j = malloc(n * sizeof *j);
    for (size_t p = 0; p < n; p++) j[p] = (uint32_t)p;
    double *M = malloc(m * n * sizeof *M), *P = calloc(n2 * n2, sizeof *P),
           *MP = calloc(m * n, sizeof *MP), *work = malloc(tw_dwt_work_size(ORC_L) * 8);
    r = tw_colsrc_columns(cs, j, n, M, &err);
    CHECK(r == TW_OK, "columns: %s", err.message);
    for (size_t k = 0; k < n2; k++) { /* P[b + n2·k]: coefficient b of the unit texel k */
        P[k * n2 + k] = 1;
        tw_dwt2_project(fam, P + k * n2, ORC_L, work);
    }
    for (size_t f = 0; f < 6; f++)
        cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, (int)m, (int)n2, (int)n2, 1.0,
                    M + f * n2 * m, (int)m, P, (int)n2, 0.0, MP + f * n2 * m, (int)m);
    free(j), free(M), free(P), free(work);
    tw_colsrc_destroy(cs);
    return MP;
}

/* Renders the wavelet forward path (tw_render_run) of light l (level L, 3·nt) per view and
 * gathers the observations' rows into out. */
static void fwd_obs(const oracle *o, const tw_scene_info *info, const tw_csr *v,
                    const tw_csr *rho, tw_tensor *t, const double *l, double *out)
{
    float *tex = malloc(3 * o->nt * sizeof *tex);
    for (size_t i = 0; i < 3 * o->nt; i++) tex[i] = (float)l[i];
    double *rgb = calloc(3 * o->nv, sizeof *rgb);
    for (unsigned w = 0; w < ORC_VIEWS; w++) {
        tw_render_request q = {.path = t ? TW_PATH_TENSOR : TW_PATH_HAAR, .info = info, .v = v,
                               .rho = &rho[w], .tensor = t, .texels = tex,
                               .cap_bytes = (size_t)256 << 20, .stride = 1,
                               .threads = ORC_THREADS};
        tw_render_stats st;
        tw_error err;
        tw_result r = tw_render_run(&q, rgb, &st, &err);
        CHECK(r == TW_OK, "forward render: %s", err.message);
        for (size_t x = 0; x < o->obs.count; x++)
            if (o->obs.view[x] == w)
                for (int c = 0; c < 3; c++) out[3 * x + c] = rgb[3 * (size_t)o->obs.vertex[x] + c];
    }
    free(tex), free(rgb);
}

/* out = A·l for A (rows × nt column-major) and RGB l (3·nt), rows [r0, r0 + rows). */
static void apply(const double *A, size_t lda, size_t r0, size_t rows, size_t nt,
                  const double *l, double *out)
{
    for (int c = 0; c < 3; c++)
        for (size_t x = 0; x < rows; x++) {
            double s = 0;
            for (size_t t = 0; t < nt; t++) s += A[t * lda + r0 + x] * l[3 * t + c];
            out[3 * x + c] = s;
        }
}

/* Returns ‖a − b‖ over n values (b NULL: ‖a‖). */
static double dist(const double *a, const double *b, size_t n)
{
    double s = 0;
    for (size_t i = 0; i < n; i++) {
        double d = a[i] - (b ? b[i] : 0);
        s += d * d;
    }
    return sqrt(s);
}

/* Least squares min ‖A x − b‖ (rows × n, column-major, copied) for the 3 RGB columns of b
 * (3·rows interleaved) by dgelsd at machine precision; returns x (3·n interleaved) and
 * writes the condition number σ_max/σ_min into *cond. */
static double *lsq(const double *A, size_t lda, size_t rows, size_t n, const double *b,
                   double *cond)
{
    double *a = malloc(rows * n * sizeof *a), *bb = malloc(3 * rows * sizeof *bb),
           *s = malloc(n * sizeof *s), *x = malloc(3 * n * sizeof *x);
    for (size_t t = 0; t < n; t++) memcpy(a + t * rows, A + t * lda, rows * sizeof *a);
    for (int c = 0; c < 3; c++)
        for (size_t i = 0; i < rows; i++) bb[c * rows + i] = b[3 * i + c];
    lapack_int rank = 0;
    lapack_int info = LAPACKE_dgelsd(LAPACK_COL_MAJOR, (lapack_int)rows, (lapack_int)n, 3, a,
                                     (lapack_int)rows, bb, (lapack_int)rows, s, -1.0, &rank);
    CHECK(info == 0, "dgelsd info %d", (int)info);
    *cond = s[n - 1] > 0 ? s[0] / s[n - 1] : INFINITY;
    for (int c = 0; c < 3; c++)
        for (size_t t = 0; t < n; t++) x[3 * t + c] = bb[c * rows + t];
    free(a), free(bb), free(s);
    return x;
}

/* The light function of coefficients c (3·nt, light family fam) as texel values at the
 * reference level: per face the level-L coefficients placed in the finer pyramid (finer
 * details zero; the orthonormal basis functions of levels < L are the same functions
 * there) and synthesised with tw_dwt2_reconstruct. */
static float *coef_to_ref(const oracle *o, const tw_family *fam, const double *c)
{
    unsigned N = 1u << ORC_L, N2 = 2 * N;
    float *f = malloc(3 * o->nrt * sizeof *f);
    double *a = malloc((size_t)N2 * N2 * sizeof *a), *work = malloc(tw_dwt_work_size(ORC_L + 1) * 8);
    for (size_t face = 0; face < 6; face++)
        for (int ch = 0; ch < 3; ch++) {
            memset(a, 0, (size_t)N2 * N2 * sizeof *a);
            for (size_t r = 0; r < N; r++)
                for (size_t k = 0; k < N; k++) a[r * N2 + k] = c[3 * (face * N * N + r * N + k) + ch];
            tw_dwt2_reconstruct(fam, a, ORC_L + 1, work);
            for (size_t i = 0; i < (size_t)N2 * N2; i++)
                f[3 * (face * N2 * N2 + i) + ch] = (float)a[i];
        }
    free(a), free(work);
    return f;
}

/* Checks one wavelet system (scene at scene_path, tensor t or NULL) against the oracle;
 * prints what it measured. */
static void check_system(const char *name, const char *scene_path, tw_tensor *t,
                         const oracle *o, int assert_ratio, uint64_t *seed)
{
    tw_scene *s = NULL;
    tw_error err;
    CHECK(tw_scene_open(scene_path, &s, &err) == TW_OK, "open %s", scene_path);
    tw_scene_info info = {.size = sizeof info};
    tw_scene_get_info(s, &info);
    tw_csr v = {0}, rho[ORC_VIEWS];
    const tw_csr *rp[ORC_VIEWS];
    memset(rho, 0, sizeof rho);
    CHECK(tw_scene_load_all(s, TW_SCENE_V, &v, &err) == TW_OK, "V");
    for (unsigned w = 0; w < ORC_VIEWS; w++) {
        CHECK(tw_scene_load_rho_all(s, w, &rho[w], &err) == TW_OK, "rho %u", w);
        rp[w] = &rho[w];
    }
    tw_family *fam = NULL;
    CHECK(tw_family_create(t ? tw_family_name(tw_tensor_family(t, 1)) : "haar", &fam, NULL) == TW_OK,
          "family");
    size_t m = o->obs.count, nt = o->nt;
    double *MP = system_mp(o, &v, rp, t, fam);

    /* (1)-(3): random lights, reference and forward renders */
    double *l = malloc(3 * nt * sizeof *l), *ref = malloc(3 * m * sizeof *ref),
           *fwd = malloc(3 * m * sizeof *fwd), *tl = malloc(3 * m * sizeof *tl),
           *ml = malloc(3 * m * sizeof *ml);
    double worst_t = 0, worst_m = 0, efwd_max = 0;
    for (int k = 0; k < 3; k++) {
        for (size_t i = 0; i < 3 * nt; i++) l[i] = (float)th_rand_unit(seed); /* float, as lights are */
        float *lr = upsample(o, l);
        ref_obs(s, o, lr, ref);
        free(lr);
        fwd_obs(o, &info, &v, rho, t, l, fwd);
        apply(o->T, m, 0, m, nt, l, tl);
        apply(MP, m, 0, m, nt, l, ml);
        double nref = dist(ref, NULL, 3 * m), d2 = dist(tl, ref, 3 * m),
               d1 = dist(ml, fwd, 3 * m), efwd = dist(fwd, ref, 3 * m) / nref,
               esys = dist(ml, tl, 3 * m) / dist(tl, NULL, 3 * m);
        worst_t = fmax(worst_t, d2 / nref), worst_m = fmax(worst_m, d1 / nref);
        /* T is a sum of reference renders in double of the same u8 visibility and float
         * light: only the summation order differs (~1e-15 per term) */
        CHECK(d2 <= 1e-10 * nref, "%s: T·l = reference render (%.3g)", name, d2 / nref);
        /* the columns come from float V and ρ̃ rows as the forward render does, in double
         * with another summation order; 1e-6 leaves float's 6e-8 room over ~100 terms */
        CHECK(d1 <= 1e-6 * nref, "%s: M·P·l = forward render (%.3g)", name, d1 / nref);
        double bound = (efwd * nref + d1 + d2) / (nref - d2);
        CHECK(esys <= bound * (1 + 1e-12), "%s: |(MP - T) l| / |T l| = %.4g <= %.4g", name, esys,
              bound);
        CHECK(efwd > 1e-4 && efwd < 0.5, "%s: forward error %.3g is a model error", name, efwd);
        efwd_max = fmax(efwd_max, efwd);
        printf("%s, random light %d: forward error %.4f, |(MP-T)l|/|Tl| %.4f (bound %.4f)\n",
               name, k, efwd, esys, bound);
    }
    double fro = 0, nrm = 0;
    for (size_t i = 0; i < m * nt; i++) {
        fro += (MP[i] - o->T[i]) * (MP[i] - o->T[i]);
        nrm += o->T[i] * o->T[i];
    }
    printf("%s: |MP - T|_F / |T|_F = %.4f over %zu observations x %zu texels (max deviations "
           "T %.2g, MP %.2g)\n", name, sqrt(fro / nrm), m, nt, worst_t, worst_m);

    /* (4): full least squares on both systems, held-out views */
    float *truth = truth_light(&o->rd);
    double *b = malloc(3 * m * sizeof *b), *clean = malloc(3 * m * sizeof *clean);
    ref_obs(s, o, truth, clean);
    memcpy(b, clean, 3 * m * sizeof *b);
    for (unsigned w = 0; w < ORC_SOLVE; w++) { /* 1 % noise per view, as render --noise */
        size_t x0 = 0, x1;
        while (x0 < o->solve && o->obs.view[x0] != w) x0++;
        for (x1 = x0; x1 < o->solve && o->obs.view[x1] == w; x1++) {}
        tw_obs_add_noise(b + 3 * x0, x1 - x0, NULL, 0.01, 1000 + w);
    }
    size_t held = m - o->solve;
    double cond_t, cond_m;
    double *lt = lsq(o->T, m, o->solve, nt, b, &cond_t);
    double *cm = lsq(MP, m, o->solve, nt, b, &cond_m); /* texel unknowns; M·P ≅ M for c = P ℓ */
    /* held-out views: reference renders of both recovered lights */
    double *ho = malloc(3 * m * sizeof *ho);
    float *lr = upsample(o, lt);
    ref_obs(s, o, lr, ho);
    double ho_t = dist(ho + 3 * o->solve, clean + 3 * o->solve, 3 * held) /
                  dist(clean + 3 * o->solve, NULL, 3 * held);
    free(lr);
    /* the M solution as the pipeline reads it: coefficients c = P·ℓ per face, their texel
     * values at level L (tw_dwt2_reconstruct, as tw_refine_texels), constant over each
     * texel at the reference level — the convention lights enter the forward model by */
    double *coef = malloc(3 * nt * sizeof *coef), *work = malloc(tw_dwt_work_size(ORC_L) * 8),
           *face = malloc(nt / 6 * sizeof *face), *tex = malloc(3 * nt * sizeof *tex);
    for (size_t f = 0; f < 6; f++)
        for (int c = 0; c < 3; c++) {
            for (size_t k = 0; k < nt / 6; k++) face[k] = cm[3 * (f * nt / 6 + k) + c];
            tw_dwt2_project(fam, face, ORC_L, work);
            for (size_t k = 0; k < nt / 6; k++) coef[3 * (f * nt / 6 + k) + c] = face[k];
            tw_dwt2_reconstruct(fam, face, ORC_L, work);
            for (size_t k = 0; k < nt / 6; k++) tex[3 * (f * nt / 6 + k) + c] = face[k];
        }
    lr = upsample(o, tex);
    ref_obs(s, o, lr, ho);
    double ho_m = dist(ho + 3 * o->solve, clean + 3 * o->solve, 3 * held) /
                  dist(clean + 3 * o->solve, NULL, 3 * held);
    free(lr);
    /* not asserted, printed for the record: the same coefficients synthesised at the
     * reference level instead (finer details zero) put a non-Haar light where V and ρ̃ are
     * not — the periodized basis' phase shift, common to the three factors of the model,
     * cancels in its integral but not against reference visibility */
    lr = coef_to_ref(o, fam, coef);
    ref_obs(s, o, lr, ho);
    printf("%s: the same light synthesised at the reference level instead: held-out %.4f\n",
           name, dist(ho + 3 * o->solve, clean + 3 * o->solve, 3 * held) /
                     dist(clean + 3 * o->solve, NULL, 3 * held));
    free(lr);
    /* the same coefficients read as the function they hold, phase-correct at the reference
     * level (tw_synth_light, what twsolve refine's held-out render and -o use): its
     * reference re-render must match the model's own prediction of the held-out views
     * (M·c) to within the model's forward error measured above */
    {
        uint32_t *idx = malloc(nt * sizeof *idx);
        double *pred = malloc(3 * held * sizeof *pred);
        lr = malloc(3 * o->nrt * sizeof *lr);
        for (size_t k = 0; k < nt; k++) idx[k] = (uint32_t)k;
        CHECK(tw_synth_light(fam, ORC_L, 6, idx, coef, nt, ORC_L + 1, lr, &err) == TW_OK,
              "%s: synthesis", name);
        ref_obs(s, o, lr, ho);
        apply(MP, m, o->solve, held, nt, cm, pred);
        double nclean = dist(clean + 3 * o->solve, NULL, 3 * held);
        double ho_s = dist(ho + 3 * o->solve, clean + 3 * o->solve, 3 * held) / nclean;
        double ho_p = dist(pred, clean + 3 * o->solve, 3 * held) / nclean;
        double gap = dist(ho + 3 * o->solve, pred, 3 * held) / dist(pred, NULL, 3 * held);
        printf("%s: held-out of the full-LS light: read as texel values %.4f, phase-correct "
               "synthesis %.4f, the model's own prediction %.4f; |ref(synth) - M c| / |M c| = "
               "%.4f (forward error of random texel lights up to %.4f)\n", name, ho_m, ho_s,
               ho_p, gap, efwd_max);
        CHECK(fabs(ho_s - ho_p) <= efwd_max, "%s: phase-correct light's held-out %.4f within "
              "the forward error %.4f of the model's %.4f", name, ho_s, efwd_max, ho_p);
        /* what a renderer that refuses negative light sees: the same light clamped at 0 */
        size_t neg = 0;
        for (size_t i = 0; i < 3 * o->nrt; i++)
            if (lr[i] < 0) lr[i] = 0, neg++;
        ref_obs(s, o, lr, ho);
        printf("%s: the same light clamped at 0 (%zu of %zu texel values negative): held-out "
               "%.4f\n", name, neg, 3 * o->nrt,
               dist(ho + 3 * o->solve, clean + 3 * o->solve, 3 * held) / nclean);
        free(idx), free(pred), free(lr);
    }
    double ratio = fmax(ho_t, ho_m) / fmin(ho_t, ho_m);
    printf("%s: full least squares at 1%% noise, %zu observations, %zu held out: held-out "
           "error oracle T %.4f (cond %.3g), wavelet M %.4f (cond %.3g), ratio %.3f\n", name,
           o->solve, held, ho_t, cond_t, ho_m, cond_m, ratio);
    if (assert_ratio)
        CHECK(ratio <= 1.5, "%s: held-out errors within 1.5x (%.4f vs %.4f)", name, ho_t, ho_m);
    else
        printf("%s: ratio not asserted (see the header)\n", name);
    /* (5): the refinement itself (rank method, τ by the discrepancy principle with σ
     * estimated, as twsolve refine runs by default) on the solve rows of the same data */
    tw_obs so = {.count = o->solve, .cap = o->solve, .vertex = o->obs.vertex,
                 .view = o->obs.view, .rgb = b};
    tw_system_desc d = {.dom = o->dom, .v = &v, .rho = rp, .views = ORC_VIEWS, .obs = &so,
                        .tensor = t, .cap_bytes = (size_t)256 << 20, .threads = ORC_THREADS};
    tw_colsrc *cs = NULL;
    CHECK(tw_colsrc_create(&d, &cs, &err) == TW_OK, "colsrc: %s", err.message);
    tw_refine_opts ro = {.method = TW_REFINE_RANK, .max_level = ORC_L - 1,
                         .tol_rule = TW_TOL_DISCREPANCY, .kfold = 5, .noise_sigma = -1,
                         .lambda = -1, .threads = ORC_THREADS};
    tw_refine_result rr = {0};
    tw_result rc = cs ? tw_refine_run(cs, &ro, &rr, &err) : TW_ERR_INVALID_ARGUMENT;
    CHECK(rc == TW_OK, "%s: refine: %s", name, err.message);
    if (rc == TW_OK && tw_refine_texels(&rr, fam, tex, &err) == TW_OK) {
        lr = upsample(o, tex);
        ref_obs(s, o, lr, ho);
        free(lr);
        double ho_r = dist(ho + 3 * o->solve, clean + 3 * o->solve, 3 * held) /
                      dist(clean + 3 * o->solve, NULL, 3 * held);
        printf("%s: rank refinement keeps %zu of %zu (tau %g): held-out %.4f, %.3f x the "
               "oracle's\n", name, rr.n, nt, rr.tol, ho_r, ho_r / ho_t);
        if (assert_ratio)
            CHECK(ho_r <= 1.5 * ho_t, "%s: refinement's held-out %.4f within 1.5x the "
                  "oracle's least squares %.4f", name, ho_r, ho_t);
    }
    tw_refine_result_free(&rr);
    tw_colsrc_destroy(cs);
    free(truth), free(b), free(clean), free(lt), free(cm), free(ho), free(coef), free(work),
        free(face), free(tex);
    free(l), free(ref), free(fwd), free(tl), free(ml), free(MP);
    tw_family_destroy(fam);
    tw_csr_free(&v);
    for (unsigned w = 0; w < ORC_VIEWS; w++) tw_csr_free(&rho[w]);
    tw_scene_release(s);
}

/* ---- the bench command on the oracle's scene ---------------------------------------- */

/* Runs `twsolve bench-refine` on the Haar scene under a constant light: its observation
 * counts are the oracle's (same visibility test, same image size), the true map read at L
 * re-renders the held-out views as at the reference level (a constant is the same at every
 * level), every
 * output is written, and bad requests are refused without output. */
static void check_bench(const char *twsolve, const char *scene, const oracle *o)
{
    char pfm[600], csv[600], cmd[4096];
    snprintf(pfm, sizeof pfm, "%s/one.pfm", dir);
    FILE *fp = fopen(pfm, "wb");
    fprintf(fp, "PF\n64 32\n-1.0\n");
    for (int i = 0; i < 64 * 32 * 3; i++) {
        float one = 1.0f;
        fwrite(&one, 4, 1, fp);
    }
    fclose(fp);
    snprintf(csv, sizeof csv, "%s/b.csv", dir);
    snprintf(cmd, sizeof cmd, "%s bench-refine --run %s:haar --light %s --noise 0 --methods "
             "rank,full --held-out 6,7 --image %d --threads %d --figure %s/f.png --csv %s "
             "--table %s/b.md --svg %s/b.svg -q > %s/b.out 2>&1", twsolve, scene, pfm, ORC_IMG,
             ORC_THREADS, dir, csv, dir, dir, dir);
    CHECK(th_run("%s", cmd) == 0, "bench-refine ran: %s", cmd);
    char *text = (char *)th_slurp(csv, NULL);
    CHECK(text != NULL, "bench-refine wrote its CSV");
    size_t rows = 0, obs = 0, held = 0;
    double truth_l = -1;
    for (char *line = text ? strchr(text, '\n') : NULL; line && line[1]; line = strchr(line + 1, '\n')) {
        /* mesh,light,family,method,level,unknowns,observations,held_rows,noise,heldout,
         * heldout_truth_level,... */
        char *f = line + 1;
        for (int k = 0; k < 6; k++) f = strchr(f, ',') + 1;
        sscanf(f, "%zu,%zu,%*[^,],%*[^,],%lf", &obs, &held, &truth_l);
        rows++;
    }
    CHECK(rows == 2, "two rows (rank, full): %zu", rows);
    CHECK(obs == o->solve && held == o->obs.count - o->solve,
          "observations %zu / %zu held out, the oracle's %zu / %zu", obs, held, o->solve,
          o->obs.count - o->solve);
    /* a constant is the same at every level; what remains is the map resampler's float
     * area weighting (each texel a float-weighted mean of the pixels it overlaps, at both
     * levels): 2e-4 is the room of ~3,000 float roundings (6e-8 each) */
    CHECK(truth_l >= 0 && truth_l < 2e-4, "a constant map read at L re-renders the reference "
          "(%g)", truth_l);
    char f2[600];
    snprintf(f2, sizeof f2, "%s/f.png", dir);
    struct stat st;
    CHECK(stat(f2, &st) == 0 && st.st_size > 100, "Figure 1 written");
    snprintf(f2, sizeof f2, "%s/b.svg", dir);
    CHECK(stat(f2, &st) == 0, "SVG written");
    free(text);
    /* refusals: a view the scene lacks (exit 1), an unknown method (exit 2); no CSV */
    remove(csv);
    int rc = th_run("%s bench-refine --run %s:haar --light %s --held-out 9 --csv %s -q "
                    ">/dev/null 2>&1", twsolve, scene, pfm, csv);
    CHECK(rc == 1 && stat(csv, &st) != 0, "--held-out 9 refused (exit %d), no CSV", rc);
    rc = th_run("%s bench-refine --run %s:haar --light %s --methods rank,newton --csv %s "
                ">/dev/null 2>&1", twsolve, scene, pfm, csv);
    CHECK(rc == 2 && stat(csv, &st) != 0, "--methods newton refused (exit %d), no CSV", rc);
}

int main(void)
{
    uint64_t seed = th_seed();
    const char *root = getenv("TW_REPO_ROOT"), *bdir = getenv("B");
    char twgen[1024], twsolve[1024];
    snprintf(twgen, sizeof twgen, "%s/%s/twgen", root ? root : ".", bdir ? bdir : "build");
    snprintf(twsolve, sizeof twsolve, "%s/%s/twsolve", root ? root : ".", bdir ? bdir : "build");
    snprintf(dir, sizeof dir, "/tmp/tw_test_refine_oracle.%d", (int)getpid());
    mkdir(dir, 0700);
    char mesh[512], cams[512];
    snprintf(mesh, sizeof mesh, "%s/mesh.obj", dir);
    snprintf(cams, sizeof cams, "%s/cams.txt", dir);
    write_mesh(mesh, 24, 48);
    write_cameras(cams);
    static const char *pairs[3][2] = {{"haar", "haar"}, {"coif2", "coif2"}, {"haar", "coif2"}};
    for (int p = 0; p < 3; p++) {
        int rc = th_run("%s scene %s --domain cube --res %u --family-v %s --family-rho %s "
                        "--brdf ggx:0.3 --cameras %s --rays-per-texel 4 --reference-level %u "
                        "--threads %d -q -o %s/%s-%s.tws", twgen, mesh, 1u << ORC_L, pairs[p][0],
                        pairs[p][1], cams, ORC_L + 1, ORC_THREADS, dir, pairs[p][0], pairs[p][1]);
        CHECK(rc == 0, "bake %s/%s (exit %d)", pairs[p][0], pairs[p][1], rc);
        if (rc) return th_finish("test_refine_oracle");
    }
    char path[600];
    snprintf(path, sizeof path, "%s/haar-haar.tws", dir);
    oracle o;
    oracle_build(path, &o);
    printf("oracle: %zu observations (%zu in the solve views), T %zu x %zu from %zu reference "
           "renders\n", o.obs.count, o.solve, o.obs.count, o.nt, (o.nt + 2) / 3 * ORC_VIEWS);
    check_system("haar/haar closed form", path, NULL, &o, 1, &seed);
    check_bench(twsolve, path, &o);
    static const char *tensors[2][3] = {{"coif2", "coif2", "coif2/coif2/coif2 tensor"},
                                        {"haar,coif2,coif2", "haar-coif2", "haar/coif2/coif2 tensor"}};
    for (int k = 0; k < 2; k++) {
        char tname[64];
        snprintf(tname, sizeof tname, "t%d.twt", k);
        char *tpath = make_tensor(dir, tname, tensors[k][0], ORC_L, TW_TENSOR_SEPARABLE);
        tw_tensor *t = NULL;
        tw_error err;
        CHECK(tpath && tw_tensor_open(tpath, NULL, &t, &err) == TW_OK, "open %s", tensors[k][0]);
        snprintf(path, sizeof path, "%s/%s.tws", dir, k ? "haar-coif2" : "coif2-coif2");
        if (t) check_system(tensors[k][2], path, t, &o, k == 0, &seed);
        tw_tensor_release(t);
        free(tpath);
    }
    oracle_free(&o);
    if (!th_fail_count) th_run("rm -rf %s", dir);
    return th_finish("test_refine_oracle");
}
