//! # quadmanip-core
//!
//! Exact simulator, kinematics and disturbance-observer control of the Quadrotor
//! Manipulation System (QMS): a quadrotor with a 2-DOF arm under its centre, after
//! *Position analysis and control of a new quadrotor manipulation system* (the paper's
//! equation numbers are cited in each module).
//!
//! - [`model`]: the plant as data (`qms` preset, TOML) and the validated [`Model`];
//! - [`kinematics`]: FK/IK, eqs. (1)–(13);
//! - [`dynamics`]: floating-base RNEA / CRBA / forward dynamics and RK4, eq. (14);
//! - [`sim`]: the simulator (payload pick/release, motor lag, divergence checks);
//! - [`control`]: quintic trajectories, the DOB controller (eqs. 15–21), FMRLC (the paper's
//!   comparison controller), the mixer;
//! - [`scenario`]: the paper's §5 pick/release scenario and its summary;
//! - [`task`], [`env`], [`batch`]: the RL tasks, one environment, and the vectorised batch;
//! - [`math`]: the elementary functions, the same bits on every machine;
//! - [`lanes`]: the number types of the single-env and the grouped physics.
//!
//! The crate has no Python, network or async dependency.

pub mod asynchronous;
pub mod batch;
pub mod bench;
pub mod control;
pub mod dynamics;
pub mod env;
pub mod error;
pub mod eval;
pub mod kinematics;
pub mod lanes;
pub mod math;
pub mod model;
pub mod output;
pub mod render;
pub mod rng;
pub mod scenario;
pub mod sim;
pub mod spatial;
pub mod task;

pub use error::{Error, Result};
pub use model::{Model, PlantConfig};
