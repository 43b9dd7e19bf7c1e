//! Run-time chosen vector kernels, rav1e-style: one [`CpuLevel`] enum
//! detected once, a plain-Rust reference for every kernel, and tests that
//! hold every level the machine has equal to the reference.
//!
//! The one kernel the frame needs vectorised is *classification*: which
//! voxels of a scanline are opaque (grey ≥ threshold). The visibility pass
//! reads every voxel of the volume each frame but works only on the opaque
//! ones, so it asks for a scanline's opaque voxels as bit masks, 64 voxels a
//! word, and walks the set bits. On AVX-512BW one compare classifies 64
//! voxels; AVX2 does 32 (unsigned ≥ as max(v, t) == v), SSE2 16.
//!
//! `VOLSHADE_CPU=scalar|sse2|avx2|avx512` caps the level (for tests and
//! benchmarks); the default is the best the CPU has.

#![allow(unsafe_code)]

use std::sync::OnceLock;

/// Vector instruction sets, in increasing order of width.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum CpuLevel {
    Scalar,
    Sse2,
    Avx2,
    Avx512,
}

impl CpuLevel {
    pub const ALL: [CpuLevel; 4] = [
        CpuLevel::Scalar,
        CpuLevel::Sse2,
        CpuLevel::Avx2,
        CpuLevel::Avx512,
    ];

    pub fn name(self) -> &'static str {
        match self {
            CpuLevel::Scalar => "scalar",
            CpuLevel::Sse2 => "sse2",
            CpuLevel::Avx2 => "avx2",
            CpuLevel::Avx512 => "avx512",
        }
    }

    /// The best level this CPU runs.
    pub fn detect() -> CpuLevel {
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx512f")
                && is_x86_feature_detected!("avx512bw")
                && is_x86_feature_detected!("avx512cd")
                && is_x86_feature_detected!("avx512dq")
                && is_x86_feature_detected!("avx512vl")
            {
                return CpuLevel::Avx512;
            }
            if is_x86_feature_detected!("avx2") {
                return CpuLevel::Avx2;
            }
            CpuLevel::Sse2
        }
        #[cfg(not(target_arch = "x86_64"))]
        CpuLevel::Scalar
    }

    /// The levels this CPU runs, from scalar up.
    pub fn available() -> Vec<CpuLevel> {
        let best = CpuLevel::detect();
        CpuLevel::ALL.into_iter().filter(|&l| l <= best).collect()
    }

    /// The level the renderer uses: the detected one, capped by `VOLSHADE_CPU`.
    pub fn current() -> CpuLevel {
        static LEVEL: OnceLock<CpuLevel> = OnceLock::new();
        *LEVEL.get_or_init(|| {
            let best = CpuLevel::detect();
            std::env::var("VOLSHADE_CPU")
                .ok()
                .and_then(|v| CpuLevel::ALL.into_iter().find(|l| l.name() == v))
                .map_or(best, |cap| cap.min(best))
        })
    }
}

/// Run `kernel` compiled for `level`'s instruction set (at most what the
/// CPU runs; a higher one runs the best available): plain Rust written so
/// that the compiler vectorises it, here given the wider lanes. Every level
/// must compute the same bytes — integer kernels whose sums are exact, or
/// float ones, whose operations Rust neither fuses nor reorders — and the
/// kernel's tests hold each level equal to its baseline build.
#[inline]
pub fn vectorised<R>(level: CpuLevel, kernel: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    {
        match level.min(CpuLevel::detect()) {
            // SAFETY: the level is at most what the CPU was detected to run.
            CpuLevel::Avx512 => return unsafe { x86::with_avx512(kernel) },
            // SAFETY: as above.
            CpuLevel::Avx2 => return unsafe { x86::with_avx2(kernel) },
            CpuLevel::Sse2 | CpuLevel::Scalar => {}
        }
    }
    let _ = level;
    kernel()
}

/// Words of opaque bits for a scanline of `n` voxels.
pub fn mask_words(n: usize) -> usize {
    n.div_ceil(64)
}

/// Set bit `x % 64` of `masks[x / 64]` for every `row[x] >= threshold`;
/// bits past the row's end are 0. `masks` holds [`mask_words`]`(row.len())`
/// words. Dispatches to `level`, which must be at most [`CpuLevel::detect`]
/// (a higher one runs the best available instead).
#[inline]
pub fn opaque_mask(level: CpuLevel, row: &[u8], threshold: u8, masks: &mut [u64]) {
    let masks = &mut masks[..mask_words(row.len())];
    #[cfg(target_arch = "x86_64")]
    {
        let level = level.min(CpuLevel::detect());
        match level {
            // SAFETY: the level is at most what the CPU was detected to run.
            CpuLevel::Avx512 => return unsafe { x86::opaque_mask_avx512(row, threshold, masks) },
            // SAFETY: as above.
            CpuLevel::Avx2 => return unsafe { x86::opaque_mask_avx2(row, threshold, masks) },
            // SAFETY: SSE2 is part of x86_64.
            CpuLevel::Sse2 => return unsafe { x86::opaque_mask_sse2(row, threshold, masks) },
            CpuLevel::Scalar => {}
        }
    }
    let _ = level;
    opaque_mask_scalar(row, threshold, masks)
}

/// The reference: one voxel at a time.
pub fn opaque_mask_scalar(row: &[u8], threshold: u8, masks: &mut [u64]) {
    for (word, chunk) in masks.iter_mut().zip(row.chunks(64)) {
        let mut bits = 0u64;
        for (i, &grey) in chunk.iter().enumerate() {
            bits |= ((grey >= threshold) as u64) << i;
        }
        *word = bits;
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::opaque_mask_scalar;
    use std::arch::x86_64::*;

    /// A row's tail shorter than a word, copied into a zeroed 64-byte block.
    #[inline(always)]
    fn tail_block(chunk: &[u8]) -> [u8; 64] {
        let mut block = [0u8; 64];
        block[..chunk.len()].copy_from_slice(chunk);
        block
    }

    /// Tail bits beyond the row must be 0 even when threshold is 0.
    #[inline(always)]
    fn keep(len: usize) -> u64 {
        if len >= 64 {
            u64::MAX
        } else {
            (1u64 << len) - 1
        }
    }

    /// `kernel` inlined into a function built for AVX-512 (F, BW, and CD,
    /// DQ, VL: lane-wise leading zeros, 64-bit lanes, masked 256-bit ops —
    /// every AVX-512 CPU since Skylake has all five).
    #[target_feature(enable = "avx512f,avx512bw,avx512cd,avx512dq,avx512vl")]
    #[inline]
    pub unsafe fn with_avx512<R>(kernel: impl FnOnce() -> R) -> R {
        kernel()
    }

    /// `kernel` inlined into a function built for AVX2.
    #[target_feature(enable = "avx2")]
    #[inline]
    pub unsafe fn with_avx2<R>(kernel: impl FnOnce() -> R) -> R {
        kernel()
    }

    #[target_feature(enable = "avx512f,avx512bw")]
    pub unsafe fn opaque_mask_avx512(row: &[u8], threshold: u8, masks: &mut [u64]) {
        let t = _mm512_set1_epi8(threshold as i8);
        for (word, chunk) in masks.iter_mut().zip(row.chunks(64)) {
            let block;
            let bytes: &[u8] = if chunk.len() == 64 {
                chunk
            } else {
                block = tail_block(chunk);
                &block
            };
            // SAFETY: `bytes` holds 64 readable bytes; loadu has no alignment need.
            let v = unsafe { _mm512_loadu_si512(bytes.as_ptr() as *const _) };
            *word = _mm512_cmpge_epu8_mask(v, t) & keep(chunk.len());
        }
    }

    #[target_feature(enable = "avx2")]
    pub unsafe fn opaque_mask_avx2(row: &[u8], threshold: u8, masks: &mut [u64]) {
        let t = _mm256_set1_epi8(threshold as i8);
        for (word, chunk) in masks.iter_mut().zip(row.chunks(64)) {
            let block;
            let bytes: &[u8] = if chunk.len() == 64 {
                chunk
            } else {
                block = tail_block(chunk);
                &block
            };
            let mut bits = 0u64;
            for half in 0..2 {
                // SAFETY: bytes[32·half..32·half+32] is in bounds (64 bytes).
                let v = unsafe { _mm256_loadu_si256(bytes.as_ptr().add(32 * half) as *const _) };
                let ge = _mm256_cmpeq_epi8(_mm256_max_epu8(v, t), v);
                bits |= (_mm256_movemask_epi8(ge) as u32 as u64) << (32 * half);
            }
            *word = bits & keep(chunk.len());
        }
    }

    #[target_feature(enable = "sse2")]
    pub unsafe fn opaque_mask_sse2(row: &[u8], threshold: u8, masks: &mut [u64]) {
        if row.is_empty() {
            return opaque_mask_scalar(row, threshold, masks);
        }
        let t = _mm_set1_epi8(threshold as i8);
        for (word, chunk) in masks.iter_mut().zip(row.chunks(64)) {
            let block;
            let bytes: &[u8] = if chunk.len() == 64 {
                chunk
            } else {
                block = tail_block(chunk);
                &block
            };
            let mut bits = 0u64;
            for quarter in 0..4 {
                // SAFETY: bytes[16·q..16·q+16] is in bounds (64 bytes).
                let v = unsafe { _mm_loadu_si128(bytes.as_ptr().add(16 * quarter) as *const _) };
                let ge = _mm_cmpeq_epi8(_mm_max_epu8(v, t), v);
                bits |= (_mm_movemask_epi8(ge) as u32 as u64 & 0xFFFF) << (16 * quarter);
            }
            *word = bits & keep(chunk.len());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::SplitMix64;

    #[test]
    fn every_level_equals_the_scalar_reference() {
        let mut rng = SplitMix64(7);
        let levels = CpuLevel::available();
        assert!(levels.contains(&CpuLevel::Scalar));
        for len in [
            0usize, 1, 15, 16, 17, 31, 32, 33, 63, 64, 65, 127, 128, 200, 257,
        ] {
            let row: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
            for threshold in [0u8, 1, 127, 128, 200, 255] {
                let mut want = vec![0xAAu64; mask_words(len)];
                opaque_mask_scalar(&row, threshold, &mut want);
                for &level in &levels {
                    let mut got = vec![0x55u64; mask_words(len)];
                    opaque_mask(level, &row, threshold, &mut got);
                    assert_eq!(got, want, "{level:?}, {len} voxels, threshold {threshold}");
                }
            }
        }
    }

    #[test]
    fn the_reference_sets_exactly_the_opaque_bits() {
        let row: Vec<u8> = (0..70).map(|i| if i % 3 == 0 { 200 } else { 10 }).collect();
        let mut masks = vec![0u64; 2];
        opaque_mask_scalar(&row, 100, &mut masks);
        for x in 0..70 {
            assert_eq!(masks[x / 64] >> (x % 64) & 1 == 1, x % 3 == 0, "voxel {x}");
        }
        assert_eq!(masks[1] >> 6, 0, "no bits past the row");
        // Threshold 0: every voxel opaque, still no bits past the end.
        opaque_mask_scalar(&row, 0, &mut masks);
        assert_eq!((masks[0], masks[1]), (u64::MAX, (1 << 6) - 1));
    }
}
