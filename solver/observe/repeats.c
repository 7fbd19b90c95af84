/* repeats.c — pixel rows that repeat an earlier one (the same view given twice), dropped as
 * the PLY path drops a repeated vertex observation (solver/refine/problem.c): a row
 * carries no new measurement when an earlier row combines the same vertices with the same
 * weights, bit for bit, each sample's ρ̃ row is the same bit for bit in both views (the same
 * camera: the same row of M), background entries are the same texels and weights, and its
 * RGB is the same bit for bit in every frame.  Kept as one, a repeat would halve the noise
 * the discrepancy rule and k-fold see.  Rows with the same model row but other values (a
 * second capture, another seed) are kept.
 *
 * Cost: one hash per row (O(entries)), a full comparison only on a hash match; memory 16
 * bytes per row plus a table of 8 bytes per slot (twice the rows, a power of two).
 *
 * The core both drops use (tw_repeats_mark, tw_csr_rows_same, tw_obs_keep) is here; the
 * vertex observations' drop (tw_obs_drop_duplicates, solver/refine/setup.c) keeps only its
 * key and its predicate. */
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/observe/repeats_internal.h"

/* Mixes 64 bits into h (FNV-1a over the 8 bytes). */
static uint64_t rep_mix(uint64_t h, uint64_t v)
{
    for (int b = 0; b < 8; b++) h = (h ^ ((v >> (8 * b)) & 0xffu)) * 0x100000001b3ull;
    return h;
}

/* Returns the 64 bits of d. */
static uint64_t rep_bits(double d)
{
    uint64_t u;
    memcpy(&u, &d, sizeof u);
    return u;
}

/* Returns the hash of row x of frame 0: its vertices, weights, texels and RGB. */
static uint64_t rep_hash(const tw_obs *rows, const tw_obs_mix *m, size_t x)
{
    uint64_t h = 0xcbf29ce484222325ull;
    for (uint64_t e = m->off[x]; e < m->off[x + 1]; e++)
        h = rep_mix(rep_mix(h, m->samples.vertex[m->col[e]]), rep_bits(m->w[e]));
    for (uint64_t e = m->boff[x]; e < m->boff[x + 1]; e++)
        h = rep_mix(rep_mix(h, m->btex[e] | 1ull << 40), rep_bits(m->bw[e]));
    for (int c = 0; c < 3; c++) h = rep_mix(h, rep_bits(rows->rgb[3 * x + c]));
    return h;
}

int tw_csr_rows_same(const tw_csr *a, const tw_csr *b, uint32_t v)
{
    if (a == b) return 1;
    if (v >= a->rows || v >= b->rows) return 0;
    uint64_t na = a->off[v + 1] - a->off[v], nb = b->off[v + 1] - b->off[v];
    return na == nb && !memcmp(a->idx + a->off[v], b->idx + b->off[v], na * sizeof *a->idx) &&
           !memcmp(a->val + a->off[v], b->val + b->off[v], na * sizeof *a->val);
}

/* What rep_same compares. */
typedef struct rep_ctx {
    const tw_obs *rows;       /* frames' rows */
    const tw_obs_mix *mix;    /* frames' mixes (frame 0's structure is every frame's) */
    size_t frames;            /* frames */
    const tw_csr *const *rho; /* ρ̃ rows per view */
} rep_ctx;

/* Returns 1 when row x repeats row y (file comment), in every frame (tw_repeats_mark's
 * predicate; user is a rep_ctx). */
static int rep_same(const void *user, size_t x, size_t y)
{
    const rep_ctx *c = user;
    const tw_obs *rows = c->rows;
    const tw_csr *const *rho = c->rho;
    size_t frames = c->frames;
    const tw_obs_mix *m = &c->mix[0];
    uint64_t nx = m->off[x + 1] - m->off[x], ny = m->off[y + 1] - m->off[y];
    uint64_t bx = m->boff[x + 1] - m->boff[x], by = m->boff[y + 1] - m->boff[y];
    if (nx != ny || bx != by) return 0;
    for (uint64_t k = 0; k < nx; k++) {
        uint32_t cx = m->col[m->off[x] + k], cy = m->col[m->off[y] + k];
        uint32_t v = m->samples.vertex[cx];
        if (v != m->samples.vertex[cy] ||
            rep_bits(m->w[m->off[x] + k]) != rep_bits(m->w[m->off[y] + k]) ||
            !tw_csr_rows_same(rho[m->samples.view[cx]], rho[m->samples.view[cy]], v))
            return 0;
    }
    for (uint64_t k = 0; k < bx; k++)
        if (m->btex[m->boff[x] + k] != m->btex[m->boff[y] + k] ||
            rep_bits(m->bw[m->boff[x] + k]) != rep_bits(m->bw[m->boff[y] + k]))
            return 0;
    for (size_t f = 0; f < frames; f++)
        if (memcmp(rows[f].rgb + 3 * x, rows[f].rgb + 3 * y, 3 * sizeof *rows[f].rgb)) return 0;
    return 1;
}

void tw_obs_keep(tw_obs *o, const uint8_t *drop)
{
    size_t k = 0;
    for (size_t x = 0; x < o->count; x++) {
        if (drop[x]) continue;
        o->vertex[k] = o->vertex[x], o->view[k] = o->view[x];
        memmove(o->rgb + 3 * k, o->rgb + 3 * x, 3 * sizeof *o->rgb);
        k++;
    }
    o->count = k;
}

/* Keeps the rows x with !drop[x] of one frame's rows and mix, in order. */
static void rep_compact(tw_obs *o, tw_obs_mix *m, const uint8_t *drop)
{
    size_t k = 0;
    uint64_t ne = 0, nb = 0;
    for (size_t x = 0; x < o->count; x++) {
        if (drop[x]) continue;
        uint64_t s = m->off[x], n = m->off[x + 1] - s, bs = m->boff[x];
        uint64_t bn = m->boff[x + 1] - bs;
        memmove(m->col + ne, m->col + s, n * sizeof *m->col);
        memmove(m->w + ne, m->w + s, n * sizeof *m->w);
        memmove(m->btex + nb, m->btex + bs, bn * sizeof *m->btex);
        memmove(m->bw + nb, m->bw + bs, bn * sizeof *m->bw);
        m->off[k] = ne, m->boff[k] = nb;
        ne += n, nb += bn;
        k++;
    }
    m->off[k] = ne, m->boff[k] = nb;
    m->nnz = ne, m->bnnz = nb, m->rows = k;
    tw_obs_keep(o, drop);
}

tw_result tw_repeats_mark(size_t n, const uint64_t *key,
                          int (*same)(const void *user, size_t x, size_t y), const void *user,
                          uint8_t *drop, size_t *ndrop, tw_error *err)
{
    *ndrop = 0;
    if (n < 2) return TW_OK;
    unsigned bits = 1;
    while (((size_t)1 << bits) < 2 * n) bits++;
    size_t slots = (size_t)1 << bits;
    size_t *head = malloc(slots * sizeof *head), *next = malloc(n * sizeof *next);
    if (!head || !next) {
        free(head), free(next);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu rows", n);
    }
    for (size_t s = 0; s < slots; s++) head[s] = SIZE_MAX;
    size_t nd = 0;
    for (size_t x = 0; x < n; x++) {
        /* the slot: the top bits of key times an odd constant (spreads small exact keys) */
        size_t s = (size_t)((key[x] * 0x9E3779B97F4A7C15ull) >> (64 - bits));
        for (size_t y = head[s]; y != SIZE_MAX && !drop[x]; y = next[y])
            drop[x] = (uint8_t)(key[y] == key[x] && same(user, x, y));
        if (drop[x]) {
            nd++;
            continue;
        }
        next[x] = head[s], head[s] = x;
    }
    free(head), free(next);
    *ndrop = nd;
    return TW_OK;
}

tw_result tw_obs_mix_drop_repeats(tw_obs *rows, tw_obs_mix *mix, size_t frames,
                                  const tw_csr *const *rho, size_t *dropped, tw_error *err)
{
    *dropped = 0;
    size_t n = rows[0].count;
    if (n < 2) return TW_OK;
    uint64_t *hash = malloc(n * sizeof *hash);
    uint8_t *drop = calloc(n, 1);
    if (!hash || !drop) {
        free(hash), free(drop);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu pixel rows", n);
    }
    for (size_t x = 0; x < n; x++) hash[x] = rep_hash(&rows[0], &mix[0], x);
    rep_ctx ctx = {.rows = rows, .mix = mix, .frames = frames, .rho = rho};
    size_t nd = 0;
    tw_result r = tw_repeats_mark(n, hash, rep_same, &ctx, drop, &nd, err);
    if (r == TW_OK && nd)
        for (size_t f = 0; f < frames; f++) rep_compact(&rows[f], &mix[f], drop);
    free(hash), free(drop);
    if (r == TW_OK) *dropped = nd;
    return r;
}
