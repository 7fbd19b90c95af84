/* tensor_batch.c — tw_tensor_foreach_batch: the entries of tw_tensor_foreach delivered in
 * batches through a caller-owned workspace, for callers (language bindings) for which one
 * call per entry costs more than the entry itself.  Built on tw_tensor_foreach only: the
 * entry callback fills the workspace and hands it over whenever it is full, and once more at
 * the end. */
#include "format/common/error_internal.h"
#include "triwave/tensor.h"

/* The state of one batched iteration. */
typedef struct tw_tb_state {
    uint32_t *idx;            /* 3·cap face indices (caller's) */
    double *value;            /* cap values (caller's) */
    size_t cap;               /* workspace capacity in entries */
    size_t n;                 /* entries in the workspace now */
    tw_tensor_batch_fn fn;    /* the caller's batch callback */
    void *user;               /* its argument */
    int stopped;              /* 1: the batch callback asked to stop */
} tw_tb_state;

/* Hands the n buffered entries to the caller; returns nonzero (and records it) when the
 * caller asks to stop. */
static int tw_tb_flush(tw_tb_state *st)
{
    if (st->n == 0) return 0;
    size_t n = st->n;
    st->n = 0;
    if (st->fn(st->user, n)) st->stopped = 1;
    return st->stopped;
}

/* tw_tensor_visit_fn: appends one entry, flushing when the workspace is full. */
static int tw_tb_visit(void *user, uint32_t i, uint32_t j, uint32_t k, double value)
{
    tw_tb_state *st = user;
    uint32_t *x = st->idx + 3 * st->n;
    x[0] = i, x[1] = j, x[2] = k;
    st->value[st->n++] = value;
    return st->n == st->cap ? tw_tb_flush(st) : 0;
}

/* Visits tw_tensor_foreach's entries in batches; see tensor.h. */
tw_result tw_tensor_foreach_batch(tw_tensor *t, const tw_tensor_select *sel, int mode,
                                  uint32_t *idx, double *value, size_t cap,
                                  tw_tensor_batch_fn fn, void *user, tw_error *err)
{
    if (!t || !fn || !idx || !value || cap == 0)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "tw_tensor_foreach_batch: %s",
                            !t ? "NULL tensor" : !fn ? "NULL callback"
                            : cap == 0 ? "workspace capacity 0" : "NULL workspace");
    tw_tb_state st = {.idx = idx, .value = value, .cap = cap, .fn = fn, .user = user};
    tw_result rc = tw_tensor_foreach(t, sel, mode, tw_tb_visit, &st, err);
    if (rc == TW_OK && tw_tb_flush(&st)) rc = TW_STOPPED;
    if (rc == TW_STOPPED && st.stopped)
        return tw_error_set(err, TW_STOPPED, "iteration stopped by the batch callback");
    return rc;
}
