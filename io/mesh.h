/* mesh.h — triangle meshes from OBJ and PLY files (internal to twgen/twsolve and the tests).
 *
 * OBJ: `v` (extra components such as w or vertex colours ignored), `vn`, `vt`, `f` with every
 * corner form (v, v/vt, v//vn, v/vt/vn), positive and negative (relative) indices; triangles,
 * quads and polygons are fan-triangulated (0,i,i+1); CRLF line ends; `g`, `o`, `s`, `usemtl`,
 * `mtllib`, `l`, `p` and unknown keywords are ignored.  PLY: `ascii 1.0` and
 * `binary_little_endian 1.0`; element `vertex` with x y z and optionally nx ny nz (float or
 * double; other properties of any type skipped), element `face` with a list property
 * `vertex_indices` (or `vertex_index`) of any integer count and index types; other elements
 * are skipped correctly, lists included.
 *
 * Invariants of a loaded mesh:
 *   1. Vertices are the file's vertices, in file order (for OBJ: the `v` lines), so counts
 *      match what other tools report.
 *   2. Every triangle index is < vertex_count; all positions are finite floats.
 *   3. Normals are unit length: the file's normals where the file gives the vertex one (OBJ:
 *      the average of the `vn` its corners name, as a vertex may get several), otherwise the area-weighted
 *      average of the adjacent triangle normals; a vertex with neither (unreferenced, or
 *      only degenerate triangles) gets +Y and is counted in degenerate_normals.
 * Errors name the file and the line (OBJ, ascii PLY) or the element and its index (binary
 * PLY).  Counts in headers are checked against the file size before anything is allocated. */
#ifndef TW_IO_MESH_H
#define TW_IO_MESH_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"

typedef enum tw_mesh_format {
    TW_MESH_AUTO = 0, /* by content: "ply" magic → PLY, else OBJ */
    TW_MESH_OBJ = 1,
    TW_MESH_PLY = 2
} tw_mesh_format;

typedef struct tw_mesh {
    uint32_t vertex_count;       /* vertices */
    uint32_t triangle_count;     /* triangles after fan triangulation */
    float *positions;            /* 3·vertex_count */
    float *normals;              /* 3·vertex_count, unit length */
    uint32_t *triangles;         /* 3·triangle_count vertex indices */
    uint32_t file_normals;       /* vertices whose normal came from the file */
    uint32_t degenerate_normals; /* vertices that got +Y for want of any normal */
} tw_mesh;

/* Parses `size` bytes of a mesh file (named `name` in messages) into *out, which the caller
 * frees with tw_mesh_free.  On error *out is zeroed and *err says where and what. */
tw_result tw_mesh_parse(const char *name, const char *data, size_t size, tw_mesh_format fmt,
                        tw_mesh *out, tw_error *err);

/* Reads the file at path and parses it (format from the content); see tw_mesh_parse. */
tw_result tw_mesh_load(const char *path, tw_mesh *out, tw_error *err);

/* Frees the arrays of m and zeroes it; NULL is ignored. */
void tw_mesh_free(tw_mesh *m);

/* Writes the axis-aligned bounding box of the positions to lo and hi (zeros when empty). */
void tw_mesh_bounds(const tw_mesh *m, double lo[3], double hi[3]);

/* Recomputes area-weighted normals for every vertex (ignoring file normals); returns the
 * number of vertices that got +Y for want of any non-degenerate triangle. */
uint32_t tw_mesh_compute_normals(tw_mesh *m);

/* ---- per-vertex properties of a PLY ---------------------------------------------------- */

/* What a PLY vertex property holds, as tw_ply_read_vertex_props reports it. */
typedef enum tw_ply_prop_kind {
    TW_PLY_ABSENT = 0, /* the vertex element has no scalar property of that name */
    TW_PLY_FLOAT = 1,  /* float or double */
    TW_PLY_UCHAR = 2,  /* uchar / uint8 */
    TW_PLY_INT = 3     /* any other integer type */
} tw_ply_prop_kind;

/* Reads the scalar properties props[0..n) of element `vertex` of a PLY held in memory
 * (ascii 1.0 or binary_little_endian 1.0, the grammar of tw_mesh_parse; elements before
 * `vertex` are skipped, lists included, and nothing after it is read, so no face element
 * is needed): *count instances, kind[k] per name, and *values (allocated, count·n doubles,
 * caller frees) with values[i·n + k] the stored value of property k of vertex i, unscaled
 * (an ascii value of a float property rounded to float; 0 where absent; a binary float may be NaN or Inf, an ascii token must be finite).
 * Errors (*values NULL) name the file and the line (ascii) or the vertex index (binary):
 * TW_ERR_CORRUPT for a bad header, no vertex element, counts beyond the bytes, truncated or
 * bad values; TW_ERR_OUT_OF_MEMORY. */
tw_result tw_ply_read_vertex_props(const char *name, const char *data, size_t size,
                                   const char *const *props, unsigned n, uint64_t *count,
                                   double **values, tw_ply_prop_kind *kind, tw_error *err);

#endif
