//! What every target shares: inputs read in memory through
//! `volshade_formats::open_bytes` (no files), under small limits, and the
//! split of one fuzz input into several named files.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use volshade_formats::{Limits, ReadOptions};

/// Separates the files of a multi-file input (a header and its data file,
/// the slices of a DICOM directory).
pub const NEXT_FILE: &[u8] = b"--volshade-next-file--";

pub fn options() -> ReadOptions {
    ReadOptions {
        limits: Limits {
            max_voxels: 1 << 22,
            max_bytes: 1 << 24,
        },
        ..ReadOptions::default()
    }
}

/// Split `data` at each [`NEXT_FILE`].
pub fn split(data: &[u8]) -> Vec<&[u8]> {
    let mut parts = Vec::new();
    let mut rest = data;
    while let Some(at) = rest.windows(NEXT_FILE.len()).position(|w| w == NEXT_FILE) {
        parts.push(&rest[..at]);
        rest = &rest[at + NEXT_FILE.len()..];
    }
    parts.push(rest);
    parts
}

/// Read one file named `name` holding `data`.
pub fn read_one(name: &str, data: &[u8]) {
    let files = vec![(PathBuf::from(name), data.to_vec())];
    let _ = volshade_formats::open_bytes(&files, Path::new(name), &options());
}
