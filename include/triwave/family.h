/* triwave/family.h — orthonormal wavelet families: built-in (PyWavelets names) and custom.
 *
 * A family is defined by its low-pass reconstruction filter h (PyWavelets `rec_lo`, sum √2,
 * length N even).  Derived filters follow PyWavelets:
 *   dec_lo[i] = h[N-1-i],  rec_hi[i] = (-1)^i h[N-1-i],  dec_hi[i] = (-1)^(N-1-i) h[i].
 * The scaling function φ has support [0, N-1]; the wavelet ψ has support of width N-1.
 * Built-in names: haar, db1..db20 (db1 = haar), sym2..sym20, coif1..coif5; filters equal
 * PyWavelets' digits (docs/CONVENTIONS.md).  A family handle is immutable once created and
 * may be shared by threads. */
#ifndef TRIWAVE_FAMILY_H
#define TRIWAVE_FAMILY_H

#include "triwave/common.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct tw_family tw_family;

/* Longest filter accepted (built-ins go to 40; custom filters are refused above this). */
#define TW_FAMILY_MAX_LENGTH 256

/* Tolerance of the custom-filter checks: |Σh − √2| and |Σ h_k h_{k+2m} − δ_m|. */
#define TW_FAMILY_FILTER_TOLERANCE 1e-12

/* Creates a family from a built-in name ("coif2") or, when `spec` names no built-in
 * family, from a filter file (one coefficient a line; '#' starts a comment; blank lines
 * ignored).  Custom filters are validated: even length >= 2, all finite, sum √2 to 1e-12,
 * orthonormal to 1e-12 (Σ h_k h_{k+2m} = δ_m); a failure names the condition and by how much
 * it failed.  Files larger than 1 MiB or filters longer than TW_FAMILY_MAX_LENGTH are refused.
 * A spec that is neither gives TW_ERR_NOT_FOUND.  On success *out owns a new handle (tw_family_destroy); on error *out is NULL. */
TW_API tw_result tw_family_create(const char *spec, tw_family **out, tw_error *err);

/* Creates a family from n coefficients of rec_lo under the given display name, with the
 * same validation as a filter file.  The coefficients are copied. */
TW_API tw_result tw_family_from_filter(const char *name, const double *rec_lo, size_t n,
                                       tw_family **out, tw_error *err);

/* Creates a family from the text of a filter file (len bytes, need not be NUL-terminated;
 * same format, limits and validation as tw_family_create; messages start with `name`).
 * Lets a tool rebuild a custom family from filter text it stored elsewhere. */
TW_API tw_result tw_family_from_text(const char *name, const char *text, size_t len,
                                     tw_family **out, tw_error *err);

/* Frees a family; NULL is ignored. */
TW_API void tw_family_destroy(tw_family *f);

/* Returns the family's name ("coif2", or the custom name / file path); never NULL. */
TW_API const char *tw_family_name(const tw_family *f);

/* Returns the filter length N (2 for haar). */
TW_API size_t tw_family_length(const tw_family *f);

/* Returns the N coefficients of rec_lo (borrowed; valid while f lives). */
TW_API const double *tw_family_rec_lo(const tw_family *f);

/* Returns the number of vanishing moments p of ψ, computed from the filter: the largest p
 * with Σ_k (-1)^k k^q h_k ≈ 0 for all q < p (relative tolerance documented in family.c). */
TW_API unsigned tw_family_vanishing_moments(const tw_family *f);

/* Returns the width of the support of φ and ψ, N-1 (0 would mean a delta; never returned). */
TW_API unsigned tw_family_support(const tw_family *f);

/* Returns the N coefficients of rec_hi, g[j] = (-1)^j h[N-1-j] (borrowed; valid while f
 * lives). */
TW_API const double *tw_family_rec_hi(const tw_family *f);

/* Returns max over m of |Σ_k h_k h_{k+2m} − δ_m|: how far the filter is from orthonormal.
 * About 1e-16 for db/coif; PyWavelets' sym digits reach 1.4e-11 (sym20), see family.c. */
TW_API double tw_family_orthonormality_error(const tw_family *f);

/* Tolerance of tw_family_equal: the custom-filter tolerance, so two filters that both pass
 * validation and agree to it define the same family to the precision triwave guarantees. */
#define TW_FAMILY_EQUAL_TOLERANCE TW_FAMILY_FILTER_TOLERANCE

/* Returns 1 when a and b have filters of the same length whose rec_lo coefficients differ by
 * at most TW_FAMILY_EQUAL_TOLERANCE each (names are not compared), 0 otherwise or when either
 * is NULL.  The one family comparison of the library and the tools. */
TW_API int tw_family_equal(const tw_family *a, const tw_family *b);

/* Returns 1 when f's filter has length n and each rec_lo coefficient is within
 * TW_FAMILY_EQUAL_TOLERANCE of rec_lo[i] (the test tw_family_equal applies), 0 otherwise or
 * when f or rec_lo is NULL.  For filters read from a file before a handle is built. */
TW_API int tw_family_matches(const tw_family *f, const double *rec_lo, size_t n);

/* Returns 1 when f is built in, 0 for a custom filter. */
TW_API int tw_family_is_builtin(const tw_family *f);

/* Returns the number of built-in family names (including the alias "haar"). */
TW_API size_t tw_family_builtin_count(void);

/* Returns the i-th built-in name, or NULL when i >= tw_family_builtin_count(). */
TW_API const char *tw_family_builtin_name(size_t i);

#ifdef __cplusplus
}
#endif
#endif
