/* obs_internal.h — observations for inverse rendering: the radiance a camera saw at the
 * scene's vertices, per view, read from images (EXR, HDR, PFM, sampled at each vertex the
 * view sees) or from per-vertex PLYs, and the seeded noise of synthetic observations
 * (solver/observe/).
 *
 * Invariants of a tw_obs (kept by every function that appends to one):
 *   1. Each observation is one (vertex, view) pair with finite, non-negative RGB radiance.
 *   2. A (vertex, view) pair occurs at most once.
 *   3. Observations are appended view by view, vertices ascending within a view. */
#ifndef TW_SOLVER_OBSERVE_OBS_INTERNAL_H
#define TW_SOLVER_OBSERVE_OBS_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"
#include "triwave/scene.h"

/* A list of observations (the rows of the inverse problem). */
typedef struct tw_obs {
    size_t count;       /* observations */
    size_t cap;         /* allocated entries */
    uint32_t *vertex;   /* count: vertex index (owned) */
    uint32_t *view;     /* count: view index (owned) */
    double *rgb;        /* 3·count: observed linear radiance, RGB interleaved (owned) */
} tw_obs;

/* How images are read. */
typedef struct tw_obs_read_opts {
    unsigned width, height;   /* the size every image of a view must have (the render size) */
    int clamp_negative;       /* clamp negative pixels to 0 (counted) instead of refusing */
} tw_obs_read_opts;

/* What reading one input did. */
typedef struct tw_obs_read_stats {
    size_t visible;           /* vertices the view sees (z-buffer, inside the image) */
    size_t masked;            /* of which masked out (alpha 0 / mask 0) */
    size_t added;             /* observations appended */
    size_t clamped;           /* negative values clamped (clamp_negative only) */
} tw_obs_read_stats;

/* Frees the arrays of o and zeroes it; NULL or zeroed is fine. */
void tw_obs_free(tw_obs *o);

/* Finds which vertices of scene s view `view` sees in a width × height image: pixel[v] =
 * y·width + x of the pixel containing vertex v's projection when v lies inside the image,
 * in front of the camera and not behind the z-buffer of the scene's triangles (depth test
 * with a tolerance relative to the depth, documented in the .c), else −1.  pixel has
 * vertex_count entries.  TW_ERR_RANGE for a view the scene lacks, TW_ERR_OUT_OF_MEMORY. */
tw_result tw_obs_visible_pixels(tw_scene *s, uint32_t view, unsigned width, unsigned height,
                                int64_t *pixel, tw_error *err);

/* Reads image `path` (EXR, HDR or PFM; an alpha channel of 0 masks a pixel out) as the
 * observation of view `view` and appends one observation per visible, unmasked vertex
 * (the image sampled at the vertex's projected position).  Refuses, naming the file:
 * a size other than opts->width × opts->height, a NaN/Inf pixel (pixel and channel), a
 * negative pixel unless clamp_negative, a view the scene lacks.  On error o is unchanged.
 * st may be NULL. */
tw_result tw_obs_read_image(tw_scene *s, uint32_t view, const char *path,
                            const tw_obs_read_opts *opts, tw_obs *o, tw_obs_read_stats *st,
                            tw_error *err);

/* tw_obs_read_image on an image already in memory (img, named `path` in messages; its
 * values validated as tw_image_read validates a file's, e.g. by tw_obs_image_from_rgba):
 * the same refusals after reading, o unchanged on error.  img is only read. */
struct tw_image;
tw_result tw_obs_image_vertices(tw_scene *s, uint32_t view, const char *path,
                                const struct tw_image *img, const tw_obs_read_opts *opts,
                                tw_obs *o, tw_obs_read_stats *st, tw_error *err);

/* Reads a per-vertex PLY (`red green blue` float or uchar properties, optional `mask`; the
 * vertex count must be the scene's) as the observation of view `view` and appends one
 * observation per vertex with mask ≠ 0.  Same refusals as tw_obs_read_image. */
tw_result tw_obs_read_ply(tw_scene *s, uint32_t view, const char *path,
                          const tw_obs_read_opts *opts, tw_obs *o, tw_obs_read_stats *st,
                          tw_error *err);

/* tw_obs_read_ply on values in memory: rgb holds vertex_count × 3 floats (vertex v's RGB at
 * rgb[3v..3v+3)), mask NULL or vertex_count flags (0: not observed), `name` names them in
 * messages.  The same refusals (NaN/Inf, negative unless clamp_negative, a view the scene
 * lacks or o holds); o unchanged on error.  n must be the scene's vertex count
 * (TW_ERR_INVALID_ARGUMENT otherwise).  rgb and mask are only read. */
tw_result tw_obs_add_vertex_rgb(tw_scene *s, uint32_t view, const char *name, const float *rgb,
                                const uint8_t *mask, size_t n, const tw_obs_read_opts *opts,
                                tw_obs *o, tw_obs_read_stats *st, tw_error *err);

/* Fills *img (tw_image_free) with a copy of the width × height RGBA floats rgba (pixel
 * (x, y), row 0 at the top, at rgba[4(y·width + x)]; alpha 0 masks a pixel out, as an EXR's
 * A channel does), refusing, naming `name`, the pixel and the channel: a size of 0 or
 * beyond 65536 a side, a NaN/Inf value, a negative RGB value unless clamp_negative (then
 * set to 0 and counted in img->clamped).  TW_ERR_OUT_OF_MEMORY. */
tw_result tw_obs_image_from_rgba(const char *name, const float *rgba, unsigned width,
                                 unsigned height, int clamp_negative, struct tw_image *img,
                                 tw_error *err);

/* Adds Gaussian noise of standard deviation rel × (mean of rgb over the rows with
 * mask[r] ≠ 0, all three channels; mask NULL = every row) to rgb[3·r + c] of the n rows,
 * from a counter-based generator seeded by `seed` (the same seed gives the same noise on
 * any machine and thread count).  Returns the σ used (0, rgb untouched, when rel ≤ 0, no
 * row is selected or their mean is not positive).  Values may become negative. */
double tw_obs_add_noise(double *rgb, size_t n, const uint8_t *mask, double rel, uint64_t seed);

/* Returns standard normal number `counter` of the stream seeded by `seed` (the value
 * tw_obs_add_noise scales by σ for rgb[counter], counter = 3·row + channel): a pure
 * function of (seed, counter), from splitmix64 and Box–Muller (noise.c). */
double tw_obs_normal_at(uint64_t seed, uint64_t counter);

#endif
