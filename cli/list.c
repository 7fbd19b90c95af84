/* list.c — comma lists on the command line (cli_internal.h): one splitter with one set of
 * rules and messages, and the integer and number lists on top of it. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli_internal.h"

int tw_cli_split_list(const char *prog, const char *flag, const char *s, size_t max,
                      char **buf, char **items)
{
    *buf = NULL;
    const char *why = NULL;
    size_t n = 0, bad_item = 0, limit = 0;
    if (!s || !*s) why = "is empty";
    for (const char *p = s; !why; p++) {
        size_t len = strcspn(p, ",");
        if (len == 0 && p[0] == ',') {
            why = "has an empty item", bad_item = n + 1;
        } else if (len == 0) {
            why = "ends with a comma";
        } else if (n == max) {
            why = "has too many items", limit = 1;
        } else {
            n++;
            p += len;
            if (!*p) break;
        }
    }
    if (why) {
        fprintf(stderr, "%s: %s: '%s' %s", prog, flag, s ? s : "", why);
        if (bad_item) fprintf(stderr, " (item %zu)", bad_item);
        if (limit) fprintf(stderr, " (at most %zu)", max);
        fputc('\n', stderr);
        return -1;
    }
    char *copy = strdup(s);
    if (!copy) {
        fprintf(stderr, "%s: %s: out of memory\n", prog, flag);
        return -1;
    }
    size_t k = 0;
    for (char *p = copy; p; k++) {
        char *comma = strchr(p, ',');
        if (comma) *comma = 0;
        items[k] = p;
        p = comma ? comma + 1 : NULL;
    }
    *buf = copy;
    return (int)n;
}

/* Splits s and parses each item: as a long in [lo, hi] into lout[k] when lout is set, else
 * as a double in [dlo, dhi] into dout[k]; returns the count or -1 after the message. */
static int list_parse(const char *prog, const char *flag, const char *s, size_t max, long lo,
                      long hi, long *lout, double dlo, double dhi, double *dout)
{
    char *buf = NULL, **items = malloc((max ? max : 1) * sizeof *items);
    int n = items ? tw_cli_split_list(prog, flag, s, max, &buf, items) : -1;
    if (!items) fprintf(stderr, "%s: %s: out of memory\n", prog, flag);
    for (int k = 0; k < n; k++)
        if (lout ? tw_cli_parse_long(prog, flag, items[k], lo, hi, &lout[k])
                 : tw_cli_parse_double(prog, flag, items[k], dlo, dhi, &dout[k]))
            n = -1;
    free(buf);
    free(items);
    return n;
}

int tw_cli_parse_long_list(const char *prog, const char *flag, const char *s, long lo, long hi,
                           size_t max, long *out)
{
    return list_parse(prog, flag, s, max, lo, hi, out, 0, 0, NULL);
}

int tw_cli_parse_double_list(const char *prog, const char *flag, const char *s, double lo,
                             double hi, size_t max, double *out)
{
    return list_parse(prog, flag, s, max, 0, 0, NULL, lo, hi, out);
}
