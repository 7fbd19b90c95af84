/* triwave/sphere.h — sphere domains: the cube map and the equal-area octahedral square.
 *
 * A domain of level L has faces of N = 2^L × 2^L texels: 6 faces for the cube map (face order
 * and per-face orientation of OpenEXR's ENVMAP_CUBE: +X, -X, +Y, -Y, +Z, -Z), 1 face for the
 * octahedral map (Clarberg 2008 equal-area mapping, as in pbrt-v4).  On a face, (u, v) ∈
 * [0,1)² with u along columns and v along rows; texel (row, col) covers
 * [col/N, (col+1)/N) × [row/N, (row+1)/N) and its centre is ((col+½)/N, (row+½)/N).
 * A domain-wide texel or basis index is face·N² + row·N + col.  Directions are unit vectors
 * in the OpenEXR world frame (+Y up).  Exact conventions: docs/CONVENTIONS.md. */
#ifndef TRIWAVE_SPHERE_H
#define TRIWAVE_SPHERE_H

#include "triwave/common.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum tw_domain_kind {
    TW_DOMAIN_CUBE = 1, /* 6 faces, ENVMAP_CUBE orientation */
    TW_DOMAIN_OCTA = 2  /* 1 face, equal-area octahedral (constant texel solid angle 4π/N²) */
} tw_domain_kind;

/* A domain value: kind and level (N = 2^level texels per face side). Plain data. */
typedef struct tw_domain {
    tw_domain_kind kind;
    unsigned level;
} tw_domain;

/* Fills *d for kind and level; TW_ERR_INVALID_ARGUMENT for an unknown kind or level > 12. */
TW_API tw_result tw_domain_init(tw_domain *d, tw_domain_kind kind, unsigned level);

/* Parses "cube" or "octa" into *kind; TW_ERR_INVALID_ARGUMENT (message names the word). */
TW_API tw_result tw_domain_kind_parse(const char *word, tw_domain_kind *kind, tw_error *err);

/* Returns "cube" or "octa" (or "unknown"). */
TW_API const char *tw_domain_kind_name(tw_domain_kind kind);

/* Returns the number of faces: 6 or 1. */
TW_API unsigned tw_domain_faces(const tw_domain *d);

/* Returns N = 2^level, the texels per face side. */
TW_API unsigned tw_domain_side(const tw_domain *d);

/* Returns the total number of texels, faces·N². */
TW_API size_t tw_domain_texels(const tw_domain *d);

/* Maps a direction (need not be unit length, must be non-zero and finite) to a face and
 * face coordinates u, v ∈ [0,1).  Directions exactly on an edge go to one documented face. */
TW_API void tw_domain_from_dir(const tw_domain *d, const double dir[3], unsigned *face,
                               double *u, double *v);

/* Maps face coordinates (u, v) ∈ [0,1]² on a face to the unit direction dir. */
TW_API void tw_domain_to_dir(const tw_domain *d, unsigned face, double u, double v,
                             double dir[3]);

/* Returns the exact solid angle (steradians) of texel (row, col) of a face: the closed form
 * for cube texels, 4π/N² for the octahedral map.  All texels sum to 4π. */
TW_API double tw_domain_texel_solid_angle(const tw_domain *d, unsigned face, unsigned row,
                                          unsigned col);

/* Returns the solid angle of the face-coordinate rectangle [u0,u1] × [v0,v1] on a face
 * (exact; used for area-weighted resampling and tests). */
TW_API double tw_domain_rect_solid_angle(const tw_domain *d, unsigned face, double u0,
                                         double v0, double u1, double v1);

#ifdef __cplusplus
}
#endif
#endif
