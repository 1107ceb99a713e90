"""Kinematics and dynamics of the plant for analysis and validation (``quadmanip.Model``).

Coordinates: paper coordinates ``q = [X, Y, Z, φ, θ, ψ, θ1, θ2]`` (Z-Y-X Euler angles); the
simulator state ``[X, Y, Z, qw, qx, qy, qz, θ1, θ2, vX, vY, vZ, ωx, ωy, ωz, θ̇1, θ̇2]`` (world
position and velocity, unit quaternion body→world, body angular velocity); free-flyer
coordinates ``ν = [v_body, ω_body, θ̇1, θ̇2]`` (Pinocchio's); inputs ``[F1, F2, F3, F4, τ1, τ2]``.
Any array-like is accepted and converted to float64.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ._native import Model as _NativeModel
from .errors import InvalidInputError


def _f64(x: npt.ArrayLike) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float64))


class Model:
    """The QMS plant (default: the ``qms`` preset, SPEC §2), or a plant from a TOML string."""

    def __init__(self, preset: str = "qms", config_toml: str | None = None) -> None:
        self._m = _NativeModel(preset, config_toml)

    def config_toml(self) -> str:
        """The plant configuration as TOML."""
        return self._m.config_toml()

    def config_json(self) -> str:
        """The plant configuration as JSON."""
        return self._m.config_json()

    def urdf(self, payload_kg: float = 0.0) -> str:
        """A URDF of the plant (free-flyer root ``base_link``) with the payload in link 2."""
        return self._m.urdf(float(payload_kg))

    def fk(self, q: npt.ArrayLike) -> np.ndarray:
        """End-effector pose (4, 4) in {I} for paper coordinates ``q`` (eqs. 2–5)."""
        return self._m.fk(_f64(q))

    def ik(self, T: npt.ArrayLike, psi: float | None = None) -> np.ndarray:
        """``ζ = [X, Y, Z, ψ, θ1, θ2]`` for an end-effector pose (eqs. 6–13); ``psi`` is the
        preferred yaw of the degenerate cases 2 and 3."""
        return self._m.ik(_f64(T), psi)

    def mass_matrix(self, q: npt.ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """``M(q)`` of eq. (14) in paper coordinates (8, 8)."""
        return self._m.mass_matrix(_f64(q), float(payload_kg))

    def bias_forces(self, q: npt.ArrayLike, qdot: npt.ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """``C(q, q̇)q̇ + G(q)`` of eq. (14) in paper coordinates (8,)."""
        return self._m.bias_forces(_f64(q), _f64(qdot), float(payload_kg))

    def free_flyer_mass_matrix(self, state: npt.ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """Mass matrix in free-flyer coordinates ν at a 17-state (Pinocchio's ``crba``)."""
        return self._m.free_flyer_mass_matrix(_f64(state), float(payload_kg))

    def free_flyer_bias(self, state: npt.ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """Bias ``h(q, ν)`` in free-flyer coordinates (Pinocchio's ``nonLinearEffects``)."""
        return self._m.free_flyer_bias(_f64(state), float(payload_kg))

    def input_forces(self, state: npt.ArrayLike, inputs: npt.ArrayLike) -> np.ndarray:
        """Generalised force ``τ_ν`` of the (saturated) inputs at a 17-state."""
        return self._m.input_forces(_f64(state), _f64(inputs))

    def forward_dynamics(self, state: npt.ArrayLike, inputs: npt.ArrayLike, payload_kg: float = 0.0) -> np.ndarray:
        """``ν̇`` under the inputs at a 17-state (Pinocchio's ``aba`` of ``input_forces``)."""
        return self._m.forward_dynamics(_f64(state), _f64(inputs), float(payload_kg))

    def rollout(
        self, state0: npt.ArrayLike, inputs: npt.ArrayLike, dt: float = 0.001, payload_kg: float = 0.0
    ) -> np.ndarray:
        """RK4 rollout in Rust: states (T+1, 17) under ``inputs`` (T, 6), zero-order hold."""
        u = _f64(inputs)
        if u.ndim != 2:
            u = u.reshape(-1, 6) if u.size % 6 == 0 and u.size else u.reshape(1, -1)
        return self._m.rollout(_f64(state0), u, float(dt), float(payload_kg))

    def rollout_batch(
        self, states0: npt.ArrayLike, inputs: npt.ArrayLike, dt: float = 0.001, payload_kg: float = 0.0
    ) -> np.ndarray:
        """B RK4 rollouts at once (several per instruction): states (B, T+1, 17) from
        ``states0`` (B, 17) under ``inputs`` (B, T, 6); each bit for bit its own ``rollout``."""
        x0, u = _f64(states0), _f64(inputs)
        if x0.ndim != 2 or u.ndim != 3:
            raise InvalidInputError(f"expected states0 (B, 17) and inputs (B, T, 6), got {x0.shape} and {u.shape}")
        return self._m.rollout_batch(x0, u, float(dt), float(payload_kg))
