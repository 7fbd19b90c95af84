/* test_render.c — the forward-rendering paths of twsolve against independent references:
 * the Haar closed form against a pixel-domain sum of basis functions evaluated from their
 * definition, the reference path against closed-form irradiance, the tensor path against
 * the Haar closed form and against quadrature of reconstructed functions, white furnace on
 * every path, thread-count independence, and bad inputs. */
#include "tests/harness.h"

#include "solver/render/bilinear_internal.h"
#include "solver/render/eval_internal.h"
#include "solver/render/haar_internal.h"
#include "solver/render/job_internal.h"
#include "solver/render/light_internal.h"
#include "solver/render/raster_internal.h"
#include "solver/render/reference_internal.h"
#include "triwave/dwt.h"
#include "triwave/scene.h"
#include "triwave/sphere.h"

/* ---- an independent Haar basis: value of face basis function b at pixel (p, q) ---------- */

/* Returns Ψ_b at the centre of pixel (row p, col q) of a 2^L face, from the layout
 * definition (docs/CONVENTIONS.md, *Basis index layout*): node square, amplitude 2^l, ψ + on the first half. */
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

/* Evaluates one vertex on the Haar path the way a render does: packs the two rows into
 * depth-first node order (tw_haar_pack) and merges them with `kernel` (tw_haar_eval_with). */
static void haar_eval_kernel(int kernel, const tw_haar_light *h, const uint32_t *vi,
                             const float *vv, size_t nv, const uint32_t *ri, const float *rv,
                             size_t nr, double out[3])
{
    uint64_t voff[2] = {0, nv}, roff[2] = {0, nr};
    tw_csr v = {1, voff, (uint32_t *)vi, (float *)vv}, r = {1, roff, (uint32_t *)ri, (float *)rv};
    tw_haar_rows pv, pr;
    tw_error err;
    int ok = tw_haar_pack(h, &v, 1, &pv, &err) == TW_OK;
    ok = ok && tw_haar_pack(h, &r, 1, &pr, &err) == TW_OK;
    CHECK(ok, "haar pack: %s", ok ? "" : err.message);
    out[0] = out[1] = out[2] = NAN;
    if (ok) tw_haar_eval_with(kernel, h, &pv, &pr, 0, out);
    tw_haar_rows_free(&pv);
    tw_haar_rows_free(&pr);
}

/* haar_eval_kernel with the kernel a render uses on this CPU. */
static void haar_eval_row(const tw_haar_light *h, const uint32_t *vi, const float *vv,
                          size_t nv, const uint32_t *ri, const float *rv, size_t nr,
                          double out[3])
{
    haar_eval_kernel(TW_HAAR_AUTO, h, vi, vv, nv, ri, rv, nr, out);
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
            if (kind == TW_DOMAIN_OCTA) /* a sparse (budgeted) light: the walks get skipped */
                for (size_t e = 0; e < count; e++)
                    if (th_rand_unit(st) < 0.6)
                        light.coef[3 * e] = light.coef[3 * e + 1] = light.coef[3 * e + 2] = 0;
            tw_haar_light h;
            CHECK(tw_haar_prepare(&light, &h, NULL) == TW_OK, "haar prepare L=%u", L);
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
                haar_eval_row(&h, vi, vv, nv, ri, rv, nr, got);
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
            }
            tw_haar_free(&h);
            free(light.coef);
        }
}

/* ---- the depth-first merge at L = 6..8 against pixel sums ----------------------------------- */

/* Adds c·Ψ_b (haar_basis_at) to the N×N pixel image img of one face, over Ψ_b's square. */
static void haar_splat(unsigned L, unsigned b, double c, double *img)
{
    unsigned N = 1u << L, p0 = 0, q0 = 0, side = N;
    if (b != 0) {
        unsigned row = b / N, col = b % N, l = 0;
        while ((2u << l) <= row || (2u << l) <= col) l++;
        unsigned s = 1u << l;
        p0 = (row >= s ? row - s : row) << (L - l);
        q0 = (col >= s ? col - s : col) << (L - l);
        side = N >> l;
    }
    for (unsigned p = p0; p < p0 + side; p++)
        for (unsigned q = q0; q < q0 + side; q++) img[p * N + q] += c * haar_basis_at(L, b, p, q);
}

/* Returns the face index of a random wavelet at level l (type 1..3) or φ0 (l = −1). */
static unsigned haar_pick(uint64_t *st, unsigned L, int l)
{
    if (l < 0) return 0;
    unsigned N = 1u << L, s = 1u << l, ty = (unsigned)(th_rand_u64(st) % s),
             tx = (unsigned)(th_rand_u64(st) % s), type = 1 + (unsigned)(th_rand_u64(st) % 3);
    return type == 1 ? ty * N + s + tx : type == 2 ? (s + ty) * N + tx : (s + ty) * N + s + tx;
}

/* Appends index face·N² + b with value x to a row unless it is there already. */
static void haar_add(uint32_t *idx, float *val, size_t *n, uint32_t i, float x)
{
    for (size_t e = 0; e < *n; e++)
        if (idx[e] == i) return;
    idx[*n] = i, val[*n] = x, (*n)++;
}

/* The merge path (tw_haar_pack + tw_haar_eval, each kernel) equals Σ_faces Σ_pixels V·L·ρ̃ / N²
 * of the pixel images built from the basis definition, at level L on the cube, for the
 * first `kinds` of these sets: random sparse
 * sets biased to coarse levels, sets where V and ρ̃ share nodes (same and other wavelets),
 * a full ancestor chain against the deepest level, φ0 only, one side empty, faces only one
 * side touches, and rows in shuffled order; with a dense light and a budgeted one. */
static void test_haar_merge(uint64_t *st, unsigned L, int kinds)
{
    const unsigned N = 1u << L, F = 6;
    const size_t n2 = (size_t)N * N, count = F * n2, cap = 1200;
    tw_domain dom = {TW_DOMAIN_CUBE, L};
    tw_light light = {dom, F, N, count, malloc(3 * count * sizeof(double)), count};
    double *limg = malloc(3 * count * sizeof *limg), *vimg = malloc(n2 * sizeof *vimg),
           *rimg = malloc(n2 * sizeof *rimg);
    uint32_t *vi = malloc(cap * sizeof *vi), *ri = malloc(cap * sizeof *ri);
    float *vv = malloc(cap * sizeof *vv), *rv = malloc(cap * sizeof *rv);
    for (int sparse = 0; sparse < 2; sparse++) {
        for (size_t e = 0; e < 3 * count; e++) light.coef[e] = 2 * th_rand_unit(st) - 1;
        if (sparse) /* a budgeted light: most coefficients zero, φ0 kept on some faces */
            for (size_t e = 0; e < count; e++)
                if (th_rand_unit(st) < 0.9)
                    light.coef[3 * e] = light.coef[3 * e + 1] = light.coef[3 * e + 2] = 0;
        memset(limg, 0, 3 * count * sizeof *limg);
        for (unsigned f = 0; f < F; f++)
            for (int c = 0; c < 3; c++) {
                double *img = vimg; /* per channel, then interleave */
                memset(img, 0, n2 * sizeof *img);
                for (size_t b = 0; b < n2; b++)
                    if (light.coef[3 * (f * n2 + b) + c] != 0)
                        haar_splat(L, (unsigned)b, light.coef[3 * (f * n2 + b) + c], img);
                for (size_t p = 0; p < n2; p++) limg[3 * (f * n2 + p) + c] = img[p];
            }
        tw_haar_light h;
        CHECK(tw_haar_prepare(&light, &h, NULL) == TW_OK, "haar prepare L=%u", L);
        for (int kind = 0; kind < kinds; kind++) {
            size_t nv = 0, nr = 0;
            unsigned fa = (unsigned)(th_rand_u64(st) % F), fb = (fa + 1) % F;
            if (kind == 0 || kind == 1) { /* random, coarse-biased, over all faces */
                size_t want = kind == 0 ? 300 : 40;
                while (nv < want || nr < want) {
                    int l = -1;
                    while (l + 1 < (int)L && (th_rand_u64(st) & 1)) l++;
                    uint32_t i = (uint32_t)((th_rand_u64(st) % F) * n2 + haar_pick(st, L, l));
                    if (nv < want) haar_add(vi, vv, &nv, i, (float)(2 * th_rand_unit(st) - 1));
                    l = -1;
                    while (l + 1 < (int)L && (th_rand_u64(st) & 1)) l++;
                    i = (uint32_t)((th_rand_u64(st) % F) * n2 + haar_pick(st, L, l));
                    if (nr < want) haar_add(ri, rv, &nr, i, (float)(2 * th_rand_unit(st) - 1));
                }
            } else if (kind == 2) { /* shared nodes: all 3×3 type pairs on the same nodes */
                for (int k = 0; k < 60; k++) {
                    unsigned l = (unsigned)(th_rand_u64(st) % L), s = 1u << l;
                    unsigned ty = (unsigned)(th_rand_u64(st) % s), tx = (unsigned)(th_rand_u64(st) % s);
                    uint32_t base = (uint32_t)(fa * n2);
                    uint32_t b[3] = {ty * N + s + tx, (s + ty) * N + tx, (s + ty) * N + s + tx};
                    for (int t = 0; t < 3; t++) {
                        if (th_rand_u64(st) & 1) haar_add(vi, vv, &nv, base + b[t], (float)(2 * th_rand_unit(st) - 1));
                        if (th_rand_u64(st) & 1) haar_add(ri, rv, &nr, base + b[t], (float)(2 * th_rand_unit(st) - 1));
                    }
                }
                haar_add(vi, vv, &nv, (uint32_t)(fa * n2), 0.75f);
                haar_add(ri, rv, &nr, (uint32_t)(fa * n2), -0.5f);
            } else if (kind == 3 || kind == 4) { /* a full chain of ancestors vs the finest */
                unsigned py = (unsigned)(th_rand_u64(st) % N), px = (unsigned)(th_rand_u64(st) % N);
                uint32_t *ci = kind == 3 ? vi : ri, *di = kind == 3 ? ri : vi;
                float *cv = kind == 3 ? vv : rv, *dv = kind == 3 ? rv : vv;
                size_t *cn = kind == 3 ? &nv : &nr, *dn = kind == 3 ? &nr : &nv;
                haar_add(ci, cv, cn, (uint32_t)(fa * n2), 1.0f);
                for (unsigned l = 0; l < L; l++) {
                    unsigned s = 1u << l, ty = py >> (L - l), tx = px >> (L - l);
                    haar_add(ci, cv, cn, (uint32_t)(fa * n2 + ty * N + s + tx), 0.5f);
                    haar_add(ci, cv, cn, (uint32_t)(fa * n2 + (s + ty) * N + tx), -0.25f);
                    haar_add(ci, cv, cn, (uint32_t)(fa * n2 + (s + ty) * N + s + tx), 0.125f);
                }
                for (int k = 0; k < 12; k++) { /* finest wavelets near the pixel */
                    unsigned s = N / 2, ty = ((py >> 1) + (unsigned)(k % 3)) % s,
                             tx = ((px >> 1) + (unsigned)(k / 3)) % s;
                    haar_add(di, dv, dn, (uint32_t)(fa * n2 + (s + ty) * N + s + tx - (k & 1) * s), (float)(k - 5));
                }
            } else if (kind == 5) { /* φ0 only, on two faces, one of them shared */
                haar_add(vi, vv, &nv, (uint32_t)(fa * n2), 0.8f);
                haar_add(vi, vv, &nv, (uint32_t)(fb * n2), -0.3f);
                haar_add(ri, rv, &nr, (uint32_t)(fa * n2), 0.6f);
            } else if (kind == 6) { /* φ0 of V against wavelets of ρ̃ and vice versa */
                haar_add(vi, vv, &nv, (uint32_t)(fa * n2), 0.9f);
                haar_add(ri, rv, &nr, (uint32_t)(fb * n2), 0.4f);
                for (int k = 0; k < 40; k++) {
                    haar_add(ri, rv, &nr, (uint32_t)(fa * n2 + haar_pick(st, L, (int)(th_rand_u64(st) % L))), (float)(2 * th_rand_unit(st) - 1));
                    haar_add(vi, vv, &nv, (uint32_t)(fb * n2 + haar_pick(st, L, (int)(th_rand_u64(st) % L))), (float)(2 * th_rand_unit(st) - 1));
                }
            } else if (kind == 7) { /* V empty; then ρ̃ empty (both give 0) */
                for (int k = 0; k < 30; k++)
                    haar_add(ri, rv, &nr, (uint32_t)(fa * n2 + haar_pick(st, L, (int)(th_rand_u64(st) % L) - 1)), 1.0f);
            } else { /* disjoint faces: V on fa, ρ̃ on fb */
                for (int k = 0; k < 30; k++) {
                    haar_add(vi, vv, &nv, (uint32_t)(fa * n2 + haar_pick(st, L, (int)(th_rand_u64(st) % L) - 1)), 1.0f);
                    haar_add(ri, rv, &nr, (uint32_t)(fb * n2 + haar_pick(st, L, (int)(th_rand_u64(st) % L) - 1)), 1.0f);
                }
            }
            /* rows in any order: shuffle (the pack sorts) */
            for (size_t e = nv; e > 1; e--) {
                size_t o = th_rand_u64(st) % e;
                uint32_t ti = vi[e - 1]; vi[e - 1] = vi[o]; vi[o] = ti;
                float tv = vv[e - 1]; vv[e - 1] = vv[o]; vv[o] = tv;
            }
            double got[3], want[3] = {0, 0, 0};
            for (int swap = 0; swap < (kind == 7 ? 2 : 1); swap++) {
                const uint32_t *ai = swap ? ri : vi, *bi = swap ? vi : ri;
                const float *av = swap ? rv : vv, *bv = swap ? vv : rv;
                size_t na = swap ? nr : nv, nb = swap ? nv : nr;
                double gk[2][3];
                haar_eval_kernel(TW_HAAR_PORTABLE, &h, ai, av, na, bi, bv, nb, gk[0]);
                haar_eval_kernel(TW_HAAR_AVX2, &h, ai, av, na, bi, bv, nb, gk[1]);
                haar_eval_row(&h, ai, av, na, bi, bv, nb, got);
                want[0] = want[1] = want[2] = 0;
                double scale = 0;
                for (unsigned f = 0; f < F; f++) {
                    memset(vimg, 0, n2 * sizeof *vimg);
                    memset(rimg, 0, n2 * sizeof *rimg);
                    for (size_t e = 0; e < na; e++)
                        if (ai[e] / n2 == f) haar_splat(L, (unsigned)(ai[e] % n2), av[e], vimg);
                    for (size_t e = 0; e < nb; e++)
                        if (bi[e] / n2 == f) haar_splat(L, (unsigned)(bi[e] % n2), bv[e], rimg);
                    for (size_t p = 0; p < n2; p++)
                        for (int c = 0; c < 3; c++) {
                            double t = vimg[p] * limg[3 * (f * n2 + p) + c] * rimg[p] / (double)n2;
                            want[c] += t;
                            scale += fabs(t);
                        }
                }
                for (int c = 0; c < 3; c++) {
                    CHECK_NEAR(got[c], want[c], 1e-12 * (1 + scale),
                               "merge L=%u light %s kind %d swap %d ch %d (nV %zu nρ %zu)", L,
                               sparse ? "sparse" : "dense", kind, swap, c, na, nb);
                    for (int kn = 0; kn < 2; kn++)
                        CHECK_NEAR(gk[kn][c], want[c], 1e-12 * (1 + scale),
                                   "merge L=%u %s kernel, light %s kind %d swap %d ch %d", L,
                                   kn ? "avx2" : "portable", sparse ? "sparse" : "dense", kind,
                                   swap, c);
                }
                if (kind >= 7)
                    CHECK(got[0] == 0 && got[1] == 0 && got[2] == 0, "kind %d gives exactly 0", kind);
                /* φ0 only: V0 ρ0 L0 on the shared face, one product of three factors in every
                 * kernel (FMA or not: ≤ 2 roundings, 2.2e-16 relative), hence 1e-15 */
                if (kind == 5)
                    CHECK_NEAR(got[0], (double)0.8f * (double)0.6f * light.coef[3 * fa * n2], 1e-15, "φ0 only");
            }
        }
        tw_haar_free(&h);
    }
    free(light.coef), free(limg), free(vimg), free(rimg), free(vi), free(ri), free(vv), free(rv);
}

/* tw_haar_pack: keys follow haar_internal.h invariant 1 (checked against the formula for
 * a hand-picked row), rows are in ascending key order with faces delimited, rows off the
 * stride are empty (and evaluate to 0), and an index beyond the domain is an error naming
 * the row and the index. */
static void test_haar_pack(void)
{
    const unsigned L = 3, N = 8, F = 6;
    size_t n2 = (size_t)N * N, count = F * n2;
    tw_domain dom = {TW_DOMAIN_CUBE, L};
    tw_light light = {dom, F, N, count, calloc(3 * count, sizeof(double)), count};
    tw_haar_light h;
    CHECK(tw_haar_prepare(&light, &h, NULL) == TW_OK, "prepare L=3");
    /* row 0 (face 2): dd of node (2, 3, 1), φ0, da of node (1, 1, 0), ad of (1, 1, 0);
     * row 1 (off the stride 2): anything; row 2: φ0 of face 5 */
    uint32_t f2 = (uint32_t)(2 * n2), f5 = (uint32_t)(5 * n2);
    uint32_t idx[7] = {f2 + (4 + 3) * N + 4 + 1, f2, f2 + (2 + 1) * N + 0, f2 + 1 * N + 2 + 0,
                       7, 8, f5};
    float val[7] = {1, 2, 3, 4, 5, 6, 7};
    uint64_t off[4] = {0, 4, 6, 7};
    tw_csr c = {3, off, idx, val};
    tw_haar_rows r;
    CHECK(tw_haar_pack(&h, &c, 2, &r, NULL) == TW_OK, "pack");
    /* expected keys: ((f << 2L) | m << 2(L − l)) << 4 | (l + 1), m = Morton(ty, tx) */
    uint32_t k_phi0 = 2u << (2 * L + 4);
    uint32_t k_n1 = (2u << (2 * L) | (2u << 2 * (L - 1))) << 4 | 2;    /* (1, ty 1, tx 0) */
    uint32_t k_n2 = (2u << (2 * L) | (0xBu << 2 * (L - 2))) << 4 | 3;  /* (2, 3, 1): m = 1011 */
    const tw_haar_node *n = r.node + r.off[0];
    CHECK(r.off[1] - r.off[0] == 4, "row 0: 3 nodes + sentinel (got %llu)",
          (unsigned long long)(r.off[1] - r.off[0]));
    CHECK(n[0].key == k_phi0 && n[0].w[0] == 2, "row 0 node 0 = φ0 (key %#x)", n[0].key);
    CHECK(n[1].key == k_n1 && n[1].w[0] == 4 && n[1].w[1] == 3 && n[1].w[2] == 0,
          "row 0 node 1 = (1,1,0) with ad 4, da 3 (key %#x want %#x)", n[1].key, k_n1);
    CHECK(n[2].key == k_n2 && n[2].w[2] == 1 && n[2].w[0] == 0, "row 0 node 2 = (2,3,1) dd 1");
    CHECK(n[3].key == TW_HAAR_KEY_END, "row 0 sentinel");
    const uint32_t *fo = r.face;
    CHECK(fo[0] == 0 && fo[2] == 0 && fo[3] == 3 && fo[6] == 3, "row 0 face offsets");
    CHECK(r.off[2] - r.off[1] == 1 && r.face[7 + 6] == 0, "row 1 (off the stride) empty");
    CHECK(r.off[3] - r.off[2] == 2 && r.node[r.off[2]].key == 5u << (2 * L + 4) &&
              r.face[14 + 5] == 0 && r.face[14 + 6] == 1,
          "row 2: φ0 of face 5");
    double out[3] = {1, 1, 1};
    tw_haar_eval(&h, &r, &r, 1, out);
    CHECK(out[0] == 0 && out[1] == 0 && out[2] == 0, "empty row evaluates to 0");
    tw_haar_rows_free(&r);
    idx[6] = (uint32_t)count; /* beyond the domain */
    tw_error err;
    CHECK(tw_haar_pack(&h, &c, 1, &r, &err) == TW_ERR_INVALID_ARGUMENT &&
              strstr(err.message, "row 2") && strstr(err.message, "index 384"),
          "bad index named: %s", err.message);
    CHECK(r.off == NULL && r.node == NULL, "nothing left allocated after the error");
    tw_haar_free(&h);
    free(light.coef);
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


/* Projects a scalar per-texel array (count texels) into family fam and returns the nonzero
 * coefficients as a sorted sparse row (malloc'd arrays; *n entries). */
static void project_row(const tw_domain *dom, const tw_family *fam, const double *tex,
                        uint32_t **idx, float **val, size_t *n)
{
    unsigned faces = tw_domain_faces(dom), N = tw_domain_side(dom);
    size_t n2 = (size_t)N * N, count = faces * n2;
    double *a = malloc(count * sizeof *a), *work = malloc(tw_dwt_work_size(dom->level) * 8);
    memcpy(a, tex, count * sizeof *a);
    for (unsigned f = 0; f < faces; f++) tw_dwt2_project(fam, a + f * n2, dom->level, work);
    *idx = malloc(count * sizeof **idx);
    *val = malloc(count * sizeof **val);
    *n = 0;
    for (size_t i = 0; i < count; i++)
        if (a[i] != 0) (*idx)[*n] = (uint32_t)i, (*val)[*n] = (float)a[i], (*n)++;
    free(a);
    free(work);
}

/* Light projection (haar) + Haar closed form equal the texel sum Σ V L ρ / N² of texel
 * arrays given directly; the budget keeps the largest coefficients. */
static void test_haar_projected(uint64_t *st)
{
    tw_family *haar = NULL;
    CHECK(tw_family_create("haar", &haar, NULL) == TW_OK, "haar family");
    tw_domain dom = {TW_DOMAIN_CUBE, 4};
    size_t n2 = 256, count = 6 * n2;
    float *lt = malloc(3 * count * sizeof *lt);
    double *vt = malloc(count * sizeof *vt), *rt = malloc(count * sizeof *rt);
    for (size_t t = 0; t < count; t++) {
        for (int c = 0; c < 3; c++) lt[3 * t + c] = (float)(th_rand_unit(st) * (1 + c));
        vt[t] = th_rand_unit(st) < 0.6 ? 1.0 : 0.0;
        rt[t] = th_rand_unit(st);
    }
    /* values as float (the scene stores f32): use the float-rounded texels in the reference */
    uint32_t *vi, *ri;
    float *vv, *rv;
    size_t nv, nr;
    project_row(&dom, haar, vt, &vi, &vv, &nv);
    project_row(&dom, haar, rt, &ri, &rv, &nr);
    tw_light light;
    CHECK(tw_light_project(&light, &dom, haar, lt, NULL) == TW_OK, "project light");
    tw_haar_light h;
    tw_haar_prepare(&light, &h, NULL);
    double got[3], want[3] = {0, 0, 0};
    haar_eval_row(&h, vi, vv, nv, ri, rv, nr, got);
    for (size_t t = 0; t < count; t++)
        for (int c = 0; c < 3; c++) want[c] += vt[t] * lt[3 * t + c] * rt[t] / (double)n2;
    for (int c = 0; c < 3; c++)
        CHECK_NEAR(got[c], want[c], 2e-6, "projected haar vs texel sum ch %d", c);
    /* budget: top 40 overall keeps 40, all others zero, and kept ones are the largest */
    double smallest_kept = INFINITY, largest_dropped = 0;
    tw_light cut;
    tw_light_project(&cut, &dom, haar, lt, NULL);
    tw_light_budget(&cut, 40, 0, NULL);
    CHECK(cut.kept == 40, "budget keeps 40 (got %zu)", cut.kept);
    for (size_t i = 0; i < count; i++) {
        const double *a = light.coef + 3 * i, *b = cut.coef + 3 * i;
        double m = a[0] * a[0] + a[1] * a[1] + a[2] * a[2];
        if (b[0] != 0 || b[1] != 0 || b[2] != 0) {
            if (m < smallest_kept) smallest_kept = m;
            CHECK(b[0] == a[0] && b[1] == a[1] && b[2] == a[2], "kept unchanged");
        } else if (m > largest_dropped) largest_dropped = m;
    }
    CHECK(smallest_kept >= largest_dropped, "budget kept the largest (%g < %g)", smallest_kept,
          largest_dropped);
    tw_light_budget(&cut, 10, 1, NULL);
    CHECK(cut.kept <= 60, "per-face budget 10 keeps <= 60 (got %zu)", cut.kept);
    /* NaN texel: clear message */
    lt[3 * 300 + 1] = NAN;
    tw_error err;
    tw_light bad;
    CHECK(tw_light_project(&bad, &dom, haar, lt, &err) == TW_ERR_INVALID_ARGUMENT &&
              strstr(err.message, "texel 300") != NULL,
          "NaN texel named: %s", err.message);
    tw_light_free(&cut);
    tw_haar_free(&h);
    tw_light_free(&light);
    free(vi), free(vv), free(ri), free(rv), free(lt), free(vt), free(rt);
    tw_family_destroy(haar);
}

/* Fills rt[t] with the Lambertian ρ̃ = (albedo/π) cos⁺ Ω N² of normal n, supersampled s × s
 * per texel with exact sub-texel solid angles (the bake's definition, scene.h §2). */
static void lambert_rho(const tw_domain *dom, const double n[3], double albedo, unsigned s,
                        double *rt)
{
    unsigned faces = tw_domain_faces(dom), N = tw_domain_side(dom);
    double h = 1.0 / ((double)N * s);
    for (unsigned f = 0; f < faces; f++)
        for (unsigned row = 0; row < N; row++)
            for (unsigned col = 0; col < N; col++) {
                double acc = 0;
                for (unsigned a = 0; a < s; a++)
                    for (unsigned b = 0; b < s; b++) {
                        double v0 = (row * (double)s + a) * h, u0 = (col * (double)s + b) * h, d[3];
                        tw_domain_to_dir(dom, f, u0 + h / 2, v0 + h / 2, d);
                        double c = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
                        if (c > 0)
                            acc += albedo / M_PI * c *
                                   tw_domain_rect_solid_angle(dom, f, u0, v0, u0 + h, v0 + h);
                    }
                rt[((size_t)f * N + row) * N + col] = acc * N * N;
            }
}

/* White furnace on the Haar path: albedo 1, V ≡ 1, L ≡ 1 gives B = Σ ρ̃/N² = 1 up to the
 * quadrature of cos⁺ (midpoint, 4×4 per texel): |B − 1| < 2e-3 at L = 4, both domains. */
static void test_furnace_haar(void)
{
    tw_family *haar = NULL;
    tw_family_create("haar", &haar, NULL);
    for (int kind = TW_DOMAIN_CUBE; kind <= TW_DOMAIN_OCTA; kind++) {
        tw_domain dom = {(tw_domain_kind)kind, 4};
        size_t count = tw_domain_texels(&dom);
        double *vt = malloc(count * sizeof *vt), *rt = malloc(count * sizeof *rt);
        float *lt = malloc(3 * count * sizeof *lt);
        for (size_t t = 0; t < count; t++) vt[t] = 1, lt[3 * t] = lt[3 * t + 1] = lt[3 * t + 2] = 1;
        const double normals[3][3] = {{0, 1, 0}, {0.6, 0, 0.8}, {-0.48, -0.6, 0.64}};
        tw_light light;
        tw_light_project(&light, &dom, haar, lt, NULL);
        tw_haar_light h;
        tw_haar_prepare(&light, &h, NULL);
        for (int k = 0; k < 3; k++) {
            lambert_rho(&dom, normals[k], 1.0, 4, rt);
            uint32_t *vi, *ri;
            float *vv, *rv;
            size_t nv, nr;
            project_row(&dom, haar, vt, &vi, &vv, &nv);
            project_row(&dom, haar, rt, &ri, &rv, &nr);
            double got[3];
            haar_eval_row(&h, vi, vv, nv, ri, rv, nr, got);
            for (int c = 0; c < 3; c++)
                CHECK_NEAR(got[c], 1.0, 2e-3, "furnace haar kind %d normal %d ch %d", kind, k, c);
            free(vi), free(vv), free(ri), free(rv);
        }
        tw_haar_free(&h);
        tw_light_free(&light);
        free(vt), free(rt), free(lt);
    }
    tw_family_destroy(haar);
}


/* Reference path vs closed-form irradiance of an unoccluded Lambertian surface (albedo a):
 * constant light c gives B = a·c (white furnace at a = c = 1); a linear light c0 + g·ω
 * gives B = a·(c0 + (2/3) g·n); blocking the half-space x < 0 with n = +Y halves B. */
static void test_reference_analytic(void)
{
    tw_brdf brdf;
    CHECK(tw_brdf_parse("lambert:0.7", NULL, &brdf, NULL) == TW_OK, "lambert brdf");
    tw_brdf white;
    tw_brdf_parse("lambert:1", NULL, &white, NULL);
    for (int kind = TW_DOMAIN_CUBE; kind <= TW_DOMAIN_OCTA; kind++) {
        tw_domain dom = {(tw_domain_kind)kind, 5};
        tw_ref_grid g;
        CHECK(tw_ref_grid_create(&dom, 2, &g, NULL) == TW_OK, "grid");
        size_t T = g.texels;
        float *one = malloc(3 * T * sizeof *one), *lin = malloc(3 * T * sizeof *lin);
        uint8_t *half = malloc(T);
        const double c0 = 1.5, grad[3] = {0.3, -0.5, 0.4};
        unsigned faces = tw_domain_faces(&dom), N = tw_domain_side(&dom), S = 8;
        for (unsigned f = 0; f < faces; f++)
            for (unsigned row = 0; row < N; row++)
                for (unsigned col = 0; col < N; col++) {
                    size_t t = ((size_t)f * N + row) * N + col;
                    double acc = 0, om = 0, h = 1.0 / (N * S), cd[3];
                    for (unsigned a = 0; a < S; a++)
                        for (unsigned b = 0; b < S; b++) { /* texel average of the linear light */
                            double v0 = (row * (double)S + a) * h, u0 = (col * (double)S + b) * h, d[3];
                            tw_domain_to_dir(&dom, f, u0 + h / 2, v0 + h / 2, d);
                            double w = tw_domain_rect_solid_angle(&dom, f, u0, v0, u0 + h, v0 + h);
                            acc += w * (c0 + grad[0] * d[0] + grad[1] * d[1] + grad[2] * d[2]);
                            om += w;
                        }
                    tw_domain_to_dir(&dom, f, (col + 0.5) / N, (row + 0.5) / N, cd);
                    for (int c = 0; c < 3; c++) one[3 * t + c] = 1.0f, lin[3 * t + c] = (float)(acc / om);
                    half[t] = cd[0] >= 0 ? 255 : 0;
                }
        const double normals[3][3] = {{0, 1, 0}, {0.6, 0, 0.8}, {-0.48, -0.6, 0.64}};
        double worst = 0;
        for (int k = 0; k < 3; k++) {
            const double *n = normals[k], wo[3] = {n[0], n[1], n[2]};
            double got[3];
            tw_reference_eval(&g, one, NULL, &white, n, wo, got);
            worst = fmax(worst, fabs(got[0] - 1));
            CHECK_NEAR(got[0], 1.0, 2e-3, "reference white furnace kind %d normal %d", kind, k);
            tw_reference_eval(&g, lin, NULL, &brdf, n, wo, got);
            double want = 0.7 * (c0 + 2.0 / 3.0 * (grad[0] * n[0] + grad[1] * n[1] + grad[2] * n[2]));
            worst = fmax(worst, fabs(got[1] - want) / want);
            CHECK_NEAR(got[1], want, 2e-3, "reference linear light kind %d normal %d", kind, k);
        }
        const double up[3] = {0, 1, 0};
        double got[3];
        tw_reference_eval(&g, one, half, &white, up, up, got);
        CHECK_NEAR(got[2], 0.5, 2e-3, "reference half occluded kind %d", kind);
        printf("reference analytic (%s L=5, 2x2 sub): worst relative error %.2e\n",
               tw_domain_kind_name(dom.kind), worst);
        free(one), free(lin), free(half);
        tw_ref_grid_free(&g);
    }
}

int main(void)
{
    uint64_t st = th_seed();
    test_truncate();
    test_haar_vs_pixels(&st);
    test_haar_pack();
    test_haar_merge(&st, 6, 9);
    test_haar_merge(&st, 7, 2); /* the last level with the AVX2 stack in one vector */
    test_haar_merge(&st, 8, 9); /* two vectors: key level 8 is the first of the second */
    test_haar_merge(&st, 9, 9);
    test_haar_projected(&st);
    test_furnace_haar();
    test_reference_analytic();
    return th_finish("test_render");
}
