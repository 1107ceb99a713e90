//! Solving `M ν̇ = r` for the 8×8 floating-base mass matrix.
//!
//! [`solve_mass_matrix`] exploits the structure `M = [[A, B], [Bᵀ, D]]`, where `A` (6×6) is
//! the composite spatial inertia of the whole system about the body origin,
//! `[[m·1, −[h]×], [[h]×, I_o]]`. Its inverse is analytic through the centre of mass
//! `c = h/m`: `A⁻¹ [y_f; y_n] = [y_f/m + c × ω; ω]` with `I_c ω = y_n − c × y_f` and
//! `I_c = I_o + m [c]×[c]×` the inertia about the CoM. The joints then need the 2×2 Schur
//! complement `S = D − Bᵀ A⁻¹ B`. Two divisions in all, against eight square roots and
//! eight divisions in a chain for a Cholesky factorisation ([`cholesky_solve`], kept as the
//! reference the tests compare with).

use nalgebra::{Matrix3, Vector3};

use super::{GenVec, GenVecOf, MassMatrix, NV, crba::MassParts};
use crate::lanes::{Mask, Real};
use crate::spatial::{Force, Inertia};

/// `A⁻¹ y` for the base block, given `1/m`, `c` and `I_c⁻¹`.
#[inline(always)]
fn base_inverse_apply<T: Real>(
    inv_m: T,
    c: &Vector3<T>,
    ic_inv: &Matrix3<T>,
    y_f: &Vector3<T>,
    y_n: &Vector3<T>,
) -> (Vector3<T>, Vector3<T>) {
    let w = ic_inv * (y_n - c.cross(y_f));
    (y_f * inv_m + c.cross(&w), w)
}

/// Solves `M x = b` for the floating-base mass matrix (see module docs). Returns `None` if
/// `M` is not positive definite. Reads the blocks of `m` and calls [`solve_parts`].
#[inline]
pub fn solve_mass_matrix(m: &MassMatrix, b: &GenVec) -> Option<GenVec> {
    let col = |j: usize| Force {
        ang: Vector3::new(m[(3, j)], m[(4, j)], m[(5, j)]),
        lin: Vector3::new(m[(0, j)], m[(1, j)], m[(2, j)]),
    };
    let parts = MassParts {
        base: Inertia {
            mass: m[(0, 0)],
            // [h]× sits in rows 3..6, columns 0..3.
            h: Vector3::new(m[(5, 1)], m[(3, 2)], m[(4, 0)]),
            rot: m.fixed_view::<3, 3>(3, 3).into_owned(),
        },
        cols: [col(6), col(7)],
        joint: [m[(6, 6)], m[(6, 7)], m[(7, 7)]],
    };
    solve_parts(&parts, b)
}

/// Solves `M x = b` with `M` given by its blocks (see module docs). Returns `None` if `M` is
/// not positive definite.
#[inline]
pub fn solve_parts(p: &MassParts, b: &GenVec) -> Option<GenVec> {
    let (x, ok) = solve_parts_of(p, b);
    ok.then_some(x)
}

/// [`solve_parts`] over a lane type: the solution and the lanes where `M` is positive
/// definite (elsewhere the values are meaningless).
#[inline(always)]
pub fn solve_parts_of<T: Real>(p: &MassParts<T>, b: &GenVecOf<T>) -> (GenVecOf<T>, T::Mask) {
    let (zero, one) = (T::zero(), T::one());
    let mass = p.base.mass;
    let mut ok = mass.gt(zero).and(mass.finite());
    let inv_m = one / mass;
    let h = p.base.h;
    let c = h * inv_m;
    // I_c = I_o + m [c]×[c]× = I_o + c hᵀ − (c·h)·1.
    let ch = c.dot(&h);
    let i_o = &p.base.rot;
    let (a, bb, cc) = (
        i_o[(0, 0)] + c.x * h.x - ch,
        i_o[(0, 1)] + c.x * h.y,
        i_o[(0, 2)] + c.x * h.z,
    );
    let (d, e, f) = (
        i_o[(1, 1)] + c.y * h.y - ch,
        i_o[(1, 2)] + c.y * h.z,
        i_o[(2, 2)] + c.z * h.z - ch,
    );
    // Symmetric 3×3 inverse by cofactors; I_c is SPD iff its leading minors are positive.
    let c00 = d * f - e * e;
    let c01 = cc * e - bb * f;
    let c02 = bb * e - cc * d;
    let det = a * c00 + bb * c01 + cc * c02;
    ok = ok
        .and(a.gt(zero))
        .and((a * d - bb * bb).gt(zero))
        .and(det.gt(zero))
        .and(det.finite());
    let inv_det = one / det;
    let c11 = a * f - cc * cc;
    let c12 = bb * cc - a * e;
    let c22 = a * d - bb * bb;
    let ic_inv = Matrix3::new(c00, c01, c02, c01, c11, c12, c02, c12, c22) * inv_det;

    let bf = Vector3::new(b[0], b[1], b[2]);
    let bn = Vector3::new(b[3], b[4], b[5]);
    let [Force { ang: b6n, lin: b6f }, Force { ang: b7n, lin: b7f }] = p.cols;
    let (yf, yn) = base_inverse_apply(inv_m, &c, &ic_inv, &bf, &bn);
    let (u6f, u6n) = base_inverse_apply(inv_m, &c, &ic_inv, &b6f, &b6n);
    let (u7f, u7n) = base_inverse_apply(inv_m, &c, &ic_inv, &b7f, &b7n);
    // Schur complement S = D − Bᵀ A⁻¹ B and right-hand side r = b_j − Bᵀ A⁻¹ b_b.
    let [m66, m67, m77] = p.joint;
    let s00 = m66 - b6f.dot(&u6f) - b6n.dot(&u6n);
    let s01 = m67 - b6f.dot(&u7f) - b6n.dot(&u7n);
    let s11 = m77 - b7f.dot(&u7f) - b7n.dot(&u7n);
    let r0 = b[6] - b6f.dot(&yf) - b6n.dot(&yn);
    let r1 = b[7] - b7f.dot(&yf) - b7n.dot(&yn);
    let sdet = s00 * s11 - s01 * s01;
    ok = ok.and(s00.gt(zero)).and(sdet.gt(zero)).and(sdet.finite());
    let inv_sdet = one / sdet;
    let x6 = (s11 * r0 - s01 * r1) * inv_sdet;
    let x7 = (s00 * r1 - s01 * r0) * inv_sdet;
    // x_b = A⁻¹ (b_b − B x_j) = A⁻¹ b_b − (A⁻¹B) x_j.
    let xf = yf - u6f * x6 - u7f * x7;
    let xn = yn - u6n * x6 - u7n * x7;
    (
        GenVecOf::from([xf.x, xf.y, xf.z, xn.x, xn.y, xn.z, x6, x7]),
        ok,
    )
}

/// Solves `M x = b` for symmetric positive-definite `M` (only its lower triangle is read).
/// Returns `None` if `M` is not numerically positive definite.
#[allow(clippy::needless_range_loop)] // index form mirrors the textbook algorithm
#[inline]
pub fn cholesky_solve(m: &MassMatrix, b: &GenVec) -> Option<GenVec> {
    // L (lower, row-major) with M = L Lᵀ.
    let mut l = [[0.0f64; NV]; NV];
    let mut inv_diag = [0.0f64; NV];
    for j in 0..NV {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= l[j][k] * l[j][k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let ljj = d.sqrt();
        l[j][j] = ljj;
        inv_diag[j] = 1.0 / ljj;
        for i in (j + 1)..NV {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            l[i][j] = s * inv_diag[j];
        }
    }
    // Forward: L y = b.
    let mut y = [0.0f64; NV];
    for i in 0..NV {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i][k] * y[k];
        }
        y[i] = s * inv_diag[i];
    }
    // Backward: Lᵀ x = y.
    let mut x = [0.0f64; NV];
    for i in (0..NV).rev() {
        let mut s = y[i];
        for k in (i + 1)..NV {
            s -= l[k][i] * x[k];
        }
        x[i] = s * inv_diag[i];
    }
    Some(GenVec::from(x))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::crba;
    use crate::model::Model;

    #[test]
    fn structured_solve_matches_cholesky_on_the_mass_matrix() {
        let model = Model::qms();
        for (k, (t1, t2, p)) in [(0.3, -1.2, 0.0), (1.57, 0.0, 0.15), (2.9, 1.4, 0.3)]
            .into_iter()
            .enumerate()
        {
            let m = crba(&model, p, [t1, t2]);
            let b = GenVec::from_fn(|i, _| crate::math::sin(i as f64 + k as f64));
            let x = solve_mass_matrix(&m, &b).unwrap();
            let y = cholesky_solve(&m, &b).unwrap();
            assert!(
                (x - y).abs().max() < 1e-12 * y.abs().max().max(1.0),
                "{x} {y}"
            );
            assert!((m * x - b).abs().max() < 1e-12);
        }
        let mut bad = crba(&model, 0.0, [0.3, 0.2]);
        bad[(0, 0)] = f64::NAN;
        assert!(solve_mass_matrix(&bad, &GenVec::zeros()).is_none());
    }

    #[test]
    fn matches_nalgebra_and_rejects_indefinite() {
        let a = MassMatrix::from_fn(|i, j| {
            ((i * 7 + j * 3) % 5) as f64 * 0.1 + if i == j { 1.0 } else { 0.0 }
        });
        let m = a * a.transpose();
        let b = GenVec::from_fn(|i, _| i as f64 - 3.5);
        let x = cholesky_solve(&m, &b).unwrap();
        let y = m.cholesky().unwrap().solve(&b);
        assert!((x - y).abs().max() < 1e-12);
        assert!((m * x - b).abs().max() < 1e-12);
        let mut bad = m;
        bad[(3, 3)] = -1.0;
        assert!(cholesky_solve(&bad, &b).is_none());
        bad[(3, 3)] = f64::NAN;
        assert!(cholesky_solve(&bad, &b).is_none());
    }
}
