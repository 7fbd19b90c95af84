/* writer.c — the streaming container writer: blocks are encoded (filter + zstd, or raw) by a
 * pool of pthreads workers and written in the order they were added, so the file does not
 * depend on the thread count; finish writes metadata, the sorted table and the header and
 * renames the temporary into place (docs/FORMAT.md; invariants in container_internal.h).
 *
 * Pipeline invariants:
 *   1. Jobs enter a FIFO ring of `cap` slots; workers claim them in FIFO order; only the
 *      caller thread writes, always the oldest job, once it is encoded.
 *   2. At most `cap` jobs are in flight, which bounds memory to cap blocks (+ their output).
 *   3. After the first error the writer is failed: every later call returns that error. */
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <zstd.h>

#include "format/common/atomic_internal.h"
#include "format/common/error_internal.h"
#include "format/container/container_internal.h"

/* One block on its way from add_block to the file. */
typedef struct tw_ct_job {
    uint16_t kind;       /* block kind */
    uint64_t key;        /* block key */
    tw_elem_type elem;   /* element type */
    uint64_t count;      /* elements */
    tw_hint hint;        /* encoding hint */
    void *data;          /* input bytes (owned) */
    size_t bytes;        /* input size */
    void *out;           /* stored bytes (== data for raw) */
    size_t out_size;     /* stored size */
    uint8_t codec;       /* tw_codec chosen */
    uint8_t filter;      /* tw_filter chosen */
    uint64_t hash;       /* XXH64 of the stored bytes */
    int done;            /* 1 once encoded */
    tw_result rc;        /* encoding result */
    char msg[200];       /* encoding error detail */
} tw_ct_job;

/* One table entry as the writer keeps it. */
typedef struct tw_ct_toc {
    uint16_t kind;       /* block kind */
    uint8_t elem, codec, filter; /* element type, codec, filter */
    uint64_t key;        /* block key */
    uint64_t offset;     /* file offset */
    uint64_t stored;     /* stored bytes */
    uint64_t count;      /* elements */
    uint64_t hash;       /* stored-bytes hash */
} tw_ct_toc;

/* One metadata entry as the writer keeps it. */
typedef struct tw_ct_meta {
    char *key;           /* NUL-terminated key (owned) */
    tw_meta_type type;   /* value type */
    uint8_t *value;      /* value bytes (owned; strings include their NUL) */
    size_t len;          /* value bytes */
} tw_ct_meta;

struct tw_container_writer {
    tw_atomic_file af;   /* temporary output */
    char *path;          /* final path (for messages) */
    uint32_t file_kind;  /* header file kind */
    uint32_t flags_req;  /* required flags */
    uint32_t flags_opt;  /* optional flags */
    int level;           /* zstd level */
    ZSTD_CCtx *cctx;     /* caller-thread context (threads <= 1) */
    pthread_t *tids;     /* workers */
    unsigned nworkers;   /* started workers */
    pthread_mutex_t mu;  /* guards ring, done flags, stop */
    pthread_cond_t cv_work; /* a job was queued or stop was set */
    pthread_cond_t cv_done; /* a job finished */
    tw_ct_job **ring;    /* FIFO of in-flight jobs */
    size_t cap;          /* ring capacity */
    size_t head, claim, tail; /* oldest unwritten, next to claim, next free (monotonic) */
    int stop;            /* workers exit */
    tw_ct_toc *toc;      /* written blocks */
    size_t ntoc, toc_cap; /* count and capacity */
    uint64_t pos;        /* bytes written so far (file offset) */
    tw_ct_meta *meta;    /* metadata entries */
    size_t nmeta, meta_cap; /* count and capacity */
    uint64_t meta_bytes; /* serialized metadata size so far */
    int failed;          /* 1 after the first error */
    tw_error error;      /* the first error */
    int finished;        /* 1 after a successful finish */
};

/* Records the first error on w and returns its code. */
static tw_result tw_ct_fail(tw_container_writer *w, tw_error *err, tw_result code,
                            const char *msg)
{
    if (!w->failed) {
        w->failed = 1;
        tw_error_set(&w->error, code, "%s", msg);
    }
    if (err) *err = w->error;
    return w->error.code;
}

/* ---- encoding ----------------------------------------------------------------------- */

/* Encodes job j with context cctx: picks filter and codec, fills out/out_size/hash.  Never
 * touches j->done: only the worker sets it, under the mutex, as its last access to j. */
static void tw_ct_encode(tw_ct_job *j, ZSTD_CCtx *cctx, int level)
{
    size_t es = tw_elem_size(j->elem);
    j->rc = TW_OK;
    j->codec = TW_CODEC_RAW;
    j->filter = TW_FILTER_NONE;
    j->out = j->data;
    j->out_size = j->bytes;
    if (j->hint != TW_HINT_RAW && j->bytes > 0) {
        uint8_t filter = TW_FILTER_NONE;
        int is_uint = j->elem == TW_ELEM_U16 || j->elem == TW_ELEM_U32 || j->elem == TW_ELEM_U64;
        if (j->hint == TW_HINT_FLOAT && es > 1) filter = TW_FILTER_SHUFFLE;
        if (j->hint == TW_HINT_SORTED && is_uint) filter = TW_FILTER_DELTA_SHUFFLE;
        const void *src = j->data;
        uint8_t *tmp = NULL;
        if (filter != TW_FILTER_NONE) {
            tmp = malloc(j->bytes);
            if (!tmp) goto oom;
            if (filter == TW_FILTER_SHUFFLE) tw_shuffle(tmp, j->data, (size_t)j->count, es);
            else tw_delta_shuffle(tmp, j->data, (size_t)j->count, es);
            src = tmp;
        }
        size_t bound = ZSTD_compressBound(j->bytes);
        uint8_t *cbuf = malloc(bound);
        if (!cbuf) { free(tmp); goto oom; }
        size_t cs = ZSTD_compressCCtx(cctx, cbuf, bound, src, j->bytes, level);
        free(tmp);
        if (ZSTD_isError(cs)) {
            free(cbuf);
            j->rc = TW_ERR_INTERNAL;
            snprintf(j->msg, sizeof j->msg, "zstd compression of block (kind %u, key %llu) "
                     "failed: %s", (unsigned)j->kind, (unsigned long long)j->key,
                     ZSTD_getErrorName(cs));
            return;
        }
        if (cs < j->bytes) {
            uint8_t *shrunk = realloc(cbuf, cs);
            j->out = shrunk ? shrunk : cbuf;
            j->out_size = cs;
            j->codec = TW_CODEC_ZSTD;
            j->filter = filter;
        } else {
            free(cbuf);
        }
    }
    j->hash = tw_hash64(j->out, j->out_size);
    return;
oom:
    j->rc = TW_ERR_OUT_OF_MEMORY;
    snprintf(j->msg, sizeof j->msg, "out of memory encoding block (kind %u, key %llu, %zu bytes)",
             (unsigned)j->kind, (unsigned long long)j->key, j->bytes);
}

/* Frees a job and its buffers. */
static void tw_ct_job_free(tw_ct_job *j)
{
    if (!j) return;
    if (j->out != j->data) free(j->out);
    free(j->data);
    free(j);
}

/* Worker thread: claims queued jobs in FIFO order and encodes them until stop. */
static void *tw_ct_worker(void *arg)
{
    tw_container_writer *w = arg;
    ZSTD_CCtx *cctx = ZSTD_createCCtx();
    pthread_mutex_lock(&w->mu);
    for (;;) {
        while (!w->stop && w->claim == w->tail) pthread_cond_wait(&w->cv_work, &w->mu);
        if (w->claim == w->tail && w->stop) break;
        tw_ct_job *j = w->ring[w->claim % w->cap];
        w->claim++;
        pthread_mutex_unlock(&w->mu);
        if (cctx) {
            tw_ct_encode(j, cctx, w->level);
        } else {
            j->rc = TW_ERR_OUT_OF_MEMORY;
            snprintf(j->msg, sizeof j->msg, "cannot create a zstd compression context");
        }
        pthread_mutex_lock(&w->mu);
        j->done = 1;
        pthread_cond_broadcast(&w->cv_done);
    }
    pthread_mutex_unlock(&w->mu);
    ZSTD_freeCCtx(cctx);
    return NULL;
}

/* ---- output ------------------------------------------------------------------------- */

static const uint8_t tw_ct_zeros[64];

/* Writes zero bytes up to the next 64-byte boundary; returns 0 or -1. */
static int tw_ct_pad(tw_container_writer *w)
{
    uint64_t to = tw_align64(w->pos);
    size_t n = (size_t)(to - w->pos);
    if (n && fwrite(tw_ct_zeros, 1, n, w->af.fp) != n) return -1;
    w->pos = to;
    return 0;
}

/* Appends an encoded job to the file and the table; consumes the job. */
static tw_result tw_ct_write_job(tw_container_writer *w, tw_ct_job *j, tw_error *err)
{
    if (j->rc != TW_OK) {
        tw_result rc = tw_ct_fail(w, err, j->rc, j->msg);
        tw_ct_job_free(j);
        return rc;
    }
    if (w->ntoc >= TW_CONTAINER_MAX_BLOCKS) {
        tw_ct_job_free(j);
        return tw_ct_fail(w, err, TW_ERR_RANGE, "too many blocks (limit TW_CONTAINER_MAX_BLOCKS)");
    }
    if (w->ntoc == w->toc_cap) {
        size_t nc = w->toc_cap ? 2 * w->toc_cap : 64;
        tw_ct_toc *t = realloc(w->toc, nc * sizeof *t);
        if (!t) {
            tw_ct_job_free(j);
            return tw_ct_fail(w, err, TW_ERR_OUT_OF_MEMORY, "out of memory growing the table");
        }
        w->toc = t;
        w->toc_cap = nc;
    }
    if (tw_ct_pad(w) != 0 ||
        (j->out_size && fwrite(j->out, 1, j->out_size, w->af.fp) != j->out_size)) {
        char msg[300];
        snprintf(msg, sizeof msg, "cannot write %s: write failed", w->path);
        tw_ct_job_free(j);
        return tw_ct_fail(w, err, TW_ERR_IO, msg);
    }
    tw_ct_toc *t = &w->toc[w->ntoc++];
    t->kind = j->kind;
    t->elem = (uint8_t)j->elem;
    t->codec = j->codec;
    t->filter = j->filter;
    t->key = j->key;
    t->offset = w->pos;
    t->stored = j->out_size;
    t->count = j->count;
    t->hash = j->hash;
    w->pos += j->out_size;
    tw_ct_job_free(j);
    return TW_OK;
}

/* Writes finished jobs at the head of the ring; with `all`, waits until the ring is empty,
 * otherwise only until fewer than cap jobs are in flight. */
static tw_result tw_ct_drain(tw_container_writer *w, int all, tw_error *err)
{
    tw_result rc = TW_OK;
    pthread_mutex_lock(&w->mu);
    while (w->head < w->tail) {
        tw_ct_job *j = w->ring[w->head % w->cap];
        if (!j->done) {
            if (all || w->tail - w->head >= w->cap) {
                pthread_cond_wait(&w->cv_done, &w->mu);
                continue;
            }
            break;
        }
        w->head++;
        pthread_mutex_unlock(&w->mu);
        if (rc == TW_OK) rc = tw_ct_write_job(w, j, err);
        else tw_ct_job_free(j);
        pthread_mutex_lock(&w->mu);
    }
    pthread_mutex_unlock(&w->mu);
    return rc;
}

/* ---- public API --------------------------------------------------------------------- */

/* Creates a writer; see container.h. */
tw_result tw_container_writer_create(const char *path, const tw_container_write_options *opt,
                                     tw_container_writer **out, tw_error *err)
{
    *out = NULL;
    if (!opt || opt->size < sizeof(size_t) + sizeof(uint32_t))
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "container writer: options missing or "
                            "their size field is not set");
    if (!tw_host_little_endian())
        return tw_error_set(err, TW_ERR_UNSUPPORTED, "container writer: big-endian hosts are "
                            "not supported");
    tw_container_write_options o;
    memset(&o, 0, sizeof o);
    memcpy(&o, opt, opt->size < sizeof o ? opt->size : sizeof o);
    if (o.flags_required != 0)
        return tw_error_set(err, TW_ERR_UNSUPPORTED, "container writer: required flags 0x%x are "
                            "not defined in format %d.%d", o.flags_required,
                            TW_CONTAINER_VERSION_MAJOR, TW_CONTAINER_VERSION_MINOR);
    if (o.zstd_level < 0 || o.zstd_level > ZSTD_maxCLevel())
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "container writer: zstd level %d not "
                            "in 0..%d", o.zstd_level, ZSTD_maxCLevel());
    tw_container_writer *w = calloc(1, sizeof *w);
    if (!w) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    w->path = malloc(strlen(path ? path : "") + 1);
    if (w->path) strcpy(w->path, path ? path : "");
    w->file_kind = o.file_kind;
    w->flags_req = o.flags_required;
    w->flags_opt = o.flags_optional;
    w->level = o.zstd_level ? o.zstd_level : 3;
    pthread_mutex_init(&w->mu, NULL);
    pthread_cond_init(&w->cv_work, NULL);
    pthread_cond_init(&w->cv_done, NULL);
    unsigned threads = o.threads > 64 ? 64 : o.threads;
    w->cap = threads > 1 ? 2 * (size_t)threads + 2 : 1;
    w->ring = calloc(w->cap, sizeof *w->ring);
    w->cctx = ZSTD_createCCtx();
    if (!w->path || !w->ring || !w->cctx) {
        tw_container_writer_destroy(w);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    }
    tw_result rc = tw_atomic_open(&w->af, path, err);
    if (rc != TW_OK) {
        tw_container_writer_destroy(w);
        return rc;
    }
    if (fwrite(tw_ct_zeros, 1, 64, w->af.fp) != 64 || fwrite(tw_ct_zeros, 1, 64, w->af.fp) != 64) {
        tw_container_writer_destroy(w);
        return tw_error_set(err, TW_ERR_IO, "cannot write %s", path);
    }
    w->pos = TW_CT_HEADER_SIZE;
    if (threads > 1) {
        w->tids = calloc(threads, sizeof *w->tids);
        if (!w->tids) {
            tw_container_writer_destroy(w);
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
        }
        for (unsigned i = 0; i < threads; i++) {
            if (pthread_create(&w->tids[i], NULL, tw_ct_worker, w) != 0) break;
            w->nworkers++;
        }
        if (w->nworkers == 0) {
            tw_container_writer_destroy(w);
            return tw_error_set(err, TW_ERR_INTERNAL, "cannot start compression threads");
        }
    }
    *out = w;
    return TW_OK;
}

/* Queues an owned block; see container_internal.h. */
tw_result tw_container_writer_add_owned(tw_container_writer *w, uint16_t kind, uint64_t key,
                                        tw_elem_type elem, uint64_t count, void *data,
                                        tw_hint hint, tw_error *err)
{
    if (w->failed || w->finished) {
        free(data);
        if (w->finished) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "writer already finished");
        if (err) *err = w->error;
        return w->error.code;
    }
    size_t es = tw_elem_size(elem);
    uint64_t bytes;
    if (es == 0 || (int)hint < 0 || hint > TW_HINT_RAW) {
        free(data);
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "block (kind %u, key %llu): unknown "
                            "element type %d or hint %d", (unsigned)kind,
                            (unsigned long long)key, (int)elem, (int)hint);
    }
    if (tw_mul_overflow(count, es, &bytes) || bytes > TW_CONTAINER_MAX_BLOCK_BYTES ||
        bytes > SIZE_MAX) {
        free(data);
        return tw_error_set(err, TW_ERR_RANGE, "block (kind %u, key %llu): %llu elements of %zu "
                            "bytes exceed the %llu-byte block limit", (unsigned)kind,
                            (unsigned long long)key, (unsigned long long)count, es,
                            (unsigned long long)TW_CONTAINER_MAX_BLOCK_BYTES);
    }
    tw_ct_job *j = calloc(1, sizeof *j);
    if (!j) {
        free(data);
        return tw_ct_fail(w, err, TW_ERR_OUT_OF_MEMORY, "out of memory queueing a block");
    }
    j->kind = kind;
    j->key = key;
    j->elem = elem;
    j->count = count;
    j->hint = hint;
    j->data = data;
    j->bytes = (size_t)bytes;
    if (w->nworkers == 0) {
        tw_ct_encode(j, w->cctx, w->level);
        return tw_ct_write_job(w, j, err);
    }
    tw_result rc = TW_OK;
    pthread_mutex_lock(&w->mu);
    while (w->tail - w->head >= w->cap) {
        pthread_mutex_unlock(&w->mu);
        rc = tw_ct_drain(w, 0, err);
        pthread_mutex_lock(&w->mu);
        if (rc != TW_OK) break;
    }
    if (rc == TW_OK) {
        w->ring[w->tail % w->cap] = j;
        w->tail++;
        pthread_cond_signal(&w->cv_work);
    }
    pthread_mutex_unlock(&w->mu);
    if (rc != TW_OK) {
        tw_ct_job_free(j);
        return rc;
    }
    return tw_ct_drain(w, 0, err);
}

/* Copies the block and queues it; see container.h. */
tw_result tw_container_writer_add_block(tw_container_writer *w, uint16_t kind, uint64_t key,
                                        tw_elem_type elem, uint64_t count, const void *data,
                                        tw_hint hint, tw_error *err)
{
    if (!w) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "NULL writer");
    size_t es = tw_elem_size(elem);
    uint64_t bytes;
    if (es == 0 || tw_mul_overflow(count, es, &bytes) || bytes > TW_CONTAINER_MAX_BLOCK_BYTES)
        return tw_container_writer_add_owned(w, kind, key, elem, count, NULL, hint, err);
    if (bytes && !data)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "block (kind %u, key %llu): NULL data "
                            "for %llu elements", (unsigned)kind, (unsigned long long)key,
                            (unsigned long long)count);
    void *copy = malloc(bytes ? (size_t)bytes : 1);
    if (!copy) return tw_ct_fail(w, err, TW_ERR_OUT_OF_MEMORY, "out of memory copying a block");
    if (bytes) memcpy(copy, data, (size_t)bytes);
    return tw_container_writer_add_owned(w, kind, key, elem, count, copy, hint, err);
}

/* Adds one metadata entry after validating its key; takes a copy of len bytes of value. */
static tw_result tw_ct_meta_add(tw_container_writer *w, const char *key, tw_meta_type type,
                                const void *value, size_t len, tw_error *err)
{
    if (!w) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "NULL writer");
    if (w->failed) {
        if (err) *err = w->error;
        return w->error.code;
    }
    size_t kl = key ? strlen(key) : 0;
    if (kl == 0 || kl > TW_CONTAINER_MAX_KEY_BYTES)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "metadata key '%s' must have 1..%u "
                            "bytes", key ? key : "(null)", TW_CONTAINER_MAX_KEY_BYTES);
    for (size_t i = 0; i < kl; i++)
        if (key[i] < 0x20 || key[i] > 0x7e)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "metadata key '%s': byte %zu is "
                                "not printable ASCII", key, i);
    for (size_t i = 0; i < w->nmeta; i++)
        if (strcmp(w->meta[i].key, key) == 0)
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "metadata key '%s' set twice", key);
    uint64_t sz = TW_CT_META_ENTRY_HEAD + ((kl + 1 + 7) & ~(size_t)7) + (((uint64_t)len + 7) & ~(uint64_t)7);
    if (w->nmeta >= TW_CONTAINER_MAX_META_ENTRIES ||
        w->meta_bytes + sz + 8 > TW_CONTAINER_MAX_META_BYTES)
        return tw_error_set(err, TW_ERR_RANGE, "metadata key '%s': metadata would exceed %u "
                            "entries or %u bytes", key, TW_CONTAINER_MAX_META_ENTRIES,
                            TW_CONTAINER_MAX_META_BYTES);
    if (w->nmeta == w->meta_cap) {
        size_t nc = w->meta_cap ? 2 * w->meta_cap : 16;
        tw_ct_meta *m = realloc(w->meta, nc * sizeof *m);
        if (!m) return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
        w->meta = m;
        w->meta_cap = nc;
    }
    tw_ct_meta *m = &w->meta[w->nmeta];
    m->key = malloc(kl + 1);
    m->value = malloc(len ? len : 1);
    if (!m->key || !m->value) {
        free(m->key);
        free(m->value);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory");
    }
    memcpy(m->key, key, kl + 1);
    if (len) memcpy(m->value, value, len);
    m->type = type;
    m->len = len;
    w->nmeta++;
    w->meta_bytes += sz;
    return TW_OK;
}

/* Sets a string entry; see container.h. */
tw_result tw_container_writer_set_string(tw_container_writer *w, const char *key,
                                         const char *value, tw_error *err)
{
    if (!value) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "metadata '%s': NULL string",
                                    key ? key : "");
    return tw_ct_meta_add(w, key, TW_META_STRING, value, strlen(value) + 1, err);
}

/* Sets an i64 entry; see container.h. */
tw_result tw_container_writer_set_i64(tw_container_writer *w, const char *key, int64_t value,
                                      tw_error *err)
{
    uint8_t b[8];
    tw_put64(b, (uint64_t)value);
    return tw_ct_meta_add(w, key, TW_META_I64, b, 8, err);
}

/* Sets an f64 entry; see container.h. */
tw_result tw_container_writer_set_f64(tw_container_writer *w, const char *key, double value,
                                      tw_error *err)
{
    return tw_ct_meta_add(w, key, TW_META_F64, &value, 8, err);
}

/* Sets an f64 array entry; see container.h. */
tw_result tw_container_writer_set_f64_array(tw_container_writer *w, const char *key,
                                            const double *values, size_t n, tw_error *err)
{
    if (n > (TW_CONTAINER_MAX_META_BYTES / 8) || (n && !values))
        return tw_error_set(err, TW_ERR_RANGE, "metadata '%s': bad array of %zu doubles",
                            key ? key : "", n);
    return tw_ct_meta_add(w, key, TW_META_F64_ARRAY, values, n * 8, err);
}

/* Sets a bytes entry; see container.h. */
tw_result tw_container_writer_set_bytes(tw_container_writer *w, const char *key,
                                        const void *bytes, size_t n, tw_error *err)
{
    if (n > TW_CONTAINER_MAX_META_BYTES || (n && !bytes))
        return tw_error_set(err, TW_ERR_RANGE, "metadata '%s': bad byte string of %zu bytes",
                            key ? key : "", n);
    return tw_ct_meta_add(w, key, TW_META_BYTES, bytes, n, err);
}

/* Orders metadata entries by key bytes. */
static int tw_ct_meta_cmp(const void *a, const void *b)
{
    return strcmp(((const tw_ct_meta *)a)->key, ((const tw_ct_meta *)b)->key);
}

/* Orders table entries by (kind, key). */
static int tw_ct_toc_cmp(const void *a, const void *b)
{
    const tw_ct_toc *x = a, *y = b;
    if (x->kind != y->kind) return x->kind < y->kind ? -1 : 1;
    if (x->key != y->key) return x->key < y->key ? -1 : 1;
    return 0;
}

/* Returns the serialized metadata section (malloc'd) and its size in *size, or NULL. */
static uint8_t *tw_ct_meta_serialize(tw_container_writer *w, size_t *size)
{
    if (w->nmeta > 1) qsort(w->meta, w->nmeta, sizeof *w->meta, tw_ct_meta_cmp);
    size_t total = 8;
    for (size_t i = 0; i < w->nmeta; i++)
        total += TW_CT_META_ENTRY_HEAD + ((strlen(w->meta[i].key) + 1 + 7) & ~(size_t)7) +
                 ((w->meta[i].len + 7) & ~(size_t)7);
    uint8_t *buf = calloc(1, total);
    if (!buf) return NULL;
    tw_put32(buf, (uint32_t)w->nmeta);
    size_t p = 8;
    for (size_t i = 0; i < w->nmeta; i++) {
        const tw_ct_meta *m = &w->meta[i];
        size_t kl = strlen(m->key);
        tw_put16(buf + p, (uint16_t)m->type);
        tw_put16(buf + p + 2, (uint16_t)kl);
        tw_put64(buf + p + 8, m->len);
        memcpy(buf + p + TW_CT_META_ENTRY_HEAD, m->key, kl);
        p += TW_CT_META_ENTRY_HEAD + ((kl + 1 + 7) & ~(size_t)7);
        if (m->type == TW_META_F64_ARRAY || m->type == TW_META_F64) {
            for (size_t e = 0; e < m->len / 8; e++) {
                uint64_t bits;
                memcpy(&bits, m->value + 8 * e, 8);
                tw_put64(buf + p + 8 * e, bits);
            }
        } else if (m->len) {
            memcpy(buf + p, m->value, m->len);
        }
        p += (m->len + 7) & ~(size_t)7;
    }
    *size = total;
    return buf;
}

/* Finishes the file; see container.h. */
tw_result tw_container_writer_finish(tw_container_writer *w, tw_error *err)
{
    if (!w) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "NULL writer");
    if (w->finished) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "writer already finished");
    if (w->failed) {
        if (err) *err = w->error;
        return w->error.code;
    }
    tw_result rc = w->nworkers ? tw_ct_drain(w, 1, err) : TW_OK;
    if (rc != TW_OK) return rc;
    if (w->ntoc > 1) qsort(w->toc, w->ntoc, sizeof *w->toc, tw_ct_toc_cmp);
    for (size_t i = 1; i < w->ntoc; i++)
        if (tw_ct_toc_cmp(&w->toc[i - 1], &w->toc[i]) == 0) {
            char msg[160];
            snprintf(msg, sizeof msg, "%s: block (kind %u, key %llu) added twice", w->path,
                     (unsigned)w->toc[i].kind, (unsigned long long)w->toc[i].key);
            return tw_ct_fail(w, err, TW_ERR_INVALID_ARGUMENT, msg);
        }
    size_t meta_size = 0;
    uint8_t *meta = tw_ct_meta_serialize(w, &meta_size);
    size_t toc_size = w->ntoc * TW_CT_TOC_ENTRY_SIZE;
    uint8_t *toc = calloc(1, toc_size ? toc_size : 1);
    if (!meta || !toc) {
        free(meta);
        free(toc);
        return tw_ct_fail(w, err, TW_ERR_OUT_OF_MEMORY, "out of memory writing the table");
    }
    for (size_t i = 0; i < w->ntoc; i++) {
        uint8_t *e = toc + i * TW_CT_TOC_ENTRY_SIZE;
        const tw_ct_toc *t = &w->toc[i];
        tw_put16(e + TW_CT_T_KIND, t->kind);
        e[TW_CT_T_ELEM] = t->elem;
        e[TW_CT_T_CODEC] = t->codec;
        e[TW_CT_T_FILTER] = t->filter;
        tw_put64(e + TW_CT_T_KEY, t->key);
        tw_put64(e + TW_CT_T_OFFSET, t->offset);
        tw_put64(e + TW_CT_T_STORED, t->stored);
        tw_put64(e + TW_CT_T_COUNT, t->count);
        tw_put64(e + TW_CT_T_HASH, t->hash);
    }
    int bad = tw_ct_pad(w) != 0;
    uint64_t meta_off = w->pos;
    bad = bad || fwrite(meta, 1, meta_size, w->af.fp) != meta_size;
    w->pos += meta_size;
    bad = bad || tw_ct_pad(w) != 0;
    uint64_t toc_off = w->pos;
    bad = bad || (toc_size && fwrite(toc, 1, toc_size, w->af.fp) != toc_size);
    w->pos += toc_size;
    uint8_t h[TW_CT_HEADER_SIZE];
    memset(h, 0, sizeof h);
    memcpy(h + TW_CT_H_MAGIC, TW_CT_MAGIC, 8);
    tw_put16(h + TW_CT_H_MAJOR, TW_CONTAINER_VERSION_MAJOR);
    tw_put16(h + TW_CT_H_MINOR, TW_CONTAINER_VERSION_MINOR);
    tw_put32(h + TW_CT_H_HEADER_SIZE, TW_CT_HEADER_SIZE);
    tw_put32(h + TW_CT_H_FILE_KIND, w->file_kind);
    tw_put32(h + TW_CT_H_FLAGS_REQUIRED, w->flags_req);
    tw_put32(h + TW_CT_H_FLAGS_OPTIONAL, w->flags_opt);
    tw_put32(h + TW_CT_H_ALIGNMENT, TW_CT_ALIGN);
    tw_put64(h + TW_CT_H_FILE_SIZE, w->pos);
    tw_put64(h + TW_CT_H_BLOCK_COUNT, w->ntoc);
    tw_put64(h + TW_CT_H_TOC_OFFSET, toc_off);
    tw_put64(h + TW_CT_H_META_OFFSET, meta_off);
    tw_put64(h + TW_CT_H_META_SIZE, meta_size);
    tw_put64(h + TW_CT_H_TOC_HASH, tw_hash64(toc, toc_size));
    tw_put64(h + TW_CT_H_META_HASH, tw_hash64(meta, meta_size));
    tw_put64(h + TW_CT_H_HEADER_HASH, tw_hash64(h, TW_CT_H_HEADER_HASH));
    free(meta);
    free(toc);
    bad = bad || fseek(w->af.fp, 0, SEEK_SET) != 0 || fwrite(h, 1, sizeof h, w->af.fp) != sizeof h;
    if (bad) {
        char msg[300];
        snprintf(msg, sizeof msg, "cannot write %s: write failed", w->path);
        return tw_ct_fail(w, err, TW_ERR_IO, msg);
    }
    rc = tw_atomic_commit(&w->af, err);
    if (rc != TW_OK) {
        w->failed = 1;
        if (err) w->error = *err;
        return rc;
    }
    w->finished = 1;
    return TW_OK;
}

/* Returns the file offset reached so far. */
uint64_t tw_container_writer_bytes_written(const tw_container_writer *w) { return w ? w->pos : 0; }

/* Stops workers, frees everything, removes an unfinished temporary; see container.h. */
void tw_container_writer_destroy(tw_container_writer *w)
{
    if (!w) return;
    if (w->nworkers) {
        pthread_mutex_lock(&w->mu);
        w->stop = 1;
        pthread_cond_broadcast(&w->cv_work);
        pthread_mutex_unlock(&w->mu);
        for (unsigned i = 0; i < w->nworkers; i++) pthread_join(w->tids[i], NULL);
    }
    if (w->ring)
        for (size_t p = w->head; p < w->tail; p++) tw_ct_job_free(w->ring[p % w->cap]);
    if (!w->finished) tw_atomic_abort(&w->af);
    for (size_t i = 0; i < w->nmeta; i++) {
        free(w->meta[i].key);
        free(w->meta[i].value);
    }
    free(w->meta);
    free(w->toc);
    free(w->ring);
    free(w->tids);
    free(w->path);
    ZSTD_freeCCtx(w->cctx);
    pthread_cond_destroy(&w->cv_work);
    pthread_cond_destroy(&w->cv_done);
    pthread_mutex_destroy(&w->mu);
    free(w);
}
