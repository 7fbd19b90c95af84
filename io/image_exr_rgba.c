/* image_exr_rgba.c — the fallback OpenEXR pixel decoder for what OpenEXRCore 3.1 cannot
 * decode (DWAA/DWAB, the lossy DCT compressions).
 *
 * Debian 12 ships OpenEXR 3.1.5, whose C library (OpenEXRCore) reads every compression but
 * DWA; the C++ library decodes DWA.  Its C interface (ImfCRgbaFile.h, the RGBA reading path)
 * is used here only for pixel decoding: the header, channels, data window and envmap
 * attribute have already been read and checked through OpenEXRCore by image_exr.c.  The RGBA
 * path yields half-precision values; DWA is lossy at about that precision anyway, and values
 * beyond the half range become +Inf, which tw_image_read then reports as a non-finite pixel.
 * The C++ library's exceptions are caught inside its C interface and surface through
 * ImfErrorMessage(). */
#include <ImfCRgbaFile.h>
#include <stdlib.h>

#include "format/common/error_internal.h"
#include "io/image_internal.h"

/* Decodes all pixels of the EXR at path into img->rgb (already allocated to the data window
 * by the caller: width × height), and A into img->alpha when allocated; grey copies the R
 * channel (Y) only.  Returns TW_OK, or
 * TW_ERR_CORRUPT with the library's message. */
tw_result tw_exr_read_rgba(const char *path, tw_image *img, int grey, tw_error *err)
{
    ImfInputFile *in = ImfOpenInputFile(path);
    if (!in) return tw_error_set(err, TW_ERR_CORRUPT, "%s: %s", path, ImfErrorMessage());
    int x0, y0, x1, y1;
    ImfHeaderDataWindow(ImfInputHeader(in), &x0, &y0, &x1, &y1);
    if ((long long)x1 - x0 + 1 != img->width || (long long)y1 - y0 + 1 != img->height) {
        ImfCloseInputFile(in);
        return tw_error_set(err, TW_ERR_CORRUPT,
                            "%s: data window %d..%d x %d..%d disagrees with the header read "
                            "before", path, x0, x1, y0, y1);
    }
    size_t w = (size_t)img->width, h = (size_t)img->height;
    ImfRgba *px = malloc(w * h * sizeof *px);
    if (!px) {
        ImfCloseInputFile(in);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: no memory for %zu x %zu pixels",
                            path, w, h);
    }
    /* The frame buffer is addressed in data-window coordinates (strides in pixels). */
    ImfRgba *origin = px - (ptrdiff_t)x0 - (ptrdiff_t)y0 * (ptrdiff_t)w;
    tw_result r = TW_OK;
    if (!ImfInputSetFrameBuffer(in, origin, 1, w) || !ImfInputReadPixels(in, y0, y1)) {
        r = tw_error_set(err, TW_ERR_CORRUPT, "%s: pixel data is damaged or truncated: %s",
                         path, ImfErrorMessage());
    } else {
        for (size_t i = 0; i < w * h; i++) {
            img->rgb[3 * i + 0] = ImfHalfToFloat(px[i].r);
            img->rgb[3 * i + 1] = grey ? 0.0f : ImfHalfToFloat(px[i].g);
            img->rgb[3 * i + 2] = grey ? 0.0f : ImfHalfToFloat(px[i].b);
            if (img->alpha) img->alpha[i] = ImfHalfToFloat(px[i].a);
        }
    }
    free(px);
    ImfCloseInputFile(in);
    return r;
}
