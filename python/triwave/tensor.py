"""Tensor: a triple-product tensor file, C[i, j, k] = ∫∫ Ψ_i Ψ_j Ψ_k (triwave/tensor.h).

Indices are face basis indices b = row·2^L + col of the full-depth periodized pyramid in
PyWavelets' coeffs_to_array layout (docs/CONVENTIONS.md), so a coefficient vector is
``pywt.coeffs_to_array(pywt.wavedec2(img / 2**L, family, mode='periodization',
level=L))[0].ravel()``.  get() answers one entry, entries() all entries of a selection in
bulk (tw_tensor_foreach_batch: one call per 64 Ki entries, not per entry), block() one
stored block with its values viewed on the memory map when they are stored raw.
"""

import ctypes
import functools
import json
from typing import NamedTuple, Tuple

import numpy as np

from . import _lib
from ._errors import CorruptFileError, InvalidArgumentError
from ._handle import Handle, borrowed_array, index_arg
from ._lib import check, lib
from .container import Container, open_options, read_metadata

TYPES_2D = ("aa", "ad", "da", "dd")   # 2D block types (basis.h TW_BASIS_AA..DD)
TYPES_1D = ("phi", "psi")             # 1D factor kinds (basis.h TW_BASIS_PHI, PSI)
_FORMS = {1: "separable", 2: "materialized"}
_PRECISIONS = {1: "f64", 2: "f32"}


class BlockKey(NamedTuple):
    """Key of a tensor block: per slot i, j, k its type name and level."""
    dims: int                  # 1 = 1D factor block (separable), 2 = 2D block
    types: Tuple[str, str, str]
    levels: Tuple[int, int, int]


class TensorBlockInfo(NamedTuple):
    """One stored tensor block (tw_tensor_block_info)."""
    index: int
    key: BlockKey
    entries: int          # stored (canonical) entries
    chunks: int
    stored_bytes: int
    decoded_bytes: int
    prune: dict           # the generator's prune report of the block


class StoredBlock(NamedTuple):
    """A stored block decoded: canonical entries in stored order."""
    key: BlockKey
    idx: np.ndarray       # (n, 3) uint32: translates (dims 1) or face indices (dims 2)
    value: np.ndarray     # (n,) float64
    borrowed: bool        # True: value is a read-only view on the memory map


class EntryBlock(NamedTuple):
    """The entries of one 2D block of a selection (types and levels of slots i, j, k)."""
    types: Tuple[str, str, str]
    levels: Tuple[int, int, int]
    i: np.ndarray         # uint32 face indices of slot i
    j: np.ndarray
    k: np.ndarray
    value: np.ndarray     # float64


class Entries(NamedTuple):
    """All entries of a selection as four parallel arrays."""
    i: np.ndarray
    j: np.ndarray
    k: np.ndarray
    value: np.ndarray


def _key(k):
    """Returns the BlockKey of a tw_tensor_block_key."""
    names = TYPES_1D if k.dims == 1 else TYPES_2D
    return BlockKey(k.dims, tuple(names[t] if t < len(names) else str(t) for t in k.type),
                    tuple(k.level))


def _prune(s):
    """Returns a tw_prune_stats as a dict."""
    return {"kept": s.kept, "dropped": s.dropped, "kept_energy": s.kept_energy,
            "dropped_energy": s.dropped_energy, "max_dropped": s.max_dropped,
            "max_kept": s.max_kept, "skipped": s.skipped}


def _levels_arg(level, L):
    """Returns the inclusive level range (lo, hi) of the `level` argument of entries()."""
    if level is None:
        return 0, L - 1
    if isinstance(level, (tuple, list)):
        if len(level) != 2:
            raise InvalidArgumentError("level: want an int or a (min, max) pair, got %r"
                                       % (level,))
        lo, hi = int(level[0]), int(level[1])
    else:
        lo = hi = int(level)
    if not 0 <= lo <= hi <= L - 1:
        raise InvalidArgumentError("level %r: the tensor has block levels 0..%d (L = %d)"
                                   % (level, L - 1, L))
    return lo, hi


def _types_arg(types):
    """Returns the 2D type bit mask of the `types` argument of entries()."""
    if types is None:
        return 0x0F
    if isinstance(types, str):
        types = [t for t in types.split(",") if t]
    mask = 0
    for t in types:
        if t not in TYPES_2D:
            raise InvalidArgumentError("types: %r is not one of aa, ad, da, dd" % (t,))
        mask |= 1 << TYPES_2D.index(t)
    if not mask:
        raise InvalidArgumentError("types: empty list")
    return mask


def selection(level, types, L):
    """The one mapping from entries()' arguments to a tw_tensor_select: every (level, type)
    pair of the level range and type set, in each of the three slots (as twinfo --level/--type;
    pairs that cannot occur, aa above level 0, are refused by tw_tensor_select_add and so
    left out)."""
    lo, hi = _levels_arg(level, L)
    mask = _types_arg(types)
    sel = _lib.TensorSelect()
    lib().tw_tensor_select_none(ctypes.byref(sel))
    for s in range(3):
        for lv in range(lo, hi + 1):
            for ty in range(4):
                if mask >> ty & 1:
                    lib().tw_tensor_select_add(ctypes.byref(sel), s, lv, ty)
    return sel


def decode_face_index(L, b):
    """Returns (level, type) arrays of face indices b (basis.h): b = 0 is aa at level 0;
    otherwise l = floor(log2 max(row, col)), s = 2^l, and the type is ad (row < s), da
    (col < s) or dd."""
    b = np.asarray(b, np.int64)
    row, col = b >> L, b & ((1 << L) - 1)
    m = np.maximum(row, col)
    level = np.where(m > 0, np.frexp(np.maximum(m, 1).astype(np.float64))[1] - 1, 0)
    s = np.left_shift(1, level)
    typ = np.where(m == 0, 0, np.where(row < s, 1, np.where(col < s, 2, 3)))
    return level.astype(np.int64), typ.astype(np.int64)


@functools.lru_cache(maxsize=4)
def _slot_codes(L):
    """Returns level·4 + type of every face index of level L (uint16, 4^L entries)."""
    lv, ty = decode_face_index(L, np.arange(1 << (2 * L)))
    return (lv * 4 + ty).astype(np.uint16)


def _group(L, idx, val):
    """Splits entries (idx (n,3), val) into EntryBlocks by 2D block, in key order
    (tw_tensor_block_key_pack), each keeping the iteration order of its entries.  A slot's
    code level·4 + type is below 40 (L <= 10), so a block's three codes fit one uint16,
    which NumPy's stable sort orders by radix sort."""
    if len(val) == 0:
        return []
    code = _slot_codes(L)
    c = [code[idx[:, s]] for s in range(3)]
    key = (c[0] * 40 + c[1]) * 40 + c[2]
    order = np.argsort(key, kind="stable")
    cols = [idx[order, s] for s in range(3)]
    vals = val[order]
    sk = key[order]
    cuts = np.concatenate(([0], np.flatnonzero(np.diff(sk)) + 1, [len(sk)]))
    out = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        codes = [int(c[s][order[a]]) for s in range(3)]
        levels, types = tuple(x >> 2 for x in codes), tuple(TYPES_2D[x & 3] for x in codes)
        out.append(EntryBlock(types, levels, cols[0][a:b], cols[1][a:b], cols[2][a:b],
                              vals[a:b]))
    out.sort(key=lambda e: (e.levels, [TYPES_2D.index(t) for t in e.types]))
    return out


class Tensor(Handle):
    """An open tensor file.  ``len(t)`` is the number of stored tensor blocks, iterating
    yields their TensorBlockInfo; ``t[i, j, k]`` is ``t.get(i, j, k)``."""

    _kind = "tensor"

    def __init__(self, path, verify_checksums=True):
        L = lib()
        err = _lib.TwError()
        out = ctypes.c_void_p()
        opt = open_options(verify_checksums)
        check(L.tw_tensor_open(str(path).encode(), ctypes.byref(opt), ctypes.byref(out),
                               ctypes.byref(err)), err)
        self._adopt(out.value, L.tw_tensor_release, str(path))

    # ---- what the file is -----------------------------------------------------------
    @property
    def levels(self):
        """L: faces are 2^L × 2^L, face indices run over 0..4^L-1."""
        return lib().tw_tensor_levels(self._p())

    @property
    def shape(self):
        """(4^L, 4^L, 4^L)."""
        n = 1 << (2 * self.levels)
        return (n, n, n)

    @property
    def form(self):
        """"separable" (1D factor blocks) or "materialized" (2D blocks)."""
        return _FORMS.get(lib().tw_tensor_get_form(self._p()), "?")

    @property
    def precision(self):
        """Stored value type: "f64" or "f32"."""
        return _PRECISIONS.get(lib().tw_tensor_get_precision(self._p()), "?")

    @property
    def eps(self):
        """The prune threshold ε (entries with |C| <= ε are absent)."""
        return lib().tw_tensor_eps(self._p())

    def _family(self, s):
        """Returns the borrowed tw_family pointer of slot s."""
        return lib().tw_tensor_family(self._p(), s)

    @property
    def families(self):
        """The three family names (slots i, j, k)."""
        return tuple(lib().tw_family_name(self._family(s)).decode() for s in range(3))

    @property
    def filters(self):
        """The three low-pass reconstruction filters (PyWavelets rec_lo), float64 copies."""
        L = lib()
        out = []
        for s in range(3):
            f = self._family(s)
            n = L.tw_family_length(f)
            out.append(np.ctypeslib.as_array(L.tw_family_rec_lo(f), (n,)).copy())
        return tuple(out)

    @property
    def symmetry(self):
        """TW_SYM_* flags: 1 = i,j swap, 2 = j,k, 4 = i,k, 7 = all three families equal."""
        return lib().tw_tensor_symmetry(self._p())

    @property
    def shard(self):
        """(shard index, shard count); (0, 1) for a whole tensor."""
        i, n = ctypes.c_uint32(), ctypes.c_uint32()
        lib().tw_tensor_shard(self._p(), ctypes.byref(i), ctypes.byref(n))
        return i.value, n.value

    @property
    def placement(self):
        """The recorded placement of the finest scaling functions, or None."""
        s = lib().tw_tensor_placement(self._p())
        return s.decode() if s is not None else None

    @property
    def writer_version(self):
        """The library version that wrote the file."""
        return lib().tw_tensor_writer_version(self._p()).decode()

    @property
    def params_json(self):
        """The stored creation parameters as JSON text, or None."""
        s = lib().tw_tensor_params_json(self._p())
        return s.decode("utf-8", "replace") if s is not None else None

    @property
    def params(self):
        """The stored creation parameters as a dict ({} when none); CorruptFileError when
        the stored text is not a JSON object."""
        text = self.params_json
        if text is None:
            return {}
        try:
            v = json.loads(text)
        except ValueError as e:
            raise CorruptFileError("%s: tensor.params_json is not JSON: %s" % (self._path, e))
        if not isinstance(v, dict):
            raise CorruptFileError("%s: tensor.params_json is not a JSON object" % self._path)
        return v

    @property
    def metadata(self):
        """All metadata entries of the file as a dict."""
        return read_metadata(lib().tw_tensor_container(self._p()))

    @property
    def prune(self):
        """The prune report summed over all blocks (dict)."""
        s = _lib.PruneStats()
        lib().tw_tensor_prune_totals(self._p(), ctypes.byref(s))
        return _prune(s)

    @property
    def bytes_decompressed(self):
        """Decoded bytes delivered so far by this handle's container."""
        return lib().tw_tensor_bytes_decompressed(self._p())

    @property
    def container(self):
        """The file as a Container (its own reference: closing either leaves the other)."""
        L = lib()
        c = L.tw_container_retain(L.tw_tensor_container(self._p()))
        return Container(self._path, _ptr=c)

    def verify(self):
        """Checks every checksum and tensor invariant; raises CorruptFileError if one fails."""
        err = _lib.TwError()
        check(lib().tw_tensor_verify(self._p(), ctypes.byref(err)), err)

    # ---- stored blocks -----------------------------------------------------------------
    def __len__(self):
        return lib().tw_tensor_block_count(self._p())

    def __iter__(self):
        for b in range(len(self)):
            yield self.block_info(b)

    def block_info(self, b):
        """Returns the TensorBlockInfo of stored block b (key order)."""
        p = self._p()
        b = index_arg(b, lib().tw_tensor_block_count(p), "tensor block")
        info = _lib.TensorBlockInfo()
        check(lib().tw_tensor_block_info_at(p, b, ctypes.byref(info)), what="tensor block")
        return TensorBlockInfo(b, _key(info.key), info.entries, info.chunks,
                               info.stored_bytes, info.decoded_bytes, _prune(info.stats))

    def block(self, b):
        """Returns stored block b decoded (StoredBlock): indices copied, values a read-only
        view on the memory map when stored as one raw f64 stream (borrowed = True), else a
        copy."""
        info = self.block_info(b)
        L = lib()
        p = self._p()
        d = _lib.TensorBlockData()
        err = _lib.TwError()
        check(L.tw_tensor_block_load(p, b, ctypes.byref(d), ctypes.byref(err)), err)
        try:
            n = d.n
            idx = np.ctypeslib.as_array(d.idx, (n, 3)).copy() if n else np.empty((0, 3), np.uint32)
            if d.value_borrowed:
                c = L.tw_tensor_container(p)
                addr = ctypes.cast(d.value, ctypes.c_void_p).value
                val = borrowed_array(c, L.tw_container_retain, L.tw_container_release, addr,
                                     (n,), np.float64)
            else:
                val = np.ctypeslib.as_array(d.value, (n,)).copy() if n else np.empty(0)
            return StoredBlock(info.key, idx, val, bool(d.value_borrowed))
        finally:
            L.tw_tensor_block_data_free(ctypes.byref(d))

    # ---- entries -----------------------------------------------------------------------
    def get(self, i, j, k):
        """Returns C[i, j, k] for face indices in any order (0.0 when not stored);
        RangeError for an index >= 4^L."""
        p = self._p()
        lim = 1 << 32
        i, j, k = (index_arg(x, lim, "face index") for x in (i, j, k))
        v = ctypes.c_double()
        err = _lib.TwError()
        check(lib().tw_tensor_get(p, i, j, k, ctypes.byref(v), ctypes.byref(err)), err)
        return v.value

    def __getitem__(self, ijk):
        if not isinstance(ijk, tuple) or len(ijk) != 3:
            raise TypeError("index a tensor with three face indices: t[i, j, k]")
        return self.get(*ijk)

    def entries(self, level=None, types=None, canonical=False, merge=False, batch=1 << 16):
        """Returns the entries of the 2D blocks whose three slots all have a level in
        `level` (an int or an inclusive (min, max) pair) and a type in `types` ("aa,dd" or
        a list of aa/ad/da/dd), every permutation (canonical=False, as twinfo --dump) or only
        canonical ones: a list of EntryBlock, one per 2D block in key order, or with
        merge=True one Entries of four arrays in iteration order.  Values equal
        tw_tensor_foreach's (and so twinfo --dump's) bit for bit."""
        p = self._p()
        sel = selection(level, types, self.levels)
        batch = index_arg(batch, 1 << 30, "batch") or 1
        idx = np.empty((batch, 3), np.uint32)
        val = np.empty(batch, np.float64)
        parts_i, parts_v, failure = [], [], []

        def deliver(_user, n):
            try:
                parts_i.append(idx[:n].copy())
                parts_v.append(val[:n].copy())
                return 0
            except BaseException as e:  # noqa: B902 - re-raised below, outside C
                failure.append(e)
                return 1

        fn = _lib.BATCH_FN(deliver)
        err = _lib.TwError()
        rc = lib().tw_tensor_foreach_batch(
            p, ctypes.byref(sel), 0 if canonical else 1,
            idx.ctypes.data_as(ctypes.POINTER(ctypes.c_uint32)),
            val.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), batch, fn, None,
            ctypes.byref(err))
        if failure:
            raise failure[0]
        check(rc, err)
        all_i = np.concatenate(parts_i) if parts_i else np.empty((0, 3), np.uint32)
        all_v = np.concatenate(parts_v) if parts_v else np.empty(0)
        if merge:
            return Entries(all_i[:, 0].copy(), all_i[:, 1].copy(), all_i[:, 2].copy(), all_v)
        return _group(self.levels, all_i, all_v)
