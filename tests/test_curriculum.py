"""A recipe's ``curriculum``: the training env rebuilt at given step counts with the settings
merged in, the normalisation statistics and the model going on, a resumed run continuing in
the stage it stopped in, and bad stages named before any training."""

from __future__ import annotations

import json
import pickle
import shutil

import pytest
from cli_runner import cli

# 4 envs x 64 steps: a rollout of 256 env steps; the stage boundary at 512 falls on one.
RECIPE = """[ppo.default]
num_envs = 4
n_steps = 64
batch_size = 128
n_epochs = 1
learning_rate = "lin_3e-4"
normalize_passthrough = ["int_*"]
env = { randomization = { mass_scale = [0.8, 1.2], inertia_scale = [0.9, 1.1] }, observation = { error_integral = { scale = [0.03, 0.1], band = 0.02 } } }
curriculum = [{ at = 512, env = { randomization = { mass_scale = [1.0, 1.0] }, reward = { pos = 2.0 } } }]
"""


def train(tmp_path, out, *args):
    hp = tmp_path / "hp.toml"
    if not hp.exists():
        hp.write_text(RECIPE)
    return cli(
        "train",
        "--task",
        "Reach-v1",
        "--hyperparams",
        str(hp),
        "--checkpoint-every",
        "256",
        "--eval-every",
        "0",
        "--no-progress",
        "--out",
        str(out),
        *args,
    )


def test_a_curriculum_rebuilds_the_env_and_keeps_the_statistics(tmp_path):
    out = tmp_path / "run"
    r = train(tmp_path, out, "--timesteps", "1024")
    assert r.returncode == 0, r.stderr
    cfg = json.loads((out / "config.json").read_text())
    # The policy's configuration is the last stage's; every stage's is recorded.
    assert [c["at"] for c in cfg["curriculum"]] == [0, 512]
    first, last = (c["env_config"] for c in cfg["curriculum"])
    assert first["randomization"] == {"mass_scale": [0.8, 1.2], "inertia_scale": [0.9, 1.1]}
    # Merged in recursively: the stage's mass range, the first stage's inertia range kept.
    assert last["randomization"] == {"mass_scale": [1.0, 1.0], "inertia_scale": [0.9, 1.1]}
    assert cfg["env_config"] == last and last["reward"] == {"pos": 2.0}
    # What the env itself reported it ran on, stage by stage.
    stages = json.loads((out / "train_summary.json").read_text())["stages"]
    assert [(s["stage"], s["from_steps"], s["to_steps"]) for s in stages] == [(0, 0, 512), (1, 512, 1024)]
    ran = [s["env_config"] for s in stages]
    assert ran[0]["randomization"]["mass_scale"] == [0.8, 1.2] and ran[1]["randomization"]["mass_scale"] == [1.0, 1.0]
    assert ran[0]["randomization"]["inertia_scale"] == ran[1]["randomization"]["inertia_scale"] == [0.9, 1.1]
    assert ran[0]["reward"]["pos"] != 2.0 and ran[1]["reward"]["pos"] == 2.0
    # The statistics went on through the rebuild (as their own class, with the entries it
    # passes through): they count every step's observation, not the last stage's alone.
    with open(out / "vecnormalize.pkl", "rb") as f:
        norm = pickle.load(f)
    assert type(norm).__name__ == "PassthroughVecNormalize" and norm.passthrough
    assert 1024 <= norm.obs_rms.count < 1024 + 3 * 4 + 1

    # A run resumed from a checkpoint before the boundary trains the rest of the first stage
    # on its env, then the second.
    part = tmp_path / "part"
    (part / "checkpoints").mkdir(parents=True)
    shutil.copy(out / "config.json", part)
    for f in ("model_256_steps.zip", "model_vecnormalize_256_steps.pkl"):
        shutil.copy(out / "checkpoints" / f, part / "checkpoints")
    r = train(tmp_path, part, "--timesteps", "1024", "--resume")
    assert r.returncode == 0, r.stderr
    stages = json.loads((part / "train_summary.json").read_text())["stages"]
    assert [(s["stage"], s["from_steps"], s["to_steps"]) for s in stages] == [(0, 256, 512), (1, 512, 1024)]
    assert stages[0]["env_config"]["randomization"]["mass_scale"] == [0.8, 1.2]

    # Resumed past the boundary, it continues on the last stage's env.
    r = train(tmp_path, out, "--timesteps", "1536", "--resume")
    assert r.returncode == 0, r.stderr
    stages = json.loads((out / "train_summary.json").read_text())["stages"]
    assert [(s["stage"], s["from_steps"], s["to_steps"]) for s in stages] == [(1, 1024, 1536)]
    assert stages[0]["env_config"]["randomization"]["mass_scale"] == [1.0, 1.0]


@pytest.mark.parametrize(
    "curriculum,needle",
    [
        ("{ at = 512 }", "curriculum[0]: expected a table with the keys at, env; got ['at']"),
        ("{ at = 2048, env = {} }", "curriculum[0]: `at` must be an integer step count after the previous"),
        ("{ at = 512, env = {} }, { at = 256, env = {} }", "curriculum[1]: `at` must be an integer step count"),
        ("{ at = 512, env = 3 }", "curriculum[0]: `env` must be a table"),
        ('{ at = 512, env = { seed_stream = "eval" } }', "curriculum[0]: seed_stream"),
        ("{ at = 512, env = { reach = { pos_tolx = 1 } } }", "curriculum[0] (at 512): "),
        (
            "{ at = 512, env = { observation = { privileged = true } } }",
            "curriculum[0] (at 512): the env's observations or actions differ from the first stage's",
        ),
    ],
)
def test_a_bad_stage_is_named_before_training(tmp_path, curriculum, needle):
    (tmp_path / "hp.toml").write_text(f"[ppo.default]\nnum_envs = 4\nn_steps = 64\ncurriculum = [{curriculum}]\n")
    r = train(tmp_path, tmp_path / "x", "--timesteps", "1024")
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not (tmp_path / "x").exists()  # nothing written
