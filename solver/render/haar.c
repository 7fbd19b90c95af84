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
 * sum"; the same for the three wavelets of a node).  Grouped per node n with V's and ρ's
 * coefficients v_t, r_t (t = ad, da, dd) this is
 *     B_n = s·P_L(n) + Σ_t u_t L_t(n),   s = Σ_t v_t r_t,
 *     u_t = v_t P_ρ(n) + r_t P_V(n) + 2^l (v_t' r_t'' + v_t'' r_t')   ({t', t''} the others),
 * plus V0 ρ0 L0 per face.
 *
 * Evaluation (one vertex): the light's parent sums are tabulated once (tw_haar_prepare);
 * V and ρ̃ are stored per node in depth-first key order (tw_haar_pack, haar_internal.h
 * invariants 1–4), so one merge pass over the two sorted node lists of a face visits the
 * union of their nodes with every node after its ancestors.  A stack holds ancestors of
 * the current node (the face's φ0 at the bottom) with their subtree end and the parent sums
 * of V and ρ̃ on each of their four child quadrants; once the entries whose subtree ended
 * are popped, the top is the deepest ancestor on the stack, whose quadrant value is P_V(n)
 * and P_ρ(n) (a node in neither list adds nothing to any parent sum).  A node of one list
 * changes only its own signal's parent sums, which only nodes of the other list use,
 * so it is pushed only when the other list's next key lies inside its subtree.  So a vertex
 * costs O(|nodes of V ∪ ρ̃|) with no scratch arrays, and the light table is read in key
 * order within each level.  Two kernels: portable C and AVX2 + FMA (x86-64; one vector of
 * stack ends for L ≤ 7, two for L ≥ 8), chosen at run time (tw_haar_eval_with).
 *
 * ψ (PyWavelets' haar) is + on the first half, − on the second; ad = φ(v)ψ(u) changes sign
 * with u (quadrant bit 0), da = ψ(v)φ(u) with v (bit 1), dd with both. */
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "format/common/kernels_internal.h"
#include "solver/render/haar_internal.h"

/* ---- layout ---------------------------------------------------------------------------- */

/* Returns the Morton code of translate (ty, tx) at level l (ty bit above the tx bit). */
static uint32_t haar_morton(unsigned l, unsigned ty, unsigned tx)
{
    uint32_t m = 0;
    for (unsigned k = 0; k < l; k++)
        m |= (uint32_t)((ty >> k) & 1) << (2 * k + 1) | (uint32_t)((tx >> k) & 1) << (2 * k);
    return m;
}

/* Returns the key of node (l, ty, tx) within its face (invariant 1 with f = 0). */
static uint32_t haar_node_key(unsigned L, unsigned l, unsigned ty, unsigned tx)
{
    return haar_morton(l, ty, tx) << (2 * (L - l)) << 4 | (l + 1);
}

/* Fills the per-level constants of a domain of level L with `faces` faces. */
static void haar_levels(unsigned L, unsigned faces, tw_haar_level *lev)
{
    memset(lev, 0, (L + 1) * sizeof *lev);
    lev[0].shift = 4 + 2 * L;
    lev[0].qshift = 0; /* all four quadrants of φ0 hold the same value */
    lev[0].lbase = 0;
    lev[0].amp = 0; /* φ0's parent sums are set directly, inc stays zero */
    size_t base = faces;
    for (unsigned l = 0; l < L; l++) {
        tw_haar_level *v = lev + l + 1;
        v->shift = 4 + 2 * (L - l);
        v->qshift = v->shift - 2;
        v->lbase = base;
        v->amp = (double)(1u << l);
        for (int q = 0; q < 4; q++) {
            double sx = (q & 1) ? -1.0 : 1.0, sy = (q & 2) ? -1.0 : 1.0;
            v->inc[0][q] = v->amp * sx;
            v->inc[1][q] = v->amp * sy;
            v->inc[2][q] = v->amp * sx * sy;
        }
        base += (size_t)faces << (2 * l);
    }
}

tw_result tw_haar_prepare(const tw_light *light, tw_haar_light *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    unsigned L = light->dom.level, N = light->side, F = light->faces;
    size_t n2 = (size_t)N * N;
    out->faces = F;
    out->level = L;
    haar_levels(L, F, out->lev);
    out->entries = (size_t)F * (1 + (n2 - 1) / 3);
    size_t bytes = out->entries * 12 * sizeof *out->table;
    out->table = aligned_alloc(64, (bytes + 63) / 64 * 64);
    out->skey = malloc(n2 * sizeof *out->skey);
    if (!out->table || !out->skey) {
        tw_haar_free(out);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "haar: out of memory for the light");
    }
    memset(out->table, 0, bytes);
    for (unsigned v = 0; v <= L; v++) {
        out->kp[v].shift = out->lev[v].shift;
        out->kp[v].qshift = out->lev[v].qshift;
        out->kp[v].lbase12 = 12 * out->lev[v].lbase;
        out->kp[v].amp = out->lev[v].amp;
        out->kp[v].span = 1u << out->lev[v].shift;
        out->kp[v].tbase = out->table + out->kp[v].lbase12;
    }
    out->skey[0] = 0;
    for (unsigned l = 0; l < L; l++) {
        unsigned s = 1u << l;
        for (unsigned ty = 0; ty < s; ty++)
            for (unsigned tx = 0; tx < s; tx++) {
                uint32_t k = haar_node_key(L, l, ty, tx) << 2;
                out->skey[(size_t)ty * N + s + tx] = k | 0;
                out->skey[(size_t)(s + ty) * N + tx] = k | 1;
                out->skey[(size_t)(s + ty) * N + s + tx] = k | 2;
            }
    }
    for (unsigned f = 0; f < F; f++) {
        const double *c = light->coef + 3 * (size_t)f * n2;
        double *e0 = out->table + 12 * (size_t)f;
        for (int ch = 0; ch < 3; ch++) e0[4 * ch] = c[ch];
        for (unsigned l = 0; l < L; l++) {
            const tw_haar_level *v = out->lev + l + 1;
            unsigned s = 1u << l;
            for (unsigned ty = 0; ty < s; ty++)
                for (unsigned tx = 0; tx < s; tx++) {
                    uint32_t m = haar_morton(l, ty, tx);
                    double *e = out->table + 12 * (v->lbase + ((size_t)f << (2 * l)) + m);
                    size_t b[3] = {(size_t)ty * N + s + tx, (size_t)(s + ty) * N + tx,
                                   (size_t)(s + ty) * N + s + tx};
                    for (int t = 0; t < 3; t++)
                        for (int ch = 0; ch < 3; ch++) e[4 * ch + 1 + t] = c[3 * b[t] + ch];
                    /* parent sum: the parent's plus its wavelets on this quadrant */
                    const double *pe = e0;
                    const double (*inc)[4] = NULL;
                    unsigned q = 0;
                    if (l > 0) {
                        const tw_haar_level *pv = out->lev + l;
                        pe = out->table +
                             12 * (pv->lbase + ((size_t)f << (2 * (l - 1))) + (m >> 2));
                        inc = pv->inc;
                        q = m & 3;
                    }
                    for (int ch = 0; ch < 3; ch++) {
                        const double *pc = pe + 4 * ch;
                        double p = pc[0];
                        if (inc) p += inc[0][q] * pc[1] + inc[1][q] * pc[2] + inc[2][q] * pc[3];
                        e[4 * ch] = p;
                    }
                }
        }
    }
    return TW_OK;
}

void tw_haar_free(tw_haar_light *h)
{
    if (!h) return;
    free(h->table);
    free(h->skey);
    h->table = NULL;
    h->skey = NULL;
}

/* ---- packing --------------------------------------------------------------------------- */

/* One coefficient while packing a row. */
typedef struct haar_entry {
    uint64_t key; /* face << (2L + 6) | key within the face << 2 | type slot */
    float val;    /* value */
} haar_entry;

/* Sorts buf[0..n) by key (stable LSD radix sort, 8-bit digits over the low `bits` bits of
 * the keys; digits on which all keys agree are skipped), using tmp[0..n) as scratch. */
static void haar_sort(haar_entry *buf, haar_entry *tmp, size_t n, unsigned bits)
{
    haar_entry *src = buf, *dst = tmp;
    for (unsigned sh = 0; sh < bits; sh += 8) {
        size_t count[256] = {0};
        for (size_t e = 0; e < n; e++) count[(src[e].key >> sh) & 255]++;
        if (count[(src[0].key >> sh) & 255] == n) continue; /* one digit value: in order */
        size_t at = 0;
        for (int d = 0; d < 256; d++) {
            size_t c = count[d];
            count[d] = at;
            at += c;
        }
        for (size_t e = 0; e < n; e++) dst[count[(src[e].key >> sh) & 255]++] = src[e];
        haar_entry *t = src;
        src = dst;
        dst = t;
    }
    if (src != buf) memcpy(buf, src, n * sizeof *buf);
}

tw_result tw_haar_pack(const tw_haar_light *h, const tw_csr *src, size_t stride,
                       tw_haar_rows *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (stride == 0) stride = 1;
    unsigned L = h->level, F = h->faces;
    size_t rows = src->rows, count = (size_t)F << (2 * L), maxn = 0;
    out->rows = rows;
    out->faces = F;
    out->off = malloc((rows + 1) * sizeof *out->off);
    out->face = calloc(rows * (F + 1) + 1, sizeof *out->face);
    /* provisional offsets: one node per coefficient plus the sentinel (an upper bound) */
    uint64_t total = 0;
    for (size_t r = 0; out->off && r < rows; r++) {
        size_t n = r % stride ? 0 : (size_t)(src->off[r + 1] - src->off[r]);
        out->off[r] = total;
        total += n + 1;
        if (n > maxn) maxn = n;
    }
    if (out->off) out->node = malloc((total ? total : 1) * sizeof *out->node);
    if (!out->off || !out->face || !out->node) {
        tw_haar_rows_free(out);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "haar: out of memory packing %zu rows",
                            rows);
    }
    out->off[rows] = total;
    long bad_row = -1;
    uint32_t bad_idx = 0;
    int oom = 0;
    unsigned fshift = 2 * L;
    uint32_t bmask = (uint32_t)((1u << fshift) - 1);
    long nrows = (long)rows;
#pragma omp parallel
    {
        haar_entry *buf = malloc(2 * (maxn ? maxn : 1) * sizeof *buf);
#pragma omp for schedule(dynamic, 64)
        for (long r = 0; r < nrows; r++) {
            tw_haar_node *dst = out->node + out->off[r];
            uint32_t *fo = out->face + (size_t)r * (F + 1);
            size_t n = 0, a = (size_t)src->off[r];
            if (r % (long)stride == 0) n = (size_t)(src->off[r + 1] - src->off[r]);
            int ok = 1;
            if (!buf && n) {
#pragma omp atomic write
                oom = 1;
                ok = 0;
            }
            for (size_t e = 0; ok && e < n; e++) {
                uint32_t idx = src->idx[a + e];
                if (idx >= count) {
#pragma omp critical(haar_pack_bad)
                    if (bad_row < 0 || r < bad_row) bad_row = r, bad_idx = idx;
                    ok = 0;
                    break;
                }
                buf[e].key = (uint64_t)(idx >> fshift) << (fshift + 6) | h->skey[idx & bmask];
                buf[e].val = src->val[a + e];
            }
            if (!ok) n = 0;
            if (n > 1) haar_sort(buf, buf + maxn, n, fshift + 6 + 3); /* face < 8 on top */
            size_t m = 0;
            unsigned f = 0;
            for (size_t e = 0; e < n; e++) {
                unsigned fe = (unsigned)(buf[e].key >> (fshift + 6));
                uint32_t k = (uint32_t)(buf[e].key >> 2); /* = fe << (2L + 4) | key in face */
                while (f <= fe) fo[f++] = (uint32_t)m;
                if (m == 0 || dst[m - 1].key != k) {
                    dst[m].key = k;
                    dst[m].w[0] = dst[m].w[1] = dst[m].w[2] = 0;
                    m++;
                }
                dst[m - 1].w[buf[e].key & 3] = buf[e].val;
            }
            while (f <= F) fo[f++] = (uint32_t)m;
            dst[m].key = TW_HAAR_KEY_END;
            dst[m].w[0] = dst[m].w[1] = dst[m].w[2] = 0;
        }
        free(buf);
    }
    if (oom || bad_row >= 0) {
        tw_haar_rows_free(out);
        if (bad_row < 0)
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "haar: out of memory packing");
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "haar: row %ld has index %u, beyond the domain's %zu", bad_row,
                            (unsigned)bad_idx, count);
    }
    /* compact: move every row down to the end of the previous one */
    uint64_t w = 0;
    for (size_t r = 0; r < rows; r++) {
        uint64_t n = (uint64_t)out->face[r * (F + 1) + F] + 1;
        if (w != out->off[r])
            memmove(out->node + w, out->node + out->off[r], n * sizeof *out->node);
        out->off[r] = w;
        w += n;
    }
    out->off[rows] = w;
    tw_haar_node *shrunk = realloc(out->node, (w ? w : 1) * sizeof *out->node);
    if (shrunk) out->node = shrunk;
    return TW_OK;
}

void tw_haar_rows_free(tw_haar_rows *r)
{
    if (!r) return;
    free(r->off);
    free(r->face);
    free(r->node);
    r->off = NULL;
    r->face = NULL;
    r->node = NULL;
}

/* ---- evaluation ------------------------------------------------------------------------ */

/* The ancestors of the current node during one face's merge; entry 0 is the face's φ0. */
typedef struct haar_stack {
    uint32_t end[TW_DOMAIN_MAX_LEVEL + 2];    /* key where the entry's subtree ends */
    uint32_t qshift[TW_DOMAIN_MAX_LEVEL + 2]; /* its child-quadrant shift */
    double q[TW_DOMAIN_MAX_LEVEL + 2][8];     /* P_V on its 4 child quadrants, then P_ρ */
} haar_stack;

/* Evaluates one vertex in portable C: the merge with a stack of pushed ancestors by depth
 * (popped while the next key lies past their subtree), three cases per node (V only, ρ̃
 * only, both) and the push rule of haar_eval_avx2. */
static void haar_eval_portable(const tw_haar_light *h, const tw_haar_node *V,
                               const uint32_t *fv, const tw_haar_node *R, const uint32_t *fr,
                               double out[3])
{
    haar_stack st;
    st.end[0] = TW_HAAR_KEY_END;
    st.qshift[0] = 0;
    double acc[3] = {0, 0, 0};
    for (unsigned f = 0; f < h->faces; f++) {
        size_t i = fv[f], ie = fv[f + 1], j = fr[f], je = fr[f + 1];
        if (i == ie || j == je) continue; /* V or ρ̃ is zero on the whole face */
        /* φ0 (case 1) starts the stack: the parent sum of every level-0 wavelet */
        double v0 = 0, r0 = 0;
        if ((V[i].key & 15) == 0) v0 = V[i++].w[0];
        if ((R[j].key & 15) == 0) r0 = R[j++].w[0];
        const double *T0 = h->table + 12 * (size_t)f;
        for (int c = 0; c < 3; c++) acc[c] += v0 * r0 * T0[4 * c];
        for (int q = 0; q < 4; q++) st.q[0][q] = v0, st.q[0][4 + q] = r0;
        unsigned sp = 1;
        while (i < ie || j < je) {
            const tw_haar_node *a = V + i, *b = R + j;
            uint32_t kv = a->key, kr = b->key, k = kv < kr ? kv : kr;
            while (k >= st.end[sp - 1]) sp--;
            unsigned qd = (k >> st.qshift[sp - 1]) & 3;
            double pv = st.q[sp - 1][qd], pr = st.q[sp - 1][4 + qd];
            const tw_haar_level *lv = h->lev + (k & 15);
            const double *T = h->table + 12 * (lv->lbase + (k >> lv->shift));
            uint32_t end = (k & ~15u) + (1u << lv->shift);
            double v1 = 0, v2 = 0, v3 = 0, r1 = 0, r2 = 0, r3 = 0;
            if (kv < kr) { /* V only: s and the cross terms vanish, u = v·P_ρ */
                v1 = a->w[0], v2 = a->w[1], v3 = a->w[2];
                i++;
                for (int c = 0; c < 3; c++) {
                    const double *Tc = T + 4 * c;
                    acc[c] += pr * (v1 * Tc[1] + v2 * Tc[2] + v3 * Tc[3]);
                }
                /* push only if a later ρ̃ node may lie below (see haar_eval_avx2) */
                if (end <= kr) continue;
            } else if (kr < kv) { /* ρ̃ only: u = r·P_V */
                r1 = b->w[0], r2 = b->w[1], r3 = b->w[2];
                j++;
                for (int c = 0; c < 3; c++) {
                    const double *Tc = T + 4 * c;
                    acc[c] += pv * (r1 * Tc[1] + r2 * Tc[2] + r3 * Tc[3]);
                }
                if (end <= kv) continue;
            } else { /* both */
                v1 = a->w[0], v2 = a->w[1], v3 = a->w[2];
                r1 = b->w[0], r2 = b->w[1], r3 = b->w[2];
                i++, j++;
                double amp = lv->amp;
                double s = v1 * r1 + v2 * r2 + v3 * r3;
                double u1 = v1 * pr + r1 * pv + amp * (v2 * r3 + v3 * r2);
                double u2 = v2 * pr + r2 * pv + amp * (v1 * r3 + v3 * r1);
                double u3 = v3 * pr + r3 * pv + amp * (v1 * r2 + v2 * r1);
                for (int c = 0; c < 3; c++) {
                    const double *Tc = T + 4 * c;
                    acc[c] += s * Tc[0] + u1 * Tc[1] + u2 * Tc[2] + u3 * Tc[3];
                }
            }
            st.end[sp] = end;
            st.qshift[sp] = lv->qshift;
            for (int q = 0; q < 4; q++) {
                st.q[sp][q] = pv + (lv->inc[0][q] * v1 + lv->inc[1][q] * v2 + lv->inc[2][q] * v3);
                st.q[sp][4 + q] =
                    pr + (lv->inc[0][q] * r1 + lv->inc[1][q] * r2 + lv->inc[2][q] * r3);
            }
            sp++;
        }
    }
    out[0] = acc[0], out[1] = acc[1], out[2] = acc[2];
}

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#define HAAR_AVX2 1

/* Quadrant parent sums of a node with parent sum p and coefficients w (lanes 1..3, lane 0
 * zero): p + 2^l·WHT(0, ad, da, dd), a 4-point Walsh–Hadamard transform by two butterflies
 * (lane q = quadrant q of haar_internal.h invariant 3). */
__attribute__((target("avx2,fma,bmi2"))) static inline __m256d haar_quadrants(__m256d w, __m256d amp,
                                                                       __m256d p)
{
    const __m256d sg1 = _mm256_setr_pd(1, -1, 1, -1), sg2 = _mm256_setr_pd(1, 1, -1, -1);
    __m256d z = _mm256_fmadd_pd(w, sg1, _mm256_permute_pd(w, 0x5));
    z = _mm256_fmadd_pd(z, sg2, _mm256_permute4x64_pd(z, 0x4e));
    return _mm256_fmadd_pd(amp, z, p);
}

/* What the AVX2 kernel needs of node key k: its level's constants, its light entry, and the
 * parent sums of V and ρ̃ on its square (from its deepest present ancestor). */
typedef struct haar_visit {
    const double *T;  /* the node's light entry (12 doubles) */
    const double *qt; /* P_V; qt[4] is P_ρ */
    __m256d amp;      /* 2^l in every lane */
    unsigned lev;     /* k & 15 */
} haar_visit;

/* The subtree ends of the pushed nodes by level (key & 15): lanes 0..7 in lo, 8..15 in hi.
 * The kernel for L ≤ 7 (levels 0..7) never touches hi, and the compiler drops it. */
typedef struct haar_ends {
    __m256i lo, hi;
} haar_ends;

/* Looks up node k (see haar_eval_avx2_body): its level's constants, light entry and the
 * parent sums on its square from its deepest pushed ancestor; wide: L ≥ 8. */
__attribute__((target("avx2,fma,bmi2"), always_inline)) static inline haar_visit
haar_visit_node(uint32_t k, haar_ends ends, const tw_haar_kparam *kp, double (*q)[8],
                const int wide)
{
    haar_visit v;
    v.lev = k & 15;
    const tw_haar_kparam *lp = kp + v.lev;
    __m256i kk = _mm256_set1_epi32((int)k);
    unsigned live =
        (unsigned)_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(ends.lo, kk)));
    if (wide)
        live |= (unsigned)_mm256_movemask_ps(
                    _mm256_castsi256_ps(_mm256_cmpgt_epi32(ends.hi, kk))) << 8;
    unsigned top = (unsigned)_bit_scan_reverse((int)live);
    v.qt = q[top] + ((k >> kp[top].qshift) & 3);
    v.T = lp->tbase + 12 * (size_t)(k >> lp->shift);
    v.amp = _mm256_broadcast_sd(&lp->amp);
    return v;
}

/* Pushes node k with subtree end `end`: lane lev of ends (the node's quadrant parent sums
 * go to q[lev] by the caller); branch-free in both halves when wide. */
__attribute__((target("avx2,fma,bmi2"), always_inline)) static inline haar_ends
haar_push_end(haar_ends ends, uint32_t end, unsigned lev, const int wide)
{
    /* row lev: −1 in lane lev of 16, 0 elsewhere */
    static const int32_t onehot[16][16] __attribute__((aligned(32))) = {
        {-1}, {0, -1}, {0, 0, -1}, {0, 0, 0, -1}, {0, 0, 0, 0, -1}, {0, 0, 0, 0, 0, -1},
        {0, 0, 0, 0, 0, 0, -1}, {0, 0, 0, 0, 0, 0, 0, -1}, {[8] = -1}, {[9] = -1},
        {[10] = -1}, {[11] = -1}, {[12] = -1}, {[13] = -1}, {[14] = -1}, {[15] = -1}};
    __m256i e = _mm256_set1_epi32((int)end);
    ends.lo = _mm256_blendv_epi8(ends.lo, e, _mm256_load_si256((const __m256i *)onehot[lev]));
    if (wide)
        ends.hi = _mm256_blendv_epi8(ends.hi, e,
                                     _mm256_load_si256((const __m256i *)(onehot[lev] + 8)));
    return ends;
}

/* Evaluates one vertex with AVX2 + FMA (wide = 0: L ≤ 7; wide = 1: 8 ≤ L ≤ 12, the
 * domain's largest level): the same sums as haar_eval_portable, with
 * a node's three wavelets (and its s = Σ v_t r_t) as lanes 1..3 (0) of one vector, the
 * three colour channels as three accumulators (horizontal sums at the end), the four
 * child-quadrant parent sums of a node by haar_quadrants, and the stack kept by level:
 * lane lev of `ends` holds the subtree end of the last node visited at that level, so the
 * present ancestors of key k are the lanes whose end exceeds k (every other lane ended at
 * or before an earlier key) and the deepest of them is the top — found without a loop.
 * The merge runs as alternating runs of nodes of only V or only ρ̃ (most nodes), each a
 * tight loop whose bound `lim` is the other list's next key: there s and the cross terms
 * vanish and the other signal's parent sum passes to the children unchanged.  Such a node
 * is pushed (its lane and quadrant sums) only when its subtree reaches past lim, i.e. when
 * a later node of the other list (or of both) may lie below it: its own list's later nodes
 * need only the other signal's parent sums, which it does not change.  So `ends` holds
 * the pushed nodes, and the deepest pushed ancestor of any node carries the right parent
 * sums of both signals for it. */
__attribute__((target("avx2,fma,bmi2"), always_inline)) static inline void
haar_eval_avx2_body(const tw_haar_light *h, const tw_haar_node *V, const uint32_t *fv,
                    const tw_haar_node *R, const uint32_t *fr, double out[3], const int wide)
{
    double q[16][8] __attribute__((aligned(32)));
    const __m128 lanes123 = _mm_castsi128_ps(_mm_setr_epi32(0, -1, -1, -1));
    const tw_haar_kparam *kp = h->kp;
    const double *table = h->table;
    __m256d acc0 = _mm256_setzero_pd(), acc1 = acc0, acc2 = acc0;
    for (unsigned f = 0; f < h->faces; f++) {
        const tw_haar_node *a = V + fv[f], *b = R + fr[f];
        if (a == V + fv[f + 1] || b == R + fr[f + 1]) continue;
        double v0 = 0, r0 = 0;
        if ((a->key & 15) == 0) v0 = (a++)->w[0];
        if ((b->key & 15) == 0) r0 = (b++)->w[0];
        const double *T0 = table + 12 * (size_t)f;
        __m256d u0 = _mm256_setr_pd(v0 * r0, 0, 0, 0);
        acc0 = _mm256_fmadd_pd(u0, _mm256_load_pd(T0), acc0);
        acc1 = _mm256_fmadd_pd(u0, _mm256_load_pd(T0 + 4), acc1);
        acc2 = _mm256_fmadd_pd(u0, _mm256_load_pd(T0 + 8), acc2);
        _mm256_store_pd(q[0], _mm256_set1_pd(v0));
        _mm256_store_pd(q[0] + 4, _mm256_set1_pd(r0));
        haar_ends ends = {_mm256_setr_epi32((int)TW_HAAR_KEY_END, 0, 0, 0, 0, 0, 0, 0),
                          _mm256_setzero_si256()};
        const uint32_t fend = (uint32_t)(f + 1) << kp[0].shift; /* keys of the next face */
        /* a state machine: each run ends in its own branch to the next state, which the
         * branch predictor learns better than one shared dispatch */
        uint32_t kv = a->key, kr = b->key;
        if (kv < kr) goto v_run;
        if (kr < kv) goto r_run;
        goto both;
    v_run: /* a run of V only: u = v·P_ρ, P_ρ passes through */
        {
            uint32_t lim = kr < fend ? kr : fend;
            if (kv >= lim) goto face_done;
            do {
                haar_visit n = haar_visit_node(kv, ends, kp, q, wide);
                __m256d pr = _mm256_broadcast_sd(n.qt + 4);
                __m256d vw = _mm256_cvtps_pd(_mm_and_ps(_mm_loadu_ps((const float *)a), lanes123));
                __m256d u = _mm256_mul_pd(vw, pr);
                acc0 = _mm256_fmadd_pd(u, _mm256_load_pd(n.T), acc0);
                acc1 = _mm256_fmadd_pd(u, _mm256_load_pd(n.T + 4), acc1);
                acc2 = _mm256_fmadd_pd(u, _mm256_load_pd(n.T + 8), acc2);
                uint32_t end = (kv & ~15u) + kp[n.lev].span;
                if (end > lim) { /* an ancestor of a later ρ̃ node: push it */
                    ends = haar_push_end(ends, end, n.lev, wide);
                    _mm256_store_pd(q[n.lev], haar_quadrants(vw, n.amp, _mm256_broadcast_sd(n.qt)));
                    _mm256_store_pd(q[n.lev] + 4, pr);
                }
                kv = (++a)->key;
            } while (kv < lim);
            if (kr < kv) goto r_run;
            goto both;
        }
    r_run: /* a run of ρ̃ only: u = r·P_V, P_V passes through */
        {
            uint32_t lim = kv < fend ? kv : fend;
            if (kr >= lim) goto face_done;
            do {
                haar_visit n = haar_visit_node(kr, ends, kp, q, wide);
                __m256d pv = _mm256_broadcast_sd(n.qt);
                __m256d rw = _mm256_cvtps_pd(_mm_and_ps(_mm_loadu_ps((const float *)b), lanes123));
                __m256d u = _mm256_mul_pd(rw, pv);
                acc0 = _mm256_fmadd_pd(u, _mm256_load_pd(n.T), acc0);
                acc1 = _mm256_fmadd_pd(u, _mm256_load_pd(n.T + 4), acc1);
                acc2 = _mm256_fmadd_pd(u, _mm256_load_pd(n.T + 8), acc2);
                uint32_t end = (kr & ~15u) + kp[n.lev].span;
                if (end > lim) { /* an ancestor of a later V node: push it */
                    ends = haar_push_end(ends, end, n.lev, wide);
                    _mm256_store_pd(q[n.lev], pv);
                    _mm256_store_pd(q[n.lev] + 4,
                                    haar_quadrants(rw, n.amp, _mm256_broadcast_sd(n.qt + 4)));
                }
                kr = (++b)->key;
            } while (kr < lim);
            if (kv < kr) goto v_run;
            goto both;
        }
    both: /* a node of both (kv == kr), or the face's end */
        {
            if (kv >= fend) goto face_done;
            haar_visit n = haar_visit_node(kv, ends, kp, q, wide);
            ends = haar_push_end(ends, (kv & ~15u) + kp[n.lev].span, n.lev, wide);
            __m256d pv = _mm256_broadcast_sd(n.qt), pr = _mm256_broadcast_sd(n.qt + 4);
            __m256d vw = _mm256_cvtps_pd(_mm_and_ps(_mm_loadu_ps((const float *)a), lanes123));
            __m256d rw = _mm256_cvtps_pd(_mm_and_ps(_mm_loadu_ps((const float *)b), lanes123));
            kv = (++a)->key;
            kr = (++b)->key;
            /* s = Σ v_t r_t into lane 0 (lane 0 of vw, rw is zero) */
            __m256d vr = _mm256_mul_pd(vw, rw);
            __m256d t = _mm256_add_pd(vr, _mm256_permute_pd(vr, 0x5));
            __m256d s4 = _mm256_add_pd(t, _mm256_permute4x64_pd(t, 0x4e));
            /* cross terms: lane 1 v2 r3 + v3 r2, lane 2 v1 r3 + v3 r1, lane 3 v1 r2 + v2 r1 */
            __m256d va = _mm256_permute4x64_pd(vw, 0x58), rb = _mm256_permute4x64_pd(rw, 0xbc);
            __m256d vb = _mm256_permute4x64_pd(vw, 0xbc), ra = _mm256_permute4x64_pd(rw, 0x58);
            __m256d x = _mm256_fmadd_pd(vb, ra, _mm256_mul_pd(va, rb));
            __m256d u = _mm256_fmadd_pd(n.amp, x, _mm256_fmadd_pd(vw, pr, _mm256_mul_pd(rw, pv)));
            u = _mm256_blend_pd(u, s4, 0x1);
            acc0 = _mm256_fmadd_pd(u, _mm256_load_pd(n.T), acc0);
            acc1 = _mm256_fmadd_pd(u, _mm256_load_pd(n.T + 4), acc1);
            acc2 = _mm256_fmadd_pd(u, _mm256_load_pd(n.T + 8), acc2);
            _mm256_store_pd(q[n.lev], haar_quadrants(vw, n.amp, pv));
            _mm256_store_pd(q[n.lev] + 4, haar_quadrants(rw, n.amp, pr));
            if (kv < kr) goto v_run;
            if (kr < kv) goto r_run;
            goto both;
        }
    face_done:;
    }
    __m256d a01 = _mm256_hadd_pd(acc0, acc1); /* (a0_0+a0_1, a1_0+a1_1, a0_2+a0_3, a1_2+a1_3) */
    __m128d s01 = _mm_add_pd(_mm256_castpd256_pd128(a01), _mm256_extractf128_pd(a01, 1));
    __m128d a2 = _mm_add_pd(_mm256_castpd256_pd128(acc2), _mm256_extractf128_pd(acc2, 1));
    out[0] = _mm_cvtsd_f64(s01);
    out[1] = _mm_cvtsd_f64(_mm_unpackhi_pd(s01, s01));
    out[2] = _mm_cvtsd_f64(_mm_add_sd(a2, _mm_unpackhi_pd(a2, a2)));
}

/* haar_eval_avx2_body for L ≤ 7: the stack's ends fit one vector. */
__attribute__((target("avx2,fma,bmi2"))) static void
haar_eval_avx2(const tw_haar_light *h, const tw_haar_node *V, const uint32_t *fv,
               const tw_haar_node *R, const uint32_t *fr, double out[3])
{
    haar_eval_avx2_body(h, V, fv, R, fr, out, 0);
}

/* haar_eval_avx2_body for 8 ≤ L ≤ 12: levels 0..L need two vectors of ends. */
__attribute__((target("avx2,fma,bmi2"))) static void
haar_eval_avx2_wide(const tw_haar_light *h, const tw_haar_node *V, const uint32_t *fv,
                    const tw_haar_node *R, const uint32_t *fr, double out[3])
{
    haar_eval_avx2_body(h, V, fv, R, fr, out, 1);
}
#endif

/* Returns 1 when the AVX2 kernel runs: this CPU has AVX2, FMA and BMI2 and TW_KERNELS is not
 * portable (format/common/kernels_internal.h). */
static int haar_use_avx2(void)
{
#ifdef HAAR_AVX2
    return !tw_kernels_portable() && __builtin_cpu_supports("avx2") &&
           __builtin_cpu_supports("fma") && __builtin_cpu_supports("bmi2");
#else
    return 0;
#endif
}

const char *tw_haar_kernel(void)
{
    return haar_use_avx2() ? "avx2" : "portable";
}

void tw_haar_eval_with(int kernel, const tw_haar_light *h, const tw_haar_rows *v,
                       const tw_haar_rows *rho, size_t row, double out[3])
{
    unsigned F1 = h->faces + 1;
    const tw_haar_node *V = v->node + v->off[row], *R = rho->node + rho->off[row];
    const uint32_t *fv = v->face + row * F1, *fr = rho->face + row * F1;
#ifdef HAAR_AVX2
    if (kernel != TW_HAAR_PORTABLE && haar_use_avx2()) {
        if (h->level <= 7) haar_eval_avx2(h, V, fv, R, fr, out);
        else haar_eval_avx2_wide(h, V, fv, R, fr, out);
        return;
    }
#endif
    (void)kernel;
    haar_eval_portable(h, V, fv, R, fr, out);
}

void tw_haar_eval(const tw_haar_light *h, const tw_haar_rows *v, const tw_haar_rows *rho,
                  size_t row, double out[3])
{
    tw_haar_eval_with(TW_HAAR_AUTO, h, v, rho, row, out);
}
