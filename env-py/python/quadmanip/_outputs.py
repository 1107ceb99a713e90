"""The infos of every interface, built in one place from the one dict of per-step outputs
that a batch returns (the core's ``STEP_COLUMNS``: ``quadmanip._native.step_columns()``),
whether the batch is in process or behind a server."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._native import episode_fields, step_columns, termination_reasons

TERMINATION_REASONS = tuple(termination_reasons())  # by wire code, from the core
EPISODE_FIELDS = tuple(episode_fields())  # columns of the episode_stats output, from the core
COLUMNS = tuple(name for name, _, _ in step_columns())

Outputs = dict[str, np.ndarray]


def reason(code: int) -> str | None:
    return TERMINATION_REASONS[code] if code >= 0 else None


def _stats_row(out: Outputs, i: int) -> dict[str, float]:
    return {k: float(v) for k, v in zip(EPISODE_FIELDS, out["episode_stats"][i])}


def single_info(out: Outputs, reward_terms: list[str]) -> dict[str, Any]:
    """The info of a single env's step (batch of one)."""
    info: dict[str, Any] = {
        "reward_terms": {k: float(v) for k, v in zip(reward_terms, out["reward_terms"][0])},
        "is_success": bool(out["success"][0]),
        "pos_err": float(out["pos_err"][0]),
        "ori_err": float(out["ori_err"][0]),
        "termination_reason": reason(int(out["termination_codes"][0])),
        "reference_action": out["reference_action"][0],
    }
    if out["terminated"][0] or out["truncated"][0]:
        info["episode_stats"] = _stats_row(out, 0)
    return info


_ONES: dict[int, np.ndarray] = {}


def _ones(n: int) -> np.ndarray:
    """A shared all-true mask of ``n`` (read-only: infos hand it out)."""
    m = _ONES.get(n)
    if m is None:
        m = _ONES[n] = np.ones(n, dtype=bool)
        m.flags.writeable = False
    return m


def vector_infos(out: Outputs, reward_terms: list[str], same_step: bool, reset: bool = False) -> dict[str, Any]:
    """Gymnasium vector-env infos (each key with its ``_key`` mask). Episode-end entries are
    built only on steps where an episode ended, so a step costs a few microseconds here."""
    ones = _ones(out["obs"].shape[0])
    infos: dict[str, Any] = {"reference_action": out["reference_action"], "_reference_action": ones}
    if reset:
        return infos
    terms = out["reward_terms"]
    infos["reward_terms"] = {k: terms[:, i] for i, k in enumerate(reward_terms)}
    infos["_reward_terms"] = ones
    infos["is_success"], infos["_is_success"] = out["success"], ones
    infos["pos_err"], infos["_pos_err"] = out["pos_err"], ones
    infos["ori_err"], infos["_ori_err"] = out["ori_err"], ones
    term = out["terminated"]
    ended = term | out["truncated"]
    if ended.any():
        if term.any():
            codes = out["termination_codes"]
            infos["termination_reason"] = np.array([reason(int(c)) or "" for c in codes], dtype=object)
            infos["_termination_reason"] = codes >= 0
        stats = out["episode_stats"]
        infos["episode_stats"] = {k: stats[:, i] for i, k in enumerate(EPISODE_FIELDS)}
        infos["_episode_stats"] = ended
        if same_step:
            has_final = out["has_final"]
            infos["final_obs"] = np.where(has_final[:, None], out["final_obs"], 0.0)
            infos["_final_obs"] = has_final
    if not same_step:
        was_reset = out["was_reset"]
        if was_reset.any():
            infos["autoreset"] = was_reset
            infos["_autoreset"] = was_reset
    return infos


def sb3_infos(out: Outputs) -> list[dict[str, Any]]:
    """SB3 infos: per env, with ``terminal_observation`` and ``TimeLimit.truncated`` where an
    episode ended (same-step reset)."""
    term, trunc = out["terminated"], out["truncated"]
    infos: list[dict[str, Any]] = [
        {"is_success": bool(s), "pos_err": float(p), "ori_err": float(o)}
        for s, p, o in zip(out["success"], out["pos_err"], out["ori_err"])
    ]
    for i in np.flatnonzero(term | trunc):
        infos[i]["terminal_observation"] = out["final_obs"][i]
        infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
        infos[i]["termination_reason"] = reason(int(out["termination_codes"][i]))
        infos[i]["episode_stats"] = _stats_row(out, int(i))
    return infos
