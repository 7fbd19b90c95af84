/* light_synth.c — the function a level-L coefficient list holds, read as texel averages at a
 * finer level L' (the smooth light of a high-order family, not its texel values repeated).
 *
 * The function.  On one axis the finest scaling functions sit where the tensor puts them,
 * centred on their texels: φ_{L,x}(u) = 2^{L/2} φ(2^L u − x + c), c = Σ_k k h_k/√2 − ½
 * (docs/CONVENTIONS.md; haar 0, coif2 3.5).  A face function is Σ a[xv, xu] φ_{L,xv}(v)
 * φ_{L,xu}(u) with a the inverse 2D transform of its coefficients, so its average over the
 * level-L' texel (tv, tu) is Σ a[xv, xu] β(tv, xv) β(tu, xu) with, for r = 2^{L'−L},
 *     β(t, x) = r 2^{L/2} ∫_{t/r − x + c}^{t/r − x + c + 1/r} φ(s) ds
 *             = r 2^{L/2} [Φ(t/r − x + c + 1/r) − Φ(t/r − x + c)],   Φ(z) = ∫_0^z φ,
 * summed over the face's wraps (x mod 2^L).  Writing t = q r + ρ, β depends on (q − x) mod
 * 2^L and ρ only: r weight rows per axis, applied along u, then v.  For Haar β is 2^{L/2} on
 * the r texels inside texel x: the values repeated, as before.
 *
 * Φ exactly at dyadic points.  Integrating φ(s) = √2 Σ_j h_j φ(2s − j) gives
 *     Φ(z) = Σ_j (h_j / √2) Φ(2z − j),    Φ = 0 for z <= 0, Φ = 1 for z >= n − 1
 * (n taps).  At the integers 1..n−2 this is a linear system (the operator's eigenvalues are
 * half those of the cascade's, so I − T is regular), solved by Gaussian elimination; the
 * relation then gives Φ at k/2^{J+1} from the values at k/2^J, level by level, to
 * J = TW_SYNTH_GRID.  Between grid points Φ is interpolated linearly: exact for Haar and for
 * offsets on the grid (coif2's c = 3.5 with r a power of two lands on it), otherwise
 * accurate to ~h^{1+α} (h = 2^-TW_SYNTH_GRID, α the family's Hölder exponent: ~3e-7 for
 * db2, far less for smoother families). */
#include "solver/render/light_synth_internal.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "triwave/dwt.h"

#define TW_SYNTH_GRID 14 /* Φ is tabulated at multiples of 2^-14 */

struct tw_synth {
    unsigned L, Lf;      /* coefficient level, texel level */
    size_t N, Nf, r;     /* 2^L, 2^Lf, Nf / N */
    const tw_family *fam;/* borrowed */
    size_t nd;           /* offsets δ with a nonzero weight (≤ N) */
    size_t *delta;       /* nd: the offsets (owned) */
    double *w;           /* r × nd: weight of offset k for sub-texel ρ at [ρ·nd + k] (owned) */
};

/* Solves the n × n system a x = b in place by partial pivoting; returns 0 when singular. */
static int gauss(double *a, double *b, size_t n)
{
    for (size_t c = 0; c < n; c++) {
        size_t p = c;
        for (size_t i = c + 1; i < n; i++)
            if (fabs(a[i * n + c]) > fabs(a[p * n + c])) p = i;
        if (!(fabs(a[p * n + c]) > 1e-14)) return 0;
        if (p != c) {
            for (size_t k = 0; k < n; k++) {
                double t = a[c * n + k];
                a[c * n + k] = a[p * n + k], a[p * n + k] = t;
            }
            double t = b[c];
            b[c] = b[p], b[p] = t;
        }
        for (size_t i = c + 1; i < n; i++) {
            double f = a[i * n + c] / a[c * n + c];
            for (size_t k = c; k < n; k++) a[i * n + k] -= f * a[c * n + k];
            b[i] -= f * b[c];
        }
    }
    for (size_t c = n; c-- > 0;) {
        double s = b[c];
        for (size_t k = c + 1; k < n; k++) s -= a[c * n + k] * b[k];
        b[c] = s / a[c * n + c];
    }
    return 1;
}

/* Tabulates Φ(k/2^J), k = 0..(n−1)·2^J, for the mask h of n taps; returns NULL when out of
 * memory or the integer system is singular. */
static double *antiderivative(const double *h, size_t n, unsigned J)
{
    if (n < 2 || n > 1024) return NULL;
    size_t len = (n - 1) * ((size_t)1 << J) + 1, m = n >= 2 ? n - 2 : 0;
    double *phi = calloc(len, sizeof *phi);
    double *a = calloc(m * m + 1, sizeof *a), *b = calloc(m + 1, sizeof *b);
    if (!phi || !a || !b) {
        free(phi), free(a), free(b);
        return NULL;
    }
    /* unknowns Φ(1..n−2): Φ(k) − Σ_j (h_j/√2) Φ(2k − j) = Σ_{j: 2k − j >= n−1} h_j/√2 */
    for (size_t k = 1; k + 1 < n; k++) {
        a[(k - 1) * m + (k - 1)] += 1.0;
        for (size_t j = 0; j < n; j++) {
            long z = 2 * (long)k - (long)j;
            if (z >= (long)n - 1) b[k - 1] += h[j] / sqrt(2.0);
            else if (z >= 1) a[(k - 1) * m + (size_t)(z - 1)] -= h[j] / sqrt(2.0);
        }
    }
    if (m && !gauss(a, b, m)) {
        free(phi), free(a), free(b);
        return NULL;
    }
    size_t step = (size_t)1 << J; /* grid index of the integers */
    for (size_t k = 1; k + 1 < n; k++) phi[k * step] = b[k - 1];
    phi[(n - 1) * step] = 1.0;
    /* level by level: the new points k/2^{l+1} (odd multiples) from the points of level l */
    for (unsigned l = 0; l < J; l++) {
        size_t s_new = step >> (l + 1), s_old = step >> l;
        for (size_t g = s_new; g < len; g += s_old) {
            /* z = g / 2^J; 2z − j on the grid of level l: index 2g − j·2^J */
            double v = 0.0;
            for (size_t j = 0; j < n; j++) {
                long idx = 2 * (long)g - (long)(j * step);
                double p = idx <= 0 ? 0.0 : idx >= (long)len - 1 ? 1.0 : phi[idx];
                v += h[j] / sqrt(2.0) * p;
            }
            phi[g] = v;
        }
    }
    free(a), free(b);
    return phi;
}

/* Φ(z) from the table (linear between grid points; 0 below 0, 1 above n − 1). */
static double phi_at(const double *phi, size_t len, unsigned J, double z)
{
    double g = z * ldexp(1.0, (int)J);
    if (g <= 0.0) return 0.0;
    if (g >= (double)(len - 1)) return 1.0;
    size_t i = (size_t)g;
    double f = g - (double)i;
    return f == 0.0 ? phi[i] : phi[i] + f * (phi[i + 1] - phi[i]);
}

tw_result tw_synth_create(const tw_family *fam, unsigned L, unsigned Lf, tw_synth **out,
                          tw_error *err)
{
    *out = NULL;
    if (!fam || Lf < L || Lf > 10)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light synthesis: levels %u -> %u "
                            "(need L <= L' <= 10)", L, Lf);
    const double *h = tw_family_rec_lo(fam);
    size_t n = tw_family_length(fam);
    double c = -0.5;
    for (size_t k = 0; k < n; k++) c += (double)k * h[k] / sqrt(2.0);
    double *phi = antiderivative(h, n, TW_SYNTH_GRID);
    tw_synth *s = calloc(1, sizeof *s);
    if (!phi || !s) {
        free(phi), free(s);
        return tw_error_set(err, phi ? TW_ERR_OUT_OF_MEMORY : TW_ERR_NUMERICAL,
                            "light synthesis: %s", phi ? "out of memory"
                            : "the integral table of the family cannot be solved");
    }
    size_t len = (n - 1) * ((size_t)1 << TW_SYNTH_GRID) + 1;
    s->L = L, s->Lf = Lf, s->fam = fam;
    s->N = (size_t)1 << L, s->Nf = (size_t)1 << Lf, s->r = s->Nf / s->N;
    double *full = calloc(s->r * s->N, sizeof *full), amp = (double)s->r * sqrt(ldexp(1.0, (int)L));
    s->delta = malloc(s->N * sizeof *s->delta);
    s->w = malloc(s->r * s->N * sizeof *s->w);
    if (!full || !s->delta || !s->w) {
        free(phi), free(full);
        tw_synth_destroy(s);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "light synthesis: out of memory");
    }
    /* full[ρ·N + δ] = amp Σ_p [Φ(z + 1/r) − Φ(z)], z = δ + pN + ρ/r + c */
    long wraps = (long)(n / s->N) + 2;
    for (size_t rho = 0; rho < s->r; rho++)
        for (size_t d = 0; d < s->N; d++) {
            double acc = 0.0;
            for (long p = -wraps; p <= wraps; p++) {
                double z = (double)d + (double)p * (double)s->N + (double)rho / (double)s->r + c;
                acc += phi_at(phi, len, TW_SYNTH_GRID, z + 1.0 / (double)s->r) -
                       phi_at(phi, len, TW_SYNTH_GRID, z);
            }
            full[rho * s->N + d] = amp * acc;
        }
    free(phi);
    for (size_t d = 0; d < s->N; d++) {
        int any = 0;
        for (size_t rho = 0; rho < s->r; rho++) any |= full[rho * s->N + d] != 0.0;
        if (any) s->delta[s->nd++] = d;
    }
    for (size_t rho = 0; rho < s->r; rho++)
        for (size_t k = 0; k < s->nd; k++) s->w[rho * s->nd + k] = full[rho * s->N + s->delta[k]];
    free(full);
    *out = s;
    return TW_OK;
}

size_t tw_synth_work_size(const tw_synth *s)
{
    return s->N * s->Nf + tw_dwt_work_size(s->L);
}

void tw_synth_face(const tw_synth *s, double *coef, double *out, double *work)
{
    size_t N = s->N, Nf = s->Nf, r = s->r, nd = s->nd, mask = N - 1;
    double *tmp = work, *dw = work + N * Nf;
    tw_dwt2_inverse(s->fam, coef, s->L, dw);
    /* along u: tmp[xv][t] = Σ_k w[ρ][k] a[xv][(q − δ_k) mod N], t = q r + ρ */
    for (size_t xv = 0; xv < N; xv++)
        for (size_t t = 0; t < Nf; t++) {
            size_t q = t / r, rho = t % r;
            const double *w = s->w + rho * nd;
            double acc = 0.0;
            for (size_t k = 0; k < nd; k++) acc += w[k] * coef[xv * N + ((q - s->delta[k]) & mask)];
            tmp[xv * Nf + t] = acc;
        }
    /* along v */
    for (size_t t = 0; t < Nf; t++) {
        size_t q = t / r, rho = t % r;
        const double *w = s->w + rho * nd;
        double *o = out + t * Nf;
        memset(o, 0, Nf * sizeof *o);
        for (size_t k = 0; k < nd; k++) {
            const double *src = tmp + ((q - s->delta[k]) & mask) * Nf;
            for (size_t u = 0; u < Nf; u++) o[u] += w[k] * src[u];
        }
    }
}

void tw_synth_face_adjoint(const tw_synth *s, const double *in, double *coef, double *work)
{
    size_t N = s->N, Nf = s->Nf, r = s->r, nd = s->nd, mask = N - 1;
    double *tmp = work, *dw = work + N * Nf;
    /* along v, transposed: tmp[xv][u] = Σ_{t, k: (q − δ_k) mod N = xv} w[ρ][k] in[t][u] */
    memset(tmp, 0, N * Nf * sizeof *tmp);
    for (size_t t = 0; t < Nf; t++) {
        size_t q = t / r, rho = t % r;
        const double *w = s->w + rho * nd, *src = in + t * Nf;
        for (size_t k = 0; k < nd; k++) {
            double *dst = tmp + ((q - s->delta[k]) & mask) * Nf;
            for (size_t u = 0; u < Nf; u++) dst[u] += w[k] * src[u];
        }
    }
    /* along u, transposed: a[xv][x] = Σ_{t, k: (q − δ_k) mod N = x} w[ρ][k] tmp[xv][t] */
    memset(coef, 0, N * N * sizeof *coef);
    for (size_t xv = 0; xv < N; xv++)
        for (size_t t = 0; t < Nf; t++) {
            size_t q = t / r, rho = t % r;
            const double *w = s->w + rho * nd;
            double v = tmp[xv * Nf + t];
            for (size_t k = 0; k < nd; k++) coef[xv * N + ((q - s->delta[k]) & mask)] += w[k] * v;
        }
    /* the orthonormal inverse's adjoint is the forward transform */
    tw_dwt2_forward(s->fam, coef, s->L, dw);
}

void tw_synth_gram(const tw_synth *s, double *gram)
{
    size_t N = s->N, nd = s->nd, mask = N - 1;
    memset(gram, 0, N * N * sizeof *gram);
    /* row t = q r + ρ of B holds w[ρ][k] at column (q − δ_k) mod N */
    for (size_t q = 0; q < N; q++)
        for (size_t rho = 0; rho < s->r; rho++) {
            const double *w = s->w + rho * nd;
            for (size_t i = 0; i < nd; i++)
                for (size_t j = 0; j < nd; j++)
                    gram[((q - s->delta[i]) & mask) * N + ((q - s->delta[j]) & mask)] += w[i] * w[j];
        }
}

void tw_synth_destroy(tw_synth *s)
{
    if (!s) return;
    free(s->delta), free(s->w);
    free(s);
}

tw_result tw_synth_light(const tw_family *fam, unsigned L, unsigned faces, const uint32_t *index,
                         const double *coef, size_t n, unsigned Lf, float *texels,
                         tw_error *err)
{
    tw_synth *s = NULL;
    tw_result r = tw_synth_create(fam, L, Lf, &s, err);
    if (r != TW_OK) return r;
    size_t n2 = s->N * s->N, nf2 = s->Nf * s->Nf;
    double *a = malloc(n2 * sizeof *a), *o = malloc(nf2 * sizeof *o);
    double *work = malloc(tw_synth_work_size(s) * sizeof *work);
    if (!a || !o || !work) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "light synthesis: out "
                                            "of memory for level %u", Lf);
    for (size_t k = 0; r == TW_OK && k < n; k++)
        if (index[k] >= (size_t)faces * n2)
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light synthesis: index %u >= %zu",
                             index[k], (size_t)faces * n2);
    size_t k0 = 0;
    for (unsigned f = 0; r == TW_OK && f < faces; f++) {
        size_t k1 = k0;
        while (k1 < n && index[k1] / n2 == f) k1++;
        for (int c = 0; c < 3; c++) {
            memset(a, 0, n2 * sizeof *a);
            for (size_t k = k0; k < k1; k++) a[index[k] % n2] = coef[3 * k + c];
            tw_synth_face(s, a, o, work);
            for (size_t t = 0; t < nf2; t++) texels[3 * ((size_t)f * nf2 + t) + c] = (float)o[t];
        }
        k0 = k1;
    }
    free(a), free(o), free(work);
    tw_synth_destroy(s);
    return r;
}
