//! The table index (section 5.1): how a gradient's three components become
//! the address of a shade. The kinds and their arithmetic are documented in
//! [`crate::shading_table`]; this leaf module holds the format so that the
//! vector kernels ([`crate::simd`]), the gradient calculator and the table
//! share it without importing one another. The vector lanes of
//! [`IndexFormat::index_lanes`] live with the kernels in [`crate::simd`].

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
