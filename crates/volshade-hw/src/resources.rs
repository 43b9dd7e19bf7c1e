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
    if format.index == TableIndex::CubeMap {
        return Err(crate::HwError::UnsupportedIndex(format.index));
    }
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

/// Counts for one element with a separable 5×5×5 estimator
/// ([`crate::wide_gradient_calculator`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WideResources {
    /// Two-input adders and subtractors of the stages: the symmetric taps'
    /// pre-adders, the sums across planes, rows and the scanline, the
    /// output rounding.
    pub adders: u32,
    /// Multiplications by a constant weight.
    pub constant_multipliers: u32,
    /// The adders inside them, each weight built from its canonical signed
    /// digits (a power of two costs none: the binomial is multiplier-free).
    pub multiplier_adders: u32,
    /// Flip-flops: the stages, the shift register along x, index, shade,
    /// rotation registers, tags.
    pub register_bits: u64,
    /// Four planes and four scanlines of delay line.
    pub plane_buffer_bits: u64,
    pub lut_bits: u64,
    pub shifters: u32,
}

/// Nonzero digits of `w` in canonical signed-digit form.
fn signed_digits(mut w: i64) -> u32 {
    let mut n = 0;
    w = w.abs();
    while w != 0 {
        if w & 1 == 1 {
            n += 1;
            // A run of ones becomes +1 at the top and −1 at the bottom.
            w = if w & 3 == 3 { w + 1 } else { w - 1 };
        }
        w >>= 1;
    }
    n
}

/// Resources of the 5×5×5 element for planes of nx × ny voxels.
pub fn wide_resources(
    nx: usize,
    ny: usize,
    estimator: GradientEstimator,
    format: &IndexFormat,
) -> Result<WideResources, crate::HwError> {
    use crate::wide_gradient_calculator::{WidePlaneBuffer, WideWidths};
    if format.index == TableIndex::CubeMap {
        return Err(crate::HwError::UnsupportedIndex(format.index));
    }
    let (d, s) = estimator
        .taps()
        .ok_or(crate::HwError::UnsupportedEstimator(estimator))?;
    let w = WideWidths::of(estimator).ok_or(crate::HwError::UnsupportedEstimator(estimator))?;
    // One symmetric smoothing (2 pre-adders, 3 weights, 2 adders) and one
    // antisymmetric derivative (2 pre-subtractors, 2 weights, 1 adder).
    let smoothing_adders = 4;
    let derivative_adders = 3;
    let cost = |weights: &[i32]| -> u32 {
        weights
            .iter()
            .map(|&v| signed_digits(v as i64).saturating_sub(1))
            .sum()
    };
    let (smooth_cost, derive_cost) = (cost(&s[2..]), cost(&d[3..]));
    // Stage 1: per row, Sz and Dz (5 rows). Stage 2: SzSy, DzSy (smoothings), SzDy.
    // Stage 3: G_x (derivative), G_y and G_z (smoothings). Stage 4: 3 rounders.
    let smoothings = 5 + 2 + 2;
    let derivatives = 5 + 1 + 1;
    let adders = smoothings * smoothing_adders + derivatives * derivative_adders + 3;
    let constant_multipliers = smoothings * 3 + derivatives * 2;
    let multiplier_adders = smoothings * smooth_cost + derivatives * derive_cost;
    let column = (w.sz_sy + w.dz_sy + w.sz_dy) as u64;
    let stage_bits =
        5 * (w.sz + w.dz) as u64 + column + 5 * column + 3 * w.exact as u64 + 3 * w.output as u64;
    let index_bits = format.index_bits() as u64;
    let rotation = 9 * ROTATION_REGISTER_BITS as u64;
    // The tag (grey 8, stream index 32) rides through stages 1, 2, the five
    // columns, 3, 4, the index and the shade.
    let tag_bits = 11 * (8 + 32) as u64;
    Ok(WideResources {
        adders,
        constant_multipliers,
        multiplier_adders,
        register_bits: stage_bits + index_bits + 8 + rotation + tag_bits,
        plane_buffer_bits: WidePlaneBuffer::new(nx, ny).storage_voxels() as u64
            * widths::VOXEL as u64,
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

    #[test]
    fn the_wide_element_beside_the_cubic_one() {
        let e = GradientEstimator::Binomial5;
        let f = IndexFormat::new(8, e, TableIndex::BlockFloatingPoint).unwrap();
        let r = wide_resources(256, 256, e, &f).unwrap();
        let c = resources(
            256,
            256,
            GradientEstimator::Cubic,
            &IndexFormat::new(8, GradientEstimator::Cubic, TableIndex::BlockFloatingPoint).unwrap(),
        )
        .unwrap();
        // Four planes and four scanlines: about twice the cubic window's buffer.
        assert_eq!(r.plane_buffer_bits, (4 * 65536 + 4 * 256 + 1) * 8);
        assert!(r.plane_buffer_bits > 2 * c.plane_buffer_bits - 16 * 1024);
        // The binomial's weights 1, 2, 4, 6: only 6 = 8 − 2 needs an adder.
        assert_eq!(r.multiplier_adders, 9);
        assert_eq!(r.constant_multipliers, 9 * 3 + 7 * 2);
        assert_eq!(r.adders, 9 * 4 + 7 * 3 + 3);
        let farid = wide_resources(256, 256, GradientEstimator::Farid5, &f).unwrap();
        assert!(farid.multiplier_adders > r.multiplier_adders);
        assert_eq!(signed_digits(13), 3);
        assert_eq!(signed_digits(19), 3);
        assert_eq!(signed_digits(32), 1);
        assert_eq!(signed_digits(7), 2);
        assert!(wide_resources(8, 8, GradientEstimator::Cubic, &f).is_err());
    }
}
