/* bilinear_internal.h — the tensor path's per-vertex work: the sparse bilinear form
 * Σ V_i ρ̃_k M_f[i][k] over a contracted light, portable and AVX2 + FMA kernels
 * (bilinear.c). */
#ifndef TW_SOLVER_BILINEAR_INTERNAL_H
#define TW_SOLVER_BILINEAR_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/render/contract_internal.h"

/* Computes out[c] = Σ_{i∈V, k∈ρ̃, same face} V_i ρ̃_k M_f[i][k] for one vertex whose indices
 * were all part of the contraction (others are ignored). */
void tw_contracted_eval(const tw_contracted *m, const uint32_t *vi, const float *vv, size_t nv,
                        const uint32_t *ri, const float *rv, size_t nr, double out[3]);

/* Kernels of tw_contracted_eval: the CPU's best (auto), portable C, AVX2 + FMA (x86-64). */
enum { TW_BILINEAR_AUTO = 0, TW_BILINEAR_PORTABLE = 1, TW_BILINEAR_AVX2 = 2 };

/* tw_contracted_eval with a chosen kernel (AVX2 falls back to portable on a CPU without it);
 * the kernels agree to rounding, each sums a vertex in one fixed order. */
void tw_contracted_eval_with(int kernel, const tw_contracted *m, const uint32_t *vi,
                             const float *vv, size_t nv, const uint32_t *ri, const float *rv,
                             size_t nr, double out[3]);

/* Returns the name of the kernel tw_contracted_eval runs ("avx2" or "portable"): the CPU's
 * best, or "portable" when TW_KERNELS=portable (format/common/kernels_internal.h). */
const char *tw_bilinear_kernel(void);

#endif
