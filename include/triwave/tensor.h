/* triwave/tensor.h — triple-product tensors C_ijk = ∫∫ Ψ_i Ψ_j Ψ_k du dv stored in a triwave
 * container (file kind TW_FILE_TENSOR; layouts in docs/FORMAT.md §Tensor).
 *
 * Indices.  i, j, k are face basis indices b = row·2^L + col (docs/CONVENTIONS.md, *Basis index
 * layout*) of families F1, F2, F3.  Two storage forms:
 *   - separable: 1D factor blocks (dims 1).  Every 2D basis function is a(v)·b(u) with 1D
 *     factors of one level, so C_2D(i,j,k) = C_1D(v_i,v_j,v_k) · C_1D(u_i,u_j,u_k).  A 1D
 *     block key holds (type, level) per slot (type TW_BASIS_PHI or TW_BASIS_PSI); entries
 *     are translates.
 *   - materialized: 2D blocks (dims 2).  A key holds (2D block type, level) per slot
 *     (TW_BASIS_AA (b = 0, level 0), _AD, _DA, _DD); entries are face indices.
 * tw_basis2_decode (basis.h) splits a face index into its level, 2D type and translates.
 *
 * Symmetry.  Slots whose families have identical filters may be permuted; the file stores
 * only canonical entries (docs/FORMAT.md §Symmetry) and readers expand:
 *   dims 2: face indices non-decreasing over the permutable slots (all equal: i <= j <= k);
 *   dims 1: per slot the tuple (level, type, translate), non-decreasing over the permutable
 *           slots (so block keys have non-decreasing (level, type), and inside a block whose
 *           permutable slots have equal (level, type), translates are non-decreasing).
 *
 * ε semantics.  A materialized file holds the entries with |C| > ε (ε = tw_tensor_eps).  A
 * separable file's getters and iterators return the product of the two stored 1D factors and
 * treat products with |C| <= ε as zero, so both forms answer the same queries the same way
 * (up to factors the generator itself pruned, which its prune report states).
 *
 * Lifetimes.  A tw_tensor is reference counted; everything it hands out (families, params,
 * borrowed arrays in tw_tensor_block_data) stays valid until the last release, unless a
 * function says otherwise.  All reader functions are thread-safe on one handle. */
#ifndef TRIWAVE_TENSOR_H
#define TRIWAVE_TENSOR_H

#include "triwave/basis.h"
#include "triwave/common.h"
#include "triwave/container.h"
#include "triwave/family.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum { TW_TENSOR_SEPARABLE = 1, TW_TENSOR_MATERIALIZED = 2 } tw_tensor_form;
typedef enum { TW_PRECISION_F64 = 1, TW_PRECISION_F32 = 2 } tw_precision;

/* Symmetry flags: which slot pairs may be swapped (tw_tensor_symmetry). */
enum {
    TW_SYM_IJ = 1, /* F1 == F2 */
    TW_SYM_JK = 2, /* F2 == F3 */
    TW_SYM_IK = 4  /* F1 == F3 */
};

/* A block key's type of a slot is a basis.h value, stored in the file as it is:
 * dims 1: TW_BASIS_PHI / TW_BASIS_PSI; dims 2: TW_BASIS_AA / AD / DA / DD. */
typedef struct tw_tensor_block_key {
    uint8_t dims;     /* 1 = 1D factor block (separable form), 2 = 2D block (materialized) */
    uint8_t type[3];  /* dims 1: TW_BASIS_PHI/PSI; dims 2: TW_BASIS_AA/AD/DA/DD */
    uint8_t level[3]; /* level of slot i, j, k: 0..L-1 */
} tw_tensor_block_key;

/* Returns dims<<48 | level0<<40 | level1<<32 | level2<<24 | type0<<16 | type1<<8 | type2;
 * the total order of blocks is the order of this value. */
TW_API uint64_t tw_tensor_block_key_pack(const tw_tensor_block_key *k);

/* Unpacks v (bits above 55 must be 0) into *k; returns TW_ERR_RANGE if v cannot be a key. */
TW_API tw_result tw_tensor_block_key_unpack(uint64_t v, tw_tensor_block_key *k);

typedef struct tw_prune_stats {
    uint64_t kept;            /* entries stored */
    uint64_t dropped;         /* nonzero entries with |C| <= eps not stored */
    double   kept_energy;     /* Σ C² of stored entries */
    double   dropped_energy;  /* Σ C² of entries not stored */
    double   max_dropped;     /* largest |C| not stored */
    double   max_kept;        /* largest |C| stored */
    uint32_t skipped;         /* 1: block skipped whole by the decay bound; dropped fields are
                                 then upper bounds (max_dropped = the bound) */
} tw_prune_stats;

/* ---- writer ------------------------------------------------------------------------ */

typedef struct tw_tensor_writer tw_tensor_writer;

typedef struct tw_tensor_write_options {
    size_t size;                /* sizeof(tw_tensor_write_options): ABI growth */
    const tw_family *family[3]; /* F1, F2, F3 for slots i, j, k: names AND filters stored */
    unsigned levels;            /* L */
    double eps;                 /* prune threshold on 2D magnitude (0 = none) */
    tw_tensor_form form;
    tw_precision precision;
    unsigned threads;           /* compression threads; output byte-identical for any count */
    const char *params_json;    /* creation parameters stored verbatim (NULL = none) */
    uint32_t shard_index;       /* this file is shard shard_index of shard_count; 0 of 1 = whole */
    uint32_t shard_count;
    const char *placement;      /* where the finest scaling functions sit (CONVENTIONS.md):
                                   "centroid", or NULL = not recorded; mixed-family tensors
                                   need it (twsolve refuses them without), single-family ones
                                   do not (the placements coincide).  Field added in 0.1;
                                   callers whose size predates it write none. */
} tw_tensor_write_options;

/* Starts a tensor file at `path` (atomic: nothing appears there before finish).  Checks the
 * options (1 <= L <= 10, form and precision known, families non-NULL, 0 <= eps finite,
 * shard_index < shard_count; shard_count 0 is read as 1).  On success *out owns the writer. */
TW_API tw_result tw_tensor_writer_create(const char *path, const tw_tensor_write_options *opt,
                                         tw_tensor_writer **out, tw_error *err);

/* Adds one block: entries sorted by (i,j,k), unique, values finite and nonzero.
 * dims 1: (i,j,k) are translates within the block's levels (0..2^level-1);
 * dims 2: (i,j,k) are face basis indices (0..4^L-1) inside the key's 2D blocks.
 * dims must match the writer's form; with symmetric families only canonical keys/entries.
 * Blocks must be added in increasing tw_tensor_block_key_pack order (checked).
 * n = 0 with stats->skipped = 1 records a block skipped whole (its stats are kept).
 * stats may be NULL (then kept = n, kept_energy and max_kept computed, nothing dropped).
 * In float32 files values are rounded to nearest float (must stay nonzero and finite). */
TW_API tw_result tw_tensor_writer_add_block(tw_tensor_writer *w, const tw_tensor_block_key *key,
                                            size_t n, const uint32_t *idx /* 3n */,
                                            const double *value, const tw_prune_stats *stats,
                                            tw_error *err);

/* Writes index and metadata and renames the file into place (atomic). */
TW_API tw_result tw_tensor_writer_finish(tw_tensor_writer *w, tw_error *err);

/* Frees the writer; NULL ok; an unfinished file's temporary is removed. */
TW_API void tw_tensor_writer_destroy(tw_tensor_writer *w);

/* ---- reader ------------------------------------------------------------------------ */

typedef struct tw_tensor tw_tensor;

/* Opens a tensor file (mmap; reads header, table, metadata and the block index only).
 * Validates the tensor metadata (families rebuilt from the stored filters, L, form,
 * precision, index records against the table).  opt may be NULL. */
TW_API tw_result tw_tensor_open(const char *path, const tw_container_open_options *opt,
                                tw_tensor **out, tw_error *err);

/* Adds a reference; returns t. */
TW_API tw_tensor *tw_tensor_retain(tw_tensor *t);

/* Drops a reference; the last one frees everything.  NULL ignored. */
TW_API void tw_tensor_release(tw_tensor *t);

/* Returns the underlying container (borrowed, valid while t lives). */
TW_API tw_container *tw_tensor_container(const tw_tensor *t);

TW_API tw_tensor_form tw_tensor_get_form(const tw_tensor *t); /* storage form */
TW_API tw_precision tw_tensor_get_precision(const tw_tensor *t); /* stored value type */
TW_API unsigned tw_tensor_levels(const tw_tensor *t);        /* L; faces are 2^L × 2^L */
TW_API double tw_tensor_eps(const tw_tensor *t);             /* prune threshold ε */
/* Returns family of slot 0..2 (rebuilt from the stored filter, stored name), NULL if slot>2. */
TW_API const tw_family *tw_tensor_family(const tw_tensor *t, unsigned slot);
/* Returns the TW_SYM_* flags of the stored symmetry (0 = no symmetry, 7 = all equal). */
TW_API unsigned tw_tensor_symmetry(const tw_tensor *t);
/* Returns 1 when all three families are equal (fully symmetric storage), else 0. */
TW_API int tw_tensor_is_symmetric(const tw_tensor *t);
/* Fills *total with the sum of all blocks' prune stats (max fields: maxima; skipped: count of
 * skipped blocks). */
TW_API void tw_tensor_prune_totals(const tw_tensor *t, tw_prune_stats *total);
/* Writes shard index and count (either pointer may be NULL). */
TW_API void tw_tensor_shard(const tw_tensor *t, uint32_t *index, uint32_t *count);
/* Returns the stored creation parameters (JSON text, borrowed) or NULL. */
TW_API const char *tw_tensor_params_json(const tw_tensor *t);
/* Returns the recorded placement of the finest scaling functions (metadata tensor.placement,
 * borrowed: "centroid" for every tensor triwave writes with mixed families), or NULL when the
 * file records none.  Single-family tensors need none; a mixed-family tensor without
 * "centroid" was written before the placement convention and is misaligned. */
TW_API const char *tw_tensor_placement(const tw_tensor *t);
/* Returns the generator/library version string stored at write time (borrowed). */
TW_API const char *tw_tensor_writer_version(const tw_tensor *t);

/* Per-block information (enumeration in key order). */
typedef struct tw_tensor_block_info {
    tw_tensor_block_key key; /* block key */
    tw_prune_stats stats;    /* the generator's prune report for the block */
    uint64_t entries;        /* stored (canonical) entries */
    uint32_t chunks;         /* stored chunks (chunk size: the file's tensor.chunk_entries) */
    uint64_t stored_bytes;   /* bytes in the file (index + value streams) */
    uint64_t decoded_bytes;  /* bytes of the decoded streams */
} tw_tensor_block_info;

/* Returns the number of stored blocks (including skipped ones with 0 entries). */
TW_API size_t tw_tensor_block_count(const tw_tensor *t);

/* Fills *info for block b (key order); TW_ERR_RANGE if b >= count. */
TW_API tw_result tw_tensor_block_info_at(const tw_tensor *t, size_t b, tw_tensor_block_info *info);

/* Finds the stored block with this key; TW_ERR_NOT_FOUND if none. */
TW_API tw_result tw_tensor_find_block(const tw_tensor *t, const tw_tensor_block_key *key,
                                      size_t *b);

/* Decoded entries of one stored block (canonical entries only, in stored order). */
typedef struct tw_tensor_block_data {
    size_t n;             /* entries */
    const uint32_t *idx;  /* 3n indices (translates for dims 1, face indices for dims 2) */
    const double *value;  /* n values */
    int value_borrowed;   /* 1: value points into the map (raw f64 stream), valid until the
                             last release of the tensor */
    void *priv;           /* owned buffers; free with tw_tensor_block_data_free */
} tw_tensor_block_data;

/* Decodes stored block b (all chunks) into *out; free with tw_tensor_block_data_free.  Adds
 * the decoded stream sizes to the bytes-decompressed counter.  Safe to call concurrently. */
TW_API tw_result tw_tensor_block_load(tw_tensor *t, size_t b, tw_tensor_block_data *out,
                                      tw_error *err);

/* Frees what tw_tensor_block_load allocated; NULL or zeroed data ok. */
TW_API void tw_tensor_block_data_free(tw_tensor_block_data *d);

/* Returns C_ijk for face indices in any order (symmetric storage expanded), either form;
 * 0 when not stored.  TW_ERR_RANGE for an index >= 4^L.  Decoded chunks are cached in the
 * handle (bounded), so repeated lookups are cheap. */
TW_API tw_result tw_tensor_get(tw_tensor *t, uint32_t i, uint32_t j, uint32_t k, double *value,
                               tw_error *err);

/* Which 2D blocks an iteration visits: per slot, the exact set of (level, 2D type) pairs it
 * accepts, one bit each (tw_tensor_pair_bit).  A 2D block (types t0..t2, levels l0..l2) is
 * selected when for every slot s the bit of (l_s, t_s) is set in pairs[s]; a slot with no bit
 * set selects nothing.  Separable files select their 1D factor blocks through the 2D blocks
 * they are factors of (tw_tensor_select_blocks). */
typedef struct tw_tensor_select {
    uint64_t pairs[3]; /* per slot: bit tw_tensor_pair_bit(level, type) = accept that 2D block */
} tw_tensor_select;

/* Returns the bit of the 2D block (level, type) in a slot's pair set: aa (level 0 only) is bit
 * 0, (level l, type AD/DA/DD) is bit 1 + 3l + type − 1, so L levels use bits 0..3L (L <= 10:
 * 0..30).  Returns 64 (no bit) for a pair that cannot occur: aa above level 0, type > 3, or
 * level > 20. */
TW_API unsigned tw_tensor_pair_bit(unsigned level, unsigned type);

/* Fills *s to select every block. */
TW_API void tw_tensor_select_all(tw_tensor_select *s);

/* Fills *s to select no block (every slot empty); add pairs with tw_tensor_select_add. */
TW_API void tw_tensor_select_none(tw_tensor_select *s);

/* Adds the pair (level, 2D type) to slot `slot` of *s; TW_ERR_RANGE (nothing changed) for a
 * slot > 2 or a pair tw_tensor_pair_bit has no bit for. */
TW_API tw_result tw_tensor_select_add(tw_tensor_select *s, unsigned slot, unsigned level,
                                      unsigned type);

/* Called once per visited entry with face indices and value; return 0 to go on, nonzero to
 * stop the iteration (which then returns TW_STOPPED). */
typedef int (*tw_tensor_visit_fn)(void *user, uint32_t i, uint32_t j, uint32_t k, double value);

enum {
    TW_FOREACH_CANONICAL = 0, /* only canonical (i,j,k) under the file's symmetry */
    TW_FOREACH_ALL = 1        /* every permutation: the full tensor, each entry once */
};

/* Visits the 2D entries of the selected blocks (sel NULL = all) for either form; for the
 * separable form products with |C| <= ε are skipped.  Order: block by block (key order of
 * the stored blocks), unspecified inside.  Returns TW_OK after the last entry, TW_STOPPED as
 * soon as the callback returns nonzero (no entry is visited after that one),
 * TW_ERR_INVALID_ARGUMENT for a NULL callback, or a decode error. */
TW_API tw_result tw_tensor_foreach(tw_tensor *t, const tw_tensor_select *sel, int mode,
                                   tw_tensor_visit_fn fn, void *user, tw_error *err);

/* tw_tensor_foreach with a progress callback (common.h; NULL: none), for tools that report
 * progress on long dumps.  A unit of work is one stored entry of a materialized block, or one
 * factor pair of a separable 2D block (an upper bound of the products visited); progress is
 * called after each block.  A nonzero return from either callback stops with TW_STOPPED. */
TW_API tw_result tw_tensor_foreach_progress(tw_tensor *t, const tw_tensor_select *sel, int mode,
                                            tw_tensor_visit_fn fn, void *user,
                                            tw_progress_fn progress, void *progress_user,
                                            tw_error *err);

/* Returns the wall seconds this handle's readers spent decoding stored chunks (block loads,
 * lookups that miss the chunk cache, iterations), summed over threads (thread-safe). */
TW_API double tw_tensor_decode_seconds(const tw_tensor *t);

/* Called by tw_tensor_foreach_batch with the number n (1..cap) of entries now in the
 * caller's workspace (idx[0..3n), value[0..n)); they are overwritten after the call returns.
 * Return 0 to go on, nonzero to stop (the iteration then returns TW_STOPPED). */
typedef int (*tw_tensor_batch_fn)(void *user, size_t n);

/* Visits exactly the entries of tw_tensor_foreach(t, sel, mode), in its order, in batches of
 * at most cap entries written to the caller-owned workspace idx (3·cap face indices i, j, k
 * per entry) and value (cap values); fn is called once per batch, the last batch may be
 * shorter, an iteration with no entry never calls it.  Returns TW_OK after the last batch,
 * TW_STOPPED when fn returns nonzero, TW_ERR_INVALID_ARGUMENT for a NULL tensor, callback
 * or workspace or cap 0, or a decode error (entries of the batch being filled are then not
 * delivered).  For bindings whose per-call cost exceeds an entry's. */
TW_API tw_result tw_tensor_foreach_batch(tw_tensor *t, const tw_tensor_select *sel, int mode,
                                         uint32_t *idx, double *value, size_t cap,
                                         tw_tensor_batch_fn fn, void *user, tw_error *err);

/* Returns the decoded bytes delivered so far by this tensor's container (thread-safe).  It
 * starts at the size of the block index and chunk table read by tw_tensor_open; every block
 * load, lookup that misses the chunk cache, and iteration adds what it decoded. */
TW_API uint64_t tw_tensor_bytes_decompressed(const tw_tensor *t);

/* Sets marks[b] = 1 (b < tw_tensor_block_count; other marks are left as they are) for every
 * stored block with entries that tw_tensor_foreach(t, sel, mode, ...) decodes (sel NULL =
 * all): for the materialized form the 2D blocks the selection takes under some permutation
 * the mode visits, for the separable form the 1D factor blocks of every selected 2D block.
 * Computed from the selection alone, whatever the handle's caches already hold; calls
 * accumulate, so a union of selections marks each block once.  Sizes per block:
 * tw_tensor_block_info_at (stored_bytes, decoded_bytes). */
TW_API void tw_tensor_select_blocks(const tw_tensor *t, const tw_tensor_select *sel, int mode,
                                    uint8_t *marks);

/* ---- subsets (twgen subset; docs/FORMAT.md §Subsets) --------------------------------- */

/* Provenance and coverage of a subset: a tensor file holding only the entries (i, j, k) with
 * i, j and k in three stored sets of face indices (the V rows, the kept light coefficients
 * and the ρ̃ rows a scene can touch at some budgets), with every other field of its source.
 * An entry of the source whose indices lie in the sets (under any permutation the symmetry
 * expands) is in the subset with its value, so any computation whose index sets lie inside
 * the stored ones reads the same numbers in the same order from either file.  Strings and
 * bitmaps returned by tw_tensor_subset are borrowed from the handle. */
typedef struct tw_tensor_subset_info {
    size_t size;              /* sizeof(tw_tensor_subset_info): ABI growth */
    const char *source;       /* the source tensor file, as it was named */
    uint64_t source_hash;     /* tw_hash64 of the source file's bytes */
    uint64_t source_bytes;    /* the source file's size */
    const char *scene;        /* the scene file whose sets these are */
    uint64_t scene_hash;      /* tw_hash64 of the scene file's bytes */
    uint32_t scene_views;     /* views of the scene; the ρ̃ set is the union over all */
    uint64_t budget_v;        /* V coefficients kept per vertex (0 = as stored) */
    uint64_t budget_rho;      /* ρ̃ coefficients kept per vertex and view (0 = as stored) */
    const char *light;        /* the light whose kept coefficients bound the light set, or
                                 NULL: every light index is covered */
    uint64_t light_hash;      /* tw_hash64 of the light file's bytes (0 without a light) */
    uint64_t budget_l;        /* light coefficients kept (0 = all nonzero ones) */
    int budget_per_face;      /* 1: budget_l per face, 0: over the whole domain */
    int clamp_negative;       /* 1: negative light pixels were clamped to 0 */
    const uint8_t *cover[3];  /* per slot (0 V, 1 light, 2 ρ̃): 4^L bits, face index b
                                 covered when bit b % 8 of byte b / 8 is set */
    uint64_t covered[3];      /* tw_tensor_subset: face indices covered per slot */
} tw_tensor_subset_info;

/* Records s as the provenance and coverage of the file w writes (metadata tensor.subset.*;
 * call once, before finish).  Checks strings non-NULL (light may be NULL), bitmaps non-NULL
 * with no bit set at or above 4^L.  TW_ERR_INVALID_ARGUMENT names the field. */
TW_API tw_result tw_tensor_writer_set_subset(tw_tensor_writer *w, const tw_tensor_subset_info *s,
                                             tw_error *err);

/* Fills *s (s->size set by the caller) with t's subset provenance; TW_ERR_NOT_FOUND when t is
 * not a subset (a whole tensor covers every index).  tw_tensor_open has validated the keys. */
TW_API tw_result tw_tensor_subset(const tw_tensor *t, tw_tensor_subset_info *s);

/* Returns 1 when face index b of slot (0..2) is covered by t: always for a tensor that is not
 * a subset, else the bit of its stored set; 0 for b >= 4^L or slot > 2. */
TW_API int tw_tensor_covers(const tw_tensor *t, unsigned slot, uint32_t b);

/* Checks the container (tw_container_verify) and the tensor invariants of every block:
 * indices in range, inside the key's blocks, sorted, unique, canonical; values finite and
 * nonzero; entry counts matching the index. */
TW_API tw_result tw_tensor_verify(tw_tensor *t, tw_error *err);

/* The tensor half of tw_tensor_verify for one stored block b (for progress reporting); does
 * not check the container (tw_container_verify_layout / _block do). */
TW_API tw_result tw_tensor_verify_block(tw_tensor *t, size_t b, tw_error *err);

#ifdef __cplusplus
}
#endif
#endif
