/* cover.c — refuses a tensor-path computation whose index sets a subset tensor does not
 * cover (cover_internal.h); the sets are checked bit by bit against the ones stored in the
 * file (tw_tensor_covers), so any scene and budget inside them works, not only the one the
 * subset was made for. */
#include <stdio.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "solver/render/cover_internal.h"
#include "triwave/basis.h"
#include "triwave/tensor.h"

static const char *const cover_slot_name[3] = {"V", "light", "rho"};
static const char *const cover_type_name[4] = {"aa", "ad", "da", "dd"};

/* Writes what subset t was made for into buf. */
static void cover_made_for(const tw_tensor_subset_info *s, char *buf, size_t n)
{
    char light[160];
    if (s->light)
        snprintf(light, sizeof light, "light %.80s at --budget-l %llu%s", s->light,
                 (unsigned long long)s->budget_l, s->budget_per_face ? " per face" : "");
    else
        snprintf(light, sizeof light, "every light index");
    snprintf(buf, n, "made by twgen subset from %.120s for scene %.120s at --budget-v %llu "
             "--budget-rho %llu, %s", s->source, s->scene, (unsigned long long)s->budget_v,
             (unsigned long long)s->budget_rho, light);
}

/* Sets the refusal for face index b of slot, used by `user` (e.g. "vertex 17"). */
static tw_result cover_refuse(const tw_tensor *t, unsigned slot, uint32_t b, const char *what,
                              const char *user, const char *label, tw_error *err)
{
    tw_tensor_subset_info s = {.size = sizeof s};
    tw_tensor_subset(t, &s);
    unsigned L = tw_tensor_levels(t), level = 0, type = 0;
    uint64_t tv, tu;
    tw_basis2_decode(L, b, &level, &type, &tv, &tu);
    char made[480];
    cover_made_for(&s, made, sizeof made);
    return tw_error_set(err, TW_ERR_UNSUPPORTED,
                        "tensor %.160s does not cover %s%s%s: the %s use face index %u (level %u, "
                        "%s; first %s), which is not among the %llu of %llu %s face indices the "
                        "subset holds (%s)",
                        tw_container_path(tw_tensor_container(t)), label ? "this request (" : "this request",
                        label ? label : "", label ? ")" : "", what, b, level,
                        cover_type_name[type & 3], user, (unsigned long long)s.covered[slot],
                        1ull << (2 * L), cover_slot_name[slot], made);
}

tw_result tw_cover_check_rows(const tw_tensor *t, const tw_csr *rows, unsigned slot,
                              const char *what, const char *label, tw_error *err)
{
    tw_tensor_subset_info s = {.size = sizeof s};
    if (tw_tensor_subset(t, &s) != TW_OK) return TW_OK;
    uint32_t n2 = 1u << (2 * tw_tensor_levels(t));
    for (size_t v = 0; v < rows->rows; v++)
        for (uint64_t e = rows->off[v]; e < rows->off[v + 1]; e++) {
            uint32_t b = rows->idx[e] % n2;
            if (tw_tensor_covers(t, slot, b)) continue;
            char user[48];
            snprintf(user, sizeof user, "at vertex %zu", v);
            return cover_refuse(t, slot, b, what, user, label, err);
        }
    return TW_OK;
}

tw_result tw_cover_check_light(const tw_tensor *t, const tw_light *light, const char *label,
                               tw_error *err)
{
    tw_tensor_subset_info s = {.size = sizeof s};
    if (tw_tensor_subset(t, &s) != TW_OK) return TW_OK;
    uint32_t n2 = 1u << (2 * tw_tensor_levels(t));
    for (size_t i = 0; i < light->count; i++) {
        const double *c = light->coef + 3 * i;
        if ((c[0] == 0 && c[1] == 0 && c[2] == 0) || tw_tensor_covers(t, 1, (uint32_t)(i % n2)))
            continue;
        char user[48];
        snprintf(user, sizeof user, "on face %zu", i / n2);
        return cover_refuse(t, 1, (uint32_t)(i % n2), "kept light coefficients", user, label, err);
    }
    return TW_OK;
}

tw_result tw_cover_check_indices(const tw_tensor *t, const uint32_t *j, size_t n,
                                 const char *label, tw_error *err)
{
    tw_tensor_subset_info s = {.size = sizeof s};
    if (tw_tensor_subset(t, &s) != TW_OK) return TW_OK;
    uint32_t n2 = 1u << (2 * tw_tensor_levels(t));
    for (size_t p = 0; p < n; p++) {
        if (tw_tensor_covers(t, 1, j[p] % n2)) continue;
        char user[48];
        snprintf(user, sizeof user, "light index %u", j[p]);
        return cover_refuse(t, 1, j[p] % n2, "light columns asked for", user, label, err);
    }
    return TW_OK;
}
