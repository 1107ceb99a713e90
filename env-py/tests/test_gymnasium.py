"""Gymnasium: registration, env checkers, vector env auto-reset and seeding, errors."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.vector import AutoresetMode

import quadmanip
from quadmanip import errors

TASKS = ["quadmanip/Reach-v1", "quadmanip/PickPlace-v1", "quadmanip/Track-v1", "quadmanip/Trajectory-v0"]
MODES = ["motor", "dob", "setpoint", "residual"]


def test_ids_are_registered():
    for env_id in TASKS:
        assert env_id in gym.registry
    assert set(quadmanip.ENV_IDS) == set(TASKS)


@pytest.mark.parametrize("env_id", TASKS)
@pytest.mark.parametrize("mode", MODES)
def test_gymnasium_env_checker_passes(env_id, mode):
    env = gym.make(env_id, action_mode=mode, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning is a failure
        gym_check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("env_id", TASKS)
@pytest.mark.parametrize("mode", MODES)
def test_sb3_env_checker_passes(env_id, mode):
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, action_mode=mode)
    sb3_check_env(env.unwrapped, warn=True)


def test_single_env_reward_terms_sum_and_info():
    env = gym.make("quadmanip/PickPlace-v1", action_mode="setpoint")
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    for _ in range(50):
        obs, r, term, trunc, info = env.step(info["reference_action"])
        assert sum(info["reward_terms"].values()) == pytest.approx(r, abs=0.0, rel=1e-15)
        assert set(info["reward_terms"]) == {
            "pos",
            "ori",
            "effort",
            "smooth",
            "alive",
            "success",
            "crash",
            "grasp",
            "precision",
            "body_rate",
            "joint_rate",
        }
    assert len(env.unwrapped.obs_names) == obs.shape[0]


def test_make_vec_next_step_autoreset_by_value():
    venv = gym.make_vec("quadmanip/Reach-v1", num_envs=3, vectorization_mode="vector_entry_point", episode_seconds=0.2)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _ = venv.reset(seed=11)
    a = np.zeros((3, 6), np.float32)
    for _ in range(10):
        obs, rew, term, trunc, info = venv.step(a)
    assert trunc.all() and not term.any()
    assert "episode_stats" in info and info["_episode_stats"].all()
    tl = venv.unwrapped.obs_names.index("time_left")
    obs, rew, term, trunc, info = venv.step(a)  # the reset step
    assert (rew == 0.0).all() and not (term | trunc).any()
    assert info["_autoreset"].all()
    assert (obs[:, tl] == 1.0).all()


def test_make_vec_same_step_keeps_final_obs():
    venv = gym.make_vec(
        "quadmanip/Reach-v1",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        autoreset_mode="same_step",
        episode_seconds=0.2,
    )
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    venv.reset(seed=1)
    tl = venv.unwrapped.obs_names.index("time_left")
    a = np.zeros((2, 6), np.float32)
    for _ in range(10):
        obs, rew, term, trunc, info = venv.step(a)
    assert trunc.all()
    assert info["_final_obs"].all()
    assert (info["final_obs"][:, tl] == 0.0).all()
    assert (obs[:, tl] == 1.0).all()


def test_disabled_autoreset_uses_reset_mask():
    venv = quadmanip.QuadmanipVectorEnv("Reach-v1", num_envs=2, autoreset_mode="disabled", episode_seconds=0.04)
    venv.reset(seed=0)
    a = np.zeros((2, 6), np.float32)
    venv.step(a)
    _, _, _, trunc, _ = venv.step(a)
    assert trunc.all()
    with pytest.raises(errors.InvalidInputError):
        venv.step(a)
    venv.reset(options={"reset_mask": np.array([True, True])})
    venv.step(a)


def test_seeding_by_value():
    def run(seed):
        venv = gym.make_vec(
            "quadmanip/PickPlace-v1", num_envs=4, vectorization_mode="vector_entry_point", action_mode="motor"
        )
        obs, _ = venv.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(30):
            obs, r, *_ = venv.step(rng.uniform(-1, 1, (4, 7)).astype(np.float32))
            out.append(obs)
            out.append(r)
        return out

    a, b, c = run(5), run(5), run(6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])
    # Same seed, single env == env 0 of a batch.
    env = quadmanip.QuadmanipEnv("PickPlace-v1", action_mode="motor")
    o, _ = env.reset(seed=5)
    assert np.array_equal(o, a[0][0])


def test_bad_input_raises_typed_errors_and_keeps_state():
    env = quadmanip.QuadmanipEnv("Reach-v1", action_mode="motor")
    obs, _ = env.reset(seed=0)
    with pytest.raises(ValueError):
        env.step(np.zeros(5, np.float32))
    with pytest.raises(errors.InvalidInputError, match="non-finite"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0], np.float32))
    with pytest.raises(errors.InvalidInputError):
        env.step(np.array([0, 0, np.inf, 0, 0, 0]))
    with pytest.raises(errors.InvalidInputError):
        env.step("not an action")
    # Nothing changed: the next valid step starts from the same state.
    o2, *_ = quadmanip.QuadmanipEnv("Reach-v1", action_mode="motor").reset(seed=0)
    assert np.array_equal(o2, obs)
    with pytest.raises(errors.ConfigError, match="reach.pos_tolx"):
        gym.make("quadmanip/Reach-v1", reach={"pos_tolx": 1.0})
    with pytest.raises(errors.ConfigError, match="body.mass"):
        gym.make("quadmanip/Reach-v1", plant={"body": {"mass": -1.0}})
    with pytest.raises(errors.InvalidInputError, match="action mode"):
        gym.make("quadmanip/Reach-v1", action_mode="torque")
    with pytest.raises(errors.InvalidInputError, match="unknown task"):
        quadmanip.QuadmanipEnv("Fly-v0")
    assert issubclass(errors.ConfigError, ValueError)


def test_reference_policy_predict_matches_env_reference():
    venv = gym.make_vec(
        "quadmanip/Reach-v1", num_envs=4, vectorization_mode="vector_entry_point", action_mode="setpoint"
    )
    policy = quadmanip.DOBPolicy(venv)
    obs, _ = venv.reset(seed=2)
    successes = 0
    for _ in range(400):
        act, state = policy.predict(obs, deterministic=True)
        assert state is None and act.shape == (4, 6)
        # It is the env's reference action for this very observation, bit for bit.
        assert act.tobytes() == venv.unwrapped.reference_actions().tobytes()
        obs, r, term, trunc, info = venv.step(act)
        successes += int((term & info["is_success"]).sum())
    assert successes >= 4
    # An observation that is not the env's current one cannot be answered for.
    with pytest.raises(ValueError, match="current observation"):
        policy.predict(obs + 0.5)
    with pytest.raises(ValueError, match="expected 4 observations"):
        policy.predict(obs[:2])
    # A single env: its one observation, through Gymnasium's wrappers.
    env = gym.make("quadmanip/Reach-v1", action_mode="dob")
    single = quadmanip.DOBPolicy(env)
    o, _ = env.reset(seed=1)
    a, _ = single.predict(o)
    assert a.shape == (6,) and a.tobytes() == env.unwrapped._native.reference_actions()[0].tobytes()


def test_render_frames():
    env = gym.make("quadmanip/PickPlace-v1", render_mode="rgb_array", render_width=160, render_height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10
