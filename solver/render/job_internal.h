/* job_internal.h — one wavelet-domain render as a request: check that scene and tensor fit,
 * project and budget the light, prepare the Haar table or contract the tensor, run the vertex
 * loop, and report what it measured (job.c). */
#ifndef TW_SOLVER_JOB_INTERNAL_H
#define TW_SOLVER_JOB_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/render/contract_internal.h"
#include "solver/render/csr_internal.h"
#include "triwave/common.h"
#include "triwave/scene.h"

enum { TW_PATH_TENSOR = 1, TW_PATH_HAAR = 2, TW_PATH_REFERENCE = 3 };

/* Everything one wavelet-domain render needs; rows already cut to their budgets. */
typedef struct tw_render_request {
    int path;                     /* TW_PATH_TENSOR or TW_PATH_HAAR */
    const tw_scene_info *info;    /* the scene's settings (domain, families) */
    const tw_csr *v;              /* V rows, one per vertex */
    const tw_csr *rho;            /* ρ̃ rows, one per vertex */
    struct tw_tensor *tensor;     /* tensor path: the tensor file */
    const float *texels;          /* light, per-texel RGB at the scene's domain and level */
    size_t budget_l;              /* light coefficients kept (0 = all) */
    int budget_per_face;          /* 1: budget_l per face, 0: over the whole domain */
    double eps;                   /* tensor path: extra |C| threshold (0 = the file's) */
    size_t cap_bytes;             /* tensor path: memory cap of the contraction per pass */
    size_t stride;                /* evaluate every stride-th vertex (1 = all) */
    unsigned threads;             /* OpenMP threads of the vertex loop */
    double min_seconds;           /* repeat the vertex loop until this much time has passed
                                     and report the fastest pass (0 = one pass) */
    tw_contracted *reuse;         /* tensor path, optional: an empty one (m NULL) receives the
                                     contraction and is kept for the caller (who frees it);
                                     a filled one is used as is (same light, budget_l, eps,
                                     and rows that are subsets of the ones it was built for) */
    const tw_csr *plan_v;         /* optional: rows whose index sets the contraction covers */
    const tw_csr *plan_rho;       /*   (supersets of v, rho; NULL = v, rho) */
    const char *label;            /* optional: the request for messages ("view 0, --budget-v
                                     256, ..."), e.g. when a subset tensor does not cover it */
} tw_render_request;

/* What a render measured. */
typedef struct tw_render_stats {
    double setup_seconds;         /* light projection + Haar prep or tensor contraction */
    double eval_seconds;          /* the per-vertex loop, wall (fastest pass) */
    double eval_cpu_seconds;      /* the per-vertex loop, CPU time of all threads (fastest) */
    unsigned passes_timed;        /* passes of the vertex loop that were timed */
    size_t evaluated;             /* vertices evaluated */
    size_t light_kept;            /* light coefficients after the budget */
    uint64_t nnz_v, nnz_rho;      /* coefficients in the evaluated rows */
    uint64_t cells;               /* tensor path: cells of M multiplied (tw_contracted_cells);
                                     Haar path: 0 */
    uint64_t tensor_visited;      /* tensor entries visited by the contraction */
    uint64_t tensor_used;         /* of which contributed */
    size_t m_rows, m_cols;        /* size of the contracted M per face */
    unsigned passes;              /* face groups of the contraction's memory cap */
    double decode_seconds;        /* tensor path: time the contraction spent decoding blocks */
    tw_contract_reads reads;      /* tensor path: the blocks a contraction of this request's
                                     own V and ρ̃ sets reads (also when a shared contraction
                                     built for supersets was reused) */
} tw_render_stats;

/* Checks that a tensor fits a scene: same L, F1 = V family, F3 = ρ̃ family (filters compared);
 * TW_ERR_INVALID_ARGUMENT naming both sides otherwise. */
tw_result tw_render_check_tensor(struct tw_tensor *t, const tw_scene_info *info, tw_error *err);

/* Runs one wavelet-domain render into rgb[3·vertex] (rows not evaluated are untouched). */
tw_result tw_render_run(const tw_render_request *q, double *rgb, tw_render_stats *st,
                        tw_error *err);

#endif
