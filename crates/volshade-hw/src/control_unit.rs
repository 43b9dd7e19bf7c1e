//! What the pipeline hands the control unit each clock, and the control
//! unit's depth compare.
//!
//! The pipeline's stage 5 holds a shaded voxel with its position, depth and
//! stream index ([`PipelineOutput`]). The control unit (RTL
//! `control_unit.v`) registers, one clock later, whether it is opaque and its
//! visibility key (the library's `volshade_core::control_unit::visibility_key`),
//! and compares that key with the depth image's key at its pixel
//! ([`DepthCompare`]). The depth image itself, and the merge of slabs, are
//! `volshade_core::control_unit`.

use volshade_core::control_unit::visibility_key;

/// One voxel leaving stage 5.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PipelineOutput {
    /// The clock (from 0) at whose edge it left the pipeline.
    pub cycle: u64,
    pub stream_index: u32,
    pub grey: u8,
    pub gradient: [i16; 3],
    pub table_index: u32,
    pub shade: u8,
    /// Fixed-point X, Y, D.
    pub position: [i64; 3],
}

/// The control unit's registers, one clock behind stage 5.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DepthCompare {
    /// The registers hold a voxel.
    pub key_valid: bool,
    /// Its grey value is at least the threshold.
    pub opaque: bool,
    pub key: u64,
}

impl DepthCompare {
    /// One clock: take stage 5's voxel, if any.
    pub fn clock(&mut self, stage5: Option<&PipelineOutput>, threshold: u8) {
        *self = match stage5 {
            Some(o) => DepthCompare {
                key_valid: true,
                opaque: o.grey >= threshold,
                key: visibility_key(o.position[2], o.stream_index as usize),
            },
            None => DepthCompare::default(),
        };
    }

    /// Whether the voxel held is nearer than `stored_key`, the depth image's
    /// key at its pixel (so the image takes it).
    pub fn write(&self, stored_key: u64) -> bool {
        self.key_valid && self.opaque && self.key < stored_key
    }
}
