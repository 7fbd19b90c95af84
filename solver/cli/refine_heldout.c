/* refine_heldout.c — the held-out error of a recovered light: the reference path (reference
 * visibility, BRDF evaluated directly, no wavelets) of a view the solve did not use, under
 * the recovered light read at the scene's reference level (refine_light.c), against the
 * radiance that view's input gave at its visible, unmasked vertices. */
#include <stdlib.h>

#include "cli/cli_internal.h"
#include "format/common/error_internal.h"
#include "solver/cli/refine_cmd_internal.h"
#include "solver/eval_internal.h"
#include "solver/reference_internal.h"

tw_result refine_heldout_error(const refine_inputs *in, const tw_refine_result *r,
                               unsigned view, const tw_obs *ho, unsigned threads, int quiet,
                               double *rms, double *seconds, tw_error *err)
{
    *rms = -1;
    tw_domain rd;
    tw_domain_init(&rd, in->info.domain.kind, in->info.reference_level);
    size_t nv = (size_t)in->info.vertex_count, nt = tw_domain_texels(&rd);
    tw_scene_view sv;
    tw_result res = tw_scene_get_view(in->scene, view, &sv, err);
    if (res != TW_OK) return res;
    float *light = malloc(3 * nt * sizeof *light);
    double *rgb = calloc(3 * (nv ? nv : 1), sizeof *rgb);
    double *got = malloc(3 * (ho->count ? ho->count : 1) * sizeof *got);
    tw_ref_grid grid = {0};
    if (!light || !rgb || !got) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the held-out render "
                           "(%zu vertices, %zu texels)", nv, nt);
        goto done;
    }
    res = refine_light_texels(r, in->light_family, in->info.reference_level, light, err);
    if (res == TW_OK) res = tw_ref_grid_create(&rd, 1, &grid, err);
    if (res == TW_OK) {
        tw_progress bar;
        char label[32];
        snprintf(label, sizeof label, "held-out view %u", view);
        tw_progress_start(&bar, label, nv, quiet);
        tw_ref_job job = {.grid = &grid, .light = light, .eye = sv.eye, .stride = 1,
                          .threads = threads, .progress = tw_progress_callback,
                          .progress_user = &bar};
        res = tw_render_reference(in->scene, &job, rgb, seconds, err);
        tw_progress_finish(&bar);
    }
    if (res == TW_OK) {
        for (size_t x = 0; x < ho->count; x++)
            for (int c = 0; c < 3; c++) got[3 * x + c] = rgb[3 * (size_t)ho->vertex[x] + c];
        *rms = tw_relative_rms(got, ho->rgb, ho->count, 1);
    }
done:
    tw_ref_grid_free(&grid);
    free(light);
    free(rgb);
    free(got);
    return res;
}
