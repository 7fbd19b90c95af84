/* arrays.c — observations handed over as arrays instead of files (the public refiner API,
 * triwave/refine.h): an RGBA image in memory becomes the tw_image the file readers produce,
 * validated the way tw_image_read validates a file. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/envmap.h"
#include "solver/observe/obs_internal.h"

#define ARRAYS_MAX_SIDE 65536u /* the largest image side accepted (as the image readers) */

tw_result tw_obs_image_from_rgba(const char *name, const float *rgba, unsigned width,
                                 unsigned height, int clamp_negative, tw_image *img,
                                 tw_error *err)
{
    static const char *const ch[4] = {"R", "G", "B", "A"};
    memset(img, 0, sizeof *img);
    if (!rgba) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: no pixels given", name);
    if (width == 0 || height == 0 || width > ARRAYS_MAX_SIDE || height > ARRAYS_MAX_SIDE)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: image size %ux%u: want 1..%u "
                            "a side", name, width, height, ARRAYS_MAX_SIDE);
    size_t np = (size_t)width * height;
    img->rgb = malloc(3 * np * sizeof *img->rgb);
    img->alpha = malloc(np * sizeof *img->alpha);
    if (!img->rgb || !img->alpha) {
        tw_image_free(img);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory for %ux%u pixels",
                            name, width, height);
    }
    img->width = (int)width, img->height = (int)height;
    img->source_channels = 4;
    img->layout = TW_ENVMAP_UNKNOWN;
    for (size_t p = 0; p < np; p++)
        for (int c = 0; c < 4; c++) {
            float v = rgba[4 * p + c];
            if (!isfinite(v)) {
                tw_result r = tw_error_set(err, TW_ERR_CORRUPT, "%s: pixel (x=%zu, y=%zu) "
                                           "channel %s is %s", name, p % width, p / width,
                                           ch[c], isnan(v) ? "NaN" : "infinite");
                tw_image_free(img);
                return r;
            }
            if (c < 3 && v < 0) {
                if (!clamp_negative) {
                    tw_result r = tw_error_set(err, TW_ERR_CORRUPT, "%s: pixel (x=%zu, y=%zu) "
                                               "channel %s is negative (%g); allow clamping "
                                               "to clamp negative values to 0", name,
                                               p % width, p / width, ch[c], (double)v);
                    tw_image_free(img);
                    return r;
                }
                v = 0, img->clamped++;
            }
            if (c < 3) img->rgb[3 * p + (size_t)c] = v;
            else img->alpha[p] = v;
        }
    return TW_OK;
}
