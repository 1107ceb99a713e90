"""The analytic DOB reference policy with Stable-Baselines3's ``predict`` signature."""

from __future__ import annotations

from typing import Any

import numpy as np


def _native_of(env: Any):
    """Finds the Rust batch behind an env, a vector env, an SB3 VecEnv or their wrappers."""
    seen = 0
    while env is not None and seen < 64:
        native = getattr(env, "_native", None)
        if native is not None:
            return native
        nxt = getattr(env, "venv", None) or getattr(env, "env", None)
        if nxt is None and hasattr(env, "unwrapped") and env.unwrapped is not env:
            nxt = env.unwrapped
        env = nxt
        seen += 1
    raise TypeError("DOBPolicy needs a quadmanip environment (single, vector or SB3 VecEnv)")


class DOBPolicy:
    """The paper's DOB controller as a policy: ``predict`` returns the env's reference actions.

    The reference is computed in Rust from the same measured state the agent observes, in the
    env's action mode, so it can be evaluated exactly like a learned model::

        policy = quadmanip.DOBPolicy(env)
        action, _ = policy.predict(obs, deterministic=True)
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        self._native = _native_of(env)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        obs = np.asarray(observation)
        ref = self._native.reference_actions()
        if obs.ndim == 1:
            if ref.shape[0] != 1:
                raise ValueError("a single observation was given to the policy of a vector env")
            return ref[0], None
        if obs.shape[0] != ref.shape[0]:
            raise ValueError(f"expected {ref.shape[0]} observations, got {obs.shape[0]}")
        return ref, None
