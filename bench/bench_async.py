"""Synchronous vs EnvPool-style asynchronous stepping, side by side in one run.

N = 256 envs (Reach-v1, ``motor`` mode), env steps/s, medians of 5 blocks, for:

- ``sync``: ``gym.make_vec`` (rayon batch): step all 256, then compute all 256 actions;
- ``async``: ``quadmanip.make_async`` with ``batch_size`` 64: ``recv`` 64, compute their
  actions, ``send``; the worker threads step the other envs meanwhile;

each with no policy (actions drawn at random: the env alone) and with a policy that costs time,
a torch MLP (2 × 256 or 3 × 1024 hidden, one thread) run on every batch, so that stepping and
inference can overlap; and each at two costs per env step (``physics_hz`` 1000 and 4000) and
with stragglers: 64 of the 256 envs at 4 kHz (4× the cost of a step), which a synchronous user
steps as a second batch and the async pool holds beside the others (``mixed=``).
Usage: ``python bench/bench_async.py [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

import quadmanip  # noqa: E402

N, BATCH, SLOW = 256, 64, 64


def mlp(obs_dim: int, act_dim: int, width: int, depth: int) -> torch.nn.Module:
    torch.manual_seed(0)
    layers: list[torch.nn.Module] = []
    for k in range(depth):
        layers += [torch.nn.Linear(obs_dim if k == 0 else width, width), torch.nn.Tanh()]
    return torch.nn.Sequential(*layers, torch.nn.Linear(width, act_dim), torch.nn.Tanh())


def policy_fn(net: torch.nn.Module | None, act_dim: int):
    rng = np.random.default_rng(0)
    if net is None:
        return lambda obs: rng.uniform(-1, 1, (len(obs), act_dim)).astype(np.float32)

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.from_numpy(obs)).numpy()

    return act


def rate_sync(policy, steps: int, reps: int, straggle: bool = False, **kw) -> float:
    """One batch of N; with ``straggle``, N - SLOW envs and SLOW 4 kHz ones in two batches
    stepped one after the other (what a synchronous user has to do)."""
    sizes = [(N - SLOW, kw), (SLOW, dict(kw, physics_hz=4000.0))] if straggle else [(N, kw)]
    batches = [
        gym.make_vec("quadmanip/Reach-v1", num_envs=n, vectorization_mode="vector_entry_point", **c) for n, c in sizes
    ]
    obs = [b.reset(seed=0)[0] for b in batches]
    rates = []
    for _ in range(reps):
        t = time.perf_counter()
        for _ in range(steps):
            obs = [b.step(policy(o))[0] for b, o in zip(batches, obs)]
        rates.append(steps * N / (time.perf_counter() - t))
    return statistics.median(rates)


def rate_async(policy, steps: int, reps: int, straggle: bool = False, **kw) -> float:
    """One pool of N (batch 64); with ``straggle``, SLOW of them at 4 kHz in the same pool."""
    n, mixed = (N - SLOW, [(SLOW, {"physics_hz": 4000.0})]) if straggle else (N, None)
    envs = quadmanip.make_async("quadmanip/Reach-v1", num_envs=n, batch_size=BATCH, mixed=mixed, **kw)
    envs.async_reset(seed=0)
    rates = []
    batches = steps * N // BATCH
    for _ in range(reps):
        t = time.perf_counter()
        for _ in range(batches):
            obs, _, _, _, info = envs.recv()
            envs.send(policy(obs), info["env_id"])
        rates.append(batches * BATCH / (time.perf_counter() - t))
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    steps, reps = (5, 3) if args.quick else (40, 5)
    kw = dict(action_mode="motor")
    probe = quadmanip.make_async("Reach-v1", num_envs=1)
    od, ad = probe.single_observation_space.shape[0], probe.single_action_space.shape[0]
    print(f"N = {N}, batch_size = {BATCH}, Reach-v1 motor, {os.cpu_count()} cores; env steps/s, median of {reps}")
    print("| policy | physics | sync (make_vec) | async (make_async) | async / sync |")
    print("|---|---|---|---|---|")
    policies = (
        ("random", None),
        ("MLP 2x256", mlp(od, ad, 256, 2)),
        ("MLP 3x1024", mlp(od, ad, 1024, 3)),
    )
    rows = (("1 kHz", False, 1000.0), ("4 kHz", False, 4000.0), (f"{SLOW} of {N} at 4 kHz", True, 1000.0))
    for name, net in policies:
        for physics, straggle, hz in rows:
            cfg = dict(kw, physics_hz=hz)
            s = rate_sync(policy_fn(net, ad), steps, reps, straggle, **cfg)
            a = rate_async(policy_fn(net, ad), steps, reps, straggle, **cfg)
            print(f"| {name} | {physics} | {s:_.0f} | {a:_.0f} | {a / s:.2f}x |".replace("_", " "), flush=True)


if __name__ == "__main__":
    main()
