//! Why an episode ended: [`Termination`] and its wire codes.

use serde::{Deserialize, Serialize};

/// Why an episode terminated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The task succeeded.
    Success,
    /// The body went below `min_height`.
    Crash,
    /// Tilt above `max_tilt`.
    Tilt,
    /// Left the arena.
    OutOfBounds,
    /// The simulation diverged (non-finite or beyond the simulator's limits).
    Diverged,
    /// The object was released away from the place pose.
    Dropped,
}

impl Termination {
    /// Wire code of an optional reason (bindings and the gRPC protocol): −1 none, 0 success,
    /// 1 crash, 2 tilt, 3 out_of_bounds, 4 diverged, 5 dropped.
    pub fn code_of(t: Option<Termination>) -> i8 {
        match t {
            None => -1,
            Some(Termination::Success) => 0,
            Some(Termination::Crash) => 1,
            Some(Termination::Tilt) => 2,
            Some(Termination::OutOfBounds) => 3,
            Some(Termination::Diverged) => 4,
            Some(Termination::Dropped) => 5,
        }
    }

    /// Snake-case name.
    pub fn name(&self) -> &'static str {
        match self {
            Termination::Success => "success",
            Termination::Crash => "crash",
            Termination::Tilt => "tilt",
            Termination::OutOfBounds => "out_of_bounds",
            Termination::Diverged => "diverged",
            Termination::Dropped => "dropped",
        }
    }
}
