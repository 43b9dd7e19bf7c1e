//! Raw samples with the geometry given on the command line:
//! `--raw-dims X,Y,Z --raw-type u8|i16|u16|f32 --raw-endian little|big
//! --raw-skip BYTES --raw-spacing X,Y,Z`.

use crate::error::FormatError;
use crate::output::{OutputPolicy, PendingOutput};
use crate::samples::{check_whole, read_block, to_little_endian, Compression};
use crate::scalar_volume::{
    check_spacing, Format, Limits, Rescale, ScalarVolume, VoxelType, IDENTITY_DIRECTION,
};
use crate::slab::{as_part, samples_to_read, SlabChoice};
use crate::source::Store;
use std::path::Path;

/// What a raw file's header would have said.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RawLayout {
    pub dims: [usize; 3],
    pub voxel_type: VoxelType,
    pub big_endian: bool,
    /// Bytes to skip before the samples.
    pub skip: u64,
    pub spacing: [f64; 3],
}

/// Read a raw file laid out as `layout` says.
pub fn read(
    store: &Store<'_>,
    path: &Path,
    layout: &RawLayout,
    limits: &Limits,
    slab: Option<&SlabChoice>,
) -> Result<ScalarVolume, FormatError> {
    let (skip, bytes, whole, part) = samples_to_read(
        path,
        limits,
        slab,
        &layout.dims,
        layout.voxel_type,
        Compression::None,
    )?;
    let spacing = check_spacing(path, "--raw-spacing", layout.spacing)?;
    let source = store.open(path)?;
    check_whole(&source, layout.skip, whole)?;
    // A file longer than its layout is another layout, not a volume with
    // a tail: refused rather than rendered as garbage.
    let needed = layout.skip + whole as u64;
    if source.len() > needed {
        let [x, y, z] = layout.dims;
        return Err(FormatError::header(
            path,
            "--raw-dims",
            format!(
                "{x},{y},{z} of {} with --raw-skip {} need {needed} bytes; the file holds {} (a header of {} bytes is --raw-skip {})",
                layout.voxel_type.name(),
                layout.skip,
                source.len(),
                source.len() - whole as u64,
                source.len() - whole as u64
            ),
        ));
    }
    let mut data = read_block(&source, layout.skip + skip, bytes, Compression::None)?;
    to_little_endian(&mut data, layout.voxel_type.bytes(), layout.big_endian);
    Ok(as_part(
        ScalarVolume {
            notes: Vec::new(),
            dims: layout.dims,
            time_points: 1,
            spacing,
            voxel_type: layout.voxel_type,
            data,
            rescale: Rescale::IDENTITY,
            direction: IDENTITY_DIRECTION,
            origin: [0.0; 3],
            oriented: false,
            format: Format::Raw,
            sources: vec![path.to_path_buf()],
            nifti: None,
            colour: None,
            part: None,
        },
        part,
    ))
}

/// Write the samples alone, little endian (rescale baked in); `-` is
/// standard output.
pub fn write(path: &Path, volume: &ScalarVolume, policy: &OutputPolicy) -> Result<(), FormatError> {
    let volume = crate::window::bake_rescale(volume);
    let mut out = PendingOutput::create_or_stdout(path, policy)?;
    std::io::Write::write_all(out.writer(), &volume.data).map_err(|e| out.error(e))?;
    out.commit()
}
