/* bench_refine.c — the refinement's speed target: ≥ 100,000 observations on the cube at
 * L = 5 (6×32×32 = 6,144 possible light coefficients), --max-level 4 (every node level),
 * rank method end to end (columns, rank tests, solves), on a synthetic system: 25,000
 * vertices × 4 views, V and ρ̃ rows of 128 entries each (the scene bake's usual budgets),
 * coarse-biased values, Haar closed form; observations = a random light inside the span
 * plus 1% Gaussian noise.  Prints the time split and memory, and the full least-squares
 * method in the same run at --max-level 3 (1,536 coefficients; M of 100k × 6,144 would need
 * 4.9 GB and ~16× that time) as the ratio.  Threads: 2 (OpenMP for the columns; OpenBLAS
 * follows OPENBLAS_NUM_THREADS).  Usage: bench_refine [observations_per_view] */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"
#include "solver/haar_internal.h"
#include "solver/refine/refine_internal.h"

/* splitmix64 */
static uint64_t rnd(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static double unit(uint64_t *s)
{
    return (double)(rnd(s) >> 11) * (1.0 / 9007199254740992.0);
}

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
        unsigned f0 = (unsigned)(rnd(st) % 6);
        size_t m = 0;
        uint32_t *ix = c->idx + r * n;
        for (unsigned f = 0; f < 3; f++) ix[m++] = (uint32_t)(((f0 + f) % 6) * n2);
        while (m < n) {
            unsigned f = (f0 + (unsigned)(rnd(st) % 3)) % 6;
            double u = unit(st);
            unsigned l = (unsigned)(-log2(1 - u * (1 - 1.0 / (1 << L)))) % L;
            size_t s = (size_t)1 << l, ty = rnd(st) % s, tx = rnd(st) % s, t = rnd(st) % 3;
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
            c->val[r * n + e] = (float)(b == 0 ? 1.0 : (2 * unit(st) - 1) / (1.0 + (double)mx));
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
            light.coef[3 * j + c] = b == 0 ? 2.0 : (2 * unit(&st) - 1) / (1.0 + (double)mx * mx);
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
        obs.rgb[e] += sigma * sqrt(-2 * log(1 - unit(&st))) * cos(2 * M_PI * unit(&st));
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
    return 0;
}
