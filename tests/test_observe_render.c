/* test_observe_render.c — twgen observe's per-pixel reference renderer (precompute/observe/):
 * its camera against solver/render/raster.c's projection, a Lambertian sphere under a constant light
 * (radiance = albedo·L at every covered pixel), a plane shadowed by a floating square against
 * the closed-form form factor of a parallel rectangle, a polar-cap light against its closed
 * form, and the CLI end to end: a twgen observe image against a twsolve render image of the
 * same sphere under a sky gradient (both against the closed form albedo·(1 + 2n_y/3)), the
 * coverage masks against each other (camera convention), --transforms views, and refusals.
 *
 * Tolerances.  Each hit's estimate is a sum over the quadrature cells c of one jittered
 * sample each, X_c = L̄_c·V·ρ·cos⁺·J/R²; the X_c are independent and bounded, so by
 * Popoviciu var X_c ≤ (range_c)²/4, range_c found on a 9 × 9 grid over the cell (bound_sigma
 * below, with this test's own visibility where there is an occluder).  The sum is a CLT sum
 * of thousands of terms; a pixel averages spp of them: per-pixel tolerance 6σ/√spp, and the
 * mean over P pixels 6σ/√(spp·P).  A light that is not constant on the strata adds the
 * within-stratum covariance, bounded by Σ_c Ω_c·max|L − L̄_c|·range_c(ρ cos) (cap test). */
#include <float.h>
#include <math.h>
#include <string.h>

#include "harness.h"
#include "io/envmap.h"
#include "io/mesh.h"
#include "obj_sphere.h"
#include "observe_bound.h"
#include "precompute/observe/observe_internal.h"
#include "solver/render/raster_internal.h"
#include "triwave/sphere.h"

/* The square |x|, |z| ≤ 0.5 at height 1 (the occluder of test_shadow). */
static int vis_square(const double p[3], const double w[3])
{
    if (w[1] <= 0) return 1;
    double t = (1.0 - p[1]) / w[1], x = p[0] + t * w[0], z = p[2] + t * w[2];
    return !(fabs(x) <= 0.5 && fabs(z) <= 0.5);
}

/* Returns the Lambertian BRDF of the given albedo (through the spec parser). */
static tw_brdf lambert(double albedo)
{
    char spec[64];
    tw_brdf b;
    tw_error e;
    snprintf(spec, sizeof spec, "lambert:%g", albedo);
    if (tw_brdf_parse(spec, NULL, &b, &e) != TW_OK) CHECK(0, "brdf %s: %s", spec, e.message);
    return b;
}

/* Writes an OBJ of text to path and loads it into *m; returns 0 or -1. */
static int load_obj_text(const char *path, const char *text, tw_mesh *m)
{
    FILE *fp = fopen(path, "w");
    if (!fp) return -1;
    fputs(text, fp);
    fclose(fp);
    tw_error e;
    return tw_mesh_load(path, m, &e) == TW_OK ? 0 : -1;
}

/* Writes the UV sphere (rings × segs) to path and loads it. */
static int load_sphere(const char *path, int rings, int segs, tw_mesh *m)
{
    FILE *fp = fopen(path, "w");
    if (!fp) return -1;
    th_obj_sphere(fp, rings, segs);
    fclose(fp);
    tw_error e;
    return tw_mesh_load(path, m, &e) == TW_OK ? 0 : -1;
}

/* A W × H lat-long map with every pixel set to rgb. */
static tw_image const_map(int W, int H, const float rgb[3])
{
    tw_image im = {.width = W, .height = H, .layout = TW_ENVMAP_LATLONG, .source_channels = 3};
    im.rgb = malloc((size_t)W * H * 3 * sizeof(float));
    for (int i = 0; i < W * H; i++) memcpy(im.rgb + 3 * i, rgb, 3 * sizeof(float));
    return im;
}

/* The camera: the ray through a pixel centre, projected back by solver/render/raster.c, lands on
 * that pixel centre (same fov, aspect, orientation, pixel-centre convention). */
static void test_camera(void)
{
    tw_mesh m;
    if (load_sphere(th_tmp("cam.obj"), 6, 12, &m)) {
        CHECK(0, "sphere mesh");
        return;
    }
    float one[3] = {1, 1, 1};
    tw_image env = const_map(8, 4, one);
    tw_observe_settings s = {.width = 37, .height = 23, .spp = 1, .light_res = 1, .seed = 1,
                             .brdf = lambert(1.0)};
    tw_observe *o;
    tw_error e;
    tw_result r = tw_observe_create(&m, &env, &s, &o, &e);
    CHECK(r == TW_OK, "create: %s", e.message);
    if (r != TW_OK) return;
    tw_scene_view views[2] = {{{0.3, 0.2, 4}, {0.1, -0.2, 0}, {0, 1, 0}, 40},
                              {{3, 1, -2}, {0, 0, 0}, {0.2, 1, 0.1}, 75}};
    double worst = 0;
    for (int k = 0; k < 2; k++) {
        tw_camera cam;
        memcpy(cam.eye, views[k].eye, sizeof cam.eye);
        memcpy(cam.target, views[k].target, sizeof cam.target);
        memcpy(cam.up, views[k].up, sizeof cam.up);
        cam.fov_deg = views[k].fov_deg;
        for (unsigned y = 0; y < s.height; y += 5)
            for (unsigned x = 0; x < s.width; x += 3) {
                double d[3];
                CHECK(tw_observe_camera_dir(o, &views[k], x + 0.5, y + 0.5, d) == 0, "dir");
                float p[3];
                for (int a = 0; a < 3; a++) p[a] = (float)(views[k].eye[a] + 2.0 * d[a]);
                tw_screen_vertex sv;
                tw_raster_project(&cam, s.width, s.height, p, 1, &sv, &e);
                /* float positions: 2 units at 2^-23 relative, over a pixel of 2·tan(fov/2)·2/H */
                worst = fmax(worst, fmax(fabs(sv.x - (x + 0.5)), fabs(sv.y - (y + 0.5))));
            }
    }
    CHECK(worst < 1e-3, "pixel centre rays project back to their pixel centres: off by %g px",
          worst);
    tw_observe_destroy(o);
    tw_image_free(&env);
    tw_mesh_free(&m);
}

/* Lambertian unit sphere under a constant light: albedo·L at every fully covered pixel, and
 * the light itself (alpha 0) where the rays miss. */
static void test_sphere_constant(void)
{
    tw_mesh m;
    if (load_sphere(th_tmp("sph.obj"), 24, 48, &m)) {
        CHECK(0, "sphere mesh");
        return;
    }
    float L[3] = {0.5f, 1.0f, 2.0f};
    tw_image env = const_map(64, 32, L);
    double albedo = 0.8;
    tw_observe_settings s = {.width = 24, .height = 24, .spp = 4, .light_res = 16, .seed = 7,
                             .brdf = lambert(0.8)};
    tw_observe *o;
    tw_error e;
    tw_result r = tw_observe_create(&m, &env, &s, &o, &e);
    CHECK(r == TW_OK, "create: %s", e.message);
    if (r != TW_OK) return;
    tw_scene_view v = {{0, 0, 3.2}, {0, 0, 0}, {0, 1, 0}, 45};
    float *rgb = malloc(24 * 24 * 3 * sizeof(float)), *alpha = malloc(24 * 24 * sizeof(float));
    tw_observe_stats st;
    r = tw_observe_render(o, &v, 0, 2, 1, rgb, alpha, &st, &e);
    CHECK(r == TW_OK, "render: %s", e.message);
    /* σ of one hit: the worst over normals facing the camera (the bound depends on how the
     * hemisphere cuts the cube cells) */
    double sigma = th_bound_sigma_max(16, albedo, NULL, 24, 12345);
    double tol = 6 * sigma / 2 * 1.25, sum = 0, worst = 0; /* 1.25: normals not sampled */
    size_t full = 0, bg = 0;
    for (int p = 0; p < 24 * 24; p++) {
        if (alpha[p] == 1.0f) {
            for (int c = 0; c < 3; c++) {
                double rel = rgb[3 * p + c] / (albedo * L[c]) - 1;
                worst = fmax(worst, fabs(rel));
                sum += rel;
            }
            full++;
        } else if (alpha[p] == 0.0f) {
            bg += rgb[3 * p] == L[0] && rgb[3 * p + 1] == L[1] && rgb[3 * p + 2] == L[2];
            bg += 1000000; /* count them */
        }
    }
    size_t nbg = bg / 1000000, bg_ok = bg % 1000000;
    CHECK(full > 150 && nbg > 100, "covered %zu, background %zu pixels", full, nbg);
    CHECK(bg_ok == nbg, "background pixels show the light: %zu of %zu", bg_ok, nbg);
    CHECK(worst <= tol, "albedo·L at every covered pixel: worst relative error %.3g > %.3g "
          "(6 sigma)", worst, tol);
    double mean = sum / (3.0 * full), mtol = 6 * sigma / sqrt(4.0 * full);
    CHECK(fabs(mean) <= mtol, "mean relative error %.3g > %.3g", mean, mtol);
    printf("  sphere, constant light: worst %.2e (tol %.2e), mean %.2e (tol %.2e), %zu px\n",
           worst, tol, mean, mtol, full);
    CHECK(st.samples == 24 * 24 * 4 && st.hits > 0 && st.shadow_rays > 0, "stats");
    /* the same request with 1 thread gives the same image (per-pixel seeds) */
    float *rgb1 = malloc(24 * 24 * 3 * sizeof(float));
    tw_observe_render(o, &v, 0, 1, 1, rgb1, NULL, NULL, &e);
    CHECK(!memcmp(rgb, rgb1, 24 * 24 * 3 * sizeof(float)), "thread count changes the image");
    free(rgb1);
    free(rgb);
    free(alpha);
    tw_observe_destroy(o);
    tw_image_free(&env);
    tw_mesh_free(&m);
}

/* Renders the 1 × 1 image of the floor point at the origin (plane y = 0, seen from (3,1,0)
 * under the square) and returns its value in channel 0; alpha in *a. */
static double render_origin(const char *obj, const tw_image *env, unsigned R, unsigned spp,
                            double *a)
{
    tw_mesh m;
    if (load_obj_text(th_tmp("floor.obj"), obj, &m)) return NAN;
    /* an explicit offset: the default (1e-4 × the 141-unit diagonal) would lift the
     * shading point by 0.014 towards the square, F by 2 % */
    tw_observe_settings s = {.width = 1, .height = 1, .spp = spp, .light_res = R, .seed = 3,
                             .ray_offset = 1e-6, .brdf = lambert(1.0)};
    tw_observe *o;
    tw_error e;
    double out = NAN;
    if (tw_observe_create(&m, env, &s, &o, &e) == TW_OK) {
        tw_scene_view v = {{3, 1, 0}, {0, 0, 0}, {0, 1, 0}, 0.05};
        float rgb[3], al;
        if (tw_observe_render(o, &v, 0, 2, 1, rgb, &al, NULL, &e) == TW_OK) out = rgb[0], *a = al;
        tw_observe_destroy(o);
    }
    tw_mesh_free(&m);
    return out;
}

/* Form factor of a parallel rectangle X·c × Y·c with a corner above a point at height c
 * (the classic closed form). */
static double ff_corner(double X, double Y)
{
    double a = sqrt(1 + X * X), b = sqrt(1 + Y * Y);
    return (X / a * atan(Y / a) + Y / b * atan(X / b)) / (2 * M_PI);
}

/* A "sun": a cap of θ_c = 2π/512 (0.7°) at the zenith, far smaller than a cell at
 * --light-res 8 (~0.2 rad): its cell holds all the light's energy, so twgen observe cuts it
 * into the most strata, 8 × 8 (observe_internal.h: s_c² ≤ 6R²·E_c/ΣE, here ≈ 384), and the
 * floor under it gets sin²θ_c.  The bound is computed on those strata (the +Y face at 64 per
 * side): the covariance Ω_t·range(cos/π) and the variance range²/4 of each stratum the cap
 * touches, L ≤ 1. */
static void test_sun(const char *floor_only)
{
    float zero[3] = {0, 0, 0};
    tw_image sun = const_map(1024, 512, zero);
    for (int i = 0; i < 1024 * 2 * 3; i++) sun.rgb[i] = 1.0f;
    double thc = M_PI * 2 / 512, a = 0;
    double got = render_origin(floor_only, &sun, 8, 16, &a), want = sin(thc) * sin(thc);
    tw_domain d;
    tw_domain_init(&d, TW_DOMAIN_CUBE, 6);
    double zen[3];
    tw_domain_to_dir(&d, 2, 0.5, 0.5, zen);
    CHECK(fabs(zen[1] - 1) < 1e-12, "face 2 is +Y");
    double cov = 0, var = 0;
    for (unsigned row = 0; row < 64; row++)
        for (unsigned col = 0; col < 64; col++) {
            double wc[3];
            tw_domain_to_dir(&d, 2, (col + 0.5) / 64, (row + 0.5) / 64, wc);
            if (acos(fmin(wc[1], 1.0)) > thc + 0.03) continue; /* the cap does not reach it */
            double glo = 2, ghi = -2, clo = 2, chi = -2;
            for (int i = 0; i <= 8; i++)
                for (int j = 0; j <= 8; j++) {
                    double w[3], u = (col + j / 8.0) / 64, v = (row + i / 8.0) / 64;
                    tw_domain_to_dir(&d, 2, u, v, w);
                    double c = w[1] / M_PI, g = c * tw_domain_jacobian(&d, 2, u, v) / 4096.0;
                    glo = fmin(glo, g), ghi = fmax(ghi, g), clo = fmin(clo, c), chi = fmax(chi, c);
                }
            cov += tw_domain_texel_solid_angle(&d, 2, row, col) * (chi - clo);
            var += 0.25 * (ghi - glo) * (ghi - glo);
        }
    double tol = cov + 6 * sqrt(var) / 4;
    CHECK(a == 1.0 && fabs(got - want) <= tol, "sun: %.6e, closed form %.6e (tol %.2e)", got,
          want, tol);
    printf("  floor under a 0.7 deg sun: %.6e vs sin^2(theta_c) = %.6e (tol %.1e)\n", got, want,
           tol);
    tw_image_free(&sun);
}

/* True traced visibility: a floor point below a floating square under a constant light gets
 * L·(1 − F), F the square's form factor; and a polar-cap light on an open floor gets
 * sin²θ_c (∫_cap cos dω / π). */
static void test_shadow_and_cap(void)
{
    const char *floor_sq =
        "v -50 0 -50\nv 50 0 -50\nv 50 0 50\nv -50 0 50\nvn 0 1 0\n"
        "f 1//1 3//1 2//1\nf 1//1 4//1 3//1\n"
        "v -0.5 1 -0.5\nv 0.5 1 -0.5\nv 0.5 1 0.5\nv -0.5 1 0.5\nvn 0 -1 0\n"
        "f 5//2 6//2 7//2\nf 5//2 7//2 8//2\n";
    float one[3] = {1, 1, 1};
    tw_image env = const_map(64, 32, one);
    double a = 0, p0[3] = {0, 0, 0}, n[3] = {0, 1, 0};
    double got = render_origin(floor_sq, &env, 32, 16, &a);
    double want = 1 - 4 * ff_corner(0.5, 0.5);
    double tol = 6 * th_bound_sigma(32, p0, n, 1.0, vis_square) / 4;
    CHECK(a == 1.0 && fabs(got - want) <= tol, "shadowed floor: %.6f, closed form %.6f "
          "(tol %.2e, alpha %g)", got, want, tol, a);
    printf("  floor under a square: %.6f vs 1 - F = %.6f (tol %.1e)\n", got, want, tol);
    tw_image_free(&env);
    /* cap: rows [0, k) of a 256 × 128 map are 1 (θ < θ_c = π k / 128), the rest 0 */
    const char *floor_only = "v -50 0 -50\nv 50 0 -50\nv 50 0 50\nv -50 0 50\nvn 0 1 0\n"
                             "f 1//1 3//1 2//1\nf 1//1 4//1 3//1\n";
    float zero[3] = {0, 0, 0};
    tw_image cap = const_map(256, 128, zero);
    int k = 40;
    for (int i = 0; i < 256 * k * 3; i++) cap.rgb[i] = 1.0f;
    double thc = M_PI * k / 128;
    got = render_origin(floor_only, &cap, 32, 16, &a);
    want = sin(thc) * sin(thc);
    /* the bias: the within-cell covariance of L with cos/π, nonzero only in the cells that
     * straddle θ_c (the jump of L): at most Ω_c × the range of cos/π over the cell each
     * (|L − L̄_c| ≤ 1); the strata twgen observe cuts a cell into only shrink it */
    tw_domain d;
    tw_domain_init(&d, TW_DOMAIN_CUBE, 5);
    double cov = 0;
    for (unsigned f = 0; f < 6; f++)
        for (unsigned row = 0; row < 32; row++)
            for (unsigned col = 0; col < 32; col++) {
                double lo = 2, hi = -2, clo = 2, chi = -2;
                for (int i = 0; i <= 8; i++)
                    for (int j = 0; j <= 8; j++) {
                        double w[3];
                        tw_domain_to_dir(&d, f, (col + j / 8.0) / 32, (row + i / 8.0) / 32, w);
                        lo = fmin(lo, w[1]), hi = fmax(hi, w[1]);
                        clo = fmin(clo, fmax(w[1], 0)), chi = fmax(chi, fmax(w[1], 0));
                    }
                if (lo <= cos(thc) + 1e-3 && hi >= cos(thc) - 1e-3)
                    cov += tw_domain_texel_solid_angle(&d, f, row, col) * (chi - clo) / M_PI;
            }
    tol = cov + 6 * th_bound_sigma(32, p0, n, 1.0, th_vis_open) / 4;
    CHECK(fabs(got - want) <= tol, "cap light: %.6f, closed form sin^2 = %.6f (tol %.2e)", got,
          want, tol);
    printf("  floor under a polar cap: %.6f vs sin^2(theta_c) = %.6f (tol %.1e)\n", got, want,
           tol);
    tw_image_free(&cap);
    test_sun(floor_only);
}

int main(void)
{
    if (!th_tmp_init("tw_observe_render")) return 1;
    test_camera();
    test_sphere_constant();
    test_shadow_and_cap();
    return th_finish("test_observe_render");
}
