"""One held-out Reach-v1 episode of a policy, traced: the observation's named entries and the
action, every ``EVERY`` agent steps, on the benchmark's episodes (seed 0, full horizon).

Usage: ``PYTHONPATH=. python baselines/experiments/2026-12-17/probe.py POLICY EPISODE [EVERY]
[ENTRY ...]`` (``POLICY`` as ``baselines.benchmark --policy``; default entries: the body pose and
velocity; e.g. ``int_*`` ``fine_*`` for the error integral and the fine errors). Gives back the
session-15 traces of episodes 85 (the joint-1 swing and the roll to the tilt limit) and 28
(joint 2's limit cycle): the start's ζ goal errors, then one line per traced step, and the
episode's end with its termination reason."""

import fnmatch
import sys

import numpy as np

from baselines.benchmark import full_horizon
from baselines.policies import Policy, one_torch_thread

spec, ep = sys.argv[1], int(sys.argv[2])
every = int(sys.argv[3]) if len(sys.argv) > 3 else 5
patterns = sys.argv[4:] or ["X", "Y", "Z", "phi", "theta", "sin_psi", "cos_psi", "theta1", "theta2", "vX", "vY", "vZ"]
p = Policy(spec, "Reach-v1", {})
venv = p.make_env(100, 0, full_horizon("Reach-v1"))
names = list(venv.unwrapped._spec["obs_names"])
show = [n for n in names if any(fnmatch.fnmatchcase(n, pat) for pat in patterns)]
obs = venv.reset()
start = venv.get_original_obs()[ep]
print({n: round(float(start[names.index(n)]), 3) for n in names if n.startswith("d") and n.endswith("_goal_q")})
with one_torch_thread(p):
    for k in range(int(venv.unwrapped._spec["max_steps"])):
        a = p.act(venv, obs)
        obs, _, done, info = venv.step(a)
        if k % every == 0 or done[ep]:
            row = venv.get_original_obs()[ep]
            print(k, " ".join(f"{n}={row[names.index(n)]:+.3f}" for n in show), "a =", np.round(a[ep], 2))
        if done[ep]:
            stats = info[ep].get("episode_stats", {})
            print("end:", info[ep].get("termination_reason"), "final_pos_err", stats.get("final_pos_err"))
            break
