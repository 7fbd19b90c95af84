/* test_observe.c — observations for inverse rendering (solver/observe/).
 *
 * References, none produced by the code under test: ray–sphere geometry in closed form for
 * visibility (a unit sphere in front of a plane, vertices whose eye ray passes through the
 * sphere are hidden, rays clear of it by a margin see the plane); for an image read back,
 * a ray caster written here (the camera ray through the pixel centre, Möller–Trumbore
 * against every triangle, world-space barycentrics) and the interpolation bound it gives
 * (the value lies within B over the vertex and the hit triangle); RGBA files written through OpenEXR's own C RGBA
 * interface for alpha; hand-written ascii and binary PLY bytes; and the normal
 * distribution's moments for the noise, with tolerances of 5 standard errors of the
 * estimate at the sample size used. */
#include <ImfCRgbaFile.h>
#include <unistd.h>

#include "io/envmap.h"
#include "solver/observe/obs_internal.h"
#include "solver/render/raster_internal.h"
#include "tests/harness.h"
#include "tests/ref_raycast.h"
#include "triwave/scene.h"

/* ---- a scene written through the scene writer ---------------------------------------- */

/* A mesh being built. */
typedef struct mesh {
    size_t nv, nt;           /* vertices, triangles */
    float pos[3 * 4096];     /* positions */
    float nrm[3 * 4096];     /* normals */
    uint32_t tri[3 * 8192];  /* triangles */
} mesh;

/* Appends a vertex; returns its index. */
static uint32_t mesh_vertex(mesh *m, double x, double y, double z, double nx, double ny,
                            double nz)
{
    float *p = m->pos + 3 * m->nv, *n = m->nrm + 3 * m->nv;
    p[0] = (float)x, p[1] = (float)y, p[2] = (float)z;
    n[0] = (float)nx, n[1] = (float)ny, n[2] = (float)nz;
    return (uint32_t)m->nv++;
}

/* Appends triangle (a, b, c). */
static void mesh_tri(mesh *m, uint32_t a, uint32_t b, uint32_t c)
{
    uint32_t *t = m->tri + 3 * m->nt++;
    t[0] = a, t[1] = b, t[2] = c;
}

/* Adds a UV sphere of radius 1 at the origin (rings × segs); returns its first vertex. */
static uint32_t add_sphere(mesh *m, int rings, int segs)
{
    uint32_t first = (uint32_t)m->nv, north = mesh_vertex(m, 0, 1, 0, 0, 1, 0);
    for (int r = 1; r < rings; r++)
        for (int s = 0; s < segs; s++) {
            double th = M_PI * r / rings, ph = 2 * M_PI * s / segs;
            double x = sin(th) * cos(ph), y = cos(th), z = sin(th) * sin(ph);
            mesh_vertex(m, x, y, z, x, y, z);
        }
    uint32_t south = mesh_vertex(m, 0, -1, 0, 0, -1, 0), ring0 = north + 1;
    for (int s = 0; s < segs; s++)
        mesh_tri(m, north, ring0 + (uint32_t)((s + 1) % segs), ring0 + (uint32_t)s);
    for (int r = 0; r < rings - 2; r++)
        for (int s = 0; s < segs; s++) {
            uint32_t a = ring0 + (uint32_t)(r * segs + s);
            uint32_t b = ring0 + (uint32_t)(r * segs + (s + 1) % segs);
            mesh_tri(m, a, b, b + (uint32_t)segs);
            mesh_tri(m, a, b + (uint32_t)segs, a + (uint32_t)segs);
        }
    for (int s = 0; s < segs; s++) {
        uint32_t base = ring0 + (uint32_t)((rings - 2) * segs);
        mesh_tri(m, base + (uint32_t)s, base + (uint32_t)((s + 1) % segs), south);
    }
    return first;
}

/* Adds an n × n grid on the plane z = z0 over [-h, h]², normal +Z; returns its first vertex. */
static uint32_t add_plane(mesh *m, int n, double h, double z0)
{
    uint32_t first = (uint32_t)m->nv;
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++)
            mesh_vertex(m, -h + 2 * h * i / (n - 1), -h + 2 * h * j / (n - 1), z0, 0, 0, 1);
    for (int j = 0; j + 1 < n; j++)
        for (int i = 0; i + 1 < n; i++) {
            uint32_t a = first + (uint32_t)(j * n + i);
            mesh_tri(m, a, a + 1, a + 1 + (uint32_t)n);
            mesh_tri(m, a, a + 1 + (uint32_t)n, a + (uint32_t)n);
        }
    return first;
}

/* Writes mesh m with `nviews` views and empty V / ρ̃ rows as a scene at path and opens it. */
static tw_scene *write_scene(const char *path, const mesh *m, const tw_scene_view *views,
                             uint32_t nviews)
{
    tw_scene_info info;
    tw_scene_info_defaults(&info);
    info.vertex_count = m->nv;
    info.triangle_count = m->nt;
    tw_domain_init(&info.domain, TW_DOMAIN_CUBE, 1);
    strcpy(info.family_v, "haar");
    strcpy(info.family_rho, "haar");
    info.chunk_vertices = (uint32_t)m->nv;
    tw_error e = {0};
    tw_scene_writer *w = NULL;
    tw_scene *s = NULL;
    tw_result r = tw_scene_writer_create_views(path, &info, views, nviews, m->pos, m->nrm,
                                               m->tri, 1, &w, &e);
    uint64_t *off = calloc(m->nv + 1, sizeof *off);
    float *kept = malloc(m->nv * sizeof *kept);
    for (size_t v = 0; v < m->nv; v++) kept[v] = 1;
    tw_scene_coeffs c = {0, (uint32_t)m->nv, off, NULL, NULL, NULL}, rho[4];
    const float *kr[4];
    for (uint32_t k = 0; k < nviews; k++) rho[k] = c, kr[k] = kept;
    if (r == TW_OK) r = tw_scene_writer_add_chunk_views(w, &c, rho, kept, kr, NULL, &e);
    if (r == TW_OK) r = tw_scene_writer_finish(w, &e);
    tw_scene_writer_destroy(w);
    if (r == TW_OK) r = tw_scene_open(path, &s, &e);
    CHECK(r == TW_OK, "scene %s written and opened: %s", path, e.message);
    free(off);
    free(kept);
    return s;
}

/* ---- visibility ------------------------------------------------------------------------ */

/* Returns the distance from the origin to the segment from eye to p. */
static double segment_distance(const double eye[3], const float p[3])
{
    double d[3] = {p[0] - eye[0], p[1] - eye[1], p[2] - eye[2]};
    double dd = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    double t = -(eye[0] * d[0] + eye[1] * d[1] + eye[2] * d[2]) / dd;
    t = t < 0 ? 0 : t > 1 ? 1 : t;
    double q[3] = {eye[0] + t * d[0], eye[1] + t * d[1], eye[2] + t * d[2]};
    return sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
}

/* Returns 1 when p projects (by the camera math written out here, not the rasterizer's)
 * at least `margin` pixels inside a width × height image of view vw. */
static int inside_image(const tw_scene_view *vw, unsigned width, unsigned height,
                        const float p[3], double margin)
{
    double f[3], r[3], u[3], d[3];
    th_camera_frame(vw, f, r, u);
    for (int a = 0; a < 3; a++) d[a] = p[a] - vw->eye[a];
    double z = d[0] * f[0] + d[1] * f[1] + d[2] * f[2];
    if (z <= 0) return 0;
    double t = tan(vw->fov_deg * M_PI / 360), asp = (double)width / height;
    double sx = ((d[0] * r[0] + d[1] * r[1] + d[2] * r[2]) / (z * t * asp) * 0.5 + 0.5) * width;
    double sy = (0.5 - (d[0] * u[0] + d[1] * u[1] + d[2] * u[2]) / (z * t) * 0.5) * height;
    return sx >= margin && sx <= width - margin && sy >= margin && sy <= height - margin;
}

/* Casts the camera ray of view vw through the centre of pixel `pixel` of a width × height
 * image against every triangle (tests/ref_raycast.h) and writes the colour interpolated at
 * the nearest hit to out and the hit triangle's vertices to tv; returns 0 on no hit. */
static int raycast(const tw_scene_view *vw, unsigned width, unsigned height, int64_t pixel,
                   const float *pos, const uint32_t *tri, size_t nt, const double *colors,
                   double out[3], uint32_t tv[3])
{
    double d[3];
    th_camera_ray(vw, width, height, (double)(pixel % width) + 0.5,
                  (double)(pixel / width) + 0.5, d);
    return th_ray_nearest(vw->eye, d, pos, tri, nt, colors, out, tv);
}

/* Checks observations o of view `view` against the ray cast of each one's pixel (the image
 * value to float precision) and the interpolation bound: the value lies within the range
 * of B over v and the hit triangle's vertices.  Returns the largest |obs − B_v| relative to
 * B_v; *within2 (may be NULL) counts values also inside v's two-ring spread (lo/hi). */
static double check_against_raycast(const tw_obs *o, uint32_t view, const tw_scene_view *vw,
                                    unsigned W, unsigned H, const int64_t *pix,
                                    const float *pos, const uint32_t *tri, size_t nt,
                                    const double *rgb, const char *what)
{
    size_t exact = 0, bounded = 0, n = 0;
    double worst = 0, worst_cast = 0;
    for (size_t i = 0; i < o->count; i++) {
        if (o->view[i] != view) continue;
        uint32_t v = o->vertex[i], tv[3];
        double cast[3];
        n++;
        if (!raycast(vw, W, H, pix[v], pos, tri, nt, rgb, cast, tv)) continue;
        int ok_e = 1, ok_b = 1;
        for (int c = 0; c < 3; c++) {
            double x = o->rgb[3 * i + c], b = rgb[3 * v + c], lo = b, hi = b;
            for (int k = 0; k < 3; k++)
                lo = fmin(lo, rgb[3 * tv[k] + c]), hi = fmax(hi, rgb[3 * tv[k] + c]);
            /* float image: 2^-24 relative per value, a few operations: 1e-5 */
            double tol = 1e-5 * fmax(fabs(b), fabs(cast[c])) + 1e-30;
            ok_e &= fabs(x - cast[c]) <= tol;
            ok_b &= x >= lo - tol && x <= hi + tol;
            worst_cast = fmax(worst_cast, fabs(x - cast[c]) / fmax(fabs(cast[c]), 1e-30));
            worst = fmax(worst, fabs(x - b) / fmax(fabs(b), 1e-30));
        }
        exact += ok_e, bounded += ok_b;
    }
    CHECK(n > 0 && exact == n, "%s: %zu of %zu observations equal the ray cast of their pixel "
          "(worst %.3g relative)", what, exact, n, worst_cast);
    CHECK(bounded == n, "%s: %zu of %zu within the range of B over v and the hit triangle",
          what, bounded, n);
    printf("%s: %zu observations, image value = ray cast to %.2g, |obs - B_v|/B_v up to %.3g "
           "(the interpolation error)\n", what, n, worst_cast, worst);
    return worst;
}

/* The scene of the visibility tests: sphere, plane behind it, a triangle behind view 0. */
static mesh g_mesh;
static uint32_t g_sphere0, g_sphere_n, g_plane0, g_plane_n, g_behind0;
static const tw_scene_view g_views[3] = {
    {{0, 0, 6}, {0, 0, 0}, {0, 1, 0}, 45},   /* in front: the sphere hides part of the plane */
    {{0, 0, -8}, {0, 0, 0}, {0, 1, 0}, 45},  /* behind the plane: it hides the whole sphere,
                                                and faces away from this eye */
    {{4, 3, 5}, {0, 0, -1}, {0, 1, 0}, 50},  /* oblique */
};

/* Checks tw_obs_visible_pixels on both views against the closed-form geometry. */
static void test_visibility(tw_scene *s)
{
    const unsigned W = 128, H = 128;
    int64_t *pix = malloc(g_mesh.nv * sizeof *pix);
    tw_error e = {0};
    tw_result r = tw_obs_visible_pixels(s, 0, W, H, pix, &e);
    CHECK(r == TW_OK, "visible pixels, view 0: %s", e.message);
    size_t hidden_ok = 0, hidden_n = 0, plane_ok = 0, plane_n = 0, front_ok = 0, front_n = 0,
           back_seen = 0, grazing_seen = 0, grazing_n = 0;
    for (uint32_t v = g_plane0; v < g_plane0 + g_plane_n; v++) {
        const float *p = g_mesh.pos + 3 * v;
        double d = segment_distance(g_views[0].eye, p);
        if (d < 0.95) hidden_n++, hidden_ok += pix[v] < 0;
        if (d > 1.05 && inside_image(&g_views[0], W, H, p, 1.0)) plane_n++, plane_ok += pix[v] >= 0;
        if (!inside_image(&g_views[0], W, H, p, -1.0)) CHECK(pix[v] < 0, "vertex %u outside", v);
    }
    for (uint32_t v = g_sphere0; v < g_sphere0 + g_sphere_n; v++) {
        const float *p = g_mesh.pos + 3 * v;
        double w[3] = {g_views[0].eye[0] - p[0], g_views[0].eye[1] - p[1],
                       g_views[0].eye[2] - p[2]};
        double c = (p[0] * w[0] + p[1] * w[1] + p[2] * w[2]) /
                   sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
        if (c > 0.5) front_n++, front_ok += pix[v] >= 0;
        else if (c > 0.2) grazing_n++, grazing_seen += pix[v] >= 0;
        if (c < -0.05) back_seen += pix[v] >= 0;
        if (pix[v] >= 0) {
            /* the pixel named contains the projection */
            tw_camera cam = {{0, 0, 6}, {0, 0, 0}, {0, 1, 0}, 45};
            tw_screen_vertex sv;
            tw_raster_project(&cam, W, H, p, 1, &sv, &e);
            CHECK(pix[v] == (int64_t)((int64_t)sv.y * W + (int64_t)sv.x), "pixel of %u", v);
        }
    }
    for (uint32_t v = g_behind0; v < g_behind0 + 3; v++)
        CHECK(pix[v] < 0, "vertex %u behind the camera is not seen", v);
    CHECK(hidden_n > 20 && hidden_ok == hidden_n,
          "plane vertices behind the sphere: %zu of %zu hidden", hidden_ok, hidden_n);
    CHECK(plane_n > 100 && plane_ok == plane_n, "plane vertices clear of the sphere: %zu of %zu "
          "seen", plane_ok, plane_n);
    CHECK(front_n > 50 && front_ok == front_n, "sphere vertices facing the camera (n.w > 0.5): "
          "%zu of %zu seen", front_ok, front_n);
    CHECK(back_seen == 0, "back of the sphere: %zu seen", back_seen);
    printf("visibility at %ux%u: %zu/%zu hidden plane vertices, %zu/%zu clear ones, %zu/%zu "
           "front sphere vertices seen, %zu/%zu at 0.2 < n.w <= 0.5 seen\n", W, H, hidden_ok,
           hidden_n, plane_ok, plane_n, front_ok, front_n, grazing_seen, grazing_n);
    /* view 1, from behind the plane: no sphere vertex is seen, the plane's centre is */
    r = tw_obs_visible_pixels(s, 1, W, H, pix, &e);
    CHECK(r == TW_OK, "visible pixels, view 1: %s", e.message);
    size_t sphere_seen = 0, centre_seen = 0, centre_n = 0;
    for (uint32_t v = g_sphere0; v < g_sphere0 + g_sphere_n; v++) sphere_seen += pix[v] >= 0;
    for (uint32_t v = g_plane0; v < g_plane0 + g_plane_n; v++) {
        const float *p = g_mesh.pos + 3 * v;
        if (fabs(p[0]) < 2 && fabs(p[1]) < 2) centre_n++, centre_seen += pix[v] >= 0;
    }
    size_t facing = 0;
    for (uint32_t v = g_sphere0; v < g_sphere0 + g_sphere_n; v++)
        facing += g_mesh.pos[3 * v + 2] < -0.3;
    CHECK(facing > 50 && sphere_seen == 0, "view 1: the plane hides the sphere (%zu seen, %zu "
          "facing the eye)", sphere_seen, facing);
    CHECK(centre_n > 10 && centre_seen == 0, "view 1: the plane faces away (%zu of %zu seen)",
          centre_seen, centre_n);
    r = tw_obs_visible_pixels(s, 3, W, H, pix, &e);
    CHECK(r == TW_ERR_RANGE && strstr(e.message, "view 3"), "view 3 of 3 refused: %s",
          e.message);
    free(pix);
}

/* ---- images read back ------------------------------------------------------------------ */

/* The per-vertex radiance of the read-back tests: smooth, positive, three channels. */
static void test_colors(double *rgb)
{
    for (size_t v = 0; v < g_mesh.nv; v++) {
        const float *p = g_mesh.pos + 3 * v;
        double b = 5 + 0.5 * p[0] + 0.25 * p[1] + 0.3 * p[2] + 0.5 * sin(3 * p[0]) * cos(2 * p[1]);
        rgb[3 * v] = b, rgb[3 * v + 1] = 0.8 * b, rgb[3 * v + 2] = 1.2 * b + 0.1 * p[2];
    }
}

/* Fills lo/hi (3·nv) with the min/max of each channel over the two-ring of each vertex. */
static void two_ring_bounds(const double *rgb, double *lo, double *hi)
{
    size_t n = 3 * g_mesh.nv;
    double *l1 = malloc(n * sizeof *l1), *h1 = malloc(n * sizeof *h1);
    memcpy(l1, rgb, n * sizeof *l1);
    memcpy(h1, rgb, n * sizeof *h1);
    for (int pass = 0; pass < 2; pass++) {
        const double *sl = pass ? l1 : rgb, *sh = pass ? h1 : rgb;
        double *dl = pass ? lo : l1, *dh = pass ? hi : h1;
        if (pass) memcpy(lo, l1, n * sizeof *lo), memcpy(hi, h1, n * sizeof *hi);
        for (size_t t = 0; t < g_mesh.nt; t++)
            for (int a = 0; a < 3; a++)
                for (int b = 0; b < 3; b++) {
                    size_t va = g_mesh.tri[3 * t + a], vb = g_mesh.tri[3 * t + b];
                    for (int c = 0; c < 3; c++) {
                        dl[3 * va + c] = fmin(dl[3 * va + c], sl[3 * vb + c]);
                        dh[3 * va + c] = fmax(dh[3 * va + c], sh[3 * vb + c]);
                    }
                }
    }
    free(l1);
    free(h1);
}

/* Renders the test colours from view 0 (the rasterizer twsolve render -o uses), writes
 * them as EXR and PFM, and reads them back as observations. */
static void test_readback(tw_scene *s)
{
    const unsigned W = 128, H = 96;
    size_t nv = g_mesh.nv;
    double *rgb = malloc(3 * nv * sizeof *rgb), *lo = malloc(3 * nv * sizeof *lo),
           *hi = malloc(3 * nv * sizeof *hi);
    float *img = malloc(3 * W * H * sizeof *img);
    int64_t *pix = malloc(nv * sizeof *pix);
    test_colors(rgb);
    two_ring_bounds(rgb, lo, hi);
    tw_camera cam = {{0, 0, 6}, {0, 0, 0}, {0, 1, 0}, 45};
    const float bg[3] = {0, 0, 0};
    tw_error e = {0};
    CHECK(tw_raster_render(&cam, W, H, g_mesh.pos, rgb, nv, g_mesh.tri, g_mesh.nt, bg, img,
                           NULL, &e) == TW_OK, "raster: %s", e.message);
    CHECK(tw_image_write_exr(th_tmp("v0.exr"), img, (int)W, (int)H, TW_EXR_FLOAT,
                             TW_ENVMAP_UNKNOWN, &e) == TW_OK, "exr: %s", e.message);
    CHECK(tw_image_write_pfm(th_tmp("v0.pfm"), img, (int)W, (int)H, &e) == TW_OK, "pfm");
    tw_obs_read_opts opts = {.width = W, .height = H};
    tw_obs o = {0}, o2 = {0};
    tw_obs_read_stats st = {0};
    tw_result r = tw_obs_read_image(s, 0, th_tmp("v0.exr"), &opts, &o, &st, &e);
    CHECK(r == TW_OK, "read v0.exr: %s", e.message);
    tw_obs_visible_pixels(s, 0, W, H, pix, &e);
    size_t seen = 0, inside = 0;
    for (size_t v = 0; v < nv; v++) seen += pix[v] >= 0;
    CHECK(o.count == seen && st.visible == seen && st.added == seen && st.masked == 0,
          "one observation per visible vertex (%zu, %zu seen)", o.count, seen);
    for (size_t i = 0; i < o.count; i++) {
        uint32_t v = o.vertex[i];
        CHECK(o.view[i] == 0 && pix[v] >= 0 && (i == 0 || o.vertex[i - 1] < v), "order");
        for (int c = 0; c < 3; c++) {
            double x = o.rgb[3 * i + c], tol = 1e-6 * fabs(rgb[3 * v + c]);
            inside += x >= lo[3 * v + c] - tol && x <= hi[3 * v + c] + tol;
        }
    }
    check_against_raycast(&o, 0, &g_views[0], W, H, pix, g_mesh.pos, g_mesh.tri, g_mesh.nt, rgb,
                          "image of view 0 read back");
    printf("  %zu of %zu values inside the two-ring spread of their vertex\n", inside,
           3 * o.count);
    /* the PFM holds the same floats: the same observations exactly */
    r = tw_obs_read_image(s, 0, th_tmp("v0.pfm"), &opts, &o2, NULL, &e);
    CHECK(r == TW_OK && o2.count == o.count &&
          !memcmp(o2.rgb, o.rgb, 3 * o.count * sizeof *o.rgb) &&
          !memcmp(o2.vertex, o.vertex, o.count * sizeof *o.vertex),
          "PFM gives the EXR's observations: %s", e.message);
    /* a second view appends after the first */
    size_t n0 = o.count;
    CHECK(tw_raster_render(&(tw_camera){{4, 3, 5}, {0, 0, -1}, {0, 1, 0}, 50}, W, H, g_mesh.pos,
                           rgb, nv, g_mesh.tri, g_mesh.nt, bg, img, NULL, &e) == TW_OK, "raster");
    tw_image_write_exr(th_tmp("v2.exr"), img, (int)W, (int)H, TW_EXR_FLOAT, TW_ENVMAP_UNKNOWN, &e);
    r = tw_obs_read_image(s, 2, th_tmp("v2.exr"), &opts, &o, &st, &e);
    CHECK(r == TW_OK && o.count > n0 + 100 && o.view[n0] == 2 && o.view[o.count - 1] == 2,
          "view 2 appended: %s", e.message);
    tw_obs_visible_pixels(s, 2, W, H, pix, &e);
    check_against_raycast(&o, 2, &g_views[2], W, H, pix, g_mesh.pos, g_mesh.tri, g_mesh.nt, rgb,
                          "image of view 2 read back");
    tw_obs_free(&o);
    tw_obs_free(&o2);
    free(rgb), free(lo), free(hi), free(img), free(pix);
}

/* ---- alpha ----------------------------------------------------------------------------- */

/* Writes an RGBA half EXR through OpenEXR's C RGBA interface (independent of io/). */
static int write_rgba_half(const char *path, const float *rgb, const float *alpha, int w, int h)
{
    ImfHeader *hd = ImfNewHeader();
    ImfHeaderSetDataWindow(hd, 0, 0, w - 1, h - 1);
    ImfHeaderSetDisplayWindow(hd, 0, 0, w - 1, h - 1);
    ImfOutputFile *out = ImfOpenOutputFile(path, hd, IMF_WRITE_RGBA);
    ImfDeleteHeader(hd);
    if (!out) return -1;
    ImfRgba *px = malloc((size_t)w * h * sizeof *px);
    for (int i = 0; i < w * h; i++) {
        ImfFloatToHalf(rgb[3 * i], &px[i].r);
        ImfFloatToHalf(rgb[3 * i + 1], &px[i].g);
        ImfFloatToHalf(rgb[3 * i + 2], &px[i].b);
        ImfFloatToHalf(alpha[i], &px[i].a);
    }
    int ok = ImfOutputSetFrameBuffer(out, px, 1, w) && ImfOutputWritePixels(out, h);
    ImfCloseOutputFile(out);
    free(px);
    return ok ? 0 : -1;
}

/* Masks with alpha 0, un-premultiplies 0 < alpha < 1, refuses a NaN alpha. */
static void test_alpha(tw_scene *s)
{
    const unsigned W = 128, H = 96;
    size_t nv = g_mesh.nv, npx = (size_t)W * H;
    float *img = malloc(3 * npx * sizeof *img), *alpha = malloc(npx * sizeof *alpha);
    int64_t *pix = malloc(nv * sizeof *pix);
    tw_error e = {0};
    tw_obs_visible_pixels(s, 0, W, H, pix, &e);
    for (size_t p = 0; p < npx; p++) {
        /* colours exact in half: multiples of 1/8 below 16 */
        img[3 * p] = (float)(1 + p % 97) / 8, img[3 * p + 1] = 0.5f, img[3 * p + 2] = 2;
        alpha[p] = 1;
    }
    size_t want_masked = 0, halves = 0, k = 0;
    for (size_t v = 0; v < nv; v++) {
        if (pix[v] < 0) continue;
        size_t p = (size_t)pix[v];
        if (k % 5 == 0) alpha[p] = 0;
        else if (k % 7 == 0 && alpha[p] == 1) {
            alpha[p] = 0.5f;
            for (int c = 0; c < 3; c++) img[3 * p + c] *= 0.5f;
        }
        k++;
    }
    for (size_t v = 0; v < nv; v++)
        if (pix[v] >= 0) want_masked += alpha[pix[v]] == 0, halves += alpha[pix[v]] == 0.5f;
    CHECK(write_rgba_half(th_tmp("a.exr"), img, alpha, (int)W, (int)H) == 0, "RGBA written");
    tw_image im;
    CHECK(tw_image_read(th_tmp("a.exr"), NULL, &im, &e) == TW_OK && im.alpha &&
          im.source_channels == 4, "alpha read: %s", e.message);
    int alpha_same = im.alpha != NULL;
    for (size_t p = 0; alpha_same && p < npx; p++) alpha_same = im.alpha[p] == alpha[p];
    CHECK(alpha_same, "alpha as written");
    tw_image_free(&im);
    tw_obs_read_opts opts = {.width = W, .height = H};
    tw_obs o = {0};
    tw_obs_read_stats st = {0};
    tw_result r = tw_obs_read_image(s, 0, th_tmp("a.exr"), &opts, &o, &st, &e);
    CHECK(r == TW_OK, "read a.exr: %s", e.message);
    CHECK(want_masked > 10 && halves > 3 && st.masked == want_masked &&
          o.count == st.visible - want_masked, "alpha 0 masks %zu of %zu visible (want %zu)",
          st.masked, st.visible, want_masked);
    int ok = 1;
    for (size_t i = 0; i < o.count; i++) {
        size_t p = (size_t)pix[o.vertex[i]];
        double a = alpha[p];
        if (a == 0) ok = 0;
        for (int c = 0; c < 3; c++)
            if (o.rgb[3 * i + c] != img[3 * p + c] / a) ok = 0;
    }
    CHECK(ok, "unmasked pixels un-premultiplied by their alpha, exactly");
    tw_obs_free(&o);
    /* our own RGBA writer, with a NaN alpha under a visible vertex */
    for (size_t v = 0; v < nv; v++)
        if (pix[v] >= 0) {
            alpha[pix[v]] = NAN;
            break;
        }
    CHECK(tw_image_write_exr_rgba(th_tmp("an.exr"), img, alpha, (int)W, (int)H, TW_EXR_FLOAT,
                                  &e) == TW_OK, "RGBA float written: %s", e.message);
    r = tw_obs_read_image(s, 0, th_tmp("an.exr"), &opts, &o, &st, &e);
    CHECK(r == TW_ERR_CORRUPT && strstr(e.message, "an.exr") && strstr(e.message, "channel A") &&
          o.count == 0, "NaN alpha refused: %s", e.message);
    tw_obs_free(&o);
    free(img), free(alpha), free(pix);
}

/* ---- refusals -------------------------------------------------------------------------- */

/* Every refusal names what is wrong and leaves the observations unchanged. */
static void test_refusals(tw_scene *s)
{
    const unsigned W = 64, H = 48;
    size_t npx = (size_t)W * H;
    float *img = malloc(3 * npx * sizeof *img);
    for (size_t i = 0; i < 3 * npx; i++) img[i] = 1;
    tw_error e = {0};
    tw_obs o = {0};
    tw_obs_read_opts opts = {.width = W, .height = H};
    tw_image_write_pfm(th_tmp("ok.pfm"), img, (int)W, (int)H, &e);
    CHECK(tw_obs_read_image(s, 0, th_tmp("ok.pfm"), &opts, &o, NULL, &e) == TW_OK && o.count,
          "a good image: %s", e.message);
    size_t n0 = o.count;
    double first = o.rgb[0];
    img[3 * (5 * W + 7) + 1] = NAN;
    tw_image_write_pfm(th_tmp("nan.pfm"), img, (int)W, (int)H, &e);
    img[3 * (5 * W + 7) + 1] = -0.25f;
    tw_image_write_pfm(th_tmp("neg.pfm"), img, (int)W, (int)H, &e);
    img[3 * (5 * W + 7) + 1] = 1;
    tw_image_write_pfm(th_tmp("small.pfm"), img, (int)W / 2, (int)H, &e);
    struct { const char *file; uint32_t view; tw_result code; const char *msg[3]; } cases[] = {
        {"nan.pfm", 1, TW_ERR_CORRUPT, {"nan.pfm", "x=7, y=5", "channel G"}},
        {"neg.pfm", 1, TW_ERR_CORRUPT, {"neg.pfm", "x=7, y=5", "negative"}},
        {"small.pfm", 1, TW_ERR_INVALID_ARGUMENT, {"small.pfm", "32x48", "want 64x48"}},
        {"ok.pfm", 3, TW_ERR_RANGE, {"ok.pfm", "view 3", "3 views"}},
        {"ok.pfm", 0, TW_ERR_INVALID_ARGUMENT, {"ok.pfm", "view 0", "already"}},
        {"missing.pfm", 1, TW_ERR_IO, {"missing.pfm", "", ""}},
    };
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
        memset(&e, 0, sizeof e);
        tw_result r = tw_obs_read_image(s, cases[i].view, th_tmp(cases[i].file), &opts, &o, NULL,
                                        &e);
        CHECK(r == cases[i].code, "%s view %u: code %d, want %d (%s)", cases[i].file,
              cases[i].view, r, cases[i].code, e.message);
        for (int k = 0; k < 3; k++)
            CHECK(strstr(e.message, cases[i].msg[k]), "%s: message names '%s': %s",
                  cases[i].file, cases[i].msg[k], e.message);
        CHECK(o.count == n0 && o.rgb[0] == first, "%s: observations unchanged", cases[i].file);
    }
    /* clamping instead */
    tw_obs_read_opts clamp = {.width = W, .height = H, .clamp_negative = 1};
    tw_obs_read_stats st = {0};
    CHECK(tw_obs_read_image(s, 1, th_tmp("neg.pfm"), &clamp, &o, &st, &e) == TW_OK &&
          st.clamped == 1, "--clamp-negative: read, %zu clamped: %s", st.clamped, e.message);
    tw_obs_free(&o);
    free(img);
}

/* ---- per-vertex PLYs ------------------------------------------------------------------- */

/* PLYs: the writer of twsolve render --vertices, hand-written ascii uchar with a mask,
 * binary float with a mask, and the refusals. */
static void test_ply(tw_scene *s)
{
    size_t nv = g_mesh.nv;
    double *rgb = malloc(3 * nv * sizeof *rgb);
    test_colors(rgb);
    tw_error e = {0};
    tw_obs o = {0};
    tw_obs_read_opts opts = {.width = 1, .height = 1};
    tw_obs_read_stats st = {0};
    CHECK(tw_ply_write(th_tmp("r.ply"), g_mesh.pos, rgb, nv, g_mesh.tri, g_mesh.nt, &e) == TW_OK,
          "render's PLY written: %s", e.message);
    tw_result r = tw_obs_read_ply(s, 0, th_tmp("r.ply"), &opts, &o, &st, &e);
    CHECK(r == TW_OK && o.count == nv && st.added == nv && st.masked == 0,
          "render's PLY read: %zu of %zu: %s", o.count, nv, e.message);
    int same = o.count == nv;
    for (size_t i = 0; same && i < 3 * nv; i++) same = o.rgb[i] == (double)(float)rgb[i];
    CHECK(same, "PLY round trip: the float radiance exactly");
    /* ascii uchar colours with a mask; the face element is not needed */
    FILE *fp = fopen(th_tmp("u.ply"), "w");
    fprintf(fp, "ply\nformat ascii 1.0\nelement vertex %zu\nproperty float x\nproperty float y\n"
            "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
            "property uchar mask\nend_header\n", nv);
    for (size_t v = 0; v < nv; v++)
        fprintf(fp, "0 0 0 %zu %zu 255 %d\n", v % 256, (v * 7) % 256, v % 3 != 0);
    fclose(fp);
    tw_obs u = {0};
    r = tw_obs_read_ply(s, 1, th_tmp("u.ply"), &opts, &u, &st, &e);
    size_t want = 0;
    for (size_t v = 0; v < nv; v++) want += v % 3 != 0;
    CHECK(r == TW_OK && u.count == want && st.masked == nv - want, "uchar PLY with mask: %zu "
          "of %zu (%s)", u.count, want, e.message);
    int uok = 1;
    for (size_t i = 0; i < u.count; i++) {
        size_t v = u.vertex[i];
        uok &= v % 3 != 0 && u.rgb[3 * i] == (double)(v % 256) / 255 &&
               u.rgb[3 * i + 1] == (double)((v * 7) % 256) / 255 && u.rgb[3 * i + 2] == 1.0;
    }
    CHECK(uok, "uchar colours are value/255, masked vertices absent");
    /* binary little-endian floats, a NaN at vertex 3 green, a negative at vertex 4 blue */
    for (int variant = 0; variant < 3; variant++) {
        fp = fopen(th_tmp("b.ply"), "wb");
        fprintf(fp, "ply\nformat binary_little_endian 1.0\nelement vertex %zu\n"
                "property float red\nproperty float green\nproperty float blue\n"
                "property uchar mask\nelement face 0\nproperty list uchar int vertex_indices\n"
                "end_header\n", nv - (variant == 2));
        for (size_t v = 0; v < nv - (variant == 2); v++) {
            float c[3] = {1, 2, 3};
            if (variant == 0 && v == 3) c[1] = NAN;
            if (variant == 1 && v == 4) c[2] = -1;
            unsigned char m = 1;
            fwrite(c, 4, 3, fp);
            fwrite(&m, 1, 1, fp);
        }
        fclose(fp);
        size_t before = u.count;
        memset(&e, 0, sizeof e);
        r = tw_obs_read_ply(s, 0, th_tmp("b.ply"), &opts, &u, &st, &e);
        const char *want_msg[3] = {"vertex 3 channel green is NaN",
                                   "vertex 4 channel blue is negative",
                                   "vertices, the scene has"};
        CHECK(r != TW_OK && strstr(e.message, "b.ply") && strstr(e.message, want_msg[variant]) &&
              u.count == before, "binary PLY variant %d refused: %s", variant, e.message);
    }
    /* every truncation of the render's PLY inside its vertex element fails cleanly */
    size_t full = 0;
    unsigned char *bytes = th_slurp(th_tmp("r.ply"), &full);
    const char *body = bytes ? strstr((const char *)bytes, "end_header\n") : NULL;
    size_t start = body ? (size_t)(body - (const char *)bytes) : 0, fails = 0, tries = 0;
    for (size_t cut = 0; body && cut < start + nv * 40; cut += 97, tries++) {
        FILE *tp = fopen(th_tmp("t.ply"), "wb");
        fwrite(bytes, 1, cut, tp);
        fclose(tp);
        memset(&e, 0, sizeof e);
        size_t before = u.count;
        r = tw_obs_read_ply(s, 0, th_tmp("t.ply"), &opts, &u, NULL, &e);
        fails += r != TW_OK && e.message[0] && u.count == before;
        if (r == TW_OK) tw_obs_free(&u);
    }
    CHECK(tries > 10 && fails == tries, "truncated PLYs: %zu of %zu refused cleanly", fails,
          tries);
    free(bytes);
    tw_obs_free(&o);
    tw_obs_free(&u);
    free(rgb);
}

/* ---- a reference render of twsolve read back ---------------------------------------- */

/* Bakes the test mesh with twgen (glossy, two views), renders view 1 with twsolve render
 * --path reference -o --vertices, and reads both back: the image's observations equal the
 * ray cast of the PLY's radiance and lie within the interpolation bound; the PLY gives
 * every vertex. */
static void test_render_readback(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *bdir = getenv("B");
    char gen[1024], solve[1024], cmd[4096];
    snprintf(gen, sizeof gen, "%s/%s/twgen", root ? root : ".", bdir ? bdir : "build");
    snprintf(solve, sizeof solve, "%s/%s/twsolve", root ? root : ".", bdir ? bdir : "build");
    FILE *fp = fopen(th_tmp("m.obj"), "w");
    for (size_t v = 0; v < g_mesh.nv; v++)
        fprintf(fp, "v %.9g %.9g %.9g\nvn %.9g %.9g %.9g\n", g_mesh.pos[3 * v],
                g_mesh.pos[3 * v + 1], g_mesh.pos[3 * v + 2], g_mesh.nrm[3 * v],
                g_mesh.nrm[3 * v + 1], g_mesh.nrm[3 * v + 2]);
    for (size_t t = 0; t < g_mesh.nt; t++) {
        const uint32_t *q = g_mesh.tri + 3 * t;
        fprintf(fp, "f %u//%u %u//%u %u//%u\n", q[0] + 1, q[0] + 1, q[1] + 1, q[1] + 1,
                q[2] + 1, q[2] + 1);
    }
    fclose(fp);
    fp = fopen(th_tmp("grad.pfm"), "wb");
    fprintf(fp, "PF\n64 32\n-1.0\n");
    for (int y = 0; y < 32; y++)
        for (int x = 0; x < 64; x++) {
            float c[3] = {0.2f + y / 32.0f, 0.3f + x / 128.0f, 0.5f + 0.4f * (float)sin(x / 10.0)};
            fwrite(c, 4, 3, fp);
        }
    fclose(fp);
    int rc = th_run("%s scene %s --domain cube --res 8 --family-v haar --family-rho haar --brdf "
                    "ggx:0.4 --camera 0,0,6:0,0,0 --camera 4,3,5:0,0,-1:0,1,0:50 "
                    "--rays-per-texel 4 --reference-level 4 -q -o %s", gen, th_tmp("m.obj"),
                    th_tmp("m.tws"));
    CHECK(rc == 0, "twgen scene (%d)", rc);
    snprintf(cmd, sizeof cmd, "%s render --path reference --scene %s --view 1 --light %s -o %s "
             "--vertices %s --width 128 --height 96 -q", solve, th_tmp("m.tws"),
             th_tmp("grad.pfm"), th_tmp("r.exr"), th_tmp("rv.ply"));
    rc = th_run("%s", cmd);
    CHECK(rc == 0, "twsolve render (%d): %s", rc, cmd);
    tw_scene *s = NULL;
    tw_error e = {0};
    if (rc || tw_scene_open(th_tmp("m.tws"), &s, &e) != TW_OK) {
        CHECK(0, "render read-back skipped: %s", e.message);
        return;
    }
    tw_obs img = {0}, ply = {0};
    tw_obs_read_opts opts = {.width = 128, .height = 96};
    tw_result r = tw_obs_read_ply(s, 1, th_tmp("rv.ply"), &opts, &ply, NULL, &e);
    CHECK(r == TW_OK && ply.count == g_mesh.nv, "render's PLY: every vertex (%zu): %s",
          ply.count, e.message);
    r = tw_obs_read_image(s, 1, th_tmp("r.exr"), &opts, &img, NULL, &e);
    CHECK(r == TW_OK && img.count > 300, "render's image: %zu observations: %s", img.count,
          e.message);
    int64_t *pix = malloc(g_mesh.nv * sizeof *pix);
    tw_obs_visible_pixels(s, 1, 128, 96, pix, &e);
    tw_scene_view vw;
    tw_scene_get_view(s, 1, &vw, &e);
    if (ply.count == g_mesh.nv)
        check_against_raycast(&img, 1, &vw, 128, 96, pix, tw_scene_positions(s),
                              tw_scene_triangles(s), g_mesh.nt, ply.rgb,
                              "twsolve render --path reference -o, view 1, read back");
    free(pix);
    tw_obs_free(&img);
    tw_obs_free(&ply);
    tw_scene_release(s);
}

/* ---- noise ----------------------------------------------------------------------------- */

/* Moments, independence and determinism of tw_obs_add_noise. */
static void test_noise(void)
{
    const size_t n = 20000, N = 3 * n;
    double *a = malloc(N * sizeof *a), *b = malloc(N * sizeof *b);
    for (size_t i = 0; i < N; i++) a[i] = b[i] = 2.0;
    double sig = tw_obs_add_noise(a, n, NULL, 0.1, 7);
    CHECK_NEAR(sig, 0.2, 1e-15, "sigma = rel x mean");
    double m = 0, v = 0, lag = 0, tail = 0;
    for (size_t i = 0; i < N; i++) {
        double z = (a[i] - 2.0) / sig;
        m += z, v += z * z, tail += fabs(z) > 1.959963984540054;
        if (i) lag += z * (a[i - 1] - 2.0) / sig;
    }
    m /= N, v = v / N - m * m, lag /= N - 1, tail /= N;
    /* standard errors: mean 1/√N, variance √(2/N), lag-1 product 1/√N, tail fraction
     * √(p(1−p)/N) with p = 0.05 */
    CHECK(fabs(m) < 5 / sqrt((double)N), "noise mean %.4g", m);
    CHECK(fabs(v - 1) < 5 * sqrt(2.0 / N), "noise variance %.4g", v);
    CHECK(fabs(lag) < 5 / sqrt((double)N), "lag-1 correlation %.4g", lag);
    CHECK(fabs(tail - 0.05) < 5 * sqrt(0.05 * 0.95 / N), "|z| > 1.96 fraction %.4g", tail);
    printf("noise (N = %zu): mean %.2e, variance %.4f, lag-1 %.2e, P(|z|>1.96) %.4f\n", N, m, v,
           lag, tail);
    /* a pure function of (seed, row, channel): half the rows give the same first half */
    tw_obs_add_noise(b, n / 2, NULL, 0.1, 7);
    CHECK(!memcmp(a, b, 3 * (n / 2) * sizeof *a), "rows do not depend on the other rows");
    int same = 1;
    for (size_t i = 0; i < N; i++) same &= a[i] == 2.0 + 0.2 * tw_obs_normal_at(7, i);
    CHECK(same, "value = sigma x tw_obs_normal_at(seed, 3 row + channel)");
    for (size_t i = 0; i < N; i++) b[i] = 2.0;
    tw_obs_add_noise(b, n, NULL, 0.1, 8);
    size_t equal = 0;
    for (size_t i = 0; i < N; i++) equal += a[i] == b[i];
    CHECK(equal == 0, "another seed, other noise (%zu equal)", equal);
    /* the mask selects the rows of the mean; rel 0 changes nothing */
    uint8_t *mask = malloc(n);
    for (size_t r = 0; r < n; r++) {
        mask[r] = r % 2;
        for (int c = 0; c < 3; c++) b[3 * r + c] = r % 2 ? 3.0 : 1.0;
    }
    CHECK_NEAR(tw_obs_add_noise(b, n, mask, 0.05, 1), 0.15, 1e-15, "sigma from masked rows");
    for (size_t i = 0; i < N; i++) a[i] = 1;
    CHECK(tw_obs_add_noise(a, n, NULL, 0, 1) == 0 && a[0] == 1 && a[N - 1] == 1, "rel 0");
    free(mask);
    free(a);
    free(b);
}

int main(void)
{
    if (!th_tmp_init("tw_test_observe")) return 1;
    g_sphere0 = add_sphere(&g_mesh, 16, 32);
    g_sphere_n = (uint32_t)g_mesh.nv - g_sphere0;
    g_plane0 = add_plane(&g_mesh, 25, 4.0, -3.0);
    g_plane_n = (uint32_t)g_mesh.nv - g_plane0;
    g_behind0 = mesh_vertex(&g_mesh, 0, 0, 7, 0, 0, 1);
    mesh_vertex(&g_mesh, 1, 0, 7, 0, 0, 1);
    mesh_vertex(&g_mesh, 0, 1, 7, 0, 0, 1);
    mesh_tri(&g_mesh, g_behind0, g_behind0 + 1, g_behind0 + 2);
    tw_scene *s = write_scene(th_tmp("s.tws"), &g_mesh, g_views, 3);
    if (s) {
        test_visibility(s);
        test_readback(s);
        test_alpha(s);
        test_refusals(s);
        test_ply(s);
        test_render_readback();
    }
    test_noise();
    tw_scene_release(s);
    if (!th_fail_count) th_run("rm -rf %s", th_tmp_dir);
    return th_finish("test_observe");
}
