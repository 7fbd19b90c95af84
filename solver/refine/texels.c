/* texels.c — the recovered light read back as texels and images.
 *
 * Reading a coefficient list at another level L'.  At L the texel values are the model's
 * own reading (texel t ↔ scaling coefficient t, tw_dwt2_reconstruct).  For L' > L the list
 * is read as the function it holds — each family's finest scaling functions centred on their
 * texels, as the tensor places them — averaged over the finer texels (tw_synth_light,
 * solver/render/light_synth.c): smooth for a smooth family, the values repeated for Haar.  (A
 * zero-padded synthesis at L' would put the functions at level L' centroids instead, a few
 * finer texels away: coif2 3.5·(2^(L'−L) − 1).)  For L' < L
 * the finer details are dropped, the orthogonal projection onto the coarser span. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/envmap.h"
#include "solver/refine/texels_internal.h"
#include "solver/render/light_synth_internal.h"
#include "solver/render/light_texels_internal.h"
#include "triwave/dwt.h"

/* Levels up to L are read by tw_light_face_texels (solver/render/light_texels.c), one face
 * at a time; finer ones by tw_synth_light. */

tw_result tw_refine_light_texels(const tw_refine_result *r, const tw_family *fam,
                                 unsigned level, float *texels, tw_error *err)
{
    unsigned L = r->dom.level, faces = tw_domain_faces(&r->dom);
    if (level > L) return tw_synth_light(fam, L, faces, r->index, r->coef, r->n, level, texels, err);
    unsigned syn = level < L ? level : L;
    size_t ns = (size_t)1 << syn, ns2 = ns * ns, nt = (size_t)1 << level, nt2 = nt * nt;
    size_t rep = nt / ns;
    double *a = calloc(3 * ns2, sizeof *a);
    double *work = malloc(tw_light_texels_work(syn) * sizeof *work);
    if (!a || !work) {
        free(a), free(work);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the light at level "
                            "%u", level);
    }
    tw_result res = TW_OK;
    for (unsigned f = 0; f < faces && res == TW_OK; f++) {
        res = tw_light_face_texels(fam, L, f, syn, r->index, r->coef, r->n, a, work);
        for (size_t y = 0; y < nt && res == TW_OK; y++)
            for (size_t x = 0; x < nt; x++)
                for (int c = 0; c < 3; c++)
                    texels[3 * (f * nt2 + y * nt + x) + c] =
                        (float)a[3 * ((y / rep) * ns + x / rep) + c];
    }
    free(a);
    free(work);
    if (res != TW_OK)
        return tw_error_set(err, res, "light synthesis at level %u failed", level);
    return TW_OK;
}

void tw_refine_latlong(const tw_domain *dom, const float *texels, int width, float *rgb)
{
    enum { SUB = 4 };
    int height = width / 2;
    for (int y = 0; y < height; y++)
        for (int x = 0; x < width; x++) {
            double acc[3] = {0, 0, 0}, wsum = 0;
            for (int j = 0; j < SUB; j++)
                for (int i = 0; i < SUB; i++) {
                    double dir[3];
                    tw_envmap_dir(TW_ENVMAP_LATLONG, width, height, x + (i + 0.5) / SUB,
                                  y + (j + 0.5) / SUB, dir);
                    /* dω ∝ cos(latitude) dx dy; +Y is up */
                    double w = sqrt(fmax(0.0, 1.0 - dir[1] * dir[1]));
                    size_t t = tw_domain_texel_of_dir(dom, dir);
                    for (int c = 0; c < 3; c++) acc[c] += w * texels[3 * t + c];
                    wsum += w;
                }
            for (int c = 0; c < 3; c++)
                rgb[3 * ((size_t)y * (size_t)width + (size_t)x) + c] =
                    (float)(wsum > 0 ? acc[c] / wsum : 0);
        }
}

double tw_refine_light_error(const tw_domain *dom, const float *a, const float *b)
{
    unsigned faces = tw_domain_faces(dom), n = tw_domain_side(dom);
    double num = 0, den = 0;
    size_t t = 0;
    for (unsigned f = 0; f < faces; f++)
        for (unsigned row = 0; row < n; row++)
            for (unsigned col = 0; col < n; col++, t++) {
                double om = tw_domain_texel_solid_angle(dom, f, row, col);
                for (int c = 0; c < 3; c++) {
                    double d = (double)a[3 * t + c] - (double)b[3 * t + c];
                    num += om * d * d;
                    den += om * (double)b[3 * t + c] * (double)b[3 * t + c];
                }
            }
    return den > 0 ? sqrt(num / den) : sqrt(num);
}
