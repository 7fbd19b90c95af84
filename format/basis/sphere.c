/* sphere.c — the two sphere domains of triwave: the OpenEXR-oriented cube map and the
 * equal-area octahedral square (Clarberg 2008), with exact texel and rectangle solid angles.
 *
 * Invariants kept here (docs/CONVENTIONS.md, "Sphere domains"):
 *   1. Cube face f and (u, v) map to the direction of the face table in triwave/sphere.h,
 *      which is OpenEXR's ENVMAP_CUBE orientation (ImfEnvmap.cpp, CubeMap::pixelPosition).
 *   2. from_dir never returns u or v equal to 1, so floor(u·N) is always a valid column.
 *   3. Cube ties between faces go X before Y before Z (the same order as OpenEXR's
 *      faceAndPixelPosition); −0 components are treated as +0, so results are deterministic.
 *   4. Texel solid angles are differences of one corner function evaluated at shared corners,
 *      so their sum over a face telescopes to the face's solid angle (4π/6 for a cube face).
 *   5. The octahedral map is equal-area: a face-coordinate rectangle of area A has solid
 *      angle 4π·A. */
#include <math.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "triwave/sphere.h"

#define TW_PI 3.14159265358979323846

/* The largest double below 1: from_dir's stand-in for a coordinate of exactly 1. */
static const double below_one = 1.0 - 1.0 / 9007199254740992.0;

/* ---- domain values ------------------------------------------------------------------- */

/* Fills *d when kind and level are valid; see sphere.h. */
tw_result tw_domain_init(tw_domain *d, tw_domain_kind kind, unsigned level)
{
    if (!d || (kind != TW_DOMAIN_CUBE && kind != TW_DOMAIN_OCTA) || level > TW_DOMAIN_MAX_LEVEL)
        return TW_ERR_INVALID_ARGUMENT;
    d->kind = kind;
    d->level = level;
    return TW_OK;
}

/* Parses a domain word; see sphere.h. */
tw_result tw_domain_kind_parse(const char *word, tw_domain_kind *kind, tw_error *err)
{
    if (word && strcmp(word, "cube") == 0) {
        *kind = TW_DOMAIN_CUBE;
        return TW_OK;
    }
    if (word && strcmp(word, "octa") == 0) {
        *kind = TW_DOMAIN_OCTA;
        return TW_OK;
    }
    return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                        "domain \"%s\" is not known (expected \"cube\" or \"octa\")",
                        word ? word : "(null)");
}

/* Returns the domain word for kind; see sphere.h. */
const char *tw_domain_kind_name(tw_domain_kind kind)
{
    switch (kind) {
    case TW_DOMAIN_CUBE: return "cube";
    case TW_DOMAIN_OCTA: return "octa";
    default: return "unknown";
    }
}

/* Returns 6 for the cube map and 1 for the octahedral map. */
unsigned tw_domain_faces(const tw_domain *d) { return d->kind == TW_DOMAIN_CUBE ? 6u : 1u; }

/* Returns 2^level. */
unsigned tw_domain_side(const tw_domain *d) { return 1u << d->level; }

/* Returns faces·N² (at most 6·4096², well inside size_t). */
size_t tw_domain_texels(const tw_domain *d)
{
    size_t n = tw_domain_side(d);
    return (size_t)tw_domain_faces(d) * n * n;
}

/* ---- small helpers ------------------------------------------------------------------- */

/* Returns x clamped to [0, 1] (NaN becomes 0). */
static double clamp01(double x)
{
    if (!(x > 0.0)) return 0.0;
    return x > 1.0 ? 1.0 : x;
}

/* Returns x clamped to [0, 1) (NaN becomes 0): invariant 2. */
static double clamp_half_open(double x)
{
    if (!(x > 0.0)) return 0.0;
    return x >= 1.0 ? below_one : x;
}

/* Writes v/|v| into out (v must be non-zero). */
static void normalize3(const double v[3], double out[3])
{
    double len = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    out[0] = v[0] / len;
    out[1] = v[1] / len;
    out[2] = v[2] / len;
}

/* ---- cube map ------------------------------------------------------------------------ */

/* Writes the unnormalized direction of face-plane point (a, b) ∈ [−1,1]² on cube face f
 * (the face table of sphere.h). */
static void cube_plane_dir(unsigned f, double a, double b, double p[3])
{
    switch (f) {
    case TW_CUBE_POS_X: p[0] = 1.0;  p[1] = -b;   p[2] = a;    break;
    case TW_CUBE_NEG_X: p[0] = -1.0; p[1] = -b;   p[2] = -a;   break;
    case TW_CUBE_POS_Y: p[0] = a;    p[1] = 1.0;  p[2] = -b;   break;
    case TW_CUBE_NEG_Y: p[0] = a;    p[1] = -1.0; p[2] = b;    break;
    case TW_CUBE_POS_Z: p[0] = -a;   p[1] = -b;   p[2] = 1.0;  break;
    default:            p[0] = a;    p[1] = -b;   p[2] = -1.0; break; /* -Z */
    }
}

/* Finds the cube face of a non-zero direction and its face-plane coordinates (a, b). */
static void cube_from_dir(const double dir[3], unsigned *face, double *a, double *b)
{
    double x = dir[0] + 0.0, y = dir[1] + 0.0, z = dir[2] + 0.0; /* −0 → +0 */
    double ax = fabs(x), ay = fabs(y), az = fabs(z);
    if (ax >= ay && ax >= az) {
        if (x > 0) { *face = TW_CUBE_POS_X; *a = z / ax;  *b = -y / ax; }
        else       { *face = TW_CUBE_NEG_X; *a = -z / ax; *b = -y / ax; }
    } else if (ay >= az) {
        if (y > 0) { *face = TW_CUBE_POS_Y; *a = x / ay; *b = -z / ay; }
        else       { *face = TW_CUBE_NEG_Y; *a = x / ay; *b = z / ay; }
    } else {
        if (z > 0) { *face = TW_CUBE_POS_Z; *a = -x / az; *b = -y / az; }
        else       { *face = TW_CUBE_NEG_Z; *a = x / az;  *b = -y / az; }
    }
}

/* Returns the solid angle of the face-plane rectangle [0,x] × [0,y] seen from the cube
 * centre, signed by the signs of x and y: atan2(x·y, sqrt(x²+y²+1)). */
static double cube_corner(double x, double y)
{
    return atan2(x * y, sqrt(x * x + y * y + 1.0));
}

/* Returns the solid angle of the face-plane rectangle [a0,a1] × [b0,b1] (a0 ≤ a1, b0 ≤ b1). */
static double cube_plane_rect(double a0, double b0, double a1, double b1)
{
    return cube_corner(a1, b1) - cube_corner(a0, b1) - cube_corner(a1, b0) +
           cube_corner(a0, b0);
}

/* ---- octahedral map (pbrt-v4 frame: z is the pole) ------------------------------------ */

/* Writes the unit direction of square point (s, t) ∈ [−1,1]² in pbrt-v4's frame
 * (EqualAreaSquareToSphere: the inner diamond |s|+|t| ≤ 1 is z ≥ 0). */
static void octa_square_to_sphere(double s, double t, double p[3])
{
    double as = fabs(s), at = fabs(t);
    double signed_dist = 1.0 - (as + at);
    double r = 1.0 - fabs(signed_dist);
    double phi = (r == 0.0 ? 1.0 : (at - as) / r + 1.0) * (TW_PI / 4.0);
    double z = copysign(1.0 - r * r, signed_dist);
    double k = r * sqrt(fmax(2.0 - r * r, 0.0));
    p[0] = copysign(cos(phi), s) * k;
    p[1] = copysign(sin(phi), t) * k;
    p[2] = z;
}

/* Finds the square point (s, t) ∈ [−1,1]² of a unit direction in pbrt-v4's frame
 * (EqualAreaSphereToSquare, with exact atan instead of pbrt's polynomial and 1−|z| computed
 * without cancellation near the poles). */
static void octa_sphere_to_square(const double p[3], double *s, double *t)
{
    double x = fabs(p[0]), y = fabs(p[1]), z = fabs(p[2]);
    double one_minus_z = z > 0.5 ? (x * x + y * y) / (1.0 + z) : 1.0 - z;
    double r = sqrt(one_minus_z);
    double hi = fmax(x, y), lo = fmin(x, y);
    double phi = hi == 0.0 ? 0.0 : atan2(lo, hi) * (2.0 / TW_PI); /* in [0, 1/2] */
    if (x < y) phi = 1.0 - phi;
    double tt = phi * r, ss = r - tt;
    if (p[2] < 0.0) { /* fold the lower hemisphere into the corners */
        double keep = ss;
        ss = 1.0 - tt;
        tt = 1.0 - keep;
    }
    *s = copysign(ss, p[0]);
    *t = copysign(tt, p[1]);
}

/* ---- public mapping functions -------------------------------------------------------- */

/* Maps dir to (face, u, v); see sphere.h for the edge rules. */
void tw_domain_from_dir(const tw_domain *d, const double dir[3], unsigned *face, double *u,
                        double *v)
{
    double n2 = dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2];
    if (!(n2 > 0.0) || !isfinite(n2)) {
        *face = 0;
        *u = 0.0;
        *v = 0.0;
        return;
    }
    if (d->kind == TW_DOMAIN_CUBE) {
        double a, b;
        cube_from_dir(dir, face, &a, &b);
        *u = clamp_half_open(0.5 * (a + 1.0));
        *v = clamp_half_open(0.5 * (b + 1.0));
        return;
    }
    double w[3], p[3], s, t;
    normalize3(dir, w);
    p[0] = w[0] + 0.0; /* pbrt x = world +X, −0 → +0 */
    p[1] = w[2] + 0.0; /* pbrt y = world +Z */
    p[2] = w[1] + 0.0; /* pbrt z = world +Y (the pole) */
    octa_sphere_to_square(p, &s, &t);
    *face = 0;
    *u = clamp_half_open(0.5 * (s + 1.0));
    *v = clamp_half_open(0.5 * (t + 1.0));
}

/* Projects dir into the chart of one face; see sphere.h. */
int tw_domain_face_coords(const tw_domain *d, unsigned face, const double dir[3], double *u,
                          double *v)
{
    double n2 = dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2];
    if (!(n2 > 0.0) || !isfinite(n2)) return 0;
    if (d->kind == TW_DOMAIN_OCTA) {
        unsigned f;
        tw_domain_from_dir(d, dir, &f, u, v);
        return 1;
    }
    double x = dir[0], y = dir[1], z = dir[2], a, b;
    switch (face) {
    case TW_CUBE_POS_X: if (!(x > 0)) return 0; a = z / x;  b = -y / x; break;
    case TW_CUBE_NEG_X: if (!(x < 0)) return 0; a = z / x;  b = y / x;  break;
    case TW_CUBE_POS_Y: if (!(y > 0)) return 0; a = x / y;  b = -z / y; break;
    case TW_CUBE_NEG_Y: if (!(y < 0)) return 0; a = -x / y; b = -z / y; break;
    case TW_CUBE_POS_Z: if (!(z > 0)) return 0; a = -x / z; b = -y / z; break;
    case TW_CUBE_NEG_Z: if (!(z < 0)) return 0; a = -x / z; b = y / z;  break;
    default: return 0;
    }
    *u = 0.5 * (a + 1.0);
    *v = 0.5 * (b + 1.0);
    return 1;
}

/* Maps (face, u, v) to a unit direction; see sphere.h. */
void tw_domain_to_dir(const tw_domain *d, unsigned face, double u, double v, double dir[3])
{
    double s = 2.0 * clamp01(u) - 1.0, t = 2.0 * clamp01(v) - 1.0;
    if (d->kind == TW_DOMAIN_CUBE) {
        double p[3];
        cube_plane_dir(face % 6u, s, t, p);
        normalize3(p, dir);
        return;
    }
    double p[3];
    octa_square_to_sphere(s, t, p);
    dir[0] = p[0];
    dir[1] = p[2];
    dir[2] = p[1];
}

/* Returns the texel index containing dir; see sphere.h. */
size_t tw_domain_texel_of_dir(const tw_domain *d, const double dir[3])
{
    unsigned face;
    double u, v;
    size_t n = tw_domain_side(d);
    tw_domain_from_dir(d, dir, &face, &u, &v);
    size_t col = (size_t)(u * (double)n), row = (size_t)(v * (double)n);
    if (col >= n) col = n - 1; /* cannot happen by invariant 2; kept for safety */
    if (row >= n) row = n - 1;
    return ((size_t)face * n + row) * n + col;
}

/* Writes the direction of the centre of texel `index`; see sphere.h. */
void tw_domain_texel_center(const tw_domain *d, size_t index, double dir[3])
{
    size_t n = tw_domain_side(d);
    index %= tw_domain_texels(d);
    unsigned face = (unsigned)(index / (n * n));
    size_t rc = index % (n * n);
    double u = ((double)(rc % n) + 0.5) / (double)n;
    double v = ((double)(rc / n) + 0.5) / (double)n;
    tw_domain_to_dir(d, face, u, v, dir);
}

/* ---- solid angles -------------------------------------------------------------------- */

/* Returns the exact solid angle of a face-coordinate rectangle; see sphere.h. */
double tw_domain_rect_solid_angle(const tw_domain *d, unsigned face, double u0, double v0,
                                  double u1, double v1)
{
    (void)face; /* every cube face has the same metric; the octahedral map has one face */
    u0 = clamp01(u0);
    u1 = clamp01(u1);
    v0 = clamp01(v0);
    v1 = clamp01(v1);
    if (!(u1 > u0) || !(v1 > v0)) return 0.0;
    if (d->kind == TW_DOMAIN_OCTA) return 4.0 * TW_PI * (u1 - u0) * (v1 - v0);
    return cube_plane_rect(2.0 * u0 - 1.0, 2.0 * v0 - 1.0, 2.0 * u1 - 1.0, 2.0 * v1 - 1.0);
}

/* Returns the exact solid angle of texel (row, col); see sphere.h. */
double tw_domain_texel_solid_angle(const tw_domain *d, unsigned face, unsigned row,
                                   unsigned col)
{
    unsigned n = tw_domain_side(d);
    if (d->kind == TW_DOMAIN_OCTA) return 4.0 * TW_PI / ((double)n * (double)n);
    (void)face;
    /* Face-plane corners 2k/N − 1 are exact in binary for N a power of two. */
    double h = 2.0 / (double)n;
    double a0 = (double)col * h - 1.0, a1 = (double)(col + 1) * h - 1.0;
    double b0 = (double)row * h - 1.0, b1 = (double)(row + 1) * h - 1.0;
    return cube_plane_rect(a0, b0, a1, b1);
}

/* Returns dω/(du dv) at (u, v); see sphere.h. */
double tw_domain_jacobian(const tw_domain *d, unsigned face, double u, double v)
{
    (void)face;
    if (d->kind == TW_DOMAIN_OCTA) return 4.0 * TW_PI;
    double a = 2.0 * clamp01(u) - 1.0, b = 2.0 * clamp01(v) - 1.0;
    double q = 1.0 + a * a + b * b;
    return 4.0 / (q * sqrt(q));
}
