//! The Rust errors of benzine as Python exceptions.
//!
//! The exception classes live in the pure-Python module `benzine._errors`
//! (so that they can inherit from two bases, e.g. `InputError` from both
//! `BenzineError` and `ValueError`); this module imports them once and
//! raises them with the Rust error's message, which names the particle,
//! field, option or file.
//!
//! | Rust error | Python exception |
//! | --- | --- |
//! | bad array values, lengths, shapes, dtypes; a bad gas particle | `InputError` (`ValueError`) |
//! | an option out of range (gravity, SPH), a bad run parameter | `ParameterError` (`ValueError`) |
//! | the OS refused a read or write | `FileError` (`OSError`, `errno` and `filename` set) |
//! | a file that is not valid Tipsy, a damaged checkpoint | `FormatError` (a `FileError`) |
//! | anything else | `BenzineError` |

use std::path::Path;

use benzine_analysis::AnalysisError;
use benzine_io::IoError;
use benzine_sph::SphError;
use benzine_sph::cooling::CoolingError;
use benzine_tree::TreeError;
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::PyType;

/// The module that defines the exception classes.
const ERRORS_MODULE: &str = "benzine._errors";

static BENZINE_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static INPUT_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static PARAMETER_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static FILE_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();
static FORMAT_ERROR: PyOnceLock<Py<PyType>> = PyOnceLock::new();

/// The Python exception classes of benzine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// `benzine.BenzineError`, the base of all.
    Benzine,
    /// `benzine.InputError`: bad arrays (values, shapes, dtypes, lengths).
    Input,
    /// `benzine.ParameterError`: an option out of its range.
    Parameter,
    /// `benzine.FileError`: the operating system refused a file operation.
    File,
    /// `benzine.FormatError`: a file's contents are not the format.
    Format,
}

impl Class {
    fn type_object<'py>(self, py: Python<'py>) -> PyResult<&'py Bound<'py, PyType>> {
        let (cell, name) = match self {
            Class::Benzine => (&BENZINE_ERROR, "BenzineError"),
            Class::Input => (&INPUT_ERROR, "InputError"),
            Class::Parameter => (&PARAMETER_ERROR, "ParameterError"),
            Class::File => (&FILE_ERROR, "FileError"),
            Class::Format => (&FORMAT_ERROR, "FormatError"),
        };
        cell.import(py, ERRORS_MODULE, name)
    }
}

/// An exception of `class` with message `msg`.
pub fn error(py: Python<'_>, class: Class, msg: impl Into<String>) -> PyErr {
    match class.type_object(py) {
        Ok(ty) => PyErr::from_type(ty.clone(), msg.into()),
        // benzine._errors could not be imported: say so rather than
        // losing the message.
        Err(e) => e,
    }
}

/// `InputError(msg)`.
pub fn input_error(py: Python<'_>, msg: impl Into<String>) -> PyErr {
    error(py, Class::Input, msg)
}

/// `ParameterError(msg)`.
pub fn parameter_error(py: Python<'_>, msg: impl Into<String>) -> PyErr {
    error(py, Class::Parameter, msg)
}

/// The exception class of a tree error.
fn tree_class(e: &TreeError) -> Class {
    match e {
        TreeError::NonFinite { .. }
        | TreeError::NonPositiveMass { .. }
        | TreeError::NegativeSoftening { .. }
        | TreeError::LengthMismatch { .. } => Class::Input,
        // A particle's softening too large for the periodic box.
        TreeError::BadOption {
            name: "softening", ..
        } => Class::Input,
        TreeError::BadOption { .. } => Class::Parameter,
        #[allow(unreachable_patterns)] // variants the tree crate may add
        _ => Class::Benzine,
    }
}

/// A gravity error as its exception.
pub fn tree_error(py: Python<'_>, e: &TreeError) -> PyErr {
    error(py, tree_class(e), e.to_string())
}

/// The exception class of an SPH error: a bad option (`n_smooth`,
/// `gamma`, ...) is a `ParameterError`, a bad particle an `InputError`,
/// the neighbour search's refusals as for gravity.
pub fn sph_class(e: &SphError) -> Class {
    match e {
        SphError::BadOption { .. } => Class::Parameter,
        SphError::BadParticle { .. } | SphError::LengthMismatch { .. } => Class::Input,
        SphError::Tree(t) => tree_class(t),
        SphError::OtherRank => Class::Benzine,
        SphError::Cooling(c) => cooling_class(c),
    }
}

/// The exception class of a cooling error: bad densities, temperatures
/// or energies are an `InputError`, a redshift outside the table a
/// `ParameterError`, the rest (tables, convergence) a `BenzineError`.
pub fn cooling_class(e: &CoolingError) -> Class {
    match e {
        CoolingError::BadInput {
            name: "redshift", ..
        }
        | CoolingError::RedshiftOutOfTable { .. } => Class::Parameter,
        CoolingError::BadInput { .. } => Class::Input,
        _ => Class::Benzine,
    }
}

/// An analysis error as its exception: bad particles are an
/// `InputError`, a parameter out of range a `ParameterError`, the tree's
/// and the file writers' as theirs.
pub fn analysis_error(py: Python<'_>, e: &AnalysisError) -> PyErr {
    let class = match e {
        AnalysisError::NonFinite { .. }
        | AnalysisError::NonPositiveMass { .. }
        | AnalysisError::LengthMismatch { .. }
        | AnalysisError::DuplicateId { .. } => Class::Input,
        AnalysisError::BadParameter { .. } => Class::Parameter,
        AnalysisError::Tree(t) => tree_class(t),
        // Python runs one rank: not met, but a BenzineError if it were.
        AnalysisError::OtherRank => Class::Benzine,
        AnalysisError::Io(io) => return io_error(py, io, Direction::Write),
    };
    error(py, class, e.to_string())
}

/// An SPH error as its exception, with the whole Rust message.
pub fn sph_error(py: Python<'_>, e: &SphError) -> PyErr {
    error(py, sph_class(e), e.to_string())
}

/// Whether a file error arose reading or writing: a store that fails its
/// checks is the file's fault on reading, the caller's on writing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// Reading a file.
    Read,
    /// Writing a file.
    Write,
}

/// The path an I/O error names, if any.
fn io_error_path(e: &IoError) -> Option<&Path> {
    match e {
        IoError::Io { path, .. }
        | IoError::BadHeader { path, .. }
        | IoError::Truncated { path, .. }
        | IoError::TrailingBytes { path, .. }
        | IoError::BadValue { path, .. }
        | IoError::InvalidParticles { path, .. }
        | IoError::Unwritable { path, .. }
        | IoError::CannotWrite { path, .. }
        | IoError::Parse { path, .. }
        | IoError::Hdf5 { path, .. }
        | IoError::Layout { path, .. }
        | IoError::Hdf5Disabled { path } => Some(path),
        #[allow(unreachable_patterns)]
        _ => None,
    }
}

/// A file-format error as its exception, with `filename` (and for OS
/// errors `errno`) set on the `OSError` subclasses.
pub fn io_error(py: Python<'_>, e: &IoError, dir: Direction) -> PyErr {
    let class = match e {
        IoError::Io { .. } => Class::File,
        IoError::BadOption { .. } => Class::Parameter,
        // Built without HDF5 (the Python wrapper says so first).
        IoError::Hdf5Disabled { .. } => Class::Benzine,
        IoError::InvalidParticles { .. } if dir == Direction::Read => Class::Format,
        IoError::InvalidParticles { .. }
        | IoError::Unwritable { .. }
        | IoError::CannotWrite { .. } => Class::Input,
        _ => Class::Format,
    };
    let msg = e.to_string();
    let Ok(ty) = class.type_object(py) else {
        return error(py, class, msg);
    };
    let build = || -> PyResult<PyErr> {
        let exc = ty.call1((msg.as_str(),))?;
        if let Some(path) = io_error_path(e)
            && matches!(class, Class::File | Class::Format)
        {
            exc.setattr("filename", path.to_string_lossy().into_owned())?;
        }
        if let IoError::Io { source, .. } = e
            && let Some(code) = source.raw_os_error()
        {
            exc.setattr("errno", code)?;
        }
        Ok(PyErr::from_value(exc))
    };
    build().unwrap_or_else(|err| err)
}
