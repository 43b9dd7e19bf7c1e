//! # volshade-formats
//!
//! Files in and out of volshade, one folder per format: NIfTI-1, NRRD,
//! MetaImage, DICOM, VolPack `.den`, raw; PNG images. Readers produce a
//! [`ScalarVolume`] (typed samples and geometry), checked against
//! [`Limits`] before anything large is allocated; [`window`] turns it into
//! the 8-bit volume the pipeline shades. Readers take their bytes from a
//! [`source::Store`] (the file system, or buffers in memory for fuzzing and
//! bindings) and read only regular files, each bounded by its length. Every
//! writer goes through [`output::PendingOutput`]: only a regular file (or a
//! new name) is ever replaced, never an input, and only by a complete file
//! renamed over it.

#![forbid(unsafe_code)]

pub mod animation;
pub mod den;
pub mod dicom;
pub mod error;
pub mod metaimage;
pub mod nifti;
pub mod nrrd;
pub mod output;
pub mod patient_frame;
pub mod png;
pub mod raw;
pub mod read;
pub mod samples;
pub mod scalar_volume;
pub mod slab;
pub mod source;
pub mod window;

pub use error::FormatError;

/// The real scans for tests: `VOLSHADE_DATA` if set (it must then hold the
/// data README, or this panics), else `None` after printing that the
/// caller skipped. For test binaries only.
#[doc(hidden)]
pub fn test_data_dir() -> Option<std::path::PathBuf> {
    match std::env::var_os("VOLSHADE_DATA") {
        None => {
            eprintln!("skipped: VOLSHADE_DATA is not set");
            None
        }
        Some(dir) => {
            let dir = std::path::PathBuf::from(dir);
            assert!(
                dir.join("README.md").is_file(),
                "VOLSHADE_DATA={} holds no data README",
                dir.display()
            );
            Some(dir)
        }
    }
}
pub use dicom::SeriesChoice;
pub use output::OutputPolicy;
pub use read::{open, open_bytes, save, ReadOptions};
pub use scalar_volume::{Format, Limits, Rescale, ScalarVolume, VoxelType};
pub use window::Window;
