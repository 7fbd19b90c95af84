/* repeats_internal.h — dropping pixel rows that repeat earlier ones (repeats.c): the same
 * view given twice as an image, detected as the PLY path detects a repeated vertex
 * observation (the same row of M, the same values bit for bit in every frame). */
#ifndef TW_SOLVER_OBSERVE_REPEATS_INTERNAL_H
#define TW_SOLVER_OBSERVE_REPEATS_INTERNAL_H

#include <stddef.h>

#include "solver/render/csr_internal.h"
#include "solver/observe/pixels_internal.h"

/* Drops every pixel row x of rows[0..frames) / mix[0..frames) (the frames' rows share one
 * structure: the same mixes, other values) that repeats an earlier row y: the same sample
 * vertices and weights bit for bit, the samples' ρ̃ rows rho[view] (indexed by view; rows
 * by vertex) the same bit for bit, the same background texels and weights, and the same RGB
 * bit for bit in every frame.  Order is kept; mix samples are left as they are (a sample
 * no kept row uses is harmless).  *dropped = the rows dropped per frame.
 * TW_ERR_OUT_OF_MEMORY leaves everything unchanged. */
tw_result tw_obs_mix_drop_repeats(tw_obs *rows, tw_obs_mix *mix, size_t frames,
                                  const tw_csr *const *rho, size_t *dropped, tw_error *err);

#endif
