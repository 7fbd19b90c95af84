/* write.c — the subset tensor file: the source's stored entries that a cover's index sets
 * can meet, block by block in the source's order, with its provenance.
 *
 * Why the rendered numbers do not change (docs/SOLVER.md "Subsets").  The solver visits
 * the entries of the selected blocks (tw_tensor_foreach) and accumulates those whose i, j, k
 * lie in its sets.  Materialized: a stored entry is kept when some permutation the symmetry
 * expands puts it inside the sets, so every entry the solver accumulates is in the subset,
 * in the same block and in the same relative order.  Separable: a 2D entry is the product of
 * a v-factor and a u-factor drawn from the expanded 1D blocks; a 1D entry is kept when, in
 * some orientation the symmetry allows, it is the v-factor (or the u-factor) of a face index
 * of the set in every slot, so both factors of every product the solver accumulates are
 * kept.  The expanded lists keep their magnitude order (ties by position, which removal
 * preserves), so the products come in the same relative order; a product whose factors
 * were dropped was never accumulated.  ε and every other field are the source's. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "precompute/subset/subset_internal.h"

/* The permutations of three slots the symmetry mask expands (identity first):
 * perm[g][s] = the stored slot that lands in slot s. */
static int sym_group(unsigned sym, int perm[6][3])
{
    static const int all[6][3] = {{0, 1, 2}, {1, 0, 2}, {0, 2, 1}, {2, 1, 0}, {1, 2, 0}, {2, 0, 1}};
    int pick[6], n = 0;
    pick[n++] = 0;
    if (sym == 7)
        for (int g = 1; g < 6; g++) pick[n++] = g;
    else if (sym == TW_SYM_IJ) pick[n++] = 1;
    else if (sym == TW_SYM_JK) pick[n++] = 2;
    else if (sym == TW_SYM_IK) pick[n++] = 3;
    for (int g = 0; g < n; g++) memcpy(perm[g], all[pick[g]], sizeof perm[g]);
    return n;
}

/* Per slot the 1D factors its face indices have: need[role][slot] flags (level, kind,
 * translate) at level·2·2^(L−1) + kind·2^(L−1) + translate; role 0 = v-factor, 1 = u-factor. */
typedef struct factor_need {
    size_t stride;      /* 2^(L−1): translates per (level, kind) row */
    uint8_t *need[2][3]; /* owned */
} factor_need;

/* Frees the tables. */
static void factor_need_free(factor_need *f)
{
    for (int r = 0; r < 2; r++)
        for (int s = 0; s < 3; s++) free(f->need[r][s]);
}

/* Builds the factor tables of cover c; TW_ERR_OUT_OF_MEMORY. */
static tw_result factor_need_make(const tw_subset_cover *c, factor_need *f, tw_error *err)
{
    memset(f, 0, sizeof *f);
    unsigned L = c->level;
    f->stride = (size_t)1 << (L - 1);
    size_t n = (size_t)L * 2 * f->stride;
    for (int r = 0; r < 2; r++)
        for (int s = 0; s < 3; s++)
            if (!(f->need[r][s] = calloc(n, 1))) {
                factor_need_free(f);
                return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "subset: out of memory");
            }
    for (int s = 0; s < 3; s++)
        for (size_t b = 0; b < c->n2; b++) {
            unsigned level, type, vk, uk;
            uint64_t tv, tu;
            if (!c->set[s][b] || tw_basis2_decode(L, b, &level, &type, &tv, &tu) != TW_OK ||
                tw_basis2_factors(type, &vk, &uk) != TW_OK)
                continue;
            f->need[0][s][(level * 2 + vk) * f->stride + tv] = 1;
            f->need[1][s][(level * 2 + uk) * f->stride + tu] = 1;
        }
    return TW_OK;
}

/* Returns 1 when stored entry x of block key k is kept (see the file comment). */
static int keep_entry(const tw_tensor_block_key *k, const uint32_t x[3], const tw_subset_cover *c,
                      const factor_need *f, int ng, const int perm[6][3])
{
    for (int g = 0; g < ng; g++) {
        const int *p = perm[g];
        if (k->dims == 2) {
            if (c->set[0][x[p[0]]] && c->set[1][x[p[1]]] && c->set[2][x[p[2]]]) return 1;
            continue;
        }
        for (int role = 0; role < 2; role++) {
            int all = 1;
            for (int s = 0; s < 3 && all; s++) {
                int q = p[s]; /* the stored slot that lands in slot s */
                all = f->need[role][s][(k->level[q] * 2u + k->type[q]) * f->stride + x[q]];
            }
            if (all) return 1;
        }
    }
    return 0;
}

/* Opens the output with the source's options and the provenance. */
static tw_result open_output(tw_tensor *src, tw_tensor_subset_info *prov, const char *out,
                             unsigned threads, tw_tensor_writer **w, tw_error *err)
{
    tw_tensor_write_options o = {
        .size = sizeof o,
        .family = {tw_tensor_family(src, 0), tw_tensor_family(src, 1), tw_tensor_family(src, 2)},
        .levels = tw_tensor_levels(src),
        .eps = tw_tensor_eps(src),
        .form = tw_tensor_get_form(src),
        .precision = tw_tensor_get_precision(src),
        .threads = threads,
        .params_json = tw_tensor_params_json(src),
        .shard_index = 0,
        .shard_count = 1,
        .placement = tw_tensor_placement(src),
    };
    tw_result r = tw_tensor_writer_create(out, &o, w, err);
    if (r == TW_OK) r = tw_tensor_writer_set_subset(*w, prov, err);
    return r;
}

/* Filters stored block b of src into w; adds to *st. */
static tw_result filter_block(tw_tensor *src, size_t b, const tw_subset_cover *c,
                              const factor_need *f, int ng, const int perm[6][3],
                              tw_tensor_writer *w, tw_subset_stats *st, tw_error *err)
{
    tw_tensor_block_info bi;
    tw_result r = tw_tensor_block_info_at(src, b, &bi);
    if (r != TW_OK) return tw_error_set(err, r, "subset: block %zu: no block info", b);
    st->entries_in += bi.entries;
    if (bi.entries == 0) return TW_OK;
    tw_tensor_block_data d;
    if ((r = tw_tensor_block_load(src, b, &d, err)) != TW_OK) return r;
    uint32_t *idx = malloc(3 * d.n * sizeof *idx);
    double *val = malloc(d.n * sizeof *val);
    size_t n = 0;
    tw_prune_stats ps = bi.stats;
    ps.kept_energy = ps.max_kept = 0;
    if (!idx || !val) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "subset: out of memory");
    for (size_t e = 0; r == TW_OK && e < d.n; e++) {
        if (!keep_entry(&bi.key, d.idx + 3 * e, c, f, ng, perm)) continue;
        memcpy(idx + 3 * n, d.idx + 3 * e, 3 * sizeof *idx);
        val[n] = d.value[e];
        ps.kept_energy += val[n] * val[n];
        if (fabs(val[n]) > ps.max_kept) ps.max_kept = fabs(val[n]);
        n++;
    }
    ps.kept = n;
    if (r == TW_OK && n) {
        r = tw_tensor_writer_add_block(w, &bi.key, n, idx, val, &ps, err);
        st->blocks_out++;
        st->entries_out += n;
    }
    free(idx);
    free(val);
    tw_tensor_block_data_free(&d);
    return r;
}

tw_result tw_subset_write(tw_tensor *src, const tw_subset_cover *c, tw_tensor_subset_info *prov,
                          const char *out, unsigned threads, tw_progress_fn progress,
                          void *progress_user, tw_subset_stats *st, tw_error *err)
{
    memset(st, 0, sizeof *st);
    if (c->level != tw_tensor_levels(src))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "subset: the sets are at L = %u, the "
                            "tensor at L = %u", c->level, tw_tensor_levels(src));
    size_t bytes = (c->n2 + 7) / 8;
    uint8_t *bits = calloc(3 * bytes, 1);
    factor_need f;
    tw_result r = bits ? factor_need_make(c, &f, err)
                       : tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "subset: out of memory");
    if (r != TW_OK) {
        free(bits);
        return r;
    }
    for (unsigned s = 0; s < 3; s++) {
        tw_subset_cover_bits(c, s, bits + s * bytes);
        prov->cover[s] = bits + s * bytes;
    }
    int perm[6][3], ng = sym_group(tw_tensor_symmetry(src), perm);
    tw_tensor_writer *w = NULL;
    r = open_output(src, prov, out, threads, &w, err);
    st->blocks_in = tw_tensor_block_count(src);
    for (size_t b = 0; r == TW_OK && b < st->blocks_in; b++) {
        r = filter_block(src, b, c, &f, ng, perm, w, st, err);
        if (r == TW_OK && progress) progress(progress_user, b + 1, st->blocks_in);
    }
    if (r == TW_OK) r = tw_tensor_writer_finish(w, err);
    tw_tensor_writer_destroy(w);
    factor_need_free(&f);
    for (unsigned s = 0; s < 3; s++) prov->cover[s] = NULL;
    free(bits);
    return r;
}
