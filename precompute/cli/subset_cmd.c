/* subset_cmd.c — twgen subset: write the part of a tensor file that one baked scene can
 * touch at some budgets (every view; optionally one light's kept coefficients), with its
 * provenance, so the tensor can be shipped with the scene (docs/SOLVER.md "Subsets").
 * Everything is checked (tensor against scene, light readable, output path) before the
 * output is created. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli/cli_internal.h"
#include "format/common/error_internal.h"
#include "io/latlong.h"
#include "precompute/cli/commands_internal.h"
#include "precompute/subset/subset_internal.h"
#include "solver/render/job_internal.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

#define SUBSET_PROG "twgen subset"

/* Prints the usage text to fp. */
static void subset_usage(FILE *fp)
{
    fputs("usage: twgen subset --tensor BIG.twt --scene S.tws [options] -o SMALL.twt\n"
          "\n"
          "Writes SMALL.twt: the entries of BIG.twt that `twsolve render` and `twsolve refine`\n"
          "can touch for scene S.tws (every view) at the budgets below, as a valid tensor file of\n"
          "the same form, families, L and eps, with the source's and the scene's hashes, the\n"
          "budgets and the covered index sets in its metadata (twinfo shows them).  Rendering\n"
          "with it gives the numbers of BIG.twt bit for bit; twsolve refuses a scene, view or\n"
          "budget whose index sets it does not cover.  A separable source keeps its 1D factor\n"
          "entries that some covered entry is the product of.\n"
          "\n"
          "  --tensor FILE       the source tensor (twgen tensor; a whole file, not a shard)\n"
          "  --scene FILE        the baked scene (twgen scene) whose sets are kept\n"
          "  -o FILE             the subset to write (atomically)\n"
          "  --budget-v N        cover the N largest V coefficients per vertex, as twsolve's\n"
          "                      --budget-v N (0 = as stored, default); covers every budget <= N\n"
          "  --budget-rho N      the same for rho, every view (0 = as stored, default)\n"
          "  --light MAP         cover only the light coefficients this map keeps (projected\n"
          "                      in the tensor's light family at the scene's domain); without\n"
          "                      it every light index is covered (what twsolve refine needs)\n"
          "  --budget-l N        with --light: its N coefficients of largest RGB norm, as\n"
          "                      twsolve render's --budget-l N (0 = all, default)\n"
          "  --budget-per-face   with --light: --budget-l per face, as twsolve render's\n"
          "  --clamp-negative    with --light: clamp negative pixels to 0, as twsolve render's\n"
          "  --latlong-convention C  with --light: axes of a lat-long map, as twsolve\n"
          "                      render's (openexr, default; mitsuba, blender, pbrt)\n"
          "  --threads N         compression threads (0 = all cores); the output does not\n"
          "                      depend on it\n"
          "  -q, -v              quiet / verbose\n"
          "  -h, --help          this text\n"
          "Exit status: 0 ok, 1 failure, 2 usage.\n",
          fp);
}

/* Parsed flags. */
typedef struct subset_args {
    const char *tensor, *scene, *out, *light; /* paths (light NULL = every light index) */
    long budget_v, budget_rho, budget_l;      /* budgets, 0 = all */
    int per_face, clamp, given_l;             /* --budget-per-face, --clamp-negative, --budget-l */
    int latlong, given_conv;                  /* --latlong-convention (io/latlong.h), given */
    long threads;                             /* --threads */
    int quiet, verbose;                       /* -q, -v */
} subset_args;

/* Parses argv into *a; returns 0 to run, 1 after --help, -1 after a usage message. */
static int subset_parse(int argc, char **argv, subset_args *a)
{
    *a = (subset_args){0};
    for (int i = 1; i < argc; i++) {
        const char *f = argv[i], *val = i + 1 < argc ? argv[i + 1] : NULL;
        int takes = !strcmp(f, "--tensor") || !strcmp(f, "--scene") || !strcmp(f, "-o") ||
                    !strcmp(f, "--light") || !strcmp(f, "--budget-v") ||
                    !strcmp(f, "--budget-rho") || !strcmp(f, "--budget-l") ||
                    !strcmp(f, "--threads") || !strcmp(f, "--latlong-convention");
        if (takes && !val) {
            fprintf(stderr, "%s: %s needs a value\n", SUBSET_PROG, f);
            return -1;
        }
        if (takes) i++;
        if (!strcmp(f, "-h") || !strcmp(f, "--help")) return 1;
        else if (!strcmp(f, "--tensor")) a->tensor = val;
        else if (!strcmp(f, "--scene")) a->scene = val;
        else if (!strcmp(f, "-o")) a->out = val;
        else if (!strcmp(f, "--light")) a->light = val;
        else if (!strcmp(f, "--budget-v")) {
            if (tw_cli_parse_long(SUBSET_PROG, f, val, 0, 1L << 30, &a->budget_v)) return -1;
        } else if (!strcmp(f, "--budget-rho")) {
            if (tw_cli_parse_long(SUBSET_PROG, f, val, 0, 1L << 30, &a->budget_rho)) return -1;
        } else if (!strcmp(f, "--budget-l")) {
            if (tw_cli_parse_long(SUBSET_PROG, f, val, 0, 1L << 30, &a->budget_l)) return -1;
            a->given_l = 1;
        } else if (!strcmp(f, "--threads")) {
            if (tw_cli_parse_long(SUBSET_PROG, f, val, 0, 4096, &a->threads)) return -1;
        } else if (!strcmp(f, "--budget-per-face")) a->per_face = 1;
        else if (!strcmp(f, "--clamp-negative")) a->clamp = 1;
        else if (!strcmp(f, "--latlong-convention")) {
            if (tw_latlong_convention_flag(SUBSET_PROG, val, &a->latlong)) return -1;
            a->given_conv = 1;
        }
        else if (!strcmp(f, "-q") || !strcmp(f, "--quiet")) a->quiet = 1;
        else if (!strcmp(f, "-v") || !strcmp(f, "--verbose")) a->verbose = 1;
        else {
            tw_cli_unknown_flag(SUBSET_PROG, f);
            return -1;
        }
    }
    const char *missing = !a->tensor ? "--tensor FILE" : !a->scene ? "--scene FILE"
                        : !a->out ? "-o FILE" : NULL;
    if (missing) {
        fprintf(stderr, "%s: %s is required\n", SUBSET_PROG, missing);
        return -1;
    }
    if (!a->light && (a->given_l || a->per_face || a->clamp || a->given_conv)) {
        fprintf(stderr, "%s: %s needs --light MAP (without it every light index is covered)\n",
                SUBSET_PROG, a->given_l ? "--budget-l" : a->per_face ? "--budget-per-face"
                             : a->clamp ? "--clamp-negative" : "--latlong-convention");
        return -1;
    }
    return 0;
}

/* Returns 1 when paths a and b name the same existing file. */
static int same_file(const char *a, const char *b)
{
    struct stat sa, sb;
    return stat(a, &sa) == 0 && stat(b, &sb) == 0 && sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

/* What a run holds (owned; subset_free releases). */
typedef struct subset_state {
    tw_tensor *tensor;
    tw_scene *scene;
    tw_scene_info info;
    tw_subset_cover cover;
    tw_tensor_subset_info prov;
} subset_state;

/* Opens and checks the inputs and computes the sets and the provenance (no file is created);
 * 0 or -1 after a message. */
static int subset_prepare(const subset_args *a, subset_state *st)
{
    tw_error err = {0};
    tw_result r = tw_tensor_open(a->tensor, NULL, &st->tensor, &err);
    if (r == TW_OK) r = tw_scene_open(a->scene, &st->scene, &err);
    st->info = (tw_scene_info){.size = sizeof st->info};
    if (r == TW_OK && tw_scene_get_info(st->scene, &st->info) != TW_OK)
        r = tw_error_set(&err, TW_ERR_CORRUPT, "%s: cannot read scene info", a->scene);
    if (r != TW_OK) {
        fprintf(stderr, "%s: %s\n", SUBSET_PROG, err.message);
        return -1;
    }
    uint32_t si, sc;
    tw_tensor_shard(st->tensor, &si, &sc);
    tw_tensor_subset_info had = {.size = sizeof had};
    if (sc != 1 || tw_tensor_subset(st->tensor, &had) == TW_OK) {
        fprintf(stderr, "%s: %s is %s; make the subset from the whole tensor%s\n", SUBSET_PROG,
                a->tensor, sc != 1 ? "one shard of a tensor" : "already a subset",
                sc != 1 ? " (twgen merge)" : had.source ? had.source : "");
        return -1;
    }
    tw_error e2;
    if (tw_render_check_tensor(st->tensor, &st->info, &e2) != TW_OK) {
        fprintf(stderr, "%s: %s vs %s: %s\n", SUBSET_PROG, a->tensor, a->scene, e2.message);
        return -1;
    }
    if (same_file(a->out, a->tensor) || same_file(a->out, a->scene)) {
        fprintf(stderr, "%s: -o %s would overwrite an input\n", SUBSET_PROG, a->out);
        return -1;
    }
    tw_subset_request q = {.scene = st->scene, .info = &st->info, .budget_v = (size_t)a->budget_v,
                           .budget_rho = (size_t)a->budget_rho, .light = a->light,
                           .light_family = tw_tensor_family(st->tensor, 1),
                           .budget_l = (size_t)a->budget_l, .budget_per_face = a->per_face,
                           .clamp_negative = a->clamp, .latlong = a->latlong};
    tw_tensor_subset_info *p = &st->prov;
    *p = (tw_tensor_subset_info){.size = sizeof *p, .source = a->tensor, .scene = a->scene,
                                 .scene_views = tw_scene_view_count(st->scene),
                                 .budget_v = (uint64_t)a->budget_v,
                                 .budget_rho = (uint64_t)a->budget_rho, .light = a->light,
                                 .budget_l = (uint64_t)a->budget_l,
                                 .budget_per_face = a->per_face, .clamp_negative = a->clamp};
    uint64_t ignored;
    r = tw_subset_cover_make(&q, &st->cover, &err);
    if (r == TW_OK) r = tw_subset_hash_file(a->tensor, &p->source_hash, &p->source_bytes, &err);
    if (r == TW_OK) r = tw_subset_hash_file(a->scene, &p->scene_hash, &ignored, &err);
    if (r == TW_OK && a->light) r = tw_subset_hash_file(a->light, &p->light_hash, &ignored, &err);
    if (r != TW_OK) {
        fprintf(stderr, "%s: %s\n", SUBSET_PROG, err.message);
        return -1;
    }
    return 0;
}

/* Releases the state. */
static void subset_free(subset_state *st)
{
    tw_subset_cover_free(&st->cover);
    tw_scene_release(st->scene);
    tw_tensor_release(st->tensor);
}

/* Prints the summary of a written subset on stderr. */
static void subset_report(const subset_args *a, const subset_state *st, const tw_subset_stats *ss)
{
    struct stat so;
    uint64_t out_bytes = stat(a->out, &so) == 0 ? (uint64_t)so.st_size : 0;
    uint64_t src = st->prov.source_bytes;
    fprintf(stderr, "%s: %llu of %llu entries in %zu of %zu tensor blocks, %llu bytes (%.2f%% of "
            "%s's %llu)\n", a->out, (unsigned long long)ss->entries_out,
            (unsigned long long)ss->entries_in, ss->blocks_out, ss->blocks_in,
            (unsigned long long)out_bytes, src ? 100.0 * (double)out_bytes / (double)src : 0.0,
            a->tensor, (unsigned long long)src);
    fprintf(stderr, "%s: covers %zu V, %zu light and %zu rho face indices of %zu (%u view%s)\n",
            a->out, st->cover.count[0], st->cover.count[1], st->cover.count[2], st->cover.n2,
            st->prov.scene_views, st->prov.scene_views == 1 ? "" : "s");
    if (out_bytes >= src)
        fprintf(stderr, "%s: note: the subset is not smaller than its source: the source's "
                "value streams compress by repeats across translates, which the scene's index "
                "sets break; ship the source instead\n", a->out);
}

int twgen_cmd_subset(int argc, char **argv)
{
    subset_args a;
    int pr = subset_parse(argc, argv, &a);
    if (pr == 1) {
        subset_usage(stdout);
        return TW_EXIT_OK;
    }
    if (pr < 0) {
        tw_cli_see_help(SUBSET_PROG);
        return TW_EXIT_USAGE;
    }
    if (tw_cli_check_outputs(SUBSET_PROG, &a.out, 1)) return TW_EXIT_FAILURE;
    subset_state st = {0};
    int status = TW_EXIT_FAILURE;
    if (subset_prepare(&a, &st) == 0) {
        tw_progress bar;
        tw_progress_start(&bar, "subset", tw_tensor_block_count(st.tensor), a.quiet);
        tw_subset_stats ss;
        tw_error err = {0};
        tw_result r = tw_subset_write(st.tensor, &st.cover, &st.prov, a.out,
                                      tw_cli_threads(a.threads), tw_progress_callback, &bar, &ss,
                                      &err);
        tw_progress_finish(&bar);
        if (r != TW_OK) {
            fprintf(stderr, "%s: %s\n", SUBSET_PROG, err.message);
        } else {
            if (!a.quiet) subset_report(&a, &st, &ss);
            status = TW_EXIT_OK;
        }
    }
    subset_free(&st);
    return status;
}
