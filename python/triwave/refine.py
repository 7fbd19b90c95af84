"""Recovering an environment light from observations of a baked scene: ``triwave.refine``,
over the public inverse API of libtriwave-solver (include/triwave/refine.h, _solverlib.py).

The numbers are those of ``twsolve refine`` on the same inputs, bit for bit: the library
sets the problem up, refines and measures with the very code the CLI runs.  Observations go
in as files or NumPy arrays and the light comes out as NumPy arrays (copies the caller owns).
"""

import ctypes
import os

import numpy as np

from . import _solverlib
from ._errors import InvalidArgumentError, error_for
from ._lib import TwError
from ._solverlib import solver_lib

__all__ = ["refine", "RefineResult", "METHODS"]

METHODS = {"data": 0, "rank": 1, "full": 2, "tikhonov": 3, "magnitude": 4, "gradient": 5}
_TOL_RULES = {"auto": 0, "fixed": 1, "kfold": 2}
_DOMAINS = {1: "cube", 2: "octa"}


def _check(rc, err, what):
    """Raises the TriwaveError subclass of tw_result rc with the library's message."""
    if rc != 0:
        msg = err.message.decode("utf-8", "replace") if err is not None else ""
        raise error_for(rc, msg or "%s failed (tw_result %d)" % (what, rc))


class RefineResult:
    """A recovered light: ``indices`` (n,) uint32 domain-wide indices face·N² + b ascending,
    ``rgb`` (n, 3) float64 coefficients, ``latlong`` (width/2, width, 3) float32 (OpenEXR
    lat-long axes, row 0 at the top: the image of ``twsolve refine -o``), ``texels``
    (faces, N, N, 3) float32 on the light's own domain, ``heldout`` {view: relative RMS of
    the held-out view re-rendered under the light}, ``steps`` (a list of dicts), and the fit:
    ``rank``, ``cond``, ``residual``, ``tol``, ``lambda_``, ``sigma``; ``domain`` ("cube" or
    "octa") and ``level`` (N = 2^level)."""

    def __init__(self, lib, res, width):
        n = lib.tw_refiner_result_count(res)
        u32, f64 = ctypes.POINTER(ctypes.c_uint32), ctypes.POINTER(ctypes.c_double)
        self.indices = np.ctypeslib.as_array(ctypes.cast(
            lib.tw_refiner_result_indices(res), u32), (n,)).copy() if n else \
            np.empty(0, np.uint32)
        self.rgb = np.ctypeslib.as_array(ctypes.cast(
            lib.tw_refiner_result_rgb(res), f64), (n, 3)).copy() if n else np.empty((0, 3))
        kind, level, faces = ctypes.c_int(), ctypes.c_uint(), ctypes.c_uint()
        lib.tw_refiner_result_domain(res, ctypes.byref(kind), ctypes.byref(level),
                                     ctypes.byref(faces))
        self.domain, self.level = _DOMAINS.get(kind.value, kind.value), level.value
        side = 1 << self.level
        rank = ctypes.c_size_t()
        fit = [ctypes.c_double() for _ in range(5)]
        lib.tw_refiner_result_fit(res, ctypes.byref(rank), *[ctypes.byref(x) for x in fit])
        self.rank = rank.value
        self.cond, self.residual, self.tol, self.lambda_, self.sigma = [x.value for x in fit]
        self.steps = []
        for i in range(lib.tw_refiner_result_step_count(res)):
            st = _solverlib.RefinerStep(size=ctypes.sizeof(_solverlib.RefinerStep))
            lib.tw_refiner_result_step(res, i, ctypes.byref(st))
            self.steps.append({k: getattr(st, k) for k, _ in st._fields_ if k != "size"})
        self.heldout = {}
        for i in range(lib.tw_refiner_result_heldout_count(res)):
            view, rms = ctypes.c_uint(), ctypes.c_double()
            lib.tw_refiner_result_heldout(res, i, ctypes.byref(view), ctypes.byref(rms))
            self.heldout[view.value] = rms.value
        err = TwError()
        self.texels = np.empty((faces.value, side, side, 3), np.float32)
        _check(lib.tw_refiner_result_texels(res, self.texels.ctypes.data_as(
            ctypes.POINTER(ctypes.c_float)), self.texels.size, ctypes.byref(err)), err, "texels")
        self.latlong = np.empty((width // 2, width, 3), np.float32)
        _check(lib.tw_refiner_result_latlong(res, width, self.latlong.ctypes.data_as(
            ctypes.POINTER(ctypes.c_float)), self.latlong.size, ctypes.byref(err)), err,
            "latlong")

    def __len__(self):
        return len(self.indices)

    def __repr__(self):
        return "<triwave.RefineResult %d coefficients on %s L=%d, held-out %r>" % (
            len(self), self.domain, self.level, self.heldout)


def _items(obs):
    """Returns [(view, value)] of a dict {view: value} (in its order) or a sequence (view i =
    item i); None gives []."""
    if obs is None:
        return []
    if isinstance(obs, dict):
        return [(int(v), x) for v, x in obs.items()]
    return list(enumerate(obs))


# twsolve refine --unobserved-prior words → tw_refiner_prior (include/triwave/refine.h)
_PRIORS = {"zero": 0, "mean": 1, "none": 2}


def _options(lib, opts, image_size):
    """Returns the tw_refiner_options of the keyword options (names as twsolve refine's
    flags: method, rank_tol = "auto" | "kfold" | a number, noise_sigma, ...)."""
    o = _solverlib.RefinerOptions()
    lib.tw_refiner_options_init(ctypes.byref(o))
    if image_size is not None:
        o.image_width, o.image_height = int(image_size[0]), int(image_size[1])
    for k, v in opts.items():
        if k == "method":
            if v not in METHODS:
                raise InvalidArgumentError("method %r: want one of %s" % (v, ", ".join(METHODS)))
            o.method = METHODS[v]
        elif k == "rank_tol":
            if isinstance(v, str):
                if v not in ("auto", "kfold"):
                    raise InvalidArgumentError("rank_tol %r: want 'auto', 'kfold' or a "
                                               "number" % (v,))
                o.tol_rule = _TOL_RULES[v]
            else:
                o.tol_rule, o.rank_tol = _TOL_RULES["fixed"], float(v)
        elif k == "unobserved_prior":
            if v not in _PRIORS:
                raise InvalidArgumentError("unobserved_prior %r: want one of %s"
                                           % (v, ", ".join(_PRIORS)))
            o.unobserved_prior = _PRIORS[v]
        elif k in ("lambda", "lambda_"):
            o.lambda_ = float(v)
        elif k == "image_size":
            continue
        elif k in dict(o._fields_) and k != "size":
            setattr(o, k, v)
        else:
            raise InvalidArgumentError("refine: unknown option %r" % k)
    return o


def refine(scene, tensor=None, images=None, plys=None, vertices=None, pixels=None,
           transforms=None, held_out=(), width=256, light=None, image_size=None, **options):
    """Recovers the light of the baked scene at path `scene` (with the tensor at path
    `tensor`, or None for the Haar closed form) from its observations and returns a
    RefineResult.  Observations, each of one scene view, as a dict {view: value} (added in
    its order, which is the order of the system's rows) or a sequence (item i is view i):
      images     image files (EXR, HDR, PFM) of image_size = (width, height) pixels;
      plys       per-vertex PLY files;
      vertices   per-vertex radiance arrays (n, 3), n the scene's vertex count, or
                 (array, mask) with mask (n,) nonzero for an observed vertex;
      pixels     images in memory, (height, width, 4) RGBA or (height, width, 3) RGB float
                 arrays, row 0 at the top (image_size defaults to their shape);
      transforms the path of a NeRF / Blender transforms.json (frame i = view i).
    Views in held_out are kept out of the solve and measured (RefineResult.heldout).
    `width` is the width of RefineResult.latlong; `light` (a path) also writes the .twl light
    coefficient file ``twsolve refine --coeffs`` would write.  Other keyword options are
    those of twsolve refine (defaults the same): method ("data", "rank", "full",
    "tikhonov", "magnitude", "gradient"), rank_tol ("auto", "kfold" or a number),
    rank_tol_sigma, kfold, noise_sigma, noise_rel, lambda_, allow_negative, max_level,
    max_coeffs, budget_v, budget_rho, eps, clamp_negative, vertex_samples, subpixels,
    background, background_stride, merge_triangles, threads (0: all cores), mem_mb,
    unobserved_prior ("zero", "mean", "none").
    Raises the TriwaveError subclass of the library's refusal, with its message."""
    lib = solver_lib()
    pixels = _items(pixels)
    if image_size is None and pixels:
        h, w = np.shape(pixels[0][1])[:2]
        image_size = (w, h)
    o = _options(lib, options, image_size)
    err = TwError()
    rf = ctypes.c_void_p()
    _check(lib.tw_refiner_create(os.fsencode(scene), None if tensor is None else
                                 os.fsencode(tensor), ctypes.byref(o), ctypes.byref(rf),
                                 ctypes.byref(err)), err, "tw_refiner_create")
    held = set(int(v) for v in held_out)
    res = ctypes.c_void_p()
    try:
        for v, path in _items(images):
            _check(lib.tw_refiner_add_image(rf, os.fsencode(path), v, v in held,
                                            ctypes.byref(err)), err, "add_image")
        for v, path in _items(plys):
            _check(lib.tw_refiner_add_ply(rf, os.fsencode(path), v, v in held,
                                          ctypes.byref(err)), err, "add_ply")
        for v, x in _items(vertices):
            mask = None
            if isinstance(x, tuple):
                x, mask = x
            rgb = np.ascontiguousarray(x, np.float32)
            if rgb.ndim != 2 or rgb.shape[1] != 3:
                raise InvalidArgumentError("vertices of view %d: shape %r, want (n, 3)"
                                           % (v, rgb.shape))
            m = None if mask is None else np.ascontiguousarray(np.asarray(mask) != 0, np.uint8)
            if m is not None and m.shape != (rgb.shape[0],):
                raise InvalidArgumentError("mask of view %d: shape %r, want (%d,)"
                                           % (v, m.shape, rgb.shape[0]))
            _check(lib.tw_refiner_add_vertices(
                rf, v, rgb.ctypes.data_as(ctypes.POINTER(ctypes.c_float)), rgb.shape[0],
                None if m is None else m.ctypes.data_as(ctypes.POINTER(ctypes.c_uint8)),
                v in held, ctypes.byref(err)), err, "add_vertices")
        for v, x in pixels:
            a = np.asarray(x, np.float32)
            if a.ndim != 3 or a.shape[2] not in (3, 4):
                raise InvalidArgumentError("pixels of view %d: shape %r, want (h, w, 4) or "
                                           "(h, w, 3)" % (v, a.shape))
            if a.shape[2] == 3:
                a = np.concatenate([a, np.ones(a.shape[:2] + (1,), np.float32)], axis=2)
            a = np.ascontiguousarray(a)
            _check(lib.tw_refiner_add_pixels(
                rf, v, a.ctypes.data_as(ctypes.POINTER(ctypes.c_float)), a.shape[1],
                a.shape[0], v in held, ctypes.byref(err)), err, "add_pixels")
        if transforms is not None:
            hv = (ctypes.c_uint * max(1, len(held)))(*sorted(held))
            _check(lib.tw_refiner_add_transforms(rf, os.fsencode(transforms), hv, len(held),
                                                 ctypes.byref(err)), err, "add_transforms")
        _check(lib.tw_refiner_run(rf, ctypes.byref(res), ctypes.byref(err)), err, "run")
        out = RefineResult(lib, res, int(width))
        if light is not None:
            _check(lib.tw_refiner_result_write_light(res, os.fsencode(light),
                                                     ctypes.byref(err)), err, "write_light")
        return out
    finally:
        lib.tw_refiner_result_destroy(res)
        lib.tw_refiner_destroy(rf)
