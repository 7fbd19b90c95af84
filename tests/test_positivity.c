/* test_positivity.c — tw_csr_truncate_tree (solver/render/csr.c, `twsolve render --budget-tree`):
 * a rooted set of whole Haar nodes keeps a function's range.  On random piecewise-constant
 * texel data in [0, 1] (boxes and noise, two faces at L = 4) projected with tw_dwt2_project,
 * for budgets 1 … 200:
 *   - at most n entries kept, a subset of the row, sorted by index;
 *   - the reconstruction stays in [0, 1] to float rounding (1e-5: the stored values are
 *     float, each texel sums ≤ 1 + 3L terms of size ≤ 2^L·|c|);
 *   - each reconstructed texel equals the mean of the original over a dyadic square that
 *     contains it (the projection onto an adaptive partition, checked against the data
 *     directly, not against the selection), or 0 on a face nothing of which is kept;
 *   - plain top-n truncation of the same rows does ring below zero at some budget (so the
 *     range check can fail), and n = 0 keeps everything;
 *   - end to end (build/twgen, build/twsolve): a Haar-baked sphere rendered by the Haar path
 *     with --budget-v 6 --budget-rho 6 --budget-tree has no negative output (--json
 *     "budget_tree": true), where the same budgets top-n ring. */
#include "tests/harness.h"
#include "tests/obj_sphere.h"

#include "solver/render/csr_internal.h"
#include "triwave/dwt.h"
#include "triwave/family.h"

enum { L = 4, N = 16, N2 = 256, FACES = 2 };

/* Fills tex (FACES·N2) with boxes of random value in [0, 1] over a random background. */
static void make_texels(double *tex, uint64_t *st)
{
    for (int f = 0; f < FACES; f++) {
        double *t = tex + f * N2;
        for (int i = 0; i < N2; i++) t[i] = 0.2 * th_rand_unit(st);
        for (int k = 0; k < 6; k++) {
            int y0 = (int)(th_rand_unit(st) * N), x0 = (int)(th_rand_unit(st) * N);
            int h = 1 + (int)(th_rand_unit(st) * 6), w = 1 + (int)(th_rand_unit(st) * 6);
            double v = th_rand_unit(st);
            for (int y = y0; y < y0 + h && y < N; y++)
                for (int x = x0; x < x0 + w && x < N; x++) t[y * N + x] = v;
        }
    }
}

/* Reconstructs row v of c into rec (FACES·N2 texels). */
static void reconstruct(const tw_family *haar, const tw_csr *c, size_t v, double *rec, double *work)
{
    memset(rec, 0, FACES * N2 * sizeof *rec);
    for (uint64_t e = c->off[v]; e < c->off[v + 1]; e++) rec[c->idx[e]] = c->val[e];
    for (int f = 0; f < FACES; f++) tw_dwt2_reconstruct(haar, rec + f * N2, L, work);
}

/* Returns 1 when rec[t] is the mean of tex over some dyadic square containing texel t. */
static int dyadic_mean(const double *tex, int y, int x, double want)
{
    for (int s = 1; s <= N; s *= 2) {
        int y0 = y / s * s, x0 = x / s * s;
        double m = 0;
        for (int yy = y0; yy < y0 + s; yy++)
            for (int xx = x0; xx < x0 + s; xx++) m += tex[yy * N + xx];
        if (fabs(m / (s * s) - want) < 1e-5) return 1;
    }
    return 0;
}

/* twsolve render --budget-tree end to end on a Haar sphere. */
static void test_render_flag(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *bdir = getenv("B");
    char gen[1024], solve[1024];
    snprintf(gen, sizeof gen, "%s/%s/twgen", root ? root : ".", bdir ? bdir : "build");
    snprintf(solve, sizeof solve, "%s/%s/twsolve", root ? root : ".", bdir ? bdir : "build");
    if (!th_tmp_init("tw_test_positivity")) {
        CHECK(0, "scratch directory");
        return;
    }
    FILE *fp = fopen(th_tmp("sphere.obj"), "w");
    if (fp) th_obj_sphere(fp, 12, 24), fclose(fp);
    int rc = th_run("%s scene %s --domain cube --res 8 --brdf ggx:0.3 --camera 0,1,4:0,0,0 "
                    "--rays-per-texel 4 --threads 2 -q -o %s", gen, th_tmp("sphere.obj"),
                    th_tmp("s.tws"));
    CHECK(rc == 0, "bake the sphere (exit %d)", rc);
    double neg[2] = {0};
    for (int tree = 0; rc == 0 && tree < 2; tree++) {
        int r = th_run("%s render --path haar --scene %s --light %s --budget-v 6 --budget-rho 6 "
                       "%s --json -q >%s", solve, th_tmp("s.tws"),
                       th_repo("data/demo/studio_small_03_256.hdr"), tree ? "--budget-tree" : "",
                       th_tmp("r.json"));
        char *js = (char *)th_slurp(th_tmp("r.json"), NULL);
        neg[tree] = th_json_number(js, "negative_outputs");
        CHECK(r == 0 && js && strstr(js, tree ? "\"budget_tree\": true" : "\"budget_tree\": false"),
              "render %s: exit %d, budget_tree in --json", tree ? "--budget-tree" : "top-n", r);
        free(js);
    }
    printf("haar sphere, V 6 / rho 6: %.0f negative outputs top-n, %.0f with --budget-tree\n",
           neg[0], neg[1]);
    CHECK(neg[1] == 0, "--budget-tree: no negative output (%.0f)", neg[1]);
    CHECK(neg[0] > 0, "top-n at the same budget rings (%.0f): the check can fail", neg[0]);
    th_run("rm -rf %s", th_tmp_dir);
}

int main(void)
{
    uint64_t st = th_seed();
    tw_family *haar = NULL;
    tw_family_create("haar", &haar, NULL);
    enum { ROWS = 8 };
    double *tex = malloc(ROWS * FACES * N2 * sizeof *tex), work[4096], coef[N2];
    tw_csr src = {.rows = ROWS};
    src.off = malloc((ROWS + 1) * sizeof *src.off);
    src.idx = malloc(ROWS * FACES * N2 * sizeof *src.idx);
    src.val = malloc(ROWS * FACES * N2 * sizeof *src.val);
    size_t nz = 0;
    for (size_t v = 0; v < ROWS; v++) {
        make_texels(tex + v * FACES * N2, &st);
        src.off[v] = nz;
        for (int f = 0; f < FACES; f++) {
            memcpy(coef, tex + (v * FACES + f) * N2, sizeof coef);
            tw_dwt2_project(haar, coef, L, work);
            for (int b = 0; b < N2; b++)
                if (fabs(coef[b]) > 1e-12)
                    src.idx[nz] = (uint32_t)(f * N2 + b), src.val[nz++] = (float)coef[b];
        }
        src.off[v + 1] = nz;
        /* the texels the float coefficients represent: the data the checks compare with */
        double rec[FACES * N2];
        reconstruct(haar, &src, v, rec, work);
        memcpy(tex + v * FACES * N2, rec, sizeof rec);
    }
    src.off[ROWS] = nz;
    static const size_t budgets[] = {1, 2, 4, 7, 10, 25, 40, 70, 100, 200};
    double worst_topn = 0;
    for (size_t k = 0; k < sizeof budgets / sizeof *budgets; k++) {
        size_t n = budgets[k];
        tw_csr t = {0}, p = {0};
        CHECK(tw_csr_truncate_tree(&src, n, L, &t, NULL) == TW_OK, "tree truncation n %zu", n);
        CHECK(tw_csr_truncate(&src, n, &p, NULL) == TW_OK, "top-n truncation n %zu", n);
        int bad_range = 0, bad_mean = 0, bad_set = 0;
        for (size_t v = 0; v < ROWS; v++) {
            size_t m = (size_t)(t.off[v + 1] - t.off[v]);
            bad_set |= m > n;
            for (uint64_t e = t.off[v]; e < t.off[v + 1]; e++) {
                if (e > t.off[v] && t.idx[e] <= t.idx[e - 1]) bad_set = 1;
                int found = 0;
                for (uint64_t q = src.off[v]; q < src.off[v + 1]; q++)
                    found |= src.idx[q] == t.idx[e] && src.val[q] == t.val[e];
                bad_set |= !found;
            }
            double rec[FACES * N2];
            reconstruct(haar, &t, v, rec, work);
            const double *orig = tex + v * FACES * N2;
            int touched[FACES] = {0};
            for (uint64_t e = t.off[v]; e < t.off[v + 1]; e++) touched[t.idx[e] / N2] = 1;
            for (int i = 0; i < FACES * N2; i++) {
                bad_range |= rec[i] < -1e-5 || rec[i] > 1 + 1e-5;
                if (touched[i / N2]) /* a face with nothing kept reads 0 */
                    bad_mean |= !dyadic_mean(orig + (i / N2) * N2, (i % N2) / N, i % N, rec[i]);
                else
                    bad_mean |= rec[i] != 0;
            }
            reconstruct(haar, &p, v, rec, work);
            for (int i = 0; i < FACES * N2; i++) worst_topn = fmin(worst_topn, rec[i]);
        }
        CHECK(!bad_set, "n %zu: at most n entries of the row, ascending", n);
        CHECK(!bad_range, "n %zu: the tree-truncated reconstruction stays in [0, 1]", n);
        CHECK(!bad_mean, "n %zu: each texel is a dyadic square's mean of the data", n);
        tw_csr_free(&t), tw_csr_free(&p);
    }
    printf("top-n truncation of the same rows reaches %.4f (the tree truncation: >= 0)\n",
           worst_topn);
    CHECK(worst_topn < -1e-3, "top-n truncation rings below zero (%.4g): the check can fail",
          worst_topn);
    tw_csr all = {0};
    CHECK(tw_csr_truncate_tree(&src, 0, L, &all, NULL) == TW_OK && all.off[ROWS] == nz,
          "n = 0 keeps every entry (%llu of %zu)", (unsigned long long)all.off[ROWS], nz);
    tw_csr_free(&all);
    tw_csr_free(&src);
    free(tex);
    tw_family_destroy(haar);
    test_render_flag();
    return th_finish("test_positivity");
}
