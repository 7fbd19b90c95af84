/* tensor_subset.c — the provenance and coverage of a subset tensor (twgen subset): the
 * metadata keys tensor.subset.* written by tw_tensor_writer_set_subset, validated when a
 * tensor is opened, and the coverage query the solver checks its index sets against
 * (docs/FORMAT.md §Subsets).
 *
 * Invariants (kept by the writer, checked at open):
 *   1. A file is a subset exactly when it has tensor.subset.cover_v; then every key of
 *      tw_subset_keys is present with its type, and no other tensor.subset.* key exists.
 *   2. The three cover_* values are bitmaps of exactly ceil(4^L / 8) bytes with no bit set at
 *      or above 4^L; bit b % 8 of byte b / 8 is face index b.
 *   3. Hashes are 16 lowercase hex digits (tw_hash64); light and light_hash are both present
 *      or both absent; budgets and sizes are >= 0, the flags 0 or 1. */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "format/tensor/tensor_internal.h"

#define TW_SUBSET_PREFIX "tensor.subset."

static const char *const tw_subset_cover_key[3] = {
    TW_SUBSET_PREFIX "cover_v", TW_SUBSET_PREFIX "cover_light", TW_SUBSET_PREFIX "cover_rho"};

/* The keys a subset holds, each with its metadata type (light and light_hash optional). */
static const struct {
    const char *key;
    tw_meta_type type;
} tw_subset_keys[] = {
    {TW_SUBSET_PREFIX "budget_l", TW_META_I64},      {TW_SUBSET_PREFIX "budget_per_face", TW_META_I64},
    {TW_SUBSET_PREFIX "budget_rho", TW_META_I64},    {TW_SUBSET_PREFIX "budget_v", TW_META_I64},
    {TW_SUBSET_PREFIX "clamp_negative", TW_META_I64}, {TW_SUBSET_PREFIX "cover_light", TW_META_BYTES},
    {TW_SUBSET_PREFIX "cover_rho", TW_META_BYTES},   {TW_SUBSET_PREFIX "cover_v", TW_META_BYTES},
    {TW_SUBSET_PREFIX "light", TW_META_STRING},      {TW_SUBSET_PREFIX "light_hash", TW_META_STRING},
    {TW_SUBSET_PREFIX "scene", TW_META_STRING},      {TW_SUBSET_PREFIX "scene_hash", TW_META_STRING},
    {TW_SUBSET_PREFIX "scene_views", TW_META_I64},   {TW_SUBSET_PREFIX "source", TW_META_STRING},
    {TW_SUBSET_PREFIX "source_bytes", TW_META_I64},  {TW_SUBSET_PREFIX "source_hash", TW_META_STRING},
};
#define TW_SUBSET_NKEYS (sizeof tw_subset_keys / sizeof tw_subset_keys[0])

/* Returns the bitmap size in bytes for 4^L face indices. */
static size_t tw_subset_bitmap_bytes(unsigned L)
{
    return (((size_t)1 << (2 * L)) + 7) / 8;
}

/* Returns the number of bits set in the first n2 bits of bm. */
static uint64_t tw_subset_popcount(const uint8_t *bm, size_t n2)
{
    uint64_t c = 0;
    for (size_t b = 0; b < n2; b++) c += bm[b >> 3] >> (b & 7) & 1;
    return c;
}

/* Returns 1 when a bit at or above n2 is set in the bitmap of `bytes` bytes. */
static int tw_subset_stray_bits(const uint8_t *bm, size_t bytes, size_t n2)
{
    for (size_t b = n2; b < bytes * 8; b++)
        if (bm[b >> 3] >> (b & 7) & 1) return 1;
    return 0;
}

/* ---- writer ------------------------------------------------------------------------- */

/* Stores a hash as 16 lowercase hex digits. */
static tw_result tw_subset_put_hash(tw_container_writer *cw, const char *key, uint64_t h,
                                    tw_error *err)
{
    char hex[17];
    snprintf(hex, sizeof hex, "%016" PRIx64, h);
    return tw_container_writer_set_string(cw, key, hex, err);
}

/* Records the subset provenance; see tensor.h. */
tw_result tw_tensor_writer_set_subset(tw_tensor_writer *w, const tw_tensor_subset_info *s,
                                      tw_error *err)
{
    if (!w || !s || s->size < sizeof *s)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "subset: NULL writer or info, or its "
                            "size field is not sizeof(tw_tensor_subset_info)");
    if (!s->source || !s->scene)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "subset: source and scene must be named");
    if (s->budget_v > INT64_MAX || s->budget_rho > INT64_MAX || s->budget_l > INT64_MAX ||
        s->source_bytes > INT64_MAX)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "subset: a budget or size exceeds 2^63");
    unsigned L;
    tw_container_writer *cw = tw_tensor_writer_container(w, &L);
    size_t n2 = (size_t)1 << (2 * L), bytes = tw_subset_bitmap_bytes(L);
    for (int k = 0; k < 3; k++)
        if (!s->cover[k] || tw_subset_stray_bits(s->cover[k], bytes, n2))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "subset: %s is %s",
                                tw_subset_cover_key[k],
                                s->cover[k] ? "set at or above 4^L" : "NULL");
    const struct {
        const char *key;
        int64_t value;
    } ints[] = {
        {TW_SUBSET_PREFIX "source_bytes", (int64_t)s->source_bytes},
        {TW_SUBSET_PREFIX "scene_views", s->scene_views},
        {TW_SUBSET_PREFIX "budget_v", (int64_t)s->budget_v},
        {TW_SUBSET_PREFIX "budget_rho", (int64_t)s->budget_rho},
        {TW_SUBSET_PREFIX "budget_l", (int64_t)s->budget_l},
        {TW_SUBSET_PREFIX "budget_per_face", s->budget_per_face != 0},
        {TW_SUBSET_PREFIX "clamp_negative", s->clamp_negative != 0},
    };
    tw_result rc = tw_container_writer_set_string(cw, TW_SUBSET_PREFIX "source", s->source, err);
    if (rc == TW_OK) rc = tw_subset_put_hash(cw, TW_SUBSET_PREFIX "source_hash", s->source_hash, err);
    if (rc == TW_OK) rc = tw_container_writer_set_string(cw, TW_SUBSET_PREFIX "scene", s->scene, err);
    if (rc == TW_OK) rc = tw_subset_put_hash(cw, TW_SUBSET_PREFIX "scene_hash", s->scene_hash, err);
    for (size_t k = 0; k < sizeof ints / sizeof ints[0] && rc == TW_OK; k++)
        rc = tw_container_writer_set_i64(cw, ints[k].key, ints[k].value, err);
    if (rc == TW_OK && s->light)
        rc = tw_container_writer_set_string(cw, TW_SUBSET_PREFIX "light", s->light, err);
    if (rc == TW_OK && s->light)
        rc = tw_subset_put_hash(cw, TW_SUBSET_PREFIX "light_hash", s->light_hash, err);
    for (int k = 0; k < 3 && rc == TW_OK; k++)
        rc = tw_container_writer_set_bytes(cw, tw_subset_cover_key[k], s->cover[k], bytes, err);
    return rc;
}

/* ---- reader ------------------------------------------------------------------------- */

/* Parses 16 lowercase hex digits into *h; returns 0 or -1. */
static int tw_subset_parse_hash(const char *s, uint64_t *h)
{
    if (strlen(s) != 16) return -1;
    uint64_t v = 0;
    for (int i = 0; i < 16; i++) {
        char c = s[i];
        unsigned d = c >= '0' && c <= '9'   ? (unsigned)(c - '0')
                   : c >= 'a' && c <= 'f' ? (unsigned)(c - 'a' + 10)
                                          : 16;
        if (d > 15) return -1;
        v = v << 4 | d;
    }
    *h = v;
    return 0;
}

/* Checks the key set of invariant 1 (types, none unknown, the light pair) when any subset key
 * is present; TW_ERR_CORRUPT. */
static tw_result tw_subset_check_keys(const tw_tensor *t, tw_error *err)
{
    const char *p = tw_container_path(t->c);
    size_t plen = strlen(TW_SUBSET_PREFIX), found = 0;
    for (size_t i = 0; i < tw_container_meta_count(t->c); i++) {
        tw_meta_entry m;
        tw_container_meta_at(t->c, i, &m);
        if (strncmp(m.key, TW_SUBSET_PREFIX, plen) != 0) continue;
        size_t k = 0;
        while (k < TW_SUBSET_NKEYS && strcmp(tw_subset_keys[k].key, m.key) != 0) k++;
        if (k == TW_SUBSET_NKEYS)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: unknown subset metadata key '%s'", p, m.key);
        if (m.type != tw_subset_keys[k].type)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: subset metadata '%s' has type %d, not %d",
                                p, m.key, (int)m.type, (int)tw_subset_keys[k].type);
        found++;
    }
    if (found == 0) return TW_OK; /* a whole tensor */
    tw_meta_entry m;
    int light = tw_container_meta_find(t->c, TW_SUBSET_PREFIX "light", &m) == TW_OK;
    int light_hash = tw_container_meta_find(t->c, TW_SUBSET_PREFIX "light_hash", &m) == TW_OK;
    if (light != light_hash)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: subset metadata has %s without %s", p,
                            light ? "light" : "light_hash", light ? "light_hash" : "light");
    for (size_t k = 0; k < TW_SUBSET_NKEYS; k++) {
        if (strstr(tw_subset_keys[k].key, ".light")) continue;
        if (tw_container_meta_find(t->c, tw_subset_keys[k].key, &m) != TW_OK)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: subset metadata '%s' is missing", p,
                                tw_subset_keys[k].key);
    }
    return TW_OK;
}

/* Reads an i64 subset key into *v, requiring 0 <= *v <= hi (keys checked present). */
static tw_result tw_subset_i64(const tw_tensor *t, const char *key, int64_t hi, int64_t *v,
                               tw_error *err)
{
    tw_container_meta_i64(t->c, key, v, NULL);
    if (*v < 0 || *v > hi)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: subset metadata '%s' = %lld, not in 0..%lld",
                            tw_container_path(t->c), key, (long long)*v, (long long)hi);
    return TW_OK;
}

/* Fills *s from the (key-checked) metadata; TW_ERR_CORRUPT names a bad value. */
static tw_result tw_subset_read(const tw_tensor *t, tw_tensor_subset_info *s, tw_error *err)
{
    const char *p = tw_container_path(t->c);
    tw_container *c = t->c;
    memset(s, 0, sizeof *s);
    s->size = sizeof *s;
    const char *hs = NULL, *hsc = NULL, *hl = NULL;
    tw_container_meta_string(c, TW_SUBSET_PREFIX "source", &s->source, NULL);
    tw_container_meta_string(c, TW_SUBSET_PREFIX "source_hash", &hs, NULL);
    tw_container_meta_string(c, TW_SUBSET_PREFIX "scene", &s->scene, NULL);
    tw_container_meta_string(c, TW_SUBSET_PREFIX "scene_hash", &hsc, NULL);
    if (tw_container_meta_string(c, TW_SUBSET_PREFIX "light", &s->light, NULL) != TW_OK)
        s->light = NULL;
    tw_container_meta_string(c, TW_SUBSET_PREFIX "light_hash", &hl, NULL);
    if (tw_subset_parse_hash(hs, &s->source_hash) || tw_subset_parse_hash(hsc, &s->scene_hash) ||
        (hl && tw_subset_parse_hash(hl, &s->light_hash)))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: a subset hash is not 16 lowercase hex digits", p);
    int64_t v;
    tw_result rc;
    if ((rc = tw_subset_i64(t, TW_SUBSET_PREFIX "source_bytes", INT64_MAX, &v, err))) return rc;
    s->source_bytes = (uint64_t)v;
    if ((rc = tw_subset_i64(t, TW_SUBSET_PREFIX "scene_views", UINT32_MAX, &v, err))) return rc;
    s->scene_views = (uint32_t)v;
    if ((rc = tw_subset_i64(t, TW_SUBSET_PREFIX "budget_v", INT64_MAX, &v, err))) return rc;
    s->budget_v = (uint64_t)v;
    if ((rc = tw_subset_i64(t, TW_SUBSET_PREFIX "budget_rho", INT64_MAX, &v, err))) return rc;
    s->budget_rho = (uint64_t)v;
    if ((rc = tw_subset_i64(t, TW_SUBSET_PREFIX "budget_l", INT64_MAX, &v, err))) return rc;
    s->budget_l = (uint64_t)v;
    if ((rc = tw_subset_i64(t, TW_SUBSET_PREFIX "budget_per_face", 1, &v, err))) return rc;
    s->budget_per_face = (int)v;
    if ((rc = tw_subset_i64(t, TW_SUBSET_PREFIX "clamp_negative", 1, &v, err))) return rc;
    s->clamp_negative = (int)v;
    size_t n2 = (size_t)1 << (2 * t->L), bytes = tw_subset_bitmap_bytes(t->L);
    for (int k = 0; k < 3; k++) {
        const void *bm;
        size_t n;
        tw_container_meta_bytes(c, tw_subset_cover_key[k], &bm, &n, NULL);
        if (n != bytes || tw_subset_stray_bits(bm, n, n2))
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: subset metadata '%s' has %zu bytes%s; a "
                                "bitmap of 4^%u face indices has %zu", p, tw_subset_cover_key[k], n,
                                n == bytes ? " with bits set at or above 4^L" : "", t->L, bytes);
        s->cover[k] = bm;
        s->covered[k] = tw_subset_popcount(bm, n2);
    }
    return TW_OK;
}

/* Validates the subset metadata at open; see tensor_internal.h. */
tw_result tw_tensor_subset_load(tw_tensor *t, tw_error *err)
{
    tw_result rc = tw_subset_check_keys(t, err);
    if (rc != TW_OK) return rc;
    tw_meta_entry m;
    if (tw_container_meta_find(t->c, tw_subset_cover_key[0], &m) != TW_OK) return TW_OK;
    tw_tensor_subset_info s;
    rc = tw_subset_read(t, &s, err);
    if (rc != TW_OK) return rc;
    for (int k = 0; k < 3; k++) t->cover[k] = s.cover[k];
    return TW_OK;
}

/* Fills the subset provenance; see tensor.h. */
tw_result tw_tensor_subset(const tw_tensor *t, tw_tensor_subset_info *s)
{
    if (!t || !s || s->size < sizeof *s) return TW_ERR_INVALID_ARGUMENT;
    if (!t->cover[0]) return TW_ERR_NOT_FOUND;
    return tw_subset_read(t, s, NULL);
}

/* Returns whether a face index is covered; see tensor.h. */
int tw_tensor_covers(const tw_tensor *t, unsigned slot, uint32_t b)
{
    if (slot > 2 || b >= ((uint64_t)1 << (2 * t->L))) return 0;
    if (!t->cover[slot]) return 1;
    return t->cover[slot][b >> 3] >> (b & 7) & 1;
}
