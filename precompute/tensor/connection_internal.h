/* connection_internal.h — exact three-term connection coefficients of refinable functions.
 *
 * For scaling functions φ1, φ2, φ3 with refinement masks h1, h2, h3 (φ(x) = √2 Σ_k h_k φ(2x−k),
 * support [0, N−1]) the coefficients Λ(l, m) = ∫ φ1(x) φ2(x−l) φ3(x−m) dx satisfy
 *     Λ(l, m) = √2 Σ_{a,b,c} h1_a h2_b h3_c Λ(2l + b − a, 2m + c − a)          (Λ = TΛ)
 * on the finite set S of (l, m) where the three supports overlap in an interval, and
 * Σ_{l,m} Λ(l, m) = 1 (partition of unity).  Λ is the eigenvector of T for eigenvalue 1.
 * Private to precompute/ (uses LAPACKE). */
#ifndef TW_CONNECTION_INTERNAL_H
#define TW_CONNECTION_INTERNAL_H

#include <stddef.h>

#include "triwave/common.h"

/* Three-term connection coefficients on a rectangular (l, m) box; zero outside S. */
typedef struct tw_cc3 {
    long lmin, lmax;     /* l range of the box (inclusive) */
    long mmin, mmax;     /* m range of the box (inclusive) */
    long nm;             /* mmax − mmin + 1 (row stride of value) */
    size_t unknowns;     /* |S|, the size of the linear system that was solved */
    double *value;       /* Λ(l, m) at [(l − lmin)·nm + (m − mmin)]; owned */
    double residual;     /* ‖TΛ − Λ‖∞ of the returned solution */
    double rcond;        /* LAPACK reciprocal condition estimate (1-norm) of the system */
    double tau2, tau3;   /* offsets: value[(l,m)] is Λ(l + tau2, m + tau3); 0 from compute */
} tw_cc3;

/* Largest eigen-residual ‖TΛ − Λ‖∞ tw_cc3_compute accepts. */
#define TW_CC3_MAX_RESIDUAL 1e-9
/* Smallest reciprocal condition number accepted: below it eigenvalue 1 is not simple. */
#define TW_CC3_MIN_RCOND 1e-13

/* Solves for Λ of the masks (h1,n1), (h2,n2), (h3,n3) (each sum √2, n >= 2; odd lengths and
 * non-orthogonal masks are allowed).  Returns TW_ERR_NUMERICAL when eigenvalue 1 is not
 * simple (condition estimate below TW_CC3_MIN_RCOND) or the residual exceeds
 * TW_CC3_MAX_RESIDUAL, TW_ERR_INVALID_ARGUMENT for bad masks, TW_ERR_OUT_OF_MEMORY.  On
 * success *out owns its values (tw_cc3_free); on error *out is zeroed. */
tw_result tw_cc3_compute(const double *h1, size_t n1, const double *h2, size_t n2,
                         const double *h3, size_t n3, tw_cc3 *out, tw_error *err);

/* Largest dyadic depth R accepted by tw_cc3_shift. */
#define TW_CC3_MAX_DEPTH 30

/* Computes the shifted table S(l, m) = Λ(l + τ2, m + τ3) for the dyadic offsets
 * τ2 = k2/2^R, τ3 = k3/2^R (any sign, 0 <= R <= TW_CC3_MAX_DEPTH) from the integer table
 * `base` of the same masks, exactly up to rounding, by R steps of the refinement relation
 * Λ(a, b) = √2 Σ h1_i h2_j h3_k Λ(2a + j − i, 2b + k − i) (valid for every real a, b).
 * *out gets a box holding every nonzero, tau2/tau3 set, residual = |Σ S − 1| (partition of
 * unity, which holds at every offset) and rcond/unknowns copied from base.  Errors:
 * TW_ERR_INVALID_ARGUMENT, TW_ERR_OUT_OF_MEMORY; on error *out is zeroed. */
tw_result tw_cc3_shift(const double *h1, size_t n1, const double *h2, size_t n2,
                       const double *h3, size_t n3, const tw_cc3 *base, long k2, long k3,
                       unsigned R, tw_cc3 *out, tw_error *err);

/* Returns Λ(l, m), 0 outside the box. */
double tw_cc3_get(const tw_cc3 *c, long l, long m);

/* Frees the values of c and zeroes it; NULL and zeroed structs are fine. */
void tw_cc3_free(tw_cc3 *c);

#endif
