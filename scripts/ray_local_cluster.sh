#!/usr/bin/env bash
# A Ray cluster of two nodes on this machine, for tests and measurements (docs/cluster.md).
#
#   scripts/ray_local_cluster.sh start ROOT PORT   # head + a second node, 1 CPU each
#   scripts/ray_local_cluster.sh stop ROOT         # ends every process of that cluster
#
# `ray` must be on PATH. The head is at 127.0.0.2:PORT and the second node at 127.0.0.3, both
# loopback addresses (Ray replaces 127.0.0.1 and localhost by the machine's outward address,
# other loopback addresses it keeps), so no traffic leaves the machine. Each node has its own
# temporary directory under ROOT (ROOT/head, ROOT/node2), and `stop` ends only the processes
# of this cluster — those naming ROOT and the children of its raylets — where `ray stop`
# would end every Ray process on the machine. PORT..PORT+99 are used.
set -euo pipefail
cmd=${1:?start or stop}
root=${2:?the cluster directory}

pids_of_cluster() {
  local raylets pid
  raylets=$(pgrep -f "raylet_socket_name=$root/" || true)
  {
    pgrep -f -- "$root/" || true
    for pid in $raylets; do
      pgrep -P "$pid" || true
    done
  } | sort -u | grep -v "^$$\$" || true
}

case "$cmd" in
  start)
    port=${3:?the head port}
    mkdir -p "$root/head" "$root/node2"
    export RAY_USAGE_STATS_ENABLED=0
    # Less of Ray's own work on cores the jobs need (docs/cluster.md, "Ray's own CPU"): no
    # metrics, no task events (both feed the dashboard, which is off), and no log monitor (the
    # driver does not print the workers' logs). A variable set by the caller wins.
    export RAY_enable_metrics_collection=${RAY_enable_metrics_collection:-0}
    export RAY_enable_task_events=${RAY_enable_task_events:-0}
    # Since Ray 2.59 a cluster needs a token (kept in ~/.ray/auth_token; made once).
    ray get-auth-token --generate >/dev/null
    common=(--num-cpus 1 --disable-usage-stats --include-log-monitor false)
    ray start --head --node-ip-address 127.0.0.2 --port "$port" --temp-dir "$root/head" \
      --node-manager-port $((port + 1)) --object-manager-port $((port + 2)) \
      --dashboard-port $((port + 3)) --dashboard-agent-listen-port $((port + 4)) \
      --dashboard-agent-grpc-port $((port + 5)) --runtime-env-agent-port $((port + 6)) \
      --metrics-export-port $((port + 7)) --include-dashboard false \
      --min-worker-port $((port + 20)) --max-worker-port $((port + 59)) \
      "${common[@]}" >"$root/head.log" 2>&1 || { cat "$root/head.log"; exit 1; }
    ray start --address "127.0.0.2:$port" --node-ip-address 127.0.0.3 --temp-dir "$root/node2" \
      --node-manager-port $((port + 11)) --object-manager-port $((port + 12)) \
      --dashboard-agent-listen-port $((port + 14)) --dashboard-agent-grpc-port $((port + 15)) \
      --runtime-env-agent-port $((port + 16)) --metrics-export-port $((port + 17)) \
      --min-worker-port $((port + 60)) --max-worker-port $((port + 99)) \
      "${common[@]}" >"$root/node2.log" 2>&1 || { cat "$root/node2.log"; exit 1; }
    echo "127.0.0.2:$port"
    ;;
  stop)
    pids=$(pids_of_cluster)
    [ -z "$pids" ] && exit 0
    kill -TERM $pids 2>/dev/null || true
    for _ in $(seq 50); do
      pids=$(pids_of_cluster)
      [ -z "$pids" ] && exit 0
      sleep 0.1
    done
    kill -KILL $pids 2>/dev/null || true
    ;;
  *)
    echo "usage: $0 start ROOT PORT | stop ROOT" >&2
    exit 2
    ;;
esac
