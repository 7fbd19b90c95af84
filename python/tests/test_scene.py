"""Scenes: the bake settings, views and mesh against what the bake was asked for (the
twgen scene flags and the OBJ file, parsed here), and V / ρ̃ as CSR per view against
their invariants (scene.h): offsets from 0 and monotone, indices strictly increasing per
row and inside the domain, chunks that join to the whole, and — with every coefficient
kept — Haar visibility that transforms back (PyWavelets, docs/CONVENTIONS.md layout) to
texel averages of a binary function, inside [0, 1] to float32 rounding (1e-5 over the 16
terms of a level-2 face)."""

import os
import unittest

import numpy as np
import pywt

from twtest import GOLDEN, TempDir, tool, triwave

MESH = os.path.join(GOLDEN, "scene_v1_0_mesh.obj")
CAMERAS = [((0.4, 1.5, 2.5), (0.0, 0.3, 0.0), (0.0, 1.0, 0.0), 40.0),
           ((-2.0, 1.0, 1.0), (0.0, 0.3, 0.0), (0.0, 1.0, 0.0), 45.0)]


def read_obj(path):
    v, f = [], []
    for line in open(path):
        w = line.split()
        if w and w[0] == "v":
            v.append([float(x) for x in w[1:4]])
        elif w and w[0] == "f":  # polygons as triangle fans
            c = [int(x.split("/")[0]) - 1 for x in w[1:]]
            f += [[c[0], c[q], c[q + 1]] for q in range(1, len(c) - 1)]
    return np.array(v), np.array(f)


class TestScene(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = TempDir()
        d = cls.tmp.__enter__()
        cls.addClassCleanup(cls.tmp.__exit__, None, None, None)  # even if setup fails
        cls.path = os.path.join(d, "two_views.tws")
        cams = []
        for eye, target, up, fov in CAMERAS:
            cams += ["--camera", "%s:%s:%s:%s" % tuple(",".join("%g" % x for x in a)
                                                       if isinstance(a, tuple) else "%g" % a
                                                       for a in (eye, target, up, fov))]
        tool("twgen", "scene", MESH, "-o", cls.path, "--res", 4, "--reference-level", 3,
             "--rays-per-texel", 4, "--brdf-samples", 2, "--family-v", "haar", "--family-rho",
             "db2", "--brdf", "ggx:0.3", *cams, "--chunk-vertices", 4, "--seed", 11,
             "--threads", 1, "-q")

    def test_info_views_and_mesh(self):
        pos, tri = read_obj(MESH)
        with triwave.open(self.path) as s:
            self.assertIsInstance(s, triwave.Scene)
            i = s.info
            self.assertEqual((i["vertex_count"], i["triangle_count"]), (len(pos), len(tri)))
            self.assertEqual((i["domain"], i["level"], i["family_v"], i["family_rho"]),
                             ("cube", 2, "haar", "db2"))
            self.assertEqual((i["brdf"]["model"], i["brdf"]["alpha"]), ("ggx", 0.3))
            self.assertEqual((i["seed"], i["chunk_vertices"], i["reference_level"],
                              i["rays_per_texel"], i["brdf_samples"], i["view_count"]),
                             (11, 4, 3, 4, 2, 2))
            self.assertEqual([tuple(v) for v in s.views], CAMERAS)
            np.testing.assert_array_equal(s.positions, pos.astype(np.float32))
            np.testing.assert_array_equal(s.triangles, tri)
            np.testing.assert_allclose(np.linalg.norm(s.normals, axis=1), 1, atol=1e-6)
            self.assertEqual(len(s), 3)  # ceil(9 / 4) chunks
            self.assertEqual(s.container.kind, "scene")

    def check_csr(self, m, rows, columns):
        self.assertEqual(m.rows, rows)
        self.assertEqual(m.offsets[0], 0)
        self.assertTrue(np.all(np.diff(m.offsets.astype(np.int64)) >= 0))
        self.assertEqual(int(m.offsets[-1]), len(m.index))
        self.assertEqual(len(m.index), len(m.value))
        for r in range(rows):
            idx, val = m.row(r)
            self.assertTrue(np.all(np.diff(idx.astype(np.int64)) > 0), "row %d" % r)
            self.assertTrue(np.all(np.isfinite(val)))
        self.assertTrue(np.all(m.index < columns))

    def test_csr_per_view(self):
        with triwave.open(self.path) as s:
            i = s.info
            N = 1 << i["level"]
            cols = 6 * N * N
            v = s.v()
            self.check_csr(v, i["vertex_count"], cols)
            self.assertEqual(len(v.index), i["nnz"][0])
            rhos = [s.rho(k) for k in range(2)]
            for r in rhos:
                self.check_csr(r, i["vertex_count"], cols)
            self.assertEqual(len(rhos[0].index), i["nnz"][1])
            self.assertFalse(np.array_equal(rhos[0].to_dense(cols), rhos[1].to_dense(cols)),
                             "the two views gave the same BRDF slices")
            chunks = list(s)
            self.assertEqual([c.first_vertex for c in chunks], [0, 4, 8])
            from triwave.scene import _concat
            for got, want in [(_concat([c.v for c in chunks]), v)] + \
                    [(_concat([c.rho[k] for c in chunks]), rhos[k]) for k in range(2)]:
                for a, b in zip(got, want):
                    np.testing.assert_array_equal(a, b)
            np.testing.assert_allclose(s.kept_energy("v"), 1, atol=1e-6)
            np.testing.assert_allclose(s.kept_energy("rho", 1), 1, atol=1e-6)
            ref = s.reference()
            self.assertEqual(ref.shape, (9, 6 * 64))
            self.assertEqual(ref.dtype, np.uint8)

    def test_haar_visibility_is_a_texel_average(self):
        with triwave.open(self.path) as s:
            L = s.info["level"]
            N = 1 << L
            dense = s.v().to_dense(6 * N * N)
        _, slices = pywt.coeffs_to_array(pywt.wavedec2(np.zeros((N, N)), "haar",
                                                       mode="periodization", level=L))
        lit = 0
        for row in dense:
            for f in range(6):
                arr = row[f * N * N:(f + 1) * N * N].reshape(N, N)
                img = pywt.waverec2(pywt.array_to_coeffs(arr, slices, "wavedec2"), "haar",
                                    mode="periodization") * N
                self.assertGreaterEqual(img.min(), -1e-5)
                self.assertLessEqual(img.max(), 1 + 1e-5)
                self.assertAlmostEqual(arr[0, 0], img.mean(), delta=1e-6)  # φ_0 = 1: ∫ V
                lit += img.max() > 0.5
        self.assertGreater(lit, 0)

    def test_golden_v1_0_scene(self):
        with triwave.open(os.path.join(GOLDEN, "scene_v1_0.tws")) as s:
            i = s.info
            self.assertEqual((i["vertex_count"], i["view_count"], i["seed"]), (9, 1, 11))
            self.assertEqual(s.views[0], ((0.4, 1.5, 2.5), (0.0, 0.3, 0.0), (0.0, 1.0, 0.0),
                                          40.0))
            v = s.v()
            self.check_csr(v, 9, 6 * 16)
            self.assertLessEqual(np.diff(v.offsets.astype(np.int64)).max(), 24)  # --keep-v 24
            s.container.verify()  # its empty blocks share the next block's offset


if __name__ == "__main__":
    unittest.main()
