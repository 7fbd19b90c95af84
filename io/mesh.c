/* mesh.c — mesh loading entry points, normals and bounds; the parsers are mesh_obj.c and
 * mesh_ply.c. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/mesh_internal.h"

/* Largest mesh file read whole into memory (4 GiB). */
#define TW_MESH_MAX_FILE ((size_t)4 << 30)

/* Frees the arrays of m and zeroes it. */
void tw_mesh_free(tw_mesh *m)
{
    if (!m) return;
    free(m->positions);
    free(m->normals);
    free(m->triangles);
    memset(m, 0, sizeof *m);
}

/* Writes the bounding box of the positions; see header. */
void tw_mesh_bounds(const tw_mesh *m, double lo[3], double hi[3])
{
    for (int a = 0; a < 3; a++) lo[a] = hi[a] = 0.0;
    for (uint32_t i = 0; i < m->vertex_count; i++)
        for (int a = 0; a < 3; a++) {
            double x = m->positions[3 * (size_t)i + a];
            if (i == 0 || x < lo[a]) lo[a] = x;
            if (i == 0 || x > hi[a]) hi[a] = x;
        }
}

/* Adds the area-weighted face normals (cross products, |c| = 2·area) of every triangle to
 * acc (3·vertex_count doubles, zeroed by the caller). */
static void mesh_accumulate_face_normals(const tw_mesh *m, double *acc)
{
    for (uint32_t t = 0; t < m->triangle_count; t++) {
        const uint32_t *tri = m->triangles + 3 * (size_t)t;
        const float *p0 = m->positions + 3 * (size_t)tri[0];
        const float *p1 = m->positions + 3 * (size_t)tri[1];
        const float *p2 = m->positions + 3 * (size_t)tri[2];
        double e1[3], e2[3], c[3];
        for (int a = 0; a < 3; a++) {
            e1[a] = (double)p1[a] - p0[a];
            e2[a] = (double)p2[a] - p0[a];
        }
        c[0] = e1[1] * e2[2] - e1[2] * e2[1];
        c[1] = e1[2] * e2[0] - e1[0] * e2[2];
        c[2] = e1[0] * e2[1] - e1[1] * e2[0];
        for (int k = 0; k < 3; k++)
            for (int a = 0; a < 3; a++) acc[3 * (size_t)tri[k] + a] += c[a];
    }
}

/* Normalizes v[0..3) into out; returns 0 (and leaves out alone) when v is zero or not finite. */
static int mesh_normalize(const double v[3], float out[3])
{
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (!(n > 1e-300) || !isfinite(n)) return 0;
    for (int a = 0; a < 3; a++) out[a] = (float)(v[a] / n);
    return 1;
}

/* Gives every vertex without a usable file normal (use[v] == 0) an area-weighted one;
 * returns the count that got +Y.  use may be NULL (= recompute all); -1 on allocation failure. */
static int64_t mesh_fill_normals(tw_mesh *m, const uint32_t *use)
{
    double *acc = calloc((size_t)m->vertex_count * 3 + 1, sizeof *acc);
    if (!acc) return -1;
    mesh_accumulate_face_normals(m, acc);
    int64_t degenerate = 0;
    for (uint32_t v = 0; v < m->vertex_count; v++) {
        float *out = m->normals + 3 * (size_t)v;
        if (use && use[v]) {
            double f[3] = {out[0], out[1], out[2]};
            if (mesh_normalize(f, out)) continue;
        }
        if (!mesh_normalize(acc + 3 * (size_t)v, out)) {
            out[0] = 0.0f, out[1] = 1.0f, out[2] = 0.0f;
            degenerate++;
        }
    }
    free(acc);
    return degenerate;
}

/* Recomputes all normals area-weighted; see header. */
uint32_t tw_mesh_compute_normals(tw_mesh *m)
{
    int64_t d = mesh_fill_normals(m, NULL);
    m->file_normals = 0;
    m->degenerate_normals = d < 0 ? 0 : (uint32_t)d;
    return m->degenerate_normals;
}

/* Parses a mesh held in memory; see header. */
tw_result tw_mesh_parse(const char *name, const char *data, size_t size, tw_mesh_format fmt,
                        tw_mesh *out, tw_error *err)
{
    tw_mesh m;
    uint32_t *use = NULL;
    memset(&m, 0, sizeof m);
    memset(out, 0, sizeof *out);
    if (!name) name = "(memory)";
    if (!data && size) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: no data", name);
    if (fmt == TW_MESH_AUTO)
        fmt = (size >= 3 && !memcmp(data, "ply", 3)) ? TW_MESH_PLY : TW_MESH_OBJ;
    tw_result r = fmt == TW_MESH_PLY ? tw_mesh_parse_ply(name, data, size, &m, &use, err)
                                     : tw_mesh_parse_obj(name, data, size, &m, &use, err);
    if (r != TW_OK) {
        free(use);
        tw_mesh_free(&m);
        return r;
    }
    if (m.vertex_count == 0 || m.triangle_count == 0) {
        const char *what = m.vertex_count ? "no faces" : "no vertices";
        free(use);
        tw_mesh_free(&m);
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: mesh has %s", name, what);
    }
    uint32_t file_normals = 0;
    for (uint32_t v = 0; v < m.vertex_count; v++) file_normals += use[v] ? 1u : 0u;
    int64_t d = mesh_fill_normals(&m, use);
    free(use);
    if (d < 0) {
        tw_mesh_free(&m);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory for normals", name);
    }
    m.file_normals = file_normals;
    m.degenerate_normals = (uint32_t)d;
    *out = m;
    return TW_OK;
}

/* Reads a whole file and parses it; see header. */
tw_result tw_mesh_load(const char *path, tw_mesh *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    FILE *fp = fopen(path, "rb");
    if (!fp) return tw_error_set(err, TW_ERR_IO, "%s: cannot open: %s", path, strerror(errno));
    char *buf = NULL;
    long len = -1;
    if (fseek(fp, 0, SEEK_END) == 0) len = ftell(fp);
    if (len < 0 || fseek(fp, 0, SEEK_SET) != 0) {
        fclose(fp);
        return tw_error_set(err, TW_ERR_IO, "%s: cannot determine size: %s", path,
                            strerror(errno));
    }
    if ((unsigned long)len > TW_MESH_MAX_FILE) {
        fclose(fp);
        return tw_error_set(err, TW_ERR_UNSUPPORTED, "%s: %ld bytes exceeds the %zu-byte limit",
                            path, len, TW_MESH_MAX_FILE);
    }
    buf = malloc((size_t)len + 1);
    if (!buf) {
        fclose(fp);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: cannot allocate %ld bytes", path, len);
    }
    size_t got = fread(buf, 1, (size_t)len, fp);
    int rerr = ferror(fp);
    fclose(fp);
    if (got != (size_t)len || rerr) {
        free(buf);
        return tw_error_set(err, TW_ERR_IO, "%s: short read (%zu of %ld bytes)", path, got, len);
    }
    buf[len] = '\0';
    tw_result r = tw_mesh_parse(path, buf, (size_t)len, TW_MESH_AUTO, out, err);
    free(buf);
    return r;
}
