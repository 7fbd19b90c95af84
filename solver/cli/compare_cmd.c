/* compare_cmd.c — `twsolve compare A B`: relative RMS and maximum of A − B against the
 * reference B, per view and pooled, for images or per-vertex PLYs (solver/compare_internal.h
 * holds the definitions; this file parses, prints text or JSON, and sets the exit status). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "solver/cli/commands_internal.h"
#include "solver/render/compare_internal.h"

#define COMPARE_PROG "twsolve compare"
enum { COMPARE_MAX_VIEWS = 1024 };

/* Prints the usage text to fp. */
static void compare_usage(FILE *fp)
{
    fprintf(fp,
        "usage: twsolve compare [--json] [-q] A B\n\n"
        "Compares render A with the reference B: two images (.exr .hdr .pfm) of one size,\n"
        "or two per-vertex PLYs (red green blue, optional mask) of one mesh, as twsolve\n"
        "render -o / --vertices writes them.  A and B may be comma-separated lists, one\n"
        "file per view (A0,A1,... against B0,B1,...): each view gets a row, and 'all' pools\n"
        "every sample once.  Samples that either file masks out (EXR alpha 0, PLY mask 0)\n"
        "are left out and counted.  Over the remaining samples and the three channels:\n"
        "  rel_rms  ||A - B|| / ||B||       max_abs  max |A - B|\n"
        "  rms      RMS of A - B            rel_max  max |A - B| / max |B|\n"
        "and where the largest difference is (pixel x, y from the top left, or vertex).\n"
        "Options:\n"
        "  --json      print the table as JSON on stdout\n"
        "  -q          print nothing; the exit status alone\n"
        "  -h, --help  this text\n"
        "Exit status: 0 compared; 1 a file unreadable, of another kind or size than its\n"
        "partner, or every sample masked; 2 usage (not two lists of equal length).\n");
}

/* Parsed command line. */
typedef struct compare_args {
    char *lists[2];       /* A and B (copies, cut at the commas by tw_cli_split_list) */
    char *files[2][COMPARE_MAX_VIEWS];
    size_t n;             /* views */
    int json, quiet;
} compare_args;

/* Splits *list (which: "A" or "B" for messages) at commas into out (at most
 * COMPARE_MAX_VIEWS), replacing *list by the cut copy; returns the count, or 0 after the
 * message (tw_cli_split_list). */
static size_t compare_split(const char *which, char **list, char **out)
{
    char *cut = NULL;
    int n = tw_cli_split_list(COMPARE_PROG, which, *list, COMPARE_MAX_VIEWS, &cut, out);
    free(*list);
    *list = cut;
    return n > 0 ? (size_t)n : 0;
}

/* Parses argv; returns 0, 1 (--help printed) or -1 (usage error printed). */
static int compare_parse(int argc, char **argv, compare_args *a)
{
    memset(a, 0, sizeof *a);
    size_t npos = 0;
    for (int i = 1; i < argc; i++) {
        const char *f = argv[i];
        if (!strcmp(f, "-h") || !strcmp(f, "--help")) return compare_usage(stdout), 1;
        if (!strcmp(f, "--json")) a->json = 1;
        else if (!strcmp(f, "-q") || !strcmp(f, "--quiet")) a->quiet = 1;
        else if (f[0] == '-' && f[1]) return tw_cli_unknown_flag(COMPARE_PROG, f), -1;
        else if (npos == 2) {
            fprintf(stderr, "%s: more than two inputs ('%s'); give lists as A0,A1 B0,B1\n",
                    COMPARE_PROG, f);
            return -1;
        } else if (!(a->lists[npos++] = strdup(f))) {
            fprintf(stderr, "%s: out of memory\n", COMPARE_PROG);
            return -1;
        }
    }
    if (npos < 2) {
        fprintf(stderr, "%s: give two inputs, A and the reference B\n", COMPARE_PROG);
        return -1;
    }
    size_t na = compare_split("A", &a->lists[0], a->files[0]);
    size_t nb = na ? compare_split("B", &a->lists[1], a->files[1]) : 0;
    if (!na || !nb) return -1;
    if (na != nb) {
        fprintf(stderr, "%s: A lists %zu file%s and B %zu: give one B per A (at most %d)\n",
                COMPARE_PROG, na, na == 1 ? "" : "s", nb, COMPARE_MAX_VIEWS);
        return -1;
    }
    a->n = na;
    return 0;
}

/* Prints x as a JSON number, or null when it is not finite. */
static void json_num(FILE *fp, const char *key, double x, int comma)
{
    if (isfinite(x)) fprintf(fp, "\"%s\": %.9g%s", key, x, comma ? ", " : "");
    else fprintf(fp, "\"%s\": null%s", key, comma ? ", " : "");
}

/* Describes sample i of input in (pixel or vertex) into buf. */
static void where(const tw_compare_input *in, size_t i, char *buf, size_t cap)
{
    if (in->kind == TW_COMPARE_IMAGE)
        snprintf(buf, cap, "pixel (%zu, %zu)", i % (size_t)in->width, i / (size_t)in->width);
    else
        snprintf(buf, cap, "vertex %zu", i);
}

/* Prints one row (text) or one JSON object for the statistics of acc. */
static void compare_row(const compare_args *a, const char *label, const char *fa,
                        const char *fb, const tw_compare_acc *acc, const char *worst,
                        const tw_compare_input *kind_of, int first)
{
    tw_compare_stats st;
    tw_compare_stats_of(acc, &st);
    if (a->json) {
        printf("%s{", first ? "" : ", ");
        if (fa) {
            printf("\"a\": ");
            tw_cli_json_string(stdout, fa, 0);
            printf(", \"b\": ");
            tw_cli_json_string(stdout, fb, 0);
            printf(", \"kind\": \"%s\", ", kind_of->kind == TW_COMPARE_PLY ? "ply" : "image");
        }
        printf("\"samples\": %zu, \"masked\": %zu, ", st.samples, st.masked);
        json_num(stdout, "rel_rms", st.rel_rms, 1);
        json_num(stdout, "rms", st.rms, 1);
        json_num(stdout, "rms_ref", st.rms_ref, 1);
        json_num(stdout, "max_abs", st.max_abs, 1);
        json_num(stdout, "rel_max", st.rel_max, 1);
        printf("\"worst\": ");
        tw_cli_json_string(stdout, worst, 0);
        printf("}");
        return;
    }
    printf("%-5s %10zu %9zu %11.4e %11.4e %11.4e %11.4e  %s\n", label, st.samples, st.masked,
           st.rel_rms, st.rms, st.max_abs, st.rel_max, worst);
}

/* twsolve compare: loads one pair at a time, prints the rows; returns the exit status. */
int twsolve_cmd_compare(int argc, char **argv)
{
    compare_args a;
    int pr = compare_parse(argc, argv, &a);
    if (pr != 0) {
        if (pr < 0) tw_cli_see_help(COMPARE_PROG);
        free(a.lists[0]), free(a.lists[1]);
        return pr == 1 ? TW_EXIT_OK : TW_EXIT_USAGE;
    }
    int rc = TW_EXIT_OK;
    tw_compare_acc all = {0};
    tw_compare_acc *per = calloc(a.n, sizeof *per);
    char (*worst)[64] = calloc(a.n + 1, sizeof *worst);
    tw_compare_input *kinds = calloc(a.n, sizeof *kinds); /* kind and size only, no arrays */
    if (!per || !worst || !kinds) {
        fprintf(stderr, "%s: out of memory\n", COMPARE_PROG);
        rc = TW_EXIT_FAILURE;
    }
    /* one pair in memory at a time: the pooled sums and the per-view rows */
    for (size_t v = 0; rc == TW_EXIT_OK && v < a.n; v++) {
        tw_compare_input in[2] = {{0}, {0}};
        tw_error err = {0};
        tw_result r = tw_compare_load(a.files[0][v], &in[0], &err);
        if (r == TW_OK) r = tw_compare_load(a.files[1][v], &in[1], &err);
        if (r == TW_OK) r = tw_compare_check(a.files[0][v], &in[0], a.files[1][v], &in[1], &err);
        if (r == TW_OK) {
            double before_max = all.max_d;
            tw_compare_add(&per[v], &in[0], &in[1]);
            tw_compare_add(&all, &in[0], &in[1]);
            where(&in[0], per[v].worst, worst[v], sizeof worst[v]);
            if (all.max_d > before_max || v == 0)
                snprintf(worst[a.n], sizeof worst[a.n], "view %zu %s", v, worst[v]);
            kinds[v] = (tw_compare_input){.kind = in[0].kind, .width = in[0].width,
                                          .height = in[0].height, .count = in[0].count};
        } else {
            fprintf(stderr, "%s: %s\n", COMPARE_PROG, err.message);
            rc = TW_EXIT_FAILURE;
        }
        tw_compare_input_free(&in[0]);
        tw_compare_input_free(&in[1]);
    }
    if (rc == TW_EXIT_OK && all.samples == 0) {
        fprintf(stderr, "%s: nothing to compare: every sample is masked out in A or B\n",
                COMPARE_PROG);
        rc = TW_EXIT_FAILURE;
    }
    if (rc == TW_EXIT_OK && !a.quiet) {
        if (a.json) printf("{\"reference\": \"B\", \"views\": [");
        else printf("%-5s %10s %9s %11s %11s %11s %11s  %s\n", "view", "samples", "masked",
                    "rel_rms", "rms", "max_abs", "rel_max", "largest |A - B| at");
        for (size_t v = 0; v < a.n; v++) {
            char label[16];
            snprintf(label, sizeof label, "%zu", v);
            compare_row(&a, label, a.files[0][v], a.files[1][v], &per[v], worst[v], &kinds[v],
                        v == 0);
        }
        if (a.json) printf("], \"all\": ");
        compare_row(&a, "all", NULL, NULL, &all, worst[a.n], NULL, 1);
        if (a.json) printf("}\n");
    }
    free(per), free(worst), free(kinds);
    free(a.lists[0]), free(a.lists[1]);
    return rc;
}
