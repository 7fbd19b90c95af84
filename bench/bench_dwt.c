/* bench_dwt.c — throughput of the 2D transform pair (tw_dwt2_forward + tw_dwt2_inverse) at
 * 64², 256² and 1024² for haar, db4, coif2 and sym8, against memcpy of the same array as
 * the bandwidth yardstick measured in the same run.
 *
 * Columns: Mpix/s = pixels transformed forward and back per second (one pair counts once);
 * GB/s = 2·8·pixels bytes per pair / time (each transform reads and writes the array once at
 * the least); "x memcpy" = time of the pair / time of one memcpy of the array (how many
 * memcpy's a forward+inverse costs).  Every number is the fastest single call seen over at
 * least MIN_SECONDS and MIN_REPS calls: on a shared machine the minimum is the stable
 * statistic (other jobs only ever add time). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "triwave/dwt.h"

#define MIN_SECONDS 0.5 /* each cell repeats single timed calls for at least this long */
#define MIN_REPS 20      /* and at least this many times */

static volatile double sink; /* keeps the copies and transforms observable */

/* Returns the fastest single memcpy of count doubles seen in MIN_SECONDS / MIN_REPS. */
static double time_memcpy(double *dst, const double *src, size_t count)
{
    double best = 1e30, start = tw_now_seconds();
    for (long reps = 0; reps < MIN_REPS || tw_now_seconds() - start < MIN_SECONDS; reps++) {
        double t0 = tw_now_seconds();
        memcpy(dst, src, count * sizeof *dst);
        double t = tw_now_seconds() - t0;
        sink += dst[(size_t)reps % count];
        if (t < best) best = t;
    }
    return best;
}

/* Returns the fastest single forward+inverse pair seen in MIN_SECONDS / MIN_REPS. */
static double time_pair(const tw_family *f, double *a, unsigned L, double *work)
{
    double best = 1e30, start = tw_now_seconds();
    for (long reps = 0; reps < MIN_REPS || tw_now_seconds() - start < MIN_SECONDS; reps++) {
        double t0 = tw_now_seconds();
        tw_dwt2_forward(f, a, L, work);
        tw_dwt2_inverse(f, a, L, work);
        double t = tw_now_seconds() - t0;
        sink += a[0];
        if (t < best) best = t;
    }
    return best;
}

int main(void)
{
    const char *fams[] = {"haar", "db4", "coif2", "sym8"};
    const unsigned levels[] = {6, 8, 10};
    printf("2D forward+inverse, one thread, double precision (memcpy = same array)\n");
    printf("%-6s %6s %10s %10s %10s %10s %10s\n", "family", "size", "Mpix/s", "GB/s",
           "memcpy GB/s", "x memcpy", "ms/pair");
    for (size_t li = 0; li < sizeof levels / sizeof levels[0]; li++) {
        unsigned L = levels[li];
        size_t n = (size_t)1 << L, count = n * n;
        double *a = malloc(count * sizeof *a), *b = malloc(count * sizeof *b);
        double *w = malloc(tw_dwt_work_size(L) * sizeof *w);
        if (!a || !b || !w) return 1;
        for (size_t i = 0; i < count; i++) a[i] = (double)(i % 977) / 977.0;
        double tm = time_memcpy(b, a, count);
        double gb_memcpy = 2.0 * 8.0 * (double)count / tm / 1e9; /* read + write */
        for (size_t k = 0; k < sizeof fams / sizeof fams[0]; k++) {
            tw_family *f = NULL;
            if (tw_family_create(fams[k], &f, NULL) != TW_OK) return 1;
            double tp = time_pair(f, a, L, w);
            printf("%-6s %5zu² %10.1f %10.2f %10.2f %10.1f %10.3f\n", fams[k], n,
                   (double)count / tp / 1e6, 2.0 * 8.0 * (double)count / tp / 1e9, gb_memcpy,
                   tp / tm, tp * 1e3);
            tw_family_destroy(f);
        }
        free(a);
        free(b);
        free(w);
    }
    return 0;
}
