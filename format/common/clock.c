/* clock.c — the monotonic clock (see clock_internal.h). */
#include <time.h>

#include "format/common/clock_internal.h"

/* Returns CLOCK_MONOTONIC in seconds; see header. */
double tw_now_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Returns CLOCK_MONOTONIC in nanoseconds; see header. */
uint64_t tw_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}
