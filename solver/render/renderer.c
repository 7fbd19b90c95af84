/* renderer.c — the public forward-rendering API (include/triwave/render.h) and the set-up
 * twsolve render shares with it (renderer_internal.h): open a scene and a tensor with the
 * CLI's checks, hold a light (renderer_light.c), and run one render through job.c (tensor,
 * Haar) or reference.c, then draw it with raster.c.  No render logic of its own. */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "solver/render/csr_internal.h"
#include "solver/render/reference_internal.h"
#include "solver/render/renderer_internal.h"
#include "solver/render/renderer_light_internal.h"
#include "triwave/family.h"

/* An open scene (+ tensor) and its light. */
struct tw_renderer {
    tw_scene *scene;          /* the baked scene (owned) */
    tw_scene_info info;       /* its info */
    char *scene_path;         /* its path, for messages (owned) */
    tw_tensor *tensor;        /* the tensor file, NULL for the Haar path (owned) */
    tw_renderer_options opt;  /* validated, defaults resolved (threads, mem_bytes, ref_sub) */
    tw_rlight light;          /* the light (kind NONE until a setter succeeds) */
};

/* ---- options ------------------------------------------------------------------------- */

/* Copies the fields of *in that fit in in->size over zeroed defaults into *out, validates
 * them (messages name the field) and resolves the zero defaults. */
static tw_result options_resolve(const tw_renderer_options *in, tw_renderer_options *out,
                                 tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (in) {
        if (in->size < offsetof(tw_renderer_options, threads) + sizeof in->threads)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_options.size = %zu "
                                "is too small: set it to sizeof(tw_renderer_options) (%zu)",
                                in->size, sizeof *in);
        memcpy(out, in, in->size < sizeof *out ? in->size : sizeof *out);
    }
    out->size = sizeof *out;
    const uint64_t budget_max = (uint64_t)1 << 30;
    if (out->threads > 4096)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "options.threads = %u: at most 4096 "
                            "(0 = all cores)", out->threads);
    const char *bname[3] = {"budget_l", "budget_v", "budget_rho"};
    uint64_t bval[3] = {out->budget_l, out->budget_v, out->budget_rho};
    for (int b = 0; b < 3; b++)
        if (bval[b] > budget_max)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "options.%s = %llu: at most 2^30 "
                                "(0 = all)", bname[b], (unsigned long long)bval[b]);
    if (!(out->eps >= 0 && out->eps <= 1e30))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "options.eps = %g: must be finite and "
                            ">= 0", out->eps);
    if (out->mem_bytes && out->mem_bytes < ((uint64_t)1 << 20))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "options.mem_bytes = %llu: at least "
                            "1 MiB (0 = 1 GiB)", (unsigned long long)out->mem_bytes);
    if (out->ref_sub > 8)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "options.ref_sub = %u: 1..8 (0 = 1)",
                            out->ref_sub);
    if (out->latlong_convention < 0 || out->latlong_convention > TW_RENDERER_LATLONG_PBRT)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "options.latlong_convention = %d is "
                            "not a TW_RENDERER_LATLONG_* value (0..3)", out->latlong_convention);
    if (!out->threads) {
        long c = sysconf(_SC_NPROCESSORS_ONLN);
        out->threads = c > 0 ? (unsigned)c : 1u;
    }
    if (!out->mem_bytes) out->mem_bytes = (uint64_t)1 << 30;
    if (!out->ref_sub) out->ref_sub = 1;
    return TW_OK;
}

/* ---- set-up (shared with twsolve render) --------------------------------------------- */

/* A family the name cannot make (a custom file) is left to tw_render_run's check. */
tw_result tw_renderer_need_tensor(const tw_renderer *r, tw_error *err)
{
    const char *scene_path = r->scene_path;
    const tw_scene_info *info = &r->info;
    tw_family *h = NULL, *fv = NULL, *fr = NULL;
    tw_error e;
    int haar = 1;
    if (tw_family_create("haar", &h, &e) == TW_OK &&
        tw_family_create(info->family_v, &fv, &e) == TW_OK &&
        tw_family_create(info->family_rho, &fr, &e) == TW_OK)
        haar = tw_family_equal(fv, h) && tw_family_equal(fr, h);
    tw_family_destroy(h), tw_family_destroy(fv), tw_family_destroy(fr);
    if (haar) return TW_OK;
    unsigned L = info->domain.level;
    return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s is baked with V in %s and rho in %s, so "
                        "it needs --tensor FILE: a tensor of families %s,LIGHT,%s at L = %u "
                        "(e.g. twgen tensor --family %s,%s,%s --levels %u); only a scene baked "
                        "in haar renders without one", scene_path, info->family_v,
                        info->family_rho, info->family_v, info->family_rho, L, info->family_v,
                        info->family_rho, info->family_rho, L);
}

tw_result tw_renderer_open_scene(const char *scene_path, const tw_renderer_options *opt,
                                 tw_renderer **out, tw_error *err)
{
    if (!out) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_open: out is NULL");
    *out = NULL;
    if (!scene_path)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_open: scene_path is NULL");
    tw_renderer_options o;
    tw_result r = options_resolve(opt, &o, err);
    if (r != TW_OK) return r;
    tw_renderer *rd = calloc(1, sizeof *rd);
    if (!rd || !(rd->scene_path = malloc(strlen(scene_path) + 1))) {
        free(rd);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for a renderer");
    }
    strcpy(rd->scene_path, scene_path);
    rd->opt = o;
    r = tw_scene_open(scene_path, &rd->scene, err);
    if (r == TW_OK) {
        rd->info = (tw_scene_info){.size = sizeof rd->info};
        if (tw_scene_get_info(rd->scene, &rd->info) != TW_OK)
            r = tw_error_set(err, TW_ERR_CORRUPT, "%s: cannot read scene info", scene_path);
    }
    if (r != TW_OK) {
        tw_renderer_destroy(rd);
        return r;
    }
    *out = rd;
    return TW_OK;
}

tw_result tw_renderer_attach_tensor(tw_renderer *r, const char *tensor_path, tw_error *err)
{
    if (r->tensor)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "the renderer already has a tensor");
    tw_tensor *t = NULL;
    tw_result rc = tw_tensor_open(tensor_path, NULL, &t, err);
    if (rc != TW_OK) return rc;
    tw_error e2;
    if (tw_render_check_tensor(t, &r->info, &e2) != TW_OK) {
        tw_tensor_release(t);
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%.120s vs %.120s: %.250s",
                            tensor_path, r->scene_path, e2.message);
    }
    r->tensor = t;
    return TW_OK;
}

tw_result tw_renderer_check_spec(const tw_renderer *r, const tw_renderer_spec *spec,
                                 tw_error *err)
{
    size_t nv = (size_t)r->info.vertex_count;
    uint64_t first = spec->range ? spec->first : 0, end = spec->range ? spec->end : nv;
    if (spec->range && (first >= end || end > nv))
        return tw_error_set(err, TW_ERR_RANGE, "%s: --vertex-range %llu:%llu: the scene has %zu "
                            "vertices", r->scene_path, (unsigned long long)first,
                            (unsigned long long)end, nv);
    if (spec->range && spec->path == TW_PATH_REFERENCE)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "--vertex-range: the reference path "
                            "renders every vertex; use --path tensor or haar");
    tw_scene_view view;
    tw_error ev;
    if (tw_scene_get_view(r->scene, spec->view, &view, &ev) != TW_OK)
        return tw_error_set(err, TW_ERR_RANGE, "%s: --view %ld: the scene has %u view%s",
                            r->scene_path, (long)spec->view, tw_scene_view_count(r->scene),
                            tw_scene_view_count(r->scene) == 1 ? "" : "s");
    return TW_OK;
}

tw_scene *tw_renderer_scene_handle(const tw_renderer *r) { return r->scene; }
const tw_scene_info *tw_renderer_scene_info(const tw_renderer *r) { return &r->info; }
tw_tensor *tw_renderer_tensor_handle(const tw_renderer *r) { return r->tensor; }

/* ---- one render ---------------------------------------------------------------------- */

/* Replaces the rows of *c by their rooted-tree cut to n entries (tw_csr_truncate_tree at the
 * scene's level; n = 0 keeps all); *c is left as it was on failure. */
static tw_result cut_tree(tw_csr *c, size_t n, unsigned level, tw_error *err)
{
    tw_csr cut = {0};
    tw_result r = tw_csr_truncate_tree(c, n, level, &cut, err);
    if (r != TW_OK) return r;
    tw_csr_free(c);
    *c = cut;
    return TW_OK;
}

/* The tensor or Haar path of spec at r's budgets into rgb. */
static tw_result run_wavelet(tw_renderer *r, const tw_renderer_spec *spec, double *rgb,
                             tw_render_stats *st, tw_error *err)
{
    const tw_renderer_options *o = &r->opt;
    uint64_t first = spec->range ? spec->first : 0;
    uint64_t end = spec->range ? spec->end : r->info.vertex_count;
    const float *texels = NULL;
    tw_csr v = {0}, rho = {0};
    tw_result rc = tw_rlight_texels(&r->light, &r->info.domain, &texels, err);
    /* budget_tree cuts a row to a rooted tree, which needs the whole row: load it uncut */
    size_t bv = o->budget_tree ? 0 : (size_t)o->budget_v;
    size_t br = o->budget_tree ? 0 : (size_t)o->budget_rho;
    if (rc == TW_OK) rc = tw_scene_load_rows(r->scene, TW_SCENE_V, 0, first, end, bv, &v, err);
    if (rc == TW_OK)
        rc = tw_scene_load_rows(r->scene, TW_SCENE_RHO, spec->view, first, end, br, &rho, err);
    unsigned L = r->info.domain.level;
    if (rc == TW_OK && o->budget_tree) rc = cut_tree(&v, (size_t)o->budget_v, L, err);
    if (rc == TW_OK && o->budget_tree) rc = cut_tree(&rho, (size_t)o->budget_rho, L, err);
    char label[160];
    snprintf(label, sizeof label, "view %ld, --budget-v %ld, --budget-rho %ld, --budget-l %ld%s",
             (long)spec->view, (long)o->budget_v, (long)o->budget_rho, (long)o->budget_l,
             o->budget_per_face ? " --budget-per-face" : "");
    if (rc == TW_OK) {
        tw_render_request q = {.path = spec->path, .info = &r->info, .v = &v, .rho = &rho,
                               .label = label, .tensor = r->tensor, .texels = texels,
                               .budget_l = (size_t)o->budget_l,
                               .budget_per_face = o->budget_per_face, .eps = o->eps,
                               .cap_bytes = (size_t)o->mem_bytes, .stride = 1,
                               .threads = o->threads};
        rc = tw_render_run(&q, rgb, st, err);
    }
    tw_csr_free(&v);
    tw_csr_free(&rho);
    return rc;
}

/* The reference path of spec's view into rgb (every vertex). */
static tw_result run_reference(tw_renderer *r, const tw_renderer_spec *spec, double *rgb,
                               tw_render_stats *st, tw_error *err)
{
    memset(st, 0, sizeof *st);
    if (r->info.reference_level == 0)
        return tw_error_set(err, TW_ERR_NOT_FOUND,
                            "%s has no reference visibility (baked with --reference-level "
                            "0): the reference path needs it", r->scene_path);
    tw_scene_view view;
    tw_result rc = tw_scene_get_view(r->scene, spec->view, &view, err);
    if (rc != TW_OK) return rc;
    tw_domain rd;
    tw_domain_init(&rd, r->info.domain.kind, r->info.reference_level);
    const float *texels = NULL;
    tw_ref_grid grid = {0};
    rc = tw_rlight_texels(&r->light, &rd, &texels, err);
    if (rc == TW_OK) rc = tw_ref_grid_create(&rd, r->opt.ref_sub, &grid, err);
    double secs = 0;
    if (rc == TW_OK) {
        tw_ref_job job = {.grid = &grid, .light = texels, .eye = view.eye, .stride = 1,
                          .threads = r->opt.threads, .progress = r->opt.progress,
                          .progress_user = r->opt.progress_user};
        rc = tw_render_reference(r->scene, &job, rgb, &secs, err);
        if (rc == TW_STOPPED) tw_error_set(err, TW_STOPPED, "the progress callback stopped the "
                                           "reference render");
    }
    tw_ref_grid_free(&grid);
    st->evaluated = (size_t)r->info.vertex_count;
    st->eval_seconds = secs;
    return rc;
}

tw_result tw_renderer_run(tw_renderer *r, const tw_renderer_spec *spec, double *rgb,
                          tw_render_stats *st, tw_error *err)
{
    if (spec->path == TW_PATH_REFERENCE) return run_reference(r, spec, rgb, st, err);
    return run_wavelet(r, spec, rgb, st, err);
}

tw_result tw_renderer_raster(const tw_renderer *r, const tw_camera *cam, unsigned width,
                             unsigned height, const double *rgb, float *image, uint8_t *cover,
                             tw_error *err)
{
    const float bg[3] = {0, 0, 0};
    return tw_raster_render(cam, width, height, tw_scene_positions(r->scene), rgb,
                            (size_t)r->info.vertex_count, tw_scene_triangles(r->scene),
                            (size_t)r->info.triangle_count, bg, image, cover, err);
}

/* ---- the public API ------------------------------------------------------------------ */

tw_result tw_renderer_open(const char *scene_path, const char *tensor_path,
                           const tw_renderer_options *opt, tw_renderer **out, tw_error *err)
{
    tw_result r = tw_renderer_open_scene(scene_path, opt, out, err);
    if (r != TW_OK) return r;
    r = tensor_path ? tw_renderer_attach_tensor(*out, tensor_path, err)
                    : tw_renderer_need_tensor(*out, err);
    if (r != TW_OK) {
        tw_renderer_destroy(*out);
        *out = NULL;
    }
    return r;
}

void tw_renderer_destroy(tw_renderer *r)
{
    if (!r) return;
    tw_rlight_free(&r->light);
    tw_tensor_release(r->tensor);
    tw_scene_release(r->scene);
    free(r->scene_path);
    free(r);
}

tw_result tw_renderer_set_options(tw_renderer *r, const tw_renderer_options *opt,
                                  tw_error *err)
{
    if (!r) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_set_options: r is NULL");
    tw_renderer_options o;
    tw_result rc = options_resolve(opt, &o, err);
    if (rc == TW_OK) r->opt = o;
    return rc;
}

/* Copies the name into a fixed field, NUL-terminated. */
static void copy_name(char *dst, size_t cap, const char *src)
{
    snprintf(dst, cap, "%s", src ? src : "");
}

tw_result tw_renderer_get_info(const tw_renderer *r, tw_renderer_info *info)
{
    if (!r || !info || info->size < offsetof(tw_renderer_info, has_tensor) + sizeof(int))
        return TW_ERR_INVALID_ARGUMENT;
    tw_renderer_info o;
    memset(&o, 0, sizeof o);
    o.size = info->size < sizeof o ? info->size : sizeof o;
    o.vertices = r->info.vertex_count;
    o.triangles = r->info.triangle_count;
    o.views = tw_scene_view_count(r->scene);
    o.domain = r->info.domain.kind;
    o.level = r->info.domain.level;
    o.reference_level = r->info.reference_level;
    copy_name(o.family_v, sizeof o.family_v, r->info.family_v);
    copy_name(o.family_rho, sizeof o.family_rho, r->info.family_rho);
    copy_name(o.family_light, sizeof o.family_light,
              r->tensor ? tw_family_name(tw_tensor_family(r->tensor, 1)) : "haar");
    o.has_tensor = r->tensor != NULL;
    memcpy(info, &o, o.size);
    return TW_OK;
}

/* Swaps in a light a setter built (the old one freed) or keeps the old one on failure. */
static tw_result keep_light(tw_renderer *r, tw_rlight *l, tw_result rc)
{
    if (rc != TW_OK) return rc;
    tw_rlight_free(&r->light);
    r->light = *l;
    return TW_OK;
}

tw_result tw_renderer_set_light_file(tw_renderer *r, const char *path, tw_error *err)
{
    if (!r || !path)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_set_light_file: %s is "
                            "NULL", r ? "path" : "r");
    tw_rlight l;
    tw_result rc = tw_rlight_from_file(path, r->opt.clamp_negative, r->opt.latlong_convention,
                                       &l, err);
    return keep_light(r, &l, rc);
}

tw_result tw_renderer_set_light_latlong(tw_renderer *r, const float *rgb, unsigned width,
                                        unsigned height, tw_error *err)
{
    if (!r) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_set_light_latlong: r is NULL");
    tw_rlight l;
    tw_result rc = tw_rlight_from_latlong(rgb, width, height, r->opt.clamp_negative,
                                          r->opt.latlong_convention, &l, err);
    return keep_light(r, &l, rc);
}

tw_result tw_renderer_set_light_coeffs(tw_renderer *r, tw_domain_kind domain, unsigned level,
                                       const char *family, size_t n, const uint32_t *index,
                                       const double *rgb, tw_error *err)
{
    if (!r) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_set_light_coeffs: r is NULL");
    if (domain != r->info.domain.kind)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light coefficients: domain %s is "
                            "not the scene's (%s)", (domain == TW_DOMAIN_CUBE ||
                            domain == TW_DOMAIN_OCTA) ? tw_domain_kind_name(domain) : "unknown",
                            tw_domain_kind_name(r->info.domain.kind));
    tw_rlight l;
    tw_result rc = tw_rlight_from_coeffs(domain, level, r->info.domain.level, family, n, index,
                                         rgb, &l, err);
    return keep_light(r, &l, rc);
}

/* Resolves a public request (NULL = defaults) into a checked spec. */
static tw_result request_spec(const tw_renderer *r, const tw_renderer_request *req,
                              tw_renderer_spec *spec, tw_error *err)
{
    tw_renderer_request q;
    memset(&q, 0, sizeof q);
    if (req) {
        if (req->size < offsetof(tw_renderer_request, end_vertex) + sizeof req->end_vertex)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_request.size = %zu "
                                "is too small: set it to sizeof(tw_renderer_request) (%zu)",
                                req->size, sizeof q);
        memcpy(&q, req, sizeof q);
    }
    int path = q.path;
    if (path == TW_RENDERER_PATH_DEFAULT) path = r->tensor ? TW_PATH_TENSOR : TW_PATH_HAAR;
    else if (path == TW_RENDERER_PATH_TENSOR) path = TW_PATH_TENSOR;
    else if (path == TW_RENDERER_PATH_HAAR) path = TW_PATH_HAAR;
    else if (path == TW_RENDERER_PATH_REFERENCE) path = TW_PATH_REFERENCE;
    else
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "request.path = %d is not a "
                            "TW_RENDERER_PATH_* value (0..3)", q.path);
    if (path == TW_PATH_TENSOR && !r->tensor)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "request.path is tensor but the "
                            "renderer was opened without a tensor");
    *spec = (tw_renderer_spec){.path = path, .view = q.view, .range = q.end_vertex != 0,
                               .first = q.first_vertex, .end = q.end_vertex};
    if (!spec->range && q.first_vertex)
        return tw_error_set(err, TW_ERR_RANGE, "request.first_vertex = %llu without an "
                            "end_vertex", (unsigned long long)q.first_vertex);
    return tw_renderer_check_spec(r, spec, err);
}

/* Fills the public stats (the fields that fit in its size) from the internal ones. */
static void stats_out(tw_renderer_stats *out, int path, const tw_render_stats *st,
                      const double *rgb, size_t n, double total)
{
    if (!out) return;
    tw_renderer_stats s;
    memset(&s, 0, sizeof s);
    s.size = out->size < sizeof s ? out->size : sizeof s;
    s.path = path == TW_PATH_TENSOR ? TW_RENDERER_PATH_TENSOR
           : path == TW_PATH_HAAR   ? TW_RENDERER_PATH_HAAR
                                    : TW_RENDERER_PATH_REFERENCE;
    s.setup_seconds = st->setup_seconds;
    s.eval_seconds = st->eval_seconds;
    s.total_seconds = total;
    s.vertices_evaluated = st->evaluated;
    s.light_kept = st->light_kept;
    s.nnz_v = st->nnz_v;
    s.nnz_rho = st->nnz_rho;
    s.tensor_entries_visited = st->tensor_visited;
    s.tensor_entries_used = st->tensor_used;
    for (size_t i = 0; i < 3 * n; i++)
        if (rgb[i] < 0) {
            s.negative_outputs++;
            if (rgb[i] < s.min_output) s.min_output = rgb[i];
        }
    memcpy(out, &s, s.size);
}

tw_result tw_renderer_vertices(tw_renderer *r, const tw_renderer_request *req, double *rgb,
                               size_t rgb_count, tw_renderer_stats *stats, tw_error *err)
{
    double t0 = tw_now_seconds();
    if (!r || !rgb)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_vertices: %s is NULL",
                            r ? "rgb" : "r");
    size_t nv = (size_t)r->info.vertex_count;
    if (rgb_count / 3 < nv)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_vertices: rgb_count = "
                            "%zu is less than 3 x %zu vertices", rgb_count, nv);
    if (stats && stats->size < offsetof(tw_renderer_stats, path) + sizeof(int))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_stats.size = %zu is too "
                            "small: set it to sizeof(tw_renderer_stats)", stats->size);
    tw_renderer_spec spec;
    tw_result rc = request_spec(r, req, &spec, err);
    if (rc != TW_OK) return rc;
    if (r->light.kind == TW_RLIGHT_NONE)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "no light set: call "
                            "tw_renderer_set_light_file, _latlong or _coeffs first");
    memset(rgb, 0, 3 * nv * sizeof *rgb);
    tw_render_stats st;
    memset(&st, 0, sizeof st);
    rc = tw_renderer_run(r, &spec, rgb, &st, err);
    if (rc != TW_OK) return rc;
    if (spec.path != TW_PATH_REFERENCE && r->opt.progress)
        (void)r->opt.progress(r->opt.progress_user, nv, nv); /* done: nothing left to stop */
    stats_out(stats, spec.path, &st, rgb, nv, tw_now_seconds() - t0);
    return TW_OK;
}

tw_result tw_renderer_view_camera(const tw_renderer *r, uint32_t view, tw_renderer_camera *cam,
                                  tw_error *err)
{
    if (!r || !cam)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_view_camera: %s is NULL",
                            r ? "cam" : "r");
    tw_scene_view v;
    tw_error ev;
    if (tw_scene_get_view(r->scene, view, &v, &ev) != TW_OK)
        return tw_error_set(err, TW_ERR_RANGE, "%s: view %u: the scene has %u view%s",
                            r->scene_path, view, tw_scene_view_count(r->scene),
                            tw_scene_view_count(r->scene) == 1 ? "" : "s");
    for (int k = 0; k < 3; k++)
        cam->eye[k] = v.eye[k], cam->target[k] = v.target[k], cam->up[k] = v.up[k];
    cam->fov_deg = v.fov_deg;
    return TW_OK;
}

tw_result tw_renderer_draw(tw_renderer *r, uint32_t view, const tw_renderer_camera *cam,
                           const double *rgb, size_t rgb_count, unsigned width,
                           unsigned height, float *rgba, size_t rgba_count, tw_error *err)
{
    if (!r || !rgb || !rgba)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_draw: %s is NULL",
                            !r ? "r" : !rgb ? "rgb" : "rgba");
    size_t nv = (size_t)r->info.vertex_count;
    if (rgb_count / 3 < nv)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_draw: rgb_count = %zu is "
                            "less than 3 x %zu vertices", rgb_count, nv);
    if (width < 1 || width > 16384 || height < 1 || height > 16384)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_draw: image %u x %u: "
                            "width and height are 1..16384", width, height);
    size_t npx = (size_t)width * height;
    if (rgba_count / 4 < npx)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_draw: rgba_count = %zu "
                            "is less than 4 x %u x %u pixels", rgba_count, width, height);
    tw_renderer_camera c;
    if (cam) c = *cam;
    else {
        tw_result rc = tw_renderer_view_camera(r, view, &c, err);
        if (rc != TW_OK) return rc;
    }
    tw_camera tc = {{c.eye[0], c.eye[1], c.eye[2]}, {c.target[0], c.target[1], c.target[2]},
                    {c.up[0], c.up[1], c.up[2]}, c.fov_deg};
    float *image = malloc(3 * npx * sizeof *image);
    uint8_t *cover = malloc(npx);
    tw_result rc = TW_OK;
    if (!image || !cover)
        rc = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for a %u x %u image", width,
                          height);
    if (rc == TW_OK) rc = tw_renderer_raster(r, &tc, width, height, rgb, image, cover, err);
    for (size_t p = 0; rc == TW_OK && p < npx; p++) {
        for (int k = 0; k < 3; k++) rgba[4 * p + k] = image[3 * p + k];
        rgba[4 * p + 3] = cover[p] ? 1.0f : 0.0f;
    }
    free(image);
    free(cover);
    return rc;
}

tw_result tw_renderer_image(tw_renderer *r, const tw_renderer_request *req,
                            const tw_renderer_camera *cam, unsigned width, unsigned height,
                            float *rgba, size_t rgba_count, tw_renderer_stats *stats,
                            tw_error *err)
{
    if (!r) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_renderer_image: r is NULL");
    size_t nv = (size_t)r->info.vertex_count;
    double *rgb = malloc(3 * (nv ? nv : 1) * sizeof *rgb);
    if (!rgb) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu vertices", nv);
    tw_result rc = tw_renderer_vertices(r, req, rgb, 3 * nv, stats, err);
    uint32_t view = req && req->size >= offsetof(tw_renderer_request, view) + sizeof req->view
                        ? req->view : 0;
    if (rc == TW_OK)
        rc = tw_renderer_draw(r, view, cam, rgb, 3 * nv, width, height, rgba, rgba_count, err);
    free(rgb);
    return rc;
}
