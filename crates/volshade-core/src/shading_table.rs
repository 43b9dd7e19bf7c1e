//! The shading look-up table (sections 4.1 and 5.1): the quantised gradient as
//! the address of a precomputed shade.
//!
//! # Index
//! Each gradient component leaves the gradient calculator as a W-bit two's
//! complement number (W = 9 for `central`, 13 for `cubic`). The table index is
//! made of B bits of each component, B = 3..=8, so the table has 2^(3B)
//! entries: 15 bits (B = 5, the paper's 32 KB table) or 21 bits (B = 7, its
//! MRI figures), up to 24. Layout: `index = x_code << 2B | y_code << B | z_code`,
//! each code the B-bit two's complement pattern.
//!
//! * `MostSignificantBits` — the paper's index: the top B bits of the W-bit
//!   register, `code = G >> (W − B)`. Simple wiring, but a surface whose
//!   gradient is small (a soft edge, a faint tissue boundary) uses only a few
//!   codes near zero and its normals collapse onto a coarse grid.
//! * `BlockFloatingPoint` — beyond the paper: all three components are first
//!   shifted left by the same amount, the number of redundant sign bits of the
//!   largest (a priority encoder on the OR of the three magnitudes, then three
//!   barrel shifters), so the largest component always fills the register;
//!   then the top B bits are taken. The common shift keeps the direction, so
//!   the same table contents serve both indexes, and small gradients get the
//!   full angular resolution.
//! * `CubeMap` — beyond the paper and the hardware: the gradient's
//!   direction on the faces of a cube. The largest component's axis and sign
//!   name one of six faces; the other two components divided by its
//!   magnitude (in −1..=1, an exact integer division) are each quantised to
//!   k = ⌊(3B − 3)/2⌋ bits: `index = face << 2k | u << k | v`, 6·4^k entries
//!   (6.3 M at B = 8, under 2^24). Every code is used, and its cells are near
//!   equal in angle, so at 24 bits its mean error against double precision
//!   is a tenth of block-float's. It costs a divider, so the hardware model
//!   and the RTL do not implement it.
//!
//! # Contents
//! Code q (a signed B-bit integer) stands for the register values
//! `q·2^(W−B) ..= (q+1)·2^(W−B) − 1`; the table stores the shade of the
//! middle of that cell, `(q + ½)·2^(W−B) − ½`, computed in double precision by
//! [`Lighting::shade_gradient`] with the volume's spacing. So anisotropic
//! voxels are shaded with physically correct normals while the integer
//! hardware stays unchanged: the spacing lives in the table's contents.
//! The table is rebuilt once per frame whenever light, viewer or material
//! change; this is the only per-frame floating-point work of the shading
//! subsystem.

use crate::error::{out_of_range, Error};
use crate::gradient_calculator::GradientEstimator;
use crate::lighting::Lighting;

pub use crate::table_index::{IndexFormat, TableIndex, MAX_BITS, MIN_BITS};

impl IndexFormat {
    /// The format for an estimator's registers with B bits per component.
    pub fn new(bits: u32, estimator: GradientEstimator, index: TableIndex) -> Result<Self, Error> {
        if !(MIN_BITS..=MAX_BITS).contains(&bits) {
            return Err(out_of_range("table bits per component", bits, "3..=8"));
        }
        Ok(IndexFormat {
            bits,
            register_bits: estimator.component_bits(),
            index,
        })
    }
}

/// The precomputed shades, one byte per index.
#[derive(Clone, Debug, PartialEq)]
pub struct ShadingTable {
    format: IndexFormat,
    shades: Vec<u8>,
}

impl ShadingTable {
    /// Fill the table for one frame's lighting on a grid with `spacing`, on up
    /// to `threads` threads (the contents do not depend on it).
    pub fn build(
        format: IndexFormat,
        lighting: &Lighting,
        spacing: [f64; 3],
        threads: usize,
    ) -> Self {
        Self::build_at(
            crate::simd::CpuLevel::current(),
            format,
            lighting,
            spacing,
            threads,
        )
    }

    /// [`ShadingTable::build`] at the CPU level `level` (a frame's plan's).
    pub fn build_at(
        level: crate::simd::CpuLevel,
        format: IndexFormat,
        lighting: &Lighting,
        spacing: [f64; 3],
        threads: usize,
    ) -> Self {
        let entries = format.entries();
        let mut shades = vec![0u8; entries];
        let chunk = entries.div_ceil(threads.clamp(1, 64)).max(4096);
        let parts: Vec<(usize, &mut [u8])> = shades.chunks_mut(chunk).enumerate().collect();
        crate::processing_elements::for_each(threads, parts, |(n, part)| {
            // The representatives a block at a time, in the cache (and no
            // allocation): then the block's shades in vector lanes.
            const BLOCK: usize = 256;
            let mut gradients = [[0f64; 3]; BLOCK];
            for (b, out) in part.chunks_mut(BLOCK).enumerate() {
                let first = n * chunk + b * BLOCK;
                for (k, g) in gradients[..out.len()].iter_mut().enumerate() {
                    *g = format.representative(first + k);
                }
                lighting.shade_gradients(level, &gradients[..out.len()], spacing, out);
            }
        });
        ShadingTable { format, shades }
    }

    pub fn format(&self) -> &IndexFormat {
        &self.format
    }

    /// All shades, by index.
    pub fn shades(&self) -> &[u8] {
        &self.shades
    }

    /// The shade at an index. Precondition: `index < entries` (every index
    /// made by [`IndexFormat::index_of`] is).
    #[inline(always)]
    pub fn shade(&self, index: usize) -> u8 {
        self.shades[index]
    }

    /// Size in bytes (one byte per entry).
    pub fn bytes(&self) -> usize {
        self.shades.len()
    }
}

/// The same table filled on demand: an entry is computed the first time an
/// index is read, by the same equation as [`ShadingTable::build`], so every
/// shade read is the byte the full table holds. The visibility-first order
/// reads the table once per covered pixel, a few thousand distinct indices a
/// frame, so computing only those is far cheaper than filling 2¹⁵..2²⁴
/// entries per view. The entries live in a direct-mapped cache of
/// [`LazyShadingTable::SLOTS`] slots (40 KiB, in the first-level cache): an
/// index that meets another in its slot is computed again, never read wrong.
#[derive(Clone, Debug)]
pub struct LazyShadingTable<'a> {
    format: IndexFormat,
    lighting: &'a Lighting,
    spacing: [f64; 3],
    /// Per slot: the index held, plus one (0: empty).
    tags: Vec<u32>,
    shades: Vec<u8>,
    computed: usize,
}

impl<'a> LazyShadingTable<'a> {
    /// Slots of the cache.
    pub const SLOTS: usize = 1 << 13;

    pub fn new(format: IndexFormat, lighting: &'a Lighting, spacing: [f64; 3]) -> Self {
        LazyShadingTable {
            format,
            lighting,
            spacing,
            tags: vec![0; Self::SLOTS],
            shades: vec![0; Self::SLOTS],
            computed: 0,
        }
    }

    pub fn format(&self) -> &IndexFormat {
        &self.format
    }

    /// The shade at an index, computing it on first use. Precondition: `index < entries`.
    #[inline]
    pub fn shade(&mut self, index: usize) -> u8 {
        // Indices have at most 24 bits: the tag (index + 1) fits in u32.
        let tag = index as u32 + 1;
        let slot = (tag.wrapping_mul(0x9E37_79B1) >> (32 - 13)) as usize;
        if self.tags[slot] != tag {
            self.shades[slot] = self
                .lighting
                .shade_gradient(self.format.representative(index), self.spacing);
            self.tags[slot] = tag;
            self.computed += 1;
        }
        self.shades[slot]
    }

    /// Entries computed so far (an index evicted and read again counts twice).
    pub fn computed(&self) -> usize {
        self.computed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lighting::LightingModel;

    #[test]
    fn the_float_bit_length_is_the_leading_zero_counts() {
        // Every power of two and its neighbours, runs of ones (which round
        // up when converted whole), and random values below 2^31.
        let mut xs: Vec<u32> = vec![0, 1, 2, 3, 0x7FFF_FFFF, 0x5555_5555, 0x2AAA_AAAA];
        for k in 0..31 {
            let p = 1u32 << k;
            xs.extend([
                p - 1,
                p,
                p + 1,
                (p - 1) | (p >> 1),
                p | (p - 1) & 0x7FFF_FFFF,
            ]);
        }
        let mut rng = crate::test_support::SplitMix64(3);
        xs.extend((0..100_000).map(|_| (rng.next_u64() >> (33 + rng.next_u64() % 31)) as u32));
        for x in xs.into_iter().filter(|&x| x < 1 << 31) {
            assert_eq!(
                crate::table_index::bit_length(x),
                32 - x.leading_zeros(),
                "{x:#x}"
            );
        }
    }

    #[test]
    fn the_cube_map_puts_every_gradient_in_the_cell_about_its_direction() {
        let mut rng = crate::test_support::SplitMix64(7);
        for bits in [3, 5, 7, 8] {
            let f = IndexFormat::new(bits, GradientEstimator::Farid5, TableIndex::CubeMap).unwrap();
            let k = f.cube_bits();
            assert_eq!(f.entries(), 6 << (2 * k));
            assert!(f.entries() <= 1 << f.index_bits());
            // The largest angle between a direction and its cell's middle:
            // half the cell's diagonal at the face's centre, where cells are widest.
            let half_cell = 1.0 / (1u64 << k) as f64;
            let bound = (2f64.sqrt() * half_cell).atan().to_degrees() * 1.001;
            let (mut worst, mut sum, mut n) = (0.0f64, 0.0, 0);
            let mut faces = [false; 6];
            for _ in 0..20_000 {
                let g = [0; 3].map(|_| (rng.next_u64() % 65_535) as i32 - 32_767);
                let index = f.index_of(g);
                assert!(index < f.entries(), "{g:?}");
                faces[index >> (2 * k)] = true;
                let r = f.representative(index);
                let dot = (0..3).map(|a| g[a] as f64 * r[a]).sum::<f64>();
                let length = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
                let angle = (dot / (length(g.map(|v| v as f64)) * length(r)))
                    .clamp(-1.0, 1.0)
                    .acos()
                    .to_degrees();
                assert!(angle <= bound, "B={bits} {g:?}: {angle} > {bound}");
                worst = worst.max(angle);
                sum += angle;
                n += 1;
            }
            assert!(faces.iter().all(|&f| f), "every face is used");
            assert!(
                worst > 0.5 * bound,
                "the bound is tight: {worst} of {bound}"
            );
            if bits == 8 {
                assert!(sum / (n as f64) < 0.05, "mean {}", sum / n as f64);
            }
            // Axis directions land on their faces' middle cells; zero on index 0.
            assert_eq!(f.index_of([0, 0, 0]), 0);
            for (axis, sign) in [(0, 1), (0, -1), (1, 1), (2, -1)] {
                let mut g = [0; 3];
                g[axis] = 1000 * sign;
                let face = 2 * axis + (sign < 0) as usize;
                let middle = 1usize << (k - 1);
                assert_eq!(f.index_of(g), face << (2 * k) | middle << k | middle);
            }
        }
    }

    #[test]
    fn the_lazy_table_reads_as_the_full_table() {
        let lighting = Lighting::new(
            LightingModel::default(),
            [-0.4, -0.5, -1.0],
            [0.1, 0.2, -1.0],
        )
        .unwrap();
        for (bits, index) in [
            (4, TableIndex::MostSignificantBits),
            (6, TableIndex::BlockFloatingPoint),
        ] {
            let format = IndexFormat::new(bits, GradientEstimator::Cubic, index).unwrap();
            let full = ShadingTable::build(format, &lighting, [1.0, 1.0, 2.0], 2);
            let mut lazy = LazyShadingTable::new(format, &lighting, [1.0, 1.0, 2.0]);
            // Every entry, in a scrambled order and twice over.
            let n = format.entries();
            for k in 0..2 * n {
                let i = (k * 7919) % n;
                assert_eq!(lazy.shade(i), full.shade(i), "entry {i}");
            }
            // A table that fits the cache is computed once an entry; a larger
            // one at most once per read.
            if n <= LazyShadingTable::SLOTS {
                assert_eq!(lazy.computed(), n);
            } else {
                assert!((n..=2 * n).contains(&lazy.computed()));
            }
        }
    }

    fn all_gradients(max: i32, step: i32) -> impl Iterator<Item = [i32; 3]> {
        let r = move || (-max..=max).step_by(step as usize);
        r().flat_map(move |x| r().flat_map(move |y| r().map(move |z| [x, y, z])))
    }

    #[test]
    fn paper_sizes_are_15_and_21_bits() {
        let f = IndexFormat::new(
            5,
            GradientEstimator::Central,
            TableIndex::MostSignificantBits,
        )
        .unwrap();
        assert_eq!((f.index_bits(), f.entries()), (15, 32 * 1024));
        let f =
            IndexFormat::new(7, GradientEstimator::Cubic, TableIndex::MostSignificantBits).unwrap();
        assert_eq!(f.index_bits(), 21);
        assert!(
            IndexFormat::new(2, GradientEstimator::Cubic, TableIndex::MostSignificantBits).is_err()
        );
        assert!(
            IndexFormat::new(9, GradientEstimator::Cubic, TableIndex::MostSignificantBits).is_err()
        );
    }

    #[test]
    fn indices_in_vector_lanes_are_the_one_at_a_time_indices() {
        let mut rng = crate::test_support::SplitMix64(31);
        let mut formats = 0;
        for estimator in [GradientEstimator::Farid5, GradientEstimator::Central] {
            for index in [
                TableIndex::MostSignificantBits,
                TableIndex::BlockFloatingPoint,
                TableIndex::CubeMap,
            ] {
                for bits in [3, 4, 5] {
                    let Ok(f) = IndexFormat::new(bits, estimator, index) else {
                        continue;
                    };
                    formats += 1;
                    let limit = 1i64 << (f.register_bits - 1);
                    for chunk in 0..64 {
                        // Across the register, small ones, zero and the extremes.
                        let range = if chunk % 3 == 0 { 9 } else { 2 * limit as u64 };
                        let mut c = [[0i32; 16]; 3];
                        for lanes in c.iter_mut() {
                            for v in lanes.iter_mut() {
                                *v = ((rng.next_u64() % range) as i64 - range as i64 / 2) as i32;
                            }
                        }
                        if chunk == 0 {
                            (c[0][0], c[1][0], c[2][0]) = (0, 0, 0);
                            (c[0][1], c[1][1], c[2][1]) = (limit as i32 - 1, -(limit as i32), 0);
                            (c[0][2], c[1][2], c[2][2]) = (-1, -1, -1);
                        }
                        if chunk == 1 {
                            // Beyond any register: the cube map's exact fallback.
                            (c[0][3], c[1][4], c[2][5]) = (i32::MIN, 1 << 28, i32::MAX);
                        }
                        for level in crate::simd::CpuLevel::available() {
                            let index = crate::simd::vectorised(level, || f.index_lanes(level, &c));
                            for l in 0..16 {
                                let g = [c[0][l], c[1][l], c[2][l]];
                                if chunk == 1
                                    && f.index != TableIndex::CubeMap
                                    && (3..6).contains(&l)
                                {
                                    continue;
                                }
                                assert_eq!(
                                    index[l] as usize,
                                    f.index_of(g),
                                    "{level:?} {f:?} {g:?}"
                                );
                            }
                        }
                    }
                }
            }
        }
        assert!(formats >= 12, "only {formats} formats tried");
    }

    #[test]
    fn every_gradient_falls_in_the_cell_its_index_names() {
        for e in GradientEstimator::ALL {
            for bits in MIN_BITS..=MAX_BITS {
                let f = IndexFormat::new(bits, e, TableIndex::MostSignificantBits).unwrap();
                let cell = 1i32 << (f.register_bits - bits);
                for g in all_gradients(e.max_magnitude(), e.max_magnitude() / 53) {
                    let index = f.index_of(g);
                    assert!(index < f.entries());
                    let q = f.codes(index);
                    for k in 0..3 {
                        assert!(
                            q[k] * cell <= g[k] && g[k] < (q[k] + 1) * cell,
                            "{e:?} B={bits} {g:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn block_float_shifts_the_largest_component_to_fill_the_register_and_keeps_direction() {
        for e in GradientEstimator::ALL {
            let w = e.component_bits();
            let f = IndexFormat::new(5, e, TableIndex::BlockFloatingPoint).unwrap();
            for g in all_gradients(e.max_magnitude(), e.max_magnitude() / 47) {
                let s = f.block_shift(g);
                let shifted = g.map(|v| v << s);
                // Still fits W bits.
                assert!(shifted
                    .iter()
                    .all(|&v| v >= -(1 << (w - 1)) && v < (1 << (w - 1))));
                // And no further shift would fit: the largest fills the register.
                if g != [0, 0, 0] {
                    assert!(
                        shifted
                            .iter()
                            .any(|&v| !(v << 1 >= -(1 << (w - 1)) && v << 1 < (1 << (w - 1)))),
                        "{g:?}"
                    );
                }
            }
            // Scaling a gradient by a power of two leaves its index unchanged.
            assert_eq!(f.index_of([3, -5, 1]), f.index_of([48, -80, 16]));
            // A small gradient keeps its direction under block-float, not under msb.
            let msb = IndexFormat {
                index: TableIndex::MostSignificantBits,
                ..f
            };
            assert_eq!(msb.index_of([3, -5, 1]), msb.index_of([1, -1, 1]));
            assert_ne!(f.index_of([3, -5, 1]), f.index_of([1, -1, 1]));
        }
    }

    #[test]
    fn table_shades_stay_close_to_double_precision() {
        // With B = 8 the cell is 2 (central) or 32 (cubic) register units:
        // on gradients of the size a surface gives, the table is within a
        // few grey levels of the exact shade.
        let lighting = Lighting::new(
            LightingModel::diffuse_only(),
            [0.3, -0.5, -1.0],
            [0.0, 0.0, -1.0],
        )
        .unwrap();
        for e in GradientEstimator::ALL {
            for index in [
                TableIndex::MostSignificantBits,
                TableIndex::BlockFloatingPoint,
            ] {
                let f = IndexFormat::new(8, e, index).unwrap();
                let table = ShadingTable::build(f, &lighting, [1.0; 3], 2);
                let mut worst = 0i32;
                for g in all_gradients(e.max_magnitude(), e.max_magnitude() / 9) {
                    let m = g.iter().map(|v| v.abs()).max().unwrap();
                    if m < e.max_magnitude() / 2 {
                        continue;
                    }
                    let exact = lighting.shade_gradient(g.map(|v| v as f64), [1.0; 3]) as i32;
                    worst = worst.max((table.shade(f.index_of(g)) as i32 - exact).abs());
                }
                assert!(worst <= 4, "{e:?} {index:?}: {worst}");
            }
        }
    }

    #[test]
    fn thread_count_does_not_change_the_table() {
        let lighting =
            Lighting::new(LightingModel::default(), [1.0, 2.0, -3.0], [0.0, 0.0, -1.0]).unwrap();
        let f =
            IndexFormat::new(6, GradientEstimator::Cubic, TableIndex::BlockFloatingPoint).unwrap();
        assert_eq!(
            ShadingTable::build(f, &lighting, [1.0, 1.0, 2.0], 1),
            ShadingTable::build(f, &lighting, [1.0, 1.0, 2.0], 7)
        );
    }
}
