/* ref_rand.h — the one seeded pseudo-random stream of the tests and the benchmarks
 * (splitmix64): the same seed gives the same cases on every machine, so a failing case or a
 * benchmark input can be replayed.  Header-only, no dependencies. */
#ifndef TW_TESTS_REF_RAND_H
#define TW_TESTS_REF_RAND_H

#include <stdint.h>

/* splitmix64: returns the next pseudo-random 64-bit value of *state. */
static inline uint64_t th_rand_u64(uint64_t *state)
{
    uint64_t z = (*state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* Returns a uniform double in [0, 1): the top 53 bits of th_rand_u64. */
static inline double th_rand_unit(uint64_t *state)
{
    return (double)(th_rand_u64(state) >> 11) * (1.0 / 9007199254740992.0);
}

#endif
