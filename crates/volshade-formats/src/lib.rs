//! # volshade-formats
//!
//! Files in and out of volshade, one folder per format: NIfTI-1, NRRD,
//! MetaImage, DICOM, VolPack `.den`, raw, Zarr and OME-Zarr (read); PNG
//! images. Readers produce a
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
mod text_header;
pub mod window;
pub mod zarr;

pub use error::FormatError;

/// The real scans for tests: `VOLSHADE_DATA`, absolute or relative to the
/// current folder or to the workspace's root (tests run from their crate's
/// folder). The tests that read it are `#[ignore]`d with the reason, so
/// they run only when asked (`--run-ignored all`, as .ci/run does): asked
/// without the data, they fail here, naming what is missing. For test
/// binaries only.
#[doc(hidden)]
pub fn test_data_dir() -> std::path::PathBuf {
    let Some(dir) = std::env::var_os("VOLSHADE_DATA").filter(|d| !d.is_empty()) else {
        panic!("this test needs VOLSHADE_DATA: the folder of the real scans (../shared/data from the workspace root)");
    };
    let dir = std::path::PathBuf::from(dir);
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = if dir.is_relative() && !dir.join("README.md").is_file() {
        root.join(dir)
    } else {
        dir
    };
    assert!(
        dir.join("README.md").is_file(),
        "VOLSHADE_DATA={} holds no data README",
        dir.display()
    );
    dir
}
pub use dicom::SeriesChoice;
pub use output::OutputPolicy;
pub use read::{open, open_bytes, save, ReadOptions};
pub use scalar_volume::{
    Format, Limits, NiftiSource, NiftiVersion, Rescale, ScalarVolume, VoxelType,
};
pub use window::Window;
