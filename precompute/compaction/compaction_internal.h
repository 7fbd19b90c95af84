/* compaction_internal.h — energy compaction of an image per wavelet family (compaction.c),
 * what `twgen compaction` measures and prints. */
#ifndef TW_COMPACTION_INTERNAL_H
#define TW_COMPACTION_INTERNAL_H

#include <stddef.h>

#include "triwave/common.h"
#include "triwave/family.h"

/* Compaction figures of one family on one image.  "Energy" is Σ c_b² over b >= 1: the mean
 * (b = 0, φ_0·φ_0) is always kept and counted in neither numbers nor errors. */
typedef struct tw_compaction {
    size_t need[3];     /* detail coefficients needed for 99%, 99.9%, 99.99% of the energy */
    double err_top[2];  /* ||f − f_K|| / ||f − mean|| keeping the top 1% / 5% of all
                         * coefficients (K = ceil(p·4^L) − 1 details plus the mean),
                         * measured in pixels after tw_dwt2_reconstruct */
    double energy;      /* Σ_{b>=1} c_b² (= ∫(f − mean)² by Parseval) */
} tw_compaction;

/* Fills tw_compaction for the 2^L × 2^L pixels img (unchanged) under family f; allocates
 * its own scratch.  Returns TW_OK, TW_ERR_OUT_OF_MEMORY or TW_ERR_INVALID_ARGUMENT. */
tw_result tw_compaction_measure(const tw_family *f, const double *img, unsigned L,
                                tw_compaction *out);

/* Writes the built-in test image of 2^L × 2^L pixels into img, sampled at pixel centres:
 * smooth periodic waves and a bump, plus a disc, a thin wavy line and a small square as
 * edges; values in about [0, 1.3]. */
void tw_compaction_test_image(double *img, unsigned L);

#endif
