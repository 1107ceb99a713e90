"""The boundary contract, tried as a new user would: wrong shapes, bad integers, a task that
contradicts its id, stepping before reset, and what an env tells about itself."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import quadmanip
from quadmanip import errors
from quadmanip.sb3 import make_vec_env


def test_a_transposed_action_array_is_an_error_not_a_scramble():
    venv = gym.make_vec("quadmanip/Reach-v1", num_envs=4, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    with pytest.raises(errors.InvalidInputError, match=r"expected shape \(4, 6\), got \(6, 4\)"):
        venv.step(np.zeros((6, 4), np.float32))
    with pytest.raises(errors.InvalidInputError, match="expected shape"):
        venv.step(np.zeros(24, np.float32))
    sb3 = make_vec_env("Reach-v1", num_envs=4)
    sb3.reset()
    with pytest.raises(errors.InvalidInputError, match=r"got \(6, 4\)"):
        sb3.step(np.zeros((6, 4), np.float32))
    env = quadmanip.QuadmanipEnv("Reach-v1")
    env.reset(seed=0)
    with pytest.raises(errors.InvalidInputError, match=r"expected shape \(6,\), got \(1, 6\)"):
        env.step(np.zeros((1, 6), np.float32))
    with pytest.raises(errors.InvalidInputError, match="not numeric"):
        env.step(["a"] * 6)


@pytest.mark.parametrize(
    "kwargs,needle",
    [
        ({"num_envs": -1}, "`num_envs`: must be in 1..=1048576, got -1"),
        ({"num_envs": 2.5}, "`num_envs`: must be an integer, got 2.5"),
        ({"num_envs": True}, "`num_envs`: must be an integer"),
        ({"num_envs": 2**21}, "`num_envs`: must be in 1..="),
        ({"threads": -1}, "`threads`: must be in 1..=1024, got -1"),
        ({"seed": -1}, "`seed`: must be in 0..="),
        ({"seed": 2**64}, "`seed`: must be in 0..="),
        ({"render_width": 0}, "`render_width`: must be in 1..=4096, got 0"),
    ],
)
def test_bad_constructor_numbers_are_config_errors(kwargs, needle):
    for make in (
        lambda: quadmanip.QuadmanipVectorEnv("Reach-v1", **{"num_envs": 2, **kwargs}),
        lambda: make_vec_env("Reach-v1", **{"num_envs": 2, **kwargs}),
    ):
        with pytest.raises(errors.ConfigError, match=needle.replace("(", r"\(").replace(")", r"\)")):
            make()
    if set(kwargs) <= {"render_width"}:
        with pytest.raises(errors.ConfigError, match="render_width"):
            gym.make("quadmanip/Reach-v1", **kwargs)


@pytest.mark.parametrize("seed", [-1, 2**64, 1.5, "3"])
def test_bad_reset_seeds_are_input_errors(seed):
    venv = quadmanip.QuadmanipVectorEnv("Reach-v1", num_envs=2)
    with pytest.raises(errors.InvalidInputError, match="`seed`"):
        venv.reset(seed=seed)
    env = quadmanip.QuadmanipEnv("Reach-v1")
    with pytest.raises(errors.InvalidInputError, match="`seed`"):
        env.reset(seed=seed)
    # The largest seed is fine.
    env.reset(seed=2**64 - 1)


def test_an_id_builds_its_own_task_only():
    with pytest.raises(errors.ConfigError, match="quadmanip/Reach-v1 is Reach-v1, not 'Track-v1'"):
        gym.make("quadmanip/Reach-v1", task="Track-v1")
    with pytest.raises(errors.ConfigError, match="`task`"):
        gym.make_vec("quadmanip/Reach-v1", num_envs=2, vectorization_mode="vector_entry_point", task="Track-v1")
    assert gym.make("quadmanip/Track-v1", task="Track-v1").unwrapped.task == "Track-v1"


def test_stepping_before_reset_is_reset_needed():
    env = quadmanip.QuadmanipEnv("Reach-v1")
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(6, np.float32))
    venv = quadmanip.QuadmanipVectorEnv("Reach-v1", num_envs=2)
    with pytest.raises(ResetNeeded):
        venv.step(np.zeros((2, 6), np.float32))
    with pytest.raises(ResetNeeded):  # and through gym.make's wrappers
        gym.make("quadmanip/Reach-v1").step(np.zeros(6, np.float32))


def test_an_env_tells_its_horizon_config_and_layout():
    env = gym.make("quadmanip/Reach-v1", episode_seconds=4.0, reach={"pos_tol": 0.03})
    assert env.spec.max_episode_steps == 200 == env.unwrapped.max_steps
    assert gym.make("quadmanip/Track-v1").spec.max_episode_steps == 3500
    cfg = env.unwrapped.config
    assert cfg["reach"]["pos_tol"] == 0.03 and cfg["episode_seconds"] == 4.0 and cfg["seed_stream"] == "train"
    venv = gym.make_vec("quadmanip/PickPlace-v1", num_envs=2, vectorization_mode="vector_entry_point")
    assert venv.unwrapped.max_steps == 1500 and venv.unwrapped.config["task"] == "PickPlace-v1"
    # The observation table is public: names, meanings and bounds of every entry.
    names = [e.name for e in quadmanip.observation_layout()]
    assert names == list(env.unwrapped.obs_names[: len(names)])
    assert all(e.meaning for e in quadmanip.observation_layout())


class _Counting:
    """A native batch whose method calls are counted."""

    def __init__(self, inner):
        self._inner, self.calls = inner, []

    def __getattr__(self, name):
        attr = getattr(self._inner, name)
        if not callable(attr):
            return attr

        def call(*a, **k):
            self.calls.append(name)
            return attr(*a, **k)

        return call


def test_one_step_is_one_call_into_rust():
    from quadmanip._native import VecEnv as Native
    from quadmanip.sb3 import QuadmanipSB3VecEnv

    gym_native = _Counting(Native("Reach-v1", "dob", 4, 0, "same_step", '{"episode_seconds": 0.5}'))
    venv = quadmanip.QuadmanipVectorEnv("Reach-v1", num_envs=4, autoreset_mode="same_step", _backend=gym_native)
    sb3_native = _Counting(Native("Reach-v1", "dob", 4, 0, "same_step", '{"episode_seconds": 0.5}'))
    sb3 = QuadmanipSB3VecEnv("Reach-v1", num_envs=4, _backend=sb3_native)
    venv.reset(seed=1)
    sb3.reset()
    gym_native.calls.clear()
    sb3_native.calls.clear()
    ended = 0
    for _ in range(60):  # through two episode ends (25 steps each): infos need no extra call
        *_, infos = venv.step(venv.reference_actions())
        _, _, dones, _ = sb3.step(sb3.reference_actions())
        ended += int(dones.sum()) + int("episode_stats" in infos)
    assert ended >= 8
    assert gym_native.calls == ["step"] * 60
    assert sb3_native.calls == ["step"] * 60
    single = quadmanip.QuadmanipEnv("Reach-v1", episode_seconds=0.5)
    single.reset(seed=0)
    counting = _Counting(single._native)
    single._native = counting
    for _ in range(25):  # past the end of the 25-step episode: its stats come with the step
        _, _, term, trunc, info = single.step(single.reference_action())
    assert counting.calls == ["step"] * 25 and trunc and "episode_stats" in info


def test_errors_name_their_field_as_data_in_process_too():
    with pytest.raises(errors.ConfigError) as e:
        gym.make("quadmanip/Reach-v1", reach={"pos_tolx": 1})
    assert e.value.field == "reach.pos_tolx"
    with pytest.raises(errors.ConfigError) as e:
        gym.make("quadmanip/Reach-v1", reach={"pos_tol": "x"})
    assert e.value.field == "reach.pos_tol"
    env = gym.make("quadmanip/Reach-v1")
    env.reset(seed=0)
    with pytest.raises(errors.InvalidInputError) as e:
        env.step(np.zeros(5, np.float32))
    assert e.value.field == "actions"
    with pytest.raises(errors.InvalidInputError) as e:
        env.step(np.full(6, np.nan, np.float32))
    assert e.value.field is not None and e.value.field.startswith("actions")
