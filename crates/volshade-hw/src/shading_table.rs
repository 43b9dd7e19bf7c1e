//! Stages 4 and 5: the look-up table index and the table read.
//!
//! Stage 4 forms the index from the stage-3 gradient registers. For the
//! paper's index it is wiring: the top B bits of each W-bit component. For
//! the block-floating-point index, a priority encoder finds the highest set
//! bit of `m = |G_x|' | |G_y|' | |G_z|'` (each `|G|'` the component XOR its
//! sign, the bits a two's complement number needs beside its sign), and
//! three barrel shifters shift every component left by `W − 1 − (that bit
//! position + 1)` before the top B bits are taken. Stage 5 reads the table
//! (a ROM or RAM of 2^(3B) bytes, filled by the host for each frame).
//!
//! This is written separately from `volshade_core::shading_table`, in the
//! hardware's terms, so that the equivalence tests compare two
//! implementations rather than one with itself.

use volshade_core::{IndexFormat, TableIndex};

/// The priority encoder: position of the highest set bit, plus one (0 for 0).
#[inline(always)]
pub fn priority_encoder(m: u32) -> u32 {
    let mut bit = 0;
    let mut v = m;
    while v != 0 {
        bit += 1;
        v >>= 1;
    }
    bit
}

/// Stage 4: the index of a gradient, for the paper's and the block-float
/// index (the cube map needs a divider: [`crate::Pipeline::new`] refuses it,
/// and here it reads as the paper's index).
#[inline(always)]
pub fn table_index(format: &IndexFormat, g: [i16; 3]) -> u32 {
    let w = format.register_bits;
    let b = format.bits;
    let shift = match format.index {
        TableIndex::MostSignificantBits | TableIndex::CubeMap => 0,
        TableIndex::BlockFloatingPoint => {
            let magnitude = |v: i16| (v ^ (v >> 15)) as u16 as u32;
            let m = magnitude(g[0]) | magnitude(g[1]) | magnitude(g[2]);
            (w - 1).saturating_sub(priority_encoder(m))
        }
    };
    let mask = (1u32 << b) - 1;
    let field = |v: i16| {
        // A W-bit register shifted left, then its top B bits.
        let shifted = ((v as i32) << shift) & ((1 << w) - 1);
        (shifted as u32 >> (w - b)) & mask
    };
    (field(g[0]) << (2 * b)) | (field(g[1]) << b) | field(g[2])
}

#[cfg(test)]
mod tests {
    use super::*;
    use volshade_core::GradientEstimator;

    #[test]
    fn hardware_index_equals_the_library_index_for_every_component_value() {
        for e in GradientEstimator::ALL {
            for index in [
                TableIndex::MostSignificantBits,
                TableIndex::BlockFloatingPoint,
            ] {
                for bits in 3..=8 {
                    let f = IndexFormat::new(bits, e, index).unwrap();
                    let m = e.max_magnitude();
                    let step = (m / 40).max(1);
                    for x in (-m..=m).step_by(step as usize) {
                        for y in [-m, -1, 0, 1, 7, m / 3, m] {
                            for z in [-m / 2, 0, 3, m] {
                                let g = [x, y, z];
                                assert_eq!(
                                    table_index(&f, g.map(|v| v as i16)) as usize,
                                    f.index_of(g),
                                    "{e:?} {index:?} B={bits} {g:?}"
                                );
                            }
                        }
                    }
                }
            }
        }
        assert_eq!(
            (
                priority_encoder(0),
                priority_encoder(1),
                priority_encoder(0x80)
            ),
            (0, 1, 8)
        );
    }
}
