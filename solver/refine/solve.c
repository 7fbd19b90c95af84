/* solve.c — the dense baselines (full least squares and Tikhonov over every coefficient to
 * max_level), the non-negative solve, and the light's texels.
 *
 * Full: M (m × n, every coefficient of the nodes up to max_level and the φ0s) built in
 * column batches, then LAPACKE dgelsd (SVD-based, rcond = machine precision): exact least
 * squares, the rank dgelsd finds, cond = σ_max/σ_min of the singular values it returns.
 *
 * Tikhonov: min ‖M L − b‖² + λ‖L‖² (one λ for the three channels).  M = QR (dgeqrf), c =
 * Qᵀb (dormqr), R = U S Vᵀ (dgesdd), β = Uᵀc, so with filter factors f_i = s_i²/(s_i² + λ)
 *     L_λ = V diag(f_i/s_i) β,  ‖M L_λ − b‖² = Σ_i ((1 − f_i) β_i)² + (‖b‖² − ‖c‖²)
 * in O(n) per λ.  λ: given (≥ 0); else, with σ known, the discrepancy principle
 * ‖M L_λ − b‖² = 3mσ² (bisection on log λ; the misfit grows with λ); else generalized
 * cross-validation, argmin_λ Σ_c ‖M L_λ − b_c‖² / (m − Σ f_i)², by a scan of 400 log-spaced
 * λ over [s_min²·1e-4, s_max²·1e2] and a golden-section refinement around the best.
 *
 * Non-negative solve: see tw_refine_nonneg (methods_internal.h): the light's readings
 * (nonneg_fine.c) handed to the exact active-set solver (nnqp.c). */
#include <cblas.h>
#include <lapacke.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "solver/refine/methods_internal.h"
#include "solver/refine/status_internal.h"
#include "solver/render/light_texels_internal.h"
#include "triwave/dwt.h"

/* ---- texels -------------------------------------------------------------------------- */

/* Per-face synthesis workspace. */
typedef struct synth {
    unsigned faces, L;   /* faces, level */
    size_t n2;           /* N² */
    double *a, *work;    /* n2 face array, transform scratch (owned) */
} synth;

/* Allocates the workspace for dom. */
static tw_result synth_init(synth *s, const tw_domain *dom, tw_error *err)
{
    s->faces = tw_domain_faces(dom);
    s->L = dom->level;
    s->n2 = (size_t)tw_domain_side(dom) * tw_domain_side(dom);
    s->a = malloc(s->n2 * sizeof *s->a);
    s->work = malloc(tw_light_texels_work(s->L) * sizeof *s->work);
    if (!s->a || !s->work) {
        free(s->a), free(s->work);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    }
    return TW_OK;
}

/* Frees the workspace. */
static void synth_free(synth *s)
{
    free(s->a);
    free(s->work);
}

/* tex[t·3 + c] = texels of the light with coefficients x[3·a + c] on idx (W x), face by face
 * (tw_light_face_texels). */
static void synth_texels(synth *s, const tw_family *fam, const uint32_t *idx, size_t n,
                         const double *x, double *tex)
{
    for (unsigned f = 0; f < s->faces; f++)
        tw_light_face_texels(fam, s->L, f, s->L, idx, x, n, tex + 3 * f * s->n2, s->work);
}

tw_result tw_refine_texels(const tw_refine_result *r, const tw_family *fam, double *texels,
                           tw_error *err)
{
    synth s;
    tw_result res = synth_init(&s, &r->dom, err);
    if (res != TW_OK) return res;
    synth_texels(&s, fam, r->index, r->n, r->coef, texels);
    synth_free(&s);
    return TW_OK;
}

tw_result tw_refine_negative(const tw_domain *dom, const tw_family *fam, const uint32_t *idx,
                             const double *coef, size_t n, size_t *neg, double *energy,
                             double range[2], size_t *nonfinite, tw_error *err)
{
    *neg = 0;
    *energy = 0;
    double lo = INFINITY, hi = -INFINITY;
    size_t bad_values = 0;
    synth s;
    tw_result res = synth_init(&s, dom, err);
    if (res != TW_OK) return res;
    size_t T = (size_t)s.faces * s.n2, N = tw_domain_side(dom);
    double *tex = malloc(3 * T * sizeof *tex);
    if (!tex) {
        synth_free(&s);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    }
    synth_texels(&s, fam, idx, n, coef, tex);
    double all = 0, bad = 0;
    for (size_t t = 0; t < T; t++) {
        size_t f = t / s.n2, b = t % s.n2;
        double om = tw_domain_texel_solid_angle(dom, (unsigned)f, (unsigned)(b / N),
                                                (unsigned)(b % N));
        int below = 0;
        for (int c = 0; c < 3; c++) {
            double v = tex[3 * t + c];
            if (!isfinite(v)) {
                bad_values++;
                continue;
            }
            lo = fmin(lo, v), hi = fmax(hi, v);
            all += fabs(v) * om;
            if (v < 0) bad += -v * om, below = 1;
        }
        *neg += (size_t)below;
    }
    *energy = all > 0 ? bad / all : 0;
    if (range) range[0] = T ? lo : 0, range[1] = T ? hi : 0;
    if (nonfinite) *nonfinite = bad_values;
    free(tex);
    synth_free(&s);
    return TW_OK;
}

/* ---- the non-negative solve ---------------------------------------------------------- */

tw_result tw_refine_nonneg(const tw_domain *dom, const tw_family *fam, const uint32_t *idx,
                           size_t n, const double *H, const double *g, double *x,
                           unsigned *iters, tw_error *err)
{
    /* Haar reads its level-L texels at every level; a smooth family is read finer too */
    unsigned L = dom->level, Lf = tw_family_length(fam) > 2 ? L + TW_NONNEG_FINE_LEVELS : L;
    return tw_refine_nonneg_fine(dom, fam, idx, n, H, g, x, Lf > 10 ? 10 : Lf, iters, err);
}

/* ---- full and Tikhonov ------------------------------------------------------------- */

/* Returns Σ_c ‖M L_λ − b_c‖² from the SVD quantities (s, β n × 3 column-major, perp). */
static double tik_rss(const double *s, const double *beta, size_t n, double perp, double lam)
{
    double r = perp;
    for (size_t i = 0; i < n; i++) {
        double f = s[i] * s[i] / (s[i] * s[i] + lam);
        for (int c = 0; c < 3; c++) {
            double e = (1 - f) * beta[c * n + i];
            r += e * e;
        }
    }
    return r;
}

/* Returns the GCV function Σ_c‖r_c‖²/(m − Σ f_i)². */
static double tik_gcv(const double *s, const double *beta, size_t n, size_t m, double perp,
                      double lam)
{
    double tr = 0;
    for (size_t i = 0; i < n; i++) tr += s[i] * s[i] / (s[i] * s[i] + lam);
    double den = (double)m - tr;
    return tik_rss(s, beta, n, perp, lam) / (den * den);
}

/* Chooses λ by GCV (scan then golden section on log λ). */
static double choose_gcv(const double *s, const double *beta, size_t n, size_t m, double perp)
{
    double smax = s[0], smin = s[n - 1] > 0 ? s[n - 1] : smax * 1e-16;
    double lo = log(smin * smin * 1e-4), hi = log(smax * smax * 1e2);
    const int K = 400;
    int best = 0;
    double bv = INFINITY;
    for (int k = 0; k <= K; k++) {
        double v = tik_gcv(s, beta, n, m, perp, exp(lo + (hi - lo) * k / K));
        if (v < bv) bv = v, best = k;
    }
    double a = lo + (hi - lo) * (best > 0 ? best - 1 : 0) / K,
           b = lo + (hi - lo) * (best < K ? best + 1 : K) / K, gr = (sqrt(5.0) - 1) / 2;
    double c = b - gr * (b - a), d = a + gr * (b - a);
    double fc = tik_gcv(s, beta, n, m, perp, exp(c)), fd = tik_gcv(s, beta, n, m, perp, exp(d));
    for (int it = 0; it < 100 && b - a > 1e-10; it++) {
        if (fc < fd) b = d, d = c, fd = fc, c = b - gr * (b - a), fc = tik_gcv(s, beta, n, m, perp, exp(c));
        else a = c, c = d, fc = fd, d = a + gr * (b - a), fd = tik_gcv(s, beta, n, m, perp, exp(d));
    }
    return exp((a + b) / 2);
}

/* Chooses λ with Σ_c ‖r_c‖² = target by bisection on log λ (clamped to the range). */
static double choose_discrepancy(const double *s, const double *beta, size_t n, double perp,
                                 double target)
{
    double smax = s[0], smin = s[n - 1] > 0 ? s[n - 1] : smax * 1e-16;
    double lo = log(smin * smin * 1e-8), hi = log(smax * smax * 1e4);
    if (tik_rss(s, beta, n, perp, exp(lo)) >= target) return exp(lo);
    if (tik_rss(s, beta, n, perp, exp(hi)) <= target) return exp(hi);
    for (int it = 0; it < 200 && hi - lo > 1e-12; it++) {
        double mid = (lo + hi) / 2;
        if (tik_rss(s, beta, n, perp, exp(mid)) < target) lo = mid;
        else hi = mid;
    }
    return exp((lo + hi) / 2);
}

/* Lists every coefficient of the φ0s and the nodes up to max_level, ascending. */
static size_t dense_indices(const tw_domain *dom, unsigned max_level, uint32_t *idx)
{
    size_t N = tw_domain_side(dom), n2 = N * N, side = (size_t)2 << max_level, n = 0;
    for (unsigned f = 0; f < tw_domain_faces(dom); f++)
        for (size_t row = 0; row < side; row++)
            for (size_t col = 0; col < side; col++) idx[n++] = (uint32_t)(f * n2 + row * N + col);
    return n;
}

tw_result tw_refine_dense(tw_colsrc *cs, const tw_refine_opts *o, tw_refine_result *res,
                          tw_error *err)
{
    const tw_system_desc *d = tw_colsrc_desc(cs);
    size_t m = d->obs->count, total = tw_domain_texels(&d->dom);
    uint32_t *idx = malloc(total * sizeof *idx);
    if (!idx) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    size_t n = dense_indices(&d->dom, o->max_level, idx);
    size_t need = (m * n + n * n + 3 * m + 8 * n) * sizeof(double);
    if (o->mem_cap && need > o->mem_cap) {
        free(idx);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                            "refine: the dense system of %zu observations × %zu coefficients "
                            "needs %zu bytes over the memory cap of %zu", m, n, need, o->mem_cap);
    }
    double *A = malloc(m * n * sizeof *A), *B = malloc(3 * (m > n ? m : n) * sizeof *B);
    double *s = malloc(n * sizeof *s), *H = o->nonneg ? malloc(n * n * sizeof *H) : NULL;
    tw_result r = TW_OK;
    if (!A || !B || !s || (o->nonneg && !H)) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory (%zu bytes)", need);
        goto done;
    }
    res->n = n;
    res->index = idx;
    idx = NULL;
    res->coef = malloc(3 * n * sizeof *res->coef);
    if (!res->coef) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
        goto done;
    }
    double t0 = tw_now_seconds();
    r = tw_colsrc_columns(cs, res->index, n, A, err);
    res->t_columns = tw_now_seconds() - t0;
    if (r == TW_OK) r = tw_columns_finite(err, "refine", A, m, n, res->index);
    if (r != TW_OK) goto done;
    size_t ldb = m > n ? m : n;
    double btb = 0;
    for (size_t x = 0; x < m; x++)
        for (int c = 0; c < 3; c++) {
            B[c * ldb + x] = d->obs->rgb[3 * x + c];
            btb += B[c * ldb + x] * B[c * ldb + x];
        }
    double *g = NULL;
    if (o->nonneg) {
        cblas_dsyrk(CblasColMajor, CblasUpper, CblasTrans, (int)n, (int)m, 1.0, A, (int)m, 0.0, H,
                    (int)n);
        for (size_t a = 0; a < n; a++)
            for (size_t b = 0; b < a; b++) H[b * n + a] = H[a * n + b];
        g = malloc(3 * n * sizeof *g);
        if (!g) {
            r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
            goto done;
        }
        for (int c = 0; c < 3; c++)
            for (size_t a = 0; a < n; a++)
                g[3 * a + c] = cblas_ddot((int)m, A + a * m, 1, B + c * ldb, 1);
    }
    t0 = tw_now_seconds();
    double rss = 0;
    if (o->method == TW_REFINE_FULL) {
        lapack_int rank = 0;
        lapack_int info = LAPACKE_dgelsd(LAPACK_COL_MAJOR, (lapack_int)m, (lapack_int)n, 3, A,
                                         (lapack_int)m, B, (lapack_int)ldb, s, -1.0, &rank);
        if (info != 0) {
            r = tw_lapack_status(err, "refine", "dgelsd", (int)info, "the SVD did not converge");
            goto done_g;
        }
        for (size_t a = 0; a < n; a++)
            for (int c = 0; c < 3; c++) res->coef[3 * a + c] = B[c * ldb + a];
        if ((size_t)rank == n && m > n)
            for (int c = 0; c < 3; c++)
                for (size_t x = n; x < m; x++) rss += B[c * ldb + x] * B[c * ldb + x];
        else
            rss = -1; /* computed below from the columns */
        res->rank = (size_t)rank;
        res->cond = rank > 0 && s[rank - 1] > 0 ? s[0] / s[rank - 1] : INFINITY;
        snprintf(res->tol_reason, sizeof res->tol_reason,
                 "full: dgelsd least squares on all %zu coefficients to level %u (rcond = "
                 "machine precision)", n, o->max_level);
    } else {
        /* QR, then the SVD of R */
        double *tau = malloc(n * sizeof *tau), *U = malloc(n * n * sizeof *U),
               *Vt = malloc(n * n * sizeof *Vt), *R = calloc(n * n, sizeof *R),
               *beta = malloc(3 * n * sizeof *beta);
        if (!tau || !U || !Vt || !R || !beta || m < n) {
            free(tau), free(U), free(Vt), free(R), free(beta);
            if (m < n)
                r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "refine: tikhonov needs at "
                                 "least as many observations (%zu) as coefficients (%zu)", m, n);
            else
                r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory for "
                                 "tikhonov's SVD of %zu coefficients", n);
            goto done_g;
        }
        lapack_int qr = LAPACKE_dgeqrf(LAPACK_COL_MAJOR, (lapack_int)m, (lapack_int)n, A,
                                       (lapack_int)m, tau);
        r = tw_lapack_status(err, "refine", "dgeqrf", (int)qr, NULL);
        if (r == TW_OK) {
            qr = LAPACKE_dormqr(LAPACK_COL_MAJOR, 'L', 'T', (lapack_int)m, 3, (lapack_int)n, A,
                                (lapack_int)m, tau, B, (lapack_int)ldb);
            r = tw_lapack_status(err, "refine", "dormqr", (int)qr, NULL);
        }
        if (r != TW_OK) {
            free(tau), free(U), free(Vt), free(R), free(beta);
            goto done_g;
        }
        double cc = 0;
        for (int c = 0; c < 3; c++)
            for (size_t a = 0; a < n; a++) cc += B[c * ldb + a] * B[c * ldb + a];
        double perp = fmax(btb - cc, 0.0);
        for (size_t c = 0; c < n; c++)
            for (size_t a = 0; a <= c; a++) R[c * n + a] = A[c * m + a];
        lapack_int info = LAPACKE_dgesdd(LAPACK_COL_MAJOR, 'A', (lapack_int)n, (lapack_int)n, R,
                                         (lapack_int)n, s, U, (lapack_int)n, Vt, (lapack_int)n);
        if (info != 0) {
            free(tau), free(U), free(Vt), free(R), free(beta);
            r = tw_lapack_status(err, "refine", "dgesdd", (int)info, "the SVD did not converge");
            goto done_g;
        }
        cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, (int)n, 3, (int)n, 1.0, U, (int)n, B,
                    (int)ldb, 0.0, beta, (int)n);
        double lam = o->lambda;
        if (lam >= 0) {
            snprintf(res->tol_reason, sizeof res->tol_reason, "tikhonov: lambda = %g as given", lam);
        } else if (o->noise_sigma >= 0) {
            lam = choose_discrepancy(s, beta, n, perp, 3.0 * (double)m * o->noise_sigma * o->noise_sigma);
            snprintf(res->tol_reason, sizeof res->tol_reason,
                     "tikhonov: lambda by the discrepancy principle |ML-b|^2 = 3m sigma^2 "
                     "(sigma %g given)", o->noise_sigma);
        } else {
            lam = choose_gcv(s, beta, n, m, perp);
            snprintf(res->tol_reason, sizeof res->tol_reason,
                     "tikhonov: lambda by generalized cross-validation (noise unknown)");
        }
        res->lambda = lam;
        rss = tik_rss(s, beta, n, perp, lam);
        /* L = V diag(s/(s² + λ)) β */
        for (size_t i = 0; i < n; i++)
            for (int c = 0; c < 3; c++) beta[c * n + i] *= s[i] / (s[i] * s[i] + lam);
        for (size_t a = 0; a < n; a++)
            for (int c = 0; c < 3; c++) {
                double v = 0;
                for (size_t i = 0; i < n; i++) v += Vt[a * n + i] * beta[c * n + i];
                res->coef[3 * a + c] = v;
            }
        size_t rank = 0;
        for (size_t i = 0; i < n; i++) rank += s[i] > s[0] * 1e-15;
        res->rank = rank;
        res->cond = s[n - 1] > 0 ? s[0] / s[n - 1] : INFINITY;
        if (H)
            for (size_t a = 0; a < n; a++) H[a * n + a] += lam;
        free(tau), free(U), free(Vt), free(R), free(beta);
    }
    if (o->nonneg) {
        if (o->method == TW_REFINE_FULL) {
            /* M is rank-deficient: its minimum-norm solution is no start (unbounded on the
             * near-null space), and H needs a ridge (1e-9 of its mean diagonal) to pick one
             * light among the equally good ones */
            double tr = 0;
            for (size_t a = 0; a < n; a++) tr += H[a * n + a];
            for (size_t a = 0; a < n; a++) H[a * n + a] += 1e-9 * tr / (double)n;
            memset(res->coef, 0, 3 * n * sizeof *res->coef);
        }
        r = tw_refine_nonneg(&res->dom, tw_colsrc_light_family(cs), res->index, n, H, g,
                             res->coef, NULL, err);
        rss = -1;
    }
    if (r == TW_OK && rss < 0) {
        /* the columns again (dgelsd overwrote A) */
        r = tw_colsrc_columns(cs, res->index, n, A, err);
        if (r == TW_OK) {
            rss = 0;
            for (size_t x = 0; x < m; x++)
                for (int c = 0; c < 3; c++) {
                    double p = -d->obs->rgb[3 * x + c];
                    for (size_t a = 0; a < n; a++) p += A[a * m + x] * res->coef[3 * a + c];
                    rss += p * p;
                }
        }
    }
    res->t_solve = tw_now_seconds() - t0;
    res->residual = btb > 0 && rss > 0 ? sqrt(rss / btb) : 0;
    res->mem_bytes = need;
    res->steps = 1;
    res->trace = calloc(1, sizeof *res->trace);
    if (res->trace) {
        tw_colsrc_stats cst;
        tw_colsrc_get_stats(cs, &cst);
        res->trace[0] = (tw_refine_step){.level = o->max_level, .offered = n, .kept = n,
                                         .columns = res->rank, .cond = res->cond,
                                         .residual = res->residual,
                                         .misfit = o->noise_sigma > 0
                                                       ? rss / (3.0 * (double)m * o->noise_sigma * o->noise_sigma)
                                                       : 0,
                                         .t_columns = res->t_columns, .t_solve = res->t_solve,
                                         .bytes_decoded = cst.bytes_decoded};
        if (o->on_step) o->on_step(o->user, res->trace);
    }
done_g:
    free(g);
done:
    free(idx), free(A), free(B), free(s), free(H);
    return r;
}
