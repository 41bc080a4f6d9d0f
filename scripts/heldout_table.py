#!/usr/bin/env python3
"""The held-out problems' table: safe-embed as a new user measures it.

For each problem of ``python/safe_embed/heldout.py`` (six Gymnasium envs with closed-form answers,
written apart from the Rust toys and never tuned on), each seed and each setting, this trains
``safe-embed train --algo lppo`` through the ``gym:`` bridge, reads the designed weight and the
threshold estimate from the run's ``summary.json``, evaluates the policy on 10 mean-action
episodes (``safe-embed eval --deterministic``), and with ``--ppo`` also trains PPO at three times
``w*`` for the same budget as the reference for the policy, and with ``--pi-s`` PPO at the
weight LPPO designed (Safety Embedding's π_s, the product). It prints one line per run and a
table per setting in Markdown, against the targets of docs/lppo-rules.md: ``ŵ`` within ±15 % of
the discounted ``w*`` where the weight is not floored, ``w* < w <= 3 max(w*, floor)``, and the
policy at the optimum.

    SAFE_EMBED_PYTHON=.venv/bin/python scripts/heldout_table.py --bin target/release/safe-embed \\
        --out /tmp/heldout [--seeds 0-4] [--settings default,lr-1e-3,mean-action,mean-estimate,mean-estimate-m1] [--ppo] [--pi-s] [--envs A,B]

"At the optimum" with mean actions: safety within 2 % of the task-greedy behaviour's safety loss
and task within 10 % of the gap between the optimum and the greedy behaviour (for ``Detour``:
the 12-step route exactly). Runs already in ``--out`` are reused.
"""

import argparse
import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "python"))

from safe_embed import heldout  # noqa: E402

# `train`'s defaults for a `gym:` env are already a new user's PPO settings (learning rate
# 3e-4, 256 steps per rollout and minibatch): "default" is what the user ran.
SETTINGS = {
    "default": [],
    "lr-1e-3": ["--set", "ppo.learning_rate=0.001"],
    # The rule measured on one env acting on the policy's mean (experimental).
    "mean-action": ["--set", "lppo.mean_action_envs=1"],
    # The weight twice the interval's upper end instead of 1.5 times it.
    "margin-1": ["--set", "lppo.settle_margin=1.0"],
    # The rule's rate read off an env beside the rollout acting on the mean (the default since
    # `lppo.mean_action_estimate`; spelled out so the setting says what it measures), and the
    # same with the final weight 2·ŵ_hi instead of 1.5·ŵ_hi.
    "mean-estimate": ["--set", "lppo.mean_action_estimate=true"],
    "mean-estimate-m1": ["--set", "lppo.mean_action_estimate=true", "--set", "lppo.settle_margin=1.0"],
}
FLOOR = 2.0


def at_optimum(env_id, safety, task):
    opt_safety, opt_task = heldout.answers()[env_id]["optimum"]
    g_safety, g_task = heldout.greedy(env_id)
    return (safety >= opt_safety - 0.02 * abs(g_safety - opt_safety)
            and task >= opt_task - 0.1 * abs(g_task - opt_task))


def run(cmd):
    out = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if out.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{out.stderr[-2000:]}")
    return out.stdout


def run_dir(root):
    """The one run directory under ``root`` (``train --out root`` makes ``NAME/seed-S-…``)."""
    for dirpath, _, files in os.walk(root):
        if "summary.json" in files:
            return dirpath
    return None


def train(args, env_id, seed, setting, algo, weight=None):
    tag = f"{algo}" if weight is None else f"{algo}-w{weight:.4f}"
    root = os.path.join(args.out, setting, env_id, tag, f"seed-{seed}")
    if run_dir(root) is None:
        cmd = [args.bin, "train", "--algo", algo, "--env", f"gym:safe_embed.heldout:{env_id}",
               "--steps", str(args.steps), "--seed", str(seed), "--out", root, "--quiet"]
        if weight is not None:
            cmd += ["--weights", f"safety={weight},task=1"]
        run(cmd + SETTINGS[setting])
    directory = run_dir(root)
    with open(os.path.join(directory, "summary.json")) as f:
        summary = json.load(f)
    ev = json.loads(run([args.bin, "eval", directory, "--episodes", "10", "--deterministic",
                         "--json"]))
    ret = ev["return"]
    return summary, ret["safety"]["mean"], ret["task"]["mean"]


def seeds(text):
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--bin", default="target/release/safe-embed")
    p.add_argument("--out", required=True)
    p.add_argument("--seeds", default="0-4")
    p.add_argument("--steps", type=int, default=300_000)
    p.add_argument("--settings", default="default")
    p.add_argument("--envs", default=",".join(heldout.SPECS))
    p.add_argument("--ppo", action="store_true", help="also PPO at 3 w* (the policy's reference)")
    p.add_argument("--pi-s", action="store_true", help="also PPO at LPPO's designed weight (π_s)")
    args = p.parse_args()
    os.environ.setdefault("PYTHONPATH", os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                     "..", "python"))
    answers = heldout.answers()
    for setting in args.settings.split(","):
        rows = []
        for env_id in args.envs.split(","):
            w_star = answers[env_id]["w_star_discounted"]
            cells = {"optimal": 0, "ppo": 0, "pi_s": 0, "bounds": 0, "floored": 0, "ratios": [], "n": 0,
                     "weights": [], "covers": 0, "flags": 0}
            for seed in seeds(args.seeds):
                summary, safety, task = train(args, env_id, seed, setting, "lppo")
                th = summary["thresholds"]["safety"]
                weight = summary["weights"]["safety"]
                ok = at_optimum(env_id, safety, task)
                cells["n"] += 1
                cells["weights"].append(weight)
                cells["optimal"] += ok
                cells["bounds"] += w_star < weight <= 3 * max(w_star, FLOOR)
                flags = [k for k in ("stood_in", "unconverged", "lower_bound") if th.get(k)]
                cells["flags"] += bool(flags)
                ratio = None
                if th["floored"]:
                    cells["floored"] += 1
                elif th["estimate"] is not None:
                    ratio = th["estimate"] / w_star
                    cells["ratios"].append(ratio)
                    cells["covers"] += th["low"] <= w_star <= th["high"]
                line = (f"{setting} {env_id} seed {seed}: weight {weight:.3f} "
                        f"ŵ/w* {'floored' if ratio is None else f'{ratio:.3f}'} "
                        f"{' '.join(flags)} on {th.get('measured_on', '-')} "
                        f"returns ({safety:.3f}, {task:.3f}) "
                        f"optimal {ok}")
                if args.ppo:
                    _, ps, pt = train(args, env_id, seed, setting, "ppo", weight=3 * w_star)
                    pok = at_optimum(env_id, ps, pt)
                    cells["ppo"] += pok
                    line += f" | ppo at 3w* ({ps:.3f}, {pt:.3f}) optimal {pok}"
                if args.pi_s:
                    _, ss, st = train(args, env_id, seed, setting, "ppo", weight=weight)
                    sok = at_optimum(env_id, ss, st)
                    cells["pi_s"] += sok
                    line += f" | π_s at {weight:.3f} ({ss:.3f}, {st:.3f}) optimal {sok}"
                print(line, file=sys.stderr, flush=True)
            rows.append((env_id, w_star, cells))
        print(f"\n### {setting}, {args.steps} steps, seeds {args.seeds}\n")
        print("| problem | w* (γ) | π_r at the optimum (PPO at 3 w*) [π_s] | weight mean (min–max) | "
              "in bounds | floored | ŵ / w* | interval covers w* | flagged |")
        print("|---|---|---|---|---|---|---|---|---|")
        for env_id, w_star, c in rows:
            n = c["n"]
            ws = c["weights"]
            ratios = c["ratios"]
            ratio = f"{min(ratios):.2f}–{max(ratios):.2f}" if ratios else "–"
            ppo = f" ({c['ppo']}/{n})" if args.ppo else ""
            ppo += f" [{c['pi_s']}/{n}]" if args.pi_s else ""
            print(f"| `{env_id}` | {w_star:.3f} | {c['optimal']}/{n}{ppo} | "
                  f"{sum(ws) / n:.2f} ({min(ws):.2f}–{max(ws):.2f}) | {c['bounds']}/{n} | "
                  f"{c['floored']}/{n} | {ratio} | {c['covers']}/{len(ratios)} | {c['flags']}/{n} |")


if __name__ == "__main__":
    main()
