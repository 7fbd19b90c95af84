/* triple_integral.c — an example of using a triwave tensor from another program.
 *
 * Build against an installed triwave:
 *     cc -std=c11 triple_integral.c $(pkg-config --cflags --libs triwave) -o triple_integral
 * Run:
 *     ./triple_integral TENSOR.tw [--check]
 *
 * It memory-maps the tensor, projects three functions on the unit square into the tensor's
 * wavelet bases (f with family 1, g with family 2, h with family 3), and computes
 *     ∫∫ f g h du dv = Σ_ijk C_ijk f_i g_j h_k
 * by iterating over every stored entry (symmetric storage and separable factors expanded by
 * the library).  It compares the result with the pixel-quadrature value of the same projected
 * functions; for Haar tensors the two agree exactly (the projections are piecewise constant),
 * and --check makes the program exit 1 when they differ by more than 1e-12 relative.  It also
 * prints how many bytes the library had to decompress. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <triwave/dwt.h>
#include <triwave/tensor.h>

/* The three coefficient vectors the iteration multiplies. */
typedef struct sums {
    const double *f, *g, *h; /* coefficients of f, g, h (face index order) */
    double total;            /* Σ C f g h so far */
    unsigned long long n;    /* entries visited */
} sums;

/* Adds one tensor entry's contribution. */
static int add_entry(void *user, uint32_t i, uint32_t j, uint32_t k, double c)
{
    sums *s = user;
    s->total += c * s->f[i] * s->g[j] * s->h[k];
    s->n++;
    return 0;
}

/* Samples fn at the pixel centres of a 2^L × 2^L face (row = v, column = u). */
static void sample(double *a, unsigned L, int which)
{
    unsigned N = 1u << L;
    for (unsigned r = 0; r < N; r++)
        for (unsigned c = 0; c < N; c++) {
            double u = (c + 0.5) / N, v = (r + 0.5) / N;
            double x = which == 0 ? 1.0 + u : which == 1 ? 2.0 + cos(6.283185307179586 * v) : 0.5 + u * v;
            a[r * N + c] = x;
        }
}

int main(int argc, char **argv)
{
    if (argc < 2 || argc > 3 || (argc == 3 && strcmp(argv[2], "--check"))) {
        fprintf(stderr, "usage: %s TENSOR.tw [--check]\n", argv[0]);
        return 2;
    }
    tw_tensor *t;
    tw_error err;
    if (tw_tensor_open(argv[1], NULL, &t, &err) != TW_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    unsigned L = tw_tensor_levels(t), N = 1u << L;
    size_t n = (size_t)N * N;
    double *px[3], *co[3], *work = malloc(tw_dwt_work_size(L) * sizeof *work);
    int haar = 1;
    for (int s = 0; s < 3; s++) {
        px[s] = malloc(n * sizeof(double));
        co[s] = malloc(n * sizeof(double));
        sample(px[s], L, s);
        memcpy(co[s], px[s], n * sizeof(double));
        const tw_family *fam = tw_tensor_family(t, (unsigned)s);
        haar &= tw_family_length(fam) == 2;
        /* pixel values → coefficients in the orthonormal basis of this slot's family */
        tw_dwt2_project(fam, co[s], L, work);
    }
    sums s = {co[0], co[1], co[2], 0.0, 0};
    if (tw_tensor_foreach(t, NULL, TW_FOREACH_ALL, add_entry, &s, &err) != TW_OK) {
        fprintf(stderr, "%s\n", err.message);
        return 1;
    }
    /* quadrature of the projected functions on the pixel grid (exact for Haar) */
    double quad = 0;
    for (int q = 0; q < 3; q++) {
        memcpy(px[q], co[q], n * sizeof(double));
        tw_dwt2_reconstruct(tw_tensor_family(t, (unsigned)q), px[q], L, work);
    }
    for (size_t p = 0; p < n; p++) quad += px[0][p] * px[1][p] * px[2][p];
    quad /= (double)n;
    double rel = fabs(s.total - quad) / fmax(fabs(quad), 1e-300);
    printf("tensor %s: %s %s %s, L = %u, %llu entries visited\n", argv[1],
           tw_family_name(tw_tensor_family(t, 0)), tw_family_name(tw_tensor_family(t, 1)),
           tw_family_name(tw_tensor_family(t, 2)), L, s.n);
    printf("  sum C_ijk f_i g_j h_k = %.15g\n  pixel quadrature      = %.15g  (relative difference %.2e%s)\n",
           s.total, quad, rel, haar ? ", exact for Haar" : ", quadrature is approximate");
    printf("  bytes decompressed: %llu of a %llu-byte file\n",
           (unsigned long long)tw_tensor_bytes_decompressed(t),
           (unsigned long long)tw_container_file_size(tw_tensor_container(t)));
    int bad = argc == 3 && haar && !(rel <= 1e-12);
    for (int q = 0; q < 3; q++) free(px[q]), free(co[q]);
    free(work);
    tw_tensor_release(t);
    return bad ? 1 : 0;
}
