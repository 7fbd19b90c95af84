#!/bin/sh
# forward_dynamic.sh — issue 13 "Dynamic range" on the forward paths: a UV sphere (86
# vertices, GGX 0.3) under a sky of 1 plus a one-pixel sun (1024 × 512 map: 0.35°, a sixteenth
# of a 5.6° texel at L = 4) holding 1e5 or 1e7 × the sky mean over one L = 4 texel, placed on
# a cube face edge (+X/+Y) and on a cube corner (+X+Y+Z).  Per case:
#   superposition  B(sky + sun) = B(sky) + B(sun) on every path: the three renders share
#                  nothing but the light's linearity, so only the float light texels and the
#                  float PLY values (2^-24 each) may separate them: bound 1e-6 of max B;
#   vs reference   the wavelet paths at L = 4 against the wavelet-free reference at level 5
#                  (the sun quantised to texels on both): bound 0.1 of max B;
#   f32 tensor     the same render from an f32 tensor (twgen tensor --precision f32) against
#                  the f64 one, vertex by vertex relative to max(B, B(sky)) of that vertex:
#                  f32 entries keep ~7 digits of the whole sum, so a vertex lit by the sky
#                  while the sun reaches it only through ringing could lose log10(max B /
#                  max B(sky)) digits; bound 2^-22 × max B / max B(sky).  Scenes have no f32
#                  storage (twgen scene has no --precision): only tensors are compared.
# With DATA set, the same under Grace Cathedral (the probe's own ~1e4 range).
# Rows per the protocol of scripts/stability.sh.
set -u
. "$(dirname "$0")/../stability_lib.sh"
L=4
tool mesh "$OUT/sphere.obj" sphere
tool light "$OUT/sky.pfm" 1024 512 const:1
fam() {
  if [ "$1" = haar-mix ]; then fv=haar fr=coif2 ft=haar,coif2,coif2 fn=haar/coif2/coif2
  else fv=$1 fr=$1 ft=$1 fn=$1; fi
}
bake() { # FV FRHO -> cached scene
  s="$OUT/sph-$1-$2.tws"
  [ -f "$s" ] || "$B/twgen" scene "$OUT/sphere.obj" --res $((1 << L)) --family-v "$1" \
    --family-rho "$2" --brdf ggx:0.3 --camera 0,1,4:0,0,0 --rays-per-texel 4 -q -o "$s" >&2
  echo "$s"
}
args() { # PATH FAMILY -> render arguments (scene, tensor, path)
  if [ $1 = tensor ]; then fam $2; echo "--scene $(bake $fv $fr) --tensor $(tensor $ft $L) --path tensor"
  else echo "--scene $(bake haar haar) --path $1"; fi
}
once() { "$B/twsolve" render -q "$@" 2>>"$OUT/once.err"; }
for k in 1e5 1e7; do
  for at in edge corner; do
    case $at in edge) d=1,1,0.2 w="a cube face edge" ;; corner) d=1,1,1 w="a cube corner" ;; esac
    c="sun $k x sky in one pixel on $w"
    tool light "$OUT/ss$k$at.pfm" 1024 512 const:1 sun:$d:$k:$L
    tool light "$OUT/s$k$at.pfm" 1024 512 const:1 sun:$d:$k:$L sub:1
    runs="reference:haar haar:haar tensor:coif2 tensor:db20 tensor:haar-mix"
    [ $k = 1e7 ] && [ $at = corner ] && runs="$runs tensor:db2 tensor:sym8 tensor:coif5"
    for pf in $runs; do
      p=${pf%%:*} f=${pf##*:}
      a=$(args $p $f)
      n=$p-$f-$k-$at
      fn=$f; [ $f = haar-mix ] && fn=haar/coif2/coif2
      rcase $n $a --light "$OUT/ss$k$at.pfm"
      once $a --light "$OUT/s$k$at.pfm" --vertices "$OUT/$n.sun.ply"
      [ -f "$OUT/$p-$f-sky.ply" ] || once $a --light "$OUT/sky.pfm" --vertices "$OUT/$p-$f-sky.ply"
      lv=$L; [ $p = reference ] && lv="5 (ref)"
      row $n --group dynamic-range --case "$c: superposition" --path $p --family $fn --level "$lv" \
        --ref-ply "$OUT/$n.sun.ply" --ref-add-ply "$OUT/$p-$f-sky.ply" --bound 1e-6 \
        --reference "B(sun) + B(sky)" --note "rel <= 1e-6: float light texels and float PLY values only (2^-24 each)"
      if [ $p != reference ] && { [ $f = haar ] || [ $f = coif2 ]; }; then
        row $n --group dynamic-range --case "$c: against the reference" --path $p --family $fn \
          --level $L --ref-ply "$OUT/reference-haar-$k-$at.ply" --bound 0.1 --reference "reference path (level 5)" \
          --note "rel <= 0.1 of max B: the sun quantised to 5.6 deg texels (2.8 deg in the reference); min < 0 is the truncated expansion ringing"
      fi
    done
    if [ $at = corner ]; then
      for f in coif2 db20; do
        tf="$OUT/$f-$L-f32.twt"
        [ -f "$tf" ] || "$B/twgen" tensor --family $f --levels $L --precision f32 -q -o "$tf"
        n=f32-$f-$k
        rcase $n --scene "$(bake $f $f)" --tensor "$tf" --path tensor --light "$OUT/ss$k$at.pfm"
        bd=$(awk -v a="$(tool ply-max "$OUT/tensor-$f-$k-$at.ply")" -v b="$(tool ply-max "$OUT/tensor-$f-sky.ply")" \
          'BEGIN { printf "%.2g", 2 ^ -22 * a / b }')
        row $n --group dynamic-range --case "$c: f32 tensor against f64" --path tensor --family $f \
          --level $L --ref-ply "$OUT/tensor-$f-$k-$at.ply" --norm-ply "$OUT/tensor-$f-sky.ply" \
          --measure vertex --bound "$bd" --reference "f64 tensor, per vertex: / max(B, B(sky))" \
          --note "per vertex <= 2^-22 x max B / max B(sky) = $bd (f32 entries keep 7 digits of the sum; a sky vertex sees the sun only through ringing), measured with float PLYs (6e-8)"
      done
    fi
  done
done

# Grace Cathedral (Debevec, ~1e4 between the windows and the dark wood): needs ../shared/data
G=${DATA:+$DATA/envmaps/debevec_probulator/grace.hdr}
if [ -z "$G" ] || [ ! -f "$G" ]; then
  printf 'dynamic-range\tGrace Cathedral (~1e4 range)\t-\t-\t%s\t-\t-\t-\t-\t-\t-\t-\t-\t0\tskip\tneeds ../shared/data/envmaps/debevec_probulator/grace.hdr (DATA unset or file absent)\n' $L
else
  for pf in reference:haar haar:haar tensor:coif2 tensor:haar-mix; do
    p=${pf%%:*} f=${pf##*:}
    a=$(args $p $f)
    fn=$f; [ $f = haar-mix ] && fn=haar/coif2/coif2
    n=grace-$p-$f
    rcase $n $a --light "$G"
    [ $p = reference ] && { row $n --group dynamic-range --case "Grace Cathedral (~1e4 range)" --path $p \
      --family $fn --level "5 (ref)" --reference "-" --note "the reference itself: finite, >= 0 asserted"; continue; }
    row $n --group dynamic-range --case "Grace Cathedral (~1e4 range)" --path $p --family $fn --level $L \
      --ref-ply "$OUT/grace-reference-haar.ply" --bound 0.1 --reference "reference path (level 5)" \
      --note "rel <= 0.1 of max B (texel quantisation at L = 4 against level 5)"
  done
  rcase grace-f32 --scene "$(bake coif2 coif2)" --tensor "$OUT/coif2-$L-f32.twt" --path tensor --light "$G"
  row grace-f32 --group dynamic-range --case "Grace Cathedral: f32 tensor against f64" --path tensor \
    --family coif2 --level $L --ref-ply "$OUT/grace-tensor-coif2.ply" --measure vertex --bound 1e-6 \
    --reference "f64 tensor, per vertex" --note "per vertex <= 1e-6 (2^-24 per entry, 16x for cancellation)"
fi
