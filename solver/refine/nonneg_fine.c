/* nonneg_fine.c — the light's readings as a tw_nnqp_reader, and the non-negative solve of
 * refine (tw_refine_nonneg dispatches here for every family).
 *
 * Readings of one channel, per face (rows in this order):
 *     W x   the level-L texel values (tw_dwt2_reconstruct), faces·N² rows;
 *     S x   for a family longer than Haar, the averages over the level-Lf texels as
 *           tw_synth_face reads them (the phase-correct synthesis -o exports), faces·Nf² rows.
 * A smooth family's function has negative lobes between its level-L texel values, so both
 * are kept ≥ 0; a texel average at any level coarser than Lf is a mean of level-Lf averages,
 * so it is ≥ 0 as well, and so are the lat-long export's pixels (non-negative weighted means).
 * Haar's finer readings repeat its texel values: W alone (Lf = L).
 *
 * The rows of the solver (Rᵀe_j) are formed directly: W's row at texel p is N·D⁻ᵀe_p
 * (tw_dwt2_forward of a delta, D the orthonormal 2D transform); S reads per axis through the
 * Nf × N weight matrix B after the inverse transform, S c = B (D c) Bᵀ, so its row at
 * (tv, tu) is Dᵀ(B[tv,·]ᵀ B[tu,·]).  B is shift-invariant, B[t + r·s][x + s] = B[t][x]
 * (r = Nf/N), so one column of it holds all of it: tw_synth_face of the coefficients of a
 * delta at sample 0 returns b bᵀ with b = B[·][0], read off up to a sign that cancels in the
 * products.  A reading's group is the level-L texel it lies in: the solver takes at most one
 * violated reading per level-L texel a round.
 *
 * The solve (nnqp.c) is exact to TW_NNQP_TOL of the largest reading; a face's φ0 reads as
 * the constant 1 in both readings, so raising it by the most negative value left (at most
 * that tolerance) makes both readings ≥ 0 to rounding. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/refine/methods_internal.h"
#include "solver/refine/nnqp_internal.h"
#include "solver/render/light_synth_internal.h"
#include "triwave/dwt.h"

/* The reading operator's state. */
typedef struct readings {
    const tw_family *fam;
    tw_synth *syn;           /* L → Lf (owned), NULL when Lf = L */
    unsigned faces, L;
    size_t N, n2, Nf, nf2, r;/* 2^L, 4^L, 2^Lf, 4^Lf, Nf/N */
    const uint32_t *idx;     /* n domain-wide indices (borrowed) */
    size_t n;
    size_t *first, *pos;     /* faces + 1 offsets into pos: the coefficient slots of each face */
    double *bcol;            /* Nf: B[·][0] */
    double *a, *b, *work;    /* n2, n2 scratch; transform and synthesis scratch */
} readings;

/* Fills out with R x for one channel (layout in the file header). */
static void rd_apply(void *ctx, const double *x, double *out)
{
    readings *R = ctx;
    for (unsigned f = 0; f < R->faces; f++) {
        double *o1 = out + f * R->n2, *o2 = out + R->faces * R->n2 + f * R->nf2;
        memset(R->a, 0, R->n2 * sizeof *R->a);
        for (size_t q = R->first[f]; q < R->first[f + 1]; q++)
            R->a[R->idx[R->pos[q]] % R->n2] = x[R->pos[q]];
        if (R->syn) memcpy(R->b, R->a, R->n2 * sizeof *R->b);
        tw_dwt2_reconstruct(R->fam, R->a, R->L, R->work);
        memcpy(o1, R->a, R->n2 * sizeof *o1);
        if (R->syn) tw_synth_face(R->syn, R->b, o2, R->work);
    }
}

/* a[0..n) = Rᵀe_j. */
static void rd_row(void *ctx, size_t j, double *a)
{
    readings *R = ctx;
    size_t f, T1 = R->faces * R->n2;
    memset(R->a, 0, R->n2 * sizeof *R->a);
    if (j < T1) {
        f = j / R->n2;
        R->a[j % R->n2] = (double)R->N;
    } else {
        size_t p = (j - T1) % R->nf2, tv = p / R->Nf, tu = p % R->Nf;
        f = (j - T1) / R->nf2;
        for (size_t xv = 0; xv < R->N; xv++) {
            double bv = R->bcol[(tv + R->Nf - R->r * xv) % R->Nf];
            if (bv != 0)
                for (size_t xu = 0; xu < R->N; xu++)
                    R->a[xv * R->N + xu] = bv * R->bcol[(tu + R->Nf - R->r * xu) % R->Nf];
        }
    }
    tw_dwt2_forward(R->fam, R->a, R->L, R->work);
    memset(a, 0, R->n * sizeof *a);
    for (size_t q = R->first[f]; q < R->first[f + 1]; q++)
        a[R->pos[q]] = R->a[R->idx[R->pos[q]] % R->n2];
}

/* The level-L texel a reading lies in. */
static size_t rd_group(void *ctx, size_t j)
{
    readings *R = ctx;
    size_t T1 = R->faces * R->n2;
    if (j < T1) return j;
    size_t f = (j - T1) / R->nf2, p = (j - T1) % R->nf2;
    return f * R->n2 + (p / R->Nf / R->r) * R->N + (p % R->Nf) / R->r;
}

/* B[·][0] from the synthesis of a delta (file header). */
static void fill_bcol(readings *R, double *out)
{
    memset(R->a, 0, R->n2 * sizeof *R->a);
    R->a[0] = 1;
    tw_dwt2_forward(R->fam, R->a, R->L, R->work);
    tw_synth_face(R->syn, R->a, out, R->work);
    size_t t0 = 0;
    for (size_t t = 1; t < R->Nf; t++)
        if (out[t * R->Nf + t] > out[t0 * R->Nf + t0]) t0 = t;
    double s = sqrt(out[t0 * R->Nf + t0]);
    for (size_t t = 0; t < R->Nf; t++) R->bcol[t] = s > 0 ? out[t0 * R->Nf + t] / s : 0;
}

tw_result tw_refine_nonneg_fine(const tw_domain *dom, const tw_family *fam, const uint32_t *idx,
                                size_t n, const double *H, const double *g, double *x,
                                unsigned Lf, unsigned *iters, tw_error *err)
{
    if (iters) *iters = 0;
    if (n == 0) return TW_OK;
    readings R = {.fam = fam, .faces = tw_domain_faces(dom), .L = dom->level, .idx = idx, .n = n};
    R.N = (size_t)1 << R.L, R.n2 = R.N * R.N;
    R.Nf = (size_t)1 << (Lf > R.L ? Lf : R.L), R.nf2 = R.Nf * R.Nf, R.r = R.Nf / R.N;
    tw_result res = TW_OK;
    if (Lf > R.L) {
        res = tw_synth_create(fam, R.L, Lf, &R.syn, err);
        if (res != TW_OK) return res;
    }
    size_t T1 = R.faces * R.n2, T2 = R.syn ? R.faces * R.nf2 : 0;
    size_t nw = (R.syn ? tw_synth_work_size(R.syn) : 0) + tw_dwt_work_size(R.L) + 1;
    R.a = malloc(R.n2 * sizeof *R.a), R.b = malloc(R.n2 * sizeof *R.b);
    R.work = malloc(nw * sizeof *R.work);
    R.first = calloc(R.faces + 1, sizeof *R.first), R.pos = malloc(n * sizeof *R.pos);
    R.bcol = malloc(R.Nf * sizeof *R.bcol);
    double *t = malloc((T1 + T2) * sizeof *t), *xc = malloc(n * sizeof *xc);
    if (!R.a || !R.b || !R.work || !R.first || !R.pos || !R.bcol || !t || !xc) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory for the "
                           "non-negative solve at level %u", Lf);
        goto done;
    }
    for (size_t e = 0; e < n; e++) {
        if (idx[e] / R.n2 >= R.faces) {
            res = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "refine: coefficient index %u "
                               "outside the %u faces", idx[e], R.faces);
            goto done;
        }
        R.first[idx[e] / R.n2 + 1]++;
    }
    for (unsigned f = 0; f < R.faces; f++) R.first[f + 1] += R.first[f];
    for (unsigned f = 0; f < R.faces; f++) /* stable: each face's slots in index order */
        for (size_t e = 0, q = R.first[f]; e < n; e++)
            if (idx[e] / R.n2 == f) R.pos[q++] = e;
    if (R.syn) fill_bcol(&R, t);
    tw_nnqp_reader rd = {.rows = T1 + T2, .groups = T1, .ctx = &R, .apply = rd_apply,
                         .row = rd_row, .group = rd_group};
    tw_nnqp_stats st = {0};
    res = tw_nnqp_solve(n, H, g, &rd, x, &st, err);
    if (iters) *iters = st.rounds;
    if (res != TW_OK) goto done;
    /* feasibility to rounding: raise each face's φ0 by the most negative reading left */
    for (int c = 0; c < 3; c++) {
        for (size_t a = 0; a < n; a++) xc[a] = x[3 * a + c];
        rd_apply(&R, xc, t);
        for (size_t a = 0; a < n; a++) {
            if (idx[a] % R.n2) continue;
            size_t f = idx[a] / R.n2;
            double lo = 0, hi = 0;
            const double *r1 = t + f * R.n2, *r2 = t + T1 + f * R.nf2;
            for (size_t q = 0; q < R.n2; q++) lo = fmin(lo, r1[q]), hi = fmax(hi, fabs(r1[q]));
            for (size_t q = 0; T2 && q < R.nf2; q++) lo = fmin(lo, r2[q]), hi = fmax(hi, fabs(r2[q]));
            /* a margin of 1e-13 of the face's largest value covers the synthesis rounding */
            if (lo < 0) x[3 * a + c] += -lo + 1e-13 * hi;
        }
    }
done:
    free(R.a), free(R.b), free(R.work), free(R.first), free(R.pos), free(R.bcol), free(t), free(xc);
    tw_synth_destroy(R.syn);
    return res;
}
