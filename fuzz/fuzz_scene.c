/* fuzz_scene.c — libFuzzer harness for the scene reader (format/scene/scene_file.c): every
 * input is written to a private temporary file, opened as a scene, and its info, mesh arrays,
 * views, kept energies, coefficient chunks (ρ̃ of up to 8 views) and reference chunks are
 * all loaded (inputs that declare more than 64 MiB of decoded blocks are skipped, as in
 * fuzz_container.c).  Any crash,
 * sanitizer report, leak or hang is a bug (`make fuzz`, scripts/run_fuzz.sh). */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "triwave/container.h"
#include "triwave/scene.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static char fuzz_path[64];

/* Returns 1 when the container at fuzz_path declares at most 64 MiB of decoded blocks. */
static int fuzz_small_enough(void)
{
    tw_container *c;
    if (tw_container_open(fuzz_path, NULL, &c, NULL) != TW_OK) return 0;
    uint64_t total = 0;
    for (size_t i = 0; i < tw_container_block_count(c); i++) {
        tw_container_block_info b;
        if (tw_container_block_info_at(c, i, &b) == TW_OK) total += b.decoded_size;
    }
    tw_container_release(c);
    return total <= (64u << 20);
}

/* Opens the input as a scene and touches everything; see the file comment. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (!fuzz_path[0]) snprintf(fuzz_path, sizeof fuzz_path, "/tmp/tw_fuzz_scene_%ld.tws", (long)getpid());
    FILE *f = fopen(fuzz_path, "wb");
    if (!f) return 0;
    fwrite(data, 1, size, f);
    fclose(f);
    if (!fuzz_small_enough()) return 0;
    tw_scene *s;
    tw_error e;
    if (tw_scene_open(fuzz_path, &s, &e) != TW_OK) return 0;
    tw_scene_info in;
    in.size = sizeof in;
    tw_scene_get_info(s, &in);
    volatile float sink = 0;
    const float *p = tw_scene_positions(s), *n = tw_scene_normals(s);
    const float *kv = tw_scene_kept_energy(s, TW_SCENE_V), *kr = tw_scene_kept_energy(s, TW_SCENE_RHO);
    const uint32_t *t = tw_scene_triangles(s);
    for (uint64_t v = 0; v < in.vertex_count; v++)
        sink += p[3 * v + 2] + n[3 * v] + kv[v] + kr[v];
    for (uint64_t k = 0; k < 3 * in.triangle_count; k++) sink += (float)t[k];
    for (uint32_t view = 0; view < tw_scene_view_count(s); view++) {
        tw_scene_view cam;
        const float *kv_view = tw_scene_kept_energy_rho(s, view);
        if (tw_scene_get_view(s, view, &cam, &e) == TW_OK && kv_view)
            sink += (float)cam.fov_deg + kv_view[in.vertex_count - 1];
    }
    uint64_t chunks = tw_scene_chunk_count(s);
    for (uint64_t c = 0; c < chunks && c < 64; c++) {
        for (int sig = 0; sig < 2; sig++) {
            tw_scene_coeffs co;
            if (tw_scene_load_coeffs(s, (tw_scene_signal)sig, c, &co, &e) == TW_OK) {
                uint64_t nnz = co.offsets[co.vertex_count];
                for (uint64_t q = 0; q < nnz; q++) sink += co.value[q] + (float)co.index[q];
                tw_scene_coeffs_free(&co);
            }
        }
        for (uint32_t view = 1; view < tw_scene_view_count(s) && view < 8; view++) {
            tw_scene_coeffs co;
            if (tw_scene_load_rho(s, view, c, &co, &e) == TW_OK) {
                uint64_t nnz = co.offsets[co.vertex_count];
                for (uint64_t q = 0; q < nnz; q++) sink += co.value[q] + (float)co.index[q];
                tw_scene_coeffs_free(&co);
            }
        }
        tw_scene_reference r;
        if (tw_scene_load_reference(s, c, &r, &e) == TW_OK) {
            sink += r.escaped[r.texel_count * r.vertex_count - 1];
            tw_scene_reference_free(&r);
        }
    }
    tw_scene_release(s);
    return 0;
}
