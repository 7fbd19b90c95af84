/* cameras.c — the check that the cameras of a NeRF / Blender transforms.json are the views a
 * scene was baked with (`twsolve refine --transforms`, tw_refiner_add_transforms), so a
 * posed photo set goes in as it is and a mismatched bake is refused, not fitted. */
#include <math.h>

#include "format/common/error_internal.h"
#include "io/transforms.h"
#include "solver/observe/cameras_internal.h"

/* Writes the unit forward and the camera up axis (solver/render/raster.c's upv) of a view. */
static void cameras_view_axes(const double eye[3], const double target[3], const double up[3],
                             double fwd[3], double upv[3])
{
    double l = 0, r[3];
    for (int k = 0; k < 3; k++) fwd[k] = target[k] - eye[k], l += fwd[k] * fwd[k];
    for (int k = 0; k < 3; k++) fwd[k] /= sqrt(l);
    r[0] = fwd[1] * up[2] - fwd[2] * up[1];
    r[1] = fwd[2] * up[0] - fwd[0] * up[2];
    r[2] = fwd[0] * up[1] - fwd[1] * up[0];
    l = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    for (int k = 0; k < 3; k++) r[k] /= l > 0 ? l : 1;
    upv[0] = r[1] * fwd[2] - r[2] * fwd[1];
    upv[1] = r[2] * fwd[0] - r[0] * fwd[2];
    upv[2] = r[0] * fwd[1] - r[1] * fwd[0];
}

tw_result tw_transforms_check_views(const char *path, const tw_scene *scene,
                                    const unsigned *views, size_t n_views, unsigned image_w,
                                    unsigned image_h, tw_error *err)
{
    tw_transforms t;
    tw_result r = tw_transforms_read(path, &t, err);
    if (r != TW_OK) return r;
    double aspect = (double)image_w / (double)image_h;
    for (size_t i = 0; i < t.count && i < n_views && r == TW_OK; i++) {
        tw_scene_view v;
        unsigned view = views[i];
        if ((r = tw_scene_get_view(scene, view, &v, err)) != TW_OK) break;
        const tw_transforms_frame *f = &t.frames[i];
        double ff[3], fu[3], vf[3], vu[3], de = 0, dd = 0, du = 0, scale = 1;
        cameras_view_axes(f->eye, f->target, f->up, ff, fu);
        cameras_view_axes(v.eye, v.target, v.up, vf, vu);
        for (int k = 0; k < 3; k++) {
            scale = fmax(scale, fabs(f->eye[k]));
            de = fmax(de, fabs(f->eye[k] - v.eye[k]));
            dd = fmax(dd, fabs(ff[k] - vf[k]));
            du = fmax(du, fabs(fu[k] - vu[k]));
        }
        double fov = tw_transforms_fov_y_deg(&t, aspect);
        if (de > 1e-5 * scale || dd > 1e-5 || du > 1e-5 || !(fabs(fov - v.fov_deg) <= 1e-4))
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "--transforms %s: frame %zu is not "
                             "view %u of the scene (eye off by %.3g, direction by %.3g, up by "
                             "%.3g, vertical fov %.9g vs %.9g degrees at %u x %u): bake the "
                             "scene with twgen scene --transforms", path, i, view, de, dd, du,
                             fov, v.fov_deg, image_w, image_h);
    }
    tw_transforms_free(&t);
    return r;
}
