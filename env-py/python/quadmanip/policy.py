"""The analytic DOB reference policy with Stable-Baselines3's ``predict`` signature."""

from __future__ import annotations

from typing import Any

import numpy as np


def _chain(env: Any) -> tuple[Any, list[Any]]:
    """The Rust batch behind an env, a vector env, an SB3 VecEnv or their wrappers, and the
    wrappers in between, outermost first."""
    seen: list[Any] = []
    while env is not None and len(seen) < 64:
        # The batch's own attribute, not one a wrapper forwards from inside (SB3's do).
        native = vars(env).get("_native") if hasattr(env, "__dict__") else None
        if native is not None:
            return native, seen
        seen.append(env)
        nxt = getattr(env, "venv", None) or getattr(env, "env", None)
        if nxt is None and hasattr(env, "unwrapped") and env.unwrapped is not env:
            nxt = env.unwrapped
        env = nxt
    raise TypeError("DOBPolicy needs a quadmanip environment (single, vector or SB3 VecEnv)")


def _native_of(env: Any):
    return _chain(env)[0]


def _as_seen_through(wrappers: list[Any], obs: np.ndarray) -> np.ndarray:
    """``obs`` as the outermost wrapper returns it: SB3's VecNormalize and Gymnasium's
    observation wrappers transform it, the others pass it through."""
    import gymnasium as gym

    for w in reversed(wrappers):  # innermost first
        if hasattr(w, "normalize_obs") and getattr(w, "norm_obs", False):
            obs = w.normalize_obs(obs)
        elif isinstance(w, gym.ObservationWrapper):
            obs = w.observation(obs)
        elif isinstance(w, gym.vector.VectorObservationWrapper):
            obs = w.observations(obs)
    return obs


class DOBPolicy:
    """The paper's DOB controller as a policy: ``predict`` returns the env's reference actions.

    The reference is computed in Rust from the same measured state the agent observes, in the
    env's action mode, so it can be evaluated exactly like a learned model::

        policy = quadmanip.DOBPolicy(env)
        action, _ = policy.predict(obs, deterministic=True)
    """

    def __init__(self, env: Any) -> None:
        self.env = env
        self._native, self._wrappers = _chain(env)

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        """The reference actions for ``observation``, which must be the env's current one:
        the reference is a controller with internal state (filters, integrators), so it cannot
        answer for an arbitrary observation — a different one raises ``ValueError``."""
        obs = np.asarray(observation)
        ref = self._native.reference_actions()
        current = self._native.observations()
        if obs.ndim == 1:
            if ref.shape[0] != 1:
                raise ValueError("a single observation was given to the policy of a vector env")
            current = current[0]
        elif obs.shape[0] != ref.shape[0]:
            raise ValueError(f"expected {ref.shape[0]} observations, got {obs.shape[0]}")
        expected = _as_seen_through(self._wrappers, current)
        if obs.shape != np.shape(expected) or not np.allclose(obs, expected, rtol=1e-5, atol=1e-5):
            raise ValueError(
                "DOBPolicy answers for the env's current state only, and this is not the env's current observation"
            )
        return (ref[0] if obs.ndim == 1 else ref), None
