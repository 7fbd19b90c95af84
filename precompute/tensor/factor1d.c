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

/* One periodized analysis step (PyWavelets 'periodization'): a[0..n) → lo, hi of n/2, with
 * cA[o] = Σ_j dec_lo[j] a[(N/2 + 2o − j) mod n] and likewise for dec_hi. */
static void frame_step(const tw_mask *m, const double *a, size_t n, double *lo, double *hi)
{
    const double *h = m->h;
    size_t N = m->n;
    for (size_t o = 0; o < n / 2; o++) {
        double sl = 0.0, sh = 0.0;
        for (size_t j = 0; j < N; j++) {
            /* dec_lo[j] = h[N-1-j], dec_hi[j] = (-1)^(N-1-j) h[j] */
            long pos = (long)(N / 2 + 2 * o) - (long)j;
            pos %= (long)n;
            if (pos < 0) pos += (long)n;
            double v = a[pos];
            sl += h[N - 1 - j] * v;
            sh += (((N - 1 - j) & 1) ? -h[j] : h[j]) * v;
        }
        lo[o] = sl;
        hi[o] = sh;
    }
}

/* Multi-level analysis into the frame layout; see header. */
void tw_factor_frame(const tw_mask *m, unsigned L, const double *x, double *out, double *work)
{
    size_t n = (size_t)1 << L;
    memcpy(work, x, n * sizeof *work);
    for (unsigned j = L; j >= 1; j--) {
        size_t half = (size_t)1 << (j - 1);
        double *lo = out + tw_factor_index(j - 1, 0, 0);
        double *hi = out + tw_factor_index(j - 1, 1, 0);
        frame_step(m, work, (size_t)1 << j, lo, hi);
        memcpy(work, lo, half * sizeof *work);
    }
}

/* Computes the tensor; see header. */
tw_result tw_factor1d_compute(const tw_mask m[3], unsigned L, unsigned threads,
                              tw_factor1d *out, tw_error *err)
{
    if (!out || !m) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "factor tensor: NULL argument");
    memset(out, 0, sizeof *out);
    if (L < 1 || L > TW_FACTOR_MAX_LEVEL)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "factor tensor: levels %u outside 1..%d", L, TW_FACTOR_MAX_LEVEL);
    tw_cc3 cc;
    tw_result r = tw_cc3_compute(m[0].h, m[0].n, m[1].h, m[1].n, m[2].h, m[2].n, &cc, err);
    if (r != TW_OK) return r;
    const size_t n = (size_t)1 << L, F = 2 * n - 2;
    double *q2 = calloc(n * n, sizeof *q2);
    double *R1 = malloc(n * n * F * sizeof *R1);
    double *R2 = NULL, *C = NULL;
    if (!q2 || !R1) goto oom;
    /* wrap-around table q2[d1][d2] = 2^{L/2} Σ Λ(l, m) over l ≡ d1, m ≡ d2 (mod n) */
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
    out->cc_residual = cc.residual;
    tw_cc3_free(&cc);
    if (threads < 1) threads = 1;
    /* axis 3: R1[x][y][h] = Σ_z W3[h][z] Q[x][y][z], Q[x][y][z] = q2[(y−x)][(z−x)] */
#pragma omp parallel num_threads(threads)
    {
        double *vec = malloc(n * sizeof *vec), *work = malloc(n * sizeof *work);
#pragma omp for schedule(static)
        for (size_t xy = 0; xy < n * n; xy++) {
            size_t x = xy / n, y = xy % n;
            const double *row = q2 + ((y + n - x) % n) * n;
            for (size_t z = 0; z < n; z++) vec[z] = row[(z + n - x) % n];
            tw_factor_frame(&m[2], L, vec, R1 + xy * F, work);
        }
        free(vec);
        free(work);
    }
    free(q2);
    q2 = NULL;
    R2 = malloc(n * F * F * sizeof *R2);
    if (!R2) goto oom;
    /* axis 2: R2[x][g][h] = Σ_y W2[g][y] R1[x][y][h] */
#pragma omp parallel num_threads(threads)
    {
        double *vec = malloc(n * sizeof *vec), *work = malloc(n * sizeof *work),
               *o = malloc(F * sizeof *o);
#pragma omp for schedule(static)
        for (size_t xh = 0; xh < n * F; xh++) {
            size_t x = xh / F, h = xh % F;
            for (size_t y = 0; y < n; y++) vec[y] = R1[(x * n + y) * F + h];
            tw_factor_frame(&m[1], L, vec, o, work);
            for (size_t g = 0; g < F; g++) R2[(x * F + g) * F + h] = o[g];
        }
        free(vec);
        free(work);
        free(o);
    }
    free(R1);
    R1 = NULL;
    C = malloc(F * F * F * sizeof *C);
    if (!C) goto oom;
    /* axis 1: C[f][g][h] = Σ_x W1[f][x] R2[x][g][h] */
#pragma omp parallel num_threads(threads)
    {
        double *vec = malloc(n * sizeof *vec), *work = malloc(n * sizeof *work),
               *o = malloc(F * sizeof *o);
#pragma omp for schedule(static)
        for (size_t gh = 0; gh < F * F; gh++) {
            for (size_t x = 0; x < n; x++) vec[x] = R2[x * F * F + gh];
            tw_factor_frame(&m[0], L, vec, o, work);
            for (size_t f = 0; f < F; f++) C[f * F * F + gh] = o[f];
        }
        free(vec);
        free(work);
        free(o);
    }
    free(R2);
    R2 = NULL;
    double mx = 0.0;
    for (size_t i = 0; i < F * F * F; i++)
        if (fabs(C[i]) > mx) mx = fabs(C[i]);
    double fl = TW_FACTOR_FLOOR * mx, mfl = 0.0;
    uint64_t cnt = 0;
    for (size_t i = 0; i < F * F * F; i++) {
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
    tw_cc3_free(&cc);
    return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "factor tensor: out of memory at L = %u", L);
}

/* Frees and zeroes. */
void tw_factor1d_free(tw_factor1d *t)
{
    if (!t) return;
    free(t->c);
    memset(t, 0, sizeof *t);
}
