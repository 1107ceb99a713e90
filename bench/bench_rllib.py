"""RLlib sampling throughput with 0 (the driver samples), 1 and 2 EnvRunners, side by side.

PPO (``[rllib_ppo]`` of baselines/hyperparams.toml, Reach-v1 ``dob``), each EnvRunner one native
batch of 64 envs; per configuration 6 training iterations on a fresh local Ray cluster, and the
median over iterations 2–6 of env steps sampled per second of the sampling timer (what RLlib
spends collecting the train batch) and per second of the whole iteration (sampling + learning).
Runs in .venv-rllib: ``.venv-rllib/bin/python bench/bench_rllib.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(runners: int, iterations: int) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "run"
        args = [sys.executable, "-m", "baselines.rllib_train", "--task", "Reach-v1", "--iterations", str(iterations)]
        args += ["--env-runners", str(runners), "--envs-per-env-runner", "64", "--out", str(out)]
        subprocess.run(args, cwd=ROOT, check=True, capture_output=True, text=True)
        rows = [json.loads(line) for line in (out / "progress.jsonl").read_text().splitlines()][1:]
    sampling = statistics.median(r["sampled_env_steps"] / r["sampling_s"] for r in rows)
    whole = statistics.median(r["sampled_env_steps"] / r["iteration_s"] for r in rows)
    return sampling, whole


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    iterations = 3 if ap.parse_args().quick else 6
    import os

    import ray

    print(f"RLlib {ray.__version__} PPO, Reach-v1 dob, 64 envs per EnvRunner, {os.cpu_count()} cores; env steps/s")
    print("| EnvRunners | sampling | whole iteration |")
    print("|---|---|---|")
    for runners in (0, 1, 2):
        s, w = run(runners, iterations)
        print(f"| {runners} | {s:_.0f} | {w:_.0f} |".replace("_", " "), flush=True)


if __name__ == "__main__":
    main()
