/* test_cluster.c — twgen tensor --shard auto under real launchers, as docs/CLUSTER.md runs
 * them: `mpirun -np 3` (Open MPI), GNU `parallel` and a Slurm job array simulated by setting
 * its variables by hand each make the three parts of a small tensor and of a small batch,
 * and `twgen merge` joins them into exactly the bytes of the single-process run; --json
 * names the launcher; every partial, disagreeing or missing environment is refused with a
 * message naming the variables and no output file.  A launcher that is not installed is
 * reported by a SKIP line (scripts/deps.sh installs openmpi-bin and parallel). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "tests/harness.h"
#include "tests/obj_sphere.h"

static char g_twgen[1024];  /* path of build/twgen */
static char g_twsolve[1024]; /* path of build/twsolve */
static char g_dir[1024];   /* scratch directory */

/* The small jobs: one materialized file and a batch of four configurations. */
#define JOB "tensor --family db2 --levels 3 --eps 1e-6 --materialize --precision f32 -q --threads 1"
#define BATCH "tensor --family haar,db2 --levels 2:3 --eps 1e-6 -q --threads 1"
static const char *const g_batch_names[] = {
    "haar-L2-eps1e-06-sep-f64.twt", "haar-L3-eps1e-06-sep-f64.twt",
    "db2-L2-eps1e-06-sep-f64.twt", "db2-L3-eps1e-06-sep-f64.twt"};

/* mpirun as root needs both flags; they are harmless otherwise (2 cores: oversubscribe). */
#define MPIRUN "mpirun --allow-run-as-root --oversubscribe -np 3"

/* Returns the number of times `needle` occurs in file path (0 when unreadable). */
static int count_in_file(const char *path, const char *needle)
{
    FILE *fp = fopen(path, "rb");
    if (!fp) return 0;
    static char buf[1 << 16];
    size_t n = fread(buf, 1, sizeof buf - 1, fp);
    fclose(fp);
    buf[n] = 0;
    int c = 0;
    for (const char *p = buf; (p = strstr(p, needle)) != NULL; p += strlen(needle)) c++;
    return c;
}

/* Returns 1 when launcher `name` is on PATH and can start three processes here (a launcher
 * that cannot, e.g. for want of a network interface in a container, is reported as a SKIP,
 * since nothing of ours ran). */
static int have(const char *name)
{
    if (th_run("command -v %s >/dev/null 2>&1", name) != 0) return 0;
    int ok = !strcmp(name, "mpirun")
                 ? th_run(MPIRUN " true >/dev/null 2>&1") == 0
                 : th_run("seq 3 | parallel --will-cite -n0 -j 3 true >/dev/null 2>&1") == 0;
    if (!ok) printf("SKIP %s: installed but cannot start 3 processes here\n", name);
    return ok;
}

/* Makes the single-process references: D/full.twt and the batch in D/full/. */
static void make_references(void)
{
    CHECK(th_run("%s " JOB " -o %s/full.twt", g_twgen, g_dir) == 0, "single-process file");
    CHECK(th_run("%s " BATCH " --outdir %s/full", g_twgen, g_dir) == 0, "single-process batch");
}

/* Merges parts D/P0.twt D/P1.twt D/P2.twt (pattern P with %d) and compares with full.twt. */
static void check_merged_file(const char *label, const char *stem)
{
    CHECK(th_run("%s merge -q -o %s/%s.merged.twt %s/%s2.twt %s/%s0.twt %s/%s1.twt", g_twgen,
                 g_dir, stem, g_dir, stem, g_dir, stem, g_dir, stem) == 0, "%s: merge", label);
    char a[1200], b[1200];
    snprintf(a, sizeof a, "%s/full.twt", g_dir);
    snprintf(b, sizeof b, "%s/%s.merged.twt", g_dir, stem);
    CHECK(th_same_file(a, b), "%s: merged parts differ from the single-process file", label);
}

/* Merges the three parts of every batch configuration in D/sub and compares each with the
 * single-process batch's file. */
static void check_merged_batch(const char *label, const char *sub)
{
    for (size_t c = 0; c < sizeof g_batch_names / sizeof g_batch_names[0]; c++) {
        const char *n = g_batch_names[c];
        CHECK(th_run("%s merge -q -o %s/%s/%s %s/%s/%s.shard-1-of-3 %s/%s/%s.shard-0-of-3 "
                     "%s/%s/%s.shard-2-of-3", g_twgen, g_dir, sub, n, g_dir, sub, n, g_dir, sub,
                     n, g_dir, sub, n) == 0, "%s: merge %s", label, n);
        char a[1200], b[1200];
        snprintf(a, sizeof a, "%s/full/%s", g_dir, n);
        snprintf(b, sizeof b, "%s/%s/%s", g_dir, sub, n);
        CHECK(th_same_file(a, b), "%s: merged %s differs from the single-process batch", label, n);
    }
    char m[1200];
    for (int k = 0; k < 3; k++) {
        snprintf(m, sizeof m, "%s/%s/manifest.shard-%d-of-3.json", g_dir, sub, k);
        CHECK(access(m, R_OK) == 0, "%s: %s written", label, m);
    }
}

/* Open MPI: mpirun -np 3 runs the three parts of the file and of the batch. */
static void test_mpirun(void)
{
    if (!have("mpirun")) {
        printf("SKIP mpirun: not usable (Debian openmpi-bin; scripts/deps.sh)\n");
        return;
    }
    CHECK(th_run(MPIRUN " %s " JOB " --json --shard auto -o %s/mpi%%d.twt >%s/mpi.json "
                 "2>%s/mpi.err", g_twgen, g_dir, g_dir, g_dir) == 0,
          "mpirun -np 3 twgen tensor --shard auto (see %s/mpi.err)", g_dir);
    char j[1200];
    snprintf(j, sizeof j, "%s/mpi.json", g_dir);
    CHECK(count_in_file(j, "\"shard_source\": \"openmpi\"") == 3,
          "--json of the 3 ranks names openmpi (%d times)",
          count_in_file(j, "\"shard_source\": \"openmpi\""));
    CHECK(count_in_file(j, "\"shard\": [2, 3]") == 1, "rank 2 made part 2 of 3");
    check_merged_file("mpirun", "mpi");
    CHECK(th_run(MPIRUN " %s " BATCH " --shard auto --outdir %s/mpib 2>%s/mpib.err", g_twgen, g_dir,
                 g_dir) == 0, "mpirun -np 3 batch (see %s/mpib.err)", g_dir);
    check_merged_batch("mpirun batch", "mpib");
}

/* GNU parallel: three jobs numbered by PARALLEL_SEQ, the count given as auto:3. */
static void test_parallel(void)
{
    if (!have("parallel")) {
        printf("SKIP parallel: not usable (Debian parallel; scripts/deps.sh)\n");
        return;
    }
    CHECK(th_run("seq 3 | parallel --will-cite -n0 -j 3 %s " JOB " --json --shard auto:3 "
                 "-o %s/par%%d.twt >%s/par.json 2>%s/par.err", g_twgen, g_dir, g_dir, g_dir) == 0,
          "parallel twgen tensor --shard auto:3 (see %s/par.err)", g_dir);
    char j[1200];
    snprintf(j, sizeof j, "%s/par.json", g_dir);
    CHECK(count_in_file(j, "\"shard_source\": \"gnu-parallel\"") == 3,
          "--json of the 3 jobs names gnu-parallel");
    check_merged_file("parallel", "par");
    CHECK(th_run("seq 3 | parallel --will-cite -n0 -j 3 %s " BATCH " --shard auto:3 --outdir "
                 "%s/parb 2>%s/parb.err", g_twgen, g_dir, g_dir) == 0,
          "parallel batch (see %s/parb.err)", g_dir);
    check_merged_batch("parallel batch", "parb");
}

/* A Slurm array --array=4-6 as sbatch would set it, task by task (one array with COUNT and
 * MIN/MAX, the batch with MIN/MAX only). */
static void test_slurm(void)
{
    for (int id = 4; id <= 6; id++) {
        CHECK(th_run("SLURM_ARRAY_TASK_ID=%d SLURM_ARRAY_TASK_COUNT=3 SLURM_ARRAY_TASK_MIN=4 "
                     "SLURM_ARRAY_TASK_MAX=6 %s " JOB " --json --shard auto -o %s/slurm%%d.twt "
                     ">>%s/slurm.json", id, g_twgen, g_dir, g_dir) == 0, "Slurm task %d", id);
        CHECK(th_run("SLURM_ARRAY_TASK_ID=%d SLURM_ARRAY_TASK_MIN=4 SLURM_ARRAY_TASK_MAX=6 %s "
                     BATCH " --shard auto --outdir %s/slurmb", id, g_twgen, g_dir) == 0,
              "Slurm batch task %d", id);
    }
    char j[1200];
    snprintf(j, sizeof j, "%s/slurm.json", g_dir);
    CHECK(count_in_file(j, "\"shard_source\": \"slurm-array\"") == 3,
          "--json names slurm-array");
    CHECK(count_in_file(j, "\"shard\": [0, 3]") == 1 && count_in_file(j, "\"shard\": [2, 3]") == 1,
          "task IDs 4..6 are parts 0..2");
    check_merged_file("Slurm array", "slurm");
    check_merged_batch("Slurm array batch", "slurmb");
    /* --array=0-8:4 (STEP 4): tasks 0, 4, 8 are parts 0, 1, 2 */
    for (int id = 0; id <= 8; id += 4)
        CHECK(th_run("SLURM_ARRAY_TASK_ID=%d SLURM_ARRAY_TASK_COUNT=3 SLURM_ARRAY_TASK_MIN=0 "
                     "SLURM_ARRAY_TASK_MAX=8 SLURM_ARRAY_TASK_STEP=4 %s " JOB " --shard auto "
                     "-o %s/step%%d.twt", id, g_twgen, g_dir) == 0, "Slurm step task %d", id);
    check_merged_file("Slurm array with a step", "step");
}

/* Refusals: env (a shell prefix of assignments) with --shard SHARD must exit 2, print a
 * message holding every string of want (NULL-terminated) and write no file. */
static void refuse(const char *env, const char *shard, const char *const *want)
{
    char err[1200];
    snprintf(err, sizeof err, "%s/refuse.err", g_dir);
    int rc = th_run("%s %s " JOB " --shard %s -o %s/refused%%d.twt 2>%s", env, g_twgen, shard,
                    g_dir, err);
    CHECK(rc == 2, "[%s] --shard %s: exit %d, want 2", env, shard, rc);
    for (const char *const *w = want; *w; w++)
        CHECK(count_in_file(err, *w) > 0, "[%s] --shard %s: message lacks '%s'", env, shard, *w);
    CHECK(th_run("ls %s/refused*.twt >/dev/null 2>&1", g_dir) != 0,
          "[%s] --shard %s: a refused run wrote a file", env, shard);
    th_run("cat %s; rm -f %s/refused*.twt", err, g_dir);
}

static void test_refusals(void)
{
    refuse("", "auto", (const char *const[]){"no launcher found", "SLURM_ARRAY_TASK_ID",
                                             "OMPI_COMM_WORLD_RANK", "PMI_RANK", "PARALLEL_SEQ",
                                             NULL});
    refuse("OMPI_COMM_WORLD_RANK=1", "auto",
           (const char *const[]){"OMPI_COMM_WORLD_RANK=1", "OMPI_COMM_WORLD_SIZE", NULL});
    refuse("OMPI_COMM_WORLD_SIZE=3", "auto",
           (const char *const[]){"OMPI_COMM_WORLD_SIZE=3", "OMPI_COMM_WORLD_RANK", NULL});
    refuse("PMI_RANK=0", "auto", (const char *const[]){"PMI_RANK=0", "PMI_SIZE", NULL});
    refuse("PMI_RANK=3 PMI_SIZE=3", "auto", (const char *const[]){"PMI_RANK=3", "outside", NULL});
    refuse("PMI_RANK=x PMI_SIZE=3", "auto", (const char *const[]){"PMI_RANK='x'", NULL});
    refuse("PMI_RANK=0 PMI_SIZE=0", "auto", (const char *const[]){"PMI_SIZE", NULL});
    refuse("OMPI_COMM_WORLD_RANK=1 OMPI_COMM_WORLD_SIZE=3 PMI_RANK=2 PMI_SIZE=3", "auto",
           (const char *const[]){"disagree", "openmpi", "pmi", NULL});
    refuse("SLURM_ARRAY_TASK_ID=1 SLURM_ARRAY_TASK_COUNT=3 OMPI_COMM_WORLD_RANK=1 "
           "OMPI_COMM_WORLD_SIZE=2", "auto",
           (const char *const[]){"disagree", "slurm-array", "openmpi", NULL});
    refuse("SLURM_ARRAY_TASK_ID=2", "auto",
           (const char *const[]){"SLURM_ARRAY_TASK_ID=2", "SLURM_ARRAY_TASK_COUNT", NULL});
    refuse("SLURM_ARRAY_TASK_COUNT=3", "auto",
           (const char *const[]){"SLURM_ARRAY_TASK_COUNT=3", "SLURM_ARRAY_TASK_ID", NULL});
    refuse("SLURM_ARRAY_TASK_ID=3 SLURM_ARRAY_TASK_COUNT=3", "auto",
           (const char *const[]){"SLURM_ARRAY_TASK_ID=3", "outside", NULL});
    refuse("SLURM_ARRAY_TASK_ID=7 SLURM_ARRAY_TASK_COUNT=3 SLURM_ARRAY_TASK_MIN=1 "
           "SLURM_ARRAY_TASK_MAX=7", "auto", /* --array=1,3,7: not one range */
           (const char *const[]){"SLURM_ARRAY_TASK_COUNT=3", "not one range", NULL});
    refuse("SLURM_ARRAY_TASK_ID=2 SLURM_ARRAY_TASK_MIN=0 SLURM_ARRAY_TASK_MAX=8 "
           "SLURM_ARRAY_TASK_STEP=4", "auto", (const char *const[]){"SLURM_ARRAY_TASK_ID=2",
                                                                   "STEP=4", NULL});
    refuse("PARALLEL_SEQ=2", "auto", (const char *const[]){"PARALLEL_SEQ=2", "auto:N", NULL});
    refuse("PARALLEL_SEQ=4", "auto:3", (const char *const[]){"PARALLEL_SEQ=4", "1..3", NULL});
    refuse("PARALLEL_SEQ=0", "auto:3", (const char *const[]){"PARALLEL_SEQ=0", NULL});
    refuse("OMPI_COMM_WORLD_RANK=1 OMPI_COMM_WORLD_SIZE=4", "auto:3",
           (const char *const[]){"openmpi", "4 parts, not 3", NULL});
    refuse("", "auto:0", (const char *const[]){"auto:N", NULL});
    /* auto with one fixed output name: every part would overwrite it */
    int rc = th_run("OMPI_COMM_WORLD_RANK=0 OMPI_COMM_WORLD_SIZE=3 %s " JOB " --shard auto "
                    "-o %s/fixed.twt 2>/dev/null", g_twgen, g_dir);
    char fixed[1200];
    snprintf(fixed, sizeof fixed, "%s/fixed.twt", g_dir);
    CHECK(rc == 2 && access(fixed, F_OK) != 0, "--shard auto without %%d in -o: exit %d", rc);
}

/* ---- twsolve refine --frames split by --shard ------------------------------------- */

#define FRAMES 4

/* Writes a 32 × 16 lat-long PFM: a sky brighter towards +Y and a blob of peak 3 around
 * (bx, by, bz) (directions need no convention here: the same file makes the observations). */
static void write_light(const char *path, double bx, double by, double bz)
{
    FILE *fp = fopen(path, "wb");
    if (!fp) return;
    int w = 32, h = 16;
    fprintf(fp, "PF\n%d %d\n-1.0\n", w, h);
    for (int y = h - 1; y >= 0; y--)
        for (int x = 0; x < w; x++) {
            double th = M_PI * (y + 0.5) / h, ph = 2 * M_PI * (x + 0.5) / w;
            double d[3] = {sin(th) * sin(ph), cos(th), sin(th) * cos(ph)};
            double e = (d[0] - bx) * (d[0] - bx) + (d[1] - by) * (d[1] - by) +
                       (d[2] - bz) * (d[2] - bz);
            double sky = 0.3 + 0.3 * fmax(d[1], 0), b = 3 * exp(-e / 0.1);
            float px[3] = {(float)(sky + b), (float)(sky + 0.5 * b), (float)(sky + 0.2 * b)};
            fwrite(px, 4, 3, fp);
        }
    fclose(fp);
}

/* Bakes D/s.tws (a sphere, cube res 4, Haar, two views) and writes the per-vertex
 * observations D/fFFF_vV.ply of FRAMES frames under lights moving round the sphere;
 * returns 0 or -1. */
static int make_frames(void)
{
    char p[1200];
    snprintf(p, sizeof p, "%s/sphere.obj", g_dir);
    FILE *fp = fopen(p, "w");
    if (!fp) return -1;
    th_obj_sphere(fp, 8, 12);
    fclose(fp);
    if (th_run("%s scene %s --domain cube --res 4 --brdf ggx:0.3 --camera 0,0.5,4:0,0,0 "
               "--camera 4,0.5,0:0,0,0 --rays-per-texel 4 --reference-level 0 --threads 1 -q "
               "-o %s/s.tws", g_twgen, p, g_dir))
        return -1;
    for (int f = 0; f < FRAMES; f++) {
        double a = 2 * M_PI * f / FRAMES;
        snprintf(p, sizeof p, "%s/light%d.pfm", g_dir, f);
        write_light(p, 0.8 * cos(a), 0.6, 0.8 * sin(a));
        for (int v = 0; v < 2; v++)
            if (th_run("%s render --scene %s/s.tws --light %s --view %d --path haar --threads 1 "
                       "-q --vertices %s/f%03d_v%d.ply", g_twsolve, g_dir, p, v, g_dir, f, v))
                return -1;
    }
    return 0;
}

/* The refine command of the frames, writing its lights to D/SUB/light%d.exr. */
#define REFINE "%s refine --scene %s/s.tws --frames 4 --observed-vertices '%s/f%%03d_v%%d.ply' " \
               "--views 0,1 --threads 1 -q -o %s/%s/light%%d.exr"

/* Checks that D/SUB holds frame f's light (EXR and PNG) byte-identical to D/one's, for
 * every frame. */
static void check_lights(const char *label, const char *sub)
{
    for (int f = 0; f < FRAMES; f++)
        for (int png = 0; png < 2; png++) {
            char a[1200], b[1200];
            snprintf(a, sizeof a, "%s/one/light%d.%s", g_dir, f, png ? "png" : "exr");
            snprintf(b, sizeof b, "%s/%s/light%d.%s", g_dir, sub, f, png ? "png" : "exr");
            CHECK(th_same_file(a, b), "%s: %s differs from the single-process %s", label, b, a);
        }
}

static void test_refine_frames(void)
{
    if (make_frames()) {
        CHECK(0, "bake and observations of the frames");
        return;
    }
    th_run("mkdir -p %s/one %s/warm %s/slurm %s/mpi %s/par %s/bad", g_dir, g_dir, g_dir, g_dir,
           g_dir, g_dir);
    CHECK(th_run(REFINE " --independent-frames", g_twsolve, g_dir, g_dir, g_dir, "one") == 0,
          "single-process refine of 4 frames");
    CHECK(th_run(REFINE, g_twsolve, g_dir, g_dir, g_dir, "warm") == 0, "warm-started refine");
    /* Slurm array 0-2 (3 parts of 4 frames: blocks 0 | 1 | 2,3), one task at a time: each
     * writes its frames only */
    int only_own = 1;
    for (int id = 0; id < 3; id++) {
        CHECK(th_run("SLURM_ARRAY_TASK_ID=%d SLURM_ARRAY_TASK_COUNT=3 " REFINE
                     " --independent-frames --shard auto --json >%s/slurm/out%d.json", id, g_twsolve, g_dir,
                     g_dir, g_dir, "slurm", g_dir, id) == 0, "refine Slurm task %d", id);
        for (int f = 0; f < FRAMES; f++) {
            char e[1200];
            snprintf(e, sizeof e, "%s/slurm/light%d.exr", g_dir, f);
            int lo = id * FRAMES / 3, should = f < (id + 1) * FRAMES / 3;
            if ((access(e, F_OK) == 0) != should) only_own = 0;
            (void)lo;
        }
    }
    CHECK(only_own, "each Slurm task wrote the lights of its own frames only");
    char j[1200];
    snprintf(j, sizeof j, "%s/slurm/out2.json", g_dir);
    CHECK(count_in_file(j, "\"shard\": [2, 3], \"shard_source\": \"slurm-array\"") == 1 &&
          count_in_file(j, "\"frame\": 2") == 1 && count_in_file(j, "\"frame\": 3") == 1 &&
          count_in_file(j, "\"frames\": 2") == 1, "task 2's --json: part 2 of 3, frames 2 and 3");
    check_lights("refine, Slurm array", "slurm");
    if (have("mpirun")) {
        CHECK(th_run(MPIRUN " " REFINE " --independent-frames --shard auto 2>%s/mpi.err",
                     g_twsolve, g_dir, g_dir, g_dir, "mpi", g_dir) == 0, "mpirun refine");
        check_lights("refine, mpirun -np 3", "mpi");
    } else {
        printf("SKIP mpirun refine: not usable\n");
    }
    if (have("parallel")) {
        CHECK(th_run("seq 3 | parallel --will-cite -n0 -j 3 " REFINE " --independent-frames "
                     "--shard auto:3 2>%s/par.err", g_twsolve, g_dir, g_dir, g_dir, "par",
                     g_dir) == 0, "parallel refine");
        check_lights("refine, GNU parallel", "par");
    } else {
        printf("SKIP parallel refine: not usable\n");
    }
    /* the warm start chains frames within a part: a part's first frame starts from the
     * roots, later ones from the frame before (frame 3 after frame 2 in part 2 of 3, as in
     * the single run); refusals */
    CHECK(th_run(REFINE " --shard 0/5 2>/dev/null", g_twsolve, g_dir, g_dir, g_dir, "bad") == 2,
          "--shard with more parts than frames is refused");
    CHECK(th_run("%s refine --scene %s/s.tws --observed-vertices %s/f000_v0.ply,%s/f000_v1.ply "
                 "--shard 0/2 -q --json >/dev/null 2>&1", g_twsolve, g_dir, g_dir, g_dir) == 2,
          "--shard without --frames is refused");
    CHECK(th_run(REFINE " --shard 1/2 --trace %s/bad/t.csv 2>/dev/null", g_twsolve, g_dir, g_dir,
                 g_dir, "bad", g_dir) == 2, "--shard with a --trace without %%d is refused");
    CHECK(th_run("ls %s/bad/* >/dev/null 2>&1", g_dir) != 0, "refused runs wrote nothing");
}

int main(void)
{
    const char *b = getenv("B");
    snprintf(g_twgen, sizeof g_twgen, "%s/%s/twgen",
             getenv("TW_REPO_ROOT") ? getenv("TW_REPO_ROOT") : ".", b ? b : "build");
    snprintf(g_twsolve, sizeof g_twsolve, "%s/%s/twsolve",
             getenv("TW_REPO_ROOT") ? getenv("TW_REPO_ROOT") : ".", b ? b : "build");
    snprintf(g_dir, sizeof g_dir, "/tmp/tw_cluster.%d", (int)getpid());
    if (access(g_twgen, X_OK) != 0) {
        CHECK(0, "%s not built", g_twgen);
        return th_finish("test_cluster");
    }
    /* a launcher around `make check` itself must not leak into the runs */
    static const char *const vars[] = {
        "SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_COUNT", "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_MAX", "SLURM_ARRAY_TASK_STEP", "OMPI_COMM_WORLD_RANK",
        "OMPI_COMM_WORLD_SIZE", "PMI_RANK", "PMI_SIZE", "PARALLEL_SEQ"};
    for (size_t v = 0; v < sizeof vars / sizeof vars[0]; v++) unsetenv(vars[v]);
    th_run("rm -rf %s && mkdir -p %s", g_dir, g_dir);
    make_references();
    test_refusals();
    test_slurm();
    test_mpirun();
    test_parallel();
    test_refine_frames();
    if (!th_fail_count) th_run("rm -rf %s", g_dir);
    else printf("kept %s for inspection\n", g_dir);
    return th_finish("test_cluster");
}
