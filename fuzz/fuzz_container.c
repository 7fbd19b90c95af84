/* fuzz_container.c — libFuzzer harness for the container and tensor readers: every input is
 * written to a private temporary file and opened as a container and, if it says so, as a
 * tensor; every block is read, viewed and verified, metadata is queried, and tensor lookups
 * and iteration run to a capped number of entries.  Any crash, sanitizer report, leak or
 * hang is a bug (`make fuzz FUZZ_SECONDS=60`, scripts/run_fuzz.sh). */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "triwave/container.h"
#include "triwave/tensor.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static char fuzz_path[64];

/* Counts visited entries and stops after a cap so one input cannot run for long. */
static int fuzz_visit(void *user, uint32_t i, uint32_t j, uint32_t k, double v)
{
    size_t *n = user;
    (void)i, (void)j, (void)k, (void)v;
    return ++*n > 200000;
}

/* Exercises the tensor reader on an opened path. */
static void fuzz_tensor(void)
{
    tw_tensor *t;
    tw_error e;
    if (tw_tensor_open(fuzz_path, NULL, &t, &e) != TW_OK) return;
    unsigned L = tw_tensor_levels(t);
    uint32_t nf = 1u << (2 * L);
    for (uint32_t q = 0; q < 64; q++) {
        double v;
        tw_tensor_get(t, (q * 2654435761u) % nf, (q * 40503u) % nf, q % nf, &v, &e);
    }
    size_t nb = tw_tensor_block_count(t);
    for (size_t b = 0; b < nb && b < 64; b++) {
        tw_tensor_block_info bi;
        tw_tensor_block_data d;
        if (tw_tensor_block_info_at(t, b, &bi) == TW_OK && bi.entries < (1u << 22) &&
            tw_tensor_block_load(t, b, &d, &e) == TW_OK)
            tw_tensor_block_data_free(&d);
    }
    size_t n = 0;
    tw_tensor_foreach(t, NULL, TW_FOREACH_ALL, fuzz_visit, &n, &e);
    tw_tensor_verify(t, &e);
    tw_prune_stats p;
    tw_tensor_prune_totals(t, &p);
    tw_tensor_release(t);
}

/* Removes the private temporary file at exit. */
static void fuzz_cleanup(void)
{
    if (fuzz_path[0]) unlink(fuzz_path);
}

/* Opens the input as a container and touches everything; see the file comment. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (!fuzz_path[0]) {
        snprintf(fuzz_path, sizeof fuzz_path, "/tmp/tw_fuzz_%ld.tw", (long)getpid());
        atexit(fuzz_cleanup);
    }
    FILE *f = fopen(fuzz_path, "wb");
    if (!f) return 0;
    fwrite(data, 1, size, f);
    fclose(f);
    tw_container *c;
    tw_error e;
    if (tw_container_open(fuzz_path, NULL, &c, &e) != TW_OK) return 0;
    for (size_t i = 0; i < tw_container_block_count(c); i++) {
        tw_container_block_info b;
        if (tw_container_block_info_at(c, i, &b) != TW_OK || b.decoded_size > (64u << 20)) continue;
        const void *p;
        void *owned;
        if (tw_container_block_load(c, i, &p, &owned, &e) == TW_OK) free(owned);
        tw_container_block_view(c, i, &p, &e);
        size_t idx;
        tw_container_find(c, b.kind, b.key, &idx);
    }
    for (size_t i = 0; i < tw_container_meta_count(c); i++) {
        tw_meta_entry m;
        const char *s;
        if (tw_container_meta_at(c, i, &m) == TW_OK) tw_container_meta_string(c, m.key, &s, &e);
    }
    tw_container_verify(c, &e);
    int tensor = tw_container_file_kind(c) == TW_FILE_TENSOR;
    tw_container_release(c);
    if (tensor) fuzz_tensor();
    return 0;
}
