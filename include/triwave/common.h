/* triwave/common.h — what every triwave header shares: export macro, version, the one
 * result type, and the per-call error detail.
 *
 * Conventions (docs/ARCHITECTURE.md):
 *   - Every fallible function returns tw_result; TW_OK is 0 and values never change meaning.
 *   - Functions that can fail on user input also take `tw_error *err` (may be NULL).  On
 *     failure they fill err->message with a sentence naming the file, field and value that
 *     was wrong.  There is no global error state.
 *   - Opaque handles come in create/destroy pairs; destroy functions accept NULL. */
#ifndef TRIWAVE_COMMON_H
#define TRIWAVE_COMMON_H

#include <stddef.h>
#include <stdint.h>

#if defined(TW_BUILDING_SHARED_ONLY_FOR_DOCS)
#define TW_API
#elif defined(__GNUC__)
#define TW_API __attribute__((visibility("default")))
#else
#define TW_API
#endif

#define TW_VERSION_MAJOR 0
#define TW_VERSION_MINOR 1
#define TW_VERSION_PATCH 0
#define TW_VERSION_NUMBER (TW_VERSION_MAJOR * 10000 + TW_VERSION_MINOR * 100 + TW_VERSION_PATCH)
#define TW_VERSION_STRING "0.1.0"

#ifdef __cplusplus
extern "C" {
#endif

/* One result type for the whole library; values are stable across versions. */
typedef int32_t tw_result;
enum {
    TW_OK = 0,
    TW_ERR_INVALID_ARGUMENT = 1, /* a caller-supplied value is out of its domain */
    TW_ERR_OUT_OF_MEMORY = 2,    /* an allocation failed or would exceed a stated bound */
    TW_ERR_IO = 3,               /* open/read/write/mmap/rename failed (errno in message) */
    TW_ERR_CORRUPT = 4,          /* a file's bytes violate the format */
    TW_ERR_UNSUPPORTED = 5,      /* valid but not supported (version, required flag, ...) */
    TW_ERR_NOT_FOUND = 6,        /* a named thing (family, block, key) does not exist */
    TW_ERR_NUMERICAL = 7,        /* a computation failed a stated accuracy or rank check */
    TW_ERR_RANGE = 8,            /* an index or size outside the allowed range */
    TW_ERR_INTERNAL = 9,         /* a broken internal invariant: a bug, please report */
    TW_STOPPED = 10              /* not a failure: a caller's callback asked to stop early */
};

/* Per-call error detail.  `code` repeats the returned result. */
typedef struct tw_error {
    tw_result code;
    char message[512];
} tw_error;

/* Progress of a long operation: `done` of `total` units of work, as the operation that
 * takes the callback defines them.  total is fixed before the first call; done only grows and
 * the last call has done == total.  Called from the thread that runs the operation, so the
 * callback needs no locking of its own.  Return 0 to go on, nonzero to stop: the operation
 * then returns TW_STOPPED without finishing (and without calling back again).  The library
 * prints nothing itself; a tool turns these calls into a progress bar or log lines. */
typedef int (*tw_progress_fn)(void *user, uint64_t done, uint64_t total);

/* Returns a static, never-NULL English name for a result value ("ok", "corrupt file", ...). */
TW_API const char *tw_result_string(tw_result r);

/* Returns the runtime library version as TW_VERSION_NUMBER would compute it. */
TW_API unsigned tw_version_number(void);

/* Returns the runtime library version string, e.g. "0.1.0". */
TW_API const char *tw_version_string(void);

#ifdef __cplusplus
}
#endif
#endif
