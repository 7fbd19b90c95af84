/* test_kernels.c — the TW_KERNELS switch (format/common/kernels_internal.h).
 *
 * The program runs itself as a child under TW_KERNELS=portable (and under an unknown value):
 * the child reports the kernel each dispatch point picked and writes the results of the
 * dispatched code on seeded inputs; the parent, under the default (auto), checks
 *   - the names: with auto each kernel is the one this CPU's features select, with portable
 *     every one is "portable" and the container unshuffle is scalar;
 *   - the results: the container unshuffle (with and without the running sum, 4- and 8-byte
 *     elements) is integer work, so portable and vector bytes must be identical; the block DWT
 *     kernels run the same operations in the same order in every version (no FMA), so the
 *     coefficients must be identical bit for bit.  Both hold on any CPU.
 *   - an unknown value: one warning on stderr naming the value, and auto behaviour.
 * The Haar merge and bilinear kernels, whose AVX2 versions use FMA and so differ by rounding,
 * are compared through twsolve render in test_render_cli.c. */
#include "tests/harness.h"

#include <unistd.h>

#include "format/basis/dwt_internal.h"
#include "format/common/kernels_internal.h"
#include "format/container/container_internal.h"
#include "solver/render/bilinear_internal.h"
#include "solver/render/haar_internal.h"
#include "triwave/dwt.h"
#include "triwave/family.h"

enum { K_L = 6, K_N = 1000 };          /* DWT level (64×64) and elements per unshuffle */
static const char *k_families[] = {"haar", "db4", "coif2", "sym20"}; /* taps 2, 8, 12, 40 */
#define K_NFAM (sizeof k_families / sizeof k_families[0])

/* Everything the dispatched code computes on the seeded inputs. */
typedef struct k_results {
    double dwt[K_NFAM][(1u << K_L) * (1u << K_L)]; /* tw_dwt2_forward of one seeded image */
    uint8_t un4[4 * K_N], un8[8 * K_N];             /* tw_unshuffle, sizes 4 and 8 */
    uint8_t ud4[4 * K_N], ud8[8 * K_N];             /* tw_unshuffle_undelta */
} k_results;

/* Fills r from the fixed seed; returns 0, or -1 when a family cannot be created. */
static int k_compute(k_results *r)
{
    uint64_t st = 20261216u;
    const size_t n = (size_t)1 << K_L;
    double *work = malloc(tw_dwt_work_size(K_L) * sizeof *work);
    for (size_t q = 0; q < K_NFAM; q++) {
        tw_family *f = NULL;
        tw_error err;
        if (tw_family_create(k_families[q], &f, &err) != TW_OK) {
            free(work);
            return -1;
        }
        for (size_t p = 0; p < n * n; p++) r->dwt[q][p] = th_rand_unit(&st) - 0.5;
        tw_dwt2_forward(f, r->dwt[q], K_L, work);
        tw_family_destroy(f);
    }
    free(work);
    uint8_t src[8 * K_N];
    for (size_t i = 0; i < sizeof src; i++) src[i] = (uint8_t)th_rand_u64(&st);
    tw_unshuffle(r->un4, src, K_N, 4);
    tw_unshuffle(r->un8, src, K_N, 8);
    tw_unshuffle_undelta(r->ud4, src, K_N, 4);
    tw_unshuffle_undelta(r->ud8, src, K_N, 8);
    return 0;
}

/* Writes "dwt haar bilinear setting" names as one line. */
static void k_names(char *buf, size_t len)
{
    snprintf(buf, len, "dwt=%s haar=%s bilinear=%s setting=%s", tw_dwt_kernel(), tw_haar_kernel(),
             tw_bilinear_kernel(), tw_kernels_setting());
}

/* Child mode: writes the names line and the results to path; returns the exit status. */
static int k_child(const char *path)
{
    k_results *r = calloc(1, sizeof *r);
    char names[256];
    k_names(names, sizeof names);
    FILE *fp = fopen(path, "wb");
    int ok = r && fp && k_compute(r) == 0 && fprintf(fp, "%s\n", names) > 0 &&
             fwrite(r, sizeof *r, 1, fp) == 1;
    if (fp && fclose(fp) != 0) ok = 0;
    free(r);
    return ok ? 0 : 1;
}

/* Reads a child's file: the names line into names, the results into r; returns 0 or -1. */
static int k_read(const char *path, char *names, size_t len, k_results *r)
{
    size_t n = 0;
    unsigned char *buf = th_slurp(path, &n);
    char *nl = buf ? memchr(buf, '\n', n) : NULL;
    if (!nl || (size_t)(nl - (char *)buf) >= len || n - (size_t)(nl + 1 - (char *)buf) != sizeof *r) {
        free(buf);
        return -1;
    }
    memcpy(names, buf, (size_t)(nl - (char *)buf));
    names[nl - (char *)buf] = 0;
    memcpy(r, nl + 1, sizeof *r);
    free(buf);
    return 0;
}

/* Compares two result sets byte for byte, one check per part. */
static void k_compare(const k_results *a, const k_results *b, const char *what)
{
    for (size_t q = 0; q < K_NFAM; q++) {
        size_t diff = 0;
        for (size_t p = 0; p < sizeof a->dwt[q] / sizeof a->dwt[q][0]; p++)
            diff += memcmp(&a->dwt[q][p], &b->dwt[q][p], sizeof(double)) != 0;
        CHECK(diff == 0, "%s: dwt2 %s: %zu of 4096 coefficients differ in their bits", what,
              k_families[q], diff);
    }
    CHECK(!memcmp(a->un4, b->un4, sizeof a->un4), "%s: unshuffle 4-byte", what);
    CHECK(!memcmp(a->un8, b->un8, sizeof a->un8), "%s: unshuffle 8-byte", what);
    CHECK(!memcmp(a->ud4, b->ud4, sizeof a->ud4), "%s: unshuffle+undelta 4-byte", what);
    CHECK(!memcmp(a->ud8, b->ud8, sizeof a->ud8), "%s: unshuffle+undelta 8-byte", what);
}

int main(int argc, char **argv)
{
    if (argc == 3 && !strcmp(argv[1], "--child")) return k_child(argv[2]);
    const char *env = getenv("TW_KERNELS");
    if (env && *env && strcmp(env, "auto")) {
        /* under make check-portable the parent itself is pinned: the comparisons below need
         * the CPU's own kernels on one side, so run them only from an unpinned parent */
        printf("SKIP test_kernels: TW_KERNELS=%s in the environment (the test sets it itself)\n",
               env);
        CHECK(tw_kernels_portable() == !strcmp(env, "portable"), "TW_KERNELS=%s read", env);
        return th_finish("test_kernels");
    }
    /* auto: every kernel is the one the CPU features choose */
#if defined(__x86_64__)
    int avx2 = __builtin_cpu_supports("avx2"), fma = __builtin_cpu_supports("fma"),
        bmi2 = __builtin_cpu_supports("bmi2");
#else
    int avx2 = 0, fma = 0, bmi2 = 0;
#endif
    char want[256], got[256];
    snprintf(want, sizeof want, "dwt=%s haar=%s bilinear=%s setting=auto",
             avx2 ? "avx2" : "portable", avx2 && fma && bmi2 ? "avx2" : "portable",
             avx2 && fma ? "avx2" : "portable");
    k_names(got, sizeof got);
    printf("auto kernels on this CPU: %s\n", got);
    CHECK(!strcmp(got, want), "auto kernels: %s, want %s", got, want);

    k_results *mine = calloc(1, sizeof *mine), *theirs = calloc(1, sizeof *theirs),
              *scalar = calloc(1, sizeof *scalar);
    CHECK(k_compute(mine) == 0, "families for the DWT inputs");
    /* the explicit scalar cap gives the reference bytes of the unshuffle */
    tw_shuffle_set_kernel(1);
    k_compute(scalar);
    tw_shuffle_set_kernel(0);

    char path[256];
    snprintf(path, sizeof path, "/tmp/tw_test_kernels.%d", (int)getpid());
    CHECK(th_run("TW_KERNELS=portable %s --child %s", argv[0], path) == 0, "portable child ran");
    if (k_read(path, got, sizeof got, theirs) == 0) {
        printf("TW_KERNELS=portable: %s\n", got);
        CHECK(!strcmp(got, "dwt=portable haar=portable bilinear=portable setting=portable"),
              "portable kernels: %s", got);
        k_compare(mine, theirs, "portable vs auto");
        k_compare(scalar, theirs, "portable vs scalar cap");
    } else {
        CHECK(0, "portable child wrote no readable results to %s", path);
    }

    /* an unknown value: a warning naming it, then auto */
    char errp[300];
    snprintf(errp, sizeof errp, "%s.err", path);
    CHECK(th_run("TW_KERNELS=portible %s --child %s 2>%s", argv[0], path, errp) == 0,
          "child with an unknown value ran");
    char *msg = (char *)th_slurp(errp, NULL);
    CHECK(msg && strstr(msg, "TW_KERNELS=portible") && strstr(msg, "auto"),
          "unknown value warned about: %s", msg ? msg : "(nothing)");
    int warnings = 0;
    for (const char *w = msg; w && (w = strstr(w, "warning")) != NULL; w++) warnings++;
    CHECK(warnings == 1, "warned %d times, want once (the kernels are asked many times)", warnings);
    free(msg);
    if (k_read(path, got, sizeof got, theirs) == 0) {
        CHECK(!strcmp(got, want), "unknown value runs the auto kernels: %s, want %s", got, want);
        k_compare(mine, theirs, "unknown value vs auto");
    } else {
        CHECK(0, "child with an unknown value wrote no readable results");
    }
    remove(path);
    remove(errp);
    free(mine);
    free(theirs);
    free(scalar);
    return th_finish("test_kernels");
}
