/* coverage.c — which directions of the light the observations saw (coverage_internal.h has
 * the measure and its invariants; docs/SOLVER.md "Directions no view sees" the derivation).
 *
 * Per face: the Nc² columns of the level-Lc coefficients (domain indices face·N² + row·N +
 * col, row, col < Nc: the coarse block of the PyWavelets layout), times P_face, the Nc² × Nc²
 * matrix whose column t is tw_dwt2_project of the unit image e_t at level Lc, gives the
 * responses a_t of that face's texels (count × Nc², one dgemm); ‖a_t‖² and the row sums
 * Σ_t a_x,t (for L̄) are accumulated from it.  Faces are independent: a coefficient of face
 * f has no support on another face. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cblas.h>

#include "format/common/error_internal.h"
#include "solver/refine/coverage_internal.h"
#include "triwave/dwt.h"

/* Fills P (nc2 × nc2, column-major: column t = coefficients of the unit texel image e_t at
 * level lc in family fam) using face-sized scratch img and work. */
static tw_result coverage_projector(const tw_family *fam, unsigned lc, size_t nc2, double *P,
                                    double *img, double *work, tw_error *err)
{
    for (size_t t = 0; t < nc2; t++) {
        memset(img, 0, nc2 * sizeof *img);
        img[t] = 1;
        tw_result r = tw_dwt2_project(fam, img, lc, work);
        if (r != TW_OK) return tw_error_set(err, r, "coverage: projecting texel %zu at level %u "
                                            "failed", t, lc);
        memcpy(P + t * nc2, img, nc2 * sizeof *img);
    }
    return TW_OK;
}

/* tw_coverage_compute with the noise given: sigma ≥ 0, or < 0 for the residual RMS
 * `residual`·RMS(b). */
static tw_result coverage_compute(tw_colsrc *cs, double sigma, double residual, unsigned level,
                                  tw_coverage *cov, tw_error *err)
{
    memset(cov, 0, sizeof *cov);
    const tw_system_desc *d = tw_colsrc_desc(cs);
    const tw_domain *dom = &d->dom;
    size_t count = d->obs->count;
    if (count == 0) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "coverage: no observations");
    unsigned lc = level < dom->level ? level : dom->level;
    tw_domain_init(&cov->dom, dom->kind, lc);
    unsigned faces = tw_domain_faces(dom);
    size_t N = tw_domain_side(dom), nc = tw_domain_side(&cov->dom), nc2 = nc * nc;
    cov->texels = tw_domain_texels(&cov->dom);
    cov->rel = calloc(cov->texels, sizeof *cov->rel);
    double *cols = malloc(count * nc2 * sizeof *cols), *A = malloc(count * nc2 * sizeof *A);
    double *P = malloc(nc2 * nc2 * sizeof *P), *img = malloc(nc2 * sizeof *img);
    double *work = malloc(tw_dwt_work_size(lc) * sizeof *work);
    double *rowsum = calloc(count, sizeof *rowsum);
    uint32_t *j = malloc(nc2 * sizeof *j);
    tw_result res = TW_OK;
    if (!cov->rel || !cols || !A || !P || !img || !work || !rowsum || !j) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "coverage: out of memory for %zu "
                           "observations x %zu texels a face", count, nc2);
        goto done;
    }
    res = coverage_projector(tw_colsrc_light_family(cs), lc, nc2, P, img, work, err);
    for (unsigned f = 0; f < faces && res == TW_OK; f++) {
        for (size_t row = 0; row < nc; row++)
            for (size_t col = 0; col < nc; col++)
                j[row * nc + col] = (uint32_t)((size_t)f * N * N + row * N + col);
        res = tw_colsrc_columns(cs, j, nc2, cols, err);
        if (res != TW_OK) break;
        /* A = cols · P: count × nc2, column-major */
        cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, (int)count, (int)nc2, (int)nc2,
                    1.0, cols, (int)count, P, (int)nc2, 0.0, A, (int)count);
        for (size_t t = 0; t < nc2; t++) {
            const double *a = A + t * count;
            double s = 0;
            for (size_t x = 0; x < count; x++) s += a[x] * a[x], rowsum[x] += a[x];
            cov->rel[(size_t)f * nc2 + t] = sqrt(s);
        }
    }
    if (res != TW_OK) goto done;
    /* L̄ = Σ b / (3 Σ row sums); σ = r->sigma, else the residual's RMS */
    double bsum = 0, bb = 0, asum = 0;
    for (size_t x = 0; x < count; x++) {
        asum += rowsum[x];
        for (int c = 0; c < 3; c++) {
            double b = d->obs->rgb[3 * x + c];
            bsum += b, bb += b * b;
        }
    }
    cov->scale = asum > 0 ? bsum / (3 * asum) : 0;
    cov->sigma = sigma >= 0 ? sigma : residual * sqrt(bb / (3.0 * (double)count));
    double mx = 0;
    for (size_t t = 0; t < cov->texels; t++) mx = cov->rel[t] > mx ? cov->rel[t] : mx;
    cov->max_norm = mx;
    for (size_t t = 0; t < cov->texels; t++) cov->rel[t] = mx > 0 ? cov->rel[t] / mx : 0;
    /* snr_t = L̄ ‖a_t‖ / σ < 1  ⇔  rel_t < σ / (L̄ max‖a‖); no signal at all: all unobserved */
    double den = cov->scale * mx;
    cov->threshold = den > 0 ? cov->sigma / den : INFINITY;
    double om_all = 0, om_un = 0;
    size_t t = 0;
    for (unsigned f = 0; f < faces; f++)
        for (unsigned row = 0; row < nc; row++)
            for (unsigned col = 0; col < nc; col++, t++) {
                double om = tw_domain_texel_solid_angle(&cov->dom, f, row, col);
                om_all += om;
                if (cov->rel[t] < cov->threshold) om_un += om, cov->unobserved_texels++;
            }
    cov->unobserved = om_all > 0 ? om_un / om_all : 0;
done:
    free(cols), free(A), free(P), free(img), free(work), free(rowsum), free(j);
    if (res != TW_OK) tw_coverage_free(cov);
    return res;
}

tw_result tw_coverage_compute(tw_colsrc *cs, const tw_refine_result *r, unsigned level,
                              tw_coverage *cov, tw_error *err)
{
    const tw_domain *dom = &tw_colsrc_desc(cs)->dom;
    if (r->dom.kind != dom->kind || r->dom.level != dom->level) {
        memset(cov, 0, sizeof *cov);
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "coverage: the result's domain (level "
                            "%u) is not the columns' (level %u)", r->dom.level, dom->level);
    }
    return coverage_compute(cs, r->sigma, r->residual, level, cov, err);
}

unsigned tw_coverage_level(const tw_domain *dom, unsigned max_level)
{
    unsigned L = dom->level, top = L ? L - 1 : 0;
    return max_level + 1 < top ? max_level + 1 : top;
}

int tw_coverage_unobserved(const tw_coverage *cov, size_t t)
{
    return t < cov->texels && cov->rel[t] < cov->threshold;
}

size_t tw_coverage_texel_of(const tw_coverage *cov, const tw_domain *dom, unsigned face,
                            unsigned row, unsigned col)
{
    unsigned sh = dom->level - cov->dom.level;
    size_t nc = tw_domain_side(&cov->dom);
    return ((size_t)face * nc + (row >> sh)) * nc + (col >> sh);
}

void tw_coverage_mask(const tw_coverage *cov, const tw_domain *dom, float *texels)
{
    unsigned faces = tw_domain_faces(dom), n = tw_domain_side(dom);
    size_t t = 0;
    for (unsigned f = 0; f < faces; f++)
        for (unsigned row = 0; row < n; row++)
            for (unsigned col = 0; col < n; col++, t++)
                if (tw_coverage_unobserved(cov, tw_coverage_texel_of(cov, dom, f, row, col)))
                    texels[3 * t] = texels[3 * t + 1] = texels[3 * t + 2] = 0;
}

void tw_coverage_free(tw_coverage *cov)
{
    if (!cov) return;
    free(cov->rel);
    memset(cov, 0, sizeof *cov);
}

/* ---- the prior on the unobserved directions ------------------------------------------ */

tw_result tw_coverage_prior(tw_colsrc *cs, double sigma, int mode, unsigned level,
                            const uint32_t *idx, size_t n, const double *x, double *H,
                            double *g, tw_coverage_prior_info *info, tw_error *err)
{
    memset(info, 0, sizeof *info);
    const tw_system_desc *d = tw_colsrc_desc(cs);
    const tw_domain *dom = &d->dom;
    unsigned L = dom->level, faces = tw_domain_faces(dom);
    size_t N = tw_domain_side(dom), n2 = N * N, T = (size_t)faces * n2;
    tw_coverage cov;
    tw_result r = coverage_compute(cs, sigma, 0, level, &cov, err);
    if (r != TW_OK) return r;
    info->unobserved = cov.unobserved;
    if (cov.unobserved_texels == 0 || mode == TW_PRIOR_NONE || n == 0) {
        tw_coverage_free(&cov);
        return TW_OK;
    }
    const tw_family *fam = tw_colsrc_light_family(cs);
    double *psi = malloc(n * n2 * sizeof *psi), *w = malloc(T * sizeof *w);
    double *work = malloc(tw_dwt_work_size(L) * sizeof *work);
    if (!psi || !w || !work) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "coverage prior: out of memory for %zu "
                         "coefficients", n);
        goto done;
    }
    /* w_s: Ω_s / mean Ω on the unobserved texels, 0 elsewhere */
    double om_mean = 0;
    for (unsigned f = 0; f < faces; f++)
        for (unsigned row = 0; row < N; row++)
            for (unsigned col = 0; col < N; col++)
                om_mean += tw_domain_texel_solid_angle(dom, f, row, col) / (double)T;
    size_t t = 0;
    for (unsigned f = 0; f < faces; f++)
        for (unsigned row = 0; row < N; row++)
            for (unsigned col = 0; col < N; col++, t++)
                w[t] = tw_coverage_unobserved(&cov, tw_coverage_texel_of(&cov, dom, f, row, col))
                           ? tw_domain_texel_solid_angle(dom, f, row, col) / om_mean : 0;
    /* ψ_a: the level-L texel values of coefficient idx[a] (on its own face) */
    for (size_t a = 0; a < n && r == TW_OK; a++) {
        double *p = psi + a * n2;
        memset(p, 0, n2 * sizeof *p);
        p[idx[a] % n2] = 1;
        r = tw_dwt2_reconstruct(fam, p, L, work);
        if (r != TW_OK) r = tw_error_set(err, r, "coverage prior: synthesis failed");
    }
    if (r != TW_OK) goto done;
    /* the current light's texels over the observed directions: the prior's mean and scale */
    double sw = 0, mu[3] = {0, 0, 0}, m2[3] = {0, 0, 0};
    for (unsigned f = 0; f < faces; f++)
        for (size_t s = 0; s < n2; s++) {
            size_t ts = f * n2 + s;
            if (w[ts] > 0) continue;
            double om = tw_domain_texel_solid_angle(dom, f, (unsigned)(s / N), (unsigned)(s % N));
            double l[3] = {0, 0, 0};
            for (size_t a = 0; a < n; a++)
                if (idx[a] / n2 == f)
                    for (int c = 0; c < 3; c++) l[c] += psi[a * n2 + s] * x[3 * a + c];
            sw += om;
            for (int c = 0; c < 3; c++) mu[c] += om * l[c], m2[c] += om * l[c] * l[c];
        }
    double s2 = 0;
    for (int c = 0; c < 3; c++) {
        mu[c] = sw > 0 ? mu[c] / sw : 0;
        m2[c] = sw > 0 ? m2[c] / sw : 0;
        /* zero mean: s² = E[ℓ²]; observed mean: s² = Var ℓ (pooled over channels: H is
           shared by the three right-hand sides) */
        s2 += (mode == TW_PRIOR_MEAN ? m2[c] - mu[c] * mu[c] : m2[c]) / 3;
        if (mode != TW_PRIOR_MEAN) mu[c] = 0;
    }
    double sig = cov.sigma;
    if (!(s2 > 0) || !(sig > 0)) goto done; /* nothing to scale by: leave the guess */
    double lam = sig * sig / s2;
    info->lambda = lam, info->prior_var = s2, info->applied = 1;
    for (int c = 0; c < 3; c++) info->prior_mean[c] = mu[c];
    /* H += λ ΨᵀWΨ, g_c += λ μ_c ΨᵀW1 (pairs on one face only) */
    for (size_t a = 0; a < n; a++) {
        size_t fa = idx[a] / n2;
        const double *pa = psi + a * n2, *wa = w + fa * n2;
        double s1 = 0;
        for (size_t s = 0; s < n2; s++) s1 += wa[s] * pa[s];
        for (int c = 0; c < 3; c++) g[3 * a + c] += lam * mu[c] * s1;
        for (size_t b = a; b < n; b++) {
            if (idx[b] / n2 != fa) continue;
            const double *pb = psi + b * n2;
            double v = 0;
            for (size_t s = 0; s < n2; s++) v += wa[s] * pa[s] * pb[s];
            if (v == 0) continue;
            H[a * n + b] += lam * v;
            if (b != a) H[b * n + a] += lam * v;
        }
    }
done:
    free(psi), free(w), free(work);
    tw_coverage_free(&cov);
    return r;
}
