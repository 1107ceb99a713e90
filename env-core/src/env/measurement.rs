//! The measurement a control-rate agent gets from the physics-rate sensor (SPEC §5).

use nalgebra::Vector3;

/// `v / |v|`, or zero for a (near-)zero vector.
pub(super) fn unit_or_zero(v: Vector3<f64>) -> Vector3<f64> {
    let n = v.norm();
    if n > 1e-12 { v / n } else { Vector3::zeros() }
}

/// The measurement of one control period from its physics-rate samples: the least-squares
/// line through them, read at the last sample. Unbiased while the state moves at constant
/// rate (a plain mean lags by half a period, which destabilises the 50 Hz loops), with
/// `√((4n − 2)/(n(n + 1)))` of one sample's noise (0.43 for n = 20). ψ is unwrapped from
/// the period's first sample so that angles near ±π fit as one line.
pub(super) struct PeriodFit {
    psi_ref: f64,
    sum: [f64; 8],
    sum_j: [f64; 8],
    n: u32,
}

impl PeriodFit {
    pub(super) fn new(psi_ref: f64) -> Self {
        Self {
            psi_ref,
            sum: [0.0; 8],
            sum_j: [0.0; 8],
            n: 0,
        }
    }

    pub(super) fn add(&mut self, q: &[f64; 8]) {
        self.n += 1;
        let j = f64::from(self.n);
        for k in 0..8 {
            let v = if k == 5 {
                self.psi_ref + crate::kinematics::wrap_angle(q[5] - self.psi_ref)
            } else {
                q[k]
            };
            self.sum[k] += v;
            self.sum_j[k] += j * v;
        }
    }

    /// The fitted value at the last sample; `None` without samples.
    pub(super) fn last(&self) -> Option<[f64; 8]> {
        if self.n == 0 {
            return None;
        }
        let n = f64::from(self.n);
        let jm = 0.5 * (n + 1.0);
        let sjj = n * (n * n - 1.0) / 12.0;
        let mut q = [0.0; 8];
        for k in 0..8 {
            let mean = self.sum[k] / n;
            let slope = if sjj > 0.0 {
                (self.sum_j[k] - jm * self.sum[k]) / sjj
            } else {
                0.0
            };
            q[k] = mean + slope * (n - jm);
        }
        q[5] = crate::kinematics::wrap_angle(q[5]);
        Some(q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_period_fit_is_exact_on_ramps_and_across_the_yaw_wrap() {
        let mut f = PeriodFit::new(3.1);
        let mut last = [0.0; 8];
        for j in 1..=20 {
            let t = f64::from(j) * 1e-3;
            // ψ runs from 3.1 past π, so the wrapped samples jump to −π.
            let psi = crate::kinematics::wrap_angle(3.1 + 2.0 * t);
            last = [
                1.0 + 0.5 * t,
                -2.0 * t,
                3.0,
                0.1 * t,
                0.0,
                psi,
                1.5 - t,
                0.2,
            ];
            f.add(&last);
        }
        let q = f.last().unwrap();
        for k in 0..8 {
            assert!(
                (q[k] - last[k]).abs() < 1e-12,
                "{k}: {} vs {}",
                q[k],
                last[k]
            );
        }
        assert!(PeriodFit::new(0.0).last().is_none());
    }
}
