"""Ray RLlib: every quadmanip id as an RLlib env, in every EnvRunner, on every machine.

``import quadmanip.rllib`` registers each id of :func:`quadmanip.task_ids` (``"quadmanip/Reach-v1"``
and the short ``"Reach-v1"``) with Ray Tune's registry, which Ray ships to every worker process
of the cluster; an EnvRunner then builds the env without importing quadmanip itself::

    import quadmanip.rllib  # noqa: F401
    from ray.rllib.algorithms.ppo import PPOConfig

    config = (
        PPOConfig()
        .environment("quadmanip/Reach-v1", env_config={"action_mode": "dob"})
        .env_runners(num_env_runners=2, num_envs_per_env_runner=64, gym_env_vectorize_mode="vector_entry_point")
    )

With ``gym_env_vectorize_mode="vector_entry_point"`` each EnvRunner holds one native Rust batch
of ``num_envs_per_env_runner`` envs (:class:`~quadmanip.QuadmanipVectorEnv`); otherwise one
:class:`~quadmanip.QuadmanipEnv` per sub-env. ``env_config`` holds what ``gym.make_vec`` takes
(``action_mode``, ``seed``, configuration overrides) and, to step on servers instead,
``address`` (``"host:port"``, or a list: EnvRunner ``k`` uses entry ``k mod len``) with
``token`` / ``streaming`` / ``timeout`` as :func:`quadmanip.remote.make_vec` takes them.
"""

from __future__ import annotations

from functools import partial
from typing import Any

import gymnasium as gym

from ._native import task_ids
from .env import QuadmanipEnv, QuadmanipVectorEnv

_REMOTE_KEYS = ("token", "streaming", "timeout", "root_certificates")


def _address(ctx: Any, address: str | list[str]) -> str:
    if isinstance(address, str):
        return address
    k = int(getattr(ctx, "worker_index", 0))
    return address[k % len(address)]


def make_env(task: str, env_config: Any) -> gym.Env | gym.vector.VectorEnv:
    """The env RLlib asks for: a vector env when ``env_config`` carries ``num_envs`` (RLlib's
    ``vector_entry_point`` mode), else a single env; on a server when it carries ``address``."""
    kw = dict(env_config)
    num_envs = kw.pop("num_envs", None)
    address = kw.pop("address", None)
    if address is not None:
        from . import errors, remote

        if num_envs is None:
            raise errors.ConfigError(
                'invalid configuration: `address`: remote envs are vector envs; use gym_env_vectorize_mode="vector_entry_point"'
            )
        extra = {k: kw.pop(k) for k in _REMOTE_KEYS if k in kw}
        return remote.make_vec(_address(env_config, address), task, num_envs=num_envs, **extra, **kw)
    if num_envs is None:
        return QuadmanipEnv(task, **kw)
    return QuadmanipVectorEnv(task, num_envs=num_envs, **kw)


def register() -> list[str]:
    """Registers every id (full and short) with Ray Tune; returns them. Called on import."""
    from ray.tune.registry import register_env

    ids = []
    for task in task_ids():
        for env_id in (f"quadmanip/{task}", task):
            register_env(env_id, partial(make_env, task))
            ids.append(env_id)
    return ids


ENV_IDS = register()

__all__ = ["ENV_IDS", "make_env", "register"]
