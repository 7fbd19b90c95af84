/* refine_transforms.c — twsolve refine --transforms: the observed images named by a
 * transforms.json (frame i = input i) and the check that its cameras are the scene's views,
 * so a posed photo set goes in as it is and a mismatched bake is refused, not fitted. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/transforms.h"
#include "solver/cli/refine_transforms_internal.h"

int refine_transforms_args(refine_args *a, const char *path)
{
    static const char *prog = "twsolve refine";
    if (a->observed_buf) {
        fprintf(stderr, "%s: --transforms: the inputs are already given (--observed, "
                "--observed-vertices or --transforms)\n", prog);
        return -1;
    }
    tw_transforms t;
    tw_error e;
    if (tw_transforms_read(path, &t, &e) != TW_OK) {
        fprintf(stderr, "%s: --transforms: %s\n", prog, e.message);
        return -1;
    }
    int rc = 0;
    if (t.count > REFINE_MAX_INPUTS) {
        fprintf(stderr, "%s: --transforms %s: %zu frames, more than %d inputs\n", prog, path,
                t.count, REFINE_MAX_INPUTS);
        rc = -1;
    }
    size_t cap = t.count * 4096, at = 0;
    char *buf = rc ? NULL : malloc(cap);
    if (!rc && !buf) rc = -1;
    for (size_t k = 0; !rc && k < t.count; k++) {
        if (tw_transforms_frame_path(&t, k, path, buf + at, 4096, &e) != TW_OK) {
            fprintf(stderr, "%s: --transforms: %s\n", prog, e.message);
            rc = -1;
            break;
        }
        a->observed[k] = buf + at;
        at += strlen(buf + at) + 1;
    }
    if (!rc) {
        a->observed_buf = buf;
        a->n_observed = t.count;
        a->vertices = 0;
        a->transforms = path;
        if (t.width) a->image_w = t.width, a->image_h = t.height;
    } else {
        free(buf);
    }
    tw_transforms_free(&t);
    return rc;
}

/* Writes the unit forward and the camera up axis (solver/render/raster.c's upv) of a view. */
static void refine_view_axes(const double eye[3], const double target[3], const double up[3],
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

tw_result refine_transforms_check(const refine_args *a, const tw_scene *scene, tw_error *err)
{
    tw_transforms t;
    tw_result r = tw_transforms_read(a->transforms, &t, err);
    if (r != TW_OK) return r;
    double aspect = (double)a->image_w / (double)a->image_h;
    for (size_t i = 0; i < t.count && i < a->n_views && r == TW_OK; i++) {
        tw_scene_view v;
        unsigned view = a->views[i];
        if ((r = tw_scene_get_view(scene, view, &v, err)) != TW_OK) break;
        const tw_transforms_frame *f = &t.frames[i];
        double ff[3], fu[3], vf[3], vu[3], de = 0, dd = 0, du = 0, scale = 1;
        refine_view_axes(f->eye, f->target, f->up, ff, fu);
        refine_view_axes(v.eye, v.target, v.up, vf, vu);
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
                             "%.3g, vertical fov %.9g vs %.9g degrees at %ld x %ld): bake the "
                             "scene with twgen scene --transforms", a->transforms, i, view, de,
                             dd, du, fov, v.fov_deg, a->image_w, a->image_h);
    }
    tw_transforms_free(&t);
    return r;
}
