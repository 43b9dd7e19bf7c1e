//! What the pipeline hands the control unit each clock: a shaded voxel with
//! its position, depth and stream index, and whether it is opaque. The depth
//! merge itself is `volshade_core::control_unit`; the model stops at its
//! input, which is where bit-exactness is checked.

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
