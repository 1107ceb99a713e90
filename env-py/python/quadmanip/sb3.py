"""A native Stable-Baselines3 ``VecEnv`` over the Rust batch.

SB3's same-step reset semantics: when an env's episode ends, ``step_wait`` returns the first
observation of its next episode, and the last one in ``infos[i]["terminal_observation"]``;
``infos[i]["TimeLimit.truncated"]`` is true when it ended by the time limit only. Works under
``VecNormalize`` and ``VecMonitor``.

``stagger`` spreads the envs over the phases of an episode at every ``reset()``. Without it
every env of a batch starts together and, where episodes run their full horizon, stays in
step: on a task with a fixed schedule (``Track-v1``: the pick at 15 s, the release at 55 s) a
PPO rollout of 256 steps then holds the pick for all envs or for none, and the updates between
the events see none of it. With ``stagger="reference"`` (or ``"zero"``) ``reset()`` flies
the batch for up to one horizon with the env's reference action (or the zero action, for a
learner that must never see the DOB act) and resets env ``i`` after ``⌊i·H/N⌋`` of those
steps: env ``i`` then starts learning ``⌊(N−1)·H/N⌋ − ⌊i·H/N⌋`` steps into an episode, the
last env at its start. Deterministic for a seed, like everything else.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from . import _checks, _outputs, errors
from ._native import VecEnv as _NativeVecEnv
from ._state import Snapshots
from .env import _config_json, _spaces, _task_id


class QuadmanipSB3VecEnv(Snapshots, VecEnv):
    """``num_envs`` QMS environments stepped in Rust, as an SB3 ``VecEnv``."""

    def __init__(
        self,
        task: str = "Reach-v1",
        num_envs: int = 1,
        action_mode: str = "dob",
        seed: int = 0,
        render_mode: str | None = None,
        render_width: int = 480,
        render_height: int = 360,
        threads: int | None = None,
        stagger: str | None = None,
        _backend: Any = None,
        **config: Any,
    ) -> None:
        if stagger not in STAGGER:
            raise errors.ConfigError(f"unknown stagger {stagger!r} (known: {', '.join(map(repr, STAGGER))})")
        self._stagger = stagger
        if render_mode is not None and render_mode != "rgb_array":
            raise errors.ConfigError(f"unknown render_mode {render_mode!r} (known: rgb_array)")
        if _backend is not None:
            if _backend.autoreset != "same_step":
                raise errors.ConfigError("an SB3 VecEnv needs a same_step batch")
            self._native = _backend
        else:
            self._native = _NativeVecEnv(
                _task_id(task),
                action_mode,
                _checks.num_envs(num_envs),
                _checks.integer("seed", seed, 0, _checks.MAX_SEED),
                "same_step",
                _config_json(config),
                _checks.threads(threads),
            )
        obs_space, act_space, self._spec = _spaces(self._native)
        self.render_mode = render_mode
        self._size = _checks.render_size(render_width, render_height)
        self.task = self._spec["task"]
        self.action_mode = self._spec["action_mode"]
        self._attrs: dict[str, list[Any]] = {}
        self._actions: np.ndarray | None = None
        self._next_seed: int | None = _checks.integer("seed", seed, 0, _checks.MAX_SEED)
        self._out = self._native.outputs()
        super().__init__(self._native.num_envs, obs_space, act_space)

    # -- core API ---------------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else self._next_seed
        seed = _checks.seed("seed", seed)
        self._next_seed = None
        self._out = self._native.reset(seed=seed)
        if self._stagger is not None:
            self._out = self._staggered()
        self._reset_seeds()
        self._reset_options()
        return self._out["obs"]

    def _staggered(self) -> Any:
        """Flies the just-reset batch so that env ``i`` is ``⌊(N−1)·H/N⌋ − ⌊i·H/N⌋`` steps into
        an episode (module docstring); returns the outputs of the last step or reset."""
        n, horizon = self.num_envs, int(self._spec["max_steps"])
        starts = (np.arange(n, dtype=np.int64) * horizon) // n
        zero = np.zeros((n, int(self._spec["act_dim"])), dtype=np.float32)
        out = self._out
        last = int(starts[-1])
        for t in range(last + 1):
            if t > 0 and (mask := starts == t).any():
                out = self._native.reset(seed=None, mask=mask)
            if t < last:
                act = out["reference_action"] if self._stagger == "reference" else zero
                out = self._native.step(np.ascontiguousarray(act, dtype=np.float32))
        return out

    def _after_restore(self) -> None:
        self._next_seed = None
        self._actions = None

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = _checks.actions(actions, (self.num_envs, int(self._spec["act_dim"])))

    def step_wait(self):
        if self._actions is None:
            raise errors.InvalidInputError("invalid input `actions`: step_async was not called")
        out = self._out = self._native.step(self._actions)
        self._actions = None
        dones = out["terminated"] | out["truncated"]
        return out["obs"], out["rewards"].astype(np.float32), dones, _outputs.sb3_infos(out)

    def close(self) -> None:
        close = getattr(self._native, "close", None)
        if close is not None:
            close()

    # -- attributes and methods -------------------------------------------------------------
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        if isinstance(indices, int):
            return [indices]
        return list(indices)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = self._indices(indices)
        if attr_name in self._attrs:
            return [self._attrs[attr_name][i] for i in idx]
        shared = {
            "render_mode": self.render_mode,
            "task": self.task,
            "action_mode": self.action_mode,
            "observation_space": self.observation_space,
            "action_space": self.action_space,
            "obs_names": self._spec["obs_names"],
            "action_names": self._spec["action_names"],
            "reward_terms": self._spec["reward_terms"],
            "spec": None,
        }
        if attr_name not in shared:
            raise AttributeError(f"quadmanip envs have no attribute {attr_name!r}")
        return [shared[attr_name] for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        store = self._attrs.setdefault(attr_name, [None] * self.num_envs)
        for i in self._indices(indices):
            store[i] = value

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        idx = self._indices(indices)
        if method_name == "render":
            return [self._native.render(i, *self._size) for i in idx]
        if method_name == "reference_action":
            ref = self._out["reference_action"]
            return [ref[i].copy() for i in idx]
        raise AttributeError(f"quadmanip envs have no method {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        return [self._native.render(i, *self._size) for i in range(self.num_envs)]

    def reference_actions(self) -> np.ndarray:
        """The analytic DOB controller's actions for the current observations."""
        return self._out["reference_action"].copy()

    @property
    def last_outputs(self) -> dict[str, np.ndarray]:
        """Every per-step output of the last step or reset (``quadmanip._native.step_columns()``)."""
        return self._out


STAGGER = (None, "reference", "zero")


def make_vec_env(env_id: str = "quadmanip/Reach-v1", num_envs: int = 1, **kwargs: Any) -> QuadmanipSB3VecEnv:
    """``num_envs`` envs of ``env_id`` (``quadmanip/Reach-v1`` or ``Reach-v1``) as an SB3 VecEnv."""
    return QuadmanipSB3VecEnv(task=env_id, num_envs=num_envs, **kwargs)


__all__ = ["QuadmanipSB3VecEnv", "make_vec_env"]
