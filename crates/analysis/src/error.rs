//! The errors of `benzine-analysis`.

use benzine_io::IoError;
use benzine_tree::TreeError;

/// Errors of the analysis functions and their inputs.
#[derive(Debug, thiserror::Error)]
pub enum AnalysisError {
    /// A particle's position, velocity or mass is NaN or infinite.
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
    /// A parameter is out of its range.
    #[error("parameter {name} = {value} is out of range: {reason}")]
    BadParameter {
        /// The parameter's name.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// The valid range.
        reason: &'static str,
    },
    /// The tree or its neighbour search rejected the input.
    #[error(transparent)]
    Tree(#[from] TreeError),
    /// Two particles (on any ranks) have the same id.
    #[error("particle id {id} appears more than once")]
    DuplicateId {
        /// The id.
        id: u64,
    },
    /// Another rank's input was rejected (that rank's error names it); a
    /// collective analysis fails on every rank together.
    #[error("another rank's input was rejected (its error names the particle or parameter)")]
    OtherRank,
    /// Writing an output file failed.
    #[error(transparent)]
    Io(#[from] IoError),
}

impl AnalysisError {
    pub(crate) fn bad(name: &'static str, value: impl ToString, reason: &'static str) -> Self {
        AnalysisError::BadParameter {
            name,
            value: value.to_string(),
            reason,
        }
    }
}

/// Check that `pos` (and `mass`, `vel` when given) have one entry per
/// particle and are finite, masses positive.
pub(crate) fn check_particles(
    pos: &[[f64; 3]],
    mass: Option<&[f64]>,
    vel: Option<&[[f64; 3]]>,
) -> Result<(), AnalysisError> {
    let n = pos.len();
    const AXES: [&str; 3] = ["position x", "position y", "position z"];
    const VAXES: [&str; 3] = ["velocity x", "velocity y", "velocity z"];
    for (i, x) in pos.iter().enumerate() {
        for k in 0..3 {
            if !x[k].is_finite() {
                return Err(AnalysisError::NonFinite {
                    index: i,
                    field: AXES[k],
                    value: x[k],
                });
            }
        }
    }
    if let Some(m) = mass {
        if m.len() != n {
            return Err(AnalysisError::LengthMismatch {
                field: "mass",
                expected: n,
                found: m.len(),
            });
        }
        for (i, &v) in m.iter().enumerate() {
            if !v.is_finite() {
                return Err(AnalysisError::NonFinite {
                    index: i,
                    field: "mass",
                    value: v,
                });
            }
            if v <= 0.0 {
                return Err(AnalysisError::NonPositiveMass { index: i, value: v });
            }
        }
    }
    if let Some(v) = vel {
        if v.len() != n {
            return Err(AnalysisError::LengthMismatch {
                field: "velocity",
                expected: n,
                found: v.len(),
            });
        }
        for (i, x) in v.iter().enumerate() {
            for k in 0..3 {
                if !x[k].is_finite() {
                    return Err(AnalysisError::NonFinite {
                        index: i,
                        field: VAXES[k],
                        value: x[k],
                    });
                }
            }
        }
    }
    Ok(())
}

/// Check a periodic box side: positive and finite.
pub(crate) fn check_box(l: f64) -> Result<(), AnalysisError> {
    if l.is_finite() && l > 0.0 {
        Ok(())
    } else {
        Err(AnalysisError::bad(
            "box",
            l,
            "the box side must be positive and finite",
        ))
    }
}
