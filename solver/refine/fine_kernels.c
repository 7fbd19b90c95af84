/* fine_kernels.c — the row sums of the finest-level column product (fine_kernels_internal.h).
 *
 * Why this shape: the product's three passes (columns_fine.c) are, per output row of N ≤ 128
 * doubles, a sum over 10–160 terms of a scaled row or of a product of two rows.  Written as
 * one axpy per term the row is loaded and stored again for every term; here the row is held
 * in accumulators across all terms, a block of it at a time (8 doubles portable, 16 doubles =
 * four 4-wide registers with AVX2), so each term costs only its own loads.  Both kernels add
 * the terms of each output element in the same order t = 0, 1, ...; the AVX2 kernel fuses
 * each multiply-add (one rounding instead of two), which is the only difference. */
#include "solver/refine/fine_kernels_internal.h"

#include <string.h>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define TW_FINE_HAVE_AVX2 1
#endif

#include "format/common/kernels_internal.h"

/* Block of one output row the portable kernels keep in accumulators. */
enum { TW_FINE_PBLOCK = 8 };

/* Portable out[c] = Σ_t s[t]·x[t][c]. */
static void sum_scaled_portable(size_t n, size_t nt, const double *s, const double *const *x,
                                double *out)
{
    for (size_t c0 = 0; c0 < n; c0 += TW_FINE_PBLOCK) {
        size_t m = n - c0 < TW_FINE_PBLOCK ? n - c0 : TW_FINE_PBLOCK;
        double acc[TW_FINE_PBLOCK] = {0};
        if (m == TW_FINE_PBLOCK)
            for (size_t t = 0; t < nt; t++) {
                const double *p = x[t] + c0;
                double v = s[t];
                for (size_t i = 0; i < TW_FINE_PBLOCK; i++) acc[i] += v * p[i];
            }
        else
            for (size_t t = 0; t < nt; t++)
                for (size_t i = 0; i < m; i++) acc[i] += s[t] * x[t][c0 + i];
        memcpy(out + c0, acc, m * sizeof *acc);
    }
}

/* Portable out[c] = Σ_t a[t][c]·b[t][c]. */
static void sum_products_portable(size_t n, size_t nt, const double *const *a,
                                  const double *const *b, double *out)
{
    for (size_t c0 = 0; c0 < n; c0 += TW_FINE_PBLOCK) {
        size_t m = n - c0 < TW_FINE_PBLOCK ? n - c0 : TW_FINE_PBLOCK;
        double acc[TW_FINE_PBLOCK] = {0};
        if (m == TW_FINE_PBLOCK)
            for (size_t t = 0; t < nt; t++) {
                const double *p = a[t] + c0, *q = b[t] + c0;
                for (size_t i = 0; i < TW_FINE_PBLOCK; i++) acc[i] += p[i] * q[i];
            }
        else
            for (size_t t = 0; t < nt; t++)
                for (size_t i = 0; i < m; i++) acc[i] += a[t][c0 + i] * b[t][c0 + i];
        memcpy(out + c0, acc, m * sizeof *acc);
    }
}

#if defined(TW_FINE_HAVE_AVX2)
/* AVX2 + FMA out[c] = Σ_t s[t]·x[t][c]: 16 doubles in four registers per pass over the
 * terms, then blocks of 4, then a scalar tail (fused too, so every element rounds alike). */
__attribute__((target("avx2,fma"))) static void
sum_scaled_avx2(size_t n, size_t nt, const double *s, const double *const *x, double *out)
{
    size_t c0 = 0;
    for (; c0 + 16 <= n; c0 += 16) {
        __m256d a0 = _mm256_setzero_pd(), a1 = a0, a2 = a0, a3 = a0;
        for (size_t t = 0; t < nt; t++) {
            const double *p = x[t] + c0;
            __m256d v = _mm256_broadcast_sd(s + t);
            a0 = _mm256_fmadd_pd(v, _mm256_loadu_pd(p), a0);
            a1 = _mm256_fmadd_pd(v, _mm256_loadu_pd(p + 4), a1);
            a2 = _mm256_fmadd_pd(v, _mm256_loadu_pd(p + 8), a2);
            a3 = _mm256_fmadd_pd(v, _mm256_loadu_pd(p + 12), a3);
        }
        _mm256_storeu_pd(out + c0, a0);
        _mm256_storeu_pd(out + c0 + 4, a1);
        _mm256_storeu_pd(out + c0 + 8, a2);
        _mm256_storeu_pd(out + c0 + 12, a3);
    }
    for (; c0 + 4 <= n; c0 += 4) {
        __m256d a0 = _mm256_setzero_pd();
        for (size_t t = 0; t < nt; t++)
            a0 = _mm256_fmadd_pd(_mm256_broadcast_sd(s + t), _mm256_loadu_pd(x[t] + c0), a0);
        _mm256_storeu_pd(out + c0, a0);
    }
    for (; c0 < n; c0++) {
        double acc = 0.0;
        for (size_t t = 0; t < nt; t++) {
            __m128d r = _mm_fmadd_sd(_mm_set_sd(s[t]), _mm_set_sd(x[t][c0]), _mm_set_sd(acc));
            acc = _mm_cvtsd_f64(r);
        }
        out[c0] = acc;
    }
}

/* AVX2 + FMA out[c] = Σ_t a[t][c]·b[t][c], blocked as sum_scaled_avx2. */
__attribute__((target("avx2,fma"))) static void
sum_products_avx2(size_t n, size_t nt, const double *const *a, const double *const *b,
                  double *out)
{
    size_t c0 = 0;
    for (; c0 + 16 <= n; c0 += 16) {
        __m256d a0 = _mm256_setzero_pd(), a1 = a0, a2 = a0, a3 = a0;
        for (size_t t = 0; t < nt; t++) {
            const double *p = a[t] + c0, *q = b[t] + c0;
            a0 = _mm256_fmadd_pd(_mm256_loadu_pd(p), _mm256_loadu_pd(q), a0);
            a1 = _mm256_fmadd_pd(_mm256_loadu_pd(p + 4), _mm256_loadu_pd(q + 4), a1);
            a2 = _mm256_fmadd_pd(_mm256_loadu_pd(p + 8), _mm256_loadu_pd(q + 8), a2);
            a3 = _mm256_fmadd_pd(_mm256_loadu_pd(p + 12), _mm256_loadu_pd(q + 12), a3);
        }
        _mm256_storeu_pd(out + c0, a0);
        _mm256_storeu_pd(out + c0 + 4, a1);
        _mm256_storeu_pd(out + c0 + 8, a2);
        _mm256_storeu_pd(out + c0 + 12, a3);
    }
    for (; c0 + 4 <= n; c0 += 4) {
        __m256d a0 = _mm256_setzero_pd();
        for (size_t t = 0; t < nt; t++)
            a0 = _mm256_fmadd_pd(_mm256_loadu_pd(a[t] + c0), _mm256_loadu_pd(b[t] + c0), a0);
        _mm256_storeu_pd(out + c0, a0);
    }
    for (; c0 < n; c0++) {
        double acc = 0.0;
        for (size_t t = 0; t < nt; t++) {
            __m128d r = _mm_fmadd_sd(_mm_set_sd(a[t][c0]), _mm_set_sd(b[t][c0]), _mm_set_sd(acc));
            acc = _mm_cvtsd_f64(r);
        }
        out[c0] = acc;
    }
}

/* AVX2 + FMA: four products sums sharing a[t], 8 doubles (two registers) of each at a time,
 * so a term costs 2 loads of a and 8 of b for 8 fused multiply-adds (16 loads unshared). */
__attribute__((target("avx2,fma"))) static void
sum_products4_avx2(size_t n, size_t nt, const double *const *a, const double *const *b,
                   double *const *out)
{
    const double *const *b0 = b, *const *b1 = b + nt, *const *b2 = b + 2 * nt,
                        *const *b3 = b + 3 * nt;
    size_t c0 = 0;
    for (; c0 + 8 <= n; c0 += 8) {
        __m256d z = _mm256_setzero_pd();
        __m256d s00 = z, s01 = z, s10 = z, s11 = z, s20 = z, s21 = z, s30 = z, s31 = z;
        for (size_t t = 0; t < nt; t++) {
            __m256d p0 = _mm256_loadu_pd(a[t] + c0), p1 = _mm256_loadu_pd(a[t] + c0 + 4);
            s00 = _mm256_fmadd_pd(p0, _mm256_loadu_pd(b0[t] + c0), s00);
            s01 = _mm256_fmadd_pd(p1, _mm256_loadu_pd(b0[t] + c0 + 4), s01);
            s10 = _mm256_fmadd_pd(p0, _mm256_loadu_pd(b1[t] + c0), s10);
            s11 = _mm256_fmadd_pd(p1, _mm256_loadu_pd(b1[t] + c0 + 4), s11);
            s20 = _mm256_fmadd_pd(p0, _mm256_loadu_pd(b2[t] + c0), s20);
            s21 = _mm256_fmadd_pd(p1, _mm256_loadu_pd(b2[t] + c0 + 4), s21);
            s30 = _mm256_fmadd_pd(p0, _mm256_loadu_pd(b3[t] + c0), s30);
            s31 = _mm256_fmadd_pd(p1, _mm256_loadu_pd(b3[t] + c0 + 4), s31);
        }
        _mm256_storeu_pd(out[0] + c0, s00), _mm256_storeu_pd(out[0] + c0 + 4, s01);
        _mm256_storeu_pd(out[1] + c0, s10), _mm256_storeu_pd(out[1] + c0 + 4, s11);
        _mm256_storeu_pd(out[2] + c0, s20), _mm256_storeu_pd(out[2] + c0 + 4, s21);
        _mm256_storeu_pd(out[3] + c0, s30), _mm256_storeu_pd(out[3] + c0 + 4, s31);
    }
    /* the tail of < 8 doubles, one output at a time (every element is fused alike) */
    for (unsigned o = 0; c0 < n && o < 4; o++) {
        double tmp[8] = {0};
        const double *const *bo = b + o * nt;
        for (size_t t = 0; t < nt; t++)
            for (size_t i = 0; c0 + i < n; i++)
                tmp[i] = _mm_cvtsd_f64(_mm_fmadd_sd(_mm_set_sd(a[t][c0 + i]),
                                                    _mm_set_sd(bo[t][c0 + i]), _mm_set_sd(tmp[i])));
        memcpy(out[o] + c0, tmp, (n - c0) * sizeof *tmp);
    }
}

#endif

void tw_fine_sum_scaled(int kernel, size_t n, size_t nt, const double *s,
                        const double *const *x, double *out)
{
#if defined(TW_FINE_HAVE_AVX2)
    if (kernel != TW_FINE_PORTABLE && tw_kernels_avx2_fma()) {
        sum_scaled_avx2(n, nt, s, x, out);
        return;
    }
#else
    (void)kernel;
#endif
    sum_scaled_portable(n, nt, s, x, out);
}

void tw_fine_sum_products(int kernel, size_t n, size_t nt, const double *const *a,
                          const double *const *b, double *out)
{
#if defined(TW_FINE_HAVE_AVX2)
    if (kernel != TW_FINE_PORTABLE && tw_kernels_avx2_fma()) {
        sum_products_avx2(n, nt, a, b, out);
        return;
    }
#else
    (void)kernel;
#endif
    sum_products_portable(n, nt, a, b, out);
}

void tw_fine_sum_products_shared(int kernel, size_t n, size_t nt, size_t no,
                                 const double *const *a, const double *const *b,
                                 double *const *out)
{
    size_t o = 0;
#if defined(TW_FINE_HAVE_AVX2)
    if (kernel != TW_FINE_PORTABLE && tw_kernels_avx2_fma())
        for (; o + 4 <= no; o += 4) sum_products4_avx2(n, nt, a, b + o * nt, out + o);
#endif
    for (; o < no; o++) tw_fine_sum_products(kernel, n, nt, a, b + o * nt, out[o]);
}

const char *tw_fine_kernel(void)
{
#if defined(TW_FINE_HAVE_AVX2)
    if (tw_kernels_avx2_fma()) return "avx2";
#endif
    return "portable";
}
