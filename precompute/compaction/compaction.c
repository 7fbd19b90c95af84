/* compaction.c — energy compaction of an image under one wavelet family: coefficients needed
 * for a share of the energy and the error of keeping the largest ones (compaction_internal.h).
 * Used by `twgen compaction` (precompute/cli/compaction_cmd.c) and its tests. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "precompute/compaction/compaction_internal.h"
#include "triwave/dwt.h"

/* qsort comparator: descending doubles. */
static int cmp_desc(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x < y) - (x > y);
}

/* Keeps the mean and the `keep` largest-magnitude details of coef (n of them; sq holds the
 * detail squares sorted descending), reconstructs that into buf and returns the pixel L2
 * error against img relative to ||img − mean||.  Ties at the threshold are kept in index
 * order until exactly `keep` details are kept. */
static double keep_top_error(const tw_family *f, const double *img, const double *coef,
                             const double *sq, size_t n, size_t keep, unsigned L, double *buf,
                             double *work)
{
    double thr = keep == 0 ? INFINITY : sq[keep - 1];
    size_t above = 0, ties = 0;
    for (size_t b = 1; b < n; b++) above += coef[b] * coef[b] > thr;
    buf[0] = coef[0];
    for (size_t b = 1; b < n; b++) {
        double s = coef[b] * coef[b];
        int take = s > thr || (s == thr && above + ties < keep && (ties++, 1));
        buf[b] = take ? coef[b] : 0.0;
    }
    tw_dwt2_reconstruct(f, buf, L, work);
    double mean = 0.0, e = 0.0, ref = 0.0;
    for (size_t i = 0; i < n; i++) mean += img[i];
    mean /= (double)n;
    for (size_t i = 0; i < n; i++) {
        e += (buf[i] - img[i]) * (buf[i] - img[i]);
        ref += (img[i] - mean) * (img[i] - mean);
    }
    return ref > 0.0 ? sqrt(e / ref) : 0.0;
}

/* Measures one family on one image; see header. */
tw_result tw_compaction_measure(const tw_family *f, const double *img, unsigned L,
                                tw_compaction *out)
{
    if (!f || !img || !out || L > TW_DWT_MAX_LEVEL) return TW_ERR_INVALID_ARGUMENT;
    size_t n = (size_t)1 << (2 * L);
    double *coef = malloc(n * sizeof *coef), *sq = malloc(n * sizeof *sq);
    double *buf = malloc(n * sizeof *buf), *work = malloc(tw_dwt_work_size(L) * sizeof *work);
    if (!coef || !sq || !buf || !work) {
        free(coef);
        free(sq);
        free(buf);
        free(work);
        return TW_ERR_OUT_OF_MEMORY;
    }
    memcpy(coef, img, n * sizeof *coef);
    tw_dwt2_project(f, coef, L, work);
    size_t nd = n - 1;
    for (size_t b = 1; b < n; b++) sq[b - 1] = coef[b] * coef[b];
    qsort(sq, nd, sizeof *sq, cmp_desc);
    double total = 0.0;
    for (size_t i = nd; i-- > 0;) total += sq[i]; /* small to large: less rounding */
    out->energy = total;
    const double frac[3] = {0.99, 0.999, 0.9999};
    for (int k = 0; k < 3; k++) {
        double acc = 0.0;
        size_t need = 0;
        while (need < nd && acc < frac[k] * total) acc += sq[need++];
        out->need[k] = need;
    }
    const double top[2] = {0.01, 0.05};
    for (int k = 0; k < 2; k++) {
        size_t keep = (size_t)ceil(top[k] * (double)n);
        keep = keep > 0 ? keep - 1 : 0; /* the mean is one of the kept coefficients */
        out->err_top[k] = keep_top_error(f, img, coef, sq, n, keep, L, buf, work);
    }
    free(coef);
    free(sq);
    free(buf);
    free(work);
    return TW_OK;
}

/* Writes the test image; see header. */
void tw_compaction_test_image(double *img, unsigned L)
{
    size_t n = (size_t)1 << L;
    const double pi = 3.14159265358979323846;
    for (size_t r = 0; r < n; r++) {
        double v = ((double)r + 0.5) / (double)n;
        for (size_t c = 0; c < n; c++) {
            double u = ((double)c + 0.5) / (double)n;
            /* smooth and periodic (so the periodized basis sees no seam) ... */
            double x = 0.5 + 0.3 * sin(2 * pi * u) * cos(2 * pi * v) +
                       0.15 * sin(4 * pi * (u + v)) +
                       0.2 * exp(-((u - 0.3) * (u - 0.3) + (v - 0.7) * (v - 0.7)) / 0.01);
            /* ... plus a few edges: a disc, a thin wavy line, a small square */
            double du = u - 0.62, dv = v - 0.38;
            if (du * du + dv * dv < 0.15 * 0.15) x += 0.1;
            if (fabs(v - 0.85 - 0.04 * sin(2 * pi * u)) < 0.004) x += 0.1;
            if (u > 0.15 && u < 0.25 && v > 0.15 && v < 0.25) x -= 0.1;
            img[r * n + c] = x;
        }
    }
}
