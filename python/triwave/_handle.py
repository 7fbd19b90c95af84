"""Handles and borrowed memory: the lifetime rules of the module.

1. A Python object (Container, Tensor, Scene) owns one C reference, taken when it opens the
   file and dropped by close(), by ``with`` at block end, or when the object is collected.
   Every method of a closed object raises ClosedError; none passes a dead pointer to C.
2. A NumPy array that views memory of a handle (a raw block on the mmap, a scene's mesh
   arrays) owns a C reference of its own, through its ``base`` (a _Borrowed).  So the memory
   stays mapped while the array lives, even after close(): closing ends the object, never
   the array.  Such arrays are read-only (the map is read-only).
3. Arrays not said to be views are copies and own their memory.
"""

import operator
import weakref

import numpy as np

from ._errors import ClosedError, RangeError


# dtype of each tw_elem_type (little-endian, as stored)
ELEM_DTYPES = {1: np.dtype("u1"), 2: np.dtype("<u2"), 3: np.dtype("<u4"),
               4: np.dtype("<u8"), 5: np.dtype("<f4"), 6: np.dtype("<f8")}


class _Borrowed:
    """The base of an array viewing handle memory: holds one C reference until collected."""

    def __init__(self, ptr, retain, release, addr, shape, dtype):
        self._ref = retain(ptr)
        self._fin = weakref.finalize(self, release, self._ref)
        self.__array_interface__ = {"data": (addr, True), "shape": tuple(shape),
                                    "typestr": np.dtype(dtype).str, "version": 3}


def borrowed_array(ptr, retain, release, addr, shape, dtype):
    """Returns a read-only array of `shape` and `dtype` at address addr inside the memory of
    handle ptr, keeping that handle alive (rule 2).  An empty shape gives a fresh empty
    array."""
    if addr is None or addr == 0 or int(np.prod(shape)) == 0:
        a = np.empty(shape, dtype)
        a.flags.writeable = False
        return a
    return np.asarray(_Borrowed(ptr, retain, release, addr, shape, dtype))


def index_arg(value, limit, what):
    """Returns value as an int in [0, limit), raising TypeError for a non-integer and
    RangeError naming `what` otherwise (ctypes would wrap it silently)."""
    v = operator.index(value)
    if v < 0 or v >= limit:
        raise RangeError("%s %d is out of range 0..%d" % (what, v, limit - 1))
    return v


class Handle:
    """Common part of Container, Tensor and Scene: one owned C reference (rule 1)."""

    _kind = "handle"

    def _adopt(self, ptr, release, path):
        self._ptr = ptr
        self._path = path
        self._fin = weakref.finalize(self, release, ptr)

    def _p(self):
        """Returns the live C pointer; raises ClosedError after close()."""
        ptr = getattr(self, "_ptr", None)
        if ptr is None:
            raise ClosedError("%s: the %s handle is closed" % (getattr(self, "_path", "?"),
                                                              self._kind))
        return ptr

    @property
    def path(self):
        """The path the file was opened from."""
        return self._path

    @property
    def closed(self):
        """True after close()."""
        return getattr(self, "_ptr", None) is None

    def close(self):
        """Drops the object's C reference (views keep theirs); calling it again is a no-op."""
        if getattr(self, "_ptr", None) is not None:
            self._ptr = None
            self._fin()

    def __enter__(self):
        self._p()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __repr__(self):
        state = "closed" if self.closed else "open"
        return "<triwave.%s %r (%s)>" % (type(self).__name__, self._path, state)


