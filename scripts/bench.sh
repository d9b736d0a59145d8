#!/usr/bin/env bash
# Benchmarks, each reported beside its peer in the same run:
#   1. Stage 2 and Stage 1 against scipy least_squares(method="trf", analytic Jacobian);
#   2. Stage 2 time and peak memory from 50 to 5,000 points (scaling example);
#   3. the service end to end (examples/e2e.rs): upload once, then submit a Stage 2 job and
#      poll it until done, one client and 8, beside the client's own ceiling (GET /healthz);
#   4. criterion benchmarks of the core (target/criterion/).
# Usage: scripts/bench.sh [--no-criterion]
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -c "import numpy, scipy" 2>/dev/null || pip install --quiet numpy scipy
cargo build --release --quiet --bin kincal --example scaling --example e2e
K=target/release/kincal
D=$(mktemp -d /tmp/kincal-bench.XXXX)
SERVER=
trap 'kill $SERVER 2>/dev/null || true; rm -rf "$D"' EXIT
$K simulate --robot HP20D --kind 3d --points 87 --noise 0.02 --seed 1 --out "$D/hp20d" 2>/dev/null
$K simulate --robot MH6 --kind 1d --points 105 --noise 0.02 --seed 1 --out "$D/mh6" 2>/dev/null
echo "## kincal vs scipy ($(nproc) cores)"
# numpy's BLAS on one thread: on two busy cores its threads only slowed scipy down (5-10x).
OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python3 scripts/bench_compare.py "$K" "$D"
if command -v valgrind >/dev/null; then
  # Instruction counts are stable where wall time is not (a shared machine).
  valgrind --tool=callgrind --callgrind-out-file="$D/cg.out" $K calibrate --robot HP20D \
    --data "$D/hp20d/calibration.csv" --model dh- --calibrate-tool --json 2>"$D/cg.log" >/dev/null
  echo
  echo "Stage 2 HP20D DH(-) as a fresh process, whole process: $(grep -o 'Collected : [0-9]*' "$D/cg.log" | grep -o '[0-9]*') instructions (callgrind)"
fi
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
echo
echo "## The service end to end: HP20D DH(-) Stage 2 jobs on 87 points (upload once, submit, poll until done)"
PORT=$(python3 -c "import socket; s=socket.socket(); s.bind(('127.0.0.1', 0)); print(s.getsockname()[1])")
$K serve --db "$D/e2e.db" --addr "127.0.0.1:$PORT" 2>"$D/serve.log" &
SERVER=$!
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$PORT/healthz" >/dev/null && break; sleep 0.1; done
echo '```'
echo "polling every 0.5 ms:"
target/release/examples/e2e "http://127.0.0.1:$PORT" "$D/hp20d/calibration.csv" --jobs 300 --clients 8 --secs 5 --poll-us 500
echo "GET /api/jobs/{id}?wait=10 (answers when the job ends):"
target/release/examples/e2e "http://127.0.0.1:$PORT" "$D/hp20d/calibration.csv" --jobs 300 --clients 8 --secs 5 --wait 10
echo '```'
kill $SERVER; wait $SERVER 2>/dev/null || true; SERVER=
if [ "${1:-}" != "--no-criterion" ]; then
  cargo bench --bench stage2 -- --warm-up-time 1 --measurement-time 3 2>/dev/null | grep -E "^stage|time:"
fi
