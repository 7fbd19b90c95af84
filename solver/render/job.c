/* job.c — one wavelet-domain render: check that the inputs fit together, project the light
 * into the path's family, cut it to its budget, prepare the Haar parent sums or contract the
 * tensor, and run the vertex loop; the measurements go into tw_render_stats. */
#include <stdlib.h>
#include <string.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "solver/render/cover_internal.h"
#include "solver/render/eval_internal.h"
#include "solver/render/haar_internal.h"
#include "solver/render/job_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/tensor.h"

/* Creates family `name` for a scene field, with a message naming the field. */
static tw_result scene_family(const char *name, const char *field, tw_family **out,
                              tw_error *err)
{
    tw_error e;
    tw_result r = tw_family_create(name, out, &e);
    if (r != TW_OK)
        return tw_error_set(err, r, "scene %s '%s': %s", field, name, e.message);
    return TW_OK;
}

tw_result tw_render_check_tensor(tw_tensor *t, const tw_scene_info *info, tw_error *err)
{
    if (tw_tensor_levels(t) != info->domain.level)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "tensor level L = %u does not match the scene's level L = %u",
                            tw_tensor_levels(t), info->domain.level);
    const char *field[2] = {"family_v", "family_rho"};
    const char *name[2] = {info->family_v, info->family_rho};
    unsigned slot[2] = {0, 2};
    for (int s = 0; s < 2; s++) {
        tw_family *f = NULL;
        tw_result r = scene_family(name[s], field[s], &f, err);
        if (r != TW_OK) return r;
        const tw_family *tf = tw_tensor_family(t, slot[s]);
        int same = tf && tw_family_equal(f, tf);
        tw_family_destroy(f);
        if (!same)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                "tensor family of slot %u is '%s' but the scene's %s is '%s'",
                                slot[s], tf ? tw_family_name(tf) : "?", field[s], name[s]);
    }
    /* mixed families are only meaningful at a recorded placement (CONVENTIONS.md); a mixed
     * file without one predates the convention and is misaligned by up to 3.5 texels */
    const char *pl = tw_tensor_placement(t);
    if (!tw_tensor_is_symmetric(t) && (!pl || strcmp(pl, "centroid") != 0))
        return tw_error_set(err, TW_ERR_UNSUPPORTED,
                            "mixed-family tensor (%s, %s, %s) records %s%s%s instead of "
                            "tensor.placement = \"centroid\": it was written before the "
                            "placement convention (docs/CONVENTIONS.md) and would give misaligned "
                            "results; regenerate it with twgen tensor",
                            tw_family_name(tw_tensor_family(t, 0)),
                            tw_family_name(tw_tensor_family(t, 1)),
                            tw_family_name(tw_tensor_family(t, 2)), pl ? "placement \"" : "no placement",
                            pl ? pl : "", pl ? "\"" : "");
    return TW_OK;
}

tw_result tw_render_run(const tw_render_request *q, double *rgb, tw_render_stats *st,
                        tw_error *err)
{
    memset(st, 0, sizeof *st);
    double t0 = tw_now_seconds();
    tw_result r;
    tw_family *lf = NULL;
    const tw_family *light_family = NULL;
    if (q->path == TW_PATH_HAAR) {
        const char *field[2] = {"family_v", "family_rho"};
        const char *name[2] = {q->info->family_v, q->info->family_rho};
        r = tw_family_create("haar", &lf, err);
        if (r != TW_OK) return r;
        for (int s = 0; s < 2; s++) {
            tw_family *f = NULL;
            r = scene_family(name[s], field[s], &f, err);
            if (r != TW_OK) goto fail_family;
            int same = tw_family_equal(f, lf);
            tw_family_destroy(f);
            if (!same) {
                r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                                 "the haar path needs a scene baked in haar, but its %s is '%s'",
                                 field[s], name[s]);
                goto fail_family;
            }
        }
        light_family = lf;
    } else if (q->path == TW_PATH_TENSOR) {
        if (!q->tensor)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "the tensor path needs --tensor");
        r = tw_render_check_tensor(q->tensor, q->info, err);
        if (r != TW_OK) return r;
        light_family = tw_tensor_family(q->tensor, 1);
    } else {
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "render: unknown path %d", q->path);
    }
    if (q->v->rows != q->info->vertex_count || q->rho->rows != q->info->vertex_count) {
        r = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "render: %zu V rows, %zu rho rows, "
                         "%llu vertices", q->v->rows, q->rho->rows,
                         (unsigned long long)q->info->vertex_count);
        goto fail_family;
    }
    tw_light light;
    r = tw_light_project(&light, &q->info->domain, light_family, q->texels, err);
    if (r != TW_OK) goto fail_family;
    r = tw_light_budget(&light, q->budget_l, q->budget_per_face, err);
    if (r != TW_OK) goto fail_light;
    st->light_kept = light.kept;
    tw_eval_plan plan = {.haar = NULL};
    tw_haar_light haar;
    tw_haar_rows hv, hrho;
    tw_contracted con;
    memset(&haar, 0, sizeof haar);
    memset(&hv, 0, sizeof hv);
    memset(&hrho, 0, sizeof hrho);
    memset(&con, 0, sizeof con);
    if (q->path == TW_PATH_HAAR) {
        r = tw_haar_prepare(&light, &haar, err);
        if (r == TW_OK) r = tw_haar_pack(&haar, q->v, q->stride, &hv, err);
        if (r == TW_OK) r = tw_haar_pack(&haar, q->rho, q->stride, &hrho, err);
        plan.haar = &haar;
        plan.haar_v = &hv;
        plan.haar_rho = &hrho;
    } else {
        tw_contracted *cp = q->reuse ? q->reuse : &con;
        r = tw_cover_check_rows(q->tensor, q->plan_v ? q->plan_v : q->v, 0, "V rows", q->label,
                                err);
        if (r == TW_OK)
            r = tw_cover_check_rows(q->tensor, q->plan_rho ? q->plan_rho : q->rho, 2, "rho rows",
                                    q->label, err);
        if (r == TW_OK) r = tw_cover_check_light(q->tensor, &light, q->label, err);
        if (r == TW_OK && !cp->m)
            r = tw_contract_light(q->tensor, &light, q->plan_v ? q->plan_v : q->v,
                                  q->plan_rho ? q->plan_rho : q->rho, q->eps, q->cap_bytes, cp,
                                  err);
        plan.tensor = cp;
        if (r == TW_OK && (cp != &con || q->plan_v || q->plan_rho))
            r = tw_contract_plan_reads(q->tensor, &light, q->v, q->rho, q->cap_bytes, &st->reads,
                                       err);
        else
            st->reads = cp->reads;
        st->tensor_visited = cp->visited;
        st->tensor_used = cp->used;
        st->m_rows = cp->rows;
        st->m_cols = cp->cols;
        st->passes = cp->passes;
        st->decode_seconds = cp->decode_seconds;
    }
    if (r != TW_OK) goto fail_plan;
    st->setup_seconds = tw_now_seconds() - t0;
    if (plan.tensor && q->reuse) st->setup_seconds = q->reuse->seconds; /* the shared M */
    size_t stride = q->stride ? q->stride : 1;
    if (q->min_seconds > 0) /* warm-up pass: page faults, thread start, caches */
        tw_render_wavelet(&plan, q->v, q->rho, stride, q->threads, rgb, NULL);
    st->eval_seconds = tw_render_wavelet(&plan, q->v, q->rho, stride, q->threads, rgb,
                                         &st->eval_cpu_seconds);
    st->passes_timed = 1;
    for (double spent = st->eval_seconds; spent < q->min_seconds && st->passes_timed < 1000;) {
        double cpu, s = tw_render_wavelet(&plan, q->v, q->rho, stride, q->threads, rgb, &cpu);
        spent += s;
        st->passes_timed++;
        if (s < st->eval_seconds) st->eval_seconds = s;
        if (cpu < st->eval_cpu_seconds) st->eval_cpu_seconds = cpu;
    }
    for (size_t v = 0; v < q->v->rows; v += stride) {
        st->evaluated++;
        st->nnz_v += q->v->off[v + 1] - q->v->off[v];
        st->nnz_rho += q->rho->off[v + 1] - q->rho->off[v];
        if (plan.tensor)
            st->cells += tw_contracted_cells(plan.tensor, q->v->idx + q->v->off[v],
                                             q->v->off[v + 1] - q->v->off[v],
                                             q->rho->idx + q->rho->off[v],
                                             q->rho->off[v + 1] - q->rho->off[v]);
    }
fail_plan:
    tw_haar_rows_free(&hv);
    tw_haar_rows_free(&hrho);
    tw_haar_free(&haar);
    tw_contracted_free(&con);
fail_light:
    tw_light_free(&light);
fail_family:
    tw_family_destroy(lf);
    return r;
}
