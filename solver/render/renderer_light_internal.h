/* renderer_light_internal.h — the light a renderer holds (renderer_light.c): an environment
 * map (read from a file or given as a lat-long array, validated as the image reader does) or
 * a list of wavelet coefficients, and its per-texel RGB at each level a path asks for,
 * computed once per level and kept. */
#ifndef TW_SOLVER_RENDERER_LIGHT_INTERNAL_H
#define TW_SOLVER_RENDERER_LIGHT_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "io/envmap.h"
#include "triwave/common.h"
#include "triwave/family.h"
#include "triwave/sphere.h"

enum { TW_RLIGHT_NONE = 0, TW_RLIGHT_MAP = 1, TW_RLIGHT_COEFFS = 2 };

/* A renderer's light.  Zeroed = no light.  Owns everything it points to. */
typedef struct tw_rlight {
    int kind;             /* TW_RLIGHT_* */
    char *name;           /* what messages call it: the file's path or "the lat-long array" */
    tw_image map;         /* TW_RLIGHT_MAP: the map, openexr axes, validated */
    tw_family *family;    /* TW_RLIGHT_COEFFS: the coefficients' family */
    tw_domain dom;        /*   their domain (kind and level) */
    size_t n;             /*   coefficients */
    uint32_t *index;      /*   n domain-wide indices, ascending */
    double *rgb;          /*   3·n values */
    unsigned level[2];    /* levels whose texels are kept (valid where texels[s] != NULL) */
    float *texels[2];     /* per-texel RGB at level[s] on the light's domain kind */
} tw_rlight;

/* Reads the map at path (tw_envmap_read with clamp_negative, latlong) into *out (a zeroed
 * light; free with tw_rlight_free).  The reader's errors. */
tw_result tw_rlight_from_file(const char *path, int clamp_negative, int latlong,
                              tw_rlight *out, tw_error *err);

/* Copies a width × height lat-long array (3 floats per pixel, row 0 at the top, in
 * convention latlong) into *out, validated as a file's pixels are (NaN/Inf refused, negative
 * refused or clamped), rearranged into openexr axes.  TW_ERR_INVALID_ARGUMENT for a NULL
 * array, a shape that is not 2:1, a bad value naming the pixel. */
tw_result tw_rlight_from_latlong(const float *rgb, unsigned width, unsigned height,
                                 int clamp_negative, int latlong, tw_rlight *out,
                                 tw_error *err);

/* Copies n coefficients of family `family` at `level` on domain kind `kind` into *out,
 * checked: a known family, level <= max_level, indices strictly ascending and inside the
 * domain, finite values (each refusal names the argument and the value). */
tw_result tw_rlight_from_coeffs(tw_domain_kind kind, unsigned level, unsigned max_level,
                                const char *family, size_t n, const uint32_t *index,
                                const double *rgb, tw_rlight *out, tw_error *err);

/* Returns in *texels (borrowed from l, valid until tw_rlight_free) the light's per-texel RGB
 * on domain dom (the scene's kind, level dom->level), computing it the first time: a map is
 * resampled area-weighted (tw_light_texels_from_image), coefficients read as texel averages
 * (tw_synth_light; TW_ERR_INVALID_ARGUMENT when dom's level is below theirs). */
tw_result tw_rlight_texels(tw_rlight *l, const tw_domain *dom, const float **texels,
                           tw_error *err);

/* Frees what l holds and zeroes it; a zeroed light is fine. */
void tw_rlight_free(tw_rlight *l);

#endif
