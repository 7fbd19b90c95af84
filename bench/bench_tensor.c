/* bench_tensor.c — tensor generation cost, both storage forms measured against each other:
 * seconds, entries, bytes, bytes/entry, entries/s for haar, db2, db4, coif1, coif2, coif3,
 * sym4 at L = 5, 6, 7 and several ε; the materialized coif2 L = 6 ε = 1e-6 float32 target
 * (< 60 s, <= 5 B/entry) against a same-run baseline that generates without writing; and the
 * measured per-level decay of the 1D factors (docs/TENSORS.md, choosing ε).
 * Files go to $TMPDIR (default /tmp) and are removed.  Set TW_BENCH_QUICK=1 to skip the
 * materialized runs. */
#include <math.h>
#include <stdio.h>
#include <time.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cli/cli_internal.h"
#include "precompute/cli/tensor_run_internal.h"
#include "precompute/tensor/factor_internal.h"
#include "triwave/family.h"

static char g_path[1024]; /* scratch file */

/* Returns the CPU seconds used by this process so far (all threads). */
static double cpu_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Runs one configuration and prints a table row; returns seconds (or -1 on failure). */
static double bench_one(const char *fam, unsigned L, double eps, tw_tensor_form form,
                        tw_precision prec)
{
    tw_tensor_spec sp;
    memset(&sp, 0, sizeof sp);
    sp.family[0] = sp.family[1] = sp.family[2] = fam;
    sp.levels = L;
    sp.eps = eps;
    sp.form = form;
    sp.precision = prec;
    sp.threads = tw_cli_threads(0);
    sp.shard_count = 1;
    sp.quiet = 1;
    tw_tensor_outcome o;
    tw_error err;
    double c0 = cpu_seconds();
    tw_result rr = tw_tensor_run(&sp, g_path, &o, &err);
    double cpu = cpu_seconds() - c0;
    if (rr != TW_OK) {
        printf("| %s | %u | %g | %s | failed: %s |\n", fam, L, eps,
               form == TW_TENSOR_MATERIALIZED ? "mat" : "sep", err.message);
        return -1;
    }
    unlink(g_path);
    printf("| %-5s | %u | %-6g | %s %s | %8.3f | %8.3f | %12llu | %12llu | %6.2f | %10.3g | %12llu | %.2e |\n",
           fam, L, eps, form == TW_TENSOR_MATERIALIZED ? "mat" : "sep",
           prec == TW_PRECISION_F32 ? "f32" : "f64", o.seconds, cpu, (unsigned long long)o.entries,
           (unsigned long long)o.bytes, o.entries ? (double)o.bytes / (double)o.entries : 0.0,
           o.seconds > 0 ? (double)o.entries / o.seconds : 0.0,
           (unsigned long long)o.gen.total_2d.kept, o.gen.total_2d.dropped_energy);
    fflush(stdout);
    return o.seconds;
}

/* Null sink: counts entries (the generation-only baseline). */
static tw_result null_sink(void *u, const tw_tensor_block_key *k, size_t n, const uint32_t *i,
                           const double *v, const tw_prune_stats *s, tw_error *e)
{
    (void)k, (void)i, (void)v, (void)s, (void)e;
    *(uint64_t *)u += n;
    return TW_OK;
}

/* Prints the decay of the largest |C_1D| per extra level of a lone finest ψ. */
static void bench_decay(const char *fam)
{
    tw_family *f;
    tw_error err;
    if (tw_family_create(fam, &f, &err) != TW_OK) return;
    tw_mask m[3];
    for (int s = 0; s < 3; s++) m[s].h = tw_family_rec_lo(f), m[s].n = tw_family_length(f);
    const unsigned L = 7;
    tw_factor1d t;
    if (tw_factor1d_compute(m, L, tw_cli_threads(0), &t, &err) != TW_OK) {
        tw_family_destroy(f);
        return;
    }
    /* M[d]: max |c| with slot 3 = ψ at level l + d, slots 1, 2 at level <= l (d >= 1) */
    double M[8] = {0};
    size_t F = t.F;
    for (unsigned l1 = 0; l1 < L; l1++)
        for (unsigned l2 = 0; l2 < L; l2++)
            for (unsigned l3 = 0; l3 < L; l3++) {
                unsigned lc = l1 > l2 ? l1 : l2;
                if (l3 <= lc) continue;
                unsigned d = l3 - lc;
                for (unsigned y1 = 0; y1 < 2; y1++)
                    for (unsigned y2 = 0; y2 < 2; y2++)
                        for (size_t a = 0; a < ((size_t)1 << l1); a++)
                            for (size_t b = 0; b < ((size_t)1 << l2); b++)
                                for (size_t c = 0; c < ((size_t)1 << l3); c++) {
                                    double v = fabs(t.c[(tw_factor_index(l1, y1, a) * F +
                                                         tw_factor_index(l2, y2, b)) * F +
                                                        tw_factor_index(l3, 1, c)]);
                                    if (v > M[d]) M[d] = v;
                                }
            }
    printf("| %-5s | %u |", fam, tw_family_vanishing_moments(f));
    double prod = 1.0;
    int cnt = 0;
    for (unsigned d = 1; d < L; d++) {
        printf(" %.2e |", M[d]);
        if (d >= 2 && M[d - 1] > 0 && M[d] > 0) prod *= M[d] / M[d - 1], cnt++;
    }
    printf(" %.3f |\n", cnt ? pow(prod, 1.0 / cnt) : 0.0);
    tw_factor1d_free(&t);
    tw_family_destroy(f);
}

int main(void)
{
    const char *tmp = getenv("TMPDIR");
    snprintf(g_path, sizeof g_path, "%s/bench_tensor.%d.twt", tmp ? tmp : "/tmp", (int)getpid());
    int quick = getenv("TW_BENCH_QUICK") != NULL;
    const char *fams[] = {"haar", "db2", "db4", "coif1", "coif2", "coif3", "sym4"};
    const int nf = 7;
    double la[1] = {0};
    FILE *lf = fopen("/proc/loadavg", "r");
    if (lf) {
        if (fscanf(lf, "%lf", &la[0]) != 1) la[0] = 0;
        fclose(lf);
    }
    printf("threads: %u, load average at start %.2f (CPU s = all threads; wall s depends on "
           "what else runs)\n\n", tw_cli_threads(0), la[0]);
    printf("Decay of max |C_1D| (lone finest psi, d levels finer than the others), L = 7:\n\n");
    printf("| family | vm | d=1 | d=2 | d=3 | d=4 | d=5 | d=6 | rate/level |\n");
    printf("|---|---|---|---|---|---|---|---|---|\n");
    for (int i = 0; i < nf; i++) bench_decay(fams[i]);
    printf("\nSeparable form (1D factor blocks, f64):\n\n");
    printf("| family | L | eps | form | wall s | CPU s | entries | bytes | B/entry | entries/s | "
           "2D kept | dropped energy |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    double worst_sep = 0.0;
    const double seps[] = {0.0, 1e-6, 1e-3};
    for (int i = 0; i < nf; i++)
        for (unsigned L = 5; L <= 7; L++)
            for (int e = 0; e < 3; e++) {
                double s = bench_one(fams[i], L, seps[e], TW_TENSOR_SEPARABLE, TW_PRECISION_F64);
                if (s > worst_sep) worst_sep = s;
            }
    printf("\nslowest separable run: %.3f s (target < 1 s)\n", worst_sep);
    if (quick) return 0;
    printf("\nMaterialized form (2D blocks, f32):\n\n");
    printf("| family | L | eps | form | wall s | CPU s | entries | bytes | B/entry | entries/s | "
           "2D kept | dropped energy |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    const double meps[] = {1e-2, 1e-3};
    for (int i = 0; i < nf; i++)
        for (unsigned L = 5; L <= 6; L++)
            for (int e = 0; e < 2; e++)
                bench_one(fams[i], L, meps[e], TW_TENSOR_MATERIALIZED, TW_PRECISION_F32);
    printf("\nTarget: materialized coif2, L = 6, eps = 1e-6, float32 (< 60 s, <= 5 B/entry):\n\n");
    printf("| family | L | eps | form | wall s | CPU s | entries | bytes | B/entry | entries/s | "
           "2D kept | dropped energy |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    bench_one("coif2", 6, 1e-6, TW_TENSOR_MATERIALIZED, TW_PRECISION_F32);
    bench_one("coif2", 6, 1e-6, TW_TENSOR_SEPARABLE, TW_PRECISION_F32);
    /* baseline: the same generation into a counting sink (no writer) */
    tw_family *f;
    tw_error err;
    if (tw_family_create("coif2", &f, &err) == TW_OK) {
        tw_gen_job job;
        memset(&job, 0, sizeof job);
        for (int s = 0; s < 3; s++) job.mask[s].h = tw_family_rec_lo(f), job.mask[s].n = tw_family_length(f);
        job.levels = 6;
        job.eps = 1e-6;
        job.form = TW_TENSOR_MATERIALIZED;
        job.threads = tw_cli_threads(0);
        job.shard_count = 1;
        uint64_t cnt = 0;
        job.sink = null_sink;
        job.sink_user = &cnt;
        double t0 = tw_now_seconds();
        tw_gen_summary s;
        tw_gen_run(&job, &s, &err);
        printf("\nbaseline, same job into a counting sink (no writer): %.3f s for %llu entries "
               "(%.3g entries/s)\n", tw_now_seconds() - t0, (unsigned long long)cnt,
               (double)cnt / (tw_now_seconds() - t0));
        tw_family_destroy(f);
    }
    return 0;
}
