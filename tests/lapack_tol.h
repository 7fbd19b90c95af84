/* lapack_tol.h — how far values computed through LAPACK may move between CPUs and BLAS kernels.
 *
 * The connection coefficients Λ are the solution of an n×n system A x = b (LU with partial
 * pivoting, precompute/tensor/connection.c).  OpenBLAS picks its dgetrf/dgetrs kernels by CPU
 * (OPENBLAS_CORETYPE: FMA or not, block sizes, summation order), so the last bits of x depend on
 * the machine; a golden file made on one CPU can only be matched to a bound on the forward
 * error, never bit for bit.  The bound used here, relative to max|x|:
 *
 *     tol = 2 · 4 · √n · u / rcond
 *
 *   - u = 2^-53 (unit roundoff); √n · u is the backward error of LU with partial pivoting
 *     under the usual model of independent roundings in its n-term dot products (Higham,
 *     "Accuracy and Stability of Numerical Algorithms", 2nd ed., §2.8 and §9.3), taking the
 *     pivot growth factor as O(1), as it is in practice for partial pivoting (§9.4);
 *   - 1/rcond is dgecon's estimate of κ₁(A); the estimate is a lower bound, in practice within
 *     a factor 3 of κ₁ (Higham §15.3), hence the 4;
 *   - the factor 2 covers two machines each within the bound of the exact answer.
 *
 * Measured on the systems of db2 / coif2 / db20 (n = 12 / 176 / 2262, rcond ≈ 1.6e-2 / 7.5e-3 /
 * 1.5e-3): the bound is 2e-13 / 1.6e-12 / 2.8e-11 relative; OpenBLAS's Zen (Haswell) and
 * Prescott kernels give tables that differ by 8e-17 / 3e-16 / 1.8e-15 relative to max|Λ|, so
 * the bound is loose but derived, and a change of the computed quantity (a wrong offset, a
 * dropped term) is orders above it. */
#ifndef TW_TESTS_LAPACK_TOL_H
#define TW_TESTS_LAPACK_TOL_H

#include <float.h>
#include <math.h>
#include <stddef.h>

/* Returns the relative forward-error bound above for a system of n unknowns whose
 * reciprocal condition estimate is rcond (> 0). */
static inline double th_lapack_tolerance(size_t n, double rcond)
{
    const double u = DBL_EPSILON / 2;
    return 2.0 * 4.0 * sqrt((double)n) * u / rcond;
}

#endif
