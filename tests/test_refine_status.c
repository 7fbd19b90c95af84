/* test_refine_status.c — the inverse solvers report a failure as what it is
 * (solver/refine/status.c):
 *   - a LAPACKE status read from real LAPACKE calls: a matrix that is not positive definite
 *     (dpotrf info > 0) and, when LAPACKE's NaN check is on, a NaN argument (dgelsd info < 0)
 *     are TW_ERR_NUMERICAL naming the routine and info; LAPACKE's workspace allocation
 *     failure is TW_ERR_OUT_OF_MEMORY;
 *   - a NaN observation is TW_ERR_INVALID_ARGUMENT naming the observation and channel, for
 *     every method and for the gradient entry point (before: "out of memory in step 1");
 *   - a NaN in a scene row (so M has a non-finite column) is TW_ERR_NUMERICAL naming the
 *     column, for the dense solve and the gradient (before: "dgelsd failed (info -5)" as an
 *     invalid argument, and "out of memory");
 *   - the same systems without the NaN solve (the checks refuse only what is bad). */
#include "tests/harness.h"

#include <lapacke.h>

#include "solver/render/csr_internal.h"
#include "solver/refine/gradient_internal.h"
#include "solver/refine/refine_internal.h"
#include "solver/refine/status_internal.h"

/* One view over a level-L cube: V and ρ̃ rows of nr positive entries on the same indices
 * (so every vertex sees the light), one random positive RGB observation per vertex. */
typedef struct small_sys {
    tw_csr v, rho;          /* rows */
    const tw_csr *rp[1];    /* ρ̃ rows per view */
    tw_obs obs;             /* observations */
    tw_system_desc d;       /* the description over the above */
} small_sys;

/* Fills c with rows of nr entries: row r on indices r % step + e·step (step = count / nr,
 * ascending), values in [0.5, 1.5). */
static void small_rows(tw_csr *c, size_t rows, size_t nr, size_t count, uint64_t *st)
{
    size_t step = count / nr;
    c->rows = rows;
    c->off = malloc((rows + 1) * sizeof *c->off);
    c->idx = malloc(rows * nr * sizeof *c->idx);
    c->val = malloc(rows * nr * sizeof *c->val);
    for (size_t r = 0; r <= rows; r++) c->off[r] = r * nr;
    for (size_t r = 0; r < rows; r++)
        for (size_t e = 0; e < nr; e++) {
            c->idx[r * nr + e] = (uint32_t)(r % step + e * step);
            c->val[r * nr + e] = (float)(0.5 + th_rand_unit(st));
        }
}

/* Fills s (verts vertices, nr entries a row) and its description. */
static void small_make(small_sys *s, unsigned L, size_t verts, size_t nr, uint64_t *st)
{
    memset(s, 0, sizeof *s);
    tw_domain dom;
    tw_domain_init(&dom, TW_DOMAIN_CUBE, L);
    size_t count = tw_domain_texels(&dom);
    small_rows(&s->v, verts, nr, count, st);
    small_rows(&s->rho, verts, nr, count, st);
    s->rp[0] = &s->rho;
    s->obs.count = s->obs.cap = verts;
    s->obs.vertex = malloc(verts * sizeof *s->obs.vertex);
    s->obs.view = calloc(verts, sizeof *s->obs.view);
    s->obs.rgb = malloc(3 * verts * sizeof *s->obs.rgb);
    for (size_t x = 0; x < verts; x++) {
        s->obs.vertex[x] = (uint32_t)x;
        for (int c = 0; c < 3; c++) s->obs.rgb[3 * x + c] = 0.1 + th_rand_unit(st);
    }
    s->d = (tw_system_desc){.dom = dom, .v = &s->v, .rho = s->rp, .views = 1, .obs = &s->obs,
                            .cap_bytes = (size_t)64 << 20, .threads = 1};
}

/* Frees s. */
static void small_free(small_sys *s)
{
    tw_csr_free(&s->v), tw_csr_free(&s->rho);
    free(s->obs.vertex), free(s->obs.view), free(s->obs.rgb);
}

/* Runs method m (max level 1) on s; returns the result code, err filled, res freed. */
static tw_result run_method(small_sys *s, tw_refine_method m, tw_error *err)
{
    tw_colsrc *cs = NULL;
    tw_result r = tw_colsrc_create(&s->d, &cs, err);
    if (r != TW_OK) return r;
    tw_refine_opts o = {.method = m, .max_level = 1, .rank_tol = 1e-3, .tol_rule = TW_TOL_FIXED,
                        .noise_sigma = -1, .lambda = -1, .threads = 1, .grad_steps = 5,
                        .mem_cap = (size_t)256 << 20, .nonneg = 0};
    tw_refine_result res;
    r = tw_refine_run(cs, &o, &res, err);
    if (r == TW_OK) tw_refine_result_free(&res);
    tw_colsrc_destroy(cs);
    return r;
}

/* Runs the gradient entry point directly (as bench-refine does); returns its code. */
static tw_result run_gradient(small_sys *s, tw_error *err)
{
    tw_colsrc *cs = NULL;
    tw_result r = tw_colsrc_create(&s->d, &cs, err);
    if (r != TW_OK) return r;
    tw_refine_opts o = {.method = TW_REFINE_GRADIENT, .max_level = 1, .noise_sigma = -1,
                        .lambda = -1, .threads = 1, .grad_steps = 5, .mem_cap = (size_t)256 << 20};
    tw_refine_result res;
    r = tw_refine_gradient(&s->d, cs, &o, NULL, &res, err);
    if (r == TW_OK) tw_refine_result_free(&res);
    tw_colsrc_destroy(cs);
    return r;
}

/* LAPACKE statuses from real calls, read by tw_lapack_status. */
static void test_lapack_status(void)
{
    tw_error err;
    double A[4] = {1, 2, 2, 1}; /* symmetric, eigenvalues 3 and −1: not positive definite */
    lapack_int info = LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'U', 2, A, 2);
    CHECK(info == 2, "dpotrf of an indefinite 2 x 2 matrix: info %d (2 expected)", (int)info);
    tw_result r = tw_lapack_status(&err, "refine", "dpotrf", (int)info, "not positive definite");
    CHECK(r == TW_ERR_NUMERICAL && strstr(err.message, "LAPACK dpotrf failed") &&
              strstr(err.message, "not positive definite") && strstr(err.message, "info 2"),
          "dpotrf info 2: %d '%s'", (int)r, err.message);
    if (LAPACKE_get_nancheck()) {
        double M[6] = {1, 2, NAN, 4, 5, 6}, b[3] = {1, 1, 1}, s[2];
        lapack_int rank = 0;
        info = LAPACKE_dgelsd(LAPACK_COL_MAJOR, 3, 2, 1, M, 3, b, 3, s, -1.0, &rank);
        CHECK(info == -5, "dgelsd with a NaN in A: info %d (-5: argument 5 refused)", (int)info);
        r = tw_lapack_status(&err, "refine", "dgelsd", (int)info, "the SVD did not converge");
        CHECK(r == TW_ERR_NUMERICAL && strstr(err.message, "LAPACK dgelsd refused its argument 5") &&
                  strstr(err.message, "info -5"), "dgelsd info -5: %d '%s'", (int)r, err.message);
    } else {
        printf("SKIP: LAPACKE's NaN check is off (LAPACKE_NANCHECK=0): no dgelsd NaN case\n");
    }
    r = tw_lapack_status(&err, "refine", "dgesdd", LAPACK_WORK_MEMORY_ERROR, NULL);
    CHECK(r == TW_ERR_OUT_OF_MEMORY && strstr(err.message, "dgesdd") &&
              strstr(err.message, "out of memory"), "workspace failure: %d '%s'", (int)r,
          err.message);
    CHECK(tw_lapack_status(&err, "refine", "dgelsd", 0, NULL) == TW_OK, "info 0 is TW_OK");
}

/* A NaN observation, and a NaN in a scene row, refused as what they are. */
static void test_nan_inputs(uint64_t *st)
{
    static const struct {
        tw_refine_method m;
        const char *name;
    } methods[] = {{TW_REFINE_RANK, "rank"}, {TW_REFINE_DATA, "data"}, {TW_REFINE_FULL, "full"},
                   {TW_REFINE_TIKHONOV, "tikhonov"}, {TW_REFINE_GRADIENT, "gradient"}};
    small_sys s;
    small_make(&s, 2, 200, 12, st);
    tw_error err;
    for (size_t k = 0; k < sizeof methods / sizeof *methods; k++) {
        tw_result r = run_method(&s, methods[k].m, &err);
        CHECK(r == TW_OK, "%s on the clean system: %s", methods[k].name, r ? err.message : "");
    }
    CHECK(run_gradient(&s, &err) == TW_OK, "gradient entry point on the clean system: %s",
          err.message);

    s.obs.rgb[3 * 5 + 1] = NAN;
    for (size_t k = 0; k < sizeof methods / sizeof *methods; k++) {
        tw_result r = run_method(&s, methods[k].m, &err);
        CHECK(r == TW_ERR_INVALID_ARGUMENT &&
                  strstr(err.message, "observation 5's green value is not finite"),
              "%s with a NaN observation: %d '%s'", methods[k].name, (int)r, err.message);
    }
    tw_result r = run_gradient(&s, &err);
    CHECK(r == TW_ERR_INVALID_ARGUMENT &&
              strstr(err.message, "gradient: observation 5's green value is not finite"),
          "gradient entry point with a NaN observation: %d '%s'", (int)r, err.message);
    s.obs.rgb[3 * 5 + 1] = 0.5;

    /* a NaN value in vertex 7's V row: every column its row touches is NaN at observation 7 */
    s.v.val[s.v.off[7]] = NAN;
    static const tw_refine_method dense[] = {TW_REFINE_FULL, TW_REFINE_TIKHONOV};
    for (size_t k = 0; k < 2; k++) {
        r = run_method(&s, dense[k], &err);
        CHECK(r == TW_ERR_NUMERICAL && strstr(err.message, "refine: the column of light "
                                                           "coefficient") &&
                  strstr(err.message, "not finite at observation 7"),
              "dense method %d with a NaN scene value: %d '%s'", (int)dense[k], (int)r,
              err.message);
    }
    r = run_gradient(&s, &err);
    CHECK(r == TW_ERR_NUMERICAL && strstr(err.message, "gradient: the column of light "
                                                       "coefficient") &&
              strstr(err.message, "not finite at observation 7"),
          "gradient with a NaN scene value: %d '%s'", (int)r, err.message);
    small_free(&s);
}

int main(void)
{
    uint64_t st = th_seed();
    test_lapack_status();
    test_nan_inputs(&st);
    return th_finish("test_refine_status");
}
