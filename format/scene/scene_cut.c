/* scene_cut.c — the keep order of scene rows (triwave/scene.h, tw_scene_cut_row): a row's
 * n entries of largest |value|, ties to the lower index, found by selecting the n-th
 * magnitude (quickselect) rather than sorting, and written in index order.  The solver's
 * budgets and the head blocks of scene files use it. */
#include <math.h>
#include <string.h>

#include "triwave/scene.h"

/* Returns the value of rank k (0 = largest) of the m >= 1 magnitudes in a, reordering a:
 * quickselect with a median-of-three pivot and a three-way partition (equal values, which
 * ties produce, end a round at once). */
static float csr_select_desc(float *a, size_t m, size_t k)
{
    size_t lo = 0, hi = m;
    for (;;) {
        if (hi - lo == 1) return a[lo];
        float x = a[lo], y = a[lo + (hi - lo) / 2], z = a[hi - 1];
        float p = x < y ? (y < z ? y : (x < z ? z : x)) : (x < z ? x : (y < z ? z : y));
        size_t lt = lo, i = lo, gt = hi; /* [lo,lt) > p, [lt,i) = p, [gt,hi) < p */
        while (i < gt) {
            float t = a[i];
            if (t > p) a[i++] = a[lt], a[lt++] = t;
            else if (t < p) a[i] = a[--gt], a[gt] = t;
            else i++;
        }
        if (k < lt) hi = lt;
        else if (k >= gt) lo = gt;
        else return p;
    }
}

/* Cuts one row to its n first entries in the keep order; see header. */
size_t tw_scene_cut_row(const uint32_t *idx, const float *val, size_t m, size_t n, float *scratch,
                      uint32_t *out_idx, float *out_val)
{
    if (!n || m <= n) {
        if (m) { /* an empty row may come with NULL arrays */
            memcpy(out_idx, idx, m * sizeof *idx);
            memcpy(out_val, val, m * sizeof *val);
        }
        return m;
    }
    for (size_t e = 0; e < m; e++) scratch[e] = fabsf(val[e]);
    float th = csr_select_desc(scratch, m, n - 1);
    size_t above = 0, o = 0;
    for (size_t e = 0; e < m; e++) above += fabsf(val[e]) > th;
    size_t ties = n - above; /* >= 1: th itself has rank n-1 */
    for (size_t e = 0; e < m; e++) {
        float a = fabsf(val[e]);
        if (a > th || (a == th && ties)) {
            ties -= a == th;
            out_idx[o] = idx[e];
            out_val[o++] = val[e];
        }
    }
    return o;
}

