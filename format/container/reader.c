/* reader.c — the container reader: maps a file, validates header, table and metadata with
 * overflow-checked arithmetic (never trusting a size or offset before it is checked), and
 * decodes blocks on request into caller memory or lends raw blocks zero-copy.
 *
 * Open reads only the header, the table and the metadata, so its cost does not grow with the
 * file size.  Thread safety: the handle is immutable after open except for the reference
 * count, the decompressed-bytes counter (atomics) and the decoder pool (mutex). */
#include <errno.h>
#include <fcntl.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zstd.h>

#include "format/common/error_internal.h"
#include "format/container/container_internal.h"

/* Fuzzing builds (scripts/run_fuzz.sh) ignore checksum mismatches so the fuzzer reaches the
 * structural checks behind them; never defined in a normal build. */
#ifdef FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION
#define TW_CT_SUMS 0
#else
#define TW_CT_SUMS 1
#endif

#define TW_CT_POOL_MAX 16             /* decoder contexts kept for reuse */
#define TW_CT_SCRATCH_KEEP (64u << 20) /* scratch buffers larger than this are not kept */

/* A reusable decoder: zstd context plus scratch space for filtered blocks. */
typedef struct tw_ct_decoder {
    ZSTD_DCtx *dctx;  /* zstd decompression context */
    uint8_t *scratch; /* filtered bytes before unshuffle */
    size_t cap;       /* scratch capacity */
} tw_ct_decoder;

struct tw_container {
    atomic_int refs;          /* reference count */
    char *path;               /* opened path (owned) */
    const uint8_t *map;       /* the whole file, read-only */
    size_t size;              /* file size */
    uint32_t file_kind;       /* header file kind */
    unsigned major, minor;    /* format version */
    uint64_t nblocks;         /* table entries */
    const uint8_t *toc;       /* table in the map */
    uint64_t meta_off;        /* metadata offset */
    uint64_t meta_size;       /* metadata size */
    uint64_t toc_off;         /* table offset */
    tw_meta_entry *meta;      /* parsed metadata entries (pointers into the map) */
    size_t nmeta;             /* metadata entries */
    int skip_hash;            /* do not check block hashes on read */
    atomic_uint_fast64_t decompressed; /* bytes delivered so far */
    pthread_mutex_t pool_mu;  /* guards pool */
    tw_ct_decoder pool[TW_CT_POOL_MAX]; /* idle decoders */
    int npool;                /* idle decoders in pool */
};

/* ---- validation --------------------------------------------------------------------- */

/* Fills *info from table entry i (no validation; the table was validated at open). */
static void tw_ct_entry(const tw_container *c, size_t i, tw_container_block_info *info)
{
    const uint8_t *e = c->toc + i * TW_CT_TOC_ENTRY_SIZE;
    info->kind = tw_get16(e + TW_CT_T_KIND);
    info->elem = (tw_elem_type)e[TW_CT_T_ELEM];
    info->codec = (tw_codec)e[TW_CT_T_CODEC];
    info->filter = (tw_filter)e[TW_CT_T_FILTER];
    info->key = tw_get64(e + TW_CT_T_KEY);
    info->offset = tw_get64(e + TW_CT_T_OFFSET);
    info->stored_size = tw_get64(e + TW_CT_T_STORED);
    info->count = tw_get64(e + TW_CT_T_COUNT);
    info->hash = tw_get64(e + TW_CT_T_HASH);
    info->decoded_size = info->count * tw_elem_size(info->elem);
}

/* Returns 1 when n bytes at p are all zero. */
static int tw_ct_all_zero(const uint8_t *p, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (p[i]) return 0;
    return 1;
}

/* Validates table entry i against the header bounds and entry i-1's order. */
static tw_result tw_ct_check_entry(const tw_container *c, size_t i, tw_error *err)
{
    const uint8_t *e = c->toc + i * TW_CT_TOC_ENTRY_SIZE;
    const char *p = c->path;
    tw_container_block_info b;
    tw_ct_entry(c, i, &b);
    size_t es = tw_elem_size(b.elem);
    if (es == 0)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu: unknown element type %u",
                            p, i, (unsigned)e[TW_CT_T_ELEM]);
    if (b.codec != TW_CODEC_RAW && b.codec != TW_CODEC_ZSTD)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu: unknown codec %u", p, i,
                            (unsigned)b.codec);
    if (b.filter > TW_FILTER_DELTA_SHUFFLE)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu: unknown filter %u", p, i,
                            (unsigned)b.filter);
    if (b.filter != TW_FILTER_NONE && (b.codec == TW_CODEC_RAW || es == 1))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu: filter %u is not allowed "
                            "with codec %u and element size %zu", p, i, (unsigned)b.filter,
                            (unsigned)b.codec, es);
    if (b.filter == TW_FILTER_DELTA_SHUFFLE && (b.elem == TW_ELEM_F32 || b.elem == TW_ELEM_F64))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu: delta filter on float "
                            "elements", p, i);
    if (!tw_ct_all_zero(e + TW_CT_T_RESERVED0, 3) || !tw_ct_all_zero(e + TW_CT_T_RESERVED1, 16))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu: reserved bytes are not "
                            "zero", p, i);
    uint64_t dec, end;
    if (tw_mul_overflow(b.count, es, &dec) || dec > TW_CONTAINER_MAX_BLOCK_BYTES)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu: count %llu of %zu-byte "
                            "elements exceeds the %llu-byte block limit", p, i,
                            (unsigned long long)b.count, es,
                            (unsigned long long)TW_CONTAINER_MAX_BLOCK_BYTES);
    if (b.codec == TW_CODEC_RAW && b.stored_size != dec)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu: raw block stores %llu bytes "
                            "but count %llu needs %llu", p, i, (unsigned long long)b.stored_size,
                            (unsigned long long)b.count, (unsigned long long)dec);
    if (b.codec == TW_CODEC_ZSTD && (b.stored_size == 0 || dec == 0))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu: empty zstd block", p, i);
    if (b.offset % TW_CT_ALIGN || b.offset < TW_CT_HEADER_SIZE ||
        tw_add_overflow(b.offset, b.stored_size, &end) || end > c->meta_off)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu: offset %llu + size %llu is "
                            "not a 64-aligned range inside [128, %llu)", p, i,
                            (unsigned long long)b.offset, (unsigned long long)b.stored_size,
                            (unsigned long long)c->meta_off);
    if (i > 0) {
        const uint8_t *q = e - TW_CT_TOC_ENTRY_SIZE;
        uint16_t pk = tw_get16(q + TW_CT_T_KIND);
        uint64_t pkey = tw_get64(q + TW_CT_T_KEY);
        if (pk > b.kind || (pk == b.kind && pkey >= b.key))
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: table entry %zu (kind %u, key %llu) is "
                                "not after entry %zu (kind %u, key %llu): table must be sorted "
                                "and unique", p, i, (unsigned)b.kind, (unsigned long long)b.key,
                                i - 1, (unsigned)pk, (unsigned long long)pkey);
    }
    return TW_OK;
}

/* Parses and validates the metadata section into c->meta. */
static tw_result tw_ct_parse_meta(tw_container *c, tw_error *err)
{
    const uint8_t *m = c->map + c->meta_off;
    uint64_t size = c->meta_size;
    const char *p = c->path;
    uint32_t n = tw_get32(m);
    if (tw_get32(m + 4) != 0)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata: reserved word is %u, not 0", p,
                            tw_get32(m + 4));
    if (n > TW_CONTAINER_MAX_META_ENTRIES || (uint64_t)n * TW_CT_META_ENTRY_HEAD > size)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata: entry count %u exceeds the limit "
                            "%u or the section size %llu", p, n, TW_CONTAINER_MAX_META_ENTRIES,
                            (unsigned long long)size);
    c->meta = calloc(n ? n : 1, sizeof *c->meta);
    if (!c->meta) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", p);
    uint64_t pos = 8;
    for (uint32_t i = 0; i < n; i++) {
        if (size - pos < TW_CT_META_ENTRY_HEAD)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata entry %u starts at %llu, past "
                                "the section end %llu", p, i, (unsigned long long)pos,
                                (unsigned long long)size);
        const uint8_t *e = m + pos;
        unsigned type = tw_get16(e), kl = tw_get16(e + 2);
        uint64_t vl = tw_get64(e + 8);
        if (tw_get32(e + 4) != 0)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata entry %u: reserved word not 0",
                                p, i);
        if (type < TW_META_STRING || type > TW_META_BYTES)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata entry %u: unknown type %u", p,
                                i, type);
        if (kl == 0 || kl > TW_CONTAINER_MAX_KEY_BYTES)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata entry %u: key length %u not in "
                                "1..%u", p, i, kl, TW_CONTAINER_MAX_KEY_BYTES);
        uint64_t kpad = ((uint64_t)kl + 1 + 7) & ~(uint64_t)7;
        if (vl > size) /* also keeps the rounding below from overflowing */
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata entry %u: value length %llu "
                                "exceeds the section", p, i, (unsigned long long)vl);
        uint64_t vpad = (vl + 7) & ~(uint64_t)7;
        uint64_t need = TW_CT_META_ENTRY_HEAD + kpad + vpad;
        if (need > size - pos)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata entry %u: %llu bytes do not fit "
                                "in the %llu bytes left", p, i, (unsigned long long)need,
                                (unsigned long long)(size - pos));
        const uint8_t *key = e + TW_CT_META_ENTRY_HEAD;
        for (unsigned b = 0; b < kl; b++)
            if (key[b] < 0x20 || key[b] > 0x7e)
                return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata entry %u: key byte %u is "
                                    "0x%02x, not printable ASCII", p, i, b, key[b]);
        if (!tw_ct_all_zero(key + kl, (size_t)(kpad - kl)))
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata entry %u: key padding not zero",
                                p, i);
        const uint8_t *val = key + kpad;
        if (!tw_ct_all_zero(val + vl, (size_t)(vpad - vl)))
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata key '%s': value padding not "
                                "zero", p, (const char *)key);
        tw_meta_entry *me = &c->meta[i];
        me->key = (const char *)key;
        me->type = (tw_meta_type)type;
        me->value = val;
        switch (type) {
        case TW_META_STRING:
            if (vl == 0 || val[vl - 1] != 0 || memchr(val, 0, (size_t)vl - 1))
                return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata key '%s': string of %llu "
                                    "bytes is not NUL-terminated or contains NUL", p,
                                    (const char *)key, (unsigned long long)vl);
            me->n = (size_t)vl - 1;
            break;
        case TW_META_I64:
        case TW_META_F64:
            if (vl != 8)
                return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata key '%s': scalar of %llu "
                                    "bytes, not 8", p, (const char *)key, (unsigned long long)vl);
            me->n = 1;
            break;
        case TW_META_F64_ARRAY:
            if (vl % 8)
                return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata key '%s': f64 array of "
                                    "%llu bytes", p, (const char *)key, (unsigned long long)vl);
            me->n = (size_t)(vl / 8);
            break;
        default:
            me->n = (size_t)vl;
        }
        if (i > 0 && strcmp(c->meta[i - 1].key, me->key) >= 0)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata key '%s' is not after '%s': "
                                "keys must be sorted and unique", p, me->key, c->meta[i - 1].key);
        pos += need;
    }
    if (pos != size)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata: entries end at %llu but the "
                            "section has %llu bytes", p, (unsigned long long)pos,
                            (unsigned long long)size);
    c->nmeta = n;
    return TW_OK;
}

/* Validates the header in c->map; fills the header fields of c. */
static tw_result tw_ct_check_header(tw_container *c, tw_error *err)
{
    const uint8_t *h = c->map;
    const char *p = c->path;
    if (memcmp(h, TW_CT_MAGIC, 8) != 0) {
        if (h[0] == 0x89 && memcmp(h + 1, "TWV\n", 4) == 0)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: bad magic: \\r\\n became \\n (the file "
                                "went through a text-mode transfer)", p);
        if (h[0] != 0x89 && memcmp(h + 1, "TWV", 3) == 0)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: bad magic: high-bit byte 0x89 became "
                                "0x%02x (7-bit transfer?)", p, h[0]);
        if (memcmp(h, "\x89TWV\r\n", 6) == 0)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: bad magic: bytes 6..7 are %02x %02x, not "
                                "1a 0a (text-mode conversion?)", p, h[6], h[7]);
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: not a triwave container (magic %02x %02x "
                            "%02x %02x ..., want 89 54 57 56 0d 0a 1a 0a)", p, h[0], h[1], h[2],
                            h[3]);
    }
    c->major = tw_get16(h + TW_CT_H_MAJOR);
    c->minor = tw_get16(h + TW_CT_H_MINOR);
    if (c->major != TW_CONTAINER_VERSION_MAJOR)
        return tw_error_set(err, TW_ERR_UNSUPPORTED, "%s: format version %u.%u; this reader "
                            "supports major version %u only", p, c->major, c->minor,
                            TW_CONTAINER_VERSION_MAJOR);
    uint64_t hh = tw_hash64(h, TW_CT_H_HEADER_HASH);
    if (TW_CT_SUMS && hh != tw_get64(h + TW_CT_H_HEADER_HASH))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: header checksum %016llx does not match the "
                            "stored %016llx", p, (unsigned long long)hh,
                            (unsigned long long)tw_get64(h + TW_CT_H_HEADER_HASH));
    uint32_t hs = tw_get32(h + TW_CT_H_HEADER_SIZE);
    if (hs != TW_CT_HEADER_SIZE)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: header_size %u, want %u", p, hs,
                            TW_CT_HEADER_SIZE);
    uint32_t req = tw_get32(h + TW_CT_H_FLAGS_REQUIRED);
    if (req != 0)
        return tw_error_set(err, TW_ERR_UNSUPPORTED, "%s: unknown required feature flags 0x%08x "
                            "(this reader of format %u.%u knows none)", p, req,
                            TW_CONTAINER_VERSION_MAJOR, TW_CONTAINER_VERSION_MINOR);
    uint32_t al = tw_get32(h + TW_CT_H_ALIGNMENT);
    if (al != TW_CT_ALIGN)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: alignment %u, want %u", p, al, TW_CT_ALIGN);
    if (!tw_ct_all_zero(h + TW_CT_H_RESERVED, 32))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: header reserved bytes 88..119 are not zero", p);
    uint64_t fs = tw_get64(h + TW_CT_H_FILE_SIZE);
    if (fs != c->size)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: header says file_size %llu but the file has "
                            "%zu bytes (truncated or appended to?)", p, (unsigned long long)fs,
                            c->size);
    c->file_kind = tw_get32(h + TW_CT_H_FILE_KIND);
    c->nblocks = tw_get64(h + TW_CT_H_BLOCK_COUNT);
    c->toc_off = tw_get64(h + TW_CT_H_TOC_OFFSET);
    c->meta_off = tw_get64(h + TW_CT_H_META_OFFSET);
    c->meta_size = tw_get64(h + TW_CT_H_META_SIZE);
    uint64_t toc_bytes, end;
    if (c->nblocks > TW_CONTAINER_MAX_BLOCKS ||
        tw_mul_overflow(c->nblocks, TW_CT_TOC_ENTRY_SIZE, &toc_bytes))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: block_count %llu exceeds the limit %u", p,
                            (unsigned long long)c->nblocks, TW_CONTAINER_MAX_BLOCKS);
    if (c->toc_off % TW_CT_ALIGN || c->toc_off < TW_CT_HEADER_SIZE ||
        tw_add_overflow(c->toc_off, toc_bytes, &end) || end != fs)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: toc_offset %llu with %llu entries does not "
                            "end at file_size %llu", p, (unsigned long long)c->toc_off,
                            (unsigned long long)c->nblocks, (unsigned long long)fs);
    if (c->meta_size < 8 || c->meta_size > TW_CONTAINER_MAX_META_BYTES)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: meta_size %llu not in 8..%u", p,
                            (unsigned long long)c->meta_size, TW_CONTAINER_MAX_META_BYTES);
    if (c->meta_off % TW_CT_ALIGN || c->meta_off < TW_CT_HEADER_SIZE ||
        tw_add_overflow(c->meta_off, c->meta_size, &end) || tw_align64(end) != c->toc_off)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: meta_offset %llu + meta_size %llu must end "
                            "just before toc_offset %llu", p, (unsigned long long)c->meta_off,
                            (unsigned long long)c->meta_size, (unsigned long long)c->toc_off);
    c->toc = c->map + c->toc_off;
    uint64_t th = tw_hash64(c->toc, (size_t)toc_bytes);
    if (TW_CT_SUMS && th != tw_get64(h + TW_CT_H_TOC_HASH))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: table checksum %016llx does not match the "
                            "stored %016llx", p, (unsigned long long)th,
                            (unsigned long long)tw_get64(h + TW_CT_H_TOC_HASH));
    uint64_t mh = tw_hash64(c->map + c->meta_off, (size_t)c->meta_size);
    if (TW_CT_SUMS && mh != tw_get64(h + TW_CT_H_META_HASH))
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata checksum %016llx does not match "
                            "the stored %016llx", p, (unsigned long long)mh,
                            (unsigned long long)tw_get64(h + TW_CT_H_META_HASH));
    return TW_OK;
}

/* ---- open / release ----------------------------------------------------------------- */

/* Opens and validates a container; see container.h. */
tw_result tw_container_open(const char *path, const tw_container_open_options *opt,
                            tw_container **out, tw_error *err)
{
    *out = NULL;
    if (!path) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "NULL path");
    if (!tw_host_little_endian())
        return tw_error_set(err, TW_ERR_UNSUPPORTED, "%s: big-endian hosts are not supported", path);
    tw_container *c = calloc(1, sizeof *c);
    if (!c) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory opening %s", path);
    atomic_init(&c->refs, 1);
    atomic_init(&c->decompressed, 0);
    pthread_mutex_init(&c->pool_mu, NULL);
    c->path = malloc(strlen(path) + 1);
    if (!c->path) {
        tw_container_release(c);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory opening %s", path);
    }
    strcpy(c->path, path);
    if (opt && opt->size >= sizeof(size_t) + sizeof(int)) c->skip_hash = opt->skip_block_hash;
    int fd = open(path, O_RDONLY | O_CLOEXEC);
    struct stat st;
    if (fd < 0 || fstat(fd, &st) != 0) {
        int e = errno;
        if (fd >= 0) close(fd);
        tw_container_release(c);
        return tw_error_set(err, TW_ERR_IO, "cannot open %s: %s", path, strerror(e));
    }
    if (!S_ISREG(st.st_mode) || st.st_size < (off_t)(TW_CT_HEADER_SIZE + 8)) {
        close(fd);
        tw_container_release(c);
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: %lld bytes%s: too small to be a triwave "
                            "container (header 128 bytes + metadata)", path,
                            (long long)st.st_size, S_ISREG(st.st_mode) ? "" : " (not a file)");
    }
    if ((uint64_t)st.st_size > SIZE_MAX) {
        close(fd);
        tw_container_release(c);
        return tw_error_set(err, TW_ERR_UNSUPPORTED, "%s: file too large to map", path);
    }
    c->size = (size_t)st.st_size;
    void *m = mmap(NULL, c->size, PROT_READ, MAP_PRIVATE, fd, 0);
    int e = errno;
    close(fd);
    if (m == MAP_FAILED) {
        tw_container_release(c);
        return tw_error_set(err, TW_ERR_IO, "cannot map %s: %s", path, strerror(e));
    }
    c->map = m;
    tw_result rc = tw_ct_check_header(c, err);
    for (size_t i = 0; rc == TW_OK && i < c->nblocks; i++) rc = tw_ct_check_entry(c, i, err);
    if (rc == TW_OK) rc = tw_ct_parse_meta(c, err);
    if (rc != TW_OK) {
        tw_container_release(c);
        return rc;
    }
    *out = c;
    return TW_OK;
}

/* Adds a reference. */
tw_container *tw_container_retain(tw_container *c)
{
    if (c) atomic_fetch_add(&c->refs, 1);
    return c;
}

/* Drops a reference; the last frees. */
void tw_container_release(tw_container *c)
{
    if (!c || atomic_fetch_sub(&c->refs, 1) != 1) return;
    if (c->map) munmap((void *)c->map, c->size);
    for (int i = 0; i < c->npool; i++) {
        ZSTD_freeDCtx(c->pool[i].dctx);
        free(c->pool[i].scratch);
    }
    pthread_mutex_destroy(&c->pool_mu);
    free(c->meta);
    free(c->path);
    free(c);
}

/* ---- simple getters ----------------------------------------------------------------- */

const char *tw_container_path(const tw_container *c) { return c->path; }
uint32_t tw_container_file_kind(const tw_container *c) { return c->file_kind; }
uint64_t tw_container_file_size(const tw_container *c) { return c->size; }
size_t tw_container_block_count(const tw_container *c) { return (size_t)c->nblocks; }
size_t tw_container_meta_count(const tw_container *c) { return c->nmeta; }

/* Writes the version numbers. */
void tw_container_version(const tw_container *c, unsigned *major, unsigned *minor)
{
    if (major) *major = c->major;
    if (minor) *minor = c->minor;
}

/* Returns the delivered-bytes counter. */
uint64_t tw_container_bytes_decompressed(const tw_container *c)
{
    return atomic_load(&((tw_container *)c)->decompressed);
}

/* Fills info for table entry index. */
tw_result tw_container_block_info_at(const tw_container *c, size_t index,
                                     tw_container_block_info *info)
{
    if (index >= c->nblocks) return TW_ERR_RANGE;
    tw_ct_entry(c, index, info);
    return TW_OK;
}

/* Binary search for (kind, key). */
tw_result tw_container_find(const tw_container *c, uint16_t kind, uint64_t key, size_t *index)
{
    size_t lo = 0, hi = (size_t)c->nblocks;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        const uint8_t *e = c->toc + mid * TW_CT_TOC_ENTRY_SIZE;
        uint16_t k = tw_get16(e + TW_CT_T_KIND);
        uint64_t y = tw_get64(e + TW_CT_T_KEY);
        if (k < kind || (k == kind && y < key)) lo = mid + 1;
        else hi = mid;
    }
    if (lo < c->nblocks) {
        const uint8_t *e = c->toc + lo * TW_CT_TOC_ENTRY_SIZE;
        if (tw_get16(e + TW_CT_T_KIND) == kind && tw_get64(e + TW_CT_T_KEY) == key) {
            *index = lo;
            return TW_OK;
        }
    }
    return TW_ERR_NOT_FOUND;
}

/* ---- decoding ----------------------------------------------------------------------- */

/* Takes an idle decoder from the pool or makes one; returns 0 or -1 (out of memory). */
static int tw_ct_take(tw_container *c, tw_ct_decoder *d)
{
    pthread_mutex_lock(&c->pool_mu);
    if (c->npool > 0) {
        *d = c->pool[--c->npool];
        pthread_mutex_unlock(&c->pool_mu);
        return 0;
    }
    pthread_mutex_unlock(&c->pool_mu);
    d->dctx = ZSTD_createDCtx();
    d->scratch = NULL;
    d->cap = 0;
    return d->dctx ? 0 : -1;
}

/* Returns a decoder to the pool (or frees it when the pool is full). */
static void tw_ct_give(tw_container *c, tw_ct_decoder *d)
{
    if (d->cap > TW_CT_SCRATCH_KEEP) {
        free(d->scratch);
        d->scratch = NULL;
        d->cap = 0;
    }
    pthread_mutex_lock(&c->pool_mu);
    if (c->npool < TW_CT_POOL_MAX) {
        c->pool[c->npool++] = *d;
        d = NULL;
    }
    pthread_mutex_unlock(&c->pool_mu);
    if (d) {
        ZSTD_freeDCtx(d->dctx);
        free(d->scratch);
    }
}

/* Decodes block b into dst (dst has b->decoded_size bytes); checks hash unless skip. */
static tw_result tw_ct_decode(tw_container *c, size_t index, const tw_container_block_info *b,
                              void *dst, int check_hash, tw_error *err)
{
    const uint8_t *src = c->map + b->offset;
    if (check_hash) {
        uint64_t h = tw_hash64(src, (size_t)b->stored_size);
        if (TW_CT_SUMS && h != b->hash)
            return tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu (kind %u, key %llu): checksum "
                                "%016llx does not match the stored %016llx", c->path, index,
                                (unsigned)b->kind, (unsigned long long)b->key,
                                (unsigned long long)h, (unsigned long long)b->hash);
    }
    if (b->codec == TW_CODEC_RAW) {
        if (b->decoded_size) memcpy(dst, src, (size_t)b->decoded_size);
        return TW_OK;
    }
    size_t dec = (size_t)b->decoded_size;
    unsigned long long fcs = ZSTD_getFrameContentSize(src, (size_t)b->stored_size);
    size_t fsz = ZSTD_findFrameCompressedSize(src, (size_t)b->stored_size);
    if (fcs != b->decoded_size || ZSTD_isError(fsz) || fsz != b->stored_size)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu (kind %u, key %llu): not one zstd "
                            "frame of declared content size %zu (frame says %lld, %zu of %llu "
                            "bytes)", c->path, index, (unsigned)b->kind,
                            (unsigned long long)b->key, dec, (long long)fcs,
                            ZSTD_isError(fsz) ? (size_t)0 : fsz,
                            (unsigned long long)b->stored_size);
    tw_ct_decoder d;
    if (tw_ct_take(c, &d) != 0)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: cannot create a zstd context", c->path);
    uint8_t *target = dst;
    if (b->filter != TW_FILTER_NONE) {
        if (d.cap < dec) {
            free(d.scratch);
            d.scratch = malloc(dec);
            d.cap = d.scratch ? dec : 0;
            if (!d.scratch) {
                tw_ct_give(c, &d);
                return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory (%zu bytes) "
                                    "decoding block %zu", c->path, dec, index);
            }
        }
        target = d.scratch;
    }
    size_t got = ZSTD_decompressDCtx(d.dctx, target, dec, src, (size_t)b->stored_size);
    if (ZSTD_isError(got) || got != dec) {
        tw_ct_give(c, &d);
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu (kind %u, key %llu): zstd: %s "
                            "(%zu of %zu bytes)", c->path, index, (unsigned)b->kind,
                            (unsigned long long)b->key,
                            ZSTD_isError(got) ? ZSTD_getErrorName(got) : "short output",
                            ZSTD_isError(got) ? (size_t)0 : got, dec);
    }
    size_t es = tw_elem_size(b->elem);
    if (b->filter == TW_FILTER_SHUFFLE) tw_unshuffle(dst, target, (size_t)b->count, es);
    else if (b->filter == TW_FILTER_DELTA_SHUFFLE)
        tw_unshuffle_undelta(dst, target, (size_t)b->count, es);
    tw_ct_give(c, &d);
    return TW_OK;
}

/* Decodes a block into caller memory; see container.h. */
tw_result tw_container_block_read(tw_container *c, size_t index, void *dst, size_t dst_size,
                                  tw_error *err)
{
    tw_container_block_info b;
    if (tw_container_block_info_at(c, index, &b) != TW_OK)
        return tw_error_set(err, TW_ERR_RANGE, "%s: block index %zu >= block count %llu", c->path,
                            index, (unsigned long long)c->nblocks);
    if (dst_size < b.decoded_size || (!dst && b.decoded_size))
        return tw_error_set(err, TW_ERR_RANGE, "%s: block %zu needs %llu bytes, buffer has %zu",
                            c->path, index, (unsigned long long)b.decoded_size, dst_size);
    tw_result rc = tw_ct_decode(c, index, &b, dst, !c->skip_hash, err);
    if (rc == TW_OK) atomic_fetch_add(&c->decompressed, b.decoded_size);
    return rc;
}

/* Lends a raw block; see container.h. */
tw_result tw_container_block_view(tw_container *c, size_t index, const void **data,
                                  tw_error *err)
{
    tw_container_block_info b;
    if (tw_container_block_info_at(c, index, &b) != TW_OK)
        return tw_error_set(err, TW_ERR_RANGE, "%s: block index %zu >= block count %llu", c->path,
                            index, (unsigned long long)c->nblocks);
    if (b.codec != TW_CODEC_RAW)
        return tw_error_set(err, TW_ERR_UNSUPPORTED, "%s: block %zu (kind %u, key %llu) is "
                            "compressed; it cannot be borrowed", c->path, index, (unsigned)b.kind,
                            (unsigned long long)b.key);
    const uint8_t *src = c->map + b.offset;
    if (TW_CT_SUMS && !c->skip_hash && tw_hash64(src, (size_t)b.stored_size) != b.hash)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu (kind %u, key %llu): checksum "
                            "mismatch", c->path, index, (unsigned)b.kind,
                            (unsigned long long)b.key);
    *data = b.decoded_size ? src : NULL;
    atomic_fetch_add(&c->decompressed, b.decoded_size);
    return TW_OK;
}

/* Borrows or decodes into new memory; see container.h. */
tw_result tw_container_block_load(tw_container *c, size_t index, const void **data,
                                  void **owned, tw_error *err)
{
    *data = NULL;
    *owned = NULL;
    tw_container_block_info b;
    if (tw_container_block_info_at(c, index, &b) != TW_OK)
        return tw_error_set(err, TW_ERR_RANGE, "%s: block index %zu >= block count %llu", c->path,
                            index, (unsigned long long)c->nblocks);
    if (b.codec == TW_CODEC_RAW) return tw_container_block_view(c, index, data, err);
    /* check the frame header before allocating what it claims */
    if (ZSTD_getFrameContentSize(c->map + b.offset, (size_t)b.stored_size) != b.decoded_size)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu (kind %u, key %llu): zstd frame "
                            "header does not declare the table's %llu bytes", c->path, index,
                            (unsigned)b.kind, (unsigned long long)b.key,
                            (unsigned long long)b.decoded_size);
    void *buf = malloc((size_t)b.decoded_size);
    if (!buf)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory (%llu bytes) loading "
                            "block %zu", c->path, (unsigned long long)b.decoded_size, index);
    tw_result rc = tw_container_block_read(c, index, buf, (size_t)b.decoded_size, err);
    if (rc != TW_OK) {
        free(buf);
        return rc;
    }
    *data = buf;
    *owned = buf;
    return TW_OK;
}

/* Orders (offset, stored size, index) triples lexicographically. */
static int tw_ct_off_cmp(const void *a, const void *b)
{
    const uint64_t *x = a, *y = b;
    for (int f = 0; f < 3; f++)
        if (x[f] != y[f]) return x[f] < y[f] ? -1 : 1;
    return 0;
}

/* Checks the no-holes layout and zero padding; see container.h. */
tw_result tw_container_verify_layout(tw_container *c, tw_error *err)
{
    size_t n = (size_t)c->nblocks;
    /* blocks in file order: (offset, stored size, index), so an empty block, which shares its
     * offset with the next stored block, comes before it */
    uint64_t *ord = malloc((n ? n : 1) * 3 * sizeof *ord);
    if (!ord) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", c->path);
    for (size_t i = 0; i < n; i++) {
        tw_container_block_info b;
        tw_ct_entry(c, i, &b);
        ord[3 * i] = b.offset;
        ord[3 * i + 1] = b.stored_size;
        ord[3 * i + 2] = i;
    }
    qsort(ord, n, 3 * sizeof *ord, tw_ct_off_cmp);
    uint64_t pos = TW_CT_HEADER_SIZE;
    tw_result rc = TW_OK;
    for (size_t r = 0; r < n && rc == TW_OK; r++) {
        size_t i = (size_t)ord[3 * r + 2];
        tw_container_block_info b;
        tw_ct_entry(c, i, &b);
        if (b.offset != tw_align64(pos))
            rc = tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu starts at %llu; the previous "
                              "block ends at %llu (holes and overlaps are not allowed)", c->path,
                              i, (unsigned long long)b.offset, (unsigned long long)pos);
        else if (!tw_ct_all_zero(c->map + pos, (size_t)(b.offset - pos)))
            rc = tw_error_set(err, TW_ERR_CORRUPT, "%s: padding before block %zu is not zero",
                              c->path, i);
        pos = b.offset + b.stored_size;
    }
    if (rc == TW_OK && c->meta_off != tw_align64(pos))
        rc = tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata starts at %llu; blocks end at %llu",
                          c->path, (unsigned long long)c->meta_off, (unsigned long long)pos);
    if (rc == TW_OK && (!tw_ct_all_zero(c->map + pos, (size_t)(c->meta_off - pos)) ||
                        !tw_ct_all_zero(c->map + c->meta_off + c->meta_size,
                                        (size_t)(c->toc_off - c->meta_off - c->meta_size))))
        rc = tw_error_set(err, TW_ERR_CORRUPT, "%s: padding around metadata is not zero", c->path);
    free(ord);
    return rc;
}

/* Checks one block's checksum and decoding; see container.h. */
tw_result tw_container_verify_block(tw_container *c, size_t i, tw_error *err)
{
    tw_container_block_info b;
    if (tw_container_block_info_at(c, i, &b) != TW_OK)
        return tw_error_set(err, TW_ERR_RANGE, "%s: block index %zu >= block count %llu", c->path,
                            i, (unsigned long long)c->nblocks);
    if (b.codec == TW_CODEC_ZSTD &&
        ZSTD_getFrameContentSize(c->map + b.offset, (size_t)b.stored_size) != b.decoded_size)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: block %zu (kind %u, key %llu): zstd frame "
                            "header does not declare the table's %llu bytes", c->path, i,
                            (unsigned)b.kind, (unsigned long long)b.key,
                            (unsigned long long)b.decoded_size);
    void *buf = malloc(b.decoded_size ? (size_t)b.decoded_size : 1);
    if (!buf) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: out of memory", c->path);
    tw_result rc = tw_ct_decode(c, i, &b, buf, 1, err);
    free(buf);
    return rc;
}

/* Checks every block and the no-holes layout; see container.h. */
tw_result tw_container_verify(tw_container *c, tw_error *err)
{
    tw_result rc = tw_container_verify_layout(c, err);
    for (size_t i = 0; i < c->nblocks && rc == TW_OK; i++) rc = tw_container_verify_block(c, i, err);
    return rc;
}

/* ---- metadata ----------------------------------------------------------------------- */

/* Fills e with entry index. */
tw_result tw_container_meta_at(const tw_container *c, size_t index, tw_meta_entry *e)
{
    if (index >= c->nmeta) return TW_ERR_RANGE;
    *e = c->meta[index];
    return TW_OK;
}

/* Binary search by key. */
tw_result tw_container_meta_find(const tw_container *c, const char *key, tw_meta_entry *e)
{
    size_t lo = 0, hi = c->nmeta;
    while (lo < hi) {
        size_t mid = lo + (hi - lo) / 2;
        int r = strcmp(c->meta[mid].key, key);
        if (r == 0) {
            *e = c->meta[mid];
            return TW_OK;
        }
        if (r < 0) lo = mid + 1;
        else hi = mid;
    }
    return TW_ERR_NOT_FOUND;
}

/* Finds key with type t or reports why not. */
static tw_result tw_ct_meta_typed(const tw_container *c, const char *key, tw_meta_type t,
                                  tw_meta_entry *e, tw_error *err)
{
    if (tw_container_meta_find(c, key, e) != TW_OK)
        return tw_error_set(err, TW_ERR_NOT_FOUND, "%s: metadata key '%s' is missing", c->path, key);
    if (e->type != t)
        return tw_error_set(err, TW_ERR_CORRUPT, "%s: metadata key '%s' has type %d, want %d",
                            c->path, key, (int)e->type, (int)t);
    return TW_OK;
}

/* Typed getter: string. */
tw_result tw_container_meta_string(const tw_container *c, const char *key, const char **value,
                                   tw_error *err)
{
    tw_meta_entry e;
    tw_result rc = tw_ct_meta_typed(c, key, TW_META_STRING, &e, err);
    if (rc == TW_OK) *value = e.value;
    return rc;
}

/* Typed getter: i64. */
tw_result tw_container_meta_i64(const tw_container *c, const char *key, int64_t *value,
                                tw_error *err)
{
    tw_meta_entry e;
    tw_result rc = tw_ct_meta_typed(c, key, TW_META_I64, &e, err);
    if (rc == TW_OK) *value = (int64_t)tw_get64(e.value);
    return rc;
}

/* Typed getter: f64. */
tw_result tw_container_meta_f64(const tw_container *c, const char *key, double *value,
                                tw_error *err)
{
    tw_meta_entry e;
    tw_result rc = tw_ct_meta_typed(c, key, TW_META_F64, &e, err);
    if (rc == TW_OK) memcpy(value, e.value, 8);
    return rc;
}

/* Typed getter: f64 array (borrowed, 8-byte aligned in the map). */
tw_result tw_container_meta_f64_array(const tw_container *c, const char *key,
                                      const double **values, size_t *n, tw_error *err)
{
    tw_meta_entry e;
    tw_result rc = tw_ct_meta_typed(c, key, TW_META_F64_ARRAY, &e, err);
    if (rc == TW_OK) {
        *values = e.value;
        *n = e.n;
    }
    return rc;
}

/* Typed getter: bytes. */
tw_result tw_container_meta_bytes(const tw_container *c, const char *key, const void **bytes,
                                  size_t *n, tw_error *err)
{
    tw_meta_entry e;
    tw_result rc = tw_ct_meta_typed(c, key, TW_META_BYTES, &e, err);
    if (rc == TW_OK) {
        *bytes = e.value;
        *n = e.n;
    }
    return rc;
}
