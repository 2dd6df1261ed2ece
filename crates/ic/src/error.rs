//! The crate's error type.

use std::path::PathBuf;

/// What can go wrong making initial conditions.
#[derive(Debug, thiserror::Error)]
pub enum IcError {
    /// A parameter is out of range or not finite.
    #[error("parameter {name} = {value}: {reason}")]
    Parameter {
        /// The parameter's name (as the CLI and Python spell it).
        name: &'static str,
        /// Its value, as text.
        value: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A transfer-function or power-spectrum table cannot be read or
    /// makes no sense.
    #[error("{}{}: {message}", path.display(), line.map(|l| format!(", line {l}")).unwrap_or_default())]
    Table {
        /// The table's file.
        path: PathBuf,
        /// The 1-based line, where one is to blame.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
}

impl IcError {
    pub(crate) fn param(
        name: &'static str,
        value: impl ToString,
        reason: impl Into<String>,
    ) -> Self {
        IcError::Parameter {
            name,
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}
