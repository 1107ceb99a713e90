"""KickstartPPO (baselines/kickstart.py): the teacher's labels line up with the observations
the rollout buffer stores (across auto-resets), and the distillation term pulls the policy's
mean onto the teacher."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.vec_env import VecEnvWrapper

from baselines.kickstart import KickstartPPO, teacher_of
from quadmanip.sb3 import make_vec_env


class ObsTeacher(VecEnvWrapper):
    """A teacher whose action is read off the observation the agent was last given, so a
    label stored beside the wrong observation shows."""

    def __init__(self, venv):
        super().__init__(venv)
        self.last = None

    def reset(self):
        self.last = self.venv.reset()
        return self.last

    def step_wait(self):
        obs, rew, done, info = self.venv.step_wait()
        self.last = obs
        return obs, rew, done, info

    def teacher(self) -> np.ndarray:
        return np.tanh(self.last[:, : self.action_space.shape[0]])


def short_reach(n: int = 3):
    # 1 s episodes at 50 Hz: a 64-step rollout crosses an auto-reset in every env.
    return make_vec_env("Reach-v1", num_envs=n, action_mode="dob", seed=3, episode_seconds=1.0)


def test_teacher_labels_belong_to_the_stored_observations():
    venv = ObsTeacher(short_reach())
    model = KickstartPPO("MlpPolicy", venv, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.set_teacher(venv.teacher)
    model.learn(total_timesteps=64 * 3)
    rb = model.rollout_buffer
    assert rb.generator_ready  # train() flattened both arrays the same way
    act_dim = venv.action_space.shape[0]
    np.testing.assert_array_equal(rb.teacher_actions, np.tanh(rb.observations[:, :act_dim]))
    assert rb.episode_starts.sum() >= 3  # the rollout did cross resets


def test_the_teacher_term_pulls_the_mean_onto_the_reference():
    def mse_after(coef: float, weights: list[float] | None = None) -> np.ndarray:
        venv = short_reach(4)
        model = KickstartPPO(
            "MlpPolicy",
            venv,
            n_steps=128,
            batch_size=128,
            n_epochs=4,
            learning_rate=1e-3,
            seed=0,
            device="cpu",
            kickstart_coef=coef,
            kickstart_weights=weights,
        )
        model.set_teacher(teacher_of(venv))
        model.learn(total_timesteps=128 * 4 * 6)
        rb = model.rollout_buffer
        with th.no_grad():
            mean = model.policy.get_distribution(th.as_tensor(rb.observations)).distribution.mean.numpy()
        return np.mean((mean - rb.teacher_actions) ** 2, axis=0)  # per action component

    with_teacher, without = mse_after(10.0).mean(), mse_after(0.0).mean()
    assert with_teacher < 0.25 * without, (with_teacher, without)
    # Per-component weights: the pulled components follow the teacher, a weight-0 one is free.
    weighted = mse_after(10.0, [1.0, 1.0, 0.0, 1.0, 1.0, 1.0])
    free = mse_after(0.0)
    assert weighted[2] > 4 * weighted[[0, 1, 3, 4, 5]].max(), weighted
    assert weighted[[0, 1, 3, 4, 5]].mean() < 0.25 * free[[0, 1, 3, 4, 5]].mean(), (weighted, free)


def test_the_teacher_is_found_under_wrappers_and_bad_weights_are_named():
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    venv = short_reach(2)
    assert teacher_of(VecNormalize(VecMonitor(venv))) == venv.reference_actions
    with pytest.raises(ValueError, match="kickstart_coef"):
        KickstartPPO("MlpPolicy", venv, kickstart_coef=float("nan"), device="cpu")
    with pytest.raises(ValueError, match="kickstart_anneal"):
        KickstartPPO("MlpPolicy", venv, kickstart_anneal=0.0, device="cpu")
    with pytest.raises(ValueError, match="kickstart_weights must be finite"):
        KickstartPPO("MlpPolicy", venv, kickstart_weights=[1, 1, -1, 1, 1, 1], device="cpu")
    with pytest.raises(ValueError, match=r"one weight per action component \(6\), got 2"):
        KickstartPPO("MlpPolicy", venv, kickstart_weights=[1, 1], device="cpu")
