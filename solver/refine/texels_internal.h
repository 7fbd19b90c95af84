/* texels_internal.h — a recovered light read back as texels and lat-long images
 * (texels.c): what refine's -o, --domain-image, held-out renders and light errors use, and
 * what the refiner API returns. */
#ifndef TW_SOLVER_REFINE_TEXELS_INTERNAL_H
#define TW_SOLVER_REFINE_TEXELS_INTERNAL_H

#include "solver/refine/refine_internal.h"
#include "triwave/common.h"
#include "triwave/family.h"
#include "triwave/sphere.h"

/* Writes the light of r at `level` (same domain kind) as per-texel RGB into texels
 * (3·tw_domain_texels floats): its texel values at min(level, L) synthesised per face with
 * tw_dwt2_reconstruct in family fam (details finer than `level` dropped); when level > L,
 * the averages over the finer texels of the function the list holds (tw_synth_light;
 * texels.c says why).  TW_ERR_OUT_OF_MEMORY, or the synthesis' error. */
tw_result tw_refine_light_texels(const tw_refine_result *r, const tw_family *fam,
                                 unsigned level, float *texels, tw_error *err);

/* Fills a width × width/2 lat-long image (OpenEXR ENVMAP_LATLONG axes, row 0 at the top)
 * from per-texel RGB on domain dom: each pixel is the solid-angle-weighted mean of 4 × 4
 * sub-pixel samples, each the texel containing its direction. */
void tw_refine_latlong(const tw_domain *dom, const float *texels, int width, float *rgb);

/* Returns sqrt(Σ Ω_t |a_t − b_t|² / Σ Ω_t |b_t|²) over the texels of dom (RGB). */
double tw_refine_light_error(const tw_domain *dom, const float *a, const float *b);

#endif
