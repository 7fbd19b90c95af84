/* factor_sparse.c — the exact 1D factor tensor without the dense F³ array (factor_internal.h).
 *
 * One first-slot function f at a time: with w_f the finest coefficients of f (w_f[x] =
 * ⟨f, φ_{L,x}⟩ weights, from the frame of unit vectors),
 *     R1_f[y][z] = Σ_x w_f[x] q2[y − x][z − x]
 * only on the window (supp w_f + the band of q2)², then the analysis along y and along z as
 * in the dense path (tw_factor_frame_window, which transforms only the nonzero range of a
 * vector).  Only translate triples whose supports overlap are touched, so the cost is about
 * F·(window + L·N)·2N·(F + 2^L) flops and the memory is the stored entries plus O(F·2^L)
 * scratch per thread.  Values with |c| below a provisional floor (TW_FACTOR_FLOOR times the
 * largest |c| of one finest-level slab, a lower bound of the final floor) are never stored;
 * the final floor is applied once every slab is known.  Every value is computed by one
 * thread in a fixed order, so the result does not depend on the thread count. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "precompute/tensor/factor_internal.h"

/* Entries of one slab: g << 16 | h and the value. */
typedef struct fs_buf {
    uint32_t *gh;  /* packed second/third frame index */
    double *v;     /* values */
    size_t n, cap; /* used, allocated */
} fs_buf;

/* Figures of one slab. */
typedef struct fs_stat {
    double max_abs;      /* largest |c| of the slab (every block) */
    uint64_t floored;    /* weighted count of values at or below the threshold */
    double max_floored;  /* largest of them */
    uint64_t weighted;   /* Σ weight of the stored values */
} fs_stat;

/* Read-only context shared by the slabs. */
typedef struct fs_ctx {
    const tw_mask *m;        /* the three masks */
    unsigned L, D;           /* levels, descriptors per slot */
    size_t n, F;             /* 2^L, frame size */
    size_t nq;               /* nonzeros of q2 */
    const size_t *qd1, *qd2; /* their offsets d1, d2 */
    const size_t *qe1, *qe2; /* offsets within the cyclic marginal ranges */
    const double *qv;        /* their values */
    size_t a1, w1, a2, w2;   /* cyclic marginal ranges of q2 (start, width) */
    const double *W0;        /* F·n finest coefficients of the first slot's functions */
    const size_t *ss, *sw;   /* their cyclic supports (start, width) */
    const unsigned *desc;    /* descriptor 2·level + type of each frame index */
    const uint8_t *weight;   /* D³ weights or NULL */
} fs_ctx;

/* Per-thread scratch. */
typedef struct fs_scr {
    double *R1, *R2, *xv, *out, *col; /* n², F·n, n, F, n */
    tw_frame_range *rng;              /* L */
} fs_scr;

/* Appends one entry; returns 0 or -1 (out of memory). */
static int fs_push(fs_buf *b, uint32_t gh, double v)
{
    if (b->n == b->cap) {
        size_t cap = b->cap ? 2 * b->cap : 256;
        uint32_t *a = realloc(b->gh, cap * sizeof *a);
        if (!a) return -1;
        b->gh = a;
        double *c = realloc(b->v, cap * sizeof *c);
        if (!c) return -1;
        b->v = c;
        b->cap = cap;
    }
    b->gh[b->n] = gh;
    b->v[b->n] = v;
    b->n++;
    return 0;
}

/* Returns the width of the smallest range holding every nonzero of x[0..w) and its start in
 * *start: cyclic when `cyclic` (x is a whole period), else linear; 0 when x is all zero. */
static size_t fs_range(const double *x, size_t w, int cyclic, size_t *start)
{
    size_t lo = w, hi = 0;
    for (size_t i = 0; i < w; i++)
        if (x[i] != 0.0) {
            if (lo == w) lo = i;
            hi = i;
        }
    *start = 0;
    if (lo == w) return 0;
    if (!cyclic) {
        *start = lo;
        return hi - lo + 1;
    }
    /* longest cyclic run of zeros: inside (lo, hi) or the wrap-around one */
    size_t best = lo + (w - 1 - hi), best_end = lo, run = 0;
    for (size_t i = lo; i <= hi; i++) {
        if (x[i] == 0.0) {
            if (++run > best) best = run, best_end = i + 1;
        } else {
            run = 0;
        }
    }
    *start = best_end % w;
    return w - best;
}

/* Visits the outputs recorded in rng (level ascending, φ then ψ, translates ascending) in
 * ascending frame index: runs the statement for each index IDX, then zeroes out[IDX]. */
#define FS_EACH_OUTPUT(L, rng, out, IDX, ...)                                              \
    for (unsigned l_ = 0; l_ < (L); l_++)                                                 \
        for (unsigned ty_ = 0; ty_ < 2; ty_++) {                                          \
            size_t p_ = (size_t)1 << l_, f_ = (rng)[l_].first, c_ = (rng)[l_].count;      \
            size_t seg_[2][2] = {{f_, f_ + c_ > p_ ? p_ : f_ + c_},                       \
                                 {0, f_ + c_ > p_ ? f_ + c_ - p_ : 0}};                   \
            for (int k_ = 1; k_ >= 0; k_--)                                               \
                for (size_t t_ = seg_[k_][0]; t_ < seg_[k_][1]; t_++) {                   \
                    size_t IDX = tw_factor_index(l_, ty_, t_);                            \
                    __VA_ARGS__;                                                          \
                    (out)[IDX] = 0.0;                                                     \
                }                                                                         \
        }

/* Computes the slab of first-slot function f: stores values above thr of blocks with
 * weight > 0 in b and its figures in st; returns 0 or -1 (out of memory). */
static int fs_slab(const fs_ctx *c, size_t f, fs_scr *w, double thr, fs_buf *b, fs_stat *st)
{
    memset(st, 0, sizeof *st);
    const size_t n = c->n, F = c->F, s = c->ss[f], len = c->sw[f];
    if (!len) return 0;
    size_t wy = len + c->w1 - 1, wz = len + c->w2 - 1, y0 = (s + c->a1) % n, z0 = (s + c->a2) % n;
    int fy = wy >= n, fz = wz >= n;
    if (fy) wy = n, y0 = 0;
    if (fz) wz = n, z0 = 0;
    /* axis 1 */
    memset(w->R1, 0, wy * wz * sizeof *w->R1);
    const double *wf = c->W0 + f * n;
    for (size_t i = 0; i < len; i++) {
        size_t x = (s + i) % n;
        double wv = wf[x];
        if (wv == 0.0) continue;
        for (size_t q = 0; q < c->nq; q++) {
            size_t yy, zz;
            if (fy) yy = x + c->qd1[q] >= n ? x + c->qd1[q] - n : x + c->qd1[q];
            else yy = i + c->qe1[q];
            if (fz) zz = x + c->qd2[q] >= n ? x + c->qd2[q] - n : x + c->qd2[q];
            else zz = i + c->qe2[q];
            w->R1[yy * wz + zz] += wv * c->qv[q];
        }
    }
    /* axis 2: R2[g][zz] */
    memset(w->R2, 0, F * wz * sizeof *w->R2);
    for (size_t zz = 0; zz < wz; zz++) {
        for (size_t yy = 0; yy < wy; yy++) w->col[yy] = w->R1[yy * wz + zz];
        size_t st0, ln = fs_range(w->col, wy, fy, &st0);
        if (!ln) continue;
        for (size_t k = 0; k < ln; k++) w->xv[(y0 + (st0 + k) % wy) % n] = w->col[(st0 + k) % wy];
        tw_factor_frame_window(&c->m[1], c->L, w->xv, (y0 + st0) % n, ln, w->out, w->rng);
        for (size_t k = 0; k < ln; k++) w->xv[(y0 + (st0 + k) % wy) % n] = 0.0;
        FS_EACH_OUTPUT(c->L, w->rng, w->out, g, w->R2[g * wz + zz] = w->out[g])
    }
    /* axis 3 and storage */
    const size_t sf = c->desc[f], D = c->D;
    for (size_t g = 0; g < F; g++) {
        const double *row = w->R2 + g * wz;
        size_t st0, ln = fs_range(row, wz, fz, &st0);
        if (!ln) continue;
        for (size_t k = 0; k < ln; k++) w->xv[(z0 + (st0 + k) % wz) % n] = row[(st0 + k) % wz];
        tw_factor_frame_window(&c->m[2], c->L, w->xv, (z0 + st0) % n, ln, w->out, w->rng);
        for (size_t k = 0; k < ln; k++) w->xv[(z0 + (st0 + k) % wz) % n] = 0.0;
        const size_t og = (sf * D + c->desc[g]) * D;
        int oom = 0;
        FS_EACH_OUTPUT(c->L, w->rng, w->out, h, {
            double v = w->out[h], av = fabs(v);
            if (v != 0.0) {
                unsigned wt = c->weight ? c->weight[og + c->desc[h]] : 1u;
                if (av > st->max_abs) st->max_abs = av;
                if (av <= thr) {
                    st->floored += wt;
                    if (wt && av > st->max_floored) st->max_floored = av;
                } else if (wt) {
                    if (fs_push(b, (uint32_t)(g << 16 | h), v)) oom = 1;
                    st->weighted += wt;
                }
            }
        })
        if (oom) return -1;
    }
    return 0;
}

/* Frees the scratch of one thread. */
static void fs_scr_free(fs_scr *w)
{
    free(w->R1);
    free(w->R2);
    free(w->xv);
    free(w->out);
    free(w->col);
    free(w->rng);
}

/* Allocates the scratch of one thread; returns 0 or -1. */
static int fs_scr_alloc(fs_scr *w, size_t n, size_t F, unsigned L)
{
    w->R1 = malloc(n * n * sizeof *w->R1);
    w->R2 = malloc(F * n * sizeof *w->R2);
    w->xv = calloc(n, sizeof *w->xv);
    w->out = calloc(F, sizeof *w->out);
    w->col = malloc(n * sizeof *w->col);
    w->rng = malloc(L * sizeof *w->rng);
    return (w->R1 && w->R2 && w->xv && w->out && w->col && w->rng) ? 0 : -1;
}

/* Builds the q2 nonzero list and marginal ranges into c (arrays malloc'd into *mem); 0/-1. */
static int fs_q2_list(fs_ctx *c, const double *q2, size_t **mem, double **qv)
{
    const size_t n = c->n;
    double *mark = calloc(2 * n, sizeof *mark);
    size_t nq = 0;
    if (!mark) return -1;
    for (size_t i = 0; i < n * n; i++)
        if (q2[i] != 0.0) nq++, mark[i / n] = 1.0, mark[n + i % n] = 1.0;
    c->w1 = fs_range(mark, n, 1, &c->a1);
    c->w2 = fs_range(mark + n, n, 1, &c->a2);
    free(mark);
    *mem = malloc((4 * nq + 1) * sizeof **mem);
    *qv = malloc((nq + 1) * sizeof **qv);
    if (!*mem || !*qv) return -1;
    size_t *d1 = *mem, *d2 = d1 + nq, *e1 = d2 + nq, *e2 = e1 + nq, k = 0;
    for (size_t i = 0; i < n * n; i++)
        if (q2[i] != 0.0) {
            d1[k] = i / n, d2[k] = i % n;
            e1[k] = (d1[k] + n - c->a1) % n, e2[k] = (d2[k] + n - c->a2) % n;
            (*qv)[k++] = q2[i];
        }
    c->nq = nq, c->qd1 = d1, c->qd2 = d2, c->qe1 = e1, c->qe2 = e2, c->qv = *qv;
    return 0;
}

/* Computes the finest coefficients and supports of the first slot's functions; 0/-1. */
static int fs_rows(fs_ctx *c, double *W0, size_t *ss, size_t *sw)
{
    const size_t n = c->n, F = c->F;
    double *xv = calloc(n, sizeof *xv), *out = calloc(F, sizeof *out);
    tw_frame_range *rng = malloc(c->L * sizeof *rng);
    if (!xv || !out || !rng) {
        free(xv), free(out), free(rng);
        return -1;
    }
    for (size_t x = 0; x < n; x++) {
        xv[x] = 1.0;
        tw_factor_frame_window(&c->m[0], c->L, xv, x, 1, out, rng);
        xv[x] = 0.0;
        FS_EACH_OUTPUT(c->L, rng, out, f, W0[f * n + x] = out[f])
    }
    for (size_t f = 0; f < F; f++) sw[f] = fs_range(W0 + f * n, n, 1, &ss[f]);
    free(xv), free(out), free(rng);
    return 0;
}

/* Computes the stored blocks; see header. */
tw_result tw_factor_sparse_compute(const tw_mask m[3], unsigned L, unsigned threads,
                                   const uint8_t *weight, uint64_t max_weighted,
                                   tw_factor_sparse *out, tw_error *err)
{
    if (!out || !m) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "factor tensor: NULL argument");
    memset(out, 0, sizeof *out);
    if (L < 1 || L > TW_FACTOR_SPARSE_MAX_LEVEL)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "factor tensor: levels %u outside 1..%d",
                            L, TW_FACTOR_SPARSE_MAX_LEVEL);
    if (threads < 1) threads = 1;
    long k2, k3;
    double tau_err = tw_placement_tau(m, &k2, &k3), *q2 = NULL;
    tw_result r = tw_factor_q2(m, L, k2, k3, &q2, &out->cc_residual, out->tau, err);
    if (r != TW_OK) return r;
    const size_t n = (size_t)1 << L, F = 2 * n - 2;
    const unsigned D = 2 * L;
    fs_ctx c = {.m = m, .L = L, .D = D, .n = n, .F = F, .weight = weight};
    size_t *qmem = NULL, *ss = malloc(F * sizeof *ss), *sw = malloc(F * sizeof *sw);
    double *qv = NULL, *W0 = calloc(F * n, sizeof *W0);
    unsigned *desc = malloc(F * sizeof *desc);
    fs_buf *bufs = calloc(F, sizeof *bufs);
    size_t nb = (size_t)D * D * D;
    out->n = calloc(nb, sizeof *out->n);
    out->tp = calloc(nb, sizeof *out->tp);
    out->v = calloc(nb, sizeof *out->v);
    out->D = D;
    int fail = 0;
    if (!ss || !sw || !W0 || !desc || !bufs || !out->n || !out->tp || !out->v ||
        fs_q2_list(&c, q2, &qmem, &qv) || fs_rows(&c, W0, ss, sw))
        fail = 1;
    free(q2);
    for (unsigned l = 0; l < L && !fail; l++)
        for (unsigned ty = 0; ty < 2; ty++)
            for (size_t t = 0; t < ((size_t)1 << l); t++) desc[tw_factor_index(l, ty, t)] = 2 * l + ty;
    c.W0 = W0, c.ss = ss, c.sw = sw, c.desc = desc;
    /* provisional floor from the slab of the first finest φ */
    double thr = 0.0;
    if (!fail) {
        fs_scr w0;
        memset(&w0, 0, sizeof w0);
        fs_buf tmp = {0};
        fs_stat st0;
        if (fs_scr_alloc(&w0, n, F, L) || fs_slab(&c, tw_factor_index(L - 1, 0, 0), &w0, INFINITY, &tmp, &st0))
            fail = 1;
        else thr = TW_FACTOR_FLOOR * st0.max_abs;
        fs_scr_free(&w0);
        free(tmp.gh), free(tmp.v);
    }
    double mx = 0.0, mfl = 0.0;
    uint64_t floored = 0, weighted = 0;
    int over = 0;
    if (!fail) {
#pragma omp parallel num_threads(threads)
        {
            fs_scr w;
            memset(&w, 0, sizeof w);
            int ok = !fs_scr_alloc(&w, n, F, L);
            if (!ok) {
#pragma omp atomic write
                fail = 1;
            }
#pragma omp for schedule(dynamic, 1) reduction(max : mx, mfl) reduction(+ : floored)
            for (size_t f = 0; f < F; f++) {
                int stop;
#pragma omp atomic read
                stop = over;
                if (!ok || stop) continue;
                fs_stat st;
                if (fs_slab(&c, f, &w, thr, &bufs[f], &st)) {
#pragma omp atomic write
                    fail = 1;
                    continue;
                }
                if (st.max_abs > mx) mx = st.max_abs;
                if (st.max_floored > mfl) mfl = st.max_floored;
                floored += st.floored;
                uint64_t now;
#pragma omp atomic capture
                now = weighted += st.weighted;
                if (now > max_weighted) {
#pragma omp atomic write
                    over = 1;
                }
            }
            fs_scr_free(&w);
        }
    }
    /* final floor and distribution into the blocks, f ascending (translates ascending) */
    const double fl = TW_FACTOR_FLOOR * mx;
    for (size_t f = 0; f < F && !fail && !over; f++)
        for (size_t i = 0; i < bufs[f].n; i++) {
            size_t g = bufs[f].gh[i] >> 16, h = bufs[f].gh[i] & 0xffffu;
            size_t o = ((size_t)desc[f] * D + desc[g]) * D + desc[h];
            double av = fabs(bufs[f].v[i]);
            if (av <= fl) {
                floored += weight ? weight[o] : 1u;
                if (av > mfl) mfl = av;
                bufs[f].gh[i] = UINT32_MAX; /* dropped */
            } else {
                out->n[o]++;
            }
        }
    for (size_t o = 0; o < nb && !fail && !over; o++) {
        if (!out->n[o]) continue;
        out->tp[o] = malloc(out->n[o] * sizeof *out->tp[o]);
        out->v[o] = malloc(out->n[o] * sizeof *out->v[o]);
        if (!out->tp[o] || !out->v[o]) fail = 1;
        out->entries += out->n[o];
        out->n[o] = 0;
    }
    for (size_t f = 0; f < F && !fail && !over; f++) {
        for (size_t i = 0; i < bufs[f].n; i++) {
            if (bufs[f].gh[i] == UINT32_MAX) continue;
            size_t g = bufs[f].gh[i] >> 16, h = bufs[f].gh[i] & 0xffffu;
            size_t o = ((size_t)desc[f] * D + desc[g]) * D + desc[h];
            size_t lf = desc[f] / 2, lg = desc[g] / 2, lh = desc[h] / 2;
            uint32_t tf = (uint32_t)(f - tw_factor_index((unsigned)lf, desc[f] % 2, 0));
            uint32_t tg = (uint32_t)(g - tw_factor_index((unsigned)lg, desc[g] % 2, 0));
            uint32_t th = (uint32_t)(h - tw_factor_index((unsigned)lh, desc[h] % 2, 0));
            out->tp[o][out->n[o]] = tw_factor_tp(tf, tg, th);
            out->v[o][out->n[o]++] = bufs[f].v[i];
        }
        free(bufs[f].gh), free(bufs[f].v);
        bufs[f].gh = NULL, bufs[f].v = NULL;
    }
    for (size_t f = 0; bufs && f < F; f++) free(bufs[f].gh), free(bufs[f].v);
    free(bufs), free(qmem), free(qv), free(ss), free(sw), free(W0), free(desc);
    if (fail || over) {
        tw_factor_sparse_free(out);
        if (over)
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                                "factor tensor at L = %u: more than %llu 1D factor entries (the "
                                "memory limit; counted over every orientation stored)",
                                L, (unsigned long long)max_weighted);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "factor tensor: out of memory at L = %u", L);
    }
    out->L = L, out->F = F, out->D = D;
    out->max_abs = mx, out->floor = fl, out->floored = floored, out->max_floored = mfl;
    for (int q = 0; q < 3; q++) out->centre[q] = tw_mask_centre(&m[q]);
    out->tau_error = tau_err;
    return TW_OK;
}

/* Copies the stored blocks of a dense tensor; see header. */
tw_result tw_factor_sparse_from_dense(const tw_factor1d *d, const uint8_t *weight,
                                      tw_factor_sparse *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    const unsigned L = d->L, D = 2 * L;
    const size_t F = d->F, nb = (size_t)D * D * D;
    out->n = calloc(nb, sizeof *out->n);
    out->tp = calloc(nb, sizeof *out->tp);
    out->v = calloc(nb, sizeof *out->v);
    out->D = D;
    if (!out->n || !out->tp || !out->v) goto oom;
    for (size_t o = 0; o < nb; o++) {
        if (weight && !weight[o]) continue;
        unsigned s[3] = {(unsigned)(o / ((size_t)D * D)), (unsigned)(o / D % D), (unsigned)(o % D)};
        size_t b[3], nt[3];
        for (int q = 0; q < 3; q++) b[q] = tw_factor_index(s[q] / 2, s[q] % 2, 0), nt[q] = (size_t)1 << (s[q] / 2);
        for (int pass = 0; pass < 2; pass++) {
            size_t k = 0;
            for (size_t a = 0; a < nt[0]; a++)
                for (size_t bb = 0; bb < nt[1]; bb++) {
                    const double *row = d->c + ((b[0] + a) * F + b[1] + bb) * F + b[2];
                    for (size_t e = 0; e < nt[2]; e++)
                        if (row[e] != 0.0) {
                            if (pass) {
                                out->tp[o][k] = tw_factor_tp((uint32_t)a, (uint32_t)bb, (uint32_t)e);
                                out->v[o][k] = row[e];
                            }
                            k++;
                        }
                }
            if (!pass) {
                out->n[o] = k;
                out->entries += k;
                if (!k) break;
                out->tp[o] = malloc(k * sizeof *out->tp[o]);
                out->v[o] = malloc(k * sizeof *out->v[o]);
                if (!out->tp[o] || !out->v[o]) goto oom;
            }
        }
    }
    out->L = L, out->F = F, out->D = D;
    out->max_abs = d->max_abs, out->floor = d->floor, out->floored = d->floored;
    out->max_floored = d->max_floored, out->cc_residual = d->cc_residual;
    for (int q = 0; q < 3; q++) out->centre[q] = d->centre[q];
    out->tau[0] = d->tau[0], out->tau[1] = d->tau[1], out->tau_error = d->tau_error;
    return TW_OK;
oom:
    tw_factor_sparse_free(out);
    return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "factor tensor: out of memory (blocks)");
}

/* Frees and zeroes. */
void tw_factor_sparse_free(tw_factor_sparse *s)
{
    if (!s) return;
    if (s->n) {
        size_t nb = (size_t)s->D * s->D * s->D;
        if (s->tp)
            for (size_t o = 0; o < nb; o++) free(s->tp[o]);
        if (s->v)
            for (size_t o = 0; o < nb; o++) free(s->v[o]);
    }
    free(s->n);
    free(s->tp);
    free(s->v);
    memset(s, 0, sizeof *s);
}
