/* fuzz_image_util.h — what the image-reader harnesses share: the readers of io/ take a path,
 * so each input is written to an anonymous in-memory file (memfd) and read back through
 * /proc/self/fd/N; a decoded image must keep the invariants of io/image_internal.h (size in
 * 1..TW_IMAGE_MAX_PIXELS, pixels present) or the harness aborts.  Linux only, like the
 * fuzz build. */
#ifndef TW_FUZZ_IMAGE_UTIL_H
#define TW_FUZZ_IMAGE_UTIL_H

#define _GNU_SOURCE /* memfd_create; this header comes first in each harness */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "io/image_internal.h"

/* Returns the path of the memfd that now holds exactly data[0..size) (created on first use);
 * aborts when the file cannot be written. */
static const char *fuzz_image_file(const uint8_t *data, size_t size)
{
    static int fd = -1;
    static char path[64];
    if (fd < 0) {
        fd = memfd_create("tw_fuzz_image", 0);
        if (fd < 0) abort();
        snprintf(path, sizeof path, "/proc/self/fd/%d", fd);
    }
    if (ftruncate(fd, 0) != 0) abort();
    size_t done = 0;
    while (done < size) {
        ssize_t n = pwrite(fd, data + done, size - done, (off_t)done);
        if (n <= 0) abort();
        done += (size_t)n;
    }
    return path;
}

/* Aborts unless r and img agree with the reader contract: TW_OK with a valid image, or an
 * error with the image left empty and a message. */
static void fuzz_image_check(tw_result r, const tw_image *img, const tw_error *err)
{
    if (r != TW_OK) {
        if (img->rgb || img->width || img->height || !err->message[0]) abort();
        return;
    }
    if (!img->rgb || img->width < 1 || img->height < 1 ||
        (size_t)img->width * (size_t)img->height > TW_IMAGE_MAX_PIXELS)
        abort();
    /* touch every value, so a short allocation shows up under ASan */
    volatile float sink = 0.0f;
    for (size_t i = 0; i < (size_t)img->width * (size_t)img->height * 3; i++) sink += img->rgb[i];
    (void)sink;
}

#endif
