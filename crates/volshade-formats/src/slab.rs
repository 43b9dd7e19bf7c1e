//! Reading one slab of a volume's planes: a processing element in a
//! process of its own (an MPI rank of `volshade-mpi`) reads only its own
//! planes and the ghost planes its gradient window needs, so that a volume
//! larger than any one memory renders.
//!
//! Formats whose samples lie uncompressed at a known offset stream this
//! way: raw, `.nii`, NRRD (`.nrrd`, `.nhdr`) and MetaImage (`.mha`,
//! `.mhd`) with raw encoding. Compressed samples (`.nii.gz`, gzip
//! encodings), `.den` and DICOM are refused (`FormatError::NotStreamed`),
//! and the caller reads them whole once and scatters the planes.

use crate::error::FormatError;
use crate::samples::Compression;
use crate::scalar_volume::{Limits, ScalarVolume, VoxelType};
use std::path::Path;

/// The formats a slab can be read from, for messages.
pub const STREAMED: &str = "raw, .nii, and .nrrd/.nhdr/.mha/.mhd with raw (uncompressed) samples";

/// Which slab to read: processing element `rank` of `elements`, with
/// `ghosts` planes beyond its own on each side (clamped to the volume),
/// of time point `time`. The planes are
/// `volshade_core::processing_elements::element_planes`'.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SlabChoice {
    pub elements: usize,
    pub rank: usize,
    pub ghosts: usize,
    pub time: usize,
    /// Read the header and the first plane alone (`elements`, `rank` and
    /// `ghosts` unused): what a caller needs to know of a volume before it
    /// chooses its slabs.
    pub first_plane_only: bool,
}

pub use crate::scalar_volume::Part;

/// The samples a reader reads of samples of `sizes` (its header's
/// dimensions, time last): `(bytes to skip from the samples' start, bytes
/// to read, bytes of every sample, the part)`. Whole: every sample, checked
/// against `limits`. A slab: its planes of time point 0, those alone
/// checked against `limits` (the whole only for its dimensions), from
/// uncompressed samples only.
pub(crate) fn samples_to_read(
    path: &Path,
    limits: &Limits,
    slab: Option<&SlabChoice>,
    sizes: &[usize],
    voxel_type: VoxelType,
    compression: Compression,
) -> Result<(u64, usize, usize, Option<Part>), FormatError> {
    let Some(choice) = slab else {
        let bytes = limits.check(path, sizes, voxel_type)?;
        return Ok((0, bytes, bytes, None));
    };
    let uncapped = Limits {
        max_voxels: u64::MAX,
        max_bytes: u64::MAX,
    };
    let whole = uncapped.check(path, sizes, voxel_type)?;
    if compression != Compression::None {
        return Err(FormatError::NotStreamed {
            path: path.to_path_buf(),
            reason: format!(
                "compressed samples cannot be read a slab at a time; planes stream from {STREAMED}"
            ),
        });
    }
    let dims = [
        sizes[0],
        sizes.get(1).copied().unwrap_or(1),
        sizes.get(2).copied().unwrap_or(1),
    ];
    let nz = dims[2];
    if !choice.first_plane_only
        && (choice.elements == 0 || choice.elements > nz || choice.rank >= choice.elements)
    {
        return Err(FormatError::header(
            path,
            "dimensions",
            format!(
                "{} planes cannot be split among {} processing elements (at most one per plane)",
                nz, choice.elements
            ),
        ));
    }
    let time_points = sizes.get(3).copied().unwrap_or(1);
    if choice.time >= time_points {
        return Err(FormatError::header(
            path,
            "time points",
            format!(
                "--time {} is out of range; the file has {time_points} (0..={})",
                choice.time,
                time_points - 1
            ),
        ));
    }
    let (own, held) = if choice.first_plane_only {
        (0..1, 0..1)
    } else {
        volshade_core::processing_elements::element_planes(
            nz,
            choice.elements,
            choice.rank,
            choice.ghosts,
        )
    };
    let bytes = limits.check(path, &[dims[0], dims[1], held.len()], voxel_type)?;
    let plane = dims[0] * dims[1] * voxel_type.bytes();
    let skip = (choice.time * plane * nz + held.start * plane) as u64;
    Ok((skip, bytes, whole, Some(Part { dims, held, own })))
}

/// A reader's volume as the part it read: the held planes, one time point.
pub(crate) fn as_part(mut volume: ScalarVolume, part: Option<Part>) -> ScalarVolume {
    if let Some(p) = &part {
        volume.dims = [p.dims[0], p.dims[1], p.held.len()];
        volume.time_points = 1;
    }
    volume.part = part;
    volume
}
