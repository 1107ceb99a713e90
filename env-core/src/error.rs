//! The crate's one error type. Every fallible public function returns [`Result`]; nothing
//! in this crate panics on user input.

use thiserror::Error;

/// Errors raised by the core: configuration, kinematics, simulation and I/O.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// A configuration value is out of its valid range; `field` is its dotted path.
    #[error("invalid configuration: `{field}`: {reason}")]
    InvalidConfig {
        /// Dotted path of the offending field, e.g. `link1.mass`.
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A configuration file could not be parsed.
    #[error("cannot parse configuration: {0}")]
    Parse(String),
    /// An input had the wrong length or contained a non-finite number.
    #[error("invalid input `{name}`: {reason}")]
    InvalidInput {
        /// Name of the argument.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The requested end-effector pose cannot be reached by the arm / vehicle.
    #[error("unreachable end-effector pose: {0}")]
    Unreachable(String),
    /// The simulation left the domain where it is meaningful (non-finite or diverging state).
    #[error("simulation diverged: {0}")]
    Diverged(String),
    /// A file could not be read or written.
    #[error("i/o error on `{path}`: {reason}")]
    Io {
        /// The path involved.
        path: String,
        /// The operating system's message.
        reason: String,
    },
}

/// Result alias of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn config(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidConfig {
            field: field.into(),
            reason: reason.into(),
        }
    }
    pub(crate) fn input(name: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidInput {
            name: name.into(),
            reason: reason.into(),
        }
    }
    pub(crate) fn io(path: impl Into<String>, err: impl std::fmt::Display) -> Self {
        Error::Io {
            path: path.into(),
            reason: err.to_string(),
        }
    }
}
