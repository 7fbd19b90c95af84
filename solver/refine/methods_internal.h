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
 * column-major, g[3·t + c]) subject to the light being ≥ 0 where it is read: on every texel
 * of dom, the light having coefficients x on the n domain-wide indices idx in family fam
 * (the other coefficients 0), and for a family longer than Haar also on its texel averages
 * at level L + TW_NONNEG_FINE_LEVELS (at most 10; Haar's finer reading repeats its texel
 * values, so it needs nothing more).  Exact: the active-set solver of nnqp.c to TW_NNQP_TOL
 * of the largest reading, then each face's φ0 raised by its most negative reading, so the
 * result is feasible to rounding.  x is written (its content on entry is not used).
 * Returns the solver's rounds (summed over channels) in *iters (may be NULL).
 * TW_ERR_NUMERICAL when the solver does not converge, TW_ERR_OUT_OF_MEMORY. */
tw_result tw_refine_nonneg(const tw_domain *dom, const tw_family *fam, const uint32_t *idx,
                           size_t n, const double *H, const double *g, double *x,
                           unsigned *iters, tw_error *err);

/* Levels finer than L at which a smooth family's light is kept ≥ 0 as well: the CLI's
 * export level (solver/refine/problem.c, REFINE_FINE_LEVELS). */
#define TW_NONNEG_FINE_LEVELS 3

/* tw_refine_nonneg with the finer level given: the light ≥ 0 on its level-L texel values
 * and, when Lf > L (L < Lf <= 10), on its texel averages at level Lf as tw_synth_face reads
 * them (nonneg_fine.c), so every reading at a level <= Lf is ≥ 0 too; Lf = L reads level L
 * only.  Same arguments, result and errors as tw_refine_nonneg, and TW_ERR_INVALID_ARGUMENT
 * for an index outside dom's faces. */
tw_result tw_refine_nonneg_fine(const tw_domain *dom, const tw_family *fam, const uint32_t *idx,
                                size_t n, const double *H, const double *g, double *x,
                                unsigned Lf, unsigned *iters, tw_error *err);

/* Counts the texels of the light (idx, coef over n indices, family fam on dom) below 0 and
 * their share of Σ|L|·Ω: fills *neg and *energy; range (may be NULL) gets the smallest and
 * the largest texel value over the channels, and *nonfinite (may be NULL) the NaN/Inf
 * texel values. */
tw_result tw_refine_negative(const tw_domain *dom, const tw_family *fam, const uint32_t *idx,
                             const double *coef, size_t n, size_t *neg, double *energy,
                             double range[2], size_t *nonfinite, tw_error *err);

/* Sorts res->index ascending, moving res->coef along; TW_ERR_OUT_OF_MEMORY (res unchanged)
 * when its scratch cannot be allocated. */
tw_result tw_refine_sort(tw_refine_result *res, tw_error *err);

#endif
