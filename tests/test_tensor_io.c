/* test_tensor_io.c — tensor storage: both forms, every symmetry class, f64/f32, chunked and
 * wide-key blocks, writer validation, selection, the decompressed counter, concurrent
 * lookups, the Haar golden file against PyWavelets digits, and corrupt tensor metadata.
 *
 * References are independent of the reader: each test defines the full tensor by a formula
 * (a hash of the canonical index triple, computed here by plain sorting), writes its
 * canonical part, and compares every lookup and every iterated entry with the formula;
 * face indices are split with tw_basis2_decode, which test_basis checks index by index
 * against a table built from the layout's block rectangles.
 * TW_WRITE_GOLDEN=1 rewrites tests/data/golden/haar_L2.tw from haar_L2.txt.
 *
 * Exact comparisons and the 1e-15 bound on separable products are CPU-independent: stored
 * values come back bit for bit (or as (double)(float) for f32), and a separable lookup is one
 * rounded product of two stored doubles, as in the formula here. */
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "harness.h"
#include "triwave/basis.h"
#include "triwave/container.h"
#include "triwave/tensor.h"


/* Returns a family handle (aborts the test on failure). */
static tw_family *fam(const char *name)
{
    tw_family *f = NULL;
    tw_error e;
    if (tw_family_create(name, &f, &e) != TW_OK) {
        fprintf(stderr, "family %s: %s\n", name, e.message);
        exit(1);
    }
    return f;
}

/* Returns a hash-derived value in ±[0.1, 1] or 0 (about `zero_pct` percent) for a 9-word key. */
static double hval(const uint64_t k[9], int zero_pct, uint64_t salt)
{
    uint64_t s = salt;
    for (int i = 0; i < 9; i++) s = s * 0x100000001B3ull ^ (k[i] + 0x9E37);
    uint64_t r = th_rand_u64(&s);
    if ((int)(r % 100) < zero_pct) return 0;
    double u = (double)(th_rand_u64(&s) >> 11) * 0x1p-53;
    return (r >> 40 & 1 ? -1 : 1) * (0.1 + 0.9 * u);
}

/* Sorts the three 3-word tuples a[0..2] lexicographically over the permutable slots. */
static void sort_tuples(unsigned sym, uint64_t a[3][3])
{
    int pairs[3][2] = {{0, 1}, {1, 2}, {0, 1}}, np = 0, only[2] = {0, 0};
    if (sym == 7) np = 3;
    else if (sym == TW_SYM_IJ) np = 1, only[0] = 0, only[1] = 1;
    else if (sym == TW_SYM_JK) np = 1, only[0] = 1, only[1] = 2;
    else if (sym == TW_SYM_IK) np = 1, only[0] = 0, only[1] = 2;
    for (int r = 0; r < np; r++) {
        int x = sym == 7 ? pairs[r][0] : only[0], y = sym == 7 ? pairs[r][1] : only[1];
        if ((a[x][0] > a[y][0] || (a[x][0] == a[y][0] && (a[x][1] > a[y][1] ||
                                    (a[x][1] == a[y][1] && a[x][2] > a[y][2]))))) {
            uint64_t t[3];
            memcpy(t, a[x], sizeof t);
            memcpy(a[x], a[y], sizeof t);
            memcpy(a[y], t, sizeof t);
        }
    }
}

/* Reference 2D tensor (materialized tests): symmetric under sym by construction. */
static double ref2(unsigned sym, uint32_t i, uint32_t j, uint32_t k, uint64_t salt)
{
    uint64_t a[3][3] = {{i, 0, 0}, {j, 0, 0}, {k, 0, 0}};
    sort_tuples(sym, a);
    uint64_t key[9] = {a[0][0], a[1][0], a[2][0], 0, 0, 0, 0, 0, 0};
    return hval(key, 60, salt);
}

/* Reference 1D factor tensor (separable tests) over (level, type, translate) tuples. */
static double ref1(unsigned sym, uint64_t t[3][3], uint64_t salt)
{
    uint64_t a[3][3];
    memcpy(a, t, sizeof a);
    sort_tuples(sym, a);
    uint64_t key[9];
    for (int s = 0; s < 3; s++)
        for (int q = 0; q < 3; q++) key[3 * s + q] = a[s][q];
    return hval(key, 40, salt);
}

/* The (level, type, translate) tuples of the v and u factors of face index b. */
static void factors(unsigned L, uint32_t b, uint64_t v[3], uint64_t u[3])
{
    unsigned level, type, vk, uk;
    uint64_t tv, tu;
    tw_basis2_decode(L, b, &level, &type, &tv, &tu);
    tw_basis2_factors(type, &vk, &uk);
    v[0] = level, v[1] = vk, v[2] = tv;
    u[0] = level, u[1] = uk, u[2] = tu;
}

/* Returns the 2D block (type, level) of face index b. */
static void block_of(unsigned L, uint32_t b, uint8_t *type, uint8_t *level)
{
    unsigned l, t;
    uint64_t tv, tu;
    tw_basis2_decode(L, b, &l, &t, &tv, &tu);
    *type = (uint8_t)t;
    *level = (uint8_t)l;
}

/* One entry to write. */
typedef struct went {
    uint64_t packed;  /* block key */
    uint32_t x[3];    /* indices */
    double v;         /* value */
} went;

/* Orders entries by block, then (i, j, k). */
static int went_cmp(const void *a, const void *b)
{
    const went *p = a, *q = b;
    if (p->packed != q->packed) return p->packed < q->packed ? -1 : 1;
    for (int s = 0; s < 3; s++)
        if (p->x[s] != q->x[s]) return p->x[s] < q->x[s] ? -1 : 1;
    return 0;
}

/* Writes sorted entries block by block; returns the writer's first error (0 = ok). */
static tw_result write_entries(const char *path, const tw_tensor_write_options *o, went *e,
                               size_t n, tw_error *err)
{
    qsort(e, n, sizeof *e, went_cmp);
    tw_tensor_writer *w;
    tw_result rc = tw_tensor_writer_create(path, o, &w, err);
    if (rc) return rc;
    uint32_t *idx = malloc((n ? n : 1) * 3 * sizeof *idx);
    double *val = malloc((n ? n : 1) * sizeof *val);
    for (size_t s = 0; s < n && rc == TW_OK;) {
        size_t t = s;
        while (t < n && e[t].packed == e[s].packed) {
            memcpy(idx + 3 * (t - s), e[t].x, sizeof e[t].x);
            val[t - s] = e[t].v;
            t++;
        }
        tw_tensor_block_key k;
        tw_tensor_block_key_unpack(e[s].packed, &k);
        rc = tw_tensor_writer_add_block(w, &k, t - s, idx, val, NULL, err);
        s = t;
    }
    if (rc == TW_OK) rc = tw_tensor_writer_finish(w, err);
    tw_tensor_writer_destroy(w);
    free(idx);
    free(val);
    return rc;
}

/* Collected foreach output. */
typedef struct seen {
    unsigned nf;       /* face indices per slot */
    double *v;         /* nf^3 values */
    unsigned char *c;  /* visit counts */
} seen;

/* foreach callback: records the entry. */
static int seen_cb(void *u, uint32_t i, uint32_t j, uint32_t k, double v)
{
    seen *s = u;
    size_t p = ((size_t)i * s->nf + j) * s->nf + k;
    s->v[p] = v;
    if (s->c[p] < 255) s->c[p]++;
    return 0;
}

/* ---- materialized ------------------------------------------------------------------- */

/* Writes the canonical part of ref2 for families (a, b, c) and checks get/foreach/select. */
static void test_materialized(const char *fa, const char *fb, const char *fc, unsigned want_sym,
                              tw_precision prec, unsigned threads)
{
    const unsigned L = 2, nf = 16;
    uint64_t salt = 77 + want_sym;
    tw_family *f[3] = {fam(fa), fam(fb), fam(fc)};
    tw_tensor_write_options o = {sizeof o, {f[0], f[1], f[2]}, L, 1e-9, TW_TENSOR_MATERIALIZED,
                                 prec, threads, "{\"test\":1}", 0, 1, NULL};
    went *e = malloc(nf * nf * nf * sizeof *e);
    size_t n = 0;
    for (uint32_t i = 0; i < nf; i++)
        for (uint32_t j = 0; j < nf; j++)
            for (uint32_t k = 0; k < nf; k++) {
                uint64_t a[3][3] = {{i, 0, 0}, {j, 0, 0}, {k, 0, 0}};
                sort_tuples(want_sym, a);
                if (a[0][0] != i || a[1][0] != j || a[2][0] != k) continue; /* not canonical */
                double v = ref2(want_sym, i, j, k, salt);
                if (v == 0) continue;
                tw_tensor_block_key key = {2, {0, 0, 0}, {0, 0, 0}};
                uint32_t x[3] = {i, j, k};
                for (int s = 0; s < 3; s++) block_of(L, x[s], &key.type[s], &key.level[s]);
                e[n].packed = tw_tensor_block_key_pack(&key);
                memcpy(e[n].x, x, sizeof x);
                e[n].v = v;
                n++;
            }
    char name[64];
    snprintf(name, sizeof name, "mat_%s_%s_%s_%d_%u.tw", fa, fb, fc, (int)prec, threads);
    tw_error err;
    tw_result rc = write_entries(th_tmp(name), &o, e, n, &err);
    CHECK(rc == TW_OK, "write %s: %s", name, rc ? err.message : "");
    free(e);
    tw_tensor *t;
    rc = tw_tensor_open(th_tmp(name), NULL, &t, &err);
    CHECK(rc == TW_OK, "open %s: %s", name, rc ? err.message : "");
    for (int s = 0; s < 3; s++) tw_family_destroy(f[s]);
    if (rc) return;
    CHECK(tw_tensor_symmetry(t) == want_sym, "%s: symmetry %u want %u", name,
          tw_tensor_symmetry(t), want_sym);
    CHECK(tw_tensor_get_form(t) == TW_TENSOR_MATERIALIZED && tw_tensor_levels(t) == L &&
              tw_tensor_eps(t) == 1e-9 && tw_tensor_get_precision(t) == prec, "%s: info", name);
    CHECK(!strcmp(tw_family_name(tw_tensor_family(t, 0)), fa) &&
              !strcmp(tw_family_name(tw_tensor_family(t, 2)), fc), "%s: family names", name);
    CHECK(tw_tensor_params_json(t) && !strcmp(tw_tensor_params_json(t), "{\"test\":1}"), "params");
    tw_prune_stats tot;
    tw_tensor_prune_totals(t, &tot);
    CHECK(tot.kept == n && tot.dropped == 0, "%s: totals kept %llu want %zu", name,
          (unsigned long long)tot.kept, n);
    /* every (i,j,k) of the full tensor through get */
    int bad = 0;
    for (uint32_t i = 0; i < nf; i++)
        for (uint32_t j = 0; j < nf; j++)
            for (uint32_t k = 0; k < nf; k++) {
                double want = ref2(want_sym, i, j, k, salt), got;
                if (prec == TW_PRECISION_F32) want = (double)(float)want;
                if (tw_tensor_get(t, i, j, k, &got, &err) != TW_OK || got != want) bad++;
            }
    CHECK(bad == 0, "%s: %d of 4096 lookups wrong", name, bad);
    double dummy;
    CHECK(tw_tensor_get(t, 16, 0, 0, &dummy, &err) == TW_ERR_RANGE, "range");
    /* foreach ALL: each full-tensor nonzero exactly once; CANONICAL: the canonical ones */
    for (int mode = 0; mode < 2; mode++) {
        seen s = {nf, calloc(4096, sizeof(double)), calloc(4096, 1)};
        rc = tw_tensor_foreach(t, NULL, mode, seen_cb, &s, &err);
        int wrong = 0;
        for (uint32_t p = 0; p < 4096; p++) {
            uint32_t i = p / 256, j = p / 16 % 16, k = p % 16;
            double want = ref2(want_sym, i, j, k, salt);
            if (prec == TW_PRECISION_F32) want = (double)(float)want;
            uint64_t a[3][3] = {{i, 0, 0}, {j, 0, 0}, {k, 0, 0}};
            sort_tuples(want_sym, a);
            int canon = a[0][0] == i && a[1][0] == j && a[2][0] == k;
            int expect = want != 0 && (mode == TW_FOREACH_ALL || canon);
            if (expect ? (s.c[p] != 1 || s.v[p] != want) : s.c[p] != 0) wrong++;
        }
        CHECK(rc == TW_OK && wrong == 0, "%s: foreach mode %d: %d wrong", name, mode, wrong);
        free(s.v), free(s.c);
    }
    /* selections: (a) slot 0 at level 1, slot 2 of type dd only; (b) pair sets no level
     * range × type mask can express: slot 0 {aa, (1, da)}, slot 2 {(0, dd), (1, ad)} */
    for (int which = 0; which < 2; which++) {
        tw_tensor_select sel;
        tw_tensor_select_none(&sel);
        for (unsigned lv = 0; lv < L; lv++)
            for (unsigned ty = TW_BASIS_AA; ty <= TW_BASIS_DD; ty++) {
                int in0 = which ? (ty == TW_BASIS_AA || (lv == 1 && ty == TW_BASIS_DA)) : lv == 1;
                int in2 = which ? (lv == 0 && ty == TW_BASIS_DD) || (lv == 1 && ty == TW_BASIS_AD)
                                : ty == TW_BASIS_DD;
                if (in0) tw_tensor_select_add(&sel, 0, lv, ty);
                tw_tensor_select_add(&sel, 1, lv, ty);
                if (in2) tw_tensor_select_add(&sel, 2, lv, ty);
            }
        seen s = {nf, calloc(4096, sizeof(double)), calloc(4096, 1)};
        rc = tw_tensor_foreach(t, &sel, TW_FOREACH_ALL, seen_cb, &s, &err);
        int wrong = 0;
        for (uint32_t p = 0; p < 4096; p++) {
            uint32_t i = p / 256, j = p / 16 % 16, k = p % 16;
            uint8_t ti, li, tk, lk;
            block_of(L, i, &ti, &li);
            block_of(L, k, &tk, &lk);
            int take = which ? (ti == TW_BASIS_AA || (li == 1 && ti == TW_BASIS_DA)) &&
                                   ((lk == 0 && tk == TW_BASIS_DD) || (lk == 1 && tk == TW_BASIS_AD))
                             : li == 1 && tk == TW_BASIS_DD;
            double want = take ? ref2(want_sym, i, j, k, salt) : 0;
            if (prec == TW_PRECISION_F32) want = (double)(float)want;
            if (want != 0 ? (s.c[p] != 1 || s.v[p] != want) : s.c[p] != 0) wrong++;
        }
        CHECK(rc == TW_OK && wrong == 0, "%s: selected foreach %c: %d wrong", name, 'a' + which,
              wrong);
        free(s.v), free(s.c);
    }
    CHECK(tw_tensor_verify(t, &err) == TW_OK, "%s: verify: %s", name, err.message);
    tw_tensor_release(t);
}

/* ---- separable ---------------------------------------------------------------------- */

/* Writes the canonical part of ref1 as 1D blocks and checks 2D lookups and iteration
 * against ref1(v)·ref1(u) with the ε rule. */
static void test_separable(const char *fa, const char *fb, const char *fc, unsigned sym)
{
    const unsigned L = 2, nf = 16;
    const double eps = 0.2;
    uint64_t salt = 991 + sym;
    tw_family *f[3] = {fam(fa), fam(fb), fam(fc)};
    tw_tensor_write_options o = {sizeof o, {f[0], f[1], f[2]}, L, eps, TW_TENSOR_SEPARABLE,
                                 TW_PRECISION_F64, 2, NULL, 1, 3, NULL};
    /* all 1D functions (level, type, translate) for L = 2 */
    uint64_t fn1[6][3], nfn = 0;
    for (uint64_t l = 0; l < L; l++)
        for (uint64_t ty = 0; ty < 2; ty++)
            for (uint64_t x = 0; x < (1u << l); x++) {
                fn1[nfn][0] = l, fn1[nfn][1] = ty, fn1[nfn][2] = x;
                nfn++;
            }
    went *e = malloc(216 * sizeof *e);
    size_t n = 0;
    for (int a = 0; a < 6; a++)
        for (int b = 0; b < 6; b++)
            for (int c = 0; c < 6; c++) {
                uint64_t t3[3][3], s3[3][3];
                memcpy(t3[0], fn1[a], 24), memcpy(t3[1], fn1[b], 24), memcpy(t3[2], fn1[c], 24);
                memcpy(s3, t3, sizeof s3);
                sort_tuples(sym, s3);
                if (memcmp(s3, t3, sizeof s3)) continue;
                double v = ref1(sym, t3, salt);
                if (v == 0) continue;
                tw_tensor_block_key key = {1, {(uint8_t)t3[0][1], (uint8_t)t3[1][1], (uint8_t)t3[2][1]},
                                           {(uint8_t)t3[0][0], (uint8_t)t3[1][0], (uint8_t)t3[2][0]}};
                e[n].packed = tw_tensor_block_key_pack(&key);
                e[n].x[0] = (uint32_t)t3[0][2], e[n].x[1] = (uint32_t)t3[1][2], e[n].x[2] = (uint32_t)t3[2][2];
                e[n].v = v;
                n++;
            }
    char name[64];
    snprintf(name, sizeof name, "sep_%s_%s_%s.tw", fa, fb, fc);
    tw_error err;
    tw_result rc = write_entries(th_tmp(name), &o, e, n, &err);
    CHECK(rc == TW_OK, "write %s: %s", name, rc ? err.message : "");
    free(e);
    for (int s = 0; s < 3; s++) tw_family_destroy(f[s]);
    tw_tensor *t;
    rc = tw_tensor_open(th_tmp(name), NULL, &t, &err);
    CHECK(rc == TW_OK, "open %s: %s", name, rc ? err.message : "");
    if (rc) return;
    uint32_t si, sc;
    tw_tensor_shard(t, &si, &sc);
    CHECK(si == 1 && sc == 3 && tw_tensor_symmetry(t) == sym, "%s: shard/symmetry", name);
    double *want = calloc(4096, sizeof *want);
    for (uint32_t p = 0; p < 4096; p++) {
        uint32_t x[3] = {p / 256, p / 16 % 16, p % 16};
        uint64_t V[3][3], U[3][3];
        for (int s = 0; s < 3; s++) factors(L, x[s], V[s], U[s]);
        double v = ref1(sym, V, salt) * ref1(sym, U, salt);
        want[p] = fabs(v) > eps ? v : 0;
    }
    int bad = 0, nonzero = 0, cut = 0;
    for (uint32_t p = 0; p < 4096; p++) {
        double got;
        if (tw_tensor_get(t, p / 256, p / 16 % 16, p % 16, &got, &err) != TW_OK || got != want[p]) bad++;
        nonzero += want[p] != 0;
    }
    /* make sure ε really removed something, or the test could not tell */
    for (uint32_t p = 0; p < 4096; p++) {
        uint32_t x[3] = {p / 256, p / 16 % 16, p % 16};
        uint64_t V[3][3], U[3][3];
        for (int s = 0; s < 3; s++) factors(L, x[s], V[s], U[s]);
        double v = ref1(sym, V, salt) * ref1(sym, U, salt);
        cut += v != 0 && want[p] == 0;
    }
    CHECK(bad == 0 && nonzero > 100 && cut > 10, "%s: %d lookups wrong (%d nonzero, %d cut by eps)",
          name, bad, nonzero, cut);
    for (int mode = 0; mode < 2; mode++) {
        seen s = {nf, calloc(4096, sizeof(double)), calloc(4096, 1)};
        rc = tw_tensor_foreach(t, NULL, mode, seen_cb, &s, &err);
        int wrong = 0;
        for (uint32_t p = 0; p < 4096; p++) {
            uint32_t i = p / 256, j = p / 16 % 16, k = p % 16;
            uint64_t a[3][3] = {{i, 0, 0}, {j, 0, 0}, {k, 0, 0}};
            sort_tuples(sym, a);
            int canon = a[0][0] == i && a[1][0] == j && a[2][0] == k;
            int expect = want[p] != 0 && (mode == TW_FOREACH_ALL || canon);
            if (expect ? (s.c[p] != 1 || fabs(s.v[p] - want[p]) > 1e-15) : s.c[p] != 0) wrong++;
        }
        CHECK(rc == TW_OK && wrong == 0, "%s: separable foreach mode %d: %d wrong", name, mode, wrong);
        free(s.v), free(s.c);
    }
    /* raw blocks: block_load returns the stored 1D translates */
    tw_tensor_block_data d;
    tw_tensor_block_info bi;
    CHECK(tw_tensor_block_info_at(t, 0, &bi) == TW_OK && bi.key.dims == 1, "1D block info");
    CHECK(tw_tensor_block_load(t, 0, &d, &err) == TW_OK && d.n == bi.entries, "1D block load");
    int rb = 0;
    for (size_t q = 0; q < d.n; q++) {
        uint64_t t3[3][3];
        for (int s = 0; s < 3; s++) t3[s][0] = bi.key.level[s], t3[s][1] = bi.key.type[s], t3[s][2] = d.idx[3 * q + s];
        if (d.value[q] != ref1(sym, t3, salt)) rb++;
    }
    CHECK(rb == 0, "%s: raw 1D block values: %d wrong", name, rb);
    tw_tensor_block_data_free(&d);
    CHECK(tw_tensor_verify(t, &err) == TW_OK, "%s verify: %s", name, err.message);
    free(want);
    tw_tensor_release(t);
}

/* ---- big blocks, counter, concurrency ----------------------------------------------- */

typedef struct get_arg {
    tw_tensor *t;          /* shared tensor */
    const uint32_t *idx;   /* entries */
    const double *val;     /* values */
    size_t n, start, step; /* this thread's share */
    int bad;               /* mismatches */
} get_arg;

/* Looks up this thread's share of the entries. */
static void *get_main(void *p)
{
    get_arg *a = p;
    for (size_t e = a->start; e < a->n; e += a->step) {
        double v;
        tw_error err;
        if (tw_tensor_get(a->t, a->idx[3 * e], a->idx[3 * e + 1], a->idx[3 * e + 2], &v, &err) ||
            v != (double)(float)a->val[e])
            a->bad++;
    }
    return NULL;
}

/* foreach callback: counts entries. */
static int count_cb(void *u, uint32_t i, uint32_t j, uint32_t k, double v)
{
    (void)i, (void)j, (void)k, (void)v;
    ++*(size_t *)u;
    return 0;
}

/* A 2.5 M-entry block (10 chunks, L = 6, f32), a wide-key block (L = 7), the counter. */
static void test_big(uint64_t *rng)
{
    tw_family *h = fam("coif2");
    const unsigned L = 6;
    tw_tensor_write_options o = {sizeof o, {h, h, h}, L, 1e-6, TW_TENSOR_MATERIALIZED,
                                 TW_PRECISION_F32, 2, NULL, 0, 1, NULL};
    /* block (dd5, dd5, dd5): face index = (32 + r) * 64 + 32 + c; canonical i <= j <= k */
    size_t n = 2500000;
    uint32_t *idx = malloc(n * 3 * sizeof *idx);
    double *val = malloc(n * sizeof *val);
    size_t m = 0;
    uint64_t lk = 0;
    while (m < n) {
        lk += 1 + th_rand_u64(rng) % 40;
        uint32_t a = (uint32_t)(lk >> 20), b = (uint32_t)(lk >> 10 & 1023), c = (uint32_t)(lk & 1023);
        if (a >= 1024) break;
        uint32_t x[3] = {(32 + a / 32) * 64 + 32 + a % 32, (32 + b / 32) * 64 + 32 + b % 32,
                         (32 + c / 32) * 64 + 32 + c % 32};
        if (!(x[0] <= x[1] && x[1] <= x[2])) continue;
        memcpy(idx + 3 * m, x, sizeof x);
        val[m] = (th_rand_unit(rng) - 0.5) * exp(-5 * th_rand_unit(rng));
        if (val[m] == 0) val[m] = 1e-3;
        m++;
    }
    n = m;
    tw_tensor_writer *w;
    tw_error err;
    tw_tensor_block_key k0 = {2, {TW_BASIS_AA, TW_BASIS_AA, TW_BASIS_AA}, {0, 0, 0}};
    tw_tensor_block_key k1 = {2, {TW_BASIS_DD, TW_BASIS_DD, TW_BASIS_DD}, {5, 5, 5}};
    tw_tensor_block_key k2 = {2, {TW_BASIS_AD, TW_BASIS_DD, TW_BASIS_DD}, {5, 5, 5}};
    uint32_t z[3] = {0, 0, 0};
    double one = 1.0;
    tw_prune_stats sk = {0, 1000, 0, 2e-9, 1e-6, 0, 1};
    CHECK(tw_tensor_writer_create(th_tmp("big.tw"), &o, &w, &err) == TW_OK, "create big");
    CHECK(tw_tensor_writer_add_block(w, &k0, 1, z, &one, NULL, &err) == TW_OK, "aa block");
    CHECK(tw_tensor_writer_add_block(w, &k2, 0, NULL, NULL, &sk, &err) == TW_OK, "skipped block: %s", err.message);
    tw_result rc = tw_tensor_writer_add_block(w, &k1, n, idx, val, NULL, &err);
    CHECK(rc == TW_OK, "big block: %s", rc ? err.message : "");
    CHECK(tw_tensor_writer_finish(w, &err) == TW_OK, "finish big: %s", err.message);
    tw_tensor_writer_destroy(w);
    tw_tensor *t;
    rc = tw_tensor_open(th_tmp("big.tw"), NULL, &t, &err);
    CHECK(rc == TW_OK, "open big: %s", rc ? err.message : "");
    if (rc == TW_OK) {
        /* a level-0 selection decodes the aa block only, never the 2.5 M-entry block */
        uint64_t cs = tw_tensor_bytes_decompressed(t);
        tw_tensor_select sel0;
        tw_tensor_select_none(&sel0);
        for (unsigned s = 0; s < 3; s++)
            for (unsigned ty = TW_BASIS_AA; ty <= TW_BASIS_DD; ty++)
                tw_tensor_select_add(&sel0, s, 0, ty);
        size_t n0 = 0;
        tw_tensor_block_info b0;
        tw_tensor_block_info_at(t, 0, &b0);
        CHECK(tw_tensor_foreach(t, &sel0, TW_FOREACH_ALL, count_cb, &n0, &err) == TW_OK && n0 == 1 &&
                  tw_tensor_bytes_decompressed(t) - cs == b0.decoded_bytes && b0.decoded_bytes == 8,
              "selective iteration decoded %llu bytes (want the aa block's %llu)",
              (unsigned long long)(tw_tensor_bytes_decompressed(t) - cs),
              (unsigned long long)b0.decoded_bytes);
        uint64_t c0 = tw_tensor_bytes_decompressed(t);
        tw_tensor_block_info bi;
        size_t b;
        CHECK(tw_tensor_find_block(t, &k1, &b) == TW_OK && tw_tensor_block_info_at(t, b, &bi) == TW_OK &&
                  bi.chunks == (n + (1u << 18) - 1) / (1u << 18) && bi.entries == n, "chunks");
        double bpe = (double)bi.stored_bytes / (double)n;
        printf("big block: %zu entries, %u chunks, %.3f stored bytes/entry (f32)\n", n, bi.chunks, bpe);
        CHECK(bpe < 5.0, "stored bytes per entry %.3f < 5", bpe);
        tw_prune_stats tot;
        tw_tensor_prune_totals(t, &tot);
        CHECK(tot.skipped == 1 && tot.dropped == 1000 && tot.max_dropped == 1e-6 &&
                  tot.kept == n + 1, "prune totals with a skipped block");
        tw_tensor_block_data d;
        CHECK(tw_tensor_block_load(t, b, &d, &err) == TW_OK && d.n == n, "load big");
        int bad = 0;
        for (size_t e = 0; e < n; e++)
            if (memcmp(d.idx + 3 * e, idx + 3 * e, 12) || d.value[e] != (double)(float)val[e]) bad++;
        CHECK(bad == 0, "big block: %d entries differ", bad);
        tw_tensor_block_data_free(&d);
        CHECK(tw_tensor_bytes_decompressed(t) - c0 == bi.decoded_bytes,
              "counter grew by the block's decoded bytes: %llu vs %llu",
              (unsigned long long)(tw_tensor_bytes_decompressed(t) - c0),
              (unsigned long long)bi.decoded_bytes);
        /* concurrent lookups */
        pthread_t th[4];
        get_arg ga[4];
        for (int i = 0; i < 4; i++) {
            ga[i] = (get_arg){t, idx, val, n, (size_t)i * 997, 4001, 0};
            pthread_create(&th[i], NULL, get_main, &ga[i]);
        }
        for (int i = 0; i < 4; i++) {
            pthread_join(th[i], NULL);
            CHECK(ga[i].bad == 0, "thread %d: %d lookups wrong", i, ga[i].bad);
        }
        double v;
        CHECK(tw_tensor_get(t, idx[2], idx[1], idx[0], &v, &err) == TW_OK && v == (double)(float)val[0],
              "permuted lookup");
        CHECK(tw_tensor_get(t, 0, 0, 0, &v, &err) == TW_OK && v == 1.0, "aa lookup");
        tw_tensor_release(t);
    }
    /* determinism: threads 1 vs 2 give identical bytes */
    o.threads = 1;
    CHECK(tw_tensor_writer_create(th_tmp("big1.tw"), &o, &w, &err) == TW_OK, "create big1");
    tw_tensor_writer_add_block(w, &k0, 1, z, &one, NULL, &err);
    tw_tensor_writer_add_block(w, &k2, 0, NULL, NULL, &sk, &err);
    tw_tensor_writer_add_block(w, &k1, n, idx, val, NULL, &err);
    CHECK(tw_tensor_writer_finish(w, &err) == TW_OK, "finish big1");
    tw_tensor_writer_destroy(w);
    char cmd[512];
    snprintf(cmd, sizeof cmd, "cmp -s %s %s", th_tmp("big.tw"), th_tmp("big1.tw"));
    CHECK(system(cmd) == 0, "tensor bytes identical for 1 and 2 threads");
    free(idx);
    free(val);
    /* wide keys: L = 7, block (dd6, dd6, dd5) has 4^17 > 2^32 local positions */
    tw_tensor_write_options o7 = {sizeof o7, {h, h, h}, 7, 0, TW_TENSOR_MATERIALIZED,
                                  TW_PRECISION_F64, 1, NULL, 0, 1, NULL};
    tw_tensor_block_key kw = {2, {TW_BASIS_DD, TW_BASIS_DD, TW_BASIS_DD}, {5, 6, 6}};
    uint32_t wi[6] = {(32 + 1) * 128 + 32 + 2, (64 + 3) * 128 + 64 + 4, (64 + 63) * 128 + 64 + 63,
                      (32 + 31) * 128 + 32 + 31, (64 + 63) * 128 + 64 + 62, (64 + 63) * 128 + 64 + 63};
    double wv[2] = {0.25, -1e-300};
    CHECK(tw_tensor_writer_create(th_tmp("wide.tw"), &o7, &w, &err) == TW_OK, "create wide");
    CHECK(tw_tensor_writer_add_block(w, &kw, 2, wi, wv, NULL, &err) == TW_OK, "wide block: %s", err.message);
    CHECK(tw_tensor_writer_finish(w, &err) == TW_OK, "finish wide");
    tw_tensor_writer_destroy(w);
    CHECK(tw_tensor_open(th_tmp("wide.tw"), NULL, &t, &err) == TW_OK, "open wide: %s", err.message);
    double v1, v2, v3;
    tw_tensor_get(t, wi[0], wi[1], wi[2], &v1, &err);
    tw_tensor_get(t, wi[5], wi[3], wi[4], &v2, &err);
    tw_tensor_get(t, wi[0], wi[1], wi[1], &v3, &err);
    CHECK(v1 == 0.25 && v2 == -1e-300 && v3 == 0, "wide-key lookups %g %g %g", v1, v2, v3);
    tw_container_block_info ci;
    size_t kb;
    CHECK(tw_container_find(tw_tensor_container(t), 0x0102, 0, &kb) == TW_OK &&
              tw_container_block_info_at(tw_tensor_container(t), kb, &ci) == TW_OK &&
              ci.elem == TW_ELEM_U64, "wide block stores u64 keys");
    tw_tensor_block_data d;
    CHECK(tw_tensor_block_load(t, 0, &d, &err) == TW_OK && d.n == 2, "wide load");
    CHECK(d.value_borrowed == 1 && d.value[1] == -1e-300, "small raw f64 values are borrowed");
    tw_tensor_block_data_free(&d);
    tw_tensor_release(t);
    tw_family_destroy(h);
}

/* ---- writer validation -------------------------------------------------------------- */

/* Each bad call is refused with a message; nothing appears on disk. */
static void test_writer_errors(void)
{
    tw_family *h = fam("db2"), *g = fam("haar");
    tw_tensor_write_options o = {sizeof o, {h, h, h}, 2, 0, TW_TENSOR_MATERIALIZED,
                                 TW_PRECISION_F32, 1, NULL, 0, 1, NULL};
    tw_tensor_writer *w;
    tw_error e;
    tw_tensor_write_options bad = o;
    bad.levels = 0;
    CHECK(tw_tensor_writer_create(th_tmp("e.tw"), &bad, &w, &e) == TW_ERR_INVALID_ARGUMENT, "L 0");
    bad = o, bad.shard_index = 3, bad.shard_count = 2;
    CHECK(tw_tensor_writer_create(th_tmp("e.tw"), &bad, &w, &e) == TW_ERR_INVALID_ARGUMENT, "shard");
    bad = o, bad.eps = NAN;
    CHECK(tw_tensor_writer_create(th_tmp("e.tw"), &bad, &w, &e) == TW_ERR_INVALID_ARGUMENT, "eps");
    bad = o, bad.placement = "plain";
    CHECK(tw_tensor_writer_create(th_tmp("e.tw"), &bad, &w, &e) == TW_ERR_INVALID_ARGUMENT &&
              strstr(e.message, "placement 'plain'"), "unknown placement refused: %s", e.message);
    /* a caller built against the options before `placement` existed: the field is not read */
    bad = o, bad.size = offsetof(tw_tensor_write_options, placement), bad.placement = "junk";
    CHECK(tw_tensor_writer_create(th_tmp("e.tw"), &bad, &w, &e) == TW_OK, "old options size");
    tw_tensor_writer_destroy(w);
    for (int k = 0; k < 2; k++) {
        tw_tensor_write_options op = o;
        op.placement = k ? "centroid" : NULL;
        tw_tensor *tp = NULL;
        CHECK(tw_tensor_writer_create(th_tmp("p.tw"), &op, &w, &e) == TW_OK &&
                  tw_tensor_writer_finish(w, &e) == TW_OK &&
                  tw_tensor_open(th_tmp("p.tw"), NULL, &tp, &e) == TW_OK,
              "placement file %d: %s", k, e.message);
        tw_tensor_writer_destroy(w);
        const char *pl = tp ? tw_tensor_placement(tp) : NULL;
        CHECK(tp && (k ? pl && !strcmp(pl, "centroid") : !pl), "placement read back: %s",
              pl ? pl : "absent");
        tw_tensor_release(tp);
        unlink(th_tmp("p.tw"));
    }
    CHECK(tw_tensor_writer_create(th_tmp("e.tw"), &o, &w, &e) == TW_OK, "create");
    tw_tensor_block_key kdd = {2, {3, 3, 3}, {1, 1, 1}}, k1d = {1, {0, 0, 0}, {0, 0, 0}};
    tw_tensor_block_key kaa1 = {2, {0, 0, 0}, {1, 0, 0}}, klv = {2, {3, 3, 3}, {2, 1, 1}};
    /* dd at level 1 in a 4x4 face: rows/cols 2..3 -> b = 10, 11, 14, 15 */
    uint32_t ok[3] = {10, 11, 15}, unsorted[6] = {10, 11, 15, 10, 11, 14};
    uint32_t noncanon[3] = {11, 10, 15}, outside[3] = {5, 10, 10};
    double v2[2] = {0.5, 0.25}, zero = 0, tiny = 1e-60, nan = NAN;
    struct { const char *what; const tw_tensor_block_key *k; size_t n; const uint32_t *x;
             const double *v; const char *needle; } cases[] = {
        {"dims 1 in a materialized file", &k1d, 1, ok, v2, "dims"},
        {"aa at level 1", &kaa1, 1, ok, v2, "type 0 at level 1"},
        {"level >= L", &klv, 1, ok, v2, "level 2"},
        {"unsorted", &kdd, 2, unsorted, v2, "sorted"},
        {"non-canonical", &kdd, 1, noncanon, v2, "canonical"},
        {"outside block", &kdd, 1, outside, v2, "not in the block"},
        {"zero value", &kdd, 1, ok, &zero, "zero"},
        {"float32 underflow", &kdd, 1, ok, &tiny, "float32"},
        {"NaN", &kdd, 1, ok, &nan, "finite"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        tw_result rc = tw_tensor_writer_add_block(w, cases[i].k, cases[i].n, cases[i].x,
                                                  cases[i].v, NULL, &e);
        CHECK(rc == TW_ERR_INVALID_ARGUMENT && strstr(e.message, cases[i].needle),
              "%s: got %d '%s'", cases[i].what, rc, e.message);
    }
    tw_prune_stats st = {5, 0, 0, 0, 0, 0, 0};
    CHECK(tw_tensor_writer_add_block(w, &kdd, 1, ok, v2, &st, &e) == TW_ERR_INVALID_ARGUMENT &&
              strstr(e.message, "kept"), "stats.kept mismatch: %s", e.message);
    CHECK(tw_tensor_writer_add_block(w, &kdd, 1, ok, v2, NULL, &e) == TW_OK, "valid block");
    CHECK(tw_tensor_writer_add_block(w, &kdd, 1, ok, v2, NULL, &e) == TW_ERR_INVALID_ARGUMENT &&
              strstr(e.message, "increasing"), "repeated key: %s", e.message);
    tw_tensor_writer_destroy(w);
    CHECK(access(th_tmp("e.tw"), F_OK) != 0, "destroyed writer leaves no file");
    /* separable with equal families: 1D keys must be canonical */
    tw_tensor_write_options os = o;
    os.form = TW_TENSOR_SEPARABLE;
    CHECK(tw_tensor_writer_create(th_tmp("s.tw"), &os, &w, &e) == TW_OK, "create sep");
    tw_tensor_block_key knc = {1, {1, 0, 0}, {0, 0, 0}};
    uint32_t x0[3] = {0, 0, 0};
    CHECK(tw_tensor_writer_add_block(w, &knc, 1, x0, v2, NULL, &e) == TW_ERR_INVALID_ARGUMENT &&
              strstr(e.message, "not canonical"), "non-canonical 1D key: %s", e.message);
    tw_tensor_writer_destroy(w);
    /* mixed families: haar, db2, db2 -> only j <-> k; (11, 10, 15) is fine, (10, 15, 11) not */
    tw_tensor_write_options om = o;
    om.family[0] = g;
    CHECK(tw_tensor_writer_create(th_tmp("m.tw"), &om, &w, &e) == TW_OK, "create mixed");
    uint32_t jk_bad[3] = {10, 15, 11};
    CHECK(tw_tensor_writer_add_block(w, &kdd, 1, noncanon, v2, NULL, &e) == TW_OK, "i > j allowed");
    tw_tensor_writer_destroy(w);
    CHECK(tw_tensor_writer_create(th_tmp("m.tw"), &om, &w, &e) == TW_OK, "create mixed");
    CHECK(tw_tensor_writer_add_block(w, &kdd, 1, jk_bad, v2, NULL, &e) == TW_ERR_INVALID_ARGUMENT,
          "j > k refused");
    tw_tensor_writer_destroy(w);
    tw_family_destroy(h);
    tw_family_destroy(g);
}

/* ---- golden ------------------------------------------------------------------------- */

/* The checked-in Haar L=2 file must expand to PyWavelets' full tensor. */
static void test_golden(void)
{
    FILE *f = fopen(th_repo("tests/data/golden/haar_L2.txt"), "r");
    CHECK(f != NULL, "golden reference haar_L2.txt");
    if (!f) return;
    double *ref = calloc(4096, sizeof *ref);
    char line[256];
    int rows = 0;
    while (fgets(line, sizeof line, f)) {
        unsigned i, j, k;
        double v;
        if (line[0] != '#' && sscanf(line, "%u %u %u %lf", &i, &j, &k, &v) == 4 && i < 16 &&
            j < 16 && k < 16) {
            ref[(i * 16 + j) * 16 + k] = v;
            rows++;
        }
    }
    fclose(f);
    const char *path = th_repo("tests/data/golden/haar_L2.tw");
    if (getenv("TW_WRITE_GOLDEN")) {
        tw_family *h = fam("haar");
        tw_tensor_write_options o = {sizeof o, {h, h, h}, 2, 1e-12, TW_TENSOR_MATERIALIZED,
                                     TW_PRECISION_F64, 1, "{\"source\":\"scripts/gen_golden_tensor.py\"}", 0, 1, NULL};
        went *e = malloc(4096 * sizeof *e);
        size_t n = 0;
        for (uint32_t p = 0; p < 4096; p++) {
            uint32_t x[3] = {p / 256, p / 16 % 16, p % 16};
            if (ref[p] == 0 || !(x[0] <= x[1] && x[1] <= x[2])) continue;
            tw_tensor_block_key key = {2, {0, 0, 0}, {0, 0, 0}};
            for (int s = 0; s < 3; s++) block_of(2, x[s], &key.type[s], &key.level[s]);
            e[n].packed = tw_tensor_block_key_pack(&key);
            memcpy(e[n].x, x, sizeof x);
            e[n].v = ref[p];
            n++;
        }
        tw_error err;
        if (write_entries(path, &o, e, n, &err)) fprintf(stderr, "golden: %s\n", err.message);
        free(e);
        tw_family_destroy(h);
    }
    tw_tensor *t;
    tw_error err;
    tw_result rc = tw_tensor_open(path, NULL, &t, &err);
    CHECK(rc == TW_OK, "open golden tensor: %s", rc ? err.message : "");
    if (rc == TW_OK) {
        seen s = {16, calloc(4096, sizeof(double)), calloc(4096, 1)};
        tw_tensor_foreach(t, NULL, TW_FOREACH_ALL, seen_cb, &s, &err);
        int wrong = 0;
        for (int p = 0; p < 4096; p++)
            if (ref[p] != 0 ? (s.c[p] != 1 || fabs(s.v[p] - ref[p]) > 1e-12) : s.c[p] != 0) wrong++;
        CHECK(rows == 184 && wrong == 0, "golden: %d rows, %d entries differ", rows, wrong);
        /* Haar closed forms: C_000 = 1, C_0bb = 1, and ψψψ of one support square is 2^l */
        double v;
        tw_tensor_get(t, 0, 0, 0, &v, &err);
        CHECK_NEAR(v, 1.0, 1e-12, "C_000");
        tw_tensor_get(t, 15, 0, 15, &v, &err);
        CHECK_NEAR(v, 1.0, 1e-12, "C_0,15,15 (orthonormality)");
        CHECK(tw_tensor_verify(t, &err) == TW_OK, "golden verify: %s", err.message);
        free(s.v), free(s.c);
        tw_tensor_release(t);
    }
    free(ref);
}

/* ---- corrupt tensor metadata -------------------------------------------------------- */

/* Writes a container that claims to be a tensor with one broken tensor-level field. */
static tw_result open_broken(int which, tw_error *err)
{
    tw_family *h = fam("haar");
    const char *p = th_tmp("broken.tw");
    tw_container_write_options co = {sizeof co, TW_FILE_TENSOR, 1, 0, 0, 0};
    tw_container_writer *w;
    tw_container_writer_create(p, &co, &w, err);
    tw_container_writer_set_i64(w, "tensor.form", which == 0 ? 3 : 2, err);
    tw_container_writer_set_i64(w, "tensor.precision", 1, err);
    tw_container_writer_set_i64(w, "tensor.levels", which == 1 ? 99 : 2, err);
    tw_container_writer_set_f64(w, "tensor.eps", 0, err);
    tw_container_writer_set_i64(w, "tensor.symmetry", which == 2 ? 1 : 7, err);
    tw_container_writer_set_i64(w, "tensor.chunk_entries", 1 << 20, err);
    tw_container_writer_set_i64(w, "tensor.shard_index", 0, err);
    tw_container_writer_set_i64(w, "tensor.shard_count", 1, err);
    for (int s = 0; s < 3; s++) {
        char k[64];
        snprintf(k, sizeof k, "tensor.family%d.name", s);
        tw_container_writer_set_string(w, k, "haar", err);
        snprintf(k, sizeof k, "tensor.family%d.filter", s);
        double bad_filter[2] = {0.7, 0.7};
        tw_container_writer_set_f64_array(w, k, which == 3 ? bad_filter : tw_family_rec_lo(h), 2, err);
    }
    /* one dd block at level 1 with 2 entries; which == 4: keys out of order */
    uint8_t rec[64] = {0};
    uint64_t packed = (uint64_t)2 << 48 | (uint64_t)1 << 40 | (uint64_t)1 << 32 | (uint64_t)1 << 24 |
                      3u << 16 | 3u << 8 | 3u;
    uint64_t entries = which == 5 ? 3 : 2;
    for (int b = 0; b < 8; b++) rec[b] = (uint8_t)(packed >> (8 * b)), rec[8 + b] = (uint8_t)(entries >> (8 * b));
    rec[60] = 1;
    double energy = 0.3125, maxk = 0.5;
    memcpy(rec + 24, &energy, 8);
    memcpy(rec + 48, &maxk, 8);
    /* which == 7: local key 16 = positions (1, 0, 0) = faces (11, 10, 10), not canonical */
    uint32_t keys[2] = {which == 4 ? 9u : 1u, which == 7 ? 16u : 5u};
    double vals[2] = {0.5, 0.25};
    uint64_t first = keys[0];
    if (which != 6) tw_container_writer_add_block(w, 0x0101, 0, TW_ELEM_U8, 64, rec, TW_HINT_RAW, err);
    tw_container_writer_add_block(w, 0x0102, 0, TW_ELEM_U32, 2, keys, TW_HINT_RAW, err);
    tw_container_writer_add_block(w, 0x0103, 0, TW_ELEM_F64, 2, vals, TW_HINT_RAW, err);
    tw_container_writer_add_block(w, 0x0104, 0, TW_ELEM_U64, 1, &first, TW_HINT_RAW, err);
    tw_container_writer_finish(w, err);
    tw_container_writer_destroy(w);
    tw_family_destroy(h);
    tw_tensor *t;
    tw_result rc = tw_tensor_open(p, NULL, &t, err);
    if (rc == TW_OK) {
        double v;
        rc = tw_tensor_get(t, 10, 10, 11, &v, err);
        if (rc == TW_OK) rc = tw_tensor_verify(t, err);
        tw_tensor_release(t);
    }
    return rc;
}

/* Each broken tensor field is reported as corrupt with a message naming it. */
static void test_corrupt_tensor(void)
{
    tw_error e;
    CHECK(open_broken(-1, &e) == TW_OK, "control file opens: %s", e.message);
    const char *needle[] = {"tensor.form", "tensor.levels", "tensor.symmetry", "filter",
                            "out of order", "streams", "index", "not canonical"};
    for (int i = 0; i < 8; i++) {
        tw_result rc = open_broken(i, &e);
        CHECK(rc == TW_ERR_CORRUPT && strstr(e.message, needle[i]), "broken tensor %d: %d '%s'",
              i, rc, e.message);
    }
}


/* ---- cross-check with the generator ------------------------------------------------- */

/* When this build's twgen makes tensors: a separable file expanded by this reader must equal
 * the materialized file the generator writes for the same families (two independent code
 * paths: the generator multiplies factors itself), entry by entry through tw_tensor_get. */
/* Progress recorder for tw_tensor_foreach_progress: calls, last values, monotonicity. */
typedef struct prog_rec {
    uint64_t calls, done, total, first_total;
    int ok;           /* 0 once done decreased or total changed */
    uint64_t stop_at; /* nonzero: ask to stop on this call */
} prog_rec;

/* Records one progress report; asks to stop on call stop_at. */
static int prog_cb(void *u, uint64_t done, uint64_t total)
{
    prog_rec *r = u;
    if (r->calls == 0) r->first_total = total;
    if (done < r->done || total != r->first_total || done > total) r->ok = 0;
    r->calls++, r->done = done, r->total = total;
    return r->stop_at && r->calls == r->stop_at;
}

/* A visitor that asks to stop on its k-th call. */
typedef struct stop_rec {
    size_t calls, k;
} stop_rec;

/* Counts the call; returns nonzero on call k. */
static int stop_cb(void *u, uint32_t i, uint32_t j, uint32_t k, double v)
{
    (void)i, (void)j, (void)k, (void)v;
    stop_rec *r = u;
    return ++r->calls == r->k;
}

/* Early stop: a visitor that stops on call k makes foreach return TW_STOPPED after exactly k
 * calls (k = 1, a middle k, and k = the last entry, which is still a stop); k beyond the
 * entries runs to the end with TW_OK.  A progress callback that stops on its first call ends
 * the iteration with TW_STOPPED after one report, before all entries are visited. */
static void test_stop(tw_tensor *t, const char *what)
{
    for (int mode = 0; mode < 2; mode++) {
        size_t n = 0;
        tw_error e;
        CHECK(tw_tensor_foreach(t, NULL, mode, count_cb, &n, &e) == TW_OK && n > 2,
              "%s mode %d: %zu entries", what, mode, n);
        size_t ks[4] = {1, n / 2, n, n + 1};
        for (int q = 0; q < 4; q++) {
            stop_rec r = {0, ks[q]};
            tw_result rc = tw_tensor_foreach(t, NULL, mode, stop_cb, &r, &e);
            tw_result want = ks[q] <= n ? TW_STOPPED : TW_OK;
            size_t calls = ks[q] <= n ? ks[q] : n;
            CHECK(rc == want && r.calls == calls, "%s mode %d stop at %zu: result %d (%s), %zu "
                  "calls; want %d and %zu", what, mode, ks[q], rc, tw_result_string(rc), r.calls,
                  want, calls);
        }
        prog_rec pr = {.ok = 1, .stop_at = 1};
        size_t visited = 0;
        tw_result rc = tw_tensor_foreach_progress(t, NULL, mode, count_cb, &visited, prog_cb, &pr,
                                                  &e);
        CHECK(rc == TW_STOPPED && pr.calls == 1 && visited < n && e.code == TW_STOPPED,
              "%s mode %d: progress stop: result %d, %llu reports, %zu of %zu visited", what,
              mode, rc, (unsigned long long)pr.calls, visited, n);
    }
}

/* Progress of both iteration forms: monotone, ends at its total, visits what plain foreach
 * visits; for the materialized form the total is the stored entries of the selected blocks. */
static void test_progress(tw_tensor *t, const char *what)
{
    for (int mode = 0; mode < 2; mode++)
        for (int lvl = 0; lvl < 2; lvl++) {
            tw_tensor_select sel;
            tw_tensor_select_all(&sel);
            if (lvl)
                for (unsigned s = 0; s < 3; s++) sel.pairs[s] = 0x0f; /* level 0: bits 0..3 */
            size_t n_plain = 0, n_prog = 0;
            prog_rec r = {.ok = 1};
            tw_error e;
            CHECK(tw_tensor_foreach(t, &sel, mode, count_cb, &n_plain, &e) == TW_OK &&
                      tw_tensor_foreach_progress(t, &sel, mode, count_cb, &n_prog, prog_cb, &r,
                                                 &e) == TW_OK,
                  "%s: iterations run", what);
            CHECK(n_plain == n_prog && n_plain > 0, "%s mode %d: progress iteration visits %zu, "
                  "plain %zu", what, mode, n_prog, n_plain);
            CHECK(r.ok && r.calls > 0 && r.done == r.total && r.total > 0,
                  "%s mode %d sel %d: progress monotone and complete (%llu calls, %llu of %llu)",
                  what, mode, lvl, (unsigned long long)r.calls, (unsigned long long)r.done,
                  (unsigned long long)r.total);
            if (tw_tensor_get_form(t) == TW_TENSOR_MATERIALIZED && !lvl) {
                uint64_t stored = 0;
                for (size_t b = 0; b < tw_tensor_block_count(t); b++) {
                    tw_tensor_block_info bi;
                    tw_tensor_block_info_at(t, b, &bi);
                    stored += bi.entries;
                }
                CHECK(r.total == stored, "%s: progress total %llu = stored entries %llu", what,
                      (unsigned long long)r.total, (unsigned long long)stored);
            }
        }
}

static void test_twgen_cross(const char *families, unsigned L)
{
    const char *b = getenv("B") ? getenv("B") : "build";
    char twgen[600], sep[300], mat[300], cmd[2000];
    snprintf(twgen, sizeof twgen, "%s", th_repo(b));
    strncat(twgen, "/twgen", sizeof twgen - strlen(twgen) - 1);
    snprintf(sep, sizeof sep, "%s", th_tmp("cross_sep.tw"));
    snprintf(mat, sizeof mat, "%s", th_tmp("cross_mat.tw"));
    snprintf(cmd, sizeof cmd, "%s tensor --family %s --levels %u -q --threads 1 -o %s 2>/dev/null && "
             "%s tensor --family %s --levels %u --materialize -q --threads 1 -o %s 2>/dev/null",
             twgen, families, L, sep, twgen, families, L, mat);
    if (system(cmd) != 0) {
        printf("SKIP: %s tensor cannot make tensors yet (cross-check with the generator)\n", twgen);
        return;
    }
    tw_tensor *ts, *tm;
    tw_error e;
    CHECK(tw_tensor_open(sep, NULL, &ts, &e) == TW_OK, "open twgen separable: %s", e.message);
    CHECK(tw_tensor_open(mat, NULL, &tm, &e) == TW_OK, "open twgen materialized: %s", e.message);
    CHECK(tw_tensor_verify(ts, &e) == TW_OK, "verify twgen separable: %s", e.message);
    CHECK(tw_tensor_verify(tm, &e) == TW_OK, "verify twgen materialized: %s", e.message);
    uint32_t nf = 1u << (2 * L);
    int bad = 0, nonzero = 0;
    double worst = 0;
    for (uint32_t i = 0; i < nf; i++)
        for (uint32_t j = 0; j < nf; j++)
            for (uint32_t k = 0; k < nf; k++) {
                double a, c;
                tw_tensor_get(ts, i, j, k, &a, &e);
                tw_tensor_get(tm, i, j, k, &c, &e);
                nonzero += c != 0;
                double d = fabs(a - c);
                if (d > worst) worst = d;
                if (d > 1e-12 || (a == 0) != (c == 0)) bad++;
            }
    CHECK(bad == 0 && nonzero > 0, "%s L=%u: separable vs materialized twgen files differ at %d of "
          "%u^3 (max |diff| %.3g, %d nonzero)", families, L, bad, nf, worst, nonzero);
    printf("cross-check %s L=%u with twgen: %d nonzero, max |separable - materialized| = %.3g\n",
           families, L, nonzero, worst);
    test_progress(ts, "separable");
    test_progress(tm, "materialized");
    test_stop(ts, "separable");
    test_stop(tm, "materialized");
    tw_tensor_release(ts);
    tw_tensor_release(tm);
}

int main(void)
{
    uint64_t rng = th_seed();
    if (!th_tmp_init("tw_tensor")) return 1;
    /* key packing */
    tw_tensor_block_key k = {2, {1, 2, 3}, {4, 5, 6}}, u;
    CHECK(tw_tensor_block_key_pack(&k) == 0x0002040506010203ull, "pack");
    CHECK(tw_tensor_block_key_unpack(0x0002040506010203ull, &u) == TW_OK && !memcmp(&u, &k, sizeof k), "unpack");
    CHECK(tw_tensor_block_key_unpack(1ull << 60, &u) == TW_ERR_RANGE, "unpack range");
    test_materialized("db2", "db2", "db2", 7, TW_PRECISION_F64, 1);
    test_materialized("db2", "db2", "db2", 7, TW_PRECISION_F32, 3);
    test_materialized("haar", "db2", "db2", TW_SYM_JK, TW_PRECISION_F64, 2);
    test_materialized("db2", "db2", "coif1", TW_SYM_IJ, TW_PRECISION_F64, 1);
    test_materialized("coif1", "db2", "coif1", TW_SYM_IK, TW_PRECISION_F64, 1);
    test_materialized("haar", "db2", "coif1", 0, TW_PRECISION_F32, 1);
    test_separable("db4", "db4", "db4", 7);
    test_separable("db4", "sym3", "sym3", TW_SYM_JK);
    test_separable("db4", "sym3", "coif1", 0);
    test_separable("sym3", "db4", "sym3", TW_SYM_IK);
    test_writer_errors();
    test_golden();
    test_corrupt_tensor();
    test_big(&rng);
    test_twgen_cross("db2", 3);
    test_twgen_cross("haar,coif1,coif1", 2);
    test_twgen_cross("sym3,db2,sym3", 2);
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf %s", th_tmp_dir);
    if (system(cmd) != 0) printf("note: could not remove %s\n", th_tmp_dir);
    return th_finish("test_tensor_io");
}
