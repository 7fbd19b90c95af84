/* connection.c — three-term connection coefficients Λ(l, m) from the refinement eigenproblem
 * (see connection_internal.h for the equations).
 *
 * Method: enumerate S = {(l, m): the supports [0,N1−1], [l, l+N2−1], [m, m+N3−1] share an
 * interval}; collapse the mask triple into w(d1, d2) = √2 Σ_a h1_a h2_{a+d1} h3_{a+d2}, so
 * that (TΛ)(l, m) = Σ_{d1,d2} w(d1,d2) Λ(2l+d1, 2m+d2); build A = T − I densely; replace the
 * first row by the normalization Σ Λ = 1 (the columns of T − I sum to zero, so that row is
 * redundant); LU-factor (dgetrf), estimate the condition (dgecon) and solve (dgetrs).  A
 * singular or near-singular A means eigenvalue 1 is not simple, which we refuse.  The size
 * is |S| ≈ 3N²/4 (4,447 for db20); when slots 2 and 3 share a mask, Λ(l,m) = Λ(m,l) halves
 * the unknowns (2,262 for db20: an eighth of the LU work, ~0.4 s).  The eigen-residual is
 * computed over all of S from the masks, independently of the reduced system. */
#include <lapacke.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* OpenBLAS (linked explicitly, Makefile LIBS_LAPACK): its threaded LU rounds differently
 * from its serial one, so the factorization below pins it to one thread. */
extern void openblas_set_num_threads(int num_threads);

#include "format/common/error_internal.h"
#include "precompute/tensor/connection_internal.h"

/* Returns 1 when (l, m) lies in S for lengths n1, n2, n3, else 0. */
static int cc3_in_support(long l, long m, long n1, long n2, long n3)
{
    /* open-interval overlap of [0,n1-1], [l,l+n2-1], [m,m+n3-1] */
    long lo = 0, hi = n1 - 1;
    if (l > lo) lo = l;
    if (m > lo) lo = m;
    if (l + n2 - 1 < hi) hi = l + n2 - 1;
    if (m + n3 - 1 < hi) hi = m + n3 - 1;
    return lo < hi;
}

/* Checks one mask: length >= 2, finite, sum √2 to 1e-10; returns TW_OK or fills err. */
static tw_result cc3_check_mask(const double *h, size_t n, int slot, tw_error *err)
{
    if (!h || n < 2 || n > 4096)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "connection coefficients: mask %d has length %zu (need 2..4096)",
                            slot, n);
    double s = 0.0;
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(h[i]))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                "connection coefficients: mask %d coefficient %zu is not finite",
                                slot, i);
        s += h[i];
    }
    if (fabs(s - sqrt(2.0)) > 1e-10)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "connection coefficients: mask %d sums to %.17g, not sqrt(2)", slot,
                            s);
    return TW_OK;
}

/* Solves the eigenproblem; see header. */
tw_result tw_cc3_compute(const double *h1, size_t n1, const double *h2, size_t n2,
                         const double *h3, size_t n3, tw_cc3 *out, tw_error *err)
{
    tw_result r;
    if (!out) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "connection coefficients: out is NULL");
    memset(out, 0, sizeof *out);
    if ((r = cc3_check_mask(h1, n1, 1, err)) || (r = cc3_check_mask(h2, n2, 2, err)) ||
        (r = cc3_check_mask(h3, n3, 3, err)))
        return r;
    long N1 = (long)n1, N2 = (long)n2, N3 = (long)n3;
    long lmin = -(N2 - 2), lmax = N1 - 2, mmin = -(N3 - 2), mmax = N1 - 2;
    long nl = lmax - lmin + 1, nm = mmax - mmin + 1;
    /* index map box -> unknown number (or -1) */
    long *map = malloc((size_t)(nl * nm) * sizeof *map);
    long d1min = -(N1 - 1), d1n = N1 + N2 - 1, d2min = -(N1 - 1), d2n = N1 + N3 - 1;
    double *w = calloc((size_t)(d1n * d2n), sizeof *w);
    if (!map || !w) {
        free(map);
        free(w);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "connection coefficients: out of memory");
    }
    /* slots 2 and 3 with one mask: Λ(l, m) = Λ(m, l), so only l <= m are unknowns */
    const int sym = n2 == n3 && !memcmp(h2, h3, n2 * sizeof *h2);
    size_t n = 0;
    for (long l = lmin; l <= lmax; l++)
        for (long m = mmin; m <= mmax; m++)
            map[(l - lmin) * nm + (m - mmin)] =
                (cc3_in_support(l, m, N1, N2, N3) && (!sym || l <= m)) ? (long)n++ : -1;
    if (sym) /* (l, m) with l > m share the unknown of (m, l) */
        for (long l = lmin; l <= lmax; l++)
            for (long m = mmin; m < l && m <= mmax; m++)
                if (cc3_in_support(l, m, N1, N2, N3))
                    map[(l - lmin) * nm + (m - mmin)] = map[(m - lmin) * nm + (l - mmin)];
    const double s2 = sqrt(2.0);
    for (long a = 0; a < N1; a++)
        for (long b = 0; b < N2; b++)
            for (long c = 0; c < N3; c++)
                w[(b - a - d1min) * d2n + (c - a - d2min)] += s2 * h1[a] * h2[b] * h3[c];
    double *A = calloc(n * n, sizeof *A);
    double *x = calloc(n, sizeof *x);
    lapack_int *piv = malloc(n * sizeof *piv);
    double *val = calloc((size_t)(nl * nm), sizeof *val);
    if (!A || !x || !piv || !val) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                         "connection coefficients: out of memory for %zu unknowns", n);
        goto done;
    }
    /* A = T − I on the unknowns (rows: canonical (l, m) only) */
    for (long l = lmin; l <= lmax; l++)
        for (long m = mmin; m <= mmax; m++) {
            if (sym && l > m) continue;
            long row = map[(l - lmin) * nm + (m - mmin)];
            if (row < 0) continue;
            for (long d1 = 0; d1 < d1n; d1++) {
                long lp = 2 * l + d1 + d1min;
                if (lp < lmin || lp > lmax) continue;
                for (long d2 = 0; d2 < d2n; d2++) {
                    long mp = 2 * m + d2 + d2min;
                    if (mp < mmin || mp > mmax) continue;
                    long col = map[(lp - lmin) * nm + (mp - mmin)];
                    if (col < 0) continue;
                    A[(size_t)row * n + (size_t)col] += w[d1 * d2n + d2];
                }
            }
            A[(size_t)row * n + (size_t)row] -= 1.0;
        }
    /* normalization row Σ_{l,m} Λ = 1 replaces row 0: the rows, weighted by how many
     * (l, m) each stands for, sum to zero (1ᵀ(T − I) = 0), so row 0 is redundant */
    for (size_t j = 0; j < n; j++) A[j] = 0.0;
    for (long l = lmin; l <= lmax; l++)
        for (long m = mmin; m <= mmax; m++) {
            long col = map[(l - lmin) * nm + (m - mmin)];
            if (col >= 0) A[col] += 1.0;
        }
    x[0] = 1.0;
    double anorm = LAPACKE_dlange(LAPACK_ROW_MAJOR, '1', (lapack_int)n, (lapack_int)n, A,
                                  (lapack_int)n);
    /* one BLAS thread: the tensor must not depend on the machine's core count or on
     * OPENBLAS_NUM_THREADS (measured: coif2 L3 values moved by 4e-15 with 2 threads) */
    openblas_set_num_threads(1);
    lapack_int info = LAPACKE_dgetrf(LAPACK_ROW_MAJOR, (lapack_int)n, (lapack_int)n, A,
                                     (lapack_int)n, piv);
    if (info < 0) {
        r = tw_error_set(err, TW_ERR_INTERNAL, "connection coefficients: dgetrf argument %d",
                         (int)-info);
        goto done;
    }
    double rcond = 0.0;
    if (info == 0 &&
        LAPACKE_dgecon(LAPACK_ROW_MAJOR, '1', (lapack_int)n, A, (lapack_int)n, anorm, &rcond) != 0)
        rcond = 0.0;
    out->rcond = rcond;
    if (info > 0 || !(rcond >= TW_CC3_MIN_RCOND)) {
        r = tw_error_set(err, TW_ERR_NUMERICAL,
                         "connection coefficients: eigenvalue 1 of the refinement operator is "
                         "not simple (%zu unknowns, reciprocal condition %.3g < %.1g)",
                         n, rcond, TW_CC3_MIN_RCOND);
        goto done;
    }
    LAPACKE_dgetrs(LAPACK_ROW_MAJOR, 'N', (lapack_int)n, 1, A, (lapack_int)n, piv, x, 1);
    for (long i = 0; i < nl * nm; i++)
        if (map[i] >= 0) val[i] = x[map[i]];
    /* residual ‖TΛ − Λ‖∞ over every (l, m) of S, from the mask triple directly */
    double res = 0.0;
    for (long l = lmin; l <= lmax; l++)
        for (long m = mmin; m <= mmax; m++) {
            if (map[(l - lmin) * nm + (m - mmin)] < 0) continue;
            double t = -val[(l - lmin) * nm + (m - mmin)];
            for (long d1 = 0; d1 < d1n; d1++) {
                long lp = 2 * l + d1 + d1min;
                if (lp < lmin || lp > lmax) continue;
                for (long d2 = 0; d2 < d2n; d2++) {
                    long mp = 2 * m + d2 + d2min;
                    if (mp < mmin || mp > mmax) continue;
                    t += w[d1 * d2n + d2] * val[(lp - lmin) * nm + (mp - mmin)];
                }
            }
            if (!(fabs(t) <= res)) res = fabs(t);
        }
    out->residual = res;
    if (!(res <= TW_CC3_MAX_RESIDUAL)) {
        r = tw_error_set(err, TW_ERR_NUMERICAL,
                         "connection coefficients: eigen-residual |T L - L| = %.3g exceeds %.1g "
                         "(%zu unknowns, reciprocal condition %.3g)",
                         res, TW_CC3_MAX_RESIDUAL, n, rcond);
        goto done;
    }

    out->lmin = lmin;
    out->lmax = lmax;
    out->mmin = mmin;
    out->mmax = mmax;
    out->nm = nm;
    out->unknowns = n;
    out->value = val;
    val = NULL;
    r = TW_OK;
done:
    free(map);
    free(w);
    free(A);
    free(x);
    free(piv);
    free(val);
    if (r != TW_OK) {
        double keep_rc = out->rcond, keep_res = out->residual;
        memset(out, 0, sizeof *out);
        out->rcond = keep_rc;
        out->residual = keep_res;
    }
    return r;
}

/* Computes Λ at the dyadic offsets (k2, k3)/2^R from the integer table; see header.
 *
 * Write τ = T + p/2^R with integer T and 0 <= p < 2^R.  Level r of the recursion holds
 * G_r(A, B) = Λ(A + p_r/2^R, B + q_r/2^R) with p_r = 2^r p mod 2^R; one refinement step maps
 * level r + 1 to level r through G_r(A, B) = Σ w(d1, d2) G_{r+1}(2A + d1 + ca, 2B + d2 + cb)
 * (ca = 1 when 2 p_r >= 2^R, the integer part of 2 p_r / 2^R).  The first level whose pair is
 * (0, 0) is the integer table, so at most R steps are taken.  Every level lives on the box
 * A in [−(N2−1), N1−1], B in [−(N3−1), N1−1]: a + fraction overlaps [0, N1−1] with
 * [a, a+N2−1] only for −(N2−1) <= A <= N1−2 at a nonzero fraction (one index more on the
 * left than the integer range −(N2−2)..N1−2), so the box holds every nonzero with a margin. */
tw_result tw_cc3_shift(const double *h1, size_t n1, const double *h2, size_t n2,
                       const double *h3, size_t n3, const tw_cc3 *base, long k2, long k3,
                       unsigned R, tw_cc3 *out, tw_error *err)
{
    tw_result r;
    if (!out) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "connection shift: out is NULL");
    memset(out, 0, sizeof *out);
    if (!base || !base->value)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "connection shift: no integer table");
    if (R > TW_CC3_MAX_DEPTH)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "connection shift: depth %u exceeds %d", R, TW_CC3_MAX_DEPTH);
    if ((r = cc3_check_mask(h1, n1, 1, err)) || (r = cc3_check_mask(h2, n2, 2, err)) ||
        (r = cc3_check_mask(h3, n3, 3, err)))
        return r;
    const long one = 1L << R, mask = one - 1;
    if (k2 <= -(1L << 40) || k2 >= (1L << 40) || k3 <= -(1L << 40) || k3 >= (1L << 40))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "connection shift: offsets (%ld, %ld)/2^%u out of range", k2, k3, R);
    long N1 = (long)n1, N2 = (long)n2, N3 = (long)n3;
    long amin = -(N2 - 1), na = N1 + N2 - 1, bmin = -(N3 - 1), nb = N1 + N3 - 1;
    long d1min = -(N1 - 1), d1n = N1 + N2 - 1, d2min = -(N1 - 1), d2n = N1 + N3 - 1;
    long p0 = k2 & mask, q0 = k3 & mask; /* two's complement: k mod 2^R in [0, 2^R) */
    long T2 = (k2 - p0) / one, T3 = (k3 - q0) / one;
    long fp[TW_CC3_MAX_DEPTH + 1], fq[TW_CC3_MAX_DEPTH + 1];
    unsigned rmax = 0;
    fp[0] = p0, fq[0] = q0;
    while (fp[rmax] || fq[rmax]) {
        fp[rmax + 1] = (2 * fp[rmax]) & mask;
        fq[rmax + 1] = (2 * fq[rmax]) & mask;
        rmax++;
    }
    double *cur = malloc((size_t)(na * nb) * sizeof *cur);
    double *nxt = malloc((size_t)(na * nb) * sizeof *nxt);
    double *w = calloc((size_t)(d1n * d2n), sizeof *w);
    if (!cur || !nxt || !w) {
        free(cur), free(nxt), free(w);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "connection shift: out of memory");
    }
    const double s2 = sqrt(2.0);
    for (long a = 0; a < N1; a++)
        for (long b = 0; b < N2; b++)
            for (long c = 0; c < N3; c++)
                w[(b - a - d1min) * d2n + (c - a - d2min)] += s2 * h1[a] * h2[b] * h3[c];
    for (long A = 0; A < na; A++)
        for (long B = 0; B < nb; B++) cur[A * nb + B] = tw_cc3_get(base, A + amin, B + bmin);
    for (unsigned lev = rmax; lev-- > 0;) {
        long ca = (2 * fp[lev]) >= one, cb = (2 * fq[lev]) >= one;
        for (long A = 0; A < na; A++)
            for (long B = 0; B < nb; B++) {
                double acc = 0.0;
                for (long d1 = 0; d1 < d1n; d1++) {
                    /* source index 2a + d1 + ca in box coordinates */
                    long Ap = 2 * (A + amin) + d1 + d1min + ca - amin;
                    if (Ap < 0 || Ap >= na) continue;
                    const double *row = cur + Ap * nb, *wr = w + d1 * d2n;
                    for (long d2 = 0; d2 < d2n; d2++) {
                        long Bp = 2 * (B + bmin) + d2 + d2min + cb - bmin;
                        if (Bp < 0 || Bp >= nb) continue;
                        acc += wr[d2] * row[Bp];
                    }
                }
                nxt[A * nb + B] = acc;
            }
        double *t = cur;
        cur = nxt;
        nxt = t;
    }
    free(nxt);
    free(w);
    double sum = 0.0;
    for (long i = 0; i < na * nb; i++) sum += cur[i];
    out->lmin = amin - T2;
    out->lmax = amin + na - 1 - T2;
    out->mmin = bmin - T3;
    out->mmax = bmin + nb - 1 - T3;
    out->nm = nb;
    out->unknowns = base->unknowns;
    out->rcond = base->rcond;
    out->residual = fmax(base->residual, fabs(sum - 1.0));
    out->tau2 = ldexp((double)k2, -(int)R);
    out->tau3 = ldexp((double)k3, -(int)R);
    out->value = cur;
    return TW_OK;
}

/* Returns Λ(l, m) or 0 outside the box. */
double tw_cc3_get(const tw_cc3 *c, long l, long m)
{
    if (!c->value || l < c->lmin || l > c->lmax || m < c->mmin || m > c->mmax) return 0.0;
    return c->value[(l - c->lmin) * c->nm + (m - c->mmin)];
}

/* Frees and zeroes. */
void tw_cc3_free(tw_cc3 *c)
{
    if (!c) return;
    free(c->value);
    memset(c, 0, sizeof *c);
}
