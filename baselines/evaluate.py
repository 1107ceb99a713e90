"""Evaluate policies side by side on held-out episodes: learned (SB3 ``model.zip``) vs DOB vs FMRLC.

    python -m baselines.evaluate --task Reach-v1 --episodes 100 --seed 0 \\
        --policy runs/reach-ppo --policy dob --policy fmrlc [--json] [--out DIR]

The quick form of ``baselines.benchmark``: the same policies (``baselines.policies``), the same
held-out episodes (episode ``i`` is the first episode of env ``i`` of a batch seeded with
``--seed`` on the evaluation stream, whatever the policy's action mode or controller), the
same full-horizon protocol and the same metric definitions (``baselines.metrics``), without
the confidence intervals, sweeps and transients. ``--out`` writes ``episodes.csv`` (one row
per policy and episode), ``summary.json`` and ``evaluation.png``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from . import metrics
from .benchmark import full_horizon, main_table
from .common import UsageError, cli_main, json_object, jsonable, task_name, write_json
from .policies import Policy, compute_cost, deep_merge, rollout

PROG = "python -m baselines.evaluate"


def run_policy(policy: Policy, episodes: int, seed: int, overrides: dict[str, Any]) -> dict[str, Any]:
    r = rollout(policy, episodes, seed, overrides)
    per_ep = metrics.episode_metrics(r, policy.task)
    row: dict[str, Any] = {
        "policy": policy.label,
        "spec": policy.spec,
        "action_mode": policy.mode,
        "episodes": episodes,
    }
    row.update(metrics.summarize(per_ep, reps=0))
    row.update(compute_cost(policy, r))
    outcomes: dict[str, int] = {}
    for o in r.outcomes:
        outcomes[o] = outcomes.get(o, 0) + 1
    row["outcomes"] = outcomes
    row["return_mean"] = metrics.mean(r.stats["return"])
    row["rows"] = [
        {"episode": i, **{k: float(v[i]) for k, v in per_ep.items()}, "outcome": r.outcomes[i]} for i in range(episodes)
    ]
    return row


def plot(results: list[dict[str, Any]], path: Path, task: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    names = [r["policy"] for r in results]
    x = np.arange(len(results))
    axes[0].bar(x, [100 * r["success_rate"] for r in results], color="tab:green")
    axes[0].set_ylabel("success rate (%)")
    axes[0].set_ylim(0, 105)
    for r in results:
        e = np.array([row["steady_pos_err_mm"] for row in r["rows"]])
        axes[1].hist(np.clip(e, 0.1, 1000), bins=np.logspace(-1, 3, 41), histtype="step", label=r["policy"])
    axes[1].set_xscale("log")
    axes[1].set_xlabel("steady position error, last 2 s (mm)")
    axes[1].legend(fontsize=7)
    axes[2].bar(x, [r["chattering_tv_per_s"] for r in results], color="tab:red")
    axes[2].set_ylabel("chattering (TV/s)")
    for ax in (axes[0], axes[2]):
        ax.set_xticks(x, names, rotation=20, ha="right", fontsize=7)
    fig.suptitle(f"{task}: learned vs analytic controllers (held-out episodes)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--policy", action="append", default=None, help="model.zip | run dir | dob | dob:MODE | fmrlc (repeatable)"
    )
    ap.add_argument("--task", default="Reach-v1", help="Gymnasium id (quadmanip/Reach-v1) or short id (Reach-v1)")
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
    if args.seed < 0 or args.seed >= 2**64:
        raise UsageError(f"--seed: must be in 0..2**64, got {args.seed}")
    user = json_object("--set", args.set)
    if user.get("seed_stream", "eval") != "eval":
        raise UsageError("--set: seed_stream: evaluation always runs the held-out 'eval' stream")
    overrides = deep_merge(full_horizon(task), user)
    specs = args.policy or ["dob", "fmrlc"]
    policies = [Policy(s, task, {}) for s in specs]
    import quadmanip

    results = []
    for p in policies:
        try:
            results.append(run_policy(p, args.episodes, args.seed, overrides))
        except quadmanip.QuadmanipError as e:
            raise UsageError(f"policy {p.spec!r}: {e}") from None
    summary = {
        "task": task,
        "episodes": args.episodes,
        "seed": args.seed,
        "seed_stream": "eval",
        "overrides": overrides,
        "results": [{k: v for k, v in r.items() if k != "rows"} for r in results],
    }
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        write_json(args.out / "summary.json", jsonable(summary))
        with open(args.out / "episodes.csv", "w", newline="") as f:
            w = csv.writer(f)
            keys = list(results[0]["rows"][0].keys())
            w.writerow(["policy", *keys])
            for r in results:
                for row in r["rows"]:
                    w.writerow([r["policy"], *(row[k] for k in keys)])
        plot(results, args.out / "evaluation.png", task)
    if args.json:
        print(json.dumps(jsonable(summary), indent=2))
    else:
        print(f"{task}: {args.episodes} held-out episodes (seed {args.seed}), full horizon\n")
        print(main_table({"policies": results}))
        for r in results:
            print(f"  {r['policy']}: outcomes {r['outcomes']}; compute = {r['compute_note']}")
        if args.out is not None:
            print(f"wrote {args.out / 'episodes.csv'}, {args.out / 'summary.json'}, {args.out / 'evaluation.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
