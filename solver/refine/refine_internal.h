/* refine_internal.h — inverse rendering: recover the environment light's wavelet
 * coefficients from observations by hierarchical refinement of the light's wavelet tree
 * (the seed's Algorithm 1), with the baselines it is measured against (solver/refine/).
 *
 * The linear system.  Observation x = (vertex v, view w) with radiance b_x (RGB).  With the
 * scene's V row of v and ρ̃ row of (v, w) fixed, b_x = Σ_j M_xj L_j, where
 *     M_xj = Σ_faces Σ_ik V_i(v) ρ̃_k(v, w) C_ijk        (slot 2 of the tensor is the light),
 * so recovering L is least squares on the columns M_:j of the light coefficients j that are
 * kept.  One matrix, three right-hand sides (R, G, B).
 *
 * The tree.  Per face, the root is the scaling coefficient φ0 (face index b = 0); node
 * (l, ty, tx), 0 ≤ l < L, holds three wavelets ad (row ty, col 2^l + tx), da (row 2^l + ty,
 * col tx), dd (row 2^l + ty, col 2^l + tx) in the PyWavelets layout (docs/CONVENTIONS.md);
 * its children are the four nodes (l + 1, 2ty + dy, 2tx + dx).  The light coefficients are
 * domain-wide indices face·N² + b.
 *
 * Invariants:
 *   1. A kept coefficient's node is the face's level-0 node or a child of a node with a kept
 *      coefficient (the kept set is a tree from the roots).
 *   2. A candidate rejected by the rank test is never offered again, nor is its subtree.
 *   3. All factorizations and solves are in double; results do not depend on the thread
 *      count. */
#ifndef TW_SOLVER_REFINE_REFINE_INTERNAL_H
#define TW_SOLVER_REFINE_REFINE_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/render/csr_internal.h"
#include "solver/observe/obs_internal.h"
#include "triwave/common.h"
#include "triwave/family.h"
#include "triwave/sphere.h"

struct tw_tensor;

/* ---- columns of M (columns.c) ------------------------------------------------------- */

/* How a tensor's columns are built (tw_system_desc.path). */
enum {
    TW_COLS_AUTO = 0,     /* the finest-level product when the tensor allows it, else its
                             entries */
    TW_COLS_ENTRIES = 1,  /* the tensor's entries (the batch walk of columns.c) */
    TW_COLS_FINE = 2      /* the finest-level product (columns_fine.c); refused when the
                             tensor does not allow it */
};

/* What the columns are built from. */
typedef struct tw_system_desc {
    tw_domain dom;                 /* the scene's domain; the light's level is dom.level */
    const tw_csr *v;               /* V rows, one per vertex (already cut to a budget) */
    const tw_csr *const *rho;      /* rho[w]: ρ̃ rows per vertex of view w, w < views */
    unsigned views;                /* views the observations may name */
    const tw_obs *obs;             /* the observations: row x of M is obs (vertex, view) x,
                                      or, with mix, pixel row x (solver/observe/pixels) */
    const struct tw_obs_mix *mix;  /* NULL, or the pixel model: M's rows are mix's pixel
                                      rows (obs->count = mix->rows), built from columns of
                                      its vertex samples (tw_obs_mix_columns) */
    struct tw_tensor *tensor;      /* tensor with F1 = V family, F3 = ρ̃ family, same L; NULL
                                      for the Haar closed form (haar V, light and ρ̃) */
    double eps;                    /* ignore tensor entries with |C| <= eps (0: all) */
    size_t cap_bytes;              /* memory cap of the column builder's working set */
    unsigned threads;              /* OpenMP threads */
    const char *label;             /* optional: the request for messages ("--budget-v 256
                                      ..."), e.g. when a subset tensor does not cover it */
    int path;                      /* TW_COLS_*: how tensor columns are built (0: auto) */
    void (*rows_done)(void *user); /* optional: called once, when the Haar closed form's
                                      cache holds every column; from then on the builder
                                      never reads v or rho again, so the caller may free
                                      them (the descriptor's pointers stay as they are) */
    void *rows_user;               /* its argument */
} tw_system_desc;

/* Builds columns M_:j on demand; borrows everything in the description, which must outlive
 * it. */
typedef struct tw_colsrc tw_colsrc;

/* What the column builder has done so far. */
typedef struct tw_colsrc_stats {
    uint64_t columns;              /* columns built */
    uint64_t columns_reused;       /* of which served from the cache of built columns */
    double seconds;                /* time spent building them */
    uint64_t blocks_read;          /* tensor blocks decoded (each counted once) */
    uint64_t bytes_compressed;     /* compressed bytes of those blocks */
    uint64_t bytes_decoded;        /* their decoded bytes */
    double decode_seconds;         /* time the tensor reader spent decoding for the builder */
    uint64_t blocks_total;         /* blocks in the tensor file (0 for the Haar path) */
    int fine;                      /* 1: tensor columns from the finest-level product */
} tw_colsrc_stats;

/* Creates a column builder for d (checks that the tensor fits the domain and the rows, and
 * that every observation's vertex and view exist; errors name what is wrong).  Fills *out
 * (tw_colsrc_destroy). */
tw_result tw_colsrc_create(const tw_system_desc *d, tw_colsrc **out, tw_error *err);

/* Fills cols[c·count + x] = M_x,j[c] for the n light indices j[0..n) (domain-wide), count =
 * d->obs->count; decodes only the tensor blocks whose slot-2 (level, type) those indices
 * have.  Tensor path: every column built is kept (up to d->cap_bytes of columns, first come)
 * and served again without touching the tensor, so the frames of a sequence, whose
 * observations share their (vertex, view) pairs, compute each column once.
 * TW_ERR_INVALID_ARGUMENT names an index ≥ faces·N². */
tw_result tw_colsrc_columns(tw_colsrc *cs, const uint32_t *j, size_t n, double *cols,
                            tw_error *err);

/* Copies the builder's counters into *st. */
void tw_colsrc_get_stats(const tw_colsrc *cs, tw_colsrc_stats *st);

/* Returns the light's family (slot 1 of the tensor, or haar for the closed form; borrowed,
 * valid while cs lives). */
const tw_family *tw_colsrc_light_family(const tw_colsrc *cs);

/* Returns the description cs was created from (borrowed copy inside cs). */
const tw_system_desc *tw_colsrc_desc(const tw_colsrc *cs);

/* Returns how the columns are built, for reports: "haar closed form", "finest-level product
 * (band N)" or "tensor entries (REASON the finest-level product is not used)" (borrowed,
 * valid while cs lives). */
const char *tw_colsrc_path(const tw_colsrc *cs);

/* Frees the builder; NULL is fine. */
void tw_colsrc_destroy(tw_colsrc *cs);

/* ---- refinement (refine.c, rank.c, solve.c) ---------------------------------------- */

typedef enum tw_refine_method {
    TW_REFINE_RANK = 1,       /* Algorithm 1: keep a candidate while M stays of full rank */
    TW_REFINE_MAGNITUDE = 2,  /* split the leaves whose coefficients are largest (Peers &
                                 Dutré 2005), same budget */
    TW_REFINE_FULL = 3,       /* least squares on every coefficient to max_level (dgelsd) */
    TW_REFINE_TIKHONOV = 4,   /* full, with ‖L‖² penalty λ (GCV or discrepancy) */
    TW_REFINE_GRADIENT = 5,   /* Adam on the light's texels from a uniform start, clamped at
                                 0 (what differentiable renderers do) */
    TW_REFINE_DATA = 6        /* the tree, a node kept when its wavelets are independent (rank
                                 test) and lower the misfit by more than noise would (BIC) */
} tw_refine_method;

/* How the rank tolerance τ is chosen. */
typedef enum tw_tol_rule {
    TW_TOL_FIXED = 0,         /* rank_tol as given */
    TW_TOL_DISCREPANCY = 1,   /* the largest τ of a grid whose solution fits the data to the
                                 noise level (known noise_sigma, or estimated) */
    TW_TOL_KFOLD = 2          /* the τ of a grid with the least k-fold held-out error */
} tw_tol_rule;

/* One refinement step, for --json and --trace. */
typedef struct tw_refine_step {
    unsigned step;            /* 0 = the roots */
    unsigned level;           /* deepest node level offered this step */
    size_t offered;           /* candidate coefficients offered */
    size_t kept;              /* of which kept */
    size_t columns;           /* columns of M after the step (its rank) */
    double cond;              /* condition estimate of M after the step */
    double residual;          /* ‖M L − b‖ / ‖b‖ over RGB after the solve */
    double misfit;            /* ‖M L − b‖² / (3·count·σ²) when σ is known or estimated,
                                 else 0 */
    double t_columns;         /* seconds building columns */
    double t_rank;            /* seconds in rank tests */
    double t_solve;           /* seconds solving */
    uint64_t bytes_decoded;   /* tensor bytes decoded so far */
} tw_refine_step;

/* Called after each step (may be NULL); returning nonzero stops the refinement. */
typedef int (*tw_refine_step_fn)(void *user, const tw_refine_step *step);

struct tw_refine_result;

/* What a refinement does. */
typedef struct tw_refine_opts {
    tw_refine_method method;  /* TW_REFINE_* */
    unsigned max_level;       /* deepest node level offered, < L (the finest wavelets) */
    size_t max_coeffs;        /* stop at this many kept coefficients (0: no cap) */
    double rank_tol;          /* τ for TW_TOL_FIXED, relative (refine.c documents to what) */
    double rank_tol_sigma;    /* τ_σ, the tolerance relative to σ_max (refine.c); 0: the same
                                 as τ (also when τ is chosen automatically) */
    tw_tol_rule tol_rule;     /* how τ is chosen */
    unsigned kfold;           /* folds of TW_TOL_KFOLD (default 5) */
    double noise_sigma;       /* absolute σ of the observations; < 0 unknown (estimated) */
    double lambda;            /* TW_REFINE_TIKHONOV: λ, < 0 chooses by GCV (or discrepancy
                                 when σ is known) */
    int nonneg;               /* enforce L ≥ 0 on the texels of the light */
    int unobserved_prior;     /* TW_PRIOR_* (coverage_internal.h): the prior on the directions
                                 no view sees in the tree methods' non-negative solve (0: none) */
    unsigned grad_steps;      /* TW_REFINE_GRADIENT: Adam steps (default 500) */
    double grad_lr;           /* TW_REFINE_GRADIENT: learning rate (default 0.02) */
    double grad_target;       /* TW_REFINE_GRADIENT: stop when the held-out error measure
                                 reaches this (0: run all steps) */
    const struct tw_refine_result *warm; /* frames: start from this result's tree (NULL:
                                            the roots) */
    unsigned threads;         /* OpenMP threads */
    size_t mem_cap;           /* bytes the solver may hold for M and its factors */
    tw_refine_step_fn on_step; /* progress / trace (may be NULL) */
    void *user;               /* passed to on_step */
} tw_refine_opts;

/* The recovered light and how it was found. */
typedef struct tw_refine_result {
    tw_domain dom;            /* the domain of the light */
    size_t n;                 /* coefficients kept */
    uint32_t *index;          /* n domain-wide light indices, ascending (owned) */
    double *coef;             /* 3·n RGB coefficients (owned) */
    double tol;               /* rank tolerance used */
    char tol_reason[256];     /* how τ (or λ) was chosen, for --json */
    double lambda;            /* Tikhonov λ used (0 otherwise) */
    size_t rank;              /* rank of the final M */
    double cond;              /* its condition estimate */
    double residual;          /* final ‖M L − b‖ / ‖b‖ */
    double sigma;             /* noise σ used (given or estimated), < 0 if none */
    int prior_applied;        /* 1: the unobserved directions' prior shaped the light */
    double prior_lambda;      /* its weight λ = σ²/s² (0: none) */
    int sigma_fallback;       /* 1: the given σ is below what the model can fit (model error
                                 above the noise): discrepancy fell back to the estimated σ,
                                 the data method used the fit's larger σ (callers warn) */
    size_t steps;             /* refinement steps (gradient: iterations) */
    tw_refine_step *trace;    /* steps entries (owned) */
    size_t negative_texels;   /* texels of the recovered light below 0 */
    double negative_energy;   /* Σ_neg |L|·Ω / Σ |L|·Ω over the domain */
    double texel_range[2];    /* smallest and largest texel value of the light (channels) */
    size_t nonfinite_texels;  /* NaN/Inf texel values of the light */
    double seconds;           /* wall time of tw_refine_run */
    double t_columns, t_rank, t_solve; /* where the time went */
    size_t mem_bytes;         /* peak bytes held for M and its factors */
} tw_refine_result;

/* Runs the refinement of opts->method on the columns of cs against the observations'
 * RGB (cs's d->obs), filling *res (tw_refine_result_free).  Errors: TW_ERR_INVALID_ARGUMENT
 * naming a bad option, TW_ERR_OUT_OF_MEMORY naming the size when mem_cap is too small, the
 * column builder's errors. */
tw_result tw_refine_run(tw_colsrc *cs, const tw_refine_opts *opts, tw_refine_result *res,
                        tw_error *err);

/* Frees what tw_refine_run put in *r and zeroes it; NULL or zeroed is fine. */
void tw_refine_result_free(tw_refine_result *r);

/* Writes the recovered light as per-texel RGB on r->dom (texels[3·t + c], t = face·N² +
 * row·N + col: the texel averages of the light function, tw_dwt2_reconstruct per face in
 * family fam, the light family). */
tw_result tw_refine_texels(const tw_refine_result *r, const tw_family *fam, double *texels,
                           tw_error *err);

#endif
