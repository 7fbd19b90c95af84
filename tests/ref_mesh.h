/* ref_mesh.h — the inverse tests' small scene, written as an OBJ: a UV sphere of radius 1
 * (rings × segs) and above it a disk of radius 0.9 at height 1.5, off-centre by 0.4 in x,
 * facing down, cut into disk_segs triangles (it shadows the sphere's top from most of the
 * upper hemisphere and is itself observed).  Header-only; include after <stdio.h>, <math.h>. */
#ifndef TW_TESTS_REF_MESH_H
#define TW_TESTS_REF_MESH_H

#include <math.h>
#include <stdio.h>

/* Writes the sphere-under-a-disk OBJ to path (rings ≥ 3, segs ≥ 3, disk_segs ≥ 3). */
static inline void th_write_sphere_disk(const char *path, int rings, int segs, int disk_segs)
{
    FILE *fp = fopen(path, "w");
    if (!fp) return;
    fprintf(fp, "v 0 1 0\n");
    for (int r = 1; r < rings; r++)
        for (int s = 0; s < segs; s++) {
            double th = M_PI * r / rings, ph = 2 * M_PI * s / segs;
            fprintf(fp, "v %.9f %.9f %.9f\n", sin(th) * cos(ph), cos(th), sin(th) * sin(ph));
        }
    fprintf(fp, "v 0 -1 0\n");
    int south = 2 + (rings - 1) * segs;
    for (int s = 0; s < segs; s++) fprintf(fp, "f 1 %d %d\n", 2 + (s + 1) % segs, 2 + s);
    for (int r = 0; r < rings - 2; r++)
        for (int s = 0; s < segs; s++) {
            int a = 2 + r * segs + s, b = 2 + r * segs + (s + 1) % segs;
            fprintf(fp, "f %d %d %d\nf %d %d %d\n", a, b, b + segs, a, b + segs, a + segs);
        }
    for (int s = 0; s < segs; s++) {
        int base = 2 + (rings - 2) * segs;
        fprintf(fp, "f %d %d %d\n", base + s, base + (s + 1) % segs, south);
    }
    int c = south + 1;
    fprintf(fp, "v 0.4 1.5 0\n");
    for (int s = 0; s < disk_segs; s++) {
        double ph = 2 * M_PI * s / disk_segs;
        fprintf(fp, "v %.9f 1.5 %.9f\n", 0.4 + 0.9 * cos(ph), 0.9 * sin(ph));
    }
    for (int s = 0; s < disk_segs; s++)
        fprintf(fp, "f %d %d %d\n", c, c + 1 + s, c + 1 + (s + 1) % disk_segs);
    fclose(fp);
}

#endif
