/* triwave/sphere.h — sphere domains: the cube map and the equal-area octahedral square.
 *
 * A domain of level L has faces of N = 2^L × 2^L texels: 6 faces for the cube map (face order
 * and per-face orientation of OpenEXR's ENVMAP_CUBE: +X, -X, +Y, -Y, +Z, -Z), 1 face for the
 * octahedral map (Clarberg 2008 equal-area mapping, as in pbrt-v4, pole on +Y).  On a face,
 * (u, v) ∈ [0,1)² with u along columns and v along rows (row 0 at the top of the face image);
 * texel (row, col) covers [col/N, (col+1)/N) × [row/N, (row+1)/N) and its centre is
 * ((col+½)/N, (row+½)/N).  Face edges are texel edges ("edge-to-edge"; OpenEXR's own
 * CubeMap::direction puts the outermost pixel centres on the cube edges instead, see
 * docs/CONVENTIONS.md).  A domain-wide texel or basis index is face·N² + row·N + col.
 * Directions are vectors in the OpenEXR world frame (+Y up, right-handed).
 *
 * Cube face frames, with a = 2u−1 (columns) and b = 2v−1 (rows, downward):
 *   +X: ( 1, −b,  a)   −X: (−1, −b, −a)   +Y: ( a,  1, −b)
 *   −Y: ( a, −1,  b)   +Z: (−a, −b,  1)   −Z: ( a, −b, −1)
 * Octahedral, seen from above (+Y): p = (2u−1, 2v−1) in pbrt-v4's EqualAreaSquareToSphere
 * gives (x', y', z'); our direction is (x', z', y'): u → +X, v (downward) → +Z, centre → +Y,
 * the four corners → −Y.
 *
 * All functions are pure and thread-safe.  Exact conventions: docs/CONVENTIONS.md. */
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

/* Cube face numbers, in OpenEXR ENVMAP_CUBE order (= the order of faces in a 1:6 strip). */
enum {
    TW_CUBE_POS_X = 0, /* +X */
    TW_CUBE_NEG_X = 1, /* -X */
    TW_CUBE_POS_Y = 2, /* +Y (up) */
    TW_CUBE_NEG_Y = 3, /* -Y */
    TW_CUBE_POS_Z = 4, /* +Z */
    TW_CUBE_NEG_Z = 5  /* -Z */
};

/* The largest level a domain may have (N = 4096). */
#define TW_DOMAIN_MAX_LEVEL 12

/* A domain value: kind and level (N = 2^level texels per face side). Plain data. */
typedef struct tw_domain {
    tw_domain_kind kind; /* TW_DOMAIN_CUBE or TW_DOMAIN_OCTA */
    unsigned level;      /* L in 0..TW_DOMAIN_MAX_LEVEL; N = 2^L */
} tw_domain;

/* Fills *d for kind and level; TW_ERR_INVALID_ARGUMENT (d untouched) for an unknown kind or
 * level > TW_DOMAIN_MAX_LEVEL. */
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
 * face coordinates u, v ∈ [0,1).  Directions exactly on an edge go to one documented face:
 * cube ties go to the X faces before Y before Z; a coordinate that would be exactly 1 is
 * returned as the largest double below 1; −0 components count as +0.  A zero or non-finite
 * direction gives face 0, u = v = 0. */
TW_API void tw_domain_from_dir(const tw_domain *d, const double dir[3], unsigned *face,
                               double *u, double *v);

/* Writes the coordinates (u, v) of dir in the chart of one given face, even outside that
 * face: for a cube face the gnomonic projection onto the face plane (u, v may leave [0,1]
 * when dir belongs to a neighbouring face); for the octahedral map the same as
 * tw_domain_from_dir.  Returns 1, or 0 (u, v untouched) when dir cannot be projected
 * (zero, non-finite, or at or behind the cube face's plane through the centre). */
TW_API int tw_domain_face_coords(const tw_domain *d, unsigned face, const double dir[3],
                                 double *u, double *v);

/* Maps face coordinates (u, v) ∈ [0,1]² on a face to the unit direction dir (values outside
 * are clamped to [0,1]; a face number out of range is taken modulo the face count). */
TW_API void tw_domain_to_dir(const tw_domain *d, unsigned face, double u, double v,
                             double dir[3]);

/* Returns the domain-wide texel index face·N² + row·N + col of the texel containing dir
 * (same edge rules and zero-direction rule as tw_domain_from_dir). */
TW_API size_t tw_domain_texel_of_dir(const tw_domain *d, const double dir[3]);

/* Writes the unit direction through the centre of texel `index` (index < texels; larger
 * values are taken modulo the texel count). */
TW_API void tw_domain_texel_center(const tw_domain *d, size_t index, double dir[3]);

/* Returns the exact solid angle (steradians) of texel (row, col) of a face: the closed form
 * for cube texels, 4π/N² for the octahedral map.  All texels sum to 4π. */
TW_API double tw_domain_texel_solid_angle(const tw_domain *d, unsigned face, unsigned row,
                                          unsigned col);

/* Returns the solid angle of the face-coordinate rectangle [u0,u1] × [v0,v1] on a face
 * (exact; used for area-weighted resampling and tests; arguments are clamped to [0,1] and a
 * reversed interval counts as empty). */
TW_API double tw_domain_rect_solid_angle(const tw_domain *d, unsigned face, double u0,
                                         double v0, double u1, double v1);

/* Returns the solid-angle density dω/(du dv) at face coordinates (u, v): 4/(1+a²+b²)^{3/2}
 * on a cube face (a = 2u−1, b = 2v−1), 4π on the octahedral square. */
TW_API double tw_domain_jacobian(const tw_domain *d, unsigned face, double u, double v);

#ifdef __cplusplus
}
#endif
#endif
