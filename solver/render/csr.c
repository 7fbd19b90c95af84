/* csr.c — per-vertex sparse coefficient sets (CSR): loading a scene signal (V, or the ρ̃ of
 * one view), whole or for a vertex range (only the chunks holding it are decoded), cut to a
 * per-vertex budget as each row is copied (from the chunk's head blocks when the budget fits
 * them), truncation of loaded rows to a budget (top-n by magnitude, the nonlinear
 * approximation the bench sweeps) and freeing.  Both cuts are tw_scene_cut_row: the
 * entries a sort by (|value| descending, index ascending) would put first, found by
 * selection without sorting (bench/bench_scene_budget.c measures both). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/render/csr_internal.h"
#include "triwave/basis.h"

/* ---- CSR truncation ---------------------------------------------------------------- */

/* A sparse entry while ordering a row that is not sorted by index. */
typedef struct csr_entry {
    uint32_t idx; /* basis index */
    float val;    /* value */
} csr_entry;

/* qsort order: larger |value| first, then lower index (the budgets' tie order). */
static int csr_mag_cmp(const void *a, const void *b)
{
    const csr_entry *x = a, *y = b;
    float ax = fabsf(x->val), ay = fabsf(y->val);
    if (ax != ay) return ax > ay ? -1 : 1;
    return x->idx < y->idx ? -1 : x->idx > y->idx;
}

/* qsort order: ascending index. */
static int csr_idx_cmp(const void *a, const void *b)
{
    const csr_entry *x = a, *y = b;
    return x->idx < y->idx ? -1 : x->idx > y->idx;
}

tw_result tw_csr_truncate(const tw_csr *src, size_t n, tw_csr *dst, tw_error *err)
{
    memset(dst, 0, sizeof *dst);
    size_t total = 0, widest = 0;
    for (size_t v = 0; v < src->rows; v++) {
        size_t m = (size_t)(src->off[v + 1] - src->off[v]);
        total += (n && m > n) ? n : m;
        if (m > widest) widest = m;
    }
    dst->off = malloc((src->rows + 1) * sizeof *dst->off);
    dst->idx = malloc((total ? total : 1) * sizeof *dst->idx);
    dst->val = malloc((total ? total : 1) * sizeof *dst->val);
    csr_entry *tmp = malloc((widest ? widest : 1) * sizeof *tmp);
    uint32_t *ti = malloc((widest ? widest : 1) * sizeof *ti);
    float *tv = malloc((widest ? widest : 1) * sizeof *tv);
    float *scratch = malloc((widest ? widest : 1) * sizeof *scratch);
    if (!dst->off || !dst->idx || !dst->val || !tmp || !ti || !tv || !scratch) {
        free(tmp), free(ti), free(tv), free(scratch);
        tw_csr_free(dst);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "truncate: out of memory (%zu entries)",
                            total);
    }
    dst->rows = src->rows;
    size_t o = 0;
    for (size_t v = 0; v < src->rows; v++) {
        size_t a = (size_t)src->off[v], m = (size_t)(src->off[v + 1] - src->off[v]);
        const uint32_t *ri = src->idx + a;
        const float *rv = src->val + a;
        size_t e = 1;
        while (e < m && ri[e] > ri[e - 1]) e++;
        if (e < m) { /* not sorted by index: sort a copy, so ties still go to lower indices */
            for (e = 0; e < m; e++) tmp[e] = (csr_entry){ri[e], rv[e]};
            qsort(tmp, m, sizeof *tmp, csr_idx_cmp);
            for (e = 0; e < m; e++) ti[e] = tmp[e].idx, tv[e] = tmp[e].val;
            ri = ti, rv = tv;
        }
        dst->off[v] = o;
        o += tw_scene_cut_row(ri, rv, m, n, scratch, dst->idx + o, dst->val + o);
    }
    dst->off[src->rows] = o;
    free(tmp), free(ti), free(tv), free(scratch);
    return TW_OK;
}

/* Returns the position of idx in the ascending list ids[0..m), or m when absent. */
static size_t csr_find(const uint32_t *ids, size_t m, uint32_t idx)
{
    size_t lo = 0, hi = m;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        if (ids[mid] < idx) lo = mid + 1;
        else hi = mid;
    }
    return lo < m && ids[lo] == idx ? lo : m;
}

/* Writes the up to 3 face-local positions of node (l, ty, tx) (l < 0: the φ0) into pos;
 * returns how many. */
static int csr_node_positions(int l, size_t ty, size_t tx, size_t side, size_t pos[3])
{
    if (l < 0) {
        pos[0] = 0;
        return 1;
    }
    size_t s = (size_t)1 << l;
    pos[0] = ty * side + s + tx, pos[1] = (s + ty) * side + tx, pos[2] = (s + ty) * side + s + tx;
    return 3;
}

tw_result tw_csr_truncate_tree(const tw_csr *src, size_t n, unsigned level, tw_csr *dst,
                               tw_error *err)
{
    if (!n) return tw_csr_truncate(src, 0, dst, err);
    memset(dst, 0, sizeof *dst);
    size_t side = (size_t)1 << level, n2 = side * side, total = 0, widest = 0;
    for (size_t v = 0; v < src->rows; v++) {
        size_t m = (size_t)(src->off[v + 1] - src->off[v]);
        total += m > n ? n : m;
        if (m > widest) widest = m;
    }
    dst->off = malloc((src->rows + 1) * sizeof *dst->off);
    dst->idx = malloc((total ? total : 1) * sizeof *dst->idx);
    dst->val = malloc((total ? total : 1) * sizeof *dst->val);
    csr_entry *tmp = malloc((widest ? widest : 1) * sizeof *tmp);
    uint32_t *ids = malloc((widest ? widest : 1) * sizeof *ids);
    uint8_t *kept = malloc(widest ? widest : 1);
    size_t *add = malloc((3 * (level + 1) + 1) * sizeof *add);
    if (!dst->off || !dst->idx || !dst->val || !tmp || !ids || !kept || !add) {
        free(tmp), free(ids), free(kept), free(add);
        tw_csr_free(dst);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "truncate: out of memory (%zu entries)",
                            total);
    }
    dst->rows = src->rows;
    size_t o = 0;
    for (size_t v = 0; v < src->rows; v++) {
        size_t a = (size_t)src->off[v], m = (size_t)(src->off[v + 1] - src->off[v]), left = n;
        dst->off[v] = o;
        for (size_t e = 0; e < m; e++) tmp[e] = (csr_entry){src->idx[a + e], src->val[a + e]};
        qsort(tmp, m, sizeof *tmp, csr_idx_cmp);
        for (size_t e = 0; e < m; e++) ids[e] = tmp[e].idx, kept[e] = 0;
        /* visit by decreasing magnitude through a sorted copy of the positions */
        csr_entry *by = malloc((m ? m : 1) * sizeof *by);
        if (!by) {
            free(tmp), free(ids), free(kept), free(add);
            tw_csr_free(dst);
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "truncate: out of memory");
        }
        memcpy(by, tmp, m * sizeof *by);
        qsort(by, m, sizeof *by, csr_mag_cmp);
        for (size_t q = 0; q < m && left > 0; q++) {
            size_t p = csr_find(ids, m, by[q].idx);
            if (kept[p]) continue;
            size_t f = by[q].idx / n2, b = by[q].idx % n2, na = 0;
            /* the node of b, then its ancestors up to the φ0 */
            int l = -1;
            size_t ty = 0, tx = 0;
            if (b) {
                unsigned lb = 0, type;
                uint64_t tv = 0, tu = 0;
                tw_basis2_decode(level, b, &lb, &type, &tv, &tu); /* b < side², level <= 12 */
                l = (int)lb, ty = (size_t)tv, tx = (size_t)tu;
            }
            for (;; l--, ty /= 2, tx /= 2) {
                size_t pos[3];
                int np = csr_node_positions(l, ty, tx, side, pos);
                for (int k = 0; k < np; k++) {
                    size_t at = csr_find(ids, m, (uint32_t)(f * n2 + pos[k]));
                    if (at < m && !kept[at]) add[na++] = at;
                }
                if (l < 0) break;
            }
            if (na > left) continue;
            for (size_t k = 0; k < na; k++) kept[add[k]] = 1;
            left -= na;
        }
        free(by);
        for (size_t e = 0; e < m; e++)
            if (kept[e]) dst->idx[o] = tmp[e].idx, dst->val[o++] = tmp[e].val;
    }
    dst->off[src->rows] = o;
    free(tmp), free(ids), free(kept), free(add);
    return TW_OK;
}

void tw_csr_free(tw_csr *c)
{
    if (!c) return;
    free(c->off);
    free(c->idx);
    free(c->val);
    c->off = NULL;
    c->idx = NULL;
    c->val = NULL;
    c->rows = 0;
}

/* Grows the entry arrays of out to hold at least `need` entries (capacity *cap); 0 or -1. */
static int csr_reserve(tw_csr *out, size_t need, size_t *cap)
{
    if (need <= *cap) return 0;
    size_t nc = *cap ? *cap : 1024;
    while (nc < need) nc *= 2;
    uint32_t *ni = realloc(out->idx, nc * sizeof *ni);
    if (!ni) return -1;
    out->idx = ni;
    float *nv = realloc(out->val, nc * sizeof *nv);
    if (!nv) return -1;
    out->val = nv;
    *cap = nc;
    return 0;
}

tw_result tw_scene_load_rows(tw_scene *s, tw_scene_signal which, uint32_t view, uint64_t first,
                             uint64_t end, size_t budget, tw_csr *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    tw_scene_info info = {.size = sizeof info};
    if (tw_scene_get_info(s, &info) != TW_OK)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene: cannot read its info");
    if (which == TW_SCENE_RHO && view >= info.view_count)
        return tw_error_set(err, TW_ERR_RANGE, "scene: view %u of %u views", view,
                            info.view_count);
    size_t rows = (size_t)info.vertex_count;
    if (first > end || end > rows)
        return tw_error_set(err, TW_ERR_RANGE, "scene: vertices %llu..%llu not within the %zu "
                            "vertices", (unsigned long long)first, (unsigned long long)end, rows);
    size_t cap = 0, o = 0, v = 0, nch = info.chunk_vertices;
    float *scratch = NULL;
    size_t scratch_cap = 0;
    out->off = malloc((rows + 1) * sizeof *out->off);
    tw_result r = out->off ? TW_OK : TW_ERR_OUT_OF_MEMORY;
    out->rows = rows;
    for (uint64_t c = first / nch; r == TW_OK && first < end && c * nch < end; c++) {
        tw_scene_coeffs k;
        r = tw_scene_load_top(s, which, view, c, budget, &k, err);
        if (r != TW_OK) break;
        size_t lo = first > k.first_vertex ? (size_t)(first - k.first_vertex) : 0;
        size_t hi = k.first_vertex + k.vertex_count < end ? k.vertex_count
                                                          : (size_t)(end - k.first_vertex);
        size_t widest = 0;
        for (size_t i = lo; i < hi; i++)
            if (k.offsets[i + 1] - k.offsets[i] > widest)
                widest = (size_t)(k.offsets[i + 1] - k.offsets[i]);
        if (widest > scratch_cap) {
            float *ns = realloc(scratch, widest * sizeof *ns);
            if (ns) scratch = ns, scratch_cap = widest;
        }
        if (widest > scratch_cap || csr_reserve(out, o + (size_t)(k.offsets[hi] - k.offsets[lo]), &cap))
            r = TW_ERR_OUT_OF_MEMORY;
        for (size_t i = lo; r == TW_OK && i < hi; i++) {
            for (; v <= k.first_vertex + i; v++) out->off[v] = o;
            size_t a = (size_t)k.offsets[i];
            o += tw_scene_cut_row(k.index + a, k.value + a, (size_t)(k.offsets[i + 1] - a), budget,
                                scratch, out->idx + o, out->val + o);
        }
        tw_scene_coeffs_free(&k);
    }
    free(scratch);
    if (r == TW_OK && csr_reserve(out, 1, &cap)) r = TW_ERR_OUT_OF_MEMORY;
    if (r == TW_ERR_OUT_OF_MEMORY)
        tw_error_set(err, r, "scene: out of memory for %zu coefficients", o);
    if (r != TW_OK) {
        tw_csr_free(out);
        return r;
    }
    for (; v <= rows; v++) out->off[v] = o;
    int exact = first == 0 && end == rows && budget == 0 && (which == TW_SCENE_V || view == 0);
    if (exact && o != info.nnz[which]) {
        tw_csr_free(out);
        return tw_error_set(err, TW_ERR_CORRUPT, "scene: chunks hold %zu coefficients, info "
                            "says %llu", o, (unsigned long long)info.nnz[which]);
    }
    return TW_OK;
}

/* Returns the vertex count of s (0 if its info cannot be read). */
static uint64_t csr_scene_rows(const tw_scene *s)
{
    tw_scene_info info = {.size = sizeof info};
    return tw_scene_get_info(s, &info) == TW_OK ? info.vertex_count : 0;
}

tw_result tw_scene_load_all(tw_scene *s, tw_scene_signal which, tw_csr *out, tw_error *err)
{
    return tw_scene_load_rows(s, which, 0, 0, csr_scene_rows(s), 0, out, err);
}

tw_result tw_scene_load_rho_all(tw_scene *s, uint32_t view, tw_csr *out, tw_error *err)
{
    return tw_scene_load_rows(s, TW_SCENE_RHO, view, 0, csr_scene_rows(s), 0, out,
                              err);
}
