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
#include "solver/cli/bench_plot_internal.h"
#include "solver/cli/commands_internal.h"
#include "solver/cli/reference_run_internal.h"
#include "solver/eval_internal.h"
#include "solver/job_internal.h"
#include "solver/light_internal.h"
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
} bench_args;

/* Parses a comma list into longs (dbl NULL: integers in [0, 2^30]) or doubles (lng NULL:
 * numbers in [0, 1e30]); returns the count, or -1 after tw_cli_parse_* reported the bad item. */
static int parse_list(const char *flag, const char *s, long *lng, double *dbl)
{
    int n = 0;
    char buf[1024];
    if (strlen(s) >= sizeof buf) return -1;
    strcpy(buf, s);
    for (char *tok = strtok(buf, ","); tok; tok = strtok(NULL, ",")) {
        if (n == BENCH_MAX_LIST) return -1;
        int bad = lng ? tw_cli_parse_long("twsolve bench", flag, tok, 0, 1L << 30, &lng[n])
                      : tw_cli_parse_double("twsolve bench", flag, tok, 0, 1e30, &dbl[n]);
        if (bad) return -1;
        n++;
    }
    return n ? n : -1;
}

/* Parses argv into *a; returns -1 (usage), 1 (--help) or 0. */
static int bench_parse(int argc, char **argv, bench_args *a)
{
    static const char *prog = "twsolve bench";
    memset(a, 0, sizeof *a);
    a->stride = 1, a->ref_sub = 1, a->mem_mb = 1024, a->min_seconds = 0.2;
    int n;
    for (int i = 1; i < argc; i++) {
        const char *f = argv[i], *val = i + 1 < argc ? argv[i + 1] : NULL;
        int takes = strcmp(f, "-q") && strcmp(f, "-v") && strcmp(f, "--help") && strcmp(f, "-h") &&
                    strcmp(f, "--clamp-negative");
        if (takes && !val) {
            fprintf(stderr, "%s: %s needs a value\n", prog, f);
            return -1;
        }
        if (!strcmp(f, "--help") || !strcmp(f, "-h")) return 1;
        else if (!strcmp(f, "-q")) { a->quiet = 1; continue; }
        else if (!strcmp(f, "-v")) { a->verbose = 1; continue; }
        else if (!strcmp(f, "--clamp-negative")) { a->clamp = 1; continue; }
        i++;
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
        } else if (!strcmp(f, "--csv")) a->csv = val;
        else if (!strcmp(f, "--table")) a->table = val;
        else if (!strcmp(f, "--svg")) a->svg = val;
        else {
            fprintf(stderr, "%s: unknown option '%s'\n", prog, f);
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
                   "bytes_decompressed,tensor_bytes,threads,mean_cells\n");
    for (size_t i = 0; i < n; i++) {
        const bench_row *r = &rows[i];
        fprintf(af.fp, "%s,%s,%s,%s,%s,%s,%s,%u,%ld,%ld,%ld,%g,%zu,%.2f,%.2f,%zu,%.6f,%.6f,"
                "%.6g,%.6g,%.6g,%.6g,%llu,%llu,%u,%.1f\n", r->mesh, r->light, r->label, r->path,
                r->fv, r->fl, r->fr, r->level, r->bv, r->br, r->bl, r->eps, r->vertices,
                r->nnz_v, r->nnz_rho, r->light_kept, r->setup_s, r->eval_s, r->us_per_vertex, r->cpu_us,
                r->cpu_us > 0 ? 1.0 / r->cpu_us : 0.0, r->err,
                (unsigned long long)r->bytes_dec, (unsigned long long)r->tensor_bytes,
                r->threads, r->cells);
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
        bench_usage(stderr);
        rc = TW_EXIT_USAGE;
    } else {
        rc = bench_execute(&a);
    }
    bench_args_free(&a);
    return rc;
}

/* Runs the sweep described by *args; returns the exit status. */
static int bench_execute(const bench_args *args)
{
    bench_args a = *args;
    unsigned threads = tw_cli_threads(a.threads);
    tw_error err;
    memset(&err, 0, sizeof err);
    int status = TW_EXIT_FAILURE;
    size_t cap = (size_t)a.nrun * a.nlight * a.nbv * a.nbr * a.nbl * a.neps;
    bench_row *rows = calloc(cap ? cap : 1, sizeof *rows);
    bench_ref refs[BENCH_MAX_RUNS * BENCH_MAX_LIGHTS];
    size_t nrefs = 0, nrows = 0;
    if (!rows) {
        fprintf(stderr, "twsolve bench: out of memory\n");
        return TW_EXIT_FAILURE;
    }
    for (size_t ri = 0; ri < a.nrun; ri++) {
        const bench_run *run = &a.run[ri];
        tw_scene *scene = NULL;
        tw_tensor *tensor = NULL;
        tw_csr v0 = {0}, r0 = {0};
        tw_scene_info info;
        memset(&info, 0, sizeof info);
        info.size = sizeof info;
        if (tw_scene_open(run->scene, &scene, &err) != TW_OK ||
            tw_scene_get_info(scene, &info) != TW_OK)
            goto run_fail;
        if (run->tensor && tw_tensor_open(run->tensor, NULL, &tensor, &err) != TW_OK)
            goto run_fail;
        if (tw_scene_load_all(scene, TW_SCENE_V, &v0, &err) != TW_OK ||
            tw_scene_load_all(scene, TW_SCENE_RHO, &r0, &err) != TW_OK)
            goto run_fail;
        size_t nv = (size_t)info.vertex_count;
        const char *fl = tensor ? tw_family_name(tw_tensor_family(tensor, 1)) : "haar";
        char label[200];
        snprintf(label, sizeof label, "%.60s/%.60s/%.60s%s", info.family_v, fl, info.family_rho,
                 tensor ? "" : " (tree)");
        for (size_t li = 0; li < a.nlight; li++) {
            /* reference, cached per mesh identity and light */
            char key[768];
            snprintf(key, sizeof key, "%s|%zu|%u|%s|%.9g,%.9g,%.9g|%llu|%u", info.source, nv,
                     info.reference_level, info.brdf.spec, info.eye[0], info.eye[1],
                     info.eye[2], (unsigned long long)info.seed, info.rays_per_texel);
            double *ref = NULL;
            for (size_t k = 0; k < nrefs; k++)
                if (refs[k].light == li && !strcmp(refs[k].key, key)) ref = refs[k].rgb;
            if (!ref) {
                double secs = 0;
                ref = calloc(3 * (nv ? nv : 1), sizeof *ref);
                if (!ref) goto run_fail;
                tw_ref_run rq = {.light = a.light[li], .clamp_negative = a.clamp,
                                 .sub = (unsigned)a.ref_sub, .stride = (size_t)a.stride,
                                 .threads = threads, .quiet = a.quiet};
                tw_result rr = tw_ref_run_scene(scene, &info, run->scene, &rq, ref, &secs, &err);
                if (rr != TW_OK) {
                    free(ref);
                    goto run_fail;
                }
                if (!a.quiet)
                    fprintf(stderr, "twsolve bench: reference %s under %s: %.2f s (%zu vertices)\n",
                            base_name(run->scene), base_name(a.light[li]), secs,
                            (nv + (size_t)a.stride - 1) / (size_t)a.stride);
                refs[nrefs].light = li;
                snprintf(refs[nrefs].key, sizeof refs[nrefs].key, "%s", key);
                refs[nrefs].rgb = ref;
                nrefs++;
            }
            float *tex = NULL;
            if (tw_light_load_texels(a.light[li], &info.domain, a.clamp, &tex, &err) != TW_OK)
                goto run_fail;
            double *rgb = calloc(3 * (nv ? nv : 1), sizeof *rgb);
            if (!rgb) {
                free(tex);
                goto run_fail;
            }
            /* M depends on the light, its budget and ε only: build it once per (l, ε) for
             * the largest V and ρ budgets and reuse it for every smaller one (top-n sets
             * are nested) */
            long maxv = 1, maxr = 1; /* 0 (= all stored) beats every count */
            for (size_t k = 0; k < a.nbv; k++)
                if (maxv && (a.bv[k] == 0 || a.bv[k] > maxv)) maxv = a.bv[k];
            for (size_t k = 0; k < a.nbr; k++)
                if (maxr && (a.br[k] == 0 || a.br[k] > maxr)) maxr = a.br[k];
            tw_csr vmax = {0}, rmax = {0};
            if (tensor && (tw_csr_truncate(&v0, (size_t)maxv, &vmax, &err) != TW_OK ||
                           tw_csr_truncate(&r0, (size_t)maxr, &rmax, &err) != TW_OK)) {
                tw_csr_free(&vmax);
                free(rgb), free(tex);
                goto run_fail;
            }
            for (size_t il = 0; il < a.nbl; il++)
                for (size_t ie = 0; ie < (tensor ? a.neps : 1); ie++) {
                    tw_contracted shared;
                    memset(&shared, 0, sizeof shared);
                    for (size_t iv = 0; iv < a.nbv; iv++)
                        for (size_t ir = 0; ir < a.nbr; ir++) {
                            tw_csr v = {0}, rho = {0};
                            if (tw_csr_truncate(&v0, (size_t)a.bv[iv], &v, &err) != TW_OK ||
                                tw_csr_truncate(&r0, (size_t)a.br[ir], &rho, &err) != TW_OK) {
                                tw_csr_free(&v);
                                tw_contracted_free(&shared);
                                tw_csr_free(&vmax), tw_csr_free(&rmax);
                                free(rgb), free(tex);
                                goto run_fail;
                            }
                            tw_render_request q = {tensor ? TW_PATH_TENSOR : TW_PATH_HAAR,
                                                   &info, &v, &rho, tensor, tex,
                                                   (size_t)a.bl[il], 0, tensor ? a.eps[ie] : 0,
                                                   (size_t)a.mem_mb << 20, 1, threads,
                                                   a.min_seconds, tensor ? &shared : NULL,
                                                   tensor ? &vmax : NULL, tensor ? &rmax : NULL};
                            tw_render_stats st;
                            uint64_t dec0 = tensor ? tw_tensor_bytes_decompressed(tensor) : 0;
                            tw_error e2;
                            if (tw_render_run(&q, rgb, &st, &e2) != TW_OK) {
                                fprintf(stderr, "twsolve bench: %s budgets v %ld rho %ld l %ld: "
                                        "%s (skipped)\n", label, a.bv[iv], a.br[ir], a.bl[il],
                                        e2.message);
                                tw_csr_free(&v);
                                tw_csr_free(&rho);
                                continue;
                            }
                            bench_row *row = &rows[nrows++];
                            snprintf(row->mesh, sizeof row->mesh, "%.127s", base_name(info.source));
                            snprintf(row->light, sizeof row->light, "%.127s", base_name(a.light[li]));
                            snprintf(row->label, sizeof row->label, "%.199s", label);
                            snprintf(row->path, sizeof row->path, "%s", tensor ? "tensor" : "haar");
                            snprintf(row->fv, sizeof row->fv, "%.63s", info.family_v);
                            snprintf(row->fl, sizeof row->fl, "%.63s", fl);
                            snprintf(row->fr, sizeof row->fr, "%.63s", info.family_rho);
                            row->level = info.domain.level;
                            row->bv = a.bv[iv], row->br = a.br[ir], row->bl = a.bl[il];
                            row->eps = q.eps;
                            row->vertices = st.evaluated;
                            row->nnz_v = st.evaluated ? (double)st.nnz_v / st.evaluated : 0;
                            row->nnz_rho = st.evaluated ? (double)st.nnz_rho / st.evaluated : 0;
                            row->cells = st.evaluated ? (double)st.cells / st.evaluated : 0;
                            row->light_kept = st.light_kept;
                            row->setup_s = st.setup_seconds;
                            row->eval_s = st.eval_seconds;
                            row->us_per_vertex = st.evaluated ? 1e6 * st.eval_seconds / st.evaluated : 0;
                            row->cpu_us = st.evaluated ? 1e6 * st.eval_cpu_seconds / st.evaluated : 0;
                            row->err = tw_relative_rms(rgb, ref, nv, (size_t)a.stride);
                            row->bytes_dec = tensor ? tw_tensor_bytes_decompressed(tensor) - dec0 : 0;
                            row->tensor_bytes = tensor ? bench_file_size(run->tensor) : 0;
                            row->threads = threads;
                            if (!a.quiet)
                                fprintf(stderr, "  %-28s %-10s v %4ld rho %4ld l %5ld eps %-7g "
                                        "err %.4f  %.3g CPU us/vertex (wall %.3g)  setup %.2f s\n",
                                        label, row->light, row->bv, row->br, row->bl, row->eps,
                                        row->err, row->cpu_us, row->us_per_vertex, row->setup_s);
                            tw_csr_free(&v);
                            tw_csr_free(&rho);
                        }
                    tw_contracted_free(&shared);
                }
            tw_csr_free(&vmax);
            tw_csr_free(&rmax);
            free(rgb);
            free(tex);
        }
        tw_csr_free(&v0);
        tw_csr_free(&r0);
        tw_tensor_release(tensor);
        tw_scene_release(scene);
        continue;
    run_fail:
        fprintf(stderr, "twsolve bench: %s: %s\n", run->scene,
                err.message[0] ? err.message : "failed");
        tw_csr_free(&v0);
        tw_csr_free(&r0);
        tw_tensor_release(tensor);
        tw_scene_release(scene);
        goto out;
    }
    bench_print_table(stdout, rows, nrows);
    if (a.csv && write_csv(a.csv, rows, nrows, &err)) goto fail_msg;
    if (a.table && bench_write_table(a.table, rows, nrows, &err)) goto fail_msg;
    if (a.svg && bench_write_svg(a.svg, rows, nrows, &err)) goto fail_msg;
    status = TW_EXIT_OK;
    goto out;
fail_msg:
    fprintf(stderr, "twsolve bench: %s\n", err.message);
out:
    for (size_t k = 0; k < nrefs; k++) free(refs[k].rgb);
    free(rows);
    return status;
}
