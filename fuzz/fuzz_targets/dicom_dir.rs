//! Fuzz a DICOM directory in memory: the input is up to 8 slice files
//! separated by `--volshade-next-file--`, read as the directory `series/`
//! (sorting, series grouping, gaps, rescale across slices).
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use std::path::{Path, PathBuf};

fuzz_target!(|data: &[u8]| {
    let files: Vec<(PathBuf, Vec<u8>)> = common::split(data)
        .into_iter()
        .take(8)
        .enumerate()
        .map(|(k, bytes)| (PathBuf::from(format!("series/{k:02}.dcm")), bytes.to_vec()))
        .collect();
    let _ = volshade_formats::open_bytes(&files, Path::new("series"), &common::options());
});
