/* methods_internal.h — what the refinement driver (refine.c) shares with the dense solvers
 * and the non-negative solve (solve.c). */
#ifndef TW_SOLVER_REFINE_METHODS_INTERNAL_H
#define TW_SOLVER_REFINE_METHODS_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/refine/refine_internal.h"

/* TW_REFINE_FULL and TW_REFINE_TIKHONOV: every coefficient of the nodes up to
 * opts->max_level (and the φ0 of each face) in one dense system, solved by LAPACKE dgelsd,
 * or by the SVD with the Tikhonov λ of opts (GCV, or the discrepancy principle when σ is
 * known).  Fills res like tw_refine_run (indices ascending).  TW_ERR_OUT_OF_MEMORY names
 * the size of M when it exceeds opts->mem_cap. */
tw_result tw_refine_dense(tw_colsrc *cs, const tw_refine_opts *opts, tw_refine_result *res,
                          tw_error *err);

/* Minimizes ½xᵀHx − gᵀx per channel (x[3·t + c], H n × n symmetric positive definite,
 * column-major, g[3·t + c]) subject to the light being ≥ 0 on every texel of dom, the
 * light having coefficients x on the n domain-wide indices idx in family fam (the other
 * coefficients 0): ADMM on the texel split W x = z ≥ 0 (WᵀW = N²·I, so each iteration is
 * one Cholesky solve with the fixed matrix H + ρN²I and one synthesis/analysis per face),
 * then each face's φ0 raised by its most negative texel so the result is feasible to
 * rounding.  x holds the unconstrained solution on entry (the start) and the result on
 * exit.  Returns the ADMM iterations in *iters (may be NULL). */
tw_result tw_refine_nonneg(const tw_domain *dom, const tw_family *fam, const uint32_t *idx,
                           size_t n, const double *H, const double *g, double *x,
                           unsigned *iters, tw_error *err);

/* Counts the texels of the light (idx, coef over n indices, family fam on dom) below 0 and
 * their share of Σ|L|·Ω: fills *neg and *energy; range (may be NULL) gets the smallest and
 * the largest texel value over the channels, and *nonfinite (may be NULL) the NaN/Inf
 * texel values. */
tw_result tw_refine_negative(const tw_domain *dom, const tw_family *fam, const uint32_t *idx,
                             const double *coef, size_t n, size_t *neg, double *energy,
                             double range[2], size_t *nonfinite, tw_error *err);

/* Sorts res->index ascending, moving res->coef along. */
void tw_refine_sort(tw_refine_result *res);

#endif
