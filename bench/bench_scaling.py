"""Throughput against MuJoCo, side by side in one run (issue #15, item 4).

1. Physics steps/s on one thread: ``Model.rollout`` (RK4 in Rust) against MuJoCo's own RK4
   (``mujoco.rollout``, C) on the MuJoCo twin of the same plant (``bench_python.py`` builds
   it from ``Model.urdf()``; same inertias, dt = 1 ms, contacts off); and 64 trajectories at
   once, ``Model.rollout_batch`` (envs in groups of four SIMD lanes) against ``mujoco.rollout``
   of 64 initial states, still one thread.
2. Env steps/s of ``gym.make_vec("quadmanip/Reach-v1")`` stepped from Python, per action mode
   (``motor``, ``dob``, ``setpoint``), for N = 1, 64, 256, 1024, 4096 envs on 1 and 2 Rust
   threads (a 50 Hz env step is 20 RK4 steps at 1 kHz, plus the DOB in ``dob`` and
   ``setpoint`` mode, observations, rewards and auto-resets) — against the fastest vector env
   a user can build on MuJoCo for ``motor`` mode: ``mujoco.rollout`` in C on a persistent
   thread pool, each env step 20 RK4 steps of N states with the actions held, no observation,
   reward or reset at all (so the comparison flatters MuJoCo).

The actions are fixed per step and env, near hover (the same for both simulators in
``motor`` mode). Every figure is the median of 5 timed blocks of about ``--block`` seconds;
``--runs R`` repeats the whole measurement R times and reports each figure's median over them
(``make bench-scaling``: 5 runs, about 10 minutes).
``--json FILE`` writes the results; ``--readme`` rewrites the README's Performance block
(between ``<!-- performance:begin -->`` and ``<!-- performance:end -->``) from this run;
``--before FILE`` shows an earlier run's ratios beside (the committed runs are in
``bench/results/``); ``--render FILE`` renders a saved run instead of measuring.
Usage: ``python bench/bench_scaling.py [--quick] [--runs R] [--json FILE] [--before FILE] [--render FILE] [--readme]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import rollout as mj_rollout  # noqa: E402

import quadmanip  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parents[1]))
from bench_python import mjcf_from_urdf  # noqa: E402

from baselines.common import cpu_model  # noqa: E402  (the ratios depend on the CPU)

ROOT = Path(__file__).resolve().parents[1]
PHYSICS_PER_ENV_STEP = 20
MODES = ("motor", "dob", "setpoint")


def timed(fn, reps: int = 5) -> float:
    """Median seconds of ``reps`` calls of ``fn`` (after one untimed call)."""
    fn()
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def env_rate(step, make_table, n: int, block: float) -> float:
    """Env steps/s of ``step(row)`` over a table of rows from ``make_table(steps)``, sized by a
    short probe so that one timed block takes about ``block`` seconds."""
    probe = make_table(3)
    t = time.perf_counter()
    for row in probe:
        step(row)
    guess = 3 * n / (time.perf_counter() - t)
    table = make_table(max(3, int(guess * block / n)))

    def run() -> None:
        for row in table:
            step(row)

    return len(table) * n / timed(run)


def hover_actions(rng: np.random.Generator, steps: int, n: int, center: float) -> np.ndarray:
    a = np.full((steps, n, 6), center, np.float32)
    a[..., :4] += rng.uniform(-0.02, 0.02, (steps, n, 4)).astype(np.float32)
    a[..., 4:] = rng.uniform(-0.02, 0.02, (steps, n, 2)).astype(np.float32)
    return a


def quadmanip_rate(mode: str, n: int, threads: int, block: float, hover_a: float) -> float:
    venv = gym.make_vec(
        "quadmanip/Reach-v1", num_envs=n, vectorization_mode="vector_entry_point", action_mode=mode, threads=threads
    )
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    act_dim = venv.single_action_space.shape[0]

    def actions(steps: int) -> np.ndarray:
        if mode == "motor":
            return hover_actions(rng, steps, n, hover_a)
        return rng.uniform(-0.05, 0.05, (steps, n, act_dim)).astype(np.float32)

    rate = env_rate(venv.step, actions, n, block)
    venv.close()
    return rate


class MujocoVecEnv:
    """N MuJoCo states stepped 20 RK4 steps per env step by ``mujoco.rollout`` in C."""

    def __init__(self, mj: mujoco.MjModel, s0: np.ndarray, n: int, threads: int) -> None:
        self.mj = mj
        self.datas = [mujoco.MjData(mj) for _ in range(threads)]
        d = self.datas[0]
        d.qpos[:] = s0[0:9]
        d.qvel[:] = s0[9:17]
        size = mujoco.mj_stateSize(mj, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        one = np.zeros(size)
        mujoco.mj_getState(mj, d, one, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        self.x = np.tile(one, (n, 1))
        self.out = np.zeros((n, PHYSICS_PER_ENV_STEP, size))
        self.pool = mj_rollout.Rollout(nthread=threads)
        self.n = n

    def step(self, ctrl: np.ndarray) -> None:
        held = np.repeat(ctrl[:, None, :].astype(np.float64), PHYSICS_PER_ENV_STEP, axis=1)
        self.pool.rollout(self.mj, self.datas, self.x, held, state=self.out)
        self.x = np.ascontiguousarray(self.out[:, -1, :])

    def close(self) -> None:
        self.pool.close()


def mujoco_rate(mj: mujoco.MjModel, s0: np.ndarray, n: int, threads: int, block: float, hover_n: float) -> float:
    env = MujocoVecEnv(mj, s0, n, threads)
    rng = np.random.default_rng(0)

    def controls(steps: int) -> np.ndarray:
        u = np.empty((steps, n, 6))
        u[..., :4] = hover_n + rng.uniform(-0.08, 0.08, (steps, n, 4))
        u[..., 4:] = rng.uniform(-0.03, 0.03, (steps, n, 2))
        return u

    rate = env_rate(env.step, controls, n, block)
    env.close()
    return rate


def physics_rates(
    model: quadmanip.Model, mj: mujoco.MjModel, s0: np.ndarray, hover_n: float, steps: int
) -> tuple[float, float]:
    u = np.tile([hover_n, hover_n, hover_n, hover_n, 0.0, 0.0], (steps, 1))
    ours = steps / timed(lambda: model.rollout(s0, u, dt=0.001))
    data = mujoco.MjData(mj)
    data.qpos[:] = s0[0:9]
    data.qvel[:] = s0[9:17]
    init = np.zeros((1, mujoco.mj_stateSize(mj, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    mujoco.mj_getState(mj, data, init[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = u[None, :, :]
    theirs = steps / timed(lambda: mj_rollout.rollout(mj, data, init, ctrl))
    return ours, theirs


def batch_rates(
    model: quadmanip.Model, mj: mujoco.MjModel, s0: np.ndarray, hover_n: float, b: int, steps: int
) -> tuple[float, float]:
    """B trajectories at once on one thread: ``Model.rollout_batch`` (groups of envs in SIMD
    lanes) against ``mujoco.rollout`` of B initial states, the same start and inputs."""
    u = np.tile([hover_n, hover_n, hover_n, hover_n, 0.0, 0.0], (b, steps, 1))
    x0 = np.tile(s0, (b, 1))
    ours = b * steps / timed(lambda: model.rollout_batch(x0, u, dt=0.001))
    data = mujoco.MjData(mj)
    data.qpos[:] = s0[0:9]
    data.qvel[:] = s0[9:17]
    init = np.zeros((b, mujoco.mj_stateSize(mj, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    for row in init:
        mujoco.mj_getState(mj, data, row, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    theirs = b * steps / timed(lambda: mj_rollout.rollout(mj, data, init, u))
    return ours, theirs


def measure(
    model: quadmanip.Model,
    mj: mujoco.MjModel,
    s0: np.ndarray,
    hover_n: float,
    hover_a: float,
    sizes: list[int],
    block: float,
    physics_steps: int,
) -> dict:
    """One run of every measurement (each the median of 5 timed blocks)."""
    ours, theirs = physics_rates(model, mj, s0, hover_n, physics_steps)
    print(
        f"physics steps/s, 1 thread: quadmanip {ours:,.0f}  MuJoCo {theirs:,.0f}  ratio {ours / theirs:.2f}x",
        flush=True,
    )
    trajectories = 64
    b_ours, b_theirs = batch_rates(model, mj, s0, hover_n, trajectories, physics_steps // trajectories * 4)
    print(
        f"physics steps/s, 1 thread, {trajectories} at once: quadmanip {b_ours:,.0f}  MuJoCo {b_theirs:,.0f}  "
        f"ratio {b_ours / b_theirs:.2f}x",
        flush=True,
    )
    env: dict[str, dict[str, dict[str, float]]] = {}
    mjenv: dict[str, dict[str, float]] = {}
    for t in (1, 2):
        mjenv[str(t)] = {}
        for n in sizes:
            mjenv[str(t)][str(n)] = mujoco_rate(mj, s0, n, t, block, hover_n)
        for mode in MODES:
            env.setdefault(mode, {})[str(t)] = {}
            for n in sizes:
                rate = quadmanip_rate(mode, n, t, block, hover_a)
                env[mode][str(t)][str(n)] = rate
                extra = (
                    f"  MuJoCo {mjenv[str(t)][str(n)]:,.0f}  ratio {rate / mjenv[str(t)][str(n)]:.2f}x"
                    if mode == "motor"
                    else ""
                )
                print(f"{mode:<9} threads {t}  N {n:>5}: {rate:>10,.0f} env steps/s{extra}", flush=True)
    return {
        "physics": {"quadmanip": ours, "mujoco": theirs},
        "physics_batch": {"quadmanip": b_ours, "mujoco": b_theirs, "trajectories": trajectories},
        "env": env,
        "mujoco_env": mjenv,
    }


def median_of(runs: list[dict]) -> dict:
    """Every figure of several runs (same keys) as its median over the runs."""
    first = runs[0]
    if isinstance(first, dict):
        return {k: median_of([r[k] for r in runs]) for k in first}
    if isinstance(first, int):
        return first
    return float(np.median(runs))


def commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"


def markdown(r: dict, before: dict | None = None) -> str:
    """The README block; with ``before`` (an earlier run's JSON) each ratio row shows that
    run's ratio beside this one's."""
    ratios: list[tuple[str, float, float, float | None]] = []

    def ratio_of(run: dict | None, key: str, t: int = 1, n: int = 0) -> float | None:
        try:
            if run is None:
                return None
            if key in ("physics", "physics_batch"):
                return run[key]["quadmanip"] / run[key]["mujoco"]
            return run["env"]["motor"][str(t)][str(n)] / run["mujoco_env"][str(t)][str(n)]
        except KeyError:
            return None

    ratios.append(
        (
            "physics steps/s, RK4, 1 thread (`Model.rollout` vs `mujoco.rollout`)",
            r["physics"]["quadmanip"],
            r["physics"]["mujoco"],
            ratio_of(before, "physics"),
        )
    )
    if "physics_batch" in r:
        pb = r["physics_batch"]
        ratios.append(
            (
                f"physics steps/s, RK4, 1 thread, {pb['trajectories']} trajectories at once "
                "(`Model.rollout_batch` vs `mujoco.rollout`)",
                pb["quadmanip"],
                pb["mujoco"],
                ratio_of(before, "physics_batch"),
            )
        )
    for t in (1, 2):
        for n in r["sizes"]:
            ratios.append(
                (
                    f"`motor` env steps/s, N = {n}, {t} thread{'s' if t > 1 else ''}",
                    r["env"]["motor"][str(t)][str(n)],
                    r["mujoco_env"][str(t)][str(n)],
                    ratio_of(before, "env", t, n),
                )
            )
    head = "| what | quadmanip | MuJoCo | ratio |"
    rule = "|---|---|---|---|"
    if before is not None:
        head += f" ratio at {before['commit']} ({before['date']}) |"
        rule += "---|"
    lines = [
        f"Measured by `python bench/bench_scaling.py --runs {r.get('runs', 1)} --readme` at {r['commit']} on "
        f"{r['machine']} ({r['date']}; each figure the median of {r.get('runs', 1)} run(s), each run's the "
        "median of 5 blocks; the machine is shared and noisy, so read ratios, not digits).",
        "",
        head,
        rule,
    ]
    for what, ours, theirs, old in ratios:
        row = f"| {what} | {ours:,.0f} | {theirs:,.0f} | **{ours / theirs:.1f}×** |"
        if before is not None:
            row += f" {old:.1f}× |" if old is not None else " — |"
        lines.append(row)
    lines += ["", "| mode | threads | " + " | ".join(f"N = {n}" for n in r["sizes"]) + " |"]
    lines.append("|---|---|" + "---|" * len(r["sizes"]))
    for mode in r["env"]:
        for t in (1, 2):
            cells = " | ".join(f"{r['env'][mode][str(t)][str(n)]:,.0f}" for n in r["sizes"])
            lines.append(f"| `{mode}` | {t} | {cells} |")
    lines.append("")
    lines.append(
        "Env steps/s of `gym.make_vec` stepped from Python (20 RK4 steps at 1 kHz per 50 Hz step, "
        "observations, rewards, auto-resets); MuJoCo: `mujoco.rollout` of N states, 20 steps per env "
        "step with the actions held, nothing else."
    )
    return "\n".join(lines)


def write_readme(block: str, path: Path = ROOT / "README.md") -> None:
    text = path.read_text()
    pat = re.compile(r"(<!-- performance:begin -->\n).*?(<!-- performance:end -->)", re.S)
    if not pat.search(text):
        raise SystemExit("README.md has no <!-- performance:begin --> ... <!-- performance:end --> block")
    path.write_text(pat.sub(lambda m: m.group(1) + block.rstrip("\n") + "\n" + m.group(2), text, count=1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small workloads and sizes (a smoke run)")
    ap.add_argument("--block", type=float, default=0.4, help="seconds per timed block")
    ap.add_argument("--json", type=Path, help="write the results to this file")
    ap.add_argument("--readme", action="store_true", help="rewrite the README's Performance block")
    ap.add_argument("--runs", type=int, default=1, help="whole runs; each figure is their median")
    ap.add_argument("--before", type=Path, help="an earlier run's JSON, whose ratios the block shows beside")
    ap.add_argument("--render", type=Path, help="render this run's JSON instead of measuring")
    args = ap.parse_args()
    before = json.loads(args.before.read_text()) if args.before else None
    if args.render:
        block_md = markdown(json.loads(args.render.read_text()), before)
        print(block_md)
        if args.readme:
            write_readme(block_md)
        return
    sizes = [1, 64] if args.quick else [1, 64, 256, 1024, 4096]
    block = 0.05 if args.quick else args.block

    model = quadmanip.Model("qms")
    cfg = json.loads(model.config_json())
    mj = mujoco.MjModel.from_xml_string(mjcf_from_urdf(model.urdf(0.0), cfg))
    mass = sum(cfg[k]["mass"] for k in ("body", "servo", "link1", "link2"))
    hover_n = mass * cfg["gravity"] / 4.0
    rotors = cfg["rotors"]
    hover_a = 2.0 * (hover_n - rotors["thrust_min"]) / (rotors["thrust_max"] - rotors["thrust_min"]) - 1.0

    # At rest 1.5 m up, level, the arm at (0.5, 0.3) rad.
    s0 = np.zeros(17)
    s0[0:3] = [0.0, 0.0, 1.5]
    s0[3] = 1.0
    s0[7:9] = [0.5, 0.3]
    physics_steps = 2_000 if args.quick else 20_000
    runs = [measure(model, mj, s0, hover_n, hover_a, sizes, block, physics_steps) for _ in range(max(1, args.runs))]
    result = {
        "commit": commit(),
        "date": time.strftime("%Y-%m-%d"),
        "machine": f"{cpu_model()} ({platform.machine()}), {os.cpu_count()} cores",
        "sizes": sizes,
        "runs": len(runs),
        **median_of(runs),
    }
    block_md = markdown(result, before)
    print()
    print(block_md)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    if args.readme:
        write_readme(block_md)


if __name__ == "__main__":
    main()
