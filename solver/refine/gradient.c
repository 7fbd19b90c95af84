/* gradient.c — the baseline today's differentiable renderers use for environment lighting
 * (Mitsuba 3's and nvdiffrec's envmap examples): Adam on the texels of the map from a
 * uniform start, clamped at 0 after every step.
 *
 * The forward model is the one every other method solves: b = M c with c = P·up(t), where t
 * holds the texels at level Lt = min(max_level + 1, L) (RGB), up() repeats each texel over
 * the 4^(L − Lt) texels of level L it covers, P is tw_dwt2_project per face (texel averages →
 * the light family's coefficients) and M has every light coefficient's column.  With
 * P = 2^-L·W (W the orthonormal 2D transform), Pᵀ g = 2^-2L · tw_dwt2_reconstruct(g), so the
 * gradient of ½‖M c − b‖² with respect to t is up(·)ᵀ applied to 2^-2L·reconstruct(Mᵀ r).
 * When there are more observations than coefficients, G = MᵀM and h = Mᵀb are formed once
 * (dsyrk, dgemm) and each step costs O(n²) instead of O(count·n).
 *
 * Start: the constant light that fits the data best (one least-squares scalar per channel,
 * clamped at 0), which is what "uniform start" means when the scale of the light is
 * unknown.  Step size: grad_lr × the largest start radiance, so the default 0.02 means what
 * it means in those examples (radiance of order 1) at any scale.  Adam: β1 = 0.9,
 * β2 = 0.999, ε = 1e-8 × the start radiance. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <cblas.h>

#include "format/common/clock_internal.h"
#include "format/common/error_internal.h"
#include "solver/refine/gradient_internal.h"
#include "solver/refine/status_internal.h"
#include "triwave/dwt.h"
#include "triwave/tensor.h"

/* Everything one run holds (owned unless noted). */
typedef struct grad_run {
    const tw_system_desc *d;  /* borrowed */
    const tw_family *fam;     /* light family (borrowed or fam_owned) */
    tw_family *fam_owned;     /* haar created here when there is no tensor */
    unsigned L, Lt, faces;    /* domain level, texel level, faces */
    size_t N, Nt;             /* sides at L and Lt */
    size_t n, count, T;       /* coefficients, observations, texels at Lt */
    double *a;                /* count × n, column-major: M */
    double *g;                /* n × n MᵀM (upper), or NULL for the direct form */
    double *h;                /* n × 3 Mᵀb (column-major) */
    double bb;                /* Σ b² over RGB */
    double *b;                /* count × 3 column-major observations */
    double *coef;             /* n × 3 column-major coefficients of the current texels */
    double *grad;             /* n × 3 gradient with respect to coef */
    double *face, *work;      /* N² scratch, DWT work */
    double *resid;            /* count × 3 scratch: residuals, the unit light's prediction */
} grad_run;

/* Frees what a run allocated. */
static void grad_free(grad_run *r)
{
    free(r->a), free(r->g), free(r->h), free(r->b), free(r->coef), free(r->grad);
    free(r->face), free(r->work), free(r->resid);
    tw_family_destroy(r->fam_owned);
}

/* Sizes the run, checks the memory cap and allocates; TW_OK or the error. */
static tw_result grad_setup(grad_run *r, const tw_system_desc *d, const tw_refine_opts *o,
                            tw_error *err)
{
    memset(r, 0, sizeof *r);
    r->d = d;
    r->L = d->dom.level;
    r->faces = tw_domain_faces(&d->dom);
    r->N = (size_t)1 << r->L;
    unsigned ml = o->max_level < r->L ? o->max_level : (r->L ? r->L - 1 : 0);
    r->Lt = ml + 1 < r->L ? ml + 1 : r->L;
    r->Nt = (size_t)1 << r->Lt;
    r->n = r->faces * r->N * r->N;
    r->T = r->faces * r->Nt * r->Nt;
    r->count = d->obs->count;
    if (r->count == 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "gradient: no observations");
    size_t bytes = r->count * r->n * sizeof(double);
    int gram = r->count > r->n;
    if (gram) bytes += r->n * r->n * sizeof(double);
    if (o->mem_cap && bytes > o->mem_cap)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY,
                            "gradient: M of %zu observations x %zu coefficients needs %.1f MB "
                            "(cap %.1f MB; raise --mem-mb or lower --max-level)", r->count,
                            r->n, (double)bytes / 1048576.0, (double)o->mem_cap / 1048576.0);
    if (d->tensor) {
        r->fam = tw_tensor_family(d->tensor, 1);
    } else {
        tw_result fr = tw_family_create("haar", &r->fam_owned, err);
        if (fr != TW_OK) return fr;
        r->fam = r->fam_owned;
    }
    r->a = malloc(r->count * r->n * sizeof *r->a);
    r->g = gram ? malloc(r->n * r->n * sizeof *r->g) : NULL;
    r->h = malloc(3 * r->n * sizeof *r->h);
    r->b = malloc(3 * r->count * sizeof *r->b);
    r->coef = malloc(3 * r->n * sizeof *r->coef);
    r->grad = malloc(3 * r->n * sizeof *r->grad);
    r->face = malloc(r->N * r->N * sizeof *r->face);
    r->work = malloc(tw_dwt_work_size(r->L) * sizeof *r->work);
    r->resid = malloc(3 * r->count * sizeof *r->resid);
    if (!r->a || (gram && !r->g) || !r->h || !r->b || !r->coef || !r->grad || !r->face ||
        !r->work || !r->resid)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "gradient: out of memory for %.1f MB",
                            (double)bytes / 1048576.0);
    return TW_OK;
}

/* Builds M (every coefficient's column, in batches), b, and G = MᵀM, h = Mᵀb. */
static tw_result grad_system(grad_run *r, tw_colsrc *cs, tw_error *err)
{
    enum { BATCH = 256 };
    uint32_t j[BATCH];
    for (size_t c0 = 0; c0 < r->n; c0 += BATCH) {
        size_t nb = r->n - c0 < BATCH ? r->n - c0 : BATCH;
        for (size_t c = 0; c < nb; c++) j[c] = (uint32_t)(c0 + c);
        tw_result cr = tw_colsrc_columns(cs, j, nb, r->a + c0 * r->count, err);
        if (cr != TW_OK) return cr;
    }
    const double *rgb = r->d->obs->rgb;
    tw_result fr = tw_observations_finite(err, "gradient", rgb, r->count);
    if (fr == TW_OK) fr = tw_columns_finite(err, "gradient", r->a, r->count, r->n, NULL);
    if (fr != TW_OK) return fr;
    r->bb = 0;
    for (size_t x = 0; x < r->count; x++)
        for (int ch = 0; ch < 3; ch++) {
            r->b[ch * r->count + x] = rgb[3 * x + ch];
            r->bb += rgb[3 * x + ch] * rgb[3 * x + ch];
        }
    int n = (int)r->n, m = (int)r->count;
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, n, 3, m, 1.0, r->a, m, r->b, m, 0.0,
                r->h, n);
    if (r->g)
        cblas_dsyrk(CblasColMajor, CblasUpper, CblasTrans, n, m, 1.0, r->a, m, 0.0, r->g, n);
    return TW_OK;
}

/* coef (n × 3) = P · up(t) for texels t (T × 3, RGB interleaved). */
static void grad_forward(grad_run *r, const double *t)
{
    size_t N = r->N, Nt = r->Nt, rep = N / Nt;
    for (unsigned f = 0; f < r->faces; f++)
        for (int ch = 0; ch < 3; ch++) {
            for (size_t y = 0; y < N; y++)
                for (size_t x = 0; x < N; x++)
                    r->face[y * N + x] = t[3 * (f * Nt * Nt + (y / rep) * Nt + x / rep) + ch];
            tw_dwt2_project(r->fam, r->face, r->L, r->work);
            memcpy(r->coef + ch * r->n + f * N * N, r->face, N * N * sizeof *r->face);
        }
}

/* grad (n × 3) = Mᵀ(M coef − b); returns ½‖M coef − b‖². */
static double grad_coef(grad_run *r)
{
    int n = (int)r->n, m = (int)r->count;
    double loss = 0;
    if (r->g) {
        /* grad = G coef − h, ½‖Mc − b‖² = ½(cᵀGc − 2cᵀh + bᵀb) */
        memcpy(r->grad, r->h, 3 * r->n * sizeof *r->grad);
        cblas_dsymm(CblasColMajor, CblasLeft, CblasUpper, n, 3, 1.0, r->g, n, r->coef, n, -1.0,
                    r->grad, n);
        for (size_t i = 0; i < 3 * r->n; i++) loss += r->coef[i] * (r->grad[i] - r->h[i]);
        loss = 0.5 * (loss + r->bb);
        return loss > 0 ? loss : 0;
    }
    double *res = r->resid;
    memcpy(res, r->b, 3 * r->count * sizeof *res);
    cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, m, 3, n, 1.0, r->a, m, r->coef, n,
                -1.0, res, m);
    for (size_t i = 0; i < 3 * r->count; i++) loss += res[i] * res[i];
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, n, 3, m, 1.0, r->a, m, res, m, 0.0,
                r->grad, n);
    return 0.5 * loss;
}

/* gt (T × 3, interleaved) = up(·)ᵀ Pᵀ grad: the gradient with respect to the texels. */
static void grad_texels(grad_run *r, double *gt)
{
    size_t N = r->N, Nt = r->Nt, rep = N / Nt;
    double s = ldexp(1.0, -2 * (int)r->L);
    memset(gt, 0, 3 * r->T * sizeof *gt);
    for (unsigned f = 0; f < r->faces; f++)
        for (int ch = 0; ch < 3; ch++) {
            memcpy(r->face, r->grad + ch * r->n + f * N * N, N * N * sizeof *r->face);
            tw_dwt2_reconstruct(r->fam, r->face, r->L, r->work);
            for (size_t y = 0; y < N; y++)
                for (size_t x = 0; x < N; x++)
                    gt[3 * (f * Nt * Nt + (y / rep) * Nt + x / rep) + ch] +=
                        s * r->face[y * N + x];
        }
}

/* Sets t to the best constant light (per channel, ≥ 0); returns its largest channel, or 0
 * when no observation sees the light. */
static double grad_start(grad_run *r, double *t)
{
    for (size_t i = 0; i < r->T; i++) t[3 * i] = t[3 * i + 1] = t[3 * i + 2] = 1.0;
    grad_forward(r, t);
    /* the unit light's prediction a1 = M·coef(1); c_ch = (a1·b_ch)/(a1·a1) */
    double *a1 = r->resid;
    cblas_dgemv(CblasColMajor, CblasNoTrans, (int)r->count, (int)r->n, 1.0, r->a,
                (int)r->count, r->coef, 1, 0.0, a1, 1);
    double aa = cblas_ddot((int)r->count, a1, 1, a1, 1), best = 0, c[3];
    for (int ch = 0; ch < 3; ch++) {
        double ab = cblas_ddot((int)r->count, a1, 1, r->b + ch * r->count, 1);
        c[ch] = aa > 0 && ab > 0 ? ab / aa : 0;
        if (c[ch] > best) best = c[ch];
    }
    for (size_t i = 0; i < r->T; i++)
        for (int ch = 0; ch < 3; ch++) t[3 * i + ch] = c[ch];
    return best;
}

/* Fills res with the coefficients of the current texels (all n, ascending). */
static tw_result grad_result(grad_run *r, const double *t, tw_refine_result *res,
                             tw_error *err)
{
    grad_forward(r, t);
    free(res->index), free(res->coef);
    res->index = malloc(r->n * sizeof *res->index);
    res->coef = malloc(3 * r->n * sizeof *res->coef);
    if (!res->index || !res->coef)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "gradient: out of memory for the result");
    res->dom = r->d->dom;
    res->n = r->n;
    for (size_t i = 0; i < r->n; i++) {
        res->index[i] = (uint32_t)i;
        for (int ch = 0; ch < 3; ch++) res->coef[3 * i + ch] = r->coef[ch * r->n + i];
    }
    return TW_OK;
}

/* Appends one trace entry. */
static tw_result grad_trace(tw_refine_result *res, unsigned step, size_t n, double residual,
                            double t_solve, tw_error *err)
{
    tw_refine_step *nt = realloc(res->trace, (res->steps + 1) * sizeof *nt);
    if (!nt) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "gradient: out of memory");
    res->trace = nt;
    res->trace[res->steps++] = (tw_refine_step){.step = step, .offered = n, .kept = n,
                                                .columns = n, .residual = residual,
                                                .t_solve = t_solve};
    return TW_OK;
}

tw_result tw_refine_gradient(const tw_system_desc *d, tw_colsrc *cs, const tw_refine_opts *o,
                             const tw_grad_probe *probe, tw_refine_result *res, tw_error *err)
{
    double t0 = tw_now_seconds();
    memset(res, 0, sizeof *res);
    res->sigma = -1;
    grad_run r;
    double *t = NULL, *gt = NULL, *m1 = NULL, *m2 = NULL;
    tw_result rc = grad_setup(&r, d, o, err);
    if (rc == TW_OK) rc = grad_system(&r, cs, err);
    double t_cols = tw_now_seconds() - t0;
    if (rc == TW_OK) {
        t = malloc(3 * r.T * sizeof *t);
        gt = malloc(3 * r.T * sizeof *gt);
        m1 = calloc(3 * r.T, sizeof *m1);
        m2 = calloc(3 * r.T, sizeof *m2);
        if (!t || !gt || !m1 || !m2)
            rc = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "gradient: out of memory for %zu "
                              "texels", r.T);
    }
    double scale = 0;
    if (rc == TW_OK && !((scale = grad_start(&r, t)) > 0))
        rc = tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "gradient: no observation responds "
                          "to the light (all observed radiance is 0 or unseen)");
    unsigned steps = o->grad_steps ? o->grad_steps : 500, every = 25, done = 0;
    double lr = (o->grad_lr > 0 ? o->grad_lr : 0.02) * scale, eps = 1e-8 * scale;
    double b1 = 0.9, b2 = 0.999, p1 = 1, p2 = 1, loss = 0, measure = -1;
    const char *why = "ran every step";
    if (probe && probe->every) every = probe->every;
    double ts = tw_now_seconds();
    for (unsigned s = 1; rc == TW_OK && s <= steps; s++) {
        grad_forward(&r, t);
        loss = grad_coef(&r);
        if (!isfinite(loss)) {
            rc = tw_error_set(err, TW_ERR_NUMERICAL, "gradient: the loss is not finite at step "
                              "%u (the texels or M's products overflowed)", s);
            break;
        }
        grad_texels(&r, gt);
        p1 *= b1, p2 *= b2;
        for (size_t i = 0; i < 3 * r.T; i++) {
            m1[i] = b1 * m1[i] + (1 - b1) * gt[i];
            m2[i] = b2 * m2[i] + (1 - b2) * gt[i] * gt[i];
            double step = lr * (m1[i] / (1 - p1)) / (sqrt(m2[i] / (1 - p2)) + eps);
            t[i] = t[i] - step > 0 ? t[i] - step : 0;
        }
        done = s;
        double resid = r.bb > 0 ? sqrt(2 * loss / r.bb) : 0;
        int probe_now = probe && probe->fn && (s % every == 0 || s == steps);
        if (s % 10 == 0 || s == steps || probe_now)
            rc = grad_trace(res, s, r.n, resid, tw_now_seconds() - ts, err);
        if (rc == TW_OK && probe_now) {
            rc = grad_result(&r, t, res, err);
            if (rc == TW_OK) measure = probe->fn(probe->user, res);
            if (probe->target > 0 && measure >= 0 && measure <= probe->target) {
                why = "reached the probe's target";
                break;
            }
        }
    }
    if (rc == TW_OK) rc = grad_result(&r, t, res, err);
    if (rc == TW_OK) {
        grad_forward(&r, t);
        loss = grad_coef(&r);
        res->residual = r.bb > 0 ? sqrt(2 * loss / r.bb) : 0;
        res->rank = r.n;
        res->t_columns = t_cols;
        res->t_solve = tw_now_seconds() - ts;
        snprintf(res->tol_reason, sizeof res->tol_reason,
                 "gradient: Adam, %u of %u steps at lr %.3g x start %.4g (texels at level %u), "
                 "%s%s", done, steps, lr / scale, scale, r.Lt, why,
                 measure >= 0 ? "; probe evaluated" : "");
        res->mem_bytes = (r.count * r.n + (r.g ? r.n * r.n : 0)) * sizeof(double);
        res->seconds = tw_now_seconds() - t0;
    } else {
        tw_refine_result_free(res);
    }
    free(t), free(gt), free(m1), free(m2);
    grad_free(&r);
    return rc;
}
