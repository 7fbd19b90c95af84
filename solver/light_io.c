/* light_io.c — environment-map input and image output of twsolve, on the io/ readers and
 * writers (io/envmap.h).  Until io/envmap.h lands these report that clearly. */
#include "format/common/error_internal.h"
#include "solver/render_internal.h"

tw_result tw_light_load_texels(const char *path, const tw_domain *dom, int clamp_negative,
                               float **texels, tw_error *err)
{
    (void)dom;
    (void)clamp_negative;
    *texels = NULL;
    return tw_error_set(err, TW_ERR_UNSUPPORTED,
                        "%s: environment-map input is not linked into this build yet", path);
}

tw_result tw_image_save(const char *exr_path, const char *png_path, const float *rgb,
                        unsigned width, unsigned height, double exposure, tw_error *err)
{
    (void)png_path, (void)rgb, (void)width, (void)height, (void)exposure;
    return tw_error_set(err, TW_ERR_UNSUPPORTED,
                        "%s: image output is not linked into this build yet", exr_path);
}
