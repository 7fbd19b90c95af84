/* triwave/scene.h — baked scenes: a mesh with per-vertex visibility V and BRDF slices ρ̃ in
 * wavelets, the BRDF models those slices came from, and the writer the bake uses.
 *
 * What a scene file holds (layout on the container: docs/FORMAT.md §8, "Scene files"):
 *   - the mesh: float32 positions and unit normals (3 per vertex), uint32 triangles (3 each);
 *   - the bake settings (tw_scene_info): domain kind and level L, the families of V and ρ̃,
 *     the BRDF (tw_brdf, fully numeric: the solver needs no external table), the camera,
 *     the keep policy, rays per texel, seed;
 *   - one or more views (tw_scene_view: eye, target, up, fov); view 0 is also info's camera;
 *   - per vertex sparse coefficient lists over the whole domain, V (one list) and ρ̃ (one
 *     list per view), in CSR form (tw_scene_coeffs), stored in chunks of info.chunk_vertices
 *     consecutive vertices and per view, so a reader decompresses only the chunks and views
 *     it needs;
 *   - optionally (format 1.2, info.head_count H > 0), per chunk and list, each row's first H
 *     entries in the keep order (tw_scene_cut_row) apart, so a budget <= H decodes only those;
 *   - per vertex the kept energy fraction of V and of ρ̃ of each view (Σ kept c² / Σ all c²);
 *   - optionally, reference visibility at level L_ref > L: per vertex and per texel of the
 *     L_ref domain, the fraction of the stratified rays that escaped, as u8 (value/255),
 *     in the same vertex chunks.
 *
 * Conventions (docs/CONVENTIONS.md, *Basis index layout* and *Sphere domains*):
 *   1. Domain-wide basis index = face·N² + b, N = 2^L, b = row·N + col in PyWavelets'
 *      coeffs_to_array layout of the full-depth periodized 2D pyramid of that face.
 *   2. B(vertex) = Σ_faces Σ_ijk V_i L_j ρ̃_k C_ijk.  V is the plain du·dv average of the
 *      binary visibility over each texel (projected with tw_dwt2_project); ρ̃ carries the
 *      BRDF, max(cos θ, 0) and the Jacobian dω/(du dv): its texel value is
 *      N² · Σ_sub ρ(ω_o, ω_s) · max(n·ω_s, 0) · Ω_sub over a supersampling grid of sub-texels
 *      (Ω_sub their exact solid angles), i.e. ρ·cos⁺·Ω_texel·N² in the limit.
 *   3. Below the horizon of the vertex normal (n·ω ≤ 0) visibility is 0: the tangent plane
 *      blocks it.  ρ̃ is 0 there too, so the product is unchanged; V = 0 makes V, the
 *      reference visibility and the reference integrand agree ray by ray.
 *   4. The view direction of vertex p in view k is ω_o = normalize(eye_k − p); V and the
 *      reference visibility do not depend on the view.
 *   5. Within each vertex row the basis indices are strictly increasing.
 *
 * Lifetimes (Embree style): a tw_scene is reference counted; every pointer returned by a
 * getter of a scene (positions, normals, triangles, kept energies) is borrowed and stays
 * valid until the last tw_scene_release.  Chunks loaded with tw_scene_load_coeffs /
 * tw_scene_load_reference own their memory (freed by tw_scene_coeffs_free /
 * tw_scene_reference_free) and stay valid after the scene is released.  A scene handle may
 * be used by several threads at once for every read function here. */
#ifndef TRIWAVE_SCENE_H
#define TRIWAVE_SCENE_H

#include "triwave/common.h"
#include "triwave/sphere.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ======================================================================================
 * BRDF models (format/scene/brdf.c; pure C math, no external data at evaluation time)
 * ====================================================================================== */

typedef enum tw_brdf_model {
    TW_BRDF_LAMBERT = 1, /* albedo / π */
    TW_BRDF_PHONG = 2,   /* normalized Phong: albedo·(n+2)/(2π)·max(r·ω_i, 0)^n, r = mirror of ω_o */
    TW_BRDF_BLINN = 3,   /* normalized Blinn–Phong: albedo·k_n·max(n·h, 0)^n, k_n exact (brdf.c) */
    TW_BRDF_GGX = 4,     /* microfacet: D_GGX(α)·G_Smith(α)·F_Schlick(f0) / (4 cos θ_i cos θ_o) */
    TW_BRDF_MERL_ABC = 5 /* ABC-distribution microfacet fit of a MERL material (brdf.c), RGB params */
} tw_brdf_model;

#define TW_BRDF_NAME_MAX 64
#define TW_BRDF_SPEC_MAX 160

/* A BRDF, fully numeric.  Fields unused by a model are 0.  Plain data. */
typedef struct tw_brdf {
    tw_brdf_model model;
    double albedo;             /* Lambert albedo; scale of Phong/Blinn lobes (default 1) */
    double exponent;           /* Phong / Blinn exponent n (> 0) */
    double alpha;              /* GGX roughness α = width of D (0 < α ≤ 1) */
    double f0;                 /* GGX Schlick reflectance at normal incidence (default 1) */
    double abc_kd[3];          /* MERL ABC: diffuse kD per channel r, g, b */
    double abc_a[3];           /* MERL ABC: A per channel */
    double abc_b;              /* MERL ABC: B */
    double abc_c;              /* MERL ABC: C */
    double abc_ior;            /* MERL ABC: index of refraction of the Fresnel term */
    double channel_weight[3];  /* MERL: the scalar BRDF is Σ_c w_c f_c (luminance by default) */
    char material[TW_BRDF_NAME_MAX]; /* MERL material name, "" otherwise */
    char spec[TW_BRDF_SPEC_MAX];     /* canonical spec, e.g. "ggx:0.3:1" — parses back */
} tw_brdf;

/* Parses a BRDF spec into *out: "lambert[:albedo]", "phong:n[:scale]", "blinn:n[:scale]",
 * "ggx:alpha[:f0]", or "merl:NAME[:r|g|b|lum]" (the latter reads the ABC fit table at
 * merl_table, a CSV with header name,kD_r,kD_g,kD_b,A_r,A_g,A_b,B,C,ior; merl_table may be
 * NULL for the analytic models).  Returns TW_ERR_INVALID_ARGUMENT naming the bad part,
 * TW_ERR_NOT_FOUND for an unknown material, TW_ERR_IO / TW_ERR_CORRUPT for the table. */
TW_API tw_result tw_brdf_parse(const char *spec, const char *merl_table, tw_brdf *out,
                               tw_error *err);

/* Checks that every parameter of b is finite and in range for its model; TW_OK or
 * TW_ERR_INVALID_ARGUMENT naming the field (used on BRDFs read from files). */
TW_API tw_result tw_brdf_validate(const tw_brdf *b, tw_error *err);

/* Returns ρ(ω_o, ω_i) (1/sr, without any cosine) for unit vectors n (surface normal),
 * wo (towards the viewer) and wi (towards the light); 0 when either is below the horizon. */
TW_API double tw_brdf_eval(const tw_brdf *b, const double n[3], const double wo[3],
                           const double wi[3]);

/* Returns the model's name: "lambert", "phong", "blinn", "ggx", "merl-abc". */
TW_API const char *tw_brdf_model_name(tw_brdf_model m);

/* ======================================================================================
 * Scene info
 * ====================================================================================== */

/* How many coefficients per vertex a signal keeps. */
typedef enum tw_keep_mode {
    TW_KEEP_ALL = 0,    /* every nonzero coefficient */
    TW_KEEP_COUNT = 1,  /* the `count` largest by magnitude (ties: lower index first) */
    TW_KEEP_ENERGY = 2  /* the fewest largest whose Σc² reaches `energy` of the total */
} tw_keep_mode;

/* A keep policy.  Plain data. */
typedef struct tw_keep_policy {
    tw_keep_mode mode;
    uint32_t count;      /* TW_KEEP_COUNT: coefficients kept per vertex */
    double energy;       /* TW_KEEP_ENERGY: fraction in (0, 1] */
} tw_keep_policy;

/* Which per-vertex signal a coefficient chunk holds. */
typedef enum tw_scene_signal {
    TW_SCENE_V = 0,   /* visibility */
    TW_SCENE_RHO = 1  /* BRDF slice ρ̃ (BRDF · cos⁺ · Jacobian) */
} tw_scene_signal;

#define TW_SCENE_FAMILY_MAX 256

/* Everything about a scene except its arrays.  The reader fills it; the writer reads it. */
typedef struct tw_scene_info {
    size_t size;                  /* sizeof(tw_scene_info), set by the caller (ABI growth) */
    uint64_t vertex_count;        /* vertices of the mesh (and rows of V, ρ̃) */
    uint64_t triangle_count;      /* triangles of the mesh */
    tw_domain domain;             /* kind and level L of the coefficient domain */
    char family_v[TW_SCENE_FAMILY_MAX];   /* family name of V (tw_family_create accepts it) */
    char family_rho[TW_SCENE_FAMILY_MAX]; /* family name of ρ̃ */
    tw_brdf brdf;                 /* the BRDF the slices were computed from */
    double eye[3];                /* camera position (world) */
    double target[3];             /* camera look-at point */
    double up[3];                 /* camera up vector (default 0,1,0) */
    double fov_deg;               /* camera vertical field of view in degrees (default 45) */
    tw_keep_policy keep[2];       /* policy per signal, indexed by tw_scene_signal */
    uint32_t rays_per_texel;      /* stratified rays per level-L texel (a square number) */
    uint32_t brdf_samples;        /* ρ̃ supersampling: brdf_samples² points per texel */
    double ray_offset;            /* self-hit offset along the normal (world units) */
    uint64_t seed;                /* jitter seed (each vertex hashes it with its index) */
    unsigned reference_level;     /* L_ref of the reference visibility; 0 = none stored */
    uint32_t chunk_vertices;      /* vertices per chunk (the last chunk may be shorter) */
    uint64_t nnz[2];              /* total stored coefficients per signal */
    char source[512];             /* mesh file the scene was baked from (informational) */
    uint32_t view_count;          /* views stored (>= 1); eye/target/up/fov_deg stay = view 0 */
    uint32_t head_count;          /* H: every chunk also stores each row's first H entries in
                                     the keep order (tw_scene_cut_row) as head blocks, which a
                                     budget <= H reads instead of the rows; 0 = none (files
                                     before minor 2 have none) */
} tw_scene_info;

/* Largest number of views a scene may hold. */
#define TW_SCENE_MAX_VIEWS 256

/* One view (camera) of a scene.  Plain data. */
typedef struct tw_scene_view {
    double eye[3];     /* camera position (world) */
    double target[3];  /* look-at point */
    double up[3];      /* approximate up (default 0,1,0) */
    double fov_deg;    /* vertical field of view, degrees (default 45) */
} tw_scene_view;

/* Fills *info with the defaults the bake uses (size set, TW_KEEP_ALL, up = +Y, fov 45°,
 * 16 rays per texel, 4×4 BRDF samples, reference level 0, chunk_vertices 1024, Lambert 1,
 * one view). */
TW_API void tw_scene_info_defaults(tw_scene_info *info);

/* ======================================================================================
 * Reading
 * ====================================================================================== */

typedef struct tw_scene tw_scene;

/* One chunk of per-vertex sparse coefficients (CSR).  Also the input type of the writer,
 * where `storage` is NULL and the arrays are the caller's. */
typedef struct tw_scene_coeffs {
    uint64_t first_vertex;   /* global index of the chunk's row 0 */
    uint32_t vertex_count;   /* rows in the chunk */
    const uint64_t *offsets; /* vertex_count + 1 entries, offsets[0] = 0: row r is
                                [offsets[r], offsets[r+1]) of index/value */
    const uint32_t *index;   /* domain-wide basis indices, strictly increasing per row */
    const float *value;      /* coefficient values, finite */
    void *storage;           /* owned memory behind the arrays (reader), NULL (writer input) */
} tw_scene_coeffs;

/* One chunk of reference visibility: vertex_count rows of texel_count u8 values. */
typedef struct tw_scene_reference {
    uint64_t first_vertex;   /* global index of row 0 */
    uint32_t vertex_count;   /* rows */
    uint64_t texel_count;    /* texels per row: faces · 4^L_ref, index face·N_ref² + row·N_ref + col */
    const uint8_t *escaped;  /* vertex_count · texel_count bytes: escaped-ray fraction × 255,
                                rounded; below-horizon rays count as blocked */
    void *storage;           /* owned memory behind escaped */
} tw_scene_reference;

/* Opens a scene file: memory-maps it, validates header, metadata and mesh blocks (indices in
 * range, counts consistent, values finite).  On success *out holds one reference; on error
 * *out is NULL and *err names the file and the field. */
TW_API tw_result tw_scene_open(const char *path, tw_scene **out, tw_error *err);

/* Adds a reference to s; returns s. */
TW_API tw_scene *tw_scene_retain(tw_scene *s);

/* Drops a reference; the last one unmaps the file.  NULL is ignored. */
TW_API void tw_scene_release(tw_scene *s);

/* Copies the scene's info into *info; info->size must be set by the caller (fields beyond
 * it are not written).  TW_ERR_INVALID_ARGUMENT if size is too small for the v0 fields
 * (everything before view_count). */
TW_API tw_result tw_scene_get_info(const tw_scene *s, tw_scene_info *info);

/* Returns the number of views (>= 1; 1 for files written before views existed). */
TW_API uint32_t tw_scene_view_count(const tw_scene *s);

/* Copies view `view` into *out; TW_ERR_RANGE naming the view and the count otherwise. */
TW_API tw_result tw_scene_get_view(const tw_scene *s, uint32_t view, tw_scene_view *out,
                                   tw_error *err);

/* Returns the positions, 3·vertex_count float32 (borrowed). */
TW_API const float *tw_scene_positions(const tw_scene *s);

/* Returns the unit normals, 3·vertex_count float32 (borrowed). */
TW_API const float *tw_scene_normals(const tw_scene *s);

/* Returns the triangles, 3·triangle_count uint32 vertex indices (borrowed). */
TW_API const uint32_t *tw_scene_triangles(const tw_scene *s);

/* Returns the per-vertex kept energy fraction of a signal, vertex_count floats (borrowed);
 * TW_SCENE_RHO is view 0. */
TW_API const float *tw_scene_kept_energy(const tw_scene *s, tw_scene_signal which);

/* Kept energy fraction of ρ̃ for one view, vertex_count floats (borrowed), NULL for a bad
 * view. */
TW_API const float *tw_scene_kept_energy_rho(const tw_scene *s, uint32_t view);

/* Returns the number of vertex chunks, ceil(vertex_count / chunk_vertices). */
TW_API uint64_t tw_scene_chunk_count(const tw_scene *s);

/* Decompresses chunk `chunk` of signal `which` into *out (owned; tw_scene_coeffs_free),
 * checking every invariant (offsets monotone, indices in range and increasing, values
 * finite).  TW_ERR_RANGE for a bad chunk number, TW_ERR_CORRUPT for a bad block. */
TW_API tw_result tw_scene_load_coeffs(tw_scene *s, tw_scene_signal which, uint64_t chunk,
                                      tw_scene_coeffs *out, tw_error *err);

/* Decompresses chunk `chunk` of ρ̃ for view `view` into *out (owned; tw_scene_coeffs_free),
 * with the checks of tw_scene_load_coeffs; view 0 = tw_scene_load_coeffs(TW_SCENE_RHO).
 * Only that view's blocks are read.  TW_ERR_RANGE (naming the view or chunk and the count)
 * for a bad view or chunk, TW_ERR_CORRUPT for a bad or missing block. */
TW_API tw_result tw_scene_load_rho(tw_scene *s, uint32_t view, uint64_t chunk,
                                   tw_scene_coeffs *out, tw_error *err);

/* Loads chunk `chunk` of V (which = TW_SCENE_V, view ignored) or of the ρ̃ of view `view`
 * with at least each row's first `budget` entries in the keep order (tw_scene_cut_row): the
 * chunk's head rows when 0 < budget <= info.head_count (only the head blocks are decoded),
 * else the whole rows as tw_scene_load_coeffs gives them.  Cutting the result to `budget`
 * gives the same entries either way.  Checks and errors as tw_scene_load_rho. */
TW_API tw_result tw_scene_load_top(tw_scene *s, tw_scene_signal which, uint32_t view,
                                   uint64_t chunk, uint64_t budget, tw_scene_coeffs *out,
                                   tw_error *err);

/* The keep order of a row: writes the row's n entries of largest |value|, ties to the lower
 * index (n = 0 or m <= n: all m), in index order to out_idx / out_val (room for min(m, n)
 * each); idx holds m strictly increasing indices, val their finite values; scratch has
 * room for m floats.  Returns the entries written.  Budgets and head blocks use it. */
TW_API size_t tw_scene_cut_row(const uint32_t *idx, const float *val, size_t m, size_t n,
                               float *scratch, uint32_t *out_idx, float *out_val);

/* Frees what tw_scene_load_coeffs put in *c and zeroes it; NULL or zeroed is fine. */
TW_API void tw_scene_coeffs_free(tw_scene_coeffs *c);

/* Decompresses the reference visibility of chunk `chunk` into *out (owned;
 * tw_scene_reference_free).  TW_ERR_NOT_FOUND when the scene has none (reference_level 0). */
TW_API tw_result tw_scene_load_reference(tw_scene *s, uint64_t chunk, tw_scene_reference *out,
                                         tw_error *err);

/* Frees what tw_scene_load_reference put in *r and zeroes it; NULL or zeroed is fine. */
TW_API void tw_scene_reference_free(tw_scene_reference *r);

/* Returns the bytes decompressed by this scene handle so far (all threads). */
TW_API uint64_t tw_scene_bytes_decompressed(const tw_scene *s);

/* What a scene handle has read so far (all threads, tw_scene_open included).  A coefficient
 * chunk is one (slot, chunk) pair: slot = V or the ρ̃ of one view. */
typedef struct tw_scene_stats {
    size_t size;                  /* sizeof(tw_scene_stats), set by the caller (ABI growth) */
    uint64_t chunks_total;        /* coefficient chunks in the file: chunks × (1 + views) */
    uint64_t chunks_read;         /* distinct coefficient chunks decoded */
    uint64_t chunk_loads;         /* coefficient chunk loads (a chunk loaded twice counts 2) */
    uint64_t reference_chunks_read; /* reference-visibility chunk loads */
    uint64_t bytes_read;          /* stored (compressed) bytes of every block decoded */
    uint64_t file_bytes;          /* size of the file */
    uint64_t bytes_decoded;       /* decoded bytes delivered (= tw_scene_bytes_decompressed) */
    double decode_seconds;        /* wall time spent decoding and checking blocks, summed
                                     over threads */
} tw_scene_stats;

/* Fills *out (out->size set by the caller; fields beyond it are not written) with what s
 * has read so far. */
TW_API void tw_scene_get_stats(const tw_scene *s, tw_scene_stats *out);

/* ======================================================================================
 * Writing (the bake)
 * ====================================================================================== */

typedef struct tw_scene_writer tw_scene_writer;

/* Starts a single-view scene file at path (written to a temporary, renamed by finish):
 * tw_scene_writer_create_views with the one view of info's eye, target, up and fov_deg. */
TW_API tw_result tw_scene_writer_create(const char *path, const tw_scene_info *info,
                                        const float *positions, const float *normals,
                                        const uint32_t *triangles, unsigned threads,
                                        tw_scene_writer **out, tw_error *err);

/* Starts a scene file of view_count views (1..TW_SCENE_MAX_VIEWS) at path (written to a
 * temporary, renamed by finish).  info gives the settings (info->nnz and view_count are
 * ignored, and its camera fields are replaced by views[0]: the writer counts and copies);
 * views: view_count cameras (finite, fov in (0, 180)); positions/normals are
 * 3·vertex_count floats, triangles 3·triangle_count indices < vertex_count, all copied.
 * `threads` compression workers (0 = 1); the output does not depend on it. */
TW_API tw_result tw_scene_writer_create_views(const char *path, const tw_scene_info *info,
                                              const tw_scene_view *views, uint32_t view_count,
                                              const float *positions, const float *normals,
                                              const uint32_t *triangles, unsigned threads,
                                              tw_scene_writer **out, tw_error *err);

/* Adds the next chunk of a single-view writer (TW_ERR_INVALID_ARGUMENT if the writer has
 * more views): v and rho must both cover vertices [first_vertex, first_vertex +
 * vertex_count) with first_vertex = the previous chunk's end and vertex_count =
 * chunk_vertices (less only for the last chunk).  kept_v / kept_rho: vertex_count energy
 * fractions; reference: vertex_count · faces · 4^L_ref bytes, or NULL when
 * reference_level is 0.  Every invariant of tw_scene_coeffs is checked. */
TW_API tw_result tw_scene_writer_add_chunk(tw_scene_writer *w, const tw_scene_coeffs *v,
                                           const tw_scene_coeffs *rho, const float *kept_v,
                                           const float *kept_rho, const uint8_t *reference,
                                           tw_error *err);

/* Adds the next chunk of a writer of any view count: as tw_scene_writer_add_chunk, with
 * rho[k] and kept_rho[k] the ρ̃ CSR and kept energies of view k, k < the writer's
 * view_count (so rho is an array of view_count chunks, kept_rho of view_count pointers). */
TW_API tw_result tw_scene_writer_add_chunk_views(tw_scene_writer *w, const tw_scene_coeffs *v,
                                                 const tw_scene_coeffs *rho,
                                                 const float *kept_v,
                                                 const float *const *kept_rho,
                                                 const uint8_t *reference, tw_error *err);

/* Writes the remaining blocks and metadata and renames the file into place; fails with
 * TW_ERR_INVALID_ARGUMENT if not every vertex was added.  The writer must still be
 * destroyed afterwards. */
TW_API tw_result tw_scene_writer_finish(tw_scene_writer *w, tw_error *err);

/* Frees the writer; an unfinished file's temporary is removed.  NULL is ignored. */
TW_API void tw_scene_writer_destroy(tw_scene_writer *w);

#ifdef __cplusplus
}
#endif
#endif
