"""Episode metrics of the benchmark and the evaluation, defined once.

Every metric is computed from a :class:`~baselines.policies.Rollout` (the true end-effector
error sampled at every agent step, and the core's episode statistics), per episode, then
aggregated over episodes with a bootstrap 95 % interval:

- ``success``: the task's own criterion on the true state (the core's flag);
- ``time_to_success_s``: when the task first counted as succeeded (successful episodes);
- ``steady_pos_err_mm`` / ``steady_ori_err_deg``: the error averaged over the last
  ``STEADY_S`` = 2 s of the episode — the full horizon, since the benchmark never ends an
  episode on success; an episode that failed early (crash, tilt, …) counts with its last 2 s
  before the failure;
- ``settling_time_s``: the last exit from the ``BAND`` (2 cm, 5°) — the time of the first
  sample after it, counted from when the last goal was set (the start on ``Reach-v1``, the
  carry on ``PickPlace-v1``, the last segment on ``Track-v1``); episodes that end outside the
  band have none (counted apart). ``time_to_success_s`` has no value on ``Track-v1`` and
  ``Trajectory-v0``, whose success is judged at the end;
- ``overshoot_mm``: the largest excursion beyond the goal along the direction the end-effector
  came from (the core's ``overshoot``);
- ``effort_above_hover_rms``: RMS of the applied inputs minus the hover inputs (N, N·m);
- ``chattering_tv_per_s``: total variation of the applied inputs per second.

``mean`` and ``p95`` are the core's (``quadmanip_core::eval::summary`` through
``quadmanip._native``): the one definition that ``quadmanip eval`` uses too — the finite values
only, the percentile interpolating linearly like numpy's default.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from quadmanip import _native

from .policies import Rollout

STEADY_S = 2.0
BAND = (0.02, math.radians(5.0))
RECOVERY_BAND_M = 0.01
BOOTSTRAP_SEED = 20251215


def _values(x: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64).ravel())


def p95(x: np.ndarray) -> float:
    """The 95th percentile of the finite values (NaN if none), as ``quadmanip eval`` computes it."""
    return _native.percentile(_values(x), 95.0)


def mean(x: np.ndarray) -> float:
    """The mean of the finite values (NaN if none), as ``quadmanip eval`` computes it."""
    return _native.mean(_values(x))


def last_goal(task: str, run: Rollout) -> tuple[np.ndarray, np.ndarray]:
    """Per episode, the first sample that measures the error to its last goal, and the time
    that goal was set (s). Sample ``k`` is taken at the end of agent step ``k + 1``, at
    ``(k + 1)·dt``."""
    n = run.pos_err.shape[1]
    first = np.zeros(n, dtype=int)
    if task.startswith("Track"):
        last = max(seg["start"] for seg in run.config["track"]["scenario"]["segments"])
        first[:] = max(0, round(last / run.dt) - 1)
    elif task.startswith("PickPlace"):
        hold = round(run.config["pick_place"]["carry_delay"] / run.dt)
        for i in range(n):
            g = np.flatnonzero(run.grasp[: int(run.lengths[i]) or None, i])
            if g.size:
                first[i] = g[0] + hold
    set_at = np.where(first > 0, (first + 1) * run.dt, 0.0)
    return first, set_at


def episode_metrics(run: Rollout, task: str) -> dict[str, np.ndarray]:
    """Per-episode metrics of a run of ``task`` (one value per env; NaN where a metric has
    no value)."""
    n = run.pos_err.shape[1]
    first, set_at = last_goal(task, run)
    judged_at_end = task.startswith(("Track", "Trajectory"))  # success judged at the time limit
    steady_n = max(1, int(round(STEADY_S / run.dt)))
    out: dict[str, np.ndarray] = {
        k: np.full(n, np.nan)
        for k in ("time_to_success_s", "steady_pos_err_mm", "steady_ori_err_deg", "settling_time_s")
    }
    for i in range(n):
        length = int(run.lengths[i]) or run.pos_err.shape[0]
        pos = run.pos_err[:length, i]
        ori = run.ori_err[:length, i]
        hit = np.flatnonzero(run.success[:length, i])
        if hit.size and not judged_at_end:
            out["time_to_success_s"][i] = (hit[0] + 1) * run.dt
        out["steady_pos_err_mm"][i] = 1e3 * float(np.mean(pos[-steady_n:]))
        out["steady_ori_err_deg"][i] = math.degrees(float(np.mean(ori[-steady_n:])))
        g = min(int(first[i]), length - 1)
        outside = g + np.flatnonzero((pos[g:] >= BAND[0]) | (ori[g:] >= BAND[1]))
        if outside.size == 0:
            out["settling_time_s"][i] = (g + 1) * run.dt - set_at[i]
        elif outside[-1] < length - 1:
            out["settling_time_s"][i] = (outside[-1] + 2) * run.dt - set_at[i]
    st = run.stats
    out["success"] = st["success"] > 0.5
    out["overshoot_mm"] = 1e3 * st["overshoot"]
    out["effort_above_hover_rms"] = st["effort_above_hover_rms"]
    out["chattering_tv_per_s"] = st["chattering"]
    return out


def bootstrap_ci(
    values: np.ndarray, stat: Callable[[np.ndarray], float], reps: int, rng: np.random.Generator
) -> list[float]:
    """Percentile bootstrap 95 % interval of ``stat`` over the finite ``values``."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return [math.nan, math.nan]
    idx = rng.integers(0, v.size, size=(reps, v.size))
    draws = np.array([stat(v[row]) for row in idx])
    lo, hi = _native.percentile(_values(draws), 2.5), _native.percentile(_values(draws), 97.5)
    return [float(lo), float(hi)]


# name -> (per-episode metric, statistic over episodes)
SUMMARY: dict[str, tuple[str, Callable[[np.ndarray], float]]] = {
    "success_rate": ("success", mean),
    "time_to_success_s_mean": ("time_to_success_s", mean),
    "steady_pos_err_mm_mean": ("steady_pos_err_mm", mean),
    "steady_pos_err_mm_p95": ("steady_pos_err_mm", p95),
    "steady_ori_err_deg_mean": ("steady_ori_err_deg", mean),
    "steady_ori_err_deg_p95": ("steady_ori_err_deg", p95),
    "settling_time_s_mean": ("settling_time_s", mean),
    "overshoot_mm_mean": ("overshoot_mm", mean),
    "effort_above_hover_rms": ("effort_above_hover_rms", mean),
    "chattering_tv_per_s": ("chattering_tv_per_s", mean),
}


def summarize(per_episode: dict[str, np.ndarray], reps: int) -> dict[str, Any]:
    """Every summary metric with its bootstrap 95 % interval (``<name>_ci``)."""
    rng = np.random.default_rng(BOOTSTRAP_SEED)
    out: dict[str, Any] = {}
    for name, (metric, stat) in SUMMARY.items():
        v = per_episode[metric].astype(float)
        out[name] = stat(v)
        out[f"{name}_ci"] = bootstrap_ci(v, stat, reps, rng) if reps > 0 else [math.nan, math.nan]
    out["settled_episodes"] = int(np.isfinite(per_episode["settling_time_s"]).sum())
    out["successful_episodes"] = int(per_episode["success"].sum())
    return out


def transient(pos_err: np.ndarray, event: int, end: int, dt: float) -> tuple[float, float]:
    """Peak deviation (m) over the samples from ``event`` up to ``end`` (exclusive), and the
    time from the event to the last exit from the 1 cm band there (NaN if it ends outside) —
    the definition of ``quadmanip paper``'s pick/release summary."""
    w = pos_err[event:end]
    w = w[np.isfinite(w)]
    if w.size == 0:
        return math.nan, math.nan
    peak = float(w.max())
    outside = np.flatnonzero(w >= RECOVERY_BAND_M)
    if outside.size == 0:
        return peak, 0.0
    if outside[-1] == w.size - 1:
        return peak, math.nan
    return peak, float((outside[-1] + 1) * dt)
