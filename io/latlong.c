/* latlong.c — lat-long conventions of other renderers as column permutations of the
 * openexr one (formulas and sources: io/latlong.h, docs/CONVENTIONS.md).
 *
 * With s_o the openexr column coordinate of a direction, blender has s_b = s_o + ¼ and pbrt
 * s_p = ¼ − s_o (mod 1).  Column c of a W-wide map covers s ∈ [c/W, (c+1)/W), so for W a
 * multiple of 4 (q = W/4) openexr column c is blender column (c + q) mod W and pbrt column
 * (q − 1 − c) mod W; mitsuba is the identity. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/latlong.h"

static const char *const latlong_names[] = {"openexr", "mitsuba", "blender", "pbrt"};

int tw_latlong_convention_parse(const char *name, tw_latlong_convention *c)
{
    for (int k = 0; k < 4; k++)
        if (name && !strcmp(name, latlong_names[k])) {
            *c = (tw_latlong_convention)k;
            return 0;
        }
    return -1;
}

/* Parses a --latlong-convention value, printing the usage message; see latlong.h. */
int tw_latlong_convention_flag(const char *prog, const char *val, int *out)
{
    tw_latlong_convention c;
    if (tw_latlong_convention_parse(val, &c)) {
        fprintf(stderr, "%s: --latlong-convention: '%s' is not openexr, mitsuba, blender or "
                "pbrt\n", prog, val);
        return -1;
    }
    *out = (int)c;
    return 0;
}

const char *tw_latlong_convention_name(tw_latlong_convention c)
{
    return (unsigned)c < 4 ? latlong_names[c] : "unknown";
}

int tw_latlong_column(tw_latlong_convention c, int w, int col)
{
    int q = w / 4;
    switch (c) {
    case TW_LATLONG_BLENDER: return (col + q) % w;
    case TW_LATLONG_PBRT: return ((q - 1 - col) % w + w) % w;
    default: return col;
    }
}

tw_result tw_latlong_convert(float *rgb, int w, int h, tw_latlong_convention c, int to_openexr,
                             const char *what, tw_error *err)
{
    if (c == TW_LATLONG_OPENEXR || c == TW_LATLONG_MITSUBA) return TW_OK;
    if (w % 4)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: a lat-long map %d pixels wide "
                            "cannot be read or written in the %s convention (its columns move "
                            "by a quarter turn: the width must be a multiple of 4)", what, w,
                            tw_latlong_convention_name(c));
    float *row = malloc(3 * (size_t)w * sizeof *row);
    if (!row) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", what);
    for (int y = 0; y < h; y++) {
        float *p = rgb + 3 * (size_t)y * (size_t)w;
        memcpy(row, p, 3 * (size_t)w * sizeof *row);
        for (int x = 0; x < w; x++) {
            int o = tw_latlong_column(c, w, x); /* openexr x ↔ convention o */
            const float *src = to_openexr ? row + 3 * (size_t)o : row + 3 * (size_t)x;
            float *dst = to_openexr ? p + 3 * (size_t)x : p + 3 * (size_t)o;
            memcpy(dst, src, 3 * sizeof *dst);
        }
    }
    free(row);
    return TW_OK;
}
