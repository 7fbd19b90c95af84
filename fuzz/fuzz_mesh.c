/* fuzz_mesh.c — libFuzzer harness for the OBJ and PLY readers (io/mesh*.c).  scripts/run_fuzz.sh
 * links only the format/ sources, so the three reader files are compiled into this harness
 * directly; they depend on nothing but libc and format/common.  Every input is parsed as OBJ,
 * as PLY and by content; a parsed mesh must satisfy the invariants of io/mesh.h (indices in
 * range, finite positions, unit normals), else the harness aborts. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>

#include "io/mesh.c"
#include "io/mesh_obj.c"
#include "io/mesh_ply.c"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Aborts unless m keeps the invariants of io/mesh.h. */
static void fuzz_check(const tw_mesh *m)
{
    for (uint64_t k = 0; k < 3 * (uint64_t)m->triangle_count; k++)
        if (m->triangles[k] >= m->vertex_count) abort();
    for (uint64_t v = 0; v < m->vertex_count; v++) {
        const float *p = m->positions + 3 * v, *n = m->normals + 3 * v;
        if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2])) abort();
        double l = sqrt((double)n[0] * n[0] + (double)n[1] * n[1] + (double)n[2] * n[2]);
        if (fabs(l - 1.0) > 1e-4) abort();
    }
}

/* Parses the input three ways; see the file comment. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    tw_mesh_format fmts[3] = {TW_MESH_OBJ, TW_MESH_PLY, TW_MESH_AUTO};
    for (int k = 0; k < 3; k++) {
        tw_mesh m;
        tw_error e;
        if (tw_mesh_parse("fuzz", (const char *)data, size, fmts[k], &m, &e) == TW_OK) {
            fuzz_check(&m);
            tw_mesh_free(&m);
        }
    }
    return 0;
}
