/* bench_refine_cmd.c — twsolve bench-refine: error against run time of the inverse
 * problem.  For every run (a baked multi-view scene with its tensor, or a Haar scene on the
 * closed form), every true map, every noise level and every method: synthesise the
 * observations of the solve views (the reference path plus seeded noise, invariant 1 of
 * bench_refine_internal.h), refine, and measure the held-out views, the light errors, the
 * coefficients kept, the rank, the condition and the time; the gradient baseline aims at
 * the rank method's held-out error of the same configuration.  Writes CSV, Markdown and
 * SVG, and the seed's Figure 1 (the light after each refinement step, one row per family)
 * as a PNG. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "io/latlong.h"
#include "format/common/atomic_internal.h"
#include "format/common/error_internal.h"
#include "solver/cli/bench_refine_internal.h"
#include "solver/cli/commands_internal.h"
#include "solver/cli/refine_cmd_internal.h"
#include "solver/render/csr_internal.h"
#include "solver/render/eval_internal.h"
#include "solver/render/light_internal.h"
#include "solver/render/light_synth_internal.h"
#include "solver/observe/obs_internal.h"
#include "solver/render/reference_internal.h"
#include "solver/refine/gradient_internal.h"
#include "solver/refine/refine_internal.h"
#include "solver/refine/setup_internal.h"
#include "triwave/family.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

#define BRF_MAX 32            /* entries of each list */
#define BRF_THUMBS 8          /* Figure 1: thumbnails per row */

static const char *brf_prog = "twsolve bench-refine";

/* Prints the usage to fp. */
static void brf_usage(FILE *fp)
{
    fprintf(fp,
        "usage: twsolve bench-refine --run SCENE.tws:TENSOR.twt|haar [--run ...] --light MAP\n"
        "                            [--light ...] [options]\n\n"
        "Inverse rendering measured: for every run, map, noise level and method, observe the\n"
        "solve views through the reference path (no wavelets, no tensor) plus seeded noise,\n"
        "recover the light, and report the held-out-view error (reference path under the\n"
        "recovered light vs the clean truth on views the solve did not use), the light error\n"
        "vs the truth at the scene's level and at the reference level, coefficients kept,\n"
        "rank, condition and time (columns / rank tests / solve).\n"
        "  --run S:T           scene S (several views, reference visibility) with tensor T,\n"
        "                      or S:haar for the Haar closed form (repeatable, up to %d)\n"
        "  --light FILE        true environment map (repeatable, up to %d)\n"
        "  --noise LIST        relative noise levels R, comma list (0,0.01,0.05)\n"
        "  --methods LIST      of data, rank, magnitude, full, tikhonov, gradient (all six);\n"
        "                      gradient stops at the rank method's held-out error\n"
        "  --allow-negative    no L >= 0 constraint (default: every method's light >= 0)\n"
        "  --held-out LIST     views held out (default: the last two)\n"
        "  --early LIST        also stop the rank method early at these coefficient counts\n"
        "                      (its tau fixed at the full run's; rows rank@K)\n"
        "  --max-level N       deepest wavelet level offered (default L - 1)\n"
        "  --rank-tol T|auto   rank tolerance, or auto (discrepancy principle; default)\n"
        "  --grad-steps N      gradient: Adam steps at most (2000)\n"
        "  --grad-every N      gradient: steps between held-out probes (200)\n"
        "  --image N           image size (N x N) of the visibility test (256)\n"
        "  --seed S            noise seed; view K uses S + K (1)\n"
        "  --figure FILE.png   Figure 1: the rank method's light after each step, one row per\n"
        "                      run of the first run's mesh, under --figure-light K (0) at\n"
        "                      --figure-noise R (the first noise level)\n"
        "  --csv FILE --table FILE.md --svg FILE   outputs (atomic)\n"
        "  --clamp-negative    clamp negative pixels of the maps to 0 instead of failing\n"
        "  --latlong-convention C  axes of lat-long --light maps: openexr (default),\n"
        "                      mitsuba, blender or pbrt (docs/CONVENTIONS.md)\n"
        "  --mem-mb N          memory cap of the solver and the column builder (2048)\n"
        "  --threads N         worker threads (0 = all cores, default)\n"
        "  -q                  quiet\n"
        "Exit status: 0 ok, 1 failure, 2 usage.\n", BRF_MAX, BRF_MAX);
}

/* ---- flags -------------------------------------------------------------------------- */

/* Parsed flags (paths borrowed from argv except the run scenes). */
typedef struct brf_args {
    char *scene[BRF_MAX];                /* run scenes (owned) */
    const char *tensor[BRF_MAX];         /* run tensors, NULL = Haar closed form */
    size_t nrun;
    const char *light[BRF_MAX];
    size_t nlight;
    double noise[BRF_MAX];
    size_t nnoise;
    tw_refine_method method[8];
    size_t nmethod;
    long held[BRF_MAX];
    size_t nheld;
    long early[BRF_MAX];                 /* --early: coefficient caps of the rank method */
    size_t nearly;
    long max_level;                      /* −1: L − 1 */
    double rank_tol;                     /* < 0: auto */
    long grad_steps, grad_every, image, mem_mb, threads;
    unsigned long long seed;
    const char *figure, *csv, *table, *svg;
    long figure_light;
    double figure_noise;                 /* < 0: the first noise level */
    int quiet;
    int clamp;                           /* --clamp-negative */
    int allow_negative;                  /* --allow-negative: no L >= 0 constraint */
    int latlong;                         /* --latlong-convention (io/latlong.h) */
} brf_args;

/* Parses a comma list of at most BRF_MAX doubles in [lo, hi] (or longs when out_l is set);
 * returns the count or −1 after a message (tw_cli_parse_double_list). */
static int brf_list(const char *flag, const char *s, double lo, double hi, double *out_d,
                    long *out_l)
{
    return out_l ? tw_cli_parse_long_list(brf_prog, flag, s, (long)lo, (long)hi, BRF_MAX, out_l)
                 : tw_cli_parse_double_list(brf_prog, flag, s, lo, hi, BRF_MAX, out_d);
}

/* Parses --methods into a; returns −1 after a message. */
static int brf_methods(const char *s, brf_args *a)
{
    static const struct { const char *w; tw_refine_method m; } names[] = {
        {"rank", TW_REFINE_RANK}, {"magnitude", TW_REFINE_MAGNITUDE}, {"full", TW_REFINE_FULL},
        {"tikhonov", TW_REFINE_TIKHONOV}, {"gradient", TW_REFINE_GRADIENT},
        {"data", TW_REFINE_DATA}};
    char *buf = NULL, *items[8];
    int nitems = tw_cli_split_list(brf_prog, "--methods", s, 8, &buf, items);
    if (nitems < 0) return -1;
    a->nmethod = 0;
    for (int t = 0; t < nitems; t++) {
        const char *tok = items[t];
        size_t k = 0;
        while (k < 6 && strcmp(tok, names[k].w)) k++;
        if (k == 6) {
            fprintf(stderr, "%s: --methods: '%s' is not data, rank, magnitude, full, tikhonov or "
                    "gradient\n", brf_prog, tok);
            free(buf);
            return -1;
        }
        for (size_t i = 0; i < a->nmethod; i++)
            if (a->method[i] == names[k].m) {
                fprintf(stderr, "%s: --methods: '%s' given twice\n", brf_prog, tok);
                free(buf);
                return -1;
            }
        a->method[a->nmethod++] = names[k].m;
    }
    free(buf);
    return 0;
}

/* Parses one --run S:T into a; returns −1 after a message. */
static int brf_run(const char *val, brf_args *a)
{
    const char *colon = strrchr(val, ':');
    if (!colon || colon == val || !colon[1]) {
        fprintf(stderr, "%s: --run: '%s' is not SCENE:TENSOR or SCENE:haar\n", brf_prog, val);
        return -1;
    }
    if (a->nrun == BRF_MAX) {
        fprintf(stderr, "%s: more than %d --run\n", brf_prog, BRF_MAX);
        return -1;
    }
    a->scene[a->nrun] = strndup(val, (size_t)(colon - val));
    a->tensor[a->nrun] = strcmp(colon + 1, "haar") ? colon + 1 : NULL;
    return a->scene[a->nrun++] ? 0 : -1;
}

/* Parses argv into *a; returns −1 (usage), 1 (--help) or 0. */
static int brf_parse(int argc, char **argv, brf_args *a)
{
    *a = (brf_args){.max_level = -1, .rank_tol = -1, .grad_steps = 2000, .grad_every = 200,
                    .image = 256, .mem_mb = 2048, .seed = 1, .figure_noise = -1};
    a->noise[0] = 0, a->noise[1] = 0.01, a->noise[2] = 0.05, a->nnoise = 3;
    brf_methods("data,rank,magnitude,full,tikhonov,gradient", a);
    for (int i = 1; i < argc; i++) {
        const char *f = argv[i], *val = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(f, "--help") || !strcmp(f, "-h")) return 1;
        if (!strcmp(f, "-q") || !strcmp(f, "--clamp-negative") ||
            !strcmp(f, "--allow-negative")) {
            if (f[1] == 'q') a->quiet = 1;
            else if (f[2] == 'c') a->clamp = 1;
            else a->allow_negative = 1;
            continue;
        }
        static const char *valued[] = {"--run", "--light", "--noise", "--methods", "--held-out",
            "--max-level", "--rank-tol", "--grad-steps", "--grad-every", "--image", "--seed",
            "--figure", "--figure-light", "--figure-noise", "--csv", "--table", "--svg",
            "--mem-mb", "--threads", "--latlong-convention", "--early"};
        size_t k = 0, nvalued = sizeof valued / sizeof *valued;
        while (k < nvalued && strcmp(f, valued[k])) k++;
        if (k == nvalued) {
            tw_cli_unknown_flag(brf_prog, f);
            return -1;
        }
        if (!val) {
            fprintf(stderr, "%s: %s needs a value\n", brf_prog, f);
            return -1;
        }
        i++;
        int n = 0;
        if (!strcmp(f, "--run")) n = brf_run(val, a);
        else if (!strcmp(f, "--latlong-convention")) {
            if (tw_latlong_convention_flag(brf_prog, val, &a->latlong)) return -1;
        } else if (!strcmp(f, "--light")) {
            if (a->nlight == BRF_MAX) n = -1;
            else a->light[a->nlight++] = val;
        } else if (!strcmp(f, "--noise")) {
            n = brf_list(f, val, 0, 10, a->noise, NULL);
            if (n > 0) a->nnoise = (size_t)n;
        } else if (!strcmp(f, "--methods")) n = brf_methods(val, a);
        else if (!strcmp(f, "--early")) {
            n = brf_list(f, val, 1, 1L << 30, NULL, a->early);
            if (n > 0) a->nearly = (size_t)n;
        }
        else if (!strcmp(f, "--held-out")) {
            n = brf_list(f, val, 0, 255, NULL, a->held);
            if (n > 0) a->nheld = (size_t)n;
        } else if (!strcmp(f, "--max-level")) n = tw_cli_parse_long(brf_prog, f, val, 0, 30, &a->max_level);
        else if (!strcmp(f, "--rank-tol")) {
            if (strcmp(val, "auto")) n = tw_cli_parse_double(brf_prog, f, val, 1e-16, 1, &a->rank_tol);
        } else if (!strcmp(f, "--grad-steps")) n = tw_cli_parse_long(brf_prog, f, val, 1, 1000000, &a->grad_steps);
        else if (!strcmp(f, "--grad-every")) n = tw_cli_parse_long(brf_prog, f, val, 1, 1000000, &a->grad_every);
        else if (!strcmp(f, "--image")) n = tw_cli_parse_long(brf_prog, f, val, 8, 8192, &a->image);
        else if (!strcmp(f, "--seed")) {
            char *end = NULL;
            a->seed = strtoull(val, &end, 10);
            if (!*val || *end || *val == '-') {
                fprintf(stderr, "%s: --seed: '%s' is not an unsigned integer\n", brf_prog, val);
                n = -1;
            }
        } else if (!strcmp(f, "--figure")) a->figure = val;
        else if (!strcmp(f, "--figure-light")) n = tw_cli_parse_long(brf_prog, f, val, 0, BRF_MAX - 1, &a->figure_light);
        else if (!strcmp(f, "--figure-noise")) n = tw_cli_parse_double(brf_prog, f, val, 0, 10, &a->figure_noise);
        else if (!strcmp(f, "--csv")) a->csv = val;
        else if (!strcmp(f, "--table")) a->table = val;
        else if (!strcmp(f, "--svg")) a->svg = val;
        else if (!strcmp(f, "--mem-mb")) n = tw_cli_parse_long(brf_prog, f, val, 1, 1L << 20, &a->mem_mb);
        else if (!strcmp(f, "--threads")) n = tw_cli_parse_long(brf_prog, f, val, 0, 4096, &a->threads);
        else {
            tw_cli_unknown_flag(brf_prog, f);
            return -1;
        }
        if (n < 0) return -1;
    }
    if (!a->nrun || !a->nlight) {
        fprintf(stderr, "%s: at least one --run and one --light are required\n", brf_prog);
        return -1;
    }
    if (a->figure_light >= (long)a->nlight) {
        fprintf(stderr, "%s: --figure-light %ld: only %zu --light given\n", brf_prog,
                a->figure_light, a->nlight);
        return -1;
    }
    if (a->figure_noise < 0) a->figure_noise = a->noise[0];
    return 0;
}

/* Frees the scene names brf_parse duplicated. */
static void brf_args_free(brf_args *a)
{
    for (size_t i = 0; i < a->nrun; i++) free(a->scene[i]);
    a->nrun = 0;
}

/* ---- one run: scene, rows, observations, column builder ----------------------------- */

/* Everything one run holds (owned unless noted). */
typedef struct brf_scene {
    const char *path;           /* scene path (borrowed) */
    tw_scene *scene;
    tw_scene_info info;
    tw_tensor *tensor;          /* NULL: Haar closed form */
    tw_family *haar;            /* the light family of the closed form */
    const tw_family *fam;       /* light family (borrowed from tensor or haar) */
    unsigned views;
    size_t nv, nt, nrt;         /* vertices, texels at L and at the reference level */
    tw_domain rd;               /* reference domain */
    tw_ref_grid grid;
    tw_csr v, rho[256];         /* V rows; ρ̃ rows of every view */
    const tw_csr *rp[256];
    uint8_t *seen;              /* views × nv: the view sees the vertex */
    uint8_t held[256];          /* 1: view held out */
    tw_obs obs;                 /* solve rows (views not held out) */
    tw_obs hobs;                /* held-out rows, clean truth in rgb */
    tw_colsrc *cs;
    char label[160];
} brf_scene;

/* Releases what brf_scene_open allocated. */
static void brf_scene_free(brf_scene *s)
{
    tw_colsrc_destroy(s->cs);
    tw_obs_free(&s->obs);
    tw_obs_free(&s->hobs);
    free(s->seen);
    for (unsigned w = 0; w < s->views; w++) tw_csr_free(&s->rho[w]);
    tw_csr_free(&s->v);
    tw_ref_grid_free(&s->grid);
    tw_family_destroy(s->haar);
    tw_tensor_release(s->tensor);
    tw_scene_release(s->scene);
    memset(s, 0, sizeof *s);
}

/* Appends (vertex v, view w) to o (capacity reserved by the caller). */
static void brf_obs_push(tw_obs *o, uint32_t v, uint32_t w)
{
    o->vertex[o->count] = v;
    o->view[o->count++] = w;
}

/* Opens run `path` (tensor `tpath` or NULL), loads its rows, finds what each view sees and
 * splits the rows into solve and held-out observations; creates the column builder. */
static tw_result brf_scene_open(const brf_args *a, const char *path, const char *tpath,
                                unsigned threads, brf_scene *s, tw_error *err)
{
    memset(s, 0, sizeof *s);
    s->path = path;
    tw_result r = tw_scene_open(path, &s->scene, err);
    if (r != TW_OK) return r;
    s->info = (tw_scene_info){.size = sizeof s->info};
    if (tw_scene_get_info(s->scene, &s->info) != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: cannot read the scene info", path);
    s->views = tw_scene_view_count(s->scene);
    s->nv = (size_t)s->info.vertex_count;
    if (!s->info.reference_level)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: no reference visibility (bake "
                            "with --reference-level): the observations need the reference "
                            "path", path);
    if (s->views > 256 || s->views < 2)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: %u views; the bench needs 2 to "
                            "256 (solve and held-out views)", path, s->views);
    size_t nheld = a->nheld ? a->nheld : 2;
    for (size_t h = 0; h < nheld; h++) {
        long w = a->nheld ? a->held[h] : (long)s->views - 2 + (long)h;
        if (w >= (long)s->views)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: --held-out %ld: the scene "
                                "has %u views", path, w, s->views);
        s->held[w] = 1;
    }
    size_t nsolve = 0;
    for (unsigned w = 0; w < s->views; w++) nsolve += !s->held[w];
    if (!nsolve)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: every view is held out", path);
    if (tpath) {
        if ((r = tw_tensor_open(tpath, NULL, &s->tensor, err)) != TW_OK) return r;
        /* the pairing checks of twsolve refine (solver/refine/setup_internal.h) */
        if ((r = tw_refine_check_pair(&s->info, path, s->tensor, tpath, err)) != TW_OK)
            return r;
        s->fam = tw_tensor_family(s->tensor, 1);
    } else {
        if ((r = tw_refine_check_pair(&s->info, path, NULL, NULL, err)) != TW_OK) return r;
        if ((r = tw_family_create("haar", &s->haar, err)) != TW_OK) return r;
        s->fam = s->haar;
    }
    if ((r = tw_refine_check_max_level(&s->info, path, a->max_level, err)) != TW_OK) return r;
    snprintf(s->label, sizeof s->label, "%.40s/%.40s/%.40s%s", s->info.family_v,
             tw_family_name(s->fam), s->info.family_rho, tpath ? "" : " (closed form)");
    tw_domain_init(&s->rd, s->info.domain.kind, s->info.reference_level);
    s->nt = tw_domain_texels(&s->info.domain), s->nrt = tw_domain_texels(&s->rd);
    if ((r = tw_ref_grid_create(&s->rd, 1, &s->grid, err)) != TW_OK) return r;
    if ((r = tw_scene_load_all(s->scene, TW_SCENE_V, &s->v, err)) != TW_OK) return r;
    for (unsigned w = 0; w < s->views; w++) {
        if ((r = tw_scene_load_rho_all(s->scene, w, &s->rho[w], err)) != TW_OK) return r;
        s->rp[w] = &s->rho[w];
    }
    size_t cap = (size_t)s->views * s->nv;
    s->seen = calloc(cap ? cap : 1, 1);
    int64_t *pix = malloc((s->nv ? s->nv : 1) * sizeof *pix);
    tw_obs *o[2] = {&s->obs, &s->hobs};
    for (int k = 0; k < 2; k++) {
        o[k]->vertex = malloc((cap ? cap : 1) * sizeof *o[k]->vertex);
        o[k]->view = malloc((cap ? cap : 1) * sizeof *o[k]->view);
        o[k]->rgb = malloc(3 * (cap ? cap : 1) * sizeof *o[k]->rgb);
        o[k]->cap = cap;
    }
    if (!s->seen || !pix || !s->obs.rgb || !s->hobs.rgb || !s->obs.view || !s->hobs.view ||
        !s->obs.vertex || !s->hobs.vertex) {
        free(pix);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu observations", cap);
    }
    for (unsigned w = 0; w < s->views && r == TW_OK; w++) {
        r = tw_obs_visible_pixels(s->scene, w, (unsigned)a->image, (unsigned)a->image, pix, err);
        for (size_t v = 0; v < s->nv && r == TW_OK; v++)
            if (pix[v] >= 0) {
                s->seen[(size_t)w * s->nv + v] = 1;
                brf_obs_push(s->held[w] ? &s->hobs : &s->obs, (uint32_t)v, w);
            }
    }
    free(pix);
    if (r != TW_OK) return r;
    if (!s->obs.count || !s->hobs.count)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: the %s views see no vertex at "
                            "%ldx%ld", path, s->obs.count ? "held-out" : "solve", a->image,
                            a->image);
    tw_system_desc d = {.dom = s->info.domain, .v = &s->v, .rho = s->rp, .views = s->views,
                        .obs = &s->obs, .tensor = s->tensor, .eps = 0,
                        .cap_bytes = (size_t)a->mem_mb << 20, .threads = threads};
    return tw_colsrc_create(&d, &s->cs, err);
}

/* Renders the reference path of view w under per-reference-texel light `light` into rgb
 * (3·nv). */
static tw_result brf_render(brf_scene *s, unsigned w, const float *light, unsigned threads,
                            double *rgb, tw_error *err)
{
    tw_scene_view sv;
    tw_result r = tw_scene_get_view(s->scene, w, &sv, err);
    if (r != TW_OK) return r;
    tw_ref_job job = {.grid = &s->grid, .light = light, .eye = sv.eye, .stride = 1,
                      .threads = threads};
    return tw_render_reference(s->scene, &job, rgb, NULL, err);
}

/* Renders the held-out views under `light` (reference level) and returns the relative RMS
 * against s->hobs (the clean truth) in *rms. */
static tw_result brf_heldout(brf_scene *s, const float *light, unsigned threads, double *rms,
                             tw_error *err)
{
    double *rgb = malloc(3 * (s->nv ? s->nv : 1) * sizeof *rgb),
           *got = malloc(3 * s->hobs.count * sizeof *got);
    tw_result r = rgb && got ? TW_OK : tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    for (unsigned w = 0; w < s->views && r == TW_OK; w++) {
        if (!s->held[w]) continue;
        r = brf_render(s, w, light, threads, rgb, err);
        for (size_t x = 0; x < s->hobs.count && r == TW_OK; x++)
            if (s->hobs.view[x] == w)
                for (int c = 0; c < 3; c++) got[3 * x + c] = rgb[3 * (size_t)s->hobs.vertex[x] + c];
    }
    if (r == TW_OK) *rms = tw_relative_rms(got, s->hobs.rgb, s->hobs.count, 1);
    free(rgb), free(got);
    return r;
}

/* Writes light (3·nt texel values at level L, double or float) as per-texel constants at
 * the reference level into out (3·nrt floats): how the true map read at L is rendered. */
static void brf_upsample(const brf_scene *s, const double *ld, const float *lf, float *out)
{
    unsigned N = tw_domain_side(&s->info.domain), R = tw_domain_side(&s->rd), k = R / N;
    for (size_t t = 0; t < s->nrt; t++) {
        size_t face = t / ((size_t)R * R), row = (t / R) % R, col = t % R;
        size_t p = face * N * N + (row / k) * N + col / k;
        for (int c = 0; c < 3; c++) out[3 * t + c] = ld ? (float)ld[3 * p + c] : lf[3 * p + c];
    }
}

/* Writes the recovered light res at the reference level into out (3·nrt floats): the
 * function it holds, texel-averaged (tw_synth_light; invariant 3). */
static tw_result brf_light_ref(const brf_scene *s, const tw_refine_result *res, float *out,
                               tw_error *err)
{
    return tw_synth_light(s->fam, s->info.domain.level, tw_domain_faces(&s->info.domain),
                          res->index, res->coef, res->n, s->info.reference_level, out, err);
}

/* ---- one configuration: truth, observations, methods -------------------------------- */

/* The truth of one (run, light). */
typedef struct brf_truth {
    float *ref;                 /* 3·nrt at the reference level */
    float *lvl;                 /* 3·nt at level L */
    double *clean;              /* views × 3·nv: reference renders of every view */
    double heldout_l;           /* held-out error of lvl (no floor) */
} brf_truth;

static void brf_truth_free(brf_truth *t)
{
    free(t->ref), free(t->lvl), free(t->clean);
    memset(t, 0, sizeof *t);
}

/* Loads the map (lat-long convention `latlong`) at both levels (negative pixels clamped when
 * clamp), renders every view under it and fills s->hobs.rgb. */
static tw_result brf_truth_make(brf_scene *s, const char *light, int clamp, int latlong,
                                unsigned threads, brf_truth *t, tw_error *err)
{
    memset(t, 0, sizeof *t);
    tw_result r = tw_light_load_texels_conv(light, &s->rd, clamp, latlong, &t->ref, err);
    if (r == TW_OK)
        r = tw_light_load_texels_conv(light, &s->info.domain, clamp, latlong, &t->lvl, err);
    if (r != TW_OK) return r;
    t->clean = malloc((size_t)s->views * 3 * s->nv * sizeof *t->clean);
    float *up = malloc(3 * s->nrt * sizeof *up);
    if (!t->clean || !up) {
        free(up);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the truth renders");
    }
    for (unsigned w = 0; w < s->views && r == TW_OK; w++)
        r = brf_render(s, w, t->ref, threads, t->clean + (size_t)w * 3 * s->nv, err);
    for (size_t x = 0; x < s->hobs.count && r == TW_OK; x++)
        for (int c = 0; c < 3; c++)
            s->hobs.rgb[3 * x + c] =
                t->clean[(size_t)s->hobs.view[x] * 3 * s->nv + 3 * (size_t)s->hobs.vertex[x] + c];
    if (r == TW_OK) {
        brf_upsample(s, NULL, t->lvl, up);
        r = brf_heldout(s, up, threads, &t->heldout_l, err);
    }
    free(up);
    return r;
}

/* Fills s->obs.rgb with the solve views' observations at noise R: each view's clean render
 * plus tw_obs_add_noise over its seen vertices with seed + view (what render --noise adds),
 * negatives clamped to 0 (what refine --clamp-negative reads); returns the clamped count. */
static size_t brf_observe(brf_scene *s, const brf_truth *t, double R, unsigned long long seed,
                          double *tmp)
{
    size_t clamped = 0;
    for (unsigned w = 0; w < s->views; w++) {
        if (s->held[w]) continue;
        memcpy(tmp, t->clean + (size_t)w * 3 * s->nv, 3 * s->nv * sizeof *tmp);
        if (R > 0) tw_obs_add_noise(tmp, s->nv, s->seen + (size_t)w * s->nv, R, seed + w);
        for (size_t x = 0; x < s->obs.count; x++)
            if (s->obs.view[x] == w)
                for (int c = 0; c < 3; c++) {
                    double val = tmp[3 * (size_t)s->obs.vertex[x] + c];
                    clamped += val < 0;
                    s->obs.rgb[3 * x + c] = val < 0 ? 0 : val;
                }
    }
    return clamped;
}

/* Drops the solve observations twsolve refine drops as repeats (tw_obs_drop_duplicates:
 * the same measurement read twice — the same vertex, the same rho row, e.g. a Lambert BRDF
 * or one camera twice, and the same values, e.g. without noise), so the bench solves
 * refine's system.  When some go, s->obs is swapped for the reduced set and s->cs for a
 * column source over it until brf_same_system_end; *swapped says so.  Nothing changes
 * (and no memory is taken) when none repeats. */
static tw_result brf_same_system(brf_scene *s, tw_obs *saved, tw_colsrc **saved_cs,
                                 int *swapped, tw_error *err)
{
    *swapped = 0;
    tw_obs c = {.count = s->obs.count, .cap = s->obs.count};
    size_t m = s->obs.count ? s->obs.count : 1, dropped = 0;
    c.vertex = malloc(m * sizeof *c.vertex);
    c.view = malloc(m * sizeof *c.view);
    c.rgb = malloc(3 * m * sizeof *c.rgb);
    tw_result r = TW_OK;
    if (!c.vertex || !c.view || !c.rgb) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu observations", m);
    } else {
        memcpy(c.vertex, s->obs.vertex, s->obs.count * sizeof *c.vertex);
        memcpy(c.view, s->obs.view, s->obs.count * sizeof *c.view);
        memcpy(c.rgb, s->obs.rgb, 3 * s->obs.count * sizeof *c.rgb);
        r = tw_obs_drop_duplicates(&c, 1, s->rho, &dropped, err);
    }
    if (r != TW_OK || !dropped) {
        free(c.vertex), free(c.view), free(c.rgb);
        return r;
    }
    tw_system_desc d = *tw_colsrc_desc(s->cs); /* its .obs is &s->obs, which now holds c */
    *saved = s->obs;
    *saved_cs = s->cs;
    s->obs = c;
    s->cs = NULL;
    r = tw_colsrc_create(&d, &s->cs, err);
    *swapped = 1;
    return r;
}

/* Undoes brf_same_system when it swapped. */
static void brf_same_system_end(brf_scene *s, tw_obs *saved, tw_colsrc *saved_cs, int swapped)
{
    if (!swapped) return;
    tw_colsrc_destroy(s->cs);
    free(s->obs.vertex), free(s->obs.view), free(s->obs.rgb);
    s->obs = *saved;
    s->cs = saved_cs;
}

/* The gradient's probe: the held-out error of the current light (time kept apart). */
typedef struct brf_probe {
    brf_scene *s;
    unsigned threads;
    double seconds;             /* spent in probes */
    int failed;
} brf_probe;

/* Returns the held-out error of `cur` (tw_grad_probe.fn); a failure returns +∞. */
static double brf_probe_fn(void *user, const tw_refine_result *cur)
{
    brf_probe *p = user;
    double t0 = tw_now_seconds(), rms = INFINITY;
    float *up = malloc(3 * p->s->nrt * sizeof *up);
    tw_error err;
    if (up && brf_light_ref(p->s, cur, up, &err) == TW_OK) {
        if (brf_heldout(p->s, up, p->threads, &rms, &err) != TW_OK) rms = INFINITY;
    }
    p->failed |= !isfinite(rms);
    free(up);
    p->seconds += tw_now_seconds() - t0;
    return rms;
}

/* The options every method of a configuration shares. */
static tw_refine_opts brf_opts(const brf_args *a, const brf_scene *s, tw_refine_method m,
                               unsigned threads)
{
    unsigned L = s->info.domain.level;
    return (tw_refine_opts){.method = m,
                            .max_level = a->max_level < 0 ? (L ? L - 1 : 0) : (unsigned)a->max_level,
                            .rank_tol = a->rank_tol < 0 ? 0 : a->rank_tol,
                            .tol_rule = a->rank_tol < 0 ? TW_TOL_DISCREPANCY : TW_TOL_FIXED,
                            .kfold = 5, .noise_sigma = -1, .lambda = -1,
                            .nonneg = !a->allow_negative && m != TW_REFINE_GRADIENT,
                            .unobserved_prior = TW_PRIOR_ZERO, /* refine's default */
                            .grad_steps = (unsigned)a->grad_steps, .threads = threads,
                            .mem_cap = (size_t)a->mem_mb << 20};
}

/* Measures result res of method m into row (held-out, light errors, counters). */
static tw_result brf_measure(brf_scene *s, const brf_truth *t, const tw_refine_result *res,
                             unsigned threads, brf_row *row, tw_error *err)
{
    double *tex = malloc(3 * s->nt * sizeof *tex);
    float *texf = malloc(3 * s->nt * sizeof *texf), *up = malloc(3 * s->nrt * sizeof *up);
    tw_result r = tex && texf && up ? TW_OK
                                    : tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    if (r == TW_OK) r = tw_refine_texels(res, s->fam, tex, err);
    if (r == TW_OK) {
        for (size_t i = 0; i < 3 * s->nt; i++) texf[i] = (float)tex[i];
        r = brf_light_ref(s, res, up, err);
        if (r == TW_OK) r = brf_heldout(s, up, threads, &row->heldout, err);
    }
    if (r == TW_OK) {
        row->light_err_l = tw_refine_light_error(&s->info.domain, texf, t->lvl);
        row->light_err_ref = tw_refine_light_error(&s->rd, up, t->ref);
        row->light_err_coarse = tw_refine_light_error_coarse(&s->info.domain, texf, t->lvl,
                                                             TW_REFINE_COARSE_LEVEL);
        row->mem_bytes = res->mem_bytes;
        unsigned solve[256];
        size_t ns = 0;
        for (unsigned w = 0; w < s->views && ns < 256; w++)
            if (!s->held[w]) solve[ns++] = w;
        double dir[3];
        tw_refine_view_direction(s->scene, solve, ns, dir);
        r = tw_refine_transfer(dir, &s->rd, t->ref, up, s->info.domain.level + 2, threads,
                               row->transfer, err);
    }
    if (r == TW_OK) {
        row->kept = res->n, row->rank = res->rank, row->cond = res->cond;
        row->tol = res->tol, row->lambda = res->lambda;
        row->seconds = res->seconds;
        row->t_columns = res->t_columns, row->t_rank = res->t_rank, row->t_solve = res->t_solve;
        row->negative_texels = res->negative_texels, row->negative_energy = res->negative_energy;
        row->steps = res->steps;
        snprintf(row->tol_reason, sizeof row->tol_reason, "%.159s", res->tol_reason);
        for (char *c = row->tol_reason; *c; c++)
            if (*c == ',' || *c == '\n' || *c == '"') *c = ';';
    }
    free(tex), free(texf), free(up);
    return r;
}

/* Runs method m on the current observations of s into *res (gradient: with the held-out
 * probe aiming at target, its time taken out of res->seconds and t_solve; magnitude with
 * the rank method's count rank_kept as its budget, 0 = its own default). */
static tw_result brf_solve(const brf_args *a, brf_scene *s, tw_refine_method m, double target,
                           size_t rank_kept, unsigned threads, tw_refine_result *res,
                           tw_error *err)
{
    tw_refine_opts o = brf_opts(a, s, m, threads);
    if (m == TW_REFINE_MAGNITUDE) o.max_coeffs = rank_kept; /* the same budget, given */
    if (m != TW_REFINE_GRADIENT) return tw_refine_run(s->cs, &o, res, err);
    brf_probe p = {.s = s, .threads = threads};
    tw_grad_probe probe = {.fn = brf_probe_fn, .user = &p, .every = (unsigned)a->grad_every,
                           .target = target > 0 ? target : 0};
    o.grad_target = probe.target;
    double t0 = tw_now_seconds();
    tw_result r = tw_refine_gradient(tw_colsrc_desc(s->cs), s->cs, &o, &probe, res, err);
    res->seconds = tw_now_seconds() - t0 - p.seconds;
    res->t_solve = res->t_solve > p.seconds ? res->t_solve - p.seconds : 0;
    size_t run = 0; /* the Adam steps run, from the reason the gradient records */
    if (sscanf(res->tol_reason, "gradient: Adam, %zu of", &run) == 1) res->steps = run;
    if (r == TW_OK && p.failed)
        r = tw_error_set(err, TW_ERR_IO, "gradient: a held-out probe render failed");
    return r;
}

/* ---- Figure 1 ----------------------------------------------------------------------- */

/* Builds the strip of the rank method on the current observations: the full run's trace,
 * then per chosen step a re-run with max_coeffs = that step's kept count and the full
 * run's τ fixed (so the re-run keeps exactly that step's set), as lat-long thumbnails. */
static tw_result brf_strip_make(const brf_args *a, brf_scene *s, const tw_refine_result *full,
                                unsigned threads, int tw, brf_strip *st, tw_error *err)
{
    size_t S = full->steps, pick[BRF_THUMBS], n = 0;
    if (!S) return TW_OK;
    for (size_t k = 0; k < BRF_THUMBS && k < S; k++) {
        size_t step = S <= BRF_THUMBS ? k : k * (S - 1) / (BRF_THUMBS - 1);
        if (!n || pick[n - 1] != step) pick[n++] = step;
    }
    st->rgb = calloc(n, sizeof *st->rgb);
    double *tex = malloc(3 * s->nt * sizeof *tex);
    float *texf = malloc(3 * s->nt * sizeof *texf);
    tw_result r = st->rgb && tex && texf ? TW_OK
                                         : tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    for (size_t k = 0; k < n && r == TW_OK; k++) {
        tw_refine_opts o = brf_opts(a, s, TW_REFINE_RANK, threads);
        o.tol_rule = TW_TOL_FIXED, o.rank_tol = full->tol;
        o.max_coeffs = full->trace[pick[k]].columns;
        tw_refine_result rr = {0};
        r = tw_refine_run(s->cs, &o, &rr, err);
        if (r == TW_OK) r = tw_refine_texels(&rr, s->fam, tex, err);
        tw_refine_result_free(&rr);
        if (r != TW_OK) break;
        for (size_t i = 0; i < 3 * s->nt; i++) texf[i] = (float)tex[i];
        st->rgb[k] = malloc((size_t)tw * (size_t)(tw / 2) * 3 * sizeof(float));
        if (!st->rgb[k]) {
            r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
            break;
        }
        tw_refine_latlong(&s->info.domain, texf, tw, st->rgb[k]);
        st->count = k + 1;
    }
    free(tex), free(texf);
    return r;
}

/* ---- the sweep ---------------------------------------------------------------------- */

/* Returns the base name of p (borrowed). */
static const char *brf_base(const char *p)
{
    const char *s = strrchr(p, '/');
    return s ? s + 1 : p;
}

/* What the sweep accumulates. */
typedef struct brf_out {
    brf_row *rows;
    size_t n, cap;
    brf_strip strips[BRF_MAX];
    size_t nstrips;
    float *fig_truth_l, *fig_truth_ref;   /* lat-long thumbnails of the figure's truth */
    double fig_mean;                      /* mean of the figure's truth at level L */
} brf_out;

/* Returns a new zeroed row of out, or NULL when out of memory. */
static brf_row *brf_new_row(brf_out *out)
{
    if (out->n == out->cap) {
        size_t cap = out->cap ? 2 * out->cap : 64;
        brf_row *nr = realloc(out->rows, cap * sizeof *nr);
        if (!nr) return NULL;
        out->rows = nr, out->cap = cap;
    }
    brf_row *r = &out->rows[out->n++];
    memset(r, 0, sizeof *r);
    return r;
}

/* The rank method stopped early: per cap K of --early, a re-run with max_coeffs = K and the
 * full run's τ fixed, measured into a row "rank@K" after `like` (its configuration). */
static tw_result brf_early(const brf_args *a, brf_scene *s, const brf_truth *t,
                           const tw_refine_result *full, const brf_row *like, unsigned threads,
                           brf_out *out, tw_error *err)
{
    tw_result r = TW_OK;
    for (size_t k = 0; k < a->nearly && r == TW_OK; k++) {
        if ((size_t)a->early[k] >= full->n) continue;
        tw_refine_opts o = brf_opts(a, s, TW_REFINE_RANK, threads);
        o.tol_rule = TW_TOL_FIXED, o.rank_tol = full->tol;
        o.max_coeffs = (size_t)a->early[k];
        tw_refine_result rr = {0};
        r = tw_refine_run(s->cs, &o, &rr, err);
        brf_row *row = r == TW_OK ? brf_new_row(out) : NULL;
        if (r == TW_OK && !row) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
        if (r == TW_OK) {
            *row = *like;
            snprintf(row->method, sizeof row->method, "rank@%ld", a->early[k]);
            r = brf_measure(s, t, &rr, threads, row, err);
        }
        if (r == TW_OK && !a->quiet)
            fprintf(stderr, "  %-32s %-10s noise %-5g %-9s held-out %.4f light %.3f kept %5zu "
                    "%.3f s\n", s->label, row->light, row->noise, row->method, row->heldout,
                    row->light_err_l, row->kept, row->seconds);
        tw_refine_result_free(&rr);
    }
    return r;
}

/* Runs every method on one (run, light, noise) configuration. */
static tw_result brf_config(const brf_args *a, brf_scene *s, const brf_truth *t, size_t li,
                            double R, int figure, unsigned threads, brf_out *out,
                            tw_error *err)
{
    double rank_held = -1;
    size_t rank_kept = 0;
    tw_result r = TW_OK;
    /* rank first: the gradient aims at its held-out error */
    tw_refine_method order[8];
    size_t no = 0;
    for (size_t k = 0; k < a->nmethod; k++)
        if (a->method[k] == TW_REFINE_RANK) order[no++] = TW_REFINE_RANK;
    for (size_t k = 0; k < a->nmethod; k++)
        if (a->method[k] != TW_REFINE_RANK) order[no++] = a->method[k];
    for (size_t k = 0; k < no && r == TW_OK; k++) {
        tw_colsrc_stats s0, s1;
        tw_colsrc_get_stats(s->cs, &s0);
        tw_refine_result res = {0};
        r = brf_solve(a, s, order[k], rank_held, rank_kept, threads, &res, err);
        tw_colsrc_get_stats(s->cs, &s1);
        brf_row *row = r == TW_OK ? brf_new_row(out) : NULL;
        if (r == TW_OK && !row) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
        if (r == TW_OK) {
            snprintf(row->mesh, sizeof row->mesh, "%.95s", brf_base(s->info.source));
            snprintf(row->light, sizeof row->light, "%.95s", brf_base(a->light[li]));
            snprintf(row->label, sizeof row->label, "%s", s->label);
            snprintf(row->method, sizeof row->method, "%s", refine_method_name(order[k]));
            row->level = s->info.domain.level;
            row->unknowns = s->nt;
            row->observations = s->obs.count, row->held_rows = s->hobs.count;
            row->noise = R;
            row->heldout_truth_l = t->heldout_l;
            row->bytes_decoded = s1.bytes_decoded - s0.bytes_decoded;
            row->grad_reached = -1;
            r = brf_measure(s, t, &res, threads, row, err);
        }
        if (r == TW_OK && order[k] == TW_REFINE_RANK) {
            rank_held = row->heldout;
            rank_kept = row->kept;
            brf_row like = *row;
            size_t at = (size_t)(row - out->rows);
            r = brf_early(a, s, t, &res, &like, threads, out, err);
            row = &out->rows[at]; /* the early rows may have moved the array */
            if (figure && out->nstrips < BRF_MAX) {
                r = brf_strip_make(a, s, &res, threads, 160, &out->strips[out->nstrips], err);
                out->nstrips++;
            }
        }
        if (r == TW_OK && order[k] == TW_REFINE_GRADIENT && rank_held > 0) {
            row->grad_target = rank_held;
            row->grad_reached = row->heldout <= rank_held * (1 + 1e-9);
        }
        if (r == TW_OK && !a->quiet)
            fprintf(stderr, "  %-32s %-10s noise %-5g %-9s held-out %.4f (truth@L %.4f) light "
                    "%.3f kept %5zu cond %-9.3g %.3f s\n", s->label, row->light, R, row->method,
                    row->heldout, row->heldout_truth_l, row->light_err_l, row->kept, row->cond,
                    row->seconds);
        tw_refine_result_free(&res);
    }
    return r;
}

/* Runs the sweep; returns the exit status. */
static int brf_execute(const brf_args *a)
{
    unsigned threads = tw_cli_threads(a->threads);
    tw_error err = {0};
    brf_out out = {0};
    tw_atomic_set stage = {0};            /* the report files, committed together */
    int status = TW_EXIT_FAILURE;
    double t0 = tw_now_seconds();
    char fig_mesh[96] = "";
    int fig_unit = -1;                    /* lat-long width of the figure thumbnails */
    for (size_t ri = 0; ri < a->nrun; ri++) {
        brf_scene s;
        tw_result r = brf_scene_open(a, a->scene[ri], a->tensor[ri], threads, &s, &err);
        if (r != TW_OK) {
            fprintf(stderr, "%s: %s: %s\n", brf_prog, a->scene[ri], err.message);
            brf_scene_free(&s);
            goto out;
        }
        if (!ri) snprintf(fig_mesh, sizeof fig_mesh, "%.95s", s.info.source);
        if (!a->quiet)
            fprintf(stderr, "%s: %s (%s): %zu solve and %zu held-out observations, %zu "
                    "unknowns\n", brf_prog, brf_base(a->scene[ri]), s.label, s.obs.count,
                    s.hobs.count, s.nt);
        double *tmp = malloc(3 * (s.nv ? s.nv : 1) * sizeof *tmp);
        for (size_t li = 0; li < a->nlight && r == TW_OK; li++) {
            brf_truth t;
            r = tmp ? brf_truth_make(&s, a->light[li], a->clamp, a->latlong, threads, &t, &err)
                    : tw_error_set(&err, TW_ERR_OUT_OF_MEMORY, "out of memory");
            for (size_t ni = 0; ni < a->nnoise && r == TW_OK; ni++) {
                brf_observe(&s, &t, a->noise[ni], a->seed, tmp);
                tw_obs saved_obs;
                tw_colsrc *saved_cs = NULL;
                int swapped = 0;
                r = brf_same_system(&s, &saved_obs, &saved_cs, &swapped, &err);
                int figure = a->figure && (long)li == a->figure_light &&
                             a->noise[ni] == a->figure_noise && !strcmp(s.info.source, fig_mesh);
                if (figure && !out.fig_truth_l) {
                    fig_unit = 160;
                    out.fig_truth_l = malloc(160 * 80 * 3 * sizeof(float));
                    out.fig_truth_ref = malloc(160 * 80 * 3 * sizeof(float));
                    if (out.fig_truth_l && out.fig_truth_ref) {
                        tw_refine_latlong(&s.info.domain, t.lvl, 160, out.fig_truth_l);
                        tw_refine_latlong(&s.rd, t.ref, 160, out.fig_truth_ref);
                        double sum = 0;
                        for (size_t i = 0; i < 3 * s.nt; i++) sum += t.lvl[i];
                        out.fig_mean = sum / (3.0 * (double)s.nt);
                    }
                }
                if (r == TW_OK)
                    r = brf_config(a, &s, &t, li, a->noise[ni], figure, threads, &out, &err);
                brf_same_system_end(&s, &saved_obs, saved_cs, swapped);
            }
            brf_truth_free(&t);
        }
        free(tmp);
        brf_scene_free(&s);
        if (r != TW_OK) {
            fprintf(stderr, "%s: %s: %s\n", brf_prog, a->scene[ri], err.message);
            goto out;
        }
    }
    brf_print_table(stdout, out.rows, out.n);
    /* the reports appear together or not at all (format/common/atomic_internal.h) */
    const char *st_csv = NULL, *st_table = NULL, *st_svg = NULL, *st_fig = NULL;
    if (a->csv && tw_atomic_set_add(&stage, a->csv, &st_csv, &err) != TW_OK) goto fail;
    if (a->table && tw_atomic_set_add(&stage, a->table, &st_table, &err) != TW_OK) goto fail;
    if (a->svg && tw_atomic_set_add(&stage, a->svg, &st_svg, &err) != TW_OK) goto fail;
    if (a->figure && tw_atomic_set_add(&stage, a->figure, &st_fig, &err) != TW_OK) goto fail;
    if (st_csv && brf_write_csv(st_csv, out.rows, out.n, &err)) goto fail;
    if (st_table && brf_write_table(st_table, out.rows, out.n, &err)) goto fail;
    if (st_svg && brf_write_svg(st_svg, out.rows, out.n, &err)) goto fail;
    if (st_fig) {
        if (fig_unit < 0 || !out.nstrips) {
            fprintf(stderr, "%s: --figure: no rank run of %s under light %ld at noise %g\n",
                    brf_prog, brf_base(fig_mesh), a->figure_light, a->figure_noise);
            goto out;
        }
        double exposure = out.fig_mean > 0 ? log2(0.3 / out.fig_mean) : 0;
        if (brf_write_figure(st_fig, out.fig_truth_l, out.fig_truth_ref, out.strips,
                             out.nstrips, fig_unit, fig_unit / 2, exposure, &err))
            goto fail;
    }
    if (tw_atomic_set_commit(&stage, &err) != TW_OK) goto fail;
    if (!a->quiet) fprintf(stderr, "%s: %zu refinements in %.1f s\n", brf_prog, out.n,
                           tw_now_seconds() - t0);
    status = TW_EXIT_OK;
    goto out;
fail:
    fprintf(stderr, "%s: %s\n", brf_prog, err.message);
out:
    tw_atomic_set_abort(&stage);
    for (size_t k = 0; k < out.nstrips; k++) {
        for (size_t i = 0; i < out.strips[k].count; i++) free(out.strips[k].rgb[i]);
        free(out.strips[k].rgb);
    }
    free(out.fig_truth_l), free(out.fig_truth_ref);
    free(out.rows);
    return status;
}

/* twsolve bench-refine: parses the flags and runs the sweep; returns the exit status. */
int twsolve_cmd_bench_refine(int argc, char **argv)
{
    brf_args a;
    int pr = brf_parse(argc, argv, &a), rc;
    if (pr == 1) {
        brf_usage(stdout);
        rc = TW_EXIT_OK;
    } else if (pr < 0) {
        tw_cli_see_help(brf_prog);
        rc = TW_EXIT_USAGE;
    } else if (tw_cli_check_outputs(brf_prog, (const char *[]){a.csv, a.table, a.svg, a.figure},
                                    4)) {
        rc = TW_EXIT_FAILURE;
    } else {
        rc = brf_execute(&a);
    }
    brf_args_free(&a);
    return rc;
}
