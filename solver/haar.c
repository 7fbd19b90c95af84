/* haar.c — the Haar triple product in closed form (Ng, Ramamoorthi, Hanrahan 2004), with no
 * tensor file: the baseline every high-order path is measured against.
 *
 * For the 2D nonstandard Haar basis on a face (φ0 ≡ 1; a wavelet of level l has amplitude
 * 2^l on its square of side 2^-l), C_ijk = ∫ Ψ_i Ψ_j Ψ_k is nonzero only when
 *   1. i = j = k = φ0:                                  C = 1;
 *   2. two are the same wavelet w and the third is φ0 or a strictly coarser wavelet whose
 *      square contains w's square:                      C = the third's value on w's square;
 *   3. the three are the three distinct wavelets (ad, da, dd) of one node:  C = 2^l.
 * So per vertex B = V0 L0 ρ0 + Σ_w [V_w ρ_w P_L(w) + V_w L_w P_ρ(w) + L_w ρ_w P_V(w)]
 *                 + Σ_nodes 2^l Σ_{perm (a,b,c) of types} V_a L_b ρ_c,
 * where P_f(w) is f's value on w's square from φ0 and all coarser wavelets (its "parent
 * sum").  The light's parent sums are computed once for all nodes; the vertex's V and ρ are
 * scattered into dense scratch arrays and their parent sums walk the ≤ L ancestors, so a
 * vertex costs O((nV + nρ)·L).
 *
 * Node numbering per face: node (l, ty, tx) ↦ (4^l − 1)/3 + ty·2^l + tx.  Basis index of a
 * node's wavelets (block size s = 2^l): ad = ty·N + s + tx, da = (s+ty)·N + tx,
 * dd = (s+ty)·N + s + tx.  ψ (PyWavelets' haar) is + on the first half, − on the second. */
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/render_internal.h"

/* A wavelet basis index decoded into its node. */
typedef struct haar_node {
    unsigned level; /* l */
    unsigned type;  /* 1 ad, 2 da, 3 dd */
    unsigned ty;    /* translate along v (rows) */
    unsigned tx;    /* translate along u (columns) */
} haar_node;

/* Decodes face basis index b > 0 of a face of side N into its node. */
static inline haar_node haar_decode(unsigned b, unsigned side_log)
{
    unsigned row = b >> side_log, col = b & ((1u << side_log) - 1);
    unsigned m = row > col ? row : col;
    unsigned l = 31u - (unsigned)__builtin_clz(m);
    unsigned s = 1u << l;
    haar_node n;
    n.level = l;
    if (row < s) {
        n.type = 1, n.ty = row, n.tx = col - s;
    } else if (col < s) {
        n.type = 2, n.ty = row - s, n.tx = col;
    } else {
        n.type = 3, n.ty = row - s, n.tx = col - s;
    }
    return n;
}

/* Returns the face basis index of the wavelet of `type` (1..3) at node (l, ty, tx). */
static inline unsigned haar_index(unsigned type, unsigned l, unsigned ty, unsigned tx,
                                  unsigned side_log)
{
    unsigned s = 1u << l;
    switch (type) {
    case 1: return (ty << side_log) + s + tx;
    case 2: return ((s + ty) << side_log) + tx;
    default: return ((s + ty) << side_log) + s + tx;
    }
}

/* Returns node (l, ty, tx)'s number within its face. */
static inline size_t haar_node_number(unsigned l, unsigned ty, unsigned tx)
{
    return (((size_t)1 << (2 * l)) - 1) / 3 + ((size_t)ty << l) + tx;
}

/* Returns the parent sum of the dense scalar face array d at node n: φ0 plus every strictly
 * coarser wavelet's value on n's square. */
static inline double haar_parent_sum(const double *d, haar_node n, unsigned side_log)
{
    double p = d[0];
    for (unsigned lp = 0; lp < n.level; lp++) {
        unsigned sh = n.level - lp;
        unsigned ay = n.ty >> sh, ax = n.tx >> sh;
        double sy = ((n.ty >> (sh - 1)) & 1) ? -1.0 : 1.0;
        double sx = ((n.tx >> (sh - 1)) & 1) ? -1.0 : 1.0;
        double amp = (double)(1u << lp);
        double ad = d[haar_index(1, lp, ay, ax, side_log)];
        double da = d[haar_index(2, lp, ay, ax, side_log)];
        double dd = d[haar_index(3, lp, ay, ax, side_log)];
        if (ad != 0 || da != 0 || dd != 0) p += amp * (sx * ad + sy * da + sx * sy * dd);
    }
    return p;
}

tw_result tw_haar_prepare(const tw_light *light, tw_haar_light *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    unsigned L = light->dom.level, N = light->side;
    size_t n2 = (size_t)N * N, nodes = (n2 - 1) / 3;
    out->faces = light->faces;
    out->level = L;
    out->side = N;
    out->count = light->count;
    out->coef = light->coef;
    out->parent = calloc(3 * (nodes ? nodes : 1) * light->faces, sizeof *out->parent);
    if (!out->parent)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "haar: out of memory for parent sums");
    for (unsigned f = 0; f < light->faces; f++) {
        const double *c = light->coef + 3 * f * n2;
        double *P = out->parent + 3 * f * nodes;
        if (L == 0) continue;
        for (int ch = 0; ch < 3; ch++) P[ch] = c[ch]; /* node (0,0,0): φ0 only */
        for (unsigned l = 1; l < L; l++) {
            unsigned s = 1u << l;
            for (unsigned ty = 0; ty < s; ty++)
                for (unsigned tx = 0; tx < s; tx++) {
                    unsigned py = ty >> 1, px = tx >> 1, lp = l - 1;
                    double sy = (ty & 1) ? -1.0 : 1.0, sx = (tx & 1) ? -1.0 : 1.0;
                    double amp = (double)(1u << lp);
                    const double *pp = P + 3 * haar_node_number(lp, py, px);
                    const double *ad = c + 3 * haar_index(1, lp, py, px, L);
                    const double *da = c + 3 * haar_index(2, lp, py, px, L);
                    const double *dd = c + 3 * haar_index(3, lp, py, px, L);
                    double *q = P + 3 * haar_node_number(l, ty, tx);
                    for (int ch = 0; ch < 3; ch++)
                        q[ch] = pp[ch] + amp * (sx * ad[ch] + sy * da[ch] + sx * sy * dd[ch]);
                }
        }
    }
    return TW_OK;
}

void tw_haar_free(tw_haar_light *h)
{
    if (!h) return;
    free(h->parent);
    h->parent = NULL;
}

size_t tw_haar_scratch_size(const tw_haar_light *h)
{
    return 2 * h->count;
}

void tw_haar_eval(const tw_haar_light *h, const uint32_t *vi, const float *vv, size_t nv,
                  const uint32_t *ri, const float *rv, size_t nr, double *scratch,
                  double out[3])
{
    unsigned L = h->level;
    size_t n2 = (size_t)h->side * h->side, nodes = (n2 - 1) / 3;
    double *dv = scratch, *dr = scratch + h->count;
    for (size_t e = 0; e < nv; e++) dv[vi[e]] = vv[e];
    for (size_t e = 0; e < nr; e++) dr[ri[e]] = rv[e];
    double acc0 = 0, acc1 = 0, acc2 = 0;
    for (size_t e = 0; e < nv; e++) {
        uint32_t w = vi[e];
        size_t f = w / n2;
        unsigned b = (unsigned)(w - f * n2);
        double v = dv[w], r = dr[w];
        const double *Lw = h->coef + 3 * (size_t)w;
        if (b == 0) { /* case 1 */
            acc0 += v * r * Lw[0], acc1 += v * r * Lw[1], acc2 += v * r * Lw[2];
            continue;
        }
        haar_node n = haar_decode(b, L);
        const double *Lf = h->coef + 3 * f * n2;
        const double *rf = dr + f * n2;
        /* case 2 with the light coarser: V_w ρ_w P_L(w) */
        if (r != 0) {
            const double *P = h->parent + 3 * (f * nodes + haar_node_number(n.level, n.ty, n.tx));
            acc0 += v * r * P[0], acc1 += v * r * P[1], acc2 += v * r * P[2];
        }
        /* case 2 with ρ coarser: V_w L_w P_ρ(w) */
        double pr = haar_parent_sum(rf, n, L);
        if (pr != 0) acc0 += v * pr * Lw[0], acc1 += v * pr * Lw[1], acc2 += v * pr * Lw[2];
        /* case 3: the other two types of the node carried by L and ρ */
        unsigned t1 = n.type == 1 ? 2 : 1, t2 = n.type == 3 ? 2 : 3;
        unsigned i1 = haar_index(t1, n.level, n.ty, n.tx, L);
        unsigned i2 = haar_index(t2, n.level, n.ty, n.tx, L);
        double r1 = rf[i1], r2 = rf[i2];
        if (r1 != 0 || r2 != 0) {
            double amp = v * (double)(1u << n.level);
            const double *L1 = Lf + 3 * i1, *L2 = Lf + 3 * i2;
            acc0 += amp * (L1[0] * r2 + L2[0] * r1);
            acc1 += amp * (L1[1] * r2 + L2[1] * r1);
            acc2 += amp * (L1[2] * r2 + L2[2] * r1);
        }
    }
    /* case 2 with V coarser: L_w ρ_w P_V(w) */
    for (size_t e = 0; e < nr; e++) {
        uint32_t w = ri[e];
        size_t f = w / n2;
        unsigned b = (unsigned)(w - f * n2);
        if (b == 0) continue;
        haar_node n = haar_decode(b, L);
        double pv = haar_parent_sum(dv + f * n2, n, L);
        if (pv == 0) continue;
        double r = dr[w];
        const double *Lw = h->coef + 3 * (size_t)w;
        acc0 += r * pv * Lw[0], acc1 += r * pv * Lw[1], acc2 += r * pv * Lw[2];
    }
    for (size_t e = 0; e < nv; e++) dv[vi[e]] = 0;
    for (size_t e = 0; e < nr; e++) dr[ri[e]] = 0;
    out[0] = acc0, out[1] = acc1, out[2] = acc2;
}
