#!/usr/bin/env bash
# `make bench`: every benchmark, figures written under docs/bench/ (JSON, atomically).
#   bench_fusion   per-stage KinectFusion profile on TUM fr1/xyz (+ memory bandwidth reference)
#   bench_sim      simulator render rates
#   bench_fusion.sh  ours vs Open3D 0.16 on all of fr1/xyz: fps and ATE side by side
set -euo pipefail
BUILD=${1:-build}
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
DOCS="$ROOT/docs/bench"
mkdir -p "$DOCS"
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-passive}
run() {  # run NAME BINARY: Google Benchmark JSON into docs/bench/NAME.json
  local tmp="$DOCS/.$1.json.tmp"
  "$2" --benchmark_format=console --benchmark_out="$tmp" --benchmark_out_format=json
  mv "$tmp" "$DOCS/$1.json"
}
run bench_fusion "$BUILD/bench/bench_fusion"
run bench_sim "$BUILD/bench/bench_sim"
bash "$ROOT/scripts/bench_fusion.sh" "$BUILD"
echo "bench: figures in $DOCS"
