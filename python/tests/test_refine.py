"""triwave.refine (refine.py, over libtriwave-solver.so) against ``twsolve refine`` on a
scene baked here (a sphere under a floating disk, haar, 3 views, view 2 held out) with observations
drawn by ``twsolve render --path reference`` (1 % noise): the module's light coefficient file
is byte for byte the CLI's --coeffs, its coefficients and held-out error are the CLI's, from
image files, from per-vertex arrays (the PLYs' values) and from pixel arrays (a PFM the CLI
reads too); and refusals arrive as TriwaveErrors with the library's message."""

import json
import os
import unittest

import numpy as np

from twtest import BUILD, TempDir, tool, triwave

SIDE = 48  # observation image side
SOLVER = os.environ.get("TRIWAVE_SOLVER_LIBRARY") or os.path.join(BUILD, "libtriwave-solver.so.0")


def write_pfm(path, img):
    """Writes an (h, w, 3) float image as a little-endian PFM (rows bottom to top)."""
    h, w, _ = img.shape
    with open(path, "wb") as f:
        f.write(b"PF\n%d %d\n-1.0\n" % (w, h))
        f.write(np.ascontiguousarray(img[::-1], dtype="<f4").tobytes())


def write_mesh(path, rings=10, segs=16):
    """Writes a UV sphere of radius 1 and, above it, a disk of radius 0.9 at height 1.5
    facing down (an occluder that shadows the sphere's top)."""
    v, f = [(0, 1, 0)], []
    for r in range(1, rings):
        th = np.pi * r / rings
        v += [(np.sin(th) * np.cos(2 * np.pi * s / segs), np.cos(th),
               np.sin(th) * np.sin(2 * np.pi * s / segs)) for s in range(segs)]
    v.append((0, -1, 0))
    south = len(v)
    f += [(1, 2 + (s + 1) % segs, 2 + s) for s in range(segs)]
    for r in range(rings - 2):
        for s in range(segs):
            a, b = 2 + r * segs + s, 2 + r * segs + (s + 1) % segs
            f += [(a, b, b + segs), (a, b + segs, a + segs)]
    base = 2 + (rings - 2) * segs
    f += [(base + s, base + (s + 1) % segs, south) for s in range(segs)]
    c = len(v) + 1
    v.append((0.4, 1.5, 0))
    v += [(0.4 + 0.9 * np.cos(2 * np.pi * s / 12), 1.5, 0.9 * np.sin(2 * np.pi * s / 12))
          for s in range(12)]
    f += [(c, c + 1 + s, c + 1 + (s + 1) % 12) for s in range(12)]
    with open(path, "w") as out:
        out.writelines("v %.9f %.9f %.9f\n" % p for p in v)
        out.writelines("f %d %d %d\n" % t for t in f)


def read_ply(path):
    """Reads the ASCII PLY of ``twsolve render --vertices`` (x y z red green blue [mask]) as
    (rgb (n, 3) float32, mask (n,) bool)."""
    with open(path) as f:
        n, props, in_vertex = 0, 0, False
        while True:
            line = f.readline()
            if line.startswith("element"):
                in_vertex = line.split()[1] == "vertex"
                n = int(line.split()[2]) if in_vertex else n
            props += in_vertex and line.startswith("property")
            if line.startswith("end_header"):
                break
        a = np.array([f.readline().split() for _ in range(n)], dtype=np.float64)
    mask = a[:, 6] != 0 if props > 6 else np.ones(len(a), bool)
    return a[:, 3:6].astype(np.float32), mask


@unittest.skipUnless(os.path.exists(SOLVER), "libtriwave-solver.so not built (%s)" % SOLVER)
class TestRefine(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        os.environ.setdefault("TRIWAVE_SOLVER_LIBRARY", SOLVER)
        cls.tmp = TempDir()
        cls.d = cls.tmp.__enter__()
        cls.addClassCleanup(cls.tmp.__exit__, None, None, None)
        y = (np.arange(16) + 0.5) / 16
        env = np.empty((16, 32, 3))
        for c in range(3):  # a smooth positive sky, brighter up, and a warm patch
            env[:, :, c] = 0.6 + 0.3 * (1 + 0.3 * c) * np.cos(np.pi * y)[:, None]
        env[3:6, 8:12, 0] += 2.0
        write_pfm(cls.p("sky.pfm"), env)
        write_mesh(cls.p("mesh.obj"))
        tool("twgen", "scene", cls.p("mesh.obj"), "-o", cls.p("s.tws"), "--res", 4,
             "--reference-level", 3, "--rays-per-texel", 4, "--family-v", "haar",
             "--family-rho", "haar", "--brdf", "ggx:0.3", "--camera", "0,0.5,4:0,0.3,0",
             "--camera", "4,0.5,0:0,0.3,0", "--camera", "-2.8,2,2.8:0,0.3,0", "--seed", 11,
             "--threads", 1, "-q")
        for v in range(3):
            tool("twsolve", "render", "--path", "reference", "--scene", cls.p("s.tws"),
                 "--light", cls.p("sky.pfm"), "--view", v, "--noise", "0.01:%d" % (5 + v),
                 "--width", SIDE, "--height", SIDE, "-o", cls.p("v%d.exr" % v),
                 "--vertices", cls.p("m%d.ply" % v), "--threads", 1, "-q")
        cls.kw = dict(image_size=(SIDE, SIDE), clamp_negative=1, threads=1, held_out=[2])

    @classmethod
    def p(cls, name):
        return os.path.join(cls.d, name)

    def cli(self, flag, names, tag):
        """Runs twsolve refine on DIR/names (view i = names[i], view 2 held out); returns its
        --json result and the path of its --coeffs file."""
        twl = self.p("cli_%s.twl" % tag)
        r = tool("twsolve", "refine", "--scene", self.p("s.tws"), flag,
                 ",".join(self.p(n) for n in names), "--held-out", 2, "--image-width", SIDE,
                 "--image-height", SIDE, "--clamp-negative", "--threads", 1, "--coeffs", twl,
                 "--json", "-q")
        return json.loads(r.stdout)["results"][0], twl

    def same(self, res, twl_py, rep, twl_cli):
        """Checks the module's result against the CLI's."""
        with open(twl_py, "rb") as a, open(twl_cli, "rb") as b:
            self.assertEqual(a.read(), b.read(), "the .twl files differ")
        with triwave.open(twl_cli) as light:
            np.testing.assert_array_equal(res.indices, light.indices)
            np.testing.assert_array_equal(res.rgb, light.rgb)
        self.assertEqual(len(res), rep["coefficients"])
        self.assertEqual(res.rank, rep["rank"])
        self.assertAlmostEqual(res.heldout[2], rep["held_out"][0]["rel_rms"],
                               delta=1e-8 * rep["held_out"][0]["rel_rms"])  # %.9g in --json

    def test_images(self):
        rep, twl = self.cli("--observed", ["v0.exr", "v1.exr", "v2.exr"], "img")
        res = triwave.refine(self.p("s.tws"), images=[self.p("v%d.exr" % v) for v in range(3)],
                             light=self.p("py_img.twl"), width=64, **self.kw)
        self.same(res, self.p("py_img.twl"), rep, twl)
        self.assertEqual(res.latlong.shape, (32, 64, 3))
        self.assertEqual(res.texels.shape, (6, 4, 4, 3))  # --res 4: L = 2
        self.assertTrue(np.all(np.isfinite(res.latlong)) and res.latlong.min() >= 0)
        self.assertGreater(len(res.steps), 0)
        self.assertEqual(res.steps[0]["step"], 0)

    def test_vertex_arrays(self):
        rep, twl = self.cli("--observed-vertices", ["m0.ply", "m1.ply", "m2.ply"], "ply")
        obs = {v: read_ply(self.p("m%d.ply" % v)) for v in range(3)}
        res = triwave.refine(self.p("s.tws"), vertices=obs, light=self.p("py_ply.twl"),
                             **self.kw)
        self.same(res, self.p("py_ply.twl"), rep, twl)
        # a light that re-renders the held-out view: better than the roots alone
        roots = triwave.refine(self.p("s.tws"), vertices=obs, max_coeffs=6, **self.kw)
        self.assertLessEqual(len(roots), 6)
        self.assertLess(res.heldout[2], roots.heldout[2])

    def test_pixel_arrays(self):
        yy, xx = np.mgrid[0:SIDE, 0:SIDE] / SIDE
        imgs = {}
        for v in range(3):  # smooth images the CLI reads from PFMs, the module from arrays
            img = np.stack([0.3 + 0.2 * xx + 0.05 * v, 0.25 + 0.2 * yy, 0.2 + 0.1 * xx * yy],
                           axis=2).astype(np.float32)
            write_pfm(self.p("a%d.pfm" % v), img)
            imgs[v] = img
        rep, twl = self.cli("--observed", ["a0.pfm", "a1.pfm", "a2.pfm"], "pix")
        res = triwave.refine(self.p("s.tws"), pixels=imgs, light=self.p("py_pix.twl"),
                             **self.kw)
        self.same(res, self.p("py_pix.twl"), rep, twl)

    def test_refusals(self):
        with self.assertRaises(triwave.TriwaveIOError) as c:
            triwave.refine(self.p("missing.tws"), images=[self.p("v0.exr")])
        self.assertIn("missing.tws", c.exception.message)
        with self.assertRaises(triwave.RangeError) as c:
            triwave.refine(self.p("s.tws"), images={7: self.p("v0.exr")}, **self.kw)
        self.assertIn("view 7", c.exception.message)
        with self.assertRaises(triwave.InvalidArgumentError):
            triwave.refine(self.p("s.tws"), images=[self.p("v0.exr")], method="best")
        with self.assertRaises(triwave.InvalidArgumentError) as c:
            triwave.refine(self.p("s.tws"), images=[self.p("v0.exr")], held_out=[0],
                           image_size=(SIDE, SIDE))
        self.assertIn("held out", c.exception.message)
        bad = np.full((SIDE, SIDE, 3), 0.5, np.float32)
        bad[5, 7, 1] = np.nan
        with self.assertRaises(triwave.CorruptFileError) as c:
            triwave.refine(self.p("s.tws"), pixels={0: bad}, threads=1)
        self.assertIn("x=7, y=5", c.exception.message)


if __name__ == "__main__":
    unittest.main()
