//! Fuzz the .nrrd reader: any bytes must give a volume or an error, never a
//! panic, a hang or an allocation beyond the limits.
#![no_main]

use libfuzzer_sys::fuzz_target;
use volshade_formats::{Limits, ReadOptions};

fuzz_target!(|data: &[u8]| {
    // Readers take paths (detached data files are named relative to them),
    // so each input is written to a per-process file in /dev/shm or /tmp.
    let dir = if std::path::Path::new("/dev/shm").is_dir() { std::path::PathBuf::from("/dev/shm") } else { std::env::temp_dir() };
    let path = dir.join(format!("volshade-fuzz-{}.nrrd", std::process::id()));
    if std::fs::write(&path, data).is_err() {
        return;
    }
    let options = ReadOptions { raw: None, limits: Limits { max_voxels: 1 << 22, max_bytes: 1 << 24 } };
    let _ = volshade_formats::open(&path, &options);
});
