/* status.c — the inverse solvers' failure reports (status_internal.h): a LAPACKE info value
 * as the project's result with the routine named, and the finiteness of M's columns and of
 * the observations. */
#include <lapacke.h>
#include <math.h>

#include "format/common/error_internal.h"
#include "solver/refine/status_internal.h"

tw_result tw_lapack_status(tw_error *err, const char *who, const char *routine, int info,
                           const char *fails)
{
    if (info == 0) return TW_OK;
    if (info == LAPACK_WORK_MEMORY_ERROR || info == LAPACK_TRANSPOSE_MEMORY_ERROR)
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "%s: LAPACK %s: out of memory for its "
                            "workspace (info %d)", who, routine, info);
    if (info > 0)
        return tw_error_set(err, TW_ERR_NUMERICAL, "%s: LAPACK %s failed: %s (info %d)", who,
                            routine, fails ? fails : "see the routine's documentation", info);
    return tw_error_set(err, TW_ERR_NUMERICAL, "%s: LAPACK %s refused its argument %d (info "
                        "%d: a non-finite value or an invalid size)", who, routine, -info, info);
}

tw_result tw_columns_finite(tw_error *err, const char *who, const double *cols, size_t m,
                            size_t n, const uint32_t *idx)
{
    for (size_t a = 0; a < n; a++)
        for (size_t x = 0; x < m; x++)
            if (!isfinite(cols[a * m + x]))
                return tw_error_set(err, TW_ERR_NUMERICAL, "%s: the column of light coefficient "
                                    "%u is not finite at observation %zu (%g)", who,
                                    idx ? idx[a] : (unsigned)a, x, cols[a * m + x]);
    return TW_OK;
}

tw_result tw_observations_finite(tw_error *err, const char *who, const double *rgb,
                                 size_t count)
{
    static const char *const channel[3] = {"red", "green", "blue"};
    for (size_t e = 0; e < 3 * count; e++)
        if (!isfinite(rgb[e]))
            return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "%s: observation %zu's %s value "
                                "is not finite (%g)", who, e / 3, channel[e % 3], rgb[e]);
    return TW_OK;
}
