/* refiner.c — the public inverse API (include/triwave/refine.h) over the library pieces
 * `twsolve refine` uses: the problem set-up (problem.c), the column builder and refinement
 * (columns.c, refine.c), the held-out error (heldout.c) and the light's texels (texels.c).
 * Each call below does what refine_cmd.c does for one frame, with the same requests, so the
 * numbers and the coefficient file are the CLI's bit for bit.
 *
 * Invariants of a tw_refiner:
 *   1. rf->probe holds the open scene and tensor, checked by tw_problem_open_scene; nothing
 *      else of it is filled.
 *   2. rf->obs lists the added observations in the order added, at most one per view, all of
 *      one kind (per-vertex, or images), each owning copies of its path and arrays.
 *   3. A held-out observation's view has reference visibility (checked when added). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "format/common/error_internal.h"
#include "io/transforms.h"
#include "solver/observe/cameras_internal.h"
#include "solver/refine/coverage_internal.h"
#include "solver/refine/problem_internal.h"
#include "solver/refine/refine_internal.h"
#include "solver/refine/texels_internal.h"
#include "triwave/light.h"
#include "triwave/refine.h"

#define REFINER_MAX_INPUTS 4096  /* observations one refiner takes */

/* One added observation (owned copies). */
typedef struct refiner_obs {
    unsigned view;             /* scene view */
    int held;                  /* held out of the solve */
    tw_input_kind kind;        /* file or array */
    int ply;                   /* a per-vertex file (PLY) */
    char *path;                /* file, or the arrays' name in messages */
    float *data;               /* arrays: the values */
    uint8_t *mask;             /* vertex arrays: NULL or flags */
} refiner_obs;

struct tw_refiner {
    char *scene_path, *tensor_path; /* as given (the coefficient file records the scene's) */
    tw_refiner_options opts;   /* the caller's options, defaults filled */
    tw_problem probe;          /* invariant 1 */
    refiner_obs *obs;          /* invariant 2 */
    size_t n_obs, cap_obs;
    int vertices;              /* −1 none yet, 1 per-vertex, 0 images */
};

struct tw_refiner_result {
    tw_refine_result r;        /* the recovered light and its trace (owned) */
    tw_family *family;         /* the light's family (an owned copy) */
    unsigned fine_level;       /* level of the lat-long lookup (refine -o) */
    char *scene_path;          /* for the coefficient file */
    tw_refiner_method method;  /* for the coefficient file */
    size_t n_held;             /* held-out views */
    unsigned *held_view;       /* their views */
    double *held_rms;          /* their relative RMS errors */
};

/* ---- options ------------------------------------------------------------------------ */

void tw_refiner_options_init(tw_refiner_options *o)
{
    if (!o) return;
    *o = (tw_refiner_options){.size = sizeof *o, .method = TW_REFINER_DATA,
                              .tol_rule = TW_REFINER_TOL_AUTO, .kfold = 5, .noise_sigma = -1,
                              .noise_rel = -1, .lambda = -1, .max_level = -1,
                              .image_width = 512, .image_height = 512, .subpixels = 1,
                              .background_stride = 8, .mem_mb = 1024};
}

/* Returns the solver's method for m, 0 for an unknown one. */
static tw_refine_method refiner_method(tw_refiner_method m)
{
    switch (m) {
    case TW_REFINER_DATA: return TW_REFINE_DATA;
    case TW_REFINER_RANK: return TW_REFINE_RANK;
    case TW_REFINER_FULL: return TW_REFINE_FULL;
    case TW_REFINER_TIKHONOV: return TW_REFINE_TIKHONOV;
    case TW_REFINER_MAGNITUDE: return TW_REFINE_MAGNITUDE;
    case TW_REFINER_GRADIENT: return TW_REFINE_GRADIENT;
    }
    return (tw_refine_method)0;
}

/* Returns the --method word of m (what the coefficient file records). */
static const char *refiner_method_name(tw_refiner_method m)
{
    static const char *const names[] = {"data", "rank", "full", "tikhonov", "magnitude",
                                        "gradient"};
    return (unsigned)m < sizeof names / sizeof *names ? names[m] : "unknown";
}

/* Checks the options refine_args.c checks for its flags; TW_ERR_INVALID_ARGUMENT naming the
 * field. */
static tw_result refiner_check_options(const tw_refiner_options *o, tw_error *err)
{
    if (o->size != sizeof *o)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_refiner_options.size %zu: want "
                            "%zu (tw_refiner_options_init)", o->size, sizeof *o);
    if (!refiner_method(o->method))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "method %d: not a tw_refiner_method",
                            (int)o->method);
    if (o->tol_rule != TW_REFINER_TOL_AUTO && o->tol_rule != TW_REFINER_TOL_FIXED &&
        o->tol_rule != TW_REFINER_TOL_KFOLD)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tol_rule %d: not a "
                            "tw_refiner_tol_rule", (int)o->tol_rule);
    if (!(o->rank_tol >= 0 && o->rank_tol <= 1) ||
        !(o->rank_tol_sigma >= 0 && o->rank_tol_sigma <= 1))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "rank_tol %g, rank_tol_sigma %g: "
                            "want 0 <= tau <= 1", o->rank_tol, o->rank_tol_sigma);
    if (o->tol_rule == TW_REFINER_TOL_KFOLD && (o->kfold < 2 || o->kfold > 100))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "kfold %u: want 2..100", o->kfold);
    if (o->noise_sigma >= 0 && o->noise_rel >= 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "noise_sigma and noise_rel exclude "
                            "each other (set the other to -1)");
    if (o->image_width < 1 || o->image_height < 1 || o->image_width > 65536 ||
        o->image_height > 65536)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "image size %ux%u: want 1..65536 a "
                            "side", o->image_width, o->image_height);
    if (o->subpixels < 1 || o->subpixels > 16)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "subpixels %u: want 1..16",
                            o->subpixels);
    if (o->background_stride < 1)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "background_stride 0: want >= 1");
    if (o->unobserved_prior != TW_REFINER_PRIOR_ZERO && o->unobserved_prior != TW_REFINER_PRIOR_MEAN &&
        o->unobserved_prior != TW_REFINER_PRIOR_NONE)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "unobserved_prior %d: not a "
                            "tw_refiner_prior", (int)o->unobserved_prior);
    if (o->background && o->merge_triangles)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "background and merge_triangles "
                            "exclude each other");
    if (o->budget_v < 0 || o->budget_rho < 0 || !(o->eps >= 0) || o->max_level < -1 ||
        o->mem_mb < 1)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "budget_v %ld, budget_rho %ld, eps "
                            "%g, max_level %d, mem_mb %zu: want budgets and eps >= 0, "
                            "max_level >= -1, mem_mb >= 1", o->budget_v, o->budget_rho,
                            o->eps, o->max_level, o->mem_mb);
    return TW_OK;
}

/* Fills the problem request of rf's options (no views, inputs or truth). */
static tw_problem_opts refiner_problem_opts(const tw_refiner *rf)
{
    const tw_refiner_options *o = &rf->opts;
    return (tw_problem_opts){.scene = rf->scene_path, .tensor = rf->tensor_path, .frames = 1,
                             .vertices = rf->vertices == 1, .vertex_samples = o->vertex_samples,
                             .image_w = o->image_width, .image_h = o->image_height,
                             .clamp = o->clamp_negative, .subpixels = o->subpixels,
                             .background = o->background, .bg_stride = o->background_stride,
                             .merge_triangles = o->merge_triangles, .max_level = o->max_level,
                             .budget_v = o->budget_v, .budget_rho = o->budget_rho,
                             .noise_sigma = o->noise_sigma, .noise_rel = o->noise_rel,
                             .method = refiner_method(o->method)};
}

/* Returns a malloc'd copy of s (NULL for NULL or out of memory). */
static char *refiner_strdup(const char *s)
{
    if (!s) return NULL;
    size_t n = strlen(s) + 1;
    char *c = malloc(n);
    if (c) memcpy(c, s, n);
    return c;
}

/* ---- the refiner -------------------------------------------------------------------- */

tw_result tw_refiner_create(const char *scene_path, const char *tensor_path,
                            const tw_refiner_options *opts, tw_refiner **out, tw_error *err)
{
    if (!out) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_refiner_create: out is NULL");
    *out = NULL;
    if (!scene_path)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_refiner_create: no scene path");
    tw_refiner_options o;
    tw_refiner_options_init(&o);
    if (opts) {
        if (opts->size != sizeof o)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_refiner_options.size %zu: "
                                "want %zu (tw_refiner_options_init)", opts->size, sizeof o);
        o = *opts;
    }
    tw_result r = refiner_check_options(&o, err);
    if (r != TW_OK) return r;
    tw_refiner *rf = calloc(1, sizeof *rf);
    if (!rf) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for a refiner");
    rf->opts = o;
    rf->vertices = -1;
    rf->scene_path = refiner_strdup(scene_path);
    rf->tensor_path = refiner_strdup(tensor_path);
    if (!rf->scene_path || (tensor_path && !rf->tensor_path)) {
        tw_refiner_destroy(rf);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for a refiner");
    }
    tw_problem_opts po = refiner_problem_opts(rf);
    int usage = 0;
    r = tw_problem_open_scene(&po, &rf->probe, &usage, err);
    if (r != TW_OK) {
        tw_refiner_destroy(rf);
        return r;
    }
    *out = rf;
    return TW_OK;
}

void tw_refiner_destroy(tw_refiner *rf)
{
    if (!rf) return;
    for (size_t i = 0; i < rf->n_obs; i++) {
        free(rf->obs[i].path);
        free(rf->obs[i].data);
        free(rf->obs[i].mask);
    }
    free(rf->obs);
    tw_problem_free(&rf->probe);
    free(rf->scene_path);
    free(rf->tensor_path);
    free(rf);
}

size_t tw_refiner_vertex_count(const tw_refiner *rf)
{
    return rf ? (size_t)rf->probe.info.vertex_count : 0;
}

unsigned tw_refiner_view_count(const tw_refiner *rf)
{
    return rf ? rf->probe.view_count : 0;
}

/* Checks that an observation of `view` of kind per-vertex (vertices = 1) or image (0) can be
 * added to rf (invariants 2 and 3) and makes room for it. */
static tw_result refiner_can_add(tw_refiner *rf, unsigned view, int vertices, int held,
                                 tw_error *err)
{
    if (!rf) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "refiner is NULL");
    if (view >= rf->probe.view_count)
        return tw_error_set(err, TW_ERR_RANGE, "view %u: %s has %u view%s", view,
                            rf->scene_path, rf->probe.view_count,
                            rf->probe.view_count == 1 ? "" : "s");
    for (size_t i = 0; i < rf->n_obs; i++)
        if (rf->obs[i].view == view)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "view %u is already observed "
                                "(one observation per view)", view);
    if (rf->vertices >= 0 && rf->vertices != vertices)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "view %u: %s observations cannot "
                            "join the %s observations added before (one kind per refiner)",
                            view, vertices ? "per-vertex" : "image",
                            rf->vertices ? "per-vertex" : "image");
    if (held && rf->probe.info.reference_level == 0)
        return tw_error_set(err, TW_ERR_NOT_FOUND, "held-out view %u: %s has no reference "
                            "visibility (baked with --reference-level 0): the held-out "
                            "re-render uses the reference path", view, rf->scene_path);
    if (rf->n_obs == REFINER_MAX_INPUTS)
        return tw_error_set(err, TW_ERR_RANGE, "view %u: a refiner takes at most %d "
                            "observations", view, REFINER_MAX_INPUTS);
    if (rf->n_obs == rf->cap_obs) {
        size_t cap = rf->cap_obs ? 2 * rf->cap_obs : 8;
        refiner_obs *n = realloc(rf->obs, cap * sizeof *n);
        if (!n) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
        rf->obs = n, rf->cap_obs = cap;
    }
    return TW_OK;
}

/* Appends o (its copies now owned by rf) after refiner_can_add. */
static void refiner_push(tw_refiner *rf, refiner_obs o, int vertices)
{
    rf->obs[rf->n_obs++] = o;
    rf->vertices = vertices;
}

/* Adds the file at path of view `view` (ply: a per-vertex PLY). */
static tw_result refiner_add_file(tw_refiner *rf, const char *path, unsigned view, int held,
                                  int ply, tw_error *err)
{
    if (!path) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "view %u: no path", view);
    tw_result r = refiner_can_add(rf, view, ply, held, err);
    if (r != TW_OK) return r;
    refiner_obs o = {.view = view, .held = held != 0, .kind = TW_INPUT_FILE, .ply = ply,
                     .path = refiner_strdup(path)};
    if (!o.path) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    refiner_push(rf, o, ply);
    return TW_OK;
}

tw_result tw_refiner_add_image(tw_refiner *rf, const char *path, unsigned view, int held_out,
                               tw_error *err)
{
    return refiner_add_file(rf, path, view, held_out, 0, err);
}

tw_result tw_refiner_add_ply(tw_refiner *rf, const char *path, unsigned view, int held_out,
                             tw_error *err)
{
    return refiner_add_file(rf, path, view, held_out, 1, err);
}

tw_result tw_refiner_add_vertices(tw_refiner *rf, unsigned view, const float *rgb, size_t n,
                                  const uint8_t *mask, int held_out, tw_error *err)
{
    tw_result r = refiner_can_add(rf, view, 1, held_out, err);
    if (r != TW_OK) return r;
    size_t nv = (size_t)rf->probe.info.vertex_count;
    if (!rgb || n != nv)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "view %u: %s%zu vertices given, %s "
                            "has %zu", view, rgb ? "" : "no values; ", n, rf->scene_path, nv);
    char name[48];
    snprintf(name, sizeof name, "vertex values of view %u", view);
    refiner_obs o = {.view = view, .held = held_out != 0, .kind = TW_INPUT_VERTICES,
                     .path = refiner_strdup(name), .data = malloc(3 * (nv ? nv : 1) * sizeof *o.data),
                     .mask = mask ? malloc(nv ? nv : 1) : NULL};
    if (!o.path || !o.data || (mask && !o.mask)) {
        free(o.path), free(o.data), free(o.mask);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu vertices", nv);
    }
    memcpy(o.data, rgb, 3 * nv * sizeof *o.data);
    if (mask) memcpy(o.mask, mask, nv);
    refiner_push(rf, o, 1);
    return TW_OK;
}

tw_result tw_refiner_add_pixels(tw_refiner *rf, unsigned view, const float *rgba,
                                unsigned width, unsigned height, int held_out, tw_error *err)
{
    tw_result r = refiner_can_add(rf, view, 0, held_out, err);
    if (r != TW_OK) return r;
    if (!rgba || width != rf->opts.image_width || height != rf->opts.image_height)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "view %u: %sgot %ux%u pixels, want "
                            "%ux%u (image_width x image_height)", view,
                            rgba ? "" : "no pixels; ", width, height, rf->opts.image_width,
                            rf->opts.image_height);
    size_t n = 4 * (size_t)width * height;
    char name[48];
    snprintf(name, sizeof name, "pixels of view %u", view);
    refiner_obs o = {.view = view, .held = held_out != 0, .kind = TW_INPUT_PIXELS,
                     .path = refiner_strdup(name), .data = malloc(n * sizeof *o.data)};
    if (!o.path || !o.data) {
        free(o.path), free(o.data);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %ux%u pixels", width,
                            height);
    }
    memcpy(o.data, rgba, n * sizeof *o.data);
    refiner_push(rf, o, 0);
    return TW_OK;
}

tw_result tw_refiner_add_transforms(tw_refiner *rf, const char *path, const unsigned *held,
                                    size_t n_held, tw_error *err)
{
    if (!rf || !path)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_refiner_add_transforms: %s is "
                            "NULL", rf ? "path" : "refiner");
    tw_transforms t;
    tw_result r = tw_transforms_read(path, &t, err);
    if (r != TW_OK) return r;
    if (t.width && (t.width != rf->opts.image_width || t.height != rf->opts.image_height))
        r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: images of %ux%u, the options say "
                         "%ux%u (image_width x image_height)", path, t.width, t.height,
                         rf->opts.image_width, rf->opts.image_height);
    unsigned *views = malloc((t.count ? t.count : 1) * sizeof *views);
    if (r == TW_OK && !views) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    for (size_t i = 0; r == TW_OK && i < t.count; i++) views[i] = (unsigned)i;
    if (r == TW_OK)
        r = tw_transforms_check_views(path, rf->probe.scene, views, t.count,
                                      rf->opts.image_width, rf->opts.image_height, err);
    size_t n0 = rf->n_obs;
    int kind0 = rf->vertices;
    for (size_t i = 0; r == TW_OK && i < t.count; i++) {
        char file[4096];
        int h = 0;
        for (size_t k = 0; held && k < n_held; k++) h |= held[k] == i;
        r = tw_transforms_frame_path(&t, i, path, file, sizeof file, err);
        if (r == TW_OK) r = tw_refiner_add_image(rf, file, (unsigned)i, h, err);
    }
    if (r != TW_OK) { /* all or nothing */
        while (rf->n_obs > n0) {
            refiner_obs *o = &rf->obs[--rf->n_obs];
            free(o->path), free(o->data), free(o->mask);
        }
        rf->vertices = kind0;
    }
    free(views);
    tw_transforms_free(&t);
    return r;
}

/* ---- running ------------------------------------------------------------------------ */

/* What one run holds (refiner_run_free releases). */
typedef struct refiner_run {
    unsigned *views, *held;        /* the observed views in order added, and the held-out */
    size_t n_views, n_held;
    tw_problem_input *inputs;      /* n_views */
    tw_problem p;                  /* the open problem */
    tw_system_desc desc;           /* what the column builder borrows */
    tw_colsrc *cs;                 /* the column builder */
} refiner_run;

/* Releases what a run holds. */
static void refiner_run_free(refiner_run *run)
{
    tw_colsrc_destroy(run->cs);
    tw_problem_free(&run->p);
    free(run->views);
    free(run->held);
    free(run->inputs);
}

/* Opens the problem of rf's observations (tw_problem_open, as twsolve refine). */
static tw_result refiner_open(const tw_refiner *rf, refiner_run *run, tw_error *err)
{
    size_t n = rf->n_obs;
    run->views = malloc((n ? n : 1) * sizeof *run->views);
    run->held = malloc((n ? n : 1) * sizeof *run->held);
    run->inputs = calloc(n ? n : 1, sizeof *run->inputs);
    if (!run->views || !run->held || !run->inputs)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu observations", n);
    for (size_t i = 0; i < n; i++) {
        const refiner_obs *o = &rf->obs[i];
        run->views[run->n_views++] = o->view;
        if (o->held) run->held[run->n_held++] = o->view;
        run->inputs[i] = (tw_problem_input){.kind = o->kind, .path = o->path, .data = o->data,
                                            .mask = o->mask};
    }
    const tw_refiner_options *op = &rf->opts;
    if (rf->vertices == 1 && (op->subpixels != 1 || op->background || op->merge_triangles ||
                              op->vertex_samples))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "subpixels, background, "
                            "merge_triangles and vertex_samples read images: not with "
                            "per-vertex observations");
    if (run->n_views == run->n_held)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "no observation to solve: %s",
                            n ? "every view added is held out" : "none was added");
    tw_problem_opts po = refiner_problem_opts(rf);
    po.views = run->views, po.n_views = run->n_views;
    po.held = run->held, po.n_held = run->n_held;
    po.inputs = run->inputs;
    int usage = 0;
    return tw_problem_open(&po, &run->p, &usage, err);
}

/* Returns the threads a run uses: opts.threads, or every online core for 0. */
static unsigned refiner_threads(const tw_refiner_options *o)
{
    if (o->threads) return o->threads;
    long c = sysconf(_SC_NPROCESSORS_ONLN);
    return c > 0 ? (unsigned)c : 1u;
}

/* Fills the solver's options from rf's (as refine_cmd.c's refine_frame, one frame). */
static tw_refine_opts refiner_refine_opts(const tw_refiner *rf, const tw_problem *p,
                                          unsigned threads)
{
    const tw_refiner_options *o = &rf->opts;
    tw_tol_rule rule = o->tol_rule == TW_REFINER_TOL_FIXED   ? TW_TOL_FIXED
                       : o->tol_rule == TW_REFINER_TOL_KFOLD ? TW_TOL_KFOLD
                                                             : TW_TOL_DISCREPANCY;
    tw_problem_solve s = {.method = refiner_method(o->method), .max_level = o->max_level,
                          .max_coeffs = o->max_coeffs, .rank_tol = o->rank_tol,
                          .rank_tol_sigma = o->rank_tol_sigma, .tol_rule = rule,
                          .kfold = o->kfold, .lambda = o->lambda, .nonneg = !o->allow_negative,
                          .unobserved_prior = o->unobserved_prior == TW_REFINER_PRIOR_NONE
                                                  ? TW_PRIOR_NONE
                                              : o->unobserved_prior == TW_REFINER_PRIOR_MEAN
                                                  ? TW_PRIOR_MEAN
                                                  : TW_PRIOR_ZERO,
                          .threads = threads, .mem_cap = o->mem_mb << 20};
    return tw_problem_refine_opts(p, &s);
}

/* Measures the held-out views of run into res (the reference path, as twsolve refine). */
static tw_result refiner_heldout(const refiner_run *run, unsigned threads,
                                 tw_refiner_result *res, tw_error *err)
{
    const tw_problem *p = &run->p;
    res->held_view = malloc((run->n_held ? run->n_held : 1) * sizeof *res->held_view);
    res->held_rms = malloc((run->n_held ? run->n_held : 1) * sizeof *res->held_rms);
    if (!res->held_view || !res->held_rms)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    res->n_held = run->n_held;
    tw_result r = TW_OK;
    for (size_t h = 0; h < run->n_held && r == TW_OK; h++) {
        double truth_rms, secs;
        res->held_view[h] = run->held[h];
        r = tw_problem_heldout_error(p, &res->r, run->held[h], &p->held[h],
                                     p->held_mix ? &p->held_mix[h] : NULL, NULL, threads, NULL,
                                     NULL, &res->held_rms[h], &truth_rms, &secs, err);
    }
    return r;
}

tw_result tw_refiner_run(tw_refiner *rf, tw_refiner_result **out, tw_error *err)
{
    if (!out) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_refiner_run: out is NULL");
    *out = NULL;
    if (!rf) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_refiner_run: refiner is NULL");
    unsigned threads = refiner_threads(&rf->opts);
    refiner_run run = {0};
    tw_refiner_result *res = calloc(1, sizeof *res);
    tw_result r = res ? refiner_open(rf, &run, err)
                      : tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for a result");
    char label[96];
    snprintf(label, sizeof label, "tw_refiner_run at budget_v %ld, budget_rho %ld",
             rf->opts.budget_v, rf->opts.budget_rho);
    if (r == TW_OK) {
        tw_problem_system(&run.p, rf->opts.eps, rf->opts.mem_mb << 20, TW_COLS_AUTO, threads,
                          label, &run.desc);
        r = tw_colsrc_create(&run.desc, &run.cs, err);
    }
    if (r == TW_OK) {
        tw_refine_opts o = refiner_refine_opts(rf, &run.p, threads);
        r = tw_refine_run(run.cs, &o, &res->r, err);
    }
    if (r == TW_OK) {
        const tw_family *f = run.p.light_family;
        r = tw_family_from_filter(tw_family_name(f), tw_family_rec_lo(f), tw_family_length(f),
                                  &res->family, err);
    }
    if (r == TW_OK) r = refiner_heldout(&run, threads, res, err);
    if (r == TW_OK) {
        res->fine_level = run.p.fine_level;
        res->method = rf->opts.method;
        res->scene_path = refiner_strdup(rf->scene_path);
        if (!res->scene_path) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    }
    refiner_run_free(&run);
    if (r != TW_OK) {
        tw_refiner_result_destroy(res);
        return r;
    }
    *out = res;
    return TW_OK;
}

/* ---- the result --------------------------------------------------------------------- */

void tw_refiner_result_destroy(tw_refiner_result *res)
{
    if (!res) return;
    tw_refine_result_free(&res->r);
    tw_family_destroy(res->family);
    free(res->scene_path);
    free(res->held_view);
    free(res->held_rms);
    free(res);
}

size_t tw_refiner_result_count(const tw_refiner_result *res)
{
    return res ? res->r.n : 0;
}

const uint32_t *tw_refiner_result_indices(const tw_refiner_result *res)
{
    return res ? res->r.index : NULL;
}

const double *tw_refiner_result_rgb(const tw_refiner_result *res)
{
    return res ? res->r.coef : NULL;
}

tw_result tw_refiner_result_domain(const tw_refiner_result *res, int *kind, unsigned *level,
                                   unsigned *faces)
{
    if (!res) return TW_ERR_INVALID_ARGUMENT;
    if (kind) *kind = (int)res->r.dom.kind;
    if (level) *level = res->r.dom.level;
    if (faces) *faces = tw_domain_faces(&res->r.dom);
    return TW_OK;
}

size_t tw_refiner_result_step_count(const tw_refiner_result *res)
{
    return res ? res->r.steps : 0;
}

tw_result tw_refiner_result_step(const tw_refiner_result *res, size_t i, tw_refiner_step *out)
{
    if (!res || !out || out->size < sizeof out->size) return TW_ERR_INVALID_ARGUMENT;
    if (i >= res->r.steps) return TW_ERR_RANGE;
    const tw_refine_step *s = &res->r.trace[i];
    tw_refiner_step full = {.size = out->size, .step = s->step, .level = s->level,
                            .offered = s->offered, .kept = s->kept, .columns = s->columns,
                            .cond = s->cond, .residual = s->residual, .misfit = s->misfit};
    size_t n = out->size < sizeof full ? out->size : sizeof full;
    memcpy(out, &full, n);
    return TW_OK;
}

tw_result tw_refiner_result_fit(const tw_refiner_result *res, size_t *rank, double *cond,
                                double *residual, double *tol, double *lambda, double *sigma)
{
    if (!res) return TW_ERR_INVALID_ARGUMENT;
    if (rank) *rank = res->r.rank;
    if (cond) *cond = res->r.cond;
    if (residual) *residual = res->r.residual;
    if (tol) *tol = res->r.tol;
    if (lambda) *lambda = res->r.lambda;
    if (sigma) *sigma = res->r.sigma;
    return TW_OK;
}

size_t tw_refiner_result_heldout_count(const tw_refiner_result *res)
{
    return res ? res->n_held : 0;
}

tw_result tw_refiner_result_heldout(const tw_refiner_result *res, size_t i, unsigned *view,
                                    double *rms)
{
    if (!res) return TW_ERR_INVALID_ARGUMENT;
    if (i >= res->n_held) return TW_ERR_RANGE;
    if (view) *view = res->held_view[i];
    if (rms) *rms = res->held_rms[i];
    return TW_OK;
}

tw_result tw_refiner_result_texels(const tw_refiner_result *res, float *rgb, size_t n,
                                   tw_error *err)
{
    if (!res || !rgb)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_refiner_result_texels: %s is "
                            "NULL", res ? "rgb" : "result");
    size_t need = 3 * tw_domain_texels(&res->r.dom);
    if (n < need)
        return tw_error_set(err, TW_ERR_RANGE, "tw_refiner_result_texels: %zu floats, the "
                            "light needs %zu", n, need);
    return tw_refine_light_texels(&res->r, res->family, res->r.dom.level, rgb, err);
}

tw_result tw_refiner_result_latlong(const tw_refiner_result *res, unsigned width, float *rgb,
                                    size_t n, tw_error *err)
{
    if (!res || !rgb)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_refiner_result_latlong: %s is "
                            "NULL", res ? "rgb" : "result");
    if (width < 2 || width > 65536 || width % 2)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "lat-long width %u: want an even "
                            "width in 2..65536 (height = width/2)", width);
    size_t need = 3 * (size_t)width * (width / 2);
    if (n < need)
        return tw_error_set(err, TW_ERR_RANGE, "tw_refiner_result_latlong: %zu floats, a "
                            "%ux%u image needs %zu", n, width, width / 2, need);
    tw_domain fine;
    tw_domain_init(&fine, res->r.dom.kind, res->fine_level);
    float *ft = malloc(3 * tw_domain_texels(&fine) * sizeof *ft);
    if (!ft) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the light image");
    tw_result r = tw_refine_light_texels(&res->r, res->family, res->fine_level, ft, err);
    if (r == TW_OK) tw_refine_latlong(&fine, ft, (int)width, rgb); /* as refine -o */
    free(ft);
    return r;
}

tw_result tw_refiner_result_write_light(const tw_refiner_result *res, const char *path,
                                        tw_error *err)
{
    if (!res || !path)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_refiner_result_write_light: %s "
                            "is NULL", res ? "path" : "result");
    const tw_refine_result *r = &res->r;
    tw_light_info info = {.size = sizeof info, .domain = r->dom,
                          .family = tw_family_name(res->family),
                          .method = refiner_method_name(res->method), .scene = res->scene_path,
                          .tol_reason = r->tol_reason, .rank = (int64_t)r->rank, .frame = -1,
                          .tol = r->tol, .lambda = r->lambda, .cond = r->cond,
                          .residual = r->residual, .sigma = r->sigma};
    return tw_light_write(path, &info, r->n, r->index, r->coef, err);
}
