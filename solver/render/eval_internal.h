/* eval_internal.h — the vertex loop of the wavelet-domain paths (Haar merge or tensor
 * bilinear form, OpenMP, one vertex per iteration so results do not depend on the thread
 * count) and the relative RMS error every comparison uses (eval.c). */
#ifndef TW_SOLVER_EVAL_INTERNAL_H
#define TW_SOLVER_EVAL_INTERNAL_H

#include <stddef.h>

#include "solver/render/bilinear_internal.h"
#include "solver/render/csr_internal.h"
#include "solver/render/haar_internal.h"

/* How a wavelet-domain render evaluates each vertex. */
typedef struct tw_eval_plan {
    const tw_haar_light *haar;     /* Haar closed form, or NULL */
    const tw_haar_rows *haar_v;    /*   with haar: the V rows packed by tw_haar_pack */
    const tw_haar_rows *haar_rho;  /*   with haar: the ρ̃ rows packed by tw_haar_pack */
    const tw_contracted *tensor;   /* tensor contraction, or NULL (exactly one is set) */
    int haar_kernel;               /* with haar: TW_HAAR_AUTO (0) or a forced kernel */
} tw_eval_plan;

/* Evaluates rows [0, v->rows) with step `stride` (1 = all) of V and ρ̃ with `threads`
 * OpenMP threads into rgb[3·vertex]; other rows are left untouched.  Returns the wall
 * seconds of the loop; *cpu_seconds (may be NULL) gets the CPU time the threads spent in
 * their share of the loop (not waiting), which other processes on a loaded machine do not
 * inflate.  Results do not depend on the thread count. */
double tw_render_wavelet(const tw_eval_plan *plan, const tw_csr *v, const tw_csr *rho,
                         size_t stride, unsigned threads, double *rgb, double *cpu_seconds);

/* Returns the relative RMS error sqrt(Σ|B − R|²/Σ|R|²) over RGB of the rows with step
 * stride (0 when both are zero). */
double tw_relative_rms(const double *b, const double *ref, size_t rows, size_t stride);

#endif
