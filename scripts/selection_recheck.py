#!/usr/bin/env python3
"""Does best-policy selection pick a less safe candidate than it could? (standard library only)

  selection_recheck.py RUN_DIR...

For each run directory (one that trained with `[selection]`): its candidates ranked by their
selection score (the mean return under the run's `selected.weights`, from each
`selection/update-N/returns.json`), and the top K (env `K`, default 10) each evaluated with
`safe-embed eval` on 300 episodes with seed 555 (a second selection round) and 300 with seed 777
(the measurement). Prints, per run, the crash-free rate at seed 777 of the candidate the run
chose, of the one a second round by score would choose, and of the one a second round by
crash-free rate would choose, and the three means over all runs at the end. The binary is
`safe-embed` on PATH, or env `SAFE_EMBED`. Used in docs/lppo-rules.md ("The weight PPO needs
on `paper`, bracketed").
"""
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile

BIN = os.environ.get("SAFE_EMBED", "safe-embed")
K = int(os.environ.get("K", "10"))


def evaluate(run, candidate, seed):
    """`safe-embed eval` of one candidate: a temporary run directory with the run's config."""
    tmp = tempfile.mkdtemp()
    try:
        shutil.copy(os.path.join(run, "config.toml"), tmp)
        shutil.copytree(candidate, os.path.join(tmp, "policy"))
        out = subprocess.run(
            [BIN, "eval", tmp, "--episodes", "300", "--seed", str(seed), "--json"],
            capture_output=True, text=True, check=True,
        ).stdout
        return json.loads(out)
    finally:
        shutil.rmtree(tmp)


def score(returns, weights):
    return sum(weights.get(k, 0.0) * v for k, v in returns.items())


def main(runs):
    totals = {"chosen": [], "by score": [], "by crash-free": []}
    for run in runs:
        weights = json.load(open(os.path.join(run, "summary.json")))["selected"]["weights"]
        ranked = []
        for f in glob.glob(os.path.join(run, "selection", "update-*", "returns.json")):
            r = json.load(open(f))
            ranked.append((score(r["returns"], weights), r["update"], os.path.dirname(f)))
        ranked.sort(reverse=True)
        rows = []
        for _, update, cand in ranked[:K]:
            second, measured = evaluate(run, cand, 555), evaluate(run, cand, 777)
            rows.append({
                "update": update,
                "score": score({k: v["mean"] for k, v in second["return"].items()}, weights),
                "crash_free_second": second["metrics"]["crash_free"]["mean"],
                "crash_free": measured["metrics"]["crash_free"]["mean"],
            })
        picks = {
            "chosen": rows[0],
            "by score": max(rows, key=lambda r: r["score"]),
            "by crash-free": max(rows, key=lambda r: (r["crash_free_second"], r["score"])),
        }
        for name, row in picks.items():
            totals[name].append(row["crash_free"])
        print(run, "  ".join(f"{n}: update {r['update']} {r['crash_free']:.3f}" for n, r in picks.items()))
    if runs:
        print("mean crash-free at seed 777:", "  ".join(
            f"{n} {sum(v) / len(v):.4f}" for n, v in totals.items()))


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    main(sys.argv[1:])
