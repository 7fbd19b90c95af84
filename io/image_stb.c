/* image_stb.c — Radiance .hdr input through stb_image and PNG output through stb_image_write.
 * This is the one file of the tree that compiles the stb implementations (their warnings are
 * silenced around the includes so the -Werror build stays clean).
 *
 * stb_image does not report a truncated RLE payload (it reads zeros past the end), so before
 * decoding we walk the scanline structure ourselves and refuse a file whose pixel data ends
 * early.
 *
 * Hardening (docs/SECURITY.md): only stb's HDR decoder is compiled (STBI_ONLY_HDR: its GIF,
 * JPEG, PNG, PSD, PIC, PNM, TGA and BMP decoders, where stb_image's CVEs are, do not exist in
 * this build), a file must carry the Radiance signature stb tests for, and the walk refuses
 * the zero-length runs and truncated RLE scanlines on which Debian 12's stb_image (v2.27,
 * git 2022-09-08) loops forever (CVE-2021-42715). */
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wsign-compare"
#pragma GCC diagnostic ignored "-Wunused-function"
#pragma GCC diagnostic ignored "-Wunused-parameter"
#pragma GCC diagnostic ignored "-Wunused-but-set-variable"
#pragma GCC diagnostic ignored "-Wshadow"
#pragma GCC diagnostic ignored "-Wmissing-prototypes"
#pragma GCC diagnostic ignored "-Wstrict-prototypes"
#pragma GCC diagnostic ignored "-Wimplicit-fallthrough"
#pragma GCC diagnostic ignored "-Wtype-limits"
#pragma GCC diagnostic ignored "-Wformat-nonliteral"
#pragma GCC diagnostic ignored "-Wmisleading-indentation"
#pragma GCC diagnostic ignored "-Wvla"
#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_HDR
#define STBI_FAILURE_USERMSG
#include <stb/stb_image.h>
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb/stb_image_write.h>
#pragma GCC diagnostic pop

#include "format/common/atomic_internal.h"
#include "format/common/error_internal.h"
#include "io/image_internal.h"

/* Reads a whole file (at most max bytes) into a malloc'd buffer; sets *len. */
static tw_result slurp(const char *path, size_t max, unsigned char **buf, size_t *len,
                       tw_error *err)
{
    FILE *fp = fopen(path, "rb");
    if (!fp) return tw_error_set(err, TW_ERR_IO, "cannot open %s: %s", path, strerror(errno));
    long n = -1;
    if (fseek(fp, 0, SEEK_END) == 0) n = ftell(fp);
    if (n < 0 || fseek(fp, 0, SEEK_SET) != 0) {
        fclose(fp);
        return tw_error_set(err, TW_ERR_IO, "cannot size %s: %s", path, strerror(errno));
    }
    if ((unsigned long)n > max) {
        fclose(fp);
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: file of %ld bytes is too large", path, n);
    }
    *buf = malloc((size_t)n + 1);
    if (!*buf) {
        fclose(fp);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: cannot allocate %ld bytes", path, n);
    }
    size_t got = fread(*buf, 1, (size_t)n, fp);
    fclose(fp);
    if (got != (size_t)n) {
        free(*buf);
        *buf = NULL;
        return tw_error_set(err, TW_ERR_IO, "%s: short read", path);
    }
    *len = got;
    return TW_OK;
}

/* Walks the Radiance header and scanlines of buf; returns TW_OK when the pixel data for the
 * whole image is present, TW_ERR_CORRUPT (naming the scanline) otherwise. */
static tw_result hdr_check_complete(const char *path, const unsigned char *buf, size_t len,
                                    long *width, long *height, tw_error *err)
{
    /* the two signatures stb_image's HDR test accepts; anything else it would not decode */
    static const char sig1[] = "#?RADIANCE\n", sig2[] = "#?RGBE\n";
    if (!(len >= sizeof sig1 - 1 && !memcmp(buf, sig1, sizeof sig1 - 1)) &&
        !(len >= sizeof sig2 - 1 && !memcmp(buf, sig2, sizeof sig2 - 1)))
        return tw_error_set(err, TW_ERR_CORRUPT,
                            "%s: not a Radiance file (it must start with \"#?RADIANCE\" or "
                            "\"#?RGBE\" and a newline)", path);
    size_t p = 0;
    /* header lines until an empty line */
    for (;;) {
        size_t s = p;
        while (p < len && buf[p] != '\n') p++;
        if (p >= len)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: Radiance header is not terminated",
                                path);
        p++;
        if (p - s == 1) break; /* empty line */
    }
    size_t s = p;
    while (p < len && buf[p] != '\n') p++;
    if (p >= len || p - s > 64)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: missing resolution line", path);
    char line[80];
    memcpy(line, buf + s, p - s);
    line[p - s] = '\0';
    p++;
    long w = 0, h = 0;
    char extra;
    if (sscanf(line, "-Y %ld +X %ld%c", &h, &w, &extra) != 2 || w < 1 || h < 1 ||
        (unsigned long)w > TW_IMAGE_MAX_PIXELS || (unsigned long)h > TW_IMAGE_MAX_PIXELS ||
        (unsigned long)w * (unsigned long)h > TW_IMAGE_MAX_PIXELS)
        return tw_error_set(err, TW_ERR_UNSUPPORTED,
                            "%s: resolution line \"%s\" is not a supported \"-Y H +X W\" size",
                            path, line);
    *width = w;
    *height = h;
    for (long y = 0; y < h; y++) {
        if (p + 4 <= len && w >= 8 && w < 32768 && buf[p] == 2 && buf[p + 1] == 2 &&
            !(buf[p + 2] & 0x80)) {
            if (((long)buf[p + 2] << 8 | buf[p + 3]) != w)
                return tw_error_set(err, TW_ERR_CORRUPT,
                                    "%s: scanline %ld has a wrong RLE width", path, y);
            p += 4;
            for (int c = 0; c < 4; c++) {
                long x = 0;
                while (x < w) {
                    if (p >= len) goto truncated;
                    unsigned count = buf[p++];
                    if (count > 128) {
                        count -= 128;
                        if (p >= len) goto truncated;
                        p++;
                    } else {
                        if (count == 0 || p + count > len) goto truncated;
                        p += count;
                    }
                    x += count;
                }
                if (x != w)
                    return tw_error_set(err, TW_ERR_CORRUPT, "%s: scanline %ld overruns its RLE "
                                        "width", path, y);
            }
        } else {
            /* flat scanline (4 bytes a pixel; old-style runs are counted as pixels too) */
            if (len - p < (size_t)w * 4) goto truncated;
            p += (size_t)w * 4;
        }
        continue;
    truncated:
        return tw_error_set(err, TW_ERR_CORRUPT,
                            "%s: pixel data ends in scanline %ld of %ld (file truncated)", path,
                            y, h);
    }
    return TW_OK;
}

/* Reads a Radiance .hdr file through stb_image; see image_internal.h. */
tw_result tw_hdr_read(const char *path, tw_image *img, tw_error *err)
{
    unsigned char *buf = NULL;
    size_t len = 0;
    tw_result r = slurp(path, INT_MAX, &buf, &len, err); /* stb takes an int length */
    if (r != TW_OK) return r;
    long rw = 0, rh = 0;
    r = hdr_check_complete(path, buf, len, &rw, &rh, err);
    if (r != TW_OK) {
        free(buf);
        return r;
    }
    int w = 0, h = 0, comp = 0;
    float *px = stbi_loadf_from_memory(buf, (int)len, &w, &h, &comp, 3);
    free(buf);
    if (!px)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: cannot decode Radiance HDR: %s", path,
                            stbi_failure_reason());
    if (w != rw || h != rh) {
        stbi_image_free(px);
        return tw_error_set(err, TW_ERR_CORRUPT,
                            "%s: stb_image decoded %d x %d pixels, the resolution line says "
                            "%ld x %ld", path, w, h, rw, rh);
    }
    img->width = w;
    img->height = h;
    img->rgb = px; /* stb allocates with malloc (STBI_MALLOC default), so free() owns it */
    img->source_channels = 3;
    return TW_OK;
}

/* stb_image_write sink: appends to the atomic temporary, remembering a failure. */
typedef struct png_sink {
    FILE *fp; /* the temporary */
    int bad;  /* nonzero after a short write */
} png_sink;

/* Writes size bytes of data to the sink. */
static void png_write_fn(void *context, void *data, int size)
{
    png_sink *s = context;
    if (size > 0 && fwrite(data, 1, (size_t)size, s->fp) != (size_t)size) s->bad = 1;
}

/* Returns the 8-bit sRGB code of linear value v (already scaled by the exposure). */
static unsigned char srgb8(double v)
{
    if (!(v > 0.0)) return 0;
    if (v >= 1.0) return 255;
    double e = v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
    long q = lround(e * 255.0);
    return (unsigned char)(q < 0 ? 0 : q > 255 ? 255 : q);
}

/* Writes an 8-bit tone-mapped sRGB PNG via a temporary and rename; see envmap.h. */
tw_result tw_image_write_png(const char *path, const float *rgb, int width, int height,
                             double exposure, tw_error *err)
{
    if (!rgb || width < 1 || height < 1 || (size_t)width * (size_t)height > TW_IMAGE_MAX_PIXELS)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: bad image for PNG output", path);
    size_t n = (size_t)width * (size_t)height * 3;
    unsigned char *bytes = malloc(n);
    if (!bytes) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", path);
    double scale = exp2(exposure);
    for (size_t i = 0; i < n; i++) bytes[i] = srgb8((double)rgb[i] * scale);
    tw_atomic_file af;
    tw_result r = tw_atomic_open(&af, path, err);
    if (r != TW_OK) {
        free(bytes);
        return r;
    }
    png_sink sink = {af.fp, 0};
    int ok = stbi_write_png_to_func(png_write_fn, &sink, width, height, 3, bytes, width * 3);
    free(bytes);
    if (!ok || sink.bad) {
        tw_atomic_abort(&af);
        return tw_error_set(err, TW_ERR_IO, "cannot write PNG %s", path);
    }
    return tw_atomic_commit(&af, err);
}
