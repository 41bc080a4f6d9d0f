#!/usr/bin/env bash
# The MetaDrive parity table for both tracks (see crates/drive/src/parity.rs): the scripted
# driver's first 200 steps and 50 random actions from the spawn, replayed in the native
# simulator and in MetaDrive 0.4.3. Needs SAFE_EMBED_PYTHON (a venv with
# metadrive-simulator==0.4.3). Extra arguments replace the action sources, e.g.
# `scripts/parity.sh trajectory.jsonl` for a policy's actions recorded with
# `safe-embed eval RUN --env drive:turns --trajectories trajectory.jsonl`.
set -euo pipefail
cd "$(dirname "$0")/.."
: "${SAFE_EMBED_PYTHON:?set SAFE_EMBED_PYTHON to a Python with metadrive-simulator==0.4.3}"
cargo build --release --quiet -p se-drive --example parity
sources=("$@")
for track in turns turns-wide; do
  if [ ${#sources[@]} -eq 0 ]; then
    target/release/examples/parity "$track" scripted 200 50
    echo
    target/release/examples/parity "$track" random 50 25
  else
    for s in "${sources[@]}"; do target/release/examples/parity "$track" "$s" 1100 100; done
  fi
  echo
done
