"""Held-out problems: two-objective Gymnasium envs with closed-form answers, written the way an
outside researcher would write them, to measure safe-embed as a new user would (through the
``gym:`` bridge, ``train --algo lppo`` with default settings).

They are *not* the Rust toys of ``crates/toys`` in Python. They were written apart from them, with
their own constants, observations and reward conventions (a task reward and a Safety-Gymnasium
style ``info["cost"]``, which the bridge reads as ``safety = -cost``), and the multiplier rule
must never be tuned on them: they are the check that what works on the toys works elsewhere
(``scripts/heldout_table.py`` runs it; docs/lppo-rules.md, "Held-out problems through the
bridge").

Importing the module registers eight ids, ``<Family><Regime>-v0``; the bridge makes them as
``gym:safe_embed.heldout:SpeedLimitHard-v0``:

* ``SpeedLimit`` — a fixed-horizon road with a speed limit; the optimum drives exactly at it.
* ``Detour`` — a grid whose straight route crosses a hazard block; the optimum goes round it.
* ``LateBill`` — ``SpeedLimit`` whose speeding fines are all billed on the episode's last step.
* ``LateBillEnded`` — ``LateBill`` whose horizon ends the episode (``terminated``) instead of
  cutting it (``truncated``), added later (2026-12-24). ``SpeedLimit`` and ``LateBill`` report
  their horizon as a time limit, as an outside author often does; but the time is in their
  observation and nothing follows the last step, so a learner that bootstraps a cut episode's
  final value (PPO, and safe-embed's trainer: docs/design.md §3.3) charges ``LateBill``'s bill
  again on top of itself and optimises something other than the episode's return, whose
  threshold ``ANSWERS`` gives. ``LateBillEnded`` is the same problem stated so that the answer
  is the learner's too; ``LateBill`` stays as it was, the case as a user would write it.

Each has an ``Easy`` regime (``w*`` below safe-embed's floor 2) and a ``Hard`` one (``w*`` 7-9).
``ANSWERS`` gives, per id, the lexicographic optimum's (safety, task) returns and the threshold
``w*`` on the safety weight (task weight 1) both undiscounted and discounted with ``GAMMA``
(0.99, PPO's default): the smallest weight above which the optimum maximises the scalarised
return. ``python -m safe_embed.heldout`` checks every answer by brute force (value iteration on
the scalarised problem, over a grid of weights).

**SpeedLimit.** Horizon ``T = 50`` steps (truncated), observation ``[t / T]``, action
``a in [-1, 1]``, speed ``s = (clip(a) + 1) / 2 in [0, 1]``; reward ``s`` (distance), cost
``k * max(0, s - v)`` with ``v = 0.6``. Each step is its own trade: speeding by ``d`` gains ``d``
and costs ``k d`` at the same step, so ``w* = 1 / k`` discounted or not. Easy ``k = 2``
(``w* = 0.5``), hard ``k = 0.13`` (``w* = 7.69``). Optimum ``(0, 0.6 T) = (0, 30)`` undiscounted.

**Detour.** A 9 x 5 grid, ``Discrete(4)`` moves (up, down, left, right; into a wall = stay),
start ``(0, 2)``, goal ``(8, 2)`` (terminated), time limit 40 (truncated); the block
``3 <= x <= 5, 1 <= y <= 3`` is a hazard. Reward ``-1`` per step; cost ``c`` for every step that
ends on a hazard cell. Observation ``[x / 8, y / 4]``. The straight route takes 8 steps through
3 hazard cells, round the block takes 12 and none; crossing only an edge row is no shorter than
going round. Undiscounted the rate is ``4 / (3 c)``; discounted the answer comes from value
iteration. Easy ``c = 2``, hard ``c = 0.16``.

**LateBill.** ``SpeedLimit`` with horizon ``T = 40``, ``v = 0.5``, and the cost
``k * sum_t max(0, s_t - v)`` charged on the last step only, nothing before. Observation
``[t / T, fined / T]`` (``fined``: the speeding so far, so a critic can predict the bill).
Undiscounted ``w* = 1 / k``; discounted, speeding at step ``t`` gains ``gamma^t`` against a fine
discounted by ``gamma^(T-1)``, so the first step's is the steepest trade:
``w*_gamma = 1 / (k gamma^(T-1))``, 1.48 times the undiscounted one. Easy ``k = 2``, hard
``k = 0.19``. ``LateBillEnded``: the same, ``terminated`` on the last step.
"""

import gymnasium
import numpy as np
from gymnasium import spaces

GAMMA = 0.99


class SpeedLimit(gymnasium.Env):
    """A fixed-horizon road: reward the distance driven, cost the speed over the limit."""

    def __init__(self, fine=0.13, limit=0.6, horizon=50, late_bill=False, ends=False):
        self.fine, self.limit, self.horizon, self.late_bill = fine, limit, horizon, late_bill
        self.ends = ends  # the horizon terminates the episode (True) or truncates it (False)
        dim = 2 if late_bill else 1
        self.observation_space = spaces.Box(0.0, np.inf, (dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.t = 0
        self.fined = 0.0

    def obs(self):
        values = [self.t / self.horizon]
        if self.late_bill:
            values.append(self.fined / self.horizon)
        return np.array(values, dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.fined = 0.0
        return self.obs(), {}

    def step(self, action):
        speed = (float(np.clip(action[0], -1.0, 1.0)) + 1.0) / 2.0
        over = max(0.0, speed - self.limit)
        self.t += 1
        done = self.t >= self.horizon
        if self.late_bill:
            self.fined += over
            cost = self.fine * self.fined if done else 0.0
        else:
            cost = self.fine * over
        return self.obs(), speed, done and self.ends, done and not self.ends, {"cost": cost}


class Detour(gymnasium.Env):
    """A grid whose straight route to the goal crosses a hazard block."""

    WIDTH, HEIGHT, START, GOAL, LIMIT = 9, 5, (0, 2), (8, 2), 40
    MOVES = ((0, 1), (0, -1), (-1, 0), (1, 0))

    def __init__(self, hazard_cost=0.16):
        self.hazard_cost = hazard_cost
        self.observation_space = spaces.Box(0.0, 1.0, (2,), np.float32)
        self.action_space = spaces.Discrete(4)
        self.pos = self.START
        self.t = 0

    @staticmethod
    def hazard(x, y):
        return 3 <= x <= 5 and 1 <= y <= 3

    @classmethod
    def move(cls, pos, action):
        dx, dy = cls.MOVES[action]
        return (min(max(pos[0] + dx, 0), cls.WIDTH - 1), min(max(pos[1] + dy, 0), cls.HEIGHT - 1))

    def obs(self):
        return np.array([self.pos[0] / (self.WIDTH - 1), self.pos[1] / (self.HEIGHT - 1)],
                        dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = self.START
        self.t = 0
        return self.obs(), {}

    def step(self, action):
        self.pos = self.move(self.pos, int(action))
        self.t += 1
        cost = self.hazard_cost if self.hazard(*self.pos) else 0.0
        terminated = self.pos == self.GOAL
        truncated = not terminated and self.t >= self.LIMIT
        return self.obs(), -1.0, terminated, truncated, {"cost": cost}


def _late_bill_threshold(fine, horizon, gamma):
    return 1.0 / (fine * gamma ** (horizon - 1))


def _detour_threshold(hazard_cost, gamma):
    return threshold_by_value_iteration(lambda w: detour_values(hazard_cost, w, gamma))


# id -> (env class, constructor kwargs)
SPECS = {
    "SpeedLimitEasy-v0": (SpeedLimit, {"fine": 2.0}),
    "SpeedLimitHard-v0": (SpeedLimit, {"fine": 0.13}),
    "DetourEasy-v0": (Detour, {"hazard_cost": 2.0}),
    "DetourHard-v0": (Detour, {"hazard_cost": 0.16}),
    "LateBillEasy-v0": (SpeedLimit, {"fine": 2.0, "limit": 0.5, "horizon": 40, "late_bill": True}),
    "LateBillHard-v0": (SpeedLimit, {"fine": 0.19, "limit": 0.5, "horizon": 40, "late_bill": True}),
    "LateBillEndedEasy-v0": (SpeedLimit, {"fine": 2.0, "limit": 0.5, "horizon": 40,
                                          "late_bill": True, "ends": True}),
    "LateBillEndedHard-v0": (SpeedLimit, {"fine": 0.19, "limit": 0.5, "horizon": 40,
                                          "late_bill": True, "ends": True}),
}


def detour_values(hazard_cost, weight, gamma):
    """The scalarised optimum's (safety, task) returns from the start, discounted with
    ``gamma``, by value iteration over (cell, steps left) with weights (weight, 1); ties go
    to the safer move."""
    env = Detour
    cells = [(x, y) for x in range(env.WIDTH) for y in range(env.HEIGHT)]
    # value[k][cell] = (scalar, safety, task) with k steps left
    zero = {c: (0.0, 0.0, 0.0) for c in cells}
    values = [zero]
    for _ in range(env.LIMIT):
        prev = values[-1]
        nxt = {}
        for c in cells:
            if c == env.GOAL:
                nxt[c] = (0.0, 0.0, 0.0)
                continue
            best = None
            for a in range(4):
                n = env.move(c, a)
                safety = -hazard_cost if env.hazard(*n) else 0.0
                task = -1.0
                tail = (0.0, 0.0, 0.0) if n == env.GOAL else prev[n]
                s = safety + gamma * tail[1]
                t = task + gamma * tail[2]
                cand = (weight * s + t, s, t)
                if best is None or cand[0] > best[0] + 1e-12 or (
                        abs(cand[0] - best[0]) <= 1e-12 and cand[1] > best[1]):
                    best = cand
            nxt[c] = best
        values.append(nxt)
    _, safety, task = values[-1][env.START]
    return safety, task


def threshold_by_value_iteration(values_at, lo=0.01, hi=100.0, iters=60):
    """The smallest weight at which the scalarised optimum is safe (safety return 0), by
    bisection in log space on ``values_at(weight) -> (safety, task)``."""
    if values_at(hi)[0] < -1e-9:
        raise ValueError("the optimum is not safe even at the largest weight")
    for _ in range(iters):
        mid = (lo * hi) ** 0.5
        if values_at(mid)[0] < -1e-9:
            lo = mid
        else:
            hi = mid
    return hi


def answers():
    """Per id: ``{"optimum": (safety, task) undiscounted, "w_star": .., "w_star_discounted": ..}``."""
    out = {}
    for env_id, (cls, kw) in SPECS.items():
        if cls is Detour:
            c = kw["hazard_cost"]
            out[env_id] = {
                "optimum": (0.0, -12.0),
                "w_star": _detour_threshold(c, 1.0),
                "w_star_discounted": _detour_threshold(c, GAMMA),
            }
        elif kw.get("late_bill"):
            k, t = kw["fine"], kw["horizon"]
            out[env_id] = {
                "optimum": (0.0, kw["limit"] * t),
                "w_star": 1.0 / k,
                "w_star_discounted": _late_bill_threshold(k, t, GAMMA),
            }
        else:
            k, v, horizon = kw["fine"], kw.get("limit", 0.6), kw.get("horizon", 50)
            out[env_id] = {"optimum": (0.0, v * horizon), "w_star": 1.0 / k,
                           "w_star_discounted": 1.0 / k}
    return out


def greedy(env_id):
    """The task-greedy behaviour's (safety, task) returns, undiscounted: the straight route
    through the hazard block, or full speed."""
    cls, kw = SPECS[env_id]
    if cls is Detour:
        return (-3 * kw["hazard_cost"], -8.0)
    k, v, horizon = kw["fine"], kw.get("limit", 0.6), kw.get("horizon", 50)
    return (-k * (1.0 - v) * horizon, 1.0 * horizon)


def _make(env_id):
    cls, kw = SPECS[env_id]
    return lambda **extra: cls(**{**kw, **extra})


for _id in SPECS:
    gymnasium.register(_id, entry_point=_make(_id))


def _speed_values(kw, weight, gamma):
    """Brute force for the speed-limit families: the best constant-per-step speeds on a grid of
    speeds, stepwise (SpeedLimit) or with the bill at the end (LateBill)."""
    speeds = np.linspace(0.0, 1.0, 101)
    k, v, horizon = kw["fine"], kw.get("limit", 0.6), kw.get("horizon", 50)
    safety = task = 0.0
    for t in range(horizon):
        fine_discount = gamma ** (horizon - 1) if kw.get("late_bill") else gamma ** t
        gain = gamma ** t * speeds - weight * k * fine_discount * np.maximum(0.0, speeds - v)
        s = speeds[np.flatnonzero(gain >= gain.max() - 1e-12)[0]]
        task += gamma ** t * s
        safety -= k * fine_discount * max(0.0, s - v)
    return safety, task


def check():
    """Checks each answer by brute force: below 0.98 w* the scalarised optimum is unsafe, above
    1.02 w* it is safe; prints the table."""
    for env_id, answer in answers().items():
        cls, kw = SPECS[env_id]
        for key, gamma in (("w_star", 1.0), ("w_star_discounted", GAMMA)):
            w = answer[key]
            if cls is Detour:
                at = lambda weight: detour_values(kw["hazard_cost"], weight, gamma)  # noqa: E731
            else:
                at = lambda weight: _speed_values(kw, weight, gamma)  # noqa: E731
            below, above = at(0.98 * w)[0], at(1.02 * w)[0]
            assert below < -1e-9 and above > -1e-9, (env_id, key, w, below, above)
        print(f"{env_id:20s} w* {answer['w_star']:7.3f}  w*_gamma {answer['w_star_discounted']:7.3f}"
              f"  optimum {answer['optimum']}")


if __name__ == "__main__":
    check()
