/* test_family.c — wavelet families against independent references: the PyWavelets source
 * digits checked in under tests/data/pywt_filters/, pywt's runtime rec_lo/rec_hi and
 * vanishing_moments_psi (tests/data/pywt/filters.txt, scripts/gen_pywt_reference.py), and
 * every failure path of custom filter files with its message.
 *
 * The 2e-16…1e-14 tolerances compare filter digits parsed by strtod (correctly rounded) and
 * short scalar sums of them: no BLAS, vector kernel or libm call, the same bits on every CPU. */
#include <unistd.h>

#include "harness.h"
#include "triwave/family.h"

static char tmp_dir[256];

/* Returns a path "REPO/rel" in a static buffer (REPO from TW_REPO_ROOT, else "."). */
static const char *repo_path(const char *rel)
{
    static char buf[4096];
    const char *root = getenv("TW_REPO_ROOT");
    snprintf(buf, sizeof buf, "%s/%s", root ? root : ".", rel);
    return buf;
}

/* Writes text to a fresh file in the temporary directory and returns its path (static). */
static const char *write_tmp(const char *name, const char *text)
{
    static char path[512];
    snprintf(path, sizeof path, "%s/%s", tmp_dir, name);
    FILE *fp = fopen(path, "wb");
    if (!fp) {
        perror(path);
        exit(1);
    }
    fputs(text, fp);
    fclose(fp);
    return path;
}

/* The filters equal the checked-in PyWavelets source digits (coif × √2) to 1e-14. */
static void test_text_digits(void)
{
    FILE *fp = fopen(repo_path("tests/data/pywt_filters/scaling_filters_db_sym_coif.txt"), "r");
    CHECK(fp != NULL, "open the checked-in digits");
    if (!fp) return;
    static char line[16384];
    int seen = 0;
    while (fgets(line, sizeof line, fp)) {
        if (line[0] == '#' || line[0] == '\n') continue;
        char name[32];
        int n = 0, off = 0;
        if (sscanf(line, "%31s %d%n", name, &n, &off) != 2) continue;
        tw_family *f = NULL;
        if (tw_family_create(name, &f, NULL) != TW_OK) continue; /* db21.., coif6..: not built in */
        seen++;
        CHECK(tw_family_is_builtin(f) == 1, "%s is built in", name);
        CHECK(tw_family_length(f) == (size_t)n, "%s length %zu want %d", name,
              tw_family_length(f), n);
        const double *h = tw_family_rec_lo(f);
        char *p = line + off;
        double worst = 0.0;
        for (int i = 0; i < n && i < (int)tw_family_length(f); i++) {
            double v = strtod(p, &p);
            if (strncmp(name, "coif", 4) == 0) v *= sqrt(2.0);
            worst = fmax(worst, fabs(v - h[i]));
        }
        CHECK(worst <= 1e-14, "%s rec_lo differs from the text digits by %g", name, worst);
        tw_family_destroy(f);
    }
    fclose(fp);
    CHECK(seen == 44, "built-in filters found in the text: %d (want 44 = db1..20, sym2..20, "
          "coif1..5)", seen);
}

/* rec_lo, rec_hi and the vanishing moments equal what pywt.Wavelet reports. */
static void test_pywt_runtime(void)
{
    FILE *fp = fopen(repo_path("tests/data/pywt/filters.txt"), "r");
    CHECK(fp != NULL, "open tests/data/pywt/filters.txt");
    if (!fp) return;
    static char line[16384];
    int seen = 0;
    while (fgets(line, sizeof line, fp)) {
        if (line[0] == '#') continue;
        char name[32];
        int n = 0, vm = 0, off = 0;
        if (sscanf(line, "%31s %d %d%n", name, &n, &vm, &off) != 3) continue;
        tw_family *f = NULL;
        tw_error err;
        tw_result r = tw_family_create(name, &f, &err);
        CHECK(r == TW_OK, "%s: %s", name, err.message);
        if (r != TW_OK) continue;
        seen++;
        CHECK(tw_family_length(f) == (size_t)n, "%s length", name);
        CHECK(tw_family_support(f) == (unsigned)(n - 1), "%s support %u", name,
              tw_family_support(f));
        CHECK(tw_family_vanishing_moments(f) == (unsigned)vm, "%s vanishing moments %u, pywt "
              "says %d", name, tw_family_vanishing_moments(f), vm);
        char *p = line + off;
        double wl = 0.0, wh = 0.0;
        for (int i = 0; i < n; i++) wl = fmax(wl, fabs(strtod(p, &p) - tw_family_rec_lo(f)[i]));
        for (int i = 0; i < n; i++) wh = fmax(wh, fabs(strtod(p, &p) - tw_family_rec_hi(f)[i]));
        CHECK(wl <= 1e-14, "%s rec_lo vs pywt: %g", name, wl);
        CHECK(wh <= 1e-14, "%s rec_hi vs pywt: %g", name, wh);
        /* Orthonormality: db/coif to 1e-15; pywt's sym digits only to 1.4e-11 (sym20). */
        double oe = tw_family_orthonormality_error(f);
        double tol = strncmp(name, "sym", 3) == 0 ? 2e-11 : 1e-15;
        CHECK(oe <= tol, "%s orthonormality error %g (tol %g)", name, oe, tol);
        double s = 0.0;
        for (int i = 0; i < n; i++) s += tw_family_rec_lo(f)[i];
        CHECK_NEAR(s, sqrt(2.0), 1e-15, "%s sum", name);
        tw_family_destroy(f);
    }
    fclose(fp);
    CHECK(seen == 45, "families in filters.txt: %d (want 45)", seen);
}

/* Known closed forms: db1 = haar = (1/√2, 1/√2); db2 = ((1+√3), (3+√3), (3−√3), (1−√3))/(4√2). */
static void test_closed_forms(void)
{
    tw_family *f = NULL;
    CHECK(tw_family_create("haar", &f, NULL) == TW_OK, "haar");
    CHECK_NEAR(tw_family_rec_lo(f)[0], 1.0 / sqrt(2.0), 2e-16, "haar h0");
    CHECK_NEAR(tw_family_rec_lo(f)[1], 1.0 / sqrt(2.0), 2e-16, "haar h1");
    CHECK(strcmp(tw_family_name(f), "haar") == 0, "haar name");
    CHECK(tw_family_vanishing_moments(f) == 1, "haar vm");
    tw_family_destroy(f);
    CHECK(tw_family_create("db2", &f, NULL) == TW_OK, "db2");
    double r3 = sqrt(3.0), d = 4.0 * sqrt(2.0);
    double want[4] = {(1 + r3) / d, (3 + r3) / d, (3 - r3) / d, (1 - r3) / d};
    for (int i = 0; i < 4; i++) CHECK_NEAR(tw_family_rec_lo(f)[i], want[i], 5e-16, "db2 h%d", i);
    tw_family_destroy(f);
    /* Built-in names: 45, unique, all creatable; NULL past the end. */
    CHECK(tw_family_builtin_count() == 45, "builtin count %zu", tw_family_builtin_count());
    for (size_t i = 0; i < tw_family_builtin_count(); i++) {
        const char *nm = tw_family_builtin_name(i);
        CHECK(nm != NULL, "name %zu", i);
        for (size_t j = 0; j < i; j++) CHECK(strcmp(nm, tw_family_builtin_name(j)) != 0, "dup");
    }
    CHECK(tw_family_builtin_name(45) == NULL, "past the end");
    CHECK(tw_family_builtin_name((size_t)-1) == NULL, "far past the end");
    /* coifN has 2N vanishing moments, symN and dbN have N (spot checks beside filters.txt). */
    const char *names[] = {"coif3", "sym13", "db17", "coif5"};
    unsigned vms[] = {6, 13, 17, 10};
    for (int i = 0; i < 4; i++) {
        CHECK(tw_family_create(names[i], &f, NULL) == TW_OK, "%s", names[i]);
        CHECK(tw_family_vanishing_moments(f) == vms[i], "%s vm %u", names[i],
              tw_family_vanishing_moments(f));
        tw_family_destroy(f);
    }
}

/* Expects creating from `text` to fail with `code` and a message containing `needle`. */
static void expect_file_error(const char *fname, const char *text, tw_result code,
                              const char *needle)
{
    const char *path = write_tmp(fname, text);
    tw_family *f = (tw_family *)1;
    tw_error err;
    memset(&err, 0, sizeof err);
    tw_result r = tw_family_create(path, &f, &err);
    CHECK(r == code, "%s: result %d want %d (%s)", fname, (int)r, (int)code, err.message);
    CHECK(f == NULL, "%s: *out is NULL on error", fname);
    CHECK(err.code == code, "%s: err.code %d", fname, (int)err.code);
    CHECK(strstr(err.message, needle) != NULL, "%s: message '%s' lacks '%s'", fname,
          err.message, needle);
    CHECK(strstr(err.message, fname) != NULL, "%s: message '%s' lacks the file name", fname,
          err.message);
    if (r == TW_OK) tw_family_destroy(f);
}

/* Custom filter files: a valid one (db2 digits, comments, blanks, CRLF) and every failure. */
static void test_custom_files(void)
{
    const char *good = "# db2 written by hand\n"
                       "\n"
                       "0.48296291314453414337487159986   # h0\r\n"
                       "  0.83651630373780790557529378092\n"
                       "0.22414386804201338102597276224\n"
                       "\t-0.12940952255126038117444941881\n";
    const char *path = write_tmp("good.filter", good);
    tw_family *f = NULL, *ref = NULL;
    tw_error err;
    CHECK(tw_family_create(path, &f, &err) == TW_OK, "good file: %s", err.message);
    CHECK(tw_family_create("db2", &ref, NULL) == TW_OK, "db2");
    if (f && ref) {
        CHECK(tw_family_is_builtin(f) == 0, "custom is not built in");
        CHECK(strcmp(tw_family_name(f), path) == 0, "custom name is the path");
        CHECK(tw_family_length(f) == 4, "custom length");
        for (int i = 0; i < 4; i++)
            CHECK_NEAR(tw_family_rec_lo(f)[i], tw_family_rec_lo(ref)[i], 1e-16, "custom h%d", i);
        CHECK(tw_family_vanishing_moments(f) == 2, "custom vm %u", tw_family_vanishing_moments(f));
        CHECK(tw_family_rec_hi(f)[1] == -tw_family_rec_lo(f)[2], "rec_hi[1] = -h[2]");
    }
    tw_family_destroy(f);
    tw_family_destroy(ref);

    expect_file_error("odd.filter", "0.5\n0.5\n0.5\n0.5\n0.5\n0.5\n0.5\n",
                      TW_ERR_INVALID_ARGUMENT, "odd length 7");
    expect_file_error("empty.filter", "# nothing\n\n", TW_ERR_INVALID_ARGUMENT,
                      "no coefficients");
    expect_file_error("word.filter", "0.7\n0.7\nabc\n", TW_ERR_INVALID_ARGUMENT,
                      "line 3: 'abc' is not a number");
    expect_file_error("two.filter", "0.7 0.7\n", TW_ERR_INVALID_ARGUMENT,
                      "line 1: '0.7 0.7' is not a single number");
    expect_file_error("inf.filter", "0.7\n0.7\n1\n1\ninf\n1\n", TW_ERR_INVALID_ARGUMENT,
                      "line 5: coefficient is not finite");
    expect_file_error("nan.filter", "nan\n0.7\n", TW_ERR_INVALID_ARGUMENT,
                      "line 1: coefficient is not finite");
    expect_file_error("huge.filter", "0.7\n1e999\n", TW_ERR_INVALID_ARGUMENT,
                      "line 2: coefficient is not finite");
    /* sum 1.41 is off by √2 − 1.41 = 4.2e-03 */
    expect_file_error("sum.filter", "0.705\n0.705\n", TW_ERR_INVALID_ARGUMENT,
                      "sum 1.41 differs from √2 by 4.21e-03");
    /* Sum √2 exactly but not orthonormal under shift 2: (a, b, c, d) with a+b+c+d = √2. */
    char buf[512];
    double r2 = sqrt(2.0);
    snprintf(buf, sizeof buf, "%.17g\n%.17g\n%.17g\n%.17g\n", 0.5 * r2, 0.5 * r2, 0.25 * r2,
             -0.25 * r2);
    expect_file_error("orth.filter", buf, TW_ERR_INVALID_ARGUMENT,
                      "not orthonormal: Σ h_k² = ");
    /* Sum √2 and Σh² = 1 but even-tap sum 0.8 ≠ odd-tap sum: then Σ h_k h_{k+2} =
     * (0.8² + (√2−0.8)² − 1)/2 = 8.63e-03 exactly in closed form. */
    {
        double o = r2 - 0.8, t = sqrt((0.68 - o * o / 2) / 2);
        snprintf(buf, sizeof buf, "0.4\n%.17g\n0.4\n%.17g\n", o / 2 + t, o / 2 - t);
        expect_file_error("shift.filter", buf, TW_ERR_INVALID_ARGUMENT,
                          "not orthonormal: Σ h_k h_{k+2} = 8.63e-03 (must be 0 within 1e-12)");
    }
    {
        tw_error e3;
        tw_family *g = (tw_family *)1;
        tw_result r = tw_family_create("/nonexistent/db99", &g, &e3);
        CHECK(r == TW_ERR_NOT_FOUND && g == NULL, "unknown name: %d", (int)r);
        CHECK(strstr(e3.message, "neither a built-in family") && strstr(e3.message, "db99"),
              "unknown name message: %s", e3.message);
    }
    /* More than TW_FAMILY_MAX_LENGTH coefficients are refused with the line number. */
    {
        size_t cap = (TW_FAMILY_MAX_LENGTH + 2) * 4 + 1;
        char *many = malloc(cap);
        many[0] = '\0';
        for (int i = 0; i < TW_FAMILY_MAX_LENGTH + 2; i++) strcat(many, "0.1\n");
        expect_file_error("long.filter", many, TW_ERR_INVALID_ARGUMENT, "more than 256");
        free(many);
    }
    /* A directory is not a filter file. */
    {
        tw_error e6;
        tw_family *g = NULL;
        CHECK(tw_family_create(tmp_dir, &g, &e6) == TW_ERR_IO && !g, "directory: %s",
              e6.message);
        CHECK(strstr(e6.message, "cannot read the filter file: Is a directory") != NULL,
              "directory message: %s", e6.message);
    }
    /* More than 1 MiB is refused before parsing, from a file and from text. */
    {
        size_t big = (1u << 20) + 1;
        char *blank = malloc(big + 1);
        memset(blank, '\n', big);
        blank[big] = '\0';
        expect_file_error("big.filter", blank, TW_ERR_INVALID_ARGUMENT, "larger than 1048576");
        tw_error e5;
        tw_family *g = NULL;
        CHECK(tw_family_from_text("bigtext", blank, big, &g, &e5) == TW_ERR_INVALID_ARGUMENT &&
                  strstr(e5.message, "bigtext: filter text larger than 1048576"),
              "big text: %s", e5.message);
        free(blank);
    }
    /* A binary file with NUL bytes is not a filter. */
    {
        char p3[512];
        snprintf(p3, sizeof p3, "%s/nul.filter", tmp_dir);
        FILE *fp = fopen(p3, "wb");
        fwrite("0.7\0\n", 1, 5, fp);
        fclose(fp);
        tw_error e4;
        tw_family *g = NULL;
        CHECK(tw_family_create(p3, &g, &e4) == TW_ERR_INVALID_ARGUMENT && !g, "NUL file");
        CHECK(strstr(e4.message, "NUL") != NULL, "NUL message: %s", e4.message);
    }
}

/* tw_family_from_filter: validation, copying, NULL handling. */
static void test_from_filter(void)
{
    double h[2] = {1.0 / sqrt(2.0), 1.0 / sqrt(2.0)};
    tw_family *f = NULL;
    tw_error err;
    CHECK(tw_family_from_filter("myhaar", h, 2, &f, &err) == TW_OK, "from_filter: %s",
          err.message);
    h[0] = 5.0; /* copied: the family must not see this */
    CHECK(f && tw_family_rec_lo(f)[0] == 1.0 / sqrt(2.0), "coefficients are copied");
    CHECK(f && strcmp(tw_family_name(f), "myhaar") == 0, "name");
    CHECK(f && tw_family_vanishing_moments(f) == 1, "vm");
    tw_family_destroy(f);
    CHECK(tw_family_from_filter("x", NULL, 2, &f, &err) == TW_ERR_INVALID_ARGUMENT && !f,
          "NULL filter");
    CHECK(tw_family_from_filter("x", h, 0, &f, &err) == TW_ERR_INVALID_ARGUMENT, "empty");
    CHECK(strstr(err.message, "x: no coefficients") != NULL, "%s", err.message);
    double bad[2] = {1.0 / sqrt(2.0), NAN};
    CHECK(tw_family_from_filter("x", bad, 2, &f, &err) == TW_ERR_INVALID_ARGUMENT, "nan");
    CHECK(strstr(err.message, "coefficient 1 is not finite") != NULL, "%s", err.message);
    CHECK(tw_family_create(NULL, &f, &err) == TW_ERR_INVALID_ARGUMENT, "NULL spec");
    CHECK(tw_family_create("", &f, &err) == TW_ERR_INVALID_ARGUMENT, "empty spec");
    CHECK(tw_family_create("haar", NULL, NULL) == TW_ERR_INVALID_ARGUMENT, "NULL out");
    tw_family_destroy(NULL);
    CHECK(strcmp(tw_family_name(NULL), "(null)") == 0, "NULL name is not NULL");
}

/* tw_family_equal against the closed-form db2 filter h = (1±√3, 3±√3)/(4√2): the built-in
 * digits agree with it to rounding (≈1e-17, far inside the 1e-12 tolerance); a filter moved by
 * 0.5e-12 on two coefficients (sum kept, still orthonormal to 1e-12) is the same family, one
 * moved by 1.5e-12 is not; names are ignored (haar = db1); lengths and NULL differ. */
static void test_equal(void)
{
    const double r3 = sqrt(3.0), d = 4.0 * sqrt(2.0);
    double h[4] = {(1 + r3) / d, (3 + r3) / d, (3 - r3) / d, (1 - r3) / d};
    tw_family *db2 = NULL, *db3 = NULL, *haar = NULL, *db1 = NULL, *c = NULL, *near = NULL,
              *far = NULL;
    tw_error err;
    CHECK(tw_family_create("db2", &db2, &err) == TW_OK && tw_family_create("db3", &db3, &err) ==
          TW_OK && tw_family_create("haar", &haar, &err) == TW_OK &&
          tw_family_create("db1", &db1, &err) == TW_OK, "built-ins: %s", err.message);
    CHECK(tw_family_from_filter("closed-form db2", h, 4, &c, &err) == TW_OK, "%s", err.message);
    double hn[4] = {h[0] + 0.5e-12, h[1], h[2] - 0.5e-12, h[3]};
    double hf[4] = {h[0] + 1.5e-12, h[1], h[2] - 1.5e-12, h[3]};
    CHECK(tw_family_from_filter("near", hn, 4, &near, &err) == TW_OK, "near: %s", err.message);
    CHECK(tw_family_from_filter("far", hf, 4, &far, &err) == TW_OK, "far: %s", err.message);
    CHECK(tw_family_equal(db2, c) == 1, "built-in db2 = closed-form db2");
    CHECK(tw_family_equal(c, near) == 1, "0.5e-12 apart: the same family");
    CHECK(tw_family_equal(c, far) == 0, "1.5e-12 apart: different families");
    CHECK(tw_family_equal(haar, db1) == 1, "names are not compared (haar = db1)");
    CHECK(tw_family_equal(db2, db3) == 0 && tw_family_equal(db2, haar) == 0, "lengths differ");
    CHECK(tw_family_equal(db2, NULL) == 0 && tw_family_equal(NULL, NULL) == 0, "NULL");
    CHECK(tw_family_matches(db2, hn, 4) == 1 && tw_family_matches(db2, hf, 4) == 0 &&
          tw_family_matches(db2, h, 3) == 0 && tw_family_matches(db2, NULL, 4) == 0,
          "tw_family_matches: the same test on a raw filter");
    tw_family *all[] = {db2, db3, haar, db1, c, near, far};
    for (size_t i = 0; i < sizeof all / sizeof *all; i++) tw_family_destroy(all[i]);
}

/* tw_family_from_text: length-delimited text, and seeded random texts (tokens and raw
 * bytes) that must each give either a valid family or an error naming the text. */
static void test_from_text(uint64_t *rng)
{
    const char text[] = "0.7071067811865476\n0.7071067811865476\ngarbage after the length";
    tw_family *f = NULL;
    tw_error err;
    CHECK(tw_family_from_text("t", text, 38, &f, &err) == TW_OK, "from_text: %s", err.message);
    CHECK(f && tw_family_length(f) == 2 && tw_family_vanishing_moments(f) == 1, "text haar");
    tw_family_destroy(f);
    CHECK(tw_family_from_text("t", text, sizeof text - 1, &f, &err) == TW_ERR_INVALID_ARGUMENT,
          "the garbage counts when inside len");
    CHECK(strstr(err.message, "t: line 3: 'garbage after the length' is not a") != NULL, "%s",
          err.message);
    CHECK(tw_family_from_text("t", "0.7\0", 4, &f, &err) == TW_ERR_INVALID_ARGUMENT &&
              strstr(err.message, "NUL"), "NUL inside len");
    CHECK(tw_family_from_text("t", NULL, 0, &f, &err) == TW_ERR_INVALID_ARGUMENT &&
              strstr(err.message, "no coefficients"), "empty text");
    const char *tokens[] = {"0.7071067811865476", "0.4829629131445341", "-0.1294095225512604",
                            "0.8365163037378079", "0.2241438680420134", "#", "# c", "\n",
                            "\n", "\n", " ", "\t", "\r\n", "abc", "1e999", "nan", "-inf",
                            "0x1.6a09e667f3bcdp-1", "1", "0", "-", "+", ".", "1e", "--1"};
    size_t nt = sizeof tokens / sizeof tokens[0];
    int ok = 0, bad = 0;
    char buf[512];
    for (int iter = 0; iter < 3000; iter++) {
        size_t len = 0;
        int raw = iter % 4 == 3, decorated = iter % 4 == 2;
        size_t want = (size_t)(th_rand_u64(rng) % 200);
        if (decorated) { /* db2 with random blanks, comments and line ends: must pass */
            const char *db2[4] = {"0.48296291314453414", "0.83651630373780791",
                                  "0.22414386804201339", "-0.12940952255126037"};
            const char *pre[4] = {"", " ", "\t", "\n# note\n"};
            const char *post[4] = {"\n", "\r\n", " # c\n", "\t\n\n"};
            for (int k = 0; k < 4; k++)
                len += (size_t)snprintf(buf + len, sizeof buf - len, "%s%s%s",
                                        pre[th_rand_u64(rng) % 4], db2[k],
                                        post[th_rand_u64(rng) % 4]);
            want = 0;
        }
        while (len < want && len + 40 < sizeof buf) {
            if (raw) {
                buf[len++] = (char)(1 + th_rand_u64(rng) % 255);
            } else {
                const char *t = tokens[th_rand_u64(rng) % nt];
                memcpy(buf + len, t, strlen(t));
                len += strlen(t);
            }
        }
        tw_result r = tw_family_from_text("rnd", buf, len, &f, &err);
        CHECK(!decorated || r == TW_OK, "decorated db2 %d: %s", iter, err.message);
        if (r == TW_OK) {
            ok++;
            double sum = 0.0;
            for (size_t i = 0; i < tw_family_length(f); i++) sum += tw_family_rec_lo(f)[i];
            CHECK(fabs(sum - sqrt(2.0)) <= 1e-12 && tw_family_orthonormality_error(f) <= 1e-12,
                  "accepted random filter is valid");
            tw_family_destroy(f);
        } else {
            bad++;
            CHECK(f == NULL && strncmp(err.message, "rnd: ", 5) == 0 && err.code == r,
                  "random text %d: result %d message '%s'", iter, (int)r, err.message);
        }
    }
    printf("random filter texts: %d accepted, %d refused\n", ok, bad);
    CHECK(ok >= 750 && bad >= 1500, "accepted %d (the 750 decorated db2), refused %d", ok, bad);
}

int main(void)
{
    uint64_t rng = th_seed();
    snprintf(tmp_dir, sizeof tmp_dir, "/tmp/tw_test_family.XXXXXX");
    if (!mkdtemp(tmp_dir)) {
        perror("mkdtemp");
        return 1;
    }
    test_text_digits();
    test_pywt_runtime();
    test_closed_forms();
    test_custom_files();
    test_from_filter();
    test_equal();
    test_from_text(&rng);
    char cmd[300];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmp_dir);
    if (system(cmd) != 0) fprintf(stderr, "could not remove %s\n", tmp_dir);
    return th_finish("test_family");
}
