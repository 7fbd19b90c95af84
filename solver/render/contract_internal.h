/* contract_internal.h — the tensor-file path's setup: the light contracted with C_ijk from a
 * memory-mapped tensor, M_f[i][k] = Σ_j C_ijk L_j, restricted to the V rows and ρ̃ columns
 * the scene uses (render_tensor.c); its per-vertex evaluation is bilinear_internal.h. */
#ifndef TW_SOLVER_CONTRACT_INTERNAL_H
#define TW_SOLVER_CONTRACT_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "solver/render/csr_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/common.h"

struct tw_tensor;

/* The light contracted with a tensor, restricted to the basis indices the scene uses:
 * M_f[r][c] = Σ_j C(i_r, j, k_c) L_{f,j} for each face f, row r over the V indices and column
 * c over the ρ̃ indices that occur in any vertex.  Built by one pass over the selected
 * tensor blocks, each decoded once, serving every group of faces the memory cap makes. */
/* Doubles per cell of the contracted light: RGB and a zero pad, so a cell is one aligned
 * 32-byte load for the vector kernel. */
#define TW_M_CELL 4

/* What a contraction reads from the tensor file: the stored blocks its selections name, each
 * counted once however many passes read it, with their sizes from tw_tensor_block_info_at.
 * Computed from the selections, so it is what the contraction needs whatever the tensor
 * handle has cached. */
typedef struct tw_contract_reads {
    uint64_t blocks;         /* distinct stored blocks the contraction decodes */
    uint64_t blocks_total;   /* stored blocks in the file */
    uint64_t stored_bytes;   /* their bytes in the file (compressed streams) */
    uint64_t decoded_bytes;  /* their bytes once decoded */
} tw_contract_reads;

typedef struct tw_contracted {
    unsigned faces;       /* faces of the domain */
    unsigned level;       /* L */
    size_t n2;            /* N² = 4^L basis functions per face (a power of two: the kernels
                             split indices with a shift and a mask) */
    int32_t *row_of;      /* n2: row of face index b in M, or −1 (owned) */
    int32_t *col_of;      /* n2: column of face index b in M, or −1 (owned) */
    size_t rows, cols;    /* |U_V|, |U_ρ| */
    double *m;            /* faces·rows·cols·TW_M_CELL, M_f[(r·cols + c)·TW_M_CELL + ch],
                             ch < 3; the fourth double of a cell is 0 (owned, 64-B aligned) */
    uint64_t visited;     /* tensor entries visited while contracting */
    uint64_t used;        /* entries that contributed */
    unsigned passes;      /* face groups of the memory cap (one read of the tensor serves
                             them all) */
    double seconds;       /* contraction wall time */
    double decode_seconds; /* of which decoding tensor chunks (tw_tensor_decode_seconds) */
    uint64_t bytes_decoded; /* bytes the tensor handle decoded meanwhile (its counter) */
    tw_contract_reads reads; /* the blocks the contraction read */
} tw_contracted;

/* Contracts `light` (coefficients in the tensor's F2) with tensor t for the index sets used
 * by the V rows `v` and ρ̃ rows `rho` (domain-wide indices); memory of M is capped at
 * cap_bytes per face group (faces are grouped to fit; a single face larger than the cap fails
 * with TW_ERR_OUT_OF_MEMORY naming the size).  Only blocks whose (level, type) pair in every
 * slot is one the used sets hold (V in slot 0, the group's nonzero light coefficients in slot
 * 1, ρ̃ in slot 2, under some permutation the symmetry allows) are decompressed, each once
 * however many face groups there are.  Entries with |C| <= eps are ignored (eps 0: all that the
 * file holds).  Fills *out (free with tw_contracted_free). */
tw_result tw_contract_light(struct tw_tensor *t, const tw_light *light, const tw_csr *v,
                            const tw_csr *rho, double eps, size_t cap_bytes,
                            tw_contracted *out, tw_error *err);

/* Fills *out with the blocks tw_contract_light would read for these index sets, light and cap
 * (the same face groups and selections) without decoding any; fails as tw_contract_light
 * does on a level mismatch or a face over the cap. */
tw_result tw_contract_plan_reads(struct tw_tensor *t, const tw_light *light, const tw_csr *v,
                                 const tw_csr *rho, size_t cap_bytes, tw_contract_reads *out,
                                 tw_error *err);

/* Frees the contraction; NULL or zeroed is fine. */
void tw_contracted_free(tw_contracted *m);

/* Returns the number of cells of M that tw_contracted_eval multiplies for one vertex: per
 * face, the V entries with a row times the ρ̃ entries with a column.  The work measure of
 * the bilinear form (the Haar merge's is the nodes, nv + nr). */
uint64_t tw_contracted_cells(const tw_contracted *m, const uint32_t *vi, size_t nv,
                             const uint32_t *ri, size_t nr);

struct tw_tensor_select;

/* Sets slot s of a tensor block selection to the (level, 2D type) pairs of the face indices
 * b < n2 flagged in used (tw_basis2_decode at level L); none flagged selects nothing in that
 * slot.  The test every caller that decodes only the blocks a set can touch applies. */
void tw_contract_narrow_slot(struct tw_tensor_select *sel, unsigned s, const uint8_t *used,
                             size_t n2, unsigned L);

#endif
