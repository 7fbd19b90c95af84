/* relight.c — an example of relighting a baked scene from another program through the
 * public solver API (triwave/render.h, libtriwave-solver).
 *
 * Build against an installed triwave:
 *     cc -std=c11 relight.c $(pkg-config --cflags --libs triwave-solver) -o relight
 * Run:
 *     ./relight SCENE.tws LIGHT.exr [--tensor T.twt] [--view K] [--image OUT.pfm]
 *
 * It opens the scene (with a tensor, or without one for a scene baked in haar: the Haar
 * closed form), reads the environment map, relights every vertex for view K and prints one
 * line per vertex, "red green blue", as the floats `twsolve render --vertices` writes (so the
 * two can be compared to the last bit), then a summary on stderr: the mean radiance, the
 * time and the coefficients used.  It also renders the reference (texel quadrature) and
 * reports the wavelet render's error against it, and with --image writes the view as a PFM
 * (colour; uncovered pixels black).  Every error path frees what it holds. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <triwave/render.h>

/* Writes rgba (width × height × 4 floats, row 0 at the top) as a colour PFM (RGB only, rows
 * bottom to top, little-endian scale); returns 0 or -1. */
static int write_pfm(const char *path, const float *rgba, unsigned width, unsigned height)
{
    FILE *fp = fopen(path, "wb");
    if (!fp) return -1;
    int ok = fprintf(fp, "PF\n%u %u\n-1.0\n", width, height) > 0;
    for (unsigned y = height; ok && y-- > 0;)
        for (unsigned x = 0; ok && x < width; x++)
            ok = fwrite(rgba + 4 * ((size_t)y * width + x), sizeof(float), 3, fp) == 3;
    return fclose(fp) == 0 && ok ? 0 : -1;
}

int main(int argc, char **argv)
{
    const char *scene = NULL, *light = NULL, *tensor = NULL, *image = NULL;
    unsigned view = 0;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--tensor") && i + 1 < argc) tensor = argv[++i];
        else if (!strcmp(argv[i], "--view") && i + 1 < argc) view = (unsigned)atoi(argv[++i]);
        else if (!strcmp(argv[i], "--image") && i + 1 < argc) image = argv[++i];
        else if (!scene) scene = argv[i];
        else if (!light) light = argv[i];
        else scene = NULL, i = argc; /* anything else: usage */
    }
    if (!scene || !light) {
        fprintf(stderr, "usage: relight SCENE.tws LIGHT [--tensor T.twt] [--view K] "
                "[--image OUT.pfm]\n");
        return 2;
    }
    tw_error err = {0};
    tw_renderer *r = NULL;
    tw_renderer_options opt = {.size = sizeof opt, .threads = 0}; /* 0: all cores */
    tw_renderer_info info = {.size = sizeof info};
    double *rgb = NULL, *ref = NULL;
    float *rgba = NULL;
    int status = 1;
    if (tw_renderer_open(scene, tensor, &opt, &r, &err) != TW_OK ||
        tw_renderer_get_info(r, &info) != TW_OK ||
        tw_renderer_set_light_file(r, light, &err) != TW_OK)
        goto done;
    size_t n = (size_t)info.vertices;
    rgb = malloc(3 * (n ? n : 1) * sizeof *rgb);
    ref = malloc(3 * (n ? n : 1) * sizeof *ref);
    if (!rgb || !ref) {
        snprintf(err.message, sizeof err.message, "out of memory for %zu vertices", n);
        goto done;
    }
    tw_renderer_request req = {.size = sizeof req, .view = view}; /* default path */
    tw_renderer_stats st = {.size = sizeof st};
    if (tw_renderer_vertices(r, &req, rgb, 3 * n, &st, &err) != TW_OK) goto done;
    for (size_t v = 0; v < n; v++)
        printf("%.9g %.9g %.9g\n", (float)rgb[3 * v], (float)rgb[3 * v + 1],
               (float)rgb[3 * v + 2]);
    double mean[3] = {0, 0, 0};
    for (size_t v = 0; v < n; v++)
        for (int c = 0; c < 3; c++) mean[c] += rgb[3 * v + c] / (double)(n ? n : 1);
    fprintf(stderr, "relight: %zu vertices (%s, L = %u), %s path: mean radiance %.6g %.6g "
            "%.6g in %.3f s; %llu light, %llu V, %llu rho coefficients\n", n, info.family_v,
            info.level, st.path == TW_RENDERER_PATH_TENSOR ? "tensor" : "haar", mean[0], mean[1],
            mean[2], st.total_seconds, (unsigned long long)st.light_kept,
            (unsigned long long)st.nnz_v, (unsigned long long)st.nnz_rho);
    if (info.reference_level > 0) { /* how far the wavelet render is from the quadrature */
        tw_renderer_request rq = {.size = sizeof rq, .path = TW_RENDERER_PATH_REFERENCE,
                                  .view = view};
        if (tw_renderer_vertices(r, &rq, ref, 3 * n, NULL, &err) != TW_OK) goto done;
        double d2 = 0, r2 = 0;
        for (size_t i = 0; i < 3 * n; i++)
            d2 += (rgb[i] - ref[i]) * (rgb[i] - ref[i]), r2 += ref[i] * ref[i];
        fprintf(stderr, "relight: relative L2 error against the reference (level %u): %.4g\n",
                info.reference_level, r2 > 0 ? sqrt(d2 / r2) : 0.0);
    }
    if (image) {
        unsigned w = 256, h = 192;
        rgba = malloc(4 * (size_t)w * h * sizeof *rgba);
        if (!rgba) {
            snprintf(err.message, sizeof err.message, "out of memory for the image");
            goto done;
        }
        if (tw_renderer_draw(r, view, NULL, rgb, 3 * n, w, h, rgba, 4 * (size_t)w * h, &err) !=
            TW_OK)
            goto done;
        if (write_pfm(image, rgba, w, h) != 0) {
            snprintf(err.message, sizeof err.message, "%s: cannot write", image);
            goto done;
        }
    }
    status = 0;
done:
    if (status) fprintf(stderr, "relight: %s\n", err.message[0] ? err.message : "failed");
    free(rgba);
    free(ref);
    free(rgb);
    tw_renderer_destroy(r);
    return status;
}
