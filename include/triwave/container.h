/* triwave/container.h — the generic triwave container: typed blocks plus typed metadata in
 * one versioned, checksummed, memory-mappable file (byte layout: docs/FORMAT.md).
 *
 * A file has a kind (tensor, scene, ...), a sorted table of blocks and a metadata section.
 * A block is one typed array, identified by (kind u16, key u64), with an element type, an
 * element count and an encoding the writer chose: raw (stored as is, 64-byte aligned, so a
 * reader can borrow it zero-copy), or zstd after an optional filter (byte shuffle for
 * floats, delta + byte shuffle for sorted unsigned index streams).  Metadata entries are
 * typed key/values (string, i64, f64, f64 array, bytes), sorted by key.
 *
 * Writer: streaming.  Blocks are compressed as they come by `threads` workers and written
 * in the order they were added; the output bytes do not depend on the thread count.  Finish
 * writes metadata and table and renames the temporary file into place (atomic).
 *
 * Reader: tw_container_open maps the file and reads only the header, the table and the
 * metadata (cost O(1) in file size).  A block is decoded only when asked for.  Handles are
 * reference counted (retain/release); every borrowed pointer a reader returns (raw views,
 * metadata strings and arrays) stays valid until the last release of the handle.  All reader
 * functions may be called from several threads at once on the same handle.
 *
 * Limits that guard against corrupt files (TW_CONTAINER_MAX_*) are checked before any
 * allocation; a file that exceeds one is rejected with TW_ERR_CORRUPT naming the field. */
#ifndef TRIWAVE_CONTAINER_H
#define TRIWAVE_CONTAINER_H

#include "triwave/common.h"

#ifdef __cplusplus
extern "C" {
#endif

#define TW_CONTAINER_VERSION_MAJOR 1 /* readers reject other majors */
#define TW_CONTAINER_VERSION_MINOR 0 /* readers accept any minor of their major */

#define TW_CONTAINER_MAX_BLOCKS (1u << 24)               /* table entries per file */
#define TW_CONTAINER_MAX_META_BYTES (64u << 20)          /* metadata section size */
#define TW_CONTAINER_MAX_META_ENTRIES 65536u             /* metadata entries */
#define TW_CONTAINER_MAX_KEY_BYTES 255u                  /* metadata key length */
#define TW_CONTAINER_MAX_BLOCK_BYTES ((uint64_t)1 << 32) /* decoded bytes per block: 4 GiB */

/* File kinds (header field file_kind). */
typedef enum tw_file_kind {
    TW_FILE_TENSOR = 1, /* triple-product tensor (triwave/tensor.h) */
    TW_FILE_SCENE = 2,  /* baked scene (owned by the scene bake; kinds 0x02xx) */
    TW_FILE_LIGHT = 3   /* light coefficient list (twsolve refine --coeffs; kinds 0x03xx,
                           layout in docs/SOLVER.md "Using twsolve refine") */
} tw_file_kind;

/* Element types of a block. */
typedef enum tw_elem_type {
    TW_ELEM_U8 = 1,
    TW_ELEM_U16 = 2,
    TW_ELEM_U32 = 3,
    TW_ELEM_U64 = 4,
    TW_ELEM_F32 = 5,
    TW_ELEM_F64 = 6
} tw_elem_type;

/* Stored codec of a block. */
typedef enum tw_codec {
    TW_CODEC_RAW = 0, /* bytes stored as is (little-endian elements); borrowable */
    TW_CODEC_ZSTD = 1 /* one independent zstd frame of the filtered bytes */
} tw_codec;

/* Filter applied before compression (only with TW_CODEC_ZSTD). */
typedef enum tw_filter {
    TW_FILTER_NONE = 0,
    TW_FILTER_SHUFFLE = 1,      /* byte planes: all byte 0s, then all byte 1s, ... */
    TW_FILTER_DELTA_SHUFFLE = 2 /* x[0], x[1]-x[0], ... (mod 2^bits), then shuffle; unsigned */
} tw_filter;

/* What the caller knows about a block's data; the writer picks the encoding from it. */
typedef enum tw_hint {
    TW_HINT_NONE = 0,   /* zstd without filter, raw when that is not smaller */
    TW_HINT_FLOAT = 1,  /* values: shuffle + zstd, raw when not smaller */
    TW_HINT_SORTED = 2, /* non-decreasing unsigned ints: delta + shuffle + zstd, or raw */
    TW_HINT_RAW = 3     /* store raw (zero-copy readable), never compress */
} tw_hint;

/* Returns the byte size of one element of type t, or 0 for an unknown type. */
TW_API size_t tw_elem_size(tw_elem_type t);

/* Returns a static name ("u8", "f64", ...), or "?" for an unknown type. */
TW_API const char *tw_elem_type_name(tw_elem_type t);

/* ---- writer ------------------------------------------------------------------------ */

typedef struct tw_container_writer tw_container_writer;

typedef struct tw_container_write_options {
    size_t size;            /* sizeof(tw_container_write_options): ABI growth */
    uint32_t file_kind;     /* tw_file_kind */
    unsigned threads;       /* compression workers (0 or 1 = compress on the caller thread) */
    int zstd_level;         /* zstd level (0 = default 3) */
    uint32_t flags_required; /* feature flags a reader must understand (none defined: 0) */
    uint32_t flags_optional; /* feature flags a reader may ignore (none defined: 0) */
} tw_container_write_options;

/* Starts a new file at `path` (written to a temporary next to it; nothing appears under
 * `path` before tw_container_writer_finish succeeds).  On success *out owns the writer. */
TW_API tw_result tw_container_writer_create(const char *path,
                                            const tw_container_write_options *opt,
                                            tw_container_writer **out, tw_error *err);

/* Adds one block of `count` elements of type `elem` (data is copied before return; data may
 * be NULL when count is 0).  (kind, key) must be unique in the file; the encoding follows
 * `hint`.  Compression may run in the background; a compression error is reported by this
 * or a later call.  After an error the writer only accepts destroy. */
TW_API tw_result tw_container_writer_add_block(tw_container_writer *w, uint16_t kind,
                                               uint64_t key, tw_elem_type elem, uint64_t count,
                                               const void *data, tw_hint hint, tw_error *err);

/* Sets metadata entries (keys: 1..255 bytes of printable ASCII, unique per file; setting a
 * key twice is an error).  Values are copied.  The string must not contain NUL. */
TW_API tw_result tw_container_writer_set_string(tw_container_writer *w, const char *key,
                                                const char *value, tw_error *err);
TW_API tw_result tw_container_writer_set_i64(tw_container_writer *w, const char *key,
                                             int64_t value, tw_error *err);
TW_API tw_result tw_container_writer_set_f64(tw_container_writer *w, const char *key,
                                             double value, tw_error *err);
TW_API tw_result tw_container_writer_set_f64_array(tw_container_writer *w, const char *key,
                                                   const double *values, size_t n,
                                                   tw_error *err);
TW_API tw_result tw_container_writer_set_bytes(tw_container_writer *w, const char *key,
                                               const void *bytes, size_t n, tw_error *err);

/* Waits for all blocks, writes metadata, table and header, fsyncs and renames the file into
 * place.  On error the temporary is removed and nothing appears under the final name. */
TW_API tw_result tw_container_writer_finish(tw_container_writer *w, tw_error *err);

/* Stops the workers and frees the writer; an unfinished file's temporary is removed.
 * NULL is ignored. */
TW_API void tw_container_writer_destroy(tw_container_writer *w);

/* ---- reader ------------------------------------------------------------------------ */

typedef struct tw_container tw_container;

typedef struct tw_container_open_options {
    size_t size;         /* sizeof(tw_container_open_options): ABI growth */
    int skip_block_hash; /* 1: do not check a block's checksum when it is read (verify does) */
} tw_container_open_options;

/* One table entry, as returned by tw_container_block_info. */
typedef struct tw_container_block_info {
    uint16_t kind;        /* block kind */
    uint64_t key;         /* block key */
    tw_elem_type elem;    /* element type */
    tw_codec codec;       /* stored codec */
    tw_filter filter;     /* filter before compression */
    uint64_t count;       /* elements */
    uint64_t offset;      /* byte offset of the stored bytes in the file (64-aligned) */
    uint64_t stored_size; /* stored bytes */
    uint64_t decoded_size; /* count * element size */
    uint64_t hash;        /* tw_hash64 of the stored bytes */
} tw_container_block_info;

/* Typed metadata value types. */
typedef enum tw_meta_type {
    TW_META_STRING = 1,
    TW_META_I64 = 2,
    TW_META_F64 = 3,
    TW_META_F64_ARRAY = 4,
    TW_META_BYTES = 5
} tw_meta_type;

/* One metadata entry; pointers are borrowed from the handle. */
typedef struct tw_meta_entry {
    const char *key;     /* NUL-terminated key */
    tw_meta_type type;   /* value type */
    const void *value;   /* string (NUL-terminated), int64_t, double, double[n] or bytes */
    size_t n;            /* string length without NUL, element count, or byte count */
} tw_meta_entry;

/* Opens and maps `path` (opt may be NULL) and validates header, table and metadata.  On
 * success *out holds one reference.  Errors: TW_ERR_IO (cannot open/map), TW_ERR_CORRUPT
 * (bad bytes, naming the field and value), TW_ERR_UNSUPPORTED (other major version, unknown
 * required flag). */
TW_API tw_result tw_container_open(const char *path, const tw_container_open_options *opt,
                                   tw_container **out, tw_error *err);

/* Adds a reference; returns c. */
TW_API tw_container *tw_container_retain(tw_container *c);

/* Drops a reference; the last one unmaps the file and frees the handle.  NULL is ignored. */
TW_API void tw_container_release(tw_container *c);

/* Returns the path the handle was opened from (borrowed). */
TW_API const char *tw_container_path(const tw_container *c);

/* Returns the header's file kind (tw_file_kind value). */
TW_API uint32_t tw_container_file_kind(const tw_container *c);

/* Writes the file's format version to *major and *minor (either may be NULL). */
TW_API void tw_container_version(const tw_container *c, unsigned *major, unsigned *minor);

/* Returns the file size in bytes. */
TW_API uint64_t tw_container_file_size(const tw_container *c);

/* Returns the number of blocks (table entries). */
TW_API size_t tw_container_block_count(const tw_container *c);

/* Fills *info for the block at `index` (table order = sorted by (kind, key)); returns
 * TW_ERR_RANGE when index >= block count. */
TW_API tw_result tw_container_block_info_at(const tw_container *c, size_t index,
                                            tw_container_block_info *info);

/* Finds the block (kind, key) by binary search and stores its index; TW_ERR_NOT_FOUND
 * (without touching *index) when absent. */
TW_API tw_result tw_container_find(const tw_container *c, uint16_t kind, uint64_t key,
                                   size_t *index);

/* Decodes the block at `index` into dst (dst_size >= decoded size, else TW_ERR_RANGE): the
 * checksum is checked (unless skipped at open), zstd output must have exactly the declared
 * size, filters are undone.  Adds the decoded size to the bytes-decompressed counter. */
TW_API tw_result tw_container_block_read(tw_container *c, size_t index, void *dst,
                                         size_t dst_size, tw_error *err);

/* Borrows a raw block's bytes without copying: *data points into the map (64-byte aligned)
 * and stays valid until the last release of c.  TW_ERR_UNSUPPORTED for encoded blocks (use
 * tw_container_block_read).  Counts the block's size as decompressed. */
TW_API tw_result tw_container_block_view(tw_container *c, size_t index, const void **data,
                                         tw_error *err);

/* Either borrows (raw block: *owned = NULL) or decodes into new memory (*owned = the same
 * pointer as *data, to be released with free()).  An empty block gives *data = NULL. */
TW_API tw_result tw_container_block_load(tw_container *c, size_t index, const void **data,
                                         void **owned, tw_error *err);

/* Returns the total decoded bytes delivered by read/view/load on this handle so far
 * (thread-safe; every call counts, including repeated loads of one block). */
TW_API uint64_t tw_container_bytes_decompressed(const tw_container *c);

/* Checks every block (checksum, decodes to its declared size) and every structural
 * invariant of docs/FORMAT.md (no holes or overlaps, zero padding, sorted unique table).
 * Returns TW_OK or the first violation found.  Does not change the decompressed counter. */
TW_API tw_result tw_container_verify(tw_container *c, tw_error *err);

/* The two halves of tw_container_verify, for callers that report progress: the layout and
 * padding invariants (cheap, no decoding), and one block's checksum and decoding. */
TW_API tw_result tw_container_verify_layout(tw_container *c, tw_error *err);
TW_API tw_result tw_container_verify_block(tw_container *c, size_t index, tw_error *err);

/* Returns the number of metadata entries. */
TW_API size_t tw_container_meta_count(const tw_container *c);

/* Fills *e with the metadata entry at `index` (sorted by key); TW_ERR_RANGE if too large. */
TW_API tw_result tw_container_meta_at(const tw_container *c, size_t index, tw_meta_entry *e);

/* Finds a metadata entry by key; TW_ERR_NOT_FOUND if absent. */
TW_API tw_result tw_container_meta_find(const tw_container *c, const char *key,
                                        tw_meta_entry *e);

/* Typed getters: TW_ERR_NOT_FOUND when the key is absent, TW_ERR_CORRUPT (message names the
 * key) when it has another type.  Returned pointers are borrowed from c. */
TW_API tw_result tw_container_meta_string(const tw_container *c, const char *key,
                                          const char **value, tw_error *err);
TW_API tw_result tw_container_meta_i64(const tw_container *c, const char *key, int64_t *value,
                                       tw_error *err);
TW_API tw_result tw_container_meta_f64(const tw_container *c, const char *key, double *value,
                                       tw_error *err);
TW_API tw_result tw_container_meta_f64_array(const tw_container *c, const char *key,
                                             const double **values, size_t *n, tw_error *err);
TW_API tw_result tw_container_meta_bytes(const tw_container *c, const char *key,
                                         const void **bytes, size_t *n, tw_error *err);

/* Returns the format's 64-bit checksum of n bytes (XXH64 with seed 0; docs/FORMAT.md). */
TW_API uint64_t tw_hash64(const void *data, size_t n);

#ifdef __cplusplus
}
#endif
#endif
