//! Controllers (paper §4): quintic reference trajectories in ζ space, the DOB controller of
//! Fig. 3 / eqs. (15)–(21) with its σ loop (eq. 17), and the rotor mixer.

pub mod dob;
pub mod mixer;
pub mod stability;
pub mod trajectory;

pub use dob::{DobChannel, DobController, DobGains, DobOutput, GainPreset};
pub use mixer::{MixerOutput, mix};
pub use stability::{ChannelCheck, eq33_check, eq33_table};
pub use trajectory::{Quintic, ZetaTrajectory};
