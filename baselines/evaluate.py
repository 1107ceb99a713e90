"""Evaluate policies side by side on fixed seeds: learned (SB3 ``model.zip``) vs DOB vs FMRLC.

    python -m baselines.evaluate --task Reach-v0 --episodes 100 --seed 0 \\
        --policy runs/reach-ppo/model.zip --policy dob --policy fmrlc [--json] [--out DIR]

Policies:
- a path to an SB3 ``model.zip`` (or its run directory), trained by ``baselines.train``: run in
  the action mode and env configuration of its ``config.json``, with its VecNormalize
  statistics, deterministic actions;
- ``dob``: the analytic DOB controller tracking the reference set points at 1 kHz (the
  paper's controller; ``setpoint`` mode); ``dob:MODE`` is the env's DOB reference action in
  another action mode (``dob:dob`` — the outer PD at the agent's rate over the DOB inner loop,
  ``dob:motor`` — the whole DOB at the agent's rate);
- ``fmrlc``: FMRLC tracking the same set points at 1 kHz (``setpoint`` mode).

Episode ``i`` of every policy starts from the same state with the same goal: env ``i`` of a
batch seeded with ``--seed`` (initial conditions do not depend on the action mode or the
controller). Reported per policy: success rate, final position and orientation error (mean,
p95), settling time (mean over the episodes that settled), control effort (RMS of the applied
``F1..F4, tau1, tau2``), chattering (total variation of the applied inputs per second),
compute time per action, return and length. ``--out`` writes ``episodes.csv`` (one row per
policy and episode), ``summary.json`` and ``evaluation.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .common import ACTION_MODES, UsageError, cli_main, json_object, task_name, write_json

PROG = "python -m baselines.evaluate"
CONTROL_HZ = 50.0
PHYSICS_HZ = 1000.0


class Policy:
    """One policy to evaluate: how to build its env and how to act."""

    def __init__(self, spec: str, task: str, default_cfg: dict[str, Any]) -> None:
        self.spec = spec
        self.task = task
        self.model = None
        self.vecnorm_path: Path | None = None
        self.env_cfg: dict[str, Any] = dict(default_cfg)
        self.controller_ns: float | None = None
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
        self.env_cfg.update(cfg.get("env_config", {}))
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
        self.label = f"{cfg.get('algo', 'ppo')} ({self.mode}) {run_dir.name}" + (f" @{ck.group(1)}" if ck else "")


def make_env(policy: Policy, episodes: int, seed: int):
    from quadmanip.sb3 import make_vec_env

    venv = make_vec_env(policy.task, num_envs=episodes, action_mode=policy.mode, seed=seed, **policy.env_cfg)
    if policy.vecnorm_path is not None:
        from stable_baselines3.common.vec_env import VecNormalize

        venv = VecNormalize.load(str(policy.vecnorm_path), venv)
        venv.training = False
        venv.norm_reward = False
    return venv


def controller_ns(kind: str) -> float:
    """Mean time of one controller call (ns), measured in Rust over the paper scenario."""
    import quadmanip

    summary, _, _ = quadmanip.paper_scenario(kind, noise=True, seed=0, log_hz=1.0)
    return float(summary["mean_controller_ns"])


def run_policy(policy: Policy, episodes: int, seed: int) -> dict[str, Any]:
    venv = make_env(policy, episodes, seed)
    base = venv.unwrapped
    obs = venv.reset()
    rows: list[dict[str, Any] | None] = [None] * episodes
    predict_s = 0.0
    predict_calls = 0
    while any(r is None for r in rows):
        if policy.model is not None:
            t0 = time.perf_counter()
            actions, _ = policy.model.predict(obs, deterministic=True)
            predict_s += time.perf_counter() - t0
            predict_calls += 1
        else:
            actions = base.reference_actions()
        obs, _, dones, infos = venv.step(actions)
        for i in np.flatnonzero(dones):
            if rows[i] is None:
                st = infos[i]["episode_stats"]
                rows[i] = {
                    "episode": int(i),
                    "success": bool(st["success"] > 0.5),
                    "final_pos_err_mm": 1e3 * st["final_pos_err"],
                    "final_ori_err_deg": math.degrees(st["final_ori_err"]),
                    "settling_time_s": st["settling_time"],
                    "effort_rms": st["effort_rms"],
                    "chattering": st["chattering"],
                    "return": st["return"],
                    "length": int(st["length"]),
                    "outcome": infos[i].get("termination_reason") or "truncated",
                }
    venv.close()
    if policy.model is not None:
        compute_us = 1e6 * predict_s / max(predict_calls, 1) / episodes
        compute_note = "predict() per env (batched, CPU)"
    else:
        kind = "fmrlc" if policy.kind == "fmrlc" else "dob"
        ns = controller_ns(kind)
        calls = PHYSICS_HZ / CONTROL_HZ if policy.mode in ("setpoint", "dob") else 1.0
        compute_us = ns * calls / 1e3
        compute_note = f"{calls:.0f} controller calls x {ns:.0f} ns"
    ep = [r for r in rows if r is not None]
    col = lambda k: np.array([r[k] for r in ep], dtype=float)  # noqa: E731
    settle = col("settling_time_s")
    settle = settle[np.isfinite(settle)]
    outcomes: dict[str, int] = {}
    for r in ep:
        outcomes[r["outcome"]] = outcomes.get(r["outcome"], 0) + 1
    return {
        "policy": policy.label,
        "spec": policy.spec,
        "action_mode": policy.mode,
        "episodes": len(ep),
        "success_rate": float(col("success").mean()),
        "final_pos_err_mm_mean": float(col("final_pos_err_mm").mean()),
        "final_pos_err_mm_p95": float(np.percentile(col("final_pos_err_mm"), 95)),
        "final_ori_err_deg_mean": float(col("final_ori_err_deg").mean()),
        "final_ori_err_deg_p95": float(np.percentile(col("final_ori_err_deg"), 95)),
        "settling_time_s_mean": float(settle.mean()) if settle.size else None,
        "settled_episodes": int(settle.size),
        "effort_rms_mean": float(col("effort_rms").mean()),
        "chattering_mean": float(col("chattering").mean()),
        "compute_us_per_action": compute_us,
        "compute_note": compute_note,
        "return_mean": float(col("return").mean()),
        "length_mean": float(col("length").mean()),
        "outcomes": outcomes,
        "rows": ep,
    }


def table(results: list[dict[str, Any]], task: str, episodes: int, seed: int) -> str:
    head = ["policy", "success", "pos err mm", "p95", "ori err deg", "p95", "settle s", "effort", "chatter", "us/action"]
    lines = [f"{task}: {episodes} fixed-seed episodes (seed {seed})"]
    rows = []
    for r in results:
        st = r["settling_time_s_mean"]
        rows.append(
            [
                r["policy"],
                f"{100 * r['success_rate']:.1f} %",
                f"{r['final_pos_err_mm_mean']:.1f}",
                f"{r['final_pos_err_mm_p95']:.1f}",
                f"{r['final_ori_err_deg_mean']:.2f}",
                f"{r['final_ori_err_deg_p95']:.2f}",
                "-" if st is None else f"{st:.2f}",
                f"{r['effort_rms_mean']:.3f}",
                f"{r['chattering_mean']:.2f}",
                f"{r['compute_us_per_action']:.1f}",
            ]
        )
    widths = [max(len(h), *(len(row[k]) for row in rows)) for k, h in enumerate(head)]
    fmt = lambda cells: "  ".join(c.ljust(w) if k == 0 else c.rjust(w) for k, (c, w) in enumerate(zip(cells, widths)))  # noqa: E731
    lines.append(fmt(head))
    lines.append("  ".join("-" * w for w in widths))
    lines += [fmt(row) for row in rows]
    for r in results:
        lines.append(f"  {r['policy']}: outcomes {r['outcomes']}; compute = {r['compute_note']}")
    return "\n".join(lines)


def plot(results: list[dict[str, Any]], path: Path, task: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    names = [r["policy"] for r in results]
    x = np.arange(len(results))
    axes[0].bar(x, [100 * r["success_rate"] for r in results], color="tab:green")
    axes[0].set_ylabel("success rate (%)")
    axes[0].set_ylim(0, 105)
    for r in results:
        e = np.array([row["final_pos_err_mm"] for row in r["rows"]])
        axes[1].hist(np.clip(e, 0, 100), bins=30, range=(0, 100), histtype="step", label=r["policy"])
    axes[1].set_xlabel("final position error (mm, clipped at 100)")
    axes[1].legend(fontsize=7)
    axes[2].bar(x, [r["effort_rms_mean"] for r in results], color="tab:blue")
    axes[2].set_ylabel("effort RMS")
    axes[3].bar(x, [r["chattering_mean"] for r in results], color="tab:red")
    axes[3].set_ylabel("chattering (TV/s)")
    for ax in (axes[0], axes[2], axes[3]):
        ax.set_xticks(x, names, rotation=20, ha="right", fontsize=7)
    fig.suptitle(f"{task}: learned vs analytic controllers")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", action="append", default=None, help="model.zip | run dir | dob | dob:MODE | fmrlc (repeatable)")
    ap.add_argument("--task", default="Reach-v0", help="Gymnasium id (quadmanip/Reach-v0) or short id (Reach-v0)")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", default="{}", help="env configuration overrides (JSON object) for every policy")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ap.add_argument("--out", type=Path, default=None, help="write episodes.csv, summary.json, evaluation.png here")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    return cli_main(PROG, parse_args, run, argv)


def run(args: argparse.Namespace) -> int:
    task = task_name(args.task)
    if not 1 <= args.episodes <= 10_000:
        raise UsageError(f"--episodes: must be in 1..=10000, got {args.episodes}")
    default_cfg = json_object("--set", args.set)
    specs = args.policy or ["dob", "fmrlc"]
    policies = [Policy(s, task, default_cfg) for s in specs]
    import quadmanip

    results = []
    for p in policies:
        try:
            results.append(run_policy(p, args.episodes, args.seed))
        except quadmanip.QuadmanipError as e:
            raise UsageError(f"policy {p.spec!r}: {e}") from None
    summary = {
        "task": task,
        "episodes": args.episodes,
        "seed": args.seed,
        "results": [{k: v for k, v in r.items() if k != "rows"} for r in results],
    }
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        write_json(args.out / "summary.json", summary)
        with open(args.out / "episodes.csv", "w", newline="") as f:
            w = csv.writer(f)
            keys = list(results[0]["rows"][0].keys())
            w.writerow(["policy", *keys])
            for r in results:
                for row in r["rows"]:
                    w.writerow([r["policy"], *(row[k] for k in keys)])
        plot(results, args.out / "evaluation.png", task)
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(table(results, task, args.episodes, args.seed))
        if args.out is not None:
            print(f"wrote {args.out / 'episodes.csv'}, {args.out / 'summary.json'}, {args.out / 'evaluation.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
