//! The one error type of the formats crate: every message names the file,
//! and for a bad header the field.

use std::fmt;
use std::path::{Path, PathBuf};

#[derive(Debug)]
pub enum FormatError {
    /// The file could not be opened or read.
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The file could not be created, written or renamed into place.
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    /// An output that would replace something other than the intended
    /// regular file (a link, device, FIFO, directory, an input), or an input
    /// that is not a regular file.
    Refused { path: PathBuf, reason: String },
    /// The output name does not say a format this writer produces.
    Extension {
        path: PathBuf,
        expected: &'static str,
    },
    /// A header field is missing, malformed or out of range.
    Header {
        path: PathBuf,
        field: &'static str,
        reason: String,
    },
    /// The file ends before the samples its header declares.
    Truncated {
        path: PathBuf,
        expected: u64,
        found: u64,
    },
    /// A sample type, encoding or transfer syntax this reader does not handle.
    Unsupported { path: PathBuf, what: String },
    /// A slab of planes was asked of a file whose samples cannot be read a
    /// slab at a time (compressed, or a format that does not stream).
    NotStreamed { path: PathBuf, reason: String },
    /// The data cannot be stored in the format (for example too large).
    Unrepresentable { path: PathBuf, reason: String },
}

impl FormatError {
    pub fn header(path: &Path, field: &'static str, reason: impl Into<String>) -> Self {
        FormatError::Header {
            path: path.to_path_buf(),
            field,
            reason: reason.into(),
        }
    }

    pub fn unsupported(path: &Path, what: impl Into<String>) -> Self {
        FormatError::Unsupported {
            path: path.to_path_buf(),
            what: what.into(),
        }
    }

    pub fn read(path: &Path, source: std::io::Error) -> Self {
        FormatError::Read {
            path: path.to_path_buf(),
            source,
        }
    }
}

impl fmt::Display for FormatError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FormatError::Read { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            FormatError::Write { path, source } => write!(f, "cannot write {}: {source}", path.display()),
            FormatError::Refused { path, reason } => write!(f, "{}: {reason}", path.display()),
            FormatError::NotStreamed { path, reason } => write!(f, "{}: {reason}", path.display()),
            FormatError::Extension { path, expected } => {
                write!(f, "{}: the file name must end in {expected}", path.display())
            }
            FormatError::Header { path, field, reason } => write!(f, "{}: header field {field}: {reason}", path.display()),
            FormatError::Truncated { path, expected, found } => write!(
                f,
                "{}: truncated: the header declares {expected} bytes of samples, the file holds {found}",
                path.display()
            ),
            FormatError::Unsupported { path, what } => write!(f, "{}: unsupported {what}", path.display()),
            FormatError::Unrepresentable { path, reason } => write!(f, "{}: {reason}", path.display()),
        }
    }
}

impl std::error::Error for FormatError {
    // No `source`: the read and write messages carry the OS error already,
    // and a chain of causes would print it twice.
}

/// Dimensions as a message prints them: `256 × 256 × 108`.
pub fn dims_text(dims: &[usize]) -> String {
    dims.iter()
        .map(|d| d.to_string())
        .collect::<Vec<_>>()
        .join(" × ")
}
