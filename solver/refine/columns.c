/* columns.c — the columns of the inverse problem's matrix, M_xj = Σ_ik V_i(x) ρ̃_k(x) C_ijk
 * (observation x = vertex × view, light index j on one face; only that face's V and ρ̃
 * entries meet it, since the tensor lives on one face square).
 *
 * Two paths, both exact (no approximation beyond the file's own ε and the caller's eps):
 *
 * Tensor path.  A request for the light indices J is served in one pass over the tensor
 * blocks whose slot-1 (level, 2D type) some j ∈ J has and whose slots 0 and 2 can meet the
 * V and ρ̃ index sets the scene uses (U_V, U_ρ) — tw_tensor_foreach with that selection, so
 * blocks no candidate touches are never decompressed.  Per distinct face index b of J the
 * entries C_{i b k}, i ∈ U_V, k ∈ U_ρ, are gathered and sorted by (row of i, column of k,
 * slot of b) and indexed by a dense table of |U_V|·|U_ρ| offsets (the face indices, not the
 * domain's: 8 MB at L = 5).  Per observation, each pair of a V entry (face f, row r, value
 * v) and a ρ̃ entry on the same face (column c, value w) adds v·w·C into acc[slot][f] for
 * the entries of cell (r, c): the work is exactly the tensor entries that meet this
 * observation's V and ρ̃, and the column of candidate (f, b) is acc[slot b][f].  When the
 * table does not fit in a quarter of cap_bytes, the entries are sorted by (row, slot,
 * column) instead and each V entry walks its whole row against the ρ̃ row scattered densely
 * (Σ_{i ∈ V(x)} |row i| per observation: 10–100× more for high-order families, whose
 * entries pair every k of U_ρ).
 * The gathered entries are bounded by cap_bytes: a batch whose entries do not fit is split
 * in two (by face index, so each half reads fewer blocks) and served half by half.
 * Measured alternative not taken: contracting each candidate like tw_contract_light (a dense
 * |U_V| × |U_ρ| matrix per candidate and face) costs |U_V|·|U_ρ| per candidate and
 * observation-independent memory per candidate, but then nV·nρ per observation instead of
 * Σ|row|; the CSR is smaller and never slower for sparse V rows.
 *
 * Haar closed form (tensor NULL; haar V, light and ρ̃).  M_xj = ∫ V ρ̃ Ψ_j is the Haar
 * coefficient j of the product V·ρ̃; both are piecewise constant on the level-L texels, so
 * their product is too and lies in the span: its coefficients are exactly the forward Haar
 * transform of the texel-wise product.  Per observation and face that some requested j lies
 * on: scatter V and ρ̃ into dense face arrays, inverse Haar to the finest scaling
 * coefficients c (texel value c·2^L), multiply (product coefficient c_V·c_ρ·2^L), forward
 * Haar, read the requested entries: O(4^L) per face, the same for one column or all of the
 * face's columns.  So on the first request every observation's row is computed once and
 * its nonzeros cached (≈ |V ∪ ρ̃ ∪ ancestors of their common nodes| per row: the closed
 * form's support, a few hundred of the 6·4^L entries) when they fit in cap_bytes, stored by
 * column (light index); later requests copy the requested columns' nonzeros, O(nnz of
 * those columns), so offering a column again costs its own entries, not a pass over every
 * row.
 * Without room for the cache, each request recomputes the transforms.  Once the cache
 * holds every column, V and ρ̃ are never read again: the description's rows_done hook then
 * lets the caller free them (twsolve refine does: 0.6 GB at 6×32×32).
 *
 * Determinism: each observation is computed by one thread in a fixed order, so the columns
 * do not depend on the thread count. */
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "solver/render/contract_internal.h"
#include "solver/render/cover_internal.h"
#include "solver/observe/pixels_internal.h"
#include "solver/refine/columns_fine_internal.h"
#include "solver/refine/fine_kernels_internal.h"
#include "solver/refine/refine_internal.h"
#include "triwave/basis.h"
#include "triwave/tensor.h"

struct tw_colsrc {
    tw_system_desc d;        /* the description (borrowed pointers) */
    unsigned L, faces;       /* level, faces */
    size_t side, n2;         /* N, N² */
    tw_family *haar;         /* the light family of the Haar path (owned), else NULL */
    int32_t *row_of;         /* tensor path: n2, row of face index b in U_V or −1 (owned) */
    int32_t *col_of;         /* tensor path: n2, column of b in U_ρ or −1 (owned) */
    size_t rows, cols;       /* |U_V|, |U_ρ| */
    uint8_t *uv, *ur;        /* n2 flags: b used by some V / ρ̃ row (owned) */
    uint8_t *seen;           /* tensor path: per stored block, decoded already (owned) */
    int cached;              /* Haar path: 0 not tried, 1 rows cached, −1 they do not fit */
    uint64_t *roff;          /* Haar path: faces·n2 + 1 offsets of the cached columns (owned) */
    uint32_t *ridx;          /* Haar path: observations of the columns' nonzeros, ascending
                                within a column (owned) */
    double *rval;            /* Haar path: their values (owned) */
    size_t nblocks;          /* blocks in the tensor */
    double **kept;           /* tensor path: faces·n2 built columns (count doubles each) or
                                NULL, kept while kept_bytes stays within d.cap_bytes (owned) */
    size_t kept_bytes;       /* bytes held by kept */
    tw_colsrc_stats st;      /* counters */
    tw_system_desc pub;      /* what tw_colsrc_desc returns: with a mix, d's obs are the
                                mix's vertex samples and pub's the pixel rows */
    tw_finesrc *fine;        /* tensor path by the finest-level product, or NULL (owned) */
    char path[160];          /* how the columns are built (tw_colsrc_path) */
};

/* ---- shared checks ------------------------------------------------------------------- */

/* Checks that every index of the rows of c is below limit; names the signal and row. */
static tw_result check_rows(const tw_csr *c, const char *what, size_t limit, tw_error *err)
{
    for (size_t r = 0; r < c->rows; r++)
        for (uint64_t e = c->off[r]; e < c->off[r + 1]; e++)
            if (c->idx[e] >= limit)
                return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                    "columns: %s row %zu has index %u >= %zu (faces·N²)", what,
                                    r, c->idx[e], limit);
    return TW_OK;
}

/* Marks in used (n2 bytes) every face index occurring in the rows of c. */
static void mark_used(const tw_csr *c, size_t n2, uint8_t *used)
{
    size_t total = (size_t)c->off[c->rows];
    for (size_t e = 0; e < total; e++) used[c->idx[e] % n2] = 1;
}

/* Picks the tensor path's way of building columns (d.path): the finest-level product of
 * columns_fine.c when the tensor allows it, else the tensor's entries. */
static tw_result choose_path(tw_colsrc *cs, tw_error *err)
{
    char why[128] = "";
    if (cs->d.path != TW_COLS_ENTRIES) {
        tw_result r = tw_finesrc_create(&cs->d, &cs->fine, why, sizeof why, err);
        if (r != TW_OK) return r;
    } else {
        snprintf(why, sizeof why, "requested");
    }
    if (!cs->fine && cs->d.path == TW_COLS_FINE)
        return tw_error_set(err, TW_ERR_UNSUPPORTED, "columns: the finest-level product cannot "
                            "read this tensor: %s", why);
    if (cs->fine) {
        cs->st.fine = 1;
        snprintf(cs->path, sizeof cs->path, "finest-level product (band %zu, %s sums)",
                 tw_finesrc_band(cs->fine), tw_fine_kernel());
    } else {
        snprintf(cs->path, sizeof cs->path, "tensor entries (%s)", why);
    }
    return TW_OK;
}

const char *tw_colsrc_path(const tw_colsrc *cs)
{
    return cs->path;
}

tw_result tw_colsrc_create(const tw_system_desc *d, tw_colsrc **out, tw_error *err)
{
    *out = NULL;
    if (!d || !d->v || !d->obs || (d->views && !d->rho))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "columns: incomplete description");
    tw_colsrc *cs = calloc(1, sizeof *cs);
    if (!cs) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    cs->d = *d;
    cs->pub = *d;
    if (d->mix) cs->d.obs = &d->mix->samples; /* columns of samples, mixed into pixel rows */
    if (d->mix && d->mix->rows != d->obs->count) {
        free(cs);
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "columns: %zu pixel rows but %zu "
                            "observations", d->mix->rows, d->obs->count);
    }
    d = &cs->d;
    cs->L = d->dom.level;
    cs->faces = tw_domain_faces(&d->dom);
    cs->side = tw_domain_side(&d->dom);
    cs->n2 = cs->side * cs->side;
    size_t count = (size_t)cs->faces * cs->n2;
    tw_result r = check_rows(d->v, "V", count, err);
    for (unsigned w = 0; r == TW_OK && w < d->views; w++) {
        if (!d->rho[w] || d->rho[w]->rows != d->v->rows) {
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                             "columns: view %u has %zu rho rows but V has %zu", w,
                             d->rho[w] ? d->rho[w]->rows : 0, d->v->rows);
            break;
        }
        char what[32];
        snprintf(what, sizeof what, "rho (view %u)", w);
        r = check_rows(d->rho[w], what, count, err);
    }
    for (size_t x = 0; r == TW_OK && x < d->obs->count; x++)
        if (d->obs->vertex[x] >= d->v->rows || d->obs->view[x] >= d->views)
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                             "columns: observation %zu names vertex %u view %u, but the scene "
                             "has %zu vertices and %u views", x, d->obs->vertex[x],
                             d->obs->view[x], d->v->rows, d->views);
    if (r != TW_OK) goto fail;
    if (!d->tensor) {
        r = tw_family_create("haar", &cs->haar, err);
        if (r != TW_OK) goto fail;
        snprintf(cs->path, sizeof cs->path, "haar closed form");
        *out = cs;
        return TW_OK;
    }
    if (tw_tensor_levels(d->tensor) != cs->L) {
        r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                         "columns: tensor has L = %u but the scene has L = %u",
                         tw_tensor_levels(d->tensor), cs->L);
        goto fail;
    }
    r = tw_cover_check_rows(d->tensor, d->v, 0, "V rows", d->label, err);
    for (unsigned w = 0; r == TW_OK && w < d->views; w++) {
        char what[48];
        snprintf(what, sizeof what, "rho rows of view %u", w);
        r = tw_cover_check_rows(d->tensor, d->rho[w], 2, what, d->label, err);
    }
    if (r != TW_OK) goto fail;
    cs->row_of = malloc(cs->n2 * sizeof *cs->row_of);
    cs->col_of = malloc(cs->n2 * sizeof *cs->col_of);
    cs->uv = calloc(cs->n2, 1);
    cs->ur = calloc(cs->n2, 1);
    cs->nblocks = tw_tensor_block_count(d->tensor);
    cs->seen = calloc(cs->nblocks + 1, 1);
    if (!cs->row_of || !cs->col_of || !cs->uv || !cs->ur || !cs->seen) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
        goto fail;
    }
    mark_used(d->v, cs->n2, cs->uv);
    for (unsigned w = 0; w < d->views; w++) mark_used(d->rho[w], cs->n2, cs->ur);
    for (size_t b = 0; b < cs->n2; b++) {
        cs->row_of[b] = cs->uv[b] ? (int32_t)cs->rows++ : -1;
        cs->col_of[b] = cs->ur[b] ? (int32_t)cs->cols++ : -1;
    }
    cs->st.blocks_total = cs->nblocks;
    r = choose_path(cs, err);
    if (r != TW_OK) goto fail;
    *out = cs;
    return TW_OK;
fail:
    tw_colsrc_destroy(cs);
    return r;
}

void tw_colsrc_get_stats(const tw_colsrc *cs, tw_colsrc_stats *st)
{
    *st = cs->st;
}

const tw_family *tw_colsrc_light_family(const tw_colsrc *cs)
{
    return cs->haar ? cs->haar : tw_tensor_family(cs->d.tensor, 1);
}

const tw_system_desc *tw_colsrc_desc(const tw_colsrc *cs)
{
    return &cs->pub;
}

void tw_colsrc_destroy(tw_colsrc *cs)
{
    if (!cs) return;
    if (cs->kept)
        for (size_t c = 0; c < (size_t)cs->faces * cs->n2; c++) free(cs->kept[c]);
    free(cs->kept);
    tw_finesrc_destroy(cs->fine);
    tw_family_destroy(cs->haar);
    free(cs->row_of);
    free(cs->col_of);
    free(cs->uv);
    free(cs->ur);
    free(cs->seen);
    free(cs->roff);
    free(cs->ridx);
    free(cs->rval);
    free(cs);
}

/* ---- Haar closed form ---------------------------------------------------------------- */

/* In-place inverse 2D Haar of the N × N face array a (PyWavelets layout) to the finest
 * scaling coefficients; t is N² scratch. */
static void haar_inverse(double *a, size_t N, double *t)
{
    for (size_t s = 1; s < N; s *= 2) {
        for (size_t y = 0; y < s; y++)
            for (size_t x = 0; x < s; x++) {
                double A = a[y * N + x], H = a[y * N + s + x], V = a[(s + y) * N + x],
                       D = a[(s + y) * N + s + x];
                size_t o = 2 * y * (2 * s) + 2 * x;
                t[o] = 0.5 * (A + H + V + D);
                t[o + 1] = 0.5 * (A - H + V - D);
                t[o + 2 * s] = 0.5 * (A + H - V - D);
                t[o + 2 * s + 1] = 0.5 * (A - H - V + D);
            }
        for (size_t y = 0; y < 2 * s; y++) memcpy(a + y * N, t + y * 2 * s, 2 * s * sizeof *a);
    }
}

/* In-place forward 2D Haar of the finest scaling coefficients a (N × N) to the PyWavelets
 * layout; t is N² scratch. */
static void haar_forward(double *a, size_t N, double *t)
{
    for (size_t s = N / 2; s >= 1; s /= 2) {
        for (size_t y = 0; y < 2 * s; y++) memcpy(t + y * 2 * s, a + y * N, 2 * s * sizeof *a);
        for (size_t y = 0; y < s; y++)
            for (size_t x = 0; x < s; x++) {
                size_t o = 2 * y * (2 * s) + 2 * x;
                double c00 = t[o], c01 = t[o + 1], c10 = t[o + 2 * s], c11 = t[o + 2 * s + 1];
                a[y * N + x] = 0.5 * (c00 + c01 + c10 + c11);
                a[y * N + s + x] = 0.5 * (c00 - c01 + c10 - c11);
                a[(s + y) * N + x] = 0.5 * (c00 + c01 - c10 - c11);
                a[(s + y) * N + s + x] = 0.5 * (c00 - c01 - c10 + c11);
            }
        if (s == 1) break;
    }
}

/* Scatters the entries of row r of c that lie on face f into the dense face array a (n2),
 * returning how many there were; rows are sorted by index, so a face is one run. */
static size_t scatter_face(const tw_csr *c, size_t r, unsigned f, size_t n2, double *a)
{
    uint64_t e = c->off[r], e1 = c->off[r + 1];
    size_t lo = (size_t)f * n2, hi = lo + n2, got = 0;
    for (; e < e1; e++) {
        uint32_t i = c->idx[e];
        if (i >= lo && i < hi) a[i - lo] = c->val[e], got++;
    }
    return got;
}

/* Marks in live the node of face index b > 0 (of a 2^L side, N = 2^L) and all its
 * ancestors. */
static void mark_ancestors(unsigned L, size_t N, size_t b, uint8_t *live)
{
    unsigned l = 0, type;
    uint64_t tv = 0, tu = 0;
    tw_basis2_decode(L, b, &l, &type, &tv, &tu); /* cannot fail: b < N², L <= 12 */
    size_t ty = (size_t)tv, tx = (size_t)tu;
    for (;;) {
        size_t key = ty * N + ((size_t)1 << l) + tx;
        if (live[key]) break;
        live[key] = 1;
        if (l == 0) break;
        l--, ty /= 2, tx /= 2;
    }
}

/* Undoes scatter_face for row r of c on face f: zeroes a's entries (a may be NULL), and
 * with live non-NULL, marks (a == NULL) or unmarks (a != NULL) the nodes of the entries and
 * their ancestors — live is marked once per face before the sparse product, cleared after. */
static void clear_face(const tw_csr *c, size_t r, unsigned f, size_t n2, double *a, uint8_t *live)
{
    size_t lo = (size_t)f * n2, hi = lo + n2, N = 1;
    unsigned L = 0;
    while (N * N < n2) N *= 2, L++;
    for (uint64_t e = c->off[r]; e < c->off[r + 1]; e++) {
        uint32_t i = c->idx[e];
        if (i < lo || i >= hi) continue;
        if (a) a[i - lo] = 0.0;
        if (!live || i == lo) continue;
        if (a) {
            /* unmark: the node and its ancestors */
            unsigned l = 0, type;
            uint64_t tv = 0, tu = 0;
            tw_basis2_decode(L, i - lo, &l, &type, &tv, &tu);
            size_t ty = (size_t)tv, tx = (size_t)tu;
            for (;;) {
                live[ty * N + ((size_t)1 << l) + tx] = 0;
                if (l == 0) break;
                l--, ty /= 2, tx /= 2;
            }
        } else {
            mark_ancestors(L, N, i - lo, live);
        }
    }
}

/* Computes the Haar product transform of observation x on face f into a (n2; b, t
 * scratch); returns 0 when V or ρ̃ has no entry on the face (the row is 0 there). */
static int haar_face_row(const tw_colsrc *cs, size_t x, unsigned f, double *a, double *b,
                         double *t)
{
    const tw_system_desc *d = &cs->d;
    size_t vtx = d->obs->vertex[x], n2 = cs->n2, N = cs->side;
    memset(a, 0, 2 * n2 * sizeof *a);
    if (!scatter_face(d->v, vtx, f, n2, a) || !scatter_face(d->rho[d->obs->view[x]], vtx, f, n2, b))
        return 0;
    haar_inverse(a, N, t);
    haar_inverse(b, N, t);
    double amp = (double)N;
    for (size_t q = 0; q < n2; q++) a[q] *= b[q] * amp;
    haar_forward(a, N, t);
    return 1;
}

/* The sparse product transform of one face (the cache's kernel).  The Haar coefficients
 * of h = V·ρ̃ are found top-down: on a node's square V and ρ̃ have the values pv, pr of their
 * coarser parts plus their details below; where neither has a detail in the node's subtree,
 * h is the constant pv·pr there and every coefficient of h below is 0.  Otherwise the
 * children's values are pv + 2^l(s_x v_ad + s_y v_da + s_x s_y v_dd) (likewise for ρ̃), the
 * children's means m_c of h are found the same way (a texel's is its product), and h's
 * coefficients at the node are 2^-(l+2) Σ_c s m_c with the sign pattern s of ad, da, dd;
 * the node's mean is Σ m_c / 4.  So the work is the nodes of the subtree closure of V ∪ ρ̃,
 * not the 4^L texels, and the coefficients written are the row's exact support. */
typedef struct sparse_face {
    size_t N;              /* face side */
    unsigned L;            /* level */
    const double *v, *r;   /* dense coefficients of V and ρ̃ on the face (n2) */
    const uint8_t *live;   /* n2 flags at node ad indices: V or ρ̃ has a detail in the subtree */
    uint32_t base;         /* face·n2: domain-wide index of b = 0 */
    uint32_t *oi;          /* output indices */
    double *ov;            /* output values */
    size_t n;              /* outputs written */
} sparse_face;

/* Returns the mean of h on node (l, ty, tx)'s square, writing the node's and its
 * descendants' nonzero coefficients. */
static double sparse_node(sparse_face *sf, unsigned l, size_t ty, size_t tx, double pv, double pr)
{
    size_t s = (size_t)1 << l, N = sf->N;
    size_t bad = ty * N + s + tx, bda = (s + ty) * N + tx, bdd = (s + ty) * N + s + tx;
    if (!sf->live[bad]) return pv * pr;
    double va = sf->v[bad], vb = sf->v[bda], vc = sf->v[bdd];
    double ra = sf->r[bad], rb = sf->r[bda], rc = sf->r[bdd], amp = (double)s, m[4];
    for (int q = 0; q < 4; q++) {
        double sx = (q & 1) ? -1.0 : 1.0, sy = (q & 2) ? -1.0 : 1.0;
        double cv = pv + amp * (sx * va + sy * vb + sx * sy * vc);
        double cr = pr + amp * (sx * ra + sy * rb + sx * sy * rc);
        m[q] = l + 1 == sf->L ? cv * cr
                              : sparse_node(sf, l + 1, 2 * ty + (q >> 1), 2 * tx + (q & 1), cv, cr);
    }
    double k = 1.0 / (4.0 * amp);
    double cad = k * (m[0] - m[1] + m[2] - m[3]), cda = k * (m[0] + m[1] - m[2] - m[3]),
           cdd = k * (m[0] - m[1] - m[2] + m[3]);
    const size_t b3[3] = {bad, bda, bdd};
    const double c3[3] = {cad, cda, cdd};
    for (int t = 0; t < 3; t++)
        if (c3[t] != 0.0) sf->oi[sf->n] = sf->base + (uint32_t)b3[t], sf->ov[sf->n++] = c3[t];
    return 0.25 * (m[0] + m[1] + m[2] + m[3]);
}

/* Caches every observation's row (its nonzero Haar product coefficients over all faces) if
 * they fit in cap_bytes; sets cs->cached to 1 or −1. */
static void haar_cache(tw_colsrc *cs)
{
    const tw_system_desc *d = &cs->d;
    size_t count = d->obs->count, n2 = cs->n2, limit = d->cap_bytes / 12;
    unsigned F = cs->faces;
    cs->cached = -1;
    uint32_t *nnz = calloc(count + 1, sizeof *nnz);
    if (!nnz) return;
    unsigned nt = d->threads ? d->threads : 1;
    /* per thread: a contiguous range of observations into its own buffer, in order */
    uint32_t **ti = calloc(nt, sizeof *ti);
    double **tv = calloc(nt, sizeof *tv);
    size_t *tn = calloc(nt, sizeof *tn);
    int failed = !ti || !tv || !tn;
    size_t total = 0;
    if (!failed) {
#pragma omp parallel num_threads(nt) reduction(+ : total)
        {
            unsigned me = (unsigned)omp_get_thread_num(), all = (unsigned)omp_get_num_threads();
            size_t x0 = count * me / all, x1 = count * (me + 1) / all, cap = 0, n = 0;
            double *a = calloc(2 * n2, sizeof *a);
            uint8_t *live = calloc(n2, 1);
            uint32_t *oi = malloc(3 * n2 * sizeof *oi);
            double *ov = malloc(3 * n2 * sizeof *ov);
            uint32_t *bi = NULL;
            double *bv = NULL;
            int bad = !a || !live || !oi || !ov;
            for (size_t x = x0; x < x1 && !bad; x++) {
                size_t vtx = d->obs->vertex[x];
                const tw_csr *rho = d->rho[d->obs->view[x]];
                for (unsigned f = 0; f < F && !bad; f++) {
                    if (!scatter_face(d->v, vtx, f, n2, a)) continue;
                    if (!scatter_face(rho, vtx, f, n2, a + n2)) {
                        clear_face(d->v, vtx, f, n2, a, NULL);
                        continue;
                    }
                    clear_face(d->v, vtx, f, n2, NULL, live);
                    clear_face(rho, vtx, f, n2, NULL, live);
                    sparse_face sf = {.N = cs->side, .L = cs->L, .v = a, .r = a + n2,
                                      .live = live, .base = (uint32_t)(f * n2), .oi = oi + 1,
                                      .ov = ov + 1};
                    double mean = cs->L ? sparse_node(&sf, 0, 0, 0, a[0], a[n2]) : a[0] * a[n2];
                    oi[0] = (uint32_t)(f * n2), ov[0] = mean;
                    size_t got = sf.n + 1, from = mean != 0.0 ? 0 : 1;
                    clear_face(d->v, vtx, f, n2, a, live);
                    clear_face(rho, vtx, f, n2, a + n2, live);
                    if (n + got > cap) {
                        size_t nc = cap ? 2 * cap : 65536;
                        while (nc < n + got) nc *= 2;
                        uint32_t *ni = realloc(bi, nc * sizeof *ni);
                        double *nv = ni ? realloc(bv, nc * sizeof *nv) : NULL;
                        if (ni) bi = ni;
                        if (nv) bv = nv;
                        if (!ni || !nv) {
                            bad = 1;
                            break;
                        }
                        cap = nc;
                    }
                    /* in the order written: the transposition below walks observations in
                     * order, so each column's entries come out ascending whatever the order
                     * within a row (an insertion sort here was quadratic in a face's
                     * nonzeros: 60 % of the 6×64×64 cache build) */
                    memcpy(bi + n, oi + from, (got - from) * sizeof *bi);
                    memcpy(bv + n, ov + from, (got - from) * sizeof *bv);
                    n += got - from;
                    nnz[x] += (uint32_t)(got - from);
                }
                /* give up early when the rows cannot fit */
                if (n > limit) bad = 1;
            }
            free(a), free(live), free(oi), free(ov);
            ti[me] = bi;
            tv[me] = bv;
            tn[me] = bad ? (size_t)-1 : n;
            total += bad ? limit + 1 : n;
            (void)all;
        }
    }
    size_t ncol = (size_t)F * n2;
    uint64_t *at = !failed && total <= limit && total < UINT32_MAX
                       ? malloc((ncol + 1) * sizeof *at) : NULL;
    if (at && (cs->roff = calloc(ncol + 1, sizeof *cs->roff))) {
        /* the threads' rows, in observation order, transposed to columns in place, so at
         * most 20 bytes per nonzero are held at once (not 24): each entry's column becomes
         * its position in the CSC, the values move there and their buffers are freed, then
         * the observation indices are written */
        for (unsigned k = 0; k < nt; k++)
            for (size_t e = 0; e < tn[k]; e++) cs->roff[ti[k][e] + 1]++;
        for (size_t q = 0; q < ncol; q++) cs->roff[q + 1] += cs->roff[q];
        memcpy(at, cs->roff, ncol * sizeof *at);
        for (unsigned k = 0; k < nt; k++)
            for (size_t e = 0; e < tn[k]; e++) ti[k][e] = (uint32_t)at[ti[k][e]]++;
        cs->rval = malloc((total + 1) * sizeof *cs->rval);
        for (unsigned k = 0; cs->rval && k < nt; k++) {
            for (size_t e = 0; e < tn[k]; e++) cs->rval[ti[k][e]] = tv[k][e];
            free(tv[k]);
            tv[k] = NULL;
        }
        cs->ridx = cs->rval ? malloc((total + 1) * sizeof *cs->ridx) : NULL;
        if (cs->ridx) {
            size_t x = 0, left = 0;
            for (unsigned k = 0; k < nt; k++)
                for (size_t e = 0; e < tn[k]; e++) {
                    while (left == 0) left = nnz[x++];
                    cs->ridx[ti[k][e]] = (uint32_t)(x - 1);
                    left--;
                }
            cs->cached = 1;
        } else {
            free(cs->roff), free(cs->ridx), free(cs->rval);
            cs->roff = NULL, cs->ridx = NULL, cs->rval = NULL;
        }
    }
    free(at);
    for (unsigned k = 0; ti && tv && k < nt; k++) free(ti[k]), free(tv[k]);
    free(ti), free(tv), free(tn), free(nnz);
    if (cs->cached == 1 && d->rows_done) d->rows_done(d->rows_user); /* rows no longer read */
}

/* The Haar path from the cached columns: each requested column's nonzeros. */
static void haar_columns_cached(tw_colsrc *cs, const uint32_t *j, size_t n, double *cols)
{
    size_t count = cs->d.obs->count;
#pragma omp parallel for num_threads(cs->d.threads ? cs->d.threads : 1) schedule(dynamic, 16)
    for (size_t p = 0; p < n; p++) {
        double *col = cols + p * count;
        memset(col, 0, count * sizeof *cols);
        for (uint64_t e = cs->roff[j[p]]; e < cs->roff[j[p] + 1]; e++)
            col[cs->ridx[e]] = cs->rval[e];
    }
}

/* The Haar path: see the file header. */
static tw_result haar_columns(tw_colsrc *cs, const uint32_t *j, size_t n, double *cols,
                              tw_error *err)
{
    if (cs->cached == 0) haar_cache(cs);
    if (cs->cached == 1) {
        haar_columns_cached(cs, j, n, cols);
        return TW_OK;
    }
    const tw_system_desc *d = &cs->d;
    size_t count = d->obs->count, n2 = cs->n2;
    unsigned F = cs->faces;
    /* candidates grouped per face: order[] lists positions sorted by face */
    size_t *order = malloc((n ? n : 1) * sizeof *order), *fstart = calloc(F + 1, sizeof *fstart);
    size_t *fill = calloc(F, sizeof *fill);
    if (!order || !fstart || !fill) {
        free(order), free(fstart), free(fill);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    }
    for (size_t p = 0; p < n; p++) fstart[j[p] / n2 + 1]++;
    for (unsigned f = 0; f < F; f++) fstart[f + 1] += fstart[f];
    for (size_t p = 0; p < n; p++) {
        unsigned f = j[p] / (uint32_t)n2;
        order[fstart[f] + fill[f]++] = p;
    }
    free(fill);
    int failed = 0;
#pragma omp parallel num_threads(d->threads ? d->threads : 1)
    {
        double *a = malloc(3 * n2 * sizeof *a);
        if (!a) {
#pragma omp atomic write
            failed = 1;
        }
#pragma omp for schedule(dynamic, 64)
        for (size_t x = 0; x < count; x++) {
            if (!a) continue;
            for (unsigned f = 0; f < F; f++) {
                if (fstart[f] == fstart[f + 1]) continue;
                int live = haar_face_row(cs, x, f, a, a + n2, a + 2 * n2);
                for (size_t q = fstart[f]; q < fstart[f + 1]; q++) {
                    size_t p = order[q];
                    cols[p * count + x] = live ? a[j[p] - (size_t)f * n2] : 0.0;
                }
            }
        }
        free(a);
    }
    free(order);
    free(fstart);
    if (failed) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    return TW_OK;
}

/* ---- tensor path --------------------------------------------------------------------- */

/* One gathered tensor entry C_{i b k}: the row of i, the batch slot of b, the column of k. */
typedef struct gathered {
    uint32_t row;     /* row of i in U_V */
    uint32_t slot;    /* slot of b among the batch's distinct face indices */
    uint32_t col;     /* column of k in U_ρ */
    uint32_t pad;     /* (alignment) */
    double value;     /* C_{i b k} */
} gathered;

/* What the foreach callback needs. */
typedef struct gather_ctx {
    const tw_colsrc *cs;     /* the builder */
    const int32_t *slot_of;  /* n2: batch slot of face index b, or −1 */
    gathered *e;             /* entries so far */
    size_t n, cap, limit;    /* count, allocated, most allowed by the memory cap */
    int overflow;            /* 1 when the limit was hit (the batch must be split) */
    int nomem;               /* 1 when an allocation failed */
} gather_ctx;

/* Collects one tensor entry that the batch and the scene's index sets can use. */
static int gather_visit(void *user, uint32_t i, uint32_t j, uint32_t k, double value)
{
    gather_ctx *g = user;
    int32_t s = g->slot_of[j], r = g->cs->row_of[i], c = g->cs->col_of[k];
    double eps = g->cs->d.eps;
    if (s < 0 || r < 0 || c < 0 || !(value > eps || value < -eps)) return 0;
    if (g->n == g->cap) {
        if (g->cap >= g->limit) {
            g->overflow = 1;
            return 1;
        }
        size_t nc = g->cap ? 2 * g->cap : 4096;
        if (nc > g->limit) nc = g->limit;
        gathered *ne = realloc(g->e, nc * sizeof *ne);
        if (!ne) {
            g->nomem = 1;
            return 1;
        }
        g->e = ne;
        g->cap = nc;
    }
    g->e[g->n++] = (gathered){(uint32_t)r, (uint32_t)s, (uint32_t)c, 0, value};
    return 0;
}

/* Orders gathered entries by (row, slot, col), a unique key. */
static int gathered_cmp(const void *pa, const void *pb)
{
    const gathered *a = pa, *b = pb;
    if (a->row != b->row) return a->row < b->row ? -1 : 1;
    if (a->slot != b->slot) return a->slot < b->slot ? -1 : 1;
    return (a->col > b->col) - (a->col < b->col);
}

/* Orders gathered entries by (row, col, slot), a unique key: the pair index's order. */
static int gathered_pair_cmp(const void *pa, const void *pb)
{
    const gathered *a = pa, *b = pb;
    if (a->row != b->row) return a->row < b->row ? -1 : 1;
    if (a->col != b->col) return a->col < b->col ? -1 : 1;
    return (a->slot > b->slot) - (a->slot < b->slot);
}

/* Counts, once each, the stored blocks the selection reads (tw_tensor_select_blocks: the
 * blocks tw_tensor_foreach decodes for it). */
static void count_blocks(tw_colsrc *cs, const tw_tensor_select *sel)
{
    uint8_t *marks = calloc(cs->nblocks + 1, 1);
    if (!marks) return;
    tw_tensor_select_blocks(cs->d.tensor, sel, TW_FOREACH_ALL, marks);
    for (size_t b = 0; b < cs->nblocks; b++) {
        tw_tensor_block_info info;
        if (!marks[b] || cs->seen[b] || tw_tensor_block_info_at(cs->d.tensor, b, &info) != TW_OK)
            continue;
        cs->seen[b] = 1;
        cs->st.blocks_read++;
        cs->st.bytes_compressed += info.stored_bytes;
        cs->st.bytes_decoded += info.decoded_bytes;
    }
    free(marks);
}

/* Evaluates the gathered entries for every observation into the columns of the batch
 * positions pos[0..n) (candidate p has face j[p] / n2 and slot slot_of[b]): with pairptr
 * (rows·cols + 1 offsets of the (row, col, slot)-sorted entries) only the entries of the
 * (V entry, ρ̃ entry) pairs of the observation are visited; otherwise (rowptr over the
 * (row, slot, col)-sorted entries) every entry of its V rows. */
static tw_result tensor_eval(tw_colsrc *cs, const gathered *e, const uint64_t *rowptr,
                             const uint64_t *pairptr, size_t nslots, const uint32_t *j,
                             const size_t *pos, size_t n, const int32_t *slot_of, double *cols,
                             tw_error *err)
{
    const tw_system_desc *d = &cs->d;
    size_t count = d->obs->count, n2 = cs->n2, ncol = cs->cols;
    unsigned F = cs->faces;
    int failed = 0;
#pragma omp parallel num_threads(d->threads ? d->threads : 1)
    {
        double *rd = calloc((size_t)F * ncol + 1, sizeof *rd);
        double *acc = calloc(nslots * F + 1, sizeof *acc);
        if (!rd || !acc) {
#pragma omp atomic write
            failed = 1;
        }
#pragma omp for schedule(dynamic, 64)
        for (size_t x = 0; x < count; x++) {
            if (!rd || !acc) continue;
            size_t vtx = d->obs->vertex[x];
            const tw_csr *rho = d->rho[d->obs->view[x]], *v = d->v;
            for (uint64_t q = rho->off[vtx]; q < rho->off[vtx + 1]; q++) {
                uint32_t i = rho->idx[q];
                rd[(size_t)(i / n2) * ncol + (size_t)cs->col_of[i % n2]] = rho->val[q];
            }
            memset(acc, 0, nslots * F * sizeof *acc);
            for (uint64_t q = v->off[vtx]; pairptr && q < v->off[vtx + 1]; q++) {
                uint32_t i = v->idx[q];
                size_t f = i / n2, r = (size_t)cs->row_of[i % n2];
                double vv = v->val[q];
                for (uint64_t z = rho->off[vtx]; z < rho->off[vtx + 1]; z++) {
                    uint32_t k = rho->idx[z];
                    if (k / n2 != f) continue;
                    size_t cell = r * ncol + (size_t)cs->col_of[k % n2];
                    double w = vv * rho->val[z];
                    for (uint64_t a = pairptr[cell]; a < pairptr[cell + 1]; a++)
                        acc[(size_t)e[a].slot * F + f] += w * e[a].value;
                }
            }
            for (uint64_t q = v->off[vtx]; !pairptr && q < v->off[vtx + 1]; q++) {
                uint32_t i = v->idx[q];
                size_t f = i / n2, r = (size_t)cs->row_of[i % n2];
                const double *rf = rd + f * ncol;
                double vv = v->val[q];
                for (uint64_t a = rowptr[r]; a < rowptr[r + 1];) {
                    uint32_t s = e[a].slot;
                    double sum = 0.0;
                    for (; a < rowptr[r + 1] && e[a].slot == s; a++) sum += e[a].value * rf[e[a].col];
                    acc[(size_t)s * F + f] += vv * sum;
                }
            }
            for (size_t p = 0; p < n; p++) {
                size_t c = pos[p];
                cols[c * count + x] = acc[(size_t)slot_of[j[c] % n2] * F + j[c] / n2];
            }
            for (uint64_t q = rho->off[vtx]; q < rho->off[vtx + 1]; q++) {
                uint32_t i = rho->idx[q];
                rd[(size_t)(i / n2) * ncol + (size_t)cs->col_of[i % n2]] = 0.0;
            }
        }
        free(rd);
        free(acc);
    }
    if (failed) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    return TW_OK;
}

/* Serves the batch positions pos[0..n) of request j (sorted by face index), splitting it
 * when its tensor entries exceed the memory cap. */
static tw_result tensor_batch(tw_colsrc *cs, const uint32_t *j, const size_t *pos, size_t n,
                              double *cols, tw_error *err)
{
    size_t n2 = cs->n2;
    int32_t *slot_of = malloc(n2 * sizeof *slot_of);
    uint8_t *ul = calloc(n2, 1);
    if (!slot_of || !ul) {
        free(slot_of), free(ul);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    }
    for (size_t b = 0; b < n2; b++) slot_of[b] = -1;
    size_t nslots = 0;
    for (size_t p = 0; p < n; p++) {
        uint32_t b = j[pos[p]] % (uint32_t)n2;
        if (slot_of[b] < 0) slot_of[b] = (int32_t)nslots++;
        ul[b] = 1;
    }
    tw_tensor_select sel;
    tw_tensor_select_all(&sel);
    tw_contract_narrow_slot(&sel, 0, cs->uv, n2, cs->L);
    tw_contract_narrow_slot(&sel, 1, ul, n2, cs->L);
    tw_contract_narrow_slot(&sel, 2, cs->ur, n2, cs->L);
    free(ul);
    size_t per_thread = ((size_t)cs->faces * cs->cols + nslots * cs->faces) * sizeof(double);
    size_t budget = cs->d.cap_bytes > per_thread ? cs->d.cap_bytes - per_thread : 0;
    gather_ctx g = {.cs = cs, .slot_of = slot_of, .limit = budget / (2 * sizeof(gathered))};
    tw_result r = TW_OK;
    if (sel.pairs[0] && sel.pairs[1] && sel.pairs[2]) {
        tw_error e2;
        double dec0 = tw_tensor_decode_seconds(cs->d.tensor);
        r = tw_tensor_foreach(cs->d.tensor, &sel, TW_FOREACH_ALL, gather_visit, &g, &e2);
        cs->st.decode_seconds += tw_tensor_decode_seconds(cs->d.tensor) - dec0;
        if (r != TW_OK && !g.overflow && !g.nomem) {
            free(slot_of);
            free(g.e);
            return tw_error_set(err, r, "columns: reading the tensor: %s", e2.message);
        }
        count_blocks(cs, &sel);
    }
    if (g.nomem) {
        free(slot_of), free(g.e);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory for %zu tensor "
                            "entries", g.cap);
    }
    if (g.overflow) {
        free(slot_of), free(g.e);
        if (nslots <= 1)
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                                "columns: the tensor entries of one light index exceed the cap "
                                "of %zu bytes; raise the memory cap or lower the V/rho budgets",
                                cs->d.cap_bytes);
        /* split where the face index changes, near the middle */
        size_t h = n / 2;
        while (h > 0 && j[pos[h]] % n2 == j[pos[h - 1]] % n2) h--;
        if (h == 0) {
            h = n / 2;
            while (h < n && j[pos[h]] % n2 == j[pos[h - 1]] % n2) h++;
        }
        r = tensor_batch(cs, j, pos, h, cols, err);
        if (r == TW_OK) r = tensor_batch(cs, j, pos + h, n - h, cols, err);
        return r;
    }
    /* the pair index when its table fits in a quarter of the cap */
    size_t cells = cs->rows * cs->cols;
    int pairs = (cells + 1) * sizeof(uint64_t) <= cs->d.cap_bytes / 4;
    qsort(g.e, g.n, sizeof *g.e, pairs ? gathered_pair_cmp : gathered_cmp);
    uint64_t *ptr = calloc((pairs ? cells : cs->rows) + 1, sizeof *ptr);
    if (!ptr) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    if (r == TW_OK) {
        size_t span = pairs ? cells : cs->rows;
        for (size_t a = 0; a < g.n; a++)
            ptr[(pairs ? (size_t)g.e[a].row * cs->cols + g.e[a].col : g.e[a].row) + 1]++;
        for (size_t q = 0; q < span; q++) ptr[q + 1] += ptr[q];
        r = tensor_eval(cs, g.e, pairs ? NULL : ptr, pairs ? ptr : NULL, nslots ? nslots : 1, j,
                        pos, n, slot_of, cols, err);
    }
    free(ptr);
    free(g.e);
    free(slot_of);
    return r;
}

/* One position with its sort key (the face index of its light index): the key travels with
 * the record, so the sort needs no context and is safe for concurrent callers. */
typedef struct {
    uint32_t face; /* j[pos] % n2 */
    size_t pos;    /* position in j */
} face_pos;

/* qsort order: face index ascending, then position (a total order: the stable order). */
static int face_pos_cmp(const void *pa, const void *pb)
{
    const face_pos *a = pa, *b = pb;
    if (a->face != b->face) return a->face < b->face ? -1 : 1;
    return (a->pos > b->pos) - (a->pos < b->pos);
}

/* Builds the tensor path's columns of the n indices j into cols (sorted by face index for
 * the block walk). */
static tw_result tensor_columns(tw_colsrc *cs, const uint32_t *j, size_t n, double *cols,
                                tw_error *err)
{
    size_t *pos = malloc(n * sizeof *pos);
    face_pos *fp = malloc(n * sizeof *fp);
    if (!pos || !fp) {
        free(pos), free(fp);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    }
    for (size_t p = 0; p < n; p++) fp[p] = (face_pos){.face = j[p] % (uint32_t)cs->n2, .pos = p};
    qsort(fp, n, sizeof *fp, face_pos_cmp);
    for (size_t p = 0; p < n; p++) pos[p] = fp[p].pos;
    free(fp);
    tw_result r = tensor_batch(cs, j, pos, n, cols, err);
    free(pos);
    return r;
}

/* Tensor path with the cache of built columns: copies the kept ones, builds the others in
 * one batch and keeps them while the cache fits d.cap_bytes. */
static tw_result tensor_columns_cached(tw_colsrc *cs, const uint32_t *j, size_t n, double *cols,
                                       tw_error *err)
{
    size_t count = cs->d.obs->count, bytes = count * sizeof(double);
    if (!cs->kept && !(cs->kept = calloc((size_t)cs->faces * cs->n2, sizeof *cs->kept)))
        return tensor_columns(cs, j, n, cols, err);
    uint32_t *miss = malloc(n * sizeof *miss);
    size_t *at = malloc(n * sizeof *at);
    size_t nm = 0;
    if (!miss || !at) {
        free(miss), free(at);
        return tensor_columns(cs, j, n, cols, err);
    }
    for (size_t p = 0; p < n; p++) {
        if (cs->kept[j[p]]) {
            memcpy(cols + p * count, cs->kept[j[p]], bytes);
            cs->st.columns_reused++;
        } else {
            miss[nm] = j[p];
            at[nm++] = p;
        }
    }
    tw_result r = TW_OK;
    if (nm) {
        double *built = malloc(nm * bytes + 1);
        r = built ? tensor_columns(cs, miss, nm, built, err)
                  : tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory for %zu "
                                 "columns of %zu observations", nm, count);
        for (size_t q = 0; r == TW_OK && q < nm; q++) {
            memcpy(cols + at[q] * count, built + q * count, bytes);
            if (cs->kept[miss[q]] || cs->kept_bytes + bytes > cs->d.cap_bytes) continue;
            if ((cs->kept[miss[q]] = malloc(bytes + 1))) {
                memcpy(cs->kept[miss[q]], built + q * count, bytes);
                cs->kept_bytes += bytes;
            }
        }
        free(built);
    }
    free(miss), free(at);
    return r;
}

tw_result tw_colsrc_columns(tw_colsrc *cs, const uint32_t *j, size_t n, double *cols,
                            tw_error *err)
{
    double t0 = tw_now_seconds();
    size_t limit = (size_t)cs->faces * cs->n2;
    for (size_t p = 0; p < n; p++)
        if (j[p] >= limit)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                "columns: light index %u >= %zu (faces·N²)", j[p], limit);
    if (n == 0) return TW_OK;
    if (cs->d.tensor) {
        tw_result rc = tw_cover_check_indices(cs->d.tensor, j, n, cs->d.label, err);
        if (rc != TW_OK) return rc;
    }
    double *scols = cols;
    if (cs->d.mix && !(scols = malloc(n * cs->d.obs->count * sizeof *scols + 1)))
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory for %zu "
                            "columns of %zu vertex samples", n, cs->d.obs->count);
    tw_result r = cs->fine       ? tw_finesrc_columns(cs->fine, j, n, scols, err)
                  : cs->d.tensor ? tensor_columns_cached(cs, j, n, scols, err)
                                 : haar_columns(cs, j, n, scols, err);
    if (cs->d.mix) {
        if (r == TW_OK)
            r = tw_obs_mix_columns(cs->d.mix, tw_colsrc_light_family(cs), j, n, scols, cols,
                                   err);
        free(scols);
    }
    if (r == TW_OK) {
        cs->st.columns += n;
        cs->st.seconds += tw_now_seconds() - t0;
    }
    return r;
}
