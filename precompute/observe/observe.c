/* observe.c — the per-pixel reference renderer (twgen observe): camera rays through
 * stratified subpixel samples, the light integrated at each hit with traced visibility, the
 * BRDF and the exact averages of the full-resolution light over strata of cube cells, finer
 * where the light is bright.  The algorithm, the camera convention and the
 * accuracy of the quadrature are stated in observe_internal.h. */
#include <embree3/rtcore.h>
#include <math.h>
#include <omp.h>
#include <pmmintrin.h>
#include <stdlib.h>
#include <string.h>
#include <xmmintrin.h>

#include "cli/cli_internal.h"
#include "format/common/error_internal.h"
#include "precompute/observe/observe_internal.h"
#include "precompute/scene/bake_internal.h"
#include "triwave/sphere.h"

struct tw_observe {
    const tw_mesh *mesh;     /* borrowed */
    tw_observe_settings s;   /* settings (ray offset resolved) */
    tw_bake *bake;           /* owns the Embree scene (a level-0 bake context) */
    RTCScene scene;          /* borrowed from bake */
    tw_domain dom;           /* quadrature cells: the cube at level log2(light_res) */
    size_t cells;            /* 6·R² */
    double *cell_rgb;        /* cells·3 average radiance per cell */
    uint8_t *cell_sub;       /* cells: strata per side s_c of each cell (a power of two) */
    size_t *strat_at;        /* cells + 1: offset of each cell's strata in strat_rgb */
    double *strat_rgb;       /* Σ s_c² strata · 3: average radiance per stratum, row-major */
    unsigned max_sub;        /* the largest s_c in use (≤ min(8, OBS_MAX_FINE/R)) */
    tw_image env;            /* the full-resolution light, for rays that miss (owned copy) */
};

/* Largest number of strata per side of one quadrature cell, and of the fine resampling. */
#define OBS_MAX_SUB 8
#define OBS_MAX_FINE 128

/* ======================================================================================
 * Camera
 * ====================================================================================== */

/* The orthonormal frame of a view (solver/render/raster.c's tw_raster_project, line for line). */
typedef struct obs_frame {
    double eye[3], fwd[3], right[3], upv[3];
    double sx, sy;           /* aspect/f and 1/f */
} obs_frame;

/* Sets out = a × b. */
static void obs_cross(const double a[3], const double b[3], double out[3])
{
    out[0] = a[1] * b[2] - a[2] * b[1];
    out[1] = a[2] * b[0] - a[0] * b[2];
    out[2] = a[0] * b[1] - a[1] * b[0];
}

/* Normalizes a in place; returns its former length. */
static double obs_normalize(double a[3])
{
    double l = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    if (l > 0) a[0] /= l, a[1] /= l, a[2] /= l;
    return l;
}

/* Builds the frame of view v for a width × height image; returns 0 or -1 (degenerate). */
static int obs_frame_init(const tw_scene_view *v, unsigned width, unsigned height, obs_frame *c)
{
    for (int a = 0; a < 3; a++) {
        c->eye[a] = v->eye[a];
        c->fwd[a] = v->target[a] - v->eye[a];
        if (!isfinite(v->eye[a]) || !isfinite(v->target[a]) || !isfinite(v->up[a])) return -1;
    }
    if (obs_normalize(c->fwd) == 0 || !(v->fov_deg > 0 && v->fov_deg < 180)) return -1;
    obs_cross(c->fwd, v->up, c->right);
    if (obs_normalize(c->right) == 0) { /* up parallel to the view: raster.c's choice */
        double alt[3] = {1, 0, 0};
        if (fabs(c->fwd[0]) > 0.9) alt[0] = 0, alt[2] = 1;
        obs_cross(c->fwd, alt, c->right);
        obs_normalize(c->right);
    }
    obs_cross(c->right, c->fwd, c->upv);
    double f = 1.0 / tan(v->fov_deg * M_PI / 360.0);
    c->sx = ((double)width / height) / f;
    c->sy = 1.0 / f;
    return 0;
}

/* Writes the unit direction through image point (px, py) of a width × height image. */
static void obs_frame_dir(const obs_frame *c, unsigned width, unsigned height, double px,
                          double py, double d[3])
{
    double x = (2.0 * px / width - 1.0) * c->sx, y = (1.0 - 2.0 * py / height) * c->sy;
    for (int a = 0; a < 3; a++) d[a] = c->fwd[a] + x * c->right[a] + y * c->upv[a];
    obs_normalize(d);
}

int tw_observe_camera_dir(const tw_observe *o, const tw_scene_view *v, double px, double py,
                          double dir[3])
{
    obs_frame c;
    if (obs_frame_init(v, o->s.width, o->s.height, &c)) return -1;
    obs_frame_dir(&c, o->s.width, o->s.height, px, py, dir);
    return 0;
}

/* ======================================================================================
 * Context
 * ====================================================================================== */

/* Averages the fine texels (fine: the cube at R·max_sub per side) of the stratum (i, j) of
 * s × s strata of cell (face, row, col) into out, weighted by their solid angles. */
static void obs_stratum_mean(const tw_observe *o, const tw_domain *fd, const double *fine,
                             unsigned face, unsigned row, unsigned col, unsigned s, unsigned i,
                             unsigned j, double out[3])
{
    unsigned F = o->max_sub, N = (1u << o->dom.level) * F, span = F / s;
    double acc[3] = {0, 0, 0}, wsum = 0;
    for (unsigned a = 0; a < span; a++)
        for (unsigned b = 0; b < span; b++) {
            unsigned fr = row * F + i * span + a, fc = col * F + j * span + b;
            double om = tw_domain_texel_solid_angle(fd, face, fr, fc);
            const double *L = fine + 3 * (((size_t)face * N + fr) * N + fc);
            for (int k = 0; k < 3; k++) acc[k] += om * L[k];
            wsum += om;
        }
    for (int k = 0; k < 3; k++) out[k] = acc[k] / wsum;
}

/* Per cell: its average (the light resampled at the cell level), its strata per side s_c
 * from its share of the light's energy (observe_internal.h, step 2) and the averages of its
 * strata (the light resampled once more at the finest level in use, unless every cell has
 * one stratum); TW_OK or the resampler's error / TW_ERR_OUT_OF_MEMORY. */
static tw_result obs_allocate(tw_observe *o, const tw_image *env, tw_error *err)
{
    unsigned R = 1u << o->dom.level, cap = R * OBS_MAX_SUB > OBS_MAX_FINE ? OBS_MAX_FINE / R
                                                                        : OBS_MAX_SUB;
    double *w = malloc(o->cells * sizeof *w), total = 0, *fine = NULL;
    o->cell_rgb = malloc(o->cells * 3 * sizeof *o->cell_rgb);
    o->cell_sub = malloc(o->cells);
    o->strat_at = malloc((o->cells + 1) * sizeof *o->strat_at);
    tw_result r = TW_OK;
    if (!w || !o->cell_rgb || !o->cell_sub || !o->strat_at)
        r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "observe: out of memory for the light");
    if (r == TW_OK) r = tw_envmap_resample(env, &o->dom, o->cell_rgb, NULL, err);
    for (size_t c = 0; r == TW_OK && c < o->cells; c++) {
        const double *L = o->cell_rgb + 3 * c;
        w[c] = (L[0] + L[1] + L[2]) *
               tw_domain_texel_solid_angle(&o->dom, (unsigned)(c / ((size_t)R * R)),
                                           (unsigned)(c / R % R), (unsigned)(c % R));
        total += w[c];
    }
    size_t at = 0;
    o->max_sub = 1;
    for (size_t c = 0; r == TW_OK && c < o->cells; c++) {
        double share = total > 0 ? (double)o->cells * w[c] / total : 1.0;
        unsigned sub = 1;
        while (sub * 2 <= cap && (double)(4 * sub * sub) <= share) sub *= 2;
        o->cell_sub[c] = (uint8_t)sub;
        if (sub > o->max_sub) o->max_sub = sub;
        o->strat_at[c] = at;
        at += (size_t)sub * sub;
    }
    if (r == TW_OK) {
        o->strat_at[o->cells] = at;
        o->strat_rgb = malloc(at * 3 * sizeof *o->strat_rgb);
        if (!o->strat_rgb) r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "observe: out of memory");
    }
    if (r == TW_OK && o->max_sub == 1) { /* one stratum per cell: the cell averages */
        memcpy(o->strat_rgb, o->cell_rgb, o->cells * 3 * sizeof *o->strat_rgb);
    } else if (r == TW_OK) { /* resampled once more at the finest stratum level */
        unsigned flevel = 0;
        while ((1u << flevel) < R * o->max_sub) flevel++;
        tw_domain fd;
        r = tw_domain_init(&fd, TW_DOMAIN_CUBE, flevel);
        fine = r == TW_OK ? malloc(tw_domain_texels(&fd) * 3 * sizeof *fine) : NULL;
        if (r == TW_OK && !fine)
            r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "observe: out of memory for the light");
        if (r == TW_OK) r = tw_envmap_resample(env, &fd, fine, NULL, err);
        for (size_t c = 0; r == TW_OK && c < o->cells; c++) {
            unsigned face = (unsigned)(c / ((size_t)R * R)), row = (unsigned)(c / R % R),
                     col = (unsigned)(c % R), sub = o->cell_sub[c];
            for (unsigned i = 0; i < sub; i++)
                for (unsigned j = 0; j < sub; j++)
                    obs_stratum_mean(o, &fd, fine, face, row, col, sub, i, j,
                                     o->strat_rgb + 3 * (o->strat_at[c] + (size_t)i * sub + j));
        }
    }
    free(fine);
    free(w);
    return r;
}

tw_result tw_observe_create(const tw_mesh *mesh, const tw_image *env,
                            const tw_observe_settings *s, tw_observe **out, tw_error *err)
{
    *out = NULL;
    unsigned k = (unsigned)floor(sqrt((double)s->spp) + 0.5);
    if (s->width < 1 || s->width > 16384 || s->height < 1 || s->height > 16384)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "observe: image %u x %u outside "
                            "1..16384", s->width, s->height);
    if (s->spp < 1 || s->spp > 1024 || k * k != s->spp)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "observe: spp %u is not a square "
                            "number in 1..1024", s->spp);
    if (s->light_res < 1 || s->light_res > 256 || (s->light_res & (s->light_res - 1)))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "observe: light resolution %u is not "
                            "a power of two in 1..256", s->light_res);
    if (!env || (env->layout != TW_ENVMAP_LATLONG && env->layout != TW_ENVMAP_CUBE))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "observe: the light is not a "
                            "lat-long or cube map");
    tw_observe *o = calloc(1, sizeof *o);
    if (!o) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "observe: out of memory");
    o->mesh = mesh;
    o->s = *s;
    /* the bake's Embree scene, ray offset rule and BRDF check: a level-0 context */
    tw_scene_info bi;
    tw_scene_info_defaults(&bi);
    bi.domain.kind = TW_DOMAIN_CUBE;
    bi.domain.level = 0;
    bi.reference_level = 0;
    bi.rays_per_texel = 1;
    bi.brdf_samples = 1;
    bi.brdf = s->brdf;
    bi.ray_offset = s->ray_offset;
    tw_result r = tw_bake_create(mesh, &bi, &o->bake, err);
    unsigned level = 0;
    while ((1u << level) < s->light_res) level++;
    if (r == TW_OK) {
        o->scene = tw_bake_embree_scene(o->bake);
        o->s.ray_offset = tw_bake_info(o->bake)->ray_offset;
        r = tw_domain_init(&o->dom, TW_DOMAIN_CUBE, level);
    }
    if (r == TW_OK) {
        o->cells = tw_domain_texels(&o->dom);
        size_t px = (size_t)env->width * env->height * 3;
        o->env = *env;
        o->env.alpha = NULL;
        o->env.rgb = malloc(px * sizeof(float));
        if (!o->env.rgb)
            r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "observe: out of memory for the light");
        else memcpy(o->env.rgb, env->rgb, px * sizeof(float));
    }
    if (r == TW_OK) r = obs_allocate(o, env, err);
    if (r != TW_OK) {
        tw_observe_destroy(o);
        return r;
    }
    *out = o;
    return TW_OK;
}

void tw_observe_destroy(tw_observe *o)
{
    if (!o) return;
    tw_bake_destroy(o->bake);
    free(o->cell_rgb);
    free(o->cell_sub);
    free(o->strat_at);
    free(o->strat_rgb);
    free(o->env.rgb);
    free(o);
}

double tw_observe_ray_offset(const tw_observe *o) { return o->s.ray_offset; }

/* ======================================================================================
 * Shading
 * ====================================================================================== */

/* Adds the light's radiance seen along d (its full-resolution texel) to acc. */
static void obs_background(const tw_observe *o, const double d[3], double acc[3])
{
    int x, y;
    tw_envmap_pixel_of_dir(o->env.layout, o->env.width, o->env.height, d, &x, &y);
    const float *L = o->env.rgb + 3 * ((size_t)y * o->env.width + x);
    for (int c = 0; c < 3; c++) acc[c] += L[c];
}

/* Up to 8 shadow rays from one shading point with their weights L̄·ρ·cos·J/(R·s)² per channel,
 * traced together with rtcOccluded8 (one origin, neighbouring directions: coherent). */
typedef struct obs_packet {
    struct RTCRay8 ray;  /* origins set once per shading point */
    double w[8][3];      /* the weight of each lane */
    int n;               /* lanes filled */
} obs_packet;

/* Traces the filled lanes of pk, adds the weights of the unblocked ones to sum, empties pk. */
static void obs_flush(const tw_observe *o, obs_packet *pk, double sum[3],
                      struct RTCIntersectContext *ctx)
{
    int valid[8];
    for (int k = 0; k < 8; k++) {
        valid[k] = k < pk->n ? -1 : 0;
        pk->ray.tnear[k] = 0.0f;
        pk->ray.tfar[k] = INFINITY;
    }
    rtcOccluded8(valid, o->scene, ctx, &pk->ray);
    for (int k = 0; k < pk->n; k++)
        if (pk->ray.tfar[k] >= 0.0f)
            for (int c = 0; c < 3; c++) sum[c] += pk->w[k][c];
    pk->n = 0;
}

/* Adds the reflected radiance at the hit (triangle tri, barycentrics u, v of vertices 1 and
 * 2) of the ray org + t·d to acc, with the quadrature of observe_internal.h drawing its cell
 * jitter from *st; returns the visibility rays traced.  The lanes of a packet are summed in
 * cell order, so the result does not depend on how they are traced. */
static uint64_t obs_shade(const tw_observe *o, const float org[3], const double d[3], float t,
                          unsigned tri, float u, float v, uint64_t *st, double acc[3])
{
    const tw_mesh *m = o->mesh;
    const uint32_t *ix = m->triangles + 3 * (size_t)tri;
    double n[3] = {0, 0, 0}, p[3], wo[3] = {-d[0], -d[1], -d[2]};
    double w[3] = {1.0 - u - v, u, v};
    for (int k = 0; k < 3; k++)
        for (int a = 0; a < 3; a++) n[a] += w[k] * m->normals[3 * (size_t)ix[k] + a];
    if (obs_normalize(n) == 0) return 0;
    for (int a = 0; a < 3; a++) p[a] = org[a] + (double)t * d[a];
    obs_packet pk;
    memset(&pk, 0, sizeof pk);
    for (int k = 0; k < 8; k++) {
        pk.ray.org_x[k] = (float)(p[0] + o->s.ray_offset * n[0]);
        pk.ray.org_y[k] = (float)(p[1] + o->s.ray_offset * n[1]);
        pk.ray.org_z[k] = (float)(p[2] + o->s.ray_offset * n[2]);
        pk.ray.mask[k] = 0xFFFFFFFFu;
    }
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    ctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    unsigned R = 1u << o->dom.level;
    double inv = 1.0 / R, cell_w = inv * inv, sum[3] = {0, 0, 0};
    uint64_t rays = 0;
    for (size_t c = 0; c < o->cells; c++) {
        unsigned face = (unsigned)(c / ((size_t)R * R)), row = (unsigned)(c / R % R),
                 col = (unsigned)(c % R), sub = o->cell_sub[c];
        const double *L = o->cell_rgb + 3 * c; /* a black average: black everywhere (L ≥ 0) */
        if (L[0] == 0.0 && L[1] == 0.0 && L[2] == 0.0) continue;
        double h = inv / sub, wsub = cell_w / ((double)sub * sub);
        for (unsigned i = 0; i < sub; i++)
            for (unsigned j = 0; j < sub; j++) {
                double uu = col * inv + (j + tw_bake_unit(st)) * h;
                double vv = row * inv + (i + tw_bake_unit(st)) * h, dir[3];
                tw_domain_to_dir(&o->dom, face, uu, vv, dir);
                double cs = n[0] * dir[0] + n[1] * dir[1] + n[2] * dir[2];
                if (cs <= 0.0) continue;
                double f = tw_brdf_eval(&o->s.brdf, n, wo, dir) * cs *
                           tw_domain_jacobian(&o->dom, face, uu, vv) * wsub;
                const double *Ls = o->strat_rgb + 3 * (o->strat_at[c] + (size_t)i * sub + j);
                if (f == 0.0 || (Ls[0] == 0.0 && Ls[1] == 0.0 && Ls[2] == 0.0)) continue;
                int k = pk.n++;
                pk.ray.dir_x[k] = (float)dir[0];
                pk.ray.dir_y[k] = (float)dir[1];
                pk.ray.dir_z[k] = (float)dir[2];
                for (int ch = 0; ch < 3; ch++) pk.w[k][ch] = Ls[ch] * f;
                rays++;
                if (pk.n == 8) obs_flush(o, &pk, sum, &ctx);
            }
    }
    if (pk.n) obs_flush(o, &pk, sum, &ctx);
    for (int k = 0; k < 3; k++) acc[k] += sum[k];
    return rays;
}

/* Renders pixel (x, y) of view `index` through frame c into rgb/alpha; adds to the counts. */
static void obs_pixel(const tw_observe *o, const obs_frame *c, unsigned index, unsigned x,
                      unsigned y, float *rgb, float *alpha, uint64_t *hits, uint64_t *rays)
{
    unsigned W = o->s.width, H = o->s.height, k = (unsigned)floor(sqrt((double)o->s.spp) + 0.5);
    uint64_t pix = (uint64_t)y * W + x;
    uint64_t st = o->s.seed ^ (0xD1B54A32D192ED03ull * (pix + 1)) ^
                  (0x8CB92BA72F3D8DD7ull * ((uint64_t)index + 1));
    tw_bake_rand(&st);
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    double acc[3] = {0, 0, 0};
    unsigned hit_count = 0;
    float org[3] = {(float)c->eye[0], (float)c->eye[1], (float)c->eye[2]};
    for (unsigned i = 0; i < k; i++)
        for (unsigned j = 0; j < k; j++) {
            double px = x + (j + tw_bake_unit(&st)) / k;
            double py = y + (i + tw_bake_unit(&st)) / k, d[3];
            obs_frame_dir(c, W, H, px, py, d);
            struct RTCRayHit rh;
            memset(&rh, 0, sizeof rh);
            rh.ray.org_x = org[0], rh.ray.org_y = org[1], rh.ray.org_z = org[2];
            rh.ray.dir_x = (float)d[0], rh.ray.dir_y = (float)d[1], rh.ray.dir_z = (float)d[2];
            rh.ray.tnear = 0.0f;
            rh.ray.tfar = INFINITY;
            rh.ray.mask = 0xFFFFFFFFu;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
            rtcIntersect1(o->scene, &ctx, &rh);
            if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) {
                obs_background(o, d, acc);
                continue;
            }
            hit_count++;
            *rays += obs_shade(o, org, d, rh.ray.tfar, rh.hit.primID, rh.hit.u, rh.hit.v, &st,
                               acc);
        }
    for (int a = 0; a < 3; a++) rgb[3 * pix + a] = (float)(acc[a] / o->s.spp);
    if (alpha) alpha[pix] = (float)hit_count / o->s.spp;
    *hits += hit_count;
}

tw_result tw_observe_render(const tw_observe *o, const tw_scene_view *v, unsigned index,
                            unsigned threads, int quiet, float *rgb, float *alpha,
                            tw_observe_stats *stats, tw_error *err)
{
    obs_frame c;
    if (obs_frame_init(v, o->s.width, o->s.height, &c))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "observe: view %u: degenerate camera "
                            "(eye = target, up zero or parallel, fov %g, or not finite)", index,
                            v->fov_deg);
    double t0 = tw_now_seconds();
    unsigned W = o->s.width, H = o->s.height;
    uint64_t hits = 0, rays = 0, rows_done = 0;
    tw_progress prog;
    tw_progress_start(&prog, "observe", H, quiet);
    int nt = (int)(threads ? threads : (unsigned)omp_get_num_procs());
#pragma omp parallel num_threads(nt) reduction(+ : hits, rays)
    {
        _MM_SET_FLUSH_ZERO_MODE(_MM_FLUSH_ZERO_ON);
        _MM_SET_DENORMALS_ZERO_MODE(_MM_DENORMALS_ZERO_ON);
#pragma omp for schedule(dynamic, 1)
        for (unsigned y = 0; y < H; y++) {
            for (unsigned x = 0; x < W; x++) obs_pixel(o, &c, index, x, y, rgb, alpha, &hits, &rays);
            uint64_t d;
#pragma omp atomic capture
            d = ++rows_done;
            if (omp_get_thread_num() == 0) tw_progress_update(&prog, d);
        }
    }
    tw_progress_finish(&prog);
    if (stats)
        *stats = (tw_observe_stats){.samples = (uint64_t)W * H * o->s.spp, .hits = hits,
                                    .shadow_rays = rays, .seconds = tw_now_seconds() - t0};
    return TW_OK;
}
