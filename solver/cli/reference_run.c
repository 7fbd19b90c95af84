/* reference_run.c — the reference path with its light read at the scene's reference level
 * and a progress bar, shared by twsolve render and twsolve bench. */
#include <stdlib.h>

#include "cli/cli_internal.h"
#include "format/common/error_internal.h"
#include "solver/cli/reference_run_internal.h"
#include "solver/render/light_internal.h"
#include "solver/render/reference_internal.h"

tw_result tw_ref_run_scene(tw_scene *s, const tw_scene_info *info, const char *scene_path,
                           const tw_ref_run *q, double *rgb, double *seconds, tw_error *err)
{
    if (info->reference_level == 0)
        return tw_error_set(err, TW_ERR_NOT_FOUND,
                            "%s has no reference visibility (baked with --reference-level "
                            "0): the reference path needs it", scene_path);
    tw_domain rd;
    tw_domain_init(&rd, info->domain.kind, info->reference_level);
    float *texels = NULL;
    tw_ref_grid grid = {0};
    tw_result r = tw_light_load_texels_conv(q->light, &rd, q->clamp_negative, q->latlong,
                                            &texels, err);
    if (r == TW_OK) r = tw_ref_grid_create(&rd, q->sub, &grid, err);
    if (r == TW_OK) {
        tw_progress bar;
        tw_progress_start(&bar, "reference", info->vertex_count, q->quiet);
        tw_ref_job job = {.grid = &grid, .light = texels, .eye = q->eye, .stride = q->stride,
                          .threads = q->threads, .progress = tw_progress_callback,
                          .progress_user = &bar};
        r = tw_render_reference(s, &job, rgb, seconds, err);
        tw_progress_finish(&bar);
    }
    tw_ref_grid_free(&grid);
    free(texels);
    return r;
}
