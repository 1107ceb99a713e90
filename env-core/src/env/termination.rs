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
    /// Every reason, in wire-code order (code `i` is `ALL[i]`).
    pub const ALL: [Termination; 6] = [
        Termination::Success,
        Termination::Crash,
        Termination::Tilt,
        Termination::OutOfBounds,
        Termination::Diverged,
        Termination::Dropped,
    ];

    /// Wire code of an optional reason (bindings and the gRPC protocol): −1 none, 0 success,
    /// 1 crash, 2 tilt, 3 out_of_bounds, 4 diverged, 5 dropped.
    pub fn code_of(t: Option<Termination>) -> i8 {
        t.and_then(|t| Termination::ALL.iter().position(|&x| x == t))
            .map_or(-1, |i| i as i8)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_codes_index_the_reasons_and_names_are_the_serde_names() {
        assert_eq!(Termination::code_of(None), -1);
        for (i, t) in Termination::ALL.iter().enumerate() {
            assert_eq!(Termination::code_of(Some(*t)), i as i8);
            let json = serde_json::to_string(t).unwrap_or_default();
            assert_eq!(json, format!("\"{}\"", t.name()));
        }
    }
}
