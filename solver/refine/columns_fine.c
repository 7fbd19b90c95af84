/* columns_fine.c — the columns of the inverse problem, M_xj = Σ_ik V_i ρ̃_k C_ijk, for any
 * family triple, one observation's whole row at a time through the finest scaling level.
 *
 * The derivation.  On one axis of a face let φ1_x, φ2_y, φ3_z (x, y, z < N = 2^L) be the
 * finest scaling functions of the three families, placed as the tensor places them, and
 * Q(x, y, z) = ∫ φ1_x φ2_y φ3_z their triple products (the table the generator analyses into
 * the 1D factors, docs/TENSORS.md §2).  A face function of family F is Σ_x a[x] φ_x(v) φ_x'(u)
 * with a = the inverse 2D transform of its coefficients, so for one observation on one face
 *     M_x,j = ∫ V ρ̃ Ψ_j = Σ_y W2[j][y] G[y],
 *     G[yv, yu] = Σ_{x, z} aV[xv, xu] aρ[zv, zu] Q(xv, yv, zv) Q(xu, yu, zu),
 * i.e. the row is the light family's forward 2D transform of G (W2 orthogonal).  Q is
 * circulant, Q(a, b, c) = q(b − a, c − a) (offsets mod N), and banded: q(d, e) ≠ 0 only where
 * the three supports meet (|band| ≈ 150 offsets for haar,coif2,coif2, ≈ 400 for coif2).  With
 * x = y − d per axis, G is computed in three passes (all offsets mod N):
 *     T[d][zv][w]  = Σ_e q(d, e) aρ[zv, w + e]                          (u axis, ρ̃ only)
 *     H[xv][e][yu] = Σ_d aV[xv, yu − d] T[d][xv + e][yu − d]            (u axis, the product)
 *     G[yv][yu]    = Σ_(d, e) q(d, e) H[yv − d][e][yu]                   (v axis)
 * about 3·|band|·N² multiply-adds per face, against Σ over the entries C_{i·k} that meet the
 * observation for the tensor's own entries.  The result is the tensor contraction itself,
 * not an approximation: the same integrals, summed in another order.
 *
 * Where Q comes from.  The tensor file's finest 1D factor blocks (all three slots at level
 * L − 1, types φ/ψ) are the one-level analysis of Q along each axis: c = (A1 ⊗ A2 ⊗ A3) Q with
 * orthogonal A_s, so Q = the one-level inverse transform of c along each axis (slot s with
 * family s).  Reading Q from the file makes the path follow whatever placement, families and
 * custom filters the generator used; the circulant structure is checked on every entry (a
 * file whose table is not circulant is not used), and values below 1e-14 of the largest are
 * the rounding residue of exact zeros and are dropped (the file's own noise floor is 1e-13).
 * Only an unpruned (ε = 0) float64 whole tensor is read this way: pruned or float32 factors
 * would make Q differ from the entries the tensor path sums, by more than rounding. */
#include "solver/refine/columns_fine_internal.h"

#include <math.h>
#include <omp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/refine/fine_kernels_internal.h"
#include "triwave/dwt.h"
#include "triwave/family.h"
#include "triwave/tensor.h"

/* Relative size below which a value of the transformed table is rounding residue. */
#define FINE_DROP 1e-14
/* Largest deviation from circulance accepted, relative to max |q| (rounding of the three
 * one-level transforms is ~1e-16 of the largest factor). */
#define FINE_CIRCULANT_TOL 1e-11
/* Largest difference accepted between rows of unit functions and the file's entries,
 * relative to the largest entry (rounding: ~1e-14 measured up to L = 4). */
#define FINE_CHECK_TOL 1e-11

struct tw_finesrc {
    tw_system_desc d;          /* the description (borrowed pointers) */
    const tw_family *fam[3];   /* V, light, ρ̃ families (borrowed from the tensor) */
    unsigned L, faces;         /* level, faces */
    size_t N, n2;              /* face side, N² */
    size_t nband;              /* nonzero offsets of q */
    size_t nd;                 /* distinct d of the band */
    int32_t *dval;             /* nd: the d values, ascending (owned) */
    size_t *dstart;            /* nd + 1: band entries of d index k (sorted by d, e) (owned) */
    int32_t *be;               /* nband: e of each band entry (owned) */
    size_t *bei;               /* nband: index of that e among the distinct e (owned) */
    double *bq;                /* nband: q(d, e) (owned) */
    size_t ne;                 /* distinct e of the band */
    int32_t *eval;             /* ne: the e values (owned) */
    size_t *fstart;            /* faces + 1: observations per face (owned) */
    uint32_t *fobs;            /* the observations whose V and ρ̃ both meet face f, ascending,
                                  at fobs[fstart[f] .. fstart[f + 1]) (owned) */
    double **cache;            /* faces: n2 × nobs_f rows, value of light index b of the
                                  face's k-th observation at [b·nobs_f + k], or NULL (owned) */
    int tried;                 /* the cache was filled (as far as it fits) */
    int sorted;                /* every observed V and ρ̃ row is sorted by index */
    size_t cached_bytes;       /* bytes in cache */
};

/* ---- the finest-level table from the file ----------------------------------------- */

/* Returns 1 when slots a and b hold families the file treats as permutable. */
static int slots_permutable(unsigned sym, unsigned a, unsigned b)
{
    if (a == b) return 1;
    if (sym == 7) return 1;
    unsigned lo = a < b ? a : b, hi = a < b ? b : a;
    if (lo == 0 && hi == 1) return (sym & TW_SYM_IJ) != 0;
    if (lo == 1 && hi == 2) return (sym & TW_SYM_JK) != 0;
    return (sym & TW_SYM_IK) != 0;
}

/* Fills c (N³, zeroed by the caller) with the 1D factors of all three slots at level L − 1,
 * indexed by the one-level layout p = type·N/2 + translate, symmetric storage expanded. */
static tw_result load_finest(struct tw_tensor *t, unsigned L, double *c, tw_error *err)
{
    static const unsigned perm[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2},
                                        {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    unsigned sym = tw_tensor_symmetry(t);
    int ok[6];
    for (int p = 0; p < 6; p++) {
        ok[p] = 1;
        for (unsigned s = 0; s < 3; s++) ok[p] &= slots_permutable(sym, s, perm[p][s]);
    }
    size_t N = (size_t)1 << L, half = N / 2, nb = tw_tensor_block_count(t);
    for (size_t b = 0; b < nb; b++) {
        tw_tensor_block_info info;
        tw_result r = tw_tensor_block_info_at(t, b, &info);
        if (r != TW_OK) return tw_error_set(err, r, "columns: tensor block %zu", b);
        if (info.key.dims != 1 || info.key.level[0] != L - 1 || info.key.level[1] != L - 1 ||
            info.key.level[2] != L - 1 || info.entries == 0)
            continue;
        tw_tensor_block_data bd;
        tw_error e2;
        r = tw_tensor_block_load(t, b, &bd, &e2);
        if (r != TW_OK) return tw_error_set(err, r, "columns: reading tensor block %zu: %s", b,
                                            e2.message);
        for (size_t q = 0; q < bd.n; q++) {
            size_t tup[3];
            for (unsigned s = 0; s < 3; s++)
                tup[s] = (size_t)info.key.type[s] * half + bd.idx[3 * q + s];
            for (int p = 0; p < 6; p++) {
                if (!ok[p]) continue;
                size_t u[3];
                for (unsigned s = 0; s < 3; s++) u[perm[p][s]] = tup[s];
                if (u[0] >= N || u[1] >= N || u[2] >= N) continue;
                c[(u[0] * N + u[1]) * N + u[2]] = bd.value[q];
            }
        }
        tw_tensor_block_data_free(&bd);
    }
    return TW_OK;
}

/* Applies the one-level inverse transform of family f along axis `axis` of the N³ array c. */
static tw_result inverse_axis(const tw_family *f, double *c, unsigned L, unsigned axis,
                              double *vec, double *work)
{
    size_t N = (size_t)1 << L, stride = axis == 2 ? 1 : axis == 1 ? N : N * N;
    for (size_t a = 0; a < N; a++)
        for (size_t b = 0; b < N; b++) {
            size_t base = axis == 2 ? (a * N + b) * N : axis == 1 ? a * N * N + b : a * N + b;
            for (size_t x = 0; x < N; x++) vec[x] = c[base + x * stride];
            tw_result r = tw_dwt1_inverse(f, vec, L, 1, work);
            if (r != TW_OK) return r;
            for (size_t x = 0; x < N; x++) c[base + x * stride] = vec[x];
        }
    return TW_OK;
}

/* Builds the band of q from the tensor: fills fs's band arrays, or returns TW_OK with a
 * reason in why when the table is not circulant. */
static tw_result build_band(tw_finesrc *fs, char *why, size_t why_len, tw_error *err)
{
    unsigned L = fs->L;
    size_t N = fs->N, N3 = N * N * N, mask = N - 1;
    double *c = calloc(N3, sizeof *c), *vec = malloc(N * sizeof *vec);
    double *work = malloc(tw_dwt_work_size(L) * sizeof *work);
    tw_result r = TW_OK;
    if (!c || !vec || !work) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    if (r == TW_OK) r = load_finest(fs->d.tensor, L, c, err);
    for (unsigned a = 0; r == TW_OK && a < 3; a++) {
        r = inverse_axis(fs->fam[a], c, L, a, vec, work);
        if (r != TW_OK) r = tw_error_set(err, r, "columns: inverse transform of the table");
    }
    free(vec), free(work);
    if (r != TW_OK) {
        free(c);
        return r;
    }
    /* q(d, e) = Q(0, d, e); the table must be circulant */
    double qmax = 0.0, dev = 0.0;
    for (size_t q = 0; q < N * N; q++) qmax = fmax(qmax, fabs(c[q]));
    for (size_t a = 0; a < N; a++)
        for (size_t dd = 0; dd < N; dd++)
            for (size_t ee = 0; ee < N; ee++)
                dev = fmax(dev, fabs(c[(a * N + ((a + dd) & mask)) * N + ((a + ee) & mask)] -
                                     c[dd * N + ee]));
    if (!(qmax > 0.0) || !(dev <= FINE_CIRCULANT_TOL * qmax)) {
        snprintf(why, why_len, "the finest-level table is not circulant (deviation %.3g of "
                 "max %.3g)", dev, qmax);
        free(c);
        return TW_OK;
    }
    double drop = FINE_DROP * qmax;
    size_t nb = 0;
    int *has_e = calloc(N, sizeof *has_e);
    size_t *e_index = malloc(N * sizeof *e_index);
    fs->bq = malloc(N * N * sizeof *fs->bq);
    fs->be = malloc(N * N * sizeof *fs->be);
    fs->bei = malloc(N * N * sizeof *fs->bei);
    fs->dval = malloc(N * sizeof *fs->dval);
    fs->dstart = calloc(N + 1, sizeof *fs->dstart);
    fs->eval = malloc(N * sizeof *fs->eval);
    if (!has_e || !e_index || !fs->bq || !fs->be || !fs->bei || !fs->dval || !fs->dstart ||
        !fs->eval) {
        free(c), free(has_e), free(e_index);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    }
    for (size_t dd = 0; dd < N; dd++)
        for (size_t ee = 0; ee < N; ee++)
            if (fabs(c[dd * N + ee]) > drop) has_e[ee] = 1;
    for (size_t ee = 0; ee < N; ee++)
        if (has_e[ee]) e_index[ee] = fs->ne, fs->eval[fs->ne++] = (int32_t)ee;
    for (size_t dd = 0; dd < N; dd++) {
        size_t start = nb;
        for (size_t ee = 0; ee < N; ee++) {
            double v = c[dd * N + ee];
            if (!(fabs(v) > drop)) continue;
            fs->bq[nb] = v, fs->be[nb] = (int32_t)ee, fs->bei[nb] = e_index[ee];
            nb++;
        }
        if (nb > start) {
            fs->dval[fs->nd] = (int32_t)dd;
            fs->dstart[fs->nd] = start;
            fs->nd++;
        }
    }
    fs->dstart[fs->nd] = nb;
    fs->nband = nb;
    free(c), free(has_e), free(e_index);
    return TW_OK;
}

/* ---- one observation's row on one face ------------------------------------------- */

/* Per-thread scratch of fine_row. */
typedef struct fine_ws {
    double *av, *ar;     /* n2 each: finest coefficients of V and ρ̃ */
    double *av2, *ar2;   /* N × 2N each: rows of av, ar repeated twice (offsets without a
                            modulus) */
    double *t2;          /* nd × N × 2N: T, rows repeated twice */
    double *h;           /* N × ne × N */
    double *g;           /* n2: G, then the row */
    uint8_t *vrow, *rrow, *hrow; /* N, N, N·ne: nonzero flags */
    double *work;        /* DWT scratch */
    const double **pa;   /* max(nband, nd): the terms of one output row */
    const double **pb;   /* ne × nd: the second rows of the H pass's products */
    double **ho;         /* ne: the H rows of one xv */
    uint8_t *tneed;      /* N: T rows some live V row reads */
    size_t *doff;        /* nd: N − d_k */
    double *sc;          /* nband: their scales */
} fine_ws;

/* Frees a workspace's buffers. */
static void ws_free(fine_ws *w)
{
    free(w->av), free(w->ar), free(w->av2), free(w->t2), free(w->h), free(w->g);
    free(w->vrow), free(w->rrow), free(w->hrow), free(w->work);
    free(w->ar2), free(w->pa), free(w->pb), free(w->sc), free(w->ho), free(w->tneed);
    free(w->doff);
}

/* Allocates a workspace for fs; returns 0 when out of memory (then freed). */
static int ws_alloc(const tw_finesrc *fs, fine_ws *w)
{
    size_t N = fs->N, n2 = fs->n2;
    memset(w, 0, sizeof *w);
    w->av = malloc(n2 * sizeof *w->av);
    w->ar = malloc(n2 * sizeof *w->ar);
    w->av2 = malloc(2 * n2 * sizeof *w->av2);
    w->t2 = malloc((fs->nd ? fs->nd : 1) * 2 * n2 * sizeof *w->t2);
    w->h = malloc((fs->ne ? fs->ne : 1) * n2 * sizeof *w->h);
    w->g = malloc(n2 * sizeof *w->g);
    w->vrow = malloc(N);
    w->rrow = malloc(N);
    w->hrow = malloc(N * (fs->ne ? fs->ne : 1));
    w->work = malloc(tw_dwt_work_size(fs->L) * sizeof *w->work);
    size_t nterm = (fs->nband > fs->nd ? fs->nband : fs->nd) + 1;
    w->ar2 = malloc(2 * n2 * sizeof *w->ar2);
    w->pa = malloc(nterm * sizeof *w->pa);
    w->pb = malloc(((fs->ne + 1) * (fs->nd + 1)) * sizeof *w->pb);
    w->ho = malloc((fs->ne + 1) * sizeof *w->ho);
    w->tneed = malloc(N);
    w->doff = malloc((fs->nd + 1) * sizeof *w->doff);
    w->sc = malloc(nterm * sizeof *w->sc);
    if (w->av && w->ar && w->av2 && w->t2 && w->h && w->g && w->vrow && w->rrow && w->hrow &&
        w->work && w->ar2 && w->pa && w->pb && w->sc && w->ho && w->tneed && w->doff)
        return 1;
    ws_free(w);
    return 0;
}

/* Returns the first entry e in [lo, hi) of c's index array with idx[e] >= key (hi if none). */
static uint64_t csr_lower(const tw_csr *c, uint64_t lo, uint64_t hi, uint64_t key)
{
    while (lo < hi) {
        uint64_t mid = lo + (hi - lo) / 2;
        if (c->idx[mid] < key) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

/* Scatters the entries of row r of c on face f into the dense face array a (zeroed first);
 * returns how many there were.  With sorted = 1 (every row sorted by index, checked by
 * list_faces) a face is one run, found by bisection; otherwise the whole row is scanned. */
static size_t face_scatter(const tw_csr *c, size_t r, unsigned f, size_t n2, int sorted,
                           double *a)
{
    memset(a, 0, n2 * sizeof *a);
    uint64_t lo = (uint64_t)f * n2, e0 = c->off[r], e1 = c->off[r + 1], got = 0;
    if (sorted) {
        uint64_t b = csr_lower(c, e0, e1, lo), end = csr_lower(c, b, e1, lo + n2);
        for (uint64_t e = b; e < end; e++) a[c->idx[e] - lo] = c->val[e];
        return (size_t)(end - b);
    }
    for (uint64_t e = e0; e < e1; e++)
        if (c->idx[e] >= lo && c->idx[e] < lo + n2) a[c->idx[e] - lo] = c->val[e], got++;
    return (size_t)got;
}

/* The row of the face functions whose coefficients are in w->av (V family) and w->ar (ρ̃
 * family), into w->g (light family); av and ar are overwritten. */
static void fine_product(const tw_finesrc *fs, fine_ws *w)
{
    size_t N = fs->N, mask = N - 1, N2 = 2 * N;
    tw_dwt2_inverse(fs->fam[0], w->av, fs->L, w->work);
    tw_dwt2_inverse(fs->fam[2], w->ar, fs->L, w->work);
    for (size_t r = 0; r < N; r++) {
        const double *a = w->av + r * N, *b = w->ar + r * N;
        int nzv = 0, nzr = 0;
        for (size_t c = 0; c < N; c++) nzv |= a[c] != 0.0, nzr |= b[c] != 0.0;
        w->vrow[r] = (uint8_t)nzv;
        w->rrow[r] = (uint8_t)nzr;
        memcpy(w->av2 + r * N2, a, N * sizeof *a);
        memcpy(w->av2 + r * N2 + N, a, N * sizeof *a);
        memcpy(w->ar2 + r * N2, b, N * sizeof *b);
        memcpy(w->ar2 + r * N2 + N, b, N * sizeof *b);
    }
    /* Each output row below is one sum over its terms (fine_kernels.c): the term lists are
     * built here, in the order the sums were always taken. */
    const double **pa = w->pa, **pb = w->pb;
    double *sc = w->sc, **ho = w->ho;
    const size_t nd = fs->nd, ne = fs->ne, *dstart = fs->dstart, *bei = fs->bei;
    const int32_t *be = fs->be, *eval = fs->eval;
    const double *bq = fs->bq;
    const uint8_t *vrow = w->vrow, *rrow = w->rrow;
    uint8_t *tneed = w->tneed, *hrow = w->hrow;
    size_t *doff = w->doff; /* N − d_k: the shift of pass H's rows, no modulus (doubled rows) */
    for (size_t k = 0; k < nd; k++) doff[k] = N - (size_t)fs->dval[k];
    /* T[k][zv][w] = Σ_e q(d_k, e) aρ[zv, w + e], stored twice along w, for the rows some live
     * V row reads */
    memset(tneed, 0, N);
    for (size_t xv = 0; xv < N; xv++)
        for (size_t ei = 0; vrow[xv] && ei < ne; ei++) tneed[(xv + (size_t)eval[ei]) & mask] = 1;
    for (size_t zv = 0; zv < N; zv++) {
        if (!rrow[zv] || !tneed[zv]) continue;
        const double *b = w->ar2 + zv * N2;
        for (size_t k = 0; k < nd; k++) {
            double *t = w->t2 + (k * N + zv) * N2;
            size_t q0 = dstart[k], nt = dstart[k + 1] - q0;
            for (size_t q = 0; q < nt; q++) pa[q] = b + be[q0 + q];
            tw_fine_sum_scaled(TW_FINE_AUTO, N, nt, bq + q0, pa, t);
            memcpy(t + N, t, N * sizeof *t);
        }
    }
    /* H[xv][e][yu] = Σ_d aV[xv, yu − d] T[d][xv + e][yu − d]: the live e of one xv share
     * the shifted rows of aV */
    const double *t2 = w->t2;
    for (size_t xv = 0; xv < N; xv++) {
        size_t no = 0;
        for (size_t ei = 0; ei < ne; ei++) {
            size_t zv = (xv + (size_t)eval[ei]) & mask;
            int live = vrow[xv] && rrow[zv];
            hrow[xv * ne + ei] = (uint8_t)live;
            if (!live) continue;
            const double **p = pb + no * nd, *tz = t2 + zv * N2;
            for (size_t k = 0; k < nd; k++) p[k] = tz + k * N * N2 + doff[k];
            ho[no++] = w->h + (xv * ne + ei) * N;
        }
        if (!no) continue;
        for (size_t k = 0; k < nd; k++) pa[k] = w->av2 + xv * N2 + doff[k];
        tw_fine_sum_products_shared(TW_FINE_AUTO, N, nd, no, pa, pb, ho);
    }
    /* G[yv][yu] = Σ_(d, e) q(d, e) H[yv − d][e][yu] */
    for (size_t yv = 0; yv < N; yv++) {
        size_t nt = 0;
        for (size_t k = 0; k < nd; k++) {
            size_t xv = (yv - (size_t)fs->dval[k]) & mask;
            const double *hx = w->h + xv * ne * N;
            const uint8_t *hr = hrow + xv * ne;
            for (size_t q = dstart[k]; q < dstart[k + 1]; q++) {
                if (!hr[bei[q]]) continue;
                sc[nt] = bq[q], pa[nt++] = hx + bei[q] * N;
            }
        }
        tw_fine_sum_scaled(TW_FINE_AUTO, N, nt, sc, pa, w->g + yv * N);
    }
    tw_dwt2_forward(fs->fam[1], w->g, fs->L, w->work);
}

/* Computes the row of observation x on face f into w->g (n2 light coefficients of the face);
 * returns 0 when V or ρ̃ has no entry there (the row is zero). */
static int fine_row(const tw_finesrc *fs, size_t x, unsigned f, fine_ws *w)
{
    const tw_system_desc *d = &fs->d;
    size_t vtx = d->obs->vertex[x], n2 = fs->n2;
    if (!face_scatter(d->v, vtx, f, n2, fs->sorted, w->av) ||
        !face_scatter(d->rho[d->obs->view[x]], vtx, f, n2, fs->sorted, w->ar))
        return 0;
    fine_product(fs, w);
    return 1;
}

/* Checks the table against the file's own entries: for V and ρ̃ each one of a few basis
 * functions (φ0, the finest ad, da, dd, one of each middle level), the whole row against
 * tw_tensor_get(i, j, k) for every light index j.  Writes the largest difference relative
 * to the largest |C| met into *dev. */
static tw_result self_check(tw_finesrc *fs, double *dev, tw_error *err)
{
    size_t N = fs->N, n2 = fs->n2, pick[8], np = 0;
    pick[np++] = 0;
    for (unsigned l = fs->L; l-- > 0;) {
        size_t s = (size_t)1 << l, t = s / 2;
        pick[np++] = t * N + s + t;           /* ad */
        if (l + 1 == fs->L || l == 0) {
            pick[np++] = (s + t) * N + t;     /* da */
            pick[np++] = (s + t) * N + s + t; /* dd */
        }
        if (np > 5) break;
    }
    fine_ws w;
    if (!ws_alloc(fs, &w)) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    double worst = 0.0, big = 0.0;
    tw_result r = TW_OK;
    for (size_t a = 0; r == TW_OK && a < np; a++)
        for (size_t c = 0; r == TW_OK && c < np; c++) {
            memset(w.av, 0, n2 * sizeof *w.av);
            memset(w.ar, 0, n2 * sizeof *w.ar);
            w.av[pick[a]] = 1.0;
            w.ar[pick[c]] = 1.0;
            fine_product(fs, &w);
            for (size_t j = 0; r == TW_OK && j < n2; j++) {
                double want = 0.0;
                r = tw_tensor_get(fs->d.tensor, (uint32_t)pick[a], (uint32_t)j, (uint32_t)pick[c],
                                  &want, err);
                worst = fmax(worst, fabs(want - w.g[j]));
                big = fmax(big, fabs(want));
            }
        }
    ws_free(&w);
    *dev = big > 0.0 ? worst / big : worst;
    return r;
}

/* ---- creation --------------------------------------------------------------------- */

/* Sets meet[f] = 1 for every face f on which row r of c has an entry (meet: faces bytes);
 * returns 1 when the row is sorted by index (strictly increasing), else 0. */
static int row_faces(const tw_csr *c, size_t r, size_t n2, unsigned faces, uint8_t *meet)
{
    memset(meet, 0, faces);
    int sorted = 1;
    for (uint64_t e = c->off[r]; e < c->off[r + 1]; e++) {
        if (c->idx[e] / n2 < faces) meet[c->idx[e] / n2] = 1;
        if (e > c->off[r] && c->idx[e] <= c->idx[e - 1]) sorted = 0;
    }
    return sorted;
}

/* Lists per face the observations whose V and ρ̃ rows both meet it, and records whether
 * every one of those rows is sorted by index (fs->sorted). */
static tw_result list_faces(tw_finesrc *fs, tw_error *err)
{
    const tw_system_desc *d = &fs->d;
    size_t count = d->obs->count;
    unsigned F = fs->faces;
    fs->fstart = calloc((size_t)F + 1, sizeof *fs->fstart);
    uint8_t *meet = malloc(count * F + 1);
    if (!fs->fstart || !meet) {
        free(meet);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    }
    uint8_t mv[64], mr[64];
    int sorted = 1;
    for (size_t x = 0; x < count; x++) {
        size_t vtx = d->obs->vertex[x];
        sorted &= row_faces(d->v, vtx, fs->n2, F, mv);
        sorted &= row_faces(d->rho[d->obs->view[x]], vtx, fs->n2, F, mr);
        for (unsigned f = 0; f < F; f++) {
            meet[x * F + f] = (uint8_t)(mv[f] && mr[f]);
            fs->fstart[f + 1] += meet[x * F + f];
        }
    }
    for (unsigned f = 0; f < F; f++) fs->fstart[f + 1] += fs->fstart[f];
    fs->fobs = malloc((fs->fstart[F] + 1) * sizeof *fs->fobs);
    size_t *fill = calloc(F, sizeof *fill);
    if (!fs->fobs || !fill) {
        free(meet), free(fill);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    }
    for (size_t x = 0; x < count; x++)
        for (unsigned f = 0; f < F; f++)
            if (meet[x * F + f]) fs->fobs[fs->fstart[f] + fill[f]++] = (uint32_t)x;
    fs->sorted = sorted;
    free(meet), free(fill);
    return TW_OK;
}

tw_result tw_finesrc_create(const tw_system_desc *d, tw_finesrc **out, char *why,
                            size_t why_len, tw_error *err)
{
    *out = NULL;
    if (why_len) why[0] = 0;
    struct tw_tensor *t = d->tensor;
    if (!t) {
        snprintf(why, why_len, "no tensor");
        return TW_OK;
    }
    uint32_t shard = 0, shards = 1;
    tw_tensor_shard(t, &shard, &shards);
    tw_tensor_subset_info si = {.size = sizeof si};
    unsigned L = tw_tensor_levels(t);
    const char *no = NULL;
    if (tw_tensor_get_form(t) != TW_TENSOR_SEPARABLE) no = "the tensor is materialized";
    else if (tw_tensor_get_precision(t) != TW_PRECISION_F64) no = "the tensor is float32";
    else if (tw_tensor_eps(t) != 0.0) no = "the tensor is pruned (eps > 0)";
    else if (d->eps != 0.0) no = "an eps is set";
    else if (shards > 1) no = "the tensor is a shard";
    else if (tw_tensor_subset(t, &si) == TW_OK) no = "the tensor is a subset";
    else if (L < 1 || L > TW_FINE_MAX_LEVEL) no = "L is above the finest-level path's limit";
    else if (d->dom.level != L) no = "the tensor's L differs from the domain's";
    if (no) {
        snprintf(why, why_len, "%s", no);
        return TW_OK;
    }
    tw_finesrc *fs = calloc(1, sizeof *fs);
    if (!fs) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    fs->d = *d;
    fs->L = L;
    fs->N = (size_t)1 << L;
    fs->n2 = fs->N * fs->N;
    fs->faces = tw_domain_faces(&d->dom);
    for (unsigned s = 0; s < 3; s++) fs->fam[s] = tw_tensor_family(t, s);
    tw_result r = build_band(fs, why, why_len, err);
    double dev = 0.0;
    if (r == TW_OK && !why[0]) r = self_check(fs, &dev, err);
    if (r == TW_OK && !why[0] && !(dev <= FINE_CHECK_TOL))
        snprintf(why, why_len, "the finest-level table disagrees with the tensor's entries "
                 "(%.3g relative)", dev);
    if (r == TW_OK && why[0]) {
        tw_finesrc_destroy(fs);
        return TW_OK;
    }
    if (r == TW_OK && fs->faces > 64)
        r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "columns: %u faces", fs->faces);
    if (r == TW_OK) r = list_faces(fs, err);
    if (r == TW_OK) {
        fs->cache = calloc(fs->faces, sizeof *fs->cache);
        if (!fs->cache) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    }
    if (r != TW_OK) {
        tw_finesrc_destroy(fs);
        return r;
    }
    *out = fs;
    return TW_OK;
}

size_t tw_finesrc_band(const tw_finesrc *fs)
{
    return fs->nband;
}

void tw_finesrc_destroy(tw_finesrc *fs)
{
    if (!fs) return;
    for (unsigned f = 0; fs->cache && f < fs->faces; f++) free(fs->cache[f]);
    free(fs->cache);
    free(fs->dval), free(fs->dstart), free(fs->be), free(fs->bei), free(fs->bq);
    free(fs->eval), free(fs->fstart), free(fs->fobs);
    free(fs);
}

/* ---- serving columns -------------------------------------------------------------- */

/* Computes the rows of face f for its observations.  With dst non-NULL (n2 × nobs), every
 * light coefficient is stored at dst[b·nobs + k] (k: the observation's place in the face's
 * list); otherwise, for p < n, the light coefficient of face index b[p] goes to
 * cols[pos[p]·count + x]. */
static tw_result face_rows(const tw_finesrc *fs, unsigned f, double *dst, const size_t *pos,
                           const uint32_t *b, size_t n, double *cols, tw_error *err)
{
    size_t k0 = fs->fstart[f], nobs = fs->fstart[f + 1] - k0, count = fs->d.obs->count;
    int failed = 0;
#pragma omp parallel num_threads(fs->d.threads ? fs->d.threads : 1)
    {
        fine_ws w;
        int ok = ws_alloc(fs, &w);
        if (!ok) {
#pragma omp atomic write
            failed = 1;
        }
#pragma omp for schedule(dynamic, 16)
        for (size_t k = 0; k < nobs; k++) {
            if (!ok) continue;
            size_t x = fs->fobs[k0 + k];
            int live = fine_row(fs, x, f, &w);
            if (dst)
                for (size_t q = 0; q < fs->n2; q++) dst[q * nobs + k] = live ? w.g[q] : 0.0;
            else
                for (size_t p = 0; p < n; p++) cols[pos[p] * count + x] = live ? w.g[b[p]] : 0.0;
        }
        if (ok) ws_free(&w);
    }
    if (failed) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    return TW_OK;
}

/* Computes and keeps the rows of every face that fits in the cap, in face order. */
static tw_result fill_cache(tw_finesrc *fs, tw_error *err)
{
    fs->tried = 1;
    for (unsigned f = 0; f < fs->faces; f++) {
        size_t nobs = fs->fstart[f + 1] - fs->fstart[f], bytes = nobs * fs->n2 * sizeof(double);
        if (!nobs || fs->cached_bytes + bytes > fs->d.cap_bytes) continue;
        double *c = malloc(bytes);
        if (!c) continue;
        tw_result r = face_rows(fs, f, c, NULL, NULL, 0, NULL, err);
        if (r != TW_OK) {
            free(c);
            return r;
        }
        fs->cache[f] = c;
        fs->cached_bytes += bytes;
    }
    return TW_OK;
}

tw_result tw_finesrc_columns(tw_finesrc *fs, const uint32_t *j, size_t n, double *cols,
                             tw_error *err)
{
    size_t count = fs->d.obs->count, n2 = fs->n2;
    if (!fs->tried) {
        tw_result r = fill_cache(fs, err);
        if (r != TW_OK) return r;
    }
    for (size_t p = 0; p < n; p++) memset(cols + p * count, 0, count * sizeof *cols);
    size_t *pos = malloc((n ? n : 1) * sizeof *pos);
    uint32_t *bb = malloc((n ? n : 1) * sizeof *bb);
    if (!pos || !bb) {
        free(pos), free(bb);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "columns: out of memory");
    }
    tw_result r = TW_OK;
    for (unsigned f = 0; r == TW_OK && f < fs->faces; f++) {
        size_t k0 = fs->fstart[f], nobs = fs->fstart[f + 1] - k0, m = 0;
        for (size_t p = 0; p < n; p++) {
            if (j[p] / n2 != f) continue;
            if (fs->cache[f]) {
                const double *src = fs->cache[f] + (size_t)(j[p] % n2) * nobs;
                double *dst = cols + p * count;
                for (size_t k = 0; k < nobs; k++) dst[fs->fobs[k0 + k]] = src[k];
            } else {
                pos[m] = p, bb[m++] = (uint32_t)(j[p] % n2);
            }
        }
        if (m && nobs) r = face_rows(fs, f, NULL, pos, bb, m, cols, err);
    }
    free(pos), free(bb);
    return r;
}
