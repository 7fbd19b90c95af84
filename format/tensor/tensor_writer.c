/* tensor_writer.c — writes a tensor (either storage form) into a container: validates every
 * block the generator hands over (key order, ranges, sorting, symmetry, values), converts
 * entries to delta-coded local keys and shuffled values in chunks of TW_TENSOR_CHUNK entries,
 * and records the prune report in the block index (layout: tensor_internal.h, FORMAT.md). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "format/container/container_internal.h"
#include "format/tensor/tensor_internal.h"

struct tw_tensor_writer {
    tw_container_writer *cw;   /* the container being written */
    char *path;                /* final path (messages) */
    tw_tensor_form form;       /* storage form */
    tw_precision precision;    /* value type */
    unsigned L;                /* levels */
    unsigned sym;              /* TW_SYM_* mask */
    uint64_t last_packed;      /* packed key of the previous block */
    int have_last;             /* 1 after the first block */
    uint8_t *index;            /* 64-byte records */
    size_t nblocks, cap;       /* records and capacity */
    uint64_t *chunk_first;     /* first local key of each chunk */
    uint64_t nchunks, chunk_cap; /* chunks and capacity */
    int failed;                /* 1 after an error */
};

/* Returns the symmetry mask; see tensor_internal.h. */
unsigned tw_tensor_sym_of(const tw_family *const f[3])
{
    int ij = tw_family_equal(f[0], f[1]), jk = tw_family_equal(f[1], f[2]);
    int ik = tw_family_equal(f[0], f[2]);
    if (ij && jk) return TW_SYM_IJ | TW_SYM_JK | TW_SYM_IK;
    return (ij ? TW_SYM_IJ : 0) | (jk ? TW_SYM_JK : 0) | (ik ? TW_SYM_IK : 0);
}

/* Packs a key; see tensor.h. */
uint64_t tw_tensor_block_key_pack(const tw_tensor_block_key *k)
{
    return (uint64_t)k->dims << 48 | (uint64_t)k->level[0] << 40 | (uint64_t)k->level[1] << 32 |
           (uint64_t)k->level[2] << 24 | (uint64_t)k->type[0] << 16 |
           (uint64_t)k->type[1] << 8 | (uint64_t)k->type[2];
}

/* Unpacks a key; see tensor.h. */
tw_result tw_tensor_block_key_unpack(uint64_t v, tw_tensor_block_key *k)
{
    if (v >> 56) return TW_ERR_RANGE;
    k->dims = (uint8_t)(v >> 48);
    k->level[0] = (uint8_t)(v >> 40);
    k->level[1] = (uint8_t)(v >> 32);
    k->level[2] = (uint8_t)(v >> 24);
    k->type[0] = (uint8_t)(v >> 16);
    k->type[1] = (uint8_t)(v >> 8);
    k->type[2] = (uint8_t)v;
    return TW_OK;
}

/* Stores the family of slot s (name + filter) in the metadata. */
static tw_result tw_tw_put_family(tw_tensor_writer *w, unsigned s, const tw_family *f,
                                  tw_error *err)
{
    char key[64];
    snprintf(key, sizeof key, "tensor.family%u.name", s);
    tw_result rc = tw_container_writer_set_string(w->cw, key, tw_family_name(f), err);
    if (rc != TW_OK) return rc;
    snprintf(key, sizeof key, "tensor.family%u.filter", s);
    return tw_container_writer_set_f64_array(w->cw, key, tw_family_rec_lo(f),
                                             tw_family_length(f), err);
}

/* Creates a tensor writer; see tensor.h. */
tw_result tw_tensor_writer_create(const char *path, const tw_tensor_write_options *opt,
                                  tw_tensor_writer **out, tw_error *err)
{
    *out = NULL;
    if (!opt || opt->size < offsetof(tw_tensor_write_options, shard_count) + sizeof(uint32_t))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tensor writer: options missing or "
                            "their size field is not sizeof(tw_tensor_write_options)");
    if (!opt->family[0] || !opt->family[1] || !opt->family[2])
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tensor writer: family[0..2] must be set");
    const char *placement = opt->size >= offsetof(tw_tensor_write_options, placement) +
                                             sizeof(const char *) ? opt->placement : NULL;
    if (placement && strcmp(placement, "centroid") != 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tensor writer: placement '%s' is not "
                            "defined (the only one is \"centroid\", docs/CONVENTIONS.md)", placement);
    if (opt->levels < 1 || opt->levels > TW_TENSOR_MAX_LEVELS)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tensor writer: levels %u not in 1..%u",
                            opt->levels, TW_TENSOR_MAX_LEVELS);
    if (!(opt->eps >= 0) || !isfinite(opt->eps))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tensor writer: eps %g must be finite "
                            "and >= 0", opt->eps);
    if (opt->form != TW_TENSOR_SEPARABLE && opt->form != TW_TENSOR_MATERIALIZED)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tensor writer: unknown form %d",
                            (int)opt->form);
    if (opt->precision != TW_PRECISION_F64 && opt->precision != TW_PRECISION_F32)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tensor writer: unknown precision %d",
                            (int)opt->precision);
    uint32_t scount = opt->shard_count ? opt->shard_count : 1;
    if (opt->shard_index >= scount)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tensor writer: shard_index %u not "
                            "below shard_count %u", opt->shard_index, scount);
    tw_tensor_writer *w = calloc(1, sizeof *w);
    if (!w) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    w->path = malloc(strlen(path ? path : "") + 1);
    if (!w->path) {
        free(w);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    }
    strcpy(w->path, path ? path : "");
    w->form = opt->form;
    w->precision = opt->precision;
    w->L = opt->levels;
    w->sym = tw_tensor_sym_of(opt->family);
    tw_container_write_options co;
    memset(&co, 0, sizeof co);
    co.size = sizeof co;
    co.file_kind = TW_FILE_TENSOR;
    co.threads = opt->threads;
    co.zstd_level = 3;
    tw_result rc = tw_container_writer_create(path, &co, &w->cw, err);
    tw_container_writer *cw = w->cw;
    if (rc == TW_OK) rc = tw_container_writer_set_i64(cw, "tensor.form", opt->form, err);
    if (rc == TW_OK) rc = tw_container_writer_set_i64(cw, "tensor.precision", opt->precision, err);
    if (rc == TW_OK) rc = tw_container_writer_set_i64(cw, "tensor.levels", opt->levels, err);
    if (rc == TW_OK) rc = tw_container_writer_set_f64(cw, "tensor.eps", opt->eps, err);
    if (rc == TW_OK) rc = tw_container_writer_set_i64(cw, "tensor.symmetry", w->sym, err);
    if (rc == TW_OK) rc = tw_container_writer_set_i64(cw, "tensor.chunk_entries", TW_TENSOR_CHUNK, err);
    if (rc == TW_OK) rc = tw_container_writer_set_i64(cw, "tensor.shard_index", opt->shard_index, err);
    if (rc == TW_OK) rc = tw_container_writer_set_i64(cw, "tensor.shard_count", scount, err);
    if (rc == TW_OK) rc = tw_container_writer_set_string(cw, "tensor.writer", "triwave " TW_VERSION_STRING, err);
    if (rc == TW_OK && opt->params_json)
        rc = tw_container_writer_set_string(cw, "tensor.params_json", opt->params_json, err);
    if (rc == TW_OK && placement)
        rc = tw_container_writer_set_string(cw, "tensor.placement", placement, err);
    for (unsigned s = 0; s < 3 && rc == TW_OK; s++) rc = tw_tw_put_family(w, s, opt->family[s], err);
    if (rc != TW_OK) {
        tw_tensor_writer_destroy(w);
        return rc;
    }
    *out = w;
    return TW_OK;
}

/* Returns the container writer and L; see tensor_internal.h. */
tw_container_writer *tw_tensor_writer_container(tw_tensor_writer *w, unsigned *levels)
{
    *levels = w->L;
    return w->cw;
}

/* Returns 1 when tuple (la, ta, xa) <= (lb, tb, xb) lexicographically. */
static int tw_tw_le(unsigned la, unsigned ta, uint64_t xa, unsigned lb, unsigned tb, uint64_t xb)
{
    if (la != lb) return la < lb;
    if (ta != tb) return ta < tb;
    return xa <= xb;
}

/* The slot pairs (a, b), a < b, that the mask makes permutable. */
static const int tw_tw_pairs[3][2] = {{0, 1}, {1, 2}, {0, 2}};

/* Validates a block key against the writer's form, L and symmetry. */
static tw_result tw_tw_check_key(const tw_tensor_writer *w, const tw_tensor_block_key *k,
                                 tw_error *err)
{
    unsigned want = w->form == TW_TENSOR_SEPARABLE ? 1 : 2;
    if (k->dims != want)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block dims %u, but a %s file holds "
                            "dims %u blocks", w->path, k->dims,
                            want == 1 ? "separable" : "materialized", want);
    for (int s = 0; s < 3; s++) {
        if (k->level[s] >= w->L)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block slot %d level %u not "
                                "below L = %u", w->path, s, k->level[s], w->L);
        if (k->type[s] > (k->dims == 1 ? 1 : 3) ||
            (k->dims == 2 && k->type[s] == TW_BASIS_AA && k->level[s] != 0))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block slot %d type %u at "
                                "level %u is not a %uD block type", w->path, s, k->type[s],
                                k->level[s], k->dims);
    }
    if (k->dims == 1)
        for (int p = 0; p < 3; p++) {
            int a = tw_tw_pairs[p][0], b = tw_tw_pairs[p][1];
            if ((w->sym >> p & 1) &&
                !tw_tw_le(k->level[a], k->type[a], 0, k->level[b], k->type[b], 0))
                return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: 1D block (levels %u %u %u, "
                                    "types %u %u %u) is not canonical: slots %d and %d have equal "
                                    "families, so (level, type) must not decrease", w->path,
                                    k->level[0], k->level[1], k->level[2], k->type[0],
                                    k->type[1], k->type[2], a, b);
        }
    return TW_OK;
}

/* Appends the first local key of a chunk. */
static int tw_tw_push_chunk(tw_tensor_writer *w, uint64_t first)
{
    if (w->nchunks == w->chunk_cap) {
        uint64_t nc = w->chunk_cap ? 2 * w->chunk_cap : 256;
        uint64_t *p = realloc(w->chunk_first, (size_t)nc * sizeof *p);
        if (!p) return -1;
        w->chunk_first = p;
        w->chunk_cap = nc;
    }
    w->chunk_first[w->nchunks++] = first;
    return 0;
}

/* Checks the call of add_block before any entry is read: writer state, key (valid, after the
 * previous one), pointers, and stats consistent with n. */
static tw_result tw_tw_check_call(const tw_tensor_writer *w, const tw_tensor_block_key *key,
                                  uint64_t packed, size_t n, const uint32_t *idx,
                                  const double *value, const tw_prune_stats *stats,
                                  tw_error *err)
{
    if (w->failed) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: writer failed earlier",
                                       w->path);
    tw_result rc = tw_tw_check_key(w, key, err);
    if (rc != TW_OK) return rc;
    if (w->have_last && packed <= w->last_packed)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block key %016llx is not after "
                            "the previous %016llx (blocks must come in increasing "
                            "tw_tensor_block_key_pack order, each once)", w->path,
                            (unsigned long long)packed, (unsigned long long)w->last_packed);
    if (n && (!idx || !value))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: NULL idx or value", w->path);
    if (stats && stats->kept != n)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block %016llx: stats.kept %llu "
                            "but %zu entries given", w->path, (unsigned long long)packed,
                            (unsigned long long)stats->kept, n);
    if (stats && stats->skipped && n)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block %016llx: skipped block with "
                            "%zu entries", w->path, (unsigned long long)packed, n);
    return TW_OK;
}

/* Fills loc[s] with the local position of each slot of entry e (indices x) inside the
 * block, after checking that every index lies in the key's blocks (ns = slot counts). */
static tw_result tw_tw_entry_local(const tw_tensor_writer *w, const tw_tensor_block_key *key,
                                   uint64_t packed, const uint64_t ns[3], size_t e,
                                   const uint32_t x[3], uint64_t loc[3], tw_error *err)
{
    for (int s = 0; s < 3; s++) {
        if (key->dims == 1) {
            if (x[s] >= ns[s])
                return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block %016llx entry %zu: "
                                    "translate %u of slot %d not below 2^%u", w->path,
                                    (unsigned long long)packed, e, x[s], s, key->level[s]);
            loc[s] = x[s];
            continue;
        }
        unsigned t = 99, l = 99;
        loc[s] = 0;
        if (x[s] < (1u << (2 * w->L))) tw_tface_split(w->L, x[s], &t, &l, &loc[s]);
        if (t != key->type[s] || l != key->level[s])
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block %016llx entry %zu: face "
                                "index %u of slot %d is not in the block's 2D block (type %u, "
                                "level %u)", w->path, (unsigned long long)packed, e, x[s], s,
                                key->type[s], key->level[s]);
    }
    return TW_OK;
}

/* Checks that entry e (indices x) is canonical over the slot pairs the symmetry permutes. */
static tw_result tw_tw_entry_canonical(const tw_tensor_writer *w, const tw_tensor_block_key *key,
                                       uint64_t packed, size_t e, const uint32_t x[3],
                                       tw_error *err)
{
    for (int p = 0; p < 3; p++) {
        int a = tw_tw_pairs[p][0], b = tw_tw_pairs[p][1];
        int ok = key->dims == 2 ? x[a] <= x[b]
                                : tw_tw_le(key->level[a], key->type[a], x[a], key->level[b],
                                           key->type[b], x[b]);
        if ((w->sym >> p & 1) && !ok)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block %016llx entry %zu "
                                "(%u %u %u) is not canonical for slots %d, %d (equal "
                                "families; docs/FORMAT.md §Symmetry)", w->path,
                                (unsigned long long)packed, e, x[0], x[1], x[2], a, b);
    }
    return TW_OK;
}

/* Validates the n entries of a block (ranges, canonical order, sorted and unique, values
 * finite and nonzero in the stored precision) and fills lk[e] with their local keys
 * (slot counts ns); *kept_energy and *max_kept receive Σ v² and max |v|. */
static tw_result tw_tw_local_keys(const tw_tensor_writer *w, const tw_tensor_block_key *key,
                                  uint64_t packed, const uint64_t ns[3], size_t n,
                                  const uint32_t *idx, const double *value, uint64_t *lk,
                                  double *kept_energy, double *max_kept, tw_error *err)
{
    *kept_energy = *max_kept = 0;
    for (size_t e = 0; e < n; e++) {
        uint64_t loc[3];
        const uint32_t *x = idx + 3 * e;
        tw_result rc = tw_tw_entry_local(w, key, packed, ns, e, x, loc, err);
        if (rc == TW_OK) rc = tw_tw_entry_canonical(w, key, packed, e, x, err);
        if (rc != TW_OK) return rc;
        lk[e] = (loc[0] * ns[1] + loc[1]) * ns[2] + loc[2];
        if (e > 0 && lk[e] <= lk[e - 1])
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block %016llx entry %zu "
                                "(%u %u %u) is not after the previous one: entries must be "
                                "sorted by (i,j,k) and unique", w->path,
                                (unsigned long long)packed, e, x[0], x[1], x[2]);
        double v = value[e];
        double stored = w->precision == TW_PRECISION_F32 ? (double)(float)v : v;
        if (!isfinite(stored) || stored == 0)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: block %016llx entry %zu: value "
                                "%g is %s%s", w->path, (unsigned long long)packed, e, v,
                                isfinite(stored) ? "zero" : "not finite",
                                w->precision == TW_PRECISION_F32 ? " in float32" : "");
        *kept_energy += v * v;
        if (fabs(v) > *max_kept) *max_kept = fabs(v);
    }
    return TW_OK;
}

/* Makes room for one more index record; returns 0 or -1 (out of memory). */
static int tw_tw_grow_index(tw_tensor_writer *w)
{
    if (w->nblocks < w->cap) return 0;
    size_t nc = w->cap ? 2 * w->cap : 256;
    uint8_t *p = realloc(w->index, nc * TW_TENSOR_RECORD);
    if (!p) return -1;
    w->index = p;
    w->cap = nc;
    return 0;
}

/* Writes the n entries (local keys lk, values) of block `ordinal` as chunks of
 * TW_TENSOR_CHUNK entries (u64 keys when wide, else u32; values in the file's precision);
 * *chunks receives the chunk count.  A failure marks the writer failed. */
static tw_result tw_tw_write_chunks(tw_tensor_writer *w, uint64_t ordinal, size_t n,
                                    const uint64_t *lk, const double *value, int wide,
                                    uint32_t *chunks, tw_error *err)
{
    size_t ks = wide ? 8 : 4, vs = w->precision == TW_PRECISION_F32 ? 4 : 8;
    *chunks = 0;
    for (size_t start = 0; start < n; start += TW_TENSOR_CHUNK, (*chunks)++) {
        size_t m = n - start < TW_TENSOR_CHUNK ? n - start : TW_TENSOR_CHUNK;
        uint8_t *kb = malloc(m * ks), *vb = malloc(m * vs);
        if (!kb || !vb || tw_tw_push_chunk(w, lk[start]) != 0) {
            free(kb);
            free(vb);
            w->failed = 1;
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", w->path);
        }
        for (size_t e = 0; e < m; e++) {
            if (wide) {
                memcpy(kb + 8 * e, &lk[start + e], 8);
            } else {
                uint32_t k32 = (uint32_t)lk[start + e];
                memcpy(kb + 4 * e, &k32, 4);
            }
            if (vs == 4) {
                float f = (float)value[start + e];
                memcpy(vb + 4 * e, &f, 4);
            } else {
                memcpy(vb + 8 * e, &value[start + e], 8);
            }
        }
        uint64_t ckey = ordinal << 32 | *chunks;
        tw_result rc = tw_container_writer_add_owned(w->cw, TW_TK_KEYS, ckey,
                                                     wide ? TW_ELEM_U64 : TW_ELEM_U32, m, kb,
                                                     TW_HINT_SORTED, err);
        if (rc == TW_OK)
            rc = tw_container_writer_add_owned(w->cw, TW_TK_VALUES, ckey,
                                               vs == 4 ? TW_ELEM_F32 : TW_ELEM_F64, m, vb,
                                               TW_HINT_FLOAT, err);
        else
            free(vb);
        if (rc != TW_OK) {
            w->failed = 1;
            return rc;
        }
    }
    return TW_OK;
}

/* Appends the 64-byte index record of a block (key, entries, prune report, chunk count). */
static void tw_tw_put_record(tw_tensor_writer *w, uint64_t packed, size_t n,
                             const tw_prune_stats *st, uint32_t chunks)
{
    uint8_t *r = w->index + w->nblocks * TW_TENSOR_RECORD;
    memset(r, 0, TW_TENSOR_RECORD);
    uint64_t bits;
    tw_put64(r + 0, packed);
    tw_put64(r + 8, n);
    tw_put64(r + 16, st->dropped);
    memcpy(&bits, &st->kept_energy, 8);
    tw_put64(r + 24, bits);
    memcpy(&bits, &st->dropped_energy, 8);
    tw_put64(r + 32, bits);
    memcpy(&bits, &st->max_dropped, 8);
    tw_put64(r + 40, bits);
    memcpy(&bits, &st->max_kept, 8);
    tw_put64(r + 48, bits);
    tw_put32(r + 56, st->skipped ? 1 : 0);
    tw_put32(r + 60, chunks);
    w->nblocks++;
}

/* Adds a block; see tensor.h. */
tw_result tw_tensor_writer_add_block(tw_tensor_writer *w, const tw_tensor_block_key *key,
                                     size_t n, const uint32_t *idx, const double *value,
                                     const tw_prune_stats *stats, tw_error *err)
{
    if (!w || !key) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "NULL writer or key");
    uint64_t packed = tw_tensor_block_key_pack(key);
    tw_result rc = tw_tw_check_call(w, key, packed, n, idx, value, stats, err);
    if (rc != TW_OK) return rc;
    uint64_t ns[3], range = 1;
    for (int s = 0; s < 3; s++) {
        ns[s] = tw_tslot_count(key->dims, key->type[s], key->level[s]);
        range *= ns[s];
    }
    uint64_t *lk = malloc((n ? n : 1) * sizeof *lk);
    if (!lk) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory (%zu entries)",
                                 w->path, n);
    tw_prune_stats st = stats ? *stats : (tw_prune_stats){.kept = n};
    double kept_energy, max_kept;
    rc = tw_tw_local_keys(w, key, packed, ns, n, idx, value, lk, &kept_energy, &max_kept, err);
    if (rc == TW_OK && tw_tw_grow_index(w) != 0)
        rc = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", w->path);
    uint32_t chunks = 0;
    if (rc == TW_OK)
        rc = tw_tw_write_chunks(w, w->nblocks, n, lk, value, range > ((uint64_t)1 << 32),
                                &chunks, err);
    free(lk);
    if (rc != TW_OK) return rc;
    if (!stats) {
        st.kept_energy = kept_energy;
        st.max_kept = max_kept;
    }
    tw_tw_put_record(w, packed, n, &st, chunks);
    w->last_packed = packed;
    w->have_last = 1;
    return TW_OK;
}

/* Writes index + chunk table and finishes the container; see tensor.h. */
tw_result tw_tensor_writer_finish(tw_tensor_writer *w, tw_error *err)
{
    if (!w) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "NULL writer");
    if (w->failed) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: writer failed earlier",
                                       w->path);
    tw_result rc = tw_container_writer_add_block(w->cw, TW_TK_INDEX, 0, TW_ELEM_U8,
                                                 (uint64_t)w->nblocks * TW_TENSOR_RECORD,
                                                 w->index, TW_HINT_NONE, err);
    if (rc == TW_OK)
        rc = tw_container_writer_add_block(w->cw, TW_TK_CHUNK_FIRST, 0, TW_ELEM_U64, w->nchunks,
                                           w->chunk_first, TW_HINT_SORTED, err);
    if (rc == TW_OK) rc = tw_container_writer_finish(w->cw, err);
    if (rc != TW_OK) w->failed = 1;
    return rc;
}

/* Frees the writer; see tensor.h. */
void tw_tensor_writer_destroy(tw_tensor_writer *w)
{
    if (!w) return;
    tw_container_writer_destroy(w->cw);
    free(w->index);
    free(w->chunk_first);
    free(w->path);
    free(w);
}
