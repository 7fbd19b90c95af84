/* image_internal.h — what the image readers and writers of io/ share (private to io/).
 *
 * Invariants of a decoded tw_image (kept by every reader, checked by tw_image_read):
 *   1. 1 ≤ width, height and width·height ≤ TW_IMAGE_MAX_PIXELS, checked before allocation.
 *   2. rgb holds width·height·3 floats, row 0 at the top, pixel (x, y) at 3(y·width + x).
 *   3. A greyscale source has been expanded to R = G = B. */
#ifndef TW_IO_IMAGE_INTERNAL_H
#define TW_IO_IMAGE_INTERNAL_H

#include "io/envmap.h"

/* The largest image any reader accepts (pixels): 2^28, i.e. 3 GiB of RGB floats. */
#define TW_IMAGE_MAX_PIXELS ((size_t)1 << 28)

/* Allocates img->rgb for a width × height image after checking the size limits; on error
 * returns TW_ERR_CORRUPT (bad size, message names path) or TW_ERR_OUT_OF_MEMORY. */
tw_result tw_image_alloc(tw_image *img, const char *path, long long width, long long height,
                         tw_error *err);

/* Decodes an OpenEXR file (no value validation). */
tw_result tw_exr_read(const char *path, tw_image *img, tw_error *err);

/* Decodes the pixels of an EXR that OpenEXRCore cannot decode (DWAA/DWAB on 3.1) through
 * OpenEXR's C RGBA interface into the already allocated img->rgb (image_exr_rgba.c). */
tw_result tw_exr_read_rgba(const char *path, tw_image *img, int grey, tw_error *err);

/* Decodes a Radiance .hdr file through stb_image (no value validation). */
tw_result tw_hdr_read(const char *path, tw_image *img, tw_error *err);

/* Decodes a PFM file (no value validation). */
tw_result tw_pfm_read(const char *path, tw_image *img, tw_error *err);

/* Returns the file-name part of path (after the last '/'), for messages. */
const char *tw_path_base(const char *path);

#endif
