//! Controllers (paper §4): quintic reference trajectories in ζ space, the DOB controller of
//! Fig. 3 / eqs. (15)–(21) with its σ loop (eq. 17), the FMRLC comparison controller, and the
//! rotor mixer.

pub mod dob;
pub mod fmrlc;
pub mod mixer;
pub mod stability;
pub mod trajectory;

pub use dob::{DobChannel, DobController, DobGains, DobOutput, GainPreset, sigma_loop_and_mix};
pub use fmrlc::{FmrlcChannel, FmrlcController, FmrlcGains};
pub use mixer::{MixerOutput, mix};
pub use stability::{ChannelCheck, eq33_check};
pub use trajectory::{Quintic, ZetaTrajectory, replanning_lag};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::Model;

/// Which ζ controller tracks references: the paper's DOB or its FMRLC comparison.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    /// The disturbance-observer controller (eqs. 15–21).
    #[default]
    Dob,
    /// Fuzzy model reference learning control.
    Fmrlc,
}

impl ControllerKind {
    /// Every kind.
    pub const ALL: [ControllerKind; 2] = [ControllerKind::Dob, ControllerKind::Fmrlc];

    /// The name used in configurations and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Dob => "dob",
            ControllerKind::Fmrlc => "fmrlc",
        }
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "dob" => Ok(Self::Dob),
            "fmrlc" => Ok(Self::Fmrlc),
            other => Err(Error::input(
                "controller",
                format!("unknown controller `{other}` (known: dob, fmrlc)"),
            )),
        }
    }
}

/// A reference-tracking controller of either kind, with one interface. The DOB stays inline
/// (it is the hot path of every env); the FMRLC's rule bases (~6 KiB) live on the heap.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Controller {
    /// DOB.
    Dob(DobController),
    /// FMRLC.
    Fmrlc(Box<FmrlcController>),
}

impl Controller {
    /// Which kind this is.
    pub fn kind(&self) -> ControllerKind {
        match self {
            Controller::Dob(_) => ControllerKind::Dob,
            Controller::Fmrlc(_) => ControllerKind::Fmrlc,
        }
    }

    /// A controller of `kind` reset at `q_meas`: DOB with `dob_gains` (its disturbance
    /// estimates at the gravity load with `payload_kg`), FMRLC with `fmrlc_gains` (which knows
    /// only the empty-handed plant).
    pub fn new(
        kind: ControllerKind,
        dob_gains: &DobGains,
        fmrlc_gains: &FmrlcGains,
        model: &Model,
        q_meas: &[f64; 8],
        payload_kg: f64,
    ) -> Result<Self> {
        Ok(match kind {
            ControllerKind::Dob => Controller::Dob(DobController::new(
                dob_gains.clone(),
                model,
                q_meas,
                payload_kg,
            )?),
            ControllerKind::Fmrlc => Controller::Fmrlc(Box::new(FmrlcController::new(
                fmrlc_gains.clone(),
                model,
                q_meas,
            )?)),
        })
    }

    /// One call tracking `(ζ_ref, ζ̇_ref, ζ̈_ref)`.
    #[inline]
    pub fn step(
        &mut self,
        model: &Model,
        q_meas: &[f64; 8],
        zeta_ref: &([f64; 6], [f64; 6], [f64; 6]),
        dt: f64,
    ) -> DobOutput {
        match self {
            Controller::Dob(c) => c.step(model, q_meas, zeta_ref, dt),
            Controller::Fmrlc(c) => c.step(model, q_meas, zeta_ref, dt),
        }
    }

    /// One call tracking `(ζ_ref, ζ̇_ref, ζ̈_ref)` with `residual` added to the DOB's ζ
    /// desired accelerations and `sigma_residual`, if any, to its σ loop's
    /// ([`DobController::step_residual`]). FMRLC has no q̈_des to correct and returns zero
    /// inputs here; validation rejects such configurations.
    #[inline]
    pub fn step_residual(
        &mut self,
        model: &Model,
        q_meas: &[f64; 8],
        zeta_ref: &([f64; 6], [f64; 6], [f64; 6]),
        residual: &[f64; 6],
        sigma_residual: Option<&[f64; 2]>,
        dt: f64,
    ) -> DobOutput {
        match self {
            Controller::Dob(c) => {
                c.step_residual(model, q_meas, zeta_ref, residual, sigma_residual, dt)
            }
            Controller::Fmrlc(_) => DobOutput::default(),
        }
    }

    /// One call from given ζ desired accelerations (the DOB inner loop). FMRLC tracks
    /// references only and returns zero inputs here; environment configurations that would
    /// ask it are rejected by validation.
    #[inline]
    pub fn step_acceleration(
        &mut self,
        model: &Model,
        q_meas: &[f64; 8],
        qdd_des_zeta: &[f64; 6],
        dt: f64,
    ) -> DobOutput {
        match self {
            Controller::Dob(c) => c.step_acceleration(model, q_meas, qdd_des_zeta, dt),
            Controller::Fmrlc(_) => DobOutput::default(),
        }
    }

    /// Velocity estimates `[Ẋ, Ẏ, Ż, φ̇, θ̇, ψ̇, θ̇1, θ̇2]`.
    pub fn velocity_estimates(&self) -> [f64; 8] {
        match self {
            Controller::Dob(c) => c.velocity_estimates(),
            Controller::Fmrlc(c) => c.velocity_estimates(),
        }
    }

    /// ζ velocity estimates.
    pub fn zeta_velocity(&self) -> [f64; 6] {
        match self {
            Controller::Dob(c) => c.zeta_velocity(),
            Controller::Fmrlc(c) => c.zeta_velocity(),
        }
    }
}
