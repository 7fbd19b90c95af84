"""Shared helpers of the Python tests: where the repository, the build and the C tools are,
and the C tools' outputs parsed into arrays (the reference the module is compared with)."""

import atexit
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.abspath(os.environ.get("TW_REPO_ROOT") or os.path.join(HERE, os.pardir, os.pardir))
BUILD = os.path.join(REPO, os.environ.get("B", "build"))
GOLDEN = os.path.join(REPO, "tests", "data", "golden")
sys.path.insert(0, os.path.join(REPO, "python"))

import triwave  # noqa: E402,F401  (after the path above; the tests import it from here)


def tool(name, *args, check=True):
    """Runs build/NAME with args; returns the CompletedProcess (text)."""
    p = subprocess.run([os.path.join(BUILD, name)] + [str(a) for a in args],
                       capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError("%s %s failed (%d): %s" % (name, " ".join(map(str, args)),
                                                        p.returncode, p.stderr))
    return p


def dump(path, *args):
    """Returns twinfo --dump [args] PATH as an (n, 4) float64 array i, j, k, value in its
    printed order (indices are exact in float64, %.17g values round-trip)."""
    out = tool("twinfo", "--dump", "-q", *args, path).stdout
    return np.array(out.split(), dtype=np.float64).reshape(-1, 4)


def sort_rows(a):
    """Returns the (n, 4) rows ordered by (i, j, k)."""
    return a[np.lexsort((a[:, 2], a[:, 1], a[:, 0]))]


def as_rows(e):
    """Returns an Entries (or an EntryBlock) as an (n, 4) float64 array."""
    return np.column_stack([e.i.astype(np.float64), e.j, e.k, e.value]) if len(e.value) \
        else np.empty((0, 4))


class TempDir:
    """A temporary directory removed at exit of the with block; memory=True puts it in
    /dev/shm when there is one (for loops that rewrite a file thousands of times)."""

    def __init__(self, memory=False):
        shm = "/dev/shm"
        self.dir = shm if memory and os.path.isdir(shm) and os.access(shm, os.W_OK) else None

    def __enter__(self):
        self.path = tempfile.mkdtemp(prefix="twpy-", dir=self.dir)
        return self.path

    def __exit__(self, *exc):
        shutil.rmtree(self.path, ignore_errors=True)
        return False


_generated = {}
_gen_dir = tempfile.mkdtemp(prefix="twpy-gen-")


def generated(name, *twgen_args):
    """Returns the path of tensor `name` made once per run by build/twgen tensor args."""
    if name not in _generated:
        path = os.path.join(_gen_dir, name + ".twt")
        tool("twgen", "tensor", *twgen_args, "-q", "--threads", "1", "-o", path)
        _generated[name] = path
    return _generated[name]


def cleanup():
    shutil.rmtree(_gen_dir, ignore_errors=True)


atexit.register(cleanup)
