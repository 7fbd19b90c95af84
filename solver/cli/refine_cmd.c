/* refine_cmd.c — twsolve refine: recover the environment light of a baked scene from
 * observations (images or per-vertex PLYs of one or more views, one or more frames) by
 * hierarchical refinement of the light's wavelet tree or one of its baselines, then write
 * the light, its coefficients and a report.  The steps: parse (refine_args.c), read and
 * check every input (solver/refine/problem.c through refine_problem.c), name the outputs, build the column source and refine
 * each frame (warm-started from the previous one), measure held-out views and light errors,
 * write the staged outputs and commit them together (refine_output.c), report
 * (refine_report.c). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>

#include "cli/cli_internal.h"
#include "format/common/error_internal.h"
#include "solver/cli/commands_internal.h"
#include "format/common/atomic_internal.h"
#include "solver/cli/refine_cmd_internal.h"

/* ---- output names ------------------------------------------------------------------- */

/* Writes the name of frame f's output for `path` into buf: path itself without --frames,
 * its %d expanded when it has one, else "_f%03d" inserted before the extension. */
static void refine_frame_name(const refine_args *a, const char *path, size_t f, char *buf,
                              size_t n)
{
    long v = (long)f;
    char tmp[4200];
    if (!a->frames) {
        snprintf(buf, n, "%s", path);
        return;
    }
    if (refine_pattern(path, &v, 1, tmp, sizeof tmp) == 1) {
        snprintf(buf, n, "%s", tmp);
        return;
    }
    const char *dot = strrchr(tmp, '.'), *slash = strrchr(tmp, '/');
    size_t stem = dot && (!slash || dot > slash) ? (size_t)(dot - tmp) : strlen(tmp);
    snprintf(buf, n, "%.*s_f%03zu%s", (int)stem, tmp, f, tmp + stem);
}

/* Stages one output name (the final name derived by refine_frame_name, with `swap_ext`
 * replacing ".exr" when not NULL) and returns its staging name in *temp. */
static tw_result refine_stage_name(const refine_args *a, tw_atomic_set *st, const char *path,
                                   size_t f, const char *swap_ext, const char **temp,
                                   tw_error *err)
{
    char buf[4200];
    refine_frame_name(a, path, f, buf, sizeof buf - 16);
    if (swap_ext) strcpy(buf + strlen(buf) - 4, swap_ext);
    return tw_atomic_set_add(st, buf, temp, err);
}

/* Names every output of frame f (before anything is computed, so clashes fail early). */
static tw_result refine_plan_frame(const refine_args *a, size_t f, tw_atomic_set *st,
                                   refine_frame_out *fo, tw_error *err)
{
    memset(fo, 0, sizeof *fo);
    tw_result r = TW_OK;
    if (a->out) {
        r = refine_stage_name(a, st, a->out, f, NULL, &fo->exr, err);
        if (r == TW_OK) r = refine_stage_name(a, st, a->out, f, ".png", &fo->png, err);
        if (r == TW_OK && a->truth)
            r = refine_stage_name(a, st, a->out, f, "_truth.png", &fo->strip, err);
    }
    if (r == TW_OK && a->domain_image)
        r = refine_stage_name(a, st, a->domain_image, f, NULL, &fo->domain_image, err);
    if (r == TW_OK && a->coeffs)
        r = refine_stage_name(a, st, a->coeffs, f, NULL, &fo->coeffs, err);
    if (r == TW_OK && a->coverage)
        r = refine_stage_name(a, st, a->coverage, f, NULL, &fo->coverage, err);
    return r;
}

/* ---- progress ----------------------------------------------------------------------- */

/* What the step callback needs. */
typedef struct refine_progress {
    tw_progress bar;          /* the terminal bar (total: the coefficients that may be kept) */
    int verbose;              /* a stderr line per step */
    long frame;               /* frame number (−1: no frames) */
} refine_progress;

/* tw_refine_step_fn: moves the bar and prints the -v line; never stops the run. */
static int refine_on_step(void *user, const tw_refine_step *s)
{
    refine_progress *p = user;
    tw_progress_update(&p->bar, s->columns < p->bar.total ? s->columns : p->bar.total);
    if (p->verbose) {
        char fr[32] = "";
        if (p->frame >= 0) snprintf(fr, sizeof fr, "frame %ld ", p->frame);
        fprintf(stderr, "twsolve refine: %sstep %u (level %u): offered %zu, kept %zu, rank "
                "%zu, cond %.3g, residual %.4g, misfit %.3g, %.3f s columns, %.3f s rank, "
                "%.3f s solve\n", fr, s->step, s->level, s->offered, s->kept, s->columns,
                s->cond, s->residual, s->misfit, s->t_columns, s->t_rank, s->t_solve);
    }
    return 0;
}

/* ---- the run ------------------------------------------------------------------------ */

/* What one run holds between its steps (refine_run_free releases). */
typedef struct refine_run {
    refine_inputs in;              /* every input */
    tw_atomic_set stage;            /* staged outputs */
    refine_frame_out *fo;          /* frames: output names */
    tw_refine_result *res;         /* frames: results */
    refine_frame_report *rep;      /* frames: measurements */
    tw_colsrc *cs;                 /* the column builder */
    tw_system_desc desc;           /* what it borrows */
    float *texels;                 /* the light at its level (one frame at a time) */
    float *fine;                   /* the light at the fine level (truth errors) */
    const char *trace_temp;        /* staging name of --trace, or NULL */
} refine_run;

/* Allocates the per-frame arrays and names every output. */
static tw_result refine_plan(const refine_args *a, refine_run *run, tw_error *err)
{
    size_t frames = run->in.frames;
    tw_domain fine;
    tw_domain_init(&fine, run->in.info.domain.kind, run->in.fine_level);
    run->fo = calloc(frames, sizeof *run->fo);
    run->res = calloc(frames, sizeof *run->res);
    run->rep = calloc(frames, sizeof *run->rep);
    run->texels = malloc(3 * tw_domain_texels(&run->in.info.domain) * sizeof *run->texels);
    run->fine = malloc(3 * tw_domain_texels(&fine) * sizeof *run->fine);
    if (!run->fo || !run->res || !run->rep || !run->texels || !run->fine)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu frames", frames);
    tw_result r = TW_OK;
    for (size_t f = (size_t)a->frame_lo; f < (size_t)a->frame_hi && r == TW_OK; f++)
        r = refine_plan_frame(a, f, &run->stage, &run->fo[f], err);
    if (r == TW_OK && a->trace) r = tw_atomic_set_add(&run->stage, a->trace, &run->trace_temp, err);
    return r;
}

/* Returns the coefficients the refinement may keep at most (the progress bar's total). */
static uint64_t refine_possible(const refine_args *a, const tw_domain *dom, unsigned max_level)
{
    uint64_t side = (uint64_t)2 << max_level, n = (uint64_t)tw_domain_faces(dom) * side * side;
    if (side > tw_domain_side(dom)) n = tw_domain_texels(dom);
    return a->max_coeffs && (uint64_t)a->max_coeffs < n ? (uint64_t)a->max_coeffs : n;
}

/* Refines frame f (warm-started from frame f − 1 when this run refined it, unless
 * --independent-frames), then measures it. */
static tw_result refine_frame(const refine_args *a, unsigned threads, refine_run *run,
                              size_t f, tw_error *err)
{
    refine_inputs *in = &run->in;
    const tw_domain *dom = &in->info.domain;
    unsigned max_level = tw_problem_max_level(in, a->max_level);
    tw_problem_use_frame(in, f);
    refine_progress prog = {.verbose = a->verbose, .frame = a->frames ? (long)f : -1};
    char label[32];
    snprintf(label, sizeof label, a->frames ? "refine f%zu" : "refine", f);
    tw_progress_start(&prog.bar, label, refine_possible(a, dom, max_level), a->quiet || a->json);
    tw_problem_solve ps = {.method = a->method, .max_level = a->max_level,
                           .max_coeffs = (size_t)a->max_coeffs, .rank_tol = a->rank_tol,
                           .rank_tol_sigma = a->rank_tol_sigma, .tol_rule = a->tol_rule,
                           .kfold = (unsigned)a->kfold, .lambda = a->lambda,
                           .nonneg = a->nonneg,
                           .unobserved_prior = a->unobserved_prior, .grad_steps = (unsigned)a->grad_steps,
                           .grad_lr = a->grad_lr, .grad_target = a->grad_target,
                           .threads = threads, .mem_cap = (size_t)a->mem_mb << 20};
    tw_refine_opts o = tw_problem_refine_opts(in, &ps);
    o.warm = f > (size_t)a->frame_lo && !a->independent ? &run->res[f - 1] : NULL;
    o.on_step = refine_on_step, o.user = &prog;
    refine_frame_report *rep = &run->rep[f];
    *rep = (refine_frame_report){.frame = a->frames ? (long)f : -1, .res = &run->res[f],
                                 .light_err_level = -1, .light_err_fine = -1,
                                 .light_err_coarse = -1, .transfer = {-1, -1, -1},
                                 .transfer_observed = {-1, -1, -1}};
    double t0 = tw_now_seconds();
    tw_result r = tw_refine_run(run->cs, &o, &run->res[f], err);
    rep->seconds = tw_now_seconds() - t0;
    tw_progress_finish(&prog.bar);
    if (r != TW_OK) return r;
    int pix_sigma = in->sigma_source && !strcmp(in->sigma_source, "pixels");
    if (run->res[f].sigma_fallback && !pix_sigma) /* loud, whatever -q or --json: the
                                                     user's noise was misjudged */
        fprintf(stderr, "twsolve refine: WARNING: %sthe given noise sigma is below what the "
                "model fits (model error above the noise): %s\n", a->frames ? "this frame: " : "",
                run->res[f].tol_reason);
    else if (run->res[f].sigma_fallback && !a->quiet) /* the images' own estimate: expected
                                                         whenever the model errs more */
        fprintf(stderr, "twsolve refine: note: %sthe noise sigma estimated from the pixels is "
                "below what the model fits (model error above the camera noise, or noise not "
                "independent per pixel, e.g. drawn on the vertices), so the fit's sigma is used "
                "(sigma_fallback in --json): %s\n", a->frames ? "this frame: " : "",
                run->res[f].tol_reason);
    tw_colsrc_get_stats(run->cs, &rep->cols);
    r = tw_refine_light_texels(&run->res[f], in->light_family, dom->level, run->texels, err);
    if (r == TW_OK) /* which directions the views saw (refine_coverage.c) */
        r = refine_coverage_frame(a, run->cs, &run->res[f], max_level, run->fo[f].coverage, rep,
                                  err);
    for (size_t h = 0; h < a->n_held && r == TW_OK; h++) {
        double secs = 0;
        size_t e = f * a->n_held + h;
        refine_bar bar = {.quiet = a->quiet || a->json};
        r = tw_problem_heldout_error(in, &run->res[f], a->held[h], &in->held[e],
                                     in->held_mix ? &in->held_mix[e] : NULL,
                                     in->truth_ref ? in->truth_ref[f] : NULL, threads,
                                     refine_bar_progress, &bar, &rep->held_rms[h],
                                     &rep->held_truth_rms[h], &secs, err);
        rep->held_seconds += secs;
    }
    if (r == TW_OK && a->truth) {
        tw_domain fine;
        tw_domain_init(&fine, dom->kind, in->fine_level);
        rep->light_err_level = tw_refine_light_error(dom, run->texels, in->truth_level[f]);
        r = tw_refine_light_texels(&run->res[f], in->light_family, in->fine_level, run->fine, err);
        if (r == TW_OK)
            rep->light_err_fine = tw_refine_light_error(&fine, run->fine, in->truth_fine[f]);
        rep->light_err_coarse = tw_refine_light_error_coarse(dom, run->texels, in->truth_level[f],
                                                             TW_REFINE_COARSE_LEVEL);
        rep->near_black = rep->light_err_level >= TW_REFINE_NEAR_BLACK;
        if (r == TW_OK) { /* probes at two levels finer than the light (solver/refine/metrics.c) */
            unsigned solve[REFINE_MAX_INPUTS];
            size_t ns = 0;
            for (size_t i = 0; i < a->n_views; i++) {
                int held = 0;
                for (size_t h = 0; h < a->n_held; h++) held |= a->held[h] == a->views[i];
                if (!held) solve[ns++] = a->views[i];
            }
            double dir[3];
            tw_refine_view_direction(in->scene, solve, ns, dir);
            r = tw_refine_transfer(dir, &fine, in->truth_fine[f], run->fine, dom->level + 2,
                                   threads, rep->transfer, err);
            if (r == TW_OK)
                r = tw_refine_transfer_observed(&rep->cov, dir, &fine, in->truth_fine[f], run->fine,
                                                dom->level + 2, threads, rep->transfer_observed,
                                                err);
        }
        if (r == TW_OK && rep->near_black) /* loud, whatever -q or --json */
            fprintf(stderr, "twsolve refine: WARNING: %sthe recovered light is no better than "
                    "a black map against --truth (light error %.3g at level %u; a black map "
                    "scores 1.0): the views do not determine it at this level; judge it by "
                    "the coarse error (%.3g at level %u) and the probes\n",
                    a->frames ? "this frame: " : "", rep->light_err_level, dom->level,
                    rep->light_err_coarse, TW_REFINE_COARSE_LEVEL);
    }
    refine_coeff_meta meta = {.scene = a->scene, .method = refine_method_name(a->method),
                              .frame = a->frames ? (long)f : -1};
    if (r == TW_OK)
        r = refine_write_frame(a, in, &run->res[f], run->texels, &run->fo[f], &meta, err);
    return r;
}

/* Writes the trace CSV under its staging name. */
static tw_result refine_write_trace(const refine_args *a, refine_run *run, tw_error *err)
{
    const char *temp = run->trace_temp;
    FILE *fp = fopen(temp, "w");
    if (!fp) return tw_error_set(err, TW_ERR_IO, "cannot write %s", temp);
    refine_trace_csv(fp, run->rep + a->frame_lo, (size_t)(a->frame_hi - a->frame_lo));
    if (fclose(fp) != 0) return tw_error_set(err, TW_ERR_IO, "cannot write %s", temp);
    return TW_OK;
}

/* Prints the closing stderr lines of a run without --json. */
static void refine_summary(const refine_args *a, const refine_run *run, double total)
{
    if (a->quiet || a->json) return;
    for (size_t f = (size_t)a->frame_lo; f < (size_t)a->frame_hi; f++) {
        const tw_refine_result *r = &run->res[f];
        char fr[32] = "";
        if (a->frames) snprintf(fr, sizeof fr, "frame %zu: ", f);
        fprintf(stderr, "twsolve refine: %s%s, %zu coefficients (rank %zu, cond %.3g), "
                "residual %.4g, tol %.3g (%s), %zu negative texels (min %.4g), %.3f s\n", fr,
                refine_method_name(a->method), r->n, r->rank, r->cond, r->residual, r->tol,
                r->tol_reason, r->negative_texels, r->texel_range[0], run->rep[f].seconds);
        for (size_t h = 0; h < a->n_held; h++)
        {
            fprintf(stderr, "twsolve refine: %sheld-out view %u: relative RMS %.4g vs held-out "
                    "%s", fr, a->held[h], run->rep[f].held_rms[h],
                    a->vertices ? "vertices" : "image");
            if (run->rep[f].held_truth_rms[h] >= 0)
                fprintf(stderr, ", %.4g vs clean truth", run->rep[f].held_truth_rms[h]);
            fputc('\n', stderr);
        }
        if (a->truth)
            fprintf(stderr, "twsolve refine: %slight error %.4g at level %u, %.4g against the "
                    "map\n", fr, run->rep[f].light_err_level, run->in.info.domain.level,
                    run->rep[f].light_err_fine);
        if (a->truth)
            fprintf(stderr, "twsolve refine: %slight error %.4g low-passed to level %d; probe "
                    "spheres (mean training direction): lambert %.4g, ggx 0.3 %.4g, ggx 0.1 "
                    "%.4g\n", fr, run->rep[f].light_err_coarse, TW_REFINE_COARSE_LEVEL,
                    run->rep[f].transfer[0], run->rep[f].transfer[1], run->rep[f].transfer[2]);
        fprintf(stderr, "twsolve refine: %s%.3g of the light's directions unobserved (level %u)",
                fr, run->rep[f].cov.unobserved, run->rep[f].cov.dom.level);
        if (a->truth)
            fprintf(stderr, "; probes over the observed directions: lambert %.4g, ggx 0.3 %.4g, "
                    "ggx 0.1 %.4g", run->rep[f].transfer_observed[0],
                    run->rep[f].transfer_observed[1], run->rep[f].transfer_observed[2]);
        fputc('\n', stderr);
    }
    fprintf(stderr, "twsolve refine: %zu observations (%zu repeats dropped), total %.3f s\n",
            run->in.obs[0].count, run->in.duplicates, total);
    if (run->in.mix) refine_pixel_summary(&run->in);
}

/* Releases everything a run holds; staged files not committed are removed. */
static void refine_run_free(refine_run *run)
{
    for (size_t f = 0; run->res && f < run->in.frames; f++) tw_refine_result_free(&run->res[f]);
    for (size_t f = 0; run->rep && f < run->in.frames; f++) tw_coverage_free(&run->rep[f].cov);
    free(run->res);
    free(run->rep);
    free(run->fo);
    free(run->texels);
    free(run->fine);
    tw_colsrc_destroy(run->cs);
    tw_atomic_set_abort(&run->stage);
    refine_inputs_free(&run->in);
}

/* Returns the peak resident set of the process in bytes. */
static size_t refine_peak_rss(void)
{
    struct rusage ru;
    return getrusage(RUSAGE_SELF, &ru) == 0 ? (size_t)ru.ru_maxrss * 1024 : 0;
}

int twsolve_cmd_refine(int argc, char **argv)
{
    refine_args a;
    int pr = refine_parse(argc, argv, &a);
    if (pr != 0) {
        if (pr == 1) refine_usage(stdout);
        else tw_cli_see_help("twsolve refine");
        refine_args_free(&a);
        return pr == 1 ? TW_EXIT_OK : TW_EXIT_USAGE;
    }
    unsigned threads = tw_cli_threads(a.threads);
    double t0 = tw_now_seconds();
    tw_error err = {0};
    refine_run run = {0};
    int usage = 0;
    tw_result r = refine_inputs_open(&a, &run.in, &usage, &err);
    if (r == TW_OK) r = refine_plan(&a, &run, &err);
    char label[96];
    snprintf(label, sizeof label, "twsolve refine at --budget-v %ld, --budget-rho %ld",
             a.budget_v, a.budget_rho);
    if (r == TW_OK) {
        tw_problem_system(&run.in, a.eps, (size_t)a.mem_mb << 20, a.columns, threads, label,
                          &run.desc);
        r = tw_colsrc_create(&run.desc, &run.cs, &err);
    }
    for (size_t f = (size_t)a.frame_lo; r == TW_OK && f < (size_t)a.frame_hi; f++)
        r = refine_frame(&a, threads, &run, f, &err);
    if (r == TW_OK && a.trace) r = refine_write_trace(&a, &run, &err);
    if (r == TW_OK) r = tw_atomic_set_commit(&run.stage, &err);
    int rc = TW_EXIT_OK;
    if (r == TW_OK) {
        double total = tw_now_seconds() - t0;
        if (a.json)
            refine_json(&a, &run.in, run.rep + a.frame_lo, (size_t)(a.frame_hi - a.frame_lo),
                        total, refine_peak_rss());
        refine_summary(&a, &run, total);
        if (fflush(stdout) != 0) rc = TW_EXIT_FAILURE;
    } else {
        fprintf(stderr, "twsolve refine: %s\n", err.message[0] ? err.message : "failed");
        rc = usage ? TW_EXIT_USAGE : TW_EXIT_FAILURE;
    }
    refine_run_free(&run);
    refine_args_free(&a);
    return rc;
}
