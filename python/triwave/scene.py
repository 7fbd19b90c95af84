"""Scene: a baked scene file (triwave/scene.h): a mesh with per-vertex visibility V and BRDF
slices ρ̃ (one per view) as sparse wavelet coefficient lists in CSR form.

Row r of a CSR holds vertex r's domain-wide basis indices (face·N² + b, strictly
increasing) and float32 values.  v() and rho(view) decode all chunks into one CSR;
iterating a Scene yields its chunks one by one (for scenes too large to decode at once).
The mesh arrays (positions, normals, triangles, kept energies) are read-only views of the
handle's memory that keep it alive (_handle.py).
"""

import ctypes
from typing import NamedTuple, Tuple

import numpy as np

from . import _lib
from ._handle import Handle, borrowed_array, index_arg
from ._lib import check, lib
from .container import Container

_DOMAINS = {1: "cube", 2: "octa"}
_KEEP = {0: "all", 1: "count", 2: "energy"}
_BRDF_MODELS = {1: "lambert", 2: "phong", 3: "blinn", 4: "ggx", 5: "merl-abc"}


class CSR(NamedTuple):
    """Per-vertex sparse coefficients: row r is index/value[offsets[r]:offsets[r+1]]."""
    offsets: np.ndarray   # (rows + 1,) uint64, offsets[0] = 0
    index: np.ndarray     # (nnz,) uint32 domain-wide basis indices
    value: np.ndarray     # (nnz,) float32

    @property
    def rows(self):
        """Number of rows (vertices)."""
        return len(self.offsets) - 1

    def row(self, r):
        """Returns (index, value) of row r (views into the arrays)."""
        a, b = int(self.offsets[r]), int(self.offsets[r + 1])
        return self.index[a:b], self.value[a:b]

    def to_dense(self, columns):
        """Returns the rows as a dense (rows, columns) float64 array."""
        out = np.zeros((self.rows, columns))
        rows = np.repeat(np.arange(self.rows), np.diff(self.offsets).astype(np.int64))
        out[rows, self.index.astype(np.int64)] = self.value
        return out


class View(NamedTuple):
    """One camera of a scene."""
    eye: Tuple[float, float, float]
    target: Tuple[float, float, float]
    up: Tuple[float, float, float]
    fov_deg: float


class SceneChunk(NamedTuple):
    """Chunk of consecutive vertices: V and ρ̃ of each view as CSR (row 0 = first_vertex)."""
    first_vertex: int
    v: CSR
    rho: Tuple[CSR, ...]


def _csr_of(c):
    """Copies a tw_scene_coeffs into a CSR."""
    rows = c.vertex_count
    offsets = np.ctypeslib.as_array(c.offsets, (rows + 1,)).copy()
    nnz = int(offsets[-1])
    if nnz:
        index = np.ctypeslib.as_array(c.index, (nnz,)).copy()
        value = np.ctypeslib.as_array(c.value, (nnz,)).copy()
    else:
        index, value = np.empty(0, np.uint32), np.empty(0, np.float32)
    return CSR(offsets, index, value)


def _concat(parts):
    """Joins CSR chunks of consecutive rows into one CSR."""
    if not parts:
        return CSR(np.zeros(1, np.uint64), np.empty(0, np.uint32), np.empty(0, np.float32))
    offs, base = [np.zeros(1, np.uint64)], np.uint64(0)
    for p in parts:
        offs.append(p.offsets[1:] + base)
        base = base + p.offsets[-1]
    return CSR(np.concatenate(offs), np.concatenate([p.index for p in parts]),
               np.concatenate([p.value for p in parts]))


def _vec(a):
    """Returns a C double[3] as a tuple of floats."""
    return tuple(float(x) for x in a)


class Scene(Handle):
    """An open scene file.  ``len(s)`` is the number of vertex chunks; iterating yields
    each SceneChunk (V and ρ̃ of every view) in vertex order."""

    _kind = "scene"

    def __init__(self, path):
        L = lib()
        err = _lib.TwError()
        out = ctypes.c_void_p()
        check(L.tw_scene_open(str(path).encode(), ctypes.byref(out), ctypes.byref(err)), err)
        self._adopt(out.value, L.tw_scene_release, str(path))

    def _info(self):
        """Returns the tw_scene_info struct of the open scene."""
        info = _lib.SceneInfo()
        info.size = ctypes.sizeof(info)
        check(lib().tw_scene_get_info(self._p(), ctypes.byref(info)), what="scene info")
        return info

    @property
    def info(self):
        """The bake settings (tw_scene_info) as a dict."""
        i = self._info()
        b = i.brdf
        return {
            "vertex_count": i.vertex_count, "triangle_count": i.triangle_count,
            "domain": _DOMAINS.get(i.domain.kind, i.domain.kind), "level": i.domain.level,
            "family_v": i.family_v.decode(), "family_rho": i.family_rho.decode(),
            "brdf": {"model": _BRDF_MODELS.get(b.model, b.model), "spec": b.spec.decode(),
                     "albedo": b.albedo, "exponent": b.exponent, "alpha": b.alpha, "f0": b.f0,
                     "material": b.material.decode()},
            "keep": [{"mode": _KEEP.get(k.mode, k.mode), "count": k.count, "energy": k.energy}
                     for k in i.keep],
            "rays_per_texel": i.rays_per_texel, "brdf_samples": i.brdf_samples,
            "ray_offset": i.ray_offset, "seed": i.seed, "reference_level": i.reference_level,
            "chunk_vertices": i.chunk_vertices, "nnz": [i.nnz[0], i.nnz[1]],
            "source": i.source.decode("utf-8", "replace"), "view_count": i.view_count,
        }

    @property
    def vertex_count(self):
        """Vertices of the mesh (rows of V and ρ̃)."""
        return self._info().vertex_count

    @property
    def triangle_count(self):
        """Triangles of the mesh."""
        return self._info().triangle_count

    @property
    def views(self):
        """The cameras, view 0 first (list of View)."""
        L = lib()
        p = self._p()
        out = []
        for k in range(L.tw_scene_view_count(p)):
            v = _lib.SceneView()
            err = _lib.TwError()
            check(L.tw_scene_get_view(p, k, ctypes.byref(v), ctypes.byref(err)), err)
            out.append(View(_vec(v.eye), _vec(v.target), _vec(v.up), v.fov_deg))
        return out

    @property
    def container(self):
        """The file as a Container (its own handle on the same file)."""
        return Container(self._path)

    @property
    def bytes_decompressed(self):
        """Bytes decompressed by this handle so far."""
        return lib().tw_scene_bytes_decompressed(self._p())

    # ---- mesh (views of the handle's memory) -------------------------------------------
    def _borrow(self, addr, shape, dtype):
        """Returns a read-only array at addr of the scene's memory that keeps it alive."""
        L = lib()
        return borrowed_array(self._p(), L.tw_scene_retain, L.tw_scene_release, addr, shape,
                              dtype)

    @property
    def positions(self):
        """(vertices, 3) float32 positions (read-only view)."""
        return self._borrow(lib().tw_scene_positions(self._p()), (self.vertex_count, 3),
                            np.float32)

    @property
    def normals(self):
        """(vertices, 3) float32 unit normals (read-only view)."""
        return self._borrow(lib().tw_scene_normals(self._p()), (self.vertex_count, 3),
                            np.float32)

    @property
    def triangles(self):
        """(triangles, 3) uint32 vertex indices (read-only view)."""
        return self._borrow(lib().tw_scene_triangles(self._p()), (self.triangle_count, 3),
                            np.uint32)

    def kept_energy(self, signal="v", view=0):
        """Per-vertex kept energy fraction of V (signal "v") or of ρ̃ of `view` ("rho")."""
        p = self._p()
        if signal == "v":
            addr = lib().tw_scene_kept_energy(p, 0)
        elif signal == "rho":
            view = index_arg(view, lib().tw_scene_view_count(p), "view")
            addr = lib().tw_scene_kept_energy_rho(p, view)
        else:
            raise ValueError("signal must be 'v' or 'rho', not %r" % (signal,))
        return self._borrow(addr, (self.vertex_count,), np.float32)

    # ---- coefficients ------------------------------------------------------------------
    def __len__(self):
        return lib().tw_scene_chunk_count(self._p())

    def _load(self, signal, view, chunk):
        """Returns chunk `chunk` of V (signal "v") or of ρ̃ of `view` as a CSR copy."""
        L = lib()
        c = _lib.SceneCoeffs()
        err = _lib.TwError()
        if signal == "v":
            rc = L.tw_scene_load_coeffs(self._p(), 0, chunk, ctypes.byref(c), ctypes.byref(err))
        else:
            rc = L.tw_scene_load_rho(self._p(), view, chunk, ctypes.byref(c), ctypes.byref(err))
        try:
            check(rc, err)
            return _csr_of(c)
        finally:
            L.tw_scene_coeffs_free(ctypes.byref(c))

    def chunk(self, chunk):
        """Returns SceneChunk `chunk` (V and ρ̃ of every view)."""
        p = self._p()
        chunk = index_arg(chunk, lib().tw_scene_chunk_count(p), "chunk")
        nv = lib().tw_scene_view_count(p)
        v = self._load("v", 0, chunk)
        rho = tuple(self._load("rho", k, chunk) for k in range(nv))
        first = chunk * self._info().chunk_vertices
        return SceneChunk(first, v, rho)

    def __iter__(self):
        for c in range(len(self)):
            yield self.chunk(c)

    def v(self):
        """Returns the visibility coefficients of every vertex as one CSR."""
        return _concat([self._load("v", 0, c) for c in range(len(self))])

    def rho(self, view=0):
        """Returns the ρ̃ coefficients of every vertex in `view` as one CSR."""
        view = index_arg(view, lib().tw_scene_view_count(self._p()), "view")
        return _concat([self._load("rho", view, c) for c in range(len(self))])

    def reference(self):
        """Returns the reference visibility, (vertices, texels) uint8 (escaped fraction ×
        255); NotFoundError when the scene stores none."""
        L = lib()
        rows = []
        for c in range(len(self)):
            r = _lib.SceneReference()
            err = _lib.TwError()
            rc = L.tw_scene_load_reference(self._p(), c, ctypes.byref(r), ctypes.byref(err))
            try:
                check(rc, err)
                shape = (r.vertex_count, r.texel_count)
                rows.append(np.ctypeslib.as_array(r.escaped, (shape[0] * shape[1],))
                            .reshape(shape).copy())
            finally:
                L.tw_scene_reference_free(ctypes.byref(r))
        return np.concatenate(rows) if rows else np.empty((0, 0), np.uint8)
