/* tensor_iter.c — tw_tensor_foreach: visits the 2D entries of selected blocks for either
 * storage form.  Materialized: stored canonical entries, optionally expanded to every
 * permutation the symmetry allows.  Separable: each selected 2D block is the product of a
 * v-factor and a u-factor 1D block, expanded from canonical storage and cached per handle. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "format/tensor/tensor_internal.h"

/* The six permutations of three slots; perm[p][s] = source slot of position s. */
static const int tw_ti_perm[6][3] = {{0, 1, 2}, {1, 0, 2}, {0, 2, 1}, {2, 1, 0}, {1, 2, 0}, {2, 0, 1}};

/* Returns the permutations the symmetry mask allows (identity first) in out[]; their count. */
static int tw_ti_group(unsigned sym, int out[6])
{
    int n = 0;
    out[n++] = 0;
    if (sym == 7)
        for (int p = 1; p < 6; p++) out[n++] = p;
    else if (sym == TW_SYM_IJ) out[n++] = 1;
    else if (sym == TW_SYM_JK) out[n++] = 2;
    else if (sym == TW_SYM_IK) out[n++] = 3;
    return n;
}

/* Returns the bit of (level, type) in a slot's pair set; see tensor.h. */
unsigned tw_tensor_pair_bit(unsigned level, unsigned type)
{
    if (type > TW_BASIS_DD || level > 20 || (type == TW_BASIS_AA && level > 0)) return 64;
    return type == TW_BASIS_AA ? 0 : 1 + 3 * level + type - 1;
}

/* Fills *s to select everything. */
void tw_tensor_select_all(tw_tensor_select *s)
{
    for (int i = 0; i < 3; i++) s->pairs[i] = ~(uint64_t)0;
}

/* Fills *s to select nothing. */
void tw_tensor_select_none(tw_tensor_select *s)
{
    for (int i = 0; i < 3; i++) s->pairs[i] = 0;
}

/* Adds one pair to one slot; see tensor.h. */
tw_result tw_tensor_select_add(tw_tensor_select *s, unsigned slot, unsigned level, unsigned type)
{
    unsigned bit = tw_tensor_pair_bit(level, type);
    if (slot > 2 || bit >= 64) return TW_ERR_RANGE;
    s->pairs[slot] |= (uint64_t)1 << bit;
    return TW_OK;
}

/* Returns 1 when the 2D block (types ty, levels lv) is selected. */
static int tw_ti_selected(const tw_tensor_select *sel, const unsigned ty[3], const unsigned lv[3])
{
    for (int s = 0; s < 3; s++) {
        unsigned bit = tw_tensor_pair_bit(lv[s], ty[s]);
        if (bit >= 64 || !(sel->pairs[s] >> bit & 1)) return 0;
    }
    return 1;
}

/* Returns 1 when face-index triple x is canonical under sym. */
static int tw_ti_canonical(unsigned sym, const uint32_t x[3])
{
    if (sym == 7) return x[0] <= x[1] && x[1] <= x[2];
    if (sym == TW_SYM_IJ) return x[0] <= x[1];
    if (sym == TW_SYM_JK) return x[1] <= x[2];
    if (sym == TW_SYM_IK) return x[0] <= x[2];
    return 1;
}

/* Returns TW_STOPPED with a message naming which callback (entry or progress) stopped. */
static tw_result tw_ti_stopped(tw_error *err, const char *which)
{
    return tw_error_set(err, TW_STOPPED, "iteration stopped by the %s callback", which);
}

/* Materialized form: visits stored entries (and their permutations in TW_FOREACH_ALL). */
/* Marks in use[g] which of the ng permutations grp[] of stored block blk the selection
 * takes; returns 1 when any does. */
static int tw_ti_block_use(const tw_tblock *blk, const tw_tensor_select *sel, int ng,
                           const int *grp, int use[6])
{
    int any = 0;
    for (int g = 0; g < ng; g++) {
        const int *p = tw_ti_perm[grp[g]];
        unsigned ty[3], lv[3];
        for (int s = 0; s < 3; s++) {
            ty[s] = blk->key.type[p[s]];
            lv[s] = blk->key.level[p[s]];
        }
        use[g] = tw_ti_selected(sel, ty, lv);
        any |= use[g];
    }
    return any;
}

static tw_result tw_ti_materialized(tw_tensor *t, const tw_tensor_select *sel, int mode,
                                    tw_tensor_visit_fn fn, void *user,
                                    tw_progress_fn progress, void *puser, tw_error *err)
{
    int grp[6], use[6];
    int ng = mode == TW_FOREACH_ALL ? tw_ti_group(t->sym, grp) : (grp[0] = 0, 1);
    uint64_t total = 0, done = 0;
    if (progress)
        for (size_t b = 0; b < t->nblocks; b++)
            if (tw_ti_block_use(&t->blocks[b], sel, ng, grp, use)) total += t->blocks[b].entries;
    for (size_t b = 0; b < t->nblocks; b++) {
        const tw_tblock *blk = &t->blocks[b];
        int any = tw_ti_block_use(blk, sel, ng, grp, use);
        if (!any || blk->entries == 0) continue;
        tw_tensor_block_data d;
        tw_result rc = tw_tensor_block_load(t, b, &d, err);
        if (rc != TW_OK) return rc;
        for (size_t e = 0; e < d.n; e++) {
            const uint32_t *x = d.idx + 3 * e;
            uint32_t seen[6][3];
            for (int g = 0; g < ng; g++) {
                const int *p = tw_ti_perm[grp[g]];
                uint32_t y[3] = {x[p[0]], x[p[1]], x[p[2]]};
                int dup = 0;
                for (int q = 0; q < g && !dup; q++)
                    dup = seen[q][0] == y[0] && seen[q][1] == y[1] && seen[q][2] == y[2];
                memcpy(seen[g], y, sizeof y);
                if (dup || !use[g]) continue;
                if (fn(user, y[0], y[1], y[2], d.value[e])) {
                    tw_tensor_block_data_free(&d);
                    return tw_ti_stopped(err, "entry");
                }
            }
        }
        tw_tensor_block_data_free(&d);
        done += blk->entries;
        if (progress && progress(puser, done, total)) return tw_ti_stopped(err, "progress");
    }
    return TW_OK;
}

/* Orders (local key, value) pairs by key. */
typedef struct tw_ti_pair {
    uint64_t key;  /* local key in the target block */
    double value;  /* factor value */
} tw_ti_pair;

/* Orders pairs by key. */
static int tw_ti_pair_cmp(const void *a, const void *b)
{
    uint64_t x = ((const tw_ti_pair *)a)->key, y = ((const tw_ti_pair *)b)->key;
    return x < y ? -1 : x > y;
}

/* One entry number with its magnitude, for the magnitude order. */
typedef struct tw_ti_mag {
    double mag;    /* |value| */
    uint32_t idx;  /* entry number */
} tw_ti_mag;

/* Orders by decreasing magnitude, ties by entry number (deterministic). */
static int tw_ti_mag_cmp(const void *a, const void *b)
{
    const tw_ti_mag *x = a, *y = b;
    if (x->mag != y->mag) return x->mag > y->mag ? -1 : 1;
    return x->idx < y->idx ? -1 : x->idx > y->idx;
}

/* Returns the expanded 1D block for per-slot (type, level), building it on first use. */
static tw_result tw_ti_expanded(tw_tensor *t, const unsigned ty[3], const unsigned lv[3],
                                const tw_texpanded **out, tw_error *err)
{
    unsigned L2 = 2 * t->L;
    size_t idx = 0;
    for (int s = 0; s < 3; s++) idx = idx * L2 + (lv[s] * 2 + ty[s]);
    pthread_mutex_lock(&t->mu);
    if (!t->expanded) t->expanded = calloc((size_t)L2 * L2 * L2, sizeof *t->expanded);
    tw_texpanded *ex = t->expanded ? &t->expanded[idx] : NULL;
    tw_result rc = TW_OK;
    if (!ex) {
        rc = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    } else if (!ex->built) {
        uint64_t n[3];
        for (int s = 0; s < 3; s++) n[s] = (uint64_t)1 << lv[s];
        tw_ti_pair *pairs = NULL;
        size_t np = 0, cap = 0;
        int grp[6], ng = tw_ti_group(t->sym, grp);
        for (int g = 0; g < ng && rc == TW_OK; g++) {
            /* the stored block S has slot s of the target at position inv[s] */
            const int *p = tw_ti_perm[grp[g]];
            tw_tensor_block_key k = {1, {0, 0, 0}, {0, 0, 0}};
            for (int s = 0; s < 3; s++) {
                k.type[s] = (uint8_t)ty[p[s]];
                k.level[s] = (uint8_t)lv[p[s]];
            }
            const tw_tblock *blk = tw_tensor_block_by_packed(t, tw_tensor_block_key_pack(&k));
            if (!blk || blk->entries == 0) continue;
            for (uint32_t ch = 0; ch < blk->chunks && rc == TW_OK; ch++) {
                uint64_t *keys;
                double *vals;
                size_t m;
                rc = tw_tensor_chunk_decode(t, blk, ch, &keys, &vals, &m, err);
                if (rc != TW_OK) break;
                if (np + m > cap) {
                    size_t nc = (np + m) * 2;
                    tw_ti_pair *q = realloc(pairs, nc * sizeof *q);
                    if (!q) {
                        rc = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
                        free(keys);
                        free(vals);
                        break;
                    }
                    pairs = q;
                    cap = nc;
                }
                for (size_t e = 0; e < m; e++) {
                    uint64_t lk = keys[e], sx[3];
                    sx[2] = lk % blk->n[2];
                    lk /= blk->n[2];
                    sx[1] = lk % blk->n[1];
                    sx[0] = lk / blk->n[1];
                    uint64_t x[3];
                    for (int s = 0; s < 3; s++) x[p[s]] = sx[s]; /* stored position s = target p[s] */
                    pairs[np].key = (x[0] * n[1] + x[1]) * n[2] + x[2];
                    pairs[np].value = vals[e];
                    np++;
                }
                free(keys);
                free(vals);
            }
        }
        if (rc == TW_OK) {
            if (np > 1) qsort(pairs, np, sizeof *pairs, tw_ti_pair_cmp);
            size_t w = 0;
            for (size_t e = 0; e < np; e++)
                if (w == 0 || pairs[w - 1].key != pairs[e].key) pairs[w++] = pairs[e];
            ex->x = malloc((w ? w : 1) * 3 * sizeof *ex->x);
            ex->v = malloc((w ? w : 1) * sizeof *ex->v);
            ex->order = malloc((w ? w : 1) * sizeof *ex->order);
            if (!ex->x || !ex->v || !ex->order) {
                free(ex->x);
                free(ex->v);
                free(ex->order);
                ex->x = NULL;
                ex->v = NULL;
                ex->order = NULL;
                rc = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
            } else {
                for (size_t e = 0; e < w; e++) {
                    uint64_t lk = pairs[e].key;
                    ex->x[3 * e + 2] = (uint32_t)(lk % n[2]);
                    lk /= n[2];
                    ex->x[3 * e + 1] = (uint32_t)(lk % n[1]);
                    ex->x[3 * e] = (uint32_t)(lk / n[1]);
                    ex->v[e] = pairs[e].value;
                    ex->order[e] = (uint32_t)e;
                }
                tw_ti_mag *mg = w > 1 ? malloc(w * sizeof *mg) : NULL;
                if (mg) {
                    for (size_t e = 0; e < w; e++) mg[e] = (tw_ti_mag){fabs(ex->v[e]), (uint32_t)e};
                    qsort(mg, w, sizeof *mg, tw_ti_mag_cmp);
                    for (size_t e = 0; e < w; e++) ex->order[e] = mg[e].idx;
                    free(mg);
                } else if (w > 1) {
                    rc = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
                }
                if (rc == TW_OK) {
                    ex->n = w;
                    ex->built = 1;
                } else {
                    free(ex->x), free(ex->v), free(ex->order);
                    ex->x = NULL, ex->v = NULL, ex->order = NULL;
                }
            }
        }
        free(pairs);
    }
    pthread_mutex_unlock(&t->mu);
    *out = ex;
    return rc;
}

/* Separable form: visits products of expanded factor blocks of every selected 2D block. */
/* Fills the slot types, levels and factor types of 2D combination cc (0 = aa, then ad, da,
 * dd per level). */
static void tw_ti_combo(const unsigned cc[3], unsigned ty[3], unsigned lv[3], unsigned vty[3],
                        unsigned uty[3])
{
    for (int s = 0; s < 3; s++) {
        ty[s] = cc[s] == 0 ? TW_BASIS_AA : 1 + (cc[s] - 1) % 3;
        lv[s] = cc[s] == 0 ? 0 : (cc[s] - 1) / 3;
        tw_basis2_factors(ty[s], &vty[s], &uty[s]);
    }
}

/* For 2D combination cc: *use = whether the selection takes it, and when it does, the slot
 * types/levels and the expanded row (V) and column (U) factor lists. */
static tw_result tw_ti_combo_factors(tw_tensor *t, const tw_tensor_select *sel,
                                     const unsigned cc[3], unsigned ty[3], unsigned lv[3],
                                     unsigned vty[3], unsigned uty[3], int *use,
                                     const tw_texpanded **V, const tw_texpanded **U,
                                     tw_error *err)
{
    tw_ti_combo(cc, ty, lv, vty, uty);
    *use = tw_ti_selected(sel, ty, lv);
    if (!*use) return TW_OK;
    tw_result rc = tw_ti_expanded(t, vty, lv, V, err);
    if (rc == TW_OK) rc = tw_ti_expanded(t, uty, lv, U, err);
    return rc;
}

/* Adds to *total the factor pairs of every selected 2D combination (expanding, and so
 * caching, their factor lists). */
static tw_result tw_ti_separable_total(tw_tensor *t, const tw_tensor_select *sel,
                                       uint64_t *total, tw_error *err)
{
    unsigned ncombo = 1 + 3 * t->L;
    for (unsigned c = 0; c < ncombo * ncombo * ncombo; c++) {
        unsigned cc[3] = {c / (ncombo * ncombo), c / ncombo % ncombo, c % ncombo};
        unsigned ty[3], lv[3], vty[3], uty[3];
        const tw_texpanded *V, *U;
        int use;
        tw_result rc = tw_ti_combo_factors(t, sel, cc, ty, lv, vty, uty, &use, &V, &U, err);
        if (rc != TW_OK) return rc;
        if (use) *total += (uint64_t)V->n * U->n;
    }
    return TW_OK;
}

static tw_result tw_ti_separable(tw_tensor *t, const tw_tensor_select *sel, int mode,
                                 tw_tensor_visit_fn fn, void *user,
                                 tw_progress_fn progress, void *puser, tw_error *err)
{
    unsigned L = t->L, ncombo = 1 + 3 * L;
    uint64_t total = 0, done = 0;
    if (progress) {
        tw_result rc = tw_ti_separable_total(t, sel, &total, err);
        if (rc != TW_OK) return rc;
    }
    for (unsigned c0 = 0; c0 < ncombo; c0++)
        for (unsigned c1 = 0; c1 < ncombo; c1++)
            for (unsigned c2 = 0; c2 < ncombo; c2++) {
                unsigned cc[3] = {c0, c1, c2}, ty[3], lv[3], vty[3], uty[3];
                const tw_texpanded *V, *U;
                int use;
                tw_result rc = tw_ti_combo_factors(t, sel, cc, ty, lv, vty, uty, &use, &V, &U, err);
                if (rc != TW_OK) return rc;
                if (!use) continue;
                uint32_t base_r[3], base_c[3];
                for (int s = 0; s < 3; s++) {
                    base_r[s] = vty[s] ? 1u << lv[s] : 0;
                    base_c[s] = uty[s] ? 1u << lv[s] : 0;
                }
                /* both factor lists by decreasing |value|: once a product is <= ε, every
                 * later one in the row is too (rounding is monotone), so stop there */
                for (size_t oa = 0; oa < V->n; oa++) {
                    size_t a = V->order[oa];
                    if (U->n == 0 || !(fabs(V->v[a] * U->v[U->order[0]]) > t->eps)) break;
                    for (size_t ob = 0; ob < U->n; ob++) {
                        size_t b = U->order[ob];
                        double v = V->v[a] * U->v[b];
                        if (!(fabs(v) > t->eps)) break;
                        uint32_t x[3];
                        for (int s = 0; s < 3; s++)
                            x[s] = ((base_r[s] + V->x[3 * a + s]) << L) | (base_c[s] + U->x[3 * b + s]);
                        if (mode != TW_FOREACH_ALL && !tw_ti_canonical(t->sym, x)) continue;
                        if (fn(user, x[0], x[1], x[2], v)) return tw_ti_stopped(err, "entry");
                    }
                }
                done += (uint64_t)V->n * U->n;
                if (progress && progress(puser, done, total))
                    return tw_ti_stopped(err, "progress");
            }
    return TW_OK;
}

/* Visits 2D entries of selected blocks, reporting progress; see tensor.h. */
tw_result tw_tensor_foreach_progress(tw_tensor *t, const tw_tensor_select *sel, int mode,
                                     tw_tensor_visit_fn fn, void *user,
                                     tw_progress_fn progress, void *progress_user,
                                     tw_error *err)
{
    tw_tensor_select all;
    if (!sel) {
        tw_tensor_select_all(&all);
        sel = &all;
    }
    if (!fn) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "NULL callback");
    if (t->form == TW_TENSOR_MATERIALIZED)
        return tw_ti_materialized(t, sel, mode, fn, user, progress, progress_user, err);
    return tw_ti_separable(t, sel, mode, fn, user, progress, progress_user, err);
}

/* Visits 2D entries of selected blocks; see tensor.h. */
tw_result tw_tensor_foreach(tw_tensor *t, const tw_tensor_select *sel, int mode,
                            tw_tensor_visit_fn fn, void *user, tw_error *err)
{
    return tw_tensor_foreach_progress(t, sel, mode, fn, user, NULL, NULL, err);
}

/* Marks the stored 1D factor blocks a separable 2D factor (types ty, levels lv per slot) is
 * expanded from: one per permutation the symmetry allows, as tw_ti_expanded reads them. */
static void tw_ti_mark_factor(const tw_tensor *t, const unsigned ty[3], const unsigned lv[3],
                              uint8_t *marks)
{
    int grp[6], ng = tw_ti_group(t->sym, grp);
    for (int g = 0; g < ng; g++) {
        const int *p = tw_ti_perm[grp[g]];
        tw_tensor_block_key k = {1, {0, 0, 0}, {0, 0, 0}};
        for (int s = 0; s < 3; s++) {
            k.type[s] = (uint8_t)ty[p[s]];
            k.level[s] = (uint8_t)lv[p[s]];
        }
        const tw_tblock *blk = tw_tensor_block_by_packed(t, tw_tensor_block_key_pack(&k));
        if (blk && blk->entries) marks[blk - t->blocks] = 1;
    }
}

/* Marks the stored blocks tw_tensor_foreach(t, sel, mode) decodes; see tensor.h. */
void tw_tensor_select_blocks(const tw_tensor *t, const tw_tensor_select *sel, int mode,
                             uint8_t *marks)
{
    tw_tensor_select all;
    if (!sel) {
        tw_tensor_select_all(&all);
        sel = &all;
    }
    if (t->form == TW_TENSOR_MATERIALIZED) {
        int grp[6], use[6];
        int ng = mode == TW_FOREACH_ALL ? tw_ti_group(t->sym, grp) : (grp[0] = 0, 1);
        for (size_t b = 0; b < t->nblocks; b++)
            if (t->blocks[b].entries && tw_ti_block_use(&t->blocks[b], sel, ng, grp, use))
                marks[b] = 1;
        return;
    }
    unsigned ncombo = 1 + 3 * t->L;
    for (unsigned c = 0; c < ncombo * ncombo * ncombo; c++) {
        unsigned cc[3] = {c / (ncombo * ncombo), c / ncombo % ncombo, c % ncombo};
        unsigned ty[3], lv[3], vty[3], uty[3];
        tw_ti_combo(cc, ty, lv, vty, uty);
        if (!tw_ti_selected(sel, ty, lv)) continue;
        tw_ti_mark_factor(t, vty, lv, marks);
        tw_ti_mark_factor(t, uty, lv, marks);
    }
}
