/* csr.c — per-vertex sparse coefficient sets (CSR): truncation to a per-vertex budget (top-n
 * by magnitude, the nonlinear approximation the bench sweeps) and freeing. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/render_internal.h"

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
