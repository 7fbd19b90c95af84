/* test_refine_cli.c — `twsolve refine` end to end on a scene baked here: a unit sphere under
 * a floating disk (self-shadowing occluder), GGX 0.3 gloss, 4 views, haar V and ρ̃ on a
 * 6 × 8 × 8 cube with reference visibility at 6 × 16 × 16.  The observations come from
 * `twsolve render --path reference --view K --noise R:SEED` (finer visibility, BRDF
 * evaluated directly — never the wavelet model's own output): per-vertex PLYs, masked by
 * render to the vertices the view's camera sees (the observation z-buffer), and images.
 * Checked:
 *   - the recovered light (Haar closed form, and the tensor path with an exact Haar tensor)
 *     re-renders the held-out view within a bound derived from the noise and the forward
 *     error of the wavelet model (computed here from two renders of the true light), a bound
 *     that least squares on all 384 coefficients (overfit) and the roots alone both miss;
 *     closed form and tensor path agree; from images, within that bound widened by the
 *     image sampling error measured here;
 *   - every refusal: exit status, message, and no output file;
 *   - --coeffs readable by twinfo (kind light, the count of --json), --trace rows = steps;
 *   - --frames 2: one light per frame, frame 1 warm-started (its first step starts from frame
 *     0's tree) and spending no more time on columns than frame 0 (one column builder). */
#include "tests/harness.h"
#include "tests/ref_mesh.h"

#include <unistd.h>

#include "io/envmap.h"
#include "solver/observe/obs_internal.h"
#include "tests/render_tensor_util.h"

static char dir[256], tw_gen[1024], tw_solve[1024], tw_info[1024];
static double g_pixel_sigma; /* mean σ render --image-noise added to views 0-2 */

enum { IMG = 192 };          /* observation image side (pixels) */
static const double NOISE = 0.01; /* relative noise of the observations (render --noise) */

/* Runs a shell command with stdout and stderr appended to the log; returns its exit status
 * (or −1). */
static int run(const char *cmd)
{
    return th_run("%.6000s >>%.256s/log.txt 2>&1", cmd, dir);
}

/* Runs a command with stdout to DIR/out.txt and stderr to DIR/err.txt; returns its exit
 * status (or −1). */
static int run_io(const char *cmd)
{
    char full[8600];
    snprintf(full, sizeof full, "%.8000s >%s/out.txt 2>%s/err.txt", cmd, dir, dir);
    int r = system(full);
    return r == -1 ? -1 : WEXITSTATUS(r);
}

/* Returns DIR/name in one of 8 rotating buffers. */
static const char *at(const char *name)
{
    static char buf[8][600];
    static int slot;
    char *p = buf[slot++ & 7];
    snprintf(p, sizeof buf[0], "%s/%s", dir, name);
    return p;
}

/* Returns 1 when path exists. */
static int exists(const char *path)
{
    return access(path, F_OK) == 0;
}

/* Writes the test mesh: a UV sphere of radius 1 (rings × segs) and, above it, a disk of
 * radius 0.9 at height 1.5, off-centre by 0.4 in x, facing down (it shadows the sphere's
 * top from most of the upper hemisphere and is itself observed). */
static void write_mesh(const char *path, int rings, int segs)
{
    th_write_sphere_disk(path, rings, segs, 16);
}

/* Writes a 64 × 32 lat-long PFM: a sky brighter towards +Y and a warm blob of peak `blob`
 * around direction (bx, by, bz) (directions by OpenEXR's lat-long axes are not needed: the
 * same file feeds the observations and the truth). */
static void write_light(const char *path, double blob, double bx, double by, double bz)
{
    FILE *fp = fopen(path, "wb");
    int w = 64, h = 32;
    fprintf(fp, "PF\n%d %d\n-1.0\n", w, h);
    for (int y = h - 1; y >= 0; y--) /* PFM rows run bottom to top */
        for (int x = 0; x < w; x++) {
            double th = M_PI * (y + 0.5) / h, ph = 2 * M_PI * (x + 0.5) / w;
            double d[3] = {sin(th) * sin(ph), cos(th), sin(th) * cos(ph)};
            double sky = 0.3 + 0.3 * fmax(d[1], 0);
            double e = (d[0] - bx) * (d[0] - bx) + (d[1] - by) * (d[1] - by) +
                       (d[2] - bz) * (d[2] - bz);
            double b = blob * exp(-e / 0.08);
            float px[3] = {(float)(sky + b), (float)(sky + 0.6 * b), (float)(1.2 * sky + 0.2 * b)};
            fwrite(px, 4, 3, fp);
        }
    fclose(fp);
}

/* Writes a IMG × IMG colour PFM of constant value 0.5 with a NaN in pixel (7, 5) green. */
static void write_nan_image(const char *path)
{
    FILE *fp = fopen(path, "wb");
    fprintf(fp, "PF\n%d %d\n-1.0\n", IMG, IMG);
    for (int i = 0; i < IMG * IMG * 3; i++) {
        float v = i == 3 * ((IMG - 1 - 5) * IMG + 7) + 1 ? NAN : 0.5f;
        fwrite(&v, 4, 1, fp);
    }
    fclose(fp);
}

/* Writes a IMG × IMG RGBA EXR of colour 0.5 and alpha 0 everywhere (every pixel masked). */
static void write_masked_exr(const char *path)
{
    float *rgb = malloc(3 * IMG * IMG * sizeof *rgb), *a = calloc(IMG * IMG, sizeof *a);
    for (int i = 0; i < 3 * IMG * IMG; i++) rgb[i] = 0.5f;
    tw_error e = {0};
    CHECK(tw_image_write_exr_rgba(path, rgb, a, IMG, IMG, TW_EXR_FLOAT, &e) == TW_OK,
          "masked EXR written: %s", e.message);
    free(rgb), free(a);
}

/* Writes a per-vertex PLY of n vertices with red green blue 0.5 and mask 0 everywhere. */
static void write_masked_ply(const char *path, size_t n)
{
    FILE *fp = fopen(path, "w");
    fprintf(fp, "ply\nformat ascii 1.0\nelement vertex %zu\nproperty float red\n"
                "property float green\nproperty float blue\nproperty uchar mask\nend_header\n", n);
    for (size_t v = 0; v < n; v++) fprintf(fp, "0.5 0.5 0.5 0\n");
    fclose(fp);
}

/* Reads red green blue of a PLY written by twsolve render --vertices (x y z red green blue
 * [mask] per vertex); returns the count. */
static size_t read_ply(const char *path, double **rgb)
{
    FILE *fp = fopen(path, "r");
    char line[512];
    size_t n = 0, props = 0;
    int in_vertex = 0;
    *rgb = NULL;
    if (!fp) return 0;
    while (fgets(line, sizeof line, fp)) {
        if (sscanf(line, "element vertex %zu", &n) == 1) in_vertex = 1;
        else if (!strncmp(line, "element", 7)) in_vertex = 0;
        else if (in_vertex && !strncmp(line, "property", 8)) props++;
        if (!strncmp(line, "end_header", 10)) break;
    }
    *rgb = calloc(3 * (n ? n : 1), sizeof **rgb);
    for (size_t v = 0; v < n && props >= 6 && props <= 8; v++) {
        double x[8];
        for (size_t k = 0; k < props; k++)
            if (fscanf(fp, "%lf", &x[k]) != 1) n = v;
        if (n == v) break;
        for (int c = 0; c < 3; c++) (*rgb)[3 * v + c] = x[3 + c];
    }
    fclose(fp);
    return n;
}

/* Returns the number after the first `key` at or after s (NAN when absent). */
static double json_num(const char *s, const char *key)
{
    const char *p = s ? strstr(s, key) : NULL;
    return p ? strtod(p + strlen(key), NULL) : NAN;
}

/* Counts the occurrences of needle in s. */
static size_t count_of(const char *s, const char *needle)
{
    size_t n = 0;
    for (const char *p = s ? strstr(s, needle) : NULL; p; p = strstr(p + 1, needle)) n++;
    return n;
}

/* Expands DIR in a template into out. */
static void expand(const char *tmpl, char *out, size_t n)
{
    size_t o = 0;
    for (const char *q = tmpl; *q && o + 300 < n; q++) {
        if (!strncmp(q, "DIR", 3)) o += (size_t)snprintf(out + o, n - o, "%s", dir), q += 2;
        else out[o++] = *q;
    }
    out[o] = 0;
}

/* Renders view `view` of DIR/s.tws under `light` by the reference path with noise into
 * image `img` (and, noise-free when noise < 0, per-vertex radiance into `ply`). */
static int render_obs(const char *light, int view, double noise, int seed, const char *img,
                      const char *ply)
{
    char cmd[4096], n[64] = "";
    if (noise >= 0) snprintf(n, sizeof n, "--noise %g:%d", noise, seed);
    snprintf(cmd, sizeof cmd, "%s render --path reference --scene %s --light %s --view %d %s "
             "--width %d --height %d --threads 2 -q %s%s %s%s", tw_solve, at("s.tws"), light,
             view, n, IMG, IMG, img ? "-o " : "", img ? img : "", ply ? "--vertices " : "",
             ply ? ply : "");
    return run(cmd);
}

/* The common flags of a refine run on the 4-view scene: views 0-2 solve, 3 is held out;
 * the inputs are the masked per-vertex observations (images m%d.exr drawn from them when
 * images = 1, images with per-pixel noise p%d.exr when images = 2). */
static void refine_cmd_obs(char *cmd, size_t n, int images, const char *extra)
{
    const char *e = images ? "exr" : "ply", *stem = images == 2 ? "p" : images ? "v" : "m";
    char o[4][64];
    for (int v = 0; v < 4; v++) snprintf(o[v], sizeof o[v], "%s%d.%s", stem, v, e);
    snprintf(cmd, n, "%s refine --scene %s %s %s,%s,%s,%s --held-out 3 --image-width %d "
             "--image-height %d --clamp-negative --threads 1 %s", tw_solve, at("s.tws"),
             images ? "--observed" : "--observed-vertices", at(o[0]), at(o[1]), at(o[2]),
             at(o[3]), IMG, IMG, extra); /* a later --threads in extra wins */
}

/* refine_cmd_obs on the per-vertex observations. */
static void refine_cmd(char *cmd, size_t n, const char *extra)
{
    refine_cmd_obs(cmd, n, 0, extra);
}

/* Returns the relative RMS error of image view 3 sampled at its visible vertices (the
 * observation reader) against the noise-free reference radiance of those vertices: what
 * reading a vertex's radiance from a Gouraud-shaded image costs (silhouette vertices take
 * the colour of the triangles beside them). */
static double image_sampling_error(tw_scene *sc)
{
    tw_obs img = {0};
    tw_obs_read_opts ro = {.width = IMG, .height = IMG, .clamp_negative = 1};
    double *ref = NULL, num = 0, den = 0;
    size_t n = read_ply(at("ref3.ply"), &ref);
    CHECK(tw_obs_read_image(sc, 3, at("v3c.exr"), &ro, &img, NULL, NULL) == TW_OK && n > 0,
          "read the clean image of view 3");
    for (size_t x = 0; x < img.count && n; x++)
        for (int c = 0; c < 3; c++) {
            double r = ref[3 * (size_t)img.vertex[x] + c], d = img.rgb[3 * x + c] - r;
            num += d * d, den += r * r;
        }
    tw_obs_free(&img);
    free(ref);
    return den > 0 ? sqrt(num / den) : 1;
}

/* Measures the floor of the held-out error: the wavelet model's forward error on view 3
 * under the true light (Haar closed form against the noise-free reference path). */
static double model_error(void)
{
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s render --path haar --scene %s --light %s --view 3 "
             "--vertices %s -q", tw_solve, at("s.tws"), at("light.pfm"), at("model3.ply"));
    CHECK(run(cmd) == 0, "render --path haar --view 3");
    CHECK(render_obs(at("light.pfm"), 3, -1, 0, NULL, at("ref3.ply")) == 0,
          "render --path reference --view 3");
    double *a = NULL, *b = NULL;
    size_t na = read_ply(at("model3.ply"), &a), nb = read_ply(at("ref3.ply"), &b);
    double num = 0, den = 0;
    for (size_t e = 0; na == nb && e < 3 * na; e++) {
        num += (a[e] - b[e]) * (a[e] - b[e]);
        den += b[e] * b[e];
    }
    free(a);
    free(b);
    CHECK(na > 0 && na == nb, "model and reference PLYs (%zu, %zu vertices)", na, nb);
    return den > 0 ? sqrt(num / den) : 1;
}

/* render --noise R:SEED: the noisy PLY minus the clean one has the standard deviation the
 * render reports (σ = R × mean radiance of the visible vertices), over the ~1,300 values of
 * the vertices; a χ² estimate of σ from n samples has relative spread 1/√(2n) ≈ 2 %, so 10 %
 * is 5 standard deviations; the same seed gives the same file. */
static void test_noise(void)
{
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s render --path reference --scene %s --light %s --view 2 "
             "--noise 0.05:3 --vertices %s --json", tw_solve, at("s.tws"), at("light.pfm"),
             at("noisy2.ply"));
    int rc = run_io(cmd);
    char *js = (char *)th_slurp(at("out.txt"), NULL);
    double sigma = json_num(js, "\"noise_sigma\": ");
    free(js);
    CHECK(rc == 0 && sigma > 0, "render --noise reports sigma %.4g", sigma);
    CHECK(render_obs(at("light.pfm"), 2, -1, 0, NULL, at("clean2.ply")) == 0, "clean view 2");
    double *a = NULL, *b = NULL;
    size_t na = read_ply(at("noisy2.ply"), &a), nb = read_ply(at("clean2.ply"), &b);
    double ss = 0;
    for (size_t e = 0; na == nb && e < 3 * na; e++) ss += (a[e] - b[e]) * (a[e] - b[e]);
    double est = na ? sqrt(ss / (3.0 * (double)na)) : 0;
    CHECK(na > 0 && na == nb && fabs(est / sigma - 1) < 0.1, "noise std %.4g vs sigma %.4g",
          est, sigma);
    free(a);
    free(b);
    snprintf(cmd, sizeof cmd, "%s render --path reference --scene %s --light %s --view 2 "
             "--noise 0.05:3 --vertices %s -q", tw_solve, at("s.tws"), at("light.pfm"),
             at("noisy2b.ply"));
    CHECK(run(cmd) == 0, "second noisy render");
    char *s1 = (char *)th_slurp(at("noisy2.ply"), NULL), *s2 = (char *)th_slurp(at("noisy2b.ply"), NULL);
    CHECK(s1 && s2 && !strcmp(s1, s2), "render --noise: the same seed gives the same file");
    free(s1), free(s2);
}

/* Reads a light coefficient file's coefficients (3·n doubles, malloc'd); returns n. */
static size_t read_coeffs(const char *path, uint32_t **idx, double **coef)
{
    tw_container *c = NULL;
    *idx = NULL, *coef = NULL;
    if (tw_container_open(path, NULL, &c, NULL) != TW_OK) return 0;
    size_t bi, bc, n = 0;
    tw_container_block_info ii, ic;
    if (tw_container_find(c, 0x0301, 0, &bi) == TW_OK &&
        tw_container_find(c, 0x0302, 0, &bc) == TW_OK &&
        tw_container_block_info_at(c, bi, &ii) == TW_OK &&
        tw_container_block_info_at(c, bc, &ic) == TW_OK && ic.count == 3 * ii.count) {
        n = (size_t)ii.count;
        *idx = malloc((n ? n : 1) * sizeof **idx);
        *coef = malloc(3 * (n ? n : 1) * sizeof **coef);
        if (tw_container_block_read(c, bi, *idx, n * sizeof **idx, NULL) != TW_OK ||
            tw_container_block_read(c, bc, *coef, 3 * n * sizeof **coef, NULL) != TW_OK)
            n = 0;
    }
    tw_container_release(c);
    return n;
}

/* Returns the relative RMS of the per-vertex radiance in PLY `a` against PLY `b` over the
 * vertices b's mask keeps (all when b has no mask); 1 when either cannot be read. */
static double ply_rel_rms(const char *a, const char *b)
{
    double *ra = NULL, *rb = NULL, num = 0, den = 0;
    size_t na = read_ply(a, &ra), nb = read_ply(b, &rb);
    FILE *fp = fopen(b, "r");
    char line[512];
    size_t props = 0;
    int masked = 0;
    while (fp && fgets(line, sizeof line, fp) && strncmp(line, "end_header", 10)) {
        if (!strncmp(line, "property", 8)) props++;
        if (strstr(line, "property uchar mask")) masked = 1;
    }
    for (size_t v = 0; fp && na == nb && v < nb; v++) {
        double x[8] = {0};
        for (size_t k = 0; k < props && k < 8; k++)
            if (fscanf(fp, "%lf", &x[k]) != 1) x[6] = 0;
        if (masked && x[6] == 0) continue;
        for (int c = 0; c < 3; c++) {
            double d = ra[3 * v + c] - rb[3 * v + c];
            num += d * d, den += rb[3 * v + c] * rb[3 * v + c];
        }
    }
    if (fp) fclose(fp);
    free(ra), free(rb);
    return na == nb && den > 0 ? sqrt(num / den) : 1;
}

/* Refines by the closed form and the tensor path, checks the held-out bound, the outputs,
 * twinfo and the trace; then the same from images. */
static void test_recovery(double floor_model, double floor_image)
{
    char cmd[8192], extra[2048];
    /* Bound.  The held-out inputs carry noise of σ = NOISE × mean radiance, at most NOISE of
     * their RMS, and the wavelet model misses the reference by floor_model (measured above)
     * even under the true light: no light re-renders view 3 better than about
     * f = sqrt(floor_model² + NOISE²).  Directions view 3 sees that views 0-2 constrain
     * less add to it; measured (rank 2.6 %, tikhonov 1.8 %, f ≈ 1.1 %), 3 f bounds a
     * well-regularised light while plain least squares on all 384 coefficients
     * (cond ≈ 4e4, 76 %) and the six face averages (roots alone) fall outside it. */
    double f = sqrt(floor_model * floor_model + NOISE * NOISE), bound = 3 * f;
    snprintf(extra, sizeof extra, "-o %s --coeffs %s --domain-image %s --truth %s --trace %s "
             "--coverage %s --json", at("haar.exr"), at("haar.twl"), at("haar_cube.exr"),
             at("light.pfm"), at("haar.csv"), at("haar_cov.exr"));
    refine_cmd(cmd, sizeof cmd, extra);
    int rc = run_io(cmd);
    char *js = (char *)th_slurp(at("out.txt"), NULL);
    CHECK(rc == 0 && js, "refine (haar closed form) ran: exit %d", rc);
    double held = json_num(js, "\"rel_rms\": ");
    CHECK(held <= bound, "haar closed form: held-out view 3 error %.4g <= %.4g (3 x sqrt(model "
          "%.4g^2 + noise %.2g^2))", held, bound, floor_model, NOISE);
    printf("held-out view 3: haar closed form %.4f (bound %.4f, model floor %.4f)\n", held,
           bound, floor_model);
    CHECK(exists(at("haar.exr")) && exists(at("haar.png")) && exists(at("haar_cube.exr")) &&
          exists(at("haar_truth.png")), "light EXR, PNG preview, domain image, truth strip");
    double ncoef = json_num(js, "\"coefficients\": ");
    size_t steps = count_of(js, "\"step\": ");
    CHECK(json_num(js, "\"light_error_level\": ") >= 0, "json reports the light error");
    /* light metrics: the probes never seen by the solve relight within 2× the held-out
     * error for Lambert and GGX 0.3 (issue 19's target; GGX 0.1 sees detail the rough
     * scene cannot reveal), and the light is not flagged as no better than black */
    double tl = json_num(js, "\"lambert\": "), tg = json_num(js, "\"ggx0.3\": ");
    double t1 = json_num(js, "\"ggx0.1\": "), lc = json_num(js, "\"light_error_coarse\": ");
    CHECK(tl >= 0 && tl <= 2 * held && tg >= 0 && tg <= 2 * held && t1 >= 0,
          "transfer lambert %.4g, ggx 0.3 %.4g (<= 2 x held-out %.4g), ggx 0.1 %.4g", tl, tg,
          held, t1);
    CHECK(lc >= 0 && lc < json_num(js, "\"light_error_level\": ") && strstr(js, "\"light_near_black\": false"),
          "coarse light error %.4g below the error at L, not near black", lc);
    printf("probes: lambert %.4f, ggx 0.3 %.4f, ggx 0.1 %.4f; light error %.3f, low-passed %.3f\n",
           tl, tg, t1, json_num(js, "\"light_error_level\": "), lc);
    /* coverage: a fraction of the sphere, its image written, and the probes over the
     * observed directions reported */
    double unob = json_num(js, "\"light_unobserved_fraction\": ");
    double tol_ = json_num(js, "\"transfer_observed\": {\"lambert\": ");
    CHECK(unob >= 0 && unob <= 1 && tol_ >= 0 && exists(at("haar_cov.exr")),
          "coverage: unobserved fraction %.4g, transfer_observed lambert %.4g, image", unob, tol_);
    printf("coverage: %.4f of the sphere unobserved; probes over the observed directions: "
           "lambert %.4f\n", unob, tol_);
    CHECK(json_num(js, "\"negative_texels\": ") == 0 && json_num(js, "\"min_texel\": ") >= 0,
          "the default light is non-negative (min texel %g)", json_num(js, "\"min_texel\": "));
    /* --trace: a header and one row per step */
    char *csv = (char *)th_slurp(at("haar.csv"), NULL);
    size_t rows = count_of(csv, "\n");
    CHECK(csv && steps > 0 && rows == steps + 1, "trace has %zu lines for %zu steps", rows,
          steps);
    free(csv);
    /* --coeffs: twinfo names the kind and the count */
    snprintf(cmd, sizeof cmd, "%s %s", tw_info, at("haar.twl"));
    rc = run_io(cmd);
    char *info = (char *)th_slurp(at("out.txt"), NULL), want[64];
    snprintf(want, sizeof want, "light:     %.0f coefficients", ncoef);
    CHECK(rc == 0 && info && strstr(info, "kind light") && strstr(info, want),
          "twinfo reads the coefficient file ('%s'): %s", want, info ? info : "");
    free(info);
    snprintf(cmd, sizeof cmd, "%s --verify -q %s", tw_info, at("haar.twl"));
    CHECK(run(cmd) == 0, "twinfo --verify accepts the coefficient file");
    free(js);

    /* the exported EXR is the light refine measured: the reference path renders it without
     * --clamp-negative (it refuses any negative pixel) on the held-out view at the error
     * refine reported.  The EXR is the domain light resampled to a 256 × 128 lat-long map
     * and back to the reference level, which blurs texel edges by about a pixel (measured:
     * 2.68 % against 2.34 %), so 1.25× the reported error bounds it, while a light off by
     * its clamped negative part (18 % against 1.1 % on the head, issue 19) fails. */
    snprintf(cmd, sizeof cmd, "%s render --path reference --scene %s --light %s --view 3 "
             "--threads 2 -q --vertices %s", tw_solve, at("s.tws"), at("haar.exr"),
             at("exr3.ply"));
    rc = run(cmd);
    double e_exr = rc == 0 ? ply_rel_rms(at("exr3.ply"), at("m3.ply")) : 1;
    CHECK(rc == 0 && e_exr <= 1.25 * held, "EXR rendered without --clamp-negative "
          "(exit %d): held-out %.4g vs refine's %.4g", rc, e_exr, held);
    printf("held-out view 3: the exported EXR through the reference path %.4f (refine %.4f)\n",
           e_exr, held);
    /* --allow-negative lets the light go below 0 (so the default's 0 is not vacuous): the
     * overfit full solve goes negative without the constraint */
    refine_cmd(cmd, sizeof cmd, "--method full --allow-negative --json");
    rc = run_io(cmd);
    js = (char *)th_slurp(at("out.txt"), NULL);
    CHECK(rc == 0 && json_num(js, "\"negative_texels\": ") > 0, "full --allow-negative: %.0f "
          "negative texels", json_num(js, "\"negative_texels\": "));
    free(js);
    /* ... and that light is far from the truth: flagged, with a warning on stderr */
    snprintf(extra, sizeof extra, "--method full --allow-negative --json --truth %s",
             at("light.pfm"));
    refine_cmd(cmd, sizeof cmd, extra);
    rc = run_io(cmd);
    js = (char *)th_slurp(at("out.txt"), NULL);
    char *er = (char *)th_slurp(at("err.txt"), NULL);
    CHECK(rc == 0 && js && strstr(js, "\"light_near_black\": true") && er &&
          strstr(er, "no better than a black map"), "full --allow-negative: light error %.3g "
          "flagged near black, warned", json_num(js, "\"light_error_level\": "));
    free(js), free(er);
    /* the roots alone relight the probes worse than the default light (the probes see it) */
    snprintf(extra, sizeof extra, "--max-coeffs 6 --json --truth %s", at("light.pfm"));
    refine_cmd(cmd, sizeof cmd, extra);
    rc = run_io(cmd);
    js = (char *)th_slurp(at("out.txt"), NULL);
    CHECK(rc == 0 && json_num(js, "\"ggx0.3\": ") > 4 * tg, "roots alone: ggx 0.3 probe %.4g "
          "> 4 x the default's %.4g", json_num(js, "\"ggx0.3\": "), tg);
    free(js);
    /* a noise sigma far below the model's error: said loudly, and the estimated sigma used */
    refine_cmd(cmd, sizeof cmd, "--method rank --noise-sigma 1e-6 --json");
    rc = run_io(cmd);
    js = (char *)th_slurp(at("out.txt"), NULL);
    er = (char *)th_slurp(at("err.txt"), NULL);
    CHECK(rc == 0 && js && strstr(js, "\"sigma_fallback\": true") && er &&
          strstr(er, "WARNING") && json_num(js, "\"sigma\": ") > 1e-4, "sigma 1e-6: warned, "
          "estimated sigma %.4g used", json_num(js, "\"sigma\": "));
    free(js), free(er);

    /* the bound discriminates: the roots alone and the overfit full solve both miss it */
    const char *worse[2] = {"--max-coeffs 6 --json", "--method full --json"};
    for (int w = 0; w < 2; w++) {
        refine_cmd(cmd, sizeof cmd, worse[w]);
        rc = run_io(cmd);
        js = (char *)th_slurp(at("out.txt"), NULL);
        double e = json_num(js, "\"rel_rms\": ");
        CHECK(rc == 0 && e > bound, "%s: held-out error %.4g above the bound %.4g", worse[w], e,
              bound);
        printf("held-out view 3: %s %.4f\n", worse[w], e);
        free(js);
    }

    /* the tensor path with an exact Haar tensor, on 2 threads, gives the same light */
    snprintf(extra, sizeof extra, "--threads 2 --tensor %s --coeffs %s --json", at("h.twt"),
             at("tens.twl"));
    refine_cmd(cmd, sizeof cmd, extra);
    rc = run_io(cmd);
    js = (char *)th_slurp(at("out.txt"), NULL);
    double held_t = json_num(js, "\"rel_rms\": ");
    CHECK(rc == 0 && held_t <= bound, "tensor path: held-out error %.4g <= %.4g", held_t, bound);
    CHECK(js && strstr(js, "\"path\": \"tensor\"") && json_num(js, "\"bytes_decoded\": ") > 0,
          "tensor path reports the bytes it decoded");
    free(js);
    uint32_t *ia, *ib;
    double *ca, *cb;
    size_t na = read_coeffs(at("haar.twl"), &ia, &ca), nb = read_coeffs(at("tens.twl"), &ib, &cb);
    /* same system to rounding (the tensor holds the Haar C_ijk exactly in float64; the
     * results do not depend on the thread count): the same kept set, coefficients equal to
     * 1e-6 of the largest */
    double worst = 0, big = 0;
    int same = na > 0 && na == nb;
    for (size_t k = 0; same && k < na; k++) {
        same = ia[k] == ib[k];
        for (int c = 0; c < 3; c++) {
            worst = fmax(worst, fabs(ca[3 * k + c] - cb[3 * k + c]));
            big = fmax(big, fabs(ca[3 * k + c]));
        }
    }
    CHECK(same && worst <= 1e-6 * big, "closed form = tensor path: %zu / %zu coefficients, max "
          "difference %.3g of %.3g", na, nb, worst, big);
    printf("held-out view 3: tensor path %.4f; closed form vs tensor max diff %.3g\n", held_t,
           worst);
    free(ia), free(ib), free(ca), free(cb);

    /* from images, one sample per vertex (--vertex-samples): the held-out view's own
     * samples are off by floor_image, so the bound widens to 3 sqrt(f² + floor_image²) */
    double bound_img = 3 * sqrt(f * f + floor_image * floor_image);
    refine_cmd_obs(cmd, sizeof cmd, 1, "--vertex-samples --json");
    rc = run_io(cmd);
    js = (char *)th_slurp(at("out.txt"), NULL);
    double held_i = json_num(js, "\"rel_rms\": ");
    CHECK(rc == 0 && held_i <= bound_img, "from images (--vertex-samples): held-out error %.4g "
          "<= %.4g (image sampling %.4g)", held_i, bound_img, floor_image);
    printf("held-out view 3 from images, --vertex-samples: %.4f (bound %.4f, image sampling "
           "error %.4f)\n", held_i, bound_img, floor_image);
    free(js);

    /* the same images (drawn from noisy vertices) as pixel rows: linear on every triangle, so
     * the pixel estimate sees next to nothing (float rounding of the image), and the solve
     * falls back to the fit's σ, saying why on stderr */
    refine_cmd_obs(cmd, sizeof cmd, 1, "--json");
    rc = run_io(cmd);
    js = (char *)th_slurp(at("out.txt"), NULL);
    er = (char *)th_slurp(at("err.txt"), NULL);
    double sp_v = json_num(js, "\"sigma_pixels\": "), su_v = json_num(js, "\"sigma\": ");
    CHECK(rc == 0 && js && strstr(js, "\"sigma_source\": \"pixels\"") && sp_v < 1e-3 * su_v &&
          strstr(js, "\"sigma_fallback\": true") && er &&
          strstr(er, "not independent per pixel"), "images from noisy vertices: pixel sigma "
          "%.3g, the fit's %.3g used, warned", sp_v, su_v);
    free(js), free(er);

    /* from images with a camera's per-pixel noise (render --image-noise NOISE), as pixel
     * rows: the light must re-render the held-out view against the clean truth within the
     * bound of the per-vertex path (3 f: the model floor and the noise's own share), and σ,
     * estimated from the pixels, must be the σ render added to within 1.5× (the issue's
     * target; the estimate's own spread over ~40k pixels is ~0.4 %) */
    snprintf(extra, sizeof extra, "--truth %s --json", at("light.pfm"));
    refine_cmd_obs(cmd, sizeof cmd, 2, extra);
    rc = run_io(cmd);
    js = (char *)th_slurp(at("out.txt"), NULL);
    double held_p = json_num(js, "\"rel_rms_vs_clean_truth\": ");
    double sig = json_num(js, "\"sigma\": ");  /* the σ the solve used: estimated here */
    CHECK(rc == 0 && held_p <= bound, "pixel rows: held-out error vs clean truth %.4g <= %.4g",
          held_p, bound);
    CHECK(js && strstr(js, "\"rows\": \"pixels\"") &&
          strstr(js, "\"rel_rms_vs\": \"held-out image\""), "pixel rows are reported as such");
    CHECK(sig > g_pixel_sigma / 1.5 && sig < 1.5 * g_pixel_sigma, "pixel rows: sigma estimated "
          "%.4g, added %.4g", sig, g_pixel_sigma);
    /* σ from the images alone (pixel_noise.c), handed to the solve: the within-triangle
     * residuals of ~40k pixels give it to ~1 % (docs/SOLVER.md), so 10 % cannot pass by luck
     * of the seed and cannot pass either if the model's error leaks in */
    double sig_px = json_num(js, "\"sigma_pixels\": ");
    CHECK(js && strstr(js, "\"sigma_source\": \"pixels\"") &&
          fabs(sig_px / g_pixel_sigma - 1) < 0.1, "pixel rows: sigma from the pixels alone "
          "%.4g, added %.4g", sig_px, g_pixel_sigma);
    printf("held-out view 3 from images with per-pixel noise: %.4f vs clean truth (vertex "
           "path bound %.4f); sigma %.4g used, %.4g from the pixels alone, %.4g added\n",
           held_p, bound, sig, sig_px, g_pixel_sigma);
    free(js);
    /* the same with --merge-triangles (an exact compression of the rows): the same bound */
    snprintf(extra, sizeof extra, "--truth %s --merge-triangles --json", at("light.pfm"));
    refine_cmd_obs(cmd, sizeof cmd, 2, extra);
    rc = run_io(cmd);
    js = (char *)th_slurp(at("out.txt"), NULL);
    double held_m = json_num(js, "\"rel_rms_vs_clean_truth\": ");
    double rows_m = json_num(js, "\"observations\": "), merged = json_num(js, "\"merged\": ");
    CHECK(rc == 0 && held_m <= bound && merged > rows_m, "--merge-triangles: held-out vs clean "
          "truth %.4g <= %.4g, %.0f rows (%.0f saved)", held_m, bound, rows_m, merged);
    /* merged rows keep i.i.d. noise of σ (an orthonormal map of the pixels' noise) and
     * their model part over the same samples: the pixel estimate still applies, with the
     * fewer noise-only dimensions left across neighbouring triangles */
    double sig_m = json_num(js, "\"sigma_pixels\": ");
    CHECK(js && strstr(js, "\"sigma_source\": \"pixels\"") &&
          fabs(sig_m / g_pixel_sigma - 1) < 0.2, "--merge-triangles: sigma from the pixels "
          "%.4g, added %.4g", sig_m, g_pixel_sigma);
    printf("held-out view 3, --merge-triangles: %.4f vs clean truth, %.0f rows, sigma from the "
           "pixels %.4g\n", held_m, rows_m, sig_m);
    free(js);
}

/* Every refusal: exit status, the message, and no output file. */
static void test_refusals(void)
{
    write_nan_image(at("nan.pfm"));
    write_masked_ply(at("masked.ply"), 2 + 15 * 28 + 17);
    write_masked_exr(at("masked.exr"));
    char obs[2048];
    snprintf(obs, sizeof obs, "--observed DIR/v0.exr,DIR/v1.exr,DIR/v2.exr,DIR/v3.exr "
             "--image-width %d --image-height %d --clamp-negative", IMG, IMG);
    struct { const char *args; int want; const char *msg; } bad[] = {
        {"--observed DIR/v0.exr,DIR/v1.exr --image-width 100 --image-height 100", 1, "v0.exr"},
        {"--observed DIR/v0.exr,DIR/v1.exr,DIR/v2.exr --image-width IMGW --image-height IMGW", 1,
         "negative"},
        {"--observed DIR/v0.exr,DIR/v1.exr --views 0,7 --image-width IMGW --image-height IMGW", 2,
         "view 7"},
        {"--observed DIR/v0.exr,DIR/nan.pfm --image-width IMGW --image-height IMGW", 1,
         "nan.pfm: pixel (x=7, y=5) channel G is NaN"},
        {"OBS --tensor DIR/c.twt", 1, "does not fit"},
        {"--observed-vertices DIR/masked.ply", 1, "every observation is masked out"},
        {"--observed DIR/masked.exr --image-width IMGW --image-height IMGW", 1,
         "every observation is masked out (no visible, unmasked pixel"},
        {"--observed DIR/v0.exr,DIR/masked.exr --held-out 1 --image-width IMGW "
         "--image-height IMGW --clamp-negative", 1, "masked.exr (held-out view 1): every"},
        {"--observed-vertices DIR/m0.ply --subpixels 2", 2, "not with --observed-vertices"},
        {"OBS --vertex-samples --background", 2, "not with --vertex-samples"},
        {"OBS --subpixels 17", 2, "--subpixels"},
        {"OBS --held-out 0,1,2,3", 2, "no view for the solve"},
        {"OBS --held-out 5", 2, "--held-out view 5"},
        {"OBS --views 0,1", 2, "4 inputs but 2 --views"},
        {"OBS --method newton", 2, "newton"},
        {"OBS --unobserved-prior half", 2, "--unobserved-prior: 'half'"},
        {"OBS --coverage DIR/nodir/cov.exr", 1, "nodir"},
        {"OBS --rank-tol -1", 2, "--rank-tol"},
        {"--observed DIR/missing.exr", 1, "missing.exr"},
        {"OBS --frames 2", 2, "--frames"},
        {"OBS -o DIR/nodir/light.exr", 1, "nodir"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
        char t1[2048], t2[2048], args[4096], cmd[8192];
        /* OBS and IMGW stand for the usual inputs and image size */
        const char *o = strstr(bad[i].args, "OBS");
        snprintf(t1, sizeof t1, "%s%s", o ? obs : "", o ? o + 3 : bad[i].args);
        char *w;
        while ((w = strstr(t1, "IMGW"))) {
            snprintf(t2, sizeof t2, "%.*s%d%s", (int)(w - t1), t1, IMG, w + 4);
            strcpy(t1, t2);
        }
        expand(t1, args, sizeof args);
        const char *outs = strstr(args, " -o ") ? "" : "-o DIR/bad.exr";
        char outx[700];
        expand(outs, outx, sizeof outx);
        snprintf(cmd, sizeof cmd, "%s refine --scene %s %s %s --coeffs %s --trace %s --json",
                 tw_solve, at("s.tws"), args, outx, at("bad.twl"), at("bad.csv"));
        int r = run_io(cmd);
        char *msg = (char *)th_slurp(at("err.txt"), NULL);
        CHECK(r == bad[i].want, "refusal %zu: exit %d, want %d (%s)", i, r, bad[i].want, args);
        CHECK(msg && strstr(msg, bad[i].msg), "refusal %zu: message names '%s': %s", i,
              bad[i].msg, msg ? msg : "");
        CHECK(!exists(at("bad.exr")) && !exists(at("bad.png")) && !exists(at("bad.twl")) &&
              !exists(at("bad.csv")), "refusal %zu: no output file", i);
        free(msg);
    }
    /* a run with nothing to write, and no tensor for a non-Haar scene: usage errors */
    char cmd[8192];
    snprintf(cmd, sizeof cmd, "%s refine --scene %s --observed %s", tw_solve, at("s.tws"),
             at("v0.exr"));
    CHECK(run_io(cmd) == 2, "refine with nothing to write: exit 2");
    snprintf(cmd, sizeof cmd, "%s refine --scene %s --observed %s --image-width %d "
             "--image-height %d --json", tw_solve, at("sc.tws"), at("v0.exr"), IMG, IMG);
    int r = run_io(cmd);
    char *msg = (char *)th_slurp(at("err.txt"), NULL);
    CHECK(r == 2 && msg && strstr(msg, "without --tensor"), "coif2 scene without --tensor: exit "
          "%d, %s", r, msg ? msg : "");
    free(msg);
}

/* A smooth light family (haar-V with coif2 ρ̃ and light, L = 3): -o reads the light as the
 * function it holds at finer levels, whose lobes go below 0 between the level-L values, so
 * the default constraint keeps that reading ≥ 0 (solver/refine/nonneg_fine.c).  The EXR
 * renders through the reference path without --clamp-negative (it refuses any negative
 * pixel) at refine's held-out error: same 1.25× bound as the Haar check above (the lat-long
 * round trip), where the level-L constraint alone re-rendered the clamped export at 5.0×
 * refine's error (2.5k bunny, 6×16×16, forest; docs/RESULTS.md).  --allow-negative shows
 * the reading does go negative here (the check is not vacuous). */
static void test_smooth_export(void)
{
    char cmd[8192];
    const char *cams = "--camera 0,0.5,4:0,0.3,0 --camera 4,0.5,0:0,0.3,0 "
                       "--camera 0,0.5,-4:0,0.3,0 --camera -2.8,2,2.8:0,0.3,0";
    snprintf(cmd, sizeof cmd, "%s scene %s --domain cube --res 8 --family-v haar --family-rho "
             "coif2 --brdf ggx:0.3 %s --rays-per-texel 4 --reference-level 5 -q -o %s", tw_gen,
             at("mesh.obj"), cams, at("sm.tws"));
    CHECK(run(cmd) == 0, "bake haar/coif2: %s", cmd);
    free(make_tensor(dir, "m.twt", "haar,coif2,coif2", 3, TW_TENSOR_SEPARABLE));
    char obs[2048] = "";
    for (int v = 0; v < 4; v++) {
        char ply[32], n[64] = "";
        snprintf(ply, sizeof ply, "sm%d.ply", v);
        if (v < 3) snprintf(n, sizeof n, "--noise %g:%d", NOISE, 40 + v);
        snprintf(cmd, sizeof cmd, "%s render --path reference --scene %s --light %s --view %d "
                 "%s --threads 2 -q --vertices %s", tw_solve, at("sm.tws"), at("light.pfm"), v,
                 n, at(ply));
        CHECK(run(cmd) == 0, "haar/coif2 observation of view %d", v);
        snprintf(obs + strlen(obs), sizeof obs - strlen(obs), "%s%s", v ? "," : "", at(ply));
    }
    for (int neg = 0; neg < 2; neg++) {
        snprintf(cmd, sizeof cmd, "%s refine --scene %s --tensor %s --observed-vertices %s "
                 "--held-out 3 --threads 1 --width 128 %s -o %s --json", tw_solve, at("sm.tws"),
                 at("m.twt"), obs, neg ? "--allow-negative" : "", at(neg ? "smn.exr" : "sm.exr"));
        int rc = run_io(cmd);
        char *js = (char *)th_slurp(at("out.txt"), NULL);
        double held = json_num(js ? strstr(js, "\"held_out\"") : NULL, "\"rel_rms\": ");
        free(js);
        CHECK(rc == 0 && held > 0, "haar/coif2 refine%s (exit %d, held-out %.4g)",
              neg ? " --allow-negative" : "", rc, held);
        snprintf(cmd, sizeof cmd, "%s render --path reference --scene %s --light %s --view 3 "
                 "--threads 2 -q --vertices %s", tw_solve, at("sm.tws"),
                 at(neg ? "smn.exr" : "sm.exr"), at("smx.ply"));
        rc = run_io(cmd);
        if (neg) {
            char *er = (char *)th_slurp(at("err.txt"), NULL);
            CHECK(rc != 0 && er && strstr(er, "negative"), "haar/coif2 --allow-negative: the "
                  "smooth reading goes below 0 (render exit %d)", rc);
            free(er);
            continue;
        }
        double e = rc == 0 ? ply_rel_rms(at("smx.ply"), at("sm3.ply")) : 1;
        CHECK(rc == 0 && e <= 1.25 * held, "haar/coif2 EXR rendered without --clamp-negative "
              "(exit %d): held-out %.4g vs refine's %.4g", rc, e, held);
        printf("haar/coif2 held-out view 3: the exported EXR %.4f, refine %.4f (%.2fx)\n", e,
               held, e / held);
    }
}

/* Two frames under two lights: one light per frame, warm start, columns reused. */
static void test_frames(void)
{
    write_light(at("light_b.pfm"), 4.0, -0.5, 0.6, 0.6);
    char lights[2][600];
    snprintf(lights[0], sizeof lights[0], "%s", at("light.pfm"));
    snprintf(lights[1], sizeof lights[1], "%s", at("light_b.pfm"));
    for (int f = 0; f < 2; f++)
        for (int v = 0; v < 3; v++) {
            char ply[64];
            snprintf(ply, sizeof ply, "f%03d_v%d.ply", f, v);
            CHECK(render_obs(lights[f], v, NOISE, 100 + 10 * f + v, NULL, at(ply)) == 0,
                  "frame %d view %d observation", f, v);
        }
    char cmd[8192];
    snprintf(cmd, sizeof cmd, "%s refine --scene %s --frames 2 --observed-vertices '%s/f%%03d_v%%d.ply' "
             "--views 0,1,2 --image-width %d --image-height %d --clamp-negative -o %s --trace %s --json "
             "--threads 1", tw_solve, at("s.tws"), dir, IMG, IMG, at("seq.exr"), at("seq.csv"));
    int rc = run_io(cmd);
    char *js = (char *)th_slurp(at("out.txt"), NULL);
    CHECK(rc == 0 && js, "refine --frames 2 ran (exit %d)", rc);
    CHECK(exists(at("seq_f000.exr")) && exists(at("seq_f001.exr")) && exists(at("seq_f001.png")),
          "one light per frame: seq_f000.exr, seq_f001.exr");
    const char *f1 = js ? strstr(js, "\"frame\": 1") : NULL;
    /* the column builder is shared: frame 0 pays for the rows (the Haar product transforms of
     * every observation, cached on first use), frame 1 only for the columns' sums over them;
     * measured 0.13 s against 0.77 s, so "not slower" holds with a 6x margin on a loaded
     * machine */
    double built0 = json_num(js, "\"columns_built\": "), built1 = json_num(f1, "\"columns_built\": ");
    double cs0 = json_num(js, "\"column_seconds\": "), cs1 = json_num(f1, "\"column_seconds\": ");
    CHECK(f1 && cs1 - cs0 <= cs0, "frame 1 spends %.3f s on columns, frame 0 %.3f s",
          cs1 - cs0, cs0);
    /* frame 1's first step offers frame 0's whole tree (the warm start) */
    double kept0 = json_num(js, "\"coefficients\": ");
    double start1 = json_num(f1 ? strstr(f1, "\"steps\": ") : NULL, "\"offered\": ");
    CHECK(f1 && kept0 > 6 && start1 >= kept0, "frame 1 starts from frame 0's tree: its first "
          "step offers %.0f, frame 0 kept %.0f", start1, kept0);
    printf("frames: first %.3f s, later %.3f s; columns built %.0f then %.0f more, in %.3f s "
           "then %.3f s\n", json_num(js, "\"first_frame_seconds\": "),
           json_num(js, "\"later_frame_seconds\": "), built0, built1 - built0, cs0, cs1 - cs0);
    char *csv = (char *)th_slurp(at("seq.csv"), NULL);
    CHECK(csv && count_of(csv, "\n") == count_of(js, "\"step\": ") + 1,
          "sequence trace: one row per step of both frames");
    free(csv);
    free(js);
}

int main(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    snprintf(tw_gen, sizeof tw_gen, "%s/%s/twgen", root ? root : ".", b ? b : "build");
    snprintf(tw_solve, sizeof tw_solve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    snprintf(tw_info, sizeof tw_info, "%s/%s/twinfo", root ? root : ".", b ? b : "build");
    snprintf(dir, sizeof dir, "/tmp/tw_test_refine_cli.%d", (int)getpid());
    mkdir(dir, 0700);
    write_mesh(at("mesh.obj"), 16, 28);
    write_light(at("light.pfm"), 3.0, 0.6, 0.7, 0.3);
    char cmd[4096];
    const char *cams = "--camera 0,0.5,4:0,0.3,0 --camera 4,0.5,0:0,0.3,0 "
                       "--camera 0,0.5,-4:0,0.3,0 --camera -2.8,2,2.8:0,0.3,0";
    snprintf(cmd, sizeof cmd, "%s scene %s --domain cube --res 8 --family-v haar --family-rho "
             "haar --brdf ggx:0.3 %s --rays-per-texel 16 --reference-level 4 -q -o %s", tw_gen,
             at("mesh.obj"), cams, at("s.tws"));
    CHECK(run(cmd) == 0, "bake: %s", cmd);
    snprintf(cmd, sizeof cmd, "%s scene %s --domain cube --res 8 --family-v coif2 --family-rho "
             "coif2 --brdf ggx:0.3 %s --rays-per-texel 4 --reference-level 0 -q -o %s", tw_gen,
             at("mesh.obj"), cams, at("sc.tws"));
    CHECK(run(cmd) == 0, "bake coif2: %s", cmd);
    free(make_tensor(dir, "h.twt", "haar", 3, TW_TENSOR_SEPARABLE));
    free(make_tensor(dir, "c.twt", "coif2", 3, TW_TENSOR_SEPARABLE));
    tw_scene *sc = NULL;
    CHECK(tw_scene_open(at("s.tws"), &sc, NULL) == TW_OK, "open the baked scene");
    for (int v = 0; v < 4 && sc; v++) {
        char img[32], ply[32];
        snprintf(img, sizeof img, "v%d.exr", v);
        snprintf(ply, sizeof ply, "m%d.ply", v);
        CHECK(render_obs(at("light.pfm"), v, NOISE, 7 + v, at(img), at(ply)) == 0,
              "observation of view %d", v);
    }
    for (int v = 0; v < 4; v++) { /* per-pixel noise; σ of the solve views averaged */
        char name[32], out[512];
        snprintf(name, sizeof name, "p%d.exr", v);
        snprintf(out, sizeof out, "%s", at(name));
        snprintf(cmd, sizeof cmd, "%s render --path reference --scene %s --light %s --view %d "
                 "--width %d --height %d --threads 2 --image-noise %g:%d -o %s --json",
                 tw_solve, at("s.tws"), at("light.pfm"), v, IMG, IMG, NOISE, 11 + v, out);
        int rc = run_io(cmd);
        char *js = (char *)th_slurp(at("out.txt"), NULL);
        double sg = json_num(js, "\"image_noise_sigma\": ");
        free(js);
        CHECK(rc == 0 && sg > 0, "image with per-pixel noise, view %d (sigma %.4g)", v, sg);
        if (v < 3) g_pixel_sigma += sg / 3;
    }
    test_noise();
    double floor_model = model_error();
    CHECK(render_obs(at("light.pfm"), 3, -1, 0, at("v3c.exr"), NULL) == 0, "clean image 3");
    double floor_image = sc ? image_sampling_error(sc) : 1;
    printf("wavelet model's forward error on view 3 (haar L=3 vs reference L=4): %.4f; image "
           "sampling error %.4f\n", floor_model, floor_image);
    test_recovery(floor_model, floor_image);
    test_refusals();
    test_smooth_export();
    test_frames();
    tw_scene_release(sc);
    snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
    if (!th_fail_count && !getenv("TW_KEEP")) system(cmd);
    else printf("kept %s for inspection\n", dir);
    return th_finish("test_refine_cli");
}
