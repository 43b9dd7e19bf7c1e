//! Fuzz a detached MetaImage header with its data file, in memory: the input is
//! `HEADER --volshade-next-file-- DATA` (the seed's header names `d.raw`).
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use std::path::{Path, PathBuf};

fuzz_target!(|data: &[u8]| {
    let parts = common::split(data);
    let mut files = vec![(PathBuf::from("v.mhd"), parts[0].to_vec())];
    if let Some(samples) = parts.get(1) {
        files.push((PathBuf::from("d.raw"), samples.to_vec()));
    }
    let _ = volshade_formats::open_bytes(&files, Path::new("v.mhd"), &common::options());
});
