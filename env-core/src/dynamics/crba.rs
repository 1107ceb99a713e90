//! Composite-rigid-body algorithm (Featherstone, Table 6.2): the joint-space inertia matrix
//! `M(q)` of eq. (14) in the ν order, and its form in the paper's coordinates.

use crate::math;
use nalgebra::{Matrix3, SMatrix, Vector3};

use super::{ArmTransforms, MassMatrix, ModelAt, Plant, arm_transforms};
use crate::kinematics::{EulerTrig, rot_zyx};
use crate::lanes::Real;
use crate::model::Model;
use crate::spatial::{Force, Inertia, skew};

/// `M(q)` for body rotation-independent inertia: it depends only on the joint angles (and the
/// payload), because ν is expressed in the body frame.
pub fn crba(model: &Model, payload_kg: f64, theta: [f64; 2]) -> MassMatrix {
    crba_with(model, payload_kg, &arm_transforms(model, theta))
}

/// [`crba`] with the arm transforms already computed.
#[inline]
pub fn crba_with(model: &Model, payload_kg: f64, arm: &ArmTransforms) -> MassMatrix {
    crba_parts(model, payload_kg, arm).to_matrix()
}

/// The non-zero blocks of `M = [[A, B], [Bᵀ, D]]`: the base block `A` is the composite
/// inertia of the whole system about the body origin, `B`'s columns are the joint columns
/// `Ic_j·S_j` carried to {B}, `D` is the 2×2 joint block. The forward dynamics solve works
/// on these directly ([`super::linalg::solve_parts`]) instead of an assembled 8×8 matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MassParts<T: Real = f64> {
    /// Composite inertia of vehicle, arm and payload in {B}: `A = [[m·1, −[h]×], [[h]×, I_o]]`.
    pub base: Inertia<T>,
    /// Columns 6 and 7 of `M` above the joint block, as body-frame forces `[n; f]`
    /// (rows 0..3 of the column are `lin`, rows 3..6 are `ang`).
    pub cols: [Force<T>; 2],
    /// `[M66, M67, M77]`.
    pub joint: [T; 3],
}

impl MassParts {
    /// The assembled 8×8 matrix (ν order).
    pub fn to_matrix(&self) -> MassMatrix {
        let ic0 = &self.base;
        let mut m = MassMatrix::zeros();
        let hx = skew(&ic0.h);
        for r in 0..3 {
            m[(r, r)] = ic0.mass;
            for c in 0..3 {
                m[(r, 3 + c)] = -hx[(r, c)];
                m[(3 + r, c)] = hx[(r, c)];
                m[(3 + r, 3 + c)] = ic0.rot[(r, c)];
            }
        }
        for (k, f) in self.cols.iter().enumerate() {
            let col = 6 + k;
            for r in 0..3 {
                m[(r, col)] = f.lin[r];
                m[(col, r)] = f.lin[r];
                m[(3 + r, col)] = f.ang[r];
                m[(col, 3 + r)] = f.ang[r];
            }
        }
        m[(6, 6)] = self.joint[0];
        m[(6, 7)] = self.joint[1];
        m[(7, 6)] = self.joint[1];
        m[(7, 7)] = self.joint[2];
        m
    }
}

/// The blocks of `M(q)` (Featherstone, Table 6.2, with the joint axes the local z).
#[inline]
pub fn crba_parts(model: &Model, payload_kg: f64, arm: &ArmTransforms) -> MassParts {
    crba_parts_of(&ModelAt { model, payload_kg }, arm)
}

/// [`crba_parts`] over a lane type.
#[inline(always)]
pub fn crba_parts_of<T: Real>(plant: &impl Plant<T>, arm: &ArmTransforms<T>) -> MassParts<T> {
    let ArmTransforms { x1, x2 } = arm;
    let zero = T::zero();
    let ic2 = plant.link2_axial();
    let ic1 = *plant.inertia_link1() + x2.inv_apply_axial(&ic2);
    let ic0 = *plant.inertia_base() + x1.inv_apply_inertia(&ic1);
    // F = Ic_j·S_j with S_j the unit rotation about z of {Jj}.
    let unit_z_force = |ic: &Inertia<T>| Force {
        ang: ic.rot.column(2).into_owned(),
        lin: Vector3::new(-ic.h.y, ic.h.x, zero),
    };
    let f2 = Force {
        ang: Vector3::new(zero, zero, ic2.diag.z),
        lin: Vector3::new(zero, ic2.hx, zero),
    };
    let f2_in_1 = x2.inv_apply_force(&f2);
    let f2_in_0 = x1.inv_apply_force(&f2_in_1);
    let f1 = unit_z_force(&ic1);
    let f1_in_0 = x1.inv_apply_force(&f1);
    MassParts {
        base: ic0,
        cols: [f1_in_0, f2_in_0],
        joint: [f1.ang.z, f2_in_1.ang.z, f2.ang.z],
    }
}

/// Jacobian `J` with `ν = J(q)·q̇_paper`, `q_paper = [X, Y, Z, φ, θ, ψ, θ1, θ2]`:
/// `v_b = Rᵀ·Ẋ` and `ω_b = E(φ, θ)·[φ̇, θ̇, ψ̇]` (Z-Y-X Euler rates).
pub fn paper_velocity_jacobian(q: &[f64; 8]) -> MassMatrix {
    let t = EulerTrig::of(q);
    paper_velocity_jacobian_with(&t.rot_zyx(), &t)
}

/// [`paper_velocity_jacobian`] from the rotation `R` and the angles' [`EulerTrig`].
#[inline]
pub fn paper_velocity_jacobian_with(r: &Matrix3<f64>, t: &EulerTrig) -> MassMatrix {
    let ((sp, cp), (st, ct)) = (t.phi, t.theta);
    let e = Matrix3::new(1.0, 0.0, -st, 0.0, cp, sp * ct, 0.0, -sp, cp * ct);
    let mut j = SMatrix::<f64, 8, 8>::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&r.transpose());
    j.fixed_view_mut::<3, 3>(3, 3).copy_from(&e);
    j[(6, 6)] = 1.0;
    j[(7, 7)] = 1.0;
    j
}

/// `J̇(q, q̇)·q̇` for [`paper_velocity_jacobian`]: `d(Rᵀ)/dt·Ẋ = −ω_b × (Rᵀ Ẋ)` and
/// `Ė(φ, θ)·η̇`.
pub fn paper_jacobian_dot_times_qdot(q: &[f64; 8], qdot: &[f64; 8]) -> super::GenVec {
    let (phi, theta, psi) = (q[3], q[4], q[5]);
    let (dphi, dtheta) = (qdot[3], qdot[4]);
    let eta_dot = Vector3::new(qdot[3], qdot[4], qdot[5]);
    let r = rot_zyx(phi, theta, psi);
    let (sp, cp) = math::sin_cos(phi);
    let (st, ct) = math::sin_cos(theta);
    let e = Matrix3::new(1.0, 0.0, -st, 0.0, cp, sp * ct, 0.0, -sp, cp * ct);
    let omega = e * eta_dot;
    let v_b = r.transpose() * Vector3::new(qdot[0], qdot[1], qdot[2]);
    let lin = -omega.cross(&v_b);
    let e_dot = Matrix3::new(
        0.0,
        0.0,
        -ct * dtheta,
        0.0,
        -sp * dphi,
        cp * ct * dphi - sp * st * dtheta,
        0.0,
        -cp * dphi,
        -sp * ct * dphi - cp * st * dtheta,
    );
    let ang = e_dot * eta_dot;
    super::GenVec::from([lin.x, lin.y, lin.z, ang.x, ang.y, ang.z, 0.0, 0.0])
}

/// Bias `C(q, q̇)q̇ + G(q)` of eq. (14) in the paper's coordinates:
/// `Jᵀ·(M_ν J̇q̇ + h_ν(ν))` with `ν = J q̇`, evaluated as one RNEA call at `ν̇ = J̇q̇`.
pub fn bias_forces_paper(
    model: &Model,
    payload_kg: f64,
    q: &[f64; 8],
    qdot: &[f64; 8],
) -> super::GenVec {
    let j = paper_velocity_jacobian(q);
    let nu = j * super::GenVec::from(*qdot);
    let nu_dot = paper_jacobian_dot_times_qdot(q, qdot);
    let r = rot_zyx(q[3], q[4], q[5]);
    let h = super::rnea(model, payload_kg, &r, [q[6], q[7]], &nu, &nu_dot, true);
    j.transpose() * h
}

/// `M(q)` of eq. (14) in the paper's coordinates `q = [X, Y, Z, φ, θ, ψ, θ1, θ2]`:
/// `Jᵀ·M_ν·J` (kinetic energy is coordinate-independent).
pub fn mass_matrix_paper(model: &Model, payload_kg: f64, q: &[f64; 8]) -> MassMatrix {
    let j = paper_velocity_jacobian(q);
    j.transpose() * crba(model, payload_kg, [q[6], q[7]]) * j
}
