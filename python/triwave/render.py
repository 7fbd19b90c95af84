"""Relighting baked scenes from Python over libtriwave-solver.so (include/triwave/render.h):
``triwave.render(...)`` for one call, ``triwave.Renderer`` to keep a scene open and render
it under many lights, views or budgets.  The numbers are the ones ``twsolve render`` writes
(the CLI runs the same library code); docs/PYTHON.md has an example.

Lights: a path (str or os.PathLike) to an environment map (EXR, HDR, PFM; lat-long or cube
strip, as ``twsolve render --light``); an (H, 2H, 3) array of lat-long RGB pixels, row 0 at
the top, in the axes of ``latlong_convention`` (docs/CONVENTIONS.md, "Lat-long maps"); or
wavelet coefficients: a triwave.Light (a .twl file) or a dict with "family", "level",
"indices" (ascending domain-wide indices face·4^level + b) and "rgb" ((n, 3)), optionally
"domain" ("cube"/"octa", default the scene's).

Every array returned is a copy the caller owns; the renderer copies what it is given.
"""

import ctypes
import os

import numpy as np

from . import _solverlib as _s
from ._errors import ClosedError, error_for

__all__ = ["Renderer", "render", "PATHS", "LATLONG_CONVENTIONS"]

PATHS = {None: 0, "tensor": 1, "haar": 2, "reference": 3}
_PATH_NAMES = {1: "tensor", 2: "haar", 3: "reference"}
LATLONG_CONVENTIONS = {"openexr": 0, "mitsuba": 1, "blender": 2, "pbrt": 3}
_DOMAINS = {"cube": 1, "octa": 2}
_DOMAIN_NAMES = {1: "cube", 2: "octa"}


def _check(rc, err):
    """Raises the TriwaveError subclass of rc with the library's message unless rc is 0."""
    if rc != 0:
        msg = err.message.decode("utf-8", "replace") or "tw_result %d" % rc
        raise error_for(rc, msg)


class Renderer:
    """An open baked scene (+ tensor) and its light: tw_renderer.

    Renderer(scene, tensor=None, threads=0, budget_l=0, budget_per_face=False, budget_v=0,
    budget_rho=0, budget_tree=False, eps=0.0, mem_mb=1024, ref_sub=1,
    clamp_negative=False, latlong_convention="openexr", progress=None)

    tensor None selects the Haar closed form (the scene must be baked in haar).  The options
    are those of ``twsolve render`` (--threads, --budget-l, ...; 0 = the CLI's default);
    progress, when given, is called as progress(done, total) and stops the reference path
    when it returns True.  Use as a context manager or call close()."""

    def __init__(self, scene, tensor=None, **options):
        L = _s.solver_lib()
        self._opt = self._options(**options)
        err = _s.TwError()
        out = ctypes.c_void_p()
        _check(L.tw_renderer_open(os.fsencode(scene),
                                  None if tensor is None else os.fsencode(tensor),
                                  ctypes.byref(self._opt), ctypes.byref(out),
                                  ctypes.byref(err)), err)
        self._ptr = out.value
        self._path = str(scene)
        info = _s.RendererInfo()
        info.size = ctypes.sizeof(info)
        _check(L.tw_renderer_get_info(self._ptr, ctypes.byref(info)), err)
        s = lambda b: b.decode("utf-8", "replace")  # noqa: E731
        self.info = {"vertices": info.vertices, "triangles": info.triangles,
                     "views": info.views, "domain": _DOMAIN_NAMES.get(info.domain, info.domain),
                     "level": info.level, "reference_level": info.reference_level,
                     "family_v": s(info.family_v), "family_rho": s(info.family_rho),
                     "family_light": s(info.family_light), "has_tensor": bool(info.has_tensor)}
        self.stats = None

    def _options(self, threads=0, budget_l=0, budget_per_face=False, budget_v=0,
                 budget_rho=0, budget_tree=False, eps=0.0, mem_mb=1024, ref_sub=1,
                 clamp_negative=False, latlong_convention="openexr", progress=None):
        """Returns the tw_renderer_options of the keyword options (validated by the C side;
        an unknown latlong_convention or a negative number is refused here)."""
        if latlong_convention not in LATLONG_CONVENTIONS:
            raise error_for(1, "latlong_convention %r is not one of %s"
                            % (latlong_convention, ", ".join(LATLONG_CONVENTIONS)))
        for name, v in (("threads", threads), ("budget_l", budget_l), ("budget_v", budget_v),
                        ("budget_rho", budget_rho), ("mem_mb", mem_mb), ("ref_sub", ref_sub)):
            if int(v) != v or v < 0:
                raise error_for(1, "%s = %r: a non-negative integer" % (name, v))
        o = _s.RendererOptions()
        o.size = ctypes.sizeof(o)
        o.threads, o.budget_l, o.budget_v, o.budget_rho = threads, budget_l, budget_v, budget_rho
        o.budget_per_face, o.budget_tree = bool(budget_per_face), bool(budget_tree)
        o.eps, o.mem_bytes, o.ref_sub = float(eps), int(mem_mb) << 20, ref_sub
        o.clamp_negative = bool(clamp_negative)
        o.latlong_convention = LATLONG_CONVENTIONS[latlong_convention]
        if progress is not None:
            self._progress = _s.PROGRESS_FN(lambda user, done, total: 1 if progress(done, total) else 0)
            o.progress = self._progress
        return o

    def _p(self):
        if self._ptr is None:
            raise ClosedError("%s: the renderer is closed" % self._path)
        return self._ptr

    def close(self):
        """Frees the C renderer; further use raises ClosedError.  Idempotent."""
        if getattr(self, "_ptr", None) is not None:
            _s.solver_lib().tw_renderer_destroy(self._ptr)
            self._ptr = None

    def __del__(self):
        self.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def set_options(self, **options):
        """Replaces the options (same keywords as the constructor; omitted ones default)."""
        opt = self._options(**options)
        err = _s.TwError()
        _check(_s.solver_lib().tw_renderer_set_options(self._p(), ctypes.byref(opt),
                                                       ctypes.byref(err)), err)
        self._opt = opt

    def set_light(self, light):
        """Sets the light: a path, an (H, 2H, 3) lat-long array, a triwave.Light or a dict of
        coefficients (module docstring).  A failure keeps the previous light."""
        L = _s.solver_lib()
        err = _s.TwError()
        if isinstance(light, (str, bytes, os.PathLike)):
            rc = L.tw_renderer_set_light_file(self._p(), os.fsencode(light), ctypes.byref(err))
        elif isinstance(light, np.ndarray):
            if light.ndim != 3 or light.shape[2] != 3:
                raise error_for(1, "a lat-long light is an (H, 2H, 3) array, not %s"
                                % (light.shape,))
            a = np.ascontiguousarray(light, dtype=np.float32)
            rc = L.tw_renderer_set_light_latlong(
                self._p(), a.ctypes.data_as(ctypes.POINTER(ctypes.c_float)), a.shape[1],
                a.shape[0], ctypes.byref(err))
        else:
            get = light.get if isinstance(light, dict) else lambda k, d=None: getattr(light, k, d)
            family, level = get("family"), get("level")
            if family is None or level is None or get("indices") is None or get("rgb") is None:
                raise error_for(1, "a coefficient light needs family, level, indices and rgb")
            dom = get("domain", None) or self.info["domain"]
            if dom not in _DOMAINS:
                raise error_for(1, "domain %r is not cube or octa" % (dom,))
            idx = np.ascontiguousarray(get("indices"), dtype=np.uint32).ravel()
            rgb = np.ascontiguousarray(get("rgb"), dtype=np.float64)
            if rgb.shape != (len(idx), 3):
                raise error_for(1, "rgb has shape %s, want (%d, 3) for %d indices"
                                % (rgb.shape, len(idx), len(idx)))
            rc = L.tw_renderer_set_light_coeffs(
                self._p(), _DOMAINS[dom], int(level), str(family).encode(), len(idx),
                idx.ctypes.data_as(ctypes.POINTER(ctypes.c_uint32)),
                rgb.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), ctypes.byref(err))
        _check(rc, err)

    @staticmethod
    def _request(path, view, vertex_range):
        if path not in PATHS:
            raise error_for(1, "path %r is not tensor, haar or reference" % (path,))
        q = _s.RendererRequest()
        q.size = ctypes.sizeof(q)
        q.path, q.view = PATHS[path], int(view)
        if vertex_range is not None:
            q.first_vertex, q.end_vertex = (int(x) for x in vertex_range)
            if q.end_vertex == 0:
                raise error_for(8, "vertex_range %r: the end must be above 0" % (vertex_range,))
        return q

    def vertices(self, path=None, view=0, vertex_range=None):
        """Returns the per-vertex radiance, an (n, 3) float64 array, of `path` ("tensor",
        "haar", "reference"; None: tensor when opened with one, else haar) for view `view`;
        vertex_range (a, b) renders vertices a..b-1 only (the others are 0).  The render's
        measurements go to self.stats (a dict)."""
        q = self._request(path, view, vertex_range)
        n = self.info["vertices"]
        out = np.zeros((n, 3), dtype=np.float64)
        st = _s.RendererStats()
        st.size = ctypes.sizeof(st)
        err = _s.TwError()
        _check(_s.solver_lib().tw_renderer_vertices(
            self._p(), ctypes.byref(q), out.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
            out.size, ctypes.byref(st), ctypes.byref(err)), err)
        self.stats = {name: getattr(st, name) for name, _ in st._fields_ if name != "size"}
        self.stats["path"] = _PATH_NAMES.get(st.path, st.path)
        return out

    def camera(self, view=0):
        """Returns view `view`'s camera as a dict eye, target, up (3-tuples), fov_deg."""
        cam = _s.RendererCamera()
        err = _s.TwError()
        _check(_s.solver_lib().tw_renderer_view_camera(self._p(), int(view), ctypes.byref(cam),
                                                       ctypes.byref(err)), err)
        return {"eye": tuple(cam.eye), "target": tuple(cam.target), "up": tuple(cam.up),
                "fov_deg": cam.fov_deg}

    def draw(self, rgb, width, height, view=0, camera=None):
        """Draws per-vertex radiance rgb ((n, 3)) as seen by view `view`'s camera (or
        `camera`, a dict as camera() returns) with twsolve render's rasterizer; returns an
        (height, width, 4) float32 image, RGB radiance and A = 1 where the mesh covers."""
        rgb = np.ascontiguousarray(rgb, dtype=np.float64)
        if rgb.shape != (self.info["vertices"], 3):
            raise error_for(1, "rgb has shape %s, want (%d, 3)" % (rgb.shape,
                                                                  self.info["vertices"]))
        img = np.zeros((int(height), int(width), 4), dtype=np.float32)
        cam = None
        if camera is not None:
            cam = _s.RendererCamera()
            cam.eye[:], cam.target[:] = camera["eye"], camera["target"]
            cam.up[:], cam.fov_deg = camera.get("up", (0, 1, 0)), camera["fov_deg"]
            cam = ctypes.byref(cam)
        err = _s.TwError()
        _check(_s.solver_lib().tw_renderer_draw(
            self._p(), int(view), cam, rgb.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
            rgb.size, int(width), int(height),
            img.ctypes.data_as(ctypes.POINTER(ctypes.c_float)), img.size, ctypes.byref(err)),
            err)
        return img

    def image(self, width, height, path=None, view=0, camera=None):
        """vertices(path, view) drawn by draw(): the relit scene as an (height, width, 4)
        float32 image (shading from view's baked rows; camera only places the image)."""
        return self.draw(self.vertices(path, view), width, height, view, camera)


def render(scene, light, tensor=None, path=None, view=0, vertex_range=None, image=None,
           camera=None, **options):
    """Relights a baked scene: returns the (n, 3) float64 per-vertex radiance, or with
    image=(width, height) the pair (vertices, (height, width, 4) float32 image).  scene and
    tensor are paths (tensor None: the Haar closed form); light as in the module docstring;
    the keyword options are Renderer's (twsolve render's flags)."""
    with Renderer(scene, tensor, **options) as r:
        r.set_light(light)
        rgb = r.vertices(path, view, vertex_range)
        if image is None:
            return rgb
        w, h = image
        return rgb, r.draw(rgb, w, h, view, camera)
