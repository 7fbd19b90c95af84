#!/bin/sh
# forward_degenerate.sh — issue 13 "Degenerate input" on the forward paths: the white furnace
# (Lambertian albedo 1, unoccluded, L ≡ 1 ⇒ B = 1) at every family and level the tools allow,
# an all-zero light (B = 0 exactly), a light near FLT_MAX (accepted when the output fits in
# float, refused with a message otherwise — never Inf in a file), denormal light values, and
# degenerate meshes (zero-area, duplicate and one-triangle meshes, coincident vertices,
# zero-length normals: accepted, the good vertices at the furnace value).  Rows per
# docs/results/stability.md's protocol (scripts/stability.sh).
set -u
. "$(dirname "$0")/../stability_lib.sh"
FAMS="haar db2 coif2 sym8 db20 coif5"
CAM=0,5,0.5:0,0,0
tool mesh "$OUT/onetri.obj" onetri
tool light "$OUT/one.pfm" 512 256 const:1
tool light "$OUT/zero.pfm" 512 256 const:0
tool light "$OUT/big.pfm" 512 256 const:3.3e38
tool light "$OUT/max.pfm" 512 256 const:3.4028e38
tool light "$OUT/tiny.pfm" 512 256 const:1e-40
# Furnace bound: B − 1 is the bake's midpoint quadrature of cos⁺ (S × S = 4 × 4 samples per
# texel, so h ∝ 2^-L and the error is O(4^-L)) plus the light resampling's coverage error
# (≤ 6e-5 for this 512-wide constant map, io/envmap.c).  Measured 5.18e-3 at L = 1 falling 4×
# per level on haar and tensor paths (the reference path, one sample per texel at L + 1:
# 2.14e-2 at L = 1), so the bounds are 8e-3·4^(1−L) and 3e-2·4^(1−L).  The haar-V mix is
# about first order (2.35e-2 at L = 1, 1.75e-2, 7.05e-3, 2.98e-3 at L = 2, 3, 4): V is a Haar step at the horizon, ρ̃ a
# smooth coif2 function there, and their inner product is not the texel sum — bound
# 4e-2·2^(1−L) (1.75e-2 at L = 2), a stated limit of mixing a step basis with a smooth one.
fb() { awk -v L="$1" -v k="$2" 'BEGIN { if (k == "mix") printf "%.3g", 4e-2 * 2 ^ (1 - L);
  else printf "%.3g", (k == "reference" ? 3e-2 : 8e-3) * 4 ^ (1 - L) }'; }
scene() { # FV FRHO L BRDF -> path of a cached bake of the one-triangle mesh
  s="$OUT/s-$1-$2-$3-$(echo "$4" | tr ':' '_').tws"
  [ -f "$s" ] || "$B/twgen" scene "$OUT/onetri.obj" --res $((1 << $3)) --family-v "$1" \
    --family-rho "$2" --brdf "$4" --rays-per-texel 1 --camera $CAM -q -o "$s" >&2
  echo "$s"
}
for L in 1 2 3 4 5 6 7 8; do
  s=$(scene haar haar $L lambert)
  ps="haar reference"
  [ $L -le 6 ] || ps=haar     # the reference at L = 7, 8 takes 11 s, 41 s per render here
  for p in $ps; do
    rcase fh$p$L --scene "$s" --path $p --light "$OUT/one.pfm"
    row fh$p$L --group degenerate --case "white furnace, one triangle" --path $p --family haar \
      --level $L --ref-const 1 --bound "$(fb $L $p)" --reference "closed form B = 1" \
      --note "|B - 1| <= $(fb $L $p): O(4^-L) cos+ quadrature + light resampling coverage"
  done
done
for L in 1 2 3 4; do
  for f in $FAMS haar-mix; do
    if [ $f = haar-mix ]; then fv=haar fr=coif2 ft=haar,coif2,coif2 fn=haar/coif2/coif2
    else fv=$f fr=$f ft=$f fn=$f; fi
    s=$(scene $fv $fr $L lambert)
    t=$(tensor $ft $L)
    rcase ft$f$L --scene "$s" --tensor "$t" --path tensor --light "$OUT/one.pfm"
    if [ $f = haar-mix ]; then k=mix v="--verdict limit"
      n="first order in the texel size: a Haar V step times a smooth coif2 rho at the horizon"
    else k=tensor v="" n="O(4^-L) cos+ quadrature + light resampling coverage"; fi
    row ft$f$L --group degenerate --case "white furnace, one triangle" --path tensor \
      --family $fn --level $L --ref-const 1 --bound "$(fb $L $k)" --reference "closed form B = 1" \
      $v --note "|B - 1| <= $(fb $L $k): $n"
  done
done
printf 'degenerate\twhite furnace, tensor path L >= 5\ttensor\tall\t5..8\t-\t-\t-\t-\t-\t-\t-\t-\t0\tlimit\tnot run: a full V and rho (6*4^L coefficients) makes M 6*(4^L)^2 cells; db20 at L = 5 takes 40 s for 3 vertices; the haar and reference rows cover L = 5..8\n'

# all-zero light: every path exactly 0
s=$(scene coif2 coif2 3 ggx:0.3)
sh=$(scene haar haar 3 ggx:0.3)
for p in haar reference tensor; do
  case $p in tensor) a="--scene $s --tensor $(tensor coif2 3)" fn=coif2 ;; *) a="--scene $sh" fn=haar ;; esac
  rcase z$p $a --path $p --light "$OUT/zero.pfm"
  row z$p --group degenerate --case "all-zero light, GGX 0.3" --path $p --family $fn --level 3 \
    --ref-const 0 --measure abs --bound 0 --reference "closed form B = 0" --note "B == 0 exactly"
done

# near FLT_MAX: 3.3e38 fits (Lambert B = 3.3e38 x 1.0003), 3.4028e38 (FLT_MAX = 3.40282e38)
# resamples or renders beyond the float range and must be refused with nothing written
for p in haar reference; do
  rcase big$p --scene "$sh" --path $p --light "$OUT/big.pfm"
  if [ $RC -eq 0 ]; then
    row big$p --group degenerate --case "light 3.3e38 everywhere, GGX 0.3" --path $p --family haar \
      --level 3 --reference "-" --note "accepted: every output finite and <= FLT_MAX"
  else
    printf 'degenerate\tlight 3.3e38 everywhere, GGX 0.3\t%s\thaar\t3\t-\t-\t-\t-\t-\t-\t-\t-\t%s\tlimit\trefused (exit %s): %s\n' \
      $p "$SECS" $RC "$(tail -n 1 "$OUT/big$p.err" | tr '\t' ' ')"
  fi
  rm -f "$OUT/max$p.ply"
  rcase max$p --scene "$sh" --path $p --light "$OUT/max.pfm"
  v=limit; [ $RC -eq 1 ] && [ ! -f "$OUT/max$p.ply" ] || v=FAIL
  printf 'degenerate\tlight 3.4028e38 (FLT_MAX) everywhere\t%s\thaar\t3\t-\t-\t-\t-\t-\t-\t-\t-\t%s\t%s\trefused (exit %s, no file): %s\n' \
    $p "$SECS" $v $RC "$(tail -n 1 "$OUT/max$p.err" | cut -c1-160 | tr '\t' ' ')"
done

# denormal light (1e-40 < FLT_MIN = 1.18e-38): B = 1e-40 x the furnace value of the same path;
# the PFM, the resampled texels and the float PLY each round a denormal to 1.4e-45 absolute
# (7e-6 relative at 1e-40), so the bound is 3e-5
s1=$(scene haar haar 3 lambert)
for p in haar reference; do
  rcase one$p --scene "$s1" --path $p --light "$OUT/one.pfm"
  rcase tiny$p --scene "$s1" --path $p --light "$OUT/tiny.pfm"
  row tiny$p --group degenerate --case "denormal light 1e-40 everywhere" --path $p --family haar \
    --level 3 --ref-ply "$OUT/one$p.ply" --ref-scale 1e-40 --bound 3e-5 \
    --reference "1e-40 x the L = 1 render" --note "rel <= 3e-5: three float roundings of a denormal"
done

# degenerate meshes: accepted, the quad's vertices (0..3) at the furnace value
for k in zeroarea duplicate coincident zeronormal onetri; do
  tool mesh "$OUT/$k.obj" $k
  t0=$(now)
  if "$B/twgen" scene "$OUT/$k.obj" --res 8 --camera $CAM -q -o "$OUT/$k.tws" 2>"$OUT/$k.bake.err"; then
    rcase m$k --scene "$OUT/$k.tws" --path haar --light "$OUT/one.pfm"
    SECS=$(since "$t0")
    case $k in
      zeroarea) c="zero-area triangles (collinear, coincident corners)" ;;
      duplicate) c="every triangle twice" ;;
      coincident) c="two vertices at one position" ;;
      zeronormal) c="OBJ normals of zero length (vn 0 0 0)" ;;
      onetri) c="a mesh of one triangle" ;;
    esac
    row m$k --group degenerate --case "$c" --path haar --family haar --level 3 --select 0:3 \
      --ref-const 1 --bound 1e-3 --reference "closed form B = 1" \
      --note "accepted; a vertex with no usable normal gets +Y (io/mesh.c); furnace bound 1e-3"
  else
    printf 'degenerate\t%s\thaar\thaar\t3\t-\t-\t-\t-\t-\t-\t-\t-\t%s\tlimit\trefused: %s\n' \
      "$k" "$(since "$t0")" "$(tail -n 1 "$OUT/$k.bake.err" | tr '\t' ' ')"
  fi
done
