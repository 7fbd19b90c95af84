/* cover_internal.h — the tensor path's check that a tensor file holds every entry a
 * computation can touch: a subset (twgen subset) covers three stored sets of face indices,
 * and a render or refinement whose V rows, ρ̃ rows or kept light coefficients leave them is
 * refused with what is missing, instead of silently using a tensor with holes (cover.c). */
#ifndef TW_SOLVER_COVER_INTERNAL_H
#define TW_SOLVER_COVER_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/render/csr_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/common.h"

struct tw_tensor;

/* Checks that tensor t covers every face index (index mod 4^L) of rows: slot 0 for V rows,
 * 2 for ρ̃ rows; `what` names the rows ("V rows", "rho rows of view 2") and `label` (may be
 * NULL) the request ("view 0, --budget-v 256, ..."), both for the message.  A tensor that is
 * not a subset covers everything.  TW_ERR_UNSUPPORTED names the tensor, the first index
 * missing (level, 2D type, the first vertex using it), how many the subset covers and what
 * it was made for. */
tw_result tw_cover_check_rows(const struct tw_tensor *t, const tw_csr *rows, unsigned slot,
                              const char *what, const char *label, tw_error *err);

/* The same for the light's kept coefficients (nonzero in some channel; slot 1). */
tw_result tw_cover_check_light(const struct tw_tensor *t, const tw_light *light,
                               const char *label, tw_error *err);

/* The same for n domain-wide light indices j (faces·4^L; slot 1), as a refinement asks for
 * their columns. */
tw_result tw_cover_check_indices(const struct tw_tensor *t, const uint32_t *j, size_t n,
                                 const char *label, tw_error *err);

#endif
