/* test_fine_kernels.c — the row sums of the finest-level column product
 * (solver/refine/fine_kernels.c), on seeded rows of every length the product meets (N = 2^L,
 * L ≤ 7) and a few odd ones, term counts 0 to 200, 1 to 9 shared outputs:
 *   - against an independent extended-precision sum (long double, terms in any order): within
 *     the bound of recursive summation, (nt + 1)·(u + u_ext)·Σ_t |term| — every kernel, fused
 *     or not, is within nt·u·Σ|term| of the exact sum, the reference within nt·u_ext·Σ|term|;
 *   - the order: the portable kernel must equal, bit for bit, the plain loop acc += s·x in term
 *     order (the order the product's passes always used), and the AVX2 kernel (when this CPU
 *     and TW_KERNELS pick it) the same loop with each step one fma();
 *   - the shared-row products equal the single-output kernel bit for bit.
 * Under TW_KERNELS=portable (make check-portable) the dispatched kernel must be the portable
 * one. */
#include "tests/harness.h"

#include <float.h>
#include <math.h>
#include <string.h>

#include "solver/refine/fine_kernels_internal.h"

enum { FK_MAXN = 160, FK_MAXT = 200, FK_MAXO = 9 };

/* Fills x with n values in [-1, 1), every ~7th exactly zero (the product's rows have zeros). */
static void fk_fill(uint64_t *st, double *x, size_t n)
{
    for (size_t i = 0; i < n; i++)
        x[i] = th_rand_u64(st) % 7 == 0 ? 0.0 : 2.0 * th_rand_unit(st) - 1.0;
}

int main(void)
{
    uint64_t st = th_seed();
    static const size_t lens[] = {1, 2, 3, 4, 5, 8, 13, 16, 17, 31, 32, 64, 100, 128};
    static const size_t terms[] = {0, 1, 2, 7, 13, 64, 157, 200};
    const char *env = getenv("TW_KERNELS");
    int portable_env = env && strcmp(env, "portable") == 0;
    int fused = strcmp(tw_fine_kernel(), "avx2") == 0;
    printf("dispatched kernel: %s\n", tw_fine_kernel());
    if (portable_env)
        CHECK(!fused, "TW_KERNELS=portable but the dispatched kernel is %s", tw_fine_kernel());

    double *rows = malloc((size_t)(FK_MAXO + 1) * FK_MAXT * FK_MAXN * sizeof *rows);
    double *s = malloc(FK_MAXT * sizeof *s), *out = malloc(FK_MAXN * sizeof *out);
    double *outs = malloc((size_t)FK_MAXO * FK_MAXN * sizeof *outs);
    const double **xa = malloc(FK_MAXT * sizeof *xa);
    const double **xb = malloc((size_t)FK_MAXO * FK_MAXT * sizeof *xb);
    double **po = malloc(FK_MAXO * sizeof *po);
    if (!rows || !s || !out || !outs || !xa || !xb || !po) return 1;
    const double u = DBL_EPSILON / 2, uext = LDBL_EPSILON / 2;
    double worst = 0.0; /* largest |error| / bound met */
    for (size_t li = 0; li < sizeof lens / sizeof *lens; li++)
        for (size_t ti = 0; ti < sizeof terms / sizeof *terms; ti++) {
            size_t n = lens[li], nt = terms[ti];
            fk_fill(&st, rows, (size_t)(FK_MAXO + 1) * nt * n + 1);
            fk_fill(&st, s, nt);
            for (size_t t = 0; t < nt; t++) xa[t] = rows + t * n;
            for (int kern = TW_FINE_AUTO; kern <= TW_FINE_PORTABLE; kern++) {
                int fuse = kern == TW_FINE_AUTO && fused;
                /* scaled rows */
                tw_fine_sum_scaled(kern, n, nt, s, xa, out);
                int order_ok = 1;
                for (size_t c = 0; c < n; c++) {
                    double acc = 0.0, sabs = 0.0;
                    long double ref = 0.0L;
                    for (size_t t = 0; t < nt; t++) {
                        acc = fuse ? fma(s[t], xa[t][c], acc) : acc + s[t] * xa[t][c];
                        ref += (long double)s[t] * (long double)xa[t][c];
                        sabs += fabs(s[t] * xa[t][c]);
                    }
                    order_ok &= memcmp(&acc, &out[c], sizeof acc) == 0;
                    double bound = (double)(nt + 1) * (u + uext) * sabs;
                    double e = fabs((double)((long double)out[c] - ref));
                    CHECK(e <= bound, "scaled n %zu nt %zu c %zu kernel %d: error %.3g above %.3g",
                          n, nt, c, kern, e, bound);
                    if (bound > 0.0) worst = fmax(worst, e / bound);
                }
                CHECK(order_ok, "scaled n %zu nt %zu kernel %d: not the %s sum in term order", n,
                      nt, kern, fuse ? "fused" : "plain");
                /* products, single and shared */
                for (size_t no = 1; no <= FK_MAXO; no += 4) {
                    for (size_t o = 0; o < no; o++) {
                        for (size_t t = 0; t < nt; t++)
                            xb[o * nt + t] = rows + ((o + 1) * nt + t) * n;
                        po[o] = outs + o * n;
                    }
                    tw_fine_sum_products_shared(kern, n, nt, no, xa, xb, po);
                    int same = 1;
                    order_ok = 1;
                    for (size_t o = 0; o < no; o++) {
                        tw_fine_sum_products(kern, n, nt, xa, xb + o * nt, out);
                        same &= memcmp(out, po[o], n * sizeof *out) == 0;
                        for (size_t c = 0; c < n; c++) {
                            double acc = 0.0, sabs = 0.0;
                            long double ref = 0.0L;
                            for (size_t t = 0; t < nt; t++) {
                                double p = xa[t][c], q = xb[o * nt + t][c];
                                acc = fuse ? fma(p, q, acc) : acc + p * q;
                                ref += (long double)p * (long double)q;
                                sabs += fabs(p * q);
                            }
                            order_ok &= memcmp(&acc, &out[c], sizeof acc) == 0;
                            double bound = (double)(nt + 1) * (u + uext) * sabs;
                            double e = fabs((double)((long double)out[c] - ref));
                            CHECK(e <= bound, "products n %zu nt %zu o %zu c %zu kernel %d: "
                                  "error %.3g above %.3g", n, nt, o, c, kern, e, bound);
                            if (bound > 0.0) worst = fmax(worst, e / bound);
                        }
                    }
                    CHECK(same, "shared products n %zu nt %zu no %zu kernel %d differ from the "
                          "single-output kernel", n, nt, no, kern);
                    CHECK(order_ok, "products n %zu nt %zu kernel %d: not the %s sum in term "
                          "order", n, nt, kern, fuse ? "fused" : "plain");
                }
            }
        }
    printf("largest error / bound: %.3g\n", worst);
    free(rows), free(s), free(out), free(outs), free(xa), free(xb), free(po);
    return th_finish("test_fine_kernels");
}
