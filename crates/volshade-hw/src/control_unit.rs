//! What the pipeline hands the control unit each clock, and the control
//! unit's depth compare.
//!
//! The pipeline's stage 5 holds a shaded voxel with its position, depth and
//! stream index ([`PipelineOutput`]). The control unit (RTL
//! `control_unit.v`) registers, one clock later, whether it is opaque and its
//! visibility key (the library's `volshade_core::control_unit::visibility_key`),
//! and a clock after that whether the key is nearer than the depth image's
//! key at its pixel ([`DepthCompare`]). The depth image itself, and the merge of slabs, are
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

/// The control unit's registers: the key one clock behind stage 5, the
/// depth compare's decision one clock after that.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DepthCompare {
    /// The key registers hold a voxel.
    pub key_valid: bool,
    /// Its grey value is at least the threshold.
    pub opaque: bool,
    pub key: u64,
    /// The decision for the voxel the key registers held a clock before:
    /// opaque and nearer than the depth image's key given with it.
    pub write: bool,
}

impl DepthCompare {
    /// One clock: decide on the voxel held (against `stored_key`, the depth
    /// image's key at its pixel), and take stage 5's voxel, if any.
    pub fn clock(&mut self, stage5: Option<&PipelineOutput>, threshold: u8, stored_key: u64) {
        let write = self.key_valid && self.opaque && self.key < stored_key;
        *self = match stage5 {
            Some(o) => DepthCompare {
                key_valid: true,
                opaque: o.grey >= threshold,
                key: visibility_key(o.position[2], o.stream_index as usize),
                write,
            },
            None => DepthCompare {
                write,
                ..DepthCompare::default()
            },
        };
    }
}
