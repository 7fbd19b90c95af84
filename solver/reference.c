/* reference.c — the ground-truth path: B = Σ_texels V·L·ρ·cos⁺·Ω at the reference level,
 * from the scene's reference visibility, the light resampled at that level and the BRDF
 * evaluated directly.  No wavelets, no tensor: every error figure is measured against it. */
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/render_internal.h"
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
