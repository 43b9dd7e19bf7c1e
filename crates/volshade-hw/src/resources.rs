//! Hardware resources of one processing element, counted from the model's
//! registers and adders (section 5.1), for a volume width and table size.

use crate::gradient_calculator::widths;
use crate::plane_buffer::PlaneBuffer;
use volshade_core::axonometric_projection::FRACTION_BITS;
use volshade_core::{GradientEstimator, IndexFormat, TableIndex};

/// Counts for one element.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Resources {
    /// Triple input adders.
    pub triple_input_adders: u32,
    /// Two-input subtractors (the component differences).
    pub subtractors: u32,
    /// Adders of the rotation subsystem (one per position, line and plane register).
    pub rotation_adders: u32,
    /// Flip-flops: window, pipeline stages, index, shade, rotation registers.
    pub register_bits: u64,
    /// The plane buffer's delay-line storage.
    pub plane_buffer_bits: u64,
    /// The shading table.
    pub lut_bits: u64,
    /// Barrel shifters of the block-floating-point index (0 or 3).
    pub shifters: u32,
}

/// Width of the rotation subsystem's fixed-point registers: enough integer
/// bits for a 16384-pixel image and a 65535-voxel depth range, a sign, and
/// the fraction bits.
pub const ROTATION_REGISTER_BITS: u32 = 1 + 24 + FRACTION_BITS;

/// Resources for planes of nx × ny voxels and the given table format.
pub fn resources(
    nx: usize,
    ny: usize,
    estimator: GradientEstimator,
    format: &IndexFormat,
) -> Result<Resources, crate::HwError> {
    let window = 27 * widths::VOXEL as u64;
    let (tias, subtractors, stage_bits) = match estimator {
        GradientEstimator::Cubic => {
            // Stage 1: 9 column totals + 3 entering-side rows (10 bits each).
            // Stage 2: 4 side totals + entering side + 2 buffers (12 bits).
            // Stage 3: 3 components (13 bits).
            let s1 = 12 * widths::COLUMN_TOTAL as u64;
            let s2 = 7 * widths::SIDE_TOTAL as u64;
            let s3 = 3 * widths::CUBIC_COMPONENT as u64;
            (9 + 4 + 3 + 1, 3, s1 + s2 + s3)
        }
        GradientEstimator::Central => {
            // Six neighbours carried through two stages, three 9-bit differences.
            let s = 6 * widths::VOXEL as u64;
            (0, 3, s + s + 3 * widths::CENTRAL_COMPONENT as u64)
        }
        other => return Err(crate::HwError::UnsupportedEstimator(other)),
    };
    let index_bits = format.index_bits() as u64;
    let shade_bits = 8u64;
    let rotation = 9 * ROTATION_REGISTER_BITS as u64;
    // Each stage also carries the voxel's tag: grey value (8), stream index (32).
    let tag_bits = 5 * (8 + 32) as u64;
    let plane_buffer = PlaneBuffer::new(nx, ny).storage_voxels() as u64 * widths::VOXEL as u64;
    Ok(Resources {
        triple_input_adders: tias,
        subtractors,
        rotation_adders: 9,
        register_bits: window + stage_bits + index_bits + shade_bits + rotation + tag_bits,
        plane_buffer_bits: plane_buffer,
        lut_bits: format.entries() as u64 * 8,
        shifters: if format.index == TableIndex::BlockFloatingPoint {
            3
        } else {
            0
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_sized_element() {
        let f =
            IndexFormat::new(5, GradientEstimator::Cubic, TableIndex::MostSignificantBits).unwrap();
        let r = resources(256, 256, GradientEstimator::Cubic, &f).unwrap();
        // "A 15 bit LUT would require 2^15 bytes or 32KB."
        assert_eq!(r.lut_bits, 32 * 1024 * 8);
        assert_eq!(r.triple_input_adders, 17);
        assert_eq!(r.subtractors, 3);
        // About two planes of 256 × 256 bytes.
        assert_eq!(r.plane_buffer_bits, (2 * 65536 + 2 * 256 + 1) * 8);
        assert_eq!(r.shifters, 0);
    }
}
