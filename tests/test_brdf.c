/* test_brdf.c — BRDF models of format/scene/brdf.c against brute-force hemisphere quadrature
 * (white-furnace / energy integrals), closed forms at chosen angles, reciprocity on random
 * direction pairs, spec parsing and the MERL ABC table of ../shared/data.
 *
 * The closed-form checks at 1e-14 / 1e-15 compare a handful of libm calls (pow, cos) with the
 * same formula written out: a few ulps of values below 1, far above the ulp by which glibc's
 * FMA and baseline variants can differ, so they hold on every x86-64 CPU. */
#include "tests/harness.h"

#include "triwave/scene.h"

#define PI 3.14159265358979323846

static const double N_UP[3] = {0, 0, 1};

/* Directional albedo ∫ f(ω_o, ω_i) cos θ_i dω_i by the midpoint rule on (cos θ, φ), which is
 * uniform in solid angle: M × P cells. */
static double albedo(const tw_brdf *b, double theta_o, int M, int P)
{
    double wo[3] = {sin(theta_o), 0, cos(theta_o)};
    double sum = 0.0;
    for (int i = 0; i < M; i++) {
        double mu = (i + 0.5) / M, s = sqrt(1 - mu * mu);
        double row = 0.0;
        for (int j = 0; j < P; j++) {
            double phi = 2 * PI * (j + 0.5) / P;
            double wi[3] = {s * cos(phi), s * sin(phi), mu};
            row += tw_brdf_eval(b, N_UP, wo, wi) * mu;
        }
        sum += row;
    }
    return sum * (1.0 / M) * (2 * PI / P);
}

/* Parses spec, failing the test on error. */
static tw_brdf must_parse(const char *spec)
{
    tw_brdf b;
    tw_error e;
    tw_result r = tw_brdf_parse(spec, NULL, &b, &e);
    CHECK(r == TW_OK, "parse %s: %s", spec, e.message);
    return b;
}

/* Lambert, Phong, Blinn and GGX energy integrals. */
static void test_energy(void)
{
    tw_brdf b = must_parse("lambert");
    CHECK_NEAR(albedo(&b, 0.3, 400, 64), 1.0, 1e-5, "lambert albedo 1 integrates to 1");
    b = must_parse("lambert:0.25");
    CHECK_NEAR(albedo(&b, 1.2, 400, 64), 0.25, 1e-5, "lambert albedo 0.25");

    /* Normalized Phong at normal view: ∫ (n+2)/(2π) cos^(n+1) θ dω = 1 exactly. */
    const double ns[] = {1, 10, 100};
    for (int k = 0; k < 3; k++) {
        char spec[64];
        snprintf(spec, sizeof spec, "phong:%g", ns[k]);
        b = must_parse(spec);
        CHECK_NEAR(albedo(&b, 0.0, 3000, 256), 1.0, 2e-4, "phong n=%g normal view", ns[k]);
        double a60 = albedo(&b, PI / 3, 3000, 1024);
        CHECK(a60 <= 1.0 + 1e-4 && a60 > 0.3, "phong n=%g at 60°: %g in (0.3, 1]", ns[k], a60);
        /* Blinn at normal view: with x = cos(θ/2), ∫ cos^n(θ/2) cos θ dω = 2π·I(n),
         * I(n) = 4[(2/(n+4) − 1/(n+2)) − (2 s^(n+4)/(n+4) − s^(n+2)/(n+2))], s = 1/√2; the
         * model's constant makes the albedo exactly 1 there, so check both the integral of
         * the lobe shape and the unit result. */
        double n = ns[k], s = 1 / sqrt(2.0);
        double I = 4 * ((2 / (n + 4) - 1 / (n + 2)) -
                        (2 * pow(s, n + 4) / (n + 4) - pow(s, n + 2) / (n + 2)));
        double want = 1.0;
        double up[3] = {0, 0, 1}, ref = 1.0 / (2 * PI * I);
        snprintf(spec, sizeof spec, "blinn:%g", ns[k]);
        b = must_parse(spec);
        CHECK_NEAR(tw_brdf_eval(&b, N_UP, up, up), ref, 1e-12, "blinn n=%g peak = 1/(2πI)", n);
        double got = albedo(&b, 0.0, 3000, 256);
        double g60 = albedo(&b, PI / 3, 3000, 1024);
        CHECK(g60 <= 1.0 + 1e-4, "blinn n=%g at 60°: %g <= 1", n, g60);
        CHECK_NEAR(got, want, 2e-4, "blinn n=%g normal view vs closed form", n);
        printf("blinn n=%g: albedo at normal view %.6f (closed form %.6f)\n", n, got, want);
        CHECK(got <= 1.0 + 1e-3, "blinn n=%g energy %g <= 1", n, got);
    }
    /* Large n: both normalizations tend to 1 at normal view. */
    b = must_parse("blinn:2000");
    CHECK_NEAR(albedo(&b, 0.0, 20000, 64), 1.0, 6e-3, "blinn n=2000 → 1");

    /* GGX with F = 1: energy ≤ 1 at every view and roughness; close to 1 when smooth. */
    const double alphas[] = {0.05, 0.3, 0.7, 1.0};
    const double views[] = {0.0, 0.7, 1.3};
    for (int a = 0; a < 4; a++)
        for (int v = 0; v < 3; v++) {
            char spec[64];
            snprintf(spec, sizeof spec, "ggx:%g", alphas[a]);
            b = must_parse(spec);
            double e = albedo(&b, views[v], 4000, 512);
            CHECK(e <= 1.0 + 1e-3, "ggx α=%g θo=%g energy %g <= 1", alphas[a], views[v], e);
            if (alphas[a] <= 0.05 && views[v] == 0.0)
                CHECK(e > 0.98, "smooth ggx at normal view keeps energy: %g", e);
            if (alphas[a] == 1.0 && views[v] == 1.3)
                CHECK(e < 0.9, "rough ggx at grazing view loses energy (single scattering): %g", e);
        }
}

/* Closed-form values at chosen angles. */
static void test_closed_forms(void)
{
    double c = cos(PI / 4), s = sin(PI / 4);
    double wo[3] = {s, 0, c}, mirror[3] = {-s, 0, c}, up[3] = {0, 0, 1};
    tw_brdf b = must_parse("phong:2:0.5");
    CHECK_NEAR(tw_brdf_eval(&b, N_UP, wo, mirror), 0.5 * 4 / (2 * PI), 1e-14, "phong at mirror");
    CHECK_NEAR(tw_brdf_eval(&b, N_UP, wo, up), 0.5 * 4 / (2 * PI) * 0.5, 1e-14, "phong at normal");
    b = must_parse("blinn:4");
    /* ω_i = n, ω_o at 45°: h at 22.5°; k_4 = 6·8/(8π(1/4 + 4)). */
    CHECK_NEAR(tw_brdf_eval(&b, N_UP, wo, up), 48 / (8 * PI * 4.25) * pow(cos(PI / 8), 4), 1e-14,
               "blinn");
    b = must_parse("ggx:0.3:0.04");
    CHECK_NEAR(tw_brdf_eval(&b, N_UP, up, up), 0.04 / (4 * PI * 0.09), 1e-13, "ggx at normal");
    /* ω_i = ω_o at 45°: h = ω_o, n·h = c, D = α²/(π(c²(α²−1)+1)²), G1 = 2c/(c+√(α²+(1−α²)c²)),
     * h·ω_i = 1 so F = f0. */
    double a2 = 0.09, g1 = 2 * c / (c + sqrt(a2 + (1 - a2) * c * c));
    double t = c * c * (a2 - 1) + 1, D = a2 / (PI * t * t);
    CHECK_NEAR(tw_brdf_eval(&b, N_UP, wo, wo), D * g1 * g1 * 0.04 / (4 * c * c), 1e-13,
               "ggx retro at 45°");
    /* ω_o at 45°, ω_i mirror: h = n, D = 1/(πα²), h·ω_i = c. */
    double F = 0.04 + 0.96 * pow(1 - c, 5);
    CHECK_NEAR(tw_brdf_eval(&b, N_UP, wo, mirror), g1 * g1 * F / (PI * a2 * 4 * c * c), 1e-13,
               "ggx mirror at 45°");
    /* Below the horizon: zero. */
    double below[3] = {0, s, -c};
    CHECK(tw_brdf_eval(&b, N_UP, wo, below) == 0.0 && tw_brdf_eval(&b, N_UP, below, wo) == 0.0,
          "zero below the horizon");
    b = must_parse("lambert:0.5");
    CHECK_NEAR(tw_brdf_eval(&b, N_UP, wo, up), 0.5 / PI, 1e-15, "lambert value");
}

/* Returns a random unit vector in the upper hemisphere of a random normal frame. */
static void rand_dir(uint64_t *st, double d[3])
{
    double z = th_rand_unit(st), phi = 2 * PI * th_rand_unit(st), r = sqrt(1 - z * z);
    d[0] = r * cos(phi), d[1] = r * sin(phi), d[2] = z;
}

/* f(ω_o, ω_i) = f(ω_i, ω_o) for every model. */
static void test_reciprocity(uint64_t seed)
{
    const char *specs[] = {"lambert:0.7", "phong:30", "blinn:30", "ggx:0.2:0.1", "ggx:0.8"};
    uint64_t st = seed;
    for (size_t k = 0; k < sizeof specs / sizeof specs[0]; k++) {
        tw_brdf b = must_parse(specs[k]);
        double worst = 0.0;
        for (int t = 0; t < 2000; t++) {
            double a[3], c[3];
            rand_dir(&st, a);
            rand_dir(&st, c);
            double f1 = tw_brdf_eval(&b, N_UP, a, c), f2 = tw_brdf_eval(&b, N_UP, c, a);
            double d = fabs(f1 - f2) / (fabs(f1) + 1e-300);
            if (f1 != 0.0 && d > worst) worst = d;
        }
        CHECK(worst < 1e-12, "%s reciprocity: worst relative gap %g", specs[k], worst);
    }
    /* A rotated normal gives the same value as the rotated configuration. */
    tw_brdf b = must_parse("ggx:0.25:0.5");
    double n2[3] = {0, 1, 0}, wo[3] = {0.6, 0.8, 0}, wi[3] = {-0.28, 0.96, 0};
    double wo_z[3] = {0.6, 0, 0.8}, wi_z[3] = {-0.28, 0, 0.96};
    CHECK_NEAR(tw_brdf_eval(&b, n2, wo, wi), tw_brdf_eval(&b, N_UP, wo_z, wi_z), 1e-14,
               "frame independence");
}

/* Spec parsing: canonical specs parse back, bad specs fail with a message. */
static void test_parse(void)
{
    const char *good[] = {"lambert", "lambert:0.5", "phong:10", "phong:10:0.5", "blinn:64",
                          "ggx:0.3", "ggx:0.3:0.04"};
    for (size_t k = 0; k < sizeof good / sizeof good[0]; k++) {
        tw_brdf a = must_parse(good[k]), b = must_parse(a.spec);
        CHECK(!memcmp(&a, &b, sizeof a), "%s → %s parses back identically", good[k], a.spec);
    }
    const char *bad[] = {"", "lambert:2", "lambert:x", "phong", "phong:0", "phong:-1",
                         "blinn:1e9", "ggx", "ggx:0", "ggx:2", "ggx:0.3:1.5", "ggx:0.3:0.1:9",
                         "ggx:nan", "cook:0.3", "merl", "merl:x:q", "lambert:0.5:0.5"};
    for (size_t k = 0; k < sizeof bad / sizeof bad[0]; k++) {
        tw_brdf b;
        tw_error e;
        memset(&e, 0, sizeof e);
        tw_result r = tw_brdf_parse(bad[k], NULL, &b, &e);
        CHECK(r == TW_ERR_INVALID_ARGUMENT && e.message[0], "bad spec '%s' → %d '%s'", bad[k], r,
              e.message);
    }
    tw_brdf b;
    memset(&b, 0, sizeof b);
    b.model = TW_BRDF_GGX;
    b.alpha = INFINITY;
    CHECK(tw_brdf_validate(&b, NULL) == TW_ERR_INVALID_ARGUMENT, "validate rejects inf alpha");
    b.model = (tw_brdf_model)99;
    CHECK(tw_brdf_validate(&b, NULL) == TW_ERR_INVALID_ARGUMENT, "validate rejects unknown model");
}

/* The MERL ABC fit table: a row selected by name, its digits, the value at normal incidence. */
static void test_merl(void)
{
    char *table = th_data("brdf/merl_fits_dj_brdf/merl_abc_fits.csv");
    if (!table) return;
    tw_brdf b;
    tw_error e;
    tw_result r = tw_brdf_parse("merl:gold-metallic-paint", table, &b, &e);
    CHECK(r == TW_OK, "merl parse: %s", e.message);
    /* Row: gold-metallic-paint,0.009164,0.005649,0.000424,1.685630,1.147257,0.418757,
     *      53.738525,1.511730,9.031934 */
    CHECK(b.abc_kd[0] == 0.009164 && b.abc_a[1] == 1.147257 && b.abc_b == 53.738525 &&
              b.abc_c == 1.511730 && b.abc_ior == 9.031934,
          "merl row digits");
    double up[3] = {0, 0, 1};
    double F0 = pow((9.031934 - 1) / (9.031934 + 1), 2);
    double w[3] = {0.2126, 0.7152, 0.0722}, kd[3] = {0.009164, 0.005649, 0.000424},
           A[3] = {1.685630, 1.147257, 0.418757}, want = 0;
    /* ω_i = ω_o = n: h = n, D = A, G = 1, F = F0: f = kD/π + F0·A/π per channel. */
    for (int c = 0; c < 3; c++) want += w[c] * (kd[c] / PI + A[c] * F0 / PI);
    CHECK_NEAR(tw_brdf_eval(&b, N_UP, up, up), want, 1e-12, "merl at normal incidence");
    double a = albedo(&b, 0.5, 2000, 512);
    printf("merl gold-metallic-paint (lum) directional albedo at 0.5 rad: %.4f\n", a);
    CHECK(a > 0.01 && a < 1.2, "merl albedo plausible: %g", a);
    /* ω_o at 30°, ω_i mirror: h = n, D = A, G = min(1, 2 cos30·1/cos30) = 1,
     * F = F_η(cos 30°) from the Cook–Torrance dielectric form computed here. */
    double c30 = cos(PI / 6), s30 = sin(PI / 6), wo[3] = {s30, 0, c30}, wi[3] = {-s30, 0, c30};
    double eta = 9.031934, gg = sqrt(eta * eta - 1 + c30 * c30);
    double fa = (gg - c30) / (gg + c30), fb = (c30 * (gg + c30) - 1) / (c30 * (gg - c30) + 1);
    double F30 = 0.5 * fa * fa * (1 + fb * fb), want30 = 0;
    for (int c = 0; c < 3; c++) want30 += w[c] * (kd[c] / PI + F30 * A[c] / (PI * c30 * c30));
    CHECK_NEAR(tw_brdf_eval(&b, N_UP, wo, wi), want30, 1e-12, "merl at the mirror direction");
    tw_brdf g;
    CHECK(tw_brdf_parse("merl:gold-metallic-paint:g", table, &g, &e) == TW_OK &&
              g.channel_weight[1] == 1 && g.channel_weight[0] == 0, "channel g");
    /* Reciprocity of the fitted model on random pairs. */
    uint64_t st = 99;
    double worst = 0;
    for (int t = 0; t < 2000; t++) {
        double a1[3], a2[3];
        rand_dir(&st, a1);
        rand_dir(&st, a2);
        double f1 = tw_brdf_eval(&b, N_UP, a1, a2), f2 = tw_brdf_eval(&b, N_UP, a2, a1);
        if (f1 != 0) worst = fmax(worst, fabs(f1 - f2) / f1);
    }
    CHECK(worst < 1e-12, "merl reciprocity: worst relative gap %g", worst);
    CHECK(tw_brdf_parse("merl:no-such-paint", table, &g, &e) == TW_ERR_NOT_FOUND &&
              strstr(e.message, "no-such-paint"), "unknown material: %s", e.message);
    CHECK(tw_brdf_parse("merl:gold-paint", "/nonexistent.csv", &g, &e) == TW_ERR_IO,
          "missing table");
    CHECK(tw_brdf_parse("merl:gold-paint", NULL, &g, &e) == TW_ERR_INVALID_ARGUMENT, "no table");
    free(table);
}

/* Returns 0 when all checks passed. */
int main(void)
{
    uint64_t seed = th_seed();
    test_energy();
    test_closed_forms();
    test_reciprocity(seed);
    test_parse();
    test_merl();
    CHECK(!strcmp(tw_brdf_model_name(TW_BRDF_GGX), "ggx"), "model name");
    return th_finish("test_brdf");
}
