/* family.c — wavelet families: the built-in PyWavelets filters, custom filter files, their
 * validation, and the properties derived from a filter (vanishing moments, support).
 *
 * Numerical notes (measured on PyWavelets 1.1.1's digits, scripts/gen_pywt_reference.py):
 *   - db and coif digits are orthonormal to ~2e-16.  PyWavelets' sym digits are not as good:
 *     max |Σ h_k h_{k+2m} − δ_m| is 1e-13..5e-12 for sym2..sym19 and 1.4e-11 for sym20.  The
 *     built-ins are kept verbatim (they must equal pywt's rec_lo); only custom filters are
 *     held to TW_FAMILY_FILTER_TOLERANCE.
 *   - Vanishing moments: p is the largest p with r_q <= 1e-9 for every q < p, where
 *         r_q = |Σ_k (-1)^k (k−c)^q h_k| / Σ_k |(k−c)^q h_k|,   c = (N−1)/2.
 *     Centring at c keeps the powers small; the moments that vanish in exact arithmetic give
 *     r_q <= 5.1e-12 (worst: sym3, from its digits), the first one that does not gives
 *     r_q >= 5.2e-7 (db20), so 1e-9 has a margin of ~200 on both sides for every built-in.
 *     It stays reliable for filters up to length ~54 (db27); beyond that cancellation in
 *     double precision blurs the two (db28 reads 29 instead of 28). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/basis/family_internal.h"
#include "format/common/error_internal.h"

#define FAMILY_FILE_MAX_BYTES (1u << 20) /* custom filter files larger than this are refused */
#define VANISHING_TOLERANCE 1e-9         /* r_q threshold, see the file comment */

/* ---- creation and validation ------------------------------------------------------- */

/* Returns the largest p such that the first p moments of ψ vanish (see the file comment). */
static unsigned family_vanishing_moments(const double *h, size_t n)
{
    double c = 0.5 * (double)(n - 1);
    unsigned p = 0;
    for (size_t q = 0; q < n; q++) {
        double sum = 0.0, mag = 0.0;
        for (size_t k = 0; k < n; k++) {
            double t = h[k] * pow((double)k - c, (double)q);
            sum += (k & 1) ? -t : t;
            mag += fabs(t);
        }
        if (!(mag > 0.0) || fabs(sum) > VANISHING_TOLERANCE * mag) break;
        p++;
    }
    return p;
}

/* Returns max_m |Σ_k h_k h_{k+2m} − δ_m| for m = 0..n/2-1; *worst_m gets the m (may be NULL). */
static double family_orth_error(const double *h, size_t n, size_t *worst_m)
{
    double worst = 0.0;
    size_t wm = 0;
    for (size_t m = 0; 2 * m < n; m++) {
        double s = 0.0;
        for (size_t k = 0; k + 2 * m < n; k++) s += h[k] * h[k + 2 * m];
        double e = fabs(s - (m == 0 ? 1.0 : 0.0));
        if (e > worst) {
            worst = e;
            wm = m;
        }
    }
    if (worst_m) *worst_m = wm;
    return worst;
}

/* Allocates a family named `name` from h[0..n) (already validated); returns NULL if out of
 * memory. */
static tw_family *family_make(const char *name, const double *h, size_t n, double scale,
                              int builtin)
{
    tw_family *f = calloc(1, sizeof *f);
    size_t len = strlen(name);
    if (!f) return NULL;
    f->name = malloc(len + 1);
    f->h = malloc(2 * n * sizeof *f->h);
    if (!f->name || !f->h) {
        tw_family_destroy(f);
        return NULL;
    }
    memcpy(f->name, name, len + 1);
    f->g = f->h + n;
    f->n = n;
    for (size_t i = 0; i < n; i++) f->h[i] = scale == 1.0 ? h[i] : h[i] * scale;
    for (size_t j = 0; j < n; j++) f->g[j] = (j & 1) ? -f->h[n - 1 - j] : f->h[n - 1 - j];
    f->vanishing = family_vanishing_moments(f->h, n);
    f->builtin = builtin;
    return f;
}

/* Checks a custom filter as family.h promises; returns TW_OK or TW_ERR_INVALID_ARGUMENT with
 * a message that starts with `name` and names the condition and the amount. */
static tw_result family_validate(const char *name, const double *h, size_t n, tw_error *err)
{
    if (n == 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: no coefficients (need an even "
                            "number >= 2)", name);
    if (n % 2 != 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: odd length %zu (an orthonormal "
                            "filter has even length)", name, n);
    if (n > TW_FAMILY_MAX_LENGTH)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: length %zu exceeds the limit "
                            "%d", name, n, TW_FAMILY_MAX_LENGTH);
    double sum = 0.0;
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(h[i]))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: coefficient %zu is not "
                                "finite (%g)", name, i, h[i]);
        sum += h[i];
    }
    double dev = fabs(sum - sqrt(2.0));
    if (!(dev <= TW_FAMILY_FILTER_TOLERANCE))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: sum %.6g differs from √2 by "
                            "%.2e (must be within %g)", name, sum, dev,
                            TW_FAMILY_FILTER_TOLERANCE);
    size_t m = 0;
    double oe = family_orth_error(h, n, &m);
    if (!(oe <= TW_FAMILY_FILTER_TOLERANCE)) {
        if (m == 0)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: not orthonormal: Σ h_k² = "
                                "%.17g differs from 1 by %.2e (must be within %g)", name,
                                oe + 1.0, oe, TW_FAMILY_FILTER_TOLERANCE);
        double s = 0.0;
        for (size_t k = 0; k + 2 * m < n; k++) s += h[k] * h[k + 2 * m];
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: not orthonormal: Σ h_k h_{k+%zu} "
                            "= %.2e (must be 0 within %g)", name, 2 * m, s,
                            TW_FAMILY_FILTER_TOLERANCE);
    }
    return TW_OK;
}

/* Returns the built-in table entry called `name`, or NULL. */
static const tw_family_builtin *family_find_builtin(const char *name)
{
    for (size_t i = 0; i < tw_family_builtin_total; i++)
        if (strcmp(tw_family_builtins[i].name, name) == 0) return &tw_family_builtins[i];
    return NULL;
}

tw_result tw_family_from_filter(const char *name, const double *rec_lo, size_t n,
                                tw_family **out, tw_error *err)
{
    if (out) *out = NULL;
    if (!name || !out || (!rec_lo && n > 0))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_family_from_filter: NULL "
                            "argument");
    tw_result r = family_validate(name, rec_lo, n, err);
    if (r != TW_OK) return r;
    *out = family_make(name, rec_lo, n, 1.0, 0);
    if (!*out)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", name);
    tw_error_clear(err);
    return TW_OK;
}

/* ---- filter files --------------------------------------------------------------------- */

/* Reads all of `path` into a NUL-terminated malloc'd buffer (caller frees) of at most
 * FAMILY_FILE_MAX_BYTES; returns TW_OK, TW_ERR_NOT_FOUND / TW_ERR_IO with a message. */
static tw_result family_read_file(const char *path, char **text, tw_error *err)
{
    *text = NULL;
    FILE *fp = fopen(path, "rb");
    if (!fp) {
        int e = errno;
        return tw_error_set(err, e == ENOENT ? TW_ERR_NOT_FOUND : TW_ERR_IO,
                            "'%s' is neither a built-in family (haar, db1..db20, sym2..sym20, "
                            "coif1..coif5) nor a readable filter file: %s", path, strerror(e));
    }
    char *buf = malloc(FAMILY_FILE_MAX_BYTES + 1);
    if (!buf) {
        fclose(fp);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", path);
    }
    errno = 0;
    size_t got = fread(buf, 1, FAMILY_FILE_MAX_BYTES + 1, fp);
    int bad = ferror(fp), e = errno;
    fclose(fp);
    if (bad) {
        free(buf);
        return tw_error_set(err, TW_ERR_IO, "%s: cannot read the filter file: %s", path,
                            strerror(e ? e : EIO));
    }
    if (got > FAMILY_FILE_MAX_BYTES) {
        free(buf);
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: filter file larger than %u "
                            "bytes", path, FAMILY_FILE_MAX_BYTES);
    }
    if (memchr(buf, '\0', got)) {
        free(buf);
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: contains a NUL byte (not a "
                            "text file)", path);
    }
    buf[got] = '\0';
    *text = buf;
    return TW_OK;
}

/* Parses a filter text (one number a line, '#' comments, blank lines) into coefficients
 * c[0..*n) (capacity TW_FAMILY_MAX_LENGTH); returns TW_OK or TW_ERR_INVALID_ARGUMENT with a
 * message naming the file and the line. */
static tw_result family_parse(const char *path, char *text, double *c, size_t *n,
                              tw_error *err)
{
    size_t count = 0, line = 0;
    char *p = text;
    while (*p) {
        char *eol = strchr(p, '\n');
        char *next = eol ? eol + 1 : p + strlen(p);
        if (eol) *eol = '\0';
        line++;
        char *hash = strchr(p, '#');
        if (hash) *hash = '\0';
        while (*p == ' ' || *p == '\t' || *p == '\r') p++;
        char *end = p + strlen(p);
        while (end > p && (end[-1] == ' ' || end[-1] == '\t' || end[-1] == '\r')) end--;
        *end = '\0';
        if (*p) {
            char *stop = NULL;
            errno = 0;
            double v = strtod(p, &stop);
            if (stop == p) {
                return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: line %zu: '%.40s' is "
                                    "not a number", path, line, p);
            }
            if (*stop) {
                return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: line %zu: '%.40s' is "
                                    "not a single number (one coefficient a line)", path, line,
                                    p);
            }
            if (!isfinite(v))
                return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: line %zu: coefficient "
                                    "is not finite ('%.40s')", path, line, p);
            if (count == TW_FAMILY_MAX_LENGTH)
                return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: line %zu: more than %d "
                                    "coefficients", path, line, TW_FAMILY_MAX_LENGTH);
            c[count++] = v;
        }
        p = next;
    }
    *n = count;
    return TW_OK;
}

/* Parses the NUL-terminated text buf (modified) named `name` and creates the family. */
static tw_result family_from_buffer(const char *name, char *buf, tw_family **out,
                                    tw_error *err)
{
    double c[TW_FAMILY_MAX_LENGTH];
    size_t n = 0;
    tw_result r = family_parse(name, buf, c, &n, err);
    if (r != TW_OK) return r;
    return tw_family_from_filter(name, c, n, out, err);
}

tw_result tw_family_from_text(const char *name, const char *text, size_t len, tw_family **out,
                              tw_error *err)
{
    if (out) *out = NULL;
    if (!name || !out || (!text && len > 0))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_family_from_text: NULL "
                            "argument");
    if (len > FAMILY_FILE_MAX_BYTES)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: filter text larger than %u "
                            "bytes", name, FAMILY_FILE_MAX_BYTES);
    if (len > 0 && memchr(text, '\0', len))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: contains a NUL byte (not a "
                            "text file)", name);
    char *buf = malloc(len + 1);
    if (!buf) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", name);
    if (len > 0) memcpy(buf, text, len);
    buf[len] = '\0';
    tw_result r = family_from_buffer(name, buf, out, err);
    free(buf);
    return r;
}

tw_result tw_family_create(const char *spec, tw_family **out, tw_error *err)
{
    if (out) *out = NULL;
    if (!spec || !out)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_family_create: NULL argument");
    if (!*spec)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_family_create: empty family "
                            "name");
    const tw_family_builtin *b = family_find_builtin(spec);
    if (b) {
        *out = family_make(b->name, b->c, b->n, b->scale_sqrt2 ? sqrt(2.0) : 1.0, 1);
        if (!*out) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", spec);
        tw_error_clear(err);
        return TW_OK;
    }
    char *text = NULL;
    tw_result r = family_read_file(spec, &text, err);
    if (r != TW_OK) return r;
    r = family_from_buffer(spec, text, out, err);
    free(text);
    return r;
}

void tw_family_destroy(tw_family *f)
{
    if (!f) return;
    free(f->name);
    free(f->h);
    free(f);
}

/* ---- accessors ------------------------------------------------------------------------ */

const char *tw_family_name(const tw_family *f) { return f ? f->name : "(null)"; }

size_t tw_family_length(const tw_family *f) { return f ? f->n : 0; }

const double *tw_family_rec_lo(const tw_family *f) { return f ? f->h : NULL; }

const double *tw_family_rec_hi(const tw_family *f) { return f ? f->g : NULL; }

double tw_family_orthonormality_error(const tw_family *f)
{
    return f ? family_orth_error(f->h, f->n, NULL) : INFINITY;
}

unsigned tw_family_vanishing_moments(const tw_family *f) { return f ? f->vanishing : 0; }

unsigned tw_family_support(const tw_family *f) { return f ? (unsigned)(f->n - 1) : 0; }

int tw_family_is_builtin(const tw_family *f) { return f ? f->builtin : 0; }

size_t tw_family_builtin_count(void) { return tw_family_builtin_total; }

const char *tw_family_builtin_name(size_t i)
{
    return i < tw_family_builtin_total ? tw_family_builtins[i].name : NULL;
}

int tw_family_matches(const tw_family *f, const double *rec_lo, size_t n)
{
    if (!f || !rec_lo || f->n != n) return 0;
    for (size_t i = 0; i < n; i++)
        if (!(fabs(f->h[i] - rec_lo[i]) <= TW_FAMILY_EQUAL_TOLERANCE)) return 0;
    return 1;
}

int tw_family_equal(const tw_family *a, const tw_family *b)
{
    return a && b && tw_family_matches(a, b->h, b->n);
}
