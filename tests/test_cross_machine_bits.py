"""The simulation's bits do not depend on which variant of the C library's math functions the
CPU selects: the same episodes in a fresh process with glibc's default variants and in one with
its FMA/AVX2 variants masked (what a CPU without them runs) give the same observations, bit for
bit, in ``motor`` and ``dob`` mode (`bench/libm_variant_bits.py`). Before the core had its own
elementary functions (``quadmanip_core::math``) they differed within a few hundred steps."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import libm_variant_bits  # noqa: E402


def test_observations_do_not_depend_on_the_libm_variant() -> None:
    differ, modes = libm_variant_bits.compare("Track-v1", steps=1500, envs=4, n_pairs=200_000)
    if differ == 0:
        pytest.skip("glibc runs the same libm variant with and without the mask on this CPU")
    assert set(modes) == {"motor", "dob"}
    for mode, (default, masked) in modes.items():
        assert default == masked, f"{mode}: {default[:12]} with glibc's default, {masked[:12]} masked"
