/* refine_report.c — what twsolve refine tells: the trace CSV (one row per refinement step
 * of every frame) and the --json document (per step, per frame, chosen tolerance and why,
 * negative texels, held-out and light errors, time split, memory). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "solver/cli/refine_cmd_internal.h"
#include "solver/cli/scene_report_internal.h"
#include "solver/cli/tensor_reads_internal.h"

/* Prints a double as JSON (null for NaN/Inf). */
static void json_num(double v)
{
    if (isfinite(v)) printf("%.9g", v);
    else printf("null");
}

void refine_trace_csv(FILE *fp, const refine_frame_report *fr, size_t frames)
{
    fprintf(fp, "frame,step,level,offered,kept,columns,cond,residual,misfit,t_columns,t_rank,"
                "t_solve,bytes_decoded\n");
    for (size_t f = 0; f < frames; f++)
        for (size_t s = 0; s < fr[f].res->steps; s++) {
            const tw_refine_step *st = &fr[f].res->trace[s];
            fprintf(fp, "%ld,%u,%u,%zu,%zu,%zu,%.9g,%.9g,%.9g,%.6f,%.6f,%.6f,%llu\n",
                    fr[f].frame < 0 ? 0 : fr[f].frame, st->step, st->level, st->offered,
                    st->kept, st->columns, st->cond, st->residual, st->misfit, st->t_columns,
                    st->t_rank, st->t_solve, (unsigned long long)st->bytes_decoded);
        }
}

/* Prints the steps of one result as a JSON array. */
static void json_steps(const tw_refine_result *r)
{
    printf("[");
    for (size_t s = 0; s < r->steps; s++) {
        const tw_refine_step *st = &r->trace[s];
        printf("%s\n      {\"step\": %u, \"level\": %u, \"offered\": %zu, \"kept\": %zu, "
               "\"rank\": %zu, \"cond\": ", s ? "," : "", st->step, st->level, st->offered,
               st->kept, st->columns);
        json_num(st->cond);
        printf(", \"residual\": ");
        json_num(st->residual);
        printf(", \"misfit\": ");
        json_num(st->misfit);
        printf(", \"t_columns\": %.6f, \"t_rank\": %.6f, \"t_solve\": %.6f, "
               "\"bytes_decoded\": %llu}", st->t_columns, st->t_rank, st->t_solve,
               (unsigned long long)st->bytes_decoded);
    }
    printf("]");
}

/* Prints one frame's object. */
static void json_frame(const refine_args *a, const refine_frame_report *f)
{
    const tw_refine_result *r = f->res;
    printf("{\"frame\": %ld, \"coefficients\": %zu, \"rank\": %zu, \"cond\": ", f->frame, r->n,
           r->rank);
    json_num(r->cond);
    printf(", \"residual\": ");
    json_num(r->residual);
    printf(", \"tol\": ");
    json_num(r->tol);
    printf(", \"lambda\": ");
    json_num(r->lambda);
    printf(", \"sigma\": ");
    if (r->sigma < 0) printf("null");
    else json_num(r->sigma);
    printf(", \"tol_reason\": ");
    tw_cli_json_string(stdout, r->tol_reason, 1);
    printf(", \"negative_texels\": %zu, \"negative_energy\": ", r->negative_texels);
    json_num(r->negative_energy);
    printf(", \"min_texel\": ");
    json_num(r->texel_range[0]);
    printf(", \"max_texel\": ");
    json_num(r->texel_range[1]);
    printf(", \"nonfinite_texels\": %zu", r->nonfinite_texels);
    printf(", \"seconds\": %.6f, \"solver_seconds\": %.6f, \"t_columns\": %.6f, "
           "\"t_rank\": %.6f, \"t_solve\": %.6f, \"mem_bytes\": %zu,\n    \"columns_built\": "
           "%llu, \"columns_reused\": %llu, \"column_seconds\": %.6f, \"blocks_read\": %llu, "
           "\"blocks_total\": %llu, "
           "\"bytes_compressed\": %llu, \"bytes_decoded\": %llu", f->seconds, r->seconds,
           r->t_columns, r->t_rank, r->t_solve, r->mem_bytes,
           (unsigned long long)f->cols.columns, (unsigned long long)f->cols.columns_reused,
           f->cols.seconds,
           (unsigned long long)f->cols.blocks_read, (unsigned long long)f->cols.blocks_total,
           (unsigned long long)f->cols.bytes_compressed,
           (unsigned long long)f->cols.bytes_decoded);
    printf(",\n    \"held_out\": [");
    for (size_t h = 0; h < a->n_held; h++) {
        printf("%s{\"view\": %u, \"rel_rms\": ", h ? ", " : "", a->held[h]);
        json_num(f->held_rms[h]);
        printf(", \"rel_rms_vs\": \"%s\"", a->vertices ? "held-out vertices" : "held-out image");
        if (f->held_truth_rms[h] >= 0) {
            printf(", \"rel_rms_vs_clean_truth\": ");
            json_num(f->held_truth_rms[h]);
        }
        printf("}");
    }
    printf("], \"held_out_seconds\": %.6f", f->held_seconds);
    if (a->truth) {
        printf(", \"light_error_level\": ");
        json_num(f->light_err_level);
        printf(", \"light_error_fine\": ");
        json_num(f->light_err_fine);
        printf(", \"light_error_coarse\": ");
        json_num(f->light_err_coarse);
        printf(", \"light_error_coarse_level\": %d, \"light_near_black\": %s, \"transfer\": {",
               TW_REFINE_COARSE_LEVEL, f->near_black ? "true" : "false");
        for (unsigned p = 0; p < TW_REFINE_PROBES; p++) {
            printf("%s\"%s\": ", p ? ", " : "", tw_refine_probe_name(p));
            json_num(f->transfer[p]);
        }
        printf("}, \"transfer_observed\": {");
        for (unsigned p = 0; p < TW_REFINE_PROBES; p++) {
            printf("%s\"%s\": ", p ? ", " : "", tw_refine_probe_name(p));
            json_num(f->transfer_observed[p]);
        }
        printf("}");
    }
    printf(", \"light_unobserved_fraction\": ");
    json_num(f->cov.unobserved);
    printf(", \"coverage\": {\"level\": %u, \"texels\": %zu, \"unobserved_texels\": %zu, "
           "\"threshold\": ", f->cov.dom.level, f->cov.texels, f->cov.unobserved_texels);
    json_num(f->cov.threshold);
    printf(", \"sigma\": ");
    json_num(f->cov.sigma);
    printf(", \"light_scale\": ");
    json_num(f->cov.scale);
    printf(", \"seconds\": %.6f", f->cov_seconds);
    printf("}, \"unobserved_prior\": \"%s\", \"prior_applied\": %s, \"prior_lambda\": ",
           a->unobserved_prior == TW_PRIOR_ZERO ? "zero"
           : a->unobserved_prior == TW_PRIOR_MEAN ? "mean" : "none",
           r->prior_applied ? "true" : "false");
    json_num(r->prior_lambda);
    printf(", \"sigma_fallback\": %s", r->sigma_fallback ? "true" : "false");
    printf(",\n    \"steps\": ");
    json_steps(r);
    printf("}");
}

void refine_json(const refine_args *a, const refine_inputs *in, const refine_frame_report *fr,
                 size_t frames, double total_seconds, size_t peak_rss)
{
    const tw_scene_info *info = &in->info;
    size_t nobs = in->obs[0].count;
    printf("{\"command\": \"refine\", \"scene\": ");
    tw_scene_json(stdout, in->scene, a->scene, 1);
    printf(", \"tensor\": ");
    if (a->tensor) tw_cli_json_string(stdout, a->tensor, 1);
    else printf("null");
    printf(", \"path\": \"%s\", \"method\": \"%s\", \"tol_rule\": \"%s\", \"domain\": \"%s\", "
           "\"level\": %u, \"family_v\": \"%s\", \"family_rho\": \"%s\", \"family_light\": ",
           a->tensor ? "tensor" : "haar", refine_method_name(a->method),
           refine_tol_rule_name(a->tol_rule), tw_domain_kind_name(info->domain.kind),
           info->domain.level, info->family_v, info->family_rho);
    tw_cli_json_string(stdout, tw_family_name(in->light_family), 1);
    printf(",\n  \"vertices\": %llu, \"views\": [", (unsigned long long)info->vertex_count);
    for (size_t i = 0; i < a->n_views; i++) printf("%s%u", i ? ", " : "", a->views[i]);
    printf("], \"held_out_views\": [");
    for (size_t h = 0; h < a->n_held; h++) printf("%s%u", h ? ", " : "", a->held[h]);
    printf("], \"observations\": %zu, \"masked\": %zu, \"clamped\": %zu, \"duplicates\": %zu, "
           "\"noise_sigma\": ", nobs, in->masked, in->clamped, in->duplicates);
    if (in->sigma < 0) printf("null");
    else json_num(in->sigma);
    printf(", \"sigma_source\": \"%s\", \"sigma_pixels\": ",
           in->sigma_source ? in->sigma_source : "fit");
    if (in->sigma_pixels < 0) printf("null");
    else json_num(in->sigma_pixels);
    printf(", \"sigma_pixels_count\": %zu", in->sigma_pixels_count);
    printf(", \"rows\": \"%s\"", in->mix ? "pixels" : "vertices");
    if (in->mix) {
        const tw_pixel_stats *p = &in->pixels;
        printf(", \"pixels\": {\"surface\": %zu, \"background\": %zu, \"masked\": %zu, "
               "\"silhouette\": %zu, \"grazing\": %zu, \"background_unused\": %zu, "
               "\"vertex_samples\": %zu, \"subpixels\": %ld, \"merged\": %zu}", p->surface,
               p->background, p->masked, p->silhouette, p->grazing, p->unseen,
               in->mix[0].samples.count, a->subpixels, p->merged);
    }
    printf(", \"observation_seconds\": %.6f", in->obs_seconds);
    printf(", \"input_seconds\": %.6f, \"frames\": %zu, \"shard\": [%u, %u], \"shard_source\": "
           "\"%s\",\n  \"results\": [", in->seconds, frames, a->shard.index, a->shard.count,
           a->shard.source[0] ? a->shard.source : "none");
    for (size_t f = 0; f < frames; f++) {
        printf("%s\n   ", f ? "," : "");
        json_frame(a, &fr[f]);
    }
    printf("],\n  ");
    if (in->tensor && frames) { /* the column builder's counters run over all frames */
        const tw_colsrc_stats *c = &fr[frames - 1].cols;
        tw_cli_tensor_reads tr;
        tw_cli_tensor_reads_fill(in->tensor, c->blocks_read, c->bytes_compressed,
                                 c->bytes_decoded, c->decode_seconds, &tr);
        tw_cli_tensor_reads_json(stdout, &tr);
        printf(", ");
    }
    printf("\"first_frame_seconds\": %.6f, \"later_frame_seconds\": ", fr[0].seconds);
    double later = 0;
    for (size_t f = 1; f < frames; f++) later += fr[f].seconds;
    if (frames > 1) printf("%.6f", later / (double)(frames - 1));
    else printf("null");
    printf(", \"total_seconds\": %.6f, \"peak_rss_bytes\": %zu}\n", total_seconds, peak_rss);
}

void refine_pixel_summary(const refine_inputs *in)
{
    const tw_pixel_stats *p = &in->pixels;
    fprintf(stderr, "twsolve refine: pixel rows: %zu surface, %zu background; excluded: %zu "
            "masked, %zu silhouette, %zu grazing, %zu background not used; %zu vertex "
            "samples; %zu rows saved by --merge-triangles\n", p->surface, p->background, p->masked,
            p->silhouette, p->grazing, p->unseen, in->mix ? in->mix[0].samples.count : 0,
            p->merged);
    if (in->sigma_pixels >= 0)
        fprintf(stderr, "twsolve refine: noise sigma from the images alone: %.4g (%zu "
                "residuals; %s)\n", in->sigma_pixels, in->sigma_pixels_count,
                in->sigma_source && !strcmp(in->sigma_source, "pixels")
                    ? "handed to the solve" : "not used by this method");
}
