#!/usr/bin/env bash
# Schemathesis 4 against a live server: the published contract (/api/openapi.json) checked with
# every check (--checks all), valid and invalid data (--mode all) and every phase (examples,
# coverage, fuzzing, and stateful through the document's links). schemathesis.toml (at the root)
# lists the operations whose rules JSON Schema cannot state and which answer them with 422;
# scripts/schemathesis_hooks.py keeps the checker signed in as an admin whatever its requests do
# to accounts. Installs schemathesis (pinned) into .venv-schemathesis/ when missing; runs
# KINCAL_BIN (default target/release/kincal) on a fresh temporary database with accounts on (an
# admin made by `kincal users add`), and with small job limits so that generated jobs stay cheap
# (a job above --max-job-cost is refused with 422, as the document says). Exits non-zero on any
# failure.
#   scripts/schemathesis.sh                          # under a minute on 2 cores
#   ST_MAX_EXAMPLES=100 ST_SEED=3 scripts/schemathesis.sh   # more examples, another seed
#   ST_KEEP=1 scripts/schemathesis.sh                # keep the server log, database and cassette
set -euo pipefail
cd "$(dirname "$0")/.."

ST_VERSION=4.32.5
VENV=.venv-schemathesis
BIN="${KINCAL_BIN:-target/release/kincal}"
MAX_EXAMPLES="${ST_MAX_EXAMPLES:-60}"

if [ ! -x "$VENV/bin/st" ] || ! "$VENV/bin/st" --version 2>/dev/null | grep -q "$ST_VERSION"; then
  if ! python3 -c 'import venv, ensurepip' 2>/dev/null; then
    echo "schemathesis: installing python3-venv" >&2
    SUDO=""
    [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq python3-venv >/dev/null
  fi
  echo "schemathesis: installing schemathesis $ST_VERSION into $VENV" >&2
  rm -rf "$VENV"
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q --disable-pip-version-check "schemathesis==$ST_VERSION"
fi

tmp="$(mktemp -d)"
pid=""
cleanup() {
  if [ -n "$pid" ]; then kill "$pid" 2>/dev/null || true; wait "$pid" 2>/dev/null || true; fi
  if [ -n "${ST_KEEP:-}" ]; then echo "schemathesis: kept $tmp" >&2; else rm -rf "$tmp"; fi
}
trap cleanup EXIT

db="$tmp/st.db"
admin="st-admin-$RANDOM$RANDOM"
token="$("$BIN" users add "$admin" --role admin --db "$db" | tail -n 1)"
port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')"
# Cheap jobs: at most 2 Gop each (a Stage 1 of many starts is refused with 422), 20 s each,
# one worker, a short queue (429 past it), and small synchronous computations. The checker's
# ignored_auth probe sends every operation without a token on purpose, thousands of 401s from
# one address: the failed-authentication limit (429 past 30 a minute) is off for it.
"$BIN" serve --addr "127.0.0.1:$port" --db "$db" --static-dir static \
  --max-job-cost 2 --max-job-secs 20 --workers 1 --max-queued 20 --max-targets 50 \
  --auth-failures-per-minute 0 \
  --max-rows 2000 --upload-limit 1000000 --json-limit 200000 \
  >"$tmp/server.log" 2>&1 &
pid=$!
python3 - "$port" <<'PY'
import sys, time, urllib.request
for _ in range(300):
    try:
        urllib.request.urlopen(f"http://127.0.0.1:{sys.argv[1]}/healthz", timeout=1)
        break
    except OSError:
        time.sleep(0.1)
else:
    sys.exit("schemathesis: the server did not start")
PY

set +e
ST_ADMIN="$admin" ST_TOKEN="$token" ST_DB="$db" KINCAL_BIN="$BIN" \
  PYTHONPATH="$PWD/scripts" SCHEMATHESIS_HOOKS=schemathesis_hooks \
  "$VENV/bin/st" run "http://127.0.0.1:$port/api/openapi.json" \
  --checks all \
  --phases examples,coverage,fuzzing,stateful \
  --mode all \
  --max-examples "$MAX_EXAMPLES" \
  --seed "${ST_SEED:-15}" \
  --generation-database none \
  --suppress-health-check all \
  --generation-allow-x00 false \
  --request-timeout 30 \
  --workers 1 \
  --report vcr --report-vcr-path "$tmp/cassette.yaml" ${ST_EXTRA:-}
rc=$?
set -e
# What the run did: the statuses of its requests (from the cassette), and what is left (read
# with an admin of its own: the run may have rotated or revoked the first one).
token="$("$BIN" users add "st-report-$RANDOM$RANDOM" --role admin --db "$db" | tail -n 1)"
python3 - "$tmp/cassette.yaml" "$port" "$token" <<'PY' || true
import collections, json, re, sys, urllib.request
codes = collections.Counter(re.findall(r"^\s+code: '?(\d+)", open(sys.argv[1]).read(), re.M))
print("schemathesis: responses by status:", dict(sorted(codes.items())))
for what in ["datasets", "jobs", "robots", "users"]:
    req = urllib.request.Request(f"http://127.0.0.1:{sys.argv[2]}/api/{what}?limit=1000",
                                 headers={"Authorization": f"Bearer {sys.argv[3]}"})
    print(f"schemathesis: {what} left:", len(json.load(urllib.request.urlopen(req))))
PY
if [ "$rc" -ne 0 ]; then
  echo "schemathesis: failures (server log: last lines below)" >&2
  tail -n 20 "$tmp/server.log" >&2
fi
exit "$rc"
