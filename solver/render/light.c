/* light.c — environment light in the wavelet domain: per-face projection of per-texel RGB
 * radiance into the light family, and the coefficient budget (top-n by RGB norm). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/dwt.h"

tw_result tw_light_project(tw_light *out, const tw_domain *dom, const tw_family *fam,
                           const float *texels, tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (!dom || !fam || !texels || dom->level > TW_DWT_MAX_LEVEL)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light projection: bad argument");
    unsigned faces = tw_domain_faces(dom), side = tw_domain_side(dom);
    size_t n2 = (size_t)side * side, count = faces * n2;
    for (size_t t = 0; t < count; t++)
        for (int c = 0; c < 3; c++)
            if (!isfinite(texels[3 * t + c]))
                return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                    "light: texel %zu (face %zu, row %zu, col %zu) channel %d "
                                    "is not finite", t, t / n2, (t % n2) / side, t % side, c);
    double *coef = malloc(3 * count * sizeof *coef);
    double *face = malloc(n2 * sizeof *face);
    double *work = malloc(tw_dwt_work_size(dom->level) * sizeof *work);
    if (!coef || !face || !work) {
        free(coef), free(face), free(work);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "light: out of memory for %zu texels",
                            count);
    }
    tw_result r = TW_OK;
    for (unsigned f = 0; f < faces && r == TW_OK; f++)
        for (int c = 0; c < 3 && r == TW_OK; c++) {
            for (size_t b = 0; b < n2; b++) face[b] = texels[3 * (f * n2 + b) + c];
            r = tw_dwt2_project(fam, face, dom->level, work);
            for (size_t b = 0; b < n2; b++) coef[3 * (f * n2 + b) + c] = face[b];
        }
    free(face);
    free(work);
    if (r != TW_OK) {
        free(coef);
        return tw_error_set(err, r, "light: projection into family %s failed",
                            tw_family_name(fam));
    }
    out->dom = *dom;
    out->faces = faces;
    out->side = side;
    out->count = count;
    out->coef = coef;
    out->kept = 0;
    for (size_t i = 0; i < count; i++)
        if (coef[3 * i] != 0 || coef[3 * i + 1] != 0 || coef[3 * i + 2] != 0) out->kept++;
    return TW_OK;
}

/* A coefficient's rank key for the budget. */
typedef struct light_rank {
    double mag;    /* squared RGB norm */
    size_t index;  /* domain-wide index */
} light_rank;

/* qsort order: larger magnitude first, then lower index. */
static int light_rank_cmp(const void *a, const void *b)
{
    const light_rank *x = a, *y = b;
    if (x->mag != y->mag) return x->mag > y->mag ? -1 : 1;
    return x->index < y->index ? -1 : x->index > y->index;
}

tw_result tw_light_budget(tw_light *l, size_t n, int per_face, tw_error *err)
{
    if (n == 0) return TW_OK;
    size_t group = per_face ? l->count / l->faces : l->count;
    light_rank *rk = malloc(group * sizeof *rk);
    if (!rk) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "light budget: out of memory");
    l->kept = 0;
    for (size_t g0 = 0; g0 < l->count; g0 += group) {
        for (size_t i = 0; i < group; i++) {
            const double *c = l->coef + 3 * (g0 + i);
            rk[i].mag = c[0] * c[0] + c[1] * c[1] + c[2] * c[2];
            rk[i].index = g0 + i;
        }
        qsort(rk, group, sizeof *rk, light_rank_cmp);
        for (size_t i = n; i < group; i++) {
            double *c = l->coef + 3 * rk[i].index;
            c[0] = c[1] = c[2] = 0;
        }
        for (size_t i = 0; i < group && i < n; i++)
            if (rk[i].mag > 0) l->kept++;
    }
    free(rk);
    return TW_OK;
}

void tw_light_free(tw_light *l)
{
    if (!l) return;
    free(l->coef);
    l->coef = NULL;
}
