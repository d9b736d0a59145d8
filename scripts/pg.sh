#!/usr/bin/env bash
# A throwaway PostgreSQL cluster for the tests: its own temporary directory, a free port on
# 127.0.0.1, the superuser role `kincal` with trust auth, fsync off (the data is thrown away;
# PG_FSYNC=on keeps it on, as benches/scale.rs wants for a fair comparison with SQLite).
# The Debian cluster service (pg_ctlcluster, systemd) is not used, so nothing on the machine is
# touched but that directory (and, as root, a system user `kincal-pg`).
#
# Sourced by scripts/test:   . scripts/pg.sh; pg_start; trap pg_stop EXIT
#   pg_start exports KINCAL_TEST_PG=postgres://kincal@127.0.0.1:PORT (no database name: each
#   test creates its own database under that role) and returns non-zero if no cluster started.
#   pg_stop stops the cluster and removes its directory; safe to call twice or after a failed
#   pg_start.
# By hand:
#   eval "$(scripts/pg.sh start)"   # starts one, prints the exports (KINCAL_TEST_PG, KINCAL_PG_DIR)
#   scripts/pg.sh env               # prints them again for the cluster started last
#   scripts/pg.sh stop              # stops that cluster and removes its directory
#
# Server binaries: the highest /usr/lib/postgresql/N/bin that has initdb and pg_ctl (Debian's
# layout; preferred over wrappers elsewhere on PATH so initdb and pg_ctl are one version). When
# there is none, Debian's `postgresql` package is installed with apt-get (sudo when not root).
# initdb and postgres refuse to run as root: as root they run as the system user `kincal-pg`.

PG_RUN_USER=kincal-pg
PG_DIR=""     # the running cluster's directory (data/, log, the socket); empty when none
PG_BIN=""

# The highest-version Debian server bin directory with initdb and pg_ctl, or nothing.
_pg_find_bin() {
  local d best="" bestv=-1 v
  for d in /usr/lib/postgresql/*/bin; do
    if [ ! -x "$d/initdb" ] || [ ! -x "$d/pg_ctl" ]; then continue; fi
    v="${d#/usr/lib/postgresql/}"
    v="${v%/bin}"
    [[ "$v" =~ ^[0-9]+$ ]] || continue
    if [ "$v" -gt "$bestv" ]; then
      best="$d"
      bestv="$v"
    fi
  done
  [ -n "$best" ] && echo "$best"
}

# Runs a command as the cluster's owner: ourselves, or kincal-pg when we are root.
_pg_as() {
  if [ "$(id -u)" -eq 0 ]; then
    runuser -u "$PG_RUN_USER" -- "$@"
  else
    "$@"
  fi
}

# A port nothing listens on now (the kernel's pick; another process could take it before
# postgres binds it, hence pg_start's retries).
_pg_free_port() {
  if command -v python3 >/dev/null; then
    python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
  else
    local p
    for _ in $(seq 1 50); do
      p=$((20000 + RANDOM % 40000))
      # A refused connection means a free port.
      if ! (exec 3<>"/dev/tcp/127.0.0.1/$p") 2>/dev/null; then
        echo "$p"
        return 0
      fi
    done
    return 1
  fi
}

_pg_install() {
  local sudo=""
  if [ "$(id -u)" -ne 0 ]; then
    if ! command -v sudo >/dev/null; then
      echo "pg: PostgreSQL server binaries missing and not root (no sudo to install them)" >&2
      return 1
    fi
    sudo="sudo"
  fi
  echo "pg: installing PostgreSQL (Debian package postgresql)" >&2
  $sudo apt-get update -qq || return 1
  $sudo env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql >/dev/null || return 1
}

pg_start() {
  if [ -n "$PG_DIR" ]; then
    echo "pg: a cluster is already running ($PG_DIR)" >&2
    return 0
  fi
  PG_BIN="$(_pg_find_bin)" || true
  if [ -z "$PG_BIN" ]; then
    _pg_install || { echo "pg: could not install PostgreSQL" >&2; return 1; }
    PG_BIN="$(_pg_find_bin)" || true
    if [ -z "$PG_BIN" ]; then
      echo "pg: no initdb/pg_ctl under /usr/lib/postgresql/*/bin after installing" >&2
      return 1
    fi
  fi
  if [ "$(id -u)" -eq 0 ] && ! id "$PG_RUN_USER" >/dev/null 2>&1; then
    useradd --system --no-create-home --home-dir /nonexistent --shell /usr/sbin/nologin \
      "$PG_RUN_USER" || { echo "pg: could not create user $PG_RUN_USER" >&2; return 1; }
  fi
  # Under /tmp unless TMPDIR says otherwise; a short path, since the socket's path (DIR/.s.PGSQL.PORT)
  # must fit in 107 bytes.
  PG_DIR="$(mktemp -d "${TMPDIR:-/tmp}/kincal-pg.XXXXXX")" || { PG_DIR=""; return 1; }
  if [ "$(id -u)" -eq 0 ]; then
    chown "$PG_RUN_USER" "$PG_DIR"
    # kincal-pg must reach the directory: a TMPDIR under a 0700 home would not let it.
    if ! runuser -u "$PG_RUN_USER" -- test -w "$PG_DIR"; then
      rm -rf "$PG_DIR"
      PG_DIR="$(mktemp -d /tmp/kincal-pg.XXXXXX)" || { PG_DIR=""; return 1; }
      chown "$PG_RUN_USER" "$PG_DIR"
    fi
  fi
  if ! _pg_as "$PG_BIN/initdb" -D "$PG_DIR/data" -U kincal --auth=trust -E UTF8 --locale=C \
    >"$PG_DIR/initdb.log" 2>&1; then
    echo "pg: initdb failed:" >&2
    cat "$PG_DIR/initdb.log" >&2
    pg_stop
    return 1
  fi
  local port="" try
  for try in 1 2 3 4 5; do
    port="$(_pg_free_port)" || { port=""; break; }
    # A fresh log per try (removed, not truncated: as root a file we created would not be
    # writable by kincal-pg).
    rm -f "$PG_DIR/log"
    if _pg_as "$PG_BIN/pg_ctl" -D "$PG_DIR/data" \
      -o "-p $port -k $PG_DIR -c listen_addresses=127.0.0.1 -c fsync=${PG_FSYNC:-off} -c max_connections=300" \
      -l "$PG_DIR/log" -w -t 60 start >/dev/null 2>&1; then
      break
    fi
    echo "pg: start on port $port failed (try $try); log:" >&2
    tail -n 5 "$PG_DIR/log" >&2 2>/dev/null || true
    port=""
  done
  if [ -z "$port" ]; then
    echo "pg: could not start PostgreSQL" >&2
    pg_stop
    return 1
  fi
  export KINCAL_TEST_PG="postgres://kincal@127.0.0.1:$port"
  export KINCAL_PG_DIR="$PG_DIR"
  echo "$KINCAL_TEST_PG" >"$PG_DIR/url"
  local version
  version="$("$PG_BIN/postgres" --version 2>/dev/null | sed 's/^postgres (PostgreSQL) //')"
  echo "pg: PostgreSQL ${version:-?} cluster at 127.0.0.1:$port ($PG_DIR)" >&2
}

pg_stop() {
  local dir="${PG_DIR:-}"
  [ -n "$dir" ] || return 0
  PG_DIR=""
  local bin="${PG_BIN:-$(_pg_find_bin)}"
  if [ -f "$dir/data/postmaster.pid" ] && [ -n "$bin" ]; then
    _pg_as "$bin/pg_ctl" -D "$dir/data" -m fast -w stop >/dev/null 2>&1 \
      || echo "pg: pg_ctl stop failed (log: $dir/log)" >&2
  fi
  rm -rf "$dir"
  if [ "${KINCAL_PG_DIR:-}" = "$dir" ]; then
    unset KINCAL_TEST_PG KINCAL_PG_DIR
  fi
  return 0
}

# Run by hand (not sourced): start|stop|env. The cluster started last is remembered in a file per
# user, since each command is its own process.
if [ "${BASH_SOURCE[0]}" = "$0" ]; then
  set -euo pipefail
  state="${TMPDIR:-/tmp}/kincal-pg-$(id -u).dir"
  case "${1:-}" in
    start)
      if [ -f "$state" ] && [ -f "$(cat "$state")/data/postmaster.pid" ]; then
        echo "pg: a cluster is already running ($(cat "$state")); scripts/pg.sh stop first" >&2
        exit 1
      fi
      pg_start
      echo "$PG_DIR" >"$state"
      echo "export KINCAL_TEST_PG=$KINCAL_TEST_PG KINCAL_PG_DIR=$PG_DIR"
      ;;
    env)
      dir="$(cat "$state" 2>/dev/null || true)"
      if [ -z "$dir" ] || [ ! -f "$dir/url" ]; then
        echo "pg: no cluster started by scripts/pg.sh start" >&2
        exit 1
      fi
      echo "export KINCAL_TEST_PG=$(cat "$dir/url") KINCAL_PG_DIR=$dir"
      ;;
    stop)
      dir="$(cat "$state" 2>/dev/null || true)"
      if [ -n "$dir" ]; then
        PG_DIR="$dir"
        pg_stop
      fi
      rm -f "$state"
      ;;
    *)
      echo "usage: scripts/pg.sh start|stop|env   (or source it and call pg_start / pg_stop)" >&2
      exit 2
      ;;
  esac
fi
