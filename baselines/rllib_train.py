"""Train PPO with Ray RLlib on a quadmanip task, on a local Ray cluster or an existing one.

    python -m baselines.rllib_train --task Reach-v1 --action-mode dob --iterations 20 \\
        --out runs/reach-rllib [--ray-address auto] [--server HOST:PORT ...]

Each EnvRunner holds one native Rust batch (``gym_env_vectorize_mode="vector_entry_point"``)
of ``envs_per_env_runner`` envs, or steps on a ``quadmanip-server`` (``--server``, repeatable:
EnvRunner ``k`` uses server ``k mod count``). The ids are registered with Ray Tune by ``import
quadmanip.rllib``, so they work in every EnvRunner on every node without importing quadmanip
there. Hyperparameters: ``[rllib_ppo.*]`` of ``hyperparams.toml``. Writes into ``--out``:
``progress.jsonl`` (one line per iteration: return, env steps, sampling throughput),
``config.json`` and ``checkpoint/``. Multi-node runs: docs/benchmark.md ("RLlib").
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from .common import HYPERPARAMS, UsageError, action_mode, cli_main, jsonable, load_hyperparams, task_name, write_json

PROG = "python -m baselines.rllib_train"
SPECIAL = ("env", "env_runners", "envs_per_env_runner", "rollout_fragment_length", "fcnet_hiddens")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="Reach-v1", help="Gymnasium id (quadmanip/Reach-v1) or short id (Reach-v1)")
    ap.add_argument("--action-mode", default="dob", help="motor, dob, setpoint or residual")
    ap.add_argument("--iterations", type=int, default=20, help="training iterations")
    ap.add_argument("--env-runners", type=int, default=None, help="EnvRunner actors (default: hyperparams)")
    ap.add_argument("--envs-per-env-runner", type=int, default=None, help="envs in each EnvRunner's batch")
    ap.add_argument("--ray-address", default=None, help="an existing Ray cluster (e.g. 'auto'); default: start one")
    ap.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local cluster (default: all)")
    ap.add_argument("--server", action="append", default=None, metavar="ADDR", help="step on quadmanip-server(s)")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hyperparams", type=Path, default=HYPERPARAMS)
    return ap.parse_args(argv)


def build_config(args: argparse.Namespace, hp: dict[str, Any]):
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    import quadmanip.rllib  # noqa: F401  (registers the ids with Ray Tune)

    env_config: dict[str, Any] = {"action_mode": args.action_mode, **hp.get("env", {})}
    if args.server:
        env_config["address"] = args.server
    runners = args.env_runners if args.env_runners is not None else int(hp.get("env_runners", 2))
    per_runner = args.envs_per_env_runner or int(hp.get("envs_per_env_runner", 32))
    training = {k: v for k, v in hp.items() if k not in SPECIAL}
    return (
        PPOConfig()
        .environment(f"quadmanip/{args.task}", env_config=env_config)
        .env_runners(
            num_env_runners=runners,
            num_envs_per_env_runner=per_runner,
            gym_env_vectorize_mode="vector_entry_point",
            rollout_fragment_length=hp.get("rollout_fragment_length", "auto"),
        )
        .rl_module(model_config=DefaultModelConfig(fcnet_hiddens=list(hp.get("fcnet_hiddens", [128, 128]))))
        .training(**training)
        .debugging(seed=args.seed)
    )


def run(args: argparse.Namespace) -> int:
    args.task = task_name(args.task)
    action_mode(args.action_mode)
    if args.iterations < 1:
        raise UsageError("--iterations: must be at least 1")
    hp = load_hyperparams("rllib_ppo", args.task, args.action_mode, args.hyperparams, known=("rllib_ppo",))
    import ray

    ray.init(address=args.ray_address, num_cpus=args.num_cpus, include_dashboard=False, log_to_driver=False)
    try:
        config = build_config(args, hp)
        args.out.mkdir(parents=True, exist_ok=True)
        write_json(args.out / "config.json", {"args": {k: str(v) for k, v in vars(args).items()}, "hyperparams": hp})
        algo = config.build_algo()
        with open(args.out / "progress.jsonl", "w") as log:
            for it in range(1, args.iterations + 1):
                t = time.perf_counter()
                r = algo.train()
                runners = r.get("env_runners", {})
                row = {
                    "iteration": it,
                    "episode_return_mean": runners.get("episode_return_mean"),
                    "episode_len_mean": runners.get("episode_len_mean"),
                    "env_steps": r.get("num_env_steps_sampled_lifetime"),
                    "iteration_s": time.perf_counter() - t,
                    "sampled_env_steps": runners.get("num_env_steps_sampled"),
                    "sampling_s": r.get("timers", {}).get("env_runner_sampling_timer"),
                }
                log.write(json.dumps(jsonable(row)) + "\n")
                log.flush()
                print(
                    f"iter {it:3d}  return {row['episode_return_mean']}  env steps {row['env_steps']}"
                    f"  {row['iteration_s']:.1f} s",
                    flush=True,
                )
        algo.save_to_path(str((args.out / "checkpoint").resolve()))
        algo.stop()
    finally:
        ray.shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    return cli_main(PROG, parse_args, run, argv)


if __name__ == "__main__":
    raise SystemExit(main())
