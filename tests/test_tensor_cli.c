/* test_tensor_cli.c — twgen tensor and twgen merge as a user runs them (separate processes
 * via system()): shards merged byte-identical to the unsharded file, thread counts 1 and 2
 * byte-identical, batch runs with manifest and verified reruns, both storage forms answering
 * the same queries through the reader, the stored prune report against a brute-force split
 * of an ε = 0 file, and every bad flag refused with exit status 2. */
#include <dirent.h>
#include <float.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "precompute/cli/family_arg_internal.h"
#include "precompute/tensor/connection_internal.h"
#include "precompute/tensor/factor_internal.h"
#include "tests/harness.h"
#include "tests/lapack_tol.h"
#include "tests/ref_cascade.h"
#include "triwave/dwt.h"
#include "triwave/family.h"
#include "triwave/tensor.h"

static char g_twgen[1024]; /* path of build/twgen */
static char g_dir[1024];   /* scratch directory */

/* Shards as separate processes, merged, equal the unsharded file byte for byte. */
static void test_shards(const char *form, const char *prec)
{
    CHECK(th_run("%s tensor --family db2 --levels 4 --eps 1e-5 %s --precision %s -q -o %s/full.twt",
              g_twgen, form, prec, g_dir) == 0, "unsharded run (%s %s)", form, prec);
    char parts[2048] = "";
    for (int i = 0; i < 3; i++) {
        CHECK(th_run("%s tensor --family db2 --levels 4 --eps 1e-5 %s --precision %s -q --threads 1 "
                  "--shard %d/3 -o %s/part%d.twt", g_twgen, form, prec, i, g_dir, i) == 0,
              "shard %d", i);
        char p[1100];
        snprintf(p, sizeof p, " %s/part%d.twt", g_dir, 2 - i); /* any order */
        strcat(parts, p);
    }
    CHECK(th_run("%s merge -q -o %s/merged.twt%s", g_twgen, g_dir, parts) == 0, "merge");
    char a[1100], b[1100];
    snprintf(a, sizeof a, "%s/full.twt", g_dir);
    snprintf(b, sizeof b, "%s/merged.twt", g_dir);
    CHECK(th_same_file(a, b), "%s %s: merged shards differ from the unsharded file", form, prec);
    /* missing, duplicated, foreign parts */
    CHECK(th_run("%s merge -q -o %s/bad.twt %s/part0.twt %s/part1.twt 2>/dev/null", g_twgen, g_dir,
              g_dir, g_dir) == 1, "merge with a missing part must fail");
    CHECK(th_run("%s merge -q -o %s/bad.twt %s/part0.twt %s/part0.twt %s/part1.twt 2>/dev/null",
              g_twgen, g_dir, g_dir, g_dir, g_dir) == 1, "merge with a duplicated part must fail");
    CHECK(th_run("%s tensor --family db2 --levels 4 --eps 1e-4 %s --precision %s -q --shard 1/3 -o "
              "%s/other1.twt", g_twgen, form, prec, g_dir) == 0, "foreign shard");
    CHECK(th_run("%s merge -q -o %s/bad.twt %s/part0.twt %s/other1.twt %s/part2.twt 2>/dev/null",
              g_twgen, g_dir, g_dir, g_dir, g_dir) == 1, "merge of different jobs must fail");
    struct stat st;
    snprintf(a, sizeof a, "%s/bad.twt", g_dir);
    CHECK(stat(a, &st) != 0, "a failed merge left %s behind", a);
}

/* Thread counts give identical bytes. */
static void test_threads(void)
{
    CHECK(th_run("%s tensor --family coif1,db2,db2 --levels 4 --eps 1e-6 --materialize -q --threads 1 "
              "-o %s/t1.twt", g_twgen, g_dir) == 0, "threads 1");
    CHECK(th_run("%s tensor --family coif1,db2,db2 --levels 4 --eps 1e-6 --materialize -q --threads 2 "
              "-o %s/t2.twt", g_twgen, g_dir) == 0, "threads 2");
    char a[1100], b[1100];
    snprintf(a, sizeof a, "%s/t1.twt", g_dir);
    snprintf(b, sizeof b, "%s/t2.twt", g_dir);
    CHECK(th_same_file(a, b), "threads 1 and 2 differ");
}

/* Collects values of a materialized file via foreach. */
typedef struct vis {
    uint64_t n;        /* entries */
    double e2, max;    /* energy above eps, max */
    double eps;        /* threshold for the split */
    uint64_t above;    /* entries with |C| > eps */
    double dropped_e;  /* energy at or below eps */
    double max_drop;   /* largest |C| at or below eps */
} vis;

/* foreach callback: splits entries at eps. */
static int vis_fn(void *user, uint32_t i, uint32_t j, uint32_t k, double v)
{
    (void)i, (void)j, (void)k;
    vis *s = user;
    s->n++;
    double a = fabs(v);
    if (a > s->eps) s->above++, s->e2 += v * v;
    else {
        s->dropped_e += v * v;
        if (a > s->max_drop) s->max_drop = a;
    }
    return 0;
}

/* Stored prune report against a brute-force split of the ε = 0 file; both forms agree. */
static void test_report_and_forms(void)
{
    const double eps = 1e-3;
    CHECK(th_run("%s tensor --family sym4 --levels 4 --materialize -q -o %s/all.twt", g_twgen, g_dir) == 0,
          "eps 0 file");
    CHECK(th_run("%s tensor --family sym4 --levels 4 --eps 1e-3 --materialize -q -o %s/mat.twt", g_twgen,
              g_dir) == 0, "materialized file");
    CHECK(th_run("%s tensor --family sym4 --levels 4 --eps 1e-3 -q -o %s/sep.twt", g_twgen, g_dir) == 0,
          "separable file");
    char p[1100];
    tw_tensor *all = NULL, *mat = NULL, *sep = NULL;
    tw_error err;
    snprintf(p, sizeof p, "%s/all.twt", g_dir);
    CHECK(tw_tensor_open(p, NULL, &all, &err) == TW_OK, "open %s: %s", p, err.message);
    snprintf(p, sizeof p, "%s/mat.twt", g_dir);
    CHECK(tw_tensor_open(p, NULL, &mat, &err) == TW_OK, "open %s: %s", p, err.message);
    snprintf(p, sizeof p, "%s/sep.twt", g_dir);
    CHECK(tw_tensor_open(p, NULL, &sep, &err) == TW_OK, "open %s: %s", p, err.message);
    if (!all || !mat || !sep) goto out;
    vis v;
    memset(&v, 0, sizeof v);
    v.eps = eps;
    CHECK(tw_tensor_foreach(all, NULL, TW_FOREACH_CANONICAL, vis_fn, &v, &err) == TW_OK, "foreach");
    tw_prune_stats tot;
    tw_tensor_prune_totals(mat, &tot);
    printf("sym4 L=4 eps=1e-3: stored report kept %llu dropped %llu dropped energy %.6e max dropped "
           "%.4e; brute force from the eps=0 file: %llu, %llu, %.6e, %.4e\n",
           (unsigned long long)tot.kept, (unsigned long long)tot.dropped, tot.dropped_energy,
           tot.max_dropped, (unsigned long long)v.above, (unsigned long long)(v.n - v.above),
           v.dropped_e, v.max_drop);
    CHECK(tot.kept == v.above, "kept %llu vs brute force %llu", (unsigned long long)tot.kept,
          (unsigned long long)v.above);
    CHECK(tot.dropped == v.n - v.above, "dropped %llu vs brute force %llu",
          (unsigned long long)tot.dropped, (unsigned long long)(v.n - v.above));
    CHECK_NEAR(tot.dropped_energy, v.dropped_e, 1e-9 * v.dropped_e, "dropped energy");
    CHECK(tot.max_dropped == v.max_drop, "max dropped %.17g vs %.17g", tot.max_dropped, v.max_drop);
    /* both forms answer the same queries: random triples, and the stored entries of mat */
    uint64_t st = th_seed();
    double worst = 0.0;
    size_t nonzero = 0;
    for (int q = 0; q < 20000; q++) {
        uint32_t i = (uint32_t)(th_rand_u64(&st) % 256), j = (uint32_t)(th_rand_u64(&st) % 256),
                 k = (uint32_t)(th_rand_u64(&st) % 256);
        if (q % 4 == 0) j = i, k = (uint32_t)(th_rand_u64(&st) % 16); /* denser region */
        double a = 0, b = 0;
        tw_tensor_get(mat, i, j, k, &a, &err);
        tw_tensor_get(sep, i, j, k, &b, &err);
        if (a != 0) nonzero++;
        if (fabs(a - b) > worst) worst = fabs(a - b);
    }
    printf("separable vs materialized: %zu nonzero of 20000 random lookups, max difference %.2e\n",
           nonzero, worst);
    /* Both forms are built from the same Λ solved on this machine (no LAPACK difference between
     * them); they differ only by the scalar rounding of the 1D products, a few ulps of
     * max|C| ≈ 8 at L = 4 (ulp 1.8e-15).  1e-14 is 5 such ulps. */
    CHECK(worst < 1e-14, "separable and materialized files disagree by %g", worst);
    CHECK(nonzero > 100, "too few nonzero lookups (%zu) for the comparison to mean much", nonzero);
out:
    tw_tensor_release(all);
    tw_tensor_release(mat);
    tw_tensor_release(sep);
}

/* Batch mode: ranges, one file per configuration, manifest, verified reruns. */
static void test_batch(void)
{
    CHECK(th_run("%s tensor --family db1:db2,haar+coif1+coif1 --levels 2:3 --eps 1e-6 -q --outdir "
              "%s/batch", g_twgen, g_dir) == 0, "batch");
    const char *want[] = {"db1-L2-eps1e-06-sep-f64.twt", "db2-L3-eps1e-06-sep-f64.twt",
                          "haar+coif1+coif1-L3-eps1e-06-sep-f64.twt", "manifest.json"};
    char p[1200];
    struct stat s1, s2;
    for (int i = 0; i < 4; i++) {
        snprintf(p, sizeof p, "%s/batch/%s", g_dir, want[i]);
        CHECK(stat(p, &s1) == 0, "batch output %s missing", p);
    }
    snprintf(p, sizeof p, "%s/batch/manifest.json", g_dir);
    FILE *fp = fopen(p, "r");
    char buf[16384] = "";
    if (fp) {
        size_t n = fread(buf, 1, sizeof buf - 1, fp);
        buf[n] = 0;
        fclose(fp);
    }
    int files = 0;
    for (char *q = buf; (q = strstr(q, "\"file\"")); q++) files++;
    CHECK(files == 6, "manifest lists %d files, want 6", files);
    CHECK(strstr(buf, "\"entries\"") && strstr(buf, "\"bytes\"") && strstr(buf, "\"seconds\""),
          "manifest fields");
    /* rerun: present files verify and are skipped; a damaged one is regenerated */
    snprintf(p, sizeof p, "%s/batch/%s", g_dir, want[1]);
    stat(p, &s1);
    char dmg[1200];
    snprintf(dmg, sizeof dmg, "%s/batch/%s", g_dir, want[0]);
    FILE *d = fopen(dmg, "r+b");
    if (d) {
        fseek(d, 200, SEEK_SET);
        fputc(0x5a, d);
        fclose(d);
    }
    CHECK(th_run("%s tensor --family db1:db2,haar+coif1+coif1 --levels 2:3 --eps 1e-6 --outdir %s/batch "
              "2>%s/rerun.log", g_twgen, g_dir, g_dir) == 0, "rerun");
    stat(p, &s2);
    CHECK(s1.st_mtime == s2.st_mtime && s1.st_ino == s2.st_ino, "a verified file was rewritten");
    snprintf(p, sizeof p, "%s/rerun.log", g_dir);
    fp = fopen(p, "r");
    size_t n = fp ? fread(buf, 1, sizeof buf - 1, fp) : 0;
    buf[n] = 0;
    if (fp) fclose(fp);
    CHECK(strstr(buf, "present and verified") != NULL, "rerun did not skip verified files");
    CHECK(strstr(buf, "does not verify") != NULL, "rerun did not notice the damaged file");
    tw_tensor *t = NULL;
    tw_error err;
    CHECK(tw_tensor_open(dmg, NULL, &t, &err) == TW_OK && tw_tensor_verify(t, &err) == TW_OK,
          "damaged file was not regenerated: %s", err.message);
    tw_tensor_release(t);
}

/* Mixed families (partial symmetry j <= k, and none): both forms agree on every lookup of a
 * dense sample, and the materialized file holds exactly the canonical entries. */
static void test_mixed_forms(const char *fams)
{
    CHECK(th_run("%s tensor --family %s --levels 3 --eps 1e-4 --materialize -q -o %s/mm.twt", g_twgen,
              fams, g_dir) == 0, "mixed materialized %s", fams);
    CHECK(th_run("%s tensor --family %s --levels 3 --eps 1e-4 -q -o %s/ms.twt", g_twgen, fams, g_dir) == 0,
          "mixed separable %s", fams);
    char p[1100];
    tw_tensor *m = NULL, *s = NULL;
    tw_error err;
    snprintf(p, sizeof p, "%s/mm.twt", g_dir);
    CHECK(tw_tensor_open(p, NULL, &m, &err) == TW_OK, "%s", err.message);
    snprintf(p, sizeof p, "%s/ms.twt", g_dir);
    CHECK(tw_tensor_open(p, NULL, &s, &err) == TW_OK, "%s", err.message);
    if (m && s) {
        double worst = 0.0;
        size_t nz = 0;
        for (uint32_t i = 0; i < 64; i += 3)
            for (uint32_t j = 0; j < 64; j++)
                for (uint32_t k = 0; k < 64; k++) {
                    double a = 0, b = 0;
                    tw_tensor_get(m, i, j, k, &a, &err);
                    tw_tensor_get(s, i, j, k, &b, &err);
                    nz += a != 0;
                    worst = fmax(worst, fabs(a - b));
                }
        printf("%s L=3: separable vs materialized over 22x64x64 lookups: %zu nonzero, max "
               "difference %.2e\n", fams, nz, worst);
        /* same Λ in both forms, scalar products only: a few ulps of max|C| ≤ 4 (see above) */
        CHECK(worst < 1e-14 && nz > 1000, "%s: forms differ by %g (%zu nonzero)", fams, worst, nz);
        CHECK(tw_tensor_verify(m, &err) == TW_OK, "%s verify: %s", fams, err.message);
        /* the placement is recorded for mixed triples (docs/CONVENTIONS.md) */
        const char *pj = tw_tensor_params_json(m);
        CHECK(pj && strstr(pj, "\"placement\": \"centroid\"") && strstr(pj, "\"tau\": [") &&
                  strstr(pj, "\"centroid_offset\": ["),
              "%s: params JSON lacks the placement: %s", fams, pj ? pj : "(none)");
        const char *pl = tw_tensor_placement(m);
        CHECK(pl && !strcmp(pl, "centroid"), "%s: tensor.placement is %s", fams, pl ? pl : "absent");
    }
    tw_tensor_release(m);
    tw_tensor_release(s);
}

/* Single-family tensors are unchanged by the centroid placement (τ = 0): every value equals
 * the golden made by twgen 0.1.0 before the placement existed (tests/data/golden/
 * tensor_*_before_placement.twt, L = 3, ε = 0, made on another CPU and BLAS kernel) to the
 * rounding bound of the computation, not to its last bits.
 *
 * Tolerance, per value, absolute:  2 · M · (t_LU + 3·L·N·u) + F · M, where
 *   M     = max|C_2D| of the golden (= max|C_1D|², a 2D value is a product of two 1D factors,
 *           hence the leading 2: their relative errors add);
 *   t_LU  = th_lapack_tolerance(n, rcond) (tests/lapack_tol.h), the relative forward error of
 *           the connection coefficients Λ that differs between BLAS kernels; n and rcond come
 *           from solving the family's own system here with tw_cc3_compute, as twgen does;
 *   3·L·N·u: lifting each of the three slots through L levels by the N-tap synthesis filter
 *           (N-term sums, u = 2^-53 each term);
 *   F · M = TW_FACTOR_FLOOR · max|C_1D| · max|C_1D|: a 1D value at the noise floor may be kept
 *           on one CPU and zeroed on another, which moves a 2D value by up to the floor times
 *           the other factor.
 * With these numbers the bound is 1.4e-12 (db2) and 6.6e-12 (coif2); an AMD EPYC with OpenBLAS's
 * Haswell kernels differs from the goldens by 4e-15 and 2.2e-15.  A placement that moved the single-family case (τ ≠ 0)
 * changes values by more than 1e-4.  Byte identity is asserted only for Haar, whose system has
 * one unknown (Λ = 1 exactly) and whose lifting is scalar C code, the same on every x86-64 CPU;
 * for the others it is printed. */
static void test_single_family_unchanged(const char *family, const char *extra, const char *golden)
{
    const char *root = getenv("TW_REPO_ROOT");
    const unsigned L = 3;
    char gp[2048], np[1100];
    snprintf(gp, sizeof gp, "%s/tests/data/golden/%s", root ? root : ".", golden);
    snprintf(np, sizeof np, "%s/single.twt", g_dir);
    CHECK(th_run("%s tensor --family %s --levels %u %s --threads 1 -q -o %s", g_twgen, family, L,
                 extra, np) == 0, "twgen %s %s", family, extra);
    tw_family *f = NULL;
    tw_error err;
    tw_cc3 cc = {0};
    if (tw_family_create(family, &f, &err) != TW_OK ||
        tw_cc3_compute(tw_family_rec_lo(f), tw_family_length(f), tw_family_rec_lo(f),
                       tw_family_length(f), tw_family_rec_lo(f), tw_family_length(f), &cc,
                       &err) != TW_OK) {
        CHECK(0, "%s: connection system: %s", family, err.message);
        tw_family_destroy(f);
        return;
    }
    const double u = DBL_EPSILON / 2, t_lu = th_lapack_tolerance(cc.unknowns, cc.rcond);
    const double N = (double)tw_family_length(f);
    tw_family_destroy(f);
    tw_cc3_free(&cc);
    size_t na = 0, nb = 0;
    unsigned char *a = th_slurp(gp, &na), *b = th_slurp(np, &nb);
    CHECK(a != NULL, "golden %s missing", gp);
    int same = a && b && na == nb && !memcmp(a, b, na);
    tw_tensor *tg = NULL, *tn = NULL;
    double worst = 0.0, big = 0.0;
    size_t nz = 0;
    if (tw_tensor_open(gp, NULL, &tg, &err) == TW_OK && tw_tensor_open(np, NULL, &tn, &err) == TW_OK) {
        for (uint32_t i = 0; i < 64; i++)
            for (uint32_t j = 0; j < 64; j++)
                for (uint32_t k = 0; k < 64; k++) {
                    double x = 0, y = 0;
                    tw_tensor_get(tg, i, j, k, &x, &err);
                    tw_tensor_get(tn, i, j, k, &y, &err);
                    nz += x != 0;
                    worst = fmax(worst, fabs(x - y));
                    big = fmax(big, fabs(x));
                }
    } else {
        CHECK(0, "open %s / %s: %s", gp, np, err.message);
    }
    tw_tensor_release(tg);
    tw_tensor_release(tn);
    double tol = 2.0 * big * (t_lu + 3.0 * L * N * u) + TW_FACTOR_FLOOR * big;
    printf("single family %s %s: %zu nonzero lookups, max |C| %.3f, max |new - pre-placement| = "
           "%.1e (bound %.1e), file byte-identical: %s\n", family, extra, nz, big, worst, tol,
           same ? "yes" : "no");
    CHECK(nz > 1000 && worst <= tol, "%s: values differ from the pre-placement golden %s by %g > %g",
          family, golden, worst, tol);
    if (N == 2)
        CHECK(same, "%s: file differs from the pre-placement golden %s (Haar is exact)", family,
              golden);
    free(a);
    free(b);
}

/* ---- end to end: Σ C f g h from a file against 2D cascade quadrature ------------- */

/* Accumulates Σ C a0_i a1_j a2_k over every (i,j,k). */
typedef struct e2e_acc {
    const double *a[3]; /* basis coefficients per slot */
    double sum;         /* running sum */
} e2e_acc;

/* foreach callback of the end-to-end check. */
static int e2e_fn(void *user, uint32_t i, uint32_t j, uint32_t k, double v)
{
    e2e_acc *x = user;
    x->sum += v * x->a[0][i] * x->a[1][j] * x->a[2][k];
    return 0;
}

/* Random face functions in the span (finest coefficients), their basis coefficients by
 * tw_dwt2_forward, Σ C f g h from the file (every permutation), against the integral of the
 * three functions built from cascade samples, each slot placed at its own centroid offset
 * (separable: 1D Riemann sums, extrapolated over three grids). */
static void test_end_to_end(const char *fams, const char *f0, const char *f1, const char *f2)
{
    const unsigned L = 3, n = 1u << L;
    CHECK(th_run("%s tensor --family %s --levels 3 --materialize -q -o %s/e2e.twt", g_twgen, fams,
              g_dir) == 0, "e2e %s", fams);
    char p[1100];
    snprintf(p, sizeof p, "%s/e2e.twt", g_dir);
    tw_tensor *t = NULL;
    tw_error err;
    if (tw_tensor_open(p, NULL, &t, &err) != TW_OK) {
        CHECK(0, "open %s: %s", p, err.message);
        return;
    }
    const char *names[3] = {f0, f1, f2};
    /* single-family files carry no placement key (they are byte-identical to the files made
     * before centroid placement); mixed ones do */
    const char *pj = tw_tensor_params_json(t);
    int mixed = strcmp(f0, f1) || strcmp(f1, f2);
    CHECK(pj && (strstr(pj, "\"placement\": \"centroid\"") != NULL) == mixed,
          "%s: placement key %s expected: %s", fams, mixed ? "" : "not", pj ? pj : "(none)");
    const char *pl = tw_tensor_placement(t);
    CHECK(mixed ? (pl && !strcmp(pl, "centroid")) : !pl, "%s: tensor.placement %s", fams,
          pl ? pl : "absent");
    tw_family *f[3];
    double *fin[3], *coef[3];
    uint64_t st = th_seed() + 99;
    for (int s = 0; s < 3; s++) {
        tw_family_create(names[s], &f[s], &err);
        fin[s] = malloc(n * n * sizeof(double));
        coef[s] = malloc(n * n * sizeof(double));
        for (unsigned q = 0; q < n * n; q++) fin[s][q] = 2 * th_rand_unit(&st) - 1;
        memcpy(coef[s], fin[s], n * n * sizeof(double));
        double *wk = malloc(tw_dwt_work_size(L) * sizeof *wk);
        tw_dwt2_forward(f[s], coef[s], L, wk);
        free(wk);
    }
    /* centroid placement offsets, own formula: c = Σ k h_k / √2 − ½; slot s is shifted by
     * τ_s = c_0 − c_s rounded to 2^-10 texel */
    long k10[3];
    double cen[3];
    for (int s = 0; s < 3; s++) {
        const double *h = tw_family_rec_lo(f[s]);
        double m1 = 0.0;
        for (size_t k = 0; k < tw_family_length(f[s]); k++) m1 += (double)k * h[k];
        cen[s] = m1 / sqrt(2.0) - 0.5;
    }
    for (int s = 0; s < 3; s++) k10[s] = lround((cen[0] - cen[s]) * 1024.0);
    e2e_acc acc = {{coef[0], coef[1], coef[2]}, 0.0};
    CHECK(tw_tensor_foreach(t, NULL, TW_FOREACH_ALL, e2e_fn, &acc, &err) == TW_OK, "foreach: %s",
          err.message);
    /* the functions are products along the axes, so ∫∫ f0 f1 f2 = Σ fin0[r1][c1] fin1[r2][c2]
     * fin2[r3][c3] I(r1,r2,r3) I(c1,c2,c3) with the 1D integrals I(a,b,c) = ∫ P0[a] P1[b]
     * P2[c] du of the placed, periodized scaling functions: 1D Riemann sums on fine grids */
    double q[3];
    for (unsigned g = 0; g < 3; g++) {
        unsigned J = 12 + g;
        size_t M = (size_t)n << J, per = (size_t)1 << J;
        double *P[3];
        for (int s = 0; s < 3; s++) {
            size_t N = tw_family_length(f[s]);
            double *phi = ref_cascade(tw_family_rec_lo(f[s]), N, J);
            size_t len = (N - 1) * per + 1;
            /* P[x][m] = 2^{L/2} φ(2^L m / M − x + c_s − c_0), periodized (centroid placement:
             * only the offsets between the slots matter on the periodic face); the offset
             * −τ_s = −k10/2^10 texel is k10·2^(J−10) samples */
            long off = k10[s] * (1L << (J - 10)), Ml = (long)M;
            size_t o = (size_t)(((off % Ml) + Ml) % Ml);
            P[s] = calloc((size_t)n * M, sizeof(double));
            double amp = sqrt((double)n);
            for (unsigned x = 0; x < n; x++)
                for (size_t i = 0; i < len; i++) P[s][x * M + (x * per + i + o) % M] += amp * phi[i];
            free(phi);
        }
        double *I = calloc((size_t)n * n * n, sizeof *I);
        for (unsigned a = 0; a < n; a++)
            for (unsigned b = 0; b < n; b++)
                for (unsigned c = 0; c < n; c++) {
                    const double *x = P[0] + a * M, *y = P[1] + b * M, *z = P[2] + c * M;
                    double acc2 = 0.0;
                    for (size_t m = 0; m < M; m++) acc2 += x[m] * y[m] * z[m];
                    I[(a * n + b) * n + c] = acc2 / (double)M;
                }
        double acc2 = 0.0;
        for (unsigned r1 = 0; r1 < n; r1++)
            for (unsigned r2 = 0; r2 < n; r2++)
                for (unsigned r3 = 0; r3 < n; r3++) {
                    double iv = I[(r1 * n + r2) * n + r3];
                    if (iv == 0.0) continue;
                    for (unsigned c1 = 0; c1 < n; c1++)
                        for (unsigned c2 = 0; c2 < n; c2++) {
                            double w = iv * fin[0][r1 * n + c1] * fin[1][r2 * n + c2];
                            for (unsigned c3 = 0; c3 < n; c3++)
                                acc2 += w * fin[2][r3 * n + c3] * I[(c1 * n + c2) * n + c3];
                        }
                }
        q[g] = acc2;
        free(I);
        for (int s = 0; s < 3; s++) free(P[s]);
    }
    double r = (q[1] != q[0]) ? fmin(fabs((q[2] - q[1]) / (q[1] - q[0])), 0.9) : 0.0;
    double ref = q[2] + (q[2] - q[1]) * r / (1 - r);
    printf("end to end %s L=3: sum C f g h (file, all permutations) = %.12f, 2D cascade "
           "quadrature %.12f (separable, grids 2^-15..2^-17, steps %.1e)\n", fams, acc.sum, ref, q[2] - q[1]);
    CHECK(fabs(acc.sum - ref) < 1e-8 * fmax(1.0, fabs(ref)), "%s: sum C f g h %.15g vs %.15g",
          fams, acc.sum, ref);
    for (int s = 0; s < 3; s++) {
        free(fin[s]);
        free(coef[s]);
        tw_family_destroy(f[s]);
    }
    tw_tensor_release(t);
}

/* A custom filter file (the db2 digits) gives the same tensor values as the built-in db2. */
static void test_custom_filter(void)
{
    char p[1100];
    snprintf(p, sizeof p, "%s/my.filter", g_dir);
    FILE *fp = fopen(p, "w");
    if (!fp) {
        CHECK(0, "cannot write %s", p);
        return;
    }
    fputs("# db2 rec_lo\n0.48296291314453416\n0.83651630373780794\n0.22414386804201339\n"
          "-0.12940952255126037\n", fp);
    fclose(fp);
    CHECK(th_run("%s tensor --family %s,db2,db2 --levels 3 --materialize -q -o %s/custom.twt", g_twgen,
              p, g_dir) == 0, "custom filter run");
    CHECK(th_run("%s tensor --family db2 --levels 3 --materialize -q -o %s/builtin.twt", g_twgen, g_dir) == 0,
          "built-in run");
    tw_tensor *a = NULL, *b = NULL;
    tw_error err;
    char q[1100];
    snprintf(q, sizeof q, "%s/custom.twt", g_dir);
    CHECK(tw_tensor_open(q, NULL, &a, &err) == TW_OK, "%s", err.message);
    snprintf(q, sizeof q, "%s/builtin.twt", g_dir);
    CHECK(tw_tensor_open(q, NULL, &b, &err) == TW_OK, "%s", err.message);
    if (a && b) {
        double worst = 0.0;
        uint64_t st = 7;
        for (int n = 0; n < 5000; n++) {
            uint32_t i = (uint32_t)(th_rand_u64(&st) % 64), j = (uint32_t)(th_rand_u64(&st) % 64),
                     k = (uint32_t)(th_rand_u64(&st) % 64);
            double x = 0, y = 0;
            tw_tensor_get(a, i, j, k, &x, &err);
            tw_tensor_get(b, i, j, k, &y, &err);
            worst = fmax(worst, fabs(x - y));
        }
        CHECK(worst < 1e-12, "custom db2 filter differs from built-in db2 by %g", worst);
        CHECK(tw_tensor_is_symmetric(a), "identical filters must give full symmetry");
    }
    tw_tensor_release(a);
    tw_tensor_release(b);
}

/* Runs `twgen ARGS` in the scratch directory; returns the exit status and the first line of
 * stderr in msg[cap]. */
static int run_msg(char *msg, size_t cap, const char *args)
{
    int rc = th_run("cd %s && %s %s >/dev/null 2>%s/err.txt", g_dir, g_twgen, args, g_dir);
    char p[1100];
    snprintf(p, sizeof p, "%s/err.txt", g_dir);
    msg[0] = 0;
    FILE *fp = fopen(p, "r");
    if (fp) {
        if (!fgets(msg, (int)cap, fp)) msg[0] = 0;
        fclose(fp);
    }
    msg[strcspn(msg, "\n")] = 0;
    return rc;
}

/* An unusable family is a usage error found before anything is created: exit 2, a message
 * naming the flag and the value (never the output), no file, no --outdir folder, no manifest;
 * the same words from twgen tensor and twgen scene. */
static void test_family_checked_first(void)
{
    char list[512];
    twgen_family_builtin_list(list, sizeof list);
    /* the built-in families are PyWavelets' orthogonal ones: haar, db1-20, sym2-20, coif1-5 */
    CHECK(!strcmp(list, "haar, db1..db20, sym2..sym20, coif1..coif5"), "built-in list '%s'", list);
    char msg[1024], path[1200];
    struct stat st;
    const struct { const char *args, *flag, *value; } cases[] = {
        {"tensor --family nosuch --levels 3 -o x.twt", "--family", "nosuch"},
        {"tensor --family haar,nosuch,haar --levels 3 -o x.twt", "--family", "nosuch"},
        {"tensor --family haar,nosuch --levels 3 --outdir newdir", "--family", "nosuch"},
        {"tensor --family coif4:coif6 --levels 3 --outdir newdir", "--family", "coif6"},
        {"tensor --family db2+sym4+nosuch --levels 2:3 --outdir newdir", "--family", "nosuch"},
        {"scene m.obj -o x.twt --family-v nosuch", "--family-v", "nosuch"},
        {"scene m.obj -o x.twt --family-rho nosuch", "--family-rho", "nosuch"},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        int rc = run_msg(msg, sizeof msg, cases[c].args);
        char expect[600];
        snprintf(expect, sizeof expect, "twgen %s: %s: unknown family '%s' (built-ins: %s; or a "
                 "filter file)", cases[c].args[0] == 't' ? "tensor" : "scene", cases[c].flag,
                 cases[c].value, "haar, db1..db20, sym2..sym20, coif1..coif5");
        CHECK(rc == 2 && !strcmp(msg, expect), "'twgen %s': exit %d, message '%s' (want 2, '%s')",
              cases[c].args, rc, msg, expect);
        snprintf(path, sizeof path, "%s/x.twt", g_dir);
        CHECK(stat(path, &st) != 0, "'twgen %s' created %s", cases[c].args, path);
        snprintf(path, sizeof path, "%s/newdir", g_dir);
        CHECK(stat(path, &st) != 0, "'twgen %s' created %s", cases[c].args, path);
    }
    /* a filter file that exists but is not orthonormal: the reader's reason, exit 2 */
    th_run("printf '1\\n1\\n' > %s/bad.filter", g_dir);
    int rc = run_msg(msg, sizeof msg, "tensor --family bad.filter --levels 2 --outdir newdir");
    snprintf(path, sizeof path, "%s/newdir", g_dir);
    CHECK(rc == 2 && !strncmp(msg, "twgen tensor: --family: bad.filter", 34) && stat(path, &st) != 0,
          "bad filter file: exit %d, message '%s'", rc, msg);
}

/* Bad flags: a message naming the flag and exit status 2. */
static void test_bad_flags(void)
{
    const char *bad[] = {"tensor --family coif2 --levels 11 -o x.twt",
                         "tensor --family coif2 --levels 0 -o x.twt",
                         "tensor --family coif2 --levels 6 --eps -1 -o x.twt",
                         "tensor --family coif2 --levels 6 --eps abc -o x.twt",
                         "tensor --family coif2 --levels 6 --precision f16 -o x.twt",
                         "tensor --family coif2 --levels 6 --threads -3 -o x.twt",
                         "tensor --family coif2 --levels 6 --shard 3/3 -o x.twt",
                         "tensor --family coif2 --levels 6 --shard 1 -o x.twt",
                         "tensor --family a,b -o x.twt --levels 3",
                         "tensor --family coif2 --levels 4:6 -o x.twt",
                         "tensor --family coif2 --levels 6",
                         "tensor --levels 6 -o x.twt",
                         "tensor --family coif2 --levels 6 -o x.twt --bogus",
                         "tensor --family coif2 --levels",
                         "tensor --family coif9:coif1 --levels 3 --outdir d",
                         "merge x.twt",
                         "merge -o",
                         "merge -o out.twt --frob a.twt"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        int rc = th_run("cd %s && %s %s >/dev/null 2>%s/err.txt", g_dir, g_twgen, bad[i], g_dir);
        char p[1100], msg[1024] = "";
        snprintf(p, sizeof p, "%s/err.txt", g_dir);
        FILE *fp = fopen(p, "r");
        if (fp) {
            size_t n = fread(msg, 1, sizeof msg - 1, fp);
            msg[n] = 0;
            fclose(fp);
        }
        CHECK(rc == 2 && strlen(msg) > 10, "'twgen %s' gave exit %d, message '%s'", bad[i], rc, msg);
    }
    CHECK(th_run("%s tensor --help >/dev/null", g_twgen) == 0, "tensor --help");
    CHECK(th_run("%s merge --help >/dev/null", g_twgen) == 0, "merge --help");
}

/* Counts the entries of dir whose name contains ".tmp." (-1 if dir is unreadable). */
static int count_temps(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d) return -1;
    int n = 0;
    for (struct dirent *de; (de = readdir(d));) n += strstr(de->d_name, ".tmp.") != NULL;
    closedir(d);
    return n;
}

/* Starts twgen ARGS (NULL-terminated) with TW_ATOMIC_TEST_HOLD=hold, waits until its
 * temporary exists in dir (at most 300 s), sends sig, and returns its wait status (-1 when the
 * temporary never appeared; the child is then killed). */
static int signal_twgen(const char *dir, const char *hold, int sig, const char *const *args)
{
    char *argv[32];
    int argc = 0;
    argv[argc++] = g_twgen;
    for (; *args && argc < 31; args++) argv[argc++] = (char *)*args;
    argv[argc] = NULL;
    fflush(NULL);
    pid_t pid = fork();
    if (pid == 0) {
        /* a shell may have started this test with SIGINT ignored, which twgen would keep */
        signal(SIGINT, SIG_DFL);
        signal(SIGTERM, SIG_DFL);
        signal(SIGHUP, SIG_DFL);
        setenv("TW_ATOMIC_TEST_HOLD", hold, 1);
        execv(g_twgen, argv);
        _exit(127);
    }
    int status = -1, seen = 0;
    for (int ms = 0; ms < 300000 && !seen; ms += 5) {
        seen = count_temps(dir) > 0;
        if (!seen) {
            if (waitpid(pid, &status, WNOHANG) == pid) return -1;
            nanosleep(&(struct timespec){0, 5000000}, NULL);
        }
    }
    kill(pid, seen ? sig : SIGKILL);
    waitpid(pid, &status, 0);
    return seen ? status : -1;
}

/* twgen tensor and twgen scene, signalled while their output's temporary exists (just created,
 * or complete before its rename), end by that signal and leave neither it nor the output. */
static void test_signal_no_temporary(void)
{
    char dir[1100], out[1200], mesh[1200];
    snprintf(dir, sizeof dir, "%s/sig", g_dir);
    snprintf(mesh, sizeof mesh, "%s/sig_mesh.obj", g_dir);
    FILE *fp = fopen(mesh, "w");
    if (!fp) {
        CHECK(0, "cannot write %s", mesh);
        return;
    }
    fputs("v 0 0 0\nv 1 0 0\nv 1 0 -1\nv 0 0 -1\nv 0.5 0.5 -0.5\nf 1 2 5\nf 2 3 5\nf 3 4 5\n"
          "f 4 1 5\nf 1 4 3 2\n", fp);
    fclose(fp);
    const struct { const char *hold; int sig; int scene; } cases[] = {
        {"open", SIGTERM, 0}, {"commit", SIGINT, 0}, {"commit", SIGHUP, 0},
        {"open", SIGINT, 1}, {"commit", SIGTERM, 1},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        th_run("rm -rf %s && mkdir -p %s", dir, dir);
        snprintf(out, sizeof out, "%s/%s", dir, cases[c].scene ? "s.tws" : "t.twt");
        const char *tensor[] = {"tensor", "--family", "coif2", "--levels", "4", "-q", "-o", out, NULL};
        const char *scene[] = {"scene", mesh, "-o", out, "--res", "4", "-q", NULL};
        int st = signal_twgen(dir, cases[c].hold, cases[c].sig, cases[c].scene ? scene : tensor);
        struct stat sb;
        CHECK(st != -1 && WIFSIGNALED(st) && WTERMSIG(st) == cases[c].sig,
              "twgen %s held at %s, signal %d: status %#x (want death by that signal)",
              cases[c].scene ? "scene" : "tensor", cases[c].hold, cases[c].sig, (unsigned)st);
        CHECK(count_temps(dir) == 0 && stat(out, &sb) != 0,
              "twgen %s held at %s, signal %d: %d temporaries left, output %s",
              cases[c].scene ? "scene" : "tensor", cases[c].hold, cases[c].sig, count_temps(dir),
              stat(out, &sb) == 0 ? "present" : "absent");
    }
    th_run("rm -rf %s", dir);
}

int main(void)
{
    const char *b = getenv("B");
    snprintf(g_twgen, sizeof g_twgen, "%s/%s/twgen", getenv("TW_REPO_ROOT") ? getenv("TW_REPO_ROOT") : ".",
             b ? b : "build");
    snprintf(g_dir, sizeof g_dir, "/tmp/tw_tensor_cli.%d", (int)getpid());
    if (access(g_twgen, X_OK) != 0) {
        CHECK(0, "%s not built", g_twgen);
        return th_finish("test_tensor_cli");
    }
    th_run("rm -rf %s && mkdir -p %s", g_dir, g_dir);
    test_shards("--materialize", "f32");
    test_shards("", "f64");
    test_threads();
    test_report_and_forms();
    test_batch();
    test_custom_filter();
    test_mixed_forms("haar,coif1,coif1");
    test_mixed_forms("db2,coif1,sym4");
    test_mixed_forms("coif1,db2,coif1");
    test_end_to_end("db4", "db4", "db4", "db4");
    test_end_to_end("sym4,coif2,db4", "sym4", "coif2", "db4");
    test_single_family_unchanged("db2", "", "tensor_db2_L3_before_placement.twt");
    test_single_family_unchanged("coif2", "", "tensor_coif2_L3_before_placement.twt");
    test_single_family_unchanged("haar", "--materialize", "tensor_haar_L3_m_before_placement.twt");
    test_bad_flags();
    test_family_checked_first();
    test_signal_no_temporary();
    th_run("rm -rf %s", g_dir);
    return th_finish("test_tensor_cli");
}
