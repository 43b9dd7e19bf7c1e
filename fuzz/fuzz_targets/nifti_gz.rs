//! Fuzz the v.nii.gz reader in memory: any bytes must give a volume or an
//! error, never a panic, a hang or an allocation beyond the limits.
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| common::read_one("v.nii.gz", data));
