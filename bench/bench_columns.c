/* bench_columns.c — the cost of every column of the light's system on a baked scene: the
 * finest-level product (solver/refine/columns_fine.c), the tensor's entries (the batch walk
 * of columns.c) on a few columns, and Haar's closed form on a Haar scene, each in its own
 * process so the peak memory is its own (scripts/bench_columns.sh runs the three and the
 * exactness check).  Observations: N seeded random (vertex, view) pairs of the scene.
 * Columns are requested a face at a time (N² per request) into one reused buffer, as a
 * refinement asks for them in batches.
 *
 * Usage: bench_columns MODE SCENE [TENSOR] [--obs N] [--columns K] [--threads T]
 *          [--mem-mb M]
 *   MODE fine | entries | haar | check
 *   fine: every column through the tensor's finest-level product (refused if it cannot)
 *   entries: the first K columns of face 0 from the tensor's entries (default 4)
 *   haar: every column by the closed form (SCENE must be haar V and ρ̃; no TENSOR)
 *   check: the first K columns of face 0 both ways, the largest difference relative to
 *          the largest |M|
 * Without arguments (make bench) it says what it needs and exits 0. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>

#include "cli/cli_internal.h"
#include "solver/render/csr_internal.h"
#include "solver/refine/refine_internal.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"
#include "tests/ref_rand.h"

/* Peak resident set of the process, MB. */
static double peak_mb(void)
{
    struct rusage ru;
    return getrusage(RUSAGE_SELF, &ru) == 0 ? (double)ru.ru_maxrss / 1024.0 : 0.0;
}

/* Builds columns j[0..n) of cs in requests of at most `batch` into buf (batch·count);
 * returns the seconds, or −1 on error (printed).  With keep non-NULL the columns are copied
 * there (n·count). */
static double build(tw_colsrc *cs, const uint32_t *j, size_t n, size_t batch, size_t count,
                    double *buf, double *keep)
{
    double t0 = tw_now_seconds();
    for (size_t p = 0; p < n; p += batch) {
        size_t m = n - p < batch ? n - p : batch;
        tw_error err;
        if (tw_colsrc_columns(cs, j + p, m, buf, &err) != TW_OK) {
            fprintf(stderr, "bench_columns: %s\n", err.message);
            return -1;
        }
        if (keep) memcpy(keep + p * count, buf, m * count * sizeof *buf);
    }
    return tw_now_seconds() - t0;
}

int main(int argc, char **argv)
{
    if (argc < 3) {
        printf("bench_columns: skipped (needs a baked scene and a tensor: scripts/"
               "bench_columns.sh bakes them from ../shared/data and runs this)\n");
        return 0;
    }
    const char *mode = argv[1], *scene_path = argv[2], *tensor_path = NULL;
    long nobs = 20000, ncols = 4, threads = 2, mem_mb = 1024;
    for (int a = 3; a < argc; a++) {
        if (!strcmp(argv[a], "--obs") && a + 1 < argc) nobs = atol(argv[++a]);
        else if (!strcmp(argv[a], "--columns") && a + 1 < argc) ncols = atol(argv[++a]);
        else if (!strcmp(argv[a], "--threads") && a + 1 < argc) threads = atol(argv[++a]);
        else if (!strcmp(argv[a], "--mem-mb") && a + 1 < argc) mem_mb = atol(argv[++a]);
        else if (!tensor_path && argv[a][0] != '-') tensor_path = argv[a];
        else {
            fprintf(stderr, "bench_columns: unknown argument %s\n", argv[a]);
            return 2;
        }
    }
    int haar = !strcmp(mode, "haar");
    if ((!haar && !tensor_path) || nobs < 1 || ncols < 1 || threads < 1 ||
        (strcmp(mode, "fine") && strcmp(mode, "entries") && !haar && strcmp(mode, "check"))) {
        fprintf(stderr, "bench_columns: bad request (see the header)\n");
        return 2;
    }
    tw_error err;
    tw_scene *sc = NULL;
    tw_tensor *t = NULL;
    if (tw_scene_open(scene_path, &sc, &err) != TW_OK ||
        (tensor_path && tw_tensor_open(tensor_path, NULL, &t, &err) != TW_OK)) {
        fprintf(stderr, "bench_columns: %s\n", err.message);
        return 1;
    }
    tw_scene_info info = {.size = sizeof info};
    if (tw_scene_get_info(sc, &info) != TW_OK) {
        fprintf(stderr, "bench_columns: %s: no scene info\n", scene_path);
        return 1;
    }
    unsigned views = tw_scene_view_count(sc);
    tw_csr v = {0}, *rho = calloc(views, sizeof *rho);
    const tw_csr **rp = calloc(views, sizeof *rp);
    double t0 = tw_now_seconds();
    tw_result r = tw_scene_load_all(sc, TW_SCENE_V, &v, &err);
    for (unsigned w = 0; r == TW_OK && w < views; w++) {
        r = tw_scene_load_rho_all(sc, w, &rho[w], &err);
        rp[w] = &rho[w];
    }
    if (r != TW_OK) {
        fprintf(stderr, "bench_columns: %s\n", err.message);
        return 1;
    }
    size_t verts = v.rows, nv = (size_t)v.off[verts], nr = 0;
    for (unsigned w = 0; w < views; w++) nr += (size_t)rho[w].off[verts];
    tw_obs obs = {0};
    obs.count = obs.cap = (size_t)nobs;
    obs.vertex = malloc(obs.count * sizeof *obs.vertex);
    obs.view = malloc(obs.count * sizeof *obs.view);
    obs.rgb = calloc(3 * obs.count, sizeof *obs.rgb);
    uint64_t st = 1;
    for (size_t x = 0; x < obs.count; x++) {
        obs.vertex[x] = (uint32_t)(th_rand_u64(&st) % verts);
        obs.view[x] = (uint32_t)(th_rand_u64(&st) % views);
    }
    size_t n2 = (size_t)1 << (2 * info.domain.level), total = tw_domain_texels(&info.domain);
    printf("scene %s: %zu vertices, %u views, L = %u, families %s / %s; rows: %.0f V and "
           "%.0f rho entries per vertex (loaded in %.1f s); %zu observations, %ld threads\n",
           scene_path, verts, views, info.domain.level, info.family_v, info.family_rho,
           (double)nv / verts, (double)nr / ((double)verts * views), tw_now_seconds() - t0,
           obs.count, threads);
    tw_system_desc d = {.dom = info.domain, .v = &v, .rho = rp, .views = views, .obs = &obs,
                        .tensor = t, .cap_bytes = (size_t)mem_mb << 20,
                        .threads = (unsigned)threads,
                        .path = !strcmp(mode, "fine") ? TW_COLS_FINE : TW_COLS_ENTRIES};
    double base_mb = peak_mb();
    tw_colsrc *cs = NULL, *cs2 = NULL;
    t0 = tw_now_seconds();
    if (tw_colsrc_create(&d, &cs, &err) != TW_OK) {
        fprintf(stderr, "bench_columns: %s\n", err.message);
        return 1;
    }
    double t_create = tw_now_seconds() - t0;
    size_t n = (!strcmp(mode, "fine") || haar) ? total : (size_t)ncols;
    if (n > total) n = total;
    uint32_t *j = malloc(n * sizeof *j);
    for (size_t p = 0; p < n; p++) j[p] = (uint32_t)p;
    size_t batch = n < n2 ? n : n2;
    double *buf = malloc(batch * obs.count * sizeof *buf);
    int rc = 0;
    if (!strcmp(mode, "check")) {
        d.path = TW_COLS_FINE;
        if (tw_colsrc_create(&d, &cs2, &err) != TW_OK) {
            fprintf(stderr, "bench_columns: %s\n", err.message);
            return 1;
        }
        double *a = malloc(n * obs.count * sizeof *a), *b = malloc(n * obs.count * sizeof *b);
        double ta = build(cs, j, n, batch, obs.count, buf, a);
        double tb = build(cs2, j, n, batch, obs.count, buf, b);
        double big = 0, worst = 0;
        for (size_t e = 0; e < n * obs.count; e++) {
            big = fmax(big, fabs(a[e]));
            worst = fmax(worst, fabs(a[e] - b[e]));
        }
        printf("check: %zu columns, entries %.2f s, finest-level product %.2f s (all its rows); "
               "max |diff| %.3g of max |M| %.3g (relative %.2e)\n", n, ta, tb, worst, big,
               big > 0 ? worst / big : 0.0);
        rc = ta < 0 || tb < 0 || !(worst <= 1e-9 * big);
        free(a), free(b);
    } else {
        double secs = build(cs, j, n, batch, obs.count, buf, NULL);
        tw_colsrc_stats cst;
        tw_colsrc_get_stats(cs, &cst);
        printf("%s: %s\n", mode, tw_colsrc_path(cs));
        printf("%s: %zu columns in %.2f s (%.4f s per column; create %.2f s), peak RSS %.0f MB "
               "(%.0f MB before the columns; one request buffer %.0f MB)\n", mode, n, secs,
               secs / (double)n, t_create, peak_mb(), base_mb,
               (double)batch * obs.count * 8 / 1048576.0);
        if (!strcmp(mode, "entries"))
            printf("entries: all %zu columns at this rate: %.0f s\n", total,
                   secs / (double)n * (double)total);
        rc = secs < 0;
    }
    free(buf), free(j);
    tw_colsrc_destroy(cs), tw_colsrc_destroy(cs2);
    tw_csr_free(&v);
    for (unsigned w = 0; w < views; w++) tw_csr_free(&rho[w]);
    free(rho), free(rp);
    free(obs.vertex), free(obs.view), free(obs.rgb);
    tw_tensor_release(t);
    tw_scene_release(sc);
    return rc;
}
