/* metrics_internal.h — what a recovered light is worth beyond the views it was fitted to
 * (metrics.c): the light error of both maps low-passed to a coarse level, and the transfer
 * error on probe spheres the solve never saw (also restricted to the observed directions).
 * twsolve refine --truth reports them; docs/SOLVER.md "Measuring refinement". */
#ifndef TW_REFINE_METRICS_INTERNAL_H
#define TW_REFINE_METRICS_INTERNAL_H

#include "solver/refine/coverage_internal.h"
#include "triwave/common.h"
#include "triwave/scene.h"
#include "triwave/sphere.h"

enum { TW_REFINE_PROBES = 3 };   /* Lambertian, GGX 0.3, GGX 0.1 */
#define TW_REFINE_COARSE_LEVEL 2 /* the low-passed light error's level (4 × 4 a face) */
#define TW_REFINE_NEAR_BLACK 0.9 /* light error at which a light is flagged: a black map
                                    scores 1.0 */

/* Returns the probe's name ("lambert", "ggx0.3", "ggx0.1") for p < TW_REFINE_PROBES. */
const char *tw_refine_probe_name(unsigned p);

/* Returns sqrt(Σ Ω|A − B|² / Σ Ω|B|²) of both per-texel lights on dom (a, b at dom's level)
 * after each is averaged (solid-angle weighted) down to `level` ≤ dom's level: the light
 * error of the low-passed maps. */
double tw_refine_light_error_coarse(const tw_domain *dom, const float *a, const float *b,
                                    unsigned level);

/* Writes into d the unit mean of normalize(eye − target) over the n views of scene (views
 * it cannot read are skipped; +Z when there are none). */
void tw_refine_view_direction(tw_scene *scene, const unsigned *views, size_t n, double d[3]);

/* Renders the probe spheres — unoccluded unit spheres the solve never saw, Lambertian, GGX
 * 0.3 and GGX 0.1, seen orthographically along the unit direction dir (the mean training
 * direction, tw_refine_view_direction) — under the true and the recovered light (per-texel RGB
 * on domain `fine`, both averaged down to `level` ≤ fine's level) through the reference
 * integrator (tw_reference_eval), and writes each probe's relative RMS of recovered against
 * true to out[p]. */
tw_result tw_refine_transfer(const double dir[3], const tw_domain *fine, const float *truth_fine,
                             const float *rec_fine, unsigned level, unsigned threads,
                             double out[TW_REFINE_PROBES], tw_error *err);

/* tw_refine_transfer with every texel whose coarse texel cov leaves unobserved set to 0 in
 * both lights (tw_coverage_mask): what the probes differ by where the views saw. */
tw_result tw_refine_transfer_observed(const tw_coverage *cov, const double dir[3],
                                      const tw_domain *fine, const float *truth_fine,
                                      const float *rec_fine, unsigned level, unsigned threads,
                                      double out[TW_REFINE_PROBES], tw_error *err);

#endif
