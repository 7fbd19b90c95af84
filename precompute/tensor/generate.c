/* generate.c — tensor generation: sorted factor lists, exact prune statistics by two
 * pointers, product enumeration for materialized blocks, 1D factor blocks for the separable
 * form, and in-order, sharded emission to a sink (generate_internal.h for the invariants).
 *
 * Sections: factor lists · 2D blocks (classes, stats, enumeration) · 1D blocks · driver. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "precompute/tensor/generate_internal.h"

#ifdef _OPENMP
#include <omp.h>
#endif

/* ==== factor lists ====================================================================== */

/* One nonzero 1D factor value with its translates packed t0 | t1 << 8 | t2 << 16. */
typedef struct gen_ent {
    double v;     /* C_1D value */
    uint32_t tp;  /* packed translates, tw_factor_tp order */
    uint32_t pad; /* keeps the struct 16 bytes */
} gen_ent;

/* Magnitude-sorted nonzero entries of one oriented 1D block (descriptor per slot). */
typedef struct gen_list {
    gen_ent *e;       /* entries, |v| descending then tp ascending; owned */
    size_t n;         /* entries */
    double max_abs;   /* largest |v| (0 when empty) */
} gen_list;

typedef struct gen_ctx {
    const tw_gen_job *job;   /* the job */
    tw_factor_sparse fac;    /* exact 1D tensor: the blocks that are their own canonical form */
    unsigned L;              /* levels */
    unsigned D;              /* descriptors per slot: 2L, s = 2·level + type */
    gen_list *lists;         /* D³ oriented lists, index (s0·D + s1)·D + s2 */
    unsigned sym;            /* TW_SYM_* flags */
    int npairs;              /* canonical pairs (a < b): face/translate a <= b */
    int pair[2][2];          /* the pairs */
} gen_ctx;

/* Returns 1 when a sorts before b: larger magnitude first, then smaller tp. */
static inline int gen_before(const gen_ent *a, const gen_ent *b)
{
    double x = fabs(a->v), y = fabs(b->v);
    return x > y || (x == y && a->tp < b->tp);
}

/* Sorts v[0..n) with a merge sort (thread-safe, deterministic); tmp holds n entries. */
static void gen_msort(gen_ent *v, gen_ent *tmp, size_t n)
{
    if (n < 2) return;
    if (n <= 16) {
        for (size_t i = 1; i < n; i++) {
            gen_ent x = v[i];
            size_t j = i;
            while (j > 0 && gen_before(&x, &v[j - 1])) {
                v[j] = v[j - 1];
                j--;
            }
            v[j] = x;
        }
        return;
    }
    size_t h = n / 2;
    gen_msort(v, tmp, h);
    gen_msort(v + h, tmp, n - h);
    size_t i = 0, j = h, k = 0;
    while (i < h && j < n) tmp[k++] = gen_before(&v[j], &v[i]) ? v[j++] : v[i++];
    while (i < h) tmp[k++] = v[i++];
    while (j < n) tmp[k++] = v[j++];
    memcpy(v, tmp, n * sizeof *v);
}

/* Returns translate q (0..2) of packed tp. */
static inline uint32_t gen_t(uint32_t tp, int q)
{
    return tw_factor_tp_get(tp, q);
}

/* Canonical orientation of descriptors so under the families' symmetry: sc = the
 * lexicographically smallest permuted image, with sc[q] = so[perm[q]]. */
static void gen_canon(const gen_ctx *g, const unsigned so[3], unsigned sc[3], int perm[3])
{
    static const int all[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
    int best = 0;
    for (int p = 1; p < 6; p++) {
        const int *q = all[p];
        /* allowed: each slot moved only among slots with identical families */
        int ok = 1;
        for (int r = 0; r < 3 && ok; r++) {
            int a = r, b = q[r];
            if (a == b) continue;
            int lo = a < b ? a : b, hi = a < b ? b : a;
            unsigned bit = (lo == 0 && hi == 1) ? TW_SYM_IJ : (lo == 1 ? TW_SYM_JK : TW_SYM_IK);
            if (!(g->sym & bit)) ok = 0;
        }
        if (!ok) continue;
        const int *bq = all[best];
        for (int r = 0; r < 3; r++) {
            if (so[q[r]] < so[bq[r]]) {
                best = p;
                break;
            }
            if (so[q[r]] > so[bq[r]]) break;
        }
    }
    for (int r = 0; r < 3; r++) perm[r] = all[best][r], sc[r] = so[all[best][r]];
}

/* Builds every oriented list; returns TW_OK or TW_ERR_OUT_OF_MEMORY. */
static tw_result gen_build_lists(gen_ctx *g, tw_error *err)
{
    const unsigned D = g->D;
    size_t nl = (size_t)D * D * D;
    g->lists = calloc(nl, sizeof *g->lists);
    if (!g->lists) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "generator: out of memory");
    int fail = 0;
    /* pass 1: lists of the orientations that are their own canonical form */
#pragma omp parallel for schedule(dynamic, 4) num_threads(g->job->threads) reduction(| : fail)
    for (size_t o = 0; o < nl; o++) {
        unsigned s0 = (unsigned)(o / (D * D)), s1 = (unsigned)(o / D % D), s2 = (unsigned)(o % D);
        {
            unsigned so[3] = {s0, s1, s2}, sc[3];
            int perm[3];
            gen_canon(g, so, sc, perm);
            if (sc[0] != s0 || sc[1] != s1 || sc[2] != s2) continue;
        }
        size_t cnt = g->fac.n[o];
        gen_list *L = &g->lists[o];
        if (!cnt) continue;
        L->e = malloc(cnt * sizeof *L->e);
        gen_ent *tmp = malloc(cnt * sizeof *tmp);
        if (!L->e || !tmp) {
            free(tmp);
            fail = 1;
            continue;
        }
        for (size_t k = 0; k < cnt; k++) {
            L->e[k].v = g->fac.v[o][k];
            L->e[k].tp = g->fac.tp[o][k];
            L->e[k].pad = 0;
        }
        gen_msort(L->e, tmp, cnt);
        free(tmp);
        L->n = cnt;
        L->max_abs = fabs(L->e[0].v);
    }
    /* pass 2: other orientations are permuted copies (the families of permuted slots are
     * identical, so C is invariant under the permutation) */
#pragma omp parallel for schedule(dynamic, 4) num_threads(g->job->threads) reduction(| : fail)
    for (size_t o = 0; o < nl; o++) {
        unsigned so[3] = {(unsigned)(o / (D * D)), (unsigned)(o / D % D), (unsigned)(o % D)}, sc[3];
        int perm[3];
        gen_canon(g, so, sc, perm);
        if (sc[0] == so[0] && sc[1] == so[1] && sc[2] == so[2]) continue;
        const gen_list *src = &g->lists[((size_t)sc[0] * D + sc[1]) * D + sc[2]];
        gen_list *L = &g->lists[o];
        if (!src->n) continue;
        L->e = malloc(src->n * sizeof *L->e);
        if (!L->e) {
            fail = 1;
            continue;
        }
        for (size_t i = 0; i < src->n; i++) {
            uint32_t t[3];
            for (int q = 0; q < 3; q++) t[perm[q]] = gen_t(src->e[i].tp, q);
            L->e[i].v = src->e[i].v;
            L->e[i].tp = tw_factor_tp(t[0], t[1], t[2]);
            L->e[i].pad = 0;
        }
        L->n = src->n;
        L->max_abs = src->max_abs;
    }
    if (fail) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "generator: out of memory (lists)");
    return TW_OK;
}

/* Returns the oriented list for descriptors s[3]. */
static const gen_list *gen_list_of(const gen_ctx *g, const unsigned s[3])
{
    return &g->lists[((size_t)s[0] * g->D + s[1]) * g->D + s[2]];
}

/* ==== prune statistics ================================================================= */

/* Adds b into a (sums, maxima; skipped counts). */
static void gen_stats_add(tw_prune_stats *a, const tw_prune_stats *b)
{
    a->kept += b->kept;
    a->dropped += b->dropped;
    a->kept_energy += b->kept_energy;
    a->dropped_energy += b->dropped_energy;
    if (b->max_dropped > a->max_dropped) a->max_dropped = b->max_dropped;
    if (b->max_kept > a->max_kept) a->max_kept = b->max_kept;
    a->skipped += b->skipped;
}

/* Exact stats of all products va[i]·ub[j] against eps by two pointers: both magnitude lists
 * descending; ue2s[j] = Σ_{j' >= j} ub[j']² (suffix energies, ue2s[nu] = 0). */
static void gen_two_pointer(const double *va, size_t nv, const double *ub, const double *ue2s,
                            size_t nu, double eps, tw_prune_stats *st)
{
    size_t j = nu; /* number of u partners above eps for the current v: non-increasing */
    /* start: for the largest v find the cut */
    for (size_t i = 0; i < nv; i++) {
        double a = va[i];
        if (i == 0) {
            j = 0;
            while (j < nu && a * ub[j] > eps) j++;
        } else {
            while (j > 0 && !(a * ub[j - 1] > eps)) j--;
        }
        double a2 = a * a;
        st->kept += j;
        st->dropped += nu - j;
        st->kept_energy += a2 * (ue2s[0] - ue2s[j]);
        st->dropped_energy += a2 * ue2s[j];
        if (j > 0 && a * ub[0] > st->max_kept) st->max_kept = a * ub[0];
        if (j < nu && a * ub[j] > st->max_dropped) st->max_dropped = a * ub[j];
    }
}

/* ==== 2D blocks ========================================================================= */

/* Geometry of one 2D block key: per slot the v and u descriptors and index offsets. */
typedef struct gen_key2 {
    tw_tensor_block_key key; /* the key */
    unsigned vs[3], us[3];   /* v and u descriptors (2·level + type) */
    uint32_t roff[3];        /* row offset of the slot's block */
    uint32_t coff[3];        /* column offset */
} gen_key2;

/* Fills the geometry of 2D key (levels lv, types ty). */
static void gen_key2_make(gen_key2 *k, const unsigned lv[3], const unsigned ty[3])
{
    memset(k, 0, sizeof *k);
    k->key.dims = 2;
    for (int s = 0; s < 3; s++) {
        unsigned vt = (ty[s] == TW_BASIS_DA || ty[s] == TW_BASIS_DD);
        unsigned ut = (ty[s] == TW_BASIS_AD || ty[s] == TW_BASIS_DD);
        k->key.level[s] = (uint8_t)lv[s];
        k->key.type[s] = (uint8_t)ty[s];
        k->vs[s] = 2 * lv[s] + vt;
        k->us[s] = 2 * lv[s] + ut;
        k->roff[s] = vt ? (1u << lv[s]) : 0;
        k->coff[s] = ut ? (1u << lv[s]) : 0;
    }
}

/* Class split of one 2D key: v entries by equal-row mask, u entries allowed per mask. */
typedef struct gen_split {
    gen_ent *v[4];   /* v entries of class M (rows equal on the pairs in M), sorted */
    size_t nv[4];
    gen_ent *u[4];   /* u entries allowed for class M (cols ordered on M), sorted */
    size_t nu[4];
    gen_ent *mem;    /* one allocation behind all arrays */
} gen_split;

/* Splits the lists of key k; returns 0, or -1 when out of memory. */
static int gen_split_make(const gen_ctx *g, const gen_key2 *k, gen_split *sp)
{
    memset(sp, 0, sizeof *sp);
    const gen_list *vl = gen_list_of(g, k->vs), *ul = gen_list_of(g, k->us);
    if (!vl->n || !ul->n) return 0;
    /* fast path: when the row order of every canonical pair is the same for all entries of
     * the block (disjoint or single-row ranges) and the column order it needs is too, the
     * lists are used as they are (no copy) or the key has no canonical entry at all */
    {
        unsigned m = 0;
        int uniform = 1;
        for (int p = 0; p < g->npairs && uniform; p++) {
            int a = g->pair[p][0], b = g->pair[p][1];
            uint32_t ra0 = k->roff[a], ra1 = ra0 + (1u << k->key.level[a]) - 1;
            uint32_t rb0 = k->roff[b], rb1 = rb0 + (1u << k->key.level[b]) - 1;
            if (k->key.type[a] == TW_BASIS_AA) ra1 = ra0;
            if (k->key.type[b] == TW_BASIS_AA) rb1 = rb0;
            if (ra1 < rb0) continue;                 /* always below: class bit 0 */
            if (ra0 > rb1) return 0;                 /* never canonical */
            if (ra0 == ra1 && rb0 == rb1 && ra0 == rb0) { /* always the same row */
                uint32_t ca0 = k->coff[a], ca1 = ca0 + (1u << k->key.level[a]) - 1;
                uint32_t cb0 = k->coff[b], cb1 = cb0 + (1u << k->key.level[b]) - 1;
                if (k->key.type[a] == TW_BASIS_AA) ca1 = ca0;
                if (k->key.type[b] == TW_BASIS_AA) cb1 = cb0;
                if (ca0 > cb1) return 0;
                if (ca1 <= cb0) {
                    m |= 1u << p;
                    continue;
                }
            }
            uniform = 0;
        }
        if (uniform) {
            sp->v[m] = vl->e;
            sp->nv[m] = vl->n;
            sp->u[m] = ul->e;
            sp->nu[m] = ul->n;
            return 0;
        }
    }
    uint8_t *cls = malloc(vl->n > ul->n ? vl->n : ul->n);
    sp->mem = malloc((vl->n + 4 * ul->n) * sizeof *sp->mem);
    if (!sp->mem || !cls) {
        free(cls);
        free(sp->mem);
        sp->mem = NULL;
        return -1;
    }
    size_t cnt[4] = {0, 0, 0, 0};
    for (size_t i = 0; i < vl->n; i++) {
        uint32_t tp = vl->e[i].tp;
        unsigned m = 0;
        int ok = 1;
        for (int p = 0; p < g->npairs; p++) {
            int a = g->pair[p][0], b = g->pair[p][1];
            uint32_t ra = k->roff[a] + gen_t(tp, a), rb = k->roff[b] + gen_t(tp, b);
            if (ra > rb) ok = 0;
            else if (ra == rb) m |= 1u << p;
        }
        cls[i] = ok ? (uint8_t)m : 0xff;
        if (ok) cnt[m]++;
    }
    gen_ent *at = sp->mem;
    for (int m = 0; m < 4; m++) {
        sp->v[m] = at;
        at += cnt[m];
    }
    for (size_t i = 0; i < vl->n; i++)
        if (cls[i] != 0xff) sp->v[cls[i]][sp->nv[cls[i]]++] = vl->e[i];
    for (size_t i = 0; i < ul->n; i++) {
        uint32_t tp = ul->e[i].tp;
        unsigned le = 0;
        for (int p = 0; p < g->npairs; p++) {
            int a = g->pair[p][0], b = g->pair[p][1];
            if (k->coff[a] + gen_t(tp, a) <= k->coff[b] + gen_t(tp, b)) le |= 1u << p;
        }
        cls[i] = (uint8_t)le;
    }
    for (int m = 0; m < 4; m++) {
        sp->u[m] = at;
        if (sp->nv[m])
            for (size_t i = 0; i < ul->n; i++)
                if ((cls[i] & m) == (unsigned)m) sp->u[m][sp->nu[m]++] = ul->e[i];
        at += ul->n;
    }
    free(cls);
    return 0;
}

/* Computes the exact prune stats of 2D key k; *cand = number of nonzero candidates. */
static int gen_key2_stats(const gen_ctx *g, const gen_key2 *k, double eps, tw_prune_stats *st,
                          uint64_t *cand)
{
    memset(st, 0, sizeof *st);
    *cand = 0;
    gen_split sp;
    if (gen_split_make(g, k, &sp)) return -1;
    size_t maxu = 0;
    for (int m = 0; m < 4; m++)
        if (sp.nu[m] > maxu) maxu = sp.nu[m];
    double *va = NULL, *ub = malloc((maxu + 1) * sizeof *ub), *ue = malloc((maxu + 1) * sizeof *ue);
    size_t maxv = 0;
    for (int m = 0; m < 4; m++)
        if (sp.nv[m] > maxv) maxv = sp.nv[m];
    va = malloc((maxv + 1) * sizeof *va);
    if (!va || !ub || !ue) {
        free(va);
        free(ub);
        free(ue);
        free(sp.mem);
        return -1;
    }
    for (int m = 0; m < 4; m++) {
        size_t nv = sp.nv[m], nu = sp.nu[m];
        if (!nv || !nu) continue;
        for (size_t i = 0; i < nv; i++) va[i] = fabs(sp.v[m][i].v);
        for (size_t i = 0; i < nu; i++) ub[i] = fabs(sp.u[m][i].v);
        ue[nu] = 0.0;
        for (size_t i = nu; i-- > 0;) ue[i] = ue[i + 1] + ub[i] * ub[i];
        gen_two_pointer(va, nv, ub, ue, nu, eps, st);
        *cand += (uint64_t)nv * nu;
    }
    free(va);
    free(ub);
    free(ue);
    free(sp.mem);
    return 0;
}

/* One 2D entry during enumeration: packed (i,j,k) and value. */
typedef struct gen_entry {
    uint64_t key; /* i << 4L | j << 2L | k */
    double v;     /* C_ijk */
} gen_entry;

/* LSD radix sort of e[0..n) by key (bits = significant key bits); tmp holds n entries. */
static void gen_radix(gen_entry *e, gen_entry *tmp, size_t n, unsigned bits)
{
    enum { RB = 11, RN = 1 << RB };
    size_t *cnt = malloc(RN * sizeof *cnt);
    if (!cnt) return; /* caller checks order afterwards */
    gen_entry *src = e, *dst = tmp;
    for (unsigned sh = 0; sh < bits; sh += RB) {
        memset(cnt, 0, RN * sizeof *cnt);
        for (size_t i = 0; i < n; i++) cnt[(src[i].key >> sh) & (RN - 1)]++;
        size_t s = 0;
        for (size_t b = 0; b < RN; b++) {
            size_t t = cnt[b];
            cnt[b] = s;
            s += t;
        }
        for (size_t i = 0; i < n; i++) dst[cnt[(src[i].key >> sh) & (RN - 1)]++] = src[i];
        gen_entry *x = src;
        src = dst;
        dst = x;
    }
    if (src != e) memcpy(e, src, n * sizeof *e);
    free(cnt);
}

/* Enumerates the kept entries of key k (expected count `want`) into idx/val (malloc'd). */
/* Per-thread scratch of the enumeration, reused across blocks (fresh pages per block cost
 * page faults and cgroup charges: ~15 % of the run). */
typedef struct gen_scratch {
    gen_entry *e;    /* entries as enumerated */
    gen_entry *tmp;  /* radix sort buffer */
    size_t cap;      /* capacity of both, entries */
} gen_scratch;

/* Grows sc to hold n entries; returns 0 or -1. */
static int gen_scratch_reserve(gen_scratch *sc, size_t n)
{
    if (n <= sc->cap) return 0;
    size_t cap = n + n / 4;
    gen_entry *a = realloc(sc->e, cap * sizeof *a);
    if (!a) return -1;
    sc->e = a;
    gen_entry *b = realloc(sc->tmp, cap * sizeof *b);
    if (!b) return -1;
    sc->tmp = b;
    sc->cap = cap;
    return 0;
}

static tw_result gen_key2_enumerate(const gen_ctx *g, const gen_key2 *k, double eps,
                                    uint64_t want, gen_scratch *sc, uint32_t **idx_out,
                                    double **val_out, tw_error *err)
{
    *idx_out = NULL;
    *val_out = NULL;
    if (!want) return TW_OK;
    gen_split sp;
    if (gen_split_make(g, k, &sp))
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "generator: out of memory");
    int grown = gen_scratch_reserve(sc, (size_t)want);
    gen_entry *e = grown ? NULL : sc->e, *tmp = grown ? NULL : sc->tmp;
    uint32_t *idx = malloc((size_t)want * 3 * sizeof *idx);
    double *val = malloc((size_t)want * sizeof *val);
    if (!e || !tmp || !idx || !val) {
        free(idx);
        free(val);
        free(sp.mem);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                            "generator: out of memory for a block of %llu entries",
                            (unsigned long long)want);
    }
    const unsigned L = g->L;
    size_t n = 0;
    for (int m = 0; m < 4; m++) {
        for (size_t a = 0; a < sp.nv[m]; a++) {
            double v = sp.v[m][a].v, av = fabs(v);
            uint32_t tv = sp.v[m][a].tp;
            uint64_t base[3];
            for (int s = 0; s < 3; s++)
                base[s] = ((uint64_t)(k->roff[s] + gen_t(tv, s)) << L) + k->coff[s];
            const gen_ent *ul = sp.u[m];
            for (size_t b = 0; b < sp.nu[m]; b++) {
                double u = ul[b].v;
                if (!(av * fabs(u) > eps)) break;
                if (n == want) goto overflow;
                uint32_t tu = ul[b].tp;
                uint64_t i0 = base[0] + gen_t(tu, 0), i1 = base[1] + gen_t(tu, 1),
                         i2 = base[2] + gen_t(tu, 2);
                e[n].key = (i0 << (4 * L)) | (i1 << (2 * L)) | i2;
                e[n].v = v * u;
                n++;
            }
        }
    }
    free(sp.mem);
    sp.mem = NULL;
    if (n != want) goto overflow;
    gen_radix(e, tmp, n, 6 * L);
    const uint64_t mask = ((uint64_t)1 << (2 * L)) - 1;
    for (size_t i = 0; i < n; i++) {
        if (i && e[i].key <= e[i - 1].key) {
            free(idx);
            free(val);
            return tw_error_set(err, TW_ERR_INTERNAL, "generator: entries not unique after sort");
        }
        idx[3 * i] = (uint32_t)(e[i].key >> (4 * L));
        idx[3 * i + 1] = (uint32_t)((e[i].key >> (2 * L)) & mask);
        idx[3 * i + 2] = (uint32_t)(e[i].key & mask);
        val[i] = e[i].v;
    }
    *idx_out = idx;
    *val_out = val;
    return TW_OK;
overflow:
    free(sp.mem);
    free(idx);
    free(val);
    return tw_error_set(err, TW_ERR_INTERNAL,
                        "generator: enumeration found a different count than the stats (%llu)",
                        (unsigned long long)want);
}

/* ==== 1D factor blocks (separable form) ================================================ */

/* Returns the largest |c| of any u-partner block of the 1D block (levels lv, types ty). */
static double gen_partner_max(const gen_ctx *g, const unsigned lv[3], const unsigned ty[3])
{
    double best = 0.0;
    for (unsigned p = 0; p < 8; p++) {
        unsigned s[3];
        int ok = 1;
        for (int q = 0; q < 3; q++) {
            unsigned yp = (p >> q) & 1u;
            if (lv[q] > 0 && ty[q] == TW_BASIS_PHI && yp == TW_BASIS_PHI) ok = 0;
            s[q] = 2 * lv[q] + yp;
        }
        if (!ok) continue;
        double m = gen_list_of(g, s)->max_abs;
        if (m > best) best = m;
    }
    return best;
}

/* Returns 1 when descriptors s[3] form a canonical 1D key under the symmetry. */
static int gen_key1_canonical(const gen_ctx *g, const unsigned s[3])
{
    for (int p = 0; p < g->npairs; p++)
        if (s[g->pair[p][0]] > s[g->pair[p][1]]) return 0;
    return 1;
}

/* Collects the canonical entries of 1D block (lv, ty) kept by the partner threshold.  With
 * idx == NULL only counts/stats; returns the number of canonical nonzero entries. */
static uint64_t gen_key1_collect(const gen_ctx *g, const unsigned lv[3], const unsigned ty[3],
                                 double eps, uint32_t *idx, double *val, tw_prune_stats *st)
{
    unsigned s[3] = {2 * lv[0] + ty[0], 2 * lv[1] + ty[1], 2 * lv[2] + ty[2]};
    size_t o = ((size_t)s[0] * g->D + s[1]) * g->D + s[2];
    const uint32_t *tps = g->fac.tp[o];
    const double *vs = g->fac.v[o];
    double pm = gen_partner_max(g, lv, ty);
    /* a factor whose partner blocks are all zero can never be part of a nonzero 2D entry */
    double thr = pm > 0.0 ? eps / pm : INFINITY;
    int eq[2] = {0, 0};
    for (int p = 0; p < g->npairs; p++) eq[p] = s[g->pair[p][0]] == s[g->pair[p][1]];
    memset(st, 0, sizeof *st);
    uint64_t cand = 0, k = 0;
    for (size_t e = 0; e < g->fac.n[o]; e++) { /* translates ascending */
        uint32_t t[3] = {gen_t(tps[e], 0), gen_t(tps[e], 1), gen_t(tps[e], 2)};
        int ok = 1;
        for (int p = 0; p < g->npairs; p++)
            if (eq[p] && t[g->pair[p][0]] > t[g->pair[p][1]]) ok = 0;
        if (!ok) continue;
        double v = vs[e];
        cand++;
        double av = fabs(v);
        if (av > thr) {
            st->kept++;
            st->kept_energy += v * v;
            if (av > st->max_kept) st->max_kept = av;
            if (idx) {
                idx[3 * k] = t[0];
                idx[3 * k + 1] = t[1];
                idx[3 * k + 2] = t[2];
                val[k] = v;
            }
            k++;
        } else {
            st->dropped++;
            st->dropped_energy += v * v;
            if (av > st->max_dropped) st->max_dropped = av;
        }
    }
    return cand;
}

/* ==== driver ============================================================================ */

/* Returns the TW_SYM_* flags of the masks; see header. */
unsigned tw_gen_symmetry(const tw_mask m[3])
{
    unsigned f = 0;
#define TW_SAME(a, b) \
    (m[a].n == m[b].n && !memcmp(m[a].h, m[b].h, m[a].n * sizeof(double)))
    if (TW_SAME(0, 1)) f |= TW_SYM_IJ;
    if (TW_SAME(1, 2)) f |= TW_SYM_JK;
    if (TW_SAME(0, 2)) f |= TW_SYM_IK;
#undef TW_SAME
    return f;
}

/* One block of the job: its key, stats, and (materialized) expected entry count. */
typedef struct gen_block {
    tw_tensor_block_key key; /* key */
    unsigned lv[3], ty[3];   /* levels and types (2D types or 1D φ/ψ by form) */
    tw_prune_stats st;       /* exact prune stats */
} gen_block;

/* Emission window limits: blocks and kept entries generated before the sink drains them. */
#define GEN_WINDOW_BLOCKS 256
#define GEN_WINDOW_ENTRIES ((uint64_t)8 << 20)

/* One generated block waiting for the sink. */
typedef struct gen_out {
    uint32_t *idx;   /* 3n indices (owned) */
    double *val;     /* n values (owned) */
    size_t n;        /* entries */
    tw_result r;     /* generation result */
    tw_error e;      /* its detail */
} gen_out;

/* Sets up the context of a valid job: sizes, symmetry and the slot pairs it exchanges. */
static void gen_ctx_init(gen_ctx *g, const tw_gen_job *job)
{
    memset(g, 0, sizeof *g);
    g->job = job;
    g->L = job->levels;
    g->D = 2 * job->levels;
    g->sym = tw_gen_symmetry(job->mask);
    if ((g->sym & (TW_SYM_IJ | TW_SYM_JK)) == (TW_SYM_IJ | TW_SYM_JK)) {
        g->npairs = 2;
        g->pair[0][0] = 0, g->pair[0][1] = 1, g->pair[1][0] = 1, g->pair[1][1] = 2;
    } else if (g->sym & TW_SYM_IJ) {
        g->npairs = 1, g->pair[0][0] = 0, g->pair[0][1] = 1;
    } else if (g->sym & TW_SYM_JK) {
        g->npairs = 1, g->pair[0][0] = 1, g->pair[0][1] = 2;
    } else if (g->sym & TW_SYM_IK) {
        g->npairs = 1, g->pair[0][0] = 0, g->pair[0][1] = 2;
    }
}

/* Frees what the context owns (the lists and the factor tensors). */
static void gen_ctx_free(gen_ctx *g)
{
    if (g->lists) {
        for (size_t i = 0; i < (size_t)g->D * g->D * g->D; i++) free(g->lists[i].e);
        free(g->lists);
    }
    tw_factor_sparse_free(&g->fac);
}

/* Computes the exact 1D factor tensors into g->fac and records their figures in *sum. */
static tw_result gen_factors(gen_ctx *g, const tw_gen_job *job, tw_gen_summary *sum,
                             tw_error *err)
{
    double t0 = 0.0;
#ifdef _OPENMP
    t0 = omp_get_wtime();
#endif
    /* weight of a block: the orientations it stands for (0: a permuted copy, not stored) */
    const unsigned D = g->D;
    const size_t nb = (size_t)D * D * D;
    uint8_t *wt = calloc(nb, 1);
    if (!wt) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "generator: out of memory");
    for (size_t o = 0; o < nb; o++) {
        unsigned so[3] = {(unsigned)(o / ((size_t)D * D)), (unsigned)(o / D % D), (unsigned)(o % D)}, sc[3];
        int perm[3];
        gen_canon(g, so, sc, perm);
        wt[((size_t)sc[0] * D + sc[1]) * D + sc[2]]++;
    }
    tw_result r;
    if (job->levels <= TW_FACTOR_MAX_LEVEL) { /* dense: the fastest path where it fits */
        tw_factor1d dense;
        r = tw_factor1d_compute(job->mask, job->levels, job->threads, &dense, err);
        if (r == TW_OK) r = tw_factor_sparse_from_dense(&dense, wt, &g->fac, err);
        tw_factor1d_free(&dense);
    } else {
        r = tw_factor_sparse_compute(job->mask, job->levels, job->threads, wt,
                                     TW_GEN_MAX_1D_ENTRIES, &g->fac, err);
    }
    free(wt);
    if (r != TW_OK) return r;
#ifdef _OPENMP
    sum->seconds_factor = omp_get_wtime() - t0;
#endif
    (void)t0;
    sum->floored = g->fac.floored;
    sum->max_floored = g->fac.max_floored;
    sum->floor = g->fac.floor;
    sum->cc_residual = g->fac.cc_residual;
    sum->max_1d = g->fac.max_abs;
    for (int s = 0; s < 3; s++) sum->centre[s] = g->fac.centre[s];
    sum->tau[0] = g->fac.tau[0];
    sum->tau[1] = g->fac.tau[1];
    sum->tau_error = g->fac.tau_error;
    return TW_OK;
}

/* Lists every 2D key in pack order with its exact stats (in parallel) and adds the stats of
 * the keys with candidates to sum->total_2d.  On success *out holds the calloc'd keys, *n of
 * them, and cand (same length) each key's candidate count; the caller frees both. */
static tw_result gen_plan_2d(const gen_ctx *g, const tw_gen_job *job, tw_gen_summary *sum,
                             gen_block **out, uint64_t **cand, size_t *n, tw_error *err)
{
    const unsigned L = g->L;
    size_t n2 = (size_t)(3 * L + 1) * (3 * L + 1) * (3 * L + 1); /* >= keys */
    gen_block *k2 = calloc(n2, sizeof *k2);
    uint64_t *cand2 = calloc(n2, sizeof *cand2);
    if (!k2 || !cand2) {
        free(k2);
        free(cand2);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "generator: out of memory");
    }
    size_t nk2 = 0;
    for (unsigned l0 = 0; l0 < L; l0++)
        for (unsigned l1 = 0; l1 < L; l1++)
            for (unsigned l2 = 0; l2 < L; l2++)
                for (unsigned a = 0; a < 4; a++)
                    for (unsigned b = 0; b < 4; b++)
                        for (unsigned c = 0; c < 4; c++) {
                            if ((a == 0 && l0) || (b == 0 && l1) || (c == 0 && l2)) continue;
                            gen_block *B = &k2[nk2++];
                            B->lv[0] = l0, B->lv[1] = l1, B->lv[2] = l2;
                            B->ty[0] = a, B->ty[1] = b, B->ty[2] = c;
                        }
    int fail = 0;
#pragma omp parallel for schedule(dynamic, 1) num_threads(job->threads) reduction(| : fail)
    for (size_t i = 0; i < nk2; i++) {
        gen_key2 k;
        gen_key2_make(&k, k2[i].lv, k2[i].ty);
        k2[i].key = k.key;
        if (gen_key2_stats(g, &k, job->eps, &k2[i].st, &cand2[i])) fail = 1;
        if (cand2[i] && k2[i].st.kept == 0) k2[i].st.skipped = 1;
    }
    if (fail) {
        free(k2);
        free(cand2);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "generator: out of memory (stats)");
    }
    for (size_t i = 0; i < nk2; i++)
        if (cand2[i]) gen_stats_add(&sum->total_2d, &k2[i].st);
    *out = k2;
    *cand = cand2;
    *n = nk2;
    return TW_OK;
}

/* Lists the canonical 1D factor blocks that have candidates, with their exact stats, and
 * adds them to sum->total_1d.  Returns the calloc'd blocks (*n of them) or NULL (out of
 * memory). */
static gen_block *gen_plan_1d(const gen_ctx *g, const tw_gen_job *job, tw_gen_summary *sum,
                              size_t *n)
{
    const unsigned L = g->L;
    gen_block *blocks = calloc((size_t)8 * L * L * L, sizeof *blocks);
    if (!blocks) return NULL;
    size_t nb = 0;
    for (unsigned l0 = 0; l0 < L; l0++)
        for (unsigned l1 = 0; l1 < L; l1++)
            for (unsigned l2 = 0; l2 < L; l2++)
                for (unsigned a = 0; a < 2; a++)
                    for (unsigned b = 0; b < 2; b++)
                        for (unsigned c = 0; c < 2; c++) {
                            gen_block B = {.lv = {l0, l1, l2}, .ty = {a, b, c}};
                            unsigned s[3] = {2 * l0 + a, 2 * l1 + b, 2 * l2 + c};
                            if (!gen_key1_canonical(g, s)) continue;
                            if (!gen_key1_collect(g, B.lv, B.ty, job->eps, NULL, NULL, &B.st))
                                continue;
                            if (!B.st.kept) B.st.skipped = 1;
                            B.key.dims = 1;
                            for (int q = 0; q < 3; q++) {
                                B.key.level[q] = (uint8_t)B.lv[q];
                                B.key.type[q] = (uint8_t)B.ty[q];
                            }
                            gen_stats_add(&sum->total_1d, &B.st);
                            blocks[nb++] = B;
                        }
    *n = nb;
    return blocks;
}

/* Plans the job's stored blocks: the exact 2D stats always (they are the prune report), then
 * the blocks of the job's form.  On success *out holds the calloc'd blocks, *n of them. */
static tw_result gen_plan(const gen_ctx *g, const tw_gen_job *job, tw_gen_summary *sum,
                          gen_block **out, size_t *n, tw_error *err)
{
    gen_block *k2 = NULL;
    uint64_t *cand2 = NULL;
    size_t nk2 = 0, nb = 0;
    tw_result r = gen_plan_2d(g, job, sum, &k2, &cand2, &nk2, err);
    if (r != TW_OK) return r;
    if (job->form == TW_TENSOR_MATERIALIZED) {
        for (size_t i = 0; i < nk2; i++)
            if (cand2[i]) k2[nb++] = k2[i];
        *out = k2;
    } else {
        free(k2);
        *out = gen_plan_1d(g, job, sum, &nb);
        if (!*out) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "generator: out of memory");
    }
    free(cand2);
    *n = nb;
    return r;
}

/* Generates the entries of block B into *o (owned arrays), on the calling thread. */
static void gen_block_fill(const gen_ctx *g, const tw_gen_job *job, const gen_block *B,
                           gen_scratch *scr, gen_out *o)
{
    memset(o, 0, sizeof *o);
    if (job->form == TW_TENSOR_MATERIALIZED) {
        gen_key2 k;
        gen_key2_make(&k, B->lv, B->ty);
        o->r = gen_key2_enumerate(g, &k, job->eps, B->st.kept, scr, &o->idx, &o->val, &o->e);
        o->n = (size_t)B->st.kept;
    } else if (B->st.kept) {
        o->n = (size_t)B->st.kept;
        o->idx = malloc(3 * o->n * sizeof *o->idx);
        o->val = malloc(o->n * sizeof *o->val);
        tw_prune_stats st2;
        if (!o->idx || !o->val)
            o->r = tw_error_set(&o->e, TW_ERR_OUT_OF_MEMORY, "generator: out of memory");
        else
            gen_key1_collect(g, B->lv, B->ty, job->eps, o->idx, o->val, &st2);
    }
}

/* Emits this shard's blocks (every shard_count-th of blocks[0..nb), from shard_index): windows
 * of consecutive blocks, bounded by GEN_WINDOW_BLOCKS and GEN_WINDOW_ENTRIES kept entries,
 * are generated in parallel, then handed to the sink in key order by this thread alone, so
 * no thread waits on another while the sink compresses.  Counts emitted blocks and entries
 * in *sum; returns the first error of generation or sink. */
static tw_result gen_emit(const gen_ctx *g, const tw_gen_job *job, const gen_block *blocks,
                          size_t nb, tw_gen_summary *sum, tw_error *err)
{
    tw_error first_err;
    memset(&first_err, 0, sizeof first_err);
    tw_result first_r = TW_OK;
    uint64_t done_blocks = 0, mine = 0;
    size_t *my = malloc((nb ? nb : 1) * sizeof *my);
    gen_out *res = calloc(GEN_WINDOW_BLOCKS, sizeof *res);
    gen_scratch *scr = calloc(job->threads, sizeof *scr);
    if (!my || !res || !scr) {
        free(my);
        free(res);
        free(scr);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "generator: out of memory");
    }
    for (size_t i = 0; i < nb; i++)
        if (i % job->shard_count == job->shard_index) my[mine++] = i;
    for (size_t w0 = 0; w0 < mine && first_r == TW_OK;) {
        size_t w1 = w0;
        uint64_t budget = 0;
        while (w1 < mine && w1 - w0 < GEN_WINDOW_BLOCKS &&
               (w1 == w0 || budget + blocks[my[w1]].st.kept <= GEN_WINDOW_ENTRIES))
            budget += blocks[my[w1++]].st.kept;
        size_t wn = w1 - w0;
#pragma omp parallel for schedule(dynamic, 1) num_threads(job->threads)
        for (size_t q = 0; q < wn; q++) {
            int tid = 0;
#ifdef _OPENMP
            tid = omp_get_thread_num();
#endif
            gen_block_fill(g, job, &blocks[my[w0 + q]], &scr[tid], &res[q]);
        }
        for (size_t q = 0; q < wn; q++) {
            gen_out *o = &res[q];
            const gen_block *B = &blocks[my[w0 + q]];
            if (first_r == TW_OK && o->r != TW_OK) first_r = o->r, first_err = o->e;
            if (first_r == TW_OK) {
                tw_result rr = job->sink(job->sink_user, &B->key, o->n, o->idx, o->val, &B->st,
                                         &o->e);
                if (rr != TW_OK) {
                    first_r = rr;
                    first_err = o->e;
                } else {
                    sum->blocks_emitted++;
                    sum->entries_emitted += o->n;
                    done_blocks++;
                    if (job->progress) job->progress(job->progress_user, done_blocks, mine);
                }
            }
            free(o->idx);
            free(o->val);
            o->idx = NULL;
            o->val = NULL;
        }
        w0 = w1;
    }
    for (unsigned q = 0; q < job->threads; q++) free(scr[q].e), free(scr[q].tmp);
    free(scr);
    free(my);
    free(res);
    if (first_r != TW_OK && err) *err = first_err;
    return first_r;
}

/* Runs the job: factors, lists, plan (stats), `ready`, emission; see header. */
tw_result tw_gen_run(const tw_gen_job *job, tw_gen_summary *summary, tw_error *err)
{
    tw_gen_summary sum;
    memset(&sum, 0, sizeof sum);
    if (!job || !job->sink || job->threads < 1 || job->shard_count < 1 ||
        job->shard_index >= job->shard_count || !(job->eps >= 0.0) || !isfinite(job->eps))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "generator: invalid job");
    gen_ctx g;
    gen_ctx_init(&g, job);
    sum.symmetry = g.sym;
    gen_block *blocks = NULL;
    size_t nb = 0;
    tw_result r = gen_factors(&g, job, &sum, err);
    if (r != TW_OK) return r;
    if ((r = gen_build_lists(&g, err)) != TW_OK) goto done;
    for (size_t i = 0; i < (size_t)g.D * g.D * g.D; i++) sum.nonzero_1d += g.lists[i].n;
    if ((r = gen_plan(&g, job, &sum, &blocks, &nb, err)) != TW_OK) goto done;
    sum.blocks = nb;
    if (job->form == TW_TENSOR_MATERIALIZED && sum.total_2d.kept > TW_GEN_MAX_2D_ENTRIES) {
        r = tw_error_set(err, TW_ERR_RANGE,
                         "generator: a materialized tensor at L = %u, eps = %g would store %llu "
                         "2D entries, over the limit of %llu (2^30); use the separable form "
                         "or a larger eps",
                         job->levels, job->eps, (unsigned long long)sum.total_2d.kept,
                         (unsigned long long)TW_GEN_MAX_2D_ENTRIES);
        goto done;
    }
    if (job->ready) job->ready(job->ready_user, &sum);
    r = gen_emit(&g, job, blocks, nb, &sum, err);
done:
    free(blocks);
    gen_ctx_free(&g);
    if (summary) *summary = sum;
    return r;
}
