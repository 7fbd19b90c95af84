/* obs.c — the observation list: appending one view's observations at once (so a failed read
 * leaves the list unchanged, invariants 1–3 of obs_internal.h), and the two readers, an
 * image sampled at the vertices the view sees and a per-vertex PLY.
 *
 * Image sampling: vertex v takes the value of the pixel that contains its projection (the
 * pixel tw_obs_visible_pixels names), not an interpolation between pixel centres.  twsolve
 * render -o colours a pixel with the perspective-correct interpolation, at the pixel centre,
 * of the triangle drawn there, and the visibility test accepts v only when that triangle
 * lies at v's depth: the sample is then a convex combination of the radiance of v and of
 * vertices next to it, which is the rasterisation's interpolation error (tested against
 * the spread of v's two-ring of neighbours in tests/test_observe.c).  Bilinear sampling
 * would mix in the background at every silhouette.
 *
 * Alpha: a pixel of alpha ≤ 0 is masked out; for 0 < α < 1 the colour is divided by α
 * (OpenEXR stores colours premultiplied by alpha, so this is the surface's own colour, not
 * its blend with the background); α ≥ 1 is used as stored.  A non-finite alpha is refused.
 *
 * A per-vertex PLY has no image and so no visibility test: its optional mask decides, every
 * vertex counts as visible in tw_obs_read_stats, and only unmasked values are validated. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/envmap.h"
#include "io/mesh.h"
#include "solver/observe/obs_internal.h"

/* Largest per-vertex PLY read whole into memory (4 GiB). */
#define TW_OBS_MAX_PLY ((size_t)4 << 30)

void tw_obs_free(tw_obs *o)
{
    if (!o) return;
    free(o->vertex);
    free(o->view);
    free(o->rgb);
    memset(o, 0, sizeof *o);
}

/* Returns the vertex count of scene s (0 if its info cannot be read). */
static size_t obs_vertex_count(const tw_scene *s)
{
    tw_scene_info info = {.size = sizeof info};
    return tw_scene_get_info(s, &info) == TW_OK ? (size_t)info.vertex_count : 0;
}

/* Refuses a view the scene lacks or one o already holds (invariants 2 and 3), naming path. */
static tw_result obs_check_view(tw_scene *s, uint32_t view, const char *path, const tw_obs *o,
                                tw_error *err)
{
    uint32_t nviews = tw_scene_view_count(s);
    if (view >= nviews)
        return tw_error_set(err, TW_ERR_RANGE, "%s: view %u: the scene has %u view%s", path,
                            view, nviews, nviews == 1 ? "" : "s");
    for (size_t i = 0; i < o->count; i++)
        if (o->view[i] == view)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                "%s: view %u is already observed (one input per view)", path,
                                view);
    return TW_OK;
}

/* Appends, for every vertex v < nv with take[v], the observation (v, view, rgb[3v..3v+3));
 * all or nothing: TW_ERR_OUT_OF_MEMORY leaves o unchanged.  Returns the count in *added. */
static tw_result obs_append(tw_obs *o, uint32_t view, size_t nv, const uint8_t *take,
                            const double *rgb, size_t *added, tw_error *err)
{
    size_t n = 0;
    for (size_t v = 0; v < nv; v++) n += take[v] != 0;
    if (o->count + n > o->cap) {
        size_t cap = o->cap ? o->cap : 1024;
        while (cap < o->count + n) cap *= 2;
        uint32_t *nvx = realloc(o->vertex, cap * sizeof *nvx);
        if (nvx) o->vertex = nvx;
        uint32_t *nvw = nvx ? realloc(o->view, cap * sizeof *nvw) : NULL;
        if (nvw) o->view = nvw;
        double *nrgb = nvw ? realloc(o->rgb, 3 * cap * sizeof *nrgb) : NULL;
        if (nrgb) o->rgb = nrgb;
        if (!nrgb)
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                                "observations: out of memory for %zu entries", cap);
        o->cap = cap;
    }
    size_t k = o->count;
    for (size_t v = 0; v < nv; v++) {
        if (!take[v]) continue;
        o->vertex[k] = (uint32_t)v;
        o->view[k] = view;
        memcpy(o->rgb + 3 * k, rgb + 3 * v, 3 * sizeof *rgb);
        k++;
    }
    o->count = k;
    *added = n;
    return TW_OK;
}

/* ---- images ----------------------------------------------------------------------------- */

/* Samples img at the pixels of the visible vertices into rgb/take (see the file comment);
 * counts visible and masked vertices.  TW_ERR_CORRUPT for a non-finite alpha. */
static tw_result obs_sample(const char *path, const tw_image *img, const int64_t *pixel,
                            size_t nv, double *rgb, uint8_t *take, tw_obs_read_stats *st,
                            tw_error *err)
{
    for (size_t v = 0; v < nv; v++) {
        take[v] = 0;
        if (pixel[v] < 0) continue;
        size_t p = (size_t)pixel[v];
        st->visible++;
        double a = 1.0;
        if (img->alpha) {
            a = img->alpha[p];
            if (!isfinite(a))
                return tw_error_set(err, TW_ERR_CORRUPT,
                                    "%s: pixel (x=%zu, y=%zu) channel A is %s", path,
                                    p % (size_t)img->width, p / (size_t)img->width,
                                    isnan(a) ? "NaN" : "infinite");
            if (a <= 0) {
                st->masked++;
                continue;
            }
            if (a > 1) a = 1;
        }
        for (int c = 0; c < 3; c++) rgb[3 * v + c] = img->rgb[3 * p + c] / a;
        take[v] = 1;
    }
    return TW_OK;
}

tw_result tw_obs_read_image(tw_scene *s, uint32_t view, const char *path,
                            const tw_obs_read_opts *opts, tw_obs *o, tw_obs_read_stats *st,
                            tw_error *err)
{
    tw_result r = obs_check_view(s, view, path, o, err);
    if (r != TW_OK) return r;
    tw_image_read_options ro = {.clamp_negative = opts->clamp_negative};
    tw_image img;
    r = tw_image_read(path, &ro, &img, err);
    if (r != TW_OK) return r;
    r = tw_obs_image_vertices(s, view, path, &img, opts, o, st, err);
    tw_image_free(&img);
    return r;
}

tw_result tw_obs_image_vertices(tw_scene *s, uint32_t view, const char *path,
                                const tw_image *img, const tw_obs_read_opts *opts, tw_obs *o,
                                tw_obs_read_stats *st, tw_error *err)
{
    tw_obs_read_stats local = {0};
    tw_result r = obs_check_view(s, view, path, o, err);
    if (r != TW_OK) return r;
    if ((unsigned)img->width != opts->width || (unsigned)img->height != opts->height)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "%s: got %dx%d, want %ux%u (the render size of view %u)", path,
                            img->width, img->height, opts->width, opts->height, view);
    local.clamped = img->clamped;
    size_t nv = obs_vertex_count(s);
    int64_t *pixel = malloc((nv ? nv : 1) * sizeof *pixel);
    double *rgb = malloc(3 * (nv ? nv : 1) * sizeof *rgb);
    uint8_t *take = malloc(nv ? nv : 1);
    if (!pixel || !rgb || !take)
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory for %zu vertices", path,
                         nv);
    if (r == TW_OK) r = tw_obs_visible_pixels(s, view, opts->width, opts->height, pixel, err);
    if (r == TW_OK) r = obs_sample(path, img, pixel, nv, rgb, take, &local, err);
    if (r == TW_OK) r = obs_append(o, view, nv, take, rgb, &local.added, err);
    free(pixel);
    free(rgb);
    free(take);
    if (r == TW_OK && st) *st = local;
    return r;
}

/* ---- per-vertex PLYs -------------------------------------------------------------------- */

/* Reads the whole file at path into *buf (malloc'd, *n bytes); TW_ERR_IO naming it. */
static tw_result obs_slurp(const char *path, char **buf, size_t *n, tw_error *err)
{
    *buf = NULL;
    FILE *fp = fopen(path, "rb");
    if (!fp) return tw_error_set(err, TW_ERR_IO, "cannot open %s: %s", path, strerror(errno));
    long len = fseek(fp, 0, SEEK_END) == 0 ? ftell(fp) : -1;
    if (len < 0 || fseek(fp, 0, SEEK_SET) != 0 || (unsigned long)len > TW_OBS_MAX_PLY) {
        fclose(fp);
        return tw_error_set(err, TW_ERR_IO, "%s: cannot read its size, or over %zu bytes",
                            path, TW_OBS_MAX_PLY);
    }
    *buf = malloc((size_t)len + 1);
    if (!*buf) {
        fclose(fp);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: cannot allocate %ld bytes", path,
                            len);
    }
    size_t got = fread(*buf, 1, (size_t)len, fp);
    int bad = ferror(fp) || got != (size_t)len;
    fclose(fp);
    if (bad) {
        free(*buf);
        *buf = NULL;
        return tw_error_set(err, TW_ERR_IO, "%s: short read (%zu of %ld bytes)", path, got, len);
    }
    *n = (size_t)len;
    return TW_OK;
}

/* Turns the PLY columns (red green blue mask, kinds kind) of nv vertices into rgb/take,
 * validating the unmasked ones; counts masked and clamped. */
static tw_result obs_ply_values(const char *path, const double *vals,
                                const tw_ply_prop_kind *kind, size_t nv, int clamp,
                                double *rgb, uint8_t *take, tw_obs_read_stats *st,
                                tw_error *err)
{
    static const char *names[3] = {"red", "green", "blue"};
    for (size_t v = 0; v < nv; v++) {
        const double *x = vals + 4 * v;
        take[v] = kind[3] == TW_PLY_ABSENT || x[3] != 0;
        st->visible++;
        if (!take[v]) {
            st->masked++;
            continue;
        }
        for (int c = 0; c < 3; c++) {
            double y = kind[c] == TW_PLY_UCHAR ? x[c] / 255.0 : x[c];
            if (!isfinite(y))
                return tw_error_set(err, TW_ERR_CORRUPT, "%s: vertex %zu channel %s is %s",
                                    path, v, names[c], isnan(y) ? "NaN" : "infinite");
            if (y < 0) {
                if (!clamp)
                    return tw_error_set(err, TW_ERR_CORRUPT,
                                        "%s: vertex %zu channel %s is negative (%g); use "
                                        "--clamp-negative to clamp negative values to 0",
                                        path, v, names[c], y);
                y = 0;
                st->clamped++;
            }
            rgb[3 * v + c] = y;
        }
    }
    return TW_OK;
}

tw_result tw_obs_read_ply(tw_scene *s, uint32_t view, const char *path,
                          const tw_obs_read_opts *opts, tw_obs *o, tw_obs_read_stats *st,
                          tw_error *err)
{
    static const char *const props[4] = {"red", "green", "blue", "mask"};
    tw_obs_read_stats local = {0};
    tw_result r = obs_check_view(s, view, path, o, err);
    if (r != TW_OK) return r;
    char *data = NULL;
    size_t size = 0;
    r = obs_slurp(path, &data, &size, err);
    if (r != TW_OK) return r;
    uint64_t count = 0;
    double *vals = NULL, *rgb = NULL;
    uint8_t *take = NULL;
    tw_ply_prop_kind kind[4];
    size_t nv = obs_vertex_count(s);
    r = tw_ply_read_vertex_props(path, data, size, props, 4, &count, &vals, kind, err);
    free(data);
    if (r == TW_OK && (kind[0] == TW_PLY_ABSENT || kind[1] == TW_PLY_ABSENT ||
                       kind[2] == TW_PLY_ABSENT))
        r = tw_error_set(err, TW_ERR_CORRUPT, "%s: element vertex lacks red, green or blue",
                         path);
    for (int c = 0; c < 3 && r == TW_OK; c++)
        if (kind[c] == TW_PLY_INT)
            r = tw_error_set(err, TW_ERR_UNSUPPORTED,
                             "%s: property %s must be float, double or uchar", path, props[c]);
    if (r == TW_OK && count != (uint64_t)nv)
        r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                         "%s: %llu vertices, the scene has %zu", path,
                         (unsigned long long)count, nv);
    if (r == TW_OK) {
        rgb = malloc(3 * (nv ? nv : 1) * sizeof *rgb);
        take = malloc(nv ? nv : 1);
        if (!rgb || !take)
            r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory for %zu vertices",
                             path, nv);
    }
    if (r == TW_OK)
        r = obs_ply_values(path, vals, kind, nv, opts->clamp_negative, rgb, take, &local, err);
    if (r == TW_OK) r = obs_append(o, view, nv, take, rgb, &local.added, err);
    free(vals);
    free(rgb);
    free(take);
    if (r == TW_OK && st) *st = local;
    return r;
}

tw_result tw_obs_add_vertex_rgb(tw_scene *s, uint32_t view, const char *name, const float *rgb,
                                const uint8_t *mask, size_t n, const tw_obs_read_opts *opts,
                                tw_obs *o, tw_obs_read_stats *st, tw_error *err)
{
    tw_obs_read_stats local = {0};
    tw_result r = obs_check_view(s, view, name, o, err);
    if (r != TW_OK) return r;
    size_t nv = obs_vertex_count(s);
    if (n != nv)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: %zu vertices, the scene has %zu",
                            name, n, nv);
    double *vals = malloc(4 * (nv ? nv : 1) * sizeof *vals), *vrgb = malloc(3 * (nv ? nv : 1) * sizeof *vrgb);
    uint8_t *take = malloc(nv ? nv : 1);
    tw_ply_prop_kind kind[4] = {TW_PLY_FLOAT, TW_PLY_FLOAT, TW_PLY_FLOAT,
                                mask ? TW_PLY_UCHAR : TW_PLY_ABSENT};
    if (!vals || !vrgb || !take)
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory for %zu vertices", name,
                         nv);
    for (size_t v = 0; r == TW_OK && v < nv; v++) {
        for (int c = 0; c < 3; c++) vals[4 * v + c] = rgb[3 * v + c];
        vals[4 * v + 3] = mask ? mask[v] : 1;
    }
    if (r == TW_OK)
        r = obs_ply_values(name, vals, kind, nv, opts->clamp_negative, vrgb, take, &local, err);
    if (r == TW_OK) r = obs_append(o, view, nv, take, vrgb, &local.added, err);
    free(vals);
    free(vrgb);
    free(take);
    if (r == TW_OK && st) *st = local;
    return r;
}
