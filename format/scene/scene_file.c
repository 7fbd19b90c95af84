/* scene_file.c — baked scene files on the container (triwave/scene.h): the writer the bake
 * uses and the validating, reference-counted reader the solver uses.  The layout and its
 * invariants are listed in scene_internal.h and docs/FORMAT.md ("Scene blocks"). */
#include <math.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "format/scene/scene_internal.h"
#include "triwave/container.h"
#include "triwave/scene.h"

/* ======================================================================================
 * Shared helpers
 * ====================================================================================== */

/* Fills the defaults; see header. */
void tw_scene_info_defaults(tw_scene_info *info)
{
    memset(info, 0, sizeof *info);
    info->size = sizeof *info;
    info->domain.kind = TW_DOMAIN_CUBE;
    info->domain.level = 5;
    strcpy(info->family_v, "haar");
    strcpy(info->family_rho, "haar");
    info->brdf.model = TW_BRDF_LAMBERT;
    info->brdf.albedo = 1.0;
    strcpy(info->brdf.spec, "lambert:1");
    info->up[1] = 1.0;
    info->eye[2] = 1.0;
    info->fov_deg = 45.0;
    info->rays_per_texel = 16;
    info->brdf_samples = 4;
    info->chunk_vertices = 1024;
    info->view_count = 1;
}

/* Returns the name of a keep mode ("all", "count", "energy"), or NULL. */
static const char *keep_mode_name(tw_keep_mode m)
{
    return m == TW_KEEP_ALL ? "all" : m == TW_KEEP_COUNT ? "count" : m == TW_KEEP_ENERGY ? "energy" : NULL;
}

/* Returns the number of domain faces for a kind (0 if unknown). */
static unsigned scene_faces(tw_domain_kind k)
{
    return k == TW_DOMAIN_CUBE ? 6u : k == TW_DOMAIN_OCTA ? 1u : 0u;
}

/* Returns faces·4^level for a domain (the size of the basis index space). */
static uint64_t scene_basis_size(tw_domain_kind k, unsigned level)
{
    return (uint64_t)scene_faces(k) << (2 * level);
}

/* Checks the settings of an info for consistency; TW_OK or INVALID_ARGUMENT naming the
 * field (`what` prefixes the message: a path or "writer"). */
static tw_result scene_info_check(const tw_scene_info *in, const char *what, tw_error *err)
{
    if (in->vertex_count < 1 || in->vertex_count > TW_SCENE_MAX_VERTICES)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: vertex_count %llu not in [1, %u]",
                            what, (unsigned long long)in->vertex_count, TW_SCENE_MAX_VERTICES);
    if (in->triangle_count > TW_SCENE_MAX_VERTICES)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: triangle_count %llu too large",
                            what, (unsigned long long)in->triangle_count);
    if (!scene_faces(in->domain.kind) || in->domain.level > TW_SCENE_MAX_LEVEL)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: domain kind %d level %u invalid "
                            "(cube/octa, level <= %d)", what, (int)in->domain.kind,
                            in->domain.level, TW_SCENE_MAX_LEVEL);
    if (in->reference_level != 0 &&
        (in->reference_level <= in->domain.level || in->reference_level > TW_SCENE_MAX_LEVEL))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: reference_level %u must be 0 or in "
                            "(%u, %d]", what, in->reference_level, in->domain.level,
                            TW_SCENE_MAX_LEVEL);
    if (!in->family_v[0] || !memchr(in->family_v, 0, sizeof in->family_v) || !in->family_rho[0] ||
        !memchr(in->family_rho, 0, sizeof in->family_rho))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: family names missing or too long", what);
    if (in->chunk_vertices < 1)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: chunk_vertices is 0", what);
    if (in->head_count > SCENE_MAX_HEAD)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: head_count %u > %u", what,
                            in->head_count, SCENE_MAX_HEAD);
    for (int s = 0; s < 2; s++) {
        const tw_keep_policy *k = &in->keep[s];
        if (!keep_mode_name(k->mode) || (k->mode == TW_KEEP_COUNT && k->count < 1) ||
            (k->mode == TW_KEEP_ENERGY && !(k->energy > 0.0 && k->energy <= 1.0)))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: keep policy of %s invalid "
                                "(mode %d, count %u, energy %g)", what, s ? "rho" : "v",
                                (int)k->mode, k->count, k->energy);
    }
    for (int a = 0; a < 3; a++)
        if (!isfinite(in->eye[a]) || !isfinite(in->target[a]) || !isfinite(in->up[a]))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: camera not finite", what);
    if (!(in->fov_deg > 0.0 && in->fov_deg < 180.0))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: fov %g not in (0, 180)", what,
                            in->fov_deg);
    if (!isfinite(in->ray_offset) || in->ray_offset < 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: ray_offset %g invalid", what,
                            in->ray_offset);
    tw_error e2;
    if (tw_brdf_validate(&in->brdf, &e2) != TW_OK)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: %s", what, e2.message);
    return TW_OK;
}

/* Checks one CSR chunk against the basis size: offsets, order, range, finiteness.  `what`
 * and `chunk` name it in messages; code is the result used on failure. */
static tw_result scene_coeffs_check(const tw_scene_coeffs *c, uint64_t basis, uint64_t nnz,
                                    const char *what, uint64_t chunk, tw_result code, tw_error *err)
{
    if (c->offsets[0] != 0 || c->offsets[c->vertex_count] != nnz)
        return tw_error_set(err, code, "%s: chunk %llu: offsets start at %llu and end at %llu, "
                            "want 0 and %llu", what, (unsigned long long)chunk,
                            (unsigned long long)c->offsets[0],
                            (unsigned long long)c->offsets[c->vertex_count], (unsigned long long)nnz);
    for (uint32_t r = 0; r < c->vertex_count; r++) {
        uint64_t a = c->offsets[r], b = c->offsets[r + 1];
        if (b < a || b > nnz)
            return tw_error_set(err, code, "%s: chunk %llu: offsets of row %u decrease (%llu > %llu)",
                                what, (unsigned long long)chunk, r, (unsigned long long)a,
                                (unsigned long long)b);
        for (uint64_t k = a; k < b; k++) {
            if (c->index[k] >= basis || (k > a && c->index[k] <= c->index[k - 1]))
                return tw_error_set(err, code, "%s: chunk %llu row %u: index %u out of range "
                                    "(< %llu) or not increasing", what, (unsigned long long)chunk,
                                    r, c->index[k], (unsigned long long)basis);
            if (!isfinite(c->value[k]))
                return tw_error_set(err, code, "%s: chunk %llu row %u: value at index %u is not "
                                    "finite", what, (unsigned long long)chunk, r, c->index[k]);
        }
    }
    return TW_OK;
}

/* ======================================================================================
 * Writer
 * ====================================================================================== */

struct tw_scene_writer {
    tw_container_writer *cw;   /* the container being written */
    tw_scene_info info;        /* settings (nnz counted here, camera = view 0) */
    tw_scene_view *views;      /* info.view_count cameras */
    uint32_t slots;            /* coefficient slots: 1 + view_count (scene_internal.h) */
    uint64_t *nnz;             /* coefficients stored per slot */
    float **kept;              /* kept energy per slot, vertex_count floats each */
    uint64_t next_vertex;      /* first vertex of the next chunk */
    uint64_t next_chunk;       /* number of the next chunk */
    int finished;              /* 1 after a successful finish */
    int failed;                /* 1 after an error: only destroy is allowed */
};

/* Checks one view: finite vectors, fov in (0, 180); TW_OK or `code` naming `what` and the
 * view number. */
static tw_result scene_view_check(const tw_scene_view *v, uint32_t k, const char *what,
                                  tw_result code, tw_error *err)
{
    for (int a = 0; a < 3; a++)
        if (!isfinite(v->eye[a]) || !isfinite(v->target[a]) || !isfinite(v->up[a]))
            return tw_error_set(err, code, "%s: view %u: eye, target or up not finite", what, k);
    if (!(v->fov_deg > 0.0 && v->fov_deg < 180.0))
        return tw_error_set(err, code, "%s: view %u: fov %g not in (0, 180)", what, k, v->fov_deg);
    return TW_OK;
}

/* Copies the camera fields of info into *v. */
static void scene_view_from_info(const tw_scene_info *in, tw_scene_view *v)
{
    memcpy(v->eye, in->eye, sizeof v->eye);
    memcpy(v->target, in->target, sizeof v->target);
    memcpy(v->up, in->up, sizeof v->up);
    v->fov_deg = in->fov_deg;
}

/* Copies *v into the camera fields of info. */
static void scene_view_to_info(const tw_scene_view *v, tw_scene_info *in)
{
    memcpy(in->eye, v->eye, sizeof in->eye);
    memcpy(in->target, v->target, sizeof in->target);
    memcpy(in->up, v->up, sizeof in->up);
    in->fov_deg = v->fov_deg;
}

/* Creates a single-view writer; see header. */
tw_result tw_scene_writer_create(const char *path, const tw_scene_info *info,
                                 const float *positions, const float *normals,
                                 const uint32_t *triangles, unsigned threads,
                                 tw_scene_writer **out, tw_error *err)
{
    tw_scene_view v;
    *out = NULL;
    if (!info) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: NULL argument");
    scene_view_from_info(info, &v);
    return tw_scene_writer_create_views(path, info, &v, 1, positions, normals, triangles,
                                        threads, out, err);
}

/* Allocates the per-view and per-slot arrays of w (info.view_count set); 0 or -1. */
static int scene_writer_alloc(tw_scene_writer *w)
{
    uint32_t n = w->info.view_count;
    w->slots = 1 + n;
    w->views = calloc(n, sizeof *w->views);
    w->nnz = calloc(w->slots, sizeof *w->nnz);
    w->kept = calloc(w->slots, sizeof *w->kept);
    if (!w->views || !w->nnz || !w->kept) return -1;
    for (uint32_t s = 0; s < w->slots; s++)
        if (!(w->kept[s] = malloc(w->info.vertex_count * sizeof(float)))) return -1;
    return 0;
}

/* Creates a writer of several views; see header. */
tw_result tw_scene_writer_create_views(const char *path, const tw_scene_info *info,
                                       const tw_scene_view *views, uint32_t view_count,
                                       const float *positions, const float *normals,
                                       const uint32_t *triangles, unsigned threads,
                                       tw_scene_writer **out, tw_error *err)
{
    *out = NULL;
    if (!path || !info || !views || !positions || !normals || (!triangles && info->triangle_count))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: NULL argument");
    if (info->size < offsetof(tw_scene_info, view_count))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: info.size %zu too small",
                            info->size);
    if (view_count < 1 || view_count > TW_SCENE_MAX_VIEWS)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: view count %u not in [1, %d]",
                            path, view_count, TW_SCENE_MAX_VIEWS);
    tw_result r;
    for (uint32_t k = 0; k < view_count; k++)
        if ((r = scene_view_check(&views[k], k, path, TW_ERR_INVALID_ARGUMENT, err))) return r;
    tw_scene_info in;
    memset(&in, 0, sizeof in);
    memcpy(&in, info, info->size < sizeof in ? info->size : sizeof in);
    in.size = sizeof in;
    in.view_count = view_count;
    scene_view_to_info(&views[0], &in);
    in.nnz[0] = in.nnz[1] = 0;
    r = scene_info_check(&in, path, err);
    if (r != TW_OK) return r;
    uint64_t nv = in.vertex_count, nt = in.triangle_count;
    for (uint64_t i = 0; i < 3 * nv; i++)
        if (!isfinite(positions[i]) || !isfinite(normals[i]))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: vertex %llu has a non-finite "
                                "position or normal", path, (unsigned long long)(i / 3));
    for (uint64_t i = 0; i < 3 * nt; i++)
        if (triangles[i] >= nv)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: triangle %llu names vertex %u "
                                "of %llu", path, (unsigned long long)(i / 3), triangles[i],
                                (unsigned long long)nv);
    tw_scene_writer *w = calloc(1, sizeof *w);
    if (!w) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "scene writer: out of memory");
    w->info = in;
    if (scene_writer_alloc(w)) {
        tw_scene_writer_destroy(w);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "scene writer: out of memory");
    }
    memcpy(w->views, views, view_count * sizeof *views);
    tw_container_write_options opt;
    memset(&opt, 0, sizeof opt);
    opt.size = sizeof opt;
    opt.file_kind = TW_FILE_SCENE;
    opt.threads = threads;
    r = tw_container_writer_create(path, &opt, &w->cw, err);
    if (r == TW_OK)
        r = tw_container_writer_add_block(w->cw, SCENE_BLK_POSITIONS, 0, TW_ELEM_F32, 3 * nv,
                                          positions, TW_HINT_FLOAT, err);
    if (r == TW_OK)
        r = tw_container_writer_add_block(w->cw, SCENE_BLK_NORMALS, 0, TW_ELEM_F32, 3 * nv,
                                          normals, TW_HINT_FLOAT, err);
    if (r == TW_OK)
        r = tw_container_writer_add_block(w->cw, SCENE_BLK_TRIANGLES, 0, TW_ELEM_U32, 3 * nt,
                                          triangles, TW_HINT_NONE, err);
    if (r != TW_OK) {
        tw_scene_writer_destroy(w);
        return r;
    }
    *out = w;
    return TW_OK;
}

/* Adds the next chunk of a single-view writer; see header. */
tw_result tw_scene_writer_add_chunk(tw_scene_writer *w, const tw_scene_coeffs *v,
                                    const tw_scene_coeffs *rho, const float *kept_v,
                                    const float *kept_rho, const uint8_t *reference,
                                    tw_error *err)
{
    if (w && w->info.view_count != 1)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: %u views: use "
                            "tw_scene_writer_add_chunk_views", w->info.view_count);
    return tw_scene_writer_add_chunk_views(w, v, rho, kept_v, &kept_rho, reference, err);
}

/* Checks slot s of the next chunk (its CSR c and kept energies) before anything is written;
 * n rows. */
static tw_result scene_writer_check_slot(const tw_scene_writer *w, uint32_t s,
                                         const tw_scene_coeffs *c, const float *kept, uint32_t n,
                                         tw_error *err)
{
    uint64_t basis = scene_basis_size(w->info.domain.kind, w->info.domain.level);
    if (!c || !kept || c->first_vertex != w->next_vertex || c->vertex_count != n || !c->offsets)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: chunk %llu must "
                            "cover vertices %llu..%llu", (unsigned long long)w->next_chunk,
                            (unsigned long long)w->next_vertex,
                            (unsigned long long)(w->next_vertex + n - 1));
    uint64_t nnz = c->offsets[n];
    if (nnz && (!c->index || !c->value))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: NULL arrays");
    char what[64];
    if (s == 0) snprintf(what, sizeof what, "scene writer v");
    else snprintf(what, sizeof what, "scene writer rho of view %u", s - 1);
    tw_result r = scene_coeffs_check(c, basis, nnz, what, w->next_chunk, TW_ERR_INVALID_ARGUMENT,
                                     err);
    if (r != TW_OK) return r;
    for (uint32_t i = 0; i < n; i++)
        if (!(kept[i] >= 0.0f && kept[i] <= 1.0f))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: kept energy %g of vertex %llu "
                                "not in [0, 1]", what, kept[i],
                                (unsigned long long)(w->next_vertex + i));
    return TW_OK;
}

/* Writes the head blocks (key) of chunk c: each row's first head_count entries in the keep
 * order, in index order (scene_internal.h, invariant 3). */
static tw_result scene_writer_add_head(tw_scene_writer *w, const tw_scene_coeffs *c,
                                       uint64_t key, tw_error *err)
{
    uint32_t n = c->vertex_count;
    size_t widest = 0, cap = 0;
    for (uint32_t i = 0; i < n; i++) {
        size_t m = (size_t)(c->offsets[i + 1] - c->offsets[i]);
        widest = m > widest ? m : widest;
        cap += m < w->info.head_count ? m : w->info.head_count;
    }
    uint64_t *off = malloc(((size_t)n + 1) * sizeof *off);
    uint32_t *idx = malloc((cap ? cap : 1) * sizeof *idx);
    float *val = malloc((cap ? cap : 1) * sizeof *val), *scratch = malloc((widest ? widest : 1) * 4);
    tw_result r = TW_OK;
    if (!off || !idx || !val || !scratch) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "scene writer: out of memory for a head");
    } else {
        off[0] = 0;
        for (uint32_t i = 0; i < n; i++) {
            size_t a = (size_t)c->offsets[i];
            off[i + 1] = off[i] + tw_scene_cut_row(c->index + a, c->value + a,
                                                   (size_t)(c->offsets[i + 1] - a),
                                                   w->info.head_count, scratch, idx + off[i],
                                                   val + off[i]);
        }
        r = tw_container_writer_add_block(w->cw, SCENE_BLK_HEAD_OFFSETS, key, TW_ELEM_U64,
                                          (uint64_t)n + 1, off, TW_HINT_SORTED, err);
        if (r == TW_OK)
            r = tw_container_writer_add_block(w->cw, SCENE_BLK_HEAD_INDEX, key, TW_ELEM_U32,
                                              off[n], idx, TW_HINT_SORTED, err);
        if (r == TW_OK)
            r = tw_container_writer_add_block(w->cw, SCENE_BLK_HEAD_VALUE, key, TW_ELEM_F32,
                                              off[n], val, TW_HINT_FLOAT, err);
    }
    free(off), free(idx), free(val), free(scratch);
    return r;
}

/* Adds the next chunk of any view count; see header. */
tw_result tw_scene_writer_add_chunk_views(tw_scene_writer *w, const tw_scene_coeffs *v,
                                          const tw_scene_coeffs *rho, const float *kept_v,
                                          const float *const *kept_rho,
                                          const uint8_t *reference, tw_error *err)
{
    if (!w || w->failed || w->finished)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: not accepting chunks");
    const tw_scene_info *in = &w->info;
    uint64_t left = in->vertex_count - w->next_vertex;
    uint32_t n = left < in->chunk_vertices ? (uint32_t)left : in->chunk_vertices;
    tw_result r;
    if (n == 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: all vertices added");
    if (!rho || !kept_rho)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: NULL rho");
    for (uint32_t s = 0; s < w->slots; s++) {
        r = scene_writer_check_slot(w, s, s ? &rho[s - 1] : v, s ? kept_rho[s - 1] : kept_v, n,
                                    err);
        if (r != TW_OK) return r;
    }
    if ((in->reference_level != 0) != (reference != NULL))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: reference visibility %s",
                            reference ? "given but reference_level is 0" : "missing");
    for (uint32_t s = 0; s < w->slots; s++) {
        const tw_scene_coeffs *c = s ? &rho[s - 1] : v;
        uint64_t key = SCENE_SLOT_KEY(s, w->next_chunk), nnz = c->offsets[n];
        if (in->head_count && (r = scene_writer_add_head(w, c, key, err)) != TW_OK) {
            w->failed = 1;
            return r;
        }
        r = tw_container_writer_add_block(w->cw, SCENE_BLK_OFFSETS, key, TW_ELEM_U64,
                                          (uint64_t)n + 1, c->offsets, TW_HINT_SORTED, err);
        if (r == TW_OK)
            r = tw_container_writer_add_block(w->cw, SCENE_BLK_INDEX, key, TW_ELEM_U32, nnz,
                                              c->index, TW_HINT_SORTED, err);
        if (r == TW_OK)
            r = tw_container_writer_add_block(w->cw, SCENE_BLK_VALUE, key, TW_ELEM_F32, nnz,
                                              c->value, TW_HINT_FLOAT, err);
        if (r != TW_OK) {
            w->failed = 1;
            return r;
        }
        w->nnz[s] += nnz;
        memcpy(w->kept[s] + w->next_vertex, s ? kept_rho[s - 1] : kept_v, n * sizeof(float));
    }
    if (reference) {
        uint64_t texels = scene_basis_size(in->domain.kind, in->reference_level);
        r = tw_container_writer_add_block(w->cw, SCENE_BLK_REFERENCE, w->next_chunk, TW_ELEM_U8,
                                          texels * n, reference, TW_HINT_NONE, err);
        if (r != TW_OK) {
            w->failed = 1;
            return r;
        }
    }
    w->next_vertex += n;
    w->next_chunk++;
    return TW_OK;
}

/* Writes the metadata of minor 1 (view count, 10 f64 per view) and minor 2 (head count);
 * returns the first error. */
static tw_result scene_write_views_meta(tw_scene_writer *w, tw_error *err)
{
    uint32_t n = w->info.view_count;
    double *a = malloc((size_t)n * 10 * sizeof *a);
    if (!a) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "scene writer: out of memory");
    for (uint32_t k = 0; k < n; k++) {
        const tw_scene_view *v = &w->views[k];
        double *d = a + 10 * (size_t)k;
        for (int i = 0; i < 3; i++) {
            d[i] = v->eye[i];
            d[3 + i] = v->target[i];
            d[6 + i] = v->up[i];
        }
        d[9] = v->fov_deg;
    }
    tw_result r = tw_container_writer_set_i64(w->cw, "scene.format_minor", TW_SCENE_FORMAT_MINOR,
                                              err);
    if (r == TW_OK) r = tw_container_writer_set_i64(w->cw, "scene.view_count", n, err);
    if (r == TW_OK)
        r = tw_container_writer_set_i64(w->cw, "scene.head_count", w->info.head_count, err);
    if (r == TW_OK)
        r = tw_container_writer_set_f64_array(w->cw, "scene.views", a, (size_t)n * 10, err);
    free(a);
    return r;
}

/* Writes all metadata entries of the writer's info; returns the first error. */
static tw_result scene_write_meta(tw_scene_writer *w, tw_error *err)
{
    const tw_scene_info *in = &w->info;
    tw_container_writer *c = w->cw;
    const tw_brdf *b = &in->brdf;
    double brdf_params[16] = {b->albedo,    b->exponent,  b->alpha,   b->f0,
                              b->abc_kd[0], b->abc_kd[1], b->abc_kd[2], b->abc_a[0],
                              b->abc_a[1],  b->abc_a[2],  b->abc_b,   b->abc_c,
                              b->abc_ior,   b->channel_weight[0], b->channel_weight[1],
                              b->channel_weight[2]};
    double camera[10] = {in->eye[0], in->eye[1], in->eye[2], in->target[0], in->target[1],
                         in->target[2], in->up[0], in->up[1], in->up[2], in->fov_deg};
    int64_t seed;
    memcpy(&seed, &in->seed, sizeof seed);
    tw_result r = TW_OK;
#define META(call) do { if (r == TW_OK) r = (call); } while (0)
    META(tw_container_writer_set_i64(c, "scene.format", TW_SCENE_FORMAT, err));
    META(tw_container_writer_set_i64(c, "scene.vertex_count", (int64_t)in->vertex_count, err));
    META(tw_container_writer_set_i64(c, "scene.triangle_count", (int64_t)in->triangle_count, err));
    META(tw_container_writer_set_string(c, "scene.domain", tw_domain_kind_name(in->domain.kind), err));
    META(tw_container_writer_set_i64(c, "scene.level", in->domain.level, err));
    META(tw_container_writer_set_string(c, "scene.family_v", in->family_v, err));
    META(tw_container_writer_set_string(c, "scene.family_rho", in->family_rho, err));
    META(tw_container_writer_set_string(c, "scene.brdf.model", tw_brdf_model_name(b->model), err));
    META(tw_container_writer_set_string(c, "scene.brdf.spec", b->spec, err));
    META(tw_container_writer_set_string(c, "scene.brdf.material", b->material, err));
    META(tw_container_writer_set_f64_array(c, "scene.brdf.params", brdf_params, 16, err));
    META(tw_container_writer_set_f64_array(c, "scene.camera", camera, 10, err));
    META(tw_container_writer_set_string(c, "scene.keep_v.mode", keep_mode_name(in->keep[0].mode), err));
    META(tw_container_writer_set_i64(c, "scene.keep_v.count", in->keep[0].count, err));
    META(tw_container_writer_set_f64(c, "scene.keep_v.energy", in->keep[0].energy, err));
    META(tw_container_writer_set_string(c, "scene.keep_rho.mode", keep_mode_name(in->keep[1].mode), err));
    META(tw_container_writer_set_i64(c, "scene.keep_rho.count", in->keep[1].count, err));
    META(tw_container_writer_set_f64(c, "scene.keep_rho.energy", in->keep[1].energy, err));
    META(tw_container_writer_set_i64(c, "scene.rays_per_texel", in->rays_per_texel, err));
    META(tw_container_writer_set_i64(c, "scene.brdf_samples", in->brdf_samples, err));
    META(tw_container_writer_set_f64(c, "scene.ray_offset", in->ray_offset, err));
    META(tw_container_writer_set_i64(c, "scene.seed", seed, err));
    META(tw_container_writer_set_i64(c, "scene.reference_level", in->reference_level, err));
    META(tw_container_writer_set_i64(c, "scene.chunk_vertices", in->chunk_vertices, err));
    META(tw_container_writer_set_i64(c, "scene.nnz_v", (int64_t)in->nnz[0], err));
    META(tw_container_writer_set_i64(c, "scene.nnz_rho", (int64_t)in->nnz[1], err));
    META(tw_container_writer_set_string(c, "scene.source", in->source, err));
#undef META
    return r;
}

/* Finishes the file; see header. */
tw_result tw_scene_writer_finish(tw_scene_writer *w, tw_error *err)
{
    if (!w || w->failed || w->finished)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: cannot finish");
    if (w->next_vertex != w->info.vertex_count)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene writer: %llu of %llu vertices "
                            "added", (unsigned long long)w->next_vertex,
                            (unsigned long long)w->info.vertex_count);
    tw_result r = TW_OK;
    for (uint32_t s = 0; s < w->slots && r == TW_OK; s++)
        r = tw_container_writer_add_block(w->cw, SCENE_BLK_KEPT, (uint64_t)s, TW_ELEM_F32,
                                          w->info.vertex_count, w->kept[s], TW_HINT_FLOAT, err);
    w->info.nnz[0] = w->nnz[0];
    w->info.nnz[1] = w->nnz[1];
    if (r == TW_OK) r = scene_write_meta(w, err);
    if (r == TW_OK) r = scene_write_views_meta(w, err);
    if (r == TW_OK) r = tw_container_writer_finish(w->cw, err);
    if (r != TW_OK) {
        w->failed = 1;
        return r;
    }
    w->finished = 1;
    return TW_OK;
}

/* Frees a writer; see header. */
void tw_scene_writer_destroy(tw_scene_writer *w)
{
    if (!w) return;
    tw_container_writer_destroy(w->cw);
    for (uint32_t s = 0; w->kept && s < w->slots; s++) free(w->kept[s]);
    free(w->kept);
    free(w->nnz);
    free(w->views);
    free(w);
}

/* ======================================================================================
 * Reader
 * ====================================================================================== */

struct tw_scene {
    atomic_int refs;            /* references held */
    tw_container *c;            /* the mapped container */
    tw_scene_info info;         /* settings from the metadata */
    uint64_t chunks;            /* vertex chunks */
    const float *positions;     /* 3V */
    const float *normals;       /* 3V */
    const uint32_t *triangles;  /* 3T */
    tw_scene_view *views;       /* info.view_count cameras */
    uint32_t slots;             /* coefficient slots: 1 + view_count (scene_internal.h) */
    const float **kept;         /* kept energy per slot, V floats each */
    void **kept_owned;          /* decoded copies behind kept (or NULL), per slot */
    void *owned[3];             /* decoded copies behind positions, normals, triangles */
    atomic_uchar *loaded;       /* slots × chunks flags: coefficient chunk decoded once */
    atomic_uint_fast64_t chunks_read, chunk_loads, reference_loads; /* tw_scene_stats */
    atomic_uint_fast64_t bytes_read, decode_ns;                     /* tw_scene_stats */
};

/* Adds the stored bytes of block idx and the nanoseconds since t0 to the stats of s. */
static void scene_account(tw_scene *s, size_t idx, uint64_t t0)
{
    tw_container_block_info bi;
    if (tw_container_block_info_at(s->c, idx, &bi) == TW_OK)
        atomic_fetch_add(&s->bytes_read, bi.stored_size);
    atomic_fetch_add(&s->decode_ns, tw_now_ns() - t0);
}

/* tw_container_block_read of block idx, counted in the stats of s. */
static tw_result scene_block_read(tw_scene *s, size_t idx, void *dst, size_t n, tw_error *err)
{
    uint64_t t0 = tw_now_ns();
    tw_result r = tw_container_block_read(s->c, idx, dst, n, err);
    scene_account(s, idx, t0);
    return r;
}

/* Loads block (kind, key) of s's container and checks its element type and count; on
 * success *data points to it (borrowed from the map or decoded into *owned). */
static tw_result scene_load_block(tw_scene *s, uint16_t kind, uint64_t key, tw_elem_type elem,
                                  uint64_t count, const void **data, void **owned, tw_error *err)
{
    tw_container *c = s->c;
    size_t idx;
    tw_container_block_info bi;
    *data = NULL;
    *owned = NULL;
    if (tw_container_find(c, kind, key, &idx) != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: scene block 0x%04x/%llu missing",
                            tw_container_path(c), kind, (unsigned long long)key);
    tw_container_block_info_at(c, idx, &bi);
    if (bi.elem != elem || bi.count != count)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: scene block 0x%04x/%llu has %llu %s, want "
                            "%llu %s", tw_container_path(c), kind, (unsigned long long)key,
                            (unsigned long long)bi.count, tw_elem_type_name(bi.elem),
                            (unsigned long long)count, tw_elem_type_name(elem));
    if (count == 0) return TW_OK;
    uint64_t t0 = tw_now_ns();
    tw_result r = tw_container_block_load(c, idx, data, owned, err);
    scene_account(s, idx, t0);
    return r;
}

/* Reads an i64 metadata entry in [lo, hi] into *v; CORRUPT naming the key otherwise. */
static tw_result meta_i64(tw_container *c, const char *key, int64_t lo, int64_t hi, int64_t *v,
                          tw_error *err)
{
    tw_result r = tw_container_meta_i64(c, key, v, err);
    if (r == TW_ERR_NOT_FOUND)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata %s missing", tw_container_path(c), key);
    if (r != TW_OK) return r;
    if (*v < lo || *v > hi)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata %s = %lld not in [%lld, %lld]",
                            tw_container_path(c), key, (long long)*v, (long long)lo, (long long)hi);
    return TW_OK;
}

/* Reads a string metadata entry of fewer than cap bytes into dst. */
static tw_result meta_str(tw_container *c, const char *key, char *dst, size_t cap, tw_error *err)
{
    const char *s;
    tw_result r = tw_container_meta_string(c, key, &s, err);
    if (r == TW_ERR_NOT_FOUND)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata %s missing", tw_container_path(c), key);
    if (r != TW_OK) return r;
    if (strlen(s) >= cap)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata %s longer than %zu bytes",
                            tw_container_path(c), key, cap - 1);
    strcpy(dst, s);
    return TW_OK;
}

/* Reads an f64 metadata entry (finite) into *v. */
static tw_result meta_f64(tw_container *c, const char *key, double *v, tw_error *err)
{
    tw_result r = tw_container_meta_f64(c, key, v, err);
    if (r == TW_ERR_NOT_FOUND)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata %s missing", tw_container_path(c), key);
    if (r == TW_OK && !isfinite(*v))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata %s is not finite",
                            tw_container_path(c), key);
    return r;
}

/* Reads an f64 array metadata entry of exactly n values into dst. */
static tw_result meta_f64s(tw_container *c, const char *key, double *dst, size_t n, tw_error *err)
{
    const double *v;
    size_t got;
    tw_result r = tw_container_meta_f64_array(c, key, &v, &got, err);
    if (r == TW_ERR_NOT_FOUND)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata %s missing", tw_container_path(c), key);
    if (r != TW_OK) return r;
    if (got != n)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata %s has %zu values, want %zu",
                            tw_container_path(c), key, got, n);
    memcpy(dst, v, n * sizeof *dst);
    return TW_OK;
}

/* Parses a keep mode name; returns 0 and sets *m, or -1. */
static int keep_mode_parse(const char *s, tw_keep_mode *m)
{
    for (int k = 0; k <= 2; k++)
        if (!strcmp(s, keep_mode_name((tw_keep_mode)k))) {
            *m = (tw_keep_mode)k;
            return 0;
        }
    return -1;
}

/* Fills s->info from the metadata, checking every field. */
static tw_result scene_read_meta(tw_scene *s, tw_error *err)
{
    tw_container *c = s->c;
    tw_scene_info *in = &s->info;
    const char *path = tw_container_path(c);
    char word[64];
    int64_t v;
    double bp[16], cam[10];
    tw_result r;
    tw_scene_info_defaults(in);
    if ((r = meta_i64(c, "scene.format", TW_SCENE_FORMAT, TW_SCENE_FORMAT, &v, err))) return r;
    if ((r = meta_i64(c, "scene.vertex_count", 1, TW_SCENE_MAX_VERTICES, &v, err))) return r;
    in->vertex_count = (uint64_t)v;
    if ((r = meta_i64(c, "scene.triangle_count", 0, TW_SCENE_MAX_VERTICES, &v, err))) return r;
    in->triangle_count = (uint64_t)v;
    if ((r = meta_str(c, "scene.domain", word, sizeof word, err))) return r;
    if (!strcmp(word, "cube")) in->domain.kind = TW_DOMAIN_CUBE;
    else if (!strcmp(word, "octa")) in->domain.kind = TW_DOMAIN_OCTA;
    else return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata scene.domain = '%s'", path, word);
    if ((r = meta_i64(c, "scene.level", 0, TW_SCENE_MAX_LEVEL, &v, err))) return r;
    in->domain.level = (unsigned)v;
    if ((r = meta_str(c, "scene.family_v", in->family_v, sizeof in->family_v, err))) return r;
    if ((r = meta_str(c, "scene.family_rho", in->family_rho, sizeof in->family_rho, err))) return r;
    if ((r = meta_str(c, "scene.brdf.model", word, sizeof word, err))) return r;
    in->brdf.model = (tw_brdf_model)0;
    for (int m = TW_BRDF_LAMBERT; m <= TW_BRDF_MERL_ABC; m++)
        if (!strcmp(word, tw_brdf_model_name((tw_brdf_model)m))) in->brdf.model = (tw_brdf_model)m;
    if (!in->brdf.model)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata scene.brdf.model = '%s'", path, word);
    if ((r = meta_str(c, "scene.brdf.spec", in->brdf.spec, sizeof in->brdf.spec, err))) return r;
    if ((r = meta_str(c, "scene.brdf.material", in->brdf.material, sizeof in->brdf.material, err)))
        return r;
    if ((r = meta_f64s(c, "scene.brdf.params", bp, 16, err))) return r;
    in->brdf.albedo = bp[0], in->brdf.exponent = bp[1], in->brdf.alpha = bp[2], in->brdf.f0 = bp[3];
    for (int k = 0; k < 3; k++) {
        in->brdf.abc_kd[k] = bp[4 + k];
        in->brdf.abc_a[k] = bp[7 + k];
        in->brdf.channel_weight[k] = bp[13 + k];
    }
    in->brdf.abc_b = bp[10], in->brdf.abc_c = bp[11], in->brdf.abc_ior = bp[12];
    if ((r = meta_f64s(c, "scene.camera", cam, 10, err))) return r;
    for (int k = 0; k < 3; k++) {
        in->eye[k] = cam[k];
        in->target[k] = cam[3 + k];
        in->up[k] = cam[6 + k];
    }
    in->fov_deg = cam[9];
    static const char *keep_keys[2][3] = {
        {"scene.keep_v.mode", "scene.keep_v.count", "scene.keep_v.energy"},
        {"scene.keep_rho.mode", "scene.keep_rho.count", "scene.keep_rho.energy"}};
    for (int k = 0; k < 2; k++) {
        if ((r = meta_str(c, keep_keys[k][0], word, sizeof word, err))) return r;
        if (keep_mode_parse(word, &in->keep[k].mode))
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata %s = '%s'", path,
                                keep_keys[k][0], word);
        if ((r = meta_i64(c, keep_keys[k][1], 0, UINT32_MAX, &v, err))) return r;
        in->keep[k].count = (uint32_t)v;
        if ((r = meta_f64(c, keep_keys[k][2], &in->keep[k].energy, err))) return r;
    }
    if ((r = meta_i64(c, "scene.rays_per_texel", 0, UINT32_MAX, &v, err))) return r;
    in->rays_per_texel = (uint32_t)v;
    if ((r = meta_i64(c, "scene.brdf_samples", 0, UINT32_MAX, &v, err))) return r;
    in->brdf_samples = (uint32_t)v;
    if ((r = meta_f64(c, "scene.ray_offset", &in->ray_offset, err))) return r;
    if ((r = meta_i64(c, "scene.seed", INT64_MIN, INT64_MAX, &v, err))) return r;
    memcpy(&in->seed, &v, sizeof v);
    if ((r = meta_i64(c, "scene.reference_level", 0, TW_SCENE_MAX_LEVEL, &v, err))) return r;
    in->reference_level = (unsigned)v;
    if ((r = meta_i64(c, "scene.chunk_vertices", 1, UINT32_MAX, &v, err))) return r;
    in->chunk_vertices = (uint32_t)v;
    if ((r = meta_i64(c, "scene.nnz_v", 0, INT64_MAX, &v, err))) return r;
    in->nnz[0] = (uint64_t)v;
    if ((r = meta_i64(c, "scene.nnz_rho", 0, INT64_MAX, &v, err))) return r;
    in->nnz[1] = (uint64_t)v;
    if ((r = meta_str(c, "scene.source", in->source, sizeof in->source, err))) return r;
    tw_error e2;
    if (scene_info_check(in, path, &e2) != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s", e2.message);
    return TW_OK;
}

/* Reads the views (minor >= 1: scene.view_count and scene.views; minor 0: the one view of
 * scene.camera) into s->views and s->info.view_count, checking each, and the head count
 * (minor >= 2, else 0) into s->info.head_count. */
static tw_result scene_read_views(tw_scene *s, tw_error *err)
{
    tw_container *c = s->c;
    const char *path = tw_container_path(c);
    int64_t minor = 0, n = 1;
    tw_result r = tw_container_meta_i64(c, "scene.format_minor", &minor, err);
    if (r == TW_ERR_NOT_FOUND) minor = 0;
    else if (r != TW_OK) return r;
    if (minor < 0)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata scene.format_minor = %lld is "
                            "negative", path, (long long)minor);
    if (minor >= 1 && (r = meta_i64(c, "scene.view_count", 1, TW_SCENE_MAX_VIEWS, &n, err)))
        return r;
    int64_t head = 0;
    if (minor >= 2 && (r = meta_i64(c, "scene.head_count", 0, SCENE_MAX_HEAD, &head, err)))
        return r;
    s->info.head_count = (uint32_t)head;
    s->info.view_count = (uint32_t)n;
    s->slots = 1 + (uint32_t)n;
    s->views = calloc((size_t)n, sizeof *s->views);
    double *a = malloc((size_t)n * 10 * sizeof *a);
    if (!s->views || !a) {
        free(a);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory for %lld views", path,
                            (long long)n);
    }
    if (minor == 0) scene_view_from_info(&s->info, &s->views[0]);
    else if ((r = meta_f64s(c, "scene.views", a, (size_t)n * 10, err)) != TW_OK) {
        free(a);
        return r;
    } else
        for (uint32_t k = 0; k < (uint32_t)n; k++) {
            const double *d = a + 10 * (size_t)k;
            tw_scene_view *v = &s->views[k];
            memcpy(v->eye, d, 3 * sizeof *d);
            memcpy(v->target, d + 3, 3 * sizeof *d);
            memcpy(v->up, d + 6, 3 * sizeof *d);
            v->fov_deg = d[9];
        }
    free(a);
    char what[600];
    snprintf(what, sizeof what, "%s: metadata scene.views", path);
    for (uint32_t k = 0; k < (uint32_t)n; k++)
        if ((r = scene_view_check(&s->views[k], k, what, TW_ERR_CORRUPT, err))) return r;
    tw_scene_view v0;
    scene_view_from_info(&s->info, &v0);
    const tw_scene_view *w0 = &s->views[0];
    for (int i = 0; i < 3; i++)
        if (v0.eye[i] != w0->eye[i] || v0.target[i] != w0->target[i] || v0.up[i] != w0->up[i] ||
            v0.fov_deg != w0->fov_deg)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata scene.views: view 0 differs "
                                "from scene.camera", path);
    return TW_OK;
}

/* Writes a name of coefficient slot `slot` ("V", "rho of view K") into buf. */
static void scene_slot_name(uint32_t slot, char *buf, size_t n)
{
    if (slot == 0) snprintf(buf, n, "V");
    else snprintf(buf, n, "rho of view %u", slot - 1);
}

/* Loads the kept energies of every slot and checks that every slot has the three blocks of
 * every chunk, and the three head blocks when the file has heads (invariant 3 of
 * scene_internal.h). */
static tw_result scene_open_slots(tw_scene *s, tw_error *err)
{
    const char *path = tw_container_path(s->c);
    uint64_t nv = s->info.vertex_count;
    char name[48];
    s->kept = calloc(s->slots, sizeof *s->kept);
    s->kept_owned = calloc(s->slots, sizeof *s->kept_owned);
    s->loaded = calloc((size_t)(s->slots * s->chunks), sizeof *s->loaded);
    if (!s->kept || !s->kept_owned || !s->loaded)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", path);
    for (uint32_t k = 0; k < s->slots; k++) {
        const void *p;
        tw_result r = scene_load_block(s, SCENE_BLK_KEPT, k, TW_ELEM_F32, nv, &p,
                                       &s->kept_owned[k], err);
        if (r != TW_OK) return r;
        s->kept[k] = p;
        for (uint64_t i = 0; i < nv; i++)
            if (!(s->kept[k][i] >= 0.0f && s->kept[k][i] <= 1.0f)) {
                scene_slot_name(k, name, sizeof name);
                return tw_error_set(err, TW_ERR_CORRUPT, "%s: kept energy of %s, vertex %llu = "
                                    "%g", path, name, (unsigned long long)i, s->kept[k][i]);
            }
    }
    static const uint16_t kinds[6] = {SCENE_BLK_OFFSETS, SCENE_BLK_INDEX, SCENE_BLK_VALUE,
                                      SCENE_BLK_HEAD_OFFSETS, SCENE_BLK_HEAD_INDEX,
                                      SCENE_BLK_HEAD_VALUE};
    for (uint32_t k = 0; k < s->slots; k++)
        for (uint64_t ch = 0; ch < s->chunks; ch++)
            for (int b = 0; b < (s->info.head_count ? 6 : 3); b++) {
                size_t idx;
                if (tw_container_find(s->c, kinds[b], SCENE_SLOT_KEY(k, ch), &idx) != TW_OK) {
                    scene_slot_name(k, name, sizeof name);
                    return tw_error_set(err, TW_ERR_CORRUPT, "%s: chunk %llu of %s: block "
                                        "0x%04x missing", path, (unsigned long long)ch, name,
                                        kinds[b]);
                }
            }
    return TW_OK;
}

/* Opens a scene; see header. */
tw_result tw_scene_open(const char *path, tw_scene **out, tw_error *err)
{
    *out = NULL;
    tw_scene *s = calloc(1, sizeof *s);
    if (!s) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", path);
    atomic_init(&s->refs, 1);
    atomic_init(&s->chunks_read, 0);
    atomic_init(&s->chunk_loads, 0);
    atomic_init(&s->reference_loads, 0);
    atomic_init(&s->bytes_read, 0);
    atomic_init(&s->decode_ns, 0);
    tw_result r = tw_container_open(path, NULL, &s->c, err);
    if (r != TW_OK) {
        free(s);
        return r;
    }
    if (tw_container_file_kind(s->c) != TW_FILE_SCENE) {
        r = tw_error_set(err, TW_ERR_CORRUPT, "%s: not a scene file (file kind %u)", path,
                         tw_container_file_kind(s->c));
        goto fail;
    }
    if ((r = scene_read_meta(s, err)) != TW_OK) goto fail;
    if ((r = scene_read_views(s, err)) != TW_OK) goto fail;
    uint64_t nv = s->info.vertex_count, nt = s->info.triangle_count;
    const void *p;
    if ((r = scene_load_block(s, SCENE_BLK_POSITIONS, 0, TW_ELEM_F32, 3 * nv, &p, &s->owned[0], err)))
        goto fail;
    s->positions = p;
    if ((r = scene_load_block(s, SCENE_BLK_NORMALS, 0, TW_ELEM_F32, 3 * nv, &p, &s->owned[1], err)))
        goto fail;
    s->normals = p;
    if ((r = scene_load_block(s, SCENE_BLK_TRIANGLES, 0, TW_ELEM_U32, 3 * nt, &p, &s->owned[2], err)))
        goto fail;
    s->triangles = p;
    for (uint64_t i = 0; i < 3 * nv; i++)
        if (!isfinite(s->positions[i]) || !isfinite(s->normals[i])) {
            r = tw_error_set(err, TW_ERR_CORRUPT, "%s: vertex %llu: position or normal not finite",
                             path, (unsigned long long)(i / 3));
            goto fail;
        }
    for (uint64_t i = 0; i < 3 * nt; i++)
        if (s->triangles[i] >= nv) {
            r = tw_error_set(err, TW_ERR_CORRUPT, "%s: triangle %llu names vertex %u of %llu",
                             path, (unsigned long long)(i / 3), s->triangles[i],
                             (unsigned long long)nv);
            goto fail;
        }
    s->chunks = (nv + s->info.chunk_vertices - 1) / s->info.chunk_vertices;
    if ((r = scene_open_slots(s, err)) != TW_OK) goto fail;
    *out = s;
    return TW_OK;
fail:
    tw_scene_release(s);
    return r;
}

/* Adds a reference; see header. */
tw_scene *tw_scene_retain(tw_scene *s)
{
    if (s) atomic_fetch_add(&s->refs, 1);
    return s;
}

/* Drops a reference; see header. */
void tw_scene_release(tw_scene *s)
{
    if (!s || atomic_fetch_sub(&s->refs, 1) != 1) return;
    for (int k = 0; k < 3; k++) free(s->owned[k]);
    for (uint32_t k = 0; s->kept_owned && k < s->slots; k++) free(s->kept_owned[k]);
    free(s->kept_owned);
    free(s->kept);
    free(s->loaded);
    free(s->views);
    tw_container_release(s->c);
    free(s);
}

/* Copies the info; see header. */
tw_result tw_scene_get_info(const tw_scene *s, tw_scene_info *info)
{
    if (!s || !info || info->size < offsetof(tw_scene_info, view_count))
        return TW_ERR_INVALID_ARGUMENT;
    size_t n = info->size < sizeof s->info ? info->size : sizeof s->info;
    memcpy(info, &s->info, n);
    info->size = n;
    return TW_OK;
}

/* Returns the view count; see header. */
uint32_t tw_scene_view_count(const tw_scene *s) { return s->info.view_count; }

/* Copies one view; see header. */
tw_result tw_scene_get_view(const tw_scene *s, uint32_t view, tw_scene_view *out, tw_error *err)
{
    if (!s || !out) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene: NULL argument");
    if (view >= s->info.view_count)
        return tw_error_set(err, TW_ERR_RANGE, "%s: view %u of %u views",
                            tw_container_path(s->c), view, s->info.view_count);
    *out = s->views[view];
    return TW_OK;
}

/* Returns the kept energies of ρ̃ of one view; see header. */
const float *tw_scene_kept_energy_rho(const tw_scene *s, uint32_t view)
{
    return s && view < s->info.view_count ? s->kept[1 + view] : NULL;
}

/* Borrowed array getters; see header. */
const float *tw_scene_positions(const tw_scene *s) { return s->positions; }
const float *tw_scene_normals(const tw_scene *s) { return s->normals; }
const uint32_t *tw_scene_triangles(const tw_scene *s) { return s->triangles; }
const float *tw_scene_kept_energy(const tw_scene *s, tw_scene_signal which)
{
    return which == TW_SCENE_RHO ? s->kept[1] : which == TW_SCENE_V ? s->kept[0] : NULL;
}
uint64_t tw_scene_chunk_count(const tw_scene *s) { return s->chunks; }
uint64_t tw_scene_bytes_decompressed(const tw_scene *s) { return tw_container_bytes_decompressed(s->c); }

/* Fills the read statistics; see header. */
void tw_scene_get_stats(const tw_scene *s, tw_scene_stats *out)
{
    tw_scene_stats t = {
        .size = sizeof t,
        .chunks_total = s->chunks * s->slots,
        .chunks_read = atomic_load(&s->chunks_read),
        .chunk_loads = atomic_load(&s->chunk_loads),
        .reference_chunks_read = atomic_load(&s->reference_loads),
        .bytes_read = atomic_load(&s->bytes_read),
        .file_bytes = tw_container_file_size(s->c),
        .bytes_decoded = tw_container_bytes_decompressed(s->c),
        .decode_seconds = (double)atomic_load(&s->decode_ns) * 1e-9};
    size_t n = out->size < sizeof t ? out->size : sizeof t;
    memcpy(out, &t, n);
    out->size = n;
}

/* Returns the rows of chunk `chunk`. */
static uint32_t scene_chunk_rows(const tw_scene *s, uint64_t chunk)
{
    uint64_t first = chunk * s->info.chunk_vertices, left = s->info.vertex_count - first;
    return left < s->info.chunk_vertices ? (uint32_t)left : s->info.chunk_vertices;
}

/* Prefixes the message of failure r in *err with the chunk and slot it concerns
 * ("FILE: chunk C of V: ...") and returns r. */
static tw_result scene_chunk_error(const tw_scene *s, uint64_t chunk, const char *name,
                                   tw_result r, tw_error *err)
{
    if (!err) return r;
    char msg[sizeof err->message];
    const char *path = tw_container_path(s->c);
    size_t n = strlen(path);
    const char *rest = err->message;
    if (!strncmp(rest, path, n) && !strncmp(rest + n, ": ", 2)) rest += n + 2;
    snprintf(msg, sizeof msg, "%s", rest);
    return tw_error_set(err, r, "%s: chunk %llu of %s: %s", path, (unsigned long long)chunk,
                        name, msg);
}

/* Loads chunk `chunk` of coefficient slot `slot` (< s->slots) into *out, its rows (head 0)
 * or its head rows (head 1: each at most info.head_count long), checking every invariant;
 * the three arrays share one allocation. */
static tw_result scene_load_slot(tw_scene *s, uint32_t slot, uint64_t chunk, int head,
                                 tw_scene_coeffs *out, tw_error *err)
{
    const uint16_t k_off = head ? SCENE_BLK_HEAD_OFFSETS : SCENE_BLK_OFFSETS;
    const uint16_t k_idx = head ? SCENE_BLK_HEAD_INDEX : SCENE_BLK_INDEX;
    const uint16_t k_val = head ? SCENE_BLK_HEAD_VALUE : SCENE_BLK_VALUE;
    if (chunk >= s->chunks)
        return tw_error_set(err, TW_ERR_RANGE, "%s: chunk %llu of %llu", tw_container_path(s->c),
                            (unsigned long long)chunk, (unsigned long long)s->chunks);
    uint32_t n = scene_chunk_rows(s, chunk);
    uint64_t key = SCENE_SLOT_KEY(slot, chunk);
    size_t ii, iv;
    tw_container_block_info bi, bv;
    const void *p;
    void *own;
    char name[48];
    scene_slot_name(slot, name, sizeof name);
    if (head) strcat(name, " (head)");
    atomic_fetch_add(&s->chunk_loads, 1);
    if (!atomic_exchange(&s->loaded[(size_t)(slot * s->chunks + chunk)], 1))
        atomic_fetch_add(&s->chunks_read, 1);
    tw_result r = scene_load_block(s, k_off, key, TW_ELEM_U64, (uint64_t)n + 1, &p, &own, err);
    if (r != TW_OK) return scene_chunk_error(s, chunk, name, r, err);
    if (tw_container_find(s->c, k_idx, key, &ii) != TW_OK ||
        tw_container_find(s->c, k_val, key, &iv) != TW_OK) {
        free(own);
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: chunk %llu of %s lacks its index or value "
                            "block", tw_container_path(s->c), (unsigned long long)chunk, name);
    }
    tw_container_block_info_at(s->c, ii, &bi);
    tw_container_block_info_at(s->c, iv, &bv);
    const uint64_t *off = p;
    uint64_t nnz = off[n];
    if (bi.elem != TW_ELEM_U32 || bv.elem != TW_ELEM_F32 || bi.count != nnz || bv.count != nnz) {
        free(own);
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: chunk %llu of %s: index/value blocks hold "
                            "%llu/%llu entries, offsets say %llu", tw_container_path(s->c),
                            (unsigned long long)chunk, name, (unsigned long long)bi.count,
                            (unsigned long long)bv.count, (unsigned long long)nnz);
    }
    size_t off_bytes = ((size_t)n + 1) * 8, bytes = off_bytes + (size_t)nnz * 8 + 8;
    unsigned char *mem = malloc(bytes);
    if (!mem) {
        free(own);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: chunk %llu: cannot allocate %zu bytes",
                            tw_container_path(s->c), (unsigned long long)chunk, bytes);
    }
    memcpy(mem, off, off_bytes);
    free(own);
    uint32_t *index = (uint32_t *)(mem + off_bytes);
    float *value = (float *)(mem + off_bytes + (size_t)nnz * 4);
    if (nnz) {
        r = scene_block_read(s, ii, index, (size_t)nnz * 4, err);
        if (r == TW_OK) r = scene_block_read(s, iv, value, (size_t)nnz * 4, err);
        if (r != TW_OK) {
            free(mem);
            return scene_chunk_error(s, chunk, name, r, err);
        }
    }
    tw_scene_coeffs c = {chunk * s->info.chunk_vertices, n, (const uint64_t *)mem, index, value, mem};
    uint64_t basis = scene_basis_size(s->info.domain.kind, s->info.domain.level);
    char what[600];
    snprintf(what, sizeof what, "%s: %s", tw_container_path(s->c), name);
    uint64_t t0 = tw_now_ns();
    r = scene_coeffs_check(&c, basis, nnz, what, chunk, TW_ERR_CORRUPT, err);
    for (uint32_t i = 0; head && r == TW_OK && i < n; i++)
        if (c.offsets[i + 1] - c.offsets[i] > s->info.head_count)
            r = tw_error_set(err, TW_ERR_CORRUPT, "%s: chunk %llu row %u: %llu entries, more "
                             "than the head count %u", what, (unsigned long long)chunk, i,
                             (unsigned long long)(c.offsets[i + 1] - c.offsets[i]),
                             s->info.head_count);
    atomic_fetch_add(&s->decode_ns, tw_now_ns() - t0);
    if (r != TW_OK) {
        free(mem);
        return r;
    }
    *out = c;
    return TW_OK;
}

/* Loads a coefficient chunk; see header. */
tw_result tw_scene_load_coeffs(tw_scene *s, tw_scene_signal which, uint64_t chunk,
                               tw_scene_coeffs *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (!s || (which != TW_SCENE_V && which != TW_SCENE_RHO))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene: bad signal %d", (int)which);
    return scene_load_slot(s, which == TW_SCENE_V ? 0u : 1u, chunk, 0, out, err);
}

/* Loads a chunk with at least a budget's entries per row; see header. */
tw_result tw_scene_load_top(tw_scene *s, tw_scene_signal which, uint32_t view, uint64_t chunk,
                            uint64_t budget, tw_scene_coeffs *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (!s || (which != TW_SCENE_V && which != TW_SCENE_RHO))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene: bad signal %d", (int)which);
    if (which == TW_SCENE_RHO && view >= s->info.view_count)
        return tw_error_set(err, TW_ERR_RANGE, "%s: view %u of %u views",
                            tw_container_path(s->c), view, s->info.view_count);
    int head = budget > 0 && budget <= s->info.head_count;
    return scene_load_slot(s, which == TW_SCENE_V ? 0u : 1 + view, chunk, head, out, err);
}

/* Loads a ρ̃ chunk of one view; see header. */
tw_result tw_scene_load_rho(tw_scene *s, uint32_t view, uint64_t chunk, tw_scene_coeffs *out,
                            tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (!s) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "scene: NULL scene");
    if (view >= s->info.view_count)
        return tw_error_set(err, TW_ERR_RANGE, "%s: view %u of %u views",
                            tw_container_path(s->c), view, s->info.view_count);
    return scene_load_slot(s, 1 + view, chunk, 0, out, err);
}

/* Frees a loaded chunk; see header. */
void tw_scene_coeffs_free(tw_scene_coeffs *c)
{
    if (!c) return;
    free(c->storage);
    memset(c, 0, sizeof *c);
}

/* Loads reference visibility; see header. */
tw_result tw_scene_load_reference(tw_scene *s, uint64_t chunk, tw_scene_reference *out,
                                  tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (s->info.reference_level == 0)
        return tw_error_set(err, TW_ERR_NOT_FOUND, "%s: scene has no reference visibility",
                            tw_container_path(s->c));
    if (chunk >= s->chunks)
        return tw_error_set(err, TW_ERR_RANGE, "%s: chunk %llu of %llu", tw_container_path(s->c),
                            (unsigned long long)chunk, (unsigned long long)s->chunks);
    uint32_t n = scene_chunk_rows(s, chunk);
    uint64_t texels = scene_basis_size(s->info.domain.kind, s->info.reference_level);
    size_t idx;
    tw_container_block_info bi;
    if (tw_container_find(s->c, SCENE_BLK_REFERENCE, chunk, &idx) != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: reference block of chunk %llu missing",
                            tw_container_path(s->c), (unsigned long long)chunk);
    tw_container_block_info_at(s->c, idx, &bi);
    if (bi.elem != TW_ELEM_U8 || bi.count != texels * n)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: reference block of chunk %llu has %llu "
                            "bytes, want %llu", tw_container_path(s->c), (unsigned long long)chunk,
                            (unsigned long long)bi.count, (unsigned long long)(texels * n));
    uint8_t *mem = malloc((size_t)(texels * n));
    if (!mem)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: cannot allocate reference chunk",
                            tw_container_path(s->c));
    atomic_fetch_add(&s->reference_loads, 1);
    tw_result r = scene_block_read(s, idx, mem, (size_t)(texels * n), err);
    if (r != TW_OK) {
        free(mem);
        return r;
    }
    out->first_vertex = chunk * s->info.chunk_vertices;
    out->vertex_count = n;
    out->texel_count = texels;
    out->escaped = mem;
    out->storage = mem;
    return TW_OK;
}

/* Frees a loaded reference chunk; see header. */
void tw_scene_reference_free(tw_scene_reference *r)
{
    if (!r) return;
    free(r->storage);
    memset(r, 0, sizeof *r);
}
