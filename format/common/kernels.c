/* kernels.c — reads TW_KERNELS once for every kernel dispatch point (kernels_internal.h). */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/kernels_internal.h"

static pthread_once_t tw_kernels_once = PTHREAD_ONCE_INIT;
static int tw_kernels_pinned; /* 1: TW_KERNELS=portable; written once under tw_kernels_once */

/* Parses TW_KERNELS into tw_kernels_pinned; warns once about a value it does not know. */
static void tw_kernels_read(void)
{
    const char *v = getenv("TW_KERNELS");
    if (!v || !*v || !strcmp(v, "auto")) return;
    if (!strcmp(v, "portable")) {
        tw_kernels_pinned = 1;
        return;
    }
    fprintf(stderr, "triwave: warning: TW_KERNELS=%s is not 'portable' or 'auto'; using the "
                    "CPU's best kernels (auto)\n", v);
}

/* Returns 1 under TW_KERNELS=portable; see kernels_internal.h. */
int tw_kernels_portable(void)
{
    pthread_once(&tw_kernels_once, tw_kernels_read);
    return tw_kernels_pinned;
}

/* Returns "portable" or "auto"; see kernels_internal.h. */
const char *tw_kernels_setting(void)
{
    return tw_kernels_portable() ? "portable" : "auto";
}

static pthread_once_t tw_kernels_avx2_once = PTHREAD_ONCE_INIT;
static int tw_kernels_avx2_ok; /* written once under tw_kernels_avx2_once */

/* Sets tw_kernels_avx2_ok from the CPU's features and TW_KERNELS. */
static void tw_kernels_avx2_read(void)
{
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
    tw_kernels_avx2_ok = !tw_kernels_portable() && __builtin_cpu_supports("avx2") &&
                         __builtin_cpu_supports("fma");
#endif
}

/* Returns 1 when AVX2 + FMA kernels may run; see kernels_internal.h. */
int tw_kernels_avx2_fma(void)
{
    pthread_once(&tw_kernels_avx2_once, tw_kernels_avx2_read);
    return tw_kernels_avx2_ok;
}
