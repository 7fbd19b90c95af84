#!/bin/sh
# demo.sh — the main job on the bundled default scene (`make demo`).
# Interim (issue 2): energy compaction per wavelet family of the built-in test image, and of
# the Grace Cathedral environment map when the shared data is present; the full pipeline
# replaces this once the tensor and solver commands land.
set -eu
B=${B:-build}
"$B/twgen" compaction
env=${TW_SHARED_DATA:-../shared/data}/envmaps/pbrt_v2/grace_latlong.exr
if [ -f "$env" ]; then
  echo
  "$B/twgen" compaction --envmap "$env" --level 7 --family haar,db2,db4,coif1,coif2,coif3
fi
