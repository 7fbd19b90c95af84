/* haar_internal.h — Ng et al. 2004's closed-form Haar triple product as a depth-first merge
 * of each vertex's V and ρ̃ node lists against a table of the light's parent sums (haar.c,
 * whose header derives the evaluation from the key invariants below). */
#ifndef TW_SOLVER_HAAR_INTERNAL_H
#define TW_SOLVER_HAAR_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/render/csr_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/common.h"
#include "triwave/sphere.h"

/* Depth-first keys, the storage order of the Haar path (kept by tw_haar_prepare and
 * tw_haar_pack; haar.c's header derives the evaluation from them):
 *   1. The φ0 of face f has key f << (2L + 4).  Node (l, ty, tx) of face f (its wavelets ad,
 *      da, dd) has key ((f << 2L) | m << 2(L − l)) << 4 | (l + 1), m the Morton code of
 *      (ty, tx) (two bits per level, coarsest first, the ty bit the higher one).  The low
 *      four bits, lev = key & 15, are 0 for φ0 and l + 1 for a node.
 *   2. Ascending keys are the depth-first pre-order of each face's quadtree, faces in order,
 *      every node after its ancestors (and after its face's φ0).
 *   3. The keys of a node's subtree (it and its descendants) are exactly those in
 *      [key & ~15, (key & ~15) + (1 << shift(lev))); a descendant with key k lies in the
 *      child quadrant q = (k >> qshift(lev)) & 3 (bit 0: second half in u, bit 1: in v).
 *   4. All keys are below TW_HAAR_KEY_END (= INT32_MAX), which ends every packed row. */
#define TW_HAAR_KEY_END 0x7fffffffu

/* Constants of one key level lev (0 = φ0, l + 1 = node level l). */
typedef struct tw_haar_level {
    uint32_t shift;     /* subtree span 1 << shift; key >> shift = face·4^l + m (φ0: face) */
    uint32_t qshift;    /* child quadrant of a descendant key k: (k >> qshift) & 3 */
    size_t lbase;       /* first light-table entry of this level */
    double amp;         /* 2^l, the value C of the three distinct wavelets of a node (φ0: 0) */
    double inc[3][4];   /* what a unit ad, da, dd coefficient adds on each child quadrant
                           (2^l·sign); φ0: zero */
} tw_haar_level;

/* The per-level constants the vector kernel reads, packed together. */
typedef struct tw_haar_kparam {
    uint32_t shift;     /* = tw_haar_level.shift */
    uint32_t qshift;    /* = tw_haar_level.qshift */
    uint64_t lbase12;   /* 12·lbase: offset of the level's first entry, in doubles */
    double amp;         /* = tw_haar_level.amp */
    uint32_t span;      /* 1 << shift: a subtree's extent in keys */
    uint32_t pad;       /* (alignment) */
    const double *tbase; /* table + lbase12: the level's first entry */
} tw_haar_kparam;

/* The light prepared for the Haar path: one table entry of 12 doubles per φ0 and per node,
 * level-major (entry lbase(lev) + (key >> shift(lev))), 96 bytes so that every group of four
 * is 32-byte aligned: for each channel c = R, G, B the four values (P, ad, da, dd), P the
 * light's parent sum on the node's square (φ0 and every coarser wavelet; for a φ0 entry the
 * φ0 coefficient itself, and ad = da = dd = 0). */
typedef struct tw_haar_light {
    unsigned faces;     /* 6 or 1 */
    unsigned level;     /* L */
    size_t entries;     /* table entries: faces·(1 + (4^L − 1)/3) */
    double *table;      /* entries × 12 doubles, 64-byte aligned (owned) */
    uint32_t *skey;     /* N²: face index b → key within the face << 2 | type slot (owned) */
    tw_haar_level lev[TW_DOMAIN_MAX_LEVEL + 1]; /* per lev = key & 15 */
    tw_haar_kparam kp[16];                      /* the same, compact, per lev (0..L used) */
} tw_haar_light;

/* One node of a packed V or ρ̃ row: the coefficients of its three wavelets. */
typedef struct tw_haar_node {
    uint32_t key;       /* depth-first key (invariant 1) or TW_HAAR_KEY_END */
    float w[3];         /* ad, da, dd coefficients; a φ0 node holds φ0 in w[0], zeros */
} tw_haar_node;

/* Per-vertex sets repacked for the Haar path: each row's coefficients grouped per node, in
 * ascending key order, closed by one TW_HAAR_KEY_END node.  A storage order of one signal
 * only: V and ρ̃ are packed independently and meet only in tw_haar_eval. */
typedef struct tw_haar_rows {
    size_t rows;        /* vertices */
    unsigned faces;     /* faces of the domain */
    uint64_t *off;      /* rows + 1: row r owns nodes [off[r], off[r+1]) (owned) */
    uint32_t *face;     /* rows·(faces + 1): start of face f in row r, relative to off[r];
                           entry `faces` is the sentinel's position (owned) */
    tw_haar_node *node; /* the nodes (owned) */
} tw_haar_rows;

/* Prepares `light` (which must be Haar coefficients) for tw_haar_eval: the table of parent
 * sums and coefficients in key order (copies what it needs).  Returns
 * TW_ERR_OUT_OF_MEMORY on allocation failure. */
tw_result tw_haar_prepare(const tw_light *light, tw_haar_light *out, tw_error *err);

/* Frees what tw_haar_prepare allocated; NULL or zeroed is fine. */
void tw_haar_free(tw_haar_light *h);

/* Packs the rows r ≡ 0 (mod stride; 0 = 1) of `src` (any order within a row, unique
 * indices) for h's domain; other rows are packed empty.  TW_ERR_INVALID_ARGUMENT names a
 * row and index ≥ faces·N²; TW_ERR_OUT_OF_MEMORY.  Fills *out (free with
 * tw_haar_rows_free). */
tw_result tw_haar_pack(const tw_haar_light *h, const tw_csr *src, size_t stride,
                       tw_haar_rows *out, tw_error *err);

/* Frees what tw_haar_pack allocated; NULL or zeroed is fine. */
void tw_haar_rows_free(tw_haar_rows *r);

/* Computes out[c] = Σ_ijk V_i L_j ρ̃_k C_ijk for the Haar basis in closed form for row `row`
 * of the packed V rows v and ρ̃ rows rho (packed for h), in one merge pass per face. */
void tw_haar_eval(const tw_haar_light *h, const tw_haar_rows *v, const tw_haar_rows *rho,
                  size_t row, double out[3]);

/* Kernels of tw_haar_eval: the CPU's best (auto), portable C, AVX2 + FMA + BMI2 (x86-64). */
enum { TW_HAAR_AUTO = 0, TW_HAAR_PORTABLE = 1, TW_HAAR_AVX2 = 2 };

/* tw_haar_eval with a chosen kernel; TW_HAAR_AVX2 (and AUTO) run the portable kernel on a
 * CPU without AVX2, FMA and BMI2 (every L; the AVX2 kernel keeps its stack in one vector
 * up to L = 7, in two above).  The kernels agree to rounding (about 1e-16
 * relative); a given kernel always sums a vertex in the same order. */
void tw_haar_eval_with(int kernel, const tw_haar_light *h, const tw_haar_rows *v,
                       const tw_haar_rows *rho, size_t row, double out[3]);

/* Returns the name of the kernel tw_haar_eval runs at every L ("avx2" or "portable"): the
 * CPU's best, or "portable" when TW_KERNELS=portable (format/common/kernels_internal.h). */
const char *tw_haar_kernel(void);

#endif
