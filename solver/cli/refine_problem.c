/* refine_problem.c — twsolve refine's flags turned into the library's inverse problem
 * (solver/refine/problem_internal.h): the inputs of every frame (file patterns expanded),
 * the truth map of every frame, the --transforms camera check, and the progress bar. */
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/cli/refine_cmd_internal.h"
#include "solver/cli/refine_transforms_internal.h"

void refine_bar_progress(void *user, const char *label, uint64_t done, uint64_t total)
{
    refine_bar *b = user;
    if (!label) tw_progress_finish(&b->bar);
    else if (done == 0) tw_progress_start(&b->bar, label, total, b->quiet);
    else tw_progress_update(&b->bar, done);
}

/* tw_problem_opts.check_scene: the cameras of --transforms against the scene's views. */
static tw_result refine_check_transforms(void *user, const tw_scene *scene, tw_error *err)
{
    return refine_transforms_check(user, scene, err);
}

/* The paths a run reads, owned (refine_paths_free). */
typedef struct refine_paths {
    tw_problem_input *inputs;      /* frames × n_views */
    const char **truth;            /* frames, or NULL */
    char **owned;                  /* expanded patterns */
    size_t n_owned;
} refine_paths;

/* Returns a copy of pattern p with the values vals expanded (refine_pattern; p itself when
 * it has no conversion), kept in ps->owned; NULL when out of memory. */
static const char *refine_expand(refine_paths *ps, const char *p, const long *vals, int nvals)
{
    char buf[4096];
    if (refine_pattern(p, vals, nvals, buf, sizeof buf) <= 0) return p;
    char *c = strdup(buf);
    if (c) ps->owned[ps->n_owned++] = c;
    return c;
}

/* Fills ps with the input path of every frame's views and the truth path of every frame. */
static tw_result refine_paths_fill(const refine_args *a, size_t frames, refine_paths *ps,
                                   tw_error *err)
{
    size_t n = frames * a->n_views;
    ps->inputs = calloc(n ? n : 1, sizeof *ps->inputs);
    ps->truth = a->truth ? calloc(frames, sizeof *ps->truth) : NULL;
    ps->owned = calloc(n + frames + 1, sizeof *ps->owned);
    if (!ps->inputs || !ps->owned || (a->truth && !ps->truth))
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu inputs", n);
    for (size_t f = 0; f < frames; f++) {
        for (size_t i = 0; i < a->n_views; i++) {
            const char *p = a->observed[a->n_observed == 1 ? 0 : i];
            long vals[2] = {(long)f, (long)a->views[i]};
            if (a->frames) p = refine_expand(ps, p, vals, 2);
            if (!p) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
            ps->inputs[f * a->n_views + i] = (tw_problem_input){.kind = TW_INPUT_FILE, .path = p};
        }
        if (a->truth) {
            long val = (long)f;
            const char *p = a->frames ? refine_expand(ps, a->truth, &val, 1) : a->truth;
            if (!p) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
            ps->truth[f] = p;
        }
    }
    return TW_OK;
}

/* Frees what refine_paths_fill allocated. */
static void refine_paths_free(refine_paths *ps)
{
    for (size_t i = 0; i < ps->n_owned; i++) free(ps->owned[i]);
    free(ps->owned);
    free(ps->inputs);
    free(ps->truth);
}

tw_result refine_inputs_open(const refine_args *a, refine_inputs *in, int *usage,
                             tw_error *err)
{
    memset(in, 0, sizeof *in);
    *usage = 0;
    size_t frames = a->frames ? (size_t)a->frames : 1;
    refine_paths ps = {0};
    refine_bar bar = {.quiet = a->quiet || a->json};
    tw_result r = refine_paths_fill(a, frames, &ps, err);
    tw_problem_opts o = {.scene = a->scene, .tensor = a->tensor, .views = a->views,
                         .n_views = a->n_views, .held = a->held, .n_held = a->n_held,
                         .frames = frames, .inputs = ps.inputs, .vertices = a->vertices,
                         .vertex_samples = a->vertex_samples,
                         .image_w = (unsigned)a->image_w, .image_h = (unsigned)a->image_h,
                         .clamp = a->clamp, .subpixels = (unsigned)a->subpixels,
                         .background = a->background, .bg_stride = (unsigned)a->bg_stride,
                         .merge_triangles = a->merge_triangles, .max_level = a->max_level,
                         .budget_v = a->budget_v, .budget_rho = a->budget_rho,
                         .noise_sigma = a->noise_sigma, .noise_rel = a->noise_rel,
                         .method = a->method, .truth = ps.truth, .latlong = a->latlong,
                         .check_scene = a->transforms ? refine_check_transforms : NULL,
                         .check_user = (void *)a, .progress = refine_bar_progress,
                         .progress_user = &bar};
    if (r == TW_OK) r = tw_problem_open(&o, in, usage, err);
    refine_paths_free(&ps);
    return r;
}

void refine_inputs_free(refine_inputs *in)
{
    tw_problem_free(in);
}
