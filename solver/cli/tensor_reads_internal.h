/* tensor_reads_internal.h — what a tensor-path run read of its tensor file, in the words
 * `twsolve render --json` and `twsolve refine --json` print it (tensor_reads.c). */
#ifndef TW_TWSOLVE_TENSOR_READS_INTERNAL_H
#define TW_TWSOLVE_TENSOR_READS_INTERNAL_H

#include <stdint.h>
#include <stdio.h>

struct tw_tensor;

/* The reads of one run: the stored blocks it needed (each once) and their sizes. */
typedef struct tw_cli_tensor_reads {
    uint64_t blocks;          /* stored blocks the run decoded */
    uint64_t blocks_total;    /* stored blocks in the file */
    uint64_t block_bytes;     /* their compressed streams in the file */
    uint64_t open_bytes;      /* the rest of the file, read or mapped by tw_tensor_open:
                                 header, table, metadata, block index, chunk table, padding */
    uint64_t bytes_read;      /* block_bytes + open_bytes */
    uint64_t file_bytes;      /* size of the file */
    uint64_t bytes_decoded;   /* decoded bytes of the needed blocks */
    double decode_seconds;    /* wall seconds spent decoding them */
} tw_cli_tensor_reads;

/* Fills *r for tensor t from the needed blocks' count and sizes (tw_contract_reads or the
 * refinement's column statistics) and the decoding time. */
void tw_cli_tensor_reads_fill(const struct tw_tensor *t, uint64_t blocks, uint64_t block_bytes,
                              uint64_t decoded_bytes, double decode_seconds,
                              tw_cli_tensor_reads *r);

/* Prints `"tensor_reads": {...}` (no separator around it) to fp: blocks_needed, blocks_total,
 * bytes_read, file_bytes, fraction_read (bytes_read / file_bytes), block_bytes_read,
 * open_bytes, bytes_decoded, decode_seconds. */
void tw_cli_tensor_reads_json(FILE *fp, const tw_cli_tensor_reads *r);

#endif
