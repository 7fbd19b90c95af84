/* test_render_tensor.c — the tensor-file path of twsolve render against independent
 * references: the Haar closed form (a Haar tensor file must give the same numbers), a
 * brute-force Σ_ijk V_i L_j ρ_k C_ijk through tw_tensor_get, and a quadrature of the
 * reconstructed functions at a finer level (high-order and mixed families); separable and
 * materialized forms agree; thread counts give identical bits; the white furnace; and
 * mismatched tensors are refused.  Tensors are made with the generator library (exact,
 * ε = 0, float64) and the tensor writer. */
#include "tests/harness.h"

#include <unistd.h>

#include "tests/render_tensor_util.h"
#include "solver/render/bilinear_internal.h"
#include "solver/render/eval_internal.h"
#include "solver/render/job_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/dwt.h"
#include "triwave/tensor.h"

/* A small synthetic "scene": rows of sparse V and ρ̃ over one domain. */
typedef struct synth {
    tw_domain dom;   /* domain */
    size_t count;    /* faces·N² */
    tw_csr v, rho;   /* rows */
    float *tex;      /* light texels, 3·count */
} synth;

/* Builds a synthetic set on `dom` with rows × n entries and a random positive light. */
static synth synth_make(tw_domain_kind kind, unsigned L, size_t rows, size_t n, uint64_t *st)
{
    synth s;
    tw_domain_init(&s.dom, kind, L);
    s.count = tw_domain_texels(&s.dom);
    if (n > s.count) n = s.count;
    random_rows(&s.v, rows, n, s.count, L, st);
    random_rows(&s.rho, rows, n, s.count, L, st);
    s.tex = malloc(3 * s.count * sizeof *s.tex);
    for (size_t t = 0; t < 3 * s.count; t++) s.tex[t] = (float)(0.2 + th_rand_unit(st));
    return s;
}

/* Frees a synthetic set. */
static void synth_free(synth *s)
{
    tw_csr_free(&s->v);
    tw_csr_free(&s->rho);
    free(s->tex);
}

/* Renders s through tensor t (light in the tensor's F2) into rgb with `threads`. */
static tw_result tensor_render(tw_tensor *t, const synth *s, unsigned threads, double *rgb)
{
    tw_light light;
    tw_result r = tw_light_project(&light, &s->dom, tw_tensor_family(t, 1), s->tex, NULL);
    if (r != TW_OK) return r;
    tw_contracted m;
    tw_error err;
    r = tw_contract_light(t, &light, &s->v, &s->rho, 0, (size_t)256 << 20, &m, &err);
    CHECK(r == TW_OK, "contract: %s", err.message);
    if (r == TW_OK) {
        tw_eval_plan plan = {.tensor = &m};
        tw_render_wavelet(&plan, &s->v, &s->rho, 1, threads, rgb, NULL);
        tw_contracted_free(&m);
    }
    tw_light_free(&light);
    return r;
}

/* tw_contracted_cells = a pairwise count: pairs (V entry, ρ̃ entry) on the same face whose
 * face indices both occur in the rows the contraction was built from.  The contraction
 * covers only the first two rows, so later rows also have entries without a row or
 * column of M. */
static void test_cells(tw_tensor *t, const synth *s)
{
    tw_light light;
    tw_light_project(&light, &s->dom, tw_tensor_family(t, 1), s->tex, NULL);
    size_t half = 2, n2 = s->count / 6; /* two rows cannot cover all 64 indices of a face */
    tw_csr hv = s->v, hr = s->rho;
    hv.rows = hr.rows = half;
    tw_contracted m;
    int ok = tw_contract_light(t, &light, &hv, &hr, 0, (size_t)64 << 20, &m, NULL) == TW_OK;
    CHECK(ok, "cells: contraction of the first %zu rows", half);
    uint8_t *inv = calloc(n2, 1), *inr = calloc(n2, 1);
    for (uint64_t e = 0; e < s->v.off[half]; e++) inv[s->v.idx[e] % n2] = 1;
    for (uint64_t e = 0; e < s->rho.off[half]; e++) inr[s->rho.idx[e] % n2] = 1;
    size_t partial = 0;
    for (size_t r = 0; ok && r < s->v.rows; r++) {
        uint64_t want = 0, all = 0;
        for (uint64_t a = s->v.off[r]; a < s->v.off[r + 1]; a++)
            for (uint64_t b = s->rho.off[r]; b < s->rho.off[r + 1]; b++) {
                if (s->v.idx[a] / n2 != s->rho.idx[b] / n2) continue;
                all++;
                want += inv[s->v.idx[a] % n2] && inr[s->rho.idx[b] % n2];
            }
        partial += want < all;
        uint64_t got = tw_contracted_cells(&m, s->v.idx + s->v.off[r],
                                           s->v.off[r + 1] - s->v.off[r],
                                           s->rho.idx + s->rho.off[r],
                                           s->rho.off[r + 1] - s->rho.off[r]);
        CHECK(got == want, "cells of row %zu: %llu, pairwise count %llu", r,
              (unsigned long long)got, (unsigned long long)want);
    }
    CHECK(partial > 0, "cells: some rows have entries outside the contraction (%zu)", partial);
    if (ok) tw_contracted_free(&m);
    free(inv), free(inr);
    tw_light_free(&light);
}

/* Haar tensor file (both forms) = Haar closed form, on the cube at L = 3. */
static void test_haar_file_vs_tree(const char *sep, const char *mat, uint64_t *st)
{
    synth s = synth_make(TW_DOMAIN_CUBE, 3, 40, 24, st);
    double *tree = calloc(3 * 40, sizeof *tree), *a = calloc(3 * 40, sizeof *a),
           *b = calloc(3 * 40, sizeof *b);
    tw_family *haar = NULL;
    tw_family_create("haar", &haar, NULL);
    tw_light light;
    tw_light_project(&light, &s.dom, haar, s.tex, NULL);
    tw_haar_light h;
    tw_haar_prepare(&light, &h, NULL);
    tw_haar_rows hv, hr;
    CHECK(tw_haar_pack(&h, &s.v, 1, &hv, NULL) == TW_OK &&
              tw_haar_pack(&h, &s.rho, 1, &hr, NULL) == TW_OK,
          "haar pack");
    tw_eval_plan plan = {.haar = &h, .haar_v = &hv, .haar_rho = &hr};
    tw_render_wavelet(&plan, &s.v, &s.rho, 1, 1, tree, NULL);
    tw_tensor *ts = NULL, *tm = NULL;
    CHECK(tw_tensor_open(sep, NULL, &ts, NULL) == TW_OK, "open %s", sep);
    CHECK(tw_tensor_open(mat, NULL, &tm, NULL) == TW_OK, "open %s", mat);
    if (ts && tm) {
        tensor_render(ts, &s, 1, a);
        tensor_render(tm, &s, 2, b);
        for (size_t e = 0; e < 3 * 40; e++) {
            CHECK_NEAR(a[e], tree[e], 1e-10, "haar separable file vs tree, entry %zu", e);
            CHECK_NEAR(b[e], tree[e], 1e-10, "haar materialized file vs tree, entry %zu", e);
        }
        CHECK(tw_tensor_bytes_decompressed(ts) > 0, "separable: bytes decompressed counted");
        test_cells(tm, &s);
    }
    tw_tensor_release(ts);
    tw_tensor_release(tm);
    tw_haar_rows_free(&hv);
    tw_haar_rows_free(&hr);
    tw_haar_free(&h);
    tw_light_free(&light);
    tw_family_destroy(haar);
    free(tree), free(a), free(b);
    synth_free(&s);
}

/* Tensor path = brute-force Σ_ijk V_i L_j ρ_k C_ijk via tw_tensor_get (octa, L = 3);
 * separable = materialized; 1 thread = 2 threads bit for bit. */
static void test_brute_force(const char *sep, const char *mat, const char *what, uint64_t *st)
{
    tw_tensor *ts = NULL, *tm = NULL;
    CHECK(tw_tensor_open(sep, NULL, &ts, NULL) == TW_OK, "open %s", sep);
    CHECK(tw_tensor_open(mat, NULL, &tm, NULL) == TW_OK, "open %s", mat);
    if (!ts || !tm) {
        tw_tensor_release(ts);
        tw_tensor_release(tm);
        return;
    }
    size_t rows = 6;
    synth s = synth_make(TW_DOMAIN_OCTA, 3, rows, 10, st);
    double *a = calloc(3 * rows, sizeof *a), *b = calloc(3 * rows, sizeof *b),
           *c = calloc(3 * rows, sizeof *c);
    tensor_render(ts, &s, 1, a);
    tensor_render(ts, &s, 2, c);
    tensor_render(tm, &s, 1, b);
    CHECK(memcmp(a, c, 3 * rows * sizeof *a) == 0, "%s: threads 1 and 2 give identical bits",
          what);
    tw_light light;
    tw_light_project(&light, &s.dom, tw_tensor_family(ts, 1), s.tex, NULL);
    /* both kernels of the bilinear form, called directly on the same contraction */
    tw_contracted mc;
    int have_mc = tw_contract_light(tm, &light, &s.v, &s.rho, 0, (size_t)64 << 20, &mc, NULL) == TW_OK;
    CHECK(have_mc, "%s: contraction", what);
    for (size_t r = 0; r < rows; r++) {
        double want[3] = {0, 0, 0}, kp[3] = {0, 0, 0}, kv[3] = {0, 0, 0};
        if (have_mc) {
            size_t a0 = s.v.off[r], na = s.v.off[r + 1] - a0, b0 = s.rho.off[r],
                   nb = s.rho.off[r + 1] - b0;
            tw_contracted_eval_with(TW_BILINEAR_PORTABLE, &mc, s.v.idx + a0, s.v.val + a0, na,
                                    s.rho.idx + b0, s.rho.val + b0, nb, kp);
            tw_contracted_eval_with(TW_BILINEAR_AVX2, &mc, s.v.idx + a0, s.v.val + a0, na,
                                    s.rho.idx + b0, s.rho.val + b0, nb, kv);
        }
        for (uint64_t x = s.v.off[r]; x < s.v.off[r + 1]; x++)
            for (uint64_t z = s.rho.off[r]; z < s.rho.off[r + 1]; z++)
                for (uint32_t j = 0; j < 64; j++) {
                    double cijk = 0;
                    tw_tensor_get(tm, s.v.idx[x], j, s.rho.idx[z], &cijk, NULL);
                    for (int ch = 0; ch < 3; ch++)
                        want[ch] += (double)s.v.val[x] * s.rho.val[z] * light.coef[3 * j + ch] * cijk;
                }
        for (int ch = 0; ch < 3; ch++) {
            CHECK_NEAR(b[3 * r + ch], want[ch], 1e-10, "%s materialized vs brute force r%zu", what, r);
            CHECK_NEAR(a[3 * r + ch], b[3 * r + ch], 1e-10, "%s separable vs materialized r%zu",
                       what, r);
            CHECK_NEAR(kp[ch], want[ch], 1e-10, "%s portable bilinear kernel vs brute force r%zu",
                       what, r);
            CHECK_NEAR(kv[ch], want[ch], 1e-10, "%s %s bilinear kernel vs brute force r%zu", what,
                       tw_bilinear_kernel(), r);
        }
    }
    if (have_mc) tw_contracted_free(&mc);
    tw_light_free(&light);
    free(a), free(b), free(c);
    synth_free(&s);
    tw_tensor_release(ts);
    tw_tensor_release(tm);
}

/* One refinement step along one axis of a periodic 2D array of scaling coefficients:
 * φ_{j,x} = Σ_n h_n φ_{j+1, 2x+n} (plain refinement of φ_{L,x}(u) = 2^{L/2} φ(2^L u − x), no
 * PyWavelets phase), so out[y] = Σ_x in[x] h[y − 2x] mod 2n.  `rows` × `cols` row-major;
 * axis 0 doubles the rows, axis 1 the columns.  Returns a new malloc'd array. */
static double *refine_axis(const double *in, size_t rows, size_t cols, int axis,
                           const double *h, size_t nh)
{
    size_t R = axis == 0 ? 2 * rows : rows, C = axis == 1 ? 2 * cols : cols;
    double *out = calloc(R * C, sizeof *out);
    for (size_t r = 0; r < rows; r++)
        for (size_t c = 0; c < cols; c++) {
            double x = in[r * cols + c];
            if (x == 0) continue;
            for (size_t n = 0; n < nh; n++) {
                if (axis == 0) out[((2 * r + n) % R) * C + c] += x * h[n];
                else out[r * C + (2 * c + n) % C] += x * h[n];
            }
        }
    return out;
}

/* Point values at level L + k of the function with sparse (or dense) level-L coefficients
 * in family f on one face: inverse transform to the level-L scaling coefficients (the
 * definition of the basis), k refinement steps per the convention, times 2^(L+k). */
static double *fine_values(const tw_family *f, unsigned L, unsigned k, const uint32_t *idx,
                           const float *val, size_t n, const double *dense)
{
    size_t N = (size_t)1 << L;
    double *a = calloc(N * N, sizeof *a), *work = malloc(tw_dwt_work_size(L) * 8);
    if (dense) memcpy(a, dense, N * N * sizeof *a);
    for (size_t e = 0; e < n; e++) a[idx[e]] = val[e];
    tw_dwt2_inverse(f, a, L, work);
    free(work);
    size_t side = N;
    for (unsigned s = 0; s < k; s++, side *= 2) {
        double *b = refine_axis(a, side, side, 0, tw_family_rec_lo(f), tw_family_length(f));
        free(a);
        a = refine_axis(b, 2 * side, side, 1, tw_family_rec_lo(f), tw_family_length(f));
        free(b);
    }
    for (size_t p = 0; p < side * side; p++) a[p] *= (double)side;
    /* centroid placement (docs/CONVENTIONS.md): the level-L functions are φ(2^L u − x + c),
     * c = Σ n h_n / √2 − ½, i.e. the plain ones moved by −c texels; after k plain refinement
     * steps the mass of fine coefficient y sits at (y + ½ − (2^k − 1)c)/2^(L+k), so the value
     * at fine texel p is coefficient y = p + (2^k − 1)c (rounded: residual ≤ ½ fine texel,
     * where the plain reading was c fine texels off) */
    const double *h = tw_family_rec_lo(f);
    double m1 = 0.0;
    for (size_t q = 0; q < tw_family_length(f); q++) m1 += (double)q * h[q];
    long sh = lround((double)((1L << k) - 1) * (m1 / sqrt(2.0) - 0.5)), sd = (long)side;
    double *b = malloc(side * side * sizeof *b);
    for (long r = 0; r < sd; r++)
        for (long c = 0; c < sd; c++)
            b[r * sd + c] = a[(((r + sh) % sd + sd) % sd) * sd + (((c + sh) % sd + sd) % sd)];
    free(a);
    return b;
}

/* Tensor path = ∫ V L ρ of the reconstructed functions by a fine pixel-domain quadrature
 * (level L + 5), high-order and mixed families, one octa face at L = 3. */
static void test_quadrature(const char *path, const char *what, double tol, uint64_t *st)
{
    tw_tensor *t = NULL;
    CHECK(tw_tensor_open(path, NULL, &t, NULL) == TW_OK, "open %s", path);
    if (!t) return;
    const unsigned L = 3, k = 5, M = 1u << (L + k);
    synth s = synth_make(TW_DOMAIN_OCTA, L, 4, 12, st);
    /* a smooth light: low-order texel pattern, so the quadrature converges fast */
    for (size_t b = 0; b < s.count; b++) {
        double u = (b % 8 + 0.5) / 8, v = (b / 8 + 0.5) / 8;
        for (int c = 0; c < 3; c++)
            s.tex[3 * b + c] = (float)(1 + 0.5 * sin(2 * M_PI * u + c) * cos(2 * M_PI * v));
    }
    double *rgb = calloc(3 * 4, sizeof *rgb);
    tensor_render(t, &s, 1, rgb);
    tw_light light;
    tw_light_project(&light, &s.dom, tw_tensor_family(t, 1), s.tex, NULL);
    double worst = 0;
    for (size_t r = 0; r < 4; r++) {
        double *V = fine_values(tw_tensor_family(t, 0), L, k, s.v.idx + s.v.off[r],
                                s.v.val + s.v.off[r], 12, NULL);
        double *R = fine_values(tw_tensor_family(t, 2), L, k, s.rho.idx + s.rho.off[r],
                                s.rho.val + s.rho.off[r], 12, NULL);
        double dense[64];
        for (int ch = 0; ch < 3; ch++) {
            for (int b = 0; b < 64; b++) dense[b] = light.coef[3 * b + ch];
            double *Lf = fine_values(tw_tensor_family(t, 1), L, k, NULL, NULL, 0, dense);
            double q = 0, scale = 0;
            for (size_t p = 0; p < (size_t)M * M; p++) {
                q += V[p] * Lf[p] * R[p];
                scale += fabs(V[p] * Lf[p] * R[p]);
            }
            q /= (double)M * M;
            scale /= (double)M * M;
            worst = fmax(worst, fabs(rgb[3 * r + ch] - q) / scale);
            CHECK(fabs(rgb[3 * r + ch] - q) <= tol * scale,
                  "%s: tensor %.9g vs quadrature %.9g (scale %.3g, tol %g) row %zu ch %d", what,
                  rgb[3 * r + ch], q, scale, tol, r, ch);
            free(Lf);
        }
        free(V), free(R);
    }
    printf("%s: tensor path vs level-%u quadrature: worst |diff| / ∫|VLρ| = %.2e\n", what,
           L + k, worst);
    tw_light_free(&light);
    free(rgb);
    synth_free(&s);
    tw_tensor_release(t);
}

/* White furnace through a coif1 tensor: V ≡ 1, L ≡ 1, Lambertian ρ̃ (albedo 1) projected in
 * coif1 on the cube at L = 3: B = 1 up to the cos⁺ quadrature (< 3e-3). */
static void test_furnace(const char *path)
{
    tw_tensor *t = NULL;
    CHECK(tw_tensor_open(path, NULL, &t, NULL) == TW_OK, "open %s", path);
    if (!t) return;
    tw_domain dom = {TW_DOMAIN_CUBE, 3};
    unsigned N = 8;
    size_t n2 = 64, count = 6 * n2;
    const tw_family *f = tw_tensor_family(t, 2);
    double *rt = malloc(count * sizeof *rt), *work = malloc(tw_dwt_work_size(3) * 8);
    float *one = malloc(3 * count * sizeof *one);
    for (size_t e = 0; e < 3 * count; e++) one[e] = 1;
    const double nrm[2][3] = {{0, 0, 1}, {0.48, 0.6, -0.64}};
    tw_csr v, rho;
    uint64_t voff[2] = {0, 6}, roff[2] = {0, 0};
    uint32_t vidx[6];
    float vval[6];
    for (int fc = 0; fc < 6; fc++) vidx[fc] = (uint32_t)(fc * n2), vval[fc] = 1; /* V ≡ 1 = φ0 */
    v = (tw_csr){1, voff, vidx, vval};
    for (int k = 0; k < 2; k++) {
        const unsigned S = 8;
        double h = 1.0 / (N * S);
        for (unsigned fc = 0; fc < 6; fc++)
            for (unsigned row = 0; row < N; row++)
                for (unsigned col = 0; col < N; col++) {
                    double acc = 0;
                    for (unsigned a = 0; a < S; a++)
                        for (unsigned b = 0; b < S; b++) {
                            double v0 = (row * S + a) * h, u0 = (col * S + b) * h, d[3];
                            tw_domain_to_dir(&dom, fc, u0 + h / 2, v0 + h / 2, d);
                            double c = d[0] * nrm[k][0] + d[1] * nrm[k][1] + d[2] * nrm[k][2];
                            if (c > 0) acc += c / M_PI * tw_domain_rect_solid_angle(&dom, fc, u0, v0, u0 + h, v0 + h);
                        }
                    rt[fc * n2 + row * N + col] = acc * n2;
                }
        for (unsigned fc = 0; fc < 6; fc++) tw_dwt2_project(f, rt + fc * n2, 3, work);
        uint32_t ridx[384];
        float rval[384];
        size_t m = 0;
        for (size_t i = 0; i < count; i++)
            if (rt[i] != 0) ridx[m] = (uint32_t)i, rval[m] = (float)rt[i], m++;
        roff[1] = m;
        rho = (tw_csr){1, roff, ridx, rval};
        tw_light light;
        tw_light_project(&light, &dom, tw_tensor_family(t, 1), one, NULL);
        tw_contracted mc;
        double out[3] = {0, 0, 0};
        if (tw_contract_light(t, &light, &v, &rho, 0, (size_t)64 << 20, &mc, NULL) == TW_OK) {
            tw_contracted_eval(&mc, vidx, vval, 6, ridx, rval, m, out);
            tw_contracted_free(&mc);
        }
        tw_light_free(&light);
        for (int ch = 0; ch < 3; ch++)
            CHECK_NEAR(out[ch], 1.0, 3e-3, "white furnace (tensor path) normal %d ch %d", k, ch);
        printf("white furnace, tensor path, cube L=3, normal %d: B = %.6f\n", k, out[0]);
    }
    free(rt), free(work), free(one);
    tw_tensor_release(t);
}

/* A tensor of the wrong level or families is refused with a message naming both sides. */
static void test_mismatch(const char *path)
{
    tw_tensor *t = NULL;
    if (tw_tensor_open(path, NULL, &t, NULL) != TW_OK) return;
    tw_scene_info info;
    memset(&info, 0, sizeof info);
    tw_domain_init(&info.domain, TW_DOMAIN_CUBE, 4);
    strcpy(info.family_v, "db2");
    strcpy(info.family_rho, "db2");
    tw_error err;
    CHECK(tw_render_check_tensor(t, &info, &err) == TW_ERR_INVALID_ARGUMENT &&
              strstr(err.message, "L = 3") && strstr(err.message, "L = 4"),
          "level mismatch named: %s", err.message);
    info.domain.level = 3;
    strcpy(info.family_rho, "coif1");
    CHECK(tw_render_check_tensor(t, &info, &err) == TW_ERR_INVALID_ARGUMENT &&
              strstr(err.message, "coif1"),
          "family mismatch named: %s", err.message);
    strcpy(info.family_rho, "db2");
    CHECK(tw_render_check_tensor(t, &info, &err) == TW_OK, "matching tensor accepted");
    tw_tensor_release(t);
}

/* Writes an empty haar,db2,db2 L = 3 tensor with the given placement (NULL = none) to path. */
static int write_mixed_stub(const char *path, const char *placement)
{
    tw_family *f[2] = {NULL, NULL};
    if (tw_family_create("haar", &f[0], NULL) != TW_OK || tw_family_create("db2", &f[1], NULL) != TW_OK)
        return -1;
    tw_tensor_write_options o;
    memset(&o, 0, sizeof o);
    o.size = sizeof o;
    o.family[0] = f[0], o.family[1] = o.family[2] = f[1];
    o.levels = 3;
    o.form = TW_TENSOR_SEPARABLE;
    o.precision = TW_PRECISION_F64;
    o.threads = 1;
    o.shard_count = 1;
    o.placement = placement;
    tw_tensor_writer *w = NULL;
    tw_error err;
    int ok = tw_tensor_writer_create(path, &o, &w, &err) == TW_OK &&
             tw_tensor_writer_finish(w, &err) == TW_OK;
    tw_tensor_writer_destroy(w);
    tw_family_destroy(f[0]), tw_family_destroy(f[1]);
    return ok ? 0 : -1;
}

/* A mixed-family tensor is accepted only with tensor.placement = "centroid": a file without
 * it predates the convention and would render misaligned (SOLVER.md). */
static void test_placement_guard(const char *dir)
{
    char path[600];
    snprintf(path, sizeof path, "%s/mix-noplace.twt", dir);
    tw_scene_info info;
    memset(&info, 0, sizeof info);
    tw_domain_init(&info.domain, TW_DOMAIN_CUBE, 3);
    strcpy(info.family_v, "haar");
    strcpy(info.family_rho, "db2");
    for (int k = 0; k < 2; k++) {
        CHECK(write_mixed_stub(path, k ? "centroid" : NULL) == 0, "stub tensor written");
        tw_tensor *t = NULL;
        tw_error err;
        if (tw_tensor_open(path, NULL, &t, &err) != TW_OK) {
            CHECK(0, "stub opens: %s", err.message);
            continue;
        }
        const char *pl = tw_tensor_placement(t);
        tw_result r = tw_render_check_tensor(t, &info, &err);
        if (k == 0)
            CHECK(!pl && r == TW_ERR_UNSUPPORTED && strstr(err.message, "placement") &&
                      strstr(err.message, "haar") && strstr(err.message, "regenerate"),
                  "mixed tensor without placement refused: %s", r ? err.message : "(accepted)");
        else
            CHECK(pl && !strcmp(pl, "centroid") && r == TW_OK,
                  "mixed tensor with the centroid placement accepted: %s", r ? err.message : "");
        tw_tensor_release(t);
    }
    unlink(path);
}

int main(void)
{
    uint64_t st = th_seed();
    char tmpdir[256];
    snprintf(tmpdir, sizeof tmpdir, "/tmp/tw_test_render_tensor.%d", (int)getpid());
    mkdir(tmpdir, 0700);
    const tw_tensor_form S = TW_TENSOR_SEPARABLE, Mz = TW_TENSOR_MATERIALIZED;
    char *hs = make_tensor(tmpdir, "haar-s.twt", "haar", 3, S);
    char *hm = make_tensor(tmpdir, "haar-m.twt", "haar", 3, Mz);
    char *ds = make_tensor(tmpdir, "db2-s.twt", "db2", 3, S);
    char *dm = make_tensor(tmpdir, "db2-m.twt", "db2", 3, Mz);
    char *xs = make_tensor(tmpdir, "mix-s.twt", "haar,coif1,db2", 3, S);
    char *xm = make_tensor(tmpdir, "mix-m.twt", "haar,coif1,db2", 3, Mz);
    char *cs = make_tensor(tmpdir, "coif1-s.twt", "coif1", 3, S);
    char *ys = make_tensor(tmpdir, "mixjk-s.twt", "haar,db2,db2", 3, S);
    char *ym = make_tensor(tmpdir, "mixjk-m.twt", "haar,db2,db2", 3, Mz);
    if (hs && hm) test_haar_file_vs_tree(hs, hm, &st);
    if (ds && dm) test_brute_force(ds, dm, "db2", &st);
    if (xs && xm) test_brute_force(xs, xm, "haar/coif1/db2", &st);
    if (ys && ym) test_brute_force(ys, ym, "haar/db2/db2", &st);
    if (ds) test_quadrature(ds, "db2", 1e-4, &st);
    if (ys) test_quadrature(ys, "haar/db2/db2 separable", 2e-2, &st);
    if (ym) test_quadrature(ym, "haar/db2/db2 materialized", 2e-2, &st);
    if (xs) test_quadrature(xs, "haar/coif1/db2", 2e-2, &st);
    if (cs) test_furnace(cs);
    if (ds) test_mismatch(ds);
    test_placement_guard(tmpdir);
    char *all[] = {hs, hm, ds, dm, xs, xm, cs, ys, ym};
    for (size_t i = 0; i < sizeof all / sizeof *all; i++) {
        if (all[i] && !th_fail_count) unlink(all[i]);
        free(all[i]);
    }
    if (!th_fail_count) rmdir(tmpdir);
    return th_finish("test_render_tensor");
}
