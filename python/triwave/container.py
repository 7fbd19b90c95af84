"""Container: any triwave file (tensor, scene, light) as blocks plus typed metadata.

Wraps tw_container_* (include/triwave/container.h).  Blocks are read as NumPy arrays: read()
decodes a copy of any block, view() lends a raw (uncompressed) block straight from the
memory map without copying (a read-only array that keeps the mapping alive, _handle.py).
"""

import ctypes
from typing import NamedTuple

import numpy as np

from . import _lib
from ._errors import UnsupportedError
from ._handle import ELEM_DTYPES, Handle, borrowed_array, index_arg
from ._lib import check, lib

FILE_KINDS = {1: "tensor", 2: "scene", 3: "light"}
_CODECS = {0: "raw", 1: "zstd"}
_FILTERS = {0: "none", 1: "shuffle", 2: "delta+shuffle"}


class BlockInfo(NamedTuple):
    """One table entry of a container (tw_container_block_info)."""
    index: int          # position in the table (sorted by (kind, key))
    kind: int           # block kind
    key: int            # block key
    dtype: np.dtype     # element type
    codec: str          # "raw" (viewable in place) or "zstd"
    filter: str         # "none", "shuffle" or "delta+shuffle"
    count: int          # elements
    offset: int         # byte offset of the stored bytes in the file (64-aligned)
    stored_size: int    # stored bytes
    decoded_size: int   # count * element size
    hash: int           # XXH64 of the stored bytes


def open_options(verify_checksums):
    """Returns tw_container_open_options for the module's open flag."""
    o = _lib.ContainerOpenOptions()
    o.size = ctypes.sizeof(o)
    o.skip_block_hash = 0 if verify_checksums else 1
    return o


def read_metadata(cptr):
    """Returns the metadata of container pointer cptr as a dict: str, int, float, a float64
    array (copy), or bytes per key."""
    L = lib()
    out = {}
    e = _lib.MetaEntry()
    for i in range(L.tw_container_meta_count(cptr)):
        check(L.tw_container_meta_at(cptr, i, ctypes.byref(e)), what="metadata")
        key = e.key.decode("ascii", "replace")
        if e.type == 1:
            val = ctypes.string_at(e.value, e.n).decode("utf-8", "replace")
        elif e.type == 2:
            val = ctypes.c_int64.from_address(e.value).value
        elif e.type == 3:
            val = ctypes.c_double.from_address(e.value).value
        elif e.type == 4:
            val = np.ctypeslib.as_array((ctypes.c_double * e.n).from_address(e.value)).copy() \
                if e.n else np.empty(0)
        else:
            val = ctypes.string_at(e.value, e.n) if e.n else b""
        out[key] = val
    return out


class Container(Handle):
    """An open triwave file of any kind (``triwave.open`` returns one for kinds other than
    tensor and scene; Tensor.container and Scene.container give the same view of theirs).

    ``len(c)`` is the number of blocks and iterating yields their BlockInfo in table order.
    ``verify_checksums=False`` skips each block's checksum when it is read (verify() still
    checks all)."""

    _kind = "container"

    def __init__(self, path, verify_checksums=True, _ptr=None):
        L = lib()
        if _ptr is None:
            err = _lib.TwError()
            out = ctypes.c_void_p()
            opt = open_options(verify_checksums)
            rc = L.tw_container_open(str(path).encode(), ctypes.byref(opt), ctypes.byref(out),
                                     ctypes.byref(err))
            check(rc, err)
            _ptr = out.value
        self._adopt(_ptr, L.tw_container_release, str(path))

    # ---- file --------------------------------------------------------------------------
    @property
    def kind(self):
        """The file kind: "tensor", "scene", "light", or the number of an unknown kind."""
        k = lib().tw_container_file_kind(self._p())
        return FILE_KINDS.get(k, k)

    @property
    def version(self):
        """The format version (major, minor)."""
        ma, mi = ctypes.c_uint(), ctypes.c_uint()
        lib().tw_container_version(self._p(), ctypes.byref(ma), ctypes.byref(mi))
        return ma.value, mi.value

    @property
    def file_size(self):
        """The file size in bytes."""
        return lib().tw_container_file_size(self._p())

    @property
    def metadata(self):
        """All metadata entries as a dict (a fresh copy on each access)."""
        return read_metadata(self._p())

    def verify(self):
        """Checks every checksum and layout invariant; raises CorruptFileError if one fails."""
        err = _lib.TwError()
        check(lib().tw_container_verify(self._p(), ctypes.byref(err)), err)

    # ---- blocks ------------------------------------------------------------------------
    def __len__(self):
        return lib().tw_container_block_count(self._p())

    def __iter__(self):
        for i in range(len(self)):
            yield self.block_info(i)

    def block_info(self, index):
        """Returns the BlockInfo of table entry `index` (RangeError past the end)."""
        p = self._p()
        index = index_arg(index, lib().tw_container_block_count(p), "block")
        b = _lib.ContainerBlockInfo()
        check(lib().tw_container_block_info_at(p, index, ctypes.byref(b)), what="block")
        dt = ELEM_DTYPES.get(b.elem)
        if dt is None:
            raise UnsupportedError("%s: block %d has element type %d" % (self._path, index,
                                                                         b.elem))
        return BlockInfo(index, b.kind, b.key, dt, _CODECS.get(b.codec, str(b.codec)),
                         _FILTERS.get(b.filter, str(b.filter)), b.count, b.offset,
                         b.stored_size, b.decoded_size, b.hash)

    def find(self, kind, key):
        """Returns the table index of block (kind, key); NotFoundError when absent."""
        p = self._p()
        kind = index_arg(kind, 1 << 16, "block kind")
        key = index_arg(key, 1 << 64, "block key")
        i = ctypes.c_size_t()
        check(lib().tw_container_find(p, kind, key, ctypes.byref(i)),
              what="%s: block (kind 0x%04x, key %d)" % (self._path, kind, key))
        return i.value

    def read(self, index):
        """Returns block `index` decoded (checksum checked unless skipped at open) as a new
        1-D array of its element type."""
        info = self.block_info(index)
        a = np.empty(info.count, info.dtype)
        err = _lib.TwError()
        check(lib().tw_container_block_read(self._p(), index, a.ctypes.data_as(ctypes.c_void_p),
                                            a.nbytes, ctypes.byref(err)), err)
        return a

    def view(self, index):
        """Returns raw block `index` as a read-only 1-D array on the memory map, without
        copying; the array keeps the mapping alive (even past close()).  UnsupportedError for
        a compressed block (use read())."""
        info = self.block_info(index)
        p = self._p()
        addr = ctypes.c_void_p()
        err = _lib.TwError()
        check(lib().tw_container_block_view(p, index, ctypes.byref(addr), ctypes.byref(err)),
              err)
        L = lib()
        return borrowed_array(p, L.tw_container_retain, L.tw_container_release, addr.value,
                              (info.count,), info.dtype)
