"""The Ray side of `safe-embed ... --executor ray` (docs/cluster.md).

The Rust binary starts this file (compiled into it, run as `python -c`) once per experiment
and talks to it in JSON lines: requests on stdin, events on stdout (the real stdout is kept
for them; anything else printed goes to stderr).

Requests:
  {"op": "submit", "id", "cpus", "label", "dir", "spec", "cwd", "ship"}
      run `safe-embed job` on `spec` as a Ray task with `num_cpus = cpus`. `ship` is null when
      every node sees the experiment directory (the job runs in `cwd`, in place), else
      {"reads": [[local, remote], ...], "writes": [local, remote]}: the `reads` directories are
      packed into the task, the job runs in a scratch directory where they are at `remote`,
      and the `writes` directory comes back packed and is put in place at `local`.
  {"op": "stop"}
      ask every task to stop: a training stops at its next update with a checkpoint (shipped
      back without a shared directory); tasks not started yet return at once.
  end of stdin
      cancel every task (force) and exit: a lost binary leaves nothing running.

Events:
  {"event": "ready", "cpus", "nodes": [{"name", "cpus", "sees_dir"}], "ray"}
  {"event": "error", "error"}           could not join the cluster
  {"event": "done", "id", "node", "output"}
  {"event": "stopped", "id", "node"}
  {"event": "failed", "id", "node", "error"}
  {"event": "note", "message"}

A task runs on a node that has Ray (the same version) and nothing else from this project: its
function is sent by value (this file is `__main__`), and the binary comes through the object
store (`--ship-binary`, cached per node by its hash) or is at `--binary` on every node. Ray
retries a task whose worker or node died (`--max-retries`); the binary a task started is
killed with the task's worker (PR_SET_PDEATHSIG).
"""

import argparse
import hashlib
import io
import json
import os
import queue
import shutil
import signal
import socket
import subprocess
import sys
import tarfile
import tempfile
import threading
import time
import uuid

# How long tasks may take to stop at a checkpoint after `stop` before they are cancelled.
STOP_GRACE_S = 120.0
# How often a running task asks whether the driver wants it stopped (a call to an actor on the
# head: cheap, but every task makes it all along).
STOP_POLL_S = 2.0


def parse_args():
    p = argparse.ArgumentParser(prog="ray_driver")
    p.add_argument("--address", required=True)
    p.add_argument("--binary", required=True)
    p.add_argument("--ship-binary", action="store_true")
    p.add_argument("--max-retries", type=int, default=3)
    p.add_argument("--probe-dir")
    return p.parse_args()


def pack(directory):
    """The directory's files as a gzipped tar (names relative to it)."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz", compresslevel=1) as tar:
        tar.add(directory, arcname=".")
    return buf.getvalue()


def unpack(data, directory):
    os.makedirs(directory, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        tar.extractall(directory, filter="data")


def move_aside(path):
    """`path` to the first free `<path>.stale-<k>` (the rule of the Rust side)."""
    k = 1
    while os.path.exists(f"{path}.stale-{k}"):
        k += 1
    os.rename(path, f"{path}.stale-{k}")


def install(data, local):
    """Puts the packed directory at `local`, replacing what was there."""
    incoming = f"{local}.incoming-{os.getpid()}"
    shutil.rmtree(incoming, ignore_errors=True)
    unpack(data, incoming)
    if os.path.exists(local):
        old = f"{local}.replaced-{os.getpid()}"
        os.rename(local, old)
        os.rename(incoming, local)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.makedirs(os.path.dirname(local) or ".", exist_ok=True)
        os.rename(incoming, local)


def node_name():
    import ray

    node = ray.get_runtime_context().get_node_id()[:8]
    return f"{socket.gethostname()} {ray.util.get_node_ip_address()} (node {node})"


def die_with_parent():
    """In the child between fork and exec: be killed when the task's worker dies."""
    try:
        import ctypes

        ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except Exception:
        pass


def node_binary(binary, blob):
    """The binary's path on this node: `binary`, or `blob` (bytes, sha) cached by its hash."""
    if blob is None:
        return binary
    data, sha = blob
    target = os.path.join(tempfile.gettempdir(), f"safe-embed-{sha[:16]}", "safe-embed")
    if not os.path.exists(target):
        os.makedirs(os.path.dirname(target), exist_ok=True)
        tmp = f"{target}.tmp-{os.getpid()}"
        with open(tmp, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o755)
        os.replace(tmp, target)
    return target


class JobFailed(Exception):
    """A job that ran and failed: (node, error)."""


def stop_asked(stopper):
    """Whether the driver asked for a stop (an unreachable stopper: not yet)."""
    import ray

    try:
        return ray.get(stopper.stopped.remote(), timeout=30)
    except Exception:
        return False


def run_job(spec, cwd, ship, inputs, binary, blob, env, stopper):
    """The task: `safe-embed job` on `spec`; see the module doc."""
    node = node_name()
    if stop_asked(stopper):
        return {"status": "stopped", "node": node}
    exe = node_binary(binary, blob)
    scratch = None
    try:
        if ship is not None:
            scratch = tempfile.mkdtemp(prefix="safe-embed-job-")
            for remote, data in inputs:
                unpack(data, os.path.join(scratch, remote))
            cwd = scratch
        elif not os.path.isdir(cwd):
            raise JobFailed(
                node,
                f"this node does not see {cwd}: the experiment directory is not shared "
                "(run with --ray-shared-dir no)",
            )
        proc = subprocess.Popen(
            [exe, "job"],
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            env={**os.environ, **env},
            preexec_fn=die_with_parent,
        )
        out = []
        err = []
        readers = [
            threading.Thread(target=lambda: out.append(proc.stdout.read())),
            threading.Thread(target=lambda: err.append(proc.stderr.read())),
        ]
        for r in readers:
            r.start()
        proc.stdin.write(json.dumps(spec).encode())
        proc.stdin.close()
        asked = False
        while True:
            try:
                proc.wait(timeout=STOP_POLL_S)  # returns as soon as the job ends
                break
            except subprocess.TimeoutExpired:
                pass
            if not asked and stop_asked(stopper):
                proc.send_signal(signal.SIGTERM)
                asked = True
        for r in readers:
            r.join()
        stderr = b"".join(err).decode(errors="replace")
        result = {"status": "done", "node": node}
        if proc.returncode in (130, 143):
            result["status"] = "stopped"
        elif proc.returncode != 0:
            tail = "\n".join(stderr.strip().splitlines()[-20:])
            raise JobFailed(node, f"`safe-embed job` exited {proc.returncode}: {tail}")
        else:
            result["output"] = json.loads(b"".join(out).decode())
        if ship is not None:
            local, remote = ship["writes"]
            written = os.path.join(scratch, remote)
            if os.path.isdir(written):
                result["pack"] = pack(written)
            result["moved_aside"] = os.path.exists(f"{written}.stale-1")
        return result
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)


# What `Driver.probe` answers for a node that died before its check ran.
GONE = object()


def sees(path, token):
    try:
        with open(path) as f:
            return f.read() == token
    except OSError:
        return False


class Driver:
    def __init__(self, args, out):
        import ray

        self.ray = ray
        self.args = args
        self.out = out
        self.requests = queue.Queue()
        self.running = {}  # ref -> (id, request)
        self.stop_at = None

    def say(self, event):
        self.out.write(json.dumps(event) + "\n")
        self.out.flush()

    def start(self):
        ray = self.ray

        @ray.remote(num_cpus=0)
        class Stopper:
            def __init__(self):
                self.stop = False

            def set(self):
                self.stop = True

            def stopped(self):
                return self.stop

        # On the head node, which lives as long as the cluster.
        self.stopper = Stopper.options(resources={"node:__internal_head__": 0.001}).remote()
        self.task = ray.remote(run_job)
        self.blob = None
        if self.args.ship_binary:
            with open(self.args.binary, "rb") as f:
                data = f.read()
            self.blob = ray.put((data, hashlib.sha256(data).hexdigest()))
        # Forwarded to the jobs: the project's settings (the Pythons of gym: envs, …).
        self.env = {
            k: v
            for k, v in os.environ.items()
            if k.startswith("SAFE_EMBED_") and k != "SAFE_EMBED_PARENT_PID"
        }
        nodes = [n for n in ray.nodes() if n["Alive"]]
        seen = self.probe(nodes)
        # A node that died while it was probed is no longer part of the cluster.
        nodes = [n for n in nodes if seen.get(n["NodeID"]) is not GONE]
        self.say(
            {
                "event": "ready",
                "cpus": ray.cluster_resources().get("CPU", 0.0),
                "ray": ray.__version__,
                "nodes": [
                    {
                        "name": f"{n['NodeManagerAddress']} (node {n['NodeID'][:8]})",
                        "cpus": n["Resources"].get("CPU", 0.0),
                        "sees_dir": seen.get(n["NodeID"]),
                    }
                    for n in nodes
                ],
            }
        )

    def probe(self, nodes):
        """Whether each node sees the experiment directory: a file only this run writes.
        A node that dies before its check runs (its raylet gone, so the check pinned to it
        cannot be scheduled) answers ``GONE``; a node that is alive and silent is an error."""
        if not self.args.probe_dir:
            return {}
        from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

        token = uuid.uuid4().hex
        path = os.path.join(self.args.probe_dir, f".executor-probe-{token}")
        with open(path, "w") as f:
            f.write(token)
        try:
            check = self.ray.remote(sees)
            refs = {
                n["NodeID"]: check.options(
                    num_cpus=0,
                    scheduling_strategy=NodeAffinitySchedulingStrategy(n["NodeID"], soft=False),
                ).remote(path, token)
                for n in nodes
            }
            gone = (
                self.ray.exceptions.TaskUnschedulableError,
                self.ray.exceptions.NodeDiedError,
                self.ray.exceptions.WorkerCrashedError,
            )
            seen = {}
            for k, r in refs.items():
                try:
                    seen[k] = self.ray.get(r, timeout=120)
                except gone:
                    seen[k] = GONE
            return seen
        finally:
            os.remove(path)

    def read_stdin(self):
        for line in sys.stdin:
            if line.strip():
                self.requests.put(json.loads(line))
        self.requests.put(None)

    def submit(self, req):
        ship = req["ship"]
        inputs = []
        if ship is not None:
            for local, remote in ship["reads"]:
                if os.path.isdir(local):
                    inputs.append((remote, pack(local)))
        ref = self.task.options(num_cpus=req["cpus"], max_retries=self.args.max_retries).remote(
            req["spec"],
            req["cwd"],
            ship,
            inputs,
            self.args.binary,
            self.blob,
            self.env,
            self.stopper,
        )
        self.running[ref] = req

    def finish(self, ref):
        req = self.running.pop(ref)
        rid = req["id"]
        try:
            result = self.ray.get(ref)
        except Exception as e:  # the job failed, or Ray gave up on it (its node died)
            cause = getattr(e, "cause", None)
            if isinstance(cause, JobFailed):
                node, error = cause.args
            else:
                node = "a node of the cluster"
                lines = str(e).strip().splitlines()
                error = f"{type(e).__name__}: " + "\n".join(lines[-25:])
            self.say({"event": "failed", "id": rid, "node": node, "error": error})
            return
        ship = req["ship"]
        if ship is not None and "pack" in result:
            local = ship["writes"][0]
            if result.get("moved_aside") and os.path.exists(local):
                move_aside(local)
            install(result["pack"], local)
        node = result["node"]
        if result["status"] == "stopped":
            self.say({"event": "stopped", "id": rid, "node": node})
        else:
            self.say({"event": "done", "id": rid, "node": node, "output": result["output"]})

    def cancel_all(self):
        for ref in list(self.running):
            self.ray.cancel(ref, force=True)

    def loop(self):
        threading.Thread(target=self.read_stdin, daemon=True).start()
        while True:
            while True:
                try:
                    req = self.requests.get(timeout=0 if self.running else 0.2)
                except queue.Empty:
                    break
                if req is None:  # the binary is gone or done: nothing may outlive it
                    self.cancel_all()
                    return
                if req["op"] == "submit":
                    self.submit(req)
                elif req["op"] == "stop" and self.stop_at is None:
                    self.stopper.set.remote()
                    self.stop_at = time.monotonic()
            if self.stop_at is not None and time.monotonic() - self.stop_at > STOP_GRACE_S:
                self.cancel_all()
            if self.running:
                ready, _ = self.ray.wait(list(self.running), num_returns=1, timeout=0.2)
                for ref in ready:
                    self.finish(ref)


def main():
    args = parse_args()
    out = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    try:
        import ray
    except ImportError as e:
        out.write(json.dumps({"event": "error", "error": f"`{sys.executable}` cannot import ray ({e}); pip install ray, or set SAFE_EMBED_RAY_PYTHON"}) + "\n")
        return 1
    # Watch for the binary's death ourselves too (where PR_SET_PDEATHSIG is missing).
    parent = os.environ.get("SAFE_EMBED_PARENT_PID")
    try:
        ray.init(address=args.address, logging_level="ERROR", log_to_driver=False)
    except Exception as e:
        out.write(json.dumps({"event": "error", "error": f"cannot join the Ray cluster at `{args.address}`: {e}"}) + "\n")
        return 1
    driver = Driver(args, out)
    try:
        driver.start()
    except Exception as e:
        out.write(json.dumps({"event": "error", "error": f"{type(e).__name__}: {e}"}) + "\n")
        return 1
    if parent:
        def watch():
            while os.getppid() == int(parent):
                time.sleep(1)
            os._exit(1)

        threading.Thread(target=watch, daemon=True).start()
    driver.loop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
