/* raster.c — the outputs of a render: a small z-buffer rasterizer that draws the scene from
 * a camera with per-vertex colours interpolated (perspective-correct barycentrics), the
 * same projection and z-buffer without colours (what the observation reader tests
 * visibility with, so that a vertex counts as seen exactly where the image shows its
 * surface), and the coloured PLY writer.  Both are deliberately plain: the image is a preview of the
 * per-vertex results, which are the real output. */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/atomic_internal.h"
#include "format/common/error_internal.h"
#include "solver/render/raster_internal.h"

/* Returns the dot product of a and b. */
static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* Sets out = a × b. */
static void cross3(const double a[3], const double b[3], double out[3])
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* Normalizes a in place; returns its former length. */
static double normalize3(double a[3])
{
    double l = sqrt(dot3(a, a));
    if (l > 0) a[0] /= l, a[1] /= l, a[2] /= l;
    return l;
}

tw_result tw_raster_basis(const tw_camera *cam, unsigned width, unsigned height,
                          double fwd[3], double right[3], double upv[3], tw_error *err)
{
    for (int k = 0; k < 3; k++) fwd[k] = cam->target[k] - cam->eye[k];
    double up[3] = {cam->up[0], cam->up[1], cam->up[2]};
    if (normalize3(fwd) == 0 || !(cam->fov_deg > 0 && cam->fov_deg < 180) || width == 0 ||
        height == 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "raster: degenerate camera (eye = target, fov %g, or %ux%u image)",
                            cam->fov_deg, width, height);
    cross3(fwd, up, right);
    if (normalize3(right) == 0) { /* up parallel to the view: pick another */
        double alt[3] = {1, 0, 0};
        if (fabs(fwd[0]) > 0.9) alt[0] = 0, alt[2] = 1;
        cross3(fwd, alt, right);
        normalize3(right);
    }
    cross3(right, fwd, upv);
    return TW_OK;
}

tw_result tw_raster_project(const tw_camera *cam, unsigned width, unsigned height,
                            const float *positions, size_t vertices, tw_screen_vertex *sv,
                            tw_error *err)
{
    double fwd[3], right[3], upv[3];
    tw_result r = tw_raster_basis(cam, width, height, fwd, right, upv, err);
    if (r != TW_OK) return r;
    double f = 1.0 / tan(cam->fov_deg * M_PI / 360.0), aspect = (double)width / height;
    for (size_t v = 0; v < vertices; v++) {
        double p[3] = {positions[3 * v] - cam->eye[0], positions[3 * v + 1] - cam->eye[1],
                       positions[3 * v + 2] - cam->eye[2]};
        double z = dot3(p, fwd), x = dot3(p, right), y = dot3(p, upv);
        sv[v].ok = z > TW_RASTER_NEAR;
        sv[v].w = z;
        sv[v].x = sv[v].y = 0;
        if (sv[v].ok) {
            sv[v].x = (x * f / (z * aspect) * 0.5 + 0.5) * width;
            sv[v].y = (0.5 - y * f / z * 0.5) * height;
        }
    }
    return TW_OK;
}

/* Draws the triangles of projected vertices sv through the z-buffer zbuf (width × height,
 * filled by the caller with FLT_MAX): each covered pixel centre nearer than zbuf gets its
 * depth, and, when colors is not NULL, rgb gets the perspective-correct interpolated colour
 * and coverage (may be NULL) a 1; tri (may be NULL) gets 1 + the triangle's index.
 * Triangles with a vertex behind the near plane, an index out of range or zero screen area
 * are skipped. */
static void raster_fill(const tw_screen_vertex *sv, size_t vertices, const uint32_t *triangles,
                        size_t ntri, unsigned width, unsigned height, const double *colors,
                        float *zbuf, float *rgb, uint8_t *coverage, uint32_t *tri)
{
    for (size_t t = 0; t < ntri; t++) {
        uint32_t ia = triangles[3 * t], ib = triangles[3 * t + 1], ic = triangles[3 * t + 2];
        if (ia >= vertices || ib >= vertices || ic >= vertices) continue;
        const tw_screen_vertex *a = &sv[ia], *b = &sv[ib], *c = &sv[ic];
        if (!a->ok || !b->ok || !c->ok) continue;
        double area = (b->x - a->x) * (c->y - a->y) - (b->y - a->y) * (c->x - a->x);
        if (area == 0 || !isfinite(area)) continue;
        double minx = fmin(a->x, fmin(b->x, c->x)), maxx = fmax(a->x, fmax(b->x, c->x));
        double miny = fmin(a->y, fmin(b->y, c->y)), maxy = fmax(a->y, fmax(b->y, c->y));
        long x0 = (long)floor(minx - 0.5), x1 = (long)ceil(maxx - 0.5);
        long y0 = (long)floor(miny - 0.5), y1 = (long)ceil(maxy - 0.5);
        if (x0 < 0) x0 = 0;
        if (y0 < 0) y0 = 0;
        if (x1 > (long)width - 1) x1 = (long)width - 1;
        if (y1 > (long)height - 1) y1 = (long)height - 1;
        for (long y = y0; y <= y1; y++)
            for (long x = x0; x <= x1; x++) {
                double px = x + 0.5, py = y + 0.5;
                double w0 = ((b->x - px) * (c->y - py) - (b->y - py) * (c->x - px)) / area;
                double w1 = ((c->x - px) * (a->y - py) - (c->y - py) * (a->x - px)) / area;
                double w2 = 1.0 - w0 - w1;
                if (w0 < 0 || w1 < 0 || w2 < 0) continue;
                /* perspective-correct: interpolate attribute/w and 1/w */
                double q0 = w0 / a->w, q1 = w1 / b->w, q2 = w2 / c->w, qs = q0 + q1 + q2;
                double depth = 1.0 / qs;
                size_t pix = (size_t)y * width + (size_t)x;
                if (depth >= zbuf[pix]) continue;
                zbuf[pix] = (float)depth;
                if (tri) tri[pix] = (uint32_t)t + 1;
                if (!colors) continue;
                for (int ch = 0; ch < 3; ch++)
                    rgb[3 * pix + ch] = (float)((q0 * colors[3 * ia + ch] + q1 * colors[3 * ib + ch] +
                                                 q2 * colors[3 * ic + ch]) / qs);
                if (coverage) coverage[pix] = 1;
            }
    }
}

void tw_raster_depth(const tw_screen_vertex *sv, size_t vertices, const uint32_t *triangles,
                     size_t ntri, unsigned width, unsigned height, float *zbuf)
{
    for (size_t p = 0; p < (size_t)width * height; p++) zbuf[p] = FLT_MAX;
    raster_fill(sv, vertices, triangles, ntri, width, height, NULL, zbuf, NULL, NULL, NULL);
}

void tw_raster_triangles(const tw_screen_vertex *sv, size_t vertices, const uint32_t *triangles,
                         size_t ntri, unsigned width, unsigned height, float *zbuf,
                         uint32_t *tri)
{
    for (size_t p = 0; p < (size_t)width * height; p++) zbuf[p] = FLT_MAX, tri[p] = 0;
    raster_fill(sv, vertices, triangles, ntri, width, height, NULL, zbuf, NULL, NULL, tri);
}

void tw_raster_weights(const tw_screen_vertex *a, const tw_screen_vertex *b,
                       const tw_screen_vertex *c, double px, double py, double w[3])
{
    double area = (b->x - a->x) * (c->y - a->y) - (b->y - a->y) * (c->x - a->x);
    double w0 = ((b->x - px) * (c->y - py) - (b->y - py) * (c->x - px)) / area;
    double w1 = ((c->x - px) * (a->y - py) - (c->y - py) * (a->x - px)) / area;
    double w2 = 1.0 - w0 - w1;
    double q0 = w0 / a->w, q1 = w1 / b->w, q2 = w2 / c->w, qs = q0 + q1 + q2;
    w[0] = q0 / qs, w[1] = q1 / qs, w[2] = q2 / qs;
}

tw_result tw_raster_render(const tw_camera *cam, unsigned width, unsigned height,
                           const float *positions, const double *colors, size_t vertices,
                           const uint32_t *triangles, size_t ntri, const float background[3],
                           float *rgb, uint8_t *coverage, tw_error *err)
{
    if (width == 0 || height == 0)
        return tw_raster_project(cam, width, height, positions, 0, NULL, err);
    tw_screen_vertex *sv = malloc((vertices ? vertices : 1) * sizeof *sv);
    float *zbuf = malloc((size_t)width * height * sizeof *zbuf);
    if (!sv || !zbuf) {
        free(sv), free(zbuf);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "raster: out of memory");
    }
    tw_result r = tw_raster_project(cam, width, height, positions, vertices, sv, err);
    if (r == TW_OK) {
        for (size_t p = 0; p < (size_t)width * height; p++) {
            zbuf[p] = FLT_MAX;
            rgb[3 * p] = background[0], rgb[3 * p + 1] = background[1],
            rgb[3 * p + 2] = background[2];
            if (coverage) coverage[p] = 0;
        }
        raster_fill(sv, vertices, triangles, ntri, width, height, colors, zbuf, rgb, coverage,
                    NULL);
    }
    free(sv);
    free(zbuf);
    return r;
}

tw_result tw_ply_write(const char *path, const float *positions, const double *colors,
                       size_t vertices, const uint32_t *triangles, size_t ntri, tw_error *err)
{
    return tw_ply_write_masked(path, positions, colors, NULL, vertices, triangles, ntri, err);
}

tw_result tw_ply_write_masked(const char *path, const float *positions, const double *colors,
                              const uint8_t *mask, size_t vertices, const uint32_t *triangles,
                              size_t ntri, tw_error *err)
{
    tw_atomic_file af;
    tw_result r = tw_atomic_open(&af, path, err);
    if (r != TW_OK) return r;
    fprintf(af.fp, "ply\nformat ascii 1.0\ncomment triwave twsolve render: linear radiance\n"
                   "element vertex %zu\nproperty float x\nproperty float y\nproperty float z\n"
                   "property float red\nproperty float green\nproperty float blue\n%s"
                   "element face %zu\nproperty list uchar int vertex_indices\nend_header\n",
            vertices, mask ? "property uchar mask\n" : "", ntri);
    for (size_t v = 0; v < vertices; v++) {
        fprintf(af.fp, "%.9g %.9g %.9g %.9g %.9g %.9g", positions[3 * v], positions[3 * v + 1],
                positions[3 * v + 2], (float)colors[3 * v], (float)colors[3 * v + 1],
                (float)colors[3 * v + 2]);
        if (mask) fprintf(af.fp, " %d", mask[v] ? 1 : 0);
        fputc('\n', af.fp);
    }
    for (size_t t = 0; t < ntri; t++)
        fprintf(af.fp, "3 %u %u %u\n", triangles[3 * t], triangles[3 * t + 1],
                triangles[3 * t + 2]);
    if (ferror(af.fp)) {
        tw_atomic_abort(&af);
        return tw_error_set(err, TW_ERR_IO, "%s: write failed", path);
    }
    return tw_atomic_commit(&af, err);
}
