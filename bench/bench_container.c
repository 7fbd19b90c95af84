/* bench_container.c — container benchmarks (numbers for docs/RESULTS.md §Container):
 *   1. open time of a 1 MB and a 1 GB file with the same table (sparse file, deleted after):
 *      the ratio should be ~1 because open reads header, metadata and table only;
 *   2. per-block decode throughput of tw_container_block_read (checksum + zstd + unshuffle /
 *      undelta) against plain ZSTD_decompressDCtx of the very same frames, same run;
 *   3. compression of our tensor layout (delta-coded local keys, shuffled values, zstd 3)
 *      against plain zstd 3 of the raw arrays (3×u32 indices + values), on tensors written
 *      through the tensor writer: synthetic decaying values at sorted random index sets,
 *      and real twgen output when $B/twgen can make tensors. */
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>
#include <zstd.h>

#include "format/container/container_internal.h"
#include "triwave/container.h"
#include "triwave/tensor.h"

/* Returns monotonic seconds. */
static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Orders doubles. */
static int dcmp(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

/* Builds a valid sparse container of nblocks raw u8 blocks of bsize zero bytes each. */
static int make_sparse(const char *path, size_t nblocks, uint64_t bsize)
{
    uint64_t pos = 128, hz;
    uint8_t *zeros = calloc(1, (size_t)bsize);
    if (!zeros) return -1;
    hz = tw_hash64(zeros, (size_t)bsize);
    free(zeros);
    uint8_t *toc = calloc(nblocks, 64);
    for (size_t i = 0; i < nblocks; i++) {
        uint8_t *e = toc + 64 * i;
        tw_put16(e, 0x1000);
        e[2] = TW_ELEM_U8;
        tw_put64(e + 8, i);
        tw_put64(e + 16, pos);
        tw_put64(e + 24, bsize);
        tw_put64(e + 32, bsize);
        tw_put64(e + 40, hz);
        pos = tw_align64(pos + bsize);
    }
    uint8_t meta[8] = {0};
    uint64_t meta_off = pos, toc_off = tw_align64(meta_off + 8), size = toc_off + 64 * nblocks;
    uint8_t h[128] = {0};
    memcpy(h, TW_CT_MAGIC, 8);
    tw_put16(h + 8, 1);
    tw_put32(h + 12, 128);
    tw_put32(h + 16, 99);
    tw_put32(h + 28, 64);
    tw_put64(h + 32, size);
    tw_put64(h + 40, nblocks);
    tw_put64(h + 48, toc_off);
    tw_put64(h + 56, meta_off);
    tw_put64(h + 64, 8);
    tw_put64(h + 72, tw_hash64(toc, 64 * nblocks));
    tw_put64(h + 80, tw_hash64(meta, 8));
    tw_put64(h + 120, tw_hash64(h, 120));
    int fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    int ok = fd >= 0 && pwrite(fd, h, 128, 0) == 128 && pwrite(fd, meta, 8, (off_t)meta_off) == 8 &&
             pwrite(fd, toc, 64 * nblocks, (off_t)toc_off) == (ssize_t)(64 * nblocks) &&
             ftruncate(fd, (off_t)size) == 0;
    if (fd >= 0) close(fd);
    free(toc);
    return ok ? 0 : -1;
}

/* Returns the median time of `reps` open+release calls of path, in microseconds. */
static double time_open(const char *path, int reps)
{
    double *t = malloc((size_t)reps * sizeof *t);
    for (int r = 0; r < reps; r++) {
        double t0 = now();
        tw_container *c;
        tw_error e;
        if (tw_container_open(path, NULL, &c, &e) != TW_OK) {
            fprintf(stderr, "open %s: %s\n", path, e.message);
            free(t);
            return -1;
        }
        tw_container_release(c);
        t[r] = (now() - t0) * 1e6;
    }
    qsort(t, (size_t)reps, sizeof *t, dcmp);
    double m = t[reps / 2];
    free(t);
    return m;
}

/* Benchmark 1: open cost against file size. */
static void bench_open(const char *dir)
{
    char small[600], big[600];
    snprintf(small, sizeof small, "%s/open_1MB.tw", dir);
    snprintf(big, sizeof big, "%s/open_1GB.tw", dir);
    const size_t nb = 1024;
    if (make_sparse(small, nb, 1024) || make_sparse(big, nb, 1u << 20)) {
        printf("open: could not create the sparse files in %s\n", dir);
        return;
    }
    tw_container *c;
    tw_error e;
    int ok = tw_container_open(big, NULL, &c, &e) == TW_OK && tw_container_verify(c, &e) == TW_OK;
    if (ok) tw_container_release(c);
    double ts = time_open(small, 301), tb = time_open(big, 301);
    printf("\n## open time (median of 301, %zu blocks each; 1 GB file %s)\n", nb,
           ok ? "verified valid" : "INVALID");
    printf("| file | size | open µs |\n|---|---|---|\n");
    printf("| open_1MB.tw | %.2f MB | %.1f |\n", (nb * 1024 + 128 + 64 * nb) / 1e6, ts);
    printf("| open_1GB.tw | %.2f GB | %.1f |\n", (nb * (double)(1u << 20)) / 1e9, tb);
    printf("ratio 1GB/1MB = %.2f\n", tb / ts);
    unlink(small);
    unlink(big);
}

/* Synthetic tensor entries in one (dd5, dd5, dd5) block of L = 6: sorted canonical local keys
 * with random gaps and values decaying like |C| ~ 10^(-4u). */
static size_t synth_block(uint32_t *idx, double *val, size_t n, uint64_t seed)
{
    uint64_t s = seed, lk = 0;
    size_t m = 0;
    while (m < n) {
        s = s * 6364136223846793005ull + 1442695040888963407ull;
        lk += 1 + (s >> 33) % 24;
        uint32_t a = (uint32_t)(lk >> 20), b = (uint32_t)(lk >> 10 & 1023), c = (uint32_t)(lk & 1023);
        if (a >= 1024) break;
        uint32_t x[3] = {(32 + a / 32) * 64 + 32 + a % 32, (32 + b / 32) * 64 + 32 + b % 32,
                         (32 + c / 32) * 64 + 32 + c % 32};
        if (!(x[0] <= x[1] && x[1] <= x[2])) continue;
        memcpy(idx + 3 * m, x, sizeof x);
        double u = (double)(s >> 11) * 0x1p-53;
        val[m] = ((s >> 7) & 1 ? 1 : -1) * pow(10.0, -4.0 * u) * 0.3;
        m++;
    }
    return m;
}

/* Writes a tensor file with the synthetic block; returns entries or 0. */
static size_t write_synth(const char *path, tw_precision prec, size_t n)
{
    tw_family *f;
    tw_error e;
    tw_family_create("coif2", &f, &e);
    tw_tensor_write_options o = {sizeof o, {f, f, f}, 6, 1e-6, TW_TENSOR_MATERIALIZED, prec, 2,
                                 NULL, 0, 1, NULL};
    uint32_t *idx = malloc(n * 12);
    double *val = malloc(n * 8);
    n = synth_block(idx, val, n, 12345);
    tw_tensor_writer *w;
    tw_tensor_block_key k = {2, {3, 3, 3}, {5, 5, 5}};
    int ok = tw_tensor_writer_create(path, &o, &w, &e) == TW_OK &&
             tw_tensor_writer_add_block(w, &k, n, idx, val, NULL, &e) == TW_OK &&
             tw_tensor_writer_finish(w, &e) == TW_OK;
    if (!ok) fprintf(stderr, "write_synth: %s\n", e.message);
    tw_tensor_writer_destroy(w);
    tw_family_destroy(f);
    free(idx);
    free(val);
    return ok ? n : 0;
}

/* Benchmark 2: decode throughput of every zstd block of a file vs plain ZSTD. */
static void bench_decode(const char *path, const char *label)
{
    tw_container *c, *cn;
    tw_error e;
    tw_container_open_options nh = {sizeof nh, 1};
    if (tw_container_open(path, NULL, &c, &e) || tw_container_open(path, &nh, &cn, &e)) {
        printf("decode: %s\n", e.message);
        return;
    }
    size_t n = tw_container_block_count(c);
    size_t maxdec = 0;
    for (size_t i = 0; i < n; i++) {
        tw_container_block_info b;
        tw_container_block_info_at(c, i, &b);
        if (b.decoded_size > maxdec) maxdec = (size_t)b.decoded_size;
    }
    uint8_t *dst = malloc(maxdec), *raw = malloc(maxdec);
    memset(dst, 1, maxdec);
    memset(raw, 1, maxdec);
    ZSTD_DCtx *dctx = ZSTD_createDCtx();
    /* the map of the file for the baseline: read the same stored frames */
    FILE *fp = fopen(path, "rb");
    fseek(fp, 0, SEEK_END);
    long fsz = ftell(fp);
    fseek(fp, 0, SEEK_SET);
    uint8_t *file = malloc((size_t)fsz);
    if (fread(file, 1, (size_t)fsz, fp) != (size_t)fsz) fsz = 0;
    fclose(fp);
    printf("\n## decode throughput, %s (best of 5; MB/s of decoded bytes)\n", label);
    printf("| stream | filter | decoded MB | ratio | plain ZSTD | ours | ours, no hash | ours/plain |\n");
    printf("|---|---|---|---|---|---|---|---|\n");
    double tot_plain = 0, tot_ours = 0, tot_nh = 0, tot_bytes = 0;
    double fp_plain[3] = {0}, fp_ours[3] = {0}, fp_bytes[3] = {0};
    int shown = 0, streams = 0, fp_n[3] = {0};
    for (size_t i = 0; i < n; i++) {
        tw_container_block_info b;
        tw_container_block_info_at(c, i, &b);
        if (b.codec != TW_CODEC_ZSTD || b.decoded_size < (1u << 16)) continue;
        double bp = 1e9, bo = 1e9, bn = 1e9;
        for (int r = 0; r < 5; r++) {
            double t0 = now();
            size_t got = ZSTD_decompressDCtx(dctx, raw, maxdec, file + b.offset, (size_t)b.stored_size);
            double t1 = now();
            if (ZSTD_isError(got)) break;
            tw_container_block_read(c, i, dst, maxdec, &e);
            double t2 = now();
            tw_container_block_read(cn, i, dst, maxdec, &e);
            double t3 = now();
            bp = fmin(bp, t1 - t0), bo = fmin(bo, t2 - t1), bn = fmin(bn, t3 - t2);
        }
        double mb = (double)b.decoded_size / 1e6;
        if ((b.kind == 0x0102 || b.kind == 0x0103) && shown++ < 6)
            printf("| %s %s | %s | %.2f | %.2f | %.0f | %.0f | %.0f | %.0f%% |\n",
                   b.kind == 0x0102 ? "keys" : "values", tw_elem_type_name(b.elem),
                   b.filter == TW_FILTER_SHUFFLE ? "shuffle" : b.filter == TW_FILTER_DELTA_SHUFFLE ? "delta+shuffle" : "none",
                   mb, (double)b.decoded_size / (double)b.stored_size, mb / bp, mb / bo, mb / bn,
                   100 * bp / bo);
        tot_plain += bp, tot_ours += bo, tot_nh += bn, tot_bytes += mb;
        unsigned f = b.filter < 3 ? (unsigned)b.filter : 0;
        fp_plain[f] += bp, fp_ours[f] += bo, fp_bytes[f] += mb, fp_n[f]++;
        streams++;
    }
    if (shown < streams) printf("| ... %d more streams | | | | | | | |\n", streams - shown);
    if (tot_bytes > 0)
        printf("all %d streams (%.1f MB): plain %.0f MB/s, ours %.0f MB/s (%.0f%%), ours without hash %.0f MB/s (%.0f%%)\n",
               streams, tot_bytes, tot_bytes / tot_plain, tot_bytes / tot_ours, 100 * tot_plain / tot_ours,
               tot_bytes / tot_nh, 100 * tot_plain / tot_nh);
    static const char *fname[3] = {"none", "shuffle", "delta+shuffle"};
    for (int f = 0; f < 3; f++)
        if (fp_n[f])
            printf("  filter %s: %d streams, %.1f MB, plain %.0f MB/s, ours %.0f MB/s (%.0f%%)\n",
                   fname[f], fp_n[f], fp_bytes[f], fp_bytes[f] / fp_plain[f],
                   fp_bytes[f] / fp_ours[f], 100 * fp_plain[f] / fp_ours[f]);
    free(dst), free(raw), free(file);
    ZSTD_freeDCtx(dctx);
    tw_container_release(c);
    tw_container_release(cn);
}

/* Collects entries for the plain-zstd baseline. */
typedef struct plain {
    uint32_t *idx;   /* 3 indices per entry */
    uint8_t *val;    /* values as stored precision */
    size_t n, cap;   /* entries, capacity */
    int f32;         /* 1: float values */
} plain;

/* foreach callback: appends an entry. */
static int plain_add(void *u, uint32_t i, uint32_t j, uint32_t k, double v)
{
    plain *p = u;
    if (p->n == p->cap) {
        p->cap = p->cap ? 2 * p->cap : 1 << 16;
        p->idx = realloc(p->idx, p->cap * 12);
        p->val = realloc(p->val, p->cap * 8);
    }
    p->idx[3 * p->n] = i, p->idx[3 * p->n + 1] = j, p->idx[3 * p->n + 2] = k;
    if (p->f32) {
        float f = (float)v;
        memcpy(p->val + 4 * p->n, &f, 4);
    } else {
        memcpy(p->val + 8 * p->n, &v, 8);
    }
    p->n++;
    return 0;
}

/* Returns the zstd-3 size of n bytes. */
static size_t zsize(const void *src, size_t n)
{
    size_t bound = ZSTD_compressBound(n);
    void *dst = malloc(bound);
    size_t r = ZSTD_compress(dst, bound, src, n, 3);
    free(dst);
    return ZSTD_isError(r) ? n : r;
}

/* Benchmark 3: our stored size against plain zstd of the raw canonical arrays. */
static void bench_ratio(const char *path, const char *label)
{
    tw_tensor *t;
    tw_error e;
    if (tw_tensor_open(path, NULL, &t, &e) != TW_OK) {
        printf("ratio %s: %s\n", label, e.message);
        return;
    }
    plain p = {NULL, NULL, 0, 0, tw_tensor_get_precision(t) == TW_PRECISION_F32};
    int separable = tw_tensor_get_form(t) == TW_TENSOR_SEPARABLE;
    uint64_t stored = 0, entries = 0;
    for (size_t b = 0; b < tw_tensor_block_count(t); b++) {
        tw_tensor_block_info bi;
        tw_tensor_block_data d;
        tw_tensor_block_info_at(t, b, &bi);
        stored += bi.stored_bytes;
        entries += bi.entries;
        if (tw_tensor_block_load(t, b, &d, &e) != TW_OK) continue;
        for (size_t q = 0; q < d.n; q++)
            plain_add(&p, d.idx[3 * q], d.idx[3 * q + 1], d.idx[3 * q + 2], d.value[q]);
        tw_tensor_block_data_free(&d);
    }
    size_t vs = p.f32 ? 4 : 8;
    size_t zi = zsize(p.idx, p.n * 12), zv = zsize(p.val, p.n * vs);
    printf("| %s | %s %s | %llu | %.3f | %.3f | %.3f | %.2f× |\n", label,
           separable ? "1D" : "2D", p.f32 ? "f32" : "f64", (unsigned long long)entries,
           (double)(12 + vs), (double)(zi + zv) / (double)p.n, (double)stored / (double)entries,
           (double)(zi + zv) / (double)stored);
    free(p.idx);
    free(p.val);
    tw_tensor_release(t);
}

/* Generates a coif2 tensor with twgen `args` in tdir, runs the decode benchmark on it under
 * `label`, and deletes it; prints nothing when twgen cannot make it. */
static void decode_generated(const char *tdir, const char *root, const char *b,
                             const char *args, const char *label)
{
    char path[700], cmd[2000];
    snprintf(path, sizeof path, "%s/generated.tw", tdir);
    snprintf(cmd, sizeof cmd, "%s/%s/twgen tensor --family coif2 %s --threads 2 -q -o %s "
             "2>/dev/null", root, b, args, path);
    if (system(cmd) == 0) bench_decode(path, label);
    unlink(path);
}

/* Benchmark 4: the unshuffle kernels alone (scalar, SSE2/AVX2, AVX-512) on one 4-byte stream
 * of n elements in L2, GB/s of output; the same-run baseline is memcpy of the same bytes. */
static void bench_kernels(size_t n)
{
    uint8_t *src = malloc(4 * n), *dst = malloc(4 * n);
    for (size_t i = 0; i < 4 * n; i++) src[i] = (uint8_t)(i * 2654435761u >> 13);
    memset(dst, 0, 4 * n);
    int reps = (int)(4e8 / (4.0 * (double)n)) + 1;
    printf("\n## unshuffle kernels alone, %zu u32 elements (%.0f KiB), best of 7, GB/s of output\n",
           n, 4.0 * (double)n / 1024);
    printf("| kernel | unshuffle | unshuffle + running sum | memcpy (same run) |\n|---|---|---|---|\n");
    static const char *names[] = {"widest (AVX-512 VBMI if the CPU has it)", "scalar", "SSE2/AVX2"};
    const int order[] = {1, 2, 0};
    for (int k = 0; k < 3; k++) {
        if (order[k] == 0 && !tw_have_avx512vbmi()) continue;
        tw_shuffle_set_kernel(order[k]);
        double best[3] = {1e9, 1e9, 1e9};
        for (int r = 0; r < 7; r++) {
            double t0 = now();
            for (int j = 0; j < reps; j++) tw_unshuffle(dst, src, n, 4);
            double t1 = now();
            for (int j = 0; j < reps; j++) tw_unshuffle_undelta(dst, src, n, 4);
            double t2 = now();
            for (int j = 0; j < reps; j++) memcpy(dst + (j & 1), src, 4 * n - 1);
            double t3 = now();
            best[0] = fmin(best[0], t1 - t0), best[1] = fmin(best[1], t2 - t1);
            best[2] = fmin(best[2], t3 - t2);
        }
        double gb = 4.0 * (double)n * reps / 1e9;
        printf("| %s | %.1f | %.1f | %.1f |\n", names[order[k]], gb / best[0], gb / best[1],
               gb / best[2]);
    }
    tw_shuffle_set_kernel(0);
    free(src), free(dst);
}

int main(void)
{
    const char *dir = getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp";
    char tdir[512];
    snprintf(tdir, sizeof tdir, "%s/tw_bench_container_XXXXXX", dir);
    if (!mkdtemp(tdir)) return 1;
    printf("# bench_container (zstd %s)\n", ZSTD_versionString());
    bench_open(tdir);
    bench_kernels(1u << 17);
    char f32[600], f64[600];
    snprintf(f32, sizeof f32, "%s/synth_f32.tw", tdir);
    snprintf(f64, sizeof f64, "%s/synth_f64.tw", tdir);
    size_t n = write_synth(f32, TW_PRECISION_F32, 4000000);
    write_synth(f64, TW_PRECISION_F64, 4000000);
    printf("\nsynthetic tensor: one (dd5,dd5,dd5) block of coif2 L=6, %zu canonical entries,\n"
           "gaps 1..24 in the local key, |C| = 0.3·10^(-4u), u uniform\n", n);
    bench_decode(f32, "synthetic f32 tensor");
    printf("\n## stored bytes per entry: our layout vs plain zstd-3 of raw arrays (3×u32 + value)\n");
    printf("| tensor | form | entries | raw B/entry | plain zstd B/entry | ours B/entry | plain/ours |\n");
    printf("|---|---|---|---|---|---|---|\n");
    bench_ratio(f32, "synthetic (dd5)³");
    bench_ratio(f64, "synthetic (dd5)³");
    /* real generator output, if this build's twgen can make tensors */
    const char *b = getenv("B") ? getenv("B") : "build";
    const char *root = getenv("TW_REPO_ROOT") ? getenv("TW_REPO_ROOT") : ".";
    const char *jobs[][3] = {
        {"coif2", "--levels 5 --eps 1e-4 --materialize --precision f32", "coif2 L5 ε1e-4 materialized"},
        {"coif2", "--levels 6 --eps 1e-3 --materialize --precision f32", "coif2 L6 ε1e-3 materialized"},
        {"coif2", "--levels 6 --eps 1e-6", "coif2 L6 ε1e-6 separable"},
        {"db4", "--levels 7 --eps 1e-8", "db4 L7 ε1e-8 separable"},
    };
    for (size_t j = 0; j < sizeof jobs / sizeof jobs[0]; j++) {
        char out[700], cmd[2000];
        snprintf(out, sizeof out, "%s/real_%zu.tw", tdir, j);
        snprintf(cmd, sizeof cmd, "%s/%s/twgen tensor --family %s %s --threads 2 -q -o %s 2>/dev/null",
                 root, b, jobs[j][0], jobs[j][1], out);
        double t0 = now();
        if (system(cmd) != 0) {
            printf("| %s | (twgen tensor unavailable or failed: skipped) |\n", jobs[j][2]);
            continue;
        }
        char label[200];
        snprintf(label, sizeof label, "%s (twgen %.0f s)", jobs[j][2], now() - t0);
        bench_ratio(out, label);
        if (j != 1) unlink(out);
    }
    char keep[700];
    snprintf(keep, sizeof keep, "%s/real_1.tw", tdir);
    if (access(keep, R_OK) == 0) {
        bench_decode(keep, jobs[1][2]);
        unlink(keep);
    }
    /* the same tensor in float64 (8-byte value streams, 2 MiB per chunk), and the tensor
     * issue's headline tensor (226 M entries, 175 MB): decode only */
    decode_generated(tdir, root, b, "--levels 6 --eps 1e-3 --materialize --precision f64",
                     "coif2 L6 ε1e-3 materialized f64");
    decode_generated(tdir, root, b, "--levels 6 --eps 1e-6 --materialize --precision f32",
                     "coif2 L6 ε1e-6 materialized");
    unlink(f32);
    unlink(f64);
    rmdir(tdir);
    return 0;
}
