/* shuffle_avx512.c — AVX-512 kernels that undo the 4-byte byte shuffle, optionally fused
 * with the running sum of the delta filter (docs/FORMAT.md §Filters).  codec.c calls them when
 * the CPU has AVX-512 F/BW/VBMI (checked at run time) and finishes the tail itself.
 *
 * Why: decoding a block is zstd followed by this unshuffle, and on well compressed tensor
 * streams zstd runs at 6–9 GB/s, so an unshuffle at ~20–25 GB/s (the AVX2 kernel) costs a
 * quarter of the decode.  What measured fastest on the 512 KiB streams of a tensor (the
 * bench_container numbers in docs/RESULTS.md):
 *   - plain unshuffle: in-lane unpacks (bytes, then 16-bit words) and each 128-bit lane stored
 *     where it belongs, with the output lines prefetched for writing: the loop is bound by
 *     moving bytes through L2, not by the shuffle port;
 *   - running sum: two-source byte permutes (vpermt2b) lay element 4j + t into lane j of
 *     vector t, so the sums inside each group of four are vertical adds, one in-vector running
 *     sum over the 16 group totals gives every group's offset, and a 4×4 interleave of 32-bit
 *     lanes restores element order; the carry into the next 64 elements is one add. */
#include <stddef.h>
#include <stdint.h>

#include "format/container/container_internal.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>

#ifndef TW_PREFETCH_W
#define TW_PREFETCH_W 1024
#endif
#define TW_AVX512_TARGET __attribute__((target("avx512f,avx512bw,avx512vbmi")))

/* Fills the permute index of the running-sum kernel for word group p (0 or 1): after the
 * 16-bit unpacks, vector t (= 2p + h) holds element 4j + t in lane j (j = 0..15), i.e. word
 * m = 8L + 4h + k holds element 4(4L + k) + 2p + h. */
static void tw_avx512_index_strided(uint8_t idx[64], unsigned p)
{
    for (unsigned L = 0; L < 4; L++)
        for (unsigned h = 0; h < 2; h++)
            for (unsigned k = 0; k < 4; k++) {
                unsigned m = 8 * L + 4 * h + k, e = 4 * (4 * L + k) + 2 * p + h;
                idx[2 * m] = (uint8_t)e;
                idx[2 * m + 1] = (uint8_t)(64 + e);
            }
}

/* Returns the in-vector inclusive running sum of the 16 u32 lanes of x. */
TW_AVX512_TARGET static inline __m512i tw_avx512_prefix16(__m512i x)
{
    x = _mm512_add_epi32(x, _mm512_slli_epi64(x, 32));          /* pairs */
    x = _mm512_add_epi32(x, _mm512_maskz_shuffle_epi32((__mmask16)0xCCCC, x, (_MM_PERM_ENUM)0x50));
    const __m512i i3 = _mm512_set_epi32(11, 11, 11, 11, 0, 0, 0, 0, 3, 3, 3, 3, 0, 0, 0, 0);
    x = _mm512_add_epi32(x, _mm512_maskz_permutexvar_epi32((__mmask16)0xF0F0, i3, x));
    const __m512i i7 = _mm512_set_epi32(7, 7, 7, 7, 7, 7, 7, 7, 0, 0, 0, 0, 0, 0, 0, 0);
    return _mm512_add_epi32(x, _mm512_maskz_permutexvar_epi32((__mmask16)0xFF00, i7, x));
}

/* The running-sum kernel: the byte permutes place element 4j + t in lane j of vector R_t, so
 * the sums within each group of four are three vertical adds (no shuffles), one in-vector
 * running sum over the 16 group totals gives every group's offset, and a 4×4 interleave of
 * 32-bit lanes (four two-source permutes and four 64-bit unpacks) restores element order.
 * 20 shuffles per 64 elements instead of 24. */
TW_AVX512_TARGET static size_t tw_undelta4_avx512(uint8_t *dst, const uint8_t *src, size_t n)
{
    uint8_t b0[64], b1[64];
    tw_avx512_index_strided(b0, 0);
    tw_avx512_index_strided(b1, 1);
    const __m512i i0 = _mm512_loadu_si512(b0), i1 = _mm512_loadu_si512(b1);
    /* G_{p}: 64-bit word 2L + h = (F_{2c}[j], F_{2c+1}[j]) with j = 4h + L (out 0/1) or
     * 8 + 4h + L (out 2/3); the unpacks then take word 2L (out 2p') and 2L + 1 (out 2p'+1) */
    uint32_t g[2][16];
    for (unsigned L = 0; L < 4; L++)
        for (unsigned h = 0; h < 2; h++)
            for (unsigned half = 0; half < 2; half++) {
                unsigned j = 8 * half + 4 * h + L, w = 2 * L + h;
                g[half][2 * w] = j;           /* from the first source (F_{2c}) */
                g[half][2 * w + 1] = 16 + j;  /* from the second (F_{2c+1}) */
            }
    const __m512i g0 = _mm512_loadu_si512(g[0]), g1 = _mm512_loadu_si512(g[1]);
    const __m512i last = _mm512_set1_epi32(15);
    const uint8_t *p0 = src, *p1 = src + n, *p2 = src + 2 * n, *p3 = src + 3 * n;
    __m512i carry = _mm512_setzero_si512();
    size_t i = 0;
    for (; i + 64 <= n; i += 64) {
        for (int q = 0; q < 4; q++) __builtin_prefetch(dst + 4 * i + TW_PREFETCH_W + 64 * q, 1, 3);
        __m512i a = _mm512_loadu_si512(p0 + i), b = _mm512_loadu_si512(p1 + i);
        __m512i c = _mm512_loadu_si512(p2 + i), d = _mm512_loadu_si512(p3 + i);
        __m512i x0 = _mm512_permutex2var_epi8(a, i0, b), x1 = _mm512_permutex2var_epi8(a, i1, b);
        __m512i y0 = _mm512_permutex2var_epi8(c, i0, d), y1 = _mm512_permutex2var_epi8(c, i1, d);
        __m512i r0 = _mm512_unpacklo_epi16(x0, y0), r1 = _mm512_unpackhi_epi16(x0, y0);
        __m512i r2 = _mm512_unpacklo_epi16(x1, y1), r3 = _mm512_unpackhi_epi16(x1, y1);
        __m512i s1 = _mm512_add_epi32(r0, r1), s2 = _mm512_add_epi32(s1, r2);
        __m512i s3 = _mm512_add_epi32(s2, r3);             /* group totals */
        __m512i incl = tw_avx512_prefix16(s3);
        __m512i off = _mm512_add_epi32(_mm512_sub_epi32(incl, s3), carry);
        carry = _mm512_add_epi32(carry, _mm512_permutexvar_epi32(last, incl));
        __m512i f0 = _mm512_add_epi32(r0, off), f1 = _mm512_add_epi32(s1, off);
        __m512i f2 = _mm512_add_epi32(s2, off), f3 = _mm512_add_epi32(s3, off);
        __m512i a0 = _mm512_permutex2var_epi32(f0, g0, f1), a1 = _mm512_permutex2var_epi32(f0, g1, f1);
        __m512i c0 = _mm512_permutex2var_epi32(f2, g0, f3), c1 = _mm512_permutex2var_epi32(f2, g1, f3);
        uint8_t *out = dst + 4 * i;
        _mm512_storeu_si512(out, _mm512_unpacklo_epi64(a0, c0));
        _mm512_storeu_si512(out + 64, _mm512_unpackhi_epi64(a0, c0));
        _mm512_storeu_si512(out + 128, _mm512_unpacklo_epi64(a1, c1));
        _mm512_storeu_si512(out + 192, _mm512_unpackhi_epi64(a1, c1));
    }
    return i;
}

/* Stores the four 128-bit lanes of each of o[0..3] so that lane L of o[q] lands at
 * out + 64L + 16q: the element order the in-lane unpacks produce. */
TW_AVX512_TARGET static inline void tw_avx512_store_lanes(uint8_t *out, const __m512i o[4])
{
    for (int q = 0; q < 4; q++) {
        _mm_storeu_si128((__m128i *)(void *)(out + 16 * q), _mm512_castsi512_si128(o[q]));
        _mm_storeu_si128((__m128i *)(void *)(out + 64 + 16 * q), _mm512_extracti32x4_epi32(o[q], 1));
        _mm_storeu_si128((__m128i *)(void *)(out + 128 + 16 * q), _mm512_extracti32x4_epi32(o[q], 2));
        _mm_storeu_si128((__m128i *)(void *)(out + 192 + 16 * q), _mm512_extracti32x4_epi32(o[q], 3));
    }
}

/* Unshuffles the first multiple-of-64 elements of n 4-byte elements (planes of stride n at
 * src) into dst; with delta, dst gets the running sum (mod 2^32) instead.  Returns the count
 * done.  The plain unshuffle uses in-lane unpacks (bytes, then 16-bit words) and stores each
 * 128-bit lane where it belongs: 8 shuffles and 16 narrow stores per 64 elements, which
 * measured faster from L2 than any permute-based order (the stores do not use the shuffle
 * port, and decoding is bound by moving the bytes once the block exceeds L1). */
TW_AVX512_TARGET size_t tw_unshuffle4_avx512(uint8_t *dst, const uint8_t *src, size_t n,
                                             int delta)
{
    if (delta) return tw_undelta4_avx512(dst, src, n);
    const uint8_t *p0 = src, *p1 = src + n, *p2 = src + 2 * n, *p3 = src + 3 * n;
    size_t i = 0;
    for (; i + 64 <= n; i += 64) {
        for (int q = 0; q < 4; q++) __builtin_prefetch(dst + 4 * i + TW_PREFETCH_W + 64 * q, 1, 3);
        __m512i a = _mm512_loadu_si512(p0 + i), b = _mm512_loadu_si512(p1 + i);
        __m512i c = _mm512_loadu_si512(p2 + i), d = _mm512_loadu_si512(p3 + i);
        __m512i ab0 = _mm512_unpacklo_epi8(a, b), ab1 = _mm512_unpackhi_epi8(a, b);
        __m512i cd0 = _mm512_unpacklo_epi8(c, d), cd1 = _mm512_unpackhi_epi8(c, d);
        __m512i o[4] = {_mm512_unpacklo_epi16(ab0, cd0), _mm512_unpackhi_epi16(ab0, cd0),
                        _mm512_unpacklo_epi16(ab1, cd1), _mm512_unpackhi_epi16(ab1, cd1)};
        tw_avx512_store_lanes(dst + 4 * i, o);
    }
    return i;
}

/* Unshuffles the first multiple-of-64 elements of n 8-byte elements (planes of stride n at
 * src) into dst; returns the count done.  The SSE2 kernel's three unpack stages (bytes,
 * 16-bit words, 32-bit words) run on all four 128-bit lanes at once: lane L of each result
 * is the 16-byte piece the 16-element kernel would store for elements 16L..16L+15, so it is
 * stored there (24 shuffles and 32 narrow stores per 64 elements). */
TW_AVX512_TARGET size_t tw_unshuffle8_avx512(uint8_t *dst, const uint8_t *src, size_t n)
{
    size_t i = 0;
    for (; i + 64 <= n; i += 64) {
        __m512i v[8], p[8], w[8];
        for (int b = 0; b < 8; b++) v[b] = _mm512_loadu_si512(src + (size_t)b * n + i);
        for (int b = 0; b < 4; b++) {
            p[2 * b] = _mm512_unpacklo_epi8(v[2 * b], v[2 * b + 1]);
            p[2 * b + 1] = _mm512_unpackhi_epi8(v[2 * b], v[2 * b + 1]);
        }
        /* w[0..3]: bytes 0-3 of elements 4q..4q+3 of each lane; w[4..7]: bytes 4-7 */
        w[0] = _mm512_unpacklo_epi16(p[0], p[2]), w[1] = _mm512_unpackhi_epi16(p[0], p[2]);
        w[2] = _mm512_unpacklo_epi16(p[1], p[3]), w[3] = _mm512_unpackhi_epi16(p[1], p[3]);
        w[4] = _mm512_unpacklo_epi16(p[4], p[6]), w[5] = _mm512_unpackhi_epi16(p[4], p[6]);
        w[6] = _mm512_unpacklo_epi16(p[5], p[7]), w[7] = _mm512_unpackhi_epi16(p[5], p[7]);
        uint8_t *out = dst + 8 * i;
        for (int q = 0; q < 4; q++) {
            __m512i x[2] = {_mm512_unpacklo_epi32(w[q], w[4 + q]),
                            _mm512_unpackhi_epi32(w[q], w[4 + q])};
            for (int r = 0; r < 2; r++) {
                uint8_t *o = out + 32 * q + 16 * r;
                _mm_storeu_si128((__m128i *)(void *)o, _mm512_castsi512_si128(x[r]));
                _mm_storeu_si128((__m128i *)(void *)(o + 128), _mm512_extracti32x4_epi32(x[r], 1));
                _mm_storeu_si128((__m128i *)(void *)(o + 256), _mm512_extracti32x4_epi32(x[r], 2));
                _mm_storeu_si128((__m128i *)(void *)(o + 384), _mm512_extracti32x4_epi32(x[r], 3));
            }
        }
    }
    return i;
}

/* Returns 1 when the CPU runs the AVX-512 F/BW/VBMI instructions used here (checked once). */
int tw_have_avx512vbmi(void)
{
    static int cached = -1;
    if (cached < 0)
        cached = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
                 __builtin_cpu_supports("avx512vbmi");
    return cached;
}
#else
/* Portable stand-ins: no AVX-512 path on this compiler/architecture. */
size_t tw_unshuffle4_avx512(uint8_t *dst, const uint8_t *src, size_t n, int delta)
{
    (void)dst, (void)src, (void)n, (void)delta;
    return 0;
}

/* Portable stand-in: never called (tw_have_avx512vbmi is 0 here). */
size_t tw_unshuffle8_avx512(uint8_t *dst, const uint8_t *src, size_t n)
{
    (void)dst, (void)src, (void)n;
    return 0;
}

/* Returns 0: the kernel above is never available here. */
int tw_have_avx512vbmi(void) { return 0; }
#endif
