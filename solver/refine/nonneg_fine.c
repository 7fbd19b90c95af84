/* nonneg_fine.c — the non-negative solve of a smooth (non-Haar) light family: L ≥ 0 where
 * the light is read, not only at its own level.
 *
 * A level-L coefficient list of a smooth family is read at finer levels as the function it
 * holds (solver/render/light_synth.c): -o, the domain image at L' > L and the held-out render use
 * that reading, and the function has negative lobes between the level-L texel values even
 * when those are ≥ 0.  So the constraint is the union of two readings per face and channel:
 *     W x ≥ 0   (the level-L texel values, tw_dwt2_reconstruct: WᵀW = N²·I), and
 *     S x ≥ 0   (the averages over the level-Lf texels, tw_synth_face),
 * with Lf = L + TW_NONNEG_FINE_LEVELS (the CLI's export level).  A texel average at any
 * level coarser than Lf is a mean of level-Lf averages, so it is ≥ 0 as well; the lat-long
 * export's pixels are non-negative weighted means of the level-Lf texels.
 *
 * ADMM on the split [W; κS] x = z ≥ 0: the x-step solves (H + ρ(N²I + κ²G)) x = g +
 * ρ(Wᵀ(z₁ − u₁) + κSᵀ(z₂ − u₂)) with one Cholesky factor; G = SᵀS restricted to idx is
 * block diagonal over the faces and equals Dᵀ(B ⊗ B)ᵀ(B ⊗ B)D = Dᵀ(BᵀB ⊗ BᵀB)D per face
 * (D the orthonormal inverse 2D transform, B the per-axis reading weights): one N × N
 * product pair per kept coefficient.  κ² = nN²/tr G balances the two readings, ρ balances
 * H against them.  Each iteration costs one synthesis and one adjoint per face at Lf —
 * linear in the level-Lf texels (times the offsets per axis, about the filter length).  Plain
 * ADMM converges sublinearly here (H is ill-conditioned; measured: relative infeasibility
 * 4e-5 after 5000 iterations), so the iterations carry Nesterov momentum on (z, u) with a
 * restart whenever the combined residual stops falling (Goldstein, O'Donoghue, Setzer and
 * Baraniuk 2014; 1.6e-5 after 4000).  The stop rule is that of the level-L solve (solve.c,
 * 1e-9 relative or 5000 iterations), and so is the final φ0 shift: a face's φ0 reads as the
 * constant 1 at every level, so raising it by the most negative value of either
 * reading makes both feasible to rounding. */
#include <cblas.h>
#include <lapacke.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/render/light_synth_internal.h"
#include "solver/refine/methods_internal.h"
#include "triwave/dwt.h"

/* Workspace of the two readings. */
typedef struct readings {
    const tw_family *fam;
    tw_synth *syn;        /* L → Lf (owned) */
    unsigned faces, L;
    size_t n2, nf2;       /* N², Nf² */
    double *a, *b, *work; /* n2, n2 scratch; transform and synthesis scratch (owned) */
} readings;

/* t1[(c·faces + f)·n2 + p] = W x, t2[(c·faces + f)·nf2 + p] = κ S x. */
static void read_both(readings *R, const uint32_t *idx, size_t n, const double *x, double kappa,
                      double *t1, double *t2)
{
    for (int c = 0; c < 3; c++)
        for (unsigned f = 0; f < R->faces; f++) {
            double *o1 = t1 + ((size_t)c * R->faces + f) * R->n2,
                   *o2 = t2 + ((size_t)c * R->faces + f) * R->nf2;
            memset(R->a, 0, R->n2 * sizeof *R->a);
            int any = 0;
            for (size_t e = 0; e < n; e++)
                if (idx[e] / R->n2 == f) R->a[idx[e] % R->n2] = x[3 * e + c], any = 1;
            if (!any) {
                memset(o1, 0, R->n2 * sizeof *o1), memset(o2, 0, R->nf2 * sizeof *o2);
                continue;
            }
            memcpy(R->b, R->a, R->n2 * sizeof *R->b);
            tw_dwt2_reconstruct(R->fam, R->a, R->L, R->work);
            memcpy(o1, R->a, R->n2 * sizeof *o1);
            tw_synth_face(R->syn, R->b, o2, R->work);
            for (size_t p = 0; p < R->nf2; p++) o2[p] *= kappa;
        }
}

/* y[3·a + c] = (Wᵀ v1 + κ Sᵀ v2)_idx[a], v1 and v2 laid out as read_both's outputs. */
static void adjoint_both(readings *R, const uint32_t *idx, size_t n, const double *v1,
                         const double *v2, double kappa, double *y)
{
    for (int c = 0; c < 3; c++)
        for (unsigned f = 0; f < R->faces; f++) {
            int any = 0;
            for (size_t e = 0; e < n; e++) any |= idx[e] / R->n2 == f;
            if (!any) continue;
            memcpy(R->a, v1 + ((size_t)c * R->faces + f) * R->n2, R->n2 * sizeof *R->a);
            tw_dwt2_project(R->fam, R->a, R->L, R->work);
            tw_synth_face_adjoint(R->syn, v2 + ((size_t)c * R->faces + f) * R->nf2, R->b,
                                  R->work);
            for (size_t e = 0; e < n; e++)
                if (idx[e] / R->n2 == f) {
                    size_t p = idx[e] % R->n2;
                    y[3 * e + c] = (double)R->n2 * R->a[p] + kappa * R->b[p];
                }
        }
}

/* G[a·n + b] = ⟨S e_a, S e_b⟩ over idx (0 across faces), from the per-axis Gram gb. */
static void gram_fine(readings *R, const double *gb, const uint32_t *idx, size_t n, double *G)
{
    size_t N = (size_t)1 << R->L;
    double *y = R->work + tw_synth_work_size(R->syn); /* N² more doubles, see the caller */
    memset(G, 0, n * n * sizeof *G);
    for (size_t a = 0; a < n; a++) {
        size_t f = idx[a] / R->n2;
        memset(R->a, 0, R->n2 * sizeof *R->a);
        R->a[idx[a] % R->n2] = 1.0;
        tw_dwt2_inverse(R->fam, R->a, R->L, R->work);
        cblas_dgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, (int)N, (int)N, (int)N, 1.0, gb,
                    (int)N, R->a, (int)N, 0.0, y, (int)N);
        cblas_dgemm(CblasRowMajor, CblasNoTrans, CblasNoTrans, (int)N, (int)N, (int)N, 1.0, y,
                    (int)N, gb, (int)N, 0.0, R->b, (int)N);
        tw_dwt2_forward(R->fam, R->b, R->L, R->work);
        for (size_t b = 0; b < n; b++)
            if (idx[b] / R->n2 == f) G[a * n + b] = R->b[idx[b] % R->n2];
    }
    for (size_t a = 0; a < n; a++) /* symmetric to rounding; make it exact */
        for (size_t b = a + 1; b < n; b++) G[a * n + b] = G[b * n + a] = 0.5 * (G[a * n + b] + G[b * n + a]);
}

#define RESTART_ETA 0.999 /* the restart's tolerance on the combined residual */

/* A = Cholesky factor (upper, column-major) of H + ρ(N²I + κ²G). */
static tw_result factor(double *A, const double *H, const double *G, size_t n, double rho,
                        double kappa2, double N2, tw_error *err)
{
    for (size_t e = 0; e < n * n; e++) A[e] = H[e] + rho * kappa2 * G[e];
    for (size_t a = 0; a < n; a++) A[a * n + a] += rho * N2;
    if (LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'U', (lapack_int)n, A, (lapack_int)n) != 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "refine: the non-negative solve's "
                            "matrix is not positive definite");
    return TW_OK;
}

tw_result tw_refine_nonneg_fine(const tw_domain *dom, const tw_family *fam, const uint32_t *idx,
                                size_t n, const double *H, const double *g, double *x,
                                unsigned Lf, unsigned *iters, tw_error *err)
{
    if (iters) *iters = 0;
    if (n == 0) return TW_OK;
    readings R = {.fam = fam, .faces = tw_domain_faces(dom), .L = dom->level};
    tw_result res = tw_synth_create(fam, R.L, Lf, &R.syn, err);
    if (res != TW_OK) return res;
    size_t N = (size_t)1 << R.L;
    R.n2 = N * N, R.nf2 = ((size_t)1 << Lf) * ((size_t)1 << Lf);
    size_t T1 = 3 * (size_t)R.faces * R.n2, T2 = 3 * (size_t)R.faces * R.nf2;
    size_t nw = tw_synth_work_size(R.syn) + R.n2 + tw_dwt_work_size(R.L) + 1;
    R.a = malloc(R.n2 * sizeof *R.a), R.b = malloc(R.n2 * sizeof *R.b);
    R.work = malloc(nw * sizeof *R.work);
    double *gb = malloc(R.n2 * sizeof *gb), *A = malloc(n * n * sizeof *A),
           *G = malloc(n * n * sizeof *G),
           *z = malloc((T1 + T2) * sizeof *z), *u = calloc(T1 + T2, sizeof *u),
           *t = malloc((T1 + T2) * sizeof *t), *w = malloc((T1 + T2) * sizeof *w),
           *rhs = malloc(3 * n * sizeof *rhs), *B = malloc(3 * n * sizeof *B),
           *zh = malloc((T1 + T2) * sizeof *zh), *uh = calloc(T1 + T2, sizeof *uh),
           *zp = malloc((T1 + T2) * sizeof *zp), *up = calloc(T1 + T2, sizeof *up);
    if (!R.a || !R.b || !R.work || !gb || !A || !G || !z || !u || !t || !w || !rhs || !B || !zh || !uh || !zp || !up) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory for the "
                           "non-negative solve at level %u", Lf);
        goto done;
    }
    tw_synth_gram(R.syn, gb);
    gram_fine(&R, gb, idx, n, G);
    double N2 = (double)R.n2, trH = 0, trG = 0;
    for (size_t a = 0; a < n; a++) trH += H[a * n + a], trG += G[a * n + a];
    double kappa2 = trG > 0 ? (double)n * N2 / trG : 1.0, kappa = sqrt(kappa2);
    double rho = trH / (2.0 * (double)n * N2);
    res = factor(A, H, G, n, rho, kappa2, N2, err);
    if (res != TW_OK) goto done;
    read_both(&R, idx, n, x, kappa, t, t + T1);
    for (size_t e = 0; e < T1 + T2; e++) z[e] = t[e] > 0 ? t[e] : 0;
    memcpy(zh, z, (T1 + T2) * sizeof *z), memcpy(zp, z, (T1 + T2) * sizeof *z);
    double acc = 1, c_prev = INFINITY;
    unsigned it = 0;
    const unsigned max_it = 5000;
    for (; it < max_it; it++) {
        for (size_t e = 0; e < T1 + T2; e++) w[e] = zh[e] - uh[e];
        adjoint_both(&R, idx, n, w, w + T1, kappa, rhs);
        for (size_t a = 0; a < n; a++)
            for (int c = 0; c < 3; c++) B[c * n + a] = g[3 * a + c] + rho * rhs[3 * a + c];
        LAPACKE_dpotrs(LAPACK_COL_MAJOR, 'U', (lapack_int)n, 3, A, (lapack_int)n, B, (lapack_int)n);
        for (size_t a = 0; a < n; a++)
            for (int c = 0; c < 3; c++) x[3 * a + c] = B[c * n + a];
        read_both(&R, idx, n, x, kappa, t, t + T1);
        double pr = 0, dr = 0, tn = 0, zn = 0, comb = 0;
        for (size_t e = 0; e < T1 + T2; e++) {
            double v = t[e] + uh[e];
            z[e] = v > 0 ? v : 0;
            u[e] = uh[e] + t[e] - z[e];
            pr += (t[e] - z[e]) * (t[e] - z[e]);
            dr += (z[e] - zp[e]) * (z[e] - zp[e]);
            comb += (u[e] - uh[e]) * (u[e] - uh[e]) + (z[e] - zh[e]) * (z[e] - zh[e]);
            tn += t[e] * t[e];
            zn += z[e] * z[e];
        }
        double scale = fmax(sqrt(fmax(tn, zn)), 1e-300);
        if (sqrt(pr) <= 1e-9 * scale && sqrt(dr) <= 1e-9 * fmax(sqrt(zn), 1e-300) && it > 2) break;
        /* Nesterov momentum on (z, u) with a restart when the combined residual stops falling
         * (Goldstein, O'Donoghue, Setzer & Baraniuk 2014, fast ADMM with restart) */
        if (comb < RESTART_ETA * c_prev) {
            double an = (1 + sqrt(1 + 4 * acc * acc)) / 2, m = (acc - 1) / an;
            for (size_t e = 0; e < T1 + T2; e++)
                zh[e] = z[e] + m * (z[e] - zp[e]), uh[e] = u[e] + m * (u[e] - up[e]);
            acc = an, c_prev = comb;
        } else {
            memcpy(zh, zp, (T1 + T2) * sizeof *z), memcpy(uh, up, (T1 + T2) * sizeof *u);
            acc = 1, c_prev /= RESTART_ETA;
        }
        memcpy(zp, z, (T1 + T2) * sizeof *z), memcpy(up, u, (T1 + T2) * sizeof *u);
    }
    if (iters) *iters = it;
    /* feasibility to rounding: raise each face's φ0 (the constant 1 in both readings) by the
     * most negative value of either reading */
    read_both(&R, idx, n, x, 1.0, t, t + T1);
    for (size_t a = 0; a < n; a++) {
        if (idx[a] % R.n2) continue;
        size_t f = idx[a] / R.n2;
        for (int c = 0; c < 3; c++) {
            const double *r1 = t + ((size_t)c * R.faces + f) * R.n2,
                         *r2 = t + T1 + ((size_t)c * R.faces + f) * R.nf2;
            double lo = 0, hi = 0;
            for (size_t q = 0; q < R.n2; q++) lo = fmin(lo, r1[q]), hi = fmax(hi, fabs(r1[q]));
            for (size_t q = 0; q < R.nf2; q++) lo = fmin(lo, r2[q]), hi = fmax(hi, fabs(r2[q]));
            /* a margin of 1e-13 of the face's largest value covers the synthesis rounding */
            if (lo < 0) x[3 * a + c] += -lo + 1e-13 * hi;
        }
    }
done:
    free(R.a), free(R.b), free(R.work), free(gb), free(A), free(G), free(z), free(u), free(t), free(w);
    free(rhs), free(B), free(zh), free(uh), free(zp), free(up);
    tw_synth_destroy(R.syn);
    return res;
}
