#!/usr/bin/env bash
# Load benchmark on loopback against a release build (needs wrk, curl, jq, python3; installs
# nginx from Debian and oha from crates.io when they are missing).
#
#  1. GET /api/jobs/{id} while a Stage 1 job runs, ROUNDS windows of each kind:
#       wrk -t1 -cC        closed loop; wrk corrects its percentiles for coordinated omission
#       oha -cC            closed loop, each request's own latency (oha's default)
#       oha -q RATE        open loop at RATE (5,000) requests/s, each request's own latency
#       oha -q RATE --latency-correction   the same, timed from when each request was due
#     Every window is paired with the same run against the peer, nginx serving the very same
#     response bytes from a file, and runs beside scripts/pause_probe.py, which measures how much
#     of the window the machine itself was stalled. A corrected percentile counts a stall of the
#     whole machine for every request due during it, so where the machine stalls, the peer's
#     corrected p99 is the floor no server can beat.
#  2. A burst of BURST concurrent job submissions: all distinct, none lost, none run twice.
#
# Lines starting with RESULT are the figures; the script fails if the burst check fails.
set -euo pipefail
cd "$(dirname "$0")/.."
DURATION=${DURATION:-10s}
CONNS=${CONNS:-"8 32"}
RATE=${RATE:-5000}
ROUNDS=${ROUNDS:-3}
BURST=${BURST:-200}
PORT=${PORT:-18181}
PEER_PORT=${PEER_PORT:-18182}
work=$(mktemp -d)
server= peer=
trap 'kill $server $peer 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$work"' EXIT

PATH=$PATH:/usr/sbin:$HOME/.cargo/bin
if ! command -v nginx >/dev/null; then
    echo "installing nginx (the peer)"
    sudo_=; [ "$(id -u)" = 0 ] || sudo_=sudo
    $sudo_ apt-get install -y -qq nginx-light >/dev/null 2>&1 || $sudo_ apt-get install -y -qq nginx >/dev/null
fi
if ! command -v oha >/dev/null; then
    echo "installing oha (cargo install, a few minutes)"
    cargo install --quiet --locked oha
fi

cargo build --release --quiet --bin kincal
bin=target/release/kincal
"$bin" serve --addr "127.0.0.1:$PORT" --db "$work/load.db" --max-queued 10000 \
    >"$work/server.out" 2>"$work/server.log" &
server=$!
base="http://127.0.0.1:$PORT"
for _ in $(seq 100); do curl -sf "$base/healthz" >/dev/null && break; sleep 0.1; done

upload() { curl -sf -H 'content-type: text/csv' --data-binary @"$1" "$base/api/datasets" | jq .id; }
# A large 1D dataset keeps Stage 1 (1000 starts) busy; a small 3D one for the burst.
"$bin" simulate --robot HP20D --kind 1d --points 2000 --validation-points 0 --out "$work/big" >/dev/null
"$bin" simulate --robot HP20D --kind 3d --points 60 --validation-points 0 --out "$work/small" >/dev/null
big=$(upload "$work/big/calibration.csv")
ds=$(upload "$work/small/calibration.csv")

status() { curl -sf "$base/api/jobs/$1" | jq -r .status; }
submit_stage1() {
    curl -sf -H 'content-type: application/json' \
        -d "{\"dataset_id\":$big,\"robot\":\"HP20D\",\"model\":\"dh-\",\"stage\":\"assess\",\"starts\":1000}" \
        "$base/api/jobs" | jq .id
}
# Every kincal window runs while a Stage 1 job runs: a new one is started if the last has ended.
job=
ensure_stage1() {
    if [ -z "$job" ] || [ "$(status "$job")" != running ]; then
        job=$(submit_stage1)
        until [ "$(status "$job")" = running ]; do sleep 0.1; done
    fi
}
ensure_stage1

# The peer serves the bytes kincal answers with, from a file, on one worker like kincal's box.
mkdir -p "$work/www"
chmod 755 "$work" "$work/www"  # nginx workers run as nobody
curl -sf "$base/api/jobs/$job" >"$work/www/job.json"
cat >"$work/nginx.conf" <<EOF
worker_processes 1;
daemon off;
pid $work/nginx.pid;
error_log $work/nginx.log;
events { worker_connections 1024; }
http {
    access_log off;
    types { application/json json; }
    server { listen 127.0.0.1:$PEER_PORT; root $work/www; }
}
EOF
nginx -c "$work/nginx.conf" &
peer=$!
for _ in $(seq 100); do curl -sf "http://127.0.0.1:$PEER_PORT/job.json" >/dev/null && break; sleep 0.1; done

# wrk prints "412.00us", "3.25ms" or "1.02s"; this gives milliseconds.
to_ms() { awk -v v="$1" 'BEGIN { u = v; sub(/[0-9.]+/, "", u); n = v + 0;
    printf "%.2f", (u == "us") ? n / 1000 : (u == "s") ? n * 1000 : n }'; }
# One window of one load tool against one URL, beside the stall probe. Prints
# "requests_per_s=.. p50_ms=.. p99_ms=.. stalls=.. lost_pct=.. beyond10_pct=.. max_ms=..".
window() {
    local tool=$1 url=$2 c=$3 secs=${DURATION%s} rps p50 p99
    python3 scripts/pause_probe.py "$secs" >"$work/probe.txt" &
    local probe=$!
    case $tool in
        wrk)
            wrk -t1 -c"$c" -d"$DURATION" --latency "$url" >"$work/out.txt"
            rps=$(awk '/Requests\/sec/ {printf "%d", $2}' "$work/out.txt")
            p50=$(to_ms "$(awk '$1 == "50%" {print $2}' "$work/out.txt")")
            p99=$(to_ms "$(awk '$1 == "99%" {print $2}' "$work/out.txt")")
            ;;
        oha*)
            local extra=()
            case $tool in
                oha-rate) extra=(-q "$RATE") ;;
                oha-rate-corrected) extra=(-q "$RATE" --latency-correction) ;;
            esac
            oha --no-tui --output-format json -c "$c" -z "$DURATION" "${extra[@]}" "$url" >"$work/out.txt"
            read -r rps p50 p99 < <(jq -r '[(.summary.requestsPerSec | floor),
                (.latencyPercentiles.p50 * 100000 | round / 100),
                (.latencyPercentiles.p99 * 100000 | round / 100)] | @tsv' "$work/out.txt")
            ;;
    esac
    wait $probe
    echo "requests_per_s=$rps p50_ms=$p50 p99_ms=$p99 $(cat "$work/probe.txt")"
}

: >"$work/windows.txt"
runs=()
for c in $CONNS; do runs+=("wrk:$c" "oha:$c"); done
runs+=("oha-rate:32" "oha-rate-corrected:32")
for round in $(seq "$ROUNDS"); do
    for run in "${runs[@]}"; do
        tool=${run%%:*} c=${run##*:}
        ensure_stage1
        k=$(window "$tool" "$base/api/jobs/$job" "$c")
        after=$(status "$job")
        n=$(window "$tool" "http://127.0.0.1:$PEER_PORT/job.json" "$c")
        echo "RESULT window round=$round $tool connections=$c kincal: $k stage1_after=$after"
        echo "RESULT window round=$round $tool connections=$c nginx:  $n"
        echo "$tool:$c kincal $k" >>"$work/windows.txt"
        echo "$tool:$c nginx $n" >>"$work/windows.txt"
    done
done
curl -s -X POST "$base/api/jobs/$job/cancel" >/dev/null || true

# Medians over the rounds. A kincal window is on target when it held RATE requests/s (to 0.2%,
# as an open-loop run delivers) with a p99 under 10 ms.
python3 - "$work/windows.txt" "$RATE" <<'EOF'
import statistics, sys
rows = [l.split() for l in open(sys.argv[1])]
rate = float(sys.argv[2])
def val(fields, key):
    return float(next(f.split("=")[1] for f in fields if f.startswith(key + "=")))
for run in dict.fromkeys(r[0] for r in rows):
    k = [r[2:] for r in rows if r[0] == run and r[1] == "kincal"]
    n = [r[2:] for r in rows if r[0] == run and r[1] == "nginx"]
    med = lambda xs, key: statistics.median(val(x, key) for x in xs)
    ok = sum(val(x, "requests_per_s") >= 0.998 * rate and val(x, "p99_ms") < 10 for x in k)
    peer_ok = sum(val(x, "p99_ms") < 10 for x in n)
    tool, c = run.split(":")
    print(f"RESULT summary {tool} connections={c} windows={len(k)} "
          f"kincal_rps={med(k, 'requests_per_s'):.0f} nginx_rps={med(n, 'requests_per_s'):.0f} "
          f"kincal_p99_ms={med(k, 'p99_ms'):.2f} nginx_p99_ms={med(n, 'p99_ms'):.2f} "
          f"p99_ratio={med(k, 'p99_ms') / max(med(n, 'p99_ms'), 0.01):.2f} "
          f"machine_stalled_pct={med(k + n, 'lost_pct'):.2f} "
          f"kincal_on_target={ok}/{len(k)} nginx_p99_under_10ms={peer_ok}/{len(n)}")
EOF

echo "== burst: $BURST concurrent submissions"
body="{\"dataset_id\":$ds,\"robot\":\"HP20D\",\"model\":\"dh-\"}"
seq "$BURST" | xargs -P "$BURST" -I{} curl -s -o /dev/null -w '%{http_code}\n' \
    -H 'content-type: application/json' -d "$body" "$base/api/jobs" >"$work/codes.txt"
accepted=$(grep -c '^202$' "$work/codes.txt" || true)
until [ "$(curl -sf "$base/api/jobs?status=queued&limit=1000" | jq length)" = 0 ] &&
      [ "$(curl -sf "$base/api/jobs?status=running&limit=1000" | jq length)" = 0 ]; do sleep 0.2; done
curl -sf "$base/api/jobs?limit=1000" |
    jq '[.[] | select(.request.stage != "assess")]' >"$work/jobs.json"
distinct=$(jq '[.[].id] | unique | length' "$work/jobs.json")
succeeded=$(jq '[.[] | select(.status == "succeeded")] | length' "$work/jobs.json")
rerun=$(jq '[.[] | select(.attempt != 1)] | length' "$work/jobs.json")
echo "RESULT burst accepted=$accepted distinct_jobs=$distinct succeeded=$succeeded run_more_than_once=$rerun"
[ "$accepted" = "$BURST" ] && [ "$distinct" = "$BURST" ] && [ "$succeeded" = "$BURST" ] && [ "$rerun" = 0 ]
