"""The env's own load feed-forward (``actions.residual_reference_load``) as a policy (session 27).

``python baselines/experiments/2026-12-23/teacher.py RUN/config.json [KEY=JSON ...]`` (from the
repo root): a training run's env configuration, the benchmark's episodes (100 held-out,
evaluation stream, seed 0, full horizon, the grasp pose held 2 s), acted on with the env's
reference action (``reference_actions()``, the kickstarting teacher) and with zero (the DOB
alone). ``KEY=JSON`` overrides ``actions.KEY`` (e.g. ``residual_washout=null``). Prints the
pick and release peaks (mm, the benchmark's definitions) of both.
"""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))
import quadmanip  # noqa: E402
from baselines.benchmark import full_horizon  # noqa: E402
from baselines.policies import deep_merge  # noqa: E402

N = 100


def peaks(err: np.ndarray, held: np.ndarray, dt: float) -> tuple[float, float]:
    """Mean pick and release peaks (mm) of ``err`` (steps × episodes, m) by the benchmark's
    definitions: 2 s from the grasp (the first step ``held``), and from the release (the first
    step not ``held`` after it) to the episode's end."""
    hold = round(2.0 / dt)
    picks, releases = [], []
    for i in range(err.shape[1]):
        g = np.flatnonzero(held[:, i])
        if not g.size:
            continue
        picks.append(err[g[0] : g[0] + hold, i].max())
        r = np.flatnonzero(~held[g[0] :, i])
        if r.size:
            releases.append(err[g[0] + r[0] :, i].max())
    return 1e3 * float(np.mean(picks)), 1e3 * float(np.mean(releases))


def run(over: dict, teacher: bool) -> tuple[float, float]:
    env = quadmanip.QuadmanipVectorEnv("PickPlace-v1", num_envs=N, action_mode="residual", seed=0, **over)
    ix = {n: i for i, n in enumerate(env.obs_names)}
    obs, _ = env.reset(seed=0)
    errs, helds = [], []
    for _ in range(int(env._spec["max_steps"])):
        a = np.zeros((N, len(env.action_names)), np.float32)
        if teacher:
            a = np.asarray(env._native.reference_actions(), np.float32).reshape(N, -1)
        obs, _, _, _, info = env.step(a)
        errs.append(np.array(info["pos_err"]))
        helds.append(obs[:, ix["payload_held"]] > 0.5)
    return peaks(np.array(errs), np.array(helds), env._spec["control_dt"])


if __name__ == "__main__":
    cfg = json.loads(Path(sys.argv[1]).read_text())
    over = deep_merge(
        deep_merge(cfg["env_config"], full_horizon("PickPlace-v1")),
        {"pick_place": {"carry_delay": 2.0}, "seed_stream": "eval"},
    )
    for kv in sys.argv[2:]:
        key, value = kv.split("=", 1)
        over["actions"][key] = json.loads(value)
    d, t = run(over, False), run(over, True)
    print(f"DOB     pick {d[0]:.1f} mm, release {d[1]:.1f} mm")
    print(
        f"teacher pick {t[0]:.1f} mm ({100 * (t[0] / d[0] - 1):+.0f} %), "
        f"release {t[1]:.1f} mm ({100 * (t[1] / d[1] - 1):+.0f} %)"
    )
