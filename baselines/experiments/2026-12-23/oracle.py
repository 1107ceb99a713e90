"""What a correction that knows the object's load could cut of PickPlace-v1's pick and release
peaks (session 27): a scripted residual, not a learned one, on the benchmark's episodes.

``python baselines/experiments/2026-12-23/oracle.py MASS SIGN WINDOW_S SETTLE_S FORM [sigma |
sigma-release]`` (from the repo root; session 27 ran ``true|0.125 1 2 0.3|2.0 ff
[sigma|sigma-release]``). For ``WINDOW_S`` after the grasp and after the release the ζ
correction (``residual`` mode, bounded by the PickPlace recipe's ``residual_scale``) is

- ``FORM = ff``: the object's load step as the DOB alone takes it up (eq. 21 with the plant
  following q̈_des: the estimate approaches the load as ``1 − e^(−g_k·t)``), the part it still
  lacks at the middle of the coming agent step, as an acceleration through the DOB's nominal
  inertias: ``SIGN·ΔG_k(q)/M_n,k·e^(−g_k·t)`` after the grasp, and minus the load held just
  before the release after it;
- ``FORM = dis``: ``SIGN·(ΔG_k(q)/M_n,k − s_k·atanh(dis_k))``, the load less the DOB's observed
  estimate (``observation.dob_disturbance``), which also takes off what the DOB holds of the
  arm's own dynamics (worse: +18 % / +21 %).

``ΔG`` is the gravity load of ``MASS`` kg at the end effector at the measured pose (``true``:
the episode's object, read from the privileged observation; a number: that mass in every
episode, what a policy that cannot see the mass might assume). ``sigma``: its body torques
(roll and pitch of ``ΔG``) are fed forward the same way through the attitude channels
(``actions.residual_sigma_scale = [50, 50]``, ``g_σ``) after the grasp, ``sigma-release``
after both events. Zero outside the windows. Prints the DOB's and the script's pick and
release peaks (mm; the benchmark's definitions: 2 s from the grasp with the goal held there,
from the release to the episode's end) over 100 held-out episodes (evaluation stream, seed 0),
with the reference waiting ``SETTLE_S`` within its tolerance before it closes or opens the
gripper (the benchmark's 0.3 s; 2 s: the events after the approach has settled).
"""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))
import quadmanip  # noqa: E402
from baselines.benchmark import full_horizon  # noqa: E402
from baselines.policies import deep_merge  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from teacher import peaks  # noqa: E402

MASS = sys.argv[1] if len(sys.argv) > 1 else "true"
SIGN = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
WINDOW = float(sys.argv[3]) if len(sys.argv) > 3 else 2.0
SETTLE = float(sys.argv[4]) if len(sys.argv) > 4 else 0.3
FORM = sys.argv[5] if len(sys.argv) > 5 else "ff"
assert FORM in ("ff", "dis"), FORM
# ``sigma``: the load's body torques (φ, θ of ΔG) fed forward too, through the attitude
# channels (`actions.residual_sigma_scale`), as the σ loop's DOB would take them up.
SIGMA = "sigma" in sys.argv[6:] or "sigma-release" in sys.argv[6:]
SIGMA_SCALE = np.array([50.0, 50.0])
N = 100
SCALE = np.array([0.5, 0.5, 4.0, 0.5, 100.0, 200.0])
S_DIS = np.array([2.0, 2.0, 2.0, 100.0, 100.0, 100.0])
ZETA = [0, 1, 2, 5, 6, 7]

over = deep_merge(
    full_horizon("PickPlace-v1"),
    {
        "pick_place": {"carry_delay": 2.0, "reference_settle_time": SETTLE},
        "observation": {"dob_disturbance": [2.0, 100.0], "privileged": True},
        "actions": {
            "residual_scale": SCALE.tolist(),
            **({"residual_sigma_scale": SIGMA_SCALE.tolist()} if SIGMA else {}),
        },
        "seed_stream": "eval",
    },
)


def run(scripted: bool) -> tuple[float, float]:
    env = quadmanip.QuadmanipVectorEnv("PickPlace-v1", num_envs=N, action_mode="residual", seed=0, **over)
    model = quadmanip.Model()  # the nominal plant, the benchmark's (full_horizon)
    gains = json.loads(quadmanip.default_config_json("PickPlace-v1", "residual"))["gains"]
    mn, g = np.array(gains["mn_zeta"]), np.array(gains["g_zeta"])
    gs, mns = np.array(gains["g_sigma"]), np.array(gains["mn_sigma"])
    load = np.zeros((N, 8))
    na = 8 if SIGMA else 6
    ix = {n: i for i, n in enumerate(env.obs_names)}
    obs, _ = env.reset(seed=0)
    dt = env._spec["control_dt"]
    T = int(env._spec["max_steps"])
    held_prev = np.zeros(N, bool)
    since = np.full(N, np.inf)
    errs, helds = [], []
    for _ in range(T):
        a = np.zeros((N, na), np.float32)
        if scripted:
            # The load held, at the current pose, for every env that holds the object (what
            # the DOB holds at a release).
            for i in np.flatnonzero((since < WINDOW) | (obs[:, ix["payload_held"]] > 0.5)):
                o = obs[i]
                psi = np.arctan2(o[ix["sin_psi"]], o[ix["cos_psi"]])
                q = np.array(
                    [o[ix[k]] for k in ("X", "Y", "Z", "phi", "theta")] + [psi, o[ix["theta1"]], o[ix["theta2"]]]
                )
                held = o[ix["payload_held"]] > 0.5
                if MASS == "true":
                    m = 0.2 * np.arctanh(min(float(o[ix["priv_payload"]]), 0.999999)) if held else 0.0
                else:
                    m = float(MASS) if held else 0.0
                dg8 = model.bias_forces(q, np.zeros(8), m) - model.bias_forces(q, np.zeros(8), 0.0)
                dg = dg8[ZETA]
                if since[i] >= WINDOW:
                    load[i] = np.concatenate([dg, dg8[[3, 4]]])
                    continue
                if FORM == "ff":
                    # The payload's load step as the DOB takes it up alone (eq. 21 with the
                    # plant following q̈_des: τ̂ → ΔG at the rate g), what it lacks at the
                    # middle of the coming agent step; at the release the load it still holds.
                    if held:
                        load[i] = np.concatenate([dg, dg8[[3, 4]]])
                    sgn = SIGN * (1.0 if held else -1.0)
                    t_mid = since[i] + dt / 2
                    res = sgn * load[i, :6] / mn * np.exp(-g * t_mid)
                    if SIGMA and (held or "sigma-release" in sys.argv[6:]):
                        rs = sgn * load[i, 6:] / mns * np.exp(-gs * t_mid)
                        a[i, 6:] = np.clip(rs / SIGMA_SCALE, -1.0, 1.0)
                else:
                    dis = np.array(
                        [o[ix[k]] for k in ("dis_X", "dis_Y", "dis_Z", "dis_psi", "dis_theta1", "dis_theta2")]
                    )
                    extra = S_DIS * np.arctanh(np.clip(dis, -0.999999, 0.999999))
                    res = SIGN * (dg / mn - extra)
                a[i, :6] = np.clip(res / SCALE, -1.0, 1.0)
        obs, _, term, trunc, info = env.step(a)
        held = obs[:, ix["payload_held"]] > 0.5
        event = held != held_prev
        since = np.where(event, 0.0, since + dt)
        held_prev = held
        errs.append(np.array(info["pos_err"]))
        helds.append(held)
    return peaks(np.array(errs), np.array(helds), dt)


if __name__ == "__main__":
    d = run(False)
    s = run(True)
    print(f"mass {MASS} sign {SIGN:+.0f} window {WINDOW} s settle {SETTLE} s form {FORM} sigma {SIGMA}")
    print(f"DOB    pick {d[0]:.1f} mm, release {d[1]:.1f} mm")
    print(
        f"script pick {s[0]:.1f} mm ({100 * (s[0] / d[0] - 1):+.0f} %), release {s[1]:.1f} mm ({100 * (s[1] / d[1] - 1):+.0f} %)"
    )
