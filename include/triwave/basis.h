/* triwave/basis.h — what a basis index means: the map between a coefficient index of the
 * 1D and 2D periodized pyramids (dwt.h layouts) and (level, type, translate).
 *
 * 1D, full depth L (n = 2^L): index 0 is φ_0 (level 0, type TW_BASIS_PHI, translate 0);
 * index i >= 1 is ψ_l,t with l = floor(log2 i), t = i − 2^l.  The 1D functions of level l
 * (φ_l,t or ψ_l,t, t = 0..2^l−1) have finest-level coefficients equal to tw_dwt1_inverse to
 * depth L−l of the unit vector at index t (φ) or 2^l + t (ψ).
 * 2D, full depth L: index b = row·2^L + col.  b = 0 is aa (φ_0·φ_0, level 0).  Otherwise
 * l = floor(log2 max(row, col)), s = 2^l and
 *   ad: row < s,  col >= s : φ_l,tv(v)·ψ_l,tu(u), tv = row,     tu = col − s
 *   da: row >= s, col < s  : ψ_l,tv(v)·φ_l,tu(u), tv = row − s, tu = col
 *   dd: row >= s, col >= s : ψ_l,tv(v)·ψ_l,tu(u), tv = row − s, tu = col − s
 * with v the row axis (axis 0) and u the column axis.  See docs/CONVENTIONS.md. */
#ifndef TRIWAVE_BASIS_H
#define TRIWAVE_BASIS_H

#include "triwave/common.h"

#ifdef __cplusplus
extern "C" {
#endif

/* 1D factor kinds (values stable: stored in files). */
enum { TW_BASIS_PHI = 0, TW_BASIS_PSI = 1 };

/* 2D block types (values stable: stored in files). */
enum { TW_BASIS_AA = 0, TW_BASIS_AD = 1, TW_BASIS_DA = 2, TW_BASIS_DD = 3 };

/* Decodes 1D index i of the full-depth layout of 2^L samples into level, kind (PHI/PSI) and
 * translate; TW_ERR_RANGE if L > 30 or i >= 2^L, TW_ERR_INVALID_ARGUMENT on a NULL pointer. */
TW_API tw_result tw_basis1_decode(unsigned L, uint64_t i, unsigned *level, unsigned *kind,
                                  uint64_t *t);

/* Encodes (level, kind, translate) into a 1D full-depth index; only φ at level 0 exists in
 * that layout.  TW_ERR_RANGE unless level < L, t < 2^level, and kind is PSI or (PHI at level
 * 0, t = 0). */
TW_API tw_result tw_basis1_encode(unsigned L, unsigned level, unsigned kind, uint64_t t,
                                  uint64_t *i);

/* Decodes 2D index b of a 2^L × 2^L face into level, 2D type (TW_BASIS_AA..DD) and the v
 * (row) and u (column) translates; TW_ERR_RANGE if L > 15 or b >= 4^L. */
TW_API tw_result tw_basis2_decode(unsigned L, uint64_t b, unsigned *level, unsigned *type,
                                  uint64_t *tv, uint64_t *tu);

/* Encodes (level, type, tv, tu) into a 2D index; TW_ERR_RANGE unless level < L (or L = 0 and
 * type AA), translates < 2^level, and type AA only with level 0, tv = tu = 0. */
TW_API tw_result tw_basis2_encode(unsigned L, unsigned level, unsigned type, uint64_t tv,
                                  uint64_t tu, uint64_t *b);

/* Returns the 1D kinds (TW_BASIS_PHI/PSI) of the v and u factors of a 2D type. */
TW_API tw_result tw_basis2_factors(unsigned type, unsigned *v_kind, unsigned *u_kind);

#ifdef __cplusplus
}
#endif
#endif
