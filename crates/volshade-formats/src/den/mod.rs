//! VolPack's `.den` files (the peer's own format, from Levoy's density
//! files): a 62-byte little-endian header of 16-bit fields, then u8 voxels.
//!
//! ```text
//! offset  field
//!  0      magic (1)
//!  2..20  orig_min[3], orig_max[3], orig_len[3]
//! 20..38  extr_min[3], extr_max[3], extr_len[3]
//! 38..56  map_min[3], map_max[3], map_len[3]   ← the stored volume's dims are map_len
//! 56      map_warps
//! 58      map_length (32-bit): map_len x·y·z
//! 62      voxels, x fastest
//! ```
//!
//! The format stores no spacing; volumes read as 1 mm isotropic.

use crate::error::FormatError;
use crate::output::{write_atomically, OutputPolicy};
use crate::samples::{read_block, Compression};
use crate::scalar_volume::{Format, Limits, Rescale, ScalarVolume, VoxelType, IDENTITY_DIRECTION};
use crate::source::Store;
use std::path::Path;

const HEADER_BYTES: usize = 62;

/// Read a `.den` file.
pub fn read(store: &Store<'_>, path: &Path, limits: &Limits) -> Result<ScalarVolume, FormatError> {
    let source = store.open(path)?;
    let header = source.prefix(HEADER_BYTES as u64)?;
    if header.len() < HEADER_BYTES {
        return Err(FormatError::header(
            path,
            "header",
            format!("file holds {} bytes; a .den header needs 62", header.len()),
        ));
    }
    let short = |at: usize| u16::from_le_bytes([header[at], header[at + 1]]);
    if short(0) != 1 {
        return Err(FormatError::header(
            path,
            "magic",
            format!("is {}; a .den file starts with 1", short(0)),
        ));
    }
    let dims = [short(50) as usize, short(52) as usize, short(54) as usize];
    let length = u32::from_le_bytes(header[58..62].try_into().expect("four bytes")) as u64;
    let bytes = limits.check(path, &dims, VoxelType::U8)?;
    if length != bytes as u64 {
        return Err(FormatError::header(
            path,
            "map_length",
            format!(
                "is {length}; map_len {} needs {bytes}",
                crate::error::dims_text(&dims)
            ),
        ));
    }
    let data = read_block(&source, HEADER_BYTES as u64, bytes, Compression::None)?;
    Ok(ScalarVolume {
        notes: Vec::new(),
        dims,
        time_points: 1,
        spacing: [1.0; 3],
        voxel_type: VoxelType::U8,
        data,
        rescale: Rescale::IDENTITY,
        direction: IDENTITY_DIRECTION,
        origin: [0.0; 3],
        oriented: false,
        format: Format::VolPackDen,
        sources: vec![path.to_path_buf()],
        nifti: None,
        colour: None,
        part: None,
    })
}

/// Write a `.den` file: u8 volumes of at most 65535 voxels per axis, one time point.
pub fn write(path: &Path, volume: &ScalarVolume, policy: &OutputPolicy) -> Result<(), FormatError> {
    if volume.voxel_type != VoxelType::U8
        || volume.time_points != 1
        || !volume.rescale.is_identity()
    {
        return Err(FormatError::Unrepresentable {
            path: path.to_path_buf(),
            reason:
                "a .den file holds one u8 volume; window it first (--window) or pick another format"
                    .into(),
        });
    }
    let mut h = Vec::with_capacity(HEADER_BYTES);
    h.extend_from_slice(&1u16.to_le_bytes());
    for _ in 0..3 {
        for d in volume.dims {
            h.extend_from_slice(&0u16.to_le_bytes());
            let _ = d;
        }
        for d in volume.dims {
            h.extend_from_slice(&((d - 1) as u16).to_le_bytes());
        }
        for d in volume.dims {
            h.extend_from_slice(&(d as u16).to_le_bytes());
        }
    }
    h.extend_from_slice(&3u16.to_le_bytes());
    h.extend_from_slice(&(volume.data.len() as u32).to_le_bytes());
    write_atomically(path, policy, |w| {
        w.write_all(&h)?;
        w.write_all(&volume.data)
    })
}
