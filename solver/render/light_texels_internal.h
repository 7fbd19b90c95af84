/* light_texels_internal.h — a light held as a list of coefficients read back as its texel
 * values at a level at most its own (light_texels.c): the one reading the solve's
 * statistics, bench-refine and twsolve refine's outputs share.
 *
 * The list: coef[3·a + c] (RGB interleaved) on the domain-wide indices index[a] (a < n, any
 * order, face·4^L + b with b in the PyWavelets 2D layout of a 2^L side; light_internal.h's
 * invariants); indices not listed are 0.  Reading at level l <= L keeps the coefficients
 * whose row and column are below 2^l (the orthogonal projection onto the coarser span) and
 * synthesises them with tw_dwt2_reconstruct at l, so at l = L texel t holds the model's
 * own value (scaling coefficient t).  Finer readings (l > L) are light_synth.c's. */
#ifndef TW_SOLVER_LIGHT_TEXELS_INTERNAL_H
#define TW_SOLVER_LIGHT_TEXELS_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"
#include "triwave/family.h"

/* Returns the doubles of scratch tw_light_face_texels needs at `level`. */
size_t tw_light_texels_work(unsigned level);

/* Writes face f's texels at `level` (<= L) of the list (index, coef, n) of family fam on a
 * level-L domain into out[3·p + c] (p < 4^level, row-major, RGB interleaved); a channel
 * with no coefficient on f reads 0.  work: tw_light_texels_work(level) doubles.  Returns
 * TW_ERR_INVALID_ARGUMENT for level > L, else tw_dwt2_reconstruct's result. */
tw_result tw_light_face_texels(const tw_family *fam, unsigned L, unsigned f, unsigned level,
                               const uint32_t *index, const double *coef, size_t n,
                               double *out, double *work);

/* Writes every face's texels at `level` (<= L) into texels[3·(f·4^level + p) + c] (faces
 * faces).  TW_ERR_OUT_OF_MEMORY for the scratch, TW_ERR_INVALID_ARGUMENT for level > L,
 * each named in err. */
tw_result tw_light_texels(const tw_family *fam, unsigned L, unsigned faces,
                          const uint32_t *index, const double *coef, size_t n, unsigned level,
                          double *texels, tw_error *err);

#endif
