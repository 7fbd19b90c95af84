#!/usr/bin/python3
"""gen_pywt_reference.py — writes the PyWavelets reference data the C tests compare against.

Run with Debian's interpreter from the repository root:  /usr/bin/python3 scripts/gen_pywt_reference.py
Needs numpy and pywt (python3-numpy, python3-pywt).  Output, all under tests/data/pywt/:
  filters.txt      one line per built-in family: NAME N VANISHING_PSI rec_lo[0..N) rec_hi[0..N)
                   as pywt.Wavelet(NAME) reports them (repr digits, round-trip exact).
  index.txt        one line per transform case:  KIND FAMILY L D FILE
                   KIND dwt1 / idwt1: 1D signal of 2^L samples, depth D;
                   KIND dwt2 / idwt2: 2^L x 2^L array, full depth (D = L).
  compaction.txt   for twgen compaction's built-in test image at L = 6 (the same formula as
                   tw_compaction_test_image): FAMILY NEED_99 NEED_99.9 NEED_99.99 ERR_1% ERR_5%
                   from pywt's coefficients (errors by Parseval from the dropped energy).
  *.f64            raw little-endian float64: the input, then pywt's output, same length.
                   dwt1:  concatenate(wavedec(x, w, 'periodization', level=D))
                   idwt1: waverec(split of c in that layout, w, 'periodization')
                   dwt2:  coeffs_to_array(wavedec2(x, w, 'periodization', level=L))[0]
                   idwt2: waverec2(array_to_coeffs(c, slices), w, 'periodization')
Inputs are seeded numpy draws stored in the files, so the C side needs no RNG of numpy's.
The script also verifies that rec_lo equals the checked-in text digits to 1e-14 and that every
transform it writes is orthonormal (it stops with an error if pywt's is not)."""
import math
import os
import sys
import warnings

import numpy as np
import pywt

warnings.simplefilter("ignore")  # pywt warns when the level exceeds dwt_max_level; we want it
OUT = "tests/data/pywt"
DIGITS = "tests/data/pywt_filters/scaling_filters_db_sym_coif.txt"
BUILTIN = ["haar"] + ["db%d" % i for i in range(1, 21)] + ["sym%d" % i for i in range(2, 21)] \
    + ["coif%d" % i for i in range(1, 6)]


def text_digits():
    """Returns {name: rec_lo} from the checked-in PyWavelets source digits (coif scaled by √2)."""
    out = {}
    for line in open(DIGITS):
        if line.startswith("#") or not line.strip():
            continue
        p = line.split()
        c = np.array([float(v) for v in p[2:]])
        assert len(c) == int(p[1]), p[0]
        if p[0].startswith("coif"):
            c = c * math.sqrt(2.0)
        out[p[0]] = c
    out["haar"] = out["db1"]
    return out


def write_filters():
    digits = text_digits()
    with open(os.path.join(OUT, "filters.txt"), "w") as f:
        f.write("# NAME N VANISHING_PSI rec_lo[0..N) rec_hi[0..N)  (pywt %s)\n" % pywt.__version__)
        for name in BUILTIN:
            w = pywt.Wavelet(name)
            lo, hi = np.array(w.rec_lo), np.array(w.rec_hi)
            d = np.max(np.abs(lo - digits[name]))
            if d > 1e-14:
                sys.exit("%s: pywt rec_lo differs from the text digits by %g" % (name, d))
            f.write("%s %d %d %s %s\n" % (name, len(lo), w.vanishing_moments_psi,
                                          " ".join(repr(float(v)) for v in lo),
                                          " ".join(repr(float(v)) for v in hi)))


WORST = {"orth": 0.0, "what": ""}


def check_orthonormal(matrix, what):
    e = np.max(np.abs(matrix @ matrix.T - np.eye(matrix.shape[0])))
    if e > 1e-10:
        sys.exit("%s: pywt's transform is not orthonormal (max |M M^T - I| = %g)" % (what, e))
    if e > WORST["orth"]:
        WORST["orth"], WORST["what"] = e, what
    return e


def dwt1(x, w, d):
    return np.concatenate(pywt.wavedec(x, w, mode="periodization", level=d)) if d > 0 else x.copy()


def idwt1(c, w, L, d):
    if d == 0:
        return c.copy()
    parts, pos, m = [], 0, 2 ** (L - d)
    parts.append(c[0:m]); pos = m
    for k in range(d):
        parts.append(c[pos:pos + m]); pos += m; m *= 2
    return pywt.waverec(parts, w, mode="periodization")


def dwt2(x, w, L):
    arr, _ = pywt.coeffs_to_array(pywt.wavedec2(x, w, mode="periodization", level=L))
    return arr


def idwt2(c, w, L):
    n = 2 ** L
    _, slices = pywt.coeffs_to_array(pywt.wavedec2(np.zeros((n, n)), w, mode="periodization",
                                                  level=L))
    coeffs = pywt.array_to_coeffs(c, slices, output_format="wavedec2")
    return pywt.waverec2(coeffs, w, mode="periodization")


def compaction_image(L):
    """The built-in test image of precompute/cli/compaction_cmd.c, at pixel centres."""
    n = 2 ** L
    v, u = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n, indexing="ij")
    pi = 3.14159265358979323846
    x = 0.5 + 0.3 * np.sin(2 * pi * u) * np.cos(2 * pi * v) + 0.15 * np.sin(4 * pi * (u + v)) \
        + 0.2 * np.exp(-((u - 0.3) ** 2 + (v - 0.7) ** 2) / 0.01)
    du, dv = u - 0.62, v - 0.38
    x = x + 0.1 * (du * du + dv * dv < 0.15 * 0.15)
    x = x + 0.1 * (np.abs(v - 0.85 - 0.04 * np.sin(2 * pi * u)) < 0.004)
    x = x - 0.1 * ((u > 0.15) & (u < 0.25) & (v > 0.15) & (v < 0.25))
    return x


def write_compaction(L=6):
    img = compaction_image(L)
    n = img.size
    with open(os.path.join(OUT, "compaction.txt"), "w") as f:
        f.write("# FAMILY NEED_99 NEED_99.9 NEED_99.99 ERR_TOP_1PCT ERR_TOP_5PCT  (L = %d)\n" % L)
        for fam in ["haar", "db2", "db4", "sym4", "coif1", "coif2", "coif3", "coif5"]:
            c = dwt2(img * 2.0 ** -L, pywt.Wavelet(fam), L).ravel()
            sq = np.sort(c[1:] ** 2)[::-1]
            total = sq.sum()
            cum = np.cumsum(sq)
            need = [int(np.searchsorted(cum, p * total) + 1) for p in (0.99, 0.999, 0.9999)]
            errs = []
            for p in (0.01, 0.05):
                keep = int(math.ceil(p * n)) - 1
                errs.append(math.sqrt(sq[keep:].sum() / total))
            f.write("%s %d %d %d %.12g %.12g\n" % (fam, need[0], need[1], need[2], errs[0],
                                                    errs[1]))


def main():
    os.makedirs(OUT, exist_ok=True)
    write_filters()
    write_compaction()
    rng = np.random.RandomState(20261212)
    index = []

    def emit(kind, fam, L, d, x, y):
        fn = "%s_%s_L%d_d%d.f64" % (kind, fam, L, d)
        np.concatenate([x.ravel(), y.ravel()]).astype("<f8").tofile(os.path.join(OUT, fn))
        index.append("%s %s %d %d %s" % (kind, fam, L, d, fn))

    # 1D: every depth for short signals (levels shorter than the filter), deeper for long ones.
    fams1 = ["haar", "db2", "db4", "sym4", "sym8", "coif1", "coif2", "coif5", "db20"]
    for fam in fams1:
        w = pywt.Wavelet(fam)
        for L in range(1, 9):
            n = 2 ** L
            if L <= 4:  # the full matrix: orthonormality of pywt at every depth
                for d in range(1, L + 1):
                    M = np.array([dwt1(np.eye(n)[i], w, d) for i in range(n)]).T
                    check_orthonormal(M, "%s n=%d depth %d" % (fam, n, d))
            depths = range(1, L + 1) if L <= 4 else [1, L // 2, L]
            for d in depths:
                x = rng.standard_normal(n)
                emit("dwt1", fam, L, d, x, dwt1(x, w, d))
            c = rng.standard_normal(n)
            emit("idwt1", fam, L, L, c, idwt1(c, w, L, L))
    # 2D: L = 1..5 for every family, 6 for db2 and db4, 7 for haar and coif2.
    fams2 = {"haar": 7, "db2": 6, "db4": 6, "sym4": 5, "sym8": 5, "coif1": 5, "coif2": 7,
             "coif5": 5, "db20": 5}
    for fam, top in fams2.items():
        w = pywt.Wavelet(fam)
        for L in range(1, top + 1):
            n = 2 ** L
            if L <= 3:
                M = np.array([dwt2(np.eye(n * n)[i].reshape(n, n), w, L).ravel()
                              for i in range(n * n)]).T
                check_orthonormal(M, "%s 2D L=%d" % (fam, L))
            x = rng.standard_normal((n, n))
            emit("dwt2", fam, L, L, x, dwt2(x, w, L))
            if L <= 4:
                c = rng.standard_normal((n, n))
                emit("idwt2", fam, L, L, c, idwt2(c, w, L))
    with open(os.path.join(OUT, "index.txt"), "w") as f:
        f.write("# KIND FAMILY L D FILE  (written by scripts/gen_pywt_reference.py, pywt %s,"
                " numpy %s)\n" % (pywt.__version__, np.__version__))
        f.write("\n".join(index) + "\n")
    print("%d cases; pywt transform matrices orthonormal, worst max |M M^T - I| = %.3g (%s)"
          % (len(index), WORST["orth"], WORST["what"]))


if __name__ == "__main__":
    main()
