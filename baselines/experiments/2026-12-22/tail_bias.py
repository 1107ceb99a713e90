"""Where a Track-v1 residual policy's steady error sits (session 24).

``python baselines/experiments/2026-12-22/tail_bias.py POLICY [NOISE_SCALE]`` (from the repo
root): 16 held-out episodes of the benchmark's Track-v1 (full horizon), noise scaled by
NOISE_SCALE (default 1) as the benchmark's sweep scales it; over the last 2 s, the mean and RMS of each ζ goal error and the
mean of each action channel, and the end-effector error, to tell a constant offset (a mean
action the loop turns into a set-point error) from jitter.
"""

import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))
from baselines.benchmark import _noise, full_horizon
from baselines.policies import Policy, deep_merge

spec = sys.argv[1]
noise = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
task = "Track-v1"
p = Policy(spec, task, {})
fh = full_horizon(task)
over = deep_merge(fh, _noise(noise, fh["noise"]))  # as the benchmark's noise_scale sweep
N = 16
venv = p.make_env(N, 0, over)
base = venv.unwrapped
names = list(base._spec["obs_names"])
ix = {n: i for i, n in enumerate(names)}
ch = ["dX_goal_q", "dY_goal_q", "dZ_goal_q", "dpsi_goal_q", "dtheta1_goal_q", "dtheta2_goal_q"]
torch.set_num_threads(1)
obs = venv.reset()
T = int(base._spec["max_steps"])
tail = int(2.0 * T / 70.0)
raw_hist, act_hist, pos_hist = [], [], []
for _k in range(T):
    a = p.act(venv, obs)
    raw = venv.get_original_obs() if hasattr(venv, "get_original_obs") else obs
    if _k >= T - tail:
        raw_hist.append(np.array(raw))
        act_hist.append(np.array(a))
    obs, _, _, _ = venv.step(a)
    if _k >= T - tail:
        pos_hist.append(base.last_outputs["pos_err"].copy())
raw = np.array(raw_hist)
act = np.array(act_hist)
pos = np.array(pos_hist)
e = raw[:, :, [ix[c] for c in ch]]
print(f"{spec} noise x{noise}: end-effector error over the last 2 s {1e3 * pos.mean():.2f} mm")
print("goal error   mean over steps and episodes (mm or mrad), per-episode |mean| (mean), RMS")
for j, c in enumerate(ch):
    per_ep = e[:, :, j].mean(0)
    print(
        f"{c:>16} {1e3 * e[:, :, j].mean():+8.2f} {1e3 * np.abs(per_ep).mean():8.2f} {1e3 * np.sqrt((e[:, :, j] ** 2).mean()):8.2f}"
    )
print("action mean per channel:", " ".join(f"{v:+.4f}" for v in act.mean((0, 1))))
print("action |per-episode mean|:", " ".join(f"{v:.4f}" for v in np.abs(act.mean(0)).mean(0)))
print("action std over steps:   ", " ".join(f"{v:.4f}" for v in act.std(0).mean(0)))
