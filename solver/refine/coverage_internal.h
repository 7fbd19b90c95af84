/* coverage_internal.h — which directions of the light the observations saw at all
 * (coverage.c; derivation in docs/SOLVER.md, "Directions no view sees").
 *
 * The measure.  For a texel t of a coarse level Lc ≤ L of the light's domain, the unit
 * light of t is the light whose level-Lc texel averages are 1 on t and 0 elsewhere
 * (tw_dwt2_project per face at Lc, in the light family).  Its response over the observation
 * rows is the column a_t = M·P e_t of the system the solve has (M the columns of the coarse
 * coefficients, which is all a level-Lc light has).  A change δ of the light in t moves the
 * observations by δ·a_t; with noise σ per row and channel, the data tell δ = L̄ (the mean
 * radiance of the light) from δ = 0 when
 *     snr_t = L̄ ‖a_t‖ / σ ≥ 1,
 * i.e. when the standard error σ/‖a_t‖ of that direction's light, the others held fixed,
 * is below the light's mean.  A texel with snr_t < 1 is unobserved: no view (through its
 * visibility and BRDF lobe, cosine included) is sensitive to it.  The others held fixed,
 * this is a lower bound on what the data leave undetermined: it finds directions nothing
 * sees, not detail a rough material blurs.
 *
 * L̄ is the data's own scale: the constant light whose predictions have the data's total,
 * L̄ = Σ_x,c b_x,c / (3 Σ_x Σ_t a_x,t).  σ is the solve's (given or estimated), else the
 * residual's RMS.
 *
 * Invariants:
 *   1. cov->texels = tw_domain_texels(&cov->dom); every per-texel array has that length,
 *      texel t = face·Nc² + row·Nc + col.
 *   2. rel[t] = ‖a_t‖ / max_s ‖a_s‖ ∈ [0, 1]; unobserved ⇔ rel[t] < cov->threshold, with
 *      threshold = σ / (L̄ · max_s ‖a_s‖) (the snr_t < 1 rule written relative to the best
 *      texel). */
#ifndef TW_SOLVER_REFINE_COVERAGE_INTERNAL_H
#define TW_SOLVER_REFINE_COVERAGE_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/refine/refine_internal.h"
#include "triwave/sphere.h"

/* How well each coarse direction of the light was observed (tw_coverage_free releases). */
typedef struct tw_coverage {
    tw_domain dom;            /* the coarse domain (level Lc), the light's kind */
    size_t texels;            /* tw_domain_texels(&dom) */
    double *rel;              /* texels: ‖a_t‖ / max ‖a_s‖ (owned) */
    double threshold;         /* rel below this is unobserved (snr < 1), may exceed 1 */
    double sigma;             /* the noise σ used */
    double scale;             /* L̄, the data's mean radiance (the light's scale) */
    double max_norm;          /* max_t ‖a_t‖ */
    size_t unobserved_texels; /* texels with rel < threshold */
    double unobserved;        /* their solid-angle fraction of the sphere */
} tw_coverage;

/* Computes the coverage of the light's directions at level min(level, L) from the columns
 * of cs (M's rows are cs's observations: vertex samples or pixel rows, background rows of
 * the light included) for the noise of result r: r->sigma when ≥ 0, else the RMS of r's
 * residual over the rows and channels.  Requests the Nc² coarse columns of each face from cs
 * (served from its cache when the solve built them).  Fills *cov (tw_coverage_free).
 * Errors: TW_ERR_INVALID_ARGUMENT for no observations or a result on another domain,
 * TW_ERR_OUT_OF_MEMORY, the column builder's errors. */
tw_result tw_coverage_compute(tw_colsrc *cs, const tw_refine_result *r, unsigned level,
                              tw_coverage *cov, tw_error *err);

/* Returns the coverage level of a run on dom whose nodes go down to max_level:
 * min(L − 1, max_level + 1) (0 when L = 0), the finest level whose texels the offered
 * coefficients can tell apart, so the coverage asks for no column the run could not use
 * (nor reads a tensor block it would not). */
unsigned tw_coverage_level(const tw_domain *dom, unsigned max_level);

/* Returns 1 when direction texel t of cov->dom is unobserved, 0 otherwise (t < texels). */
int tw_coverage_unobserved(const tw_coverage *cov, size_t t);

/* Returns the coarse texel of cov->dom that contains texel (face, row, col) of dom (same
 * kind, level ≥ cov->dom.level). */
size_t tw_coverage_texel_of(const tw_coverage *cov, const tw_domain *dom, unsigned face,
                            unsigned row, unsigned col);

/* Sets to 0 every RGB texel (texels[3·t + c] on dom, same kind, level ≥ cov->dom.level)
 * whose coarse texel is unobserved: two lights masked alike differ only where the views
 * saw (refine's transfer_observed). */
void tw_coverage_mask(const tw_coverage *cov, const tw_domain *dom, float *texels);

/* ---- a prior on the unobserved directions (docs/SOLVER.md) ---------------------------- */

enum {
    TW_PRIOR_NONE = 0,   /* no prior: the solve's own guess stays */
    TW_PRIOR_ZERO = 1,   /* unobserved texels ~ N(0, s²), s² = E[ℓ²] over the observed ones */
    TW_PRIOR_MEAN = 2    /* unobserved texels ~ N(μ, s²), μ, s² the observed texels' mean and
                            variance */
};

/* What tw_coverage_prior did. */
typedef struct tw_coverage_prior_info {
    int applied;              /* 1: H and g were changed */
    double unobserved;        /* the coverage's unobserved fraction */
    double lambda;            /* λ = σ²/s² */
    double prior_var;         /* s² */
    double prior_mean[3];     /* μ per channel (0 for TW_PRIOR_ZERO) */
} tw_coverage_prior_info;

/* Adds to the non-negative solve's ½cᵀHc − gᵀc (H n × n, column-major, g[3·a + c], over
 * the n domain-wide coefficient indices idx) the Gaussian prior of `mode` on the level-L
 * texel values ℓ_s of the light in the directions the coverage (at `level`, noise sigma
 * ≥ 0 or, < 0, none: nothing added) leaves unobserved: ½ λ Σ_s w_s (ℓ_s − μ)², w_s the
 * texel's solid angle over the mean, λ = σ²/s² (the posterior's weight relative to the
 * data's ½‖Mc − b‖²).  μ and s² come from the light x (3·n, the unconstrained solution) over
 * the observed texels.  Nothing is added when every direction is observed or mode is
 * TW_PRIOR_NONE.  Fills *info.  Errors: the coverage's, TW_ERR_OUT_OF_MEMORY. */
tw_result tw_coverage_prior(tw_colsrc *cs, double sigma, int mode, unsigned level,
                            const uint32_t *idx, size_t n, const double *x, double *H,
                            double *g, tw_coverage_prior_info *info, tw_error *err);

/* Frees what tw_coverage_compute put in *cov and zeroes it; NULL or zeroed is fine. */
void tw_coverage_free(tw_coverage *cov);

#endif
