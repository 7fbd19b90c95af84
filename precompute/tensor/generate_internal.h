/* generate_internal.h — the tensor generator: exact factor tensors → pruned blocks in the
 * container's key order, handed to a sink (the tensor writer, or a test's collector).
 *
 * Invariants the generator keeps (docs/TENSORS.md):
 *   1. Blocks reach the sink in strictly increasing tw_tensor_block_key_pack order, entries
 *      sorted by (i,j,k), unique, nonzero, canonical under the families' symmetry.
 *   2. A 2D entry C = v·u (v, u the 1D factors of the v and u axes) is kept iff |C| > ε;
 *      with ε = 0 every nonzero (above the noise floor) is kept.
 *   3. Prune stats are exact: computed from magnitude-sorted factor lists (two pointers),
 *      never by subtracting kept from total.  A block with candidates but no entry above ε
 *      is emitted with n = 0 and skipped = 1 (its stats exact, so also valid bounds).
 *   4. The result depends only on the job, not on the thread count or the shard split. */
#ifndef TW_GENERATE_INTERNAL_H
#define TW_GENERATE_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "precompute/tensor/factor_internal.h"
#include "triwave/tensor.h"

/* Largest L of a job: the container's TW_TENSOR_MAX_LEVELS.  Above TW_FACTOR_MAX_LEVEL the
 * 1D factors come from the sparse path (factor_sparse.c). */
#define TW_GEN_MAX_LEVEL TW_FACTOR_SPARSE_MAX_LEVEL
/* Largest number of 1D factor entries over every orientation the generator holds (16 bytes
 * each in the sorted lists: 2 GiB), checked while the sparse path runs. */
#define TW_GEN_MAX_1D_ENTRIES ((uint64_t)1 << 27)
/* Largest number of 2D entries a materialized job may store (the exact count is known
 * before the first block is written): 2^30, at least 12 GiB of indices and values. */
#define TW_GEN_MAX_2D_ENTRIES ((uint64_t)1 << 30)

/* Receives one block; returns TW_OK or an error (filled in err) that stops generation. */
typedef tw_result (*tw_gen_sink_fn)(void *user, const tw_tensor_block_key *key, size_t n,
                                    const uint32_t *idx, const double *value,
                                    const tw_prune_stats *stats, tw_error *err);

/* Reports progress: blocks done of total (called from one thread at a time). */
typedef void (*tw_gen_progress_fn)(void *user, uint64_t done, uint64_t total);

struct tw_gen_summary;

typedef struct tw_gen_job {
    tw_mask mask[3];          /* filters of F1, F2, F3 (borrowed) */
    unsigned levels;          /* L, 1..TW_GEN_MAX_LEVEL */
    double eps;               /* prune threshold on 2D magnitude, >= 0 */
    tw_tensor_form form;      /* separable or materialized */
    unsigned threads;         /* OpenMP threads, >= 1 */
    uint32_t shard_index;     /* emit only blocks with ordinal % shard_count == shard_index */
    uint32_t shard_count;     /* >= 1 */
    tw_gen_sink_fn sink;      /* receives the blocks */
    void *sink_user;          /* passed to sink */
    tw_gen_progress_fn progress; /* may be NULL */
    void *progress_user;      /* passed to progress */
    void (*ready)(void *user, const struct tw_gen_summary *s); /* may be NULL: called once
                                 the block list and every total are known, before the first
                                 block is emitted (the summary stays valid until tw_gen_run
                                 returns) */
    void *ready_user;         /* passed to ready */
} tw_gen_job;

/* What a run measured (totals over the whole job, all shards). */
typedef struct tw_gen_summary {
    unsigned symmetry;        /* TW_SYM_* flags derived from filter equality */
    uint64_t blocks;          /* blocks in the job (all shards) */
    uint64_t blocks_emitted;  /* blocks this shard emitted */
    uint64_t entries_emitted; /* entries this shard emitted (1D or 2D by form) */
    tw_prune_stats total_2d;  /* 2D prune report over the whole job (either form) */
    tw_prune_stats total_1d;  /* separable form: 1D factor entries kept/dropped */
    uint64_t floored;         /* 1D values removed by the noise floor */
    double max_floored;       /* largest of them */
    double floor;             /* the noise floor */
    double cc_residual;       /* connection-coefficient eigen-residual */
    double max_1d;            /* largest |C_1D| */
    uint64_t nonzero_1d;      /* nonzero values of the dense 1D tensor (all orientations) */
    double seconds_factor;    /* time for the exact 1D tensor */
    double centre[3];         /* placement offset c_F per slot, texels (factor_internal.h) */
    double tau[2];            /* τ2 = c1 − c2, τ3 = c1 − c3 as used (rounded to 2^-10) */
    double tau_error;         /* max |τ exact − τ used|, texels */
} tw_gen_summary;

/* Returns the TW_SYM_* flags for three masks: slots with bitwise-identical filters. */
unsigned tw_gen_symmetry(const tw_mask m[3]);

/* Runs the job; see the invariants above.  On error returns the sink's or the computation's
 * result with err filled.  summary may be NULL. */
tw_result tw_gen_run(const tw_gen_job *job, tw_gen_summary *summary, tw_error *err);

#endif
