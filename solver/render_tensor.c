/* render_tensor.c — the tensor-file path: contract the light with C once, then evaluate each
 * vertex as a sparse bilinear form.
 *
 * Why this shape (docs/SOLVER.md has the measurements): with the light fixed for a frame,
 * B = Σ_ik V_i ρ̃_k M_ik with M_ik = Σ_j C_ijk L_j.  M is built once per light from the
 * tensor's 2D entries (tw_tensor_foreach, which serves both storage forms: for the separable
 * form it multiplies the 1D factors on the fly), but only for the rows and columns the
 * scene's V and ρ̃ actually use, and only from blocks whose slot (level, type) can meet
 * those sets — the others are never decompressed.  Per vertex the cost is then nV·nρ
 * multiply-adds per face with dense row lookups, independent of the tensor's density. */
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "format/common/error_internal.h"
#include "solver/contract_internal.h"
#include "triwave/tensor.h"

/* What the foreach callback needs. */
typedef struct contract_ctx {
    tw_contracted *m;     /* destination */
    const double *light;  /* light coefficients, 3·faces·n2 */
    const uint8_t *lnz;   /* n2: 1 when face index j is nonzero on some face of the group */
    unsigned f0, f1;      /* faces [f0, f1) of this pass */
    double *block;        /* M of the group: (f1−f0)·rows·cols·3 */
    uint64_t visited;     /* entries seen */
    uint64_t used;        /* entries that contributed */
    double eps;           /* ignore |C| <= eps */
} contract_ctx;

/* Accumulates one tensor entry into the group's M. */
static int contract_visit(void *user, uint32_t i, uint32_t j, uint32_t k, double value)
{
    contract_ctx *c = user;
    c->visited++;
    int32_t r = c->m->row_of[i], q = c->m->col_of[k];
    if (r < 0 || q < 0 || !c->lnz[j] || !(value > c->eps || value < -c->eps)) return 0;
    c->used++;
    size_t n2 = c->m->n2, cell = ((size_t)r * c->m->cols + (size_t)q) * TW_M_CELL;
    size_t stride = c->m->rows * c->m->cols * TW_M_CELL;
    for (unsigned f = c->f0; f < c->f1; f++) {
        const double *L = c->light + 3 * ((size_t)f * n2 + j);
        double *d = c->block + (size_t)(f - c->f0) * stride + cell;
        d[0] += value * L[0];
        d[1] += value * L[1];
        d[2] += value * L[2];
    }
    return 0;
}

/* Marks in `used` (n2 bytes) every face index occurring in the rows of c. */
static void mark_used(const tw_csr *c, size_t n2, uint8_t *used)
{
    size_t total = (size_t)c->off[c->rows];
    for (size_t e = 0; e < total; e++) used[c->idx[e] % n2] = 1;
}

/* Narrows slot s of sel to the levels and 2D types of the face indices marked in used. */
static void narrow_slot(tw_tensor_select *sel, unsigned s, const uint8_t *used, size_t n2,
                        unsigned L)
{
    uint8_t lmin = 255, lmax = 0, mask = 0;
    for (size_t b = 0; b < n2; b++) {
        if (!used[b]) continue;
        unsigned type, level;
        uint64_t tv, tu;
        if (tw_basis2_decode(L, b, &level, &type, &tv, &tu)) continue;
        if (level < lmin) lmin = (uint8_t)level;
        if (level > lmax) lmax = (uint8_t)level;
        mask |= (uint8_t)(1u << type);
    }
    if (!mask) lmin = lmax = 0; /* nothing used: the empty type mask selects nothing */
    sel->level_min[s] = lmin;
    sel->level_max[s] = lmax;
    sel->type_mask[s] = mask;
}

tw_result tw_contract_light(tw_tensor *t, const tw_light *light, const tw_csr *v,
                            const tw_csr *rho, double eps, size_t cap_bytes,
                            tw_contracted *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    double t0 = tw_now_seconds();
    unsigned L = light->dom.level, faces = light->faces;
    size_t n2 = (size_t)light->side * light->side;
    if (tw_tensor_levels(t) != L)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "tensor has L = %u but the scene and light have L = %u",
                            tw_tensor_levels(t), L);
    out->faces = faces;
    out->level = L;
    out->n2 = n2;
    out->row_of = malloc(n2 * sizeof *out->row_of);
    out->col_of = malloc(n2 * sizeof *out->col_of);
    uint8_t *uv = calloc(n2, 1), *ur = calloc(n2, 1), *ul = calloc(n2, 1);
    tw_result r = TW_OK;
    if (!out->row_of || !out->col_of || !uv || !ur || !ul) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "contract: out of memory");
        goto done;
    }
    mark_used(v, n2, uv);
    mark_used(rho, n2, ur);
    for (size_t b = 0; b < n2; b++) {
        out->row_of[b] = uv[b] ? (int32_t)out->rows++ : -1;
        out->col_of[b] = ur[b] ? (int32_t)out->cols++ : -1;
    }
    size_t per_face = out->rows * out->cols * TW_M_CELL * sizeof(double);
    if (per_face > cap_bytes) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                         "contract: M for one face needs %zu bytes (%zu × %zu × RGB+pad) over the "
                         "cap of %zu; lower the V/ρ budgets", per_face, out->rows, out->cols,
                         cap_bytes);
        goto done;
    }
    /* 64-byte aligned, so no 32-byte cell straddles a cache line */
    size_t mbytes = per_face ? faces * per_face : sizeof(double);
    void *mem = NULL;
    if (posix_memalign(&mem, 64, mbytes) == 0) memset(mem, 0, mbytes);
    out->m = mem;
    if (!out->m) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "contract: out of memory for M (%zu bytes)",
                         faces * per_face);
        goto done;
    }
    if (per_face == 0) goto done;
    unsigned group = (unsigned)(cap_bytes / per_face);
    if (group > faces) group = faces;
    for (unsigned f0 = 0; f0 < faces; f0 += group) {
        unsigned f1 = f0 + group < faces ? f0 + group : faces;
        memset(ul, 0, n2);
        for (unsigned f = f0; f < f1; f++)
            for (size_t b = 0; b < n2; b++) {
                const double *c = light->coef + 3 * (f * n2 + b);
                if (c[0] != 0 || c[1] != 0 || c[2] != 0) ul[b] = 1;
            }
        tw_tensor_select sel;
        tw_tensor_select_all(&sel);
        narrow_slot(&sel, 0, uv, n2, L);
        narrow_slot(&sel, 1, ul, n2, L);
        narrow_slot(&sel, 2, ur, n2, L);
        contract_ctx ctx = {out, light->coef, ul, f0, f1,
                            out->m + (size_t)f0 * out->rows * out->cols * TW_M_CELL, 0, 0, eps};
        if (sel.type_mask[0] && sel.type_mask[1] && sel.type_mask[2]) {
            r = tw_tensor_foreach(t, &sel, TW_FOREACH_ALL, contract_visit, &ctx, err);
            if (r != TW_OK) goto done;
        }
        out->visited += ctx.visited;
        out->used += ctx.used;
        out->passes++;
    }
done:
    free(uv);
    free(ur);
    free(ul);
    if (r != TW_OK) tw_contracted_free(out);
    else out->seconds = tw_now_seconds() - t0;
    return r;
}

void tw_contracted_free(tw_contracted *m)
{
    if (!m) return;
    free(m->row_of);
    free(m->col_of);
    free(m->m);
    m->row_of = m->col_of = NULL;
    m->m = NULL;
}
