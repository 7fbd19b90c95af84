/* compaction_cmd.c — `twgen compaction`: how well each wavelet family compacts the energy of
 * an image (the interim demo of issue 2).  For each family the image is projected onto the
 * periodized orthonormal face basis (tw_dwt2_project) and the command reports how many
 * coefficients hold 99% / 99.9% / 99.99% of the energy and the L2 error of keeping only the
 * largest 1% / 5%.  Input: an image (EXR/HDR/PFM through io/, Rec. 709 luminance)
 * centre-cropped to the largest power-of-two square of side <= 2^--level; an environment
 * map resampled into the equal-area octahedral square of side 2^--level; or by default the
 * built-in smooth-plus-edges test image. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "io/envmap.h"
#include "io/latlong.h"
#include "precompute/cli/commands_internal.h"
#include "precompute/compaction/compaction_internal.h"
#include "triwave/dwt.h"

#define DEFAULT_FAMILIES "haar,db2,db4,db8,sym4,sym8,coif1,coif2,coif3,coif5"
#define MAX_FAMILIES 64


/* ---- inputs: images and environment maps (io/envmap.h) ------------------------------ */

/* Returns the Rec. 709 luminance of linear RGB. */
static double luminance(const float *rgb)
{
    return 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2];
}

/* Loads an EXR/HDR/PFM image as luminance, centre-cropped to the largest 2^L square with
 * L <= max_level; returns a malloc'd image and sets *L, or NULL after printing why. */
static double *image_load(const char *path, unsigned max_level, unsigned *L)
{
    tw_image im;
    tw_error err;
    if (tw_image_read(path, NULL, &im, &err) != TW_OK) {
        fprintf(stderr, "twgen compaction: %s\n", err.message);
        return NULL;
    }
    int side = im.width < im.height ? im.width : im.height;
    unsigned l = 0;
    while (l < max_level && (2L << l) <= side) l++;
    size_t n = (size_t)1 << l;
    size_t x0 = ((size_t)im.width - n) / 2, y0 = ((size_t)im.height - n) / 2;
    double *img = malloc(n * n * sizeof *img);
    if (!img) {
        fprintf(stderr, "twgen compaction: %s: out of memory\n", path);
    } else {
        for (size_t y = 0; y < n; y++)
            for (size_t x = 0; x < n; x++)
                img[y * n + x] = luminance(im.rgb + 3 * ((y0 + y) * (size_t)im.width + x0 + x));
        *L = l;
    }
    tw_image_free(&im);
    return img;
}

/* Loads an environment map (lat-long in convention `latlong`, io/latlong.h, or cube)
 * resampled into the equal-area octahedral square of side 2^L (docs/CONVENTIONS.md), as
 * luminance; NULL after printing why. */
static double *envmap_load(const char *path, unsigned L, int latlong)
{
    tw_image im;
    tw_error err;
    tw_domain d;
    tw_image_read_options opt = {.latlong_convention = latlong};
    if (tw_envmap_read(path, &opt, &im, &err) != TW_OK) {
        fprintf(stderr, "twgen compaction: %s\n", err.message);
        return NULL;
    }
    double *img = NULL, *rgb = NULL;
    if (tw_domain_init(&d, TW_DOMAIN_OCTA, L) != TW_OK) {
        fprintf(stderr, "twgen compaction: --level %u: no octahedral domain\n", L);
        goto done;
    }
    size_t n = tw_domain_texels(&d);
    rgb = malloc(n * 3 * sizeof *rgb);
    img = malloc(n * sizeof *img);
    if (!rgb || !img) {
        fprintf(stderr, "twgen compaction: %s: out of memory\n", path);
        free(img);
        img = NULL;
        goto done;
    }
    if (tw_envmap_resample(&im, &d, rgb, NULL, &err) != TW_OK) {
        fprintf(stderr, "twgen compaction: %s: %s\n", path, err.message);
        free(img);
        img = NULL;
        goto done;
    }
    for (size_t i = 0; i < n; i++)
        img[i] = 0.2126 * rgb[3 * i] + 0.7152 * rgb[3 * i + 1] + 0.0722 * rgb[3 * i + 2];
done:
    free(rgb);
    tw_image_free(&im);
    return img;
}

/* ---- command line --------------------------------------------------------------------- */

/* Prints the usage text to fp. */
static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: twgen compaction [--input IMAGE | --envmap MAP] [--level L] [--family LIST]\n"
            "                        [--json] [--threads N] [-q] [-v]\n\n"
            "Energy compaction per wavelet family: the image is projected onto the periodized\n"
            "orthonormal 2^L x 2^L face basis; for each family prints the number of detail\n"
            "coefficients holding 99%% / 99.9%% / 99.99%% of the energy (the mean excluded) and\n"
            "the relative L2 error ||f - f_K|| / ||f - mean|| when only the largest 1%% / 5%%\n"
            "of the coefficients are kept.\n\n"
            "  --input FILE   EXR, HDR or PFM image (luminance), centre-cropped to the\n"
            "                 largest power-of-two square of side <= 2^L\n"
            "  --envmap FILE  lat-long or cube environment map (EXR/HDR/PFM), resampled into\n"
            "                 the equal-area octahedral square of side 2^L (luminance)\n"
            "  --latlong-convention C  axes of a lat-long --envmap: openexr (default),\n"
            "                 mitsuba, blender or pbrt (docs/CONVENTIONS.md)\n"
            "                 default input: a built-in smooth-plus-edges test image, 2^L side\n"
            "  --level L      1..12 (default 8: 256 x 256)\n"
            "  --family LIST  comma-separated names or filter files (default\n"
            "                 " DEFAULT_FAMILIES ")\n"
            "  --json         machine-readable output on stdout\n"
            "  --threads N    families measured in parallel (0 = all cores; default 1)\n"
            "  -q / -v        no progress bar / also print timings\n"
            "Exit status: 0 ok, 1 failure, 2 usage.\n");
}

int twgen_cmd_compaction(int argc, char **argv)
{
    const char *input = NULL, *envmap = NULL;
    char famlist[4096] = DEFAULT_FAMILIES;
    long level = 8, threads = 1;
    int json = 0, quiet = 0, verbose = 0, latlong = 0;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        int has_val = i + 1 < argc;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            return TW_EXIT_OK;
        } else if (!strcmp(a, "--json")) {
            json = 1;
        } else if (!strcmp(a, "-q")) {
            quiet = 1;
        } else if (!strcmp(a, "-v")) {
            verbose = 1;
        } else if (!strcmp(a, "--input") && has_val) {
            input = argv[++i];
        } else if (!strcmp(a, "--envmap") && has_val) {
            envmap = argv[++i];
        } else if (!strcmp(a, "--latlong-convention") && has_val) {
            if (tw_latlong_convention_flag("twgen compaction", argv[++i], &latlong))
                return TW_EXIT_USAGE;
        } else if (!strcmp(a, "--level") && has_val) {
            if (tw_cli_parse_long("twgen compaction", "--level", argv[++i], 1,
                                  TW_DWT_MAX_LEVEL, &level))
                return TW_EXIT_USAGE;
        } else if (!strcmp(a, "--threads") && has_val) {
            if (tw_cli_parse_long("twgen compaction", "--threads", argv[++i], 0, 1024,
                                  &threads))
                return TW_EXIT_USAGE;
        } else if (!strcmp(a, "--family") && has_val) {
            if (strlen(argv[i + 1]) >= sizeof famlist || !*argv[i + 1]) {
                fprintf(stderr, "twgen compaction: --family: empty or too long list\n");
                return TW_EXIT_USAGE;
            }
            strcpy(famlist, argv[++i]);
        } else {
            static const char *valued[] = {"--input", "--envmap", "--latlong-convention",
                                           "--level", "--threads", "--family"};
            int known = 0;
            for (size_t k = 0; k < sizeof valued / sizeof *valued; k++)
                known |= !strcmp(a, valued[k]);
            if (known) fprintf(stderr, "twgen compaction: %s needs a value; see twgen "
                               "compaction --help\n", a);
            else if (a[0] == '-') tw_cli_unknown_flag("twgen compaction", a);
            else fprintf(stderr, "twgen compaction: unexpected argument '%s'; see "
                         "twgen compaction --help\n", a);
            return TW_EXIT_USAGE;
        }
    }
    if (input && envmap) {
        fprintf(stderr, "twgen compaction: give --input or --envmap, not both\n");
        return TW_EXIT_USAGE;
    }
    char *names[MAX_FAMILIES], *cut = NULL;
    int nf = tw_cli_split_list("twgen compaction", "--family", famlist, MAX_FAMILIES, &cut,
                               names);
    if (nf < 0) return TW_EXIT_USAGE;
    tw_family *fams[MAX_FAMILIES] = {0};
    int status = TW_EXIT_FAILURE;
    double *img = NULL;
    for (int k = 0; k < nf; k++) {
        tw_error err;
        if (tw_family_create(names[k], &fams[k], &err) != TW_OK) {
            fprintf(stderr, "twgen compaction: %s\n", err.message);
            goto done;
        }
    }
    unsigned L = (unsigned)level;
    if (input) {
        img = image_load(input, L, &L);
        if (!img) goto done;
    } else if (envmap) {
        img = envmap_load(envmap, L, latlong);
        if (!img) goto done;
    } else {
        img = malloc(((size_t)1 << (2 * L)) * sizeof *img);
        if (!img) {
            fprintf(stderr, "twgen compaction: out of memory for a %u-level image\n", L);
            goto done;
        }
        tw_compaction_test_image(img, L);
    }
    tw_compaction res[MAX_FAMILIES];
    double secs[MAX_FAMILIES];
    int failed = 0, done_count = 0;
    tw_progress bar;
    tw_progress_start(&bar, "compaction", (uint64_t)nf, quiet);
#pragma omp parallel for schedule(dynamic, 1) num_threads(tw_cli_threads(threads))
    for (int k = 0; k < nf; k++) {
        double t0 = tw_now_seconds();
        if (tw_compaction_measure(fams[k], img, L, &res[k]) != TW_OK) {
#pragma omp atomic write
            failed = 1;
        }
        secs[k] = tw_now_seconds() - t0;
#pragma omp critical
        tw_progress_update(&bar, (uint64_t)++done_count);
    }
    tw_progress_finish(&bar);
    if (failed) {
        fprintf(stderr, "twgen compaction: out of memory for a %u-level image\n", L);
        goto done;
    }
    size_t n = (size_t)1 << (2 * L);
    char src[4200];
    if (envmap)
        snprintf(src, sizeof src, "%s (octahedral)", envmap);
    else
        snprintf(src, sizeof src, "%s", input ? input : "built-in test image");
    if (json) {
        printf("{\"image\": ");
        tw_cli_json_string(stdout, src, 0);
        printf(", \"side\": %zu, \"level\": %u, \"coefficients\": %zu, \"families\": [", n >> L,
               L, n);
        for (int k = 0; k < nf; k++) {
            printf("%s\n  {\"family\": ", k ? "," : "");
            tw_cli_json_string(stdout, tw_family_name(fams[k]), 0);
            printf(", \"filter_length\": %zu, \"vanishing_moments\": %u, \"energy\": %.17g, "
                   "\"need_99\": %zu, \"need_99_9\": %zu, \"need_99_99\": %zu, "
                   "\"rel_l2_top_1pct\": %.6g, \"rel_l2_top_5pct\": %.6g, \"seconds\": %.6f}",
                   tw_family_length(fams[k]), tw_family_vanishing_moments(fams[k]),
                   res[k].energy, res[k].need[0], res[k].need[1], res[k].need[2],
                   res[k].err_top[0], res[k].err_top[1], secs[k]);
        }
        printf("\n]}\n");
    } else {
        printf("%s, %zu x %zu (L = %u), %zu coefficients; energy excludes the mean\n", src,
               n >> L, n >> L, L, n);
        printf("%-10s %3s %3s %10s %10s %10s %12s %12s%s\n", "family", "N", "vm", "99%",
               "99.9%", "99.99%", "L2 top 1%", "L2 top 5%", verbose ? "      ms" : "");
        for (int k = 0; k < nf; k++) {
            printf("%-10s %3zu %3u %10zu %10zu %10zu %12.4e %12.4e", tw_family_name(fams[k]),
                   tw_family_length(fams[k]), tw_family_vanishing_moments(fams[k]),
                   res[k].need[0], res[k].need[1], res[k].need[2], res[k].err_top[0],
                   res[k].err_top[1]);
            if (verbose) printf(" %8.2f", secs[k] * 1e3);
            putchar('\n');
        }
    }
    status = fflush(stdout) == 0 ? TW_EXIT_OK : TW_EXIT_FAILURE;
done:
    for (int k = 0; k < nf; k++) tw_family_destroy(fams[k]);
    free(img);
    free(cut);
    return status;
}
