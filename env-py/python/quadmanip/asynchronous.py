"""EnvPool-style asynchronous stepping: :func:`make_async`.

``send(actions, env_id)`` hands actions to Rust worker threads, which step each env as soon as
its action arrives; ``recv()`` returns the ``batch_size`` envs that finished first, with their
ids in ``info["env_id"]``. While the learner computes actions for one batch, the workers step
the others, and a slow env holds back only itself::

    import numpy as np, quadmanip

    envs = quadmanip.make_async("quadmanip/Reach-v1", num_envs=256, batch_size=64)
    envs.async_reset(seed=0)
    for _ in range(1000):
        obs, rew, terminated, truncated, info = envs.recv()
        envs.send(policy(obs), info["env_id"])

Envs reset on the step after their episode ended (Gymnasium's ``next_step``); each env's rollout
is bit for bit that of the synchronous batch given the same actions, only the order of the rows
varies. The names (``async_reset``, ``send``, ``recv``, ``env_id``) are EnvPool's; ``step``
and ``reset`` are ``send`` + ``recv`` and ``async_reset`` + ``recv``. The remote counterpart is
:func:`quadmanip.remote.make_async`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from . import _checks, _outputs, errors
from ._native import AsyncVecEnv as _NativeAsync
from .env import _config_json, _Described, _spaces, _task_id

Step = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]


class AsyncVecEnv(_Described):
    """``num_envs`` envs returned ``batch_size`` at a time (module docs). ``_backend``: a batch
    elsewhere with the same interface (:mod:`quadmanip.remote`)."""

    def __init__(
        self,
        task: str = "Reach-v1",
        num_envs: int = 1,
        batch_size: int | None = None,
        action_mode: str = "dob",
        seed: int = 0,
        threads: int | None = None,
        mixed: list[tuple[int, dict[str, Any]]] | None = None,
        _backend: Any = None,
        **config: Any,
    ) -> None:
        n = _checks.num_envs(num_envs)
        parts = [(_checks.num_envs(k), _config_json({**config, **extra})) for k, extra in (mixed or [])]
        total = n + sum(k for k, _ in parts)
        bs = total if batch_size is None else _checks.integer("batch_size", batch_size, 1, total)
        if _backend is not None:
            self._native = _backend
        else:
            self._native = _NativeAsync(
                _task_id(task),
                action_mode,
                n,
                bs,
                _checks.integer("seed", seed, 0, _checks.MAX_SEED),
                _config_json(config),
                _checks.threads(threads),
                parts,
            )
        self.num_envs: int = self._native.num_envs
        self.batch_size: int = self._native.batch_size
        self.single_observation_space, self.single_action_space, self._spec = _spaces(self._native)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.batch_size)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.batch_size)
        self.task: str = self._spec["task"]
        self.action_mode: str = self._spec["action_mode"]
        self.obs_names: list[str] = self._spec["obs_names"]
        self.action_names: list[str] = self._spec["action_names"]
        self.reward_terms: list[str] = self._spec["reward_terms"]
        self._last_ids: np.ndarray | None = None
        self._seeded = False
        self._out: dict[str, np.ndarray] = {}

    def async_reset(self, seed: int | None = None) -> None:
        """Resets every env; their first observations arrive through :meth:`recv`. Without a
        seed the first reset draws one, later ones continue each env's stream."""
        seed = _checks.seed("seed", seed)
        if seed is None and not self._seeded:
            seed = int(np.random.SeedSequence().generate_state(2, dtype=np.uint64)[0] >> np.uint64(1))
        self._seeded = True
        self._native.async_reset(seed)

    def send(self, actions: Any, env_id: Any = None) -> None:
        """Queues one step for each env of ``env_id`` (default: the envs of the last
        :meth:`recv`) with its row of ``actions`` (shape ``(len(env_id), act_dim)``)."""
        if env_id is None:
            if self._last_ids is None:
                raise errors.InvalidInputError("invalid input `env_id`: nothing received yet; pass the env ids")
            ids = self._last_ids
        else:
            ids = np.asarray(env_id)
            if ids.ndim != 1 or not np.issubdtype(ids.dtype, np.integer):
                raise errors.InvalidInputError(
                    f"invalid input `env_id`: expected a 1-D array of integers, got {ids.dtype} of shape {ids.shape}"
                )
        a = _checks.actions(actions, (len(ids), self.single_action_space.shape[0]))
        self._native.send(a, np.ascontiguousarray(ids, dtype=np.int64))

    def recv(self) -> Step:
        """The ``batch_size`` envs that finished first: ``(obs, rewards, terminated, truncated,
        info)``, rows in the order they finished, ``info["env_id"]`` their ids (Gymnasium vector
        infos otherwise, each key with its ``_key`` mask)."""
        out = self._out = self._native.recv()
        self._last_ids = ids = out["env_id"]
        infos = _outputs.vector_infos(out, self.reward_terms, same_step=False)
        infos["env_id"] = ids
        return out["obs"], out["rewards"], out["terminated"], out["truncated"], infos

    def step(self, actions: Any, env_id: Any = None) -> Step:
        """:meth:`send` then :meth:`recv`."""
        self.send(actions, env_id)
        return self.recv()

    def reset(self, *, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """:meth:`async_reset` then :meth:`recv`: the first ``batch_size`` envs reset."""
        self.async_reset(seed)
        obs, _, _, _, info = self.recv()
        return obs, info

    def close(self) -> None:
        close = getattr(self._native, "close", None)
        if close is not None:
            close()

    def __repr__(self) -> str:
        return f"AsyncVecEnv({self.task!r}, num_envs={self.num_envs}, batch_size={self.batch_size})"


def make_async(
    env_id: str,
    num_envs: int,
    batch_size: int | None = None,
    **kwargs: Any,
) -> AsyncVecEnv:
    """``num_envs`` envs of ``env_id`` (``"quadmanip/Reach-v1"`` or ``"Reach-v1"``), returned
    ``batch_size`` at a time (default: all), stepped on ``threads`` Rust worker threads
    (default: one per core). Other keywords: ``action_mode``, ``seed`` and configuration
    overrides, as :func:`gymnasium.make_vec` takes them, and ``mixed``: more envs with further
    overrides, ``[(count, overrides), …]`` (same spaces; ids run on after the first
    ``num_envs``), e.g. ``mixed=[(64, {"physics_hz": 4000})]`` for a share of costlier envs."""
    return AsyncVecEnv(env_id, num_envs=num_envs, batch_size=batch_size, **kwargs)
