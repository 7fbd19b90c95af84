/* renderer_light.c — the light of a tw_renderer: an environment map from a file or a
 * lat-long array, or a coefficient list, kept as given and turned into per-texel RGB at the
 * level a path asks for (the scene's level for the wavelet paths, its reference level for
 * the reference path), once per level. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/latlong.h"
#include "solver/render/light_internal.h"
#include "solver/render/light_synth_internal.h"
#include "solver/render/renderer_light_internal.h"

/* Returns a malloc'd copy of s, or NULL. */
static char *copy_string(const char *s)
{
    size_t n = strlen(s) + 1;
    char *c = malloc(n);
    if (c) memcpy(c, s, n);
    return c;
}

tw_result tw_rlight_from_file(const char *path, int clamp_negative, int latlong,
                              tw_rlight *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    tw_image_read_options opt = {.clamp_negative = clamp_negative, .latlong_convention = latlong};
    tw_result r = tw_envmap_read(path, &opt, &out->map, err);
    if (r != TW_OK) return r;
    out->kind = TW_RLIGHT_MAP;
    if (!(out->name = copy_string(path))) {
        tw_rlight_free(out);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the light's name");
    }
    return TW_OK;
}

tw_result tw_rlight_from_latlong(const float *rgb, unsigned width, unsigned height,
                                 int clamp_negative, int latlong, tw_rlight *out,
                                 tw_error *err)
{
    static const char *what = "the lat-long array";
    static const char *ch[3] = {"R", "G", "B"};
    memset(out, 0, sizeof *out);
    if (!rgb)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: rgb is NULL", what);
    if (height < 1 || height > 65536 || width != 2 * height)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: %u x %u pixels: a lat-long map "
                            "is 2H x H with 1 <= H <= 65536", what, width, height);
    size_t n = 3 * (size_t)width * height;
    float *px = malloc(n * sizeof *px);
    char *name = copy_string(what);
    if (!px || !name) {
        free(px), free(name);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory for %u x %u pixels",
                            what, width, height);
    }
    size_t clamped = 0;
    for (size_t i = 0; i < n; i++) {
        float v = rgb[i];
        if (isfinite(v) && v >= 0.0f) {
            px[i] = v;
            continue;
        }
        unsigned x = (unsigned)(i / 3 % width), y = (unsigned)(i / 3 / width);
        tw_result r = TW_OK;
        if (!isfinite(v))
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: pixel (x=%u, y=%u) channel %s "
                             "is %s (NaN and Inf are not allowed in a light)", what, x, y,
                             ch[i % 3], isnan(v) ? "NaN" : "infinite");
        else if (!clamp_negative)
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: pixel (x=%u, y=%u) channel %s "
                             "is negative (%g); set clamp_negative to clamp negative values "
                             "to 0", what, x, y, ch[i % 3], (double)v);
        if (r != TW_OK) {
            free(px), free(name);
            return r;
        }
        px[i] = 0.0f;
        clamped++;
    }
    if (latlong) {
        tw_result r = tw_latlong_convert(px, (int)width, (int)height,
                                         (tw_latlong_convention)latlong, 1, what, err);
        if (r != TW_OK) {
            free(px), free(name);
            return r;
        }
    }
    out->kind = TW_RLIGHT_MAP;
    out->name = name;
    out->map = (tw_image){.width = (int)width, .height = (int)height, .rgb = px,
                          .layout = TW_ENVMAP_LATLONG, .source_channels = 3,
                          .clamped = clamped};
    return TW_OK;
}

tw_result tw_rlight_from_coeffs(tw_domain_kind kind, unsigned level, unsigned max_level,
                                const char *family, size_t n, const uint32_t *index,
                                const double *rgb, tw_rlight *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (!family)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients: family is NULL");
    if (n && (!index || !rgb))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients: %s is NULL "
                            "with n = %zu", index ? "rgb" : "index", n);
    if (level > max_level)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients: level %u is "
                            "finer than the scene's level %u", level, max_level);
    tw_domain dom;
    tw_result r = tw_domain_init(&dom, kind, level);
    if (r != TW_OK)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients: domain %d at "
                            "level %u is not a sphere domain", (int)kind, level);
    size_t count = tw_domain_texels(&dom);
    if (n > count)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients: n = %zu is more "
                            "than the %zu coefficients of %s level %u", n, count,
                            tw_domain_kind_name(kind), level);
    for (size_t k = 0; k < n; k++) {
        if (index[k] >= count)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients: index[%zu] "
                                "= %u is outside %s level %u (0..%zu)", k, index[k],
                                tw_domain_kind_name(kind), level, count - 1);
        if (k && index[k] <= index[k - 1])
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients: index[%zu] "
                                "= %u does not follow index[%zu] = %u (strictly ascending)",
                                k, index[k], k - 1, index[k - 1]);
        for (int c = 0; c < 3; c++)
            if (!isfinite(rgb[3 * k + c]))
                return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients: "
                                    "rgb[%zu] (index %u, channel %d) is not finite", 3 * k + c,
                                    index[k], c);
    }
    tw_error fe;
    r = tw_family_create(family, &out->family, &fe);
    if (r != TW_OK)
        return tw_error_set(err, r, "light coefficients: family '%s': %s", family, fe.message);
    out->kind = TW_RLIGHT_COEFFS;
    out->dom = dom;
    out->n = n;
    out->index = malloc((n ? n : 1) * sizeof *out->index);
    out->rgb = malloc(3 * (n ? n : 1) * sizeof *out->rgb);
    out->name = copy_string("the light coefficients");
    if (!out->index || !out->rgb || !out->name) {
        tw_rlight_free(out);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "light coefficients: out of memory "
                            "for %zu coefficients", n);
    }
    if (n) {
        memcpy(out->index, index, n * sizeof *index);
        memcpy(out->rgb, rgb, 3 * n * sizeof *rgb);
    }
    return TW_OK;
}

/* Computes the light's texels on dom into *out (malloc'd). */
static tw_result make_texels(const tw_rlight *l, const tw_domain *dom, float **out,
                             tw_error *err)
{
    if (l->kind == TW_RLIGHT_MAP) return tw_light_texels_from_image(&l->map, l->name, dom, out, err);
    *out = NULL;
    if (dom->kind != l->dom.kind || dom->level < l->dom.level)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients on %s level %u "
                            "cannot be read on %s level %u", tw_domain_kind_name(l->dom.kind),
                            l->dom.level, tw_domain_kind_name(dom->kind), dom->level);
    float *t = malloc(3 * tw_domain_texels(dom) * sizeof *t);
    if (!t) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the light texels");
    tw_result r = tw_synth_light(l->family, l->dom.level, tw_domain_faces(dom), l->index, l->rgb,
                                 l->n, dom->level, t, err);
    for (size_t i = 0; r == TW_OK && i < 3 * tw_domain_texels(dom); i++)
        if (!isfinite(t[i]))
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients: texel %zu "
                             "channel %zu at level %u is beyond the float range", i / 3, i % 3,
                             dom->level);
    if (r != TW_OK) {
        free(t);
        return r;
    }
    *out = t;
    return TW_OK;
}

tw_result tw_rlight_texels(tw_rlight *l, const tw_domain *dom, const float **texels,
                           tw_error *err)
{
    *texels = NULL;
    if (l->kind == TW_RLIGHT_NONE)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "no light set: call "
                            "tw_renderer_set_light_file, _latlong or _coeffs first");
    for (int s = 0; s < 2; s++)
        if (l->texels[s] && l->level[s] == dom->level) {
            *texels = l->texels[s];
            return TW_OK;
        }
    int s = l->texels[0] ? 1 : 0;
    float *t = NULL;
    tw_result r = make_texels(l, dom, &t, err);
    if (r != TW_OK) return r;
    free(l->texels[s]);
    l->texels[s] = t;
    l->level[s] = dom->level;
    *texels = t;
    return TW_OK;
}

void tw_rlight_free(tw_rlight *l)
{
    tw_image_free(&l->map);
    tw_family_destroy(l->family);
    free(l->index);
    free(l->rgb);
    free(l->name);
    free(l->texels[0]);
    free(l->texels[1]);
    memset(l, 0, sizeof *l);
}
