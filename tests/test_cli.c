/* test_cli.c — progress reporting of the tools' helper library (cli/cli_internal.h) when
 * stderr is not a terminal: one plain line "label: P% (done/total) S s" per tenth of the work,
 * nothing with quiet; then two tools end to end with stderr to a file (twinfo --verify, and a
 * small twgen scene bake on one thread, which reports every vertex).
 *
 * The expected lines come from the definition, not from the code's loop: with updates at
 * every unit 1..T (T >= 10), tenth d (1..10) is first reached at done = ceil(d·T/10), and
 * the line shows floor(100·done/T). */
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "cli/cli_internal.h"
#include "harness.h"
#include "triwave/container.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

/* One parsed progress line. */
typedef struct pline {
    char label[32];
    unsigned pct;
    unsigned long long done, total;
    double sec;
} pline;

/* Parses up to max lines of path into out; returns the count, or -1 when a line does not
 * have the documented form (or the file cannot be read). */
static int read_lines(const char *path, pline *out, int max)
{
    FILE *fp = fopen(path, "r");
    if (!fp) return -1;
    char buf[256];
    int n = 0;
    while (fgets(buf, sizeof buf, fp)) {
        pline p;
        char tail[8] = "";
        if (n >= max || sscanf(buf, "%31[^:]: %u%% (%llu/%llu) %lf %7s", p.label, &p.pct, &p.done,
                               &p.total, &p.sec, tail) != 6 || strcmp(tail, "s")) {
            fclose(fp);
            return -1;
        }
        out[n++] = p;
    }
    fclose(fp);
    return n;
}

/* Checks that lines[0..n) are the ten lines of a run over T units updated at every unit. */
static void check_tenths(const char *what, const pline *l, int n, const char *label,
                         unsigned long long T)
{
    CHECK(n == 10, "%s: %d lines, want 10", what, n);
    double last = 0.0;
    for (int d = 1; d <= 10 && d <= n; d++) {
        const pline *p = &l[d - 1];
        unsigned long long done = (d * T + 9) / 10; /* ceil(d·T/10) */
        CHECK(!strcmp(p->label, label) && p->total == T && p->done == done &&
                  p->pct == (unsigned)(100 * done / T) && p->sec >= last,
              "%s: line %d is '%s: %u%% (%llu/%llu) %.1f s', want '%s: %u%% (%llu/%llu)'", what,
              d, p->label, p->pct, p->done, p->total, p->sec, label,
              (unsigned)(100 * done / T), done, T);
        last = p->sec;
    }
}

/* Runs fn with stderr redirected to path; returns 0, or -1 when the redirection failed. */
static int with_stderr_to(const char *path, void (*fn)(void *), void *arg)
{
    fflush(stderr);
    int saved = dup(STDERR_FILENO), fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0600);
    if (saved < 0 || fd < 0 || dup2(fd, STDERR_FILENO) < 0) return -1;
    close(fd);
    fn(arg);
    fflush(stderr);
    dup2(saved, STDERR_FILENO);
    close(saved);
    return 0;
}

/* What one in-process progress run does. */
typedef struct prun {
    uint64_t total;         /* units */
    const uint64_t *steps;  /* done values reported, in order (NULL: every unit 1..total) */
    int nsteps;
    int quiet;
    int callback;           /* 1: report through tw_progress_callback (start total 1) */
} prun;

/* Starts, updates and finishes one tw_progress as *arg says. */
static void run_progress(void *arg)
{
    const prun *r = arg;
    tw_progress p;
    tw_progress_start(&p, "unit", r->callback ? 1 : r->total, r->quiet);
    int n = r->steps ? r->nsteps : (int)r->total;
    for (int i = 0; i < n; i++) {
        uint64_t done = r->steps ? r->steps[i] : (uint64_t)i + 1;
        if (r->callback) CHECK(tw_progress_callback(&p, done, r->total) == 0, "callback goes on");
        else tw_progress_update(&p, done);
    }
    tw_progress_finish(&p);
}

/* The helper in-process: every unit of T = 37 and T = 10, through the callback adapter,
 * coarse jumps, and quiet. */
static void test_lines(void)
{
    const char *path = th_tmp("progress.txt");
    pline l[16];
    unsigned long long Ts[2] = {37, 10};
    for (int k = 0; k < 2; k++)
        for (int cb = 0; cb < 2; cb++) {
            prun r = {.total = Ts[k], .callback = cb};
            CHECK(with_stderr_to(path, run_progress, &r) == 0, "redirect stderr");
            char what[64];
            snprintf(what, sizeof what, "T=%llu%s", Ts[k], cb ? " via tw_progress_callback" : "");
            check_tenths(what, l, read_lines(path, l, 16), "unit", Ts[k]);
        }
    /* jumps: 0 prints nothing, 18/37 prints its own percentage once, 37/37 the end */
    uint64_t steps[4] = {0, 18, 18, 37};
    prun jump = {.total = 37, .steps = steps, .nsteps = 4};
    CHECK(with_stderr_to(path, run_progress, &jump) == 0, "redirect stderr");
    int n = read_lines(path, l, 16);
    CHECK(n == 2 && l[0].pct == 48 && l[0].done == 18 && l[1].pct == 100 && l[1].done == 37,
          "jumps: %d lines (first %u%% %llu)", n, n > 0 ? l[0].pct : 0, n > 0 ? l[0].done : 0);
    prun quiet = {.total = 37, .quiet = 1};
    CHECK(with_stderr_to(path, run_progress, &quiet) == 0, "redirect stderr");
    size_t bytes = 99;
    free(th_slurp(path, &bytes));
    CHECK(bytes == 0, "quiet: %zu bytes on stderr", bytes);
}

/* twinfo --verify with stderr to a file: ten "verify:" lines over the container blocks plus
 * the tensor blocks (counted here through the library), stdout untouched; -q: no stderr. */
static void test_tool(void)
{
    const char *b = getenv("B") ? getenv("B") : "build";
    char twinfo[600], golden[600];
    snprintf(twinfo, sizeof twinfo, "%s/twinfo", th_repo(b));
    snprintf(golden, sizeof golden, "%s", th_repo("tests/data/golden/haar_L2.tw"));
    tw_container *c = NULL;
    tw_tensor *t = NULL;
    CHECK(tw_container_open(golden, NULL, &c, NULL) == TW_OK &&
              tw_tensor_open(golden, NULL, &t, NULL) == TW_OK, "open %s", golden);
    if (!c || !t) {
        tw_container_release(c);
        tw_tensor_release(t);
        return;
    }
    unsigned long long T = tw_container_block_count(c) + tw_tensor_block_count(t);
    tw_container_release(c);
    tw_tensor_release(t);
    const char *err = th_tmp("verify.err"), *out = th_tmp("verify.out");
    CHECK(th_run("%s --verify %s > %s 2> %s", twinfo, golden, out, err) == 0, "twinfo --verify");
    pline l[16];
    check_tenths("twinfo --verify 2>file", l, read_lines(err, l, 16), "verify", T);
    unsigned char *so = th_slurp(out, NULL);
    CHECK(so && !strncmp((char *)so, "OK ", 3) && !strstr((char *)so, "verify:"),
          "stdout holds the verdict only: %s", so ? (char *)so : "(unreadable)");
    free(so);
    CHECK(th_run("%s --verify -q %s > %s 2> %s", twinfo, golden, out, err) == 0, "twinfo -q");
    size_t bytes = 99;
    free(th_slurp(err, &bytes));
    CHECK(bytes == 0, "twinfo --verify -q: %zu bytes on stderr", bytes);
}

/* twgen scene (6 × 4 × 4 texels, one thread) with stderr to a file: ten "bake:" lines over
 * the mesh's vertices (counted from the written scene), ending at 100%; -q: no stderr. */
static void test_bake(void)
{
    const char *b = getenv("B") ? getenv("B") : "build";
    char twgen[600], mesh[600], args[1200];
    snprintf(twgen, sizeof twgen, "%s/twgen", th_repo(b));
    snprintf(mesh, sizeof mesh, "%s", th_repo("data/demo/demo.obj"));
    const char *scene = th_tmp("bake.tws"), *err = th_tmp("bake.err");
    snprintf(args, sizeof args, "scene %s --domain cube --res 4 --family-v haar --family-rho haar "
             "--brdf lambert --camera 0,1.4,6.5:0,1.1,0 --rays-per-texel 1 --keep 16 --threads 1 "
             "-o %s", mesh, scene);
    CHECK(th_run("%s %s > /dev/null 2> %s", twgen, args, err) == 0, "twgen %s", args);
    tw_scene *sc = NULL;
    tw_scene_info info;
    tw_scene_info_defaults(&info);
    CHECK(tw_scene_open(scene, &sc, NULL) == TW_OK && tw_scene_get_info(sc, &info) == TW_OK &&
              info.vertex_count >= 10, "open the baked scene");
    tw_scene_release(sc);
    pline l[16];
    check_tenths("twgen scene 2>file", l, read_lines(err, l, 16), "bake", info.vertex_count);
    CHECK(th_run("%s %s -q > /dev/null 2> %s", twgen, args, err) == 0, "twgen scene -q");
    size_t bytes = 99;
    free(th_slurp(err, &bytes));
    CHECK(bytes == 0, "twgen scene -q: %zu bytes on stderr", bytes);
}

int main(void)
{
    if (!th_tmp_init("tw_cli")) return 1;
    test_lines();
    test_tool();
    test_bake();
    th_run("rm -rf %s", th_tmp_dir);
    return th_finish("test_cli");
}
