"""Whether the simulation's bits depend on the CPU through the C library's math functions.

On x86-64 glibc picks each math function's implementation at load time by the CPU's features
(``__sincos_fma`` where the CPU has FMA, ``__sincos_sse2`` elsewhere), and the variants differ
in the last bit for some inputs. Until the core had its own elementary functions
(``quadmanip_core::math``) it called them, and its trajectories differed with them. This
script rolls out the same episodes in two fresh processes, one with glibc's default choice and
one with its FMA and AVX2 variants masked (``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA``: what
a CPU without them would get), and says whether the observations agree bit for bit, and how
many of libm's own ``sin`` and ``cos`` of 10^6 angles differ between the two (which shows that
the mask took effect). The Rust code's own SIMD dispatch looks at the CPU itself, not at
glibc's tunables, so the only difference between the two processes is the libm variant.
``tests/test_cross_machine_bits.py`` runs it as a test.

Usage: ``python bench/libm_variant_bits.py [--task Track-v1] [--steps 1500] [--envs 4]``.
On a CPU without FMA both processes run the same code and always agree.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

CHILD = """
import hashlib, sys
import gymnasium as gym
import numpy as np
import quadmanip  # noqa: F401

task, steps, envs, pairs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
# libm's own sin and cos (Python's math module calls them; numpy has its own) of the angles.
import math
xs = np.random.default_rng(0).uniform(-4.0, 4.0, int(sys.argv[5]))
np.save(pairs, np.array([(math.sin(x), math.cos(x)) for x in xs.tolist()]))
for mode in ("motor", "dob"):
    h = hashlib.sha256()
    venv = gym.make_vec(f"quadmanip/{task}", num_envs=envs,
                        vectorization_mode="vector_entry_point", action_mode=mode)
    obs, info = venv.reset(seed=0)
    for _ in range(steps):
        obs, _, _, _, info = venv.step(np.asarray(info["reference_action"], dtype=np.float32))
        h.update(obs.tobytes())
    print(mode, h.hexdigest())
"""

MASK = "glibc.cpu.hwcaps=-AVX2_Usable,-FMA_Usable,-AVX2,-FMA"


def digests(task: str, steps: int, envs: int, tunables: str | None, pairs: str, n_pairs: int) -> dict[str, str]:
    """The observations' SHA-256 per action mode, from a fresh process with ``tunables``."""
    env = dict(os.environ)
    if tunables:
        env["GLIBC_TUNABLES"] = tunables
    else:
        env.pop("GLIBC_TUNABLES", None)
    cmd = [sys.executable, "-c", CHILD, task, str(steps), str(envs), pairs, str(n_pairs)]
    out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
    return dict(line.split() for line in out.strip().splitlines())


def compare(task: str, steps: int, envs: int, n_pairs: int) -> tuple[int, dict[str, tuple[str, str]]]:
    """How many of libm's (sin, cos) pairs of ``n_pairs`` angles differ between glibc's default
    variants and the masked ones, and each mode's digests with either."""
    with tempfile.TemporaryDirectory() as tmp:
        a, b = os.path.join(tmp, "default.npy"), os.path.join(tmp, "masked.npy")
        default = digests(task, steps, envs, None, a, n_pairs)
        masked = digests(task, steps, envs, MASK, b, n_pairs)
        differ = int(np.any(np.load(a) != np.load(b), axis=1).sum())
    return differ, {mode: (default[mode], masked[mode]) for mode in default}


def main() -> None:
    p = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    p.add_argument("--task", default="Track-v1")
    p.add_argument("--steps", type=int, default=1500, help="agent steps per mode")
    p.add_argument("--envs", type=int, default=4)
    args = p.parse_args()
    n_pairs = 1_000_000
    differ, modes = compare(args.task, args.steps, args.envs, n_pairs)
    print(f"libm sin/cos of 10^6 angles on [-4, 4]: {differ} pairs differ between the two variants")
    for mode, (default, masked) in modes.items():
        same = default == masked
        print(
            f"{args.task} {mode}, {args.envs} envs x {args.steps} steps (reference actions): "
            f"{'the same bits' if same else 'the bits differ'} with glibc's default libm "
            f"variants and with its FMA/AVX2 ones masked ({default[:12]} / {masked[:12]})"
        )


if __name__ == "__main__":
    main()
