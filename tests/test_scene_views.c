/* test_scene_views.c — scenes with several views (include/triwave/scene.h, format/scene/,
 * precompute/scene/bake.c, twgen scene --camera/--cameras).
 *
 * The references are independent of the multi-view code: one-view bakes of each camera
 * (the code path files had before views existed), a scene file written by main's twgen before
 * this change (tests/data/golden/scene_v1_0.tws, see scene_v1_0.txt), and the camera values
 * typed on its command line. */
#include <fcntl.h>
#include <unistd.h>

#include "format/scene/scene_internal.h"
#include "harness.h"
#include "io/mesh.h"
#include "precompute/cli/commands_internal.h"
#include "precompute/scene/bake_internal.h"
#include "triwave/container.h"
#include "triwave/scene.h"

#define GOLDEN "tests/data/golden/scene_v1_0.tws"
#define GOLDEN_MESH "tests/data/golden/scene_v1_0_mesh.obj"

static char tmp_dir[128];

/* Returns a path in the test's temporary directory (static buffer, one of 8 in rotation). */
static const char *tmp_path(const char *name)
{
    static char buf[8][256];
    static int at;
    char *p = buf[at++ % 8];
    snprintf(p, 256, "%s/%s", tmp_dir, name);
    return p;
}

/* The three cameras of the tests: above and in front, from the side with its own fov, and
 * from below the ground plane (every ground vertex sees ω_o below its horizon: ρ̃ = 0). */
static const tw_scene_view test_views[3] = {
    {{0.4, 1.5, 2.5}, {0, 0.3, 0}, {0, 1, 0}, 40},
    {{-2.0, 1.0, 0.5}, {0, 0.3, 0}, {0, 1, 0}, 60},
    {{0.3, -1.5, 0.2}, {0, 0, 0}, {0, 0, -1}, 30},
};

/* Bake settings for the golden mesh: small, several chunks, reference visibility on. */
static tw_scene_info test_settings(const tw_scene_view *camera)
{
    tw_scene_info s;
    tw_scene_info_defaults(&s);
    s.domain.level = 2;
    s.reference_level = 3;
    strcpy(s.family_v, "haar");
    strcpy(s.family_rho, "db2");
    tw_error e;
    if (tw_brdf_parse("ggx:0.3", NULL, &s.brdf, &e) != TW_OK) printf("bad brdf\n");
    s.keep[0] = (tw_keep_policy){TW_KEEP_COUNT, 20, 0};
    s.keep[1] = (tw_keep_policy){TW_KEEP_ENERGY, 0, 0.995};
    s.rays_per_texel = 4;
    s.brdf_samples = 2;
    s.chunk_vertices = 4;
    s.seed = 5;
    memcpy(s.eye, camera->eye, sizeof s.eye);
    memcpy(s.target, camera->target, sizeof s.target);
    memcpy(s.up, camera->up, sizeof s.up);
    s.fov_deg = camera->fov_deg;
    return s;
}

/* Bakes mesh m to path with the views (count 0: the settings' single camera, without
 * tw_bake_set_views, as before views existed); returns TW_OK or the error. */
static tw_result bake_to(const tw_mesh *m, const tw_scene_view *views, uint32_t count,
                         const char *path, tw_bake_stats *st)
{
    tw_scene_info s = test_settings(count ? &views[0] : &test_views[0]);
    tw_bake *b;
    tw_error e;
    tw_result r = tw_bake_create(m, &s, &b, &e);
    if (r == TW_OK && count) r = tw_bake_set_views(b, views, count, &e);
    if (r == TW_OK) r = tw_bake_run(b, path, 2, 1, st, &e);
    if (r != TW_OK) printf("bake %s: %s\n", path, e.message);
    tw_bake_destroy(b);
    return r;
}

/* Returns 1 when two loaded chunks hold the same rows, indices and values bit for bit. */
static int coeffs_equal(const tw_scene_coeffs *a, const tw_scene_coeffs *b)
{
    if (a->first_vertex != b->first_vertex || a->vertex_count != b->vertex_count) return 0;
    uint64_t n = a->offsets[a->vertex_count];
    return !memcmp(a->offsets, b->offsets, 8 * ((size_t)a->vertex_count + 1)) &&
           !memcmp(a->index, b->index, 4 * n) && !memcmp(a->value, b->value, 4 * n);
}

/* Returns 1 when view `va` of scene a and view `vb` of scene b hold identical ρ̃ (every chunk)
 * and kept energies. */
static int rho_equal(tw_scene *a, uint32_t va, tw_scene *b, uint32_t vb)
{
    tw_error e;
    uint64_t chunks = tw_scene_chunk_count(a);
    if (chunks != tw_scene_chunk_count(b)) return 0;
    int ok = 1;
    for (uint64_t c = 0; c < chunks && ok; c++) {
        tw_scene_coeffs x, y;
        if (tw_scene_load_rho(a, va, c, &x, &e) || tw_scene_load_rho(b, vb, c, &y, &e)) {
            printf("load rho: %s\n", e.message);
            return 0;
        }
        ok = coeffs_equal(&x, &y);
        tw_scene_coeffs_free(&x);
        tw_scene_coeffs_free(&y);
    }
    tw_scene_info in;
    in.size = sizeof in;
    tw_scene_get_info(a, &in);
    return ok && !memcmp(tw_scene_kept_energy_rho(a, va), tw_scene_kept_energy_rho(b, vb),
                         4 * in.vertex_count);
}

/* Returns 1 when scenes a and b hold identical V (every chunk), kept V energies and
 * reference visibility. */
static int v_equal(tw_scene *a, tw_scene *b)
{
    tw_error e;
    uint64_t chunks = tw_scene_chunk_count(a);
    int ok = chunks == tw_scene_chunk_count(b);
    for (uint64_t c = 0; c < chunks && ok; c++) {
        tw_scene_coeffs x, y;
        tw_scene_reference rx, ry;
        if (tw_scene_load_coeffs(a, TW_SCENE_V, c, &x, &e) ||
            tw_scene_load_coeffs(b, TW_SCENE_V, c, &y, &e) ||
            tw_scene_load_reference(a, c, &rx, &e) || tw_scene_load_reference(b, c, &ry, &e)) {
            printf("load V: %s\n", e.message);
            return 0;
        }
        ok = coeffs_equal(&x, &y) && rx.texel_count == ry.texel_count &&
             !memcmp(rx.escaped, ry.escaped, rx.texel_count * rx.vertex_count);
        tw_scene_coeffs_free(&x);
        tw_scene_coeffs_free(&y);
        tw_scene_reference_free(&rx);
        tw_scene_reference_free(&ry);
    }
    tw_scene_info in;
    in.size = sizeof in;
    tw_scene_get_info(a, &in);
    return ok && !memcmp(tw_scene_kept_energy(a, TW_SCENE_V), tw_scene_kept_energy(b, TW_SCENE_V),
                         4 * in.vertex_count);
}

/* Returns the ρ̃ coefficients stored for view `view` of s, summed over its chunks. */
static uint64_t rho_nnz(tw_scene *s, uint32_t view)
{
    uint64_t total = 0;
    tw_error e;
    for (uint64_t c = 0; c < tw_scene_chunk_count(s); c++) {
        tw_scene_coeffs x;
        if (tw_scene_load_rho(s, view, c, &x, &e) != TW_OK) return UINT64_MAX;
        total += x.offsets[x.vertex_count];
        tw_scene_coeffs_free(&x);
    }
    return total;
}

/* Returns 1 when two views are equal field by field. */
static int view_same(const tw_scene_view *a, const tw_scene_view *b)
{
    for (int i = 0; i < 3; i++)
        if (a->eye[i] != b->eye[i] || a->target[i] != b->target[i] || a->up[i] != b->up[i]) return 0;
    return a->fov_deg == b->fov_deg;
}

/* ---- multi-view bakes against one-view bakes ----------------------------------------- */

/* A 3-view and a 2-view bake (views 2 and 0, in that order): view k's ρ̃ is bit-identical to
 * a one-view bake with that camera, V and the reference are identical in every file, the rays
 * are traced once per vertex, and the per-view cost adds up. */
static void test_multi_vs_single(void)
{
    tw_mesh m;
    tw_error e;
    if (tw_mesh_load(GOLDEN_MESH, &m, &e) != TW_OK) {
        CHECK(0, "load mesh: %s", e.message);
        return;
    }
    tw_bake_stats *st = calloc(6, sizeof *st);
    const char *single[3] = {tmp_path("single0.tws"), tmp_path("single1.tws"), tmp_path("single2.tws")};
    const char *three = tmp_path("three.tws"), *two = tmp_path("two.tws");
    tw_scene_view pair[2] = {test_views[2], test_views[0]};
    int ok = 1;
    for (int k = 0; k < 3; k++) {
        tw_scene_info s = test_settings(&test_views[k]);
        tw_bake *b;
        tw_result r = tw_bake_create(&m, &s, &b, &e);
        if (r == TW_OK) r = tw_bake_run(b, single[k], 1, 1, &st[k], &e);
        if (r != TW_OK) ok = 0, printf("single %d: %s\n", k, e.message);
        tw_bake_destroy(b);
    }
    ok = ok && bake_to(&m, test_views, 3, three, &st[3]) == TW_OK &&
         bake_to(&m, pair, 2, two, &st[4]) == TW_OK;
    CHECK(ok, "bakes ran");
    if (!ok) goto out;
    tw_scene *s1[3] = {NULL, NULL, NULL}, *s3 = NULL, *s2 = NULL;
    for (int k = 0; k < 3; k++) ok = ok && tw_scene_open(single[k], &s1[k], &e) == TW_OK;
    ok = ok && tw_scene_open(three, &s3, &e) == TW_OK && tw_scene_open(two, &s2, &e) == TW_OK;
    CHECK(ok, "open baked files: %s", ok ? "" : e.message);
    if (ok) {
        CHECK(tw_scene_view_count(s3) == 3 && tw_scene_view_count(s2) == 2 &&
                  tw_scene_view_count(s1[1]) == 1, "view counts 3, 2, 1: %u %u %u",
              tw_scene_view_count(s3), tw_scene_view_count(s2), tw_scene_view_count(s1[1]));
        int views_ok = 1;
        for (uint32_t k = 0; k < 3; k++) {
            tw_scene_view v;
            if (tw_scene_get_view(s3, k, &v, &e) != TW_OK || !view_same(&v, &test_views[k]))
                views_ok = 0;
        }
        tw_scene_info in;
        in.size = sizeof in;
        tw_scene_get_info(s2, &in);
        CHECK(views_ok && in.view_count == 2 && in.eye[1] == test_views[2].eye[1] &&
                  in.up[2] == -1 && in.fov_deg == 30,
              "cameras round trip; info's camera is view 0");
        for (int k = 0; k < 3; k++)
            CHECK(rho_equal(s3, (uint32_t)k, s1[k], 0), "3-view bake: rho of view %d = one-view "
                  "bake with that camera, bit for bit", k);
        CHECK(rho_equal(s2, 0, s1[2], 0) && rho_equal(s2, 1, s1[0], 0),
              "2-view bake (cameras 2, 0): rho of its views 0, 1 = one-view bakes 2, 0");
        CHECK(!rho_equal(s3, 0, s3, 1) && !rho_equal(s3, 1, s3, 2),
              "the views' rho differ from each other (the comparison can fail)");
        CHECK(v_equal(s3, s1[0]) && v_equal(s3, s1[2]) && v_equal(s2, s1[1]),
              "V, its kept energies and the reference are identical in every file");
        tw_scene_coeffs a, b;
        int same0 = 1;
        for (uint64_t c = 0; c < tw_scene_chunk_count(s3); c++) {
            if (tw_scene_load_rho(s3, 0, c, &a, &e) || tw_scene_load_coeffs(s3, TW_SCENE_RHO, c, &b, &e)) {
                same0 = 0;
                break;
            }
            same0 = same0 && coeffs_equal(&a, &b);
            tw_scene_coeffs_free(&a);
            tw_scene_coeffs_free(&b);
        }
        CHECK(same0 && tw_scene_kept_energy_rho(s3, 0) == tw_scene_kept_energy(s3, TW_SCENE_RHO),
              "view 0 = tw_scene_load_coeffs(RHO) and tw_scene_kept_energy(RHO)");
        /* The view below the ground: every ground vertex (normal +Y) stores no ρ̃. */
        tw_scene_coeffs g;
        if (tw_scene_load_rho(s3, 2, 0, &g, &e) == TW_OK) {
            CHECK(g.offsets[4] == 0, "camera below the ground: ground vertices 0..3 have no rho "
                  "(%llu coefficients)", (unsigned long long)g.offsets[4]);
            tw_scene_coeffs_free(&g);
        }
        /* Cost: rays traced once (same count as one view), per-view nnz as stored. */
        CHECK(st[3].rays_cast == st[0].rays_cast && st[4].rays_cast == st[0].rays_cast &&
                  st[3].rays_escaped == st[0].rays_escaped,
              "V traced once per vertex: %llu rays with 3 views, %llu with one",
              (unsigned long long)st[3].rays_cast, (unsigned long long)st[0].rays_cast);
        int cost_ok = st[3].view_count == 3;
        uint64_t sum = 0;
        for (uint32_t k = 0; k < 3 && cost_ok; k++) {
            uint64_t n = rho_nnz(s3, k);
            sum += n;
            cost_ok = st[3].view[k].nnz == n && st[3].view[k].nnz == st[k].nnz[1] &&
                      st[3].view[k].kept_energy_min == st[k].kept_energy_min[1] &&
                      st[3].view[k].kept_energy_mean == st[k].kept_energy_mean[1] &&
                      st[3].view[k].seconds >= 0;
        }
        CHECK(cost_ok && st[3].nnz[1] == sum && st[3].nnz[0] == st[0].nnz[0],
              "per-view cost: nnz and kept energy of each view = its one-view bake; totals add up");
        in.size = sizeof in;
        tw_scene_get_info(s3, &in);
        CHECK(in.nnz[1] == rho_nnz(s3, 0), "info.nnz[1] counts view 0 (as in one-view files)");
    }
    for (int k = 0; k < 3; k++) tw_scene_release(s1[k]);
    tw_scene_release(s2);
    tw_scene_release(s3);
out:
    free(st);
    tw_mesh_free(&m);
}

/* ---- files written before views existed ------------------------------------------------ */

/* The golden file of main's twgen reads as one view whose camera is the one on its command
 * line, and its V and ρ̃ are what today's bake computes for that camera (dense projections,
 * compared with the float32 storage and a few libm ulps of slack: 1e-5 relative). */
static void test_old_file(void)
{
    tw_scene *s;
    tw_error e;
    if (tw_scene_open(GOLDEN, &s, &e) != TW_OK) {
        CHECK(0, "open golden: %s", e.message);
        return;
    }
    tw_scene_info in;
    in.size = sizeof in;
    in.view_count = 99;
    tw_scene_get_info(s, &in);
    tw_scene_view v, want = {{0.4, 1.5, 2.5}, {0, 0.3, 0}, {0, 1, 0}, 40};
    CHECK(tw_scene_view_count(s) == 1 && in.view_count == 1, "old file: one view");
    CHECK(tw_scene_get_view(s, 0, &v, &e) == TW_OK && view_same(&v, &want),
          "old file: view 0 = --camera 0.4,1.5,2.5:0,0.3,0:0,1,0:40");
    CHECK(tw_scene_get_view(s, 1, &v, &e) == TW_ERR_RANGE && strstr(e.message, "view 1 of 1"),
          "old file: view 1 refused: %s", e.message);
    CHECK(tw_scene_kept_energy_rho(s, 0) == tw_scene_kept_energy(s, TW_SCENE_RHO) &&
              tw_scene_kept_energy_rho(s, 1) == NULL, "old file: kept energies of view 0 only");
    /* An old reader's size (everything before view_count) is accepted and not overrun. */
    unsigned char buf[sizeof(tw_scene_info) + 8];
    memset(buf, 0xAB, sizeof buf);
    tw_scene_info *old = (tw_scene_info *)(void *)buf;
    old->size = offsetof(tw_scene_info, view_count);
    CHECK(tw_scene_get_info(s, old) == TW_OK && buf[offsetof(tw_scene_info, view_count)] == 0xAB &&
              old->vertex_count == 9, "get_info with the size of the fields before view_count");
    tw_mesh m;
    tw_bake *b = NULL;
    if (tw_mesh_load(GOLDEN_MESH, &m, &e) != TW_OK) {
        CHECK(0, "load mesh: %s", e.message);
        tw_scene_release(s);
        return;
    }
    tw_result r = tw_bake_create(&m, &in, &b, &e);
    CHECK(r == TW_OK && tw_bake_info(b)->ray_offset == in.ray_offset &&
              tw_bake_info(b)->rays_per_texel == in.rays_per_texel, "bake with the golden's info");
    uint64_t texels = 6 * 16;
    double *dv = malloc(texels * 8), *dr = malloc(texels * 8);
    int ok = r == TW_OK, same = 1;
    double worst = 0;
    for (uint64_t c = 0; ok && c < tw_scene_chunk_count(s); c++) {
        tw_scene_coeffs cv, cr, c0;
        if (tw_scene_load_coeffs(s, TW_SCENE_V, c, &cv, &e) || tw_scene_load_rho(s, 0, c, &cr, &e) ||
            tw_scene_load_coeffs(s, TW_SCENE_RHO, c, &c0, &e)) {
            ok = 0;
            break;
        }
        same = same && coeffs_equal(&cr, &c0);
        for (uint32_t i = 0; i < cv.vertex_count; i++) {
            uint32_t vx = (uint32_t)cv.first_vertex + i;
            tw_bake_vertex_dense(b, vx, NULL, NULL, NULL, dv, dr, NULL, &e);
            const tw_scene_coeffs *cs[2] = {&cv, &cr};
            const double *dense[2] = {dv, dr};
            for (int k = 0; k < 2; k++)
                for (uint64_t q = cs[k]->offsets[i]; q < cs[k]->offsets[i + 1]; q++) {
                    double ref = dense[k][cs[k]->index[q]];
                    double d = fabs(cs[k]->value[q] - ref) / (fabs(ref) > 1 ? fabs(ref) : 1);
                    if (d > worst) worst = d;
                }
        }
        tw_scene_coeffs_free(&cv);
        tw_scene_coeffs_free(&cr);
        tw_scene_coeffs_free(&c0);
    }
    printf("old file: worst relative difference to today's dense bake %.3g\n", worst);
    CHECK(ok && same, "old file: load_rho(0) = load_coeffs(RHO) for every chunk: %s",
          ok ? "" : e.message);
    CHECK(ok && worst <= 1e-5, "old file: stored V and rho = today's dense bake of its camera "
          "(worst relative difference %.3g)", worst);
    tw_scene_coeffs x;
    CHECK(tw_scene_load_rho(s, 1, 0, &x, &e) == TW_ERR_RANGE, "old file: rho of view 1 refused");
    free(dv);
    free(dr);
    tw_bake_destroy(b);
    tw_mesh_free(&m);
    tw_scene_release(s);
}

/* ---- only the views asked for are decompressed ---------------------------------------- */

/* Loading chunk 1 of view 2 decodes exactly its three blocks (the container's own decoded
 * sizes of (slot 3, chunk 1)), nothing of the other views. */
static void test_lazy_views(void)
{
    const char *path = tmp_path("three.tws");
    tw_scene *s;
    tw_container *c;
    tw_error e;
    if (tw_scene_open(path, &s, &e) != TW_OK || tw_container_open(path, NULL, &c, &e) != TW_OK) {
        CHECK(0, "open three.tws: %s", e.message);
        return;
    }
    uint64_t want = 0;
    static const uint16_t kinds[3] = {SCENE_BLK_OFFSETS, SCENE_BLK_INDEX, SCENE_BLK_VALUE};
    for (int b = 0; b < 3; b++) {
        size_t idx;
        tw_container_block_info bi;
        if (tw_container_find(c, kinds[b], SCENE_SLOT_KEY(3, 1), &idx) == TW_OK &&
            tw_container_block_info_at(c, idx, &bi) == TW_OK)
            want += bi.decoded_size;
    }
    uint64_t before = tw_scene_bytes_decompressed(s);
    tw_scene_coeffs x;
    tw_result r = tw_scene_load_rho(s, 2, 1, &x, &e);
    uint64_t got = tw_scene_bytes_decompressed(s) - before;
    CHECK(r == TW_OK && want > 0 && got == want, "load_rho(view 2, chunk 1) decodes %llu bytes, "
          "its blocks hold %llu", (unsigned long long)got, (unsigned long long)want);
    tw_scene_coeffs_free(&x);
    tw_container_release(c);
    tw_scene_release(s);
}

/* ---- reader errors --------------------------------------------------------------------- */

/* Bad view and chunk numbers are TW_ERR_RANGE with a message naming the number and the count;
 * a writer refuses bad views and the wrong chunk call. */
static void test_reader_errors(void)
{
    tw_scene *s;
    tw_error e;
    if (tw_scene_open(tmp_path("three.tws"), &s, &e) != TW_OK) {
        CHECK(0, "open three.tws: %s", e.message);
        return;
    }
    tw_scene_view v;
    tw_scene_coeffs c;
    CHECK(tw_scene_get_view(s, 3, &v, &e) == TW_ERR_RANGE && strstr(e.message, "view 3 of 3"),
          "get_view(3) of 3: %s", e.message);
    CHECK(tw_scene_get_view(s, UINT32_MAX, &v, &e) == TW_ERR_RANGE, "get_view(UINT32_MAX)");
    CHECK(tw_scene_load_rho(s, 3, 0, &c, &e) == TW_ERR_RANGE && strstr(e.message, "view 3 of 3") &&
              c.offsets == NULL, "load_rho(view 3): %s", e.message);
    uint64_t chunks = tw_scene_chunk_count(s);
    CHECK(tw_scene_load_rho(s, 2, chunks, &c, &e) == TW_ERR_RANGE && strstr(e.message, "chunk 3 of 3"),
          "load_rho(chunk %llu): %s", (unsigned long long)chunks, e.message);
    CHECK(tw_scene_kept_energy_rho(s, 3) == NULL && tw_scene_kept_energy_rho(s, 2) != NULL,
          "kept_energy_rho: NULL for view 3");
    tw_scene_release(s);

    float pos[9] = {0, 0, 0, 1, 0, 0, 0, 1, 0}, nrm[9] = {0, 0, 1, 0, 0, 1, 0, 0, 1};
    uint32_t tri[3] = {0, 1, 2};
    tw_scene_info in;
    tw_scene_info_defaults(&in);
    in.vertex_count = 3;
    in.triangle_count = 1;
    in.domain.level = 1;
    tw_scene_view vs[2] = {test_views[0], test_views[1]};
    tw_scene_writer *w = NULL;
    const char *p = tmp_path("writer.tws");
    CHECK(tw_scene_writer_create_views(p, &in, vs, 0, pos, nrm, tri, 1, &w, &e) ==
              TW_ERR_INVALID_ARGUMENT && !w, "writer: 0 views refused: %s", e.message);
    CHECK(tw_scene_writer_create_views(p, &in, vs, TW_SCENE_MAX_VIEWS + 1, pos, nrm, tri, 1, &w,
                                       &e) == TW_ERR_INVALID_ARGUMENT, "writer: 257 views refused");
    vs[1].eye[0] = INFINITY;
    CHECK(tw_scene_writer_create_views(p, &in, vs, 2, pos, nrm, tri, 1, &w, &e) ==
              TW_ERR_INVALID_ARGUMENT && strstr(e.message, "view 1"),
          "writer: infinite eye refused: %s", e.message);
    vs[1] = test_views[1];
    vs[1].fov_deg = 180;
    CHECK(tw_scene_writer_create_views(p, &in, vs, 2, pos, nrm, tri, 1, &w, &e) ==
              TW_ERR_INVALID_ARGUMENT, "writer: fov 180 refused");
    vs[1] = test_views[1];
    CHECK(tw_scene_writer_create_views(p, &in, vs, 2, pos, nrm, tri, 1, &w, &e) == TW_OK,
          "writer of 2 views: %s", e.message);
    uint64_t off[4] = {0, 1, 1, 2};
    uint32_t ix[2] = {3, 7};
    float vx[2] = {0.5f, -0.25f}, kp[3] = {1, 1, 1};
    tw_scene_coeffs cv = {0, 3, off, ix, vx, NULL}, cr[2] = {cv, cv};
    const float *kr[2] = {kp, kp};
    CHECK(tw_scene_writer_add_chunk(w, &cv, &cv, kp, kp, NULL, &e) == TW_ERR_INVALID_ARGUMENT,
          "add_chunk on a 2-view writer refused: %s", e.message);
    cr[1].first_vertex = 1;
    CHECK(tw_scene_writer_add_chunk_views(w, &cv, cr, kp, kr, NULL, &e) == TW_ERR_INVALID_ARGUMENT &&
              strstr(e.message, "chunk 0"), "misplaced rho of view 1 refused: %s", e.message);
    cr[1].first_vertex = 0;
    ix[1] = 24;
    CHECK(tw_scene_writer_add_chunk_views(w, &cv, cr, kp, kr, NULL, &e) == TW_ERR_INVALID_ARGUMENT,
          "index 24 of a 24-function basis refused");
    ix[1] = 7;
    CHECK(tw_scene_writer_add_chunk_views(w, &cv, cr, kp, kr, NULL, &e) == TW_OK &&
              tw_scene_writer_finish(w, &e) == TW_OK, "2-view chunk written: %s", e.message);
    tw_scene_writer_destroy(w);
    if (tw_scene_open(p, &s, &e) == TW_OK) {
        CHECK(tw_scene_view_count(s) == 2 && rho_nnz(s, 1) == 2, "hand-written 2-view file reads");
        tw_scene_release(s);
    } else {
        CHECK(0, "open hand-written file: %s", e.message);
    }
}

/* ---- corrupt view metadata --------------------------------------------------------------- */

/* One edit of a scene file for rewrite(). */
typedef struct scene_edit {
    const char *drop_key;     /* metadata key left out, or NULL */
    const char *i64_key;      /* metadata key given value i64 (added if absent), or NULL */
    int64_t i64;
    const char *f64s_key;     /* f64 array metadata key given f64s[0..nf64), or NULL */
    const double *f64s;
    size_t nf64;
    uint16_t drop_kind;       /* block (drop_kind, drop_block) left out; kind 0: none */
    uint64_t drop_block;
} scene_edit;

/* Copies the container src to dst with one edit; returns 0 or -1. */
static int rewrite(const char *src, const char *dst, const scene_edit *ed)
{
    tw_container *c;
    tw_container_writer *w;
    tw_error e;
    if (tw_container_open(src, NULL, &c, &e) != TW_OK) return -1;
    tw_container_write_options opt = {.size = sizeof opt, .file_kind = tw_container_file_kind(c)};
    if (tw_container_writer_create(dst, &opt, &w, &e) != TW_OK) {
        tw_container_release(c);
        return -1;
    }
    tw_result r = TW_OK;
    for (size_t i = 0; r == TW_OK && i < tw_container_block_count(c); i++) {
        tw_container_block_info b;
        const void *data;
        void *own;
        tw_container_block_info_at(c, i, &b);
        if (ed->drop_kind && b.kind == ed->drop_kind && b.key == ed->drop_block) continue;
        r = tw_container_block_load(c, i, &data, &own, &e);
        if (r == TW_OK)
            r = tw_container_writer_add_block(w, b.kind, b.key, b.elem, b.count, data,
                                              TW_HINT_NONE, &e);
        free(own);
    }
    int set_i64 = 0;
    for (size_t i = 0; r == TW_OK && i < tw_container_meta_count(c); i++) {
        tw_meta_entry m;
        tw_container_meta_at(c, i, &m);
        if (ed->drop_key && !strcmp(m.key, ed->drop_key)) continue;
        if (ed->i64_key && !strcmp(m.key, ed->i64_key)) {
            r = tw_container_writer_set_i64(w, m.key, ed->i64, &e);
            set_i64 = 1;
        } else if (ed->f64s_key && !strcmp(m.key, ed->f64s_key)) {
            r = tw_container_writer_set_f64_array(w, m.key, ed->f64s, ed->nf64, &e);
        } else if (m.type == TW_META_STRING) {
            r = tw_container_writer_set_string(w, m.key, m.value, &e);
        } else if (m.type == TW_META_I64) {
            int64_t v;
            memcpy(&v, m.value, 8);
            r = tw_container_writer_set_i64(w, m.key, v, &e);
        } else if (m.type == TW_META_F64) {
            double v;
            memcpy(&v, m.value, 8);
            r = tw_container_writer_set_f64(w, m.key, v, &e);
        } else if (m.type == TW_META_F64_ARRAY) {
            r = tw_container_writer_set_f64_array(w, m.key, m.value, m.n, &e);
        } else {
            r = tw_container_writer_set_bytes(w, m.key, m.value, m.n, &e);
        }
    }
    if (r == TW_OK && ed->i64_key && !set_i64) r = tw_container_writer_set_i64(w, ed->i64_key, ed->i64, &e);
    if (r == TW_OK) r = tw_container_writer_finish(w, &e);
    if (r != TW_OK) printf("rewrite: %s\n", e.message);
    tw_container_writer_destroy(w);
    tw_container_release(c);
    return r == TW_OK ? 0 : -1;
}

/* Returns the result of opening path; the message goes to msg (cap bytes). */
static tw_result open_result(const char *path, char *msg, size_t cap)
{
    tw_scene *s = NULL;
    tw_error e;
    memset(&e, 0, sizeof e);
    tw_result r = tw_scene_open(path, &s, &e);
    snprintf(msg, cap, "%s", e.message);
    tw_scene_release(s);
    return r;
}

/* Each corruption of the view metadata or of one view's blocks is refused with
 * TW_ERR_CORRUPT naming the field; without scene.format_minor the views beyond 0 are
 * invisible (what a reader of minor 0 sees). */
static void test_corrupt_views(void)
{
    const char *src = tmp_path("three.tws"), *dst = tmp_path("corrupt.tws");
    double views[30], bad[30];
    for (int k = 0; k < 3; k++) {
        const tw_scene_view *v = &test_views[k];
        for (int i = 0; i < 3; i++) {
            views[10 * k + i] = v->eye[i];
            views[10 * k + 3 + i] = v->target[i];
            views[10 * k + 6 + i] = v->up[i];
        }
        views[10 * k + 9] = v->fov_deg;
    }
    char msg[512];
    scene_edit none = {0};
    CHECK(rewrite(src, dst, &none) == 0 && open_result(dst, msg, sizeof msg) == TW_OK,
          "unedited copy opens (the rewrite is sound): %s", msg);
    struct {
        const char *what, *needle;
        scene_edit ed;
    } cases[] = {
        {"view count 0", "scene.view_count", {.i64_key = "scene.view_count", .i64 = 0}},
        {"view count 257", "scene.view_count", {.i64_key = "scene.view_count", .i64 = 257}},
        {"view count 4 with 3 views", "scene.views", {.i64_key = "scene.view_count", .i64 = 4}},
        {"view count missing", "scene.view_count", {.drop_key = "scene.view_count"}},
        {"views missing", "scene.views", {.drop_key = "scene.views"}},
        {"views of 29 values", "scene.views", {.f64s_key = "scene.views", .f64s = views, .nf64 = 29}},
        {"infinite eye of view 1", "view 1", {.f64s_key = "scene.views", .f64s = bad, .nf64 = 30}},
        {"chunk 1 of view 1 missing", "chunk 1 of rho of view 1",
         {.drop_kind = SCENE_BLK_OFFSETS, .drop_block = SCENE_SLOT_KEY(2, 1)}},
        {"values of chunk 2 of view 2 missing", "chunk 2 of rho of view 2",
         {.drop_kind = SCENE_BLK_VALUE, .drop_block = SCENE_SLOT_KEY(3, 2)}},
        {"kept energies of view 2 missing", "0x0204/3",
         {.drop_kind = SCENE_BLK_KEPT, .drop_block = 3}},
        {"negative minor", "scene.format_minor", {.i64_key = "scene.format_minor", .i64 = -1}},
    };
    memcpy(bad, views, sizeof bad);
    bad[10] = INFINITY;
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        unlink(dst);
        if (rewrite(src, dst, &cases[i].ed)) {
            CHECK(0, "%s: rewrite failed", cases[i].what);
            continue;
        }
        tw_result r = open_result(dst, msg, sizeof msg);
        CHECK(r == TW_ERR_CORRUPT && strstr(msg, cases[i].needle), "%s: refused (%d): %s",
              cases[i].what, (int)r, msg);
    }
    /* view 0 must equal scene.camera */
    memcpy(bad, views, sizeof bad);
    bad[9] = 41;
    scene_edit v0 = {.f64s_key = "scene.views", .f64s = bad, .nf64 = 30};
    CHECK(rewrite(src, dst, &v0) == 0 && open_result(dst, msg, sizeof msg) == TW_ERR_CORRUPT &&
              strstr(msg, "scene.camera"), "view 0 differing from scene.camera refused: %s", msg);
    /* A reader of minor 0 sees view 0 only: dropping scene.format_minor shows that view. */
    scene_edit m0 = {.drop_key = "scene.format_minor"};
    tw_scene *s;
    tw_error e;
    if (rewrite(src, dst, &m0) == 0 && tw_scene_open(dst, &s, &e) == TW_OK) {
        tw_scene *full;
        CHECK(tw_scene_view_count(s) == 1, "without scene.format_minor: one view");
        if (tw_scene_open(src, &full, &e) == TW_OK) {
            CHECK(rho_equal(s, 0, full, 0), "... and it is view 0 of the 3-view file");
            tw_scene_release(full);
        }
        tw_scene_release(s);
    } else {
        CHECK(0, "minor-0 copy: %s", e.message);
    }
    /* A newer minor adds keys only: it opens. */
    scene_edit m9 = {.i64_key = "scene.format_minor", .i64 = 9};
    CHECK(rewrite(src, dst, &m9) == 0 && open_result(dst, msg, sizeof msg) == TW_OK,
          "minor 9 opens with the keys of minor 1: %s", msg);
    unlink(dst);
}

/* ---- twgen scene --camera / --cameras ---------------------------------------------------- */

/* Runs twgen scene with args (NULL-terminated), stdout and stderr to files; returns the exit
 * status. */
static int run_scene(const char *const *args, const char *out_path, const char *err_path)
{
    char *argv[64];
    int argc = 0;
    argv[argc++] = (char *)"scene";
    for (; *args && argc < 63; args++) argv[argc++] = (char *)*args;
    argv[argc] = NULL;
    fflush(stdout);
    fflush(stderr);
    int so = dup(1), se = dup(2);
    int fo = open(out_path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    int fe = open(err_path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fo, 1);
    dup2(fe, 2);
    int rc = twgen_cmd_scene(argc, argv);
    fflush(stdout);
    fflush(stderr);
    dup2(so, 1);
    dup2(se, 2);
    close(so);
    close(se);
    close(fo);
    close(fe);
    return rc;
}

/* Writes text to path. */
static void write_text(const char *path, const char *text)
{
    FILE *fp = fopen(path, "w");
    if (fp) {
        fputs(text, fp);
        fclose(fp);
    }
}

/* Returns 1 when the file at path contains needle. */
static int file_has(const char *path, const char *needle)
{
    size_t n = 0;
    unsigned char *d = th_slurp(path, &n);
    if (!d) return 0;
    char *t = realloc(d, n + 1);
    if (!t) {
        free(d);
        return 0;
    }
    t[n] = 0;
    int has = strstr(t, needle) != NULL;
    free(t);
    return has;
}

/* Counts occurrences of needle in the file at path. */
static int file_count(const char *path, const char *needle)
{
    size_t n = 0;
    unsigned char *d = th_slurp(path, &n);
    if (!d) return 0;
    char *t = realloc(d, n + 1);
    if (!t) {
        free(d);
        return 0;
    }
    t[n] = 0;
    int count = 0;
    for (char *p = strstr(t, needle); p; p = strstr(p + 1, needle)) count++;
    free(t);
    return count;
}

/* Bad --cameras files exit 2 naming FILE:LINE (1 when unreadable), never leaving output; a
 * good one with comments and blank lines, followed by --camera, gives the views in order
 * with UP and FOV defaulting per view; --json lists them. */
static void test_cli_cameras(void)
{
    const char *cams = tmp_path("cams.txt"), *out = tmp_path("cli.tws");
    const char *so = tmp_path("stdout.txt"), *se = tmp_path("stderr.txt");
    struct {
        const char *text, *needle;
        int want;
    } bad[] = {
        {"0,1,2:0,0,0\n0,1,2:0,0\n", ":2", 2},
        {"# only a comment\n\n   \n", "no camera", 2},
        {"0,1,2:0,0,0:0,1,0:200\n", ":1", 2},
        {"\n\n0,1,2:0,1,2   # eye = target\n", ":3", 2},
        {"0,1,2:0,0,0:0,1,0:30:7\n", ":1", 2},
        {"0,1,2:0,0,0:1,1\n", ":1", 2},
        {"0,1,2:0,0,0 extra\n", ":1", 2},
    };
    const char *M = GOLDEN_MESH;
    int ok = 1;
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        write_text(cams, bad[i].text);
        unlink(out);
        const char *args[] = {M, "-o", out, "--res", "2", "--cameras", cams, "-q", NULL};
        int rc = run_scene(args, so, se);
        char want[300];
        snprintf(want, sizeof want, "%s%s", strchr(bad[i].needle, ':') ? cams : "", bad[i].needle);
        if (rc != bad[i].want || access(out, F_OK) == 0 || !file_has(se, want)) {
            ok = 0;
            printf("FAIL --cameras case %zu: exit %d, want %d, stderr lacks '%s'\n", i, rc,
                   bad[i].want, want);
        }
    }
    const char *missing[] = {M, "-o", out, "--cameras", "/nonexistent/cams.txt", "-q", NULL};
    ok = ok && run_scene(missing, so, se) == 1 && access(out, F_OK) != 0 &&
         file_has(se, "/nonexistent/cams.txt");
    /* 257 views: refused. */
    FILE *fp = fopen(cams, "w");
    for (int k = 0; fp && k <= TW_SCENE_MAX_VIEWS; k++) fprintf(fp, "%d,1,3:0,0,0\n", k);
    if (fp) fclose(fp);
    const char *many[] = {M, "-o", out, "--cameras", cams, "-q", NULL};
    ok = ok && run_scene(many, so, se) == 2 && access(out, F_OK) != 0 && file_has(se, "257");
    CHECK(ok, "bad --cameras files refused naming FILE:LINE, no output");

    write_text(cams, "# two views\n\n  0.4,1.5,2.5:0,0.3,0:0,0,-1:40  # up -Z\r\n"
                     "\t-2,1,0.5:0,0.3,0\n");
    const char *good[] = {M, "-o", out, "--res", "2", "--camera", "0,2,3:0,0,0:1,0,0:20",
                          "--cameras", cams, "--camera", "3,1,0:0,0,0", "--json", "--threads",
                          "1", NULL};
    int rc = run_scene(good, so, se);
    CHECK(rc == 0, "good --camera/--cameras run exits 0 (%d)", rc);
    tw_scene *s;
    tw_error e;
    if (rc == 0 && tw_scene_open(out, &s, &e) == TW_OK) {
        tw_scene_view want[4] = {
            {{0, 2, 3}, {0, 0, 0}, {1, 0, 0}, 20},
            {{0.4, 1.5, 2.5}, {0, 0.3, 0}, {0, 0, -1}, 40},
            {{-2, 1, 0.5}, {0, 0.3, 0}, {0, 1, 0}, 45},
            {{3, 1, 0}, {0, 0, 0}, {0, 1, 0}, 45},
        };
        int same = tw_scene_view_count(s) == 4;
        for (uint32_t k = 0; same && k < 4; k++) {
            tw_scene_view v;
            same = tw_scene_get_view(s, k, &v, &e) == TW_OK && view_same(&v, &want[k]);
        }
        CHECK(same, "views in command-line order, UP and FOV defaulting per view");
        tw_scene_release(s);
    } else if (rc == 0) {
        CHECK(0, "open CLI output: %s", e.message);
    }
    CHECK(file_has(so, "\"views\": [") && file_count(so, "\"eye\":") == 4 &&
              file_count(so, "\"nnz_rho\":") == 5 && file_has(so, "\"fov\": 20"),
          "--json lists the 4 views with their cost");
    unlink(out);
    unlink(cams);
    unlink(so);
    unlink(se);
}

/* Returns 0 when all checks passed. */
int main(void)
{
    snprintf(tmp_dir, sizeof tmp_dir, "/tmp/tw_test_scene_views_%d", (int)getpid());
    mkdir(tmp_dir, 0755);
    test_multi_vs_single();
    test_old_file();
    test_lazy_views();
    test_reader_errors();
    test_corrupt_views();
    test_cli_cameras();
    const char *names[] = {"single0.tws", "single1.tws", "single2.tws", "three.tws", "two.tws",
                           "writer.tws"};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) unlink(tmp_path(names[i]));
    rmdir(tmp_dir);
    return th_finish("test_scene_views");
}
