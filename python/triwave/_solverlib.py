"""Finding and loading libtriwave-solver.so (the public solver API: triwave/render.h,
triwave/refine.h), and the ctypes declarations of the calls render.py and refine.py make.

Lookup order (solver_library_path), as _lib.py does for libtriwave.so:
  1. the TRIWAVE_SOLVER_LIBRARY environment variable (a path to the .so; an error if wrong);
  2. the installed location: the LIBDIR that ``make install`` wrote into _install.py;
  3. for the copy in a source tree (no _install.py), that tree's
     build/libtriwave-solver.so.0.
The library carries its own private copy of the format code, so no handle of libtriwave.so
(a Scene, a Tensor) is ever passed to it: it takes paths and arrays.  The structs below
mirror include/triwave/render.h and refine.h field for field (x86-64 System V layout).
"""

import ctypes
import threading

from ._lib import TwError, candidates, load_first  # TwError: the same tw_error layout

SONAME = "libtriwave-solver.so.0"

c_u8, c_u32, c_u64 = ctypes.c_uint8, ctypes.c_uint32, ctypes.c_uint64
c_int, c_uint, c_long = ctypes.c_int, ctypes.c_uint, ctypes.c_long
c_double, c_float, c_size = ctypes.c_double, ctypes.c_float, ctypes.c_size_t
c_void_p, c_char_p = ctypes.c_void_p, ctypes.c_char_p
P = ctypes.POINTER

PROGRESS_FN = ctypes.CFUNCTYPE(c_int, c_void_p, c_u64, c_u64)


class RendererOptions(ctypes.Structure):
    _fields_ = [("size", c_size), ("threads", c_uint), ("budget_l", c_u64),
                ("budget_per_face", c_int), ("budget_v", c_u64), ("budget_rho", c_u64),
                ("budget_tree", c_int), ("eps", c_double), ("mem_bytes", c_u64),
                ("ref_sub", c_uint), ("clamp_negative", c_int), ("latlong_convention", c_int),
                ("progress", PROGRESS_FN), ("progress_user", c_void_p)]


class RendererInfo(ctypes.Structure):
    _fields_ = [("size", c_size), ("vertices", c_u64), ("triangles", c_u64), ("views", c_u32),
                ("domain", c_int), ("level", c_uint), ("reference_level", c_uint),
                ("family_v", ctypes.c_char * 256), ("family_rho", ctypes.c_char * 256),
                ("family_light", ctypes.c_char * 256), ("has_tensor", c_int)]


class RendererRequest(ctypes.Structure):
    _fields_ = [("size", c_size), ("path", c_int), ("view", c_u32), ("first_vertex", c_u64),
                ("end_vertex", c_u64)]


class RendererCamera(ctypes.Structure):
    _fields_ = [("eye", c_double * 3), ("target", c_double * 3), ("up", c_double * 3),
                ("fov_deg", c_double)]


class RendererStats(ctypes.Structure):
    _fields_ = [("size", c_size), ("path", c_int), ("setup_seconds", c_double),
                ("eval_seconds", c_double), ("total_seconds", c_double),
                ("vertices_evaluated", c_u64), ("light_kept", c_u64), ("nnz_v", c_u64),
                ("nnz_rho", c_u64), ("tensor_entries_visited", c_u64),
                ("tensor_entries_used", c_u64), ("negative_outputs", c_u64),
                ("min_output", c_double)]


class RefinerOptions(ctypes.Structure):
    _fields_ = [("size", c_size), ("method", c_int), ("tol_rule", c_int),
                ("rank_tol", c_double), ("rank_tol_sigma", c_double), ("kfold", c_uint),
                ("noise_sigma", c_double), ("noise_rel", c_double), ("lambda_", c_double),
                ("allow_negative", c_int), ("max_level", c_int), ("max_coeffs", c_size),
                ("budget_v", c_long), ("budget_rho", c_long), ("eps", c_double),
                ("image_width", c_uint), ("image_height", c_uint), ("clamp_negative", c_int),
                ("vertex_samples", c_int), ("subpixels", c_uint), ("background", c_int),
                ("background_stride", c_uint), ("merge_triangles", c_int), ("threads", c_uint),
                ("mem_mb", c_size), ("unobserved_prior", c_int)]


class RefinerStep(ctypes.Structure):
    _fields_ = [("size", c_size), ("step", c_uint), ("level", c_uint), ("offered", c_size),
                ("kept", c_size), ("columns", c_size), ("cond", c_double),
                ("residual", c_double), ("misfit", c_double)]


_E = P(TwError)
E = _E
# name: (restype, argtypes)
_PROTOTYPES = {
    "tw_renderer_open": (c_int, [c_char_p, c_char_p, P(RendererOptions), P(c_void_p), _E]),
    "tw_renderer_destroy": (None, [c_void_p]),
    "tw_renderer_set_options": (c_int, [c_void_p, P(RendererOptions), _E]),
    "tw_renderer_get_info": (c_int, [c_void_p, P(RendererInfo)]),
    "tw_renderer_set_light_file": (c_int, [c_void_p, c_char_p, _E]),
    "tw_renderer_set_light_latlong": (c_int, [c_void_p, P(ctypes.c_float), c_uint, c_uint, _E]),
    "tw_renderer_set_light_coeffs": (c_int, [c_void_p, c_int, c_uint, c_char_p, c_size,
                                             P(c_u32), P(c_double), _E]),
    "tw_renderer_vertices": (c_int, [c_void_p, P(RendererRequest), P(c_double), c_size,
                                     P(RendererStats), _E]),
    "tw_renderer_draw": (c_int, [c_void_p, c_u32, P(RendererCamera), P(c_double), c_size,
                                 c_uint, c_uint, P(ctypes.c_float), c_size, _E]),
    "tw_renderer_view_camera": (c_int, [c_void_p, c_u32, P(RendererCamera), _E]),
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


def solver_lib():
    """Returns the loaded libtriwave-solver (loading it on first use); raises
    LibraryNotFoundError naming every place tried."""
    global _loaded
    if _loaded is not None:
        return _loaded[0]
    with _lock:
        if _loaded is None:
            _loaded = load_first(candidates(SONAME, "TRIWAVE_SOLVER_LIBRARY"), _PROTOTYPES,
                                 "libtriwave-solver.so", "TRIWAVE_SOLVER_LIBRARY")
    return _loaded[0]


def solver_library_path():
    """Returns the path of the loaded libtriwave-solver.so (loading it if needed)."""
    solver_lib()
    return _loaded[1]
