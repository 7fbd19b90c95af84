/* pixels_internal.h — the pixel model of observations: an image pixel is one row of the
 * inverse problem, the linear combination of vertex rows that the renderer which drew the
 * image put in that pixel (pixels.c), plus, optionally, background pixels that see the
 * light itself, and the thin layer that turns columns of vertex samples
 * into columns of pixel rows (mix.c).
 *
 * The model.  A pinhole image of width × height pixels is sampled on an S × S grid per
 * pixel (S = subpixels; S = 1 is the pixel centre, exactly what `twsolve render -o` draws).
 * Each sample point sees the nearest triangle of the scene's z-buffer (solver/render/raster.c, at
 * S·width × S·height) and, through the perspective-correct barycentric weights of that
 * triangle, a convex combination of three vertex radiances.  Pixel p's row is
 *     b_p = Σ_e w_e · B(vertex_e, view),    w_e = (barycentric weight) / S²,
 * summed over the S² samples (entries of the same vertex merged).  B(v, w) is the vertex
 * row M_(v,w),: of the per-vertex system, so the pixel row of M is Σ_e w_e M_(v_e, w),:.
 *
 * Which pixels become rows (pixels.c says why for each):
 *   - every sample of the pixel hits a triangle whose weighted vertices all face the camera,
 *     and the image's alpha (when it has one) is ≥ 1: a surface row;
 *   - alpha ≤ 0: masked out (counted);
 *   - 0 < alpha < 1, or some but not all samples hit the mesh: a silhouette pixel, excluded
 *     (counted), because its value blends the surface with whatever lies behind by a
 *     coverage that only the renderer that made the image knows exactly;
 *   - a sample on a triangle with a weighted vertex facing away from the camera: excluded
 *     (grazing; such a vertex has no ρ̃ row, scene invariant 3);
 *   - no sample hits the mesh: the background, a row of the light itself with --background
 *     (one pixel per bg_stride × bg_stride block: a map at the light's level has few
 *     texels, so every background pixel would add rows, not information), else skipped
 *     (counted).
 *
 * Cost, per view of P pixels: time O(S²·P + Σ triangle bounding boxes) for the z-buffer
 * and the weights; memory 8·S²·P bytes of z-buffer and triangle ids while a view is read,
 * and 12 bytes per mix entry kept (at most 3·S² per surface row; 3 for S = 1) plus 40 bytes
 * per row (tw_obs).  The columns of M are then pixel rows long: 8 bytes × rows × columns,
 * as for any observation; a column costs its vertex-sample column plus one multiply-add
 * per mix entry (mix.c). */
#ifndef TW_SOLVER_OBSERVE_PIXELS_INTERNAL_H
#define TW_SOLVER_OBSERVE_PIXELS_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/observe/obs_internal.h"
#include "triwave/common.h"
#include "triwave/family.h"
#include "triwave/scene.h"
#include "triwave/sphere.h"

/* The vertex of a background row in a tw_obs of pixel rows (it observes no vertex). */
#define TW_OBS_NO_VERTEX UINT32_MAX

/* A sparse pixel → vertex-sample mix.  Invariants (kept by every function that appends):
 *   1. samples holds distinct (vertex, view) pairs, view by view, vertices ascending
 *      (obs_internal.h invariants 2–3); its rgb is zero (samples are not observed).
 *   2. Row x of the pixel rows has the surface entries off[x] .. off[x+1]−1 (sample col[e],
 *      weight w[e] > 0, or of either sign after merge_triangles) and the background entries boff[x] .. boff[x+1]−1 (texel btex[e] of
 *      bdom, weight bw[e] > 0); a row has entries of one kind only.
 *   3. rows equals the count of the tw_obs of pixel rows the mix was built with. */
typedef struct tw_obs_mix {
    tw_obs samples;           /* the vertex samples the rows combine (owned) */
    size_t rows;              /* pixel rows */
    size_t nnz, cap_rows, cap_nnz, bnnz, cap_bnnz; /* entries and capacities */
    uint64_t *off;            /* rows + 1 surface offsets (owned) */
    uint32_t *col;            /* nnz sample indices (owned) */
    double *w;                /* nnz weights (owned) */
    uint64_t *boff;           /* rows + 1 background offsets (owned) */
    uint32_t *btex;           /* bnnz domain-wide texel indices of bdom (owned) */
    double *bw;               /* bnnz weights: the fraction of the pixel in that texel */
    tw_domain bdom;           /* the domain of btex (the light's) */
} tw_obs_mix;

/* How images are read as pixels. */
typedef struct tw_pixel_opts {
    unsigned width, height;   /* the size every image must have */
    int clamp_negative;       /* clamp negative pixels to 0 (counted) instead of refusing */
    unsigned subpixels;       /* S: S × S samples per pixel, 1..16 (1: the centre) */
    int background;           /* pixels seeing no surface become rows of the light */
    unsigned bg_subpixels;    /* samples per side of a background pixel's directions (≥ 1) */
    unsigned bg_stride;       /* background rows from pixels with x, y multiples of it only
                                 (0 or 1: every one); the others count as unseen */
    tw_domain light;          /* the light's domain (background rows) */
    int merge_triangles;      /* replace the rows of the pixels on one triangle by ≤ 3 rows
                                 with the same least-squares objective (merge.c); not with
                                 background */
} tw_pixel_opts;

/* What reading one image did (pixel counts). */
typedef struct tw_pixel_stats {
    size_t surface;           /* rows added that see the surface */
    size_t background;        /* rows added that see the light (--background) */
    size_t masked;            /* alpha ≤ 0 */
    size_t silhouette;        /* partial coverage or 0 < alpha < 1: excluded */
    size_t grazing;           /* a weighted vertex faces away: excluded */
    size_t unseen;            /* no surface and no --background: skipped */
    size_t clamped;           /* negative values clamped (clamp_negative only) */
    size_t merged;            /* rows saved by merge_triangles (surface counts pixels) */
} tw_pixel_stats;

/* Frees the arrays of m and zeroes it; NULL or zeroed is fine. */
void tw_obs_mix_free(tw_obs_mix *m);

/* Reads image `path` (EXR, HDR or PFM; alpha optional) of view `view` and appends its
 * pixel rows (file comment) to rows (rgb = the pixel, vertex = the vertex of largest
 * weight, TW_OBS_NO_VERTEX for a background row) and to mix.  Refuses, naming the file:
 * a size other than o->width × o->height, a NaN/Inf pixel or alpha, a negative pixel
 * unless clamp_negative, a view the scene lacks or rows already holds, subpixels outside
 * 1..16.  All or nothing: on error rows and mix are unchanged.  st may be NULL. */
tw_result tw_obs_read_pixels(tw_scene *s, uint32_t view, const char *path,
                             const tw_pixel_opts *o, tw_obs *rows, tw_obs_mix *mix,
                             tw_pixel_stats *st, tw_error *err);

/* tw_obs_read_pixels on an image already in memory (img, named `path` in messages, its
 * values validated, e.g. by tw_obs_image_from_rgba): the same refusals, all or nothing.
 * img is only read. */
struct tw_image;
tw_result tw_obs_image_pixels(tw_scene *s, uint32_t view, const char *path,
                              const struct tw_image *img, const tw_pixel_opts *o, tw_obs *rows,
                              tw_obs_mix *mix, tw_pixel_stats *st, tw_error *err);

/* Replaces rows r0 .. of rows and m (one view's, no background rows; their sample indices
 * final) by the merged rows of merge.c: rtri[x − r0] is the triangle every sample of row x
 * lies on, or UINT32_MAX (kept as it is).  Row weights may then be negative and row values
 * too.  TW_ERR_OUT_OF_MEMORY leaves rows and m unchanged. */
tw_result tw_obs_mix_merge_tail(tw_obs *rows, tw_obs_mix *m, size_t r0, const uint32_t *rtri,
                                tw_error *err);

/* Fills cols[c·mix->rows + x] (c < n) with the pixel-row columns: Σ_e w_e scols[c·ns +
 * col_e] for surface rows (ns = mix->samples.count; scols are the vertex-sample columns of
 * the light indices j[0..n)), and for background rows Σ_e bw_e ψ_j(btex_e), ψ_j the texel
 * values (tw_dwt2_reconstruct) of light basis function j in family fam on mix->bdom.
 * TW_ERR_OUT_OF_MEMORY. */
tw_result tw_obs_mix_columns(const tw_obs_mix *mix, const tw_family *fam, const uint32_t *j,
                             size_t n, const double *scols, double *cols, tw_error *err);

/* The constant part of every fit's residual over pixel rows (mix_orth.c): *rss = Σ over
 * the three channels of min_y ‖b − W y‖² (b the surface rows' RGB in rows, W the mix's
 * surface entries, y free per vertex sample), an upper bound within CG's tolerance; *dim =
 * min(samples used, surface rows) + background rows, the dimension of the space a fit's
 * prediction moves in.  TW_ERR_OUT_OF_MEMORY. */
tw_result tw_obs_mix_orth_rss(const tw_obs_mix *m, const tw_obs *rows, double *rss,
                              size_t *dim, tw_error *err);

/* Writes out[3x + c] for the rows x of view `view` in rows/mix (others untouched): Σ_e w_e
 * vrgb[3·vertex_e + c] for surface rows from the per-vertex radiance vrgb of that view,
 * and Σ_e bw_e texels[3·btex_e + c] for background rows from the light's texels on
 * mix->bdom (texels may be NULL: background rows get 0). */
void tw_obs_mix_predict(const tw_obs_mix *mix, const tw_obs *rows, uint32_t view,
                        const double *vrgb, const float *texels, double *out);

#endif
