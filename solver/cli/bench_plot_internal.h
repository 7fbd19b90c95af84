/* bench_plot_internal.h — the rows of `twsolve bench` and their reports: the Markdown
 * summary table and the SVG error-against-time plot (bench_plot.c). */
#ifndef TW_BENCH_PLOT_INTERNAL_H
#define TW_BENCH_PLOT_INTERNAL_H

#include <stdint.h>
#include <stdio.h>

#include "triwave/common.h"

/* One measured configuration. */
typedef struct bench_row {
    char mesh[128];        /* mesh file the scene was baked from (base name) */
    char light[128];       /* light file (base name) */
    char label[200];       /* "family_v/family_l/family_rho", "(tree)" for the Haar path */
    char path[16];         /* "tensor" or "haar" */
    char fv[64], fl[64], fr[64]; /* families of V, L, ρ̃ */
    unsigned level;        /* L */
    long bv, br, bl;       /* budgets (0 = all) */
    double eps;            /* ε of the tensor path */
    size_t vertices;       /* vertices evaluated */
    double nnz_v, nnz_rho; /* mean coefficients per vertex */
    double cells;          /* tensor path: mean cells of M multiplied per vertex (0: Haar) */
    size_t light_kept;     /* light coefficients kept */
    double setup_s;        /* light projection + contraction seconds */
    double eval_s;         /* vertex loop seconds */
    double us_per_vertex;  /* microseconds per vertex, wall clock with all threads */
    double cpu_us;         /* CPU microseconds per vertex (summed over threads): what one
                              core spends; robust when other processes load the machine */
    double err;            /* relative RMS error against the reference */
    uint64_t blocks;       /* tensor path: stored blocks this configuration's contraction
                              decodes (computed from its selection, not from a cache) */
    uint64_t blocks_total; /* stored blocks in the tensor file */
    uint64_t bytes_comp;   /* their compressed bytes read from the file */
    uint64_t bytes_dec;    /* their decoded bytes */
    uint64_t tensor_bytes; /* tensor file size */
    uint64_t bytes_read;   /* bytes_comp + the part of the file every open reads (header,
                              table, metadata, block index, padding: tensor_reads_internal.h) */
    double decode_s;       /* seconds the (shared) contraction spent decoding tensor chunks */
    unsigned threads;      /* threads of the vertex loop */
} bench_row;

/* Returns the size of the file at path, or 0 when it cannot be stat'ed. */
uint64_t bench_file_size(const char *path);

/* Prints the summary table (per mesh and light, per label: smallest error, fastest within
 * 1% and within 5%, by CPU time per vertex) to fp as Markdown. */
void bench_print_table(FILE *fp, const bench_row *rows, size_t n);

/* Writes the summary table to path (atomic); returns 0 or -1 with err filled. */
int bench_write_table(const char *path, const bench_row *rows, size_t n, tw_error *err);

/* Writes the SVG plot (one panel per mesh and light; log-log relative RMS error against µs
 * per vertex (CPU time); per label all points and the Pareto front) to path (atomic). */
int bench_write_svg(const char *path, const bench_row *rows, size_t n, tw_error *err);

#endif
