/* family_internal.h — the layout of a tw_family and the built-in filter table; private to
 * format/basis (family.c, family_table.c, dwt.c).
 *
 * Invariants of a tw_family (kept by family_make in family.c):
 *   1. n is even, 2 <= n <= TW_FAMILY_MAX_LENGTH.
 *   2. h[0..n) is rec_lo, sum √2, orthonormal under double shifts (validated for custom
 *      filters; built-ins are PyWavelets' digits and hold it to ~1e-11, see family.c).
 *   3. g[j] = (-1)^j h[n-1-j] is rec_hi; the transforms use only h and g.
 *   4. Nothing changes after creation, so a handle may be shared by threads. */
#ifndef TW_FAMILY_INTERNAL_H
#define TW_FAMILY_INTERNAL_H

#include <stddef.h>

#include "triwave/family.h"

struct tw_family {
    char *name;          /* display name: built-in name or the file path / caller's name */
    size_t n;            /* filter length N (even) */
    double *h;           /* rec_lo, n coefficients (one allocation with g) */
    double *g;           /* rec_hi, n coefficients: g[j] = (-1)^j h[n-1-j] */
    unsigned vanishing;  /* vanishing moments of ψ, computed at creation */
    int builtin;         /* 1 for a built-in family */
};

/* One entry of the generated built-in table (family_table.c). */
typedef struct tw_family_builtin {
    const char *name;    /* PyWavelets name ("db4"); "haar" aliases db1 */
    unsigned n;          /* filter length */
    int scale_sqrt2;     /* 1 when the digits have sum 1 (coif) and must be multiplied by √2 */
    const double *c;     /* the digits as stored by PyWavelets */
} tw_family_builtin;

extern const tw_family_builtin tw_family_builtins[];  /* generated table */
extern const size_t tw_family_builtin_total;          /* its number of entries */

#endif
