#!/usr/bin/env bash
# An experiment locally and on a Ray cluster, one after the other: wall times, CPU times, the
# ratio, and whether the two experiment directories agree (docs/cluster.md, "Ray against local").
#
#   scripts/ray_vs_local.sh [CONFIG [WORKDIR [ROUNDS]]]
#
# CONFIG   an `embed` config, a preset name or a file (default: quick)
# WORKDIR  where the runs go (default: a new directory under /tmp); it must not hold them yet
# ROUNDS   local-then-Ray pairs to run, interleaved (default 1)
#
# Environment: SAFE_EMBED_RAY_PYTHON (a Python with ray; default python3) and `ray` on PATH.
# SAFE_EMBED_RAY_ADDRESS: an existing cluster to use (its processes are not counted unless
# RAY_CLUSTER_ROOT names the directory its nodes' temp dirs are under); without it a two-node
# cluster (scripts/ray_local_cluster.sh, 1 CPU per node) is started and stopped at the end.
# SAFE_EMBED_BIN: the binary (default target/release/safe-embed). Ray runs with
# `--ray-shared-dir yes` (the nodes share this machine's file system).
#
# CPU time: locally the binary's and its children's (user + sys); on Ray the binary's (with
# the Ray driver, its child) plus what the cluster's processes used meanwhile, split into the
# jobs and Ray's own. The load average is printed before and after each run: on a busy
# machine the wall times say little, the CPU times more. Last, for each run, the share of the
# cores' time with fewer stage runs training than cores (the schedule; NAME.timeline.txt
# lists them).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(dirname "$here")
config=${1:-quick}
work=${2:-$(mktemp -d /tmp/ray-vs-local.XXXXXX)}
rounds=${3:-1}
bin=${SAFE_EMBED_BIN:-$repo/target/release/safe-embed}
python=${SAFE_EMBED_RAY_PYTHON:-python3}
helper=$here/ray_vs_local.py
[ -x "$bin" ] || { echo "no binary at $bin (cargo build --release, or set SAFE_EMBED_BIN)" >&2; exit 2; }
case "$config" in
  */* | *.toml) config=$(cd "$(dirname "$config")" && pwd)/$(basename "$config") ;;
esac
mkdir -p "$work"
cd "$work"
export SAFE_EMBED_RAY_PYTHON=$python

if [ -n "${SAFE_EMBED_RAY_ADDRESS:-}" ]; then
  address=$SAFE_EMBED_RAY_ADDRESS
  root=${RAY_CLUSTER_ROOT:-}
else
  root=$work/cluster
  port=${RAY_VS_LOCAL_PORT:-26600}
  trap '"$here/ray_local_cluster.sh" stop "$root"' EXIT
  address=$("$here/ray_local_cluster.sh" start "$root" "$port")
  sleep 5 # let the nodes settle before counting
fi
echo "config $config; cluster $address; runs in $work; $(nproc) cores"

# run NAME ARGS...: runs the binary, prints `wall cpu` (seconds) on fd 3.
run() {
  local name=$1
  shift
  local watcher=""
  if [ -n "$root" ] && [[ "$name" == ray* ]]; then
    "$python" "$helper" watch "$root" "$name.cpu.json" &
    watcher=$!
    sleep 1
  fi
  echo "$name: start $(date -u +%H:%M:%S) UTC, load $(cut -d' ' -f1-3 /proc/loadavg)" >&2
  /usr/bin/time -f "%e %U %S" -o "$name.time" "$bin" embed --config "$config" --out "$name" --quiet "$@" \
    >"$name.out" 2>"$name.err" || { echo "$name failed:" >&2; tail -20 "$name.err" >&2; exit 1; }
  if [ -n "$watcher" ]; then
    kill -TERM "$watcher"
    wait "$watcher" || true
  fi
  echo "$name: end   $(date -u +%H:%M:%S) UTC, load $(cut -d' ' -f1-3 /proc/loadavg)" >&2
}

ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", a / b }'; }

status=0
for k in $(seq "$rounds"); do
  run "local-$k"
  run "ray-$k" --executor ray --ray-address "$address" --ray-shared-dir yes
  read -r lw lu ls <"local-$k.time"
  read -r rw ru rs <"ray-$k.time"
  lcpu=$(awk -v u="$lu" -v s="$ls" 'BEGIN { print u + s }')
  rbin=$(awk -v u="$ru" -v s="$rs" 'BEGIN { print u + s }')
  jobs=0 rayown=0
  if [ -f "ray-$k.cpu.json" ]; then
    "$python" "$helper" cpu "ray-$k.cpu.json" | tee "ray-$k.cpu.txt" | grep -v '^TOTAL' >&2
    read -r _ jobs rayown < <(grep '^TOTAL' "ray-$k.cpu.txt")
  fi
  rcpu=$(awk -v a="$rbin" -v b="$jobs" -v c="$rayown" 'BEGIN { print a + b + c }')
  echo "round $k: wall local ${lw} s, Ray ${rw} s: Ray/local $(ratio "$rw" "$lw")"
  if [ -f "ray-$k.cpu.json" ]; then
    echo "round $k: CPU local ${lcpu} s, Ray ${rcpu} s (jobs ${jobs}, Ray's processes ${rayown}, binary + driver ${rbin}): Ray/local $(ratio "$rcpu" "$lcpu")"
  else
    echo "round $k: CPU local ${lcpu} s, Ray binary + driver ${rbin} s (the cluster's processes not counted: set RAY_CLUSTER_ROOT)"
  fi
  # The schedule: when each stage run trained, and the cores' time left idle meanwhile.
  for name in "local-$k" "ray-$k"; do
    "$python" "$helper" timeline "$name" "$(nproc)" >"$name.timeline.txt"
    grep '^IDLE' "$name.timeline.txt"
  done
  "$python" "$helper" compare "local-$k" "ray-$k" || status=1
done
exit $status
