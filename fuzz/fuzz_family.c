/* fuzz_family.c — libFuzzer harness for custom filter text (tw_family_from_text): every
 * input is parsed and validated; an accepted filter must really be valid (sum √2 and
 * orthonormal to 1e-12), and a 2D transform round trip with it at L = 3 must come back to
 * 1e-9.  Any crash, sanitizer report, leak or abort is a bug (`make fuzz`,
 * scripts/run_fuzz.sh). */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "triwave/dwt.h"
#include "triwave/family.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* Parses one input; aborts when an accepted family breaks its stated guarantees. */
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    tw_family *f = NULL;
    tw_error err;
    tw_result r = tw_family_from_text("fuzz", (const char *)data, size, &f, &err);
    if (r != TW_OK) {
        if (f || err.code != r || strncmp(err.message, "fuzz", 4) != 0) abort();
        return 0;
    }
    const double *h = tw_family_rec_lo(f);
    double sum = 0.0;
    for (size_t i = 0; i < tw_family_length(f); i++) sum += h[i];
    if (!(fabs(sum - sqrt(2.0)) <= 1e-12) || !(tw_family_orthonormality_error(f) <= 1e-12))
        abort();
    double a[64], b[64], *w = malloc(tw_dwt_work_size(3) * sizeof *w);
    if (!w) abort();
    for (int i = 0; i < 64; i++) a[i] = b[i] = (double)((i * 37) % 11) - 5.0;
    if (tw_dwt2_forward(f, a, 3, w) != TW_OK || tw_dwt2_inverse(f, a, 3, w) != TW_OK) abort();
    for (int i = 0; i < 64; i++)
        if (!(fabs(a[i] - b[i]) <= 1e-9)) abort();
    free(w);
    tw_family_destroy(f);
    return 0;
}
