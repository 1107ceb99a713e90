"""PPO with a teacher: kickstarting (Schmitt et al., 2018, arXiv:1803.03835).

Every quadmanip env computes the analytic DOB controller's action for the state the agent
sees (``reference_actions()``). ``KickstartPPO`` is SB3's PPO whose loss on each minibatch is

    L = L_clip + c_v·L_value − c_e·H  +  λ(t)·mean‖μ_θ(s) − a_teacher(s)‖²

over the states the *student* visited in its own stochastic rollouts (so the teacher term is
on-policy, as DAgger's labels are). The first three terms are PPO's as SB3 computes them; the
last is the kickstarting distillation loss, for a deterministic teacher the squared distance
of the Gaussian policy's mean to the teacher's action. ``λ(t)`` decays linearly from
``kickstart_coef`` to ``kickstart_final`` over the first ``kickstart_anneal`` fraction of
training and stays there. ``kickstart_weights`` (one factor ≥ 0 per action component,
default none: all 1) weighs the components' squared distances, e.g. to pull a residual's
altitude and joint channels less than the others.

Why the teacher term (measured, docs/benchmark.md): PPO's advantage estimates near
the goal are noise at the 2 cm / 5° scale Reach-v1 asks for, so plain PPO updates random-walk
a cloned policy's mean off the precision it had. The distillation term pins the mean to the
teacher where the reward is silent and leaves PPO free where the return does tell it
something. The log-std is PPO's alone (the term only involves the mean).

Labels: ``TeacherRolloutBuffer`` stores, beside each observation the buffer holds, the
teacher's action for that same state: it asks the env for ``reference_actions()`` when a
rollout starts and after every step (SB3 adds the observation the env returned one step
earlier, hence the one-step lag held in ``_pending``).
"""

from __future__ import annotations

from collections.abc import Callable, Generator
from typing import Any, NamedTuple

import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.utils import explained_variance
from stable_baselines3.common.vec_env import VecEnv
from torch.nn import functional as F


class KickstartSamples(NamedTuple):
    observations: th.Tensor
    actions: th.Tensor
    old_values: th.Tensor
    old_log_prob: th.Tensor
    advantages: th.Tensor
    returns: th.Tensor
    teacher_actions: th.Tensor


class TeacherRolloutBuffer(RolloutBuffer):
    """A ``RolloutBuffer`` that also holds the teacher's action for every stored observation.
    ``teacher`` (set by ``KickstartPPO.set_teacher``) returns the teacher's actions for the
    env's current observations, shape ``(n_envs, action_dim)``."""

    teacher: Callable[[], np.ndarray] | None = None

    def reset(self) -> None:
        super().reset()
        self.teacher_actions = np.zeros((self.buffer_size, self.n_envs, self.action_dim), dtype=np.float32)
        # collect_rollouts resets the buffer right before its first step, when the env's
        # state is the one behind the observation the first add() will store.
        self._pending = self._ask() if self.teacher is not None else None

    def _ask(self) -> np.ndarray:
        assert self.teacher is not None
        a = np.asarray(self.teacher(), dtype=np.float32).reshape(self.n_envs, self.action_dim)
        if not np.all(np.isfinite(a)):
            raise ValueError("kickstart: the teacher returned a non-finite action")
        return a

    def add(self, *args: Any, **kwargs: Any) -> None:
        if self._pending is None:
            raise RuntimeError("kickstart: no teacher set on the rollout buffer (KickstartPPO.set_teacher)")
        self.teacher_actions[self.pos] = self._pending
        super().add(*args, **kwargs)
        self._pending = self._ask()

    def get(self, batch_size: int | None = None) -> Generator[KickstartSamples, None, None]:
        if not self.generator_ready:
            self.teacher_actions = self.swap_and_flatten(self.teacher_actions)
        yield from super().get(batch_size)  # type: ignore[misc]

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> KickstartSamples:  # type: ignore[override]
        base = super()._get_samples(batch_inds, env)
        return KickstartSamples(*base, teacher_actions=self.to_torch(self.teacher_actions[batch_inds]))


def teacher_of(venv: VecEnv) -> Callable[[], np.ndarray]:
    """The reference-action function of the quadmanip VecEnv under ``venv``'s wrappers
    (VecMonitor, VecNormalize, the shaping): wrappers change observations and rewards, not
    the state the reference is computed from."""
    base = venv.unwrapped
    fn = getattr(base, "reference_actions", None)
    if fn is None:
        raise TypeError(f"kickstart: {type(base).__name__} has no reference_actions() (not a quadmanip VecEnv)")
    return fn


class KickstartPPO(PPO):
    """PPO plus the kickstarting distillation term (module docstring). Extra arguments:
    ``kickstart_coef`` λ at the start, ``kickstart_final`` λ after the anneal (default: the
    same), ``kickstart_anneal`` the fraction of training the linear decay takes."""

    def __init__(
        self,
        policy: Any,
        env: Any,
        *,
        kickstart_coef: float = 1.0,
        kickstart_final: float | None = None,
        kickstart_anneal: float = 1.0,
        kickstart_weights: list[float] | None = None,
        **kwargs: Any,
    ) -> None:
        final = kickstart_coef if kickstart_final is None else kickstart_final
        if not (np.isfinite(kickstart_coef) and kickstart_coef >= 0 and np.isfinite(final) and final >= 0):
            raise ValueError(
                f"kickstart_coef and kickstart_final must be finite and >= 0, got {kickstart_coef}, {final}"
            )
        if not (0.0 < kickstart_anneal <= 1.0):
            raise ValueError(f"kickstart_anneal must be in (0, 1], got {kickstart_anneal}")
        self.kickstart_coef = float(kickstart_coef)
        self.kickstart_final = float(final)
        self.kickstart_anneal = float(kickstart_anneal)
        self.kickstart_weights = None if kickstart_weights is None else [float(w) for w in kickstart_weights]
        if self.kickstart_weights is not None and not all(np.isfinite(w) and w >= 0 for w in self.kickstart_weights):
            raise ValueError(f"kickstart_weights must be finite and >= 0, got {kickstart_weights}")
        kwargs.setdefault("rollout_buffer_class", TeacherRolloutBuffer)
        super().__init__(policy, env, **kwargs)
        space = self.action_space
        if self.kickstart_weights is not None and space is not None and len(self.kickstart_weights) != space.shape[0]:
            raise ValueError(
                f"kickstart_weights must give one weight per action component "
                f"({space.shape[0]}), got {len(self.kickstart_weights)}"
            )

    def set_teacher(self, teacher: Callable[[], np.ndarray]) -> None:
        self.rollout_buffer.teacher = teacher

    def kickstart_weight(self) -> float:
        """λ at the current point of training (SB3's progress runs from 1 to 0)."""
        done = 1.0 - self._current_progress_remaining
        frac = min(done / self.kickstart_anneal, 1.0)
        return self.kickstart_coef + frac * (self.kickstart_final - self.kickstart_coef)

    def train(self) -> None:
        """One PPO update (SB3's clipped surrogate, value loss, entropy bonus, KL early stop
        and gradient clipping) with the distillation term added to every minibatch's loss."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        clip_range_vf = None if self.clip_range_vf is None else self.clip_range_vf(self._current_progress_remaining)  # type: ignore[operator]
        lam = self.kickstart_weight()
        weights = None if self.kickstart_weights is None else th.tensor(self.kickstart_weights, dtype=th.float32)
        pg_losses, value_losses, entropy_losses, distill_losses, clip_fractions = [], [], [], [], []
        approx_kl_divs: list[float] = []
        continue_training = True
        loss = th.zeros(())
        for _ in range(self.n_epochs):
            approx_kl_divs = []
            for batch in self.rollout_buffer.get(self.batch_size):
                dist = self.policy.get_distribution(batch.observations)
                log_prob = dist.log_prob(batch.actions)
                entropy = dist.entropy()
                values = self.policy.predict_values(batch.observations).flatten()
                adv = batch.advantages
                if self.normalize_advantage and len(adv) > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                ratio = th.exp(log_prob - batch.old_log_prob)
                policy_loss = -th.min(adv * ratio, adv * th.clamp(ratio, 1 - clip_range, 1 + clip_range)).mean()
                if clip_range_vf is None:
                    values_pred = values
                else:
                    values_pred = batch.old_values + th.clamp(values - batch.old_values, -clip_range_vf, clip_range_vf)
                value_loss = F.mse_loss(batch.returns, values_pred)
                entropy_loss = -th.mean(entropy) if entropy is not None else -th.mean(-log_prob)
                if weights is None:
                    distill = F.mse_loss(dist.distribution.mean, batch.teacher_actions)
                else:
                    distill = (weights * (dist.distribution.mean - batch.teacher_actions) ** 2).mean()
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss + lam * distill

                pg_losses.append(policy_loss.item())
                value_losses.append(value_loss.item())
                entropy_losses.append(entropy_loss.item())
                distill_losses.append(distill.item())
                clip_fractions.append(th.mean((th.abs(ratio - 1) > clip_range).float()).item())
                with th.no_grad():
                    log_ratio = log_prob - batch.old_log_prob
                    approx_kl = th.mean((th.exp(log_ratio) - 1) - log_ratio).item()
                    approx_kl_divs.append(approx_kl)
                if self.target_kl is not None and approx_kl > 1.5 * self.target_kl:
                    continue_training = False
                    break
                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break

        rb = self.rollout_buffer
        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        self.logger.record("train/kickstart_mse", np.mean(distill_losses))
        self.logger.record("train/kickstart_coef", lam)
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs) if approx_kl_divs else 0.0)
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_variance(rb.values.flatten(), rb.returns.flatten()))
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
