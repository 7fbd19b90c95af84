/* test_poison.c — proof by poison that the tensor path reads only the blocks a scene and a
 * light budget need.  On a sphere baked here (db2 V and ρ̃, L = 3) under a non-constant PFM
 * light cut to a few coefficients, and for two tensors made by build/twgen (db2 L = 3:
 * materialized f32 and separable f64):
 *   - the test computes, with its own code, the blocks the render must read: the (level, 2D
 *     type) pairs of the scene's V and ρ̃ rows (tw_scene_load_all) and of the kept light
 *     coefficients (tw_light_project + tw_light_budget), a materialized block being needed
 *     when some permutation of its key has its three pairs in those sets, a separable 1D
 *     block when it is a factor of such a 2D block (sorted to its canonical key);
 *   - by brute force it finds the blocks holding an entry that contributes (i in V, j in the
 *     light, k in ρ̃; tw_tensor_foreach over every block, the canonical block of the sorted
 *     face indices), and checks they are all among the computed ones;
 *   - it flips the stored bytes of every chunk of every other block (checksums left wrong)
 *     and shows `twsolve render` writes a byte-identical PLY and reports the same block
 *     count, then poisons one block holding contributing entries and shows the render fails
 *     naming that block.
 * The same for `twsolve refine` (tensor entries, --columns entries, light levels up to 0
 * offered) on the clean render's vertices: identical coefficients file, and the level-0 aa
 * block poisoned fails.  The finest-level product (the default for the separable file) reads
 * the finest factor blocks whatever the light, so on the poisoned file it must fail naming
 * one; on the materialized file the default is the entries path and gives the same bytes. */
#include "tests/harness.h"
#include "tests/obj_sphere.h"

#include <unistd.h>

#include "solver/render/csr_internal.h"
#include "solver/render/light_internal.h"
#include "triwave/basis.h"
#include "triwave/container.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

#define KINDS_KEYS 0x0102   /* docs/FORMAT.md §Tensor: a chunk's key stream */
#define KINDS_VALUES 0x0103 /* and its value stream */
#define BUDGET_L 2
#define NPAIR 64 /* pair number 4·level + type: L = 3 uses < 16 */

static char dir[256], tw_gen[1024], tw_solve[1024];

/* Returns dir/name in one of 8 rotating buffers. */
static const char *at(const char *name)
{
    static char buf[8][512];
    static int k;
    char *p = buf[k++ % 8];
    snprintf(p, sizeof buf[0], "%s/%s", dir, name);
    return p;
}

/* Runs a shell command with its stderr appended to dir/log.txt; returns its exit status. */
static int run(const char *cmd)
{
    return th_run("%.4096s 2>>%.256s/log.txt", cmd, dir);
}

/* Writes a W × H PFM: a smooth sky gradient with one bright spot, so the light's largest
 * coefficients are few and coarse. */
static void write_light(const char *path, int w, int h)
{
    FILE *fp = fopen(path, "wb");
    fprintf(fp, "PF\n%d %d\n-1.0\n", w, h);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++) {
            double g = 0.2 + 0.8 * y / (double)h;
            double spot = (abs(x - w / 3) < 3 && abs(y - 2 * h / 3) < 3) ? 20 : 0;
            float v[3] = {(float)(g + spot), (float)(0.5 * g + spot), (float)(0.3 + spot)};
            fwrite(v, 4, 3, fp);
        }
    fclose(fp);
}

/* The test's own pair number of face index b at level L. */
static unsigned pair_of(unsigned L, uint32_t b)
{
    unsigned level, type;
    uint64_t tv, tu;
    tw_basis2_decode(L, b, &level, &type, &tv, &tu);
    return 4 * level + type;
}

/* What the render uses: per slot the face indices (n2 flags) and their pairs. */
typedef struct used_sets {
    unsigned L;
    size_t n2;
    uint8_t *face[3];     /* V, light, ρ̃: n2 flags each */
    uint8_t pair[3][NPAIR];
} used_sets;

/* Marks the face indices of rows c in u slot s. */
static void mark_csr(used_sets *u, unsigned s, const tw_csr *c)
{
    for (uint64_t e = 0; e < c->off[c->rows]; e++) {
        uint32_t b = c->idx[e] % (uint32_t)u->n2;
        u->face[s][b] = 1;
        u->pair[s][pair_of(u->L, b)] = 1;
    }
}

/* Fills u from the scene (V, ρ̃ of view 0) and the light projected into the tensor's F2 and
 * cut to BUDGET_L coefficients, as twsolve render --budget-l does. */
static int used_make(const char *scene, const char *light, tw_tensor *t, used_sets *u)
{
    memset(u, 0, sizeof *u);
    tw_scene *s = NULL;
    tw_error err;
    if (tw_scene_open(scene, &s, &err) != TW_OK) return -1;
    tw_scene_info info;
    tw_scene_info_defaults(&info);
    tw_scene_get_info(s, &info);
    u->L = info.domain.level;
    u->n2 = (size_t)1 << (2 * u->L);
    for (int k = 0; k < 3; k++) u->face[k] = calloc(u->n2, 1);
    tw_csr v = {0}, rho = {0};
    int ok = tw_scene_load_all(s, TW_SCENE_V, &v, &err) == TW_OK &&
             tw_scene_load_rho_all(s, 0, &rho, &err) == TW_OK;
    if (ok) mark_csr(u, 0, &v), mark_csr(u, 2, &rho);
    float *texels = NULL;
    tw_light l = {0};
    ok = ok && tw_light_load_texels(light, &info.domain, 0, &texels, &err) == TW_OK &&
         tw_light_project(&l, &info.domain, tw_tensor_family(t, 1), texels, &err) == TW_OK &&
         tw_light_budget(&l, BUDGET_L, 0, &err) == TW_OK;
    for (size_t x = 0; ok && x < l.count; x++) {
        const double *c = l.coef + 3 * x;
        if (c[0] == 0 && c[1] == 0 && c[2] == 0) continue;
        uint32_t b = (uint32_t)(x % u->n2);
        u->face[1][b] = 1;
        u->pair[1][pair_of(u->L, b)] = 1;
    }
    free(texels);
    tw_light_free(&l);
    tw_csr_free(&v);
    tw_csr_free(&rho);
    tw_scene_release(s);
    return ok ? 0 : -1;
}

/* Frees the flags of u. */
static void used_free(used_sets *u)
{
    for (int k = 0; k < 3; k++) free(u->face[k]);
}

/* The six permutations of three slots. */
static const int perm6[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};

/* Marks in need[] the stored block of the canonical 1D key of factor types ft and levels lv
 * per slot: the three (level, type) tuples sorted (the file's symmetry is full). */
static void mark_factor(tw_tensor *t, const unsigned ft[3], const unsigned lv[3], uint8_t *need)
{
    unsigned x[3][2] = {{lv[0], ft[0]}, {lv[1], ft[1]}, {lv[2], ft[2]}};
    for (int a = 0; a < 3; a++)
        for (int b = a + 1; b < 3; b++)
            if (x[b][0] < x[a][0] || (x[b][0] == x[a][0] && x[b][1] < x[a][1])) {
                unsigned tmp[2] = {x[a][0], x[a][1]};
                x[a][0] = x[b][0], x[a][1] = x[b][1], x[b][0] = tmp[0], x[b][1] = tmp[1];
            }
    tw_tensor_block_key k = {1, {(uint8_t)x[0][1], (uint8_t)x[1][1], (uint8_t)x[2][1]},
                             {(uint8_t)x[0][0], (uint8_t)x[1][0], (uint8_t)x[2][0]}};
    size_t b;
    tw_tensor_block_info bi;
    if (tw_tensor_find_block(t, &k, &b) == TW_OK && tw_tensor_block_info_at(t, b, &bi) == TW_OK &&
        bi.entries)
        need[b] = 1;
}

/* Marks the stored blocks of the 2D block with pairs p[3] (4·level + type per slot). */
static void mark_2d(tw_tensor *t, const unsigned p[3], uint8_t *need)
{
    unsigned lv[3], ty[3], vt[3], ut[3];
    for (int s = 0; s < 3; s++) {
        lv[s] = p[s] / 4, ty[s] = p[s] % 4;
        tw_basis2_factors(ty[s], &vt[s], &ut[s]);
    }
    if (tw_tensor_get_form(t) == TW_TENSOR_SEPARABLE) {
        mark_factor(t, vt, lv, need);
        mark_factor(t, ut, lv, need);
        return;
    }
    for (int q = 0; q < 6; q++) { /* the stored (canonical) key is some permutation */
        tw_tensor_block_key k = {2, {0, 0, 0}, {0, 0, 0}};
        for (int s = 0; s < 3; s++) {
            k.type[s] = (uint8_t)ty[perm6[q][s]];
            k.level[s] = (uint8_t)lv[perm6[q][s]];
        }
        size_t b;
        tw_tensor_block_info bi;
        if (tw_tensor_find_block(t, &k, &b) == TW_OK &&
            tw_tensor_block_info_at(t, b, &bi) == TW_OK && bi.entries)
            need[b] = 1;
    }
}

/* The blocks the pairs of u select: every 2D block with pairs in V × light × ρ̃. */
static void need_by_pairs(tw_tensor *t, const used_sets *u, uint8_t *need)
{
    for (unsigned a = 0; a < NPAIR; a++)
        for (unsigned b = 0; b < NPAIR; b++)
            for (unsigned c = 0; c < NPAIR; c++)
                if (u->pair[0][a] && u->pair[1][b] && u->pair[2][c]) {
                    unsigned p[3] = {a, b, c};
                    mark_2d(t, p, need);
                }
}

/* Brute force: the blocks holding an entry that contributes. */
typedef struct brute_ctx {
    tw_tensor *t;
    const used_sets *u;
    uint8_t *hit;
    uint8_t seen[NPAIR][NPAIR][NPAIR];
} brute_ctx;

/* Marks the block of one entry when it contributes (i in V, j in the light, k in ρ̃). */
static int brute_visit(void *user, uint32_t i, uint32_t j, uint32_t k, double value)
{
    (void)value;
    brute_ctx *c = user;
    if (!c->u->face[0][i] || !c->u->face[1][j] || !c->u->face[2][k]) return 0;
    unsigned p[3] = {pair_of(c->u->L, i), pair_of(c->u->L, j), pair_of(c->u->L, k)};
    if (c->seen[p[0]][p[1]][p[2]]) return 0;
    c->seen[p[0]][p[1]][p[2]] = 1;
    if (tw_tensor_get_form(c->t) == TW_TENSOR_SEPARABLE) {
        mark_2d(c->t, p, c->hit);
        return 0;
    }
    uint32_t x[3] = {i, j, k}; /* the canonical entry has sorted face indices */
    for (int a = 0; a < 3; a++)
        for (int b = a + 1; b < 3; b++)
            if (x[b] < x[a]) {
                uint32_t tmp = x[a];
                x[a] = x[b], x[b] = tmp;
            }
    tw_tensor_block_key key = {2, {0, 0, 0}, {0, 0, 0}};
    for (int s = 0; s < 3; s++) {
        unsigned q = pair_of(c->u->L, x[s]);
        key.level[s] = (uint8_t)(q / 4), key.type[s] = (uint8_t)(q % 4);
    }
    size_t blk;
    if (tw_tensor_find_block(c->t, &key, &blk) == TW_OK) c->hit[blk] = 1;
    return 0;
}

/* Writes a copy of src to dst with the stored bytes of every chunk of the blocks flagged in
 * poison[] flipped (every byte XOR 0x5a: the checksums no longer match). */
static int write_poisoned(tw_tensor *t, const char *src, const char *dst, const uint8_t *poison)
{
    size_t n = 0;
    unsigned char *bytes = th_slurp(src, &n);
    if (!bytes) return -1;
    tw_container *c = tw_tensor_container(t);
    for (size_t b = 0; b < tw_tensor_block_count(t); b++) {
        tw_tensor_block_info bi;
        if (!poison[b] || tw_tensor_block_info_at(t, b, &bi) != TW_OK) continue;
        for (uint32_t ch = 0; ch < bi.chunks; ch++)
            for (int s = 0; s < 2; s++) {
                size_t ci;
                tw_container_block_info ib;
                if (tw_container_find(c, s ? KINDS_VALUES : KINDS_KEYS, (uint64_t)b << 32 | ch,
                                      &ci) != TW_OK ||
                    tw_container_block_info_at(c, ci, &ib) != TW_OK ||
                    ib.offset + ib.stored_size > n) {
                    free(bytes);
                    return -1;
                }
                for (uint64_t e = 0; e < ib.stored_size; e++) bytes[ib.offset + e] ^= 0x5a;
            }
    }
    FILE *fp = fopen(dst, "wb");
    size_t w = fp ? fwrite(bytes, 1, n, fp) : 0;
    if (fp) fclose(fp);
    free(bytes);
    return w == n ? 0 : -1;
}

/* The poison checks for one tensor file (name under dir). */
static void poison_tensor(const char *name)
{
    tw_tensor *t = NULL;
    tw_error err;
    if (tw_tensor_open(at(name), NULL, &t, &err) != TW_OK) {
        CHECK(0, "%s: open: %s", name, err.message);
        return;
    }
    size_t nb = tw_tensor_block_count(t);
    used_sets u;
    CHECK(used_make(at("s.tws"), at("light.pfm"), t, &u) == 0, "%s: the index sets", name);
    uint8_t *need = calloc(nb + 1, 1), *poison = calloc(nb + 1, 1);
    brute_ctx *bc = calloc(1, sizeof *bc);
    bc->t = t, bc->u = &u, bc->hit = calloc(nb + 1, 1);
    need_by_pairs(t, &u, need);
    CHECK(tw_tensor_foreach(t, NULL, TW_FOREACH_ALL, brute_visit, bc, &err) == TW_OK,
          "%s: brute force", name);
    size_t n_need = 0, n_hit = 0, missed = 0, n_with = 0, first_hit = nb;
    for (size_t b = 0; b < nb; b++) {
        tw_tensor_block_info bi;
        tw_tensor_block_info_at(t, b, &bi);
        n_with += bi.entries > 0;
        n_need += need[b];
        n_hit += bc->hit[b];
        missed += bc->hit[b] && !need[b];
        if (bc->hit[b] && first_hit == nb && b > 0) first_hit = b;
        poison[b] = bi.entries > 0 && !need[b];
    }
    printf("%s: %zu blocks with entries, %zu selected by the used pairs, %zu hold contributing "
           "entries; light pairs:", name, n_with, n_need, n_hit);
    for (unsigned p = 0; p < NPAIR; p++)
        if (u.pair[1][p]) printf(" (%u,%u)", p / 4, p % 4);
    printf("\n");
    CHECK(missed == 0, "%s: every block with a contributing entry is selected (%zu missed)", name,
          missed);
    CHECK(n_hit > 1 && n_need < n_with, "%s: the budget leaves blocks out (%zu of %zu needed)",
          name, n_need, n_with);
    char cmd[4096];
    const char *common = "--path tensor --budget-l 2 --threads 1 -q";
    snprintf(cmd, sizeof cmd, "%s render %s --scene %s --light %s --tensor %s --vertices %s "
             "--json > %s", tw_solve, common, at("s.tws"), at("light.pfm"), at(name),
             at("clean.ply"), at("clean.json"));
    CHECK(run(cmd) == 0, "%s: clean render: %s", name, cmd);
    char *js = (char *)th_slurp(at("clean.json"), NULL);
    CHECK(th_json_int(js, "blocks_needed") == (long long)n_need,
          "%s: render --json reads %lld blocks, the test's own count is %zu", name,
          th_json_int(js, "blocks_needed"), n_need);
    free(js);
    /* every block the render does not need poisoned */
    CHECK(write_poisoned(t, at(name), at("poisoned.twt"), poison) == 0, "%s: poisoned copy", name);
    snprintf(cmd, sizeof cmd, "%s render %s --scene %s --light %s --tensor %s --vertices %s "
             "--json > %s", tw_solve, common, at("s.tws"), at("light.pfm"), at("poisoned.twt"),
             at("poisoned.ply"), at("poisoned.json"));
    CHECK(run(cmd) == 0, "%s: render with %zu unneeded blocks poisoned succeeds", name,
          n_with - n_need);
    CHECK(th_same_file(at("clean.ply"), at("poisoned.ply")),
          "%s: the poisoned file renders a byte-identical PLY", name);
    js = (char *)th_slurp(at("poisoned.json"), NULL);
    CHECK(th_json_int(js, "blocks_needed") == (long long)n_need, "%s: same block count", name);
    free(js);
    /* the control: the poison does bite when it hits a needed block */
    CHECK(first_hit < nb, "%s: a needed block besides block 0", name);
    if (first_hit < nb) {
        poison[first_hit] = 1;
        CHECK(write_poisoned(t, at(name), at("bad.twt"), poison) == 0, "%s: bad copy", name);
        unlink(at("bad.ply"));
        snprintf(cmd, sizeof cmd, "%s render %s --scene %s --light %s --tensor %s --vertices %s "
                 "2> %s", tw_solve, common, at("s.tws"), at("light.pfm"), at("bad.twt"),
                 at("bad.ply"), at("bad.err"));
        int rc = th_run("%s", cmd);
        char *msg = (char *)th_slurp(at("bad.err"), NULL), want[64];
        snprintf(want, sizeof want, "tensor block %zu ", first_hit);
        CHECK(rc != 0 && access(at("bad.ply"), F_OK) != 0,
              "%s: a needed block poisoned: the render fails (%d) and writes nothing", name, rc);
        CHECK(msg && strstr(msg, want) && strstr(msg, "checksum"),
              "%s: the message names block %zu and the checksum: %s", name, first_hit,
              msg ? msg : "(none)");
        free(msg);
        poison[first_hit] = 0;
    }
    /* refine on the clean render's vertices, light levels up to 0 offered: the light pairs are
     * those of level 0 at most, so poison every block outside V × level 0 × ρ̃ */
    memset(u.pair[1], 0, sizeof u.pair[1]);
    for (unsigned ty = 0; ty < 4; ty++) u.pair[1][ty] = 1;
    memset(need, 0, nb);
    need_by_pairs(t, &u, need);
    size_t n_need_r = 0;
    for (size_t b = 0; b < nb; b++) {
        tw_tensor_block_info bi;
        tw_tensor_block_info_at(t, b, &bi);
        poison[b] = bi.entries > 0 && !need[b];
        n_need_r += need[b];
    }
    printf("%s: refine, light levels <= 0: %zu blocks selected by the used pairs\n", name,
           n_need_r);
    CHECK(write_poisoned(t, at(name), at("poisoned.twt"), poison) == 0, "%s: poisoned copy", name);
    /* the entries path reads only the blocks its light indices touch; the finest-level
     * product (the default where the tensor allows it) reads the finest factor blocks
     * whatever the light, checked after */
    const char *rcommon = "--max-level 0 --rank-tol 1e-6 --clamp-negative --threads 1 -q "
                          "--columns entries";
    snprintf(cmd, sizeof cmd, "%s refine --scene %s --tensor %s --observed-vertices %s %s "
             "--coeffs %s --json > %s", tw_solve, at("s.tws"), at(name), at("clean.ply"), rcommon,
             at("clean.twl"), at("rclean.json"));
    CHECK(run(cmd) == 0, "%s: clean refine: %s", name, cmd);
    snprintf(cmd, sizeof cmd, "%s refine --scene %s --tensor %s --observed-vertices %s %s "
             "--coeffs %s --json > %s", tw_solve, at("s.tws"), at("poisoned.twt"), at("clean.ply"),
             rcommon, at("poisoned.twl"), at("rpoisoned.json"));
    CHECK(run(cmd) == 0, "%s: refine with the blocks outside level-0 light poisoned succeeds",
          name);
    CHECK(th_same_file(at("clean.twl"), at("poisoned.twl")),
          "%s: refine writes byte-identical coefficients from the poisoned file", name);
    js = (char *)th_slurp(at("rclean.json"), NULL);
    long long rb = th_json_int(js, "blocks_needed");
    CHECK(rb > 0 && rb <= (long long)n_need_r, "%s: refine reads %lld blocks, at most the %zu "
          "its light levels allow", name, rb, n_need_r);
    free(js);
    snprintf(cmd, sizeof cmd, "%s refine --scene %s --tensor %s --observed-vertices %s "
             "--max-level 0 --rank-tol 1e-6 --clamp-negative --threads 1 -q --coeffs %s 2> %s",
             tw_solve, at("s.tws"), at("poisoned.twt"), at("clean.ply"), at("fine.twl"),
             at("rfine.err"));
    unlink(at("fine.twl"));
    {
        /* separable: the finest-level product reads blocks the poison hit, and must say so;
         * materialized: auto keeps the entries path, which reads none of them */
        int frc = th_run("%s", cmd), sep = tw_tensor_get_form(t) == TW_TENSOR_SEPARABLE;
        char *fmsg = (char *)th_slurp(at("rfine.err"), NULL);
        if (sep)
            CHECK(frc != 0 && access(at("fine.twl"), F_OK) != 0 && fmsg &&
                  strstr(fmsg, "tensor block") && strstr(fmsg, "checksum"),
                  "%s: the finest-level product on the poisoned file fails naming the block "
                  "(%d): %s", name, frc, fmsg ? fmsg : "(none)");
        else
            CHECK(frc == 0 && th_same_file(at("clean.twl"), at("fine.twl")),
                  "%s: auto on a materialized tensor is the entries path: same coefficients",
                  name);
        free(fmsg);
    }
    poison[0] = 1; /* block 0: aa in every slot (level 0), read by the first column */
    CHECK(write_poisoned(t, at(name), at("bad.twt"), poison) == 0, "%s: bad copy", name);
    snprintf(cmd, sizeof cmd, "%s refine --scene %s --tensor %s --observed-vertices %s %s "
             "--coeffs %s 2> %s", tw_solve, at("s.tws"), at("bad.twt"), at("clean.ply"), rcommon,
             at("bad.twl"), at("rbad.err"));
    int rc = th_run("%s", cmd);
    char *msg = (char *)th_slurp(at("rbad.err"), NULL);
    CHECK(rc != 0 && access(at("bad.twl"), F_OK) != 0 && msg && strstr(msg, "tensor block 0 "),
          "%s: refine with block 0 poisoned fails (%d) naming it: %s", name, rc,
          msg ? msg : "(none)");
    free(msg);
    used_free(&u);
    free(need), free(poison), free(bc->hit), free(bc);
    tw_tensor_release(t);
}

int main(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    snprintf(tw_gen, sizeof tw_gen, "%s/%s/twgen", root ? root : ".", b ? b : "build");
    snprintf(tw_solve, sizeof tw_solve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    snprintf(dir, sizeof dir, "/tmp/tw_test_poison.%d", (int)getpid());
    mkdir(dir, 0700);
    FILE *fp = fopen(at("sphere.obj"), "w");
    th_obj_sphere(fp, 10, 20);
    fclose(fp);
    write_light(at("light.pfm"), 64, 32);
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s scene %s --domain cube --res 8 --family-v db2 --family-rho db2 "
             "--brdf lambert:0.8 --camera 0,0,4:0,0,0 --rays-per-texel 4 --reference-level 4 -q "
             "-o %s", tw_gen, at("sphere.obj"), at("s.tws"));
    CHECK(run(cmd) == 0, "bake: %s", cmd);
    snprintf(cmd, sizeof cmd, "%s tensor --family db2 --levels 3 --eps 1e-6 --materialize "
             "--precision f32 -q -o %s", tw_gen, at("m.twt"));
    CHECK(run(cmd) == 0, "twgen materialized: %s", cmd);
    snprintf(cmd, sizeof cmd, "%s tensor --family db2 --levels 3 -q -o %s", tw_gen, at("sep.twt"));
    CHECK(run(cmd) == 0, "twgen separable: %s", cmd);
    poison_tensor("m.twt");
    poison_tensor("sep.twt");
    if (!th_fail_count) {
        snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
        if (system(cmd)) fprintf(stderr, "could not remove %s\n", dir);
    }
    return th_finish("test_poison");
}
