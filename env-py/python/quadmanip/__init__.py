"""quadmanip: vectorised RL environments of the Quadrotor Manipulation System.

``import quadmanip`` registers ``quadmanip/Reach-v1``, ``quadmanip/PickPlace-v1``,
``quadmanip/Track-v1`` and ``quadmanip/Trajectory-v0`` with Gymnasium (every id of
:func:`task_ids`)::

    import gymnasium as gym, quadmanip
    env = gym.make("quadmanip/Reach-v1", action_mode="dob", render_mode="rgb_array")
    venv = gym.make_vec("quadmanip/Reach-v1", num_envs=64, vectorization_mode="vector_entry_point")

EnvPool-style asynchronous stepping (``send``/``recv``): :func:`make_async`. SB3:
:func:`quadmanip.sb3.make_vec_env`. Reference policy: :class:`DOBPolicy`. Kinematics and
dynamics for analysis: :class:`Model`.
"""

from __future__ import annotations

from typing import NamedTuple

from . import errors  # noqa: F401  (first: the native module raises these classes)
from ._native import __version__, action_modes, default_config_json, task_ids
from ._native import observation_layout as _native_layout
from .asynchronous import AsyncVecEnv, make_async
from .env import QuadmanipEnv, QuadmanipVectorEnv
from .errors import (
    ConfigError,
    InvalidInputError,
    QuadmanipError,
    QuadmanipIOError,
    SimulationError,
    UnreachableError,
)
from .model import Model
from .policy import DOBPolicy
from .scenario import paper_scenario


class ObservationEntry(NamedTuple):
    """One observation entry before the previous action: its name and meaning (with unit)."""

    name: str
    meaning: str


def observation_layout() -> list[ObservationEntry]:
    """The observation layout declared in the core (``OBS_LAYOUT``); the bounds of each entry
    depend on the configuration and are in the env's ``observation_space``."""
    return [ObservationEntry(n, m) for n, m in _native_layout()]


ENV_IDS = tuple(f"quadmanip/{t}" for t in task_ids())


def _register() -> None:
    from functools import partial

    import gymnasium as gym

    from .env import make_registered_env, make_registered_vector_env

    for task in task_ids():
        env_id = f"quadmanip/{task}"
        if env_id in gym.registry:
            continue
        # Each id builds its own task only: a `task=` keyword naming another is an error.
        gym.register(
            id=env_id,
            entry_point=partial(make_registered_env, task),
            vector_entry_point=partial(make_registered_vector_env, task),
            disable_env_checker=False,
        )


_register()

__all__ = [
    "ENV_IDS",
    "AsyncVecEnv",
    "make_async",
    "Model",
    "QuadmanipEnv",
    "QuadmanipVectorEnv",
    "DOBPolicy",
    "QuadmanipError",
    "ConfigError",
    "InvalidInputError",
    "UnreachableError",
    "SimulationError",
    "QuadmanipIOError",
    "action_modes",
    "default_config_json",
    "observation_layout",
    "ObservationEntry",
    "paper_scenario",
    "task_ids",
    "__version__",
]
