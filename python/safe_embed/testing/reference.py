"""A reference rollout: steps envs directly in Python, the way the bridge's worker does.

Reads JSON on stdin ``{"env_id": str, "seeds": [int], "actions": [[[float]]]}`` (steps × envs ×
action values; optional ``"kwargs"`` for the make), makes one env per seed, resets env ``i``
with ``seeds[i]``, steps every env with its action (as ``float32`` arrays), auto-resets finished
episodes without a seed, and writes JSON ``{"reset_obs", "obs", "rewards", "done",
"final_obs"}`` (``final_obs`` is null where not done) on stdout (floats written exactly, so the
caller can compare bit for bit).

With ``"make_module": "safety_gymnasium"`` the envs are made with that package's ``make`` and
step Safety-Gymnasium's 6-tuple; each reward is then ``[-cost, reward]``.

Run as ``python -m safe_embed.testing.reference < request.json``.
"""

import importlib
import json
import sys

import gymnasium
import numpy as np


def main():
    request = json.load(sys.stdin)
    maker = request.get("make_module")
    make = importlib.import_module(maker).make if maker else gymnasium.make
    kwargs = request.get("kwargs") or {}
    envs = [make(request["env_id"], **kwargs) for _ in request["seeds"]]
    reset_obs = []
    for env, seed in zip(envs, request["seeds"]):
        obs, _ = env.reset(seed=int(seed))
        reset_obs.append([float(v) for v in np.asarray(obs, np.float32).reshape(-1)])
    steps_obs, steps_rewards, steps_done, steps_final = [], [], [], []
    for row in request["actions"]:
        obs_row, reward_row, done_row, final_row = [], [], [], []
        for env, action in zip(envs, row):
            result = env.step(np.asarray(action, np.float32))
            obs, reward, (terminated, truncated) = result[0], result[1], result[-3:-1]
            if maker:
                reward = [float(np.float32(-result[2])), float(np.float32(reward))]
            else:
                reward = float(np.float32(reward))
            done = bool(terminated or truncated)
            final_row.append([float(v) for v in np.asarray(obs, np.float32).reshape(-1)]
                             if done else None)
            if done:
                obs, _ = env.reset()
            obs_row.append([float(v) for v in np.asarray(obs, np.float32).reshape(-1)])
            reward_row.append(reward)
            done_row.append(done)
        steps_obs.append(obs_row)
        steps_rewards.append(reward_row)
        steps_done.append(done_row)
        steps_final.append(final_row)
    json.dump({"reset_obs": reset_obs, "obs": steps_obs, "rewards": steps_rewards,
               "done": steps_done, "final_obs": steps_final}, sys.stdout)


if __name__ == "__main__":
    main()
