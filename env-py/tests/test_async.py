"""EnvPool-style asynchronous stepping (quadmanip.make_async): the same bits as the synchronous
batch, whatever order the envs come back in, and misuse refused by type, never a hang."""

import gymnasium as gym
import numpy as np
import pytest

import quadmanip
from quadmanip import errors

KW = dict(action_mode="motor", episode_seconds=0.3)  # episodes end and auto-reset in the test


def _action(i: int, k: int, ad: int) -> np.ndarray:
    """Env i's action at its k-th step: independent of the order envs are received in."""
    return np.random.default_rng([i, k]).uniform(-1, 1, ad).astype(np.float32)


def test_full_batches_equal_the_synchronous_vector_env():
    n = 8
    sync = gym.make_vec("quadmanip/PickPlace-v1", num_envs=n, vectorization_mode="vector_entry_point", **KW)
    envs = quadmanip.make_async("quadmanip/PickPlace-v1", num_envs=n, threads=2, **KW)
    assert envs.batch_size == n
    ad = envs.single_action_space.shape[0]
    s_obs, _ = sync.reset(seed=11)
    obs, info = envs.reset(seed=11)
    order = np.argsort(info["env_id"])
    assert obs[order].tobytes() == s_obs.tobytes()
    for k in range(40):
        acts = np.stack([_action(i, k, ad) for i in range(n)])
        s = sync.step(acts)
        ids = info["env_id"]
        obs, rew, term, trunc, info = envs.step(acts[ids], ids)
        order = np.argsort(info["env_id"])
        for a, b in zip((obs, rew, term, trunc), s[:4]):
            assert a[order].tobytes() == b.tobytes()
        assert info["reference_action"][order].tobytes() == s[4]["reference_action"].tobytes()
        assert "autoreset" not in s[4] or (info["autoreset"][order] == s[4]["autoreset"]).all()
    assert envs.observation_space.contains(obs)


def test_partial_batches_keep_each_envs_rollout():
    n, bs, steps = 6, 2, 30
    ad = 6
    sync = gym.make_vec("quadmanip/Reach-v1", num_envs=n, vectorization_mode="vector_entry_point", **KW)
    want = [[o] for o in sync.reset(seed=3)[0]]
    for k in range(steps):
        out = sync.step(np.stack([_action(i, k, ad) for i in range(n)]))
        for i in range(n):
            want[i].append(out[0][i])
    envs = quadmanip.make_async("Reach-v1", num_envs=n, batch_size=bs, threads=2, **KW)
    envs.async_reset(seed=3)
    count = [0] * n
    # Every received env gets its next action (those past `steps` too, so that a batch can
    # always fill); rows are compared up to `steps`.
    while min(count) <= steps:
        obs, _, _, _, info = envs.recv()
        assert obs.shape == (bs, envs.single_observation_space.shape[0])
        for row, i in enumerate(info["env_id"]):
            if count[i] <= steps:
                assert obs[row].tobytes() == want[i][count[i]].tobytes(), (i, count[i])
            count[i] += 1
        envs.send(np.stack([_action(i, count[i] - 1, ad) for i in info["env_id"]]), info["env_id"])


def test_misuse_is_refused_by_type():
    envs = quadmanip.make_async("Reach-v1", num_envs=4, batch_size=2)
    with pytest.raises(errors.InvalidInputError, match="would wait forever"):
        envs.recv()
    with pytest.raises(errors.InvalidInputError, match="env_id"):
        envs.send(np.zeros((2, 6), np.float32))  # nothing received yet
    envs.async_reset(seed=0)
    _, _, _, _, info = envs.recv()
    i = int(info["env_id"][0])
    with pytest.raises(errors.InvalidInputError, match="in flight"):
        envs.send(np.zeros((1, 6), np.float32), [next(j for j in range(4) if j not in info["env_id"])])
    with pytest.raises(errors.InvalidInputError, match="twice"):
        envs.send(np.zeros((2, 6), np.float32), [i, i])
    with pytest.raises(errors.InvalidInputError, match="not an env"):
        envs.send(np.zeros((1, 6), np.float32), [7])
    with pytest.raises(errors.InvalidInputError, match="not an env"):
        envs.send(np.zeros((1, 6), np.float32), [-1])
    with pytest.raises(errors.InvalidInputError, match="non-finite"):
        envs.send(np.full((1, 6), np.nan, np.float32), [i])
    with pytest.raises(errors.InvalidInputError, match="shape"):
        envs.send(np.zeros((1, 5), np.float32), [i])
    with pytest.raises(errors.InvalidInputError, match="integers"):
        envs.send(np.zeros((1, 6), np.float32), [0.5])
    envs.send(np.zeros((2, 6), np.float32))  # the last received envs
    assert envs.recv()[0].shape == (2, 52)
    with pytest.raises(errors.ConfigError, match="batch_size"):
        quadmanip.make_async("Reach-v1", num_envs=4, batch_size=5)
    with pytest.raises(errors.ConfigError, match="no_such"):
        quadmanip.make_async("Reach-v1", num_envs=4, no_such=1)
    assert envs.max_steps == 500 and envs.config["episode_seconds"] == 10.0


def test_a_mixed_pool_runs_each_part_with_its_own_configuration():
    plain = quadmanip.make_async("Reach-v1", num_envs=4, action_mode="motor")
    mixed = quadmanip.make_async("Reach-v1", num_envs=2, action_mode="motor", mixed=[(2, {"physics_hz": 4000.0})])
    assert mixed.num_envs == 4 and mixed.batch_size == 4
    rows = []
    for envs in (plain, mixed):
        envs.reset(seed=2)
        for k in range(5):
            acts = np.stack([_action(i, k, 6) for i in range(4)])
            obs, _, _, _, info = envs.step(acts, np.arange(4))
        rows.append(obs[np.argsort(info["env_id"])])
    # The first part is the plain pool's envs 0 and 1; the 4 kHz part steps other physics.
    assert rows[0][:2].tobytes() == rows[1][:2].tobytes()
    assert rows[0][2:].tobytes() != rows[1][2:].tobytes()
    with pytest.raises(errors.InvalidInputError, match="other spaces"):
        quadmanip.make_async("Reach-v1", num_envs=2, mixed=[(2, {"limits": {"arena_half": [4.0, 4.0, 2.0]}})])
