"""triwave.render and triwave.Renderer (over libtriwave-solver.so) on scenes baked here by
build/twgen: per-vertex radiance equal to what ``twsolve render`` writes to its PLY in every
float (haar, tensor and reference paths, view 1 of a two-view glossy scene, budgets, a vertex
range); a lat-long NumPy array equal to the same pixels read from a PFM; the closed form of a
constant light on a convex Lambertian sphere (B = L in front, 0 behind) for the light as an
array and as coefficients; a .twl light written by ``twsolve refine`` rendered from its
coefficients equal (float32 texels, 1e-5 relative) to refine's own --domain-image of it read
as a cube-strip map; the image's alpha and its values bounded by the vertex colours they
interpolate; and refusals as TriwaveErrors."""

import math
import os
import unittest

import numpy as np

from twtest import TempDir, tool, triwave


def write_pfm(path, img):
    """Writes an (h, w, 3) float image as a little-endian PFM (rows bottom to top)."""
    h, w, _ = img.shape
    with open(path, "wb") as f:
        f.write(b"PF\n%d %d\n-1.0\n" % (w, h))
        f.write(np.ascontiguousarray(img[::-1], dtype="<f4").tobytes())


def write_sphere(path, rings=12, segs=24):
    """Writes a UV sphere of radius 1 with exact normals as OBJ (tests/obj_sphere.h's)."""
    with open(path, "w") as f:
        f.write("v 0 1 0\nvn 0 1 0\n")
        for r in range(1, rings):
            for s in range(segs):
                th, ph = math.pi * r / rings, 2 * math.pi * s / segs
                x, y, z = math.sin(th) * math.cos(ph), math.cos(th), math.sin(th) * math.sin(ph)
                f.write("v %.9f %.9f %.9f\nvn %.9f %.9f %.9f\n" % (x, y, z, x, y, z))
        f.write("v 0 -1 0\nvn 0 -1 0\n")
        south = 2 + (rings - 1) * segs
        for s in range(segs):
            p, q = 2 + (s + 1) % segs, 2 + s
            f.write("f 1//1 %d//%d %d//%d\n" % (p, p, q, q))
        for r in range(rings - 2):
            for s in range(segs):
                a, b = 2 + r * segs + s, 2 + r * segs + (s + 1) % segs
                f.write("f %d//%d %d//%d %d//%d %d//%d\n" % (a, a, a + segs, a + segs,
                                                             b + segs, b + segs, b, b))
        for s in range(segs):
            a, b = 2 + (rings - 2) * segs + s, 2 + (rings - 2) * segs + (s + 1) % segs
            f.write("f %d//%d %d//%d %d//%d\n" % (a, a, south, south, b, b))


def read_ply(path):
    """Returns (positions, colours) of a PLY written by twsolve render as float32 arrays."""
    with open(path) as f:
        n = 0
        for line in f:
            if line.startswith("element vertex"):
                n = int(line.split()[2])
            if line.startswith("end_header"):
                break
        rows = [f.readline().split()[:6] for _ in range(n)]
    a = np.array(rows, dtype=np.float32)
    return a[:, :3], a[:, 3:6]


class TestRender(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = TempDir()
        d = cls.tmp.__enter__()
        cls.addClassCleanup(cls.tmp.__exit__, None, None, None)
        cls.p = staticmethod(lambda n: os.path.join(d, n))
        p = cls.p
        write_sphere(p("sphere.obj"))
        y, x = np.mgrid[0:32, 0:64]
        cls.grad = np.stack([0.2 + y / 32, 0.3 + 0.5 * x / 64,
                             0.5 + 0.4 * np.sin(6.28318 * x / 64)], axis=2).astype(np.float32)
        write_pfm(p("grad.pfm"), cls.grad)
        common = ["--domain", "cube", "--res", 8, "--rays-per-texel", 4, "--reference-level", 4,
                  "--family-v", "haar", "--family-rho", "haar", "--threads", 1, "-q"]
        tool("twgen", "scene", p("sphere.obj"), *common, "--brdf", "lambert:1", "--camera",
             "0,0,4:0,0,0", "-o", p("s.tws"))
        tool("twgen", "scene", p("sphere.obj"), *common, "--brdf", "ggx:0.4", "--camera",
             "0,0,4:0,0,0", "--camera", "3,1.5,2.5:0,0.2,0:0,1,0:40", "-o", p("g.tws"))
        tool("twgen", "tensor", "--family", "haar", "--levels", 3, "--threads", 1, "-q", "-o",
             p("h.twt"))

    def cli(self, scene, *args):
        """Returns (positions, colours) of twsolve render's PLY for scene and flags."""
        out = self.p("cli.ply")
        tool("twsolve", "render", "--scene", self.p(scene), "--light", self.p("grad.pfm"),
             "--tensor", self.p("h.twt"), "--vertices", out, "-q", *args)
        return read_ply(out)

    def test_equals_twsolve_render(self):
        cases = [("s.tws", "haar", 0, {}, []), ("s.tws", "tensor", 0, {}, []),
                 ("s.tws", "reference", 0, {}, []), ("g.tws", "haar", 1, {}, []),
                 ("g.tws", "reference", 1, {"ref_sub": 2}, ["--ref-sub", 2]),
                 ("g.tws", "tensor", 1, {"budget_l": 20, "budget_v": 30, "budget_rho": 40},
                  ["--budget-l", 20, "--budget-v", 30, "--budget-rho", 40]),
                 ("g.tws", "tensor", 0, {"budget_l": 25, "budget_per_face": True,
                                         "budget_tree": True, "budget_v": 30, "budget_rho": 40},
                  ["--budget-l", 25, "--budget-per-face", "--budget-tree", "--budget-v", 30,
                   "--budget-rho", 40])]
        for scene, path, view, opts, flags in cases:
            with self.subTest(scene=scene, path=path, view=view, opts=opts):
                _, want = self.cli(scene, "--path", path, "--view", view, *flags)
                got = triwave.render(self.p(scene), self.p("grad.pfm"), tensor=self.p("h.twt"),
                                     path=path, view=view, **opts)
                self.assertEqual(got.shape, want.shape)
                self.assertEqual(got.dtype, np.float64)
                np.testing.assert_array_equal(got.astype(np.float32), want)
                self.assertGreater(np.abs(want).max(), 0.1)

    def test_vertex_range(self):
        _, want = self.cli("g.tws", "--path", "haar", "--vertex-range", "40:90")
        got = triwave.render(self.p("g.tws"), self.p("grad.pfm"), path="haar",
                             vertex_range=(40, 90))
        np.testing.assert_array_equal(got.astype(np.float32), want)
        self.assertTrue(np.all(got[:40] == 0) and np.all(got[90:] == 0))

    def test_array_equals_file(self):
        with triwave.Renderer(self.p("g.tws"), self.p("h.twt")) as r:
            for path in ("haar", "reference"):
                r.set_light(self.p("grad.pfm"))
                a = r.vertices(path, view=1)
                r.set_light(self.grad)
                b = r.vertices(path, view=1)
                np.testing.assert_array_equal(a, b, err_msg=path)

    def test_closed_form_constant_light(self):
        pos, _ = self.cli("s.tws", "--path", "haar")
        wo = np.array([0.0, 0.0, 4.0]) - pos
        cos = np.sum(pos * wo, axis=1) / np.linalg.norm(wo, axis=1)
        front, back = cos > 0.1, cos < -0.1
        L = np.array([0.5, 1.0, 2.0])
        const = np.broadcast_to(L.astype(np.float32), (32, 64, 3))
        coeffs = {"family": "db2", "level": 1, "indices": np.arange(6) * 4,
                  "rgb": np.tile(L, (6, 1))}
        # test_render_cli derives 2e-2 for this bake (4 rays per texel, 8×8 cube faces)
        for light in (const, coeffs):
            for path in ("haar", "tensor", "reference"):
                b = triwave.render(self.p("s.tws"), light, tensor=self.p("h.twt"), path=path)
                err = np.abs(b[front] / L - 1).max()
                self.assertLess(err, 2e-2, (path, type(light)))
                self.assertTrue(np.all(b[back] == 0))
                self.assertGreater(front.sum(), 50)

    def test_twl_coefficients(self):
        p = self.p
        for v in (0, 1):
            tool("twsolve", "render", "--path", "reference", "--scene", p("g.tws"), "--light",
                 p("grad.pfm"), "--view", v, "--vertices", p("obs%d.ply" % v), "-q")
        tool("twsolve", "refine", "--scene", p("g.tws"), "--observed-vertices",
             p("obs0.ply") + "," + p("obs1.ply"), "--coeffs", p("l.twl"), "--domain-image",
             p("dom.pfm"), "--threads", 1, "-q")
        with triwave.open(p("l.twl")) as light:
            self.assertEqual((light.domain, light.level, light.family), ("cube", 3, "haar"))
            from_coeffs = triwave.render(p("g.tws"), light, path="haar", view=1)
        from_texels = triwave.render(p("g.tws"), p("dom.pfm"), path="haar", view=1)
        scale = np.abs(from_texels).max()
        self.assertGreater(scale, 0.05)
        np.testing.assert_allclose(from_coeffs, from_texels, rtol=0, atol=1e-5 * scale)

    def test_image(self):
        with triwave.Renderer(self.p("g.tws")) as r:
            r.set_light(self.grad)
            v = r.vertices(view=1)
            img = r.image(40, 30, view=1)
            self.assertEqual(img.shape, (30, 40, 4))
            self.assertEqual(img.dtype, np.float32)
            cover = img[..., 3] == 1
            self.assertTrue(set(np.unique(img[..., 3])) <= {0.0, 1.0})
            self.assertGreater(cover.sum(), 100)
            self.assertTrue(np.all(img[~cover][:, :3] == 0))
            # Gouraud: a convex combination of vertex colours (float32 rounding allowed)
            lo, hi = v.min(axis=0), v.max(axis=0)
            self.assertTrue(np.all(img[cover][:, :3] >= lo - 1e-6))
            self.assertTrue(np.all(img[cover][:, :3] <= hi + 1e-6))
            cam = r.camera(1)
            self.assertEqual(cam["fov_deg"], 40)
            np.testing.assert_array_equal(r.draw(v, 40, 30, camera=cam), img)
            self.assertEqual(r.stats["path"], "haar")
            self.assertEqual(r.stats["vertices_evaluated"], r.info["vertices"])

    def test_refusals(self):
        p = self.p
        with self.assertRaises(triwave.TriwaveIOError):
            triwave.render(p("missing.tws"), p("grad.pfm"))
        tool("twgen", "tensor", "--family", "db2", "--levels", 3, "--threads", 1, "-q", "-o",
             p("d.twt"))
        with self.assertRaisesRegex(triwave.InvalidArgumentError, "family"):
            triwave.Renderer(p("s.tws"), p("d.twt"))
        with triwave.Renderer(p("s.tws")) as r:
            with self.assertRaisesRegex(triwave.InvalidArgumentError, "no light"):
                r.vertices()
            with self.assertRaisesRegex(triwave.RangeError, "1 view"):
                r.set_light(self.grad)
                r.vertices(view=1)
            bad = self.grad.copy()
            bad[5, 7, 1] = np.nan
            with self.assertRaisesRegex(triwave.InvalidArgumentError, r"x=7, y=5\) channel G"):
                r.set_light(bad)
            with self.assertRaisesRegex(triwave.InvalidArgumentError, "ascending"):
                r.set_light({"family": "haar", "level": 3, "indices": [3, 1],
                             "rgb": np.ones((2, 3))})
            with self.assertRaisesRegex(triwave.InvalidArgumentError, "path"):
                r.vertices(path="warp")
            with self.assertRaisesRegex(triwave.InvalidArgumentError, "without a tensor"):
                r.vertices(path="tensor")
        with self.assertRaisesRegex(triwave.InvalidArgumentError, "ref_sub"):
            triwave.Renderer(p("s.tws"), ref_sub=9)
        r.close()
        with self.assertRaises(triwave.ClosedError):
            r.vertices()


if __name__ == "__main__":
    unittest.main()
