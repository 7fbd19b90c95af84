/* nnqp.c — min ½xᵀHx − gᵀx subject to R x ≥ 0, exactly, for a reading operator R with far
 * more rows than unknowns of which few are active at the optimum (the dark parts of a light).
 *
 * With H = UᵀU (Cholesky) and w = U⁻ᵀg the objective is ½‖Ux − w‖² − ½‖w‖².  On a working
 * set J of readings, a_j = Rᵀe_j and v_j = U⁻ᵀa_j, the Lagrange dual of the QP restricted to J
 * is the bound-constrained problem
 *     min_{λ ≥ 0} ½λᵀQλ + cᵀλ,   Q = VᵀV, c = Vᵀw,   x(λ) = U⁻¹(w + Vλ),
 * whose gradient Qλ + c is exactly the readings a_jᵀx(λ).  Its KKT conditions (λ ≥ 0,
 * readings ≥ 0, λ_j·reading_j = 0) are those of the QP on J.  It is solved by Lawson and
 * Hanson's active-set method in this Gram form: the most negative reading joins the positive
 * set P, Q_PP z = −c_P is solved, and while some z ≤ 0 the step goes back to the boundary and
 * the zeros leave P.  The objective falls at every step, so the method is finite; the
 * Cholesky factor of Q_PP is kept up to date (a column added by one triangular solve, one
 * removed by Givens rotations: O(|P|²) each), and P, λ and the factor carry over from round
 * to round.  Q, V and the factor do not depend on the channel (only c = Vᵀw does), so the
 * working set also carries over from channel to channel (the channels' dark parts mostly
 * coincide): c is recomputed, P is trimmed to a positive solve (wset_warm) and solved by one
 * lh before the rounds go on.  A reading dependent on P's to rounding (a repeated texel, a pivot below 1e-13 of
 * its diagonal) is skipped for that solve: its value is fixed by P's, which are ≈ 0.
 *
 * Outer rounds (constraint generation): x(λ) is read in full (one rd->apply), and every
 * reading outside J below −tol joins J, at most one per group (the most negative) and at most
 * max(16, n/2) per round, the most negative first.  When no reading is below −tol the result
 * satisfies the QP's KKT conditions on all rows: stationarity Hx − g = Rᵀλ holds by
 * construction (to the rounding of two triangular solves), λ ≥ 0 and complementarity from
 * the dual solve, and primal feasibility to tol.  Readings of J that are no longer free and
 * read above tol are dropped when J exceeds 3n + 64 entries (rd->hold).
 *
 * The tolerance: tol = TW_NNQP_TOL · max_j |(R x)_j| (1e-9 of the light's largest reading),
 * but at least 1e-12 of the unconstrained light's largest reading, so that an optimum at or
 * near x = 0 (every reading pulled below 0) is not asked for a precision relative to itself.
 * A reading carries the rounding of the synthesis (≈ 1e-15 relative, measured) amplified by
 * the triangular solves with U, whose condition number is √cond(H) ≤ ~3·10⁴ for the callers'
 * ridge of 1e-9 of the mean diagonal, so ≈ 1e-11: the tolerance sits two orders above it and
 * far below anything a renderer sees; a caller that needs readings ≥ 0 exactly shifts a
 * constant (refine's φ0 shift, nonneg_fine.c). */
#include <cblas.h>
#include <lapacke.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/refine/nnqp_internal.h"

#define NNQP_MAX_ROUNDS 2000

/* The working set of one channel.  Invariants: P[0..p) lists the positive (free) readings
 * of the working set in the order of R's columns; R is the upper Cholesky factor of Q_PP;
 * λ is 0 outside P and > 0 on it (after lh); y = Qλ + c. */
typedef struct wset {
    size_t n, k, cap, p; /* unknowns, readings held, capacity, free readings */
    size_t *j;           /* cap: reading indices */
    double *V;           /* n × cap, column i = U⁻ᵀ a_{j[i]} */
    double *Q;           /* cap × cap column-major: VᵀV */
    double *R;           /* n × n column-major: Cholesky factor of Q_PP (p ≤ n) */
    double *c;           /* cap: Vᵀw */
    double *lam;         /* cap: multipliers */
    double *y;           /* cap: readings of the working set, Qλ + c */
    double *z;           /* cap: scratch of the free solve */
    size_t *P;           /* cap: working-set positions of the free readings */
    unsigned char *inP, *blocked; /* cap: in P; skipped for this dual solve */
} wset;

/* Frees the arrays of s. */
static void wset_free(wset *s)
{
    free(s->j), free(s->V), free(s->Q), free(s->R), free(s->c), free(s->lam), free(s->y);
    free(s->z), free(s->P), free(s->inP), free(s->blocked);
    size_t n = s->n;
    memset(s, 0, sizeof *s);
    s->n = n;
}

/* Makes room for `need` readings; 0 on out of memory (s unchanged then). */
static int wset_reserve(wset *s, size_t need)
{
    if (need <= s->cap) return 1;
    size_t cap = s->cap ? s->cap : 64;
    while (cap < need) cap += cap / 2; /* Q is cap²: grow by half */
    wset t = {.n = s->n, .k = s->k, .p = s->p, .cap = cap};
    t.j = malloc(cap * sizeof *t.j), t.P = malloc(cap * sizeof *t.P);
    t.V = malloc(s->n * cap * sizeof *t.V), t.Q = malloc(cap * cap * sizeof *t.Q);
    t.R = s->R ? s->R : malloc(s->n * s->n * sizeof *t.R), t.c = malloc(cap * sizeof *t.c);
    t.lam = malloc(cap * sizeof *t.lam), t.y = malloc(cap * sizeof *t.y);
    t.z = malloc(cap * sizeof *t.z), t.inP = malloc(cap), t.blocked = malloc(cap);
    if (!t.j || !t.P || !t.V || !t.Q || !t.R || !t.c || !t.lam || !t.y || !t.z || !t.inP ||
        !t.blocked) {
        if (t.R == s->R) t.R = NULL; /* still s's */
        wset_free(&t);
        return 0;
    }
    size_t k = s->k;
    if (k) {
        memcpy(t.j, s->j, k * sizeof *t.j), memcpy(t.V, s->V, s->n * k * sizeof *t.V);
        for (size_t b = 0; b < k; b++) memcpy(t.Q + b * cap, s->Q + b * s->cap, k * sizeof *t.Q);
        memcpy(t.c, s->c, k * sizeof *t.c), memcpy(t.lam, s->lam, k * sizeof *t.lam);
        memcpy(t.y, s->y, k * sizeof *t.y), memcpy(t.P, s->P, s->p * sizeof *t.P);
        memcpy(t.inP, s->inP, k);
    }
    s->R = NULL; /* moved to t */
    wset_free(s);
    *s = t;
    return 1;
}

/* Appends the m readings add[] to s: their rows, v = U⁻ᵀa, Q's new rows and columns, c.
 * New readings start with λ = 0 outside P.  0 on out of memory. */
static int wset_add(wset *s, const tw_nnqp_reader *rd, const double *U, const double *w,
                    const size_t *add, size_t m)
{
    if (!wset_reserve(s, s->k + m)) return 0;
    size_t n = s->n, k = s->k, ld = s->cap;
    double *Vn = s->V + k * n;
    for (size_t i = 0; i < m; i++) rd->row(rd->ctx, add[i], Vn + i * n);
    cblas_dtrsm(CblasColMajor, CblasLeft, CblasUpper, CblasTrans, CblasNonUnit, (int)n, (int)m,
                1.0, U, (int)n, Vn, (int)n);
    /* Q[0..k+m, k..k+m) = Vᵀ V_new, and the mirrored rows */
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, (int)(k + m), (int)m, (int)n, 1.0, s->V,
                (int)n, Vn, (int)n, 0.0, s->Q + k * ld, (int)ld);
    for (size_t b = k; b < k + m; b++)
        for (size_t a = 0; a < k; a++) s->Q[a * ld + b] = s->Q[b * ld + a];
    cblas_dgemv(CblasColMajor, CblasTrans, (int)n, (int)m, 1.0, Vn, (int)n, w, 1, 0.0, s->c + k, 1);
    for (size_t i = 0; i < m; i++) {
        s->j[k + i] = add[i];
        s->lam[k + i] = 0;
        s->inP[k + i] = 0;
    }
    s->k = k + m;
    return 1;
}

/* Drops the readings of s outside P that read above tol (keeps the order; R stays valid). */
static void wset_prune(wset *s, double tol)
{
    size_t n = s->n, ld = s->cap, k = 0;
    size_t *map = malloc(s->k * sizeof *map);
    if (!map) return; /* pruning is an economy only */
    for (size_t i = 0; i < s->k; i++) map[i] = s->inP[i] || s->y[i] <= tol ? k++ : SIZE_MAX;
    for (size_t ib = 0, b = 0; ib < s->k; ib++) {
        if (map[ib] == SIZE_MAX) continue;
        s->j[b] = s->j[ib], s->c[b] = s->c[ib], s->lam[b] = s->lam[ib];
        s->y[b] = s->y[ib], s->inP[b] = s->inP[ib];
        if (b != ib) memcpy(s->V + b * n, s->V + ib * n, n * sizeof *s->V);
        for (size_t ia = 0, a = 0; ia < s->k; ia++)
            if (map[ia] != SIZE_MAX) s->Q[b * ld + a++] = s->Q[ib * ld + ia];
        b++;
    }
    for (size_t a = 0; a < s->p; a++) s->P[a] = map[s->P[a]];
    s->k = k;
    free(map);
}

/* Adds working-set reading i to P, extending R.  0 when its column is dependent on P's to
 * rounding (then nothing changes). */
static int chol_add(wset *s, size_t i)
{
    size_t p = s->p, ld = s->cap, n = s->n;
    if (p == n) return 0; /* P spans the space of v already */
    double *col = s->R + p * n, d = s->Q[i * ld + i];
    for (size_t a = 0; a < p; a++) col[a] = s->Q[i * ld + s->P[a]];
    if (p) cblas_dtrsv(CblasColMajor, CblasUpper, CblasTrans, CblasNonUnit, (int)p, s->R, (int)n, col, 1);
    for (size_t a = 0; a < p; a++) d -= col[a] * col[a];
    if (!(d > 1e-13 * s->Q[i * ld + i])) return 0;
    col[p] = sqrt(d);
    s->P[p] = i, s->inP[i] = 1, s->p = p + 1;
    return 1;
}

/* Removes P[t] from P: drops R's column t and restores the triangle by Givens rotations. */
static void chol_del(wset *s, size_t t)
{
    size_t p = s->p, ld = s->n; /* R is n × n: P's columns are independent in Rⁿ */
    double *R = s->R;
    s->inP[s->P[t]] = 0, s->lam[s->P[t]] = 0;
    for (size_t b = t; b + 1 < p; b++) {
        memcpy(R + b * ld, R + (b + 1) * ld, (b + 2) * sizeof *R);
        s->P[b] = s->P[b + 1];
    }
    for (size_t b = t; b + 1 < p; b++) {
        double x = R[b * ld + b], y = R[b * ld + b + 1], h = hypot(x, y), cs = x / h, sn = y / h;
        for (size_t col = b; col + 1 < p; col++) {
            double u = R[col * ld + b], v = R[col * ld + b + 1];
            R[col * ld + b] = cs * u + sn * v, R[col * ld + b + 1] = cs * v - sn * u;
        }
    }
    s->p = p - 1;
}

/* y = Qλ + c over the working set. */
static void readings_y(wset *s)
{
    memcpy(s->y, s->c, s->k * sizeof *s->y);
    for (size_t a = 0; a < s->p; a++)
        cblas_daxpy((int)s->k, s->lam[s->P[a]], s->Q + s->P[a] * s->cap, 1, s->y, 1);
}

/* The dual on the working set by Lawson and Hanson's active-set method (file header): from
 * the current P and λ, adds the most negative reading, solves Q_PP z = −c_P, steps back to the
 * boundary while some z ≤ 0, repeats until no reading is below −tol.  1 on convergence, 0
 * when the steps exceed their bound. */
static int lh(wset *s, double tol, unsigned *pivots)
{
    size_t ld = s->n; /* R's */
    memset(s->blocked, 0, s->k);
    readings_y(s);
    for (size_t step = 0; step < 10 * s->k + 1000; step++) {
        size_t jm = SIZE_MAX;
        for (size_t i = 0; i < s->k; i++)
            if (!s->inP[i] && !s->blocked[i] && s->y[i] < -tol && (jm == SIZE_MAX || s->y[i] < s->y[jm]))
                jm = i;
        if (jm == SIZE_MAX) return 1;
        if (!chol_add(s, jm)) {
            s->blocked[jm] = 1;
            continue;
        }
        ++*pivots;
        for (int first = 1;; first = 0) {
            size_t p = s->p;
            for (size_t a = 0; a < p; a++) s->z[a] = -s->c[s->P[a]];
            cblas_dtrsv(CblasColMajor, CblasUpper, CblasTrans, CblasNonUnit, (int)p, s->R, (int)ld, s->z, 1);
            cblas_dtrsv(CblasColMajor, CblasUpper, CblasNoTrans, CblasNonUnit, (int)p, s->R, (int)ld, s->z, 1);
            if (first && !(s->z[p - 1] > 0)) { /* rounding: the new reading does not enter */
                chol_del(s, p - 1);
                s->blocked[jm] = 1;
                break;
            }
            double alpha = 1;
            size_t at = SIZE_MAX;
            for (size_t a = 0; a < p; a++)
                if (s->z[a] <= 0) {
                    double l = s->lam[s->P[a]], t = l / (l - s->z[a]);
                    if (t < alpha) alpha = t, at = a;
                }
            if (at == SIZE_MAX) {
                for (size_t a = 0; a < p; a++) s->lam[s->P[a]] = s->z[a];
                break;
            }
            for (size_t a = 0; a < p; a++) {
                double *l = &s->lam[s->P[a]];
                *l += alpha * (s->z[a] - *l);
            }
            s->lam[s->P[at]] = 0;
            for (size_t a = p; a-- > 0;)
                if (s->lam[s->P[a]] <= 0) chol_del(s, a);
        }
        readings_y(s);
    }
    return 0;
}

/* Carries the working set of the previous channel over to the channel of w: Q, V and the
 * factor R do not depend on the channel, only c = Vᵀw does.  c is recomputed, λ_P is solved
 * afresh on P, and while some of it is ≤ 0 those readings leave P (λ = 0) and P is solved
 * again; the result is a state Lawson and Hanson's method starts from (λ_P > 0, the minimiser
 * on P, λ = 0 elsewhere), the empty P at worst.  y is brought up to date. */
static void wset_warm(wset *s, const double *w)
{
    size_t ld = s->n;
    cblas_dgemv(CblasColMajor, CblasTrans, (int)s->n, (int)s->k, 1.0, s->V, (int)s->n, w, 1, 0.0,
                s->c, 1);
    memset(s->lam, 0, s->k * sizeof *s->lam);
    while (s->p) {
        size_t p = s->p, neg = 0;
        for (size_t a = 0; a < p; a++) s->z[a] = -s->c[s->P[a]];
        cblas_dtrsv(CblasColMajor, CblasUpper, CblasTrans, CblasNonUnit, (int)p, s->R, (int)ld, s->z, 1);
        cblas_dtrsv(CblasColMajor, CblasUpper, CblasNoTrans, CblasNonUnit, (int)p, s->R, (int)ld, s->z, 1);
        for (size_t a = p; a-- > 0;)
            if (!(s->z[a] > 0)) chol_del(s, a), neg++;
        if (!neg) {
            for (size_t a = 0; a < p; a++) s->lam[s->P[a]] = s->z[a];
            break;
        }
    }
    readings_y(s);
}

/* x = U⁻¹(w + Vλ). */
static void primal(const wset *s, const double *U, const double *w, double *x)
{
    memcpy(x, w, s->n * sizeof *x);
    for (size_t i = 0; i < s->k; i++)
        if (s->lam[i] != 0) cblas_daxpy((int)s->n, s->lam[i], s->V + i * s->n, 1, x, 1);
    cblas_dtrsv(CblasColMajor, CblasUpper, CblasNoTrans, CblasNonUnit, (int)s->n, U, (int)s->n, x, 1);
}

/* The readings to add: per group the most negative reading below −tol not in J (inJ), the
 * groups' picks sorted most negative first, at most cap of them.  Returns their count. */
typedef struct pick { double v; size_t j; } pick;
static int pick_cmp(const void *a, const void *b)
{
    double x = ((const pick *)a)->v, y = ((const pick *)b)->v;
    return (x > y) - (x < y);
}
static size_t violators(const tw_nnqp_reader *rd, const double *r, const unsigned char *inJ,
                        double tol, size_t *best, pick *pk, size_t cap, size_t *add)
{
    size_t G = rd->groups ? rd->groups : rd->rows, np = 0;
    for (size_t q = 0; q < G; q++) best[q] = SIZE_MAX;
    for (size_t j = 0; j < rd->rows; j++) {
        if (inJ[j] || !(r[j] < -tol)) continue;
        size_t q = rd->groups ? rd->group(rd->ctx, j) : j;
        if (best[q] == SIZE_MAX || r[j] < r[best[q]]) best[q] = j;
    }
    for (size_t q = 0; q < G; q++)
        if (best[q] != SIZE_MAX) pk[np++] = (pick){r[best[q]], best[q]};
    qsort(pk, np, sizeof *pk, pick_cmp);
    if (np > cap) np = cap;
    for (size_t i = 0; i < np; i++) add[i] = pk[i].j;
    return np;
}

tw_result tw_nnqp_solve(size_t n, const double *H, const double *g, const tw_nnqp_reader *rd,
                        double *x, tw_nnqp_stats *st, tw_error *err)
{
    tw_nnqp_stats dummy = {0};
    double *lam_out = st ? st->lambda : NULL;
    if (!st) st = &dummy;
    *st = (tw_nnqp_stats){.tol = TW_NNQP_TOL, .lambda = lam_out};
    if (n == 0) return TW_OK;
    double tr = 0;
    for (size_t a = 0; a < n; a++) {
        if (!(H[a * n + a] >= 0) || !isfinite(H[a * n + a]))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "nnqp: H[%zu,%zu] = %g is not a "
                                "finite non-negative diagonal entry", a, a, H[a * n + a]);
        tr += H[a * n + a];
    }
    if (!(tr > 0))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "nnqp: H has no positive diagonal entry");
    size_t G = rd->groups ? rd->groups : rd->rows, addcap = n / 2 > 16 ? n / 2 : 16;
    size_t hold = rd->hold ? rd->hold : 3 * n + 64;
    double *U = malloc(n * n * sizeof *U), *w = malloc(n * sizeof *w),
           *xc = malloc(n * sizeof *xc), *r = malloc((rd->rows + 1) * sizeof *r);
    size_t *best = malloc((G + 1) * sizeof *best), *add = malloc(addcap * sizeof *add);
    pick *pk = malloc((G + 1) * sizeof *pk);
    unsigned char *inJ = calloc(rd->rows + 1, 1);
    wset s = {.n = n};
    tw_result res = TW_OK;
    if (!U || !w || !xc || !r || !best || !add || !pk || !inJ) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "nnqp: out of memory (%zu unknowns, "
                           "%zu readings)", n, rd->rows);
        goto done;
    }
    /* H = UᵀU, with a ridge when H is singular to rounding */
    for (double ridge = 0;; ridge = ridge ? ridge * 1e3 : 1e-12) {
        memcpy(U, H, n * n * sizeof *U);
        for (size_t a = 0; a < n; a++) U[a * n + a] += ridge * tr / (double)n;
        if (LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'U', (lapack_int)n, U, (lapack_int)n) == 0) break;
        if (ridge >= 1e-6) {
            res = tw_error_set(err, TW_ERR_NUMERICAL, "nnqp: H is not positive definite even "
                               "with a ridge of %g of its mean diagonal", ridge);
            goto done;
        }
        st->ridge = 1;
    }
    if (lam_out) memset(lam_out, 0, 3 * rd->rows * sizeof *lam_out);
    for (int c = 0; c < 3; c++) {
        for (size_t a = 0; a < n; a++) w[a] = g[3 * a + c];
        cblas_dtrsv(CblasColMajor, CblasUpper, CblasTrans, CblasNonUnit, (int)n, U, (int)n, w, 1);
        int conv = 0;
        double scale = 0, scale0 = 0, tol = 0;
        if (c > 0) { /* the unconstrained light's scale, then the last channel's working set */
            memcpy(xc, w, n * sizeof *xc);
            cblas_dtrsv(CblasColMajor, CblasUpper, CblasNoTrans, CblasNonUnit, (int)n, U, (int)n, xc, 1);
            rd->apply(rd->ctx, xc, r);
            for (size_t j = 0; j < rd->rows; j++) scale0 = fmax(scale0, fabs(r[j]));
            wset_warm(&s, w);
        }
        for (unsigned round = 0; round < NNQP_MAX_ROUNDS; round++) {
            st->rounds++;
            primal(&s, U, w, xc);
            rd->apply(rd->ctx, xc, r);
            scale = 0;
            for (size_t j = 0; j < rd->rows; j++) scale = fmax(scale, fabs(r[j]));
            if (round == 0 && c == 0) scale0 = scale; /* the unconstrained light's */
            tol = TW_NNQP_TOL * fmax(scale, 1e-3 * scale0);
            if (s.k > hold) {
                for (size_t i = 0; i < s.k; i++) inJ[s.j[i]] = 0;
                wset_prune(&s, tol);
                for (size_t i = 0; i < s.k; i++) inJ[s.j[i]] = 1;
            }
            if (round == 0 && s.k > 0) { /* a carried-over working set: solved first, as the
                                            * stop rule takes J's readings as the last lh left them */
                if (!lh(&s, tol, &st->pivots)) {
                    res = tw_error_set(err, TW_ERR_NUMERICAL, "nnqp: the dual solve on %zu "
                                       "readings did not converge (channel %d)", s.k, c);
                    goto done;
                }
                continue;
            }
            size_t m = violators(rd, r, inJ, tol, best, pk, addcap, add);
            if (m == 0) {
                conv = 1;
                break;
            }
            if (!wset_add(&s, rd, U, w, add, m)) {
                res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "nnqp: out of memory for a "
                                   "working set of %zu readings", s.k + m);
                goto done;
            }
            for (size_t i = 0; i < m; i++) inJ[add[i]] = 1;
            if (s.k > st->working) st->working = s.k;
            if (!lh(&s, tol, &st->pivots)) {
                res = tw_error_set(err, TW_ERR_NUMERICAL, "nnqp: the dual solve on %zu readings "
                                   "did not converge (channel %d)", s.k, c);
                goto done;
            }
        }
        double viol = 0;
        for (size_t j = 0; j < rd->rows; j++) viol = fmax(viol, -r[j]);
        double sref = fmax(scale, 1e-3 * scale0);
        st->violation = fmax(st->violation, sref > 0 ? viol / sref : 0);
        st->scale = fmax(st->scale, scale);
        for (size_t i = 0; i < s.k; i++) {
            st->active += s.lam[i] > 0;
            if (lam_out) lam_out[3 * s.j[i] + c] = s.lam[i];
        }
        for (size_t a = 0; a < n; a++) x[3 * a + c] = xc[a];
        if (!conv) {
            res = tw_error_set(err, TW_ERR_NUMERICAL, "nnqp: %u rounds did not make every reading "
                               ">= -%g (channel %d, %zu held)", NNQP_MAX_ROUNDS, tol, c, s.k);
            goto done;
        }
    }
done:
    wset_free(&s);
    free(U), free(w), free(xc), free(r), free(best), free(add), free(pk), free(inJ);
    return res;
}
