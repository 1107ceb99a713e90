"""Behaviour-cloning warm start (DAgger) from the environment's reference action.

Every quadmanip env computes the analytic DOB controller's action for the state the agent
sees (``reference_actions()``). ``warm_start`` fits the policy's action mean to it by DAgger
(Ross et al., 2011): round 0 rolls out the reference itself, later rounds roll out the current
policy and label the states it visits with the reference, and the policy is refit on
everything collected so far. PPO then optimises the task reward from there (in the shipped
recipe with the teacher term of ``kickstart.py``, which keeps it from undoing the clone). The steps
spent here count as training steps (``model.num_timesteps``) and wall time.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import torch


def _mean_actions(policy, obs: torch.Tensor) -> torch.Tensor:
    return policy.get_distribution(obs).distribution.mean


def warm_start(
    model,
    venv,
    *,
    rounds: int = 4,
    steps_per_round: int = 50_000,
    epochs: int = 10,
    batch_size: int = 1024,
    learning_rate: float = 1e-3,
    log_std: float | None = -2.0,
    log=print,
) -> dict[str, Any]:
    """DAgger on ``venv`` (the training VecEnv stack; its base must offer
    ``reference_actions()``). Returns a summary (steps, final imitation loss, seconds)."""
    base = venv.unwrapped
    policy = model.policy
    n = venv.num_envs
    obs = venv.reset()
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    opt = torch.optim.Adam(
        [p for name, p in policy.named_parameters() if not name.startswith(("value_net", "log_std"))],
        lr=learning_rate,
    )
    t0 = time.monotonic()
    steps = 0
    loss_v = float("nan")
    for r in range(rounds):
        for _ in range(max(1, steps_per_round // n)):
            ref = np.asarray(base.reference_actions(), dtype=np.float32)
            xs.append(np.asarray(obs, dtype=np.float32).copy())
            ys.append(ref.copy())
            if r == 0:
                act = ref
            else:
                with torch.no_grad():
                    act = _mean_actions(policy, torch.as_tensor(obs, dtype=torch.float32)).numpy()
                act = np.clip(act, -1.0, 1.0)
            obs, _, _, _ = venv.step(act)
            steps += n
        x = torch.as_tensor(np.concatenate(xs))
        y = torch.as_tensor(np.concatenate(ys))
        policy.set_training_mode(True)
        for _ in range(epochs):
            perm = torch.randperm(len(x))
            for i in range(0, len(x), batch_size):
                idx = perm[i : i + batch_size]
                loss = torch.nn.functional.mse_loss(_mean_actions(policy, x[idx]), y[idx])
                opt.zero_grad()
                loss.backward()
                opt.step()
            loss_v = float(loss.detach())
        policy.set_training_mode(False)
        log(f"behaviour cloning: round {r + 1}/{rounds}, {len(x)} samples, imitation MSE {loss_v:.2e}")
    if log_std is not None and hasattr(policy, "log_std"):
        with torch.no_grad():
            policy.log_std.fill_(float(log_std))
    model.num_timesteps += steps
    return {
        "steps": steps,
        "samples": int(sum(len(a) for a in xs)),
        "imitation_mse": loss_v,
        "seconds": time.monotonic() - t0,
    }


def actor_parameters(policy):
    """The parameters that define the action distribution (not the value function)."""
    params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    if isinstance(getattr(policy, "log_std", None), torch.nn.Parameter):
        params.append(policy.log_std)
    return params


def set_actor_frozen(policy, frozen: bool) -> None:
    """Freezes (or unfreezes) the actor so PPO updates fit only the critic: after a warm start
    the value function knows nothing yet, and its first advantages would undo the cloning."""
    for p in actor_parameters(policy):
        p.requires_grad_(not frozen)
