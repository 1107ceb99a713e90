"""``baselines.normalize``: VecNormalize that leaves the chosen entries as the env scales them,
through training (a real env), saving and loading, and the learning curve's frozen copy."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from cli_runner import cli
from stable_baselines3.common.vec_env import VecNormalize

from baselines.normalize import PassthroughVecNormalize, passthrough_index
from baselines.policies import Policy
from quadmanip.sb3 import make_vec_env

CFG = {"observation": {"error_integral": {"scale": [0.001, 0.003], "band": 0.5}}}


def _env(n: int = 4):
    return make_vec_env("Reach-v1", num_envs=n, action_mode="dob", seed=3, **CFG)


def test_passthrough_entries_stay_raw_and_the_others_are_normalised(tmp_path):
    venv = _env()
    names = list(venv.unwrapped._spec["obs_names"])
    raw = passthrough_index(names, ["int_*"])
    assert [names[k] for k in raw] == [
        "int_dX_goal_q",
        "int_dY_goal_q",
        "int_dZ_goal_q",
        "int_dpsi_goal_q",
        "int_dtheta1_goal_q",
        "int_dtheta2_goal_q",
    ]
    vn = PassthroughVecNormalize(venv, norm_obs=True, norm_reward=False)
    vn.passthrough = raw
    vn.reset()
    rest = [k for k in range(len(names)) if k not in raw]
    for _ in range(60):
        obs, *_ = vn.step(venv.unwrapped.reference_actions())
        orig = vn.get_original_obs()
        np.testing.assert_array_equal(obs[:, raw], orig[:, raw])
    # The integral moved (the band is wide): the test passed real values through.
    assert np.abs(orig[:, raw]).max() > 0.1
    assert not np.allclose(obs[:, rest], orig[:, rest])
    # Saved and loaded, it is the same class with the same entries and statistics.
    path = tmp_path / "vn.pkl"
    vn.save(str(path))
    back = VecNormalize.load(str(path), _env())
    assert isinstance(back, PassthroughVecNormalize) and back.passthrough == raw
    np.testing.assert_array_equal(back.normalize_obs(orig), vn.normalize_obs(orig))
    np.testing.assert_array_equal(back.unnormalize_obs(obs)[:, raw], obs[:, raw])
    # The learning curve's frozen copy of a live run keeps the class and the entries.
    live = Policy.live("Reach-v1", "dob", CFG, None, vn, "training")
    frozen = live.make_env(2, 0)
    assert type(frozen) is PassthroughVecNormalize and frozen.passthrough == raw
    for v in (vn, back, frozen):
        v.close()


def test_patterns_that_match_nothing_are_named():
    with pytest.raises(ValueError, match="'fine_\\*' matches no observation entry"):
        passthrough_index(["X", "int_dX_goal_q"], ["int_*", "fine_*"])
    with pytest.raises(ValueError, match="must be a list of name patterns"):
        passthrough_index(["X"], "int_*")


def test_a_run_with_passthrough_entries_saves_them_and_evaluates(tmp_path):
    hp = tmp_path / "hp.toml"
    hp.write_text(
        "[ppo.default]\nnum_envs = 2\nn_steps = 64\nbatch_size = 64\nn_epochs = 1\n"
        'normalize_passthrough = ["int_*"]\n'
        "env = { observation = { error_integral = { scale = [0.01, 0.03] } } }\n"
    )
    out = tmp_path / "run"
    r = cli(
        "train",
        "--action-mode",
        "dob",
        "--hyperparams",
        str(hp),
        "--timesteps",
        "256",
        "--eval-every",
        "0",
        "--no-progress",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "config.json").read_text())["normalize_passthrough"] == ["int_*"]
    with open(out / "vecnormalize.pkl", "rb") as f:
        vn = pickle.load(f)
    assert type(vn) is PassthroughVecNormalize and len(vn.passthrough) == 6
    r = cli("evaluate", "--policy", str(out), "--episodes", "2", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["results"][0]["episodes"] == 2
