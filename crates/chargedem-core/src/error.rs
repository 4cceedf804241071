//! Errors of the core: each names the offending value and what is allowed.

use std::fmt;

/// An error raised by the core. The message is one line meant for the user.
#[derive(Debug, Clone, PartialEq)]
pub enum Error {
    /// A parameter is outside its allowed range.
    InvalidParameter {
        /// Parameter name as the user spells it (e.g. `contact.k_load`).
        name: String,
        /// The value given, formatted.
        value: String,
        /// What is allowed.
        allowed: String,
    },
    /// Array arguments have inconsistent shapes.
    Shape(String),
    /// The simulation left its valid state (a grain escaped, a value became non-finite).
    Unstable(String),
    /// A setup could not be completed (insertion failed, box too small).
    Setup(String),
}

impl Error {
    /// Build an [`Error::InvalidParameter`].
    pub fn invalid(name: &str, value: impl fmt::Display, allowed: &str) -> Self {
        Error::InvalidParameter { name: name.to_string(), value: value.to_string(), allowed: allowed.to_string() }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::InvalidParameter { name, value, allowed } => {
                write!(f, "{name} = {value} is not allowed: {allowed}")
            }
            Error::Shape(m) | Error::Unstable(m) | Error::Setup(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for Error {}

/// Result alias of the core.
pub type Result<T> = std::result::Result<T, Error>;
