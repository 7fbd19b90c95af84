/* test_scene_subset.c — reading only what a render needs of a scene file.
 *   1. Budget cuts (tw_csr_cut_row, tw_csr_truncate, tw_scene_load_rows) against an
 *      independent reference written here: sort the row by (|value| descending, index
 *      ascending), keep the first n, sort those by index — the definition of the keep order
 *      (ties go to the lower index).  Random rows whose values come from a few magnitudes
 *      with random signs, so ties are everywhere; every n from 1 to past the row length;
 *      rows not sorted by index too.  On a scene baked here and on the checked-in format
 *      1.0 golden, tw_scene_load_rows over ranges and budgets equals the reference applied
 *      to tw_scene_load_all's rows, rows outside the range empty.
 *   2. Proof by poison (twsolve render, haar and tensor paths): in a copy of the scene every
 *      coefficient chunk a `--view 1 --vertex-range A:B` render does not need (V and view
 *      1's ρ̃ outside the range, all of views 0 and 2) has a byte flipped in each of its
 *      blocks, checksums left wrong.  The render's PLY is byte-identical to the one from the
 *      clean file, its JSON counts exactly the needed chunks, and its rows equal the full
 *      render's rows in the range; a full render of view 1 with views 0 and 2 poisoned
 *      equals the clean one; poisoning one needed chunk (of V, of view 1's ρ̃) fails with
 *      exit 1 naming that chunk.  Bad --vertex-range values are refused. */
#include "tests/harness.h"
#include "tests/obj_sphere.h"

#include <math.h>
#include <sys/stat.h>
#include <unistd.h>

#include "solver/render/csr_internal.h"
#include "tests/render_tensor_util.h"
#include "triwave/container.h"

static char dir[256], tw_gen[1024], tw_solve[1024];

/* Runs a shell command with its output appended to dir/log.txt; returns its exit status. */
static int run(const char *cmd)
{
    return th_run("%.4096s >>%.256s/log.txt 2>&1", cmd, dir);
}

/* One entry of the reference cut. */
typedef struct ref_entry {
    uint32_t idx;
    float val;
} ref_entry;

/* Keep order: larger |value| first, then lower index. */
static int ref_keep_cmp(const void *a, const void *b)
{
    const ref_entry *x = a, *y = b;
    float ax = fabsf(x->val), ay = fabsf(y->val);
    if (ax != ay) return ax > ay ? -1 : 1;
    return (x->idx > y->idx) - (x->idx < y->idx);
}

/* Ascending index. */
static int ref_idx_cmp(const void *a, const void *b)
{
    const ref_entry *x = a, *y = b;
    return (x->idx > y->idx) - (x->idx < y->idx);
}

/* The reference cut of m entries to n (0 = all) into out (room for m); returns the count. */
static size_t ref_cut(const uint32_t *idx, const float *val, size_t m, size_t n, ref_entry *out)
{
    for (size_t e = 0; e < m; e++) out[e] = (ref_entry){idx[e], val[e]};
    qsort(out, m, sizeof *out, ref_keep_cmp);
    size_t k = n && m > n ? n : m;
    qsort(out, k, sizeof *out, ref_idx_cmp);
    return k;
}

/* Returns 1 when rows [0, m) of got equal the reference cut of src's rows at budget n, rows
 * outside [first, end) being empty in got. */
static int rows_match(const tw_csr *src, const tw_csr *got, size_t n, size_t first, size_t end)
{
    if (got->rows != src->rows) return 0;
    ref_entry *tmp = malloc((src->off[src->rows] + 1) * sizeof *tmp);
    int ok = 1;
    for (size_t v = 0; v < src->rows && ok; v++) {
        size_t a = (size_t)src->off[v], m = (size_t)(src->off[v + 1] - a);
        size_t k = v >= first && v < end ? ref_cut(src->idx + a, src->val + a, m, n, tmp) : 0;
        size_t g = (size_t)got->off[v], gm = (size_t)(got->off[v + 1] - g);
        ok = gm == k;
        for (size_t e = 0; e < k && ok; e++)
            ok = got->idx[g + e] == tmp[e].idx &&
                 !memcmp(&got->val[g + e], &tmp[e].val, sizeof(float));
    }
    free(tmp);
    return ok;
}

/* Part 1a: random rows with many ties, sorted and unsorted by index. */
static void test_cut_random(void)
{
    uint64_t seed = th_seed();
    static const float mags[] = {0.25f, 0.5f, 1.0f, 2.0f, 3.0f};
    for (int trial = 0; trial < 200; trial++) {
        size_t m = 1 + (size_t)(th_rand_u64(&seed) % 60);
        int sorted = trial % 4 != 0;
        tw_csr src = {1, malloc(2 * sizeof(uint64_t)), malloc(m * 4), malloc(m * 4)};
        src.off[0] = 0, src.off[1] = m;
        uint32_t next = 0;
        for (size_t e = 0; e < m; e++) {
            next += 1 + (uint32_t)(th_rand_u64(&seed) % 5);
            src.idx[e] = next;
            float mg = trial % 2 ? mags[th_rand_u64(&seed) % 5]
                                 : (float)th_rand_unit(&seed) + 0.001f;
            src.val[e] = th_rand_u64(&seed) & 1 ? -mg : mg;
        }
        if (!sorted) /* reverse: strictly decreasing indices */
            for (size_t e = 0; e < m / 2; e++) {
                uint32_t t = src.idx[e];
                src.idx[e] = src.idx[m - 1 - e], src.idx[m - 1 - e] = t;
            }
        int ok = 1;
        for (size_t n = 0; n <= m + 1 && ok; n++) {
            tw_csr cut;
            ok = tw_csr_truncate(&src, n, &cut, NULL) == TW_OK && rows_match(&src, &cut, n, 0, 1);
            tw_csr_free(&cut);
        }
        CHECK(ok, "truncate trial %d (m %zu, %s, seed %llu) equals the reference cut", trial, m,
              sorted ? "sorted" : "unsorted", (unsigned long long)th_seed());
        tw_csr_free(&src);
    }
}

/* Part 1b: tw_scene_load_rows against the reference on one scene file. */
static void test_load_rows(const char *path)
{
    tw_scene *s = NULL;
    tw_error err;
    CHECK(tw_scene_open(path, &s, &err) == TW_OK, "open %s", path);
    if (!s) return;
    tw_scene_info info = {.size = sizeof info};
    tw_scene_get_info(s, &info);
    size_t nv = (size_t)info.vertex_count;
    size_t ranges[][2] = {{0, nv}, {1, nv > 2 ? nv - 1 : nv}, {nv / 3, nv / 3 + 1}, {nv - 1, nv}};
    static const size_t budgets[] = {0, 1, 3, 7, 24, 100000};
    for (uint32_t slot = 0; slot <= info.view_count; slot++) {
        tw_csr all;
        tw_result r = slot ? tw_scene_load_rho_all(s, slot - 1, &all, &err)
                           : tw_scene_load_all(s, TW_SCENE_V, &all, &err);
        CHECK(r == TW_OK, "%s: slot %u loads", path, slot);
        if (r != TW_OK) continue;
        int ok = 1;
        for (size_t g = 0; g < 4 && ok; g++)
            for (size_t b = 0; b < sizeof budgets / sizeof *budgets && ok; b++) {
                tw_csr got;
                ok = tw_scene_load_rows(s, slot ? TW_SCENE_RHO : TW_SCENE_V, slot ? slot - 1 : 0,
                                        ranges[g][0], ranges[g][1], budgets[b], &got,
                                        &err) == TW_OK &&
                     rows_match(&all, &got, budgets[b], ranges[g][0], ranges[g][1]);
                tw_csr_free(&got);
            }
        CHECK(ok, "%s: slot %u: every range and budget equals the reference cut", path, slot);
        tw_csr_free(&all);
    }
    tw_csr bad;
    CHECK(tw_scene_load_rows(s, TW_SCENE_V, 0, 0, nv + 1, 0, &bad, &err) == TW_ERR_RANGE &&
              strstr(err.message, "not within"), "a range past the vertices is refused: %s",
          err.message);
    CHECK(tw_scene_load_rows(s, TW_SCENE_RHO, info.view_count, 0, 1, 0, &bad, &err) ==
              TW_ERR_RANGE, "a view past the views is refused");
    tw_scene_release(s);
}

/* Kinds of the row blocks (offsets, index, value) and of the head blocks. */
enum { ROWS_LO = 0x0210, ROWS_HI = 0x0212, HEAD_LO = 0x0213, HEAD_HI = 0x0215 };

/* Flips one byte in the middle of every block of kind in [klo, khi] of slot `slot` and
 * chunk `chunk` in the file at path (checksums left as they were); chunk ~0 = every chunk
 * of the slot, and a chunk in [skip_lo, skip_hi) is left alone.  Returns the blocks
 * changed. */
static int poison_kinds(const char *path, unsigned klo, unsigned khi, uint32_t slot,
                        uint64_t chunk, uint64_t skip_lo, uint64_t skip_hi)
{
    tw_container *c;
    if (tw_container_open(path, NULL, &c, NULL) != TW_OK) return 0;
    FILE *fp = fopen(path, "r+b");
    int changed = 0;
    for (size_t b = 0; fp && b < tw_container_block_count(c); b++) {
        tw_container_block_info bi;
        tw_container_block_info_at(c, b, &bi);
        uint32_t s = (uint32_t)(bi.key >> 32);
        uint64_t ch = bi.key & 0xFFFFFFFFu;
        if (bi.kind < klo || bi.kind > khi || s != slot || !bi.stored_size) continue;
        if ((chunk != ~0ull && ch != chunk) || (ch >= skip_lo && ch < skip_hi)) continue;
        long at = (long)(bi.offset + bi.stored_size / 2);
        int byte = fseek(fp, at, SEEK_SET) == 0 ? fgetc(fp) : EOF;
        if (byte == EOF || fseek(fp, at, SEEK_SET) != 0) continue;
        fputc(byte ^ 0x5A, fp);
        changed++;
    }
    if (fp) fclose(fp);
    tw_container_release(c);
    return changed;
}

/* poison_kinds of the row blocks. */
static int poison(const char *path, uint32_t slot, uint64_t chunk, uint64_t skip_lo,
                  uint64_t skip_hi)
{
    return poison_kinds(path, ROWS_LO, ROWS_HI, slot, chunk, skip_lo, skip_hi);
}

/* Copies file a to b; 0 ok. */
static int copy_file(const char *a, const char *b)
{
    size_t n;
    unsigned char *d = th_slurp(a, &n);
    FILE *fp = d ? fopen(b, "wb") : NULL;
    int ok = fp && fwrite(d, 1, n, fp) == n;
    if (fp) ok &= fclose(fp) == 0;
    free(d);
    return ok ? 0 : -1;
}

/* Returns 1 when, for every vertex in [first, end), the vertex line of the full render's
 * PLY (x y z r g b) followed by " 1" is the subset PLY's line, and every other subset line
 * ends in " 0 0 0 0". */
static int ply_rows_match(const char *full, const char *sub, size_t first, size_t end)
{
    char *a = (char *)th_slurp(full, NULL), *b = (char *)th_slurp(sub, NULL);
    char *pa = a ? strstr(a, "end_header\n") : NULL, *pb = b ? strstr(b, "end_header\n") : NULL;
    size_t nv = 0;
    if (a) sscanf(strstr(a, "element vertex ") + 15, "%zu", &nv);
    int ok = pa && pb && nv >= end;
    if (ok) pa += 11, pb += 11;
    for (size_t v = 0; ok && v < nv; v++) {
        char *ea = strchr(pa, '\n'), *eb = strchr(pb, '\n');
        if (!ea || !eb) return free(a), free(b), 0;
        size_t la = (size_t)(ea - pa), lb = (size_t)(eb - pb);
        if (v >= first && v < end) ok = lb == la + 2 && !memcmp(pa, pb, la) && !memcmp(pb + la, " 1", 2);
        else ok = lb >= 8 && !memcmp(eb - 8, " 0 0 0 0", 8);
        pa = ea + 1, pb = eb + 1;
    }
    free(a);
    free(b);
    return ok;
}

/* Part 2: poison the chunks a subset render of view 1 does not need. */
static void test_poison(const char *scene, const char *light, const char *tensor)
{
    const size_t chunk = 40, first = 70, end = 130; /* chunks 1..3 of 7 */
    char clean[600], bad[600], cmd[4096], out_json[600], msg_path[600];
    snprintf(bad, sizeof bad, "%s/poisoned.tws", dir);
    snprintf(out_json, sizeof out_json, "%s/out.json", dir);
    snprintf(msg_path, sizeof msg_path, "%s/err.txt", dir);
    const char *paths[2] = {"haar", "tensor"};
    for (int p = 0; p < 2; p++) {
        char args[1024];
        snprintf(args, sizeof args, "--light %s --path %s %s%s --view 1 --threads 1 -q", light,
                 paths[p], p ? "--tensor " : "", p ? tensor : "");
        snprintf(clean, sizeof clean, "%s/clean_%s.ply", dir, paths[p]);
        snprintf(cmd, sizeof cmd, "%s render --scene %s %s --vertex-range %zu:%zu --vertices %s",
                 tw_solve, scene, args, first, end, clean);
        CHECK(run(cmd) == 0, "%s: subset render of the clean scene", paths[p]);
        snprintf(cmd, sizeof cmd, "%s render --scene %s %s --vertices %s/full_%s.ply", tw_solve,
                 scene, args, dir, paths[p]);
        CHECK(run(cmd) == 0, "%s: full render of the clean scene", paths[p]);
        char full[600];
        snprintf(full, sizeof full, "%s/full_%s.ply", dir, paths[p]);
        CHECK(ply_rows_match(full, clean, first, end), "%s: the subset PLY holds the full "
              "render's rows in %zu:%zu (mask 1) and zeros elsewhere (mask 0)", paths[p], first,
              end);
        CHECK(copy_file(scene, bad) == 0, "copy");
        int n = poison(bad, 0, ~0ull, first / chunk, (end - 1) / chunk + 1) +
                poison(bad, 2, ~0ull, first / chunk, (end - 1) / chunk + 1) +
                poison(bad, 1, ~0ull, 1, 0) + poison(bad, 3, ~0ull, 1, 0);
        /* 22 chunks of 3 blocks; empty index/value blocks (ρ̃ ≡ 0 where a whole chunk is
         * below a view's horizon) have no byte to flip, and are never decoded */
        CHECK(n >= 2 * 22 && n <= 3 * 22, "%s: %d blocks poisoned (of 66)", paths[p], n);
        snprintf(cmd, sizeof cmd, "%s render --scene %s %s --vertex-range %zu:%zu --vertices "
                 "%s/sub_%s.ply --json > %s", tw_solve, bad, args, first, end, dir, paths[p],
                 out_json);
        CHECK(th_run("%s 2>>%s/log.txt", cmd, dir) == 0, "%s: subset render of the poisoned "
              "scene succeeds", paths[p]);
        char got[600];
        snprintf(got, sizeof got, "%s/sub_%s.ply", dir, paths[p]);
        CHECK(th_same_file(clean, got), "%s: poisoned subset PLY is byte-identical", paths[p]);
        char *js = (char *)th_slurp(out_json, NULL);
        CHECK(th_json_int(js, "chunks_needed") == 6 && th_json_int(js, "chunks_total") == 28,
              "%s: JSON counts 6 of 28 chunks: %s", paths[p], js ? js : "");
        free(js);
        /* the views not rendered, poisoned whole: the full render of view 1 is unchanged */
        CHECK(copy_file(scene, bad) == 0, "copy");
        poison(bad, 1, ~0ull, 1, 0);
        poison(bad, 3, ~0ull, 1, 0);
        snprintf(cmd, sizeof cmd, "%s render --scene %s %s --vertices %s/fullp_%s.ply", tw_solve,
                 bad, args, dir, paths[p]);
        CHECK(run(cmd) == 0, "%s: full render of view 1 with views 0, 2 poisoned", paths[p]);
        snprintf(got, sizeof got, "%s/fullp_%s.ply", dir, paths[p]);
        CHECK(th_same_file(full, got), "%s: ... is byte-identical to the clean one", paths[p]);
    }
    /* one needed chunk poisoned: the render fails naming it */
    struct {
        uint32_t slot;
        uint64_t chunk;
        const char *name;
    } need[] = {{0, 2, "chunk 2 of V"}, {2, 3, "chunk 3 of rho of view 1"}};
    for (int k = 0; k < 2; k++) {
        CHECK(copy_file(scene, bad) == 0, "copy");
        CHECK(poison(bad, need[k].slot, need[k].chunk, 1, 0) == 3, "poison %s", need[k].name);
        snprintf(cmd, sizeof cmd, "%s render --scene %s --light %s --view 1 --vertex-range "
                 "%zu:%zu --vertices %s/x.ply -q 2>%s", tw_solve, bad, light, first, end, dir,
                 msg_path);
        int rc = th_run("%s", cmd);
        char *msg = (char *)th_slurp(msg_path, NULL);
        CHECK(rc == 1 && msg && strstr(msg, need[k].name) && strstr(msg, "checksum"),
              "needed %s poisoned: exit %d, message names it: %s", need[k].name, rc,
              msg ? msg : "");
        free(msg);
        snprintf(cmd, sizeof cmd, "%s/x.ply", dir);
        CHECK(access(cmd, F_OK) != 0, "needed %s poisoned: no PLY written", need[k].name);
    }
    /* bad ranges */
    static const char *bad_ranges[] = {"5", "5:5", "7:3", "-1:4", "a:3", "3:", ":3", "0:264x"};
    for (size_t i = 0; i < sizeof bad_ranges / sizeof *bad_ranges; i++) {
        int rc = th_run("%s render --scene %s --light %s --vertex-range %s --json >/dev/null "
                        "2>%s", tw_solve, scene, light, bad_ranges[i], msg_path);
        char *msg = (char *)th_slurp(msg_path, NULL);
        CHECK(rc == 2 && msg && strstr(msg, "--vertex-range"), "--vertex-range %s: exit %d "
              "(want 2): %s", bad_ranges[i], rc, msg ? msg : "");
        free(msg);
    }
    int rc = th_run("%s render --scene %s --light %s --vertex-range 0:100000 --json >/dev/null "
                    "2>%s", tw_solve, scene, light, msg_path);
    char *msg = (char *)th_slurp(msg_path, NULL);
    /* vertices the scene does not have: usage (README, "Exit status") */
    CHECK(rc == 2 && msg && strstr(msg, "vertices"), "a range past the vertices: exit %d: %s",
          rc, msg ? msg : "");
    free(msg);
}

/* Returns 1 when the two CSRs hold the same rows, bit for bit. */
static int same_csr(const tw_csr *a, const tw_csr *b)
{
    size_t n = a->rows == b->rows ? (size_t)a->off[a->rows] : 0;
    return a->rows == b->rows && !memcmp(a->off, b->off, (a->rows + 1) * sizeof *a->off) &&
           !memcmp(a->idx, b->idx, n * sizeof *a->idx) && !memcmp(a->val, b->val, n * 4);
}

/* Counts the rows of c whose n-th and (n+1)-th largest |value| are equal (a tie at the cut). */
static size_t ties_at(const tw_csr *c, size_t n)
{
    size_t ties = 0;
    float *m = malloc((c->off[c->rows] + 1) * sizeof *m);
    for (size_t v = 0; v < c->rows; v++) {
        size_t a = (size_t)c->off[v], k = (size_t)(c->off[v + 1] - a);
        if (k <= n) continue;
        for (size_t e = 0; e < k; e++) m[e] = fabsf(c->val[a + e]);
        for (size_t i = 0; i <= n; i++) /* partial selection sort: the n+1 largest first */
            for (size_t j = i + 1; j < k; j++)
                if (m[j] > m[i]) {
                    float t = m[i];
                    m[i] = m[j], m[j] = t;
                }
        ties += m[n - 1] == m[n];
    }
    free(m);
    return ties;
}

/* Part 3: head blocks (format 1.2).  The same bake without heads (read as every file before
 * minor 2 is) and with H = 6 gives identical rows at every budget, ties at the cut included;
 * a budget <= H decodes fewer bytes and reads no row block (poisoned, the render is
 * unchanged), a budget > H reads the rows (poisoned, it fails naming the chunk), and a
 * poisoned head fails a budget <= H naming the head. */
static void test_heads(const char *sphere, const char *light)
{
    char s0[600], s6[600], bad[600], cmd[4096], msg_path[600];
    snprintf(s0, sizeof s0, "%s/h0.tws", dir);
    snprintf(s6, sizeof s6, "%s/h6.tws", dir);
    snprintf(bad, sizeof bad, "%s/h6_poisoned.tws", dir);
    snprintf(msg_path, sizeof msg_path, "%s/err.txt", dir);
    for (int h = 0; h < 2; h++) {
        snprintf(cmd, sizeof cmd, "%s scene %s --res 4 --family-v haar --family-rho haar "
                 "--brdf phong:20 --camera 0,0,4:0,0,0 --camera 4,0,0:0,0,0 --rays-per-texel 4 "
                 "--reference-level 0 --chunk-vertices 40 --threads 1 -q --head-coeffs %d -o %s",
                 tw_gen, sphere, h ? 6 : 0, h ? s6 : s0);
        CHECK(run(cmd) == 0, "bake: %s", cmd);
    }
    tw_scene *a = NULL, *b = NULL;
    tw_error err;
    CHECK(tw_scene_open(s0, &a, &err) == TW_OK && tw_scene_open(s6, &b, &err) == TW_OK,
          "open the two bakes");
    if (!a || !b) return;
    tw_scene_info ia = {.size = sizeof ia}, ib = {.size = sizeof ib};
    tw_scene_get_info(a, &ia);
    tw_scene_get_info(b, &ib);
    CHECK(ia.head_count == 0 && ib.head_count == 6, "head counts %u and %u", ia.head_count,
          ib.head_count);
    size_t nv = (size_t)ia.vertex_count, tied = 0;
    int ok = 1;
    for (uint32_t slot = 0; slot < 3; slot++)
        for (size_t n = 0; n <= 9; n++) {
            tw_csr x, y;
            tw_scene_signal w = slot ? TW_SCENE_RHO : TW_SCENE_V;
            int got = tw_scene_load_rows(a, w, slot ? slot - 1 : 0, 0, nv, n, &x, &err) == TW_OK &&
                      tw_scene_load_rows(b, w, slot ? slot - 1 : 0, 0, nv, n, &y, &err) == TW_OK;
            ok &= got && same_csr(&x, &y);
            if (got && n && slot == 0) { /* ties of V at budget n: from the unbudgeted rows */
                tw_csr full;
                if (tw_scene_load_rows(a, w, 0, 0, nv, 0, &full, &err) == TW_OK)
                    tied += ties_at(&full, n);
                tw_csr_free(&full);
            }
            tw_csr_free(&x);
            tw_csr_free(&y);
        }
    CHECK(ok, "budgets 0..9 give identical rows with and without heads (H = 6)");
    CHECK(tied > 0, "ties at the cut were exercised: %zu (row, budget) pairs of V", tied);
    tw_scene_release(a);
    tw_scene_release(b);
    /* what a budget <= H decodes: fresh handles, one budget-4 read of V each */
    uint64_t dec[2];
    for (int h = 0; h < 2; h++) {
        tw_scene *s = NULL;
        tw_csr x;
        tw_scene_open(h ? s6 : s0, &s, &err);
        tw_scene_stats st0 = {.size = sizeof st0}, st1 = {.size = sizeof st1};
        tw_scene_get_stats(s, &st0);
        tw_scene_load_rows(s, TW_SCENE_V, 0, 0, nv, 4, &x, &err);
        tw_scene_get_stats(s, &st1);
        dec[h] = st1.bytes_decoded - st0.bytes_decoded;
        tw_csr_free(&x);
        tw_scene_release(s);
    }
    CHECK(dec[1] < dec[0], "budget 4 decodes %llu bytes with heads, %llu without",
          (unsigned long long)dec[1], (unsigned long long)dec[0]);
    /* rows poisoned: a budget <= H is unchanged, a budget > H fails naming the chunk */
    char clean[600], got[600];
    snprintf(clean, sizeof clean, "%s/h_clean.ply", dir);
    snprintf(got, sizeof got, "%s/h_got.ply", dir);
    const char *opts = "--view 1 --threads 1 -q --budget-v 6 --budget-rho 5";
    snprintf(cmd, sizeof cmd, "%s render --scene %s --light %s %s --vertices %s", tw_solve, s0,
             light, opts, clean);
    CHECK(run(cmd) == 0, "budgeted render of the bake without heads");
    CHECK(copy_file(s6, bad) == 0, "copy");
    int n = 0;
    for (uint32_t slot = 0; slot < 3; slot++) n += poison(bad, slot, ~0ull, 1, 0);
    CHECK(n >= 2 * 21, "%d row blocks poisoned", n);
    snprintf(cmd, sizeof cmd, "%s render --scene %s --light %s %s --vertices %s", tw_solve, bad,
             light, opts, got);
    CHECK(run(cmd) == 0, "budget <= H with every row block poisoned succeeds");
    CHECK(th_same_file(clean, got), "... and its PLY equals the no-head bake's byte for byte");
    int rc = th_run("%s render --scene %s --light %s --view 1 --budget-v 7 --json >/dev/null "
                    "2>%s", tw_solve, bad, light, msg_path);
    char *msg = (char *)th_slurp(msg_path, NULL);
    CHECK(rc == 1 && msg && strstr(msg, "chunk 0 of V: ") && strstr(msg, "checksum"),
          "budget 7 > H reads the poisoned rows: exit %d: %s", rc, msg ? msg : "");
    free(msg);
    /* heads poisoned: a budget <= H fails naming the head, no budget is unchanged */
    CHECK(copy_file(s6, bad) == 0, "copy");
    n = poison_kinds(bad, HEAD_LO, HEAD_HI, 2, ~0ull, 1, 0);
    CHECK(n >= 7, "%d head blocks poisoned", n);
    rc = th_run("%s render --scene %s --light %s %s --vertices %s 2>%s", tw_solve, bad, light,
                opts, got, msg_path);
    msg = (char *)th_slurp(msg_path, NULL);
    CHECK(rc == 1 && msg && strstr(msg, "of rho of view 1 (head): "),
          "budget <= H reads the poisoned head: exit %d: %s", rc, msg ? msg : "");
    free(msg);
    snprintf(cmd, sizeof cmd, "%s render --scene %s --light %s --view 1 --threads 1 -q "
             "--vertices %s", tw_solve, s6, light, clean);
    CHECK(run(cmd) == 0, "unbudgeted render of the clean bake");
    snprintf(cmd, sizeof cmd, "%s render --scene %s --light %s --view 1 --threads 1 -q "
             "--vertices %s", tw_solve, bad, light, got);
    CHECK(run(cmd) == 0 && th_same_file(clean, got), "unbudgeted render ignores poisoned heads");
}

int main(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    snprintf(tw_gen, sizeof tw_gen, "%s/%s/twgen", root ? root : ".", b ? b : "build");
    snprintf(tw_solve, sizeof tw_solve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    snprintf(dir, sizeof dir, "/tmp/tw_test_scene_subset.%d", (int)getpid());
    mkdir(dir, 0700);
    test_cut_random();
    test_load_rows(th_repo("tests/data/golden/scene_v1_0.tws"));
    char sphere[512], light[512], scene[512], cmd[4096];
    snprintf(sphere, sizeof sphere, "%s/sphere.obj", dir);
    FILE *fp = fopen(sphere, "w");
    th_obj_sphere(fp, 12, 24);
    fclose(fp);
    snprintf(light, sizeof light, "%s/sky.pfm", dir);
    fp = fopen(light, "wb");
    fprintf(fp, "PF\n16 8\n-1.0\n");
    for (int i = 0; i < 16 * 8 * 3; i++) {
        float v = 0.5f + (float)(i % 7) * 0.25f; /* not constant: rows differ by vertex */
        fwrite(&v, 4, 1, fp);
    }
    fclose(fp);
    snprintf(scene, sizeof scene, "%s/s.tws", dir);
    snprintf(cmd, sizeof cmd, "%s scene %s --res 4 --family-v haar --family-rho haar --brdf "
             "phong:20 --camera 0,0,4:0,0,0 --camera 4,0,0:0,0,0 --camera 0,4,0.1:0,0,0 "
             "--rays-per-texel 4 --reference-level 0 --chunk-vertices 40 --threads 1 -q -o %s",
             tw_gen, sphere, scene);
    CHECK(run(cmd) == 0, "bake: %s", cmd);
    test_load_rows(scene);
    char *tensor = make_tensor(dir, "h.twt", "haar", 2, TW_TENSOR_SEPARABLE);
    test_poison(scene, light, tensor);
    test_heads(sphere, light);
    free(tensor);
    if (!th_fail_count) th_run("rm -rf %s", dir);
    return th_finish("test_scene_subset");
}
