/* renderer_internal.h — what twsolve render uses of the public renderer (include/triwave/
 * render.h, renderer.c) beyond its public calls: the set-up in the CLI's order (scene, the
 * request's checks, then the tensor), the render into the internal statistics, and the
 * scene and tensor handles the CLI's outputs need.  The CLI and the public API go through
 * these same functions, so the same checks and messages hold for both.
 *
 * These names are hidden (not TW_API): libtriwave-solver.so does not export them. */
#ifndef TW_SOLVER_RENDERER_INTERNAL_H
#define TW_SOLVER_RENDERER_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/render/job_internal.h"
#include "solver/render/raster_internal.h"
#include "triwave/render.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

/* One render of a renderer, in the CLI's terms. */
typedef struct tw_renderer_spec {
    int path;          /* TW_PATH_TENSOR, TW_PATH_HAAR or TW_PATH_REFERENCE */
    uint32_t view;     /* the view */
    int range;         /* 1: only vertices [first, end) */
    uint64_t first;    /* range start */
    uint64_t end;      /* range end (exclusive) */
} tw_renderer_spec;

/* Opens the scene at scene_path with options opt (NULL = defaults, validated) into *out,
 * without a tensor.  On error *out is NULL. */
tw_result tw_renderer_open_scene(const char *scene_path, const tw_renderer_options *opt,
                                 tw_renderer **out, tw_error *err);

/* Returns TW_OK when r's scene renders on the Haar path without a tensor, else
 * TW_ERR_INVALID_ARGUMENT naming the tensor it needs (families and level). */
tw_result tw_renderer_need_tensor(const tw_renderer *r, tw_error *err);

/* Opens the tensor at tensor_path and checks it against r's scene ("TENSOR vs SCENE: why",
 * TW_ERR_INVALID_ARGUMENT); r keeps it.  r must not have a tensor yet. */
tw_result tw_renderer_attach_tensor(tw_renderer *r, const char *tensor_path, tw_error *err);

/* Checks that r's scene has what spec names: the vertex range (TW_ERR_RANGE), a range only
 * on the wavelet paths (TW_ERR_INVALID_ARGUMENT), the view (TW_ERR_RANGE). */
tw_result tw_renderer_check_spec(const tw_renderer *r, const tw_renderer_spec *spec,
                                 tw_error *err);

/* Renders spec (checked by tw_renderer_check_spec) under r's light into rgb (3 doubles per
 * vertex; rows not rendered are untouched) and fills *st (wavelet paths: everything
 * tw_render_run measures; reference path: evaluated and eval_seconds). */
tw_result tw_renderer_run(tw_renderer *r, const tw_renderer_spec *spec, double *rgb,
                          tw_render_stats *st, tw_error *err);

/* Rasterizes per-vertex radiance rgb from cam into image (3 floats per pixel, background
 * 0) and cover (1 where the mesh covers a pixel; may be NULL), as tw_raster_render. */
tw_result tw_renderer_raster(const tw_renderer *r, const tw_camera *cam, unsigned width,
                             unsigned height, const double *rgb, float *image, uint8_t *cover,
                             tw_error *err);

/* The scene, its info and the tensor (NULL without one) r holds (borrowed from r). */
tw_scene *tw_renderer_scene_handle(const tw_renderer *r);
const tw_scene_info *tw_renderer_scene_info(const tw_renderer *r);
tw_tensor *tw_renderer_tensor_handle(const tw_renderer *r);

#endif
