#!/bin/sh
# forward_occlusion.sh — issue 13 "Occlusion" on the forward paths, Lambertian albedo 1 under
# L ≡ 1 (so B is the cosine-weighted fraction of the sky a vertex sees): 4 vertices inside a
# closed box (B = 0 exactly on every path and family), 4 vertices under a 0.05-wide slit at
# height 1 in an 80 × 80 ceiling (closed form by form factors: stability_tool.py slit-ref),
# and a ground plane touching a box: a vertex at the foot of the box's wall (the wall's
# half-space blocks exactly half of the cosine-weighted sky: B = 1/2) and one under the box
# (B = 0) — the self-hit offset must neither leak light under the box nor let the ground
# shadow itself.  Rows per the protocol of scripts/stability.sh.
set -u
. "$(dirname "$0")/../stability_lib.sh"
tool light "$OUT/one.pfm" 512 256 const:1
FAMS="haar db2 coif2 sym8 db20 coif5 haar-mix"
fam() { # sets fv fr ft fn for a family name (haar-mix = Haar V, coif2 L and rho)
  if [ "$1" = haar-mix ]; then fv=haar fr=coif2 ft=haar,coif2,coif2 fn=haar/coif2/coif2
  else fv=$1 fr=$1 ft=$1 fn=$1; fi
}
bake() { # MESH FV FRHO L CAM -> cached scene path
  s="$OUT/$1-$2-$3-$4.tws"
  [ -f "$s" ] || "$B/twgen" scene "$OUT/$1.obj" --res $((1 << $4)) --family-v "$2" \
    --family-rho "$3" --camera "$5" -q -o "$s" >&2
  echo "$s"
}
for k in box slit touch; do tool mesh "$OUT/$k.obj" $k; done

# closed box: every path, every family, B == 0 exactly on the 4 inner vertices
L=4
for f in $FAMS; do
  fam $f
  s=$(bake box $fv $fr $L 0,0.5,0.3:0,0,0)
  ps="tensor"; [ $f = haar ] && ps="haar reference tensor"
  for p in $ps; do
    a="--scene $s"; [ $p = tensor ] && a="$a --tensor $(tensor $ft $L)"
    rcase box$f$p $a --path $p --light "$OUT/one.pfm"
    row box$f$p --group occlusion --case "4 vertices inside a closed box" --path $p --family $fn \
      --level $L --select 0:4 --ref-const 0 --measure abs --bound 0 --reference "closed form B = 0" \
      --note "B == 0 exactly (every ray hits the box)"
  done
done

# slit: sub-texel occluder geometry, error against the form-factor closed form
ref=$(tool slit-ref)
for L in 4 5 6; do
  s=$(bake slit haar haar $L 0,0.5,0.3:0,0,0)
  for p in haar reference; do
    rcase slit$L$p --scene "$s" --path $p --light "$OUT/one.pfm"
    row slit$L$p --group occlusion --case "4 vertices under a 0.05-wide slit at height 1 (2.9 deg)" \
      --path $p --family haar --level $L --select 0:4 --ref-list "$ref" --bound 0.15 \
      --reference "closed form (form factors)" --verdict limit \
      --note "rel <= 0.15: the slit is 2.9 deg wide, 0.5 to 2 texels (5.6 deg at L = 4, 1.4 deg at L = 6); visibility is texel-averaged (16 rays per texel)"
  done
done
for f in coif2 haar-mix; do
  fam $f; s=$(bake slit $fv $fr 4 0,0.5,0.3:0,0,0)
  rcase slit4$f --scene "$s" --tensor "$(tensor $ft 4)" --path tensor --light "$OUT/one.pfm"
  row slit4$f --group occlusion --case "4 vertices under a 0.05-wide slit at height 1 (2.9 deg)" \
    --path tensor --family $fn --level 4 --select 0:4 --ref-list "$ref" --bound 0.3 \
    --reference "closed form (form factors)" --verdict limit \
    --note "rel <= 0.3: a 2.9 deg slit is half a texel at L = 4; a smooth family spreads it further"
done

# a ground plane touching a box: vertex 0 at the foot of the wall (B = 1/2), vertex 1 under the box
L=4
for f in haar coif2 haar-mix; do
  fam $f
  s=$(bake touch $fv $fr $L 0,3,6:0,0,0)
  ps="tensor"; [ $f = haar ] && ps="haar reference tensor"
  for p in $ps; do
    a="--scene $s"; [ $p = tensor ] && a="$a --tensor $(tensor $ft $L)"
    rcase tw$f$p $a --path $p --light "$OUT/one.pfm"
    bd=2e-3; [ $p = reference ] && bd=3e-3; [ $f = haar-mix ] && bd=1e-2
    row tw$f$p --group occlusion --case "ground vertex at the foot of a box's wall (self-hit offset)" \
      --path $p --family $fn --level $L --select 0:1 --ref-const 0.5 --bound $bd \
      --reference "closed form B = 1/2" \
      --note "|B - 1/2| <= $bd: the wall plane lies on texel edges, so only the furnace quadrature remains"
    row tw$f$p --group occlusion --case "ground vertex under a box resting on it (self-hit offset)" \
      --path $p --family $fn --level $L --select 1:2 --ref-const 0 --measure abs --bound 0 \
      --reference "closed form B = 0" --note "B == 0 exactly: the offset origin is inside the box"
  done
done
