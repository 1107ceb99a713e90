"""The Model API against Pinocchio (loading Model.urdf()) on random states, and identities."""

import numpy as np
import pinocchio as pin
import pytest

import quadmanip
from quadmanip import errors

RNG = np.random.default_rng(12345)


def random_state(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return np.concatenate(
        [
            rng.uniform(-2, 2, 3),
            q,  # (w, x, y, z)
            [rng.uniform(0.05, np.pi - 0.05), rng.uniform(-1.5, 1.5)],
            rng.uniform(-2, 2, 3),
            rng.uniform(-3, 3, 3),
            rng.uniform(-4, 4, 2),
        ]
    )


def rot_of(quat_wxyz):
    w, x, y, z = quat_wxyz
    return pin.Quaternion(w, x, y, z).toRotationMatrix()


def to_pinocchio(state):
    """Our 17-state -> Pinocchio's (q, v) for a free-flyer root."""
    p, qwxyz, th = state[0:3], state[3:7], state[7:9]
    v_world, w_body, thd = state[9:12], state[12:15], state[15:17]
    R = rot_of(qwxyz)
    q = np.concatenate([p, qwxyz[1:], qwxyz[:1], th])
    v = np.concatenate([R.T @ v_world, w_body, thd])
    return q, v


def rel(a, b):
    return np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12)


@pytest.fixture(scope="module")
def model():
    return quadmanip.Model("qms")


@pytest.mark.parametrize("payload", [0.0, 0.15])
def test_dynamics_agree_with_pinocchio_on_random_states(model, payload):
    pm = pin.buildModelFromXML(model.urdf(payload), pin.JointModelFreeFlyer())
    data = pm.createData()
    worst = {"M": 0.0, "nle": 0.0, "aba": 0.0}
    for _ in range(120):
        s = random_state(RNG)
        q, v = to_pinocchio(s)
        M_pin = pin.crba(pm, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        worst["M"] = max(worst["M"], rel(model.free_flyer_mass_matrix(s, payload), M_pin))
        h_pin = pin.nonLinearEffects(pm, data, q, v)
        worst["nle"] = max(worst["nle"], rel(model.free_flyer_bias(s, payload), h_pin))
        u = np.concatenate([RNG.uniform(0, 8, 4), RNG.uniform(-1.5, 1.5, 2)])
        tau = model.input_forces(s, u)
        a_pin = pin.aba(pm, data, q, v, tau)
        worst["aba"] = max(worst["aba"], rel(model.forward_dynamics(s, u, payload), a_pin))
    assert max(worst.values()) < 1e-9, worst


def euler_jacobian(q):
    phi, th, psi = q[3:6]
    R = rot_zyx(phi, th, psi)
    E = np.array(
        [[1, 0, -np.sin(th)], [0, np.cos(phi), np.sin(phi) * np.cos(th)], [0, -np.sin(phi), np.cos(phi) * np.cos(th)]]
    )
    J = np.zeros((8, 8))
    J[0:3, 0:3] = R.T
    J[3:6, 3:6] = E
    J[6, 6] = J[7, 7] = 1.0
    return J


def rot_zyx(phi, th, psi):
    cx, sx, cy, sy, cz, sz = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    return Rz @ Ry @ Rx


def test_paper_coordinate_dynamics_match_pinocchio(model):
    """M(q), C(q,q̇)q̇ + G(q) of eq. (14) in q = [X, Y, Z, φ, θ, ψ, θ1, θ2] against Pinocchio's
    free-flyer dynamics mapped through the Euler-rate Jacobian (J̇q̇ by finite differences)."""
    pm = pin.buildModelFromXML(model.urdf(0.0), pin.JointModelFreeFlyer())
    data = pm.createData()
    for _ in range(30):
        q = np.concatenate(
            [RNG.uniform(-1, 1, 3), RNG.uniform(-0.6, 0.6, 3), [RNG.uniform(0.2, 2.9), RNG.uniform(-1.2, 1.2)]]
        )
        qd = RNG.uniform(-1, 1, 8)
        J = euler_jacobian(q)
        R = rot_zyx(*q[3:6])
        quat = pin.Quaternion(R)
        qp = np.concatenate([q[0:3], [quat.x, quat.y, quat.z, quat.w], q[6:8]])
        M_pin = pin.crba(pm, data, qp)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        assert rel(model.mass_matrix(q), J.T @ M_pin @ J) < 1e-9
        h = 1e-6
        Jdot_qd = (euler_jacobian(q + h * qd) - euler_jacobian(q - h * qd)) @ qd / (2 * h)
        nu = J @ qd
        bias_ref = J.T @ (pin.nonLinearEffects(pm, data, qp, nu) + M_pin @ Jdot_qd)
        assert rel(model.bias_forces(q, qd), bias_ref) < 1e-6


def test_fk_ik_round_trip_and_errors(model):
    zeta = np.array([0.3, -0.2, 1.4, 0.7, 1.2, -0.4])
    q = np.array([*zeta[:3], 0.0, 0.0, zeta[3], zeta[4], zeta[5]])
    T = model.fk(q)
    assert T.shape == (4, 4)
    assert np.allclose(model.ik(T), zeta, atol=1e-12)
    assert np.array_equal(model.fk(list(q)), T)  # any array-like
    bad = T.copy()
    bad[0, 0] += 0.2
    with pytest.raises(errors.InvalidInputError):
        model.ik(bad)
    with pytest.raises(errors.UnreachableError):
        model.ik(model.fk(np.array([0, 0, 1, 0, 0, 0, 1.0, 2.5])))
    with pytest.raises(errors.InvalidInputError):
        model.fk(np.zeros(7))
    with pytest.raises(errors.InvalidInputError):
        model.mass_matrix(np.full(8, np.nan))


def test_rollout_hover_and_shapes(model):
    s0 = np.zeros(17)
    s0[2] = 1.0
    s0[3] = 1.0
    s0[7] = np.pi / 2
    mass = 1.2
    u = np.tile([mass * 9.81 / 4] * 4 + [0.0, 0.0], (500, 1))
    traj = model.rollout(s0, u, dt=0.001)
    assert traj.shape == (501, 17)
    assert np.abs(traj - s0).max() < 1e-9
    with pytest.raises(errors.InvalidInputError):
        model.rollout(s0, np.zeros((10, 5)))
    with pytest.raises(errors.InvalidInputError):
        model.rollout(s0, np.full((10, 6), np.nan))
    # Free fall: every body falls at g.
    traj = model.rollout(s0, np.zeros((1000, 6)), dt=0.001, payload_kg=0.15)
    assert traj[-1, 2] == pytest.approx(1.0 - 0.5 * 9.81 * 1.0**2, abs=1e-9)
    assert np.abs(traj[-1, 12:17]).max() < 1e-9


def test_rollout_batch_is_each_rollout_bit_for_bit(model):
    """B trajectories stepped in SIMD groups of four (7 = a group and a partial one) are
    exactly the single rollouts; bad shapes and non-finite values are typed errors."""
    rng = np.random.default_rng(5)
    b, t = 7, 300
    x0 = np.zeros((b, 17))
    x0[:, 0:3] = rng.uniform(-1, 1, (b, 3))
    x0[:, 3] = 1.0
    x0[:, 7] = rng.uniform(0.5, 2.5, b)
    u = np.zeros((b, t, 6))
    u[..., :4] = 1.2 * 9.81 / 4 * (1 + 0.1 * rng.standard_normal((b, t, 4)))
    u[..., 4:] = 0.2 * rng.standard_normal((b, t, 2))
    out = model.rollout_batch(x0, u, dt=0.001, payload_kg=0.05)
    assert out.shape == (b, t + 1, 17)
    for j in range(b):
        assert np.array_equal(out[j], model.rollout(x0[j], u[j], dt=0.001, payload_kg=0.05)), j
    with pytest.raises(errors.InvalidInputError, match="states0"):
        model.rollout_batch(x0[:, :16], u)
    with pytest.raises(errors.InvalidInputError, match="inputs"):
        model.rollout_batch(x0, u[:3])
    with pytest.raises(errors.InvalidInputError):
        model.rollout_batch(x0[0], u)
    bad = u.copy()
    bad[2, 9, 5] = np.inf
    with pytest.raises(errors.InvalidInputError, match="trajectory 2, step 9, input 5"):
        model.rollout_batch(x0, bad)


def test_urdf_and_config_round_trip(model):
    urdf = model.urdf(0.1)
    assert "<robot" in urdf and "joint2" in urdf
    toml = model.config_toml()
    m2 = quadmanip.Model(config_toml=toml)
    assert np.array_equal(m2.mass_matrix(np.ones(8)), model.mass_matrix(np.ones(8)))
    with pytest.raises(errors.ConfigError, match="link1.mass"):
        quadmanip.Model(config_toml=toml.replace("mass = 0.085", "mass = -0.085"))
    with pytest.raises(errors.ConfigError):
        quadmanip.Model("nope")


def test_the_report_statistics_are_numpys_on_the_finite_values():
    from quadmanip import _native

    rng = np.random.default_rng(3)
    for n in (1, 2, 7, 100, 1001):
        x = rng.normal(size=n) * 10.0
        for q in (0.0, 2.5, 50.0, 95.0, 97.5, 100.0):
            assert abs(_native.percentile(x, q) - np.percentile(x, q)) <= 1e-12 * max(1.0, abs(x).max())
        assert abs(_native.mean(x) - x.mean()) <= 1e-12 * max(1.0, abs(x).max())
        y = np.concatenate([x, [np.nan, np.inf, -np.inf]])
        assert _native.percentile(y, 95.0) == _native.percentile(x, 95.0)
    assert np.isnan(_native.mean(np.array([np.nan]))) and np.isnan(_native.percentile(np.array([]), 50.0))
    with pytest.raises(quadmanip.errors.InvalidInputError, match="`q`"):
        _native.percentile(np.ones(3), 101.0)
