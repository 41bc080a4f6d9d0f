#!/usr/bin/env bash
# What `lppo.mean_action_estimate` costs: `train --algo lppo` with the key on and off, on a native
# continuous toy and on a continuous `gym:` env through the Python bridge, interleaved (on, off,
# on, off, …) so both see the same machine load, each run timed with its child processes (the
# bridge's Python workers) included. Prints per env and setting the median wall and CPU seconds
# over the repetitions and the on/off ratios.
#
#   scripts/mean_action_cost.sh [BINARY] [OUT_DIR] [REPS] [ENV...]
#
# BINARY defaults to target/release/safe-embed, OUT_DIR to a fresh temporary directory, REPS to
# 5, the envs to `lex-boundary-hard` and the held-out speed limit
# `gym:safe_embed.heldout:SpeedLimitHard-v0` (python/safe_embed/heldout.py), whose bridge
# interpreter must have gymnasium: set SAFE_EMBED_PYTHON (e.g. to .venv/bin/python). Each run
# is `train`'s default budget for its env.
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
bin=$(realpath "${1:-$here/target/release/safe-embed}")
out=${2:-$(mktemp -d)}
reps=${3:-5}
export PYTHONPATH="$here/python${PYTHONPATH:+:$PYTHONPATH}"
shift $(($# < 3 ? $# : 3))
envs=("$@")
[ ${#envs[@]} -gt 0 ] || envs=(lex-boundary-hard gym:safe_embed.heldout:SpeedLimitHard-v0)
mkdir -p "$out"
times="$out/times.tsv"
: > "$times"
TIMEFORMAT='%R %U %S'
for rep in $(seq 1 "$reps"); do
  for env in "${envs[@]}"; do
    for key in true false; do
      dir="$out/runs/$(echo "$env" | tr ':/' '__')-$key-$rep"
      rm -rf "$dir"
      t=$( { time "$bin" train --algo lppo --env "$env" --seed 0 --threads 1 --quiet \
               --set lppo.mean_action_estimate=$key --out "$dir" > /dev/null 2>&1; } 2>&1 )
      read -r wall user sys <<< "$t"
      printf '%s\t%s\t%s\t%s\n' "$env" "$key" "$wall" "$(awk -v u="$user" -v s="$sys" 'BEGIN { print u + s }')" >> "$times"
    done
  done
done
echo "# $(date -u '+%Y-%m-%d %H:%M UTC'), load $(cut -d' ' -f1-3 /proc/loadavg), $reps repetitions, $(basename "$bin")"
awk -F'\t' '
  function median(list,    n, a, i, j, t) {
    n = split(list, a, " ")
    for (i = 2; i <= n; i++) { t = a[i]; for (j = i - 1; j >= 1 && a[j] > t; j--) a[j + 1] = a[j]; a[j + 1] = t }
    return n % 2 ? a[(n + 1) / 2] : (a[n / 2] + a[n / 2 + 1]) / 2
  }
  { wall[$1 "\t" $2] = wall[$1 "\t" $2] " " $3; cpu[$1 "\t" $2] = cpu[$1 "\t" $2] " " $4; seen[$1] = 1 }
  END {
    printf "%-42s %10s %10s %10s %10s %8s %8s\n", "env", "wall on", "wall off", "cpu on", "cpu off", "wall ×", "cpu ×"
    for (e in seen) {
      won = median(wall[e "\ttrue"]); woff = median(wall[e "\tfalse"])
      con = median(cpu[e "\ttrue"]); coff = median(cpu[e "\tfalse"])
      printf "%-42s %10.2f %10.2f %10.2f %10.2f %8.3f %8.3f\n", e, won, woff, con, coff, won / woff, con / coff
    }
  }' "$times"
