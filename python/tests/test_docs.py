"""docs/PYTHON.md stays true: its Python examples run (from the repository root, as the
page says) and their own asserts hold; README.md links the page."""

import os
import re
import subprocess
import sys
import unittest

from twtest import REPO

DOC = os.path.join(REPO, "docs", "PYTHON.md")


class TestDocs(unittest.TestCase):
    def test_example_runs(self):
        blocks = re.findall(r"```python\n(.*?)```", open(DOC).read(), re.S)
        self.assertEqual(len(blocks), 3)
        self.assertIn("assert abs(triple", blocks[0])
        self.assertLessEqual(len(blocks[0].strip().splitlines()), 16)
        env = dict(os.environ, PYTHONPATH=os.path.join(REPO, "python"))
        p = subprocess.run([sys.executable, "-c", blocks[0]], cwd=REPO, capture_output=True,
                           text=True, env=env)
        self.assertEqual(p.returncode, 0, p.stderr)
        a, b = (float(x) for x in p.stdout.split())
        self.assertAlmostEqual(a, b, delta=1e-12)
        self.assertGreater(a, 0.01)

    def test_other_examples_run(self):
        """Every further python block that needs no prepared folder (the relighting example)
        runs without error from the repository root."""
        blocks = [b for b in re.findall(r"```python\n(.*?)```", open(DOC).read(), re.S)[1:]
                  if "triwave.refine(" not in b]
        self.assertTrue(any("triwave.render" in b for b in blocks))
        env = dict(os.environ, PYTHONPATH=os.path.join(REPO, "python"))
        for b in blocks:
            self.assertIn("assert ", b)
            p = subprocess.run([sys.executable, "-c", b], cwd=REPO, capture_output=True,
                               text=True, env=env)
            self.assertEqual(p.returncode, 0, p.stderr)

    def test_refine_example_runs(self):
        """The refine block, in a folder holding the files it names: a scene baked here and
        per-vertex observations drawn by the reference renderer (test_refine.py's)."""
        import numpy as np
        import test_refine
        from twtest import TempDir, tool
        block = [b for b in re.findall(r"```python\n(.*?)```", open(DOC).read(), re.S)
                 if "triwave.refine(" in b][0]
        self.assertIn("triwave.refine(", block)
        self.assertLessEqual(len(block.strip().splitlines()), 16)
        with TempDir() as d:
            test_refine.write_mesh(os.path.join(d, "mesh.obj"))
            sky = np.full((16, 32, 3), 0.5)
            sky[:8] += 0.5
            test_refine.write_pfm(os.path.join(d, "sky.pfm"), sky)
            tool("twgen", "scene", os.path.join(d, "mesh.obj"), "-o", os.path.join(d, "scene.tws"),
                 "--res", 4, "--reference-level", 3, "--rays-per-texel", 4, "--family-v",
                 "haar", "--family-rho", "haar", "--brdf", "ggx:0.3", "--camera",
                 "0,0.5,4:0,0.3,0", "--camera", "4,0.5,0:0,0.3,0", "--camera",
                 "-2.8,2,2.8:0,0.3,0", "--threads", 1, "-q")
            for v in range(3):
                ply = os.path.join(d, "v%d.ply" % v)
                tool("twsolve", "render", "--path", "reference", "--scene",
                     os.path.join(d, "scene.tws"), "--light", os.path.join(d, "sky.pfm"),
                     "--view", v, "--vertices", ply, "--threads", 1, "-q")
                rgb, seen = test_refine.read_ply(ply)
                np.save(os.path.join(d, "view%d.npy" % v), rgb)
                np.save(os.path.join(d, "seen%d.npy" % v), seen)
            env = dict(os.environ, PYTHONPATH=os.path.join(REPO, "python"))
            env.setdefault("TRIWAVE_SOLVER_LIBRARY", test_refine.SOLVER)
            p = subprocess.run([sys.executable, "-c", block], cwd=d, capture_output=True,
                               text=True, env=env)
            self.assertEqual(p.returncode, 0, p.stderr)
            self.assertIn("held-out view 2", p.stdout)

    def test_readme_links_the_page(self):
        self.assertIn("(docs/PYTHON.md)", open(os.path.join(REPO, "README.md")).read())


if __name__ == "__main__":
    unittest.main()
