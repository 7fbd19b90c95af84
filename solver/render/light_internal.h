/* light_internal.h — the environment light of the solver: an environment map read and
 * resampled to the scene's domain (light_io.c), projected per face into the light family and
 * cut to a coefficient budget (light.c).
 *
 * Layout invariants (every path that reads a tw_light relies on them):
 *   1. A domain-wide index is face·N² + b, b = row·N + col in the PyWavelets 2D layout.
 *   2. Light coefficients are RGB interleaved doubles: coef[3·index + channel]. */
#ifndef TW_SOLVER_LIGHT_INTERNAL_H
#define TW_SOLVER_LIGHT_INTERNAL_H

#include <stddef.h>

#include "triwave/common.h"
#include "triwave/family.h"
#include "triwave/sphere.h"

/* Light coefficients of one environment map on a domain. */
typedef struct tw_light {
    tw_domain dom;   /* domain kind and level L */
    unsigned faces;  /* 6 (cube) or 1 (octa) */
    unsigned side;   /* N = 2^L */
    size_t count;    /* faces·N² coefficients per channel */
    double *coef;    /* 3·count, RGB interleaved, domain-wide index order (owned) */
    size_t kept;     /* coefficients with a nonzero channel after the budget */
} tw_light;

/* Projects per-texel RGB radiance (texels[3·t + c], t domain-wide texel index, finite)
 * into family `fam` per face (tw_dwt2_project); fills *out (free with tw_light_free).
 * Returns TW_ERR_INVALID_ARGUMENT naming the texel for a non-finite value. */
tw_result tw_light_project(tw_light *out, const tw_domain *dom, const tw_family *fam,
                           const float *texels, tw_error *err);

/* Keeps the n coefficients of largest RGB norm — over the whole domain, or per face when
 * per_face != 0 — and zeroes the rest; n = 0 keeps everything.  Ties break by lower index,
 * so the result is deterministic.  Returns TW_ERR_OUT_OF_MEMORY on allocation failure. */
tw_result tw_light_budget(tw_light *l, size_t n, int per_face, tw_error *err);

/* Frees the coefficients; NULL or a zeroed light is fine. */
void tw_light_free(tw_light *l);

/* Reads an environment map (EXR, HDR, PFM; lat-long or cube) and resamples it area-weighted
 * to domain `dom`, returning per-texel RGB in *texels (3·texels floats, malloc'd; caller
 * frees).  NaN/Inf pixels fail naming the pixel; negatives fail unless clamp_negative. */
tw_result tw_light_load_texels(const char *path, const tw_domain *dom, int clamp_negative,
                               float **texels, tw_error *err);

/* tw_light_load_texels of a lat-long map in convention `latlong` (tw_latlong_convention,
 * io/latlong.h; 0 = openexr, which tw_light_load_texels uses). */
tw_result tw_light_load_texels_conv(const char *path, const tw_domain *dom, int clamp_negative,
                                    int latlong, float **texels, tw_error *err);

/* Resamples an environment map already read and validated (tw_envmap_read, layout LATLONG
 * or CUBE) area-weighted to domain `dom` as tw_light_load_texels does, into *texels
 * (3·texels floats, malloc'd; caller frees); `what` names the map in messages (its path).
 * A resampled texel beyond the float range fails naming it; *texels is NULL on error. */
struct tw_image;
tw_result tw_light_texels_from_image(const struct tw_image *img, const char *what,
                                     const tw_domain *dom, float **texels, tw_error *err);

#endif
