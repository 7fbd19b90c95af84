/* tensor_internal.h — how a tensor lives in a container (docs/FORMAT.md §Tensor files) and
 * the reader's in-memory state.  Private to format/tensor/.
 *
 * Storage invariants (kept by tensor_writer.c, checked by tensor_reader.c):
 *   1. Block kind TW_TK_INDEX (key 0) holds one 64-byte record per tensor block, in strictly
 *      increasing tw_tensor_block_key_pack order.
 *   2. Tensor block number b (its position in the index) with e entries has
 *      ceil(e / chunk) chunks (chunk = metadata tensor.chunk_entries, a power of two); chunk c is the pair of container blocks
 *      (TW_TK_KEYS, b<<32|c) and (TW_TK_VALUES, b<<32|c) with equal counts, all but the last
 *      holding exactly `chunk` entries.
 *   3. KEYS holds strictly increasing local keys (u32 when the block's local range fits in
 *      32 bits, else u64): local = (x0·n1 + x1)·n2 + x2 with x_s the slot's local position
 *      and n_s the slot's position count (dims 1: translate, n = 2^level; dims 2: position in
 *      the 2D block, n = 4^level, aa: n = 1).
 *   4. VALUES holds f32 or f64 (file precision), finite and nonzero.
 *   5. TW_TK_CHUNK_FIRST (key 0) holds the first local key of every chunk (u64), all blocks'
 *      chunks in order. */
#ifndef TW_TENSOR_INTERNAL_H
#define TW_TENSOR_INTERNAL_H

#include <pthread.h>

#include "triwave/basis.h"
#include "triwave/tensor.h"

#define TW_TK_INDEX 0x0101       /* u8: 64-byte block records */
#define TW_TK_KEYS 0x0102        /* u32/u64: local keys of one chunk, delta-coded */
#define TW_TK_VALUES 0x0103      /* f32/f64: values of one chunk, shuffled */
#define TW_TK_CHUNK_FIRST 0x0104 /* u64: first local key of every chunk */
#define TW_TENSOR_CHUNK (1u << 18) /* entries per chunk written (1 MiB streams; 2^17 decodes
                                      * ~1% faster relative to zstd but files grow up to 34%) */
#define TW_TENSOR_CHUNK_MIN (1u << 10) /* smallest chunk size a reader accepts */
#define TW_TENSOR_CHUNK_MAX (1u << 24) /* largest chunk size a reader accepts */
#define TW_TENSOR_MAX_LEVELS 10u /* 4^10 face indices: local keys stay below 2^64 */
#define TW_TENSOR_RECORD 64u     /* bytes per index record */

/* One stored tensor block as the reader keeps it. */
typedef struct tw_tblock {
    tw_tensor_block_key key; /* unpacked key */
    uint64_t packed;         /* packed key */
    tw_prune_stats stats;    /* prune report */
    uint64_t entries;        /* stored entries */
    uint32_t chunks;         /* chunk count */
    uint64_t first_chunk;    /* global ordinal of chunk 0 (index into chunk arrays) */
    uint64_t n[3];           /* local positions per slot */
    uint64_t range;          /* n0·n1·n2 */
    uint64_t stored_bytes;   /* sum of stored stream sizes */
    uint64_t decoded_bytes;  /* sum of decoded stream sizes */
} tw_tblock;

/* A decoded chunk in the lookup cache. */
typedef struct tw_tchunk {
    uint64_t ordinal;        /* global chunk ordinal */
    size_t n;                /* entries */
    uint64_t *keys;          /* local keys */
    double *values;          /* values */
    uint64_t stamp;          /* last use (LRU) */
} tw_tchunk;

/* One fully expanded 1D block (all permutations) for separable iteration. */
typedef struct tw_texpanded {
    int built;               /* 1 once filled */
    size_t n;                /* entries */
    uint32_t *x;             /* 3n translates */
    double *v;               /* n values */
    uint32_t *order;         /* entry numbers by decreasing |v| (ε cut-off in products) */
} tw_texpanded;

#define TW_TENSOR_CACHE_CHUNKS 8 /* decoded chunks kept for tw_tensor_get */

struct tw_tensor {
    int refs;                 /* reference count (atomic builtins) */
    tw_container *c;          /* container (one reference) */
    tw_tensor_form form;      /* storage form */
    tw_precision precision;   /* value type */
    unsigned L;               /* levels */
    uint64_t chunk;           /* entries per chunk (tensor.chunk_entries) */
    double eps;               /* prune threshold */
    tw_family *family[3];     /* rebuilt families */
    unsigned sym;             /* TW_SYM_* mask (0, 1, 2, 4 or 7) */
    uint32_t shard_index, shard_count; /* shard info */
    const char *params;       /* borrowed params JSON or NULL */
    const char *placement;    /* borrowed tensor.placement or NULL */
    const char *writer;       /* borrowed writer version */
    size_t nblocks;           /* stored blocks */
    tw_tblock *blocks;        /* stored blocks, key order */
    uint64_t nchunks;         /* total chunks */
    size_t *chunk_keys;       /* container index of each chunk's KEYS block */
    size_t *chunk_vals;       /* container index of each chunk's VALUES block */
    uint64_t *chunk_first;    /* first local key of each chunk (copy) */
    pthread_mutex_t mu;       /* guards cache, stamp, factor tables */
    tw_tchunk cache[TW_TENSOR_CACHE_CHUNKS]; /* decoded chunks (n = 0: empty slot) */
    uint64_t stamp;           /* LRU clock */
    tw_texpanded *expanded;   /* (2L)^3 expanded 1D blocks (separable), lazily built */
    uint64_t decode_ns;       /* nanoseconds spent in tw_tensor_chunk_decode (atomic builtins) */
    const uint8_t *cover[3];  /* subset: per slot the bitmap of covered face indices
                                 (borrowed metadata), all NULL for a whole tensor */
};

/* Returns the number of local positions of a slot with this type/level in a dims block. */
static inline uint64_t tw_tslot_count(unsigned dims, unsigned type, unsigned level)
{
    if (dims == 1) return (uint64_t)1 << level;
    return type == TW_BASIS_AA ? 1 : (uint64_t)1 << (2 * level);
}

/* Splits face index b (< 4^L, L <= 15) with tw_basis2_decode into 2D type, level and the
 * local position tv·2^level + tu of b inside its 2D block (0 for aa). */
static inline void tw_tface_split(unsigned L, uint32_t b, unsigned *type, unsigned *level,
                                  uint64_t *local)
{
    uint64_t tv = 0, tu = 0;
    *type = *level = 0;
    tw_basis2_decode(L, b, level, type, &tv, &tu);
    *local = (tv << *level) + tu;
}

/* Returns the face index (tw_basis2_encode) of local position `local` in the 2D block
 * (type, level); the inverse of tw_tface_split for a valid (type, level, local). */
static inline uint32_t tw_tface_join(unsigned L, unsigned type, unsigned level, uint64_t local)
{
    uint64_t b = 0;
    tw_basis2_encode(L, level, type, local >> level, local & (((uint64_t)1 << level) - 1), &b);
    return (uint32_t)b;
}

/* Returns the TW_SYM_* mask of three families (identical filters = permutable). */
unsigned tw_tensor_sym_of(const tw_family *const f[3]);

/* Sorts the three tuples (a[s], b[s], c[s]) lexicographically over the slot pairs the
 * symmetry mask allows, permuting all three arrays alike; returns the permutation applied
 * (perm[s] = original slot now in position s). */
void tw_tensor_canon3(unsigned sym, uint64_t a[3], uint64_t b[3], uint64_t c[3], int perm[3]);

/* Decodes chunk `ordinal` of block blk into new arrays (keys as local keys, values as double),
 * validating order and range.  Caller frees *keys and *values. */
tw_result tw_tensor_chunk_decode(tw_tensor *t, const tw_tblock *blk, uint32_t chunk,
                                 uint64_t **keys, double **values, size_t *n, tw_error *err);

/* Looks up a local key in block blk (any chunk); *value = 0 when absent. */
tw_result tw_tensor_lookup(tw_tensor *t, const tw_tblock *blk, uint64_t local, double *value,
                           tw_error *err);

/* Validates the subset metadata (tensor.subset.*, tensor_subset.c) of t, whose L is read, and
 * points t->cover at its bitmaps; a file without them is a whole tensor (TW_OK).
 * TW_ERR_CORRUPT names the key. */
tw_result tw_tensor_subset_load(tw_tensor *t, tw_error *err);

/* Returns the container writer under w and its L (for tensor_subset.c). */
tw_container_writer *tw_tensor_writer_container(tw_tensor_writer *w, unsigned *levels);

/* Returns the stored block with this packed key, or NULL. */
const tw_tblock *tw_tensor_block_by_packed(const tw_tensor *t, uint64_t packed);

#endif
