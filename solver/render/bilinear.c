/* bilinear.c — the tensor path's per-vertex work: B = Σ_{i∈V, k∈ρ̃, same face} V_i ρ̃_k M_f[i][k]
 * over the light contracted once per frame (render_tensor.c builds M).
 *
 * Why two kernels: the loop is nV·nρ multiply-adds per face on cells of M scattered over a
 * matrix far larger than the caches, so it is bound by loading cells.  A cell is RGB plus a
 * zero pad (TW_M_CELL = 4 doubles, 64-byte aligned matrix), so the AVX2 kernel loads each
 * cell with one 32-byte load and accumulates all three channels with one FMA; the portable
 * kernel does the same sums channel by channel.  Both sum every vertex in one fixed order
 * (faces, then V entries, then ρ̃ entries in chunks), so results do not depend on threads. */
#include <stdint.h>
#include <string.h>

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#include <immintrin.h>
#define TW_BILINEAR_HAVE_AVX2 1
#endif

#include "format/common/kernels_internal.h"
#include "solver/render/bilinear_internal.h"

enum { TW_BL_CHUNK = 256 };   /* ρ̃ entries of one face mapped to columns at a time */
enum { TW_BL_MAX_FACES = 6 }; /* faces of the largest domain (cube) */

/* Returns log2 of the basis functions per face, n2 = 4^L: face = index >> shift and the
 * face index = index & (n2 − 1), cheaper than a 64-bit division per coefficient. */
static inline unsigned tw_bl_shift(const tw_contracted *m)
{
    return 2 * m->level;
}

/* Maps the ρ̃ entries [c0, c1) of one face to cell offsets in a row of M and their values;
 * entries outside the contraction are skipped.  Returns how many were mapped.  Inlined
 * into each kernel (the AVX2 one compiles it with VEX encoding: called out of line, it ran
 * SSE code with the accumulators live in ymm registers and cost up to 40% on real rows). */
__attribute__((always_inline)) static inline size_t
tw_bl_map(const tw_contracted *m, const uint32_t *ri, const float *rv, size_t c0, size_t c1,
          int32_t *col, double *val)
{
    size_t nc = 0;
    for (size_t b = c0; b < c1; b++) {
        int32_t q = m->col_of[ri[b] & (m->n2 - 1)];
        if (q < 0) continue;
        col[nc] = TW_M_CELL * q;
        val[nc++] = rv[b];
    }
    return nc;
}

/* One face's share of a vertex: V entries [e0, e1) and ρ̃ entries [k0, k1) on face f. */
typedef struct tw_bl_seg {
    size_t f, e0, e1, k0, k1;
} tw_bl_seg;

/* Splits a vertex's sorted V and ρ̃ lists into per-face segments (faces present in V, in
 * order); returns how many were written (at most m->faces, and never more than `cap`). */
__attribute__((always_inline)) static inline size_t
tw_bl_segments(const tw_contracted *m, const uint32_t *vi, size_t nv, const uint32_t *ri,
               size_t nr, tw_bl_seg *seg, size_t cap)
{
    size_t ka = 0, ns = 0;
    unsigned sh = tw_bl_shift(m);
    /* rows are sorted by index (scene invariant 5), so faces come in order in both lists */
    for (size_t e = 0; e < nv && ns < cap;) {
        size_t f = vi[e] >> sh, e1 = e;
        while (e1 < nv && vi[e1] >> sh == f) e1++;
        while (ka < nr && ri[ka] >> sh < f) ka++;
        size_t kb = ka;
        while (kb < nr && ri[kb] >> sh == f) kb++;
        seg[ns++] = (tw_bl_seg){f, e, e1, ka, kb};
        e = e1;
        ka = kb;
    }
    return ns;
}

/* Portable row sum: s[ch] = Σ_b val[b]·Mr[col[b] + ch]. */
static inline void tw_bl_row_portable(const double *Mr, const int32_t *col, const double *val,
                                      size_t nc, double s[3])
{
    double s0 = 0, s1 = 0, s2 = 0;
    for (size_t b = 0; b < nc; b++) {
        const double *c = Mr + col[b];
        double w = val[b];
        s0 += w * c[0], s1 += w * c[1], s2 += w * c[2];
    }
    s[0] = s0, s[1] = s1, s[2] = s2;
}

/* Portable kernel; see bilinear_internal.h. */
static void tw_bl_eval_portable(const tw_contracted *m, const uint32_t *vi, const float *vv,
                                size_t nv, const uint32_t *ri, const float *rv, size_t nr,
                                double out[3])
{
    int32_t col[TW_BL_CHUNK];
    double val[TW_BL_CHUNK];
    tw_bl_seg seg[TW_BL_MAX_FACES];
    double a0 = 0, a1 = 0, a2 = 0;
    size_t mask = m->n2 - 1, stride = m->rows * m->cols * TW_M_CELL;
    size_t ns = tw_bl_segments(m, vi, nv, ri, nr, seg, TW_BL_MAX_FACES);
    for (size_t g = 0; g < ns; g++) {
        const double *M = m->m + seg[g].f * stride;
        for (size_t c0 = seg[g].k0; c0 < seg[g].k1; c0 += TW_BL_CHUNK) {
            size_t c1 = c0 + TW_BL_CHUNK < seg[g].k1 ? c0 + TW_BL_CHUNK : seg[g].k1;
            size_t nc = tw_bl_map(m, ri, rv, c0, c1, col, val);
            for (size_t a = seg[g].e0; a < seg[g].e1; a++) {
                int32_t row = m->row_of[vi[a] & mask];
                if (row < 0) continue;
                double sum[3];
                tw_bl_row_portable(M + (size_t)row * m->cols * TW_M_CELL, col, val, nc, sum);
                double x = vv[a];
                a0 += x * sum[0], a1 += x * sum[1], a2 += x * sum[2];
            }
        }
    }
    out[0] = a0, out[1] = a1, out[2] = a2;
}

#if defined(TW_BILINEAR_HAVE_AVX2)
/* AVX2 + FMA kernel: the same walk, one 32-byte load and one FMA per cell, four accumulators
 * per row so consecutive cells do not wait on the FMA latency, two on rows under 8 cells
 * (fewer adds at the end of the row).  docs/RESULTS.md has the A/B runs. */
__attribute__((target("avx2,fma"))) static void
tw_bl_eval_avx2(const tw_contracted *m, const uint32_t *vi, const float *vv, size_t nv,
                const uint32_t *ri, const float *rv, size_t nr, double out[3])
{
    int32_t col[TW_BL_CHUNK];
    double val[TW_BL_CHUNK];
    tw_bl_seg seg[TW_BL_MAX_FACES];
    __m256d acc = _mm256_setzero_pd();
    const int32_t *row_of = m->row_of;
    const size_t mask = m->n2 - 1, rowlen = m->cols * TW_M_CELL, stride = m->rows * rowlen;
    size_t ns = tw_bl_segments(m, vi, nv, ri, nr, seg, TW_BL_MAX_FACES);
    for (size_t g = 0; g < ns; g++) {
        const double *M = m->m + seg[g].f * stride;
        for (size_t c0 = seg[g].k0; c0 < seg[g].k1; c0 += TW_BL_CHUNK) {
            size_t c1 = c0 + TW_BL_CHUNK < seg[g].k1 ? c0 + TW_BL_CHUNK : seg[g].k1;
            size_t nc = tw_bl_map(m, ri, rv, c0, c1, col, val);
            for (size_t a = seg[g].e0; a < seg[g].e1; a++) {
                int32_t row = row_of[vi[a] & mask];
                if (row < 0) continue;
                const double *Mr = M + (size_t)row * rowlen;
                __m256d s0 = _mm256_setzero_pd(), s1 = _mm256_setzero_pd();
                size_t b = 0;
                if (nc < 8) { /* short rows: two accumulators, fewer adds */
                    for (; b + 2 <= nc; b += 2) {
                        s0 = _mm256_fmadd_pd(_mm256_set1_pd(val[b]),
                                             _mm256_load_pd(Mr + col[b]), s0);
                        s1 = _mm256_fmadd_pd(_mm256_set1_pd(val[b + 1]),
                                             _mm256_load_pd(Mr + col[b + 1]), s1);
                    }
                    if (b < nc)
                        s0 = _mm256_fmadd_pd(_mm256_set1_pd(val[b]),
                                             _mm256_load_pd(Mr + col[b]), s0);
                    acc = _mm256_fmadd_pd(_mm256_set1_pd((double)vv[a]),
                                          _mm256_add_pd(s0, s1), acc);
                    continue;
                }
                __m256d s2 = _mm256_setzero_pd(), s3 = _mm256_setzero_pd();
                for (; b + 4 <= nc; b += 4) {
                    s0 = _mm256_fmadd_pd(_mm256_set1_pd(val[b]), _mm256_load_pd(Mr + col[b]), s0);
                    s1 = _mm256_fmadd_pd(_mm256_set1_pd(val[b + 1]),
                                         _mm256_load_pd(Mr + col[b + 1]), s1);
                    s2 = _mm256_fmadd_pd(_mm256_set1_pd(val[b + 2]),
                                         _mm256_load_pd(Mr + col[b + 2]), s2);
                    s3 = _mm256_fmadd_pd(_mm256_set1_pd(val[b + 3]),
                                         _mm256_load_pd(Mr + col[b + 3]), s3);
                }
                for (; b < nc; b++)
                    s0 = _mm256_fmadd_pd(_mm256_set1_pd(val[b]), _mm256_load_pd(Mr + col[b]), s0);
                __m256d s = _mm256_add_pd(_mm256_add_pd(s0, s1), _mm256_add_pd(s2, s3));
                acc = _mm256_fmadd_pd(_mm256_set1_pd((double)vv[a]), s, acc);
            }
        }
    }
    double r[4];
    _mm256_storeu_pd(r, acc);
    out[0] = r[0], out[1] = r[1], out[2] = r[2];
}

#endif

void tw_contracted_eval_with(int kernel, const tw_contracted *m, const uint32_t *vi,
                             const float *vv, size_t nv, const uint32_t *ri, const float *rv,
                             size_t nr, double out[3])
{
#if defined(TW_BILINEAR_HAVE_AVX2)
    if (kernel != TW_BILINEAR_PORTABLE && tw_kernels_avx2_fma()) {
        tw_bl_eval_avx2(m, vi, vv, nv, ri, rv, nr, out);
        return;
    }
#else
    (void)kernel;
#endif
    tw_bl_eval_portable(m, vi, vv, nv, ri, rv, nr, out);
}

void tw_contracted_eval(const tw_contracted *m, const uint32_t *vi, const float *vv, size_t nv,
                        const uint32_t *ri, const float *rv, size_t nr, double out[3])
{
    tw_contracted_eval_with(TW_BILINEAR_AUTO, m, vi, vv, nv, ri, rv, nr, out);
}

uint64_t tw_contracted_cells(const tw_contracted *m, const uint32_t *vi, size_t nv,
                             const uint32_t *ri, size_t nr)
{
    tw_bl_seg seg[TW_BL_MAX_FACES];
    uint64_t cells = 0;
    size_t mask = m->n2 - 1, ns = tw_bl_segments(m, vi, nv, ri, nr, seg, TW_BL_MAX_FACES);
    for (size_t g = 0; g < ns; g++) {
        uint64_t rows = 0, cols = 0;
        for (size_t a = seg[g].e0; a < seg[g].e1; a++) rows += m->row_of[vi[a] & mask] >= 0;
        for (size_t b = seg[g].k0; b < seg[g].k1; b++) cols += m->col_of[ri[b] & mask] >= 0;
        cells += rows * cols;
    }
    return cells;
}

const char *tw_bilinear_kernel(void)
{
#if defined(TW_BILINEAR_HAVE_AVX2)
    if (tw_kernels_avx2_fma()) return "avx2";
#endif
    return "portable";
}
