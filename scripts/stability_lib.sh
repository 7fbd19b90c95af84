# stability_lib.sh — shell helpers sourced by scripts/stability/forward_*.sh (not a case script:
# it lives outside scripts/stability/ so the runner's glob does not run it).  Needs B and OUT
# (scripts/stability.sh sets them); defines:
#   tool ARGS              scripts/stability_tool.py (lights, meshes, rows)
#   tensor FAM L           prints the path of a cached tensor $OUT/FAM-L.twt (F1,F2,F3 allowed)
#   rcase NAME ARGS...     twsolve render ARGS --vertices $OUT/NAME.ply at 2 threads, again at 1
#                          thread (NAME.1.ply) and with TW_KERNELS=portable (NAME.p.ply); sets
#                          SECS (wall time of the first run) and RC (its exit status)
#   row NAME ARGS...       prints the row of rcase NAME (tool row with the three PLYs), or a
#                          FAIL row naming the case when a render failed
#   since T0               seconds since T0 (date +%s.%N) with two decimals
ROOT=$(cd "$(dirname "$0")/../.." && pwd)
tool() { /usr/bin/python3 "$ROOT/scripts/stability_tool.py" "$@"; }
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.2f", b - a }'; }
tensor() {
  t="$OUT/$(echo "$1" | tr ',' '+')-$2.twt"
  [ -f "$t" ] || "$B/twgen" tensor --family "$1" --levels "$2" -q -o "$t" >&2
  echo "$t"
}
rcase() {
  _n=$1; shift
  t0=$(now)
  "$B/twsolve" render "$@" -q --threads 2 --vertices "$OUT/$_n.ply" 2>>"$OUT/$_n.err"
  RC=$?
  SECS=$(since "$t0")
  [ $RC -eq 0 ] || return 0
  "$B/twsolve" render "$@" -q --threads 1 --vertices "$OUT/$_n.1.ply" 2>>"$OUT/$_n.err"
  TW_KERNELS=portable "$B/twsolve" render "$@" -q --threads 2 --vertices "$OUT/$_n.p.ply" \
    2>>"$OUT/$_n.err"
}
row() {
  _n=$1; shift
  if [ ! -f "$OUT/$_n.ply" ] || [ ! -f "$OUT/$_n.1.ply" ] || [ ! -f "$OUT/$_n.p.ply" ]; then
    _g=determinism _c=$_n
    while [ $# -gt 1 ]; do
      case $1 in --group) _g=$2 ;; --case) _c=$2 ;; esac
      shift
    done
    printf '%s\t%s\t-\t-\t-\t-\t-\t-\t-\t-\t-\t-\t-\t%s\tFAIL\trender %s failed: %s\n' \
      "$_g" "$_c" "$SECS" "$_n" "$(tail -n 1 "$OUT/$_n.err" 2>/dev/null | cut -c1-200 | tr '\t' ' ')"
    return 0
  fi
  tool row --ply "$OUT/$_n.ply" --ply1 "$OUT/$_n.1.ply" --plyp "$OUT/$_n.p.ply" --seconds "$SECS" "$@"
}
