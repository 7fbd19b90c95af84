/* test_dwt.c — the periodized transforms against PyWavelets (tests/data/pywt, written by
 * scripts/gen_pywt_reference.py: wavedec/waverec, wavedec2/waverec2, mode='periodization',
 * including levels shorter than the filter), plus round trips, Parseval, closed forms
 * (constant image, φ_0·φ_0), in-place use, guard values around the array and the
 * workspace, L = 0 and argument checks. */
#include "harness.h"
#include "triwave/dwt.h"
#include "triwave/family.h"

#define GUARD 64                  /* guard doubles on each side of every buffer */
#define GUARD_VALUE (-12345.6789) /* what the guards hold; a transform never writes it */

/* A buffer of n doubles with GUARD sentinels on both sides. */
typedef struct guarded {
    double *base; /* allocation: GUARD + n + GUARD */
    double *p;    /* the usable n doubles */
    size_t n;     /* usable length */
} guarded;

/* Allocates a guarded buffer of n doubles (contents zero, guards set); exits on OOM. */
static guarded guarded_new(size_t n)
{
    guarded g;
    g.n = n;
    g.base = malloc((n + 2 * GUARD) * sizeof *g.base);
    if (!g.base) exit(2);
    for (size_t i = 0; i < n + 2 * GUARD; i++) g.base[i] = GUARD_VALUE;
    g.p = g.base + GUARD;
    memset(g.p, 0, n * sizeof *g.p);
    return g;
}

/* Returns 1 when both guards are intact. */
static int guarded_ok(const guarded *g)
{
    for (size_t i = 0; i < GUARD; i++)
        if (g->base[i] != GUARD_VALUE || g->p[g->n + i] != GUARD_VALUE) return 0;
    return 1;
}

/* Returns a path "REPO/rel" in a static buffer. */
static const char *repo_path(const char *rel)
{
    static char buf[4096];
    const char *root = getenv("TW_REPO_ROOT");
    snprintf(buf, sizeof buf, "%s/%s", root ? root : ".", rel);
    return buf;
}

/* Reads exactly 2·count doubles (input, then pywt's output) from a reference file into
 * buf; returns 0 on success. */
static int read_case(const char *file, double *buf, size_t count)
{
    char rel[512];
    snprintf(rel, sizeof rel, "tests/data/pywt/%s", file);
    FILE *fp = fopen(repo_path(rel), "rb");
    if (!fp) return -1;
    size_t got = fread(buf, sizeof *buf, 2 * count, fp);
    int extra = fgetc(fp);
    fclose(fp);
    return got == 2 * count && extra == EOF ? 0 : -1;
}

/* Returns max |a − b| / max(1, max |b|). */
static double rel_diff(const double *a, const double *b, size_t n)
{
    double d = 0.0, s = 1.0;
    for (size_t i = 0; i < n; i++) {
        d = fmax(d, fabs(a[i] - b[i]));
        s = fmax(s, fabs(b[i]));
    }
    return d / s;
}

/* Every case of tests/data/pywt/index.txt matches PyWavelets to 1e-12 relative. */
static void test_pywt_cases(void)
{
    FILE *idx = fopen(repo_path("tests/data/pywt/index.txt"), "r");
    CHECK(idx != NULL, "open tests/data/pywt/index.txt");
    if (!idx) return;
    char line[512], kind[16], fam[32], file[256];
    unsigned L, d;
    int cases = 0, short_cases = 0;
    double worst = 0.0;
    char worst_case[256] = "";
    while (fgets(line, sizeof line, idx)) {
        if (line[0] == '#') continue;
        if (sscanf(line, "%15s %31s %u %u %255s", kind, fam, &L, &d, file) != 5) continue;
        int two = kind[strlen(kind) - 1] == '2';
        int inverse = kind[0] == 'i';
        size_t count = two ? (size_t)1 << (2 * L) : (size_t)1 << L;
        double *buf = malloc(2 * count * sizeof *buf);
        guarded x = guarded_new(count), w = guarded_new(tw_dwt_work_size(L));
        tw_family *f = NULL;
        CHECK(tw_family_create(fam, &f, NULL) == TW_OK, "family %s", fam);
        int rd = read_case(file, buf, count);
        CHECK(rd == 0, "read %s", file);
        if (f && rd == 0) {
            memcpy(x.p, buf, count * sizeof *x.p);
            tw_result r;
            if (two)
                r = inverse ? tw_dwt2_inverse(f, x.p, L, w.p) : tw_dwt2_forward(f, x.p, L, w.p);
            else
                r = inverse ? tw_dwt1_inverse(f, x.p, L, d, w.p)
                            : tw_dwt1_forward(f, x.p, L, d, w.p);
            CHECK(r == TW_OK, "%s: result %d", file, (int)r);
            double e = rel_diff(x.p, buf + count, count);
            CHECK(e <= 1e-12, "%s: max relative difference from pywt %g", file, e);
            if (e > worst) {
                worst = e;
                snprintf(worst_case, sizeof worst_case, "%s", file);
            }
            CHECK(guarded_ok(&x) && guarded_ok(&w), "%s: guards", file);
            cases++;
            /* a level shorter than the filter takes part: 2^(L-d+1) < N */
            if (((size_t)1 << (L - d + 1)) < tw_family_length(f)) short_cases++;
        }
        tw_family_destroy(f);
        free(buf);
        free(x.base);
        free(w.base);
    }
    fclose(idx);
    printf("pywt cases: %d (%d with levels shorter than the filter), worst relative "
           "difference %.3g (%s)\n", cases, short_cases, worst, worst_case);
    CHECK(cases >= 300, "number of pywt cases %d", cases);
    CHECK(short_cases >= 50, "cases with levels shorter than the filter %d", short_cases);
}

/* Round trip, Parseval, guards for every built-in family, 1D to L = 12 and 2D to L = 7.
 * Tolerances: 1e-13 relative for db/coif (filters orthonormal to 2e-16); PyWavelets' sym
 * digits are orthonormal only to e (up to 1.4e-11), so sym uses max(1e-13, 4·L·e). */
static void test_round_trips(uint64_t *rng)
{
    double worst_db = 0.0, worst_sym = 0.0, worst_pars = 0.0;
    for (size_t fi = 0; fi < tw_family_builtin_count(); fi++) {
        tw_family *f = NULL;
        tw_family_create(tw_family_builtin_name(fi), &f, NULL);
        double oe = tw_family_orthonormality_error(f);
        int is_sym = strncmp(tw_family_name(f), "sym", 3) == 0;
        for (unsigned L = 0; L <= 12; L++) {
            size_t n1 = (size_t)1 << L;
            int do2 = L <= 7 && (L <= 5 || fi % 5 == 0);
            size_t n = do2 ? n1 * n1 : n1;
            double tol = is_sym ? fmax(1e-13, 4.0 * (L + 1) * oe) : 1e-13;
            guarded x = guarded_new(n), w = guarded_new(tw_dwt_work_size(L));
            double *orig = malloc(n * sizeof *orig);
            for (int pass = 0; pass < (do2 ? 2 : 1); pass++) {
                size_t cnt = pass ? n : n1;
                double e2 = 0.0;
                for (size_t i = 0; i < cnt; i++) {
                    orig[i] = x.p[i] = 2.0 * th_rand_unit(rng) - 1.0;
                    e2 += orig[i] * orig[i];
                }
                unsigned d = L;
                if (!pass && L > 0) d = (unsigned)(th_rand_u64(rng) % (L + 1));
                tw_result r = pass ? tw_dwt2_forward(f, x.p, L, w.p)
                                   : tw_dwt1_forward(f, x.p, L, d, w.p);
                double c2 = 0.0;
                for (size_t i = 0; i < cnt; i++) c2 += x.p[i] * x.p[i];
                double pe = fabs(c2 - e2) / e2;
                CHECK(pe <= tol, "%s L=%u %s: Parseval relative error %g", tw_family_name(f), L,
                      pass ? "2D" : "1D", pe);
                worst_pars = fmax(worst_pars, pe);
                tw_result r2 = pass ? tw_dwt2_inverse(f, x.p, L, w.p)
                                    : tw_dwt1_inverse(f, x.p, L, d, w.p);
                CHECK(r == TW_OK && r2 == TW_OK, "results");
                double e = rel_diff(x.p, orig, cnt);
                CHECK(e <= tol, "%s L=%u d=%u %s: round trip error %g (tol %g)",
                      tw_family_name(f), L, d, pass ? "2D" : "1D", e, tol);
                if (is_sym)
                    worst_sym = fmax(worst_sym, e);
                else
                    worst_db = fmax(worst_db, e);
                CHECK(guarded_ok(&x) && guarded_ok(&w), "%s L=%u: guards", tw_family_name(f), L);
            }
            free(orig);
            free(x.base);
            free(w.base);
        }
        tw_family_destroy(f);
    }
    printf("round trip worst: db/coif/haar %.3g, sym %.3g; Parseval worst %.3g\n", worst_db,
           worst_sym, worst_pars);
}

/* Closed forms: a constant image projects onto φ_0·φ_0 only; the coefficient vector e_0
 * reconstructs to the constant 1 (φ_0 = 1 on [0,1]); a finest detail has unit norm and zero
 * mean.  PyWavelets' sym8 digits have Σ(−1)^k h_k = 4.8e-12 (not 0), so sym8 is held to
 * 5e-11 (measured 2.4e-11 at L = 6); the others to 1e-13. */
static void test_closed_forms(void)
{
    const char *fams[] = {"haar", "db4", "coif5", "sym8", "db20"};
    for (int k = 0; k < 5; k++) {
        tw_family *f = NULL;
        tw_family_create(fams[k], &f, NULL);
        double tol = strcmp(fams[k], "sym8") == 0 ? 5e-11 : 1e-13;
        for (unsigned L = 0; L <= 6; L++) {
            size_t n = (size_t)1 << (2 * L);
            double *a = malloc(n * sizeof *a), *w = malloc(tw_dwt_work_size(L) * sizeof *w);
            for (size_t i = 0; i < n; i++) a[i] = 3.25;
            CHECK(tw_dwt2_project(f, a, L, w) == TW_OK, "project");
            CHECK_NEAR(a[0], 3.25, tol, "%s L=%u constant → c0", fams[k], L);
            double rest = 0.0;
            for (size_t i = 1; i < n; i++) rest = fmax(rest, fabs(a[i]));
            CHECK(rest <= tol, "%s L=%u constant: max |detail| %g", fams[k], L, rest);
            memset(a, 0, n * sizeof *a);
            a[0] = 1.0;
            CHECK(tw_dwt2_reconstruct(f, a, L, w) == TW_OK, "reconstruct");
            double dev = 0.0;
            for (size_t i = 0; i < n; i++) dev = fmax(dev, fabs(a[i] - 1.0));
            CHECK(dev <= tol, "%s L=%u φ0φ0 reconstructs to 1: deviation %g", fams[k], L, dev);
            /* a single finest detail coefficient has pixel energy 4^L (unit L² norm) */
            if (L > 0) {
                memset(a, 0, n * sizeof *a);
                a[n - 1] = 1.0;
                tw_dwt2_reconstruct(f, a, L, w);
                double e2 = 0.0, s = 0.0;
                for (size_t i = 0; i < n; i++) {
                    e2 += a[i] * a[i];
                    s += a[i];
                }
                CHECK_NEAR(e2 / (double)n, 1.0, 1e-11, "%s L=%u ∫ψψ² = 1", fams[k], L);
                CHECK(fabs(s) / (double)n <= tol, "%s L=%u ∫ψψ = 0: %g", fams[k], L, s);
            }
            free(a);
            free(w);
        }
        tw_family_destroy(f);
    }
}

/* L = 0 is the identity; depth 0 is the identity; bad arguments are refused untouched. */
static void test_edges(void)
{
    tw_family *f = NULL;
    tw_family_create("db4", &f, NULL);
    double w[4096], x[4] = {7.5, 1, 2, 3};
    CHECK(tw_dwt_work_size(0) > 0 && tw_dwt_work_size(0) <= 4096, "work size L=0");
    CHECK(tw_dwt_work_size(TW_DWT_MAX_LEVEL) > ((size_t)1 << TW_DWT_MAX_LEVEL), "work size max");
    CHECK(tw_dwt_work_size(TW_DWT_MAX_LEVEL + 1) == 0, "work size past max");
    CHECK(tw_dwt2_forward(f, x, 0, w) == TW_OK && x[0] == 7.5, "2D L=0 identity");
    CHECK(tw_dwt2_inverse(f, x, 0, w) == TW_OK && x[0] == 7.5, "2D L=0 inverse identity");
    CHECK(tw_dwt2_project(f, x, 0, w) == TW_OK && x[0] == 7.5, "project L=0");
    CHECK(tw_dwt1_forward(f, x, 0, 0, w) == TW_OK && x[0] == 7.5, "1D L=0");
    CHECK(tw_dwt1_forward(f, x, 2, 0, w) == TW_OK && x[1] == 1 && x[3] == 3, "depth 0");
    CHECK(tw_dwt1_forward(f, x, 2, 3, w) == TW_ERR_INVALID_ARGUMENT && x[1] == 1, "d > L");
    CHECK(tw_dwt1_inverse(f, x, 2, 3, w) == TW_ERR_INVALID_ARGUMENT, "inverse d > L");
    CHECK(tw_dwt2_forward(f, x, 13, w) == TW_ERR_INVALID_ARGUMENT, "L = 13");
    CHECK(tw_dwt2_forward(NULL, x, 1, w) == TW_ERR_INVALID_ARGUMENT, "NULL family");
    CHECK(tw_dwt2_forward(f, NULL, 1, w) == TW_ERR_INVALID_ARGUMENT, "NULL array");
    CHECK(tw_dwt2_forward(f, x, 1, NULL) == TW_ERR_INVALID_ARGUMENT, "NULL work");
    CHECK(tw_dwt2_reconstruct(f, x, 13, w) == TW_ERR_INVALID_ARGUMENT, "reconstruct L=13");
    CHECK(x[0] == 7.5 && x[1] == 1, "untouched after refusals");
    tw_family_destroy(f);
}

/* Direct modular-index evaluation of one analysis step (the formula in dwt.c's header,
 * which scripts/gen_pywt_reference.py's data pins to pywt): out = [a | d] of x[0..m). */
static void naive_step(const double *h, size_t N, const double *x, size_t m, double *out)
{
    long o = (long)N / 2 - 1;
    for (size_t i = 0; i < m / 2; i++) {
        double sa = 0.0, sd = 0.0;
        for (size_t j = 0; j < N; j++) {
            long t = (long)(2 * i + j) - o;
            size_t k = (size_t)(((t % (long)m) + (long)m) % (long)m);
            double gj = (j & 1) ? -h[N - 1 - j] : h[N - 1 - j];
            sa += h[j] * x[k];
            sd += gj * x[k];
        }
        out[i] = sa;
        out[m / 2 + i] = sd;
    }
}

/* Reads the rec_lo of `name` from the checked-in PyWavelets digits into h (cap 256). */
static size_t text_filter(const char *name, double *h)
{
    FILE *fp = fopen(repo_path("tests/data/pywt_filters/scaling_filters_db_sym_coif.txt"), "r");
    static char line[16384];
    size_t n = 0;
    while (fp && fgets(line, sizeof line, fp)) {
        char nm[32];
        int len, off;
        if (line[0] == '#' || sscanf(line, "%31s %d%n", nm, &len, &off) != 2) continue;
        if (strcmp(nm, name) != 0 || len > 256) continue;
        char *p = line + off;
        for (n = 0; n < (size_t)len; n++) h[n] = strtod(p, &p);
        break;
    }
    if (fp) fclose(fp);
    return n;
}

/* Every built-in family (all kernel lengths, fixed and run-time tap counts) and a custom
 * length-64 filter (db32, longer than any built-in) match the direct evaluation at every
 * level of a full-depth 1D transform, L = 1..9, and the 2D transform is rows ∘ columns. */
static void test_against_direct(uint64_t *rng)
{
    double h32[256];
    size_t n32 = text_filter("db32", h32);
    CHECK(n32 == 64, "db32 digits: %zu", n32);
    tw_family *custom = NULL;
    tw_error err;
    CHECK(tw_family_from_filter("db32", h32, n32, &custom, &err) == TW_OK, "%s", err.message);
    double worst = 0.0;
    for (size_t fi = 0; fi <= tw_family_builtin_count(); fi++) {
        tw_family *f = custom;
        if (fi < tw_family_builtin_count()) tw_family_create(tw_family_builtin_name(fi), &f, NULL);
        if (!f) continue;
        for (unsigned L = 1; L <= 9; L++) {
            size_t n = (size_t)1 << L;
            double x[512], ref[512], tmp[512], w[8 * (512 + TW_FAMILY_MAX_LENGTH)];
            for (size_t i = 0; i < n; i++) ref[i] = x[i] = 2.0 * th_rand_unit(rng) - 1.0;
            for (size_t m = n; m >= 2; m /= 2) {
                naive_step(tw_family_rec_lo(f), tw_family_length(f), ref, m, tmp);
                memcpy(ref, tmp, m * sizeof *ref);
            }
            tw_dwt1_forward(f, x, L, L, w);
            double e = rel_diff(x, ref, n);
            worst = fmax(worst, e);
            CHECK(e <= 1e-13, "%s L=%u: direct evaluation differs by %g", tw_family_name(f), L, e);
        }
        /* 2D at L = 1 and 3: one level = 1D step on each row then on each column. */
        for (unsigned L = 1; L <= 3; L += 2) {
            size_t n = (size_t)1 << L;
            double a[64], ref[64], col[8], tmp[8], w[8 * (8 + TW_FAMILY_MAX_LENGTH)];
            for (size_t i = 0; i < n * n; i++) a[i] = ref[i] = th_rand_unit(rng);
            for (size_t m = n; m >= 2; m /= 2) {
                for (size_t r = 0; r < m; r++) {
                    naive_step(tw_family_rec_lo(f), tw_family_length(f), ref + r * n, m, tmp);
                    memcpy(ref + r * n, tmp, m * sizeof *tmp);
                }
                for (size_t c = 0; c < m; c++) {
                    for (size_t r = 0; r < m; r++) col[r] = ref[r * n + c];
                    naive_step(tw_family_rec_lo(f), tw_family_length(f), col, m, tmp);
                    for (size_t r = 0; r < m; r++) ref[r * n + c] = tmp[r];
                }
            }
            tw_dwt2_forward(f, a, L, w);
            double e = rel_diff(a, ref, n * n);
            CHECK(e <= 1e-13, "%s 2D L=%u: direct evaluation differs by %g", tw_family_name(f),
                  L, e);
        }
        tw_family_destroy(f);
    }
    printf("direct-evaluation worst relative difference %.3g (46 families, L = 1..9)\n", worst);
}

int main(void)
{
    uint64_t rng = th_seed();
    test_pywt_cases();
    test_round_trips(&rng);
    test_closed_forms();
    test_edges();
    test_against_direct(&rng);
    return th_finish("test_dwt");
}
