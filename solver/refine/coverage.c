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

tw_result tw_coverage_compute(tw_colsrc *cs, const tw_refine_result *r, unsigned level,
                              tw_coverage *cov, tw_error *err)
{
    memset(cov, 0, sizeof *cov);
    const tw_system_desc *d = tw_colsrc_desc(cs);
    const tw_domain *dom = &d->dom;
    size_t count = d->obs->count;
    if (count == 0) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "coverage: no observations");
    if (r->dom.kind != dom->kind || r->dom.level != dom->level)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "coverage: the result's domain (level "
                            "%u) is not the columns' (level %u)", r->dom.level, dom->level);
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
    cov->sigma = r->sigma >= 0 ? r->sigma : r->residual * sqrt(bb / (3.0 * (double)count));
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
