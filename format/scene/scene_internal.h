/* scene_internal.h — the scene file layout on the container (docs/FORMAT.md §8, "Scene
 * files"): block kinds and metadata keys shared by the writer and the reader.  Private.
 *
 * Invariants of a scene file (checked by the reader, kept by the writer):
 *   1. Container file kind TW_FILE_SCENE; metadata "scene.format" = TW_SCENE_FORMAT;
 *      "scene.format_minor" (absent = 0) is the minor version, the writer writes
 *      TW_SCENE_FORMAT_MINOR; a reader of minor m reads every file of any minor, using what
 *      minor m defines (a newer minor only adds blocks and keys).
 *   2. A coefficient *slot* is 0 for V and 1 + k for ρ̃ of view k (slot 1 = view 0 = the
 *      ρ̃ of files of minor 0, so those read as one view).
 *   3. Blocks (kind, key):
 *        SCENE_BLK_POSITIONS (0) f32 × 3V, SCENE_BLK_NORMALS (0) f32 × 3V (unit),
 *        SCENE_BLK_TRIANGLES (0) u32 × 3T (each < V),
 *        SCENE_BLK_KEPT (slot) f32 × V (each in [0, 1]),
 *        SCENE_BLK_OFFSETS (slot<<32 | chunk) u64 × (n+1), offsets[0] = 0, non-decreasing,
 *        SCENE_BLK_INDEX (same key) u32 × offsets[n], per row strictly increasing, < faces·4^L,
 *        SCENE_BLK_VALUE (same key) f32 × offsets[n], finite,
 *        SCENE_BLK_REFERENCE (chunk) u8 × n·faces·4^L_ref, only when L_ref > 0;
        minor >= 2 with "scene.head_count" H > 0: SCENE_BLK_HEAD_OFFSETS/_INDEX/_VALUE (same
        key as the rows) with the same invariants, each row the first min(m, H) of the
        m entries of its row in the keep order (tw_scene_cut_row), in index order;
 *      n = rows of the chunk = chunk_vertices, except the last chunk; every slot < 1 +
 *      view_count has its kept block and the three blocks of every chunk.
 *   4. Every metadata key of scene_file.c's table is present with its type; minor >= 1 adds
 *      "scene.view_count" (1..TW_SCENE_MAX_VIEWS) and "scene.views" (10 f64 per view: eye,
 *      target, up, fov), whose view 0 equals "scene.camera"; minor >= 2 adds
      "scene.head_count" (0..2^31, 0 = no head blocks). */
#ifndef TW_SCENE_INTERNAL_H
#define TW_SCENE_INTERNAL_H

#include <stdint.h>

#define TW_SCENE_FORMAT 1
#define TW_SCENE_FORMAT_MINOR 2

enum {
    SCENE_BLK_POSITIONS = 0x0201,
    SCENE_BLK_NORMALS = 0x0202,
    SCENE_BLK_TRIANGLES = 0x0203,
    SCENE_BLK_KEPT = 0x0204,
    SCENE_BLK_OFFSETS = 0x0210,
    SCENE_BLK_INDEX = 0x0211,
    SCENE_BLK_VALUE = 0x0212,
    SCENE_BLK_HEAD_OFFSETS = 0x0213,
    SCENE_BLK_HEAD_INDEX = 0x0214,
    SCENE_BLK_HEAD_VALUE = 0x0215,
    SCENE_BLK_REFERENCE = 0x0220
};

/* Largest level a scene may use for coefficients or reference visibility. */
#define TW_SCENE_MAX_LEVEL 10
/* Block key of chunk `chunk` in coefficient slot `slot` (invariant 2). */
#define SCENE_SLOT_KEY(slot, chunk) (((uint64_t)(slot) << 32) | (uint64_t)(chunk))

/* Largest head count ("scene.head_count"). */
#define SCENE_MAX_HEAD 0x80000000u

/* Largest vertex count (indices are u32). */
#define TW_SCENE_MAX_VERTICES 0xFFFFFFF0u

#endif
