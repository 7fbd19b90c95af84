/* harness.h — the tiny test harness every tests/test_*.c program uses.
 *
 * CHECK(cond, fmt, ...) counts a pass or prints a FAIL line with file and line; CHECK_NEAR
 * compares doubles with an absolute-or-relative tolerance and prints both values.  Seeded
 * randomized cases call th_seed(), which takes TW_SEED from the environment (or a fixed
 * default) and prints it, so any failure can be replayed.  th_data(path) finds a real data
 * file ($TW_SHARED_DATA, else data/bench/, else ../shared/data) and returns NULL, after
 * printing a SKIP line, when it is absent.  main() ends with `return th_finish("name");`, which prints the
 * closing "name: P passed, F failed" line that scripts/run_tests.sh reads. */
#ifndef TW_TESTS_HARNESS_H
#define TW_TESTS_HARNESS_H

#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include "tests/ref_rand.h"

static long th_pass_count, th_fail_count;

#define CHECK(cond, ...)                                                              \
    do {                                                                              \
        if (cond) {                                                                   \
            th_pass_count++;                                                          \
        } else {                                                                      \
            th_fail_count++;                                                          \
            fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__);                      \
            fprintf(stderr, __VA_ARGS__);                                             \
            fputc('\n', stderr);                                                      \
        }                                                                             \
    } while (0)

/* Passes when |a-b| <= tol * max(1, |b|) (relative for large b, absolute near zero). */
#define CHECK_NEAR(a, b, tol, ...)                                                    \
    do {                                                                              \
        double th_a_ = (a), th_b_ = (b), th_t_ = (tol);                               \
        double th_s_ = fabs(th_b_) > 1.0 ? fabs(th_b_) : 1.0;                         \
        if (fabs(th_a_ - th_b_) <= th_t_ * th_s_ && th_a_ == th_a_) {                 \
            th_pass_count++;                                                          \
        } else {                                                                      \
            th_fail_count++;                                                          \
            fprintf(stderr, "FAIL %s:%d: got %.17g want %.17g (tol %g): ", __FILE__,  \
                    __LINE__, th_a_, th_b_, th_t_);                                   \
            fprintf(stderr, __VA_ARGS__);                                             \
            fputc('\n', stderr);                                                      \
        }                                                                             \
    } while (0)

/* Returns the seed for this run (TW_SEED or 20261212) and prints it. */
static inline uint64_t th_seed(void)
{
    const char *s = getenv("TW_SEED");
    uint64_t seed = s ? strtoull(s, NULL, 10) : 20261212u;
    printf("seed: %llu (set TW_SEED to replay)\n", (unsigned long long)seed);
    return seed;
}

/* Returns a malloc'd path to the real data file REL, or NULL (printing SKIP) if it is
 * missing: $TW_SHARED_DATA/REL when TW_SHARED_DATA is set, else REL below the repository's
 * data/bench/ (shipped, or fetched by `make data`), else below ../shared/data — the order of
 * scripts/data_lib.sh.  Caller frees. */
static inline char *th_data(const char *rel)
{
    const char *shared = getenv("TW_SHARED_DATA"), *repo = getenv("TW_REPO_ROOT");
    char roots[2][4096];
    int nroots = 1;
    struct stat st;
    if (shared) {
        snprintf(roots[0], sizeof roots[0], "%s", shared);
    } else {
        snprintf(roots[0], sizeof roots[0], "%s/data/bench", repo ? repo : ".");
        snprintf(roots[1], sizeof roots[1], "%s/../shared/data", repo ? repo : ".");
        nroots = 2;
    }
    for (int i = 0; i < nroots; i++) {
        char *path = malloc(strlen(roots[i]) + strlen(rel) + 2);
        if (!path) return NULL;
        sprintf(path, "%s/%s", roots[i], rel);
        if (stat(path, &st) == 0) return path;
        free(path);
    }
    printf("SKIP: shared data file %s not found in %s (set TW_SHARED_DATA; `make data` fetches "
           "the files of data/bench/FETCH.txt)\n", rel,
           shared ? "TW_SHARED_DATA" : "data/bench or ../shared/data");
    return NULL;
}

/* The test's scratch directory, made by th_tmp_init (empty until then). */
static char th_tmp_dir[256];

/* Creates a fresh scratch directory /tmp/PREFIX_XXXXXX; returns its path or NULL. */
static inline const char *th_tmp_init(const char *prefix)
{
    snprintf(th_tmp_dir, sizeof th_tmp_dir, "/tmp/%s_XXXXXX", prefix);
    return mkdtemp(th_tmp_dir);
}

/* Returns th_tmp_dir/NAME in one of 8 rotating static buffers (valid for 8 more calls). */
static inline const char *th_tmp(const char *name)
{
    static char buf[8][512];
    static int slot;
    char *p = buf[slot++ & 7];
    snprintf(p, sizeof buf[0], "%s/%s", th_tmp_dir, name);
    return p;
}

/* Returns REL below the repository root ($TW_REPO_ROOT, else ".") in a static buffer. */
static inline const char *th_repo(const char *rel)
{
    static char buf[1024];
    const char *root = getenv("TW_REPO_ROOT");
    snprintf(buf, sizeof buf, "%s/%s", root ? root : ".", rel);
    return buf;
}

/* Reads a whole file into a malloc'd buffer with a NUL after its *n bytes (so text files
 * can be used as strings; n may be NULL); returns NULL when it cannot be read whole. */
static inline unsigned char *th_slurp(const char *path, size_t *n)
{
    FILE *fp = fopen(path, "rb");
    if (!fp) return NULL;
    long len = fseek(fp, 0, SEEK_END) == 0 ? ftell(fp) : -1;
    unsigned char *buf = len >= 0 && fseek(fp, 0, SEEK_SET) == 0 ? malloc((size_t)len + 1) : NULL;
    if (buf && fread(buf, 1, (size_t)len, fp) != (size_t)len) {
        free(buf);
        buf = NULL;
    }
    fclose(fp);
    if (buf) buf[len] = 0;
    if (n) *n = buf ? (size_t)len : 0;
    return buf;
}

/* Returns 1 when files a and b both exist and hold the same bytes. */
static inline int th_same_file(const char *a, const char *b)
{
    size_t na = 0, nb = 0;
    unsigned char *x = th_slurp(a, &na), *y = th_slurp(b, &nb);
    int same = x && y && na == nb && !memcmp(x, y, na);
    free(x);
    free(y);
    return same;
}

/* Returns the number after the first `"key": ` in the JSON text (NULL allowed), or NAN when
 * the key is absent or its value is not a number (null). */
static inline double th_json_number(const char *text, const char *key)
{
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\": ", key);
    const char *p = text ? strstr(text, pat) : NULL;
    if (!p) return NAN;
    p += strlen(pat);
    char *end;
    double v = strtod(p, &end);
    return end == p ? NAN : v;
}

/* Returns the integer after the first `"key": ` in the JSON text (NULL allowed), or -1. */
static inline long long th_json_int(const char *text, const char *key)
{
    char pat[128];
    snprintf(pat, sizeof pat, "\"%s\": ", key);
    const char *p = text ? strstr(text, pat) : NULL;
    return p ? strtoll(p + strlen(pat), NULL, 10) : -1;
}

/* Runs a printf-formatted shell command; returns its exit status, or -1 when it did not
 * exit normally. */
static inline int th_run(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static inline int th_run(const char *fmt, ...)
{
    char cmd[8192];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(cmd, sizeof cmd, fmt, ap);
    va_end(ap);
    int st = system(cmd);
    return st != -1 && WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

/* Prints the closing tally line and returns the process exit status. */
static inline int th_finish(const char *name)
{
    printf("%s: %ld passed, %ld failed\n", name, th_pass_count, th_fail_count);
    fflush(stdout);
    return th_fail_count ? 1 : 0;
}

#endif
