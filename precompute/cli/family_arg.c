/* family_arg.c — one check and one message for a family argument (family_arg_internal.h). */
#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "precompute/cli/family_arg_internal.h"
#include "triwave/family.h"

/* Splits a name into its letters and trailing number ("db12" -> "db", 12); a name without a
 * trailing number gets -1. */
static long family_split(const char *name, char *prefix, size_t cap)
{
    size_t n = strlen(name), i = n;
    while (i > 0 && isdigit((unsigned char)name[i - 1])) i--;
    size_t p = i < cap ? i : cap - 1;
    memcpy(prefix, name, p);
    prefix[p] = '\0';
    return i < n ? strtol(name + i, NULL, 10) : -1;
}

/* Writes the built-in list with consecutive numbers merged into ranges; see header. */
void twgen_family_builtin_list(char *out, size_t cap)
{
    size_t used = 0, count = tw_family_builtin_count();
    out[0] = '\0';
    for (size_t i = 0; i < count;) {
        char pre[32], next[32];
        long first = family_split(tw_family_builtin_name(i), pre, sizeof pre), last = first;
        size_t j = i + 1;
        while (first >= 0 && j < count &&
               family_split(tw_family_builtin_name(j), next, sizeof next) == last + 1 &&
               !strcmp(next, pre))
            last++, j++;
        int w = last > first
                    ? snprintf(out + used, cap - used, "%s%s..%s", i ? ", " : "",
                               tw_family_builtin_name(i), tw_family_builtin_name(j - 1))
                    : snprintf(out + used, cap - used, "%s%s", i ? ", " : "",
                               tw_family_builtin_name(i));
        if (w < 0 || (size_t)w >= cap - used) return;
        used += (size_t)w;
        i = j;
    }
}

/* Checks one family argument; see header. */
int twgen_family_arg_check(const char *prog, const char *flag, const char *spec)
{
    tw_family *f = NULL;
    tw_error e;
    tw_result r = tw_family_create(spec, &f, &e);
    tw_family_destroy(f);
    if (r == TW_OK) return 0;
    if (r == TW_ERR_NOT_FOUND) {
        char list[512];
        twgen_family_builtin_list(list, sizeof list);
        fprintf(stderr, "%s: %s: unknown family '%s' (built-ins: %s; or a filter file)\n", prog,
                flag, spec, list);
    } else {
        fprintf(stderr, "%s: %s: %s\n", prog, flag, e.message);
    }
    return -1;
}
