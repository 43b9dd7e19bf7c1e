//! # volshade-settings
//!
//! What a rendering's flags mean, in one place for every front end: the
//! `volshade` program, the Python binding and `volshade-mpi` parse the same
//! clap structures ([`flags`]), read INPUT the same way ([`input`]: a file,
//! a directory of DICOM slices, a generated volume, or an array in memory)
//! and turn them into the same `RenderSettings` ([`settings`]), so a frame
//! of the same flags is the same bytes from each. It renders nothing.
//!
//! Its functions return `anyhow::Result`: each error is one line naming the
//! flag or the file, printed as it is by every front end.

#![forbid(unsafe_code)]

pub mod flag_grammar;
pub mod flags;
pub mod input;
pub mod settings;
pub mod slab_input;
