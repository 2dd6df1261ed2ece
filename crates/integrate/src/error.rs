//! The one error type of `benzine-integrate`.

use std::path::PathBuf;

use benzine_io::IoError;
use benzine_particles::ParticleError;
use benzine_tree::TreeError;
use benzine_tree::domain::DomainError;

/// Everything that can stop a run: bad parameters or particles, an error
/// of the force calculation or the domain decomposition, a file that cannot
/// be read or written. Every variant names what it is about (the parameter,
/// the particle, the file and byte offset).
#[derive(Debug, thiserror::Error)]
pub enum IntegrateError {
    /// The cosmological parameters or a time outside their range.
    #[error("cosmology: {reason}")]
    Cosmology {
        /// What is wrong.
        reason: String,
    },
    /// A run parameter is out of range or inconsistent with another.
    #[error("parameter {name} = {value}: {reason}")]
    Param {
        /// The parameter, as `table.name` of the TOML file.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// What is wrong.
        reason: String,
    },
    /// The parameters failed their checks.
    #[error(transparent)]
    Params(#[from] crate::params::ParamError),
    /// A feature the parameters ask for that this build cannot do yet.
    #[error("{what} is not available: {reason}")]
    Unsupported {
        /// The feature.
        what: &'static str,
        /// Why, and what it waits for.
        reason: &'static str,
    },
    /// The particles failed their checks.
    #[error("particles: {0}")]
    Particles(#[from] ParticleError),
    /// A gas particle's state is invalid or became invalid.
    #[error("gas particle id {id}: {reason}")]
    Gas {
        /// The particle's id.
        id: u64,
        /// What is wrong.
        reason: String,
    },
    /// The SPH calculation refused its input.
    #[error("SPH: {0}")]
    Sph(#[from] benzine_sph::SphError),
    /// The gravity calculation refused its input.
    #[error("gravity: {0}")]
    Tree(#[from] TreeError),
    /// The domain decomposition refused its input.
    #[error("domain decomposition: {0}")]
    Domain(#[from] DomainError),
    /// A snapshot could not be read or written.
    #[error(transparent)]
    Io(#[from] IoError),
    /// A checkpoint file is damaged, truncated or of another format.
    #[error("{}: byte offset {offset}: {reason}", .path.display())]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// The byte offset where reading failed.
        offset: u64,
        /// What is wrong there.
        reason: String,
    },
    /// The operating system refused a file operation.
    #[error("{}: {source}", .path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The SPH (or other) hook reported an error.
    #[error("hydrodynamics: {0}")]
    Hydro(String),
    /// Another rank hit an error (its own message says which).
    #[error("another rank stopped with an error; see that rank's message")]
    OtherRank,
}
