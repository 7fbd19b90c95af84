/* test_envmap.c — tests of io/ image input/output and environment-map resampling.
 *
 * References: hand-written PFM bytes; EXR files written in this test directly with
 * OpenEXRCore (data-window offsets, Y/RGBA, uint/half/float, several compressions); the
 * closed-form lat-long pixel solid angle; the SOURCES.txt statistics of the shared .hdr files;
 * the axis markers drawn in OpenEXR's OrientationLatLong.exr; and Ramamoorthi & Hanrahan's
 * published SH9 lighting coefficients of Grace Cathedral (reference/sh_irradiance). */
#include <dirent.h>
#include <ImfCRgbaFile.h>
#include <openexr.h>
#include <unistd.h>

#include "io/envmap.h"
#include "io/image_internal.h"
#include "tests/harness.h"

/* The test's own PNG decoder (stb_image, PNG only, static to this file) to read back what
 * tw_image_write_png wrote: libtwio compiles only stb's HDR decoder (io/image_stb.c). */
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
#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_PNG
#include <stb/stb_image.h>
#pragma GCC diagnostic pop
/* stb 2.27 declares stbi_set_unpremultiply_on_load_thread but defines it under another name
 * and declares the GIF loader even without STBI_NO_GIF; GCC reports such static declarations
 * at the end of the file, outside any push/pop, so this one warning stays off here. */
#pragma GCC diagnostic ignored "-Wunused-function"

#define PI 3.14159265358979323846

static char tmpdir[256]; /* scratch directory of this run */

/* Returns a path inside the scratch directory (static buffer, one of four in rotation). */
static const char *tmp_path(const char *name)
{
    static char buf[4][512];
    static int k;
    k = (k + 1) % 4;
    snprintf(buf[k], sizeof buf[k], "%s/%s", tmpdir, name);
    return buf[k];
}

/* Writes n bytes to path (test fixture). */
static void write_bytes(const char *path, const void *data, size_t n)
{
    FILE *fp = fopen(path, "wb");
    if (!fp) { perror(path); exit(2); }
    fwrite(data, 1, n, fp);
    fclose(fp);
}

/* Appends a float in little- or big-endian byte order to buf at *pos. */
static void put_f32(unsigned char *buf, size_t *pos, float f, int little)
{
    uint32_t u;
    memcpy(&u, &f, 4);
    for (int i = 0; i < 4; i++) buf[*pos + (size_t)i] = (unsigned char)(u >> (little ? 8 * i : 24 - 8 * i));
    *pos += 4;
}

/* Writes a PFM by hand: image rows top-to-bottom in vals, stored bottom-to-top. */
static void write_pfm(const char *path, const char *magic, int w, int h, const char *scale,
                      const float *vals, int ch, int little)
{
    unsigned char *buf = malloc(256 + (size_t)w * h * ch * 4);
    size_t pos = (size_t)sprintf((char *)buf, "%s\n%d %d\n%s\n", magic, w, h, scale);
    for (int fy = 0; fy < h; fy++)
        for (int i = 0; i < w * ch; i++)
            put_f32(buf, &pos, vals[(size_t)(h - 1 - fy) * w * ch + i], little);
    write_bytes(path, buf, pos);
    free(buf);
}

/* Returns the number of leftover temporaries ("*.tmp.*") in the scratch directory. */
static int count_temporaries(void)
{
    DIR *d = opendir(tmpdir);
    int n = 0;
    struct dirent *e;
    while (d && (e = readdir(d)))
        if (strstr(e->d_name, ".tmp.")) n++;
    if (d) closedir(d);
    return n;
}

/* ---- PFM ------------------------------------------------------------------------------ */

/* PFM colour and grey, both byte orders, rows bottom-to-top, and strict header checks. */
static void test_pfm(void)
{
    const float rgb[2 * 3 * 3] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18};
    tw_image img;
    tw_error err;
    write_pfm(tmp_path("a.pfm"), "PF", 3, 2, "-1.0", rgb, 3, 1);
    CHECK(tw_image_read(tmp_path("a.pfm"), NULL, &img, &err) == TW_OK, "PF LE: %s", err.message);
    CHECK(img.width == 3 && img.height == 2 && img.source_channels == 3, "PF size");
    int same = 1;
    for (int i = 0; i < 18; i++) same &= img.rgb[i] == rgb[i];
    CHECK(same, "PF values top-to-bottom");
    tw_image_free(&img);
    write_pfm(tmp_path("b.pfm"), "PF", 3, 2, "2.5", rgb, 3, 0);
    CHECK(tw_image_read(tmp_path("b.pfm"), NULL, &img, &err) == TW_OK, "PF BE: %s", err.message);
    same = 1;
    for (int i = 0; i < 18; i++) same &= img.rgb[i] == rgb[i];
    CHECK(same, "PF big-endian values");
    tw_image_free(&img);
    const float grey[4] = {0.25f, 0.5f, 0.75f, 1.0f};
    write_pfm(tmp_path("g.pfm"), "Pf", 2, 2, "-1", grey, 1, 1);
    CHECK(tw_image_read(tmp_path("g.pfm"), NULL, &img, &err) == TW_OK, "Pf: %s", err.message);
    CHECK(img.source_channels == 1 && img.rgb[3 * 3] == 1.0f && img.rgb[3 * 3 + 2] == 1.0f &&
              img.rgb[1] == 0.25f,
          "Pf grey expanded to RGB");
    tw_image_free(&img);
    /* Bad headers and sizes: each a clean TW_ERR_CORRUPT naming the field. */
#define BAD_PFM(bytes, word) {bytes, sizeof(bytes) - 1, word}
    static const struct { const char *bytes; size_t len; const char *word; } bad[] = {
        BAD_PFM("PX\n1 1\n-1\n\0\0\0\0", "magic"),
        BAD_PFM("PF\n0 1\n-1\n", "width"),
        BAD_PFM("PF\n-3 1\n-1\n", "width"),
        BAD_PFM("PF\n99999999999999999999 1\n-1\n", "width"),
        BAD_PFM("PF\n1 1x\n-1\n", "height"),
        BAD_PFM("PF\n100000 100000\n-1\n", "exceeds"),
        BAD_PFM("PF\n1 1\n0\n", "scale"),
        BAD_PFM("PF\n1 1\nnan\n", "scale"),
        BAD_PFM("PF\n2 2\n-1\n\0\0\0\0\0\0\0\0", "truncated"),
        BAD_PFM("PF\n1 1\n-1\n\0\0\0\0\0\0\0\0\0\0\0\0\0\0", "trailing"),
        BAD_PFM("PF\n1 1\n-1", "whitespace"),
    };
#undef BAD_PFM
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        write_bytes(tmp_path("bad.pfm"), bad[i].bytes, bad[i].len);
        tw_result r = tw_image_read(tmp_path("bad.pfm"), NULL, &img, &err);
        CHECK(r != TW_OK && img.rgb == NULL && strstr(err.message, bad[i].word),
              "bad PFM %zu: r=%d message '%s' should mention '%s'", i, r, err.message,
              bad[i].word);
    }
}

/* NaN / Inf / negative pixels: errors naming file, pixel and channel; clamp_negative. */
static void test_validation(void)
{
    float px[2 * 2 * 3];
    for (int i = 0; i < 12; i++) px[i] = 0.5f;
    tw_image img;
    tw_error err;
    px[3 * 1 + 1] = NAN; /* image pixel (x=1, y=0), G */
    write_pfm(tmp_path("nan.pfm"), "PF", 2, 2, "-1", px, 3, 1);
    CHECK(tw_image_read(tmp_path("nan.pfm"), NULL, &img, &err) == TW_ERR_CORRUPT &&
              strstr(err.message, "nan.pfm") && strstr(err.message, "(x=1, y=0) channel G") &&
              strstr(err.message, "NaN"),
          "NaN message: %s", err.message);
    px[3 * 1 + 1] = 0.5f;
    px[3 * 2 + 2] = INFINITY; /* (x=0, y=1), B */
    write_pfm(tmp_path("inf.pfm"), "PF", 2, 2, "-1", px, 3, 1);
    CHECK(tw_image_read(tmp_path("inf.pfm"), NULL, &img, &err) == TW_ERR_CORRUPT &&
              strstr(err.message, "(x=0, y=1) channel B") && strstr(err.message, "infinite"),
          "Inf message: %s", err.message);
    px[3 * 2 + 2] = 0.5f;
    px[3 * 3 + 0] = -0.25f; /* (x=1, y=1), R */
    px[3 * 0 + 2] = -1e-6f;
    write_pfm(tmp_path("neg.pfm"), "PF", 2, 2, "-1", px, 3, 1);
    CHECK(tw_image_read(tmp_path("neg.pfm"), NULL, &img, &err) == TW_ERR_CORRUPT &&
              strstr(err.message, "(x=0, y=0) channel B") && strstr(err.message, "negative") &&
              strstr(err.message, "clamp"),
          "negative message: %s", err.message);
    tw_image_read_options opt = {.clamp_negative = 1};
    CHECK(tw_image_read(tmp_path("neg.pfm"), &opt, &img, &err) == TW_OK && img.clamped == 2 &&
              img.rgb[9] == 0.0f && img.rgb[2] == 0.0f && img.rgb[0] == 0.5f,
          "clamp_negative clamps and counts (%zu)", img.clamped);
    tw_image_free(&img);
    /* shape without an attribute */
    write_pfm(tmp_path("shape.pfm"), "PF", 2, 2, "-1", px, 3, 1);
    CHECK(tw_envmap_read(tmp_path("shape.pfm"), &opt, &img, &err) == TW_ERR_UNSUPPORTED &&
              strstr(err.message, "2 x 2"),
          "shape error: %s", err.message);
    write_bytes(tmp_path("junk.bin"), "hello world, not an image", 25);
    CHECK(tw_image_read(tmp_path("junk.bin"), NULL, &img, &err) == TW_ERR_UNSUPPORTED,
          "unknown magic: %s", err.message);
    CHECK(tw_image_read(tmp_path("missing.exr"), NULL, &img, &err) == TW_ERR_IO &&
              strstr(err.message, "missing.exr"),
          "missing file: %s", err.message);
}

/* ---- EXR ------------------------------------------------------------------------------ */

/* Starts an EXR file at path with one part (scanline or tiled) whose data and display windows
 * are w × h at (ox, oy); fills *ctxt and *part.  Returns 0 when OpenEXRCore refuses. */
static int start_exr(const char *path, exr_storage_t storage, int w, int h, int ox, int oy,
                     exr_compression_t comp, exr_context_t *ctxt, int *part)
{
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    if (exr_start_write(ctxt, path, EXR_WRITE_FILE_DIRECTLY, &init)) return 0;
    exr_add_part(*ctxt, storage == EXR_STORAGE_TILED ? "t" : "p", storage, part);
    exr_attr_box2i_t dw;
    memset(&dw, 0, sizeof dw);
    dw.min.x = ox;
    dw.min.y = oy;
    dw.max.x = ox + w - 1;
    dw.max.y = oy + h - 1;
    exr_attr_v2f_t swc;
    memset(&swc, 0, sizeof swc);
    exr_initialize_required_attr(*ctxt, *part, &dw, &dw, 1.0f, &swc, 1.0f,
                                 EXR_LINEORDER_INCREASING_Y, comp);
    return 1;
}

/* Writes an EXR directly with OpenEXRCore (independent of io/): data window origin (ox, oy),
 * the given channel names, pixel type and compression; channel c of pixel (x, y) holds
 * value(x, y, c) = (x + 3y + 7c) mod 23 (+0.5 for floats) scaled by `scale`. */
static int write_test_exr(const char *path, int w, int h, int ox, int oy, const char **names,
                          int nch, exr_pixel_type_t type, exr_compression_t comp, double scale)
{
    exr_context_t ctxt;
    int part;
    if (!start_exr(path, EXR_STORAGE_SCANLINE, w, h, ox, oy, comp, &ctxt, &part)) return 0;
    for (int c = 0; c < nch; c++)
        exr_add_channel(ctxt, part, names[c], type, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1);
    if (exr_write_header(ctxt)) return 0;
    size_t n = (size_t)w * h;
    uint32_t *u = malloc(n * 4 * (size_t)nch);
    float *f = (float *)u;
    uint16_t *hv = malloc(n * 2 * (size_t)nch);
    for (int c = 0; c < nch; c++)
        for (int y = 0; y < h; y++)
            for (int x = 0; x < w; x++) {
                size_t i = (size_t)c * n + (size_t)y * w + x;
                int v = (x + 3 * y + 7 * c) % 23;
                if (type == EXR_PIXEL_UINT) u[i] = (uint32_t)v;
                else f[i] = (float)((v + 0.5) * scale);
                if (type == EXR_PIXEL_HALF) { /* exact in half: small multiples of 1/2 */
                    float fv = f[i];
                    uint32_t b;
                    memcpy(&b, &fv, 4);
                    int e = (int)((b >> 23) & 0xff) - 127 + 15;
                    hv[i] = (uint16_t)(((b >> 16) & 0x8000) | (e << 10) | ((b >> 13) & 0x3ff));
                }
            }
    int32_t spc;
    exr_get_scanlines_per_chunk(ctxt, part, &spc);
    exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
    int ready = 0, ok = 1;
    for (int y = oy; y < oy + h && ok; y += spc) {
        exr_chunk_info_t ci;
        ok = exr_write_scanline_chunk_info(ctxt, part, y, &ci) == 0;
        ok = ok && (ready ? exr_encoding_update(ctxt, part, &ci, &enc)
                          : exr_encoding_initialize(ctxt, part, &ci, &enc)) == 0;
        ready = 1;
        for (int c = 0; ok && c < enc.channel_count; c++) {
            int k = -1;
            for (int q = 0; q < nch; q++)
                if (!strcmp(enc.channels[c].channel_name, names[q])) k = q;
            size_t off = (size_t)k * n + (size_t)(ci.start_y - oy) * w;
            int bpe = type == EXR_PIXEL_HALF ? 2 : 4;
            enc.channels[c].encode_from_ptr =
                type == EXR_PIXEL_HALF ? (const uint8_t *)(hv + off) : (const uint8_t *)(u + off);
            enc.channels[c].user_pixel_stride = bpe;
            enc.channels[c].user_line_stride = bpe * w;
            enc.channels[c].user_bytes_per_element = (int16_t)bpe;
            enc.channels[c].user_data_type = (uint16_t)type;
        }
        ok = ok && exr_encoding_choose_default_routines(ctxt, part, &enc) == 0 &&
             exr_encoding_run(ctxt, part, &enc) == 0;
    }
    if (ready) exr_encoding_destroy(ctxt, &enc);
    ok = exr_finish(&ctxt) == 0 && ok;
    free(u);
    free(hv);
    return ok;
}

/* Writes a tiled (optionally mip-mapped) RGB float EXR directly with OpenEXRCore: data
 * window origin (ox, oy), tiles of tw × th; level l holds value (x + 3y + 7c) mod 23 + l·100
 * so that reading a level other than 0 would be noticed. */
static int write_tiled_exr(const char *path, int w, int h, int ox, int oy, int tw, int th,
                           int mip)
{
    exr_context_t ctxt;
    int part;
    if (!start_exr(path, EXR_STORAGE_TILED, w, h, ox, oy, EXR_COMPRESSION_ZIP, &ctxt, &part))
        return 0;
    static const char *names[3] = {"B", "G", "R"};
    for (int c = 0; c < 3; c++)
        exr_add_channel(ctxt, part, names[c], EXR_PIXEL_FLOAT, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1);
    exr_set_tile_descriptor(ctxt, part, (uint32_t)tw, (uint32_t)th,
                            mip ? EXR_TILE_MIPMAP_LEVELS : EXR_TILE_ONE_LEVEL, EXR_TILE_ROUND_DOWN);
    exr_attr_set_envmap(ctxt, part, "envmap", EXR_ENVMAP_LATLONG);
    if (exr_write_header(ctxt)) return 0;
    int32_t levels = 1;
    exr_get_tile_levels(ctxt, part, &levels, NULL);
    float *buf = malloc(sizeof(float) * (size_t)tw * th);
    exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
    int ready = 0, ok = 1;
    for (int l = 0; l < levels && ok; l++) {
        int32_t lw, lh;
        exr_get_level_sizes(ctxt, part, l, l, &lw, &lh);
        for (int ty = 0; ty * th < lh && ok; ty++)
            for (int tx = 0; tx * tw < lw && ok; tx++) {
                exr_chunk_info_t ci;
                ok = exr_write_tile_chunk_info(ctxt, part, tx, ty, l, l, &ci) == 0;
                ok = ok && (ready ? exr_encoding_update(ctxt, part, &ci, &enc)
                                  : exr_encoding_initialize(ctxt, part, &ci, &enc)) == 0;
                ready = 1;
                float *planes = malloc(sizeof(float) * 3 * (size_t)ci.width * ci.height);
                for (int c = 0; ok && c < enc.channel_count; c++) {
                    int k = !strcmp(enc.channels[c].channel_name, "R") ? 0
                          : !strcmp(enc.channels[c].channel_name, "G") ? 1 : 2;
                    float *pl = planes + (size_t)c * ci.width * ci.height;
                    for (int y = 0; y < ci.height; y++)
                        for (int x = 0; x < ci.width; x++) {
                            int gx = tx * tw + x, gy = ty * th + y;
                            pl[(size_t)y * ci.width + x] = (float)((gx + 3 * gy + 7 * k) % 23 + 100 * l);
                        }
                    enc.channels[c].encode_from_ptr = (const uint8_t *)pl;
                    enc.channels[c].user_pixel_stride = 4;
                    enc.channels[c].user_line_stride = 4 * ci.width;
                    enc.channels[c].user_bytes_per_element = 4;
                    enc.channels[c].user_data_type = EXR_PIXEL_FLOAT;
                }
                ok = ok && exr_encoding_choose_default_routines(ctxt, part, &enc) == 0 &&
                     exr_encoding_run(ctxt, part, &enc) == 0;
                free(planes);
            }
    }
    if (ready) exr_encoding_destroy(ctxt, &enc);
    ok = exr_finish(&ctxt) == 0 && ok;
    free(buf);
    return ok;
}

/* Tiled files (one level and mip-mapped, partial edge tiles, data-window offsets) read
 * level 0 exactly. */
static void test_exr_tiled(void)
{
    for (int mip = 0; mip < 2; mip++) {
        int w = 70, h = 35, ox = mip ? -13 : 4, oy = mip ? 9 : -2;
        if (!write_tiled_exr(tmp_path("tile.exr"), w, h, ox, oy, 16, 8, mip)) {
            CHECK(0, "fixture tiled EXR write failed");
            continue;
        }
        tw_image img;
        tw_error err;
        tw_result r = tw_envmap_read(tmp_path("tile.exr"), NULL, &img, &err);
        CHECK(r == TW_OK, "tiled mip=%d: %s", mip, err.message);
        if (r != TW_OK) continue;
        int bad = 0;
        for (int y = 0; y < h; y++)
            for (int x = 0; x < w; x++)
                for (int c = 0; c < 3; c++)
                    bad += img.rgb[3 * ((size_t)y * w + x) + c] != (float)((x + 3 * y + 7 * c) % 23);
        CHECK(img.width == w && img.height == h && bad == 0 && img.layout == TW_ENVMAP_LATLONG,
              "tiled mip=%d: level 0 exact (%d wrong)", mip, bad);
        tw_image_free(&img);
    }
}

/* EXRs written directly with OpenEXRCore read back exactly: RGB/RGBA/Y, uint/half/float,
 * lossless compressions, data-window offsets. */
static void test_exr_variants(void)
{
    static const char *rgba[4] = {"A", "B", "G", "R"}, *rgb[3] = {"R", "G", "B"}, *y1[1] = {"Y"};
    static const exr_compression_t comps[] = {EXR_COMPRESSION_NONE, EXR_COMPRESSION_RLE,
                                              EXR_COMPRESSION_ZIPS, EXR_COMPRESSION_ZIP,
                                              EXR_COMPRESSION_PIZ};
    static const exr_pixel_type_t types[] = {EXR_PIXEL_HALF, EXR_PIXEL_FLOAT, EXR_PIXEL_UINT};
    int cases = 0;
    for (size_t ci = 0; ci < sizeof comps / sizeof comps[0]; ci++)
        for (size_t ti = 0; ti < 3; ti++)
            for (int layout = 0; layout < 3; layout++) {
                const char **names = layout == 0 ? rgb : layout == 1 ? rgba : y1;
                int nch = layout == 0 ? 3 : layout == 1 ? 4 : 1;
                int w = 37, h = 21, ox = -5 + 3 * (int)ci, oy = 11;
                const char *path = tmp_path("v.exr");
                if (!write_test_exr(path, w, h, ox, oy, names, nch, types[ti], comps[ci], 1.0)) {
                    CHECK(0, "fixture EXR write failed");
                    continue;
                }
                tw_image img;
                tw_error err;
                tw_result r = tw_image_read(path, NULL, &img, &err);
                CHECK(r == TW_OK, "EXR comp %d type %d layout %d: %s", (int)comps[ci],
                      (int)types[ti], layout, err.message);
                if (r != TW_OK) continue;
                cases++;
                CHECK(img.width == w && img.height == h, "EXR size %dx%d", img.width, img.height);
                int bad = 0;
                for (int yy = 0; yy < h; yy++)
                    for (int xx = 0; xx < w; xx++)
                        for (int c = 0; c < 3; c++) {
                            /* file channel index: R is rgb[0] / rgba[3] / Y */
                            int k = layout == 0 ? c : layout == 1 ? 3 - c : 0;
                            int v = (xx + 3 * yy + 7 * k) % 23;
                            double want = types[ti] == EXR_PIXEL_UINT ? v : v + 0.5;
                            if (img.rgb[3 * ((size_t)yy * w + xx) + c] != (float)want) bad++;
                        }
                CHECK(bad == 0, "EXR comp %d type %d layout %d: %d wrong values", (int)comps[ci],
                      (int)types[ti], layout, bad);
                CHECK(img.source_channels == (layout == 0 ? 3 : layout == 1 ? 4 : 1), "channels");
                tw_image_free(&img);
            }
    CHECK(cases == 45, "all 45 EXR variants read (%d)", cases);
    /* Lossy compressions the library implements: PXR24 keeps 24-bit floats (these values
     * exactly); B44/B44A quantize 4x4 half blocks (measured worst 9.8% on small values
     * next to large ones in this ramp). */
    static const exr_compression_t lossy[] = {EXR_COMPRESSION_PXR24, EXR_COMPRESSION_B44,
                                              EXR_COMPRESSION_B44A};
    for (int li = 0; li < 3; li++) {
        exr_pixel_type_t t = li == 0 ? EXR_PIXEL_FLOAT : EXR_PIXEL_HALF;
        if (!write_test_exr(tmp_path("l.exr"), 40, 24, 0, 0, rgb, 3, t, lossy[li], 0.25)) {
            CHECK(0, "fixture lossy EXR write failed");
            continue;
        }
        tw_image img;
        tw_error err;
        tw_result r = tw_image_read(tmp_path("l.exr"), NULL, &img, &err);
        CHECK(r == TW_OK, "lossy comp %d: %s", (int)lossy[li], err.message);
        if (r != TW_OK) continue;
        double worst = 0;
        for (int yy = 0; yy < 24; yy++)
            for (int xx = 0; xx < 40; xx++)
                for (int c = 0; c < 3; c++) {
                    double want = ((xx + 3 * yy + 7 * c) % 23 + 0.5) * 0.25;
                    worst = fmax(worst, fabs(img.rgb[3 * ((size_t)yy * 40 + xx) + c] - want) / want);
                }
        CHECK(worst < (li == 0 ? 1e-4 : 0.15), "lossy comp %d: worst relative error %.3g",
              (int)lossy[li], worst);
        tw_image_free(&img);
    }
    /* A file with no usable channel names the channels it has. */
    static const char *zq[2] = {"Q", "Z"};
    write_test_exr(tmp_path("nochan.exr"), 4, 4, 0, 0, zq, 2, EXR_PIXEL_FLOAT,
                   EXR_COMPRESSION_ZIP, 1.0);
    tw_image img;
    tw_error err;
    CHECK(tw_image_read(tmp_path("nochan.exr"), NULL, &img, &err) == TW_ERR_UNSUPPORTED &&
              strstr(err.message, "Q, Z"),
          "no channels: %s", err.message);
}

/* Our EXR writer: float exact, half to half precision, envmap attribute round trip, atomic
 * output; truncated and damaged files fail cleanly. */
static void test_exr_writer_and_corruption(uint64_t *rng)
{
    int w = 64, h = 32;
    float *px = malloc(sizeof(float) * 3 * w * h);
    for (int i = 0; i < 3 * w * h; i++) px[i] = (float)(th_rand_unit(rng) * 100.0);
    tw_error err;
    tw_image img;
    CHECK(tw_image_write_exr(tmp_path("f.exr"), px, w, h, TW_EXR_FLOAT, TW_ENVMAP_LATLONG, &err) ==
              TW_OK, "write float: %s", err.message);
    CHECK(tw_image_read(tmp_path("f.exr"), NULL, &img, &err) == TW_OK, "read: %s", err.message);
    CHECK(img.layout == TW_ENVMAP_LATLONG && memcmp(img.rgb, px, sizeof(float) * 3 * w * h) == 0,
          "float EXR exact, envmap attribute kept");
    tw_image_free(&img);
    CHECK(tw_image_write_exr(tmp_path("h.exr"), px, 8, 48, TW_EXR_HALF, TW_ENVMAP_CUBE, &err) ==
              TW_OK, "write half: %s", err.message);
    CHECK(tw_image_read(tmp_path("h.exr"), NULL, &img, &err) == TW_OK, "read: %s", err.message);
    double worst = 0;
    for (int i = 0; i < 3 * 8 * 48; i++)
        worst = fmax(worst, fabs(img.rgb[i] - px[i]) / fmax(px[i], 1e-3));
    CHECK(img.layout == TW_ENVMAP_CUBE && worst < 1.0 / 1024, "half EXR within half precision "
          "(%.3g)", worst);
    tw_image_free(&img);
    CHECK(count_temporaries() == 0, "no temporaries left after writing");
    CHECK(tw_image_write_exr("/nonexistent-dir/x.exr", px, w, h, TW_EXR_FLOAT,
                             TW_ENVMAP_UNKNOWN, &err) == TW_ERR_IO, "unwritable path fails");
    /* Truncations at many lengths and byte damage: never a crash, truncation always an error. */
    size_t n;
    unsigned char *bytes = th_slurp(tmp_path("f.exr"), &n);
    int trunc_ok = 1, damage_runs = 0;
    for (int k = 1; k < 20; k++) {
        size_t len = n * (size_t)k / 20;
        write_bytes(tmp_path("t.exr"), bytes, len);
        if (tw_image_read(tmp_path("t.exr"), NULL, &img, &err) == TW_OK) {
            trunc_ok = 0;
            tw_image_free(&img);
        } else if (img.rgb != NULL) trunc_ok = 0;
    }
    CHECK(trunc_ok, "every truncated EXR is refused");
    for (int k = 0; k < 40; k++) {
        unsigned char *copy = malloc(n);
        memcpy(copy, bytes, n);
        for (int q = 0; q < 8; q++) copy[th_rand_u64(rng) % n] ^= (unsigned char)(1 + th_rand_u64(rng) % 255);
        write_bytes(tmp_path("d.exr"), copy, n);
        if (tw_image_read(tmp_path("d.exr"), NULL, &img, &err) == TW_OK) tw_image_free(&img);
        damage_runs++;
        free(copy);
    }
    CHECK(damage_runs == 40, "damaged EXRs handled without a crash");
    free(bytes);
    free(px);
}

/* PNG tone map and PFM writer. */
static void test_writers(void)
{
    float px[4 * 3] = {0.5f, 0.002f, 2.0f, 0.0f, 1.0f, -1.0f, 0.25f, 0.25f, 0.25f, 8, 8, 8};
    tw_error err;
    CHECK(tw_image_write_png(tmp_path("o.png"), px, 2, 2, 0.0, &err) == TW_OK, "png: %s",
          err.message);
    size_t n;
    unsigned char *b = th_slurp(tmp_path("o.png"), &n);
    CHECK(b && n > 8 && b[1] == 'P' && b[2] == 'N' && b[3] == 'G', "PNG signature");
    free(b);
    /* Decode it back through the test's own stb_image PNG decoder. */
    int w, h, c;
    unsigned char *d = stbi_load(tmp_path("o.png"), &w, &h, &c, 3);
    /* sRGB OETF: 0.5 → 0.7354 → 188; 0.002 → 0.02584 → 7; 2 → 255; 0.25 → 0.5371 → 137. */
    CHECK(d && w == 2 && h == 2 && d[0] == 188 && d[1] == 7 && d[2] == 255 && d[3] == 0 &&
              d[4] == 255 && d[5] == 0 && d[6] == 137 && d[9] == 255,
          "PNG tone map values %d %d %d %d", d ? d[0] : -1, d ? d[1] : -1, d ? d[6] : -1,
          d ? d[9] : -1);
    stbi_image_free(d);
    CHECK(tw_image_write_png(tmp_path("e.png"), px, 2, 2, -1.0, &err) == TW_OK, "png exp");
    d = stbi_load(tmp_path("e.png"), &w, &h, &c, 3);
    CHECK(d && d[2] == 255 && d[6] == 99, "exposure -1 halves: 2 -> 255, 0.25 -> %d",
          d ? d[6] : -1); /* 0.125 → 0.3902 → 99.5 → 99 or 100 */
    stbi_image_free(d);
    float q[6 * 3];
    for (int i = 0; i < 18; i++) q[i] = (float)i * 0.75f;
    CHECK(tw_image_write_pfm(tmp_path("o.pfm"), q, 3, 2, &err) == TW_OK, "pfm write");
    tw_image img;
    CHECK(tw_image_read(tmp_path("o.pfm"), NULL, &img, &err) == TW_OK &&
              memcmp(img.rgb, q, sizeof q) == 0,
          "PFM write/read exact");
    tw_image_free(&img);
    tw_image im2 = {3, 2, q, TW_ENVMAP_UNKNOWN, 3, "mem", 0, NULL};
    CHECK(tw_image_write(tmp_path("o.tif"), &im2, &err) == TW_ERR_INVALID_ARGUMENT, "bad ext");
    CHECK(count_temporaries() == 0, "no temporaries left");
}

/* Radiance .hdr written by stb_image_write (RLE) reads back to RGBE precision; every
 * truncation is refused and damaged bytes never crash the reader. */
static void test_hdr_damage(uint64_t *rng)
{
    extern int stbi_write_hdr(const char *, int, int, int, const float *);
    int w = 48, h = 24;
    float *px = malloc(sizeof(float) * 3 * w * h);
    for (int i = 0; i < 3 * w * h; i++) px[i] = (float)(0.01 + 50 * th_rand_unit(rng));
    CHECK(stbi_write_hdr(tmp_path("s.hdr"), w, h, 3, px) == 1, "fixture hdr");
    tw_image img;
    tw_error err;
    CHECK(tw_envmap_read(tmp_path("s.hdr"), NULL, &img, &err) == TW_OK && img.width == w &&
              img.height == h && img.layout == TW_ENVMAP_LATLONG,
          "hdr read: %s", err.message);
    double worst = 0;
    for (int i = 0; img.rgb && i < 3 * w * h; i++) { /* RGBE: 8 bits below the pixel's max */
        const float *q = px + 3 * (i / 3);
        double mx = fmax(q[0], fmax(q[1], q[2]));
        worst = fmax(worst, fabs(img.rgb[i] - px[i]) / mx);
    }
    CHECK(worst < 1.0 / 128, "RGBE precision (%.3g of the pixel's largest channel)", worst);
    tw_image_free(&img);
    size_t n;
    unsigned char *b = th_slurp(tmp_path("s.hdr"), &n);
    int refused = 0;
    for (size_t len = 1; len < n; len += 1 + len / 16) {
        write_bytes(tmp_path("st.hdr"), b, len);
        if (tw_image_read(tmp_path("st.hdr"), NULL, &img, &err) != TW_OK) refused++;
        else tw_image_free(&img);
    }
    int tried = 0;
    for (size_t len = 1; len < n; len += 1 + len / 16) tried++;
    CHECK(refused == tried, "every truncated .hdr refused (%d of %d)", refused, tried);
    for (int k = 0; k < 60; k++) {
        unsigned char *copy = malloc(n);
        memcpy(copy, b, n);
        for (int q = 0; q < 4; q++) copy[th_rand_u64(rng) % n] = (unsigned char)th_rand_u64(rng);
        write_bytes(tmp_path("sd.hdr"), copy, n);
        tw_image_read_options opt = {.clamp_negative = 1};
        if (tw_image_read(tmp_path("sd.hdr"), &opt, &img, &err) == TW_OK) tw_image_free(&img);
        free(copy);
    }
    CHECK(1, "damaged .hdr files survived");
    free(b);
    free(px);
}

/* Inputs the fuzzers of fuzz/fuzz_image_*.c found or aim at, each refused with a message and
 * an empty image: a PNM behind a Radiance-looking header (stb_image used to decode it as a
 * 0-pixel-wide image that the reader returned as valid), the zero-length RLE run on which
 * Debian 12's stb_image loops forever (CVE-2021-42715), an over-long PFM header token (its
 * text used to be printed without a terminating NUL), and a small EXR whose dataWindow claims
 * millions of pixels (the reader used to allocate and clear them before finding the chunks
 * cannot hold them; a 1 KB file cost 3 GB). */
static void test_fuzz_regressions(void)
{
    static const unsigned char pnm[] = "P6\377\377\377\0\0\0\0\0A\377\377\377\n\n-Y 1 +X 4\n"
                                       "\207\230\245wby b_ts\215\231\254w\304w";
    write_bytes(tmp_path("pnm.hdr"), pnm, sizeof pnm - 1);
    tw_image img;
    tw_error err;
    memset(&img, 0, sizeof img);
    tw_result r = tw_hdr_read(tmp_path("pnm.hdr"), &img, &err);
    CHECK(r == TW_ERR_CORRUPT && !img.rgb && strstr(err.message, "not a Radiance file"),
          "PNM bytes through the HDR reader: %s (%d x %d)", r ? err.message : "accepted",
          img.width, img.height);
    tw_image_free(&img);
    /* 8 wide, RLE: channel 0 is a dump of 0 pixels, then the data stb would loop on */
    static const unsigned char zero_run[] = "#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 8\n"
                                            "\2\2\0\10\0";
    write_bytes(tmp_path("zero.hdr"), zero_run, sizeof zero_run - 1);
    r = tw_image_read(tmp_path("zero.hdr"), NULL, &img, &err);
    CHECK(r == TW_ERR_CORRUPT && !img.rgb && strstr(err.message, "scanline 0"),
          "zero-length RLE run: %s", r ? err.message : "accepted");
    tw_image_free(&img);
    static const char longtok[] = "PF\n1234567890123456789012345678901234567890 2\n-1.0\n";
    write_bytes(tmp_path("long.pfm"), longtok, sizeof longtok - 1);
    r = tw_image_read(tmp_path("long.pfm"), NULL, &img, &err);
    CHECK(r == TW_ERR_CORRUPT && !img.rgb &&
              strstr(err.message, "PFM width \"1234567890123456789012345678901\" is not"),
          "over-long PFM width token: %s", r ? err.message : "accepted");
    tw_image_free(&img);
    /* a valid 16 × 8 RLE file (OpenEXRCore, one scanline a chunk), dataWindow widened to 2^22 */
    static const char *rgb[3] = {"B", "G", "R"};
    CHECK(write_test_exr(tmp_path("wide.exr"), 16, 8, 0, 0, rgb, 3, EXR_PIXEL_HALF,
                         EXR_COMPRESSION_RLE, 1.0), "fixture EXR");
    size_t n = 0;
    unsigned char *b = th_slurp(tmp_path("wide.exr"), &n);
    static const char key[] = "dataWindow\0box2i"; /* name, type, then size 16 and 4 int32 */
    unsigned char *at = NULL;
    for (size_t i = 0; b && !at && i + sizeof key <= n; i++)
        if (!memcmp(b + i, key, sizeof key)) at = b + i;
    CHECK(at && (size_t)(at - b) + sizeof key + 20 <= n, "dataWindow attribute in the fixture");
    if (at) {
        int32_t max_x = (1 << 22) - 1;
        memcpy(at + sizeof key + 4 + 8, &max_x, 4); /* little-endian host, as EXR */
        write_bytes(tmp_path("wide.exr"), b, n);
        r = tw_image_read(tmp_path("wide.exr"), NULL, &img, &err);
        CHECK(r == TW_ERR_CORRUPT && !img.rgb && strstr(err.message, "claims"),
              "%zu-byte EXR claiming 2^22 x 8 pixels: %s", n, r ? err.message : "accepted");
        tw_image_free(&img);
    }
    free(b);
}

/* ---- geometry and resampling ---------------------------------------------------------- */

/* Returns the lat-long pixel solid angle written out independently of io/envmap.c. */
static double ll_pixel_sa(int w, int h, int y)
{
    return (2 * PI / w) * (cos(PI * y / h) - cos(PI * (y + 1) / h));
}

/* Lat-long pixel centres follow the documented formula; pixel_of_dir inverts it. */
static void test_latlong_geometry(void)
{
    int w = 64, h = 32, bad = 0;
    double sum = 0;
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            double d[3], phi = 2 * PI * (x + 0.5) / w, th = PI * (y + 0.5) / h;
            tw_envmap_dir(TW_ENVMAP_LATLONG, w, h, x + 0.5, y + 0.5, d);
            double want[3] = {sin(phi) * sin(th), cos(th), -cos(phi) * sin(th)};
            for (int k = 0; k < 3; k++) bad += fabs(d[k] - want[k]) > 1e-14;
            int px, py;
            tw_envmap_pixel_of_dir(TW_ENVMAP_LATLONG, w, h, d, &px, &py);
            bad += px != x || py != y;
            sum += tw_envmap_pixel_solid_angle(TW_ENVMAP_LATLONG, w, h, x, y);
        }
    CHECK(bad == 0, "lat-long centres and inverse (%d bad)", bad);
    CHECK_NEAR(sum, 4 * PI, 1e-12, "lat-long pixels sum to 4pi");
    /* OpenEXR axes: centre column looks down +Z, quarter width +X, top is +Y. */
    double d[3];
    tw_envmap_dir(TW_ENVMAP_LATLONG, w, h, w / 2.0, h / 2.0, d);
    CHECK(fabs(d[2] - 1) < 1e-15, "centre is +Z");
    tw_envmap_dir(TW_ENVMAP_LATLONG, w, h, w / 4.0, h / 2.0, d);
    CHECK(fabs(d[0] - 1) < 1e-15, "quarter is +X");
    tw_envmap_dir(TW_ENVMAP_LATLONG, w, h, 3, 0, d);
    CHECK(fabs(d[1] - 1) < 1e-15, "top is +Y");
    /* cube strip geometry agrees with the domain's */
    tw_domain cube;
    tw_domain_init(&cube, TW_DOMAIN_CUBE, 3);
    sum = 0;
    bad = 0;
    for (int y = 0; y < 48; y++)
        for (int x = 0; x < 8; x++) {
            double c[3], e[3];
            tw_envmap_dir(TW_ENVMAP_CUBE, 8, 48, x + 0.5, y + 0.5, c);
            tw_domain_texel_center(&cube, (size_t)y * 8 + x, e);
            for (int k = 0; k < 3; k++) bad += fabs(c[k] - e[k]) > 1e-14;
            sum += tw_envmap_pixel_solid_angle(TW_ENVMAP_CUBE, 8, 48, x, y);
        }
    CHECK(bad == 0 && fabs(sum - 4 * PI) < 1e-12, "cube strip geometry");
}

/* Makes a W × W/2 lat-long test image with smooth content plus noise. */
static tw_image make_latlong(int w, uint64_t *rng)
{
    tw_image img = {w, w / 2, malloc(sizeof(float) * 3 * (size_t)w * (w / 2)), TW_ENVMAP_LATLONG,
                    3, "mem", 0, NULL};
    for (int y = 0; y < w / 2; y++)
        for (int x = 0; x < w; x++)
            for (int c = 0; c < 3; c++)
                img.rgb[3 * ((size_t)y * w + x) + c] =
                    (float)(1.0 + 0.5 * sin(0.1 * x + c) * cos(0.07 * y) + 0.3 * th_rand_unit(rng));
    return img;
}

/* Energy is preserved, constants stay constant, no aliasing, and a sun keeps the sky. */
static void test_resample(uint64_t *rng)
{
    tw_error err;
    tw_resample_stats st;
    for (int kind = 1; kind <= 2; kind++)
        for (int li = 0; li < 3; li++) {
            static const unsigned lv[3] = {3, 5, 6};
            static const int ws[3] = {256, 1024, 200};
            tw_domain d;
            tw_domain_init(&d, (tw_domain_kind)kind, lv[li]);
            tw_image img = make_latlong(ws[li], rng);
            double in[3] = {0, 0, 0}, out[3];
            for (int y = 0; y < img.height; y++)
                for (int x = 0; x < img.width; x++)
                    for (int c = 0; c < 3; c++)
                        in[c] += img.rgb[3 * ((size_t)y * img.width + x) + c] *
                                 ll_pixel_sa(img.width, img.height, y);
            double *t = malloc(sizeof(double) * 3 * tw_domain_texels(&d));
            CHECK(tw_envmap_resample(&img, &d, t, &st, &err) == TW_OK, "resample");
            tw_envmap_domain_integral(&d, t, out);
            for (int c = 0; c < 3; c++)
                CHECK(fabs(out[c] - in[c]) <= 1e-9 * in[c], "%s L=%u W=%d: energy %.15g vs %.15g",
                      tw_domain_kind_name(d.kind), d.level, img.width, out[c], in[c]);
            /* constant map */
            for (size_t i = 0; i < 3 * (size_t)img.width * img.height; i++) img.rgb[i] = 1.0f;
            tw_envmap_resample(&img, &d, t, &st, &err);
            double worst = 0;
            for (size_t i = 0; i < 3 * tw_domain_texels(&d); i++) worst = fmax(worst, fabs(t[i] - 1));
            CHECK(worst < 2e-4, "%s L=%u W=%d: constant map stays constant (worst %.3g)",
                  tw_domain_kind_name(d.kind), d.level, img.width, worst);
            printf("%s L=%u from %dx%d: constant-map worst deviation %.3g\n",
                   tw_domain_kind_name(d.kind), d.level, img.width, img.height, worst);
            free(t);
            tw_image_free(&img);
        }
    /* Aliasing: a pixel-frequency checkerboard 0/2 averages to 1 within 2% per texel. */
    for (int kind = 1; kind <= 2; kind++) {
        tw_domain d;
        tw_domain_init(&d, (tw_domain_kind)kind, 5);
        tw_image img = make_latlong(1024, rng);
        for (int y = 0; y < 512; y++)
            for (int x = 0; x < 1024; x++)
                for (int c = 0; c < 3; c++) img.rgb[3 * ((size_t)y * 1024 + x) + c] = ((x + y) & 1) ? 2.0f : 0.0f;
        double *t = malloc(sizeof(double) * 3 * tw_domain_texels(&d));
        tw_envmap_resample(&img, &d, t, &st, &err);
        double worst = 0;
        for (size_t i = 0; i < 3 * tw_domain_texels(&d); i++) worst = fmax(worst, fabs(t[i] - 1));
        /* Point sampling would give 0 or 2 (error 1).  Area weighting leaves only the
         * imbalance of partially covered boundary pixels, about 1/(pixels per texel). */
        CHECK(worst < 0.06, "%s: checkerboard does not alias (worst %.3g)",
              tw_domain_kind_name(d.kind), worst);
        free(t);
        tw_image_free(&img);
    }
    /* Sun: one pixel at 1e5 × the mean; the sky elsewhere is unchanged, the sun's energy is
     * all there, in texels touching the sun pixel. */
    tw_domain d;
    tw_domain_init(&d, TW_DOMAIN_CUBE, 5);
    tw_image sky = make_latlong(1024, rng), sun = make_latlong(1024, rng);
    memcpy(sun.rgb, sky.rgb, sizeof(float) * 3 * 1024 * 512);
    double mean = 0;
    for (size_t i = 0; i < 3 * 1024 * 512; i++) mean += sky.rgb[i];
    mean /= 3 * 1024 * 512;
    int sx = 700, sy = 140;
    for (int c = 0; c < 3; c++) sun.rgb[3 * ((size_t)sy * 1024 + sx) + c] = (float)(1e5 * mean);
    size_t nt = tw_domain_texels(&d);
    double *a = malloc(sizeof(double) * 3 * nt), *b = malloc(sizeof(double) * 3 * nt);
    tw_envmap_resample(&sky, &d, a, &st, &err);
    tw_envmap_resample(&sun, &d, b, &st, &err);
    double excess = 0, got = 0;
    for (int c = 0; c < 3; c++)
        excess += ((double)sun.rgb[3 * ((size_t)sy * 1024 + sx) + c] -
                   sky.rgb[3 * ((size_t)sy * 1024 + sx) + c]) * ll_pixel_sa(1024, 512, sy);
    double sun_dir[3];
    tw_envmap_dir(TW_ENVMAP_LATLONG, 1024, 512, sx + 0.5, sy + 0.5, sun_dir);
    int changed = 0, far_changed = 0;
    for (size_t t = 0; t < nt; t++) {
        double dlt = 0;
        for (int c = 0; c < 3; c++) dlt += (b[3 * t + c] - a[3 * t + c]);
        if (dlt != 0) {
            changed++;
            double cd[3];
            tw_domain_texel_center(&d, t, cd);
            double cosang = cd[0] * sun_dir[0] + cd[1] * sun_dir[1] + cd[2] * sun_dir[2];
            if (cosang < cos(0.1)) far_changed++;
            unsigned f = (unsigned)(t / 1024), r = (unsigned)(t % 1024 / 32), cc = (unsigned)(t % 32);
            got += dlt * tw_domain_texel_solid_angle(&d, f, r, cc);
        }
    }
    CHECK(changed >= 1 && changed <= 4 && far_changed == 0,
          "sun lands in %d texels near its direction (%d far)", changed, far_changed);
    CHECK(fabs(got - excess) <= 1e-9 * excess, "sun energy %.12g vs %.12g", got, excess);
    double ia[3], ib[3], sa_[3], sb[3];
    tw_envmap_domain_integral(&d, b, ib);
    tw_envmap_integral(&sun, sb);
    tw_envmap_domain_integral(&d, a, ia);
    tw_envmap_integral(&sky, sa_);
    for (int c = 0; c < 3; c++) {
        CHECK(fabs(ib[c] - sb[c]) <= 1e-6 * sb[c], "sun map total preserved");
        CHECK(fabs((ib[c] - ia[c]) - (sb[c] - sa_[c])) <= 1e-9 * sb[c],
              "the sun adds exactly its own energy");
    }
    free(a);
    free(b);
    tw_image_free(&sky);
    tw_image_free(&sun);
}

/* Upsampling a small lat-long map (pixels 14–40 texels across, where the resampler fills
 * the texels inside one pixel directly and splats only near pixel edges) against an
 * independent quadrature: each texel cut into K × K cells, each cell's exact solid angle given
 * the value of the pixel holding its centre.  A texel whose (K+1)² cell corners all lie in
 * one pixel must come out as that pixel's value to rounding (the splat alone reaches it only
 * to its coverage error, 1e-6 to 4e-5); any other texel within 2·ΔL/K of the quadrature
 * (a row of cells along a pixel edge may be assigned to either side).  The energy holds to
 * 1e-6: the texels filled whole may hide slivers of a neighbouring pixel that their nine
 * test points miss (measured ≤ 1e-7). */
static void test_upsample(void)
{
    enum { K = 16 };
    for (int kind = 1; kind <= 2; kind++)
        for (int L = 5 + kind; L <= 5 + kind; L++) { /* cube 6, octahedron 7 */
            tw_domain d;
            tw_domain_init(&d, (tw_domain_kind)kind, (unsigned)L);
            int w = 16, h = 8;
            tw_image img = {w, h, malloc(sizeof(float) * 3 * (size_t)w * h), TW_ENVMAP_LATLONG,
                            3, "mem", 0, NULL};
            for (int i = 0; i < 3 * w * h; i++) img.rgb[i] = (float)(1 + (i * 7919) % 13);
            size_t nt = tw_domain_texels(&d);
            double *t = malloc(sizeof(double) * 3 * nt);
            tw_resample_stats st;
            tw_error err;
            CHECK(tw_envmap_resample(&img, &d, t, &st, &err) == TW_OK, "upsample: %s", err.message);
            unsigned n = tw_domain_side(&d);
            size_t inner = 0, bad_inner = 0, bad_edge = 0, k = 0;
            double worst_inner = 0, worst_edge = 0;
            for (unsigned f = 0; f < tw_domain_faces(&d); f++)
                for (unsigned r = 0; r < n; r++)
                    for (unsigned c = 0; c < n; c++, k++) {
                        double ref[3] = {0, 0, 0}, om = 0;
                        int first = -1, one = 1;
                        for (int j = 0; j <= K; j++)
                            for (int i = 0; i <= K; i++) {
                                double dir[3];
                                int x, y;
                                tw_domain_to_dir(&d, f, (c + (double)i / K) / n, (r + (double)j / K) / n,
                                                 dir);
                                tw_envmap_pixel_of_dir(TW_ENVMAP_LATLONG, w, h, dir, &x, &y);
                                if (first < 0) first = y * w + x;
                                one &= y * w + x == first;
                            }
                        for (int j = 0; j < K; j++)
                            for (int i = 0; i < K; i++) {
                                double u0 = (c + (double)i / K) / n, v0 = (r + (double)j / K) / n;
                                double a = tw_domain_rect_solid_angle(&d, f, u0, v0, u0 + 1.0 / (K * n),
                                                                      v0 + 1.0 / (K * n));
                                double dir[3];
                                int x, y;
                                tw_domain_to_dir(&d, f, u0 + 0.5 / (K * n), v0 + 0.5 / (K * n), dir);
                                tw_envmap_pixel_of_dir(TW_ENVMAP_LATLONG, w, h, dir, &x, &y);
                                int p = y * w + x;
                                for (int q = 0; q < 3; q++) ref[q] += a * img.rgb[3 * (size_t)p + q];
                                om += a;
                            }
                        for (int q = 0; q < 3; q++) {
                            double got = t[3 * k + q], want = ref[q] / om;
                            if (one) {
                                double dv = fabs(got - want) / want;
                                worst_inner = fmax(worst_inner, dv);
                                bad_inner += dv > 1e-12;
                            } else {
                                double dv = fabs(got - want);
                                worst_edge = fmax(worst_edge, dv);
                                bad_edge += dv > 2.0 * 12.0 / K; /* values span 1..13 */
                            }
                        }
                        inner += one;
                    }
            double e[3], in[3];
            tw_envmap_domain_integral(&d, t, e);
            tw_envmap_integral(&img, in);
            printf("%s L=%d from 16x8: %zu of %zu texels inside one pixel (max rel %.2g), edge "
                   "texels within %.3g of the quadrature, energy off by %.2g\n",
                   tw_domain_kind_name(d.kind), L, inner, nt, worst_inner, worst_edge,
                   fabs(e[0] - in[0]) / in[0]);
            CHECK(inner > nt / 2 && bad_inner == 0, "%s L=%d: %zu texels inside one pixel differ "
                  "from it by more than rounding (max rel %.3g)", tw_domain_kind_name(d.kind), L,
                  bad_inner, worst_inner);
            CHECK(bad_edge == 0, "%s L=%d: %zu edge texel values beyond 2 dL/K of the quadrature "
                  "(max %.3g)", tw_domain_kind_name(d.kind), L, bad_edge, worst_edge);
            for (int q = 0; q < 3; q++)
                CHECK(fabs(e[q] - in[q]) <= 1e-6 * in[q], "%s L=%d: energy %.15g vs %.15g",
                      tw_domain_kind_name(d.kind), L, e[q], in[q]);
            free(t);
            tw_image_free(&img);
        }
}

/* A cube strip written as EXR, read back and resampled to the same level reproduces the
 * texels; to a coarser level it gives the solid-angle-weighted mean of the children. */
static void test_cube_roundtrip(uint64_t *rng)
{
    tw_domain d4, d3;
    tw_domain_init(&d4, TW_DOMAIN_CUBE, 4);
    tw_domain_init(&d3, TW_DOMAIN_CUBE, 3);
    size_t n4 = tw_domain_texels(&d4);
    double *src = malloc(sizeof(double) * 3 * n4);
    for (size_t i = 0; i < 3 * n4; i++) src[i] = (float)(0.1 + 10 * th_rand_unit(rng));
    tw_image strip;
    tw_error err;
    CHECK(tw_envmap_domain_image(&d4, src, &strip, &err) == TW_OK && strip.width == 16 &&
              strip.height == 96 && strip.layout == TW_ENVMAP_CUBE, "domain image");
    CHECK(tw_image_write_exr(tmp_path("cube.exr"), strip.rgb, 16, 96, TW_EXR_FLOAT,
                             TW_ENVMAP_CUBE, &err) == TW_OK, "write cube");
    tw_image back;
    CHECK(tw_envmap_read(tmp_path("cube.exr"), NULL, &back, &err) == TW_OK &&
              back.layout == TW_ENVMAP_CUBE, "read cube: %s", err.message);
    double *same = malloc(sizeof(double) * 3 * n4), *coarse = malloc(sizeof(double) * 3 * n4);
    tw_envmap_resample(&back, &d4, same, NULL, &err);
    double worst = 0;
    for (size_t i = 0; i < 3 * n4; i++) worst = fmax(worst, fabs(same[i] - src[i]) / src[i]);
    CHECK(worst < 1e-9, "cube -> same cube level reproduces texels (%.3g)", worst);
    tw_envmap_resample(&back, &d3, coarse, NULL, &err);
    worst = 0;
    for (unsigned f = 0; f < 6; f++)
        for (unsigned r = 0; r < 8; r++)
            for (unsigned c = 0; c < 8; c++)
                for (int k = 0; k < 3; k++) {
                    double num = 0, den = 0;
                    for (unsigned q = 0; q < 4; q++) {
                        unsigned rr = 2 * r + q / 2, cc = 2 * c + q % 2;
                        double w = tw_domain_texel_solid_angle(&d4, f, rr, cc);
                        num += w * src[3 * ((size_t)f * 256 + rr * 16 + cc) + k];
                        den += w;
                    }
                    double got = coarse[3 * ((size_t)f * 64 + r * 8 + c) + k];
                    worst = fmax(worst, fabs(got - num / den) / (num / den));
                }
    CHECK(worst < 1e-9, "cube -> coarser cube is the solid-angle mean (%.3g)", worst);
    free(src);
    free(same);
    free(coarse);
    tw_image_free(&strip);
    tw_image_free(&back);
}

/* ---- the shared real data ------------------------------------------------------------- */

/* Every EXR/HDR variant in the shared data reads; the .hdr statistics match SOURCES.txt; the
 * DWAB files decode when this OpenEXRCore can, and otherwise fail with a clear message. */
static void test_shared_files(void)
{
    static const struct { const char *rel; int w, h; tw_envmap_layout attr; } files[] = {
        {"envmaps/pbrt_v2/grace_latlong.exr", 1024, 512, TW_ENVMAP_UNKNOWN},
        {"envmaps/openexr_images/StageEnvLatLong.exr", 1000, 500, TW_ENVMAP_LATLONG},
        {"envmaps/openexr_images/OrientationLatLong.exr", 1024, 512, TW_ENVMAP_LATLONG},
        {"envmaps/openexr_images/WavyLinesLatLong.exr", 1024, 512, TW_ENVMAP_LATLONG},
        {"envmaps/polyhaven_1k/studio_small_03_1k.hdr", 1024, 512, TW_ENVMAP_UNKNOWN},
    };
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        char *p = th_data(files[i].rel);
        if (!p) continue;
        tw_image img;
        tw_error err;
        tw_result r = tw_envmap_read(p, NULL, &img, &err);
        CHECK(r == TW_OK, "%s: %s", files[i].rel, err.message);
        if (r == TW_OK) {
            CHECK(img.width == files[i].w && img.height == files[i].h &&
                      img.layout == TW_ENVMAP_LATLONG,
                  "%s: %dx%d layout %d", files[i].rel, img.width, img.height, img.layout);
            tw_image_free(&img);
            tw_image_read(p, NULL, &img, &err);
            CHECK(img.layout == files[i].attr, "%s: envmap attribute %d", files[i].rel, img.layout);
            tw_image_free(&img);
        }
        free(p);
    }
    /* SOURCES.txt: decoded max/mean of the Probulator .hdr files (all RGB values). */
    static const struct { const char *name; double max, mean; } st[] = {
        {"grace", 3.5e3, 0.417}, {"uffizi", 15.9, 1.86}, {"pisa", 3.94, 0.162},
        {"ennis", 104, 0.858},   {"wells", 8.25, 0.184}};
    for (size_t i = 0; i < 5; i++) {
        char rel[128];
        snprintf(rel, sizeof rel, "envmaps/debevec_probulator/%s.hdr", st[i].name);
        char *p = th_data(rel);
        if (!p) continue;
        tw_image img;
        tw_error err;
        tw_result r = tw_envmap_read(p, NULL, &img, &err);
        CHECK(r == TW_OK && img.width == 256 && img.height == 128, "%s: %s", rel, err.message);
        if (r == TW_OK) {
            double mx = 0, sum = 0;
            size_t n = 3 * (size_t)img.width * img.height;
            for (size_t k = 0; k < n; k++) {
                mx = fmax(mx, img.rgb[k]);
                sum += img.rgb[k];
            }
            CHECK(fabs(mx - st[i].max) <= 0.02 * st[i].max + 0.05 &&
                      fabs(sum / n - st[i].mean) <= 0.006 * st[i].mean + 0.0005,
                  "%s: max %.4g mean %.4g vs SOURCES %.4g %.4g", st[i].name, mx, sum / n,
                  st[i].max, st[i].mean);
            tw_image_free(&img);
            /* truncated copy fails cleanly */
            size_t len;
            unsigned char *b = th_slurp(p, &len);
            write_bytes(tmp_path("t.hdr"), b, len * 2 / 3);
            CHECK(tw_image_read(tmp_path("t.hdr"), NULL, &img, &err) == TW_ERR_CORRUPT &&
                      strstr(err.message, "truncated"),
                  "%s truncated: %s", st[i].name, err.message);
            free(b);
        }
        free(p);
    }
    /* The DWAB files (Blender studio lights, float32, lossy): read through the fallback when
     * this OpenEXRCore has no DWA decoder; studio has tiny negatives (SOURCES.txt: min -3e-6)
     * that must be refused unless clamped. */
    static const char *dwab[3] = {"courtyard", "forest", "studio"};
    for (int i = 0; i < 3; i++) {
        char rel[128];
        snprintf(rel, sizeof rel, "envmaps/blender_studiolights/%s.exr", dwab[i]);
        char *p = th_data(rel);
        if (!p) continue;
        tw_image img;
        tw_error err;
        tw_image_read_options opt = {.clamp_negative = 1};
        tw_result r = tw_envmap_read(p, &opt, &img, &err);
        CHECK(r == TW_OK && img.width == 1024 && img.height == 512 &&
                  img.layout == TW_ENVMAP_LATLONG, "%s: %s", rel, err.message);
        if (r == TW_OK) {
            double mn = 1e300, sum = 0;
            size_t n = 3 * (size_t)img.width * img.height;
            for (size_t k = 0; k < n; k++) {
                mn = fmin(mn, img.rgb[k]);
                sum += img.rgb[k];
            }
            CHECK(mn >= 0 && sum / n > 0.01 && sum / n < 100, "%s: min %g mean %g", rel, mn,
                  sum / n);
            if (i == 2) CHECK(img.clamped > 0, "studio.exr: negatives clamped (%zu)", img.clamped);
            tw_image_free(&img);
        }
        if (i == 2) {
            r = tw_envmap_read(p, NULL, &img, &err);
            CHECK(r != TW_OK && strstr(err.message, "negative"),
                  "studio.exr without clamping must be refused: %s", err.message);
        }
        free(p);
    }
}

/* A DWAB file written by OpenEXR's own C++ encoder (through its C RGBA interface) reads back
 * through our reader within DWA's lossy tolerance: the encoder is independent of our code. */
static void test_dwab_roundtrip(void)
{
    const int w = 96, h = 48;
    ImfRgba *px = malloc((size_t)w * h * sizeof *px);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            float v[3] = {0.5f + 0.4f * sinf(0.13f * x) * cosf(0.21f * y), 1.0f + 0.002f * x * y,
                          0.25f + 0.01f * y};
            ImfFloatToHalf(v[0], &px[y * w + x].r);
            ImfFloatToHalf(v[1], &px[y * w + x].g);
            ImfFloatToHalf(v[2], &px[y * w + x].b);
            ImfFloatToHalf(1.0f, &px[y * w + x].a);
        }
    ImfHeader *hdr = ImfNewHeader();
    ImfHeaderSetDisplayWindow(hdr, 0, 0, w - 1, h - 1);
    ImfHeaderSetDataWindow(hdr, 0, 0, w - 1, h - 1);
    ImfHeaderSetCompression(hdr, IMF_DWAB_COMPRESSION);
    const char *path = tmp_path("dwab.exr");
    ImfOutputFile *out = ImfOpenOutputFile(path, hdr, IMF_WRITE_RGB);
    CHECK(out != NULL, "DWAB writer: %s", ImfErrorMessage());
    if (out) {
        CHECK(ImfOutputSetFrameBuffer(out, px, 1, (size_t)w) && ImfOutputWritePixels(out, h),
              "DWAB write: %s", ImfErrorMessage());
        ImfCloseOutputFile(out);
        tw_image img;
        tw_error err;
        tw_result r = tw_image_read(path, NULL, &img, &err);
        CHECK(r == TW_OK && img.width == w && img.height == h, "DWAB read: %s", err.message);
        if (r == TW_OK) {
            /* DWA quantizes DCT coefficients perceptually: expect percent-level pointwise
             * and sub-percent RMS relative error, never a gross mismatch. */
            double worst = 0, sq = 0;
            for (int k = 0; k < w * h; k++)
                for (int c = 0; c < 3; c++) {
                    const ImfHalf *hv = c == 0 ? &px[k].r : c == 1 ? &px[k].g : &px[k].b;
                    double ref = ImfHalfToFloat(*hv);
                    double rel = fabs(img.rgb[3 * k + c] - ref) / fmax(fabs(ref), 0.1);
                    worst = fmax(worst, rel);
                    sq += rel * rel;
                }
            double rms = sqrt(sq / (3.0 * w * h));
            printf("DWAB round trip: worst relative error %.3g, RMS %.3g\n", worst, rms);
            CHECK(worst < 0.05 && rms < 0.01, "DWAB round trip: worst %g rms %g", worst, rms);
            tw_image_free(&img);
        }
    }
    ImfDeleteHeader(hdr);
    free(px);
}

/* Returns nonzero when pixel (x mod W, y) of img is dark (mean of RGB below 0.15). */
static int dark(const tw_image *img, int x, int y)
{
    x = ((x % img->width) + img->width) % img->width;
    const float *p = img->rgb + 3 * ((size_t)y * img->width + x);
    return (p[0] + p[1] + p[2]) / 3 < 0.15f;
}

/* OrientationLatLong.exr draws, at each of +X, +Z, −X, −Z, a small frame whose vertical Y
 * arm rises from the viewing direction, labelled "+X", "+Z", "−X", "−Z" below it.  Our
 * pixel_of_dir of each axis must land on such a frame origin, with the vertical arm above
 * it, and the label below must carry a plus sign exactly for the positive axes (a vertical
 * stroke ≥ 8 pixels: X and Z glyphs have only diagonal strokes). */
static void test_orientation(void)
{
    char *p = th_data("envmaps/openexr_images/OrientationLatLong.exr");
    if (!p) return;
    tw_image img;
    tw_error err;
    if (tw_envmap_read(p, NULL, &img, &err) != TW_OK) {
        CHECK(0, "read: %s", err.message);
        free(p);
        return;
    }
    static const double axes[4][3] = {{1, 0, 0}, {0, 0, 1}, {-1, 0, 0}, {0, 0, -1}};
    static const int plus[4] = {1, 1, 0, 0};
    static const char *label[4] = {"+X", "+Z", "-X", "-Z"};
    for (int a = 0; a < 4; a++) {
        int x, y;
        tw_envmap_pixel_of_dir(TW_ENVMAP_LATLONG, img.width, img.height, axes[a], &x, &y);
        int best = 0;
        for (int dx = -3; dx <= 3; dx++) {
            int run = 0;
            for (int yy = y - 60; yy < y; yy++) run += dark(&img, x + dx, yy);
            if (run > best) best = run;
        }
        CHECK(best >= 50, "%s at pixel (%d, %d): vertical Y arm above it (%d dark)", label[a], x,
              y, best);
        int longest = 0;
        for (int xx = x - 40; xx <= x + 40; xx++) {
            int run = 0;
            for (int yy = y + 12; yy < y + 36; yy++) {
                run = dark(&img, xx, yy) ? run + 1 : 0;
                if (run > longest) longest = run;
            }
        }
        CHECK((longest >= 8) == plus[a], "%s label sign: longest vertical stroke %d", label[a],
              longest);
    }
    /* the arm's end markers: +X's horizontal arm runs toward +Z, +Z's toward +X */
    int x, y;
    tw_envmap_pixel_of_dir(TW_ENVMAP_LATLONG, img.width, img.height, axes[0], &x, &y);
    int right = 0, left = 0;
    for (int k = 4; k < 50; k++) {
        right += dark(&img, x + k, y - 1) || dark(&img, x + k, y);
        left += dark(&img, x - k, y - 1) || dark(&img, x - k, y);
    }
    double arm[3];
    int side = right > left ? 1 : -1;
    tw_envmap_dir(TW_ENVMAP_LATLONG, img.width, img.height, x + side * 30 + 0.5, y, arm);
    CHECK(arm[2] > 0.1 && (right > 40 || left > 40), "+X frame: Z arm points to +Z (%g)", arm[2]);
    tw_envmap_pixel_of_dir(TW_ENVMAP_LATLONG, img.width, img.height, axes[1], &x, &y);
    right = left = 0;
    for (int k = 4; k < 50; k++) {
        right += dark(&img, x + k, y - 1) || dark(&img, x + k, y);
        left += dark(&img, x - k, y - 1) || dark(&img, x - k, y);
    }
    side = right > left ? 1 : -1;
    tw_envmap_dir(TW_ENVMAP_LATLONG, img.width, img.height, x + side * 30 + 0.5, y, arm);
    CHECK(arm[0] > 0.1 && (right > 40 || left > 40), "+Z frame: X arm points to +X (%g)", arm[0]);
    tw_image_free(&img);
    free(p);
}

/* Returns the nine real SH basis values of R&H 2001 at unit direction (x, y, z) of their
 * frame, in the order L00, L1m1, L10, L11, L2m2, L2m1, L20, L21, L22. */
static void sh9(double x, double y, double z, double out[9])
{
    out[0] = 0.282095;
    out[1] = 0.488603 * y;
    out[2] = 0.488603 * z;
    out[3] = 0.488603 * x;
    out[4] = 1.092548 * x * y;
    out[5] = 1.092548 * y * z;
    out[6] = 0.315392 * (3 * z * z - 1);
    out[7] = 1.092548 * x * z;
    out[8] = 0.546274 * (x * x - y * y);
}

/* Grace Cathedral: 10 × the SH9 projection of our cube resampling of grace_latlong.exr
 * matches Ramamoorthi & Hanrahan's table within 0.01 (frame of envmaps/SOURCES.txt:
 * X_rh = −x, Y_rh = −y, Z_rh = z in the OpenEXR world frame). */
static void test_grace_sh9(void)
{
    char *p = th_data("envmaps/pbrt_v2/grace_latlong.exr");
    char *csv = th_data("reference/sh_irradiance/sh9_lighting_coefficients.csv");
    if (!p || !csv) {
        free(p);
        free(csv);
        return;
    }
    static const char *names[9] = {"L00", "L1m1", "L10", "L11", "L2m2", "L2m1", "L20", "L21",
                                   "L22"};
    double ref[9][3];
    int found = 0;
    FILE *fp = fopen(csv, "r");
    char line[256];
    while (fp && fgets(line, sizeof line, fp)) {
        if (strncmp(line, "Grace Cathedral,", 16) != 0) continue;
        char coef[16];
        double r, g, b;
        if (sscanf(line + 16, "%15[^,],%lf,%lf,%lf", coef, &r, &g, &b) != 4) continue;
        for (int k = 0; k < 9; k++)
            if (!strcmp(coef, names[k])) {
                ref[k][0] = r;
                ref[k][1] = g;
                ref[k][2] = b;
                found++;
            }
    }
    if (fp) fclose(fp);
    CHECK(found == 9, "nine Grace coefficients in the CSV (%d)", found);
    tw_image img;
    tw_error err;
    tw_domain d;
    tw_domain_init(&d, TW_DOMAIN_CUBE, 6);
    if (found == 9 && tw_envmap_read(p, NULL, &img, &err) == TW_OK) {
        size_t nt = tw_domain_texels(&d);
        double *t = malloc(sizeof(double) * 3 * nt), c[9][3] = {{0}};
        tw_envmap_resample(&img, &d, t, NULL, &err);
        unsigned n = tw_domain_side(&d);
        for (size_t i = 0; i < nt; i++) {
            double dir[3], y[9];
            tw_domain_texel_center(&d, i, dir);
            double w = tw_domain_texel_solid_angle(&d, (unsigned)(i / (n * n)),
                                                   (unsigned)(i % (n * n) / n), (unsigned)(i % n));
            sh9(-dir[0], -dir[1], dir[2], y);
            for (int k = 0; k < 9; k++)
                for (int ch = 0; ch < 3; ch++) c[k][ch] += 10.0 * t[3 * i + ch] * y[k] * w;
        }
        double worst = 0;
        for (int k = 0; k < 9; k++)
            for (int ch = 0; ch < 3; ch++) {
                double dd = fabs(c[k][ch] - ref[k][ch]);
                worst = fmax(worst, dd);
                CHECK(dd < 0.01, "Grace %s[%d]: ours %.5f, R&H %.5f", names[k], ch, c[k][ch],
                      ref[k][ch]);
            }
        printf("Grace SH9 (cube L=6) vs Ramamoorthi & Hanrahan: max |diff| %.4f\n", worst);
        free(t);
        tw_image_free(&img);
    } else if (found == 9) {
        CHECK(0, "read grace: %s", err.message);
    }
    free(p);
    free(csv);
}

/* Runs every io/ envmap test in a scratch directory. */
int main(void)
{
    uint64_t rng = th_seed();
    snprintf(tmpdir, sizeof tmpdir, "/tmp/tw_test_envmap.%ld", (long)getpid());
    if (mkdir(tmpdir, 0700) != 0) {
        perror(tmpdir);
        return 2;
    }
    test_pfm();
    test_validation();
    test_exr_variants();
    test_exr_tiled();
    test_exr_writer_and_corruption(&rng);
    test_writers();
    test_hdr_damage(&rng);
    test_fuzz_regressions();
    test_latlong_geometry();
    test_resample(&rng);
    test_upsample();
    test_cube_roundtrip(&rng);
    test_shared_files();
    test_dwab_roundtrip();
    test_orientation();
    test_grace_sh9();
    /* clean the scratch directory */
    DIR *dir = opendir(tmpdir);
    struct dirent *e;
    while (dir && (e = readdir(dir))) {
        if (e->d_name[0] == '.') continue;
        char path[600];
        snprintf(path, sizeof path, "%s/%s", tmpdir, e->d_name);
        unlink(path);
    }
    if (dir) closedir(dir);
    rmdir(tmpdir);
    return th_finish("test_envmap");
}
