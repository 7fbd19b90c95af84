/* bench_refine.c — the refinement's speed target: ≥ 100,000 observations on the cube at
 * L = 5 (6×32×32 = 6,144 possible light coefficients), --max-level 4 (every node level),
 * rank method end to end (columns, rank tests, solves), on a synthetic system: 25,000
 * vertices × 4 views, V and ρ̃ rows of 128 entries each (the scene bake's usual budgets),
 * coarse-biased values, Haar closed form; observations = a random light inside the span
 * plus 1% Gaussian noise.  Prints the time split and memory, and the full least-squares
 * method in the same run at --max-level 3 (1,536 coefficients; M of 100k × 6,144 would need
 * 4.9 GB and ~16× that time) as the ratio.  Threads: 2 (OpenMP for the columns; OpenBLAS
 * follows OPENBLAS_NUM_THREADS).  Then the tensor path's column cost on the same rows cut
 * to 2,000 observations, through a haar,coif2,coif2 tensor at L = 5 (ε = 1e-6, separable,
 * generated here with the generator library): the same rank refinement, columns timed.
 * Usage: bench_refine [vertices] */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "precompute/tensor/generate_internal.h"
#include "solver/render/haar_internal.h"
#include "triwave/tensor.h"
#include "solver/refine/refine_internal.h"
#include "tests/ref_rand.h"

/* Rows of n sorted distinct indices drawn coarse-biased (level l with weight ∝ 2^-l/2 per
 * index), on two to three faces per row like a hemisphere seen from a vertex. */
static void make_rows(tw_csr *c, size_t rows, size_t n, unsigned L, uint64_t *st)
{
    size_t N = (size_t)1 << L, n2 = N * N;
    c->rows = rows;
    c->off = malloc((rows + 1) * sizeof *c->off);
    c->idx = malloc(rows * n * sizeof *c->idx);
    c->val = malloc(rows * n * sizeof *c->val);
    uint8_t *used = calloc(6 * n2, 1);
    for (size_t r = 0; r < rows; r++) {
        c->off[r] = r * n;
        unsigned f0 = (unsigned)(th_rand_u64(st) % 6);
        size_t m = 0;
        uint32_t *ix = c->idx + r * n;
        for (unsigned f = 0; f < 3; f++) ix[m++] = (uint32_t)(((f0 + f) % 6) * n2);
        while (m < n) {
            unsigned f = (f0 + (unsigned)(th_rand_u64(st) % 3)) % 6;
            double u = th_rand_unit(st);
            unsigned l = (unsigned)(-log2(1 - u * (1 - 1.0 / (1 << L)))) % L;
            size_t s = (size_t)1 << l, ty = th_rand_u64(st) % s, tx = th_rand_u64(st) % s,
                   t = th_rand_u64(st) % 3;
            size_t b = t == 0 ? ty * N + s + tx : t == 1 ? (s + ty) * N + tx : (s + ty) * N + s + tx;
            uint32_t j = (uint32_t)(f * n2 + b);
            if (used[j]) continue;
            used[j] = 1;
            ix[m++] = j;
        }
        for (size_t e = 0; e < n; e++) used[ix[e]] = 0;
        for (size_t a = 1; a < n; a++)
            for (size_t b = a; b > 0 && ix[b - 1] > ix[b]; b--) {
                uint32_t t = ix[b];
                ix[b] = ix[b - 1];
                ix[b - 1] = t;
            }
        for (size_t e = 0; e < n; e++) {
            size_t b = ix[e] % n2, row = b / N, col = b % N, mx = row > col ? row : col;
            c->val[r * n + e] =
                (float)(b == 0 ? 1.0 : (2 * th_rand_unit(st) - 1) / (1.0 + (double)mx));
        }
    }
    c->off[rows] = rows * n;
    free(used);
}

/* Prints one method's line. */
static void report(const char *name, const tw_refine_result *r)
{
    printf("%-9s %6zu coeffs  %3zu steps  cond %9.3g  residual %.4f  total %7.2f s  "
           "(columns %6.2f, rank %6.2f, solve %6.2f)  mem %6.0f MB  tau %g\n", name, r->n,
           r->steps, r->cond, r->residual, r->seconds, r->t_columns, r->t_rank, r->t_solve,
           (double)r->mem_bytes / 1048576.0, r->tol);
}

/* The generator's sink: hands each block to the tensor writer. */
static tw_result to_writer(void *user, const tw_tensor_block_key *key, size_t n,
                           const uint32_t *idx, const double *value, const tw_prune_stats *st,
                           tw_error *err)
{
    return tw_tensor_writer_add_block(user, key, n, idx, value, st, err);
}

/* Writes the haar,coif2,coif2 tensor at level L, ε = 1e-6, to path; 0 on success. */
static int make_mix_tensor(const char *path, unsigned L)
{
    tw_family *f[3] = {NULL, NULL, NULL};
    const char *names[3] = {"haar", "coif2", "coif2"};
    for (int k = 0; k < 3; k++)
        if (tw_family_create(names[k], &f[k], NULL) != TW_OK) return -1;
    tw_tensor_write_options opt = {.size = sizeof opt, .family = {f[0], f[1], f[2]},
                                   .levels = L, .eps = 1e-6, .form = TW_TENSOR_SEPARABLE,
                                   .precision = TW_PRECISION_F64, .threads = 2,
                                   .shard_count = 1, .placement = "centroid"};
    tw_tensor_writer *w = NULL;
    tw_error err;
    tw_result r = tw_tensor_writer_create(path, &opt, &w, &err);
    if (r == TW_OK) {
        tw_gen_job job = {.levels = L, .eps = 1e-6, .form = TW_TENSOR_SEPARABLE, .threads = 2,
                          .shard_count = 1, .sink = to_writer, .sink_user = w};
        for (int k = 0; k < 3; k++)
            job.mask[k] = (tw_mask){.h = tw_family_rec_lo(f[k]), .n = tw_family_length(f[k])};
        r = tw_gen_run(&job, NULL, &err);
        if (r == TW_OK) r = tw_tensor_writer_finish(w, &err);
    }
    if (r != TW_OK) fprintf(stderr, "bench_refine: tensor: %s\n", err.message);
    tw_tensor_writer_destroy(w);
    for (int k = 0; k < 3; k++) tw_family_destroy(f[k]);
    return r == TW_OK ? 0 : -1;
}

/* The tensor path on the first `m` observations of obs. */
static void bench_tensor(const tw_system_desc *base, const tw_obs *obs, size_t m)
{
    char path[] = "/tmp/bench_refine_mix_L5.twt";
    double t0 = tw_now_seconds();
    if (make_mix_tensor(path, 5) != 0) return;
    double tgen = tw_now_seconds() - t0;
    tw_tensor *t = NULL;
    if (tw_tensor_open(path, NULL, &t, NULL) != TW_OK) return;
    tw_obs sub = *obs;
    sub.count = m;
    tw_system_desc d = *base;
    d.obs = &sub;
    d.tensor = t;
    tw_colsrc *cs = NULL;
    tw_error err;
    tw_refine_opts o = {.method = TW_REFINE_RANK, .max_level = 4, .rank_tol = 0.02,
                        .tol_rule = TW_TOL_FIXED, .noise_sigma = -1, .lambda = -1,
                        .threads = 2, .mem_cap = (size_t)8 << 30};
    tw_refine_result r;
    if (tw_colsrc_create(&d, &cs, &err) == TW_OK && tw_refine_run(cs, &o, &r, &err) == TW_OK) {
        tw_colsrc_stats st;
        tw_colsrc_get_stats(cs, &st);
        printf("tensor path (haar,coif2,coif2 L = 5, eps 1e-6, generated in %.1f s), %zu "
               "observations of the Haar-closed-form observations (a model mismatch, so only "
               "the times mean something):\n", tgen, m);
        report("rank", &r);
        printf("  %llu columns in %.2f s (%.2f ms per column per 10k observations), %llu of "
               "%llu blocks decoded (%.1f MB)\n", (unsigned long long)st.columns, st.seconds,
               1e3 * st.seconds / (double)st.columns * 1e4 / (double)m,
               (unsigned long long)st.blocks_read, (unsigned long long)st.blocks_total,
               (double)st.bytes_decoded / 1048576.0);
        tw_refine_result_free(&r);
    } else {
        fprintf(stderr, "bench_refine: tensor path: %s\n", err.message);
    }
    tw_colsrc_destroy(cs);
    tw_tensor_release(t);
    remove(path);
}

int main(int argc, char **argv)
{
    const unsigned L = 5, views = 4;
    size_t verts = argc > 1 ? (size_t)atol(argv[1]) : 25000;
    uint64_t st = 20261216;
    tw_domain dom;
    tw_domain_init(&dom, TW_DOMAIN_CUBE, L);
    size_t count = tw_domain_texels(&dom), m = verts * views;
    tw_csr v, rho[4];
    make_rows(&v, verts, 128, L, &st);
    const tw_csr *rp[4];
    for (unsigned w = 0; w < views; w++) make_rows(&rho[w], verts, 128, L, &st), rp[w] = &rho[w];
    /* observations: a light in the span at level 4 through the forward Haar path + 1% */
    tw_light light = {.dom = dom, .faces = 6, .side = 32, .count = count};
    light.coef = malloc(3 * count * sizeof *light.coef);
    for (size_t j = 0; j < count; j++) {
        size_t b = j % 1024, row = b / 32, col = b % 32, mx = row > col ? row : col;
        for (int c = 0; c < 3; c++)
            light.coef[3 * j + c] =
                b == 0 ? 2.0 : (2 * th_rand_unit(&st) - 1) / (1.0 + (double)mx * mx);
    }
    tw_obs obs = {.count = m, .cap = m};
    obs.vertex = malloc(m * sizeof *obs.vertex);
    obs.view = malloc(m * sizeof *obs.view);
    obs.rgb = malloc(3 * m * sizeof *obs.rgb);
    tw_haar_light hl;
    tw_haar_rows hv, hr;
    tw_haar_prepare(&light, &hl, NULL);
    tw_haar_pack(&hl, &v, 1, &hv, NULL);
    double mean = 0;
    for (unsigned w = 0; w < views; w++) {
        tw_haar_pack(&hl, &rho[w], 1, &hr, NULL);
        for (size_t x = 0; x < verts; x++) {
            size_t o = w * verts + x;
            obs.vertex[o] = (uint32_t)x;
            obs.view[o] = w;
            tw_haar_eval(&hl, &hv, &hr, x, obs.rgb + 3 * o);
            for (int c = 0; c < 3; c++) mean += fabs(obs.rgb[3 * o + c]);
        }
        tw_haar_rows_free(&hr);
    }
    mean /= 3.0 * (double)m;
    double sigma = 0.01 * mean;
    for (size_t e = 0; e < 3 * m; e++)
        obs.rgb[e] +=
            sigma * sqrt(-2 * log(1 - th_rand_unit(&st))) * cos(2 * M_PI * th_rand_unit(&st));
    printf("synthetic system: %zu observations (%zu vertices x %u views), V and rho rows of 128, "
           "cube L = 5 (%zu coefficients), Haar closed form, 1%% noise (sigma %.3g)\n", m, verts,
           views, count, sigma);
    tw_system_desc d = {.dom = dom, .v = &v, .rho = rp, .views = views, .obs = &obs,
                        .cap_bytes = (size_t)256 << 20, .threads = 2};
    tw_colsrc *cs = NULL;
    tw_error err;
    if (tw_colsrc_create(&d, &cs, &err) != TW_OK) {
        fprintf(stderr, "bench_refine: %s\n", err.message);
        return 1;
    }
    tw_refine_opts o = {.method = TW_REFINE_RANK, .max_level = 4, .rank_tol = 0.02,
                        .tol_rule = TW_TOL_FIXED, .noise_sigma = -1, .lambda = -1,
                        .threads = 2, .mem_cap = (size_t)8 << 30};
    tw_refine_result r;
    if (tw_refine_run(cs, &o, &r, &err) != TW_OK) {
        fprintf(stderr, "bench_refine: rank: %s\n", err.message);
        return 1;
    }
    report("rank", &r);
    for (size_t s = 0; s < r.steps; s++)
        printf("  step %zu: level %u, offered %5zu, kept %5zu, columns %5zu, cond %.3g, "
               "residual %.4f, %.2f s columns, %.2f s rank\n", s, r.trace[s].level,
               r.trace[s].offered, r.trace[s].kept, r.trace[s].columns, r.trace[s].cond,
               r.trace[s].residual, r.trace[s].t_columns, r.trace[s].t_rank);
    double t_rank = r.seconds;
    tw_refine_result_free(&r);
    o.method = TW_REFINE_FULL;
    o.max_level = 3;
    if (tw_refine_run(cs, &o, &r, &err) != TW_OK) {
        fprintf(stderr, "bench_refine: full: %s\n", err.message);
        return 1;
    }
    report("full(L3)", &r);
    printf("full at max-level 3 (%zu coefficients) / rank at max-level 4: %.2fx the time; full at "
           "max-level 4 (6,144) scales as n^2 m: ~%.0fx more\n", r.n, r.seconds / t_rank, 16.0);
    tw_refine_result_free(&r);
    tw_colsrc_destroy(cs);
    bench_tensor(&d, &obs, m < 2000 ? m : 2000);
    return 0;
}
