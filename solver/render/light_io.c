/* light_io.c — environment-map input and image output of twsolve, on the io/ readers and
 * writers (io/envmap.h): read + validate + area-weighted resampling to a domain, and the
 * float EXR + tone-mapped PNG of a rendered image. */
#include <float.h>
#include <math.h>
#include <stdlib.h>

#include "format/common/error_internal.h"
#include "io/envmap.h"
#include "solver/render/light_internal.h"
#include "solver/render/raster_internal.h"

tw_result tw_light_load_texels(const char *path, const tw_domain *dom, int clamp_negative,
                               float **texels, tw_error *err)
{
    return tw_light_load_texels_conv(path, dom, clamp_negative, 0, texels, err);
}

tw_result tw_light_load_texels_conv(const char *path, const tw_domain *dom, int clamp_negative,
                                    int latlong, float **texels, tw_error *err)
{
    *texels = NULL;
    tw_image img;
    tw_image_read_options opt = {.clamp_negative = clamp_negative, .latlong_convention = latlong};
    tw_result r = tw_envmap_read(path, &opt, &img, err);
    if (r != TW_OK) return r;
    r = tw_light_texels_from_image(&img, path, dom, texels, err);
    tw_image_free(&img);
    return r;
}

tw_result tw_light_texels_from_image(const tw_image *img, const char *what, const tw_domain *dom,
                                     float **texels, tw_error *err)
{
    *texels = NULL;
    size_t n = tw_domain_texels(dom);
    double *rgb = malloc(3 * n * sizeof *rgb);
    float *out = malloc(3 * n * sizeof *out);
    if (!rgb || !out) {
        free(rgb), free(out);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory resampling to %zu "
                            "texels", what, n);
    }
    tw_result r = tw_envmap_resample(img, dom, rgb, NULL, err);
    for (size_t i = 0; r == TW_OK && i < 3 * n; i++) {
        if (!(fabs(rgb[i]) <= FLT_MAX))
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                             "%s: texel %zu channel %zu of the light resampled to the scene's "
                             "domain is %g, beyond the float range of light texels (|L| <= "
                             "%.4g); scale the map down", what, i / 3, i % 3, rgb[i],
                             (double)FLT_MAX);
        out[i] = (float)rgb[i];
    }
    free(rgb);
    if (r != TW_OK) {
        free(out);
        return r;
    }
    *texels = out;
    return TW_OK;
}

tw_result tw_image_save(const char *exr_path, const char *png_path, const float *rgb,
                        unsigned width, unsigned height, double exposure, tw_error *err)
{
    tw_result r = TW_OK;
    if (exr_path)
        r = tw_image_write_exr(exr_path, rgb, (int)width, (int)height, TW_EXR_FLOAT,
                               TW_ENVMAP_UNKNOWN, err);
    if (r == TW_OK && png_path)
        r = tw_image_write_png(png_path, rgb, (int)width, (int)height, exposure, err);
    return r;
}
