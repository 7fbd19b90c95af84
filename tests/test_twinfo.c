/* test_twinfo.c — the twinfo tool end to end: --dump of the golden Haar tensor equals the
 * PyWavelets reference lines, --dump --canonical and selections give the expected subsets,
 * --dump-raw prints stored blocks, --verify exits 0 on sound files and 1 on damaged ones,
 * --json carries the prune report, and usage errors exit 2.  Runs $B/twinfo (B=build). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "harness.h"
#include "triwave/common.h"
#include "triwave/container.h"
#include "triwave/tensor.h"

static char twinfo[512], root[512], tmpdir[64];

static long lines(const char *path);

/* Returns 1 when s is a progress line of a tool whose stderr is not a terminal. */
static int is_progress_line(const char *s)
{
    char word[64];
    unsigned pct;
    int end = -1;
    return sscanf(s, "%63[^:]: %u%% (%n", word, &pct, &end) == 2 && end > 0;
}

/* Runs cmd (stdout and stderr to path); returns its exit status and the first line of path in
 * line[cap] (empty if none). */
static int run_line(const char *cmd, const char *path, char *line, size_t cap)
{
    int rc = th_run("%s > %s 2>&1", cmd, path);
    line[0] = 0;
    FILE *f = fopen(path, "r");
    if (f) {
        /* skip the progress lines a tool prints through a pipe ("label: 40% (n/total) t s") */
        while (fgets(line, (int)cap, f) && is_progress_line(line)) line[0] = 0;
        if (is_progress_line(line)) line[0] = 0;
        fclose(f);
    }
    line[strcspn(line, "\n")] = 0;
    return rc;
}

/* --version; --dump selections that cannot match (a level beyond the file's, exit 2) or match
 * nothing (exit 1), each said on stderr; filters without --dump refused; twgen tensor and
 * twinfo --verify count the same tensor blocks, with the same words. */
static void test_versions_selections_counts(const char *golden, const char *b, const char *r)
{
    char cmd[1400], line[1024], out[128];
    snprintf(out, sizeof out, "%s/line.txt", tmpdir);
    snprintf(cmd, sizeof cmd, "%s --version", twinfo);
    char want[800];
    snprintf(want, sizeof want, "twinfo (triwave) %s", TW_VERSION_STRING);
    CHECK(run_line(cmd, out, line, sizeof line) == 0 && !strcmp(line, want),
          "--version: '%s' (want '%s')", line, want);
    /* the golden Haar file has L = 2: block levels 0..1 */
    snprintf(cmd, sizeof cmd, "%s --dump --level 9 %s", twinfo, golden);
    int rc = run_line(cmd, out, line, sizeof line);
    snprintf(want, sizeof want, "twinfo: --level 9: %s has block levels 0..1 (L = 2)", golden);
    CHECK(rc == 2 && !strcmp(line, want) && lines(out) == 1, "--level 9 of L = 2: exit %d, '%s'",
          rc, line);
    snprintf(cmd, sizeof cmd, "%s --dump --level 2:5 %s", twinfo, golden);
    rc = run_line(cmd, out, line, sizeof line);
    CHECK(rc == 2 && strstr(line, "--level 2:5: ") && strstr(line, "0..1 (L = 2)"),
          "--level 2:5 of L = 2: exit %d, '%s'", rc, line);
    /* in range but empty: aa exists only at level 0 */
    snprintf(cmd, sizeof cmd, "%s --dump --level 1 --type aa %s", twinfo, golden);
    rc = run_line(cmd, out, line, sizeof line);
    CHECK(rc == 1 && strstr(line, "--dump: the selection matches no entry of") && lines(out) == 1,
          "--level 1 --type aa: exit %d, '%s'", rc, line);
    /* a range reaching into the file still dumps what it holds: level 1 blocks */
    snprintf(cmd, sizeof cmd, "%s --dump --level 1:9 %s", twinfo, golden);
    CHECK(run_line(cmd, out, line, sizeof line) == 0 && lines(out) > 0, "--level 1:9: %ld lines",
          lines(out));
    const char *misuse[] = {"--level 1", "--type dd", "--canonical", "--block 0", "--verify --level 0"};
    for (size_t k = 0; k < sizeof misuse / sizeof misuse[0]; k++) {
        snprintf(cmd, sizeof cmd, "%s %s %s", twinfo, misuse[k], golden);
        rc = run_line(cmd, out, line, sizeof line);
        CHECK(rc == 2 && strstr(line, "only"), "'twinfo %s' without a dump: exit %d, '%s'",
              misuse[k], rc, line);
    }
    /* block counts: twgen's summary and twinfo --verify name the same tensor blocks */
    char twgen[600], file[128];
    snprintf(twgen, sizeof twgen, "%s/%s/twgen", r ? r : ".", b ? b : "build");
    snprintf(file, sizeof file, "%s/c3.twt", tmpdir);
    snprintf(cmd, sizeof cmd, "%s tensor --family coif2 --levels 3 -o %s", twgen, file);
    rc = run_line(cmd, out, line, sizeof line);
    unsigned long long gen_blocks = 0, ver_blocks = 0, ver_cont = 0;
    const char *p = strstr(line, "entries stored in ");
    CHECK(rc == 0 && p && sscanf(p, "entries stored in %llu tensor blocks", &gen_blocks) == 1,
          "twgen tensor summary: '%s'", line);
    snprintf(cmd, sizeof cmd, "%s --verify %s", twinfo, file);
    rc = run_line(cmd, out, line, sizeof line);
    p = strstr(line, ": ");
    CHECK(rc == 0 && p &&
              sscanf(p, ": %llu tensor blocks (%llu container blocks)", &ver_blocks, &ver_cont) == 2,
          "twinfo --verify: '%s'", line);
    tw_tensor *t = NULL;
    tw_container *c = NULL;
    tw_error e;
    size_t nt = 0, nc = 0;
    if (tw_tensor_open(file, NULL, &t, &e) == TW_OK) nt = tw_tensor_block_count(t);
    if (tw_container_open(file, NULL, &c, &e) == TW_OK) nc = tw_container_block_count(c);
    tw_tensor_release(t);
    tw_container_release(c);
    CHECK(nt > 0 && gen_blocks == nt && ver_blocks == nt && ver_cont == nc && nc > nt,
          "tensor blocks: twgen %llu, twinfo %llu, reader %zu; container blocks: twinfo %llu, "
          "reader %zu", gen_blocks, ver_blocks, nt, ver_cont, nc);
}

/* Returns the number of lines in a file, or -1. */
static long lines(const char *path)
{
    FILE *f = fopen(path, "r");
    if (!f) return -1;
    long n = 0;
    int ch;
    while ((ch = fgetc(f)) != EOF) n += ch == '\n';
    fclose(f);
    return n;
}

int main(void)
{
    const char *b = getenv("B");
    const char *r = getenv("TW_REPO_ROOT");
    snprintf(twinfo, sizeof twinfo, "%s/%s/twinfo", r ? r : ".", b ? b : "build");
    snprintf(root, sizeof root, "%s", r ? r : ".");
    snprintf(tmpdir, sizeof tmpdir, "/tmp/tw_twinfo_XXXXXX");
    if (!mkdtemp(tmpdir) || access(twinfo, X_OK) != 0) {
        printf("cannot run %s\n", twinfo);
        return 1;
    }
    char golden[600], ref[600], out[128], cmd[1400];
    snprintf(golden, sizeof golden, "%s/tests/data/golden/haar_L2.tw", root);
    snprintf(ref, sizeof ref, "%s/tests/data/golden/haar_L2.txt", root);
    /* --dump equals the reference (same entries; compare index columns and values to 1e-12) */
    snprintf(out, sizeof out, "%s/dump.txt", tmpdir);
    snprintf(cmd, sizeof cmd, "%s --dump %s | sort -n -k1,1 -k2,2 -k3,3 > %s", twinfo, golden, out);
    CHECK(system(cmd) == 0, "twinfo --dump ran");
    FILE *fa = fopen(out, "r"), *fb = fopen(ref, "r");
    int rows = 0, bad = 0;
    char la[256], lb[256];
    while (fa && fb && fgets(lb, sizeof lb, fb)) {
        if (lb[0] == '#') continue;
        if (!fgets(la, sizeof la, fa)) { bad++; break; }
        unsigned i1, j1, k1, i2, j2, k2;
        double v1, v2;
        if (sscanf(la, "%u %u %u %lf", &i1, &j1, &k1, &v1) != 4 ||
            sscanf(lb, "%u %u %u %lf", &i2, &j2, &k2, &v2) != 4 || i1 != i2 || j1 != j2 ||
            k1 != k2 || fabs(v1 - v2) > 1e-12)
            bad++;
        rows++;
    }
    CHECK(fa && fb && rows == 184 && bad == 0 && !fgets(la, sizeof la, fa),
          "--dump matches haar_L2.txt: %d rows, %d differ", rows, bad);
    if (fa) fclose(fa);
    if (fb) fclose(fb);
    snprintf(cmd, sizeof cmd, "%s --dump --canonical %s > %s", twinfo, golden, out);
    CHECK(system(cmd) == 0 && lines(out) == 57, "--canonical: %ld lines", lines(out));
    /* selection: only aa/ad at level 0 in every slot: entries among b in {0, 1} */
    snprintf(cmd, sizeof cmd, "%s --dump --level 0 --type aa,ad %s > %s", twinfo, golden, out);
    CHECK(system(cmd) == 0, "selection ran");
    FILE *fs = fopen(out, "r");
    int sel = 0, outside = 0;
    while (fs && fgets(la, sizeof la, fs)) {
        unsigned i, j, k;
        if (sscanf(la, "%u %u %u", &i, &j, &k) == 3) {
            sel++;
            outside += i > 1 || j > 1 || k > 1;
        }
    }
    if (fs) fclose(fs);
    /* Haar: C_000 = 1, C_011 = C_101 = C_110 = 1; ψψψ of level 0 is 0 */
    CHECK(sel == 4 && outside == 0, "--level 0 --type aa,ad: %d entries, %d outside", sel, outside);
    snprintf(cmd, sizeof cmd, "%s --dump-raw --block 0 %s > %s", twinfo, golden, out);
    CHECK(system(cmd) == 0 && lines(out) == 2, "--dump-raw --block 0: %ld lines", lines(out));
    /* --verify on sound and damaged files */
    CHECK(th_run("%s --verify -q %s", twinfo, golden) == 0, "--verify golden exits 0");
    /* a scene with empty blocks (they share the next block's offset) verifies too */
    CHECK(th_run("%s --verify -q %s", twinfo, th_repo("tests/data/golden/scene_v1_0.tws")) == 0,
          "--verify of the golden scene (empty blocks) exits 0");
    char bad_path[128];
    snprintf(bad_path, sizeof bad_path, "%s/bad.tw", tmpdir);
    snprintf(cmd, sizeof cmd, "cp %s %s && printf '\\377' | dd of=%s bs=1 seek=200 conv=notrunc 2>/dev/null",
             golden, bad_path, bad_path);
    CHECK(system(cmd) == 0, "made a damaged copy");
    CHECK(th_run("%s --verify -q %s 2>/dev/null", twinfo, bad_path) == 1, "--verify damaged exits 1");
    snprintf(cmd, sizeof cmd, "head -c 1000 %s > %s", golden, bad_path);
    CHECK(system(cmd) == 0 && th_run("%s %s 2>/dev/null", twinfo, bad_path) == 1, "truncated exits 1");
    /* --json */
    snprintf(cmd, sizeof cmd, "%s --json %s > %s", twinfo, golden, out);
    CHECK(system(cmd) == 0, "--json ran");
    FILE *fj = fopen(out, "r");
    char buf[1 << 16];
    size_t n = fj ? fread(buf, 1, sizeof buf - 1, fj) : 0;
    buf[n] = 0;
    if (fj) fclose(fj);
    CHECK(strstr(buf, "\"prune\": {\"kept\": 57") && strstr(buf, "\"form\": \"materialized\"") &&
              strstr(buf, "\"families\": [\"haar\", \"haar\", \"haar\"]"), "--json fields");
    /* usage errors and help */
    CHECK(th_run("%s --no-such-flag %s 2>/dev/null", twinfo, golden) == 2, "unknown flag exits 2");
    CHECK(th_run("%s --level 3:1 %s 2>/dev/null", twinfo, golden) == 2, "bad range exits 2");
    CHECK(th_run("%s --type xx %s 2>/dev/null", twinfo, golden) == 2, "bad type exits 2");
    CHECK(th_run("%s 2>/dev/null", twinfo) == 2, "no file exits 2");
    CHECK(th_run("%s --help >/dev/null", twinfo) == 0, "--help exits 0");
    CHECK(th_run("%s /nonexistent/file.tw 2>/dev/null", twinfo) == 1, "missing file exits 1");
    test_versions_selections_counts(golden, b, r);
    snprintf(cmd, sizeof cmd, "rm -rf %s", tmpdir);
    if (system(cmd) != 0) printf("note: could not remove %s\n", tmpdir);
    return th_finish("test_twinfo");
}
