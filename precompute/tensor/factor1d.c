/* factor1d.c — the dense, exact 1D factor tensor of a family triple (factor_internal.h).
 *
 * Cost: Q_L has 8^L entries built from an n×n wrap-around table; the analysis along the
 * three axes costs about (n² + nF + F²)·2·n·N flops — 0.1–0.5 s at L = 7 for the
 * filters up to coif3 on one core.  Every output value is computed by one thread with a
 * fixed summation order, so the result does not depend on the thread count. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "precompute/tensor/factor_internal.h"

/* Computes output o of one periodized analysis step (PyWavelets 'periodization'):
 * cA[o] = Σ_j dec_lo[j] a[(N/2 + 2o − j) mod n], cD likewise with dec_hi, where
 * dec_lo[j] = h[N−1−j] and dec_hi[j] = (−1)^(N−1−j) h[j]. */
static inline void frame_one(const double *h, size_t N, const double *a, size_t n, size_t o,
                             double *lo, double *hi)
{
    double sl = 0.0, sh = 0.0;
    long top = (long)(N / 2 + 2 * o);
    if (top < (long)n && top - (long)(N - 1) >= 0) { /* no wrap */
        const double *p = a + top;
        for (size_t j = 0; j < N; j++) {
            double v = p[-(long)j];
            sl += h[N - 1 - j] * v;
            sh += (((N - 1 - j) & 1) ? -h[j] : h[j]) * v;
        }
    } else {
        for (size_t j = 0; j < N; j++) {
            long pos = (top - (long)j) % (long)n;
            if (pos < 0) pos += (long)n;
            double v = a[pos];
            sl += h[N - 1 - j] * v;
            sh += (((N - 1 - j) & 1) ? -h[j] : h[j]) * v;
        }
    }
    lo[o] = sl;
    hi[o] = sh;
}

/* The outputs o (cyclic, first … first + cnt − 1 of the nn/2 at this level) whose length-N
 * filter window meets an input whose nonzeros lie in the cyclic range [s0, s0 + ln) of nn:
 * o with 2o in [s0 − N/2, s0 + ln − 1 + N/2 − 1], or all of them when that covers the level. */
static void frame_outputs(size_t N, size_t nn, long s0, size_t ln, long *first, long *cnt)
{
    long half = (long)(nn / 2);
    if (ln >= nn) {
        *first = 0, *cnt = half;
        return;
    }
    long a0 = s0 - (long)(N / 2), a1 = s0 + (long)ln + (long)(N / 2) - 2;
    *first = (a0 >= 0) ? a0 / 2 : -((-a0 + 1) / 2);
    long last = (a1 >= 0) ? a1 / 2 : -((-a1 + 1) / 2);
    *cnt = last - *first + 1;
    if (*cnt >= half) *first = 0, *cnt = half;
}

/* Frames a vector with nonzeros in a cyclic range, recording the output ranges; see header. */
void tw_factor_frame_window(const tw_mask *m, unsigned L, const double *x, size_t start,
                            size_t len, double *out, tw_frame_range *rng)
{
    size_t N = m->n;
    const double *a = x;
    long s0 = (long)start;
    size_t ln = len;
    for (unsigned j = L; j >= 1; j--) {
        size_t nn = (size_t)1 << j, half = nn / 2;
        double *lo = out + tw_factor_index(j - 1, 0, 0);
        double *hi = out + tw_factor_index(j - 1, 1, 0);
        long first, cnt;
        frame_outputs(N, nn, s0, ln, &first, &cnt);
        for (long q = 0; q < cnt; q++) {
            long o = (first + q) % (long)half;
            if (o < 0) o += (long)half;
            frame_one(m->h, N, a, nn, (size_t)o, lo, hi);
        }
        s0 = ((first % (long)half) + (long)half) % (long)half;
        ln = (size_t)cnt;
        rng[j - 1].first = (size_t)s0;
        rng[j - 1].count = ln;
        a = lo;
    }
}

/* Multi-level analysis into the frame layout; see header. */
void tw_factor_frame(const tw_mask *m, unsigned L, const double *x, double *out)
{
    size_t n = (size_t)1 << L;
    tw_frame_range rng[TW_FACTOR_SPARSE_MAX_LEVEL];
    memset(out, 0, (2 * n - 2) * sizeof *out);
    tw_factor_frame_window(m, L, x, 0, n, out, rng);
}

/* Returns the smallest cyclic range [*start, *start + len) holding every nonzero of x[0..n)
 * (len 0 when x is all zero). */
static size_t nonzero_range(const double *x, size_t n, size_t *start)
{
    /* longest cyclic run of zeros; its complement is the range */
    size_t best = 0, best_end = 0, run = 0, first_run = 0;
    int seen = 0;
    for (size_t i = 0; i < n; i++) {
        if (x[i] == 0.0) {
            run++;
            if (run > best) best = run, best_end = i + 1;
        } else {
            if (!seen) first_run = run;
            seen = 1;
            run = 0;
        }
    }
    if (!seen) {
        *start = 0;
        return 0;
    }
    if (run + first_run > best) { /* wrap-around zero run */
        best = run + first_run;
        best_end = first_run;
    }
    *start = best_end % n;
    return n - best;
}

/* Frames the n = 2^L samples x with mask m into out[0..2n−2): only the cyclic range that holds
 * x's nonzeros is transformed, and an all-zero x gives zeros. */
static void frame_vector(const tw_mask *m, unsigned L, const double *x, double *out)
{
    size_t n = (size_t)1 << L, st, len = nonzero_range(x, n, &st);
    tw_frame_range rng[TW_FACTOR_SPARSE_MAX_LEVEL];
    memset(out, 0, (2 * n - 2) * sizeof *out);
    if (len) tw_factor_frame_window(m, L, x, st, len, out, rng);
}

/* Returns c_F; see header. */
double tw_mask_centre(const tw_mask *m)
{
    double s = 0.0;
    for (size_t k = 1; k < m->n; k++) s += (double)k * m->h[k];
    return s / sqrt(2.0) - 0.5;
}

/* Rounds the placement offsets; see header. */
double tw_placement_tau(const tw_mask m[3], long *k2, long *k3)
{
    double c[3], g = ldexp(1.0, TW_PLACE_DEPTH);
    for (int s = 0; s < 3; s++) c[s] = tw_mask_centre(&m[s]);
    /* identical masks give exactly equal c, so τ = 0 exactly for one family */
    double t2 = c[0] - c[1], t3 = c[0] - c[2];
    *k2 = lround(t2 * g);
    *k3 = lround(t3 * g);
    return fmax(fabs(t2 - (double)*k2 / g), fabs(t3 - (double)*k3 / g));
}

/* Computes the tensor at the centroid placement; see header. */
tw_result tw_factor1d_compute(const tw_mask m[3], unsigned L, unsigned threads,
                              tw_factor1d *out, tw_error *err)
{
    if (!out || !m) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "factor tensor: NULL argument");
    long k2, k3;
    double tau_err = tw_placement_tau(m, &k2, &k3);
    tw_result r = tw_factor1d_compute_placed(m, L, threads, k2, k3, out, err);
    if (r == TW_OK) out->tau_error = tau_err;
    return r;
}

/* Builds the wrap-around table; see header. */
tw_result tw_factor_q2(const tw_mask m[3], unsigned L, long k2, long k3, double **q2_out,
                       double *residual, double tau[2], tw_error *err)
{
    *q2_out = NULL;
    tw_cc3 cc;
    tw_result r = tw_cc3_compute(m[0].h, m[0].n, m[1].h, m[1].n, m[2].h, m[2].n, &cc, err);
    if (r != TW_OK) return r;
    /* placement: Λ at the offsets τ2, τ3 (the integer table when both are 0) */
    if (k2 || k3) {
        tw_cc3 sh;
        r = tw_cc3_shift(m[0].h, m[0].n, m[1].h, m[1].n, m[2].h, m[2].n, &cc, k2, k3,
                         TW_PLACE_DEPTH, &sh, err);
        tw_cc3_free(&cc);
        if (r != TW_OK) return r;
        cc = sh;
    }
    const size_t n = (size_t)1 << L;
    double *q2 = calloc(n * n, sizeof *q2);
    if (!q2) {
        tw_cc3_free(&cc);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "factor tensor: out of memory at L = %u", L);
    }
    /* q2[d1][d2] = 2^{L/2} Σ Λ(l, m) over l ≡ d1, m ≡ d2 (mod n) */
    const double scale = pow(2.0, 0.5 * L);
    for (long l = cc.lmin; l <= cc.lmax; l++)
        for (long mm = cc.mmin; mm <= cc.mmax; mm++) {
            double v = tw_cc3_get(&cc, l, mm);
            if (v == 0.0) continue;
            size_t d1 = (size_t)(((l % (long)n) + (long)n) % (long)n);
            size_t d2 = (size_t)(((mm % (long)n) + (long)n) % (long)n);
            q2[d1 * n + d2] += v;
        }
    for (size_t i = 0; i < n * n; i++) q2[i] *= scale;
    *residual = cc.residual;
    tau[0] = cc.tau2;
    tau[1] = cc.tau3;
    tw_cc3_free(&cc);
    *q2_out = q2;
    return TW_OK;
}

/* Computes the tensor at the given offsets; see header. */
tw_result tw_factor1d_compute_placed(const tw_mask m[3], unsigned L, unsigned threads, long k2,
                                     long k3, tw_factor1d *out, tw_error *err)
{
    if (!out || !m) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "factor tensor: NULL argument");
    memset(out, 0, sizeof *out);
    if (L < 1 || L > TW_FACTOR_MAX_LEVEL)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "factor tensor: levels %u outside 1..%d", L, TW_FACTOR_MAX_LEVEL);
    const size_t n = (size_t)1 << L, F = 2 * n - 2;
    double *q2 = NULL, *R1 = NULL, *R2 = NULL, *C = NULL;
    tw_result r = tw_factor_q2(m, L, k2, k3, &q2, &out->cc_residual, out->tau, err);
    if (r != TW_OK) return r;
    R1 = malloc(F * n * n * sizeof *R1);
    if (!R1) goto oom;
    if (threads < 1) threads = 1;
    int fail = 0; /* a worker's scratch allocation failed */
    /* axis 1: R1[f][y][z] = Σ_x W1[f][x] Q[x][y][z], Q[x][y][z] = q2[(y−x)][(z−x)] */
#pragma omp parallel num_threads(threads)
    {
        double *vec = malloc(n * sizeof *vec), *o = malloc(F * sizeof *o);
        int ok = vec && o;
        if (!ok) {
#pragma omp atomic write
            fail = 1;
        }
#pragma omp for schedule(static)
        for (size_t yz = 0; yz < n * n; yz++) {
            if (!ok) continue;
            size_t y = yz / n, z = yz % n;
            for (size_t x = 0, dy = y, dz = z; x < n; x++) { /* dy = (y − x) mod n, dz likewise */
                vec[x] = q2[dy * n + dz];
                dy = dy ? dy - 1 : n - 1;
                dz = dz ? dz - 1 : n - 1;
            }
            frame_vector(&m[0], L, vec, o);
            for (size_t f = 0; f < F; f++) R1[(f * n + y) * n + z] = o[f];
        }
        free(vec);
        free(o);
    }
    free(q2);
    q2 = NULL;
    R2 = fail ? NULL : malloc(F * F * n * sizeof *R2);
    if (!R2) goto oom;
    /* axis 2: R2[f][g][z] = Σ_y W2[g][y] R1[f][y][z] */
#pragma omp parallel num_threads(threads)
    {
        double *vec = malloc(n * sizeof *vec), *o = malloc(F * sizeof *o);
        int ok = vec && o;
        if (!ok) {
#pragma omp atomic write
            fail = 1;
        }
#pragma omp for schedule(static)
        for (size_t fz = 0; fz < F * n; fz++) {
            if (!ok) continue;
            size_t f = fz / n, z = fz % n;
            for (size_t y = 0; y < n; y++) vec[y] = R1[(f * n + y) * n + z];
            frame_vector(&m[1], L, vec, o);
            for (size_t g = 0; g < F; g++) R2[(f * F + g) * n + z] = o[g];
        }
        free(vec);
        free(o);
    }
    free(R1);
    R1 = NULL;
    C = fail ? NULL : malloc(F * F * F * sizeof *C);
    if (!C) goto oom;
    /* axis 3: C[f][g][h] = Σ_z W3[h][z] R2[f][g][z] (contiguous in and out) */
#pragma omp parallel for num_threads(threads) schedule(dynamic, 64)
    for (size_t fg = 0; fg < F * F; fg++) frame_vector(&m[2], L, R2 + fg * n, C + fg * F);
    free(R2);
    R2 = NULL;
    if (fail) goto oom;
    /* noise floor (two parallel passes; max and count are order-independent) */
    const size_t total = F * F * F;
    double mx = 0.0;
#pragma omp parallel for schedule(static) num_threads(threads) reduction(max : mx)
    for (size_t i = 0; i < total; i++)
        if (fabs(C[i]) > mx) mx = fabs(C[i]);
    double fl = TW_FACTOR_FLOOR * mx, mfl = 0.0;
    uint64_t cnt = 0;
#pragma omp parallel for schedule(static) num_threads(threads) reduction(max : mfl) reduction(+ : cnt)
    for (size_t i = 0; i < total; i++) {
        double a = fabs(C[i]);
        if (a <= fl) {
            if (a > 0.0) {
                cnt++;
                if (a > mfl) mfl = a;
            }
            C[i] = 0.0;
        }
    }
    out->L = L;
    out->F = F;
    out->c = C;
    for (int s = 0; s < 3; s++) out->centre[s] = tw_mask_centre(&m[s]);
    out->max_abs = mx;
    out->floor = fl;
    out->floored = cnt;
    out->max_floored = mfl;
    return TW_OK;
oom:
    free(q2);
    free(R1);
    free(R2);
    free(C);
    return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "factor tensor: out of memory at L = %u", L);
}

/* Frees and zeroes. */
void tw_factor1d_free(tw_factor1d *t)
{
    if (!t) return;
    free(t->c);
    memset(t, 0, sizeof *t);
}
