"""Argument checks at the Python boundary, written once: every constructor and method of the
package validates its numbers and arrays here, and a bad one is a ``ConfigError`` (a
constructor argument) or an ``InvalidInputError`` (a call's argument) naming it — never an
``OverflowError`` from the binding, a silent truncation (``num_envs=2.5``) or a reshape
that scrambles actions."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import errors

MAX_ENVS = 1 << 20
MAX_SEED = (1 << 64) - 1
MAX_RENDER = 4096


def _fail(error: type[errors.QuadmanipError], name: str, reason: str) -> errors.QuadmanipError:
    what = f"invalid configuration: `{name}`" if issubclass(error, errors.ConfigError) else f"invalid input `{name}`"
    err = error(f"{what}: {reason}")
    err.field = name
    return err


def integer(name: str, value: Any, lo: int, hi: int, error: type[errors.QuadmanipError] = errors.ConfigError) -> int:
    """``value`` as an int in ``lo..=hi``; bools, floats and strings are refused."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise _fail(error, name, f"must be an integer, got {value!r}")
    v = int(value)
    if not lo <= v <= hi:
        raise _fail(error, name, f"must be in {lo}..={hi}, got {v}")
    return v


def seed(name: str, value: Any, error: type[errors.QuadmanipError] = errors.InvalidInputError) -> int | None:
    """A seed: None, or an integer in ``0..=2**64 - 1``."""
    return None if value is None else integer(name, value, 0, MAX_SEED, error)


def num_envs(value: Any) -> int:
    return integer("num_envs", value, 1, MAX_ENVS)


def threads(value: Any) -> int | None:
    return None if value is None else integer("threads", value, 1, 1024)


def render_size(width: Any, height: Any) -> tuple[int, int]:
    return integer("render_width", width, 1, MAX_RENDER), integer("render_height", height, 1, MAX_RENDER)


def actions(value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a C-contiguous float32 array of exactly ``shape`` (no reshaping)."""
    try:
        a = np.asarray(value, dtype=np.float32)
    except (TypeError, ValueError) as e:
        raise _fail(errors.InvalidInputError, "actions", f"not numeric: {e}") from None
    if a.shape != shape:
        raise _fail(errors.InvalidInputError, "actions", f"expected shape {shape}, got {a.shape}")
    return np.ascontiguousarray(a)


def state(value: Any) -> bytes:
    """A saved state: what ``get_state()`` returned (bytes-like)."""
    if not isinstance(value, (bytes, bytearray, memoryview)):
        raise _fail(errors.InvalidInputError, "state", f"must be bytes from get_state(), got {type(value).__name__}")
    return bytes(value)
