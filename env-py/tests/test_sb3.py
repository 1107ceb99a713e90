"""Stable-Baselines3: the native VecEnv's same-step semantics, wrappers, SubprocVecEnv after
fork, and PPO and SAC training on it (deterministic for a seed)."""

import multiprocessing as mp

import numpy as np
import pytest
from stable_baselines3.common.vec_env import SubprocVecEnv, VecMonitor, VecNormalize

import quadmanip
from quadmanip.sb3 import make_vec_env


def test_same_step_reset_with_terminal_observation_and_time_limit():
    venv = make_vec_env("quadmanip/Reach-v1", num_envs=3, action_mode="dob", episode_seconds=0.2)
    venv.seed(4)
    obs = venv.reset()
    assert obs.shape == (3, venv.observation_space.shape[0])
    tl = venv.get_attr("obs_names")[0].index("time_left")
    zero = np.zeros((3, 6), np.float32)
    for _ in range(10):
        obs, rew, dones, infos = venv.step(zero)
        assert rew.dtype == np.float32
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"][tl] == 0.0
        assert obs[i, tl] == 1.0  # already the next episode's first observation
        assert info["episode_stats"]["length"] == 10


@pytest.mark.parametrize("stagger", ["reference", "zero"])
def test_stagger_spreads_the_episode_phases_deterministically(stagger):
    def make():
        return make_vec_env(
            "Reach-v1", num_envs=5, action_mode="dob", seed=3, stagger=stagger, episode_seconds=1.0,
            reach={"terminate_on_success": False},
        )  # fmt: skip

    venv = make()
    tl = venv.get_attr("obs_names")[0].index("time_left")
    obs = venv.reset()
    elapsed = 40 - np.arange(5) * 10  # env i reset after floor(i * 50 / 5) of the 40 steps
    np.testing.assert_allclose(obs[:, tl], 1.0 - elapsed / 50, atol=1e-6)
    assert np.array_equal(obs.view(np.uint32), make().reset().view(np.uint32))  # bits, for a seed
    ends = np.full(5, -1)
    for t in range(1, 51):
        act = venv.reference_actions() if stagger == "reference" else np.zeros((5, 6), np.float32)
        _, _, dones, infos = venv.step(act)
        for i in np.flatnonzero(dones & (ends < 0)):
            assert infos[i]["TimeLimit.truncated"] is True
            ends[i] = t
    np.testing.assert_array_equal(ends, 50 - elapsed)  # each env's episode runs out in turn
    with pytest.raises(quadmanip.errors.ConfigError, match="unknown stagger 'all'"):
        make_vec_env("Reach-v1", num_envs=2, stagger="all")


def test_termination_is_not_time_limit():
    venv = make_vec_env("quadmanip/Reach-v1", num_envs=1, action_mode="motor")
    venv.reset()
    up = np.ones((1, 6), np.float32)
    up[:, 4:] = 0.0
    for _ in range(500):
        _, _, dones, infos = venv.step(up)
        if dones[0]:
            break
    assert dones[0]
    assert infos[0]["TimeLimit.truncated"] is False
    assert infos[0]["termination_reason"] == "out_of_bounds"


def test_seed_get_set_attr_env_method_render():
    venv = make_vec_env("Reach-v1", num_envs=2, render_mode="rgb_array", render_width=64, render_height=48)
    venv.seed(7)
    a = venv.reset()
    venv.seed(7)
    b = venv.reset()
    assert np.array_equal(a, b)
    assert venv.get_attr("task") == ["Reach-v1", "Reach-v1"]
    venv.set_attr("foo", 3, indices=[1])
    assert venv.get_attr("foo") == [None, 3]
    ref = venv.env_method("reference_action")
    assert len(ref) == 2 and ref[0].shape == (6,)
    frames = venv.get_images()
    assert frames[0].shape == (48, 64, 3)
    assert venv.env_is_wrapped(VecNormalize) == [False, False]
    with pytest.raises(AttributeError):
        venv.get_attr("nope")


def test_under_vecnormalize_and_vecmonitor():
    venv = VecNormalize(VecMonitor(make_vec_env("Reach-v1", num_envs=4, episode_seconds=0.2)))
    obs = venv.reset()
    policy = quadmanip.DOBPolicy(venv)
    episodes = 0
    for _ in range(25):
        act, _ = policy.predict(obs)  # the normalised observation is recognised as current
        obs, rew, dones, infos = venv.step(act)
        episodes += sum("episode" in i for i in infos)
    assert episodes == 8  # two 10-step episodes per env, counted by VecMonitor
    assert np.isfinite(obs).all()
    with pytest.raises(ValueError, match="current observation"):
        policy.predict(venv.get_original_obs())  # the raw one is not what the agent sees


def _subproc_env(i):
    return lambda: quadmanip.QuadmanipEnv("Reach-v1", action_mode="dob")


def test_subproc_vec_env_after_fork_does_not_deadlock():
    # Use rayon in the parent first, so that its pool threads exist when SB3 forks.
    parent = make_vec_env("Reach-v1", num_envs=64)
    parent.reset()
    parent.step(np.zeros((64, 6), np.float32))
    venv = SubprocVecEnv([_subproc_env(i) for i in range(2)], start_method="fork")
    venv.reset()
    for _ in range(5):
        venv.step(np.zeros((2, 6), np.float32))
    # A batch created inside a forked child also steps (sequentially, same results).
    ctx = mp.get_context("fork")
    q = ctx.Queue()

    def child():
        v = make_vec_env("Reach-v1", num_envs=16)
        v.reset()
        o, *_ = v.step(np.zeros((16, 6), np.float32))
        q.put(o.sum())

    p = ctx.Process(target=child)
    p.start()
    p.join(60)
    assert p.exitcode == 0
    v = make_vec_env("Reach-v1", num_envs=16)
    v.reset()
    o, *_ = v.step(np.zeros((16, 6), np.float32))
    assert q.get(timeout=5) == o.sum()
    venv.close()


def _train(algo, steps: int, **kw):
    import torch

    torch.set_num_threads(1)
    venv = VecMonitor(make_vec_env("Reach-v1", num_envs=8, action_mode="dob", seed=0, episode_seconds=1.0))
    model = algo("MlpPolicy", venv, seed=0, device="cpu", verbose=0, **kw)
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=steps)
    after = [p.detach().clone() for p in model.policy.parameters()]
    return model, venv, before, after


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_sb3_trains_deterministically_on_the_native_vecenv(algo):
    import torch
    from stable_baselines3 import PPO, SAC

    cls, kw, steps = {
        "ppo": (PPO, {"n_steps": 128, "batch_size": 256, "n_epochs": 2}, 3072),
        "sac": (SAC, {"learning_starts": 200, "batch_size": 64, "train_freq": 8, "gradient_steps": 2}, 1200),
    }[algo]
    model, venv, before, after = _train(cls, steps, **kw)
    assert model.num_timesteps >= steps
    # The learner saw whole episodes (50 steps each) and changed its policy.
    assert len(model.ep_info_buffer) >= 8
    assert all(e["l"] == 50 and np.isfinite(e["r"]) for e in model.ep_info_buffer)
    assert any(not torch.equal(a, b) for a, b in zip(before, after))
    if algo == "sac":
        assert model.replay_buffer.size() * 8 >= steps - 8
    obs = venv.reset()
    act, _ = model.predict(obs, deterministic=True)
    assert act.shape == (8, 6) and np.isfinite(act).all() and np.abs(act).max() <= 1.0
    # The same seed trains the same network, bit for bit.
    _, _, _, again = _train(cls, steps, **kw)
    assert all(torch.equal(a, b) for a, b in zip(after, again))
