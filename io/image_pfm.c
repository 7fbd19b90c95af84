/* image_pfm.c — Portable Float Map input and output.
 *
 * Format: "PF" (colour) or "Pf" (grey), whitespace, width, whitespace, height, whitespace,
 * scale (a decimal number; negative = little-endian, positive = big-endian, |scale| is
 * otherwise ignored), exactly one whitespace byte, then width·height·channels 32-bit floats,
 * rows from the BOTTOM of the image to the top.  The header is parsed strictly and the file
 * size must match exactly before anything is allocated. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "format/common/atomic_internal.h"
#include "format/common/error_internal.h"
#include "io/image_internal.h"

/* Returns nonzero for the PFM header whitespace bytes. */
static int pfm_space(int c) { return c == ' ' || c == '\n' || c == '\r' || c == '\t'; }

/* Reads one header token (at most cap−1 bytes) after skipping whitespace; returns 0 on EOF
 * or an over-long token.  tok is always NUL-terminated (an over-long token keeps its first
 * cap−1 bytes, for the message).  *sep receives the byte that ended the token. */
static int pfm_token(FILE *fp, char *tok, size_t cap, int *sep)
{
    int c;
    do c = getc(fp); while (c != EOF && pfm_space(c));
    size_t n = 0;
    while (c != EOF && !pfm_space(c)) {
        if (n + 1 >= cap) {
            tok[n] = '\0';
            return 0;
        }
        tok[n++] = (char)c;
        c = getc(fp);
    }
    tok[n] = '\0';
    *sep = c;
    return n > 0;
}

/* Parses a positive decimal dimension (digits only, ≤ TW_IMAGE_MAX_PIXELS). */
static int pfm_dim(const char *s, long long *out)
{
    long long v = 0;
    if (!*s) return 0;
    for (; *s; s++) {
        if (*s < '0' || *s > '9') return 0;
        v = v * 10 + (*s - '0');
        if (v > (long long)TW_IMAGE_MAX_PIXELS) return 0;
    }
    *out = v;
    return v >= 1;
}

/* Reads a PFM file; see image_internal.h. */
tw_result tw_pfm_read(const char *path, tw_image *img, tw_error *err)
{
    FILE *fp = fopen(path, "rb");
    if (!fp) return tw_error_set(err, TW_ERR_IO, "cannot open %s: %s", path, strerror(errno));
    char magic[8], ws[32], hs[32], ss[64];
    int sep = 0;
    tw_result r = TW_OK;
    long long w = 0, h = 0;
    if (!pfm_token(fp, magic, sizeof magic, &sep) ||
        (strcmp(magic, "PF") != 0 && strcmp(magic, "Pf") != 0)) {
        r = tw_error_set(err, TW_ERR_CORRUPT, "%s: PFM magic must be PF or Pf", path);
        goto done;
    }
    int channels = magic[1] == 'F' ? 3 : 1;
    if (!pfm_token(fp, ws, sizeof ws, &sep) || !pfm_dim(ws, &w)) {
        r = tw_error_set(err, TW_ERR_CORRUPT, "%s: PFM width \"%s\" is not a positive integer "
                         "up to %zu", path, ws, TW_IMAGE_MAX_PIXELS);
        goto done;
    }
    if (!pfm_token(fp, hs, sizeof hs, &sep) || !pfm_dim(hs, &h)) {
        r = tw_error_set(err, TW_ERR_CORRUPT, "%s: PFM height \"%s\" is not a positive integer "
                         "up to %zu", path, hs, TW_IMAGE_MAX_PIXELS);
        goto done;
    }
    char *end = NULL;
    if (!pfm_token(fp, ss, sizeof ss, &sep)) {
        r = tw_error_set(err, TW_ERR_CORRUPT, "%s: PFM scale is missing", path);
        goto done;
    }
    double scale = strtod(ss, &end);
    if (*end || !isfinite(scale) || scale == 0.0) {
        r = tw_error_set(err, TW_ERR_CORRUPT, "%s: PFM scale \"%s\" is not a non-zero number",
                         path, ss);
        goto done;
    }
    if (!pfm_space(sep)) {
        r = tw_error_set(err, TW_ERR_CORRUPT, "%s: PFM header does not end in whitespace", path);
        goto done;
    }
    if ((unsigned long long)w * (unsigned long long)h > TW_IMAGE_MAX_PIXELS) {
        r = tw_error_set(err, TW_ERR_CORRUPT, "%s: PFM size %lld x %lld exceeds %zu pixels",
                         path, w, h, TW_IMAGE_MAX_PIXELS);
        goto done;
    }
    long hdr_end = ftell(fp);
    struct stat st;
    if (hdr_end < 0 || fstat(fileno(fp), &st) != 0) {
        r = tw_error_set(err, TW_ERR_IO, "%s: cannot size the file", path);
        goto done;
    }
    unsigned long long want = (unsigned long long)w * (unsigned long long)h * (unsigned)channels * 4u;
    unsigned long long have = (unsigned long long)st.st_size - (unsigned long long)hdr_end;
    if (have != want) {
        r = tw_error_set(err, TW_ERR_CORRUPT,
                         "%s: PFM %lld x %lld %s needs %llu bytes of pixel data, the file has %llu%s",
                         path, w, h, channels == 3 ? "PF" : "Pf", want, have,
                         have < want ? " (truncated)" : " (trailing bytes)");
        goto done;
    }
    r = tw_image_alloc(img, path, w, h, err);
    if (r != TW_OK) goto done;
    img->source_channels = channels;
    int little = scale < 0;
    size_t row_vals = (size_t)w * (size_t)channels;
    unsigned char *row = malloc(row_vals * 4);
    if (!row) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", path);
        goto done;
    }
    for (long long fy = 0; fy < h; fy++) { /* file row fy is image row h−1−fy */
        if (fread(row, 4, row_vals, fp) != row_vals) {
            free(row);
            r = tw_error_set(err, TW_ERR_IO, "%s: short read in row %lld", path, fy);
            goto done;
        }
        float *dst = img->rgb + (size_t)(h - 1 - fy) * (size_t)w * 3;
        for (size_t i = 0; i < row_vals; i++) {
            const unsigned char *b = row + 4 * i;
            uint32_t u = little ? (uint32_t)b[0] | (uint32_t)b[1] << 8 | (uint32_t)b[2] << 16 |
                                      (uint32_t)b[3] << 24
                                : (uint32_t)b[3] | (uint32_t)b[2] << 8 | (uint32_t)b[1] << 16 |
                                      (uint32_t)b[0] << 24;
            float f;
            memcpy(&f, &u, 4);
            if (channels == 3) dst[i] = f;
            else dst[3 * i] = dst[3 * i + 1] = dst[3 * i + 2] = f;
        }
    }
    free(row);
done:
    fclose(fp);
    if (r != TW_OK) tw_image_free(img);
    return r;
}

/* Writes a little-endian colour PFM via a temporary and rename; see envmap.h. */
tw_result tw_image_write_pfm(const char *path, const float *rgb, int width, int height,
                             tw_error *err)
{
    if (!rgb || width < 1 || height < 1 || (size_t)width * (size_t)height > TW_IMAGE_MAX_PIXELS)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: bad image for PFM output", path);
    tw_atomic_file af;
    tw_result r = tw_atomic_open(&af, path, err);
    if (r != TW_OK) return r;
    int bad = fprintf(af.fp, "PF\n%d %d\n-1.0\n", width, height) < 0;
    size_t row_vals = (size_t)width * 3;
    unsigned char *row = malloc(row_vals * 4);
    if (!row) {
        tw_atomic_abort(&af);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", path);
    }
    for (int fy = 0; fy < height && !bad; fy++) {
        const float *src = rgb + (size_t)(height - 1 - fy) * row_vals;
        for (size_t i = 0; i < row_vals; i++) {
            uint32_t u;
            memcpy(&u, &src[i], 4);
            row[4 * i] = (unsigned char)u;
            row[4 * i + 1] = (unsigned char)(u >> 8);
            row[4 * i + 2] = (unsigned char)(u >> 16);
            row[4 * i + 3] = (unsigned char)(u >> 24);
        }
        bad = fwrite(row, 4, row_vals, af.fp) != row_vals;
    }
    free(row);
    if (bad) {
        tw_atomic_abort(&af);
        return tw_error_set(err, TW_ERR_IO, "cannot write %s", path);
    }
    return tw_atomic_commit(&af, err);
}
