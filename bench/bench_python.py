"""Side-by-side benchmarks of the Python package (SPEC §8), printed as one table.

1. A MuJoCo twin of the same plant (built from ``Model.urdf()``: same inertias, RK4, same dt,
   no contacts) is checked against ``Model.rollout`` on a short open-loop rollout, then
   physics steps/s are compared on one thread: ``Model.rollout`` (RK4 in Rust) vs MuJoCo's
   native ``mujoco.rollout`` (RK4 in C) and a Python ``mj_step`` loop.
2. The native ``gymnasium.make_vec`` batch stepped from Python vs the same batch stepped
   entirely in Rust (N = 1024), and vs ``gymnasium.vector.SyncVectorEnv`` over the single env.

Every figure is the median of 5 timed blocks. Usage: ``python bench/bench_python.py [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
import xml.etree.ElementTree as ET

# One-thread measurements: keep BLAS worker threads from spinning on the other core.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from mujoco import rollout as mj_rollout  # noqa: E402

import quadmanip  # noqa: E402


def median_rate(fn, work: int, reps: int = 5) -> float:
    rates = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        rates.append(work / (time.perf_counter() - t))
    return statistics.median(rates)


def mjcf_from_urdf(urdf: str, cfg: dict) -> str:
    """A MuJoCo model with exactly the URDF's frames and inertias, the rotors as site actuators."""
    root = ET.fromstring(urdf)
    links = {link.get("name"): link for link in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}

    def inertial(name: str) -> str:
        i = links[name].find("inertial")
        pos = i.find("origin").get("xyz")
        m = i.find("mass").get("value")
        t = i.find("inertia")
        full = " ".join(t.get(k) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))
        return f'<inertial pos="{pos}" mass="{m}" fullinertia="{full}"/>'

    def frame(jname: str) -> str:
        o = joints[jname].find("origin")
        r, p, y = (float(v) for v in o.get("rpy").split())
        # URDF rpy: R = Rz(y) Ry(p) Rx(r), written as a quaternion (w x y z).
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, (rz @ ry @ rx).flatten())
        return f'pos="{o.get("xyz")}" quat="{" ".join(repr(float(v)) for v in quat)}"'

    d = cfg["rotors"]["arm_length"]
    g = cfg["rotors"]["yaw_moment_coeff"]
    sites = [(d, 0), (0, d), (-d, 0), (0, -d)]
    site_xml = "\n".join(f'<site name="r{i + 1}" pos="{x} {y} 0"/>' for i, (x, y) in enumerate(sites))
    yaw = [-g, g, -g, g]
    act_xml = "\n".join(f'<general site="r{i + 1}" gear="0 0 1 0 0 {yaw[i]}"/>' for i in range(4))
    return f"""
<mujoco model="qms-twin">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="0 0 -{cfg["gravity"]}">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <body name="base_link" pos="0 0 1">
      <freejoint name="root"/>
      {inertial("base_link")}
      {site_xml}
      <body name="link1" {frame("joint1")}>
        <joint name="joint1" type="hinge" axis="0 0 1"/>
        {inertial("link1")}
        <body name="link2" {frame("joint2")}>
          <joint name="joint2" type="hinge" axis="0 0 1"/>
          {inertial("link2")}
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    {act_xml}
    <motor joint="joint1" gear="1"/>
    <motor joint="joint2" gear="1"/>
  </actuator>
</mujoco>"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smaller workloads (CI smoke)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    steps = 2_000 if args.quick else 20_000
    n_batch = 1024
    batch_steps = 3 if args.quick else 20

    model = quadmanip.Model("qms")
    cfg = json.loads(model.config_json())
    mj = mujoco.MjModel.from_xml_string(mjcf_from_urdf(model.urdf(0.0), cfg))
    data = mujoco.MjData(mj)

    # --- agreement -------------------------------------------------------------------------
    rng = np.random.default_rng(0)
    s0 = np.zeros(17)
    s0[0:3] = [0.1, -0.2, 1.0]
    q = rng.normal(size=4)
    s0[3:7] = q / np.linalg.norm(q)
    s0[7:9] = [1.2, 0.3]
    s0[9:17] = rng.uniform(-1, 1, 8)
    u = np.column_stack([rng.uniform(2.5, 3.5, (300, 4)), rng.uniform(-0.05, 0.05, (300, 2))])
    ours = model.rollout(s0, u, dt=0.001)
    data.qpos[:] = s0[0:9]
    data.qvel[:] = s0[9:17]
    mujoco.mj_forward(mj, data)
    for k in range(300):
        data.ctrl[:] = u[k]
        mujoco.mj_step(mj, data)
    twin = np.concatenate([data.qpos, data.qvel])
    q_ours = ours[-1][3:7] * np.sign(ours[-1][3] * twin[3] + 1e-300)
    diff = np.abs(np.concatenate([ours[-1][:3] - twin[:3], q_ours - twin[3:7], ours[-1][7:] - twin[7:]])).max()

    # --- physics steps/s, one thread ---------------------------------------------------------
    u_long = np.tile([2.943, 2.943, 2.943, 2.943, 0.0, 0.0], (steps, 1))
    ours_rate = median_rate(lambda: model.rollout(s0, u_long, dt=0.001), steps)
    state_size = mujoco.mj_stateSize(mj, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    init = np.zeros((1, state_size))
    mujoco.mj_resetData(mj, data)
    data.qpos[:] = s0[0:9]
    data.qvel[:] = s0[9:17]
    mujoco.mj_getState(mj, data, init[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.tile(u_long[None, :, :], (1, 1, 1))
    mj_native_rate = median_rate(lambda: mj_rollout.rollout(mj, data, init, ctrl), steps)

    def mj_loop():
        mujoco.mj_resetData(mj, data)
        data.ctrl[:] = u_long[0]
        for _ in range(steps // 10):
            mujoco.mj_step(mj, data)

    mj_loop_rate = median_rate(mj_loop, steps // 10)

    # --- batch step: Python vs Rust (one call into Rust per Python step) -------------------
    def python_vs_rust(n: int, steps: int) -> tuple[float, float]:
        venv = gym.make_vec(
            "quadmanip/Reach-v1", num_envs=n, vectorization_mode="vector_entry_point", action_mode="dob"
        )
        venv.reset(seed=0)
        native = venv.unwrapped._native

        def py_steps():
            for _ in range(steps):
                venv.step(venv.unwrapped.reference_actions())

        return median_rate(py_steps, steps * n), median_rate(lambda: native.step_reference_n(steps), steps * n)

    py_rate, rust_rate = python_vs_rust(n_batch, batch_steps)
    py1_rate, rust1_rate = python_vs_rust(1, 20 * batch_steps)
    n_sync = 64 if args.quick else 256
    sync = gym.vector.SyncVectorEnv([lambda: gym.make("quadmanip/Reach-v1", action_mode="dob") for _ in range(n_sync)])
    sync.reset(seed=0)
    zero = np.zeros((n_sync, 6), np.float32)

    def sync_steps():
        for _ in range(batch_steps):
            sync.step(zero)

    sync_rate = median_rate(sync_steps, batch_steps * n_sync)

    rows = [
        ("physics: Model.rollout (Rust RK4, 1 thread)", ours_rate, "steps/s"),
        ("physics: MuJoCo mujoco.rollout (C RK4, 1 thread)", mj_native_rate, "steps/s"),
        ("physics: MuJoCo mj_step loop from Python", mj_loop_rate, "steps/s"),
        (f"env: make_vec batch stepped from Python (N={n_batch})", py_rate, "env steps/s"),
        (f"env: same batch stepped in Rust (N={n_batch})", rust_rate, "env steps/s"),
        ("env: make_vec batch stepped from Python (N=1)", py1_rate, "env steps/s"),
        ("env: same batch stepped in Rust (N=1)", rust1_rate, "env steps/s"),
        (f"env: gymnasium SyncVectorEnv of single envs (N={n_sync})", sync_rate, "env steps/s"),
    ]
    result = {
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "rollout_agreement_max_abs_diff": float(diff),
        "rows": [{"what": w, "rate": r, "unit": u_} for w, r, u_ in rows],
        "ratio_rust_over_mujoco_native": ours_rate / mj_native_rate,
        "ratio_rust_over_mujoco_python_loop": ours_rate / mj_loop_rate,
        "ratio_python_over_rust_batch": rust_rate / py_rate,
        "ratio_python_over_rust_batch_n1": rust1_rate / py1_rate,
        "ratio_native_over_syncvectorenv": py_rate / sync_rate,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return
    print(f"quadmanip Python benchmarks on {result['machine']} (median of 5 blocks)")
    print(f"MuJoCo twin vs Model.rollout after 0.3 s of the same inputs: max |Δstate| = {diff:.2e}")
    print(f"{'what':<60} {'rate':>14}")
    for w, r, unit in rows:
        print(f"{w:<60} {r:>14,.0f} {unit}")
    print(
        f"Rust RK4 / MuJoCo native RK4:          {result['ratio_rust_over_mujoco_native']:.2f}x  (SPEC target >= 10x)"
    )
    print(f"Rust RK4 / MuJoCo Python loop:         {result['ratio_rust_over_mujoco_python_loop']:.2f}x")
    print(
        f"Rust-stepped / Python-stepped batch:   {result['ratio_python_over_rust_batch']:.3f}x at N={n_batch}"
        "  (SPEC target <= 1.05x at N = 1024)"
    )
    print(
        f"                                       {result['ratio_python_over_rust_batch_n1']:.3f}x at N=1"
        "  (SPEC target <= 1.5x)"
    )
    print(f"native make_vec / SyncVectorEnv:       {result['ratio_native_over_syncvectorenv']:.1f}x")


if __name__ == "__main__":
    main()
