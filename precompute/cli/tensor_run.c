/* tensor_run.c — drive the generator into the tensor writer for one job (one file or one
 * shard of it), with a progress bar, and describe the result (tensor_run_internal.h). */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli/cli_internal.h"
#include "format/common/error_internal.h"
#include "precompute/cli/tensor_run_internal.h"

/* Sink context: the writer and the running totals. */
typedef struct run_sink {
    tw_tensor_writer *w;   /* destination */
    uint64_t entries;      /* entries handed over */
} run_sink;

/* Hands one block to the writer. */
static tw_result run_sink_fn(void *user, const tw_tensor_block_key *key, size_t n,
                             const uint32_t *idx, const double *value,
                             const tw_prune_stats *stats, tw_error *err)
{
    run_sink *s = user;
    s->entries += n;
    return tw_tensor_writer_add_block(s->w, key, n, idx, value, stats, err);
}

/* Progress callback: forwards to the bar. */
static void run_progress(void *user, uint64_t done, uint64_t total)
{
    tw_progress *bar = user;
    bar->total = total;
    tw_progress_update(bar, done);
}

/* Prints a double as JSON (non-finite values as null). */
static void json_num(FILE *fp, double v)
{
    if (isfinite(v)) fprintf(fp, "%.17g", v);
    else fputs("null", fp);
}

/* Writes the prune report as a JSON object; see header. */
void tw_tensor_json_stats(FILE *fp, const tw_prune_stats *s)
{
    fprintf(fp, "{\"kept\": %llu, \"dropped\": %llu, \"kept_energy\": ",
            (unsigned long long)s->kept, (unsigned long long)s->dropped);
    json_num(fp, s->kept_energy);
    fputs(", \"dropped_energy\": ", fp);
    json_num(fp, s->dropped_energy);
    fputs(", \"max_kept\": ", fp);
    json_num(fp, s->max_kept);
    fputs(", \"max_dropped\": ", fp);
    json_num(fp, s->max_dropped);
    fprintf(fp, ", \"blocks_without_entries\": %u}", (unsigned)s->skipped);
}

/* Builds the creation-parameter JSON stored in the file: job description and the exact 2D
 * prune report (identical for every shard and thread count).  Returns malloc'd text. */
static char *run_params(const tw_tensor_spec *sp, tw_family *const fam[3],
                        const tw_gen_summary *g)
{
    char *buf = NULL;
    size_t len = 0;
    FILE *fp = open_memstream(&buf, &len);
    if (!fp) return NULL;
    fprintf(fp, "{\"generator\": \"twgen tensor %s\", \"families\": [", tw_version_string());
    for (int s = 0; s < 3; s++) {
        if (s) fputs(", ", fp);
        tw_cli_json_string(fp, tw_family_name(fam[s]), 0);
    }
    fprintf(fp, "], \"levels\": %u, \"eps\": ", sp->levels);
    json_num(fp, sp->eps);
    fprintf(fp, ", \"form\": \"%s\", \"precision\": \"%s\", \"symmetry\": %u, ",
            sp->form == TW_TENSOR_MATERIALIZED ? "materialized" : "separable",
            sp->precision == TW_PRECISION_F32 ? "f32" : "f64", g->symmetry);
    fputs("\"prune_2d\": ", fp);
    tw_tensor_json_stats(fp, &g->total_2d);
    if (sp->form == TW_TENSOR_SEPARABLE) {
        fputs(", \"prune_1d_factors\": ", fp);
        tw_tensor_json_stats(fp, &g->total_1d);
    }
    fprintf(fp, ", \"blocks\": %llu, \"noise_floor\": {\"relative\": %g, \"absolute\": ",
            (unsigned long long)g->blocks, TW_FACTOR_FLOOR);
    json_num(fp, g->floor);
    fprintf(fp, ", \"removed\": %llu, \"max_removed\": ", (unsigned long long)g->floored);
    json_num(fp, g->max_floored);
    fputs("}, \"max_abs_1d\": ", fp);
    json_num(fp, g->max_1d);
    fputs(", \"connection_residual\": ", fp);
    json_num(fp, g->cc_residual);
    /* placement of the finest scaling functions (docs/CONVENTIONS.md): recorded for mixed
     * triples only, so that single-family files stay byte-identical; with one family the
     * centroid offset is common to the three slots and cancels */
    if ((g->symmetry & (TW_SYM_IJ | TW_SYM_JK)) != (TW_SYM_IJ | TW_SYM_JK)) {
        fputs(", \"placement\": \"centroid\", \"centroid_offset\": [", fp);
        for (int s = 0; s < 3; s++) {
            if (s) fputs(", ", fp);
            json_num(fp, g->centre[s]);
        }
        fputs("], \"tau\": [", fp);
        json_num(fp, g->tau[0]);
        fputs(", ", fp);
        json_num(fp, g->tau[1]);
        fprintf(fp, "], \"tau_grid\": %.17g, \"tau_rounding\": ", ldexp(1.0, -TW_PLACE_DEPTH));
        json_num(fp, g->tau_error);
    }
    fputc('}', fp);
    if (fclose(fp) != 0) {
        free(buf);
        return NULL;
    }
    return buf;
}

/* The stored parameters include the whole job's prune report, which tw_gen_run knows only
 * after its stats pass; so the writer is created lazily, on the first block, from the
 * summary the generator hands to `ready`. */
typedef struct lazy_sink {
    run_sink rs;                       /* writer + totals */
    const tw_tensor_spec *spec;        /* job */
    tw_family *const *fam;             /* families */
    const char *path;                  /* output */
    const tw_gen_summary *pre;         /* summary filled before emission */
    char *params;                      /* params JSON (owned) */
} lazy_sink;

/* Creates the writer with the final params. */
static tw_result lazy_open(lazy_sink *ls, tw_error *err)
{
    ls->params = run_params(ls->spec, ls->fam, ls->pre);
    if (!ls->params) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    tw_tensor_write_options o;
    memset(&o, 0, sizeof o);
    o.size = sizeof o;
    for (int s = 0; s < 3; s++) o.family[s] = ls->fam[s];
    o.levels = ls->spec->levels;
    o.eps = ls->spec->eps;
    o.form = ls->spec->form;
    o.precision = ls->spec->precision;
    o.threads = ls->spec->threads;
    o.params_json = ls->params;
    /* mixed triples are computed at the centroid placement (factor1d.c); recorded as format
     * metadata so readers can tell (single-family files stay byte-identical) */
    if ((ls->pre->symmetry & (TW_SYM_IJ | TW_SYM_JK)) != (TW_SYM_IJ | TW_SYM_JK))
        o.placement = "centroid";
    o.shard_index = ls->spec->shard_index;
    o.shard_count = ls->spec->shard_count;
    return tw_tensor_writer_create(ls->path, &o, &ls->rs.w, err);
}

/* Sink that opens the writer on first use. */
static tw_result lazy_sink_fn(void *user, const tw_tensor_block_key *key, size_t n,
                              const uint32_t *idx, const double *value,
                              const tw_prune_stats *stats, tw_error *err)
{
    lazy_sink *ls = user;
    if (!ls->rs.w) {
        tw_result r = lazy_open(ls, err);
        if (r != TW_OK) return r;
    }
    return run_sink_fn(&ls->rs, key, n, idx, value, stats, err);
}

/* Called by the generator once the job's blocks and stats are known. */
static void lazy_ready(void *user, const tw_gen_summary *s)
{
    lazy_sink *ls = user;
    ls->pre = s;
}

/* Generates one file; see header. */
tw_result tw_tensor_run(const tw_tensor_spec *spec, const char *path, tw_tensor_outcome *out,
                        tw_error *err)
{
    memset(out, 0, sizeof *out);
    double t0 = tw_now_seconds();
    tw_family *fam[3] = {NULL, NULL, NULL};
    tw_result r = TW_OK;
    for (int s = 0; s < 3 && r == TW_OK; s++) {
        r = tw_family_create(spec->family[s], &fam[s], err);
        if (r == TW_OK)
            snprintf(out->families[s], sizeof out->families[s], "%s", tw_family_name(fam[s]));
    }
    if (r != TW_OK) goto done;
    tw_gen_job job;
    memset(&job, 0, sizeof job);
    for (int s = 0; s < 3; s++) {
        job.mask[s].h = tw_family_rec_lo(fam[s]);
        job.mask[s].n = tw_family_length(fam[s]);
    }
    job.levels = spec->levels;
    job.eps = spec->eps;
    job.form = spec->form;
    job.threads = spec->threads ? spec->threads : 1;
    job.shard_index = spec->shard_index;
    job.shard_count = spec->shard_count ? spec->shard_count : 1;
    tw_progress bar;
    tw_progress_start(&bar, "tensor", 1, spec->quiet);
    lazy_sink ls;
    memset(&ls, 0, sizeof ls);
    ls.spec = spec;
    ls.fam = fam;
    ls.path = path;
    job.sink = lazy_sink_fn;
    job.sink_user = &ls;
    job.ready = lazy_ready;
    job.ready_user = &ls;
    job.progress = run_progress;
    job.progress_user = &bar;
    r = tw_gen_run(&job, &out->gen, err);
    tw_progress_finish(&bar);
    if (r == TW_OK && !ls.rs.w) {
        ls.pre = &out->gen; /* a shard with no blocks still gets a file */
        r = lazy_open(&ls, err);
    }
    if (r == TW_OK) r = tw_tensor_writer_finish(ls.rs.w, err);
    tw_tensor_writer_destroy(ls.rs.w);
    free(ls.params);
    out->entries = ls.rs.entries;
    if (r == TW_OK) {
        struct stat st;
        if (stat(path, &st) == 0) out->bytes = (uint64_t)st.st_size;
    }
done:
    for (int s = 0; s < 3; s++) tw_family_destroy(fam[s]);
    out->seconds = tw_now_seconds() - t0;
    return r;
}
