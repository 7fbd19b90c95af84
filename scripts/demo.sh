#!/bin/sh
# demo.sh — the main job on the bundled default scene (`make demo`).
# Interim (issue 2): energy compaction of the built-in test image per wavelet family; the
# full pipeline replaces this once the tensor and solver commands land.
set -eu
B=${B:-build}
exec "$B/twgen" compaction
