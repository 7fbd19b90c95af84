/* test_pixels.c — the pixel model of observations (solver/observe/pixels.c, mix.c).
 *
 * The regression: a dense sphere (3,122 vertices) small in a 64 × 64 frame, about ten
 * vertices per pixel, with per-vertex colours that jump between neighbours as the radiance
 * of a scanned mesh does.  The image is drawn by the rasterizer of `twsolve render -o`.
 * References, none produced by the code under test: a ray caster written here (the camera
 * ray through each pixel centre, Möller–Trumbore against every triangle, world-space
 * barycentrics, which is what perspective-correct interpolation equals) for every pixel's
 * value and for which pixels see the sphere; per-face constant lights, whose background
 * rows must equal the fraction of 4 × 4 directions per pixel (camera math written here)
 * that fall on each face, by tw_domain_from_dir.  Tolerances: the image is float (2^-24
 * relative per value, a few operations): 1e-5 relative. */
#include <float.h>

#include "io/envmap.h"
#include "solver/observe/pixels_internal.h"
#include "solver/render/raster_internal.h"
#include "tests/harness.h"
#include "tests/ref_raycast.h"
#include "triwave/family.h"
#include "triwave/scene.h"

enum { W = 64, H = 64 };

static int RINGS = 40, SEGS = 80; /* the sphere's tessellation (dense; coarse for merging) */

static float g_pos[3 * 4096], g_nrm[3 * 4096];
static uint32_t g_tri[3 * 8192];
static size_t g_nv, g_nt;
static double g_rgb[3 * 4096];
static tw_scene_view g_view = {{0.3, 0.2, 12}, {0, 0, 0}, {0, 1, 0}, 45};

/* Builds the unit UV sphere and its colours. */
static void build_sphere(void)
{
    g_nv = g_nt = 0;
    for (int r = 0; r <= RINGS; r++)
        for (int s = 0; s < SEGS; s++) {
            if ((r == 0 || r == RINGS) && s > 0) continue;
            double th = M_PI * r / RINGS, ph = 2 * M_PI * s / SEGS;
            double x = sin(th) * cos(ph), y = cos(th), z = sin(th) * sin(ph);
            float *p = g_pos + 3 * g_nv, *n = g_nrm + 3 * g_nv;
            p[0] = n[0] = (float)x, p[1] = n[1] = (float)y, p[2] = n[2] = (float)z;
            double *c = g_rgb + 3 * g_nv;
            c[0] = 0.5 + 0.4 * sin(37.1 * (double)g_nv);
            c[1] = 0.5 + 0.4 * cos(11.3 * (double)g_nv);
            c[2] = 0.3 + 0.2 * y;
            g_nv++;
        }
    /* vertex index of ring r (1..RINGS-1), segment s */
#define RV(r, s) (uint32_t)(1 + ((r) - 1) * SEGS + ((s) % SEGS))
    uint32_t south = (uint32_t)g_nv - 1;
    for (int s = 0; s < SEGS; s++) {
        uint32_t *t = g_tri + 3 * g_nt++;
        t[0] = 0, t[1] = RV(1, s + 1), t[2] = RV(1, s);
    }
    for (int r = 1; r < RINGS - 1; r++)
        for (int s = 0; s < SEGS; s++) {
            uint32_t a = RV(r, s), b = RV(r, s + 1), c = RV(r + 1, s + 1), d = RV(r + 1, s);
            uint32_t *t = g_tri + 3 * g_nt;
            t[0] = a, t[1] = b, t[2] = c, t[3] = a, t[4] = c, t[5] = d;
            g_nt += 2;
        }
    for (int s = 0; s < SEGS; s++) {
        uint32_t *t = g_tri + 3 * g_nt++;
        t[0] = RV(RINGS - 1, s), t[1] = RV(RINGS - 1, s + 1), t[2] = south;
    }
#undef RV
}

/* Writes the sphere with one view and empty V / ρ̃ rows as a scene and opens it. */
static tw_scene *write_scene(const char *path)
{
    tw_scene_info info;
    tw_scene_info_defaults(&info);
    info.vertex_count = g_nv;
    info.triangle_count = g_nt;
    tw_domain_init(&info.domain, TW_DOMAIN_CUBE, 2);
    strcpy(info.family_v, "haar");
    strcpy(info.family_rho, "haar");
    info.chunk_vertices = (uint32_t)g_nv;
    tw_error e = {0};
    tw_scene_writer *w = NULL;
    tw_scene *s = NULL;
    tw_result r = tw_scene_writer_create_views(path, &info, &g_view, 1, g_pos, g_nrm, g_tri, 1,
                                               &w, &e);
    uint64_t *off = calloc(g_nv + 1, sizeof *off);
    float *kept = malloc(g_nv * sizeof *kept);
    for (size_t v = 0; v < g_nv; v++) kept[v] = 1;
    tw_scene_coeffs c = {0, (uint32_t)g_nv, off, NULL, NULL, NULL}, rho[1] = {c};
    const float *kr[1] = {kept};
    if (r == TW_OK) r = tw_scene_writer_add_chunk_views(w, &c, rho, kept, kr, NULL, &e);
    if (r == TW_OK) r = tw_scene_writer_finish(w, &e);
    tw_scene_writer_destroy(w);
    if (r == TW_OK) r = tw_scene_open(path, &s, &e);
    CHECK(r == TW_OK, "scene %s written and opened: %s", path, e.message);
    free(off);
    free(kept);
    return s;
}

/* The camera ray direction of g_view through image point (sx, sy), in pixels
 * (tests/ref_raycast.h). */
static void ray_dir(double sx, double sy, double d[3])
{
    th_camera_ray(&g_view, W, H, sx, sy, d);
}

/* Casts the ray through image point (sx, sy) against every triangle; writes the colour
 * interpolated at the nearest hit to out and returns 1, or 0 for no hit. */
static int raycast_at(double sx, double sy, double out[3])
{
    double d[3];
    ray_dir(sx, sy, d);
    return th_ray_nearest(g_view.eye, d, g_pos, g_tri, g_nt, g_rgb, out, NULL);
}

/* raycast_at the centre of pixel (x, y). */
static int raycast(unsigned x, unsigned y, double out[3])
{
    return raycast_at(x + 0.5, y + 0.5, out);
}

/* Draws the sphere's colours as `twsolve render -o` does and writes the image as PFM. */
static void draw_image(const char *path)
{
    tw_camera cam = {{g_view.eye[0], g_view.eye[1], g_view.eye[2]},
                     {g_view.target[0], g_view.target[1], g_view.target[2]},
                     {g_view.up[0], g_view.up[1], g_view.up[2]}, g_view.fov_deg};
    float *img = malloc(3 * W * H * sizeof *img), bg[3] = {0, 0, 0};
    tw_error e = {0};
    tw_result r = tw_raster_render(&cam, W, H, g_pos, g_rgb, g_nv, g_tri, g_nt, bg, img, NULL,
                                   &e);
    if (r == TW_OK) r = tw_image_write_pfm(path, img, W, H, &e);
    CHECK(r == TW_OK, "draw %s: %s", path, e.message);
    free(img);
}

/* The regression: one sample per vertex is off by the neighbours' spread on this mesh,
 * the pixel rows are the image exactly, and every pixel the ray caster sees is a row. */
static void test_dense(tw_scene *s)
{
    draw_image(th_tmp("dense.pfm"));
    tw_error e = {0};
    tw_obs old = {0};
    tw_obs_read_opts ro = {.width = W, .height = H};
    tw_result r = tw_obs_read_image(s, 0, th_tmp("dense.pfm"), &ro, &old, NULL, &e);
    double num = 0, den = 0;
    for (size_t x = 0; r == TW_OK && x < old.count; x++)
        for (int c = 0; c < 2; c++) {
            double b = g_rgb[3 * (size_t)old.vertex[x] + c], d = old.rgb[3 * x + c] - b;
            num += d * d, den += b * b;
        }
    double alias = den > 0 ? sqrt(num / den) : 0;
    CHECK(r == TW_OK && alias > 0.1, "one sample per vertex: %zu samples off by %.3g RMS (the "
          "defect this model fixes): %s", old.count, alias, e.message);
    tw_obs_free(&old);

    tw_obs rows = {0};
    tw_obs_mix mix = {0};
    tw_pixel_opts po = {.width = W, .height = H, .subpixels = 1};
    tw_pixel_stats st = {0};
    r = tw_obs_read_pixels(s, 0, th_tmp("dense.pfm"), &po, &rows, &mix, &st, &e);
    CHECK(r == TW_OK && rows.count == mix.rows && rows.count == st.surface,
          "pixel rows read: %zu (%zu surface): %s", rows.count, st.surface, e.message);
    double *pred = calloc(3 * (rows.count + 1), sizeof *pred);
    tw_obs_mix_predict(&mix, &rows, 0, g_rgb, NULL, pred);
    /* rows follow pixel order; a pixel the ray caster sees is the next row when that row
     * holds its value, otherwise it must be one of the grazing pixels (counted below) */
    size_t hits = 0, exact_mix = 0, matched = 0, k = 0;
    double worst = 0;
    for (unsigned y = 0; y < H; y++)
        for (unsigned x = 0; x < W; x++) {
            double ref[3];
            int hit = raycast(x, y, ref);
            hits += hit;
            if (!hit || k >= rows.count) continue;
            int ok_i = 1, ok_m = 1;
            for (int c = 0; c < 3; c++) {
                double tol = 1e-5 * fabs(ref[c]) + 1e-30;
                ok_i &= fabs(rows.rgb[3 * k + c] - ref[c]) <= tol;
                ok_m &= fabs(pred[3 * k + c] - ref[c]) <= tol;
            }
            if (!ok_i) continue;
            for (int c = 0; c < 3; c++)
                worst = fmax(worst, fabs(pred[3 * k + c] - ref[c]) / fabs(ref[c]));
            exact_mix += ok_m, matched++, k++;
        }
    CHECK(st.surface + st.grazing == hits && hits - matched == st.grazing &&
              st.unseen == (size_t)W * H - hits,
          "every pixel the ray caster sees is a row or grazing (%zu + %zu of %zu), the rest "
          "unseen (%zu)", st.surface, st.grazing, hits, st.unseen);
    CHECK(matched == rows.count && exact_mix == matched,
          "pixel rows = ray cast (%zu of %zu rows), mix of vertex colours = ray cast (%zu, "
          "worst %.2g)", matched, rows.count, exact_mix, worst);
    size_t nnz_ok = mix.nnz <= 3 * rows.count && mix.samples.count <= g_nv;
    double wsum_worst = 0;
    for (size_t x = 0; x < mix.rows; x++) {
        double ws = 0;
        for (uint64_t q = mix.off[x]; q < mix.off[x + 1]; q++) ws += mix.w[q];
        wsum_worst = fmax(wsum_worst, fabs(ws - 1));
    }
    CHECK(nnz_ok && wsum_worst < 1e-12, "mix: %zu entries for %zu rows, %zu samples; weights "
          "sum to 1 within %.2g", mix.nnz, mix.rows, mix.samples.count, wsum_worst);
    printf("dense sphere, %zu vertices, %zu pixels see it: one sample per vertex off by %.3f "
           "RMS, pixel rows = ray cast to %.2g (%zu rows, %zu vertex samples, %zu grazing)\n",
           g_nv, hits, alias, worst, rows.count, mix.samples.count, st.grazing);
    free(pred);

    /* all or nothing: the same view again is refused and changes nothing */
    size_t n0 = rows.count, s0 = mix.samples.count;
    r = tw_obs_read_pixels(s, 0, th_tmp("dense.pfm"), &po, &rows, &mix, NULL, &e);
    CHECK(r == TW_ERR_INVALID_ARGUMENT && strstr(e.message, "already") && rows.count == n0 &&
          mix.samples.count == s0, "the same view twice is refused: %s", e.message);
    tw_obs_free(&rows);
    tw_obs_mix_free(&mix);
}

/* Background rows under per-face constant lights: each row is the fraction of 4 × 4
 * directions through its pixel on each face (camera math and face lookup written here). */
static void test_background(tw_scene *s)
{
    tw_obs rows = {0};
    tw_obs_mix mix = {0};
    tw_error e = {0};
    tw_pixel_opts po = {.width = W, .height = H, .subpixels = 1, .background = 1,
                        .bg_subpixels = 4};
    tw_domain_init(&po.light, TW_DOMAIN_CUBE, 2);
    tw_pixel_stats st = {0};
    tw_result r = tw_obs_read_pixels(s, 0, th_tmp("dense.pfm"), &po, &rows, &mix, &st, &e);
    CHECK(r == TW_OK && st.background > 0 && st.unseen == 0 &&
          st.background + st.surface == rows.count, "background rows: %zu (and %zu surface): "
          "%s", st.background, st.surface, e.message);
    tw_family *haar = NULL;
    tw_family_create("haar", &haar, &e);
    size_t N = 4, n2 = N * N;
    uint32_t j[6];
    for (int f = 0; f < 6; f++) j[f] = (uint32_t)(f * n2); /* the face averages φ0 */
    size_t ns = mix.samples.count;
    double *scols = calloc(6 * (ns + 1), sizeof *scols), *cols = calloc(6 * rows.count, sizeof *cols);
    r = tw_obs_mix_columns(&mix, haar, j, 6, scols, cols, &e);
    CHECK(r == TW_OK, "background columns: %s", e.message);
    /* φ0 of a face at level 2 has texel value 1 on that face: column f at a background row is
     * the fraction of the pixel's directions on face f */
    size_t k = 0, bad = 0, checked = 0;
    for (unsigned y = 0; y < H && r == TW_OK; y++)
        for (unsigned x = 0; x < W && k < rows.count; x++) {
            double ref[3];
            if (raycast(x, y, ref)) { /* a surface row, unless the pixel is grazing */
                k += rows.vertex[k] != TW_OBS_NO_VERTEX &&
                     fabs(rows.rgb[3 * k] - ref[0]) <= 1e-5 * fabs(ref[0]);
                continue;
            }
            double frac[6] = {0};
            for (int sy = 0; sy < 4; sy++)
                for (int sx = 0; sx < 4; sx++) {
                    double d[3], u, v;
                    unsigned face;
                    ray_dir(x + (sx + 0.5) / 4, y + (sy + 0.5) / 4, d);
                    tw_domain_from_dir(&po.light, d, &face, &u, &v);
                    frac[face] += 1.0 / 16;
                }
            bad += rows.vertex[k] != TW_OBS_NO_VERTEX;
            for (int f = 0; f < 6; f++)
                bad += fabs(cols[(size_t)f * rows.count + k] - frac[f]) > 1e-12;
            checked++, k++;
        }
    CHECK(checked == st.background && bad == 0, "background rows = fraction of directions per "
          "face (%zu rows, %zu wrong)", checked, bad);
    free(scols), free(cols);
    tw_family_destroy(haar);
    tw_obs_free(&rows);
    tw_obs_mix_free(&mix);
}

/* An antialiased image (2 × 2 ray casts per pixel, box filter, alpha = coverage) read with
 * --subpixels 2: rows are the fully covered pixels and equal the image; partial ones are
 * the silhouette, excluded. */
static void test_antialiased(tw_scene *s)
{
    float *rgb = calloc(3 * W * H, sizeof *rgb), *alpha = calloc(W * H, sizeof *alpha);
    size_t full = 0, partial = 0;
    for (unsigned y = 0; y < H; y++)
        for (unsigned x = 0; x < W; x++) {
            int hits = 0;
            double acc[3] = {0, 0, 0}, c[3];
            for (int q = 0; q < 4; q++)
                if (raycast_at(x + 0.25 + 0.5 * (q & 1), y + 0.25 + 0.5 * (q >> 1), c)) {
                    hits++;
                    for (int k = 0; k < 3; k++) acc[k] += c[k] / 4;
                }
            for (int k = 0; k < 3; k++) rgb[3 * (y * W + x) + k] = (float)acc[k];
            alpha[y * W + x] = (float)(hits / 4.0);
            full += hits == 4, partial += hits > 0 && hits < 4;
        }
    tw_error e = {0};
    tw_result r = tw_image_write_exr_rgba(th_tmp("aa.exr"), rgb, alpha, W, H, TW_EXR_FLOAT, &e);
    tw_obs rows = {0};
    tw_obs_mix mix = {0};
    tw_pixel_opts po = {.width = W, .height = H, .subpixels = 2};
    tw_pixel_stats st = {0};
    if (r == TW_OK) r = tw_obs_read_pixels(s, 0, th_tmp("aa.exr"), &po, &rows, &mix, &st, &e);
    CHECK(r == TW_OK, "antialiased image read: %s", e.message);
    double *pred = calloc(3 * (rows.count + 1), sizeof *pred);
    tw_obs_mix_predict(&mix, &rows, 0, g_rgb, NULL, pred);
    size_t exact = 0;
    for (size_t x = 0; x < rows.count; x++) {
        int ok = 1;
        for (int c = 0; c < 3; c++)
            ok &= fabs(pred[3 * x + c] - rows.rgb[3 * x + c]) <= 1e-5 * fabs(rows.rgb[3 * x + c]);
        exact += ok;
    }
    /* the rasterizer and the ray caster may disagree on a sample exactly on an edge */
    CHECK(rows.count + st.grazing + 2 >= full && rows.count + st.grazing <= full + 2 &&
              st.silhouette + 2 >= partial && st.silhouette <= partial + 2,
          "subpixels 2: %zu rows + %zu grazing for %zu covered pixels, %zu silhouette for %zu "
          "partial", rows.count, st.grazing, full, st.silhouette, partial);
    CHECK(rows.count > 0 && exact == rows.count, "subpixels 2: %zu of %zu rows = the "
          "antialiased image", exact, rows.count);
    printf("antialiased image at subpixels 2: %zu rows equal it, %zu silhouette pixels "
           "excluded\n", exact, st.silhouette);
    free(pred), free(rgb), free(alpha);
    tw_obs_free(&rows);
    tw_obs_mix_free(&mix);
}

/* Σ over rows of (cols·L − b)² for channel 0, with cols (rows × 4, column-major, count
 * rows) and the four coefficients L. */
static double rss4(const double *cols, const double *b, size_t rows, const double L[4])
{
    double s = 0;
    for (size_t x = 0; x < rows; x++) {
        double p = -b[3 * x];
        for (int c = 0; c < 4; c++) p += cols[(size_t)c * rows + x] * L[c];
        s += p * p;
    }
    return s;
}

/* Solves the 4 × 4 normal equations of cols, b (channel 0) by Gaussian elimination. */
static void solve4(const double *cols, const double *b, size_t rows, double L[4])
{
    double A[4][5] = {{0}};
    for (int i = 0; i < 4; i++)
        for (size_t x = 0; x < rows; x++) {
            for (int j = 0; j < 4; j++) A[i][j] += cols[(size_t)i * rows + x] * cols[(size_t)j * rows + x];
            A[i][4] += cols[(size_t)i * rows + x] * b[3 * x];
        }
    for (int i = 0; i < 4; i++)
        for (int k = i + 1; k < 4; k++) {
            double f = A[k][i] / A[i][i];
            for (int j = i; j < 5; j++) A[k][j] -= f * A[i][j];
        }
    for (int i = 3; i >= 0; i--) {
        double v = A[i][4];
        for (int j = i + 1; j < 4; j++) v -= A[i][j] * L[j];
        L[i] = v / A[i][i];
    }
}

/* --merge-triangles on a coarse sphere (triangles over several pixels): fewer rows, the same
 * least-squares solution and the same objective differences as the pixel rows, for four
 * smooth per-vertex columns (a model written here) and an image with noise. */
static void test_merge(tw_scene *s)
{
    float *img = malloc(3 * W * H * sizeof *img), bg[3] = {0, 0, 0};
    tw_camera cam = {{g_view.eye[0], g_view.eye[1], g_view.eye[2]}, {0, 0, 0}, {0, 1, 0},
                     g_view.fov_deg};
    tw_error e = {0};
    tw_result r = tw_raster_render(&cam, W, H, g_pos, g_rgb, g_nv, g_tri, g_nt, bg, img, NULL,
                                   &e);
    uint64_t seed = th_seed();
    for (size_t i = 0; r == TW_OK && i < 3 * (size_t)W * H; i++)
        img[i] += (float)(0.02 * (th_rand_unit(&seed) - 0.5)) + 0.05f;
    if (r == TW_OK) r = tw_image_write_pfm(th_tmp("coarse.pfm"), img, W, H, &e);
    tw_obs rows[2];
    tw_obs_mix mix[2];
    tw_pixel_stats st[2];
    memset(rows, 0, sizeof rows), memset(mix, 0, sizeof mix), memset(st, 0, sizeof st);
    for (int k = 0; k < 2 && r == TW_OK; k++) {
        tw_pixel_opts po = {.width = W, .height = H, .subpixels = 1, .merge_triangles = k};
        r = tw_obs_read_pixels(s, 0, th_tmp("coarse.pfm"), &po, &rows[k], &mix[k], &st[k], &e);
    }
    CHECK(r == TW_OK && rows[1].count < rows[0].count / 2 && st[1].merged > 0,
          "merged rows: %zu of %zu pixel rows (%zu saved): %s", rows[1].count, rows[0].count,
          st[1].merged, e.message);
    double L[2][4], diff = 0, scale = 0;
    double *cols[2] = {NULL, NULL};
    for (int k = 0; k < 2 && r == TW_OK; k++) {
        size_t ns = mix[k].samples.count;
        double *sc = malloc(4 * ns * sizeof *sc);
        for (size_t q = 0; q < ns; q++) {
            const float *p = g_pos + 3 * (size_t)mix[k].samples.vertex[q];
            sc[q] = 1, sc[ns + q] = p[0], sc[2 * ns + q] = p[1], sc[3 * ns + q] = p[0] * p[2];
        }
        cols[k] = malloc(4 * rows[k].count * sizeof *cols[k]);
        uint32_t j[4] = {0, 1, 2, 3};
        r = tw_obs_mix_columns(&mix[k], NULL, j, 4, sc, cols[k], &e);
        solve4(cols[k], rows[k].rgb, rows[k].count, L[k]);
        free(sc);
    }
    for (int c = 0; c < 4 && r == TW_OK; c++)
        diff = fmax(diff, fabs(L[0][c] - L[1][c])), scale = fmax(scale, fabs(L[0][c]));
    /* the objectives differ by a constant: compare their differences at two lights */
    double L2[4] = {L[0][0] + 0.1, L[0][1] - 0.2, L[0][2], L[0][3] + 0.3};
    double d0 = r == TW_OK ? rss4(cols[0], rows[0].rgb, rows[0].count, L2) -
                                 rss4(cols[0], rows[0].rgb, rows[0].count, L[0]) : 0;
    double d1 = r == TW_OK ? rss4(cols[1], rows[1].rgb, rows[1].count, L2) -
                                 rss4(cols[1], rows[1].rgb, rows[1].count, L[0]) : 0;
    /* exact in exact arithmetic; the 3 × 3 eigen-solves and sums of ~1000 rows: 1e-9 */
    CHECK(r == TW_OK && diff <= 1e-9 * scale && fabs(d0 - d1) <= 1e-9 * fabs(d0),
          "merged rows: same solution (max diff %.2g of %.2g), same objective differences "
          "(%.10g vs %.10g)", diff, scale, d0, d1);
    printf("merge: %zu pixel rows -> %zu rows, solution equal to %.2g\n", rows[0].count,
           rows[1].count, diff);
    free(cols[0]), free(cols[1]), free(img);
    for (int k = 0; k < 2; k++) tw_obs_free(&rows[k]), tw_obs_mix_free(&mix[k]);
}

/* Refusals of the pixel reader: each names what is wrong and changes nothing. */
static void test_refusals(tw_scene *s)
{
    float *img = malloc(3 * W * H * sizeof *img);
    for (size_t i = 0; i < 3 * (size_t)W * H; i++) img[i] = 0.5f;
    tw_error e = {0};
    img[3 * (5 * W + 7) + 1] = NAN;
    tw_image_write_pfm(th_tmp("nan.pfm"), img, W, H, &e);
    img[3 * (5 * W + 7) + 1] = -0.25f;
    tw_image_write_pfm(th_tmp("neg.pfm"), img, W, H, &e);
    img[3 * (5 * W + 7) + 1] = 0.5f;
    tw_image_write_pfm(th_tmp("small.pfm"), img, W / 2, H, &e);
    tw_image_write_pfm(th_tmp("ok.pfm"), img, W, H, &e);
    struct { const char *file; uint32_t view; unsigned sub; tw_result code; const char *msg; }
    cases[] = {
        {"nan.pfm", 0, 1, TW_ERR_CORRUPT, "x=7, y=5"},
        {"neg.pfm", 0, 1, TW_ERR_CORRUPT, "negative"},
        {"small.pfm", 0, 1, TW_ERR_INVALID_ARGUMENT, "want 64x64"},
        {"ok.pfm", 1, 1, TW_ERR_RANGE, "view 1"},
        {"ok.pfm", 0, 0, TW_ERR_INVALID_ARGUMENT, "subpixels 0"},
        {"ok.pfm", 0, 17, TW_ERR_INVALID_ARGUMENT, "subpixels 17"},
        {"missing.pfm", 0, 1, TW_ERR_IO, "missing.pfm"},
    };
    tw_obs rows = {0};
    tw_obs_mix mix = {0};
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
        memset(&e, 0, sizeof e);
        tw_pixel_opts po = {.width = W, .height = H, .subpixels = cases[i].sub};
        tw_result r = tw_obs_read_pixels(s, cases[i].view, th_tmp(cases[i].file), &po, &rows,
                                         &mix, NULL, &e);
        CHECK(r == cases[i].code && strstr(e.message, cases[i].msg) && rows.count == 0 &&
                  mix.rows == 0,
              "%s view %u sub %u: code %d (want %d), message '%s' names '%s'", cases[i].file,
              cases[i].view, cases[i].sub, r, cases[i].code, e.message, cases[i].msg);
    }
    free(img);
}

int main(void)
{
    if (!th_tmp_init("tw_test_pixels")) return 1;
    build_sphere();
    tw_scene *s = write_scene(th_tmp("s.tws"));
    if (s) {
        test_dense(s);
        test_background(s);
        test_antialiased(s);
        test_refusals(s);
    }
    tw_scene_release(s);
    RINGS = 8, SEGS = 16; /* coarse, close: triangles cover several pixels */
    g_view.eye[2] = 3.5;
    build_sphere();
    s = write_scene(th_tmp("coarse.tws"));
    if (s) test_merge(s);
    tw_scene_release(s);
    if (!th_fail_count) th_run("rm -rf %s", th_tmp_dir);
    return th_finish("test_pixels");
}
