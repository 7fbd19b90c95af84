/* result.c — the result-type names, version queries and tw_error helpers. */
#include <stdarg.h>
#include <stdio.h>

#include "format/common/error_internal.h"

/* Returns a static name for r; unknown values get "unknown result". */
const char *tw_result_string(tw_result r)
{
    switch (r) {
    case TW_OK: return "ok";
    case TW_ERR_INVALID_ARGUMENT: return "invalid argument";
    case TW_ERR_OUT_OF_MEMORY: return "out of memory";
    case TW_ERR_IO: return "input/output error";
    case TW_ERR_CORRUPT: return "corrupt file";
    case TW_ERR_UNSUPPORTED: return "unsupported";
    case TW_ERR_NOT_FOUND: return "not found";
    case TW_ERR_NUMERICAL: return "numerical failure";
    case TW_ERR_RANGE: return "out of range";
    case TW_ERR_INTERNAL: return "internal error";
    case TW_STOPPED: return "stopped by a callback";
    default: return "unknown result";
    }
}

/* Returns TW_VERSION_NUMBER of the library as built. */
unsigned tw_version_number(void) { return TW_VERSION_NUMBER; }

/* Returns TW_VERSION_STRING of the library as built. */
const char *tw_version_string(void) { return TW_VERSION_STRING; }

/* Fills *err with code and the formatted message; returns code. */
tw_result tw_error_set(tw_error *err, tw_result code, const char *fmt, ...)
{
    if (err) {
        va_list ap;
        err->code = code;
        va_start(ap, fmt);
        vsnprintf(err->message, sizeof err->message, fmt, ap);
        va_end(ap);
    }
    return code;
}

/* Resets *err to TW_OK with an empty message. */
void tw_error_clear(tw_error *err)
{
    if (err) {
        err->code = TW_OK;
        err->message[0] = '\0';
    }
}
