//! Opening a volume file: the format by name (or DICOM by content), then
//! that format's reader, then the one geometry check every volume passes.
//! Saving: the format by name, through the one output path.

use crate::dicom::SeriesChoice;
use crate::error::FormatError;
use crate::output::OutputPolicy;
use crate::raw::RawLayout;
use crate::scalar_volume::{Format, Limits, ScalarVolume};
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
    /// Which level of an OME-Zarr pyramid (0, the finest, when `None`).
    pub level: Option<usize>,
}

/// A file format by the endings of its names: the one table `open`,
/// `save`, `convert`, `info` and the README's list of formats follow.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FileFormat {
    pub format: Format,
    /// Lower-case endings of its file names, with the dot.
    pub endings: &'static [&'static str],
    /// Whether its samples can be read a slab of planes at a time (`slab`).
    pub streams: bool,
    /// Whether `save` writes it.
    pub writes: bool,
    /// What a volume written in it keeps, for the docs.
    pub keeps: &'static str,
}

/// Every format with a name of its own; a DICOM directory or a file with
/// the DICOM preamble is known by content, raw samples by `--raw-dims`.
pub const FILE_FORMATS: [FileFormat; 7] = [
    FileFormat {
        format: Format::Nifti,
        endings: &[".nii", ".nii.gz", ".hdr", ".hdr.gz", ".img", ".img.gz"],
        streams: true,
        writes: true,
        keeps: "samples of every type, spacing, the sform, time points (NIfTI-1, or NIfTI-2 for a NIfTI-2 source or a dimension over 32767; .hdr/.img a pair, Analyze 7.5 read)",
    },
    FileFormat {
        format: Format::Nrrd,
        endings: &[".nrrd", ".nhdr"],
        streams: true,
        writes: true,
        keeps: "samples of every type, spacing or space directions, time points",
    },
    FileFormat {
        format: Format::MetaImage,
        endings: &[".mhd", ".mha"],
        streams: true,
        writes: true,
        keeps: "samples of every type, spacing, TransformMatrix and Offset, time points",
    },
    FileFormat {
        format: Format::VolPackDen,
        endings: &[".den"],
        streams: false,
        writes: true,
        keeps: "8-bit samples (no spacing)",
    },
    FileFormat {
        format: Format::Dicom,
        endings: &[".dcm"],
        streams: false,
        writes: false,
        keeps: "",
    },
    FileFormat {
        format: Format::Zarr,
        endings: &[".zarr", ".ome.zarr"],
        streams: true,
        writes: false,
        keeps: "",
    },
    FileFormat {
        format: Format::Raw,
        endings: &[".raw"],
        streams: true,
        writes: true,
        keeps: "the samples alone",
    },
];

impl FileFormat {
    /// The format a (lower-case) file name names by its ending.
    pub fn of_name(name: &str) -> Option<&'static FileFormat> {
        FILE_FORMATS
            .iter()
            .find(|f| f.endings.iter().any(|e| name.ends_with(e)))
    }

    /// Whether a volume of this format states its own dimensions (so
    /// `--raw-dims` on it is a mistake).
    pub fn has_header(&self) -> bool {
        self.format != Format::Raw
    }
}

/// The formats `open` recognises by file name, for messages (held to
/// [`FILE_FORMATS`] by a test).
pub const FORMAT_NAMES: &str = ".nii, .nii.gz, .hdr/.img pairs (.hdr.gz, .img.gz), .nrrd, .nhdr, .mhd, .mha, .den, a DICOM file or directory, an OME-Zarr or Zarr folder (.zarr, .ome.zarr), or raw with --raw-dims";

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
    let format = FileFormat::of_name(&name);
    let volume = if let Some(layout) = &options.raw {
        if let Some(f) = format.filter(|f| f.has_header()) {
            let ext = f.endings.iter().find(|e| name.ends_with(*e)).unwrap_or(&"");
            return Err(FormatError::Refused {
                path: path.to_path_buf(),
                reason: format!(
                    "is a {ext} file with a header of its own; --raw-dims reads headerless files (drop the --raw-* flags)"
                ),
            });
        }
        crate::raw::read(store, path, layout, limits, slab)?
    } else if crate::zarr::is_zarr(path) && matches!(store, Store::Disk) {
        crate::zarr::read(path, options.level, limits, slab)?
    } else if slab.is_some() && !format.is_some_and(|f| f.streams && f.has_header()) {
        return Err(FormatError::NotStreamed {
            path: path.to_path_buf(),
            reason: format!(
                "this format cannot be read a slab at a time; planes stream from {STREAMED}"
            ),
        });
    } else if store.is_dir(path) {
        crate::dicom::read(store, path, limits, options.series.as_ref())?
    } else {
        match format.map(|f| f.format) {
            Some(Format::Nifti) => crate::nifti::read(store, path, limits, slab)?,
            Some(Format::Nrrd) => crate::nrrd::read(store, path, limits, slab)?,
            Some(Format::MetaImage) => crate::metaimage::read(store, path, limits, slab)?,
            Some(Format::VolPackDen) => crate::den::read(store, path, limits)?,
            Some(Format::Dicom) => {
                crate::dicom::read(store, path, limits, options.series.as_ref())?
            }
            _ if crate::dicom::is_dicom(&store.open(path)?) => {
                crate::dicom::read(store, path, limits, options.series.as_ref())?
            }
            _ => {
                return Err(FormatError::unsupported(
                    path,
                    format!("file type; volshade reads {FORMAT_NAMES}"),
                ))
            }
        }
    };
    volume.check_geometry(path)?;
    Ok(volume)
}

/// The file names `save` writes, for messages.
pub const SAVE_NAMES: &str = ".nii, .nii.gz, .hdr, .img, .hdr.gz, .img.gz, .nrrd, .nhdr, .mhd, .mha, .den or .raw (or - for raw samples on standard output)";

/// Check that `save` can write a file of this name, before any work.
pub fn check_save_name(path: &Path) -> Result<(), FormatError> {
    if path == Path::new("-") {
        return Ok(());
    }
    let name = crate::output::lower_file_name(path);
    match FileFormat::of_name(&name) {
        Some(f)
            if f.writes
                && f.endings
                    .iter()
                    .any(|e| name.ends_with(e) && name.len() > e.len()) =>
        {
            Ok(())
        }
        _ => Err(FormatError::Extension {
            path: path.to_path_buf(),
            expected: SAVE_NAMES,
        }),
    }
}

/// Write a volume in the format its name says: .nii(.gz), .nrrd/.nhdr,
/// .mhd/.mha, .den or .raw; `-` is raw samples on standard output.
pub fn save(path: &Path, volume: &ScalarVolume, policy: &OutputPolicy) -> Result<(), FormatError> {
    check_save_name(path)?;
    let name = crate::output::lower_file_name(path);
    let format = FileFormat::of_name(&name).map(|f| f.format);
    match format {
        _ if path == Path::new("-") => crate::raw::write(path, volume, policy),
        Some(Format::Nifti) => crate::nifti::write(path, volume, policy),
        Some(Format::Nrrd) => crate::nrrd::write(path, volume, policy),
        Some(Format::MetaImage) => crate::metaimage::write(path, volume, policy),
        Some(Format::VolPackDen) => crate::den::write(path, volume, policy),
        _ => crate::raw::write(path, volume, policy),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The messages' lists of names are the table's.
    #[test]
    fn the_names_in_messages_are_the_tables() {
        for f in &FILE_FORMATS {
            for e in f.endings {
                if f.format != Format::Dicom && f.format != Format::Raw {
                    assert!(FORMAT_NAMES.contains(e), "{e} in FORMAT_NAMES");
                }
                assert_eq!(f.writes, SAVE_NAMES.contains(e), "{e} in SAVE_NAMES");
                assert_eq!(FileFormat::of_name(&format!("x{e}")), Some(f));
            }
        }
        assert_eq!(FileFormat::of_name("x.png"), None);
        // The README's reference lists every format by its endings.
        let reference = include_str!("../../../docs/REFERENCE.md");
        for f in &FILE_FORMATS {
            if f.format != Format::Raw && f.format != Format::Dicom {
                assert!(
                    f.endings.iter().all(|e| reference.contains(e)),
                    "{:?}",
                    f.endings
                );
            }
        }
    }
}
