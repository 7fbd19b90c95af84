/* render_cmd.c — twsolve render: relight a baked scene under an environment map by the
 * tensor file, the Haar closed form or the reference quadrature, as seen from one of its
 * views, optionally with the seeded Gaussian noise of a synthetic observation, and write
 * per-vertex radiance (PLY) and an image from that view's camera (EXR + PNG preview).
 * The set-up, the checks and the render are the public renderer's (solver/render/renderer.c,
 * include/triwave/render.h); this file parses flags, adds the noise, writes and reports. */
#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cli/cli_internal.h"
#include "format/common/error_internal.h"
#include "io/latlong.h"
#include "solver/cli/commands_internal.h"
#include "solver/cli/tensor_reads_internal.h"
#include "solver/render/eval_internal.h"
#include "solver/render/job_internal.h"
#include "solver/render/light_internal.h"
#include "solver/observe/obs_internal.h"
#include "solver/cli/scene_report_internal.h"
#include "solver/render/raster_internal.h"
#include "solver/render/renderer_internal.h"
#include "triwave/family.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

/* Prints the usage of twsolve render to fp. */
static void render_usage(FILE *fp)
{
    fprintf(fp,
        "usage: twsolve render --scene S.tws --light MAP [--tensor T.twt] [options]\n\n"
        "Per-vertex radiance B = sum V_i L_j rho_k C_ijk of a baked scene under a light.\n"
        "  --scene FILE        baked scene (twgen scene)\n"
        "  --light FILE        environment map (.exr .hdr .pfm, lat-long or cube)\n"
        "  --tensor FILE       tensor file (twgen tensor); needed by --path tensor, and\n"
        "                      without --path by a scene not baked in haar/haar\n"
        "  --path P            tensor | haar | reference (default: tensor with --tensor,\n"
        "                      else haar)\n"
        "  --view K            the view (camera) of the scene to render, 0..views-1 (0):\n"
        "                      its rho rows, its eye for the reference path, its camera\n"
        "                      for the image\n"
        "  --noise R[:SEED]    add Gaussian noise of standard deviation R x the mean\n"
        "                      radiance over the vertices the view sees (at --width x\n"
        "                      --height) to every vertex, seeded (SEED 1); R >= 0; values\n"
        "                      may turn negative.  Synthetic observations: use with --path\n"
        "                      reference\n"
        "  --show-light        pixels of -o the mesh does not cover show the --light map\n"
        "                      seen through them (4 x 4 directions per pixel, each the\n"
        "                      map's pixel holding it), as a photograph's background\n"
        "  --image-noise R[:SEED]  add Gaussian noise of standard deviation R x the mean\n"
        "                      of the pixels the mesh covers to every pixel of the -o\n"
        "                      image, seeded (SEED 1): per-pixel noise, as a camera's\n"
        "                      (--noise perturbs the vertices before they are drawn)\n"
        "  -o FILE.exr         image from the view's camera (float EXR) + FILE.png preview\n"
        "  --vertices FILE.ply per-vertex radiance: float x y z red green blue + faces;\n"
        "                      with --noise or --vertex-range also uchar mask (1 = the\n"
        "                      view sees it and it is in the range)\n"
        "  --vertex-range A:B  render only vertices A..B-1 (0 <= A < B <= vertices): only\n"
        "                      the scene chunks holding them are decoded; the others keep\n"
        "                      radiance 0 (black in the image) and mask 0 in the PLY\n"
        "  --budget-l N        keep the N light coefficients of largest RGB norm over the\n"
        "                      whole domain (0 = all, default)\n"
        "  --budget-per-face   apply --budget-l per face instead\n"
        "  --budget-v N        keep the N largest V coefficients per vertex (0 = stored)\n"
        "  --budget-rho N      keep the N largest rho coefficients per vertex (0 = stored)\n"
        "  --budget-tree       --budget-v/--budget-rho keep a rooted tree: each coefficient\n"
        "                      taken with its node's and its ancestors' (largest first, while\n"
        "                      they fit); for haar V and rho no ringing (docs/results/\n"
        "                      positivity.md)\n"
        "  --eps E             tensor path: ignore entries with |C| <= E (default 0: all\n"
        "                      the file holds)\n"
        "  --mem-mb N          tensor path: memory cap of the light contraction (1024)\n"
        "  --ref-sub S         reference path: S x S sample points per texel (1)\n"
        "  --width W --height H  image size (512 x 512)\n"
        "  --exposure E        PNG preview exposure in stops: value·2^E (0)\n"
        "  --clamp-negative    clamp negative light pixels to 0 instead of failing\n"
        "  --latlong-convention C  axes of a lat-long --light: openexr (default), mitsuba,\n"
        "                      blender or pbrt (docs/CONVENTIONS.md)\n"
        "  --clamp-output      clamp negative output radiance to 0 (counted in --json);\n"
        "                      without it negative outputs are kept and reported\n"
        "  --threads N         worker threads (0 = all cores, default)\n"
        "  --json              print a JSON summary on stdout\n"
        "Light texels and outputs are float: a resampled light texel or an output beyond\n"
        "FLT_MAX (3.4e38) is refused, nothing written.\n"
        "At least one of -o, --vertices and --json is required.\n"
        "  -q, -v              quiet / verbose\n"
        "Exit status: 0 ok, 1 failure, 2 usage (also a --view or --vertex-range the scene\n"
        "does not have, and a scene not baked in haar without --tensor).\n");
}

/* Parsed flags of twsolve render. */
typedef struct render_args {
    const char *scene, *light, *tensor, *out, *ply; /* paths (NULL = not given) */
    int path;                 /* TW_PATH_* or 0 = default */
    int path_given;           /* 1: --path was on the command line */
    long budget_l, budget_v, budget_rho;            /* budgets, 0 = all */
    int per_face;             /* --budget-per-face */
    int budget_tree;          /* --budget-tree: tw_csr_truncate_tree for V and ρ̃ */
    double eps;               /* --eps */
    long mem_mb;              /* --mem-mb */
    long ref_sub;             /* --ref-sub */
    long width, height;       /* image size */
    double exposure;          /* PNG exposure */
    int clamp;                /* --clamp-negative */
    int latlong;              /* --latlong-convention (tw_latlong_convention) */
    int clamp_output;         /* --clamp-output */
    long threads;             /* --threads */
    int json, quiet, verbose; /* output switches */
    long view;                /* --view */
    int noise;                /* --noise given */
    double noise_rel;         /* its R */
    uint64_t noise_seed;      /* its SEED */
    int show_light;           /* --show-light: uncovered pixels show the light map */
    int image_noise;          /* --image-noise given */
    double image_noise_rel;   /* its R */
    uint64_t image_noise_seed; /* its SEED */
    int range;                /* --vertex-range given */
    uint64_t range_first;     /* its A */
    uint64_t range_end;       /* its B (exclusive) */
} render_args;

/* Parses --vertex-range's A:B (A < B) into a; returns -1 (message printed) or 0. */
static int parse_range(const char *prog, const char *val, render_args *a)
{
    char *end;
    const char *colon = strchr(val, ':');
    errno = 0;
    unsigned long long x = strtoull(val, &end, 10), y = 0;
    int ok = colon && end == colon && val[0] >= '0' && val[0] <= '9' && !errno;
    if (ok) {
        y = strtoull(colon + 1, &end, 10);
        ok = colon[1] >= '0' && colon[1] <= '9' && !*end && !errno && x < y;
    }
    if (!ok) {
        fprintf(stderr, "%s: --vertex-range: '%s' is not A:B with integers 0 <= A < B\n", prog,
                val);
        return -1;
    }
    a->range = 1, a->range_first = x, a->range_end = y;
    return 0;
}

/* Parses the R[:SEED] of flag `flag` into *rel, *seed_out (SEED default 1) and sets *given;
 * returns -1 (message printed) or 0. */
static int parse_noise(const char *prog, const char *flag, const char *val, double *rel_out,
                       uint64_t *seed_out, int *given)
{
    char rel[64];
    const char *colon = strchr(val, ':');
    size_t n = colon ? (size_t)(colon - val) : strlen(val);
    if (n == 0 || n >= sizeof rel) {
        fprintf(stderr, "%s: %s: '%s' is not R or R:SEED\n", prog, flag, val);
        return -1;
    }
    memcpy(rel, val, n);
    rel[n] = 0;
    if (tw_cli_parse_double(prog, flag, rel, 0, 1e6, rel_out)) return -1;
    *seed_out = 1;
    if (colon) {
        char *end;
        errno = 0;
        unsigned long long seed = strtoull(colon + 1, &end, 10);
        if (!colon[1] || *end || errno || colon[1] == '-' || colon[1] == '+') {
            fprintf(stderr, "%s: %s: seed '%s' is not an unsigned integer\n", prog, flag,
                    colon + 1);
            return -1;
        }
        *seed_out = seed;
    }
    *given = 1;
    return 0;
}

/* Parses argv into *a; returns -1 (usage printed), 1 for --help, 0 ok. */
static int render_parse(int argc, char **argv, render_args *a)
{
    static const char *prog = "twsolve render";
    memset(a, 0, sizeof *a);
    a->mem_mb = 1024, a->ref_sub = 1, a->width = 512, a->height = 512, a->exposure = 0;
    for (int i = 1; i < argc; i++) {
        const char *f = argv[i];
        const char *val = i + 1 < argc ? argv[i + 1] : NULL;
#define NEED_VAL()                                                                        \
    do {                                                                                  \
        if (!val) {                                                                       \
            fprintf(stderr, "%s: %s needs a value\n", prog, f);                           \
            return -1;                                                                    \
        }                                                                                 \
        i++;                                                                              \
    } while (0)
        if (!strcmp(f, "--help") || !strcmp(f, "-h")) return 1;
        else if (!strcmp(f, "--scene")) { NEED_VAL(); a->scene = val; }
        else if (!strcmp(f, "--light")) { NEED_VAL(); a->light = val; }
        else if (!strcmp(f, "--tensor")) { NEED_VAL(); a->tensor = val; }
        else if (!strcmp(f, "-o")) { NEED_VAL(); a->out = val; }
        else if (!strcmp(f, "--vertices")) { NEED_VAL(); a->ply = val; }
        else if (!strcmp(f, "--path")) {
            NEED_VAL();
            if (!strcmp(val, "tensor")) a->path = TW_PATH_TENSOR;
            else if (!strcmp(val, "haar")) a->path = TW_PATH_HAAR;
            else if (!strcmp(val, "reference")) a->path = TW_PATH_REFERENCE;
            else {
                fprintf(stderr, "%s: --path: '%s' is not tensor, haar or reference\n", prog, val);
                return -1;
            }
        }
        else if (!strcmp(f, "--budget-l")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 0, 1L << 30, &a->budget_l)) return -1;
        }
        else if (!strcmp(f, "--budget-v")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 0, 1L << 30, &a->budget_v)) return -1;
        }
        else if (!strcmp(f, "--budget-rho")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 0, 1L << 30, &a->budget_rho)) return -1;
        }
        else if (!strcmp(f, "--budget-per-face")) a->per_face = 1;
        else if (!strcmp(f, "--budget-tree")) a->budget_tree = 1;
        else if (!strcmp(f, "--eps")) {
            NEED_VAL();
            if (tw_cli_parse_double(prog, f, val, 0, 1e30, &a->eps)) return -1;
        }
        else if (!strcmp(f, "--mem-mb")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 1, 1L << 20, &a->mem_mb)) return -1;
        }
        else if (!strcmp(f, "--ref-sub")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 1, 8, &a->ref_sub)) return -1;
        }
        else if (!strcmp(f, "--width")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 1, 16384, &a->width)) return -1;
        }
        else if (!strcmp(f, "--height")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 1, 16384, &a->height)) return -1;
        }
        else if (!strcmp(f, "--exposure")) {
            NEED_VAL();
            if (tw_cli_parse_double(prog, f, val, -64, 64, &a->exposure)) return -1;
        }
        else if (!strcmp(f, "--threads")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 0, 4096, &a->threads)) return -1;
        }
        else if (!strcmp(f, "--view")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 0, TW_SCENE_MAX_VIEWS - 1, &a->view)) return -1;
        }
        else if (!strcmp(f, "--noise")) {
            NEED_VAL();
            if (parse_noise(prog, f, val, &a->noise_rel, &a->noise_seed, &a->noise)) return -1;
        }
        else if (!strcmp(f, "--show-light")) a->show_light = 1;
        else if (!strcmp(f, "--image-noise")) {
            NEED_VAL();
            if (parse_noise(prog, f, val, &a->image_noise_rel, &a->image_noise_seed,
                            &a->image_noise))
                return -1;
        }
        else if (!strcmp(f, "--vertex-range")) {
            NEED_VAL();
            if (parse_range(prog, val, a)) return -1;
        }
        else if (!strcmp(f, "--clamp-negative")) a->clamp = 1;
        else if (!strcmp(f, "--latlong-convention")) {
            NEED_VAL();
            if (tw_latlong_convention_flag(prog, val, &a->latlong)) return -1;
        }
        else if (!strcmp(f, "--clamp-output")) a->clamp_output = 1;
        else if (!strcmp(f, "--json")) a->json = 1;
        else if (!strcmp(f, "-q") || !strcmp(f, "--quiet")) a->quiet = 1;
        else if (!strcmp(f, "-v") || !strcmp(f, "--verbose")) a->verbose = 1;
        else {
            tw_cli_unknown_flag(prog, f);
            return -2;
        }
#undef NEED_VAL
    }
    if (!a->scene || !a->light) {
        fprintf(stderr, "%s: --scene and --light are required\n", prog);
        return -1;
    }
    a->path_given = a->path != 0;
    if (!a->path) a->path = a->tensor ? TW_PATH_TENSOR : TW_PATH_HAAR;
    if (a->path == TW_PATH_TENSOR && !a->tensor) {
        fprintf(stderr, "%s: --path tensor needs --tensor FILE\n", prog);
        return -1;
    }
    if (!a->out && !a->ply && !a->json) {
        fprintf(stderr, "%s: nothing to write: give -o FILE.exr, --vertices FILE.ply or "
                "--json\n", prog);
        return -1;
    }
    if (a->out) {
        size_t n = strlen(a->out);
        if (n < 5 || strcmp(a->out + n - 4, ".exr")) {
            fprintf(stderr, "%s: -o: '%s' must end in .exr (the PNG preview goes next to it)\n",
                    prog, a->out);
            return -1;
        }
    }
    return 0;
}

/* Returns the size of the file at path, or 0. */
static uint64_t file_size(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 ? (uint64_t)st.st_size : 0;
}

/* What one twsolve render holds between its steps (all owned; render_free releases). */
typedef struct render_state {
    tw_renderer *rd;          /* the renderer: scene, tensor, light (renderer_internal.h) */
    tw_scene *scene;          /* its scene (borrowed from rd) */
    tw_scene_info info;       /* the scene's info */
    tw_scene_view view;       /* the view rendered (--view) */
    tw_tensor *tensor;        /* tensor path: the tensor file (borrowed from rd), else NULL */
    tw_progress bar;          /* the reference path's progress bar */
    size_t nv;                /* vertices */
    double *rgb;              /* 3·nv per-vertex radiance */
    tw_render_stats st;       /* what the render measured */
    size_t noise_seen;        /* --noise: vertices the view sees (the mean's rows) */
    double noise_mean;        /* --noise: their mean radiance (all three channels) */
    double noise_sigma;       /* --noise: the σ added (0 without --noise) */
    double image_noise_sigma; /* --image-noise: the σ added to the image's pixels */
    size_t noise_negative;    /* --noise: values below 0 afterwards */
    uint8_t *seen;            /* --noise: nv flags, 1 where the view sees the vertex */
    size_t negative;          /* output values (vertex × channel) below 0, before clamping */
    double min_output;        /* the smallest output value (0 when there are none) */
    size_t clamped;           /* --clamp-output: values set to 0 */
    uint64_t first, end;      /* vertices rendered: [first, end) (--vertex-range, else all) */
    int usage;                /* 1: render_open failed on what the request names (exit 2) */
} render_state;

/* The renderer's options for the flags of a (threads resolved). */
static tw_renderer_options render_options(const render_args *a, unsigned threads,
                                          render_state *rs)
{
    return (tw_renderer_options){.size = sizeof(tw_renderer_options), .threads = threads,
                                 .budget_l = (uint64_t)a->budget_l,
                                 .budget_per_face = a->per_face,
                                 .budget_v = (uint64_t)a->budget_v,
                                 .budget_rho = (uint64_t)a->budget_rho,
                                 .budget_tree = a->budget_tree, .eps = a->eps,
                                 .mem_bytes = (uint64_t)a->mem_mb << 20,
                                 .ref_sub = (unsigned)a->ref_sub, .clamp_negative = a->clamp,
                                 .latlong_convention = a->latlong,
                                 .progress = tw_progress_callback, .progress_user = &rs->bar};
}

/* The request of a for the renderer. */
static tw_renderer_spec render_spec(const render_args *a)
{
    return (tw_renderer_spec){.path = a->path, .view = (uint32_t)a->view, .range = a->range,
                              .first = a->range_first, .end = a->range_end};
}

/* Opens the renderer with the checks twsolve render and the public API share (renderer.c):
 * the scene; without --tensor and --path the scene must be baked in haar; the view and the
 * vertex range it names; the tensor, checked against it.  Sets rs->usage while a refusal is
 * about what the request names (exit 2).  Allocates the output; fills *rs. */
static tw_result render_open(const render_args *a, unsigned threads, render_state *rs,
                             tw_error *err)
{
    tw_renderer_options opt = render_options(a, threads, rs);
    tw_result r = tw_renderer_open_scene(a->scene, &opt, &rs->rd, err);
    if (r != TW_OK) return r;
    rs->scene = tw_renderer_scene_handle(rs->rd);
    rs->info = *tw_renderer_scene_info(rs->rd);
    rs->usage = 1; /* until the scene is known to have what the request names */
    if (a->path == TW_PATH_HAAR && !a->path_given) r = tw_renderer_need_tensor(rs->rd, err);
    if (r != TW_OK) return r;
    rs->nv = (size_t)rs->info.vertex_count;
    rs->first = a->range ? a->range_first : 0;
    rs->end = a->range ? a->range_end : rs->nv;
    tw_renderer_spec spec = render_spec(a);
    r = tw_renderer_check_spec(rs->rd, &spec, err);
    if (r != TW_OK) return r;
    tw_error ev;
    if (tw_scene_get_view(rs->scene, (uint32_t)a->view, &rs->view, &ev) != TW_OK)
        return tw_error_set(err, TW_ERR_INTERNAL, "view %ld vanished", a->view);
    rs->usage = 0;
    if (a->path == TW_PATH_TENSOR) {
        r = tw_renderer_attach_tensor(rs->rd, a->tensor, err);
        if (r != TW_OK) return r;
        rs->tensor = tw_renderer_tensor_handle(rs->rd);
    }
    rs->rgb = calloc(3 * (rs->nv ? rs->nv : 1), sizeof *rs->rgb);
    if (!rs->rgb)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu vertices",
                            rs->nv);
    return TW_OK;
}

/* Reads --light into the renderer and runs the requested path (tensor, Haar or reference,
 * renderer.c) into rs->rgb; the reference path with a progress bar on a terminal. */
static tw_result render_run(const render_args *a, render_state *rs, tw_error *err)
{
    tw_result r = tw_renderer_set_light_file(rs->rd, a->light, err);
    if (r != TW_OK) return r;
    tw_renderer_spec spec = render_spec(a);
    int ref = a->path == TW_PATH_REFERENCE;
    if (ref) tw_progress_start(&rs->bar, "reference", rs->info.vertex_count, a->quiet || a->json);
    r = tw_renderer_run(rs->rd, &spec, rs->rgb, &rs->st, err);
    if (ref) tw_progress_finish(&rs->bar);
    return r;
}

/* Adds --noise to rs->rgb: σ = R × the mean radiance over the vertices view a->view sees at
 * the image size (tw_obs_visible_pixels, kept in rs->seen for the PLY's mask; with
 * --vertex-range only those in the range), added to every vertex from the seed.  Refuses a view that sees no vertex (the noise level would be
 * undefined). */
static tw_result render_noise(const render_args *a, render_state *rs, tw_error *err)
{
    int64_t *pix = malloc((rs->nv ? rs->nv : 1) * sizeof *pix);
    uint8_t *mask = rs->seen = malloc(rs->nv ? rs->nv : 1);
    tw_result r = TW_OK;
    if (!pix || !mask) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the noise");
    if (r == TW_OK)
        r = tw_obs_visible_pixels(rs->scene, (uint32_t)a->view, (unsigned)a->width,
                                  (unsigned)a->height, pix, err);
    if (r == TW_OK) {
        double sum = 0;
        for (size_t v = 0; v < rs->nv; v++) {
            mask[v] = pix[v] >= 0 && v >= rs->first && v < rs->end;
            rs->noise_seen += mask[v];
            if (mask[v]) sum += rs->rgb[3 * v] + rs->rgb[3 * v + 1] + rs->rgb[3 * v + 2];
        }
        if (!rs->noise_seen)
            r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                             "--noise: view %ld of %s sees no vertex%s at %ldx%ld, so the "
                             "noise level (relative to the mean over the seen vertices) is "
                             "undefined", a->view, a->scene, a->range ? " of the range" : "",
                             a->width, a->height);
        else rs->noise_mean = sum / (3.0 * (double)rs->noise_seen);
    }
    if (r == TW_OK) {
        rs->noise_sigma = tw_obs_add_noise(rs->rgb, rs->nv, mask, a->noise_rel, a->noise_seed);
        for (size_t i = 0; i < 3 * rs->nv; i++) rs->noise_negative += rs->rgb[i] < 0;
    }
    free(pix);
    return r;
}

/* --vertex-range: sets the radiance of the vertices outside the range to 0 (noise included)
 * and makes rs->seen the PLY's mask (in range, and seen by the view with --noise). */
static tw_result render_range_mask(const render_args *a, render_state *rs, tw_error *err)
{
    if (!rs->seen && !(rs->seen = calloc(rs->nv ? rs->nv : 1, 1)))
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the vertex mask");
    for (size_t v = 0; v < rs->nv; v++) {
        int in = v >= rs->first && v < rs->end;
        if (!in) rs->rgb[3 * v] = rs->rgb[3 * v + 1] = rs->rgb[3 * v + 2] = 0;
        rs->seen[v] = (uint8_t)(in && (!a->noise || rs->seen[v]));
    }
    return TW_OK;
}

/* Counts the negative output values (truncated high-order wavelets ring; noise crosses 0)
 * and their minimum, and with --clamp-output sets them to 0. */
static void render_negatives(const render_args *a, render_state *rs)
{
    rs->min_output = 0;
    for (size_t i = 0; i < 3 * rs->nv; i++) {
        if (!(rs->rgb[i] < 0)) continue;
        rs->negative++;
        if (rs->rgb[i] < rs->min_output) rs->min_output = rs->rgb[i];
        if (a->clamp_output) rs->rgb[i] = 0, rs->clamped++;
    }
}

/* Refuses (nothing written) an output value that is not finite or beyond the float range of
 * the PLY and EXR outputs (|B| <= FLT_MAX): a light near FLT_MAX times a BRDF above 1 would
 * otherwise be written as Inf. */
static tw_result render_range(const render_state *rs, tw_error *err)
{
    for (size_t i = 0; i < 3 * rs->nv; i++)
        if (!(fabs(rs->rgb[i]) <= FLT_MAX))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                "output radiance %g at vertex %zu channel %zu is beyond the "
                                "float range of the output files (|B| <= %.4g); scale the "
                                "light down (nothing written)", rs->rgb[i], i / 3, i % 3,
                                (double)FLT_MAX);
    return TW_OK;
}

/* Rasterizes the per-vertex radiance from the view's camera and writes a->out (EXR) and
 * the PNG preview next to it. */
/* --show-light: paints every pixel of image that cover leaves 0 with the mean of the light
 * map's pixels (read at full resolution, OpenEXR axes after --latlong-convention) holding
 * 4 × 4 directions through it, from the view's camera. */
static tw_result render_show_light(const render_args *a, const tw_camera *cam, float *image,
                                   const uint8_t *cover, tw_error *err)
{
    tw_image_read_options ro = {.clamp_negative = a->clamp, .latlong_convention = a->latlong};
    tw_image env;
    tw_result r = tw_envmap_read(a->light, &ro, &env, err);
    if (r != TW_OK) return r;
    double fwd[3], right[3], upv[3];
    unsigned w = (unsigned)a->width, h = (unsigned)a->height;
    r = tw_raster_basis(cam, w, h, fwd, right, upv, err);
    double t = tan(cam->fov_deg * M_PI / 360.0), aspect = (double)w / h;
    for (size_t p = 0; r == TW_OK && p < (size_t)w * h; p++) {
        if (cover[p]) continue;
        double acc[3] = {0, 0, 0};
        for (int sy = 0; sy < 4; sy++)
            for (int sx = 0; sx < 4; sx++) {
                double px = (double)(p % w) + (sx + 0.5) / 4, py = (double)(p / w) + (sy + 0.5) / 4;
                double cx = (2.0 * px / w - 1.0) * aspect * t, cy = (1.0 - 2.0 * py / h) * t, d[3];
                for (int k = 0; k < 3; k++) d[k] = fwd[k] + cx * right[k] + cy * upv[k];
                int ex, ey;
                tw_envmap_pixel_of_dir(env.layout, env.width, env.height, d, &ex, &ey);
                const float *q = env.rgb + 3 * ((size_t)ey * (size_t)env.width + (size_t)ex);
                for (int c = 0; c < 3; c++) acc[c] += q[c] / 16.0;
            }
        for (int c = 0; c < 3; c++) image[3 * p + c] = (float)acc[c];
    }
    tw_image_free(&env);
    return r;
}

/* Adds --image-noise to the drawn image: per pixel (a photograph's sensor noise, unlike
 * --noise, which perturbs the vertices before they are drawn), σ = R × the mean of the
 * pixels the mesh covers, to every pixel, from the seed (tw_obs_add_noise, counter 3p + c).
 * The σ goes to rs->image_noise_sigma. */
static tw_result render_image_noise(const render_args *a, render_state *rs, float *image,
                                    const uint8_t *cover, tw_error *err)
{
    size_t npx = (size_t)a->width * (size_t)a->height;
    double *px = malloc(3 * npx * sizeof *px);
    if (!px) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the noise");
    for (size_t e = 0; e < 3 * npx; e++) px[e] = image[e];
    rs->image_noise_sigma = tw_obs_add_noise(px, npx, cover, a->image_noise_rel,
                                             a->image_noise_seed);
    for (size_t e = 0; e < 3 * npx; e++) image[e] = (float)px[e];
    free(px);
    return TW_OK;
}

static tw_result render_image(const render_args *a, render_state *rs, tw_error *err)
{
    size_t npx = (size_t)a->width * (size_t)a->height;
    float *image = malloc(3 * npx * sizeof *image);
    uint8_t *cover = malloc(npx);
    char *png = strdup(a->out);
    tw_result r = TW_OK;
    if (!image || !png || !cover) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the image");
    } else {
        strcpy(png + strlen(png) - 4, ".png");
        const tw_scene_view *vw = &rs->view;
        tw_camera cam = {{vw->eye[0], vw->eye[1], vw->eye[2]},
                         {vw->target[0], vw->target[1], vw->target[2]},
                         {vw->up[0], vw->up[1], vw->up[2]}, vw->fov_deg};
        r = tw_renderer_raster(rs->rd, &cam, (unsigned)a->width, (unsigned)a->height, rs->rgb,
                               image, cover, err);
        if (r == TW_OK && a->show_light) r = render_show_light(a, &cam, image, cover, err);
        if (r == TW_OK && a->image_noise) r = render_image_noise(a, rs, image, cover, err);
        if (r == TW_OK)
            r = tw_image_save(a->out, png, image, (unsigned)a->width, (unsigned)a->height,
                              a->exposure, err);
    }
    free(png);
    free(image);
    free(cover);
    return r;
}

/* Prints the JSON summary (--json) or the stderr lines of a finished render. */
static void render_report(const render_args *a, unsigned threads, const render_state *rs,
                          double total)
{
    const tw_render_stats *st = &rs->st;
    const tw_scene_info *in = &rs->info;
    uint64_t dec = rs->tensor ? tw_tensor_bytes_decompressed(rs->tensor) : 0;
    uint64_t fsz = rs->tensor ? file_size(a->tensor) : 0;
    double per_vertex = st->evaluated ? st->eval_seconds / (double)st->evaluated : 0;
    tw_cli_tensor_reads tr = {0};
    if (rs->tensor)
        tw_cli_tensor_reads_fill(rs->tensor, st->reads.blocks, st->reads.stored_bytes,
                                 st->reads.decoded_bytes, st->decode_seconds, &tr);
    static const char *pname[] = {"", "tensor", "haar", "reference"};
    if (a->json) {
        printf("{\"path\": \"%s\", \"scene\": ", pname[a->path]);
        tw_scene_json(stdout, rs->scene, a->scene, 0);
        printf(", \"light\": ");
        tw_cli_json_string(stdout, a->light, 0);
        printf(", \"tensor\": ");
        if (a->tensor) tw_cli_json_string(stdout, a->tensor, 0);
        else printf("null");
        printf(", \"vertices\": %zu, \"threads\": %u, \"domain\": \"%s\", \"level\": %u, "
               "\"family_v\": \"%s\", \"family_rho\": \"%s\", \"light_kept\": %zu, "
               "\"nnz_v\": %llu, \"nnz_rho\": %llu, \"setup_seconds\": %.6f, "
               "\"eval_seconds\": %.6f, \"eval_cpu_seconds\": %.6f, \"seconds_per_vertex\": %.9g, "
               "\"vertex_evals_per_second\": %.6g, \"tensor_entries_visited\": %llu, "
               "\"tensor_entries_used\": %llu, \"cells\": %llu, \"bytes_decompressed\": %llu, "
               "\"tensor_file_bytes\": %llu, \"view\": %ld, \"views\": %u, "
               "\"vertex_range\": [%llu, %llu], ",
               rs->nv, threads, tw_domain_kind_name(in->domain.kind), in->domain.level,
               in->family_v, in->family_rho, st->light_kept, (unsigned long long)st->nnz_v,
               (unsigned long long)st->nnz_rho, st->setup_seconds, st->eval_seconds,
               st->eval_cpu_seconds, per_vertex, per_vertex > 0 ? 1.0 / per_vertex : 0,
               (unsigned long long)st->tensor_visited, (unsigned long long)st->tensor_used,
               (unsigned long long)st->cells, (unsigned long long)dec, (unsigned long long)fsz,
               a->view, tw_scene_view_count(rs->scene), (unsigned long long)rs->first,
               (unsigned long long)rs->end);
        if (rs->tensor) {
            tw_cli_tensor_reads_json(stdout, &tr);
            printf(", ");
        }
        if (a->noise)
            printf("\"noise\": {\"rel\": %.9g, \"seed\": %llu, \"seen_vertices\": %zu, "
                   "\"mean\": %.9g, \"negative_values\": %zu}, ", a->noise_rel,
                   (unsigned long long)a->noise_seed, rs->noise_seen, rs->noise_mean,
                   rs->noise_negative);
        else printf("\"noise\": null, ");
        printf("\"image_noise_sigma\": %.9g, ", rs->image_noise_sigma);
        printf("\"noise_sigma\": %.9g, \"negative_outputs\": %zu, \"min_output\": %.9g, "
               "\"clamped_outputs\": %zu, \"budget_tree\": %s, \"total_seconds\": %.6f}\n",
               rs->noise_sigma, rs->negative, rs->min_output, rs->clamped,
               a->budget_tree ? "true" : "false", total);
    }
    if (a->quiet) return;
    if (rs->negative)
        fprintf(stderr, "twsolve render: warning: %zu of %zu output values are negative "
                "(minimum %.6g)%s\n", rs->negative, 3 * rs->nv, rs->min_output,
                a->clamp_output ? "; clamped to 0 (--clamp-output)"
                                : "; kept as computed (--clamp-output clamps them)");
    if (a->json) return;
    fprintf(stderr, "twsolve render: %s path, %zu vertices, setup %.3f s, vertices %.3f s "
            "(%.3g us/vertex, %.3g M evals/s)\n", pname[a->path], rs->nv, st->setup_seconds,
            st->eval_seconds, per_vertex * 1e6, per_vertex > 0 ? 1e-6 / per_vertex : 0);
    if (rs->tensor)
        fprintf(stderr, "twsolve render: tensor: %llu of %llu blocks, %llu of %llu file bytes "
                "read (%.1f%%), %llu bytes decoded in %.3f s; %llu entries visited, %llu used "
                "(M %zu x %zu per face)\n", (unsigned long long)tr.blocks,
                (unsigned long long)tr.blocks_total, (unsigned long long)tr.bytes_read,
                (unsigned long long)tr.file_bytes,
                tr.file_bytes ? 100.0 * (double)tr.bytes_read / (double)tr.file_bytes : 0.0,
                (unsigned long long)tr.bytes_decoded, tr.decode_seconds,
                (unsigned long long)st->tensor_visited, (unsigned long long)st->tensor_used,
                st->m_rows, st->m_cols);
    if (a->noise)
        fprintf(stderr, "twsolve render: view %ld, noise sigma %.6g (%.4g x mean %.6g over %zu "
                "seen vertices, seed %llu), %zu values now negative\n", a->view,
                rs->noise_sigma, a->noise_rel, rs->noise_mean, rs->noise_seen,
                (unsigned long long)a->noise_seed, rs->noise_negative);
    if (a->verbose)
        fprintf(stderr, "twsolve render: light kept %zu coefficients; V %llu, rho %llu "
                "coefficients evaluated\n", st->light_kept, (unsigned long long)st->nnz_v,
                (unsigned long long)st->nnz_rho);
}

/* Releases what render_open and the steps allocated. */
static void render_free(render_state *rs)
{
    free(rs->rgb);
    free(rs->seen);
    tw_renderer_destroy(rs->rd);
}

int twsolve_cmd_render(int argc, char **argv)
{
    render_args a;
    int pr = render_parse(argc, argv, &a);
    if (pr == 1) {
        render_usage(stdout);
        return TW_EXIT_OK;
    }
    if (pr < 0) {
        if (pr == -1) tw_cli_see_help("twsolve render");
        return TW_EXIT_USAGE;
    }
    const char *outs[] = {a.out, a.ply};
    if (tw_cli_check_outputs("twsolve render", outs, 2)) return TW_EXIT_FAILURE;
    unsigned threads = tw_cli_threads(a.threads);
    tw_error err = {0};
    render_state rs = {0};
    double t_start = tw_now_seconds();
    tw_result r = render_open(&a, threads, &rs, &err);
    /* the request asks for what the scene does not have (a view, a vertex range, a tensor it
     * needs): usage, exit 2 (README, "Exit status") */
    int usage = r != TW_OK && rs.usage;
    if (r == TW_OK) r = render_run(&a, &rs, &err);
    if (r == TW_OK && a.noise) r = render_noise(&a, &rs, &err);
    if (r == TW_OK && a.range) r = render_range_mask(&a, &rs, &err);
    if (r == TW_OK) render_negatives(&a, &rs);
    if (r == TW_OK) r = render_range(&rs, &err);
    if (r == TW_OK && a.ply)
        r = tw_ply_write_masked(a.ply, tw_scene_positions(rs.scene), rs.rgb, rs.seen, rs.nv,
                                tw_scene_triangles(rs.scene), (size_t)rs.info.triangle_count,
                                &err);
    if (r == TW_OK && a.out) r = render_image(&a, &rs, &err);
    if (r == TW_OK) render_report(&a, threads, &rs, tw_now_seconds() - t_start);
    else fprintf(stderr, "twsolve render: %s\n", err.message[0] ? err.message : "failed");
    render_free(&rs);
    return r == TW_OK ? TW_EXIT_OK : usage ? TW_EXIT_USAGE : TW_EXIT_FAILURE;
}
