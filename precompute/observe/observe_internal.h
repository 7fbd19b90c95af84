/* observe_internal.h — the per-pixel reference renderer of twgen observe: what a camera
 * photographs of a mesh under an environment light, traced with Embree, with no wavelet and
 * no per-vertex interpolation anywhere (so the pixel model of solver/observe can be tested
 * on data its own interpolation did not make).  Internal to precompute/.
 *
 * Camera (exactly solver/render/raster.c's tw_raster_project, and the scene bake's views):
 *   fwd = normalize(target − eye), right = normalize(fwd × up), upv = right × fwd; fov is
 *   the vertical field of view, the aspect width/height, f = 1/tan(fov/2).  Pixel (x, y)
 *   spans [x, x+1) × [y, y+1), row 0 at the top; image point (px, py) looks along
 *   fwd + right·(2px/W − 1)·aspect/f + upv·(1 − 2py/H)/f.
 * Per pixel:
 *   1. spp = k² subpixel samples, stratified k × k with a jitter from a splitmix64 stream
 *      seeded by (seed, view, pixel): results do not depend on the thread count.
 *   2. Each sample's camera ray is intersected with the mesh (rtcIntersect1).  A miss sees
 *      the light map itself: its texel containing the ray direction.  A hit at p with the
 *      interpolated, renormalized vertex normal n and ω_o = −(ray direction) gets
 *        B(p) = Σ_strata L̄_t · V(ω_t) · ρ(ω_o, ω_t) · max(n·ω_t, 0) · J(ω_t) / (R·s_c)²,
 *      the cells c being the 6·R² texels of the cube domain at --light-res R, each cut into
 *      s_c × s_c strata t of its face coordinates, L̄_t the exact solid-angle average of the
 *      full-resolution map over stratum t (tw_envmap_resample at level log2(R·max_sub),
 *      max_sub = min(8, 128/R)), ω_t a direction uniformly jittered in the stratum (a fresh
 *      jitter per sample), J = dω/(du dv) there, and V(ω_t) one occlusion ray from
 *      p + ray_offset·n, traced in 8-ray packets (a direction with n·ω ≤ 0 is not traced: the
 *      tangent plane blocks it, as in the bake).  s_c is the largest power of two ≤ max_sub
 *      with s_c² ≤ 6R²·E_c/ΣE, E_c = (L̄_r + L̄_g + L̄_b)·Ω_c the cell's energy: a cell of
 *      average energy gets one stratum, a bright one up to 64, a black cell none.
 *   3. The pixel is the mean of its samples (surface and background alike), alpha the
 *      fraction of samples that hit: an antialiased photograph whose silhouette pixels mix
 *      surface and light, with alpha saying how much of each.
 * Accuracy of B: over the jitter, the expectation is Σ_t L̄_t ∫_t V ρ cos⁺ dω exactly; that
 * differs from the true ∫ L V ρ cos⁺ dω only by the within-stratum covariance
 * Σ_t ∫_t (L − L̄_t)(Vρcos⁺ − its stratum mean) dω — zero for a light constant on every
 * stratum, at most albedo·s²/6 for a Lambertian surface under a light linear in ω (strata of
 * side s rad), small when either factor is smooth at the stratum scale.  The random part:
 * the terms are independent and bounded, so var B ≤ Σ_t (range of the term over t)²/4
 * (Popoviciu); the pixel averages spp samples, which also averages the surface's variation
 * across the pixel (stratified k × k). */
#ifndef TW_OBSERVE_INTERNAL_H
#define TW_OBSERVE_INTERNAL_H

#include <stdint.h>

#include "io/envmap.h"
#include "io/mesh.h"
#include "triwave/scene.h"

/* Settings of a renderer; designated initialisers, zero means the default where stated. */
typedef struct tw_observe_settings {
    unsigned width, height; /* image size, 1..16384 each */
    unsigned spp;           /* subpixel samples, a square number 1..1024 */
    unsigned light_res;     /* quadrature cells per cube face side, a power of two 1..256 */
    uint64_t seed;          /* jitter seed */
    double ray_offset;      /* self-hit offset along n; 0: 1e-4 × the bounding-box diagonal */
    tw_brdf brdf;           /* the surface BRDF (validated) */
} tw_observe_settings;

/* What one render measured. */
typedef struct tw_observe_stats {
    uint64_t samples;       /* camera rays (pixels × spp) */
    uint64_t hits;          /* camera rays that hit the mesh */
    uint64_t shadow_rays;   /* visibility rays traced */
    double seconds;         /* wall time of the render */
} tw_observe_stats;

typedef struct tw_observe tw_observe;

/* Creates a renderer of mesh (borrowed: it must outlive the renderer) under the light env
 * (lat-long or cube layout; copied, and averaged over the quadrature cells to allocate
 * their strata).  The
 * Embree scene, the ray offset and the BRDF check are the bake's (tw_bake_create).
 * TW_ERR_INVALID_ARGUMENT naming the setting that is out of range; the bake's and the
 * resampler's errors otherwise. */
tw_result tw_observe_create(const tw_mesh *mesh, const tw_image *env,
                            const tw_observe_settings *s, tw_observe **out, tw_error *err);

/* Frees a renderer; NULL is ignored. */
void tw_observe_destroy(tw_observe *o);

/* Returns the effective ray offset. */
double tw_observe_ray_offset(const tw_observe *o);

/* Renders view number `index` (it seeds the jitter) of camera v into rgb (width·height·3
 * floats, row 0 at the top) and alpha (width·height floats; may be NULL) with `threads`
 * OpenMP threads (0 = all cores); quiet hides the progress bar; stats may be NULL.
 * TW_ERR_INVALID_ARGUMENT for a degenerate camera (eye = target, up zero or parallel to the
 * view, fov outside (0, 180), non-finite). */
tw_result tw_observe_render(const tw_observe *o, const tw_scene_view *v, unsigned index,
                            unsigned threads, int quiet, float *rgb, float *alpha,
                            tw_observe_stats *stats, tw_error *err);

/* Writes the camera ray direction (unit) through image point (px, py) of view v at the
 * renderer's size into dir: the convention above, for the tests.  Returns 0, or -1 for a
 * degenerate camera. */
int tw_observe_camera_dir(const tw_observe *o, const tw_scene_view *v, double px, double py,
                          double dir[3]);

#endif
