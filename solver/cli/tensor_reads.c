/* tensor_reads.c — the tensor file accounting of --json (tensor_reads_internal.h). */
#include "solver/cli/tensor_reads_internal.h"

#include "triwave/tensor.h"

/* Fills the reads; see tensor_reads_internal.h. */
void tw_cli_tensor_reads_fill(const tw_tensor *t, uint64_t blocks, uint64_t block_bytes,
                              uint64_t decoded_bytes, double decode_seconds,
                              tw_cli_tensor_reads *r)
{
    uint64_t all = 0;
    size_t n = tw_tensor_block_count(t);
    for (size_t b = 0; b < n; b++) {
        tw_tensor_block_info bi;
        if (tw_tensor_block_info_at(t, b, &bi) == TW_OK) all += bi.stored_bytes;
    }
    uint64_t file = tw_container_file_size(tw_tensor_container(t));
    *r = (tw_cli_tensor_reads){.blocks = blocks, .blocks_total = n, .block_bytes = block_bytes,
                               .open_bytes = file > all ? file - all : 0, .file_bytes = file,
                               .bytes_decoded = decoded_bytes, .decode_seconds = decode_seconds};
    r->bytes_read = r->block_bytes + r->open_bytes;
}

/* Prints the reads as JSON; see tensor_reads_internal.h. */
void tw_cli_tensor_reads_json(FILE *fp, const tw_cli_tensor_reads *r)
{
    fprintf(fp, "\"tensor_reads\": {\"blocks_needed\": %llu, \"blocks_total\": %llu, "
            "\"bytes_read\": %llu, \"file_bytes\": %llu, \"fraction_read\": %.6f, "
            "\"block_bytes_read\": %llu, \"open_bytes\": %llu, \"bytes_decoded\": %llu, "
            "\"decode_seconds\": %.6f}", (unsigned long long)r->blocks,
            (unsigned long long)r->blocks_total, (unsigned long long)r->bytes_read,
            (unsigned long long)r->file_bytes,
            r->file_bytes ? (double)r->bytes_read / (double)r->file_bytes : 0.0,
            (unsigned long long)r->block_bytes, (unsigned long long)r->open_bytes,
            (unsigned long long)r->bytes_decoded, r->decode_seconds);
}
