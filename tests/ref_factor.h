/* ref_factor.h — the tests' own 1D factor functions, independent of precompute/: periodized
 * synthesis (the adjoint of PyWavelets' periodized analysis), the finest coefficients of a
 * factor function, sampling on a dyadic grid from cascade samples (ref_cascade.h) and the
 * centroid placement offsets measured by a Riemann sum.  Shared by test_tensor_gen and
 * test_stability_levels; it must never call the code under test. */
#ifndef TW_TESTS_REF_FACTOR_H
#define TW_TESTS_REF_FACTOR_H

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "precompute/tensor/factor_internal.h" /* tw_mask, a plain (filter, length) pair */
#include "tests/ref_cascade.h"

/* One synthesis step (adjoint of PyWavelets' periodized analysis): lo, hi (n/2) → a (n). */
static inline void synth_step(const double *h, size_t N, const double *lo, const double *hi, size_t n,
                       double *a)
{
    memset(a, 0, n * sizeof *a);
    for (size_t o = 0; o < n / 2; o++)
        for (size_t j = 0; j < N; j++) {
            long pos = ((long)(N / 2 + 2 * o) - (long)j) % (long)n;
            if (pos < 0) pos += (long)n;
            double dl = h[N - 1 - j], dh = ((N - 1 - j) & 1) ? -h[j] : h[j];
            a[pos] += dl * lo[o] + dh * hi[o];
        }
}

/* Finest coefficients (2^L) of the 1D factor (type, level l, translate t). */
static inline void factor_coeffs(const double *h, size_t N, unsigned L, int type, unsigned l,
                          uint32_t t, double *out)
{
    size_t n = (size_t)1 << l;
    double *lo = calloc((size_t)1 << L, sizeof *lo), *hi = calloc((size_t)1 << L, sizeof *hi),
           *a = calloc((size_t)2 << L, sizeof *a);
    (type ? hi : lo)[t] = 1.0;
    for (unsigned j = l; j < L; j++) {
        synth_step(h, N, lo, hi, 2 * n, a);
        memcpy(lo, a, 2 * n * sizeof *a);
        memset(hi, 0, 2 * n * sizeof *hi);
        n *= 2;
    }
    memcpy(out, lo, ((size_t)1 << L) * sizeof *out);
    free(lo);
    free(hi);
    free(a);
}

/* Samples u ↦ Σ_x coef[x] 2^{L/2} φ(2^L u − x + c) (periodized) at u = k/2^(L+J), for the
 * placement offset c = −k10/2^10 texel (J >= 10): the sample of φ(i/2^J) lands at
 * k = x·2^J + i + k10·2^(J−10). */
static inline double *sample(const double *phi, size_t N, unsigned L, unsigned J, const double *coef,
                      long k10)
{
    size_t M = (size_t)1 << (L + J), per = (size_t)1 << J, len = (N - 1) * per + 1;
    double *f = calloc(M, sizeof *f), amp = sqrt(ldexp(1.0, (int)L));
    long off = k10 * (1L << (J - 10)), Ml = (long)M;
    size_t o = (size_t)(((off % Ml) + Ml) % Ml);
    for (size_t x = 0; x < ((size_t)1 << L); x++) {
        if (coef[x] == 0.0) continue;
        for (size_t i = 0; i < len; i++) f[(x * per + i + o) % M] += amp * coef[x] * phi[i];
    }
    return f;
}

/* Placement offsets measured here: centroid M1 = ∫ x φ by a Riemann sum of cascade samples
 * at 2^-16, c = M1 − ½ per slot; slot s is sampled shifted by τ_s = c1 − c_s (τ_1 = 0; a
 * common shift cancels on the periodic face), rounded to 2^-10 texel as the generator
 * documents.  k10[s] receives τ_s·2^10. */
static inline void centroid_offsets(const tw_mask m[3], long k10[3])
{
    double c[3];
    for (int s = 0; s < 3; s++) {
        const unsigned J = 16;
        double *phi = ref_cascade(m[s].h, m[s].n, J), acc = 0.0, st = ldexp(1.0, -(int)J);
        size_t len = (m[s].n - 1) * ((size_t)1 << J) + 1;
        for (size_t i = 0; i < len; i++) acc += (double)i * st * phi[i];
        c[s] = acc * st - 0.5;
        free(phi);
    }
    for (int s = 0; s < 3; s++) k10[s] = lround((c[0] - c[s]) * 1024.0);
}

#endif
