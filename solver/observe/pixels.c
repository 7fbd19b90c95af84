/* pixels.c — reading an image as pixel rows (the model of pixels_internal.h): the scene's
 * z-buffer at S× the image's resolution names, for every sample point of a pixel, the
 * triangle the image shows there and its perspective-correct barycentric weights; a pixel
 * all of whose samples see front-facing surface is one row, the weighted vertices' samples
 * merged.
 *
 * Why each kind of pixel is treated as it is:
 *   - Surface pixels are used whole: with S = 1 the row is exactly what `twsolve render -o`
 *     computed for that pixel (same projection, same coverage rule, same weights: the
 *     functions of solver/render/raster.c), so an image of the model's own per-vertex radiance fits
 *     to the image's float precision.  One row per pixel, not one sample per vertex: on a
 *     dense mesh small in the frame a pixel's centre lies on a triangle of other vertices,
 *     and neighbouring vertices of a scanned mesh differ by tens of percent (measured on the
 *     36k-vertex Stanford bunny: 40 % RMS along edges), so a vertex sampled at "its" pixel
 *     is observed with that error.
 *   - Silhouette pixels (some samples miss the mesh, or 0 < alpha < 1) are excluded, not
 *     modelled with their coverage: the value mixes the surface with the background by a
 *     coverage the renderer that made the image sampled its own way (jittered, filtered),
 *     so a coverage error of one sample in S² would be a first-order error in the row;
 *     excluding them costs the outline only (about perimeter/area of the pixels).
 *   - A weighted vertex facing away from the camera has no ρ̃ row (scene invariant 3: it is
 *     0 behind its tangent plane), while the image shows lit surface there; such grazing
 *     pixels are excluded.
 *   - Alpha ≤ 0 masks a pixel out; an alpha ≥ 1 pixel is used as stored.
 *   - Pixels on which no sample hits the mesh see the environment: with --background they
 *     become rows of the light (the texels of the light's domain hit by bg_subpixels²
 *     directions through the pixel, as fractions), else they are skipped. */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/envmap.h"
#include "solver/observe/pixels_internal.h"
#include "solver/render/raster_internal.h"

/* Largest subpixel grid per side. */
#define TW_PIXEL_MAX_SUB 16

/* ---- growing the mix ------------------------------------------------------------------ */

/* Ensures room for one more row with `ne` surface, `nb` background entries in rows and mix,
 * and `ns` more samples.  TW_ERR_OUT_OF_MEMORY (arrays keep their contents). */
static tw_result mix_reserve(tw_obs *rows, tw_obs_mix *m, size_t ne, size_t nb, size_t ns,
                             tw_error *err)
{
    int ok = 1;
#define GROW(ptr, cap, need, mult)                                                       \
    if (ok && (need) > (cap)) {                                                          \
        size_t nc = (cap) ? (cap) : 1024;                                                \
        while (nc < (need)) nc *= 2;                                                     \
        void *np = realloc((ptr), nc * (mult) * sizeof *(ptr));                          \
        if (np) (ptr) = np;                                                              \
        else ok = 0;                                                                     \
        if (ok) newcap = nc;                                                             \
    }
    size_t newcap = 0;
    GROW(m->off, m->cap_rows, m->rows + 2, 1)
    GROW(m->boff, m->cap_rows, m->rows + 2, 1)
    if (ok && newcap) m->cap_rows = newcap;
    newcap = 0;
    GROW(m->col, m->cap_nnz, m->nnz + ne, 1)
    GROW(m->w, m->cap_nnz, m->nnz + ne, 1)
    if (ok && newcap) m->cap_nnz = newcap;
    newcap = 0;
    GROW(m->btex, m->cap_bnnz, m->bnnz + nb, 1)
    GROW(m->bw, m->cap_bnnz, m->bnnz + nb, 1)
    if (ok && newcap) m->cap_bnnz = newcap;
    newcap = 0;
    GROW(rows->vertex, rows->cap, rows->count + 1, 1)
    GROW(rows->view, rows->cap, rows->count + 1, 1)
    GROW(rows->rgb, rows->cap, rows->count + 1, 3)
    if (ok && newcap) rows->cap = newcap;
    tw_obs *sm = &m->samples;
    newcap = 0;
    GROW(sm->vertex, sm->cap, sm->count + ns, 1)
    GROW(sm->view, sm->cap, sm->count + ns, 1)
    GROW(sm->rgb, sm->cap, sm->count + ns, 3)
    if (ok && newcap) sm->cap = newcap;
#undef GROW
    if (!ok)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "pixels: out of memory for %zu rows",
                            m->rows + 1);
    return TW_OK;
}

/* ---- one view ------------------------------------------------------------------------- */

/* Everything one image's reading holds. */
typedef struct pix_view {
    const tw_pixel_opts *o;
    uint32_t view;
    size_t nv;                /* scene vertices */
    unsigned S, W, H;         /* subpixels, image size */
    size_t Wb, Hb;            /* z-buffer size S·W × S·H */
    tw_screen_vertex *sv;     /* nv projected at Wb × Hb */
    float *zbuf;              /* Wb·Hb */
    uint32_t *tri;            /* Wb·Hb: 1 + triangle, 0 none */
    uint8_t *facing;          /* nv: the vertex faces the camera */
    int64_t *sample_of;       /* nv: sample index in mix->samples for this view, or −1 */
    double eye[3], fwd[3], right[3], upv[3], tan_half; /* the camera */
} pix_view;

/* One entry of a pixel being assembled. */
typedef struct pix_entry {
    uint32_t vertex;
    double w;
} pix_entry;

/* Adds weight w of vertex v to the entries e[0..*n) (merging a repeated vertex). */
static void pix_add(pix_entry *e, size_t *n, uint32_t v, double w)
{
    for (size_t k = 0; k < *n; k++)
        if (e[k].vertex == v) {
            e[k].w += w;
            return;
        }
    e[*n].vertex = v, e[*n].w = w;
    (*n)++;
}

/* Classifies pixel (x, y): fills its entries (vertex, weight / S²) and returns the number
 * of its samples that miss the mesh; *grazing is set when a weighted vertex faces away;
 * *one_tri gets the triangle all its samples hit, or UINT32_MAX when they hit several. */
static unsigned pix_gather(const pix_view *pv, const uint32_t *tris, unsigned x, unsigned y,
                           pix_entry *e, size_t *n, int *grazing, uint32_t *one_tri)
{
    unsigned miss = 0, S = pv->S;
    *one_tri = UINT32_MAX - 1; /* none seen yet */
    double scale = 1.0 / ((double)S * S);
    *n = 0;
    *grazing = 0;
    for (unsigned sy = 0; sy < S; sy++)
        for (unsigned sx = 0; sx < S; sx++) {
            size_t bx = (size_t)x * S + sx, by = (size_t)y * S + sy;
            uint32_t t = pv->tri[by * pv->Wb + bx];
            if (!t) {
                miss++;
                continue;
            }
            if (*one_tri == UINT32_MAX - 1) *one_tri = t - 1;
            else if (*one_tri != t - 1) *one_tri = UINT32_MAX;
            const uint32_t *abc = tris + 3 * (size_t)(t - 1);
            double w[3];
            tw_raster_weights(&pv->sv[abc[0]], &pv->sv[abc[1]], &pv->sv[abc[2]],
                              (double)bx + 0.5, (double)by + 0.5, w);
            for (int k = 0; k < 3; k++) {
                if (!(w[k] > 0)) continue;
                if (!pv->facing[abc[k]]) *grazing = 1;
                pix_add(e, n, abc[k], w[k] * scale);
            }
        }
    return miss;
}

/* Appends a background row for pixel (x, y): the texels of o->light hit by bg_subpixels²
 * directions through the pixel, with their fractions. */
static tw_result pix_background(const pix_view *pv, tw_obs_mix *m, unsigned x, unsigned y,
                                tw_error *err)
{
    unsigned b = pv->o->bg_subpixels ? pv->o->bg_subpixels : 1;
    double aspect = (double)pv->W / pv->H, frac = 1.0 / ((double)b * b);
    size_t first = m->bnnz;
    for (unsigned sy = 0; sy < b; sy++)
        for (unsigned sx = 0; sx < b; sx++) {
            double px = x + (sx + 0.5) / b, py = y + (sy + 0.5) / b;
            double cx = (2.0 * px / pv->W - 1.0) * aspect * pv->tan_half;
            double cy = (1.0 - 2.0 * py / pv->H) * pv->tan_half, d[3];
            for (int k = 0; k < 3; k++) d[k] = pv->fwd[k] + cx * pv->right[k] + cy * pv->upv[k];
            uint32_t t = (uint32_t)tw_domain_texel_of_dir(&pv->o->light, d);
            size_t k = first;
            while (k < m->bnnz && m->btex[k] != t) k++;
            if (k == m->bnnz) {
                m->btex[k] = t, m->bw[k] = 0;
                m->bnnz++;
            }
            m->bw[k] += frac;
        }
    (void)err;
    return TW_OK;
}

/* Prepares the z-buffer, facing flags and sample map of view pv->view. */
static tw_result pix_prepare(tw_scene *s, pix_view *pv, tw_error *err)
{
    tw_scene_view vw;
    tw_result r = tw_scene_get_view(s, pv->view, &vw, err);
    if (r != TW_OK) return r;
    tw_scene_info info = {.size = sizeof info};
    if (tw_scene_get_info(s, &info) != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "scene: cannot read its info");
    pv->nv = (size_t)info.vertex_count;
    pv->Wb = (size_t)pv->W * pv->S, pv->Hb = (size_t)pv->H * pv->S;
    if (pv->Wb > (SIZE_MAX / sizeof(float)) / pv->Hb)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "pixels: %ux%u image at %u "
                            "subpixels is too large", pv->W, pv->H, pv->S);
    tw_camera cam = {{vw.eye[0], vw.eye[1], vw.eye[2]},
                     {vw.target[0], vw.target[1], vw.target[2]},
                     {vw.up[0], vw.up[1], vw.up[2]}, vw.fov_deg};
    for (int k = 0; k < 3; k++) pv->eye[k] = vw.eye[k];
    pv->tan_half = tan(vw.fov_deg * M_PI / 360.0);
    r = tw_raster_basis(&cam, pv->W, pv->H, pv->fwd, pv->right, pv->upv, err);
    if (r != TW_OK) return r;
    size_t nvb = pv->nv ? pv->nv : 1;
    pv->sv = malloc(nvb * sizeof *pv->sv);
    pv->zbuf = malloc(pv->Wb * pv->Hb * sizeof *pv->zbuf);
    pv->tri = malloc(pv->Wb * pv->Hb * sizeof *pv->tri);
    pv->facing = malloc(nvb);
    pv->sample_of = malloc(nvb * sizeof *pv->sample_of);
    if (!pv->sv || !pv->zbuf || !pv->tri || !pv->facing || !pv->sample_of)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "pixels: out of memory for a %zux%zu "
                            "z-buffer", pv->Wb, pv->Hb);
    const float *pos = tw_scene_positions(s), *nrm = tw_scene_normals(s);
    r = tw_raster_project(&cam, (unsigned)pv->Wb, (unsigned)pv->Hb, pos, pv->nv, pv->sv, err);
    if (r != TW_OK) return r;
    tw_raster_triangles(pv->sv, pv->nv, tw_scene_triangles(s), (size_t)info.triangle_count,
                        (unsigned)pv->Wb, (unsigned)pv->Hb, pv->zbuf, pv->tri);
    for (size_t v = 0; v < pv->nv; v++) {
        const float *p = pos + 3 * v, *n = nrm + 3 * v;
        pv->facing[v] = n[0] * (vw.eye[0] - p[0]) + n[1] * (vw.eye[1] - p[1]) +
                            n[2] * (vw.eye[2] - p[2]) > 0;
        pv->sample_of[v] = -1;
    }
    return TW_OK;
}

/* Frees what pix_prepare allocated. */
static void pix_release(pix_view *pv)
{
    free(pv->sv), free(pv->zbuf), free(pv->tri), free(pv->facing), free(pv->sample_of);
}

/* Appends the rows of image img for view pv (all or nothing is the caller's). */
static tw_result pix_rows(tw_scene *s, pix_view *pv, const char *path, const tw_image *img,
                          tw_obs *rows, tw_obs_mix *m, tw_pixel_stats *st, tw_error *err)
{
    const uint32_t *tris = tw_scene_triangles(s);
    size_t cap = 3 * (size_t)pv->S * pv->S;
    pix_entry *e = malloc(cap * sizeof *e);
    uint32_t *rtri = pv->o->merge_triangles ? malloc((size_t)pv->W * pv->H * sizeof *rtri) : NULL;
    if (!e || (pv->o->merge_triangles && !rtri)) {
        free(e), free(rtri);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "pixels: out of memory");
    }
    size_t r0 = m->rows;
    size_t bgmax = (size_t)(pv->o->bg_subpixels ? pv->o->bg_subpixels : 1);
    bgmax *= bgmax;
    tw_result r = TW_OK;
    /* pass 1: rows with vertex indices in col (turned into sample indices below) */
    for (unsigned y = 0; y < pv->H && r == TW_OK; y++)
        for (unsigned x = 0; x < pv->W && r == TW_OK; x++) {
            size_t p = (size_t)y * pv->W + x;
            double a = 1.0;
            if (img->alpha) {
                a = img->alpha[p];
                if (!isfinite(a)) {
                    r = tw_error_set(err, TW_ERR_CORRUPT, "%s: pixel (x=%u, y=%u) channel A "
                                     "is %s", path, x, y, isnan(a) ? "NaN" : "infinite");
                    break;
                }
                if (a <= 0) {
                    st->masked++;
                    continue;
                }
            }
            size_t n;
            int grazing;
            uint32_t one_tri;
            unsigned miss = pix_gather(pv, tris, x, y, e, &n, &grazing, &one_tri);
            int bg = miss == pv->S * pv->S;
            unsigned bs = pv->o->bg_stride > 1 ? pv->o->bg_stride : 1;
            if (bg && (!pv->o->background || x % bs || y % bs)) {
                st->unseen++;
                continue;
            }
            if ((!bg && miss) || a < 1) {
                st->silhouette++;
                continue;
            }
            if (grazing) {
                st->grazing++;
                continue;
            }
            r = mix_reserve(rows, m, bg ? 0 : n, bg ? bgmax : 0, 0, err);
            if (r != TW_OK) break;
            m->off[m->rows] = m->nnz;
            m->boff[m->rows] = m->bnnz;
            uint32_t best = TW_OBS_NO_VERTEX;
            if (bg) {
                r = pix_background(pv, m, x, y, err);
                st->background++;
            } else {
                double bw = -1;
                for (size_t k = 0; k < n; k++) {
                    m->col[m->nnz + k] = e[k].vertex;
                    m->w[m->nnz + k] = e[k].w;
                    if (e[k].w > bw) bw = e[k].w, best = e[k].vertex;
                }
                m->nnz += n;
                st->surface++;
            }
            m->rows++;
            m->off[m->rows] = m->nnz;
            m->boff[m->rows] = m->bnnz;
            if (rtri) rtri[m->rows - 1 - r0] = bg ? UINT32_MAX : one_tri;
            rows->vertex[rows->count] = best;
            rows->view[rows->count] = pv->view;
            for (int c = 0; c < 3; c++) rows->rgb[3 * rows->count + c] = img->rgb[3 * p + c];
            rows->count++;
        }
    free(e);
    if (r != TW_OK) {
        free(rtri);
        return r;
    }
    /* pass 2: the view's samples, vertices ascending, and the entries' sample indices */
    size_t first = r0 < m->rows ? m->off[r0] : m->nnz;
    for (size_t k = first; k < m->nnz; k++) pv->sample_of[m->col[k]] = -2; /* used */
    size_t ns = 0;
    for (size_t v = 0; v < pv->nv; v++) ns += pv->sample_of[v] == -2;
    r = mix_reserve(rows, m, 0, 0, ns, err);
    if (r != TW_OK) {
        free(rtri);
        return r;
    }
    tw_obs *sm = &m->samples;
    for (size_t v = 0; v < pv->nv; v++) {
        if (pv->sample_of[v] != -2) continue;
        pv->sample_of[v] = (int64_t)sm->count;
        sm->vertex[sm->count] = (uint32_t)v;
        sm->view[sm->count] = pv->view;
        sm->rgb[3 * sm->count] = sm->rgb[3 * sm->count + 1] = sm->rgb[3 * sm->count + 2] = 0;
        sm->count++;
    }
    for (size_t k = first; k < m->nnz; k++) m->col[k] = (uint32_t)pv->sample_of[m->col[k]];
    size_t before = m->rows;
    if (rtri) r = tw_obs_mix_merge_tail(rows, m, r0, rtri, err);
    st->merged = before - m->rows;
    free(rtri);
    return r;
}

/* Refuses what tw_obs_read_pixels refuses before reading the image (a view the scene lacks
 * or rows already holds, bad subpixels, background with merge_triangles); sets mix->bdom for
 * the first background rows. */
static tw_result pix_check(tw_scene *s, uint32_t view, const char *path,
                           const tw_pixel_opts *o, const tw_obs *rows, tw_obs_mix *mix,
                           tw_error *err)
{
    uint32_t nviews = tw_scene_view_count(s);
    if (view >= nviews)
        return tw_error_set(err, TW_ERR_RANGE, "%s: view %u: the scene has %u view%s", path,
                            view, nviews, nviews == 1 ? "" : "s");
    for (size_t i = 0; i < mix->samples.count; i++)
        if (mix->samples.view[i] == view)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                "%s: view %u is already observed (one input per view)", path,
                                view);
    for (size_t i = 0; i < rows->count; i++)
        if (rows->view[i] == view)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                "%s: view %u is already observed (one input per view)", path,
                                view);
    if (o->subpixels < 1 || o->subpixels > TW_PIXEL_MAX_SUB)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "subpixels %u: want 1..%d",
                            o->subpixels, TW_PIXEL_MAX_SUB);
    if (o->background && o->merge_triangles)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: merging triangles' pixels and "
                            "background rows exclude each other", path);
    if (o->background && (o->bg_subpixels < 1 || o->bg_subpixels > TW_PIXEL_MAX_SUB))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "background subpixels %u: want "
                            "1..%d", o->bg_subpixels, TW_PIXEL_MAX_SUB);
    if (mix->rows == 0 && o->background) mix->bdom = o->light;
    return TW_OK;
}

tw_result tw_obs_read_pixels(tw_scene *s, uint32_t view, const char *path,
                             const tw_pixel_opts *o, tw_obs *rows, tw_obs_mix *mix,
                             tw_pixel_stats *st, tw_error *err)
{
    tw_result r = pix_check(s, view, path, o, rows, mix, err);
    if (r != TW_OK) return r;
    tw_image_read_options ro = {.clamp_negative = o->clamp_negative};
    tw_image img;
    r = tw_image_read(path, &ro, &img, err);
    if (r != TW_OK) return r;
    r = tw_obs_image_pixels(s, view, path, &img, o, rows, mix, st, err);
    tw_image_free(&img);
    return r;
}

tw_result tw_obs_image_pixels(tw_scene *s, uint32_t view, const char *path,
                              const tw_image *img, const tw_pixel_opts *o, tw_obs *rows,
                              tw_obs_mix *mix, tw_pixel_stats *st, tw_error *err)
{
    tw_result r = pix_check(s, view, path, o, rows, mix, err);
    if (r != TW_OK) return r;
    if ((unsigned)img->width != o->width || (unsigned)img->height != o->height)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "%s: got %dx%d, want %ux%u (the render size of view %u)", path,
                            img->width, img->height, o->width, o->height, view);
    tw_pixel_stats local = {.clamped = img->clamped};
    pix_view pv = {.o = o, .view = view, .S = o->subpixels, .W = o->width, .H = o->height};
    size_t rc = rows->count, mr = mix->rows, mn = mix->nnz, mb = mix->bnnz,
           ms = mix->samples.count;
    r = pix_prepare(s, &pv, err);
    if (r == TW_OK) r = pix_rows(s, &pv, path, img, rows, mix, &local, err);
    pix_release(&pv);
    if (r != TW_OK) { /* all or nothing */
        rows->count = rc, mix->rows = mr, mix->nnz = mn, mix->bnnz = mb;
        mix->samples.count = ms;
        return r;
    }
    if (st) *st = local;
    return TW_OK;
}
