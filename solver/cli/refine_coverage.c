/* refine_coverage.c — what twsolve refine says about the directions of the light no view
 * saw: the coverage of each frame's system (solver/refine/coverage.c), a loud line when
 * much of the sphere is unobserved, the --coverage image, and the probe transfer restricted
 * to the observed directions (transfer_observed in --json).
 *
 * The image.  A lat-long of the coverage texels (one level below the light's): grey level
 * = rel_t = ‖a_t‖ / max ‖a_s‖ (1 = the best-seen direction, 0 = no row responds to it); a
 * texel counted unobserved (rel_t < coverage_threshold) has its red channel set to 1, so it
 * shows red while its green and blue still hold rel_t. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "io/envmap.h"
#include "io/latlong.h"
#include "solver/cli/refine_cmd_internal.h"

/* Returns 1 when name ends in ".png" (any case). */
static int refine_is_png(const char *name)
{
    size_t n = strlen(name);
    if (n < 4) return 0;
    const char *e = name + n - 4;
    return e[0] == '.' && (e[1] | 32) == 'p' && (e[2] | 32) == 'n' && (e[3] | 32) == 'g';
}

/* Writes cov as the lat-long coverage image at path (the header of this file). */
static tw_result refine_write_coverage(const refine_args *a, const tw_coverage *cov,
                                       const char *path, tw_error *err)
{
    int w = (int)a->width, h = w / 2;
    float *tx = malloc(3 * cov->texels * sizeof *tx);
    float *img = malloc((size_t)3 * (size_t)w * (size_t)h * sizeof *img);
    tw_result r = TW_OK;
    if (!tx || !img) {
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for the coverage image");
        goto done;
    }
    for (size_t t = 0; t < cov->texels; t++) {
        float v = (float)cov->rel[t];
        tx[3 * t] = tw_coverage_unobserved(cov, t) ? 1.0f : v;
        tx[3 * t + 1] = tx[3 * t + 2] = v;
    }
    tw_refine_latlong(&cov->dom, tx, w, img);
    r = tw_latlong_convert(img, w, h, (tw_latlong_convention)a->latlong, 0, path, err);
    if (r == TW_OK)
        r = refine_is_png(a->coverage)
                ? tw_image_write_png(path, img, w, h, 0, err)
                : tw_image_write_exr(path, img, w, h, TW_EXR_FLOAT,
                                     a->latlong ? TW_ENVMAP_UNKNOWN : TW_ENVMAP_LATLONG, err);
done:
    free(tx), free(img);
    return r;
}

tw_result refine_coverage_frame(const refine_args *a, tw_colsrc *cs, const tw_refine_result *r,
                                unsigned max_level, const char *path, refine_frame_report *rep,
                                tw_error *err)
{
    double t0 = tw_now_seconds();
    tw_result res = tw_coverage_compute(cs, r, tw_coverage_level(&r->dom, max_level), &rep->cov,
                                        err);
    rep->cov_seconds = tw_now_seconds() - t0;
    if (res != TW_OK) return res;
    const tw_coverage *c = &rep->cov;
    if (c->unobserved >= REFINE_UNOBSERVED_WARN) /* loud, whatever -q or --json */
        fprintf(stderr, "twsolve refine: WARNING: %s%.0f %% of the light's directions (%zu of "
                "%zu texels at level %u) are seen by no view: the light there is a guess the "
                "data cannot check (light_unobserved_fraction in --json; --coverage FILE "
                "shows where)\n", rep->frame >= 0 ? "this frame: " : "", 100 * c->unobserved,
                c->unobserved_texels, c->texels, c->dom.level);
    return path ? refine_write_coverage(a, c, path, err) : TW_OK;
}

int refine_parse_prior(const char *prog, const char *word, int *mode)
{
    if (!strcmp(word, "zero")) *mode = TW_PRIOR_ZERO;
    else if (!strcmp(word, "mean")) *mode = TW_PRIOR_MEAN;
    else if (!strcmp(word, "none")) *mode = TW_PRIOR_NONE;
    else
        return fprintf(stderr, "%s: --unobserved-prior: '%s' is not zero, mean or none\n", prog,
                       word), -1;
    return 0;
}
