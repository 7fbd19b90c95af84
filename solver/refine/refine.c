/* refine.c — the refinement driver (seed Algorithm 1) and the magnitude baseline, the
 * choice of the rank tolerance τ, and the dispatch to the methods (result.c keeps the
 * result's bookkeeping).
 *
 * The tree (refine_internal.h): per face the root φ0, its child the level-0 node, and each
 * node's four children.  A step offers candidates: step 0 the φ0 of every face; then the
 * three wavelets of every child node of a node that has a kept coefficient (the level-0
 * node for a kept φ0), down to max_level.  The candidates of a step are built in batches
 * that fit the memory cap (tw_colsrc_columns) and offered to the rank test (rank.c) batch
 * by batch; each coefficient is offered once (a flag per light index), so a rejected one is
 * never offered again and a node none of whose coefficients was kept has no offered
 * subtree.  After each step the kept system is solved (three right-hand sides) and traced.
 *
 * The rank tolerance (tw_rank_offer): a candidate is kept when its residual r after
 * projection onto the kept columns (and the candidates kept before it in pivot order)
 * satisfies ‖r‖ > max(τ‖k‖, τ_σ σ̂_max): relative to the column (collinearity: a column
 * within angle ~τ of the kept span adds nothing), and relative to σ_max of M (a direction
 * whose singular value would be below τ_σ σ_max amplifies noise by more than 1/τ_σ against
 * the strongest one; this is what stops a convex Lambertian object near its few
 * observable dimensions).  τ_σ = rank_tol_sigma, or τ when that is 0.  τ is clamped to
 * ≥ TW_RANK_TOL_MIN = 1e-6.
 *
 * Choosing τ (tol_rule):
 *   - fixed: rank_tol.
 *   - discrepancy, in one pass: the tree is refined at τ = 0.5 until no candidate passes;
 *     then τ is lowered to the next value of the grid 0.5, 0.3, 0.2, 0.1, 0.05, 0.03, 0.02,
 *     0.01, 0.005, 0.002, 0.001, 1e-4, every candidate rejected so far is offered again (with its projection
 *     on the columns kept before its rejection, stored within mem_cap / Z_SHARE, so that
 *     only the columns kept since are projected: tw_rank_offer_prior) and
 *     the tree grows on from what is kept, and so on (at most min(m/2, faces·4^(max_level+1))
 *     columns).  With σ known (noise_sigma ≥ 0) the pass stops at the first stage whose fit
 *     has ‖M L − b‖² ≤ 3mσ²(1 + 2√(2/(3m))) — the misfit within two standard deviations of
 *     the noise's χ².  The kept system is nested (append order; R's leading block factors
 *     every prefix), so ‖M L_p − b‖² of every prefix p comes from one triangular solve, and
 *     the smallest prefix within the bound is taken: the simplest light that explains the
 *     data to the noise, with no refinement repeated.  Each stage's result is an Algorithm-1
 *     result at its τ (every kept column passed at a τ at least as large, every rejected one
 *     failed at it).  The pass also stops at a stage that did not pay for its columns: when
 *     its drop in ‖M L − b‖² is below 3·(columns added)·ln(3m)·σ̂², σ̂² = ‖M L − b‖²/(3(m − n))
 *     of its fit (the data method's BIC, applied to the stage): lowering τ further fits
 *     noise.  With σ unknown that σ̂ of the last stage (the unbiased estimate when its fit
 *     captures the signal) sets the bound.  When a given σ meets no stage (model error above the noise), the result says
 *     so (sigma_fallback, tol_reason "WARNING") and σ̂ is used instead: never the smallest
 *     τ.
 *     Pixel rows with σ̂: the bound counts the dimensions a light can move the prediction in
 *     (the vertex samples), not the pixels, plus the misfit no light can change (pixel_bound).
 *   - kfold: the observations are split into k folds by index (x mod k); for each τ of the
 *     grid the tree is refined on k − 1 folds and the held-out fold's squared error is
 *     summed over the folds; the τ with the least held-out error wins (ties: the larger τ).
 *
 * The data method (TW_REFINE_DATA): the tree of the rank method, but a node's candidates
 * (its three wavelets, one group) go to the rank test only when adding them alone to the
 * kept columns lowers ‖M L − b‖² over R, G, B by more than 3 ln(3m) σ² per wavelet: the
 * BIC, whose penalty is ln(number of scalar observations) per scalar parameter, and each
 * wavelet is three (docs/SOLVER.md derives it).  The drop is exact (rank.c: g = Kᵀr,
 * drop = gᵀS⁻¹g on the group's block of the residual Gram S).  σ² is the larger of the
 * given σ² and the current fit's ‖M L − b‖²/(3(m − n)) at each batch: the residual
 * estimate starts high (signal not yet fitted), which makes early gates conservative
 * only; candidates turned away wait, and when the tree has no new candidates they are
 * offered again at the σ of then, until such a pass keeps nothing.  τ is rank_tol when
 * fixed, else DATA_TAU (numerical independence only: the gate is the regulariser).
 *
 * Magnitude baseline (Peers & Dutré 2005): the same tree, but a step splits the leaves
 * whose kept coefficients are largest (RGB norm of the node's coefficients), the top half
 * of the splittable leaves per step, until the budget (max_coeffs, else the number of
 * coefficients the rank method keeps at the same τ) is reached; children are kept unless
 * numerically dependent (τ = TW_RANK_TOL_MIN, τ_σ = 1e-7). */
#include <cblas.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "solver/observe/pixels_internal.h"
#include "solver/refine/gradient_internal.h"
#include "solver/refine/coverage_internal.h"
#include "solver/refine/methods_internal.h"
#include "solver/refine/rank_internal.h"
#include "solver/refine/status_internal.h"
#include "triwave/basis.h"

#define TAU_SIGMA_MAGNITUDE 1e-7
#define DATA_SIGMA_WARN 1.5 /* data method: warn when the fit's σ exceeds the given one so */
#define DATA_TAU 1e-3  /* the data method's rank tolerance unless one is given */
#define NONNEG_COARSE 2   /* levels < this are complete in the non-negative solve */
#define Z_SHARE 16        /* one-pass τ: stored projections hold at most mem_cap / this */

#define TAU_GRID_MAX 16
static const double tau_grid[] = {0.5, 0.3, 0.2, 0.1, 0.05, 0.03, 0.02, 0.01, 0.005, 0.002,
                                  0.001, 1e-4};
#define TAU_GRID_N (sizeof tau_grid / sizeof tau_grid[0])

/* Returns the data method's penalty per scalar parameter (file header): ln of the scalar
 * observations 3m, the BIC's. */
static double data_penalty(size_t m)
{
    return log(3.0 * (double)m);
}

/* ---- the tree ------------------------------------------------------------------------ */

/* Geometry of the domain's faces. */
typedef struct tree {
    unsigned faces, L;     /* faces, level */
    size_t N, n2;          /* side, N² */
} tree;

/* Returns the level of face index b > 0 and its node's translates (tw_basis2_decode; it
 * cannot fail: b < N², L <= TW_DOMAIN_MAX_LEVEL). */
static unsigned node_of(const tree *t, size_t b, size_t *ty, size_t *tx)
{
    unsigned l = 0, type;
    uint64_t tv = 0, tu = 0;
    tw_basis2_decode(t->L, b, &l, &type, &tv, &tu);
    *ty = (size_t)tv, *tx = (size_t)tu;
    return l;
}

/* Appends the three coefficients of node (l, ty, tx) of face f to list (not yet offered). */
static size_t push_node(const tree *t, unsigned f, unsigned l, size_t ty, size_t tx,
                        const uint8_t *offered, uint32_t *list, size_t n)
{
    size_t s = (size_t)1 << l, base = (size_t)f * t->n2;
    size_t b[3] = {ty * t->N + s + tx, (s + ty) * t->N + tx, (s + ty) * t->N + s + tx};
    for (int k = 0; k < 3; k++)
        if (!offered[base + b[k]]) list[n++] = (uint32_t)(base + b[k]);
    return n;
}

/* Appends the children coefficients of the node holding kept coefficient j (for a φ0, the
 * level-0 node) down to max_level; returns the new count. */
static size_t push_children(const tree *t, uint32_t j, unsigned max_level, const uint8_t *offered,
                            uint32_t *list, size_t n)
{
    unsigned f = (unsigned)(j / t->n2);
    size_t b = j % t->n2;
    if (b == 0) return max_level < t->L ? push_node(t, f, 0, 0, 0, offered, list, n) : n;
    size_t ty, tx;
    unsigned l = node_of(t, b, &ty, &tx);
    if (l + 1 > max_level || l + 1 >= t->L) return n;
    for (size_t dy = 0; dy < 2; dy++)
        for (size_t dx = 0; dx < 2; dx++)
            n = push_node(t, f, l + 1, 2 * ty + dy, 2 * tx + dx, offered, list, n);
    return n;
}

/* Returns the node key of coefficient j (its node's ad index, or j for a φ0). */
static uint32_t node_key(const tree *t, uint32_t j)
{
    size_t b = j % t->n2, ty, tx;
    if (b == 0) return j;
    unsigned l = node_of(t, b, &ty, &tx);
    return (uint32_t)(j - b + ty * t->N + ((size_t)1 << l) + tx);
}

/* ---- one refinement at a fixed τ ----------------------------------------------------- */

/* What a run of the tree produces, before it becomes a result. */
typedef struct run {
    tw_rank rk;              /* the kept system */
    uint32_t *index;         /* rk.n kept indices in append order (owned) */
    tw_refine_step *trace;   /* steps (owned) */
    size_t steps, trace_cap; /* entries, allocated */
    uint32_t *pending;       /* data method: candidates the misfit gate turned away;
                                progressive τ: those the rank test rejected (owned) */
    double *pending_rel;     /* progressive: their relative residuals at rejection (owned) */
    double **pending_z;      /* progressive: each one's projection on the columns kept before
                                its rejection (tw_rank_prior; owned, NULL: not stored) */
    size_t *pending_zlen;    /* progressive: its entries */
    size_t z_bytes;          /* progressive: bytes of the stored projections */
    size_t npending;         /* their count */
    double sigma_eff;        /* data method: the σ of the last gate */
    double tau;              /* the rank tolerance now (progressive: lowered per stage) */
    size_t nstage;           /* progressive: stages run */
    size_t stage_n[TAU_GRID_MAX]; /* progressive: kept columns at the end of each stage */
    int sigma_fallback;      /* 1: the given σ met no bound; the estimated σ was used */
    double stage_rss[TAU_GRID_MAX]; /* progressive: ‖ML − b‖² at the end of each stage */
    int stage_stop;          /* progressive: stopped where a stage no longer paid (BIC) */
    double t_columns, t_rank, t_solve; /* where the time went */
} run;

/* How a run of the tree proceeds. */
typedef struct run_cfg {
    double tau;              /* rank tolerance */
    int magnitude;           /* 1: Peers & Dutré splitting, budget coefficients */
    size_t budget;           /* magnitude: coefficients to reach; rank: max_coeffs (0: none) */
    const uint8_t *train;    /* rows used (NULL: all), for k-fold: other rows are zeroed */
    double sigma;            /* noise σ for the misfit (< 0: none) */
    int trace;               /* 1: call opts->on_step */
    int data;                /* 1: the misfit gate of the data method (file header) */
    int progressive;         /* 1: automatic τ in one pass (file header): τ runs down
                                tau_grid, each stage re-offering what the last rejected */
    double bound;            /* progressive: stop at the first stage with ‖ML − b‖² ≤ bound
                                (0: run every stage) */
} run_cfg;

/* Frees a run. */
static void run_free(run *r)
{
    tw_rank_free(&r->rk);
    free(r->index);
    free(r->trace);
    free(r->pending);
    free(r->pending_rel);
    for (size_t c = 0; r->pending_z && c < r->npending; c++) free(r->pending_z[c]);
    free(r->pending_z);
    free(r->pending_zlen);
    memset(r, 0, sizeof *r);
}

/* Builds the columns of cand[0..k) (rows outside train zeroed) into K. */
static tw_result build_columns(tw_colsrc *cs, const uint32_t *cand, size_t k, const uint8_t *train,
                               double *K, double *secs, tw_error *err)
{
    double t0 = tw_now_seconds();
    size_t m = tw_colsrc_desc(cs)->obs->count;
    tw_result r = tw_colsrc_columns(cs, cand, k, K, err);
    if (r == TW_OK && train)
        for (size_t c = 0; c < k; c++)
            for (size_t x = 0; x < m; x++)
                if (!train[x]) K[c * m + x] = 0;
    *secs += tw_now_seconds() - t0;
    return r;
}

/* Sets *s2 to the data method's σ² for the gate: the larger of the given σ² and the current
 * fit's ‖M x − b‖²/(3(m − n)) (file header); TW_OK or the error of the solve. */
static tw_result gate_sigma2(const run_cfg *cfg, const run *r, double *s2, tw_error *err)
{
    double *x = malloc((3 * r->rk.n + 1) * sizeof *x), rss[3];
    if (!x) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    tw_result res = tw_rank_solve(&r->rk, 0, x, rss, err);
    free(x);
    if (res != TW_OK) return res;
    size_t m = r->rk.m, n = r->rk.n;
    double est = m > n ? (rss[0] + rss[1] + rss[2]) / (3.0 * (double)(m - n)) : 0;
    double given = cfg->sigma > 0 ? cfg->sigma * cfg->sigma : 0;
    *s2 = est > given ? est : given;
    return TW_OK;
}

/* Returns the bytes the stored projections of the one-pass τ may hold: a share of the
 * memory cap (unbounded without one). */
static size_t z_budget(const tw_refine_opts *o)
{
    return o->mem_cap ? o->mem_cap / Z_SHARE : SIZE_MAX;
}

/* Keeps rejected candidate c of a progressive offer: its relative residual, and its
 * projection zout (len entries) when the budget allows. */
static void pend_rejected(const tw_refine_opts *o, run *r, uint32_t c, double rel,
                          const double *zout, size_t len)
{
    double *z = NULL;
    if (len && r->z_bytes + len * sizeof *z <= z_budget(o) && (z = malloc(len * sizeof *z))) {
        memcpy(z, zout, len * sizeof *z);
        r->z_bytes += len * sizeof *z;
    }
    r->pending_rel[r->npending] = rel;
    r->pending_z[r->npending] = z;
    r->pending_zlen[r->npending] = z ? len : 0;
    r->pending[r->npending++] = c;
}

/* Offers the candidates cand[0..k) to the system in batches that fit the memory cap;
 * appends the kept ones to r->index; *kept gets their count.  With cfg->data, label[c] is
 * candidate c's node (its misfit group) and those the gate turns away join r->pending.
 * With cfg->progressive, the rejected join r->pending with their relative residuals and
 * projections; cz[c] (czlen[c] entries; cz NULL: none) is candidate c's stored projection,
 * freed here. */
static tw_result offer_all(tw_colsrc *cs, const tw_refine_opts *o, const run_cfg *cfg, run *r,
                           const uint32_t *cand, const uint32_t *label, size_t k, double **cz,
                           const size_t *czlen, size_t *kept, tw_error *err)
{
    size_t m = r->rk.m;
    *kept = 0;
    size_t batch = k;
    if (o->mem_cap) {
        size_t held = r->rk.mem_peak, room = o->mem_cap > held ? o->mem_cap - held : 0;
        while (batch > 1 && batch * m * sizeof(double) + tw_rank_offer_bytes(&r->rk, batch) > room)
            batch /= 2;
    }
    double *K = malloc((batch ? batch : 1) * m * sizeof *K);
    unsigned char *flag = malloc(batch ? batch : 1);
    size_t *order = malloc((batch ? batch : 1) * sizeof *order);
    uint32_t *grown = realloc(r->index, (r->rk.n + k + 1) * sizeof *grown);
    if (!K || !flag || !order || !grown) {
        free(K), free(flag), free(order);
        if (grown) r->index = grown;
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: %zu candidate columns of %zu "
                            "rows (%zu bytes) do not fit in memory", batch, m,
                            batch * m * sizeof *K);
    }
    r->index = grown;
    double *rel = cfg->progressive ? malloc((batch ? batch : 1) * sizeof *rel) : NULL;
    if (cfg->data || cfg->progressive) {
        uint32_t *pg = realloc(r->pending, (r->npending + k + 1) * sizeof *pg);
        if (pg) r->pending = pg;
        double *pr = cfg->progressive ? realloc(r->pending_rel, (r->npending + k + 1) * sizeof *pr)
                                      : NULL;
        if (pr) r->pending_rel = pr;
        double **pz = cfg->progressive ? realloc(r->pending_z, (r->npending + k + 1) * sizeof *pz)
                                       : NULL;
        if (pz) r->pending_z = pz;
        size_t *pl = cfg->progressive
                         ? realloc(r->pending_zlen, (r->npending + k + 1) * sizeof *pl)
                         : NULL;
        if (pl) r->pending_zlen = pl;
        if (!pg || (cfg->progressive && (!pr || !rel || !pz || !pl))) {
            free(K), free(flag), free(order), free(rel);
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
        }
    }
    tw_result res = TW_OK;
    size_t *zlen = cfg->progressive ? malloc((batch ? batch : 1) * sizeof *zlen) : NULL;
    size_t c0 = 0;
    for (; c0 < k && res == TW_OK; c0 += batch) {
        size_t nb = k - c0 < batch ? k - c0 : batch;
        res = build_columns(cs, cand + c0, nb, cfg->train, K, &r->t_columns, err);
        if (res != TW_OK) break;
        size_t cap = cfg->budget && !cfg->magnitude ? cfg->budget : 0, left = 0, nacc = 0;
        if (cap) {
            if (r->rk.n >= cap) break;
            left = cap - r->rk.n;
        }
        double t0 = tw_now_seconds();
        double ts = cfg->magnitude ? TAU_SIGMA_MAGNITUDE
                                   : o->rank_tol_sigma > 0 ? o->rank_tol_sigma : r->tau;
        tw_rank_gate gate = {0};
        if (cfg->data) {
            double s2 = 0;
            res = gate_sigma2(cfg, r, &s2, err);
            if (res != TW_OK) break;
            r->sigma_eff = sqrt(s2);
            gate = (tw_rank_gate){.group = label + c0,
                                  .thresh = 3.0 * data_penalty(r->rk.m) * s2};
        }
        size_t n0 = r->rk.n;
        double *zout = zlen && n0 ? malloc(nb * n0 * sizeof *zout) : NULL;
        tw_rank_prior prior = {.len = czlen ? czlen + c0 : NULL,
                               .z = cz ? (const double *const *)(cz + c0) : NULL,
                               .zout = zout, .zout_len = zout ? zlen : NULL};
        res = tw_rank_offer_prior(&r->rk, K, nb, cfg->magnitude ? TW_RANK_TOL_MIN : r->tau, ts,
                                  left, cfg->data ? &gate : NULL, &prior, flag, order, &nacc, rel,
                                  err);
        r->t_rank += tw_now_seconds() - t0;
        for (size_t c = 0; cfg->data && res == TW_OK && c < nb; c++)
            if (flag[c] == 2) r->pending[r->npending++] = cand[c0 + c];
        for (size_t c = 0; cfg->progressive && res == TW_OK && c < nb; c++)
            if (flag[c] == 0)
                pend_rejected(o, r, cand[c0 + c], rel[c], zout ? zout + c * n0 : NULL,
                              zout ? zlen[c] : 0);
        free(zout);
        for (size_t c = 0; cz && c < nb; c++) {
            r->z_bytes -= czlen[c0 + c] * sizeof **cz;
            free(cz[c0 + c]);
            cz[c0 + c] = NULL;
        }
        size_t base = r->rk.n - nacc;
        for (size_t t = 0; t < nacc; t++) r->index[base + t] = cand[c0 + order[t]];
        *kept += nacc;
    }
    for (size_t c = c0; cz && c < k; c++) { /* not offered (the budget was reached) */
        if (cz[c]) r->z_bytes -= czlen[c] * sizeof **cz;
        free(cz[c]);
        cz[c] = NULL;
    }
    free(K), free(flag), free(order), free(rel), free(zlen);
    return res;
}

/* Appends a trace entry for the state after a step. */
static tw_result trace_step(const tw_refine_opts *o, const run_cfg *cfg, run *r, tw_colsrc *cs,
                            unsigned level, size_t offered, size_t kept, double t_cols,
                            double t_rank, int *stop, tw_error *err)
{
    double t0 = tw_now_seconds(), rss[3];
    double *x = malloc((3 * r->rk.n + 1) * sizeof *x);
    if (!x) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    tw_result res = tw_rank_solve(&r->rk, 0, x, rss, err);
    free(x);
    if (res != TW_OK) return res;
    double cond = tw_rank_cond(&r->rk);
    r->t_solve += tw_now_seconds() - t0;
    if (r->steps == r->trace_cap) {
        size_t nc = r->trace_cap ? 2 * r->trace_cap : 16;
        tw_refine_step *t = realloc(r->trace, nc * sizeof *t);
        if (!t) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
        r->trace = t;
        r->trace_cap = nc;
    }
    double btb = r->rk.btb[0] + r->rk.btb[1] + r->rk.btb[2], rs = rss[0] + rss[1] + rss[2];
    tw_colsrc_stats cst;
    tw_colsrc_get_stats(cs, &cst);
    tw_refine_step *s = r->trace + r->steps;
    *s = (tw_refine_step){
        .step = (unsigned)r->steps, .level = level, .offered = offered, .kept = kept,
        .columns = r->rk.n, .cond = cond, .residual = btb > 0 ? sqrt(rs / btb) : 0,
        .misfit = cfg->sigma > 0 ? rs / (3.0 * (double)r->rk.m * cfg->sigma * cfg->sigma) : 0,
        .t_columns = t_cols, .t_rank = t_rank, .t_solve = tw_now_seconds() - t0,
        .bytes_decoded = cst.bytes_decoded};
    r->steps++;
    if (cfg->trace && o->on_step && o->on_step(o->user, s)) *stop = 1;
    return TW_OK;
}

/* Orders leaves by descending magnitude (then ascending key). */
typedef struct leaf {
    uint32_t key;   /* a kept coefficient of the node (its first in index order) */
    double mag;     /* RGB norm of the node's kept coefficients */
} leaf;

static int leaf_cmp(const void *pa, const void *pb)
{
    const leaf *a = pa, *b = pb;
    if (a->mag != b->mag) return a->mag > b->mag ? -1 : 1;
    return (a->key > b->key) - (a->key < b->key);
}

/* Picks the magnitude step's parents: the top half of the splittable leaves by RGB norm of
 * their kept coefficients, within the budget; writes their keys to par, returns count. */
static tw_result magnitude_parents(const tree *t, const tw_refine_opts *o, const run_cfg *cfg,
                                   run *r, const uint8_t *split, const uint8_t *offered,
                                   uint32_t *par, size_t *np, tw_error *err)
{
    *np = 0;
    size_t n = r->rk.n;
    double *x = malloc((3 * n + 1) * sizeof *x);
    leaf *lv = malloc((n + 1) * sizeof *lv);
    uint32_t *tmp = malloc(12 * sizeof *tmp);
    if (!x || !lv || !tmp) {
        free(x), free(lv), free(tmp);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    }
    tw_result res = tw_rank_solve(&r->rk, 0, x, NULL, err);
    size_t nl = 0;
    for (size_t a = 0; res == TW_OK && a < n; a++) {
        uint32_t key = node_key(t, r->index[a]);
        if (split[key] || push_children(t, r->index[a], o->max_level, offered, tmp, 0) == 0)
            continue;
        double m2 = x[3 * a] * x[3 * a] + x[3 * a + 1] * x[3 * a + 1] + x[3 * a + 2] * x[3 * a + 2];
        size_t e = 0;
        while (e < nl && lv[e].key != key) e++;
        if (e == nl) lv[nl++] = (leaf){key, 0};
        lv[e].mag += m2;
    }
    qsort(lv, nl, sizeof *lv, leaf_cmp);
    size_t take = (nl + 1) / 2, room = cfg->budget > n ? cfg->budget - n : 0, added = 0;
    for (size_t e = 0; e < nl && *np < take; e++) {
        size_t c = push_children(t, lv[e].key, o->max_level, offered, tmp, 0);
        if (added + c > room) break;
        added += c;
        par[(*np)++] = lv[e].key;
    }
    free(x), free(lv), free(tmp);
    return res;
}

/* Returns ‖M L − b‖² of the kept system now (from R, no pass over the columns). */
static tw_result run_rss_quick(const run *r, double *rss, tw_error *err)
{
    double *x = malloc((3 * r->rk.n + 1) * sizeof *x), c[3];
    if (!x) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    tw_result res = tw_rank_solve(&r->rk, 0, x, c, err);
    free(x);
    *rss = c[0] + c[1] + c[2];
    return res;
}

/* Refines the tree at cfg's τ (or by magnitude, or progressively) into *r. */
static tw_result run_tree(tw_colsrc *cs, const tw_refine_opts *o, const run_cfg *cfg, run *r,
                          tw_error *err)
{
    memset(r, 0, sizeof *r);
    const tw_system_desc *d = tw_colsrc_desc(cs);
    tree t = {.faces = tw_domain_faces(&d->dom), .L = d->dom.level,
              .N = tw_domain_side(&d->dom)};
    t.n2 = t.N * t.N;
    size_t total = (size_t)t.faces * t.n2, m = d->obs->count;
    double *rgb = malloc((3 * m + 1) * sizeof *rgb);
    uint8_t *offered = calloc(total, 1), *split = calloc(total, 1);
    uint32_t *cand = malloc((total + 1) * sizeof *cand), *par = malloc((total + 1) * sizeof *par);
    /* progressive: the stored projections of re-offered candidates (NULL: fresh ones) */
    double **cz = cfg->progressive ? calloc(total + 1, sizeof *cz) : NULL;
    size_t *czlen = cfg->progressive ? calloc(total + 1, sizeof *czlen) : NULL;
    int from_pending = 0;
    tw_result res = TW_OK;
    if (!rgb || !offered || !split || !cand || !par || (cfg->progressive && (!cz || !czlen))) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
        goto done;
    }
    for (size_t x = 0; x < 3 * m; x++) rgb[x] = cfg->train && !cfg->train[x / 3] ? 0 : d->obs->rgb[x];
    res = tw_rank_init(&r->rk, m, rgb, o->mem_cap, err);
    if (res != TW_OK) goto done;
    r->tau = cfg->progressive ? tau_grid[0] : cfg->tau;
    size_t k = 0, np = 0;
    if (o->warm)
        for (size_t a = 0; a < o->warm->n; a++)
            if (o->warm->index[a] < total && !offered[o->warm->index[a]])
                cand[k++] = o->warm->index[a], offered[o->warm->index[a]] = 1;
    for (unsigned f = 0; f < t.faces; f++)
        if (!offered[(size_t)f * t.n2]) cand[k++] = (uint32_t)((size_t)f * t.n2);
    unsigned level = 0;
    int stop = 0, reoffer = 0;
    while (k > 0 && !stop) {
        for (size_t c = 0; c < k; c++) offered[cand[c]] = 1;
        double c0 = r->t_columns, r0 = r->t_rank;
        size_t before = r->rk.n, kept = 0;
        for (size_t c = 0; cfg->data && c < k; c++) par[c] = node_key(&t, cand[c]);
        res = offer_all(cs, o, cfg, r, cand, par, k, from_pending ? cz : NULL,
                        from_pending ? czlen : NULL, &kept, err);
        from_pending = 0;
        if (res != TW_OK) goto done;
        res = trace_step(o, cfg, r, cs, level, k, kept, r->t_columns - c0, r->t_rank - r0, &stop,
                         err);
        if (res != TW_OK) goto done;
        /* the next candidates */
        k = 0;
        if (cfg->magnitude) {
            if (r->rk.n >= cfg->budget) break;
            res = magnitude_parents(&t, o, cfg, r, split, offered, par, &np, err);
            if (res != TW_OK) goto done;
            for (size_t p = 0; p < np; p++) {
                split[par[p]] = 1;
                k = push_children(&t, par[p], o->max_level, offered, cand, k);
            }
        } else {
            if (o->max_coeffs && r->rk.n >= o->max_coeffs) break;
            if (reoffer && kept == 0) break; /* the turned-away stay away at the final σ */
            for (size_t a = before; a < r->rk.n; a++) {
                uint32_t key = node_key(&t, r->index[a]);
                if (split[key]) continue;
                split[key] = 1;
                k = push_children(&t, r->index[a], o->max_level, offered, cand, k);
            }
            /* data method: when the tree has no new candidates, offer the turned-away again
             * (σ may have fallen since); stop when such a pass keeps nothing */
            reoffer = 0;
            if (cfg->data && k == 0 && r->npending) {
                memcpy(cand, r->pending, r->npending * sizeof *cand);
                k = r->npending;
                r->npending = 0;
                reoffer = 1;
            }
            /* progressive τ: the tree is exhausted at this τ; stop when the fit meets the
             * bound, else lower τ and offer every rejected candidate again */
            if (cfg->progressive && k == 0) {
                double rss = 0;
                res = run_rss_quick(r, &rss, err);
                if (res != TW_OK) goto done;
                size_t g = r->nstage++;
                r->stage_n[g] = r->rk.n;
                r->stage_rss[g] = rss;
                if (r->nstage >= TAU_GRID_N || (cfg->budget && r->rk.n >= cfg->budget)) break;
                if (cfg->bound > 0 && rss <= cfg->bound) break;
                /* the stage did not pay for its columns (BIC against the fit's own σ̂):
                 * lowering τ further fits noise, whatever σ was given */
                if (g > 0 && r->rk.n > r->stage_n[g - 1] && m > r->rk.n) {
                    double s2 = rss / (3.0 * (double)(m - r->rk.n));
                    double gain = r->stage_rss[g - 1] - rss;
                    if (gain < 3.0 * (double)(r->rk.n - r->stage_n[g - 1]) *
                                   data_penalty(m) * s2) {
                        r->stage_stop = 1;
                        break;
                    }
                }
                /* a residual only shrinks as columns are kept: a candidate whose relative
                 * residual was at most the new τ cannot pass it now */
                r->tau = tau_grid[r->nstage];
                k = 0;
                size_t stay = 0;
                for (size_t c = 0; c < r->npending; c++)
                    if (r->pending_rel[c] > r->tau) {
                        cz[k] = r->pending_z[c];
                        czlen[k] = r->pending_zlen[c];
                        cand[k++] = r->pending[c];
                    } else { /* waits for a smaller τ */
                        r->pending_rel[stay] = r->pending_rel[c];
                        r->pending_z[stay] = r->pending_z[c];
                        r->pending_zlen[stay] = r->pending_zlen[c];
                        r->pending[stay++] = r->pending[c];
                    }
                r->npending = stay;
                from_pending = 1;
            }
        }
        for (size_t c = 0; c < k; c++) {
            size_t ty, tx, b = cand[c] % t.n2;
            unsigned l = b ? node_of(&t, b, &ty, &tx) : 0;
            if (c == 0 || l > level) level = l;
        }
    }
done:
    for (size_t c = 0; from_pending && c < k; c++) free(cz[c]); /* not offered */
    free(rgb), free(offered), free(split), free(cand), free(par), free(cz), free(czlen);
    if (res != TW_OK) run_free(r);
    return res;
}

/* Returns the squared error Σ over the rows with held[x] of the kept system of r applied to
 * the full columns (rebuilt for all rows). */
static tw_result heldout_error(tw_colsrc *cs, run *r, const uint8_t *train, double *sq,
                               tw_error *err)
{
    const tw_system_desc *d = tw_colsrc_desc(cs);
    size_t m = d->obs->count, n = r->rk.n;
    double *x = malloc((3 * n + 1) * sizeof *x), *pred = calloc(3 * m, sizeof *pred),
           *col = malloc(m * sizeof *col);
    tw_result res = x && pred && col ? tw_rank_solve(&r->rk, 1, x, NULL, err)
                                     : tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    for (size_t a = 0; res == TW_OK && a < n; a++) {
        res = tw_colsrc_columns(cs, r->index + a, 1, col, err);
        for (size_t xx = 0; res == TW_OK && xx < m; xx++)
            for (int c = 0; c < 3; c++) pred[3 * xx + c] += col[xx] * x[3 * a + c];
    }
    double s = 0;
    for (size_t xx = 0; res == TW_OK && xx < m; xx++)
        if (!train[xx])
            for (int c = 0; c < 3; c++) {
                double e = pred[3 * xx + c] - d->obs->rgb[3 * xx + c];
                s += e * e;
            }
    *sq = s;
    free(x), free(pred), free(col);
    return res;
}

/* ---- τ selection -------------------------------------------------------------------- */

/* Returns the discrepancy bound 3mσ²(1 + 2√(2/(3m))): the misfit within two standard
 * deviations of the noise's χ². */
static double discrepancy_bound(size_t m, double sigma)
{
    return 3.0 * (double)m * sigma * sigma * (1 + 2 * sqrt(2.0 / (3.0 * (double)m)));
}

/* Pixel rows with σ estimated from the pass's most refined fit (n columns, misfit rss):
 * the rows are W·(vertex samples), so a fit's residual is a part P no light can change
 * (orthogonal to range(W), tw_obs_mix_orth_rss) plus a part inside range(W), of dimension
 * D ≤ the samples.  Sets *bound = P + (rss − P)·D/(D − n)·(1 + 2√(2/(3D))): the discrepancy
 * rule on the part a light can move, with D, not the m ≫ D pixel rows, as its measurements
 * (counting m put the window 3 % above rss on 21.5k pixel rows over 4.3k samples, against
 * 13 % for vertex rows; docs/RESULTS.md, "Refining from photographs").  Leaves *bound as it
 * is for vertex rows or when P or D does not allow the rule (D ≤ n, D ≥ m, P > rss). */
static tw_result pixel_bound(const tw_system_desc *d, size_t n, double rss, double *bound,
                             tw_error *err)
{
    if (!d->mix) return TW_OK;
    double perp = -1;
    size_t dim = 0;
    tw_result r = tw_obs_mix_orth_rss(d->mix, d->obs, &perp, &dim, err);
    if (r != TW_OK) return r;
    if (dim <= n || dim >= d->obs->count || perp > rss || perp < 0) return TW_OK;
    *bound = perp + (rss - perp) * (double)dim / (double)(dim - n) *
                        (1 + 2 * sqrt(2.0 / (3.0 * (double)dim)));
    return TW_OK;
}

/* Writes cum[p] = ‖M L_p − b‖² of the fit on the first p kept columns, p = 0..n: the kept
 * system is nested (R's leading p × p block is the factor of the first p columns), so with
 * y = R⁻ᵀqᵀb, cum[p] = ‖b‖² − Σ_{t<p} ‖y_t‖² (RGB summed), clamped at 0. */
static tw_result prefix_rss(const run *r, double *cum, tw_error *err)
{
    size_t n = r->rk.n;
    double *y = malloc((3 * n + 1) * sizeof *y);
    if (!y) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    for (int ch = 0; ch < 3; ch++) memcpy(y + ch * n, r->rk.atb + ch * r->rk.cap, n * sizeof *y);
    if (n)
        cblas_dtrsm(CblasColMajor, CblasLeft, CblasUpper, CblasTrans, CblasNonUnit, (int)n, 3,
                    1.0, r->rk.r, (int)r->rk.cap, y, (int)n);
    double acc = r->rk.btb[0] + r->rk.btb[1] + r->rk.btb[2];
    cum[0] = acc;
    for (size_t t = 0; t < n; t++) {
        acc -= y[t] * y[t] + y[n + t] * y[n + t] + y[2 * n + t] * y[2 * n + t];
        cum[t + 1] = acc > 0 ? acc : 0;
    }
    free(y);
    return TW_OK;
}

/* Keeps the first p kept columns of r (a nested prefix: q, R, qᵀb and the scale stay
 * consistent) and the trace steps that end within them. */
static void run_truncate(run *r, size_t p)
{
    if (p >= r->rk.n) return;
    r->rk.n = p;
    size_t s = 0;
    while (s < r->steps && r->trace[s].columns <= p) s++;
    r->steps = s ? s : (r->steps ? 1 : 0);
}

/* Runs the rank method with τ chosen by opts->tol_rule into *r; writes τ, σ and why. */
static tw_result choose_and_run(tw_colsrc *cs, const tw_refine_opts *o, run *r, double *tau,
                                double *sigma, char *why, size_t whylen, tw_error *err)
{
    const tw_system_desc *d = tw_colsrc_desc(cs);
    size_t m = d->obs->count;
    *sigma = o->noise_sigma >= 0 ? o->noise_sigma : -1;
    run_cfg cfg = {.tau = o->rank_tol, .budget = o->max_coeffs, .sigma = *sigma, .trace = 1};
    if (o->tol_rule == TW_TOL_FIXED) {
        *tau = o->rank_tol;
        snprintf(why, whylen, "fixed: rank_tol = %g as given", o->rank_tol);
        return run_tree(cs, o, &cfg, r, err);
    }
    if (o->tol_rule == TW_TOL_DISCREPANCY) {
        /* one progressive pass (file header), then the smallest nested prefix that fits */
        size_t lim = (size_t)tw_domain_faces(&d->dom) << (2 * (o->max_level + 1));
        if (lim > m / 2) lim = m / 2;
        if (o->max_coeffs && o->max_coeffs < lim) lim = o->max_coeffs;
        cfg.progressive = 1;
        cfg.budget = lim ? lim : 1;
        cfg.trace = 0;
        double given = o->noise_sigma;
        cfg.bound = given >= 0 ? discrepancy_bound(m, given) : 0;
        tw_result res = run_tree(cs, o, &cfg, r, err);
        if (res != TW_OK) return res;
        size_t n = r->rk.n;
        double *cum = malloc((n + 1) * sizeof *cum);
        if (!cum) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
        res = prefix_rss(r, cum, err);
        if (res != TW_OK) {
            free(cum);
            return res;
        }
        int est = given < 0, fallback = 0;
        double bound = cfg.bound;
        if (est || cum[n] > bound) {
            /* σ from the most refined fit of the pass: σ̂² = ‖ML − b‖²/(3(m − n)) */
            fallback = !est;
            *sigma = m > n ? sqrt(cum[n] / (3.0 * (double)(m - n))) : 0;
            bound = discrepancy_bound(m, *sigma);
            res = pixel_bound(d, n, cum[n], &bound, err);
            if (res != TW_OK) {
                free(cum);
                return res;
            }
        }
        size_t keep = n;
        while (keep > 0 && cum[keep - 1] <= bound) keep--;
        size_t g = 0;
        while (g + 1 < r->nstage && r->stage_n[g] < keep) g++;
        *tau = tau_grid[g];
        run_truncate(r, keep);
        double misfit = *sigma > 0 ? cum[keep] / (3.0 * (double)m * *sigma * *sigma) : 0;
        double given_misfit = given > 0 ? cum[n] / (3.0 * (double)m * given * given) : 0;
        free(cum);
        if (fallback) {
            r->sigma_fallback = 1;
            snprintf(why, whylen,
                     "discrepancy: WARNING no tau fits to the given sigma %.3g (best misfit "
                     "%.3g: model error above the noise); used the estimated sigma %.3g: "
                     "smallest nested prefix, %zu coefficients, tau %g, misfit %.3g",
                     given, given_misfit, *sigma, keep, *tau, misfit);
        } else {
            snprintf(why, whylen,
                     "discrepancy: one pass, tau lowered down the grid (%zu stages); the "
                     "smallest nested prefix whose misfit is within 2 std of 1: %zu "
                     "coefficients, tau %g, misfit %.3g (sigma %s %.4g)",
                     r->nstage, keep, *tau, misfit, est ? "estimated" : "given", *sigma);
        }
        /* the chosen run's steps, reported now that it is chosen */
        for (size_t st = 0; o->on_step && st < r->steps; st++)
            if (o->on_step(o->user, r->trace + st)) break;
        return TW_OK;
    }
    if (o->tol_rule == TW_TOL_KFOLD) {
        unsigned kf = o->kfold ? o->kfold : 5;
        if (kf < 2 || kf > m)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                "refine: kfold = %u needs 2 <= k <= observations (%zu)", kf, m);
        uint8_t *train = malloc(m);
        if (!train) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
        double best = INFINITY;
        size_t bestg = 0;
        for (size_t g = 0; g < TAU_GRID_N; g++) {
            double sum = 0;
            for (unsigned f = 0; f < kf; f++) {
                for (size_t x = 0; x < m; x++) train[x] = x % kf != f;
                run_cfg fc = {.tau = tau_grid[g], .budget = o->max_coeffs, .train = train,
                              .sigma = -1};
                run fr;
                tw_result res = run_tree(cs, o, &fc, &fr, err);
                double sq = 0;
                if (res == TW_OK) res = heldout_error(cs, &fr, train, &sq, err);
                run_free(&fr);
                if (res != TW_OK) {
                    free(train);
                    return res;
                }
                sum += sq;
            }
            if (sum < best) best = sum, bestg = g;
        }
        free(train);
        *tau = tau_grid[bestg];
        snprintf(why, whylen, "kfold: the tau of the grid with the least %u-fold held-out "
                 "squared error (%.4g)", kf, best);
        cfg.tau = *tau;
        return run_tree(cs, o, &cfg, r, err);
    }
    return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "refine: unknown tol_rule %d", (int)o->tol_rule);
}

/* ---- results ------------------------------------------------------------------------- */

/* The non-negative solve of a finished run (file header, "Non-negative lights"): the
 * kept coefficients plus every coefficient of the complete coarse levels (φ0 and the nodes
 * of levels < NONNEG_COARSE, within max_level) that the run did not keep (none when
 * max_coeffs caps the count); res->index and
 * res->coef grow to the union (res->n), res->coef holding the unconstrained solution on the
 * kept ones on entry.  rss gets ‖M x − b_c‖² of the result. */
static tw_result nonneg_finish(tw_colsrc *cs, const tw_refine_opts *o, const run *r,
                               tw_refine_result *res, double rss[3], tw_error *err)
{
    const tw_system_desc *d = tw_colsrc_desc(cs);
    size_t nk = r->rk.n, m = r->rk.m, N = tw_domain_side(&d->dom), n2 = N * N;
    unsigned faces = tw_domain_faces(&d->dom);
    unsigned top = o->max_level + 1 < NONNEG_COARSE ? o->max_level + 1 : NONNEG_COARSE;
    /* with a cap on the coefficients the solve stays within the kept ones */
    size_t side = o->max_coeffs ? 0 : (size_t)1 << top, cap = (size_t)faces * side * side;
    uint8_t *have = calloc((size_t)faces * n2, 1);
    uint32_t *idx = realloc(res->index, (nk + cap + 1) * sizeof *idx);
    double *coef = realloc(res->coef, (3 * (nk + cap) + 1) * sizeof *coef);
    if (idx) res->index = idx;
    if (coef) res->coef = coef;
    if (!have || !idx || !coef) {
        free(have);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    }
    for (size_t a = 0; a < nk; a++) have[idx[a]] = 1;
    size_t ne = 0;
    for (unsigned f = 0; f < faces; f++)
        for (size_t row = 0; row < side; row++)
            for (size_t col = 0; col < side; col++) {
                uint32_t j = (uint32_t)(f * n2 + row * N + col);
                if (!have[j]) idx[nk + ne++] = j;
            }
    free(have);
    size_t n = nk + ne;
    for (size_t e = 3 * nk; e < 3 * n; e++) coef[e] = 0;
    /* H = MᵀM and g = Mᵀb of the union: the kept block from R (H_kk = D⁻¹RᵀRD⁻¹), the rest
     * from the extra columns E (H_ke = D⁻¹qᵀE, H_ee = EᵀE, g_e = Eᵀb) */
    double *H = calloc(n * n, sizeof *H), *g = malloc(3 * n * sizeof *g),
           *E = malloc((m * ne + 1) * sizeof *E);
    tw_result rr = TW_OK;
    if (!H || !g || !E) {
        rr = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory for the "
                          "non-negative solve (%zu coefficients)", n);
        goto done;
    }
    for (size_t a = 0; a < nk; a++)
        for (size_t b = a; b < nk; b++) {
            double v = 0;
            for (size_t c = 0; c <= a; c++) v += r->rk.r[a * r->rk.cap + c] * r->rk.r[b * r->rk.cap + c];
            v /= r->rk.scale[a] * r->rk.scale[b];
            H[a * n + b] = H[b * n + a] = v;
        }
    for (size_t a = 0; a < nk; a++)
        for (int c = 0; c < 3; c++) g[3 * a + c] = r->rk.atb[c * r->rk.cap + a] / r->rk.scale[a];
    if (ne) {
        rr = tw_colsrc_columns(cs, idx + nk, ne, E, err);
        if (rr != TW_OK) goto done;
        if (nk)
            cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, (int)nk, (int)ne, (int)m, 1.0,
                        r->rk.q, (int)m, E, (int)m, 0.0, H + nk * n, (int)n);
        cblas_dsyrk(CblasColMajor, CblasUpper, CblasTrans, (int)ne, (int)m, 1.0, E, (int)m, 0.0,
                    H + nk * n + nk, (int)n);
        for (size_t b = 0; b < ne; b++) {
            for (size_t a = 0; a < nk; a++) {
                double v = H[(nk + b) * n + a] / r->rk.scale[a];
                H[(nk + b) * n + a] = v;
                H[a * n + nk + b] = v;
            }
            for (size_t a = 0; a < b; a++) H[(nk + a) * n + nk + b] = H[(nk + b) * n + nk + a];
            for (int c = 0; c < 3; c++)
                g[3 * (nk + b) + c] = cblas_ddot((int)m, E + b * m, 1, r->rk.b + c * m, 1);
        }
    }
    /* the extra coefficients may be dependent on the kept ones in M; a ridge of 1e-9 of the
     * mean diagonal picks the smallest of the equally good lights */
    double tr = 0;
    for (size_t a = 0; a < n; a++) tr += H[a * n + a];
    for (size_t a = 0; a < n; a++) H[a * n + a] += 1e-9 * tr / (double)n;
    if (o->unobserved_prior != TW_PRIOR_NONE) { /* directions no view sees (coverage.c) */
        double sig = res->sigma >= 0 ? res->sigma
                     : m > nk ? sqrt((rss[0] + rss[1] + rss[2]) / (3.0 * (double)(m - nk))) : -1;
        tw_coverage_prior_info pi;
        rr = tw_coverage_prior(cs, sig, o->unobserved_prior,
                               tw_coverage_level(&d->dom, o->max_level), idx, n, coef, H, g,
                               &pi, err);
        if (rr != TW_OK) goto done;
        res->prior_applied = pi.applied, res->prior_lambda = pi.lambda;
    }
    rr = tw_refine_nonneg(&res->dom, tw_colsrc_light_family(cs), idx, n, H, g, coef, NULL, err);
    if (rr != TW_OK) goto done;
    /* ‖Mx − b‖² = xᵀHx − 2gᵀx + ‖b‖² */
    for (int c = 0; c < 3; c++) {
        double q = 0, l = 0;
        for (size_t a = 0; a < n; a++) {
            double hx = 0;
            for (size_t b = 0; b < n; b++) hx += H[a * n + b] * coef[3 * b + c];
            q += coef[3 * a + c] * hx;
            l += g[3 * a + c] * coef[3 * a + c];
        }
        rss[c] = fmax(q - 2 * l + r->rk.btb[c], 0.0);
    }
    res->n = n;
done:
    free(H), free(g), free(E);
    return rr;
}

/* Moves a finished run into res: indices, the corrected solve, nonneg if asked. */
static tw_result run_finish(tw_colsrc *cs, const tw_refine_opts *o, run *r, tw_refine_result *res,
                            tw_error *err)
{
    size_t n = r->rk.n;
    res->n = n;
    res->index = malloc((n + 1) * sizeof *res->index);
    res->coef = malloc((3 * n + 1) * sizeof *res->coef);
    if (!res->index || !res->coef)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "refine: out of memory");
    memcpy(res->index, r->index, n * sizeof *res->index);
    double t0 = tw_now_seconds(), rss[3];
    tw_result rr = tw_rank_solve(&r->rk, 1, res->coef, rss, err);
    if (rr != TW_OK) return rr;
    if (o->nonneg) {
        rr = nonneg_finish(cs, o, r, res, rss, err);
        if (rr != TW_OK) return rr;
    }
    r->t_solve += tw_now_seconds() - t0;
    double btb = r->rk.btb[0] + r->rk.btb[1] + r->rk.btb[2], rs = rss[0] + rss[1] + rss[2];
    res->residual = btb > 0 ? sqrt(rs / btb) : 0;
    res->rank = n;
    res->cond = tw_rank_cond(&r->rk);
    res->steps = r->steps;
    res->trace = r->trace;
    r->trace = NULL;
    res->t_columns = r->t_columns;
    res->t_rank = r->t_rank;
    res->t_solve = r->t_solve;
    res->mem_bytes = r->rk.mem_peak;
    return TW_OK;
}

/* Checks the options against the domain. */
static tw_result check_opts(const tw_colsrc *cs, const tw_refine_opts *o, tw_error *err)
{
    const tw_system_desc *d = tw_colsrc_desc(cs);
    if (o->max_level >= d->dom.level)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "refine: max_level %u must be below the domain's level L = %u",
                            o->max_level, d->dom.level);
    if (o->method == TW_REFINE_RANK && o->tol_rule == TW_TOL_FIXED &&
        !(o->rank_tol > 0 && o->rank_tol < 1))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "refine: rank_tol %g must lie in (0, 1)", o->rank_tol);
    if (d->obs->count == 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "refine: no observations");
    return tw_observations_finite(err, "refine", d->obs->rgb, d->obs->count);
}

/* The tree methods beside the dense (solve.c) and gradient (gradient.c) ones: each runs
 * the tree walk of its rule into *rn and fills res (run_finish), or returns the error. */

/* TW_REFINE_RANK: the rank test alone, τ by opts->tol_rule (choose_and_run). */
static tw_result method_rank(tw_colsrc *cs, const tw_refine_opts *opts, run *rn,
                             tw_refine_result *res, tw_error *err)
{
    tw_result r = choose_and_run(cs, opts, rn, &res->tol, &res->sigma, res->tol_reason,
                                 sizeof res->tol_reason, err);
    res->sigma_fallback = rn->sigma_fallback;
    if (r == TW_OK) r = run_finish(cs, opts, rn, res, err);
    return r;
}

/* TW_REFINE_DATA: a node kept when it lowers the misfit more than noise would (the gate). */
static tw_result method_data(tw_colsrc *cs, const tw_refine_opts *opts, run *rn,
                             tw_refine_result *res, tw_error *err)
{
    int fixed = opts->tol_rule == TW_TOL_FIXED;
    run_cfg cfg = {.tau = fixed ? opts->rank_tol : DATA_TAU, .budget = opts->max_coeffs,
                   .sigma = opts->noise_sigma >= 0 ? opts->noise_sigma : -1, .trace = 1,
                   .data = 1};
    tw_result r = run_tree(cs, opts, &cfg, rn, err);
    if (r == TW_OK) {
        res->tol = cfg.tau;
        res->sigma = rn->sigma_eff;
        /* a given σ the fit cannot reach: model error above the noise */
        res->sigma_fallback = cfg.sigma > 0 && rn->sigma_eff > DATA_SIGMA_WARN * cfg.sigma;
        snprintf(res->tol_reason, sizeof res->tol_reason,
                 "data: a node's wavelets kept when they lower |ML-b|^2 by more than "
                 "3 ln(3m) sigma^2 each (BIC; sigma %.4g = max(%s, the fit's residual)) "
                 "and pass the rank test at tau %g (%s); %zu turned away", rn->sigma_eff,
                 cfg.sigma >= 0 ? "given" : "none given", cfg.tau,
                 fixed ? "given" : "the data method's default", rn->npending);
        r = run_finish(cs, opts, rn, res, err);
    }
    return r;
}

/* TW_REFINE_MAGNITUDE: children of the largest kept coefficients within a budget (given, or
 * what the rank method keeps). */
static tw_result method_magnitude(tw_colsrc *cs, const tw_refine_opts *opts, run *rn,
                                  tw_refine_result *res, tw_error *err)
{
    tw_result r = TW_OK;
    size_t budget = opts->max_coeffs;
    double tau = opts->rank_tol, sigma = -1;
    char why[256] = "";
    if (!budget) {
        run probe;
        tw_refine_opts q = *opts;
        q.on_step = NULL;
        r = choose_and_run(cs, &q, &probe, &tau, &sigma, why, sizeof why, err);
        budget = probe.rk.n;
        run_free(&probe);
    }
    if (r != TW_OK) return r;
    run_cfg cfg = {.magnitude = 1, .budget = budget, .sigma = res->sigma, .trace = 1};
    r = run_tree(cs, opts, &cfg, rn, err);
    if (r == TW_OK) r = run_finish(cs, opts, rn, res, err);
    res->tol = TW_RANK_TOL_MIN;
    snprintf(res->tol_reason, sizeof res->tol_reason,
             "magnitude: budget %zu coefficients (%s); children kept unless numerically "
             "dependent (tau %g)", budget,
             opts->max_coeffs ? "max_coeffs" : "what the rank method keeps", TW_RANK_TOL_MIN);
    (void)why;
    return r;
}

tw_result tw_refine_run(tw_colsrc *cs, const tw_refine_opts *opts, tw_refine_result *res,
                        tw_error *err)
{
    memset(res, 0, sizeof *res);
    double t0 = tw_now_seconds();
    const tw_system_desc *d = tw_colsrc_desc(cs);
    res->dom = d->dom;
    res->sigma = opts->noise_sigma >= 0 ? opts->noise_sigma : -1;
    tw_result r = check_opts(cs, opts, err);
    if (r != TW_OK) return r;
    run rn;
    memset(&rn, 0, sizeof rn);
    switch (opts->method) {
    case TW_REFINE_RANK:
        r = method_rank(cs, opts, &rn, res, err);
        break;
    case TW_REFINE_DATA:
        r = method_data(cs, opts, &rn, res, err);
        break;
    case TW_REFINE_MAGNITUDE:
        r = method_magnitude(cs, opts, &rn, res, err);
        break;
    case TW_REFINE_FULL:
    case TW_REFINE_TIKHONOV:
        r = tw_refine_dense(cs, opts, res, err);
        break;
    case TW_REFINE_GRADIENT:
        r = tw_refine_gradient(d, cs, opts, NULL, res, err);
        break;
    default:
        r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "refine: unknown method %d",
                         (int)opts->method);
    }
    run_free(&rn);
    if (r == TW_OK) r = tw_refine_sort(res, err);
    if (r == TW_OK) {
        r = tw_refine_negative(&res->dom, tw_colsrc_light_family(cs), res->index, res->coef,
                               res->n, &res->negative_texels, &res->negative_energy,
                               res->texel_range, &res->nonfinite_texels, err);
    }
    if (r != TW_OK) {
        tw_refine_result_free(res);
        return r;
    }
    res->seconds = tw_now_seconds() - t0;
    return TW_OK;
}
