/* repeats_internal.h — dropping observations that repeat earlier ones (repeats.c): the same
 * view given twice, as pixel rows (tw_obs_mix_drop_repeats) or as vertex observations
 * (tw_obs_drop_duplicates, solver/refine/setup.c), both on one core: rows grouped by a key,
 * compared exactly only within a group, the first row of each class of equal rows kept. */
#ifndef TW_SOLVER_OBSERVE_REPEATS_INTERNAL_H
#define TW_SOLVER_OBSERVE_REPEATS_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/render/csr_internal.h"
#include "solver/observe/pixels_internal.h"

/* Drops every pixel row x of rows[0..frames) / mix[0..frames) (the frames' rows share one
 * structure: the same mixes, other values) that repeats an earlier row y: the same sample
 * vertices and weights bit for bit, the samples' ρ̃ rows rho[view] (indexed by view; rows
 * by vertex) the same bit for bit, the same background texels and weights, and the same RGB
 * bit for bit in every frame.  Order is kept; mix samples are left as they are (a sample
 * no kept row uses is harmless).  *dropped = the rows dropped per frame.
 * TW_ERR_OUT_OF_MEMORY leaves everything unchanged. */
tw_result tw_obs_mix_drop_repeats(tw_obs *rows, tw_obs_mix *mix, size_t frames,
                                  const tw_csr *const *rho, size_t *dropped, tw_error *err);

/* The core of both drops.  same(user, x, y) says whether row x repeats row y; it must be an
 * equivalence (bit-for-bit equality of what it compares) that implies key[x] == key[y]
 * (key: n values, a hash or an exact key).  Sets drop[x] = 1 for every row x < n that
 * repeats an earlier row, so exactly the first row of each class is kept, whatever the
 * keys' collisions; *ndrop = their count.  drop (n bytes) must be 0 on entry.  Memory: a
 * table of two slots per row, 16 bytes per row.  TW_ERR_OUT_OF_MEMORY leaves drop as it
 * was. */
tw_result tw_repeats_mark(size_t n, const uint64_t *key,
                          int (*same)(const void *user, size_t x, size_t y), const void *user,
                          uint8_t *drop, size_t *ndrop, tw_error *err);

/* Returns 1 when row v of a and of b hold the same entries, bit for bit (1 when a == b, 0
 * when v is past either's rows). */
int tw_csr_rows_same(const tw_csr *a, const tw_csr *b, uint32_t v);

/* Keeps the observations x of o with !drop[x] (vertex, view, RGB), in order. */
void tw_obs_keep(tw_obs *o, const uint8_t *drop);

#endif
