/* render_tensor.c — the tensor-file path: contract the light with C once, then evaluate each
 * vertex as a sparse bilinear form.
 *
 * Why this shape (docs/SOLVER.md has the measurements): with the light fixed for a frame,
 * B = Σ_ik V_i ρ̃_k M_ik with M_ik = Σ_j C_ijk L_j.  M is built once per light from the
 * tensor's 2D entries (tw_tensor_foreach, which serves both storage forms: for the separable
 * form it multiplies the 1D factors on the fly), but only for the rows and columns the
 * scene's V and ρ̃ actually use, and only from blocks whose (level, type) pair in every slot
 * is one of those sets' pairs — the others are never decompressed, and each selected block is
 * decoded once however many face groups the memory cap makes.  Per vertex the cost is then nV·nρ
 * multiply-adds per face with dense row lookups, independent of the tensor's density. */
#include <stdlib.h>
#include <string.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "solver/render/contract_internal.h"
#include "triwave/tensor.h"

/* What the foreach callback needs. */
typedef struct contract_ctx {
    tw_contracted *m;     /* destination */
    const double *light;  /* light coefficients, 3·faces·n2 */
    const uint8_t *lnz;   /* groups·n2: lnz[g·n2 + j] = 1 when face index j is nonzero on some
                             face of face group g */
    unsigned group;       /* faces per group (the last one may hold fewer) */
    unsigned groups;      /* face groups */
    uint64_t visited;     /* entries seen */
    uint64_t used;        /* entries that contributed */
    double eps;           /* ignore |C| <= eps */
} contract_ctx;

/* Accumulates one tensor entry into M of every face group whose light uses index j.  The
 * faces of a group receive the entries in the order one pass per group would give them (the
 * entries a group's own selection leaves out have a row, light or column that group does not
 * use), so the result is that of separate passes, bit for bit. */
static int contract_visit(void *user, uint32_t i, uint32_t j, uint32_t k, double value)
{
    contract_ctx *c = user;
    c->visited++;
    int32_t r = c->m->row_of[i], q = c->m->col_of[k];
    if (r < 0 || q < 0 || !(value > c->eps || value < -c->eps)) return 0;
    size_t n2 = c->m->n2, cell = ((size_t)r * c->m->cols + (size_t)q) * TW_M_CELL;
    size_t stride = c->m->rows * c->m->cols * TW_M_CELL;
    int any = 0;
    for (unsigned g = 0; g < c->groups; g++) {
        if (!c->lnz[(size_t)g * n2 + j]) continue;
        any = 1;
        unsigned f0 = g * c->group, f1 = f0 + c->group < c->m->faces ? f0 + c->group : c->m->faces;
        for (unsigned f = f0; f < f1; f++) {
            const double *L = c->light + 3 * ((size_t)f * n2 + j);
            double *d = c->m->m + (size_t)f * stride + cell;
            d[0] += value * L[0];
            d[1] += value * L[1];
            d[2] += value * L[2];
        }
    }
    c->used += (uint64_t)any;
    return 0;
}

/* Marks in `used` (n2 bytes) every face index occurring in the rows of c. */
static void mark_used(const tw_csr *c, size_t n2, uint8_t *used)
{
    size_t total = (size_t)c->off[c->rows];
    for (size_t e = 0; e < total; e++) used[c->idx[e] % n2] = 1;
}

/* Narrows slot s of sel; see contract_internal.h. */
void tw_contract_narrow_slot(tw_tensor_select *sel, unsigned s, const uint8_t *used,
                             size_t n2, unsigned L)
{
    sel->pairs[s] = 0;
    for (size_t b = 0; b < n2; b++) {
        unsigned type, level;
        uint64_t tv, tu;
        if (!used[b] || tw_basis2_decode(L, b, &level, &type, &tv, &tu)) continue;
        tw_tensor_select_add(sel, s, level, type);
    }
}

/* Returns 1 when sel can take some block (no slot is empty). */
static int select_any(const tw_tensor_select *sel)
{
    return sel->pairs[0] && sel->pairs[1] && sel->pairs[2];
}

/* Marks in ul (n2 bytes) the face indices whose light coefficient is nonzero on some face of
 * [f0, f1), and adds to slot 1 of *sel their (level, type) pairs. */
static void group_light(const tw_light *light, unsigned f0, unsigned f1, uint8_t *ul,
                        size_t n2, unsigned L, tw_tensor_select *sel)
{
    memset(ul, 0, n2);
    for (unsigned f = f0; f < f1; f++)
        for (size_t b = 0; b < n2; b++) {
            const double *c = light->coef + 3 * (f * n2 + b);
            if (c[0] != 0 || c[1] != 0 || c[2] != 0) ul[b] = 1;
        }
    tw_tensor_select one;
    tw_contract_narrow_slot(&one, 1, ul, n2, L);
    sel->pairs[1] |= one.pairs[1];
}

/* Returns the faces per pass: as many as fit cap_bytes at per_face bytes each (≥ 1). */
static unsigned face_group(size_t per_face, size_t cap_bytes, unsigned faces)
{
    size_t group = per_face ? cap_bytes / per_face : faces;
    if (group < 1) group = 1;
    return group > faces ? faces : (unsigned)group;
}

/* Fills *out from the blocks marked in marks (tw_tensor_block_count entries). */
static tw_result reads_sum(const tw_tensor *t, const uint8_t *marks, tw_contract_reads *out,
                           tw_error *err)
{
    memset(out, 0, sizeof *out);
    out->blocks_total = tw_tensor_block_count(t);
    for (size_t b = 0; b < out->blocks_total; b++) {
        if (!marks[b]) continue;
        tw_tensor_block_info bi;
        tw_result r = tw_tensor_block_info_at(t, b, &bi);
        if (r != TW_OK) return tw_error_set(err, r, "contract: block %zu: no block info", b);
        out->blocks++;
        out->stored_bytes += bi.stored_bytes;
        out->decoded_bytes += bi.decoded_bytes;
    }
    return TW_OK;
}

/* The index sets of a contraction: face indices used by V (uv) and ρ̃ (ur) (n2 bytes each),
 * their counts, the face groups of the memory cap, the light's face indices per group (ul,
 * groups·n2 bytes) and the selection of every block some group needs (owned;
 * contract_sets_free). */
typedef struct contract_sets {
    uint8_t *uv, *ur, *ul;
    size_t rows, cols;
    unsigned group, groups;  /* faces per group, groups (0 when M is empty) */
    tw_tensor_select sel;    /* V pairs × the union of the groups' light pairs × ρ̃ pairs */
} contract_sets;

/* Frees the sets. */
static void contract_sets_free(contract_sets *u)
{
    free(u->uv);
    free(u->ur);
    free(u->ul);
}

/* TW_ERR_OUT_OF_MEMORY naming the size when one face of M exceeds the cap, else TW_OK. */
static tw_result check_cap(const contract_sets *u, size_t cap_bytes, tw_error *err)
{
    size_t per_face = u->rows * u->cols * TW_M_CELL * sizeof(double);
    if (per_face <= cap_bytes) return TW_OK;
    return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                        "contract: M for one face needs %zu bytes (%zu × %zu × RGB+pad) over the "
                        "cap of %zu; lower the V/ρ budgets", per_face, u->rows, u->cols,
                        cap_bytes);
}

/* Marks the face indices v and rho use, groups the faces to fit cap_bytes per group, marks
 * each group's light indices and builds the selection.  Only slot 1 differs between groups,
 * so the union of their selections is one selection whose slot 1 is the union of their light
 * pairs: it takes exactly the blocks some group needs, and one pass over it serves them all.
 * Fails with TW_ERR_OUT_OF_MEMORY when the sets cannot be made or a face is over the cap. */
static tw_result contract_sets_make(const tw_light *light, const tw_csr *v, const tw_csr *rho,
                                    size_t cap_bytes, contract_sets *u, tw_error *err)
{
    unsigned L = light->dom.level, faces = light->faces;
    size_t n2 = (size_t)light->side * light->side;
    memset(u, 0, sizeof *u);
    u->uv = calloc(n2, 1), u->ur = calloc(n2, 1);
    if (!u->uv || !u->ur) {
        contract_sets_free(u);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "contract: out of memory");
    }
    mark_used(v, n2, u->uv);
    mark_used(rho, n2, u->ur);
    for (size_t b = 0; b < n2; b++) {
        u->rows += u->uv[b];
        u->cols += u->ur[b];
    }
    tw_result r = check_cap(u, cap_bytes, err);
    size_t per_face = u->rows * u->cols * TW_M_CELL * sizeof(double);
    tw_tensor_select_none(&u->sel);
    if (r != TW_OK || per_face == 0) {
        if (r != TW_OK) contract_sets_free(u);
        return r;
    }
    u->group = face_group(per_face, cap_bytes, faces);
    u->groups = (faces + u->group - 1) / u->group;
    u->ul = calloc((size_t)u->groups * n2, 1);
    if (!u->ul) {
        contract_sets_free(u);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "contract: out of memory");
    }
    tw_contract_narrow_slot(&u->sel, 0, u->uv, n2, L);
    tw_contract_narrow_slot(&u->sel, 2, u->ur, n2, L);
    for (unsigned g = 0; g < u->groups; g++) {
        unsigned f0 = g * u->group, f1 = f0 + u->group < faces ? f0 + u->group : faces;
        group_light(light, f0, f1, u->ul + (size_t)g * n2, n2, L, &u->sel);
    }
    return TW_OK;
}

tw_result tw_contract_light(tw_tensor *t, const tw_light *light, const tw_csr *v,
                            const tw_csr *rho, double eps, size_t cap_bytes,
                            tw_contracted *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    double t0 = tw_now_seconds(), dec0 = tw_tensor_decode_seconds(t);
    uint64_t bytes0 = tw_tensor_bytes_decompressed(t);
    unsigned L = light->dom.level, faces = light->faces;
    size_t n2 = (size_t)light->side * light->side;
    if (tw_tensor_levels(t) != L)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "tensor has L = %u but the scene and light have L = %u",
                            tw_tensor_levels(t), L);
    out->faces = faces;
    out->level = L;
    out->n2 = n2;
    contract_sets u;
    tw_result r = contract_sets_make(light, v, rho, cap_bytes, &u, err);
    if (r != TW_OK) return r;
    out->row_of = malloc(n2 * sizeof *out->row_of);
    out->col_of = malloc(n2 * sizeof *out->col_of);
    uint8_t *marks = calloc(tw_tensor_block_count(t) + 1, 1);
    if (!out->row_of || !out->col_of || !marks) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "contract: out of memory");
        goto done;
    }
    for (size_t b = 0; b < n2; b++) {
        out->row_of[b] = u.uv[b] ? (int32_t)out->rows++ : -1;
        out->col_of[b] = u.ur[b] ? (int32_t)out->cols++ : -1;
    }
    size_t per_face = out->rows * out->cols * TW_M_CELL * sizeof(double);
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
    out->passes = u.groups;
    if (u.groups && select_any(&u.sel)) {
        contract_ctx ctx = {out, light->coef, u.ul, u.group, u.groups, 0, 0, eps};
        tw_tensor_select_blocks(t, &u.sel, TW_FOREACH_ALL, marks);
        r = tw_tensor_foreach(t, &u.sel, TW_FOREACH_ALL, contract_visit, &ctx, err);
        if (r != TW_OK) goto done;
        out->visited = ctx.visited;
        out->used = ctx.used;
    }
    r = reads_sum(t, marks, &out->reads, err);
done:
    contract_sets_free(&u);
    free(marks);
    if (r != TW_OK) {
        tw_contracted_free(out);
    } else {
        out->seconds = tw_now_seconds() - t0;
        out->decode_seconds = tw_tensor_decode_seconds(t) - dec0;
        out->bytes_decoded = tw_tensor_bytes_decompressed(t) - bytes0;
    }
    return r;
}

tw_result tw_contract_plan_reads(tw_tensor *t, const tw_light *light, const tw_csr *v,
                                 const tw_csr *rho, size_t cap_bytes, tw_contract_reads *out,
                                 tw_error *err)
{
    memset(out, 0, sizeof *out);
    unsigned L = light->dom.level;
    if (tw_tensor_levels(t) != L)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "tensor has L = %u but the scene and light have L = %u",
                            tw_tensor_levels(t), L);
    contract_sets u;
    tw_result r = contract_sets_make(light, v, rho, cap_bytes, &u, err);
    if (r != TW_OK) return r;
    uint8_t *marks = calloc(tw_tensor_block_count(t) + 1, 1);
    if (!marks) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "contract: out of memory");
    if (r == TW_OK && u.groups && select_any(&u.sel))
        tw_tensor_select_blocks(t, &u.sel, TW_FOREACH_ALL, marks);
    if (r == TW_OK) r = reads_sum(t, marks, out, err);
    contract_sets_free(&u);
    free(marks);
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
