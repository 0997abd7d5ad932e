//! Errors and their exit codes.
//!
//! Contract: every failure a user can cause (a bad file, a bad flag, a value out of
//! range) is an [`Error::Input`] and maps to exit code 2, with a message that names
//! the file, line or field. Everything else (I/O failures on good input, Embree
//! failures, a diverging training run) is [`Error::Runtime`], exit code 1.

use std::path::Path;

/// The crate's error type: bad input (exit 2) or a run-time failure (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The user's input is wrong: names what and where. Exit code 2.
    #[error("{0}")]
    Input(String),
    /// Something failed while running on valid input. Exit code 1.
    #[error("{0}")]
    Runtime(String),
}

/// Shorthand for results carrying [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// A bad-input error (exit code 2).
    pub fn input(message: impl Into<String>) -> Self {
        Error::Input(message.into())
    }

    /// A run-time error (exit code 1).
    pub fn runtime(message: impl Into<String>) -> Self {
        Error::Runtime(message.into())
    }

    /// A bad-input error about a file: `"{path}: {message}"`.
    pub fn in_file(path: &Path, message: impl std::fmt::Display) -> Self {
        Error::Input(format!("{}: {message}", path.display()))
    }

    /// The process exit code for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input(_) => 2,
            Error::Runtime(_) => 1,
        }
    }
}

impl From<std::io::Error> for Error {
    fn from(error: std::io::Error) -> Self {
        Error::Runtime(format!("I/O error: {error}"))
    }
}
