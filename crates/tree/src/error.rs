//! The errors of `benzine-tree`.

/// Errors of the gravity calculation and its inputs.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum TreeError {
    /// A particle's position, mass or softening is NaN or infinite.
    #[error("particle {index}: {field} is not finite ({value})")]
    NonFinite {
        /// Index of the particle in the input arrays.
        index: usize,
        /// The field, e.g. "position y".
        field: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A particle's mass is zero or negative.
    #[error("particle {index}: mass must be positive, got {value}")]
    NonPositiveMass {
        /// Index of the particle.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A particle's softening is negative.
    #[error("particle {index}: softening must not be negative, got {value}")]
    NegativeSoftening {
        /// Index of the particle.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// Input arrays differ in length.
    #[error("{field} has {found} entries, but there are {expected} positions")]
    LengthMismatch {
        /// The array's name.
        field: &'static str,
        /// Number of positions.
        expected: usize,
        /// Length of this array.
        found: usize,
    },
    /// An option is out of its range.
    #[error("option {name} = {value} is out of range: {reason}")]
    BadOption {
        /// The option's name.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// The valid range.
        reason: &'static str,
    },
    /// Another rank found bad input (its own error is reported there).
    #[error("another rank rejected its input; see that rank's error")]
    OtherRank,
}
