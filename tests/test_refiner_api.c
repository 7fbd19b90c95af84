/* test_refiner_api.c — the public inverse API (include/triwave/refine.h) on a scene baked
 * here: a unit sphere under a floating disk (an occluder), GGX 0.3, haar V and ρ̃ on a
 * 6 × 8 × 8 cube, reference visibility at 6 × 16 × 16, 4 views.  The observations are
 * drawn by `twsolve render --path reference` (finer visibility, BRDF evaluated directly: not
 * the wavelet model the refiner inverts) with 1 % seeded noise, as images (-o) and per-vertex
 * PLYs (--vertices).  Views 0-2 solve, view 3 is held out.  Checked:
 *   - the light recovered through the API re-renders the held-out view better than the
 *     best constant-per-face light (the 6 roots alone, the same API with max_coeffs 6), and
 *     within 5 × the observations' noise;
 *   - from image files, from RGBA arrays of the same images and from per-vertex arrays of the
 *     PLYs, the API's coefficient file is byte for byte that of `twsolve refine --coeffs` on
 *     the same inputs, its lat-long image the float EXR of refine -o, value for value, and
 *     its held-out error refine's --json figure;
 *   - the same for observations named by a transforms.json (the scene baked from its
 *     cameras), and its cameras refused for a scene of other views;
 *   - the refusals: each returns the documented code, names what was wrong, and leaves the
 *     refiner usable.
 * "Bit for bit" holds for one OpenBLAS thread count on both sides: OpenBLAS partitions its
 * blocked factorizations by thread, so 1 and 2 threads round differently (in the last bits of
 * cond, and so of the coefficients).  The program therefore runs itself with
 * OPENBLAS_NUM_THREADS=1, as scripts/run_tests.sh does, whoever starts it. */
#include "tests/harness.h"
#include "tests/ref_mesh.h"

#include <unistd.h>

#include "io/envmap.h"
#include "tests/render_tensor_util.h"
#include "triwave/refine.h"

enum { IMG = 96 };            /* observation image side (pixels) */
static char dir[256], tw_gen[1024], tw_solve[1024];

/* Returns DIR/name in one of 8 rotating buffers. */
static const char *at(const char *name)
{
    static char buf[8][700];
    static int slot;
    char *p = buf[slot++ & 7];
    snprintf(p, sizeof buf[0], "%s/%s", dir, name);
    return p;
}

/* Runs a shell command with its output appended to DIR/log.txt; returns its exit status. */
static int run(const char *cmd)
{
    return th_run("%.6000s >>%.256s/log.txt 2>&1", cmd, dir);
}

/* Writes a UV sphere of radius 1 (rings × segs) and a disk of radius 0.9 at height 1.5,
 * off-centre by 0.4 in x, facing down. */
static void write_mesh(const char *path, int rings, int segs)
{
    th_write_sphere_disk(path, rings, segs, 12);
}

/* Writes a 64 × 32 lat-long PFM: a sky brighter towards +Y and a warm blob. */
static void write_light(const char *path)
{
    FILE *fp = fopen(path, "wb");
    int w = 64, h = 32;
    fprintf(fp, "PF\n%d %d\n-1.0\n", w, h);
    for (int y = h - 1; y >= 0; y--)
        for (int x = 0; x < w; x++) {
            double th = M_PI * (y + 0.5) / h, ph = 2 * M_PI * (x + 0.5) / w;
            double d[3] = {sin(th) * sin(ph), cos(th), sin(th) * cos(ph)};
            double e = (d[0] - 0.6) * (d[0] - 0.6) + (d[1] - 0.7) * (d[1] - 0.7) +
                       (d[2] - 0.3) * (d[2] - 0.3);
            double sky = 0.3 + 0.3 * fmax(d[1], 0), b = 3.0 * exp(-e / 0.08);
            float px[3] = {(float)(sky + b), (float)(sky + 0.6 * b), (float)(1.2 * sky + 0.2 * b)};
            fwrite(px, 4, 3, fp);
        }
    fclose(fp);
}

/* Reads the RGB (and mask, 1 when absent) of the ASCII PLY `twsolve render --vertices`
 * writes (x y z red green blue [mask]) into rgb (3n floats) and mask (n bytes); returns n. */
static size_t read_ply(const char *path, float **rgb, uint8_t **mask)
{
    FILE *fp = fopen(path, "r");
    char line[512];
    size_t n = 0, props = 0;
    int in_vertex = 0;
    *rgb = NULL, *mask = NULL;
    if (!fp) return 0;
    while (fgets(line, sizeof line, fp)) {
        if (sscanf(line, "element vertex %zu", &n) == 1) in_vertex = 1;
        else if (!strncmp(line, "element", 7)) in_vertex = 0;
        else if (in_vertex && !strncmp(line, "property", 8)) props++;
        if (!strncmp(line, "end_header", 10)) break;
    }
    *rgb = calloc(3 * (n ? n : 1), sizeof **rgb);
    *mask = calloc(n ? n : 1, 1);
    for (size_t v = 0; v < n && props >= 6 && props <= 8; v++) {
        double x[8] = {0, 0, 0, 0, 0, 0, 1, 1};
        for (size_t k = 0; k < props; k++)
            if (fscanf(fp, "%lf", &x[k]) != 1) n = v;
        if (n == v) break;
        for (int c = 0; c < 3; c++) (*rgb)[3 * v + c] = (float)x[3 + c];
        (*mask)[v] = props >= 7 ? x[6] != 0 : 1;
    }
    fclose(fp);
    return n;
}

/* Reads image path into a malloc'd width × height RGBA array (alpha 1 when it has none). */
static float *read_rgba(const char *path, int *w, int *h)
{
    tw_image img;
    tw_image_read_options ro = {.keep_negative = 1};
    if (tw_image_read(path, &ro, &img, NULL) != TW_OK) return NULL;
    size_t np = (size_t)img.width * (size_t)img.height;
    float *rgba = malloc(4 * np * sizeof *rgba);
    for (size_t p = 0; rgba && p < np; p++) {
        for (int c = 0; c < 3; c++) rgba[4 * p + c] = img.rgb[3 * p + c];
        rgba[4 * p + 3] = img.alpha ? img.alpha[p] : 1.0f;
    }
    *w = img.width, *h = img.height;
    tw_image_free(&img);
    return rgba;
}

/* Returns 1 when the float EXR at path holds exactly the n/3 RGB pixels of rgb. */
static int exr_equals(const char *path, const float *rgb, size_t n)
{
    tw_image img;
    tw_image_read_options ro = {.keep_negative = 1};
    if (tw_image_read(path, &ro, &img, NULL) != TW_OK) return 0;
    size_t got = 3 * (size_t)img.width * (size_t)img.height;
    int same = got == n && !memcmp(img.rgb, rgb, n * sizeof *rgb);
    tw_image_free(&img);
    return same;
}

/* The options every run here uses (those of the refine command lines below). */
static tw_refiner_options options(void)
{
    tw_refiner_options o;
    tw_refiner_options_init(&o);
    o.image_width = o.image_height = IMG;
    o.clamp_negative = 1; /* the noise makes a few values negative */
    o.threads = 1;
    return o;
}

/* Runs `twsolve refine` on the four inputs (files named stem%d.ext; vertices: PLYs) with
 * view 3 held out, writing DIR/cli_TAG.{twl,exr} and cli_TAG_dom.exr; returns its --json
 * held-out error (NAN on failure). */
static double cli_refine(const char *stem, const char *ext, int vertices, const char *tag)
{
    char cmd[4096], out[64];
    snprintf(out, sizeof out, "cli_%s", tag);
    snprintf(cmd, sizeof cmd, "%s refine --scene %s/s.tws %s %s/%s0.%s,%s/%s1.%s,%s/%s2.%s,"
             "%s/%s3.%s --held-out 3 --image-width %d --image-height %d --clamp-negative "
             "--threads 1 --coeffs %s/%s.twl -o %s/%s.exr --domain-image %s/%s_dom.exr --json "
             "-q >%s/cli.json 2>>%s/log.txt", tw_solve, dir,
             vertices ? "--observed-vertices" : "--observed", dir, stem, ext, dir, stem, ext,
             dir, stem, ext, dir, stem, ext, IMG, IMG, dir, out, dir, out, dir, out, dir, dir);
    int rc = system(cmd);
    char *js = (char *)th_slurp(at("cli.json"), NULL);
    double rms = rc == 0 ? th_json_number(js, "rel_rms") : NAN;
    free(js);
    return rms;
}

/* Checks result res against the CLI's outputs cli_TAG.* and held-out error cli_rms. */
static void same_as_cli(const tw_refiner_result *res, const char *tag, double cli_rms)
{
    char name[64], twl[600];
    snprintf(name, sizeof name, "api_%s.twl", tag);
    snprintf(twl, sizeof twl, "%s", at(name));
    tw_error e = {0};
    CHECK(tw_refiner_result_write_light(res, twl, &e) == TW_OK, "%s: write_light: %s", tag,
          e.message);
    snprintf(name, sizeof name, "cli_%s.twl", tag);
    CHECK(th_same_file(twl, at(name)), "%s: the API's .twl is byte for byte refine --coeffs'", tag);
    size_t n = 3 * 256 * 128;
    float *ll = malloc(n * sizeof *ll);
    CHECK(tw_refiner_result_latlong(res, 256, ll, n, &e) == TW_OK, "%s: latlong: %s", tag,
          e.message);
    snprintf(name, sizeof name, "cli_%s.exr", tag);
    CHECK(exr_equals(at(name), ll, n), "%s: the API's lat-long is refine -o's EXR, bit for bit",
          tag);
    free(ll);
    int kind = 0;
    unsigned level = 0, faces = 0;
    CHECK(tw_refiner_result_domain(res, &kind, &level, &faces) == TW_OK && kind == 1 &&
          level == 3 && faces == 6, "%s: domain kind %d level %u faces %u", tag, kind, level,
          faces);
    size_t nt = 3 * 6 * 64;
    float *tex = malloc(nt * sizeof *tex);
    CHECK(tw_refiner_result_texels(res, tex, nt, &e) == TW_OK, "%s: texels: %s", tag, e.message);
    CHECK(tw_refiner_result_texels(res, tex, nt - 1, &e) == TW_ERR_RANGE, "%s: texels into a "
          "short array refused", tag);
    free(tex);
    double rms = -1;
    unsigned view = 99;
    CHECK(tw_refiner_result_heldout_count(res) == 1 &&
          tw_refiner_result_heldout(res, 0, &view, &rms) == TW_OK && view == 3,
          "%s: one held-out view, view 3 (got %u)", tag, view);
    CHECK_NEAR(rms, cli_rms, 1e-8, "%s: held-out error, API vs refine --json", tag);
}

/* Returns a refiner over DIR/s.tws with options o (NULL on failure, reported). */
static tw_refiner *open_refiner(const tw_refiner_options *o)
{
    tw_refiner *rf = NULL;
    tw_error e = {0};
    CHECK(tw_refiner_create(at("s.tws"), NULL, o, &rf, &e) == TW_OK && rf, "create: %s",
          e.message);
    return rf;
}

/* Runs rf; returns the result (NULL on failure, reported). */
static tw_refiner_result *run_refiner(tw_refiner *rf, const char *what)
{
    tw_refiner_result *res = NULL;
    tw_error e = {0};
    CHECK(rf && tw_refiner_run(rf, &res, &e) == TW_OK && res, "%s: run: %s", what, e.message);
    return res;
}

/* Returns the held-out error of res (1e9 when there is none). */
static double heldout(const tw_refiner_result *res)
{
    double rms = 1e9;
    if (tw_refiner_result_heldout(res, 0, NULL, &rms) != TW_OK) return 1e9;
    return rms;
}

/* Recovery from image files, and the same images as arrays. */
static void test_images(void)
{
    double cli_rms = cli_refine("v", "exr", 0, "img");
    CHECK(cli_rms == cli_rms, "twsolve refine on the images ran");
    tw_refiner_options o = options();
    tw_refiner *rf = open_refiner(&o);
    tw_error e = {0};
    for (unsigned v = 0; rf && v < 4; v++) {
        char name[32];
        snprintf(name, sizeof name, "v%u.exr", v);
        CHECK(tw_refiner_add_image(rf, at(name), v, v == 3, &e) == TW_OK, "add %s: %s", name,
              e.message);
    }
    tw_refiner_result *res = run_refiner(rf, "images");
    if (res) same_as_cli(res, "img", cli_rms);
    size_t steps = tw_refiner_result_step_count(res);
    tw_refiner_step st = {.size = sizeof st};
    CHECK(steps > 1 && tw_refiner_result_step(res, 0, &st) == TW_OK && st.step == 0 &&
          st.kept > 0 && tw_refiner_result_step(res, steps, &st) == TW_ERR_RANGE,
          "steps: %zu, step 0 kept %zu", steps, st.kept);
    double err = heldout(res);
    /* the roots alone: the best light constant on each face */
    tw_refiner_options o6 = o;
    o6.max_coeffs = 6;
    tw_refiner *r6 = open_refiner(&o6);
    for (unsigned v = 0; r6 && v < 4; v++) {
        char name[32];
        snprintf(name, sizeof name, "v%u.exr", v);
        tw_refiner_add_image(r6, at(name), v, v == 3, NULL);
    }
    tw_refiner_result *res6 = run_refiner(r6, "roots only");
    double err6 = heldout(res6);
    printf("held-out view 3 from images: %.4f (roots only %.4f, %zu coefficients)\n", err, err6,
           tw_refiner_result_count(res));
    CHECK(tw_refiner_result_count(res6) <= 6, "max_coeffs 6 keeps %zu",
          tw_refiner_result_count(res6));
    CHECK(err < 0.8 * err6, "the recovered light (%.4f) re-renders the held-out view better "
          "than the roots alone (%.4f)", err, err6);
    CHECK(err < 5 * 0.01 + 0.03, "held-out error %.4f within 5 x the 1 %% noise plus the "
          "image sampling allowance", err);
    tw_refiner_result_destroy(res6);
    tw_refiner_destroy(r6);
    /* the same images as RGBA arrays: the same numbers */
    tw_refiner *ra = open_refiner(&o);
    for (unsigned v = 0; ra && v < 4; v++) {
        char name[32];
        snprintf(name, sizeof name, "v%u.exr", v);
        int w = 0, h = 0;
        float *rgba = read_rgba(at(name), &w, &h);
        CHECK(rgba && tw_refiner_add_pixels(ra, v, rgba, (unsigned)w, (unsigned)h, v == 3, &e) ==
              TW_OK, "add pixels of view %u: %s", v, e.message);
        free(rgba);
    }
    tw_refiner_result *resa = run_refiner(ra, "arrays");
    if (resa) same_as_cli(resa, "img", cli_rms);
    tw_refiner_result_destroy(resa);
    tw_refiner_destroy(ra);
    tw_refiner_destroy(rf); /* the result outlives its refiner */
    CHECK(tw_refiner_result_count(res) > 6 && tw_refiner_result_indices(res) &&
          tw_refiner_result_rgb(res), "the result outlives the refiner");
    tw_refiner_result_destroy(res);
}

/* Recovery from per-vertex arrays (the PLYs' values) against refine --observed-vertices. */
static void test_vertices(void)
{
    double cli_rms = cli_refine("m", "ply", 1, "ply");
    CHECK(cli_rms == cli_rms, "twsolve refine on the PLYs ran");
    tw_refiner_options o = options();
    tw_refiner *rf = open_refiner(&o);
    tw_error e = {0};
    for (unsigned v = 0; rf && v < 4; v++) {
        char name[32];
        snprintf(name, sizeof name, "m%u.ply", v);
        float *rgb;
        uint8_t *mask;
        size_t n = read_ply(at(name), &rgb, &mask);
        CHECK(n == tw_refiner_vertex_count(rf) &&
              tw_refiner_add_vertices(rf, v, rgb, n, mask, v == 3, &e) == TW_OK,
              "add vertices of view %u (%zu): %s", v, n, e.message);
        free(rgb), free(mask);
    }
    tw_refiner_result *res = run_refiner(rf, "vertices");
    if (res) same_as_cli(res, "ply", cli_rms);
    printf("held-out view 3 from vertex arrays: %.4f\n", heldout(res));
    tw_refiner_result_destroy(res);
    tw_refiner_destroy(rf);
}

/* Observations named by a transforms.json (the scene baked from its cameras) against
 * refine --transforms. */
static void test_transforms(void)
{
    FILE *fp = fopen(at("transforms.json"), "w");
    fprintf(fp, "{\"camera_angle_x\": 0.8, \"w\": 64, \"h\": 64, \"frames\": [\n"
            " {\"file_path\": \"t0.exr\", \"transform_matrix\": [[1,0,0,0],[0,1,0,0.3],[0,0,1,4],"
            "[0,0,0,1]]},\n"
            " {\"file_path\": \"t1.exr\", \"transform_matrix\": [[0,0,1,4],[0,1,0,0.3],[-1,0,0,0],"
            "[0,0,0,1]]},\n"
            " {\"file_path\": \"t2.exr\", \"transform_matrix\": [[0,0,-1,-4],[0,1,0,0.3],[1,0,0,0],"
            "[0,0,0,1]]}]}\n");
    fclose(fp);
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s scene %s --domain cube --res 8 --family-v haar --family-rho "
             "haar --brdf ggx:0.3 --transforms %s --rays-per-texel 16 --reference-level 4 -q "
             "-o %s", tw_gen, at("mesh.obj"), at("transforms.json"), at("t.tws"));
    CHECK(run(cmd) == 0, "bake from the transforms.json: %s", cmd);
    for (int v = 0; v < 3; v++) {
        char img[32];
        snprintf(img, sizeof img, "t%d.exr", v);
        snprintf(cmd, sizeof cmd, "%s render --path reference --scene %s --light %s --view %d "
                 "--noise 0.01:%d --width 64 --height 64 --threads 2 -q -o %s", tw_solve,
                 at("t.tws"), at("light.pfm"), v, 21 + v, at(img));
        CHECK(run(cmd) == 0, "observation of view %d", v);
    }
    snprintf(cmd, sizeof cmd, "%s refine --scene %s --transforms %s --held-out 2 "
             "--clamp-negative --threads 1 --coeffs %s -q", tw_solve, at("t.tws"),
             at("transforms.json"), at("cli_tf.twl"));
    CHECK(run(cmd) == 0, "refine --transforms: %s", cmd);
    tw_refiner_options o = options();
    o.image_width = o.image_height = 64;
    tw_refiner *rf = NULL;
    tw_error e = {0};
    CHECK(tw_refiner_create(at("t.tws"), NULL, &o, &rf, &e) == TW_OK, "create: %s", e.message);
    unsigned held = 2;
    CHECK(tw_refiner_add_transforms(rf, at("transforms.json"), &held, 1, &e) == TW_OK,
          "add_transforms: %s", e.message);
    CHECK(tw_refiner_add_image(rf, at("t0.exr"), 0, 0, &e) == TW_ERR_INVALID_ARGUMENT,
          "its views are observed now");
    tw_refiner_result *res = run_refiner(rf, "transforms");
    CHECK(res && tw_refiner_result_write_light(res, at("api_tf.twl"), &e) == TW_OK,
          "write_light: %s", e.message);
    CHECK(th_same_file(at("api_tf.twl"), at("cli_tf.twl")), "transforms: the API's .twl is "
          "byte for byte refine --transforms --coeffs'");
    printf("held-out view 2 from the transforms.json: %.4f\n", heldout(res));
    tw_refiner_result_destroy(res);
    tw_refiner_destroy(rf);
    /* the same file against the 4-view scene: its cameras are not these views */
    rf = open_refiner(&o);
    CHECK(rf && tw_refiner_add_transforms(rf, at("transforms.json"), NULL, 0, &e) ==
          TW_ERR_INVALID_ARGUMENT && strstr(e.message, "is not view") &&
          tw_refiner_add_image(rf, at("v0.exr"), 0, 0, NULL) == TW_OK,
          "cameras of other views refused, nothing added: %s", e.message);
    tw_refiner_destroy(rf);
}

/* Every refusal: the code, a message naming the value, and a refiner that still works. */
static void test_refusals(void)
{
    tw_error e = {0};
    tw_refiner *rf = NULL;
    tw_refiner_options o = options();
    CHECK(tw_refiner_create(NULL, NULL, &o, &rf, &e) == TW_ERR_INVALID_ARGUMENT && !rf,
          "no scene path refused");
    CHECK(tw_refiner_create(at("missing.tws"), NULL, &o, &rf, &e) == TW_ERR_IO && !rf &&
          strstr(e.message, "missing.tws"), "a missing scene refused: %s", e.message);
    CHECK(tw_refiner_create(at("s.tws"), at("c.twt"), &o, &rf, &e) == TW_ERR_INVALID_ARGUMENT &&
          !rf && strstr(e.message, "does not fit"), "a coif2 tensor for a haar scene refused: "
          "%s", e.message);
    tw_refiner_options bad = o;
    bad.size = 8;
    CHECK(tw_refiner_create(at("s.tws"), NULL, &bad, &rf, &e) == TW_ERR_INVALID_ARGUMENT &&
          strstr(e.message, "size"), "options of another size refused: %s", e.message);
    bad = o;
    bad.method = (tw_refiner_method)42;
    CHECK(tw_refiner_create(at("s.tws"), NULL, &bad, &rf, &e) == TW_ERR_INVALID_ARGUMENT &&
          strstr(e.message, "42"), "an unknown method refused: %s", e.message);
    bad = o;
    bad.max_level = 3;
    CHECK(tw_refiner_create(at("s.tws"), NULL, &bad, &rf, &e) == TW_ERR_INVALID_ARGUMENT &&
          strstr(e.message, "max-level"), "max_level 3 at L = 3 refused: %s", e.message);
    rf = open_refiner(&o);
    if (!rf) return;
    CHECK(tw_refiner_view_count(rf) == 4, "4 views");
    CHECK(tw_refiner_add_image(rf, at("v0.exr"), 4, 0, &e) == TW_ERR_RANGE &&
          strstr(e.message, "view 4"), "view 4 of 4 refused: %s", e.message);
    CHECK(tw_refiner_add_image(rf, at("v0.exr"), 0, 0, &e) == TW_OK, "view 0 added");
    CHECK(tw_refiner_add_image(rf, at("v1.exr"), 0, 0, &e) == TW_ERR_INVALID_ARGUMENT &&
          strstr(e.message, "already"), "view 0 twice refused: %s", e.message);
    float rgb[3] = {1, 1, 1};
    CHECK(tw_refiner_add_vertices(rf, 1, rgb, 1, NULL, 0, &e) == TW_ERR_INVALID_ARGUMENT &&
          strstr(e.message, "per-vertex"), "vertices after images refused: %s", e.message);
    float *px = calloc(4 * IMG * IMG, sizeof *px);
    CHECK(tw_refiner_add_pixels(rf, 1, px, IMG, IMG - 1, 0, &e) == TW_ERR_INVALID_ARGUMENT &&
          strstr(e.message, "want"), "pixels of another size refused: %s", e.message);
    for (size_t p = 0; p < (size_t)IMG * IMG; p++) px[4 * p + 3] = 1, px[4 * p] = 0.5f;
    px[4 * (5 * IMG + 7) + 1] = NAN;
    CHECK(tw_refiner_add_pixels(rf, 1, px, IMG, IMG, 0, &e) == TW_OK, "pixels copied");
    free(px);
    tw_refiner_result *res = NULL;
    CHECK(tw_refiner_run(rf, &res, &e) == TW_ERR_CORRUPT && !res &&
          strstr(e.message, "x=7, y=5") && strstr(e.message, "NaN"),
          "a NaN pixel refused at run, naming it: %s", e.message);
    tw_refiner_destroy(rf);
    rf = open_refiner(&o);
    CHECK(tw_refiner_add_image(rf, at("v3.exr"), 3, 1, &e) == TW_OK, "held-out view added");
    CHECK(tw_refiner_run(rf, &res, &e) == TW_ERR_INVALID_ARGUMENT && !res &&
          strstr(e.message, "held out"), "only held-out views refused: %s", e.message);
    CHECK(tw_refiner_add_image(rf, at("missing.exr"), 0, 0, &e) == TW_OK, "a path is taken");
    CHECK(tw_refiner_run(rf, &res, &e) == TW_ERR_IO && strstr(e.message, "missing.exr"),
          "a missing image refused at run: %s", e.message);
    CHECK(tw_refiner_add_transforms(rf, at("none.json"), NULL, 0, &e) != TW_OK &&
          strstr(e.message, "none.json"), "a missing transforms.json refused: %s", e.message);
    tw_refiner_destroy(rf);
    tw_refiner_destroy(NULL);
    tw_refiner_result_destroy(NULL);
    CHECK(tw_refiner_result_count(NULL) == 0 && tw_refiner_result_indices(NULL) == NULL &&
          tw_refiner_result_heldout(NULL, 0, NULL, NULL) == TW_ERR_INVALID_ARGUMENT,
          "NULL results");
}

int main(int argc, char **argv)
{
    (void)argc;
    const char *nt = getenv("OPENBLAS_NUM_THREADS");
    if (!nt || strcmp(nt, "1") != 0) {   /* OpenBLAS reads it when loaded: start again */
        setenv("OPENBLAS_NUM_THREADS", "1", 1);
        execv("/proc/self/exe", argv);
        perror("test_refiner_api: execv /proc/self/exe");
        return 1;
    }
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    snprintf(tw_gen, sizeof tw_gen, "%s/%s/twgen", root ? root : ".", b ? b : "build");
    snprintf(tw_solve, sizeof tw_solve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    snprintf(dir, sizeof dir, "/tmp/tw_test_refiner_api.%d", (int)getpid());
    mkdir(dir, 0700);
    write_mesh(at("mesh.obj"), 12, 20);
    write_light(at("light.pfm"));
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s scene %s --domain cube --res 8 --family-v haar --family-rho "
             "haar --brdf ggx:0.3 --camera 0,0.5,4:0,0.3,0 --camera 4,0.5,0:0,0.3,0 "
             "--camera 0,0.5,-4:0,0.3,0 --camera -2.8,2,2.8:0,0.3,0 --rays-per-texel 16 "
             "--reference-level 4 -q -o %s", tw_gen, at("mesh.obj"), at("s.tws"));
    CHECK(run(cmd) == 0, "bake: %s", cmd);
    free(make_tensor(dir, "c.twt", "coif2", 3, TW_TENSOR_SEPARABLE));
    for (int v = 0; v < 4; v++) {
        char img[32], ply[32];
        snprintf(img, sizeof img, "v%d.exr", v);
        snprintf(ply, sizeof ply, "m%d.ply", v);
        snprintf(cmd, sizeof cmd, "%s render --path reference --scene %s --light %s --view %d "
                 "--noise 0.01:%d --width %d --height %d --threads 2 -q -o %s --vertices %s",
                 tw_solve, at("s.tws"), at("light.pfm"), v, 7 + v, IMG, IMG, at(img), at(ply));
        CHECK(run(cmd) == 0, "observation of view %d", v);
    }
    test_images();
    test_vertices();
    test_transforms();
    test_refusals();
    snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
    if (!th_fail_count && !getenv("TW_KEEP")) system(cmd);
    else printf("kept %s for inspection\n", dir);
    return th_finish("test_refiner_api");
}
