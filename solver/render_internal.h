/* render_internal.h — the forward-rendering core of twsolve (private to the tree).
 *
 * Every path evaluates, per vertex, B = ∫_S² V·L·ρ̃ over the domain's faces, where the
 * BRDF factor ρ̃ carries max(cos θ, 0) and the solid-angle Jacobian (docs/SOLVER.md):
 *   - light:     an environment map resampled to the domain (per-texel RGB averages),
 *                projected per face into the light family and optionally cut to a budget;
 *   - haar:      Ng et al. 2004's closed-form Haar triple product (parent sums), no tensor;
 *   - tensor:    C_ijk from a tensor file, contracted with the light once (M_ik) and then a
 *                sparse bilinear form per vertex (render_tensor.c);
 *   - reference: Σ_texels V·L·ρ·cos⁺·Ω at the reference level, no wavelets (ground truth).
 *
 * Layout invariants shared by all paths:
 *   1. A domain-wide index is face·N² + b, b = row·N + col in the PyWavelets 2D layout.
 *   2. Light coefficients are RGB interleaved doubles: coef[3·index + channel].
 *   3. Sparse per-vertex sets are (idx u32, val f32) arrays with unique indices, any order.
 *   4. All accumulation is in double; a vertex's result never depends on the thread count
 *      (each vertex is summed by one thread in a fixed order). */
#ifndef TW_SOLVER_RENDER_INTERNAL_H
#define TW_SOLVER_RENDER_INTERNAL_H

#include <stddef.h>
#include <stdint.h>

#include "format/common/cli_internal.h"
#include "triwave/common.h"
#include "triwave/family.h"
#include "triwave/scene.h"
#include "triwave/sphere.h"

/* ---- light ------------------------------------------------------------------------- */

/* Light coefficients of one environment map on a domain. */
typedef struct tw_light {
    tw_domain dom;   /* domain kind and level L */
    unsigned faces;  /* 6 (cube) or 1 (octa) */
    unsigned side;   /* N = 2^L */
    size_t count;    /* faces·N² coefficients per channel */
    double *coef;    /* 3·count, RGB interleaved, domain-wide index order (owned) */
    size_t kept;     /* coefficients with a nonzero channel after the budget */
} tw_light;

/* Projects per-texel RGB radiance (texels[3·t + c], t domain-wide texel index, finite)
 * into family `fam` per face (tw_dwt2_project); fills *out (free with tw_light_free).
 * Returns TW_ERR_INVALID_ARGUMENT naming the texel for a non-finite value. */
tw_result tw_light_project(tw_light *out, const tw_domain *dom, const tw_family *fam,
                           const float *texels, tw_error *err);

/* Keeps the n coefficients of largest RGB norm — over the whole domain, or per face when
 * per_face != 0 — and zeroes the rest; n = 0 keeps everything.  Ties break by lower index,
 * so the result is deterministic.  Returns TW_ERR_OUT_OF_MEMORY on allocation failure. */
tw_result tw_light_budget(tw_light *l, size_t n, int per_face, tw_error *err);

/* Frees the coefficients; NULL or a zeroed light is fine. */
void tw_light_free(tw_light *l);

/* ---- sparse per-vertex sets ---------------------------------------------------------- */

/* CSR sets of many vertices: vertex v owns entries [off[v], off[v+1]). */
typedef struct tw_csr {
    size_t rows;      /* vertices */
    uint64_t *off;    /* rows + 1 offsets (owned) */
    uint32_t *idx;    /* domain-wide basis indices (owned) */
    float *val;       /* values (owned) */
} tw_csr;

/* Copies `src` keeping per row the n entries of largest |value| (ties: lower index), rows
 * then sorted by index; n = 0 copies all (sorted).  Returns TW_ERR_OUT_OF_MEMORY. */
tw_result tw_csr_truncate(const tw_csr *src, size_t n, tw_csr *dst, tw_error *err);

/* Frees the arrays of a tw_csr built by this module; NULL or zeroed is fine. */
void tw_csr_free(tw_csr *c);

/* ---- Haar closed form (Ng et al. 2004), as a depth-first merge (haar.c) ---------------- */

/* Depth-first keys, the storage order of the Haar path (kept by tw_haar_prepare and
 * tw_haar_pack; haar.c's header derives the evaluation from them):
 *   1. The φ0 of face f has key f << (2L + 4).  Node (l, ty, tx) of face f (its wavelets ad,
 *      da, dd) has key ((f << 2L) | m << 2(L − l)) << 4 | (l + 1), m the Morton code of
 *      (ty, tx) (two bits per level, coarsest first, the ty bit the higher one).  The low
 *      four bits, lev = key & 15, are 0 for φ0 and l + 1 for a node.
 *   2. Ascending keys are the depth-first pre-order of each face's quadtree, faces in order,
 *      every node after its ancestors (and after its face's φ0).
 *   3. The keys of a node's subtree (it and its descendants) are exactly those in
 *      [key & ~15, (key & ~15) + (1 << shift(lev))); a descendant with key k lies in the
 *      child quadrant q = (k >> qshift(lev)) & 3 (bit 0: second half in u, bit 1: in v).
 *   4. All keys are below TW_HAAR_KEY_END (= INT32_MAX), which ends every packed row. */
#define TW_HAAR_KEY_END 0x7fffffffu

/* Constants of one key level lev (0 = φ0, l + 1 = node level l). */
typedef struct tw_haar_level {
    uint32_t shift;     /* subtree span 1 << shift; key >> shift = face·4^l + m (φ0: face) */
    uint32_t qshift;    /* child quadrant of a descendant key k: (k >> qshift) & 3 */
    size_t lbase;       /* first light-table entry of this level */
    double amp;         /* 2^l, the value C of the three distinct wavelets of a node (φ0: 0) */
    double inc[3][4];   /* what a unit ad, da, dd coefficient adds on each child quadrant
                           (2^l·sign); φ0: zero */
} tw_haar_level;

/* The per-level constants the vector kernel reads, packed together. */
typedef struct tw_haar_kparam {
    uint32_t shift;     /* = tw_haar_level.shift */
    uint32_t qshift;    /* = tw_haar_level.qshift */
    uint64_t lbase12;   /* 12·lbase: offset of the level's first entry, in doubles */
    double amp;         /* = tw_haar_level.amp */
    uint32_t span;      /* 1 << shift: a subtree's extent in keys */
    uint32_t pad;       /* (alignment) */
    const double *tbase; /* table + lbase12: the level's first entry */
} tw_haar_kparam;

/* The light prepared for the Haar path: one table entry of 12 doubles per φ0 and per node,
 * level-major (entry lbase(lev) + (key >> shift(lev))), 96 bytes so that every group of four
 * is 32-byte aligned: for each channel c = R, G, B the four values (P, ad, da, dd), P the
 * light's parent sum on the node's square (φ0 and every coarser wavelet; for a φ0 entry the
 * φ0 coefficient itself, and ad = da = dd = 0). */
typedef struct tw_haar_light {
    unsigned faces;     /* 6 or 1 */
    unsigned level;     /* L */
    size_t entries;     /* table entries: faces·(1 + (4^L − 1)/3) */
    double *table;      /* entries × 12 doubles, 64-byte aligned (owned) */
    uint32_t *skey;     /* N²: face index b → key within the face << 2 | type slot (owned) */
    tw_haar_level lev[TW_DOMAIN_MAX_LEVEL + 1]; /* per lev = key & 15 */
    tw_haar_kparam kp[16];                      /* the same, compact, per lev (0..L used) */
} tw_haar_light;

/* One node of a packed V or ρ̃ row: the coefficients of its three wavelets. */
typedef struct tw_haar_node {
    uint32_t key;       /* depth-first key (invariant 1) or TW_HAAR_KEY_END */
    float w[3];         /* ad, da, dd coefficients; a φ0 node holds φ0 in w[0], zeros */
} tw_haar_node;

/* Per-vertex sets repacked for the Haar path: each row's coefficients grouped per node, in
 * ascending key order, closed by one TW_HAAR_KEY_END node.  A storage order of one signal
 * only: V and ρ̃ are packed independently and meet only in tw_haar_eval. */
typedef struct tw_haar_rows {
    size_t rows;        /* vertices */
    unsigned faces;     /* faces of the domain */
    uint64_t *off;      /* rows + 1: row r owns nodes [off[r], off[r+1]) (owned) */
    uint32_t *face;     /* rows·(faces + 1): start of face f in row r, relative to off[r];
                           entry `faces` is the sentinel's position (owned) */
    tw_haar_node *node; /* the nodes (owned) */
} tw_haar_rows;

/* Prepares `light` (which must be Haar coefficients) for tw_haar_eval: the table of parent
 * sums and coefficients in key order (copies what it needs).  Returns
 * TW_ERR_OUT_OF_MEMORY on allocation failure. */
tw_result tw_haar_prepare(const tw_light *light, tw_haar_light *out, tw_error *err);

/* Frees what tw_haar_prepare allocated; NULL or zeroed is fine. */
void tw_haar_free(tw_haar_light *h);

/* Packs the rows r ≡ 0 (mod stride; 0 = 1) of `src` (any order within a row, unique
 * indices) for h's domain; other rows are packed empty.  TW_ERR_INVALID_ARGUMENT names a
 * row and index ≥ faces·N²; TW_ERR_OUT_OF_MEMORY.  Fills *out (free with
 * tw_haar_rows_free). */
tw_result tw_haar_pack(const tw_haar_light *h, const tw_csr *src, size_t stride,
                       tw_haar_rows *out, tw_error *err);

/* Frees what tw_haar_pack allocated; NULL or zeroed is fine. */
void tw_haar_rows_free(tw_haar_rows *r);

/* Computes out[c] = Σ_ijk V_i L_j ρ̃_k C_ijk for the Haar basis in closed form for row `row`
 * of the packed V rows v and ρ̃ rows rho (packed for h), in one merge pass per face. */
void tw_haar_eval(const tw_haar_light *h, const tw_haar_rows *v, const tw_haar_rows *rho,
                  size_t row, double out[3]);

/* Kernels of tw_haar_eval: the CPU's best (auto), portable C, AVX2 + FMA + BMI2 (x86-64). */
enum { TW_HAAR_AUTO = 0, TW_HAAR_PORTABLE = 1, TW_HAAR_AVX2 = 2 };

/* tw_haar_eval with a chosen kernel; TW_HAAR_AVX2 (and AUTO) run the portable kernel on a
 * CPU without AVX2, FMA and BMI2 (every L; the AVX2 kernel keeps its stack in one vector
 * up to L = 7, in two above).  The kernels agree to rounding (about 1e-16
 * relative); a given kernel always sums a vertex in the same order. */
void tw_haar_eval_with(int kernel, const tw_haar_light *h, const tw_haar_rows *v,
                       const tw_haar_rows *rho, size_t row, double out[3]);

/* Returns the name of the kernel tw_haar_eval runs on this CPU at every L ("avx2" or
 * "portable"). */
const char *tw_haar_kernel(void);

/* ---- reference (no wavelets) ------------------------------------------------------- */

/* Geometry of the reference domain, computed once: per texel the centre direction and the
 * exact solid angle (sub × sub sub-texels per texel, midpoint rule inside each). */
typedef struct tw_ref_grid {
    tw_domain dom;   /* reference domain (level L_ref) */
    size_t texels;   /* faces·N_ref² */
    unsigned sub;    /* sub-texels per texel side (1 = texel centres) */
    float *dir;      /* texels·sub²·3 unit directions (owned) */
    float *omega;    /* texels·sub² exact solid angles (owned) */
} tw_ref_grid;

/* Builds the grid of `dom` with sub × sub sub-texels per texel (1 ≤ sub ≤ 8). */
tw_result tw_ref_grid_create(const tw_domain *dom, unsigned sub, tw_ref_grid *out,
                             tw_error *err);

/* Frees the grid's arrays; NULL or zeroed is fine. */
void tw_ref_grid_free(tw_ref_grid *g);

/* Computes out[c] = Σ_t V_t · L_t,c · Σ_s ρ(ω_o, ω_s) max(n·ω_s, 0) Ω_s over the grid's
 * texels t and sub-texels s, in double: V_t = escaped[t]/255 (escaped NULL: V = 1), light
 * = per-texel RGB averages at the grid's level (3·texels floats), n and wo unit vectors. */
void tw_reference_eval(const tw_ref_grid *g, const float *light, const uint8_t *escaped,
                       const tw_brdf *brdf, const double n[3], const double wo[3],
                       double out[3]);

/* ---- tensor file path ---------------------------------------------------------------- */

struct tw_tensor;

/* The light contracted with a tensor, restricted to the basis indices the scene uses:
 * M_f[r][c] = Σ_j C(i_r, j, k_c) L_{f,j} for each face f, row r over the V indices and column
 * c over the ρ̃ indices that occur in any vertex.  Built by one pass over the selected
 * tensor blocks per group of faces that fits the memory cap. */
/* Doubles per cell of the contracted light: RGB and a zero pad, so a cell is one aligned
 * 32-byte load for the vector kernel. */
#define TW_M_CELL 4

typedef struct tw_contracted {
    unsigned faces;       /* faces of the domain */
    unsigned level;       /* L */
    size_t n2;            /* N² = 4^L basis functions per face (a power of two: the kernels
                             split indices with a shift and a mask) */
    int32_t *row_of;      /* n2: row of face index b in M, or −1 (owned) */
    int32_t *col_of;      /* n2: column of face index b in M, or −1 (owned) */
    size_t rows, cols;    /* |U_V|, |U_ρ| */
    double *m;            /* faces·rows·cols·TW_M_CELL, M_f[(r·cols + c)·TW_M_CELL + ch],
                             ch < 3; the fourth double of a cell is 0 (owned, 64-B aligned) */
    uint64_t visited;     /* tensor entries visited while contracting */
    uint64_t used;        /* entries that contributed */
    unsigned passes;      /* passes over the tensor (face groups) */
    double seconds;       /* contraction wall time */
} tw_contracted;

/* Contracts `light` (coefficients in the tensor's F2) with tensor t for the index sets used
 * by the V rows `v` and ρ̃ rows `rho` (domain-wide indices); memory of M is capped at
 * cap_bytes per pass (faces are grouped to fit; a single face larger than the cap fails with
 * TW_ERR_OUT_OF_MEMORY naming the size).  Only blocks whose (level, type) per slot can meet
 * the used sets are decompressed.  Entries with |C| <= eps are ignored (eps 0: all that the
 * file holds).  Fills *out (free with tw_contracted_free). */
tw_result tw_contract_light(struct tw_tensor *t, const tw_light *light, const tw_csr *v,
                            const tw_csr *rho, double eps, size_t cap_bytes,
                            tw_contracted *out, tw_error *err);

/* Frees the contraction; NULL or zeroed is fine. */
void tw_contracted_free(tw_contracted *m);

/* Computes out[c] = Σ_{i∈V, k∈ρ̃, same face} V_i ρ̃_k M_f[i][k] for one vertex whose indices
 * were all part of the contraction (others are ignored). */
void tw_contracted_eval(const tw_contracted *m, const uint32_t *vi, const float *vv, size_t nv,
                        const uint32_t *ri, const float *rv, size_t nr, double out[3]);

/* Kernels of tw_contracted_eval: the CPU's best (auto), portable C, AVX2 + FMA (x86-64). */
enum { TW_BILINEAR_AUTO = 0, TW_BILINEAR_PORTABLE = 1, TW_BILINEAR_AVX2 = 2 };

/* tw_contracted_eval with a chosen kernel (AVX2 falls back to portable on a CPU without it);
 * the kernels agree to rounding, each sums a vertex in one fixed order. */
void tw_contracted_eval_with(int kernel, const tw_contracted *m, const uint32_t *vi,
                             const float *vv, size_t nv, const uint32_t *ri, const float *rv,
                             size_t nr, double out[3]);

/* Returns the number of cells of M that tw_contracted_eval multiplies for one vertex: per
 * face, the V entries with a row times the ρ̃ entries with a column.  The work measure of
 * the bilinear form (the Haar merge's is the nodes, nv + nr). */
uint64_t tw_contracted_cells(const tw_contracted *m, const uint32_t *vi, size_t nv,
                             const uint32_t *ri, size_t nr);

/* Returns the name of the kernel tw_contracted_eval runs on this CPU ("avx2" or "portable"). */
const char *tw_bilinear_kernel(void);

/* ---- per-vertex drivers (render.c) ----------------------------------------------------- */

/* Loads every chunk of one signal of scene s into one CSR (rows = vertices). */
tw_result tw_scene_load_all(tw_scene *s, tw_scene_signal which, tw_csr *out, tw_error *err);

/* How a wavelet-domain render evaluates each vertex. */
typedef struct tw_eval_plan {
    const tw_haar_light *haar;     /* Haar closed form, or NULL */
    const tw_haar_rows *haar_v;    /*   with haar: the V rows packed by tw_haar_pack */
    const tw_haar_rows *haar_rho;  /*   with haar: the ρ̃ rows packed by tw_haar_pack */
    const tw_contracted *tensor;   /* tensor contraction, or NULL (exactly one is set) */
    int haar_kernel;               /* with haar: TW_HAAR_AUTO (0) or a forced kernel */
} tw_eval_plan;

/* Evaluates rows [0, v->rows) with step `stride` (1 = all) of V and ρ̃ with `threads`
 * OpenMP threads into rgb[3·vertex]; other rows are left untouched.  Returns the wall
 * seconds of the loop; *cpu_seconds (may be NULL) gets the CPU time the threads spent in
 * their share of the loop (not waiting), which other processes on a loaded machine do not
 * inflate.  Results do not depend on the thread count. */
double tw_render_wavelet(const tw_eval_plan *plan, const tw_csr *v, const tw_csr *rho,
                         size_t stride, unsigned threads, double *rgb, double *cpu_seconds);

/* Evaluates the reference path for scene s: per vertex (step `stride`) Σ_texels V·L·ρ·cos⁺·Ω
 * at the scene's reference level from its reference visibility (streamed chunk by chunk)
 * and the light texels at that level (3·texels floats), into rgb[3·vertex].  *seconds gets
 * the wall time; progress (may be NULL) is advanced by the vertices of each chunk.
 * TW_ERR_NOT_FOUND when the scene has no reference visibility. */
tw_result tw_render_reference(tw_scene *s, const tw_ref_grid *grid, const float *light_ref,
                              size_t stride, unsigned threads, double *rgb, double *seconds,
                              tw_progress *progress, tw_error *err);

/* Returns the relative RMS error sqrt(Σ|B − R|²/Σ|R|²) over RGB of the rows with step
 * stride (0 when both are zero). */
double tw_relative_rms(const double *b, const double *ref, size_t rows, size_t stride);

/* ---- outputs (raster.c) ---------------------------------------------------------------- */

/* A pinhole camera looking from eye at target. */
typedef struct tw_camera {
    double eye[3];    /* position */
    double target[3]; /* look-at point */
    double up[3];     /* approximate up vector */
    double fov_deg;   /* vertical field of view, degrees (0 < fov < 180) */
} tw_camera;

/* Rasterizes triangles with per-vertex RGB colours (Gouraud, perspective-correct) through a
 * z-buffer into rgb[3·(y·width + x)] (row 0 at the top); pixels no triangle covers get
 * `background`; coverage[y·width + x] (may be NULL) gets 1 where covered.  Pixel centres are
 * sampled; triangles crossing the near plane are skipped.  TW_ERR_INVALID_ARGUMENT for a
 * degenerate camera, TW_ERR_OUT_OF_MEMORY for the z-buffer. */
tw_result tw_raster_render(const tw_camera *cam, unsigned width, unsigned height,
                           const float *positions, const double *colors, size_t vertices,
                           const uint32_t *triangles, size_t ntri, const float background[3],
                           float *rgb, uint8_t *coverage, tw_error *err);

/* Writes an ASCII PLY with float vertex properties x y z red green blue and the faces
 * (vertex_indices) atomically to path; colours are the linear radiance, not clamped. */
tw_result tw_ply_write(const char *path, const float *positions, const double *colors,
                       size_t vertices, const uint32_t *triangles, size_t ntri, tw_error *err);

/* ---- one render job (job.c) ------------------------------------------------------------- */

enum { TW_PATH_TENSOR = 1, TW_PATH_HAAR = 2, TW_PATH_REFERENCE = 3 };

/* Everything one wavelet-domain render needs; rows already cut to their budgets. */
typedef struct tw_render_request {
    int path;                     /* TW_PATH_TENSOR or TW_PATH_HAAR */
    const tw_scene_info *info;    /* the scene's settings (domain, families) */
    const tw_csr *v;              /* V rows, one per vertex */
    const tw_csr *rho;            /* ρ̃ rows, one per vertex */
    struct tw_tensor *tensor;     /* tensor path: the tensor file */
    const float *texels;          /* light, per-texel RGB at the scene's domain and level */
    size_t budget_l;              /* light coefficients kept (0 = all) */
    int budget_per_face;          /* 1: budget_l per face, 0: over the whole domain */
    double eps;                   /* tensor path: extra |C| threshold (0 = the file's) */
    size_t cap_bytes;             /* tensor path: memory cap of the contraction per pass */
    size_t stride;                /* evaluate every stride-th vertex (1 = all) */
    unsigned threads;             /* OpenMP threads of the vertex loop */
    double min_seconds;           /* repeat the vertex loop until this much time has passed
                                     and report the fastest pass (0 = one pass) */
    tw_contracted *reuse;         /* tensor path, optional: an empty one (m NULL) receives the
                                     contraction and is kept for the caller (who frees it);
                                     a filled one is used as is (same light, budget_l, eps,
                                     and rows that are subsets of the ones it was built for) */
    const tw_csr *plan_v;         /* optional: rows whose index sets the contraction covers */
    const tw_csr *plan_rho;       /*   (supersets of v, rho; NULL = v, rho) */
} tw_render_request;

/* What a render measured. */
typedef struct tw_render_stats {
    double setup_seconds;         /* light projection + Haar prep or tensor contraction */
    double eval_seconds;          /* the per-vertex loop, wall (fastest pass) */
    double eval_cpu_seconds;      /* the per-vertex loop, CPU time of all threads (fastest) */
    unsigned passes_timed;        /* passes of the vertex loop that were timed */
    size_t evaluated;             /* vertices evaluated */
    size_t light_kept;            /* light coefficients after the budget */
    uint64_t nnz_v, nnz_rho;      /* coefficients in the evaluated rows */
    uint64_t cells;               /* tensor path: cells of M multiplied (tw_contracted_cells);
                                     Haar path: 0 */
    uint64_t tensor_visited;      /* tensor entries visited by the contraction */
    uint64_t tensor_used;         /* of which contributed */
    size_t m_rows, m_cols;        /* size of the contracted M per face */
    unsigned passes;              /* passes over the tensor */
} tw_render_stats;

/* Checks that a tensor fits a scene: same L, F1 = V family, F3 = ρ̃ family (filters compared);
 * TW_ERR_INVALID_ARGUMENT naming both sides otherwise. */
tw_result tw_render_check_tensor(struct tw_tensor *t, const tw_scene_info *info, tw_error *err);

/* Runs one wavelet-domain render into rgb[3·vertex] (rows not evaluated are untouched). */
tw_result tw_render_run(const tw_render_request *q, double *rgb, tw_render_stats *st,
                        tw_error *err);

/* ---- light input and image output (light_io.c, on io/envmap.h) --------------------------- */

/* Reads an environment map (EXR, HDR, PFM; lat-long or cube) and resamples it area-weighted
 * to domain `dom`, returning per-texel RGB in *texels (3·texels floats, malloc'd; caller
 * frees).  NaN/Inf pixels fail naming the pixel; negatives fail unless clamp_negative. */
tw_result tw_light_load_texels(const char *path, const tw_domain *dom, int clamp_negative,
                               float **texels, tw_error *err);

/* Writes rgb (width × height, row 0 at the top) as a float EXR at exr_path (if not NULL)
 * and a tone-mapped PNG at png_path (if not NULL) with the given exposure; atomic. */
tw_result tw_image_save(const char *exr_path, const char *png_path, const float *rgb,
                        unsigned width, unsigned height, double exposure, tw_error *err);

#endif
