#!/usr/bin/python3
"""stability_tool.py — inputs and row arithmetic for the forward stability cases
(scripts/stability/forward_*.sh, docs/results/stability.md).  Standard library only.

    stability_tool.py light OUT.pfm W H ITEM...     lat-long PFM (rows bottom to top, as PFM)
        const:V          every pixel V (all channels)
        dir:X,Y,Z:V      the pixel containing direction (X,Y,Z) set to V
        pix:I,J:V        pixel column I, row J from the top set to V
        sun:X,Y,Z:K:L    add a one-pixel sun at (X,Y,Z) holding K x (the map's mean so far)
                         x (one level-L cube texel's solid angle) of energy
        sub:V            subtract V from every pixel (a sun alone: const:1 sun:... sub:1)
    stability_tool.py mesh OUT.obj KIND             OBJ text (see MESHES below)
    stability_tool.py row --group G --case C ...    one 16-field TAB row from render PLYs
    stability_tool.py ply-max PLY [A:B]             largest |value| of vertices A..B-1
    stability_tool.py slit-ref                      closed-form B of the slit mesh's probes
    stability_tool.py ggx-albedo ALPHA THETA [N]    GGX (f0 = 1) directional albedo, N x N points

Directions follow docs/CONVENTIONS.md (lat-long maps): longitude 0 looks down +Z, +pi/2 down
+X, latitude +pi/2 is +Y; the left image edge is longitude +pi, pixel edges tile the sphere.
"""
import argparse
import math
import struct
import sys


# ---- lights -------------------------------------------------------------------------------
def latlong_pixel(d, w, h):
    """The (column, row-from-top) of the edge-to-edge lat-long pixel containing direction d."""
    x, y, z = d
    n = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / n, y / n, z / n
    lon = math.atan2(x, z)
    lat = math.asin(max(-1.0, min(1.0, y)))
    i = min(w - 1, max(0, int(math.floor((math.pi - lon) / (2 * math.pi) * w))))
    j = min(h - 1, max(0, int(math.floor((math.pi / 2 - lat) / math.pi * h))))
    return i, j


def pixel_omega(j, w, h):
    """Solid angle of a pixel in row j (from the top) of a w x h lat-long map."""
    return 2 * math.pi / w * (math.cos(math.pi * j / h) - math.cos(math.pi * (j + 1) / h))


def cmd_light(a):
    w, h = int(a.w), int(a.h)
    img = [0.0] * (w * h)
    for item in a.items:
        kind, _, rest = item.partition(":")
        if kind == "const":
            img = [float(rest)] * (w * h)
        elif kind == "sun":
            # sun:X,Y,Z:K:L adds to the pixel containing (X,Y,Z) the energy of K x the map's
            # mean over one texel of level L (4 pi / (6 4^L) sr), whatever the pixel's size
            where, k, lev = rest.split(":")
            p = [float(t) for t in where.split(",")]
            i, j = latlong_pixel(p, w, h)
            mean = sum(img[r * w + c] * pixel_omega(r, w, h) for r in range(h) for c in range(w)) / (4 * math.pi)
            omega_t = 4 * math.pi / (6 * 4 ** int(lev))
            img[j * w + i] += float(k) * mean * omega_t / pixel_omega(j, w, h)
        elif kind == "sub":
            img = [x - float(rest) for x in img]
        elif kind in ("dir", "pix"):
            where, _, val = rest.rpartition(":")
            p = [float(t) for t in where.split(",")]
            if kind == "dir":
                i, j = latlong_pixel(p, w, h)
            else:
                i, j = int(p[0]), int(p[1])
            img[j * w + i] = float(val)
        else:
            sys.exit("stability_tool.py light: unknown item %r" % item)
    with open(a.out, "wb") as f:
        f.write(b"PF\n%d %d\n-1.0\n" % (w, h))
        for j in range(h - 1, -1, -1):          # PFM stores the bottom row first
            row = img[j * w:(j + 1) * w]
            f.write(struct.pack("<%df" % (3 * w), *[v for v in row for _ in range(3)]))


# ---- meshes -------------------------------------------------------------------------------
def box(lo, hi, inward=False):
    """12 triangles of an axis-aligned box, outward-facing unless inward."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    v = [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0),
         (x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)]
    quads = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (2, 3, 7, 6), (1, 2, 6, 5), (0, 4, 7, 3)]
    tris = []
    for a_, b, c, d in quads:
        t = [(a_, b, c), (a_, c, d)]
        if inward:
            t = [(p, r, q) for p, q, r in t]
        tris += t
    return v, tris


def grid(x0, x1, z0, z1, n, y=0.0):
    """An (n+1)^2-vertex grid in the plane y, normal +Y."""
    v, t = [], []
    for j in range(n + 1):
        for i in range(n + 1):
            v.append((x0 + (x1 - x0) * i / n, y, z0 + (z1 - z0) * j / n))
    for j in range(n):
        for i in range(n):
            a_ = j * (n + 1) + i
            t += [(a_, a_ + n + 1, a_ + 1), (a_ + 1, a_ + n + 1, a_ + n + 2)]
    return v, t


def sphere(n_lat, n_lon, r=1.0):
    """A UV sphere, outward-facing."""
    v, t = [(0.0, r, 0.0)], []
    for i in range(1, n_lat):
        th = math.pi * i / n_lat
        for k in range(n_lon):
            ph = 2 * math.pi * k / n_lon
            v.append((r * math.sin(th) * math.sin(ph), r * math.cos(th), r * math.sin(th) * math.cos(ph)))
    v.append((0.0, -r, 0.0))
    south = len(v) - 1
    for k in range(n_lon):
        t.append((0, 1 + k, 1 + (k + 1) % n_lon))
    for i in range(n_lat - 2):
        for k in range(n_lon):
            a_ = 1 + i * n_lon + k
            b = 1 + i * n_lon + (k + 1) % n_lon
            t += [(a_, a_ + n_lon, b), (b, a_ + n_lon, b + n_lon)]
    base = 1 + (n_lat - 2) * n_lon
    for k in range(n_lon):
        t.append((south, base + (k + 1) % n_lon, base + k))
    return v, t


def join(*parts):
    v, t = [], []
    for pv, pt in parts:
        off = len(v)
        v += pv
        t += [tuple(i + off for i in tri) for tri in pt]
    return v, t


S = 1e-3   # side of the small probe triangles (grazing views)
MESHES = {
    # 4 probe vertices at the centre of a closed box (inner quad first: vertices 0..3)
    "box": lambda: join(grid(-0.2, 0.2, -0.2, 0.2, 1), box((-1, -1, -1), (1, 1, 1))),
    # 4 probe vertices at y = 0 under a slit of width 0.05 at height 1 in a ceiling
    # of half-width 40 (two slabs, x < -0.025 and x > 0.025, facing down)
    "slit": lambda: join(grid(-0.01, 0.01, -0.01, 0.01, 1),
                         ([(-40, 1, -40), (-0.025, 1, -40), (-0.025, 1, 40), (-40, 1, 40)],
                          [(0, 1, 2), (0, 2, 3)]),
                         ([(0.025, 1, -40), (40, 1, -40), (40, 1, 40), (0.025, 1, 40)],
                          [(0, 1, 2), (0, 2, 3)])),
    # a ground grid (vertex 0 at the origin, at the foot of the box's wall z = 0; vertex 1
    # at (0,0,-1), under the box) and a box x in [-2,2], y in [0,4], z in [-4,0] touching it
    "touch": lambda: join(([(0, 0, 0), (0, 0, -1), (-4, 0, 4), (4, 0, 4), (4, 0, -8), (-4, 0, -8)],
                           [(2, 3, 0), (3, 4, 0), (4, 1, 0), (4, 5, 1), (5, 2, 1), (2, 0, 1)]),
                          box((-2, 0, -4), (2, 4, 0))),
    # one small triangle at the origin, normal +Y (grazing views, horizon light)
    "probe": lambda: ([(0, 0, 0), (0, 0, S), (S, 0, 0)], [(0, 1, 2)]),
    "onetri": lambda: ([(0, 0, 0), (0, 0, 1), (1, 0, 0)], [(0, 1, 2)]),
    "sphere": lambda: sphere(8, 12),
    # degenerate: a good quad (vertices 0..3) plus a zero-area triangle (three collinear
    # points), a triangle with all three vertices coincident, and the quad's triangles again
    "zeroarea": lambda: ([(-1, 0, -1), (-1, 0, 1), (1, 0, 1), (1, 0, -1),
                          (2, 0, 0), (3, 0, 0), (4, 0, 0), (5, 0, 5), (5, 0, 5), (5, 0, 5)],
                         [(0, 1, 2), (0, 2, 3), (4, 5, 6), (7, 8, 9)]),
    "duplicate": lambda: ([(-1, 0, -1), (-1, 0, 1), (1, 0, 1), (1, 0, -1)],
                          [(0, 1, 2), (0, 2, 3), (0, 1, 2), (0, 2, 3)]),
    "coincident": lambda: ([(-1, 0, -1), (-1, 0, 1), (1, 0, 1), (1, 0, -1), (1, 0, 1)],
                           [(0, 1, 2), (0, 4, 3)]),
}


def cmd_mesh(a):
    if a.kind == "zeronormal":
        # a quad whose OBJ normals are all zero-length (vn 0 0 0)
        with open(a.out, "w") as f:
            f.write("v -1 0 -1\nv -1 0 1\nv 1 0 1\nv 1 0 -1\nvn 0 0 0\n"
                    "f 1//1 2//1 3//1\nf 1//1 3//1 4//1\n")
        return
    if a.kind not in MESHES:
        sys.exit("stability_tool.py mesh: unknown kind %r" % a.kind)
    v, t = MESHES[a.kind]()
    with open(a.out, "w") as f:
        for p in v:
            f.write("v %.9g %.9g %.9g\n" % p)
        for tri in t:
            f.write("f %d %d %d\n" % tuple(i + 1 for i in tri))


# ---- rows ---------------------------------------------------------------------------------
def read_ply(path):
    """Per-vertex RGB of an ASCII render PLY (twsolve render --vertices)."""
    with open(path) as f:
        n = None
        for line in f:
            if line.startswith("element vertex"):
                n = int(line.split()[2])
            if line.strip() == "end_header":
                break
        out = []
        for _ in range(n):
            p = f.readline().split()
            out.append([float(x) for x in p[3:6]])
    return out


def select(vals, sel):
    if not sel:
        return vals
    a_, _, b = sel.partition(":")
    return vals[int(a_):int(b) if b else len(vals)]


def flat(rows):
    return [x for r in rows for x in r]


def maxrel(a_, b, scale):
    """max |a - b| / scale over finite pairs (inf when a pair is non-finite)."""
    m = 0.0
    for x, y in zip(a_, b):
        if not (math.isfinite(x) and math.isfinite(y)):
            return math.inf
        m = max(m, abs(x - y))
    return m / scale if scale > 0 else (0.0 if m == 0 else math.inf)


def cmd_row(a):
    f = lambda x: "%.3g" % x
    vals = flat(select(read_ply(a.ply), a.select))
    fin = [x for x in vals if math.isfinite(x)]
    nonfinite = len(vals) - len(fin)
    vmin = min(fin) if fin else math.nan
    vmax = max(fin) if fin else math.nan
    scale = max((abs(x) for x in fin), default=0.0)
    verdict, why = "ok", []
    if a.ref_ply or a.ref_list or a.ref_const is not None:
        if a.ref_ply:
            ref = flat(select(read_ply(a.ref_ply), a.select))
            if a.ref_add_ply:
                ref = [x + y for x, y in zip(ref, flat(select(read_ply(a.ref_add_ply), a.select)))]
        elif a.ref_list:
            ref = [float(x) for x in a.ref_list.split(",") for _ in range(3)]
        else:
            ref = [a.ref_const] * len(vals)
        ref = [x * a.ref_scale for x in ref]
        rscale = max((abs(x) for x in ref), default=0.0)
        if a.norm_ply and a.measure != "vertex":
            rscale = max(abs(x) for x in flat(select(read_ply(a.norm_ply), a.select)))
        if a.measure == "vertex":
            # per value: |x - ref| / max(|ref|, |norm|) (norm from --norm-ply, value by value)
            nrm = flat(select(read_ply(a.norm_ply), a.select)) if a.norm_ply else ref
            e = max((abs(x - y) / max(abs(y), abs(z)) if max(abs(y), abs(z)) > 0 else
                     (0.0 if x == y else math.inf)) for x, y, z in zip(vals, ref, nrm))
            name = "vertex-rel"
        elif a.measure == "abs" or rscale == 0:
            e, name = maxrel(vals, ref, 1.0), "abs"
        else:
            e, name = maxrel(vals, ref, rscale), "rel"
        error = "%s %.2e" % (name, e)
        if a.bound is not None and not e <= a.bound:
            verdict = "FAIL"
            why.append("error %.2e > bound %.2e" % (e, a.bound))
    else:
        error = a.error or "-"
    if nonfinite:
        verdict = "FAIL"
        why.append("%d non-finite outputs" % nonfinite)
    threads = "-"
    if a.ply1:
        with open(a.ply, "rb") as x, open(a.ply1, "rb") as y:
            same = x.read() == y.read()
        if same:
            threads = "identical"
        else:
            threads = "differ:%.1e" % maxrel(vals, flat(select(read_ply(a.ply1), a.select)), scale or 1)
            verdict = "FAIL"
            why.append("threads differ")
    portable = "-"
    if a.plyp:
        d = maxrel(vals, flat(select(read_ply(a.plyp), a.select)), scale or 1)
        portable = "%.1e" % d
        if not d <= a.portable_bound:
            verdict = "FAIL"
            why.append("portable differs by %.1e > %.0e" % (d, a.portable_bound))
    if a.verdict and verdict == "ok":
        verdict = a.verdict
    note = a.note + ("; " + "; ".join(why) if why else "")
    print("\t".join([a.group, a.case, a.path, a.family, str(a.level), error, a.reference,
                     a.cond, f(vmin) if fin else "-", f(vmax) if fin else "-", str(nonfinite),
                     threads, portable, "%.2f" % a.seconds, verdict, note]))


def corner_ff(x, y):
    """Form factor from a point to the parallel rectangle [0,x] x [0,y] at unit height above
    it (one corner over the point): (1/2pi)[X/sqrt(1+X^2) atan(Y/sqrt(1+X^2)) + (X<->Y)]."""
    x, y = abs(x), abs(y)
    a_, b = math.sqrt(1 + x * x), math.sqrt(1 + y * y)
    return (x / a_ * math.atan(y / a_) + y / b * math.atan(x / b)) / (2 * math.pi)


def rect_ff(x0, x1, z0, z1, h):
    """Form factor from the origin (normal up) to [x0,x1] x [z0,z1] at height h, x0<0<x1, z0<0<z1."""
    return sum(corner_ff(x / h, z / h) for x in (x0, x1) for z in (z0, z1))


def cmd_slit_ref(a):
    """Closed-form B of the slit mesh's 4 probe vertices under L = 1, Lambert albedo 1: the
    cosine-weighted fraction of the sky seen through the slit and around the ceiling."""
    out = []
    for x0, z0 in ((-0.01, -0.01), (0.01, -0.01), (-0.01, 0.01), (0.01, 0.01)):
        slit = rect_ff(-0.025 - x0, 0.025 - x0, -40 - z0, 40 - z0, 1.0)
        ceiling = rect_ff(-40 - x0, 40 - x0, -40 - z0, 40 - z0, 1.0)
        out.append("%.12g" % (1 - ceiling + slit))
    print(",".join(out))


def cmd_ggx_albedo(a):
    """Directional albedo of tw_brdf_eval's GGX (separable Smith G, Schlick F with f0 = 1 so
    F = 1) seen at th_o degrees from the normal: E = integral over half-vectors h of
    D(h) G (h.w_o) / cos th_o, with w_i = reflect(w_o, h) above the horizon.  theta_h is
    substituted as atan(alpha s), s = smax u^3 (points dense where D is), midpoint rule in u
    and phi; independent of the bake and of the reference path (texel quadratures)."""
    alpha, th_o = float(a.alpha), math.radians(float(a.theta))
    co, so = math.cos(th_o), math.sin(th_o)
    a2 = alpha * alpha
    g1 = lambda v: 2 * v / (v + math.sqrt(a2 + (1 - a2) * v * v))
    smax = min(math.tan(min(math.pi / 2 - 1e-6, 200 * alpha)) / alpha, 1e4)
    nt, npp = int(a.n), int(a.n)
    total = 0.0
    for i in range(nt):
        u = (i + 0.5) / nt
        sv = smax * u ** 3
        th = math.atan(alpha * sv)
        dth = alpha / (1 + (alpha * sv) ** 2) * 3 * smax * u * u / nt
        st, ct = math.sin(th), math.cos(th)
        t = ct * ct * (a2 - 1) + 1
        d = a2 / (math.pi * t * t)
        row = 0.0
        for k in range(npp):
            ph = (k + 0.5) / npp * 2 * math.pi
            ho = so * st * math.cos(ph) + co * ct
            ci = 2 * ho * ct - co
            if ho > 0 and ci > 0:
                row += g1(ci) * ho
        total += d * g1(co) / co * st * dth * row * (2 * math.pi / npp)
    print("%.6g" % total)


def cmd_ply_max(a):
    vals = flat(select(read_ply(a.ply), a.sel))
    print("%.9g" % max(abs(x) for x in vals))


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    q = sub.add_parser("light")
    q.add_argument("out")
    q.add_argument("w")
    q.add_argument("h")
    q.add_argument("items", nargs="+")
    q = sub.add_parser("mesh")
    q.add_argument("out")
    q.add_argument("kind")
    q = sub.add_parser("ply-max")
    q.add_argument("ply")
    q.add_argument("sel", nargs="?")
    sub.add_parser("slit-ref")
    q = sub.add_parser("ggx-albedo")
    q.add_argument("alpha")
    q.add_argument("theta")
    q.add_argument("n", nargs="?", default="600")
    q = sub.add_parser("row")
    for k in ("group", "case", "path", "family", "level", "ply"):
        q.add_argument("--" + k, required=True)
    q.add_argument("--ply1")
    q.add_argument("--plyp")
    q.add_argument("--ref-ply")
    q.add_argument("--ref-const", type=float)
    q.add_argument("--ref-list")
    q.add_argument("--norm-ply")
    q.add_argument("--ref-add-ply")
    q.add_argument("--ref-scale", type=float, default=1.0)
    q.add_argument("--measure", default="rel")
    q.add_argument("--select")
    q.add_argument("--bound", type=float)
    q.add_argument("--portable-bound", type=float, default=1.2e-7)
    q.add_argument("--reference", default="-")
    q.add_argument("--error")
    q.add_argument("--cond", default="-")
    q.add_argument("--seconds", type=float, default=0.0)
    q.add_argument("--verdict")
    q.add_argument("--note", default="-")
    a = p.parse_args()
    {"light": cmd_light, "mesh": cmd_mesh, "row": cmd_row, "ply-max": cmd_ply_max,
     "slit-ref": cmd_slit_ref, "ggx-albedo": cmd_ggx_albedo}[a.cmd](a)


if __name__ == "__main__":
    main()
