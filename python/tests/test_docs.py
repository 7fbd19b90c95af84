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
        self.assertGreaterEqual(len(blocks), 1)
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
        """Every further python block (the relighting example) runs without error."""
        blocks = re.findall(r"```python\n(.*?)```", open(DOC).read(), re.S)[1:]
        self.assertTrue(any("triwave.render" in b for b in blocks))
        env = dict(os.environ, PYTHONPATH=os.path.join(REPO, "python"))
        for b in blocks:
            self.assertIn("assert ", b)
            p = subprocess.run([sys.executable, "-c", b], cwd=REPO, capture_output=True,
                               text=True, env=env)
            self.assertEqual(p.returncode, 0, p.stderr)

    def test_readme_links_the_page(self):
        self.assertIn("(docs/PYTHON.md)", open(os.path.join(REPO, "README.md")).read())


if __name__ == "__main__":
    unittest.main()
