/* kernels_internal.h — the one switch over the CPU-dispatched kernels.
 *
 * Several hot loops have a vector version picked at run time from the CPU's features: the
 * container's unshuffle (SSE2 / AVX2 / AVX-512 VBMI, format/container/codec.c), the block DWT
 * kernels (AVX2, format/basis/dwt.c), the Haar merge (AVX2 + FMA + BMI2, solver/render/haar.c), the
 * bilinear tensor contraction (AVX2 + FMA, solver/render/bilinear.c) and the finest-level
 * column sums (AVX2 + FMA, solver/refine/fine_kernels.c).  Every one of those dispatch
 * points asks tw_kernels_portable() first, so one environment variable makes a program behave
 * as on a CPU without any of the extensions:
 *
 *     TW_KERNELS=portable   every dispatched kernel runs its portable C version
 *     TW_KERNELS=auto       (or unset, or empty) each picks the CPU's best
 *
 * Any other value prints one warning on stderr and means auto.  The variable is read once, at
 * the first call (from any thread); changing it later has no effect. */
#ifndef TW_KERNELS_INTERNAL_H
#define TW_KERNELS_INTERNAL_H

/* Returns 1 when TW_KERNELS=portable pins every dispatched kernel to portable C, else 0. */
int tw_kernels_portable(void);

/* Returns 1 when an AVX2 + FMA kernel may run: the CPU has both and TW_KERNELS is not
 * portable; 0 otherwise (and on a non-x86-64 build).  Decided once, thread-safe.  The
 * dispatch point of solver/render/bilinear.c and solver/refine/fine_kernels.c. */
int tw_kernels_avx2_fma(void);

/* Returns the setting in force: "portable" or "auto" (static string). */
const char *tw_kernels_setting(void);

#endif
