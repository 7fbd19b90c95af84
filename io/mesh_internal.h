/* mesh_internal.h — what the OBJ and PLY parsers share with io/mesh.c.  Private. */
#ifndef TW_IO_MESH_INTERNAL_H
#define TW_IO_MESH_INTERNAL_H

#include "io/mesh.h"

/* Largest vertex or triangle count a mesh may have (indices are uint32, one value spare). */
#define TW_MESH_MAX_COUNT 0xFFFFFFF0u

/* Parses an OBJ file held in memory into *m (arrays allocated here; normals filled where the
 * file gives them, per-vertex counts of file normals in *nrm_count); see mesh.h. */
tw_result tw_mesh_parse_obj(const char *name, const char *data, size_t size, tw_mesh *m,
                            uint32_t **nrm_count, tw_error *err);

/* Parses a PLY file held in memory into *m; the same contract as tw_mesh_parse_obj. */
tw_result tw_mesh_parse_ply(const char *name, const char *data, size_t size, tw_mesh *m,
                            uint32_t **nrm_count, tw_error *err);

#endif
