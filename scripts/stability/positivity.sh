#!/bin/sh
# positivity.sh — the positivity study of `make stability` (issue 13 item 2, group
# `positivity`; docs/results/positivity.md reads it): how many outputs of the wavelet paths
# are negative (truncated expansions ring below zero), and whether choosing the kept V and rho
# coefficients as a rooted tree (`twsolve render --budget-tree`: each coefficient with its
# node's and its ancestors', csr.c tw_csr_truncate_tree) removes the ringing at the same
# budget, against plain top-n truncation and against clamping the outputs (--clamp-output).
# Scenes: the demo torus knot (data/demo, GGX 0.3, cube L = 4, keep 512) under the demo
# studio map, and the Stanford bunny under grace (../shared/data; skipped without it); haar,
# db2 and coif2 tensors (twgen tensor, eps 1e-5), errors against the reference path.
# Rows (16 TAB-separated fields, STABILITY_PROTOCOL.md): error = relative RMS against the
# reference path over every vertex, min/max = the output range, note = negative outputs.
# Bounds: haar with --budget-tree and the whole light has no negative output (a rooted set of
# whole Haar nodes is the projection onto the piecewise constants of an adaptive partition:
# V in [0, 1] and rho >= 0 stay so, and the product with a light >= 0 is >= 0; a top-n light
# may itself dip below 0, so rows with a light budget are measured only); --clamp-output
# leaves none; every output finite; 1 and 2 threads give identical PLYs, and the portable
# kernels (TW_KERNELS=portable) agree to one float ulp of max B (1.2e-7: the PLYs are float).
# The other rows are measurements.
set -eu
: "${B:?B (build directory) is required}" "${OUT:?OUT (scratch directory) is required}"
HERE=$(cd "$(dirname "$0")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
PY=/usr/bin/python3
[ -x "$PY" ] || PY=python3
U="$PY $HERE/inverse_util.py"
L=4
FAMS=${FAMS:-"haar db2 coif2"}
row() {
  printf 'positivity'
  for _fld in "$@"; do printf '\t%s' "$_fld"; done
  printf '\n'
}
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }

for f in $FAMS; do
  e=1e-5; [ "$f" = haar ] && e=0
  "$B/twgen" tensor --family "$f" --levels $L --eps $e -q -o "$OUT/$f.twt"
done

# study NAME MESH LIGHT CAMERA FAMILIES BUDGETS: rows for one scene
study() {
  name=$1 mesh=$2 light=$3 cam=$4 fams=$5 budgets=$6
  for f in $fams; do
    "$B/twgen" scene "$mesh" --domain cube --res 16 --family-v "$f" --family-rho "$f" \
      --brdf ggx:0.3 --camera "$cam" --rays-per-texel 4 --keep 512 -q -o "$OUT/$name-$f.tws"
  done
  first=$(echo $fams | cut -d' ' -f1)
  "$B/twsolve" render --path reference --scene "$OUT/$name-$first.tws" --light "$light" -q \
    --vertices "$OUT/$name-ref.ply"
  for f in $fams; do
    for bud in $budgets; do
      bv=${bud%%/*}; rest=${bud#*/}; br=${rest%%/*}; bl=${rest#*/}
      for mode in top-n tree clamp; do
        extra=""
        [ "$mode" = tree ] && extra=--budget-tree
        [ "$mode" = clamp ] && extra=--clamp-output
        t0=$(now)
        "$B/twsolve" render --path tensor --tensor "$OUT/$f.twt" --scene "$OUT/$name-$f.tws" \
          --light "$light" --budget-v "$bv" --budget-rho "$br" --budget-l "$bl" $extra --json \
          -q --vertices "$OUT/o.ply" --threads 2 > "$OUT/o.json" 2> "$OUT/o.err"
        s=$(since "$t0")
        # the same render on 1 thread, and with the portable kernels
        "$B/twsolve" render --path tensor --tensor "$OUT/$f.twt" --scene "$OUT/$name-$f.tws" \
          --light "$light" --budget-v "$bv" --budget-rho "$br" --budget-l "$bl" $extra -q \
          --vertices "$OUT/o1.ply" --threads 1 2> /dev/null
        TW_KERNELS=portable "$B/twsolve" render --path tensor --tensor "$OUT/$f.twt" \
          --scene "$OUT/$name-$f.tws" --light "$light" --budget-v "$bv" --budget-rho "$br" \
          --budget-l "$bl" $extra -q --vertices "$OUT/op.ply" --threads 2 2> /dev/null
        th=identical
        cmp -s "$OUT/o.ply" "$OUT/o1.ply" || th="differ:$($U maxdiff "$OUT/o.ply" "$OUT/o1.ply")"
        pt=$($U maxdiff "$OUT/o.ply" "$OUT/op.ply")
        set -- $($U plydiff "$OUT/$name-ref.ply" "$OUT/o.ply")
        err=$1 lo=$2 hi=$3 nf=$5
        neg=$($U json "$OUT/o.json" "j['negative_outputs']")
        mn=$($U json "$OUT/o.json" "j['min_output']")
        v=ok
        [ "$nf" = 0 ] || v=FAIL
        [ "$th" = identical ] || v=FAIL
        awk -v d="$pt" 'BEGIN { exit !(d <= 1.2e-7) }' || v=FAIL # one float ulp of max B
        note="negative outputs $neg (min $mn), measured"
        if [ "$mode" = clamp ]; then
          cl=$($U json "$OUT/o.json" "j.get('clamped_outputs', -1)")
          note="$cl outputs clamped to 0; bound: no negative output left"
          awk -v x="$lo" 'BEGIN { exit !(x >= 0) }' || v=FAIL
        elif [ "$mode" = tree ] && [ "$f" = haar ] && [ "$bl" = 0 ]; then
          note="negative outputs $neg (min $mn); bound: none (a rooted set of whole Haar nodes keeps V in [0, 1] and rho >= 0, the whole light >= 0)"
          [ "$neg" = 0 ] || v=FAIL
        elif [ "$mode" = tree ] && [ "$f" = haar ]; then
          note="negative outputs $neg (min $mn), measured: the light's top-$bl truncation may itself be negative (--budget-tree does not touch it)"
        fi
        row "$name, V $bv rho $br L $bl, $mode" tensor "$f" $L "rel $err" "reference path" - \
          "$lo" "$hi" "$nf" "$th" "$pt" "$s" "$v" "$note"
      done
    done
  done
}

study demo "$ROOT/data/demo/demo.obj" "$ROOT/data/demo/studio_small_03_256.hdr" \
  0,1.4,6.5:0,1.1,0 "$FAMS" "0/0/0 128/0/0 0/128/0 64/64/256 32/32/0"
BUNNY=${DATA:+$DATA/meshes/stanford/bunny_probulator_2503v.obj}
GRACE=${DATA:+$DATA/envmaps/pbrt_v2/grace_latlong.exr}
if [ -n "${DATA:-}" ] && [ -f "$BUNNY" ] && [ -f "$GRACE" ]; then
  study bunny "$BUNNY" "$GRACE" -0.017,0.16,0.4:-0.017,0.11,0 "$FAMS" "0/0/0 64/64/256"
else
  row "bunny under grace" tensor - $L - - - - - - - - 0 skip \
    "needs ../shared/data (meshes/stanford/bunny_probulator_2503v.obj, envmaps/pbrt_v2/grace_latlong.exr)"
fi
