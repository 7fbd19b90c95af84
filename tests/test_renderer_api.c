/* test_renderer_api.c — the public forward-rendering API (include/triwave/render.h) on
 * scenes baked here by build/twgen (a unit sphere, cube L = 3, reference level 4):
 *   - closed form: a constant light L on the convex Lambertian albedo-1 sphere gives B = L
 *     on every front-facing vertex and 0 on back-facing ones, for a light given as a
 *     lat-long array (per channel), as haar and db2 coefficients at level 3 and at level 1,
 *     on every path (the tolerance is the one test_render_cli derives for this bake);
 *   - the same numbers as `twsolve render`: per-vertex radiance equal to the CLI's PLY to the
 *     last bit of its floats, and the image equal to the CLI's EXR, on the haar, tensor and
 *     reference paths and on view 1 of a two-view glossy scene;
 *   - a lat-long array equal (bit for bit) to the same pixels read from a PFM file;
 *   - Haar closed form = tensor path, 1 thread = 2 threads, a vertex range = the full render
 *     restricted to it (others 0), a custom camera equal to the view's;
 *   - statistics (size-limited writes), the progress callback and TW_STOPPED;
 *   - bad input: every refusal returns the documented code with a message naming what was
 *     wrong, and a failed light setter keeps the previous light. */
#include "tests/harness.h"
#include "tests/obj_sphere.h"

#include <unistd.h>

#include "io/envmap.h"
#include "tests/render_tensor_util.h"
#include "triwave/render.h"

static char tw_gen[1024], tw_solve[1024];

/* Writes a W × H colour PFM of the row-major, top-row-first pixels px (PFM stores the
 * bottom row first). */
static void write_pfm(const char *path, const float *px, int w, int h)
{
    FILE *fp = fopen(path, "wb");
    fprintf(fp, "PF\n%d %d\n-1.0\n", w, h);
    for (int y = h - 1; y >= 0; y--) fwrite(px + 3 * (size_t)y * w, sizeof(float), 3 * (size_t)w, fp);
    fclose(fp);
}

/* Fills a W × H lat-long array with a light that varies smoothly with direction. */
static void gradient(float *px, int w, int h)
{
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            float *p = px + 3 * ((size_t)y * w + x);
            p[0] = 0.2f + (float)y / h;
            p[1] = 0.3f + 0.5f * (float)x / w;
            p[2] = 0.5f + 0.4f * (float)sin(6.28318 * x / w);
        }
}

/* Reads the colours of an ASCII PLY written by twsolve render into *rgb (floats, as the file
 * holds them); returns the vertex count. */
static size_t read_ply(const char *path, float **rgb, double **pos)
{
    FILE *fp = fopen(path, "r");
    char line[512];
    size_t n = 0;
    *rgb = NULL;
    if (!fp) return 0;
    while (fgets(line, sizeof line, fp)) {
        sscanf(line, "element vertex %zu", &n);
        if (!strncmp(line, "end_header", 10)) break;
    }
    *rgb = malloc(3 * (n ? n : 1) * sizeof **rgb);
    if (pos) *pos = malloc(3 * (n ? n : 1) * sizeof **pos);
    for (size_t v = 0; v < n; v++) {
        float x, y, z;
        if (fscanf(fp, "%f %f %f %f %f %f", &x, &y, &z, &(*rgb)[3 * v], &(*rgb)[3 * v + 1],
                   &(*rgb)[3 * v + 2]) != 6) {
            n = v;
            break;
        }
        if (pos) (*pos)[3 * v] = x, (*pos)[3 * v + 1] = y, (*pos)[3 * v + 2] = z;
    }
    fclose(fp);
    return n;
}

/* Returns the number of values where (float)a differs from b. */
static size_t float_mismatches(const double *a, const float *b, size_t n)
{
    size_t bad = 0;
    for (size_t i = 0; i < n; i++) bad += (float)a[i] != b[i];
    return bad;
}

/* Renders r with request path/view into a malloc'd buffer (NULL on failure, message shown). */
static double *render(tw_renderer *r, int path, uint32_t view, size_t nv)
{
    double *rgb = malloc(3 * nv * sizeof *rgb);
    tw_renderer_request q = {.size = sizeof q, .path = path, .view = view};
    tw_error e = {0};
    tw_result rc = tw_renderer_vertices(r, &q, rgb, 3 * nv, NULL, &e);
    CHECK(rc == TW_OK, "render path %d view %u: %s", path, view, e.message);
    if (rc != TW_OK) free(rgb), rgb = NULL;
    return rgb;
}

/* Max |B − L_c| over front-facing vertices (n·ω_o > 0.1, eye (0,0,4), n = p) and max |B|
 * over back-facing ones (n·ω_o < −0.1). */
static void furnace(const double *rgb, const double *pos, size_t nv, const double L[3],
                    double *front_err, double *back, size_t *front)
{
    *front_err = 0, *back = 0, *front = 0;
    for (size_t v = 0; v < nv; v++) {
        const double *x = pos + 3 * v;
        double wo[3] = {-x[0], -x[1], 4 - x[2]};
        double len = sqrt(wo[0] * wo[0] + wo[1] * wo[1] + wo[2] * wo[2]);
        double c = (x[0] * wo[0] + x[1] * wo[1] + x[2] * wo[2]) / len;
        for (int ch = 0; ch < 3; ch++) {
            if (c > 0.1) *front_err = fmax(*front_err, fabs(rgb[3 * v + ch] - L[ch]) / L[ch]);
            else if (c < -0.1) *back = fmax(*back, fabs(rgb[3 * v + ch]));
        }
        *front += c > 0.1;
    }
}

/* The closed form: constant lights as arrays and as coefficients on every path. */
static void test_closed_form(const char *dir, const double *pos, size_t nv)
{
    char s[600], t[600];
    snprintf(s, sizeof s, "%s/s.tws", dir);
    snprintf(t, sizeof t, "%s/h.twt", dir);
    tw_renderer *r = NULL;
    tw_error e = {0};
    tw_renderer_options o = {.size = sizeof o, .threads = 2};
    CHECK(tw_renderer_open(s, t, &o, &r, &e) == TW_OK, "open with tensor: %s", e.message);
    if (!r) return;
    /* per-channel constant lat-long array */
    const double L[3] = {0.5, 1.0, 2.0};
    float *px = malloc(64 * 32 * 3 * sizeof *px);
    for (int i = 0; i < 64 * 32; i++)
        for (int c = 0; c < 3; c++) px[3 * i + c] = (float)L[c];
    CHECK(tw_renderer_set_light_latlong(r, px, 64, 32, &e) == TW_OK, "latlong: %s", e.message);
    /* test_render_cli bounds |B − 1| by 2e-2 for this bake (4 rays per texel on an 8×8 cube,
     * resampling coverage error); the relative error is scale-free, so the same bound holds */
    const int paths[3] = {TW_RENDERER_PATH_HAAR, TW_RENDERER_PATH_TENSOR,
                          TW_RENDERER_PATH_REFERENCE};
    for (int p = 0; p < 3; p++) {
        double *rgb = render(r, paths[p], 0, nv);
        if (!rgb) continue;
        double fe, back;
        size_t front;
        furnace(rgb, pos, nv, L, &fe, &back, &front);
        CHECK(front > 50 && fe < 2e-2 && back == 0, "constant (0.5, 1, 2) lat-long array, path "
              "%d: max |B/L - 1| = %.3g over %zu front vertices, back max %.3g", paths[p], fe,
              front, back);
        printf("closed form B = L, lat-long array, path %d: max |B/L - 1| = %.2e (%zu vertices)\n",
               paths[p], fe, front);
        free(rgb);
    }
    /* coefficients: a constant c on a face is its coarsest scaling coefficient c (the basis
     * is orthonormal on the unit square, φ = 1), in haar and in db2, at level 3 and level 1 */
    const char *fam[2] = {"haar", "db2"};
    const unsigned lev[2] = {3, 1};
    for (int f = 0; f < 2; f++)
        for (int l = 0; l < 2; l++) {
            uint32_t idx[6];
            double cf[18];
            for (int k = 0; k < 6; k++) {
                idx[k] = (uint32_t)k << (2 * lev[l]);
                for (int c = 0; c < 3; c++) cf[3 * k + c] = L[c];
            }
            tw_result rc = tw_renderer_set_light_coeffs(r, TW_DOMAIN_CUBE, lev[l], fam[f], 6, idx,
                                                        cf, &e);
            CHECK(rc == TW_OK, "coeffs %s L%u: %s", fam[f], lev[l], e.message);
            for (int p = 0; rc == TW_OK && p < 3; p++) {
                double *rgb = render(r, paths[p], 0, nv);
                if (!rgb) continue;
                double fe, back;
                size_t front;
                furnace(rgb, pos, nv, L, &fe, &back, &front);
                CHECK(front > 50 && fe < 2e-2 && back == 0, "constant as %s coefficients at "
                      "level %u, path %d: max |B/L - 1| = %.3g, back %.3g", fam[f], lev[l],
                      paths[p], fe, back);
                free(rgb);
            }
        }
    free(px);
    tw_renderer_destroy(r);
}

/* The API against twsolve render on scene `scene` (view `view`): PLY and EXR bit for bit. */
static void test_against_cli(const char *dir, const char *scene, uint32_t view, const char *pfm)
{
    char s[600], t[600], ply[600], exr[600];
    snprintf(s, sizeof s, "%s/%s", dir, scene);
    snprintf(t, sizeof t, "%s/h.twt", dir);
    tw_renderer *r = NULL;
    tw_error e = {0};
    CHECK(tw_renderer_open(s, t, NULL, &r, &e) == TW_OK, "open %s: %s", scene, e.message);
    if (!r) return;
    CHECK(tw_renderer_set_light_file(r, pfm, &e) == TW_OK, "light file: %s", e.message);
    tw_renderer_info info = {.size = sizeof info};
    CHECK(tw_renderer_get_info(r, &info) == TW_OK && info.vertices > 100 && info.level == 3 &&
          info.reference_level == 4 && info.domain == TW_DOMAIN_CUBE && info.has_tensor &&
          !strcmp(info.family_light, "haar"), "info: %llu vertices, level %u",
          (unsigned long long)info.vertices, info.level);
    size_t nv = (size_t)info.vertices;
    const char *pname[3] = {"haar", "tensor", "reference"};
    const int paths[3] = {TW_RENDERER_PATH_HAAR, TW_RENDERER_PATH_TENSOR,
                          TW_RENDERER_PATH_REFERENCE};
    const unsigned W = 64, H = 48;
    for (int p = 0; p < 3; p++) {
        snprintf(ply, sizeof ply, "%s/cli_%s_%s.ply", dir, scene, pname[p]);
        snprintf(exr, sizeof exr, "%s/cli_%s_%s.exr", dir, scene, pname[p]);
        int rc = th_run("%s render --path %s --scene %s --tensor %s --light %s --view %u "
                        "--vertices %s -o %s --width %u --height %u -q", tw_solve, pname[p], s,
                        t, pfm, view, ply, exr, W, H);
        CHECK(rc == 0, "twsolve render --path %s on %s", pname[p], scene);
        float *cli = NULL;
        size_t n = read_ply(ply, &cli, NULL);
        double *api = render(r, paths[p], view, nv);
        if (api && n == nv) {
            size_t bad = float_mismatches(api, cli, 3 * nv);
            CHECK(bad == 0, "%s view %u %s path: API = twsolve render PLY in every float (%zu of "
                  "%zu differ)", scene, view, pname[p], bad, 3 * nv);
            /* the image: the API's draw of the same values = the CLI's EXR */
            float *rgba = malloc(4 * (size_t)W * H * sizeof *rgba);
            tw_image img;
            tw_error ie = {0};
            int ok = tw_renderer_draw(r, view, NULL, api, 3 * nv, W, H, rgba, 4 * (size_t)W * H,
                                      &e) == TW_OK &&
                     tw_image_read(exr, NULL, &img, &ie) == TW_OK;
            size_t diff = 0, covered = 0;
            if (ok) {
                for (size_t q = 0; q < (size_t)W * H; q++) {
                    for (int c = 0; c < 3; c++) diff += rgba[4 * q + c] != img.rgb[3 * q + c];
                    covered += rgba[4 * q + 3] == 1.0f;
                    diff += rgba[4 * q + 3] == 0.0f &&
                            (rgba[4 * q] || rgba[4 * q + 1] || rgba[4 * q + 2]);
                }
                tw_image_free(&img);
            }
            CHECK(ok && diff == 0 && covered > 100, "%s view %u %s path: API image = twsolve "
                  "render EXR (%zu values differ, %zu covered pixels): %s%s", scene, view,
                  pname[p], diff, covered, e.message, ie.message);
            free(rgba);
        } else {
            CHECK(0, "%s %s: PLY has %zu vertices, want %zu", scene, pname[p], n, nv);
        }
        free(api);
        free(cli);
    }
    tw_renderer_destroy(r);
}

/* Haar = tensor, threads, ranges, cameras, array = file, stats and progress. */
static int progress_calls;
static uint64_t progress_last, progress_total;
static int progress_stop_at;

/* Counts calls; returns nonzero at call progress_stop_at (0: never). */
static int on_progress(void *user, uint64_t done, uint64_t total)
{
    (void)user;
    progress_calls++;
    progress_last = done, progress_total = total;
    return progress_stop_at && progress_calls >= progress_stop_at;
}

static void test_properties(const char *dir, const char *pfm, const float *px, int w, int h)
{
    char s[600], t[600];
    snprintf(s, sizeof s, "%s/g.tws", dir);
    snprintf(t, sizeof t, "%s/h.twt", dir);
    tw_renderer *r = NULL;
    tw_error e = {0};
    tw_renderer_options o = {.size = sizeof o, .threads = 1};
    CHECK(tw_renderer_open(s, t, &o, &r, &e) == TW_OK, "open g.tws: %s", e.message);
    if (!r) return;
    tw_renderer_info info = {.size = sizeof info};
    tw_renderer_get_info(r, &info);
    size_t nv = (size_t)info.vertices;
    CHECK(tw_renderer_set_light_file(r, pfm, &e) == TW_OK, "light file: %s", e.message);
    double *file_h = render(r, TW_RENDERER_PATH_HAAR, 1, nv);
    double *file_t = render(r, TW_RENDERER_PATH_TENSOR, 1, nv);
    double *file_r = render(r, TW_RENDERER_PATH_REFERENCE, 1, nv);
    CHECK(tw_renderer_set_light_latlong(r, px, (unsigned)w, (unsigned)h, &e) == TW_OK,
          "latlong: %s", e.message);
    double *arr_h = render(r, TW_RENDERER_PATH_HAAR, 1, nv);
    double *arr_r = render(r, TW_RENDERER_PATH_REFERENCE, 1, nv);
    if (file_h && file_t && file_r && arr_h && arr_r) {
        CHECK(!memcmp(file_h, arr_h, 3 * nv * sizeof *arr_h) &&
              !memcmp(file_r, arr_r, 3 * nv * sizeof *arr_r),
              "lat-long array = the same pixels read from a PFM (haar and reference, bit for bit)");
        /* Haar closed form and the exact haar tensor compute the same sum in another order */
        double d = 0, m = 0;
        for (size_t i = 0; i < 3 * nv; i++)
            d = fmax(d, fabs(file_h[i] - file_t[i])), m = fmax(m, fabs(file_h[i]));
        CHECK(m > 0.1 && d <= 1e-12 * m, "haar closed form = tensor path: max diff %.3g (max "
              "|B| %.3g)", d, m);
        printf("haar closed form vs haar tensor, glossy view 1: max |difference| %.2e\n", d);
        /* the wavelet render approximates the reference (L = 3 against L_ref = 4): a sanity
         * bound, not a precision claim */
        double dr = 0;
        for (size_t i = 0; i < 3 * nv; i++) dr = fmax(dr, fabs(file_h[i] - file_r[i]));
        CHECK(dr < 0.25 * m, "haar vs reference: max diff %.3g of max %.3g", dr, m);
    }
    /* 2 threads = 1 thread */
    tw_renderer_options o2 = {.size = sizeof o2, .threads = 2};
    CHECK(tw_renderer_set_options(r, &o2, &e) == TW_OK, "set_options: %s", e.message);
    double *t2 = render(r, TW_RENDERER_PATH_HAAR, 1, nv);
    CHECK(t2 && arr_h && !memcmp(t2, arr_h, 3 * nv * sizeof *t2), "threads 2 = threads 1");
    /* a vertex range: the same values inside, 0 outside */
    double *part = malloc(3 * nv * sizeof *part);
    for (size_t i = 0; i < 3 * nv; i++) part[i] = -7;
    tw_renderer_request q = {.size = sizeof q, .path = TW_RENDERER_PATH_TENSOR, .view = 1,
                             .first_vertex = 40, .end_vertex = 90};
    tw_renderer_stats st = {.size = sizeof st};
    CHECK(tw_renderer_vertices(r, &q, part, 3 * nv, &st, &e) == TW_OK, "range: %s", e.message);
    if (file_t) {
        size_t bad = 0;
        for (size_t v = 0; v < nv; v++)
            for (int c = 0; c < 3; c++) {
                double want = v >= 40 && v < 90 ? file_t[3 * v + c] : 0;
                bad += fabs(part[3 * v + c] - want) > 1e-12 * fabs(want);
            }
        CHECK(bad == 0, "vertex range 40:90 = the full render there, 0 elsewhere (%zu bad)", bad);
    }
    CHECK(st.vertices_evaluated == nv && st.path == TW_RENDERER_PATH_TENSOR && st.light_kept > 0 &&
          st.nnz_v > 0 && st.nnz_rho > 0 && st.tensor_entries_visited > 0 &&
          st.total_seconds >= st.eval_seconds, "stats: %llu evaluated, %llu light kept",
          (unsigned long long)st.vertices_evaluated, (unsigned long long)st.light_kept);
    /* a shorter stats struct: nothing written past its size */
    tw_renderer_stats st2;
    memset(&st2, 0x5a, sizeof st2);
    st2.size = offsetof(tw_renderer_stats, negative_outputs);
    CHECK(tw_renderer_vertices(r, NULL, part, 3 * nv, &st2, &e) == TW_OK, "short stats");
    unsigned char *tail = (unsigned char *)&st2 + st2.size;
    int untouched = 1;
    for (size_t i = 0; i < sizeof st2 - st2.size; i++) untouched &= tail[i] == 0x5a;
    CHECK(untouched && st2.path == TW_RENDERER_PATH_TENSOR, "stats of a shorter size: the tail "
          "is untouched");
    /* budgets through the options: budget_l = 10 keeps 10 coefficients */
    tw_renderer_options ob = {.size = sizeof ob, .budget_l = 10};
    tw_renderer_set_options(r, &ob, &e);
    tw_renderer_stats sb = {.size = sizeof sb};
    CHECK(tw_renderer_vertices(r, NULL, part, 3 * nv, &sb, &e) == TW_OK && sb.light_kept == 10,
          "budget_l 10: %llu kept", (unsigned long long)sb.light_kept);
    /* a custom camera equal to view 1's draws the same image */
    tw_renderer_camera cam;
    CHECK(tw_renderer_view_camera(r, 1, &cam, &e) == TW_OK && cam.fov_deg == 40,
          "view 1's camera (fov %g)", cam.fov_deg);
    float *a = malloc(4 * 32 * 24 * sizeof *a), *b = malloc(4 * 32 * 24 * sizeof *b);
    tw_renderer_request q1 = {.size = sizeof q1, .view = 1};
    CHECK(tw_renderer_image(r, &q1, NULL, 32, 24, a, 4 * 32 * 24, NULL, &e) == TW_OK &&
          tw_renderer_image(r, &q1, &cam, 32, 24, b, 4 * 32 * 24, NULL, &e) == TW_OK &&
          !memcmp(a, b, 4 * 32 * 24 * sizeof *a), "image: camera of view 1 = view 1");
    cam.eye[0] += 0.5;
    CHECK(tw_renderer_image(r, &q1, &cam, 32, 24, b, 4 * 32 * 24, NULL, &e) == TW_OK &&
          memcmp(a, b, 4 * 32 * 24 * sizeof *a), "image: another camera, another image");
    free(a), free(b);
    /* progress: the reference path reports per chunk, ends at the total, and stops */
    tw_renderer_options op = {.size = sizeof op, .progress = on_progress};
    tw_renderer_set_options(r, &op, &e);
    progress_calls = 0, progress_stop_at = 0;
    tw_renderer_request qr = {.size = sizeof qr, .path = TW_RENDERER_PATH_REFERENCE};
    CHECK(tw_renderer_vertices(r, &qr, part, 3 * nv, NULL, &e) == TW_OK && progress_calls >= 1 &&
          progress_last == nv && progress_total == nv, "progress: %d calls, last %llu of %llu",
          progress_calls, (unsigned long long)progress_last, (unsigned long long)progress_total);
    progress_calls = 0, progress_stop_at = 1;
    tw_result rc = tw_renderer_vertices(r, &qr, part, 3 * nv, NULL, &e);
    CHECK(rc == TW_STOPPED && progress_calls == 1, "progress returning 1 stops: %d after %d calls",
          (int)rc, progress_calls);
    free(part);
    free(t2), free(file_h), free(file_t), free(file_r), free(arr_h), free(arr_r);
    tw_renderer_destroy(r);
}

/* Expects rc == want and a message containing `needle`. */
static void expect(tw_result rc, tw_result want, const tw_error *e, const char *needle,
                   const char *what)
{
    CHECK(rc == want && strstr(e->message, needle), "%s: result %d (want %d), message '%s' "
          "names '%s'", what, (int)rc, (int)want, e->message, needle);
}

static void test_bad_input(const char *dir, const float *px)
{
    char s[600], t[600], d[600], m[600], sd[600];
    snprintf(s, sizeof s, "%s/s.tws", dir);
    snprintf(t, sizeof t, "%s/h.twt", dir);
    snprintf(d, sizeof d, "%s/d.twt", dir);
    snprintf(m, sizeof m, "%s/missing.tws", dir);
    snprintf(sd, sizeof sd, "%s/sd.tws", dir);
    tw_renderer *r = (tw_renderer *)&r;
    tw_error e = {0};
    expect(tw_renderer_open(s, d, NULL, &r, &e), TW_ERR_INVALID_ARGUMENT, &e, "family",
           "db2 tensor on a haar scene");
    CHECK(r == NULL, "failed open leaves *out NULL");
    expect(tw_renderer_open(m, NULL, NULL, &r, &e), TW_ERR_IO, &e, "missing.tws", "missing scene");
    expect(tw_renderer_open(sd, NULL, NULL, &r, &e), TW_ERR_INVALID_ARGUMENT, &e, "needs --tensor",
           "db2 scene without a tensor");
    expect(tw_renderer_open(NULL, NULL, NULL, &r, &e), TW_ERR_INVALID_ARGUMENT, &e, "scene_path",
           "NULL scene path");
    tw_renderer_options o = {.size = sizeof o, .ref_sub = 9};
    expect(tw_renderer_open(s, NULL, &o, &r, &e), TW_ERR_INVALID_ARGUMENT, &e, "ref_sub", "ref_sub 9");
    o = (tw_renderer_options){.size = sizeof o, .latlong_convention = 7};
    expect(tw_renderer_open(s, NULL, &o, &r, &e), TW_ERR_INVALID_ARGUMENT, &e, "latlong", "latlong 7");
    o = (tw_renderer_options){.size = sizeof o, .budget_l = (uint64_t)1 << 31};
    expect(tw_renderer_open(s, NULL, &o, &r, &e), TW_ERR_INVALID_ARGUMENT, &e, "budget_l", "budget_l");
    o = (tw_renderer_options){.size = sizeof o, .eps = -1};
    expect(tw_renderer_open(s, NULL, &o, &r, &e), TW_ERR_INVALID_ARGUMENT, &e, "eps", "eps -1");
    o = (tw_renderer_options){.size = 3};
    expect(tw_renderer_open(s, NULL, &o, &r, &e), TW_ERR_INVALID_ARGUMENT, &e, "size", "size 3");
    tw_renderer_destroy(NULL);
    /* a caller built against a shorter struct: the fields past its size are not read */
    tw_renderer_options old;
    memset(&old, 0xff, sizeof old);
    old.size = offsetof(tw_renderer_options, budget_l);
    old.threads = 1;
    CHECK(tw_renderer_open(s, NULL, &old, &r, &e) == TW_OK, "options of an older size: %s",
          e.message);
    tw_renderer_destroy(r);
    CHECK(tw_renderer_open(s, NULL, NULL, &r, &e) == TW_OK, "open without tensor: %s", e.message);
    if (!r) return;
    tw_renderer_info info = {.size = sizeof info};
    tw_renderer_get_info(r, &info);
    size_t nv = (size_t)info.vertices;
    double *rgb = malloc(3 * nv * sizeof *rgb);
    expect(tw_renderer_vertices(r, NULL, rgb, 3 * nv, NULL, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "no light", "render before a light");
    float *bad = malloc(64 * 32 * 3 * sizeof *bad);
    memcpy(bad, px, 64 * 32 * 3 * sizeof *bad);
    bad[3 * (5 * 64 + 7) + 1] = NAN;
    expect(tw_renderer_set_light_latlong(r, bad, 64, 32, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "pixel (x=7, y=5) channel G is NaN", "NaN pixel");
    bad[3 * (5 * 64 + 7) + 1] = -0.5f;
    expect(tw_renderer_set_light_latlong(r, bad, 64, 32, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "negative", "negative pixel");
    expect(tw_renderer_set_light_latlong(r, px, 64, 30, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "64 x 30", "not 2:1");
    expect(tw_renderer_set_light_latlong(r, NULL, 64, 32, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "NULL", "NULL array");
    snprintf(m, sizeof m, "%s/missing.exr", dir);
    expect(tw_renderer_set_light_file(r, m, &e), TW_ERR_IO, &e, "missing.exr", "missing light");
    uint32_t idx[2] = {5, 3};
    double cf[6] = {1, 1, 1, 1, 1, 1};
    expect(tw_renderer_set_light_coeffs(r, TW_DOMAIN_CUBE, 3, "haar", 2, idx, cf, &e),
           TW_ERR_INVALID_ARGUMENT, &e, "ascending", "indices not ascending");
    idx[0] = 1, idx[1] = 384;
    expect(tw_renderer_set_light_coeffs(r, TW_DOMAIN_CUBE, 3, "haar", 2, idx, cf, &e),
           TW_ERR_INVALID_ARGUMENT, &e, "index[1] = 384", "index outside the domain");
    expect(tw_renderer_set_light_coeffs(r, TW_DOMAIN_CUBE, 4, "haar", 1, idx, cf, &e),
           TW_ERR_INVALID_ARGUMENT, &e, "level 4", "level finer than the scene");
    expect(tw_renderer_set_light_coeffs(r, TW_DOMAIN_OCTA, 3, "haar", 1, idx, cf, &e),
           TW_ERR_INVALID_ARGUMENT, &e, "octa", "another domain");
    expect(tw_renderer_set_light_coeffs(r, TW_DOMAIN_CUBE, 3, "wavy7", 1, idx, cf, &e),
           TW_ERR_NOT_FOUND, &e, "wavy7", "unknown family");
    cf[1] = INFINITY;
    expect(tw_renderer_set_light_coeffs(r, TW_DOMAIN_CUBE, 3, "haar", 1, idx, cf, &e),
           TW_ERR_INVALID_ARGUMENT, &e, "rgb[1]", "infinite coefficient");
    /* a failed setter keeps the light; clamp_negative accepts the negative pixel as 0 */
    expect(tw_renderer_vertices(r, NULL, rgb, 3 * nv, NULL, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "no light", "still no light after failed setters");
    CHECK(tw_renderer_set_light_latlong(r, px, 64, 32, &e) == TW_OK, "good light");
    double *before = render(r, TW_RENDERER_PATH_HAAR, 0, nv);
    expect(tw_renderer_set_light_latlong(r, bad, 64, 32, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "negative", "negative pixel again");
    double *after = render(r, TW_RENDERER_PATH_HAAR, 0, nv);
    CHECK(before && after && !memcmp(before, after, 3 * nv * sizeof *after),
          "a failed setter keeps the previous light");
    tw_renderer_options oc = {.size = sizeof oc, .clamp_negative = 1};
    CHECK(tw_renderer_set_options(r, &oc, &e) == TW_OK &&
          tw_renderer_set_light_latlong(r, bad, 64, 32, &e) == TW_OK, "clamp_negative: %s",
          e.message);
    CHECK(tw_renderer_set_light_latlong(r, px, 64, 32, &e) == TW_OK, "good light again");
    /* requests */
    tw_renderer_request q = {.size = sizeof q, .view = 1};
    expect(tw_renderer_vertices(r, &q, rgb, 3 * nv, NULL, &e), TW_ERR_RANGE, &e,
           "the scene has 1 view", "view 1 of a one-view scene");
    q = (tw_renderer_request){.size = sizeof q, .first_vertex = 3, .end_vertex = nv + 1};
    expect(tw_renderer_vertices(r, &q, rgb, 3 * nv, NULL, &e), TW_ERR_RANGE, &e, "vertices",
           "range past the end");
    q = (tw_renderer_request){.size = sizeof q, .path = TW_RENDERER_PATH_REFERENCE,
                              .first_vertex = 0, .end_vertex = 5};
    expect(tw_renderer_vertices(r, &q, rgb, 3 * nv, NULL, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "reference path renders every vertex", "range on the reference path");
    q = (tw_renderer_request){.size = sizeof q, .path = TW_RENDERER_PATH_TENSOR};
    expect(tw_renderer_vertices(r, &q, rgb, 3 * nv, NULL, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "without a tensor", "tensor path without a tensor");
    q = (tw_renderer_request){.size = sizeof q, .path = 9};
    expect(tw_renderer_vertices(r, &q, rgb, 3 * nv, NULL, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "path = 9", "unknown path");
    expect(tw_renderer_vertices(r, NULL, rgb, 3 * nv - 1, NULL, &e), TW_ERR_INVALID_ARGUMENT, &e,
           "rgb_count", "short buffer");
    float img[4 * 8 * 8];
    expect(tw_renderer_draw(r, 0, NULL, rgb, 3 * nv, 8, 8, img, 4 * 8 * 8 - 1, &e),
           TW_ERR_INVALID_ARGUMENT, &e, "rgba_count", "short image");
    tw_renderer_camera cam = {{0, 0, 4}, {0, 0, 4}, {0, 1, 0}, 40};
    CHECK(tw_renderer_draw(r, 0, &cam, rgb, 3 * nv, 8, 8, img, 4 * 8 * 8, &e) ==
          TW_ERR_INVALID_ARGUMENT, "degenerate camera refused: %s", e.message);
    expect(tw_renderer_draw(r, 3, NULL, rgb, 3 * nv, 8, 8, img, 4 * 8 * 8, &e), TW_ERR_RANGE, &e,
           "view 3", "draw of a missing view");
    tw_renderer_info small = {.size = 4};
    CHECK(tw_renderer_get_info(r, &small) == TW_ERR_INVALID_ARGUMENT, "info size 4 refused");
    free(before), free(after), free(bad), free(rgb);
    tw_renderer_destroy(r);
}

int main(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    snprintf(tw_gen, sizeof tw_gen, "%s/%s/twgen", root ? root : ".", b ? b : "build");
    snprintf(tw_solve, sizeof tw_solve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    const char *dir = th_tmp_init("tw_test_renderer_api");
    CHECK(dir != NULL, "scratch directory");
    if (!dir) return th_finish("test_renderer_api");
    FILE *fp = fopen(th_tmp("sphere.obj"), "w");
    th_obj_sphere(fp, 12, 24);
    fclose(fp);
    const int W = 64, H = 32;
    float *grad = malloc(3 * (size_t)W * H * sizeof *grad);
    gradient(grad, W, H);
    char pfm[600];
    snprintf(pfm, sizeof pfm, "%s", th_tmp("grad.pfm"));
    write_pfm(pfm, grad, W, H);
    const char *bake = "--domain cube --res 8 --rays-per-texel 4 --reference-level 4 -q";
    int rc = th_run("%s scene %s %s --family-v haar --family-rho haar --brdf lambert:1 --camera "
                    "0,0,4:0,0,0 -o %s >/dev/null", tw_gen, th_tmp("sphere.obj"), bake,
                    th_tmp("s.tws"));
    CHECK(rc == 0, "bake the Lambertian sphere");
    rc = th_run("%s scene %s %s --family-v haar --family-rho haar --brdf ggx:0.4 --camera "
                "0,0,4:0,0,0 --camera 3,1.5,2.5:0,0.2,0:0,1,0:40 -o %s >/dev/null", tw_gen,
                th_tmp("sphere.obj"), bake, th_tmp("g.tws"));
    CHECK(rc == 0, "bake the two-view glossy sphere");
    rc = th_run("%s scene %s --domain cube --res 8 --rays-per-texel 1 -q --family-v db2 "
                "--family-rho db2 --brdf lambert:1 --camera 0,0,4:0,0,0 -o %s >/dev/null", tw_gen,
                th_tmp("sphere.obj"), th_tmp("sd.tws"));
    CHECK(rc == 0, "bake a db2 sphere");
    free(make_tensor(dir, "h.twt", "haar", 3, TW_TENSOR_SEPARABLE));
    free(make_tensor(dir, "d.twt", "db2", 3, TW_TENSOR_SEPARABLE));
    /* vertex positions for the closed form, from the CLI's PLY of the same scene */
    float *unused = NULL;
    double *pos = NULL;
    rc = th_run("%s render --path haar --scene %s --light %s --vertices %s -q", tw_solve,
                th_tmp("s.tws"), pfm, th_tmp("pos.ply"));
    size_t nv = read_ply(th_tmp("pos.ply"), &unused, &pos);
    CHECK(rc == 0 && nv == 2 + 11 * 24, "positions: %zu vertices", nv);
    if (th_fail_count == 0) {
        test_closed_form(dir, pos, nv);
        test_against_cli(dir, "s.tws", 0, pfm);
        test_against_cli(dir, "g.tws", 1, pfm);
        test_properties(dir, pfm, grad, W, H);
        test_bad_input(dir, grad);
    }
    free(unused), free(pos), free(grad);
    if (!th_fail_count) th_run("rm -rf %s", dir);
    else printf("kept %s for inspection\n", dir);
    return th_finish("test_renderer_api");
}
