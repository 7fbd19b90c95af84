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

static char twinfo[512], root[512], tmpdir[64];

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
    snprintf(cmd, sizeof cmd, "rm -rf %s", tmpdir);
    if (system(cmd) != 0) printf("note: could not remove %s\n", tmpdir);
    return th_finish("test_twinfo");
}
