/* test_contract_select.c — which tensor blocks the light contraction (tw_contract_light)
 * decodes, on exact materialized db2 tensors at L = 3 written here (the generator library):
 *   - a light built by hand with the aa coefficient and level-2 dd coefficients only decodes
 *     exactly the blocks with an aa or a (2, dd) slot (the test's own rule on the stored keys;
 *     V and ρ̃ use every index, the storage is fully symmetric), measured by the container's
 *     decoded-bytes counter, and leaves out the blocks a level range 0..2 would take;
 *   - with a memory cap that forces ≥ 3 face groups, every needed block is decoded once
 *     (counter delta == the distinct blocks' decoded bytes) and M is bit-identical to the
 *     single-group contraction's. */
#include "tests/harness.h"

#include <unistd.h>

#include "solver/render/contract_internal.h"
#include "solver/render/light_internal.h"
#include "tests/render_tensor_util.h"
#include "triwave/tensor.h"

/* One row holding every domain-wide index of a cube domain at L (values 1). */
static void full_row(tw_csr *c, unsigned L)
{
    size_t n = (size_t)6 << (2 * L);
    c->rows = 1;
    c->off = malloc(2 * sizeof *c->off);
    c->idx = malloc(n * sizeof *c->idx);
    c->val = malloc(n * sizeof *c->val);
    c->off[0] = 0, c->off[1] = n;
    for (size_t i = 0; i < n; i++) c->idx[i] = (uint32_t)i, c->val[i] = 1.0f;
}

/* A cube light at L with coefficient value `face + 1 + b/64` (RGB) at every face index b
 * that keep(b) accepts, zero elsewhere. */
static void make_light(tw_light *l, unsigned L, int (*keep)(unsigned L, uint32_t b))
{
    memset(l, 0, sizeof *l);
    tw_domain_init(&l->dom, TW_DOMAIN_CUBE, L);
    l->faces = 6, l->side = 1u << L;
    size_t n2 = (size_t)l->side * l->side;
    l->count = 6 * n2;
    l->coef = calloc(3 * l->count, sizeof *l->coef);
    for (size_t x = 0; x < l->count; x++) {
        if (!keep(L, (uint32_t)(x % n2))) continue;
        for (int c = 0; c < 3; c++)
            l->coef[3 * x + c] = (double)(x / n2 + 1) + (double)(x % n2) / 64 + c;
        l->kept++;
    }
}

/* Level and 2D type of face index b. */
static void level_type(unsigned L, uint32_t b, unsigned *level, unsigned *type)
{
    uint64_t tv, tu;
    tw_basis2_decode(L, b, level, type, &tv, &tu);
}

/* The constructed light: aa and level-2 dd only. */
static int keep_aa_dd2(unsigned L, uint32_t b)
{
    unsigned lv, ty;
    level_type(L, b, &lv, &ty);
    return ty == TW_BASIS_AA || (lv == 2 && ty == TW_BASIS_DD);
}

/* A light on every index. */
static int keep_all(unsigned L, uint32_t b)
{
    (void)L, (void)b;
    return 1;
}

/* Sums decoded bytes (and counts) of the stored blocks with entries that rule accepts. */
static uint64_t blocks_bytes(tw_tensor *t, int (*rule)(const tw_tensor_block_key *k), size_t *n)
{
    uint64_t sum = 0;
    *n = 0;
    for (size_t b = 0; b < tw_tensor_block_count(t); b++) {
        tw_tensor_block_info bi;
        tw_tensor_block_info_at(t, b, &bi);
        if (!bi.entries || !rule(&bi.key)) continue;
        sum += bi.decoded_bytes;
        ++*n;
    }
    return sum;
}

/* The test's own rule: some slot is aa or (2, dd) — the light can sit in that slot. */
static int rule_pairs(const tw_tensor_block_key *k)
{
    for (int s = 0; s < 3; s++)
        if (k->type[s] == TW_BASIS_AA || (k->level[s] == 2 && k->type[s] == TW_BASIS_DD))
            return 1;
    return 0;
}

/* What a level range 0..2 with types {aa, dd} would add: some slot of type dd at level 0 or 1. */
static int rule_range(const tw_tensor_block_key *k)
{
    if (rule_pairs(k)) return 1;
    for (int s = 0; s < 3; s++)
        if (k->type[s] == TW_BASIS_DD && k->level[s] < 2) return 1;
    return 0;
}

/* The constructed light decodes exactly the blocks of its pairs, not those of their range. */
static void test_selection(tw_tensor *t, const tw_csr *v, const tw_csr *rho)
{
    tw_light l;
    make_light(&l, 3, keep_aa_dd2);
    size_t n_pairs, n_range;
    uint64_t want = blocks_bytes(t, rule_pairs, &n_pairs);
    uint64_t range = blocks_bytes(t, rule_range, &n_range);
    uint64_t c0 = tw_tensor_bytes_decompressed(t);
    tw_contracted m;
    tw_error err;
    tw_result r = tw_contract_light(t, &l, v, rho, 0, (size_t)64 << 20, &m, &err);
    uint64_t got = tw_tensor_bytes_decompressed(t) - c0;
    CHECK(r == TW_OK, "contract: %s", err.message);
    printf("light aa + (2, dd): %zu blocks, %llu decoded bytes (a level range would take %zu "
           "blocks, %llu bytes)\n", n_pairs, (unsigned long long)want, n_range,
           (unsigned long long)range);
    CHECK(got == want && m.reads.decoded_bytes == want && m.reads.blocks == n_pairs,
          "decodes exactly the aa/(2,dd) blocks: %llu bytes, want %llu (reads %llu blocks, want "
          "%zu)", (unsigned long long)got, (unsigned long long)want,
          (unsigned long long)m.reads.blocks, n_pairs);
    CHECK(n_range > n_pairs, "the levels between exist and are left out (%zu > %zu)", n_range,
          n_pairs);
    tw_contracted_free(&m);
    tw_light_free(&l);
}

/* Three face groups: each block decoded once, M as with one group. */
static void test_passes(tw_tensor *t, const tw_csr *v, const tw_csr *rho)
{
    tw_light l;
    make_light(&l, 3, keep_all);
    tw_contracted one, many;
    tw_error err;
    CHECK(tw_contract_light(t, &l, v, rho, 0, (size_t)64 << 20, &one, &err) == TW_OK,
          "single group: %s", err.message);
    size_t per_face = one.rows * one.cols * TW_M_CELL * sizeof(double);
    uint64_t c0 = tw_tensor_bytes_decompressed(t);
    /* two faces per group: 6 faces make 3 groups */
    CHECK(tw_contract_light(t, &l, v, rho, 0, 2 * per_face + 1, &many, &err) == TW_OK,
          "capped: %s", err.message);
    uint64_t got = tw_tensor_bytes_decompressed(t) - c0;
    CHECK(one.passes == 1 && many.passes >= 3, "face groups: %u uncapped, %u capped", one.passes,
          many.passes);
    CHECK(got == many.reads.decoded_bytes && many.reads.blocks == one.reads.blocks,
          "%u groups decode each of %llu blocks once: %llu bytes, distinct %llu", many.passes,
          (unsigned long long)many.reads.blocks, (unsigned long long)got,
          (unsigned long long)many.reads.decoded_bytes);
    size_t n = 6 * one.rows * one.cols * TW_M_CELL;
    CHECK(one.rows == many.rows && one.cols == many.cols &&
              memcmp(one.m, many.m, n * sizeof *one.m) == 0,
          "M of %u groups is bit-identical to one group's", many.passes);
    tw_contracted_free(&one);
    tw_contracted_free(&many);
    tw_light_free(&l);
}

int main(void)
{
    char dir[256];
    snprintf(dir, sizeof dir, "/tmp/tw_test_contract_select.%d", (int)getpid());
    mkdir(dir, 0700);
    char *path = make_tensor(dir, "db2-m.twt", "db2", 3, TW_TENSOR_MATERIALIZED);
    tw_tensor *t = NULL;
    tw_error err;
    CHECK(path && tw_tensor_open(path, NULL, &t, &err) == TW_OK, "open: %s", err.message);
    if (t) {
        tw_csr v, rho;
        full_row(&v, 3);
        full_row(&rho, 3);
        test_selection(t, &v, &rho);
        test_passes(t, &v, &rho);
        tw_csr_free(&v);
        tw_csr_free(&rho);
        tw_tensor_release(t);
    }
    if (path && !th_fail_count) unlink(path);
    free(path);
    if (!th_fail_count) rmdir(dir);
    return th_finish("test_contract_select");
}
