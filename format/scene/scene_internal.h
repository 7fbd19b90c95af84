/* scene_internal.h — the scene file layout on the container (docs/FORMAT.md §8, "Scene
 * files"): block kinds and metadata keys shared by the writer and the reader.  Private.
 *
 * Invariants of a scene file (checked by the reader, kept by the writer):
 *   1. Container file kind TW_FILE_SCENE; metadata "scene.format" = TW_SCENE_FORMAT.
 *   2. Blocks (kind, key):
 *        SCENE_BLK_POSITIONS (0) f32 × 3V, SCENE_BLK_NORMALS (0) f32 × 3V (unit),
 *        SCENE_BLK_TRIANGLES (0) u32 × 3T (each < V),
 *        SCENE_BLK_KEPT (signal) f32 × V (each in [0, 1]),
 *        SCENE_BLK_OFFSETS (signal<<32 | chunk) u64 × (n+1), offsets[0] = 0, non-decreasing,
 *        SCENE_BLK_INDEX (same key) u32 × offsets[n], per row strictly increasing, < faces·4^L,
 *        SCENE_BLK_VALUE (same key) f32 × offsets[n], finite,
 *        SCENE_BLK_REFERENCE (chunk) u8 × n·faces·4^L_ref, only when L_ref > 0;
 *      n = rows of the chunk = chunk_vertices, except the last chunk.
 *   3. Every metadata key of scene_file.c's table is present with its type. */
#ifndef TW_SCENE_INTERNAL_H
#define TW_SCENE_INTERNAL_H

#define TW_SCENE_FORMAT 1

enum {
    SCENE_BLK_POSITIONS = 0x0201,
    SCENE_BLK_NORMALS = 0x0202,
    SCENE_BLK_TRIANGLES = 0x0203,
    SCENE_BLK_KEPT = 0x0204,
    SCENE_BLK_OFFSETS = 0x0210,
    SCENE_BLK_INDEX = 0x0211,
    SCENE_BLK_VALUE = 0x0212,
    SCENE_BLK_REFERENCE = 0x0220
};

/* Largest level a scene may use for coefficients or reference visibility. */
#define TW_SCENE_MAX_LEVEL 10
/* Largest vertex count (indices are u32). */
#define TW_SCENE_MAX_VERTICES 0xFFFFFFF0u

#endif
