"""The paper's §5 scenario run in Rust (the ``Track-v1`` schedule) with DOB or FMRLC."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from . import _native


def paper_scenario(
    controller: str = "dob", *, noise: bool = True, seed: int = 0, log_hz: float = 100.0, gains: str = "tuned"
) -> tuple[dict[str, Any], np.ndarray, list[str]]:
    """Runs 70 s of the paper's scenario (150 g picked at 15 s, released at 55 s, the paper's
    measurement noise when ``noise``) with ``controller`` (``"dob"`` or ``"fmrlc"``) at 1 kHz.

    Returns ``(summary, log, columns)``: the per-segment and per-event summary (tracking
    errors, settling and recovery times, saturation counts, mean controller call time in ns),
    the log sampled at ``log_hz`` and the names of its columns (time, state, end-effector pose
    and target, the applied inputs ``F1..F4, tau1, tau2``, payload, ζ reference)."""
    summary, log, columns = _native.paper_scenario(controller, bool(noise), int(seed), float(log_hz), gains)
    return json.loads(summary), log, list(columns)


__all__ = ["paper_scenario"]
