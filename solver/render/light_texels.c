/* light_texels.c — a coefficient list's texel values at a level at most its own
 * (light_texels_internal.h). */
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/render/light_texels_internal.h"
#include "triwave/dwt.h"

size_t tw_light_texels_work(unsigned level)
{
    return 3 * ((size_t)1 << (2 * level)) + tw_dwt_work_size(level) + 1;
}

tw_result tw_light_face_texels(const tw_family *fam, unsigned L, unsigned f, unsigned level,
                               const uint32_t *index, const double *coef, size_t n,
                               double *out, double *work)
{
    if (level > L) return TW_ERR_INVALID_ARGUMENT;
    size_t side = (size_t)1 << L, n2 = side * side, nt = (size_t)1 << level, nt2 = nt * nt;
    double *plane = work, *scratch = work + 3 * nt2; /* three channel planes, then the DWT's */
    int any[3] = {0, 0, 0};
    memset(plane, 0, 3 * nt2 * sizeof *plane);
    for (size_t a = 0; a < n; a++) {
        if (index[a] / n2 != f) continue;
        size_t b = index[a] % n2, row = b / side, col = b % side;
        if (row >= nt || col >= nt) continue;
        for (int c = 0; c < 3; c++) plane[c * nt2 + row * nt + col] = coef[3 * a + c], any[c] = 1;
    }
    tw_result r = TW_OK;
    for (int c = 0; c < 3 && r == TW_OK; c++)
        if (any[c]) r = tw_dwt2_reconstruct(fam, plane + c * nt2, level, scratch);
    for (size_t p = 0; p < nt2; p++)
        for (int c = 0; c < 3; c++) out[3 * p + c] = plane[c * nt2 + p];
    return r;
}

tw_result tw_light_texels(const tw_family *fam, unsigned L, unsigned faces,
                          const uint32_t *index, const double *coef, size_t n, unsigned level,
                          double *texels, tw_error *err)
{
    if (level > L)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "light texels: level %u above the "
                            "list's level %u", level, L);
    double *work = malloc(tw_light_texels_work(level) * sizeof *work);
    if (!work)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "light texels: out of memory for level "
                            "%u", level);
    size_t nt2 = (size_t)1 << (2 * level);
    tw_result r = TW_OK;
    for (unsigned f = 0; f < faces && r == TW_OK; f++)
        r = tw_light_face_texels(fam, L, f, level, index, coef, n, texels + 3 * f * nt2, work);
    free(work);
    if (r != TW_OK)
        return tw_error_set(err, r, "light texels: the synthesis at level %u failed", level);
    return TW_OK;
}
