/* test_compaction.c — `twgen compaction`'s measurement against closed forms (images that are
 * a mean plus one or two basis functions, whose counts and errors are known exactly),
 * against Parseval on the built-in image, and the command's exit statuses. */
#include <sys/wait.h>

#include "harness.h"
#include "precompute/compaction/compaction_internal.h"
#include "triwave/dwt.h"

/* Writes mean + Σ amp[k]·Ψ_{b[k]} (pixel values) for family f into img (2^L × 2^L). */
static void synth(const tw_family *f, unsigned L, double mean, const size_t *b,
                  const double *amp, int count, double *img)
{
    size_t n = (size_t)1 << (2 * L);
    double *w = malloc(tw_dwt_work_size(L) * sizeof *w);
    memset(img, 0, n * sizeof *img);
    img[0] = mean;
    for (int k = 0; k < count; k++) img[b[k]] = amp[k];
    tw_dwt2_reconstruct(f, img, L, w);
    free(w);
}

/* Mean plus one or two basis functions: counts 1 / 2, zero error, exact energies; at L = 1
 * the top 1% is the mean alone, so the error is exactly 1. */
static void test_closed_forms(void)
{
    const char *fams[] = {"haar", "db4", "coif3"};
    for (int k = 0; k < 3; k++) {
        tw_family *f = NULL;
        tw_family_create(fams[k], &f, NULL);
        unsigned L = 5;
        size_t n = (size_t)1 << (2 * L);
        double *img = malloc(n * sizeof *img);
        size_t b1[1] = {37};
        double a1[1] = {0.5};
        synth(f, L, 2.0, b1, a1, 1, img);
        tw_compaction c;
        CHECK(tw_compaction_measure(f, img, L, &c) == TW_OK, "measure");
        CHECK_NEAR(c.energy, 0.25, 1e-13, "%s one function: energy", fams[k]);
        CHECK(c.need[0] == 1 && c.need[1] == 1 && c.need[2] == 1, "%s one function: need %zu "
              "%zu %zu", fams[k], c.need[0], c.need[1], c.need[2]);
        CHECK(c.err_top[0] <= 1e-12 && c.err_top[1] <= 1e-12, "%s one function: errors %g %g",
              fams[k], c.err_top[0], c.err_top[1]);
        /* amplitudes 3 and 1: 9/10 < 99% so two are needed; both fit in the top 1% */
        size_t b2[2] = {5, 1000};
        double a2[2] = {-3.0, 1.0};
        synth(f, L, 0.0, b2, a2, 2, img);
        tw_compaction_measure(f, img, L, &c);
        CHECK_NEAR(c.energy, 10.0, 1e-12, "%s two functions: energy", fams[k]);
        CHECK(c.need[0] == 2 && c.need[2] == 2, "%s two: need %zu %zu", fams[k], c.need[0],
              c.need[2]);
        /* the top 1% of 1024 is the mean + 10 details: both functions kept, no error */
        CHECK(c.err_top[0] <= 1e-12, "%s two: top-1%% error %g", fams[k], c.err_top[0]);
        free(img);
        double small[4];
        size_t bs[1] = {3};
        double as[1] = {2.0};
        synth(f, 1, 1.0, bs, as, 1, small);
        tw_compaction_measure(f, small, 1, &c);
        CHECK_NEAR(c.err_top[0], 1.0, 1e-12, "%s L=1: keeping only the mean loses all", fams[k]);
        tw_family_destroy(f);
    }
}

/* qsort comparator: descending doubles. */
static int cmp_desc(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x < y) - (x > y);
}

/* On the built-in image the pixel-domain error equals sqrt(dropped energy / energy). */
static void test_parseval(void)
{
    unsigned L = 6;
    size_t n = (size_t)1 << (2 * L);
    double *img = malloc(n * sizeof *img), *c = malloc(n * sizeof *c);
    double *w = malloc(tw_dwt_work_size(L) * sizeof *w);
    tw_compaction_test_image(img, L);
    const char *fams[] = {"haar", "db2", "coif2"};
    for (int k = 0; k < 3; k++) {
        tw_family *f = NULL;
        tw_family_create(fams[k], &f, NULL);
        tw_compaction r;
        tw_compaction_measure(f, img, L, &r);
        memcpy(c, img, n * sizeof *c);
        tw_dwt2_project(f, c, L, w);
        for (size_t i = 1; i < n; i++) c[i - 1] = c[i] * c[i];
        qsort(c, n - 1, sizeof *c, cmp_desc);
        double total = 0.0;
        for (size_t i = 0; i < n - 1; i++) total += c[i];
        CHECK_NEAR(r.energy, total, 1e-12, "%s energy", fams[k]);
        size_t keep[2] = {(size_t)ceil(0.01 * (double)n) - 1, (size_t)ceil(0.05 * (double)n) - 1};
        for (int t = 0; t < 2; t++) {
            double dropped = 0.0;
            for (size_t i = keep[t]; i < n - 1; i++) dropped += c[i];
            CHECK_NEAR(r.err_top[t], sqrt(dropped / total), 1e-9, "%s top %d", fams[k], t);
        }
        double acc = 0.0;
        size_t need = 0;
        while (acc < 0.99 * total) acc += c[need++];
        CHECK(r.need[0] == need, "%s need99 %zu want %zu", fams[k], r.need[0], need);
        CHECK(r.need[0] <= r.need[1] && r.need[1] <= r.need[2], "monotone");
        tw_family_destroy(f);
    }
    free(img);
    free(c);
    free(w);
}

/* Runs a twgen command line; returns its exit status. */
static int run(const char *args)
{
    const char *b = getenv("B");
    return th_run("%s/twgen compaction %s >/dev/null 2>&1", b ? b : "build", args);
}

/* The built-in image at L = 6 against PyWavelets' coefficients of the same formula
 * (tests/data/pywt/compaction.txt): counts within ±1 (libm vs numpy rounding at a threshold),
 * errors to 1e-9 relative. */
static void test_vs_pywt(void)
{
    const char *root = getenv("TW_REPO_ROOT");
    char path[4096];
    snprintf(path, sizeof path, "%s/tests/data/pywt/compaction.txt", root ? root : ".");
    FILE *fp = fopen(path, "r");
    CHECK(fp != NULL, "open %s", path);
    if (!fp) return;
    unsigned L = 6;
    double *img = malloc(((size_t)1 << (2 * L)) * sizeof *img);
    tw_compaction_test_image(img, L);
    char line[256], fam[32];
    int rows = 0;
    while (fgets(line, sizeof line, fp)) {
        long need[3];
        double e1, e5;
        if (line[0] == '#' ||
            sscanf(line, "%31s %ld %ld %ld %lf %lf", fam, &need[0], &need[1], &need[2], &e1,
                   &e5) != 6)
            continue;
        tw_family *f = NULL;
        tw_family_create(fam, &f, NULL);
        tw_compaction r;
        CHECK(f && tw_compaction_measure(f, img, L, &r) == TW_OK, "%s measure", fam);
        for (int k = 0; k < 3; k++)
            CHECK(labs((long)r.need[k] - need[k]) <= 1, "%s need[%d] %zu, pywt %ld", fam, k,
                  r.need[k], need[k]);
        CHECK_NEAR(r.err_top[0], e1, 1e-9, "%s top 1%% vs pywt", fam);
        CHECK_NEAR(r.err_top[1], e5, 1e-9, "%s top 5%% vs pywt", fam);
        tw_family_destroy(f);
        rows++;
    }
    fclose(fp);
    free(img);
    CHECK(rows == 8, "pywt compaction rows %d", rows);
}

/* Exit statuses: 0 ok, 1 failure (unknown family, bad input file), 2 usage. */
static void test_cli(void)
{
    CHECK(run("--level 4 --family haar,db2 -q") == 0, "ok run");
    CHECK(run("--level 4 --json -q") == 0, "json run");
    CHECK(run("--help") == 0, "--help");
    CHECK(run("--level 99") == 2, "bad level → 2");
    CHECK(run("--bogus") == 2, "unknown option → 2");
    CHECK(run("--family nosuchfamily") == 1, "unknown family → 1");
    CHECK(run("--input /nonexistent.pfm") == 1, "missing input → 1");
    FILE *fp = fopen("/tmp/tw_test_compaction.pfm", "wb");
    if (fp) {
        fputs("Pf\n4 99999999\n-1.0\n", fp); /* claims far more rows than present */
        fclose(fp);
        CHECK(run("--input /tmp/tw_test_compaction.pfm") == 1, "oversized PFM → 1");
        fp = fopen("/tmp/tw_test_compaction.pfm", "wb");
        fputs("Pf\n4 4\n-1.0\n", fp);
        float px[16];
        for (int i = 0; i < 16; i++) px[i] = (float)(i % 4);
        fwrite(px, sizeof px[0], 16, fp);
        fclose(fp);
        CHECK(run("--input /tmp/tw_test_compaction.pfm --family haar") == 0, "4x4 PFM");
        CHECK(run("--input /tmp/tw_test_compaction.pfm --envmap x.exr") == 2, "both inputs");
        fp = fopen("/tmp/tw_test_compaction.pfm", "wb");
        fputs("PF\n8 4\n-1.0\n", fp); /* a 2:1 lat-long map */
        float rgb[96];
        for (int i = 0; i < 96; i++) rgb[i] = 0.5f + 0.1f * (float)(i % 5);
        fwrite(rgb, sizeof rgb[0], 96, fp);
        fclose(fp);
        CHECK(run("--envmap /tmp/tw_test_compaction.pfm --level 3 --family db2 -q") == 0,
              "lat-long envmap");
        remove("/tmp/tw_test_compaction.pfm");
    }
}

int main(void)
{
    test_closed_forms();
    test_parseval();
    test_vs_pywt();
    test_cli();
    return th_finish("test_compaction");
}
