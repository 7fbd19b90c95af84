/* run_internal.h — one tensor job as twgen runs it (run.c): families resolved, generator
 * driven into the tensor writer, summary for the console, JSON and the manifest.  Shared by
 * the tensor command (single and batch, precompute/cli/tensor_cmd.c) and the benchmarks. */
#ifndef TW_TENSOR_RUN_INTERNAL_H
#define TW_TENSOR_RUN_INTERNAL_H

#include <stdint.h>
#include <stdio.h>

#include "precompute/tensor/generate_internal.h"
#include "triwave/family.h"
#include "triwave/tensor.h"

/* What to make. */
typedef struct tw_tensor_spec {
    const char *family[3];   /* family specs (built-in name or filter file) for i, j, k */
    unsigned levels;         /* L */
    double eps;              /* ε */
    tw_tensor_form form;     /* separable or materialized */
    tw_precision precision;  /* f32 or f64 */
    unsigned threads;        /* threads for generation and compression */
    uint32_t shard_index;    /* shard i of n (0 of 1 = whole job) */
    uint32_t shard_count;
    int quiet;               /* no progress bar */
} tw_tensor_spec;

/* What a run produced. */
typedef struct tw_tensor_outcome {
    tw_gen_summary gen;      /* generator summary */
    uint64_t entries;        /* entries written */
    uint64_t bytes;          /* file size */
    double seconds;          /* wall time */
    char families[3][128];   /* family display names */
    char stored_prune[512];  /* verified present file: its stored prune_2d JSON object, or "" */
} tw_tensor_outcome;

/* Generates one tensor file at path.  Returns TW_OK or an error with err filled (the file
 * is then not created). */
tw_result tw_tensor_run(const tw_tensor_spec *spec, const char *path, tw_tensor_outcome *out,
                        tw_error *err);

/* Writes the prune report as a JSON object (no trailing newline). */
void tw_tensor_json_stats(FILE *fp, const tw_prune_stats *s);

#endif
