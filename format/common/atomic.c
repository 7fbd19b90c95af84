/* atomic.c — temporary-file-and-rename output (see atomic_internal.h for the invariants). */
#include <errno.h>
#include <fcntl.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "format/common/atomic_internal.h"
#include "format/common/error_internal.h"

static atomic_uint tw_atomic_counter;

/* Returns a malloc'd copy of s, or NULL. */
static char *tw_strdup(const char *s)
{
    size_t n = strlen(s) + 1;
    char *p = malloc(n);
    if (p) memcpy(p, s, n);
    return p;
}

/* Opens a temporary beside path; see header. */
tw_result tw_atomic_open(tw_atomic_file *af, const char *path, tw_error *err)
{
    memset(af, 0, sizeof *af);
    if (!path || !*path) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "empty output path");
    size_t n = strlen(path) + 64;
    af->final = tw_strdup(path);
    af->temp = malloc(n);
    if (!af->final || !af->temp) {
        tw_atomic_abort(af);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "out of memory opening %s", path);
    }
    snprintf(af->temp, n, "%s.tmp.%ld.%u", path, (long)getpid(),
             atomic_fetch_add(&tw_atomic_counter, 1u));
    int fd = open(af->temp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd < 0 || !(af->fp = fdopen(fd, "wb"))) {
        int e = errno;
        if (fd >= 0) close(fd);
        tw_error_set(err, TW_ERR_IO, "cannot create %s: %s", af->temp, strerror(e));
        unlink(af->temp);
        free(af->final);
        free(af->temp);
        memset(af, 0, sizeof *af);
        return TW_ERR_IO;
    }
    return TW_OK;
}

/* fsyncs the directory holding path (best effort: some file systems refuse). */
static void tw_fsync_dir(const char *path)
{
    char *dir = tw_strdup(path);
    if (!dir) return;
    char *slash = strrchr(dir, '/');
    if (slash == dir) slash[1] = '\0';
    else if (slash) *slash = '\0';
    else strcpy(dir, ".");
    int fd = open(dir, O_RDONLY | O_CLOEXEC);
    if (fd >= 0) {
        (void)fsync(fd);
        close(fd);
    }
    free(dir);
}

/* Commits the temporary under the final name; see header. */
tw_result tw_atomic_commit(tw_atomic_file *af, tw_error *err)
{
    if (!af->fp) return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "no open output file");
    int bad = fflush(af->fp) != 0 || ferror(af->fp);
    int e = errno;
    if (!bad && fsync(fileno(af->fp)) != 0) { bad = 1; e = errno; }
    if (fclose(af->fp) != 0 && !bad) { bad = 1; e = errno; }
    af->fp = NULL;
    if (!bad && rename(af->temp, af->final) != 0) { bad = 1; e = errno; }
    if (bad) {
        tw_error_set(err, TW_ERR_IO, "cannot write %s: %s", af->final, strerror(e));
        tw_atomic_abort(af);
        return TW_ERR_IO;
    }
    tw_fsync_dir(af->final);
    free(af->final);
    free(af->temp);
    memset(af, 0, sizeof *af);
    return TW_OK;
}

/* Removes the temporary; see header. */
void tw_atomic_abort(tw_atomic_file *af)
{
    if (!af) return;
    if (af->fp) fclose(af->fp);
    if (af->temp) unlink(af->temp);
    free(af->final);
    free(af->temp);
    memset(af, 0, sizeof *af);
}
