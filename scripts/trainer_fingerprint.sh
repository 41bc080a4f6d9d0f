#!/usr/bin/env bash
# Fingerprints what training writes, for checking that a refactor of the trainer changed no
# behaviour: short runs covering the trainer's code paths, each reduced to sha256 sums of
#   * progress.csv without its wall-clock `time/…` columns (they come last),
#   * every file of the final checkpoint (trainer.json without `wall_s`) and of policy/,
#   * summary.json without its wall-clock fields (`steps_per_s`, `wall_s`, `eval_wall_s`) and
#     `config_hash` (it covers `run.out`).
# Two binaries agree when their fingerprint files are identical:
#
#   scripts/trainer_fingerprint.sh OLD_BINARY /tmp/fp-old > old.txt
#   scripts/trainer_fingerprint.sh NEW_BINARY /tmp/fp-new > new.txt
#   diff old.txt new.txt
#
# The warm-up cases use the `[warmup]` spelling (`warmup.hold`, `warmup.ramp`); for a binary from
# before it, spell them `weight_warmup.*` (PPO) and `lppo.warmup_*` (LPPO).
#
# The `interrupt` case sends Ctrl-C (SIGINT) after a moment and then resumes the run; where it
# stops depends on timing, but its finished progress.csv must equal the uninterrupted run's
# (`resume-straight`), and does not depend on where the interrupt landed.
set -euo pipefail
bin=$(realpath "$1")
out=$2
rm -rf "$out"
mkdir -p "$out"

strip_time_columns() {
  awk -F, 'NR == 1 { k = 0; for (i = 1; i <= NF; i++) if ($i !~ /^time\//) k = i }
           { line = $1; for (i = 2; i <= k; i++) line = line "," $i; print line }' "$1"
}

fingerprint() { # name run_dir
  local name=$1 dir=$2
  echo "$name progress.csv $(strip_time_columns "$dir/progress.csv" | sha256sum | cut -c1-16) rows=$(($(wc -l < "$dir/progress.csv") - 1))"
  local ckpt="$dir/checkpoints/$(cat "$dir/checkpoints/latest")"
  for f in "$ckpt"/* "$dir"/policy/*; do
    local h
    case $f in
      *trainer.json) h=$(jq -S 'del(.wall_s)' "$f" | sha256sum | cut -c1-16) ;;
      *) h=$(sha256sum < "$f" | cut -c1-16) ;;
    esac
    echo "$name ${f#"$dir/"} $h" | sed 's#checkpoints/update-[0-9]*#checkpoint#'
  done
  echo "$name summary.json $(jq -S 'del(.steps_per_s, .wall_s, .eval_wall_s, .config_hash)' "$dir/summary.json" | sha256sum | cut -c1-16)"
}

train() { # name args…
  local name=$1
  shift
  nice -n 10 "$bin" train --seed 3 --threads 1 --quiet --out "$out/$name" "$@" > "$out/$name.log" 2>&1
  fingerprint "$name" "$(ls -d "$out/$name"/*/*)"
}

train ppo-target1d --algo ppo --env target1d --steps 60000
train ppo-pendulum --algo ppo --env pendulum --steps 60000
train ppo-corridor-weights --algo ppo --env lex-corridor-hard --steps 60000 --weights safety=5,task=1
train ppo-drive --algo ppo --env drive:turns --steps 50000 --weights safety=5.7,task=1
train lppo-corridor --algo lppo --env lex-corridor-hard --steps 80000
train lppo-lane --algo lppo --env lex3-lane --steps 80000
train lppo-drive --algo lppo --env drive:turns --steps 50000
train lppo-signal-loss --algo lppo --env lex-corridor-hard --steps 60000 --set lppo.signal=loss
train lppo-signal-return --algo lppo --env lex-corridor-hard --steps 60000 --set lppo.signal=return
train lppo-signal-frontier --algo lppo --env lex3-lane --steps 60000 --set lppo.signal=frontier
train lppo-signal-alignment --algo lppo --env lex3-lane --steps 60000 --set lppo.signal=alignment
train lppo-combine-surrogate --algo lppo --env lex-corridor-hard --steps 60000 --set lppo.combine=surrogate
train lppo-frontier-restart --algo lppo --env lex-corridor-hard --steps 80000 --set lppo.signal=frontier --set lppo.restart=true --set lppo.explore_frac=0.3
train lppo-order --algo lppo --env lex3-lane --steps 60000 --set 'lppo.order=["task","soft","hard"]'
train lppo-separate-critics --algo lppo --env lex3-lane --steps 60000 --set ppo.separate_critics=true
train ppo-noise-repeat --algo ppo --env pendulum --steps 60000 --set ppo.noise_repeat=4
train ppo-clip-vf-target-kl --algo ppo --env pendulum --steps 60000 --set ppo.clip_range_vf=0.2 --set ppo.target_kl=0.01
train ppo-weight-warmup --algo ppo --env lex-corridor-hard --steps 60000 --weights safety=5,task=1 --set warmup.hold=0.2 --set warmup.ramp=0.3
train lppo-warmup --algo lppo --env lex-corridor-hard --steps 60000 --set warmup.hold=0.2 --set warmup.ramp=0.3
train lppo-anneal --algo lppo --env drive:turns --steps 50000 --set ppo.lr_schedule=linear --set ppo.ent_coef_final=0.0 --set ppo.center_advantage=true

# Ctrl-C, then --resume: the finished run must equal an uninterrupted one.
train resume-straight --algo lppo --env drive:turns --steps 100000 --set run.checkpoint_every=5
mkdir -p "$out/interrupt"
nice -n 10 "$bin" train --seed 3 --threads 1 --quiet --out "$out/interrupt" --algo lppo --env drive:turns \
  --steps 100000 --set run.checkpoint_every=5 > "$out/interrupt.log" 2>&1 &
pid=$!
sleep 2
kill -INT "$pid"
status=0
wait "$pid" || status=$?
dir=$(ls -d "$out/interrupt"/*/*)
echo "# interrupt: status $status after $(($(wc -l < "$dir/progress.csv") - 1)) rows" >&2
nice -n 10 "$bin" train --resume "$dir" --threads 1 --quiet >> "$out/interrupt.log" 2>&1
fingerprint interrupt "$dir" | sed 's/^interrupt /resume-straight /;s/$/ (interrupted+resumed)/'
