/* envmap.c — environment-map geometry (lat-long and cube strip), energy integrals, and the
 * area-weighted resampler into a sphere domain (cube or octahedral).
 *
 * Resampling splats every input pixel: its energy L·Ω_pixel is divided among the output
 * texels it overlaps.
 *   - A pixel (or sub-patch) is tested at a 3 × 3 grid of points (corners and edge midpoints
 *     inset by 2^-20 of the patch, and the centre).  If all nine fall in one texel, the whole
 *     patch goes there.
 *   - Otherwise, once the patch is at most half an output texel across (all nine points on
 *     one face) or 1/16 of a texel (points on several cube faces), its outline — an octagon
 *     of the eight boundary points — is mapped into each touched face's chart and clipped
 *     exactly against that face's texel grid; each piece is weighted by its area times the
 *     chart's solid-angle density at the piece's centroid, and the pieces share the patch's
 *     energy in proportion.  Larger patches are split into four equal-area sub-patches.
 *   - A patch that cannot be clipped (across an octahedral fold) is split further and, 6
 *     levels below the cross-face limit, shared by the nine points with weights
 *     (1,2,1)⊗(1,2,1)/16.
 * Sub-patch areas are exact (lat-long: Δφ·Δcosθ; cube: the closed-form rectangle solid
 * angle) and always sum to the pixel's, so the energy of every pixel — a sun included — is
 * conserved to rounding, accumulated in double.  The output texel value is the collected
 * energy divided by the texel's exact solid angle.
 *
 * Upsampling a lat-long map (a pixel row 8 or more nominal texels high), the texels whose
 * nine inset test points fall in one pixel are not splatted: splat() skips every patch
 * farther than a texel diameter from its pixel's edges, and afterwards each of those texels
 * takes its pixel's value exactly (inner_prepare, inner_fill).  That saves the ~17 patches
 * per texel the splat needs (a 16 × 8 map, one run each: L = 8 5.8 s → 1.5 s, L = 9 23 s →
 * 3.9 s, L = 10 ≈ 90 s → 10.8 s); a sliver of a neighbouring pixel that the nine points miss
 * is given to the texel's own pixel, so there the energy holds to ~1e-7 (invariant 1).
 *
 * Invariants:
 *   1. Σ_texels E_t = Σ_pixels L_p·Ω_p to rounding (energy), per channel; on the upsampling
 *      path to the slivers above (measured ≤ 7.4e-8 relative, tests/test_envmap.c).
 *   2. The collected area A_t approximates Ω_t; max |A_t/Ω_t − 1| is reported in the stats
 *      (it is the error a constant map shows: measured ≤ 6e-5 for 256–1024-wide inputs at
 *      L = 5…7, ≤ 3e-4 for a 128-wide input at L = 3). */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "format/common/error_internal.h"
#include "io/image_internal.h"

#define TW_PI 3.14159265358979323846

/* ---- geometry ------------------------------------------------------------------------ */

/* Returns the cube-strip face of row coordinate y (pixel units) for face size s. */
static int strip_face(double y, int s)
{
    int f = (int)floor(y / s);
    return f < 0 ? 0 : f > 5 ? 5 : f;
}

/* Writes the direction of continuous image position (x, y); see envmap.h. */
void tw_envmap_dir(tw_envmap_layout layout, int width, int height, double x, double y,
                   double dir[3])
{
    if (layout == TW_ENVMAP_CUBE) {
        tw_domain cube = {TW_DOMAIN_CUBE, 0};
        int f = strip_face(y, width);
        tw_domain_to_dir(&cube, (unsigned)f, x / width, (y - (double)f * width) / width, dir);
        return;
    }
    double phi = 2.0 * TW_PI * x / width, theta = TW_PI * y / height;
    double st = sin(theta);
    dir[0] = sin(phi) * st;
    dir[1] = cos(theta);
    dir[2] = -cos(phi) * st;
}

/* Finds the pixel containing dir; see envmap.h. */
void tw_envmap_pixel_of_dir(tw_envmap_layout layout, int width, int height,
                            const double dir[3], int *x, int *y)
{
    if (layout == TW_ENVMAP_CUBE) {
        tw_domain cube = {TW_DOMAIN_CUBE, 0};
        unsigned f;
        double u, v;
        tw_domain_from_dir(&cube, dir, &f, &u, &v);
        int c = (int)(u * width), r = (int)(v * width);
        *x = c < width ? c : width - 1;
        *y = (int)f * width + (r < width ? r : width - 1);
        return;
    }
    double len = sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
    double cy = len > 0 ? dir[1] / len : 1.0;
    cy = cy > 1 ? 1 : cy < -1 ? -1 : cy;
    double theta = acos(cy), phi = atan2(dir[0], -dir[2]);
    if (phi < 0) phi += 2.0 * TW_PI;
    int i = (int)(phi / (2.0 * TW_PI) * width), j = (int)(theta / TW_PI * height);
    *x = i < 0 ? 0 : i >= width ? width - 1 : i;
    *y = j < 0 ? 0 : j >= height ? height - 1 : j;
}

/* Returns the exact solid angle of pixel (x, y); see envmap.h. */
double tw_envmap_pixel_solid_angle(tw_envmap_layout layout, int width, int height, int x,
                                   int y)
{
    if (layout == TW_ENVMAP_CUBE) {
        tw_domain cube = {TW_DOMAIN_CUBE, 0};
        int f = y / width, r = y % width;
        double s = width;
        return tw_domain_rect_solid_angle(&cube, (unsigned)f, x / s, r / s, (x + 1) / s,
                                          (r + 1) / s);
    }
    return 2.0 * TW_PI / width * (cos(TW_PI * y / height) - cos(TW_PI * (y + 1) / height));
}

/* Writes Σ L·Ω over the pixels of env; see envmap.h. */
void tw_envmap_integral(const tw_image *env, double out[3])
{
    out[0] = out[1] = out[2] = 0.0;
    for (int y = 0; y < env->height; y++) {
        double row[3] = {0, 0, 0};
        for (int x = 0; x < env->width; x++) {
            double w = tw_envmap_pixel_solid_angle(env->layout, env->width, env->height, x, y);
            const float *p = env->rgb + 3 * ((size_t)y * (size_t)env->width + (size_t)x);
            for (int c = 0; c < 3; c++) row[c] += (double)p[c] * w;
        }
        for (int c = 0; c < 3; c++) out[c] += row[c];
    }
}

/* Writes Σ rgb·Ω_texel over the domain; see envmap.h. */
void tw_envmap_domain_integral(const tw_domain *d, const double *rgb, double out[3])
{
    unsigned n = tw_domain_side(d);
    out[0] = out[1] = out[2] = 0.0;
    size_t t = 0;
    for (unsigned f = 0; f < tw_domain_faces(d); f++)
        for (unsigned r = 0; r < n; r++)
            for (unsigned c = 0; c < n; c++, t++) {
                double w = tw_domain_texel_solid_angle(d, f, r, c);
                for (int k = 0; k < 3; k++) out[k] += rgb[3 * t + (size_t)k] * w;
            }
}

/* ---- the splatting resampler --------------------------------------------------------- */

/* State of one resampling run. */
typedef struct splat_ctx {
    const tw_domain *d;      /* output domain */
    tw_envmap_layout layout; /* input layout */
    int face;                /* input cube face of the current pixel (cube input only) */
    double *energy;          /* texels·3 accumulated L·Ω */
    double *area;            /* texels accumulated Ω */
    double L[3];             /* radiance of the current pixel */
    int clip_depth;          /* depth from which a patch inside one face is clipped */
    int max_depth;           /* depth from which a patch across faces is clipped */
    size_t patches;          /* patches deposited */
    /* Upsampling a lat-long map (pixels much larger than texels, inner_resample): */
    uint8_t *inner;          /* texels: 1 = the texel lies inside one pixel; it takes no
                                deposit and is filled from its pixel afterwards (NULL: off) */
    double margin;           /* angle beyond which no texel reaches from a pixel's edge */
    double edge[4];          /* current pixel: φ0, φ1, θ0, θ1 (θ0 = −∞ on the top row, θ1 =
                                +∞ on the bottom one: the poles are no edge) */
} splat_ctx;

/* Writes the direction of input parameter point (s, t): lat-long s = φ, t = cos θ; cube
 * s = u, t = v on the current face. */
static void param_dir(const splat_ctx *cx, double s, double t, double dir[3])
{
    if (cx->layout == TW_ENVMAP_CUBE) {
        tw_domain cube = {TW_DOMAIN_CUBE, 0};
        tw_domain_to_dir(&cube, (unsigned)cx->face, s, t, dir);
        return;
    }
    double r = sqrt(fmax(0.0, 1.0 - t * t));
    dir[0] = sin(s) * r;
    dir[1] = t;
    dir[2] = -cos(s) * r;
}

/* Returns the exact solid angle of the parameter rectangle [s0,s1] × [t0,t1]. */
static double param_area(const splat_ctx *cx, double s0, double s1, double t0, double t1)
{
    if (cx->layout == TW_ENVMAP_CUBE) {
        tw_domain cube = {TW_DOMAIN_CUBE, 0};
        return tw_domain_rect_solid_angle(&cube, (unsigned)cx->face, s0, t0, s1, t1);
    }
    return (s1 - s0) * fabs(t1 - t0);
}

/* Adds area w (and energy L·w) to texel t, unless t is inner (filled afterwards). */
static void deposit(splat_ctx *cx, size_t t, double w)
{
    if (cx->inner && cx->inner[t]) return;
    cx->area[t] += w;
    for (int c = 0; c < 3; c++) cx->energy[3 * t + (size_t)c] += cx->L[c] * w;
}

/* Returns the area of the part of polygon P (n ≤ 8 vertices, texel units) inside the unit
 * square [cx, cx+1] × [ry, ry+1] (Sutherland–Hodgman clip against the square, then the
 * shoelace formula) and writes that part's centroid to cen. */
static double clip_area(const double (*P)[2], int n, double cx, double ry, double cen[2])
{
    double a[24][2], b[24][2];
    int na = n;
    for (int i = 0; i < n; i++) {
        a[i][0] = P[i][0];
        a[i][1] = P[i][1];
    }
    for (int side = 0; side < 4 && na > 0; side++) {
        int axis = side & 1;
        double lim = side < 2 ? (axis ? ry : cx) : (axis ? ry + 1 : cx + 1);
        double sgn = side < 2 ? 1.0 : -1.0; /* keep sgn·(p − lim) ≥ 0 */
        int nb = 0;
        for (int i = 0; i < na; i++) {
            const double *p = a[i], *q = a[(i + 1) % na];
            double dp = sgn * (p[axis] - lim), dq = sgn * (q[axis] - lim);
            if (dp >= 0 && nb < 24) {
                b[nb][0] = p[0];
                b[nb][1] = p[1];
                nb++;
            }
            if ((dp >= 0) != (dq >= 0) && nb < 24) {
                double t = dp / (dp - dq);
                b[nb][0] = p[0] + t * (q[0] - p[0]);
                b[nb][1] = p[1] + t * (q[1] - p[1]);
                nb++;
            }
        }
        na = nb;
        memcpy(a, b, sizeof(double) * 2 * (size_t)nb);
    }
    double area = 0.0, mx = 0.0, my = 0.0;
    for (int i = 0; i < na; i++) {
        const double *p = a[i], *q = a[(i + 1) % na];
        double cr = p[0] * q[1] - q[0] * p[1];
        area += cr;
        mx += (p[0] + q[0]) * cr;
        my += (p[1] + q[1]) * cr;
    }
    if (area != 0.0) {
        cen[0] = mx / (3.0 * area);
        cen[1] = my / (3.0 * area);
    } else {
        cen[0] = cx + 0.5;
        cen[1] = ry + 0.5;
    }
    return 0.5 * fabs(area);
}

/* Shares patch [s0,s1] × [t0,t1] (solid angle `omega`) among texels by exact overlap: for
 * each face the patch touches (faces[0..nf)), its image in that face's chart — the
 * quadrilateral of its inset corners — is clipped against the face's texel grid, and each
 * piece is weighted by the chart's solid-angle density there.  The pieces are normalized to
 * sum to omega exactly.  Returns 0 (nothing deposited) when a quadrilateral cannot be formed
 * (behind a face, or crossing an octahedral fold), so the caller subdivides instead. */
static int splat_clip(splat_ctx *cx, const unsigned *faces, int nf, double s0, double s1,
                      double t0, double t1, double omega, double e)
{
    double n = tw_domain_side(cx->d);
    /* The patch outline: inset corners and edge midpoints, counter-clockwise in (s, t). */
    const double sa = s0 + e * (s1 - s0), sm = 0.5 * (s0 + s1), sb = s1 - e * (s1 - s0);
    const double ta = t0 + e * (t1 - t0), tm = 0.5 * (t0 + t1), tb = t1 - e * (t1 - t0);
    const double cs[8] = {sa, sm, sb, sb, sb, sm, sa, sa};
    const double ct[8] = {ta, ta, ta, tm, tb, tb, tb, tm};
    double dirs[8][3];
    for (int k = 0; k < 8; k++) param_dir(cx, cs[k], ct[k], dirs[k]);
    size_t idx[6 * 9];
    double part[6 * 9], sum = 0.0;
    int m = 0;
    for (int fi = 0; fi < nf; fi++) {
        double P[8][2], lo[2] = {1e300, 1e300}, hi[2] = {-1e300, -1e300};
        for (int k = 0; k < 8; k++) {
            double u, v;
            if (!tw_domain_face_coords(cx->d, faces[fi], dirs[k], &u, &v)) return 0;
            P[k][0] = u * n;
            P[k][1] = v * n;
            for (int i = 0; i < 2; i++) {
                lo[i] = fmin(lo[i], P[k][i]);
                hi[i] = fmax(hi[i], P[k][i]);
            }
        }
        if (hi[0] - lo[0] > 2 || hi[1] - lo[1] > 2) return 0; /* a fold, or too large */
        if (nf == 1 && (lo[0] < 0 || lo[1] < 0 || hi[0] > n || hi[1] > n))
            return 0; /* leaves the only face seen: let subdivision find the other face */
        int c0 = (int)floor(lo[0]), c1 = (int)floor(hi[0]);
        int r0 = (int)floor(lo[1]), r1 = (int)floor(hi[1]);
        if (c0 < 0) c0 = 0;
        if (r0 < 0) r0 = 0;
        if (c1 >= (int)n) c1 = (int)n - 1;
        if (r1 >= (int)n) r1 = (int)n - 1;
        size_t base = (size_t)faces[fi] * (size_t)n * (size_t)n;
        for (int r = r0; r <= r1; r++)
            for (int c = c0; c <= c1; c++) {
                double cen[2];
                double a = clip_area((const double (*)[2])P, 8, c, r, cen);
                a *= tw_domain_jacobian(cx->d, faces[fi], cen[0] / n, cen[1] / n);
                if (!(a > 0)) continue;
                idx[m] = base + (size_t)r * (size_t)n + (size_t)c;
                part[m++] = a;
                sum += a;
            }
    }
    if (!(sum > 0)) return 0;
    for (int k = 0; k < m; k++) deposit(cx, idx[k], omega * part[k] / sum);
    return 1;
}

/* Returns 1 when the lat-long patch [s0,s1] × [t0,t1] (φ, cos θ) of the current pixel lies
 * farther than cx->margin from every edge of that pixel, so every texel it overlaps lies
 * inside the pixel.  The distance to a φ edge is bounded below by the distance to that
 * meridian's great circle, asin(sin θ · sin Δφ) at the patch's smallest sin θ; to a θ edge
 * it is the difference in θ. */
static int patch_is_inner(const splat_ctx *cx, double s0, double s1, double t0, double t1)
{
    double th_lo = acos(fmin(fmax(t0, t1), 1.0)), th_hi = acos(fmax(fmin(t0, t1), -1.0));
    if (th_lo - cx->edge[2] < cx->margin || cx->edge[3] - th_hi < cx->margin) return 0;
    double dphi = fmin(s0 - cx->edge[0], cx->edge[1] - s1);
    double smin = fmin(sin(th_lo), sin(th_hi));
    return asin(fmin(1.0, smin * sin(fmin(dphi, TW_PI / 2)))) >= cx->margin;
}

/* Distributes the patch [s0,s1] × [t0,t1] over the texels it overlaps (see file comment). */
static void splat(splat_ctx *cx, double s0, double s1, double t0, double t1, int depth)
{
    if (cx->inner && patch_is_inner(cx, s0, s1, t0, t1)) return; /* filled afterwards */
    size_t tex[9];
    /* Test points are inset by 2^-20 of the patch so that a texel edge lying exactly on a
     * patch edge (lat-long grid lines meet cube face edges and octahedral meridians exactly)
     * does not count as straddling. */
    const double e = 1.0 / 1048576.0, ds = s1 - s0, dt = t1 - t0;
    const double ss[3] = {s0 + e * ds, s0 + 0.5 * ds, s1 - e * ds};
    const double ts[3] = {t0 + e * dt, t0 + 0.5 * dt, t1 - e * dt};
    int same = 1;
    for (int j = 0; j < 3; j++)
        for (int i = 0; i < 3; i++) {
            double dir[3];
            param_dir(cx, ss[i], ts[j], dir);
            tex[3 * j + i] = tw_domain_texel_of_dir(cx->d, dir);
            if (tex[3 * j + i] != tex[0]) same = 0;
        }
    double omega = param_area(cx, s0, s1, t0, t1);
    if (same) {
        deposit(cx, tex[4], omega);
        cx->patches++;
        return;
    }
    size_t nn = (size_t)tw_domain_side(cx->d) * tw_domain_side(cx->d);
    unsigned faces[6];
    int nf = 0;
    for (int k = 0; k < 9; k++) {
        unsigned f = (unsigned)(tex[k] / nn);
        int seen = 0;
        for (int q = 0; q < nf; q++) seen |= faces[q] == f;
        if (!seen) faces[nf++] = f;
    }
    if (depth >= (nf == 1 ? cx->clip_depth : cx->max_depth)) {
        if (splat_clip(cx, faces, nf, s0, s1, t0, t1, omega, e)) {
            cx->patches++;
            return;
        }
        if (depth >= cx->max_depth + 6) { /* a fold or cube corner, far below texel size */
            static const double wt[9] = {1, 2, 1, 2, 4, 2, 1, 2, 1};
            for (int k = 0; k < 9; k++) deposit(cx, tex[k], omega * wt[k] / 16.0);
            cx->patches++;
            return;
        }
    }
    double sm = 0.5 * (s0 + s1), tm = 0.5 * (t0 + t1);
    splat(cx, s0, sm, t0, tm, depth + 1);
    splat(cx, sm, s1, t0, tm, depth + 1);
    splat(cx, s0, sm, tm, t1, depth + 1);
    splat(cx, sm, s1, tm, t1, depth + 1);
}

/* Upsampling a lat-long map: the texels that lie inside one pixel (all nine inset test
 * points of the texel, as splat() tests a patch, in the same pixel) are marked in cx->inner
 * with their pixel in px[t]; splat() then skips the patches that can only reach such
 * texels. */
static void inner_prepare(splat_ctx *cx, const tw_image *env, int32_t *px)
{
    const tw_domain *d = cx->d;
    unsigned n = tw_domain_side(d);
    const double e = 1.0 / 1048576.0, off[3] = {e, 0.5, 1.0 - e};
    size_t t = 0;
    for (unsigned f = 0; f < tw_domain_faces(d); f++)
        for (unsigned r = 0; r < n; r++)
            for (unsigned c = 0; c < n; c++, t++) {
                int first = -1, same = 1;
                for (int j = 0; j < 3 && same; j++)
                    for (int i = 0; i < 3 && same; i++) {
                        double dir[3];
                        int x, y;
                        tw_domain_to_dir(d, f, (c + off[i]) / n, (r + off[j]) / n, dir);
                        tw_envmap_pixel_of_dir(env->layout, env->width, env->height, dir, &x, &y);
                        int p = y * env->width + x;
                        if (first < 0) first = p;
                        same = p == first;
                    }
                cx->inner[t] = (uint8_t)same;
                px[t] = first;
            }
}

/* Fills the inner texels after the splat: each takes its whole solid angle from its pixel,
 * so its value is the pixel's exactly. */
static void inner_fill(splat_ctx *cx, const tw_image *env, const int32_t *px)
{
    const tw_domain *d = cx->d;
    unsigned n = tw_domain_side(d);
    size_t t = 0;
    for (unsigned f = 0; f < tw_domain_faces(d); f++)
        for (unsigned r = 0; r < n; r++)
            for (unsigned c = 0; c < n; c++, t++) {
                if (!cx->inner[t]) continue;
                size_t p = (size_t)px[t];
                double w = tw_domain_texel_solid_angle(d, f, r, c);
                cx->area[t] += w;
                for (int k = 0; k < 3; k++)
                    cx->energy[3 * t + (size_t)k] += env->rgb[3 * p + (size_t)k] * w;
            }
}

/* Resamples env into domain d; see envmap.h. */
tw_result tw_envmap_resample(const tw_image *env, const tw_domain *d, double *rgb,
                             tw_resample_stats *stats, tw_error *err)
{
    if (!env || !env->rgb || !d || !rgb)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT, "resample: missing argument");
    int w = env->width, h = env->height;
    if (env->layout == TW_ENVMAP_LATLONG ? (w < 2 || h < 1)
        : env->layout == TW_ENVMAP_CUBE ? ((long long)h != 6LL * w)
                                         : 1)
        return tw_error_set(err, TW_ERR_INVALID_ARGUMENT,
                            "resample: a %d x %d image with layout %d is not a lat-long or "
                            "cube-strip environment map", w, h, (int)env->layout);
    size_t nt = tw_domain_texels(d);
    splat_ctx cx;
    memset(&cx, 0, sizeof cx);
    cx.d = d;
    cx.layout = env->layout;
    cx.energy = calloc(nt * 3, sizeof(double));
    cx.area = calloc(nt, sizeof(double));
    if (!cx.energy || !cx.area) {
        free(cx.energy);
        free(cx.area);
        return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "resample: cannot allocate %zu texels",
                            nt);
    }
    /* Depth: finest patch ≤ 1/16 of the smallest output texel across (cube corner texels
     * are about 0.58 of a centre texel across; octahedral texels are √(4π)/N). */
    unsigned n = tw_domain_side(d);
    double texel = d->kind == TW_DOMAIN_CUBE ? 0.58 * (TW_PI / 2.0) / n : sqrt(4.0 * TW_PI) / n;
    double pixel = env->layout == TW_ENVMAP_CUBE ? (TW_PI / 2.0) / w : TW_PI / h;
    int depth = (int)ceil(log2(16.0 * pixel / texel));
    cx.max_depth = depth < 0 ? 0 : depth > 14 ? 14 : depth;
    depth = (int)ceil(log2(2.0 * pixel / texel));
    cx.clip_depth = depth < 0 ? 0 : depth > 14 ? 14 : depth;
    /* Upsampling a lat-long map (a pixel row 8 or more nominal texels high): the texels inside
     * one pixel are filled from it directly and only the pixels' edges are splatted
     * (inner_prepare, inner_fill).  The margin bounds a texel's angular diameter: measured
     * over corners and edge midpoints at L = 7, 1.954 nominal texels √(4π/texels) on the
     * cube (2√2/N at a face centre) and 2.393 on the octahedron. */
    int32_t *ipx = NULL;
    double nominal = sqrt(4.0 * TW_PI / (double)nt);
    if (env->layout == TW_ENVMAP_LATLONG && TW_PI / h >= 8.0 * nominal) {
        cx.inner = calloc(nt, 1);
        ipx = malloc(nt * sizeof *ipx);
        if (!cx.inner || !ipx) {
            free(cx.inner), free(ipx);
            free(cx.energy);
            free(cx.area);
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "resample: out of memory");
        }
        cx.margin = (d->kind == TW_DOMAIN_OCTA ? 3.0 : 2.2) * nominal;
        inner_prepare(&cx, env, ipx);
    }
    /* Lat-long fast path: the texels of the corner/midpoint lattice of a pixel row (2W+1
     * columns × 3 rows, the last row shared with the next pixel row) are computed once; a
     * pixel whose nine lattice points agree goes whole into that texel, any other goes
     * through splat() (whose inset points also settle lattice points lying exactly on a
     * texel edge). */
    size_t *lat = NULL;
    double *sn = NULL, *cs = NULL;
    if (env->layout == TW_ENVMAP_LATLONG) {
        size_t cols = 2 * (size_t)w + 1;
        lat = malloc(sizeof(size_t) * 3 * cols);
        sn = malloc(sizeof(double) * cols);
        cs = malloc(sizeof(double) * cols);
        if (!lat || !sn || !cs) {
            free(lat);
            free(sn);
            free(cs);
            free(cx.inner), free(ipx);
            free(cx.energy);
            free(cx.area);
            return tw_error_set(err, TW_ERR_OUT_OF_MEMORY, "resample: out of memory");
        }
        for (size_t k = 0; k < cols; k++) {
            double phi = TW_PI * (double)k / w;
            sn[k] = sin(phi);
            cs[k] = cos(phi);
        }
    }
    for (int y = 0; y < h; y++) {
        double t0, t1;
        if (env->layout == TW_ENVMAP_CUBE) {
            cx.face = y / w;
            t0 = (double)(y % w) / w;
            t1 = (double)(y % w + 1) / w;
        } else {
            t0 = cos(TW_PI * y / h);
            t1 = cos(TW_PI * (y + 1) / h);
            size_t cols = 2 * (size_t)w + 1;
            const double ts[3] = {t0, t0 + 0.5 * (t1 - t0), t1};
            for (int j = y == 0 ? 0 : 1; j < 3; j++) {
                if (y > 0 && j == 1) memcpy(lat, lat + 2 * cols, sizeof(size_t) * cols);
                double r = sqrt(fmax(0.0, 1.0 - ts[j] * ts[j]));
                for (size_t k = 0; k < cols; k++) {
                    double dir[3] = {sn[k] * r, ts[j], -cs[k] * r};
                    lat[(size_t)j * cols + k] = tw_domain_texel_of_dir(d, dir);
                }
            }
        }
        for (int x = 0; x < w; x++) {
            const float *p = env->rgb + 3 * ((size_t)y * (size_t)w + (size_t)x);
            for (int c = 0; c < 3; c++) cx.L[c] = p[c];
            double s0, s1;
            if (env->layout == TW_ENVMAP_CUBE) {
                s0 = (double)x / w;
                s1 = (double)(x + 1) / w;
            } else {
                s0 = 2.0 * TW_PI * x / w;
                s1 = 2.0 * TW_PI * (x + 1) / w;
                cx.edge[0] = s0;
                cx.edge[1] = s1;
                cx.edge[2] = y == 0 ? -INFINITY : TW_PI * y / h;
                cx.edge[3] = y == h - 1 ? INFINITY : TW_PI * (y + 1) / h;
                size_t cols = 2 * (size_t)w + 1, k0 = 2 * (size_t)x, first = lat[k0];
                int same = 1;
                for (int j = 0; j < 3 && same; j++)
                    for (size_t k = k0; k < k0 + 3; k++) same &= lat[(size_t)j * cols + k] == first;
                if (same) {
                    deposit(&cx, first, (s1 - s0) * fabs(t1 - t0));
                    cx.patches++;
                } else {
                    splat(&cx, s0, s1, t0, t1, 0);
                }
                continue;
            }
            splat(&cx, s0, s1, t0, t1, 0);
        }
    }
    free(lat);
    free(sn);
    free(cs);
    if (cx.inner) inner_fill(&cx, env, ipx);
    free(cx.inner), free(ipx);
    double worst = 0.0;
    size_t t = 0;
    for (unsigned f = 0; f < tw_domain_faces(d); f++)
        for (unsigned r = 0; r < n; r++)
            for (unsigned c = 0; c < n; c++, t++) {
                double om = tw_domain_texel_solid_angle(d, f, r, c);
                for (int k = 0; k < 3; k++) rgb[3 * t + (size_t)k] = cx.energy[3 * t + (size_t)k] / om;
                worst = fmax(worst, fabs(cx.area[t] / om - 1.0));
            }
    if (stats) {
        stats->max_coverage_error = worst;
        stats->patches = cx.patches;
    }
    free(cx.energy);
    free(cx.area);
    return TW_OK;
}

/* Lays domain texels out as an image; see envmap.h. */
tw_result tw_envmap_domain_image(const tw_domain *d, const double *rgb, tw_image *img,
                                 tw_error *err)
{
    memset(img, 0, sizeof *img);
    unsigned n = tw_domain_side(d);
    tw_result r = tw_image_alloc(img, "domain image", n, (long long)n * tw_domain_faces(d), err);
    if (r != TW_OK) return r;
    size_t total = tw_domain_texels(d) * 3;
    for (size_t i = 0; i < total; i++) img->rgb[i] = (float)rgb[i];
    img->layout = d->kind == TW_DOMAIN_CUBE ? TW_ENVMAP_CUBE : TW_ENVMAP_UNKNOWN;
    img->source_channels = 3;
    strcpy(img->format, "mem");
    return TW_OK;
}
