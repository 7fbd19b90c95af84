#!/bin/sh
# deps.sh — make sure the Debian packages triwave builds and tests with are installed.
#
# Usage: scripts/deps.sh [build|check|fuzz]
# Installs what is missing with apt-get when run as root; otherwise prints the exact
# command to run and exits 1.  The C build never needs Python.  `check` (make check and
# make check-portable) adds what the tests run: Open MPI and GNU parallel (test_cluster), and
# Debian's python3 with NumPy (the python/triwave module) and PyWavelets (its tests and
# scripts/gen_*.py).
set -eu
need="libzstd-dev libopenexr-dev libembree-dev liblapacke-dev libopenblas-dev libstb-dev pkg-config gcc make"
case "${1:-build}" in
  fuzz) need="$need clang libclang-rt-14-dev" ;;
  # make check: the launchers tests/test_cluster.c runs, and Python for python/tests
  check) need="$need openmpi-bin parallel python3 python3-numpy python3-pywt" ;;
esac
missing=""
for p in $need; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing="$missing $p"
  fi
done
[ -z "$missing" ] && exit 0
if [ "$(id -u)" = 0 ]; then
  echo "deps.sh: installing missing Debian packages:$missing" >&2
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq >&2 || true
  apt-get install -y -qq $missing >&2
else
  echo "deps.sh: missing Debian packages:$missing" >&2
  echo "run:  sudo apt-get install -y$missing" >&2
  exit 1
fi
