#!/usr/bin/env bash
# Benchmarks, each reported beside its peer in the same run:
#   1. Stage 2 and Stage 1 against scipy least_squares(method="trf", analytic Jacobian);
#   2. Stage 2 time and peak memory from 50 to 5,000 points (scaling example);
#   3. criterion benchmarks of the core (target/criterion/).
# Usage: scripts/bench.sh [--no-criterion]
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -c "import numpy, scipy" 2>/dev/null || pip install --quiet numpy scipy
cargo build --release --quiet --bin kincal --example scaling
K=target/release/kincal
D=$(mktemp -d /tmp/kincal-bench.XXXX)
$K simulate --robot HP20D --kind 3d --points 87 --noise 0.02 --seed 1 --out "$D/hp20d" 2>/dev/null
$K simulate --robot MH6 --kind 1d --points 105 --noise 0.02 --seed 1 --out "$D/mh6" 2>/dev/null
echo "## kincal vs scipy ($(nproc) cores)"
python3 scripts/bench_compare.py "$K" "$D"
echo
echo "## Stage 2 scaling, HP20D DH(-), one process per size"
echo '```'
echo "points,distances,iterations,solve_s,peak_rss_mb,rms_after_mm"
for n in 50 500 1000 2000 5000; do target/release/examples/scaling "$n" | tail -1; done
echo '```'
if [ "${1:-}" != "--no-criterion" ]; then
  cargo bench --bench stage2 -- --warm-up-time 1 --measurement-time 3 2>/dev/null | grep -E "^stage|time:"
fi
rm -rf "$D"
