/* visible.c — which vertices a view sees: the scene's triangles drawn through the z-buffer
 * of solver/render/raster.c from the view's camera at the image size, and each vertex kept when it
 * projects inside the image, lies in front of the camera, faces it (n · (eye − p) > 0 with
 * the scene's vertex normal: behind its own tangent plane a vertex has no visibility and no
 * ρ̃, scene invariant 3, so a pixel there shows another surface) and lies at the depth of
 * the surface the z-buffer holds at its pixel: neither behind it nor in front of it.
 *
 * Depth test.  Vertex v of camera depth w_v projects into pixel p whose z-buffer holds z_p,
 * the depth of the nearest triangle at p's centre.  v is seen when
 *
 *     |w_v − z_p| ≤ τ · w_v,   τ = TW_OBS_DEPTH_TOL + 2 Δ,   Δ = 2 tan(fov/2) / height,
 *
 * Δ being the angular size of a pixel (radians, at the image centre).  z_p < w_v beyond
 * the tolerance is an occluder in front of v; z_p > w_v beyond it means p's centre misses
 * v's surface (v near a silhouette) and the pixel shows what lies behind; a pixel no
 * triangle covers (z_p = FLT_MAX, the background) does not see v either.  In all three
 * cases the pixel's colour is not v's radiance.  The pixel centre is up to √2/2 pixel from
 * v's projection, so on v's own surface, seen at incidence θ, z_p differs from w_v by about
 * 0.71 Δ tan θ · w_v: the 2Δ term admits surfaces up to θ ≈ 70° from that offset alone, and
 * TW_OBS_DEPTH_TOL (1 % of the depth) absorbs curvature and the float depths of the
 * z-buffer.  An occluder less than τ·w_v in front of v is not told apart from v's surface;
 * a vertex at grazing incidence may be refused (conservative: it is dropped, never sampled
 * from another surface). */
#include <float.h>
#include <math.h>
#include <stdlib.h>

#include "format/common/error_internal.h"
#include "solver/observe/obs_internal.h"
#include "solver/render/raster_internal.h"

/* Relative depth tolerance of the visibility test, before the pixel term (see above). */
#define TW_OBS_DEPTH_TOL 0.01

tw_result tw_obs_visible_pixels(tw_scene *s, uint32_t view, unsigned width, unsigned height,
                                int64_t *pixel, tw_error *err)
{
    tw_scene_view vw;
    tw_result r = tw_scene_get_view(s, view, &vw, err);
    if (r != TW_OK) return r;
    tw_scene_info info = {.size = sizeof info};
    if (tw_scene_get_info(s, &info) != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "scene: cannot read its info");
    size_t nv = (size_t)info.vertex_count, nt = (size_t)info.triangle_count;
    tw_camera cam = {{vw.eye[0], vw.eye[1], vw.eye[2]},
                     {vw.target[0], vw.target[1], vw.target[2]},
                     {vw.up[0], vw.up[1], vw.up[2]}, vw.fov_deg};
    if (width == 0 || height == 0 || (size_t)width * height / width != height)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "visibility: bad image size %ux%u",
                            width, height);
    tw_screen_vertex *sv = malloc((nv ? nv : 1) * sizeof *sv);
    float *zbuf = malloc((size_t)width * height * sizeof *zbuf);
    if (!sv || !zbuf) {
        free(sv), free(zbuf);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                            "visibility: out of memory for a %ux%u z-buffer", width, height);
    }
    const float *pos = tw_scene_positions(s), *nrm = tw_scene_normals(s);
    r = tw_raster_project(&cam, width, height, pos, nv, sv, err);
    if (r == TW_OK) {
        tw_raster_depth(sv, nv, tw_scene_triangles(s), nt, width, height, zbuf);
        double pix_angle = 2.0 * tan(vw.fov_deg * M_PI / 360.0) / height;
        double tau = TW_OBS_DEPTH_TOL + 2.0 * pix_angle;
        for (size_t v = 0; v < nv; v++) {
            pixel[v] = -1;
            const tw_screen_vertex *q = &sv[v];
            if (!q->ok || !(q->x >= 0 && q->x < width && q->y >= 0 && q->y < height)) continue;
            const float *x = pos + 3 * v, *n = nrm + 3 * v;
            if (n[0] * (vw.eye[0] - x[0]) + n[1] * (vw.eye[1] - x[1]) +
                    n[2] * (vw.eye[2] - x[2]) <= 0)
                continue;
            size_t px = (size_t)q->x, py = (size_t)q->y, p = py * width + px;
            if (zbuf[p] == FLT_MAX || fabs(q->w - (double)zbuf[p]) > tau * q->w) continue;
            pixel[v] = (int64_t)p;
        }
    }
    free(sv);
    free(zbuf);
    return r;
}
