#!/usr/bin/env python3
"""Diagnostics for driving runs, as used in docs/drive-learning.md (standard library only).

  failures TRAJ.jsonl        where the failed episodes of `safe-embed eval --trajectories
                             TRAJ.jsonl --record N` ended: position along the road (s, 10 m
                             bins), crash or out of road, and on which side (t > 0 = left of
                             the reference line, t < 0 = right)
  deciles PROGRESS.csv COL   the mean of column COL (e.g. metric/crash_free) over each tenth
                             of a run's updates
  profile A.jsonl B.jsonl    the lateral offset t (mean and standard deviation over the
                             episodes) per 20 m of road in two trajectory files, e.g. one
                             policy's native and MetaDrive episodes, and the median ratio of
                             their spreads
"""
import csv
import json
import statistics
import sys
from collections import Counter, defaultdict


def failures(path):
    last = {}
    for line in open(path):
        step = json.loads(line)
        last[step["episode"]] = step
    failed = [s for s in last.values() if s.get("goal", 0.0) < 1.0]
    print(f"{len(last)} episodes, {len(failed)} did not reach the goal")
    places = Counter(
        (
            int(round(s["s"] / 10.0) * 10),
            "crash" if s["crashed"] else ("out of road" if s["out_of_road"] else "time limit"),
            "left" if s["t"] > 0 else "right",
        )
        for s in failed
    )
    for (s, kind, side), n in sorted(places.items()):
        print(f"  s ≈ {s:4d} m  {kind:11s}  {side:5s}  {n}")


def profile(path_a, path_b, bin_m=20.0):
    def by_bin(path):
        bins = defaultdict(list)
        for line in open(path):
            step = json.loads(line)
            bins[int(step["s"] // bin_m)].append(step["t"])
        return bins

    a, b = by_bin(path_a), by_bin(path_b)
    print(f"   s (m)   t mean / sd: {path_a}   {path_b}   difference of the means")
    ratios = []
    for k in sorted(set(a) & set(b)):
        if len(a[k]) < 20 or len(b[k]) < 20:
            continue
        ma, sa = statistics.mean(a[k]), statistics.pstdev(a[k])
        mb, sb = statistics.mean(b[k]), statistics.pstdev(b[k])
        if sa > 0:
            ratios.append(sb / sa)
        print(f"  {k * bin_m:6.0f}   {ma:6.2f} / {sa:4.2f}   {mb:6.2f} / {sb:4.2f}   {mb - ma:+.2f}")
    if ratios:
        print(f"median spread ratio (second / first): {statistics.median(ratios):.3f}")


def deciles(path, column):
    rows = list(csv.DictReader(open(path)))
    if not rows or column not in rows[0]:
        sys.exit(f"{path}: no column {column!r}")
    k = max(1, len(rows) // 10)
    means = []
    for i in range(10):
        values = []
        for r in rows[i * k : (i + 1) * k]:
            try:
                v = float(r[column])
            except ValueError:
                continue
            if v == v:  # not NaN
                values.append(v)
        means.append(f"{sum(values) / len(values):.3f}" if values else "—")
    print(" ".join(means))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "failures":
        failures(sys.argv[2])
    elif len(sys.argv) == 4 and sys.argv[1] == "deciles":
        deciles(sys.argv[2], sys.argv[3])
    elif len(sys.argv) == 4 and sys.argv[1] == "profile":
        profile(sys.argv[2], sys.argv[3])
    else:
        sys.exit(__doc__)
