/* bench_cmd.c — twsolve bench: error against run time.  For every light, every run (a baked
 * scene with a tensor file, or a Haar scene on the closed-form path) and every combination
 * of the V, ρ̃ and light budgets and ε, render all vertices, time the vertex loop and
 * measure the relative RMS error against the reference path (no wavelets).  Writes a CSV,
 * a Markdown table (per family: fastest configuration within 1% and 5% error, smallest
 * error) and an SVG log-log plot of error against time per vertex, one curve per family. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/atomic_internal.h"
#include "cli/cli_internal.h"
#include "io/latlong.h"
#include "format/common/error_internal.h"
#include "solver/cli/bench_plot_internal.h"
#include "solver/cli/commands_internal.h"
#include "solver/cli/reference_run_internal.h"
#include "solver/cli/tensor_reads_internal.h"
#include "solver/render/eval_internal.h"
#include "solver/render/job_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

#define BENCH_MAX_LIST 32
#define BENCH_MAX_RUNS 64
#define BENCH_MAX_LIGHTS 8

/* Prints the usage of twsolve bench to fp. */
static void bench_usage(FILE *fp)
{
    fprintf(fp,
        "usage: twsolve bench --light MAP [--light MAP...] --run SCENE.tws:TENSOR.twt|haar\n"
        "                     [--run ...] [options]\n\n"
        "Relative RMS error against the reference path, and time per vertex, over budgets.\n"
        "  --light FILE        environment map (repeatable, up to %d)\n"
        "  --run S:T           scene S rendered with tensor file T, or S:haar for the Haar\n"
        "                      closed form (repeatable, up to %d)\n"
        "  --budget-v LIST     V coefficients kept per vertex, comma list (0 = stored; 0)\n"
        "  --budget-rho LIST   rho coefficients kept per vertex (0)\n"
        "  --budget-l LIST     light coefficients kept over the domain (0 = all; 0)\n"
        "  --eps LIST          tensor entries with |C| <= eps ignored (0)\n"
        "  --stride K          reference and error on every K-th vertex (1)\n"
        "  --ref-sub S         reference sample points per texel side (1)\n"
        "  --mem-mb N          tensor contraction memory cap (1024)\n"
        "  --min-seconds S     repeat each vertex loop for at least S seconds and report\n"
        "                      the fastest pass (0.2)\n"
        "  --csv FILE --table FILE.md --svg FILE   outputs (atomic)\n"
        "  --clamp-negative    clamp negative light pixels to 0 instead of failing\n"
        "  --latlong-convention C  axes of lat-long --light maps: openexr (default),\n"
        "                      mitsuba, blender or pbrt (docs/CONVENTIONS.md)\n"
        "  --threads N         worker threads (0 = all cores, default)\n"
        "  -q, -v              quiet / verbose\n"
        "Exit status: 0 ok, 1 failure, 2 usage.\n", BENCH_MAX_LIGHTS, BENCH_MAX_RUNS);
}

/* A run: a scene and how to render it. */
typedef struct bench_run {
    const char *scene;   /* scene path */
    const char *tensor;  /* tensor path, or NULL for the Haar path */
} bench_run;

/* Parsed flags. */
typedef struct bench_args {
    const char *light[BENCH_MAX_LIGHTS]; /* light paths */
    size_t nlight;
    bench_run run[BENCH_MAX_RUNS];       /* runs */
    size_t nrun;
    long bv[BENCH_MAX_LIST], br[BENCH_MAX_LIST], bl[BENCH_MAX_LIST]; /* budget lists */
    size_t nbv, nbr, nbl;
    double eps[BENCH_MAX_LIST];          /* ε list */
    size_t neps;
    long stride, ref_sub, mem_mb, threads;
    double min_seconds;                  /* --min-seconds: timing repetitions */
    const char *csv, *table, *svg;       /* outputs */
    int quiet, verbose;
    int clamp;                           /* --clamp-negative */
    int latlong;                         /* --latlong-convention (io/latlong.h) */
} bench_args;

/* Parses a comma list into longs (dbl NULL: integers in [0, 2^30]) or doubles (lng NULL:
 * numbers in [0, 1e30]), at most BENCH_MAX_LIST; returns the count, or -1 after the message
 * (tw_cli_parse_long_list). */
static int parse_list(const char *flag, const char *s, long *lng, double *dbl)
{
    return lng ? tw_cli_parse_long_list("twsolve bench", flag, s, 0, 1L << 30, BENCH_MAX_LIST, lng)
               : tw_cli_parse_double_list("twsolve bench", flag, s, 0, 1e30, BENCH_MAX_LIST, dbl);
}

/* Parses argv into *a; returns -1 (usage), 1 (--help) or 0. */
static int bench_parse(int argc, char **argv, bench_args *a)
{
    static const char *prog = "twsolve bench";
    memset(a, 0, sizeof *a);
    a->stride = 1, a->ref_sub = 1, a->mem_mb = 1024, a->min_seconds = 0.2;
    static const tw_cli_flag flags[] = {
        {"-h", 0}, {"--help", 0}, {"-q", 0}, {"-v", 0}, {"--clamp-negative", 0},
        {"--light", 1}, {"--run", 1}, {"--budget-v", 1}, {"--budget-rho", 1}, {"--budget-l", 1},
        {"--eps", 1}, {"--stride", 1}, {"--min-seconds", 1}, {"--ref-sub", 1}, {"--mem-mb", 1},
        {"--threads", 1}, {"--latlong-convention", 1}, {"--csv", 1}, {"--table", 1},
        {"--svg", 1}};
    int n;
    for (int i = 1; i < argc; i++) {
        const char *f = argv[i], *val = i + 1 < argc ? argv[i + 1] : NULL;
        const tw_cli_flag *fl =
            tw_cli_flag_lookup(prog, flags, sizeof flags / sizeof *flags, f, val != NULL);
        if (!fl) return -1;
        if (!strcmp(f, "--help") || !strcmp(f, "-h")) return 1;
        else if (!strcmp(f, "-q")) { a->quiet = 1; continue; }
        else if (!strcmp(f, "-v")) { a->verbose = 1; continue; }
        else if (!strcmp(f, "--clamp-negative")) { a->clamp = 1; continue; }
        i += fl->valued;
        if (!strcmp(f, "--light")) {
            if (a->nlight == BENCH_MAX_LIGHTS) { fprintf(stderr, "%s: too many --light\n", prog); return -1; }
            a->light[a->nlight++] = val;
        } else if (!strcmp(f, "--run")) {
            const char *colon = strrchr(val, ':');
            if (!colon || colon == val || !colon[1]) {
                fprintf(stderr, "%s: --run: '%s' is not SCENE:TENSOR or SCENE:haar\n", prog, val);
                return -1;
            }
            if (a->nrun == BENCH_MAX_RUNS) { fprintf(stderr, "%s: too many --run\n", prog); return -1; }
            char *scene = strndup(val, (size_t)(colon - val)); /* freed by bench_args_free */
            a->run[a->nrun].scene = scene;
            a->run[a->nrun].tensor = strcmp(colon + 1, "haar") ? colon + 1 : NULL;
            a->nrun++;
        } else if (!strcmp(f, "--budget-v")) {
            if ((n = parse_list(f, val, a->bv, NULL)) < 0) return -1;
            a->nbv = (size_t)n;
        } else if (!strcmp(f, "--budget-rho")) {
            if ((n = parse_list(f, val, a->br, NULL)) < 0) return -1;
            a->nbr = (size_t)n;
        } else if (!strcmp(f, "--budget-l")) {
            if ((n = parse_list(f, val, a->bl, NULL)) < 0) return -1;
            a->nbl = (size_t)n;
        } else if (!strcmp(f, "--eps")) {
            if ((n = parse_list(f, val, NULL, a->eps)) < 0) return -1;
            a->neps = (size_t)n;
        } else if (!strcmp(f, "--stride")) {
            if (tw_cli_parse_long(prog, f, val, 1, 1L << 30, &a->stride)) return -1;
        } else if (!strcmp(f, "--min-seconds")) {
            if (tw_cli_parse_double(prog, f, val, 0, 3600, &a->min_seconds)) return -1;
        } else if (!strcmp(f, "--ref-sub")) {
            if (tw_cli_parse_long(prog, f, val, 1, 8, &a->ref_sub)) return -1;
        } else if (!strcmp(f, "--mem-mb")) {
            if (tw_cli_parse_long(prog, f, val, 1, 1L << 20, &a->mem_mb)) return -1;
        } else if (!strcmp(f, "--threads")) {
            if (tw_cli_parse_long(prog, f, val, 0, 4096, &a->threads)) return -1;
        } else if (!strcmp(f, "--latlong-convention")) {
            if (tw_latlong_convention_flag(prog, val, &a->latlong)) return -1;
        } else if (!strcmp(f, "--csv")) a->csv = val;
        else if (!strcmp(f, "--table")) a->table = val;
        else if (!strcmp(f, "--svg")) a->svg = val;
        else {
            tw_cli_unknown_flag(prog, f);
            return -1;
        }
    }
    if (!a->nlight || !a->nrun) {
        fprintf(stderr, "%s: at least one --light and one --run are required\n", prog);
        return -1;
    }
    if (!a->nbv) a->nbv = 1;
    if (!a->nbr) a->nbr = 1;
    if (!a->nbl) a->nbl = 1;
    if (!a->neps) a->neps = 1;
    return 0;
}

/* A cached reference: per light and mesh. */
typedef struct bench_ref {
    size_t light;        /* light number */
    char key[768];       /* mesh identity: source, vertices, L_ref, BRDF, eye, seed */
    double *rgb;         /* 3·vertices */
} bench_ref;

/* Returns the base name of a path (borrowed). */
static const char *base_name(const char *p)
{
    const char *s = strrchr(p, '/');
    return s ? s + 1 : p;
}

/* Writes the CSV of all rows to path (atomic). */
static int write_csv(const char *path, const bench_row *rows, size_t n, tw_error *err)
{
    tw_atomic_file af;
    if (tw_atomic_open(&af, path, err) != TW_OK) return -1;
    fprintf(af.fp, "mesh,light,label,path,family_v,family_l,family_rho,level,budget_v,"
                   "budget_rho,budget_l,eps,vertices,mean_nnz_v,mean_nnz_rho,light_kept,"
                   "setup_s,eval_s,us_per_vertex,cpu_us_per_vertex,mevals_per_s_per_core,rel_rms,"
                   "blocks_read,blocks_total,bytes_compressed,bytes_decompressed,tensor_bytes,"
                   "threads,mean_cells,tensor_bytes_read,tensor_fraction_read,tensor_decode_s\n");
    for (size_t i = 0; i < n; i++) {
        const bench_row *r = &rows[i];
        fprintf(af.fp, "%s,%s,%s,%s,%s,%s,%s,%u,%ld,%ld,%ld,%g,%zu,%.2f,%.2f,%zu,%.6f,%.6f,"
                "%.6g,%.6g,%.6g,%.6g,%llu,%llu,%llu,%llu,%llu,%u,%.1f,%llu,%.6f,%.6f\n", r->mesh,
                r->light, r->label, r->path, r->fv, r->fl, r->fr, r->level, r->bv, r->br, r->bl, r->eps,
                r->vertices, r->nnz_v, r->nnz_rho, r->light_kept, r->setup_s, r->eval_s,
                r->us_per_vertex, r->cpu_us, r->cpu_us > 0 ? 1.0 / r->cpu_us : 0.0, r->err,
                (unsigned long long)r->blocks, (unsigned long long)r->blocks_total,
                (unsigned long long)r->bytes_comp, (unsigned long long)r->bytes_dec,
                (unsigned long long)r->tensor_bytes, r->threads, r->cells,
                (unsigned long long)r->bytes_read,
                r->tensor_bytes ? (double)r->bytes_read / (double)r->tensor_bytes : 0.0,
                r->decode_s);
    }
    return tw_atomic_commit(&af, err) == TW_OK ? 0 : -1;
}

static int bench_execute(const bench_args *args);

/* Frees the scene paths bench_parse duplicated. */
static void bench_args_free(bench_args *a)
{
    for (size_t i = 0; i < a->nrun; i++) free((char *)a->run[i].scene);
    a->nrun = 0;
}

/* twsolve bench: parses the flags, runs the sweep, frees what parsing allocated; returns the
 * exit status (0 ok, 1 failure, 2 usage). */
int twsolve_cmd_bench(int argc, char **argv)
{
    bench_args a;
    int pr = bench_parse(argc, argv, &a), rc;
    if (pr == 1) {
        bench_usage(stdout);
        rc = TW_EXIT_OK;
    } else if (pr < 0) {
        tw_cli_see_help("twsolve bench");
        rc = TW_EXIT_USAGE;
    } else if (tw_cli_check_outputs("twsolve bench", (const char *[]){a.csv, a.table, a.svg},
                                    3)) {
        rc = TW_EXIT_FAILURE;
    } else {
        rc = bench_execute(&a);
    }
    bench_args_free(&a);
    return rc;
}

/* The sweep's state: the flags, the rows measured so far and the cached references. */
typedef struct bench_sweep {
    const bench_args *a;
    unsigned threads;                    /* worker threads */
    bench_row *rows;                     /* cap rows */
    size_t nrows, cap;
    bench_ref refs[BENCH_MAX_RUNS * BENCH_MAX_LIGHTS];
    size_t nrefs;
} bench_sweep;

/* One opened run: scene, tensor (NULL: Haar path), its V and ρ̃ rows cut to every budget
 * (once: the cut sorts every row, and does not depend on the light), and names. */
typedef struct bench_open {
    const bench_run *run;
    tw_scene *scene;
    tw_tensor *tensor;
    tw_scene_info info;
    tw_csr vb[BENCH_MAX_LIST], rb[BENCH_MAX_LIST]; /* rows at budget bv[i], br[i] */
    size_t ivmax, irmax; /* the largest budgets (the shared contraction covers their sets) */
    size_t nv;           /* vertices */
    const char *fl;      /* light family name */
    char label[200];     /* "V/L/ρ̃ families", " (tree)" for the Haar path */
} bench_open;

/* One light of a run: its texels, the reference and the output buffer. */
typedef struct bench_lit {
    size_t li;           /* light number */
    const double *ref;   /* reference RGB (borrowed from the sweep's cache) */
    float *tex;          /* light texels (owned) */
    double *rgb;         /* render output, 3·vertices (owned) */
} bench_lit;

/* Returns the index of the largest of n budgets; a 0 (= all stored) beats every count. */
static size_t budget_largest(const long *b, size_t n)
{
    size_t m = 0;
    for (size_t k = 0; k < n; k++) {
        if (b[k] == 0) return k;
        if (b[k] > b[m]) m = k;
    }
    return m;
}

/* Cuts the stored rows of `which` (TW_SCENE_V or TW_SCENE_RHO) of scene s to each of the n
 * budgets into out[]; 0 or -1 with err. */
static int load_budgets(tw_scene *s, int which, const long *budget, size_t n, tw_csr *out,
                        tw_error *err)
{
    tw_csr all = {0};
    if (tw_scene_load_all(s, which, &all, err) != TW_OK) return -1;
    int rc = 0;
    for (size_t k = 0; k < n && !rc; k++)
        if (tw_csr_truncate(&all, (size_t)budget[k], &out[k], err) != TW_OK) rc = -1;
    tw_csr_free(&all);
    return rc;
}

/* Opens run->scene (and its tensor) and cuts its V and ρ̃ rows to every budget of a into *o;
 * 0 or -1 with err. */
static int bench_open_run(const bench_args *a, const bench_run *run, bench_open *o,
                          tw_error *err)
{
    *o = (bench_open){.run = run, .info = {.size = sizeof o->info}};
    if (tw_scene_open(run->scene, &o->scene, err) != TW_OK ||
        tw_scene_get_info(o->scene, &o->info) != TW_OK)
        return -1;
    if (run->tensor && tw_tensor_open(run->tensor, NULL, &o->tensor, err) != TW_OK) return -1;
    if (load_budgets(o->scene, TW_SCENE_V, a->bv, a->nbv, o->vb, err) ||
        load_budgets(o->scene, TW_SCENE_RHO, a->br, a->nbr, o->rb, err))
        return -1;
    o->ivmax = budget_largest(a->bv, a->nbv);
    o->irmax = budget_largest(a->br, a->nbr);
    o->nv = (size_t)o->info.vertex_count;
    o->fl = o->tensor ? tw_family_name(tw_tensor_family(o->tensor, 1)) : "haar";
    snprintf(o->label, sizeof o->label, "%.60s/%.60s/%.60s%s", o->info.family_v, o->fl,
             o->info.family_rho, o->tensor ? "" : " (tree)");
    return 0;
}

/* Releases what bench_open_run opened and loaded. */
static void bench_close_run(bench_open *o)
{
    for (size_t k = 0; k < BENCH_MAX_LIST; k++) {
        tw_csr_free(&o->vb[k]);
        tw_csr_free(&o->rb[k]);
    }
    tw_tensor_release(o->tensor);
    tw_scene_release(o->scene);
}

/* Returns the reference of run o under light li, computed on first use and cached per mesh
 * identity (source, vertices, L_ref, BRDF, eye, seed, rays) and light; NULL with err. */
static const double *bench_reference(bench_sweep *sw, const bench_open *o, size_t li,
                                     tw_error *err)
{
    const bench_args *a = sw->a;
    const tw_scene_info *in = &o->info;
    char key[768];
    snprintf(key, sizeof key, "%s|%zu|%u|%s|%.9g,%.9g,%.9g|%llu|%u", in->source, o->nv,
             in->reference_level, in->brdf.spec, in->eye[0], in->eye[1], in->eye[2],
             (unsigned long long)in->seed, in->rays_per_texel);
    for (size_t k = 0; k < sw->nrefs; k++)
        if (sw->refs[k].light == li && !strcmp(sw->refs[k].key, key)) return sw->refs[k].rgb;
    double secs = 0, *ref = calloc(3 * (o->nv ? o->nv : 1), sizeof *ref);
    if (!ref) {
        tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the reference");
        return NULL;
    }
    tw_ref_run rq = {.light = a->light[li], .clamp_negative = a->clamp, .latlong = a->latlong, .sub = (unsigned)a->ref_sub,
                     .stride = (size_t)a->stride, .threads = sw->threads, .quiet = a->quiet};
    if (tw_ref_run_scene(o->scene, in, o->run->scene, &rq, ref, &secs, err) != TW_OK) {
        free(ref);
        return NULL;
    }
    if (!a->quiet)
        fprintf(stderr, "twsolve bench: reference %s under %s: %.2f s (%zu vertices)\n",
                base_name(o->run->scene), base_name(a->light[li]), secs,
                (o->nv + (size_t)a->stride - 1) / (size_t)a->stride);
    bench_ref *r = &sw->refs[sw->nrefs++];
    r->light = li;
    snprintf(r->key, sizeof r->key, "%s", key);
    r->rgb = ref;
    return ref;
}

/* Frees a light's buffers. */
static void bench_lit_free(bench_lit *l)
{
    free(l->rgb);
    free(l->tex);
}

/* Prepares light li of run o: reference, texels and output buffer; 0 or -1 with err. */
static int bench_lit_open(bench_sweep *sw, const bench_open *o, size_t li, bench_lit *l,
                          tw_error *err)
{
    const bench_args *a = sw->a;
    *l = (bench_lit){.li = li};
    if (!(l->ref = bench_reference(sw, o, li, err))) return -1;
    if (tw_light_load_texels_conv(a->light[li], &o->info.domain, a->clamp, a->latlong, &l->tex,
                                  err) != TW_OK)
        return -1;
    if (!(l->rgb = calloc(3 * (o->nv ? o->nv : 1), sizeof *l->rgb))) {
        tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the output");
        return -1;
    }
    return 0;
}

/* Fills row *w from one finished render of run o under light l. */
static void bench_fill_row(const bench_sweep *sw, const bench_open *o, const bench_lit *l,
                           const tw_render_request *q, long bv, long br, long bl,
                           const tw_render_stats *st, bench_row *w)
{
    const bench_args *a = sw->a;
    double n = (double)st->evaluated;
    *w = (bench_row){.level = o->info.domain.level, .bv = bv, .br = br, .bl = bl, .eps = q->eps,
                     .vertices = st->evaluated, .light_kept = st->light_kept,
                     .setup_s = st->setup_seconds, .eval_s = st->eval_seconds,
                     .threads = sw->threads};
    snprintf(w->mesh, sizeof w->mesh, "%.127s", base_name(o->info.source));
    snprintf(w->light, sizeof w->light, "%.127s", base_name(a->light[l->li]));
    snprintf(w->label, sizeof w->label, "%.199s", o->label);
    snprintf(w->path, sizeof w->path, "%s", o->tensor ? "tensor" : "haar");
    snprintf(w->fv, sizeof w->fv, "%.63s", o->info.family_v);
    snprintf(w->fl, sizeof w->fl, "%.63s", o->fl);
    snprintf(w->fr, sizeof w->fr, "%.63s", o->info.family_rho);
    if (n > 0) {
        w->nnz_v = (double)st->nnz_v / n;
        w->nnz_rho = (double)st->nnz_rho / n;
        w->cells = (double)st->cells / n;
        w->us_per_vertex = 1e6 * st->eval_seconds / n;
        w->cpu_us = 1e6 * st->eval_cpu_seconds / n;
    }
    w->err = tw_relative_rms(l->rgb, l->ref, o->nv, (size_t)a->stride);
    w->blocks = st->reads.blocks;
    w->blocks_total = st->reads.blocks_total;
    w->bytes_comp = st->reads.stored_bytes;
    w->bytes_dec = st->reads.decoded_bytes;
    w->tensor_bytes = o->tensor ? bench_file_size(o->run->tensor) : 0;
    if (o->tensor) {
        tw_cli_tensor_reads tr;
        tw_cli_tensor_reads_fill(o->tensor, st->reads.blocks, st->reads.stored_bytes,
                                 st->reads.decoded_bytes, st->decode_seconds, &tr);
        w->bytes_read = tr.bytes_read;
        w->decode_s = tr.decode_seconds;
    }
}

/* Measures one configuration (budgets bv[iv], br[ir], light budget bl, ε eps) of run o under
 * light l, sharing the contraction *shared of its (bl, ε) group; appends a row, or reports
 * and skips a configuration the render refuses. */
static void bench_measure(bench_sweep *sw, const bench_open *o, bench_lit *l, size_t iv,
                          size_t ir, long bl, double eps, tw_contracted *shared)
{
    const bench_args *a = sw->a;
    long bv = a->bv[iv], br = a->br[ir];
    int tp = o->tensor != NULL;
    tw_render_request q = {.path = tp ? TW_PATH_TENSOR : TW_PATH_HAAR, .info = &o->info,
                           .v = &o->vb[iv], .rho = &o->rb[ir], .tensor = o->tensor,
                           .texels = l->tex,
                           .budget_l = (size_t)bl, .eps = tp ? eps : 0,
                           .cap_bytes = (size_t)a->mem_mb << 20, .stride = 1,
                           .threads = sw->threads, .min_seconds = a->min_seconds,
                           .reuse = tp ? shared : NULL, .plan_v = tp ? &o->vb[o->ivmax] : NULL,
                           .plan_rho = tp ? &o->rb[o->irmax] : NULL};
    tw_render_stats st;
    tw_error e2;
    if (tw_render_run(&q, l->rgb, &st, &e2) != TW_OK) {
        fprintf(stderr, "twsolve bench: %s budgets v %ld rho %ld l %ld: %s (skipped)\n",
                o->label, bv, br, bl, e2.message);
    } else {
        bench_row *w = &sw->rows[sw->nrows++];
        bench_fill_row(sw, o, l, &q, bv, br, bl, &st, w);
        if (!a->quiet)
            fprintf(stderr, "  %-28s %-10s v %4ld rho %4ld l %5ld eps %-7g err %.4f  %.3g CPU "
                    "us/vertex (wall %.3g)  setup %.2f s\n", o->label, w->light, w->bv, w->br,
                    w->bl, w->eps, w->err, w->cpu_us, w->us_per_vertex, w->setup_s);
    }
}

/* Measures every budget of run o under light li.  M depends on the light, its budget and ε
 * only, so it is built once per (light budget, ε) for the largest V and ρ̃ budgets and reused
 * for every smaller one (top-n sets are nested).  0, or -1 with err. */
static int bench_light(bench_sweep *sw, const bench_open *o, size_t li, tw_error *err)
{
    const bench_args *a = sw->a;
    bench_lit l;
    int rc = bench_lit_open(sw, o, li, &l, err);
    for (size_t il = 0; il < a->nbl && !rc; il++)
        for (size_t ie = 0; ie < (o->tensor ? a->neps : 1) && !rc; ie++) {
            tw_contracted shared = {0};
            for (size_t iv = 0; iv < a->nbv; iv++)
                for (size_t ir = 0; ir < a->nbr; ir++)
                    bench_measure(sw, o, &l, iv, ir, a->bl[il], a->eps[ie], &shared);
            tw_contracted_free(&shared);
        }
    bench_lit_free(&l);
    return rc;
}

/* Measures every light and budget of run ri; 0, or -1 after reporting the failure. */
static int bench_run_one(bench_sweep *sw, size_t ri)
{
    const bench_run *run = &sw->a->run[ri];
    tw_error err = {0};
    bench_open o;
    int rc = bench_open_run(sw->a, run, &o, &err);
    for (size_t li = 0; li < sw->a->nlight && !rc; li++) rc = bench_light(sw, &o, li, &err);
    if (rc)
        fprintf(stderr, "twsolve bench: %s: %s\n", run->scene,
                err.message[0] ? err.message : "failed");
    bench_close_run(&o);
    return rc;
}

/* Prints the summary table and writes the requested outputs; 0, or -1 after reporting. */
static int bench_write_outputs(const bench_sweep *sw)
{
    const bench_args *a = sw->a;
    tw_error err = {0};
    bench_print_table(stdout, sw->rows, sw->nrows);
    if ((a->csv && write_csv(a->csv, sw->rows, sw->nrows, &err)) ||
        (a->table && bench_write_table(a->table, sw->rows, sw->nrows, &err)) ||
        (a->svg && bench_write_svg(a->svg, sw->rows, sw->nrows, &err))) {
        fprintf(stderr, "twsolve bench: %s\n", err.message);
        return -1;
    }
    return 0;
}

/* Runs the sweep described by *args; returns the exit status. */
static int bench_execute(const bench_args *args)
{
    const bench_args *a = args;
    size_t cap = a->nrun * a->nlight * a->nbv * a->nbr * a->nbl * a->neps;
    bench_sweep *sw = calloc(1, sizeof *sw);
    bench_row *rows = calloc(cap ? cap : 1, sizeof *rows);
    if (!sw || !rows) {
        fprintf(stderr, "twsolve bench: out of memory\n");
        free(sw);
        free(rows);
        return TW_EXIT_FAILURE;
    }
    sw->a = a;
    sw->threads = tw_cli_threads(a->threads);
    sw->rows = rows;
    sw->cap = cap;
    int rc = 0;
    for (size_t ri = 0; ri < a->nrun && !rc; ri++) rc = bench_run_one(sw, ri);
    if (!rc) rc = bench_write_outputs(sw);
    for (size_t k = 0; k < sw->nrefs; k++) free(sw->refs[k].rgb);
    free(rows);
    free(sw);
    return rc ? TW_EXIT_FAILURE : TW_EXIT_OK;
}
