"""Learning curves: the policy being trained, measured on a fixed held-out set while it trains.

``baselines.train --eval-every N`` runs the current policy (deterministic actions, the training
``VecNormalize`` statistics frozen) every ``N`` env steps on the same ``--eval-episodes``
held-out episodes (evaluation stream, seed ``--eval-seed``, full horizon as in
``baselines.benchmark``) and appends a row to ``learning_curve.csv``: env steps, wall time,
success rate, steady-state position and orientation error (mean and p95), settling time and
the outcomes; ``learning_curve.png`` is redrawn from the CSV after every row. The metrics are
``baselines.metrics``' own, so the curve's last point and a ``baselines.benchmark`` run of the
same episodes. ``wall_s`` is the command's wall time so far, evaluations included (each one's
own time is ``eval_seconds``). The default seed (1) keeps these episodes apart from the
benchmark's default (seed 0): choosing a checkpoint by its curve does not tune it to the
episodes it is benchmarked on.

``--keep-best`` does that choosing: whenever a point beats every earlier one (higher success,
then lower mean steady-state error), the policy measured is saved to ``best/`` (``model.zip``,
``vecnormalize.pkl``, the run's ``config.json`` and ``best.json`` with the point), a run
directory of its own that ``baselines.benchmark --policy RUN/best`` evaluates. PPO's late
drift (a policy that held 100 % for millions of steps and then fell) then costs nothing.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import time
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from . import metrics
from .benchmark import full_horizon
from .policies import Policy, deep_merge, rollout

COLUMNS = (
    "env_steps",
    "wall_s",
    "eval_seconds",
    "success_rate",
    "steady_pos_err_mm_mean",
    "steady_pos_err_mm_p95",
    "steady_ori_err_deg_mean",
    "settling_time_s_mean",
    "failed_episodes",
)


def measure(policy: Policy, episodes: int, seed: int) -> dict[str, Any]:
    """The curve's metrics of ``policy`` on ``episodes`` held-out episodes."""
    r = rollout(policy, episodes, seed, full_horizon(policy.task))
    s = metrics.summarize(metrics.episode_metrics(r, policy.task), reps=0)
    failed = sum(o not in ("truncated", "success") for o in r.outcomes)
    return {k: s[k] for k in COLUMNS[3:-1]} | {"failed_episodes": failed}


class LearningCurve(BaseCallback):
    """Appends a held-out measurement of the policy to ``out/learning_curve.csv`` every
    ``every`` env steps, at the first rollout start after them (the policy as updated by the
    steps counted), and once at the end of training (:meth:`final`)."""

    def __init__(
        self,
        out: Path,
        task: str,
        mode: str,
        env_cfg: dict[str, Any],
        every: int,
        episodes: int,
        seed: int,
        t0: float,
        keep_best: bool = False,
    ) -> None:
        super().__init__()
        if every < 1 or episodes < 1:
            raise ValueError("the learning curve needs every >= 1 and episodes >= 1")
        self.out = out
        self.csv_path = out / "learning_curve.csv"
        self.png_path = out / "learning_curve.png"
        self.task, self.mode = task, mode
        # The training configuration without its training-only choices: the evaluation
        # stream, the full horizon.
        self.env_cfg = deep_merge({k: v for k, v in env_cfg.items() if k != "seed_stream"}, full_horizon(task))
        self.every, self.episodes, self.seed = int(every), int(episodes), int(seed)
        self.t0 = t0
        self.next_at = 0
        self.last_steps = -1
        self.best_dir = out / "best" if keep_best else None
        best = self.best_dir / "best.json" if self.best_dir is not None else None
        # A resumed run keeps the best point so far.
        self.best: dict[str, Any] | None = json.loads(best.read_text()) if best is not None and best.exists() else None

    def _init_callback(self) -> None:
        # A resumed run continues its curve. (The model's count: the callback's own
        # `num_timesteps` is only refreshed on steps.)
        self.next_at = (self.model.num_timesteps // self.every + 1) * self.every
        if not self.csv_path.exists():
            with self.csv_path.open("w", newline="") as f:
                csv.writer(f).writerow(COLUMNS)

    def _on_rollout_start(self) -> None:
        # Here, not in _on_step: a rollout's last step comes before the update it feeds, so a
        # point taken there would measure the policy one update behind its step count.
        steps = self.model.num_timesteps
        if steps >= self.next_at:
            self.record()
            self.next_at = (steps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        return True

    def final(self) -> None:
        """The last point, unless the run just measured at this step count."""
        if getattr(self, "model", None) is not None and self.model.num_timesteps != self.last_steps:
            self.record()

    def record(self) -> dict[str, Any]:
        from stable_baselines3.common.vec_env import VecNormalize

        vn = self.model.get_vec_normalize_env()
        vecnorm = vn if isinstance(vn, VecNormalize) else None
        policy = Policy.live(self.task, self.mode, self.env_cfg, self.model, vecnorm, "training")
        start = time.monotonic()
        row = measure(policy, self.episodes, self.seed)
        took = time.monotonic() - start
        steps = int(self.model.num_timesteps)
        row = {
            "env_steps": steps,
            "wall_s": time.monotonic() - self.t0,
            "eval_seconds": took,
            **row,
        }
        with self.csv_path.open("a", newline="") as f:
            csv.writer(f).writerow([_fmt(row[c]) for c in COLUMNS])
        self.last_steps = steps
        if self.best_dir is not None and (self.best is None or rank(row) > rank(self.best)):
            self.save_best(row, vecnorm)
        plot(self.csv_path, self.png_path, f"{self.task} ({self.mode})")
        print(
            f"[curve] {steps} steps, {row['wall_s'] / 60:.1f} min: success {100 * row['success_rate']:.0f} %, "
            f"steady error {row['steady_pos_err_mm_mean']:.1f} mm",
            flush=True,
        )
        return row

    def save_best(self, row: dict[str, Any], vecnorm: Any) -> None:
        """The policy just measured, as the run directory ``best/`` (module docstring)."""
        assert self.best_dir is not None
        self.best_dir.mkdir(parents=True, exist_ok=True)
        self.model.save(str(self.best_dir / "model.zip"))
        if vecnorm is not None:
            vecnorm.save(str(self.best_dir / "vecnormalize.pkl"))
        shutil.copy(self.out / "config.json", self.best_dir / "config.json")
        (self.best_dir / "best.json").write_text(json.dumps(row, indent=2) + "\n")
        self.best = row
        print(f"[curve] best so far: saved {self.best_dir}", flush=True)


def rank(row: dict[str, Any]) -> tuple[float, float]:
    """The order ``--keep-best`` keeps: success first, then a lower steady-state error."""
    err = float(row["steady_pos_err_mm_mean"])
    return float(row["success_rate"]), -err if math.isfinite(err) else -math.inf


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.6g}"
    return str(v)


def read(path: Path) -> dict[str, list[float]]:
    """The columns of a ``learning_curve.csv``."""
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    return {c: [float(r[c]) for r in rows] for c in COLUMNS}


def plot(csv_path: Path, png_path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = read(csv_path)
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.6))
    steps = [s / 1e6 for s in c["env_steps"]]
    minutes = [s / 60.0 for s in c["wall_s"]]
    success = [100 * v for v in c["success_rate"]]
    axes[0].plot(steps, success, "o-", color="tab:green")
    axes[0].set_xlabel("env steps (M)")
    axes[1].plot(minutes, success, "o-", color="tab:green")
    axes[1].set_xlabel("training wall time (min)")
    for ax in axes[:2]:
        ax.set_ylabel("held-out success (%)")
        ax.set_ylim(-2, 102)
    axes[2].plot(steps, c["steady_pos_err_mm_mean"], "o-", label="mean")
    axes[2].plot(steps, c["steady_pos_err_mm_p95"], "s--", label="p95")
    axes[2].set_yscale("log")
    axes[2].set_xlabel("env steps (M)")
    axes[2].set_ylabel("steady position error (mm)")
    axes[2].legend(fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(f"{title}: learning curve on held-out episodes")
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
    plt.close(fig)
