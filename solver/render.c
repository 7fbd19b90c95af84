/* render.c — per-vertex drivers shared by `twsolve render` and `twsolve bench`: loading a
 * scene's coefficient rows and the (chunk-streamed, OpenMP) reference path. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/cli_internal.h"
#include "format/common/error_internal.h"
#include "solver/render_internal.h"

tw_result tw_scene_load_all(tw_scene *s, tw_scene_signal which, tw_csr *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    tw_scene_info info;
    memset(&info, 0, sizeof info);
    info.size = sizeof info;
    tw_result r = tw_scene_get_info(s, &info);
    if (r != TW_OK) return tw_error_set(err, r, "scene: cannot read its info");
    size_t rows = (size_t)info.vertex_count, total = (size_t)info.nnz[which];
    out->off = malloc((rows + 1) * sizeof *out->off);
    out->idx = malloc((total ? total : 1) * sizeof *out->idx);
    out->val = malloc((total ? total : 1) * sizeof *out->val);
    if (!out->off || !out->idx || !out->val) {
        tw_csr_free(out);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                            "scene: out of memory for %zu coefficients", total);
    }
    out->rows = rows;
    out->off[0] = 0;
    size_t o = 0, v = 0;
    uint64_t chunks = tw_scene_chunk_count(s);
    for (uint64_t c = 0; c < chunks; c++) {
        tw_scene_coeffs k;
        r = tw_scene_load_coeffs(s, which, c, &k, err);
        if (r != TW_OK) {
            tw_csr_free(out);
            return r;
        }
        size_t n = (size_t)k.offsets[k.vertex_count];
        if (k.first_vertex != v || v + k.vertex_count > rows || o + n > total) {
            tw_scene_coeffs_free(&k);
            tw_csr_free(out);
            return tw_error_set(err, TW_ERR_CORRUPT,
                                "scene: chunk %llu (first vertex %llu, %u rows, %zu entries) "
                                "does not continue vertex %zu / entry %zu of %zu",
                                (unsigned long long)c, (unsigned long long)k.first_vertex,
                                k.vertex_count, n, v, o, total);
        }
        memcpy(out->idx + o, k.index, n * sizeof *out->idx);
        memcpy(out->val + o, k.value, n * sizeof *out->val);
        for (uint32_t i = 0; i < k.vertex_count; i++) out->off[v + i + 1] = o + k.offsets[i + 1];
        o += n;
        v += k.vertex_count;
        tw_scene_coeffs_free(&k);
    }
    if (v != rows || o != total) {
        tw_csr_free(out);
        return tw_error_set(err, TW_ERR_CORRUPT,
                            "scene: chunks hold %zu vertices / %zu coefficients, info says "
                            "%zu / %zu", v, o, rows, total);
    }
    return TW_OK;
}

tw_result tw_render_reference(tw_scene *s, const tw_ref_grid *grid, const float *light_ref,
                              size_t stride, unsigned threads, double *rgb, double *seconds,
                              tw_progress *progress, tw_error *err)
{
    tw_scene_info info;
    memset(&info, 0, sizeof info);
    info.size = sizeof info;
    tw_result r = tw_scene_get_info(s, &info);
    if (r != TW_OK) return tw_error_set(err, r, "scene: cannot read its info");
    if (info.reference_level == 0)
        return tw_error_set(err, TW_ERR_NOT_FOUND,
                            "scene has no reference visibility (baked with "
                            "--reference-level 0): the reference path needs it");
    if (info.reference_level != grid->dom.level || info.domain.kind != grid->dom.kind)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "reference grid is %s level %u but the scene's reference "
                            "visibility is %s level %u", tw_domain_kind_name(grid->dom.kind),
                            grid->dom.level, tw_domain_kind_name(info.domain.kind),
                            info.reference_level);
    if (stride == 0) stride = 1;
    const float *pos = tw_scene_positions(s), *nrm = tw_scene_normals(s);
    double t0 = tw_now_seconds();
    uint64_t chunks = tw_scene_chunk_count(s);
    for (uint64_t c = 0; c < chunks; c++) {
        uint64_t first = c * info.chunk_vertices;
        uint64_t last = first + info.chunk_vertices;
        if (last > info.vertex_count) last = info.vertex_count;
        /* skip chunks holding no vertex of the stride */
        uint64_t next = (first + stride - 1) / stride * stride;
        if (next >= last) continue;
        tw_scene_reference ref;
        r = tw_scene_load_reference(s, c, &ref, err);
        if (r != TW_OK) return r;
        if (ref.texel_count != grid->texels || ref.first_vertex != first) {
            tw_scene_reference_free(&ref);
            return tw_error_set(err, TW_ERR_CORRUPT,
                                "scene: reference chunk %llu has %llu texels per row (want "
                                "%zu) or first vertex %llu (want %llu)",
                                (unsigned long long)c, (unsigned long long)ref.texel_count,
                                grid->texels, (unsigned long long)ref.first_vertex,
                                (unsigned long long)first);
        }
        long lo = (long)next, hi = (long)(first + ref.vertex_count), step = (long)stride;
#pragma omp parallel for schedule(dynamic, 4) num_threads(threads ? threads : 1)
        for (long v = lo; v < hi; v += step) {
            double n[3] = {nrm[3 * v], nrm[3 * v + 1], nrm[3 * v + 2]};
            double wo[3] = {info.eye[0] - pos[3 * v], info.eye[1] - pos[3 * v + 1],
                            info.eye[2] - pos[3 * v + 2]};
            double len = sqrt(wo[0] * wo[0] + wo[1] * wo[1] + wo[2] * wo[2]);
            if (len > 0) wo[0] /= len, wo[1] /= len, wo[2] /= len;
            else wo[0] = n[0], wo[1] = n[1], wo[2] = n[2];
            tw_reference_eval(grid, light_ref,
                              ref.escaped + (size_t)(v - (long)first) * ref.texel_count,
                              &info.brdf, n, wo, rgb + 3 * v);
        }
        tw_scene_reference_free(&ref);
        if (progress) tw_progress_update(progress, last);
    }
    if (seconds) *seconds = tw_now_seconds() - t0;
    return TW_OK;
}

