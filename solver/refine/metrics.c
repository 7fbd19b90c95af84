/* metrics.c — what a recovered light is worth beyond the views it was fitted to:
 * the light error of both maps low-passed to a coarse level, and the transfer error on
 * probe spheres the solve never saw.
 *
 * Why these.  A rough material blurs the light: the views constrain its low frequencies and
 * hardly any detail, so the light error at the scene's level stays near that of a black
 * map (1.0) even when relighting is excellent.  The coarse error asks whether the broad
 * distribution (where the sky, the sun, the windows are) is right; the probes ask what a
 * user does with the light: render new objects.  Lambert and GGX 0.3 probes see about as
 * much detail as the training material; GGX 0.1 sees more than a rough scene could reveal,
 * so its error is expected to be larger.
 *
 * The probes.  A unit sphere, no occluder (V = 1), seen orthographically along the mean
 * training direction d: PROBE_RES × PROBE_RES pixels over [−1, 1]², those inside the disk,
 * each with normal n = x·u + y·v + √(1 − x² − y²)·d (u, v completing d to a frame) and view
 * direction d; radiance = tw_reference_eval (the reference integrator: Σ_t L_t ρ cos⁺ Ω_t
 * over the texels, the BRDF evaluated directly).  Error = relative RMS over pixels and RGB,
 * recovered light against true light. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/refine/metrics_internal.h"
#include "solver/render/reference_internal.h"

#define PROBE_RES 16 /* pixels across a probe (~200 inside the disk) */

static const char *const probe_spec[TW_REFINE_PROBES] = {"lambert", "ggx:0.3", "ggx:0.1"};
static const char *const probe_name[TW_REFINE_PROBES] = {"lambert", "ggx0.3", "ggx0.1"};

const char *tw_refine_probe_name(unsigned p)
{
    return p < TW_REFINE_PROBES ? probe_name[p] : "unknown";
}

/* Averages the per-texel light a (dom's level) down to `level` into out (3 per coarse
 * texel), weighting by solid angle. */
static void coarse_light(const tw_domain *dom, const float *a, unsigned level, double *out)
{
    unsigned faces = tw_domain_faces(dom), n = tw_domain_side(dom);
    unsigned k = n >> level, nc = n / k;
    size_t nt = (size_t)faces * nc * nc;
    double *w = calloc(nt, sizeof *w);
    memset(out, 0, 3 * nt * sizeof *out);
    for (unsigned f = 0; f < faces; f++)
        for (unsigned row = 0; row < n; row++)
            for (unsigned col = 0; col < n; col++) {
                double om = tw_domain_texel_solid_angle(dom, f, row, col);
                size_t t = ((size_t)f * n + row) * n + col;
                size_t c = ((size_t)f * nc + row / k) * nc + col / k;
                for (int ch = 0; ch < 3; ch++) out[3 * c + ch] += om * a[3 * t + ch];
                if (w) w[c] += om;
            }
    for (size_t c = 0; w && c < nt; c++)
        for (int ch = 0; ch < 3; ch++) out[3 * c + ch] = w[c] > 0 ? out[3 * c + ch] / w[c] : 0;
    free(w);
}

double tw_refine_light_error_coarse(const tw_domain *dom, const float *a, const float *b,
                                    unsigned level)
{
    if (level > dom->level) level = dom->level;
    tw_domain cd;
    tw_domain_init(&cd, dom->kind, level);
    size_t nt = tw_domain_texels(&cd);
    double *ca = malloc(3 * nt * sizeof *ca), *cb = malloc(3 * nt * sizeof *cb);
    double num = 0, den = 0;
    if (ca && cb) {
        coarse_light(dom, a, level, ca);
        coarse_light(dom, b, level, cb);
        unsigned faces = tw_domain_faces(&cd), n = tw_domain_side(&cd);
        size_t t = 0;
        for (unsigned f = 0; f < faces; f++)
            for (unsigned row = 0; row < n; row++)
                for (unsigned col = 0; col < n; col++, t++) {
                    double om = tw_domain_texel_solid_angle(&cd, f, row, col);
                    for (int ch = 0; ch < 3; ch++) {
                        double d = ca[3 * t + ch] - cb[3 * t + ch];
                        num += om * d * d;
                        den += om * cb[3 * t + ch] * cb[3 * t + ch];
                    }
                }
    }
    free(ca), free(cb);
    return den > 0 ? sqrt(num / den) : sqrt(num);
}

void tw_refine_view_direction(tw_scene *scene, const unsigned *views, size_t n, double d[3])
{
    d[0] = d[1] = 0, d[2] = 1;
    double acc[3] = {0, 0, 0};
    for (size_t i = 0; i < n; i++) {
        tw_scene_view v;
        if (tw_scene_get_view(scene, views[i], &v, NULL) != TW_OK) continue;
        double e[3] = {v.eye[0] - v.target[0], v.eye[1] - v.target[1], v.eye[2] - v.target[2]};
        double len = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
        for (int c = 0; len > 0 && c < 3; c++) acc[c] += e[c] / len;
    }
    double len = sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]);
    if (len > 1e-9)
        for (int c = 0; c < 3; c++) d[c] = acc[c] / len;
}

tw_result tw_refine_transfer(const double dir[3], const tw_domain *fine, const float *truth_fine,
                             const float *rec_fine, unsigned level, unsigned threads,
                             double out[TW_REFINE_PROBES], tw_error *err)
{
    if (level > fine->level) level = fine->level;
    tw_domain dom;
    tw_domain_init(&dom, fine->kind, level);
    size_t nt = tw_domain_texels(&dom);
    double *dt = malloc(3 * nt * sizeof *dt), *dr = malloc(3 * nt * sizeof *dr);
    float *truth = malloc(3 * nt * sizeof *truth), *rec = malloc(3 * nt * sizeof *rec);
    tw_ref_grid g = {0};
    tw_result r = dt && dr && truth && rec ? tw_ref_grid_create(&dom, 1, &g, err)
                                           : tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of "
                                                          "memory for the probe lights");
    if (r == TW_OK) {
        coarse_light(fine, truth_fine, level, dt);
        coarse_light(fine, rec_fine, level, dr);
        for (size_t e = 0; e < 3 * nt; e++) truth[e] = (float)dt[e], rec[e] = (float)dr[e];
    }
    free(dt), free(dr);
    if (r != TW_OK) {
        free(truth), free(rec);
        return r;
    }
    double d[3] = {dir[0], dir[1], dir[2]}, u[3], v[3];
    /* u ⊥ d from the axis least aligned with d, v = d × u */
    double ax[3] = {0, 0, 0};
    int k = fabs(d[0]) < fabs(d[1]) ? (fabs(d[0]) < fabs(d[2]) ? 0 : 2) : (fabs(d[1]) < fabs(d[2]) ? 1 : 2);
    ax[k] = 1;
    double dot = ax[0] * d[0] + ax[1] * d[1] + ax[2] * d[2];
    for (int c = 0; c < 3; c++) u[c] = ax[c] - dot * d[c];
    double ul = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    for (int c = 0; c < 3; c++) u[c] /= ul;
    v[0] = d[1] * u[2] - d[2] * u[1], v[1] = d[2] * u[0] - d[0] * u[2], v[2] = d[0] * u[1] - d[1] * u[0];
    for (unsigned p = 0; p < TW_REFINE_PROBES && r == TW_OK; p++) {
        tw_brdf brdf;
        r = tw_brdf_parse(probe_spec[p], NULL, &brdf, err);
        if (r != TW_OK) break;
        double num = 0, den = 0;
#pragma omp parallel for schedule(dynamic) reduction(+ : num, den) num_threads(threads ? threads : 1)
        for (int px = 0; px < PROBE_RES * PROBE_RES; px++) {
            double x = -1 + (2.0 * (px % PROBE_RES) + 1) / PROBE_RES;
            double y = -1 + (2.0 * (px / PROBE_RES) + 1) / PROBE_RES;
            double z2 = 1 - x * x - y * y;
            if (z2 <= 0) continue;
            double z = sqrt(z2), n[3], ct[3], cr[3];
            for (int c = 0; c < 3; c++) n[c] = x * u[c] + y * v[c] + z * d[c];
            tw_reference_eval(&g, truth, NULL, &brdf, n, d, ct);
            tw_reference_eval(&g, rec, NULL, &brdf, n, d, cr);
            for (int c = 0; c < 3; c++) {
                num += (cr[c] - ct[c]) * (cr[c] - ct[c]);
                den += ct[c] * ct[c];
            }
        }
        out[p] = den > 0 ? sqrt(num / den) : sqrt(num);
    }
    tw_ref_grid_free(&g);
    free(truth), free(rec);
    return r;
}

/* Masks both lights to the observed directions, then tw_refine_transfer; see header. */
tw_result tw_refine_transfer_observed(const tw_coverage *cov, const double dir[3],
                                      const tw_domain *fine, const float *truth_fine,
                                      const float *rec_fine, unsigned level, unsigned threads,
                                      double out[TW_REFINE_PROBES], tw_error *err)
{
    size_t n = 3 * tw_domain_texels(fine);
    float *t = malloc(n * sizeof *t), *q = malloc(n * sizeof *q);
    tw_result r = TW_OK;
    if (!t || !q) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the masked probe lights");
    } else {
        memcpy(t, truth_fine, n * sizeof *t);
        memcpy(q, rec_fine, n * sizeof *q);
        tw_coverage_mask(cov, fine, t);
        tw_coverage_mask(cov, fine, q);
        r = tw_refine_transfer(dir, fine, t, q, level, threads, out, err);

    }
    free(t), free(q);
    return r;
}
