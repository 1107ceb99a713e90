"""The baselines CLIs end to end: argument errors, a short training run (in-process, resumed,
and over a real gRPC server), evaluation of what it wrote, and the paper reproduction."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from cli_runner import ROOT, cli


@pytest.mark.parametrize(
    "module,args,needle",
    [
        ("train", ["--task", "Hover-v9", "--out", "{tmp}/x"], "--task: unknown task 'Hover-v9'"),
        ("train", ["--algo", "dqn", "--out", "{tmp}/x"], "--algo: unknown algorithm 'dqn'"),
        ("train", ["--action-mode", "torque", "--out", "{tmp}/x"], "--action-mode: unknown action mode 'torque'"),
        ("train", ["--resume", "--out", "{tmp}/empty"], "--resume: no model.zip or checkpoint"),
        ("train", ["--hyperparams", "{tmp}/none.toml", "--out", "{tmp}/x"], "--hyperparams: no such file"),
        ("train", ["--set", "[1]", "--out", "{tmp}/x"], "--set: must be a JSON object"),
        ("train", ["--num-envs", "0", "--out", "{tmp}/x"], "--num-envs: must be >= 1"),
        ("train", ["--update-threads", "0", "--out", "{tmp}/x"], "--update-threads: must be an integer >= 1"),
        ("train", ["--hyperparams", "{tmp}/ut.toml", "--out", "{tmp}/x"], "--hyperparams: update_threads: must be"),
        ("train", ["--set", '{"reach": {"pos_tolx": 1}}', "--out", "{tmp}/x"], "reach.pos_tolx"),
        ("train", ["--remote", "127.0.0.1:1", "--out", "{tmp}/x"], "--remote 127.0.0.1:1"),
        (
            "train",
            ["--hyperparams", "{tmp}/pt.toml", "--timesteps", "64", "--out", "{tmp}/x"],
            "normalize_passthrough: 'int_*' matches no observation entry",
        ),
        ("evaluate", ["--task", "quadmanip/Nope-v0"], "--task: unknown task 'quadmanip/Nope-v0'"),
        (
            "evaluate",
            ["--policy", "{tmp}/missing/model.zip"],
            "is neither dob, dob:MODE, fmrlc nor an existing model.zip",
        ),
        ("evaluate", ["--policy", "dob:fly"], "--policy: unknown action mode 'fly' in 'dob:fly'"),
        ("evaluate", ["--policy", "fmrlc:dob"], "FMRLC tracks set points"),
        ("evaluate", ["--episodes", "0"], "--episodes: must be in 1..=10000"),
        ("paper", ["--out", "{tmp}/p", "--seed", "-1"], "--seed: must be >= 0"),
    ],
)
def test_argument_errors_are_named(tmp_path, module, args, needle):
    # Without `observation.error_integral` there are no `int_*` entries to pass through.
    (tmp_path / "pt.toml").write_text('[ppo.default]\nnormalize_passthrough = ["int_*"]\n')
    (tmp_path / "ut.toml").write_text('[ppo.default]\nupdate_threads = "two"\n')
    r = cli(module, *[a.replace("{tmp}", str(tmp_path)) for a in args])
    assert r.returncode == 2, r.stderr
    assert needle in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_a_corrupt_model_is_a_clear_error(tmp_path):
    run = tmp_path / "bad"
    run.mkdir()
    (run / "model.zip").write_bytes(b"not a zip")
    (run / "config.json").write_text(json.dumps({"task": "Reach-v1", "action_mode": "dob", "algo": "ppo"}))
    r = cli("evaluate", "--policy", str(run), "--episodes", "2")
    assert r.returncode == 2 and "cannot load" in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = cli("evaluate", "--policy", str(run), "--task", "PickPlace-v1", "--episodes", "2")
    assert r.returncode == 2 and "was trained on 'Reach-v1'" in r.stderr, r.stderr


def small_hyperparams(tmp_path: Path) -> Path:
    """The shipped Reach-v1 recipes (``--variant imitation``: DAgger warm start, shaping, PPO
    with the teacher term) at a size for tests."""
    f = tmp_path / "hp.toml"
    f.write_text(
        (ROOT / "baselines" / "hyperparams.toml")
        .read_text()
        .replace("steps_per_round = 100_000", "steps_per_round = 512")
        .replace("rounds = 8", "rounds = 2")
        .replace("epochs = 20", "epochs = 2")
        .replace("n_steps = 256", "n_steps = 128")
        .replace("batch_size = 1024", "batch_size = 256")
        .replace("critic_warmup = 200_000", "critic_warmup = 512")
    )
    return f


def test_a_warm_start_alone_still_gets_its_learning_curve_point(tmp_path):
    """The shipped PickPlace-v1 residual recipe at test size: a DAgger clone of the env's load
    feed-forward teacher (``actions.residual_reference_load``) with ``timesteps`` below the
    warm start's steps, so no PPO update runs; the learning curve still measures the cloned
    policy once, at the end."""
    out = tmp_path / "run"
    r = cli(
        "train",
        "--task",
        "PickPlace-v1",
        "--action-mode",
        "residual",
        "--num-envs",
        "4",
        "--no-progress",
        "--hyperparams",
        str(small_hyperparams(tmp_path)),
        "--timesteps",
        "256",
        "--eval-every",
        "100000",
        "--eval-episodes",
        "2",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["env_config"]["actions"]["residual_reference_load"] > 0 and cfg["bc"]["rounds"] == 2
    summary = json.loads((out / "train_summary.json").read_text())
    assert summary["behaviour_cloning"]["steps"] == 1024
    rows = (out / "learning_curve.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[1].startswith(str(summary["num_timesteps"])), rows
    assert (out / "learning_curve.png").is_file()


def test_train_resume_and_evaluate_in_process(tmp_path):
    out = tmp_path / "run"
    hp = small_hyperparams(tmp_path)
    common = [
        "--task",
        "quadmanip/Reach-v1",
        "--variant",
        "imitation",
        "--num-envs",
        "4",
        "--checkpoint-every",
        "512",
        "--no-progress",
        "--hyperparams",
        str(hp),
        "--out",
        str(out),
    ]
    r = cli("train", *common, "--timesteps", "2048")
    assert r.returncode == 0, r.stderr
    for f in ("model.zip", "vecnormalize.pkl", "config.json", "train_summary.json"):
        assert (out / f).is_file(), f
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    assert list((out / "tb").iterdir())
    # No `normalize_passthrough`: the statistics are SB3's own class, which any SB3 loads.
    import pickle

    from stable_baselines3.common.vec_env import VecNormalize

    with open(out / "vecnormalize.pkl", "rb") as f:
        assert type(pickle.load(f)) is VecNormalize
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["task"] == "Reach-v1" and cfg["action_mode"] == "dob" and cfg["hyperparams"]["n_steps"] == 128
    assert cfg["env_config"]["actions"]["acc_scale"][0] == 1.5 and cfg["bc"]["rounds"] == 2
    assert cfg["kickstart"]["coef"] > 0  # PPO with the teacher term
    summary = json.loads((out / "train_summary.json").read_text())
    # The warm start's 2 x 512 steps count, and PPO continues from them.
    assert summary["behaviour_cloning"]["steps"] == 1024 and "behaviour cloning: round 2/2" in r.stdout
    first = summary["num_timesteps"]
    assert first >= 2048
    # A second run into the same directory refuses, a resumed one continues.
    r = cli("train", *common, "--timesteps", "4096")
    assert r.returncode == 2 and "--resume" in r.stderr
    r = cli("train", *common, "--timesteps", "4096", "--resume")
    assert r.returncode == 0, r.stderr
    assert f"resuming from {out / 'model.zip'} at {first} steps" in r.stdout
    assert json.loads((out / "train_summary.json").read_text())["num_timesteps"] >= 4096
    # Resumed from a model file, even with a hyperparameter file without the teacher term,
    # the run goes on as the KickstartPPO it was.
    plain = tmp_path / "plain.toml"
    plain.write_text(hp.read_text().replace("kickstart = {", "# kickstart = {"))
    r = cli("train", *common[:-4], "--hyperparams", str(plain), "--out", str(out), "--timesteps", "6144", "--resume")
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "config.json").read_text())["kickstart"] == cfg["kickstart"]

    ev = tmp_path / "eval"
    r = cli(
        "evaluate",
        "--policy",
        str(out),
        "--policy",
        "dob",
        "--policy",
        "fmrlc",
        "--episodes",
        "3",
        "--json",
        "--out",
        str(ev),
    )
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)["results"]
    assert [x["spec"] for x in res] == [str(out), "dob", "fmrlc"]
    assert res[1]["success_rate"] == 1.0 and res[2]["success_rate"] == 1.0
    assert all(x["episodes"] == 3 for x in res)
    assert (ev / "episodes.csv").read_text().count("\n") == 1 + 9
    assert (ev / "evaluation.png").stat().st_size > 10_000


def test_the_learning_curve_is_the_benchmarks_measure_on_held_out_episodes(tmp_path):
    out = tmp_path / "run"
    hp = tmp_path / "plain.toml"
    hp.write_text("[ppo.default]\nn_steps = 128\nbatch_size = 256\nn_epochs = 1\n")
    args = ["--num-envs", "4", "--no-progress", "--hyperparams", str(hp), "--out", str(out)]
    r = cli("train", *args, "--timesteps", "2048", "--eval-every", "1024", "--eval-episodes", "4", "--keep-best")
    assert r.returncode == 0, r.stderr
    lines = (out / "learning_curve.csv").read_text().splitlines()
    header = lines[0].split(",")
    rows = [dict(zip(header, line.split(","), strict=True)) for line in lines[1:]]
    # A point every 1024 steps (PPO collects 512 per rollout here), the last at the end.
    assert [int(x["env_steps"]) for x in rows] == [1024, 2048]
    assert all(0.0 <= float(x["success_rate"]) <= 1.0 for x in rows)
    assert float(rows[0]["wall_s"]) < float(rows[1]["wall_s"])
    assert (out / "learning_curve.png").stat().st_size > 10_000
    # The last point is what baselines.evaluate measures of the saved model on the same
    # held-out episodes (--eval-seed default 1), to the digit.
    r = cli("evaluate", "--policy", str(out), "--episodes", "4", "--seed", "1", "--json")
    assert r.returncode == 0, r.stderr
    ev = json.loads(r.stdout)["results"][0]
    assert float(rows[-1]["success_rate"]) == ev["success_rate"]
    assert f"{ev['steady_pos_err_mm_mean']:.6g}" == rows[-1]["steady_pos_err_mm_mean"]
    # --keep-best: best/ holds the policy of the curve's best point (success, then error),
    # which is what baselines.evaluate measures of it.
    from baselines.curve import rank

    best = json.loads((out / "best" / "best.json").read_text())
    assert best["env_steps"] == int(max(rows, key=rank)["env_steps"])
    r = cli("evaluate", "--policy", str(out / "best"), "--episodes", "4", "--seed", "1", "--json")
    assert r.returncode == 0, r.stderr
    ev = json.loads(r.stdout)["results"][0]
    assert (ev["success_rate"], ev["steady_pos_err_mm_mean"]) == (best["success_rate"], best["steady_pos_err_mm_mean"])
    assert json.loads((out / "best" / "train_summary.json").read_text())["selected"] == best
    # A resumed run continues the curve; --eval-every 0 writes none.
    r = cli("train", *args, "--timesteps", "3072", "--eval-every", "1024", "--eval-episodes", "4", "--resume")
    assert r.returncode == 0, r.stderr
    steps = [int(line.split(",")[0]) for line in (out / "learning_curve.csv").read_text().splitlines()[1:]]
    assert steps == [1024, 2048, 3072]
    # A stopped run (its curve and best point, no final model) refuses a fresh run too, which
    # would append to the old curve and rank its points against the old run's best.
    (out / "model.zip").unlink()
    r = cli("train", *args, "--timesteps", "1024", "--eval-every", "1024", "--eval-episodes", "4")
    assert r.returncode == 2 and "holds a stopped run's checkpoints or learning curve" in r.stderr, r.stderr
    assert len((out / "learning_curve.csv").read_text().splitlines()) == 4
    other = tmp_path / "none"
    r = cli("train", *args[:-1], str(other), "--timesteps", "512", "--eval-every", "0")
    assert r.returncode == 0, r.stderr
    assert not (other / "learning_curve.csv").exists()
    r = cli("train", *args[:-1], str(tmp_path / "x"), "--eval-every", "-1")
    assert r.returncode == 2 and "--eval-every: must be >= 0" in r.stderr
    r = cli("train", *args[:-1], str(tmp_path / "x"), "--eval-every", "0", "--keep-best")
    assert r.returncode == 2 and "--keep-best: needs the learning curve" in r.stderr


def test_updates_run_on_their_own_thread_count_and_reproduce_bit_for_bit(tmp_path, monkeypatch):
    import hashlib
    import zipfile

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.policies import ActorCriticPolicy

    from baselines import train

    seen: dict[str, set[int]] = {"update": set(), "rollout": set()}
    ppo_train, forward = PPO.train, ActorCriticPolicy.forward

    def counting_train(self, *a, **k):
        seen["update"].add(torch.get_num_threads())
        return ppo_train(self, *a, **k)

    def counting_forward(self, *a, **k):
        seen["rollout"].add(torch.get_num_threads())
        return forward(self, *a, **k)

    monkeypatch.setattr(PPO, "train", counting_train)
    monkeypatch.setattr(ActorCriticPolicy, "forward", counting_forward)
    hp = tmp_path / "plain.toml"
    hp.write_text("[ppo.default]\nn_steps = 128\nbatch_size = 256\nn_epochs = 2\nupdate_threads = 2\n")

    def run(name: str) -> str:
        out = tmp_path / name
        args = ["--num-envs", "4", "--timesteps", "1024", "--eval-every", "0", "--no-progress"]
        assert train.main([*args, "--hyperparams", str(hp), "--out", str(out)]) == 0
        with zipfile.ZipFile(out / "model.zip") as z:
            return hashlib.sha256(z.read("policy.pth") + z.read("policy.optimizer.pth")).hexdigest()

    try:
        first = run("a")
        assert seen == {"update": {2}, "rollout": {1}}
        assert torch.get_num_threads() == 1  # --torch-threads again after training
        cfg = json.loads((tmp_path / "a" / "config.json").read_text())
        assert (cfg["torch_threads"], cfg["update_threads"]) == (1, 2)
        assert cfg["versions"]["torch"] == torch.__version__ and cfg["versions"]["cpu"] not in ("", "?")
        assert run("b") == first
    finally:
        torch.set_num_threads(1)


def test_training_over_grpc(tmp_path, server):
    out = tmp_path / "remote"
    r = cli(
        "train",
        "--remote",
        server.address,
        "--task",
        "Reach-v1",
        "--num-envs",
        "4",
        "--timesteps",
        "2048",
        "--no-progress",
        "--hyperparams",
        str(small_hyperparams(tmp_path)),
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "config.json").read_text())["remote"] == server.address
    assert json.loads((out / "train_summary.json").read_text())["num_timesteps"] >= 2048


def test_paper_reproduction_shows_dob_tracking_and_fmrlc_chattering(tmp_path):
    r = cli("paper", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    for f in ("fig4_joint_space.png", "fig5_task_space.png", "fig6_efforts.png", "table.md"):
        assert (tmp_path / f).stat().st_size > 1000, f
    t = json.loads((tmp_path / "table.json").read_text())
    dob, fm = t["controllers"]["dob"], t["controllers"]["fmrlc"]
    for c in (dob, fm):
        assert c["diverged"] is None
        assert c["events"]["pick"]["recovery_time_s"] is not None
        assert c["events"]["release"]["recovery_time_s"] is not None
        assert all(s["final_pos_err_mm"] < 10.0 for s in c["segments"])
    # FMRLC's joint torques chatter more than the DOB's (the paper's Fig. 6 finding).
    assert fm["chattering_tv_per_s"]["tau1"] > 2 * dob["chattering_tv_per_s"]["tau1"]
    assert t["track_env"]["dob"]["success"] == 1.0


def test_hyperparameter_tables_merge_default_task_and_mode(tmp_path):
    from baselines.common import UsageError, load_hyperparams

    f = tmp_path / "hp.toml"
    f.write_text(
        "[ppo.default]\nn_steps = 64\ngamma = 0.9\nenv = { reward = { ori = 1.0 } }\n"
        '[ppo."Reach-v1"]\ngamma = 0.95\nshaping = { weight = 2.0 }\n'
        '[ppo."Reach-v1".motor]\nn_steps = 128\n'
        '[ppo."Reach-v1".motor.variants.fast]\nn_steps = 32\nbc = { rounds = 1 }\n'
    )
    dob = load_hyperparams("ppo", "Reach-v1", "dob", f)
    motor = load_hyperparams("ppo", "Reach-v1", "motor", f)
    assert dob == {"n_steps": 64, "gamma": 0.95, "env": {"reward": {"ori": 1.0}}, "shaping": {"weight": 2.0}}
    assert motor["n_steps"] == 128 and motor["gamma"] == 0.95 and "variants" not in motor
    fast = load_hyperparams("ppo", "Reach-v1", "motor", f, variant="fast")
    assert fast == {**motor, "n_steps": 32, "bc": {"rounds": 1}}
    with pytest.raises(UsageError, match="--variant: no recipe 'slow' for ppo on Reach-v1 in motor mode .known: fast"):
        load_hyperparams("ppo", "Reach-v1", "motor", f, variant="slow")
    assert load_hyperparams("ppo", "Track-v1", "dob", f)["gamma"] == 0.9
    f.write_text("[ppo.default\n")
    with pytest.raises(UsageError, match="not valid TOML"):
        load_hyperparams("ppo", "Reach-v1", "dob", f)
    # The shipped file parses for every algorithm, task and mode.
    for algo in ("ppo", "sac"):
        for task in ("Reach-v1", "PickPlace-v1", "Track-v1"):
            for mode in ("motor", "dob", "setpoint", "residual"):
                assert load_hyperparams(algo, task, mode)


@pytest.mark.parametrize(
    "table,needle",
    [
        ("[ppo.default]\nkickstart = { coeff = 1.0 }\n", "bad `kickstart` table"),
        ("[ppo.default]\nkickstart = { coef = -1.0 }\n", "kickstart_coef and kickstart_final must be finite and >= 0"),
        ("[ppo.default]\nkickstart = { coef = 1.0, anneal = 2.0 }\n", "kickstart_anneal must be in (0, 1]"),
        ("[sac.default]\nkickstart = { coef = 1.0 }\n", "implemented for ppo only"),
        ('[ppo.default]\ncritic_only = ["priv_*"]\n', "critic_only: 'priv_*' matches no observation entry"),
        (
            '[sac.default]\ncritic_only = ["priv_*"]\nenv = { observation = { privileged = true } }\n',
            "`critic_only` (an asymmetric actor-critic) is implemented for ppo only",
        ),
    ],
)
def test_a_bad_kickstart_or_critic_table_is_named(tmp_path, table, needle):
    f = tmp_path / "hp.toml"
    f.write_text(table)
    algo = "sac" if table.startswith("[sac") else "ppo"
    r = cli(
        "train",
        "--algo",
        algo,
        "--hyperparams",
        str(f),
        "--timesteps",
        "64",
        "--no-progress",
        "--out",
        str(tmp_path / "x"),
    )
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_linear_schedules_decay_to_zero_and_bad_ones_are_named():
    from baselines.common import UsageError
    from baselines.train import schedule

    lr = schedule("learning_rate", "lin_3e-4")
    assert [lr(p) for p in (1.0, 0.5, 0.0)] == [3e-4, 1.5e-4, 0.0]  # SB3's progress remaining
    assert schedule("clip_range", 0.2) == 0.2
    for bad in ("lin_x", "3e-4", "lin_-1", "lin_nan"):
        with pytest.raises(UsageError, match=f"`clip_range`: expected a number or 'lin_X' with X > 0, got '{bad}'"):
            schedule("clip_range", bad)


def test_the_recorded_cpu_names_its_family_model_and_stepping(tmp_path):
    """A VM's model name alone ("AMD EPYC") does not tell CPU generations apart: runs and
    bench JSONs record the first processor's family, model and stepping with it."""
    import platform

    from baselines.common import cpu_model

    info = tmp_path / "cpuinfo"
    block = "processor\t: {n}\nvendor_id\t: AuthenticAMD\ncpu family\t: {f}\nmodel\t\t: 2\nmodel name\t: AMD EPYC\nstepping\t: 1\n"
    info.write_text(block.format(n=0, f=26) + "\n" + block.format(n=1, f=25))
    assert cpu_model(info) == "AMD EPYC (family 26, model 2, stepping 1)"
    info.write_text("processor\t: 0\nmodel name\t: Some CPU\n")
    assert cpu_model(info) == "Some CPU"
    info.write_text("processor\t: 0\nBogoMIPS\t: 50.00\n")  # no model name (some ARM kernels)
    assert cpu_model(info) == (platform.processor() or "?")
