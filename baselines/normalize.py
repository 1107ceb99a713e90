"""Observation normalisation that leaves chosen entries as the env scales them.

SB3's ``VecNormalize`` scales every entry by its running standard deviation. For an entry
that sits at exactly zero most of the time and only sometimes moves — the env's
``observation.error_integral`` entries, zero until the end-effector first reaches the band —
the running variance collapses towards zero and the first non-zero value arrives at the
clip (±10): the policy sees its largest inputs exactly where it should be finest.
:class:`PassthroughVecNormalize` passes such entries through unscaled (the env already bounds
them in [−1, 1]); the hyperparameter ``normalize_passthrough`` (``fnmatch`` patterns over the
observation names) chooses them. It pickles like ``VecNormalize`` (``save``/``load``), so a
trained run's ``vecnormalize.pkl`` restores it with its entries.
"""

from __future__ import annotations

import fnmatch
from typing import Any

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize


class PassthroughVecNormalize(VecNormalize):
    """``VecNormalize`` with the observation entries at ``passthrough`` left unscaled."""

    passthrough: list[int] = []

    def _normalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        out = super()._normalize_obs(obs, obs_rms)
        if self.passthrough:
            out[..., self.passthrough] = obs[..., self.passthrough]
        return out

    def _unnormalize_obs(self, obs: np.ndarray, obs_rms: RunningMeanStd) -> np.ndarray:
        out = super()._unnormalize_obs(obs, obs_rms)
        if self.passthrough:
            out[..., self.passthrough] = obs[..., self.passthrough]
        return out


def passthrough_index(names: list[str], patterns: Any) -> list[int]:
    """The indices of ``names`` matching any of ``patterns``; every pattern must match one."""
    if not isinstance(patterns, list) or not all(isinstance(p, str) for p in patterns):
        raise ValueError(f"must be a list of name patterns, got {patterns!r}")
    index: set[int] = set()
    for p in patterns:
        hit = [k for k, n in enumerate(names) if fnmatch.fnmatchcase(n, p)]
        if not hit:
            raise ValueError(f"{p!r} matches no observation entry")
        index.update(hit)
    return sorted(index)
