/* setup_internal.h — what `twsolve refine` and `twsolve bench-refine` check and build
 * before a refinement, shared so that both refuse the same inputs and solve the same system:
 *   - which pairing of scene and tensor can be refined at all (tw_refine_check_pair);
 *   - which deepest light level can be asked for (tw_refine_check_max_level);
 *   - which observations are one measurement read twice (tw_obs_drop_duplicates). */
#ifndef TW_SOLVER_REFINE_SETUP_INTERNAL_H
#define TW_SOLVER_REFINE_SETUP_INTERNAL_H

#include <stddef.h>

#include "solver/render/csr_internal.h"
#include "solver/observe/obs_internal.h"
#include "triwave/family.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

/* Checks that the scene described by info (named scene_name in messages) can be refined
 * with tensor t (named tensor_name), or, with t NULL, by the Haar closed form, which needs a
 * haar (or db1) V and ρ̃ family.  A tensor must fit the scene (tw_render_check_tensor:
 * families, level, domain).  TW_ERR_INVALID_ARGUMENT with the message refine has always
 * printed ("S has V family X and rho family Y: without --tensor only a haar/haar scene can
 * be refined (closed form)", "T does not fit S: why"). */
tw_result tw_refine_check_pair(const tw_scene_info *info, const char *scene_name,
                               tw_tensor *t, const char *tensor_name, tw_error *err);

/* Checks a requested deepest light level max_level (−1: the default, L − 1) against the
 * scene described by info (named scene_name): the light's node levels are 0..L − 1.
 * TW_ERR_INVALID_ARGUMENT with the message refine has always printed ("--max-level N: the
 * light of S has levels 0..L−1 (L = L)"). */
tw_result tw_refine_check_max_level(const tw_scene_info *info, const char *scene_name,
                                    long max_level, tw_error *err);

/* Drops every observation of obs[0] (and the same rows of obs[1..frames-1], which share its
 * (vertex, view) rows) that repeats an earlier one of the same vertex whose view has the
 * same ρ̃ row (rho[view], the same camera: M's row is the same) and whose RGB is the same bit
 * for bit in every frame: the same view read twice carries no new measurement, and counting
 * it twice would halve the noise the discrepancy rule and k-fold see.  Observations with the
 * same row but other values (a second capture) are kept.  Order is kept.  *dropped (may be NULL) gets how many rows went.  TW_ERR_OUT_OF_MEMORY. */
tw_result tw_obs_drop_duplicates(tw_obs *obs, size_t frames, const tw_csr *rho,
                                 size_t *dropped, tw_error *err);

#endif
