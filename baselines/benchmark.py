"""The learned-vs-DOB benchmark: one protocol for every policy, held-out episodes, one report.

    python -m baselines.benchmark --task Reach-v1 --suite standard \\
        --policy models/reach-dob --policy dob --policy dob:dob --policy fmrlc --out results/benchmark

Rules (SPEC §7; the symmetric protocol of Kunapuli et al. 2025, "Leveling the Playing Field"):

- every policy runs the same episodes — env ``i`` of a batch seeded with ``--seed`` on the
  held-out evaluation stream, which no training run draws from — under the same observations,
  noise, rates, disturbances and ``--set`` overrides;
- full-horizon episodes: the benchmark never ends an episode on success (``Reach-v1``,
  ``PickPlace-v1``), so the steady-state error is measured on the last 2 s of the horizon;
- per policy, with bootstrap 95 % intervals: success rate (the task's criterion on the true
  state), time to success, steady-state position/orientation error (mean, p95), settling time
  (last exit from 2 cm / 5°), overshoot, effort above hover, chattering, and the compute per
  action counting everything the policy needs (``baselines.policies.compute_cost``);
- sweeps of payload, wind, motor lag, sensor noise, input delay and plant mass, each from zero
  (or nominal) to beyond anything used in training, applied identically to every policy;
- on ``PickPlace-v1`` and ``Track-v1`` the pick and release transients (peak deviation from
  the target after the event, time back within 1 cm); on ``PickPlace-v1`` from runs where the
  goal stays at the grasp pose for ``PICK_HOLD_S`` after the grasp, so the pick is measured
  against a fixed target.

``--out DIR`` writes ``report.md``, ``report.json`` and the plots ``error_vs_time.png``,
``sweeps.png`` (and ``transient.png``); ``--json`` prints the report as JSON; ``--readme FILE``
(repeatable) replaces the block between ``<!-- benchmark:TASK:begin -->`` and
``<!-- benchmark:TASK:end -->`` in FILE with the report's tables, and one between
``<!-- benchmark:TASK:recipes:begin -->`` and ``…:recipes:end -->`` with the recipe table alone
(training seeds grouped: mean and worst, against the DOB).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import re
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from . import metrics
from .common import UsageError, cli_main, json_object, jsonable, task_name, write_json
from .policies import Policy, Rollout, compute_cost, deep_merge, rollout

PROG = "python -m baselines.benchmark"
PICK_HOLD_S = 2.0

# suite -> (episodes, sweep episodes, bootstrap resamples, every sweep value or 5 of them)
SUITES: dict[str, tuple[int, int, int, bool]] = {
    "quick": (8, 4, 200, False),
    "standard": (100, 32, 1000, True),
    "full": (300, 100, 2000, True),
}


def _noise(v: float, base: dict[str, Any]) -> dict[str, Any]:
    return {"noise": {"enabled": v > 0, "mean": v * base["mean"], "std": v * base["std"]}}


# key -> (values, overrides of one value given the task's default noise settings)
SWEEPS: dict[str, tuple[list[float], Callable[[float, dict[str, Any]], dict[str, Any]]]] = {
    "payload_kg": ([0.0, 0.05, 0.1, 0.15, 0.2, 0.3], lambda v, _: {"randomization": {"payload_kg": [v, v]}}),
    "wind_mps": (
        [0.0, 2.0, 4.0, 6.0, 8.0, 10.0],
        lambda v, _: {"randomization": {"wind_speed": [v, v], "wind_gust_std": 0.2 * v}},
    ),
    "motor_lag_s": (
        [0.0, 0.01, 0.02, 0.03, 0.04],
        lambda v, _: {
            "randomization": {"motor_lag_probability": 1.0 if v > 0 else 0.0, "motor_time_constant": [max(v, 1e-4)] * 2}
        },
    ),
    "noise_scale": ([0.0, 0.5, 1.0, 2.0, 3.0], _noise),
    "latency_s": ([0.0, 0.01, 0.02, 0.03, 0.04], lambda v, _: {"randomization": {"input_delay_s": [v, v]}}),
    "mass_scale": (
        [0.8, 0.9, 1.0, 1.1, 1.2],
        lambda v, _: {"randomization": {"mass_scale": [v, v], "inertia_scale": [v, v]}},
    ),
}
SWEEP_UNITS = {
    "payload_kg": "unknown payload held from the start (kg)",
    "wind_mps": "mean wind (m/s), gusts 20 % of it",
    "motor_lag_s": "rotor lag time constant (s)",
    "noise_scale": "sensor noise (x the paper's)",
    "latency_s": "input delay (s)",
    "mass_scale": "plant mass and inertia (x nominal)",
}


# What defines a task's episodes (as opposed to a policy's interface: control rate, actions,
# observation, reward, the DOB's gains): the benchmark pins these to the task's defaults.
TASK_DEFINITION = (
    "episode_seconds",
    "physics_hz",
    "plant",
    "limits",
    "randomization",
    "noise",
    "reach",
    "pick_place",
    "track",
    "trajectory",
)


def full_horizon(task: str) -> dict[str, Any]:
    """What the benchmark sets for every policy: the task's own episodes — every section of
    ``TASK_DEFINITION`` (length, plant, limits, disturbances, goal sampling, objects) at the
    task's defaults — run to the full horizon (no early termination on success) and, on
    ``PickPlace-v1``, with its own carry (the goal moves on at the grasp). A policy is run with
    its training configuration merged under this, so without it one trained with domain
    randomisation, another noise setting, shorter episodes, another start or goal distribution
    or a ``carry_delay`` would be measured on other episodes than every other policy (sweeps
    and the pick-transient run then set their own values, for all alike)."""
    import quadmanip

    defaults = json.loads(quadmanip.default_config_json(task, "setpoint"))
    out: dict[str, Any] = {k: defaults[k] for k in TASK_DEFINITION}
    if task.startswith("Reach"):
        out["reach"]["terminate_on_success"] = False
    if task.startswith("PickPlace"):
        out["pick_place"].update(terminate_on_success=False, carry_delay=0.0)
    return out


def event_spans(task: str, run: Rollout) -> dict[str, list[tuple[int, int, int]]]:
    """Per event kind (``pick``, ``release``), ``(episode, event sample, window end)`` of every
    episode that had it and ran through the window (``PickPlace-v1``: the grasp, then the
    release at the place pose; ``Track-v1``: the schedule's, windows up to the next segment)."""
    out: dict[str, list[tuple[int, int, int]]] = {"pick": [], "release": []}
    n = run.pos_err.shape[1]
    if task.startswith("Track"):
        sc = run.config["track"]["scenario"]
        # Sample k ends agent step k + 1: an event at time t is in sample t/dt − 1.
        starts = [round(seg["start"] / run.dt) - 1 for seg in sc["segments"]]
        for kind, t in (("pick", sc["pick_time"]), ("release", sc["release_time"])):
            e = round(t / run.dt) - 1
            end = min([s for s in starts if s > e] or [run.pos_err.shape[0]])
            out[kind] = [(i, e, end) for i in range(n) if run.lengths[i] >= end]
    elif task.startswith("PickPlace"):
        hold = round(run.config["pick_place"]["carry_delay"] / run.dt)
        for i in range(n):
            length = int(run.lengths[i])
            g = np.flatnonzero(run.grasp[:length, i])
            if g.size and g[0] + hold <= length:
                out["pick"].append((i, int(g[0]), int(g[0]) + hold))
            r = np.flatnonzero(run.success[:length, i])
            if r.size:
                out["release"].append((i, int(r[0]), length))
    return out


def transient_summary(task: str, run: Rollout) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The pick/release metrics of one policy's run, and the error around each event (10th,
    50th, 90th percentile over episodes, mm, from 1 s before to 4 s after)."""
    before, after = round(1.0 / run.dt), round(4.0 / run.dt)
    out: dict[str, Any] = {}
    curves: dict[str, np.ndarray] = {}
    for kind, spans in event_spans(task, run).items():
        peaks, recs, rows = [], [], []
        for i, e, end in spans:
            peak, rec = metrics.transient(run.pos_err[:, i], e, end, run.dt)
            peaks.append(peak)
            recs.append(rec)
            row = np.full(before + after, np.nan)
            lo, hi = max(0, e - before), min(end, e + after)
            row[lo - e + before : hi - e + before] = run.pos_err[lo:hi, i]
            rows.append(row)
        out[f"{kind}_peak_mm"] = 1e3 * metrics.mean(np.array(peaks)) if peaks else math.nan
        out[f"{kind}_recovery_s"] = metrics.mean(np.array(recs)) if recs else math.nan
        out[f"{kind}_episodes"] = len(spans)
        out[f"{kind}_recovered"] = int(np.isfinite(np.array(recs, dtype=float)).sum())
        if rows:
            curves[kind] = 1e3 * np.nanpercentile(np.array(rows), [10, 50, 90], axis=0)
    return out, curves


def band(x: np.ndarray) -> np.ndarray:
    """10th, 50th and 90th percentile over episodes at every sample (NaN-aware)."""
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanpercentile(x, [10, 50, 90], axis=1)


def fmt_ci(v: float, ci: list[float], digits: int = 1, scale: float = 1.0, unit: str = "") -> str:
    """``v`` with its interval, ``12.3 [11.0, 13.9]``; a dash where there is no value."""
    if v is None or not np.isfinite(v):
        return "–"
    lo, hi = ci
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return f"{scale * v:.{digits}f}{unit}"
    return f"{scale * v:.{digits}f}{unit} [{scale * lo:.{digits}f}, {scale * hi:.{digits}f}]"


MAIN_COLUMNS = [
    ("success", "success_rate", 0, 100.0, " %"),
    ("time to success (s)", "time_to_success_s_mean", 2, 1.0, ""),
    ("steady pos. error mean (mm)", "steady_pos_err_mm_mean", 2, 1.0, ""),
    ("p95 (mm)", "steady_pos_err_mm_p95", 2, 1.0, ""),
    ("steady ori. error mean (°)", "steady_ori_err_deg_mean", 2, 1.0, ""),
    ("p95 (°)", "steady_ori_err_deg_p95", 2, 1.0, ""),
    ("settling (s)", "settling_time_s_mean", 2, 1.0, ""),
    ("overshoot (mm)", "overshoot_mm_mean", 1, 1.0, ""),
    ("effort above hover (RMS)", "effort_above_hover_rms", 3, 1.0, ""),
    ("chattering (TV/s)", "chattering_tv_per_s", 1, 1.0, ""),
]


def main_table(report: dict[str, Any]) -> str:
    head = ["policy", *[c[0] for c in MAIN_COLUMNS], "compute per action (µs)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in report["policies"]:
        cells = [f"`{r['policy']}`"]
        for _, key, digits, scale, unit in MAIN_COLUMNS:
            cells.append(fmt_ci(r[key], r[f"{key}_ci"], digits, scale, unit))
        cells.append(f"{r['compute_us_per_action']:.1f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def sweep_tables(report: dict[str, Any]) -> str:
    parts = []
    labels = [r["policy"] for r in report["policies"]]
    for key, sw in report["sweeps"].items():
        vals = sw["values"]
        head = [f"{key}: {SWEEP_UNITS[key]}", *[f"{v:g}" for v in vals]]
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for lab in labels:
            s = sw[lab]
            cells = [
                f"{100 * a:.0f} % / {b:.1f}" if np.isfinite(b) else f"{100 * a:.0f} % / –"
                for a, b in zip(s["success_rate"], s["steady_pos_err_mm_mean"])
            ]
            lines.append("| " + " | ".join([f"`{lab}`", *cells]) + " |")
        parts.append("\n".join(lines))
    return "\n\n".join(parts)


def transient_table(report: dict[str, Any]) -> str:
    if not report.get("transient"):
        return ""
    head = ["policy", "pick peak (mm)", "pick recovery (s)", "release peak (mm)", "release recovery (s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for lab, t in report["transient"].items():
        cells = [f"`{lab}`"]
        for kind in ("pick", "release"):
            n, rec = t[f"{kind}_episodes"], t[f"{kind}_recovered"]
            cells.append("–" if not n else f"{t[f'{kind}_peak_mm']:.1f}")
            cells.append(
                "–"
                if not n
                else (f"{t[f'{kind}_recovery_s']:.2f}" if rec else "never") + f" ({rec}/{n} back within 1 cm)"
            )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def recipe_of(spec: str) -> str | None:
    """The recipe a learned policy's run directory belongs to: ``models/reach-motor-seed2`` →
    ``reach-motor`` (its training seeds are ``NAME``, ``NAME-seed1``, …); None for the analytic
    controllers."""
    if spec in ("dob", "fmrlc") or spec.startswith(("dob:", "fmrlc:")):
        return None
    p = Path(spec)
    run = p.parent if p.suffix == ".zip" else p
    if run.name == "checkpoints":  # runs/NAME/checkpoints/model_<N>_steps.zip
        run = run.parent
    return re.sub(r"-seed\d+$", "", run.name)


# Below this steady error (mm) of the DOB a multiple of it is not a measure (PickPlace-v1 with
# the noise off: the DOB holds the place pose to 0.00 mm): the recipe table gives the excess.
RATIO_FLOOR_MM = 0.5


# The analytic controller a recipe of an action mode is measured against where the report has
# it (else the 1 kHz DOB): a motor-level policy against the whole DOB run at its own rate on
# the same observations (issue #12 item 1).
MODE_REFERENCE = {"motor": "dob:motor"}


def recipes(report: dict[str, Any]) -> list[dict[str, Any]]:
    """Per recipe (learned policies grouped by :func:`recipe_of`, in order of appearance):
    the seeds' mean and worst success and steady-state error, and their training wall time;
    where the report has the DOB (``dob``, 1 kHz), the same against it: the steady error as a
    multiple of the DOB's, the pick and release peaks (tasks with transients) and, over every
    sweep value, the largest multiple of the DOB's steady error and the largest success
    shortfall (issue #12's "never worse than the DOB alone by more than 10 %")."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in report["policies"]:
        name = recipe_of(r["spec"])
        if name is not None:
            groups.setdefault(name, []).append(r)
    by_spec = {r["spec"]: r for r in report["policies"]}
    trans = report.get("transient") or {}
    sweeps = report.get("sweeps") or {}
    out = []
    for name, rows in groups.items():
        ref_spec = MODE_REFERENCE.get(rows[0]["action_mode"], "dob")
        dob = by_spec.get(ref_spec) or by_spec.get("dob")
        succ = [r["success_rate"] for r in rows]
        err = [r["steady_pos_err_mm_mean"] for r in rows]
        minutes = [r["train_minutes"] for r in rows if r.get("train_minutes") is not None]
        g: dict[str, Any] = {
            "recipe": name,
            "action_mode": rows[0]["action_mode"],
            "seeds": len(rows),
            "success_mean": float(np.mean(succ)),
            "success_worst": float(np.min(succ)),
            "steady_pos_err_mm_mean": float(np.mean(err)),
            "steady_pos_err_mm_worst": float(np.max(err)),
            "train_minutes_mean": float(np.mean(minutes)) if minutes else None,
            "train_minutes_max": float(np.max(minutes)) if minutes else None,
        }
        if dob is not None:
            g["reference"] = dob["spec"]
            base = dob["steady_pos_err_mm_mean"]
            if base >= RATIO_FLOOR_MM:
                ratio = [e / base for e in err]
                g["vs_dob_err_mean"], g["vs_dob_err_worst"] = float(np.mean(ratio)), float(np.max(ratio))
            else:  # a multiple of (nearly) zero says nothing: the excess in mm instead
                g["vs_dob_err_excess_mean"] = float(np.mean(err)) - base
                g["vs_dob_err_excess_worst"] = float(np.max(err)) - base
            for kind in ("pick", "release"):
                ref = trans.get(dob["policy"], {}).get(f"{kind}_peak_mm")
                peaks = [trans.get(r["policy"], {}).get(f"{kind}_peak_mm") for r in rows]
                if ref is None or any(v is None for v in peaks):
                    continue
                g[f"{kind}_peak_mm_mean"], g[f"{kind}_peak_mm_worst"] = float(np.mean(peaks)), float(np.max(peaks))
                g[f"{kind}_peak_vs_dob_mean"] = float(np.mean(peaks)) / ref - 1.0
                g[f"{kind}_peak_vs_dob_worst"] = float(np.max(peaks)) / ref - 1.0
                # Episodes back within 1 cm after the event: the worst seed's and the DOB's.
                counts = [
                    (t.get(f"{kind}_recovered"), t.get(f"{kind}_episodes"))
                    for t in (trans.get(spec, {}) for spec in [r["policy"] for r in rows] + [dob["policy"]])
                ]
                if all(k is not None and n for k, n in counts):
                    *mine, ref_count = counts
                    g[f"{kind}_recovered_worst"] = list(min(mine, key=lambda kn: kn[0] / kn[1]))
                    g[f"{kind}_recovered_dob"] = list(ref_count)
            worst_err, worst_drop = -math.inf, -math.inf
            for sw in sweeps.values():
                ref_sw = sw.get(dob["policy"])
                if ref_sw is None:
                    continue
                for r in rows:
                    mine = sw.get(r["policy"])
                    if mine is None:
                        continue
                    for e, e0, s1, s0 in zip(
                        mine["steady_pos_err_mm_mean"],
                        ref_sw["steady_pos_err_mm_mean"],
                        mine["success_rate"],
                        ref_sw["success_rate"],
                        strict=True,
                    ):
                        worst_drop = max(worst_drop, s0 - s1)
                        if math.isfinite(e0) and e0 >= RATIO_FLOOR_MM and s0 > 0:
                            worst_err = max(worst_err, e / e0 if math.isfinite(e) else math.inf)
            if worst_drop > -math.inf:
                g["sweep_err_vs_dob_worst"] = worst_err if worst_err > -math.inf else None
                g["sweep_success_drop_worst"] = worst_drop
        out.append(g)
    return out


def recipe_table(report: dict[str, Any]) -> str:
    """The recipes of :func:`recipes` as a table; the columns against the DOB appear where
    the report has them."""
    rows = recipes(report)
    if not rows:
        return ""

    def has(key: str) -> bool:
        return any(key in r for r in rows)

    head = ["recipe", "mode", "seeds", "success mean (worst)", "steady pos. error mean (worst), mm"]
    vs = has("vs_dob_err_mean") or has("vs_dob_err_excess_mean")
    if vs:
        head.append("against the DOB's")
    kinds = [k for k in ("pick", "release") if has(f"{k}_peak_mm_mean")]
    head += [f"{k} peak mean (worst), mm, vs DOB" for k in kinds]
    recovered = [k for k in kinds if has(f"{k}_recovered_worst")]
    if recovered:
        head.append(f"{' / '.join(recovered)} back within 1 cm, worst seed (DOB)")
    if has("sweep_success_drop_worst"):
        head.append("sweeps, worst: error × DOB / success − DOB")
    head.append("training time mean (max), min")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [
            f"`{r['recipe']}`",
            r["action_mode"],
            str(r["seeds"]),
            f"{100 * r['success_mean']:.0f} % ({100 * r['success_worst']:.0f} %)",
            f"{r['steady_pos_err_mm_mean']:.2f} ({r['steady_pos_err_mm_worst']:.2f})",
        ]
        if vs:
            of = "" if r.get("reference", "dob") == "dob" else f" of `{r['reference']}`"
            if "vs_dob_err_mean" in r:
                cells.append(f"{r['vs_dob_err_mean']:.2f}× ({r['vs_dob_err_worst']:.2f}×){of}")
            elif "vs_dob_err_excess_mean" in r:
                cells.append(f"{r['vs_dob_err_excess_mean']:+.2f} mm ({r['vs_dob_err_excess_worst']:+.2f} mm){of}")
            else:
                cells.append("–")
        for k in kinds:
            cells.append(
                f"{r[f'{k}_peak_mm_mean']:.1f} ({r[f'{k}_peak_mm_worst']:.1f}), "
                f"{100 * r[f'{k}_peak_vs_dob_mean']:+.0f} % ({100 * r[f'{k}_peak_vs_dob_worst']:+.0f} %)"
                if f"{k}_peak_mm_mean" in r
                else "–"
            )
        if recovered:
            cells.append(
                f"{', '.join('{}/{}'.format(*r[f'{k}_recovered_worst']) for k in recovered)} "
                f"({', '.join('{}/{}'.format(*r[f'{k}_recovered_dob']) for k in recovered)})"
                if all(f"{k}_recovered_worst" in r for k in recovered)
                else "–"
            )
        if has("sweep_success_drop_worst"):
            e = r.get("sweep_err_vs_dob_worst")
            cells.append(
                "–"
                if "sweep_success_drop_worst" not in r
                else f"{'–' if e is None else f'{e:.2f}×'} / {-100 * r['sweep_success_drop_worst'] + 0.0:+.0f} pts"
            )
        t = r["train_minutes_mean"]
        cells.append("–" if t is None else f"{t:.1f} ({r['train_minutes_max']:.1f})")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown(report: dict[str, Any]) -> str:
    p = report["protocol"]
    out = [
        f"# Benchmark: {report['task']}",
        "",
        f"`{p['command']}`",
        "",
        f"{p['episodes']} held-out episodes (seed {p['seed']}, evaluation stream), the same for every policy; "
        f"full horizon ({p['episode_seconds']:g} s, no early termination on success); overrides for every policy: "
        f"`{json.dumps(p['overrides'])}`. Intervals are bootstrap 95 % ({p['bootstrap']} resamples). "
        f"Steady state: the last 2 s. Compute: one env, one thread, median of 5 blocks. "
        f"Machine: {p['machine']}; {p['seconds']:.0f} s.",
        "",
        main_table(report),
        "",
    ]
    if recipe_table(report):
        out += ["Training seeds grouped by recipe:", "", recipe_table(report), ""]
    for r in report["policies"]:
        out.append(
            f"- `{r['policy']}`: {r['action_mode']} mode; outcomes {r['outcomes']}; compute = {r['compute_note']}"
        )
    if report.get("transient"):
        out += ["", "## Pick and release transients", "", transient_table(report)]
        if report["task"].startswith("PickPlace"):
            out += ["", f"(Runs where the goal stays at the grasp pose for {PICK_HOLD_S:g} s after the grasp.)"]
    if report["sweeps"]:
        out += [
            "",
            f"## Sweeps (success / steady position error in mm; {p['sweep_episodes']} episodes per value)",
            "",
            sweep_tables(report),
        ]
    out += ["", "![error vs time](error_vs_time.png)"]
    if report["sweeps"]:
        out.append("![sweeps](sweeps.png)")
    if report.get("transient"):
        out.append("![transient](transient.png)")
    return "\n".join(out) + "\n"


def plots(report: dict[str, Any], curves: dict[str, Any], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [r["policy"] for r in report["policies"]]
    colors = {lab: f"C{k}" for k, lab in enumerate(labels)}
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.2))
    for lab in labels:
        t, pos, ori = curves["time"][lab]
        for ax, b in ((axes[0], pos), (axes[1], ori)):
            ax.plot(t, b[1], color=colors[lab], label=lab, lw=1.4)
            ax.fill_between(t, b[0], b[2], color=colors[lab], alpha=0.18, lw=0)
    axes[0].set_ylabel("end-effector position error (mm)")
    axes[1].set_ylabel("end-effector orientation error (°)")
    for ax in axes:
        ax.set_yscale("log")
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{report['task']}: median and 10–90 % band over {report['protocol']['episodes']} episodes")
    fig.tight_layout()
    fig.savefig(out / "error_vs_time.png", dpi=110)
    plt.close(fig)

    if report["sweeps"]:
        keys = list(report["sweeps"])
        fig, axes = plt.subplots(2, len(keys), figsize=(3.2 * len(keys), 6), squeeze=False)
        for c, key in enumerate(keys):
            sw = report["sweeps"][key]
            for lab in labels:
                axes[0, c].plot(
                    sw["values"], [100 * v for v in sw[lab]["success_rate"]], "o-", color=colors[lab], label=lab
                )
                axes[1, c].plot(sw["values"], sw[lab]["steady_pos_err_mm_mean"], "o-", color=colors[lab])
            axes[0, c].set_ylim(-5, 105)
            axes[0, c].set_title(key, fontsize=9)
            axes[1, c].set_xlabel(SWEEP_UNITS[key], fontsize=7)
            axes[1, c].set_yscale("log")
            for r in (0, 1):
                axes[r, c].grid(alpha=0.3, which="both")
        axes[0, 0].set_ylabel("success (%)")
        axes[1, 0].set_ylabel("steady pos. error (mm)")
        axes[0, 0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / "sweeps.png", dpi=100)
        plt.close(fig)

    if curves.get("transient"):
        kinds = ["pick", "release"]
        fig, axes = plt.subplots(1, 2, figsize=(12, 4))
        for ax, kind in zip(axes, kinds):
            for lab in labels:
                b = curves["transient"].get(lab, {}).get(kind)
                if b is None:
                    continue
                t = (np.arange(b.shape[1]) - round(1.0 / report["dt"])) * report["dt"]
                ax.plot(t, b[1], color=colors[lab], label=lab)
                ax.fill_between(t, b[0], b[2], color=colors[lab], alpha=0.18, lw=0)
            ax.axvline(0, color="k", lw=0.8)
            ax.axhline(10, color="k", lw=0.6, ls="--")
            ax.set_title(f"{kind} (t = 0)")
            ax.set_xlabel("time from the event (s)")
            ax.set_ylabel("position error to the target (mm)")
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "transient.png", dpi=110)
        plt.close(fig)


def readme_blocks(report: dict[str, Any]) -> dict[str, str]:
    """What ``--readme`` writes: the full block (``""``) and the recipe table alone."""
    recipes_md = recipe_table(report)
    block = [main_table(report)]
    if recipes_md:
        block += ["", recipes_md]
    if report["transient"]:
        block += ["", transient_table(report)]
    if report["sweeps"]:
        n = report["protocol"]["sweep_episodes"]
        block += ["", f"Sweeps: success / steady position error (mm), {n} episodes per value.", ""]
        block.append(sweep_tables(report))
    return {"": "\n".join(block), "recipes": recipes_md}


def replace_readme_block(path: Path, task: str, blocks: dict[str, str]) -> None:
    """Replaces, in ``path``, every block ``<!-- benchmark:TASK[:KIND]:begin -->`` …
    ``<!-- benchmark:TASK[:KIND]:end -->`` whose kind ``blocks`` has (``""``: the full report
    block, ``"recipes"``: the recipe table alone); at least one must be there."""
    try:
        src = path.read_text()
    except FileNotFoundError:
        raise UsageError(f"--readme: no such file {str(path)!r}") from None
    found = False
    for kind, text in blocks.items():
        tag = f"benchmark:{task}" + (f":{kind}" if kind else "")
        begin, end = f"<!-- {tag}:begin -->", f"<!-- {tag}:end -->"
        if begin not in src or end not in src:
            continue
        head, rest = src.split(begin, 1)
        _, tail = rest.split(end, 1)
        src = f"{head}{begin}\n{text}\n{end}{tail}"
        found = True
    if not found:
        begin, end = f"<!-- benchmark:{task}:begin -->", f"<!-- benchmark:{task}:end -->"
        raise UsageError(f"--readme: {path} has no `{begin}` … `{end}` block (nor a `:recipes` one)")
    path.write_text(src)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--task", default="Reach-v1", help="Gymnasium id (quadmanip/Reach-v1) or short id (Reach-v1)")
    ap.add_argument(
        "--policy",
        action="append",
        default=None,
        help="model.zip | run dir | models/NAME | dob | dob:MODE | fmrlc (repeatable)",
    )
    ap.add_argument("--suite", default="standard", help=f"one of {', '.join(SUITES)}")
    ap.add_argument("--episodes", type=int, default=None, help="episodes per policy (default: the suite's)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", default="{}", help="env configuration overrides (JSON object) for every policy")
    ap.add_argument("--sweep", action="append", default=None, help=f"only these sweeps (of {', '.join(SWEEPS)})")
    ap.add_argument("--no-sweeps", action="store_true", help="skip the sweeps")
    ap.add_argument("--sweep-episodes", type=int, default=None, help="episodes per sweep value (default: the suite's)")
    ap.add_argument("--json", action="store_true", help="print the report as JSON")
    ap.add_argument("--out", type=Path, default=None, help="write report.md, report.json and the plots here")
    ap.add_argument(
        "--readme",
        type=Path,
        action="append",
        default=None,
        help="replace this file's benchmark blocks for the task: the full one and/or `:recipes` (repeatable)",
    )
    ns = ap.parse_args(argv)
    ns.argv = list(sys.argv[1:] if argv is None else argv)
    return ns


def main(argv: list[str] | None = None) -> int:
    return cli_main(PROG, parse_args, run, argv)


def unique_labels(policies: list[Policy]) -> None:
    seen: dict[str, int] = {}
    for p in policies:
        k = seen.get(p.label, 0)
        seen[p.label] = k + 1
        if k:
            p.label = f"{p.label} #{k + 1}"


def run(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    task = task_name(args.task)
    if args.suite not in SUITES:
        raise UsageError(f"--suite: unknown suite {args.suite!r} (known: {', '.join(SUITES)})")
    episodes, sweep_eps, reps, all_values = SUITES[args.suite]
    if args.episodes is not None:
        if not 1 <= args.episodes <= 10_000:
            raise UsageError(f"--episodes: must be in 1..=10000, got {args.episodes}")
        episodes = args.episodes
    if args.sweep_episodes is not None:
        if not 1 <= args.sweep_episodes <= 10_000:
            raise UsageError(f"--sweep-episodes: must be in 1..=10000, got {args.sweep_episodes}")
        sweep_eps = args.sweep_episodes
    if args.seed < 0 or args.seed >= 2**64:
        raise UsageError(f"--seed: must be in 0..2**64, got {args.seed}")
    user = json_object("--set", args.set)
    if user.get("seed_stream", "eval") != "eval":
        raise UsageError("--set: seed_stream: the benchmark always runs the held-out 'eval' stream")
    sweeps = [] if args.no_sweeps else (args.sweep or list(SWEEPS))
    for key in sweeps:
        if key not in SWEEPS:
            raise UsageError(f"--sweep: unknown sweep {key!r} (known: {', '.join(SWEEPS)})")
    base = deep_merge(full_horizon(task), user)
    specs = args.policy or ["dob", "dob:dob", "fmrlc"]
    policies = [Policy(s, task, {}) for s in specs]
    unique_labels(policies)
    import quadmanip

    default_noise = json.loads(quadmanip.default_config_json(task, "setpoint"))["noise"]
    results: list[dict[str, Any]] = []
    time_curves: dict[str, Any] = {}
    transients: dict[str, Any] = {}
    transient_curves: dict[str, Any] = {}
    dt = 0.0
    episode_seconds = 0.0
    try:
        for p in policies:
            r = rollout(p, episodes, args.seed, base)
            dt, episode_seconds = r.dt, float(r.config["episode_seconds"])
            per_ep = metrics.episode_metrics(r, task)
            row: dict[str, Any] = {"policy": p.label, "spec": p.spec, "action_mode": p.mode, "episodes": episodes}
            row.update(metrics.summarize(per_ep, reps))
            row.update(compute_cost(p, r))
            row["train_minutes"] = p.train_minutes()
            outcomes: dict[str, int] = {}
            for o in r.outcomes:
                outcomes[o] = outcomes.get(o, 0) + 1
            row["outcomes"] = outcomes
            row["per_episode"] = {
                k: [None if not np.isfinite(x) else float(x) for x in v.astype(float)] for k, v in per_ep.items()
            }
            results.append(row)
            t = (np.arange(r.pos_err.shape[0]) + 1) * r.dt
            time_curves[p.label] = (t, 1e3 * band(r.pos_err), np.degrees(band(r.ori_err)))
            if task.startswith(("Track", "PickPlace")):
                tr_run = r
                if task.startswith("PickPlace"):
                    tr_run = rollout(
                        p, episodes, args.seed, deep_merge(base, {"pick_place": {"carry_delay": PICK_HOLD_S}})
                    )
                transients[p.label], transient_curves[p.label] = transient_summary(task, tr_run)
        sweep_out: dict[str, Any] = {}
        for key in sweeps:
            values, make = SWEEPS[key]
            if not all_values:
                values = values[:5]
            entry: dict[str, Any] = {"values": values}
            for p in policies:
                succ, err = [], []
                for v in values:
                    r = rollout(p, sweep_eps, args.seed, deep_merge(base, make(v, default_noise)))
                    per_ep = metrics.episode_metrics(r, task)
                    succ.append(metrics.mean(per_ep["success"].astype(float)))
                    err.append(metrics.mean(per_ep["steady_pos_err_mm"]))
                entry[p.label] = {"success_rate": succ, "steady_pos_err_mm_mean": err}
            sweep_out[key] = entry
    except quadmanip.QuadmanipError as e:
        raise UsageError(f"{e}") from None
    report: dict[str, Any] = {
        "task": task,
        "dt": dt,
        "protocol": {
            "command": " ".join([PROG, *map(shlex.quote, args.argv)]),
            "suite": args.suite,
            "episodes": episodes,
            "sweep_episodes": sweep_eps,
            "seed": args.seed,
            "seed_stream": "eval",
            "episode_seconds": episode_seconds,
            "overrides": base,
            "bootstrap": reps,
            "machine": f"{platform.machine()}, {__import__('os').cpu_count()} cores, {platform.python_implementation()} {platform.python_version()}",
            "seconds": time.perf_counter() - t_start,
        },
        "policies": results,
        "sweeps": sweep_out,
        "transient": transients,
    }
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        write_json(args.out / "report.json", jsonable(report))
        (args.out / "report.md").write_text(markdown(report))
        plots(report, {"time": time_curves, "transient": transient_curves}, args.out)
    for path in args.readme or []:
        replace_readme_block(path, task, readme_blocks(report))
    if args.json:
        print(json.dumps(jsonable(report), indent=2))
    else:
        print(markdown(report))
        if args.out is not None:
            print(f"wrote {args.out / 'report.md'}, {args.out / 'report.json'} and the plots")
    return 0


if __name__ == "__main__":
    sys.exit(main())
