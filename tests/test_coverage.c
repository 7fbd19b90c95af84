/* test_coverage.c — which directions of the light the observations saw
 * (solver/refine/coverage.c), against an independent reference: vertices under a tilted
 * half-space occluder (a ground plane through the vertex, normal h), Lambertian ρ̃ with
 * random normals, through the Haar closed form.
 *
 * References.  (1) Brute force: a unit light in coarse texel t moves observation x by
 * a_x,t ∝ Σ_{s ∈ t} V_s(x) cos⁺(n_x, d_s)/π Ω_s over the level-L texels s (the Haar product of
 * piecewise-constant functions is exact); rel_t and the threshold σ/(L̄ max‖a‖) are
 * scale-free, so the unknown constant of the closed form's normalisation drops out.  (2)
 * Closed form: the occluder hides exactly half the sphere; a great circle is a straight
 * line on each cube face (gnomonic), so only the coarse texels it crosses can go either
 * way, and |unobserved − 1/2| is at most their solid-angle share. */
#include "tests/harness.h"

#include <math.h>

#include <lapacke.h>

#include "solver/refine/coverage_internal.h"
#include "solver/refine/refine_internal.h"
#include "triwave/dwt.h"
#include "triwave/family.h"

enum { L = 3, N = 8, N2 = 64, T = 384, VERTS = 300 };

/* The synthetic system: V and ρ̃ rows and observations (all malloc'd). */
typedef struct cov_sys {
    tw_domain dom;
    tw_csr v, rho;
    const tw_csr *rp[1];
    tw_obs obs;
    double *vt, *rt;          /* VERTS × T texel values of V and of ρ̃ (before projection) */
} cov_sys;

/* Appends the Haar projection of texel values tex (T) as CSR row `row` of c. */
static void put_row(tw_csr *c, size_t row, const double *tex, size_t *nnz)
{
    double img[T], work[4096];
    memcpy(img, tex, sizeof img);
    tw_family *haar = NULL;
    tw_family_create("haar", &haar, NULL);
    for (int f = 0; f < 6; f++) tw_dwt2_project(haar, img + f * N2, L, work);
    tw_family_destroy(haar);
    c->off[row] = *nnz;
    for (size_t t = 0; t < T; t++)
        if (img[t] != 0) c->idx[*nnz] = (uint32_t)t, c->val[(*nnz)++] = (float)img[t];
    c->off[row + 1] = *nnz;
}

/* Builds the system: vertex v has normal n_v (uniform on the sphere), V_s = 1 where the
 * texel centre d_s has d_s·h > 0, ρ̃_s = cos⁺(n_v, d_s)/π·Ω_s·N² (Ω per parameter area, as
 * the bake stores it), one view, b_x from a light of 1 + 0.5·d_z (any positive light). */
static void cov_make(cov_sys *s, const double h[3], int random_rho, uint64_t *st)
{
    memset(s, 0, sizeof *s);
    tw_domain_init(&s->dom, TW_DOMAIN_CUBE, L);
    s->v.rows = s->rho.rows = VERTS;
    s->v.off = malloc((VERTS + 1) * sizeof *s->v.off);
    s->rho.off = malloc((VERTS + 1) * sizeof *s->rho.off);
    s->v.idx = malloc((size_t)VERTS * T * sizeof *s->v.idx);
    s->v.val = malloc((size_t)VERTS * T * sizeof *s->v.val);
    s->rho.idx = malloc((size_t)VERTS * T * sizeof *s->rho.idx);
    s->rho.val = malloc((size_t)VERTS * T * sizeof *s->rho.val);
    s->vt = malloc((size_t)VERTS * T * sizeof *s->vt);
    s->rt = malloc((size_t)VERTS * T * sizeof *s->rt);
    s->obs.count = s->obs.cap = VERTS;
    s->obs.vertex = malloc(VERTS * sizeof *s->obs.vertex);
    s->obs.view = calloc(VERTS, sizeof *s->obs.view);
    s->obs.rgb = malloc(3 * VERTS * sizeof *s->obs.rgb);
    size_t nv = 0, nr = 0;
    for (size_t v = 0; v < VERTS; v++) {
        double z = 2 * th_rand_unit(st) - 1, ph = 2 * M_PI * th_rand_unit(st), rr = sqrt(1 - z * z);
        double n[3] = {rr * cos(ph), rr * sin(ph), z}, b = 0;
        double *vt = s->vt + v * T, *rt = s->rt + v * T;
        for (size_t t = 0; t < T; t++) {
            double d[3];
            tw_domain_texel_center(&s->dom, t, d);
            double c = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
            double om = tw_domain_texel_solid_angle(&s->dom, (unsigned)(t / N2),
                                                    (unsigned)(t % N2 / N), (unsigned)(t % N));
            vt[t] = d[0] * h[0] + d[1] * h[1] + d[2] * h[2] > 0 ? 1 : 0;
            rt[t] = random_rho ? th_rand_unit(st) : c > 0 ? c / M_PI * om * N2 : 0;
            b += vt[t] * rt[t] / N2 * (1 + 0.5 * d[2]);
        }
        put_row(&s->v, v, vt, &nv);
        put_row(&s->rho, v, rt, &nr);
        s->obs.vertex[v] = (uint32_t)v;
        for (int c = 0; c < 3; c++) s->obs.rgb[3 * v + c] = b * (1 + 0.1 * c);
    }
    s->rp[0] = &s->rho;
}

static void cov_free(cov_sys *s)
{
    tw_csr_free(&s->v), tw_csr_free(&s->rho);
    free(s->obs.vertex), free(s->obs.view), free(s->obs.rgb), free(s->vt), free(s->rt);
}

/* Checks tw_coverage_compute at coarse level lc for noise sigma against the brute force
 * and the closed form; returns the unobserved fraction. */
static double check_level(cov_sys *s, tw_colsrc *cs, const double h[3], unsigned lc,
                          double sigma)
{
    tw_refine_result r = {.dom = s->dom, .sigma = sigma};
    tw_coverage cov;
    tw_error err = {0};
    tw_result rc = tw_coverage_compute(cs, &r, lc, &cov, &err);
    CHECK(rc == TW_OK, "coverage level %u: %s", lc, err.message);
    if (rc != TW_OK) return -1;
    unsigned nc = 1u << lc, sh = L - lc;
    size_t tc = 6u * nc * nc;
    CHECK(cov.texels == tc && cov.dom.level == lc, "coverage level %u: %zu texels", lc, cov.texels);
    /* brute force ‖a_t‖ and the totals for L̄ */
    double *nrm = calloc(tc, sizeof *nrm), *a = malloc(tc * sizeof *a), asum = 0, bsum = 0;
    for (size_t x = 0; x < VERTS; x++) {
        memset(a, 0, tc * sizeof *a);
        for (size_t t = 0; t < T; t++) {
            unsigned f = (unsigned)(t / N2), row = (unsigned)(t % N2 / N), col = (unsigned)(t % N);
            size_t c = ((size_t)f * nc + (row >> sh)) * nc + (col >> sh);
            a[c] += s->vt[x * T + t] * s->rt[x * T + t] / N2;
            CHECK(tw_coverage_texel_of(&cov, &s->dom, f, row, col) == c, "texel_of");
        }
        for (size_t c = 0; c < tc; c++) nrm[c] += a[c] * a[c], asum += a[c];
        for (int ch = 0; ch < 3; ch++) bsum += s->obs.rgb[3 * x + ch];
    }
    double mx = 0;
    for (size_t c = 0; c < tc; c++) nrm[c] = sqrt(nrm[c]), mx = nrm[c] > mx ? nrm[c] : mx;
    double thr = sigma / (bsum / (3 * asum) * mx), worst = 0;
    for (size_t c = 0; c < tc; c++) {
        double e = fabs(cov.rel[c] - nrm[c] / mx);
        worst = e > worst ? e : worst;
    }
    /* float rows (2^-24 relative) summed over a few hundred terms */
    CHECK(worst < 1e-5, "coverage level %u: rel off the brute force by %.3g", lc, worst);
    CHECK_NEAR(cov.threshold, thr, 1e-5 * thr, "coverage level %u: threshold", lc);
    /* closed form: half the sphere hidden, give or take the coarse texels the circle crosses */
    double band = 0, all = 0, hidden_ref = 0;
    tw_domain fine;
    tw_domain_init(&fine, TW_DOMAIN_CUBE, lc + 4);
    size_t per = (size_t)1 << 8; /* fine texels per coarse texel */
    for (size_t c = 0; c < tc; c++) {
        unsigned f = (unsigned)(c / (nc * nc)), row = (unsigned)(c % (nc * nc) / nc),
                 col = (unsigned)(c % nc);
        double om = tw_domain_texel_solid_angle(&cov.dom, f, row, col), lo = 1, hi = -1;
        for (size_t k = 0; k < per; k++) {
            size_t fr = ((size_t)row << 4) + k / 16, fc = ((size_t)col << 4) + k % 16;
            double d[3];
            tw_domain_texel_center(&fine, ((size_t)f << (2 * (lc + 4))) + (fr << (lc + 4)) + fc, d);
            double p = d[0] * h[0] + d[1] * h[1] + d[2] * h[2];
            lo = p < lo ? p : lo, hi = p > hi ? p : hi;
        }
        all += om;
        if (lo < 0.05 && hi > -0.05) band += om;        /* crossed (or within a sample of it) */
        else if (hi < 0) hidden_ref += om;               /* wholly hidden: must be unobserved */
        if (hi < -0.05) CHECK(tw_coverage_unobserved(&cov, c), "level %u texel %zu hidden but "
                              "counted observed", lc, c);
    }
    printf("coverage level %u, sigma %.3g: unobserved %.4f of the sphere (closed form 0.5, "
           "crossed band %.4f), threshold %.3g\n", lc, sigma, cov.unobserved, band / all,
           cov.threshold);
    CHECK(fabs(cov.unobserved - 0.5) <= band / all + 1e-12, "coverage level %u: unobserved "
          "%.4f, not 0.5 within the band %.4f", lc, cov.unobserved, band / all);
    CHECK(cov.unobserved >= hidden_ref / all - 1e-12, "coverage level %u: below the wholly "
          "hidden share", lc);
    if (lc == L) { /* at the scene's level: unobserved ⇔ V = 0 at the texel (every visible
                      texel is seen by some normal's cos⁺ lobe, far above this σ) */
        double hid = 0;
        for (size_t t = 0; t < T; t++)
            if (s->vt[t] == 0)
                hid += tw_domain_texel_solid_angle(&s->dom, (unsigned)(t / N2),
                                                   (unsigned)(t % N2 / N), (unsigned)(t % N));
        CHECK_NEAR(cov.unobserved, hid / all, 1e-12, "level L: unobserved = the texels V hides");
    }
    /* the mask zeroes exactly the fine texels of unobserved coarse texels */
    float *tx = malloc(3 * T * sizeof *tx);
    for (size_t i = 0; i < 3 * T; i++) tx[i] = 1;
    tw_coverage_mask(&cov, &s->dom, tx);
    size_t zero = 0;
    for (size_t t = 0; t < T; t++) zero += tx[3 * t] == 0 && tx[3 * t + 1] == 0 && tx[3 * t + 2] == 0;
    CHECK(zero == cov.unobserved_texels << (2 * sh), "mask: %zu texels zeroed, want %zu", zero,
          cov.unobserved_texels << (2 * sh));
    double u = cov.unobserved;
    free(tx), free(nrm), free(a);
    tw_coverage_free(&cov);
    return u;
}

/* The prior (tw_coverage_prior) on a case with a known answer: the occluder z < 0 (its
 * boundary on coarse texel edges), random ρ̃ (the observed texels' least squares is well
 * posed), every Haar coefficient.  In the texel basis the data involve only the observed
 * texels and the prior only the unobserved ones, so the minimiser of ½‖Mc − b‖² + prior
 * has ℓ_s = μ on every unobserved texel exactly, the same observed texels for every μ, and
 * λ = σ²/s² with μ, s² the solid-angle moments of the start light over the observed
 * texels (brute force here). */
static void test_prior(uint64_t *st)
{
    const double h[3] = {0, 0, 1};
    cov_sys s;
    cov_make(&s, h, 1, st);
    tw_system_desc d = {.dom = s.dom, .v = &s.v, .rho = s.rp, .views = 1, .obs = &s.obs,
                        .cap_bytes = (size_t)16 << 20, .threads = 1};
    tw_colsrc *cs = NULL;
    tw_error err = {0};
    CHECK(tw_colsrc_create(&d, &cs, &err) == TW_OK, "prior colsrc: %s", err.message);
    if (!cs) return;
    uint32_t idx[T];
    double *M = malloc((size_t)VERTS * T * sizeof *M);
    for (size_t j = 0; j < T; j++) idx[j] = (uint32_t)j;
    CHECK(tw_colsrc_columns(cs, idx, T, M, &err) == TW_OK, "columns: %s", err.message);
    double *H = malloc((size_t)T * T * sizeof *H), *g = malloc(3 * T * sizeof *g);
    double *x = malloc(3 * T * sizeof *x), *X = malloc(3 * T * sizeof *X);
    double *H2 = malloc((size_t)T * T * sizeof *H2), *g2 = malloc(3 * T * sizeof *g2);
    /* start light: random positive texels, projected (the prior reads its moments) */
    double tex[3][T], work[4096];
    tw_family *haar = NULL;
    tw_family_create("haar", &haar, NULL);
    for (int c = 0; c < 3; c++) {
        for (size_t t = 0; t < T; t++) tex[c][t] = 0.5 + th_rand_unit(st);
        double img[T];
        memcpy(img, tex[c], sizeof img);
        for (int f = 0; f < 6; f++) tw_dwt2_project(haar, img + f * N2, L, work);
        for (size_t t = 0; t < T; t++) x[3 * t + c] = img[t];
    }
    double mu[3] = {0, 0, 0}, m2[3] = {0, 0, 0}, sw = 0;
    for (size_t t = 0; t < T; t++) {
        if (s.vt[t] == 0) continue; /* the unobserved half: V = 0 (same for every vertex) */
        double om = tw_domain_texel_solid_angle(&s.dom, (unsigned)(t / N2), (unsigned)(t % N2 / N),
                                                (unsigned)(t % N));
        sw += om;
        for (int c = 0; c < 3; c++) mu[c] += om * tex[c][t], m2[c] += om * tex[c][t] * tex[c][t];
    }
    for (int mode = TW_PRIOR_ZERO; mode <= TW_PRIOR_MEAN; mode++) {
        for (size_t a = 0; a < T; a++) {
            for (size_t b = 0; b < T; b++) {
                double v = 0;
                for (size_t r = 0; r < VERTS; r++) v += M[a * VERTS + r] * M[b * VERTS + r];
                H[a * T + b] = v;
            }
            for (int c = 0; c < 3; c++) {
                double v = 0;
                for (size_t r = 0; r < VERTS; r++) v += M[a * VERTS + r] * s.obs.rgb[3 * r + c];
                g[3 * a + c] = v;
            }
        }
        memcpy(H2, H, (size_t)T * T * sizeof *H);
        memcpy(g2, g, 3 * T * sizeof *g);
        const double sigma = 0.01;
        tw_coverage_prior_info pi;
        CHECK(tw_coverage_prior(cs, sigma, mode, L - 1, idx, T, x, H2, g2, &pi, &err) == TW_OK,
              "prior mode %d: %s", mode, err.message);
        double s2 = 0, want_mu[3];
        for (int c = 0; c < 3; c++) {
            double mm = mu[c] / sw, vv = m2[c] / sw;
            s2 += (mode == TW_PRIOR_MEAN ? vv - mm * mm : vv) / 3;
            want_mu[c] = mode == TW_PRIOR_MEAN ? mm : 0;
        }
        CHECK(pi.applied && fabs(pi.unobserved - 0.5) < 1e-12, "prior mode %d: applied %d, "
              "unobserved %.6f (closed form 0.5)", mode, pi.applied, pi.unobserved);
        CHECK_NEAR(pi.lambda, sigma * sigma / s2, 1e-9 * pi.lambda, "prior mode %d: lambda", mode);
        for (int c = 0; c < 3; c++)
            CHECK_NEAR(pi.prior_mean[c], want_mu[c], 1e-9, "prior mode %d: mean %d", mode, c);
        /* solve (H + ΔH) X = g + Δg, three right-hand sides */
        for (size_t a = 0; a < T; a++)
            for (int c = 0; c < 3; c++) X[c * T + a] = g2[3 * a + c];
        lapack_int info = LAPACKE_dposv(LAPACK_COL_MAJOR, 'U', T, 3, H2, T, X, T);
        CHECK(info == 0, "prior mode %d: H + prior not positive definite (%d)", mode, (int)info);
        double worst_u = 0, scale = 0;
        for (int c = 0; c < 3; c++) {
            double img[T];
            memcpy(img, X + c * T, sizeof img);
            for (int f = 0; f < 6; f++) tw_dwt2_reconstruct(haar, img + f * N2, L, work);
            for (size_t t = 0; t < T; t++) {
                if (s.vt[t] == 0) worst_u = fmax(worst_u, fabs(img[t] - want_mu[c]));
                else scale = fmax(scale, fabs(img[t]));
                if (mode == TW_PRIOR_ZERO) tex[c][t] = s.vt[t] ? img[t] : tex[c][t];
                else if (s.vt[t])
                    CHECK_NEAR(img[t], tex[c][t], 1e-6, "prior: observed texel %zu "
                               "depends on the prior's mean", t);
            }
        }
        printf("prior mode %d: lambda %.4g, unobserved texels off the prior's mean by %.3g "
               "(observed texels up to %.3g)\n", mode, pi.lambda, worst_u, scale);
        CHECK(worst_u < 1e-6 * scale, "prior mode %d: unobserved texels off mu by %.3g", mode,
              worst_u);
    }
    tw_family_destroy(haar);
    free(M), free(H), free(g), free(x), free(X), free(H2), free(g2);
    tw_colsrc_destroy(cs);
    cov_free(&s);
}

int main(void)
{
    uint64_t st = th_seed();
    double h[3] = {0.3, -0.2, 1}, hl = sqrt(0.09 + 0.04 + 1);
    for (int c = 0; c < 3; c++) h[c] /= hl;
    cov_sys s;
    cov_make(&s, h, 0, &st);
    tw_system_desc d = {.dom = s.dom, .v = &s.v, .rho = s.rp, .views = 1, .obs = &s.obs,
                        .tensor = NULL, .cap_bytes = (size_t)16 << 20, .threads = 1};
    tw_colsrc *cs = NULL;
    tw_error err = {0};
    CHECK(tw_colsrc_create(&d, &cs, &err) == TW_OK, "colsrc: %s", err.message);
    double mean = 0;
    for (size_t i = 0; i < 3 * VERTS; i++) mean += s.obs.rgb[i] / (3.0 * VERTS);
    if (cs) {
        check_level(&s, cs, h, 2, 1e-3 * mean);
        check_level(&s, cs, h, 3, 1e-3 * mean);
        double u1 = check_level(&s, cs, h, 1, 1e-3 * mean);
        /* noise far above any response: nothing is observed */
        tw_refine_result r = {.dom = s.dom, .sigma = 1e6 * mean};
        tw_coverage cov;
        CHECK(tw_coverage_compute(cs, &r, 2, &cov, &err) == TW_OK, "coverage: %s", err.message);
        CHECK_NEAR(cov.unobserved, 1.0, 1e-12, "sigma 1e6: everything unobserved");
        tw_coverage_free(&cov);
        /* no sigma: the residual's RMS (here 0.02 of the data's RMS) */
        double bb = 0;
        for (size_t i = 0; i < 3 * VERTS; i++) bb += s.obs.rgb[i] * s.obs.rgb[i];
        r = (tw_refine_result){.dom = s.dom, .sigma = -1, .residual = 0.02};
        CHECK(tw_coverage_compute(cs, &r, 2, &cov, &err) == TW_OK, "coverage: %s", err.message);
        CHECK_NEAR(cov.sigma, 0.02 * sqrt(bb / (3.0 * VERTS)), 1e-12 * mean, "sigma from residual");
        tw_coverage_free(&cov);
        /* a result on another domain is refused */
        r.dom.level = L + 1;
        CHECK(tw_coverage_compute(cs, &r, 2, &cov, &err) == TW_ERR_INVALID_ARGUMENT,
              "another domain refused");
        (void)u1;
    }
    tw_colsrc_destroy(cs);
    cov_free(&s);
    test_prior(&st);
    /* the coverage level: L − 1, or one below the deepest offered node */
    tw_domain d3, d0;
    tw_domain_init(&d3, TW_DOMAIN_CUBE, 3), tw_domain_init(&d0, TW_DOMAIN_CUBE, 0);
    CHECK(tw_coverage_level(&d3, 0) == 1 && tw_coverage_level(&d3, 1) == 2 &&
          tw_coverage_level(&d3, 2) == 2 && tw_coverage_level(&d3, 9) == 2 &&
          tw_coverage_level(&d0, 0) == 0, "tw_coverage_level");
    return th_finish("test_coverage");
}
