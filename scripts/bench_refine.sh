#!/bin/sh
# bench_refine.sh — the inverse-rendering sweep of docs/RESULTS.md ("Inverse rendering").
#
# The test bed: each mesh (the 2.5k-vertex Stanford bunny and the 5.2k-vertex dragon) stands
# on a ground plane (a 9 × 9-vertex square 3 object sizes wide, just below the object: the
# object shadows it and it hides the lower hemisphere, as a table does), converted here to
# one OBJ; 8 cameras around it at 2.5 object sizes, alternating 15° and 35° above the
# horizon, views 1 and 5 held out.  Each mesh is baked with `twgen scene` per family pair
# (GGX 0.3, cube L = log2(RES), reference visibility one level finer), the tensors come
# from `twgen tensor`, and `twsolve bench-refine` observes the solve views through the
# reference path plus seeded noise (what `twsolve render --path reference --view K --noise
# R:SEED` writes), refines with every method and measures held-out views.
#
# The maps' negative pixels (studio.exr's lossy DWA gives -3e-6) are clamped to 0.
# Usage: scripts/bench_refine.sh [OUTDIR]      (default build/bench-refine)
# Environment: B (build dir), RES (texels per face side: 8 → L = 3), MESHES, LIGHTS,
#   PAIRS ("V-family:rho-family"; the light takes the ρ family), NOISE, METHODS, RAYS,
#   KEEP (V and ρ̃ coefficients kept per vertex, the same budget for every family: 48;
#   0 keeps every stored coefficient),
#   TEPS (ε of the generated tensors: 0, the default, is what the finest-level column
#   product reads; a pruned file, ε > 0, keeps the far slower entries path,
#   solver/refine/columns_fine.c), FLAGS (extra bench-refine flags).
#   GRAD (gradient: Adam steps at most, 1000), FIGURE (1: draw Figure 1, default; 0: not),
#   GROUND (1: the ground plane, default; 0: the object alone, every direction observable).
# Outputs, named after the first mesh M: OUTDIR/refine-M.csv, refine-M.md (tables and
#   verdicts), refine-M.svg (plot), refine-M-figure1.png (the seed's Figure 1: the rank
#   method's light after each step at 1 % noise under the first map, one row per family),
#   and the baked files.
# Data: MESHES and LIGHTS name files below data/bench/ (or any existing file), found by
#   scripts/data_lib.sh: $TW_SHARED_DATA, else data/bench/ (shipped: the two meshes and
#   studio.exr; `make data` fetches grace and uffizi), else ../shared/data.
set -eu
. scripts/data_lib.sh
B=${B:-build}
OUT=${1:-$B/bench-refine}
RES=${RES:-8}
L=$(awk -v r="$RES" 'BEGIN { l = 0; while (2 ^ l < r) l++; print l }')
MESHES=${MESHES:-"meshes/stanford/bunny_probulator_2503v.obj meshes/stanford/dragon_vrip_res4.ply"}
LIGHTS=${LIGHTS:-"envmaps/pbrt_v2/grace_latlong.exr envmaps/debevec_probulator/uffizi.hdr envmaps/blender_studiolights/studio.exr"}
PAIRS=${PAIRS:-"haar:haar coif2:coif2 haar:coif2"}
NOISE=${NOISE:-0,0.01,0.05}
METHODS=${METHODS:-data,rank,magnitude,full,tikhonov,gradient}
RAYS=${RAYS:-16}
KEEP=${KEEP:-48}
TEPS=${TEPS:-0}
GRAD=${GRAD:-1000}
FIGURE=${FIGURE:-1}
found=""; for f in $MESHES; do found="$found $(tw_data "$f")"; done; MESHES=${found# }
found=""; for f in $LIGHTS; do found="$found $(tw_data "$f")"; done; LIGHTS=${found# }
# shellcheck disable=SC2086
tw_data_need bench_refine.sh $MESHES $LIGHTS
GROUND=${GROUND:-1}
mkdir -p "$OUT"

# Writes mesh $1 (OBJ, or ascii PLY) plus the ground plane as OBJ $2, and its cameras to $3.
prepare() {
  awk -v out="$2" -v cams="$3" -v ground="$GROUND" '
    function vtx(x, y, z) { nv++; X[nv] = x; Y[nv] = y; Z[nv] = z
      if (nv == 1 || x < x0) x0 = x; if (nv == 1 || x > x1) x1 = x
      if (nv == 1 || y < y0) y0 = y; if (nv == 1 || y > y1) y1 = y
      if (nv == 1 || z < z0) z0 = z; if (nv == 1 || z > z1) z1 = z }
    FNR == 1 { ply = ($1 == "ply") }
    ply && /^element vertex/ { pv = $3 } ply && /^element face/ { pf = $3 }
    ply && /^end_header/ { body = 1; next }
    ply && body && rv < pv { vtx($1, $2, $3); rv++; next }
    ply && body && rf < pf { s = "f"; for (i = 2; i <= $1 + 1; i++) s = s " " ($i + 1); F[++nf] = s; rf++; next }
    !ply && $1 == "v" { vtx($2, $3, $4); next }
    !ply && $1 == "f" { s = "f"; for (i = 2; i <= NF; i++) { split($i, p, "/"); s = s " " p[1] }; F[++nf] = s }
    END {
      size = x1 - x0; if (y1 - y0 > size) size = y1 - y0; if (z1 - z0 > size) size = z1 - z0
      cx = (x0 + x1) / 2; cy = (y0 + y1) / 2; cz = (z0 + z1) / 2
      for (i = 1; i <= nv; i++) printf "v %.7g %.7g %.7g\n", X[i], Y[i], Z[i] > out
      for (i = 1; i <= nf; i++) print F[i] > out
      g = y0 - 0.002 * size; h = 1.5 * size
      if (ground) for (i = 0; i < 9; i++) for (k = 0; k < 9; k++)
        printf "v %.7g %.7g %.7g\n", cx - h + 2 * h * k / 8, g, cz - h + 2 * h * i / 8 > out
      if (ground) for (i = 0; i < 8; i++) for (k = 0; k < 8; k++) {
        a = nv + 1 + 9 * i + k
        printf "f %d %d %d\nf %d %d %d\n", a, a + 9, a + 1, a + 1, a + 9, a + 10 > out }
      pi = 3.14159265358979
      for (w = 0; w < 8; w++) {
        az = 2 * pi * (w + 0.25) / 8; el = (w % 2 ? 35 : 15) * pi / 180; d = 2.5 * size
        printf "%.6g,%.6g,%.6g:%.6g,%.6g,%.6g\n", cx + d * cos(el) * sin(az), cy + d * sin(el),
          cz + d * cos(el) * cos(az), cx, cy, cz > cams }
    }' "$1"
}

keep=""
if [ "$KEEP" != 0 ]; then keep="--keep $KEEP"; fi
runs=""
for mesh in $MESHES; do
  m=$(basename "$mesh"); m=${m%.*}
  if [ "$GROUND" = 1 ]; then obj="$OUT/$m-ground.obj"; else obj="$OUT/$m-alone.obj"; fi
  cams="$OUT/$m-cameras.txt"
  [ -f "$obj" ] || prepare "$mesh" "$obj" "$cams"
  for pair in $PAIRS; do
    fv=${pair%%:*}; fr=${pair##*:}
    scene="$OUT/$m-$fv-$fr-L$L-k$KEEP-g$GROUND.tws"
    if [ ! -f "$scene" ]; then
      echo "== bake $scene" >&2
      "$B/twgen" scene "$obj" --domain cube --res "$RES" --family-v "$fv" --family-rho "$fr" \
        --brdf ggx:0.3 --cameras "$cams" $keep --rays-per-texel "$RAYS" --reference-level $((L + 1)) \
        -q -o "$scene"
    fi
    if [ "$fv:$fr" = "haar:haar" ]; then runs="$runs --run $scene:haar"; continue; fi
    tensor="$OUT/$fv-$fr-$fr-L$L.twt"
    if [ ! -f "$tensor" ]; then
      echo "== tensor $tensor" >&2
      if [ "$fv" = "$fr" ]; then fam=$fv; else fam="$fv,$fr,$fr"; fi
      "$B/twgen" tensor --family "$fam" --levels "$L" --eps "$TEPS" -q -o "$tensor"
    fi
    runs="$runs --run $scene:$tensor"
  done
done
lights=""
for l in $LIGHTS; do lights="$lights --light $l"; done
first=$(basename "${MESHES%% *}"); first=${first%.*}
tag="$OUT/refine-$first"
fig=""
if [ "$FIGURE" = 1 ]; then fig="--figure $tag-figure1.png --figure-noise 0.01"; fi
# shellcheck disable=SC2086
"$B/twsolve" bench-refine ${FLAGS:-} $runs $lights --noise "$NOISE" --methods "$METHODS" \
  --held-out 1,5 --clamp-negative --grad-steps "$GRAD" --grad-every 250 $fig \
  --csv "$tag.csv" --table "$tag.md" --svg "$tag.svg"
