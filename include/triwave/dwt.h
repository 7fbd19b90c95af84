/* triwave/dwt.h — exact periodized orthonormal wavelet transforms in PyWavelets' layout.
 *
 * 1D: a signal of n = 2^L samples; forward to depth d (0 <= d <= L) gives the layout of
 * numpy.concatenate(pywt.wavedec(x, w, mode='periodization', level=d)):
 *   [cA_d (2^(L-d)), cD_d (2^(L-d)), cD_(d-1) (2^(L-d+1)), ..., cD_1 (2^(L-1))].
 * 2D: a 2^L × 2^L row-major array (rows = v = axis 0, columns = u) transformed to full depth L
 * gives pywt.coeffs_to_array(pywt.wavedec2(img, w, mode='periodization', level=L))[0]
 * flattened row-major; basis index b = row·2^L + col (docs/CONVENTIONS.md, *Basis index layout*).
 * Levels where the signal is shorter than the filter wrap periodically, as PyWavelets does.
 *
 * These functions transform numbers; they do not scale.  To get the coefficients of the
 * orthonormal L²([0,1]²) basis from pixel values f, multiply by 2^-L first (2^(-L/2) in 1D),
 * or use tw_dwt2_project.  `work` is caller-owned scratch of tw_dwt_work_size() doubles
 * (its contents are overwritten; nothing outside x / a and work is written); no function
 * allocates.  L is limited to 0..TW_DWT_MAX_LEVEL.  A family may be shared by threads that
 * each use their own work buffer.  The step formula and the accuracy against PyWavelets
 * (1.1e-15 relative over tests/data/pywt) are in docs/CONVENTIONS.md "Wavelet families";
 * round trips are exact to ~1e-15 for db/coif/haar and to ~1e-10 for sym (pywt's digits). */
#ifndef TRIWAVE_DWT_H
#define TRIWAVE_DWT_H

#include "triwave/common.h"
#include "triwave/family.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TW_DWT_MAX_LEVEL 12

/* Returns the number of doubles of scratch the 1D and 2D transforms of 2^L need, for any
 * family (8·(2^L + TW_FAMILY_MAX_LENGTH)); 0 when L > TW_DWT_MAX_LEVEL. */
TW_API size_t tw_dwt_work_size(unsigned L);

/* Forward 1D transform of x[0..2^L) in place to depth d; TW_ERR_INVALID_ARGUMENT if L or d
 * is out of range or a pointer is NULL. */
TW_API tw_result tw_dwt1_forward(const tw_family *f, double *x, unsigned L, unsigned d,
                                 double *work);

/* Inverse of tw_dwt1_forward (same L and d). */
TW_API tw_result tw_dwt1_inverse(const tw_family *f, double *x, unsigned L, unsigned d,
                                 double *work);

/* Forward 2D transform to full depth L of the 2^L × 2^L row-major array a, in place. */
TW_API tw_result tw_dwt2_forward(const tw_family *f, double *a, unsigned L, double *work);

/* Inverse of tw_dwt2_forward. */
TW_API tw_result tw_dwt2_inverse(const tw_family *f, double *a, unsigned L, double *work);

/* Pixels f (2^L × 2^L) → basis coefficients of the orthonormal basis on the unit square:
 * scales by 2^-L, then tw_dwt2_forward.  In place. */
TW_API tw_result tw_dwt2_project(const tw_family *f, double *a, unsigned L, double *work);

/* Basis coefficients → pixel values (point values of the span's piecewise-constant-at-finest
 * reading): tw_dwt2_inverse then scale by 2^L.  Inverse of tw_dwt2_project. */
TW_API tw_result tw_dwt2_reconstruct(const tw_family *f, double *a, unsigned L, double *work);

#ifdef __cplusplus
}
#endif
#endif
