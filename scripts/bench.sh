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
echo "## Stage 2 scaling, HP20D DH(-), both 3D objectives, one process per size"
echo '```'
echo "objective,points,residuals,iterations,solve_s,peak_rss_mb,rms_after_mm"
for n in 50 500 1000 2000 5000; do
  for o in distances positions; do target/release/examples/scaling "$n" "$o" | tail -1; done
done
echo '```'
R=../shared/data/real/meca500-faro-2023-06
if [ -d "$R" ]; then
  echo
  echo "## Stage 1 on the Meca500 (564 rows, full DH + tool, 50 starts), elapsed_ms"
  P=$($K model --robot-file $R/robot.json --model dh --calibrate-tool --json | python3 -c "import json,sys; print(','.join(json.load(sys.stdin)['parameters']))")
  for o in distances positions; do
    echo "$o: $($K calibrate --robot-file $R/robot.json --data $R/data.csv --stage assess --params "$P" --objective $o --json | python3 -c "import json,sys; print(json.load(sys.stdin)['elapsed_ms'])")"
  done
  echo "auto (Stage 2): $($K calibrate --robot-file $R/robot.json --data $R/data.csv --model auto --json | python3 -c "import json,sys; print(json.load(sys.stdin)['elapsed_ms'])") ms for the final fit; wall time of the whole command:"
  /usr/bin/time -f "%e s" $K calibrate --robot-file $R/robot.json --data $R/data.csv --model auto --json >/dev/null
fi
if [ "${1:-}" != "--no-criterion" ]; then
  cargo bench --bench stage2 -- --warm-up-time 1 --measurement-time 3 2>/dev/null | grep -E "^stage|time:"
fi
rm -rf "$D"
