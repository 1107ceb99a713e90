"""Reward shaping for training (the environment's own reward is left as it is).

``PrecisionBonus`` adds, every step, ``w·(exp(−e_p/s_p) + exp(−e_o/s_o))/2`` from the
position and orientation errors the env reports in ``info`` (``pos_err`` in m, ``ori_err`` in
rad): a bonus that only pays close to the goal, where the env's linear error terms change too
little for PPO's noisy advantage estimates to notice. So that finishing early never costs the
bonus it would have kept collecting, an episode that ends in success is also paid ``w`` for
every step it had left. Evaluation is unaffected: success is the task's own criterion.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper


class PrecisionBonus(VecEnvWrapper):
    def __init__(self, venv, max_steps: int, weight: float = 1.0, pos_scale: float = 0.02, ori_scale: float = 0.087):
        super().__init__(venv)
        if not (weight >= 0 and pos_scale > 0 and ori_scale > 0 and max_steps > 0):
            raise ValueError("shaping: weight >= 0, pos_scale > 0, ori_scale > 0 required")
        self.max_steps = int(max_steps)
        self.weight = float(weight)
        self.pos_scale = float(pos_scale)
        self.ori_scale = float(ori_scale)

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rew, dones, infos = self.venv.step_wait()
        rew = np.asarray(rew, dtype=np.float64).copy()
        for i, info in enumerate(infos):
            # On the step an episode ends, pos_err/ori_err describe its last state.
            ep, eo = info.get("pos_err"), info.get("ori_err")
            if ep is None or eo is None:
                continue
            rew[i] += self.weight * 0.5 * (np.exp(-ep / self.pos_scale) + np.exp(-eo / self.ori_scale))
            if dones[i] and info.get("termination_reason") == "success":
                left = self.max_steps - int(info["episode_stats"]["length"])
                rew[i] += self.weight * max(left, 0)
        return obs, rew.astype(np.float32), dones, infos
