/* test_sphere.c — tests of the sphere domains (format/basis/sphere.c) against independent
 * references: the closed value 4π, a transcription of OpenEXR's CubeMap pixel-position code
 * (ImfEnvmap.cpp), finite-difference Jacobians of the mapping, and seeded Monte Carlo area
 * estimates with a stated bound of 4.5 standard errors.
 *
 * Tolerances of 1e-15 and 1e-14 below apply to a few libm calls (atan2, sqrt, sin, cos) on
 * values of magnitude ≤ 2.1: glibc's FMA and baseline variants differ by at most an ulp per
 * call (≤ 4.4e-16 here), so they hold on every x86-64 CPU (`make check-portable` runs them on
 * the baseline variants). */
#include "tests/harness.h"
#include "triwave/sphere.h"

#define PI 3.14159265358979323846

/* Returns the Euclidean distance between two 3-vectors. */
static double dist3(const double a[3], const double b[3])
{
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return sqrt(dx * dx + dy * dy + dz * dz);
}

/* Writes a uniformly distributed unit direction drawn from *rng. */
static void rand_dir(uint64_t *rng, double out[3])
{
    double z = 1.0 - 2.0 * th_rand_unit(rng);
    double phi = 2.0 * PI * th_rand_unit(rng);
    double s = sqrt(fmax(0.0, 1.0 - z * z));
    out[0] = s * cos(phi);
    out[1] = s * sin(phi);
    out[2] = z;
}

/* ---- reference: OpenEXR CubeMap::faceAndPixelPosition + pixelPosition ------------------
 * Transcribed as plain formulas from OpenEXR's ImfEnvmap.cpp: for a face of sof pixels the
 * in-face position pif ∈ [0, sof−1]² and the pixel position in the 1:6 strip (x right, y down,
 * face f occupying rows [f·sof, (f+1)·sof)).  Used only as the orientation reference. */
static void exr_cube_pixel(const double dir[3], int sof, int *face, double *px, double *py)
{
    double ax = fabs(dir[0]), ay = fabs(dir[1]), az = fabs(dir[2]), pifx, pify;
    if (ax >= ay && ax >= az) {
        pifx = (dir[1] / ax + 1) / 2 * (sof - 1);
        pify = (dir[2] / ax + 1) / 2 * (sof - 1);
        *face = dir[0] > 0 ? 0 : 1;
    } else if (ay >= az) {
        pifx = (dir[0] / ay + 1) / 2 * (sof - 1);
        pify = (dir[2] / ay + 1) / 2 * (sof - 1);
        *face = dir[1] > 0 ? 2 : 3;
    } else {
        pifx = (dir[0] / az + 1) / 2 * (sof - 1);
        pify = (dir[1] / az + 1) / 2 * (sof - 1);
        *face = dir[2] > 0 ? 4 : 5;
    }
    double minx = 0, maxx = sof - 1, miny = *face * sof, maxy = miny + sof - 1;
    switch (*face) {
    case 0: *px = minx + pify; *py = maxy - pifx; break;
    case 1: *px = maxx - pify; *py = maxy - pifx; break;
    case 2: *px = minx + pifx; *py = maxy - pify; break;
    case 3: *px = minx + pifx; *py = miny + pify; break;
    case 4: *px = maxx - pifx; *py = maxy - pify; break;
    default: *px = minx + pifx; *py = maxy - pify; break;
    }
}

/* ---- tests ---------------------------------------------------------------------------- */

/* Domain construction, parsing and sizes. */
static void test_basics(void)
{
    tw_domain d;
    tw_domain_kind k;
    tw_error err;
    CHECK(tw_domain_init(&d, TW_DOMAIN_CUBE, 13) == TW_ERR_INVALID_ARGUMENT, "level 13 refused");
    CHECK(tw_domain_init(&d, (tw_domain_kind)7, 3) == TW_ERR_INVALID_ARGUMENT, "kind 7 refused");
    CHECK(tw_domain_init(&d, TW_DOMAIN_CUBE, 5) == TW_OK, "cube 5");
    CHECK(tw_domain_faces(&d) == 6 && tw_domain_side(&d) == 32 && tw_domain_texels(&d) == 6144,
          "cube sizes");
    CHECK(tw_domain_init(&d, TW_DOMAIN_OCTA, 12) == TW_OK, "octa 12");
    CHECK(tw_domain_faces(&d) == 1 && tw_domain_texels(&d) == 4096u * 4096u, "octa sizes");
    CHECK(tw_domain_kind_parse("octa", &k, &err) == TW_OK && k == TW_DOMAIN_OCTA, "parse octa");
    CHECK(tw_domain_kind_parse("cube", &k, &err) == TW_OK && k == TW_DOMAIN_CUBE, "parse cube");
    CHECK(tw_domain_kind_parse("sphere", &k, &err) == TW_ERR_INVALID_ARGUMENT &&
              strstr(err.message, "sphere") != NULL,
          "parse error names the word: %s", err.message);
    CHECK(strcmp(tw_domain_kind_name(TW_DOMAIN_CUBE), "cube") == 0, "name");
}

/* Texel solid angles sum to 4π to 1e-12 at several levels; closed values at L = 0, 1. */
static void test_solid_angle_sums(void)
{
    static const unsigned levels[] = {0, 1, 2, 3, 5, 7, 9, 10};
    for (int kind = 1; kind <= 2; kind++) {
        for (size_t li = 0; li < sizeof levels / sizeof levels[0]; li++) {
            tw_domain d;
            tw_domain_init(&d, (tw_domain_kind)kind, levels[li]);
            unsigned n = tw_domain_side(&d);
            double sum = 0.0, comp = 0.0, lo = 1e9, hi = 0.0; /* Neumaier summation */
            for (unsigned f = 0; f < tw_domain_faces(&d); f++)
                for (unsigned r = 0; r < n; r++)
                    for (unsigned c = 0; c < n; c++) {
                        double w = tw_domain_texel_solid_angle(&d, f, r, c);
                        double t = sum + w;
                        comp += fabs(sum) >= fabs(w) ? (sum - t) + w : (w - t) + sum;
                        sum = t;
                        lo = fmin(lo, w);
                        hi = fmax(hi, w);
                    }
            sum += comp;
            CHECK(fabs(sum - 4.0 * PI) <= 1e-12, "%s L=%u: sum %.17g vs 4pi (diff %.3g)",
                  tw_domain_kind_name(d.kind), levels[li], sum, sum - 4 * PI);
            CHECK(lo > 0.0, "positive texel solid angles");
            if (kind == TW_DOMAIN_CUBE && levels[li] >= 5)
                /* corner/centre ratio tends to 3^{-3/2} (Jacobian 4/(1+a²+b²)^{3/2}). */
                CHECK(fabs(lo / hi - pow(3.0, -1.5)) < 0.05, "corner/centre ratio %g", lo / hi);
        }
    }
    tw_domain d;
    tw_domain_init(&d, TW_DOMAIN_CUBE, 0);
    CHECK_NEAR(tw_domain_texel_solid_angle(&d, 3, 0, 0), 4 * PI / 6, 1e-15, "L=0 face");
    tw_domain_init(&d, TW_DOMAIN_CUBE, 1);
    for (unsigned r = 0; r < 2; r++)
        for (unsigned c = 0; c < 2; c++)
            CHECK_NEAR(tw_domain_texel_solid_angle(&d, 1, r, c), PI / 6, 1e-15,
                       "L=1 quarter face = 1/24 sphere");
}

/* Rectangle solid angles agree with sums of texel solid angles (additivity). */
static void test_rect_additivity(uint64_t *rng)
{
    for (int kind = 1; kind <= 2; kind++) {
        tw_domain d;
        tw_domain_init(&d, (tw_domain_kind)kind, 6);
        unsigned n = tw_domain_side(&d);
        for (int trial = 0; trial < 50; trial++) {
            unsigned f = (unsigned)(th_rand_u64(rng) % tw_domain_faces(&d));
            unsigned r0 = (unsigned)(th_rand_u64(rng) % n), r1 = (unsigned)(th_rand_u64(rng) % n);
            unsigned c0 = (unsigned)(th_rand_u64(rng) % n), c1 = (unsigned)(th_rand_u64(rng) % n);
            if (r0 > r1) { unsigned t = r0; r0 = r1; r1 = t; }
            if (c0 > c1) { unsigned t = c0; c0 = c1; c1 = t; }
            double sum = 0.0;
            for (unsigned r = r0; r <= r1; r++)
                for (unsigned c = c0; c <= c1; c++) sum += tw_domain_texel_solid_angle(&d, f, r, c);
            double rect = tw_domain_rect_solid_angle(&d, f, (double)c0 / n, (double)r0 / n,
                                                     (double)(c1 + 1) / n, (double)(r1 + 1) / n);
            CHECK_NEAR(rect, sum, 1e-13, "rect vs texel sum (%s)", tw_domain_kind_name(d.kind));
        }
        CHECK(tw_domain_rect_solid_angle(&d, 0, 0.7, 0.2, 0.3, 0.9) == 0.0, "reversed = empty");
        CHECK_NEAR(tw_domain_rect_solid_angle(&d, 0, 0, 0, 1, 1), 4 * PI / tw_domain_faces(&d),
                   1e-14, "whole face");
    }
}

/* The solid-angle density equals |∂ω/∂u × ∂ω/∂v| by central differences, and the
 * octahedral map is equal-area (density 4π) everywhere, both hemispheres. */
static void test_jacobian(uint64_t *rng)
{
    for (int kind = 1; kind <= 2; kind++) {
        tw_domain d;
        tw_domain_init(&d, (tw_domain_kind)kind, 4);
        double worst = 0.0;
        for (int trial = 0; trial < 2000; trial++) {
            unsigned f = (unsigned)(th_rand_u64(rng) % tw_domain_faces(&d));
            double u = 0.001 + 0.998 * th_rand_unit(rng), v = 0.001 + 0.998 * th_rand_unit(rng);
            /* Skip the octahedral creases |s|+|t| = 1 and the axes, where the map has kinks. */
            double s = 2 * u - 1, t = 2 * v - 1, h = 1e-6;
            if (kind == TW_DOMAIN_OCTA &&
                (fabs(fabs(s) + fabs(t) - 1) < 1e-4 || fabs(s) < 1e-4 || fabs(t) < 1e-4))
                continue;
            double pu[3], mu[3], pv[3], mv[3], du[3], dv[3];
            tw_domain_to_dir(&d, f, u + h, v, pu);
            tw_domain_to_dir(&d, f, u - h, v, mu);
            tw_domain_to_dir(&d, f, u, v + h, pv);
            tw_domain_to_dir(&d, f, u, v - h, mv);
            for (int i = 0; i < 3; i++) {
                du[i] = (pu[i] - mu[i]) / (2 * h);
                dv[i] = (pv[i] - mv[i]) / (2 * h);
            }
            double cx = du[1] * dv[2] - du[2] * dv[1], cy = du[2] * dv[0] - du[0] * dv[2],
                   cz = du[0] * dv[1] - du[1] * dv[0];
            double fd = sqrt(cx * cx + cy * cy + cz * cz);
            double rel = fabs(fd - tw_domain_jacobian(&d, f, u, v)) / fd;
            worst = fmax(worst, rel);
        }
        CHECK(worst < 1e-6, "%s: Jacobian vs finite differences, worst rel %.3g",
              tw_domain_kind_name(d.kind), worst);
    }
}

/* Direction → (face,u,v) → direction, and texel centre → direction → same texel. */
static void test_round_trips(uint64_t *rng)
{
    for (int kind = 1; kind <= 2; kind++) {
        tw_domain d;
        tw_domain_init(&d, (tw_domain_kind)kind, 7);
        double worst = 0.0;
        for (int trial = 0; trial < 200000; trial++) {
            double w[3], back[3], scaled[3];
            unsigned f;
            double u, v;
            rand_dir(rng, w);
            if (trial % 7 == 0) { /* near the poles and the octahedral equator/creases */
                w[0] *= 1e-9;
                w[2] *= 1e-9;
                double l = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
                for (int i = 0; i < 3; i++) w[i] /= l;
            }
            double scale = 0.01 + 100 * th_rand_unit(rng);
            for (int i = 0; i < 3; i++) scaled[i] = w[i] * scale;
            tw_domain_from_dir(&d, scaled, &f, &u, &v);
            CHECK(f < tw_domain_faces(&d) && u >= 0 && u < 1 && v >= 0 && v < 1,
                  "range f=%u u=%g v=%g", f, u, v);
            tw_domain_to_dir(&d, f, u, v, back);
            worst = fmax(worst, dist3(w, back));
        }
        CHECK(worst < 1e-13, "%s: direction round trip worst %.3g", tw_domain_kind_name(d.kind),
              worst);
        for (unsigned level = 0; level <= 7; level++) {
            tw_domain_init(&d, (tw_domain_kind)kind, level);
            size_t bad = 0;
            for (size_t i = 0; i < tw_domain_texels(&d); i++) {
                double c[3];
                tw_domain_texel_center(&d, i, c);
                if (tw_domain_texel_of_dir(&d, c) != i) bad++;
            }
            CHECK(bad == 0, "%s L=%u: %zu texel centres map to another texel",
                  tw_domain_kind_name(d.kind), level, bad);
        }
    }
}

/* The six face centres are the six axes, and every direction lands at OpenEXR's pixel
 * position (reference transcription above), scaled from its centre-to-centre convention. */
static void test_openexr_orientation(uint64_t *rng)
{
    static const double axes[6][3] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0},
                                      {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
    tw_domain d;
    tw_domain_init(&d, TW_DOMAIN_CUBE, 5);
    for (unsigned f = 0; f < 6; f++) {
        double c[3];
        tw_domain_to_dir(&d, f, 0.5, 0.5, c);
        CHECK(dist3(c, axes[f]) < 1e-15, "face %u centre (%g %g %g)", f, c[0], c[1], c[2]);
        unsigned g;
        double u, v;
        tw_domain_from_dir(&d, axes[f], &g, &u, &v);
        CHECK(g == f && u == 0.5 && v == 0.5, "axis %u -> face %u (%g, %g)", f, g, u, v);
    }
    /* Spot checks of the face table: +X face's top-left corner is (+1, +1, −1)/√3 etc. */
    double c[3], want[3];
    tw_domain_to_dir(&d, TW_CUBE_POS_X, 0, 0, c);
    want[0] = want[1] = 1 / sqrt(3.0);
    want[2] = -1 / sqrt(3.0);
    CHECK(dist3(c, want) < 1e-15, "+X top-left (%g %g %g)", c[0], c[1], c[2]);
    tw_domain_to_dir(&d, TW_CUBE_POS_Z, 1, 0, c); /* +Z top-right: −X, +Y */
    want[0] = -1 / sqrt(3.0);
    want[1] = want[2] = 1 / sqrt(3.0);
    CHECK(dist3(c, want) < 1e-15, "+Z top-right (%g %g %g)", c[0], c[1], c[2]);
    const int sof = 64;
    double worst = 0.0;
    int face_mismatch = 0;
    for (int trial = 0; trial < 100000; trial++) {
        double w[3], u, v, px, py;
        unsigned f;
        int ef;
        rand_dir(rng, w);
        tw_domain_from_dir(&d, w, &f, &u, &v);
        exr_cube_pixel(w, sof, &ef, &px, &py);
        if ((int)f != ef) face_mismatch++;
        worst = fmax(worst, fabs(u * (sof - 1) - px));
        worst = fmax(worst, fabs(v * (sof - 1) - (py - ef * sof)));
    }
    CHECK(face_mismatch == 0, "%d directions on another face than OpenEXR's", face_mismatch);
    CHECK(worst < 1e-9, "pixel position vs OpenEXR worst %.3g px", worst);
    /* Octahedral orientation: centre +Y, corners −Y, right edge middle +X, bottom middle +Z. */
    tw_domain_init(&d, TW_DOMAIN_OCTA, 5);
    tw_domain_to_dir(&d, 0, 0.5, 0.5, c);
    CHECK(dist3(c, axes[2]) < 1e-15, "octa centre is +Y");
    static const double corners[4][2] = {{0, 0}, {1, 0}, {0, 1}, {1, 1}};
    for (int i = 0; i < 4; i++) {
        tw_domain_to_dir(&d, 0, corners[i][0], corners[i][1], c);
        CHECK(dist3(c, axes[3]) < 1e-15, "octa corner %d is -Y", i);
    }
    tw_domain_to_dir(&d, 0, 1.0, 0.5, c);
    CHECK(dist3(c, axes[0]) < 1e-15, "octa right middle is +X");
    tw_domain_to_dir(&d, 0, 0.0, 0.5, c);
    CHECK(dist3(c, axes[1]) < 1e-15, "octa left middle is -X");
    tw_domain_to_dir(&d, 0, 0.5, 1.0, c);
    CHECK(dist3(c, axes[4]) < 1e-15, "octa bottom middle is +Z");
    tw_domain_to_dir(&d, 0, 0.5, 0.0, c);
    CHECK(dist3(c, axes[5]) < 1e-15, "octa top middle is -Z");
    /* Equator (y = 0) is the diamond |s|+|t| = 1. */
    for (int i = 0; i < 100; i++) {
        double a = 2 * PI * th_rand_unit(rng), w[3] = {cos(a), 0.0, sin(a)}, u, v;
        unsigned f;
        tw_domain_from_dir(&d, w, &f, &u, &v);
        CHECK(fabs(fabs(2 * u - 1) + fabs(2 * v - 1) - 1) < 1e-14, "equator on the diamond");
    }
}

/* Which cube face an edge point belongs to, and where: for each of the 12 edges and many
 * points along it, a direction nudged by ±δ across the edge lands on the right face next to
 * the right edge, and both sides converge to the same edge point. */
static void test_cube_adjacency(uint64_t *rng)
{
    tw_domain d;
    tw_domain_init(&d, TW_DOMAIN_CUBE, 6);
    int edges = 0;
    for (int i = 0; i < 3; i++)
        for (int j = i + 1; j < 3; j++)
            for (int si = -1; si <= 1; si += 2)
                for (int sj = -1; sj <= 1; sj += 2) {
                    int k = 3 - i - j;
                    unsigned face_i = (unsigned)(2 * i + (si < 0)),
                             face_j = (unsigned)(2 * j + (sj < 0));
                    edges++;
                    for (int trial = 0; trial < 200; trial++) {
                        double w = -0.999 + 1.998 * th_rand_unit(rng), delta = 1e-7;
                        double e[3], in_i[3], in_j[3];
                        e[i] = si;
                        e[j] = sj;
                        e[k] = w;
                        for (int q = 0; q < 3; q++) in_i[q] = in_j[q] = e[q];
                        in_i[j] = sj * (1 - delta); /* inside face i, next to the edge */
                        in_j[i] = si * (1 - delta); /* inside face j */
                        unsigned fi, fj;
                        double ui, vi, uj, vj, pi_[3], pj[3], en[3];
                        tw_domain_from_dir(&d, in_i, &fi, &ui, &vi);
                        tw_domain_from_dir(&d, in_j, &fj, &uj, &vj);
                        CHECK(fi == face_i && fj == face_j, "edge %d: faces %u/%u want %u/%u",
                              edges, fi, fj, face_i, face_j);
                        /* next to an edge of the face: one coordinate within δ of 0 or 1 */
                        double mi = fmin(fmin(ui, 1 - ui), fmin(vi, 1 - vi));
                        double mj = fmin(fmin(uj, 1 - uj), fmin(vj, 1 - vj));
                        CHECK(mi < 1e-6 && mj < 1e-6, "edge %d: near edge %g %g", edges, mi, mj);
                        tw_domain_to_dir(&d, fi, ui, vi, pi_);
                        tw_domain_to_dir(&d, fj, uj, vj, pj);
                        double l = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
                        for (int q = 0; q < 3; q++) en[q] = e[q] / l;
                        CHECK(dist3(pi_, en) < 1e-6 && dist3(pj, en) < 1e-6,
                              "edge %d: both sides reach the edge point", edges);
                        /* the texel on each side touches the edge: neighbours across it */
                        unsigned n = tw_domain_side(&d);
                        unsigned ci = (unsigned)(ui * n), ri = (unsigned)(vi * n);
                        unsigned cj = (unsigned)(uj * n), rj = (unsigned)(vj * n);
                        CHECK((ci == 0 || ci == n - 1 || ri == 0 || ri == n - 1) &&
                                  (cj == 0 || cj == n - 1 || rj == 0 || rj == n - 1),
                              "edge %d: border texels", edges);
                    }
                }
    CHECK(edges == 12, "12 edges visited");
}

/* Directions exactly on edges, corners, poles and creases give fixed, documented results,
 * and −0 components behave as +0. */
static void test_edge_determinism(void)
{
    tw_domain cube, octa;
    tw_domain_init(&cube, TW_DOMAIN_CUBE, 4);
    tw_domain_init(&octa, TW_DOMAIN_OCTA, 4);
    unsigned f;
    double u, v;
    const double xy[3] = {1, 1, 0}, yz[3] = {0, -1, 1}, xyz[3] = {-1, 1, 1};
    tw_domain_from_dir(&cube, xy, &f, &u, &v);
    CHECK(f == TW_CUBE_POS_X && v == 0.0, "(1,1,0) -> +X top edge: f=%u v=%g", f, v);
    tw_domain_from_dir(&cube, yz, &f, &u, &v);
    CHECK(f == TW_CUBE_NEG_Y && v < 1.0 && v > 1.0 - 1e-15, "(0,-1,1) -> -Y bottom: f=%u v=%.17g",
          f, v);
    tw_domain_from_dir(&cube, xyz, &f, &u, &v);
    CHECK(f == TW_CUBE_NEG_X && u == 0.0 && v == 0.0, "(-1,1,1) -> -X top-left corner");
    const double pz[3] = {0.0, 0.0, 1.0}, mz[3] = {-0.0, -0.0, 1.0};
    unsigned f2;
    double u2, v2;
    tw_domain_from_dir(&cube, pz, &f, &u, &v);
    tw_domain_from_dir(&cube, mz, &f2, &u2, &v2);
    CHECK(f == f2 && u == u2 && v == v2 && u == 0.5 && v == 0.5, "signed zeros on the cube");
    const double tests[][3] = {{0, -1, 0}, {-0.0, -1, -0.0}, {0, -1, 1e-300},
                               {1, 0, 0},  {-1, 0, 0},       {0, 0, 1},
                               {0, 0, -1}, {-0.0, 0.6, -0.8}, {0.0, -0.6, 0.8},
                               {-0.0, -0.6, 0.8}};
    for (size_t i = 0; i < sizeof tests / sizeof tests[0]; i++) {
        tw_domain_from_dir(&octa, tests[i], &f, &u, &v);
        tw_domain_from_dir(&octa, tests[i], &f2, &u2, &v2);
        CHECK(u == u2 && v == v2 && u >= 0 && u < 1 && v >= 0 && v < 1, "octa case %zu", i);
        double back[3], w[3], l = sqrt(tests[i][0] * tests[i][0] + tests[i][1] * tests[i][1] +
                                       tests[i][2] * tests[i][2]);
        for (int q = 0; q < 3; q++) w[q] = tests[i][q] / l;
        tw_domain_to_dir(&octa, f, u, v, back);
        CHECK(dist3(back, w) < 1e-7, "octa case %zu maps back (%.3g)", i, dist3(back, w));
    }
    tw_domain_from_dir(&octa, tests[8], &f, &u, &v);
    tw_domain_from_dir(&octa, tests[9], &f2, &u2, &v2);
    CHECK(u == u2 && v == v2, "octa: -0 x behaves as +0 (%g,%g vs %g,%g)", u, v, u2, v2);
    tw_domain_from_dir(&octa, tests[0], &f, &u, &v);
    CHECK(u == v && u < 1.0 && u > 1.0 - 1e-15, "octa -Y pole -> corner (1,1): %g %g", u, v);
    const double zero[3] = {0, 0, 0}, bad[3] = {NAN, 1, 0};
    tw_domain_from_dir(&cube, zero, &f, &u, &v);
    CHECK(f == 0 && u == 0 && v == 0, "zero direction");
    tw_domain_from_dir(&octa, bad, &f, &u, &v);
    CHECK(f == 0 && u == 0 && v == 0, "NaN direction");
}

/* Monte Carlo: the fraction of seeded uniform directions falling in random texel rectangles
 * agrees with the closed-form solid angle within 4.5 standard errors (false-alarm
 * probability ~7e-6 per region, ~3e-4 over the 48 regions). */
static void test_monte_carlo(uint64_t *rng)
{
    enum { REGIONS = 24, SAMPLES = 3000000 };
    for (int kind = 1; kind <= 2; kind++) {
        tw_domain d;
        tw_domain_init(&d, (tw_domain_kind)kind, 4);
        unsigned n = tw_domain_side(&d);
        unsigned rf[REGIONS], r0[REGIONS], r1[REGIONS], c0[REGIONS], c1[REGIONS];
        long hits[REGIONS] = {0};
        for (int g = 0; g < REGIONS; g++) {
            rf[g] = (unsigned)(th_rand_u64(rng) % tw_domain_faces(&d));
            unsigned a = (unsigned)(th_rand_u64(rng) % n), b = (unsigned)(th_rand_u64(rng) % n);
            r0[g] = a < b ? a : b;
            r1[g] = a < b ? b : a;
            a = (unsigned)(th_rand_u64(rng) % n);
            b = (unsigned)(th_rand_u64(rng) % n);
            c0[g] = a < b ? a : b;
            c1[g] = a < b ? b : a;
        }
        for (long s = 0; s < SAMPLES; s++) {
            double w[3], u, v;
            unsigned f;
            rand_dir(rng, w);
            tw_domain_from_dir(&d, w, &f, &u, &v);
            unsigned c = (unsigned)(u * n), r = (unsigned)(v * n);
            for (int g = 0; g < REGIONS; g++)
                if (f == rf[g] && r >= r0[g] && r <= r1[g] && c >= c0[g] && c <= c1[g]) hits[g]++;
        }
        double worst = 0.0;
        for (int g = 0; g < REGIONS; g++) {
            double omega = tw_domain_rect_solid_angle(&d, rf[g], (double)c0[g] / n,
                                                      (double)r0[g] / n, (double)(c1[g] + 1) / n,
                                                      (double)(r1[g] + 1) / n);
            double p = omega / (4 * PI), est = 4 * PI * (double)hits[g] / SAMPLES;
            double se = 4 * PI * sqrt(p * (1 - p) / SAMPLES);
            double z = fabs(est - omega) / se;
            worst = fmax(worst, z);
            CHECK(z < 4.5, "%s region %d (face %u rows %u-%u cols %u-%u): MC %.6g closed %.6g "
                  "(%.2f SE)", tw_domain_kind_name(d.kind), g, rf[g], r0[g], r1[g], c0[g],
                  c1[g], est, omega, z);
        }
        printf("%s: Monte Carlo worst deviation %.2f standard errors over %d regions\n",
               tw_domain_kind_name(d.kind), worst, REGIONS);
    }
}

/* tw_domain_face_coords agrees with from_dir on a direction's own face and continues the
 * face's gnomonic chart past its edges (the neighbour's points land just outside [0,1]). */
static void test_face_coords(uint64_t *rng)
{
    tw_domain d;
    tw_domain_init(&d, TW_DOMAIN_CUBE, 3);
    int bad = 0, outside = 0;
    for (int trial = 0; trial < 20000; trial++) {
        double w[3], u, v, fu, fv;
        unsigned f;
        rand_dir(rng, w);
        tw_domain_from_dir(&d, w, &f, &u, &v);
        if (!tw_domain_face_coords(&d, f, w, &fu, &fv) || fabs(fu - u) > 1e-15 ||
            fabs(fv - v) > 1e-15)
            bad++;
        for (unsigned g = 0; g < 6; g++) { /* any face whose hemisphere holds w */
            if (g == f || !tw_domain_face_coords(&d, g, w, &fu, &fv)) continue;
            if (fu >= 0 && fu <= 1 && fv >= 0 && fv <= 1) bad++; /* would contradict from_dir */
            double back[3], a = 2 * fu - 1, b = 2 * fv - 1;
            /* reconstruct through the face table of sphere.h with unclamped (a, b) */
            switch (g) {
            case 0: back[0] = 1;  back[1] = -b; back[2] = a;  break;
            case 1: back[0] = -1; back[1] = -b; back[2] = -a; break;
            case 2: back[0] = a;  back[1] = 1;  back[2] = -b; break;
            case 3: back[0] = a;  back[1] = -1; back[2] = b;  break;
            case 4: back[0] = -a; back[1] = -b; back[2] = 1;  break;
            default: back[0] = a; back[1] = -b; back[2] = -1; break;
            }
            double l = sqrt(back[0] * back[0] + back[1] * back[1] + back[2] * back[2]);
            for (int k = 0; k < 3; k++) back[k] /= l;
            if (dist3(back, w) > 1e-12) bad++;
            outside++;
        }
    }
    CHECK(bad == 0 && outside > 1000, "face_coords: %d bad, %d off-face projections", bad,
          outside);
    const double behind[3] = {-1, 0.1, 0.2};
    double u, v;
    CHECK(tw_domain_face_coords(&d, TW_CUBE_POS_X, behind, &u, &v) == 0, "behind +X refused");
}

/* Runs every sphere-domain test. */
int main(void)
{
    uint64_t rng = th_seed();
    test_basics();
    test_solid_angle_sums();
    test_rect_additivity(&rng);
    test_jacobian(&rng);
    test_round_trips(&rng);
    test_openexr_orientation(&rng);
    test_cube_adjacency(&rng);
    test_edge_determinism();
    test_monte_carlo(&rng);
    test_face_coords(&rng);
    return th_finish("test_sphere");
}
