"""Saved states for the env classes: ``get_state``/``set_state``, and pickling and
``copy.deepcopy`` through them (``Batch::state`` in the core: configuration, every env's
plant, simulator, controllers, generators, task and statistics, the auto-reset bookkeeping and
the last outputs)."""

from __future__ import annotations

from typing import Any

from . import _checks, errors
from ._native import VecEnv as _NativeVecEnv


class Snapshots:
    """Mixed into a class whose ``_native`` is a native ``VecEnv`` and ``_out`` its last
    outputs; ``_after_restore`` updates the class's own bookkeeping."""

    _native: Any
    _out: Any

    def _after_restore(self) -> None:
        pass

    def _local(self, what: str) -> _NativeVecEnv:
        if not isinstance(self._native, _NativeVecEnv):
            raise errors.QuadmanipError(f"{what} is not available for a remote env (it runs on the server)")
        return self._native

    def get_state(self) -> bytes:
        """Everything needed to continue bit for bit: the same actions after ``set_state``
        give the same rollout. A state is trusted input, like a pickle."""
        return self._local("get_state").get_state()

    def set_state(self, state: bytes) -> None:
        """Continues from ``get_state()`` of an env with the same configuration and size
        (mid-episode: no reset needed); on an error nothing changes."""
        native = self._local("set_state")
        native.set_state(_checks.state(state))
        self._out = native.outputs()
        self._after_restore()

    def __getstate__(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        d["_native"] = (self.get_state(), self._native.threads)
        return d

    def __setstate__(self, d: dict[str, Any]) -> None:
        d = dict(d)
        state, threads = d["_native"]
        d["_native"] = _NativeVecEnv.from_state(state, threads)
        self.__dict__.update(d)
