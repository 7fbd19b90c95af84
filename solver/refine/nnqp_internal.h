/* nnqp_internal.h — least squares with the light non-negative wherever it is read: one
 * solver (nnqp.c) for every reading operator, the operator passed in as a tw_nnqp_reader. */
#ifndef TW_SOLVER_REFINE_NNQP_INTERNAL_H
#define TW_SOLVER_REFINE_NNQP_INTERNAL_H

#include <stddef.h>

#include "triwave/common.h"

/* A linear reading R of one channel's n coefficients: rows readings (texel values), each a
 * linear form a_jᵀx.  Readings can be grouped (e.g. the fine texels under one coarse texel):
 * a round of the solver adds at most one reading per group, the most violated, since the
 * neighbours of a violated reading are nearly the same constraint. */
typedef struct tw_nnqp_reader {
    size_t rows;   /* readings per channel */
    size_t groups; /* groups of readings; 0 = each reading its own group */
    size_t hold;   /* working-set size above which inactive readings are dropped; 0 = 3n + 64 */
    void *ctx;     /* passed to the callbacks (borrowed) */
    /* out[j] = (R x)_j for j < rows, x one channel's n coefficients */
    void (*apply)(void *ctx, const double *x, double *out);
    /* a[0..n) = Rᵀe_j, the weights of reading j on the coefficients */
    void (*row)(void *ctx, size_t j, double *a);
    /* the group (< groups) of reading j; unused when groups is 0 */
    size_t (*group)(void *ctx, size_t j);
} tw_nnqp_reader;

/* What a solve did, summed over the three channels. */
typedef struct tw_nnqp_stats {
    unsigned rounds;   /* outer rounds (readings checked, violated ones added) */
    unsigned pivots;   /* exchanges of the dual block-pivoting solves */
    size_t working;    /* the largest working set (readings held) of a channel */
    size_t active;     /* readings with a positive multiplier at the end */
    double violation;  /* max_j −(R x)_j at the end, before any caller shift, relative to
                        * max(scale, 1e-3 × the unconstrained light's): ≤ tol */
    double tol;        /* the feasibility tolerance used, relative to scale */
    double scale;      /* max_j |(R x)_j| of the result, the largest channel */
    int ridge;         /* 1 when H was not positive definite and got a ridge */
    double *lambda;    /* caller's 3·rows array or NULL: the multipliers λ[3·j + c] */
} tw_nnqp_stats;

/* The relative feasibility tolerance of a reading (nnqp.c's header explains it). */
#define TW_NNQP_TOL 1e-9

/* Minimizes ½xᵀHx − gᵀx per channel c (x[3·a + c], g[3·a + c], H n × n symmetric positive
 * definite, column-major, shared by the channels) subject to (R x_c)_j ≥ −tol for every reading
 * j of rd, tol = TW_NNQP_TOL × max(the largest |reading| of x_c, 1e-3 × that of the
 * unconstrained x_c).  Exact: a dual active-set method (nnqp.c) that stops when every reading
 * is feasible to the tolerance and every multiplier is ≥ 0, i.e. on the KKT conditions.  H not
 * positive definite (Cholesky fails) gets a ridge of 1e-12 (then 1e-9, 1e-6) of its mean
 * diagonal (st->ridge).
 * x is written (no start is read).  st may be NULL; when given its fields are filled and
 * st->lambda, when not NULL, receives the multipliers.  TW_ERR_OUT_OF_MEMORY,
 * TW_ERR_NUMERICAL when the rounds do not converge or H stays indefinite with a ridge of 1e-6
 * (st still filled), TW_ERR_INVALID_ARGUMENT for a negative or non-finite diagonal entry of H
 * or a diagonal of zeros. */
tw_result tw_nnqp_solve(size_t n, const double *H, const double *g, const tw_nnqp_reader *rd,
                        double *x, tw_nnqp_stats *st, tw_error *err);

#endif
