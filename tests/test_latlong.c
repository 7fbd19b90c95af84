/* test_latlong.c — lat-long maps in the conventions of other renderers (io/latlong.h,
 * docs/CONVENTIONS.md "Lat-long conventions of other renderers").
 *
 * The references are the renderers' own direction formulas, written out here from their
 * sources (Mitsuba 3 envmap.cpp, Blender Cycles projection.h, pbrt-v3 infinite.cpp) with
 * the frame changes the docs state, and the cube-face table of CONVENTIONS.md; none of them
 * calls the permutation code.  Checked:
 *   - a hot 2 × 2 block placed at the pixel position each convention gives an axis lands, after
 *     reading in that convention and resampling to a cube, on that axis's face (≥ 99 % of
 *     the energy), and a hot top row on +Y;
 *   - single hot pixels at seeded random positions land in the cube texel (L = 2) that
 *     contains the pixel's direction by the convention's formula (pixels whose corners
 *     straddle a texel edge are skipped);
 *   - write → read in each convention returns the map exactly (float EXR), the conversion
 *     moves the columns (blender, pbrt), and a width that is not a multiple of 4 is refused;
 *   - as a user runs them: twsolve render --latlong-convention on maps rearranged by the
 *     documented column relation gives the same vertices byte for byte, refine -o writes
 *     the rearranged light, and bad names exit 2. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "format/common/error_internal.h"
#include "io/envmap.h"
#include "io/latlong.h"
#include "solver/render/light_internal.h"
#include "tests/harness.h"
#include "tests/obj_sphere.h"

#define W 64
#define H 32

static char g_dir[256];

/* Returns DIR/name in a static buffer (eight in rotation: one call may hold several). */
static const char *at(const char *name)
{
    static char buf[8][600];
    static int k;
    k = (k + 1) % 8;
    snprintf(buf[k], sizeof buf[k], "%s/%s", g_dir, name);
    return buf[k];
}

/* Writes a w × h colour PFM (rows bottom to top on disk; rgb row 0 at the top). */
static void write_pfm(const char *path, int w, int h, const float *rgb)
{
    FILE *fp = fopen(path, "wb");
    if (!fp) return;
    fprintf(fp, "PF\n%d %d\n-1.0\n", w, h);
    for (int y = h - 1; y >= 0; y--) fwrite(rgb + 3 * (size_t)y * (size_t)w, 4, 3 * (size_t)w, fp);
    fclose(fp);
}

/* The direction (triwave's frame) that image position (s, t) ∈ [0,1]² (from the left, from
 * the top) looks at in convention c, from each renderer's own formula:
 *   openexr / Mitsuba 3: d = (sin φ sin θ, cos θ, −cos φ sin θ), φ = 2πs, θ = πt
 *     (Mitsuba's sample_direction: sphdir(θ, φ) then (d.y, d.z, −d.x));
 *   Blender (Cycles equirectangular_range_to_direction, range (−2π, π, −π, π), image v from
 *     the bottom = 1 − t): φ = π − 2πs, θ = πt, d_b = (sin θ cos φ, sin θ sin φ, cos θ) in
 *     Blender's Z-up frame, which is ours by (x, y, z) = (x_b, z_b, −y_b);
 *   pbrt-v3 (InfiniteAreaLight::Sample_Li): φ = 2πs, θ = πt, d_l as Blender's d_b, light
 *     frame → ours by Rotate -90 about X: (x, y, z) = (x_l, z_l, −y_l). */
static void conv_dir(tw_latlong_convention c, double s, double t, double d[3])
{
    double th = M_PI * t;
    if (c == TW_LATLONG_OPENEXR || c == TW_LATLONG_MITSUBA) {
        double ph = 2 * M_PI * s;
        d[0] = sin(ph) * sin(th), d[1] = cos(th), d[2] = -cos(ph) * sin(th);
        return;
    }
    double ph = c == TW_LATLONG_BLENDER ? M_PI - 2 * M_PI * s : 2 * M_PI * s;
    double z[3] = {sin(th) * cos(ph), sin(th) * sin(ph), cos(th)}; /* Z-up frame */
    d[0] = z[0], d[1] = z[2], d[2] = -z[1];
}

/* The cube face (0..5: +X −X +Y −Y +Z −Z) of d and its texel index at side n, from the
 * face table of docs/CONVENTIONS.md ("Cube map"): e.g. +X is (1, −b, a), so a = z/x,
 * b = −y/x; u = (a+1)/2 along the columns, v = (b+1)/2 along the rows. */
static size_t cube_texel(const double d[3], int n, int *face)
{
    double ax = fabs(d[0]), ay = fabs(d[1]), az = fabs(d[2]), a, b;
    int f;
    if (ax >= ay && ax >= az) {
        f = d[0] > 0 ? 0 : 1;
        a = (d[0] > 0 ? d[2] : -d[2]) / ax, b = -d[1] / ax;
    } else if (ay >= az) {
        f = d[1] > 0 ? 2 : 3;
        a = d[0] / ay, b = (d[1] > 0 ? -d[2] : d[2]) / ay;
    } else {
        f = d[2] > 0 ? 4 : 5;
        a = (d[2] > 0 ? -d[0] : d[0]) / az, b = -d[1] / az;
    }
    int col = (int)((a + 1) / 2 * n), row = (int)((b + 1) / 2 * n);
    col = col < 0 ? 0 : col >= n ? n - 1 : col;
    row = row < 0 ? 0 : row >= n ? n - 1 : row;
    if (face) *face = f;
    return (size_t)f * (size_t)(n * n) + (size_t)row * (size_t)n + (size_t)col;
}

static const tw_latlong_convention g_all[4] = {TW_LATLONG_OPENEXR, TW_LATLONG_MITSUBA,
                                               TW_LATLONG_BLENDER, TW_LATLONG_PBRT};

/* Reads `path` in convention c resampled to a cube of side 2^L; texels (3 per texel) or
 * NULL after a failed CHECK. */
static float *load_cube(const char *path, tw_latlong_convention c, unsigned L)
{
    tw_domain d;
    tw_domain_init(&d, TW_DOMAIN_CUBE, L);
    float *tex = NULL;
    tw_error err = {0};
    tw_result r = tw_light_load_texels_conv(path, &d, 0, (int)c, &tex, &err);
    CHECK(r == TW_OK, "%s (%s): %s", path, tw_latlong_convention_name(c), err.message);
    return r == TW_OK ? tex : NULL;
}

/* A hot 2 × 2 block centred on position (s, t) (s, t multiples of 1/W and 1/H) lands on the
 * face of the axis the convention puts there. */
static void test_axes(void)
{
    /* for each convention, the axis at s = 0, ¼, ½, ¾ on the equator (face numbers) */
    static const int face_at[4][4] = {
        {5, 0, 4, 1}, /* openexr: −Z +X +Z −X */
        {5, 0, 4, 1}, /* mitsuba: the same */
        {1, 5, 0, 4}, /* blender: −X −Z +X +Z (the centre column looks down +X) */
        {0, 5, 1, 4}, /* pbrt:    +X −Z −X +Z (mirrored) */
    };
    float *rgb = malloc(3 * W * H * sizeof *rgb);
    for (int ci = 0; ci < 4; ci++)
        for (int q = 0; q <= 4; q++) { /* q = 4: the top row (+Y) */
            memset(rgb, 0, 3 * W * H * sizeof *rgb);
            if (q < 4) {
                int c0 = q * W / 4;
                for (int dy = -1; dy <= 0; dy++)
                    for (int dx = -1; dx <= 0; dx++) {
                        int x = (c0 + dx + W) % W, y = H / 2 + dy;
                        for (int k = 0; k < 3; k++) rgb[3 * (y * W + x) + k] = 100;
                    }
            } else {
                for (int x = 0; x < W; x++)
                    for (int k = 0; k < 3; k++) rgb[3 * x + k] = 100;
            }
            write_pfm(at("axis.pfm"), W, H, rgb);
            float *tex = load_cube(at("axis.pfm"), g_all[ci], 3);
            if (!tex) continue;
            double sum[6] = {0}, all = 0;
            for (int t = 0; t < 6 * 64; t++) sum[t / 64] += tex[3 * t], all += tex[3 * t];
            int want = q < 4 ? face_at[ci][q] : 2;
            /* the block spans ±5.6° around the axis, well inside its face (±45°); texel
             * values are energy / Ω, so the sum over a face is dominated by it */
            CHECK(all > 0 && sum[want] >= 0.99 * all,
                  "%s: hot block at s = %d/4 %s: face %d has %.3g of %.3g", 
                  tw_latlong_convention_name(g_all[ci]), q, q < 4 ? "(equator)" : "(top row)",
                  want, sum[want], all);
            free(tex);
        }
    free(rgb);
}

/* Single hot pixels at random positions land in the texel their direction is in. */
static void test_random_pixels(uint64_t *rng)
{
    const int n = 4; /* cube L = 2 */
    float *rgb = calloc(3 * W * H, sizeof *rgb);
    for (int ci = 0; ci < 4; ci++) {
        int tested = 0;
        for (int trial = 0; trial < 200 && tested < 12; trial++) {
            *rng = *rng * 6364136223846793005ull + 1442695040888963407ull;
            int x = (int)((*rng >> 33) % W), y = 2 + (int)((*rng >> 17) % (H - 4));
            double d[3];
            conv_dir(g_all[ci], (x + 0.5) / W, (y + 0.5) / H, d);
            size_t want = cube_texel(d, n, NULL);
            int inside = 1; /* the pixel's corners must be in the same texel */
            for (int k = 0; k < 4; k++) {
                double e[3];
                conv_dir(g_all[ci], (x + (k & 1)) / (double)W, (y + (k >> 1)) / (double)H, e);
                inside &= cube_texel(e, n, NULL) == want;
            }
            if (!inside) continue;
            memset(rgb, 0, 3 * W * H * sizeof *rgb);
            for (int k = 0; k < 3; k++) rgb[3 * (y * W + x) + k] = 50;
            write_pfm(at("hot.pfm"), W, H, rgb);
            float *tex = load_cube(at("hot.pfm"), g_all[ci], 2);
            if (!tex) break;
            size_t best = 0;
            for (size_t t = 1; t < 6 * (size_t)(n * n); t++)
                if (tex[3 * t] > tex[3 * best]) best = t;
            CHECK(best == want, "%s: hot pixel (%d, %d), direction (%.3f, %.3f, %.3f): texel "
                  "%zu lit, want %zu", tw_latlong_convention_name(g_all[ci]), x, y, d[0], d[1],
                  d[2], best, want);
            free(tex);
            tested++;
        }
        CHECK(tested == 12, "%s: %d random pixels tested (want 12)",
              tw_latlong_convention_name(g_all[ci]), tested);
    }
    free(rgb);
}

/* write → read in each convention returns the map; widths not divisible by 4 refused. */
static void test_round_trip(uint64_t *rng)
{
    size_t n = 3 * W * H;
    float *orig = malloc(n * sizeof *orig), *conv = malloc(n * sizeof *conv);
    for (size_t i = 0; i < n; i++) {
        *rng = *rng * 6364136223846793005ull + 1442695040888963407ull;
        orig[i] = (float)((*rng >> 40) % 1000) / 250.0f;
    }
    for (int ci = 0; ci < 4; ci++) {
        const char *name = tw_latlong_convention_name(g_all[ci]);
        memcpy(conv, orig, n * sizeof *conv);
        tw_error err = {0};
        CHECK(tw_latlong_convert(conv, W, H, g_all[ci], 0, "mem", &err) == TW_OK, "%s: %s", name,
              err.message);
        int moved = memcmp(conv, orig, n * sizeof *conv) != 0;
        CHECK(moved == (g_all[ci] == TW_LATLONG_BLENDER || g_all[ci] == TW_LATLONG_PBRT),
              "%s: the conversion %s the columns", name, moved ? "moved" : "kept");
        CHECK(tw_image_write_exr(at("rt.exr"), conv, W, H, TW_EXR_FLOAT, TW_ENVMAP_UNKNOWN, &err) ==
              TW_OK, "%s: write: %s", name, err.message);
        tw_image img;
        tw_image_read_options opt = {.latlong_convention = (int)g_all[ci]};
        tw_result r = tw_envmap_read(at("rt.exr"), &opt, &img, &err);
        CHECK(r == TW_OK && img.layout == TW_ENVMAP_LATLONG &&
              !memcmp(img.rgb, orig, n * sizeof *orig), "%s: write -> read is not the map", name);
        if (r == TW_OK) tw_image_free(&img);
    }
    /* 68 × 34: a quarter turn is 17 columns, fine; 66 × 33 is not */
    float *odd = calloc(3 * 66 * 33, sizeof *odd);
    write_pfm(at("odd.pfm"), 66, 33, odd);
    for (int ci = 0; ci < 4; ci++) {
        tw_image img;
        tw_error err = {0};
        tw_image_read_options opt = {.latlong_convention = (int)g_all[ci]};
        tw_result r = tw_envmap_read(at("odd.pfm"), &opt, &img, &err);
        int needs4 = g_all[ci] == TW_LATLONG_BLENDER || g_all[ci] == TW_LATLONG_PBRT;
        CHECK(needs4 ? r == TW_ERR_INVALID_ARGUMENT && strstr(err.message, "multiple of 4") &&
                       strstr(err.message, "odd.pfm")
                     : r == TW_OK,
              "%s: a 66-wide map: %s", tw_latlong_convention_name(g_all[ci]), err.message);
        if (r == TW_OK) tw_image_free(&img);
    }
    free(odd);
    tw_latlong_convention c;
    CHECK(tw_latlong_convention_parse("blender", &c) == 0 && c == TW_LATLONG_BLENDER &&
          tw_latlong_convention_parse("Blender", &c) == -1 &&
          tw_latlong_convention_parse("pbrt-v4", &c) == -1, "convention names");
    free(orig);
    free(conv);
}

/* The tools: render and refine with maps rearranged by the documented column relation
 * (blender: openexr column c is column c + W/4; pbrt: column W/4 − 1 − c, mod W). */
#define RENDER "%s render --scene %s --path haar --threads 1 -q --light %s %s --vertices %s"
#define REFINE "%s refine --scene %s --observed-vertices %s --threads 1 -q --nonneg --width 64 -o %s %s"
static void test_tools(const char *twgen, const char *twsolve)
{
    FILE *fp = fopen(at("sphere.obj"), "w");
    if (!fp) return;
    th_obj_sphere(fp, 8, 12);
    fclose(fp);
    CHECK(th_run("%s scene %s --domain cube --res 4 --camera 0,0.5,4:0,0,0 --rays-per-texel 4 "
                 "--reference-level 0 --threads 1 -q -o %s", twgen, at("sphere.obj"),
                 at("s.tws")) == 0, "bake");
    float *a = malloc(3 * W * H * sizeof *a), *b = malloc(3 * W * H * sizeof *b),
          *p = malloc(3 * W * H * sizeof *p);
    for (int y = 0; y < H; y++)
        for (int x = 0; x < W; x++)
            for (int k = 0; k < 3; k++) {
                double d[3];
                conv_dir(TW_LATLONG_OPENEXR, (x + 0.5) / W, (y + 0.5) / H, d);
                float v = (float)(0.2 + exp(-4 * ((d[0] - 0.6) * (d[0] - 0.6) + (d[1] - 0.5) *
                                  (d[1] - 0.5) + (d[2] - 0.3) * (d[2] - 0.3))) * (1 + k));
                int q = W / 4;
                a[3 * (y * W + x) + k] = v;
                b[3 * (y * W + (x + q) % W) + k] = v;
                p[3 * (y * W + ((q - 1 - x) % W + W) % W) + k] = v;
            }
    write_pfm(at("a.pfm"), W, H, a);
    write_pfm(at("b.pfm"), W, H, b);
    write_pfm(at("p.pfm"), W, H, p);
    CHECK(th_run(RENDER, twsolve, at("s.tws"), at("a.pfm"), "", at("a.ply")) == 0, "render openexr");
    CHECK(th_run(RENDER, twsolve, at("s.tws"), at("b.pfm"), "--latlong-convention blender",
                 at("b.ply")) == 0, "render blender");
    CHECK(th_run(RENDER, twsolve, at("s.tws"), at("p.pfm"), "--latlong-convention pbrt",
                 at("p.ply")) == 0, "render pbrt");
    CHECK(th_run(RENDER, twsolve, at("s.tws"), at("a.pfm"), "--latlong-convention mitsuba",
                 at("m.ply")) == 0, "render mitsuba");
    CHECK(th_same_file(at("a.ply"), at("b.ply")), "render: the blender map lights like the openexr one");
    CHECK(th_same_file(at("a.ply"), at("p.ply")), "render: the pbrt map lights like the openexr one");
    CHECK(th_same_file(at("a.ply"), at("m.ply")), "render: mitsuba is openexr");
    CHECK(!th_same_file(at("a.ply"), at("b.ply")) ||
          th_run(RENDER, twsolve, at("s.tws"), at("b.pfm"), "", at("x.ply")) != 0 ||
          !th_same_file(at("a.ply"), at("x.ply")), "the rearranged map read as openexr differs");
    /* refine writes the recovered light in the asked convention */
    CHECK(th_run(REFINE, twsolve, at("s.tws"), at("a.ply"), at("o.exr"), "") == 0, "refine openexr");
    CHECK(th_run(REFINE, twsolve, at("s.tws"), at("a.ply"), at("op.exr"), "--latlong-convention pbrt") ==
          0, "refine pbrt");
    CHECK(th_run(REFINE, twsolve, at("s.tws"), at("a.ply"), at("ob.exr"), "--latlong-convention blender")
          == 0, "refine blender");
    tw_image io = {0}, ip = {0}, ib = {0};
    tw_error err = {0};
    int ok = tw_image_read(at("o.exr"), NULL, &io, &err) == TW_OK &&
             tw_image_read(at("op.exr"), NULL, &ip, &err) == TW_OK &&
             tw_image_read(at("ob.exr"), NULL, &ib, &err) == TW_OK && io.width == W;
    CHECK(ok, "read the refined lights: %s", err.message);
    int same_p = ok, same_b = ok, q = W / 4;
    for (int y = 0; ok && y < H; y++)
        for (int x = 0; x < W; x++)
            for (int k = 0; k < 3; k++) {
                float v = io.rgb[3 * (y * W + x) + k];
                same_b &= ib.rgb[3 * (y * W + (x + q) % W) + k] == v;
                same_p &= ip.rgb[3 * (y * W + ((q - 1 - x) % W + W) % W) + k] == v;
            }
    CHECK(same_p && same_b, "refine -o: pbrt %s, blender %s the openexr light rearranged",
          same_p ? "is" : "is not", same_b ? "is" : "is not");
    CHECK(ok && io.layout == TW_ENVMAP_LATLONG && ip.layout == TW_ENVMAP_UNKNOWN,
          "only the openexr light carries the envmap attribute");
    tw_image_free(&io), tw_image_free(&ip), tw_image_free(&ib);
    /* refusals */
    CHECK(th_run(RENDER, twsolve, at("s.tws"), at("a.pfm"), "--latlong-convention maya 2>/dev/null",
                 at("z.ply")) == 2, "render: unknown convention exits 2");
    CHECK(th_run(REFINE, twsolve, at("s.tws"), at("a.ply"), at("z.exr"),
                 "--latlong-convention pbrt --width 66 2>/dev/null") == 2,
          "refine: --width 66 in the pbrt convention exits 2");
    CHECK(th_run("%s compaction --envmap %s --level 3 --latlong-convention x 2>/dev/null", twgen,
                 at("a.pfm")) == 2, "compaction: unknown convention exits 2");
    CHECK(th_run("%s compaction --envmap %s --level 3 --latlong-convention blender -q "
                 ">/dev/null", twgen, at("a.pfm")) == 0, "compaction reads a blender map");
    CHECK(access(at("z.ply"), F_OK) != 0 && access(at("z.exr"), F_OK) != 0,
          "refused runs wrote nothing");
    free(a), free(b), free(p);
}

int main(void)
{
    uint64_t rng = th_seed();
    snprintf(g_dir, sizeof g_dir, "/tmp/tw_test_latlong.%d", (int)getpid());
    th_run("rm -rf %s && mkdir -p %s", g_dir, g_dir);
    test_axes();
    test_random_pixels(&rng);
    test_round_trip(&rng);
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    char twgen[1024], twsolve[1024];
    snprintf(twgen, sizeof twgen, "%s/%s/twgen", root ? root : ".", b ? b : "build");
    snprintf(twsolve, sizeof twsolve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    if (access(twgen, X_OK) == 0 && access(twsolve, X_OK) == 0) test_tools(twgen, twsolve);
    else CHECK(0, "%s or %s not built", twgen, twsolve);
    if (!th_fail_count) th_run("rm -rf %s", g_dir);
    else printf("kept %s for inspection\n", g_dir);
    return th_finish("test_latlong");
}
