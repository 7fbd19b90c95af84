/* test_common.c — the result strings, version queries and atomic output files. */
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "format/common/atomic_internal.h"
#include "cli/cli_internal.h"
#include "format/common/error_internal.h"
#include "harness.h"
#include "triwave/common.h"

/* Checks that every result value has a distinct name and unknown ones are labelled so. */
static void test_results(void)
{
    for (tw_result a = 0; a <= TW_STOPPED; a++)
        for (tw_result b = a + 1; b <= TW_STOPPED + 1; b++)
            CHECK(strcmp(tw_result_string(a), tw_result_string(b)) != 0, "%d vs %d", a, b);
    CHECK(TW_STOPPED == 10 && !strcmp(tw_result_string(TW_STOPPED), "stopped by a callback"),
          "TW_STOPPED keeps its stored value and name");
    CHECK(!strcmp(tw_result_string(12345), "unknown result"), "unknown value");
    CHECK(tw_version_number() == TW_VERSION_NUMBER, "version number");
    CHECK(!strcmp(tw_version_string(), TW_VERSION_STRING), "version string");
    tw_error e;
    CHECK(tw_error_set(&e, TW_ERR_CORRUPT, "field %s = %d", "x", 7) == TW_ERR_CORRUPT, "ret");
    CHECK(e.code == TW_ERR_CORRUPT && !strcmp(e.message, "field x = 7"), "msg %s", e.message);
}

/* Checks that an aborted file leaves nothing behind and a committed one appears whole. */
static void test_atomic(void)
{
    char dir[] = "/tmp/tw_atomic_XXXXXX";
    CHECK(mkdtemp(dir) != NULL, "mkdtemp");
    char path[256];
    snprintf(path, sizeof path, "%s/out.bin", dir);
    tw_atomic_file af;
    CHECK(tw_atomic_open(&af, path, NULL) == TW_OK, "open");
    fputs("partial", af.fp);
    tw_atomic_abort(&af);
    CHECK(access(path, F_OK) != 0, "aborted file must not exist");
    CHECK(tw_atomic_open(&af, path, NULL) == TW_OK, "open 2");
    fputs("whole", af.fp);
    CHECK(access(path, F_OK) != 0, "not visible before commit");
    CHECK(tw_atomic_commit(&af, NULL) == TW_OK, "commit");
    FILE *fp = fopen(path, "rb");
    char buf[16] = {0};
    CHECK(fp && fread(buf, 1, sizeof buf, fp) == 5 && !memcmp(buf, "whole", 5), "content");
    if (fp) fclose(fp);
    unlink(path);
    tw_error e;
    snprintf(path, sizeof path, "%s/no/such/dir/x", dir);
    CHECK(tw_atomic_open(&af, path, &e) == TW_ERR_IO && strstr(e.message, "cannot create"),
          "missing directory reported: %s", e.message);
    rmdir(dir);
}

/* Checks the strict flag parsers accept exactly the documented forms. */
static void test_parse(void)
{
    long v;
    double d;
    CHECK(tw_cli_parse_long("t", "--x", "12", 0, 20, &v) == 0 && v == 12, "12");
    CHECK(tw_cli_parse_long("t", "--x", "12a", 0, 20, &v) == -1, "12a");
    CHECK(tw_cli_parse_long("t", "--x", "21", 0, 20, &v) == -1, "21");
    CHECK(tw_cli_parse_double("t", "--e", "1e-6", 0, 1, &d) == 0 && d == 1e-6, "1e-6");
    CHECK(tw_cli_parse_double("t", "--e", "nan", 0, 1, &d) == -1, "nan");
    CHECK(tw_cli_threads(3) == 3 && tw_cli_threads(0) >= 1, "threads");
}

int main(void)
{
    test_results();
    test_atomic();
    test_parse();
    return th_finish("test_common");
}
