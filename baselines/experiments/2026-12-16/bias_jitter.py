"""Bias vs jitter of a policy's steady error on Reach-v1 (held-out episodes, seed 0).

Usage: ``PYTHONPATH=. python baselines/experiments/2026-12-16/bias_jitter.py POLICY [N]``
(``POLICY`` as ``baselines.benchmark --policy``). Over the last 2 s of each full-horizon
episode (the benchmark's steady window) it splits the measured goal error vector
``(dx_goal, dy_goal, dz_goal)`` into its mean (the bias: what integral action removes) and the
RMS about that mean (the jitter), each averaged over the episodes; then the same per ζ
channel (``dX_goal_q … dtheta2_goal_q``: body position in mm, yaw and joints in mrad), which
shows which degree of freedom makes the error, and the actions' RMS about their mean."""

import sys

import numpy as np

from baselines.benchmark import full_horizon
from baselines.policies import Policy, one_torch_thread

spec = sys.argv[1]
n = int(sys.argv[2]) if len(sys.argv) > 2 else 50
p = Policy(spec, "Reach-v1", {})
venv = p.make_env(n, 0, full_horizon("Reach-v1"))
base = venv.unwrapped
names = list(base._spec["obs_names"])
ix = [names.index(k) for k in ("dx_goal", "dy_goal", "dz_goal")]
zeta_names = ["dX_goal_q", "dY_goal_q", "dZ_goal_q", "dpsi_goal_q", "dtheta1_goal_q", "dtheta2_goal_q"]
iz = [names.index(k) for k in zeta_names]
obs = venv.reset()
T = int(base._spec["max_steps"])
hist = []
zhist = []
ahist = []
logstd = None
if p.model is not None:
    logstd = p.model.policy.log_std.detach().numpy()
with one_torch_thread(p):
    for k in range(T):
        a = p.act(venv, obs)
        obs, _, d, _ = venv.step(a)
        raw = venv.get_original_obs() if hasattr(venv, "get_original_obs") else obs
        if k < T - 1:
            hist.append(raw[:, ix].copy())
            zhist.append(raw[:, iz].copy())
            ahist.append(np.asarray(a, dtype=np.float64).copy())
h = np.array(hist)[-100:]  # last 2 s
mean_vec = h.mean(0)
bias = np.linalg.norm(mean_vec, axis=1)
jit = np.sqrt(((h - mean_vec) ** 2).sum(2).mean(0))
err = np.linalg.norm(h, axis=2).mean(0)
print(spec, "log_std", logstd)
print(
    f"steady |e| mean {1e3 * err.mean():.2f} mm; bias |mean e| {1e3 * bias.mean():.2f} mm; jitter rms {1e3 * jit.mean():.2f} mm"
)
print(
    "bias per axis mean abs (mm)",
    np.round(1e3 * np.abs(mean_vec).mean(0), 2),
    "signed mean",
    np.round(1e3 * mean_vec.mean(0), 2),
)
z = np.array(zhist)[-100:]
acts = np.array(ahist)[-100:]
print("zeta channels", [k.removesuffix("_goal_q") for k in zeta_names])
print("  bias   (mm, mrad)", np.round(1e3 * np.abs(z.mean(0)).mean(0), 2))
print("  jitter (mm, mrad)", np.round(1e3 * z.std(0).mean(0), 2))
print("action RMS about its mean", np.round(acts.std(0).mean(0), 3))
