"""Approximate Embedding's rounds and wall time against the number of workers, on paper.

    python3 scripts/ae_parallel_table.py [T_SECONDS] [SEEDS] [PROBES]

A model, not a measurement: a *worker* runs one probe-seed training at a time, each taking
``T`` seconds (default 134.5 s: a 2 M-step probe training of ``configs/quick-measured.toml``,
docs/lppo-rules.md), a probe trains ``SEEDS`` seeds (3), and the search narrows the bracket as
far as ``PROBES`` bisection probes (6, the ``[ae]`` default). With ``p`` probes per round
(``[ae] parallel``) a round has ``SEEDS × p`` trainings; on ``W`` workers it takes
``max(1, SEEDS·p / W) · T`` (more trainings than workers share them, as ``jobs`` does), and
the search ``rounds_for(PROBES, p)`` rounds (crates/embed/src/search.rs). For each ``W`` the
table takes the ``p`` with the least wall time (the fewest probes among ties). Evaluations and
the reference LPPO runs are left out.
"""

import sys


def rounds_for(probes: int, parallel: int) -> int:
    rounds, parts = 0, 1
    while parts < 2**probes:
        parts *= parallel + 1
        rounds += 1
    return rounds


def main() -> None:
    t = float(sys.argv[1]) if len(sys.argv) > 1 else 134.5
    seeds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    probes = int(sys.argv[3]) if len(sys.argv) > 3 else 6
    print(f"T = {t} s per probe-seed training, {seeds} seeds per probe, precision of {probes} bisection probes")
    print("| workers | parallel | rounds | probes | wall (model) | vs 1 worker |")
    print("|---|---|---|---|---|---|")
    base = None
    for w in [1, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64]:
        best = None
        for p in range(1, 2**probes):
            r = rounds_for(probes, p)
            wall = r * max(1.0, seeds * p / w) * t
            key = (round(wall, 6), r * p)
            if best is None or key < best[0]:
                best = (key, p, r, wall)
        _, p, r, wall = best
        base = base or wall
        print(f"| {w} | {p} | {r} | {r * p} | {wall / 60:.1f} min | {base / wall:.1f}x |")


if __name__ == "__main__":
    main()
