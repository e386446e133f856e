#!/usr/bin/env bash
# `make demo`: the main job on the built-in default. KinectFusion over the simulator's `room`
# scene (no data folder needed) writes trajectory, mesh, stats and a render; the estimate is
# then scored against the simulator's exact camera path.
set -euo pipefail
BUILD=${1:-build}
OUT=${OUT:-out/demo}
FF="$BUILD/bin/freeform"
"$FF" fuse --input sim:room --out "$OUT"
"$FF" eval trajectory --gt "$OUT/groundtruth.tum" --est "$OUT/trajectory.tum" --out "$OUT/ate.json"
echo
echo "demo outputs in $OUT:"
for f in render.png mesh.ply trajectory.tum groundtruth.tum stats.json ate.json; do
  echo "  $OUT/$f"
done
