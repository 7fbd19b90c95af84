/* container_internal.h — byte layout constants of the triwave container (docs/FORMAT.md),
 * little-endian helpers, the byte-shuffle/delta filters and the writer's zero-copy entry
 * point used by the tensor writer.  Private to format/.
 *
 * Layout invariants (checked by the reader, kept by the writer):
 *   1. The header is TW_CT_HEADER_SIZE bytes at offset 0; its last 8 bytes hash the rest.
 *   2. Blocks follow in write order, each at a 64-aligned offset, the first at 128, each next
 *      one at align64(end of the previous); gaps are zero bytes (no holes, no overlaps).
 *   3. The metadata section starts at align64(end of the last block), the table of contents
 *      at align64(end of metadata); the file ends exactly at the end of the table.
 *   4. Table entries are sorted strictly by (kind, key); reserved bytes are zero.
 *   5. A raw block stores exactly count·elem_size bytes; a zstd block is one frame whose
 *      declared content size is count·elem_size. */
#ifndef TW_CONTAINER_INTERNAL_H
#define TW_CONTAINER_INTERNAL_H

#include <stdint.h>
#include <string.h>

#include "triwave/container.h"

#define TW_CT_MAGIC "\x89TWV\r\n\x1a\n" /* 8 bytes */
#define TW_CT_HEADER_SIZE 128u
#define TW_CT_ALIGN 64u
#define TW_CT_TOC_ENTRY_SIZE 64u
#define TW_CT_META_ENTRY_HEAD 16u

/* Header field offsets. */
enum {
    TW_CT_H_MAGIC = 0,
    TW_CT_H_MAJOR = 8,
    TW_CT_H_MINOR = 10,
    TW_CT_H_HEADER_SIZE = 12,
    TW_CT_H_FILE_KIND = 16,
    TW_CT_H_FLAGS_REQUIRED = 20,
    TW_CT_H_FLAGS_OPTIONAL = 24,
    TW_CT_H_ALIGNMENT = 28,
    TW_CT_H_FILE_SIZE = 32,
    TW_CT_H_BLOCK_COUNT = 40,
    TW_CT_H_TOC_OFFSET = 48,
    TW_CT_H_META_OFFSET = 56,
    TW_CT_H_META_SIZE = 64,
    TW_CT_H_TOC_HASH = 72,
    TW_CT_H_META_HASH = 80,
    TW_CT_H_RESERVED = 88, /* 32 zero bytes */
    TW_CT_H_HEADER_HASH = 120
};

/* Table-of-contents entry field offsets. */
enum {
    TW_CT_T_KIND = 0,
    TW_CT_T_ELEM = 2,
    TW_CT_T_CODEC = 3,
    TW_CT_T_FILTER = 4,
    TW_CT_T_RESERVED0 = 5, /* 3 zero bytes */
    TW_CT_T_KEY = 8,
    TW_CT_T_OFFSET = 16,
    TW_CT_T_STORED = 24,
    TW_CT_T_COUNT = 32,
    TW_CT_T_HASH = 40,
    TW_CT_T_RESERVED1 = 48 /* 16 zero bytes */
};

/* Stores v little-endian at p. */
static inline void tw_put16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static inline void tw_put32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
}
static inline void tw_put64(uint8_t *p, uint64_t v)
{
    for (int i = 0; i < 8; i++) p[i] = (uint8_t)(v >> (8 * i));
}
/* Loads a little-endian value from p. */
static inline uint16_t tw_get16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static inline uint32_t tw_get32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static inline uint64_t tw_get64(const uint8_t *p)
{
    return (uint64_t)tw_get32(p) | ((uint64_t)tw_get32(p + 4) << 32);
}

/* Returns x rounded up to a multiple of 64, or UINT64_MAX on overflow. */
static inline uint64_t tw_align64(uint64_t x)
{
    return x > UINT64_MAX - 63 ? UINT64_MAX : (x + 63) & ~(uint64_t)63;
}

/* Sets *r = a * b and returns 0, or returns 1 on overflow. */
static inline int tw_mul_overflow(uint64_t a, uint64_t b, uint64_t *r)
{
    return __builtin_mul_overflow(a, b, r);
}
/* Sets *r = a + b and returns 0, or returns 1 on overflow. */
static inline int tw_add_overflow(uint64_t a, uint64_t b, uint64_t *r)
{
    return __builtin_add_overflow(a, b, r);
}

/* Returns 1 when the host is little-endian (the only layout borrowed views support). */
static inline int tw_host_little_endian(void)
{
    const uint16_t one = 1;
    uint8_t b;
    memcpy(&b, &one, 1);
    return b == 1;
}

/* Writes the byte planes of n elements of `size` bytes from src to dst (dst != src). */
void tw_shuffle(uint8_t *dst, const uint8_t *src, size_t n, size_t size);

/* Inverse of tw_shuffle. */
void tw_unshuffle(uint8_t *dst, const uint8_t *src, size_t n, size_t size);

/* Replaces n unsigned elements of `size` (2, 4 or 8) bytes by their differences (mod 2^bits),
 * first element kept, then shuffles into dst. */
void tw_delta_shuffle(uint8_t *dst, const uint8_t *src, size_t n, size_t size);

/* Inverse of tw_delta_shuffle (unshuffle fused with the prefix sum). */
void tw_unshuffle_undelta(uint8_t *dst, const uint8_t *src, size_t n, size_t size);

/* AVX-512 VBMI kernel (shuffle_avx512.c): unshuffles (with delta: and running-sums) the first
 * multiple of 64 of n 4-byte elements; returns how many it did (0 without the instructions:
 * call only when tw_have_avx512vbmi() says 1). */
size_t tw_unshuffle4_avx512(uint8_t *dst, const uint8_t *src, size_t n, int delta);

/* AVX-512 kernel (shuffle_avx512.c): unshuffles the first multiple of 64 of n 8-byte
 * elements; returns how many it did (call only when tw_have_avx512vbmi() says 1). */
size_t tw_unshuffle8_avx512(uint8_t *dst, const uint8_t *src, size_t n);

/* Returns 1 when this CPU and build can run tw_unshuffle4_avx512 / tw_unshuffle8_avx512. */
int tw_have_avx512vbmi(void);

/* Forces the unshuffle kernels to the portable scalar path (1), the SSE2/AVX2 path (2) or
 * the widest available (0, the default); for tests and benchmarks that compare kernels.
 * TW_KERNELS=portable (format/common/kernels_internal.h) makes every setting scalar. */
void tw_shuffle_set_kernel(int which);

/* Like tw_container_writer_add_block but takes ownership of `data` (malloc'd; freed by the
 * writer on success and on error), so large blocks are not copied. */
tw_result tw_container_writer_add_owned(tw_container_writer *w, uint16_t kind, uint64_t key,
                                        tw_elem_type elem, uint64_t count, void *data,
                                        tw_hint hint, tw_error *err);

/* Returns the number of bytes written so far to the file (blocks only; for progress). */
uint64_t tw_container_writer_bytes_written(const tw_container_writer *w);

#endif
