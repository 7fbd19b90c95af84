/* refine_output.c — what twsolve refine writes, staged so that a run writes all of it or
 * nothing: the lat-long light (float EXR, ENVMAP_LATLONG) and its PNG preview, the light on
 * the scene's domain, the truth | recovery | error strip, and the coefficient file (written
 * by the library, triwave/light.h; layout in docs/FORMAT.md). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/envmap.h"
#include "io/latlong.h"
#include "io/legend.h"
#include "solver/cli/refine_cmd_internal.h"
#include "triwave/family.h"
#include "triwave/light.h"

/* ---- coefficient file --------------------------------------------------------------- */

tw_result refine_write_coeffs(const char *path, const tw_refine_result *r,
                              const tw_family *fam, const refine_coeff_meta *meta,
                              tw_error *err)
{
    tw_light_info info = {.size = sizeof info, .domain = r->dom, .family = tw_family_name(fam),
                          .method = meta->method, .scene = meta->scene,
                          .tol_reason = r->tol_reason, .rank = (int64_t)r->rank,
                          .frame = meta->frame, .tol = r->tol, .lambda = r->lambda,
                          .cond = r->cond, .residual = r->residual, .sigma = r->sigma};
    return tw_light_write(path, &info, r->n, r->index, r->coef, err);
}

/* ---- images ------------------------------------------------------------------------- */

/* Writes the light texels (level of dom) as the domain image at path. */
static tw_result refine_write_domain(const char *path, const tw_domain *dom,
                                     const float *texels, tw_error *err)
{
    size_t n = 3 * tw_domain_texels(dom);
    double *rgb = malloc(n * sizeof *rgb);
    if (!rgb) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    for (size_t i = 0; i < n; i++) rgb[i] = texels[i];
    tw_image img = {0};
    tw_result r = tw_envmap_domain_image(dom, rgb, &img, err);
    free(rgb);
    if (r == TW_OK) r = tw_image_write(path, &img, err);
    tw_image_free(&img);
    return r;
}

/* Writes the truth | recovery | |error| strip (3W × W/2 PNG, and the scale bar of the error
 * panel below it, io/legend.h) from two lat-long images. */
static tw_result refine_write_strip(const char *path, const float *truth, const float *rec,
                                    int w, double exposure, tw_error *err)
{
    int h = w / 2;
    float *s = malloc((size_t)9 * (size_t)w * (size_t)h * sizeof *s);
    if (!s) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the strip");
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int c = 0; c < 3; c++) {
                size_t i = 3 * ((size_t)y * (size_t)w + (size_t)x) + (size_t)c;
                size_t row = (size_t)y * 3 * (size_t)w;
                s[3 * (row + (size_t)x) + (size_t)c] = truth[i];
                s[3 * (row + (size_t)w + (size_t)x) + (size_t)c] = rec[i];
                float d = truth[i] - rec[i];
                s[3 * (row + 2 * (size_t)w + (size_t)x) + (size_t)c] = d < 0 ? -d : d;
            }
    tw_result r = tw_legend_write_strip_png(path, s, w, h, exposure, err); /* + scale bar */
    free(s);
    return r;
}

tw_result refine_write_frame(const refine_args *a, const refine_inputs *in,
                             const tw_refine_result *r, const float *texels,
                             const refine_frame_out *fo, const refine_coeff_meta *meta,
                             tw_error *err)
{
    tw_result res = TW_OK;
    if (fo->domain_image) res = refine_write_domain(fo->domain_image, &r->dom, texels, err);
    if (res == TW_OK && fo->coeffs)
        res = refine_write_coeffs(fo->coeffs, r, in->light_family, meta, err);
    if (res != TW_OK || !fo->exr) return res;
    int w = (int)a->width, h = w / 2;
    tw_domain fine;
    tw_domain_init(&fine, r->dom.kind, in->fine_level);
    size_t npx = (size_t)w * (size_t)h;
    float *ft = malloc(3 * tw_domain_texels(&fine) * sizeof *ft);
    float *img = malloc(3 * npx * sizeof *img), *tru = NULL;
    if (!ft || !img) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the light image");
        goto done;
    }
    res = tw_refine_light_texels(r, in->light_family, in->fine_level, ft, err);
    if (res != TW_OK) goto done;
    tw_refine_latlong(&fine, ft, w, img);
    /* another convention's map is no longer in OpenEXR's axes: no envmap attribute then */
    res = tw_latlong_convert(img, w, h, (tw_latlong_convention)a->latlong, 0, fo->exr, err);
    if (res == TW_OK)
        res = tw_image_write_exr(fo->exr, img, w, h, TW_EXR_FLOAT,
                                 a->latlong ? TW_ENVMAP_UNKNOWN : TW_ENVMAP_LATLONG, err);
    if (res == TW_OK) res = tw_image_write_png(fo->png, img, w, h, a->exposure, err);
    if (res == TW_OK && fo->strip) {
        tru = malloc(3 * npx * sizeof *tru);
        if (!tru) {
            res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the strip");
            goto done;
        }
        size_t f = meta->frame < 0 ? 0 : (size_t)meta->frame;
        tw_refine_latlong(&fine, in->truth_fine[f], w, tru);
        res = tw_latlong_convert(tru, w, h, (tw_latlong_convention)a->latlong, 0, fo->strip, err);
        if (res == TW_OK) res = refine_write_strip(fo->strip, tru, img, w, a->exposure, err);
    }
done:
    free(ft);
    free(img);
    free(tru);
    return res;
}
