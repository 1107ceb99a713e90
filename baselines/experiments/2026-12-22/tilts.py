"""Where a motor-level Reach policy fails: its failure rate on many validation episodes, per
checkpoint, and what the failed episodes had in common (session 19).

    PYTHONPATH=. python baselines/experiments/2026-12-22/tilts.py RUN --episodes 1000 --seed 2 \\
        [--steps 11999232,12999168]   # checkpoints of RUN/checkpoints; 0 or none: RUN/model.zip
    PYTHONPATH=. python baselines/experiments/2026-12-22/tilts.py RUN --episodes 100 --seed 0 --replay 43

Episodes of the evaluation stream with ``--seed`` (keep it apart from the benchmark's 0 and the
learning curve's 1), the benchmark's task definition (``full_horizon``), deterministic actions.
Per checkpoint: success, failed (terminated) episodes, mean steady error; then over the first
3 s of each episode whether the principal ``rz_err`` or ``dpsi_goal_q`` jumped by more than 3 rad
between two agent steps (the wrap at ±π), the largest yaw rate and tilt, and the failure rate
with and without such a jump. ``--replay EP``: episode EP of those step by step instead (with
``--episodes 100 --seed 0``, the benchmark's held-out episode EP): every fifth agent step's goal
errors, roll, joint 1 and the clipped action, then the episode's largest joint and roll rates
and tilt (session 20's figures for episode 43).
"""

from __future__ import annotations

import argparse

import numpy as np

from baselines.benchmark import full_horizon
from baselines.curve import measure
from baselines.policies import Policy

TASK = "Reach-v1"


def flips(policy: Policy, episodes: int, seed: int, steps: int = 150) -> str:
    ov = full_horizon(TASK)
    venv = policy.make_env(episodes, seed, ov)
    base = venv.unwrapped
    names = list(base._spec["obs_names"])
    cols = [names.index(n) for n in ("dpsi_goal_q", "rz_err", "dpsi", "phi", "theta")]
    rec = np.full((steps, episodes, len(cols)), np.nan)
    live = np.ones(episodes, dtype=bool)
    fail = np.zeros(episodes, dtype=bool)
    obs = venv.reset()
    for k in range(steps):
        obs, _, dones, infos = venv.step(policy.act(venv, obs))
        rec[k, live] = base.last_outputs["obs"][live][:, cols]
        for i in np.flatnonzero(dones & live):
            fail[i] = infos[i].get("termination_reason") not in (None, "success", "truncated")
            live[i] = False
    venv.close()
    jump = np.nanmax(np.abs(np.diff(rec[:, :, :2], axis=0)), axis=(0, 2)) > 3.0
    rate = np.nanmax(np.abs(rec[:, :, 2]), axis=0)
    tilt = np.nanmax(np.hypot(rec[:, :, 3], rec[:, :, 4]), axis=0)
    p = lambda m: f"{fail[m].mean():.4f}" if m.any() else "-"  # noqa: E731
    lines = [
        f"  wrap jumps in {jump.sum()} episodes; P(fail | jump) {p(jump)}, P(fail | none) {p(~jump)}",
        "  failed: "
        + ", ".join(f"{i} (yaw rate {rate[i]:.2f} rad/s, tilt {tilt[i]:.2f})" for i in np.flatnonzero(fail)),
    ]
    return "\n".join(lines)


def replay(policy: Policy, episodes: int, seed: int, ep: int, every: int = 5) -> str:
    venv = policy.make_env(episodes, seed, full_horizon(TASK))
    base = venv.unwrapped
    names = list(base._spec["obs_names"])
    shown = ["dX_goal_q", "dY_goal_q", "dZ_goal_q", "dpsi_goal_q", "dtheta1_goal_q", "phi", "dphi", "theta1", "dtheta1"]
    cols = [names.index(n) for n in shown]
    rates = [names.index(n) for n in ("dtheta1", "dtheta2", "dphi")]
    tilt_cols = [names.index(n) for n in ("phi", "theta")]
    lines, peak, tilt, end = [], np.zeros(3), 0.0, "running at the horizon"
    obs = venv.reset()
    for k in range(int(base._spec["max_steps"])):
        act = policy.act(venv, obs)
        raw = base.last_outputs["obs"][ep]
        peak = np.maximum(peak, np.abs(raw[rates]))
        tilt = max(tilt, float(np.hypot(*raw[tilt_cols])))
        if k % every == 0:
            entries = " ".join(f"{names[c]} {raw[c]:+.2f}" for c in cols)
            action = ", ".join(f"{a:+.2f}" for a in np.clip(act[ep], -1, 1))
            lines.append(f"  {k:3d}: {entries}; action [{action}]")
        obs, _, dones, infos = venv.step(act)
        if dones[ep]:
            end = f"ended at step {k}: {infos[ep].get('termination_reason')}"
            break
    venv.close()
    lines.append(
        f"  episode {ep} {end}; largest |dtheta1| {peak[0]:.2f}, |dtheta2| {peak[1]:.2f}, "
        f"|dphi| {peak[2]:.2f} rad/s, tilt {tilt:.2f} rad"
    )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--steps", default="0")
    ap.add_argument("--flips", action="store_true", help="also the wrap-jump statistics")
    ap.add_argument("--replay", type=int, default=None, metavar="EP", help="episode EP step by step instead")
    args = ap.parse_args()
    for st in (int(s) for s in args.steps.split(",")):
        path = f"{args.run}/checkpoints/model_{st}_steps.zip" if st else f"{args.run}/model.zip"
        policy = Policy(path, TASK, full_horizon(TASK))
        if args.replay is not None:
            print(f"{st or 'final'}:\n{replay(policy, args.episodes, args.seed, args.replay)}", flush=True)
            continue
        m = measure(policy, args.episodes, args.seed)
        print(
            f"{st or 'final'}: success {m['success_rate']:.4f}, failed {m['failed_episodes']}, "
            f"steady {m['steady_pos_err_mm_mean']:.3f} mm (p95 {m['steady_pos_err_mm_p95']:.3f})",
            flush=True,
        )
        if args.flips:
            print(flips(policy, args.episodes, args.seed), flush=True)


if __name__ == "__main__":
    main()
