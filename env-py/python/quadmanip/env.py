"""Gymnasium environments over the Rust core.

``QuadmanipEnv`` is a single :class:`gymnasium.Env`; ``QuadmanipVectorEnv`` is the native Rust
batch as a :class:`gymnasium.vector.VectorEnv`. Both take the task id, ``action_mode``
(``"motor"``, ``"dob"``, ``"setpoint"`` or ``"residual"``) and configuration overrides as keyword arguments
whose names are the fields of the core's ``EnvConfig`` (``episode_seconds=5.0``,
``noise={"enabled": True}``, ``reward={"pos": 2.0}``, ...). Unknown or invalid fields raise
:class:`quadmanip.errors.ConfigError` naming the field.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.registration import EnvSpec
from gymnasium.error import ResetNeeded
from gymnasium.vector import AutoresetMode

from . import _checks, _outputs, errors
from ._native import VecEnv as _NativeVecEnv
from ._outputs import EPISODE_FIELDS, TERMINATION_REASONS  # noqa: F401  (re-exported)
from ._state import Snapshots


def _task_id(task: str) -> str:
    return task.split("/", 1)[1] if task.startswith("quadmanip/") else task


def _config_json(config: dict[str, Any]) -> str:
    try:
        return json.dumps(config)
    except TypeError as e:
        raise errors.ConfigError(f"configuration is not JSON-serialisable: {e}") from None


def _spaces(native: _NativeVecEnv) -> tuple[gym.spaces.Box, gym.spaces.Box, dict]:
    spec = json.loads(native.spec_json())
    low = np.asarray(spec["obs_low"], dtype=np.float32)
    high = np.asarray(spec["obs_high"], dtype=np.float32)
    obs = gym.spaces.Box(low, high, dtype=np.float32)
    act = gym.spaces.Box(-1.0, 1.0, shape=(spec["act_dim"],), dtype=np.float32)
    return obs, act, spec


class _Described:
    """The horizon and the resolved configuration of a class whose ``_native`` is a batch."""

    _native: Any
    _spec: dict

    @property
    def max_steps(self) -> int:
        """Agent steps per episode before truncation (``episode_seconds × control_hz``)."""
        return int(self._spec["max_steps"])

    @property
    def config(self) -> dict[str, Any]:
        """The resolved configuration: every field of the core's ``EnvConfig``."""
        return json.loads(self._native.config_json())


class QuadmanipEnv(_Described, Snapshots, gym.Env):
    """One QMS environment (a batch of one in Rust)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        task: str = "Reach-v1",
        action_mode: str = "dob",
        render_mode: str | None = None,
        render_width: int = 480,
        render_height: int = 360,
        **config: Any,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise errors.ConfigError(f"unknown render_mode {render_mode!r} (known: rgb_array)")
        self.render_mode = render_mode
        self._size = _checks.render_size(render_width, render_height)
        self._native = _NativeVecEnv(_task_id(task), action_mode, 1, 0, "disabled", _config_json(config))
        self.observation_space, self.action_space, self._spec = _spaces(self._native)
        self.task = self._spec["task"]
        self.action_mode = self._spec["action_mode"]
        self.obs_names: list[str] = self._spec["obs_names"]
        self.action_names: list[str] = self._spec["action_names"]
        self.reward_terms: list[str] = self._spec["reward_terms"]
        self.metadata = dict(self.metadata, render_fps=int(round(1.0 / self._spec["control_dt"])))
        self._needs_reset = True
        self._gym_spec: EnvSpec | None = None
        self._out = self._native.outputs()

    @property
    def spec(self) -> EnvSpec | None:
        return self._gym_spec

    @spec.setter
    def spec(self, value: EnvSpec | None) -> None:
        # gym.make sets the registered spec after construction; its horizon is this env's.
        self._gym_spec = None if value is None else dataclasses.replace(value, max_episode_steps=self.max_steps)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = _checks.seed("seed", seed)
        super().reset(seed=seed)
        if seed is None and self._needs_reset and not hasattr(self, "_seeded"):
            seed = int(self.np_random.integers(0, 2**63 - 1))
        self._seeded = True
        self._out = self._native.reset(seed=seed)
        self._needs_reset = False
        return self._out["obs"][0], {"reference_action": self._out["reference_action"][0]}

    def step(self, action):
        if self._needs_reset:
            raise ResetNeeded("step() before reset(): call reset() first")
        a = _checks.actions(action, (self.action_space.shape[0],))[None, :]
        out = self._out = self._native.step(a)
        info = _outputs.single_info(out, self.reward_terms)
        return out["obs"][0], float(out["rewards"][0]), bool(out["terminated"][0]), bool(out["truncated"][0]), info

    def reference_action(self) -> np.ndarray:
        """The analytic DOB controller's action for the current observation."""
        return self._out["reference_action"][0].copy()

    def _after_restore(self) -> None:
        self._needs_reset = False

    def render(self):
        if self.render_mode == "rgb_array":
            return self._native.render(0, *self._size)
        return None

    def close(self) -> None:
        pass


class QuadmanipVectorEnv(_Described, Snapshots, gym.vector.VectorEnv):
    """The native Rust batch as a Gymnasium vector env (``metadata["autoreset_mode"]``)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50, "autoreset_mode": AutoresetMode.NEXT_STEP}

    _MODES = {
        "next_step": AutoresetMode.NEXT_STEP,
        "same_step": AutoresetMode.SAME_STEP,
        "disabled": AutoresetMode.DISABLED,
    }

    def __init__(
        self,
        task: str = "Reach-v1",
        num_envs: int = 1,
        action_mode: str = "dob",
        autoreset_mode: str | AutoresetMode = "next_step",
        render_mode: str | None = None,
        render_width: int = 480,
        render_height: int = 360,
        threads: int | None = None,
        seed: int = 0,
        _backend: Any = None,
        **config: Any,
    ) -> None:
        config.pop("max_episode_steps", None)
        size = _checks.render_size(render_width, render_height)
        if isinstance(autoreset_mode, AutoresetMode):
            autoreset_mode = {v: k for k, v in self._MODES.items()}[autoreset_mode]
        if autoreset_mode not in self._MODES:
            raise errors.ConfigError(f"unknown autoreset_mode {autoreset_mode!r} (known: {', '.join(self._MODES)})")
        if render_mode is not None and render_mode != "rgb_array":
            raise errors.ConfigError(f"unknown render_mode {render_mode!r} (known: rgb_array)")
        if _backend is not None:
            # A batch elsewhere with the native interface (quadmanip.remote).
            self._native = _backend
        else:
            self._native = _NativeVecEnv(
                _task_id(task),
                action_mode,
                _checks.num_envs(num_envs),
                _checks.integer("seed", seed, 0, _checks.MAX_SEED),
                autoreset_mode,
                _config_json(config),
                _checks.threads(threads),
            )
        self.num_envs = self._native.num_envs
        self.single_observation_space, self.single_action_space, self._spec = _spaces(self._native)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.render_mode = render_mode
        self._size = size
        self.metadata = dict(
            self.metadata,
            autoreset_mode=self._MODES[autoreset_mode],
            render_fps=int(round(1.0 / self._spec["control_dt"])),
        )
        self.task = self._spec["task"]
        self.action_mode = self._spec["action_mode"]
        self.obs_names: list[str] = self._spec["obs_names"]
        self.action_names: list[str] = self._spec["action_names"]
        self.reward_terms: list[str] = self._spec["reward_terms"]
        self._seeded = False
        self._same_step = self.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
        self._out = self._native.outputs()

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        mask = None
        if options and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=bool)
            if mask.shape != (self.num_envs,):
                raise errors.InvalidInputError(
                    f"invalid input `reset_mask`: expected shape ({self.num_envs},), got {mask.shape}"
                )
        if isinstance(seed, (list, tuple)):
            if any(s is not None for s in seed[1:]) or len(seed) != self.num_envs:
                raise errors.InvalidInputError("invalid input `seed`: pass one int; env i then draws from (seed, i)")
            seed = seed[0]
        seed = _checks.seed("seed", seed)
        if seed is None and not self._seeded:
            seed = int(np.random.SeedSequence().generate_state(2, dtype=np.uint64)[0] >> np.uint64(1))
        self._seeded = True
        out = self._out = self._native.reset(seed=seed, mask=mask)
        return out["obs"], _outputs.vector_infos(out, self.reward_terms, self._same_step, reset=True)

    def step(self, actions):
        if not self._seeded:
            raise ResetNeeded("step() before reset(): call reset() first")
        a = _checks.actions(actions, (self.num_envs, self.single_action_space.shape[0]))
        out = self._out = self._native.step(a)
        infos = _outputs.vector_infos(out, self.reward_terms, self._same_step)
        return out["obs"], out["rewards"], out["terminated"], out["truncated"], infos

    def reference_actions(self) -> np.ndarray:
        """The analytic DOB controller's actions for the current observations (num_envs, act_dim);
        in ``residual`` mode zero (the DOB alone), or with ``actions.residual_reference_load`` that
        load's feed-forward."""
        return self._out["reference_action"].copy()

    def _after_restore(self) -> None:
        self._seeded = True

    @property
    def last_outputs(self) -> dict[str, np.ndarray]:
        """Every per-step output of the last step or reset (``quadmanip._native.step_columns()``)."""
        return self._out

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        return tuple(self._native.render(i, *self._size) for i in range(self.num_envs))

    def render_env(self, index: int = 0) -> np.ndarray:
        """One env's frame (height, width, 3)."""
        return self._native.render(index, *self._size)

    def close_extras(self, **kwargs: Any) -> None:
        # Also runs from __del__ of an env whose constructor failed (before `_native`).
        close = getattr(getattr(self, "_native", None), "close", None)
        if close is not None:
            close()


def _registered(registered: str, cls: type, kwargs: dict[str, Any]) -> Any:
    """The env of a registered id: a ``task`` keyword may only repeat the id's task."""
    task = kwargs.pop("task", registered)
    if not isinstance(task, str) or _task_id(task) != registered:
        raise errors.ConfigError(
            f"invalid configuration: `task`: quadmanip/{registered} is {registered}, not {task!r} "
            f"(use the other task's id instead)"
        )
    return cls(registered, **kwargs)


def make_registered_env(registered: str, **kwargs: Any) -> QuadmanipEnv:
    """Entry point of ``gymnasium.make("quadmanip/<task>")``."""
    return _registered(registered, QuadmanipEnv, kwargs)


def make_registered_vector_env(registered: str, **kwargs: Any) -> QuadmanipVectorEnv:
    """Entry point of ``gymnasium.make_vec("quadmanip/<task>", vectorization_mode="vector_entry_point")``."""
    return _registered(registered, QuadmanipVectorEnv, kwargs)
