"""triwave: tensors and baked scenes of the triwave toolchain from Python (docs/PYTHON.md).

A pure-Python layer over libtriwave.so (ctypes) and NumPy; ``triwave.render`` and
``triwave.Renderer`` relight scenes over libtriwave-solver.so (render.py).  ``triwave.open(path)`` returns
a Tensor, a Scene, a Light or, for any other kind, a Container; each is a context manager that
closes its handle.  ``triwave.refine(...)`` recovers a light from observations through
libtriwave-solver.so (refine.py).  Errors of the library arrive as TriwaveError subclasses (one per
tw_result), lifetimes follow _handle.py: arrays viewing a file keep it mapped.
"""

import sys as _sys

try:
    import numpy as _numpy  # noqa: F401 - the one Python dependency, checked first
except ImportError as _e:
    raise ImportError(
        "triwave needs NumPy, which this Python (%s) cannot import (%s). The supported "
        "interpreter is Debian's /usr/bin/python3 with the python3-numpy package "
        "(apt-get install python3-numpy); another Python (a venv, pyenv, conda) needs NumPy "
        "installed for itself: %s -m pip install numpy. See docs/PYTHON.md."
        % (_sys.executable, _e, _sys.executable)) from _e

from ._errors import (ClosedError, CorruptFileError, InternalError, InvalidArgumentError,
                      LibraryNotFoundError, NotFoundError, NumericalError, OutOfMemoryError,
                      RangeError, StoppedError, TriwaveError, TriwaveIOError,
                      UnsupportedError)
from ._lib import library_path, lib
from .container import BlockInfo, Container
from .light import Light
from .refine import RefineResult, refine
from .render import Renderer, render
from .scene import CSR, Scene, SceneChunk, View
from .tensor import (BlockKey, Entries, EntryBlock, StoredBlock, Tensor, TensorBlockInfo,
                     decode_face_index)

__all__ = [
    "open", "version", "library_path", "refine", "RefineResult", "Container", "Tensor",
    "Scene", "Light", "Renderer", "render", "BlockInfo",
    "TensorBlockInfo", "BlockKey", "StoredBlock", "EntryBlock", "Entries", "CSR", "View",
    "SceneChunk", "decode_face_index", "TriwaveError", "InvalidArgumentError",
    "OutOfMemoryError", "TriwaveIOError", "CorruptFileError", "UnsupportedError",
    "NotFoundError", "NumericalError", "RangeError", "InternalError", "StoppedError",
    "ClosedError", "LibraryNotFoundError",
]


def version():
    """Returns the version string of the loaded libtriwave ("0.1.0")."""
    return lib().tw_version_string().decode()


def open(path, verify_checksums=True):  # noqa: A001 - the module's entry point
    """Opens a triwave file by its kind: Tensor, Scene, Light, or Container for any other kind.
    Raises TriwaveIOError (cannot open), CorruptFileError (bad bytes), UnsupportedError
    (another major version)."""
    c = Container(path, verify_checksums)
    try:
        kind = c.kind
    finally:
        c.close()
    if kind == "tensor":
        return Tensor(path, verify_checksums)
    if kind == "scene":
        return Scene(path)
    if kind == "light":
        return Light(path)
    return Container(path, verify_checksums)
