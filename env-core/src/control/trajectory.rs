//! Quintic polynomial trajectories (paper §4, Craig's textbook form): from `q0` to `q1` in
//! time `T`, ending at rest, `q(τ) = q0 + (q1 − q0)·s(τ) + v0·T·p(τ) + a0·T²·r(τ)` with
//! τ = t/T, `s = 10τ³ − 15τ⁴ + 6τ⁵` (rest to rest), `p = τ − 6τ³ + 8τ⁴ − 3τ⁵` and
//! `r = (τ² − 3τ³ + 3τ⁴ − τ⁵)/2`, which carry an initial velocity v0 and acceleration a0
//! (used when a new set point arrives while the reference is moving). Velocity and
//! acceleration are continuous, so the reference is jerk-bounded at the set points.

/// A scalar quintic segment.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quintic {
    /// Start value.
    pub q0: f64,
    /// End value.
    pub q1: f64,
    /// Start time (s).
    pub t0: f64,
    /// Duration (s); non-positive means a step to `q1` at `t0`.
    pub duration: f64,
    /// Initial velocity.
    pub v0: f64,
    /// Initial acceleration.
    pub a0: f64,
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
        let big_t = self.duration;
        let tau = ((t - self.t0) / big_t).clamp(0.0, 1.0);
        let d = self.q1 - self.q0;
        let (t2, t3) = (tau * tau, tau * tau * tau);
        let s = t3 * (10.0 - 15.0 * tau + 6.0 * t2);
        let ds = 30.0 * t2 * (1.0 - 2.0 * tau + t2) / big_t;
        let dds = 60.0 * tau * (1.0 - 3.0 * tau + 2.0 * t2) / (big_t * big_t);
        let (mut q, mut qd, mut qdd) = (self.q0 + d * s, d * ds, d * dds);
        if self.v0 != 0.0 || self.a0 != 0.0 {
            let t4 = t2 * t2;
            let (v0, a0) = (self.v0, self.a0);
            q += v0 * big_t * (tau - 6.0 * t3 + 8.0 * t4 - 3.0 * t4 * tau)
                + a0 * big_t * big_t * 0.5 * (t2 - 3.0 * t3 + 3.0 * t4 - t4 * tau);
            qd += v0 * (1.0 - 18.0 * t2 + 32.0 * t3 - 15.0 * t4)
                + a0 * big_t * (tau - 4.5 * t2 + 6.0 * t3 - 2.5 * t4);
            qdd += v0 / big_t * (-36.0 * tau + 96.0 * t2 - 60.0 * t3)
                + a0 * (1.0 - 9.0 * tau + 18.0 * t2 - 10.0 * t3);
        }
        if t >= self.t0 && t < self.t0 + big_t {
            (q, qd, qdd)
        } else {
            (q, 0.0, 0.0)
        }
    }
}

/// Six independent quintics, one per ζ = `[X, Y, Z, ψ, θ1, θ2]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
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
                v0: 0.0,
                a0: 0.0,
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
            v0: 0.0,
            a0: 0.0,
        }; 6];
        for k in 0..6 {
            channels[k].q0 = from[k];
            channels[k].q1 = to[k];
        }
        Self { channels }
    }
    /// From the current reference state at `t0` (position, velocity, acceleration of an
    /// earlier trajectory) to `to`, ending at rest after `duration`; yaw unwrapped as in
    /// [`ZetaTrajectory::new`].
    pub fn from_state(
        from: &([f64; 6], [f64; 6], [f64; 6]),
        to: [f64; 6],
        t0: f64,
        duration: f64,
    ) -> Self {
        let mut t = Self::new(from.0, to, t0, duration);
        for k in 0..6 {
            t.channels[k].v0 = from.1[k];
            t.channels[k].a0 = from.2[k];
        }
        t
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

/// The steady lag (s) of a reference re-planned every `period` toward a set point that moves
/// at constant speed, each quintic of `duration` starting from the current reference state
/// (what `setpoint` mode does with a new set point every control step). A set point led by
/// this lag is followed without a lag on ramps. Found by running the re-planning on a unit
/// ramp until it settles.
pub fn replanning_lag(duration: f64, period: f64) -> f64 {
    if !(duration > 0.0 && period > 0.0) || duration <= period {
        // The set point is reached within each period (or at once).
        return period.max(0.0);
    }
    let mut state = (0.0, 0.0, 0.0);
    let steps = (50.0 * duration / period).ceil().max(200.0) as usize;
    for k in 0..steps {
        let t0 = k as f64 * period;
        let c = Quintic {
            q0: state.0,
            q1: t0,
            t0,
            duration,
            v0: state.1,
            a0: state.2,
        };
        state = c.eval(t0 + period);
    }
    steps as f64 * period - state.0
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
            v0: 0.0,
            a0: 0.0,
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
    fn moving_start_matches_boundary_conditions() {
        let c = Quintic {
            q0: 0.5,
            q1: 2.0,
            t0: 1.0,
            duration: 2.0,
            v0: -0.7,
            a0: 1.3,
        };
        let (q, v, a) = c.eval(1.0);
        assert!((q - 0.5).abs() < 1e-15 && (v + 0.7).abs() < 1e-15 && (a - 1.3).abs() < 1e-14);
        let end = 3.0 - 1e-12;
        let (q, v, a) = c.eval(end);
        assert!((q - 2.0).abs() < 1e-9 && v.abs() < 1e-9 && a.abs() < 1e-9);
        let h = 1e-5;
        for &t in &[1.3, 2.0, 2.7] {
            let (_, v, a) = c.eval(t);
            assert!((v - (c.eval(t + h).0 - c.eval(t - h).0) / (2.0 * h)).abs() < 1e-7);
            assert!((a - (c.eval(t + h).1 - c.eval(t - h).1) / (2.0 * h)).abs() < 1e-6);
        }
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

    #[test]
    fn a_set_point_led_by_the_replanning_lag_is_followed_on_a_ramp() {
        let (m, t) = (0.2, 0.02);
        let lag = replanning_lag(m, t);
        assert!(lag > t && lag < m, "{lag}");
        // Re-plan toward the ramp led by the lag: the reference then sits on the ramp itself.
        let mut state = (0.0, 1.0, 0.0);
        for k in 0..400 {
            let t0 = f64::from(k) * t;
            let c = Quintic {
                q0: state.0,
                q1: t0 + lag,
                t0,
                duration: m,
                v0: state.1,
                a0: state.2,
            };
            state = c.eval(t0 + t);
        }
        let now = 400.0 * t;
        assert!((state.0 - now).abs() < 1e-9, "{} vs {now}", state.0);
        // The speed at the samples ripples a little (the quintics end at rest).
        assert!((state.1 - 1.0).abs() < 1e-4, "{}", state.1);
        // Within one period, the set point is reached: the lag is that period.
        assert_eq!(replanning_lag(0.02, 0.02), 0.02);
    }
}
