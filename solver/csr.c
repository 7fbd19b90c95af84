/* csr.c — per-vertex sparse coefficient sets (CSR): loading a scene signal whole (V, or the
 * ρ̃ of one view), truncation to a per-vertex budget (top-n by magnitude, the nonlinear
 * approximation the bench sweeps) and freeing. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/csr_internal.h"

/* ---- CSR truncation ---------------------------------------------------------------- */

/* A sparse entry while truncating. */
typedef struct csr_entry {
    uint32_t idx; /* basis index */
    float val;    /* value */
} csr_entry;

/* qsort order: larger |value| first, then lower index. */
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
    if (!dst->off || !dst->idx || !dst->val || !tmp) {
        free(tmp);
        tw_csr_free(dst);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "truncate: out of memory (%zu entries)",
                            total);
    }
    dst->rows = src->rows;
    size_t o = 0;
    for (size_t v = 0; v < src->rows; v++) {
        size_t a = (size_t)src->off[v], m = (size_t)(src->off[v + 1] - src->off[v]);
        for (size_t e = 0; e < m; e++) tmp[e] = (csr_entry){src->idx[a + e], src->val[a + e]};
        size_t keep = m;
        if (n && m > n) {
            qsort(tmp, m, sizeof *tmp, csr_mag_cmp);
            keep = n;
        }
        qsort(tmp, keep, sizeof *tmp, csr_idx_cmp);
        dst->off[v] = o;
        for (size_t e = 0; e < keep; e++, o++) {
            dst->idx[o] = tmp[e].idx;
            dst->val[o] = tmp[e].val;
        }
    }
    dst->off[src->rows] = o;
    free(tmp);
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
                size_t row = b / side, col = b % side, mx = row > col ? row : col;
                l = 0;
                while (((size_t)2 << l) <= mx) l++;
                size_t s = (size_t)1 << l;
                ty = row >= s ? row - s : row, tx = col >= s ? col - s : col;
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

/* Loads every chunk of V (view ignored) or of the ρ̃ of view `view` of scene s into one CSR;
 * the entry arrays start at `total` entries (the info's count, exact for V and view 0) and
 * grow when another view holds more.  exact: the final count must equal total. */
static tw_result load_rows(tw_scene *s, tw_scene_signal which, uint32_t view, tw_csr *out,
                           tw_error *err)
{
    memset(out, 0, sizeof *out);
    tw_scene_info info;
    memset(&info, 0, sizeof info);
    info.size = sizeof info;
    tw_result r = tw_scene_get_info(s, &info);
    if (r != TW_OK) return tw_error_set(err, r, "scene: cannot read its info");
    int exact = which == TW_SCENE_V || view == 0;
    size_t rows = (size_t)info.vertex_count, total = (size_t)info.nnz[which], cap = total;
    out->off = malloc((rows + 1) * sizeof *out->off);
    out->idx = malloc((cap ? cap : 1) * sizeof *out->idx);
    out->val = malloc((cap ? cap : 1) * sizeof *out->val);
    if (!out->off || !out->idx || !out->val) {
        tw_csr_free(out);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                            "scene: out of memory for %zu coefficients", total);
    }
    out->rows = rows;
    out->off[0] = 0;
    size_t o = 0, v = 0;
    uint64_t chunks = tw_scene_chunk_count(s);
    for (uint64_t c = 0; c < chunks; c++) {
        tw_scene_coeffs k;
        r = which == TW_SCENE_V ? tw_scene_load_coeffs(s, TW_SCENE_V, c, &k, err)
                                : tw_scene_load_rho(s, view, c, &k, err);
        if (r != TW_OK) {
            tw_csr_free(out);
            return r;
        }
        size_t n = (size_t)k.offsets[k.vertex_count];
        if (!exact && o + n > cap) { /* another view may hold more than view 0 */
            size_t nc = cap ? cap : 1024;
            while (nc < o + n) nc *= 2;
            uint32_t *ni = realloc(out->idx, nc * sizeof *ni);
            if (ni) out->idx = ni;
            float *nv = ni ? realloc(out->val, nc * sizeof *nv) : NULL;
            if (nv) out->val = nv;
            if (!ni || !nv) {
                tw_scene_coeffs_free(&k);
                tw_csr_free(out);
                return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                                    "scene: out of memory for %zu coefficients", nc);
            }
            cap = nc;
        }
        if (k.first_vertex != v || v + k.vertex_count > rows || o + n > cap) {
            tw_scene_coeffs_free(&k);
            tw_csr_free(out);
            return tw_error_set(err, TW_ERR_CORRUPT,
                                "scene: chunk %llu (first vertex %llu, %u rows, %zu entries) "
                                "does not continue vertex %zu / entry %zu of %zu",
                                (unsigned long long)c, (unsigned long long)k.first_vertex,
                                k.vertex_count, n, v, o, cap);
        }
        memcpy(out->idx + o, k.index, n * sizeof *out->idx);
        memcpy(out->val + o, k.value, n * sizeof *out->val);
        for (uint32_t i = 0; i < k.vertex_count; i++) out->off[v + i + 1] = o + k.offsets[i + 1];
        o += n;
        v += k.vertex_count;
        tw_scene_coeffs_free(&k);
    }
    if (v != rows || (exact && o != total)) {
        tw_csr_free(out);
        return tw_error_set(err, TW_ERR_CORRUPT,
                            "scene: chunks hold %zu vertices / %zu coefficients, info says "
                            "%zu / %zu", v, o, rows, total);
    }
    return TW_OK;
}

tw_result tw_scene_load_all(tw_scene *s, tw_scene_signal which, tw_csr *out, tw_error *err)
{
    return load_rows(s, which, 0, out, err);
}

tw_result tw_scene_load_rho_all(tw_scene *s, uint32_t view, tw_csr *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (view >= tw_scene_view_count(s))
        return tw_error_set(err, TW_ERR_RANGE, "scene: view %u of %u views", view,
                            tw_scene_view_count(s));
    return load_rows(s, TW_SCENE_RHO, view, out, err);
}
