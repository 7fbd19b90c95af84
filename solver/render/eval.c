/* eval.c — the vertex loop of the wavelet-domain paths (OpenMP, one vertex per iteration,
 * so results do not depend on the thread count) and the relative RMS error (the tensor
 * path's per-vertex bilinear form: bilinear.c). */
#include <math.h>
#include <stdlib.h>
#include <time.h>

#include <omp.h>

#include "format/common/clock_internal.h"
#include "solver/render/eval_internal.h"

/* Returns the calling thread's CPU time in seconds. */
static double thread_cpu_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

double tw_render_wavelet(const tw_eval_plan *plan, const tw_csr *v, const tw_csr *rho,
                         size_t stride, unsigned threads, double *rgb, double *cpu_seconds)
{
    if (stride == 0) stride = 1;
    long rows = (long)v->rows, step = (long)stride;
    double t0 = tw_now_seconds(), cpu = 0;
#pragma omp parallel num_threads(threads ? threads : 1) reduction(+ : cpu)
    {
        double c0 = thread_cpu_seconds();
#pragma omp for schedule(dynamic, 16) nowait
        for (long r = 0; r < rows; r += step) {
            size_t a = (size_t)v->off[r], na = (size_t)(v->off[r + 1] - v->off[r]);
            size_t b = (size_t)rho->off[r], nb = (size_t)(rho->off[r + 1] - rho->off[r]);
            if (plan->haar)
                tw_haar_eval_with(plan->haar_kernel, plan->haar, plan->haar_v, plan->haar_rho,
                                  (size_t)r, rgb + 3 * r);
            else
                tw_contracted_eval(plan->tensor, v->idx + a, v->val + a, na, rho->idx + b,
                                   rho->val + b, nb, rgb + 3 * r);
        }
        cpu += thread_cpu_seconds() - c0;
    }
    if (cpu_seconds) *cpu_seconds = cpu;
    return tw_now_seconds() - t0;
}

double tw_relative_rms(const double *b, const double *ref, size_t rows, size_t stride)
{
    if (stride == 0) stride = 1;
    double num = 0, den = 0;
    for (size_t r = 0; r < rows; r += stride)
        for (int c = 0; c < 3; c++) {
            double d = b[3 * r + c] - ref[3 * r + c];
            num += d * d;
            den += ref[3 * r + c] * ref[3 * r + c];
        }
    return den > 0 ? sqrt(num / den) : (num > 0 ? INFINITY : 0);
}
