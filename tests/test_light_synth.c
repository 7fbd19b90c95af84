/* test_light_synth.c — solver/render/light_synth.c, the reading of a level-L face function at a
 * finer level: Haar against its closed form (the texel values repeated, exactly); db2,
 * coif2, sym4 and db4 against the texel averages of the function built from the tests' own
 * cascade samples of φ (tests/ref_cascade.h) at each family's centroid placement, by 1D
 * trapezoid quadrature per (fine texel, translate) — an independent computation of Φ, the
 * placement and the wraps; the face mean (coefficient 0) kept exactly; and L' = L + 3 with a
 * face that wraps (L = 1). */
#include "tests/harness.h"

#include <string.h>

#include "tests/ref_cascade.h"
#include "solver/render/light_synth_internal.h"
#include "triwave/dwt.h"
#include "triwave/family.h"

/* Average of u ↦ φ(s) over [a, b] (in φ's own variable) from cascade samples phi at step
 * 2^-J on [0, n − 1], by the trapezoid rule on the samples plus linear end pieces. */
static double avg_interval(const double *phi, size_t n, unsigned J, double a, double b)
{
    double H = ldexp(1.0, -(int)J), lo = fmax(a, 0.0), hi = fmin(b, (double)(n - 1));
    if (!(hi > lo)) return 0.0;
    size_t len = (n - 1) * ((size_t)1 << J) + 1;
    /* value at real s by linear interpolation */
#define PHI_AT(s) ({ double g_ = (s) / H; size_t i_ = (size_t)g_; if (i_ >= len - 1) i_ = len - 2; \
                     double f_ = g_ - (double)i_; phi[i_] + f_ * (phi[i_ + 1] - phi[i_]); })
    size_t i0 = (size_t)ceil(lo / H), i1 = (size_t)floor(hi / H);
    double sum = 0.0;
    if (i1 < i0) return 0.5 * (PHI_AT(lo) + PHI_AT(hi)) * (hi - lo) / (b - a);
    sum += 0.5 * (PHI_AT(lo) + phi[i0]) * ((double)i0 * H - lo);
    for (size_t i = i0; i < i1; i++) sum += 0.5 * (phi[i] + phi[i + 1]) * H;
    sum += 0.5 * (phi[i1] + PHI_AT(hi)) * (hi - (double)i1 * H);
#undef PHI_AT
    return sum / (b - a);
}

/* One family: random coefficients at L, read at Lf; against the cascade reference. */
static void check_family(const char *name, unsigned L, unsigned Lf, double tol, uint64_t *st)
{
    tw_family *fam = NULL;
    CHECK(tw_family_create(name, &fam, NULL) == TW_OK, "family %s", name);
    if (!fam) return;
    tw_synth *s = NULL;
    tw_error err;
    CHECK(tw_synth_create(fam, L, Lf, &s, &err) == TW_OK, "%s: create: %s", name, err.message);
    size_t N = (size_t)1 << L, Nf = (size_t)1 << Lf, r = Nf / N, n = tw_family_length(fam);
    double *coef = malloc(N * N * sizeof *coef), *keep = malloc(N * N * sizeof *keep);
    double *out = malloc(Nf * Nf * sizeof *out);
    double *work = s ? malloc(tw_synth_work_size(s) * sizeof *work) : NULL;
    for (size_t b = 0; b < N * N; b++) keep[b] = coef[b] = 2 * th_rand_unit(st) - 1;
    if (s) tw_synth_face(s, coef, out, work);
    /* reference: a = inverse transform, β(t, x) by quadrature, out = Σ a β β */
    const double *h = tw_family_rec_lo(fam);
    double c = -0.5;
    for (size_t k = 0; k < n; k++) c += (double)k * h[k] / sqrt(2.0);
    const unsigned J = 15;
    double *phi = ref_cascade(h, n, J), *a = malloc(N * N * sizeof *a);
    double *beta = calloc(Nf * N, sizeof *beta), *dw = malloc(tw_dwt_work_size(L) * sizeof *dw);
    memcpy(a, keep, N * N * sizeof *a);
    tw_dwt2_inverse(fam, a, L, dw);
    double amp = sqrt(ldexp(1.0, (int)L));
    for (size_t t = 0; t < Nf; t++)
        for (size_t x = 0; x < N; x++)
            for (long p = -3 - (long)(n / N); p <= 3 + (long)(n / N); p++) {
                /* φ_{L,x}(u) = 2^{L/2} φ(2^L u − x − pN + c) over u ∈ texel t */
                double s0 = (double)t / (double)r - (double)x - (double)p * (double)N + c;
                beta[t * N + x] += amp * avg_interval(phi, n, J, s0, s0 + 1.0 / (double)r);
            }
    double worst = 0.0, big = 0.0, mean = 0.0;
    for (size_t tv = 0; tv < Nf; tv++)
        for (size_t tu = 0; tu < Nf; tu++) {
            double want = 0.0;
            for (size_t xv = 0; xv < N; xv++)
                for (size_t xu = 0; xu < N; xu++)
                    want += a[xv * N + xu] * beta[tv * N + xv] * beta[tu * N + xu];
            worst = fmax(worst, fabs(want - out[tv * Nf + tu]));
            big = fmax(big, fabs(want));
            mean += out[tv * Nf + tu];
        }
    mean /= (double)(Nf * Nf);
    CHECK(s && worst <= tol * big, "%s L %u -> %u: against cascade quadrature: %.3g of %.3g",
          name, L, Lf, worst, big);
    /* the weights telescope to exactly 1 per translate; what is left is the rounding of
     * the interval ends at non-dyadic placements, read on a 2^14 grid (~1e-12 measured) */
    CHECK_NEAR(mean, keep[0], 1e-11, "%s L %u -> %u: the face mean is coefficient 0", name, L, Lf);
    printf("%-6s L %u -> %u: max |diff| vs cascade quadrature %.2e (relative %.2e), mean %+.15f "
           "vs c0 %+.15f\n", name, L, Lf, worst, worst / big, mean, keep[0]);
    free(coef), free(keep), free(out), free(work), free(phi), free(a), free(beta), free(dw);
    tw_synth_destroy(s);
    tw_family_destroy(fam);
}

/* Haar: the texel values (tw_dwt2_reconstruct at L) repeated over the finer texels. */
static void check_haar(uint64_t *st)
{
    const unsigned L = 3, Lf = 5;
    tw_family *fam = NULL;
    tw_family_create("haar", &fam, NULL);
    tw_synth *s = NULL;
    tw_error err;
    CHECK(tw_synth_create(fam, L, Lf, &s, &err) == TW_OK, "haar: create");
    size_t N = 8, Nf = 32;
    double coef[64], tex[64], out[1024], *work = malloc(tw_synth_work_size(s) * sizeof *work);
    double dw[4096];
    for (size_t b = 0; b < 64; b++) tex[b] = coef[b] = 2 * th_rand_unit(st) - 1;
    tw_dwt2_reconstruct(fam, tex, L, dw);
    tw_synth_face(s, coef, out, work);
    double worst = 0;
    for (size_t t = 0; t < Nf * Nf; t++)
        worst = fmax(worst, fabs(out[t] - tex[(t / Nf / 4) * N + (t % Nf) / 4]));
    CHECK(worst <= 1e-14, "haar: values repeated (max |diff| %.3g)", worst);
    printf("haar   L 3 -> 5: max |diff| vs repeated texel values %.2e\n", worst);
    free(work);
    tw_synth_destroy(s);
    tw_family_destroy(fam);
}

/* The adjoint and the per-axis Gram (the non-negative solve's operators, nonneg_fine.c),
 * against the forward reading checked above: ⟨S c, y⟩ = ⟨c, Sᵀ y⟩ and ⟨S c1, S c2⟩ =
 * ⟨D c1, (BᵀB) (D c2) (BᵀB)⟩ (BᵀB symmetric) for random c, y — both sides are sums of
 * O(4^Lf) products of O(1) terms, so they agree to a few hundred ulps of the sums. */
static void check_adjoint(const char *name, unsigned L, unsigned Lf, uint64_t *st)
{
    tw_family *fam = NULL;
    tw_synth *s = NULL;
    tw_error err;
    CHECK(tw_family_create(name, &fam, NULL) == TW_OK &&
          tw_synth_create(fam, L, Lf, &s, &err) == TW_OK, "%s: create %u -> %u", name, L, Lf);
    if (!s) {
        tw_family_destroy(fam);
        return;
    }
    size_t N = (size_t)1 << L, Nf = (size_t)1 << Lf, n2 = N * N, nf2 = Nf * Nf;
    double *c1 = malloc(n2 * sizeof *c1), *c2 = malloc(n2 * sizeof *c2), *tmp = malloc(n2 * sizeof *tmp),
           *y = malloc(nf2 * sizeof *y), *o1 = malloc(nf2 * sizeof *o1), *o2 = malloc(nf2 * sizeof *o2),
           *g = malloc(n2 * sizeof *g), *h = malloc(n2 * sizeof *h),
           *work = malloc(tw_synth_work_size(s) * sizeof *work), dw[8192];
    for (size_t b = 0; b < n2; b++) c1[b] = 2 * th_rand_unit(st) - 1, c2[b] = 2 * th_rand_unit(st) - 1;
    for (size_t t = 0; t < nf2; t++) y[t] = 2 * th_rand_unit(st) - 1;
    memcpy(tmp, c1, n2 * sizeof *tmp);
    tw_synth_face(s, tmp, o1, work);
    memcpy(tmp, c2, n2 * sizeof *tmp);
    tw_synth_face(s, tmp, o2, work);
    double lhs = 0, l12 = 0, scale = 0;
    for (size_t t = 0; t < nf2; t++) lhs += o1[t] * y[t], l12 += o1[t] * o2[t], scale += fabs(o1[t] * y[t]);
    tw_synth_face_adjoint(s, y, tmp, work);
    double rhs = 0;
    for (size_t b = 0; b < n2; b++) rhs += c1[b] * tmp[b];
    CHECK(fabs(lhs - rhs) <= 1e-13 * scale, "%s %u -> %u: <Sc, y> %.15g vs <c, S'y> %.15g", name, L,
          Lf, lhs, rhs);
    tw_synth_gram(s, g);
    for (size_t i = 0; i < N; i++)
        for (size_t j = 0; j < N; j++) CHECK(g[i * N + j] == g[j * N + i] || fabs(g[i * N + j] - g[j * N + i]) <= 1e-14 * fabs(g[i * N + i]), "%s gram symmetric", name);
    /* r = ⟨a1, g a2 g⟩ with a = D c */
    double *a1 = c1, *a2 = c2;
    tw_dwt2_inverse(fam, a1, L, dw);
    tw_dwt2_inverse(fam, a2, L, dw);
    for (size_t i = 0; i < N; i++)
        for (size_t j = 0; j < N; j++) {
            double v = 0;
            for (size_t k = 0; k < N; k++) v += g[i * N + k] * a2[k * N + j];
            h[i * N + j] = v;
        }
    double r12 = 0, sc12 = 0;
    for (size_t i = 0; i < N; i++)
        for (size_t j = 0; j < N; j++) {
            double v = 0;
            for (size_t k = 0; k < N; k++) v += h[i * N + k] * g[k * N + j];
            r12 += a1[i * N + j] * v, sc12 += fabs(a1[i * N + j] * v);
        }
    CHECK(fabs(l12 - r12) <= 1e-12 * sc12, "%s %u -> %u: <Sc1, Sc2> %.15g vs gram %.15g", name, L,
          Lf, l12, r12);
    printf("%-6s L %u -> %u: adjoint |diff| %.2e, gram |diff| %.2e\n", name, L, Lf, fabs(lhs - rhs),
           fabs(l12 - r12));
    free(c1), free(c2), free(tmp), free(y), free(o1), free(o2), free(g), free(h), free(work);
    tw_synth_destroy(s);
    tw_family_destroy(fam);
}

int main(void)
{
    uint64_t st = th_seed();
    check_haar(&st);
    /* tolerance: the reference's trapezoid on cascade samples at 2^-15 (its error ~h^2
     * for smooth φ, ~h^{1.5} for db2) and the synthesis' linear reading of Φ between
     * 2^-14 grid points where the placement is not dyadic */
    check_family("db2", 2, 4, 1e-6, &st);
    check_family("coif2", 2, 5, 1e-8, &st);
    check_family("coif2", 1, 4, 1e-8, &st);
    check_family("sym4", 2, 4, 1e-8, &st);
    check_family("db4", 3, 4, 1e-8, &st);
    check_family("coif1", 3, 3, 1e-8, &st);
    check_adjoint("coif2", 2, 5, &st);
    check_adjoint("sym4", 1, 4, &st);
    check_adjoint("db4", 3, 6, &st);
    check_adjoint("haar", 3, 5, &st);
    /* bad levels */
    tw_family *f = NULL;
    tw_family_create("db2", &f, NULL);
    tw_synth *s = NULL;
    tw_error err;
    CHECK(tw_synth_create(f, 4, 3, &s, &err) == TW_ERR_INVALID_ARGUMENT && !s,
          "L' < L refused");
    tw_family_destroy(f);
    return th_finish("test_light_synth");
}
