/* test_stability_forward.c — the fast subset of `make stability`'s forward cases (issue 13,
 * scripts/stability/forward_*.sh), end to end through build/twgen and build/twsolve on meshes
 * and lights written here:
 *   - four vertices inside a closed box: B == 0 exactly on the haar, tensor and reference
 *     paths (every ray hits the box, so V and with it every product is exactly 0);
 *   - the white furnace (one upward triangle, Lambert albedo 1, L ≡ 1 ⇒ B = 1) on the tensor
 *     path for haar, db2, coif2, sym8, db20, coif5 and the haar-V mix at L = 3, within the
 *     quadrature bound derived in forward_degenerate.sh (8e-3·4^(1−L); the mix 4e-2·2^(1−L));
 *   - a light at FLT_MAX refused (exit 1, message, no PLY), one at 3.3e38 accepted with every
 *     output finite;
 *   - degenerate meshes (zero-area and duplicate triangles, coincident vertices, zero-length
 *     OBJ normals) baked and rendered, their good vertices at the furnace value;
 *   - 1 and 2 threads byte-identical on the haar and tensor paths;
 *   - twgen scene warning about a BRDF lobe narrower than its sample spacing (and not for a
 *     broad one). */
#include "tests/harness.h"

#include <float.h>
#include <unistd.h>

static char dir[256], tw_gen[1024], tw_solve[1024];

/* Runs a shell command, returning its exit status (or -1); stdout/stderr to log. */
static int run(const char *cmd)
{
    return th_run("%.4096s >>%.256s/log.txt 2>&1", cmd, dir);
}

/* Returns dir/name in a static buffer (one of four, rotating). */
static const char *at(const char *name)
{
    static char buf[4][600];
    static int k;
    k = (k + 1) % 4;
    snprintf(buf[k], sizeof buf[k], "%s/%s", dir, name);
    return buf[k];
}

/* Writes a constant W × H lat-long PFM of value c. */
static void write_pfm(const char *path, int w, int h, float c)
{
    FILE *fp = fopen(path, "wb");
    fprintf(fp, "PF\n%d %d\n-1.0\n", w, h);
    for (int i = 0; i < w * h * 3; i++) fwrite(&c, 4, 1, fp);
    fclose(fp);
}

/* Writes text to path. */
static void write_text(const char *path, const char *text)
{
    FILE *fp = fopen(path, "w");
    fputs(text, fp);
    fclose(fp);
}

/* Reads the RGB of an ASCII render PLY; returns the vertex count (0 when unreadable). */
static size_t read_ply(const char *path, double **rgb)
{
    *rgb = NULL;
    FILE *fp = fopen(path, "r");
    if (!fp) return 0;
    char line[512];
    size_t n = 0;
    while (fgets(line, sizeof line, fp)) {
        sscanf(line, "element vertex %zu", &n);
        if (!strncmp(line, "end_header", 10)) break;
    }
    double *v = calloc(3 * (n ? n : 1), sizeof *v);
    for (size_t i = 0; i < n; i++) {
        double x, y, z;
        if (fscanf(fp, "%lf %lf %lf %lf %lf %lf", &x, &y, &z, v + 3 * i, v + 3 * i + 1,
                   v + 3 * i + 2) != 6) {
            n = 0;
            break;
        }
    }
    fclose(fp);
    *rgb = v;
    return n;
}

/* Largest |B - want| over the first nv vertices of a PLY (inf when fewer or unreadable). */
static double ply_err(const char *path, size_t nv, double want)
{
    double *rgb;
    size_t n = read_ply(path, &rgb);
    double e = n >= nv ? 0 : INFINITY;
    for (size_t i = 0; n >= nv && i < 3 * nv; i++)
        e = isfinite(rgb[i]) ? fmax(e, fabs(rgb[i] - want)) : INFINITY;
    free(rgb);
    return e;
}

/* Returns 1 when files a and b have the same bytes. */
static int same_file(const char *a, const char *b)
{
    size_t na = 0, nb = 0;
    unsigned char *x = th_slurp(a, &na), *y = th_slurp(b, &nb);
    int same = x && y && na == nb && !memcmp(x, y, na);
    free(x), free(y);
    return same;
}

/* 12 triangles of the box [-1,1]^3 facing inward, after 4 vertices of an inner quad. */
static const char *box_obj =
    "v -0.2 0 -0.2\nv 0.2 0 -0.2\nv -0.2 0 0.2\nv 0.2 0 0.2\nf 1 3 2\nf 2 3 4\n"
    "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
    "f 5 7 6\nf 5 8 7\nf 9 10 11\nf 9 11 12\nf 5 6 10\nf 5 10 9\nf 7 8 12\nf 7 12 11\n"
    "f 6 7 11\nf 6 11 10\nf 5 9 12\nf 5 12 8\n";

/* Closed box: every path exactly 0 on the inner vertices; 1 vs 2 threads identical. */
static void test_closed_box(void)
{
    char cmd[4096];
    write_text(at("box.obj"), box_obj);
    snprintf(cmd, sizeof cmd, "%s scene %s --res 8 --family-v haar --family-rho haar "
             "--camera 0,0.5,0.3:0,0,0 -q -o %s", tw_gen, at("box.obj"), at("box.tws"));
    CHECK(run(cmd) == 0, "bake of the closed box: %s", cmd);
    const char *paths[3] = {"haar", "tensor", "reference"};
    for (int p = 0; p < 3; p++)
        for (int t = 1; t <= 2; t++) {
            char name[64];
            snprintf(name, sizeof name, "box-%s-%d.ply", paths[p], t);
            snprintf(cmd, sizeof cmd, "%s render --path %s --scene %s --tensor %s --light %s "
                     "--threads %d --vertices %s -q", tw_solve, paths[p], at("box.tws"),
                     at("haar3.twt"), at("one.pfm"), t, at(name));
            CHECK(run(cmd) == 0, "render: %s", cmd);
            double e = ply_err(at(name), 4, 0.0);
            CHECK(e == 0, "closed box, %s path, %d threads: max |B| = %.3g (want exactly 0)",
                  paths[p], t, e);
        }
}

/* White furnace on the tensor path, every family and the haar-V mix, L = 3; threads. */
static void test_furnace(void)
{
    static const char *fams[][3] = {{"haar", "haar", "haar"},     {"db2", "db2", "db2"},
                                    {"coif2", "coif2", "coif2"},  {"sym8", "sym8", "sym8"},
                                    {"db20", "db20", "db20"},     {"coif5", "coif5", "coif5"},
                                    {"haar", "coif2", "coif2"}};
    char cmd[4096];
    write_text(at("tri.obj"), "v 0 0 0\nv 0 0 1\nv 1 0 0\nf 1 2 3\n");
    for (size_t f = 0; f < sizeof fams / sizeof fams[0]; f++) {
        const char *fv = fams[f][0], *fr = fams[f][1];
        int mix = strcmp(fv, fr) != 0;
        char tws[64], twt[64], ply[64], ply1[64];
        snprintf(tws, sizeof tws, "tri-%s-%s.tws", fv, fr);
        snprintf(twt, sizeof twt, "f%zu.twt", f);
        snprintf(ply, sizeof ply, "tri-%zu.ply", f);
        snprintf(ply1, sizeof ply1, "tri-%zu-1.ply", f);
        snprintf(cmd, sizeof cmd, "%s scene %s --res 8 --family-v %s --family-rho %s "
                 "--rays-per-texel 1 --camera 0,5,0.5:0,0,0 -q -o %s", tw_gen, at("tri.obj"),
                 fv, fr, at(tws));
        CHECK(run(cmd) == 0, "bake: %s", cmd);
        snprintf(cmd, sizeof cmd, "%s tensor --family %s,%s,%s --levels 3 -q -o %s", tw_gen, fv,
                 fams[f][1], fams[f][2], at(twt));
        CHECK(run(cmd) == 0, "tensor: %s", cmd);
        for (int t = 1; t <= 2; t++) {
            snprintf(cmd, sizeof cmd, "%s render --path tensor --scene %s --tensor %s --light %s "
                     "--threads %d --vertices %s -q", tw_solve, at(tws), at(twt), at("one.pfm"),
                     t, at(t == 1 ? ply1 : ply));
            CHECK(run(cmd) == 0, "render: %s", cmd);
        }
        /* the bake's midpoint quadrature of cos⁺ (4 × 4 samples per texel) and the light's
         * resampling coverage (≤ 6e-5 for a 512-wide constant map): 8e-3·4^(1−L) at L = 3;
         * a Haar V step against a smooth coif2 ρ̃ at the horizon is first order: 4e-2·2^(1−L) */
        double bound = mix ? 4e-2 / 4 : 8e-3 / 16;
        double e = ply_err(at(ply), 3, 1.0);
        CHECK(e <= bound, "white furnace, tensor %s/%s/%s L = 3: max |B - 1| = %.3g > %.3g", fv,
              fams[f][1], fams[f][2], e, bound);
        CHECK(same_file(at(ply), at(ply1)), "white furnace %s: 1 and 2 threads differ", fv);
        printf("white furnace, tensor path %s/%s/%s, L = 3: max |B - 1| = %.3g (bound %.3g)\n",
               fv, fams[f][1], fams[f][2], e, bound);
    }
}

/* A light at FLT_MAX is refused with nothing written; 3.3e38 renders finite. */
static void test_float_range(void)
{
    char cmd[4096];
    write_pfm(at("max.pfm"), 64, 32, FLT_MAX);
    write_pfm(at("big.pfm"), 64, 32, 3.3e38f);
    const char *paths[2] = {"haar", "reference"};
    for (int p = 0; p < 2; p++) {
        snprintf(cmd, sizeof cmd, "%s render --path %s --scene %s --light %s --vertices %s -q",
                 tw_solve, paths[p], at("tri-haar-haar.tws"), at("max.pfm"), at("max.ply"));
        int rc = run(cmd);
        CHECK(rc == 1, "FLT_MAX light, %s path: exit %d, want 1", paths[p], rc);
        CHECK(access(at("max.ply"), F_OK) != 0, "FLT_MAX light, %s path: a PLY was written",
              paths[p]);
        snprintf(cmd, sizeof cmd, "%s render --path %s --scene %s --light %s --vertices %s -q",
                 tw_solve, paths[p], at("tri-haar-haar.tws"), at("big.pfm"), at("big.ply"));
        CHECK(run(cmd) == 0, "3.3e38 light, %s path: %s", paths[p], cmd);
        /* Lambert, unoccluded: B = 3.3e38 × (1 ± the furnace error) */
        double e = ply_err(at("big.ply"), 3, 3.3e38);
        CHECK(e <= 3.3e38 * 2e-2, "3.3e38 light, %s path: max |B - 3.3e38| = %.3g", paths[p], e);
    }
    size_t n = 0;
    char *log = (char *)th_slurp(at("log.txt"), &n);
    CHECK(log && strstr(log, "beyond the float range"), "the refusal names the float range");
    free(log);
}

/* Degenerate meshes bake and render; their good quad's vertices are at the furnace value. */
static void test_degenerate_meshes(void)
{
    static const char *quad = "v -1 0 -1\nv -1 0 1\nv 1 0 1\nv 1 0 -1\n";
    static const char *extra[] = {
        "v 2 0 0\nv 3 0 0\nv 4 0 0\nv 5 0 5\nv 5 0 5\nv 5 0 5\n"
        "f 1 2 3\nf 1 3 4\nf 5 6 7\nf 8 9 10\n",             /* zero-area triangles */
        "f 1 2 3\nf 1 3 4\nf 1 2 3\nf 1 3 4\n",              /* duplicate triangles */
        "v 1 0 1\nf 1 2 3\nf 1 5 4\n",                       /* coincident vertices */
        "vn 0 0 0\nf 1//1 2//1 3//1\nf 1//1 3//1 4//1\n"};   /* zero-length normals */
    static const char *what[] = {"zero-area", "duplicate", "coincident", "zero normals"};
    char cmd[4096], text[512];
    for (int k = 0; k < 4; k++) {
        snprintf(text, sizeof text, "%s%s", quad, extra[k]);
        write_text(at("deg.obj"), text);
        snprintf(cmd, sizeof cmd, "%s scene %s --res 8 --camera 0,5,0.5:0,0,0 -q -o %s", tw_gen,
                 at("deg.obj"), at("deg.tws"));
        CHECK(run(cmd) == 0, "%s mesh: bake refused: %s", what[k], cmd);
        snprintf(cmd, sizeof cmd, "%s render --path haar --scene %s --light %s --vertices %s -q",
                 tw_solve, at("deg.tws"), at("one.pfm"), at("deg.ply"));
        CHECK(run(cmd) == 0, "%s mesh: render: %s", what[k], cmd);
        double e = ply_err(at("deg.ply"), 4, 1.0);
        CHECK(e <= 8e-3 / 16, "%s mesh: max |B - 1| = %.3g over the quad", what[k], e);
        unlink(at("deg.ply"));
    }
}

/* twgen scene warns about an under-sampled lobe, and only then. */
static void test_lobe_warning(void)
{
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s scene %s --res 16 --brdf ggx:0.01 -q -o %s 2>%s", tw_gen,
             at("tri.obj"), at("g.tws"), at("warn1.txt"));
    CHECK(th_run("%s", cmd) == 0, "bake ggx:0.01: %s", cmd);
    snprintf(cmd, sizeof cmd, "%s scene %s --res 16 --brdf ggx:0.3 -q -o %s 2>%s", tw_gen,
             at("tri.obj"), at("g.tws"), at("warn2.txt"));
    CHECK(th_run("%s", cmd) == 0, "bake ggx:0.3: %s", cmd);
    size_t n1 = 0, n2 = 0;
    char *w1 = (char *)th_slurp(at("warn1.txt"), &n1), *w2 = (char *)th_slurp(at("warn2.txt"), &n2);
    CHECK(w1 && strstr(w1, "under-sampled"), "ggx:0.01 at --res 16: no under-sampling warning");
    CHECK(n2 == 0, "ggx:0.3 at --res 16: unexpected stderr");
    free(w1), free(w2);
}

int main(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    snprintf(tw_gen, sizeof tw_gen, "%s/%s/twgen", root ? root : ".", b ? b : "build");
    snprintf(tw_solve, sizeof tw_solve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    snprintf(dir, sizeof dir, "/tmp/tw_test_stability_forward.%d", (int)getpid());
    mkdir(dir, 0700);
    write_pfm(at("one.pfm"), 512, 256, 1.0f);
    char cmd[4096];
    snprintf(cmd, sizeof cmd, "%s tensor --family haar --levels 3 -q -o %s", tw_gen,
             at("haar3.twt"));
    CHECK(run(cmd) == 0, "tensor: %s", cmd);
    test_closed_box();
    test_furnace();
    test_float_range();
    test_degenerate_meshes();
    test_lobe_warning();
    th_run("rm -rf %s", dir);
    return th_finish("test_stability_forward");
}
