/* subset_internal.h — twgen subset: the face-index sets a scene can touch at some budgets
 * (cover.c) and the tensor file that keeps only the entries inside them (write.c).
 *
 * What "can touch" means is what `twsolve render` and `twsolve refine` compute, by the same
 * functions: V rows cut by tw_csr_truncate to budget_v, the ρ̃ rows of every view cut to
 * budget_rho, and the light (projected in the tensor's F2, tw_light_budget) — each reduced to
 * face indices b = index mod 4^L, because the tensor lives on one face. */
#ifndef TW_PRECOMPUTE_SUBSET_INTERNAL_H
#define TW_PRECOMPUTE_SUBSET_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"
#include "triwave/family.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

/* The three face-index sets of a subset, as flags. */
typedef struct tw_subset_cover {
    unsigned level;        /* L */
    size_t n2;             /* 4^L face indices */
    uint8_t *set[3];       /* per slot (0 V, 1 light, 2 ρ̃): n2 flags, 1 = covered (owned) */
    size_t count[3];       /* flags set per slot */
} tw_subset_cover;

/* What the sets are made from. */
typedef struct tw_subset_request {
    tw_scene *scene;              /* the scene (borrowed) */
    const tw_scene_info *info;    /* its info (domain, level) */
    size_t budget_v;              /* V coefficients kept per vertex (0 = as stored) */
    size_t budget_rho;            /* ρ̃ coefficients kept per vertex and view (0 = as stored) */
    const char *light;            /* environment map, or NULL: every light index */
    const tw_family *light_family; /* the tensor's F2 (the light is projected in it) */
    size_t budget_l;              /* light coefficients kept (0 = all) */
    int budget_per_face;          /* 1: budget_l per face */
    int clamp_negative;           /* 1: clamp negative light pixels instead of failing */
    int latlong;                  /* axes of a lat-long light (tw_latlong_convention) */
} tw_subset_request;

/* Builds the sets of q into *out (tw_subset_cover_free); errors of the scene and light
 * readers pass through with their messages. */
tw_result tw_subset_cover_make(const tw_subset_request *q, tw_subset_cover *out, tw_error *err);

/* Frees the sets; NULL or zeroed is fine. */
void tw_subset_cover_free(tw_subset_cover *c);

/* Fills bits (ceil(n2 / 8) bytes, zeroed by the caller) with slot s of c as the bitmap of
 * tw_tensor_subset_info. */
void tw_subset_cover_bits(const tw_subset_cover *c, unsigned s, uint8_t *bits);

/* Hashes the bytes of the file at path with tw_hash64 (memory-mapped) into *hash and its size
 * into *bytes; TW_ERR_IO names the file. */
tw_result tw_subset_hash_file(const char *path, uint64_t *hash, uint64_t *bytes, tw_error *err);

/* What tw_subset_write kept. */
typedef struct tw_subset_stats {
    size_t blocks_in, blocks_out;   /* stored tensor blocks in the source / the subset */
    uint64_t entries_in, entries_out; /* stored entries in the source / the subset */
} tw_subset_stats;

/* Writes to `out` (atomically) the subset of tensor src inside cover c: every stored entry
 * that some permutation the symmetry expands puts inside the three sets (materialized), or
 * every stored 1D factor entry that is the v- or u-factor of such an entry in some
 * orientation (separable); blocks left empty are not written.  Everything else — families,
 * L, ε, form, precision, creation parameters, placement, the block order and the order of
 * the entries kept — is the source's, plus the provenance prov (its cover pointers are
 * filled here from c).  progress (may be NULL) gets blocks done of total. */
tw_result tw_subset_write(tw_tensor *src, const tw_subset_cover *c, tw_tensor_subset_info *prov,
                          const char *out, unsigned threads, tw_progress_fn progress,
                          void *progress_user, tw_subset_stats *st, tw_error *err);

#endif
