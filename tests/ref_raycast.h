/* ref_raycast.h — a brute-force camera ray cast for the tests: the independent reference the
 * observation readers (solver/observe) are checked against.  The camera math is written out
 * here (forward, right = forward × up, up' = right × forward, pixel centres at i + 0.5,
 * vertical fov), and every triangle is intersected (Möller–Trumbore): slow and obvious. */
#ifndef TW_TESTS_REF_RAYCAST_H
#define TW_TESTS_REF_RAYCAST_H

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "triwave/scene.h"

/* The orthonormal frame of view vw: forward f, right r = f × up (normalized), up u = r × f. */
static inline void th_camera_frame(const tw_scene_view *vw, double f[3], double r[3], double u[3])
{
    for (int a = 0; a < 3; a++) f[a] = vw->target[a] - vw->eye[a];
    double fl = sqrt(f[0] * f[0] + f[1] * f[1] + f[2] * f[2]);
    for (int a = 0; a < 3; a++) f[a] /= fl;
    r[0] = f[1] * vw->up[2] - f[2] * vw->up[1];
    r[1] = f[2] * vw->up[0] - f[0] * vw->up[2];
    r[2] = f[0] * vw->up[1] - f[1] * vw->up[0];
    double rl = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    for (int a = 0; a < 3; a++) r[a] /= rl;
    u[0] = r[1] * f[2] - r[2] * f[1];
    u[1] = r[2] * f[0] - r[0] * f[2];
    u[2] = r[0] * f[1] - r[1] * f[0];
}

/* Writes to d the (unnormalized) direction of view vw's camera ray through image point
 * (sx, sy), in pixels, of a width × height image. */
static inline void th_camera_ray(const tw_scene_view *vw, unsigned width, unsigned height,
                                 double sx, double sy, double d[3])
{
    double f[3], r[3], u[3];
    th_camera_frame(vw, f, r, u);
    double t = tan(vw->fov_deg * M_PI / 360), asp = (double)width / height;
    double cx = (sx / width - 0.5) * 2 * t * asp, cy = (0.5 - sy / height) * 2 * t;
    for (int a = 0; a < 3; a++) d[a] = f[a] + cx * r[a] + cy * u[a];
}

/* Intersects the ray eye + t d (t > 0) with every triangle of (pos, tri, nt); writes the
 * colour interpolated at the nearest hit (barycentric in world space, which is what
 * perspective-correct interpolation in the image equals) to out and, when tv is not NULL,
 * the hit triangle's vertices to tv.  Returns 0 when the ray hits nothing. */
static inline int th_ray_nearest(const double eye[3], const double d[3], const float *pos,
                                 const uint32_t *tri, size_t nt, const double *colors,
                                 double out[3], uint32_t *tv)
{
    double best = INFINITY, bb[3] = {0, 0, 0};
    uint32_t hv[3] = {0, 0, 0};
    for (size_t k = 0; k < nt; k++) {
        const float *p0 = pos + 3 * tri[3 * k], *p1 = pos + 3 * tri[3 * k + 1],
                    *p2 = pos + 3 * tri[3 * k + 2];
        double e1[3], e2[3], s0[3], pv[3], qv[3];
        for (int a = 0; a < 3; a++)
            e1[a] = p1[a] - p0[a], e2[a] = p2[a] - p0[a], s0[a] = eye[a] - p0[a];
        pv[0] = d[1] * e2[2] - d[2] * e2[1];
        pv[1] = d[2] * e2[0] - d[0] * e2[2];
        pv[2] = d[0] * e2[1] - d[1] * e2[0];
        double det = e1[0] * pv[0] + e1[1] * pv[1] + e1[2] * pv[2];
        if (fabs(det) < 1e-14) continue;
        double b1 = (s0[0] * pv[0] + s0[1] * pv[1] + s0[2] * pv[2]) / det;
        qv[0] = s0[1] * e1[2] - s0[2] * e1[1];
        qv[1] = s0[2] * e1[0] - s0[0] * e1[2];
        qv[2] = s0[0] * e1[1] - s0[1] * e1[0];
        double b2 = (d[0] * qv[0] + d[1] * qv[1] + d[2] * qv[2]) / det;
        double th = (e2[0] * qv[0] + e2[1] * qv[1] + e2[2] * qv[2]) / det;
        if (b1 < -1e-9 || b2 < -1e-9 || b1 + b2 > 1 + 1e-9 || th <= 0 || th >= best) continue;
        best = th, bb[0] = 1 - b1 - b2, bb[1] = b1, bb[2] = b2;
        for (int a = 0; a < 3; a++) hv[a] = tri[3 * k + a];
    }
    if (!isfinite(best)) return 0;
    for (int c = 0; c < 3; c++)
        out[c] = bb[0] * colors[3 * hv[0] + c] + bb[1] * colors[3 * hv[1] + c] +
                 bb[2] * colors[3 * hv[2] + c];
    if (tv)
        for (int a = 0; a < 3; a++) tv[a] = hv[a];
    return 1;
}

#endif
