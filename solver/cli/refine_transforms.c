/* refine_transforms.c — twsolve refine --transforms: the observed images named by a
 * transforms.json (frame i = input i) and the check that its cameras are the scene's views,
 * so a posed photo set goes in as it is and a mismatched bake is refused, not fitted. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/transforms.h"
#include "solver/observe/cameras_internal.h"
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

tw_result refine_transforms_check(const refine_args *a, const tw_scene *scene, tw_error *err)
{
    return tw_transforms_check_views(a->transforms, scene, a->views, a->n_views,
                                     (unsigned)a->image_w, (unsigned)a->image_h, err);
}
