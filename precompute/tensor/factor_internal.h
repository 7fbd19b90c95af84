/* factor_internal.h — exact multi-level periodized 1D factor tensors.
 *
 * On one axis of a 2^L face the 1D factor functions are φ_l,t and ψ_l,t for levels
 * l = 0..L−1 and translates t = 0..2^l−1, defined (docs/CONVENTIONS.md, *Basis index layout*) by PyWavelets' periodized
 * analysis applied to the finest scaling functions φ_{L,x}(u) = 2^{L/2} φ(2^L u − x).  They are
 * numbered by the frame index
 *     f = 2·(2^l − 1) + type·2^l + t          (type 0 = φ, 1 = ψ)
 * which orders functions by (level, type, translate); F = 2^(L+1) − 2 functions in all.
 *
 * The factor tensor c[f][g][h] = ∫_0^1 f1 g2 h3 du (families F1, F2, F3 per slot) is
 * computed exactly: Q_L(a,b,c) = ∫ φ1_{L,a} φ2_{L,b} φ3_{L,c} = 2^{L/2} Σ_{p,q} Λ(b−a+p2^L,
 * c−a+q2^L) from the connection coefficients, then the analysis is applied along each axis.
 * Values with |c| <= floor = TW_FACTOR_FLOOR · max|c| are rounding noise of exact zeros and
 * are set to 0 (Haar, φ_0 and disjoint supports give exact zeros).
 *
 * Placement (docs/CONVENTIONS.md): each family's finest scaling functions are centred on
 * their texels, φ_{L,x}(u) = 2^{L/2} φ(2^L u − x + c_F) with c_F = M1_F − ½ and
 * M1_F = ∫ x φ = Σ_k k h_k / √2.  Then Q_L(a,b,c) = 2^{L/2} Σ_wraps Λ(b − a + τ2, c − a + τ3)
 * with τ2 = c1 − c2, τ3 = c1 − c3, rounded to the grid 2^-TW_PLACE_DEPTH.  One family (or
 * equal c_F) gives τ = 0 and the integer table: bit-identical to the plain placement. */
#ifndef TW_FACTOR_INTERNAL_H
#define TW_FACTOR_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "precompute/tensor/connection_internal.h"
#include "triwave/common.h"

#define TW_FACTOR_MAX_LEVEL 7   /* dense F³ doubles: 131 MB at L = 7 */
#define TW_FACTOR_SPARSE_MAX_LEVEL 10 /* sparse path: the container's TW_TENSOR_MAX_LEVELS */
#define TW_FACTOR_FLOOR 1e-13   /* noise floor relative to the tensor's largest |c| */
#define TW_PLACE_DEPTH 10       /* τ is rounded to multiples of 2^-10 texel */

/* A mask (filter) for one slot: rec_lo coefficients, borrowed. */
typedef struct tw_mask {
    const double *h; /* rec_lo, sum √2 */
    size_t n;        /* length (even) */
} tw_mask;

/* The dense 1D factor tensor of one family triple at one L. */
typedef struct tw_factor1d {
    unsigned L;           /* levels */
    size_t F;             /* functions per axis, 2^(L+1) − 2 */
    double *c;            /* F³ values, c[(f·F + g)·F + h]; owned */
    double max_abs;       /* largest |c| */
    double floor;         /* noise floor that was applied */
    uint64_t floored;     /* nonzero values at or below the floor set to 0 */
    double max_floored;   /* largest |c| set to 0 by the floor */
    double cc_residual;   /* eigen-residual of the connection coefficients (shifted: also
                             |Σ Λ − 1| of the shifted table) */
    double centre[3];     /* c_F per slot, texels */
    double tau[2];        /* τ2, τ3 as used (rounded to 2^-TW_PLACE_DEPTH) */
    double tau_error;     /* max |τ exact − τ used|, texels (0 when τ is on the grid) */
} tw_factor1d;

/* Returns c_F = Σ_k k h_k / √2 − ½ of a mask: the offset that centres φ_{L,x} on texel x. */
double tw_mask_centre(const tw_mask *m);

/* Computes the placement offsets τ2 = c1 − c2, τ3 = c1 − c3 of three masks rounded to the
 * grid 2^-TW_PLACE_DEPTH: *k2, *k3 are the numerators; returns max |exact − rounded|. */
double tw_placement_tau(const tw_mask m[3], long *k2, long *k3);

/* Returns the frame index of (level, type, translate). */
static inline size_t tw_factor_index(unsigned level, unsigned type, size_t t)
{
    return 2 * (((size_t)1 << level) - 1) + (size_t)type * ((size_t)1 << level) + t;
}

/* Applies the periodized multi-level analysis of mask m to x[0..2^L) and writes the F frame
 * coefficients to out (⟨x, f⟩ for every frame function f, x given as finest coefficients);
 * L <= TW_FACTOR_SPARSE_MAX_LEVEL. */
void tw_factor_frame(const tw_mask *m, unsigned L, const double *x, double *out);

/* Output range of one level of tw_factor_frame_window: φ and ψ outputs first..first+count−1
 * (cyclic mod 2^level) were written. */
typedef struct tw_frame_range {
    size_t first; /* first translate, 0..2^level−1 */
    size_t count; /* translates written, <= 2^level */
} tw_frame_range;

/* Like tw_factor_frame for an x (2^L values) whose nonzeros lie in the cyclic range
 * [start, start + len): writes only the outputs whose filter window meets the range and
 * records per level l (0..L−1) the translates written in rng[l].  out (F values) must be all
 * zero on entry (the coarser levels read it); the caller re-zeroes the recorded ranges to
 * reuse it.  Same arithmetic, hence bit-identical values, as tw_factor_frame. */
void tw_factor_frame_window(const tw_mask *m, unsigned L, const double *x, size_t start,
                            size_t len, double *out, tw_frame_range *rng);

/* Builds the wrap-around table q2[d1·2^L + d2] = 2^{L/2} Σ Λ(d1 + i·2^L, d2 + j·2^L) of the
 * masks at offsets k2, k3 (2^-TW_PLACE_DEPTH units) into *q2 (calloc'd, caller frees), with
 * the connection coefficients' residual and the offsets used.  Errors as tw_cc3_compute,
 * TW_ERR_OUT_OF_MEMORY. */
tw_result tw_factor_q2(const tw_mask m[3], unsigned L, long k2, long k3, double **q2,
                       double *residual, double tau[2], tw_error *err);

/* Computes the factor tensor (centroid placement, τ from tw_placement_tau) for masks m[0..2]
 * at 1 <= L <= TW_FACTOR_MAX_LEVEL with up to `threads` OpenMP threads (result independent of the count).  Errors: connection
 * coefficient failures (TW_ERR_NUMERICAL), TW_ERR_OUT_OF_MEMORY, TW_ERR_INVALID_ARGUMENT. */
tw_result tw_factor1d_compute(const tw_mask m[3], unsigned L, unsigned threads,
                              tw_factor1d *out, tw_error *err);

/* Like tw_factor1d_compute but with the offsets τ2 = k2/2^TW_PLACE_DEPTH, τ3 = k3/2^… given
 * (k2 = k3 = 0: every family at the plain placement φ(2^L u − x), for comparisons); the
 * tau_error field is left 0. */
tw_result tw_factor1d_compute_placed(const tw_mask m[3], unsigned L, unsigned threads, long k2,
                                     long k3, tw_factor1d *out, tw_error *err);

/* Frees the values and zeroes *t; NULL ok. */
void tw_factor1d_free(tw_factor1d *t);

/* ---- sparse path (factor_sparse.c): the same tensor without the F³ array --------------
 * Blocks are indexed by descriptors s = 2·level + type per slot, o = (s0·D + s1)·D + s2 with
 * D = 2L; a block's entries are its nonzeros (after the same noise floor as the dense path)
 * with translates packed tp = t0 << 20 | t1 << 10 | t2, ascending.  Values agree with the
 * dense path to rounding (different summation order; tests/test_tensor_gen.c bounds it). */

/* Packs three translates (each < 1024) in lexicographic order. */
static inline uint32_t tw_factor_tp(uint32_t t0, uint32_t t1, uint32_t t2)
{
    return t0 << 20 | t1 << 10 | t2;
}

/* Returns translate q (0..2) of packed tp. */
static inline uint32_t tw_factor_tp_get(uint32_t tp, int q)
{
    return (tp >> (10 * (2 - q))) & 0x3ffu;
}

/* The sparse 1D factor tensor: the stored blocks' nonzeros. */
typedef struct tw_factor_sparse {
    unsigned L;           /* levels */
    size_t F;             /* functions per axis */
    unsigned D;           /* descriptors per slot, 2L */
    size_t *n;            /* D³ entry counts (0 for blocks not stored) */
    uint32_t **tp;        /* D³ packed translates per block, ascending; owned */
    double **v;           /* D³ values per block; owned */
    uint64_t entries;     /* Σ n */
    double max_abs;       /* largest |c| over every block (stored or not) */
    double floor;         /* noise floor applied, TW_FACTOR_FLOOR · max_abs */
    uint64_t floored;     /* nonzero values at or below the floor, each counted with its
                             block's weight (the orientations it stands for) */
    double max_floored;   /* largest of them (stored blocks) */
    double cc_residual;   /* as tw_factor1d */
    double centre[3];     /* as tw_factor1d */
    double tau[2];        /* as tw_factor1d */
    double tau_error;     /* as tw_factor1d */
} tw_factor_sparse;

/* Computes the blocks with weight[o] > 0 (weight NULL: every block, weight 1) of the tensor
 * of tw_factor1d_compute (centroid placement) at 1 <= L <= TW_FACTOR_SPARSE_MAX_LEVEL, one
 * first-slot function at a time (memory: the stored entries, 12 bytes each, plus O(F·2^L)
 * scratch per thread).  Σ weight[o]·n[o] is the caller's memory measure: when it would
 * exceed max_weighted the computation stops with TW_ERR_OUT_OF_MEMORY naming the limit.
 * Result independent of `threads`.  Other errors as tw_factor1d_compute. */
tw_result tw_factor_sparse_compute(const tw_mask m[3], unsigned L, unsigned threads,
                                   const uint8_t *weight, uint64_t max_weighted,
                                   tw_factor_sparse *out, tw_error *err);

/* Copies the blocks with weight[o] > 0 (NULL: all) of a dense tensor into *out (values
 * bit-identical); TW_ERR_OUT_OF_MEMORY. */
tw_result tw_factor_sparse_from_dense(const tw_factor1d *d, const uint8_t *weight,
                                      tw_factor_sparse *out, tw_error *err);

/* Frees and zeroes; NULL ok. */
void tw_factor_sparse_free(tw_factor_sparse *s);

#endif
