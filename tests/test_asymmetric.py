"""The asymmetric actor-critic (``critic_only`` over the env's ``observation.privileged``): the
actor's action never depends on the critic-only entries, the critic's value does, and a run
trained with it saves, reloads and evaluates as its own class."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from cli_runner import cli
from stable_baselines3 import PPO

import quadmanip.sb3
from baselines.asymmetric import AsymmetricActorCriticPolicy


def test_the_actor_ignores_critic_only_entries_and_the_critic_reads_them():
    venv = quadmanip.sb3.make_vec_env(
        "quadmanip/PickPlace-v1", 2, action_mode="residual", observation={"privileged": True}
    )
    names = list(venv._spec["obs_names"])
    hidden = [k for k, n in enumerate(names) if n.startswith("priv_")]
    assert len(hidden) == 31 and hidden == list(range(len(names) - 31, len(names)))
    model = PPO(
        AsymmetricActorCriticPolicy,
        venv,
        seed=0,
        device="cpu",
        policy_kwargs={"net_arch": [32, 32], "critic_only": hidden},
    )
    obs = venv.reset()
    other = obs.copy()
    other[:, hidden] = np.random.default_rng(0).uniform(-1, 1, size=(2, 31)).astype(np.float32)
    a, _ = model.predict(obs, deterministic=True)
    b, _ = model.predict(other, deterministic=True)
    assert np.array_equal(a, b)
    with torch.no_grad():
        va = model.policy.predict_values(torch.as_tensor(obs))
        vb = model.policy.predict_values(torch.as_tensor(other))
    assert not torch.equal(va, vb)
    # A visible entry moves the action.
    moved = obs.copy()
    moved[:, 0] += 1.0
    c, _ = model.predict(moved, deterministic=True)
    assert not np.array_equal(a, c)
    venv.close()
    with pytest.raises(ValueError, match="critic_only"):
        PPO(AsymmetricActorCriticPolicy, quadmanip.sb3.make_vec_env("quadmanip/Reach-v1", 1), device="cpu")


def test_a_run_with_a_privileged_critic_trains_reloads_and_evaluates(tmp_path):
    hp = tmp_path / "hp.toml"
    hp.write_text(
        "[ppo.default]\nnum_envs = 4\nn_steps = 64\nbatch_size = 128\nn_epochs = 1\n"
        'critic_only = ["priv_*"]\nenv = { observation = { privileged = true } }\n'
        "policy_kwargs = { net_arch = [32, 32] }\n"
    )
    out = tmp_path / "run"
    r = cli(
        "train",
        "--task",
        "Reach-v1",
        "--action-mode",
        "motor",
        "--timesteps",
        "512",
        "--no-progress",
        "--hyperparams",
        str(hp),
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["critic_only"] == ["priv_*"]
    model = PPO.load(str(out / "model.zip"), device="cpu")
    assert isinstance(model.policy, AsymmetricActorCriticPolicy)
    n = len(cfg["env_spec"]["obs_names"])
    assert model.policy.critic_only == list(range(n - 31, n))
    r = cli("evaluate", "--policy", str(out), "--episodes", "2", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["results"][0]["episodes"] == 2
