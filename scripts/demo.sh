#!/bin/sh
# demo.sh — the main job on the bundled default scene (`make demo`).
set -eu
B=${B:-build}
exec "$B/twgen" demo
