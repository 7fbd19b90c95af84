/* merge_cmd.c — twgen merge: join the shard files of one tensor job (twgen tensor --shard
 * i/n) into the file the unsharded job writes, byte for byte.
 *
 * The parts must come from one job: equal creation parameters (which include families, L,
 * ε, form, precision and the whole job's prune report), equal stored filters, the same
 * shard count, each index exactly once.  Blocks are re-added in key order with their stored
 * prune stats; values are re-read at file precision, so f32 parts round-trip exactly. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "precompute/cli/commands_internal.h"
#include "triwave/tensor.h"

/* Prints the usage text to fp. */
static void merge_usage(FILE *fp)
{
    fputs("usage: twgen merge -o OUT PART...\n\n"
          "Joins the parts made by `twgen tensor --shard i/n` (all n of them, any order) into\n"
          "OUT, identical to the file the unsharded job writes.  Fails when a part is missing,\n"
          "duplicated, or from a different job.\n\n"
          "  -o OUT      output file (written atomically)\n"
          "  --threads N compression threads (0 = all cores); the output does not depend on it\n"
          "  -q, -v      quiet / verbose\n"
          "  -h, --help  this text\n"
          "Exit status: 0 ok, 1 failure, 2 usage.\n",
          fp);
}

/* One block reference: which part, which block, its packed key. */
typedef struct merge_ref {
    uint64_t packed; /* key */
    size_t part;     /* part number */
    size_t block;    /* block index in the part */
} merge_ref;

/* Orders refs by packed key. */
static int merge_cmp(const void *a, const void *b)
{
    uint64_t x = ((const merge_ref *)a)->packed, y = ((const merge_ref *)b)->packed;
    return (x > y) - (x < y);
}

/* Returns 1 when two families have identical names and filters. */
static int merge_same_family(const tw_family *a, const tw_family *b)
{
    return !strcmp(tw_family_name(a), tw_family_name(b)) && tw_family_equal(a, b);
}

/* twgen merge entry point. */
int twgen_cmd_merge(int argc, char **argv)
{
    const char *out = NULL;
    long threads = 0;
    int quiet = 0, verbose = 0;
    size_t np = 0;
    char **parts = calloc((size_t)argc + 1, sizeof *parts);
    if (!parts) return TW_EXIT_FAILURE;
    for (int i = 1; i < argc; i++) {
        const char *o = argv[i];
        if (!strcmp(o, "-h") || !strcmp(o, "--help")) {
            merge_usage(stdout);
            free(parts);
            return TW_EXIT_OK;
        } else if (!strcmp(o, "-o") || !strcmp(o, "--threads")) {
            if (i + 1 >= argc) {
                fprintf(stderr, "twgen merge: %s needs a value\n", o);
                free(parts);
                return TW_EXIT_USAGE;
            }
            if (!strcmp(o, "-o")) out = argv[++i];
            else if (tw_cli_parse_long("twgen merge", "--threads", argv[++i], 0, 1024, &threads)) {
                free(parts);
                return TW_EXIT_USAGE;
            }
        } else if (!strcmp(o, "-q")) {
            quiet = 1;
        } else if (!strcmp(o, "-v")) {
            verbose = 1;
        } else if (o[0] == '-' && o[1]) {
            fprintf(stderr, "twgen merge: unknown option '%s' (see twgen merge --help)\n", o);
            free(parts);
            return TW_EXIT_USAGE;
        } else {
            parts[np++] = argv[i];
        }
    }
    if (!out || np == 0) {
        fprintf(stderr, "twgen merge: %s (see twgen merge --help)\n",
                !out ? "-o OUT is required" : "no parts given");
        free(parts);
        return TW_EXIT_USAGE;
    }
    int status = TW_EXIT_FAILURE;
    tw_error err;
    tw_tensor **t = calloc(np, sizeof *t);
    merge_ref *refs = NULL;
    tw_tensor_writer *w = NULL;
    size_t nref = 0;
    if (!t) goto done;
    for (size_t p = 0; p < np; p++) {
        if (tw_tensor_open(parts[p], NULL, &t[p], &err) != TW_OK) {
            fprintf(stderr, "twgen merge: %s\n", err.message);
            goto done;
        }
        if (tw_tensor_verify(t[p], &err) != TW_OK) {
            fprintf(stderr, "twgen merge: %s does not verify: %s\n", parts[p], err.message);
            goto done;
        }
    }
    /* same job, every shard once */
    uint32_t count0;
    tw_tensor_shard(t[0], NULL, &count0);
    if (count0 != np) {
        fprintf(stderr, "twgen merge: %s is shard of %u parts, but %zu parts were given\n",
                parts[0], count0, np);
        goto done;
    }
    char *seen = calloc(np, 1);
    if (!seen) goto done;
    for (size_t p = 0; p < np; p++) {
        uint32_t idx, cnt;
        tw_tensor_shard(t[p], &idx, &cnt);
        const char *pa = tw_tensor_params_json(t[0]), *pb = tw_tensor_params_json(t[p]);
        const char *qa = tw_tensor_placement(t[0]), *qb = tw_tensor_placement(t[p]);
        int same = ((!qa && !qb) || (qa && qb && !strcmp(qa, qb))) && cnt == count0 && tw_tensor_levels(t[p]) == tw_tensor_levels(t[0]) &&
                   tw_tensor_eps(t[p]) == tw_tensor_eps(t[0]) &&
                   tw_tensor_get_form(t[p]) == tw_tensor_get_form(t[0]) &&
                   tw_tensor_get_precision(t[p]) == tw_tensor_get_precision(t[0]) &&
                   ((!pa && !pb) || (pa && pb && !strcmp(pa, pb)));
        for (unsigned s = 0; s < 3 && same; s++)
            same = merge_same_family(tw_tensor_family(t[p], s), tw_tensor_family(t[0], s));
        if (!same) {
            fprintf(stderr, "twgen merge: %s and %s are parts of different jobs (parameters, "
                            "families or shard counts differ)\n", parts[0], parts[p]);
            free(seen);
            goto done;
        }
        if (seen[idx]) {
            fprintf(stderr, "twgen merge: shard %u/%u given twice (%s)\n", idx, cnt, parts[p]);
            free(seen);
            goto done;
        }
        seen[idx] = 1;
        nref += tw_tensor_block_count(t[p]);
    }
    free(seen);
    refs = malloc((nref ? nref : 1) * sizeof *refs);
    if (!refs) goto done;
    nref = 0;
    for (size_t p = 0; p < np; p++)
        for (size_t b = 0; b < tw_tensor_block_count(t[p]); b++) {
            tw_tensor_block_info bi;
            if (tw_tensor_block_info_at(t[p], b, &bi) != TW_OK) goto done;
            refs[nref].packed = tw_tensor_block_key_pack(&bi.key);
            refs[nref].part = p;
            refs[nref].block = b;
            nref++;
        }
    qsort(refs, nref, sizeof *refs, merge_cmp);
    for (size_t i = 1; i < nref; i++)
        if (refs[i].packed == refs[i - 1].packed) {
            fprintf(stderr, "twgen merge: block %016llx appears in %s and %s\n",
                    (unsigned long long)refs[i].packed, parts[refs[i - 1].part],
                    parts[refs[i].part]);
            goto done;
        }
    tw_tensor_write_options o;
    memset(&o, 0, sizeof o);
    o.size = sizeof o;
    for (unsigned s = 0; s < 3; s++) o.family[s] = tw_tensor_family(t[0], s);
    o.levels = tw_tensor_levels(t[0]);
    o.eps = tw_tensor_eps(t[0]);
    o.form = tw_tensor_get_form(t[0]);
    o.precision = tw_tensor_get_precision(t[0]);
    o.threads = tw_cli_threads(threads);
    o.params_json = tw_tensor_params_json(t[0]);
    o.placement = tw_tensor_placement(t[0]);
    o.shard_index = 0;
    o.shard_count = 1;
    if (tw_tensor_writer_create(out, &o, &w, &err) != TW_OK) {
        fprintf(stderr, "twgen merge: %s\n", err.message);
        goto done;
    }
    tw_progress bar;
    tw_progress_start(&bar, "merge", nref, quiet);
    uint64_t entries = 0;
    for (size_t i = 0; i < nref; i++) {
        tw_tensor_block_info bi;
        tw_tensor_block_data d;
        memset(&d, 0, sizeof d);
        if (tw_tensor_block_info_at(t[refs[i].part], refs[i].block, &bi) != TW_OK ||
            tw_tensor_block_load(t[refs[i].part], refs[i].block, &d, &err) != TW_OK ||
            tw_tensor_writer_add_block(w, &bi.key, d.n, d.idx, d.value, &bi.stats, &err) != TW_OK) {
            fprintf(stderr, "twgen merge: %s: %s\n", parts[refs[i].part], err.message);
            tw_tensor_block_data_free(&d);
            tw_progress_finish(&bar);
            goto done;
        }
        entries += d.n;
        tw_tensor_block_data_free(&d);
        tw_progress_update(&bar, i + 1);
    }
    tw_progress_finish(&bar);
    if (tw_tensor_writer_finish(w, &err) != TW_OK) {
        fprintf(stderr, "twgen merge: %s\n", err.message);
        goto done;
    }
    if (!quiet)
        fprintf(stderr, "%s: merged %zu parts, %zu blocks, %llu entries\n", out, np, nref,
                (unsigned long long)entries);
    (void)verbose;
    status = TW_EXIT_OK;
done:
    tw_tensor_writer_destroy(w);
    if (t)
        for (size_t p = 0; p < np; p++) tw_tensor_release(t[p]);
    free(t);
    free(refs);
    free(parts);
    return status;
}
