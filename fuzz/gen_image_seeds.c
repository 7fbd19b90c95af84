/* gen_image_seeds.c — makes the seed corpora of the image-reader harnesses from real maps:
 * small crops of real pixels, re-encoded in every layout the readers take, written by the
 * reference libraries (OpenEXRCore and OpenEXR's C RGBA interface for EXR, stb_image_write for
 * Radiance HDR, plain byte writes for PFM), never by the code under test.
 *
 * Sources (licences beside the seeds, fuzz/corpus/SOURCES.txt):
 *   data/demo/studio_small_03_256.hdr                                  Poly Haven, CC0
 *   ../shared/data/envmaps/openexr_images/OrientationLatLong.exr       OpenEXR images, BSD-3
 *   ../shared/data/envmaps/blender_studiolights/studio.exr             Blender / HDRI Haven, CC0
 *
 * Build and run from the repository root (not part of `make`; the seeds are checked in):
 *   cc -std=c11 -D_XOPEN_SOURCE=700 -O1 -isystem /usr/include/OpenEXR fuzz/gen_image_seeds.c \
 *      -o /tmp/gen_image_seeds -lOpenEXRCore-3_1 -lOpenEXR-3_1 -lm && /tmp/gen_image_seeds */
#include <ImfCRgbaFile.h>
#include <math.h>
#include <openexr.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define STB_IMAGE_IMPLEMENTATION
#define STBI_ONLY_HDR
#include <stb/stb_image.h>
#define STB_IMAGE_WRITE_IMPLEMENTATION
#include <stb/stb_image_write.h>

#define OUT "fuzz/corpus/"

/* A crop: w × h pixels of 4 floats (RGBA, row 0 at the top). */
typedef struct crop {
    int w, h;
    float *px;
} crop;

/* Reads an EXR through the RGBA interface and cuts the w × h block at (x0, y0). */
static crop crop_exr(const char *path, int x0, int y0, int w, int h)
{
    crop c = {w, h, calloc((size_t)w * h * 4, sizeof(float))};
    ImfInputFile *in = ImfOpenInputFile(path);
    if (!in) {
        fprintf(stderr, "%s: %s\n", path, ImfErrorMessage());
        exit(1);
    }
    int dx0, dy0, dx1, dy1;
    ImfHeaderDataWindow(ImfInputHeader(in), &dx0, &dy0, &dx1, &dy1);
    int W = dx1 - dx0 + 1, H = dy1 - dy0 + 1;
    ImfRgba *all = malloc((size_t)W * H * sizeof *all);
    if (!ImfInputSetFrameBuffer(in, all - dx0 - (ptrdiff_t)dy0 * W, 1, W) ||
        !ImfInputReadPixels(in, dy0, dy1)) {
        fprintf(stderr, "%s: %s\n", path, ImfErrorMessage());
        exit(1);
    }
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            const ImfRgba *p = &all[(size_t)(y0 + y) * W + x0 + x];
            float *q = c.px + 4 * ((size_t)y * w + x);
            q[0] = ImfHalfToFloat(p->r), q[1] = ImfHalfToFloat(p->g), q[2] = ImfHalfToFloat(p->b);
            q[3] = ImfHalfToFloat(p->a);
        }
    free(all);
    ImfCloseInputFile(in);
    return c;
}

/* Reads a Radiance file through stb_image and cuts the w × h block at (x0, y0). */
static crop crop_hdr(const char *path, int x0, int y0, int w, int h)
{
    int W, H, n;
    float *all = stbi_loadf(path, &W, &H, &n, 3);
    if (!all) {
        fprintf(stderr, "%s: %s\n", path, stbi_failure_reason());
        exit(1);
    }
    crop c = {w, h, calloc((size_t)w * h * 4, sizeof(float))};
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            memcpy(c.px + 4 * ((size_t)y * w + x), all + 3 * ((size_t)(y0 + y) * W + x0 + x),
                   3 * sizeof(float));
            c.px[4 * ((size_t)y * w + x) + 3] = 1.0f;
        }
    stbi_image_free(all);
    return c;
}

/* Exits with the OpenEXRCore message when rv is an error. */
static void exr_ok(exr_result_t rv, const char *what)
{
    if (rv != EXR_ERR_SUCCESS) {
        fprintf(stderr, "%s: %s\n", what, exr_get_default_error_message(rv));
        exit(1);
    }
}

/* Writes c through OpenEXRCore: channels "RGBA", "RGB" or "Y", pixel type pt, compression
 * comp, scanline (tile = 0) or tiled tile × tile, with the envmap attribute em (< 0: none). */
static void write_core(const char *name, const crop *c, const char *chans, exr_pixel_type_t pt,
                       exr_compression_t comp, int tile, int em)
{
    char path[256];
    snprintf(path, sizeof path, OUT "image_exr/%s", name);
    exr_context_initializer_t init = EXR_DEFAULT_CONTEXT_INITIALIZER;
    exr_context_t ctx;
    int part;
    exr_ok(exr_start_write(&ctx, path, EXR_WRITE_FILE_DIRECTLY, &init), path);
    exr_ok(exr_add_part(ctx, "seed", tile ? EXR_STORAGE_TILED : EXR_STORAGE_SCANLINE, &part), "part");
    exr_ok(exr_initialize_required_attr_simple(ctx, part, c->w, c->h, comp), "attrs");
    if (tile) exr_ok(exr_set_tile_descriptor(ctx, part, tile, tile, EXR_TILE_ONE_LEVEL,
                                             EXR_TILE_ROUND_DOWN), "tiles");
    size_t nc = strlen(chans);
    for (size_t k = 0; k < nc; k++) {
        char nm[2] = {chans[k], 0};
        exr_ok(exr_add_channel(ctx, part, nm, pt, EXR_PERCEPTUALLY_LOGARITHMIC, 1, 1), "channel");
    }
    if (em >= 0) exr_ok(exr_attr_set_envmap(ctx, part, "envmap", (exr_envmap_t)em), "envmap");
    exr_ok(exr_write_header(ctx), "header");
    /* planar source buffers, one per channel: float, or uint32 for a uint file */
    size_t n = (size_t)c->w * c->h;
    float *plane = malloc(4 * n * sizeof(float));
    uint32_t *uplane = malloc(4 * n * sizeof(uint32_t));
    for (size_t k = 0; k < nc; k++) {
        int src = chans[k] == 'R' ? 0 : chans[k] == 'G' ? 1 : chans[k] == 'B' ? 2 : 3;
        for (size_t i = 0; i < n; i++) {
            const float *p = c->px + 4 * i;
            float v = chans[k] == 'Y' ? 0.2126f * p[0] + 0.7152f * p[1] + 0.0722f * p[2] : p[src];
            plane[k * n + i] = v;
            uplane[k * n + i] = (uint32_t)fminf(fmaxf(v * 1000.0f, 0.0f), 4e9f);
        }
    }
    exr_encode_pipeline_t enc = EXR_ENCODE_PIPELINE_INITIALIZER;
    int ready = 0, spc = 1;
    if (!tile) exr_ok(exr_get_scanlines_per_chunk(ctx, part, &spc), "spc");
    int step_x = tile ? tile : c->w, step_y = tile ? tile : spc;
    for (int y = 0; y < c->h; y += step_y)
        for (int x = 0; x < c->w; x += step_x) {
            exr_chunk_info_t ci;
            if (tile) exr_ok(exr_write_tile_chunk_info(ctx, part, x / tile, y / tile, 0, 0, &ci), "tile");
            else exr_ok(exr_write_scanline_chunk_info(ctx, part, y, &ci), "scanline");
            exr_ok(ready ? exr_encoding_update(ctx, part, &ci, &enc)
                         : exr_encoding_initialize(ctx, part, &ci, &enc), "encoding");
            ready = 1;
            for (int k = 0; k < enc.channel_count; k++) {
                exr_coding_channel_info_t *ch = &enc.channels[k];
                size_t at = (size_t)(strchr(chans, ch->channel_name[0]) - chans);
                size_t off = at * n + (size_t)ci.start_y * c->w + (size_t)ci.start_x;
                ch->encode_from_ptr = pt == EXR_PIXEL_UINT ? (const uint8_t *)(uplane + off)
                                                           : (const uint8_t *)(plane + off);
                ch->user_pixel_stride = 4;
                ch->user_line_stride = 4 * c->w;
                ch->user_bytes_per_element = 4;
                ch->user_data_type = pt == EXR_PIXEL_UINT ? EXR_PIXEL_UINT : EXR_PIXEL_FLOAT;
            }
            exr_ok(exr_encoding_choose_default_routines(ctx, part, &enc), "routines");
            exr_ok(exr_encoding_run(ctx, part, &enc), "encode");
        }
    exr_encoding_destroy(ctx, &enc);
    exr_ok(exr_finish(&ctx), "finish");
    free(plane);
    free(uplane);
}

/* Writes c as half RGBA through OpenEXR's C RGBA interface with compression comp (the one
 * writer here that does DWAA/DWAB). */
static void write_rgba(const char *name, const crop *c, int comp)
{
    char path[256];
    snprintf(path, sizeof path, OUT "image_exr/%s", name);
    ImfHeader *hd = ImfNewHeader();
    ImfHeaderSetDataWindow(hd, 0, 0, c->w - 1, c->h - 1);
    ImfHeaderSetDisplayWindow(hd, 0, 0, c->w - 1, c->h - 1);
    ImfHeaderSetCompression(hd, comp);
    ImfOutputFile *out = ImfOpenOutputFile(path, hd, IMF_WRITE_RGBA);
    if (!out) {
        fprintf(stderr, "%s: %s\n", path, ImfErrorMessage());
        exit(1);
    }
    size_t n = (size_t)c->w * c->h;
    ImfRgba *px = malloc(n * sizeof *px);
    for (size_t i = 0; i < n; i++) {
        ImfFloatToHalf(c->px[4 * i], &px[i].r);
        ImfFloatToHalf(c->px[4 * i + 1], &px[i].g);
        ImfFloatToHalf(c->px[4 * i + 2], &px[i].b);
        ImfFloatToHalf(c->px[4 * i + 3], &px[i].a);
    }
    if (!ImfOutputSetFrameBuffer(out, px, 1, c->w) || !ImfOutputWritePixels(out, c->h)) {
        fprintf(stderr, "%s: %s\n", path, ImfErrorMessage());
        exit(1);
    }
    ImfCloseOutputFile(out);
    ImfDeleteHeader(hd);
    free(px);
}

/* Writes c as a Radiance file through stb_image_write (RLE scanlines from 8 to 32767 wide,
 * flat pixels otherwise). */
static void write_hdr(const char *name, const crop *c)
{
    char path[256];
    snprintf(path, sizeof path, OUT "image_hdr/%s", name);
    float *rgb = malloc((size_t)c->w * c->h * 3 * sizeof(float));
    for (size_t i = 0; i < (size_t)c->w * c->h; i++) memcpy(rgb + 3 * i, c->px + 4 * i, 12);
    if (!stbi_write_hdr(path, c->w, c->h, 3, rgb)) {
        fprintf(stderr, "%s: write failed\n", path);
        exit(1);
    }
    free(rgb);
}

/* Writes c as PFM: colour (PF) or grey (Pf, the R channel), little- or big-endian, with the
 * given header separator and scale text. */
static void write_pfm(const char *name, const crop *c, int grey, int little, const char *scale)
{
    char path[256];
    snprintf(path, sizeof path, OUT "image_pfm/%s", name);
    FILE *fp = fopen(path, "wb");
    fprintf(fp, "%s\n%d %d\n%s\n", grey ? "Pf" : "PF", c->w, c->h, scale);
    for (int y = c->h - 1; y >= 0; y--) /* rows bottom to top */
        for (int x = 0; x < c->w; x++)
            for (int k = 0; k < (grey ? 1 : 3); k++) {
                uint32_t u;
                memcpy(&u, &c->px[4 * ((size_t)y * c->w + x) + k], 4);
                unsigned char b[4] = {(unsigned char)u, (unsigned char)(u >> 8),
                                      (unsigned char)(u >> 16), (unsigned char)(u >> 24)};
                if (!little) {
                    unsigned char t = b[0];
                    b[0] = b[3], b[3] = t, t = b[1], b[1] = b[2], b[2] = t;
                }
                fwrite(b, 1, 4, fp);
            }
    fclose(fp);
}

int main(void)
{
    crop o = crop_exr("../shared/data/envmaps/openexr_images/OrientationLatLong.exr", 504, 248, 16, 8);
    crop s = crop_exr("../shared/data/envmaps/blender_studiolights/studio.exr", 496, 200, 32, 16);
    crop h = crop_hdr("data/demo/studio_small_03_256.hdr", 120, 40, 16, 8);
    static const struct { const char *name; exr_compression_t c; } comps[] = {
        {"none", EXR_COMPRESSION_NONE}, {"rle", EXR_COMPRESSION_RLE},
        {"zips", EXR_COMPRESSION_ZIPS}, {"zip", EXR_COMPRESSION_ZIP},
        {"piz", EXR_COMPRESSION_PIZ},   {"pxr24", EXR_COMPRESSION_PXR24},
        {"b44", EXR_COMPRESSION_B44},   {"b44a", EXR_COMPRESSION_B44A}};
    char name[128];
    for (size_t k = 0; k < sizeof comps / sizeof comps[0]; k++) {
        snprintf(name, sizeof name, "orientation_16x8_%s_half_rgba.exr", comps[k].name);
        write_core(name, &o, "RGBA", EXR_PIXEL_HALF, comps[k].c, 0, EXR_ENVMAP_LATLONG);
    }
    write_core("orientation_16x8_zip_float_rgb.exr", &o, "RGB", EXR_PIXEL_FLOAT, EXR_COMPRESSION_ZIP, 0, -1);
    write_core("orientation_16x8_piz_uint_y.exr", &o, "Y", EXR_PIXEL_UINT, EXR_COMPRESSION_PIZ, 0, -1);
    write_core("orientation_16x8_none_half_y.exr", &o, "Y", EXR_PIXEL_HALF, EXR_COMPRESSION_NONE, 0, -1);
    write_core("orientation_16x8_tiled8_zip_half_rgb.exr", &o, "RGB", EXR_PIXEL_HALF,
               EXR_COMPRESSION_ZIP, 8, EXR_ENVMAP_LATLONG);
    write_core("orientation_16x8_tiled4_rle_float_rgba.exr", &o, "RGBA", EXR_PIXEL_FLOAT,
               EXR_COMPRESSION_RLE, 4, -1);
    crop cube = {2, 12, o.px}; /* 2 × 12: the shape of a cube strip (S × 6S) */
    write_core("orientation_2x12_none_half_rgb_cube.exr", &cube, "RGB", EXR_PIXEL_HALF,
               EXR_COMPRESSION_NONE, 0, EXR_ENVMAP_CUBE);
    write_rgba("studio_32x16_dwab_half_rgba.exr", &s, IMF_DWAB_COMPRESSION);
    write_rgba("studio_32x16_dwaa_half_rgba.exr", &s, IMF_DWAA_COMPRESSION);
    write_hdr("studio_16x8_rle.hdr", &h);
    crop flat = {4, 2, h.px};
    write_hdr("studio_4x2_flat.hdr", &flat);
    write_pfm("studio_16x8_le.pfm", &h, 0, 1, "-1.0");
    write_pfm("studio_16x8_be.pfm", &h, 0, 0, "1.0");
    write_pfm("studio_4x2_grey_le.pfm", &flat, 1, 1, "-0.5");
    free(o.px);
    free(s.px);
    free(h.px);
    return 0;
}
