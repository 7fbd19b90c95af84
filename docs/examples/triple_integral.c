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
 * by iterating over every stored entry (tw_tensor_foreach: symmetric storage and separable
 * factors expanded by the library).  It compares the result with the pixel-quadrature value
 * of the same projected functions; for Haar tensors the two agree exactly (the projections
 * are piecewise constant).
 *
 * It also looks single entries up (tw_tensor_get).  φ_0, the coarsest scaling function, is the
 * constant 1 on the unit square for every family, so C_0jk = ∫∫ Ψ_j Ψ_k = δ_jk whenever slots
 * 2 and 3 share a family (the basis is orthonormal); the program checks that for the first
 * face indices, and on small tensors (L <= 3) it recomputes the whole sum by lookups.
 *
 * --check makes it exit 1 when any of these disagree by more than 1e-12 relative (1e-6 for a
 * float32 tensor, whose values are rounded to float).  It also prints how many bytes the
 * library had to decompress.  Every error path frees what it holds. */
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

/* Adds one tensor entry's contribution; returns 0 (go on). */
static int add_entry(void *user, uint32_t i, uint32_t j, uint32_t k, double c)
{
    sums *s = user;
    s->total += c * s->f[i] * s->g[j] * s->h[k];
    s->n++;
    return 0;
}

/* Samples function `which` at the pixel centres of a 2^L × 2^L face (row = v, column = u). */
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

/* Sets *worst to max |C_0jk − δ_jk| over j, k < m by point lookups; returns the first
 * lookup error (err filled). */
static tw_result orthonormality(tw_tensor *t, uint32_t m, double *worst, tw_error *err)
{
    *worst = 0;
    for (uint32_t j = 0; j < m; j++)
        for (uint32_t k = 0; k < m; k++) {
            double c;
            tw_result rc = tw_tensor_get(t, 0, j, k, &c, err);
            if (rc != TW_OK) return rc;
            *worst = fmax(*worst, fabs(c - (j == k)));
        }
    return TW_OK;
}

/* Sets *total to Σ_ijk C_ijk f_i g_j h_k over all n³ triples by point lookups (n = 4^L face
 * indices; meant for small L); returns the first lookup error (err filled). */
static tw_result lookup_sum(tw_tensor *t, const sums *s, uint32_t n, double *total,
                            tw_error *err)
{
    *total = 0;
    for (uint32_t i = 0; i < n; i++)
        for (uint32_t j = 0; j < n; j++)
            for (uint32_t k = 0; k < n; k++) {
                double c;
                tw_result rc = tw_tensor_get(t, i, j, k, &c, err);
                if (rc != TW_OK) return rc;
                *total += c * s->f[i] * s->g[j] * s->h[k];
            }
    return TW_OK;
}

int main(int argc, char **argv)
{
    if (argc < 2 || argc > 3 || (argc == 3 && strcmp(argv[2], "--check"))) {
        fprintf(stderr, "usage: %s TENSOR.tw [--check]\n", argv[0]);
        return 2;
    }
    int status = 1, bad = 0;
    tw_tensor *t = NULL;
    double *px[3] = {NULL, NULL, NULL}, *co[3] = {NULL, NULL, NULL}, *work = NULL;
    tw_error err;
    if (tw_tensor_open(argv[1], NULL, &t, &err) != TW_OK) {
        fprintf(stderr, "%s\n", err.message);
        goto done;
    }
    unsigned L = tw_tensor_levels(t), N = 1u << L;
    size_t n = (size_t)N * N;
    double tol = tw_tensor_get_precision(t) == TW_PRECISION_F32 ? 1e-6 : 1e-12;
    work = malloc(tw_dwt_work_size(L) * sizeof *work);
    for (int q = 0; q < 3; q++) {
        px[q] = malloc(n * sizeof(double));
        co[q] = malloc(n * sizeof(double));
    }
    if (!work || !px[0] || !px[1] || !px[2] || !co[0] || !co[1] || !co[2]) {
        fprintf(stderr, "out of memory for L = %u\n", L);
        goto done;
    }
    int haar = 1;
    for (int q = 0; q < 3; q++) {
        sample(px[q], L, q);
        memcpy(co[q], px[q], n * sizeof(double));
        const tw_family *fam = tw_tensor_family(t, (unsigned)q);
        haar &= tw_family_length(fam) == 2;
        /* pixel values → coefficients in the orthonormal basis of this slot's family */
        tw_dwt2_project(fam, co[q], L, work);
    }

    /* the triple integral by iteration over the stored entries */
    sums s = {co[0], co[1], co[2], 0.0, 0};
    if (tw_tensor_foreach(t, NULL, TW_FOREACH_ALL, add_entry, &s, &err) != TW_OK) {
        fprintf(stderr, "%s\n", err.message);
        goto done;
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
    bad |= haar && !(rel <= tol);

    /* point lookups: C_0jk = δ_jk when slots 2 and 3 share a family */
    if (tw_family_equal(tw_tensor_family(t, 1), tw_tensor_family(t, 2))) {
        uint32_t m = n < 64 ? (uint32_t)n : 64;
        double worst;
        if (orthonormality(t, m, &worst, &err) != TW_OK) {
            fprintf(stderr, "%s\n", err.message);
            goto done;
        }
        printf("  tw_tensor_get: C_0jk = delta_jk to %.2e over j, k < %u\n", worst, m);
        bad |= !(worst <= tol);
    }
    /* on small tensors, the same integral again by a lookup of every triple */
    if (L <= 3) {
        double by_get;
        if (lookup_sum(t, &s, (uint32_t)n, &by_get, &err) != TW_OK) {
            fprintf(stderr, "%s\n", err.message);
            goto done;
        }
        double d = fabs(by_get - s.total) / fmax(fabs(s.total), 1e-300);
        printf("  sum by %zu^3 lookups   = %.15g  (relative difference %.2e)\n", n, by_get, d);
        bad |= !(d <= tol);
    }
    printf("  bytes decompressed: %llu of a %llu-byte file\n",
           (unsigned long long)tw_tensor_bytes_decompressed(t),
           (unsigned long long)tw_container_file_size(tw_tensor_container(t)));
    status = argc == 3 && bad ? 1 : 0;
done:
    for (int q = 0; q < 3; q++) free(px[q]), free(co[q]);
    free(work);
    tw_tensor_release(t);
    return status;
}
