"""Finding and loading libtriwave-solver.so (the public solver API: triwave/refine.h), and
the ctypes declarations of the functions the module calls.

Lookup order (solver_library_path), as _lib.py does for libtriwave.so:
  1. the TRIWAVE_SOLVER_LIBRARY environment variable (a path to the .so);
  2. the installed location: the LIBDIR that ``make install`` wrote into _install.py;
  3. for the copy in a source tree, that tree's build/libtriwave-solver.so.0.
The library holds a private copy of the format code, so it never exchanges handles with
libtriwave.so: it takes paths and arrays.  Structs mirror include/triwave/refine.h (x86-64
System V layout: C enums are 4-byte ints)."""

import ctypes
import os
import threading

from ._errors import LibraryNotFoundError
from ._lib import TwError

SONAME = "libtriwave-solver.so.0"

c_u8, c_u32, c_int, c_uint = ctypes.c_uint8, ctypes.c_uint32, ctypes.c_int, ctypes.c_uint
c_size, c_long, c_double, c_float = ctypes.c_size_t, ctypes.c_long, ctypes.c_double, ctypes.c_float
c_void_p, c_char_p, P = ctypes.c_void_p, ctypes.c_char_p, ctypes.POINTER


class RefinerOptions(ctypes.Structure):
    _fields_ = [("size", c_size), ("method", c_int), ("tol_rule", c_int),
                ("rank_tol", c_double), ("rank_tol_sigma", c_double), ("kfold", c_uint),
                ("noise_sigma", c_double), ("noise_rel", c_double), ("lambda_", c_double),
                ("allow_negative", c_int), ("max_level", c_int), ("max_coeffs", c_size),
                ("budget_v", c_long), ("budget_rho", c_long), ("eps", c_double),
                ("image_width", c_uint), ("image_height", c_uint), ("clamp_negative", c_int),
                ("vertex_samples", c_int), ("subpixels", c_uint), ("background", c_int),
                ("background_stride", c_uint), ("merge_triangles", c_int), ("threads", c_uint),
                ("mem_mb", c_size)]


class RefinerStep(ctypes.Structure):
    _fields_ = [("size", c_size), ("step", c_uint), ("level", c_uint), ("offered", c_size),
                ("kept", c_size), ("columns", c_size), ("cond", c_double),
                ("residual", c_double), ("misfit", c_double)]


E = P(TwError)
_PROTOTYPES = {
    "tw_refiner_options_init": (None, [P(RefinerOptions)]),
    "tw_refiner_create": (c_int, [c_char_p, c_char_p, P(RefinerOptions), P(c_void_p), E]),
    "tw_refiner_destroy": (None, [c_void_p]),
    "tw_refiner_vertex_count": (c_size, [c_void_p]),
    "tw_refiner_view_count": (c_uint, [c_void_p]),
    "tw_refiner_add_image": (c_int, [c_void_p, c_char_p, c_uint, c_int, E]),
    "tw_refiner_add_ply": (c_int, [c_void_p, c_char_p, c_uint, c_int, E]),
    "tw_refiner_add_transforms": (c_int, [c_void_p, c_char_p, P(c_uint), c_size, E]),
    "tw_refiner_add_vertices": (c_int, [c_void_p, c_uint, P(c_float), c_size, P(c_u8), c_int, E]),
    "tw_refiner_add_pixels": (c_int, [c_void_p, c_uint, P(c_float), c_uint, c_uint, c_int, E]),
    "tw_refiner_run": (c_int, [c_void_p, P(c_void_p), E]),
    "tw_refiner_result_destroy": (None, [c_void_p]),
    "tw_refiner_result_count": (c_size, [c_void_p]),
    "tw_refiner_result_indices": (c_void_p, [c_void_p]),
    "tw_refiner_result_rgb": (c_void_p, [c_void_p]),
    "tw_refiner_result_domain": (c_int, [c_void_p, P(c_int), P(c_uint), P(c_uint)]),
    "tw_refiner_result_step_count": (c_size, [c_void_p]),
    "tw_refiner_result_step": (c_int, [c_void_p, c_size, P(RefinerStep)]),
    "tw_refiner_result_fit": (c_int, [c_void_p, P(c_size), P(c_double), P(c_double),
                                      P(c_double), P(c_double), P(c_double)]),
    "tw_refiner_result_heldout_count": (c_size, [c_void_p]),
    "tw_refiner_result_heldout": (c_int, [c_void_p, c_size, P(c_uint), P(c_double)]),
    "tw_refiner_result_texels": (c_int, [c_void_p, P(c_float), c_size, E]),
    "tw_refiner_result_latlong": (c_int, [c_void_p, c_uint, P(c_float), c_size, E]),
    "tw_refiner_result_write_light": (c_int, [c_void_p, c_char_p, E]),
}

_lock = threading.Lock()
_loaded = None  # (CDLL, path) once loaded


def _candidates():
    """Returns [(origin, path)] in lookup order (see the module docstring)."""
    env = os.environ.get("TRIWAVE_SOLVER_LIBRARY")
    if env:
        return [("TRIWAVE_SOLVER_LIBRARY", env)]
    try:
        from . import _install  # written by `make install` into the installed copy only
        return [("installed", os.path.join(_install.LIBDIR, SONAME))]
    except ImportError:
        here = os.path.dirname(os.path.abspath(__file__))
        return [("build tree", os.path.join(here, os.pardir, os.pardir, "build", SONAME))]


def solver_lib():
    """Returns the loaded libtriwave-solver (loading it on first use); raises
    LibraryNotFoundError naming every place tried."""
    global _loaded
    if _loaded is not None:
        return _loaded[0]
    with _lock:
        if _loaded is None:
            tried = []
            for origin, path in _candidates():
                path = os.path.normpath(path)
                if not os.path.exists(path):
                    tried.append("%s: %s (no such file)" % (origin, path))
                    continue
                try:
                    cdll = ctypes.CDLL(path)
                    for name, (res, args) in _PROTOTYPES.items():
                        fn = getattr(cdll, name)
                        fn.restype, fn.argtypes = res, args
                except (OSError, AttributeError) as e:
                    tried.append("%s: %s (%s)" % (origin, path, e))
                    continue
                _loaded = (cdll, path)
                break
            if _loaded is None:
                raise LibraryNotFoundError(
                    "triwave: libtriwave-solver.so not found; tried " + "; ".join(tried) +
                    ". Set TRIWAVE_SOLVER_LIBRARY to the library's path, or build it (make) "
                    "or install it (make install).")
    return _loaded[0]


def solver_library_path():
    """Returns the path of the loaded libtriwave-solver.so (loading it if needed)."""
    solver_lib()
    return _loaded[1]
