/* mesh_ply.c — PLY parser (ascii 1.0 and binary_little_endian 1.0): reads the header into a
 * small schema, checks the counts against the bytes available, then reads the vertex and
 * face elements and skips every other element and property, lists included.  The same
 * reader gives named per-vertex scalar properties (tw_ply_read_vertex_props: colours and
 * masks of observations). */
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/mesh_internal.h"

#define PLY_MAX_ELEMENTS 64
#define PLY_MAX_PROPS 64
#define PLY_MAX_LIST 1000000u /* longest polygon accepted */

typedef enum ply_type { PLY_NONE = 0, PLY_I8, PLY_U8, PLY_I16, PLY_U16, PLY_I32, PLY_U32,
                        PLY_F32, PLY_F64 } ply_type;

typedef struct ply_prop {
    char name[64];      /* property name */
    ply_type type;      /* scalar type, or the item type of a list */
    ply_type count_type; /* PLY_NONE for scalars; the list count type otherwise */
} ply_prop;

typedef struct ply_element {
    char name[64];                 /* element name */
    uint64_t count;                /* instances */
    unsigned nprops;               /* properties used */
    ply_prop props[PLY_MAX_PROPS]; /* in file order */
} ply_element;

typedef struct ply_reader {
    const char *name;     /* file name for messages */
    const char *p, *end;  /* body cursor */
    int binary;           /* 1 = binary_little_endian */
    uint64_t line;        /* ascii: current line number */
    char *tok;            /* ascii: current line copy */
    size_t tok_cap;       /* bytes allocated for tok */
    char *tp;             /* ascii: cursor in tok */
} ply_reader;

/* Returns the byte size of a type (0 for PLY_NONE). */
static size_t ply_size(ply_type t)
{
    static const size_t sz[] = {0, 1, 1, 2, 2, 4, 4, 4, 8};
    return sz[t];
}

/* Maps a PLY type word (both spellings) to a type; PLY_NONE when unknown. */
static ply_type ply_type_parse(const char *w)
{
    static const struct { const char *a, *b; ply_type t; } map[] = {
        {"char", "int8", PLY_I8},     {"uchar", "uint8", PLY_U8},   {"short", "int16", PLY_I16},
        {"ushort", "uint16", PLY_U16}, {"int", "int32", PLY_I32},   {"uint", "uint32", PLY_U32},
        {"float", "float32", PLY_F32}, {"double", "float64", PLY_F64}};
    for (size_t i = 0; i < sizeof map / sizeof map[0]; i++)
        if (!strcmp(w, map[i].a) || !strcmp(w, map[i].b)) return map[i].t;
    return PLY_NONE;
}

/* Decodes one little-endian binary value of type t at p. */
static double ply_decode(const unsigned char *p, ply_type t)
{
    uint64_t u = 0;
    size_t n = ply_size(t);
    for (size_t i = 0; i < n; i++) u |= (uint64_t)p[i] << (8 * i);
    switch (t) {
    case PLY_I8: return (double)(int8_t)u;
    case PLY_U8: return (double)(uint8_t)u;
    case PLY_I16: return (double)(int16_t)u;
    case PLY_U16: return (double)(uint16_t)u;
    case PLY_I32: return (double)(int32_t)u;
    case PLY_U32: return (double)(uint32_t)u;
    case PLY_F32: { uint32_t w = (uint32_t)u; float f; memcpy(&f, &w, 4); return f; }
    case PLY_F64: { double d; memcpy(&d, &u, 8); return d; }
    default: return 0.0;
    }
}

/* ascii: loads the next non-empty line into r->tok; returns 1, 0 at the end, -1 on OOM. */
static int ply_ascii_line(ply_reader *r)
{
    for (;;) {
        if (r->p >= r->end) return 0;
        const char *nl = memchr(r->p, '\n', (size_t)(r->end - r->p));
        const char *stop = nl ? nl : r->end;
        size_t n = (size_t)(stop - r->p);
        if (n + 1 > r->tok_cap) {
            size_t cap = r->tok_cap ? r->tok_cap : 256;
            while (cap < n + 1) cap *= 2;
            char *b = realloc(r->tok, cap);
            if (!b) return -1;
            r->tok = b;
            r->tok_cap = cap;
        }
        memcpy(r->tok, r->p, n);
        r->tok[n] = '\0';
        for (size_t i = 0; i < n; i++)
            if (r->tok[i] == '\0' || r->tok[i] == '\r') r->tok[i] = ' ';
        r->p = nl ? nl + 1 : r->end;
        r->line++;
        r->tp = r->tok;
        while (*r->tp == ' ' || *r->tp == '\t') r->tp++;
        if (*r->tp) return 1;
    }
}

/* ascii: reads the next number of the current line into *v; 0 ok, -1 when the line ended
 * or the token is not a number of type t (integers must be integral and in range). */
static int ply_ascii_value(ply_reader *r, ply_type t, double *v)
{
    char *s = r->tp, *end;
    while (*s == ' ' || *s == '\t') s++;
    if (!*s) return -1;
    errno = 0;
    double x = strtod(s, &end);
    if (end == s || (*end && *end != ' ' && *end != '\t') || !isfinite(x)) return -1;
    if (t != PLY_F32 && t != PLY_F64) {
        static const double lo[] = {0, -128, 0, -32768, 0, -2147483648.0, 0};
        static const double hi[] = {0, 127, 255, 32767, 65535, 2147483647.0, 4294967295.0};
        if (x != floor(x) || x < lo[t] || x > hi[t]) return -1;
    }
    r->tp = end;
    *v = x;
    return 0;
}

/* Reads one value of type t (binary or ascii) into *v; 0 ok, -1 on truncation or a bad token. */
static int ply_value(ply_reader *r, ply_type t, double *v)
{
    if (!r->binary) return ply_ascii_value(r, t, v);
    size_t n = ply_size(t);
    if ((size_t)(r->end - r->p) < n) return -1;
    *v = ply_decode((const unsigned char *)r->p, t);
    r->p += n;
    return 0;
}

/* Parses the header (up to and including end_header) into elements; returns the number of
 * elements or -1 with *err set. */
static int ply_header(ply_reader *r, ply_element *el, int *binary, tw_error *err)
{
    int nel = 0, have_format = 0;
    r->line = 0;
    for (;;) {
        int got = ply_ascii_line(r);
        if (got <= 0) {
            tw_error_set(err, TW_ERR_CORRUPT, "%s: header ends before end_header", r->name);
            return -1;
        }
        char *words[6] = {0};
        int nw = 0;
        for (char *s = strtok(r->tp, " \t"); s && nw < 6; s = strtok(NULL, " \t")) words[nw++] = s;
        if (r->line == 1) {
            if (strcmp(words[0], "ply") || nw != 1) goto bad;
        } else if (!strcmp(words[0], "format")) {
            if (nw != 3 || strcmp(words[2], "1.0")) goto bad;
            if (!strcmp(words[1], "ascii")) *binary = 0;
            else if (!strcmp(words[1], "binary_little_endian")) *binary = 1;
            else {
                tw_error_set(err, TW_ERR_UNSUPPORTED, "%s:%llu: format '%s' not supported "
                             "(ascii and binary_little_endian are)", r->name,
                             (unsigned long long)r->line, words[1]);
                return -1;
            }
            have_format = 1;
        } else if (!strcmp(words[0], "comment") || !strcmp(words[0], "obj_info")) {
        } else if (!strcmp(words[0], "element")) {
            char *end;
            if (nw != 3 || nel == PLY_MAX_ELEMENTS || strlen(words[1]) >= 64) goto bad;
            errno = 0;
            unsigned long long c = strtoull(words[2], &end, 10);
            if (*end || errno || words[2][0] == '-') goto bad;
            memset(&el[nel], 0, sizeof el[nel]);
            strcpy(el[nel].name, words[1]);
            el[nel].count = c;
            nel++;
        } else if (!strcmp(words[0], "property")) {
            if (nel == 0 || el[nel - 1].nprops == PLY_MAX_PROPS) goto bad;
            ply_prop *p = &el[nel - 1].props[el[nel - 1].nprops];
            memset(p, 0, sizeof *p);
            const char *pname;
            if (nw == 5 && !strcmp(words[1], "list")) {
                p->count_type = ply_type_parse(words[2]);
                p->type = ply_type_parse(words[3]);
                pname = words[4];
                if (p->count_type == PLY_NONE || p->count_type >= PLY_F32) goto bad;
            } else if (nw == 3) {
                p->type = ply_type_parse(words[1]);
                pname = words[2];
            } else goto bad;
            if (p->type == PLY_NONE || strlen(pname) >= 64) goto bad;
            strcpy(p->name, pname);
            el[nel - 1].nprops++;
        } else if (!strcmp(words[0], "end_header")) {
            if (!have_format) {
                tw_error_set(err, TW_ERR_CORRUPT, "%s: header has no format line", r->name);
                return -1;
            }
            return nel;
        } else goto bad;
        continue;
    bad:
        tw_error_set(err, TW_ERR_CORRUPT, "%s:%llu: malformed header line", r->name,
                     (unsigned long long)r->line);
        return -1;
    }
}

/* Returns the index of property `name` in e, or -1. */
static int ply_find(const ply_element *e, const char *name)
{
    for (unsigned i = 0; i < e->nprops; i++)
        if (!strcmp(e->props[i].name, name)) return (int)i;
    return -1;
}

/* Returns the smallest number of body bytes one instance of e can take. */
static uint64_t ply_min_bytes(const ply_element *e, int binary)
{
    uint64_t n = 0;
    for (unsigned i = 0; i < e->nprops; i++)
        n += binary ? ply_size(e->props[i].count_type ? e->props[i].count_type : e->props[i].type)
                    : 2;
    return n ? n : 1;
}

/* Formats "FILE:LINE" (ascii) or "FILE: ELEMENT INDEX" (binary) into buf for messages. */
static const char *ply_where(const ply_reader *r, const ply_element *e, uint64_t i, char *buf,
                             size_t n)
{
    if (r->binary)
        snprintf(buf, n, "%s: %s %llu", r->name, e->name, (unsigned long long)i);
    else
        snprintf(buf, n, "%s:%llu", r->name, (unsigned long long)r->line);
    return buf;
}

/* Parses a PLY buffer; see mesh_internal.h. */
tw_result tw_mesh_parse_ply(const char *name, const char *data, size_t size, tw_mesh *m,
                            uint32_t **nrm_count, tw_error *err)
{
    ply_element *el = calloc(PLY_MAX_ELEMENTS, sizeof *el);
    ply_reader r = {name, data, data + size, 0, 0, NULL, 0, NULL};
    uint32_t *use = NULL, *corner = NULL;
    size_t corner_cap = 0, tri_cap = 0;
    tw_result res = TW_OK;
    char where[600];
    int binary = 0;
    *nrm_count = NULL;
    if (!el) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", name);
    int nel = ply_header(&r, el, &binary, err);
    if (nel < 0) {
        res = err ? err->code : TW_ERR_CORRUPT;
        goto done;
    }
    r.binary = binary;
    int iv = -1, ifc = -1;
    for (int e = 0; e < nel; e++) {
        if (!strcmp(el[e].name, "vertex") && iv < 0) iv = e;
        if (!strcmp(el[e].name, "face") && ifc < 0) ifc = e;
    }
    if (iv < 0 || ifc < 0) {
        res = tw_error_set(err, TW_ERR_CORRUPT, "%s: needs elements 'vertex' and 'face'", name);
        goto done;
    }
    int px = ply_find(&el[iv], "x"), py = ply_find(&el[iv], "y"), pz = ply_find(&el[iv], "z");
    int pnx = ply_find(&el[iv], "nx"), pny = ply_find(&el[iv], "ny"), pnz = ply_find(&el[iv], "nz");
    int pfi = ply_find(&el[ifc], "vertex_indices");
    if (pfi < 0) pfi = ply_find(&el[ifc], "vertex_index");
    int has_n = pnx >= 0 && pny >= 0 && pnz >= 0;
    if (px < 0 || py < 0 || pz < 0) {
        res = tw_error_set(err, TW_ERR_CORRUPT, "%s: element vertex lacks x, y or z", name);
        goto done;
    }
    int coord_props[6] = {px, py, pz, pnx, pny, pnz};
    for (int k = 0; k < (has_n ? 6 : 3); k++)
        if (el[iv].props[coord_props[k]].count_type != PLY_NONE) {
            res = tw_error_set(err, TW_ERR_CORRUPT, "%s: vertex property %s is a list", name,
                               el[iv].props[coord_props[k]].name);
            goto done;
        }
    if (pfi < 0 || el[ifc].props[pfi].count_type == PLY_NONE ||
        el[ifc].props[pfi].type >= PLY_F32) {
        res = tw_error_set(err, TW_ERR_CORRUPT,
                           "%s: element face needs an integer list 'vertex_indices'", name);
        goto done;
    }
    /* Counts against the bytes available, before allocating. */
    uint64_t remaining = (uint64_t)(r.end - r.p), need = 0;
    for (int e = 0; e < nel; e++) {
        uint64_t mb = ply_min_bytes(&el[e], binary);
        if (el[e].count > remaining / mb || need + el[e].count * mb > remaining) {
            res = tw_error_set(err, TW_ERR_CORRUPT,
                               "%s: element %s claims %llu instances but only %llu body bytes "
                               "remain", name, el[e].name, (unsigned long long)el[e].count,
                               (unsigned long long)remaining);
            goto done;
        }
        need += el[e].count * mb;
    }
    if (el[iv].count > TW_MESH_MAX_COUNT || el[ifc].count > TW_MESH_MAX_COUNT) {
        res = tw_error_set(err, TW_ERR_UNSUPPORTED, "%s: more than %u vertices or faces", name,
                           TW_MESH_MAX_COUNT);
        goto done;
    }
    m->vertex_count = (uint32_t)el[iv].count;
    m->positions = malloc(3 * (size_t)m->vertex_count * sizeof(float) + 1);
    m->normals = calloc(3 * (size_t)m->vertex_count + 1, sizeof(float));
    use = calloc((size_t)m->vertex_count + 1, sizeof *use);
    tri_cap = (size_t)el[ifc].count + 1;
    m->triangles = malloc(3 * tri_cap * sizeof(uint32_t));
    if (!m->positions || !m->normals || !use || !m->triangles) goto oom;

    uint64_t ntri = 0;
    for (int e = 0; e < nel; e++) {
        const ply_element *E = &el[e];
        for (uint64_t i = 0; i < E->count; i++) {
            if (!binary) {
                int got = ply_ascii_line(&r);
                if (got < 0) goto oom;
                if (got == 0) {
                    res = tw_error_set(err, TW_ERR_CORRUPT, "%s: file ends in element %s %llu",
                                       name, E->name, (unsigned long long)i);
                    goto done;
                }
            }
            double vals[6] = {0};
            for (unsigned pi = 0; pi < E->nprops; pi++) {
                const ply_prop *P = &E->props[pi];
                double v;
                if (P->count_type == PLY_NONE) {
                    if (ply_value(&r, P->type, &v)) goto bad_value;
                    if (e == iv)
                        for (int k = 0; k < 6; k++)
                            if (coord_props[k] == (int)pi) vals[k] = v;
                    continue;
                }
                double cnt;
                if (ply_value(&r, P->count_type, &cnt)) goto bad_value;
                if (cnt < 0 || cnt > PLY_MAX_LIST) {
                    res = tw_error_set(err, TW_ERR_CORRUPT, "%s: list %s has %g items",
                                       ply_where(&r, E, i, where, sizeof where), P->name, cnt);
                    goto done;
                }
                size_t c = (size_t)cnt;
                int is_face = e == ifc && (int)pi == pfi;
                if (is_face && c < 3) {
                    res = tw_error_set(err, TW_ERR_CORRUPT, "%s: face has %zu vertices (at "
                                       "least 3 needed)", ply_where(&r, E, i, where, sizeof where), c);
                    goto done;
                }
                if (is_face && c > corner_cap) {
                    uint32_t *nc = realloc(corner, c * sizeof *nc);
                    if (!nc) goto oom;
                    corner = nc;
                    corner_cap = c;
                }
                for (size_t k = 0; k < c; k++) {
                    if (ply_value(&r, P->type, &v)) goto bad_value;
                    if (!is_face) continue;
                    if (v < 0 || v >= (double)m->vertex_count) {
                        res = tw_error_set(err, TW_ERR_CORRUPT, "%s: vertex index %.0f out of "
                                           "range (%u vertices)",
                                           ply_where(&r, E, i, where, sizeof where), v,
                                           m->vertex_count);
                        goto done;
                    }
                    corner[k] = (uint32_t)v;
                }
                if (!is_face) continue;
                if (ntri + (c - 2) > TW_MESH_MAX_COUNT) {
                    res = tw_error_set(err, TW_ERR_UNSUPPORTED, "%s: more than %u triangles",
                                       name, TW_MESH_MAX_COUNT);
                    goto done;
                }
                if (ntri + (c - 2) > tri_cap) {
                    size_t cap = tri_cap;
                    while (cap < ntri + (c - 2)) cap *= 2;
                    uint32_t *nt = realloc(m->triangles, 3 * cap * sizeof *nt);
                    if (!nt) goto oom;
                    m->triangles = nt;
                    tri_cap = cap;
                }
                for (size_t k = 1; k + 1 < c; k++) {
                    uint32_t *t = m->triangles + 3 * ntri++;
                    t[0] = corner[0], t[1] = corner[k], t[2] = corner[k + 1];
                }
            }
            if (!binary) {
                while (*r.tp == ' ' || *r.tp == '\t') r.tp++;
                if (*r.tp) {
                    res = tw_error_set(err, TW_ERR_CORRUPT, "%s: extra values after %s %llu",
                                       ply_where(&r, E, i, where, sizeof where), E->name,
                                       (unsigned long long)i);
                    goto done;
                }
            }
            if (e == iv) {
                for (int k = 0; k < 3; k++) {
                    if (!isfinite(vals[k]) || fabs(vals[k]) > 3.0e38) goto bad_value;
                    m->positions[3 * i + k] = (float)vals[k];
                }
                if (has_n) {
                    for (int k = 3; k < 6; k++) {
                        if (!isfinite(vals[k]) || fabs(vals[k]) > 3.0e38) goto bad_value;
                        m->normals[3 * i + k - 3] = (float)vals[k];
                    }
                    use[i] = 1;
                }
            }
            continue;
        bad_value:
            res = tw_error_set(err, TW_ERR_CORRUPT, "%s: missing or invalid value in %s %llu",
                               ply_where(&r, E, i, where, sizeof where), E->name,
                               (unsigned long long)i);
            goto done;
        }
    }
    m->triangle_count = (uint32_t)ntri;
    goto done;
oom:
    res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", name);
done:
    free(el);
    free(r.tok);
    free(corner);
    if (res != TW_OK) {
        free(use);
        use = NULL;
    }
    *nrm_count = use;
    return res;
}

/* ---- per-vertex properties ------------------------------------------------------------ */

/* Reads one instance of element E (index i) into vals[prop] for its scalar properties,
 * skipping lists; 0 ok, else *err set naming where. */
static tw_result ply_read_instance(ply_reader *r, const ply_element *E, uint64_t i,
                                   double *vals, tw_error *err)
{
    char where[600];
    if (!r->binary) {
        int got = ply_ascii_line(r);
        if (got < 0) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", r->name);
        if (got == 0)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: file ends in element %s %llu",
                                r->name, E->name, (unsigned long long)i);
    }
    for (unsigned pi = 0; pi < E->nprops; pi++) {
        const ply_prop *P = &E->props[pi];
        double v, cnt;
        if (P->count_type == PLY_NONE) {
            if (ply_value(r, P->type, &v)) goto bad;
            vals[pi] = P->type == PLY_F32 ? (double)(float)v : v; /* ascii: the float meant */
            continue;
        }
        if (ply_value(r, P->count_type, &cnt)) goto bad;
        if (cnt < 0 || cnt > PLY_MAX_LIST)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: list %s has %g items",
                                ply_where(r, E, i, where, sizeof where), P->name, cnt);
        for (size_t k = 0; k < (size_t)cnt; k++)
            if (ply_value(r, P->type, &v)) goto bad;
    }
    if (!r->binary) {
        while (*r->tp == ' ' || *r->tp == '\t') r->tp++;
        if (*r->tp)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: extra values after %s %llu",
                                ply_where(r, E, i, where, sizeof where), E->name,
                                (unsigned long long)i);
    }
    return TW_OK;
bad:
    return tw_error_set(err, TW_ERR_CORRUPT, "%s: missing or invalid value in %s %llu",
                        ply_where(r, E, i, where, sizeof where), E->name,
                        (unsigned long long)i);
}

/* Reads named vertex properties; see mesh.h. */
tw_result tw_ply_read_vertex_props(const char *name, const char *data, size_t size,
                                   const char *const *props, unsigned n, uint64_t *count,
                                   double **values, tw_ply_prop_kind *kind, tw_error *err)
{
    *values = NULL;
    *count = 0;
    for (unsigned k = 0; k < n; k++) kind[k] = TW_PLY_ABSENT;
    if (!name) name = "(memory)";
    ply_element *el = calloc(PLY_MAX_ELEMENTS, sizeof *el);
    double *vals = calloc(PLY_MAX_PROPS, sizeof *vals), *out = NULL;
    ply_reader r = {name, data, data + size, 0, 0, NULL, 0, NULL};
    tw_result res = TW_OK;
    int binary = 0, iv = -1, col[PLY_MAX_PROPS];
    if (!el || !vals) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", name);
        goto done;
    }
    int nel = ply_header(&r, el, &binary, err);
    if (nel < 0) {
        res = err ? err->code : TW_ERR_CORRUPT;
        goto done;
    }
    r.binary = binary;
    for (int e = 0; e < nel && iv < 0; e++)
        if (!strcmp(el[e].name, "vertex")) iv = e;
    if (iv < 0) {
        res = tw_error_set(err, TW_ERR_CORRUPT, "%s: no element 'vertex'", name);
        goto done;
    }
    uint64_t remaining = (uint64_t)(r.end - r.p), need = 0;
    for (int e = 0; e <= iv; e++) {
        uint64_t mb = ply_min_bytes(&el[e], binary);
        if (el[e].count > remaining / mb || need + el[e].count * mb > remaining) {
            res = tw_error_set(err, TW_ERR_CORRUPT,
                               "%s: element %s claims %llu instances but only %llu body bytes "
                               "remain", name, el[e].name, (unsigned long long)el[e].count,
                               (unsigned long long)remaining);
            goto done;
        }
        need += el[e].count * mb;
    }
    const ply_element *V = &el[iv];
    for (unsigned k = 0; k < n; k++) {
        col[k] = ply_find(V, props[k]);
        if (col[k] < 0 || V->props[col[k]].count_type != PLY_NONE) {
            col[k] = -1;
            continue;
        }
        ply_type t = V->props[col[k]].type;
        kind[k] = t == PLY_F32 || t == PLY_F64 ? TW_PLY_FLOAT : t == PLY_U8 ? TW_PLY_UCHAR
                                                                        : TW_PLY_INT;
    }
    out = calloc((size_t)V->count * n + 1, sizeof *out);
    if (!out) {
        res = tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory for %llu vertices",
                           name, (unsigned long long)V->count);
        goto done;
    }
    for (int e = 0; e <= iv && res == TW_OK; e++)
        for (uint64_t i = 0; i < el[e].count && res == TW_OK; i++) {
            res = ply_read_instance(&r, &el[e], i, vals, err);
            if (res != TW_OK || e != iv) continue;
            for (unsigned k = 0; k < n; k++)
                if (col[k] >= 0) out[i * n + k] = vals[col[k]];
        }
    if (res == TW_OK) {
        *values = out;
        *count = V->count;
        out = NULL;
    }
done:
    free(out);
    free(vals);
    free(el);
    free(r.tok);
    return res;
}
