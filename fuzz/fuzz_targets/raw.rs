//! Fuzz raw reading: the first 13 bytes choose the layout (three 16-bit
//! dimensions, type, byte order, a 32-bit skip), the rest are the file.
#![no_main]

#[path = "common.rs"]
mod common;

use libfuzzer_sys::fuzz_target;
use std::path::{Path, PathBuf};
use volshade_formats::raw::RawLayout;
use volshade_formats::{ReadOptions, VoxelType};

fuzz_target!(|data: &[u8]| {
    if data.len() < 13 {
        return;
    }
    let u16_at = |k: usize| u16::from_le_bytes([data[k], data[k + 1]]) as usize;
    let layout = RawLayout {
        dims: [u16_at(0), u16_at(2), u16_at(4)],
        voxel_type: VoxelType::ALL[data[6] as usize % VoxelType::ALL.len()],
        big_endian: data[7] & 1 == 1,
        skip: u32::from_le_bytes([data[8], data[9], data[10], data[11]]) as u64,
        spacing: [1.0, 0.5 + data[12] as f64, 2.0],
    };
    let files = vec![(PathBuf::from("v.raw"), data[13..].to_vec())];
    let options = ReadOptions {
        raw: Some(layout),
        ..common::options()
    };
    let _ = volshade_formats::open_bytes(&files, Path::new("v.raw"), &options);
});
