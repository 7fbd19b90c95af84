/* bench_seams.c — what periodizing each cube face on its own costs near the face edges.
 *
 * For an environment map and each family and level L: the map's texels at L are projected
 * per face (tw_dwt2_project, the bake's and the refinement's light basis), optionally
 * truncated to the K largest coefficients per face (the early stop of a refinement), read
 * back at L + 2 as the function the coefficients hold (tw_synth_light, phase-correct), and
 * compared with the map's own texels at L + 2.  The error is split into the band of texels
 * within two level-L texels of a face edge and the interior, each as RMS relative to the
 * map's RMS over the same texels; a smooth family whose supports wrap across the face
 * (periodization) shows it as a larger edge-band error than Haar's, whose supports never
 * wrap.  Also the overshoot near edges: the largest |error| in the band over the largest
 * map value (ringing).
 * Usage: bench_seams MAP.exr|smooth [L...]   (default L = 4 5; families haar db2 coif2 db4
 *   sym4; "smooth": an analytic sky gradient with a soft lobe, texel-averaged)
 * Without arguments (make bench) it says what it needs and exits 0. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "solver/render/light_internal.h"
#include "solver/render/light_synth_internal.h"
#include "triwave/dwt.h"
#include "triwave/family.h"
#include "triwave/sphere.h"

/* The smooth test light: a sky gradient, a soft lobe and a tilt (no edge inside any face:
 * what a smooth family should represent well). */
static double smooth_light(const double d[3])
{
    double s[3] = {0.48, 0.64, 0.6}, c = d[0] * s[0] + d[1] * s[1] + d[2] * s[2];
    return 1.0 + 0.6 * d[1] + 0.4 * d[0] * d[2] + 2.0 * exp(-6.0 * (1.0 - c));
}

/* Texel averages (8 × 8 samples) of smooth_light at level L, 3 equal channels, malloc'd. */
static float *smooth_texels(unsigned L)
{
    tw_domain dom;
    tw_domain_init(&dom, TW_DOMAIN_CUBE, L);
    size_t N = (size_t)1 << L;
    float *t = malloc(3 * 6 * N * N * sizeof *t);
    for (unsigned f = 0; f < 6; f++)
        for (size_t r = 0; r < N; r++)
            for (size_t c = 0; c < N; c++) {
                double acc = 0, wsum = 0;
                for (int j = 0; j < 8; j++)
                    for (int i = 0; i < 8; i++) {
                        double u = (c + (i + 0.5) / 8) / N, v = (r + (j + 0.5) / 8) / N, dir[3];
                        tw_domain_to_dir(&dom, f, u, v, dir);
                        double w = tw_domain_jacobian(&dom, f, u, v);
                        acc += w * smooth_light(dir), wsum += w;
                    }
                for (int ch = 0; ch < 3; ch++) t[3 * ((f * N + r) * N + c) + ch] = (float)(acc / wsum);
            }
    return t;
}

/* Keeps the k largest |value| of a (n values; ties: lower index) and zeroes the rest. */
static void keep_largest(double *a, size_t n, size_t k)
{
    if (k >= n) return;
    double *m = malloc(n * sizeof *m);
    for (size_t i = 0; i < n; i++) m[i] = fabs(a[i]);
    /* threshold by selection: sort a copy */
    for (size_t i = 1; i < n; i++) /* insertion sort is fine for ≤ 1024 values */
        for (size_t j = i; j > 0 && m[j - 1] < m[j]; j--) {
            double t = m[j];
            m[j] = m[j - 1], m[j - 1] = t;
        }
    double thr = m[k - 1];
    size_t kept = 0;
    for (size_t i = 0; i < n; i++) {
        if (fabs(a[i]) >= thr && kept < k) kept++;
        else a[i] = 0.0;
    }
    free(m);
}

/* One (family, L, keep): prints the edge-band and interior errors. */
static void run(const char *map, const char *fname, unsigned L, size_t keep, const float *fine,
                const float *coarse)
{
    tw_family *fam = NULL;
    tw_error err;
    if (tw_family_create(fname, &fam, &err) != TW_OK) return;
    tw_domain dom;
    tw_domain_init(&dom, TW_DOMAIN_CUBE, L);
    unsigned Lf = L + 2;
    size_t N = (size_t)1 << L, n2 = N * N, Nf = (size_t)1 << Lf, nf2 = Nf * Nf;
    uint32_t *idx = malloc(6 * n2 * sizeof *idx);
    double *coef = malloc(3 * 6 * n2 * sizeof *coef), *face = malloc(n2 * sizeof *face);
    double *work = malloc(tw_dwt_work_size(L) * sizeof *work);
    float *out = malloc(3 * 6 * nf2 * sizeof *out);
    for (size_t f = 0; f < 6; f++)
        for (int c = 0; c < 3; c++) {
            for (size_t t = 0; t < n2; t++) face[t] = coarse[3 * (f * n2 + t) + c];
            tw_dwt2_project(fam, face, L, work);
            if (keep) keep_largest(face, n2, keep);
            for (size_t t = 0; t < n2; t++) coef[3 * (f * n2 + t) + c] = face[t];
        }
    for (size_t k = 0; k < 6 * n2; k++) idx[k] = (uint32_t)k;
    if (tw_synth_light(fam, L, 6, idx, coef, 6 * n2, Lf, out, &err) != TW_OK) {
        fprintf(stderr, "bench_seams: %s\n", err.message);
        return;
    }
    double e[2] = {0, 0}, m[2] = {0, 0}, peak = 0, big = 0;
    size_t band = 2 * (Nf / N);
    for (size_t f = 0; f < 6; f++)
        for (size_t y = 0; y < Nf; y++)
            for (size_t x = 0; x < Nf; x++) {
                size_t d = x < y ? x : y;
                if (Nf - 1 - x < d) d = Nf - 1 - x;
                if (Nf - 1 - y < d) d = Nf - 1 - y;
                int edge = d < band;
                for (int c = 0; c < 3; c++) {
                    size_t i = 3 * (f * nf2 + y * Nf + x) + c;
                    double diff = (double)out[i] - (double)fine[i];
                    e[edge] += diff * diff;
                    m[edge] += (double)fine[i] * (double)fine[i];
                    if (edge) peak = fmax(peak, fabs(diff));
                    big = fmax(big, fabs((double)fine[i]));
                }
            }
    char kept[32];
    snprintf(kept, sizeof kept, keep ? "%zu of %zu" : "all %zu", keep ? keep : n2, n2);
    printf("| %s | %s | %u | %s | %.4f | %.4f | %.2f | %.3f |\n", map, fname, L, kept,
           sqrt(e[1] / m[1]), sqrt(e[0] / m[0]), sqrt(e[1] / m[1]) / sqrt(e[0] / m[0]),
           peak / big);
    free(idx), free(coef), free(face), free(work), free(out);
    tw_family_destroy(fam);
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        printf("bench_seams: skipped (needs an environment map: bench_seams MAP.exr [L...])\n");
        return 0;
    }
    unsigned levels[8] = {4, 5}, nl = 2;
    if (argc > 2) {
        nl = 0;
        for (int a = 2; a < argc && nl < 8; a++) levels[nl++] = (unsigned)atoi(argv[a]);
    }
    const char *fams[] = {"haar", "db2", "coif2", "db4", "sym4"};
    const char *base = strrchr(argv[1], '/') ? strrchr(argv[1], '/') + 1 : argv[1];
    printf("| map | family | L | kept per face | edge-band error | interior error | ratio | "
           "edge overshoot / max |\n|---|---|---|---|---|---|---|---|\n");
    for (unsigned li = 0; li < nl; li++) {
        unsigned L = levels[li];
        tw_domain dc, df;
        tw_domain_init(&dc, TW_DOMAIN_CUBE, L);
        tw_domain_init(&df, TW_DOMAIN_CUBE, L + 2);
        float *coarse = NULL, *fine = NULL;
        tw_error err;
        if (!strcmp(argv[1], "smooth")) {
            coarse = smooth_texels(L), fine = smooth_texels(L + 2);
        } else if (tw_light_load_texels(argv[1], &dc, 1, &coarse, &err) != TW_OK ||
                   tw_light_load_texels(argv[1], &df, 1, &fine, &err) != TW_OK) {
            fprintf(stderr, "bench_seams: %s\n", err.message);
            return 1;
        }
        size_t n2 = (size_t)1 << (2 * L);
        for (size_t f = 0; f < sizeof fams / sizeof fams[0]; f++) {
            run(base, fams[f], L, 0, fine, coarse);
            run(base, fams[f], L, n2 / 16, fine, coarse);
        }
        free(coarse), free(fine);
    }
    return 0;
}
