//! Episode statistics: the per-episode accumulators and the finished episode's row.

use serde::{Deserialize, Serialize};

/// Statistics of a finished episode.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeStats {
    /// Sum of rewards.
    pub ret: f64,
    /// Agent steps.
    pub length: u64,
    /// Whether the task succeeded.
    pub success: bool,
    /// Final position error (m).
    pub final_pos_err: f64,
    /// Final orientation error (rad).
    pub final_ori_err: f64,
    /// Time after which the error stayed within the task tolerance (s); NaN if it did not.
    pub settling_time: f64,
    /// RMS of the applied `[F1..F4, τ1, τ2]` over physics steps.
    pub effort_rms: f64,
    /// Total variation of the applied inputs per second (chattering).
    pub chattering: f64,
    /// RMS over physics steps of the applied inputs minus the hover inputs of the plant with
    /// what it holds (a quarter of the weight per rotor, no joint torque), over the six
    /// inputs.
    pub effort_above_hover_rms: f64,
    /// Largest excursion of the end-effector beyond its goal along the direction it came from
    /// (m, from where each goal appeared; 0 if it never passed one).
    pub overshoot: f64,
}

impl EpisodeStats {
    /// Names of [`EpisodeStats::to_array`]'s entries.
    pub const FIELDS: [&'static str; 10] = [
        "return",
        "length",
        "success",
        "final_pos_err",
        "final_ori_err",
        "settling_time",
        "effort_rms",
        "chattering",
        "effort_above_hover_rms",
        "overshoot",
    ];

    /// Width of [`EpisodeStats::to_array`].
    pub const WIDTH: usize = Self::FIELDS.len();

    /// The row of an episode that ended, or NaN everywhere (the bindings' and the
    /// protocol's encoding of "no episode ended here").
    pub fn row_or_nan(e: Option<&EpisodeStats>) -> [f64; Self::WIDTH] {
        e.map_or([f64::NAN; Self::WIDTH], EpisodeStats::to_array)
    }

    /// The statistics as a flat row (see [`EpisodeStats::FIELDS`]).
    pub fn to_array(&self) -> [f64; Self::WIDTH] {
        [
            self.ret,
            self.length as f64,
            f64::from(u8::from(self.success)),
            self.final_pos_err,
            self.final_ori_err,
            self.settling_time,
            self.effort_rms,
            self.chattering,
            self.effort_above_hover_rms,
            self.overshoot,
        ]
    }
}

#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub(super) struct Accum {
    pub(super) ret: f64,
    pub(super) effort_sq: f64,
    /// Σ mean((u − u_hover)²) over physics steps.
    pub(super) effort_hover_sq: f64,
    pub(super) tv: f64,
    /// The goal position the approach direction belongs to, and that direction (unit, from
    /// the end-effector where the goal appeared).
    pub(super) goal_pos: [f64; 3],
    pub(super) approach: [f64; 3],
    /// Largest excursion beyond the goal along the approach direction (m).
    pub(super) overshoot: f64,
    pub(super) n_phys: u64,
    pub(super) last_u: Option<[f64; 6]>,
    pub(super) last_violation: Option<f64>,
    /// Track: per segment (sum pos err, sum ori err, count) over its last second.
    pub(super) seg_final: Vec<(f64, f64, u32)>,
}
