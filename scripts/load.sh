#!/usr/bin/env bash
# Load benchmark on loopback against a release build (needs wrk, curl, jq):
#  1. GET /api/jobs/{id} with wrk while a Stage 1 job runs (requests/s and p99 latency);
#  2. a burst of 200 concurrent job submissions: 200 distinct jobs, none lost, none run twice.
set -euo pipefail
cd "$(dirname "$0")/.."
DURATION=${DURATION:-10s}
CONNS=${CONNS:-"8 32"}
BURST=${BURST:-200}
PORT=${PORT:-18181}
work=$(mktemp -d)
trap 'kill "$server" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$work"' EXIT

cargo build --release --quiet --bin kincal
bin=target/release/kincal
serve=("$bin" serve)

"${serve[@]}" --addr "127.0.0.1:$PORT" --db "$work/load.db" --max-queued 10000 \
    >"$work/server.out" 2>"$work/server.log" &
server=$!
base="http://127.0.0.1:$PORT"
for _ in $(seq 100); do curl -sf "$base/healthz" >/dev/null && break; sleep 0.1; done

upload() { curl -sf -H 'content-type: text/csv' --data-binary @"$1" "$base/api/datasets" | jq .id; }
# A large 1D dataset keeps Stage 1 (1000 starts) busy for the whole wrk run; a small 3D one for the burst.
"$bin" simulate --robot HP20D --kind 1d --points 2000 --validation-points 0 --out "$work/big" >/dev/null
"$bin" simulate --robot HP20D --kind 3d --points 60 --validation-points 0 --out "$work/small" >/dev/null
big=$(upload "$work/big/calibration.csv")
ds=$(upload "$work/small/calibration.csv")

job=$(curl -sf -H 'content-type: application/json' \
    -d "{\"dataset_id\":$big,\"robot\":\"HP20D\",\"model\":\"dh-\",\"stage\":\"assess\",\"starts\":1000}" \
    "$base/api/jobs" | jq .id)
until [ "$(curl -sf "$base/api/jobs/$job" | jq -r .status)" = running ]; do sleep 0.1; done

for c in $CONNS; do
    echo "== wrk: GET /api/jobs/$job while a Stage 1 job runs ($c connections, $DURATION)"
    wrk -t1 -c"$c" -d"$DURATION" --latency "$base/api/jobs/$job" | tee "$work/wrk.txt"
    rps=$(awk '/Requests\/sec/ {print $2}' "$work/wrk.txt")
    p99=$(awk '$1 == "99%" {print $2}' "$work/wrk.txt")
    echo "RESULT get_job connections=$c requests_per_s=$rps p99=$p99 job_status_after=$(curl -sf "$base/api/jobs/$job" | jq -r .status)"
done
curl -s -X POST "$base/api/jobs/$job/cancel" >/dev/null || true

echo "== burst: $BURST concurrent submissions"
body="{\"dataset_id\":$ds,\"robot\":\"HP20D\",\"model\":\"dh-\"}"
seq "$BURST" | xargs -P "$BURST" -I{} curl -s -o /dev/null -w '%{http_code}\n' \
    -H 'content-type: application/json' -d "$body" "$base/api/jobs" >"$work/codes.txt"
accepted=$(grep -c '^202$' "$work/codes.txt" || true)
until [ "$(curl -sf "$base/api/jobs?status=queued&limit=1000" | jq length)" = 0 ] &&
      [ "$(curl -sf "$base/api/jobs?status=running&limit=1000" | jq length)" = 0 ]; do sleep 0.2; done
curl -sf "$base/api/jobs?limit=1000" | jq '[.[] | select(.id != '"$job"')]' >"$work/jobs.json"
distinct=$(jq '[.[].id] | unique | length' "$work/jobs.json")
succeeded=$(jq '[.[] | select(.status == "succeeded")] | length' "$work/jobs.json")
rerun=$(jq '[.[] | select(.attempt != 1)] | length' "$work/jobs.json")
echo "RESULT burst accepted=$accepted distinct_jobs=$distinct succeeded=$succeeded run_more_than_once=$rerun"
[ "$accepted" = "$BURST" ] && [ "$distinct" = "$BURST" ] && [ "$succeeded" = "$BURST" ] && [ "$rerun" = 0 ]
