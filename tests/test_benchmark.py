"""``baselines.benchmark`` end to end on its ``quick`` suite: the report and what it measures,
the held-out protocol, transients, argument errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from cli_runner import cli

import quadmanip
from baselines import metrics
from baselines.benchmark import SWEEPS
from baselines.policies import Policy, rollout


def test_the_quick_benchmark_writes_the_report_and_tells_policies_apart(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- benchmark:Reach-v1:begin -->\nold\n<!-- benchmark:Reach-v1:end -->\nrest\n")
    out = tmp_path / "b"
    r = cli(
        "benchmark",
        "--task",
        "Reach-v1",
        "--suite",
        "quick",
        "--policy",
        "dob",
        "--policy",
        "dob:dob",
        "--json",
        "--out",
        str(out),
        "--readme",
        str(readme),
    )
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    for f in ("report.md", "report.json", "error_vs_time.png", "sweeps.png"):
        assert (out / f).stat().st_size > 1000, f
    assert json.loads((out / "report.json").read_text()) == rep
    assert rep["protocol"]["seed_stream"] == "eval" and rep["protocol"]["episodes"] == 8
    assert rep["protocol"]["overrides"]["reach"]["terminate_on_success"] is False
    dob, pd = rep["policies"]
    assert (dob["policy"], pd["policy"]) == ("dob (1 kHz)", "dob:dob")
    for p in (dob, pd):
        assert p["success_rate"] == 1.0
        for k in metrics.SUMMARY:
            lo, hi = p[f"{k}_ci"]
            assert lo <= p[k] + 1e-12 and p[k] <= hi + 1e-12, (k, p[k], lo, hi)
        assert 0 < p["effort_above_hover_rms"] < 1.0  # the hover thrust (2.9 N) is not in it
        assert p["compute_us_per_action"] > 0 and p["inner_calls_per_action"] == 20
    # Full horizon: the steady state is far inside the 2 cm tolerance, and the 1 kHz DOB is
    # measurably more precise than its 50 Hz outer loop.
    assert dob["steady_pos_err_mm_mean"] < 3.0
    assert dob["steady_pos_err_mm_mean"] < pd["steady_pos_err_mm_mean"]
    assert set(rep["sweeps"]) == set(SWEEPS)
    for key, sw in rep["sweeps"].items():
        assert len(sw["values"]) >= 5, key
        assert min(sw["values"]) == (0.8 if key == "mass_scale" else 0.0)
        for lab in ("dob (1 kHz)", "dob:dob"):
            assert len(sw[lab]["success_rate"]) == len(sw["values"])
            assert len(sw[lab]["steady_pos_err_mm_mean"]) == len(sw["values"])
    # Sweeps that matter degrade the DOB: 40 ms of input delay and 8 m/s of wind.
    assert rep["sweeps"]["latency_s"]["dob (1 kHz)"]["success_rate"][-1] < 0.5
    assert rep["sweeps"]["wind_mps"]["dob (1 kHz)"]["steady_pos_err_mm_mean"][-1] > 10.0
    text = readme.read_text()
    assert text.startswith("intro\n") and text.endswith("rest\n") and "old" not in text
    assert "| `dob (1 kHz)` | 100 %" in text


def test_a_shipped_model_is_benchmarked_into_a_recipes_block(tmp_path):
    full, short = tmp_path / "full.md", tmp_path / "short.md"
    full.write_text("<!-- benchmark:Reach-v1:begin -->\n<!-- benchmark:Reach-v1:end -->\n")
    short.write_text("a\n<!-- benchmark:Reach-v1:recipes:begin -->\nold\n<!-- benchmark:Reach-v1:recipes:end -->\nb\n")
    args = ["--task", "Reach-v1", "--suite", "quick", "--episodes", "2", "--no-sweeps"]
    r = cli(
        "benchmark", *args, "--policy", "models/reach-residual", "--policy", "dob",
        "--readme", str(full), "--readme", str(short),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    text = short.read_text()
    assert text.startswith("a\n") and text.endswith("b\n") and "old" not in text
    assert "| `reach-residual` | residual | 1 | 100 % (100 %) |" in text and "| `dob (1 kHz)`" not in text
    assert "| `dob (1 kHz)` | 100 %" in full.read_text() and "| `reach-residual` | residual | 1 |" in full.read_text()
    none = tmp_path / "none.md"
    none.write_text("nothing\n")
    r = cli("benchmark", *args, "--policy", "dob", "--readme", str(none))
    assert r.returncode == 2 and "has no `<!-- benchmark:Reach-v1:begin -->`" in r.stderr


def test_track_transients_are_measured_against_the_segment_target(tmp_path):
    r = cli(
        "benchmark",
        "--task",
        "Track-v1",
        "--suite",
        "quick",
        "--episodes",
        "2",
        "--policy",
        "dob",
        "--sweep",
        "payload_kg",
        "--sweep-episodes",
        "1",
        "--json",
        "--out",
        str(tmp_path),
    )
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["protocol"]["sweep_episodes"] == 1
    # One episode per value: every success rate is 0 or 1.
    assert set(rep["sweeps"]["payload_kg"]["dob (1 kHz)"]["success_rate"]) <= {0.0, 1.0}
    t = rep["transient"]["dob (1 kHz)"]
    assert t["pick_episodes"] == 2 and t["release_episodes"] == 2
    # The paper scenario's figures (README): ~29 mm peaks, back within 1 cm in 1.5-3.5 s.
    assert 15 < t["pick_peak_mm"] < 45 and 15 < t["release_peak_mm"] < 45, t
    assert 0.5 < t["pick_recovery_s"] < 5 and 0.5 < t["release_recovery_s"] < 5, t
    assert (tmp_path / "transient.png").stat().st_size > 1000
    # Success is judged at the end of Track, so it has no time to success; settling counts
    # from the last segment's start (60 s), like the scenario's per-segment settling.
    p = rep["policies"][0]
    assert p["time_to_success_s_mean"] is None
    assert 3 < p["settling_time_s_mean"] < 8, p["settling_time_s_mean"]


def test_pick_place_transients_hold_the_grasp_pose(tmp_path):
    r = cli(
        "benchmark",
        "--task",
        "PickPlace-v1",
        "--suite",
        "quick",
        "--episodes",
        "4",
        "--policy",
        "dob",
        "--no-sweeps",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    t = json.loads(r.stdout)["transient"]["dob (1 kHz)"]
    assert t["pick_episodes"] == 4 and t["release_episodes"] == 4, t
    assert 0 < t["pick_peak_mm"] < 30 and 0 < t["release_peak_mm"] < 40, t


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--suite", "huge"], "--suite: unknown suite 'huge'"),
        (["--sweep", "gravity"], "--sweep: unknown sweep 'gravity'"),
        (["--set", '{"seed_stream": "train"}'], "held-out 'eval' stream"),
        (["--episodes", "0"], "--episodes: must be in 1..=10000"),
        (["--sweep-episodes", "0"], "--sweep-episodes: must be in 1..=10000"),
        (["--task", "Reach-v0"], "--task: unknown task 'Reach-v0'"),
        (
            ["--policy", "dob", "--readme", "/nonexistent/README.md", "--no-sweeps", "--episodes", "1"],
            "--readme: no such file",
        ),
    ],
)
def test_benchmark_argument_errors_are_named(args, needle):
    r = cli("benchmark", *args)
    assert r.returncode == 2, r.stderr
    assert needle in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_every_policy_runs_the_same_held_out_episodes():
    # Whatever the action mode or controller, episode i starts in the same state with the same
    # goal, drawn from the evaluation stream, not the training one.
    a = rollout(Policy("dob", "Reach-v1", {}), 6, 3)
    b = rollout(Policy("dob:motor", "Reach-v1", {}), 6, 3)
    assert a.config["seed_stream"] == "eval" == b.config["seed_stream"]

    def first_obs(mode: str, **cfg):
        env = quadmanip.QuadmanipVectorEnv("Reach-v1", num_envs=6, action_mode=mode, **cfg)
        obs, _ = env.reset(seed=3)
        names = list(env.obs_names)
        return obs[:, names.index("X") : names.index("dtheta2_goal_q") + 1]

    eval_dob, eval_motor = first_obs("dob", seed_stream="eval"), first_obs("motor", seed_stream="eval")
    train_dob = first_obs("dob")
    np.testing.assert_array_equal(eval_dob, eval_motor)
    assert not any((row == train_dob).all(axis=1).any() for row in eval_dob)


def test_a_policys_training_disturbances_do_not_reach_the_benchmark():
    # A policy trained with domain randomisation, another noise setting, shorter episodes,
    # other objects and a carry delay is benchmarked on the task's own episodes, those of
    # every other policy.
    from baselines.benchmark import full_horizon

    trained = {
        "randomization": {"motor_lag_probability": 0.5, "payload_kg": [0.0, 0.3]},
        "noise": {"enabled": True},
        "pick_place": {"carry_delay": 2.0, "payload_kg": [0.3, 0.4], "reference_settle_time": 1.0},
        "episode_seconds": 5.0,
        "limits": {"max_tilt": 0.5},
    }
    policy = Policy("dob", "PickPlace-v1", trained)
    mine = rollout(policy, 2, 3, full_horizon("PickPlace-v1"))
    ref = rollout(Policy("dob", "PickPlace-v1", {}), 2, 3, full_horizon("PickPlace-v1"))
    for key in ("randomization", "noise", "pick_place", "limits"):
        assert mine.config[key] == ref.config[key], key
    assert mine.config["randomization"]["motor_lag_probability"] == 0.0
    assert mine.config["noise"]["enabled"] is False and mine.config["pick_place"]["carry_delay"] == 0.0
    assert mine.config["episode_seconds"] == 30.0 and mine.pos_err.shape == ref.pos_err.shape == (1500, 2)
    np.testing.assert_array_equal(mine.pos_err, ref.pos_err)


def test_training_refuses_the_evaluation_stream(tmp_path):
    r = cli("train", "--set", '{"seed_stream": "eval"}', "--timesteps", "64", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and "seed_stream" in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_steady_state_and_settling_are_read_from_the_whole_horizon():
    from baselines.policies import Rollout

    dt = 0.02
    t = np.arange(500) * dt
    # Episode 0 settles at 3 s and holds 5 mm; episode 1 leaves the band again at 9 s; episode 2
    # crashes at 4 s.
    pos = np.stack([np.where(t < 3, 0.1, 0.005), np.where((t < 3) | (t > 9), 0.1, 0.005), np.full(500, 0.2)], 1)
    pos[200:, 2] = np.nan
    ori = np.zeros_like(pos)
    run = Rollout(
        dt=dt,
        pos_err=pos,
        ori_err=ori,
        success=np.zeros_like(pos, bool),
        grasp=np.zeros_like(pos, bool),
        stats={
            "success": np.array([1.0, 0, 0]),
            "overshoot": np.zeros(3),
            "effort_above_hover_rms": np.ones(3),
            "chattering": np.ones(3),
        },
        lengths=np.array([500, 500, 200]),
        outcomes=["truncated", "truncated", "crash"],
        config={},
    )
    m = metrics.episode_metrics(run, "Reach-v1")
    assert m["steady_pos_err_mm"][0] == pytest.approx(5.0)
    assert m["steady_pos_err_mm"][1] == pytest.approx(51.55)  # the last 2 s include the exit
    assert m["steady_pos_err_mm"][2] == pytest.approx(200.0)  # the last 2 s before the crash
    assert m["settling_time_s"][0] == pytest.approx(3.0 + dt)
    assert math.isnan(m["settling_time_s"][1]) and math.isnan(m["settling_time_s"][2])
    s = metrics.summarize(m, reps=200)
    assert s["success_rate"] == pytest.approx(1 / 3) and s["settled_episodes"] == 1
    lo, hi = s["success_rate_ci"]
    assert 0.0 <= lo < 1 / 3 < hi <= 1.0


def test_training_seeds_are_grouped_by_recipe_with_mean_and_worst():
    from baselines.benchmark import recipe_of, recipe_table, recipes

    def row(spec, mode, s, e, t):
        return {
            "policy": spec,
            "spec": spec,
            "action_mode": mode,
            "success_rate": s,
            "steady_pos_err_mm_mean": e,
            "train_minutes": t,
        }

    rep = {
        "policies": [
            row("models/reach-motor", "motor", 0.9, 4.0, 20.0),
            row("models/reach-motor-seed1", "motor", 0.8, 6.0, 30.0),
            row("runs/other/model.zip", "dob", 0.5, 9.0, None),
            row("models/reach-motor-seed2/", "motor", 1.0, 5.0, 25.0),
        ]
    }
    assert recipe_of("dob:motor") is None and recipe_of("runs/x-seed12/checkpoints/model_5_steps.zip") == "x"
    got = recipes(rep)
    assert [g["recipe"] for g in got] == ["reach-motor", "other"]
    m = got[0]
    assert m["seeds"] == 3 and m["success_worst"] == 0.8 and m["steady_pos_err_mm_worst"] == 6.0
    assert m["success_mean"] == pytest.approx(0.9) and m["train_minutes_max"] == 30.0
    assert got[1]["train_minutes_mean"] is None
    table = recipe_table(rep)
    assert "| `reach-motor` | motor | 3 | 90 % (80 %) | 5.00 (6.00) | 25.0 (30.0) |" in table
    assert "| `other` | dob | 1 | 50 % (50 %) | 9.00 (9.00) | – |" in table
    # With the DOB in the report: the multiple of its steady error, the transient peaks against
    # its own, and the worst sweep value against it.
    rep["policies"].insert(1, row("dob", "setpoint", 1.0, 2.0, None))
    rep["transient"] = {
        "dob": {"pick_peak_mm": 20.0, "release_peak_mm": 30.0},
        "models/reach-motor": {"pick_peak_mm": 10.0, "release_peak_mm": 21.0},
        "models/reach-motor-seed1": {"pick_peak_mm": 14.0, "release_peak_mm": 24.0},
        "models/reach-motor-seed2/": {"pick_peak_mm": 12.0, "release_peak_mm": 27.0},
    }
    sw = {"success_rate": [1.0, 1.0], "steady_pos_err_mm_mean": [2.0, 4.0]}
    rep["sweeps"] = {
        "payload_kg": {
            "values": [0.0, 0.1],
            "dob": sw,
            "models/reach-motor": {"success_rate": [1.0, 0.75], "steady_pos_err_mm_mean": [2.0, 6.0]},
            "models/reach-motor-seed1": sw,
            "models/reach-motor-seed2/": sw,
        }
    }
    m = recipes(rep)[0]
    assert (m["vs_dob_err_mean"], m["vs_dob_err_worst"]) == (pytest.approx(2.5), 3.0)
    assert m["pick_peak_mm_mean"] == pytest.approx(12.0) and m["pick_peak_vs_dob_mean"] == pytest.approx(-0.4)
    assert m["release_peak_vs_dob_worst"] == pytest.approx(-0.1)
    assert m["sweep_err_vs_dob_worst"] == pytest.approx(1.5) and m["sweep_success_drop_worst"] == pytest.approx(0.25)
    table = recipe_table(rep)
    assert (
        "| `reach-motor` | motor | 3 | 90 % (80 %) | 5.00 (6.00) | 2.50× (3.00×) | 12.0 (14.0), -40 % (-30 %) "
        "| 24.0 (27.0), -20 % (-10 %) | 1.50× / -25 pts | 25.0 (30.0) |"
    ) in table, table
    # With the episodes back within 1 cm after each event: the worst seed's (by fraction) and
    # the DOB's, in a column of their own.
    for spec, (pick, release) in {
        "dob": (99, 100),
        "models/reach-motor": (90, 100),
        "models/reach-motor-seed1": (89, 97),
        "models/reach-motor-seed2/": (95, 98),
    }.items():
        rep["transient"][spec].update(
            pick_recovered=pick, pick_episodes=100, release_recovered=release, release_episodes=100
        )
    m = recipes(rep)[0]
    assert m["pick_recovered_worst"] == [89, 100] and m["release_recovered_worst"] == [97, 100]
    assert m["release_recovered_dob"] == [100, 100]
    table = recipe_table(rep)
    assert "| pick / release back within 1 cm, worst seed (DOB) |" in table.splitlines()[0]
    assert ", -20 % (-10 %) | 89/100, 97/100 (99/100, 100/100) | 1.50× / -25 pts |" in table, table
    for spec in rep["transient"]:
        del rep["transient"][spec]["pick_recovered"], rep["transient"][spec]["release_recovered"]
    # A DOB at (nearly) zero error: the excess in mm, no multiple; sweep values where the DOB
    # is below the floor are left out of the worst multiple.
    rep["policies"][1]["steady_pos_err_mm_mean"] = 0.1
    sw["steady_pos_err_mm_mean"][1] = 0.1
    m = recipes(rep)[0]
    assert "vs_dob_err_mean" not in m and m["vs_dob_err_excess_worst"] == pytest.approx(5.9)
    assert m["sweep_err_vs_dob_worst"] == pytest.approx(1.0)  # 2.0 / 2.0 at the first value
    assert "| +4.90 mm (+5.90 mm) |" in recipe_table(rep)
    # A motor-level recipe is measured against the DOB run at the agent's rate in motor mode
    # (`dob:motor`) where the report has it, and the table says so; the others keep the DOB.
    rep["policies"].append(row("dob:motor", "motor", 1.0, 0.8, None))
    sweeps_ref = {"success_rate": [1.0, 1.0], "steady_pos_err_mm_mean": [1.0, 1.0]}
    rep["sweeps"]["payload_kg"]["dob:motor"] = sweeps_ref
    m, other = recipes(rep)
    assert m["reference"] == "dob:motor" and other["reference"] == "dob"
    assert (m["vs_dob_err_mean"], m["vs_dob_err_worst"]) == (pytest.approx(6.25), pytest.approx(7.5))
    assert m["sweep_err_vs_dob_worst"] == pytest.approx(6.0)
    assert "| 6.25× (7.50×) of `dob:motor` |" in recipe_table(rep)
