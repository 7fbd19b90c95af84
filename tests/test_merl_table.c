/* test_merl_table.c — where twgen scene finds the MERL ABC fit table, run as a user runs it
 * (build/twgen and copies of it, from a scratch directory where ../shared does not exist):
 * the repository's copy by default, TW_MERL_TABLE over it, --merl-table over that, the
 * installed layout BIN/../share/triwave/brdf/, and with no table an exit 1 whose message says
 * how to give one, with no output file. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "tests/harness.h"
#include "triwave/scene.h"

static char g_twgen[4200]; /* build/twgen */
static char g_repo[4096];  /* repository root (realpath needs PATH_MAX) */
static char g_base[512];   /* scratch root, removed at the end */
static char g_dir[600];    /* scratch working directory inside it */

/* Reads the BRDF of scene file path into *b; returns 0 or -1. */
static int scene_brdf(const char *path, tw_brdf *b)
{
    tw_scene *sc;
    tw_error e;
    if (tw_scene_open(path, &sc, &e) != TW_OK) return -1;
    tw_scene_info in;
    in.size = sizeof in;
    tw_scene_get_info(sc, &in);
    *b = in.brdf;
    tw_scene_release(sc);
    return 0;
}

/* Runs `TWGEN scene m.obj -o out.tws --res 4 -q ARGS` in the scratch directory with the
 * environment prefix env (TW_MERL_TABLE is unset first); returns the exit status and the
 * stderr text in msg[cap]. */
static int run_scene(const char *twgen, const char *env, const char *args, char *msg, size_t cap)
{
    int rc = th_run("cd %s && rm -f out.tws && env -u TW_MERL_TABLE TW_SHARED_DATA=/nonexistent %s "
                    "%s scene m.obj -o out.tws --res 4 --rays-per-texel 1 -q %s 2>err.txt",
                    g_dir, env, twgen, args);
    char p[700];
    snprintf(p, sizeof p, "%s/err.txt", g_dir);
    msg[0] = 0;
    FILE *fp = fopen(p, "r");
    if (fp) {
        size_t n = fread(msg, 1, cap - 1, fp);
        msg[n] = 0;
        fclose(fp);
    }
    return rc;
}

int main(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    if (!root || !*root) root = ".";
    if (!realpath(root, g_repo)) snprintf(g_repo, sizeof g_repo, "%s", root);
    snprintf(g_twgen, sizeof g_twgen, "%s/%s/twgen", g_repo, b ? b : "build");
    snprintf(g_base, sizeof g_base, "/tmp/tw_merl_table.%d", (int)getpid());
    snprintf(g_dir, sizeof g_dir, "%s/work", g_base);
    if (access(g_twgen, X_OK) != 0) {
        CHECK(0, "%s not built", g_twgen);
        return th_finish("test_merl_table");
    }
    th_run("rm -rf %s && mkdir -p %s", g_base, g_dir);
    char p[4200], msg[4096], out[1200];
    snprintf(out, sizeof out, "%s/out.tws", g_dir);
    snprintf(p, sizeof p, "%s/m.obj", g_dir);
    FILE *fp = fopen(p, "w");
    fputs("v 0 0 0\nv 1 0 0\nv 1 0 -1\nv 0 0 -1\nv 0.5 0.5 -0.5\nf 1 2 5\nf 2 3 5\nf 3 4 5\n"
          "f 4 1 5\nf 1 4 3 2\n", fp);
    fclose(fp);
    /* a table of one made-up material, to tell which table was read */
    snprintf(p, sizeof p, "%s/mine.csv", g_dir);
    fp = fopen(p, "w");
    fputs("name,kD_r,kD_g,kD_b,A_r,A_g,A_b,B,C,ior\n"
          "gold-metallic-paint,0.125,0.25,0.375,2.5,3.5,4.5,60.5,1.25,2.5\n", fp);
    fclose(fp);
    tw_brdf br;

    /* 1. default: the repository's data/brdf copy, found next to build/twgen; its row of
     *    gold-metallic-paint is 0.009164,0.005649,0.000424,1.685630,1.147257,0.418757,
     *    53.738525,1.511730,9.031934 (the dj_brdf table, ../shared/data/brdf/SOURCES.txt) */
    int rc = run_scene(g_twgen, "", "--brdf merl:gold-metallic-paint", msg, sizeof msg);
    CHECK(rc == 0 && scene_brdf(out, &br) == 0 && br.model == TW_BRDF_MERL_ABC &&
              br.abc_kd[0] == 0.009164 && br.abc_a[1] == 1.147257 && br.abc_b == 53.738525 &&
              br.abc_c == 1.511730 && br.abc_ior == 9.031934,
          "default table without ../shared: exit %d, %s", rc, msg);
    /* 2. TW_MERL_TABLE wins over the repository copy */
    char env[1400];
    snprintf(env, sizeof env, "TW_MERL_TABLE=%s/mine.csv", g_dir);
    rc = run_scene(g_twgen, env, "--brdf merl:gold-metallic-paint", msg, sizeof msg);
    CHECK(rc == 0 && scene_brdf(out, &br) == 0 && br.abc_kd[0] == 0.125 && br.abc_b == 60.5 &&
              br.abc_ior == 2.5,
          "TW_MERL_TABLE is read: exit %d, %s", rc, msg);
    /* 3. --merl-table wins over TW_MERL_TABLE */
    rc = run_scene(g_twgen, "TW_MERL_TABLE=/nonexistent.csv",
                   "--brdf merl:gold-metallic-paint --merl-table mine.csv", msg, sizeof msg);
    CHECK(rc == 0 && scene_brdf(out, &br) == 0 && br.abc_c == 1.25, "--merl-table is read: "
          "exit %d, %s", rc, msg);
    /* 4. no table anywhere (a copy of twgen with nothing beside it): exit 1, no file, and the
     *    message says where the table is and how to give it */
    th_run("mkdir -p %s/lone && cp %s %s/lone/twgen", g_dir, g_twgen, g_dir);
    snprintf(p, sizeof p, "%s/lone/twgen", g_dir);
    rc = run_scene(p, "", "--brdf merl:gold-metallic-paint", msg, sizeof msg);
    CHECK(rc == 1 && access(out, F_OK) != 0 && strstr(msg, "no MERL ABC fit table found") &&
              strstr(msg, "lone/../data/brdf/merl_abc_fits.csv") &&
              strstr(msg, "data/brdf/merl_abc_fits.csv in the triwave sources") &&
              strstr(msg, "--merl-table PATH") && strstr(msg, "TW_MERL_TABLE=PATH"),
          "no table: exit %d, message '%s'", rc, msg);
    /* a malformed merl spec is still a usage error when no table exists */
    rc = run_scene(p, "", "--brdf merl:gold-metallic-paint:q", msg, sizeof msg);
    CHECK(rc == 2 && strstr(msg, "channel 'q'") && !strstr(msg, "no MERL ABC fit table"),
          "bad channel without a table: exit %d, '%s'", rc, msg);
    /* a BRDF that is not merl: never needs the table */
    rc = run_scene(p, "", "--brdf ggx:0.3", msg, sizeof msg);
    CHECK(rc == 0 && access(out, F_OK) == 0, "ggx without a table: exit %d, %s", rc, msg);
    /* an explicit unreadable table: exit 1 with the same advice */
    rc = run_scene(g_twgen, "", "--brdf merl:gold-metallic-paint --merl-table /nonexistent.csv",
                   msg, sizeof msg);
    CHECK(rc == 1 && access(out, F_OK) != 0 && strstr(msg, "/nonexistent.csv: cannot open") &&
              strstr(msg, "TW_MERL_TABLE=PATH"),
          "unreadable --merl-table: exit %d, message '%s'", rc, msg);
    /* 5. the installed layout: BIN/twgen with BIN/../share/triwave/brdf/merl_abc_fits.csv */
    th_run("mkdir -p %s/inst/bin %s/inst/share/triwave/brdf && cp %s %s/inst/bin/twgen && "
           "cp %s/mine.csv %s/inst/share/triwave/brdf/merl_abc_fits.csv", g_dir, g_dir, g_twgen,
           g_dir, g_dir, g_dir);
    snprintf(p, sizeof p, "%s/inst/bin/twgen", g_dir);
    rc = run_scene(p, "", "--brdf merl:gold-metallic-paint", msg, sizeof msg);
    CHECK(rc == 0 && scene_brdf(out, &br) == 0 && br.abc_a[2] == 4.5,
          "installed layout BIN/../share/triwave/brdf: exit %d, %s", rc, msg);
    /* 6. the table in the repository is the one documented (data/brdf/README.md) */
    snprintf(p, sizeof p, "%s/data/brdf/merl_abc_fits.csv", g_repo);
    size_t n = 0;
    unsigned char *t = th_slurp(p, &n);
    int lines = 0;
    for (size_t i = 0; t && i < n; i++) lines += t[i] == '\n';
    CHECK(t && lines == 101 && !memcmp(t, "name,kD_r,kD_g,kD_b,A_r,A_g,A_b,B,C,ior\n", 40),
          "data/brdf/merl_abc_fits.csv: header and 100 materials (%d lines)", lines);
    free(t);
    th_run("rm -rf %s", g_base);
    return th_finish("test_merl_table");
}
