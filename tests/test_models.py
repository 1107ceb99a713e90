"""The shipped policies (models/, issue #12 item 6): each is complete, small, says how it was
trained, and runs on a fresh clone through the benchmark's loader without training."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
MODELS = sorted(p for p in (ROOT / "models").iterdir() if p.is_dir())


def test_there_are_shipped_models():
    assert len(MODELS) >= 6


@pytest.mark.parametrize("model", MODELS, ids=lambda p: p.name)
def test_a_shipped_model_is_complete_small_and_acts(model):
    from baselines.policies import Policy, rollout

    cfg = json.loads((model / "config.json").read_text())
    files = {p.name for p in model.iterdir()}
    assert {"model.zip", "config.json", "COMMAND", "train_summary.json"} <= files, files
    assert cfg["normalize"] == ("vecnormalize.pkl" in files)
    assert sum(p.stat().st_size for p in model.iterdir()) < 5 * 2**20
    # The name says what it is: <task>-<mode>[-<variant>], lower case.
    task, mode = cfg["task"], cfg["action_mode"]
    assert model.name.startswith(f"{task.split('-')[0].lower()}-{mode}"), (model.name, task, mode)
    command = (model / "COMMAND").read_text()
    assert f"--task {task}" in command and f"--action-mode {mode}" in command
    policy = Policy(str(model.relative_to(ROOT)), task, {})
    run = rollout(policy, 2, 0, {"episode_seconds": 1.0})
    assert run.pos_err.shape == (50, 2) and np.isfinite(run.pos_err).all()  # 1 s at 50 Hz, no failure


def test_rollouts_predict_on_one_torch_thread_and_restore_the_count():
    import torch

    from baselines import policies

    policy = policies.Policy("models/reach-dob-scratch", "Reach-v1", {})
    seen = []
    act = policy.act
    policy.act = lambda venv, obs: (seen.append(torch.get_num_threads()), act(venv, obs))[1]  # type: ignore[method-assign]
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        policies.rollout(policy, 2, 0, {"episode_seconds": 0.1})
        assert seen and set(seen) == {1}
        assert torch.get_num_threads() == 2
        with pytest.raises(RuntimeError), policies.one_torch_thread(policy):
            raise RuntimeError
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
