/* error_internal.h — helpers for filling tw_error; private to the triwave tree. */
#ifndef TW_ERROR_INTERNAL_H
#define TW_ERROR_INTERNAL_H

#include "triwave/common.h"

/* Fills *err (if non-NULL) with code and a printf-formatted message; returns code, so a
 * caller can write `return tw_error_set(err, TW_ERR_CORRUPT, "...", ...);`. */
tw_result tw_error_set(tw_error *err, tw_result code, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

/* Clears *err (if non-NULL) to TW_OK with an empty message. */
void tw_error_clear(tw_error *err);

#endif
