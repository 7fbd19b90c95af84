/* test_tensor_batch.c — tw_tensor_foreach_batch against tw_tensor_foreach: for a
 * materialized (golden Haar L = 2) and a separable (golden db2 L = 3) tensor, in both modes,
 * with and without a selection, every workspace capacity from 1 up to larger than the
 * tensor delivers exactly the per-entry stream (same entries, same order, bit-equal values)
 * in batches of cap entries but the last; stopping, empty selections and bad arguments.
 *
 * The reference is the per-entry iteration itself: the batching must not add, drop, reorder
 * or change an entry, so every comparison is exact.  (The values of both iterations are
 * checked against PyWavelets digits in test_tensor_io.c and python/tests.) */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness.h"
#include "triwave/tensor.h"

/* One collected stream of entries. */
typedef struct stream {
    size_t n, cap;   /* entries, allocated */
    uint32_t *idx;   /* 3n indices */
    double *value;   /* n values */
} stream;

/* Appends one entry to s (aborts on out of memory). */
static void stream_push(stream *s, const uint32_t x[3], double v)
{
    if (s->n == s->cap) {
        s->cap = s->cap ? 2 * s->cap : 256;
        s->idx = realloc(s->idx, 3 * s->cap * sizeof *s->idx);
        s->value = realloc(s->value, s->cap * sizeof *s->value);
        if (!s->idx || !s->value) abort();
    }
    memcpy(s->idx + 3 * s->n, x, 3 * sizeof *x);
    s->value[s->n++] = v;
}

/* tw_tensor_visit_fn: collects one entry. */
static int collect_entry(void *user, uint32_t i, uint32_t j, uint32_t k, double v)
{
    uint32_t x[3] = {i, j, k};
    stream_push(user, x, v);
    return 0;
}

/* State of a batched collection. */
typedef struct batch_ctx {
    stream s;               /* entries received */
    uint32_t *idx;          /* the workspace given to the iteration */
    double *value;
    size_t cap;             /* its capacity */
    size_t batches;         /* callbacks so far */
    size_t short_batches;   /* callbacks with n < cap */
    int bad_n;              /* a callback had n == 0 or n > cap */
    size_t stop_after;      /* stop after this many batches (0 = never) */
} batch_ctx;

/* tw_tensor_batch_fn: copies the workspace out, then scribbles over it (the contract says it
 * is the iteration's again after the call). */
static int collect_batch(void *user, size_t n)
{
    batch_ctx *c = user;
    c->batches++;
    if (n == 0 || n > c->cap) c->bad_n = 1;
    if (n < c->cap) c->short_batches++;
    for (size_t e = 0; e < n && e < c->cap; e++) stream_push(&c->s, c->idx + 3 * e, c->value[e]);
    memset(c->idx, 0xff, 3 * c->cap * sizeof *c->idx);
    for (size_t e = 0; e < c->cap; e++) c->value[e] = -12345.0;
    return c->stop_after && c->batches >= c->stop_after;
}

/* Runs a batched iteration with capacity cap into *c (fresh); returns its result. */
static tw_result run_batched(tw_tensor *t, const tw_tensor_select *sel, int mode, size_t cap,
                             size_t stop_after, batch_ctx *c, tw_error *err)
{
    memset(c, 0, sizeof *c);
    c->cap = cap;
    c->stop_after = stop_after;
    c->idx = malloc(3 * cap * sizeof *c->idx);
    c->value = malloc(cap * sizeof *c->value);
    if (!c->idx || !c->value) abort();
    return tw_tensor_foreach_batch(t, sel, mode, c->idx, c->value, cap, collect_batch, c, err);
}

/* Frees what run_batched allocated. */
static void batch_free(batch_ctx *c)
{
    free(c->idx), free(c->value), free(c->s.idx), free(c->s.value);
}

/* Returns 1 when the first n entries of a and b are identical (indices and value bits). */
static int same_prefix(const stream *a, const stream *b, size_t n)
{
    return a->n >= n && b->n >= n && !memcmp(a->idx, b->idx, 3 * n * sizeof *a->idx) &&
           !memcmp(a->value, b->value, n * sizeof *a->value);
}

/* Checks every capacity, both modes and a selection on the tensor at rel. */
static void check_file(const char *rel)
{
    tw_tensor *t;
    tw_error err;
    if (tw_tensor_open(th_repo(rel), NULL, &t, &err) != TW_OK) {
        CHECK(0, "open %s: %s", rel, err.message);
        return;
    }
    tw_tensor_select part;
    tw_tensor_select_none(&part); /* levels 0 and 1, every type but da */
    for (unsigned s = 0; s < 3; s++)
        for (unsigned l = 0; l <= 1; l++)
            for (unsigned ty = 0; ty < 4; ty++)
                if (ty != 2) (void)tw_tensor_select_add(&part, s, l, ty);
    const tw_tensor_select *sels[2] = {NULL, &part};
    for (int mode = 0; mode < 2; mode++)
        for (int si = 0; si < 2; si++) {
            stream ref = {0};
            tw_result rc = tw_tensor_foreach(t, sels[si], mode, collect_entry, &ref, &err);
            CHECK(rc == TW_OK && ref.n > 0, "%s mode %d sel %d: foreach %d, %zu entries", rel,
                  mode, si, rc, ref.n);
            size_t caps[] = {1, 2, 3, 7, 64, ref.n - 1, ref.n, ref.n + 1, 1u << 16};
            for (size_t q = 0; q < sizeof caps / sizeof *caps; q++) {
                size_t cap = caps[q] ? caps[q] : 1;
                batch_ctx c;
                rc = run_batched(t, sels[si], mode, cap, 0, &c, &err);
                size_t want = (ref.n + cap - 1) / cap;
                CHECK(rc == TW_OK, "%s cap %zu: %d %s", rel, cap, rc, err.message);
                CHECK(c.s.n == ref.n && same_prefix(&c.s, &ref, ref.n),
                      "%s mode %d sel %d cap %zu: %zu batched entries differ from the %zu "
                      "visited", rel, mode, si, cap, c.s.n, ref.n);
                CHECK(c.batches == want && !c.bad_n && c.short_batches == (ref.n % cap != 0),
                      "%s cap %zu: %zu batches (%zu short), want %zu", rel, cap, c.batches,
                      c.short_batches, want);
                batch_free(&c);
            }
            /* stopping after the second batch delivers exactly two batches */
            batch_ctx c;
            rc = run_batched(t, sels[si], mode, 3, 2, &c, &err);
            CHECK(ref.n <= 6 || (rc == TW_STOPPED && c.batches == 2 && c.s.n == 6 &&
                                 same_prefix(&c.s, &ref, 6) &&
                                 strstr(err.message, "batch callback")),
                  "%s stop: rc %d, %zu batches, %zu entries: %s", rel, rc, c.batches, c.s.n,
                  err.message);
            batch_free(&c);
            free(ref.idx), free(ref.value);
        }
    /* a selection that matches nothing never calls back */
    tw_tensor_select none;
    tw_tensor_select_all(&none);
    none.pairs[0] = 0;
    batch_ctx c;
    tw_result rc = run_batched(t, &none, TW_FOREACH_ALL, 4, 0, &c, &err);
    CHECK(rc == TW_OK && c.batches == 0, "%s empty selection: rc %d, %zu batches", rel, rc,
          c.batches);
    batch_free(&c);
    /* bad arguments */
    uint32_t idx[3];
    double v[1];
    CHECK(tw_tensor_foreach_batch(t, NULL, 0, idx, v, 0, collect_batch, &c, &err) ==
              TW_ERR_INVALID_ARGUMENT && strstr(err.message, "capacity"),
          "cap 0: %s", err.message);
    CHECK(tw_tensor_foreach_batch(t, NULL, 0, NULL, v, 1, collect_batch, &c, &err) ==
              TW_ERR_INVALID_ARGUMENT, "NULL workspace");
    CHECK(tw_tensor_foreach_batch(t, NULL, 0, idx, v, 1, NULL, &c, &err) ==
              TW_ERR_INVALID_ARGUMENT && strstr(err.message, "callback"), "NULL callback");
    CHECK(tw_tensor_foreach_batch(NULL, NULL, 0, idx, v, 1, collect_batch, &c, &err) ==
              TW_ERR_INVALID_ARGUMENT, "NULL tensor");
    tw_tensor_release(t);
}

int main(void)
{
    check_file("tests/data/golden/haar_L2.tw");
    check_file("tests/data/golden/tensor_db2_L3_before_placement.twt");
    return th_finish("test_tensor_batch");
}
