/* dwt_internal.h — which block kernel the transforms of dwt.c run (for tests and tools that
 * report kernels).  Private to triwave. */
#ifndef TW_DWT_INTERNAL_H
#define TW_DWT_INTERNAL_H

/* Returns the name of the block DWT kernel in use: "avx2" on a CPU with AVX2 unless
 * TW_KERNELS=portable (format/common/kernels_internal.h), else "portable" (static string). */
const char *tw_dwt_kernel(void);

#endif
