/* mesh_obj.c — Wavefront OBJ parser (positions, normals, polygon faces), two passes over the
 * bytes: the first counts so that every array is allocated once at its exact size, the
 * second parses and checks every index.  See mesh.h for what is accepted. */
#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/mesh_internal.h"

/* A line cursor over the file bytes, yielding NUL-terminated copies of each line. */
typedef struct obj_lines {
    const char *p;     /* next unread byte */
    const char *end;   /* one past the last byte */
    char *buf;         /* current line, NUL-terminated, CR stripped */
    size_t cap;        /* bytes allocated for buf */
    uint64_t line;     /* 1-based number of the current line */
} obj_lines;

/* Advances to the next line; returns 1 with lines->buf filled, 0 at the end, -1 on
 * allocation failure. */
static int obj_next_line(obj_lines *l)
{
    if (l->p >= l->end) return 0;
    const char *nl = memchr(l->p, '\n', (size_t)(l->end - l->p));
    const char *stop = nl ? nl : l->end;
    size_t n = (size_t)(stop - l->p);
    if (n + 1 > l->cap) {
        size_t cap = l->cap ? l->cap : 256;
        while (cap < n + 1) cap *= 2;
        char *b = realloc(l->buf, cap);
        if (!b) return -1;
        l->buf = b;
        l->cap = cap;
    }
    memcpy(l->buf, l->p, n);
    while (n > 0 && (l->buf[n - 1] == '\r')) n--;
    l->buf[n] = '\0';
    for (size_t i = 0; i < n; i++)
        if (l->buf[i] == '\0') l->buf[i] = ' '; /* embedded NULs are just odd whitespace */
    l->p = nl ? nl + 1 : l->end;
    l->line++;
    return 1;
}

/* Returns the pointer past leading blanks of s. */
static char *obj_skip_blank(char *s)
{
    while (*s == ' ' || *s == '\t' || *s == '\f' || *s == '\v') s++;
    return s;
}

/* Splits the keyword off a line: returns the start of the arguments and writes the keyword
 * (NUL-terminated in place) to *kw; *kw is "" for blank or comment lines. */
static char *obj_keyword(char *line, char **kw)
{
    char *s = obj_skip_blank(line);
    if (*s == '#' || *s == '\0') {
        *kw = s + strlen(s);
        return *kw;
    }
    char *k = s;
    while (*s && *s != ' ' && *s != '\t') s++;
    if (*s) *s++ = '\0';
    char *hash = strchr(s, '#');
    if (hash) *hash = '\0';
    *kw = k;
    return s;
}

/* Counts blank-separated tokens in s. */
static uint64_t obj_count_tokens(const char *s)
{
    uint64_t n = 0;
    while (*s) {
        while (*s == ' ' || *s == '\t') s++;
        if (!*s) break;
        n++;
        while (*s && *s != ' ' && *s != '\t') s++;
    }
    return n;
}

/* Parses up to `want` floats from s into out; returns how many were read, or -1 when a token
 * is not a finite number.  Extra tokens after `want` are ignored. */
static int obj_parse_floats(char *s, double *out, int want)
{
    int n = 0;
    while (n < want) {
        s = obj_skip_blank(s);
        if (!*s) break;
        char *end;
        errno = 0;
        double v = strtod(s, &end);
        if (end == s || (*end && *end != ' ' && *end != '\t') || !isfinite(v) ||
            fabs(v) > 3.0e38)
            return -1;
        out[n++] = v;
        s = end;
    }
    return n;
}

/* Resolves one OBJ index field (1-based or negative relative to `current` items so far)
 * against `total` items; returns 0 with *out 0-based, or -1 when out of range or not a
 * number.  *s advances past the digits. */
static int obj_index(char **s, uint64_t current, uint64_t total, uint32_t *out)
{
    char *end;
    errno = 0;
    long long v = strtoll(*s, &end, 10);
    if (end == *s || errno) return -1;
    *s = end;
    long long idx;
    if (v > 0) idx = v - 1;
    else if (v < 0) idx = (long long)current + v;
    else return -1;
    if (idx < 0 || (unsigned long long)idx >= total) return -1;
    *out = (uint32_t)idx;
    return 0;
}

/* Parses an OBJ buffer; see mesh_internal.h. */
tw_result tw_mesh_parse_obj(const char *name, const char *data, size_t size, tw_mesh *m,
                            uint32_t **nrm_count, tw_error *err)
{
    obj_lines L = {data, data + size, NULL, 0, 0};
    uint64_t nv = 0, nvn = 0, nvt = 0, ntri = 0;
    tw_result r = TW_OK;
    float *vn = NULL;
    uint32_t *use = NULL, *corner = NULL;
    int got;

    /* Pass 1: counts. */
    while ((got = obj_next_line(&L)) > 0) {
        char *kw, *args = obj_keyword(L.buf, &kw);
        if (!strcmp(kw, "v")) nv++;
        else if (!strcmp(kw, "vn")) nvn++;
        else if (!strcmp(kw, "vt")) nvt++;
        else if (!strcmp(kw, "f")) {
            uint64_t c = obj_count_tokens(args);
            if (c < 3) {
                r = tw_error_set(err, TW_ERR_CORRUPT,
                                 "%s:%llu: face has %llu vertices (at least 3 needed)", name,
                                 (unsigned long long)L.line, (unsigned long long)c);
                goto done;
            }
            ntri += c - 2;
        }
    }
    if (got < 0) goto oom;
    if (nv > TW_MESH_MAX_COUNT || ntri > TW_MESH_MAX_COUNT || nvn > TW_MESH_MAX_COUNT) {
        r = tw_error_set(err, TW_ERR_UNSUPPORTED,
                         "%s: %llu vertices / %llu triangles exceed the limit of %u", name,
                         (unsigned long long)nv, (unsigned long long)ntri, TW_MESH_MAX_COUNT);
        goto done;
    }
    m->vertex_count = (uint32_t)nv;
    m->triangle_count = (uint32_t)ntri;
    m->positions = malloc(3 * (size_t)nv * sizeof(float) + 1);
    m->normals = calloc(3 * (size_t)nv + 1, sizeof(float));
    m->triangles = malloc(3 * (size_t)ntri * sizeof(uint32_t) + 1);
    use = calloc((size_t)nv + 1, sizeof *use);
    vn = malloc(3 * (size_t)nvn * sizeof(float) + 1);
    if (!m->positions || !m->normals || !m->triangles || !use || !vn) goto oom;

    /* Pass 2: values and indices. */
    L.p = data;
    L.line = 0;
    uint64_t cv = 0, cvn = 0, cvt = 0, ct = 0;
    size_t corner_cap = 0;
    while ((got = obj_next_line(&L)) > 0) {
        char *kw, *args = obj_keyword(L.buf, &kw);
        if (!strcmp(kw, "v") || !strcmp(kw, "vn")) {
            double x[3];
            int isv = kw[1] == '\0';
            if (obj_parse_floats(args, x, 3) != 3) {
                r = tw_error_set(err, TW_ERR_CORRUPT,
                                 "%s:%llu: '%s' needs three finite numbers, got '%s'", name,
                                 (unsigned long long)L.line, kw, args);
                goto done;
            }
            float *dst = isv ? m->positions + 3 * cv++ : vn + 3 * cvn++;
            for (int a = 0; a < 3; a++) dst[a] = (float)x[a];
        } else if (!strcmp(kw, "vt")) {
            cvt++;
        } else if (!strcmp(kw, "f")) {
            uint64_t c = obj_count_tokens(args);
            if (c > corner_cap) {
                uint32_t *nc = realloc(corner, (size_t)c * sizeof *nc);
                if (!nc) goto oom;
                corner = nc;
                corner_cap = (size_t)c;
            }
            char *s = args;
            for (uint64_t k = 0; k < c; k++) {
                s = obj_skip_blank(s);
                uint32_t vi, ti, ni;
                int has_n = 0;
                if (obj_index(&s, cv, nv, &vi)) goto bad_corner;
                if (*s == '/') {
                    s++;
                    if (*s != '/') {
                        if (obj_index(&s, cvt, nvt, &ti)) goto bad_corner;
                    }
                    if (*s == '/') {
                        s++;
                        if (obj_index(&s, cvn, nvn, &ni)) goto bad_corner;
                        has_n = 1;
                    }
                }
                if (*s && *s != ' ' && *s != '\t') goto bad_corner;
                corner[k] = vi;
                if (has_n) {
                    float *dst = m->normals + 3 * (size_t)vi;
                    const float *src = vn + 3 * (size_t)ni;
                    if (ni >= cvn) {
                        r = tw_error_set(err, TW_ERR_CORRUPT,
                                         "%s:%llu: corner %llu names normal %u before it is "
                                         "defined", name, (unsigned long long)L.line,
                                         (unsigned long long)k + 1, ni + 1);
                        goto done;
                    }
                    for (int a = 0; a < 3; a++) dst[a] += src[a];
                    use[vi] = 1;
                }
                continue;
            bad_corner:
                r = tw_error_set(err, TW_ERR_CORRUPT,
                                 "%s:%llu: corner %llu of the face is not a valid v[/vt][/vn] "
                                 "reference (%llu v, %llu vt, %llu vn defined so far)",
                                 name, (unsigned long long)L.line, (unsigned long long)k + 1,
                                 (unsigned long long)cv, (unsigned long long)cvt,
                                 (unsigned long long)cvn);
                goto done;
            }
            for (uint64_t k = 1; k + 1 < c; k++) {
                uint32_t *t = m->triangles + 3 * ct++;
                t[0] = corner[0];
                t[1] = corner[k];
                t[2] = corner[k + 1];
            }
        }
    }
    if (got < 0) goto oom;
    goto done;
oom:
    r = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", name);
done:
    free(L.buf);
    free(vn);
    free(corner);
    if (r != TW_OK) {
        free(use);
        use = NULL;
    }
    *nrm_count = use;
    return r;
}
