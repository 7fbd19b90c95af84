"""Tensor values against independent references: the Haar golden tensor against the
PyWavelets digits it was generated from (tests/data/golden/haar_L2.txt), and every tensor
against the C tool's `twinfo --dump` (all permutations, canonical, level/type selections,
--dump-raw for stored blocks) for the golden file and for db2/coif2 materialized,
coif2 separable and a haar,coif2,db2 mix made by build/twgen here.

The comparisons are exact: entries() and twinfo --dump both deliver tw_tensor_foreach's
doubles (%.17g round-trips), get() returns the stored double (or the one rounded product of
two stored factors for separable files, the same product foreach forms), and the golden
digits were written with 17 significant digits."""

import json
import os
import unittest

import numpy as np

from twtest import GOLDEN, as_rows, dump, generated, sort_rows, tool, triwave

HAAR = os.path.join(GOLDEN, "haar_L2.tw")


def tensors():
    """(name, path) of every tensor compared with twinfo."""
    return [
        ("haar golden", HAAR),
        ("db2 materialized", generated("db2m", "--family", "db2", "--levels", 3, "--eps",
                                       "1e-7", "--materialize")),
        ("coif2 materialized", generated("coif2m", "--family", "coif2", "--levels", 3,
                                         "--eps", "1e-7", "--materialize")),
        ("coif2 separable", generated("coif2s", "--family", "coif2", "--levels", 3, "--eps",
                                      "1e-7")),
        ("haar,coif2,db2 separable", generated("mix", "--family", "haar,coif2,db2",
                                               "--levels", 3, "--eps", "1e-7")),
        ("db2 float32 materialized", generated("db2m32", "--family", "db2", "--levels", 2,
                                               "--eps", "1e-7", "--materialize",
                                               "--precision", "f32")),
    ]


class TestAgainstPyWavelets(unittest.TestCase):
    def test_haar_golden_digits(self):
        ref = np.loadtxt(os.path.join(GOLDEN, "haar_L2.txt"), comments="#")
        with triwave.open(HAAR) as t:
            got = as_rows(t.entries(merge=True))
        self.assertEqual(len(got), len(ref))
        np.testing.assert_array_equal(sort_rows(got), sort_rows(ref))


class TestAgainstTwinfo(unittest.TestCase):
    def test_all_permutations(self):
        for name, path in tensors():
            with self.subTest(name), triwave.open(path) as t:
                ref = dump(path)
                merged = as_rows(t.entries(merge=True))
                np.testing.assert_array_equal(merged, ref)  # same order too
                blocks = t.entries()
                self.assertEqual(sum(len(b.value) for b in blocks), len(ref))
                np.testing.assert_array_equal(
                    sort_rows(np.concatenate([as_rows(b) for b in blocks])), sort_rows(ref))

    def test_canonical(self):
        for name, path in tensors():
            with self.subTest(name), triwave.open(path) as t:
                np.testing.assert_array_equal(as_rows(t.entries(canonical=True, merge=True)),
                                              dump(path, "--canonical"))

    def test_selections(self):
        cases = [(1, None, ["--level", "1"]), ((0, 1), "aa,dd", ["--level", "0:1", "--type",
                                                                 "aa,dd"]),
                 (None, ["ad"], ["--type", "ad"])]
        for name, path in tensors():
            for level, types, args in cases:
                with self.subTest(name, level=level, types=types), triwave.open(path) as t:
                    got = as_rows(t.entries(level=level, types=types, merge=True))
                    ref = dump(path, *args)
                    self.assertGreater(len(ref), 0)
                    np.testing.assert_array_equal(got, ref)

    def test_blocks_are_2d_blocks(self):
        """Every EntryBlock's entries lie in the 2D block its key names (decoded with the
        library's tw_basis2_decode, independently of the module's NumPy decoding)."""
        lib = triwave.lib()
        import ctypes
        for name, path in tensors()[:2] + tensors()[3:4]:
            with self.subTest(name), triwave.open(path) as t:
                L = t.levels
                seen = set()
                for b in t.entries():
                    key = (b.types, b.levels)
                    self.assertNotIn(key, seen)
                    seen.add(key)
                    for s, arr in enumerate((b.i, b.j, b.k)):
                        for x in np.unique(arr):
                            lv, ty = ctypes.c_uint(), ctypes.c_uint()
                            tv, tu = ctypes.c_uint64(), ctypes.c_uint64()
                            self.assertEqual(lib.tw_basis2_decode(
                                L, int(x), ctypes.byref(lv), ctypes.byref(ty),
                                ctypes.byref(tv), ctypes.byref(tu)), 0)
                            self.assertEqual((lv.value, ("aa", "ad", "da", "dd")[ty.value]),
                                             (b.levels[s], b.types[s]))

    def test_decode_face_index_every_index(self):
        import ctypes
        lib = triwave.lib()
        for L in (1, 3, 6):
            b = np.arange(1 << (2 * L))
            lv, ty = triwave.decode_face_index(L, b)
            for x in b:
                l_, t_ = ctypes.c_uint(), ctypes.c_uint()
                tv, tu = ctypes.c_uint64(), ctypes.c_uint64()
                lib.tw_basis2_decode(L, int(x), ctypes.byref(l_), ctypes.byref(t_),
                                     ctypes.byref(tv), ctypes.byref(tu))
                self.assertEqual((lv[x], ty[x]), (l_.value, t_.value), "L %d b %d" % (L, x))

    def test_get_matches_dump(self):
        rng = np.random.default_rng(20261216)
        for name, path in tensors():
            with self.subTest(name), triwave.open(path) as t:
                ref = dump(path)
                n = t.shape[0]
                pick = rng.choice(len(ref), size=min(len(ref), 400), replace=False)
                for i, j, k, v in ref[pick]:
                    self.assertEqual(t.get(int(i), int(j), int(k)), v)
                    self.assertEqual(t[int(k), int(i), int(j)] if t.symmetry == 7 else v, v)
                lin = ref[:, :3].astype(np.int64) @ np.array([n * n, n, 1])
                stored = set(lin.tolist())
                zeros = 0
                for _ in range(300):
                    ijk = tuple(int(x) for x in rng.integers(0, n, 3))
                    if ijk[0] * n * n + ijk[1] * n + ijk[2] not in stored:
                        self.assertEqual(t.get(*ijk), 0.0)
                        zeros += 1
                self.assertGreater(zeros, 0)

    def test_stored_blocks_match_dump_raw(self):
        for name, path in tensors()[:4]:
            with self.subTest(name), triwave.open(path) as t:
                out = tool("twinfo", "--dump-raw", path).stdout.splitlines()
                rows, blocks = [], []
                for line in out:
                    if line.startswith("# block"):
                        blocks.append([])
                    else:
                        blocks[-1].append([float(x) for x in line.split()])
                self.assertEqual(len(blocks), len(t))
                for b, ref in enumerate(blocks):
                    sb = t.block(b)
                    got = np.column_stack([sb.idx.astype(np.float64), sb.value]) \
                        if len(sb.value) else np.empty((0, 4))
                    np.testing.assert_array_equal(got, np.array(ref).reshape(-1, 4))
                    rows.append(len(ref))
                self.assertEqual(sum(rows), t.prune["kept"])

    def test_metadata_matches_twinfo_json(self):
        for name, path in tensors():
            with self.subTest(name), triwave.open(path) as t:
                js = json.loads(tool("twinfo", "--json", path).stdout)
                meta = t.metadata
                self.assertEqual(set(meta), set(js["metadata"]))
                for key, want in js["metadata"].items():
                    got = meta[key]
                    if isinstance(got, np.ndarray):
                        np.testing.assert_array_equal(got, np.array(want))
                    else:
                        self.assertEqual(got, want, key)
                tj = js["tensor"]
                self.assertEqual((t.form, t.levels, t.eps, list(t.families), t.symmetry,
                                  list(t.shard)),
                                 (tj["form"], tj["levels"], tj["eps"], tj["families"],
                                  tj["symmetry"], tj["shard"]))
                self.assertEqual(t.precision, tj["precision"])
                self.assertEqual(t.prune["kept"], tj["prune"]["kept"])
                self.assertEqual(len(t), len(tj["blocks"]))
                for info, jb in zip(t, tj["blocks"]):
                    self.assertEqual((info.key.dims, list(info.key.levels), info.entries,
                                      info.stored_bytes),
                                     (jb["dims"], jb["level"], jb["entries"], jb["stored"]))
                c = t.container
                self.assertEqual(len(c), len(js["blocks"]))
                self.assertEqual(c.kind, "tensor")
                self.assertEqual(c.file_size, js["file_size"])
                for bi, jb in zip(c, js["blocks"]):
                    self.assertEqual((bi.kind, bi.key, bi.count, bi.offset, bi.codec),
                                     (jb["kind"], jb["key"], jb["count"], jb["offset"],
                                      jb["codec"]))
                c.close()
                t.verify()

    def test_params_are_a_dict(self):
        path = tensors()[1][1]
        with triwave.open(path) as t:
            p = t.params
            self.assertIsInstance(p, dict)
            self.assertEqual(p, json.loads(t.params_json))
            self.assertEqual(t.metadata["tensor.params_json"], t.params_json)
            self.assertIn("db2", json.dumps(p))

    def test_filters_are_pywavelets_rec_lo(self):
        import pywt
        path = tensors()[4][1]
        with triwave.open(path) as t:
            self.assertEqual(t.families, ("haar", "coif2", "db2"))
            for name, h in zip(t.families, t.filters):
                np.testing.assert_allclose(h, pywt.Wavelet(name).rec_lo, rtol=0, atol=1e-15)

    def test_selection_arguments(self):
        with triwave.open(HAAR) as t:
            for bad in (dict(level=2), dict(level=-1), dict(level=(1, 0)), dict(level=(0,)),
                        dict(types="ab"), dict(types=[])):
                with self.subTest(bad), self.assertRaises(triwave.InvalidArgumentError):
                    t.entries(**bad)


if __name__ == "__main__":
    unittest.main()
