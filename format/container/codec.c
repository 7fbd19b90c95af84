/* codec.c — the container's checksum (XXH64, written from its published algorithm) and the
 * byte-shuffle / delta filters applied before zstd (docs/FORMAT.md §Checksum, §Filters). */
#include <stdint.h>
#include <string.h>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define TW_HAVE_AVX2_PATH 1
#endif

#include "format/common/kernels_internal.h"
#include "format/container/container_internal.h"

/* ---- XXH64 -------------------------------------------------------------------------- */

#define TW_P1 0x9E3779B185EBCA87ull
#define TW_P2 0xC2B2AE3D27D4EB4Full
#define TW_P3 0x165667B19E3779F9ull
#define TW_P4 0x85EBCA77C2B2AE63ull
#define TW_P5 0x27D4EB2F165667C5ull

/* Returns x rotated left by r bits (0 < r < 64). */
static inline uint64_t tw_rotl64(uint64_t x, int r) { return (x << r) | (x >> (64 - r)); }

/* Returns the little-endian u64 at p (unaligned). */
static inline uint64_t tw_rd64(const uint8_t *p)
{
    uint64_t v;
    memcpy(&v, p, 8);
    if (!tw_host_little_endian()) v = __builtin_bswap64(v);
    return v;
}

/* Returns the little-endian u32 at p (unaligned). */
static inline uint32_t tw_rd32(const uint8_t *p)
{
    uint32_t v;
    memcpy(&v, p, 4);
    if (!tw_host_little_endian()) v = __builtin_bswap32(v);
    return v;
}

/* One accumulator round: returns acc after absorbing one 8-byte lane. */
static inline uint64_t tw_xxh_round(uint64_t acc, uint64_t lane)
{
    acc += lane * TW_P2;
    acc = tw_rotl64(acc, 31);
    return acc * TW_P1;
}

/* Folds accumulator v into the hash h. */
static inline uint64_t tw_xxh_merge(uint64_t h, uint64_t v)
{
    h ^= tw_xxh_round(0, v);
    return h * TW_P1 + TW_P4;
}

/* Returns XXH64(data, n, seed 0). */
uint64_t tw_hash64(const void *data, size_t n)
{
    const uint8_t *p = data;
    const uint8_t *end = p + n;
    uint64_t h;
    if (n >= 32) {
        uint64_t v1 = TW_P1 + TW_P2, v2 = TW_P2, v3 = 0, v4 = (uint64_t)0 - TW_P1;
        const uint8_t *limit = end - 32;
        do {
            v1 = tw_xxh_round(v1, tw_rd64(p));
            v2 = tw_xxh_round(v2, tw_rd64(p + 8));
            v3 = tw_xxh_round(v3, tw_rd64(p + 16));
            v4 = tw_xxh_round(v4, tw_rd64(p + 24));
            p += 32;
        } while (p <= limit);
        h = tw_rotl64(v1, 1) + tw_rotl64(v2, 7) + tw_rotl64(v3, 12) + tw_rotl64(v4, 18);
        h = tw_xxh_merge(h, v1);
        h = tw_xxh_merge(h, v2);
        h = tw_xxh_merge(h, v3);
        h = tw_xxh_merge(h, v4);
    } else {
        h = TW_P5;
    }
    h += (uint64_t)n;
    while (end - p >= 8) {
        h ^= tw_xxh_round(0, tw_rd64(p));
        h = tw_rotl64(h, 27) * TW_P1 + TW_P4;
        p += 8;
    }
    if (end - p >= 4) {
        h ^= (uint64_t)tw_rd32(p) * TW_P1;
        h = tw_rotl64(h, 23) * TW_P2 + TW_P3;
        p += 4;
    }
    while (p < end) {
        h ^= (uint64_t)(*p) * TW_P5;
        h = tw_rotl64(h, 11) * TW_P1;
        p++;
    }
    h ^= h >> 33;
    h *= TW_P2;
    h ^= h >> 29;
    h *= TW_P3;
    h ^= h >> 32;
    return h;
}

/* ---- byte shuffle ------------------------------------------------------------------- */

/* Writes byte planes of n elements of `size` bytes; specialised for 4 and 8. */
void tw_shuffle(uint8_t *dst, const uint8_t *src, size_t n, size_t size)
{
    if (size == 4) {
        uint8_t *d0 = dst, *d1 = dst + n, *d2 = dst + 2 * n, *d3 = dst + 3 * n;
        for (size_t i = 0; i < n; i++) {
            const uint8_t *s = src + 4 * i;
            d0[i] = s[0]; d1[i] = s[1]; d2[i] = s[2]; d3[i] = s[3];
        }
        return;
    }
    for (size_t b = 0; b < size; b++) {
        uint8_t *d = dst + b * n;
        const uint8_t *s = src + b;
        for (size_t i = 0; i < n; i++) d[i] = s[i * size];
    }
}

/* Gathers one element of 8 byte planes (plane stride n) at position i. */
static inline uint64_t tw_gather8(const uint8_t *src, size_t n, size_t i)
{
    return (uint64_t)src[i] | ((uint64_t)src[n + i] << 8) | ((uint64_t)src[2 * n + i] << 16) |
           ((uint64_t)src[3 * n + i] << 24) | ((uint64_t)src[4 * n + i] << 32) |
           ((uint64_t)src[5 * n + i] << 40) | ((uint64_t)src[6 * n + i] << 48) |
           ((uint64_t)src[7 * n + i] << 56);
}

/* Gathers one element of 4 byte planes (plane stride n) at position i. */
static inline uint32_t tw_gather4(const uint8_t *src, size_t n, size_t i)
{
    return (uint32_t)src[i] | ((uint32_t)src[n + i] << 8) | ((uint32_t)src[2 * n + i] << 16) |
           ((uint32_t)src[3 * n + i] << 24);
}

/* Which unshuffle kernels may run: 0 the widest available, 1 scalar only, 2 up to AVX2.  Set
 * by tests and benchmarks before any decoding starts (not synchronised). */
static int tw_kernel_cap;

/* Caps the kernels; see container_internal.h. */
void tw_shuffle_set_kernel(int which) { tw_kernel_cap = which; }

/* Returns 1 when only the scalar loops may run: capped to 1, or TW_KERNELS=portable
 * (format/common/kernels_internal.h). */
static int tw_scalar_only(void) { return tw_kernel_cap == 1 || tw_kernels_portable(); }

#if defined(__SSE2__)
/* SSE2 kernels: 16 elements per step; interleaving byte planes with unpack instructions
 * (bytes, then 16-bit, then 32-bit pairs) yields 16 little-endian elements.  With `delta`
 * the running sum is taken in-register.  Return the number of elements done (multiple of 16). */
static size_t tw_unshuffle4_sse2(uint8_t *dst, const uint8_t *src, size_t n, int delta)
{
    const uint8_t *p0 = src, *p1 = src + n, *p2 = src + 2 * n, *p3 = src + 3 * n;
    __m128i carry = _mm_setzero_si128();
    size_t i = 0;
    for (; i + 16 <= n; i += 16) {
        __m128i a = _mm_loadu_si128((const __m128i *)(const void *)(p0 + i));
        __m128i b = _mm_loadu_si128((const __m128i *)(const void *)(p1 + i));
        __m128i c = _mm_loadu_si128((const __m128i *)(const void *)(p2 + i));
        __m128i d = _mm_loadu_si128((const __m128i *)(const void *)(p3 + i));
        __m128i ab0 = _mm_unpacklo_epi8(a, b), ab1 = _mm_unpackhi_epi8(a, b);
        __m128i cd0 = _mm_unpacklo_epi8(c, d), cd1 = _mm_unpackhi_epi8(c, d);
        __m128i o[4] = {_mm_unpacklo_epi16(ab0, cd0), _mm_unpackhi_epi16(ab0, cd0),
                        _mm_unpacklo_epi16(ab1, cd1), _mm_unpackhi_epi16(ab1, cd1)};
        for (int q = 0; q < 4; q++) {
            __m128i x = o[q];
            if (delta) {
                x = _mm_add_epi32(x, _mm_slli_si128(x, 4));
                x = _mm_add_epi32(x, _mm_slli_si128(x, 8));
                x = _mm_add_epi32(x, carry);
                carry = _mm_shuffle_epi32(x, 0xFF);
            }
            _mm_storeu_si128((__m128i *)(void *)(dst + 4 * i + 16 * q), x);
        }
    }
    return i;
}

#if defined(TW_HAVE_AVX2_PATH)
/* AVX2 version of tw_unshuffle4_sse2 for 32 elements per step (runtime-dispatched): the
 * unpacks work inside 128-bit lanes, so a final cross-lane permute restores the order, and
 * the running sum adds lane 0's total to lane 1. */
__attribute__((target("avx2"))) static size_t tw_unshuffle4_avx2(uint8_t *dst, const uint8_t *src,
                                                                  size_t n, int delta)
{
    const uint8_t *p0 = src, *p1 = src + n, *p2 = src + 2 * n, *p3 = src + 3 * n;
    __m256i carry = _mm256_setzero_si256();
    const __m256i last = _mm256_set1_epi32(7);
    size_t i = 0;
    for (; i + 32 <= n; i += 32) {
        __m256i a = _mm256_loadu_si256((const __m256i *)(const void *)(p0 + i));
        __m256i b = _mm256_loadu_si256((const __m256i *)(const void *)(p1 + i));
        __m256i c = _mm256_loadu_si256((const __m256i *)(const void *)(p2 + i));
        __m256i d = _mm256_loadu_si256((const __m256i *)(const void *)(p3 + i));
        __m256i ab0 = _mm256_unpacklo_epi8(a, b), ab1 = _mm256_unpackhi_epi8(a, b);
        __m256i cd0 = _mm256_unpacklo_epi8(c, d), cd1 = _mm256_unpackhi_epi8(c, d);
        __m256i o0 = _mm256_unpacklo_epi16(ab0, cd0), o1 = _mm256_unpackhi_epi16(ab0, cd0);
        __m256i o2 = _mm256_unpacklo_epi16(ab1, cd1), o3 = _mm256_unpackhi_epi16(ab1, cd1);
        __m256i r[4] = {_mm256_permute2x128_si256(o0, o1, 0x20), _mm256_permute2x128_si256(o2, o3, 0x20),
                        _mm256_permute2x128_si256(o0, o1, 0x31), _mm256_permute2x128_si256(o2, o3, 0x31)};
        for (int q = 0; q < 4; q++) {
            __m256i x = r[q];
            if (delta) {
                x = _mm256_add_epi32(x, _mm256_slli_si256(x, 4));
                x = _mm256_add_epi32(x, _mm256_slli_si256(x, 8));
                __m256i lo = _mm256_permute2x128_si256(x, x, 0x08); /* lane1 = lane0, lane0 = 0 */
                x = _mm256_add_epi32(x, _mm256_shuffle_epi32(lo, 0xFF));
                x = _mm256_add_epi32(x, carry);
                carry = _mm256_permutevar8x32_epi32(x, last);
            }
            _mm256_storeu_si256((__m256i *)(void *)(dst + 4 * i + 32 * q), x);
        }
    }
    return i;
}

/* Returns 1 when the CPU runs AVX2 (checked once). */
static int tw_have_avx2(void)
{
    static int cached = -1;
    if (cached < 0) cached = __builtin_cpu_supports("avx2") ? 1 : 0;
    return cached;
}
#endif

/* Unshuffles (optionally with running sum) a prefix of the 4-byte elements with the widest
 * available kernel; returns how many were done (the caller finishes the tail, carrying the
 * running sum from the last element written). */
static size_t tw_unshuffle4_fast(uint8_t *dst, const uint8_t *src, size_t n, int delta)
{
    if (tw_scalar_only()) return 0;
    if (tw_kernel_cap == 0 && tw_have_avx512vbmi()) return tw_unshuffle4_avx512(dst, src, n, delta);
#if defined(TW_HAVE_AVX2_PATH)
    if (tw_have_avx2()) return tw_unshuffle4_avx2(dst, src, n, delta);
#endif
    return tw_unshuffle4_sse2(dst, src, n, delta);
}

/* The 8-byte counterpart of tw_unshuffle4_sse2. */
static size_t tw_unshuffle8_sse2(uint8_t *dst, const uint8_t *src, size_t n, int delta)
{
    __m128i carry = _mm_setzero_si128();
    size_t i = 0;
    for (; i + 16 <= n; i += 16) {
        __m128i v[8];
        for (int b = 0; b < 8; b++)
            v[b] = _mm_loadu_si128((const __m128i *)(const void *)(src + (size_t)b * n + i));
        __m128i p[8], w[8];
        for (int b = 0; b < 4; b++) {
            p[2 * b] = _mm_unpacklo_epi8(v[2 * b], v[2 * b + 1]);
            p[2 * b + 1] = _mm_unpackhi_epi8(v[2 * b], v[2 * b + 1]);
        }
        /* w[0..3]: bytes 0-3 of elements 0-3, 4-7, 8-11, 12-15; w[4..7]: bytes 4-7 */
        w[0] = _mm_unpacklo_epi16(p[0], p[2]), w[1] = _mm_unpackhi_epi16(p[0], p[2]);
        w[2] = _mm_unpacklo_epi16(p[1], p[3]), w[3] = _mm_unpackhi_epi16(p[1], p[3]);
        w[4] = _mm_unpacklo_epi16(p[4], p[6]), w[5] = _mm_unpackhi_epi16(p[4], p[6]);
        w[6] = _mm_unpacklo_epi16(p[5], p[7]), w[7] = _mm_unpackhi_epi16(p[5], p[7]);
        for (int q = 0; q < 4; q++) {
            __m128i x[2] = {_mm_unpacklo_epi32(w[q], w[4 + q]), _mm_unpackhi_epi32(w[q], w[4 + q])};
            for (int r = 0; r < 2; r++) {
                __m128i y = x[r];
                if (delta) {
                    y = _mm_add_epi64(y, _mm_slli_si128(y, 8));
                    y = _mm_add_epi64(y, carry);
                    carry = _mm_unpackhi_epi64(y, y);
                }
                _mm_storeu_si128((__m128i *)(void *)(dst + 8 * i + 32 * q + 16 * r), y);
            }
        }
    }
    return i;
}
#endif

#if defined(__SSE2__)
/* Unshuffles a prefix of the 8-byte elements with the widest kernel the cap allows; returns
 * how many were done (the caller finishes the tail). */
static size_t tw_unshuffle8_fast(uint8_t *dst, const uint8_t *src, size_t n)
{
    if (tw_scalar_only()) return 0;
    if (tw_kernel_cap == 0 && tw_have_avx512vbmi()) {
        size_t done = tw_unshuffle8_avx512(dst, src, n);
        /* the 16-element kernel cannot start mid-way (its planes have stride n), so a tail
         * under 64 elements is left to the caller's scalar loop */
        return done ? done : tw_unshuffle8_sse2(dst, src, n, 0);
    }
    return tw_unshuffle8_sse2(dst, src, n, 0);
}
#endif

/* Inverse of tw_shuffle; the 4- and 8-byte cases assemble little-endian words. */
void tw_unshuffle(uint8_t *dst, const uint8_t *src, size_t n, size_t size)
{
#if defined(__SSE2__)
    if ((size == 4 || size == 8) && tw_host_little_endian()) {
        size_t done = size == 4 ? tw_unshuffle4_fast(dst, src, n, 0)
                                : tw_unshuffle8_fast(dst, src, n);
        for (size_t i = done; i < n; i++) {
            if (size == 4) {
                uint32_t v = tw_gather4(src, n, i);
                memcpy(dst + 4 * i, &v, 4);
            } else {
                uint64_t v = tw_gather8(src, n, i);
                memcpy(dst + 8 * i, &v, 8);
            }
        }
        return;
    }
#endif
    if (size == 8 && tw_host_little_endian()) {
        for (size_t i = 0; i < n; i++) {
            uint64_t v = tw_gather8(src, n, i);
            memcpy(dst + 8 * i, &v, 8);
        }
        return;
    }
    if (size == 4 && tw_host_little_endian()) {
        for (size_t i = 0; i < n; i++) {
            uint32_t v = tw_gather4(src, n, i);
            memcpy(dst + 4 * i, &v, 4);
        }
        return;
    }
    for (size_t b = 0; b < size; b++) {
        const uint8_t *s = src + b * n;
        uint8_t *d = dst + b;
        for (size_t i = 0; i < n; i++) d[i * size] = s[i];
    }
}

/* Loads element i (size 2, 4 or 8 bytes, little-endian) of src as u64. */
static inline uint64_t tw_load_elem(const uint8_t *src, size_t i, size_t size)
{
    uint64_t v = 0;
    for (size_t b = 0; b < size; b++) v |= (uint64_t)src[i * size + b] << (8 * b);
    return v;
}

/* Differences then shuffle; see container_internal.h. */
void tw_delta_shuffle(uint8_t *dst, const uint8_t *src, size_t n, size_t size)
{
    uint64_t mask = size == 8 ? UINT64_MAX : (((uint64_t)1 << (8 * size)) - 1);
    uint64_t prev = 0;
    for (size_t i = 0; i < n; i++) {
        uint64_t v = tw_load_elem(src, i, size);
        uint64_t d = (v - prev) & mask;
        prev = v;
        for (size_t b = 0; b < size; b++) dst[b * n + i] = (uint8_t)(d >> (8 * b));
    }
}

/* Unshuffle fused with the running sum; see container_internal.h. */
void tw_unshuffle_undelta(uint8_t *dst, const uint8_t *src, size_t n, size_t size)
{
    if (size == 4 && tw_host_little_endian()) {
        uint32_t acc = 0;
        size_t i = 0;
#if defined(__SSE2__)
        i = tw_unshuffle4_fast(dst, src, n, 1);
        if (i) memcpy(&acc, dst + 4 * (i - 1), 4);
#endif
        for (; i < n; i++) {
            acc += tw_gather4(src, n, i);
            memcpy(dst + 4 * i, &acc, 4);
        }
        return;
    }
    if (size == 8 && tw_host_little_endian()) {
        uint64_t acc = 0;
        size_t i = 0;
#if defined(__SSE2__)
        i = tw_scalar_only() ? 0 : tw_unshuffle8_sse2(dst, src, n, 1);
        if (i) memcpy(&acc, dst + 8 * (i - 1), 8);
#endif
        for (; i < n; i++) {
            acc += tw_gather8(src, n, i);
            memcpy(dst + 8 * i, &acc, 8);
        }
        return;
    }
    uint64_t mask = size == 8 ? UINT64_MAX : (((uint64_t)1 << (8 * size)) - 1);
    uint64_t acc = 0;
    for (size_t i = 0; i < n; i++) {
        uint64_t d = 0;
        for (size_t b = 0; b < size; b++) d |= (uint64_t)src[b * n + i] << (8 * b);
        acc = (acc + d) & mask;
        for (size_t b = 0; b < size; b++) dst[i * size + b] = (uint8_t)(acc >> (8 * b));
    }
}

/* ---- element types ------------------------------------------------------------------ */

/* Returns the element size of t, or 0 when unknown. */
size_t tw_elem_size(tw_elem_type t)
{
    switch (t) {
    case TW_ELEM_U8: return 1;
    case TW_ELEM_U16: return 2;
    case TW_ELEM_U32: return 4;
    case TW_ELEM_U64: return 8;
    case TW_ELEM_F32: return 4;
    case TW_ELEM_F64: return 8;
    default: return 0;
    }
}

/* Returns a static name of t. */
const char *tw_elem_type_name(tw_elem_type t)
{
    switch (t) {
    case TW_ELEM_U8: return "u8";
    case TW_ELEM_U16: return "u16";
    case TW_ELEM_U32: return "u32";
    case TW_ELEM_U64: return "u64";
    case TW_ELEM_F32: return "f32";
    case TW_ELEM_F64: return "f64";
    default: return "?";
    }
}
