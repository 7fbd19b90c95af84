/* test_compare.c — twsolve compare and solver/render/compare.c against values computed by hand.
 *
 * Images (PFM, and an RGBA EXR whose alpha masks a pixel) and ascii PLYs (uchar and float
 * colours, a mask) are written here byte by byte with known values; the expected relative
 * RMS ‖A − B‖/‖B‖, RMS, max |A − B| and max |A − B| / max |B| are worked out in the comments
 * from those values, independently of the code.  Then the refusals: another size, another
 * kind, another vertex count, lists of unequal length, every sample masked. */
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "harness.h"
#include "io/envmap.h"
#include "solver/render/compare_internal.h"

static char tw_solve[1024];

/* Writes a colour PFM of w × h pixels; rgb row 0 is the top row (PFM stores bottom first). */
static void write_pfm(const char *path, const float *rgb, int w, int h)
{
    FILE *fp = fopen(path, "wb");
    if (!fp) return;
    fprintf(fp, "PF\n%d %d\n-1.0\n", w, h);
    for (int y = h - 1; y >= 0; y--) fwrite(rgb + 3 * (size_t)y * w, sizeof(float), 3 * (size_t)w, fp);
    fclose(fp);
}

/* Writes an ascii PLY of n vertices (positions 0) with colours of type `type` and, when mask
 * is not NULL, a uchar mask. */
static void write_ply(const char *path, const char *type, const double *rgb, const int *mask,
                      int n)
{
    FILE *fp = fopen(path, "w");
    if (!fp) return;
    fprintf(fp, "ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
            "property float z\nproperty %s red\nproperty %s green\nproperty %s blue\n%s"
            "end_header\n", n, type, type, type, mask ? "property uchar mask\n" : "");
    for (int i = 0; i < n; i++) {
        fprintf(fp, "0 0 0");
        for (int c = 0; c < 3; c++)
            fprintf(fp, strcmp(type, "uchar") ? " %.17g" : " %.0f", rgb[3 * i + c]);
        if (mask) fprintf(fp, " %d", mask[i]);
        fputc('\n', fp);
    }
    fclose(fp);
}

/* Runs twsolve compare ARGS --json; returns the exit status, *out / *err the texts. */
static int compare(const char *args, char **out, char **err)
{
    int rc = th_run("%s compare --json %s >%s 2>%s", tw_solve, args, th_tmp("out.txt"),
                    th_tmp("err.txt"));
    *out = (char *)th_slurp(th_tmp("out.txt"), NULL);
    *err = (char *)th_slurp(th_tmp("err.txt"), NULL);
    return rc;
}

/* Checks the four statistics of the JSON object starting at key `at` ("views" or "all"). */
static void check_stats(const char *json, const char *at, double rel_rms, double rms,
                        double max_abs, double rel_max, long long samples, long long masked,
                        const char *what)
{
    char pat[32];
    snprintf(pat, sizeof pat, "\"%s\": ", at);
    const char *p = json ? strstr(json, pat) : NULL;
    CHECK(p != NULL, "%s: JSON has %s: %s", what, at, json ? json : "(none)");
    if (!p) return;
    /* the values are printed with 9 significant digits */
    CHECK_NEAR(th_json_number(p, "rel_rms"), rel_rms, 1e-8, "%s: rel_rms", what);
    CHECK_NEAR(th_json_number(p, "rms"), rms, 1e-8, "%s: rms", what);
    CHECK_NEAR(th_json_number(p, "max_abs"), max_abs, 1e-8, "%s: max_abs", what);
    CHECK_NEAR(th_json_number(p, "rel_max"), rel_max, 1e-8, "%s: rel_max", what);
    CHECK(th_json_int(p, "samples") == samples, "%s: samples %lld, want %lld", what,
          th_json_int(p, "samples"), samples);
    CHECK(th_json_int(p, "masked") == masked, "%s: masked %lld, want %lld", what,
          th_json_int(p, "masked"), masked);
}

int main(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    snprintf(tw_solve, sizeof tw_solve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    if (!th_tmp_init("tw_test_compare")) return fprintf(stderr, "no scratch dir\n"), 1;
    char args[4096], *out, *err;
    int rc;

    /* images, 2 × 1: A = (1,2,3) (4,5,6), B = (1,2,2) (4,4,6); d = (0,0,1) (0,1,0):
     * Σd² = 2, ΣB² = 1+4+4+16+16+36 = 77 → rel_rms = √(2/77), rms = √(2/6), max |d| = 1 at
     * pixel (0, 0) (its blue comes first), max |B| = 6 → rel_max = 1/6 */
    float a1[6] = {1, 2, 3, 4, 5, 6}, b1[6] = {1, 2, 2, 4, 4, 6};
    char pa[512], pb[512];
    snprintf(pa, sizeof pa, "%s", th_tmp("a.pfm"));
    snprintf(pb, sizeof pb, "%s", th_tmp("b.pfm"));
    write_pfm(pa, a1, 2, 1);
    write_pfm(pb, b1, 2, 1);
    snprintf(args, sizeof args, "%s %s", pa, pb);
    rc = compare(args, &out, &err);
    CHECK(rc == 0, "images: exit %d: %s", rc, err ? err : "");
    check_stats(out, "views", sqrt(2.0 / 77), sqrt(2.0 / 6), 1, 1.0 / 6, 2, 0, "images");
    check_stats(out, "all", sqrt(2.0 / 77), sqrt(2.0 / 6), 1, 1.0 / 6, 2, 0, "images, all");
    CHECK(out && strstr(out, "\"worst\": \"pixel (0, 0)\""), "worst pixel: %s", out ? out : "");
    free(out), free(err);

    /* the same with B as an RGBA EXR whose pixel 1 has alpha 0: one sample, d = (0,0,1),
     * B = (1,2,2): Σd² = 1, ΣB² = 9 → rel_rms = 1/3, rms = √(1/3), max 1, rel_max 1/2 */
    float alpha[2] = {1, 0};
    char pe[512];
    snprintf(pe, sizeof pe, "%s", th_tmp("b_alpha.exr"));
    tw_error e;
    CHECK(tw_image_write_exr_rgba(pe, b1, alpha, 2, 1, TW_EXR_FLOAT, &e) == TW_OK,
          "write the RGBA EXR: %s", e.message);
    snprintf(args, sizeof args, "%s %s", pa, pe);
    rc = compare(args, &out, &err);
    CHECK(rc == 0, "alpha: exit %d: %s", rc, err ? err : "");
    check_stats(out, "views", 1.0 / 3, sqrt(1.0 / 3), 1, 0.5, 1, 1, "alpha-masked");
    free(out), free(err);

    /* two views pooled: Σd² = 2 + 1, ΣB² = 77 + 9, 3 samples, 1 masked → rel_rms = √(3/86),
     * rms = √(3/9), max 1, max |B| = 6 → rel_max 1/6 */
    snprintf(args, sizeof args, "%s,%s %s,%s", pa, pa, pb, pe);
    rc = compare(args, &out, &err);
    CHECK(rc == 0, "two views: exit %d: %s", rc, err ? err : "");
    check_stats(out, "all", sqrt(3.0 / 86), sqrt(3.0 / 9), 1, 1.0 / 6, 3, 1, "pooled");
    free(out), free(err);

    /* PLYs: A in uchar (255 0 0) (0 255 0) (0 0 51) = (1,0,0) (0,1,0) (0,0,0.2); B in float
     * (1,0,0) (0,0.5,0) (0,0,0.1), vertex 2 masked in B: d = 0, (0,0.5,0): Σd² = 0.25,
     * ΣB² = 1.25 → rel_rms = √0.2, rms = √(0.25/6), max 0.5 at vertex 1, rel_max 0.5 */
    double ra[9] = {255, 0, 0, 0, 255, 0, 0, 0, 51}, rb[9] = {1, 0, 0, 0, 0.5, 0, 0, 0, 0.1};
    int mb[3] = {1, 1, 0};
    char qa[512], qb[512];
    snprintf(qa, sizeof qa, "%s", th_tmp("a.ply"));
    snprintf(qb, sizeof qb, "%s", th_tmp("b.ply"));
    write_ply(qa, "uchar", ra, NULL, 3);
    write_ply(qb, "float", rb, mb, 3);
    snprintf(args, sizeof args, "%s %s", qa, qb);
    rc = compare(args, &out, &err);
    CHECK(rc == 0, "PLYs: exit %d: %s", rc, err ? err : "");
    check_stats(out, "views", sqrt(0.2), sqrt(0.25 / 6), 0.5, 0.5, 2, 1, "PLYs");
    CHECK(out && strstr(out, "\"worst\": \"vertex 1\"") && strstr(out, "\"kind\": \"ply\""),
          "PLY worst vertex and kind: %s", out ? out : "");
    free(out), free(err);

    /* the text table says the same in its 'all' row */
    rc = th_run("%s compare %s %s >%s 2>&1", tw_solve, qa, qb, th_tmp("out.txt"));
    out = (char *)th_slurp(th_tmp("out.txt"), NULL);
    CHECK(rc == 0 && out && strstr(out, "\nall ") && strstr(out, "4.4721e-01"),
          "text table (rel_rms √0.2 = 4.4721e-01): %s", out ? out : "");
    free(out);

    /* refusals */
    char p12[512], q2[512];
    snprintf(p12, sizeof p12, "%s", th_tmp("c.pfm"));
    write_pfm(p12, a1, 1, 2);
    snprintf(q2, sizeof q2, "%s", th_tmp("c.ply"));
    write_ply(q2, "float", rb, NULL, 2);
    int none[3] = {0, 0, 0};
    char q0[512];
    snprintf(q0, sizeof q0, "%s", th_tmp("none.ply"));
    write_ply(q0, "float", rb, none, 3);
    struct { const char *a, *b; int want; const char *msg; } bad[] = {
        {pa, p12, 1, "is 2 x 1 pixels but"},
        {pa, qb, 1, "is an image but"},
        {qa, q2, 1, "has 3 vertices but"},
        {qa, q0, 1, "every sample is masked"},
        {pa, "", 2, "give two inputs"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
        snprintf(args, sizeof args, "%s %s", bad[i].a, bad[i].b);
        rc = compare(args, &out, &err);
        CHECK(rc == bad[i].want && err && strstr(err, bad[i].msg) && out && !*out,
              "refusal %zu: exit %d (want %d), message '%s': %s", i, rc, bad[i].want,
              bad[i].msg, err ? err : "");
        free(out), free(err);
    }
    snprintf(args, sizeof args, "%s,%s %s", pa, pa, pb);
    rc = compare(args, &out, &err);
    CHECK(rc == 2 && err && strstr(err, "A lists 2 files and B 1"), "unequal lists: exit %d: %s",
          rc, err ? err : "");
    free(out), free(err);

    /* the library: a NaN in a PLY is named */
    char qn[512];
    snprintf(qn, sizeof qn, "%s", th_tmp("nan.ply"));
    FILE *fp = fopen(qn, "w");
    if (fp) {
        fprintf(fp, "ply\nformat ascii 1.0\nelement vertex 1\nproperty float red\n"
                "property float green\nproperty float blue\nend_header\nnan 0 0\n");
        fclose(fp);
    }
    tw_compare_input in;
    tw_result r = tw_compare_load(qn, &in, &e);
    CHECK(r != TW_OK && strstr(e.message, "nan.ply"), "a NaN is refused, naming the file: %s",
          e.message);
    th_run("rm -rf %s", th_tmp_dir);
    return th_finish("test_compare");
}
