"""The ζ goal errors and the actions around PickPlace-v1's grasp or release (session 14).

``python baselines/experiments/2026-12-17/trace.py POLICY [SETTLE_S] [pick|release] [--heading]``
(from the repo root): 50 held-out episodes with the goal held 2 s at the grasp pose and the
reference waiting SETTLE_S (default 3) within its tolerance before it closes or opens; per
agent step from the event, the end-effector error (mean), the RMS over episodes of each ζ goal
error (``--heading``: X/Y in the heading frame, for policies that observe it) and of each
action's change since 3 steps before the event.
"""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))
from baselines.benchmark import full_horizon
from baselines.policies import Policy, deep_merge

spec = sys.argv[1]
settle = float(sys.argv[2]) if len(sys.argv) > 2 and sys.argv[2][0].isdigit() else 3.0
EVENT = next((a for a in sys.argv[2:] if a in ("pick", "release")), "pick")
task = "PickPlace-v1"
p = Policy(spec, task, {})
over = deep_merge(full_horizon(task), {"pick_place": {"carry_delay": 2.0, "reference_settle_time": settle}})
N = 50
venv = p.make_env(N, 0, over)
base = venv.unwrapped
names = list(base._spec["obs_names"])
ix = {n: i for i, n in enumerate(names)}
HEADING = "--heading" in sys.argv
ch = [
    "h_dX_goal_q" if HEADING else "dX_goal_q",
    "h_dY_goal_q" if HEADING else "dY_goal_q",
    "dZ_goal_q",
    "dpsi_goal_q",
    "dtheta1_goal_q",
    "dtheta2_goal_q",
]
obs = venv.reset()
T = int(base._spec["max_steps"])
raw_hist, act_hist, pos_hist = [], [], []
import torch  # noqa: E402

torch.set_num_threads(1)
for _k in range(T):
    a = p.act(venv, obs)
    raw = venv.get_original_obs() if hasattr(venv, "get_original_obs") else obs
    raw_hist.append(np.array(raw))
    act_hist.append(np.array(a))
    obs, _, dones, infos = venv.step(a)
    pos_hist.append(base.last_outputs["pos_err"].copy())
raw = np.array(raw_hist)
act = np.array(act_hist)
pos = np.array(pos_hist)
held = raw[:, :, ix["payload_held"]]
cfg = json.loads(base._native.config_json())
print("scale", cfg["actions"].get("residual_scale"))
rows = []
for i in range(N):
    g = np.flatnonzero(held[:, i] > 0.5)
    if not g.size:
        continue
    g0 = g[0]
    if EVENT == "release":
        r = np.flatnonzero(held[g0:, i] < 0.5)
        if not r.size:
            continue
        g0 = g0 + r[0]
    rows.append((i, g0))
lag = list(range(-2, 40, 2))
print(EVENT, "step median", np.median([g for _, g in rows]))
hdr = (
    "lag  pos_mm "
    + " ".join(f"{c[1:-7]:>8}" for c in ch)
    + " | act "
    + " ".join(f"a{j}".rjust(6) for j in range(act.shape[-1]))
)
print(hdr)
for L in lag:
    e = np.array([raw[g0 + L, i, [ix[c] for c in ch]] for i, g0 in rows if g0 + L < T])
    aa = np.array([act[g0 + L, i] - act[g0 - 3, i] for i, g0 in rows if g0 + L < T])
    pp = np.array([pos[g0 + L, i] for i, g0 in rows if g0 + L < T])
    em = np.sqrt((e**2).mean(0))
    print(
        f"{L:+4d} {1e3 * pp.mean():7.1f} "
        + " ".join(f"{1e3 * v:8.2f}" for v in em)
        + " | "
        + " ".join(f"{v:+6.2f}" for v in np.sqrt((aa**2).mean(0)))
    )
