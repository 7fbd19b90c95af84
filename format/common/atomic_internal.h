/* atomic_internal.h — write-to-temporary-then-rename output files, shared by every writer.
 *
 * Invariants:
 *   1. Nothing ever appears under the final name until tw_atomic_commit succeeds.
 *   2. The temporary lives in the same directory as the final name ("NAME.tmp.PID.N"), so
 *      rename(2) is atomic; it is fsync'ed before the rename and the directory after.
 *   3. tw_atomic_abort (or a failed commit) removes the temporary. */
#ifndef TW_ATOMIC_INTERNAL_H
#define TW_ATOMIC_INTERNAL_H

#include <stdio.h>

#include "triwave/common.h"

typedef struct tw_atomic_file {
    FILE *fp;        /* stream on the temporary; write through it */
    char *final;     /* final path (owned) */
    char *temp;      /* temporary path (owned) */
} tw_atomic_file;

/* Opens a new temporary next to `path` for writing (binary).  On success af->fp is ready;
 * on error returns TW_ERR_IO with the path and errno text in *err and *af is zeroed. */
tw_result tw_atomic_open(tw_atomic_file *af, const char *path, tw_error *err);

/* Flushes, fsyncs and closes the temporary, renames it to the final path and fsyncs the
 * directory.  On any failure the temporary is removed and TW_ERR_IO is returned.  Frees the
 * paths either way; af may then be discarded. */
tw_result tw_atomic_commit(tw_atomic_file *af, tw_error *err);

/* Closes and removes the temporary and frees the paths; safe on a zeroed or committed af. */
void tw_atomic_abort(tw_atomic_file *af);

#endif
