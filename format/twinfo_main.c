/* twinfo_main.c — twinfo: inspect, verify and dump triwave container files.
 *
 *   twinfo FILE               header, metadata, prune report and block table
 *   twinfo --json FILE        the same as one JSON object
 *   twinfo --verify FILE      all checksums and structural/tensor invariants (exit 0/1)
 *   twinfo --dump FILE        tensor entries "i j k value" (face indices, either form)
 *   twinfo --dump-raw FILE    stored tensor blocks decoded (1D translates or face indices)
 *   twinfo --version          the version
 * Selection for the dumps: --level A[:B], --type aa,ad,da,dd, --block N, --canonical.
 *
 * Blocks are counted two ways, always named: "tensor blocks" are the blocks of the tensor
 * (one per key, what twgen tensor reports); "container blocks" are the stored streams of the
 * file (keys and values of each chunk of each tensor block, plus the block index and the chunk
 * table; docs/FORMAT.md §7). */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "format/common/atomic_internal.h"
#include "triwave/container.h"
#include "triwave/light.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

static const char *const twinfo_type2d[4] = {"aa", "ad", "da", "dd"};
static const char *const twinfo_type1d[2] = {"phi", "psi"};

/* Options of one run. */
typedef struct twinfo_opts {
    const char *path;      /* input file */
    int json, verify, dump, dump_raw, canonical, quiet, verbose; /* modes and flags */
    int level_set, type_set; /* --level / --type given */
    long block;            /* --block N, or -1 */
    long level_min, level_max; /* --level range */
    unsigned type_mask;    /* --type mask (bits of 2D types) */
} twinfo_opts;

/* Prints the usage text to fp. */
static void twinfo_usage(FILE *fp)
{
    fprintf(fp,
            "usage: twinfo [OPTIONS] FILE\n\n"
            "Inspect any triwave container: a tensor (.twt, twgen tensor / merge /\n"
            "subset), a baked scene (.tws, twgen scene) or a light's coefficients (.twl,\n"
            "twsolve refine --coeffs).\n\n"
            "  (no mode)        header, metadata, prune report, block table with sizes/ratios;\n"
            "                   for a subset (twgen subset) its source, scene, budgets and\n"
            "                   covered index sets\n"
            "  --json           print the summary as one JSON object\n"
            "  --verify         check every checksum and invariant; exit 0 if sound, 1 if not\n"
            "  --dump           print tensor entries as 'i j k value' (face indices\n"
            "                   b = row*2^L + col, docs/CONVENTIONS.md); separable files are\n"
            "                   expanded; all permutations\n"
            "  --dump-raw       print the stored blocks decoded ('# block' headers, then\n"
            "                   'i j k value' with translates (1D) or face indices (2D))\n"
            "  --canonical      with --dump: only canonical entries (i <= j <= k if symmetric)\n"
            "  --level A[:B]    with --dump: only 2D blocks whose slot levels are in A..B\n"
            "  --type LIST      with --dump: only 2D blocks whose slot types are in LIST\n"
            "                   (comma-separated aa,ad,da,dd)\n"
            "  --block N        with --dump/--dump-raw: only tensor block N (table order)\n"
            "  -q, -v           quieter / more verbose\n"
            "  --help           this text;  --version: the version\n\n"
            "'tensor blocks' are the tensor's blocks (one per key, as twgen tensor counts them);\n"
            "'container blocks' are the file's stored streams (keys and values of each chunk\n"
            "of each tensor block, plus the file's own index and chunk table).\n\n"
            "Exit status: 0 ok; 1 failure (unreadable or corrupt file), or a --dump selection\n"
            "that matches no entry of the file (said on stderr); 2 usage error, including a\n"
            "--level outside the file's levels 0..L-1 or a --block beyond its tensor blocks.\n");
}

/* Parses --type LIST into a bit mask; returns 0, or -1 after a message. */
static int twinfo_parse_types(const char *s, unsigned *mask)
{
    *mask = 0;
    char *buf = NULL, *items[4];
    int n = s ? tw_cli_split_list("twinfo", "--type", s, 4, &buf, items) : 0;
    if (n < 0) return -1;
    int bad = n == 0;
    for (int k = 0; k < n; k++) {
        int found = 0;
        for (unsigned t = 0; t < 4; t++)
            if (!strcmp(items[k], twinfo_type2d[t])) *mask |= 1u << t, found = 1;
        bad |= !found;
    }
    free(buf);
    if (!bad) return 0;
    fprintf(stderr, "twinfo: --type: '%s' is not a comma-separated list of aa, ad, da, dd\n",
            s ? s : "(missing)");
    return -1;
}

/* Parses argv into *o; returns -1 after printing a usage error, 1 for --help, 2 for
 * --version, 0 to run. */
static int twinfo_parse(int argc, char **argv, twinfo_opts *o)
{
    memset(o, 0, sizeof *o);
    o->block = -1;
    o->level_min = 0;
    o->level_max = 255;
    o->type_mask = 0x0f;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) return 1;
        else if (!strcmp(a, "--version")) return 2;
        else if (!strcmp(a, "--json")) o->json = 1;
        else if (!strcmp(a, "--verify")) o->verify = 1;
        else if (!strcmp(a, "--dump")) o->dump = 1;
        else if (!strcmp(a, "--dump-raw")) o->dump_raw = 1;
        else if (!strcmp(a, "--canonical")) o->canonical = 1;
        else if (!strcmp(a, "-q")) o->quiet = 1;
        else if (!strcmp(a, "-v")) o->verbose = 1;
        else if (!strcmp(a, "--block")) {
            if (tw_cli_parse_long("twinfo", "--block", i + 1 < argc ? argv[++i] : NULL, 0,
                                  1L << 30, &o->block))
                return -1;
        } else if (!strcmp(a, "--level")) {
            const char *s = i + 1 < argc ? argv[++i] : NULL;
            char lo[32] = "", hi[32] = "";
            const char *colon = s ? strchr(s, ':') : NULL;
            if (s && strlen(s) < 31) {
                if (colon) {
                    memcpy(lo, s, (size_t)(colon - s));
                    strcpy(hi, colon + 1);
                } else {
                    strcpy(lo, s);
                    strcpy(hi, s);
                }
            }
            if (tw_cli_parse_long("twinfo", "--level", lo, 0, 15, &o->level_min) ||
                tw_cli_parse_long("twinfo", "--level", hi, 0, 15, &o->level_max))
                return -1;
            if (o->level_min > o->level_max) {
                fprintf(stderr, "twinfo: --level: empty range %s\n", s);
                return -1;
            }
            o->level_set = 1;
        } else if (!strcmp(a, "--type")) {
            const char *s = i + 1 < argc ? argv[++i] : NULL;
            if (twinfo_parse_types(s, &o->type_mask)) return -1;
            o->type_set = 1;
        } else if (a[0] == '-' && a[1]) {
            tw_cli_unknown_flag("twinfo", a);
            return -3;
        } else if (o->path) {
            fprintf(stderr, "twinfo: more than one FILE ('%s' and '%s')\n", o->path, a);
            return -1;
        } else {
            o->path = a;
        }
    }
    if (!o->path) {
        fprintf(stderr, "twinfo: no FILE given\n");
        return -1;
    }
    if (o->json + o->verify + o->dump + o->dump_raw > 1) {
        fprintf(stderr, "twinfo: --json, --verify, --dump and --dump-raw exclude each other\n");
        return -1;
    }
    if (!o->dump && (o->level_set || o->type_set || o->canonical)) {
        fprintf(stderr, "twinfo: %s selects entries of --dump only\n",
                o->level_set ? "--level" : o->type_set ? "--type" : "--canonical");
        return -1;
    }
    if (!o->dump && !o->dump_raw && o->block >= 0) {
        fprintf(stderr, "twinfo: --block selects a block of --dump or --dump-raw only\n");
        return -1;
    }
    return 0;
}

/* ---- printing helpers --------------------------------------------------------------- */

/* Prints a double so JSON and humans can read it back exactly. */
static void twinfo_num(double v)
{
    if (v != v || v - v != 0) fputs("null", stdout);
    else printf("%.17g", v);
}

/* Returns a static name of a file kind. */
static const char *twinfo_kind(uint32_t k)
{
    return k == TW_FILE_TENSOR ? "tensor" : k == TW_FILE_SCENE ? "scene"
         : k == TW_FILE_LIGHT ? "light" : "unknown";
}

/* Prints one metadata value (text mode, or JSON when json). */
static void twinfo_meta_value(const tw_meta_entry *m, int json, int verbose)
{
    switch (m->type) {
    case TW_META_STRING:
        if (json) tw_cli_json_bytes(stdout, m->value, m->n, 1);
        else if (m->n > 200 && !verbose) printf("\"%.200s...\" (%zu bytes)", (const char *)m->value, m->n);
        else printf("\"%s\"", (const char *)m->value);
        break;
    case TW_META_I64: {
        int64_t v;
        memcpy(&v, m->value, 8);
        printf("%" PRId64, v);
        break;
    }
    case TW_META_F64: {
        double v;
        memcpy(&v, m->value, 8);
        twinfo_num(v);
        break;
    }
    case TW_META_F64_ARRAY: {
        const double *v = m->value;
        size_t show = json || verbose || m->n <= 8 ? m->n : 8;
        putchar('[');
        for (size_t i = 0; i < show; i++) {
            if (i) fputs(", ", stdout);
            twinfo_num(v[i]);
        }
        if (show < m->n) printf(", ... (%zu values)", m->n);
        putchar(']');
        break;
    }
    default:
        if (json) printf("{\"bytes\": %zu}", m->n);
        else printf("<%zu bytes>", m->n);
    }
}

/* ---- summary ------------------------------------------------------------------------ */

/* Prints the views of the scene file at path: text lines, or the JSON member "views"; a
 * scene that does not open prints its error in their place. */
static void twinfo_scene_views(const char *path, int json)
{
    tw_scene *s;
    tw_error err;
    if (tw_scene_open(path, &s, &err) != TW_OK) {
        if (json) {
            printf(",\n  \"views_error\": ");
            tw_cli_json_string(stdout, err.message, 1);
        } else {
            printf("views:     unreadable: %s\n", err.message);
        }
        return;
    }
    uint32_t n = tw_scene_view_count(s);
    if (json) printf(",\n  \"views\": [");
    else printf("views:     %u\n", n);
    for (uint32_t k = 0; k < n; k++) {
        tw_scene_view v;
        tw_scene_get_view(s, k, &v, &err);
        if (json) {
            const double *vec[3] = {v.eye, v.target, v.up};
            static const char *const names[3] = {"eye", "target", "up"};
            printf("%s\n    {", k ? "," : "");
            for (int q = 0; q < 3; q++) {
                printf("\"%s\": [", names[q]);
                for (int a = 0; a < 3; a++) {
                    if (a) printf(", ");
                    twinfo_num(vec[q][a]);
                }
                printf("], ");
            }
            printf("\"fov\": ");
            twinfo_num(v.fov_deg);
            printf("}");
        } else {
            printf("  view %-4u eye %.9g,%.9g,%.9g  target %.9g,%.9g,%.9g  up %.9g,%.9g,%.9g  "
                   "fov %.9g\n", k, v.eye[0], v.eye[1], v.eye[2], v.target[0], v.target[1],
                   v.target[2], v.up[0], v.up[1], v.up[2], v.fov_deg);
        }
    }
    if (json) printf("\n  ]");
    tw_scene_release(s);
}

/* Prints the summary line of a light coefficient file (twsolve refine --coeffs): what the
 * list holds and how it was found, read and validated by tw_light_open.  Returns 0, or 1
 * after printing the reader's message to stderr when the file is not a valid light. */
static int twinfo_light(const char *path)
{
    tw_error err = {0};
    tw_light *l = NULL;
    if (tw_light_open(path, &l, &err) != TW_OK) {
        fprintf(stderr, "twinfo: %s\n", err.message);
        return 1;
    }
    tw_light_info i = {.size = sizeof i};
    tw_light_get_info(l, &i);
    printf("light:     %zu coefficients of a %s L = %u light, family %s; "
           "method %s, rank %" PRId64 ", tolerance %.6g (%s), residual %.6g\n",
           tw_light_count(l), tw_domain_kind_name(i.domain.kind), i.domain.level, i.family,
           i.method, i.rank, i.tol, i.tol_reason, i.residual);
    tw_light_destroy(l);
    return 0;
}

/* Prints the provenance and coverage of a subset tensor (twgen subset): a text line, or the
 * JSON member "subset" (null for a whole tensor). */
static void twinfo_subset(const tw_tensor *t, int json)
{
    tw_tensor_subset_info s = {.size = sizeof s};
    int is = tw_tensor_subset(t, &s) == TW_OK;
    unsigned long long n2 = 1ull << (2 * tw_tensor_levels(t));
    if (json) {
        printf(",\n    \"subset\": ");
        if (!is) {
            printf("null");
            return;
        }
        printf("{\"source\": ");
        tw_cli_json_string(stdout, s.source, 1);
        printf(", \"source_hash\": \"%016" PRIx64 "\", \"source_bytes\": %" PRIu64 ", \"scene\": ",
               s.source_hash, s.source_bytes);
        tw_cli_json_string(stdout, s.scene, 1);
        printf(", \"scene_hash\": \"%016" PRIx64 "\", \"scene_views\": %u, \"budget_v\": %" PRIu64
               ", \"budget_rho\": %" PRIu64 ", \"light\": ", s.scene_hash, s.scene_views,
               s.budget_v, s.budget_rho);
        if (s.light) {
            tw_cli_json_string(stdout, s.light, 1);
            printf(", \"light_hash\": \"%016" PRIx64 "\"", s.light_hash);
        } else {
            printf("null, \"light_hash\": null");
        }
        printf(", \"budget_l\": %" PRIu64 ", \"budget_per_face\": %d, \"clamp_negative\": %d, "
               "\"covered\": [%" PRIu64 ", %" PRIu64 ", %" PRIu64 "], \"face_indices\": %llu}",
               s.budget_l, s.budget_per_face, s.clamp_negative, s.covered[0], s.covered[1],
               s.covered[2], n2);
        return;
    }
    if (!is) return;
    printf("subset:    of %s (xxh64 %016" PRIx64 ", %" PRIu64 " bytes) for scene %s (xxh64 %016"
           PRIx64 ", %u view%s) at --budget-v %" PRIu64 " --budget-rho %" PRIu64 ", ", s.source,
           s.source_hash, s.source_bytes, s.scene, s.scene_hash, s.scene_views,
           s.scene_views == 1 ? "" : "s", s.budget_v, s.budget_rho);
    if (s.light)
        printf("light %s (xxh64 %016" PRIx64 ") at --budget-l %" PRIu64 "%s%s", s.light,
               s.light_hash, s.budget_l, s.budget_per_face ? " --budget-per-face" : "",
               s.clamp_negative ? " --clamp-negative" : "");
    else
        printf("every light index");
    printf("\n           covers %" PRIu64 " V, %" PRIu64 " light and %" PRIu64 " rho face "
           "indices of %llu\n", s.covered[0], s.covered[1], s.covered[2], n2);
}

/* Prints the key of a tensor block as "levels l0 l1 l2 types t0 t1 t2". */
static void twinfo_key(const tw_tensor_block_key *k, char *buf, size_t n)
{
    const char *const *names = k->dims == 1 ? twinfo_type1d : twinfo_type2d;
    unsigned lim = k->dims == 1 ? 2 : 4;
    snprintf(buf, n, "%uD %s%u %s%u %s%u", k->dims, k->type[0] < lim ? names[k->type[0]] : "?",
             k->level[0], k->type[1] < lim ? names[k->type[1]] : "?", k->level[1],
             k->type[2] < lim ? names[k->type[2]] : "?", k->level[2]);
}

/* Prints the text summary of an open container (and tensor view when t != NULL). */
static int twinfo_text(tw_container *c, tw_tensor *t, const twinfo_opts *o)
{
    unsigned major, minor;
    tw_container_version(c, &major, &minor);
    printf("file:      %s\n", o->path);
    printf("format:    triwave container %u.%u, kind %s (%u), %" PRIu64 " bytes, %zu container "
           "blocks\n",
           major, minor, twinfo_kind(tw_container_file_kind(c)), tw_container_file_kind(c),
           tw_container_file_size(c), tw_container_block_count(c));
    printf("metadata:  %zu entries\n", tw_container_meta_count(c));
    for (size_t i = 0; i < tw_container_meta_count(c); i++) {
        tw_meta_entry m;
        tw_container_meta_at(c, i, &m);
        printf("  %-28s = ", m.key);
        twinfo_meta_value(&m, 0, o->verbose);
        putchar('\n');
    }
    if (tw_container_file_kind(c) == TW_FILE_SCENE) twinfo_scene_views(o->path, 0);
    if (tw_container_file_kind(c) == TW_FILE_LIGHT && twinfo_light(o->path)) return 1;
    if (t) {
        const char *form = tw_tensor_get_form(t) == TW_TENSOR_SEPARABLE ? "separable" : "materialized";
        unsigned sym = tw_tensor_symmetry(t);
        uint32_t si, sc;
        tw_tensor_shard(t, &si, &sc);
        printf("tensor:    %s, %s, L = %u (%ux%u faces), eps = %g, families %s %s %s, "
               "symmetry %s%s%s%s, shard %u of %u\n", form,
               tw_tensor_get_precision(t) == TW_PRECISION_F32 ? "float32" : "float64",
               tw_tensor_levels(t), 1u << tw_tensor_levels(t), 1u << tw_tensor_levels(t),
               tw_tensor_eps(t), tw_family_name(tw_tensor_family(t, 0)),
               tw_family_name(tw_tensor_family(t, 1)), tw_family_name(tw_tensor_family(t, 2)),
               sym == 0 ? "none" : "", sym == 7 ? "i<=j<=k" : "", sym == TW_SYM_IJ ? "i<=j" : "",
               sym == TW_SYM_JK ? "j<=k" : sym == TW_SYM_IK ? "i<=k" : "", si, sc);
        tw_prune_stats p;
        tw_tensor_prune_totals(t, &p);
        printf("prune:     kept %" PRIu64 " (energy %.6g, max |C| %.6g), dropped %" PRIu64
               " (energy %.6g, max |C| %.6g), %u blocks skipped by the decay bound\n",
               p.kept, p.kept_energy, p.max_kept, p.dropped, p.dropped_energy, p.max_dropped,
               p.skipped);
        twinfo_subset(t, 0);
        uint64_t stored = 0, decoded = 0;
        for (size_t b = 0; b < tw_tensor_block_count(t); b++) {
            tw_tensor_block_info bi;
            tw_tensor_block_info_at(t, b, &bi);
            stored += bi.stored_bytes;
            decoded += bi.decoded_bytes;
        }
        printf("entries:   %" PRIu64 " stored in %zu tensor blocks, %" PRIu64 " bytes (%.3f bytes/entry), "
               "ratio %.2f vs decoded streams\n", p.kept, tw_tensor_block_count(t), stored,
               p.kept ? (double)stored / (double)p.kept : 0.0,
               stored ? (double)decoded / (double)stored : 0.0);
        if (o->quiet) return 0;
        printf("\n%6s %-20s %12s %6s %12s %8s %12s %12s %12s %4s\n", "block", "key", "entries",
               "chunks", "stored", "ratio", "dropped", "drop_energy", "max_dropped", "skip");
        for (size_t b = 0; b < tw_tensor_block_count(t); b++) {
            tw_tensor_block_info bi;
            char key[64];
            tw_tensor_block_info_at(t, b, &bi);
            twinfo_key(&bi.key, key, sizeof key);
            printf("%6zu %-20s %12" PRIu64 " %6u %12" PRIu64 " %8.2f %12" PRIu64 " %12.4g %12.4g %4u\n",
                   b, key, bi.entries, bi.chunks, bi.stored_bytes,
                   bi.stored_bytes ? (double)bi.decoded_bytes / (double)bi.stored_bytes : 0.0,
                   bi.stats.dropped, bi.stats.dropped_energy, bi.stats.max_dropped,
                   bi.stats.skipped);
        }
        if (!o->verbose) return 0;
    }
    if (o->quiet) return 0;
    printf("\n%6s %6s %20s %4s %12s %5s %14s %12s %12s %8s\n", "#", "kind", "key", "elem", "count",
           "codec", "filter", "stored", "decoded", "ratio");
    for (size_t i = 0; i < tw_container_block_count(c); i++) {
        tw_container_block_info b;
        tw_container_block_info_at(c, i, &b);
        printf("%6zu 0x%04x %20" PRIu64 " %4s %12" PRIu64 " %5s %14s %12" PRIu64 " %12" PRIu64
               " %8.2f\n", i, b.kind, b.key, tw_elem_type_name(b.elem), b.count,
               b.codec == TW_CODEC_ZSTD ? "zstd" : "raw",
               b.filter == TW_FILTER_SHUFFLE ? "shuffle" : b.filter == TW_FILTER_DELTA_SHUFFLE ? "delta+shuffle" : "none",
               b.stored_size, b.decoded_size,
               b.stored_size ? (double)b.decoded_size / (double)b.stored_size : 0.0);
    }
    return 0;
}

/* Prints the JSON summary. */
static void twinfo_json(tw_container *c, tw_tensor *t, const twinfo_opts *o)
{
    unsigned major, minor;
    tw_container_version(c, &major, &minor);
    printf("{\n  \"file\": ");
    tw_cli_json_string(stdout, o->path, 1);
    printf(",\n  \"version\": [%u, %u],\n  \"kind\": \"%s\",\n  \"file_size\": %" PRIu64
           ",\n  \"metadata\": {", major, minor, twinfo_kind(tw_container_file_kind(c)),
           tw_container_file_size(c));
    for (size_t i = 0; i < tw_container_meta_count(c); i++) {
        tw_meta_entry m;
        tw_container_meta_at(c, i, &m);
        printf("%s\n    ", i ? "," : "");
        tw_cli_json_string(stdout, m.key, 1);
        printf(": ");
        twinfo_meta_value(&m, 1, 1);
    }
    printf("\n  },\n  \"blocks\": [");
    for (size_t i = 0; i < tw_container_block_count(c); i++) {
        tw_container_block_info b;
        tw_container_block_info_at(c, i, &b);
        printf("%s\n    {\"kind\": %u, \"key\": %" PRIu64 ", \"elem\": \"%s\", \"count\": %" PRIu64
               ", \"codec\": \"%s\", \"filter\": %u, \"offset\": %" PRIu64 ", \"stored\": %" PRIu64
               ", \"decoded\": %" PRIu64 "}", i ? "," : "", b.kind, b.key,
               tw_elem_type_name(b.elem), b.count, b.codec == TW_CODEC_ZSTD ? "zstd" : "raw",
               (unsigned)b.filter, b.offset, b.stored_size, b.decoded_size);
    }
    printf("\n  ]");
    if (tw_container_file_kind(c) == TW_FILE_SCENE) twinfo_scene_views(o->path, 1);
    if (t) {
        tw_prune_stats p;
        tw_tensor_prune_totals(t, &p);
        uint32_t si, sc;
        tw_tensor_shard(t, &si, &sc);
        printf(",\n  \"tensor\": {\n    \"form\": \"%s\", \"precision\": \"%s\", \"levels\": %u, "
               "\"eps\": ", tw_tensor_get_form(t) == TW_TENSOR_SEPARABLE ? "separable" : "materialized",
               tw_tensor_get_precision(t) == TW_PRECISION_F32 ? "f32" : "f64", tw_tensor_levels(t));
        twinfo_num(tw_tensor_eps(t));
        printf(", \"symmetry\": %u, \"shard\": [%u, %u]", tw_tensor_symmetry(t), si, sc);
        twinfo_subset(t, 1);
        printf(",\n    \"families\": [");
        for (unsigned s = 0; s < 3; s++) {
            const char *n = tw_family_name(tw_tensor_family(t, s));
            printf("%s", s ? ", " : "");
            tw_cli_json_string(stdout, n, 1);
        }
        printf("],\n    \"prune\": {\"kept\": %" PRIu64 ", \"dropped\": %" PRIu64 ", \"kept_energy\": ",
               p.kept, p.dropped);
        twinfo_num(p.kept_energy);
        printf(", \"dropped_energy\": ");
        twinfo_num(p.dropped_energy);
        printf(", \"max_dropped\": ");
        twinfo_num(p.max_dropped);
        printf(", \"max_kept\": ");
        twinfo_num(p.max_kept);
        printf(", \"skipped\": %u},\n    \"blocks\": [", p.skipped);
        for (size_t b = 0; b < tw_tensor_block_count(t); b++) {
            tw_tensor_block_info bi;
            tw_tensor_block_info_at(t, b, &bi);
            printf("%s\n      {\"dims\": %u, \"type\": [%u, %u, %u], \"level\": [%u, %u, %u], "
                   "\"entries\": %" PRIu64 ", \"chunks\": %u, \"stored\": %" PRIu64
                   ", \"decoded\": %" PRIu64 ", \"dropped\": %" PRIu64 ", \"dropped_energy\": ",
                   b ? "," : "", bi.key.dims, bi.key.type[0], bi.key.type[1], bi.key.type[2],
                   bi.key.level[0], bi.key.level[1], bi.key.level[2], bi.entries, bi.chunks,
                   bi.stored_bytes, bi.decoded_bytes, bi.stats.dropped);
            twinfo_num(bi.stats.dropped_energy);
            printf(", \"max_dropped\": ");
            twinfo_num(bi.stats.max_dropped);
            printf(", \"kept_energy\": ");
            twinfo_num(bi.stats.kept_energy);
            printf(", \"max_kept\": ");
            twinfo_num(bi.stats.max_kept);
            printf(", \"skipped\": %u}", bi.stats.skipped);
        }
        printf("\n    ]\n  }");
    }
    printf("\n}\n");
}

/* ---- dumps -------------------------------------------------------------------------- */

/* foreach callback: prints one entry and counts it in *(uint64_t *)user. */
static int twinfo_print_entry(void *user, uint32_t i, uint32_t j, uint32_t k, double v)
{
    ++*(uint64_t *)user;
    return printf("%u %u %u %.17g\n", i, j, k, v) < 0;
}

/* Progress callback of the dumps: moves the stderr bar (its total is known from the first
 * call on). */
static int twinfo_dump_progress(void *user, uint64_t done, uint64_t total)
{
    tw_progress *bar = user;
    bar->total = total ? total : 1;
    tw_progress_update(bar, done);
    return 0;
}

/* Runs one dump iteration with the progress bar and returns its exit status: 1 when it
 * failed, or when a selection (--level, --type, --block) printed no entry (said on stderr). */
static int twinfo_foreach(tw_tensor *t, const tw_tensor_select *sel, const twinfo_opts *o)
{
    tw_progress bar;
    tw_error err;
    uint64_t printed = 0;
    tw_progress_start(&bar, "dump", 1, o->quiet);
    tw_result rc = tw_tensor_foreach_progress(t, sel, o->canonical ? TW_FOREACH_CANONICAL
                                                                   : TW_FOREACH_ALL,
                                              twinfo_print_entry, &printed,
                                              twinfo_dump_progress, &bar, &err);
    tw_progress_finish(&bar);
    if (rc != TW_OK) {
        fprintf(stderr, "twinfo: %s\n", err.message);
        return TW_EXIT_FAILURE;
    }
    if (printed == 0 && (o->level_set || o->type_set || o->block >= 0)) {
        fprintf(stderr, "twinfo: --dump: the selection matches no entry of %s\n", o->path);
        return TW_EXIT_FAILURE;
    }
    return TW_EXIT_OK;
}

/* Dumps tensor entries per the selection; returns an exit status. */
static int twinfo_dump(tw_tensor *t, const twinfo_opts *o)
{
    unsigned L = tw_tensor_levels(t);
    if (o->level_set && (unsigned long)o->level_min > L - 1) {
        char range[48];
        if (o->level_min == o->level_max) snprintf(range, sizeof range, "%ld", o->level_min);
        else snprintf(range, sizeof range, "%ld:%ld", o->level_min, o->level_max);
        fprintf(stderr, "twinfo: --level %s: %s has block levels 0..%u (L = %u)\n", range,
                o->path, L - 1, L);
        return TW_EXIT_USAGE;
    }
    if (o->block >= 0) {
        tw_tensor_block_info bi;
        if (tw_tensor_block_info_at(t, (size_t)o->block, &bi) != TW_OK) {
            fprintf(stderr, "twinfo: --block %ld: the file has %zu tensor blocks\n", o->block,
                    tw_tensor_block_count(t));
            return TW_EXIT_USAGE;
        }
        if (bi.key.dims == 1) {
            fprintf(stderr, "twinfo: --dump --block %ld: block %ld is a 1D factor block; use "
                            "--dump-raw to print it, or --dump with --level/--type\n",
                    o->block, o->block);
            return TW_EXIT_USAGE;
        }
        tw_tensor_select sel;
        tw_tensor_select_none(&sel);
        for (unsigned s = 0; s < 3; s++)
            tw_tensor_select_add(&sel, s, bi.key.level[s], bi.key.type[s]);
        return twinfo_foreach(t, &sel, o);
    }
    /* every (level, type) pair of the --level range and --type mask; pairs that cannot
     * occur (aa above level 0) are refused by tw_tensor_select_add and so left out */
    tw_tensor_select sel;
    tw_tensor_select_none(&sel);
    for (unsigned s = 0; s < 3; s++)
        for (long l = o->level_min; l <= o->level_max && l <= 20; l++)
            for (unsigned ty = TW_BASIS_AA; ty <= TW_BASIS_DD; ty++)
                if (o->type_mask >> ty & 1) tw_tensor_select_add(&sel, s, (unsigned)l, ty);
    return twinfo_foreach(t, &sel, o);
}

/* Dumps stored blocks decoded; returns an exit status. */
static int twinfo_dump_raw(tw_tensor *t, const twinfo_opts *o)
{
    size_t n = tw_tensor_block_count(t);
    if (o->block >= 0 && (size_t)o->block >= n) {
        fprintf(stderr, "twinfo: --block %ld: the file has %zu tensor blocks\n", o->block, n);
        return TW_EXIT_USAGE;
    }
    for (size_t b = o->block >= 0 ? (size_t)o->block : 0; b < n; b++) {
        tw_tensor_block_info bi;
        tw_tensor_block_data d;
        tw_error err;
        char key[64];
        tw_tensor_block_info_at(t, b, &bi);
        twinfo_key(&bi.key, key, sizeof key);
        if (tw_tensor_block_load(t, b, &d, &err) != TW_OK) {
            fprintf(stderr, "twinfo: %s\n", err.message);
            return TW_EXIT_FAILURE;
        }
        printf("# block %zu: %s, %zu entries (%s)\n", b, key, d.n,
               bi.key.dims == 1 ? "translates" : "face indices");
        for (size_t e = 0; e < d.n; e++)
            printf("%u %u %u %.17g\n", d.idx[3 * e], d.idx[3 * e + 1], d.idx[3 * e + 2], d.value[e]);
        tw_tensor_block_data_free(&d);
        if (o->block >= 0) break;
    }
    return TW_EXIT_OK;
}

/* Runs twinfo; returns the exit status. */
int main(int argc, char **argv)
{
    tw_atomic_install_signal_cleanup(); /* no temporary survives SIGINT/SIGTERM/SIGHUP */
    twinfo_opts o;
    int pr = twinfo_parse(argc, argv, &o);
    if (pr == 1) {
        twinfo_usage(stdout);
        return TW_EXIT_OK;
    }
    if (pr == 2) {
        printf("twinfo (triwave) %s\n", tw_version_string());
        return TW_EXIT_OK;
    }
    if (pr < 0) {
        if (pr != -3) tw_cli_see_help("twinfo");
        return TW_EXIT_USAGE;
    }
    tw_error err;
    tw_container *c;
    if (tw_container_open(o.path, NULL, &c, &err) != TW_OK) {
        fprintf(stderr, "twinfo: %s\n", err.message);
        if (o.verify && !o.quiet) printf("FAIL %s\n", o.path);
        return TW_EXIT_FAILURE;
    }
    tw_tensor *t = NULL;
    if (tw_container_file_kind(c) == TW_FILE_TENSOR && tw_tensor_open(o.path, NULL, &t, &err) != TW_OK) {
        fprintf(stderr, "twinfo: %s\n", err.message);
        tw_container_release(c);
        if (o.verify && !o.quiet) printf("FAIL %s\n", o.path);
        return TW_EXIT_FAILURE;
    }
    int rc = TW_EXIT_OK;
    if (o.verify) {
        /* layout, then every container block, then every tensor block, with a progress bar */
        size_t nc = tw_container_block_count(c), nt = t ? tw_tensor_block_count(t) : 0;
        tw_progress bar;
        tw_progress_start(&bar, "verify", nc + nt, o.quiet);
        tw_result r = tw_container_verify_layout(c, &err);
        for (size_t i = 0; r == TW_OK && i < nc; i++) {
            r = tw_container_verify_block(c, i, &err);
            tw_progress_update(&bar, i + 1);
        }
        for (size_t b = 0; r == TW_OK && b < nt; b++) {
            r = tw_tensor_verify_block(t, b, &err);
            tw_progress_update(&bar, nc + b + 1);
        }
        if (r == TW_OK && tw_container_file_kind(c) == TW_FILE_LIGHT) {
            tw_light *l = NULL; /* a light's blocks must also agree with each other */
            r = tw_light_open(o.path, &l, &err);
            tw_light_destroy(l);
        }
        tw_progress_finish(&bar);
        if (r != TW_OK) {
            fprintf(stderr, "twinfo: %s\n", err.message);
            if (!o.quiet) printf("FAIL %s\n", o.path);
            rc = TW_EXIT_FAILURE;
        } else if (!o.quiet) {
            if (t)
                printf("OK %s: %zu tensor blocks (%zu container blocks), all checksums and "
                       "invariants hold\n", o.path, nt, nc);
            else
                printf("OK %s: %zu container blocks, all checksums and invariants hold\n",
                       o.path, nc);
        }
    } else if (o.dump || o.dump_raw) {
        if (!t) {
            fprintf(stderr, "twinfo: %s is a %s file; --dump needs a tensor\n", o.path,
                    twinfo_kind(tw_container_file_kind(c)));
            rc = TW_EXIT_FAILURE;
        } else {
            rc = o.dump ? twinfo_dump(t, &o) : twinfo_dump_raw(t, &o);
        }
    } else if (o.json) {
        twinfo_json(c, t, &o);
    } else {
        if (twinfo_text(c, t, &o)) rc = TW_EXIT_FAILURE;
    }
    if (fflush(stdout) != 0 && rc == TW_EXIT_OK) rc = TW_EXIT_FAILURE;
    tw_tensor_release(t);
    tw_container_release(c);
    return rc;
}
