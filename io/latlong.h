/* io/latlong.h — the lat-long (equirectangular) conventions of other renderers, as column
 * permutations of triwave's own (OpenEXR ENVMAP_LATLONG axes, docs/CONVENTIONS.md
 * "Lat-long maps").  All four conventions put the up direction (+Y) in the top row and use
 * the same rows (t = θ/π, θ the angle from +Y); they differ in which column looks where.
 * For a unit direction d = (x, y, z) of triwave's world frame, the column coordinate
 * s ∈ [0, 1) from the left edge is
 *     openexr  s = atan2(x, −z) / 2π          (triwave's own; Mitsuba 3's envmap too)
 *     mitsuba  s = atan2(x, −z) / 2π
 *     blender  s = ½ + atan2(z, x) / 2π       (= openexr + ¼: a quarter turn)
 *     pbrt     s = atan2(−z, x) / 2π          (= ¼ − openexr: a mirror; pbrt-v3 lat-long)
 * (mod 1), and pixel (⌊s·W⌋, ⌊t·H⌋) holds d.  The frames, sources and pixel-centre notes
 * are in docs/CONVENTIONS.md "Lat-long conventions of other renderers".  Converting between
 * them moves whole columns when W is a multiple of 4, which is required for blender and pbrt
 * (a fractional shift would resample the map). */
#ifndef TW_IO_LATLONG_H
#define TW_IO_LATLONG_H

#include "io/envmap.h"
#include "triwave/common.h"

/* A lat-long convention (stable values; 0 is the default). */
typedef enum tw_latlong_convention {
    TW_LATLONG_OPENEXR = 0, /* triwave's own: OpenEXR ENVMAP_LATLONG axes */
    TW_LATLONG_MITSUBA = 1, /* Mitsuba 3 envmap emitter (to_world identity) */
    TW_LATLONG_BLENDER = 2, /* Blender (Cycles/EEVEE) equirectangular environment texture */
    TW_LATLONG_PBRT = 3     /* pbrt-v3 infinite light (lat-long; not pbrt-v4's square) */
} tw_latlong_convention;

/* Parses "openexr", "mitsuba", "blender" or "pbrt" into *c; returns 0, or -1 for any other
 * name (nothing printed). */
int tw_latlong_convention_parse(const char *name, tw_latlong_convention *c);

/* Parses the value of a tool's --latlong-convention flag into *out (a tw_latlong_convention);
 * returns 0, or prints "PROG: --latlong-convention: 'VAL' is not openexr, mitsuba, blender or
 * pbrt" on stderr and returns -1 (a usage error). */
int tw_latlong_convention_flag(const char *prog, const char *val, int *out);

/* Returns the name of c ("openexr", ...), or "unknown". */
const char *tw_latlong_convention_name(tw_latlong_convention c);

/* Returns the column of a width-w map in convention c that holds what column `col` of the
 * openexr-convention map holds (w a multiple of 4 for blender and pbrt). */
int tw_latlong_column(tw_latlong_convention c, int w, int col);

/* Rearranges rgb (w × h × 3 floats, row 0 at the top) in place from the openexr convention
 * into convention c (to_openexr = 0) or from c into the openexr one (to_openexr = 1).
 * TW_ERR_INVALID_ARGUMENT naming `what` (a file name) when c needs w % 4 == 0 and w is not,
 * TW_ERR_OUT_OF_MEMORY; rgb is unchanged on error. */
tw_result tw_latlong_convert(float *rgb, int w, int h, tw_latlong_convention c, int to_openexr,
                             const char *what, tw_error *err);

#endif
