/* setup.c — the checks and the observation set shared by twsolve refine and bench-refine
 * (setup_internal.h), so the two refuse the same inputs and solve the same system. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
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

/* Returns 1 when row v of a and of b hold the same entries, bit for bit. */
static int tw_setup_same_row(const tw_csr *a, const tw_csr *b, uint32_t v)
{
    uint64_t na = a->off[v + 1] - a->off[v], nb = b->off[v + 1] - b->off[v];
    return na == nb && !memcmp(a->idx + a->off[v], b->idx + b->off[v], na * sizeof *a->idx) &&
           !memcmp(a->val + a->off[v], b->val + b->off[v], na * sizeof *a->val);
}

/* Drops repeated observations; see header (measured on the first version's test scene:
 * 116 coefficients kept once, 288 with every view read twice). */
tw_result tw_obs_drop_duplicates(tw_obs *obs, size_t frames, const tw_csr *rho, size_t nv,
                                 size_t *dropped, tw_error *err)
{
    tw_obs *o0 = &obs[0];
    size_t m = o0->count;
    size_t *head = malloc((nv + 1) * sizeof *head), *next = malloc((m + 1) * sizeof *next);
    uint8_t *drop = calloc(m + 1, 1);
    if (!head || !next || !drop) {
        free(head), free(next), free(drop);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory for %zu observations", m);
    }
    for (size_t v = 0; v < nv; v++) head[v] = SIZE_MAX;
    for (size_t x = 0; x < m; x++) {
        uint32_t v = o0->vertex[x];
        for (size_t y = head[v]; y != SIZE_MAX && !drop[x]; y = next[y]) {
            if (!tw_setup_same_row(&rho[o0->view[x]], &rho[o0->view[y]], v)) continue;
            int same = 1;
            for (size_t f = 0; f < frames && same; f++)
                same = !memcmp(obs[f].rgb + 3 * x, obs[f].rgb + 3 * y, 3 * sizeof *o0->rgb);
            drop[x] = (uint8_t)same;
        }
        if (!drop[x]) next[x] = head[v], head[v] = x;
    }
    size_t k = m;
    for (size_t f = 0; f < frames; f++) {
        tw_obs *o = &obs[f];
        k = 0;
        for (size_t x = 0; x < m; x++) {
            if (drop[x]) continue;
            o->vertex[k] = o->vertex[x], o->view[k] = o->view[x];
            memmove(o->rgb + 3 * k, o->rgb + 3 * x, 3 * sizeof *o->rgb);
            k++;
        }
        o->count = k;
    }
    if (dropped) *dropped = m - k;
    free(head), free(next), free(drop);
    return TW_OK;
}
