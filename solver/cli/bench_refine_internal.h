/* bench_refine_internal.h — `twsolve bench-refine`: error against run time of the inverse
 * problem (bench_refine_cmd.c runs it; bench_refine_report.c writes the CSV, the Markdown
 * table, the SVG plot and the seed's Figure 1).
 *
 * What one row measures (invariants of the sweep, kept by bench_refine_cmd.c):
 *   1. Observations are synthetic without the inverse crime: the reference path (reference
 *      visibility, BRDF evaluated directly, no wavelets, no tensor) of the true map at the
 *      scene's reference level, on the vertices each solve view sees, plus seeded Gaussian
 *      noise of σ = R × that view's mean radiance — exactly what `twsolve render --path
 *      reference --view K --noise R:SEED` writes (same visibility test, same noise stream,
 *      seed = --seed + K).
 *   2. Held-out errors are on views the solve did not use: the reference path under the
 *      recovered light against the clean reference path under the true map, relative RMS
 *      over the vertices those views see.
 *   3. The recovered light is read as the function its coefficients hold (each family's
 *      finest scaling functions centred on their texels, as the tensor places them),
 *      averaged over the reference level's texels (tw_synth_light): for Haar its texel
 *      values at L repeated, for a smooth family the smooth function.  The true map's
 *      "truth@L" row reads the map's texel values at L, constant over each finer texel.
 *   4. Every method of one configuration solves the same observations (same rows, same
 *      noise). */
#ifndef TW_SOLVER_CLI_BENCH_REFINE_INTERNAL_H
#define TW_SOLVER_CLI_BENCH_REFINE_INTERNAL_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "triwave/common.h"

/* One refinement of one configuration. */
typedef struct brf_row {
    char mesh[96];            /* mesh the scene was baked from (base name) */
    char light[96];           /* true map (base name) */
    char label[160];          /* "family_v/family_l/family_rho" (+ " (closed form)") */
    char method[16];          /* data, rank, magnitude, full, tikhonov, gradient */
    unsigned level;           /* L of the light */
    size_t unknowns;          /* faces·N² light coefficients possible */
    size_t observations;      /* rows of the solve */
    size_t held_rows;         /* held-out observations */
    double noise;             /* relative noise R */
    double heldout;           /* held-out error of the recovered light */
    double heldout_truth_l;   /* held-out error of the true map read at level L (no floor) */
    double light_err_l;       /* light error vs the truth at level L (band-limited) */
    double light_err_ref;     /* light error vs the truth at the reference level */
    double light_err_coarse;  /* both maps averaged down to level 2 (solver/refine/metrics.c) */
    double transfer[3];       /* probe spheres lambert, ggx 0.3, ggx 0.1 (solver/refine/metrics.c) */
    size_t mem_bytes;         /* peak bytes the solver held for M and its factors */
    size_t kept;              /* coefficients kept */
    size_t rank;              /* rank of the final M */
    double cond;              /* its condition estimate */
    double tol;               /* rank tolerance used (rank/magnitude) */
    double lambda;            /* Tikhonov λ used */
    double seconds;           /* wall time of the refinement (gradient: without probes) */
    double t_columns, t_rank, t_solve; /* where the time went */
    uint64_t bytes_decoded;   /* tensor bytes decoded by this refinement */
    size_t negative_texels;   /* texels of the recovered light below 0 */
    double negative_energy;   /* their share of Σ|L|Ω */
    size_t steps;             /* refinement steps (gradient: Adam steps run) */
    double grad_target;       /* gradient: the rank method's held-out error it aims at */
    int grad_reached;         /* gradient: 1 when it reached grad_target, 0 not, −1 n/a */
    char tol_reason[160];     /* how τ or λ was chosen (shortened) */
} brf_row;

/* Writes the rows as CSV to path (atomic); 0 or −1 with err set. */
int brf_write_csv(const char *path, const brf_row *rows, size_t n, tw_error *err);

/* Prints the Markdown report to fp: per mesh, light and noise level, one line per family
 * and method (held-out error, light errors, kept, rank, condition, time split), then the
 * plain verdicts per scene (does refinement beat full least squares, does high order
 * beat Haar, in held-out error and in time). */
void brf_print_table(FILE *fp, const brf_row *rows, size_t n);

/* Writes the Markdown report to path (atomic). */
int brf_write_table(const char *path, const brf_row *rows, size_t n, tw_error *err);

/* Writes the SVG plot to path (atomic): one panel per mesh and noise level, held-out error
 * against refinement time (log-log), one colour per method, one marker per family. */
int brf_write_svg(const char *path, const brf_row *rows, size_t n, tw_error *err);

/* One row of Figure 1: the light after each refinement step, as lat-long thumbnails. */
typedef struct brf_strip {
    size_t count;             /* thumbnails */
    float **rgb;              /* count images of tw × th RGB (owned) */
} brf_strip;

/* Writes Figure 1 to path (PNG, atomic by rename): row 0 the truth at level L and at the
 * reference level, then one row per strip, thumbnails tw × th with 4-pixel gaps, all at
 * one exposure (stops).  0 or −1 with err set. */
int brf_write_figure(const char *path, const float *truth_l, const float *truth_ref,
                     const brf_strip *strips, size_t nstrips, int tw, int th, double exposure,
                     tw_error *err);

#endif
