//! Quintic polynomial trajectories (paper §4, Craig's textbook form): from `q0` to `q1` in
//! time `T` with zero velocity and acceleration at both ends,
//! `s(τ) = 10τ³ − 15τ⁴ + 6τ⁵`, τ = t/T, so the reference is jerk-free at the set points.

/// A scalar quintic segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quintic {
    /// Start value.
    pub q0: f64,
    /// End value.
    pub q1: f64,
    /// Start time (s).
    pub t0: f64,
    /// Duration (s); non-positive means a step to `q1` at `t0`.
    pub duration: f64,
}

impl Quintic {
    /// Position, velocity and acceleration at time `t`.
    #[inline]
    pub fn eval(&self, t: f64) -> (f64, f64, f64) {
        if self.duration <= 0.0 {
            return if t < self.t0 {
                (self.q0, 0.0, 0.0)
            } else {
                (self.q1, 0.0, 0.0)
            };
        }
        let tau = ((t - self.t0) / self.duration).clamp(0.0, 1.0);
        let d = self.q1 - self.q0;
        let (t2, t3) = (tau * tau, tau * tau * tau);
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / self.duration;
        let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (self.duration * self.duration);
        let inside = t > self.t0 && t < self.t0 + self.duration;
        if inside {
            (self.q0 + d * s, d * ds, d * dds)
        } else {
            (self.q0 + d * s, 0.0, 0.0)
        }
    }
}

/// Six independent quintics, one per ζ = `[X, Y, Z, ψ, θ1, θ2]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZetaTrajectory {
    /// The channels.
    pub channels: [Quintic; 6],
}

impl ZetaTrajectory {
    /// Holds `zeta` forever.
    pub fn hold(zeta: [f64; 6]) -> Self {
        Self {
            channels: zeta.map(|q| Quintic {
                q0: q,
                q1: q,
                t0: 0.0,
                duration: 0.0,
            }),
        }
    }
    /// From `from` to `to` starting at `t0` over `duration`. The yaw channel takes the
    /// shorter way round (`to[3]` is unwrapped next to `from[3]`).
    pub fn new(from: [f64; 6], to: [f64; 6], t0: f64, duration: f64) -> Self {
        let mut to = to;
        to[3] = from[3] + crate::kinematics::wrap_angle(to[3] - from[3]);
        let mut channels = [Quintic {
            q0: 0.0,
            q1: 0.0,
            t0,
            duration,
        }; 6];
        for k in 0..6 {
            channels[k].q0 = from[k];
            channels[k].q1 = to[k];
        }
        Self { channels }
    }
    /// The end point.
    pub fn end(&self) -> [f64; 6] {
        self.channels.map(|c| c.q1)
    }
    /// `(ζ_ref, ζ̇_ref, ζ̈_ref)` at time `t`.
    #[inline]
    pub fn eval(&self, t: f64) -> ([f64; 6], [f64; 6], [f64; 6]) {
        let mut q = [0.0; 6];
        let mut qd = [0.0; 6];
        let mut qdd = [0.0; 6];
        for k in 0..6 {
            (q[k], qd[k], qdd[k]) = self.channels[k].eval(t);
        }
        (q, qd, qdd)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boundary_conditions_and_derivatives() {
        let c = Quintic {
            q0: 1.0,
            q1: -2.0,
            t0: 3.0,
            duration: 4.0,
        };
        assert_eq!(c.eval(3.0), (1.0, 0.0, 0.0));
        assert_eq!(c.eval(7.0).0, -2.0);
        assert_eq!(c.eval(100.0), (-2.0, 0.0, 0.0));
        // Velocity and acceleration are the derivatives of position (central differences).
        let h = 1e-5;
        for &t in &[3.3, 4.0, 5.0, 6.5] {
            let (_, v, a) = c.eval(t);
            let dv = (c.eval(t + h).0 - c.eval(t - h).0) / (2.0 * h);
            let da = (c.eval(t + h).1 - c.eval(t - h).1) / (2.0 * h);
            assert!((v - dv).abs() < 1e-7, "{v} {dv}");
            assert!((a - da).abs() < 1e-6, "{a} {da}");
        }
        // Midpoint is halfway, by symmetry.
        assert!((c.eval(5.0).0 + 0.5).abs() < 1e-15);
    }

    #[test]
    fn yaw_takes_the_short_way() {
        let t = ZetaTrajectory::new(
            [0.0, 0.0, 0.0, 3.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, -3.0, 0.0, 0.0],
            0.0,
            1.0,
        );
        assert!((t.end()[3] - (2.0 * std::f64::consts::PI - 3.0)).abs() < 1e-12);
    }
}
