/* dwt.c — periodized orthonormal wavelet transforms, 1D and 2D, in PyWavelets' layout and
 * phase (mode='periodization'), in place, with caller-owned workspace and no allocation.
 *
 * One analysis step on a periodic signal x of even length m, filter length N, o = N/2 − 1:
 *     a[i] = Σ_j h_j x[(2i + j − o) mod m],   d[i] = Σ_j g_j x[(2i + j − o) mod m],
 * i = 0..m/2−1, stored as [a | d].  This is exactly what PyWavelets computes (its dec_lo is h
 * reversed and it starts the convolution at N/2), checked against pywt for every family of
 * tests/data/pywt, including m < N where the filter wraps around the signal several times
 * (pywt does the same plain modular wrap there, and the result is still orthonormal).  The
 * synthesis step is the transpose: x[(2i + j − o) mod m] += h_j a[i] + g_j d[i].
 *
 * Implementation invariants:
 *   1. Each step first copies the periodic extension ext[t] = x[(t − o) mod m],
 *      t = 0..m+N−3, into the workspace, so the filter loops run without index arithmetic
 *      and x can be overwritten in place; synthesis accumulates into the workspace and folds
 *      it back with the same index map.
 *   2. Columns are processed in blocks of COLS adjacent columns stored interleaved in the
 *      workspace (ext[t·COLS + c]), so a column pass reads whole cache lines and the inner
 *      loop over c is a fixed-length vector loop.
 *   3. Filter lengths 2..20, 24, 30 and 40 get kernels whose tap loop has a compile-time
 *      trip count (dispatch in the *_dispatch functions); other lengths use the same code
 *      with a run-time count.  The block analysis kernel sums even and odd taps in separate
 *      accumulators (more independent add chains), then adds the two.
 *   4. The workspace holds COLS·(2^L + TW_FAMILY_MAX_LENGTH) doubles and nothing else is
 *      written outside x / a. */
#include <math.h>
#include <string.h>

#include "format/basis/dwt_internal.h"
#include "format/basis/family_internal.h"
#include "format/common/kernels_internal.h"
#include "triwave/dwt.h"

#define COLS 8 /* columns per block in a column pass (one 64-byte cache line of doubles) */

#if defined(__GNUC__)
#define TW_INLINE static inline __attribute__((always_inline))
#else
#define TW_INLINE static inline
#endif

/* The block kernels are also compiled for AVX2 (no FMA) and picked at run time, unless
 * TW_KERNELS=portable (format/common/kernels_internal.h); the lanes do the same operations in
 * the same order, so results are bit-identical to the baseline SSE2 code. */
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#define TW_DWT_AVX2 1
#endif

size_t tw_dwt_work_size(unsigned L)
{
    if (L > TW_DWT_MAX_LEVEL) return 0;
    return (size_t)COLS * (((size_t)1 << L) + TW_FAMILY_MAX_LENGTH);
}

/* Returns (-o) mod m, the source index of ext[0]. */
static size_t wrap_start(size_t o, size_t m)
{
    return (m - o % m) % m;
}

/* ---- 1D kernels on contiguous data ------------------------------------------------- */

/* Analysis filtering of ext (length m+N−2) into lo[0..half), hi[0..half). */
TW_INLINE void row_analysis(const double *h, const double *g, size_t N, const double *ext,
                            double *lo, double *hi, size_t half)
{
    for (size_t i = 0; i < half; i++) {
        const double *e = ext + 2 * i;
        double sa = 0.0, sd = 0.0;
        for (size_t j = 0; j < N; j++) {
            sa += h[j] * e[j];
            sd += g[j] * e[j];
        }
        lo[i] = sa;
        hi[i] = sd;
    }
}

/* Synthesis of lo/hi (half each) into y[0..m+N−2), which must start zeroed. */
TW_INLINE void row_synthesis(const double *h, const double *g, size_t N, const double *lo,
                             const double *hi, double *y, size_t half)
{
    for (size_t i = 0; i < half; i++) {
        double a = lo[i], d = hi[i];
        double *e = y + 2 * i;
        for (size_t j = 0; j < N; j++) e[j] += h[j] * a + g[j] * d;
    }
}

/* Runs row_analysis with a compile-time tap count for the common lengths. */
static void row_analysis_dispatch(const tw_family *f, const double *ext, double *lo,
                                  double *hi, size_t half)
{
    const double *h = f->h, *g = f->g;
    switch (f->n) {
    case 2: row_analysis(h, g, 2, ext, lo, hi, half); break;
    case 4: row_analysis(h, g, 4, ext, lo, hi, half); break;
    case 6: row_analysis(h, g, 6, ext, lo, hi, half); break;
    case 8: row_analysis(h, g, 8, ext, lo, hi, half); break;
    case 10: row_analysis(h, g, 10, ext, lo, hi, half); break;
    case 12: row_analysis(h, g, 12, ext, lo, hi, half); break;
    case 14: row_analysis(h, g, 14, ext, lo, hi, half); break;
    case 16: row_analysis(h, g, 16, ext, lo, hi, half); break;
    case 18: row_analysis(h, g, 18, ext, lo, hi, half); break;
    case 20: row_analysis(h, g, 20, ext, lo, hi, half); break;
    case 24: row_analysis(h, g, 24, ext, lo, hi, half); break;
    case 30: row_analysis(h, g, 30, ext, lo, hi, half); break;
    case 40: row_analysis(h, g, 40, ext, lo, hi, half); break;
    default: row_analysis(h, g, f->n, ext, lo, hi, half); break;
    }
}

/* Runs row_synthesis with a compile-time tap count for the common lengths. */
static void row_synthesis_dispatch(const tw_family *f, const double *lo, const double *hi,
                                   double *y, size_t half)
{
    const double *h = f->h, *g = f->g;
    switch (f->n) {
    case 2: row_synthesis(h, g, 2, lo, hi, y, half); break;
    case 4: row_synthesis(h, g, 4, lo, hi, y, half); break;
    case 6: row_synthesis(h, g, 6, lo, hi, y, half); break;
    case 8: row_synthesis(h, g, 8, lo, hi, y, half); break;
    case 10: row_synthesis(h, g, 10, lo, hi, y, half); break;
    case 12: row_synthesis(h, g, 12, lo, hi, y, half); break;
    case 14: row_synthesis(h, g, 14, lo, hi, y, half); break;
    case 16: row_synthesis(h, g, 16, lo, hi, y, half); break;
    case 18: row_synthesis(h, g, 18, lo, hi, y, half); break;
    case 20: row_synthesis(h, g, 20, lo, hi, y, half); break;
    case 24: row_synthesis(h, g, 24, lo, hi, y, half); break;
    case 30: row_synthesis(h, g, 30, lo, hi, y, half); break;
    case 40: row_synthesis(h, g, 40, lo, hi, y, half); break;
    default: row_synthesis(h, g, f->n, lo, hi, y, half); break;
    }
}

/* One analysis step on contiguous x[0..m), m even >= 2, in place; work >= m+N doubles. */
static void step_forward(const tw_family *f, double *x, size_t m, double *work)
{
    size_t N = f->n, T = m + N - 2, idx = wrap_start(N / 2 - 1, m);
    for (size_t t = 0; t < T; t++) {
        work[t] = x[idx];
        if (++idx == m) idx = 0;
    }
    row_analysis_dispatch(f, work, x, x + m / 2, m / 2);
}

/* One synthesis step on contiguous x[0..m) = [a | d], in place; inverse of step_forward. */
static void step_inverse(const tw_family *f, double *x, size_t m, double *work)
{
    size_t N = f->n, T = m + N - 2, idx = wrap_start(N / 2 - 1, m);
    memset(work, 0, T * sizeof *work);
    row_synthesis_dispatch(f, x, x + m / 2, work, m / 2);
    for (size_t t = 0; t < m; t++) {
        x[idx] = work[t];
        if (++idx == m) idx = 0;
    }
    for (size_t t = m; t < T; t++) {
        x[idx] += work[t];
        if (++idx == m) idx = 0;
    }
}

/* ---- block kernels: COLS signals at once, interleaved ------------------------------- */

/* Analysis of COLS interleaved signals ext[t·COLS + c] into the outputs of signal c < w:
 * lo[i·si + c·sc] and hi[i·si + c·sc], i < half (columns: si = n, sc = 1; rows: si = 1,
 * sc = n). */
TW_INLINE void blk_analysis(const double *h, const double *g, size_t N, const double *ext,
                            double *lo, double *hi, size_t si, size_t sc, size_t half,
                            size_t w)
{
    for (size_t i = 0; i < half; i++) {
        /* even and odd taps accumulate separately: twice the independent add chains */
        double sa[COLS] = {0}, sd[COLS] = {0}, ta[COLS] = {0}, td[COLS] = {0};
        for (size_t j = 0; j < N; j += 2) {
            const double *e = ext + (2 * i + j) * COLS, *o = e + COLS;
            double hj = h[j], gj = g[j], hk = h[j + 1], gk = g[j + 1];
            for (size_t c = 0; c < COLS; c++) {
                sa[c] += hj * e[c];
                sd[c] += gj * e[c];
                ta[c] += hk * o[c];
                td[c] += gk * o[c];
            }
        }
        for (size_t c = 0; c < w; c++) {
            lo[i * si + c * sc] = sa[c] + ta[c];
            hi[i * si + c * sc] = sd[c] + td[c];
        }
    }
}

/* Synthesis of signal c < w from lo[i·si + c·sc], hi[i·si + c·sc] into the interleaved
 * accumulator y[t·COLS + c] (zeroed, (m+N−2)·COLS). */
TW_INLINE void blk_synthesis(const double *h, const double *g, size_t N, const double *lo,
                             const double *hi, size_t si, size_t sc, double *y, size_t half,
                             size_t w)
{
    for (size_t i = 0; i < half; i++) {
        double va[COLS] = {0}, vd[COLS] = {0};
        for (size_t c = 0; c < w; c++) {
            va[c] = lo[i * si + c * sc];
            vd[c] = hi[i * si + c * sc];
        }
        for (size_t j = 0; j < N; j++) {
            double *e = y + (2 * i + j) * COLS;
            double hj = h[j], gj = g[j];
            for (size_t c = 0; c < COLS; c++) e[c] += hj * va[c] + gj * vd[c];
        }
    }
}

/* Runs blk_analysis with a compile-time tap count for the common lengths. */
TW_INLINE void blk_analysis_taps(const tw_family *f, const double *ext, double *lo, double *hi,
                                 size_t si, size_t sc, size_t half, size_t w)
{
    const double *h = f->h, *g = f->g;
    switch (f->n) {
    case 2: blk_analysis(h, g, 2, ext, lo, hi, si, sc, half, w); break;
    case 4: blk_analysis(h, g, 4, ext, lo, hi, si, sc, half, w); break;
    case 6: blk_analysis(h, g, 6, ext, lo, hi, si, sc, half, w); break;
    case 8: blk_analysis(h, g, 8, ext, lo, hi, si, sc, half, w); break;
    case 10: blk_analysis(h, g, 10, ext, lo, hi, si, sc, half, w); break;
    case 12: blk_analysis(h, g, 12, ext, lo, hi, si, sc, half, w); break;
    case 14: blk_analysis(h, g, 14, ext, lo, hi, si, sc, half, w); break;
    case 16: blk_analysis(h, g, 16, ext, lo, hi, si, sc, half, w); break;
    case 18: blk_analysis(h, g, 18, ext, lo, hi, si, sc, half, w); break;
    case 20: blk_analysis(h, g, 20, ext, lo, hi, si, sc, half, w); break;
    case 24: blk_analysis(h, g, 24, ext, lo, hi, si, sc, half, w); break;
    case 30: blk_analysis(h, g, 30, ext, lo, hi, si, sc, half, w); break;
    case 40: blk_analysis(h, g, 40, ext, lo, hi, si, sc, half, w); break;
    default: blk_analysis(h, g, f->n, ext, lo, hi, si, sc, half, w); break;
    }
}

/* Runs blk_synthesis with a compile-time tap count for the common lengths. */
TW_INLINE void blk_synthesis_taps(const tw_family *f, const double *lo, const double *hi,
                                  size_t si, size_t sc, double *y, size_t half, size_t w)
{
    const double *h = f->h, *g = f->g;
    switch (f->n) {
    case 2: blk_synthesis(h, g, 2, lo, hi, si, sc, y, half, w); break;
    case 4: blk_synthesis(h, g, 4, lo, hi, si, sc, y, half, w); break;
    case 6: blk_synthesis(h, g, 6, lo, hi, si, sc, y, half, w); break;
    case 8: blk_synthesis(h, g, 8, lo, hi, si, sc, y, half, w); break;
    case 10: blk_synthesis(h, g, 10, lo, hi, si, sc, y, half, w); break;
    case 12: blk_synthesis(h, g, 12, lo, hi, si, sc, y, half, w); break;
    case 14: blk_synthesis(h, g, 14, lo, hi, si, sc, y, half, w); break;
    case 16: blk_synthesis(h, g, 16, lo, hi, si, sc, y, half, w); break;
    case 18: blk_synthesis(h, g, 18, lo, hi, si, sc, y, half, w); break;
    case 20: blk_synthesis(h, g, 20, lo, hi, si, sc, y, half, w); break;
    case 24: blk_synthesis(h, g, 24, lo, hi, si, sc, y, half, w); break;
    case 30: blk_synthesis(h, g, 30, lo, hi, si, sc, y, half, w); break;
    case 40: blk_synthesis(h, g, 40, lo, hi, si, sc, y, half, w); break;
    default: blk_synthesis(h, g, f->n, lo, hi, si, sc, y, half, w); break;
    }
}

/* The block kernels compiled for the baseline ISA. */
static void blk_analysis_portable(const tw_family *f, const double *ext, double *lo, double *hi,
                                  size_t si, size_t sc, size_t half, size_t w)
{
    blk_analysis_taps(f, ext, lo, hi, si, sc, half, w);
}

static void blk_synthesis_portable(const tw_family *f, const double *lo, const double *hi,
                                   size_t si, size_t sc, double *y, size_t half, size_t w)
{
    blk_synthesis_taps(f, lo, hi, si, sc, y, half, w);
}

#if defined(TW_DWT_AVX2)
/* The same block kernels compiled for AVX2 (wider lanes, same operations in the same order). */
__attribute__((target("avx2"))) static void
blk_analysis_avx2(const tw_family *f, const double *ext, double *lo, double *hi, size_t si,
                  size_t sc, size_t half, size_t w)
{
    blk_analysis_taps(f, ext, lo, hi, si, sc, half, w);
}

__attribute__((target("avx2"))) static void
blk_synthesis_avx2(const tw_family *f, const double *lo, const double *hi, size_t si, size_t sc,
                   double *y, size_t half, size_t w)
{
    blk_synthesis_taps(f, lo, hi, si, sc, y, half, w);
}
#endif

/* Returns 1 when the AVX2 block kernels run: the CPU has AVX2 and TW_KERNELS is not portable
 * (decided once; the race on first use writes the same value). */
static int dwt_use_avx2(void)
{
#if defined(TW_DWT_AVX2)
    static int cached = -1;
    if (cached < 0) cached = !tw_kernels_portable() && __builtin_cpu_supports("avx2");
    return cached;
#else
    return 0;
#endif
}

/* Returns the block kernel's name; see dwt_internal.h. */
const char *tw_dwt_kernel(void)
{
    return dwt_use_avx2() ? "avx2" : "portable";
}

/* Runs the block analysis kernel dwt_use_avx2 picks. */
static void blk_analysis_dispatch(const tw_family *f, const double *ext, double *lo, double *hi,
                                  size_t si, size_t sc, size_t half, size_t w)
{
#if defined(TW_DWT_AVX2)
    if (dwt_use_avx2()) {
        blk_analysis_avx2(f, ext, lo, hi, si, sc, half, w);
        return;
    }
#endif
    blk_analysis_portable(f, ext, lo, hi, si, sc, half, w);
}

/* Runs the block synthesis kernel dwt_use_avx2 picks. */
static void blk_synthesis_dispatch(const tw_family *f, const double *lo, const double *hi,
                                   size_t si, size_t sc, double *y, size_t half, size_t w)
{
#if defined(TW_DWT_AVX2)
    if (dwt_use_avx2()) {
        blk_synthesis_avx2(f, lo, hi, si, sc, y, half, w);
        return;
    }
#endif
    blk_synthesis_portable(f, lo, hi, si, sc, y, half, w);
}

/* Analysis step along axis 0 (columns) of the top-left m×m block of the n-wide array a, for
 * columns [c0, c0+w), w <= COLS; work >= (m+N)·COLS doubles. */
static void cols_forward(const tw_family *f, double *a, size_t n, size_t m, size_t c0,
                         size_t w, double *work)
{
    size_t N = f->n, T = m + N - 2, idx = wrap_start(N / 2 - 1, m);
    double *blk = a + c0;
    for (size_t t = 0; t < T; t++) {
        const double *src = blk + idx * n;
        double *dst = work + t * COLS;
        if (w == COLS) {
            memcpy(dst, src, COLS * sizeof *dst);
        } else {
            size_t c = 0;
            for (; c < w; c++) dst[c] = src[c];
            for (; c < COLS; c++) dst[c] = 0.0;
        }
        if (++idx == m) idx = 0;
    }
    blk_analysis_dispatch(f, work, blk, blk + (m / 2) * n, n, 1, m / 2, w);
}

/* Synthesis step along axis 0; inverse of cols_forward. */
static void cols_inverse(const tw_family *f, double *a, size_t n, size_t m, size_t c0,
                         size_t w, double *work)
{
    size_t N = f->n, T = m + N - 2, idx = wrap_start(N / 2 - 1, m);
    double *blk = a + c0;
    memset(work, 0, T * COLS * sizeof *work);
    blk_synthesis_dispatch(f, blk, blk + (m / 2) * n, n, 1, work, m / 2, w);
    for (size_t t = 0; t < T; t++) {
        double *dst = blk + idx * n;
        const double *src = work + t * COLS;
        if (t < m) {
            for (size_t c = 0; c < w; c++) dst[c] = src[c];
        } else {
            for (size_t c = 0; c < w; c++) dst[c] += src[c];
        }
        if (++idx == m) idx = 0;
    }
}

/* Analysis step along axis 1 (rows) of rows [r0, r0+w) of the top-left m×m block: the rows
 * are gathered interleaved (a transpose of an m×w strip) and share the block kernel. */
static void rows_forward(const tw_family *f, double *a, size_t n, size_t m, size_t r0,
                         size_t w, double *work)
{
    size_t N = f->n, T = m + N - 2, idx = wrap_start(N / 2 - 1, m);
    double *blk = a + r0 * n;
    if (w < COLS) memset(work, 0, T * COLS * sizeof *work);
    for (size_t t = 0; t < T; t++) {
        double *dst = work + t * COLS;
        for (size_t k = 0; k < w; k++) dst[k] = blk[k * n + idx];
        if (++idx == m) idx = 0;
    }
    blk_analysis_dispatch(f, work, blk, blk + m / 2, 1, n, m / 2, w);
}

/* Synthesis step along axis 1; inverse of rows_forward. */
static void rows_inverse(const tw_family *f, double *a, size_t n, size_t m, size_t r0,
                         size_t w, double *work)
{
    size_t N = f->n, T = m + N - 2, idx = wrap_start(N / 2 - 1, m);
    double *blk = a + r0 * n;
    memset(work, 0, T * COLS * sizeof *work);
    blk_synthesis_dispatch(f, blk, blk + m / 2, 1, n, work, m / 2, w);
    for (size_t t = 0; t < T; t++) {
        const double *src = work + t * COLS;
        if (t < m) {
            for (size_t k = 0; k < w; k++) blk[k * n + idx] = src[k];
        } else {
            for (size_t k = 0; k < w; k++) blk[k * n + idx] += src[k];
        }
        if (++idx == m) idx = 0;
    }
}

/* ---- public transforms ---------------------------------------------------------------- */

/* Returns TW_OK when the common arguments are usable. */
static tw_result check_args(const tw_family *f, const double *x, unsigned L, const double *w)
{
    if (!f || !x || !w || L > TW_DWT_MAX_LEVEL) return TW_ERR_INVALID_ARGUMENT;
    return TW_OK;
}

tw_result tw_dwt1_forward(const tw_family *f, double *x, unsigned L, unsigned d, double *work)
{
    if (check_args(f, x, L, work) != TW_OK || d > L) return TW_ERR_INVALID_ARGUMENT;
    size_t n = (size_t)1 << L;
    for (unsigned k = 0; k < d; k++) step_forward(f, x, n >> k, work);
    return TW_OK;
}

tw_result tw_dwt1_inverse(const tw_family *f, double *x, unsigned L, unsigned d, double *work)
{
    if (check_args(f, x, L, work) != TW_OK || d > L) return TW_ERR_INVALID_ARGUMENT;
    size_t n = (size_t)1 << L;
    for (unsigned k = d; k-- > 0;) step_inverse(f, x, n >> k, work);
    return TW_OK;
}

tw_result tw_dwt2_forward(const tw_family *f, double *a, unsigned L, double *work)
{
    if (check_args(f, a, L, work) != TW_OK) return TW_ERR_INVALID_ARGUMENT;
    size_t n = (size_t)1 << L;
    for (size_t m = n; m >= 2; m /= 2) {
        for (size_t r0 = 0; r0 < m; r0 += COLS)
            rows_forward(f, a, n, m, r0, m - r0 < COLS ? m - r0 : COLS, work);
        for (size_t c0 = 0; c0 < m; c0 += COLS)
            cols_forward(f, a, n, m, c0, m - c0 < COLS ? m - c0 : COLS, work);
    }
    return TW_OK;
}

tw_result tw_dwt2_inverse(const tw_family *f, double *a, unsigned L, double *work)
{
    if (check_args(f, a, L, work) != TW_OK) return TW_ERR_INVALID_ARGUMENT;
    size_t n = (size_t)1 << L;
    for (size_t m = 2; m <= n; m *= 2) {
        for (size_t c0 = 0; c0 < m; c0 += COLS)
            cols_inverse(f, a, n, m, c0, m - c0 < COLS ? m - c0 : COLS, work);
        for (size_t r0 = 0; r0 < m; r0 += COLS)
            rows_inverse(f, a, n, m, r0, m - r0 < COLS ? m - r0 : COLS, work);
    }
    return TW_OK;
}

tw_result tw_dwt2_project(const tw_family *f, double *a, unsigned L, double *work)
{
    if (check_args(f, a, L, work) != TW_OK) return TW_ERR_INVALID_ARGUMENT;
    size_t count = (size_t)1 << (2 * L);
    double s = ldexp(1.0, -(int)L);
    for (size_t i = 0; i < count; i++) a[i] *= s;
    return tw_dwt2_forward(f, a, L, work);
}

tw_result tw_dwt2_reconstruct(const tw_family *f, double *a, unsigned L, double *work)
{
    tw_result r = tw_dwt2_inverse(f, a, L, work);
    if (r != TW_OK) return r;
    size_t count = (size_t)1 << (2 * L);
    double s = ldexp(1.0, (int)L);
    for (size_t i = 0; i < count; i++) a[i] *= s;
    return TW_OK;
}
