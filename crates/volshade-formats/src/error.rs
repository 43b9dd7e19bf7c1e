//! The one error type of the formats crate: every message names the file.

use std::fmt;
use std::path::PathBuf;

#[derive(Debug)]
pub enum FormatError {
    /// The file could not be created, written or renamed into place.
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The output name does not say a format this writer produces.
    Extension {
        path: PathBuf,
        expected: &'static str,
    },
    /// The data cannot be stored in the format (for example too large).
    Unrepresentable { path: PathBuf, reason: String },
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FormatError::Write { path, source } => {
                write!(f, "cannot write {}: {source}", path.display())
            }
            FormatError::Extension { path, expected } => {
                write!(
                    f,
                    "{}: the file name must end in {expected}",
                    path.display()
                )
            }
            FormatError::Unrepresentable { path, reason } => {
                write!(f, "{}: {reason}", path.display())
            }
        }
    }
}

impl std::error::Error for FormatError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            FormatError::Write { source, .. } => Some(source),
            _ => None,
        }
    }
}
