/* tensor_reader.c — opens a tensor file on top of the container reader: validates the tensor
 * metadata and block index against the table, rebuilds the families from their stored
 * filters, decodes chunks (local keys → indices), answers C_ijk lookups for either storage
 * form with symmetric storage expanded, and verifies every tensor invariant. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "format/container/container_internal.h"
#include "format/tensor/tensor_internal.h"

/* ---- open --------------------------------------------------------------------------- */

/* Reads an i64 metadata key into *v, requiring lo <= *v <= hi. */
static tw_result tw_tr_i64(tw_container *c, const char *key, int64_t lo, int64_t hi,
                           int64_t *v, tw_error *err)
{
    tw_result rc = tw_container_meta_i64(c, key, v, err);
    if (rc != TW_OK) {
        if (rc == TW_ERR_NOT_FOUND)
            tw_error_set(err, TW_ERR_CORRUPT, "%s: tensor metadata '%s' is missing",
                         tw_container_path(c), key);
        return TW_ERR_CORRUPT;
    }
    if (*v < lo || *v > hi)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: tensor metadata '%s' = %lld, not in "
                            "%lld..%lld", tw_container_path(c), key, (long long)*v,
                            (long long)lo, (long long)hi);
    return TW_OK;
}

/* Rebuilds the family of slot s from its stored name and filter. */
static tw_result tw_tr_family(tw_tensor *t, unsigned s, tw_error *err)
{
    tw_container *c = t->c;
    char key[64];
    const char *name;
    const double *h;
    size_t n;
    snprintf(key, sizeof key, "tensor.family%u.name", s);
    tw_result rc = tw_container_meta_string(c, key, &name, err);
    if (rc == TW_OK) {
        snprintf(key, sizeof key, "tensor.family%u.filter", s);
        rc = tw_container_meta_f64_array(c, key, &h, &n, err);
    }
    if (rc != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: tensor metadata for family %u is missing "
                            "or mistyped", tw_container_path(c), s);
    if (n < 2 || n > 1024)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: %s has %zu coefficients (want 2..1024)",
                            tw_container_path(c), key, n);
    /* a built-in name whose filter matches (tw_family_matches) keeps its built-in handle */
    tw_family *f = NULL;
    if (tw_family_create(name, &f, NULL) == TW_OK && tw_family_is_builtin(f) &&
        tw_family_matches(f, h, n)) {
        t->family[s] = f;
        return TW_OK;
    }
    tw_family_destroy(f);
    tw_error e;
    rc = tw_family_from_filter(name, h, n, &t->family[s], &e);
    if (rc != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: stored filter of family %u ('%s') is "
                            "invalid: %s", tw_container_path(c), s, name, e.message);
    return TW_OK;
}

/* Validates one index record r of block b and fills blk. */
static tw_result tw_tr_record(tw_tensor *t, size_t b, const uint8_t *r, tw_tblock *blk,
                              tw_error *err)
{
    const char *p = tw_container_path(t->c);
    uint64_t packed = tw_get64(r);
    unsigned want = t->form == TW_TENSOR_SEPARABLE ? 1 : 2;
    if (tw_tensor_block_key_unpack(packed, &blk->key) != TW_OK || blk->key.dims != want)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: index record %zu: key %016llx is not a "
                            "dims-%u block key", p, b, (unsigned long long)packed, want);
    for (int s = 0; s < 3; s++) {
        unsigned l = blk->key.level[s], ty = blk->key.type[s];
        if (l >= t->L || ty > (want == 1 ? 1u : 3u) || (want == 2 && ty == TW_BASIS_AA && l))
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: index record %zu: slot %d (type %u, "
                                "level %u) invalid for L = %u", p, b, s, ty, l, t->L);
        blk->n[s] = tw_tslot_count(want, ty, l);
    }
    blk->range = blk->n[0] * blk->n[1] * blk->n[2];
    if (b > 0 && packed <= t->blocks[b - 1].packed)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: index record %zu: key %016llx not after "
                            "%016llx", p, b, (unsigned long long)packed,
                            (unsigned long long)t->blocks[b - 1].packed);
    blk->packed = packed;
    blk->entries = tw_get64(r + 8);
    blk->stats.kept = blk->entries;
    blk->stats.dropped = tw_get64(r + 16);
    uint64_t bits;
    double *d[4] = {&blk->stats.kept_energy, &blk->stats.dropped_energy, &blk->stats.max_dropped,
                    &blk->stats.max_kept};
    for (int i = 0; i < 4; i++) {
        bits = tw_get64(r + 24 + 8 * i);
        memcpy(d[i], &bits, 8);
    }
    blk->stats.skipped = tw_get32(r + 56);
    blk->chunks = tw_get32(r + 60);
    if (blk->stats.skipped > 1 || (blk->stats.skipped && blk->entries))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: index record %zu: skipped = %u with %llu "
                            "entries", p, b, blk->stats.skipped,
                            (unsigned long long)blk->entries);
    if (blk->entries > blk->range)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: index record %zu: %llu entries exceed the "
                            "block's %llu positions", p, b, (unsigned long long)blk->entries,
                            (unsigned long long)blk->range);
    uint64_t want_chunks = (blk->entries + t->chunk - 1) / t->chunk;
    if (blk->chunks != want_chunks)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: index record %zu: %u chunks for %llu "
                            "entries (want %llu)", p, b, blk->chunks,
                            (unsigned long long)blk->entries, (unsigned long long)want_chunks);
    return TW_OK;
}

/* Locates and checks the two container blocks of every chunk. */
static tw_result tw_tr_chunks(tw_tensor *t, tw_error *err)
{
    tw_container *c = t->c;
    const char *p = tw_container_path(c);
    if (t->nchunks > tw_container_block_count(c))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: index lists %llu chunks but the file has "
                            "%zu blocks", p, (unsigned long long)t->nchunks,
                            tw_container_block_count(c));
    size_t nc = (size_t)t->nchunks;
    t->chunk_keys = malloc((nc ? nc : 1) * sizeof *t->chunk_keys);
    t->chunk_vals = malloc((nc ? nc : 1) * sizeof *t->chunk_vals);
    t->chunk_first = malloc((nc ? nc : 1) * sizeof *t->chunk_first);
    if (!t->chunk_keys || !t->chunk_vals || !t->chunk_first)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", p);
    size_t fi;
    tw_container_block_info fb;
    if (tw_container_find(c, TW_TK_CHUNK_FIRST, 0, &fi) != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: chunk table block (kind 0x%04x) missing",
                            p, TW_TK_CHUNK_FIRST);
    tw_container_block_info_at(c, fi, &fb);
    if (fb.elem != TW_ELEM_U64 || fb.count != t->nchunks)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: chunk table has %llu %s elements, want %llu "
                            "u64", p, (unsigned long long)fb.count, tw_elem_type_name(fb.elem),
                            (unsigned long long)t->nchunks);
    tw_result rc = tw_container_block_read(c, fi, t->chunk_first, nc * 8, err);
    if (rc != TW_OK) return rc;
    uint64_t wide_vs = t->precision == TW_PRECISION_F32 ? TW_ELEM_F32 : TW_ELEM_F64;
    for (size_t b = 0; b < t->nblocks; b++) {
        tw_tblock *blk = &t->blocks[b];
        int wide = blk->range > ((uint64_t)1 << 32);
        for (uint32_t ch = 0; ch < blk->chunks; ch++) {
            uint64_t g = blk->first_chunk + ch;
            uint64_t ckey = (uint64_t)b << 32 | ch;
            uint64_t want = ch + 1 < blk->chunks ? t->chunk : blk->entries - (uint64_t)ch * t->chunk;
            tw_container_block_info kb, vb;
            if (tw_container_find(c, TW_TK_KEYS, ckey, &t->chunk_keys[g]) != TW_OK ||
                tw_container_find(c, TW_TK_VALUES, ckey, &t->chunk_vals[g]) != TW_OK)
                return tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu chunk %u: key or value "
                                    "stream missing", p, b, ch);
            tw_container_block_info_at(c, t->chunk_keys[g], &kb);
            tw_container_block_info_at(c, t->chunk_vals[g], &vb);
            if (kb.elem != (wide ? TW_ELEM_U64 : TW_ELEM_U32) || vb.elem != wide_vs ||
                kb.count != want || vb.count != want)
                return tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu chunk %u: streams of "
                                    "%llu %s keys and %llu %s values, want %llu %s and %s", p, b,
                                    ch, (unsigned long long)kb.count, tw_elem_type_name(kb.elem),
                                    (unsigned long long)vb.count, tw_elem_type_name(vb.elem),
                                    (unsigned long long)want, wide ? "u64" : "u32",
                                    tw_elem_type_name((tw_elem_type)wide_vs));
            if (t->chunk_first[g] >= blk->range)
                return tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu chunk %u: first key %llu "
                                    "out of range", p, b, ch,
                                    (unsigned long long)t->chunk_first[g]);
            blk->stored_bytes += kb.stored_size + vb.stored_size;
            blk->decoded_bytes += kb.decoded_size + vb.decoded_size;
        }
    }
    return TW_OK;
}

/* Reads metadata, families and the index into t. */
static tw_result tw_tr_load(tw_tensor *t, tw_error *err)
{
    tw_container *c = t->c;
    const char *p = tw_container_path(c);
    if (tw_container_file_kind(c) != TW_FILE_TENSOR)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: file kind %u is not a tensor (%u)", p,
                            tw_container_file_kind(c), TW_FILE_TENSOR);
    int64_t v;
    tw_result rc;
    if ((rc = tw_tr_i64(c, "tensor.form", 1, 2, &v, err)) != TW_OK) return rc;
    t->form = (tw_tensor_form)v;
    if ((rc = tw_tr_i64(c, "tensor.precision", 1, 2, &v, err)) != TW_OK) return rc;
    t->precision = (tw_precision)v;
    if ((rc = tw_tr_i64(c, "tensor.levels", 1, TW_TENSOR_MAX_LEVELS, &v, err)) != TW_OK) return rc;
    t->L = (unsigned)v;
    if ((rc = tw_tr_i64(c, "tensor.chunk_entries", TW_TENSOR_CHUNK_MIN, TW_TENSOR_CHUNK_MAX, &v, err)))
        return rc;
    if (v & (v - 1))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: tensor.chunk_entries = %lld is not a power "
                            "of two", p, (long long)v);
    t->chunk = (uint64_t)v;
    if ((rc = tw_tr_i64(c, "tensor.shard_count", 1, UINT32_MAX, &v, err)) != TW_OK) return rc;
    t->shard_count = (uint32_t)v;
    if ((rc = tw_tr_i64(c, "tensor.shard_index", 0, t->shard_count - 1, &v, err)) != TW_OK)
        return rc;
    t->shard_index = (uint32_t)v;
    if (tw_container_meta_f64(c, "tensor.eps", &t->eps, NULL) != TW_OK || !(t->eps >= 0) ||
        !isfinite(t->eps))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: tensor metadata 'tensor.eps' missing or "
                            "not a finite value >= 0", p);
    if (tw_container_meta_string(c, "tensor.writer", &t->writer, NULL) != TW_OK)
        t->writer = "unknown";
    if (tw_container_meta_string(c, "tensor.params_json", &t->params, NULL) != TW_OK)
        t->params = NULL;
    if (tw_container_meta_string(c, "tensor.placement", &t->placement, NULL) != TW_OK)
        t->placement = NULL;
    for (unsigned s = 0; s < 3; s++)
        if ((rc = tw_tr_family(t, s, err)) != TW_OK) return rc;
    t->sym = tw_tensor_sym_of((const tw_family *const *)t->family);
    if ((rc = tw_tr_i64(c, "tensor.symmetry", 0, 7, &v, err)) != TW_OK) return rc;
    if ((unsigned)v != t->sym)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: tensor.symmetry = %lld but the stored "
                            "filters imply %u", p, (long long)v, t->sym);
    if ((rc = tw_tensor_subset_load(t, err)) != TW_OK) return rc;
    size_t ii;
    tw_container_block_info ib;
    if (tw_container_find(c, TW_TK_INDEX, 0, &ii) != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: tensor block index (kind 0x%04x) missing", p,
                            TW_TK_INDEX);
    tw_container_block_info_at(c, ii, &ib);
    if (ib.elem != TW_ELEM_U8 || ib.count % TW_TENSOR_RECORD)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: tensor block index has %llu %s elements, "
                            "not a multiple of %u bytes", p, (unsigned long long)ib.count,
                            tw_elem_type_name(ib.elem), TW_TENSOR_RECORD);
    t->nblocks = (size_t)(ib.count / TW_TENSOR_RECORD);
    const void *data;
    void *owned;
    if ((rc = tw_container_block_load(c, ii, &data, &owned, err)) != TW_OK) return rc;
    t->blocks = calloc(t->nblocks ? t->nblocks : 1, sizeof *t->blocks);
    if (!t->blocks) {
        free(owned);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", p);
    }
    for (size_t b = 0; b < t->nblocks && rc == TW_OK; b++) {
        rc = tw_tr_record(t, b, (const uint8_t *)data + b * TW_TENSOR_RECORD, &t->blocks[b], err);
        t->blocks[b].first_chunk = t->nchunks;
        t->nchunks += t->blocks[b].chunks;
    }
    free(owned);
    if (rc != TW_OK) return rc;
    return tw_tr_chunks(t, err);
}

/* Opens a tensor file; see tensor.h. */
tw_result tw_tensor_open(const char *path, const tw_container_open_options *opt, tw_tensor **out,
                         tw_error *err)
{
    *out = NULL;
    tw_tensor *t = calloc(1, sizeof *t);
    if (!t) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    t->refs = 1;
    pthread_mutex_init(&t->mu, NULL);
    tw_result rc = tw_container_open(path, opt, &t->c, err);
    if (rc == TW_OK) rc = tw_tr_load(t, err);
    if (rc != TW_OK) {
        tw_tensor_release(t);
        return rc;
    }
    *out = t;
    return TW_OK;
}

/* Adds a reference. */
tw_tensor *tw_tensor_retain(tw_tensor *t)
{
    if (t) __atomic_add_fetch(&t->refs, 1, __ATOMIC_ACQ_REL);
    return t;
}

/* Drops a reference; the last frees. */
void tw_tensor_release(tw_tensor *t)
{
    if (!t || __atomic_sub_fetch(&t->refs, 1, __ATOMIC_ACQ_REL) != 0) return;
    for (int i = 0; i < TW_TENSOR_CACHE_CHUNKS; i++) {
        free(t->cache[i].keys);
        free(t->cache[i].values);
    }
    if (t->expanded) {
        size_t ne = (size_t)(2 * t->L) * (2 * t->L) * (2 * t->L);
        for (size_t i = 0; i < ne; i++) {
            free(t->expanded[i].x);
            free(t->expanded[i].v);
            free(t->expanded[i].order);
        }
        free(t->expanded);
    }
    for (int s = 0; s < 3; s++) tw_family_destroy(t->family[s]);
    free(t->blocks);
    free(t->chunk_keys);
    free(t->chunk_vals);
    free(t->chunk_first);
    pthread_mutex_destroy(&t->mu);
    tw_container_release(t->c);
    free(t);
}

/* ---- getters ------------------------------------------------------------------------ */

tw_container *tw_tensor_container(const tw_tensor *t) { return t->c; }
tw_tensor_form tw_tensor_get_form(const tw_tensor *t) { return t->form; }
tw_precision tw_tensor_get_precision(const tw_tensor *t) { return t->precision; }
unsigned tw_tensor_levels(const tw_tensor *t) { return t->L; }
double tw_tensor_eps(const tw_tensor *t) { return t->eps; }
unsigned tw_tensor_symmetry(const tw_tensor *t) { return t->sym; }
int tw_tensor_is_symmetric(const tw_tensor *t) { return t->sym == 7; }
const char *tw_tensor_params_json(const tw_tensor *t) { return t->params; }

const char *tw_tensor_placement(const tw_tensor *t) { return t->placement; }
const char *tw_tensor_writer_version(const tw_tensor *t) { return t->writer; }
size_t tw_tensor_block_count(const tw_tensor *t) { return t->nblocks; }
uint64_t tw_tensor_bytes_decompressed(const tw_tensor *t) { return tw_container_bytes_decompressed(t->c); }
/* Returns the decode time so far; see tensor.h. */
double tw_tensor_decode_seconds(const tw_tensor *t)
{
    return (double)__atomic_load_n(&t->decode_ns, __ATOMIC_RELAXED) * 1e-9;
}

/* Returns family of a slot. */
const tw_family *tw_tensor_family(const tw_tensor *t, unsigned slot)
{
    return slot < 3 ? t->family[slot] : NULL;
}

/* Writes shard info. */
void tw_tensor_shard(const tw_tensor *t, uint32_t *index, uint32_t *count)
{
    if (index) *index = t->shard_index;
    if (count) *count = t->shard_count;
}

/* Sums the blocks' prune stats. */
void tw_tensor_prune_totals(const tw_tensor *t, tw_prune_stats *total)
{
    memset(total, 0, sizeof *total);
    for (size_t b = 0; b < t->nblocks; b++) {
        const tw_prune_stats *s = &t->blocks[b].stats;
        total->kept += s->kept;
        total->dropped += s->dropped;
        total->kept_energy += s->kept_energy;
        total->dropped_energy += s->dropped_energy;
        if (s->max_dropped > total->max_dropped) total->max_dropped = s->max_dropped;
        if (s->max_kept > total->max_kept) total->max_kept = s->max_kept;
        total->skipped += s->skipped;
    }
}

/* Fills block info. */
tw_result tw_tensor_block_info_at(const tw_tensor *t, size_t b, tw_tensor_block_info *info)
{
    if (b >= t->nblocks) return TW_ERR_RANGE;
    const tw_tblock *blk = &t->blocks[b];
    info->key = blk->key;
    info->stats = blk->stats;
    info->entries = blk->entries;
    info->chunks = blk->chunks;
    info->stored_bytes = blk->stored_bytes;
    info->decoded_bytes = blk->decoded_bytes;
    return TW_OK;
}

/* Returns the stored block with a packed key (binary search) or NULL. */
const tw_tblock *tw_tensor_block_by_packed(const tw_tensor *t, uint64_t packed)
{
    size_t lo = 0, hi = t->nblocks;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (t->blocks[mid].packed < packed) lo = mid + 1;
        else hi = mid;
    }
    return lo < t->nblocks && t->blocks[lo].packed == packed ? &t->blocks[lo] : NULL;
}

/* Finds a block by key. */
tw_result tw_tensor_find_block(const tw_tensor *t, const tw_tensor_block_key *key, size_t *b)
{
    const tw_tblock *blk = tw_tensor_block_by_packed(t, tw_tensor_block_key_pack(key));
    if (!blk) return TW_ERR_NOT_FOUND;
    *b = (size_t)(blk - t->blocks);
    return TW_OK;
}

/* ---- decoding ----------------------------------------------------------------------- */

/* Replaces a container read error in err by one that names the tensor block (number, key,
 * per-slot levels and types) and chunk, keeping the container's message; returns rc. */
static tw_result tw_tr_name_block(const tw_tensor *t, const tw_tblock *blk, uint32_t chunk,
                                  tw_result rc, tw_error *err)
{
    if (!err) return rc;
    char inner[sizeof err->message];
    snprintf(inner, sizeof inner, "%s", err->message);
    const tw_tensor_block_key *k = &blk->key;
    return tw_error_set(err, rc, "tensor block %zu (key %016llx: levels %u,%u,%u, types "
                        "%u,%u,%u) chunk %u: %s", (size_t)(blk - t->blocks),
                        (unsigned long long)blk->packed, k->level[0], k->level[1], k->level[2],
                        k->type[0], k->type[1], k->type[2], chunk, inner);
}

static tw_result tw_tr_chunk_decode(tw_tensor *t, const tw_tblock *blk, uint32_t chunk,
                                    uint64_t **keys, double **values, size_t *n, tw_error *err);

/* tw_tensor_chunk_decode; values NULL decodes the keys only. */
static tw_result tw_tr_chunk_decode_timed(tw_tensor *t, const tw_tblock *blk, uint32_t chunk,
                                          uint64_t **keys, double **values, size_t *n,
                                          tw_error *err)
{
    uint64_t t0 = tw_now_ns();
    tw_result rc = tw_tr_chunk_decode(t, blk, chunk, keys, values, n, err);
    __atomic_fetch_add(&t->decode_ns, tw_now_ns() - t0, __ATOMIC_RELAXED);
    return rc == TW_OK ? rc : tw_tr_name_block(t, blk, chunk, rc, err);
}

/* Decodes one chunk, timing it and naming the block on failure; see tensor_internal.h. */
tw_result tw_tensor_chunk_decode(tw_tensor *t, const tw_tblock *blk, uint32_t chunk,
                                 uint64_t **keys, double **values, size_t *n, tw_error *err)
{
    return tw_tr_chunk_decode_timed(t, blk, chunk, keys, values, n, err);
}

/* Decodes one chunk of blk (no timing, the container's error as it is); values NULL skips
 * the value stream. */
static tw_result tw_tr_chunk_decode(tw_tensor *t, const tw_tblock *blk, uint32_t chunk,
                                    uint64_t **keys, double **values, size_t *n, tw_error *err)
{
    *keys = NULL;
    if (values) *values = NULL;
    *n = 0;
    uint64_t g = blk->first_chunk + chunk;
    tw_container_block_info kb, vb;
    tw_container_block_info_at(t->c, t->chunk_keys[g], &kb);
    tw_container_block_info_at(t->c, t->chunk_vals[g], &vb);
    size_t m = (size_t)kb.count;
    uint64_t *k = malloc((m ? m : 1) * sizeof *k);
    double *v = values ? malloc((m ? m : 1) * sizeof *v) : NULL;
    if (!k || (values && !v)) {
        free(k);
        free(v);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory decoding a chunk",
                            tw_container_path(t->c));
    }
    /* decode narrow streams into the tail of the wide arrays, then widen in place */
    tw_result rc;
    if (kb.elem == TW_ELEM_U32) {
        uint32_t *k32 = (uint32_t *)(void *)k + m;
        rc = tw_container_block_read(t->c, t->chunk_keys[g], k32, m * 4, err);
        for (size_t e = 0; rc == TW_OK && e < m; e++) k[e] = k32[e];
    } else {
        rc = tw_container_block_read(t->c, t->chunk_keys[g], k, m * 8, err);
    }
    if (!values) {
        /* keys only */
    } else if (rc == TW_OK && vb.elem == TW_ELEM_F32) {
        float *f = (float *)(void *)v + m;
        rc = tw_container_block_read(t->c, t->chunk_vals[g], f, m * 4, err);
        for (size_t e = 0; rc == TW_OK && e < m; e++) v[e] = f[e];
    } else if (rc == TW_OK) {
        rc = tw_container_block_read(t->c, t->chunk_vals[g], v, m * 8, err);
    }
    for (size_t e = 0; rc == TW_OK && e < m; e++) {
        if (k[e] >= blk->range || (e > 0 && k[e] <= k[e - 1]) ||
            (e == 0 && k[0] != t->chunk_first[g]))
            rc = tw_error_set(err, TW_ERR_CORRUPT, "%s: block %016llx chunk %u entry %zu: local "
                              "key %llu is out of range, out of order or not the chunk table's "
                              "first key", tw_container_path(t->c),
                              (unsigned long long)blk->packed, chunk, e,
                              (unsigned long long)k[e]);
    }
    if (rc != TW_OK) {
        free(k);
        free(v);
        return rc;
    }
    *keys = k;
    if (values) *values = v;
    *n = m;
    return TW_OK;
}

/* Converts local key lk of block blk into the three stored indices. */
static void tw_tr_unlocal(const tw_tensor *t, const tw_tblock *blk, uint64_t lk, uint32_t x[3])
{
    uint64_t loc[3];
    loc[2] = lk % blk->n[2];
    lk /= blk->n[2];
    loc[1] = lk % blk->n[1];
    loc[0] = lk / blk->n[1];
    for (int s = 0; s < 3; s++)
        x[s] = blk->key.dims == 1 ? (uint32_t)loc[s]
                                  : tw_tface_join(t->L, blk->key.type[s], blk->key.level[s], loc[s]);
}

/* Frees what block_load allocated. */
void tw_tensor_block_data_free(tw_tensor_block_data *d)
{
    if (!d) return;
    free(d->priv);
    memset(d, 0, sizeof *d);
}

/* Loads all chunks of a block; see tensor.h. */
tw_result tw_tensor_block_load(tw_tensor *t, size_t b, tw_tensor_block_data *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (b >= t->nblocks)
        return tw_error_set(err, TW_ERR_RANGE, "%s: block %zu >= block count %zu",
                            tw_container_path(t->c), b, t->nblocks);
    const tw_tblock *blk = &t->blocks[b];
    size_t n = (size_t)blk->entries;
    /* one allocation: idx (3n u32) then values (n f64), 8-aligned */
    size_t idx_bytes = (3 * n * sizeof(uint32_t) + 7) & ~(size_t)7;
    uint8_t *buf = malloc(idx_bytes + n * sizeof(double) + 8);
    if (!buf) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory loading block %zu "
                                  "(%zu entries)", tw_container_path(t->c), b, n);
    uint32_t *idx = (uint32_t *)(void *)buf;
    double *val = (double *)(void *)(buf + idx_bytes);
    /* a single raw f64 value stream is lent straight from the map instead of decoded (so its
     * bytes are counted once, by the view) */
    const void *view = NULL;
    if (blk->chunks == 1 && t->precision == TW_PRECISION_F64) {
        tw_container_block_info vb;
        tw_container_block_info_at(t->c, t->chunk_vals[blk->first_chunk], &vb);
        if (vb.codec == TW_CODEC_RAW &&
            tw_container_block_view(t->c, t->chunk_vals[blk->first_chunk], &view, NULL) != TW_OK)
            view = NULL;
    }
    size_t pos = 0;
    for (uint32_t ch = 0; ch < blk->chunks; ch++) {
        uint64_t *k;
        double *v = NULL;
        size_t m;
        tw_result rc = tw_tr_chunk_decode_timed(t, blk, ch, &k, view ? NULL : &v, &m, err);
        if (rc != TW_OK) {
            free(buf);
            return rc;
        }
        for (size_t e = 0; e < m; e++) tw_tr_unlocal(t, blk, k[e], idx + 3 * (pos + e));
        if (v) memcpy(val + pos, v, m * sizeof *v);
        pos += m;
        free(k);
        free(v);
    }
    out->n = n;
    out->idx = idx;
    out->value = view ? view : val;
    out->value_borrowed = view != NULL;
    out->priv = buf;
    return TW_OK;
}

/* ---- lookup ------------------------------------------------------------------------- */

/* Binary search of key in sorted keys[0..n); returns its position or n. */
static size_t tw_tr_bsearch(const uint64_t *keys, size_t n, uint64_t key)
{
    size_t lo = 0, hi = n;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (keys[mid] < key) lo = mid + 1;
        else hi = mid;
    }
    return lo < n && keys[lo] == key ? lo : n;
}

/* Looks a local key up through the chunk cache; see tensor_internal.h. */
tw_result tw_tensor_lookup(tw_tensor *t, const tw_tblock *blk, uint64_t local, double *value,
                           tw_error *err)
{
    *value = 0;
    if (blk->chunks == 0) return TW_OK;
    /* the last chunk whose first key is <= local */
    uint32_t lo = 0, hi = blk->chunks;
    while (hi - lo > 1) {
        uint32_t mid = lo + (hi - lo) / 2;
        if (t->chunk_first[blk->first_chunk + mid] <= local) lo = mid;
        else hi = mid;
    }
    if (local < t->chunk_first[blk->first_chunk + lo]) return TW_OK;
    uint64_t g = blk->first_chunk + lo;
    pthread_mutex_lock(&t->mu);
    for (int i = 0; i < TW_TENSOR_CACHE_CHUNKS; i++) {
        tw_tchunk *ch = &t->cache[i];
        if (ch->keys && ch->ordinal == g) {
            ch->stamp = ++t->stamp;
            size_t p = tw_tr_bsearch(ch->keys, ch->n, local);
            if (p < ch->n) *value = ch->values[p];
            pthread_mutex_unlock(&t->mu);
            return TW_OK;
        }
    }
    pthread_mutex_unlock(&t->mu);
    uint64_t *k;
    double *v;
    size_t m;
    tw_result rc = tw_tensor_chunk_decode(t, blk, lo, &k, &v, &m, err);
    if (rc != TW_OK) return rc;
    size_t p = tw_tr_bsearch(k, m, local);
    if (p < m) *value = v[p];
    pthread_mutex_lock(&t->mu);
    int victim = 0;
    for (int i = 0; i < TW_TENSOR_CACHE_CHUNKS; i++) {
        if (t->cache[i].keys && t->cache[i].ordinal == g) { /* another thread was faster */
            victim = -1;
            break;
        }
        if (!t->cache[i].keys || t->cache[i].stamp < t->cache[victim].stamp) victim = i;
        if (!t->cache[i].keys) break;
    }
    if (victim >= 0) {
        tw_tchunk *ch = &t->cache[victim];
        free(ch->keys);
        free(ch->values);
        ch->keys = k;
        ch->values = v;
        ch->n = m;
        ch->ordinal = g;
        ch->stamp = ++t->stamp;
        k = NULL;
        v = NULL;
    }
    pthread_mutex_unlock(&t->mu);
    free(k);
    free(v);
    return TW_OK;
}

/* Sorts tuples over permutable slot pairs; see tensor_internal.h. */
void tw_tensor_canon3(unsigned sym, uint64_t a[3], uint64_t b[3], uint64_t c[3], int perm[3])
{
    perm[0] = 0, perm[1] = 1, perm[2] = 2;
    static const int pairs[3][2] = {{0, 1}, {1, 2}, {0, 2}};
    /* for the full group three compare-swaps sort; for one pair one suffices */
    static const int order[3] = {0, 1, 0};
    for (int r = 0; r < 3; r++) {
        int pi = sym == 7 ? order[r] : (r == 0 ? (sym == 1 ? 0 : sym == 2 ? 1 : sym == 4 ? 2 : -1) : -1);
        if (pi < 0) break;
        int x = pairs[pi][0], y = pairs[pi][1];
        int gt = a[x] != a[y] ? a[x] > a[y] : b[x] != b[y] ? b[x] > b[y] : c[x] > c[y];
        if (gt) {
            uint64_t tmp;
            tmp = a[x], a[x] = a[y], a[y] = tmp;
            tmp = b[x], b[x] = b[y], b[y] = tmp;
            tmp = c[x], c[x] = c[y], c[y] = tmp;
            int tp = perm[x];
            perm[x] = perm[y], perm[y] = tp;
        }
    }
}

/* Returns the 1D factor value C_1D for per-slot (type, level, translate). */
static tw_result tw_tr_factor(tw_tensor *t, uint64_t ty[3], uint64_t lv[3], uint64_t x[3],
                              double *value, tw_error *err)
{
    int perm[3];
    tw_tensor_canon3(t->sym, lv, ty, x, perm);
    tw_tensor_block_key k = {1, {(uint8_t)ty[0], (uint8_t)ty[1], (uint8_t)ty[2]},
                             {(uint8_t)lv[0], (uint8_t)lv[1], (uint8_t)lv[2]}};
    const tw_tblock *blk = tw_tensor_block_by_packed(t, tw_tensor_block_key_pack(&k));
    *value = 0;
    if (!blk) return TW_OK;
    return tw_tensor_lookup(t, blk, (x[0] * blk->n[1] + x[1]) * blk->n[2] + x[2], value, err);
}

/* Returns C_ijk; see tensor.h. */
tw_result tw_tensor_get(tw_tensor *t, uint32_t i, uint32_t j, uint32_t k, double *value,
                        tw_error *err)
{
    *value = 0;
    uint32_t nf = 1u << (2 * t->L);
    if (i >= nf || j >= nf || k >= nf)
        return tw_error_set(err, TW_ERR_RANGE, "%s: face index (%u, %u, %u) not below 4^%u = %u",
                            tw_container_path(t->c), i, j, k, t->L, nf);
    uint32_t f[3] = {i, j, k};
    unsigned ty[3], lv[3];
    uint64_t loc[3];
    if (t->form == TW_TENSOR_MATERIALIZED) {
        uint64_t a[3] = {i, j, k}, z1[3] = {0, 0, 0}, z2[3] = {0, 0, 0};
        int perm[3];
        tw_tensor_canon3(t->sym, a, z1, z2, perm);
        for (int s = 0; s < 3; s++) tw_tface_split(t->L, (uint32_t)a[s], &ty[s], &lv[s], &loc[s]);
        tw_tensor_block_key key = {2, {(uint8_t)ty[0], (uint8_t)ty[1], (uint8_t)ty[2]},
                                   {(uint8_t)lv[0], (uint8_t)lv[1], (uint8_t)lv[2]}};
        const tw_tblock *blk = tw_tensor_block_by_packed(t, tw_tensor_block_key_pack(&key));
        if (!blk) return TW_OK;
        return tw_tensor_lookup(t, blk, (loc[0] * blk->n[1] + loc[1]) * blk->n[2] + loc[2], value,
                                err);
    }
    uint64_t vt[3], vl[3], vx[3], ut[3], ul[3], ux[3];
    for (int s = 0; s < 3; s++) {
        unsigned level, type, vk, uk;
        uint64_t tv, tu;
        tw_basis2_decode(t->L, f[s], &level, &type, &tv, &tu);
        tw_basis2_factors(type, &vk, &uk);
        vt[s] = vk, vl[s] = level, vx[s] = tv;
        ut[s] = uk, ul[s] = level, ux[s] = tu;
    }
    double a, b;
    tw_result rc = tw_tr_factor(t, vt, vl, vx, &a, err);
    if (rc == TW_OK && a != 0) rc = tw_tr_factor(t, ut, ul, ux, &b, err);
    else b = 0;
    if (rc != TW_OK) return rc;
    double p = a * b;
    *value = fabs(p) > t->eps ? p : 0;
    return TW_OK;
}

/* ---- verify ------------------------------------------------------------------------- */

/* Verifies the tensor invariants of one stored block; see tensor.h. */
tw_result tw_tensor_verify_block(tw_tensor *t, size_t b, tw_error *err)
{
    const char *p = tw_container_path(t->c);
    tw_tensor_block_data d;
    tw_result rc = tw_tensor_block_load(t, b, &d, err);
    if (rc != TW_OK) return rc;
    const tw_tblock *blk = &t->blocks[b];
    double energy = 0, maxv = 0;
    for (size_t e = 0; e < d.n && rc == TW_OK; e++) {
        const uint32_t *x = d.idx + 3 * e;
        double v = d.value[e];
        energy += v * v;
        if (fabs(v) > maxv) maxv = fabs(v);
        if (!isfinite(v) || v == 0) {
            rc = tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu entry %zu: value %g is not "
                              "finite and nonzero", p, b, e, v);
            break;
        }
        uint64_t a[3], ty[3], lv[3];
        for (int s = 0; s < 3; s++) {
            a[s] = x[s];
            ty[s] = blk->key.type[s];
            lv[s] = blk->key.level[s];
        }
        int perm[3];
        if (blk->key.dims == 2) {
            uint64_t z1[3] = {0, 0, 0}, z2[3] = {0, 0, 0};
            tw_tensor_canon3(t->sym, a, z1, z2, perm);
        } else {
            tw_tensor_canon3(t->sym, lv, ty, a, perm);
        }
        /* canon3 swaps only strictly greater tuples, so any swap means non-canonical */
        if (perm[0] != 0 || perm[1] != 1 || perm[2] != 2)
            rc = tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu entry %zu (%u %u %u) is not "
                              "canonical under symmetry %u", p, b, e, x[0], x[1], x[2], t->sym);
    }
    if (rc == TW_OK && blk->entries &&
        (fabs(maxv - blk->stats.max_kept) > 1e-6 * maxv ||
         fabs(energy - blk->stats.kept_energy) > 1e-4 * energy + 1e-300))
        rc = tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu: stored values give max %g and "
                          "energy %g, the index says %g and %g", p, b, maxv, energy,
                          blk->stats.max_kept, blk->stats.kept_energy);
    tw_tensor_block_data_free(&d);
    return rc;
}

/* Verifies the container and every tensor invariant; see tensor.h. */
tw_result tw_tensor_verify(tw_tensor *t, tw_error *err)
{
    tw_result rc = tw_container_verify(t->c, err);
    for (size_t b = 0; b < t->nblocks && rc == TW_OK; b++) rc = tw_tensor_verify_block(t, b, err);
    return rc;
}
