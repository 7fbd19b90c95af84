/* test_container.c — the generic container: XXH64 against libxxhash digits, filters against
 * hand-computed bytes, round trips of every element type and encoding, determinism across
 * thread counts, metadata, borrowed views and lifetimes, the decompressed counter, concurrent
 * readers, atomic output, the checked-in golden file, an enumerated set of corrupt files,
 * every truncated prefix and every single-byte change of header, metadata and table, and
 * bounded allocation under an address-space limit.
 *
 * TW_WRITE_GOLDEN=1 rewrites tests/data/golden/container_v1.tw (only when the format version
 * changes on purpose; old golden files must keep opening). */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <dirent.h>
#include <unistd.h>

#include "format/container/container_internal.h"
#include "harness.h"
#include "triwave/container.h"


/* Writes n bytes to path; returns 0 on success. */
static int spit(const char *path, const uint8_t *b, size_t n)
{
    FILE *f = fopen(path, "wb");
    if (!f) return -1;
    int ok = fwrite(b, 1, n, f) == n;
    return fclose(f) == 0 && ok ? 0 : -1;
}

/* ---- hash and filters -------------------------------------------------------------- */

/* Compares tw_hash64 with the libxxhash digits in tests/data/hash/xxh64.txt. */
static void test_hash(void)
{
    FILE *f = fopen(th_repo("tests/data/hash/xxh64.txt"), "r");
    CHECK(f != NULL, "reference file tests/data/hash/xxh64.txt");
    if (!f) return;
    char line[256];
    int rows = 0;
    uint8_t buf[5000];
    for (size_t i = 0; i < sizeof buf; i++) buf[i] = (uint8_t)((31 * i + 7) % 256);
    while (fgets(line, sizeof line, f)) {
        if (line[0] == '#') continue;
        unsigned long n;
        unsigned long long want;
        if (sscanf(line, "%lu %llx", &n, &want) != 2) continue;
        uint64_t got = tw_hash64(buf, n);
        CHECK(got == want, "XXH64 of %lu bytes: %016llx want %016llx", n, (unsigned long long)got,
              want);
        rows++;
    }
    fclose(f);
    CHECK(rows >= 20, "reference rows %d", rows);
    /* published anchor: XXH64 of the empty input */
    CHECK(tw_hash64("", 0) == 0xEF46DB3751D8E999ull, "empty");
}

/* Checks shuffle and delta against bytes worked out by hand, and random round trips. */
static void test_filters(uint64_t *rng)
{
    const uint8_t in[8] = {1, 2, 3, 4, 5, 6, 7, 8}; /* two u32: 0x04030201, 0x08070605 */
    uint8_t out[8], back[8];
    tw_shuffle(out, in, 2, 4);
    const uint8_t want[8] = {1, 5, 2, 6, 3, 7, 4, 8};
    CHECK(memcmp(out, want, 8) == 0, "shuffle 2x4");
    tw_unshuffle(back, out, 2, 4);
    CHECK(memcmp(back, in, 8) == 0, "unshuffle 2x4");
    /* delta of u16 {10, 13, 13, 2}: {10, 3, 0, 65525}; planes lo then hi */
    const uint16_t d16[4] = {10, 13, 13, 2};
    uint8_t dd[8];
    tw_delta_shuffle(dd, (const uint8_t *)d16, 4, 2);
    const uint8_t wd[8] = {10, 3, 0, 0xf5, 0, 0, 0, 0xff};
    CHECK(memcmp(dd, wd, 8) == 0, "delta u16 bytes");
    uint16_t b16[4];
    tw_unshuffle_undelta((uint8_t *)b16, dd, 4, 2);
    CHECK(memcmp(b16, d16, 8) == 0, "undelta u16");
    for (size_t es = 2; es <= 8; es *= 2) {
        size_t n = 1000 + (size_t)(th_rand_u64(rng) % 1000);
        uint8_t *a = malloc(n * es), *s = malloc(n * es), *r = malloc(n * es);
        for (size_t i = 0; i < n * es; i++) a[i] = (uint8_t)th_rand_u64(rng);
        tw_shuffle(s, a, n, es);
        tw_unshuffle(r, s, n, es);
        CHECK(memcmp(a, r, n * es) == 0, "shuffle round trip size %zu", es);
        tw_delta_shuffle(s, a, n, es);
        tw_unshuffle_undelta(r, s, n, es);
        CHECK(memcmp(a, r, n * es) == 0, "delta round trip size %zu", es);
        free(a), free(s), free(r);
    }
}

/* The unshuffle and unshuffle+running-sum kernels (scalar, SSE2/AVX2, AVX-512) against a
 * byte-by-byte reference written here, at lengths around every vector width and tail, on
 * random bytes (so the running sums wrap modulo 2^bits). */
static void test_kernels(uint64_t *rng)
{
    static const size_t lens[] = {0, 1, 2, 15, 16, 17, 31, 32, 33, 63, 64, 65, 127, 128, 129,
                                  191, 255, 256, 257, 1000, 4103, 65549, 300007};
    static const char *names[] = {"widest", "scalar", "sse2/avx2"};
    const int caps[] = {1, 2, 0};
    printf("note: AVX-512 VBMI kernel %s on this CPU\n",
           tw_have_avx512vbmi() ? "available" : "not available");
    for (size_t li = 0; li < sizeof lens / sizeof lens[0]; li++)
        for (size_t es = 4; es <= 8; es *= 2) {
            size_t n = lens[li];
            uint8_t *src = malloc(n * es + 1), *want = malloc(n * es + 1),
                    *wsum = malloc(n * es + 1), *got = malloc(n * es + 1);
            for (size_t i = 0; i < n * es; i++) src[i] = (uint8_t)th_rand_u64(rng);
            uint64_t acc = 0, mask = es == 8 ? UINT64_MAX : 0xffffffffu;
            for (size_t i = 0; i < n; i++) {
                uint64_t v = 0;
                for (size_t b = 0; b < es; b++) {
                    want[i * es + b] = src[b * n + i];
                    v |= (uint64_t)src[b * n + i] << (8 * b);
                }
                acc = (acc + v) & mask;
                for (size_t b = 0; b < es; b++) wsum[i * es + b] = (uint8_t)(acc >> (8 * b));
            }
            for (int k = 0; k < 3; k++) {
                tw_shuffle_set_kernel(caps[k]);
                memset(got, 0xA5, n * es + 1);
                tw_unshuffle(got, src, n, es);
                CHECK(memcmp(got, want, n * es) == 0 && got[n * es] == 0xA5,
                      "unshuffle %s kernel, %zu elements of %zu bytes", names[caps[k]], n, es);
                memset(got, 0xA5, n * es + 1);
                tw_unshuffle_undelta(got, src, n, es);
                CHECK(memcmp(got, wsum, n * es) == 0 && got[n * es] == 0xA5,
                      "unshuffle+sum %s kernel, %zu elements of %zu bytes", names[caps[k]], n,
                      es);
            }
            free(src), free(want), free(wsum), free(got);
        }
    tw_shuffle_set_kernel(0);
}

/* ---- round trips -------------------------------------------------------------------- */

enum { PAT_RANDOM, PAT_SMOOTH, PAT_SORTED, PAT_ZERO, PAT_COUNT };

/* Fills n elements of type t with pattern pat (seeded by `seed`, independent of the code). */
static void fill(void *dst, tw_elem_type t, size_t n, int pat, uint64_t seed)
{
    uint64_t st = seed;
    uint64_t acc = 0;
    for (size_t i = 0; i < n; i++) {
        uint64_t r = th_rand_u64(&st);
        double x = (double)i / (double)(n ? n : 1);
        uint64_t u = pat == PAT_RANDOM ? r : pat == PAT_SMOOTH ? (uint64_t)(1000 * x * x)
                   : pat == PAT_SORTED ? (acc += r % 5) : 0;
        double f = pat == PAT_RANDOM ? (double)(r >> 11) * 0x1p-53 - 0.5
                 : pat == PAT_SMOOTH ? 1.0 / (1.0 + x) : pat == PAT_SORTED ? (double)i : 0.0;
        switch (t) {
        case TW_ELEM_U8: ((uint8_t *)dst)[i] = (uint8_t)u; break;
        case TW_ELEM_U16: ((uint16_t *)dst)[i] = (uint16_t)u; break;
        case TW_ELEM_U32: ((uint32_t *)dst)[i] = (uint32_t)u; break;
        case TW_ELEM_U64: ((uint64_t *)dst)[i] = u; break;
        case TW_ELEM_F32: ((float *)dst)[i] = (float)f; break;
        case TW_ELEM_F64: ((double *)dst)[i] = f; break;
        }
    }
}

/* Writes a file with every (type, hint, pattern) block using `threads`; returns 0 on success. */
static int write_matrix(const char *path, unsigned threads, size_t n)
{
    tw_container_write_options o = {sizeof o, TW_FILE_SCENE, threads, 0, 0, 0x80000000u};
    tw_container_writer *w;
    tw_error e;
    if (tw_container_writer_create(path, &o, &w, &e) != TW_OK) {
        fprintf(stderr, "%s\n", e.message);
        return -1;
    }
    void *buf = malloc(n * 8);
    tw_result rc = TW_OK;
    for (int t = TW_ELEM_U8; t <= TW_ELEM_F64 && rc == TW_OK; t++)
        for (int h = TW_HINT_NONE; h <= TW_HINT_RAW && rc == TW_OK; h++)
            for (int p = 0; p < PAT_COUNT && rc == TW_OK; p++) {
                fill(buf, (tw_elem_type)t, n, p, (uint64_t)(t * 100 + h * 10 + p));
                /* add in a scrambled key order: the table must come out sorted */
                uint64_t key = (uint64_t)((h * PAT_COUNT + p) * 7919 % 1000);
                rc = tw_container_writer_add_block(w, (uint16_t)(0x0200 + t), key,
                                                   (tw_elem_type)t, n, buf, (tw_hint)h, &e);
            }
    if (rc == TW_OK) rc = tw_container_writer_add_block(w, 0x0300, 0, TW_ELEM_U8, 0, NULL, TW_HINT_NONE, &e);
    if (rc == TW_OK) rc = tw_container_writer_set_string(w, "name", "matrix", &e);
    if (rc == TW_OK) rc = tw_container_writer_set_i64(w, "count", -(int64_t)n, &e);
    if (rc == TW_OK) rc = tw_container_writer_set_f64(w, "pi", 3.141592653589793, &e);
    double arr[3] = {1.5, -2.25, 1e300};
    if (rc == TW_OK) rc = tw_container_writer_set_f64_array(w, "arr", arr, 3, &e);
    if (rc == TW_OK) rc = tw_container_writer_set_bytes(w, "blob", "\0\1\2", 3, &e);
    if (rc == TW_OK) rc = tw_container_writer_set_f64_array(w, "empty", NULL, 0, &e);
    if (rc == TW_OK) rc = tw_container_writer_finish(w, &e);
    if (rc != TW_OK) fprintf(stderr, "write_matrix: %s\n", e.message);
    tw_container_writer_destroy(w);
    free(buf);
    return rc == TW_OK ? 0 : -1;
}

/* Checks every block of a matrix file against regenerated data and the expected encoding. */
static void check_matrix(const char *path, size_t n)
{
    tw_container *c;
    tw_error e;
    tw_result rc = tw_container_open(path, NULL, &c, &e);
    CHECK(rc == TW_OK, "open %s: %s", path, rc ? e.message : "");
    if (rc) return;
    CHECK(tw_container_file_kind(c) == TW_FILE_SCENE, "kind");
    CHECK(tw_container_block_count(c) == 6 * 4 * PAT_COUNT + 1, "blocks %zu",
          tw_container_block_count(c));
    void *want = malloc(n * 8), *got = malloc(n * 8);
    uint64_t expect_counter = 0;
    for (int t = TW_ELEM_U8; t <= TW_ELEM_F64; t++)
        for (int h = TW_HINT_NONE; h <= TW_HINT_RAW; h++)
            for (int p = 0; p < PAT_COUNT; p++) {
                size_t es = tw_elem_size((tw_elem_type)t);
                uint64_t key = (uint64_t)((h * PAT_COUNT + p) * 7919 % 1000);
                size_t bi;
                rc = tw_container_find(c, (uint16_t)(0x0200 + t), key, &bi);
                CHECK(rc == TW_OK, "find type %d hint %d pat %d", t, h, p);
                if (rc) continue;
                tw_container_block_info info;
                tw_container_block_info_at(c, bi, &info);
                fill(want, (tw_elem_type)t, n, p, (uint64_t)(t * 100 + h * 10 + p));
                memset(got, 0xAB, n * 8);
                rc = tw_container_block_read(c, bi, got, n * 8, &e);
                CHECK(rc == TW_OK && memcmp(want, got, n * es) == 0,
                      "round trip type %s hint %d pattern %d: %s", tw_elem_type_name(info.elem), h,
                      p, rc ? e.message : "bytes differ");
                CHECK(es == 8 || ((uint8_t *)got)[n * es] == 0xAB, "no write past the block");
                expect_counter += n * es;
                CHECK(info.offset % 64 == 0, "aligned offset");
                CHECK(info.count == n && info.decoded_size == n * es, "count");
                if (h == TW_HINT_RAW || p == PAT_RANDOM)
                    CHECK(info.codec == TW_CODEC_RAW || (p == PAT_RANDOM && t >= TW_ELEM_F32),
                          "raw expected: type %d hint %d pattern %d codec %d", t, h, p, info.codec);
                if (p == PAT_ZERO && h != TW_HINT_RAW)
                    CHECK(info.codec == TW_CODEC_ZSTD && info.stored_size < 200,
                          "zeros compress: %llu", (unsigned long long)info.stored_size);
                if (h == TW_HINT_SORTED && p == PAT_SORTED && t >= TW_ELEM_U16 && t <= TW_ELEM_U64)
                    CHECK(info.filter == TW_FILTER_DELTA_SHUFFLE, "delta chosen type %d", t);
                if (h == TW_HINT_FLOAT && p == PAT_SMOOTH && t == TW_ELEM_F64)
                    CHECK(info.filter == TW_FILTER_SHUFFLE, "shuffle chosen");
                if (info.codec == TW_CODEC_RAW) {
                    const void *view;
                    rc = tw_container_block_view(c, bi, &view, &e);
                    CHECK(rc == TW_OK && ((uintptr_t)view % 64) == 0 &&
                              memcmp(view, want, n * es) == 0, "raw view");
                    expect_counter += n * es;
                } else {
                    const void *view;
                    CHECK(tw_container_block_view(c, bi, &view, &e) == TW_ERR_UNSUPPORTED,
                          "view of compressed block refused");
                }
            }
    CHECK(tw_container_bytes_decompressed(c) == expect_counter, "counter %llu want %llu",
          (unsigned long long)tw_container_bytes_decompressed(c),
          (unsigned long long)expect_counter);
    /* metadata */
    const char *s;
    int64_t i64;
    double d;
    const double *arr;
    const void *blob;
    size_t an;
    CHECK(tw_container_meta_string(c, "name", &s, &e) == TW_OK && !strcmp(s, "matrix"), "string");
    CHECK(tw_container_meta_i64(c, "count", &i64, &e) == TW_OK && i64 == -(int64_t)n, "i64");
    CHECK(tw_container_meta_f64(c, "pi", &d, &e) == TW_OK && d == 3.141592653589793, "f64");
    CHECK(tw_container_meta_f64_array(c, "arr", &arr, &an, &e) == TW_OK && an == 3 &&
              arr[0] == 1.5 && arr[1] == -2.25 && arr[2] == 1e300, "f64 array");
    CHECK(tw_container_meta_bytes(c, "blob", &blob, &an, &e) == TW_OK && an == 3 &&
              memcmp(blob, "\0\1\2", 3) == 0, "bytes");
    CHECK(tw_container_meta_f64_array(c, "empty", &arr, &an, &e) == TW_OK && an == 0, "empty");
    CHECK(tw_container_meta_i64(c, "name", &i64, &e) == TW_ERR_CORRUPT, "type mismatch");
    CHECK(tw_container_meta_i64(c, "nope", &i64, &e) == TW_ERR_NOT_FOUND, "absent key");
    CHECK(tw_container_meta_count(c) == 6, "meta count");
    size_t bi;
    CHECK(tw_container_find(c, 0x0300, 0, &bi) == TW_OK, "empty block present");
    const void *ed;
    void *owned;
    CHECK(tw_container_block_load(c, bi, &ed, &owned, &e) == TW_OK && ed == NULL && !owned,
          "empty block load");
    CHECK(tw_container_find(c, 0x0300, 1, &bi) == TW_ERR_NOT_FOUND, "absent block");
    CHECK(tw_container_verify(c, &e) == TW_OK, "verify: %s", e.message);
    free(want);
    free(got);
    tw_container_release(c);
}

/* Round trips and determinism across thread counts. */
static void test_round_trip(void)
{
    size_t n = 3000;
    CHECK(write_matrix(th_tmp("m1.tw"), 1, n) == 0, "write threads 1");
    CHECK(write_matrix(th_tmp("m4.tw"), 4, n) == 0, "write threads 4");
    CHECK(write_matrix(th_tmp("m0.tw"), 0, n) == 0, "write threads 0");
    check_matrix(th_tmp("m1.tw"), n);
    check_matrix(th_tmp("m4.tw"), n);
    size_t a, b, z;
    uint8_t *x = th_slurp(th_tmp("m1.tw"), &a), *y = th_slurp(th_tmp("m4.tw"), &b), *q = th_slurp(th_tmp("m0.tw"), &z);
    CHECK(x && y && q && a == b && a == z && memcmp(x, y, a) == 0 && memcmp(x, q, a) == 0,
          "byte-identical output for 0, 1 and 4 threads");
    free(x), free(y), free(q);
}

/* ---- writer errors and atomicity ---------------------------------------------------- */

/* Returns the number of entries in th_tmp_dir whose name starts with prefix. */
static int count_prefix(const char *prefix)
{
    DIR *d = opendir(th_tmp_dir);
    int n = 0;
    struct dirent *de;
    while (d && (de = readdir(d)))
        if (!strncmp(de->d_name, prefix, strlen(prefix))) n++;
    if (d) closedir(d);
    return n;
}

/* Unfinished or failed writers leave nothing behind; bad calls are refused with messages. */
static void test_writer_errors(void)
{
    tw_container_write_options o = {sizeof o, TW_FILE_TENSOR, 2, 0, 0, 0};
    tw_container_writer *w;
    tw_error e;
    uint32_t data[4] = {1, 2, 3, 4};
    CHECK(tw_container_writer_create(th_tmp("abort.tw"), &o, &w, &e) == TW_OK, "create");
    CHECK(tw_container_writer_add_block(w, 1, 1, TW_ELEM_U32, 4, data, TW_HINT_NONE, &e) == TW_OK, "add");
    tw_container_writer_destroy(w);
    CHECK(count_prefix("abort.tw") == 0, "destroyed writer leaves no file or temporary");
    CHECK(tw_container_writer_create(th_tmp("dup.tw"), &o, &w, &e) == TW_OK, "create");
    tw_container_writer_add_block(w, 1, 1, TW_ELEM_U32, 4, data, TW_HINT_NONE, &e);
    tw_container_writer_add_block(w, 1, 1, TW_ELEM_U32, 4, data, TW_HINT_NONE, &e);
    CHECK(tw_container_writer_set_i64(w, "k", 1, &e) == TW_OK, "meta");
    CHECK(tw_container_writer_set_i64(w, "k", 2, &e) == TW_ERR_INVALID_ARGUMENT &&
              strstr(e.message, "'k'"), "duplicate key: %s", e.message);
    CHECK(tw_container_writer_set_i64(w, "", 2, &e) == TW_ERR_INVALID_ARGUMENT, "empty key");
    CHECK(tw_container_writer_set_i64(w, "bad\nkey", 2, &e) == TW_ERR_INVALID_ARGUMENT, "ctl key");
    CHECK(tw_container_writer_finish(w, &e) == TW_ERR_INVALID_ARGUMENT &&
              strstr(e.message, "added twice"), "duplicate block: %s", e.message);
    tw_container_writer_destroy(w);
    CHECK(count_prefix("dup.tw") == 0, "failed finish leaves nothing");
    CHECK(tw_container_writer_create(th_tmp("x.tw"), &o, &w, &e) == TW_OK, "create");
    CHECK(tw_container_writer_add_block(w, 1, 1, (tw_elem_type)9, 4, data, TW_HINT_NONE, &e) ==
              TW_ERR_INVALID_ARGUMENT, "bad elem type");
    CHECK(tw_container_writer_add_block(w, 1, 2, TW_ELEM_U64, (uint64_t)1 << 61, data,
                                        TW_HINT_NONE, &e) == TW_ERR_RANGE, "block limit: %s", e.message);
    tw_container_writer_destroy(w);
    tw_container_write_options bad = o;
    bad.flags_required = 1;
    CHECK(tw_container_writer_create(th_tmp("y.tw"), &bad, &w, &e) == TW_ERR_UNSUPPORTED, "req flag");
    CHECK(tw_container_writer_create("/nonexistent-dir/z.tw", &o, &w, &e) == TW_ERR_IO &&
              strstr(e.message, "/nonexistent-dir"), "io error names the path: %s", e.message);
}

/* ---- retain / release and concurrent readers ---------------------------------------- */

typedef struct reader_arg {
    tw_container *c;   /* shared handle */
    int id;            /* thread number */
    size_t n;          /* elements per block */
    int bad;           /* mismatches seen */
    uint64_t bytes;    /* bytes this thread decoded */
} reader_arg;

/* Reads the blocks of one residue class many times and checks them. */
static void *reader_main(void *p)
{
    reader_arg *a = p;
    double *buf = malloc(a->n * 8), *want = malloc(a->n * 8);
    for (int rep = 0; rep < 20; rep++)
        for (uint64_t k = (uint64_t)a->id; k < 32; k += 4) {
            size_t bi;
            tw_error e;
            if (tw_container_find(a->c, 7, k, &bi) != TW_OK ||
                tw_container_block_read(a->c, bi, buf, a->n * 8, &e) != TW_OK) {
                a->bad++;
                continue;
            }
            for (size_t i = 0; i < a->n; i++) want[i] = (double)(k * 1000003 + i) * 0.5;
            if (memcmp(buf, want, a->n * 8)) a->bad++;
            a->bytes += a->n * 8;
        }
    free(buf);
    free(want);
    return NULL;
}

/* Four threads on different blocks of one handle; retain keeps views alive. */
static void test_concurrency(void)
{
    size_t n = 20000;
    tw_container_write_options o = {sizeof o, TW_FILE_TENSOR, 3, 0, 0, 0};
    tw_container_writer *w;
    tw_error e;
    double *buf = malloc(n * 8);
    CHECK(tw_container_writer_create(th_tmp("conc.tw"), &o, &w, &e) == TW_OK, "create");
    for (uint64_t k = 0; k < 32; k++) {
        for (size_t i = 0; i < n; i++) buf[i] = (double)(k * 1000003 + i) * 0.5;
        tw_container_writer_add_block(w, 7, k, TW_ELEM_F64, n, buf, TW_HINT_FLOAT, &e);
    }
    tw_container_writer_add_block(w, 8, 0, TW_ELEM_F64, n, buf, TW_HINT_RAW, &e);
    CHECK(tw_container_writer_finish(w, &e) == TW_OK, "finish: %s", e.message);
    tw_container_writer_destroy(w);
    tw_container *c;
    CHECK(tw_container_open(th_tmp("conc.tw"), NULL, &c, &e) == TW_OK, "open");
    pthread_t th[4];
    reader_arg args[4];
    for (int i = 0; i < 4; i++) {
        args[i] = (reader_arg){c, i, n, 0, 0};
        pthread_create(&th[i], NULL, reader_main, &args[i]);
    }
    uint64_t total = 0;
    for (int i = 0; i < 4; i++) {
        pthread_join(th[i], NULL);
        CHECK(args[i].bad == 0, "thread %d mismatches %d", i, args[i].bad);
        total += args[i].bytes;
    }
    CHECK(total == 20ull * 32 * n * 8 && tw_container_bytes_decompressed(c) == total,
          "counter after threads %llu want %llu",
          (unsigned long long)tw_container_bytes_decompressed(c), (unsigned long long)total);
    size_t bi;
    const void *view;
    tw_container_find(c, 8, 0, &bi);
    CHECK(tw_container_block_view(c, bi, &view, &e) == TW_OK, "view");
    tw_container *c2 = tw_container_retain(c);
    tw_container_release(c);
    CHECK(memcmp(view, buf, n * 8) == 0, "view valid until the last release");
    tw_container_release(c2);
    free(buf);
}

/* ---- golden file -------------------------------------------------------------------- */

#define GOLDEN_N 200

/* Fills the golden block of element type t with its documented formula. */
static void golden_fill(void *dst, tw_elem_type t)
{
    for (size_t i = 0; i < GOLDEN_N; i++) {
        switch (t) {
        case TW_ELEM_U8: ((uint8_t *)dst)[i] = (uint8_t)(i * 7); break;
        case TW_ELEM_U16: ((uint16_t *)dst)[i] = (uint16_t)(i * i); break;
        case TW_ELEM_U32: ((uint32_t *)dst)[i] = (uint32_t)(i * 3 + (i * i) / 5); break;
        case TW_ELEM_U64: ((uint64_t *)dst)[i] = (uint64_t)i << 40 | i; break;
        case TW_ELEM_F32: ((float *)dst)[i] = 1.0f / (float)(i + 1); break;
        case TW_ELEM_F64: ((double *)dst)[i] = (double)i * 0.125 - 3.0; break;
        }
    }
}

/* Writes the golden file (kept in the repository; run once per intentional format change). */
static void golden_write(const char *path)
{
    tw_container_write_options o = {sizeof o, TW_FILE_SCENE, 1, 0, 0, 0};
    tw_container_writer *w;
    tw_error e;
    uint8_t buf[GOLDEN_N * 8];
    tw_container_writer_create(path, &o, &w, &e);
    for (int t = TW_ELEM_U8; t <= TW_ELEM_F64; t++) {
        golden_fill(buf, (tw_elem_type)t);
        tw_hint h = t == TW_ELEM_U32 || t == TW_ELEM_U64 ? TW_HINT_SORTED
                  : t >= TW_ELEM_F32 ? TW_HINT_FLOAT : t == TW_ELEM_U8 ? TW_HINT_RAW : TW_HINT_NONE;
        tw_container_writer_add_block(w, 0x0201, (uint64_t)t, (tw_elem_type)t, GOLDEN_N, buf, h, &e);
    }
    tw_container_writer_set_string(w, "golden", "container format 1.0", &e);
    tw_container_writer_set_i64(w, "n", GOLDEN_N, &e);
    if (tw_container_writer_finish(w, &e) != TW_OK) fprintf(stderr, "golden: %s\n", e.message);
    tw_container_writer_destroy(w);
}

/* The checked-in golden file must open, verify and decode to the formulas. */
static void test_golden(void)
{
    const char *path = th_repo("tests/data/golden/container_v1.tw");
    if (getenv("TW_WRITE_GOLDEN")) golden_write(path);
    tw_container *c;
    tw_error e;
    tw_result rc = tw_container_open(path, NULL, &c, &e);
    CHECK(rc == TW_OK, "golden open: %s", rc ? e.message : "");
    if (rc) return;
    CHECK(tw_container_verify(c, &e) == TW_OK, "golden verify: %s", e.message);
    int codecs[2] = {0, 0}, filters[3] = {0, 0, 0};
    for (int t = TW_ELEM_U8; t <= TW_ELEM_F64; t++) {
        uint8_t want[GOLDEN_N * 8], got[GOLDEN_N * 8];
        golden_fill(want, (tw_elem_type)t);
        size_t bi;
        tw_container_block_info info;
        CHECK(tw_container_find(c, 0x0201, (uint64_t)t, &bi) == TW_OK, "golden block %d", t);
        tw_container_block_info_at(c, bi, &info);
        codecs[info.codec]++;
        filters[info.filter]++;
        CHECK(tw_container_block_read(c, bi, got, sizeof got, &e) == TW_OK &&
                  memcmp(got, want, GOLDEN_N * tw_elem_size((tw_elem_type)t)) == 0,
              "golden block %d decodes to its formula", t);
    }
    CHECK(codecs[0] >= 1 && codecs[1] >= 3 && filters[1] >= 1 && filters[2] >= 1,
          "golden file exercises raw, zstd, shuffle and delta");
    const char *s;
    CHECK(tw_container_meta_string(c, "golden", &s, &e) == TW_OK &&
              !strcmp(s, "container format 1.0"), "golden metadata");
    tw_container_release(c);
}

/* ---- hostile input ------------------------------------------------------------------ */

/* Recomputes the table, metadata and header checksums of an image in place. */
static void rehash(uint8_t *img, size_t size)
{
    uint64_t toc = tw_get64(img + TW_CT_H_TOC_OFFSET), cnt = tw_get64(img + TW_CT_H_BLOCK_COUNT);
    uint64_t mo = tw_get64(img + TW_CT_H_META_OFFSET), ms = tw_get64(img + TW_CT_H_META_SIZE);
    if (toc <= size && cnt < size && toc + cnt * 64 <= size)
        tw_put64(img + TW_CT_H_TOC_HASH, tw_hash64(img + toc, (size_t)(cnt * 64)));
    if (mo <= size && ms <= size - mo)
        tw_put64(img + TW_CT_H_META_HASH, tw_hash64(img + mo, (size_t)ms));
    tw_put64(img + TW_CT_H_HEADER_HASH, tw_hash64(img, TW_CT_H_HEADER_HASH));
}

/* Writes img to a file and opens it; returns the open result (handle released). */
static tw_result try_open(const uint8_t *img, size_t n, tw_error *e)
{
    const char *p = th_tmp("corrupt.tw");
    spit(p, img, n);
    tw_container *c = NULL;
    memset(e, 0, sizeof *e);
    tw_result rc = tw_container_open(p, NULL, &c, e);
    if (rc == TW_OK) {
        /* a file that opens must still fail cleanly on read if a block is damaged */
        rc = tw_container_verify(c, e);
        tw_container_release(c);
    }
    return rc;
}

typedef struct corruption {
    const char *what;   /* description */
    size_t off;         /* byte offset (header-relative, or table/meta-relative by base) */
    int base;           /* 0 = header, 1 = first table entry, 2 = metadata, 3 = 2nd table entry */
    int width;          /* bytes to overwrite: 1, 2, 4, 8 */
    uint64_t value;     /* new value */
    int rehash;         /* recompute checksums so the structural check must catch it */
    tw_result want;     /* expected error */
    const char *needle; /* substring of the message */
} corruption;

/* Breaks each header, table and metadata field in turn and checks the specific error. */
static void test_corrupt_set(const uint8_t *good, size_t size)
{
    uint64_t toc = tw_get64(good + TW_CT_H_TOC_OFFSET), meta = tw_get64(good + TW_CT_H_META_OFFSET);
    const corruption set[] = {
        {"text-mode \\r\\n -> \\n", 4, 0, 2, 0x1a0a, 0, TW_ERR_CORRUPT, "bad magic"},
        {"high bit stripped", 0, 0, 1, 0x09, 0, TW_ERR_CORRUPT, "high-bit"},
        {"\\x1a lost", 6, 0, 1, 0x0a, 0, TW_ERR_CORRUPT, "magic"},
        {"not a container", 0, 0, 8, 0x2020202020202020ull, 0, TW_ERR_CORRUPT, "not a triwave"},
        {"major 2", TW_CT_H_MAJOR, 0, 2, 2, 1, TW_ERR_UNSUPPORTED, "version 2.0"},
        {"header hash", TW_CT_H_HEADER_HASH, 0, 1, 0x55, 0, TW_ERR_CORRUPT, "header checksum"},
        {"header_size", TW_CT_H_HEADER_SIZE, 0, 4, 256, 1, TW_ERR_CORRUPT, "header_size"},
        {"required flag", TW_CT_H_FLAGS_REQUIRED, 0, 4, 4, 1, TW_ERR_UNSUPPORTED, "required feature"},
        {"alignment", TW_CT_H_ALIGNMENT, 0, 4, 32, 1, TW_ERR_CORRUPT, "alignment"},
        {"reserved", TW_CT_H_RESERVED + 5, 0, 1, 1, 1, TW_ERR_CORRUPT, "reserved"},
        {"file_size", TW_CT_H_FILE_SIZE, 0, 8, 1u << 20, 1, TW_ERR_CORRUPT, "file_size"},
        {"block_count huge", TW_CT_H_BLOCK_COUNT, 0, 8, 1ull << 60, 1, TW_ERR_CORRUPT, "block_count"},
        {"block_count off by one", TW_CT_H_BLOCK_COUNT, 0, 8, 0, 1, TW_ERR_CORRUPT, "toc_offset"},
        {"toc_offset", TW_CT_H_TOC_OFFSET, 0, 8, 64, 1, TW_ERR_CORRUPT, "toc_offset"},
        {"meta_offset", TW_CT_H_META_OFFSET, 0, 8, 0, 1, TW_ERR_CORRUPT, "meta_offset"},
        {"meta_size", TW_CT_H_META_SIZE, 0, 8, ~0ull, 1, TW_ERR_CORRUPT, "meta_size"},
        {"toc hash", TW_CT_H_TOC_HASH, 0, 1, 0x77, 1, TW_ERR_CORRUPT, "table checksum"},
        {"meta hash", TW_CT_H_META_HASH, 0, 1, 0x77, 1, TW_ERR_CORRUPT, "metadata checksum"},
        {"elem type", TW_CT_T_ELEM, 1, 1, 9, 1, TW_ERR_CORRUPT, "element type"},
        {"codec", TW_CT_T_CODEC, 1, 1, 7, 1, TW_ERR_CORRUPT, "codec"},
        {"filter", TW_CT_T_FILTER, 1, 1, 9, 1, TW_ERR_CORRUPT, "filter"},
        {"entry reserved", TW_CT_T_RESERVED1 + 3, 1, 1, 1, 1, TW_ERR_CORRUPT, "reserved"},
        {"count overflow", TW_CT_T_COUNT, 1, 8, 1ull << 62, 1, TW_ERR_CORRUPT, "block limit"},
        {"count too large", TW_CT_T_COUNT, 1, 8, 1ull << 31, 1, TW_ERR_CORRUPT, "count"},
        {"offset misaligned", TW_CT_T_OFFSET, 1, 8, 130, 1, TW_ERR_CORRUPT, "64-aligned"},
        {"offset past metadata", TW_CT_T_OFFSET, 1, 8, 1ull << 40, 1, TW_ERR_CORRUPT, "64-aligned"},
        {"offset + size wraps", TW_CT_T_OFFSET, 1, 8, ~0ull - 63, 1, TW_ERR_CORRUPT, "64-aligned"},
        {"stored size", TW_CT_T_STORED, 1, 8, 1ull << 50, 1, TW_ERR_CORRUPT, "stores"},
        {"table order", TW_CT_T_KIND, 3, 2, 0, 1, TW_ERR_CORRUPT, "sorted"},
        {"block hash", TW_CT_T_HASH, 1, 1, 0x42, 1, TW_ERR_CORRUPT, "checksum"},
        {"meta count", 0, 2, 4, 70000, 1, TW_ERR_CORRUPT, "entry count"},
        {"meta reserved", 4, 2, 4, 1, 1, TW_ERR_CORRUPT, "reserved"},
        {"meta type", 8, 2, 2, 9, 1, TW_ERR_CORRUPT, "unknown type"},
        {"meta key length", 10, 2, 2, 0, 1, TW_ERR_CORRUPT, "key length"},
        {"meta value length", 16, 2, 8, 1ull << 40, 1, TW_ERR_CORRUPT, "value length"},
        {"meta key byte", 24, 2, 1, 0x01, 1, TW_ERR_CORRUPT, "printable"},
    };
    for (size_t i = 0; i < sizeof set / sizeof set[0]; i++) {
        const corruption *k = &set[i];
        uint8_t *img = malloc(size);
        memcpy(img, good, size);
        size_t at = k->off + (k->base == 1 ? toc : k->base == 2 ? meta : k->base == 3 ? toc + 64 : 0);
        for (int b = 0; b < k->width; b++) img[at + b] = (uint8_t)(k->value >> (8 * b));
        int is_sum = k->base == 0 && (k->off == TW_CT_H_TOC_HASH || k->off == TW_CT_H_META_HASH);
        if (k->rehash && is_sum) tw_put64(img + TW_CT_H_HEADER_HASH, tw_hash64(img, TW_CT_H_HEADER_HASH));
        else if (k->rehash) rehash(img, size);
        tw_error e;
        tw_result rc = try_open(img, size, &e);
        CHECK(rc == k->want && strstr(e.message, k->needle) != NULL,
              "corruption '%s': got %d '%s', want %d with '%s'", k->what, rc, e.message, k->want,
              k->needle);
        free(img);
    }
    /* things old readers must accept: an unknown optional flag and a newer minor */
    uint8_t *img = malloc(size);
    memcpy(img, good, size);
    tw_put32(img + TW_CT_H_FLAGS_OPTIONAL, 0x40);
    tw_put16(img + TW_CT_H_MINOR, 7);
    rehash(img, size);
    tw_error e;
    CHECK(try_open(img, size, &e) == TW_OK, "optional flag and minor 7 accepted: %s", e.message);
    free(img);
}

/* Every truncated prefix, and every single-byte change in header, metadata and table, fails
 * cleanly with a message; a changed block byte is caught on read by its checksum. */
static void test_truncate_and_flip(const uint8_t *good, size_t size)
{
    uint8_t *img = malloc(size);
    int quiet_prefix = 0, quiet_flip = 0, flips = 0;
    for (size_t n = 0; n < size; n++) {
        tw_error e;
        tw_result rc = try_open(good, n, &e);
        if (rc == TW_OK || e.message[0] == 0) quiet_prefix++;
    }
    CHECK(quiet_prefix == 0, "%d of %zu truncated prefixes opened or gave no message",
          quiet_prefix, size);
    uint64_t toc = tw_get64(good + TW_CT_H_TOC_OFFSET), meta = tw_get64(good + TW_CT_H_META_OFFSET);
    for (size_t at = 0; at < size; at++) {
        int covered = at < TW_CT_HEADER_SIZE || at >= meta;
        if (!covered) continue;
        for (int delta = 1; delta <= 2; delta++) {
            memcpy(img, good, size);
            img[at] = (uint8_t)(delta == 1 ? img[at] ^ 0xff : img[at] + 1);
            tw_error e;
            tw_result rc = try_open(img, size, &e);
            flips++;
            /* padding between metadata and table carries no meaning but must stay zero */
            if (rc == TW_OK || e.message[0] == 0) {
                quiet_flip++;
                fprintf(stderr, "byte %zu (toc at %llu) change %d accepted\n", at,
                        (unsigned long long)toc, delta);
            }
        }
    }
    CHECK(quiet_flip == 0, "%d of %d header/metadata/table byte changes accepted", quiet_flip, flips);
    /* block bytes: open succeeds, verify catches every change */
    int missed = 0, blocks = 0;
    for (size_t at = TW_CT_HEADER_SIZE; at < meta; at += 7) {
        memcpy(img, good, size);
        img[at] ^= 0x5a;
        tw_error e;
        if (try_open(img, size, &e) == TW_OK) missed++;
        blocks++;
    }
    CHECK(missed == 0, "%d of %d block byte changes not caught", missed, blocks);
    printf("hostile input: %zu truncated prefixes, %d header/metadata/table byte changes, %d "
           "block byte changes, all refused\n", size, flips, blocks);
    free(img);
}

/* A table entry declaring a 3 GiB zstd block is refused before anything that large is
 * allocated: run in a child allowed only 256 MiB more address space than it already has. */
static void test_bounded_allocation(const uint8_t *good, size_t size)
{
    uint64_t toc = tw_get64(good + TW_CT_H_TOC_OFFSET);
    uint8_t *img = malloc(size);
    memcpy(img, good, size);
    size_t n = (size_t)tw_get64(img + TW_CT_H_BLOCK_COUNT);
    size_t victim = n;
    for (size_t i = 0; i < n; i++)
        if (img[toc + 64 * i + TW_CT_T_CODEC] == TW_CODEC_ZSTD) { victim = i; break; }
    CHECK(victim < n, "a zstd block to inflate");
    if (victim == n) { free(img); return; }
    uint8_t *ent = img + toc + 64 * victim;
    uint64_t es = tw_elem_size((tw_elem_type)ent[TW_CT_T_ELEM]);
    tw_put64(ent + TW_CT_T_COUNT, (3ull << 30) / es);
    tw_put64(ent + TW_CT_T_HASH, tw_hash64(img + tw_get64(ent + TW_CT_T_OFFSET),
                                           (size_t)tw_get64(ent + TW_CT_T_STORED)));
    rehash(img, size);
    spit(th_tmp("huge.tw"), img, size);
    free(img);
    fflush(NULL);
    pid_t pid = fork();
    if (pid == 0) {
        /* the limit is what the process already maps (OpenBLAS reserves a lot) + 256 MiB */
        unsigned long pages = 0;
        FILE *sf = fopen("/proc/self/statm", "r");
        if (sf) {
            if (fscanf(sf, "%lu", &pages) != 1) pages = 0;
            fclose(sf);
        }
        rlim_t lim = (rlim_t)pages * (rlim_t)sysconf(_SC_PAGESIZE) + (256u << 20);
        struct rlimit rl = {lim, lim};
        setrlimit(RLIMIT_AS, &rl);
        tw_container *c;
        tw_error e;
        int code = 10;
        if (tw_container_open(th_tmp("huge.tw"), NULL, &c, &e) != TW_OK) {
            fprintf(stderr, "child open: %s\n", e.message);
        } else {
            const void *d;
            void *owned;
            size_t bi = victim;
            tw_result rc = tw_container_block_load(c, bi, &d, &owned, &e);
            code = rc == TW_ERR_CORRUPT ? 0 : rc == TW_ERR_OUT_OF_MEMORY ? 0 : 11;
            if (tw_container_verify(c, &e) == TW_OK) code = 12;
            tw_container_release(c);
        }
        _exit(code);
    }
    int st = 0;
    waitpid(pid, &st, 0);
    CHECK(WIFEXITED(st) && WEXITSTATUS(st) == 0, "inflated block refused within 256 MiB "
          "(status %d)", st);
}

/* Builds the small file the hostile-input tests mutate. */
static uint8_t *small_file(size_t *size)
{
    tw_container_write_options o = {sizeof o, TW_FILE_TENSOR, 1, 0, 0, 0};
    tw_container_writer *w;
    tw_error e;
    tw_container_writer_create(th_tmp("small.tw"), &o, &w, &e);
    uint32_t sorted[300];
    double smooth[300];
    for (int i = 0; i < 300; i++) {
        sorted[i] = (uint32_t)(i * 3 + i / 7);
        smooth[i] = 1.0 / (1.0 + i);
    }
    tw_container_writer_add_block(w, 0x0101, 0, TW_ELEM_U8, 9, "raw bytes", TW_HINT_RAW, &e);
    tw_container_writer_add_block(w, 0x0102, 5, TW_ELEM_U32, 300, sorted, TW_HINT_SORTED, &e);
    tw_container_writer_add_block(w, 0x0103, 5, TW_ELEM_F64, 300, smooth, TW_HINT_FLOAT, &e);
    tw_container_writer_set_string(w, "a.name", "small", &e);
    tw_container_writer_set_f64(w, "b.eps", 1e-6, &e);
    tw_container_writer_finish(w, &e);
    tw_container_writer_destroy(w);
    return th_slurp(th_tmp("small.tw"), size);
}

/* An empty block shares its offset with the next stored block (it occupies no bytes); the
 * layout check must accept that whatever the blocks' order in the sorted table, e.g. the
 * empty block (kind 3) after a data block (kind 2) written later at the same offset. */
static void test_empty_block_layout(void)
{
    tw_container_write_options o = {sizeof o, TW_FILE_SCENE, 2, 0, 0, 0};
    tw_container_writer *w;
    tw_error e;
    uint32_t data[16] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16};
    const char *path = th_tmp("empty_mid.tw");
    CHECK(tw_container_writer_create(path, &o, &w, &e) == TW_OK, "create: %s", e.message);
    tw_result rc = tw_container_writer_add_block(w, 1, 0, TW_ELEM_U32, 16, data, TW_HINT_RAW, &e);
    if (rc == TW_OK) rc = tw_container_writer_add_block(w, 3, 0, TW_ELEM_U32, 0, NULL, TW_HINT_NONE, &e);
    if (rc == TW_OK) rc = tw_container_writer_add_block(w, 2, 0, TW_ELEM_U32, 16, data, TW_HINT_RAW, &e);
    if (rc == TW_OK) rc = tw_container_writer_finish(w, &e);
    tw_container_writer_destroy(w);
    CHECK(rc == TW_OK, "write: %s", e.message);
    tw_container *c;
    if (tw_container_open(path, NULL, &c, &e) != TW_OK) {
        CHECK(0, "open: %s", e.message);
        return;
    }
    tw_container_block_info b2, b3;
    size_t i2, i3;
    CHECK(tw_container_find(c, 2, 0, &i2) == TW_OK && tw_container_find(c, 3, 0, &i3) == TW_OK,
          "find");
    tw_container_block_info_at(c, i2, &b2);
    tw_container_block_info_at(c, i3, &b3);
    CHECK(b3.stored_size == 0 && b3.offset == b2.offset && i3 > i2,
          "the case under test: empty block %zu at %llu, data block %zu at %llu", i3,
          (unsigned long long)b3.offset, i2, (unsigned long long)b2.offset);
    CHECK(tw_container_verify(c, &e) == TW_OK, "verify with an empty block mid-file: %s",
          e.message);
    tw_container_release(c);
}

int main(void)
{
    uint64_t rng = th_seed();
    if (!th_tmp_init("tw_container")) return 1;
    test_hash();
    test_filters(&rng);
    test_kernels(&rng);
    test_round_trip();
    test_writer_errors();
    test_empty_block_layout();
    test_concurrency();
    test_golden();
    size_t size;
    uint8_t *good = small_file(&size);
    CHECK(good && size > 400, "small file %zu bytes", size);
    if (good) {
        tw_error e;
        CHECK(try_open(good, size, &e) == TW_OK, "small file opens: %s", e.message);
        test_corrupt_set(good, size);
        test_truncate_and_flip(good, size);
        test_bounded_allocation(good, size);
    }
    free(good);
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf %s", th_tmp_dir);
    if (system(cmd) != 0) printf("note: could not remove %s\n", th_tmp_dir);
    return th_finish("test_container");
}
