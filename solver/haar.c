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
 * Layout: node (l, ty, tx) ↦ (4^l − 1)/3 + ty·2^l + tx within its face; the wavelets of a
 * node in PyWavelets' layout (block size s = 2^l) are ad = ty·N + s + tx,
 * da = (s+ty)·N + tx, dd = (s+ty)·N + s + tx, and all arrays here are in node-major slot
 * order (render_internal.h) so a walk touches one cache line per ancestor.  ψ (PyWavelets'
 * haar) is + on the first half, − on the second. */
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/render_internal.h"

/* Returns node (l, ty, tx)'s number within its face. */
static inline size_t haar_node_number(unsigned l, unsigned ty, unsigned tx)
{
    return (((size_t)1 << (2 * l)) - 1) / 3 + ((size_t)ty << l) + tx;
}

/* Returns the parent sum of the scalar face array d (slot order) at node (l, ty, tx): φ0
 * plus every strictly coarser wavelet's value on the node's square. */
static inline double haar_parent_sum(const double *d, unsigned l, unsigned ty, unsigned tx)
{
    double p = d[0];
    for (unsigned lp = 0; lp < l; lp++) {
        unsigned sh = l - lp;
        const double *w = d + 1 + 3 * haar_node_number(lp, ty >> sh, tx >> sh);
        if (w[0] == 0 && w[1] == 0 && w[2] == 0) continue;
        double sy = ((ty >> (sh - 1)) & 1) ? -1.0 : 1.0;
        double sx = ((tx >> (sh - 1)) & 1) ? -1.0 : 1.0;
        p += (double)(1u << lp) * (sx * w[0] + sy * w[1] + sx * sy * w[2]);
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
    out->slot = malloc(n2 * sizeof *out->slot);
    out->node = malloc((nodes ? nodes : 1) * sizeof *out->node);
    out->coef = malloc(3 * light->count * sizeof *out->coef);
    out->parent = calloc(3 * (nodes ? nodes : 1) * light->faces, sizeof *out->parent);
    if (!out->slot || !out->node || !out->coef || !out->parent) {
        tw_haar_free(out);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "haar: out of memory for the light");
    }
    out->slot[0] = 0;
    for (unsigned l = 0; l < L; l++) {
        unsigned s = 1u << l;
        for (unsigned ty = 0; ty < s; ty++)
            for (unsigned tx = 0; tx < s; tx++) {
                size_t nd = haar_node_number(l, ty, tx);
                out->node[nd] = l | ty << 5 | tx << 18;
                out->slot[ty * N + s + tx] = (uint32_t)(1 + 3 * nd);
                out->slot[(s + ty) * N + tx] = (uint32_t)(1 + 3 * nd + 1);
                out->slot[(s + ty) * N + s + tx] = (uint32_t)(1 + 3 * nd + 2);
            }
    }
    for (unsigned f = 0; f < light->faces; f++) {
        double *c = out->coef + 3 * f * n2;
        for (size_t b = 0; b < n2; b++)
            for (int ch = 0; ch < 3; ch++)
                c[3 * out->slot[b] + ch] = light->coef[3 * (f * n2 + b) + ch];
        if (L == 0) continue;
        double *P = out->parent + 3 * f * nodes;
        for (int ch = 0; ch < 3; ch++) P[ch] = c[ch]; /* node (0,0,0): φ0 only */
        for (unsigned l = 1; l < L; l++) {
            unsigned s = 1u << l;
            for (unsigned ty = 0; ty < s; ty++)
                for (unsigned tx = 0; tx < s; tx++) {
                    size_t pn = haar_node_number(l - 1, ty >> 1, tx >> 1);
                    double sy = (ty & 1) ? -1.0 : 1.0, sx = (tx & 1) ? -1.0 : 1.0;
                    double amp = (double)(1u << (l - 1));
                    const double *w = c + 3 * (1 + 3 * pn), *pp = P + 3 * pn;
                    double *q = P + 3 * haar_node_number(l, ty, tx);
                    for (int ch = 0; ch < 3; ch++)
                        q[ch] = pp[ch] + amp * (sx * w[ch] + sy * w[3 + ch] + sx * sy * w[6 + ch]);
                }
        }
    }
    return TW_OK;
}

void tw_haar_free(tw_haar_light *h)
{
    if (!h) return;
    free(h->slot);
    free(h->node);
    free(h->coef);
    free(h->parent);
    h->slot = h->node = NULL;
    h->coef = h->parent = NULL;
}

size_t tw_haar_scratch_size(const tw_haar_light *h)
{
    return 2 * h->count;
}

void tw_haar_eval(const tw_haar_light *h, const uint32_t *vi, const float *vv, size_t nv,
                  const uint32_t *ri, const float *rv, size_t nr, double *scratch,
                  double out[3])
{
    size_t n2 = (size_t)h->side * h->side, nodes = (n2 - 1) / 3;
    unsigned shift = 2 * h->level;
    size_t mask = n2 - 1;
    double *dv = scratch, *dr = scratch + h->count;
    /* scatter into slot order: position = face·N² + slot(b) */
    for (size_t e = 0; e < nv; e++) {
        size_t w = vi[e];
        dv[(w >> shift << shift) + h->slot[w & mask]] = vv[e];
    }
    for (size_t e = 0; e < nr; e++) {
        size_t w = ri[e];
        dr[(w >> shift << shift) + h->slot[w & mask]] = rv[e];
    }
    double acc0 = 0, acc1 = 0, acc2 = 0;
    for (size_t e = 0; e < nv; e++) {
        size_t w = vi[e], f = w >> shift, base = f << shift, s = h->slot[w & mask];
        double v = vv[e], r = dr[base + s];
        const double *Lw = h->coef + 3 * (base + s);
        if (s == 0) { /* case 1 */
            acc0 += v * r * Lw[0], acc1 += v * r * Lw[1], acc2 += v * r * Lw[2];
            continue;
        }
        size_t nd = (s - 1) / 3;
        unsigned type = (unsigned)((s - 1) % 3); /* 0 ad, 1 da, 2 dd */
        uint32_t code = h->node[nd];
        unsigned l = code & 31, ty = (code >> 5) & 8191, tx = code >> 18;
        const double *rf = dr + base;
        /* case 2 with the light coarser: V_w ρ_w P_L(w) */
        if (r != 0) {
            const double *P = h->parent + 3 * (f * nodes + nd);
            acc0 += v * r * P[0], acc1 += v * r * P[1], acc2 += v * r * P[2];
        }
        /* case 2 with ρ coarser: V_w L_w P_ρ(w) (no walk when the light has no w) */
        if (Lw[0] != 0 || Lw[1] != 0 || Lw[2] != 0) {
            double pr = haar_parent_sum(rf, l, ty, tx);
            acc0 += v * pr * Lw[0], acc1 += v * pr * Lw[1], acc2 += v * pr * Lw[2];
        }
        /* case 3: the other two types of the node carried by L and ρ */
        size_t s0 = 1 + 3 * nd;
        unsigned t1 = type == 0 ? 1 : 0, t2 = type == 2 ? 1 : 2;
        double r1 = rf[s0 + t1], r2 = rf[s0 + t2];
        if (r1 != 0 || r2 != 0) {
            double amp = v * (double)(1u << l);
            const double *L1 = h->coef + 3 * (base + s0 + t1), *L2 = h->coef + 3 * (base + s0 + t2);
            acc0 += amp * (L1[0] * r2 + L2[0] * r1);
            acc1 += amp * (L1[1] * r2 + L2[1] * r1);
            acc2 += amp * (L1[2] * r2 + L2[2] * r1);
        }
    }
    /* case 2 with V coarser: L_w ρ_w P_V(w) */
    for (size_t e = 0; e < nr; e++) {
        size_t w = ri[e], base = w >> shift << shift, s = h->slot[w & mask];
        const double *Lw = h->coef + 3 * (base + s);
        if (s == 0 || (Lw[0] == 0 && Lw[1] == 0 && Lw[2] == 0)) continue;
        uint32_t code = h->node[(s - 1) / 3];
        double pv = haar_parent_sum(dv + base, code & 31, (code >> 5) & 8191, code >> 18);
        if (pv == 0) continue;
        double r = rv[e];
        acc0 += r * pv * Lw[0], acc1 += r * pv * Lw[1], acc2 += r * pv * Lw[2];
    }
    for (size_t e = 0; e < nv; e++) {
        size_t w = vi[e];
        dv[(w >> shift << shift) + h->slot[w & mask]] = 0;
    }
    for (size_t e = 0; e < nr; e++) {
        size_t w = ri[e];
        dr[(w >> shift << shift) + h->slot[w & mask]] = 0;
    }
    out[0] = acc0, out[1] = acc1, out[2] = acc2;
}
