//! Rotor mixer with saturation: total thrust `T` and body torques `n_b` → `F1..F4`.
//!
//! Inverse of the plus-layout map of SPEC §2 (`ΣF = T`, `n_x = d(F2 − F4)`,
//! `n_y = d(F3 − F1)`, `n_z = γ(−F1 + F2 − F3 + F4)`):
//! `F1 = T/4 − n_y/(2d) − n_z/(4γ)`, `F2 = T/4 + n_x/(2d) + n_z/(4γ)`,
//! `F3 = T/4 + n_y/(2d) − n_z/(4γ)`, `F4 = T/4 − n_x/(2d) + n_z/(4γ)`.
//!
//! When that leaves `[F_min, F_max]`, priorities are roll/pitch torque first, then collective
//! thrust (shifted as little as possible), then yaw torque (scaled down), and a final clamp.

use nalgebra::Vector3;

use crate::model::Model;

/// The mixer's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixerOutput {
    /// Rotor thrusts, within the limits.
    pub rotor: [f64; 4],
    /// Whether any demand had to be modified to respect the limits.
    pub saturated: bool,
}

/// Largest `a ∈ [0, 1]` with `lo ≤ base_i + a·dir_i ≤ hi` for every rotor.
///
/// A rotor whose room `r` (to the limit it moves towards) covers its whole step, `|r| ≥
/// |dir_i|` with the same sign, allows `r/dir_i ≥ 1` — also after rounding, which is monotone
/// — so it cannot lower `a` below 1 and its division is skipped: the same bits, and in the
/// common unsaturated case no division at all.
fn max_scale(base: &[f64; 4], dir: &[f64; 4], lo: f64, hi: f64) -> f64 {
    let mut a: f64 = 1.0;
    for i in 0..4 {
        if dir[i] > 0.0 {
            let room = hi - base[i];
            if room < dir[i] {
                a = a.min(room / dir[i]);
            }
        } else if dir[i] < 0.0 {
            let room = lo - base[i];
            if room > dir[i] {
                a = a.min(room / dir[i]);
            }
        }
    }
    a.max(0.0)
}

/// Mixes total thrust and body torques into rotor thrusts (see module docs).
pub fn mix(model: &Model, thrust: f64, torque_body: &Vector3<f64>) -> MixerOutput {
    let r = &model.config.rotors;
    let (lo, hi) = (r.thrust_min, r.thrust_max);
    let [kd, kg] = model.mixer_inverse();
    let finite = torque_body.iter().all(|v| v.is_finite());
    let (nx, ny, nz) = if finite {
        (torque_body.x, torque_body.y, torque_body.z)
    } else {
        (0.0, 0.0, 0.0)
    };
    let rp = [-ny * kd, nx * kd, ny * kd, -nx * kd];
    let yaw = [-nz * kg, nz * kg, -nz * kg, nz * kg];
    let t4 = if thrust.is_finite() {
        thrust / 4.0
    } else {
        0.0
    };
    let mut saturated = !thrust.is_finite() || !finite;

    // Roll/pitch first: shift the collective so that they fit, scale them if they cannot.
    // The torques are finite here, so plain comparisons (no NaN handling) do.
    let rp_min = rp
        .iter()
        .copied()
        .fold(f64::INFINITY, |m, v| if v < m { v } else { m });
    let rp_max = rp
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, |m, v| if v > m { v } else { m });
    let (collective, rp_scale) = if rp_max - rp_min <= hi - lo {
        let c = t4.clamp(lo - rp_min, hi - rp_max);
        (c, 1.0)
    } else {
        let s = (hi - lo) / (rp_max - rp_min);
        (0.5 * (lo + hi) - 0.5 * s * (rp_max + rp_min), s)
    };
    if collective != t4 || rp_scale != 1.0 {
        saturated = true;
    }
    let base = [0, 1, 2, 3].map(|i| collective + rp_scale * rp[i]);
    let a = max_scale(&base, &yaw, lo, hi);
    if a < 1.0 {
        saturated = true;
    }
    let rotor = [0, 1, 2, 3].map(|i| (base[i] + a * yaw[i]).clamp(lo, hi));
    MixerOutput { rotor, saturated }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::rotor_wrench;
    use approx::assert_relative_eq;

    #[test]
    fn mixer_inverts_the_rotor_map_inside_the_limits() {
        let m = Model::qms();
        let n = Vector3::new(0.3, -0.2, 0.05);
        let out = mix(&m, 14.0, &n);
        assert!(!out.saturated);
        let w = rotor_wrench(&m, &out.rotor);
        assert_relative_eq!(w.lin.z, 14.0, epsilon = 1e-12);
        assert_relative_eq!(w.ang, n, epsilon = 1e-12);
    }

    #[test]
    fn saturation_keeps_limits_and_roll_pitch() {
        let m = Model::qms();
        // Too much yaw: roll/pitch and thrust kept, yaw reduced.
        let n = Vector3::new(0.2, 0.1, 2.0);
        let out = mix(&m, 14.0, &n);
        assert!(out.saturated);
        let w = rotor_wrench(&m, &out.rotor);
        assert_relative_eq!(w.ang.x, 0.2, epsilon = 1e-12);
        assert_relative_eq!(w.ang.y, 0.1, epsilon = 1e-12);
        assert!(w.ang.z > 0.0 && w.ang.z < 2.0);
        for demand in [
            (100.0, Vector3::new(5.0, 5.0, 5.0)),
            (-3.0, Vector3::zeros()),
            (f64::NAN, Vector3::zeros()),
        ] {
            let out = mix(&m, demand.0, &demand.1);
            assert!(out.rotor.iter().all(|f| (0.0..=8.0).contains(f)));
        }
    }
}
