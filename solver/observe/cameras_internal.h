/* cameras_internal.h — transforms.json cameras against a scene's views (cameras.c). */
#ifndef TW_SOLVER_OBSERVE_CAMERAS_INTERNAL_H
#define TW_SOLVER_OBSERVE_CAMERAS_INTERNAL_H

#include <stddef.h>

#include "triwave/common.h"
#include "triwave/scene.h"

/* Checks that the camera of every frame i of the transforms.json at path matches the scene's
 * view views[i] (frames beyond n_views are not checked): eye and view direction to 1e-5
 * (relative to the eye's distance from the origin, at least 1), the camera's up axis to 1e-5,
 * the vertical fov of an image_w × image_h image to 1e-4 degrees.  TW_ERR_INVALID_ARGUMENT
 * naming the file, the frame, the view and what differs; the reader's errors. */
tw_result tw_transforms_check_views(const char *path, const tw_scene *scene,
                                    const unsigned *views, size_t n_views, unsigned image_w,
                                    unsigned image_h, tw_error *err);

#endif
