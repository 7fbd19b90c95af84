/* fuzz_image_hdr.c — libFuzzer harness for the Radiance HDR reader (io/image_stb.c: our
 * scanline walk, then stb_image's HDR decoder, compiled here with the sanitizers) and the
 * validation of tw_image_read.  Seeds: fuzz/corpus/image_hdr/ (small crops of real maps,
 * fuzz/gen_image_seeds.c).  Any crash, sanitizer report, leak, hang or abort is a bug.
 * fuzz-link: io/image.c io/image_exr.c io/image_exr_rgba.c io/image_pfm.c io/image_stb.c io/latlong.c -lOpenEXRCore-3_1 -lOpenEXR-3_1 */
#include "fuzz/fuzz_image_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Reads one input as a Radiance file directly and through tw_image_read. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_image_file(data, size);
    tw_image img;
    tw_error err;
    memset(&img, 0, sizeof img);
    tw_result r = tw_hdr_read(path, &img, &err);
    fuzz_image_check(r, &img, &err);
    tw_image_free(&img);
    r = tw_image_read(path, NULL, &img, &err);
    fuzz_image_check(r, &img, &err);
    tw_image_free(&img);
    return 0;
}
