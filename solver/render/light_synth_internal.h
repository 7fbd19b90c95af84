/* light_synth_internal.h — a face function held as level-L coefficients of any family, read
 * as texel averages at a finer level L' >= L, with each family's finest scaling functions
 * where the tensor puts them (centred on their texels, docs/CONVENTIONS.md "Placement of the
 * finest scaling functions"); light_synth.c. */
#ifndef TW_SOLVER_LIGHT_SYNTH_INTERNAL_H
#define TW_SOLVER_LIGHT_SYNTH_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"
#include "triwave/family.h"

/* The per-axis weights of one family from level L to level L'. */
typedef struct tw_synth tw_synth;

/* Prepares the reading of family fam's level-L face functions at level Lf (L <= Lf <= 10).
 * TW_ERR_INVALID_ARGUMENT for levels out of range, TW_ERR_NUMERICAL if the family's
 * integral table cannot be solved, TW_ERR_OUT_OF_MEMORY.  Fills *out (tw_synth_destroy). */
tw_result tw_synth_create(const tw_family *fam, unsigned L, unsigned Lf, tw_synth **out,
                          tw_error *err);

/* Returns the doubles of scratch tw_synth_face needs. */
size_t tw_synth_work_size(const tw_synth *s);

/* Reads one face: coef (4^L coefficients, PyWavelets layout; overwritten) → out (4^Lf
 * texel values, row-major: the average of the function over each level-Lf texel).  work
 * holds tw_synth_work_size doubles. */
void tw_synth_face(const tw_synth *s, double *coef, double *out, double *work);

/* The adjoint of tw_synth_face: in (4^Lf values, row-major) → coef (4^L coefficients,
 * PyWavelets layout) with ⟨tw_synth_face(c), in⟩ = ⟨c, coef⟩ for every c.  in is not
 * written; work holds tw_synth_work_size doubles. */
void tw_synth_face_adjoint(const tw_synth *s, const double *in, double *coef, double *work);

/* Fills gram (2^L × 2^L, row-major) with BᵀB, B the 2^Lf × 2^L per-axis weight matrix of
 * tw_synth_face (after the inverse transform), so that the Gram matrix of the face reading
 * is Dᵀ(gram ⊗ gram)D with D the orthonormal inverse 2D transform. */
void tw_synth_gram(const tw_synth *s, double *gram);

/* Reads a light held as n RGB coefficients coef[3·k + c] at the domain-wide indices
 * index[k] (ascending; face·4^L + b) of family fam at level L on `faces` faces, as texel
 * averages at level Lf >= L: texels[3·(face·4^Lf + row·2^Lf + col) + c].  Errors as
 * tw_synth_create; TW_ERR_INVALID_ARGUMENT names an index out of range. */
tw_result tw_synth_light(const tw_family *fam, unsigned L, unsigned faces, const uint32_t *index,
                         const double *coef, size_t n, unsigned Lf, float *texels,
                         tw_error *err);

/* Frees s; NULL is fine. */
void tw_synth_destroy(tw_synth *s);

#endif
