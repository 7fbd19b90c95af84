/* status_internal.h — how the inverse solvers report a failed step as what it is: a LAPACKE
 * status with its routine and info, and a non-finite column of M named by its coefficient
 * and observation, a non-finite observation named by its row. */
#ifndef TW_SOLVER_REFINE_STATUS_INTERNAL_H
#define TW_SOLVER_REFINE_STATUS_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "triwave/common.h"

/* Returns TW_OK when info is 0.  Otherwise sets err ("WHO: LAPACK ROUTINE ...") and returns
 *   TW_ERR_OUT_OF_MEMORY  for LAPACKE's workspace/transpose allocation failures,
 *   TW_ERR_NUMERICAL      for info > 0 (the routine's own failure, described by `fails`,
 *                         e.g. "the SVD did not converge") and for info < 0 (an argument
 *                         refused: LAPACKE's NaN check or a bug), with info in the message.
 * who and routine are short names ("refine", "dgelsd"); fails may be NULL. */
tw_result tw_lapack_status(tw_error *err, const char *who, const char *routine, int info,
                           const char *fails);

/* Returns TW_OK when the n columns of M (m entries each, column a at cols + a·m, light index
 * idx[a], or a when idx is NULL) are finite; otherwise TW_ERR_NUMERICAL naming the first
 * non-finite entry's light index and observation ("WHO: column of light coefficient I is
 * not finite at observation X (value)": a tensor or scene value that is NaN or Inf). */
tw_result tw_columns_finite(tw_error *err, const char *who, const double *cols, size_t m,
                            size_t n, const uint32_t *idx);

/* Returns TW_OK when the count RGB observations (rgb[3·x + c]) are finite; otherwise
 * TW_ERR_INVALID_ARGUMENT naming the first bad one ("WHO: observation X's green value is not
 * finite (nan)"). */
tw_result tw_observations_finite(tw_error *err, const char *who, const double *rgb,
                                 size_t count);

#endif
