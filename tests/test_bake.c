/* test_bake.c — the scene bake against geometry with known answers: a convex sphere (V = 1
 * on every texel wholly above the horizon, 0 wholly below), the centre of the floor of an
 * open box (Σ V·Ω equals the closed-form solid angle of the opening), BRDF slices against a
 * brute-force texel quadrature written here and tw_dwt2_project, the Lambert white-furnace
 * sum, keep-policy invariants on random vectors, and a scene-file round trip checked against
 * the dense per-vertex results (thread count 1 vs 2 gives the same bytes). */
#include "tests/harness.h"

#include <unistd.h>

#include "io/mesh.h"
#include "precompute/cli/commands_internal.h"
#include "precompute/scene/bake_internal.h"
#include "triwave/dwt.h"
#include "triwave/family.h"
#include "triwave/sphere.h"

#define PI 3.14159265358979323846

/* ---- meshes built here --------------------------------------------------------------- */

/* Allocates m for nv vertices and nt triangles. */
static void mesh_alloc(tw_mesh *m, uint32_t nv, uint32_t nt)
{
    memset(m, 0, sizeof *m);
    m->vertex_count = nv;
    m->triangle_count = nt;
    m->positions = calloc(3 * (size_t)nv, sizeof(float));
    m->normals = calloc(3 * (size_t)nv, sizeof(float));
    m->triangles = calloc(3 * (size_t)nt, sizeof(uint32_t));
}

/* A UV sphere of radius r at centre c: `rings` latitude bands, `segs` longitudes, poles
 * included; outward winding; area-weighted normals. */
static void mesh_sphere(tw_mesh *m, double r, const double c[3], int rings, int segs)
{
    uint32_t nv = (uint32_t)(2 + (rings - 1) * segs), nt = (uint32_t)(2 * segs * (rings - 1));
    mesh_alloc(m, nv, nt);
    float *p = m->positions;
    p[0] = (float)c[0], p[1] = (float)(c[1] + r), p[2] = (float)c[2];
    for (int i = 1; i < rings; i++)
        for (int j = 0; j < segs; j++) {
            double th = PI * i / rings, ph = 2 * PI * j / segs;
            float *q = p + 3 * (1 + (i - 1) * segs + j);
            q[0] = (float)(c[0] + r * sin(th) * cos(ph));
            q[1] = (float)(c[1] + r * cos(th));
            q[2] = (float)(c[2] + r * sin(th) * sin(ph));
        }
    float *q = p + 3 * (nv - 1);
    q[0] = (float)c[0], q[1] = (float)(c[1] - r), q[2] = (float)c[2];
    uint32_t *t = m->triangles, k = 0;
#define TRI(a, b, d) (t[3 * k] = (a), t[3 * k + 1] = (b), t[3 * k + 2] = (d), k++)
    for (int j = 0; j < segs; j++) TRI(0, 1 + (j + 1) % segs, 1 + j);
    for (int i = 1; i < rings - 1; i++)
        for (int j = 0; j < segs; j++) {
            uint32_t a = 1 + (i - 1) * segs + j, b = 1 + (i - 1) * segs + (j + 1) % segs;
            uint32_t d = a + segs, e = b + segs;
            TRI(a, b, e);
            TRI(a, e, d);
        }
    for (int j = 0; j < segs; j++) {
        uint32_t a = 1 + (rings - 2) * segs + j, b = 1 + (rings - 2) * segs + (j + 1) % segs;
        TRI(a, b, nv - 1);
    }
#undef TRI
    tw_mesh_compute_normals(m);
}

/* An open box: floor [-a,a]² at y = 0 with a centre vertex (index 0, normal +Y), and four
 * vertical walls of height h; no lid. */
static void mesh_open_box(tw_mesh *m, double a, double h)
{
    mesh_alloc(m, 9, 4 + 8);
    float P[9][3] = {{0, 0, 0},
                     {(float)-a, 0, (float)-a}, {(float)a, 0, (float)-a},
                     {(float)a, 0, (float)a},   {(float)-a, 0, (float)a},
                     {(float)-a, (float)h, (float)-a}, {(float)a, (float)h, (float)-a},
                     {(float)a, (float)h, (float)a},   {(float)-a, (float)h, (float)a}};
    memcpy(m->positions, P, sizeof P);
    uint32_t T[12][3] = {{0, 2, 1}, {0, 3, 2}, {0, 4, 3}, {0, 1, 4},
                         {1, 2, 6}, {1, 6, 5}, {2, 3, 7}, {2, 7, 6},
                         {3, 4, 8}, {3, 8, 7}, {4, 1, 5}, {4, 5, 8}};
    memcpy(m->triangles, T, sizeof T);
    tw_mesh_compute_normals(m);
    m->normals[0] = 0, m->normals[1] = 1, m->normals[2] = 0;
}

/* Settings for a test bake. */
static tw_scene_info settings(tw_domain_kind kind, unsigned L, const char *fv, const char *fr,
                              const char *brdf, unsigned ref_level, uint32_t rays)
{
    tw_scene_info s;
    tw_scene_info_defaults(&s);
    s.domain.kind = kind;
    s.domain.level = L;
    strcpy(s.family_v, fv);
    strcpy(s.family_rho, fr);
    tw_error e;
    if (tw_brdf_parse(brdf, NULL, &s.brdf, &e) != TW_OK) printf("bad brdf %s\n", brdf);
    s.reference_level = ref_level;
    s.rays_per_texel = rays;
    s.eye[0] = 0, s.eye[1] = 3, s.eye[2] = 2;
    s.seed = 7;
    return s;
}

/* ---- sphere: visibility by geometry ------------------------------------------------ */

/* Returns the min and max of n·ω over the corners and centre of texel (f, row, col). */
static void texel_cos_range(const tw_domain *d, unsigned f, unsigned row, unsigned col,
                            const double n[3], double *lo, double *hi)
{
    double N = tw_domain_side(d);
    *lo = 1e9, *hi = -1e9;
    for (int k = 0; k < 9; k++) {
        double u = (col + 0.5 * (k % 3)) / N, v = (row + 0.5 * (k / 3)) / N, w[3];
        tw_domain_to_dir(d, f, u, v, w);
        double c = n[0] * w[0] + n[1] * w[1] + n[2] * w[2];
        if (c < *lo) *lo = c;
        if (c > *hi) *hi = c;
    }
}

/* A sphere alone: V = 1 on texels wholly above each vertex's horizon, 0 wholly below;
 * Σ V·Ω ≈ 2π; on both domains. */
static void test_sphere(void)
{
    tw_mesh m;
    double c[3] = {0.3, -0.2, 0.1};
    mesh_sphere(&m, 1.0, c, 10, 20);
    tw_domain_kind kinds[2] = {TW_DOMAIN_CUBE, TW_DOMAIN_OCTA};
    for (int kk = 0; kk < 2; kk++) {
        unsigned L = kinds[kk] == TW_DOMAIN_CUBE ? 3 : 4, N = 1u << L;
        tw_scene_info s = settings(kinds[kk], L, "haar", "haar", "lambert", 0, 64);
        tw_bake *b;
        tw_error e;
        tw_result r = tw_bake_create(&m, &s, &b, &e);
        CHECK(r == TW_OK, "sphere bake create: %s", e.message);
        if (r != TW_OK) continue;
        tw_domain d;
        tw_domain_init(&d, kinds[kk], L);
        size_t T = tw_domain_texels(&d);
        double *vis = malloc(T * sizeof *vis);
        int above_ok = 1, below_ok = 1;
        double worst_omega = 0;
        long n_above = 0;
        for (uint32_t v = 0; v < m.vertex_count; v++) {
            uint64_t rays;
            tw_bake_vertex_dense(b, v, vis, NULL, NULL, NULL, NULL, &rays, &e);
            double n[3] = {m.normals[3 * v], m.normals[3 * v + 1], m.normals[3 * v + 2]};
            double omega = 0;
            for (unsigned f = 0; f < tw_domain_faces(&d); f++)
                for (unsigned row = 0; row < N; row++)
                    for (unsigned col = 0; col < N; col++) {
                        size_t t = ((size_t)f * N + row) * N + col;
                        double lo, hi;
                        texel_cos_range(&d, f, row, col, n, &lo, &hi);
                        if (lo > 0.02) {
                            n_above++;
                            if (vis[t] != 1.0) above_ok = 0;
                        }
                        if (hi < -0.02 && vis[t] != 0.0) below_ok = 0;
                        omega += vis[t] * tw_domain_texel_solid_angle(&d, f, row, col);
                    }
            double rel = fabs(omega - 2 * PI) / (2 * PI);
            if (rel > worst_omega) worst_omega = rel;
        }
        printf("sphere (%s L=%u): worst |Σ V·Ω − 2π|/2π over %u vertices: %.4f\n",
               tw_domain_kind_name(kinds[kk]), L, m.vertex_count, worst_omega);
        CHECK(above_ok && n_above > 1000, "%s: V = 1 on every texel wholly above the horizon "
              "(%ld texels)", tw_domain_kind_name(kinds[kk]), n_above);
        CHECK(below_ok, "%s: V = 0 on every texel wholly below the horizon",
              tw_domain_kind_name(kinds[kk]));
        CHECK(worst_omega < 0.01, "%s: Σ V·Ω within 1%% of 2π for every vertex (worst %g)",
              tw_domain_kind_name(kinds[kk]), worst_omega);
        free(vis);
        tw_bake_destroy(b);
    }
    tw_mesh_free(&m);
}

/* ---- open box: analytic solid angle ------------------------------------------------ */

/* The centre of the floor of an open box sees the opening, a square of half side a at
 * height h: Ω = 4·atan(a² / (h·√(2a² + h²))).  Σ V·Ω over texels must match, at level L and
 * in the reference visibility at L+1. */
static void test_open_box(void)
{
    const double a = 1.0, h = 0.8;
    double want = 4 * atan(a * a / (h * sqrt(2 * a * a + h * h)));
    tw_mesh m;
    mesh_open_box(&m, a, h);
    tw_domain_kind kinds[2] = {TW_DOMAIN_CUBE, TW_DOMAIN_OCTA};
    for (int kk = 0; kk < 2; kk++) {
        unsigned L = kinds[kk] == TW_DOMAIN_CUBE ? 5 : 6;
        tw_scene_info s = settings(kinds[kk], L, "haar", "haar", "lambert", L + 1, 64);
        s.ray_offset = 1e-7; /* the point must be (almost) on the floor for the closed form */
        tw_bake *b;
        tw_error e;
        tw_result r = tw_bake_create(&m, &s, &b, &e);
        CHECK(r == TW_OK, "box bake: %s", e.message);
        if (r != TW_OK) continue;
        tw_domain d, dr;
        tw_domain_init(&d, kinds[kk], L);
        tw_domain_init(&dr, kinds[kk], L + 1);
        size_t T = tw_domain_texels(&d), TR = tw_domain_texels(&dr);
        double *vis = malloc(T * sizeof *vis), *vc = malloc(T * sizeof *vc);
        uint8_t *ref = malloc(TR);
        uint64_t rays = 0;
        r = tw_bake_vertex_dense(b, 0, vis, NULL, ref, vc, NULL, &rays, &e);
        CHECK(r == TW_OK, "box vertex: %s", e.message);
        double om = 0, omr = 0;
        unsigned N = 1u << L, NR = 2 * N;
        for (unsigned f = 0; f < tw_domain_faces(&d); f++) {
            for (unsigned row = 0; row < N; row++)
                for (unsigned col = 0; col < N; col++)
                    om += vis[((size_t)f * N + row) * N + col] *
                          tw_domain_texel_solid_angle(&d, f, row, col);
            for (unsigned row = 0; row < NR; row++)
                for (unsigned col = 0; col < NR; col++)
                    omr += ref[((size_t)f * NR + row) * NR + col] / 255.0 *
                           tw_domain_texel_solid_angle(&dr, f, row, col);
        }
        printf("open box (%s L=%u): Σ V·Ω = %.6f, reference %.6f, closed form %.6f, %llu rays\n",
               tw_domain_kind_name(kinds[kk]), L, om, omr, want, (unsigned long long)rays);
        CHECK_NEAR(om, want, 6e-4, "%s: visible solid angle vs closed form",
                   tw_domain_kind_name(kinds[kk]));
        CHECK_NEAR(omr, want, 6e-4, "%s: reference visible solid angle vs closed form",
                   tw_domain_kind_name(kinds[kk]));
        /* Haar coefficient b = 0 of a face is the face's texel mean (φ_0 = 1). */
        double mean0 = 0;
        for (unsigned k = 0; k < N * N; k++) mean0 += vis[k];
        CHECK_NEAR(vc[0], mean0 / (N * N), 1e-12, "haar b=0 is the mean of face 0");
        free(vis);
        free(vc);
        free(ref);
        tw_bake_destroy(b);
    }
    tw_mesh_free(&m);
}

/* ---- BRDF slices ---------------------------------------------------------------------- */

/* Brute-force texel value N²·∫_texel ρ·cos⁺ dω with an M×M midpoint grid of sub-rectangles
 * whose solid angles come from tw_domain_rect_solid_angle. */
static double texel_brute(const tw_domain *d, const tw_brdf *br, unsigned f, unsigned row,
                          unsigned col, const double n[3], const double wo[3], int M)
{
    double N = tw_domain_side(d), h = 1.0 / (N * M), sum = 0;
    for (int i = 0; i < M; i++)
        for (int j = 0; j < M; j++) {
            double u0 = col / N + j * h, v0 = row / N + i * h, w[3];
            tw_domain_to_dir(d, f, u0 + h / 2, v0 + h / 2, w);
            double c = n[0] * w[0] + n[1] * w[1] + n[2] * w[2];
            if (c <= 0) continue;
            sum += tw_brdf_eval(br, n, wo, w) * c * tw_domain_rect_solid_angle(d, f, u0, v0, u0 + h, v0 + h);
        }
    return sum * N * N;
}

/* ρ̃ texels vs brute force; ρ̃ coefficients vs tw_dwt2_project of those texels; Lambert sum. */
static void test_brdf_slices(void)
{
    tw_mesh m;
    double c[3] = {0, 0, 0};
    mesh_sphere(&m, 0.5, c, 8, 16);
    const char *brdfs[] = {"lambert:0.8", "ggx:0.3:0.5", "phong:20", "blinn:40"};
    for (size_t q = 0; q < 4; q++) {
        tw_scene_info s = settings(TW_DOMAIN_CUBE, 4, "db2", "coif2", brdfs[q], 0, 1);
        s.brdf_samples = 6;
        tw_bake *b;
        tw_error e;
        if (tw_bake_create(&m, &s, &b, &e) != TW_OK) {
            CHECK(0, "create: %s", e.message);
            continue;
        }
        tw_domain d;
        tw_domain_init(&d, TW_DOMAIN_CUBE, 4);
        size_t T = tw_domain_texels(&d);
        double *rho = malloc(T * 8), *rc = malloc(T * 8), *mine = malloc(T * 8);
        double *work = malloc((tw_dwt_work_size(4) + 1) * 8);
        tw_family *fam;
        tw_family_create("coif2", &fam, NULL);
        uint32_t v = 12;
        tw_bake_vertex_dense(b, v, NULL, rho, NULL, NULL, rc, NULL, &e);
        double n[3] = {m.normals[3 * v], m.normals[3 * v + 1], m.normals[3 * v + 2]}, wo[3], l = 0;
        for (int a = 0; a < 3; a++) {
            wo[a] = s.eye[a] - m.positions[3 * v + a];
            l += wo[a] * wo[a];
        }
        for (int a = 0; a < 3; a++) wo[a] /= sqrt(l);
        double worst = 0, scale = 0, sum = 0;
        for (unsigned f = 0; f < 6; f++)
            for (unsigned row = 0; row < 16; row++)
                for (unsigned col = 0; col < 16; col++) {
                    size_t t = (f * 16 + row) * 16 + col;
                    double ref = texel_brute(&d, &s.brdf, f, row, col, n, wo, 24);
                    double dd = fabs(ref - rho[t]);
                    if (dd > worst) worst = dd;
                    if (fabs(ref) > scale) scale = fabs(ref);
                    sum += rho[t] / 256.0;
                }
        printf("%s: ρ̃ texels vs brute force: worst %.3g of max %.3g; Σ ρ̃/N² = %.6f\n",
               brdfs[q], worst, scale, sum);
        CHECK(worst <= 0.02 * scale, "%s: ρ̃ texels within 2%% of max vs 24×24 quadrature",
              brdfs[q]);
        /* Projection: each face of the texels through tw_dwt2_project equals the bake's. */
        memcpy(mine, rho, T * 8);
        double pd = 0;
        for (unsigned f = 0; f < 6; f++) {
            tw_dwt2_project(fam, mine + f * 256, 4, work);
            for (int k = 0; k < 256; k++) pd = fmax(pd, fabs(mine[f * 256 + k] - rc[f * 256 + k]));
        }
        CHECK(pd < 1e-13, "%s: coefficients equal tw_dwt2_project of the texels (%g)", brdfs[q], pd);
        if (q == 0) {
            /* Unoccluded Lambert: Σ ρ̃ /N² = albedo · (1/π)∫cos⁺ dω = albedo; and the b = 0
             * coefficients of the faces (φ_0 = 1 for every family) add up to the same. */
            CHECK_NEAR(sum, 0.8, 2e-3, "lambert ρ̃ integrates to the albedo");
            double c0 = 0;
            for (unsigned f = 0; f < 6; f++) c0 += rc[f * 256];
            CHECK_NEAR(c0, sum, 1e-12, "Σ_faces coefficient 0 = Σ ρ̃/N²");
        }
        free(rho);
        free(rc);
        free(mine);
        free(work);
        tw_family_destroy(fam);
        tw_bake_destroy(b);
    }
    tw_mesh_free(&m);
}

/* ---- keep policy ---------------------------------------------------------------------- */

/* Random vectors with exact zeros: count / energy / all invariants against a sort done here. */
static void test_keep(uint64_t seed)
{
    uint64_t st = seed;
    const uint32_t n = 500;
    double c[500];
    uint32_t idx[500];
    float val[500];
    int ok_count = 1, ok_order = 1, ok_top = 1, ok_frac = 1, ok_energy = 1, ok_all = 1;
    for (int trial = 0; trial < 200; trial++) {
        uint32_t nz = 0;
        double total = 0;
        for (uint32_t i = 0; i < n; i++) {
            double x = th_rand_unit(&st);
            c[i] = x < 0.3 ? 0.0 : (th_rand_unit(&st) - 0.5) * exp(-8 * th_rand_unit(&st));
            if (c[i] != 0) nz++, total += c[i] * c[i];
        }
        tw_keep_policy k = {TW_KEEP_COUNT, 1 + (uint32_t)(th_rand_u64(&st) % 600), 0};
        double fr;
        uint32_t got = tw_bake_keep(&k, c, n, idx, val, &fr);
        uint32_t want = k.count < nz ? k.count : nz;
        if (got != want) ok_count = 0;
        double kept = 0, minkept = 1e300;
        for (uint32_t i = 0; i < got; i++) {
            if (i && idx[i] <= idx[i - 1]) ok_order = 0;
            if (val[i] != (float)c[idx[i]] || c[idx[i]] == 0) ok_order = 0;
            kept += c[idx[i]] * c[idx[i]];
            if (fabs(c[idx[i]]) < minkept) minkept = fabs(c[idx[i]]);
        }
        /* Every dropped coefficient is no larger than the smallest kept one. */
        for (uint32_t i = 0, j = 0; i < n; i++) {
            if (j < got && idx[j] == i) {
                j++;
                continue;
            }
            if (fabs(c[i]) > minkept) ok_top = 0;
        }
        if (fabs(fr - kept / total) > 1e-12) ok_frac = 0;
        /* Energy mode: the kept set reaches the goal, dropping its smallest would not. */
        tw_keep_policy ke = {TW_KEEP_ENERGY, 0, 0.5 + 0.499 * th_rand_unit(&st)};
        got = tw_bake_keep(&ke, c, n, idx, val, &fr);
        kept = 0, minkept = 1e300;
        for (uint32_t i = 0; i < got; i++) {
            kept += c[idx[i]] * c[idx[i]];
            minkept = fmin(minkept, fabs(c[idx[i]]));
        }
        if (!(kept >= ke.energy * total * (1 - 1e-12)) ||
            !(kept - minkept * minkept < ke.energy * total))
            ok_energy = 0;
        tw_keep_policy ka = {TW_KEEP_ALL, 0, 0};
        if (tw_bake_keep(&ka, c, n, idx, val, &fr) != nz || fr != 1.0) ok_all = 0;
    }
    CHECK(ok_count, "keep count = min(N, nonzeros)");
    CHECK(ok_order, "kept indices ascending, values exact, no zeros");
    CHECK(ok_top, "kept are the largest magnitudes");
    CHECK(ok_frac, "kept energy fraction matches Σ kept² / Σ all²");
    CHECK(ok_energy, "energy mode keeps the fewest reaching the goal");
    CHECK(ok_all, "keep all: every nonzero, fraction 1");
    /* Ties: lower indices first; quantized random vectors full of ties keep the invariants. */
    double tie[6] = {1, -1, 1, 0.5, -1, 1}, fr;
    tw_keep_policy k3 = {TW_KEEP_COUNT, 3, 0};
    CHECK(tw_bake_keep(&k3, tie, 6, idx, val, &fr) == 3 && idx[0] == 0 && idx[1] == 1 &&
              idx[2] == 2, "ties broken by lower index");
    int tie_ok = 1;
    for (int trial = 0; trial < 300; trial++) {
        for (uint32_t i = 0; i < n; i++) c[i] = (double)((int)(th_rand_u64(&st) % 9) - 4);
        tw_keep_policy kk = {TW_KEEP_COUNT, 1 + (uint32_t)(th_rand_u64(&st) % 500), 0};
        uint32_t got = tw_bake_keep(&kk, c, n, idx, val, &fr), nz = 0;
        for (uint32_t i = 0; i < n; i++) nz += c[i] != 0;
        if (got != (kk.count < nz ? kk.count : nz)) tie_ok = 0;
        double minkept = 1e300;
        for (uint32_t i = 0; i < got; i++) {
            minkept = fmin(minkept, fabs(c[idx[i]]));
            if (i && idx[i] <= idx[i - 1]) tie_ok = 0;
        }
        /* Dropped: never larger than the smallest kept; equal ones only after the last kept
         * of that magnitude. */
        uint32_t last_min = 0;
        for (uint32_t i = 0; i < got; i++)
            if (fabs(c[idx[i]]) == minkept) last_min = idx[i];
        for (uint32_t i = 0, j = 0; i < n; i++) {
            if (j < got && idx[j] == i) {
                j++;
                continue;
            }
            if (c[i] == 0) continue;
            if (fabs(c[i]) > minkept || (fabs(c[i]) == minkept && i < last_min)) tie_ok = 0;
        }
    }
    CHECK(tie_ok, "keep count with many ties: count, order, top, lowest index among ties");
    double z[4] = {0, 0, 0, 0};
    tw_keep_policy k = {TW_KEEP_COUNT, 2, 0};
    CHECK(tw_bake_keep(&k, z, 4, idx, val, &fr) == 0 && fr == 1.0, "all-zero vector");
}

/* ---- scene file round trip ----------------------------------------------------------- */

/* A sphere standing on a plane, baked to a file with small chunks: the reader returns the
 * same info, mesh, coefficients (= dense bake + keep policy) and reference; 1 and 2 threads
 * give identical bytes; bad inputs fail cleanly. */
static void test_round_trip(void)
{
    tw_mesh sph, m;
    double c[3] = {0, 0.5, 0};
    mesh_sphere(&sph, 0.5, c, 6, 10);
    /* Append a 2-triangle ground plane. */
    mesh_alloc(&m, sph.vertex_count + 4, sph.triangle_count + 2);
    memcpy(m.positions, sph.positions, 12 * (size_t)sph.vertex_count);
    memcpy(m.triangles, sph.triangles, 12 * (size_t)sph.triangle_count);
    float G[4][3] = {{-2, 0, -2}, {2, 0, -2}, {2, 0, 2}, {-2, 0, 2}};
    memcpy(m.positions + 3 * sph.vertex_count, G, sizeof G);
    uint32_t o = sph.vertex_count, *t = m.triangles + 3 * sph.triangle_count;
    t[0] = o, t[1] = o + 2, t[2] = o + 1, t[3] = o, t[4] = o + 3, t[5] = o + 2;
    tw_mesh_compute_normals(&m);
    tw_scene_info s = settings(TW_DOMAIN_CUBE, 3, "haar", "db2", "ggx:0.4:0.9", 4, 4);
    s.keep[0] = (tw_keep_policy){TW_KEEP_COUNT, 40, 0};
    s.keep[1] = (tw_keep_policy){TW_KEEP_ENERGY, 0, 0.99};
    s.chunk_vertices = 7;
    strcpy(s.source, "generated sphere on a plane");
    char p1[256], p2[256];
    snprintf(p1, sizeof p1, "/tmp/tw_test_bake_%d_1.tws", (int)getpid());
    snprintf(p2, sizeof p2, "/tmp/tw_test_bake_%d_2.tws", (int)getpid());
    tw_bake *b;
    tw_error e;
    tw_result r = tw_bake_create(&m, &s, &b, &e);
    CHECK(r == TW_OK, "create: %s", e.message);
    if (r != TW_OK) return;
    tw_bake_stats st1, st2;
    r = tw_bake_run(b, p1, 1, 1, &st1, &e);
    CHECK(r == TW_OK, "run 1 thread: %s", e.message);
    r = tw_bake_run(b, p2, 2, 1, &st2, &e);
    CHECK(r == TW_OK, "run 2 threads: %s", e.message);
    size_t n1 = 0, n2 = 0;
    unsigned char *f1 = th_slurp(p1, &n1), *f2 = th_slurp(p2, &n2);
    CHECK(f1 && f2 && n1 == n2 && !memcmp(f1, f2, n1), "1 and 2 threads: identical files (%zu, %zu bytes)", n1, n2);
    CHECK(st1.rays_cast == st2.rays_cast && st1.rays_cast > 0, "same rays traced");
    CHECK(st1.rays_cast + st1.rays_blocked_horizon ==
              (uint64_t)m.vertex_count * 384 * tw_bake_info(b)->rays_per_texel, "ray accounting: %llu + %llu",
          (unsigned long long)st1.rays_cast, (unsigned long long)st1.rays_blocked_horizon);
    free(f2);

    tw_scene *sc;
    r = tw_scene_open(p1, &sc, &e);
    CHECK(r == TW_OK, "open: %s", e.message);
    if (r == TW_OK) {
        tw_scene_info in;
        in.size = sizeof in;
        CHECK(tw_scene_get_info(sc, &in) == TW_OK, "get_info");
        const tw_scene_info *bi = tw_bake_info(b);
        CHECK(in.vertex_count == m.vertex_count && in.triangle_count == m.triangle_count &&
                  in.domain.kind == TW_DOMAIN_CUBE && in.domain.level == 3 &&
                  !strcmp(in.family_v, "haar") && !strcmp(in.family_rho, "db2") &&
                  in.reference_level == 4 && in.chunk_vertices == 7 &&
                  in.keep[0].mode == TW_KEEP_COUNT && in.keep[0].count == 40 &&
                  in.keep[1].mode == TW_KEEP_ENERGY && in.keep[1].energy == 0.99 &&
                  in.rays_per_texel == bi->rays_per_texel && in.ray_offset == bi->ray_offset &&
                  in.seed == 7 && in.eye[1] == 3 && in.fov_deg == 45 &&
                  !strcmp(in.source, "generated sphere on a plane"),
              "info round trip");
        CHECK(!memcmp(&in.brdf, &s.brdf, sizeof in.brdf), "brdf round trip");
        CHECK(in.nnz[0] == st1.nnz[0] && in.nnz[1] == st1.nnz[1], "nnz");
        CHECK(!memcmp(tw_scene_positions(sc), m.positions, 12 * (size_t)m.vertex_count) &&
                  !memcmp(tw_scene_normals(sc), m.normals, 12 * (size_t)m.vertex_count) &&
                  !memcmp(tw_scene_triangles(sc), m.triangles, 12 * (size_t)m.triangle_count),
              "mesh round trip");
        uint64_t chunks = tw_scene_chunk_count(sc);
        CHECK(chunks == (m.vertex_count + 6) / 7, "chunk count %llu", (unsigned long long)chunks);
        double *dv = malloc(384 * 8), *dr = malloc(384 * 8);
        uint8_t *ref = malloc(1536);
        uint32_t idx[384];
        float val[384];
        int coeff_ok = 1, ref_ok = 1, kept_ok = 1, count_ok = 1;
        for (uint64_t ch = 0; ch < chunks; ch++) {
            tw_scene_coeffs cv, cr;
            tw_scene_reference rf;
            tw_result r1 = tw_scene_load_coeffs(sc, TW_SCENE_V, ch, &cv, &e);
            tw_result r2 = tw_scene_load_coeffs(sc, TW_SCENE_RHO, ch, &cr, &e);
            tw_result r3 = tw_scene_load_reference(sc, ch, &rf, &e);
            if (r1 || r2 || r3) {
                CHECK(0, "load chunk %llu: %s", (unsigned long long)ch, e.message);
                break;
            }
            for (uint32_t i = 0; i < cv.vertex_count; i++) {
                uint32_t v = (uint32_t)cv.first_vertex + i;
                tw_bake_vertex_dense(b, v, NULL, NULL, ref, dv, dr, NULL, &e);
                const tw_scene_coeffs *cs[2] = {&cv, &cr};
                double *dense[2] = {dv, dr};
                for (int k = 0; k < 2; k++) {
                    double fr;
                    uint32_t nk = tw_bake_keep(&s.keep[k], dense[k], 384, idx, val, &fr);
                    uint64_t a = cs[k]->offsets[i], z = cs[k]->offsets[i + 1];
                    if (z - a != nk) coeff_ok = 0;
                    for (uint64_t q = a; q < z && q - a < nk; q++)
                        if (cs[k]->index[q] != idx[q - a] || cs[k]->value[q] != val[q - a])
                            coeff_ok = 0;
                    if (tw_scene_kept_energy(sc, (tw_scene_signal)k)[v] != (float)fr) kept_ok = 0;
                    if (k == 0 && nk > 40) count_ok = 0;
                }
                if (memcmp(rf.escaped + (size_t)i * rf.texel_count, ref, 1536)) ref_ok = 0;
            }
            tw_scene_coeffs_free(&cv);
            tw_scene_coeffs_free(&cr);
            tw_scene_reference_free(&rf);
        }
        CHECK(coeff_ok, "stored coefficients = dense bake + keep policy, every vertex");
        CHECK(kept_ok, "stored kept energies");
        CHECK(count_ok, "keep 40 respected for V");
        CHECK(ref_ok, "stored reference visibility");
        tw_scene_coeffs bad;
        CHECK(tw_scene_load_coeffs(sc, TW_SCENE_V, chunks, &bad, &e) == TW_ERR_RANGE, "bad chunk");
        CHECK(tw_scene_bytes_decompressed(sc) > 0, "bytes decompressed counted");
        tw_scene *s2 = tw_scene_retain(sc);
        tw_scene_release(sc);
        CHECK(tw_scene_positions(s2)[0] == m.positions[0], "retain keeps it alive");
        tw_scene_release(s2);
        free(dv);
        free(dr);
        free(ref);
    }
    /* Truncated copies must fail cleanly. */
    int trunc_ok = 1;
    for (size_t cut = 0; f1 && cut < n1; cut += n1 / 37 + 1) {
        FILE *fp = fopen(p2, "wb");
        fwrite(f1, 1, cut, fp);
        fclose(fp);
        tw_scene *x = NULL;
        memset(&e, 0, sizeof e);
        if (tw_scene_open(p2, &x, &e) == TW_OK || x || !e.message[0]) trunc_ok = 0;
        tw_scene_release(x);
    }
    CHECK(trunc_ok, "truncated scene files fail with a message");
    tw_scene *x = NULL;
    CHECK(tw_scene_open("/nonexistent/s.tws", &x, &e) != TW_OK && !x, "missing file");
    /* The writer refuses inconsistent chunks. */
    tw_scene_writer *w;
    tw_scene_info wi = *tw_bake_info(b);
    unlink(p2);
    r = tw_scene_writer_create(p2, &wi, m.positions, m.normals, m.triangles, 1, &w, &e);
    CHECK(r == TW_OK, "writer create: %s", e.message);
    if (r == TW_OK) {
        uint64_t off[8] = {0, 1, 1, 1, 1, 1, 1, 2};
        uint32_t ix[2] = {5, 3};
        float vx[2] = {1, 1}, kp[7] = {1, 1, 1, 1, 1, 1, 1};
        tw_scene_coeffs cv = {0, 7, off, ix, vx, NULL};
        uint8_t *refb = calloc(7 * 1536, 1);
        r = tw_scene_writer_add_chunk(w, &cv, &cv, kp, kp, refb, &e);
        CHECK(r == TW_OK, "valid chunk accepted: %s", e.message);
        cv.first_vertex = 7;
        ix[1] = 999;
        CHECK(tw_scene_writer_add_chunk(w, &cv, &cv, kp, kp, refb, &e) == TW_ERR_INVALID_ARGUMENT,
              "index out of range refused: %s", e.message);
        CHECK(tw_scene_writer_finish(w, &e) == TW_ERR_INVALID_ARGUMENT, "incomplete refused");
        tw_scene_writer_destroy(w);
        CHECK(access(p2, F_OK) != 0, "no partial file after a failed writer");
        free(refb);
    }
    /* Packets and single rays trace the same rays with the same answers. */
    uint64_t ng = tw_bake_grid_texels(b);
    uint16_t *e1 = malloc(ng * 2), *e2 = malloc(ng * 2);
    int same = 1;
    for (uint32_t v = 0; v < m.vertex_count; v++) {
        tw_bake_set_packets(b, 1);
        uint64_t r1 = tw_bake_trace_vertex(b, v, e1);
        tw_bake_set_packets(b, 0);
        uint64_t r2 = tw_bake_trace_vertex(b, v, e2);
        if (r1 != r2 || memcmp(e1, e2, ng * 2)) same = 0;
    }
    tw_bake_set_packets(b, 1);
    CHECK(same, "8-ray packets and rtcOccluded1 give identical escaped counts");
    free(e1);
    free(e2);
    free(f1);
    unlink(p1);
    unlink(p2);
    tw_bake_destroy(b);
    tw_mesh_free(&m);
    tw_mesh_free(&sph);
}

/* ---- the twgen scene command ----------------------------------------------------------- */

/* Runs twgen scene with a NULL-terminated argument list; returns its exit status. */
static int run_cmd(const char *const *args)
{
    char *argv[64];
    int argc = 0;
    argv[argc++] = (char *)"scene";
    for (; *args && argc < 63; args++) argv[argc++] = (char *)*args;
    argv[argc] = NULL;
    fflush(stdout);
    return twgen_cmd_scene(argc, argv);
}

/* Exit statuses: 2 for every bad flag or value, 1 for a bad mesh, 0 for a good run; no
 * output file unless the run succeeded; the camera with up and fov reaches the file. */
static void test_cli(void)
{
    char obj[256], out[256];
    snprintf(obj, sizeof obj, "/tmp/tw_test_bake_cli_%d.obj", (int)getpid());
    snprintf(out, sizeof out, "/tmp/tw_test_bake_cli_%d.tws", (int)getpid());
    FILE *fp = fopen(obj, "w");
    fputs("v 0 0 0\nv 1 0 0\nv 1 0 -1\nv 0 0 -1\nv 0.5 0.5 -0.5\nf 1 2 5\nf 2 3 5\nf 3 4 5\n"
          "f 4 1 5\nf 1 4 3 2\n", fp);
    fclose(fp);
    const char *O = out, *M = obj;
    struct { const char *args[12]; int want; } cases[] = {
        {{NULL}, 2},
        {{"--help", NULL}, 0},
        {{M, NULL}, 2},
        {{"-o", O, NULL}, 2},
        {{M, "-o", O, "--res", "33", NULL}, 2},
        {{M, "-o", O, "--res", "0", NULL}, 2},
        {{M, "-o", O, "--res", "2048", NULL}, 2},
        {{M, "-o", O, "--domain", "sphere", NULL}, 2},
        {{M, "-o", O, "--family-v", "nope", NULL}, 2},
        {{M, "-o", O, "--family-rho", "db99", NULL}, 2},
        {{M, "-o", O, "--brdf", "ggx:5", NULL}, 2},
        {{M, "-o", O, "--brdf", "merl:x", "--merl-table", "/nonexistent", NULL}, 1},
        {{M, "-o", O, "--camera", "1,2:3", NULL}, 2},
        {{M, "-o", O, "--camera", "0,0,1:0,0,1", NULL}, 2},
        {{M, "-o", O, "--camera", "0,0,1:0,0,0:0,0,1", NULL}, 2},
        {{M, "-o", O, "--camera", "0,0,1:0,0,0:0,1,0:200", NULL}, 2},
        {{M, "-o", O, "--rays-per-texel", "5", NULL}, 2},
        {{M, "-o", O, "--res", "16", "--reference-level", "3", NULL}, 2},
        {{M, "-o", O, "--reference-level", "11", NULL}, 2},
        {{M, "-o", O, "--keep", "0", NULL}, 2},
        {{M, "-o", O, "--keep-energy", "1.5", NULL}, 2},
        {{M, "-o", O, "--threads", "-1", NULL}, 2},
        {{M, "-o", O, "--brdf-samples", "x", NULL}, 2},
        {{M, "-o", O, "--frobnicate", "1", NULL}, 2},
        {{M, M, "-o", O, NULL}, 2},
        {{M, "-o", O, "--res", NULL}, 2},
        {{"/nonexistent/mesh.obj", "-o", O, "-q", NULL}, 1},
    };
    int ok = 1;
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        unlink(out);
        int got = run_cmd(cases[i].args);
        if (got != cases[i].want) {
            ok = 0;
            fprintf(stderr, "FAIL case %zu: exit %d, want %d\n", i, got, cases[i].want);
        }
        if (access(out, F_OK) == 0) {
            ok = 0;
            fprintf(stderr, "FAIL case %zu left an output file\n", i);
        }
    }
    CHECK(ok, "every bad invocation exits 2 (usage) or 1 (failure) without output");
    /* A corrupt mesh: exit 1, no output. */
    fp = fopen(obj, "w");
    fputs("v 0 0 0\nv 1 0 0\nf 1 2 3\n", fp);
    fclose(fp);
    const char *bad[] = {M, "-o", O, "-q", NULL};
    CHECK(run_cmd(bad) == 1 && access(out, F_OK) != 0, "corrupt mesh: exit 1, no file");
    fp = fopen(obj, "w");
    fputs("v 0 0 0\nv 1 0 0\nv 1 0 -1\nv 0 0 -1\nv 0.5 0.5 -0.5\nf 1 2 5\nf 2 3 5\nf 3 4 5\n"
          "f 4 1 5\nf 1 4 3 2\n", fp);
    fclose(fp);
    const char *good[] = {M, "-o", O, "--res", "4", "--domain", "octa", "--family-v", "db2",
                          "--family-rho", "sym4", "--brdf", "blinn:30", "--camera",
                          "0,1,3:0,0,0:0,1,0:30", "--keep-v", "5", "--keep-energy-rho", "0.9",
                          "--rays-per-texel", "4", "--threads", "2", "-q", NULL};
    CHECK(run_cmd(good) == 0, "good run exits 0");
    tw_scene *sc;
    tw_error e;
    if (tw_scene_open(out, &sc, &e) == TW_OK) {
        tw_scene_info in;
        in.size = sizeof in;
        tw_scene_get_info(sc, &in);
        CHECK(in.domain.kind == TW_DOMAIN_OCTA && in.domain.level == 2 &&
                  in.reference_level == 3 && !strcmp(in.family_v, "db2") &&
                  !strcmp(in.family_rho, "sym4") && in.brdf.model == TW_BRDF_BLINN &&
                  in.brdf.exponent == 30 && in.eye[2] == 3 && in.up[1] == 1 &&
                  in.fov_deg == 30 && in.keep[0].mode == TW_KEEP_COUNT && in.keep[0].count == 5 &&
                  in.keep[1].mode == TW_KEEP_ENERGY && in.keep[1].energy == 0.9 &&
                  in.vertex_count == 5 && in.triangle_count == 6,
              "flags reach the file");
        tw_scene_release(sc);
    } else {
        CHECK(0, "open CLI output: %s", e.message);
    }
    unlink(out);
    unlink(obj);
}

/* Returns 0 when all checks passed. */
int main(void)
{
    uint64_t seed = th_seed();
    test_sphere();
    test_open_box();
    test_brdf_slices();
    test_keep(seed);
    test_round_trip();
    test_cli();
    return th_finish("test_bake");
}
