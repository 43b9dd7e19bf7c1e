//! Opening a volume file: the format by name (or DICOM by content), then
//! that format's reader.

use crate::error::FormatError;
use crate::raw::RawLayout;
use crate::scalar_volume::{Limits, ScalarVolume};
use std::path::Path;

/// What to read and how.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// Read the file as raw samples with this layout (any name).
    pub raw: Option<RawLayout>,
    pub limits: Limits,
}

/// The formats `open` recognises by file name, for messages.
pub const FORMAT_NAMES: &str = ".nii, .nii.gz, .nrrd, .nhdr, .mhd, .mha, .den, a DICOM file or directory, or raw with --raw-dims";

/// Read any supported volume file.
pub fn open(path: &Path, options: &ReadOptions) -> Result<ScalarVolume, FormatError> {
    if let Some(layout) = &options.raw {
        return crate::raw::read(path, layout, &options.limits);
    }
    let metadata = std::fs::metadata(path).map_err(|e| FormatError::read(path, e))?;
    if metadata.is_dir() {
        return crate::dicom::read(path, &options.limits);
    }
    let name = crate::output::lower_file_name(path);
    let limits = &options.limits;
    if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        crate::nifti::read(path, limits)
    } else if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        crate::nrrd::read(path, limits)
    } else if name.ends_with(".mhd") || name.ends_with(".mha") {
        crate::metaimage::read(path, limits)
    } else if name.ends_with(".den") {
        crate::den::read(path, limits)
    } else if name.ends_with(".dcm") || crate::dicom::is_dicom_file(path) {
        crate::dicom::read(path, limits)
    } else {
        Err(FormatError::unsupported(
            path,
            format!("file type; volshade reads {FORMAT_NAMES}"),
        ))
    }
}

/// Write a volume in the format its name says: .nii(.gz), .nrrd/.nhdr,
/// .mhd/.mha, .den or .raw.
pub fn save(path: &Path, volume: &ScalarVolume) -> Result<(), FormatError> {
    let name = crate::output::lower_file_name(path);
    if name.ends_with(".nii") || name.ends_with(".nii.gz") {
        crate::nifti::write(path, volume)
    } else if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        crate::nrrd::write(path, volume)
    } else if name.ends_with(".mhd") || name.ends_with(".mha") {
        crate::metaimage::write(path, volume)
    } else if name.ends_with(".den") {
        crate::den::write(path, volume)
    } else if name.ends_with(".raw") {
        crate::raw::write(path, volume)
    } else {
        Err(FormatError::Extension {
            path: path.to_path_buf(),
            expected: ".nii, .nii.gz, .nrrd, .nhdr, .mhd, .mha, .den or .raw",
        })
    }
}
