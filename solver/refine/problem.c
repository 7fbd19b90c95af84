/* problem.c — everything a refinement reads (problem_internal.h), opened and checked before
 * any computation, for `twsolve refine` and the refiner API alike: the scene and its views,
 * the tensor (or the Haar closed form), the V and per-view ρ̃ rows cut to their budgets, the
 * observations of every frame (solve views and held-out views apart), the noise level and
 * the truth map. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "io/envmap.h"
#include "solver/refine/problem_internal.h"
#include "solver/render/job_internal.h"
#include "solver/observe/pixel_noise_internal.h"
#include "solver/render/light_internal.h"
#include "solver/refine/setup_internal.h"
#include "solver/observe/repeats_internal.h"
#include "triwave/tensor.h"

/* Levels of the lat-long lookup above the light's level (the image reads the light
 * function on a grid 8× finer per side), capped at this level. */
enum { REFINE_FINE_LEVELS = 3, REFINE_FINE_MAX = 10 };

/* Fills *c with `rows` empty rows. */
static tw_result refine_empty_rows(size_t rows, tw_csr *c, tw_error *err)
{
    memset(c, 0, sizeof *c);
    c->off = calloc(rows + 1, sizeof *c->off);
    c->idx = malloc(sizeof *c->idx);
    c->val = malloc(sizeof *c->val);
    if (!c->off || !c->idx || !c->val) {
        tw_csr_free(c);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu rows", rows);
    }
    c->rows = rows;
    return TW_OK;
}

/* Returns the index of view in a->held, or −1. */
static long refine_held_index(const tw_problem_opts *a, unsigned view)
{
    for (size_t h = 0; h < a->n_held; h++)
        if (a->held[h] == view) return (long)h;
    return -1;
}

/* Opens the scene and tensor and checks the views, families and reference visibility. */
static tw_result refine_open_scene(const tw_problem_opts *a, tw_problem *in, int *usage,
                                   tw_error *err)
{
    tw_result r = tw_scene_open(a->scene, &in->scene, err);
    if (r != TW_OK) return r;
    in->info = (tw_scene_info){.size = sizeof in->info};
    if (tw_scene_get_info(in->scene, &in->info) != TW_OK)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: cannot read scene info", a->scene);
    in->view_count = tw_scene_view_count(in->scene);
    for (size_t i = 0; i < a->n_views; i++)
        if (a->views[i] >= in->view_count) {
            *usage = 1;
            return tw_error_set(err, TW_ERR_RANGE, "--views: view %u: %s has %u view%s",
                                a->views[i], a->scene, in->view_count,
                                in->view_count == 1 ? "" : "s");
        }
    if (a->check_scene && (r = a->check_scene(a->check_user, in->scene, err)) != TW_OK)
        return *usage = 1, r;
    if (a->n_held && in->info.reference_level == 0)
        return tw_error_set(err, TW_ERR_NOT_FOUND, "--held-out: %s has no reference "
                            "visibility (baked with --reference-level 0): the held-out "
                            "re-render uses the reference path", a->scene);
    if ((r = tw_refine_check_max_level(&in->info, a->scene, a->max_level, err)) != TW_OK)
        return *usage = 1, r;
    if (!a->tensor) {
        if ((r = tw_refine_check_pair(&in->info, a->scene, NULL, NULL, err)) != TW_OK)
            return *usage = 1, r;
        r = tw_family_create("haar", &in->haar_family, err);
        in->light_family = in->haar_family;
        return r;
    }
    r = tw_tensor_open(a->tensor, NULL, &in->tensor, err);
    if (r != TW_OK) return r;
    if ((r = tw_refine_check_pair(&in->info, a->scene, in->tensor, a->tensor, err)) != TW_OK)
        return r;
    in->light_family = tw_tensor_family(in->tensor, 1);
    return TW_OK;
}

/* Loads V and the ρ̃ rows of the solve views, cut to their budgets as they are read (the
 * other views' ρ̃ chunks are not decoded). */
static tw_result refine_load_rows(const tw_problem_opts *a, tw_problem *in, tw_error *err)
{
    size_t nv = (size_t)in->info.vertex_count;
    tw_result r = tw_scene_load_rows(in->scene, TW_SCENE_V, 0, 0, nv, (size_t)a->budget_v,
                                     &in->v, err);
    if (r != TW_OK) return r;
    in->rho = calloc(in->view_count, sizeof *in->rho);
    in->rho_ptr = calloc(in->view_count, sizeof *in->rho_ptr);
    if (!in->rho || !in->rho_ptr)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %u views",
                            in->view_count);
    for (uint32_t w = 0; w < in->view_count; w++) {
        int used = 0;
        for (size_t i = 0; i < a->n_views; i++)
            used |= a->views[i] == w && refine_held_index(a, w) < 0;
        if (used) {
            r = tw_scene_load_rows(in->scene, TW_SCENE_RHO, w, 0, nv, (size_t)a->budget_rho,
                                   &in->rho[w], err);
        } else {
            r = refine_empty_rows(nv, &in->rho[w], err);
        }
        if (r != TW_OK) return r;
        in->rho_ptr[w] = &in->rho[w];
    }
    return TW_OK;
}

/* Checks that frame f observes the same (vertex, view) rows as frame 0 (invariant 3). */
static tw_result refine_same_rows(const tw_obs *o0, const tw_obs *of, size_t f, tw_error *err)
{
    if (of->count == o0->count &&
        !memcmp(of->vertex, o0->vertex, o0->count * sizeof *o0->vertex) &&
        !memcmp(of->view, o0->view, o0->count * sizeof *o0->view))
        return TW_OK;
    return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "frame %zu observes %zu (vertex, view) "
                        "pairs, frame 0 %zu or others: every frame must see the same "
                        "vertices (same masks), since all frames share one system", f,
                        of->count, o0->count);
}

/* Reads the pixel rows of input `in_` (a file or an RGBA array) of view `view`. */
static tw_result refine_read_pixels(tw_problem *in, unsigned view, const tw_problem_input *in_,
                                    const tw_pixel_opts *po, tw_obs *dst, tw_obs_mix *dm,
                                    tw_pixel_stats *ps, tw_error *err)
{
    if (in_->kind == TW_INPUT_FILE)
        return tw_obs_read_pixels(in->scene, view, in_->path, po, dst, dm, ps, err);
    tw_image img;
    tw_result r = tw_obs_image_from_rgba(in_->path, in_->data, po->width, po->height,
                                         po->clamp_negative, &img, err);
    if (r == TW_OK) r = tw_obs_image_pixels(in->scene, view, in_->path, &img, po, dst, dm, ps, err);
    tw_image_free(&img);
    return r;
}

/* Reads the per-vertex observation of input `in_` (an image, a PLY, an RGBA or vertex
 * array) of view `view`. */
static tw_result refine_read_vertices(const tw_problem_opts *a, tw_problem *in, unsigned view,
                                      const tw_problem_input *in_, const tw_obs_read_opts *ro,
                                      tw_obs *dst, tw_obs_read_stats *st, tw_error *err)
{
    if (in_->kind == TW_INPUT_VERTICES)
        return tw_obs_add_vertex_rgb(in->scene, view, in_->path, in_->data, in_->mask,
                                     (size_t)in->info.vertex_count, ro, dst, st, err);
    if (in_->kind == TW_INPUT_FILE)
        return a->vertices ? tw_obs_read_ply(in->scene, view, in_->path, ro, dst, st, err)
                           : tw_obs_read_image(in->scene, view, in_->path, ro, dst, st, err);
    tw_image img;
    tw_result r = tw_obs_image_from_rgba(in_->path, in_->data, ro->width, ro->height,
                                         ro->clamp_negative, &img, err);
    if (r == TW_OK) r = tw_obs_image_vertices(in->scene, view, in_->path, &img, ro, dst, st, err);
    tw_image_free(&img);
    return r;
}

/* Reads input in_ of view `view` into dst (and, for pixel rows, its mix dm; for a held-out
 * view, which gets no background rows), adding its counts to in. */
static tw_result refine_read_one(const tw_problem_opts *a, tw_problem *in, unsigned view,
                                 const tw_problem_input *in_, int held, tw_obs *dst,
                                 tw_obs_mix *dm, size_t *visible, size_t *masked, tw_error *err)
{
    tw_obs_read_opts ro = {.width = a->image_w, .height = a->image_h,
                           .clamp_negative = a->clamp};
    tw_obs_read_stats st = {0};
    tw_result r;
    if (dm) {
        tw_pixel_opts po = {.width = ro.width, .height = ro.height, .clamp_negative = a->clamp,
                            .subpixels = (unsigned)a->subpixels,
                            .background = a->background && !held, .bg_subpixels = 4,
                            .bg_stride = (unsigned)a->bg_stride,
                            .merge_triangles = a->merge_triangles && !held,
                            .light = in->info.domain};
        tw_pixel_stats ps = {0};
        r = refine_read_pixels(in, view, in_, &po, dst, dm, &ps, err);
        tw_pixel_stats *t = &in->pixels;
        t->surface += ps.surface, t->background += ps.background, t->masked += ps.masked;
        t->silhouette += ps.silhouette, t->grazing += ps.grazing, t->unseen += ps.unseen;
        t->merged += ps.merged;
        st.visible = ps.surface + ps.background + ps.masked + ps.silhouette + ps.grazing;
        st.masked = ps.masked, st.clamped = ps.clamped;
    } else {
        r = refine_read_vertices(a, in, view, in_, &ro, dst, &st, err);
    }
    in->masked += st.masked;
    in->clamped += st.clamped;
    *visible = st.visible, *masked = st.masked;
    return r;
}

/* Reads every observation of every frame (solve views into in->obs, held-out views into
 * in->held; pixel rows with their mixes unless --observed-vertices or --vertex-samples)
 * and checks each frame leaves something to solve. */
static tw_result refine_read_obs(const tw_problem_opts *a, tw_problem *in, tw_error *err)
{
    in->frames = a->frames ? a->frames : 1;
    in->n_held = a->n_held;
    size_t nh = in->frames * (a->n_held ? a->n_held : 1);
    in->obs = calloc(in->frames, sizeof *in->obs);
    in->held = calloc(nh, sizeof *in->held);
    int pixels = !a->vertices && !a->vertex_samples;
    if (pixels) {
        in->mix = calloc(in->frames, sizeof *in->mix);
        in->held_mix = calloc(nh, sizeof *in->held_mix);
    }
    if (!in->obs || !in->held || (pixels && (!in->mix || !in->held_mix)))
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu frames",
                            in->frames);
    if (a->progress) a->progress(a->progress_user, "observations", 0, in->frames * a->n_views);
    tw_result r = TW_OK;
    for (size_t f = 0; f < in->frames && r == TW_OK; f++) {
        for (size_t i = 0; i < a->n_views && r == TW_OK; i++) {
            unsigned view = a->views[i];
            const tw_problem_input *in_ = &a->inputs[f * a->n_views + i];
            const char *path = in_->path;
            long h = refine_held_index(a, view);
            size_t e = f * a->n_held + (size_t)h;
            tw_obs *dst = h < 0 ? &in->obs[f] : &in->held[e];
            tw_obs_mix *dm = !pixels ? NULL : h < 0 ? &in->mix[f] : &in->held_mix[e];
            size_t visible = 0, masked = 0;
            r = refine_read_one(a, in, view, in_, h >= 0, dst, dm, &visible, &masked, err);
            if (r == TW_OK && h >= 0 && dst->count == 0)
                r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s (held-out view %u): every "
                                 "observation is masked out (%zu visible %s, %zu masked)",
                                 path, view, visible, pixels ? "pixels" : "vertices", masked);
            if (a->progress)
                a->progress(a->progress_user, "observations", f * a->n_views + i + 1,
                            in->frames * a->n_views);
        }
        if (r == TW_OK && in->obs[f].count == 0)
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "frame %zu: every observation is "
                             "masked out (no visible, unmasked %s in the solve views)", f,
                             pixels ? "pixel" : "vertex");
        if (r == TW_OK && f > 0) r = refine_same_rows(&in->obs[0], &in->obs[f], f, err);
        if (r == TW_OK && f > 0 && pixels && in->mix[f].nnz != in->mix[0].nnz)
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "frame %zu: its pixels mix other "
                             "vertices than frame 0's (masks differ)", f);
    }
    if (a->progress) a->progress(a->progress_user, NULL, 0, 0);
    return r;
}

/* Sets in->sigma from --noise-sigma or --noise-rel (× the mean of frame 0's observations),
 * else, for pixel rows, from frame 0's images alone (solver/observe/pixel_noise.c) when it
 * pooled at least TW_PIXEL_NOISE_MIN_COUNT residuals (reported, but not handed to tikhonov);
 * else unknown (the fit estimates it). */
static tw_result refine_noise(const tw_problem_opts *a, tw_problem *in, tw_error *err)
{
    in->sigma = a->noise_sigma;
    in->sigma_source = a->noise_sigma >= 0 || a->noise_rel >= 0 ? "given" : "fit";
    in->sigma_pixels = -1;
    if (a->noise_rel < 0 && a->noise_sigma < 0 && in->mix) {
        tw_pixel_noise pn;
        tw_result r = tw_obs_pixel_noise(&in->obs[0], &in->mix[0], &pn, err);
        if (r != TW_OK) return r;
        in->sigma_pixels_count = pn.count;
        if (pn.count >= TW_PIXEL_NOISE_MIN_COUNT) {
            in->sigma_pixels = pn.sigma;
            /* tikhonov's discrepancy λ has no guard against a σ below the model's floor
             * (it would under-regularize): it keeps GCV; the other methods guard (SOLVER.md) */
            if (a->method != TW_REFINE_TIKHONOV && pn.sigma > 0) { /* 0: no guard applies */
                in->sigma = pn.sigma;
                in->sigma_source = "pixels";
            }
        }
    }
    if (a->noise_rel < 0) return TW_OK;
    const tw_obs *o = &in->obs[0];
    double sum = 0;
    for (size_t e = 0; e < 3 * o->count; e++) sum += o->rgb[e];
    in->sigma = a->noise_rel * sum / (3.0 * (double)o->count);
    return TW_OK;
}

/* Reads the truth map of every frame at the light's level and at the fine level. */
static tw_result refine_read_truth(const tw_problem_opts *a, tw_problem *in, tw_error *err)
{
    if (!a->truth) return TW_OK;
    in->truth_level = calloc(in->frames, sizeof *in->truth_level);
    in->truth_fine = calloc(in->frames, sizeof *in->truth_fine);
    if (a->n_held) in->truth_ref = calloc(in->frames, sizeof *in->truth_ref);
    if (!in->truth_level || !in->truth_fine || (a->n_held && !in->truth_ref))
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the truth maps");
    tw_domain fine;
    tw_domain_init(&fine, in->info.domain.kind, in->fine_level);
    for (size_t f = 0; f < in->frames; f++) {
        const char *path = a->truth[f];
        tw_result r = tw_light_load_texels_conv(path, &in->info.domain, a->clamp, a->latlong,
                                                &in->truth_level[f], err);
        if (r == TW_OK)
            r = tw_light_load_texels_conv(path, &fine, a->clamp, a->latlong, &in->truth_fine[f],
                                          err);
        if (r == TW_OK && in->truth_ref) {
            tw_domain rd;
            tw_domain_init(&rd, in->info.domain.kind, in->info.reference_level);
            r = tw_light_load_texels_conv(path, &rd, a->clamp, a->latlong, &in->truth_ref[f],
                                          err);
        }
        if (r != TW_OK) return r;
    }
    return TW_OK;
}

tw_result tw_problem_open_scene(const tw_problem_opts *a, tw_problem *in, int *usage,
                               tw_error *err)
{
    memset(in, 0, sizeof *in);
    *usage = 0;
    return refine_open_scene(a, in, usage, err);
}

tw_result tw_problem_open(const tw_problem_opts *a, tw_problem *in, int *usage, tw_error *err)
{
    memset(in, 0, sizeof *in);
    *usage = 0;
    double t0 = tw_now_seconds();
    tw_result r = refine_open_scene(a, in, usage, err);
    if (r == TW_OK) {
        unsigned fl = in->info.domain.level + REFINE_FINE_LEVELS;
        in->fine_level = fl > REFINE_FINE_MAX ? REFINE_FINE_MAX : fl;
        if (in->fine_level < in->info.domain.level) in->fine_level = in->info.domain.level;
        double t1 = tw_now_seconds();
        r = refine_read_obs(a, in, err);
        in->obs_seconds = tw_now_seconds() - t1;
    }
    if (r == TW_OK) r = refine_read_truth(a, in, err);
    if (r == TW_OK) r = refine_load_rows(a, in, err);
    if (r == TW_OK && !in->mix)
        r = tw_obs_drop_duplicates(in->obs, in->frames, in->rho, &in->duplicates,
                                   err); /* pixels: see SOLVER.md */
    if (r == TW_OK && in->mix) /* the pixel rows' counterpart: the same view given twice */
        r = tw_obs_mix_drop_repeats(in->obs, in->mix, in->frames, in->rho_ptr,
                                    &in->duplicates, err);
    if (r == TW_OK) r = refine_noise(a, in, err);
    in->seconds = tw_now_seconds() - t0;
    return r;
}

void tw_problem_free(tw_problem *in)
{
    if (!in) return;
    for (size_t f = 0; in->obs && f < in->frames; f++) tw_obs_free(&in->obs[f]);
    for (size_t e = 0; in->held && e < in->frames * in->n_held; e++) tw_obs_free(&in->held[e]);
    for (size_t f = 0; in->mix && f < in->frames; f++) tw_obs_mix_free(&in->mix[f]);
    for (size_t e = 0; in->held_mix && e < in->frames * in->n_held; e++)
        tw_obs_mix_free(&in->held_mix[e]);
    free(in->mix);
    free(in->held_mix);
    free(in->obs);
    free(in->held);
    for (uint32_t w = 0; in->rho && w < in->view_count; w++) tw_csr_free(&in->rho[w]);
    free(in->rho);
    free(in->rho_ptr);
    tw_csr_free(&in->v);
    for (size_t f = 0; in->truth_level && f < in->frames; f++) free(in->truth_level[f]);
    for (size_t f = 0; in->truth_fine && f < in->frames; f++) free(in->truth_fine[f]);
    for (size_t f = 0; in->truth_ref && f < in->frames; f++) free(in->truth_ref[f]);
    free(in->truth_level);
    free(in->truth_fine);
    free(in->truth_ref);
    tw_family_destroy(in->haar_family);
    tw_tensor_release(in->tensor);
    tw_scene_release(in->scene);
    memset(in, 0, sizeof *in);
}

unsigned tw_problem_max_level(const tw_problem *p, long max_level)
{
    const tw_domain *dom = &p->info.domain;
    return max_level >= 0 ? (unsigned)max_level : (dom->level ? dom->level - 1 : 0);
}

tw_refine_opts tw_problem_refine_opts(const tw_problem *p, const tw_problem_solve *s)
{
    return (tw_refine_opts){.method = s->method, .max_level = tw_problem_max_level(p, s->max_level),
                            .max_coeffs = s->max_coeffs, .rank_tol = s->rank_tol,
                            .rank_tol_sigma = s->rank_tol_sigma, .tol_rule = s->tol_rule,
                            .kfold = s->kfold, .noise_sigma = p->sigma, .lambda = s->lambda,
                            .nonneg = s->nonneg, .unobserved_prior = s->unobserved_prior,
                            .grad_steps = s->grad_steps,
                            .grad_lr = s->grad_lr, .grad_target = s->grad_target,
                            .threads = s->threads, .mem_cap = s->mem_cap};
}

/* tw_system_desc.rows_done: the Haar cache holds every column, so the decoded V and ρ̃
 * rows (0.6 GB at 6×32×32) are freed; nothing later reads them (the held-out views and
 * the light metrics render through the scene's reference path). */
static void refine_rows_done(void *user)
{
    tw_problem *in = user;
    for (uint32_t w = 0; in->rho && w < in->view_count; w++) tw_csr_free(&in->rho[w]);
    tw_csr_free(&in->v);
}

void tw_problem_system(tw_problem *p, double eps, size_t cap_bytes, int path, unsigned threads,
                       const char *label, tw_system_desc *d)
{
    *d = (tw_system_desc){.dom = p->info.domain, .v = &p->v, .label = label,
                          .rho = p->rho_ptr, .views = p->view_count, .obs = &p->obs[0],
                          .tensor = p->tensor, .mix = p->mix ? &p->mix[0] : NULL, .eps = eps,
                          .cap_bytes = cap_bytes, .threads = threads, .path = path,
                          .rows_done = refine_rows_done, .rows_user = p};
}

void tw_problem_use_frame(tw_problem *p, size_t f)
{
    if (f > 0) /* same rows as frame 0 (invariant 2): only the right-hand sides change */
        memcpy(p->obs[0].rgb, p->obs[f].rgb, 3 * p->obs[0].count * sizeof *p->obs[0].rgb);
}
