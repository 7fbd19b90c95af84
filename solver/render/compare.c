/* compare.c — the difference between two renders of one view (compare_internal.h): decoding
 * images and per-vertex PLYs into samples with a validity flag, checking that two inputs
 * line up, and the pooled sums behind relative RMS and maximum error. */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/envmap.h"
#include "io/mesh.h"
#include "solver/render/compare_internal.h"

/* Largest PLY read whole into memory (a 2^24-vertex ascii PLY is well below it). */
#define TW_COMPARE_MAX_PLY ((size_t)1 << 31)

/* Frees an input; see compare_internal.h. */
void tw_compare_input_free(tw_compare_input *in)
{
    if (!in) return;
    free(in->rgb);
    free(in->valid);
    memset(in, 0, sizeof *in);
}

/* Allocates in->rgb and in->valid for count samples; TW_ERR_OUT_OF_MEMORY naming path. */
static tw_result compare_alloc(const char *path, size_t count, tw_compare_input *in,
                               tw_error *err)
{
    in->count = count;
    in->rgb = malloc(3 * (count ? count : 1) * sizeof *in->rgb);
    in->valid = malloc(count ? count : 1);
    if (!in->rgb || !in->valid) {
        tw_compare_input_free(in);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory for %zu samples",
                            path, count);
    }
    return TW_OK;
}

/* ---- images ----------------------------------------------------------------------------- */

/* Reads an image (negative values kept: a render may hold them) into *in; alpha 0 masks. */
static tw_result compare_load_image(const char *path, tw_compare_input *in, tw_error *err)
{
    tw_image img;
    tw_image_read_options opt = {.keep_negative = 1};
    tw_result r = tw_image_read(path, &opt, &img, err);
    if (r != TW_OK) return r;
    size_t n = (size_t)img.width * (size_t)img.height;
    r = compare_alloc(path, n, in, err);
    if (r == TW_OK) {
        in->kind = TW_COMPARE_IMAGE;
        in->width = img.width;
        in->height = img.height;
        for (size_t i = 0; i < n; i++) {
            for (int c = 0; c < 3; c++) in->rgb[3 * i + c] = img.rgb[3 * i + c];
            in->valid[i] = !img.alpha || img.alpha[i] != 0.0f;
            in->masked += !in->valid[i];
        }
    }
    tw_image_free(&img);
    return r;
}

/* ---- per-vertex PLYs -------------------------------------------------------------------- */

/* Reads the whole file at path into *buf (malloc'd, NUL after its *n bytes). */
static tw_result compare_slurp(const char *path, char **buf, size_t *n, tw_error *err)
{
    *buf = NULL;
    FILE *fp = fopen(path, "rb");
    if (!fp) return tw_error_set(err, TW_ERR_IO, "cannot open %s: %s", path, strerror(errno));
    long len = fseek(fp, 0, SEEK_END) == 0 ? ftell(fp) : -1;
    if (len < 0 || fseek(fp, 0, SEEK_SET) != 0 || (unsigned long)len > TW_COMPARE_MAX_PLY) {
        fclose(fp);
        return tw_error_set(err, TW_ERR_IO, "%s: cannot read its size, or over %zu bytes",
                            path, TW_COMPARE_MAX_PLY);
    }
    *buf = malloc((size_t)len + 1);
    size_t got = *buf ? fread(*buf, 1, (size_t)len, fp) : 0;
    int bad = !*buf || ferror(fp) || got != (size_t)len;
    fclose(fp);
    if (bad) {
        tw_result r = *buf ? tw_error_set(err, TW_ERR_IO, "%s: short read (%zu of %ld bytes)",
                                          path, got, len)
                           : tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: cannot allocate %ld "
                                          "bytes", path, len);
        free(*buf);
        *buf = NULL;
        return r;
    }
    (*buf)[len] = 0;
    *n = (size_t)len;
    return TW_OK;
}

/* Reads a PLY's red, green, blue (float, double or uchar / 255) and optional mask. */
static tw_result compare_load_ply(const char *path, const char *data, size_t size,
                                  tw_compare_input *in, tw_error *err)
{
    static const char *const props[4] = {"red", "green", "blue", "mask"};
    uint64_t count = 0;
    double *vals = NULL;
    tw_ply_prop_kind kind[4];
    tw_result r = tw_ply_read_vertex_props(path, data, size, props, 4, &count, &vals, kind, err);
    if (r != TW_OK) return r;
    for (int c = 0; c < 3 && r == TW_OK; c++)
        if (kind[c] == TW_PLY_ABSENT || kind[c] == TW_PLY_INT)
            r = tw_error_set(err, TW_ERR_UNSUPPORTED, "%s: vertex property %s is %s (want "
                             "float, double or uchar colours)", path, props[c],
                             kind[c] == TW_PLY_ABSENT ? "absent" : "an integer other than uchar");
    if (r == TW_OK) r = compare_alloc(path, (size_t)count, in, err);
    for (size_t v = 0; r == TW_OK && v < in->count; v++) {
        const double *x = vals + 4 * v;
        in->valid[v] = kind[3] == TW_PLY_ABSENT || x[3] != 0;
        in->masked += !in->valid[v];
        for (int c = 0; c < 3; c++) {
            double y = kind[c] == TW_PLY_UCHAR ? x[c] / 255.0 : x[c];
            if (!isfinite(y))
                r = tw_error_set(err, TW_ERR_CORRUPT, "%s: vertex %zu channel %s is %s", path,
                                 v, props[c], isnan(y) ? "NaN" : "infinite");
            in->rgb[3 * v + c] = y;
        }
    }
    free(vals);
    if (r != TW_OK) {
        tw_compare_input_free(in);
        return r;
    }
    in->kind = TW_COMPARE_PLY;
    return TW_OK;
}

/* Reads an image or a PLY by its first bytes; see compare_internal.h. */
tw_result tw_compare_load(const char *path, tw_compare_input *in, tw_error *err)
{
    memset(in, 0, sizeof *in);
    char head[4] = {0};
    FILE *fp = fopen(path, "rb");
    if (!fp) return tw_error_set(err, TW_ERR_IO, "cannot open %s: %s", path, strerror(errno));
    size_t got = fread(head, 1, 3, fp);
    fclose(fp);
    if (got < 3 || memcmp(head, "ply", 3)) return compare_load_image(path, in, err);
    char *data = NULL;
    size_t size = 0;
    tw_result r = compare_slurp(path, &data, &size, err);
    if (r == TW_OK) r = compare_load_ply(path, data, size, in, err);
    free(data);
    return r;
}

/* ---- comparing -------------------------------------------------------------------------- */

/* Checks that two inputs line up; see compare_internal.h. */
tw_result tw_compare_check(const char *pa, const tw_compare_input *a, const char *pb,
                           const tw_compare_input *b, tw_error *err)
{
    if (a->kind != b->kind)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s is %s but %s is %s: compare "
                            "images with images and PLYs with PLYs", pa,
                            a->kind == TW_COMPARE_PLY ? "a PLY" : "an image", pb,
                            b->kind == TW_COMPARE_PLY ? "a PLY" : "an image");
    if (a->kind == TW_COMPARE_IMAGE && (a->width != b->width || a->height != b->height))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s is %d x %d pixels but %s is "
                            "%d x %d: the images must have one size", pa, a->width, a->height,
                            pb, b->width, b->height);
    if (a->count != b->count)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s has %zu vertices but %s has %zu: "
                            "the PLYs must be of one mesh", pa, a->count, pb, b->count);
    return TW_OK;
}

/* Adds a pair to the sums; see compare_internal.h. */
void tw_compare_add(tw_compare_acc *acc, const tw_compare_input *a, const tw_compare_input *b)
{
    for (size_t i = 0; i < a->count; i++) {
        if (!a->valid[i] || !b->valid[i]) {
            acc->masked++;
            continue;
        }
        acc->samples++;
        for (int c = 0; c < 3; c++) {
            double x = a->rgb[3 * i + c], y = b->rgb[3 * i + c], d = fabs(x - y);
            acc->sum_d2 += d * d;
            acc->sum_b2 += y * y;
            if (d > acc->max_d) {
                acc->max_d = d;
                acc->worst = i;
                acc->worst_pair = acc->pairs;
            }
            if (fabs(y) > acc->max_b) acc->max_b = fabs(y);
        }
    }
    acc->pairs++;
}

/* The statistics of the sums; see compare_internal.h. */
void tw_compare_stats_of(const tw_compare_acc *acc, tw_compare_stats *st)
{
    double m = 3.0 * (double)acc->samples;
    st->samples = acc->samples;
    st->masked = acc->masked;
    st->rms = acc->samples ? sqrt(acc->sum_d2 / m) : NAN;
    st->rms_ref = acc->samples ? sqrt(acc->sum_b2 / m) : NAN;
    st->rel_rms = acc->sum_b2 > 0 ? sqrt(acc->sum_d2 / acc->sum_b2) : NAN;
    st->max_abs = acc->samples ? acc->max_d : NAN;
    st->rel_max = acc->max_b > 0 ? acc->max_d / acc->max_b : NAN;
}
