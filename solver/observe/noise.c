/* noise.c — the seeded Gaussian noise of synthetic observations.
 *
 * Counter-based: the value added to rgb[3·r + c] depends only on (seed, r, c), never on the
 * order of evaluation, the thread count or the other rows.  Two uniforms per value come from
 * the splitmix64 output function at counters 2(3r + c) and 2(3r + c) + 1 of a stream keyed
 * by the mixed seed, u = (x >> 11) · 2⁻⁵³, and the Box–Muller transform
 * z = √(−2 ln(1 − u₁)) · cos(2π u₂) makes one standard normal of them (1 − u₁ ∈ (0, 1],
 * so the logarithm is finite). */
#include <math.h>

#include "solver/observe/obs_internal.h"

/* The splitmix64 output function: a bijective 64-bit mix. */
static uint64_t mix64(uint64_t z)
{
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

/* Returns uniform k ∈ [0, 1) of stream `key`: splitmix64 at counter k. */
static double uniform_at(uint64_t key, uint64_t k)
{
    return (double)(mix64(key + (k + 1) * 0x9E3779B97F4A7C15ull) >> 11) *
           (1.0 / 9007199254740992.0);
}

double tw_obs_normal_at(uint64_t seed, uint64_t counter)
{
    uint64_t key = mix64(seed ^ 0x6A09E667F3BCC909ull);
    double u1 = uniform_at(key, 2 * counter), u2 = uniform_at(key, 2 * counter + 1);
    return sqrt(-2.0 * log(1.0 - u1)) * cos(2.0 * M_PI * u2);
}

double tw_obs_add_noise(double *rgb, size_t n, const uint8_t *mask, double rel, uint64_t seed)
{
    double sum = 0;
    size_t rows = 0;
    for (size_t r = 0; r < n; r++) {
        if (mask && !mask[r]) continue;
        sum += rgb[3 * r] + rgb[3 * r + 1] + rgb[3 * r + 2];
        rows++;
    }
    double sigma = rows && rel > 0 ? rel * sum / (3.0 * (double)rows) : 0.0;
    if (!(sigma > 0)) return 0.0;
    for (size_t r = 0; r < n; r++)
        for (int c = 0; c < 3; c++)
            rgb[3 * r + c] += sigma * tw_obs_normal_at(seed, 3 * (uint64_t)r + (uint64_t)c);
    return sigma;
}
