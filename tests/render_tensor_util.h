/* render_tensor_util.h — for the render tests: writes exact tensor files with the generator
 * library (precompute/tensor) and the tensor writer, so the tests do not depend on a CLI.
 * Include after tests/harness.h. */
#ifndef TW_TESTS_RENDER_TENSOR_UTIL_H
#define TW_TESTS_RENDER_TENSOR_UTIL_H

#include "precompute/tensor/generate_internal.h"
#include "solver/render/contract_internal.h"
#include "solver/render/csr_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/family.h"
#include "triwave/tensor.h"

/* The generator's sink: hands each block to the tensor writer. */
static tw_result writer_sink(void *user, const tw_tensor_block_key *key, size_t n,
                             const uint32_t *idx, const double *value,
                             const tw_prune_stats *stats, tw_error *err)
{
    return tw_tensor_writer_add_block(user, key, n, idx, value, stats, err);
}

/* Writes the exact (ε = 0, float64) tensor of families "F1,F2,F3" (or one name) at level L
 * in the given form to dir/name with the generator library; returns the malloc'd path. */
static char *make_tensor(const char *dir, const char *name, const char *families, unsigned L,
                         tw_tensor_form form)
{
    char *out = malloc(512), buf[128];
    snprintf(out, 512, "%s/%s", dir, name);
    snprintf(buf, sizeof buf, "%s", families);
    const char *names[3];
    char *save = NULL, *tok = strtok_r(buf, ",", &save);
    for (int s = 0; s < 3; s++) {
        names[s] = tok;
        char *nx = strtok_r(NULL, ",", &save);
        if (nx) tok = nx;
    }
    tw_family *fam[3] = {NULL, NULL, NULL};
    tw_mask mask[3];
    for (int s = 0; s < 3; s++) {
        CHECK(tw_family_create(names[s], &fam[s], NULL) == TW_OK, "family %s", names[s]);
        mask[s].h = tw_family_rec_lo(fam[s]);
        mask[s].n = tw_family_length(fam[s]);
    }
    tw_tensor_write_options opt;
    memset(&opt, 0, sizeof opt);
    opt.size = sizeof opt;
    for (int s = 0; s < 3; s++) opt.family[s] = fam[s];
    opt.levels = L;
    opt.eps = 0;
    opt.form = form;
    opt.precision = TW_PRECISION_F64;
    opt.threads = 1;
    opt.shard_count = 1;
    /* the generator computes mixed triples at the centroid placement, as twgen records */
    if (!tw_family_equal(fam[0], fam[1]) || !tw_family_equal(fam[1], fam[2])) opt.placement = "centroid";
    tw_tensor_writer *w = NULL;
    tw_error err;
    tw_result r = tw_tensor_writer_create(out, &opt, &w, &err);
    if (r == TW_OK) {
        tw_gen_job job;
        memset(&job, 0, sizeof job);
        for (int s = 0; s < 3; s++) job.mask[s] = mask[s];
        job.levels = L;
        job.eps = 0;
        job.form = form;
        job.threads = 1;
        job.shard_index = 0;
        job.shard_count = 1;
        job.sink = writer_sink;
        job.sink_user = w;
        r = tw_gen_run(&job, NULL, &err);
        if (r == TW_OK) r = tw_tensor_writer_finish(w, &err);
    }
    tw_tensor_writer_destroy(w);
    for (int s = 0; s < 3; s++) tw_family_destroy(fam[s]);
    CHECK(r == TW_OK, "generate %s: %s", name, err.message);
    if (r != TW_OK) {
        free(out);
        return NULL;
    }
    return out;
}

/* Draws `rows` rows of n distinct sorted indices below count (n is cut to count), values
 * coarse-biased in [−1, 1]/(1 + level) of the face index's level at L; fills *c (owned
 * arrays, tw_csr_free). */
static inline void random_rows(tw_csr *c, size_t rows, size_t n, size_t count, unsigned L,
                               uint64_t *st)
{
    size_t n2 = (size_t)1 << (2 * L);
    if (n > count) n = count;
    c->rows = rows;
    c->off = malloc((rows + 1) * sizeof *c->off);
    c->idx = malloc(rows * n * sizeof *c->idx);
    c->val = malloc(rows * n * sizeof *c->val);
    for (size_t r = 0; r < rows; r++) {
        c->off[r] = r * n;
        uint32_t *ix = c->idx + r * n;
        size_t m = 0;
        while (m < n) {
            uint32_t x = (uint32_t)(th_rand_u64(st) % count);
            int dup = 0;
            for (size_t e = 0; e < m; e++) dup |= ix[e] == x;
            if (!dup) ix[m++] = x;
        }
        for (size_t a = 1; a < n; a++)
            for (size_t b = a; b > 0 && ix[b - 1] > ix[b]; b--) {
                uint32_t t = ix[b];
                ix[b] = ix[b - 1];
                ix[b - 1] = t;
            }
        for (size_t e = 0; e < n; e++) {
            unsigned b = (unsigned)(ix[e] % n2), row = b >> L, col = b & ((1u << L) - 1);
            unsigned lev = row > col ? row : col;
            c->val[r * n + e] = (float)((2 * th_rand_unit(st) - 1) / (1.0 + lev));
        }
    }
    c->off[rows] = rows * n;
}

#endif
