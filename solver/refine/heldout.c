/* heldout.c — the held-out errors of a recovered light: the reference path (reference
 * visibility, BRDF evaluated directly, no wavelets) of a view the solve did not use, under
 * the recovered light read at the scene's reference level (texels.c), turned into the
 * held-out view's rows — its vertices, or its pixels through the pixel model
 * (tw_obs_mix_predict) — and compared
 *   - "vs held-out image": with the held-out input itself (what a user has: noise included);
 *   - "vs clean truth" (--truth): with the same rows of a reference render of the view under
 *     the true light, so the figure measures the light, not the noise of the input or the
 *     way it was sampled. */
#include <stdlib.h>

#include <stdio.h>

#include "format/common/error_internal.h"
#include "solver/refine/problem_internal.h"
#include "solver/refine/texels_internal.h"
#include "solver/render/eval_internal.h"
#include "solver/render/reference_internal.h"

/* A held-out render's progress, handed on to the caller's tw_problem_progress_fn. */
typedef struct heldout_progress {
    tw_problem_progress_fn fn;     /* the caller's (NULL: none) */
    void *user;                    /* its argument */
    const char *label;             /* "held-out view N" */
} heldout_progress;

/* tw_progress_fn of the reference render: reports to the caller's function; never stops. */
static int heldout_progress_cb(void *user, uint64_t done, uint64_t total)
{
    heldout_progress *hp = user;
    if (hp->fn && done) hp->fn(hp->user, hp->label, done, total);
    return 0;
}

/* Renders the reference path of view `sv` under `light` (texels of rd) into rgb (per vertex). */
static tw_result heldout_render(const tw_problem *in, const tw_ref_grid *grid,
                                const float *light, const tw_scene_view *sv, unsigned view,
                                unsigned threads, tw_problem_progress_fn progress,
                                void *progress_user, double *rgb, double *seconds,
                                tw_error *err)
{
    char label[32];
    snprintf(label, sizeof label, "held-out view %u", view);
    heldout_progress hp = {.fn = progress, .user = progress_user, .label = label};
    if (progress) progress(progress_user, label, 0, (uint64_t)in->info.vertex_count);
    tw_ref_job job = {.grid = grid, .light = light, .eye = sv->eye, .stride = 1,
                      .threads = threads, .progress = heldout_progress_cb,
                      .progress_user = &hp};
    double secs = 0;
    tw_result r = tw_render_reference(in->scene, &job, rgb, &secs, err);
    if (progress) progress(progress_user, NULL, 0, 0);
    *seconds += secs;
    return r;
}

/* Turns per-vertex radiance rgb of view `view` into the held-out rows' values got. */
static void heldout_rows(const tw_obs *ho, const tw_obs_mix *hmix, unsigned view,
                         const double *rgb, double *got)
{
    if (hmix) {
        tw_obs_mix_predict(hmix, ho, view, rgb, NULL, got);
        return;
    }
    for (size_t x = 0; x < ho->count; x++)
        for (int c = 0; c < 3; c++) got[3 * x + c] = rgb[3 * (size_t)ho->vertex[x] + c];
}

tw_result tw_problem_heldout_error(const tw_problem *in, const tw_refine_result *r,
                                   unsigned view, const tw_obs *ho, const tw_obs_mix *hmix,
                                   const float *truth, unsigned threads,
                                   tw_problem_progress_fn progress, void *progress_user,
                                   double *rms, double *truth_rms, double *seconds,
                                   tw_error *err)
{
    *rms = -1, *truth_rms = -1, *seconds = 0;
    tw_domain rd;
    tw_domain_init(&rd, in->info.domain.kind, in->info.reference_level);
    size_t nv = (size_t)in->info.vertex_count, nt = tw_domain_texels(&rd);
    size_t m = ho->count ? ho->count : 1;
    tw_scene_view sv;
    tw_result res = tw_scene_get_view(in->scene, view, &sv, err);
    if (res != TW_OK) return res;
    float *light = malloc(3 * nt * sizeof *light);
    double *rgb = calloc(3 * (nv ? nv : 1), sizeof *rgb);
    double *got = malloc(3 * m * sizeof *got), *want = malloc(3 * m * sizeof *want);
    tw_ref_grid grid = {0};
    if (!light || !rgb || !got || !want) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the held-out render "
                           "(%zu vertices, %zu texels)", nv, nt);
        goto done;
    }
    res = tw_refine_light_texels(r, in->light_family, in->info.reference_level, light, err);
    if (res == TW_OK) res = tw_ref_grid_create(&rd, 1, &grid, err);
    if (res == TW_OK)
        res = heldout_render(in, &grid, light, &sv, view, threads, progress, progress_user, rgb,
                             seconds, err);
    if (res == TW_OK) {
        heldout_rows(ho, hmix, view, rgb, got);
        *rms = tw_relative_rms(got, ho->rgb, ho->count, 1);
    }
    if (res == TW_OK && truth) {
        res = heldout_render(in, &grid, truth, &sv, view, threads, progress, progress_user, rgb,
                             seconds, err);
        if (res == TW_OK) {
            heldout_rows(ho, hmix, view, rgb, want);
            *truth_rms = tw_relative_rms(got, want, ho->count, 1);
        }
    }
done:
    tw_ref_grid_free(&grid);
    free(light);
    free(rgb);
    free(got);
    free(want);
    return res;
}
