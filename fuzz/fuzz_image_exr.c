/* fuzz_image_exr.c — libFuzzer harness for the OpenEXR reader (io/image_exr.c through
 * OpenEXRCore, with the DWA fallback of io/image_exr_rgba.c) and the validation of
 * tw_image_read: every input is read as an EXR and through the dispatcher.  Seeds:
 * fuzz/corpus/image_exr/ (small crops of real maps, fuzz/gen_image_seeds.c).  Any crash,
 * sanitizer report, leak or abort is a bug (`make fuzz`, scripts/run_fuzz.sh).
 * fuzz-link: io/image.c io/image_exr.c io/image_exr_rgba.c io/image_pfm.c io/image_stb.c io/latlong.c -lOpenEXRCore-3_1 -lOpenEXR-3_1 */
#include "fuzz/fuzz_image_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Reads one input as an EXR directly and through tw_image_read. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_image_file(data, size);
    tw_image img;
    tw_error err;
    memset(&img, 0, sizeof img);
    tw_result r = tw_exr_read(path, &img, &err);
    fuzz_image_check(r, &img, &err);
    tw_image_free(&img);
    r = tw_image_read(path, NULL, &img, &err);
    fuzz_image_check(r, &img, &err);
    tw_image_free(&img);
    return 0;
}
