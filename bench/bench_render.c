/* bench_render.c — vertex-evaluation throughput of the forward-rendering kernels at 6×64×64
 * (cube, L = 6) on synthetic per-vertex sets: the Haar closed form (one depth-first merge of
 * the V and ρ node lists per face; its portable and its vector kernel) and the contracted
 * bilinear form of the tensor path (nV·nρ per face), against a baseline measured in the same
 * run: the direct pixel-domain Haar product (reconstruct V and ρ on the 4096 texels of each
 * face they touch, sum V·L·ρ), which is what the closed form avoids.  Single-thread rates
 * are from thread CPU time (robust on a shared machine), the N-thread ones from wall time;
 * each is the best of three passes.  A second table gives the cost per unit of work: the
 * merge's per node, the bilinear form's per cell of M with M sized for L1, for L2 and far
 * beyond the caches — the L1 figure is a floor for any layout of M, used in docs/RESULTS.md
 * to bound what the tensor path can reach.  Error-versus-time on real scenes is
 * `twsolve bench` (scripts/bench_render.sh). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <omp.h>

#include "cli/cli_internal.h"
#include "solver/render/bilinear_internal.h"
#include "solver/render/eval_internal.h"
#include "solver/render/haar_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/dwt.h"
#include "tests/ref_rand.h"

/* Fills rows × n sparse entries biased to coarse levels (as real V and ρ̃ are): index =
 * face·N² + b with b drawn so that level l is chosen with probability ∝ 2^-l. */
static tw_csr synth(size_t rows, size_t n, unsigned L, uint64_t *s)
{
    tw_csr c;
    size_t N = (size_t)1 << L, n2 = N * N;
    c.rows = rows;
    c.off = malloc((rows + 1) * sizeof *c.off);
    c.idx = malloc(rows * n * sizeof *c.idx);
    c.val = malloc(rows * n * sizeof *c.val);
    uint8_t *used = calloc(6 * n2, 1);
    for (size_t r = 0; r < rows; r++) {
        c.off[r] = r * n;
        size_t m = 0;
        unsigned face = (unsigned)(th_rand_u64(s) % 6);
        while (m < n) {
            unsigned l = 0;
            while (l + 1 < L && (th_rand_u64(s) & 1)) l++;
            size_t sz = (size_t)1 << l;
            size_t row = th_rand_u64(s) % (2 * sz), col = th_rand_u64(s) % (2 * sz);
            if (row < sz && col < sz && !(row == 0 && col == 0 && m == 0)) continue;
            if (m == 0) row = col = 0;
            if (th_rand_u64(s) % 4 == 0) face = (unsigned)(th_rand_u64(s) % 6);
            size_t idx = face * n2 + row * N + col;
            if (used[idx]) continue;
            used[idx] = 1;
            c.idx[r * n + m] = (uint32_t)idx;
            c.val[r * n + m] = (float)((double)(th_rand_u64(s) >> 11) / 9007199254740992.0 - 0.5);
            m++;
        }
        for (size_t e = 0; e < n; e++) used[c.idx[r * n + e]] = 0;
        /* sort the row by index (scene invariant) */
        for (size_t a = r * n + 1; a < (r + 1) * n; a++)
            for (size_t b = a; b > r * n && c.idx[b - 1] > c.idx[b]; b--) {
                uint32_t ti = c.idx[b]; c.idx[b] = c.idx[b - 1]; c.idx[b - 1] = ti;
                float tv = c.val[b]; c.val[b] = c.val[b - 1]; c.val[b - 1] = tv;
            }
    }
    c.off[rows] = rows * n;
    free(used);
    return c;
}

/* Returns the calling thread's CPU time in seconds. */
static double cpu_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Returns vertices per second of the best of three passes of plan over the rows: CPU time
 * of one thread when threads == 1, wall time otherwise. */
static double rate(const tw_eval_plan *plan, const tw_csr *v, const tw_csr *rho,
                   unsigned threads, double *out)
{
    double best = INFINITY;
    for (int pass = 0; pass < 3; pass++) {
        double cpu, wall = tw_render_wavelet(plan, v, rho, 1, threads, out, &cpu);
        double t = threads == 1 ? cpu : wall;
        if (t < best) best = t;
    }
    return (double)v->rows / best;
}

/* Baseline: per vertex reconstruct V and ρ̃ in the pixel domain of each face and sum. */
static double baseline(const tw_family *haar, const tw_light *light, const float *ltex,
                       const tw_csr *v, const tw_csr *rho, size_t rows, double *out)
{
    size_t n2 = (size_t)light->side * light->side;
    double *a = calloc(6 * n2, sizeof *a), *b = calloc(6 * n2, sizeof *b);
    double *work = malloc(tw_dwt_work_size(light->dom.level) * sizeof *work);
    double t0 = cpu_now();
    for (size_t r = 0; r < rows; r++) {
        memset(a, 0, 6 * n2 * sizeof *a);
        memset(b, 0, 6 * n2 * sizeof *b);
        for (uint64_t e = v->off[r]; e < v->off[r + 1]; e++) a[v->idx[e]] = v->val[e];
        for (uint64_t e = rho->off[r]; e < rho->off[r + 1]; e++) b[rho->idx[e]] = rho->val[e];
        double acc[3] = {0, 0, 0};
        for (unsigned f = 0; f < 6; f++) {
            tw_dwt2_reconstruct(haar, a + f * n2, light->dom.level, work);
            tw_dwt2_reconstruct(haar, b + f * n2, light->dom.level, work);
            for (size_t p = 0; p < n2; p++) {
                double w = a[f * n2 + p] * b[f * n2 + p] / (double)n2;
                for (int c = 0; c < 3; c++) acc[c] += w * ltex[3 * (f * n2 + p) + c];
            }
        }
        for (int c = 0; c < 3; c++) out[3 * r + c] = acc[c];
    }
    double secs = cpu_now() - t0;
    free(a), free(b), free(work);
    return secs;
}

/* Fills a synthetic contraction at level L whose M has used = side² rows and columns per
 * face (random values, zero pads): the coarse side × side corner of a face maps one to one,
 * every other index to a scattered row/column, so every index has a cell and the kernel's
 * work is the same as on a real M of that size.  Returns 0, or -1 when out of memory. */
static int synth_m(tw_contracted *m, unsigned L, size_t side)
{
    size_t used = side * side;
    memset(m, 0, sizeof *m);
    m->faces = 6, m->level = L, m->n2 = (size_t)1 << (2 * L);
    m->row_of = malloc(m->n2 * sizeof *m->row_of);
    m->col_of = malloc(m->n2 * sizeof *m->col_of);
    void *mem = NULL;
    if (!m->row_of || !m->col_of ||
        posix_memalign(&mem, 64, 6 * used * used * TW_M_CELL * sizeof *m->m) != 0)
        return -1;
    for (size_t b = 0; b < m->n2; b++) {
        size_t row = b >> L, col = b & (((size_t)1 << L) - 1);
        m->row_of[b] = m->col_of[b] = (int32_t)(row < side && col < side
                                                    ? row * side + col
                                                    : (row * 7 + col) % used);
    }
    m->rows = m->cols = used;
    m->m = mem;
    for (size_t e = 0; e < 6 * used * used * TW_M_CELL; e++)
        m->m[e] = e % TW_M_CELL == 3 ? 0 : 1e-3 * (double)(e % 97);
    return 0;
}

/* Returns the CPU nanoseconds per cell of M of the bilinear kernel on one thread over the
 * rows, with an M of side² rows and columns per face (its size decides which cache holds
 * it), best of three passes; *cells receives the mean cells per vertex. */
static double ns_per_cell(const tw_csr *v, const tw_csr *rho, unsigned L, size_t side,
                          double *out, double *cells)
{
    tw_contracted m;
    if (synth_m(&m, L, side) != 0) {
        tw_contracted_free(&m);
        return NAN;
    }
    uint64_t total = 0;
    for (size_t r = 0; r < v->rows; r++)
        total += tw_contracted_cells(&m, v->idx + v->off[r], v->off[r + 1] - v->off[r],
                                     rho->idx + rho->off[r], rho->off[r + 1] - rho->off[r]);
    tw_eval_plan pt = {.tensor = &m};
    double per_vertex = 1.0 / rate(&pt, v, rho, 1, out);
    tw_contracted_free(&m);
    *cells = (double)total / (double)v->rows;
    return 1e9 * per_vertex / *cells;
}

/* Returns vertices per second of the Haar merge with `kernel` over the rows (packed here;
 * see rate() for the timing), its results in out. */
static double haar_rate(const tw_haar_light *h, const tw_csr *v, const tw_csr *rho, int kernel,
                        unsigned threads, double *out)
{
    tw_haar_rows hv, hr;
    tw_haar_pack(h, v, 1, &hv, NULL);
    tw_haar_pack(h, rho, 1, &hr, NULL);
    tw_eval_plan plan = {.haar = h, .haar_v = &hv, .haar_rho = &hr, .haar_kernel = kernel};
    double r = rate(&plan, v, rho, threads, out);
    tw_haar_rows_free(&hv);
    tw_haar_rows_free(&hr);
    return r;
}

/* Returns 3·texels random RGB values in [0, 1) for domain dom (malloc'd). */
static float *random_texels(const tw_domain *dom, uint64_t *seed)
{
    size_t count = tw_domain_texels(dom);
    float *t = malloc(3 * count * sizeof *t);
    for (size_t e = 0; e < 3 * count; e++)
        t[e] = (float)((double)(th_rand_u64(seed) >> 11) / 9007199254740992.0);
    return t;
}

/* Table 1: vertex rates of both Haar kernels and the bilinear form at n = 16..256 on one and
 * on all cores, the pixel-domain baseline, and the Haar kernels' agreement with it. */
static void table_rates(const tw_family *haar, const tw_light *light, const float *ltex,
                        const tw_haar_light *h, unsigned L, size_t rows, unsigned cores,
                        uint64_t *seed)
{
    printf("%-5s %-5s | %11s %11s %11s | %11s %11s | %12s | %9s\n", "nV", "nrho", "port 1t M/s",
           "haar 1t M/s", "haar Nt M/s", "bili 1t M/s", "bili Nt M/s", "baseline k/s",
           "haar=base");
    for (size_t n = 16; n <= 256; n *= 2) {
        tw_csr v = synth(rows, n, L, seed), rho = synth(rows, n, L, seed);
        double *o1 = calloc(3 * rows, sizeof *o1), *o2 = calloc(3 * rows, sizeof *o2);
        double *op = calloc(3 * rows, sizeof *op), *ob = calloc(3 * rows, sizeof *ob);
        double rp1 = haar_rate(h, &v, &rho, TW_HAAR_PORTABLE, 1, op);
        double rh1 = haar_rate(h, &v, &rho, TW_HAAR_AUTO, 1, o1);
        double rhn = haar_rate(h, &v, &rho, TW_HAAR_AUTO, cores, o2);
        /* the bilinear kernel on a dense synthetic M over the coarse 32×32 corner of each
         * face: only its cost matters here (values are random) */
        tw_contracted m;
        double rb1 = NAN, rbn = NAN;
        if (synth_m(&m, L, 32) == 0) {
            tw_eval_plan pt = {.tensor = &m};
            rb1 = rate(&pt, &v, &rho, 1, o2), rbn = rate(&pt, &v, &rho, cores, o2);
        }
        tw_contracted_free(&m);
        size_t brows = n <= 64 ? 400 : 200;
        double tbase = baseline(haar, light, ltex, &v, &rho, brows, ob);
        double maxdiff = 0;
        for (size_t e = 0; e < 3 * brows; e++)
            maxdiff = fmax(maxdiff, fmax(fabs(ob[e] - o1[e]), fabs(ob[e] - op[e])));
        printf("%-5zu %-5zu | %11.3f %11.3f %11.3f | %11.3f %11.3f | %12.2f | %9.1e\n", n, n,
               rp1 * 1e-6, rh1 * 1e-6, rhn * 1e-6, rb1 * 1e-6, rbn * 1e-6,
               brows / tbase * 1e-3, maxdiff);
        free(o1), free(o2), free(op), free(ob);
        tw_csr_free(&v);
        tw_csr_free(&rho);
    }
    printf("(M/s = million vertex evaluations per second; port = the portable Haar kernel, "
           "haar = the one this CPU runs;\n haar=base: max |haar − baseline| over the "
           "baseline's vertices and both kernels, which must be ~1e-7 or less)\n");
}

/* Table 2: cost per unit of work — the Haar merge's per node of V ∪ ρ̃, the bilinear form's
 * per cell of M with M small enough for L1, for L2, and far beyond the caches.  The L1
 * figure is the kernel's floor: no layout of M makes a cell cheaper. */
static void table_unit_costs(const tw_haar_light *h, unsigned L, size_t rows, uint64_t *seed)
{
    printf("\ncost per unit of work, 1 thread (CPU ns): haar per node (nV + nrho), bilinear "
           "per cell of M (nV x nrho per face) with M of 6 x u x u cells\n");
    printf("%-5s | %11s | %10s | %11s %11s %11s\n", "n", "haar ns/nd", "cells/vtx",
           "u=16 (L1)", "u=64 (L2)", "u=1024 (mem)");
    for (size_t n = 16; n <= 256; n *= 2) {
        size_t r2 = n <= 64 ? rows : rows / 4;
        tw_csr v = synth(r2, n, L, seed), rho = synth(r2, n, L, seed);
        double *o = calloc(3 * r2, sizeof *o), cells = 0;
        double haar_ns = 1e9 / haar_rate(h, &v, &rho, TW_HAAR_AUTO, 1, o) / (double)(2 * n);
        double c16 = ns_per_cell(&v, &rho, L, 4, o, &cells);
        double c64 = ns_per_cell(&v, &rho, L, 8, o, &cells);
        double c1024 = ns_per_cell(&v, &rho, L, 32, o, &cells);
        printf("%-5zu | %11.2f | %10.0f | %11.3f %11.3f %11.3f\n", n, haar_ns, cells, c16, c64,
               c1024);
        free(o);
        tw_csr_free(&v);
        tw_csr_free(&rho);
    }
    printf("(the same kind of synthetic sets as above; cells/vtx = mean cells of M per "
           "vertex)\n");
}

/* Table 3: the Haar merge at L = 8, where the AVX2 kernel keeps its stack of subtree ends in
 * two vectors, against the portable kernel. */
static void table_level8(const tw_family *haar, size_t rows, uint64_t *seed)
{
    const unsigned L8 = 8;
    tw_domain dom8 = {TW_DOMAIN_CUBE, L8};
    float *ltex8 = random_texels(&dom8, seed);
    tw_light light8;
    tw_light_project(&light8, &dom8, haar, ltex8, NULL);
    tw_haar_light h8;
    tw_haar_prepare(&light8, &h8, NULL);
    printf("\nhaar merge at 6x256x256 (L = 8), 1 thread (M/s): portable, and the AVX2 kernel "
           "with its stack in two vectors\n%-5s | %11s %11s\n", "n", "portable", "avx2");
    for (size_t n = 64; n <= 1024; n *= 4) {
        tw_csr v = synth(rows, n, L8, seed), rho = synth(rows, n, L8, seed);
        double *o = calloc(3 * rows, sizeof *o);
        double rp = haar_rate(&h8, &v, &rho, TW_HAAR_PORTABLE, 1, o);
        double rh = haar_rate(&h8, &v, &rho, TW_HAAR_AUTO, 1, o);
        printf("%-5zu | %11.3f %11.3f\n", n, rp * 1e-6, rh * 1e-6);
        free(o);
        tw_csr_free(&v);
        tw_csr_free(&rho);
    }
    tw_haar_free(&h8);
    tw_light_free(&light8);
    free(ltex8);
}

int main(void)
{
    const unsigned L = 6;
    const size_t rows = 20000;
    uint64_t seed = 20261212;
    tw_family *haar = NULL;
    tw_family_create("haar", &haar, NULL);
    tw_domain dom = {TW_DOMAIN_CUBE, L};
    float *ltex = random_texels(&dom, &seed);
    tw_light light;
    tw_light_project(&light, &dom, haar, ltex, NULL);
    tw_haar_light h;
    tw_haar_prepare(&light, &h, NULL);
    unsigned cores = tw_cli_threads(0);
    printf("forward-rendering kernels, cube 6x64x64, %zu synthetic vertices, 1 and %u threads; "
           "haar kernel on this CPU: %s, bilinear kernel: %s\n", rows, cores, tw_haar_kernel(),
           tw_bilinear_kernel());
    table_rates(haar, &light, ltex, &h, L, rows, cores, &seed);
    table_unit_costs(&h, L, rows, &seed);
    table_level8(haar, rows / 4, &seed);
    tw_haar_free(&h);
    tw_light_free(&light);
    free(ltex);
    tw_family_destroy(haar);
    return 0;
}
