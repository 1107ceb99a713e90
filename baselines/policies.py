"""The policies that ``baselines.evaluate`` and ``baselines.benchmark`` compare, and how one runs.

A policy spec is one of:

- a path to an SB3 ``model.zip``, its run directory (``runs/NAME``, ``models/reach-dob``) or
  a checkpoint (``runs/NAME/checkpoints/model_<N>_steps.zip``), trained by
  ``baselines.train``: run in the action mode and env configuration of its ``config.json``,
  with its VecNormalize statistics, deterministic actions;
- ``dob``: the analytic DOB controller tracking the task's reference set points at 1 kHz (the
  paper's controller; ``setpoint`` mode); ``dob:MODE`` is the env's DOB reference action in
  another action mode (``dob:dob`` — the outer PD at the agent's rate over the DOB inner
  loop, ``dob:motor`` — the whole DOB at the agent's rate);
- ``fmrlc``: FMRLC tracking the same set points at 1 kHz (``setpoint`` mode).

Every policy runs on the held-out evaluation stream (``seed_stream = "eval"``): episode ``i``
is the first episode of env ``i`` of a batch seeded with the given seed, the same for every
policy whatever its action mode or controller, and never an episode any training run drew.
"""

from __future__ import annotations

import contextlib
import copy
import json
import re
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .common import ACTION_MODES, UsageError


def deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``over`` merged in, nested objects recursively (as the core merges)."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


class Policy:
    """One policy to evaluate: how to build its env and how to act."""

    def __init__(self, spec: str, task: str, default_cfg: dict[str, Any]) -> None:
        self.spec = spec
        self.task = task
        self.model: Any = None
        self.vecnorm_path: Path | None = None
        self.vecnorm_live: Any = None
        self.run_dir: Path | None = None
        self.env_cfg: dict[str, Any] = dict(default_cfg)
        self.algo = "analytic"
        if spec in ("dob", "fmrlc") or spec.startswith(("dob:", "fmrlc:")):
            name, _, mode = spec.partition(":")
            self.kind = name
            if mode and mode not in ACTION_MODES:
                raise UsageError(
                    f"--policy: unknown action mode {mode!r} in {spec!r} (known: {', '.join(ACTION_MODES)})"
                )
            if name == "fmrlc" and mode and mode != "setpoint":
                raise UsageError(f"--policy: {spec!r}: FMRLC tracks set points, so only fmrlc or fmrlc:setpoint")
            self.mode = mode or "setpoint"
            if name == "fmrlc":
                self.env_cfg["controller"] = "fmrlc"
            self.label = spec if mode else f"{name} (1 kHz)"
            return
        self.kind = "learned"
        path = Path(spec)
        if path.is_dir():
            path = path / "model.zip"
        if not path.is_file():
            raise UsageError(
                f"--policy: {spec!r} is neither dob, dob:MODE, fmrlc nor an existing model.zip (or run directory)"
            )
        # A checkpoint (runs/NAME/checkpoints/model_<N>_steps.zip) has its run's config two
        # levels up and its own VecNormalize statistics beside it.
        ck = re.fullmatch(r"model_(\d+)_steps\.zip", path.name)
        run_dir = path.parent.parent if ck and path.parent.name == "checkpoints" else path.parent
        cfg_path = run_dir / "config.json"
        if not cfg_path.is_file():
            raise UsageError(f"--policy: {spec!r} has no config.json beside it (train it with baselines.train)")
        try:
            cfg = json.loads(cfg_path.read_text())
        except json.JSONDecodeError as e:
            raise UsageError(f"--policy: {cfg_path} is not valid JSON: {e}") from None
        if cfg.get("task") != task:
            raise UsageError(f"--policy: {spec!r} was trained on {cfg.get('task')!r}, not {task!r}")
        self.mode = cfg["action_mode"]
        # The training env's own settings first, then what the evaluation sets for everyone.
        self.env_cfg = deep_merge(cfg.get("env_config", {}), default_cfg)
        self.algo = cfg.get("algo", "ppo")
        from stable_baselines3 import PPO, SAC

        try:
            self.model = {"ppo": PPO, "sac": SAC}[self.algo].load(str(path), device="cpu")
        except Exception as e:  # a corrupt or foreign zip
            raise UsageError(f"--policy: cannot load {path} as an SB3 {self.algo} model: {e}") from None
        vn = path.parent / (f"model_vecnormalize_{ck.group(1)}_steps.pkl" if ck else "vecnormalize.pkl")
        if cfg.get("normalize", False):
            if not vn.is_file():
                raise UsageError(f"--policy: {spec!r} was trained with VecNormalize but {vn} is missing")
            self.vecnorm_path = vn
        self.label = f"{self.algo} ({self.mode}) {run_dir.name}" + (f" @{ck.group(1)}" if ck else "")
        self.run_dir = run_dir

    @classmethod
    def live(cls, task: str, mode: str, env_cfg: dict[str, Any], model: Any, vecnorm: Any, label: str) -> Policy:
        """A policy being trained: ``model`` acting through a frozen copy of the training
        ``VecNormalize`` statistics (``vecnorm``, or None) in the training env configuration."""
        p = cls.__new__(cls)
        p.spec, p.task, p.mode, p.label, p.algo, p.kind = label, task, mode, label, "live", "learned"
        p.model, p.vecnorm_path, p.vecnorm_live, p.run_dir = model, None, vecnorm, None
        p.env_cfg = copy.deepcopy(env_cfg)
        return p

    def train_minutes(self) -> float | None:
        """The training wall time of a learned policy's run (``train_summary.json``), minutes."""
        f = self.run_dir / "train_summary.json" if self.run_dir is not None else None
        if f is None or not f.is_file():
            return None
        try:
            wall = json.loads(f.read_text()).get("wall_seconds")
        except json.JSONDecodeError:
            return None
        return float(wall) / 60.0 if isinstance(wall, (int, float)) else None

    def make_env(self, episodes: int, seed: int, overrides: dict[str, Any] | None = None):
        """An SB3 VecEnv of ``episodes`` envs on the held-out stream, with ``overrides`` merged
        over the policy's own env configuration (and its VecNormalize statistics, frozen)."""
        from quadmanip.sb3 import make_vec_env

        cfg = deep_merge(self.env_cfg, overrides or {})
        cfg["seed_stream"] = "eval"
        venv = make_vec_env(self.task, num_envs=episodes, action_mode=self.mode, seed=seed, **cfg)
        if self.vecnorm_path is not None:
            from stable_baselines3.common.vec_env import VecNormalize

            venv = VecNormalize.load(str(self.vecnorm_path), venv)
            venv.training = False
            venv.norm_reward = False
        elif self.vecnorm_live is not None:
            from stable_baselines3.common.vec_env import VecNormalize

            live = self.vecnorm_live
            # The training run's own class (PassthroughVecNormalize keeps its raw entries).
            venv = type(live)(venv, training=False, norm_obs=True, norm_reward=False, clip_obs=live.clip_obs)
            if hasattr(live, "passthrough"):
                venv.passthrough = list(live.passthrough)
            venv.obs_rms = copy.deepcopy(live.obs_rms)
            venv.epsilon = live.epsilon
        return venv

    def act(self, venv: Any, obs: np.ndarray) -> np.ndarray:
        if self.model is not None:
            actions, _ = self.model.predict(obs, deterministic=True)
            return actions
        return venv.unwrapped.reference_actions()


@dataclass
class Rollout:
    """The first episode of every env of one run, sampled at every agent step.

    ``pos_err``/``ori_err`` (m, rad: the true end-effector error to the current goal),
    ``success`` and ``grasp`` (the step's grasp reward was paid) are ``[T, N]``; samples after
    an env's episode ended are NaN (False for the flags). ``stats`` holds each episode's
    ``episode_stats`` row, ``lengths`` its agent steps, ``outcomes`` how it ended.
    """

    dt: float
    pos_err: np.ndarray
    ori_err: np.ndarray
    success: np.ndarray
    grasp: np.ndarray
    stats: dict[str, np.ndarray]
    lengths: np.ndarray
    outcomes: list[str]
    config: dict[str, Any]
    native: Any = field(repr=False, default=None)
    predict_obs: np.ndarray | None = field(repr=False, default=None)


@contextlib.contextmanager
def one_torch_thread(policy: Policy) -> Iterator[None]:
    """Runs a learned policy's ``predict`` on one torch thread, then restores the count.

    For these small networks one thread is as fast as two on an idle machine and many times
    faster on a busy one, where torch's default of one thread per core contends with the
    other work; the actions are the same bits."""
    if policy.model is None:
        yield
        return
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def rollout(policy: Policy, episodes: int, seed: int, overrides: dict[str, Any] | None = None) -> Rollout:
    """Runs the first episode of ``episodes`` envs with ``policy`` to its end."""
    with one_torch_thread(policy):
        return _rollout(policy, episodes, seed, overrides)


def _rollout(policy: Policy, episodes: int, seed: int, overrides: dict[str, Any] | None) -> Rollout:
    from quadmanip.env import EPISODE_FIELDS, TERMINATION_REASONS

    venv = policy.make_env(episodes, seed, overrides)
    base = venv.unwrapped
    native = base._native
    spec = base._spec
    config = json.loads(native.config_json())
    grasp_col = list(spec["reward_terms"]).index("grasp")
    max_steps = int(spec["max_steps"])
    n = episodes
    pos = np.full((max_steps, n), np.nan)
    ori = np.full((max_steps, n), np.nan)
    succ = np.zeros((max_steps, n), dtype=bool)
    grasp = np.zeros((max_steps, n), dtype=bool)
    stats = np.full((n, len(EPISODE_FIELDS)), np.nan)
    lengths = np.zeros(n, dtype=int)
    outcomes = [""] * n
    live = np.ones(n, dtype=bool)
    obs = venv.reset()
    first_obs = np.array(obs[:1], copy=True)
    k = 0
    while live.any() and k < max_steps:
        actions = policy.act(venv, obs)
        obs, _, dones, infos = venv.step(actions)
        out = base.last_outputs  # this step's outputs, no further call into the batch
        pos[k, live] = out["pos_err"][live]
        ori[k, live] = out["ori_err"][live]
        succ[k, live] = out["success"][live]
        grasp[k, live] = out["reward_terms"][live, grasp_col] > 0
        for i in np.flatnonzero(dones & live):
            st = infos[i]["episode_stats"]
            stats[i] = [st[f] for f in EPISODE_FIELDS]
            lengths[i] = k + 1
            reason = infos[i].get("termination_reason")
            outcomes[i] = reason if reason in TERMINATION_REASONS else "truncated"
            live[i] = False
        k += 1
    venv.close()
    return Rollout(
        dt=float(spec["control_dt"]),
        pos_err=pos[:k],
        ori_err=ori[:k],
        success=succ[:k],
        grasp=grasp[:k],
        stats={f: stats[:, j] for j, f in enumerate(EPISODE_FIELDS)},
        lengths=lengths,
        outcomes=outcomes,
        config=config,
        native=native,
        predict_obs=first_obs,
    )


def median_block_time(f: Any, calls: int, blocks: int = 5) -> float:
    """Median over ``blocks`` blocks of the mean wall time (s) of ``calls`` calls of ``f``."""
    times = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(calls):
            f()
        times.append((time.perf_counter() - t0) / calls)
    return float(np.median(times))


def compute_cost(policy: Policy, run: Rollout, calls: int = 2000) -> dict[str, Any]:
    """What the policy needs per agent step for one env on one thread, measured the same way
    for every policy (median of 5 blocks of calls): its control-rate decision — SB3
    ``predict`` on one observation, or the analytic reference in Rust — plus the
    physics-rate controller calls its action mode runs (the DOB inner loop in ``dob`` mode,
    the tracking controller in ``setpoint`` mode)."""
    cost = json.loads(run.native.reference_cost_json(0, calls))
    inner_us = cost["inner_calls"] * cost["inner_call_ns"] / 1e3
    if policy.model is not None:
        obs = run.predict_obs
        with one_torch_thread(policy):
            decision_us = 1e6 * median_block_time(
                lambda: policy.model.predict(obs, deterministic=True), max(calls // 10, 50)
            )
        what = "SB3 predict() on one observation"
    else:
        decision_us = cost["decision_ns"] / 1e3
        what = "the analytic reference's control-rate decision (Rust)"
    return {
        "compute_us_per_action": decision_us + inner_us,
        "decision_us": decision_us,
        "inner_calls_per_action": cost["inner_calls"],
        "inner_call_ns": cost["inner_call_ns"],
        "compute_note": f"{what} {decision_us:.2f} us + {cost['inner_calls']} x {cost['inner_call_ns']:.0f} ns physics-rate calls",
    }
