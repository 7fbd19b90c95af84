/* test_subset.c — `twgen subset` end to end on a scene and tensors made here (twgen scene on a
 * unit sphere with two glossy views, twgen tensor separable and materialized, haar,db2,db2
 * and db2 alone): the subset verifies; its provenance holds the source's, the scene's and
 * the light's file hashes (recomputed here from the files' bytes), the budgets and the view
 * count; its coverage bitmaps equal the face-index sets computed here by an independent
 * top-N cut of the scene's rows; every source entry inside the sets is in the subset with
 * its value and nothing else is (materialized); `twsolve render` with the subset writes the
 * full tensor's PLY byte for byte for both views, smaller budgets and a one-view scene baked
 * with view 1's camera (another scene the sets happen to cover), and refuses a larger
 * budget, an uncovered scene and an uncovered light budget with a message naming the rows
 * and the request; `twsolve refine` gives the same EXR with a subset made without a light
 * and refuses one made with a light; bad invocations fail before any file appears. */
#include "tests/harness.h"
#include "tests/obj_sphere.h"

#include <unistd.h>

#include "solver/render/csr_internal.h"
#include "triwave/container.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

static char dir[256], tw_gen[1024], tw_solve[1024], tw_info[1024];

/* Runs a shell command with stdout/stderr appended to the log; returns its exit status. */
static int run(const char *cmd)
{
    return th_run("%.4096s >>%.256s/log.txt 2>&1", cmd, dir);
}

/* Runs a command with stderr into dir/err.txt; returns its status and the text in *msg
 * (malloc'd, caller frees). */
static int run_err(const char *cmd, char **msg)
{
    int rc = th_run("%.4096s >/dev/null 2>%.256s/err.txt", cmd, dir);
    char p[512];
    snprintf(p, sizeof p, "%s/err.txt", dir);
    *msg = (char *)th_slurp(p, NULL);
    return rc;
}

/* Returns dir/name in one of 8 rotating buffers. */
static const char *at(const char *name)
{
    static char buf[8][512];
    static int slot;
    char *p = buf[slot++ & 7];
    snprintf(p, sizeof buf[0], "%s/%s", dir, name);
    return p;
}

/* Returns tw_hash64 of the bytes of file path (read here with stdio), *n its size. */
static uint64_t file_hash(const char *path, size_t *n)
{
    unsigned char *b = th_slurp(path, n);
    uint64_t h = b ? tw_hash64(b, *n) : 0;
    free(b);
    return h;
}

/* Writes a 32 × 16 lat-long PFM: a smooth gradient with one bright texel, so the light has
 * coefficients of many sizes. */
static void write_light(const char *path, int pbrt)
{
    FILE *fp = fopen(path, "wb");
    fprintf(fp, "PF\n32 16\n-1.0\n");
    for (int y = 0; y < 16; y++)
        for (int col = 0; col < 32; col++) {
            /* the openexr column this column holds: itself, or pbrt's mirror (openexr column
             * c is pbrt column W/4 - 1 - c mod W, docs/CONVENTIONS.md) */
            int x = pbrt ? (32 + 7 - col) % 32 : col;
            float c[3] = {0.2f + 0.03f * (float)x, 0.5f + 0.02f * (float)y, 0.4f};
            if (x == 9 && y == 5) c[0] = c[1] = c[2] = 40.0f;
            fwrite(c, 4, 3, fp);
        }
    fclose(fp);
}

/* Flags in set (n2) the face indices of the n largest |value| entries of every row (ties:
 * lower index first; n = 0 all) — the cut twsolve documents, written here independently. */
static void top_n_set(const tw_csr *c, size_t n, size_t n2, uint8_t *set)
{
    for (size_t v = 0; v < c->rows; v++) {
        size_t a = (size_t)c->off[v], m = (size_t)(c->off[v + 1] - c->off[v]);
        uint8_t *taken = calloc(m ? m : 1, 1);
        size_t keep = n && n < m ? n : m;
        for (size_t r = 0; r < keep; r++) {
            size_t best = m;
            for (size_t e = 0; e < m; e++) {
                if (taken[e]) continue;
                float x = fabsf(c->val[a + e]), y = best < m ? fabsf(c->val[a + best]) : -1;
                if (best == m || x > y || (x == y && c->idx[a + e] < c->idx[a + best])) best = e;
            }
            taken[best] = 1;
            set[c->idx[a + best] % n2] = 1;
        }
        free(taken);
    }
}

/* Checks the stored provenance and coverage of subset `sub` made from tensor `src` for the
 * scene at budgets bv, br (light NULL or its file). */
static void check_provenance(const char *sub, const char *src, const char *scene, size_t bv,
                             size_t br, const char *light, size_t bl)
{
    tw_tensor *t = NULL;
    tw_error err;
    CHECK(tw_tensor_open(sub, NULL, &t, &err) == TW_OK, "open %s: %s", sub, err.message);
    if (!t) return;
    tw_tensor_subset_info s = {.size = sizeof s};
    CHECK(tw_tensor_subset(t, &s) == TW_OK, "%s is a subset", sub);
    size_t n = 0;
    uint64_t h = file_hash(src, &n);
    CHECK(s.source_hash == h && s.source_bytes == n, "source hash %016llx (want %016llx), "
          "%llu bytes (want %zu)", (unsigned long long)s.source_hash, (unsigned long long)h,
          (unsigned long long)s.source_bytes, n);
    h = file_hash(scene, &n);
    CHECK(s.scene_hash == h, "scene hash %016llx want %016llx", (unsigned long long)s.scene_hash,
          (unsigned long long)h);
    CHECK(s.source && !strcmp(s.source, src) && s.scene && !strcmp(s.scene, scene),
          "source and scene named as given");
    CHECK(s.budget_v == bv && s.budget_rho == br && s.budget_l == bl && s.scene_views == 2,
          "budgets %llu/%llu/%llu, views %u", (unsigned long long)s.budget_v,
          (unsigned long long)s.budget_rho, (unsigned long long)s.budget_l, s.scene_views);
    if (light) {
        h = file_hash(light, &n);
        CHECK(s.light && !strcmp(s.light, light) && s.light_hash == h, "light hash %016llx want "
              "%016llx", (unsigned long long)s.light_hash, (unsigned long long)h);
    } else {
        CHECK(!s.light && s.covered[1] == 64, "no light: every light index covered (%llu)",
              (unsigned long long)s.covered[1]);
    }
    /* the V and ρ̃ sets, recomputed from the scene's rows */
    tw_scene *sc = NULL;
    CHECK(tw_scene_open(scene, &sc, &err) == TW_OK, "open scene: %s", err.message);
    uint8_t want[3][64];
    memset(want, 0, sizeof want);
    tw_csr rows = {0};
    if (sc && tw_scene_load_all(sc, TW_SCENE_V, &rows, &err) == TW_OK) top_n_set(&rows, bv, 64, want[0]);
    tw_csr_free(&rows);
    for (uint32_t w = 0; sc && w < 2; w++) {
        if (tw_scene_load_rho_all(sc, w, &rows, &err) == TW_OK) top_n_set(&rows, br, 64, want[2]);
        tw_csr_free(&rows);
    }
    int diff = 0;
    uint64_t count[3] = {0, 0, 0};
    for (int slot = 0; slot < 3; slot += 2)
        for (uint32_t b = 0; b < 64; b++) {
            diff += tw_tensor_covers(t, (unsigned)slot, b) != want[slot][b];
            count[slot] += want[slot][b];
        }
    CHECK(diff == 0 && s.covered[0] == count[0] && s.covered[2] == count[2],
          "%s: V and rho bitmaps equal the sets recomputed here (%d bits differ; %llu V, %llu rho)",
          sub, diff, (unsigned long long)count[0], (unsigned long long)count[2]);
    CHECK(count[0] > 0 && count[0] < 64 && count[2] > 0 && count[2] < 64,
          "the budgets leave out some V (%llu) and rho (%llu) indices",
          (unsigned long long)count[0], (unsigned long long)count[2]);
    tw_scene_release(sc);
    tw_tensor_release(t);
}

/* What the entry check visits: the subset handle and the tallies. */
typedef struct entry_ctx {
    tw_tensor *sub;
    size_t in_sets, missing, differ;
} entry_ctx;

/* Counts source entries inside the subset's sets that the subset lacks or holds otherwise. */
static int entry_visit(void *user, uint32_t i, uint32_t j, uint32_t k, double v)
{
    entry_ctx *c = user;
    if (!tw_tensor_covers(c->sub, 0, i) || !tw_tensor_covers(c->sub, 1, j) ||
        !tw_tensor_covers(c->sub, 2, k))
        return 0;
    c->in_sets++;
    double w = 0;
    tw_tensor_get(c->sub, i, j, k, &w, NULL);
    c->missing += w == 0;
    c->differ += w != v;
    return 0;
}

/* Counts subset entries outside its sets under every permutation (must be none for the
 * materialized form). */
static int outside_visit(void *user, uint32_t i, uint32_t j, uint32_t k, double v)
{
    (void)v;
    entry_ctx *c = user;
    uint32_t x[3] = {i, j, k};
    static const int perm[6][3] = {{0, 1, 2}, {1, 0, 2}, {0, 2, 1}, {2, 1, 0}, {1, 2, 0}, {2, 0, 1}};
    int inside = 0;
    for (int g = 0; g < 6 && !inside; g++)
        inside = tw_tensor_covers(c->sub, 0, x[perm[g][0]]) && tw_tensor_covers(c->sub, 1, x[perm[g][1]]) &&
                 tw_tensor_covers(c->sub, 2, x[perm[g][2]]);
    c->missing += !inside;
    return 0;
}

/* Every source entry (all permutations) inside the subset's sets is in it with the same
 * value; a materialized subset holds nothing else. */
static void check_entries(const char *sub, const char *src, int materialized)
{
    tw_tensor *a = NULL, *b = NULL;
    tw_error err;
    CHECK(tw_tensor_open(src, NULL, &a, &err) == TW_OK && tw_tensor_open(sub, NULL, &b, &err) == TW_OK,
          "open: %s", err.message);
    if (!a || !b) goto done;
    entry_ctx c = {.sub = b};
    CHECK(tw_tensor_foreach(a, NULL, TW_FOREACH_ALL, entry_visit, &c, &err) == TW_OK, "foreach");
    CHECK(c.in_sets > 0 && c.missing == 0 && c.differ == 0, "%s: %zu source entries inside the "
          "sets, %zu missing, %zu differ", sub, c.in_sets, c.missing, c.differ);
    if (materialized) {
        entry_ctx o = {.sub = b};
        CHECK(tw_tensor_foreach(b, NULL, TW_FOREACH_CANONICAL, outside_visit, &o, &err) == TW_OK, "foreach");
        CHECK(o.missing == 0, "%s: %zu stored entries outside every permutation of the sets", sub,
              o.missing);
    }
    tw_prune_stats pa, pb;
    tw_tensor_prune_totals(a, &pa);
    tw_tensor_prune_totals(b, &pb);
    CHECK(pb.kept < pa.kept, "%s keeps %llu of %llu entries", sub, (unsigned long long)pb.kept,
          (unsigned long long)pa.kept);
    printf("%s: %llu of %llu stored entries\n", sub, (unsigned long long)pb.kept,
           (unsigned long long)pa.kept);
done:
    tw_tensor_release(a);
    tw_tensor_release(b);
}

/* Renders scene with tensor t at the budget flags into out (PLY); returns the exit status. */
static int render(const char *scene, const char *t, int view, const char *budgets, const char *out)
{
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s render --scene %s --tensor %s --light %s --view %d %s "
             "--vertices %s --threads 2 -q", tw_solve, scene, t, at("light.pfm"), view, budgets, out);
    return run(cmd);
}

/* Renders with the full tensor and the subset and requires byte-identical PLYs. */
static void same_render(const char *scene, const char *full, const char *sub, int view,
                        const char *budgets)
{
    CHECK(render(scene, full, view, budgets, at("full.ply")) == 0, "render %s view %d %s", full, view, budgets);
    CHECK(render(scene, sub, view, budgets, at("sub.ply")) == 0, "render %s view %d %s", sub, view, budgets);
    CHECK(th_same_file(at("full.ply"), at("sub.ply")), "%s, view %d, %s: the subset's PLY is the full "
          "tensor's byte for byte", sub, view, budgets);
    unlink(at("sub.ply"));
}

/* Requires the render to be refused (exit 1) with a message containing every one of want[]. */
static void refused(const char *scene, const char *sub, int view, const char *budgets,
                    const char *const *want, int nwant)
{
    char cmd[4096], *msg = NULL;
    snprintf(cmd, sizeof cmd, "%s render --scene %s --tensor %s --light %s --view %d %s "
             "--vertices %s -q", tw_solve, scene, sub, at("light.pfm"), view, budgets, at("no.ply"));
    int rc = run_err(cmd, &msg);
    int has = msg != NULL;
    for (int w = 0; w < nwant && has; w++) has = strstr(msg, want[w]) != NULL;
    CHECK(rc == 1 && has && access(at("no.ply"), F_OK) != 0, "%s view %d %s refused (exit %d): %s",
          sub, view, budgets, rc, msg ? msg : "");
    free(msg);
}

/* One tensor configuration: families, form; the scene baked with them. */
static void test_config(const char *families, const char *fv, const char *fr, int materialize)
{
    char cmd[4096], scene[512], full[512], sub[512];
    snprintf(scene, sizeof scene, "%s/s-%s-%s.tws", dir, fv, fr);
    if (access(scene, F_OK) != 0) {
        snprintf(cmd, sizeof cmd, "%s scene %s --domain cube --res 8 --family-v %s --family-rho %s "
                 "--brdf ggx:0.3 --camera 0,0,4:0,0,0 --camera 4,1,0:0,0,0 --rays-per-texel 4 "
                 "--reference-level 0 -q -o %s", tw_gen, at("sphere.obj"), fv, fr, scene);
        CHECK(run(cmd) == 0, "bake: %s", cmd);
    }
    snprintf(full, sizeof full, "%s/%s-%s.twt", dir, families, materialize ? "mat" : "sep");
    snprintf(cmd, sizeof cmd, "%s tensor --family %s --levels 3 --eps 1e-9 %s -q -o %s", tw_gen,
             families, materialize ? "--materialize" : "", full);
    CHECK(run(cmd) == 0, "tensor: %s", cmd);
    snprintf(sub, sizeof sub, "%s/%s-%s-sub.twt", dir, families, materialize ? "mat" : "sep");
    snprintf(cmd, sizeof cmd, "%s subset --tensor %s --scene %s --budget-v 8 --budget-rho 6 -q -o %s",
             tw_gen, full, scene, sub);
    CHECK(run(cmd) == 0, "subset: %s", cmd);
    snprintf(cmd, sizeof cmd, "%s --verify -q %s", tw_info, sub);
    CHECK(run(cmd) == 0, "twinfo --verify %s", sub);
    check_provenance(sub, full, scene, 8, 6, NULL, 0);
    check_entries(sub, full, materialize);
    for (int view = 0; view < 2; view++) {
        same_render(scene, full, sub, view, "--budget-v 8 --budget-rho 6");
        same_render(scene, full, sub, view, "--budget-v 5 --budget-rho 3 --budget-l 12");
    }
    /* a larger budget leaves the sets: refused, naming the rows and the request */
    const char *want_v[] = {"does not cover", "V rows", "--budget-v 0", "view 1"};
    refused(scene, sub, 1, "--budget-v 0 --budget-rho 6", want_v, 4);
    const char *want_r[] = {"does not cover", "rho rows", "--budget-rho 40", "view 0"};
    refused(scene, sub, 0, "--budget-v 8 --budget-rho 40", want_r, 4);

    /* another scene the sets happen to cover: one view, view 1's camera (same V, same ρ̃) */
    char other[512];
    snprintf(other, sizeof other, "%s/v1-%s-%s.tws", dir, fv, fr);
    snprintf(cmd, sizeof cmd, "%s scene %s --domain cube --res 8 --family-v %s --family-rho %s "
             "--brdf ggx:0.3 --camera 4,1,0:0,0,0 --rays-per-texel 4 --reference-level 0 -q -o %s",
             tw_gen, at("sphere.obj"), fv, fr, other);
    CHECK(run(cmd) == 0, "bake: %s", cmd);
    same_render(other, full, sub, 0, "--budget-v 8 --budget-rho 6");
    /* a scene they do not cover: seen from below, its ρ̃ lobes lie elsewhere */
    snprintf(other, sizeof other, "%s/below-%s-%s.tws", dir, fv, fr);
    snprintf(cmd, sizeof cmd, "%s scene %s --domain cube --res 8 --family-v %s --family-rho %s "
             "--brdf ggx:0.3 --camera 0,-4,0.5:0,0,0 --rays-per-texel 4 --reference-level 0 -q -o %s",
             tw_gen, at("sphere.obj"), fv, fr, other);
    CHECK(run(cmd) == 0, "bake: %s", cmd);
    const char *want_o[] = {"does not cover", "rho rows", "view 0, --budget-v 8, --budget-rho 6"};
    refused(other, sub, 0, "--budget-v 8 --budget-rho 6", want_o, 3);

    /* a light-restricted subset: covers its light budget and smaller ones, refuses more */
    snprintf(sub, sizeof sub, "%s/%s-%s-light.twt", dir, families, materialize ? "mat" : "sep");
    snprintf(cmd, sizeof cmd, "%s subset --tensor %s --scene %s --budget-v 8 --budget-rho 6 "
             "--light %s --budget-l 10 -q -o %s", tw_gen, full, scene, at("light.pfm"), sub);
    CHECK(run(cmd) == 0, "subset: %s", cmd);
    check_provenance(sub, full, scene, 8, 6, at("light.pfm"), 10);
    same_render(scene, full, sub, 0, "--budget-v 8 --budget-rho 6 --budget-l 10");
    same_render(scene, full, sub, 1, "--budget-v 8 --budget-rho 6 --budget-l 4");
    const char *want_l[] = {"does not cover", "light coefficients", "--budget-l 0", "--budget-l 10"};
    refused(scene, sub, 0, "--budget-v 8 --budget-rho 6", want_l, 4);
    /* the same light in pbrt's axes (a mirror), read with --latlong-convention pbrt, keeps
     * the same coefficients: its subset renders the openexr light as the full tensor does
     * (read as openexr, the mirrored map keeps other face indices and is refused) */
    char subb[1100];
    snprintf(subb, sizeof subb, "%s/%s-%s-pbrt.twt", dir, families, materialize ? "mat" : "sep");
    snprintf(cmd, sizeof cmd, "%s subset --tensor %s --scene %s --budget-v 8 --budget-rho 6 "
             "--light %s --latlong-convention pbrt --budget-l 10 -q -o %s", tw_gen, full,
             scene, at("light_pbrt.pfm"), subb);
    CHECK(run(cmd) == 0, "subset: %s", cmd);
    same_render(scene, full, subb, 0, "--budget-v 8 --budget-rho 6 --budget-l 10");
    if (!materialize) return;
    /* twsolve refine: the subset made without a light gives the full tensor's light */
    char obs[1100];
    for (int v = 0; v < 2; v++) {
        snprintf(cmd, sizeof cmd, "%s render --scene %s --tensor %s --light %s --view %d "
                 "--noise 0.01:%d --vertices %s/obs%d.ply -q", tw_solve, scene, full,
                 at("light.pfm"), v, v + 1, dir, v);
        CHECK(run(cmd) == 0, "observation %d", v);
    }
    snprintf(obs, sizeof obs, "%s/obs0.ply,%s/obs1.ply", dir, dir);
    const char *which[2] = {"sub", "light"};
    for (int k = 0; k < 3; k++) {
        const char *t = k == 0 ? full : k == 1 ? at("x") : sub;
        char tt[512];
        if (k == 1) snprintf(tt, sizeof tt, "%s/%s-mat-sub.twt", dir, families), t = tt;
        snprintf(cmd, sizeof cmd, "%s refine --scene %s --tensor %s --observed-vertices %s "
                 "--budget-v 8 --budget-rho 6 --rank-tol 0.01 --threads 2 -q -o %s/ref-%s.exr",
                 tw_solve, scene, t, obs, dir, k == 0 ? "full" : which[k - 1]);
        char *msg = NULL;
        int rc = run_err(cmd, &msg);
        if (k < 2) CHECK(rc == 0, "refine with %s: %s", t, msg ? msg : "");
        else CHECK(rc == 1 && msg && strstr(msg, "does not cover") && strstr(msg, "light columns"),
                   "refine with a light subset refused (exit %d): %s", rc, msg ? msg : "");
        free(msg);
    }
    CHECK(th_same_file(at("ref-full.exr"), at("ref-sub.exr")), "refine: the subset's light EXR is "
          "the full tensor's byte for byte");
}

/* Bad invocations: usage errors, mismatched or unreadable inputs; no output file. */
static void test_refusals(void)
{
    char cmd[4096], *msg = NULL;
    const char *out = at("bad.twt"), *t = at("haar,db2,db2-sep.twt"), *s = at("s-haar-db2.tws");
    struct {
        const char *args;
        int status;
        const char *want;
    } cases[] = {
        {"--scene S -o O", 2, "--tensor FILE is required"},
        {"--tensor T --scene S -o O --budget-l 4", 2, "--budget-l needs --light"},
        {"--tensor T --scene S -o O --latlong-convention pbrt", 2,
         "--latlong-convention needs --light"},
        {"--tensor T --scene S -o O --light L --latlong-convention mirror", 2, "is not openexr"},
        {"--tensor T --scene S -o O --budget-v -1", 2, "--budget-v"},
        {"--tensor T --scene S -o O --frobnicate", 2,
         "unknown flag '--frobnicate'; see twgen subset --help"},
        {"--tensor T --scene /nonexistent.tws -o O", 1, "nonexistent"},
        {"--tensor T --scene S -o O --light /nonexistent.pfm", 1, "nonexistent"},
        {"--tensor DB2 --scene S -o O", 1, "slot 0"},
        {"--tensor SUB --scene S -o O", 1, "already a subset"},
    };
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        char args[1024] = "";
        for (const char *p = cases[c].args; *p; p++) {
            char one[600] = {*p, 0};
            if (*p == 'T' && p[1] == ' ') snprintf(one, sizeof one, "%s", t);
            else if (*p == 'S' && (p[1] == ' ' || !p[1])) snprintf(one, sizeof one, "%s", s);
            else if (*p == 'O' && (p[1] == ' ' || !p[1])) snprintf(one, sizeof one, "%s", out);
            else if (!strncmp(p, "DB2", 3)) snprintf(one, sizeof one, "%s", at("db2-mat.twt")), p += 2;
            else if (!strncmp(p, "SUB", 3)) snprintf(one, sizeof one, "%s", at("haar,db2,db2-sep-sub.twt")), p += 2;
            strncat(args, one, sizeof args - strlen(args) - 1);
        }
        snprintf(cmd, sizeof cmd, "%s subset %s", tw_gen, args);
        int rc = run_err(cmd, &msg);
        CHECK(rc == cases[c].status && msg && strstr(msg, cases[c].want) && access(out, F_OK) != 0,
              "'%s': exit %d (want %d), no output, message: %s", cases[c].args, rc,
              cases[c].status, msg ? msg : "");
        free(msg);
    }
    snprintf(cmd, sizeof cmd, "%s subset --help", tw_gen);
    CHECK(run_err(cmd, &msg) == 0, "--help exits 0");
    free(msg);
    snprintf(cmd, sizeof cmd, "%s subset --help | grep -q -- '--budget-per-face'", tw_gen);
    CHECK(run(cmd) == 0, "--help lists --budget-per-face");
}

/* Copies container src to dst with metadata key `key` replaced by `bytes` (n bytes; NULL:
 * dropped) and, when extra is not NULL, an i64 key `extra` added; blocks are copied decoded.
 * Returns 0 on success. */
static int rewrite_meta(const char *src, const char *dst, const char *key, const void *bytes,
                        size_t n, const char *extra)
{
    tw_container *c = NULL;
    tw_container_writer *w = NULL;
    tw_error err;
    if (tw_container_open(src, NULL, &c, &err) != TW_OK) return -1;
    tw_container_write_options o = {.size = sizeof o, .file_kind = tw_container_file_kind(c)};
    int bad = tw_container_writer_create(dst, &o, &w, &err) != TW_OK;
    for (size_t b = 0; !bad && b < tw_container_block_count(c); b++) {
        tw_container_block_info bi;
        tw_container_block_info_at(c, b, &bi);
        void *buf = malloc(bi.decoded_size ? bi.decoded_size : 1);
        bad = !buf || tw_container_block_read(c, b, buf, bi.decoded_size, &err) != TW_OK ||
              tw_container_writer_add_block(w, bi.kind, bi.key, bi.elem, bi.count, buf,
                                            TW_HINT_NONE, &err) != TW_OK;
        free(buf);
    }
    for (size_t i = 0; !bad && i < tw_container_meta_count(c); i++) {
        tw_meta_entry m;
        tw_container_meta_at(c, i, &m);
        tw_result r = TW_OK;
        if (!strcmp(m.key, key)) {
            if (bytes) r = tw_container_writer_set_bytes(w, m.key, bytes, n, &err);
        } else if (m.type == TW_META_STRING) {
            r = tw_container_writer_set_string(w, m.key, m.value, &err);
        } else if (m.type == TW_META_I64) {
            r = tw_container_writer_set_i64(w, m.key, *(const int64_t *)m.value, &err);
        } else if (m.type == TW_META_F64) {
            r = tw_container_writer_set_f64(w, m.key, *(const double *)m.value, &err);
        } else if (m.type == TW_META_F64_ARRAY) {
            r = tw_container_writer_set_f64_array(w, m.key, m.value, m.n, &err);
        } else {
            r = tw_container_writer_set_bytes(w, m.key, m.value, m.n, &err);
        }
        bad = r != TW_OK;
    }
    if (!bad && extra) bad = tw_container_writer_set_i64(w, extra, 1, &err) != TW_OK;
    if (!bad) bad = tw_container_writer_finish(w, &err) != TW_OK;
    tw_container_writer_destroy(w);
    tw_container_release(c);
    return bad ? -1 : 0;
}

/* A subset whose tensor.subset.* keys are broken is refused at open, naming the key; the
 * untouched copy opens (so the rewrite itself is sound). */
static void test_corrupt_keys(void)
{
    const char *sub = at("haar,db2,db2-mat-sub.twt"), *bad = at("corrupt.twt");
    uint8_t short_map[7] = {0};
    struct {
        const char *key;
        const void *bytes;
        size_t n;
        const char *extra, *want;
    } cases[] = {
        {"none", NULL, 0, NULL, NULL},
        {"tensor.subset.cover_v", short_map, sizeof short_map, NULL, "cover_v' has 7 bytes"},
        {"tensor.subset.scene_hash", NULL, 0, NULL, "scene_hash' is missing"},
        {"none", NULL, 0, "tensor.subset.frob", "unknown subset metadata key"},
        {"tensor.subset.source_hash", "xyz", 3, NULL, "source_hash' has type 5"},
    };
    for (size_t k = 0; k < sizeof cases / sizeof cases[0]; k++) {
        unlink(bad);
        CHECK(rewrite_meta(sub, bad, cases[k].key, cases[k].bytes, cases[k].n, cases[k].extra) == 0,
              "rewrite %s", cases[k].key);
        tw_tensor *t = NULL;
        tw_error err = {0};
        tw_result r = tw_tensor_open(bad, NULL, &t, &err);
        if (!cases[k].want)
            CHECK(r == TW_OK, "the copy opens: %s", err.message);
        else
            CHECK(r == TW_ERR_CORRUPT && strstr(err.message, cases[k].want),
                  "%s: refused (%d): %s", cases[k].key, (int)r, err.message);
        tw_tensor_release(t);
    }
}

/* The library API: a whole tensor is no subset and covers everything; the writer refuses a
 * bitmap with bits at or above 4^L or missing, and a NULL scene name. */
static void test_api(void)
{
    tw_tensor *t = NULL;
    tw_error err;
    CHECK(tw_tensor_open(at("db2-mat.twt"), NULL, &t, &err) == TW_OK, "open: %s", err.message);
    if (!t) return;
    tw_tensor_subset_info s = {.size = sizeof s};
    CHECK(tw_tensor_subset(t, &s) == TW_ERR_NOT_FOUND, "a whole tensor is not a subset");
    CHECK(tw_tensor_covers(t, 0, 63) && tw_tensor_covers(t, 2, 0) && !tw_tensor_covers(t, 1, 64) &&
          !tw_tensor_covers(t, 3, 0), "a whole tensor covers every face index < 4^L of slots 0..2");
    tw_tensor_write_options o = {.size = sizeof o, .family = {tw_tensor_family(t, 0),
                                 tw_tensor_family(t, 1), tw_tensor_family(t, 2)}, .levels = 1,
                                 .form = TW_TENSOR_MATERIALIZED, .precision = TW_PRECISION_F64,
                                 .shard_count = 1};
    tw_tensor_writer *w = NULL;
    CHECK(tw_tensor_writer_create(at("api.twt"), &o, &w, &err) == TW_OK, "writer: %s", err.message);
    /* L = 1: 4 face indices, a 1-byte bitmap whose bits 4..7 must be clear */
    uint8_t ok[1] = {0x0f}, stray[1] = {0x1f};
    tw_tensor_subset_info bad = {.size = sizeof bad, .source = "a", .scene = "b",
                                 .cover = {ok, stray, ok}};
    if (w) {
        CHECK(tw_tensor_writer_set_subset(w, &bad, &err) == TW_ERR_INVALID_ARGUMENT &&
              strstr(err.message, "cover_light"), "stray bit refused: %s", err.message);
        bad.cover[1] = NULL;
        CHECK(tw_tensor_writer_set_subset(w, &bad, &err) == TW_ERR_INVALID_ARGUMENT,
              "NULL bitmap refused");
        bad.cover[1] = ok, bad.scene = NULL;
        CHECK(tw_tensor_writer_set_subset(w, &bad, &err) == TW_ERR_INVALID_ARGUMENT,
              "NULL scene refused");
    }
    tw_tensor_writer_destroy(w);
    CHECK(access(at("api.twt"), F_OK) != 0, "an unfinished writer leaves no file");
    tw_tensor_release(t);
}

int main(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    snprintf(tw_gen, sizeof tw_gen, "%s/%s/twgen", root ? root : ".", b ? b : "build");
    snprintf(tw_solve, sizeof tw_solve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    snprintf(tw_info, sizeof tw_info, "%s/%s/twinfo", root ? root : ".", b ? b : "build");
    snprintf(dir, sizeof dir, "/tmp/tw_test_subset.%d", (int)getpid());
    mkdir(dir, 0700);
    FILE *fp = fopen(at("sphere.obj"), "w");
    th_obj_sphere(fp, 8, 16);
    fclose(fp);
    write_light(at("light.pfm"), 0);
    write_light(at("light_pbrt.pfm"), 1);
    test_config("haar,db2,db2", "haar", "db2", 0);
    test_config("haar,db2,db2", "haar", "db2", 1);
    test_config("db2", "db2", "db2", 0);
    test_config("db2", "db2", "db2", 1);
    test_refusals();
    test_api();
    test_corrupt_keys();
    char cmd[600];
    snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
    if (!th_fail_count) CHECK(system(cmd) == 0, "cleanup");
    return th_finish("test_subset");
}
