/* reference.c — the ground-truth path: B = Σ_texels V·L·ρ·cos⁺·Ω at the reference level,
 * from the scene's reference visibility, the light resampled at that level and the BRDF
 * evaluated directly.  No wavelets, no tensor: every error figure is measured against it. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "solver/render/reference_internal.h"
#include "triwave/scene.h"

tw_result tw_ref_grid_create(const tw_domain *dom, unsigned sub, tw_ref_grid *out,
                             tw_error *err)
{
    memset(out, 0, sizeof *out);
    if (sub < 1 || sub > 8)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "reference: sub-texels per side %u not in [1, 8]", sub);
    unsigned faces = tw_domain_faces(dom), N = tw_domain_side(dom);
    size_t texels = tw_domain_texels(dom), ns = (size_t)sub * sub;
    out->dir = malloc(texels * ns * 3 * sizeof *out->dir);
    out->omega = malloc(texels * ns * sizeof *out->omega);
    if (!out->dir || !out->omega) {
        tw_ref_grid_free(out);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                            "reference: out of memory for %zu texels", texels);
    }
    out->dom = *dom;
    out->texels = texels;
    out->sub = sub;
    double h = 1.0 / ((double)N * sub);
    for (unsigned f = 0; f < faces; f++)
        for (unsigned row = 0; row < N; row++)
            for (unsigned col = 0; col < N; col++) {
                size_t t = ((size_t)f * N + row) * N + col;
                for (unsigned a = 0; a < sub; a++)
                    for (unsigned b = 0; b < sub; b++) {
                        size_t s = t * ns + a * sub + b;
                        double v0 = (row * (double)sub + a) * h, u0 = (col * (double)sub + b) * h;
                        double d[3];
                        tw_domain_to_dir(dom, f, u0 + 0.5 * h, v0 + 0.5 * h, d);
                        for (int c = 0; c < 3; c++) out->dir[3 * s + c] = (float)d[c];
                        out->omega[s] = (float)tw_domain_rect_solid_angle(dom, f, u0, v0,
                                                                          u0 + h, v0 + h);
                    }
            }
    return TW_OK;
}

void tw_ref_grid_free(tw_ref_grid *g)
{
    if (!g) return;
    free(g->dir);
    free(g->omega);
    g->dir = NULL;
    g->omega = NULL;
}

void tw_reference_eval(const tw_ref_grid *g, const float *light, const uint8_t *escaped,
                       const tw_brdf *brdf, const double n[3], const double wo[3],
                       double out[3])
{
    size_t ns = (size_t)g->sub * g->sub;
    double a0 = 0, a1 = 0, a2 = 0;
    int lambert = brdf->model == TW_BRDF_LAMBERT;
    double lam = 0;
    if (lambert) {
        double wi[3] = {n[0], n[1], n[2]};
        lam = tw_brdf_eval(brdf, n, wo, wi); /* constant albedo/π above the horizon */
    }
    for (size_t t = 0; t < g->texels; t++) {
        double vis = escaped ? escaped[t] * (1.0 / 255.0) : 1.0;
        if (vis == 0) continue;
        double w = 0;
        for (size_t s = t * ns; s < (t + 1) * ns; s++) {
            const float *d = g->dir + 3 * s;
            double wi[3] = {d[0], d[1], d[2]};
            double c = n[0] * wi[0] + n[1] * wi[1] + n[2] * wi[2];
            if (c <= 0) continue;
            double rho = lambert ? lam : tw_brdf_eval(brdf, n, wo, wi);
            w += rho * c * g->omega[s];
        }
        if (w == 0) continue;
        w *= vis;
        a0 += w * light[3 * t], a1 += w * light[3 * t + 1], a2 += w * light[3 * t + 2];
    }
    out[0] = a0, out[1] = a1, out[2] = a2;
}

tw_result tw_render_reference(tw_scene *s, const tw_ref_job *job, double *rgb, double *seconds,
                              tw_error *err)
{
    tw_scene_info info;
    memset(&info, 0, sizeof info);
    info.size = sizeof info;
    tw_result r = tw_scene_get_info(s, &info);
    if (r != TW_OK) return tw_error_set(err, r, "scene: cannot read its info");
    const tw_ref_grid *grid = job->grid;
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
    const double *eye = job->eye ? job->eye : info.eye;
    size_t stride = job->stride ? job->stride : 1;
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
#pragma omp parallel for schedule(dynamic, 4) num_threads(job->threads ? job->threads : 1)
        for (long v = lo; v < hi; v += step) {
            double n[3] = {nrm[3 * v], nrm[3 * v + 1], nrm[3 * v + 2]};
            double wo[3] = {eye[0] - pos[3 * v], eye[1] - pos[3 * v + 1],
                            eye[2] - pos[3 * v + 2]};
            double len = sqrt(wo[0] * wo[0] + wo[1] * wo[1] + wo[2] * wo[2]);
            if (len > 0) wo[0] /= len, wo[1] /= len, wo[2] /= len;
            else wo[0] = n[0], wo[1] = n[1], wo[2] = n[2];
            tw_reference_eval(grid, job->light,
                              ref.escaped + (size_t)(v - (long)first) * ref.texel_count,
                              &info.brdf, n, wo, rgb + 3 * v);
        }
        tw_scene_reference_free(&ref);
        if (job->progress && job->progress(job->progress_user, last, info.vertex_count))
            return TW_STOPPED; /* the caller asked to stop: rows not reached are untouched */
    }
    if (seconds) *seconds = tw_now_seconds() - t0;
    return TW_OK;
}
