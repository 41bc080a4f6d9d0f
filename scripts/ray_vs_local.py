"""Helpers of scripts/ray_vs_local.sh (docs/cluster.md, "Ray against local").

  python3 ray_vs_local.py watch ROOT OUT   sample the CPU time of every process of the Ray
                                           cluster under ROOT every 0.5 s until SIGTERM; write
                                           what each used meanwhile (JSON) to OUT
  python3 ray_vs_local.py cpu OUT          print it by kind (jobs, raylet, GCS, workers, ...)
                                           and, last, `TOTAL <jobs> <ray>` in CPU seconds
  python3 ray_vs_local.py compare A B      whether two experiment directories hold the same
                                           files apart from what the clock decides
  python3 ray_vs_local.py timeline DIR [CORES]
                                           when each stage run of an experiment trained, and
                                           how much of CORES (2) cores' time fewer jobs than
                                           cores were running (a stage run starts at its
                                           TensorBoard file's time, to the second, and ends at
                                           its summary.json's)

A process of the cluster is one whose command line names ROOT/ (the GCS, the raylets, their
agents) or a descendant of one (workers and the `safe-embed job`s they start). A process
that ends between two samples loses at most 0.5 s of its CPU time. The Ray driver is the
binary's child, not the cluster's: its time is in the binary's own.
"""

import json
import os
import signal
import sys
import time
from collections import Counter


def processes():
    tick = os.sysconf("SC_CLK_TCK")
    out = {}
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode(errors="replace")
            with open(f"/proc/{pid}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        out[int(pid)] = {
            "ppid": int(fields[1]),
            "comm": stat[stat.index("(") + 1 : stat.rindex(")")],
            "cmd": cmd,
            "cpu": (int(fields[11]) + int(fields[12])) / tick,
            "start": fields[19],
        }
    return out


def cluster(procs, root):
    mine = {p for p, v in procs.items() if root + "/" in v["cmd"]}
    grew = True
    while grew:
        grew = False
        for p, v in procs.items():
            if p not in mine and v["ppid"] in mine:
                mine.add(p)
                grew = True
    return mine


def watch(root, out):
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    seen = {}
    first = True
    while True:
        procs = processes()
        for p in cluster(procs, root):
            v = procs[p]
            key = f"{p}@{v['start']}"
            if key not in seen:
                seen[key] = {"comm": v["comm"], "cmd": v["cmd"][:300], "cpu0": v["cpu"] if first else 0.0}
            seen[key]["cpu"] = max(v["cpu"], seen[key].get("cpu", 0.0))
        first = False
        if stop:
            break
        time.sleep(0.5)
    with open(out, "w") as f:
        json.dump(seen, f)


def kind(v):
    cmd, comm = v["cmd"], v["comm"]
    if comm == "safe-embed" or ("safe-embed" in cmd and " job" in cmd):
        return "safe-embed job"
    if "gcs_server" in cmd:
        return "gcs_server"
    if "/raylet/raylet" in cmd:
        return "raylet"
    if "Agent" in comm or "agent" in cmd:
        return "agents"
    if comm.startswith("ray::") or "default_worker.py" in cmd:
        return "ray workers"
    if "dashboard.py" in cmd:
        return "dashboard head"
    if "log_monitor" in cmd:
        return "log monitor"
    if "monitor.py" in cmd:
        return "autoscaler monitor"
    return "other"


def cpu(path):
    with open(path) as f:
        seen = json.load(f)
    used = Counter()
    for v in seen.values():
        used[kind(v)] += v["cpu"] - v["cpu0"]
    for k in sorted(used):
        print(f"  {k:20s} {used[k]:9.2f} CPU s")
    jobs = used.pop("safe-embed job", 0.0)
    print(f"TOTAL {jobs:.2f} {sum(used.values()):.2f}")


def timeless_files(root):
    """Every file by its relative path, with what the clock decides taken out (the rules of
    crates/cli/tests/ray.rs, and TensorBoard files, whose names carry their creation time)."""

    def strip(v):
        if isinstance(v, dict):
            return {
                k: strip(x)
                for k, x in v.items()
                if not ("wall" in k or k in ("created_unix", "steps_per_s"))
            }
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v

    files = {}
    for d, _, names in os.walk(root):
        for name in names:
            path = os.path.join(d, name)
            rel = os.path.relpath(path, root)
            if (
                name == "run.lock"
                or name in ("report.md", "report.html")
                or name.startswith("cost.")
                or name.startswith("events.out.tfevents.")
            ):
                continue
            with open(path, "rb") as f:
                data = f.read()
            if name.endswith(".json"):
                data = json.dumps(strip(json.loads(data)), sort_keys=True).encode()
            elif name == "progress.csv":
                rows = [r.split(",") for r in data.decode().splitlines()]
                keep = [i for i, h in enumerate(rows[0]) if not h.startswith("time/")]
                data = "\n".join(",".join(r[i] for i in keep) for r in rows).encode()
            files[rel] = data
    return files


def compare(a, b):
    fa, fb = timeless_files(a), timeless_files(b)
    only = sorted(set(fa) ^ set(fb))
    differ = sorted(k for k in set(fa) & set(fb) if fa[k] != fb[k])
    for k in only:
        print(f"  only in {a if k in fa else b}: {k}")
    for k in differ:
        print(f"  differs: {k}")
    if only or differ or not fa:
        print(f"DIFFERENT: {len(only)} file(s) in one directory only, {len(differ)} differ")
        return 1
    print(f"SAME: {len(fa)} files equal apart from wall-clock fields, run locks, the Markdown/HTML reports, the cost figure and TensorBoard files")
    return 0


def timeline(d, cores):
    t0 = os.path.getmtime(os.path.join(d, "experiment.toml"))
    runs = []
    for stage in sorted(os.listdir(d)):
        for seed in sorted(os.listdir(os.path.join(d, stage))) if os.path.isdir(os.path.join(d, stage)) else []:
            run = os.path.join(d, stage, seed)
            summary = os.path.join(run, "summary.json")
            events = [n for n in os.listdir(run) if n.startswith("events.out.tfevents.")] if os.path.isdir(run) else []
            if not (os.path.exists(summary) and events):
                continue
            start = min(int(n.split(".")[3]) for n in events) - t0
            runs.append((max(start, 0.0), os.path.getmtime(summary) - t0, f"{stage}/{seed}"))
    if not runs:
        print(f"{d}: no stage run with a TensorBoard file")
        return
    for a, b, name in sorted(runs):
        print(f"  {a:8.1f} {b:8.1f} s  {name}")
    end = max(b for _, b, _ in runs)
    points = sorted({0.0, end, *(a for a, _, _ in runs), *(b for _, b, _ in runs)})
    idle = 0.0
    for a, b in zip(points, points[1:]):
        running = sum(1 for s, e, _ in runs if s <= a and e >= b)
        idle += max(0, cores - running) * (b - a)
    print(f"IDLE {d}: trainings over at {end:.1f} s; {idle:.1f} core-s with fewer jobs than {cores} cores running ({idle / (cores * end):.1%})")


if __name__ == "__main__":
    cmd = sys.argv[1] if len(sys.argv) > 1 else ""
    if cmd == "watch" and len(sys.argv) == 4:
        watch(sys.argv[2], sys.argv[3])
    elif cmd == "cpu" and len(sys.argv) == 3:
        cpu(sys.argv[2])
    elif cmd == "compare" and len(sys.argv) == 4:
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    elif cmd == "timeline" and len(sys.argv) in (3, 4):
        timeline(sys.argv[2], int(sys.argv[3]) if len(sys.argv) == 4 else 2)
    else:
        sys.exit(__doc__)
