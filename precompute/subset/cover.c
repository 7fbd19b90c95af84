/* cover.c — the face-index sets a scene can touch at some budgets, computed by the solver's
 * own loaders, truncation and light budget so that they mean exactly what twsolve renders
 * with; and the file hash that names a subset's inputs. */
#include <errno.h>
#include <fcntl.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include "format/common/error_internal.h"
#include "precompute/subset/subset_internal.h"
#include "solver/render/csr_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/container.h"

/* Flags in set every face index of rows c (cut to budget n); returns the truncation's error. */
static tw_result cover_rows(const tw_csr *c, size_t n, size_t n2, uint8_t *set, tw_error *err)
{
    tw_csr cut = {0};
    tw_result r = tw_csr_truncate(c, n, &cut, err);
    if (r != TW_OK) return r;
    for (uint64_t e = 0; e < cut.off[cut.rows]; e++) set[cut.idx[e] % n2] = 1;
    tw_csr_free(&cut);
    return TW_OK;
}

/* Flags V and the ρ̃ of every view. */
static tw_result cover_scene(const tw_subset_request *q, tw_subset_cover *c, tw_error *err)
{
    tw_csr rows = {0};
    tw_result r = tw_scene_load_all(q->scene, TW_SCENE_V, &rows, err);
    if (r == TW_OK) r = cover_rows(&rows, q->budget_v, c->n2, c->set[0], err);
    tw_csr_free(&rows);
    uint32_t views = tw_scene_view_count(q->scene);
    for (uint32_t w = 0; w < views && r == TW_OK; w++) {
        r = tw_scene_load_rho_all(q->scene, w, &rows, err);
        if (r == TW_OK) r = cover_rows(&rows, q->budget_rho, c->n2, c->set[2], err);
        tw_csr_free(&rows);
    }
    return r;
}

/* Flags the light's kept coefficients (every index without a light). */
static tw_result cover_light(const tw_subset_request *q, tw_subset_cover *c, tw_error *err)
{
    if (!q->light) {
        memset(c->set[1], 1, c->n2);
        return TW_OK;
    }
    float *texels = NULL;
    tw_light light = {0};
    tw_result r = tw_light_load_texels_conv(q->light, &q->info->domain, q->clamp_negative,
                                            q->latlong, &texels, err);
    if (r == TW_OK) r = tw_light_project(&light, &q->info->domain, q->light_family, texels, err);
    if (r == TW_OK) r = tw_light_budget(&light, q->budget_l, q->budget_per_face, err);
    for (size_t i = 0; r == TW_OK && i < light.count; i++) {
        const double *v = light.coef + 3 * i;
        if (v[0] != 0 || v[1] != 0 || v[2] != 0) c->set[1][i % c->n2] = 1;
    }
    free(texels);
    tw_light_free(&light);
    return r;
}

tw_result tw_subset_cover_make(const tw_subset_request *q, tw_subset_cover *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    out->level = q->info->domain.level;
    out->n2 = (size_t)1 << (2 * out->level);
    for (int s = 0; s < 3; s++)
        if (!(out->set[s] = calloc(out->n2, 1))) {
            tw_subset_cover_free(out);
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "subset: out of memory");
        }
    tw_result r = cover_scene(q, out, err);
    if (r == TW_OK) r = cover_light(q, out, err);
    if (r != TW_OK) {
        tw_subset_cover_free(out);
        return r;
    }
    for (int s = 0; s < 3; s++)
        for (size_t b = 0; b < out->n2; b++) out->count[s] += out->set[s][b];
    return TW_OK;
}

void tw_subset_cover_free(tw_subset_cover *c)
{
    if (!c) return;
    for (int s = 0; s < 3; s++) free(c->set[s]);
    memset(c, 0, sizeof *c);
}

void tw_subset_cover_bits(const tw_subset_cover *c, unsigned s, uint8_t *bits)
{
    for (size_t b = 0; b < c->n2; b++)
        if (c->set[s][b]) bits[b >> 3] |= (uint8_t)(1u << (b & 7));
}

tw_result tw_subset_hash_file(const char *path, uint64_t *hash, uint64_t *bytes, tw_error *err)
{
    int fd = open(path, O_RDONLY);
    struct stat st;
    if (fd < 0 || fstat(fd, &st) != 0) {
        int e = errno;
        if (fd >= 0) close(fd);
        return tw_error_set(err, TW_ERR_IO, "%s: cannot read: %s", path, strerror(e));
    }
    *bytes = (uint64_t)st.st_size;
    if (st.st_size == 0) {
        close(fd);
        *hash = tw_hash64("", 0);
        return TW_OK;
    }
    void *map = mmap(NULL, (size_t)st.st_size, PROT_READ, MAP_PRIVATE, fd, 0);
    int e = errno;
    close(fd);
    if (map == MAP_FAILED) return tw_error_set(err, TW_ERR_IO, "%s: cannot map: %s", path, strerror(e));
    *hash = tw_hash64(map, (size_t)st.st_size);
    munmap(map, (size_t)st.st_size);
    return TW_OK;
}
