"""Ray RLlib (run by make test in .venv-rllib, with the Gymnasium RLlib pins): the plain ids
in every EnvRunner, PPO training through baselines.rllib_train on a local Ray cluster with 2
EnvRunners, and EnvRunners stepping on a quadmanip-server."""

import json
import subprocess
import sys
from pathlib import Path

import gymnasium
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from server_process import Server  # noqa: E402

from baselines import rllib_train  # noqa: E402

SMALL = [
    "--env-runners",
    "2",
    "--envs-per-env-runner",
    "8",
    "--num-cpus",
    "3",
]


def test_rllib_pins_its_own_gymnasium():
    # The point of the second venv: the package is exercised under RLlib's pin.
    assert gymnasium.__version__ == "1.2.2"


def _hyperparams(tmp_path: Path) -> Path:
    p = tmp_path / "hp.toml"
    p.write_text(
        "[rllib_ppo.default]\n"
        "rollout_fragment_length = 32\nfcnet_hiddens = [32, 32]\nlr = 3e-4\n"
        "train_batch_size_per_learner = 512\nminibatch_size = 128\nnum_epochs = 2\n"
        "env = { episode_seconds = 2.0 }\n"
    )
    return p


def _train(*args: str) -> None:
    """The CLI in its own process (and Ray cluster), as a user runs it."""
    r = subprocess.run(
        [sys.executable, "-m", "baselines.rllib_train", *args, *SMALL],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]


def _progress(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "progress.jsonl").read_text().splitlines()]


def test_ppo_trains_with_two_env_runners_on_the_plain_id(tmp_path):
    out = tmp_path / "run"
    rc = rllib_train.main(
        [
            "--task",
            "quadmanip/Reach-v1",
            "--iterations",
            "3",
            "--out",
            str(out),
            "--hyperparams",
            str(_hyperparams(tmp_path)),
            *SMALL,
        ]
    )
    assert rc == 0
    rows = _progress(out)
    assert len(rows) == 3
    # Every iteration sampled at least its train batch, from both EnvRunners' native batches.
    assert all(r["sampled_env_steps"] >= 512 for r in rows)
    assert rows[-1]["env_steps"] >= 3 * 512
    # Episodes (2 s = 100 steps) ended within the run, so returns were recorded.
    assert rows[-1]["episode_return_mean"] is not None
    assert (out / "checkpoint").is_dir()


def test_env_runners_can_step_on_a_server(tmp_path):
    server = Server()
    try:
        out = tmp_path / "remote"
        _train(
            "--task", "Reach-v1", "--iterations", "1", "--out", str(out), "--server", server.address,
            "--hyperparams", str(_hyperparams(tmp_path)),
        )  # fmt: skip
        assert _progress(out)[0]["sampled_env_steps"] >= 512
    finally:
        server.terminate()


def test_bad_arguments_are_usage_errors(capsys):
    with pytest.raises(SystemExit) as e:
        rllib_train.main(["--task", "Fly-v0", "--out", "/tmp/x"])
    assert e.value.code == 2
    assert "--task" in capsys.readouterr().err
