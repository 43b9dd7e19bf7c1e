//! Opening a volume file: the format by name (or DICOM by content), then
//! that format's reader, then the one geometry check every volume passes.
//! Saving: the format by name, through the one output path.

use crate::dicom::SeriesChoice;
use crate::error::FormatError;
use crate::output::OutputPolicy;
use crate::raw::RawLayout;
use crate::scalar_volume::{Limits, ScalarVolume};
use crate::slab::{SlabChoice, STREAMED};
use crate::source::Store;
use std::path::{Path, PathBuf};

/// What to read and how.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// Read the file as raw samples with this layout (any name but one of
    /// the formats with a header of their own).
    pub raw: Option<RawLayout>,
    pub limits: Limits,
    /// Which series of a DICOM directory holding several.
    pub series: Option<SeriesChoice>,
    /// Read one slab of the planes, not the whole volume (see `slab`).
    pub slab: Option<SlabChoice>,
}

/// The formats `open` recognises by file name, for messages.
pub const FORMAT_NAMES: &str = ".nii, .nii.gz, .nrrd, .nhdr, .mhd, .mha, .den, a DICOM file or directory, or raw with --raw-dims";

/// File names whose format carries its own header (so `--raw-dims` on them
/// is a mistake).
const HEADED: [&str; 8] = [
    ".nii", ".nii.gz", ".nrrd", ".nhdr", ".mhd", ".mha", ".den", ".dcm",
];

/// Read any supported volume file from the file system.
pub fn open(path: &Path, options: &ReadOptions) -> Result<ScalarVolume, FormatError> {
    open_in(&Store::Disk, path, options)
}

/// Read a volume from named buffers in memory (`files`: the file itself,
/// and for a detached header its data file, or a DICOM directory's slices
/// named `DIR/NAME`); `path` names the one to open. The byte-slice entry
/// point of every reader, for fuzzing, tests and bindings.
pub fn open_bytes(
    files: &[(PathBuf, Vec<u8>)],
    path: &Path,
    options: &ReadOptions,
) -> Result<ScalarVolume, FormatError> {
    open_in(&Store::Memory(files), path, options)
}

/// Read a volume from `store`.
pub fn open_in(
    store: &Store<'_>,
    path: &Path,
    options: &ReadOptions,
) -> Result<ScalarVolume, FormatError> {
    let name = crate::output::lower_file_name(path);
    let limits = &options.limits;
    let slab = options.slab.as_ref();
    let volume = if let Some(layout) = &options.raw {
        if let Some(ext) = HEADED.iter().find(|e| name.ends_with(*e)) {
            return Err(FormatError::Refused {
                path: path.to_path_buf(),
                reason: format!(
                    "is a {ext} file with a header of its own; --raw-dims reads headerless files (drop the --raw-* flags)"
                ),
            });
        }
        crate::raw::read(store, path, layout, limits, slab)?
    } else if let (Some(_), false) = (
        slab,
        [".nii", ".nrrd", ".nhdr", ".mhd", ".mha"]
            .iter()
            .any(|e| name.ends_with(e)),
    ) {
        return Err(FormatError::NotStreamed {
            path: path.to_path_buf(),
            reason: format!(
                "this format cannot be read a slab at a time; planes stream from {STREAMED}"
            ),
        });
    } else if store.is_dir(path) {
        crate::dicom::read(store, path, limits, options.series.as_ref())?
    } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        crate::nifti::read(store, path, limits, slab)?
    } else if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        crate::nrrd::read(store, path, limits, slab)?
    } else if name.ends_with(".mhd") || name.ends_with(".mha") {
        crate::metaimage::read(store, path, limits, slab)?
    } else if name.ends_with(".den") {
        crate::den::read(store, path, limits)?
    } else if name.ends_with(".dcm") || crate::dicom::is_dicom(&store.open(path)?) {
        crate::dicom::read(store, path, limits, options.series.as_ref())?
    } else {
        return Err(FormatError::unsupported(
            path,
            format!("file type; volshade reads {FORMAT_NAMES}"),
        ));
    };
    volume.check_geometry(path)?;
    Ok(volume)
}

/// The file names `save` writes, for messages.
pub const SAVE_NAMES: &str = ".nii, .nii.gz, .nrrd, .nhdr, .mhd, .mha, .den or .raw (or - for raw samples on standard output)";

/// Check that `save` can write a file of this name, before any work.
pub fn check_save_name(path: &Path) -> Result<(), FormatError> {
    if path == Path::new("-") {
        return Ok(());
    }
    crate::output::check_extension(
        path,
        &[
            ".nii", ".nii.gz", ".nrrd", ".nhdr", ".mhd", ".mha", ".den", ".raw",
        ],
        SAVE_NAMES,
    )
}

/// Write a volume in the format its name says: .nii(.gz), .nrrd/.nhdr,
/// .mhd/.mha, .den or .raw; `-` is raw samples on standard output.
pub fn save(path: &Path, volume: &ScalarVolume, policy: &OutputPolicy) -> Result<(), FormatError> {
    check_save_name(path)?;
    let name = crate::output::lower_file_name(path);
    if path == Path::new("-") || name.ends_with(".raw") {
        crate::raw::write(path, volume, policy)
    } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        crate::nifti::write(path, volume, policy)
    } else if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        crate::nrrd::write(path, volume, policy)
    } else if name.ends_with(".mhd") || name.ends_with(".mha") {
        crate::metaimage::write(path, volume, policy)
    } else {
        crate::den::write(path, volume, policy)
    }
}
