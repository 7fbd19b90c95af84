/* test_mesh.c — OBJ and PLY readers: hand-written files of every accepted form and of every
 * error class, then the real meshes in ../shared/data/meshes (counts from SOURCES.txt,
 * bounding boxes computed independently by scanning the text here). */
#include "tests/harness.h"

#include "io/mesh.h"

/* Parses text as format fmt; returns the result and fills *m. */
static tw_result parse(const char *text, size_t n, tw_mesh_format fmt, tw_mesh *m, tw_error *e)
{
    return tw_mesh_parse("t", text, n, fmt, m, e);
}

/* Returns 1 when normal i of m is (x,y,z) to 1e-6. */
static int normal_is(const tw_mesh *m, uint32_t i, double x, double y, double z)
{
    const float *n = m->normals + 3 * (size_t)i;
    return fabs(n[0] - x) < 1e-6 && fabs(n[1] - y) < 1e-6 && fabs(n[2] - z) < 1e-6;
}

/* OBJ: every corner form, polygons, negative indices, CRLF, ignored keywords. */
static void test_obj_forms(void)
{
    const char *src =
        "# a unit square as a quad, then a pentagon with negative indices\r\n"
        "mtllib x.mtl\r\no thing\r\ng group1\r\nusemtl red\r\ns 1\r\n"
        "v 0 0 0\r\nv 1 0 0\r\nv 1 1 0 1.0\r\nv 0 1 0 0.5 0.5 0.5\r\n"
        "vt 0 0\r\nvt 1 0\r\nvn 0 0 2\r\n"
        "f 1/1/1 2/2/1 3//1 4/1\r\n"
        "v 0 0 1\nv 1 0 1\nv 2 1 1\nv 1 2 1\nv 0 1 1\n"
        "f -5 -4 -3 -2 -1   # pentagon\n"
        "l 1 2\np 3\n";
    tw_mesh m;
    tw_error e;
    tw_result r = parse(src, strlen(src), TW_MESH_OBJ, &m, &e);
    CHECK(r == TW_OK, "obj forms parse: %s", e.message);
    if (r != TW_OK) return;
    CHECK(m.vertex_count == 9, "9 vertices, got %u", m.vertex_count);
    CHECK(m.triangle_count == 2 + 3, "quad + pentagon = 5 triangles, got %u", m.triangle_count);
    uint32_t want[15] = {0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7, 4, 7, 8};
    int same = 1;
    for (int i = 0; i < 15; i++) same &= m.triangles[i] == want[i];
    CHECK(same, "fan triangulation with negative indices");
    /* vertices 0..2 had vn (0,0,2) → normalized; vertex 3 named none → area-weighted (+Z). */
    CHECK(normal_is(&m, 0, 0, 0, 1) && normal_is(&m, 2, 0, 0, 1), "file normal normalized");
    CHECK(normal_is(&m, 3, 0, 0, 1), "area-weighted normal for a corner without vn");
    CHECK(m.file_normals == 3, "3 file normals, got %u", m.file_normals);
    CHECK(m.positions[3 * 6 + 0] == 2.0f && m.positions[3 * 6 + 1] == 1.0f, "position v7");
    tw_mesh_free(&m);
    tw_mesh_free(NULL);
}

/* OBJ without normals: area weighting of a tent (two triangles at 90°). */
static void test_obj_area_normals(void)
{
    /* Triangle A in plane z=0 (area 2, normal +Z), triangle B in plane x=0 (area 0.5, +X),
     * sharing vertex 0 → normal ∝ 2·(0,0,1)·2 + 2·0.5·(1,0,0): cross products are 2·area. */
    const char *src = "v 0 0 0\nv 2 0 0\nv 0 2 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 4 5\n";
    tw_mesh m;
    tw_error e;
    CHECK(parse(src, strlen(src), TW_MESH_AUTO, &m, &e) == TW_OK, "tent: %s", e.message);
    double nx = 1.0, nz = 4.0, len = sqrt(nx * nx + nz * nz);
    CHECK(normal_is(&m, 0, nx / len, 0, nz / len), "area-weighted normal %g %g %g",
          m.normals[0], m.normals[1], m.normals[2]);
    CHECK(normal_is(&m, 1, 0, 0, 1), "single-face normal");
    CHECK(m.file_normals == 0 && m.degenerate_normals == 0, "no file normals, none degenerate");
    double lo[3], hi[3];
    tw_mesh_bounds(&m, lo, hi);
    CHECK(lo[0] == 0 && hi[0] == 2 && hi[1] == 2 && hi[2] == 1, "tent bounds");
    tw_mesh_free(&m);
    /* An unreferenced vertex gets +Y and is counted. */
    const char *src2 = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 5 5 5\nf 1 2 3\n";
    CHECK(parse(src2, strlen(src2), TW_MESH_OBJ, &m, &e) == TW_OK, "unreferenced");
    CHECK(m.degenerate_normals == 1 && normal_is(&m, 3, 0, 1, 0), "unreferenced → +Y");
    tw_mesh_free(&m);
}

/* Expects n bytes of text to fail with code and a message containing `needle`. */
static void expect_fail_n(const char *text, size_t n, tw_mesh_format fmt, tw_result code,
                          const char *needle)
{
    tw_mesh m;
    tw_error e;
    memset(&e, 0, sizeof e);
    tw_result r = parse(text, n, fmt, &m, &e);
    CHECK(r == code, "expected code %d for '%.40s...', got %d (%s)", code, text, r, e.message);
    CHECK(strstr(e.message, needle) != NULL, "message '%s' should contain '%s'", e.message,
          needle);
    CHECK(m.vertex_count == 0 && m.positions == NULL, "output zeroed on error");
}

/* Expects NUL-terminated text to fail; see expect_fail_n. */
static void expect_fail(const char *text, tw_mesh_format fmt, tw_result code, const char *needle)
{
    expect_fail_n(text, strlen(text), fmt, code, needle);
}

/* OBJ errors name the line. */
static void test_obj_errors(void)
{
    expect_fail("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", TW_MESH_OBJ, TW_ERR_CORRUPT, "t:4:");
    expect_fail("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", TW_MESH_OBJ, TW_ERR_CORRUPT, "corner 3");
    expect_fail("v 0 0 0\nv 1 0 0\nf -1 -2 -3\n", TW_MESH_OBJ, TW_ERR_CORRUPT, "t:3:");
    expect_fail("v 0 0 0\nv 1 0\n", TW_MESH_OBJ, TW_ERR_CORRUPT, "t:2:");
    expect_fail("v 0 0 nan\n", TW_MESH_OBJ, TW_ERR_CORRUPT, "t:1:");
    expect_fail("v 0 0 1e39\n", TW_MESH_OBJ, TW_ERR_CORRUPT, "t:1:");
    expect_fail("v 0 0 0\nv 1 0 0\r\nf 1 2\r\n", TW_MESH_OBJ, TW_ERR_CORRUPT, "t:3: face has 2");
    expect_fail("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//2 2 3\n", TW_MESH_OBJ,
                TW_ERR_CORRUPT, "t:5:");
    expect_fail("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/x 2 3\n", TW_MESH_OBJ, TW_ERR_CORRUPT, "t:4:");
    expect_fail("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1a 2 3\n", TW_MESH_OBJ, TW_ERR_CORRUPT, "t:4:");
    expect_fail("v 0 0 0\n", TW_MESH_OBJ, TW_ERR_CORRUPT, "no faces");
    expect_fail("", TW_MESH_OBJ, TW_ERR_CORRUPT, "no vertices");
}

/* Appends a little-endian value of n bytes to buf at *len. */
static void put(unsigned char *buf, size_t *len, const void *v, size_t n)
{
    memcpy(buf + *len, v, n);
    *len += n;
}

/* PLY ascii and binary with extra elements and properties skipped. */
static void test_ply_forms(void)
{
    const char *ascii =
        "ply\r\nformat ascii 1.0\r\ncomment hi\r\nobj_info x\r\n"
        "element vertex 4\r\nproperty float x\r\nproperty float y\r\nproperty double z\r\n"
        "property uchar red\r\nproperty list uchar int junk\r\n"
        "element edge 1\r\nproperty int a\r\nproperty int b\r\n"
        "element face 1\r\nproperty uchar flags\r\nproperty list uchar uint vertex_index\r\n"
        "end_header\r\n"
        "0 0 0 255 2 7 8\r\n1 0 0 0 0\r\n1 1 0 3 1 9\r\n0 1 0 1 0\r\n"
        "0 1\r\n"
        "5 4 0 1 2 3\r\n";
    tw_mesh m;
    tw_error e;
    tw_result r = parse(ascii, strlen(ascii), TW_MESH_AUTO, &m, &e);
    CHECK(r == TW_OK, "ascii ply: %s", e.message);
    if (r == TW_OK) {
        CHECK(m.vertex_count == 4 && m.triangle_count == 2, "ascii counts %u %u",
              m.vertex_count, m.triangle_count);
        CHECK(m.triangles[3] == 0 && m.triangles[4] == 2 && m.triangles[5] == 3, "quad fan");
        CHECK(normal_is(&m, 0, 0, 0, 1), "ply area normal +Z");
        tw_mesh_free(&m);
    }
    /* Binary: vertex (double x y z, float nx ny nz, short extra), a skipped element with a
     * list, faces as list int int, one quad and one triangle. */
    const char *hdr = "ply\nformat binary_little_endian 1.0\nelement vertex 4\n"
                      "property double x\nproperty double y\nproperty double z\n"
                      "property float nx\nproperty float ny\nproperty float nz\n"
                      "property short s\n"
                      "element junk 2\nproperty list ushort double vals\n"
                      "element face 2\nproperty list int int vertex_indices\nend_header\n";
    unsigned char buf[1024];
    size_t len = 0;
    put(buf, &len, hdr, strlen(hdr));
    double P[4][3] = {{0, 0, 0}, {2, 0, 0}, {2, 2, 0}, {0, 2, 0.5}};
    for (int i = 0; i < 4; i++) {
        put(buf, &len, P[i], 24);
        float n[3] = {0, (float)i, 1};
        put(buf, &len, n, 12);
        int16_t s = -7;
        put(buf, &len, &s, 2);
    }
    for (int j = 0; j < 2; j++) {
        uint16_t c = (uint16_t)(j + 1);
        put(buf, &len, &c, 2);
        for (int k = 0; k <= j; k++) {
            double d = 1.5;
            put(buf, &len, &d, 8);
        }
    }
    int32_t f1[5] = {4, 0, 1, 2, 3}, f2[4] = {3, 3, 2, 1};
    put(buf, &len, f1, sizeof f1);
    put(buf, &len, f2, sizeof f2);
    r = parse((const char *)buf, len, TW_MESH_AUTO, &m, &e);
    CHECK(r == TW_OK, "binary ply: %s", e.message);
    if (r == TW_OK) {
        CHECK(m.vertex_count == 4 && m.triangle_count == 3, "binary counts %u %u",
              m.vertex_count, m.triangle_count);
        CHECK(m.positions[3 * 3 + 2] == 0.5f && m.positions[3 * 1] == 2.0f, "binary positions");
        CHECK(m.file_normals == 4 && normal_is(&m, 0, 0, 0, 1) &&
                  normal_is(&m, 1, 0, 1 / sqrt(2.0), 1 / sqrt(2.0)),
              "binary file normals normalized");
        CHECK(m.triangles[6] == 3 && m.triangles[7] == 2 && m.triangles[8] == 1, "2nd face");
        tw_mesh_free(&m);
    }
    /* Every truncated prefix of the binary body fails cleanly with the element named. */
    int all_fail = 1, named = 1;
    for (size_t cut = strlen(hdr); cut < len; cut++) {
        memset(&e, 0, sizeof e);
        if (parse((const char *)buf, cut, TW_MESH_PLY, &m, &e) == TW_OK) all_fail = 0;
        if (!strstr(e.message, "t:") && !strstr(e.message, "t: ")) named = 0;
    }
    CHECK(all_fail && named, "truncated binary prefixes fail with a message");
    /* A vertex index out of range names the face by index. */
    int32_t bad = 9;
    memcpy(buf + len - 4, &bad, 4);
    expect_fail_n((const char *)buf, len, TW_MESH_PLY, TW_ERR_CORRUPT, "t: face 1: vertex index 9");
}

/* PLY errors. */
static void test_ply_errors(void)
{
    expect_fail("ply\nformat binary_big_endian 1.0\nend_header\n", TW_MESH_PLY,
                TW_ERR_UNSUPPORTED, "binary_big_endian");
    expect_fail("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n", TW_MESH_PLY,
                TW_ERR_CORRUPT, "end_header");
    expect_fail("ply\nformat ascii 1.0\nelement vertex 1000000000\nproperty float x\n"
                "property float y\nproperty float z\nelement face 0\n"
                "property list uchar int vertex_indices\nend_header\n0 0 0\n",
                TW_MESH_PLY, TW_ERR_CORRUPT, "claims 1000000000");
    expect_fail("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                "end_header\n0 0 0\n1 0 0\n0 1\n3 0 1 2\n",
                TW_MESH_PLY, TW_ERR_CORRUPT, "t:12:");
    expect_fail("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n",
                TW_MESH_PLY, TW_ERR_CORRUPT, "t:13: vertex index 3");
    expect_fail("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2.5\n",
                TW_MESH_PLY, TW_ERR_CORRUPT, "t:13:");
    expect_fail("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
                "element face 0\nproperty list uchar int vertex_indices\nend_header\n0 0\n", TW_MESH_PLY, TW_ERR_CORRUPT, "x, y or z");
    expect_fail("ply\nformat ascii 1.0\nelement vertex 1\nproprety float x\nend_header\n",
                TW_MESH_PLY, TW_ERR_CORRUPT, "t:4: malformed");
}

/* Independent scan of an OBJ: counts 'v ' lines and bounds of their coordinates, counts face
 * triangles. */
static void scan_obj(const char *path, uint32_t *nv, uint32_t *nt, double lo[3], double hi[3])
{
    FILE *fp = fopen(path, "r");
    char line[4096];
    *nv = *nt = 0;
    while (fp && fgets(line, sizeof line, fp)) {
        double x[3];
        if (line[0] == 'v' && (line[1] == ' ' || line[1] == '\t') && sscanf(line + 2, "%lf %lf %lf", x, x + 1, x + 2) == 3) {
            for (int a = 0; a < 3; a++) {
                if (*nv == 0 || x[a] < lo[a]) lo[a] = x[a];
                if (*nv == 0 || x[a] > hi[a]) hi[a] = x[a];
            }
            (*nv)++;
        } else if (line[0] == 'f' && (line[1] == ' ' || line[1] == '\t')) {
            int c = 0;
            for (char *s = strtok(line + 2, " \t\r\n"); s; s = strtok(NULL, " \t\r\n")) c++;
            *nt += (uint32_t)(c - 2);
        }
    }
    if (fp) fclose(fp);
}

/* One real file: documented counts and the independently scanned bounds. */
static void check_real(const char *rel, uint32_t nv, uint32_t nt, double ylo, double yhi)
{
    char *path = th_data(rel);
    if (!path) return;
    tw_mesh m;
    tw_error e;
    tw_result r = tw_mesh_load(path, &m, &e);
    CHECK(r == TW_OK, "%s: %s", rel, e.message);
    if (r == TW_OK) {
        CHECK(m.vertex_count == nv, "%s: %u vertices, documented %u", rel, m.vertex_count, nv);
        CHECK(m.triangle_count == nt, "%s: %u triangles, documented %u", rel, m.triangle_count, nt);
        double lo[3], hi[3];
        tw_mesh_bounds(&m, lo, hi);
        if (ylo == ylo) {
            CHECK(fabs(lo[1] - ylo) < 0.0015 && fabs(hi[1] - yhi) < 0.0015,
                  "%s: y range %g..%g, documented %g..%g", rel, lo[1], hi[1], ylo, yhi);
        }
        if (strstr(rel, ".obj")) {
            uint32_t sv, st;
            double slo[3], shi[3];
            scan_obj(path, &sv, &st, slo, shi);
            CHECK(sv == m.vertex_count && st == m.triangle_count, "%s: scan %u/%u", rel, sv, st);
            for (int a = 0; a < 3; a++)
                CHECK(fabs(lo[a] - slo[a]) < 1e-6 * (1 + fabs(slo[a])) &&
                          fabs(hi[a] - shi[a]) < 1e-6 * (1 + fabs(shi[a])),
                      "%s: bounds axis %d %g..%g vs scan %g..%g", rel, a, lo[a], hi[a], slo[a],
                      shi[a]);
        }
        int unit = 1;
        for (uint32_t i = 0; i < m.vertex_count; i++) {
            const float *n = m.normals + 3 * (size_t)i;
            double l = sqrt((double)n[0] * n[0] + (double)n[1] * n[1] + (double)n[2] * n[2]);
            if (fabs(l - 1) > 1e-5) unit = 0;
        }
        CHECK(unit, "%s: all normals unit", rel);
        printf("%s: %u v, %u tri, bbox (%g %g %g)..(%g %g %g), file normals %u, degenerate %u\n",
               rel, m.vertex_count, m.triangle_count, lo[0], lo[1], lo[2], hi[0], hi[1], hi[2],
               m.file_normals, m.degenerate_normals);
        tw_mesh_free(&m);
    }
    free(path);
}

/* Returns 0 when all checks passed. */
int main(void)
{
    test_obj_forms();
    test_obj_area_normals();
    test_obj_errors();
    test_ply_forms();
    test_ply_errors();
    check_real("meshes/stanford/bunny_probulator_2503v.obj", 2503, 4968, 0.033, 0.187);
    check_real("meshes/stanford/stanford-bunny_35947v.obj", 35947, 69451, NAN, NAN);
    check_real("meshes/stanford/dragon_vrip_res4.ply", 5205, 11102, NAN, NAN);
    check_real("meshes/stanford/dragon_vrip_res3.ply", 22998, 47794, NAN, NAN);
    check_real("meshes/teapot/teapot_common3d.obj", 3644, 6320, NAN, NAN);
    /* SOURCES.txt says 24 v, but the file has 72 `v` lines: 24 separated by spaces and 48 by
     * tabs (the 18 quads reference all of them); 72 is right, the note counted "v " only. */
    check_real("meshes/cornell_box/CornellBox-Original.obj", 72, 36, 0.0, 1.99);
    return th_finish("test_mesh");
}
