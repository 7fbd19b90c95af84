/* obj_sphere.h — the UV sphere the end-to-end tests bake: written as OBJ text so that the
 * test goes through twgen's own mesh reader. */
#ifndef TW_TESTS_OBJ_SPHERE_H
#define TW_TESTS_OBJ_SPHERE_H

#include <math.h>
#include <stdio.h>

/* Writes a UV sphere of radius 1 at the origin (rings × segs, rings ≥ 2) to fp as OBJ
 * vertices with exact outward normals (vn = position) and faces (triangles at the poles,
 * quads between); returns the number of vertices written (the south pole is the last, at
 * that 1-based index), so a caller can append more geometry after it. */
static inline int th_obj_sphere(FILE *fp, int rings, int segs)
{
    fprintf(fp, "v 0 1 0\nvn 0 1 0\n");
    for (int r = 1; r < rings; r++)
        for (int s = 0; s < segs; s++) {
            double th = M_PI * r / rings, ph = 2 * M_PI * s / segs;
            double x = sin(th) * cos(ph), y = cos(th), z = sin(th) * sin(ph);
            fprintf(fp, "v %.9f %.9f %.9f\nvn %.9f %.9f %.9f\n", x, y, z, x, y, z);
        }
    fprintf(fp, "v 0 -1 0\nvn 0 -1 0\n");
    int south = 2 + (rings - 1) * segs;
    for (int s = 0; s < segs; s++) {
        int p = 2 + (s + 1) % segs, q = 2 + s;
        fprintf(fp, "f 1//1 %d//%d %d//%d\n", p, p, q, q);
    }
    for (int r = 0; r < rings - 2; r++)
        for (int s = 0; s < segs; s++) {
            int a = 2 + r * segs + s, b = 2 + r * segs + (s + 1) % segs;
            fprintf(fp, "f %d//%d %d//%d %d//%d %d//%d\n", a, a, b, b, b + segs, b + segs,
                    a + segs, a + segs);
        }
    for (int s = 0; s < segs; s++) {
        int base = 2 + (rings - 2) * segs, p = base + s, q = base + (s + 1) % segs;
        fprintf(fp, "f %d//%d %d//%d %d//%d\n", p, p, q, q, south, south);
    }
    return south;
}

#endif
