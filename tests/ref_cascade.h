/* ref_cascade.h — the tests' own sampler of scaling functions, independent of precompute/.
 *
 * φ with filter h (rec_lo, N taps, sum √2) is sampled on the dyadic grid 2^-J by the cascade
 * algorithm: the values at the integers are the eigenvector of the refinement matrix
 * (√2 h_{2n−k}) for eigenvalue 1 with Σ φ(n) = 1, solved here by plain Gaussian elimination,
 * then refined J times by φ(x) = √2 Σ_k h_k φ(2x − k).  Shared by the tensor tests that compare
 * exact coefficients against brute-force quadrature (test_connection, test_tensor_gen,
 * test_tensor_cli); it must never call the code under test. */
#ifndef TW_TESTS_REF_CASCADE_H
#define TW_TESTS_REF_CASCADE_H

#include <math.h>
#include <stdlib.h>

/* Solves the dense n×n system a x = b in place (partial pivoting); b receives x. */
static inline void ref_gauss_solve(double *a, double *b, size_t n)
{
    for (size_t c = 0; c < n; c++) {
        size_t p = c;
        for (size_t r = c + 1; r < n; r++)
            if (fabs(a[r * n + c]) > fabs(a[p * n + c])) p = r;
        for (size_t k = 0; k < n; k++) {
            double t = a[c * n + k];
            a[c * n + k] = a[p * n + k];
            a[p * n + k] = t;
        }
        double t = b[c];
        b[c] = b[p];
        b[p] = t;
        for (size_t r = c + 1; r < n; r++) {
            double f = a[r * n + c] / a[c * n + c];
            for (size_t k = c; k < n; k++) a[r * n + k] -= f * a[c * n + k];
            b[r] -= f * b[c];
        }
    }
    for (size_t c = n; c-- > 0;) {
        double s = b[c];
        for (size_t k = c + 1; k < n; k++) s -= a[c * n + k] * b[k];
        b[c] = s / a[c * n + c];
    }
}

/* Returns malloc'd samples φ(i/2^J), i = 0..(N−1)·2^J, by the cascade from the integer
 * values (caller frees; NULL only if an allocation fails). */
static inline double *ref_cascade(const double *h, size_t N, unsigned J)
{
    double *a = calloc(N * N, sizeof *a), *v = calloc(N, sizeof *v);
    if (!a || !v) {
        free(a);
        free(v);
        return NULL;
    }
    for (size_t n = 0; n < N; n++)
        for (size_t k = 0; k < N; k++) {
            long col = 2 * (long)n - (long)k;
            if (col >= 0 && col < (long)N) a[n * N + (size_t)col] += sqrt(2.0) * h[k];
        }
    for (size_t n = 0; n < N; n++) a[n * N + n] -= 1.0;
    for (size_t k = 0; k < N; k++) a[k] = 1.0; /* Σ φ(n) = 1 replaces one equation */
    v[0] = 1.0;
    ref_gauss_solve(a, v, N);
    free(a);
    size_t len = N;
    for (unsigned j = 1; j <= J; j++) {
        size_t nl = (N - 1) * ((size_t)1 << j) + 1, half = (size_t)1 << (j - 1);
        double *nv = calloc(nl, sizeof *nv);
        if (!nv) {
            free(v);
            return NULL;
        }
        for (size_t i = 0; i < nl; i++) {
            double s = 0.0;
            for (size_t k = 0; k < N; k++) {
                /* φ(i/2^j) = √2 Σ h_k φ(2i/2^j − k): old grid index i − k·2^(j−1) */
                long o = (long)i - (long)(k * half);
                if (o >= 0 && (size_t)o < len) s += h[k] * v[o];
            }
            nv[i] = sqrt(2.0) * s;
        }
        free(v);
        v = nv;
        len = nl;
    }
    return v;
}

#endif
