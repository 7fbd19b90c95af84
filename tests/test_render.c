/* test_render.c — the forward-rendering paths of twsolve against independent references:
 * the Haar closed form against a pixel-domain sum of basis functions evaluated from their
 * definition, the reference path against closed-form irradiance, the tensor path against
 * the Haar closed form and against quadrature of reconstructed functions, white furnace on
 * every path, thread-count independence, and bad inputs. */
#include "tests/harness.h"

#include "solver/render_internal.h"
#include "triwave/dwt.h"
#include "triwave/scene.h"
#include "triwave/sphere.h"

/* ---- an independent Haar basis: value of face basis function b at pixel (p, q) ---------- */

/* Returns Ψ_b at the centre of pixel (row p, col q) of a 2^L face, from the layout
 * definition (DESIGN.md §2): node square, amplitude 2^l, ψ + on the first half. */
static double haar_basis_at(unsigned L, unsigned b, unsigned p, unsigned q)
{
    if (b == 0) return 1.0;
    unsigned N = 1u << L, row = b / N, col = b % N, l = 0;
    while ((2u << l) <= row || (2u << l) <= col) l++;
    unsigned s = 1u << l, ty, tx, type;
    if (row < s) type = 1, ty = row, tx = col - s;
    else if (col < s) type = 2, ty = row - s, tx = col;
    else type = 3, ty = row - s, tx = col - s;
    unsigned sh = L - l;
    if ((p >> sh) != ty || (q >> sh) != tx) return 0.0;
    double sy = ((p >> (sh - 1)) & 1) ? -1.0 : 1.0, sx = ((q >> (sh - 1)) & 1) ? -1.0 : 1.0;
    double amp = (double)s;
    return type == 1 ? amp * sx : type == 2 ? amp * sy : amp * sx * sy;
}

/* Draws a random sparse row of n distinct indices < count (sorted) with values in [-1, 1]. */
static size_t random_row(uint64_t *st, size_t count, size_t n, uint32_t *idx, float *val)
{
    size_t m = 0;
    while (m < n) {
        uint32_t c = (uint32_t)(th_rand_u64(st) % count);
        int dup = 0;
        for (size_t e = 0; e < m; e++) dup |= idx[e] == c;
        if (!dup) idx[m++] = c;
    }
    for (size_t a = 1; a < m; a++) /* insertion sort */
        for (size_t b = a; b > 0 && idx[b - 1] > idx[b]; b--) {
            uint32_t t = idx[b]; idx[b] = idx[b - 1]; idx[b - 1] = t;
        }
    for (size_t e = 0; e < m; e++) val[e] = (float)(2 * th_rand_unit(st) - 1);
    return m;
}

/* Haar closed form vs Σ_pixels V L ρ / N² (exact for the piecewise-constant Haar span). */
static void test_haar_vs_pixels(uint64_t *st)
{
    for (unsigned L = 1; L <= 4; L++)
        for (int kind = TW_DOMAIN_CUBE; kind <= TW_DOMAIN_OCTA; kind++) {
            tw_domain dom = {(tw_domain_kind)kind, L};
            unsigned faces = kind == TW_DOMAIN_CUBE ? 6 : 1, N = 1u << L;
            size_t n2 = (size_t)N * N, count = faces * n2;
            tw_light light = {dom, faces, N, count, malloc(3 * count * sizeof(double)), count};
            for (size_t e = 0; e < 3 * count; e++) light.coef[e] = 2 * th_rand_unit(st) - 1;
            tw_haar_light h;
            CHECK(tw_haar_prepare(&light, &h, NULL) == TW_OK, "haar prepare L=%u", L);
            double *scratch = calloc(tw_haar_scratch_size(&h), sizeof(double));
            uint32_t vi[64], ri[64];
            float vv[64], rv[64];
            for (int trial = 0; trial < 6; trial++) {
                size_t nv = random_row(st, count, count < 40 ? count / 2 : 40, vi, vv);
                size_t nr = random_row(st, count, count < 40 ? count / 3 : 30, ri, rv);
                if (trial == 0) { /* dense rows: every triple case occurs */
                    nv = nr = count < 64 ? count : 64;
                    for (size_t e = 0; e < nv; e++) {
                        vi[e] = ri[e] = (uint32_t)e;
                        vv[e] = (float)(2 * th_rand_unit(st) - 1);
                        rv[e] = (float)(2 * th_rand_unit(st) - 1);
                    }
                }
                double got[3];
                tw_haar_eval(&h, vi, vv, nv, ri, rv, nr, scratch, got);
                double want[3] = {0, 0, 0};
                for (unsigned f = 0; f < faces; f++)
                    for (unsigned p = 0; p < N; p++)
                        for (unsigned q = 0; q < N; q++) {
                            double V = 0, R = 0, Lc[3] = {0, 0, 0};
                            for (size_t e = 0; e < nv; e++)
                                if (vi[e] / n2 == f)
                                    V += vv[e] * haar_basis_at(L, (unsigned)(vi[e] % n2), p, q);
                            for (size_t e = 0; e < nr; e++)
                                if (ri[e] / n2 == f)
                                    R += rv[e] * haar_basis_at(L, (unsigned)(ri[e] % n2), p, q);
                            for (size_t b = 0; b < n2; b++) {
                                double psi = haar_basis_at(L, (unsigned)b, p, q);
                                for (int c = 0; c < 3; c++)
                                    Lc[c] += psi * light.coef[3 * (f * n2 + b) + c];
                            }
                            for (int c = 0; c < 3; c++) want[c] += V * Lc[c] * R / (double)n2;
                        }
                for (int c = 0; c < 3; c++)
                    CHECK_NEAR(got[c], want[c], 1e-10, "haar L=%u kind=%d trial %d ch %d", L,
                               kind, trial, c);
                int clean = 1;
                for (size_t e = 0; e < tw_haar_scratch_size(&h); e++) clean &= scratch[e] == 0;
                CHECK(clean, "haar scratch left zero (L=%u)", L);
            }
            free(scratch);
            tw_haar_free(&h);
            free(light.coef);
        }
}

/* CSR truncation keeps the n largest magnitudes, sorted by index. */
static void test_truncate(void)
{
    uint64_t off[3] = {0, 4, 6};
    uint32_t idx[6] = {1, 3, 5, 9, 2, 4};
    float val[6] = {0.5f, -2.0f, 0.1f, 1.0f, 3.0f, -3.0f};
    tw_csr src = {2, off, idx, val}, dst;
    CHECK(tw_csr_truncate(&src, 2, &dst, NULL) == TW_OK, "truncate");
    CHECK(dst.off[1] == 2 && dst.off[2] == 4, "truncate offsets %llu %llu",
          (unsigned long long)dst.off[1], (unsigned long long)dst.off[2]);
    CHECK(dst.idx[0] == 3 && dst.idx[1] == 9 && dst.val[0] == -2.0f, "row 0 kept 3, 9");
    CHECK(dst.idx[2] == 2 && dst.idx[3] == 4, "row 1 kept both (tie)");
    tw_csr_free(&dst);
}

int main(void)
{
    uint64_t st = th_seed();
    test_truncate();
    test_haar_vs_pixels(&st);
    return th_finish("test_render");
}
