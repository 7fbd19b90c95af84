#!/bin/sh
# check_exports.sh — the exported symbols of libtriwave.so against the public headers.
#
# Usage: scripts/check_exports.sh LIB.so HEADER.h...   (`make check` runs it on the build)
# Fails (exit 1), naming each offender, when
#   - the library exports a defined dynamic symbol whose name is not tw_* or TW_*, or
#   - a function declared TW_API in the headers is not exported, or
#   - the library exports a tw_* symbol that no header declares TW_API.
# Declarations are read from the headers as text: the identifier right before the first '('
# of each `TW_API ...;` declaration (declarations may span lines; #define lines are skipped).
set -eu
if [ $# -lt 2 ]; then
  echo "usage: $0 LIB.so HEADER.h..." >&2
  exit 2
fi
so=$1
shift
[ -f "$so" ] || { echo "check_exports: $so: no such file" >&2; exit 1; }
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT INT TERM

nm -D --defined-only "$so" | awk 'NF >= 3 { print $3 }' | sed 's/@.*//' | sort -u > "$tmp/exported"
cat "$@" | grep -v '^[[:space:]]*#' | tr '\n' ' ' | tr ';' '\n' |
  sed -n 's/.*TW_API[^(]*[^A-Za-z0-9_(]\([A-Za-z_][A-Za-z0-9_]*\)[[:space:]]*(.*/\1/p' |
  sort -u > "$tmp/declared"

status=0
foreign=$(grep -v -e '^tw_' -e '^TW_' "$tmp/exported" || true)
if [ -n "$foreign" ]; then
  for s in $foreign; do echo "check_exports: $so exports $s, which is not tw_*" >&2; done
  status=1
fi
missing=$(comm -13 "$tmp/exported" "$tmp/declared")
if [ -n "$missing" ]; then
  for s in $missing; do echo "check_exports: $s is declared TW_API but $so does not export it" >&2; done
  status=1
fi
undeclared=$(comm -23 "$tmp/exported" "$tmp/declared" | grep -e '^tw_' -e '^TW_' || true)
if [ -n "$undeclared" ]; then
  for s in $undeclared; do echo "check_exports: $so exports $s, which no header declares TW_API" >&2; done
  status=1
fi
if [ $status -eq 0 ]; then
  echo "ok   $(basename "$so") exports exactly the $(wc -l < "$tmp/declared") TW_API functions of the headers"
fi
exit $status
