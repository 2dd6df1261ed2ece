//! The errors of the parameter readers: [`ParamError`] and the
//! [`Location`] (file and line) every variant carries.

use std::fmt;
use std::path::PathBuf;

/// Where in a parameter source a problem sits: the file (or the name given
/// to a string) and, when known, the 1-based line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    /// The file, or the name the caller gave to a string.
    pub origin: String,
    /// 1-based line, when the source gives one.
    pub line: Option<usize>,
}

impl Location {
    pub(super) fn new(origin: &str, line: Option<usize>) -> Location {
        Location {
            origin: origin.to_string(),
            line,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{l}", self.origin),
            None => write!(f, "{}", self.origin),
        }
    }
}

fn did_you_mean(s: &Option<String>) -> String {
    match s {
        Some(s) => format!(": did you mean {s}?"),
        None => String::new(),
    }
}

/// Everything that can be wrong with a parameter file. Every variant names
/// the file (and the line when known); those about one value name the key,
/// the value and what would be valid.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// The file could not be read.
    #[error("{}: cannot read the parameter file: {source}", .path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML.
    #[error("{at}: not valid TOML: {message}")]
    Syntax {
        /// Where.
        at: Location,
        /// The TOML parser's message.
        message: String,
    },
    /// A table benzine does not have.
    #[error(
        "{at}: unknown table [{table}] (the tables are [run], [gravity], \
         [cosmology], [gas]){}",
        did_you_mean(.suggestion)
    )]
    UnknownTable {
        /// Where.
        at: Location,
        /// The table as written.
        table: String,
        /// The closest valid table, if one is close.
        suggestion: Option<String>,
    },
    /// A key benzine does not have.
    #[error("{at}: unknown parameter {key}{}", did_you_mean(.suggestion))]
    UnknownKey {
        /// Where.
        at: Location,
        /// The key as written (`table.key`).
        key: String,
        /// The closest valid key, if one is close.
        suggestion: Option<String>,
    },
    /// A value of the wrong type.
    #[error("{at}: {key} = {found}: expected {expected}")]
    WrongType {
        /// Where.
        at: Location,
        /// The key (`table.key`, or the GASOLINE name with benzine's).
        key: String,
        /// What the key takes.
        expected: &'static str,
        /// The value as written.
        found: String,
    },
    /// A value outside its valid range.
    #[error("{at}: {key} = {value} is out of range: it must be {range}")]
    OutOfRange {
        /// Where.
        at: Location,
        /// The key (`table.key`, or the GASOLINE name with benzine's).
        key: String,
        /// The value as written.
        value: String,
        /// The valid range, in words.
        range: String,
    },
    /// A value that is valid alone but not with the others, or that benzine
    /// does not support.
    #[error("{at}: {key}: {message}")]
    Invalid {
        /// Where.
        at: Location,
        /// The key or keys concerned.
        key: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// A line of a GASOLINE `.param` file that is not `key = value`.
    #[error("{at}: cannot read this line ({reason}): `{text}`")]
    BadLine {
        /// Where.
        at: Location,
        /// The line as written.
        text: String,
        /// What is wrong with it.
        reason: &'static str,
    },
}

impl ParamError {
    /// The location of the problem, if it has one (all but [`ParamError::Io`]).
    pub fn location(&self) -> Option<&Location> {
        match self {
            ParamError::Io { .. } => None,
            ParamError::Syntax { at, .. }
            | ParamError::UnknownTable { at, .. }
            | ParamError::UnknownKey { at, .. }
            | ParamError::WrongType { at, .. }
            | ParamError::OutOfRange { at, .. }
            | ParamError::Invalid { at, .. }
            | ParamError::BadLine { at, .. } => Some(at),
        }
    }
}
