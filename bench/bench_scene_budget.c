/* bench_scene_budget.c — what a per-vertex coefficient budget (--budget-v / --budget-rho)
 * costs when the scene's rows are read, per vertex: decoding the chunks of one signal
 * (V, or ρ̃ of view 0), then cutting each row to its N largest by magnitude.  Three ways of
 * cutting are timed on the same decoded rows: tw_csr_truncate as the solver uses it (copy,
 * sort by magnitude, sort the kept by index), a selection of the N-th magnitude without a
 * full sort (what a reader could do on today's index-ordered rows), and taking the first N
 * of rows already stored by magnitude and sorting those N by index (what a magnitude-ordered
 * file would allow).  It also gives the compressed size of the index and value blocks in
 * both storage orders (zstd of the container, same hints as the scene writer), so the cost
 * of storing by magnitude is visible next to its gain.  Last, the solver's own read
 * (tw_scene_load_rows: decode and cut fused, from the head blocks of a format 1.2 file when
 * the budget fits them) and the bytes it decodes.  Scenes: the paths on the command
 * line, else a bunny bake made here (cube 6×32×32, haar V, coif2 ρ̃, keep all, heads of 64).
 * Best of three rounds of each timing (the machine is shared). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "bench_data.h"
#include "cli/cli_internal.h"
#include "io/mesh.h"
#include "precompute/scene/bake_internal.h"
#include "solver/render/csr_internal.h"
#include "triwave/container.h"
#include "triwave/scene.h"

/* A (index, value) pair while reordering. */
typedef struct entry {
    uint32_t idx;
    float val;
} entry;

/* Larger |value| first, ties lower index first (the scene's keep order). */
static int mag_cmp(const void *a, const void *b)
{
    const entry *x = a, *y = b;
    float ax = fabsf(x->val), ay = fabsf(y->val);
    if (ax != ay) return ax > ay ? -1 : 1;
    return x->idx < y->idx ? -1 : x->idx > y->idx;
}

/* Ascending index. */
static int idx_cmp(const void *a, const void *b)
{
    const entry *x = a, *y = b;
    return x->idx < y->idx ? -1 : x->idx > y->idx;
}

/* Returns a copy of c with every row ordered by mag_cmp. */
static tw_csr by_magnitude(const tw_csr *c)
{
    tw_csr m = {c->rows, malloc((c->rows + 1) * sizeof(uint64_t)), NULL, NULL};
    size_t nnz = (size_t)c->off[c->rows];
    m.idx = malloc((nnz ? nnz : 1) * sizeof *m.idx);
    m.val = malloc((nnz ? nnz : 1) * sizeof *m.val);
    entry *t = malloc((nnz ? nnz : 1) * sizeof *t);
    memcpy(m.off, c->off, (c->rows + 1) * sizeof *m.off);
    for (size_t e = 0; e < nnz; e++) t[e] = (entry){c->idx[e], c->val[e]};
    for (size_t v = 0; v < c->rows; v++)
        qsort(t + c->off[v], (size_t)(c->off[v + 1] - c->off[v]), sizeof *t, mag_cmp);
    for (size_t e = 0; e < nnz; e++) m.idx[e] = t[e].idx, m.val[e] = t[e].val;
    free(t);
    return m;
}

/* Cuts magnitude-ordered rows to their first n (n = 0: all) and sorts those by index into
 * a reused buffer; returns a checksum of the kept entries so the work is not elided. */
static double cut_ordered(const tw_csr *m, size_t n, entry *tmp)
{
    double sum = 0;
    for (size_t v = 0; v < m->rows; v++) {
        size_t a = (size_t)m->off[v], k = (size_t)(m->off[v + 1] - m->off[v]);
        if (n && k > n) k = n;
        for (size_t e = 0; e < k; e++) tmp[e] = (entry){m->idx[a + e], m->val[a + e]};
        qsort(tmp, k, sizeof *tmp, idx_cmp);
        sum += tmp[0].val * (k > 0);
    }
    return sum;
}

/* Keeps the n largest of index-ordered rows by selecting the n-th magnitude (quickselect
 * on a copy of the magnitudes, then one pass in index order keeping larger ones and the
 * lowest-index ties); returns a checksum. */
static double cut_select(const tw_csr *c, size_t n, float *mag, uint32_t *oi, float *ov)
{
    double sum = 0;
    for (size_t v = 0; v < c->rows; v++) {
        size_t a = (size_t)c->off[v], k = (size_t)(c->off[v + 1] - c->off[v]), o = 0;
        if (!n || k <= n) {
            memcpy(oi, c->idx + a, k * sizeof *oi);
            memcpy(ov, c->val + a, k * sizeof *ov);
            sum += k ? ov[0] : 0;
            continue;
        }
        for (size_t e = 0; e < k; e++) mag[e] = fabsf(c->val[a + e]);
        size_t lo = 0, hi = k - 1, want = n - 1; /* n-th largest: position n-1 descending */
        while (lo < hi) {
            float p = mag[(lo + hi) / 2];
            size_t i = lo, j = hi;
            while (i <= j) {
                while (mag[i] > p) i++;
                while (mag[j] < p) j--;
                if (i <= j) {
                    float t = mag[i];
                    mag[i] = mag[j], mag[j] = t;
                    i++;
                    if (j == 0) break;
                    j--;
                }
            }
            if (want <= j) hi = j;
            else if (want >= i) lo = i;
            else break;
        }
        float th = mag[want];
        size_t above = 0;
        for (size_t e = 0; e < k; e++) above += fabsf(c->val[a + e]) > th;
        size_t ties = n - above;
        for (size_t e = 0; e < k; e++) {
            float m = fabsf(c->val[a + e]);
            if (m > th || (m == th && ties && ties--)) oi[o] = c->idx[a + e], ov[o++] = c->val[a + e];
        }
        sum += ov[0];
    }
    return sum;
}

/* Returns the stored bytes of the index and value blocks of c in one container written to
 * tmp (chunks of `chunk` rows, the scene writer's hints). */
static uint64_t stored_bytes(const tw_csr *c, uint32_t chunk, const char *tmp)
{
    tw_container_write_options o = {.size = sizeof o, .file_kind = TW_FILE_SCENE, .threads = 2};
    tw_container_writer *w;
    tw_error e;
    if (tw_container_writer_create(tmp, &o, &w, &e) != TW_OK) return 0;
    for (size_t v = 0, ch = 0; v < c->rows; v += chunk, ch++) {
        size_t end = v + chunk < c->rows ? v + chunk : c->rows;
        uint64_t a = c->off[v], n = c->off[end] - a;
        tw_container_writer_add_block(w, 0x211, ch, TW_ELEM_U32, n, c->idx + a, TW_HINT_SORTED, &e);
        tw_container_writer_add_block(w, 0x212, ch, TW_ELEM_F32, n, c->val + a, TW_HINT_FLOAT, &e);
    }
    uint64_t total = 0;
    if (tw_container_writer_finish(w, &e) == TW_OK) {
        tw_container *r;
        if (tw_container_open(tmp, NULL, &r, &e) == TW_OK) {
            for (size_t b = 0; b < tw_container_block_count(r); b++) {
                tw_container_block_info bi;
                tw_container_block_info_at(r, b, &bi);
                total += bi.stored_size;
            }
            tw_container_release(r);
        }
    }
    tw_container_writer_destroy(w);
    unlink(tmp);
    return total;
}

/* Times decode and the three cuts for one signal of s. */
static void bench_signal(tw_scene *s, tw_scene_signal which, const char *label)
{
    tw_scene_info info = {.size = sizeof info};
    tw_scene_get_info(s, &info);
    tw_csr full = {0};
    tw_error e;
    double dec = 1e30;
    uint64_t before = tw_scene_bytes_decompressed(s), bytes = 0;
    for (int rep = 0; rep < 3; rep++) {
        tw_csr_free(&full);
        double t0 = tw_now_seconds();
        if (tw_scene_load_all(s, which, &full, &e) != TW_OK) {
            printf("load failed: %s\n", e.message);
            return;
        }
        dec = fmin(dec, tw_now_seconds() - t0);
        if (rep == 0) bytes = tw_scene_bytes_decompressed(s) - before;
    }
    size_t nv = full.rows, widest = 0, nnz = (size_t)full.off[nv];
    for (size_t v = 0; v < nv; v++)
        if (full.off[v + 1] - full.off[v] > widest) widest = (size_t)(full.off[v + 1] - full.off[v]);
    tw_csr mag = by_magnitude(&full);
    char tmp[64];
    snprintf(tmp, sizeof tmp, "/tmp/bench_scene_budget_%d.twc", (int)getpid());
    uint64_t sz_idx = stored_bytes(&full, info.chunk_vertices, tmp);
    uint64_t sz_mag = stored_bytes(&mag, info.chunk_vertices, tmp);
    printf("\n### %s: %zu vertices, mean %.0f / max %zu coefficients per row, %llu bytes "
           "decoded\n\n", label, nv, (double)nnz / (double)nv, widest, (unsigned long long)bytes);
    printf("index+value blocks stored: by index %llu bytes, by magnitude %llu bytes (x%.2f)\n\n",
           (unsigned long long)sz_idx, (unsigned long long)sz_mag,
           sz_idx ? (double)sz_mag / (double)sz_idx : 0);
    printf("head blocks: first %u entries per row (0 = none)\n\n", info.head_count);
    printf("| budget N | decode (us/vertex) | truncate now | select N-th | first N of "
           "magnitude order | tw_scene_load_rows: decode + cut (us/vertex) | its decoded "
           "bytes |\n|---|---|---|---|---|---|---|\n");
    entry *tmpe = malloc((widest ? widest : 1) * sizeof *tmpe);
    float *mg = malloc((widest ? widest : 1) * sizeof *mg), *ov = malloc((widest ? widest : 1) * 4);
    uint32_t *oi = malloc((widest ? widest : 1) * 4);
    static const size_t budgets[] = {16, 64, 256, 1024, 0};
    volatile double sink = 0;
    for (size_t b = 0; b < sizeof budgets / sizeof *budgets; b++) {
        double tt = 1e30, ts = 1e30, to = 1e30, tl = 1e30;
        uint64_t lb = 0;
        for (int rep = 0; rep < 3; rep++) {
            tw_csr cut;
            double t0 = tw_now_seconds();
            tw_csr_truncate(&full, budgets[b], &cut, &e);
            tt = fmin(tt, tw_now_seconds() - t0);
            tw_csr_free(&cut);
            t0 = tw_now_seconds();
            sink += cut_select(&full, budgets[b], mg, oi, ov);
            ts = fmin(ts, tw_now_seconds() - t0);
            t0 = tw_now_seconds();
            sink += cut_ordered(&mag, budgets[b], tmpe);
            to = fmin(to, tw_now_seconds() - t0);
            uint64_t d0 = tw_scene_bytes_decompressed(s);
            t0 = tw_now_seconds();
            if (tw_scene_load_rows(s, which, 0, 0, nv, budgets[b], &cut, &e) == TW_OK)
                tl = fmin(tl, tw_now_seconds() - t0);
            lb = tw_scene_bytes_decompressed(s) - d0;
            tw_csr_free(&cut);
        }
        double k = 1e6 / (double)nv;
        printf("| %zu%s | %.2f | %.2f | %.2f | %.2f | %.2f | %llu |\n", budgets[b],
               budgets[b] ? "" : " (all)", dec * k, tt * k, ts * k, to * k, tl * k,
               (unsigned long long)lb);
    }
    (void)sink;
    free(tmpe), free(mg), free(ov), free(oi);
    tw_csr_free(&mag);
    tw_csr_free(&full);
}

/* Bakes the bunny into path (the default scene); 0 ok. */
static int bake_bunny(const char *path)
{
    char mesh[4096];
    bench_data("meshes/stanford/bunny_probulator_2503v.obj", mesh, sizeof mesh);
    tw_mesh m;
    tw_error e;
    if (tw_mesh_load(mesh, &m, &e) != TW_OK) {
        printf("SKIP: %s\n", e.message);
        return -1;
    }
    tw_scene_info s;
    tw_scene_info_defaults(&s);
    s.domain.level = 5;
    s.rays_per_texel = 4;
    s.head_count = 64; /* twgen scene's default */
    strcpy(s.family_rho, "coif2");
    tw_brdf_parse("ggx:0.3", NULL, &s.brdf, NULL);
    s.eye[0] = 0, s.eye[1] = 0.1, s.eye[2] = 0.5, s.target[1] = 0.1;
    tw_bake *b;
    tw_bake_stats st;
    int rc = -1;
    if (tw_bake_create(&m, &s, &b, &e) == TW_OK) {
        rc = tw_bake_run(b, path, tw_cli_threads(0), 1, &st, &e) == TW_OK ? 0 : -1;
        tw_bake_destroy(b);
    }
    if (rc) printf("SKIP: bake failed: %s\n", e.message);
    tw_mesh_free(&m);
    return rc;
}

int main(int argc, char **argv)
{
    char own[64] = "";
    if (argc < 2) {
        snprintf(own, sizeof own, "/tmp/bench_scene_budget_%d.tws", (int)getpid());
        if (bake_bunny(own)) return 0;
    }
    printf("## Scene budgets: decode and cut per vertex (best of 3)\n");
    for (int i = 1; i < (own[0] ? 2 : argc); i++) {
        const char *p = own[0] ? own : argv[i];
        tw_scene *s;
        tw_error e;
        if (tw_scene_open(p, &s, &e) != TW_OK) {
            printf("SKIP %s: %s\n", p, e.message);
            continue;
        }
        char label[1200];
        snprintf(label, sizeof label, "%s V", p);
        bench_signal(s, TW_SCENE_V, label);
        snprintf(label, sizeof label, "%s rho (view 0)", p);
        bench_signal(s, TW_SCENE_RHO, label);
        tw_scene_release(s);
    }
    if (own[0]) unlink(own);
    return 0;
}
