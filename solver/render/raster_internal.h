/* raster_internal.h — what a render writes: a z-buffered image of per-vertex colours from a
 * pinhole camera (raster.c), the per-vertex PLY (raster.c) and the EXR + PNG pair
 * (light_io.c). */
#ifndef TW_SOLVER_RASTER_INTERNAL_H
#define TW_SOLVER_RASTER_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"

/* A pinhole camera looking from eye at target. */
typedef struct tw_camera {
    double eye[3];    /* position */
    double target[3]; /* look-at point */
    double up[3];     /* approximate up vector */
    double fov_deg;   /* vertical field of view, degrees (0 < fov < 180) */
} tw_camera;

/* Camera-space depth below which a vertex counts as behind the camera. */
#define TW_RASTER_NEAR 1e-6

/* A vertex projected by a camera into a width × height image. */
typedef struct tw_screen_vertex {
    double x, y;   /* pixel coordinates (x right, y down): pixel (i, j) spans [i, i+1) ×
                      [j, j+1), its centre is (i + 0.5, j + 0.5); 0 when ok is 0 */
    double w;      /* camera-space depth along the view axis (> 0 in front) */
    int ok;        /* 1 if in front of the near plane (w > TW_RASTER_NEAR) */
} tw_screen_vertex;

/* Writes the camera's unit axes: fwd (eye → target), right and upv (image x right, y up;
 * when up is parallel to the view another up is picked), the frame tw_raster_project uses:
 * pixel coordinates (x, y) of a width × height image look along
 * fwd + (2x/width − 1)·aspect·t·right + (1 − 2y/height)·t·upv, t = tan(fov/2),
 * aspect = width/height.  TW_ERR_INVALID_ARGUMENT as tw_raster_project. */
tw_result tw_raster_basis(const tw_camera *cam, unsigned width, unsigned height,
                          double fwd[3], double right[3], double upv[3], tw_error *err);

/* Projects `vertices` positions (3 floats each) through the pinhole camera into sv (one
 * entry per vertex; the image's aspect is width/height, fov the vertical one).
 * TW_ERR_INVALID_ARGUMENT for a degenerate camera (eye = target, fov outside (0, 180)) or
 * an empty image; sv is then untouched. */
tw_result tw_raster_project(const tw_camera *cam, unsigned width, unsigned height,
                            const float *positions, size_t vertices, tw_screen_vertex *sv,
                            tw_error *err);

/* Fills zbuf (width × height floats, row 0 at the top) with the depth of the nearest
 * triangle at each pixel centre, FLT_MAX where none: the z-buffer tw_raster_render draws
 * with (same coverage rule, same depths), for vertices projected by tw_raster_project. */
void tw_raster_depth(const tw_screen_vertex *sv, size_t vertices, const uint32_t *triangles,
                     size_t ntri, unsigned width, unsigned height, float *zbuf);

/* tw_raster_depth that also fills tri (width × height): 1 + the index of the triangle whose
 * depth zbuf holds at each pixel centre (the triangle tw_raster_render colours the pixel
 * with), 0 where none covers it. */
void tw_raster_triangles(const tw_screen_vertex *sv, size_t vertices, const uint32_t *triangles,
                         size_t ntri, unsigned width, unsigned height, float *zbuf,
                         uint32_t *tri);

/* Writes to w the perspective-correct barycentric weights (summing to 1) of the point
 * (px, py), in pixel coordinates, in the projected triangle a, b, c of nonzero screen area:
 * the weights tw_raster_render interpolates the vertex colours with. */
void tw_raster_weights(const tw_screen_vertex *a, const tw_screen_vertex *b,
                       const tw_screen_vertex *c, double px, double py, double w[3]);

/* Rasterizes triangles with per-vertex RGB colours (Gouraud, perspective-correct) through a
 * z-buffer into rgb[3·(y·width + x)] (row 0 at the top); pixels no triangle covers get
 * `background`; coverage[y·width + x] (may be NULL) gets 1 where covered.  Pixel centres are
 * sampled; triangles crossing the near plane are skipped.  TW_ERR_INVALID_ARGUMENT for a
 * degenerate camera, TW_ERR_OUT_OF_MEMORY for the z-buffer. */
tw_result tw_raster_render(const tw_camera *cam, unsigned width, unsigned height,
                           const float *positions, const double *colors, size_t vertices,
                           const uint32_t *triangles, size_t ntri, const float background[3],
                           float *rgb, uint8_t *coverage, tw_error *err);

/* Writes an ASCII PLY with float vertex properties x y z red green blue and the faces
 * (vertex_indices) atomically to path; colours are the linear radiance, not clamped. */
tw_result tw_ply_write(const char *path, const float *positions, const double *colors,
                       size_t vertices, const uint32_t *triangles, size_t ntri, tw_error *err);

/* tw_ply_write with, when mask is not NULL, a uchar vertex property `mask` after blue
 * (1 where mask[v] ≠ 0, else 0): the observation mask of a synthetic view. */
tw_result tw_ply_write_masked(const char *path, const float *positions, const double *colors,
                              const uint8_t *mask, size_t vertices, const uint32_t *triangles,
                              size_t ntri, tw_error *err);

/* Writes rgb (width × height, row 0 at the top) as a float EXR at exr_path (if not NULL)
 * and a tone-mapped PNG at png_path (if not NULL) with the given exposure; atomic. */
tw_result tw_image_save(const char *exr_path, const char *png_path, const float *rgb,
                        unsigned width, unsigned height, double exposure, tw_error *err);

#endif
