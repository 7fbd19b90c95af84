/* clock_internal.h — the one monotonic clock every layer times itself with.
 *
 * The format library (decode statistics), the solver (render and refine timings) and the
 * tools (progress bars, reports) all read time through these two functions, so a timing
 * printed by one layer can be compared with another's.  Internal: compiled into
 * libtriwave.a and hidden in libtriwave.so (not TW_API). */
#ifndef TW_CLOCK_INTERNAL_H
#define TW_CLOCK_INTERNAL_H

#include <stdint.h>

/* Returns CLOCK_MONOTONIC in seconds; thread-safe, never fails on Linux. */
double tw_now_seconds(void);

/* Returns CLOCK_MONOTONIC in nanoseconds; thread-safe, never fails on Linux. */
uint64_t tw_now_ns(void);

#endif
