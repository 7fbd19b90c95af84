#!/bin/sh
# levels.sh — issue 13 "levels and filters" rows for `make stability` (row protocol:
# STABILITY_PROTOCOL.md; 16 TAB-separated fields per row on stdout, logs on stderr).
#   - the fast C test (build/tests/test_stability_levels): sparse vs dense 1D factors, db20 and
#     coif5 at L = 1, 2 and sampled L = 8..10 entries against cascade quadrature, C[phi0] = delta;
#   - twgen tensor above L = 7 (separable), read back by twinfo; 1 vs 2 threads byte-identical;
#     the stated limits refused with their numbers (1D entries, materialized 2D entries);
#   - twsolve render at L = 8 and 10: white furnace (constant sky 1, unoccluded upward
#     Lambert triangle, albedo 0.5: B = 0.5) on the haar and tensor paths.
# Env: B (build dir), OUT (scratch dir), DATA (unused: every input is made here).
# LEVELS_QUICK=1 skips the L = 10 renders (their light projection takes minutes).
set -u
B=${B:?B: build directory}
OUT=${OUT:?OUT: scratch directory}
PY=${PYTHON:-python3}
log() { printf 'levels.sh: %s\n' "$*" >&2; }
now() { date +%s.%N; }
since() { awk -v a="$1" -v b="$(now)" 'BEGIN { printf "%.1f", b - a }'; }
# row GROUP CASE PATH FAMILY LEVEL ERROR REFERENCE COND MIN MAX NONFINITE THREADS PORTABLE SECONDS VERDICT NOTE
row() { printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$@"; }

for tool in twgen twinfo twsolve; do
  [ -x "$B/$tool" ] || { log "$B/$tool missing"; exit 1; }
done

# ---- the C test's measurements ------------------------------------------------------------
t0=$(now)
if [ -x "$B/tests/test_stability_levels" ]; then
  "$B/tests/test_stability_levels" > "$OUT/test.log" 2>&1
  trc=$?
  sec=$(since "$t0")
  verdict=ok; [ $trc -eq 0 ] || verdict=FAIL
  $PY - "$OUT/test.log" "$verdict" "$sec" <<'EOF'
import re, sys
log, verdict, sec = sys.argv[1], sys.argv[2], sys.argv[3]
def row(*f): print('\t'.join(str(x) for x in f))
for line in open(log):
    m = re.match(r'dense vs sparse (\S+) L=(\d+): (\d+) dense nonzeros, (\d+) sparse, max \|diff\| (\S+) \((\S+) of', line)
    if m:
        fam, L, nd, ns, d, r = m.groups()
        row('levels', 'sparse 1D factor path vs dense, every entry (%s vs %s nonzeros)' % (nd, ns),
            'tensor', fam.replace(',', '/'), L, 'abs %s' % d, 'dense path', '-', '-', '-', 0,
            'identical', '-', '-', verdict,
            'bound 2*gamma_K*|h|_1^(3L-levels)*max|Q| per entry (%s of it used)' % r)
        continue
    m = re.match(r'quadrature (\S+) L=(\d+): (\d+) sampled entries, max \|C - quadrature\| = (\S+)', line)
    if m:
        fam, L, k, d = m.groups()
        row('levels', '%s sampled 1D factor entries (L <= 2: every entry; filter longer than the face)' % k
            if int(L) <= 2 else '%s sampled 1D factor entries: coarse, fine, wrap-around' % k,
            'tensor', fam.replace(',', '/'), L, 'abs %s' % d, 'quadrature', '-', '-', '-', 0, '-', '-',
            '-', verdict, '1e-9*max(1,|ref|) plus 10x the Richardson correction of the cascade quadrature')
        continue
    m = re.match(r'white furnace (\S+) L=(\d+): max \|C\[phi0\]\[g\]\[h\] - delta\| = (\S+)', line)
    if m:
        fam, L, d = m.groups()
        row('levels', 'orthonormality C[phi0][g][h] = delta_gh (1D white furnace)', 'tensor',
            fam.replace(',', '/'), L, 'abs %s' % d, 'closed form', '-', '-', '-', 0, '-', '-', '-',
            verdict, 'bound 1e-12')
EOF
  log "test_stability_levels: exit $trc in ${sec}s"
else
  row levels "fast C test" tensor - - - - - - - - - - - skip "$B/tests/test_stability_levels not built (make check builds it)"
fi

# ---- twgen tensor above L = 7 ---------------------------------------------------------------
# gen FAMILY L [extra twgen flags]: one row; the tensor is read back with twinfo.
gen() {
  fam=$1 L=$2; shift 2
  f="$OUT/$fam-L$L.twt"
  desc=${*:-separable}
  t0=$(now)
  "$B/twgen" tensor --family "$fam" --levels "$L" -q --json --threads 2 "$@" -o "$f" \
    > "$OUT/gen.json" 2> "$OUT/gen.err"
  rc=$?
  sec=$(since "$t0")
  if [ $rc -ne 0 ]; then
    msg=$(tr '\t\n' '  ' < "$OUT/gen.err")
    if [ $rc -eq 1 ] && grep -q 'limit' "$OUT/gen.err" && [ ! -e "$f" ]; then
      row levels "twgen tensor $desc refused" tensor "$fam" "$L" - - - - - - - - "$sec" limit "$msg"
    else
      row levels "twgen tensor $desc" tensor "$fam" "$L" - - - - - - - - "$sec" FAIL "exit $rc: $msg"
    fi
    return
  fi
  info=$("$B/twinfo" "$f" 2>&1 | grep '^tensor:' | tr '\t' ' ')
  $PY - "$OUT/gen.json" "$fam" "$L" "$sec" "$info" "$*" <<'EOF'
import json, sys
j = json.load(open(sys.argv[1])); fam, L, sec, info, extra = sys.argv[2:7]
ok = ('L = %s ' % L) in info
p = j['prune_2d']
form = j['form']
note = ('%d stored entries, %d bytes; materialized at eps %g: %d 2D entries (max |C| %.4g); twinfo: %s'
        % (j['entries'], j['bytes'], j['eps'], p['kept'], p['max_kept'], info[:80]))
print('\t'.join(str(x) for x in ('levels', 'twgen tensor %s %s eps %g, read back by twinfo' % (form, extra, j['eps']) if extra else 'twgen tensor %s eps %g, read back by twinfo' % (form, j['eps']),
      'tensor', fam, L, '-', '-', '-', '-', '%.6g' % p['max_kept'], '-', '-', '-', sec,
      'ok' if ok else 'FAIL', note)))
EOF
  rm -f "$f"
}
for L in 8 9 10; do gen haar $L; gen db2 $L; done
gen coif2 8
gen coif2 10
gen db20 8
gen coif5 8
gen haar 8 --materialize
gen db2 8 --materialize   # 1.41e9 2D entries at eps 0: over 2^30, refused before writing
gen db20 9                # over 2^27 1D factor entries: refused

# 1 vs 2 threads byte-identical at L = 10 (the sparse path)
t0=$(now)
"$B/twgen" tensor --family db2 --levels 10 -q --threads 1 -o "$OUT/t1.twt" 2> "$OUT/t1.err" &&
  "$B/twgen" tensor --family db2 --levels 10 -q --threads 2 -o "$OUT/t2.twt" 2> "$OUT/t2.err"
rc=$?
sec=$(since "$t0")
if [ $rc -eq 0 ] && cmp -s "$OUT/t1.twt" "$OUT/t2.twt"; then th=identical; v=ok; else th=differ; v=FAIL; fi
row levels "twgen tensor separable, 1 vs 2 threads" tensor db2 10 - - - - - - "$th" - "$sec" "$v" "files byte-identical"
rm -f "$OUT/t1.twt" "$OUT/t2.twt"

# ---- twsolve render: white furnace at L = 8 and 10 -------------------------------------------
printf 'v -1 0 -1\nv 0 0 1\nv 1 0 -1\nf 1 2 3\n' > "$OUT/up.obj"
$PY -c "
import struct, sys
sys.stdout.buffer.write(b'PF\n16 8\n-1.0\n' + struct.pack('<3f', 1, 1, 1) * 128)" > "$OUT/one.pfm"
# furnace FAMILY L PATH: bake (cached per family and L), render, compare with 0.5.
furnace() {
  fam=$1 L=$2 path=$3
  res=$((1 << L))
  sc="$OUT/up-$fam-$L.tws"
  t0=$(now)
  if [ ! -e "$sc" ]; then
    "$B/twgen" scene "$OUT/up.obj" --res $res --family-v "$fam" --family-rho "$fam" \
      --rays-per-texel 1 --brdf lambert:0.5 --camera 0,3,0.01:0,0,0 -q -o "$sc" 2> "$OUT/bake.err" ||
      { row levels "white furnace render" "$path" "$fam" "$L" - - - - - - - - "$(since "$t0")" FAIL \
          "bake failed: $(tr '\t\n' '  ' < "$OUT/bake.err")"; return; }
  fi
  tens=
  if [ "$path" = tensor ]; then
    [ -e "$OUT/$fam-L$L-furnace.twt" ] ||
      "$B/twgen" tensor --family "$fam" --levels "$L" -q -o "$OUT/$fam-L$L-furnace.twt"
    tens="--tensor $OUT/$fam-L$L-furnace.twt"
  fi
  # shellcheck disable=SC2086
  "$B/twsolve" render --scene "$sc" --light "$OUT/one.pfm" --path "$path" $tens \
    --vertices "$OUT/furnace.ply" -q 2> "$OUT/render.err"
  rc=$?
  sec=$(since "$t0")
  if [ $rc -ne 0 ]; then
    v=FAIL
    [ $rc -eq 1 ] && grep -q 'over the cap' "$OUT/render.err" && v=limit
    row levels "white furnace render" "$path" "$fam" "$L" - - - - - - - - "$sec" $v \
      "exit $rc: $(tr '\t\n' '  ' < "$OUT/render.err")"
    return
  fi
  $PY - "$OUT/furnace.ply" "$fam" "$L" "$path" "$sec" <<'EOF'
import math, sys
ply, fam, L, path, sec = sys.argv[1:6]
lines = open(ply).read().split('\n')
end = lines.index('end_header')
nv = int([l for l in lines[:end] if l.startswith('element vertex')][0].split()[2])
vals = [float(x) for l in lines[end + 1:end + 1 + nv] for x in l.split()[3:6]]
bad = sum(1 for v in vals if not math.isfinite(v))
fin = [v for v in vals if math.isfinite(v)]
err = max(abs(v - 0.5) / 0.5 for v in fin) if fin else float('nan')
# bound: the bake's BRDF quadrature of max(cos,0) per texel and float32 storage; 1e-5
ok = bad == 0 and err <= 1e-5
print('\t'.join(str(x) for x in ('levels', 'white furnace: constant sky 1, unoccluded Lambert 0.5 triangle (B = 0.5)',
      path, fam, L, 'rel %.2e' % err, 'closed form', '-', '%.9g' % min(fin), '%.9g' % max(fin), bad,
      '-', '-', sec, 'ok' if ok else 'FAIL', 'bound rel 1e-5 (f32 outputs, BRDF quadrature); %d vertices x RGB' % nv)))
EOF
}
furnace haar 8 haar
furnace haar 8 tensor
furnace coif2 8 tensor   # every V/rho coefficient: over the contraction's memory cap (a limit)
if [ "${LEVELS_QUICK:-0}" = 1 ]; then
  row levels "white furnace render" haar/tensor haar 10 - - - - - - - - - skip \
    "LEVELS_QUICK=1: the light projection onto 6x1024^2 texels (io/envmap.c) takes minutes"
else
  furnace haar 10 haar
  furnace haar 10 tensor
fi
exit 0
