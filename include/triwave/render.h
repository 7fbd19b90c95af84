/* triwave/render.h — relighting a baked scene from C: the public forward-rendering API of
 * libtriwave-solver (pkg-config triwave-solver).
 *
 * EXPERIMENTAL TIER: the names, structs and behaviour below may still change between 0.x
 * releases.  The `size` fields let a struct grow without breaking callers built against
 * the shorter one; nothing else is promised yet.
 *
 * What it computes: per-vertex outgoing radiance B = Σ V_i L_j ρ̃_k C_ijk of a scene baked by
 * `twgen scene` under an environment light, exactly as `twsolve render` does (the same code:
 * the CLI is a thin layer over this API, so the same numbers come out), by one of three paths:
 *   - TW_RENDERER_PATH_TENSOR: the light contracted with a triple-product tensor file
 *     (`twgen tensor`) whose families fit the scene;
 *   - TW_RENDERER_PATH_HAAR: Ng et al.'s closed form, no tensor (the scene must be baked in
 *     haar for V and ρ̃);
 *   - TW_RENDERER_PATH_REFERENCE: texel quadrature at the scene's reference level with the
 *     BRDF evaluated directly (no wavelets): the ground truth to measure the error against.
 *
 * Typical use:
 *     tw_renderer *r;
 *     tw_renderer_options o = {.size = sizeof o};              (zeroed = every default)
 *     tw_renderer_open("scene.tws", NULL, &o, &r, &err);        (NULL tensor: Haar)
 *     tw_renderer_set_light_file(r, "probe.exr", &err);
 *     double *rgb = malloc(3 * n_vertices * sizeof *rgb);
 *     tw_renderer_vertices(r, NULL, rgb, 3 * n_vertices, NULL, &err);
 *     tw_renderer_destroy(r);
 *
 * Ownership and lifetimes:
 *   - tw_renderer_open returns a handle that owns the scene and tensor files it opened
 *     (memory-mapped, read only) and every light it is given: a setter copies what it reads
 *     (the caller's arrays and paths are not used after the call returns).
 *   - Output buffers (per-vertex radiance, images, stats) belong to the caller; the library
 *     writes them only during the call that receives them.
 *   - No libtriwave handle (tw_scene, tw_tensor, tw_light, ...) crosses this API: the solver
 *     library carries its own private copy of the format code, so it takes file paths and
 *     plain arrays and hands back plain numbers.  Types from triwave/common.h (tw_result,
 *     tw_error, tw_progress_fn) and triwave/sphere.h's tw_domain_kind are shared.
 *   - A handle is not thread-safe: one thread at a time may call into it (each call may use
 *     `threads` OpenMP threads inside).  Different handles are independent.
 *
 * Errors: every fallible call returns TW_OK or a tw_result and, when err is not NULL, a
 * message naming the argument, file or field that was wrong and its value.  Bad arguments
 * (NULL pointers, sizes that do not fit, out-of-range options) are TW_ERR_INVALID_ARGUMENT;
 * a view or vertex range the scene does not have is TW_ERR_RANGE; a call that needs a light
 * before one is set is TW_ERR_INVALID_ARGUMENT.  On failure the handle is unchanged (a light
 * setter that fails keeps the previous light) and output buffers hold unspecified values. */
#ifndef TRIWAVE_RENDER_H
#define TRIWAVE_RENDER_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"
#include "triwave/sphere.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct tw_renderer tw_renderer; /* an open scene (+ tensor) and its light (opaque) */

/* Render paths (stable values). */
enum {
    TW_RENDERER_PATH_DEFAULT = 0,  /* tensor when the renderer was opened with one, else haar */
    TW_RENDERER_PATH_TENSOR = 1,   /* light contracted with the tensor file */
    TW_RENDERER_PATH_HAAR = 2,     /* Haar closed form (scene baked in haar) */
    TW_RENDERER_PATH_REFERENCE = 3 /* texel quadrature at the reference level */
};

/* Axes of a lat-long light (docs/CONVENTIONS.md, "Lat-long conventions of other
 * renderers"); stable values. */
enum {
    TW_RENDERER_LATLONG_OPENEXR = 0, /* triwave's own: OpenEXR ENVMAP_LATLONG axes */
    TW_RENDERER_LATLONG_MITSUBA = 1, /* Mitsuba 3 envmap emitter */
    TW_RENDERER_LATLONG_BLENDER = 2, /* Blender equirectangular environment texture */
    TW_RENDERER_LATLONG_PBRT = 3     /* pbrt-v3 infinite light */
};

/* Options of a renderer.  Set `size` to sizeof(tw_renderer_options); every other field
 * zero means its default (so `{.size = sizeof o}` is the defaults); a caller compiled
 * against an older, shorter struct gets the defaults for the fields it lacks.  The
 * twsolve render flag each one mirrors is given in brackets. */
typedef struct tw_renderer_options {
    size_t size;              /* sizeof(tw_renderer_options) */
    unsigned threads;         /* OpenMP threads, 0 = all cores (default), at most 4096
                                 [--threads]; results do not depend on it */
    uint64_t budget_l;        /* keep the budget_l light coefficients of largest RGB norm,
                                 0 = all (default), at most 2^30 [--budget-l] */
    int budget_per_face;      /* nonzero: budget_l per face instead of over the domain
                                 (default 0) [--budget-per-face] */
    uint64_t budget_v;        /* keep the budget_v largest V coefficients per vertex, 0 = all
                                 stored (default), at most 2^30 [--budget-v] */
    uint64_t budget_rho;      /* the same for ρ̃ (default 0) [--budget-rho] */
    int budget_tree;          /* nonzero: budget_v/budget_rho keep a rooted tree (each kept
                                 coefficient with its ancestors; default 0) [--budget-tree] */
    double eps;               /* tensor path: ignore entries with |C| <= eps, >= 0 and finite
                                 (default 0: all the file holds) [--eps] */
    uint64_t mem_bytes;       /* tensor path: memory cap of the light contraction, at least
                                 1 MiB (default 0 = 1 GiB) [--mem-mb] */
    unsigned ref_sub;         /* reference path: sub × sub sample points per texel, 1..8
                                 (default 0 = 1) [--ref-sub] */
    int clamp_negative;       /* light setters: clamp negative light values to 0 instead of
                                 refusing them (default 0) [--clamp-negative] */
    int latlong_convention;   /* light setters: axes of a lat-long file or array,
                                 TW_RENDERER_LATLONG_* (default openexr) [--latlong-convention] */
    tw_progress_fn progress;  /* optional (NULL default): called from the calling thread with
                                 the vertices done and the vertex count; nonzero return stops
                                 a render with TW_STOPPED (the reference path stops after the
                                 current chunk of vertices; the wavelet paths report once,
                                 when done) */
    void *progress_user;      /* passed to progress */
} tw_renderer_options;

/* What a renderer's scene holds.  Set `size` to sizeof(tw_renderer_info). */
typedef struct tw_renderer_info {
    size_t size;              /* sizeof(tw_renderer_info) */
    uint64_t vertices;        /* vertices (the per-vertex buffers hold 3 × this many) */
    uint64_t triangles;       /* triangles of the mesh */
    uint32_t views;           /* views (cameras) baked, >= 1 */
    tw_domain_kind domain;    /* sphere domain of the bake */
    unsigned level;           /* its level L (faces of 2^L × 2^L texels) */
    unsigned reference_level; /* level of the reference visibility, 0 = none (no reference
                                 path) */
    char family_v[256];       /* V family ("haar", "coif2", ...) */
    char family_rho[256];     /* ρ̃ family */
    char family_light[256];   /* family the light is projected into: the tensor's middle
                                 family, or "haar" without a tensor */
    int has_tensor;           /* 1 when opened with a tensor */
} tw_renderer_info;

/* One render: which path, which view, which vertices.  NULL means all defaults.  Set
 * `size` to sizeof(tw_renderer_request); zeroed fields are the defaults. */
typedef struct tw_renderer_request {
    size_t size;              /* sizeof(tw_renderer_request) */
    int path;                 /* TW_RENDERER_PATH_* (default: DEFAULT) */
    uint32_t view;            /* view whose ρ̃ rows (and eye, reference path) shade the
                                 vertices, 0..views-1 (default 0) [--view] */
    uint64_t first_vertex;    /* render vertices [first_vertex, end_vertex) only: the others */
    uint64_t end_vertex;      /*   get 0; end_vertex 0 = all vertices (default) [--vertex-range];
                                   the reference path renders every vertex */
} tw_renderer_request;

/* A pinhole camera (the scene's views are such cameras). */
typedef struct tw_renderer_camera {
    double eye[3];            /* position */
    double target[3];         /* look-at point (!= eye) */
    double up[3];             /* approximate up vector */
    double fov_deg;           /* vertical field of view in degrees, 0 < fov < 180 */
} tw_renderer_camera;

/* What one render measured.  Set `size` to sizeof(tw_renderer_stats); only the fields
 * that fit in `size` are written. */
typedef struct tw_renderer_stats {
    size_t size;                     /* sizeof(tw_renderer_stats) */
    int path;                        /* the path taken (TENSOR, HAAR or REFERENCE) */
    double setup_seconds;            /* light projection + Haar table or tensor contraction */
    double eval_seconds;             /* the per-vertex loop, wall time */
    double total_seconds;            /* the whole call */
    uint64_t vertices_evaluated;     /* vertices rendered */
    uint64_t light_kept;             /* light coefficients kept after budget_l (wavelet paths) */
    uint64_t nnz_v, nnz_rho;         /* V and ρ̃ coefficients evaluated (wavelet paths) */
    uint64_t tensor_entries_visited; /* tensor path: entries the contraction visited */
    uint64_t tensor_entries_used;    /*   of which contributed */
    uint64_t negative_outputs;       /* output values (vertex × channel) below 0 */
    double min_output;               /* the smallest output value (0 when none is negative) */
} tw_renderer_stats;

/* Opens the baked scene at scene_path and, when tensor_path is not NULL, the tensor file
 * there, checked against the scene (same level, V family in slot 0 and ρ̃ family in slot 2,
 * a mixed-family tensor recorded at the centroid placement) with the messages twsolve
 * render gives.  tensor_path NULL selects the Haar closed form and is refused
 * (TW_ERR_INVALID_ARGUMENT naming the tensor the scene needs) for a scene not baked in
 * haar.  opt may be NULL (defaults); its fields are validated as documented above.  On
 * success *out owns a new handle (tw_renderer_destroy); on error *out is NULL.  No light is
 * set yet. */
TW_API tw_result tw_renderer_open(const char *scene_path, const char *tensor_path,
                                  const tw_renderer_options *opt, tw_renderer **out,
                                  tw_error *err);

/* Frees r and closes its files; NULL is ignored. */
TW_API void tw_renderer_destroy(tw_renderer *r);

/* Replaces r's options by *opt (validated as in tw_renderer_open; the light already set is
 * kept as it was read: clamp_negative and latlong_convention apply to the next setter). */
TW_API tw_result tw_renderer_set_options(tw_renderer *r, const tw_renderer_options *opt,
                                         tw_error *err);

/* Fills *info (whose `size` the caller set) with what r's scene holds.
 * TW_ERR_INVALID_ARGUMENT for NULL arguments or a size smaller than the first version. */
TW_API tw_result tw_renderer_get_info(const tw_renderer *r, tw_renderer_info *info);

/* Reads the environment map at path (EXR, HDR or PFM; lat-long 2:1 or a 1:6 cube strip, as
 * twsolve render --light) with r's clamp_negative and latlong_convention options and keeps
 * it as r's light.  Refuses NaN/Inf pixels and (without clamp_negative) negative ones,
 * naming the pixel; TW_ERR_IO / TW_ERR_CORRUPT / TW_ERR_UNSUPPORTED from the reader. */
TW_API tw_result tw_renderer_set_light_file(tw_renderer *r, const char *path, tw_error *err);

/* Keeps a lat-long map given in memory as r's light: rgb holds width × height RGB pixels,
 * row-major, rgb[3·(y·width + x) + c], width = 2·height, in the axes of r's
 * latlong_convention — for openexr (the default): row 0 at the top (+Y), the left edge at
 * longitude +π and the right edge at −π, the centre column looking down +Z, pixel (x, y)
 * the patch of polar angle [π y/height, π (y+1)/height) (docs/CONVENTIONS.md, "Lat-long
 * maps") — the pixels of a lat-long file as tw_renderer_set_light_file reads them.  The
 * values are copied and validated as the file reader does (finite; negative only with
 * clamp_negative, then 0). */
TW_API tw_result tw_renderer_set_light_latlong(tw_renderer *r, const float *rgb,
                                               unsigned width, unsigned height, tw_error *err);

/* Keeps a light given as wavelet coefficients (the content of a .twl light file, e.g.
 * from twsolve refine --coeffs, as arrays): n coefficients of family `family` (a name
 * such as "haar" or "coif2") at level `level` on domain `domain` (which must be the
 * scene's), at the domain-wide indices index[k] = face·4^level + b (b in the PyWavelets 2D
 * layout), strictly ascending, with RGB values rgb[3·k + c].  level must not exceed the
 * scene's level.  The light is read as the function it holds (texel averages at the level
 * each path needs), so any family renders on any path; values are copied. */
TW_API tw_result tw_renderer_set_light_coeffs(tw_renderer *r, tw_domain_kind domain,
                                              unsigned level, const char *family, size_t n,
                                              const uint32_t *index, const double *rgb,
                                              tw_error *err);

/* Renders per-vertex radiance of request `req` (NULL = defaults) under r's light into
 * rgb[3·vertex + channel], linear RGB doubles; rgb_count must be at least 3 × the vertex
 * count.  Vertices outside the request's range are set to 0.  Values are as computed (a
 * truncated high-order wavelet may ring below 0; stats count them).  stats (may be NULL,
 * else its size set) receives the measurements.  Errors: no light set, a view or range the
 * scene lacks (TW_ERR_RANGE), the haar path on a scene not baked in haar, the tensor path
 * without a tensor, the reference path on a scene without reference visibility
 * (TW_ERR_NOT_FOUND), TW_STOPPED when the progress callback asked to stop. */
TW_API tw_result tw_renderer_vertices(tw_renderer *r, const tw_renderer_request *req,
                                      double *rgb, size_t rgb_count, tw_renderer_stats *stats,
                                      tw_error *err);

/* Draws per-vertex radiance rgb (3 doubles per vertex, e.g. from tw_renderer_vertices) as
 * seen by camera `cam` (NULL: the camera of view `view`) into rgba[4·(y·width + x) + c],
 * row 0 at the top, with twsolve render's rasterizer (perspective-correct Gouraud, z-buffer,
 * pixel centres): RGB is the interpolated radiance as floats, A is 1 where the mesh covers
 * the pixel and 0 elsewhere (RGB 0 there).  rgba_count must be at least 4·width·height;
 * width and height 1..16384.  TW_ERR_INVALID_ARGUMENT for a degenerate camera. */
TW_API tw_result tw_renderer_draw(tw_renderer *r, uint32_t view, const tw_renderer_camera *cam,
                                  const double *rgb, size_t rgb_count, unsigned width,
                                  unsigned height, float *rgba, size_t rgba_count,
                                  tw_error *err);

/* tw_renderer_vertices then tw_renderer_draw of the request's view (cam NULL) or of cam:
 * an image of the relit scene.  The shading always uses the request view's baked ρ̃ rows;
 * cam only places the image. */
TW_API tw_result tw_renderer_image(tw_renderer *r, const tw_renderer_request *req,
                                   const tw_renderer_camera *cam, unsigned width,
                                   unsigned height, float *rgba, size_t rgba_count,
                                   tw_renderer_stats *stats, tw_error *err);

/* Writes the camera of view `view` of r's scene to *cam; TW_ERR_RANGE for a view the scene
 * does not have. */
TW_API tw_result tw_renderer_view_camera(const tw_renderer *r, uint32_t view,
                                         tw_renderer_camera *cam, tw_error *err);

#ifdef __cplusplus
}
#endif
#endif
