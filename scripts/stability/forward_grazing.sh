#!/bin/sh
# forward_grazing.sh — issue 13 "Grazing" on the forward paths: a small triangle at the origin
# (normal +Y, unoccluded) seen at 89°, 89.9° and exactly 90° from its normal, under L ≡ 1, with
# Lambert, GGX α = 1 and α = 0.01, and Phong n = 10^4; then a light exactly at the horizon.
# The truth is the wavelet-free reference path at level 7 (6 × 128² texels, 4 × 4 samples per
# texel: 0.18° apart, resolving a 1° lobe), baked with --reference-level 7; the rows are the
# Haar and coif2 paths at L = 4 (5.6° texels) and, at 89°, the reference at one sample per
# texel.
# Rows per the protocol of scripts/stability.sh.
set -u
. "$(dirname "$0")/../stability_lib.sh"
tool mesh "$OUT/probe.obj" probe
tool light "$OUT/one.pfm" 512 256 const:1
# a 1000 x sun in the two pixels just above and below the horizon (rows 127 and 128 of 256),
# in the +Z column, on a zero sky
tool light "$OUT/horizon.pfm" 512 256 const:0 pix:256,127:1000 pix:256,128:1000
L=4
bake() { # NAME BRDF FV FRHO CAM
  "$B/twgen" scene "$OUT/probe.obj" --res $((1 << L)) --brdf "$2" --family-v "$3" \
    --family-rho "$4" --rays-per-texel 1 --reference-level 7 --camera "$5" -q -o "$OUT/$1.tws" >&2
}
for th in 89 89.9 90; do
  case $th in   # the eye at distance 10 in the x-y plane, th degrees from +Y (90: exactly y = 0)
    89) cam=9.998476951563912,0.17452406437283513,0 ;;
    89.9) cam=9.999984769132877,0.017453283658983088,0 ;;
    90) cam=10,0,0 ;;
  esac
  for brdf in lambert ggx:1.0 ggx:0.01 phong:10000; do
    n=g$th-$(echo $brdf | tr ':.' '__')
    bake $n-h $brdf haar haar "$cam:0,0,0"
    bake $n-c $brdf coif2 coif2 "$cam:0,0,0"
    "$B/twsolve" render -q --scene "$OUT/$n-h.tws" --path reference --ref-sub 4 \
      --light "$OUT/one.pfm" --vertices "$OUT/$n-truth.ply"
    case $brdf in
      lambert|ggx:1.0) bd=2e-3 v="" nt="rel <= 2e-3 (the furnace quadrature at L = 4 and its O(4^-L) bound)" ;;
      ggx:0.01) bd=1 v="--verdict limit" nt="seen at grazing the lobe is 2 alpha cos(th_o) = 3.5e-4 rad wide across the plane of incidence at 89 deg, far below any texel: against the independent albedo every texel quadrature is low (the bake 0.047, 0.12 with --brdf-samples 16; the reference 0.21 at level 7, 0.38 at 8); twgen scene warns; only finite output is asserted" ;;
      *) bd=0.5 v="--verdict limit" nt="a 0.6 deg lobe (1/sqrt(n) rad) against 1.4 deg between the bake's 4 x 4 samples per texel: under-sampled (twgen scene warns; --brdf-samples 16: 1e-3); bound 0.5" ;;
    esac
    ps="haar tensor"; [ $th = 89 ] && ps="haar reference tensor"  # the reference: 6 s a run
    for p in $ps; do
      case $p in
        tensor) a="--scene $OUT/$n-c.tws --tensor $(tensor coif2 $L)" fn=coif2 ;;
        *) a="--scene $OUT/$n-h.tws" fn=haar ;;
      esac
      rcase $n$p $a --path $p --light "$OUT/one.pfm"
      lv=$L; [ $p = reference ] && lv="7 (ref)"
      # near-mirror GGX: the truth is the independent half-vector quadrature of its albedo
      truth="--ref-ply $OUT/$n-truth.ply" what="reference L = 7, 4x4 per texel"
      [ $brdf = ggx:0.01 ] && [ $th != 90 ] && truth="--ref-const $(tool ggx-albedo 0.01 $th)" \
        what="GGX albedo, half-vector quadrature"
      row $n$p --group grazing --case "view at $th deg from the normal, $brdf, light 1" --path $p \
        --family $fn --level "$lv" --select 0:3 $truth --bound $bd $v --reference "$what" \
        --note "$nt$([ $th = 90 ] && echo '; exactly 90 deg: n.w_o = 0 counts as below the horizon, B = 0 on every path')"
    done
  done
done

# a sun exactly at the horizon (half of it below): Lambert, view from above
bake hz-h lambert haar haar 0,10,0.5:0,0,0
bake hz-c lambert coif2 coif2 0,10,0.5:0,0,0
"$B/twsolve" render -q --scene "$OUT/hz-h.tws" --path reference --ref-sub 4 \
  --light "$OUT/horizon.pfm" --vertices "$OUT/hz-truth.ply"
for p in haar reference tensor; do
  case $p in
    tensor) a="--scene $OUT/hz-c.tws --tensor $(tensor coif2 $L)" fn=coif2 ;;
    *) a="--scene $OUT/hz-h.tws" fn=haar ;;
  esac
  rcase hz$p $a --path $p --light "$OUT/horizon.pfm"
  lv=$L; [ $p = reference ] && lv="7 (ref)"
  row hz$p --group grazing --case "sun (2 pixels, 1000 x) straddling the horizon, Lambert" \
    --path $p --family $fn --level "$lv" --select 0:3 --ref-ply "$OUT/hz-truth.ply" --verdict limit \
    --reference "reference L = 7, 4x4 per texel" \
    --note "the sun's cos+ is ~0.006 at its pixel but is averaged over a 5.6 deg texel at L = 4: a stated resolution limit (finite output asserted)"
done
