/* fine_kernels_internal.h — the two row sums of the finest-level column product
 * (columns_fine.c): every pass of that product makes one output row of n doubles as a sum of
 * nt scaled rows or of nt elementwise products of row pairs.  A portable version and, on
 * x86-64 CPUs with AVX2 and FMA, a vector version picked at run time (TW_KERNELS=portable
 * pins the portable one, format/common/kernels_internal.h). */
#ifndef TW_SOLVER_REFINE_FINE_KERNELS_INTERNAL_H
#define TW_SOLVER_REFINE_FINE_KERNELS_INTERNAL_H

#include <stddef.h>

/* Which kernels tw_fine_sum_* run. */
enum { TW_FINE_AUTO = 0, TW_FINE_PORTABLE = 1 };

/* out[c] = Σ_t s[t]·x[t][c] for c < n, the terms added in order t = 0, 1, ... starting from
 * 0 (nt = 0 gives zeros).  kernel TW_FINE_AUTO runs the AVX2 + FMA kernel when the CPU has it
 * and TW_KERNELS is not portable (then each term is one fused multiply-add, so results
 * differ from the portable kernel's by rounding only: at most nt·u·Σ_t |s[t]·x[t][c]| with
 * u = 2^-53, against the exact sum each kernel is within that bound); out must not alias
 * any x[t]. */
void tw_fine_sum_scaled(int kernel, size_t n, size_t nt, const double *s,
                        const double *const *x, double *out);

/* out[c] = Σ_t a[t][c]·b[t][c] for c < n, the same order, kernels and rounding as
 * tw_fine_sum_scaled; out must not alias any a[t] or b[t]. */
void tw_fine_sum_products(int kernel, size_t n, size_t nt, const double *const *a,
                          const double *const *b, double *out);

/* out[o][c] = Σ_t a[t][c]·b[o·nt + t][c] for o < no, c < n: no sums that share the rows
 * a[t] (loaded once for up to four outputs by the AVX2 kernel), each with the order and
 * rounding of tw_fine_sum_products; out[o] must not alias any input row. */
void tw_fine_sum_products_shared(int kernel, size_t n, size_t nt, size_t no,
                                 const double *const *a, const double *const *b,
                                 double *const *out);

/* Returns "avx2" or "portable": the kernel TW_FINE_AUTO runs on this CPU and setting. */
const char *tw_fine_kernel(void);

#endif
