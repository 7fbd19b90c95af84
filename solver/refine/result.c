/* result.c — the refinement result's bookkeeping, shared by the driver (refine.c) and the
 * methods beside it (gradient.c, solve.c): freeing a result and putting its coefficients in
 * index order. */
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/refine/methods_internal.h"

void tw_refine_result_free(tw_refine_result *r)
{
    if (!r) return;
    free(r->index);
    free(r->coef);
    free(r->trace);
    memset(r, 0, sizeof *r);
}

/* Orders (index, rgb) pairs by index. */
typedef struct pair {
    uint32_t index;    /* light index */
    double rgb[3];     /* coefficients */
} pair;

static int pair_cmp(const void *pa, const void *pb)
{
    const pair *a = pa, *b = pb;
    return (a->index > b->index) - (a->index < b->index);
}

tw_result tw_refine_sort(tw_refine_result *res, tw_error *err)
{
    pair *p = malloc((res->n + 1) * sizeof *p);
    if (!p) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory sorting %zu "
                                "coefficients", res->n);
    for (size_t a = 0; a < res->n; a++) {
        p[a].index = res->index[a];
        memcpy(p[a].rgb, res->coef + 3 * a, sizeof p[a].rgb);
    }
    qsort(p, res->n, sizeof *p, pair_cmp);
    for (size_t a = 0; a < res->n; a++) {
        res->index[a] = p[a].index;
        memcpy(res->coef + 3 * a, p[a].rgb, sizeof p[a].rgb);
    }
    free(p);
    return TW_OK;
}
