//! # volshade-formats
//!
//! Files in and out of volshade, one folder per format. Every writer goes
//! through [`output::write_atomically`]: the bytes go to a temporary file
//! beside the target, which is renamed over it only when complete, so a
//! failure never leaves a partial output file.

#![forbid(unsafe_code)]

pub mod error;
pub mod nifti;
pub mod output;
pub mod png;

pub use error::FormatError;
