/* problem_internal.h — the inverse problem as `twsolve refine` and the public refiner API
 * (triwave/refine.h) set it up, so both check the same inputs and solve the same system
 * (problem.c): the scene and its views, the tensor (or the Haar closed form), the V and
 * per-view ρ̃ rows cut to their budgets, the observations of every frame (solve views and
 * held-out views apart), repeats dropped (setup.c), the noise level, the truth map; and the
 * held-out error of a recovered light (heldout.c).
 *
 * Invariants of an open problem (kept by tw_problem_open):
 *   1. Every input (scene, tensor, each observation of every frame, truth map) is read and
 *      checked before it returns: nothing later refuses an input.
 *   2. All frames share one observation set (same (vertex, view) rows); frame f only
 *      differs in the right-hand sides obs[f].rgb.
 *   3. The observation rows are those of refine: repeats of one measurement dropped
 *      (tw_obs_drop_duplicates, tw_obs_mix_drop_repeats). */
#ifndef TW_SOLVER_REFINE_PROBLEM_INTERNAL_H
#define TW_SOLVER_REFINE_PROBLEM_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/observe/obs_internal.h"
#include "solver/observe/pixels_internal.h"
#include "solver/refine/refine_internal.h"
#include "solver/render/csr_internal.h"
#include "triwave/common.h"
#include "triwave/family.h"
#include "triwave/scene.h"

/* What one observation is read from. */
typedef enum tw_input_kind {
    TW_INPUT_FILE = 0,     /* `path`: an image (EXR, HDR, PFM) or, with opts.vertices, a PLY */
    TW_INPUT_VERTICES = 1, /* `data`: vertex_count × 3 RGB floats, `mask` NULL or flags */
    TW_INPUT_PIXELS = 2    /* `data`: image_h × image_w × 4 RGBA floats, row 0 at the top */
} tw_input_kind;

/* One observation: the input of one view in one frame (arrays borrowed for the call). */
typedef struct tw_problem_input {
    tw_input_kind kind;
    const char *path;      /* FILE: the file; arrays: the name messages give them */
    const float *data;     /* arrays: the values */
    const uint8_t *mask;   /* VERTICES: NULL (all observed) or vertex_count flags */
} tw_problem_input;

/* Reports progress of a set-up or held-out step: (label, 0, total) starts it, (label, done,
 * total) updates it, (NULL, 0, 0) ends it. */
typedef void (*tw_problem_progress_fn)(void *user, const char *label, uint64_t done,
                                       uint64_t total);

/* What to set up (every pointer borrowed for tw_problem_open only). */
typedef struct tw_problem_opts {
    const char *scene;                 /* scene path */
    const char *tensor;                /* tensor path, NULL: the Haar closed form */
    const unsigned *views;             /* n_views scene views observed (solve and held out) */
    size_t n_views;
    const unsigned *held;              /* n_held of them held out of the solve */
    size_t n_held;
    size_t frames;                     /* frames (0 is read as 1) */
    const tw_problem_input *inputs;    /* frames × n_views: frame f view views[i] at
                                          f·n_views + i */
    int vertices;                      /* observations are per-vertex (PLYs, vertex arrays) */
    int vertex_samples;                /* images read per vertex (no pixel model) */
    unsigned image_w, image_h;         /* size every observation image must have */
    int clamp;                         /* clamp negative values to 0 instead of refusing */
    unsigned subpixels;                /* samples per pixel side of the pixel model (1..16) */
    int background;                    /* pixel rows of the light itself */
    unsigned bg_stride;                /* background rows every bg_stride pixels */
    int merge_triangles;               /* merge the pixel rows of a triangle (merge.c) */
    long max_level;                    /* −1, or the deepest light level (checked) */
    long budget_v, budget_rho;         /* row budgets, 0 = stored */
    double noise_sigma;                /* absolute σ, < 0 unknown */
    double noise_rel;                  /* σ = noise_rel × mean observed radiance, < 0 off */
    tw_refine_method method;           /* tikhonov keeps GCV over the pixels' own σ */
    const char *const *truth;          /* NULL, or per frame the true light's file */
    int latlong;                       /* lat-long convention of the truth files */
    /* optional: more checks on the open scene, before any observation is read (usage errors) */
    tw_result (*check_scene)(void *user, const tw_scene *scene, tw_error *err);
    void *check_user;
    tw_problem_progress_fn progress;   /* optional progress of reading the observations */
    void *progress_user;
} tw_problem_opts;

/* An open inverse problem, all owned (tw_problem_free releases). */
typedef struct tw_problem {
    tw_scene *scene;                     /* the baked scene */
    tw_scene_info info;                  /* its info */
    uint32_t view_count;                 /* views the scene holds */
    struct tw_tensor *tensor;            /* the tensor, or NULL for the Haar closed form */
    const tw_family *light_family;       /* family of the light coefficients (borrowed from
                                            the tensor, or haar_family) */
    tw_family *haar_family;              /* the Haar family of the closed form (owned) */
    tw_csr v;                            /* V rows cut to the V budget */
    tw_csr *rho;                         /* view_count ρ̃ rows (empty for unused views) */
    const tw_csr **rho_ptr;              /* view_count pointers into rho */
    size_t frames;                       /* frames (≥ 1) */
    tw_obs *obs;                         /* frames: the solve's observations per frame */
    size_t n_held;                       /* held-out views */
    tw_obs *held;                        /* frames × n_held: held-out observations, frame
                                            f held view h at f·n_held + h */
    tw_obs_mix *mix;                     /* frames: the pixel model of obs[f] (images
                                            without vertex_samples), else NULL */
    tw_obs_mix *held_mix;                /* frames × n_held: of held[...], or NULL */
    tw_pixel_stats pixels;               /* pixel counts over every image read */
    size_t masked, clamped;              /* totals over every input read */
    size_t duplicates;                   /* solve observations dropped as repeats of another
                                            (same vertex, same ρ̃ row, same RGB in every
                                            frame): setup.c */
    double sigma;                        /* noise σ handed to the solver (< 0 unknown) */
    const char *sigma_source;            /* where sigma came from: "given" (noise_sigma,
                                            noise_rel), "pixels" (pixel_noise.c) or "fit"
                                            (unknown: the solver estimates it) */
    double sigma_pixels;                 /* the model-free pixel estimate (< 0: none) */
    size_t sigma_pixels_count;           /* residuals it pooled (0: none) */
    float **truth_level;                 /* per frame the truth at the light's level (3·texels),
                                            or NULL without truth */
    float **truth_fine;                  /* per frame the truth at fine_level, or NULL */
    float **truth_ref;                   /* per frame the truth at the scene's reference level
                                            (held-out clean renders), or NULL */
    unsigned fine_level;                 /* level of truth_fine and of the lat-long lookup */
    double seconds;                      /* time spent reading and checking */
    double obs_seconds;                  /* of which reading the observations into rows */
} tw_problem;

/* Opens and checks every input o names (invariant 1); fills *p (tw_problem_free, also after
 * an error).  Errors name the file, view, pixel or value; a request the scene cannot serve
 * (a view it lacks, a tensor that does not fit, no tensor for a non-Haar scene, a max_level
 * beyond the light's, a failed check_scene) sets *usage, which the CLI reports as a usage
 * error. */
tw_result tw_problem_open(const tw_problem_opts *o, tw_problem *p, int *usage, tw_error *err);

/* Opens and checks only the scene and tensor of o (their pairing, o's views, held-out views
 * against the reference visibility, max_level, check_scene), as tw_problem_open does first;
 * fills p's scene, info, view_count, tensor and light family (tw_problem_free).  *usage as
 * tw_problem_open. */
tw_result tw_problem_open_scene(const tw_problem_opts *o, tw_problem *p, int *usage,
                                tw_error *err);

/* Returns the deepest node level refinement offers: max_level when ≥ 0, else L − 1. */
unsigned tw_problem_max_level(const tw_problem *p, long max_level);

/* What a refinement of an open problem asks for (refine's flags, the API's options). */
typedef struct tw_problem_solve {
    tw_refine_method method;           /* TW_REFINE_* */
    long max_level;                    /* −1: L − 1 (tw_problem_max_level) */
    size_t max_coeffs;                 /* 0: no cap */
    double rank_tol, rank_tol_sigma;   /* τ (fixed rule), τ_σ (0: as τ) */
    tw_tol_rule tol_rule;              /* how τ is chosen */
    unsigned kfold;                    /* folds of TW_TOL_KFOLD */
    double lambda;                     /* Tikhonov λ, < 0 chosen */
    int nonneg;                        /* L ≥ 0 */
    int unobserved_prior;              /* TW_PRIOR_* (coverage_internal.h) on the directions
                                          no view sees; tree methods' non-negative solve */
    unsigned grad_steps;               /* gradient: Adam steps (0: default) */
    double grad_lr, grad_target;       /* gradient: rate, stop target (0: defaults) */
    unsigned threads;                  /* OpenMP threads */
    size_t mem_cap;                    /* bytes for M and its factors */
} tw_problem_solve;

/* Returns the solver's options for s on p: s's fields, the deepest level of
 * tw_problem_max_level and p's noise σ (no warm start, no step callback). */
tw_refine_opts tw_problem_refine_opts(const tw_problem *p, const tw_problem_solve *s);

/* Fills *d with the system of frame 0's observations of p (borrowing p, which must outlive
 * the column builder made from it), with tensor threshold eps, memory cap cap_bytes, column
 * path (TW_COLS_*), threads and the message label; the Haar closed form frees p's rows once
 * its cache holds every column (nothing later reads them). */
void tw_problem_system(tw_problem *p, double eps, size_t cap_bytes, int path, unsigned threads,
                       const char *label, tw_system_desc *d);

/* Makes frame f the one the system solves: copies obs[f]'s RGB into obs[0] (same rows,
 * invariant 2); f = 0 is a no-op. */
void tw_problem_use_frame(tw_problem *p, size_t f);

/* Releases what tw_problem_open allocated; a zeroed *p is fine. */
void tw_problem_free(tw_problem *p);

/* Renders the reference path of view `view` of p's scene under the light of r (resampled to
 * the scene's reference level by tw_refine_light_texels), turned into the held-out rows
 * (their vertices, or with hmix their pixels), and returns in *rms the relative RMS error
 * against the held-out observations ho ("vs held-out image").  With truth (texels of the
 * true light at the scene's reference level; may be NULL) also renders the view under it,
 * the same way, and returns in *truth_rms the error against that clean render ("vs clean
 * truth"; −1 without truth).  *seconds gets the render time.  progress may be NULL. */
tw_result tw_problem_heldout_error(const tw_problem *p, const tw_refine_result *r,
                                   unsigned view, const tw_obs *ho, const tw_obs_mix *hmix,
                                   const float *truth, unsigned threads,
                                   tw_problem_progress_fn progress, void *progress_user,
                                   double *rms, double *truth_rms, double *seconds,
                                   tw_error *err);

#endif
