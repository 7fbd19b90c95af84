/* reference_internal.h — the ground-truth path: Σ_texels V·L·ρ·cos⁺·Ω at the scene's
 * reference level from its stored reference visibility, the BRDF evaluated directly; no
 * wavelets, no tensor (reference.c). */
#ifndef TW_SOLVER_REFERENCE_INTERNAL_H
#define TW_SOLVER_REFERENCE_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"
#include "triwave/scene.h"
#include "triwave/sphere.h"

/* Geometry of the reference domain, computed once: per texel the centre direction and the
 * exact solid angle (sub × sub sub-texels per texel, midpoint rule inside each). */
typedef struct tw_ref_grid {
    tw_domain dom;   /* reference domain (level L_ref) */
    size_t texels;   /* faces·N_ref² */
    unsigned sub;    /* sub-texels per texel side (1 = texel centres) */
    float *dir;      /* texels·sub²·3 unit directions (owned) */
    float *omega;    /* texels·sub² exact solid angles (owned) */
} tw_ref_grid;

/* Builds the grid of `dom` with sub × sub sub-texels per texel (1 ≤ sub ≤ 8). */
tw_result tw_ref_grid_create(const tw_domain *dom, unsigned sub, tw_ref_grid *out,
                             tw_error *err);

/* Frees the grid's arrays; NULL or zeroed is fine. */
void tw_ref_grid_free(tw_ref_grid *g);

/* Computes out[c] = Σ_t V_t · L_t,c · Σ_s ρ(ω_o, ω_s) max(n·ω_s, 0) Ω_s over the grid's
 * texels t and sub-texels s, in double: V_t = escaped[t]/255 (escaped NULL: V = 1), light
 * = per-texel RGB averages at the grid's level (3·texels floats), n and wo unit vectors. */
void tw_reference_eval(const tw_ref_grid *g, const float *light, const uint8_t *escaped,
                       const tw_brdf *brdf, const double n[3], const double wo[3],
                       double out[3]);

/* One reference render: what to evaluate and how. */
typedef struct tw_ref_job {
    const tw_ref_grid *grid;        /* the scene's reference domain (tw_ref_grid_create) */
    const float *light;             /* per-texel RGB at the grid's level (3·texels floats) */
    const double *eye;              /* view position (ω_o = normalize(eye − p)); NULL: the
                                       scene's view 0 */
    size_t stride;                  /* evaluate every stride-th vertex (0 or 1: all) */
    unsigned threads;               /* OpenMP threads (0 = 1) */
    tw_progress_fn progress;        /* called after each chunk with the vertices done and the
                                       vertex count (may be NULL); nonzero stops the render
                                       with TW_STOPPED */
    void *progress_user;            /* passed to progress */
} tw_ref_job;

/* Evaluates the reference path for scene s: per vertex (step job->stride)
 * Σ_texels V·L·ρ·cos⁺·Ω at the scene's reference level from its reference visibility
 * (streamed chunk by chunk) and job->light, into rgb[3·vertex] (other rows untouched).
 * *seconds (may be NULL) gets the wall time.  TW_ERR_NOT_FOUND when the scene has no
 * reference visibility; TW_ERR_INVALID_ARGUMENT when the grid is not the scene's reference
 * domain; TW_ERR_CORRUPT for a bad chunk; TW_STOPPED when job->progress returned nonzero. */
tw_result tw_render_reference(tw_scene *s, const tw_ref_job *job, double *rgb, double *seconds,
                              tw_error *err);

#endif
