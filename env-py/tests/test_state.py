"""Saved states: ``get_state``/``set_state``, pickling and ``copy.deepcopy`` continue an env
(single, vector, SB3) bit for bit; bad states are typed errors that change nothing."""

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

import quadmanip
from quadmanip import errors
from quadmanip.env import QuadmanipEnv
from quadmanip.sb3 import make_vec_env

RANDOMISED = {
    "noise": {"enabled": True},
    "randomization": {
        "mass_scale": [0.9, 1.1],
        "payload_kg": [0.0, 0.1],
        "wind_speed": [0.0, 3.0],
        "wind_gust_std": 0.2,
        "input_delay_s": [0.0, 0.004],
    },
    "episode_seconds": 1.0,
}


def _rollout(env, actions):
    """(obs, reward, terminated, truncated) bits of each step, single or vector."""
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(
            (
                np.asarray(obs).tobytes(),
                np.asarray(r).tobytes(),
                np.asarray(term).tobytes(),
                np.asarray(trunc).tobytes(),
                repr(sorted(info)),
            )
        )
    return out


@pytest.mark.parametrize("env_id", quadmanip.ENV_IDS)
@pytest.mark.parametrize("mode", ["motor", "dob", "setpoint"])
def test_single_env_restores_bit_for_bit(env_id, mode):
    env = gym.make(env_id, action_mode=mode, **RANDOMISED)
    env.reset(seed=3)
    rng = np.random.default_rng(0)

    def run(e, actions):
        """The reference action, every fourth step a random one; resets at episode ends."""
        rows = []
        for k, a in enumerate(actions):
            if k % 4:
                a = e.unwrapped.reference_action()
            obs, r, term, trunc, _ = e.step(a)
            rows.append((obs.tobytes(), r, term, trunc))
            if term or trunc:
                rows.append(e.reset()[0].tobytes())
        return rows

    run(env, rng.uniform(-1, 1, (20, *env.action_space.shape)).astype(np.float32))
    state = env.unwrapped.get_state()
    # Past the 1 s horizon, so the future holds an episode end and a reset.
    future = rng.uniform(-1, 1, (80, *env.action_space.shape)).astype(np.float32)
    clone = pickle.loads(pickle.dumps(env))
    deep = copy.deepcopy(env)
    want = run(env, future)
    assert any(isinstance(row, bytes) for row in want), "the future should cross an episode end"
    assert run(clone, future) == want
    assert run(deep, future) == want
    fresh = gym.make(env_id, action_mode=mode, **RANDOMISED)
    fresh.reset(seed=99)
    fresh.unwrapped.set_state(state)
    assert run(fresh, future) == want


@pytest.mark.parametrize("autoreset", ["next_step", "same_step"])
def test_vector_env_restores_bit_for_bit(autoreset):
    env = gym.make_vec(
        "quadmanip/PickPlace-v1",
        num_envs=3,
        vectorization_mode="vector_entry_point",
        autoreset_mode=autoreset,
        threads=2,
        **RANDOMISED,
    )
    env.reset(seed=5)
    rng = np.random.default_rng(1)
    _rollout(env, rng.uniform(-1, 1, (30, *env.action_space.shape)).astype(np.float32))
    future = rng.uniform(-1, 1, (60, *env.action_space.shape)).astype(np.float32)
    state = env.unwrapped.get_state()
    clone = pickle.loads(pickle.dumps(env))
    assert clone.unwrapped._native.threads == 2
    want = _rollout(env, future)
    assert _rollout(clone, future) == want
    env.unwrapped.set_state(state)
    assert _rollout(env, future) == want


def test_sb3_vec_env_pickles_and_continues():
    venv = make_vec_env("quadmanip/Reach-v1", num_envs=2, **RANDOMISED)
    venv.reset()
    for _ in range(10):
        venv.step(venv.reference_actions())
    clone = pickle.loads(pickle.dumps(venv))
    for _ in range(70):  # past an episode end (same-step reset)
        a = venv.reference_actions()
        o1, r1, d1, i1 = venv.step(a)
        o2, r2, d2, i2 = clone.step(a)
        assert o1.tobytes() == o2.tobytes() and r1.tobytes() == r2.tobytes() and (d1 == d2).all()
        for x, y in zip(i1, i2):
            if "terminal_observation" in x:
                assert x["terminal_observation"].tobytes() == y["terminal_observation"].tobytes()


def test_bad_states_are_typed_errors_and_change_nothing():
    env = QuadmanipEnv("Reach-v1", action_mode="dob")
    env.reset(seed=1)
    good = env.get_state()
    obs = env.unwrapped._native.observations().tobytes()
    with pytest.raises(errors.InvalidInputError, match="`state`"):
        env.set_state("not bytes")
    with pytest.raises(errors.InvalidInputError, match="not a quadmanip state"):
        env.set_state(b"x" * 64)
    damaged = bytearray(good)
    damaged[-5] ^= 1
    with pytest.raises(errors.InvalidInputError, match="checksum"):
        env.set_state(bytes(damaged))
    other = QuadmanipEnv("Reach-v1", action_mode="motor")
    with pytest.raises(errors.InvalidInputError, match="another configuration"):
        env.set_state(other.get_state())
    assert env.unwrapped._native.observations().tobytes() == obs
    env.set_state(good)
