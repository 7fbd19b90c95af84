/* family_arg_internal.h — checking a wavelet-family argument of a twgen command before
 * anything is created, with one message for every command (family_arg.c). */
#ifndef TW_FAMILY_ARG_INTERNAL_H
#define TW_FAMILY_ARG_INTERNAL_H

#include <stddef.h>

/* Checks that spec names a family tw_family_create accepts (a built-in name or a readable,
 * valid filter file).  Returns 0, or -1 after printing to stderr
 *   "PROG: FLAG: unknown family 'SPEC' (built-ins: haar, db1..db20, ...; or a filter file)"
 * when spec is neither, or "PROG: FLAG: MESSAGE" with the reader's reason when spec is a
 * filter file that cannot be used.  Either way the caller exits 2 (usage). */
int twgen_family_arg_check(const char *prog, const char *flag, const char *spec);

/* Writes the built-in families as a short list with ranges ("haar, db1..db20, ...") into
 * out[cap] (truncated, always terminated). */
void twgen_family_builtin_list(char *out, size_t cap);

#endif
