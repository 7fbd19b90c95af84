/* fuzz_image_pfm.c — libFuzzer harness for the PFM reader (io/image_pfm.c) and the
 * validation of tw_image_read (with and without clamping).  Seeds: fuzz/corpus/image_pfm/
 * (hand-made colour and grey maps, both byte orders).  Any crash, sanitizer report, leak or
 * abort is a bug.
 * fuzz-link: io/image.c io/image_exr.c io/image_exr_rgba.c io/image_pfm.c io/image_stb.c io/latlong.c -lOpenEXRCore-3_1 -lOpenEXR-3_1 */
#include "fuzz/fuzz_image_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Reads one input as a PFM directly and through tw_image_read. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_image_file(data, size);
    tw_image img;
    tw_error err;
    memset(&img, 0, sizeof img);
    tw_result r = tw_pfm_read(path, &img, &err);
    fuzz_image_check(r, &img, &err);
    tw_image_free(&img);
    tw_image_read_options opt = {.clamp_negative = 1};
    r = tw_image_read(path, &opt, &img, &err);
    fuzz_image_check(r, &img, &err);
    tw_image_free(&img);
    return 0;
}
