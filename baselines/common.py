"""Shared helpers of the baselines CLIs: task ids, hyperparameters, clear argument errors."""

from __future__ import annotations

import json
import platform
import sys
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn

import quadmanip

HYPERPARAMS = Path(__file__).with_name("hyperparams.toml")
ALGOS = ("ppo", "sac")
ACTION_MODES = ("motor", "dob", "setpoint", "residual")


class UsageError(Exception):
    """A command-line argument is wrong; the message names it and what is accepted."""


def fail(prog: str, err: Exception) -> NoReturn:
    print(f"{prog}: error: {err}", file=sys.stderr)
    raise SystemExit(2)


def cli_main(prog: str, parse_args: Callable[[Any], Any], run: Callable[[Any], int], argv: list[str] | None) -> int:
    """Parses ``argv`` and runs; a UsageError becomes ``prog: error: …`` and exit status 2."""
    args = parse_args(argv)
    try:
        return run(args)
    except UsageError as e:
        fail(prog, e)


def json_object(flag: str, text: str) -> dict[str, Any]:
    """The JSON object given to ``flag`` (e.g. ``--set``), or a UsageError naming it."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise UsageError(f"{flag}: not a JSON object: {e}") from None
    if not isinstance(value, dict):
        raise UsageError(f"{flag}: must be a JSON object")
    return value


def task_name(task: str) -> str:
    """``quadmanip/Reach-v1`` or ``Reach-v1`` -> ``Reach-v1``; anything else is a UsageError."""
    known = list(quadmanip.task_ids())
    short = task.removeprefix("quadmanip/")
    if short not in known:
        raise UsageError(f"--task: unknown task {task!r} (known: {', '.join(known)}, with or without 'quadmanip/')")
    return short


def action_mode(mode: str) -> str:
    if mode not in ACTION_MODES:
        raise UsageError(f"--action-mode: unknown action mode {mode!r} (known: {', '.join(ACTION_MODES)})")
    return mode


def load_hyperparams(
    algo: str,
    task: str,
    mode: str,
    path: Path = HYPERPARAMS,
    known: tuple[str, ...] = ALGOS,
    variant: str | None = None,
) -> dict[str, Any]:
    """Hyperparameters for ``algo`` (one of ``known``) on ``task`` in ``mode``: the
    ``[algo.default]`` table, then ``[algo."Task"]``, then ``[algo."Task".mode]``, then with
    ``variant`` the ``[algo."Task".mode.variants.NAME]`` table (later tables override earlier
    ones; a variant is another recipe for the same task and mode)."""
    if algo not in known:
        raise UsageError(f"--algo: unknown algorithm {algo!r} (known: {', '.join(known)})")
    try:
        table = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise UsageError(f"--hyperparams: no such file {str(path)!r}") from None
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"--hyperparams: {path} is not valid TOML: {e}") from None
    algo_t = table.get(algo, {})
    out: dict[str, Any] = dict(algo_t.get("default", {}))
    task_t = algo_t.get(task, {})
    # Inside a task table, a sub-table named after an action mode holds that mode's overrides.
    out.update({k: v for k, v in task_t.items() if k not in ACTION_MODES})
    mode_t = task_t.get(mode, {})
    if not isinstance(mode_t, dict):
        raise UsageError(f'--hyperparams: [{algo}."{task}".{mode}] must be a table')
    variants = mode_t.get("variants", {})
    out.update({k: v for k, v in mode_t.items() if k != "variants"})
    if variant is not None:
        if not isinstance(variants, dict) or not isinstance(variants.get(variant), dict):
            names = sorted(variants) if isinstance(variants, dict) else []
            raise UsageError(
                f"--variant: no recipe {variant!r} for {algo} on {task} in {mode} mode "
                f"(known: {', '.join(names) or 'none'})"
            )
        out.update(variants[variant])
    return out


def versions() -> dict[str, str]:
    import gymnasium
    import numpy
    import stable_baselines3
    import torch

    return {
        "python": platform.python_version(),
        "quadmanip": getattr(quadmanip, "__version__", "?"),
        "stable_baselines3": stable_baselines3.__version__,
        "gymnasium": gymnasium.__version__,
        "torch": torch.__version__,
        "numpy": numpy.__version__,
        "machine": f"{platform.machine()}, {__import__('os').cpu_count()} cores",
        # The same command trains other weights under another torch or on another CPU (session
        # 22: the demo against models/reach-dob-scratch, trained under torch 2.15).
        "cpu": cpu_model(),
    }


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The CPU's model name with its family, model and stepping (Linux: /proc/cpuinfo; a
    virtual machine's name alone, such as "AMD EPYC", does not tell two generations apart),
    else what `platform` knows."""
    try:
        fields: dict[str, str] = {}
        for line in cpuinfo.read_text().splitlines():
            if not line.strip():
                break  # the first processor's block is enough
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
        if "model name" in fields:
            names = {"cpu family": "family", "model": "model", "stepping": "stepping"}
            ids = ", ".join(f"{short} {fields[k]}" for k, short in names.items() if k in fields)
            return fields["model name"] + (f" ({ids})" if ids else "")
    except OSError:
        pass
    return platform.processor() or "?"


def jsonable(x: Any) -> Any:
    """``x`` as strict JSON values: NaN and inf as null, numpy scalars as Python numbers."""
    import math

    import numpy as np

    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2, sort_keys=True) + "\n")
