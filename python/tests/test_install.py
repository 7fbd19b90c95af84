"""`make install` of the module (staged with DESTDIR, default PREFIX, this build B) and the
library lookup: the installed copy equals the source, finds the library at the installed
LIBDIR (or says it tried there), TRIWAVE_LIBRARY wins over everything and a wrong one is
named in the error, and the source tree's copy uses its build tree."""

import os
import subprocess
import sys
import unittest

from twtest import GOLDEN, REPO, TempDir

LIBDIR = "/usr/local/lib"  # the Makefile's default $(PREFIX)/lib
PYDIR = "/usr/local/lib/python3/dist-packages"  # its default $(PYTHONDIR)
PROBE = ("import triwave, sys\n"
         "try:\n"
         "    t = triwave.open(sys.argv[1]); print('OK', triwave.library_path(), t.levels)\n"
         "except triwave.LibraryNotFoundError as e:\n"
         "    print('NOTFOUND', e)\n")


def probe(pythonpath, env_lib=None):
    env = {k: v for k, v in os.environ.items() if k != "TRIWAVE_LIBRARY"}
    env["PYTHONPATH"] = pythonpath
    if env_lib is not None:
        env["TRIWAVE_LIBRARY"] = env_lib
    p = subprocess.run([sys.executable, "-c", PROBE, os.path.join(GOLDEN, "haar_L2.tw")],
                       capture_output=True, text=True, env=env, cwd="/")
    assert p.returncode == 0, p.stderr
    return p.stdout.strip()


class TestInstall(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = TempDir()
        cls.stage = cls.tmp.__enter__()
        cls.addClassCleanup(cls.tmp.__exit__, None, None, None)  # even if setup fails
        p = subprocess.run(["make", "-s", "--no-print-directory", "-C", REPO, "install",
                            "B=" + os.environ.get("B", "build"), "DESTDIR=" + cls.stage],
                           capture_output=True, text=True)
        cls.make = p

    def test_installed_files(self):
        self.assertEqual(self.make.returncode, 0, self.make.stderr)
        self.assertIn(PYDIR, self.make.stdout)  # the path to put on sys.path is printed
        dst = self.stage + PYDIR + "/triwave"
        src = os.path.join(REPO, "python", "triwave")
        names = sorted(n for n in os.listdir(src) if n.endswith(".py"))
        self.assertEqual(sorted(n for n in os.listdir(dst) if n.endswith(".py")),
                         sorted(names + ["_install.py"]))
        for n in names:
            with open(os.path.join(src, n), "rb") as a, open(os.path.join(dst, n), "rb") as b:
                self.assertEqual(a.read(), b.read(), n)
        self.assertTrue(os.path.exists(self.stage + LIBDIR + "/libtriwave.so.0"))

    def test_installed_copy_looks_in_libdir(self):
        out = probe(self.stage + PYDIR)
        if os.path.exists(LIBDIR + "/libtriwave.so.0"):  # a real install on this machine
            self.assertTrue(out.startswith("OK " + LIBDIR + "/libtriwave.so.0"), out)
        else:
            self.assertTrue(out.startswith("NOTFOUND"), out)
            self.assertIn("installed: " + LIBDIR + "/libtriwave.so.0", out)
            self.assertIn("TRIWAVE_LIBRARY", out)

    def test_environment_variable_first(self):
        lib = self.stage + LIBDIR + "/libtriwave.so.0"
        self.assertEqual(probe(self.stage + PYDIR, lib), "OK %s 2" % lib)
        out = probe(self.stage + PYDIR, "/nonexistent/libtriwave.so")
        self.assertIn("TRIWAVE_LIBRARY: /nonexistent/libtriwave.so (no such file)", out)

    def test_source_tree_uses_its_build(self):
        build = os.path.join(REPO, "build", "libtriwave.so.0")
        if not os.path.exists(build):
            self.skipTest("no build/ in this tree (B=%s)" % os.environ.get("B"))
        self.assertEqual(probe(os.path.join(REPO, "python")), "OK %s 2" % build)


if __name__ == "__main__":
    unittest.main()
