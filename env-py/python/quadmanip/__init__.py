"""quadmanip: vectorised RL environments of the Quadrotor Manipulation System.

``import quadmanip`` registers ``quadmanip/Reach-v1``, ``quadmanip/PickPlace-v1`` and
``quadmanip/Track-v1`` with Gymnasium::

    import gymnasium as gym, quadmanip
    env = gym.make("quadmanip/Reach-v1", action_mode="dob", render_mode="rgb_array")
    venv = gym.make_vec("quadmanip/Reach-v1", num_envs=64, vectorization_mode="vector_entry_point")

SB3: :func:`quadmanip.sb3.make_vec_env`. Reference policy: :class:`DOBPolicy`. Kinematics and
dynamics for analysis: :class:`Model`.
"""

from __future__ import annotations

from . import errors  # noqa: F401  (first: the native module raises these classes)
from ._native import __version__, action_modes, default_config_json, task_ids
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

ENV_IDS = tuple(f"quadmanip/{t}" for t in task_ids())


def _register() -> None:
    import gymnasium as gym

    for task in task_ids():
        env_id = f"quadmanip/{task}"
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="quadmanip.env:QuadmanipEnv",
            vector_entry_point="quadmanip.env:QuadmanipVectorEnv",
            kwargs={"task": task},
            disable_env_checker=False,
        )


_register()

__all__ = [
    "ENV_IDS",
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
    "paper_scenario",
    "task_ids",
    "__version__",
]
