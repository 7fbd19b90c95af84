#!/usr/bin/python3
"""gen_golden_tensor.py — reference entries of the Haar L=2 triple-product tensor, computed
with PyWavelets independently of the C code, for tests/test_tensor_io.c.

Basis function b (face index, docs/CONVENTIONS.md) = inverse periodized 2D DWT of the unit vector at
b in pywt.coeffs_to_array layout; its finest scaling coefficients c_b give, for Haar, the
piecewise-constant function 2^L c_b[p] on pixel p, so C_ijk = 2^L Σ_p c_i[p] c_j[p] c_k[p].
Writes tests/data/golden/haar_L2.txt: every (i, j, k) of the full tensor with |C| > 1e-12,
as 'i j k value' (%.17g)."""
import numpy as np
import pywt

L = 2
N = 1 << L
template = pywt.wavedec2(np.zeros((N, N)), "haar", mode="periodization", level=L)
arr, slices = pywt.coeffs_to_array(template)
basis = []
for b in range(N * N):
    a = np.zeros(N * N)
    a[b] = 1.0
    coeffs = pywt.array_to_coeffs(a.reshape(N, N), slices, output_format="wavedec2")
    basis.append(pywt.waverec2(coeffs, "haar", mode="periodization").reshape(-1))
with open("tests/data/golden/haar_L2.txt", "w") as f:
    f.write("# Haar L=2 C_ijk = 2^L sum_p c_i c_j c_k from PyWavelets %s "
            "(scripts/gen_golden_tensor.py)\n" % pywt.__version__)
    for i in range(N * N):
        for j in range(N * N):
            for k in range(N * N):
                v = (1 << L) * float(np.sum(basis[i] * basis[j] * basis[k]))
                if abs(v) > 1e-12:
                    f.write("%d %d %d %.17g\n" % (i, j, k, v))
