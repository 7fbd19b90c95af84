/* gradient.c — the differentiable-renderer baseline (Adam on the light's texels from a
 * uniform start, clamped at 0).  Not built yet: the dispatch of tw_refine_run reaches this
 * stub, which refuses the method by name. */
#include "format/common/error_internal.h"
#include "solver/refine/methods_internal.h"

tw_result tw_refine_gradient(tw_colsrc *cs, const tw_refine_opts *opts, tw_refine_result *res,
                             tw_error *err)
{
    (void)cs, (void)opts, (void)res;
    return tw_error_set(err, TW_ERR_UNSUPPORTED, "refine: method 'gradient' is not built");
}
