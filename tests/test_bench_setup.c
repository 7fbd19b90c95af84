/* test_bench_setup.c — `twsolve bench-refine` and `twsolve refine` share one set-up
 * (solver/refine/setup_internal.h): the pairings refine refuses, bench-refine refuses too,
 * with the same message and no report file —
 *   - a coif2 scene with `:haar` (the closed form needs haar/haar),
 *   - a Haar scene with a coif2 tensor (the tensor does not fit the scene),
 *   - a --max-level the scene's light does not have;
 * and the observations refine drops as repeats (two views with one camera, read without
 * noise) bench-refine drops too, so both solve one system, while with noise (a second
 * capture each, which refine keeps) every observation stays.  Scenes are baked here
 * from a small sphere (4 × 4 faces: seconds). */
#include "tests/harness.h"

#include <unistd.h>

#include "tests/obj_sphere.h"
#include "tests/render_tensor_util.h"

static char dir[300], twgen[700], twsolve[700];

/* Returns DIR/name in one of 8 rotating buffers. */
static const char *at(const char *name)
{
    static char buf[8][700];
    static int k;
    char *p = buf[k++ & 7];
    snprintf(p, sizeof buf[0], "%s/%s", dir, name);
    return p;
}

/* Bakes DIR/sphere.obj as scene `name` with families fam (V and ρ̃) and the cameras cams. */
static int bake(const char *name, const char *fam, const char *cams)
{
    return th_run("%s scene %s -o %s --res 4 --reference-level 3 --rays-per-texel 4 "
                  "--brdf-samples 2 --family-v %s --family-rho %s --brdf lambert %s --seed 11 "
                  "--threads 1 -q", twgen, at("sphere.obj"), at(name), fam, fam, cams);
}

/* Runs bench-refine on run (S:T) at noise; returns its exit status, stderr in DIR/err.txt,
 * the CSV at DIR/b.csv. */
static int bench_with(const char *run, const char *noise, const char *extra)
{
    remove(at("b.csv"));
    return th_run("%s bench-refine --run %s --light %s --noise %s --methods rank --held-out "
                  "2,3 --image 64 --threads 1 --csv %s -q %s > %s 2> %s", twsolve, run,
                  at("sky.pfm"), noise, at("b.csv"), extra, at("out.txt"), at("err.txt"));
}

/* bench_with no extra flags. */
static int bench(const char *run, const char *noise)
{
    return bench_with(run, noise, "");
}

/* Returns 1 when DIR/err.txt contains s (prints it otherwise). */
static int err_has(const char *s)
{
    char *e = (char *)th_slurp(at("err.txt"), NULL);
    int ok = e && strstr(e, s);
    if (!ok) printf("  stderr: %s\n", e ? e : "(none)");
    free(e);
    return ok;
}

int main(void)
{
    const char *b = getenv("B"), *root = getenv("TW_REPO_ROOT");
    snprintf(twgen, sizeof twgen, "%s/%s/twgen", root ? root : ".", b ? b : "build");
    snprintf(twsolve, sizeof twsolve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    if (access(twgen, X_OK) || access(twsolve, X_OK)) {
        printf("SKIP: %s or %s not built\n", twgen, twsolve);
        return th_finish("test_bench_setup");
    }
    if (!th_tmp_init("tw_test_bench_setup")) return 1;
    snprintf(dir, sizeof dir, "%s", th_tmp_dir);
    FILE *fp = fopen(at("sky.pfm"), "wb");
    fprintf(fp, "PF\n32 16\n-1.0\n");
    for (int i = 0; i < 32 * 16; i++)
        for (int c = 0; c < 3; c++) {
            float v = (float)(0.5 + 0.1 * c + 0.2 * ((i / 32) & 1));
            fwrite(&v, 4, 1, fp);
        }
    fclose(fp);
    fp = fopen(at("sphere.obj"), "w"); /* a lit unit sphere: no vertex renders as 0 */
    th_obj_sphere(fp, 8, 12);
    fclose(fp);
    const char *four = "--camera 0,0.5,3:0,0,0:0,1,0:40 --camera -3,0.5,0:0,0,0:0,1,0:40 "
                       "--camera 3,0.5,0:0,0,0:0,1,0:40 --camera 0,0.5,-3:0,0,0:0,1,0:40";
    const char *twin = "--camera 0,0.5,3:0,0,0:0,1,0:40 --camera 0,0.5,3:0,0,0:0,1,0:40 "
                       "--camera 3,0.5,0:0,0,0:0,1,0:40 --camera 0,0.5,-3:0,0,0:0,1,0:40";
    int ok = bake("haar.tws", "haar", four) == 0 && bake("coif2.tws", "coif2", four) == 0 &&
             bake("twin.tws", "haar", twin) == 0;
    CHECK(ok, "scenes baked");
    if (!ok) return th_finish("test_bench_setup");
    free(make_tensor(dir, "c.twt", "coif2", 2, TW_TENSOR_SEPARABLE));

    /* the healthy pairing runs and writes its row */
    char run[800];
    snprintf(run, sizeof run, "%s:haar", at("haar.tws"));
    int rc = bench(run, "0");
    CHECK(rc == 0 && access(at("b.csv"), F_OK) == 0, "bench-refine haar:haar runs (exit %d)",
          rc);

    /* a coif2 scene with the closed form: refused as refine refuses it */
    snprintf(run, sizeof run, "%s:haar", at("coif2.tws"));
    rc = bench(run, "0");
    CHECK(rc != 0 && err_has("without --tensor only a haar/haar scene can be refined") &&
          access(at("b.csv"), F_OK) != 0, "bench-refine coif2 scene:haar refused (exit %d)", rc);
    rc = th_run("%s refine --scene %s --observed-vertices %s,%s -o %s 2> %s", twsolve,
                at("coif2.tws"), at("x.ply"), at("y.ply"), at("l.exr"), at("err.txt"));
    CHECK(rc != 0 && err_has("without --tensor only a haar/haar scene can be refined"),
          "refine refuses it with the same words (exit %d)", rc);

    /* a Haar scene with a coif2 tensor */
    snprintf(run, sizeof run, "%s:%s", at("haar.tws"), at("c.twt"));
    rc = bench(run, "0");
    CHECK(rc != 0 && err_has("does not fit") && access(at("b.csv"), F_OK) != 0,
          "bench-refine haar scene:coif2 tensor refused (exit %d)", rc);

    /* a deepest level the light lacks (4 x 4 faces, L = 2: node levels 0..1) */
    snprintf(run, sizeof run, "%s:haar", at("haar.tws"));
    rc = bench_with(run, "0", "--max-level 2");
    CHECK(rc != 0 && err_has("--max-level 2: the light of") && access(at("b.csv"), F_OK) != 0,
          "bench-refine --max-level 2 at L = 2 refused (exit %d)", rc);
    rc = th_run("%s refine --scene %s --observed-vertices %s,%s --max-level 2 -o %s 2> %s",
                twsolve, at("haar.tws"), at("x.ply"), at("y.ply"), at("l.exr"), at("err.txt"));
    CHECK(rc != 0 && err_has("--max-level 2: the light of"),
          "refine refuses it with the same words (exit %d)", rc);

    /* two views with one camera: noise-free, the repeats refine drops are dropped by the
     * bench too (its CSV's observations column); with noise (a second capture each) kept */
    snprintf(run, sizeof run, "%s:haar", at("twin.tws"));
    long full[2] = {-1, -1}, used[2] = {-1, -1};
    const char *noise[2] = {"0", "0.01"};
    for (int k = 0; k < 2; k++) {
        remove(at("b.csv"));
        rc = th_run("%s bench-refine --run %s --light %s --noise %s --methods rank --held-out "
                    "2,3 --image 64 --threads 1 --csv %s > %s 2> %s", twsolve, run,
                    at("sky.pfm"), noise[k], at("b.csv"), at("out.txt"), at("err.txt"));
        char *e = (char *)th_slurp(at("err.txt"), NULL), *c = (char *)th_slurp(at("b.csv"), NULL);
        const char *p = e ? strstr(e, "closed form)): ") : NULL;
        if (p) sscanf(p, "closed form)): %ld solve", &full[k]);
        char *row = c ? strchr(c, '\n') : NULL; /* observations: the 7th column */
        for (int f = 0; row && f < 6; f++) row = strchr(row + 1, ',');
        if (row) used[k] = strtol(row + 1, NULL, 10);
        CHECK(rc == 0 && full[k] > 0 && used[k] > 0, "bench-refine twin views at noise %s: exit "
              "%d, %ld solve observations, %ld used", noise[k], rc, full[k], used[k]);
        free(e), free(c);
    }
    CHECK(used[0] < full[0] && used[1] == full[1],
          "noise-free repeats dropped (%ld of %ld used), noisy ones kept (%ld of %ld)", used[0],
          full[0], used[1], full[1]);
    printf("twin views: noise 0 uses %ld of %ld solve observations, noise 0.01 %ld of %ld\n",
           used[0], full[0], used[1], full[1]);
    for (int v = 0; v < 2; v++)
        th_run("%s render --path reference --scene %s --light %s --view %d --vertices %s/t%d.ply"
               " -q", twsolve, at("twin.tws"), at("sky.pfm"), v, dir, v);
    rc = th_run("%s refine --scene %s --observed-vertices %s,%s --threads 1 --json > %s 2>&1",
                twsolve, at("twin.tws"), at("t0.ply"), at("t1.ply"), at("out.txt"));
    char *js = (char *)th_slurp(at("out.txt"), NULL);
    long long dup = js ? th_json_int(js, "duplicates") : -1;
    CHECK(rc == 0 && dup > 0, "refine drops repeats of the same data too (%lld)", dup);
    free(js);

    if (!getenv("TW_KEEP")) th_run("rm -rf %s", dir);
    return th_finish("test_bench_setup");
}
