/* gradient_internal.h — the gradient baseline of `twsolve refine --method gradient`: Adam on
 * the texels of the light from a uniform start, clamped at 0, on the same observations and
 * the same forward model as the other methods (gradient.c). */
#ifndef TW_SOLVER_REFINE_GRADIENT_INTERNAL_H
#define TW_SOLVER_REFINE_GRADIENT_INTERNAL_H

#include "solver/refine/refine_internal.h"

/* An outside measure of the current light (e.g. the held-out-view error), evaluated every
 * `every` steps; the run stops once it is at most `target` (target 0: never stops early). */
typedef struct tw_grad_probe {
    double (*fn)(void *user, const tw_refine_result *current); /* the measure */
    void *user;               /* passed to fn */
    unsigned every;           /* steps between evaluations (0 = 25) */
    double target;            /* stop at fn ≤ target (0 = run every step) */
} tw_grad_probe;

/* Runs opts->grad_steps steps of Adam (learning rate opts->grad_lr, relative to the uniform
 * start's radiance) on the texels of the light at level min(max_level + 1, L) against the
 * observations of d, using every column of M (all faces·N² light coefficients, built once
 * through cs), and fills *res with the light's coefficients (all of them, ascending), one
 * trace entry per 10 steps and per probe evaluation, and in tol_reason the steps run and why
 * it stopped.  probe may be NULL.  TW_ERR_OUT_OF_MEMORY names the size of M when it exceeds
 * opts->mem_cap (0 = no cap); TW_ERR_INVALID_ARGUMENT when no observation sees any light. */
tw_result tw_refine_gradient(const tw_system_desc *d, tw_colsrc *cs, const tw_refine_opts *opts,
                             const tw_grad_probe *probe, tw_refine_result *res, tw_error *err);

#endif
