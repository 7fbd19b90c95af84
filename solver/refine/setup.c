/* setup.c — the checks and the observation set shared by twsolve refine and bench-refine
 * (setup_internal.h), so the two refuse the same inputs and solve the same system. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/observe/repeats_internal.h"
#include "solver/render/job_internal.h"
#include "solver/refine/setup_internal.h"

/* Returns 1 for a family name the Haar closed form takes. */
static int tw_setup_is_haar(const char *name)
{
    return !strcmp(name, "haar") || !strcmp(name, "db1");
}

/* Checks a scene-tensor pairing; see header. */
tw_result tw_refine_check_pair(const tw_scene_info *info, const char *scene_name,
                               tw_tensor *t, const char *tensor_name, tw_error *err)
{
    if (!t) {
        if (!tw_setup_is_haar(info->family_v) || !tw_setup_is_haar(info->family_rho))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s has V family %s and rho "
                                "family %s: without --tensor only a haar/haar scene can be "
                                "refined (closed form)", scene_name, info->family_v,
                                info->family_rho);
        return TW_OK;
    }
    tw_error e2;
    if (tw_render_check_tensor(t, info, &e2) != TW_OK)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%.120s does not fit %.120s: %.250s",
                            tensor_name, scene_name, e2.message);
    return TW_OK;
}

/* Checks a requested deepest light level; see header. */
tw_result tw_refine_check_max_level(const tw_scene_info *info, const char *scene_name,
                                    long max_level, tw_error *err)
{
    if (max_level < 0 || (unsigned long)max_level < info->domain.level) return TW_OK;
    return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "--max-level %ld: the light of %s has "
                        "levels 0..%u (L = %u)", max_level, scene_name,
                        info->domain.level ? info->domain.level - 1 : 0, info->domain.level);
}

/* What dup_same compares. */
typedef struct dup_ctx {
    const tw_obs *obs; /* frames' observations */
    size_t frames;     /* frames */
    const tw_csr *rho; /* ρ̃ rows per view */
} dup_ctx;

/* Returns 1 when observation x repeats y: the same vertex (the key), the same ρ̃ row of its
 * view bit for bit, the same RGB bit for bit in every frame (tw_repeats_mark's predicate). */
static int dup_same(const void *user, size_t x, size_t y)
{
    const dup_ctx *c = user;
    const tw_obs *o0 = &c->obs[0];
    if (!tw_csr_rows_same(&c->rho[o0->view[x]], &c->rho[o0->view[y]], o0->vertex[x])) return 0;
    for (size_t f = 0; f < c->frames; f++)
        if (memcmp(c->obs[f].rgb + 3 * x, c->obs[f].rgb + 3 * y, 3 * sizeof *o0->rgb)) return 0;
    return 1;
}

/* Drops repeated observations; see header (measured on the first version's test scene:
 * 116 coefficients kept once, 288 with every view read twice). */
tw_result tw_obs_drop_duplicates(tw_obs *obs, size_t frames, const tw_csr *rho,
                                 size_t *dropped, tw_error *err)
{
    size_t m = obs[0].count, nd = 0;
    uint64_t *key = malloc((m + 1) * sizeof *key);
    uint8_t *drop = calloc(m + 1, 1);
    if (!key || !drop) {
        free(key), free(drop);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu observations", m);
    }
    for (size_t x = 0; x < m; x++) key[x] = obs[0].vertex[x];
    dup_ctx ctx = {.obs = obs, .frames = frames, .rho = rho};
    tw_result r = tw_repeats_mark(m, key, dup_same, &ctx, drop, &nd, err);
    if (r == TW_OK)
        for (size_t f = 0; f < frames; f++) tw_obs_keep(&obs[f], drop);
    if (r == TW_OK && dropped) *dropped = nd;
    free(key), free(drop);
    return r;
}
