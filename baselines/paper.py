"""The paper's comparison (§5, Figs. 4–6): DOB vs FMRLC on the pick-and-release scenario.

    python -m baselines.paper --out results/paper [--seed 0] [--no-noise]

Both controllers run at 1 kHz on the `Track-v1` schedule (70 s through the paper's operating
regions, 150 g picked at 15 s and released at 55 s, the paper's measurement noise), in Rust.
Writes into ``--out``:
- ``fig4_joint_space.png``: quadrotor/joint-space response ``X, Y, Z, φ, θ, ψ, θ1, θ2`` against
  the references (Fig. 4);
- ``fig5_task_space.png``: end-effector position and orientation against the targets (Fig. 5);
- ``fig6_efforts.png``: the control efforts ``F1..F4, τ1, τ2`` (Fig. 6);
- ``table.md`` / ``table.json``: tracking errors per segment, peak deviation and recovery after
  the pick and the release, control effort (RMS), chattering (total variation of the inputs
  per second), compute time per controller call and the DOB/FMRLC ratio, and the ``Track-v1``
  environment's own episode statistics for both controllers (set points from its reference).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .common import UsageError, cli_main, write_json

PROG = "python -m baselines.paper"
CONTROLLERS = ("dob", "fmrlc")
COLORS = {"dob": "tab:blue", "fmrlc": "tab:red"}


def run_scenarios(noise: bool, seed: int) -> dict[str, dict[str, Any]]:
    import quadmanip

    out = {}
    for c in CONTROLLERS:
        summary, log, cols = quadmanip.paper_scenario(c, noise=noise, seed=seed, log_hz=1000.0)
        out[c] = {"summary": summary, "log": log, "col": {n: i for i, n in enumerate(cols)}}
    return out


def track_env_stats(noise: bool, seed: int) -> dict[str, dict[str, Any]]:
    """One `Track-v1` episode per controller in setpoint mode, driven by the env's reference."""
    from quadmanip.sb3 import make_vec_env

    stats = {}
    for c in CONTROLLERS:
        env = make_vec_env(
            "Track-v1", num_envs=1, action_mode="setpoint", seed=seed, controller=c, noise={"enabled": noise}
        )
        env.reset()
        while True:
            _, _, dones, infos = env.step(env.reference_actions())
            if dones[0]:
                stats[c] = {**infos[0]["episode_stats"], "outcome": infos[0].get("termination_reason") or "truncated"}
                break
        env.close()
    return stats


def metrics(run: dict[str, Any]) -> dict[str, Any]:
    log, col, s = run["log"], run["col"], run["summary"]
    u = log[:, [col[k] for k in ("F1", "F2", "F3", "F4", "tau1", "tau2")]]
    dur = log[-1, col["t"]] - log[0, col["t"]]
    tv = np.abs(np.diff(u, axis=0)).sum(axis=0) / dur
    zeta = ["X", "Y", "Z", "psi", "theta1", "theta2"]
    err = np.stack([log[:, col[z]] - log[:, col[z + "_ref"]] for z in zeta], axis=1)
    err[:, 3] = (err[:, 3] + math.pi) % (2 * math.pi) - math.pi
    return {
        "segments": [
            {
                "span_s": seg["span"],
                "final_pos_err_mm": None if seg["final_pos_err_m"] is None else 1e3 * seg["final_pos_err_m"],
                "final_ori_err_deg": None
                if seg["final_ori_err_rad"] is None
                else math.degrees(seg["final_ori_err_rad"]),
                "settling_time_s": seg["settling_time_s"],
            }
            for seg in s["segments"]
        ],
        "events": {
            e["kind"]: {"peak_deviation_mm": 1e3 * e["peak_deviation_m"], "recovery_time_s": e["recovery_time_s"]}
            for e in s["events"]
        },
        "zeta_rms_error": dict(zip(zeta, np.sqrt((err**2).mean(axis=0)).tolist())),
        "effort_rms": dict(zip(["F1", "F2", "F3", "F4", "tau1", "tau2"], np.sqrt((u**2).mean(axis=0)).tolist())),
        "chattering_tv_per_s": dict(zip(["F1", "F2", "F3", "F4", "tau1", "tau2"], tv.tolist())),
        "thrust_range_n": s["thrust_range_n"],
        "max_joint_torque_nm": s["max_joint_torque_nm"],
        "controller_call_ns": s["mean_controller_ns"],
        "diverged": s["diverged"],
    }


def fmt_table(m: dict[str, dict[str, Any]], env: dict[str, dict[str, Any]], noise: bool, seed: int) -> str:
    d, f = m["dob"], m["fmrlc"]
    lines = [
        f"# DOB vs FMRLC, paper scenario (noise {'on' if noise else 'off'}, seed {seed})",
        "",
        "| metric | DOB | FMRLC |",
        "|---|---:|---:|",
    ]
    for k, (sd, sf) in enumerate(zip(d["segments"], f["segments"])):
        a, b = sd["span_s"]
        lines.append(
            f"| segment {k} ({a:.0f}–{b:.0f} s) final error | {sd['final_pos_err_mm']:.1f} mm, {sd['final_ori_err_deg']:.2f}° "
            f"| {sf['final_pos_err_mm']:.1f} mm, {sf['final_ori_err_deg']:.2f}° |"
        )
    rec = lambda v: "never" if v is None else f"{v:.2f} s"  # noqa: E731
    for ev in ("pick", "release"):
        if ev in d["events"] and ev in f["events"]:
            de, fe = d["events"][ev], f["events"][ev]
            lines.append(
                f"| {ev}: peak deviation, back within 1 cm after | {de['peak_deviation_mm']:.1f} mm, {rec(de['recovery_time_s'])} "
                f"| {fe['peak_deviation_mm']:.1f} mm, {rec(fe['recovery_time_s'])} |"
            )
    for z in ("X", "Y", "Z", "psi", "theta1", "theta2"):
        unit, k = ("mm", 1e3) if z in ("X", "Y", "Z") else ("deg", 180 / math.pi)
        lines.append(
            f"| RMS tracking error {z} | {k * d['zeta_rms_error'][z]:.2f} {unit} | {k * f['zeta_rms_error'][z]:.2f} {unit} |"
        )
    for grp, keys in (
        ("rotor thrusts F1..F4", ["F1", "F2", "F3", "F4"]),
        ("joint torque τ1", ["tau1"]),
        ("joint torque τ2", ["tau2"]),
    ):
        de = np.mean([d["effort_rms"][k] for k in keys])
        fe = np.mean([f["effort_rms"][k] for k in keys])
        lines.append(f"| effort RMS, {grp} | {de:.3f} | {fe:.3f} |")
    for grp, keys in (
        ("rotor thrusts F1..F4", ["F1", "F2", "F3", "F4"]),
        ("joint torque τ1", ["tau1"]),
        ("joint torque τ2", ["tau2"]),
    ):
        dc = np.mean([d["chattering_tv_per_s"][k] for k in keys])
        fc = np.mean([f["chattering_tv_per_s"][k] for k in keys])
        lines.append(f"| chattering (TV/s), {grp} | {dc:.2f} | {fc:.2f} ({fc / dc:.1f}×) |")
    lines.append(
        f"| thrust range | {d['thrust_range_n'][0]:.2f}–{d['thrust_range_n'][1]:.2f} N | {f['thrust_range_n'][0]:.2f}–{f['thrust_range_n'][1]:.2f} N |"
    )
    dn, fn = d["controller_call_ns"], f["controller_call_ns"]
    lines.append(f"| compute per controller call | {dn:.0f} ns | {fn:.0f} ns |")
    lines.append("")
    lines.append(
        f"DOB is {100 * (1 - dn / fn):.0f} % cheaper per call than FMRLC (the paper reports 55 %); "
        "times are means over the 70 000 calls of the run on this machine."
    )
    if env:
        lines += ["", "`Track-v1` episode (setpoint mode, the env's reference set points, same seed):", ""]
        lines += [
            "| | success | final pos err | effort RMS | chattering (TV/s) | outcome |",
            "|---|---|---:|---:|---:|---|",
        ]
        for c in CONTROLLERS:
            e = env[c]
            lines.append(
                f"| {c.upper()} | {'yes' if e['success'] > 0.5 else 'no'} | {1e3 * e['final_pos_err']:.1f} mm "
                f"| {e['effort_rms']:.3f} | {e['chattering']:.2f} | {e['outcome']} |"
            )
    return "\n".join(lines) + "\n"


# Angles (rad) that wrap at ±π in the log; plotted unwrapped so a wrap is not drawn as a jump.
ANGLES = {"phi", "theta", "psi", "phi_e", "theta_e", "psi_e"}


def continuous(y: np.ndarray, like: np.ndarray | None = None) -> np.ndarray:
    """``y`` without 2π jumps: within half a turn of ``like`` (its reference) if given, else
    unwrapped. (Near θ_e = ±90° the Z-Y-X angles φ_e, ψ_e are singular and still move fast.)"""
    if like is None:
        return np.unwrap(y)
    return like + np.angle(np.exp(1j * (y - like)))


def plots(runs: dict[str, dict[str, Any]], out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    events = [15.0, 55.0]

    def figure(panels, title, name, refs=None):
        n = len(panels)
        fig, axes = plt.subplots((n + 1) // 2, 2, figsize=(13, 2.3 * ((n + 1) // 2)), sharex=True)
        for ax, (key, label, scale) in zip(axes.flat, panels):
            angle = key in ANGLES
            ref = None
            if refs and key in refs:
                log, col = runs["dob"]["log"], runs["dob"]["col"]
                ref = np.unwrap(log[:, col[refs[key]]]) if angle else log[:, col[refs[key]]]
            for c in reversed(CONTROLLERS):  # DOB drawn over FMRLC
                log, col = runs[c]["log"], runs[c]["col"]
                t = log[:, col["t"]]
                y = continuous(log[:, col[key]], ref) if angle else log[:, col[key]]
                ax.plot(t, scale * y, color=COLORS[c], lw=0.7, label=c.upper())
            if ref is not None:
                ax.plot(runs["dob"]["log"][:, runs["dob"]["col"]["t"]], scale * ref, "k--", lw=0.8, label="reference")
            for e in events:
                ax.axvline(e, color="0.6", lw=0.6, ls=":")
            ax.set_ylabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
        for ax in axes.flat[n:]:
            ax.axis("off")
        handles, labels = axes.flat[0].get_legend_handles_labels()
        order = sorted(range(len(labels)), key=lambda i: labels[i] != "DOB")
        axes.flat[0].legend([handles[i] for i in order], [labels[i] for i in order], fontsize=7, loc="best")
        for ax in axes[-1]:
            ax.set_xlabel("t (s)", fontsize=8)
        fig.suptitle(title + " (pick at 15 s, release at 55 s)", fontsize=10)
        fig.tight_layout()
        p = out / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)

    deg = 180 / math.pi
    figure(
        [
            ("X", "X (m)", 1.0),
            ("Y", "Y (m)", 1.0),
            ("Z", "Z (m)", 1.0),
            ("psi", "ψ (deg)", deg),
            ("phi", "φ (deg)", deg),
            ("theta", "θ (deg)", deg),
            ("theta1", "θ1 (deg)", deg),
            ("theta2", "θ2 (deg)", deg),
        ],
        "Quadrotor/joint-space response (Fig. 4)",
        "fig4_joint_space.png",
        refs={
            "X": "X_ref",
            "Y": "Y_ref",
            "Z": "Z_ref",
            "psi": "psi_ref",
            "theta1": "theta1_ref",
            "theta2": "theta2_ref",
        },
    )
    figure(
        [
            ("x_e", "x_e (m)", 1.0),
            ("y_e", "y_e (m)", 1.0),
            ("z_e", "z_e (m)", 1.0),
            ("phi_e", "φ_e (deg)", deg),
            ("theta_e", "θ_e (deg)", deg),
            ("psi_e", "ψ_e (deg)", deg),
        ],
        "End-effector-space response (Fig. 5)",
        "fig5_task_space.png",
        refs={"x_e": "xd_e", "y_e": "yd_e", "z_e": "zd_e", "phi_e": "phid_e", "theta_e": "thetad_e", "psi_e": "psid_e"},
    )
    figure(
        [
            ("F1", "F1 (N)", 1.0),
            ("F2", "F2 (N)", 1.0),
            ("F3", "F3 (N)", 1.0),
            ("F4", "F4 (N)", 1.0),
            ("tau1", "τ1 (N·m)", 1.0),
            ("tau2", "τ2 (N·m)", 1.0),
        ],
        "Control efforts (Fig. 6)",
        "fig6_efforts.png",
    )
    return paths


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="output directory")
    ap.add_argument("--seed", type=int, default=0, help="seed of the measurement noise")
    ap.add_argument("--no-noise", action="store_true", help="without the paper's measurement noise")
    ap.add_argument("--no-env", action="store_true", help="skip the Track-v1 environment episodes")
    return ap.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    return cli_main(PROG, parse_args, run, argv)


def run(args: argparse.Namespace) -> int:
    if args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    noise = not args.no_noise
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"--out: cannot create {args.out}: {e}") from None
    runs = run_scenarios(noise, args.seed)
    m = {c: metrics(runs[c]) for c in CONTROLLERS}
    env = {} if args.no_env else track_env_stats(noise, args.seed)
    text = fmt_table(m, env, noise, args.seed)
    (args.out / "table.md").write_text(text)
    write_json(args.out / "table.json", {"noise": noise, "seed": args.seed, "controllers": m, "track_env": env})
    paths = plots(runs, args.out)
    print(text)
    print("wrote " + ", ".join(str(p) for p in [args.out / "table.md", args.out / "table.json", *paths]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
