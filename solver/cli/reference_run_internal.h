/* reference_run_internal.h — the reference path as the twsolve subcommands run it: read a
 * light at the scene's reference level and evaluate every stride-th vertex for one view,
 * with a progress bar on a terminal (reference_run.c). */
#ifndef TW_SOLVER_CLI_REFERENCE_RUN_INTERNAL_H
#define TW_SOLVER_CLI_REFERENCE_RUN_INTERNAL_H

#include <stddef.h>

#include "triwave/common.h"
#include "triwave/scene.h"

/* What one reference render of a scene needs. */
typedef struct tw_ref_run {
    const char *light;     /* environment map path (EXR, HDR, PFM; lat-long or cube) */
    int clamp_negative;    /* clamp negative pixels to 0 instead of failing */
    int latlong;           /* a lat-long light's convention (io/latlong.h; 0 = openexr) */
    unsigned sub;          /* sample points per texel side, 1..8 */
    const double *eye;     /* view position; NULL: the scene's view 0 */
    size_t stride;         /* every stride-th vertex (0 or 1: all) */
    unsigned threads;      /* OpenMP threads */
    int quiet;             /* no progress bar */
} tw_ref_run;

/* Evaluates the reference path of scene s (info: its info) under q->light into
 * rgb[3·vertex] (rows off the stride untouched); *seconds (may be NULL) gets the time of the
 * vertex loop.  TW_ERR_NOT_FOUND naming `scene_path` when the scene has no reference
 * visibility; the light reader's errors otherwise. */
tw_result tw_ref_run_scene(tw_scene *s, const tw_scene_info *info, const char *scene_path,
                           const tw_ref_run *q, double *rgb, double *seconds, tw_error *err);

#endif
