"""Finding and loading libtriwave.so, and the ctypes declarations of the C API it uses.

Lookup order (library_path):
  1. the TRIWAVE_LIBRARY environment variable (a path to the .so; an error if it is wrong);
  2. the installed location: the LIBDIR that ``make install`` wrote into _install.py of
     the installed copy;
  3. for the copy in a source tree (no _install.py), that tree's build/libtriwave.so.0.
The first that exists is loaded once per process; if none does, LibraryNotFoundError names
every place tried.  The structs below mirror include/triwave/*.h field for field (x86-64
System V layout: C enums are 4-byte ints).
"""

import ctypes
import os
import threading

from ._errors import LibraryNotFoundError, error_for

SONAME = "libtriwave.so.0"

c_u8, c_u16, c_u32, c_u64 = ctypes.c_uint8, ctypes.c_uint16, ctypes.c_uint32, ctypes.c_uint64
c_i32, c_i64, c_int, c_double = ctypes.c_int32, ctypes.c_int64, ctypes.c_int, ctypes.c_double
c_size, c_void_p, c_char_p = ctypes.c_size_t, ctypes.c_void_p, ctypes.c_char_p
P = ctypes.POINTER


class TwError(ctypes.Structure):
    _fields_ = [("code", c_i32), ("message", ctypes.c_char * 512)]


class ContainerOpenOptions(ctypes.Structure):
    _fields_ = [("size", c_size), ("skip_block_hash", c_int)]


class ContainerBlockInfo(ctypes.Structure):
    _fields_ = [("kind", c_u16), ("key", c_u64), ("elem", c_int), ("codec", c_int),
                ("filter", c_int), ("count", c_u64), ("offset", c_u64),
                ("stored_size", c_u64), ("decoded_size", c_u64), ("hash", c_u64)]


class MetaEntry(ctypes.Structure):
    _fields_ = [("key", c_char_p), ("type", c_int), ("value", c_void_p), ("n", c_size)]


class TensorBlockKey(ctypes.Structure):
    _fields_ = [("dims", c_u8), ("type", c_u8 * 3), ("level", c_u8 * 3)]


class PruneStats(ctypes.Structure):
    _fields_ = [("kept", c_u64), ("dropped", c_u64), ("kept_energy", c_double),
                ("dropped_energy", c_double), ("max_dropped", c_double),
                ("max_kept", c_double), ("skipped", c_u32)]


class TensorBlockInfo(ctypes.Structure):
    _fields_ = [("key", TensorBlockKey), ("stats", PruneStats), ("entries", c_u64),
                ("chunks", c_u32), ("stored_bytes", c_u64), ("decoded_bytes", c_u64)]


class TensorBlockData(ctypes.Structure):
    _fields_ = [("n", c_size), ("idx", P(c_u32)), ("value", P(c_double)),
                ("value_borrowed", c_int), ("priv", c_void_p)]


class TensorSelect(ctypes.Structure):
    _fields_ = [("pairs", c_u64 * 3)]


class SceneCoeffs(ctypes.Structure):
    _fields_ = [("first_vertex", c_u64), ("vertex_count", c_u32), ("offsets", P(c_u64)),
                ("index", P(c_u32)), ("value", P(ctypes.c_float)), ("storage", c_void_p)]


class SceneReference(ctypes.Structure):
    _fields_ = [("first_vertex", c_u64), ("vertex_count", c_u32), ("texel_count", c_u64),
                ("escaped", P(c_u8)), ("storage", c_void_p)]


class SceneView(ctypes.Structure):
    _fields_ = [("eye", c_double * 3), ("target", c_double * 3), ("up", c_double * 3),
                ("fov_deg", c_double)]


class Brdf(ctypes.Structure):
    _fields_ = [("model", c_int), ("albedo", c_double), ("exponent", c_double),
                ("alpha", c_double), ("f0", c_double), ("abc_kd", c_double * 3),
                ("abc_a", c_double * 3), ("abc_b", c_double), ("abc_c", c_double),
                ("abc_ior", c_double), ("channel_weight", c_double * 3),
                ("material", ctypes.c_char * 64), ("spec", ctypes.c_char * 160)]


class KeepPolicy(ctypes.Structure):
    _fields_ = [("mode", c_int), ("count", c_u32), ("energy", c_double)]


class Domain(ctypes.Structure):
    _fields_ = [("kind", c_int), ("level", ctypes.c_uint)]


class SceneInfo(ctypes.Structure):
    _fields_ = [("size", c_size), ("vertex_count", c_u64), ("triangle_count", c_u64),
                ("domain", Domain), ("family_v", ctypes.c_char * 256),
                ("family_rho", ctypes.c_char * 256), ("brdf", Brdf), ("eye", c_double * 3),
                ("target", c_double * 3), ("up", c_double * 3), ("fov_deg", c_double),
                ("keep", KeepPolicy * 2), ("rays_per_texel", c_u32), ("brdf_samples", c_u32),
                ("ray_offset", c_double), ("seed", c_u64), ("reference_level", ctypes.c_uint),
                ("chunk_vertices", c_u32), ("nnz", c_u64 * 2), ("source", ctypes.c_char * 512),
                ("view_count", c_u32)]


class LightInfo(ctypes.Structure):
    _fields_ = [("size", c_size), ("domain", Domain), ("family", c_char_p),
                ("method", c_char_p), ("scene", c_char_p), ("tol_reason", c_char_p),
                ("rank", c_i64), ("frame", c_i64), ("tol", c_double), ("lambda_", c_double),
                ("cond", c_double), ("residual", c_double), ("sigma", c_double)]


BATCH_FN = ctypes.CFUNCTYPE(c_int, c_void_p, c_size)

# name: (restype, argtypes)
_PROTOTYPES = {
    "tw_result_string": (c_char_p, [c_i32]),
    "tw_version_string": (c_char_p, []),
    "tw_elem_size": (c_size, [c_int]),
    # container
    "tw_container_open": (c_i32, [c_char_p, P(ContainerOpenOptions), P(c_void_p), P(TwError)]),
    "tw_container_retain": (c_void_p, [c_void_p]),
    "tw_container_release": (None, [c_void_p]),
    "tw_container_path": (c_char_p, [c_void_p]),
    "tw_container_file_kind": (c_u32, [c_void_p]),
    "tw_container_version": (None, [c_void_p, P(ctypes.c_uint), P(ctypes.c_uint)]),
    "tw_container_file_size": (c_u64, [c_void_p]),
    "tw_container_block_count": (c_size, [c_void_p]),
    "tw_container_block_info_at": (c_i32, [c_void_p, c_size, P(ContainerBlockInfo)]),
    "tw_container_find": (c_i32, [c_void_p, c_u16, c_u64, P(c_size)]),
    "tw_container_block_read": (c_i32, [c_void_p, c_size, c_void_p, c_size, P(TwError)]),
    "tw_container_block_view": (c_i32, [c_void_p, c_size, P(c_void_p), P(TwError)]),
    "tw_container_verify": (c_i32, [c_void_p, P(TwError)]),
    "tw_container_meta_count": (c_size, [c_void_p]),
    "tw_container_meta_at": (c_i32, [c_void_p, c_size, P(MetaEntry)]),
    # families
    "tw_family_name": (c_char_p, [c_void_p]),
    "tw_family_length": (c_size, [c_void_p]),
    "tw_family_rec_lo": (P(c_double), [c_void_p]),
    # tensor
    "tw_tensor_open": (c_i32, [c_char_p, P(ContainerOpenOptions), P(c_void_p), P(TwError)]),
    "tw_tensor_retain": (c_void_p, [c_void_p]),
    "tw_tensor_release": (None, [c_void_p]),
    "tw_tensor_container": (c_void_p, [c_void_p]),
    "tw_tensor_get_form": (c_int, [c_void_p]),
    "tw_tensor_get_precision": (c_int, [c_void_p]),
    "tw_tensor_levels": (ctypes.c_uint, [c_void_p]),
    "tw_tensor_eps": (c_double, [c_void_p]),
    "tw_tensor_family": (c_void_p, [c_void_p, ctypes.c_uint]),
    "tw_tensor_symmetry": (ctypes.c_uint, [c_void_p]),
    "tw_tensor_prune_totals": (None, [c_void_p, P(PruneStats)]),
    "tw_tensor_shard": (None, [c_void_p, P(c_u32), P(c_u32)]),
    "tw_tensor_params_json": (c_char_p, [c_void_p]),
    "tw_tensor_placement": (c_char_p, [c_void_p]),
    "tw_tensor_writer_version": (c_char_p, [c_void_p]),
    "tw_tensor_block_count": (c_size, [c_void_p]),
    "tw_tensor_block_info_at": (c_i32, [c_void_p, c_size, P(TensorBlockInfo)]),
    "tw_tensor_block_load": (c_i32, [c_void_p, c_size, P(TensorBlockData), P(TwError)]),
    "tw_tensor_block_data_free": (None, [P(TensorBlockData)]),
    "tw_tensor_get": (c_i32, [c_void_p, c_u32, c_u32, c_u32, P(c_double), P(TwError)]),
    "tw_tensor_select_all": (None, [P(TensorSelect)]),
    "tw_tensor_select_none": (None, [P(TensorSelect)]),
    "tw_tensor_select_add": (c_i32, [P(TensorSelect), ctypes.c_uint, ctypes.c_uint, ctypes.c_uint]),
    "tw_tensor_foreach_batch": (c_i32, [c_void_p, P(TensorSelect), c_int, P(c_u32),
                                        P(c_double), c_size, BATCH_FN, c_void_p, P(TwError)]),
    "tw_tensor_verify": (c_i32, [c_void_p, P(TwError)]),
    "tw_tensor_bytes_decompressed": (c_u64, [c_void_p]),
    # scene
    "tw_scene_open": (c_i32, [c_char_p, P(c_void_p), P(TwError)]),
    "tw_scene_retain": (c_void_p, [c_void_p]),
    "tw_scene_release": (None, [c_void_p]),
    "tw_scene_get_info": (c_i32, [c_void_p, P(SceneInfo)]),
    "tw_scene_view_count": (c_u32, [c_void_p]),
    "tw_scene_get_view": (c_i32, [c_void_p, c_u32, P(SceneView), P(TwError)]),
    "tw_scene_positions": (c_void_p, [c_void_p]),
    "tw_scene_normals": (c_void_p, [c_void_p]),
    "tw_scene_triangles": (c_void_p, [c_void_p]),
    "tw_scene_kept_energy": (c_void_p, [c_void_p, c_int]),
    "tw_scene_kept_energy_rho": (c_void_p, [c_void_p, c_u32]),
    "tw_scene_chunk_count": (c_u64, [c_void_p]),
    "tw_scene_load_coeffs": (c_i32, [c_void_p, c_int, c_u64, P(SceneCoeffs), P(TwError)]),
    "tw_scene_load_rho": (c_i32, [c_void_p, c_u32, c_u64, P(SceneCoeffs), P(TwError)]),
    "tw_scene_coeffs_free": (None, [P(SceneCoeffs)]),
    "tw_scene_load_reference": (c_i32, [c_void_p, c_u64, P(SceneReference), P(TwError)]),
    "tw_scene_reference_free": (None, [P(SceneReference)]),
    "tw_scene_bytes_decompressed": (c_u64, [c_void_p]),
    # light
    "tw_light_open": (c_i32, [c_char_p, P(c_void_p), P(TwError)]),
    "tw_light_destroy": (None, [c_void_p]),
    "tw_light_get_info": (c_i32, [c_void_p, P(LightInfo)]),
    "tw_light_count": (c_size, [c_void_p]),
    "tw_light_indices": (c_void_p, [c_void_p]),
    "tw_light_rgb": (c_void_p, [c_void_p]),
    # basis (used by the tests to check the module's own index decoding)
    "tw_basis2_decode": (c_i32, [ctypes.c_uint, c_u64, P(ctypes.c_uint), P(ctypes.c_uint),
                                 P(c_u64), P(c_u64)]),
}

_lock = threading.Lock()
_loaded = None  # (CDLL, path) once loaded


def candidates(soname, env_var):
    """Returns [(origin, path)] of shared library soname in lookup order (see the module
    docstring): the path in environment variable env_var alone when it is set, else the
    installed LIBDIR, else this source tree's build/."""
    env = os.environ.get(env_var)
    if env:
        return [(env_var, env)]
    try:
        from . import _install  # written by `make install` into the installed copy only
        return [("installed", os.path.join(_install.LIBDIR, soname))]
    except ImportError:
        here = os.path.dirname(os.path.abspath(__file__))
        return [("build tree", os.path.join(here, os.pardir, os.pardir, "build", soname))]


def load_first(places, prototypes, what, env_var):
    """Loads the first of places [(origin, path)] that exists and declares every function
    of prototypes {name: (restype, argtypes)} on it; returns (CDLL, path).  Raises
    LibraryNotFoundError naming every place tried (what: the library's name, env_var: the
    variable that names its path)."""
    tried = []
    for origin, path in places:
        path = os.path.normpath(path)
        if not os.path.exists(path):
            tried.append("%s: %s (no such file)" % (origin, path))
            continue
        try:
            cdll = ctypes.CDLL(path)
            for name, (res, args) in prototypes.items():
                fn = getattr(cdll, name)
                fn.restype, fn.argtypes = res, args
        except (OSError, AttributeError) as e:
            tried.append("%s: %s (%s)" % (origin, path, e))
            continue
        return cdll, path
    raise LibraryNotFoundError(
        "triwave: %s not found; tried %s. Set %s to the library's path, or build it (make) "
        "or install it (make install)." % (what, "; ".join(tried), env_var))


def lib():
    """Returns the loaded library (loading it on first use); raises LibraryNotFoundError."""
    global _loaded
    if _loaded is not None:
        return _loaded[0]
    with _lock:
        if _loaded is None:
            _loaded = load_first(candidates(SONAME, "TRIWAVE_LIBRARY"), _PROTOTYPES,
                                 "libtriwave.so", "TRIWAVE_LIBRARY")
    return _loaded[0]


def library_path():
    """Returns the path of the loaded libtriwave.so (loading it if needed)."""
    lib()
    return _loaded[1]


def check(rc, err=None, what=""):
    """Raises the TriwaveError subclass of tw_result rc (message from err, else the
    library's name of rc, prefixed by what) unless rc is TW_OK."""
    if rc == 0:
        return
    msg = ""
    if err is not None:
        msg = err.message.decode("utf-8", "replace")
    if not msg:
        msg = lib().tw_result_string(rc).decode()
        if what:
            msg = "%s: %s" % (what, msg)
    raise error_for(rc, msg)
