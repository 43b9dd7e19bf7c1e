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
use crate::simd::CpuLevel;

/// How the gradient is turned into a table index.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TableIndex {
    /// The paper's index: the B most significant bits of each register.
    MostSignificantBits,
    /// A shared left shift by the leading redundant sign bits, then B bits.
    BlockFloatingPoint,
    /// The direction's face of a cube and two quantised ratios.
    CubeMap,
}

impl TableIndex {
    pub fn name(self) -> &'static str {
        match self {
            TableIndex::MostSignificantBits => "msb",
            TableIndex::BlockFloatingPoint => "block-float",
            TableIndex::CubeMap => "cube",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        [
            TableIndex::MostSignificantBits,
            TableIndex::BlockFloatingPoint,
            TableIndex::CubeMap,
        ]
        .into_iter()
        .find(|i| i.name() == name)
    }
}

/// Valid bits per component.
pub const MIN_BITS: u32 = 3;
pub const MAX_BITS: u32 = 8;

/// The index arithmetic: register width, bits per component and index kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct IndexFormat {
    /// B, bits taken from each component: 3..=8.
    pub bits: u32,
    /// W, the width of each component register: 9 or 13.
    pub register_bits: u32,
    pub index: TableIndex,
}

/// `32 − x.leading_zeros()` for x < 2³¹, by the exponent of x converted to
/// f32, which vectorises on every level: x's top bit is kept and every bit
/// that has a set bit just above it cleared, so the conversion cannot round
/// up to the next power of two (what is left is below 4/3 of the top bit).
#[inline(always)]
pub(crate) fn bit_length(x: u32) -> u32 {
    let kept = (x & !(x >> 1)) as i32;
    let exponent = ((kept as f32).to_bits() >> 23) as i32;
    (exponent - 126).max(0) as u32
}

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

    /// 3B, the width of the table index.
    pub fn index_bits(&self) -> u32 {
        3 * self.bits
    }

    /// The number of entries: 2^(3B), or 6·4^k for the cube map.
    pub fn entries(&self) -> usize {
        match self.index {
            TableIndex::CubeMap => 6 << (2 * self.cube_bits()),
            _ => 1 << self.index_bits(),
        }
    }

    /// k, the bits of each of the cube map's two ratios: ⌊(3B − 3)/2⌋.
    pub fn cube_bits(&self) -> u32 {
        (3 * self.bits - 3) / 2
    }

    /// The index of a gradient whose components fit the register width.
    #[inline(always)]
    pub fn index_of(&self, g: [i32; 3]) -> usize {
        match self.index {
            TableIndex::MostSignificantBits => self.index_msb(g),
            TableIndex::BlockFloatingPoint => self.index_block_float(g),
            TableIndex::CubeMap => self.index_cube(g),
        }
    }

    /// The indices of 16 gradients given as their three components' lanes,
    /// each as [`IndexFormat::index_of`] gives it: in vector lanes when
    /// inlined into a vector level's build (`level`, at most what the CPU
    /// runs; the cube map by [`crate::simd::cube_indices`] on AVX2 and up).
    #[inline(always)]
    pub fn index_lanes(&self, level: CpuLevel, c: &[[i32; 16]; 3]) -> [u16; 16] {
        if let Some(index) = crate::simd::table_indices(level, c, *self) {
            return index;
        }
        let mut index = [0u16; 16];
        if self.index == TableIndex::CubeMap {
            return self.index_cube_lanes(level, c);
        }
        let (b, drop, top) = (
            self.bits,
            self.register_bits - self.bits,
            self.register_bits - 1,
        );
        let mask = (1i32 << b) - 1;
        let mut shift = [0u32; 16];
        if self.index == TableIndex::BlockFloatingPoint {
            // `block_shift`, lane by lane, the bit length from a float's
            // exponent (no vector leading-zero count before AVX-512 CD).
            for l in 0..16 {
                let magnitude = |v: i32| (v ^ (v >> 31)) as u32;
                let combined = magnitude(c[0][l]) | magnitude(c[1][l]) | magnitude(c[2][l]);
                shift[l] = (top as i32 - bit_length(combined) as i32).max(0) as u32;
            }
        }
        for l in 0..16 {
            let code = |k: usize| ((c[k][l] << shift[l]) >> drop) & mask;
            index[l] = ((code(0) << (2 * b)) | (code(1) << b) | code(2)) as u16;
        }
        index
    }

    /// [`IndexFormat::index_cube`] of 16 gradients in vector lanes: the
    /// face by lane selects, each ratio ⌊(c + m)·2^k / 2m⌋ as an f32
    /// quotient truncated. That is exact while the numerator stays below
    /// 2²⁴: both operands are then exact, and a quotient that is not a
    /// whole number lies at least 1/2m below the next one, farther than
    /// its rounding can move it. A chunk with a larger component (beyond
    /// the register widths translucent frames index) takes the scalar
    /// division instead; on AVX2 and up, the same arithmetic is
    /// [`crate::simd::cube_indices`], held to these lanes by the tests.
    #[inline(always)]
    fn index_cube_lanes(&self, level: CpuLevel, c: &[[i32; 16]; 3]) -> [u16; 16] {
        let k = self.cube_bits();
        if let Some(index) = crate::simd::cube_indices(level, c, k) {
            return index;
        }
        if k > 22 || crate::simd::magnitude_bits(c) >= 1 << (23 - k) {
            return std::array::from_fn(|l| self.index_cube([c[0][l], c[1][l], c[2][l]]) as u16);
        }
        let top = (1i32 << k) - 1;
        let (mut m, mut face, mut num, mut den) =
            ([0i32; 16], [0i32; 16], [[0f32; 16]; 2], [0f32; 16]);
        for l in 0..16 {
            let (x, y, z) = (c[0][l], c[1][l], c[2][l]);
            let (ax, ay, az) = (x.abs(), y.abs(), z.abs());
            // The largest component's axis, ties to the lower one.
            let on_x = ax >= ay && ax >= az;
            let on_y = !on_x && ay >= az;
            let pick = |a: i32, b: i32, c: i32| {
                if on_x {
                    a
                } else if on_y {
                    b
                } else {
                    c
                }
            };
            m[l] = pick(ax, ay, az);
            face[l] = pick(0, 2, 4) + (pick(x, y, z) < 0) as i32;
            // The other two in axis order after it, cyclically (a zero
            // gradient divides by 1, its index set below).
            num[0][l] = ((pick(y, z, x) + m[l]) << k) as f32;
            num[1][l] = ((pick(z, x, y) + m[l]) << k) as f32;
            den[l] = (2 * m[l]).max(1) as f32;
        }
        // The whole quotient (below 2^23) read from the mantissa of 2^23
        // plus it: a float-to-integer conversion without the saturating
        // checks that keep `as` out of vector lanes.
        const TWO_23: f32 = 8_388_608.0;
        let mut code = [[0i32; 16]; 2];
        for (code, num) in code.iter_mut().zip(&num) {
            for l in 0..16 {
                let whole = (num[l] / den[l]).floor() + TWO_23;
                code[l] = (whole.to_bits() as i32 - TWO_23.to_bits() as i32).min(top);
            }
        }
        let mut index = [0i32; 16];
        for l in 0..16 {
            let i = (face[l] << (2 * k)) | (code[0][l] << k) | code[1][l];
            index[l] = if m[l] == 0 { 0 } else { i };
        }
        index.map(|i| i as u16)
    }

    /// The cube-map index: the face of the largest component (ties to the
    /// lower axis), then the other two components (in axis order after it,
    /// cyclically) over its magnitude, each `((c + m)·2^k) / 2m` clamped to
    /// 2^k − 1. The zero gradient is index 0.
    #[inline(always)]
    pub fn index_cube(&self, g: [i32; 3]) -> usize {
        let a = g.map(|v| (v as i64).abs());
        let axis = if a[0] >= a[1] && a[0] >= a[2] {
            0
        } else if a[1] >= a[2] {
            1
        } else {
            2
        };
        let m = a[axis];
        if m == 0 {
            return 0;
        }
        let k = self.cube_bits();
        let top = (1i64 << k) - 1;
        let code = |c: i32| ((((c as i64) + m) << k) / (2 * m)).min(top) as usize;
        let face = 2 * axis + (g[axis] < 0) as usize;
        (face << (2 * k)) | code(g[(axis + 1) % 3]) << k | code(g[(axis + 2) % 3])
    }

    /// The paper's index: `G >> (W − B)` per component.
    #[inline(always)]
    pub fn index_msb(&self, g: [i32; 3]) -> usize {
        let drop = self.register_bits - self.bits;
        self.pack([g[0] >> drop, g[1] >> drop, g[2] >> drop])
    }

    /// The block-floating-point index: shift all three left by the redundant
    /// sign bits of the largest, then take the top B bits.
    #[inline(always)]
    pub fn index_block_float(&self, g: [i32; 3]) -> usize {
        let shift = self.block_shift(g);
        let drop = self.register_bits - self.bits;
        self.pack([
            (g[0] << shift) >> drop,
            (g[1] << shift) >> drop,
            (g[2] << shift) >> drop,
        ])
    }

    /// The common shift of the block-floating-point index: W − 1 minus the
    /// bit length of the OR of the components' magnitudes (|g| for g ≥ 0,
    /// |g| − 1 for g < 0, i.e. g XOR its sign: exactly the bits a two's
    /// complement number needs beside its sign).
    #[inline(always)]
    pub fn block_shift(&self, g: [i32; 3]) -> u32 {
        let magnitude = |v: i32| (v ^ (v >> 31)) as u32;
        let combined = magnitude(g[0]) | magnitude(g[1]) | magnitude(g[2]);
        let bit_length = 32 - combined.leading_zeros();
        (self.register_bits - 1).saturating_sub(bit_length)
    }

    #[inline(always)]
    fn pack(&self, code: [i32; 3]) -> usize {
        let b = self.bits;
        let mask = (1i32 << b) - 1;
        (((code[0] & mask) << (2 * b)) | ((code[1] & mask) << b) | (code[2] & mask)) as usize
    }

    /// The signed codes (qx, qy, qz) of an index.
    pub fn codes(&self, index: usize) -> [i32; 3] {
        let b = self.bits;
        let mask = (1usize << b) - 1;
        let sign_extend = |u: usize| {
            let u = u as i32;
            if u >= 1 << (b - 1) {
                u - (1 << b)
            } else {
                u
            }
        };
        [
            sign_extend((index >> (2 * b)) & mask),
            sign_extend((index >> b) & mask),
            sign_extend(index & mask),
        ]
    }

    /// The gradient each index stands for: the middle of its cell, in
    /// register units.
    pub fn representative(&self, index: usize) -> [f64; 3] {
        if self.index == TableIndex::CubeMap {
            // The middle of the cell on its face, the face's axis at ±1.
            let k = self.cube_bits();
            let mask = (1usize << k) - 1;
            let face = index >> (2 * k);
            let ratio = |code: usize| (2.0 * (code as f64 + 0.5)) / (1u64 << k) as f64 - 1.0;
            let axis = face / 2;
            let mut n = [0.0; 3];
            n[axis] = if face % 2 == 1 { -1.0 } else { 1.0 };
            n[(axis + 1) % 3] = ratio((index >> k) & mask);
            n[(axis + 2) % 3] = ratio(index & mask);
            return n;
        }
        let cell = (1u32 << (self.register_bits - self.bits)) as f64;
        self.codes(index).map(|q| (q as f64 + 0.5) * cell - 0.5)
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
        let entries = format.entries();
        let mut shades = vec![0u8; entries];
        let chunk = entries.div_ceil(threads.clamp(1, 64)).max(4096);
        let parts: Vec<(usize, &mut [u8])> = shades.chunks_mut(chunk).enumerate().collect();
        let level = crate::simd::CpuLevel::current();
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
            assert_eq!(bit_length(x), 32 - x.leading_zeros(), "{x:#x}");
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
