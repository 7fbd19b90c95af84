/* compare_internal.h — the difference between two renders of the same view: two images
 * (EXR, HDR, PFM) of one size, or two per-vertex PLYs (`red green blue`, optional `mask`) of
 * one vertex count, as twsolve render, refine and the observations write them.
 *
 * B is the reference.  Over the samples (pixels or vertices) that neither input masks out
 * (an EXR's alpha 0, a PLY's mask 0), with d = A − B per channel:
 *     rel_rms = ‖d‖₂ / ‖B‖₂     (all three channels of every sample pooled)
 *     max_abs = max |d|,  rel_max = max_abs / max |B|
 * Several views pool by summing ‖d‖² and ‖B‖² and taking the maxima over all of them, so
 * the pooled rel_rms weighs every sample once (not every view). */
#ifndef TW_SOLVER_COMPARE_INTERNAL_H
#define TW_SOLVER_COMPARE_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"

/* What a compared file holds. */
typedef enum tw_compare_kind {
    TW_COMPARE_IMAGE = 1, /* pixels of an EXR, HDR or PFM image, row 0 at the top */
    TW_COMPARE_PLY = 2    /* vertices of a PLY with per-vertex colours */
} tw_compare_kind;

/* One input, decoded.  Owns its arrays (tw_compare_input_free). */
typedef struct tw_compare_input {
    tw_compare_kind kind;
    size_t count;         /* samples: width·height pixels, or vertices */
    int width, height;    /* images: the size; PLYs: 0 */
    double *rgb;          /* 3·count linear values (a PLY's uchar colours divided by 255) */
    uint8_t *valid;       /* count flags: 0 where the file masks the sample out */
    size_t masked;        /* samples with valid 0 */
} tw_compare_input;

/* Running sums over one or more pairs (zero-initialize). */
typedef struct tw_compare_acc {
    size_t samples;       /* samples compared (valid in both inputs) */
    size_t masked;        /* samples left out (masked in either input) */
    double sum_d2;        /* Σ (A − B)² over samples and channels */
    double sum_b2;        /* Σ B² */
    double max_d;         /* max |A − B| */
    double max_b;         /* max |B| */
    size_t worst;         /* sample index of max_d in its pair (first one of equal values) */
    size_t worst_pair;    /* pair (0-based, in the order added) holding it */
    size_t pairs;         /* pairs added */
} tw_compare_acc;

/* The statistics of an accumulator (see the file comment); NaN where the reference is 0. */
typedef struct tw_compare_stats {
    size_t samples, masked;
    double rms;           /* sqrt(sum_d2 / (3·samples)) */
    double rms_ref;       /* sqrt(sum_b2 / (3·samples)) */
    double rel_rms;       /* rms / rms_ref */
    double max_abs;       /* max |A − B| */
    double rel_max;       /* max_abs / max |B| */
} tw_compare_stats;

/* Reads path into *in (zeroed first): a PLY when the file starts with "ply", else an image
 * through the io readers.  Errors name the file: TW_ERR_IO (unreadable), TW_ERR_CORRUPT (a
 * bad file, a NaN or infinite value, naming the sample), TW_ERR_UNSUPPORTED (a PLY without
 * red, green and blue, or with integer colours other than uchar), TW_ERR_OUT_OF_MEMORY. */
tw_result tw_compare_load(const char *path, tw_compare_input *in, tw_error *err);

/* Frees the arrays of in and zeroes it; NULL is ignored. */
void tw_compare_input_free(tw_compare_input *in);

/* Returns TW_OK when a and b can be compared sample by sample: the same kind and the same
 * size (width × height, or vertex count); else TW_ERR_INVALID_ARGUMENT naming both files
 * (pa, pb) and what differs. */
tw_result tw_compare_check(const char *pa, const tw_compare_input *a, const char *pb,
                           const tw_compare_input *b, tw_error *err);

/* Adds the pair (a, b), already checked by tw_compare_check, to *acc. */
void tw_compare_add(tw_compare_acc *acc, const tw_compare_input *a, const tw_compare_input *b);

/* Fills *st from *acc. */
void tw_compare_stats_of(const tw_compare_acc *acc, tw_compare_stats *st);

#endif
