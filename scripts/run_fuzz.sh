#!/bin/sh
# run_fuzz.sh — build each libFuzzer harness with clang over the format/ sources and run it.
#
# Usage: scripts/run_fuzz.sh fuzz/fuzz_X.c ...   (`make fuzz FUZZ_SECONDS=N` calls it)
# Build: clang -fsanitize=fuzzer,address,undefined into $B/fuzz/ (B defaults to build), with
# FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION so checksum mismatches do not stop the fuzzer at
# the door (the structural checks behind them are what it should reach).
# A harness that needs more than format/ names the extra sources and libraries on one
# comment line "fuzz-link: io/x.c ... -lfoo" (the image readers: io/image*.c, OpenEXR).
# Each harness runs FUZZ_SECONDS (default 60) on a working copy of its seeds (the checked-in
# seeds stay untouched): fuzz/corpus/NAME/ for fuzz_NAME.c when that folder exists, else the
# files directly in fuzz/corpus/.  New crashes land in $B/fuzz/ as crash-* files and make
# this script exit 1.
set -eu
B=${B:-build}
secs=${FUZZ_SECONDS:-60}
out="$B/fuzz"
mkdir -p "$out"
srcs=$(ls format/*.c format/*/*.c | grep -v '_main\.c$')
status=0
for h in "$@"; do
  name=$(basename "$h" .c)
  echo "run_fuzz: building $name" >&2
  extra=$(sed -n 's/^.*fuzz-link: *//p' "$h" | head -n 1 | sed 's|[*]/.*||')
  # shellcheck disable=SC2086 # $srcs and $extra are word lists
  clang -std=c11 -D_XOPEN_SOURCE=700 -g -O1 -fno-omit-frame-pointer \
    -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
    -DFUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION \
    -Iinclude -I. -isystem /usr/include/OpenEXR $srcs "$h" $extra -o "$out/$name" \
    -lzstd -lpthread -lm
  work="$out/corpus_$name"
  mkdir -p "$work"
  seeds="fuzz/corpus/${name#fuzz_}"
  if [ -d "$seeds" ]; then
    cp "$seeds"/* "$work"/
  else
    find fuzz/corpus -maxdepth 1 -type f ! -name SOURCES.txt -exec cp {} "$work"/ \;
  fi
  echo "run_fuzz: running $name for ${secs}s" >&2
  if ! (cd "$out" && "./$name" -max_total_time="$secs" -rss_limit_mb=2048 -timeout=10 \
        "corpus_$name"); then
    echo "run_fuzz: $name found a problem (see $out/crash-* / leak-* / timeout-*)" >&2
    status=1
  fi
done
exit $status
