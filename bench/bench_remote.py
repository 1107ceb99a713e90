"""Remote vs in-process throughput (SPEC §8: gRPC batch step ≥ 70 % of in-process at N = 256).

Starts ``quadmanip-server`` on a loopback port and prints, in one run, env steps/s of the
in-process ``make_vec`` batch and of the remote one (unary ``Step`` and bidirectional
``StreamStep``) for N ∈ {1, 64, 256, 1024}, plus the round-trip latency of a step (N = 1)
against an empty RPC on the same channel, and the time to connect (a new channel, a session and
its first reset). Medians of 5 blocks.
Usage: ``python bench/bench_remote.py [--quick]``.
"""

from __future__ import annotations

import argparse
import faulthandler
import os
import statistics
import subprocess
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402

import quadmanip  # noqa: E402,F401
from quadmanip import remote  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def median_rate(fn, work, reps=5):
    rates = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        rates.append(work / (time.perf_counter() - t))
    return statistics.median(rates)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--watchdog", type=float, default=0.0, help="dump stacks and exit after this many seconds")
    args = ap.parse_args()
    if args.watchdog > 0:
        faulthandler.dump_traceback_later(args.watchdog, exit=True)
    server_bin = os.environ.get("QUADMANIP_SERVER_BIN", str(ROOT / "target" / "release" / "quadmanip-server"))
    proc = subprocess.Popen(
        [server_bin, "--addr", "127.0.0.1:0"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
    )
    address = proc.stdout.readline().split()[-1]
    try:
        rows = []
        for n in (1, 64, 256, 1024):
            steps = max(3, (200 if args.quick else 2000) // n)
            local = gym.make_vec("quadmanip/Reach-v1", num_envs=n, vectorization_mode="vector_entry_point")
            local.reset(seed=0)
            unary = remote.make_vec(address, "Reach-v1", num_envs=n)
            unary.reset(seed=0)
            stream = remote.make_vec(address, "Reach-v1", num_envs=n, streaming=True)
            stream.reset(seed=0)

            def run(v, steps=steps):
                def f():
                    for _ in range(steps):
                        v.step(v.unwrapped.reference_actions())

                return f

            r_local = median_rate(run(local), steps * n)
            r_unary = median_rate(run(unary), steps * n)
            r_stream = median_rate(run(stream), steps * n)
            rows.append((n, r_local, r_unary, r_stream))
            unary.close()
            stream.close()
        # Latency: a one-env step vs an empty RPC on the same channel.
        v = remote.make_vec(address, "Reach-v1", num_envs=1)
        v.reset(seed=0)
        b = v.unwrapped._native
        k = 200 if args.quick else 2000
        ping = 1e6 / median_rate(lambda: [b._stub.Ping(remote.pb.Empty()) for _ in range(k)], k)
        step = 1e6 / median_rate(lambda: [v.step(v.unwrapped.reference_actions()) for _ in range(k)], k)
        local1 = gym.make_vec("quadmanip/Reach-v1", num_envs=1, vectorization_mode="vector_entry_point")
        local1.reset(seed=0)
        step_local = 1e6 / median_rate(lambda: [local1.step(local1.unwrapped.reference_actions()) for _ in range(k)], k)
        v.close()
        # Connecting: a new channel and session on loopback, until the first reset answers.
        connects = []
        for _ in range(5 if args.quick else 20):
            t = time.perf_counter()
            c = remote.make_vec(address, "Reach-v1", num_envs=1)
            c.reset(seed=0)
            connects.append((time.perf_counter() - t) * 1e3)
            c.close()
        connect_ms = statistics.median(connects)
    finally:
        proc.terminate()
        proc.wait(30)
    print(f"remote (gRPC, loopback) vs in-process, Reach-v1 dob, {os.cpu_count()} cores, median of 5 blocks")
    print(f"{'N':>5} {'in-process':>14} {'unary':>14} {'streaming':>14} {'unary/in':>9} {'stream/in':>10}")
    for n, local, u, s in rows:
        print(f"{n:>5} {local:>14,.0f} {u:>14,.0f} {s:>14,.0f} {u / local:>8.0%} {s / local:>9.0%}")
    print(f"round trip, N=1: step {step:.0f} us (in-process {step_local:.0f} us), empty RPC {ping:.0f} us")
    print(f"connect (channel + CreateSession + first Reset), loopback: {connect_ms:.1f} ms median (target < 100 ms)")
    print("SPEC target: remote >= 70 % of in-process at N = 256")


if __name__ == "__main__":
    main()
