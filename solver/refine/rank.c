/* rank.c — the incremental rank-revealing test and the least-squares solve of the kept
 * system, on the Gram matrix of unit-norm columns.
 *
 * Why the Gram form.  Each step offers a batch K of candidate columns against the n kept
 * ones.  With q = M D (kept columns at unit norm) and RᵀR = qᵀq, the residuals of K after
 * projection onto span(q) have the Gram matrix
 *     S = KᵀK − ZᵀZ,   Z = R⁻ᵀ qᵀK,
 * whose diagonal holds the squared relative residuals ‖P⊥k‖²/‖k‖² and whose pivoted Cholesky
 * factor U (PᵀSP = UᵀU, LAPACKE dpstrf, largest residual first) is the R of a QR with
 * column pivoting of the residuals.  The pivots that stay above τ² are the candidates kept,
 * and the factor of the grown system is [R Z_p; 0 U_p] — no re-factorization.  All of it is
 * BLAS3 (dgemm, dsyrk, dtrsm): 2mnk + mk² flops per batch against 8mnk for block classical
 * Gram–Schmidt with reorthogonalization, and no m × n orthonormal basis beyond the kept
 * columns themselves.  The price is precision: S is formed by cancellation, so relative
 * residuals below ~1e-7 are not resolved; TW_RANK_TOL_MIN = 1e-6 is the floor of τ, and the
 * final solve adds a corrected semi-normal step (one pass over q) that brings the solution
 * to the accuracy of a QR solve for condition numbers up to ~1/√ε.
 *
 * A candidate offered again (the one-pass τ re-offers what a larger τ rejected) need not be
 * projected from scratch: R is upper triangular and only grows, so Z's first n0 rows over
 * the columns kept when it was last offered are unchanged, and tw_rank_offer_prior takes
 * them as stored and computes only W₂ = R₂₂⁻ᵀ(q₂ᵀk − R₁₂ᵀZ₁) over the columns kept since
 * ((n − n0)·m flops instead of n·m).
 *
 * Determinism: BLAS calls with fixed shapes in a fixed order; dpstrf breaks ties by the
 * first index.  OpenBLAS's own threading (OPENBLAS_NUM_THREADS) is outside this file. */
#include <cblas.h>
#include <lapacke.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/refine/rank_internal.h"
#include "solver/refine/status_internal.h"

#define PRIOR_GROUP 64 /* candidates per block product of a prior's projection at least */

/* Bytes held for q, R, atb and the scale at capacity cap. */
static size_t held_bytes(size_t m, size_t cap)
{
    return (m * cap + cap * cap + 4 * cap) * sizeof(double);
}

tw_result tw_rank_init(tw_rank *rk, size_t m, const double *rgb, size_t mem_cap, tw_error *err)
{
    memset(rk, 0, sizeof *rk);
    rk->m = m;
    rk->mem_cap = mem_cap;
    rk->b = malloc((3 * m + 1) * sizeof *rk->b);
    if (!rk->b) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "rank: out of memory");
    for (size_t x = 0; x < m; x++)
        for (int c = 0; c < 3; c++) rk->b[c * m + x] = rgb[3 * x + c];
    for (int c = 0; c < 3; c++) rk->btb[c] = cblas_ddot((int)m, rk->b + c * m, 1, rk->b + c * m, 1);
    return TW_OK;
}

void tw_rank_free(tw_rank *rk)
{
    if (!rk) return;
    free(rk->q);
    free(rk->scale);
    free(rk->r);
    free(rk->atb);
    free(rk->b);
    memset(rk, 0, sizeof *rk);
}

size_t tw_rank_offer_bytes(const tw_rank *rk, size_t k)
{
    size_t grow = held_bytes(rk->m, rk->n + k) - held_bytes(rk->m, rk->n);
    return grow + (rk->n * k + k * k + 2 * k) * sizeof(double);
}

/* Grows the capacity of rk to at least need columns (doubling, within the memory cap). */
static tw_result rank_reserve(tw_rank *rk, size_t need, size_t extra, tw_error *err)
{
    if (need <= rk->cap) return TW_OK;
    size_t cap = rk->cap ? rk->cap : 64;
    while (cap < need) cap *= 2;
    if (rk->mem_cap && held_bytes(rk->m, cap) + extra > rk->mem_cap) cap = need;
    if (rk->mem_cap && held_bytes(rk->m, cap) + extra > rk->mem_cap)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                            "rank: %zu kept columns of %zu rows need %zu bytes over the memory "
                            "cap of %zu; raise the cap or lower max_coeffs", need, rk->m,
                            held_bytes(rk->m, cap) + extra, rk->mem_cap);
    double *q = realloc(rk->q, rk->m * cap * sizeof *q);
    if (!q) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "rank: out of memory (%zu bytes)",
                                rk->m * cap * sizeof *q);
    rk->q = q;
    double *r = calloc(cap * cap, sizeof *r), *atb = calloc(3 * cap, sizeof *atb);
    double *scale = realloc(rk->scale, cap * sizeof *scale);
    if (!r || !atb || !scale) {
        free(r), free(atb);
        if (scale) rk->scale = scale;
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "rank: out of memory (%zu bytes)",
                            cap * cap * sizeof *r);
    }
    rk->scale = scale;
    for (size_t c = 0; c < rk->n; c++) memcpy(r + c * cap, rk->r + c * rk->cap, (c + 1) * sizeof *r);
    for (int ch = 0; ch < 3 && rk->n; ch++)
        memcpy(atb + ch * cap, rk->atb + ch * rk->cap, rk->n * sizeof *atb);
    free(rk->r);
    free(rk->atb);
    rk->r = r;
    rk->atb = atb;
    rk->cap = cap;
    size_t held = held_bytes(rk->m, cap) + extra;
    if (held > rk->mem_peak) rk->mem_peak = held;
    return TW_OK;
}

/* Returns an estimate of σ_max(M_kept)² (M_kept = q D⁻¹) by 30 power iterations on
 * D⁻¹RᵀRD⁻¹ (0 for n = 0, −1 when its scratch cannot be allocated). */
static double rank_lambda_max(const tw_rank *rk)
{
    size_t n = rk->n;
    if (n == 0) return 0;
    double *v = malloc(n * sizeof *v), lam = 0;
    if (!v) return -1;
    for (size_t a = 0; a < n; a++) v[a] = 1.0 / sqrt((double)n);
    for (int it = 0; it < 30; it++) {
        /* v ← D⁻¹RᵀRD⁻¹v: the Gram matrix of the unscaled kept columns */
        for (size_t a = 0; a < n; a++) v[a] /= rk->scale[a];
        cblas_dtrmv(CblasColMajor, CblasUpper, CblasNoTrans, CblasNonUnit, (int)n, rk->r,
                    (int)rk->cap, v, 1);
        cblas_dtrmv(CblasColMajor, CblasUpper, CblasTrans, CblasNonUnit, (int)n, rk->r,
                    (int)rk->cap, v, 1);
        for (size_t a = 0; a < n; a++) v[a] /= rk->scale[a];
        lam = cblas_dnrm2((int)n, v, 1);
        if (!(lam > 0)) break;
        cblas_dscal((int)n, 1.0 / lam, v, 1);
    }
    free(v);
    return lam;
}

tw_result tw_rank_offer(tw_rank *rk, double *K, size_t k, double tau, double tau_sigma,
                        size_t max_accept, unsigned char *kept, size_t *order, size_t *nacc,
                        tw_error *err)
{
    return tw_rank_offer_gated(rk, K, k, tau, tau_sigma, max_accept, NULL, kept, order, nacc,
                               NULL, err);
}

/* Applies the misfit gate to the kl live, scaled candidates: g = Kᵀb − Wᵀc is the
 * correlation of each with the current residual (c = R⁻ᵀqᵀb), and a group's drop is
 * Σ_ch g_chᵀ S_gg⁻¹ g_ch over its members' block of S (the residual Gram).  Compacts K, W, S
 * (kl × kl, upper), w and live to the candidates of the passing groups; marks the others 2
 * in kept; returns the new count. */
static size_t rank_gate(const tw_rank *rk, const tw_rank_gate *gate, double *K, double *W,
                        double *S, double *w, size_t *live, size_t kl, unsigned char *kept)
{
    size_t m = rk->m, n = rk->n;
    double *g = malloc((3 * kl + 1) * sizeof *g), *c = malloc((3 * n + 1) * sizeof *c);
    unsigned char *pass = calloc(kl + 1, 1);
    if (!g || !c || !pass) { /* out of memory: no gate (every candidate goes on) */
        free(g), free(c), free(pass);
        return kl;
    }
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, (int)kl, 3, (int)m, 1.0, K, (int)m,
                rk->b, (int)m, 0.0, g, (int)kl);
    if (n) {
        for (int ch = 0; ch < 3; ch++) memcpy(c + ch * n, rk->atb + ch * rk->cap, n * sizeof *c);
        cblas_dtrsm(CblasColMajor, CblasLeft, CblasUpper, CblasTrans, CblasNonUnit, (int)n, 3,
                    1.0, rk->r, (int)rk->cap, c, (int)n);
        cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, (int)kl, 3, (int)n, -1.0, W, (int)n,
                    c, (int)n, 1.0, g, (int)kl);
    }
    for (size_t a = 0; a < kl;) {
        size_t e = a + 1;
        while (e < kl && gate->group[live[e]] == gate->group[live[a]] && e - a < 8) e++;
        size_t p = e - a;
        /* the p × p block of S (Cholesky, a relative ridge of 1e-12 for dependent members) */
        double A[64], y[8 * 3], tr = 0;
        for (size_t i = 0; i < p; i++) tr += S[(a + i) * kl + a + i];
        for (size_t j = 0; j < p; j++)
            for (size_t i = 0; i <= j; i++)
                A[j * p + i] = S[(a + j) * kl + a + i] + (i == j ? 1e-12 * tr : 0);
        for (int ch = 0; ch < 3; ch++)
            for (size_t i = 0; i < p; i++) y[ch * p + i] = g[ch * kl + a + i];
        double drop = 0;
        if (tr > 0 && LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'U', (lapack_int)p, A, (lapack_int)p) == 0) {
            /* drop = ‖R_g⁻ᵀ g‖² per channel */
            cblas_dtrsm(CblasColMajor, CblasLeft, CblasUpper, CblasTrans, CblasNonUnit, (int)p, 3,
                        1.0, A, (int)p, y, (int)p);
            drop = cblas_ddot((int)(3 * p), y, 1, y, 1);
        }
        int ok = drop > gate->thresh * (double)p;
        for (size_t i = a; i < e; i++) pass[i] = (unsigned char)ok;
        a = e;
    }
    size_t kp = 0;
    for (size_t a = 0; a < kl; a++) {
        if (!pass[a]) {
            kept[live[a]] = 2;
            continue;
        }
        if (kp != a) {
            memcpy(K + kp * m, K + a * m, m * sizeof *K);
            if (n) memcpy(W + kp * n, W + a * n, n * sizeof *W);
        }
        w[kp] = w[a];
        live[kp] = live[a];
        kp++;
    }
    /* S restricted to the passing rows and columns (upper triangle, leading dimension kp) */
    size_t cj = 0;
    for (size_t j = 0; j < kl; j++) {
        if (!pass[j]) continue;
        size_t ci = 0;
        for (size_t i = 0; i <= j; i++)
            if (pass[i]) S[cj * kp + ci++] = S[j * kl + i];
        cj++;
    }
    free(g), free(c), free(pass);
    return kp;
}

tw_result tw_rank_offer_gated(tw_rank *rk, double *K, size_t k, double tau, double tau_sigma,
                              size_t max_accept, const tw_rank_gate *gate, unsigned char *kept,
                              size_t *order, size_t *nacc, double *relres, tw_error *err)
{
    return tw_rank_offer_prior(rk, K, k, tau, tau_sigma, max_accept, gate, NULL, kept, order,
                               nacc, relres, err);
}

/* Returns the stored length of live candidate i (at most n). */
static size_t prior_len(const tw_rank_prior *prior, const size_t *live, size_t i, size_t n)
{
    size_t len = prior && prior->len ? prior->len[live[i]] : 0;
    return len < n ? len : n;
}

/* Writes W = R⁻ᵀqᵀK for the kl scaled candidates of K (n × kl, column i the candidate
 * live[i] scaled by w[i]), in groups of consecutive candidates (at least PRIOR_GROUP, so that
 * each product is a block one): a group takes its first n0 rows, n0 the least stored length
 * in it, from the prior (times w) and computes the rest from the columns kept since,
 * W₂ = R₂₂⁻ᵀ(q₂ᵀK − R₁₂ᵀW₁), the lower block of the forward substitution. */
static void project_groups(const tw_rank *rk, const double *K, size_t kl, const size_t *live,
                           const double *w, const tw_rank_prior *prior, double *W)
{
    size_t m = rk->m, n = rk->n, cap = rk->cap;
    for (size_t a = 0; a < kl;) {
        size_t n0 = prior_len(prior, live, a, n), e = a + 1;
        while (e < kl && (e - a < PRIOR_GROUP || prior_len(prior, live, e, n) == n0)) {
            size_t len = prior_len(prior, live, e, n);
            if (len < n0) n0 = len;
            e++;
        }
        size_t kr = e - a;
        double *Wr = W + a * n;
        for (size_t i = 0; i < kr && n0; i++)
            for (size_t t = 0; t < n0; t++) Wr[i * n + t] = w[a + i] * prior->z[live[a + i]][t];
        if (n0 < n) {
            cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, (int)(n - n0), (int)kr, (int)m,
                        1.0, rk->q + n0 * m, (int)m, K + a * m, (int)m, 0.0, Wr + n0, (int)n);
            if (n0)
                cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, (int)(n - n0), (int)kr,
                            (int)n0, -1.0, rk->r + n0 * cap, (int)cap, Wr, (int)n, 1.0, Wr + n0,
                            (int)n);
            cblas_dtrsm(CblasColMajor, CblasLeft, CblasUpper, CblasTrans, CblasNonUnit,
                        (int)(n - n0), (int)kr, 1.0, rk->r + n0 * cap + n0, (int)cap, Wr + n0,
                        (int)n);
        }
        a = e;
    }
}

/* Orders (stored length, position) pairs. */
typedef struct len_pos {
    size_t len, pos;   /* stored length, position among the live candidates */
} len_pos;

static int len_pos_cmp(const void *pa, const void *pb)
{
    const len_pos *a = pa, *b = pb;
    if (a->len != b->len) return a->len < b->len ? -1 : 1;
    return (a->pos > b->pos) - (a->pos < b->pos);
}

/* Reorders the ncols columns (rows entries each) of A in place so that new column i is old
 * column src[i] (src a permutation), by following its cycles with one column of tmp. */
static void gather_cols(double *A, size_t rows, size_t ncols, const size_t *src, double *tmp,
                        unsigned char *done)
{
    memset(done, 0, ncols);
    for (size_t i = 0; i < ncols; i++) {
        if (done[i] || src[i] == i) continue;
        memcpy(tmp, A + i * rows, rows * sizeof *A);
        size_t j = i;
        for (;;) {
            done[j] = 1;
            size_t k = src[j];
            if (k == i) {
                memcpy(A + j * rows, tmp, rows * sizeof *A);
                break;
            }
            memcpy(A + j * rows, A + k * rows, rows * sizeof *A);
            j = k;
        }
    }
}

/* Writes W = R⁻ᵀqᵀK for the kl live, scaled candidates (project_groups).  With a prior
 * whose lengths are not in ascending order, K's columns are reordered in place by stored
 * length (and back), so that equal lengths share a group; W's columns stay in K's order. */
static void rank_project(const tw_rank *rk, double *K, size_t kl, const size_t *live,
                         const double *w, const tw_rank_prior *prior, double *W)
{
    size_t m = rk->m, n = rk->n, sorted = 1;
    for (size_t i = 1; prior && prior->len && i < kl; i++)
        if (prior_len(prior, live, i, n) < prior_len(prior, live, i - 1, n)) sorted = 0;
    len_pos *lp = sorted ? NULL : malloc(kl * sizeof *lp);
    size_t *src = lp ? malloc(2 * kl * sizeof *src) : NULL, *lv = src ? malloc(kl * sizeof *lv) : NULL;
    double *wp = lv ? malloc(kl * sizeof *wp) : NULL, *tmp = wp ? malloc(m * sizeof *tmp) : NULL;
    unsigned char *done = tmp ? malloc(kl) : NULL;
    if (!done) {
        free(lp), free(src), free(lv), free(wp), free(tmp);
        project_groups(rk, K, kl, live, w, prior, W);
        return;
    }
    for (size_t i = 0; i < kl; i++) lp[i] = (len_pos){prior_len(prior, live, i, n), i};
    qsort(lp, kl, sizeof *lp, len_pos_cmp);
    size_t *inv = src + kl;
    for (size_t i = 0; i < kl; i++) {
        src[i] = lp[i].pos;
        inv[lp[i].pos] = i;
        lv[i] = live[lp[i].pos];
        wp[i] = w[lp[i].pos];
    }
    gather_cols(K, m, kl, src, tmp, done);
    project_groups(rk, K, kl, lv, wp, prior, W);
    gather_cols(K, m, kl, inv, tmp, done);
    gather_cols(W, n, kl, inv, tmp, done);
    free(lp), free(src), free(lv), free(wp), free(tmp), free(done);
}

/* Drops the live candidates whose scaled residual ‖P⊥k‖²w² = ‖k‖²w² − ‖W_i‖² is at most 1
 * before their Gram matrix is formed: pivoted Cholesky only lowers the remaining diagonal,
 * so such a candidate can never pass the pivot test 1 and its removal changes no other
 * pivot (their Schur complements depend on the chosen pivots only).  relres (may be NULL)
 * gets τ√(residual) of the dropped ones.  Compacts K, W, w and live; returns the count. */
static size_t rank_prefilter(size_t m, size_t n, double tau, double *K, double *W, double *w,
                             size_t *live, size_t kl, double *relres)
{
    size_t kp = 0;
    for (size_t i = 0; i < kl; i++) {
        double d = cblas_ddot((int)m, K + i * m, 1, K + i * m, 1);
        if (n) d -= cblas_ddot((int)n, W + i * n, 1, W + i * n, 1);
        if (!(d > 1.0)) {
            if (relres) relres[live[i]] = tau * sqrt(fmax(d, 0.0));
            continue;
        }
        if (kp != i) {
            memcpy(K + kp * m, K + i * m, m * sizeof *K);
            if (n) memcpy(W + kp * n, W + i * n, n * sizeof *W);
        }
        w[kp] = w[i];
        live[kp++] = live[i];
    }
    return kp;
}

tw_result tw_rank_offer_prior(tw_rank *rk, double *K, size_t k, double tau, double tau_sigma,
                              size_t max_accept, const tw_rank_gate *gate,
                              const tw_rank_prior *prior, unsigned char *kept, size_t *order,
                              size_t *nacc, double *relres, tw_error *err)
{
    *nacc = 0;
    if (prior && prior->zout_len) memset(prior->zout_len, 0, k * sizeof *prior->zout_len);
    memset(kept, 0, k);
    if (k == 0) return TW_OK;
    size_t m = rk->m, n = rk->n;
    if (tau < TW_RANK_TOL_MIN) tau = TW_RANK_TOL_MIN;
    double *norm = malloc(k * sizeof *norm), fro2 = rk->fro2;
    size_t *live = malloc(k * sizeof *live);
    if (!norm || !live) {
        free(norm), free(live);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "rank: out of memory");
    }
    double cmax = 0;
    for (size_t c = 0; c < k; c++) {
        norm[c] = cblas_dnrm2((int)m, K + c * m, 1);
        fro2 += norm[c] * norm[c];
        cmax = fmax(cmax, norm[c]);
    }
    /* σ̂_max: the kept part's by power iteration on RᵀR, at least the largest candidate */
    double lmax = rank_lambda_max(rk);
    if (lmax < 0) {
        free(norm), free(live);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "rank: out of memory");
    }
    double smax = fmax(sqrt(lmax), cmax);
    /* numerically zero columns (‖k‖ ≤ 1e-12·‖[M K]‖_F) go first, and those whose norm is
     * already at most τ_σ σ̂; each other column is
     * scaled by w = 1/max(τ‖k‖, τ_σ σ̂_max), so that "residual above both tolerances" is
     * the uniform pivot test ‖r‖²w² > 1 of dpstrf */
    size_t kl = 0;
    /* relres: ‖r‖ / max(‖k‖, (τ_σ/τ) σ̂), so that passing at τ' ≤ τ needs relres > τ';
     * unprojected columns get ‖k‖ in place of ‖r‖ (‖r‖ ≤ ‖k‖) */
    for (size_t c = 0; relres && c < k; c++)
        relres[c] = norm[c] > 1e-12 * sqrt(fro2)
                        ? norm[c] / fmax(norm[c], tau_sigma / tau * smax) : 0.0;
    for (size_t c = 0; c < k; c++) {
        /* ‖r‖ ≤ ‖k‖, so a column at or below τ_σ σ̂ cannot pass: rejected unprojected */
        if (!(norm[c] > 1e-12 * sqrt(fro2)) || !(norm[c] > tau_sigma * smax)) continue;
        double w = 1.0 / fmax(tau * norm[c], tau_sigma * smax);
        cblas_dscal((int)m, w, K + c * m, 1);
        if (kl != c) memcpy(K + kl * m, K + c * m, m * sizeof *K);
        norm[kl] = w;
        live[kl++] = c;
    }
    tw_result res = TW_OK;
    size_t extra = (n * kl + kl * kl + 2 * kl) * sizeof(double);
    double *W = NULL, *S = NULL;
    lapack_int *piv = NULL;
    if (kl == 0) goto done;
    res = rank_reserve(rk, n + kl, extra, err);
    if (res != TW_OK) goto done;
    W = malloc((n * kl + 1) * sizeof *W);
    S = malloc(kl * kl * sizeof *S);
    piv = malloc(kl * sizeof *piv);
    if (!W || !S || !piv) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "rank: out of memory for %zu candidates", kl);
        goto done;
    }
    /* S = KᵀK − ZᵀZ with Z = R⁻ᵀ qᵀK */
    if (n) {
        rank_project(rk, K, kl, live, norm, prior, W);
        for (size_t i = 0; prior && prior->zout && i < kl; i++) {
            double *z = prior->zout + live[i] * n;
            for (size_t t = 0; t < n; t++) z[t] = W[i * n + t] / norm[i];
            prior->zout_len[live[i]] = n;
        }
    }
    if (!gate) {
        kl = rank_prefilter(m, n, tau, K, W, norm, live, kl, relres);
        if (kl == 0) goto done;
    }
    cblas_dsyrk(CblasColMajor, CblasUpper, CblasTrans, (int)kl, (int)m, 1.0, K, (int)m, 0.0, S,
                (int)kl);
    if (n)
        cblas_dsyrk(CblasColMajor, CblasUpper, CblasTrans, (int)kl, (int)n, -1.0, W, (int)n, 1.0,
                    S, (int)kl);
    /* S_ii = ‖P⊥k‖² w², w = 1/max(τ‖k‖, τ_σ σ̂): relres = τ √S_ii */
    for (size_t i = 0; relres && i < kl; i++) relres[live[i]] = tau * sqrt(fmax(S[i * kl + i], 0.0));
    if (gate) {
        kl = rank_gate(rk, gate, K, W, S, norm, live, kl, kept);
        if (kl == 0) goto done;
    }
    lapack_int rank = 0;
    lapack_int info = LAPACKE_dpstrf(LAPACK_COL_MAJOR, 'U', (lapack_int)kl, S, (lapack_int)kl,
                                     piv, &rank, 1.0);
    if (info < 0) {
        res = tw_lapack_status(err, "rank", "dpstrf", (int)info, NULL);
        goto done;
    }
    /* dpstrf stops at the first pivot <= tol after the first one; the first pivot (the
     * largest) it checks only against 0 (LAPACK's dpstf2 tests tol for j > 1), so a
     * dependent column whose cancellation noise lands above 0 would pass: test it here.
     * U₁₁ = √pivot, and a pivot passes when above 1 (the scaled test). */
    if (rank > 0 && !(S[0] * S[0] > 1.0)) rank = 0;
    size_t acc = (size_t)rank;
    if (max_accept && acc > max_accept) acc = max_accept;
    size_t cap = rk->cap;
    for (size_t t = 0; t < acc; t++) {
        size_t p = (size_t)piv[t] - 1, c = live[p];
        memcpy(rk->q + (n + t) * m, K + p * m, m * sizeof *K);
        rk->scale[n + t] = norm[p];
        double *col = rk->r + (n + t) * cap;
        for (size_t a = 0; a < n; a++) col[a] = W[p * n + a];
        for (size_t a = 0; a <= t; a++) col[n + a] = S[t * kl + a];
        kept[c] = 1;
        order[t] = c;
        rk->fro2 += 1.0 / (norm[p] * norm[p]) * cblas_ddot((int)m, K + p * m, 1, K + p * m, 1);
    }
    if (acc)
        cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, (int)acc, 3, (int)m, 1.0,
                    rk->q + n * m, (int)m, rk->b, (int)m, 0.0, rk->atb + n, (int)cap);
    rk->n = n + acc;
    *nacc = acc;
done:
    free(norm), free(live), free(W), free(S), free(piv);
    return res;
}

/* Solves RᵀR y = c in place for the 3 columns of c (leading dimension ld). */
static void chol_solve(const tw_rank *rk, double *c, size_t ld)
{
    cblas_dtrsm(CblasColMajor, CblasLeft, CblasUpper, CblasTrans, CblasNonUnit, (int)rk->n, 3, 1.0,
                rk->r, (int)rk->cap, c, (int)ld);
    cblas_dtrsm(CblasColMajor, CblasLeft, CblasUpper, CblasNoTrans, CblasNonUnit, (int)rk->n, 3,
                1.0, rk->r, (int)rk->cap, c, (int)ld);
}

tw_result tw_rank_solve(const tw_rank *rk, int refine, double *x, double rss[3], tw_error *err)
{
    size_t n = rk->n, m = rk->m;
    double out[3] = {rk->btb[0], rk->btb[1], rk->btb[2]};
    if (n == 0) {
        if (rss) memcpy(rss, out, sizeof out);
        return TW_OK;
    }
    double *y = malloc(3 * n * sizeof *y), *res = refine ? malloc(3 * m * sizeof *res) : NULL,
           *c = refine ? malloc(3 * n * sizeof *c) : NULL;
    if (!y || (refine && (!res || !c))) {
        free(y), free(res), free(c);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "rank: out of memory for the solve");
    }
    for (int ch = 0; ch < 3; ch++) memcpy(y + ch * n, rk->atb + ch * rk->cap, n * sizeof *y);
    cblas_dtrsm(CblasColMajor, CblasLeft, CblasUpper, CblasTrans, CblasNonUnit, (int)n, 3, 1.0,
                rk->r, (int)rk->cap, y, (int)n);
    for (int ch = 0; ch < 3; ch++) {
        double s = cblas_ddot((int)n, y + ch * n, 1, y + ch * n, 1);
        out[ch] = fmax(rk->btb[ch] - s, 0.0);
    }
    cblas_dtrsm(CblasColMajor, CblasLeft, CblasUpper, CblasNoTrans, CblasNonUnit, (int)n, 3, 1.0,
                rk->r, (int)rk->cap, y, (int)n);
    if (refine) {
        for (int pass = 0; pass < 2; pass++) {
            memcpy(res, rk->b, 3 * m * sizeof *res);
            cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, (int)m, 3, (int)n, -1.0, rk->q,
                        (int)m, y, (int)n, 1.0, res, (int)m);
            if (pass == 1) break;
            cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, (int)n, 3, (int)m, 1.0, rk->q,
                        (int)m, res, (int)m, 0.0, c, (int)n);
            chol_solve(rk, c, n);
            cblas_daxpy((int)(3 * n), 1.0, c, 1, y, 1);
        }
        for (int ch = 0; ch < 3; ch++)
            out[ch] = cblas_ddot((int)m, res + ch * m, 1, res + ch * m, 1);
    }
    for (size_t t = 0; t < n; t++)
        for (int ch = 0; ch < 3; ch++) x[3 * t + ch] = y[ch * n + t] * rk->scale[t];
    if (rss) memcpy(rss, out, sizeof out);
    free(y), free(res), free(c);
    return TW_OK;
}

double tw_rank_cond(const tw_rank *rk)
{
    if (rk->n == 0) return 1.0;
    double rcond = 0;
    lapack_int info = LAPACKE_dtrcon(LAPACK_COL_MAJOR, '1', 'U', 'N', (lapack_int)rk->n, rk->r,
                                     (lapack_int)rk->cap, &rcond);
    return info == 0 && rcond > 0 ? 1.0 / rcond : INFINITY;
}
