/* render_cmd.c — twsolve render: relight a baked scene under an environment map by the
 * tensor file, the Haar closed form or the reference quadrature, and write per-vertex
 * radiance (PLY) and an image from the scene's camera (EXR + PNG preview). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "format/common/cli_internal.h"
#include "solver/cli/commands_internal.h"
#include "solver/render_internal.h"
#include "triwave/scene.h"
#include "triwave/tensor.h"

/* Prints the usage of twsolve render to fp. */
static void render_usage(FILE *fp)
{
    fprintf(fp,
        "usage: twsolve render --scene S.tws --light MAP [--tensor T.twt] [options]\n\n"
        "Per-vertex radiance B = sum V_i L_j rho_k C_ijk of a baked scene under a light.\n"
        "  --scene FILE        baked scene (twgen scene)\n"
        "  --light FILE        environment map (.exr .hdr .pfm, lat-long or cube)\n"
        "  --tensor FILE       tensor file (twgen tensor); needed by --path tensor\n"
        "  --path P            tensor | haar | reference (default: tensor with --tensor,\n"
        "                      else haar)\n"
        "  -o FILE.exr         image from the scene's camera (float EXR) + FILE.png preview\n"
        "  --vertices FILE.ply per-vertex radiance: float x y z red green blue + faces\n"
        "  --budget-l N        keep the N light coefficients of largest RGB norm over the\n"
        "                      whole domain (0 = all, default)\n"
        "  --budget-per-face   apply --budget-l per face instead\n"
        "  --budget-v N        keep the N largest V coefficients per vertex (0 = stored)\n"
        "  --budget-rho N      keep the N largest rho coefficients per vertex (0 = stored)\n"
        "  --eps E             tensor path: ignore entries with |C| <= E (default 0: all\n"
        "                      the file holds)\n"
        "  --mem-mb N          tensor path: memory cap of the light contraction (1024)\n"
        "  --ref-sub S         reference path: S x S sample points per texel (1)\n"
        "  --width W --height H  image size (512 x 512)\n"
        "  --exposure E        PNG preview exposure in stops: value·2^E (0)\n"
        "  --clamp-negative    clamp negative light pixels to 0 instead of failing\n"
        "  --threads N         worker threads (0 = all cores, default)\n"
        "  --json              print a JSON summary on stdout\n"
        "  -q, -v              quiet / verbose\n"
        "Exit status: 0 ok, 1 failure, 2 usage.\n");
}

/* Parsed flags of twsolve render. */
typedef struct render_args {
    const char *scene, *light, *tensor, *out, *ply; /* paths (NULL = not given) */
    int path;                 /* TW_PATH_* or 0 = default */
    long budget_l, budget_v, budget_rho;            /* budgets, 0 = all */
    int per_face;             /* --budget-per-face */
    double eps;               /* --eps */
    long mem_mb;              /* --mem-mb */
    long ref_sub;             /* --ref-sub */
    long width, height;       /* image size */
    double exposure;          /* PNG exposure */
    int clamp;                /* --clamp-negative */
    long threads;             /* --threads */
    int json, quiet, verbose; /* output switches */
} render_args;

/* Parses argv into *a; returns -1 (usage printed), 1 for --help, 0 ok. */
static int render_parse(int argc, char **argv, render_args *a)
{
    static const char *prog = "twsolve render";
    memset(a, 0, sizeof *a);
    a->mem_mb = 1024, a->ref_sub = 1, a->width = 512, a->height = 512, a->exposure = 0;
    for (int i = 1; i < argc; i++) {
        const char *f = argv[i];
        const char *val = i + 1 < argc ? argv[i + 1] : NULL;
#define NEED_VAL()                                                                        \
    do {                                                                                  \
        if (!val) {                                                                       \
            fprintf(stderr, "%s: %s needs a value\n", prog, f);                           \
            return -1;                                                                    \
        }                                                                                 \
        i++;                                                                              \
    } while (0)
        if (!strcmp(f, "--help") || !strcmp(f, "-h")) return 1;
        else if (!strcmp(f, "--scene")) { NEED_VAL(); a->scene = val; }
        else if (!strcmp(f, "--light")) { NEED_VAL(); a->light = val; }
        else if (!strcmp(f, "--tensor")) { NEED_VAL(); a->tensor = val; }
        else if (!strcmp(f, "-o")) { NEED_VAL(); a->out = val; }
        else if (!strcmp(f, "--vertices")) { NEED_VAL(); a->ply = val; }
        else if (!strcmp(f, "--path")) {
            NEED_VAL();
            if (!strcmp(val, "tensor")) a->path = TW_PATH_TENSOR;
            else if (!strcmp(val, "haar")) a->path = TW_PATH_HAAR;
            else if (!strcmp(val, "reference")) a->path = TW_PATH_REFERENCE;
            else {
                fprintf(stderr, "%s: --path: '%s' is not tensor, haar or reference\n", prog, val);
                return -1;
            }
        }
        else if (!strcmp(f, "--budget-l")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 0, 1L << 30, &a->budget_l)) return -1;
        }
        else if (!strcmp(f, "--budget-v")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 0, 1L << 30, &a->budget_v)) return -1;
        }
        else if (!strcmp(f, "--budget-rho")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 0, 1L << 30, &a->budget_rho)) return -1;
        }
        else if (!strcmp(f, "--budget-per-face")) a->per_face = 1;
        else if (!strcmp(f, "--eps")) {
            NEED_VAL();
            if (tw_cli_parse_double(prog, f, val, 0, 1e30, &a->eps)) return -1;
        }
        else if (!strcmp(f, "--mem-mb")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 1, 1L << 20, &a->mem_mb)) return -1;
        }
        else if (!strcmp(f, "--ref-sub")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 1, 8, &a->ref_sub)) return -1;
        }
        else if (!strcmp(f, "--width")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 1, 16384, &a->width)) return -1;
        }
        else if (!strcmp(f, "--height")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 1, 16384, &a->height)) return -1;
        }
        else if (!strcmp(f, "--exposure")) {
            NEED_VAL();
            if (tw_cli_parse_double(prog, f, val, -64, 64, &a->exposure)) return -1;
        }
        else if (!strcmp(f, "--threads")) {
            NEED_VAL();
            if (tw_cli_parse_long(prog, f, val, 0, 4096, &a->threads)) return -1;
        }
        else if (!strcmp(f, "--clamp-negative")) a->clamp = 1;
        else if (!strcmp(f, "--json")) a->json = 1;
        else if (!strcmp(f, "-q") || !strcmp(f, "--quiet")) a->quiet = 1;
        else if (!strcmp(f, "-v") || !strcmp(f, "--verbose")) a->verbose = 1;
        else {
            fprintf(stderr, "%s: unknown option '%s'\n", prog, f);
            return -1;
        }
#undef NEED_VAL
    }
    if (!a->scene || !a->light) {
        fprintf(stderr, "%s: --scene and --light are required\n", prog);
        return -1;
    }
    if (!a->path) a->path = a->tensor ? TW_PATH_TENSOR : TW_PATH_HAAR;
    if (a->path == TW_PATH_TENSOR && !a->tensor) {
        fprintf(stderr, "%s: --path tensor needs --tensor FILE\n", prog);
        return -1;
    }
    if (a->out) {
        size_t n = strlen(a->out);
        if (n < 5 || strcmp(a->out + n - 4, ".exr")) {
            fprintf(stderr, "%s: -o: '%s' must end in .exr (the PNG preview goes next to it)\n",
                    prog, a->out);
            return -1;
        }
    }
    return 0;
}

/* Returns the size of the file at path, or 0. */
static uint64_t file_size(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 ? (uint64_t)st.st_size : 0;
}

/* Prints err's message as "twsolve render: MESSAGE" and returns TW_EXIT_FAILURE. */
static int render_fail(const tw_error *err)
{
    fprintf(stderr, "twsolve render: %s\n", err->message[0] ? err->message : "failed");
    return TW_EXIT_FAILURE;
}

int twsolve_cmd_render(int argc, char **argv)
{
    render_args a;
    int pr = render_parse(argc, argv, &a);
    if (pr == 1) {
        render_usage(stdout);
        return TW_EXIT_OK;
    }
    if (pr < 0) {
        render_usage(stderr);
        return TW_EXIT_USAGE;
    }
    unsigned threads = tw_cli_threads(a.threads);
    tw_error err;
    memset(&err, 0, sizeof err);
    int status = TW_EXIT_FAILURE;
    tw_scene *scene = NULL;
    tw_tensor *tensor = NULL;
    float *texels = NULL, *image = NULL;
    double *rgb = NULL;
    tw_csr v0 = {0}, r0 = {0}, v = {0}, rho = {0};
    tw_ref_grid grid = {0};
    char *png = NULL;
    tw_render_stats st;
    memset(&st, 0, sizeof st);
    double t_start = tw_now_seconds(), ref_seconds = 0;

    if (tw_scene_open(a.scene, &scene, &err) != TW_OK) goto out;
    tw_scene_info info;
    memset(&info, 0, sizeof info);
    info.size = sizeof info;
    if (tw_scene_get_info(scene, &info) != TW_OK) {
        snprintf(err.message, sizeof err.message, "%s: cannot read scene info", a.scene);
        goto out;
    }
    size_t nv = (size_t)info.vertex_count;
    if (a.path == TW_PATH_TENSOR) {
        if (tw_tensor_open(a.tensor, NULL, &tensor, &err) != TW_OK) goto out;
        tw_error e2;
        if (tw_render_check_tensor(tensor, &info, &e2) != TW_OK) {
            snprintf(err.message, sizeof err.message, "%.120s vs %.120s: %.250s", a.tensor,
                     a.scene, e2.message);
            goto out;
        }
    }
    rgb = calloc(3 * (nv ? nv : 1), sizeof *rgb);
    if (!rgb) {
        snprintf(err.message, sizeof err.message, "out of memory for %zu vertices", nv);
        goto out;
    }
    if (a.path == TW_PATH_REFERENCE) {
        if (info.reference_level == 0) {
            snprintf(err.message, sizeof err.message,
                     "%s has no reference visibility (baked with --reference-level 0): "
                     "the reference path needs it", a.scene);
            goto out;
        }
        tw_domain rd;
        tw_domain_init(&rd, info.domain.kind, info.reference_level);
        if (tw_light_load_texels(a.light, &rd, a.clamp, &texels, &err) != TW_OK) goto out;
        if (tw_ref_grid_create(&rd, (unsigned)a.ref_sub, &grid, &err) != TW_OK) goto out;
        tw_progress bar;
        tw_progress_start(&bar, "reference", nv, a.quiet || a.json);
        tw_result rr = tw_render_reference(scene, &grid, texels, 1, threads, rgb, &ref_seconds,
                                           &bar, &err);
        tw_progress_finish(&bar);
        if (rr != TW_OK) goto out;
        st.evaluated = nv;
        st.eval_seconds = ref_seconds;
    } else {
        if (tw_light_load_texels(a.light, &info.domain, a.clamp, &texels, &err) != TW_OK)
            goto out;
        if (tw_scene_load_all(scene, TW_SCENE_V, &v0, &err) != TW_OK) goto out;
        if (tw_scene_load_all(scene, TW_SCENE_RHO, &r0, &err) != TW_OK) goto out;
        if (tw_csr_truncate(&v0, (size_t)a.budget_v, &v, &err) != TW_OK) goto out;
        if (tw_csr_truncate(&r0, (size_t)a.budget_rho, &rho, &err) != TW_OK) goto out;
        tw_render_request q = {a.path, &info, &v, &rho, tensor, texels, (size_t)a.budget_l,
                               a.per_face, a.eps, (size_t)a.mem_mb << 20, 1, threads, 0,
                               NULL, NULL, NULL};
        if (tw_render_run(&q, rgb, &st, &err) != TW_OK) goto out;
    }
    if (a.ply && tw_ply_write(a.ply, tw_scene_positions(scene), rgb, nv,
                              tw_scene_triangles(scene), (size_t)info.triangle_count, &err))
        goto out;
    if (a.out) {
        size_t npx = (size_t)a.width * (size_t)a.height;
        image = malloc(3 * npx * sizeof *image);
        png = strdup(a.out);
        if (!image || !png) {
            snprintf(err.message, sizeof err.message, "out of memory for the image");
            goto out;
        }
        strcpy(png + strlen(png) - 4, ".png");
        tw_camera cam = {{info.eye[0], info.eye[1], info.eye[2]},
                         {info.target[0], info.target[1], info.target[2]},
                         {info.up[0], info.up[1], info.up[2]}, info.fov_deg};
        const float bg[3] = {0, 0, 0};
        if (tw_raster_render(&cam, (unsigned)a.width, (unsigned)a.height,
                             tw_scene_positions(scene), rgb, nv, tw_scene_triangles(scene),
                             (size_t)info.triangle_count, bg, image, NULL, &err))
            goto out;
        if (tw_image_save(a.out, png, image, (unsigned)a.width, (unsigned)a.height, a.exposure,
                          &err))
            goto out;
    }
    double total = tw_now_seconds() - t_start;
    uint64_t dec = tensor ? tw_tensor_bytes_decompressed(tensor) : 0;
    uint64_t fsz = tensor ? file_size(a.tensor) : 0;
    double per_vertex = st.evaluated ? st.eval_seconds / (double)st.evaluated : 0;
    static const char *pname[] = {"", "tensor", "haar", "reference"};
    if (a.json) {
        printf("{\"path\": \"%s\", \"scene\": ", pname[a.path]);
        tw_cli_json_string(stdout, a.scene, 0);
        printf(", \"light\": ");
        tw_cli_json_string(stdout, a.light, 0);
        printf(", \"tensor\": ");
        if (a.tensor) tw_cli_json_string(stdout, a.tensor, 0);
        else printf("null");
        printf(", \"vertices\": %zu, \"threads\": %u, \"domain\": \"%s\", \"level\": %u, "
               "\"family_v\": \"%s\", \"family_rho\": \"%s\", \"light_kept\": %zu, "
               "\"nnz_v\": %llu, \"nnz_rho\": %llu, \"setup_seconds\": %.6f, "
               "\"eval_seconds\": %.6f, \"eval_cpu_seconds\": %.6f, \"seconds_per_vertex\": %.9g, "
               "\"vertex_evals_per_second\": %.6g, \"tensor_entries_visited\": %llu, "
               "\"tensor_entries_used\": %llu, \"cells\": %llu, \"bytes_decompressed\": %llu, "
               "\"tensor_file_bytes\": %llu, \"total_seconds\": %.6f}\n",
               nv, threads,
               tw_domain_kind_name(info.domain.kind), info.domain.level, info.family_v,
               info.family_rho, st.light_kept, (unsigned long long)st.nnz_v,
               (unsigned long long)st.nnz_rho, st.setup_seconds, st.eval_seconds,
               st.eval_cpu_seconds, per_vertex,
               per_vertex > 0 ? 1.0 / per_vertex : 0, (unsigned long long)st.tensor_visited,
               (unsigned long long)st.tensor_used, (unsigned long long)st.cells,
               (unsigned long long)dec,
               (unsigned long long)fsz, total);
    } else if (!a.quiet) {
        fprintf(stderr, "twsolve render: %s path, %zu vertices, setup %.3f s, vertices %.3f s "
                "(%.3g us/vertex, %.3g M evals/s)\n", pname[a.path], nv, st.setup_seconds,
                st.eval_seconds, per_vertex * 1e6, per_vertex > 0 ? 1e-6 / per_vertex : 0);
        if (tensor)
            fprintf(stderr, "twsolve render: tensor file %llu bytes, %llu bytes decompressed "
                    "(%.1f%%); %llu entries visited, %llu used (M %zu x %zu per face)\n",
                    (unsigned long long)fsz, (unsigned long long)dec,
                    fsz ? 100.0 * (double)dec / (double)fsz : 0.0,
                    (unsigned long long)st.tensor_visited, (unsigned long long)st.tensor_used,
                    st.m_rows, st.m_cols);
        if (a.verbose)
            fprintf(stderr, "twsolve render: light kept %zu coefficients; V %llu, rho %llu "
                    "coefficients evaluated\n", st.light_kept, (unsigned long long)st.nnz_v,
                    (unsigned long long)st.nnz_rho);
    }
    status = TW_EXIT_OK;
out:
    if (status != TW_EXIT_OK) render_fail(&err);
    free(png);
    free(image);
    free(rgb);
    free(texels);
    tw_csr_free(&v0);
    tw_csr_free(&r0);
    tw_csr_free(&v);
    tw_csr_free(&rho);
    tw_ref_grid_free(&grid);
    tw_tensor_release(tensor);
    tw_scene_release(scene);
    return status;
}
