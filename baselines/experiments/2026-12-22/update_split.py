"""Where a training run's time goes: `baselines.train` with PPO's rollouts
(`collect_rollouts`: env steps and per-step policy calls) and its gradient updates
(`PPO.train`) timed apart. The arguments are `baselines.train`'s. Session 22 measured the
motor recipe's first stage (the figures in this directory's README) for 500 k steps with it (`split.toml`), with and without
`--update-threads 2`:

    PYTHONPATH=. python baselines/experiments/2026-12-22/update_split.py \
        --hyperparams baselines/experiments/2026-12-22/split.toml --task Reach-v1 \
        --action-mode motor --seed 0 --eval-every 0 --no-progress --out /tmp/split1 [--update-threads 2]
"""

from __future__ import annotations

import sys
import time
from typing import Any

from stable_baselines3 import PPO
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm

from baselines import train

SECONDS = {"rollouts": 0.0, "updates": 0.0}


def timed(name: str, f: Any) -> Any:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return f(*args, **kwargs)
        finally:
            SECONDS[name] += time.perf_counter() - start

    return wrapper


def main() -> int:
    OnPolicyAlgorithm.collect_rollouts = timed("rollouts", OnPolicyAlgorithm.collect_rollouts)  # type: ignore[method-assign]
    PPO.train = timed("updates", PPO.train)  # type: ignore[method-assign]
    start = time.perf_counter()
    rc = train.main(sys.argv[1:])
    total = time.perf_counter() - start
    parts = ", ".join(f"{k} {v:.1f} s" for k, v in SECONDS.items())
    print(f"[split] {parts}, whole command {total:.1f} s", flush=True)
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
