/* refine_cmd_internal.h — the pieces of `twsolve refine` (solver/cli/refine_*.c): its parsed
 * flags, the inputs it validates before computing anything, the outputs it stages and
 * commits together, and the reports.
 *
 * Invariants of a run (kept by refine_cmd.c, which calls the pieces in this order):
 *   1. Every input (scene, tensor, each observation of every frame, truth map) is read and
 *      checked before the first refinement step.
 *   2. Outputs are written to staging names next to their final names; only when every one
 *      of them is written are they renamed into place, all or none, by one tw_atomic_set
 *      (format/common/atomic_internal.h; a SIGINT at any stage removes them too).  On any
 *      error the staged files are removed, so no output file of the run appears.
 *   3. All frames share one observation set (same (vertex, view) rows); frame f only
 *      replaces the right-hand sides, so the column builder's work is reused. */
#ifndef TW_SOLVER_CLI_REFINE_CMD_INTERNAL_H
#define TW_SOLVER_CLI_REFINE_CMD_INTERNAL_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "cli/cli_internal.h"
#include "cli/shard_internal.h"
#include "solver/render/csr_internal.h"
#include "solver/observe/obs_internal.h"
#include "solver/observe/pixels_internal.h"
#include "solver/refine/coverage_internal.h"
#include "solver/refine/metrics_internal.h"
#include "solver/refine/problem_internal.h"
#include "solver/refine/refine_internal.h"
#include "solver/refine/texels_internal.h"
#include "triwave/common.h"
#include "triwave/family.h"
#include "triwave/scene.h"

#define REFINE_MAX_INPUTS 256   /* entries of --observed / --views / --held-out */

/* ---- flags (refine_args.c) ---------------------------------------------------------- */

/* Parsed flags of twsolve refine (paths borrowed from argv, lists owned). */
typedef struct refine_args {
    const char *scene, *tensor;          /* --scene, --tensor (NULL: Haar closed form) */
    char *observed_buf;                  /* copy of the --observed list (owned) */
    const char *observed[REFINE_MAX_INPUTS]; /* its entries (into observed_buf) */
    size_t n_observed;                   /* entries */
    int vertices;                        /* 1: the list came from --observed-vertices */
    const char *transforms;              /* --transforms FILE (NULL: none) */
    unsigned views[REFINE_MAX_INPUTS];   /* --views (default 0..n−1) */
    size_t n_views;                      /* 0 = not given */
    unsigned held[REFINE_MAX_INPUTS];    /* --held-out views */
    size_t n_held;
    long frames;                         /* --frames F (0: one frame, no patterns) */
    tw_shard shard;                      /* --shard: this part of the frames (count 1: all) */
    long frame_lo, frame_hi;             /* the frames this run refines, [lo, hi) */
    int independent;                     /* --independent-frames: no warm start */
    int latlong;                         /* --latlong-convention of -o and --truth */
    char trace_name[4200];               /* --trace with its %d expanded (--shard) */
    const char *out, *domain_image, *coeffs, *truth, *trace; /* outputs (NULL = none) */
    const char *coverage;                /* --coverage FILE (NULL = none) */
    const char *prior_word;              /* --unobserved-prior WORD (NULL: zero) */
    int unobserved_prior;                /* its TW_PRIOR_* */
    long width;                          /* lat-long width (height width/2) */
    double exposure;                     /* PNG preview exposure, stops */
    long image_w, image_h;               /* observation image size */
    long subpixels;                      /* --subpixels S of the pixel rows (default 1) */
    int background;                      /* --background: rows of the light itself */
    long bg_stride;                      /* --background-stride (default 8) */
    int merge_triangles;                 /* --merge-triangles */
    int vertex_samples;                  /* --vertex-samples: one row per vertex (no mix) */
    tw_refine_method method;             /* --method */
    long max_level;                      /* −1: the deepest the domain allows */
    long max_coeffs;                     /* 0: no cap */
    double rank_tol;                     /* --rank-tol T */
    double rank_tol_sigma;               /* --rank-tol-sigma T (0: the same as τ) */
    tw_tol_rule tol_rule;                /* fixed / auto (discrepancy) / kfold */
    long kfold;                          /* folds */
    double noise_sigma;                  /* absolute σ, < 0 unknown */
    double noise_rel;                    /* σ = noise_rel × mean observed radiance, < 0 off */
    int nonneg;                          /* L >= 0 enforced (default; --nonneg is a no-op) */
    int allow_negative;                  /* --allow-negative: no L >= 0 constraint */
    double lambda;                       /* < 0: auto */
    long budget_v, budget_rho;           /* row budgets, 0 = stored */
    double eps;                          /* tensor |C| threshold */
    int columns;                         /* --columns: TW_COLS_* (0 auto) */
    long mem_mb;                         /* memory cap, MiB */
    long grad_steps;                     /* gradient: Adam steps (0: the solver's default) */
    double grad_lr;                      /* gradient: learning rate (0: default) */
    double grad_target;                  /* gradient: stop at this held-out error (0: off) */
    long threads;                        /* --threads */
    int clamp, json, quiet, verbose;     /* switches */
} refine_args;

/* Parses argv into *a; returns 1 for --help, 0 to run, −1 after printing a usage error
 * (the caller prints the usage and exits 2).  Checks everything that needs no file. */
int refine_parse(int argc, char **argv, refine_args *a);

/* Frees what refine_parse allocated. */
void refine_args_free(refine_args *a);

/* Prints the usage of twsolve refine to fp. */
void refine_usage(FILE *fp);

/* Expands a printf-like pattern with up to `nvals` integer conversions (%d, %Nd, %0Nd; %%
 * is a literal %) into out (size n).  Returns the number of conversions in the pattern
 * (which may be fewer than nvals: extra values are ignored), −1 for any other conversion,
 * more conversions than nvals, or an output that does not fit. */
int refine_pattern(const char *pattern, const long *vals, int nvals, char *out, size_t n);

/* ---- inputs (solver/refine/problem.c, set up by refine_problem.c) ------------------ */

/* What a run reads: the library's inverse problem (solver/refine/problem_internal.h). */
typedef tw_problem refine_inputs;

/* Opens and checks every input named by a (invariant 1 of this header) through
 * tw_problem_open; fills *in (refine_inputs_free).  A request the scene cannot serve sets
 * *usage (the caller exits 2). */
tw_result refine_inputs_open(const refine_args *a, refine_inputs *in, int *usage,
                             tw_error *err);

/* Releases what refine_inputs_open allocated; a zeroed *in is fine. */
void refine_inputs_free(refine_inputs *in);

/* A tw_problem_progress_fn drawing the stderr progress bar; user is a refine_bar. */
typedef struct refine_bar {
    tw_progress bar;                  /* the bar being drawn */
    int quiet;                        /* 1: draw nothing */
} refine_bar;
void refine_bar_progress(void *user, const char *label, uint64_t done, uint64_t total);

/* Prints to stderr how the images' pixels were used (rows, masked, silhouette, ...). */
void refine_pixel_summary(const refine_inputs *in);

/* ---- light metrics: solver/refine/metrics_internal.h ---------------------------- */

/* ---- staged outputs (refine_output.c) ----------------------------------------------- */

/* What one frame writes. */
typedef struct refine_frame_out {
    const char *exr, *png;            /* lat-long light + preview (staging names, or NULL) */
    const char *domain_image;         /* domain image (or NULL) */
    const char *coeffs;               /* coefficient file (or NULL) */
    const char *strip;                /* truth | recovery | error PNG (or NULL) */
    const char *coverage;             /* --coverage image (or NULL) */
} refine_frame_out;

/* Per-frame facts the coefficient file records. */
typedef struct refine_coeff_meta {
    const char *scene;                /* scene path */
    const char *method;               /* method name */
    long frame;                       /* frame number (−1: no frames) */
} refine_coeff_meta;

/* Writes the outputs of one frame's result r (light texels at the domain's level in
 * `texels`) to the staging names in *fo. */
tw_result refine_write_frame(const refine_args *a, const refine_inputs *in,
                             const tw_refine_result *r, const float *texels,
                             const refine_frame_out *fo, const refine_coeff_meta *meta,
                             tw_error *err);

/* Writes the coefficient list of r as a triwave container of kind TW_FILE_LIGHT at path. */
tw_result refine_write_coeffs(const char *path, const tw_refine_result *r,
                              const tw_family *fam, const refine_coeff_meta *meta,
                              tw_error *err);

/* Returns the --method word of m. */
const char *refine_method_name(tw_refine_method m);

/* Returns the name of tolerance rule t ("fixed", "discrepancy", "kfold"). */
const char *refine_tol_rule_name(tw_tol_rule t);

/* ---- reports (refine_report.c) ------------------------------------------------------ */

/* What one frame measured besides its tw_refine_result. */
typedef struct refine_frame_report {
    long frame;                       /* frame number (−1: no frames) */
    const tw_refine_result *res;      /* its result */
    tw_colsrc_stats cols;             /* column builder counters after the frame */
    double seconds;                   /* wall time of the frame's refinement */
    double held_rms[REFINE_MAX_INPUTS]; /* per held-out view, vs the held-out input */
    double held_truth_rms[REFINE_MAX_INPUTS]; /* per held-out view, vs a clean reference
                                         render under --truth (−1: no truth) */
    double held_seconds;              /* time of the held-out re-renders */
    double light_err_level;           /* vs truth at the light's level (−1: no truth) */
    double light_err_fine;            /* vs truth at the image level (−1: no truth) */
    double light_err_coarse;          /* both low-passed to TW_REFINE_COARSE_LEVEL (−1: none) */
    double transfer[TW_REFINE_PROBES];   /* probe spheres' relative RMS (−1: no truth) */
    int near_black;                   /* 1: light_err_level ≥ TW_REFINE_NEAR_BLACK */
    tw_coverage cov;                  /* which directions the views saw (refine_coverage.c;
                                         owned, freed with the run) */
    double transfer_observed[TW_REFINE_PROBES]; /* the probes with the unobserved directions
                                         zeroed in both lights (−1: no truth) */
    double cov_seconds;               /* time of the coverage (its columns included) */
} refine_frame_report;

/* Writes the trace CSV (header + one row per step of every frame) to fp. */
void refine_trace_csv(FILE *fp, const refine_frame_report *fr, size_t frames);

/* Prints the --json document of the run to stdout. */
void refine_json(const refine_args *a, const refine_inputs *in, const refine_frame_report *fr,
                 size_t frames, double total_seconds, size_t peak_rss);

/* ---- directions no view sees (refine_coverage.c) ------------------------------------ */

#define REFINE_UNOBSERVED_WARN 0.1    /* light_unobserved_fraction at which stderr warns */

/* Computes rep->cov for result r from the columns of cs (tw_coverage_compute at
 * tw_coverage_level of the run's max_level), warns on stderr (whatever -q or --json) when the unobserved fraction
 * is at least REFINE_UNOBSERVED_WARN, and writes the coverage image to `path` (a staging
 * name; NULL: none) as a->width lat-long, EXR or, when a->coverage ends in .png, PNG. */
tw_result refine_coverage_frame(const refine_args *a, tw_colsrc *cs, const tw_refine_result *r,
                                unsigned max_level, const char *path, refine_frame_report *rep,
                                tw_error *err);

/* Sets *mode from the --unobserved-prior word ("zero", "mean", "none"); prints the usage
 * error naming prog and returns −1 for any other word, 0 otherwise. */
int refine_parse_prior(const char *prog, const char *word, int *mode);


#endif
