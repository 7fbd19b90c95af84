/* test_render_cli.c — `twsolve render` and `twsolve bench` end to end on a scene baked here
 * (build/twgen scene on a unit sphere written by the test, a constant light written as PFM
 * by hand): the white furnace on every path (haar, tensor, reference: B ≡ 1 on a convex
 * Lambertian albedo-1 surface under L ≡ 1; tensors from the generator library), the tensor
 * path equal to the Haar tree, identical output for 1 and 2 threads, the image outputs, the
 * bench outputs, and bad inputs (mismatched tensor, missing file, NaN pixel, bad flag)
 * failing with a message, the right exit status and no output file. */
#include "tests/harness.h"

#include <unistd.h>

#include "tests/render_tensor_util.h"

static char dir[256], tw_gen[1024], tw_solve[1024];

/* Runs a shell command, returning its exit status (or -1); stdout/stderr to log. */
static int run(const char *cmd)
{
    return th_run("%.4096s >>%.256s/log.txt 2>&1", cmd, dir);
}

/* Returns 1 when path exists. */
static int exists(const char *path)
{
    return access(path, F_OK) == 0;
}

/* Writes a UV sphere of radius 1 (rings × segments) as OBJ with exact outward normals
 * (vn = position) on every corner, quads and triangles. */
static void write_sphere(const char *path, int rings, int segs)
{
    FILE *fp = fopen(path, "w");
    fprintf(fp, "v 0 1 0\nvn 0 1 0\n");
    for (int r = 1; r < rings; r++)
        for (int s = 0; s < segs; s++) {
            double th = M_PI * r / rings, ph = 2 * M_PI * s / segs;
            double x = sin(th) * cos(ph), y = cos(th), z = sin(th) * sin(ph);
            fprintf(fp, "v %.9f %.9f %.9f\nvn %.9f %.9f %.9f\n", x, y, z, x, y, z);
        }
    fprintf(fp, "v 0 -1 0\nvn 0 -1 0\n");
    int south = 2 + (rings - 1) * segs;
    for (int s = 0; s < segs; s++) {
        int p = 2 + (s + 1) % segs, q = 2 + s;
        fprintf(fp, "f 1//1 %d//%d %d//%d\n", p, p, q, q);
    }
    for (int r = 0; r < rings - 2; r++)
        for (int s = 0; s < segs; s++) {
            int a = 2 + r * segs + s, b = 2 + r * segs + (s + 1) % segs;
            fprintf(fp, "f %d//%d %d//%d %d//%d %d//%d\n", a, a, b, b, b + segs, b + segs,
                    a + segs, a + segs);
        }
    for (int s = 0; s < segs; s++) {
        int base = 2 + (rings - 2) * segs, p = base + s, q = base + (s + 1) % segs;
        fprintf(fp, "f %d//%d %d//%d %d//%d\n", p, p, q, q, south, south);
    }
    fclose(fp);
}

/* Writes a W × H colour PFM of constant value c (little-endian), one pixel set to bad. */
static void write_pfm(const char *path, int w, int h, float c, int nan_at)
{
    FILE *fp = fopen(path, "wb");
    fprintf(fp, "PF\n%d %d\n-1.0\n", w, h);
    for (int i = 0; i < w * h * 3; i++) {
        float v = i == nan_at ? NAN : c;
        fwrite(&v, 4, 1, fp);
    }
    fclose(fp);
}

/* Reads the red/green/blue (and positions, if pos is not NULL) of a PLY written by twsolve
 * render; returns the vertex count. */
static size_t read_ply(const char *path, double **rgb, double **pos)
{
    FILE *fp = fopen(path, "r");
    char line[512];
    size_t n = 0;
    *rgb = NULL;
    if (!fp) return 0;
    while (fgets(line, sizeof line, fp)) {
        sscanf(line, "element vertex %zu", &n);
        if (!strncmp(line, "end_header", 10)) break;
    }
    *rgb = malloc(3 * (n ? n : 1) * sizeof **rgb);
    if (pos) *pos = malloc(3 * (n ? n : 1) * sizeof **pos);
    for (size_t v = 0; v < n; v++) {
        double x, y, z;
        if (fscanf(fp, "%lf %lf %lf %lf %lf %lf", &x, &y, &z, &(*rgb)[3 * v], &(*rgb)[3 * v + 1],
                   &(*rgb)[3 * v + 2]) != 6) {
            n = v;
            break;
        }
        if (pos) (*pos)[3 * v] = x, (*pos)[3 * v + 1] = y, (*pos)[3 * v + 2] = z;
    }
    fclose(fp);
    return n;
}

int main(void)
{
    const char *root = getenv("TW_REPO_ROOT"), *b = getenv("B");
    snprintf(tw_gen, sizeof tw_gen, "%s/%s/twgen", root ? root : ".", b ? b : "build");
    snprintf(tw_solve, sizeof tw_solve, "%s/%s/twsolve", root ? root : ".", b ? b : "build");
    snprintf(dir, sizeof dir, "/tmp/tw_test_render_cli.%d", (int)getpid());
    mkdir(dir, 0700);
    char cmd[4096], p1[512], p2[512], p3[512];
    snprintf(p1, sizeof p1, "%s/sphere.obj", dir);
    write_sphere(p1, 12, 24);
    snprintf(p2, sizeof p2, "%s/one.pfm", dir);
    write_pfm(p2, 64, 32, 1.0f, -1);
    snprintf(p3, sizeof p3, "%s/nan.pfm", dir);
    write_pfm(p3, 64, 32, 1.0f, 3 * (5 * 64 + 7) + 1);
    /* bake: haar V and ρ, L = 3 (8×8 faces), reference at L = 4 */
    snprintf(cmd, sizeof cmd, "%s scene %s --domain cube --res 8 --family-v haar --family-rho haar "
             "--brdf lambert:1 --camera 0,0,4:0,0,0 --rays-per-texel 4 --reference-level 4 -q "
             "-o %s/s.tws", tw_gen, p1, dir);
    int rc = run(cmd);
    CHECK(rc == 0, "bake failed (%d): %s", rc, cmd);
    free(make_tensor(dir, "h.twt", "haar", 3, TW_TENSOR_SEPARABLE));
    free(make_tensor(dir, "d.twt", "db2", 3, TW_TENSOR_SEPARABLE));

    const char *paths[3] = {"haar", "tensor", "reference"};
    double *res[3] = {NULL, NULL, NULL};
    size_t nres[3] = {0, 0, 0};
    for (int p = 0; p < 3; p++) {
        snprintf(cmd, sizeof cmd, "%s render --path %s --scene %s/s.tws --light %s --tensor %s/h.twt "
                 "--vertices %s/%s.ply -o %s/%s.exr --width 64 --height 48 --threads 2 -q",
                 tw_solve, paths[p], dir, p2, dir, dir, paths[p], dir, paths[p]);
        CHECK(run(cmd) == 0, "render --path %s failed: %s", paths[p], cmd);
        char ply[600], png[600], exr[600];
        snprintf(ply, sizeof ply, "%s/%s.ply", dir, paths[p]);
        snprintf(exr, sizeof exr, "%s/%s.exr", dir, paths[p]);
        snprintf(png, sizeof png, "%s/%s.png", dir, paths[p]);
        CHECK(exists(exr) && exists(png), "%s: image outputs written", paths[p]);
        double *pos = NULL;
        nres[p] = read_ply(ply, &res[p], &pos);
        CHECK(nres[p] == 2 + 11 * 24, "%s: PLY has %zu vertices", paths[p], nres[p]);
        /* front-facing vertices (n·ω_o > 0.1, n = p on the unit sphere, eye (0,0,4)) see
         * B = 1; back-facing ones B = 0 (the BRDF is 0 with the viewer below the horizon) */
        double worst = 0, back = 0;
        size_t front = 0;
        for (size_t v = 0; v < nres[p]; v++) {
            const double *x = pos + 3 * v;
            double wo[3] = {-x[0], -x[1], 4 - x[2]};
            double len = sqrt(wo[0] * wo[0] + wo[1] * wo[1] + wo[2] * wo[2]);
            double c = (x[0] * wo[0] + x[1] * wo[1] + x[2] * wo[2]) / len;
            for (int ch = 0; ch < 3; ch++) {
                if (c > 0.1) worst = fmax(worst, fabs(res[p][3 * v + ch] - 1));
                else if (c < -0.1) back = fmax(back, fabs(res[p][3 * v + ch]));
            }
            front += c > 0.1;
        }
        CHECK(front > 50, "%s: %zu front-facing vertices", paths[p], front);
        CHECK(worst < 2e-2, "white furnace, %s path: max |B - 1| = %.3g", paths[p], worst);
        CHECK(back == 0, "%s: back-facing vertices are black (max %.3g)", paths[p], back);
        printf("white furnace via twsolve render, %s path (cube L=3): max |B - 1| = %.2e over "
               "%zu front-facing vertices\n", paths[p], worst, front);
        free(pos);
    }
    if (nres[0] && nres[0] == nres[1]) {
        double d = 0;
        for (size_t e = 0; e < 3 * nres[0]; e++) d = fmax(d, fabs(res[0][e] - res[1][e]));
        CHECK(d < 1e-6, "tensor path = haar tree via the CLI (max diff %.3g)", d);
    }
    /* threads 1 vs 2: byte-identical PLY */
    snprintf(cmd, sizeof cmd, "%s render --path tensor --scene %s/s.tws --light %s --tensor %s/h.twt "
             "--vertices %s/t1.ply --threads 1 -q", tw_solve, dir, p2, dir, dir);
    CHECK(run(cmd) == 0, "render threads 1");
    char a[600], c2[600];
    snprintf(a, sizeof a, "%s/t1.ply", dir);
    snprintf(c2, sizeof c2, "%s/tensor.ply", dir);
    char *s1 = (char *)th_slurp(a, NULL), *s2 = (char *)th_slurp(c2, NULL);
    CHECK(s1 && s2 && !strcmp(s1, s2), "threads 1 and 2: identical PLY");
    free(s1), free(s2);
    /* the same for the Haar path (its node merge per vertex) */
    snprintf(cmd, sizeof cmd, "%s render --path haar --scene %s/s.tws --light %s "
             "--vertices %s/h1.ply --threads 1 -q", tw_solve, dir, p2, dir);
    CHECK(run(cmd) == 0, "render haar threads 1");
    snprintf(a, sizeof a, "%s/h1.ply", dir);
    snprintf(c2, sizeof c2, "%s/haar.ply", dir);
    s1 = (char *)th_slurp(a, NULL), s2 = (char *)th_slurp(c2, NULL);
    CHECK(s1 && s2 && !strcmp(s1, s2), "haar path, threads 1 and 2: identical PLY");
    free(s1), free(s2);
    /* JSON summary */
    snprintf(cmd, sizeof cmd, "%s render --path tensor --scene %s/s.tws --light %s --tensor %s/h.twt "
             "--json > %s/out.json", tw_solve, dir, p2, dir, dir);
    CHECK(system(cmd) == 0, "render --json");
    snprintf(a, sizeof a, "%s/out.json", dir);
    s1 = (char *)th_slurp(a, NULL);
    CHECK(s1 && strstr(s1, "\"bytes_decompressed\": ") && strstr(s1, "\"tensor_file_bytes\": "),
          "json names bytes decompressed and file size: %s", s1 ? s1 : "(none)");
    const char *cj = s1 ? strstr(s1, "\"cells\": ") : NULL;
    CHECK(cj && strtoull(cj + 9, NULL, 10) > 0, "json: the tensor path counts cells of M: %s",
          s1 ? s1 : "(none)");
    free(s1);
    /* twsolve bench: 2 runs × 2 V budgets × 1 × 2 light budgets = 8 rows; the unbudgeted
     * Haar rows match the furnace (error vs reference < 2e-2); CSV, table and SVG written */
    snprintf(cmd, sizeof cmd, "%s bench -q --light %s --run %s/s.tws:haar --run %s/s.tws:%s/h.twt "
             "--budget-v 4,0 --budget-l 8,0 --min-seconds 0 --csv %s/b.csv --table %s/b.md "
             "--svg %s/b.svg", tw_solve, p2, dir, dir, dir, dir, dir, dir);
    CHECK(run(cmd) == 0, "bench ran: %s", cmd);
    snprintf(a, sizeof a, "%s/b.csv", dir);
    s1 = (char *)th_slurp(a, NULL);
    size_t lines = 0;
    for (const char *q = s1 ? s1 : ""; *q; q++) lines += *q == '\n';
    CHECK(lines == 1 + 8, "bench CSV has a header and 8 rows (%zu lines)", lines);
    if (s1) {
        /* field 21 is rel_rms; the budget-0 rows (v 0, l 0) are the furnace */
        int furnace_rows = 0;
        for (char *line = strtok(s1, "\n"); line; line = strtok(NULL, "\n")) {
            char *f[32];
            int nf = 0;
            for (char *c = line; nf < 32;) {
                f[nf++] = c;
                c = strchr(c, ',');
                if (!c) break;
                *c++ = 0;
            }
            if (nf < 25 || strcmp(f[8], "0") || strcmp(f[10], "0")) continue;
            furnace_rows++;
            CHECK(atof(f[21]) < 2e-2, "bench furnace row error %s", f[21]);
        }
        CHECK(furnace_rows == 2, "bench: %d unbudgeted rows", furnace_rows);
    }
    free(s1);
    /* two rows of one (light budget, ε) group with the same selection (V budget 0 twice):
     * each reports the blocks its own contraction needs, not what the first row left in the
     * handle's cache, so both carry the same nonzero counts; the compressed bytes are a part
     * of the file.  Fields: 22 blocks_read, 23 blocks_total, 24 bytes_compressed,
     * 25 bytes_decompressed, 26 tensor_bytes. */
    snprintf(cmd, sizeof cmd, "%s bench -q --light %s --run %s/s.tws:%s/h.twt --budget-v 0,0 "
             "--min-seconds 0 --csv %s/b2.csv", tw_solve, p2, dir, dir, dir);
    CHECK(run(cmd) == 0, "bench ran: %s", cmd);
    snprintf(a, sizeof a, "%s/b2.csv", dir);
    s1 = (char *)th_slurp(a, NULL);
    {
        unsigned long long got[2][5] = {{0}};
        int nrow = -1;
        for (char *line = s1 ? strtok(s1, "\n") : NULL; line; line = strtok(NULL, "\n"), nrow++) {
            char *f[32];
            int nf = 0;
            for (char *c = line; nf < 32;) {
                f[nf++] = c;
                c = strchr(c, ',');
                if (!c) break;
                *c++ = 0;
            }
            if (nrow < 0) {
                CHECK(nf == 29 && !strcmp(f[22], "blocks_read") && !strcmp(f[24], "bytes_compressed") &&
                      !strcmp(f[25], "bytes_decompressed") && !strcmp(f[26], "tensor_bytes"),
                      "bench CSV header names the read columns (%d fields)", nf);
                continue;
            }
            if (nrow < 2 && nf == 29)
                for (int k = 0; k < 5; k++) got[nrow][k] = strtoull(f[22 + k], NULL, 10);
        }
        CHECK(nrow == 2, "bench: two rows for --budget-v 0,0 (%d)", nrow);
        for (int k = 0; k < 4; k++)
            CHECK(got[0][k] > 0 && got[0][k] == got[1][k], "bench: same selection, same reads "
                  "(field %d: %llu and %llu)", 22 + k, got[0][k], got[1][k]);
        CHECK(got[0][0] <= got[0][1], "bench: %llu of %llu blocks read", got[0][0], got[0][1]);
        CHECK(got[0][2] <= got[0][4], "bench: compressed bytes %llu within the file (%llu)",
              got[0][2], got[0][4]);
    }
    free(s1);
    snprintf(a, sizeof a, "%s/b.svg", dir);
    s1 = (char *)th_slurp(a, NULL);
    CHECK(s1 && !strncmp(s1, "<?xml", 5) && strstr(s1, "</svg>") && strstr(s1, "<polyline"),
          "bench SVG is a complete document with curves");
    free(s1);
    /* bad inputs: exit status, message, no output */
    struct { const char *args; int want; const char *msg; } bad[] = {
        {"--path tensor --tensor DIR/d.twt --scene DIR/s.tws --light DIR/one.pfm", 1, "family"},
        {"--path haar --scene DIR/missing.tws --light DIR/one.pfm", 1, "missing.tws"},
        {"--path haar --scene DIR/s.tws --light DIR/missing.exr", 1, "missing.exr"},
        {"--path haar --scene DIR/s.tws --light DIR/nan.pfm", 1, "nan.pfm"},
        {"--path tensor --tensor DIR/s.tws --scene DIR/s.tws --light DIR/one.pfm", 1, "s.tws"},
        {"--path haar --scene DIR/s.tws --light DIR/one.pfm --budget-l -3", 2, "budget-l"},
        {"--path warp --scene DIR/s.tws --light DIR/one.pfm", 2, "warp"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
        char args[1024], *o = args;
        for (const char *q = bad[i].args; *q; q++) {
            if (!strncmp(q, "DIR", 3)) o += sprintf(o, "%s", dir), q += 2;
            else *o++ = *q;
        }
        *o = 0;
        snprintf(cmd, sizeof cmd, "%s render %s -o %s/bad.exr --vertices %s/bad.ply 2>%s/err.txt",
                 tw_solve, args, dir, dir, dir);
        int r = system(cmd);
        r = r == -1 ? -1 : WEXITSTATUS(r);
        snprintf(a, sizeof a, "%s/err.txt", dir);
        char *msg = (char *)th_slurp(a, NULL);
        CHECK(r == bad[i].want, "bad input %zu: exit %d, want %d (%s)", i, r, bad[i].want, args);
        CHECK(msg && strstr(msg, bad[i].msg), "bad input %zu: message names '%s': %s", i,
              bad[i].msg, msg ? msg : "");
        snprintf(a, sizeof a, "%s/bad.ply", dir);
        snprintf(c2, sizeof c2, "%s/bad.exr", dir);
        CHECK(!exists(a) && !exists(c2), "bad input %zu: no output file", i);
        free(msg);
    }
    /* a render with nothing to write is refused as a usage error before any work */
    snprintf(cmd, sizeof cmd, "%s render --path haar --scene %s/s.tws --light %s/one.pfm "
             "2>%s/err.txt", tw_solve, dir, dir, dir);
    int rn = system(cmd);
    rn = rn == -1 ? -1 : WEXITSTATUS(rn);
    snprintf(a, sizeof a, "%s/err.txt", dir);
    char *nmsg = (char *)th_slurp(a, NULL);
    CHECK(rn == 2 && nmsg && strstr(nmsg, "nothing to write") && strstr(nmsg, "--vertices"),
          "render without -o, --vertices or --json: exit %d, %s", rn, nmsg ? nmsg : "");
    free(nmsg);
    for (int p = 0; p < 3; p++) free(res[p]);
    snprintf(cmd, sizeof cmd, "rm -rf %s", dir);
    if (!th_fail_count) system(cmd);
    else printf("kept %s for inspection\n", dir);
    return th_finish("test_render_cli");
}
