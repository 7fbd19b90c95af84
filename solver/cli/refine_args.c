/* refine_args.c — the command line of twsolve refine: usage text, flag parsing with every
 * check that needs no file, and the printf-like frame/view patterns of --observed and -o. */
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "io/latlong.h"
#include "solver/cli/refine_cmd_internal.h"
#include "solver/cli/refine_transforms_internal.h"

void refine_usage(FILE *fp)
{
    fprintf(fp,
        "usage: twsolve refine --scene S.tws [--tensor T.twt] --observed V0.exr,V1.exr,...\n"
        "                      -o LIGHT.exr [options]\n\n"
        "Recovers the environment light from observations of a baked scene by hierarchical\n"
        "refinement of the light's wavelet tree (or a baseline, --method).\n"
        "Inputs:\n"
        "  --scene FILE          baked scene (twgen scene, one or more views)\n"
        "  --tensor FILE         tensor with the scene's V and rho families; without it the\n"
        "                        scene must be haar/haar (closed form, light family haar)\n"
        "  --observed LIST       comma-separated images (.exr .hdr .pfm), one per view, of\n"
        "                        the view's camera and --image-width x --image-height;\n"
        "                        alpha 0 masks a pixel out; every pixel that sees the\n"
        "                        surface whole is one row: the barycentric mix of the\n"
        "                        vertices of the triangle there (silhouette pixels and\n"
        "                        0 < alpha < 1 are excluded; SOLVER.md)\n"
        "  --subpixels S         S x S samples per pixel for the pixel rows, 1..16 (1: the\n"
        "                        centre, as twsolve render -o draws; more for antialiased\n"
        "                        images)\n"
        "  --background          pixels that see no surface observe the light itself:\n"
        "                        rows of the light over the pixel's directions (4 x 4),\n"
        "                        one pixel per --background-stride N x N block (8)\n"
        "  --merge-triangles     replace the rows of the pixels on one triangle by at most 3\n"
        "                        rows with the same least-squares objective (exact; fewer\n"
        "                        rows when triangles cover several pixels; not with\n"
        "                        --background)\n"
        "  --vertex-samples      one row per visible vertex, the image at the pixel holding\n"
        "                        its projection, instead of pixel rows (aliases where\n"
        "                        vertices are denser than pixels)\n"
        "  --observed-vertices LIST  per-vertex PLYs (red green blue, optional mask) instead\n"
        "  --transforms FILE     a NeRF/Blender transforms.json instead: frame i's file_path\n"
        "                        (relative to the file's folder) is input i, its camera must\n"
        "                        be the scene's view i (checked), its w x h the image size\n"
        "  --views LIST          scene view of each input (default 0,1,...,n-1)\n"
        "  --held-out LIST       views among --views not used in the solve: their inputs\n"
        "                        measure the re-render error (reference path) vs the\n"
        "                        held-out image, and with --truth vs a clean render of\n"
        "                        the view under the true light\n"
        "  --frames F            F frames: each --observed entry is a pattern with the frame\n"
        "                        (%%d, %%03d), or one entry with frame and view ('f%%03d_v%%d.exr')\n"
        "  --shard K/N|auto|auto:N  refine only part K of N of the frames (a contiguous\n"
        "                        block; K/N from a launcher with auto, docs/CLUSTER.md)\n"
        "  --independent-frames  start every frame from the roots (no warm start from the\n"
        "                        frame before), so its light does not depend on --shard\n"
        "  --image-width W --image-height H  observation image size (512 x 512)\n"
        "  --clamp-negative      clamp negative pixels to 0 instead of refusing them\n"
        "Refinement:\n"
        "  --method M            data (default: a node kept when independent and when it\n"
        "                        lowers the misfit more than noise would) | rank (the rank\n"
        "                        test alone) | magnitude | full | tikhonov | gradient\n"
        "  --max-level N         deepest tree level offered (default: the finest, L-1)\n"
        "  --max-coeffs N        stop at N kept coefficients (0 = no cap, default)\n"
        "  --rank-tol T|auto|kfold  rank tolerance: a number, auto (discrepancy principle in\n"
        "                        one pass, default) or kfold (k-fold validation, --kfold K,\n"
        "                        default 5); the data method takes a number only (1e-3)\n"
        "  --rank-tol-sigma T    the tolerance relative to sigma_max (default: as --rank-tol)\n"
        "  --noise-sigma S       absolute noise sigma of the observations (default: estimated,\n"
        "                        for images from within-triangle pixel differences)\n"
        "  --noise-rel R         sigma = R x the mean observed radiance (as render --noise R)\n"
        "  --lambda X|auto       tikhonov: the penalty, or auto (GCV / discrepancy; default)\n"
        "  --unobserved-prior P  the light in directions no view sees (tree methods, L >= 0):\n"
        "                        zero (default: a Gaussian prior around 0 weighted sigma^2/s^2,\n"
        "                        s^2 from the observed directions), mean (around their mean) or\n"
        "                        none (the solve's own guess)\n"
        "  --allow-negative      let the light go below 0 (default: L >= 0 on every texel,\n"
        "                        and for a smooth family also at -o's finer level, so every\n"
        "                        written light renders as it was fitted)\n"
        "  --nonneg              the default (accepted, no effect)\n"
        "  --grad-steps N --grad-lr X --grad-target E  gradient: Adam steps, rate, stop error\n"
        "  --budget-v N --budget-rho N  keep the N largest V / rho coefficients per vertex\n"
        "  --eps E               ignore tensor entries with |C| <= E (default 0)\n"
        "  --columns P           tensor columns: auto (default: the finest-level product\n"
        "                        when the tensor allows it), entries, or fine\n"
        "  --mem-mb N            memory cap of the columns and of the solver, each (1024)\n"
        "  --threads N           worker threads (0 = all cores, default)\n"
        "Outputs (nothing is written on any error):\n"
        "  -o FILE.exr           recovered light, lat-long float EXR (+ FILE.png preview);\n"
        "                        with --frames a pattern with %%d, else FILE_f000.exr, ...\n"
        "  --width W             lat-long width (height W/2; default 256)\n"
        "  --latlong-convention C  axes of -o and of a lat-long --truth: openexr (default),\n"
        "                        mitsuba, blender or pbrt (docs/CONVENTIONS.md)\n"
        "  --exposure E          PNG preview exposure in stops (0)\n"
        "  --domain-image FILE   the light on the scene's domain (cube strip or octa square)\n"
        "  --coeffs FILE.twl     the kept coefficients as a triwave container (twinfo)\n"
        "  --coverage FILE       how well the views saw each direction of the light, lat-long\n"
        "                        (EXR, or PNG when FILE ends in .png): grey 1 = the best-seen\n"
        "                        direction, 0 = unseen; red where it is counted unobserved\n"
        "                        (below coverage.threshold of --json)\n"
        "  --truth MAP           true light: light errors in --json, and with -o a PNG strip\n"
        "                        truth | recovery | error (FILE_truth.png)\n"
        "  --trace FILE.csv      one row per refinement step (with --shard a %%d in FILE\n"
        "                        becomes K, and is needed)\n"
        "  --json                JSON report on stdout\n"
        "  -q, -v                quiet / a line per step\n"
        "At least one of -o, --coeffs and --json is required.\n"
        "Exit status: 0 ok, 1 failure, 2 usage (also --views or --held-out naming a view\n"
        "the scene does not have).\n");
}

/* Splits a comma list of at most REFINE_MAX_INPUTS distinct view numbers (below
 * TW_SCENE_MAX_VIEWS) into vals; returns the count, or −1 after printing what is wrong. */
static long refine_parse_uints(const char *flag, const char *s, unsigned *vals)
{
    long v[REFINE_MAX_INPUTS];
    int n = tw_cli_parse_long_list("twsolve refine", flag, s, 0, TW_SCENE_MAX_VIEWS - 1,
                                   REFINE_MAX_INPUTS, v);
    for (int k = 0; k < n; k++) {
        for (int i = 0; i < k; i++)
            if (v[i] == v[k]) {
                fprintf(stderr, "twsolve refine: %s: view %ld is listed twice\n", flag, v[k]);
                return -1;
            }
        vals[k] = (unsigned)v[k];
    }
    return n;
}

/* Splits the comma list s of input paths into a (copy owned by a); returns 0 or −1. */
static int refine_parse_inputs(refine_args *a, const char *flag, const char *s)
{
    if (a->observed_buf) {
        fprintf(stderr, "twsolve refine: give --observed, --observed-vertices or --transforms once\n");
        return -1;
    }
    char *items[REFINE_MAX_INPUTS];
    int n = tw_cli_split_list("twsolve refine", flag, s, REFINE_MAX_INPUTS, &a->observed_buf,
                              items);
    if (n < 0) return -1;
    for (int k = 0; k < n; k++) a->observed[k] = items[k];
    a->n_observed = (size_t)n;
    return 0;
}

int refine_pattern(const char *pattern, const long *vals, int nvals, char *out, size_t n)
{
    int used = 0;
    size_t o = 0;
    for (const char *p = pattern; *p; p++) {
        char piece[48];
        size_t len;
        if (*p != '%') {
            piece[0] = *p, len = 1;
        } else if (p[1] == '%') {
            piece[0] = '%', len = 1, p++;
        } else {
            const char *q = p + 1;
            int zero = *q == '0';
            if (zero) q++;
            int width = 0;
            while (*q >= '0' && *q <= '9' && width < 100) width = width * 10 + (*q++ - '0');
            if (*q != 'd' || width >= 20 || used == nvals) return -1;
            len = (size_t)snprintf(piece, sizeof piece, zero ? "%0*ld" : "%*ld", width,
                                   vals[used]);
            used++;
            p = q;
        }
        if (o + len >= n) return -1;
        memcpy(out + o, piece, len);
        o += len;
    }
    if (o >= n) return -1;
    out[o] = 0;
    return used;
}

/* Parses --method's word into *m; returns 0 or −1. */
static int refine_parse_method(const char *s, tw_refine_method *m)
{
    static const struct { const char *w; tw_refine_method m; } tab[] = {
        {"rank", TW_REFINE_RANK}, {"magnitude", TW_REFINE_MAGNITUDE}, {"full", TW_REFINE_FULL},
        {"tikhonov", TW_REFINE_TIKHONOV}, {"gradient", TW_REFINE_GRADIENT},
        {"data", TW_REFINE_DATA}};
    for (size_t i = 0; i < sizeof tab / sizeof *tab; i++)
        if (!strcmp(s, tab[i].w)) return *m = tab[i].m, 0;
    fprintf(stderr, "twsolve refine: --method: '%s' is not data, rank, magnitude, full, "
            "tikhonov or gradient\n", s);
    return -1;
}

const char *refine_method_name(tw_refine_method m)
{
    switch (m) {
    case TW_REFINE_RANK: return "rank";
    case TW_REFINE_MAGNITUDE: return "magnitude";
    case TW_REFINE_FULL: return "full";
    case TW_REFINE_TIKHONOV: return "tikhonov";
    case TW_REFINE_GRADIENT: return "gradient";
    case TW_REFINE_DATA: return "data";
    }
    return "unknown";
}

const char *refine_tol_rule_name(tw_tol_rule t)
{
    return t == TW_TOL_DISCREPANCY ? "discrepancy" : t == TW_TOL_KFOLD ? "kfold" : "fixed";
}

/* Returns 1 when path ends in ext. */
static int ends_with(const char *path, const char *ext)
{
    size_t n = strlen(path), e = strlen(ext);
    return n > e && !strcmp(path + n - e, ext);
}

/* Sets the frame range [frame_lo, frame_hi) of --shard K/N (block K of N contiguous blocks
 * of the F frames: ⌊K·F/N⌋ … ⌊(K+1)·F/N⌋ − 1) and this part's --trace name; 0 or −1. */
static int refine_check_shard(refine_args *a)
{
    static const char *prog = "twsolve refine";
    long n = a->shard.count, k = a->shard.index, frames = a->frames ? a->frames : 1;
    a->frame_lo = k * frames / n;
    a->frame_hi = (k + 1) * frames / n;
    if (n == 1) return 0;
    if (!a->frames)
        return fprintf(stderr, "%s: --shard splits frames: it needs --frames F\n", prog), -1;
    if (n > a->frames)
        return fprintf(stderr, "%s: --shard %ld/%ld: more parts than the %ld frames\n", prog, k,
                       n, a->frames), -1;
    if (a->trace) {
        int t = tw_shard_name(a->trace, a->shard.index, a->trace_name, sizeof a->trace_name);
        if (t <= 0)
            return fprintf(stderr, "%s: --trace '%s': with --shard the name needs one %%d (the "
                           "part; %%%% for a literal %%)\n", prog, a->trace), -1;
        a->trace = a->trace_name;
    }
    return 0;
}

/* Checks the combination of parsed flags (what needs no file); returns 0 or −1. */
static int refine_check(refine_args *a)
{
    static const char *prog = "twsolve refine";
    if (!a->scene) return fprintf(stderr, "%s: --scene is required\n", prog), -1;
    if (!a->n_observed)
        return fprintf(stderr, "%s: --observed, --observed-vertices or --transforms is "
                       "required\n", prog), -1;
    if (!a->out && !a->coeffs && !a->json)
        return fprintf(stderr, "%s: nothing to write: give -o FILE.exr, --coeffs FILE.twl or "
                       "--json\n", prog), -1;
    if (a->out && !ends_with(a->out, ".exr"))
        return fprintf(stderr, "%s: -o: '%s' must end in .exr (the PNG preview goes next to "
                       "it)\n", prog, a->out), -1;
    int two = 0; /* one entry with (frame, view) conversions */
    if (a->frames) {
        char tmp[4096];
        long v[2] = {0, 0};
        for (size_t i = 0; i < a->n_observed; i++) {
            int c = refine_pattern(a->observed[i], v, 2, tmp, sizeof tmp);
            if (c < 1 || (c == 2 && a->n_observed != 1))
                return fprintf(stderr, "%s: --frames: '%s' must hold the frame as %%d or %%0Nd "
                               "(and the view as a second one when it is the only entry)\n",
                               prog, a->observed[i]), -1;
            two = c == 2;
        }
        const char *pats[4] = {a->out, a->coeffs, a->domain_image, a->coverage};
        for (int k = 0; k < 4; k++)
            if (pats[k] && refine_pattern(pats[k], v, 1, tmp, sizeof tmp) < 0)
                return fprintf(stderr, "%s: '%s': an output pattern takes at most one %%d (the "
                               "frame)\n", prog, pats[k]), -1;
        if (a->truth && refine_pattern(a->truth, v, 1, tmp, sizeof tmp) < 0)
            return fprintf(stderr, "%s: --truth '%s': at most one %%d (the frame)\n", prog,
                           a->truth), -1;
    } else {
        for (size_t i = 0; i < a->n_observed; i++)
            if (strchr(a->observed[i], '%'))
                return fprintf(stderr, "%s: '%s' looks like a pattern: give --frames F\n",
                               prog, a->observed[i]), -1;
    }
    if (refine_check_shard(a)) return -1;
    if (two && !a->n_views)
        return fprintf(stderr, "%s: a (frame, view) pattern needs --views LIST\n", prog), -1;
    if (a->n_views && !two && a->n_views != a->n_observed)
        return fprintf(stderr, "%s: %zu inputs but %zu --views\n", prog, a->n_observed,
                       a->n_views), -1;
    if (!a->n_views) {
        a->n_views = a->n_observed;
        for (size_t i = 0; i < a->n_views; i++) a->views[i] = (unsigned)i;
    }
    size_t solve = a->n_views;
    for (size_t h = 0; h < a->n_held; h++) {
        size_t i = 0;
        while (i < a->n_views && a->views[i] != a->held[h]) i++;
        if (i == a->n_views)
            return fprintf(stderr, "%s: --held-out view %u is not among the input views\n",
                           prog, a->held[h]), -1;
        solve--;
    }
    if (!solve)
        return fprintf(stderr, "%s: --held-out leaves no view for the solve\n", prog), -1;
    if (a->noise_sigma >= 0 && a->noise_rel >= 0)
        return fprintf(stderr, "%s: --noise-sigma and --noise-rel exclude each other\n",
                       prog), -1;
    int pixel_flag = a->subpixels != 1 || a->background || a->merge_triangles;
    if (a->merge_triangles && a->background)
        return fprintf(stderr, "%s: --merge-triangles and --background exclude each other\n",
                       prog), -1;
    if ((a->vertices || a->vertex_samples) && pixel_flag)
        return fprintf(stderr, "%s: --subpixels, --background and --merge-triangles read "
                       "images as pixel rows: "
                       "not with %s\n", prog, a->vertices ? "--observed-vertices"
                                                         : "--vertex-samples"), -1;
    if (a->vertices && a->vertex_samples)
        return fprintf(stderr, "%s: --vertex-samples reads images: not with "
                       "--observed-vertices\n", prog), -1;
    return 0;
}

/* Parses --rank-tol's value; returns 0 or −1. */
static int refine_parse_tol(refine_args *a, const char *val)
{
    if (!strcmp(val, "auto")) a->tol_rule = TW_TOL_DISCREPANCY;
    else if (!strcmp(val, "kfold")) a->tol_rule = TW_TOL_KFOLD;
    else {
        a->tol_rule = TW_TOL_FIXED;
        return tw_cli_parse_double("twsolve refine", "--rank-tol", val, 0, 1, &a->rank_tol);
    }
    return 0;
}

/* One flag of the table below: its word, what its value is, the range, and where it goes. */
typedef struct refine_flag {
    const char *name;         /* the flag as typed */
    char kind;                /* 'p' path, 'l' long, 'd' double, 's' switch (int = 1) */
    double lo, hi;            /* range of a number */
    size_t off;               /* offset of the field in refine_args */
} refine_flag;

#define RF(name, kind, lo, hi, field) {name, kind, lo, hi, offsetof(refine_args, field)}
static const refine_flag refine_flags[] = {
    RF("--scene", 'p', 0, 0, scene),
    RF("--tensor", 'p', 0, 0, tensor),
    RF("-o", 'p', 0, 0, out),
    RF("--domain-image", 'p', 0, 0, domain_image),
    RF("--coeffs", 'p', 0, 0, coeffs),
    RF("--coverage", 'p', 0, 0, coverage),
    RF("--unobserved-prior", 'p', 0, 0, prior_word),
    RF("--truth", 'p', 0, 0, truth),
    RF("--trace", 'p', 0, 0, trace),
    RF("--frames", 'l', 1, 100000, frames),
    RF("--width", 'l', 2, 16384, width),
    RF("--image-width", 'l', 1, 16384, image_w),
    RF("--image-height", 'l', 1, 16384, image_h),
    RF("--max-level", 'l', 0, TW_DOMAIN_MAX_LEVEL - 1, max_level),
    RF("--max-coeffs", 'l', 0, 1L << 30, max_coeffs),
    RF("--kfold", 'l', 2, 100, kfold),
    RF("--budget-v", 'l', 0, 1L << 30, budget_v),
    RF("--budget-rho", 'l', 0, 1L << 30, budget_rho),
    RF("--mem-mb", 'l', 1, 1L << 20, mem_mb),
    RF("--grad-steps", 'l', 1, 10000000, grad_steps),
    RF("--subpixels", 'l', 1, 16, subpixels),
    RF("--background", 's', 0, 0, background),
    RF("--background-stride", 'l', 1, 4096, bg_stride),
    RF("--merge-triangles", 's', 0, 0, merge_triangles),
    RF("--vertex-samples", 's', 0, 0, vertex_samples),
    RF("--threads", 'l', 0, 4096, threads),
    RF("--rank-tol-sigma", 'd', 0, 1, rank_tol_sigma),
    RF("--noise-sigma", 'd', 0, 1e30, noise_sigma),
    RF("--noise-rel", 'd', 0, 100, noise_rel),
    RF("--eps", 'd', 0, 1e30, eps),
    RF("--grad-lr", 'd', 1e-12, 1e6, grad_lr),
    RF("--grad-target", 'd', 0, 1e30, grad_target),
    RF("--exposure", 'd', -64, 64, exposure),
    RF("--nonneg", 's', 0, 0, nonneg),
    RF("--allow-negative", 's', 0, 0, allow_negative),
    RF("--independent-frames", 's', 0, 0, independent),
    RF("--clamp-negative", 's', 0, 0, clamp),
    RF("--json", 's', 0, 0, json),
    RF("-q", 's', 0, 0, quiet),
    RF("--quiet", 's', 0, 0, quiet),
    RF("-v", 's', 0, 0, verbose),
    RF("--verbose", 's', 0, 0, verbose),
};
#undef RF

/* Parses one flag whose value (if any) is val; returns the argv entries consumed (1 or 2),
 * 0 when f is not a table flag, −1 after printing an error. */
static int refine_parse_table(refine_args *a, const char *f, const char *val)
{
    static const char *prog = "twsolve refine";
    for (size_t t = 0; t < sizeof refine_flags / sizeof *refine_flags; t++) {
        const refine_flag *fl = &refine_flags[t];
        if (strcmp(f, fl->name)) continue;
        char *field = (char *)a + fl->off;
        if (fl->kind == 's') {
            *(int *)(void *)field = 1;
            return 1;
        }
        if (!val) return fprintf(stderr, "%s: %s needs a value\n", prog, f), -1;
        if (fl->kind == 'p') *(const char **)(void *)field = val;
        else if (fl->kind == 'l') {
            if (tw_cli_parse_long(prog, f, val, (long)fl->lo, (long)fl->hi,
                                  (long *)(void *)field))
                return -1;
        } else if (tw_cli_parse_double(prog, f, val, fl->lo, fl->hi, (double *)(void *)field)) {
            return -1;
        }
        return 2;
    }
    return 0;
}

/* Parses the flags with their own rules (lists, words); same returns as refine_parse_table. */
static int refine_parse_special(refine_args *a, const char *f, const char *val)
{
    static const char *prog = "twsolve refine";
    int known = !strcmp(f, "--observed") || !strcmp(f, "--observed-vertices") ||
                !strcmp(f, "--views") || !strcmp(f, "--held-out") || !strcmp(f, "--method") ||
                !strcmp(f, "--rank-tol") || !strcmp(f, "--lambda") || !strcmp(f, "--shard") ||
                !strcmp(f, "--latlong-convention") || !strcmp(f, "--transforms") ||
                !strcmp(f, "--columns");
    if (!known) return 0;
    if (!val) return fprintf(stderr, "%s: %s needs a value\n", prog, f), -1;
    if (!strcmp(f, "--transforms")) {
        if (refine_transforms_args(a, val)) return -1;
    } else if (!strcmp(f, "--observed") || !strcmp(f, "--observed-vertices")) {
        if (refine_parse_inputs(a, f, val)) return -1;
        a->vertices = f[10] == '-';
    } else if (!strcmp(f, "--views") || !strcmp(f, "--held-out")) {
        int views = f[2] == 'v';
        long n = refine_parse_uints(f, val, views ? a->views : a->held);
        if (n < 0) return -1;
        if (views) a->n_views = (size_t)n;
        else a->n_held = (size_t)n;
    } else if (!strcmp(f, "--method")) {
        if (refine_parse_method(val, &a->method)) return -1;
    } else if (!strcmp(f, "--rank-tol")) {
        if (refine_parse_tol(a, val)) return -1;
    } else if (!strcmp(f, "--shard")) {
        if (tw_shard_parse(prog, val, &a->shard)) return -1;
    } else if (!strcmp(f, "--latlong-convention")) {
        if (tw_latlong_convention_flag(prog, val, &a->latlong)) return -1;
    } else if (!strcmp(f, "--columns")) {
        if (!strcmp(val, "auto")) a->columns = TW_COLS_AUTO;
        else if (!strcmp(val, "entries")) a->columns = TW_COLS_ENTRIES;
        else if (!strcmp(val, "fine")) a->columns = TW_COLS_FINE;
        else return fprintf(stderr, "%s: --columns: '%s' is not auto, entries or fine\n", prog,
                            val), -1;
    } else if (strcmp(val, "auto") && tw_cli_parse_double(prog, f, val, 0, 1e30, &a->lambda)) {
        return -1;
    }
    return 2;
}

int refine_parse(int argc, char **argv, refine_args *a)
{
    *a = (refine_args){.width = 256, .image_w = 512, .image_h = 512,
                       .method = TW_REFINE_DATA, .max_level = -1, .rank_tol = 0,
                       .tol_rule = TW_TOL_DISCREPANCY, .kfold = 5, .noise_sigma = -1,
                       .noise_rel = -1, .lambda = -1, .mem_mb = 1024, .subpixels = 1,
                       .bg_stride = 8,
                       .shard = {.count = 1}};
    for (int i = 1; i < argc; i++) {
        const char *f = argv[i], *val = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(f, "--help") || !strcmp(f, "-h")) return 1;
        int used = refine_parse_table(a, f, val);
        if (used == 0) used = refine_parse_special(a, f, val);
        if (used < 0) return -1;
        if (used == 0) {
            tw_cli_unknown_flag("twsolve refine", f);
            return -1;
        }
        i += used - 1;
    }
    if (a->width % 2) {
        fprintf(stderr, "twsolve refine: --width %ld: must be even (height = width/2)\n",
                a->width);
        return -1;
    }
    if (a->width % 4 && (a->latlong == TW_LATLONG_BLENDER || a->latlong == TW_LATLONG_PBRT)) {
        fprintf(stderr, "twsolve refine: --width %ld: the %s convention needs a multiple of 4 "
                "(its columns move by a quarter turn)\n", a->width,
                tw_latlong_convention_name((tw_latlong_convention)a->latlong));
        return -1;
    }
    a->nonneg = !a->allow_negative; /* non-negative unless asked otherwise */
    a->unobserved_prior = TW_PRIOR_ZERO;
    if (a->prior_word && refine_parse_prior("twsolve refine", a->prior_word, &a->unobserved_prior))
        return -1;
    return refine_check(a);
}

void refine_args_free(refine_args *a)
{
    free(a->observed_buf);
    a->observed_buf = NULL;
}
