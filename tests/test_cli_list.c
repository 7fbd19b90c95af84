/* test_cli_list.c — the comma lists of the tools (cli/list.c): items split as written, every
 * malformed list refused with its one stderr line (empty list, empty item with its
 * position, trailing comma, too many items), no length limit of its own, the integer and
 * number lists on top, and nothing written past the n items returned; and a command's flag
 * table (tw_cli_flag_lookup): a known flag found, an unknown one called unknown whether a
 * value follows or not, a valued flag given last said to need its value. */
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "cli/cli_internal.h"
#include "harness.h"

static char err_path[256];
static int saved_stderr = -1;

/* Sends stderr to a fresh err_path. */
static void capture_begin(void)
{
    fflush(stderr);
    saved_stderr = dup(2);
    int fd = open(err_path, O_WRONLY | O_CREAT | O_TRUNC, 0600);
    dup2(fd, 2);
    close(fd);
}

/* Restores stderr; returns what was written (static buffer). */
static const char *capture_end(void)
{
    static char text[4096];
    fflush(stderr);
    dup2(saved_stderr, 2);
    close(saved_stderr);
    FILE *fp = fopen(err_path, "r");
    size_t n = fp ? fread(text, 1, sizeof text - 1, fp) : 0;
    if (fp) fclose(fp);
    text[n] = 0;
    return text;
}

/* Splits s (at most max items) expecting failure; returns the stderr line. */
static const char *split_fails(const char *s, size_t max)
{
    char *buf = (char *)1, *items[8];
    capture_begin();
    int n = tw_cli_split_list("prog", "--flag", s, max, &buf, items);
    const char *msg = capture_end();
    CHECK(n == -1 && buf == NULL, "'%s' (max %zu) refused: %d", s, max, n);
    return msg;
}

static void test_split(void)
{
    char *buf = NULL, *items[8];
    items[3] = (char *)"sentinel";
    int n = tw_cli_split_list("prog", "--flag", "a,bb,c c", 8, &buf, items);
    CHECK(n == 3 && buf && !strcmp(items[0], "a") && !strcmp(items[1], "bb") &&
              !strcmp(items[2], "c c") && !strcmp(items[3], "sentinel"),
          "three items split as written, nothing past them: %d", n);
    free(buf);
    n = tw_cli_split_list("prog", "--flag", "only", 1, &buf, items);
    CHECK(n == 1 && !strcmp(items[0], "only"), "one item at max 1: %d", n);
    free(buf);
    n = tw_cli_split_list("prog", "--flag", "x,y", 2, &buf, items);
    CHECK(n == 2, "exactly max items accepted: %d", n);
    free(buf);

    const char *m = split_fails("", 8);
    CHECK(!strcmp(m, "prog: --flag: '' is empty\n"), "empty list: %s", m);
    m = split_fails("a,,b", 8);
    CHECK(!strcmp(m, "prog: --flag: 'a,,b' has an empty item (item 2)\n"), "empty item: %s", m);
    m = split_fails(",a", 8);
    CHECK(!strcmp(m, "prog: --flag: ',a' has an empty item (item 1)\n"), "leading comma: %s", m);
    m = split_fails(",", 8);
    CHECK(strstr(m, "has an empty item (item 1)") != NULL, "lone comma: %s", m);
    m = split_fails("a,", 8);
    CHECK(!strcmp(m, "prog: --flag: 'a,' ends with a comma\n"), "trailing comma: %s", m);
    m = split_fails("a,", 1);
    CHECK(!strcmp(m, "prog: --flag: 'a,' ends with a comma\n"), "trailing comma at max: %s", m);
    m = split_fails("a,b,c", 2);
    CHECK(!strcmp(m, "prog: --flag: 'a,b,c' has too many items (at most 2)\n"), "too many: %s", m);

    /* no length limit of its own: 600 items of 9 characters */
    size_t count = 600, len = count * 10;
    char *big = malloc(len), **many = malloc(count * sizeof *many);
    for (size_t k = 0; k < count; k++) {
        memcpy(big + 10 * k, "item_xxx", 8);
        big[10 * k + 8] = (char)('0' + k % 10);
        big[10 * k + 9] = ',';
    }
    big[len - 1] = 0;
    n = tw_cli_split_list("prog", "--flag", big, count, &buf, many);
    CHECK(n == (int)count && !strcmp(many[count - 1], "item_xxx9") && !strcmp(many[0], "item_xxx0"),
          "a %zu-byte list of %zu items: %d", len, count, n);
    free(buf), free(big), free(many);
}

static void test_numbers(void)
{
    long l[4] = {0, 0, 0, -7};
    int n = tw_cli_parse_long_list("prog", "--n", "3,-2,10", -5, 10, 3, l);
    CHECK(n == 3 && l[0] == 3 && l[1] == -2 && l[2] == 10 && l[3] == -7,
          "integers parsed, out[3] untouched: %d (%ld %ld %ld %ld)", n, l[0], l[1], l[2], l[3]);
    capture_begin();
    n = tw_cli_parse_long_list("prog", "--n", "1,x", 0, 9, 4, l);
    const char *m = capture_end();
    CHECK(n == -1 && !strcmp(m, "prog: --n: 'x' is not an integer in [0, 9]\n"), "bad item: %s", m);
    capture_begin();
    n = tw_cli_parse_long_list("prog", "--n", "1,11", 0, 10, 4, l);
    m = capture_end();
    CHECK(n == -1 && strstr(m, "'11' is not an integer in [0, 10]"), "out of range: %s", m);
    capture_begin();
    n = tw_cli_parse_long_list("prog", "--n", "1,2,", 0, 10, 4, l);
    m = capture_end();
    CHECK(n == -1 && strstr(m, "ends with a comma"), "trailing comma: %s", m);

    double d[3] = {0, 0, 0};
    n = tw_cli_parse_double_list("prog", "--x", "0.5,1e-3", 0, 1, 3, d);
    CHECK(n == 2 && d[0] == 0.5 && d[1] == 1e-3 && d[2] == 0, "numbers parsed: %d", n);
    capture_begin();
    n = tw_cli_parse_double_list("prog", "--x", "0.5,nan", 0, 1, 3, d);
    m = capture_end();
    CHECK(n == -1 && strstr(m, "'nan' is not a number in [0, 1]"), "nan refused: %s", m);
    capture_begin();
    n = tw_cli_parse_double_list("prog", "--x", "1,2,3,4", 0, 9, 3, d);
    m = capture_end();
    CHECK(n == -1 && strstr(m, "has too many items (at most 3)"), "too many numbers: %s", m);
}

static void test_flag_table(void)
{
    static const tw_cli_flag flags[] = {{"-q", 0}, {"--threads", 1}};
    const tw_cli_flag *f = tw_cli_flag_lookup("prog", flags, 2, "--threads", 1);
    CHECK(f == &flags[1], "--threads with a value found");
    f = tw_cli_flag_lookup("prog", flags, 2, "-q", 0);
    CHECK(f == &flags[0], "-q last (no value needed) found");
    capture_begin();
    f = tw_cli_flag_lookup("prog", flags, 2, "--threads", 0);
    const char *m = capture_end();
    CHECK(!f && !strcmp(m, "prog: --threads needs a value; see prog --help\n"), "needs a value: %s", m);
    capture_begin();
    f = tw_cli_flag_lookup("prog", flags, 2, "--nope", 1);
    m = capture_end();
    CHECK(!f && !strcmp(m, "prog: unknown flag '--nope'; see prog --help\n"), "unknown: %s", m);
    capture_begin();
    f = tw_cli_flag_lookup("prog", flags, 2, "--nope", 0);
    m = capture_end();
    CHECK(!f && !strcmp(m, "prog: unknown flag '--nope'; see prog --help\n"), "unknown, last: %s", m);
}

int main(void)
{
    snprintf(err_path, sizeof err_path, "/tmp/tw_test_cli_list.%d.err", (int)getpid());
    test_split();
    test_numbers();
    test_flag_table();
    unlink(err_path);
    return th_finish("test_cli_list");
}
