/* recover.c — an example of recovering an environment light from photographs of a baked
 * scene through the public inverse API (triwave/refine.h, libtriwave-solver).
 *
 * Build against an installed triwave:
 *     cc -std=c11 recover.c $(pkg-config --cflags --libs triwave-solver) -o recover
 * Run:
 *     ./recover [--held-out K] [--check MAX] SCENE.tws SIDE OUT.pfm IMAGE0 IMAGE1 ...
 *
 * IMAGEi (EXR, HDR or PFM, SIDE × SIDE pixels, linear radiance) is the photograph of the
 * scene's view i, taken with the camera the scene was baked with; view K is held out of the
 * solve and used to measure the light (the relative RMS error of a re-render of that view
 * against its photograph).  The light is found with the defaults of `twsolve refine` (the
 * data-driven tree, τ from the noise, kept non-negative) and written to OUT.pfm as a
 * 256 × 128 lat-long map (OpenEXR's lat-long axes, row 0 at the top of the image).
 *
 * --check MAX exits 1 unless a held-out error was measured and is at most MAX.  Every error
 * path frees what it holds and prints the library's message. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <triwave/refine.h>

enum { WIDTH = 256, HEIGHT = WIDTH / 2 };

/* Writes a width × height RGB image (row 0 at the top) as a little-endian PFM; 0 or −1. */
static int write_pfm(const char *path, const float *rgb, int width, int height)
{
    FILE *fp = fopen(path, "wb");
    if (!fp) return -1;
    int ok = fprintf(fp, "PF\n%d %d\n-1.0\n", width, height) > 0;
    for (int y = height - 1; ok && y >= 0; y--) /* PFM stores the bottom row first */
        ok = fwrite(rgb + 3 * (size_t)y * (size_t)width, sizeof *rgb, 3 * (size_t)width, fp) ==
             3 * (size_t)width;
    return fclose(fp) == 0 && ok ? 0 : -1;
}

/* Adds the photographs, refines, prints what was found and writes the light; returns the
 * held-out error in *rms (−1 without a held-out view).  0 or −1 after printing why. */
static int recover(tw_refiner *rf, char **images, int n, int held, const char *out, double *rms)
{
    tw_error err = {0};
    for (int i = 0; i < n; i++)
        if (tw_refiner_add_image(rf, images[i], (unsigned)i, i == held, &err) != TW_OK) {
            fprintf(stderr, "recover: %s\n", err.message);
            return -1;
        }
    tw_refiner_result *res = NULL;
    if (tw_refiner_run(rf, &res, &err) != TW_OK) {
        fprintf(stderr, "recover: %s\n", err.message);
        return -1;
    }
    size_t rank = 0;
    double residual = 0;
    tw_refiner_result_fit(res, &rank, NULL, &residual, NULL, NULL, NULL);
    printf("recovered %zu wavelet coefficients in %zu steps (rank %zu, residual %.4g)\n",
           tw_refiner_result_count(res), tw_refiner_result_step_count(res), rank, residual);
    *rms = -1;
    unsigned view = 0;
    if (tw_refiner_result_heldout(res, 0, &view, rms) == TW_OK)
        printf("held-out view %u re-rendered under the light: relative RMS %.4f\n", view, *rms);
    float *rgb = malloc(3 * (size_t)WIDTH * HEIGHT * sizeof *rgb);
    int rc = rgb ? 0 : -1;
    if (rc == 0 &&
        tw_refiner_result_latlong(res, WIDTH, rgb, 3 * (size_t)WIDTH * HEIGHT, &err) != TW_OK) {
        fprintf(stderr, "recover: %s\n", err.message);
        rc = -1;
    }
    if (rc == 0 && write_pfm(out, rgb, WIDTH, HEIGHT) != 0) {
        fprintf(stderr, "recover: cannot write %s\n", out);
        rc = -1;
    }
    if (rc == 0) printf("wrote the light to %s (%d x %d lat-long)\n", out, WIDTH, HEIGHT);
    free(rgb);
    tw_refiner_result_destroy(res);
    return rc;
}

int main(int argc, char **argv)
{
    int held = -1, a = 1;
    double check = -1;
    for (; a + 1 < argc && argv[a][0] == '-'; a += 2) {
        if (!strcmp(argv[a], "--held-out")) held = atoi(argv[a + 1]);
        else if (!strcmp(argv[a], "--check")) check = atof(argv[a + 1]);
        else break;
    }
    if (argc - a < 4) {
        fprintf(stderr, "usage: recover [--held-out K] [--check MAX] SCENE.tws SIDE OUT.pfm "
                "IMAGE0 IMAGE1 ...\n");
        return 2;
    }
    tw_refiner_options opts;
    tw_refiner_options_init(&opts);
    opts.image_width = opts.image_height = (unsigned)atoi(argv[a + 1]);
    opts.clamp_negative = 1; /* noisy photographs may hold slightly negative values */
    tw_refiner *rf = NULL;
    tw_error err = {0};
    if (tw_refiner_create(argv[a], NULL, &opts, &rf, &err) != TW_OK) {
        fprintf(stderr, "recover: %s\n", err.message);
        return 1;
    }
    double rms = -1;
    int rc = recover(rf, argv + a + 3, argc - a - 3, held, argv[a + 2], &rms);
    tw_refiner_destroy(rf);
    if (rc != 0) return 1;
    if (check >= 0 && !(rms >= 0 && rms <= check)) {
        fprintf(stderr, "recover: --check %g: held-out error %g\n", check, rms);
        return 1;
    }
    return 0;
}
