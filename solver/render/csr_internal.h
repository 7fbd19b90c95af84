/* csr_internal.h — sparse per-vertex coefficient sets (V and ρ̃ rows) in CSR form: loading
 * a scene signal (V, or ρ̃ of one view) whole or for a vertex range, and cutting rows to a
 * coefficient budget (csr.c).
 *
 * Invariant: a row's entries are (idx u32, val f32) with unique domain-wide indices
 * (face·N² + b); rows loaded from a scene or cut by tw_csr_truncate are sorted by index. */
#ifndef TW_SOLVER_CSR_INTERNAL_H
#define TW_SOLVER_CSR_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"
#include "triwave/scene.h"

/* CSR sets of many vertices: vertex v owns entries [off[v], off[v+1]). */
typedef struct tw_csr {
    size_t rows;      /* vertices */
    uint64_t *off;    /* rows + 1 offsets (owned) */
    uint32_t *idx;    /* domain-wide basis indices (owned) */
    float *val;       /* values (owned) */
} tw_csr;

/* Copies `src` keeping per row the n entries of largest |value| (ties: lower index), rows
 * then sorted by index; n = 0 copies all (sorted).  Returns TW_ERR_OUT_OF_MEMORY. */
tw_result tw_csr_truncate(const tw_csr *src, size_t n, tw_csr *dst, tw_error *err);

/* Loads the rows of vertices [first, end) of one signal of s (V with view ignored, or the ρ̃
 * of view `view`) cut to `budget` entries each (0 = all stored; tw_scene_cut_row) into *out,
 * which has one row per vertex of the scene: rows outside the range are empty.  Only the
 * chunks holding the range are decoded, and of those only the head blocks when the budget
 * fits them (tw_scene_load_top).  TW_ERR_RANGE for a bad view or range (*out is then
 * empty), the scene reader's error (naming the chunk) for a bad chunk. */
tw_result tw_scene_load_rows(tw_scene *s, tw_scene_signal which, uint32_t view, uint64_t first,
                             uint64_t end, size_t budget, tw_csr *out, tw_error *err);

/* Copies `src` (basis indices face·4^level + b, PyWavelets layout of level `level`) keeping
 * per row at most n entries that form a rooted tree: entries are taken by decreasing
 * |value|, each together with every stored coefficient of its node and of its ancestor
 * nodes (a node: the three wavelets of one (level, translate); its parent the node of half
 * the translate one level up, the level-0 node's the face's φ0) not yet kept, when they
 * all fit in what is left of n; otherwise it is skipped.  For Haar a kept set of whole
 * nodes closed under ancestors is the projection onto the piecewise constants of an
 * adaptive partition, so a function with values in [a, b] keeps them in [a, b] (no
 * ringing); other families get no such guarantee.  Rows sorted by index; n = 0 copies all.
 * Returns TW_ERR_OUT_OF_MEMORY. */
tw_result tw_csr_truncate_tree(const tw_csr *src, size_t n, unsigned level, tw_csr *dst,
                               tw_error *err);

/* Frees the arrays of a tw_csr built by this module; NULL or zeroed is fine. */
void tw_csr_free(tw_csr *c);

/* Loads every chunk of one signal of scene s into one CSR (rows = vertices); TW_SCENE_RHO
 * is view 0's ρ̃.  TW_ERR_CORRUPT when the chunks do not add up to the info's counts. */
tw_result tw_scene_load_all(tw_scene *s, tw_scene_signal which, tw_csr *out, tw_error *err);

/* Loads every chunk of the ρ̃ of view `view` into one CSR (view 0 = tw_scene_load_all(RHO)).
 * TW_ERR_RANGE naming the view and the count for a view the scene lacks; *out is then
 * empty. */
tw_result tw_scene_load_rho_all(tw_scene *s, uint32_t view, tw_csr *out, tw_error *err);

#endif
