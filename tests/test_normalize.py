"""``baselines.normalize``: VecNormalize that leaves the chosen entries as the env scales them,
through training (a real env), saving and loading, and the learning curve's frozen copy."""

from __future__ import annotations

import numpy as np
import pytest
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
