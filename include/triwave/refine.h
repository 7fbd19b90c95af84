/* triwave/refine.h — recover an environment light from observations of a baked scene (the
 * inverse problem of `twsolve refine`), in libtriwave-solver (pkg-config triwave-solver).
 *
 * EXPERIMENTAL tier: names and layouts may still change between minor versions; the option
 * and step structs carry their own size so that fields can be added without breaking
 * binaries that set it.
 *
 * A tw_refiner is one problem: a scene and a tensor (or the Haar closed form), and the
 * observations added to it, each the input of one scene view, either used by the solve or
 * held out of it to measure the result.  tw_refiner_run reads and checks every observation
 * the way `twsolve refine` does (same checks, same repeats dropped, same system, same
 * numbers) and returns a tw_refiner_result: the kept coefficients, the steps, the held-out
 * errors, and the light as texels or a lat-long image.
 *
 *     tw_refiner_options o;
 *     tw_refiner_options_init(&o);
 *     tw_refiner *rf;
 *     tw_refiner_create("scene.tws", NULL, &o, &rf, &err);
 *     tw_refiner_add_image(rf, "v0.exr", 0, 0, &err);     ... one per view
 *     tw_refiner_add_image(rf, "v3.exr", 3, 1, &err);     (held out)
 *     tw_refiner_result *res;
 *     tw_refiner_run(rf, &res, &err);
 *     tw_refiner_result_latlong(res, 256, rgb, &err);
 *     tw_refiner_result_destroy(res);
 *     tw_refiner_destroy(rf);
 *
 * Ownership and lifetimes:
 *   - tw_refiner_create returns a handle that owns the open scene and tensor; the paths are
 *     copied.  tw_refiner_destroy frees it and accepts NULL.
 *   - tw_refiner_add_* copy what they are given (paths and arrays) before they return.
 *   - A tw_refiner_result owns everything it reports and does not borrow the refiner: it may
 *     outlive it.  tw_refiner_result_destroy frees it and accepts NULL.  Pointers returned
 *     by tw_refiner_result_indices and tw_refiner_result_rgb are borrowed from the result:
 *     valid until it is destroyed, never freed by the caller.
 *   - No libtriwave handle (tw_scene, tw_tensor, tw_light) crosses this API: the library
 *     holds its own private copy of the format code, so it takes file paths and arrays.
 *     tw_error and tw_result are those of triwave/common.h; tw_result_string is libtriwave's.
 *   - A refiner is used by one thread at a time; tw_refiner_run uses opts.threads OpenMP
 *     threads itself.  Results are immutable: any number of threads may read one.
 *
 * Errors: every fallible function returns a tw_result (TW_OK = 0) and, when err is not NULL,
 * fills err->message with a sentence naming the file, view, pixel or value that was wrong.
 * A refused call leaves the refiner as it was. */
#ifndef TRIWAVE_REFINE_H
#define TRIWAVE_REFINE_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct tw_refiner tw_refiner;               /* a problem being set up (opaque) */
typedef struct tw_refiner_result tw_refiner_result; /* a recovered light (opaque) */

/* How the light is recovered (twsolve refine --method). */
typedef enum tw_refiner_method {
    TW_REFINER_DATA = 0,      /* default: the wavelet tree, a node kept when its wavelets are
                                 independent and lower the misfit by more than noise would */
    TW_REFINER_RANK = 1,      /* the tree, a coefficient kept while the system keeps full rank */
    TW_REFINER_FULL = 2,      /* least squares on every coefficient down to max_level */
    TW_REFINER_TIKHONOV = 3,  /* full, with a ‖L‖² penalty λ (GCV or discrepancy) */
    TW_REFINER_MAGNITUDE = 4, /* split the leaves with the largest coefficients */
    TW_REFINER_GRADIENT = 5   /* Adam on the light's texels from a uniform start */
} tw_refiner_method;

/* How the rank tolerance τ is chosen (twsolve refine --rank-tol). */
typedef enum tw_refiner_tol_rule {
    TW_REFINER_TOL_AUTO = 0,  /* default: the largest τ of a grid that fits the data to the
                                 noise level (discrepancy) */
    TW_REFINER_TOL_FIXED = 1, /* rank_tol as given */
    TW_REFINER_TOL_KFOLD = 2  /* the τ of a grid with the least k-fold held-out error */
} tw_refiner_tol_rule;

/* What the non-negative solve of the tree methods (data, rank, magnitude) assumes about
 * directions of the light that no observation responds to (twsolve refine
 * --unobserved-prior; docs/SOLVER.md "Directions no view sees"). */
typedef enum tw_refiner_prior {
    TW_REFINER_PRIOR_ZERO = 0, /* default: a Gaussian prior around 0, weight σ²/s² */
    TW_REFINER_PRIOR_MEAN = 1, /* around the observed directions' mean */
    TW_REFINER_PRIOR_NONE = 2  /* none: the solve's own guess stays */
} tw_refiner_prior;

/* What a refinement does.  Set size = sizeof(tw_refiner_options) and the defaults with
 * tw_refiner_options_init, then change fields; the default of each field is that of the
 * twsolve refine flag named beside it. */
typedef struct tw_refiner_options {
    size_t size;                 /* sizeof(tw_refiner_options) */
    tw_refiner_method method;    /* --method; default TW_REFINER_DATA */
    tw_refiner_tol_rule tol_rule; /* --rank-tol auto|kfold|T; default TW_REFINER_TOL_AUTO */
    double rank_tol;             /* --rank-tol T for TW_REFINER_TOL_FIXED; default 0 */
    double rank_tol_sigma;       /* --rank-tol-sigma; default 0 (the same as τ) */
    unsigned kfold;              /* --kfold; default 5 */
    double noise_sigma;          /* --noise-sigma, absolute; default −1 (unknown) */
    double noise_rel;            /* --noise-rel, × mean observed radiance; default −1 (off) */
    double lambda;               /* --lambda (tikhonov); default −1 (chosen) */
    int allow_negative;          /* --allow-negative; default 0: the light is kept ≥ 0 */
    int max_level;               /* --max-level; default −1 (the deepest the domain allows) */
    size_t max_coeffs;           /* --max-coeffs; default 0 (no cap) */
    long budget_v, budget_rho;   /* --budget-v, --budget-rho; default 0 (as stored) */
    double eps;                  /* --eps, tensor |C| threshold; default 0 */
    unsigned image_width;        /* --image-width of every observation image; default 512 */
    unsigned image_height;       /* --image-height; default 512 */
    int clamp_negative;          /* --clamp-negative; default 0 (negative values refused) */
    int vertex_samples;          /* --vertex-samples: images read at the vertices, not as
                                    pixel rows; default 0 */
    unsigned subpixels;          /* --subpixels of the pixel rows, 1..16; default 1 */
    int background;              /* --background: rows of the light itself; default 0 */
    unsigned background_stride;  /* --background-stride; default 8 */
    int merge_triangles;         /* --merge-triangles; default 0 */
    unsigned threads;            /* --threads; default 0 (all cores) */
    size_t mem_mb;               /* --mem-mb; default 1024 */
    tw_refiner_prior unobserved_prior; /* --unobserved-prior; default TW_REFINER_PRIOR_ZERO */
} tw_refiner_options;

/* One refinement step (twsolve refine --trace).  Set size = sizeof(tw_refiner_step). */
typedef struct tw_refiner_step {
    size_t size;                 /* sizeof(tw_refiner_step) */
    unsigned step;               /* 0 = the roots */
    unsigned level;              /* deepest node level offered this step */
    size_t offered;              /* candidate coefficients offered */
    size_t kept;                 /* of which kept */
    size_t columns;              /* columns of the system after the step */
    double cond;                 /* its condition estimate */
    double residual;             /* ‖M L − b‖ / ‖b‖ over RGB after the step */
    double misfit;               /* ‖M L − b‖² / (3·rows·σ²), 0 when σ is unknown */
} tw_refiner_step;

/* Fills *o with the defaults above (o->size is set); NULL is ignored. */
TW_API void tw_refiner_options_init(tw_refiner_options *o);

/* Opens the baked scene at scene_path and the tensor at tensor_path (NULL: the Haar closed
 * form, which needs a haar/haar scene) and checks that they fit each other as twsolve refine
 * does; on success *out owns a new refiner with copies of *opts (NULL: the defaults).
 * Refuses, with the message refine prints: a file that cannot be read or is not a scene or
 * tensor (TW_ERR_IO / TW_ERR_CORRUPT / TW_ERR_INVALID_ARGUMENT), a pairing that cannot be
 * refined (TW_ERR_INVALID_ARGUMENT), options of a wrong size or out of range
 * (TW_ERR_INVALID_ARGUMENT naming the field).  *out is NULL on error. */
TW_API tw_result tw_refiner_create(const char *scene_path, const char *tensor_path,
                                   const tw_refiner_options *opts, tw_refiner **out,
                                   tw_error *err);

/* Frees the refiner; NULL is ignored.  Results it returned stay valid. */
TW_API void tw_refiner_destroy(tw_refiner *rf);

/* Returns the scene's vertex count (the n of tw_refiner_add_vertices), 0 for NULL. */
TW_API size_t tw_refiner_vertex_count(const tw_refiner *rf);

/* Returns the scene's view count (views are 0 .. count − 1), 0 for NULL. */
TW_API unsigned tw_refiner_view_count(const tw_refiner *rf);

/* Adds the image file at path (EXR, HDR or PFM, opts.image_width × image_height; an alpha
 * of 0 masks a pixel out) as the observation of scene view `view`; held_out ≠ 0 keeps it
 * out of the solve and measures the result against it (the held-out error).  The file is
 * read by tw_refiner_run.  Refuses now (TW_ERR_INVALID_ARGUMENT / TW_ERR_RANGE): a view the
 * scene lacks or already observed, per-vertex observations added before (one kind per
 * refiner), a held-out view when the scene has no reference visibility. */
TW_API tw_result tw_refiner_add_image(tw_refiner *rf, const char *path, unsigned view,
                                      int held_out, tw_error *err);

/* Adds the per-vertex PLY at path (`red green blue`, optional `mask`) as the observation of
 * view `view`; otherwise as tw_refiner_add_image (images added before are refused). */
TW_API tw_result tw_refiner_add_ply(tw_refiner *rf, const char *path, unsigned view,
                                    int held_out, tw_error *err);

/* Adds the image frames of the NeRF / Blender transforms.json at path: frame i's file
 * (resolved against the file's folder) as the observation of view i, after checking that
 * its camera is the scene's view i (as twsolve refine --transforms: eye, direction and up
 * to 1e-5, field of view to 1e-4 degrees); the file's w × h, when given, must be
 * opts.image_width × image_height.  Frames listed in held (n_held entries, may be NULL) are
 * held out.  All or nothing: on error nothing is added. */
TW_API tw_result tw_refiner_add_transforms(tw_refiner *rf, const char *path,
                                           const unsigned *held, size_t n_held,
                                           tw_error *err);

/* Adds per-vertex radiance as the observation of view `view`: rgb holds n × 3 floats (vertex
 * v's linear RGB at rgb[3v .. 3v+3)), n = tw_refiner_vertex_count; mask is NULL (every
 * vertex observed) or n bytes, 0 for a vertex not observed.  Both are copied; values are
 * checked by tw_refiner_run (NaN/Inf refused, negative refused unless clamp_negative).
 * Refuses now: a wrong n, a view the scene lacks or already observed, images added before. */
TW_API tw_result tw_refiner_add_vertices(tw_refiner *rf, unsigned view, const float *rgb,
                                         size_t n, const uint8_t *mask, int held_out,
                                         tw_error *err);

/* Adds an image in memory as the observation of view `view`: rgba holds height × width × 4
 * floats (linear RGB and alpha, pixel (x, y) at rgba[4(y·width + x)], row 0 at the top as
 * `twsolve render -o` draws it; alpha 0 masks a pixel out, 1 observes it).  width × height
 * must be opts.image_width × image_height.  Copied; checked by tw_refiner_run as an image
 * file would be.  Otherwise as tw_refiner_add_image. */
TW_API tw_result tw_refiner_add_pixels(tw_refiner *rf, unsigned view, const float *rgba,
                                       unsigned width, unsigned height, int held_out,
                                       tw_error *err);

/* Reads and checks every observation, builds the system, refines and measures the held-out
 * views; on success *out owns a new result.  The refiner can be run again (e.g. after
 * more observations are added).  Refuses: no observation to solve, every observation masked
 * out, per-vertex observations with options that read images (subpixels ≠ 1, background,
 * merge_triangles, vertex_samples), an input file that cannot be read or holds bad values (each naming the file, view,
 * pixel or vertex), a tensor that does not cover the request, TW_ERR_OUT_OF_MEMORY when the
 * system exceeds opts.mem_mb.  *out is NULL on error. */
TW_API tw_result tw_refiner_run(tw_refiner *rf, tw_refiner_result **out, tw_error *err);

/* Frees the result; NULL is ignored. */
TW_API void tw_refiner_result_destroy(tw_refiner_result *res);

/* Returns the number of kept coefficients (0 for NULL). */
TW_API size_t tw_refiner_result_count(const tw_refiner_result *res);

/* Returns the kept coefficients' domain-wide indices face·N² + b, ascending (count entries,
 * borrowed; NULL for NULL). */
TW_API const uint32_t *tw_refiner_result_indices(const tw_refiner_result *res);

/* Returns their RGB coefficients, 3 per index, interleaved (borrowed; NULL for NULL). */
TW_API const double *tw_refiner_result_rgb(const tw_refiner_result *res);

/* Fills the light's domain: *kind 1 for the cube map, 2 for the octahedral square (the
 * values of tw_domain_kind, triwave/sphere.h), *level its level L (N = 2^L texels a side),
 * *faces its faces (6 or 1).  Any pointer may be NULL.  TW_ERR_INVALID_ARGUMENT for NULL. */
TW_API tw_result tw_refiner_result_domain(const tw_refiner_result *res, int *kind,
                                          unsigned *level, unsigned *faces);

/* Returns the number of refinement steps (gradient: iterations); 0 for NULL. */
TW_API size_t tw_refiner_result_step_count(const tw_refiner_result *res);

/* Copies step i into *out (out->size set by the caller; fields beyond it are not written).
 * TW_ERR_RANGE for i ≥ step count, TW_ERR_INVALID_ARGUMENT for a NULL or a bad size. */
TW_API tw_result tw_refiner_result_step(const tw_refiner_result *res, size_t i,
                                        tw_refiner_step *out);

/* What the final system says (any pointer may be NULL): rank, condition estimate, relative
 * residual ‖M L − b‖ / ‖b‖, rank tolerance τ, Tikhonov λ (0 for other methods), the noise σ
 * used (< 0 if none).  TW_ERR_INVALID_ARGUMENT for NULL. */
TW_API tw_result tw_refiner_result_fit(const tw_refiner_result *res, size_t *rank,
                                       double *cond, double *residual, double *tol,
                                       double *lambda, double *sigma);

/* Returns the number of held-out views (those added with held_out ≠ 0, in the order they
 * were added); 0 for NULL. */
TW_API size_t tw_refiner_result_heldout_count(const tw_refiner_result *res);

/* Fills *view and *rms for held-out view i: the relative RMS error of the held-out
 * observation against the reference-path render of that view under the recovered light
 * (twsolve refine's "vs held-out image").  Either pointer may be NULL.  TW_ERR_RANGE for
 * i ≥ the held-out count, TW_ERR_INVALID_ARGUMENT for NULL. */
TW_API tw_result tw_refiner_result_heldout(const tw_refiner_result *res, size_t i,
                                           unsigned *view, double *rms);

/* Writes the light as per-texel RGB on its own domain (level L, the model's reading of the
 * coefficients: what twsolve refine --domain-image shows): rgb gets 3·faces·N²
 * floats, texel t = face·N² + row·N + col.  n is the float count of rgb; TW_ERR_RANGE when
 * it is smaller than needed, TW_ERR_INVALID_ARGUMENT for NULL. */
TW_API tw_result tw_refiner_result_texels(const tw_refiner_result *res, float *rgb, size_t n,
                                          tw_error *err);

/* Writes the light as a width × width/2 lat-long image (OpenEXR ENVMAP_LATLONG axes, row 0
 * at the top, RGB interleaved): the image twsolve refine -o writes at --width width, read
 * through the phase-correct synthesis of the coefficients at up to 3 levels finer than L.
 * width must be even, 2..65536; n is the float count of rgb (≥ 3·width·width/2).
 * TW_ERR_INVALID_ARGUMENT / TW_ERR_RANGE naming what was wrong, TW_ERR_OUT_OF_MEMORY. */
TW_API tw_result tw_refiner_result_latlong(const tw_refiner_result *res, unsigned width,
                                           float *rgb, size_t n, tw_error *err);

/* Writes the light coefficient file (.twl, triwave/light.h) at path, as twsolve refine
 * --coeffs does, byte for byte for the same problem: written to a temporary name and renamed,
 * so no partial file appears.  TW_ERR_IO naming the path. */
TW_API tw_result tw_refiner_result_write_light(const tw_refiner_result *res, const char *path,
                                               tw_error *err);

#ifdef __cplusplus
}
#endif

#endif
