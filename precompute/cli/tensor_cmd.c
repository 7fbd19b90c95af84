/* tensor_cmd.c — twgen tensor: exact, pruned triple-product tensors; one file (-o), a batch
 * of configurations (--outdir, with manifest.json and verified reruns), or one shard of
 * either (--shard i/n, joined by twgen merge).  Method and ε semantics: docs/TENSORS.md. */
#include <ctype.h>
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "format/common/atomic_internal.h"
#include "cli/cli_internal.h"
#include "cli/shard_internal.h"
#include "precompute/cli/commands_internal.h"
#include "precompute/cli/family_arg_internal.h"
#include "precompute/tensor/run_internal.h"

#define TC_MAX_CONFIGS 4096 /* batch limit: families × levels × eps */

/* Prints the usage text to fp. */
static void tc_usage(FILE *fp)
{
    fputs("usage: twgen tensor --family SPEC --levels L [--eps E] -o FILE [options]\n"
          "       twgen tensor --family LIST --levels A:B [--eps E[,E...]] --outdir DIR [options]\n"
          "\n"
          "Exact triple-product tensors C_ijk = integral of Psi_i Psi_j Psi_k over one face\n"
          "(2^L x 2^L, PyWavelets layout), pruned at |C| <= eps (docs/TENSORS.md).\n"
          "\n"
          "  --family SPEC     one family for all three slots (coif2), or F1,F2,F3 for i,j,k\n"
          "                    (haar,coif2,coif2); a family is a built-in name or a filter file\n"
          "  --family LIST     with --outdir: comma list of families, ranges (coif1:coif5), and\n"
          "                    mixed triples written F1+F2+F3; one file per configuration\n"
          "  --levels L|A:B    face levels, 1..10 (above 7 the 1D factors are computed\n"
          "                    sparsely; a job needing more than 2^27 1D factor entries\n"
          "                    or, materialized, more than 2^30 2D entries is refused)\n"
          "  --eps E           prune threshold on |C| (default 0: keep every nonzero)\n"
          "  --materialize     store 2D blocks (default: separable 1D factor blocks)\n"
          "  --precision P     f64 (default) or f32\n"
          "  --threads N       worker threads (0 = all cores; default 0); output is identical\n"
          "  --shard K/N       make part K (0-based) of N; join with twgen merge\n"
          "  --shard auto      take K/N from the launcher: a Slurm array, Open MPI or PMI\n"
          "  --shard auto:N    the same, checked against N; GNU parallel (PARALLEL_SEQ) needs\n"
          "                    it (docs/CLUSTER.md)\n"
          "  -o FILE           output file (single job); with --shard a %d in FILE becomes K\n"
          "                    (needed with auto)\n"
          "  --outdir DIR      batch output directory (created); writes DIR/manifest.json\n"
          "  --json            print a JSON summary on stdout\n"
          "  -q, -v            quiet (no progress, no summary) / verbose\n"
          "  -h, --help        this text\n"
          "Every family, level and flag is checked before any file or folder is created.\n"
          "Exit status: 0 ok, 1 failure, 2 usage (including an unknown family).\n",
          fp);
}

/* One configuration of a batch. */
typedef struct tc_config {
    char family[3][PATH_MAX]; /* specs per slot */
    unsigned levels;          /* L */
    double eps;               /* ε */
} tc_config;

/* Parsed command line. */
typedef struct tc_args {
    const char *family;       /* --family */
    const char *levels;       /* --levels */
    const char *eps;          /* --eps */
    const char *out;          /* -o */
    const char *outdir;       /* --outdir */
    int materialize;          /* --materialize */
    tw_precision precision;   /* --precision */
    long threads;             /* --threads */
    uint32_t shard_index;     /* --shard */
    uint32_t shard_count;
    char shard_source[64];    /* "explicit", the launchers of --shard auto, "" without */
    char out_name[PATH_MAX];  /* -o with its %d replaced by the part (--shard) */
    int json, quiet, verbose; /* flags */
} tc_args;

/* Parses "A" or "A:B" into [lo, hi] within 1..TW_GEN_MAX_LEVEL; 0 or -1 (message printed). */
static int tc_parse_levels(const char *s, unsigned *lo, unsigned *hi)
{
    char buf[64];
    long a, b;
    snprintf(buf, sizeof buf, "%s", s);
    char *colon = strchr(buf, ':');
    if (colon) *colon = 0;
    if (tw_cli_parse_long("twgen tensor", "--levels", buf, 1, TW_GEN_MAX_LEVEL, &a)) return -1;
    b = a;
    if (colon && tw_cli_parse_long("twgen tensor", "--levels", colon + 1, 1, TW_GEN_MAX_LEVEL, &b))
        return -1;
    if (b < a) {
        fprintf(stderr, "twgen tensor: --levels: range '%s' is decreasing\n", s);
        return -1;
    }
    *lo = (unsigned)a;
    *hi = (unsigned)b;
    return 0;
}

/* Splits "coif12" into prefix "coif" and number 12; returns 0 or -1. */
static int tc_split_name(const char *s, char *prefix, size_t cap, long *num)
{
    size_t n = strlen(s), i = n;
    while (i > 0 && isdigit((unsigned char)s[i - 1])) i--;
    if (i == 0 || i == n || i >= cap || n - i > 3) return -1;
    memcpy(prefix, s, i);
    prefix[i] = 0;
    *num = strtol(s + i, NULL, 10);
    return 0;
}

/* Appends the families named by one batch item (a name, a file, a range A:B) to out[*n]. */
static int tc_expand_item(const char *item, char (*out)[PATH_MAX], size_t *n, size_t cap)
{
    struct stat st;
    const char *colon = strchr(item, ':');
    if (!colon || stat(item, &st) == 0) {
        if (*n >= cap || strlen(item) >= PATH_MAX) return -1;
        snprintf(out[(*n)++], PATH_MAX, "%s", item);
        return 0;
    }
    char a[64], b[64], pa[64], pb[64];
    long x, y;
    size_t la = (size_t)(colon - item);
    if (la >= sizeof a || strlen(colon + 1) >= sizeof b) return -1;
    memcpy(a, item, la);
    a[la] = 0;
    snprintf(b, sizeof b, "%s", colon + 1);
    if (tc_split_name(a, pa, sizeof pa, &x) || tc_split_name(b, pb, sizeof pb, &y) ||
        strcmp(pa, pb) || y < x) {
        fprintf(stderr, "twgen tensor: --family: '%s' is not a range like coif1:coif5\n", item);
        return -1;
    }
    for (long k = x; k <= y; k++) {
        if (*n >= cap) return -1;
        snprintf(out[(*n)++], PATH_MAX, "%s%ld", pa, k);
    }
    return 0;
}

/* Returns a file-name-safe short name for a family spec (basename, no extension). */
static void tc_safe_name(const char *spec, char *out, size_t cap)
{
    const char *b = strrchr(spec, '/');
    b = b ? b + 1 : spec;
    size_t k = 0;
    for (; *b && k + 1 < cap; b++) {
        if (*b == '.' && strchr(b + 1, '.') == NULL && k > 0) break; /* drop last extension */
        out[k++] = (isalnum((unsigned char)*b) || *b == '-' || *b == '_') ? *b : '_';
    }
    out[k] = 0;
}

/* Builds the predictable file name of a batch configuration (with shard suffix). */
static void tc_file_name(const tc_args *a, const tc_config *c, char *out, size_t cap)
{
    char f[3][96];
    for (int s = 0; s < 3; s++) tc_safe_name(c->family[s], f[s], sizeof f[s]);
    char fams[320];
    if (!strcmp(c->family[0], c->family[1]) && !strcmp(c->family[1], c->family[2]))
        snprintf(fams, sizeof fams, "%s", f[0]);
    else
        snprintf(fams, sizeof fams, "%s+%s+%s", f[0], f[1], f[2]);
    char shard[64] = "";
    if (a->shard_count > 1)
        snprintf(shard, sizeof shard, ".shard-%u-of-%u", a->shard_index, a->shard_count);
    snprintf(out, cap, "%s-L%u-eps%g-%s-%s.twt%s", fams, c->levels, c->eps,
             a->materialize ? "mat" : "sep", a->precision == TW_PRECISION_F32 ? "f32" : "f64",
             shard);
}

/* Prints a human summary of one run to stderr. */
static void tc_print(const tc_args *a, const char *path, unsigned L, const tw_tensor_outcome *o)
{
    if (a->quiet) return;
    const tw_prune_stats *p = &o->gen.total_2d;
    fprintf(stderr,
            "%s: %s,%s,%s L=%u: %llu entries stored in %llu tensor blocks, %llu bytes (%.2f "
            "B/entry), "
            "%.2f s\n  2D prune report: kept %llu, dropped %llu, max dropped |C| %.3g, "
            "dropped energy %.3g (kept %.6g)\n",
            path, o->families[0], o->families[1], o->families[2], L,
            (unsigned long long)o->entries, (unsigned long long)o->gen.blocks_emitted,
            (unsigned long long)o->bytes,
            o->entries ? (double)o->bytes / (double)o->entries : 0.0, o->seconds,
            (unsigned long long)p->kept, (unsigned long long)p->dropped, p->max_dropped,
            p->dropped_energy, p->kept_energy);
    if (a->verbose)
        fprintf(stderr,
                "  exact 1D tensor %.3f s, max |C_1D| %.6g, connection residual %.2e, noise "
                "floor %.2e removed %llu values (max %.2e)\n",
                o->gen.seconds_factor, o->gen.max_1d, o->gen.cc_residual, o->gen.floor,
                (unsigned long long)o->gen.floored, o->gen.max_floored);
}

/* Writes one run as a JSON object to fp. */
static void tc_json(FILE *fp, const char *file, const tc_config *c, const tc_args *a,
                    const tw_tensor_outcome *o, const char *status)
{
    fputs("{\"file\": ", fp);
    tw_cli_json_string(fp, file, 0);
    fputs(", \"families\": [", fp);
    for (int s = 0; s < 3; s++) {
        if (s) fputs(", ", fp);
        tw_cli_json_string(fp, o->families[s][0] ? o->families[s] : c->family[s], 0);
    }
    fprintf(fp, "], \"levels\": %u, \"eps\": %.17g, \"form\": \"%s\", \"precision\": \"%s\", "
                "\"entries\": %llu, \"bytes\": %llu, \"seconds\": %.3f, \"status\": \"%s\", "
                "\"shard\": [%u, %u], \"shard_source\": \"%s\", \"prune_2d\": ",
            c->levels, c->eps, a->materialize ? "materialized" : "separable",
            a->precision == TW_PRECISION_F32 ? "f32" : "f64", (unsigned long long)o->entries,
            (unsigned long long)o->bytes, o->seconds, status, a->shard_index, a->shard_count,
            a->shard_source[0] ? a->shard_source : "none");
    if (o->stored_prune[0]) fputs(o->stored_prune, fp);
    else tw_tensor_json_stats(fp, &o->gen.total_2d);
    fputc('}', fp);
}

/* Returns the generator request of configuration c under args a. */
static tw_tensor_spec tc_spec(const tc_args *a, const tc_config *c)
{
    return (tw_tensor_spec){
        .family = {c->family[0], c->family[1], c->family[2]},
        .levels = c->levels,
        .eps = c->eps,
        .form = a->materialize ? TW_TENSOR_MATERIALIZED : TW_TENSOR_SEPARABLE,
        .precision = a->precision,
        .threads = tw_cli_threads(a->threads),
        .shard_index = a->shard_index,
        .shard_count = a->shard_count,
        .quiet = a->quiet,
    };
}

/* Returns 1 when an existing file at path verifies and matches configuration c. */
static int tc_present_ok(const char *path, const tc_args *a, const tc_config *c,
                         tw_tensor_outcome *o)
{
    struct stat st;
    if (stat(path, &st) != 0) return 0;
    tw_tensor *t = NULL;
    tw_error err;
    int ok = 0;
    if (tw_tensor_open(path, NULL, &t, &err) == TW_OK && tw_tensor_verify(t, &err) == TW_OK) {
        uint32_t si, sc;
        tw_tensor_shard(t, &si, &sc);
        ok = tw_tensor_levels(t) == c->levels && tw_tensor_eps(t) == c->eps &&
             tw_tensor_get_form(t) == (a->materialize ? TW_TENSOR_MATERIALIZED : TW_TENSOR_SEPARABLE) &&
             tw_tensor_get_precision(t) == a->precision && si == a->shard_index &&
             sc == a->shard_count;
        for (int s = 0; s < 3 && ok; s++) {
            tw_family *f;
            if (tw_family_create(c->family[s], &f, &err) != TW_OK) {
                ok = 0;
                break;
            }
            const tw_family *g = tw_tensor_family(t, s);
            ok = tw_family_equal(f, g);
            snprintf(o->families[s], sizeof o->families[s], "%s", tw_family_name(f));
            tw_family_destroy(f);
        }
        if (ok) {
            uint64_t e = 0;
            for (size_t b = 0; b < tw_tensor_block_count(t); b++) {
                tw_tensor_block_info bi;
                if (tw_tensor_block_info_at(t, b, &bi) == TW_OK) e += bi.entries;
            }
            o->entries = e;
            o->bytes = (uint64_t)st.st_size;
            const char *pj = tw_tensor_params_json(t), *q = pj ? strstr(pj, "\"prune_2d\": {") : NULL;
            const char *end = q ? strchr(q, '}') : NULL;
            if (q && end && (size_t)(end - q) < sizeof o->stored_prune - 16) {
                q += strlen("\"prune_2d\": ");
                memcpy(o->stored_prune, q, (size_t)(end - q) + 1);
                o->stored_prune[end - q + 1] = 0;
            }
        }
    } else if (!a->quiet) {
        fprintf(stderr, "twgen tensor: %s is present but does not verify (%s); regenerating\n",
                path, err.message);
    }
    tw_tensor_release(t);
    return ok;
}

/* Writes the manifest text buf[len] as DIR/manifest.json (or its shard's name), atomically;
 * 0 or -1 with a message. */
static int tc_write_manifest(const tc_args *a, const char *buf, size_t len)
{
    char mpath[2 * PATH_MAX];
    const char *mname = "manifest.json";
    char shard_m[64];
    if (a->shard_count > 1) {
        snprintf(shard_m, sizeof shard_m, "manifest.shard-%u-of-%u.json", a->shard_index,
                 a->shard_count);
        mname = shard_m;
    }
    snprintf(mpath, sizeof mpath, "%s/%s", a->outdir, mname);
    tw_atomic_file af;
    tw_error err;
    if (tw_atomic_open(&af, mpath, &err) != TW_OK ||
        fwrite(buf, 1, len, af.fp) != len || tw_atomic_commit(&af, &err) != TW_OK) {
        fprintf(stderr, "twgen tensor: %s: %s\n", mpath, err.message);
        tw_atomic_abort(&af);
        return -1;
    }
    return 0;
}

/* Runs a batch: creates DIR, makes (or verifies) each configuration's file and writes the
 * manifest; returns the exit status. */
static int tc_batch(const tc_args *a, const tc_config *cfg, size_t ncfg)
{
    if (mkdir(a->outdir, 0777) != 0 && errno != EEXIST) {
        fprintf(stderr, "twgen tensor: --outdir %s: %s\n", a->outdir, strerror(errno));
        return TW_EXIT_FAILURE;
    }
    char *mbuf = NULL;
    size_t mlen = 0;
    FILE *mf = open_memstream(&mbuf, &mlen);
    if (!mf) return TW_EXIT_FAILURE;
    fputs("{\"manifest\": \"twgen tensor batch\", \"entries\": [\n", mf);
    int status = TW_EXIT_OK;
    for (size_t i = 0; i < ncfg; i++) {
        char name[PATH_MAX], path[2 * PATH_MAX];
        tc_file_name(a, &cfg[i], name, sizeof name);
        snprintf(path, sizeof path, "%s/%s", a->outdir, name);
        tw_tensor_outcome o;
        memset(&o, 0, sizeof o);
        const char *st = "generated";
        if (tc_present_ok(path, a, &cfg[i], &o)) {
            st = "present, verified";
            if (!a->quiet) fprintf(stderr, "%s: present and verified, skipped\n", path);
        } else {
            tw_tensor_spec sp = tc_spec(a, &cfg[i]);
            tw_error err;
            if (tw_tensor_run(&sp, path, &o, &err) != TW_OK) {
                fprintf(stderr, "twgen tensor: %s: %s\n", path, err.message);
                st = "failed";
                status = TW_EXIT_FAILURE;
            } else {
                tc_print(a, path, cfg[i].levels, &o);
            }
        }
        fputs(i ? ",\n  " : "  ", mf);
        tc_json(mf, name, &cfg[i], a, &o, st);
        if (a->json) {
            tc_json(stdout, name, &cfg[i], a, &o, st);
            fputc('\n', stdout);
        }
    }
    fputs("\n]}\n", mf);
    fclose(mf);
    if (tc_write_manifest(a, mbuf, mlen)) status = TW_EXIT_FAILURE;
    free(mbuf);
    return status;
}

/* Returns 1 when flag o takes a value (the next argument). */
static int tc_takes_value(const char *o)
{
    static const char *const with_value[] = {"--family", "--levels", "--eps", "-o", "--outdir",
                                             "--precision", "--threads", "--shard"};
    for (size_t k = 0; k < sizeof with_value / sizeof with_value[0]; k++)
        if (!strcmp(o, with_value[k])) return 1;
    return 0;
}

/* With --shard, replaces a->out by its name for this part (its %d expanded); 0, or 2 after a
 * message for a pattern that is not one, or --shard auto without %d (every part would
 * write the same file). */
static int tc_out_name(tc_args *a)
{
    if (!a->shard_source[0]) return 0;
    int r = tw_shard_name(a->out, a->shard_index, a->out_name, sizeof a->out_name);
    if (r < 0) {
        fprintf(stderr, "twgen tensor: -o '%s': with --shard the name may hold one %%d (the "
                "part) and %%%% (a literal %%), no other %%\n", a->out);
        return TW_EXIT_USAGE;
    }
    if (r == 0 && strcmp(a->shard_source, "explicit")) {
        fprintf(stderr, "twgen tensor: -o '%s': with --shard auto the name needs %%d for the "
                "part (e.g. -o part%%d.twt), or every part would write the same file\n", a->out);
        return TW_EXIT_USAGE;
    }
    a->out = a->out_name;
    return 0;
}

/* Parses argv into *a; returns 0 to run, 1 after printing --help, 2 after a usage message. */
static int tc_parse_args(int argc, char **argv, tc_args *a)
{
    *a = (tc_args){.precision = TW_PRECISION_F64, .shard_count = 1};
    for (int i = 1; i < argc; i++) {
        const char *o = argv[i];
        const char *val = i + 1 < argc ? argv[i + 1] : NULL;
        if (tc_takes_value(o)) {
            if (!val) {
                fprintf(stderr, "twgen tensor: %s needs a value\n", o);
                return TW_EXIT_USAGE;
            }
            i++;
        }
        if (!strcmp(o, "-h") || !strcmp(o, "--help")) {
            tc_usage(stdout);
            return 1;
        } else if (!strcmp(o, "--family")) {
            a->family = val;
        } else if (!strcmp(o, "--levels")) {
            a->levels = val;
        } else if (!strcmp(o, "--eps")) {
            a->eps = val;
        } else if (!strcmp(o, "-o")) {
            a->out = val;
        } else if (!strcmp(o, "--outdir")) {
            a->outdir = val;
        } else if (!strcmp(o, "--materialize")) {
            a->materialize = 1;
        } else if (!strcmp(o, "--precision")) {
            if (!strcmp(val, "f32")) a->precision = TW_PRECISION_F32;
            else if (!strcmp(val, "f64")) a->precision = TW_PRECISION_F64;
            else {
                fprintf(stderr, "twgen tensor: --precision: '%s' is not f32 or f64\n", val);
                return TW_EXIT_USAGE;
            }
        } else if (!strcmp(o, "--threads")) {
            if (tw_cli_parse_long("twgen tensor", "--threads", val, 0, 1024, &a->threads))
                return TW_EXIT_USAGE;
        } else if (!strcmp(o, "--shard")) {
            tw_shard sh;
            if (tw_shard_parse("twgen tensor", val, &sh)) return TW_EXIT_USAGE;
            a->shard_index = sh.index;
            a->shard_count = sh.count;
            memcpy(a->shard_source, sh.source, sizeof a->shard_source);
        } else if (!strcmp(o, "--json")) {
            a->json = 1;
        } else if (!strcmp(o, "-q")) {
            a->quiet = 1;
        } else if (!strcmp(o, "-v")) {
            a->verbose = 1;
        } else {
            tw_cli_unknown_flag("twgen tensor", o);
            return TW_EXIT_USAGE;
        }
    }
    if (!a->family || !a->levels) {
        fprintf(stderr, "twgen tensor: %s is required (see twgen tensor --help)\n",
                !a->family ? "--family" : "--levels");
        return TW_EXIT_USAGE;
    }
    if (!!a->out == !!a->outdir) {
        fprintf(stderr, "twgen tensor: give exactly one of -o FILE and --outdir DIR\n");
        return TW_EXIT_USAGE;
    }
    return a->out ? tc_out_name(a) : 0;
}

/* Parses --eps E[,E...] (default "0") into eps[*n] (at most cap); 0 or -1 with a message. */
static int tc_parse_eps(const char *s, double *eps, size_t cap, size_t *n)
{
    int k = tw_cli_parse_double_list("twgen tensor", "--eps", s ? s : "0", 0.0, 1e300, cap, eps);
    *n = k > 0 ? (size_t)k : 0;
    return k > 0 ? 0 : -1;
}

/* Checks every family of cfg[0..n) that differs from the one before it, so that no file or
 * folder is created for a request that names an unusable family; 0 or -1 with a message. */
static int tc_check_families(const tc_config *cfg, size_t n)
{
    const char *prev = NULL;
    for (size_t k = 0; k < n; k++)
        for (int s = 0; s < 3; s++) {
            const char *spec = cfg[k].family[s];
            if (prev && !strcmp(prev, spec)) continue;
            if (twgen_family_arg_check("twgen tensor", "--family", spec)) return -1;
            prev = spec;
        }
    return 0;
}

/* Builds the single job of -o from --family (one family or F1,F2,F3); 0 or -1 (message). */
static int tc_single_config(const tc_args *a, unsigned levels, double eps, tc_config *c)
{
    *c = (tc_config){.levels = levels, .eps = eps};
    char *buf = NULL, *items[3];
    int nf = tw_cli_split_list("twgen tensor", "--family", a->family, 3, &buf, items);
    if (nf < 0) return -1;
    for (int k = 0; k < nf; k++)
        if (strlen(items[k]) >= PATH_MAX) nf = 4;
    if (nf != 1 && nf != 3) {
        fprintf(stderr, "twgen tensor: --family: '%s' must be one family or three (F1,F2,F3)\n",
                a->family);
        free(buf);
        return -1;
    }
    for (int k = 0; k < nf; k++) snprintf(c->family[k], PATH_MAX, "%s", items[k]);
    free(buf);
    if (nf == 1) memcpy(c->family[1], c->family[0], PATH_MAX), memcpy(c->family[2], c->family[0], PATH_MAX);
    return 0;
}

/* Expands the batch --family LIST (names, files, ranges, F1+F2+F3 triples) into fams[*n]
 * (at most cap); 0 or -1 with a message. */
static int tc_batch_families(const char *family, char (*fams)[3][PATH_MAX], size_t cap,
                             size_t *nfam)
{
    static char one[TC_MAX_CONFIGS][PATH_MAX];
    *nfam = 0;
    char *list = NULL, **items = malloc(cap * sizeof *items);
    if (!items) {
        fprintf(stderr, "twgen tensor: out of memory\n");
        return -1;
    }
    int nitems = tw_cli_split_list("twgen tensor", "--family", family, cap, &list, items);
    if (nitems < 0) {
        free(items);
        return -1;
    }
    int bad = 0;
    for (int t = 0; t < nitems && !bad; t++) {
        char *tok = items[t];
        if (strchr(tok, '+')) { /* mixed triple F1+F2+F3 */
            char part[3][PATH_MAX];
            size_t np = 0;
            char *sv2 = NULL;
            for (char *p = strtok_r(tok, "+", &sv2); p; p = strtok_r(NULL, "+", &sv2)) {
                if (np == 3) {
                    np = 4;
                    break;
                }
                snprintf(part[np++], PATH_MAX, "%s", p);
            }
            if (np != 3 || *nfam == cap) {
                fprintf(stderr, "twgen tensor: --family: a mixed triple needs F1+F2+F3\n");
                bad = 1;
                break;
            }
            for (int s = 0; s < 3; s++) memcpy(fams[*nfam][s], part[s], PATH_MAX);
            (*nfam)++;
        } else {
            size_t n1 = 0;
            if (tc_expand_item(tok, one, &n1, TC_MAX_CONFIGS)) {
                bad = 1;
                break;
            }
            for (size_t k = 0; k < n1 && !bad; k++) {
                if (*nfam == cap) {
                    bad = 1;
                    break;
                }
                for (int s = 0; s < 3; s++) memcpy(fams[*nfam][s], one[k], PATH_MAX);
                (*nfam)++;
            }
        }
    }
    free(list);
    free(items);
    if (bad || !*nfam) {
        fprintf(stderr, "twgen tensor: --family: cannot read the list '%s'\n", family);
        return -1;
    }
    return 0;
}

/* Builds the batch configurations families × levels × eps; returns a calloc'd array of *n,
 * or NULL after a message (the exit status is then in *status). */
static tc_config *tc_batch_configs(const tc_args *a, unsigned llo, unsigned lhi,
                                   const double *eps, size_t neps, size_t *n, int *status)
{
    static char fams[TC_MAX_CONFIGS][3][PATH_MAX];
    size_t nfam = 0;
    *status = TW_EXIT_USAGE;
    if (tc_batch_families(a->family, fams, TC_MAX_CONFIGS, &nfam)) return NULL;
    size_t ncfg = nfam * (lhi - llo + 1) * neps;
    if (ncfg > TC_MAX_CONFIGS) {
        fprintf(stderr, "twgen tensor: %zu configurations exceed the limit of %d\n", ncfg,
                TC_MAX_CONFIGS);
        return NULL;
    }
    tc_config *cfg = calloc(ncfg, sizeof *cfg);
    if (!cfg) {
        fprintf(stderr, "twgen tensor: out of memory\n");
        *status = TW_EXIT_FAILURE;
        return NULL;
    }
    size_t k = 0;
    for (size_t f = 0; f < nfam; f++)
        for (unsigned L = llo; L <= lhi; L++)
            for (size_t e = 0; e < neps; e++, k++) {
                for (int s = 0; s < 3; s++) memcpy(cfg[k].family[s], fams[f][s], PATH_MAX);
                cfg[k].levels = L;
                cfg[k].eps = eps[e];
            }
    *n = ncfg;
    return cfg;
}

/* Runs the single job of -o and prints its summary; returns the exit status. */
static int tc_single(const tc_args *a, const tc_config *c)
{
    tw_tensor_spec sp = tc_spec(a, c);
    tw_tensor_outcome o;
    tw_error err;
    if (tw_tensor_run(&sp, a->out, &o, &err) != TW_OK) {
        fprintf(stderr, "twgen tensor: %s: %s\n", a->out, err.message);
        return TW_EXIT_FAILURE;
    }
    tc_print(a, a->out, c->levels, &o);
    if (a->json) {
        tc_json(stdout, a->out, c, a, &o, "generated");
        fputc('\n', stdout);
    }
    return TW_EXIT_OK;
}

/* twgen tensor entry point: parse, check the whole request, then generate. */
int twgen_cmd_tensor(int argc, char **argv)
{
    tc_args a;
    int pr = tc_parse_args(argc, argv, &a);
    if (pr) return pr == 1 ? TW_EXIT_OK : pr;
    unsigned llo, lhi;
    double epsv[64];
    size_t neps = 0;
    if (tc_parse_levels(a.levels, &llo, &lhi) || tc_parse_eps(a.eps, epsv, 64, &neps))
        return TW_EXIT_USAGE;
    if (a.out) { /* single job */
        if (llo != lhi || neps != 1) {
            fprintf(stderr, "twgen tensor: -o makes one file: --levels and --eps take one value "
                            "(use --outdir for ranges)\n");
            return TW_EXIT_USAGE;
        }
        tc_config c;
        if (tc_single_config(&a, llo, epsv[0], &c) || tc_check_families(&c, 1))
            return TW_EXIT_USAGE;
        if (tw_cli_check_outputs("twgen tensor", &a.out, 1)) return TW_EXIT_FAILURE;
        return tc_single(&a, &c);
    }
    size_t ncfg = 0;
    int st;
    tc_config *cfg = tc_batch_configs(&a, llo, lhi, epsv, neps, &ncfg, &st);
    if (!cfg) return st;
    st = tc_check_families(cfg, ncfg) ? TW_EXIT_USAGE : tc_batch(&a, cfg, ncfg);
    free(cfg);
    return st;
}
