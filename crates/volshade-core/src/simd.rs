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
//! The translucent classification has a second: of a scanline's
//! candidates, the voxels with a base opacity, packed with their shade
//! indices ([`keep_candidates`]): on AVX-512 a lookup by permutations of
//! the 16-bit opacity table held in registers and a compressing store
//! sixteen voxels at a time (the 256³ phantom's streaming preparation
//! 68 → 60 ms on one thread with a gather, 0.93× that by the lookup); on
//! AVX2 a gather and a table-driven permutation eight at a time; elsewhere
//! its scalar reference. And a third: the table index of 16 gradients
//! ([`table_indices`] on AVX-512, [`cube_indices`] for the cube map on
//! AVX2 too), beside the portable lanes of `IndexFormat::index_lanes`. The
//! 5×5×5 estimators' last two passes by chunks of candidates
//! ([`separable_chunks`], AVX-512) are the fourth.
//!
//! `VOLSHADE_CPU=scalar|sse2|avx2|avx512` caps the level (for tests and
//! benchmarks); the default is the best the CPU has.

#![allow(unsafe_code)]

use crate::table_index::{bit_length, IndexFormat, TableIndex};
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

    /// The best level this CPU runs (found once; every kernel's dispatch
    /// asks, several times a scanline).
    #[inline]
    pub fn detect() -> CpuLevel {
        static BEST: OnceLock<CpuLevel> = OnceLock::new();
        *BEST.get_or_init(CpuLevel::probe)
    }

    fn probe() -> CpuLevel {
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

/// Which of a mask word's four chunks of 16 voxels hold a set bit: bit j
/// for voxels 16j .. 16j + 16 (the chunks the AVX-512 kernels take).
#[inline(always)]
pub fn chunk_bits(word: u64) -> u32 {
    (0..4).fold(0u32, |c, j| {
        c | ((((word >> (16 * j)) as u16 != 0) as u32) << j)
    })
}

/// A classified voxel packed in 64 bits, as [`keep_candidates`] writes it:
/// bits 0–15 its position `a` along the scanline, 16–31 its base opacity,
/// 32–47 its shade index, 48–55 its grey value.
#[inline(always)]
pub fn pack_voxel(a: u16, base: u16, normal: u16, grey: u8) -> u64 {
    a as u64 | (base as u64) << 16 | (normal as u64) << 32 | (grey as u64) << 48
}

/// A frame's base opacity by grey value, in the two widths the keep
/// kernels read it in: 32 bits for the gathers, 16 for AVX-512's lookups
/// by permutation.
#[derive(Clone, Debug)]
pub struct BaseOpacities {
    pub wide: [u32; 256],
    pub narrow: [u16; 256],
}

impl BaseOpacities {
    pub fn new(base: &[u16; 256]) -> Self {
        BaseOpacities {
            wide: base.map(u32::from),
            narrow: *base,
        }
    }
}

/// The classification's second kernel: of a scanline's candidates (the
/// bits of `masks`, [`mask_words`]`(row.len())` words), the voxels whose
/// grey value has a base opacity (`base[grey] > 0`) packed into `out` in
/// order of x ([`pack_voxel`], with shade index `normals[x]`), their bits
/// into `kept`; how many. `out` and `normals` hold at least `row.len()`;
/// bits past the row's end are ignored.
/// On AVX-512 sixteen candidates at a time: their greys, their base
/// opacities looked up by permutations of the 16-bit table in registers,
/// and a compressing store of the kept ones.
#[inline]
pub fn keep_candidates(
    level: CpuLevel,
    row: &[u8],
    masks: &[u64],
    base: &BaseOpacities,
    normals: &[u16],
    out: &mut [u64],
    kept: &mut [u64],
) -> usize {
    let words = mask_words(row.len());
    assert!(
        masks.len() >= words && kept.len() >= words,
        "a word of bits for every 64 voxels"
    );
    assert!(
        normals.len() >= row.len() && out.len() >= row.len(),
        "room for every voxel"
    );
    #[cfg(target_arch = "x86_64")]
    if level.min(CpuLevel::detect()) == CpuLevel::Avx512 {
        // SAFETY: AVX-512 was detected; the lengths are as asserted above.
        return unsafe {
            x86::keep_candidates_avx512(
                row,
                &masks[..words],
                &base.narrow,
                normals,
                out,
                &mut kept[..words],
            )
        };
    }
    #[cfg(target_arch = "x86_64")]
    if level.min(CpuLevel::detect()) == CpuLevel::Avx2 {
        // SAFETY: AVX2 was detected; the lengths are as asserted above.
        return unsafe {
            x86::keep_candidates_avx2(
                row,
                &masks[..words],
                &base.wide,
                normals,
                out,
                &mut kept[..words],
            )
        };
    }
    let _ = level;
    keep_candidates_scalar(
        row,
        &masks[..words],
        &base.wide,
        normals,
        out,
        &mut kept[..words],
    )
}

/// The reference: one candidate at a time.
pub fn keep_candidates_scalar(
    row: &[u8],
    masks: &[u64],
    base: &[u32; 256],
    normals: &[u16],
    out: &mut [u64],
    kept: &mut [u64],
) -> usize {
    let mut n = 0;
    for (w, (&word, kept)) in masks.iter().zip(kept.iter_mut()).enumerate() {
        *kept = keep_bits(row, w * 64, word, base, normals, out, &mut n);
    }
    n
}

/// The reference's step, shared with the vector kernels' sparse bytes:
/// of the candidates `bits` of voxels from `x0` (bit i voxel x0 + i; those
/// past the row ignored), those with a base opacity packed into `out[n..]`
/// (advancing n); their bits.
#[inline(always)]
fn keep_bits(
    row: &[u8],
    x0: usize,
    mut bits: u64,
    base: &[u32; 256],
    normals: &[u16],
    out: &mut [u64],
    n: &mut usize,
) -> u64 {
    let mut keep = 0u64;
    while bits != 0 {
        let bit = bits.trailing_zeros();
        bits &= bits - 1;
        let x = x0 + bit as usize;
        let Some(&grey) = row.get(x) else { break };
        let b = base[grey as usize];
        if b == 0 {
            continue;
        }
        out[*n] = pack_voxel(x as u16, b as u16, normals[x], grey);
        *n += 1;
        keep |= 1 << bit;
    }
    keep
}

/// Every component's magnitude or-ed: at least a power of two exactly
/// when one of them is (a vector of ors, where a maximum would not be).
#[inline(always)]
pub fn magnitude_bits(c: &[[i32; 16]; 3]) -> u32 {
    let mut bits = 0u32;
    for lanes in c {
        for &v in lanes {
            bits |= v.unsigned_abs();
        }
    }
    bits
}

/// The cube-map table indices of 16 gradients (three components' lanes),
/// k the ratios' bits: on AVX2 in 256-bit lanes when every magnitude is
/// below 2^(23 − k) (where its f32 quotients are exact); else `None`, for
/// the caller's portable lanes (`IndexFormat::index_cube_lanes`, the
/// reference the tests hold it to) or its scalar division. (On AVX-512,
/// [`table_indices`] computes them first.)
#[inline(always)]
pub fn cube_indices(level: CpuLevel, c: &[[i32; 16]; 3], k: u32) -> Option<[u16; 16]> {
    #[cfg(target_arch = "x86_64")]
    if level.min(CpuLevel::detect()) >= CpuLevel::Avx2 && (1..=22).contains(&k) {
        if magnitude_bits(c) >= 1 << (23 - k) {
            return None;
        }
        // SAFETY: AVX2 was detected (AVX-512 CPUs have it too).
        return Some(unsafe { x86::cube_indices_avx2(c, k) });
    }
    let _ = (level, c, k);
    None
}

/// `format`'s table indices of 16 gradients (three components' lanes) on
/// AVX-512, in one register a component; `None` below that level, or for
/// a cube map that is not exact there ([`cube_indices`]), for the
/// caller's portable lanes (`IndexFormat::index_lanes`, the reference the
/// tests hold it to).
#[inline(always)]
pub fn table_indices(
    level: CpuLevel,
    c: &[[i32; 16]; 3],
    format: IndexFormat,
) -> Option<[u16; 16]> {
    #[cfg(target_arch = "x86_64")]
    if level.min(CpuLevel::detect()) >= CpuLevel::Avx512 {
        // SAFETY: AVX-512 was detected.
        return unsafe { x86::table_indices_of_lanes_avx512(c, format) };
    }
    let _ = (level, c, format);
    None
}

/// The separable 5×5×5 estimators' weights as the passes along y and x
/// apply them: the smoothing's centre and two symmetric taps, the
/// derivative's two antisymmetric ones (taps 3 and 4), and the right shift
/// (rounding half away from zero) to the output register.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SeparableWeights {
    pub smoothing: [i32; 3],
    pub derivative: [i32; 2],
    pub shift: u32,
}

/// Whether [`separable_chunks`] runs at `level` (AVX-512; elsewhere the
/// caller takes its portable route).
#[inline(always)]
pub fn separable_chunks_run(level: CpuLevel) -> bool {
    cfg!(target_arch = "x86_64") && level.min(CpuLevel::detect()) >= CpuLevel::Avx512
}

/// The 5×5×5 separable gradients' passes along y and x for a scanline's
/// `chunks` of 16 voxels (chunk j: voxels 16j .. 16j + 16, in increasing
/// order), from the z sums of its five bordered rows: `sz[i]` and `dz[i]`
/// are bordered row y + i's smoothed and differentiated sums over z, at
/// least 16·(j + 2) columns for every chunk j. Each chunk's gradients,
/// rounded, go to `out(j, [gx, gy, gz] lanes, index)`; with a table
/// `format`, `index` is their indices in it, computed in the same
/// registers ([`table_indices`]; the cube map wherever its quotients are
/// exact, elsewhere none, for the caller's own). In AVX-512 registers: a
/// chunk's two blocks of row sums (the second kept for a next chunk that
/// follows on) and the taps along x by lane alignments, so no vector is
/// read back across stores just made. The same integers as
/// `wide_window::FilteredPlanes::spans` (the portable route, which the
/// tests hold it to): sums of products, exact, in any order. Returns
/// false, having done nothing, where [`separable_chunks_run`] is false.
#[inline]
pub fn separable_chunks(
    level: CpuLevel,
    sz: [&[i32]; 5],
    dz: [&[i32]; 5],
    chunks: &[u32],
    weights: SeparableWeights,
    format: Option<IndexFormat>,
    out: impl FnMut(usize, &[[i32; 16]; 3], Option<&[u16; 16]>),
) -> bool {
    if !separable_chunks_run(level) {
        return false;
    }
    let Some(&last) = chunks.last() else {
        return true;
    };
    let columns = 16 * (last as usize + 2);
    assert!(
        sz.iter().chain(&dz).all(|row| row.len() >= columns),
        "z sums shorter than the chunks' two blocks"
    );
    debug_assert!(chunks.windows(2).all(|w| w[0] < w[1]), "chunks in order");
    #[cfg(target_arch = "x86_64")]
    // SAFETY: AVX-512 was detected; every row holds the columns read.
    unsafe {
        x86::separable_chunks_avx512(sz, dz, chunks, weights, format, out)
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (sz, dz, weights, format, out);
    true
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::opaque_mask_scalar;
    use crate::table_index::{IndexFormat, TableIndex};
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

    /// [`super::keep_candidates`] on AVX-512: per 16 voxels with any
    /// candidate, masked loads of greys and shade indices (nothing read
    /// past the row), their base opacities looked up in the 256-entry
    /// 16-bit table held in eight registers (four two-register
    /// permutations, 64 entries each, and two selects by the grey's top
    /// bits: a gather's cost, without its latency), and two compressing
    /// stores of the kept voxels, packed.
    #[target_feature(enable = "avx512f,avx512bw,avx512cd,avx512dq,avx512vl")]
    pub unsafe fn keep_candidates_avx512(
        row: &[u8],
        masks: &[u64],
        base: &[u16; 256],
        normals: &[u16],
        out: &mut [u64],
        kept: &mut [u64],
    ) -> usize {
        let nx = row.len();
        let zero = _mm512_setzero_si512();
        let iota = _mm512_set_epi32(15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 4, 3, 2, 1, 0);
        // Lanes of (low, high) 32-bit halves interleaved: voxels 0..8, 8..16.
        let first = _mm512_set_epi32(23, 7, 22, 6, 21, 5, 20, 4, 19, 3, 18, 2, 17, 1, 16, 0);
        let second = _mm512_set_epi32(31, 15, 30, 14, 29, 13, 28, 12, 27, 11, 26, 10, 25, 9, 24, 8);
        // SAFETY: the table holds 256 u16s, eight registers of 32.
        let table: [__m512i; 8] = std::array::from_fn(|i| unsafe {
            _mm512_loadu_si512(base.as_ptr().add(32 * i) as *const _)
        });
        let (bit6, bit7) = (_mm512_set1_epi16(64), _mm512_set1_epi16(128));
        let mut n = 0usize;
        for (w, (&word, kept)) in masks.iter().zip(kept.iter_mut()).enumerate() {
            let mut keep_word = 0u64;
            // The word's chunks of 16 with a candidate, walked by their bits
            // (no branch a chunk on whether it has any).
            let mut chunks = super::chunk_bits(word);
            while chunks != 0 {
                let j = chunks.trailing_zeros() as usize;
                chunks &= chunks - 1;
                let x0 = w * 64 + 16 * j;
                if x0 >= nx {
                    break;
                }
                let len = (nx - x0).min(16);
                let inside: __mmask16 = if len == 16 { 0xFFFF } else { (1u16 << len) - 1 };
                // Only candidates within the row.
                let m = (word >> (16 * j)) as u16 & inside;
                // SAFETY: the masked loads read only the row's `len`
                // voxels from x0 (and `normals` holds at least nx).
                let (bytes, shades) = unsafe {
                    (
                        _mm_maskz_loadu_epi8(inside, row.as_ptr().add(x0) as *const i8),
                        _mm512_cvtepu16_epi32(_mm256_maskz_loadu_epi16(
                            inside,
                            normals.as_ptr().add(x0) as *const i16,
                        )),
                    )
                };
                let greys = _mm512_cvtepu8_epi32(bytes);
                // Each grey's entry: of 0..64, 64..128, 128..192, 192..256
                // by its low six bits, then chosen by bits 6 and 7.
                let index = _mm512_zextsi256_si512(_mm256_cvtepu8_epi16(bytes));
                let quarter =
                    |q: usize| _mm512_permutex2var_epi16(table[2 * q], index, table[2 * q + 1]);
                let (high6, high7) = (
                    _mm512_test_epi16_mask(index, bit6),
                    _mm512_test_epi16_mask(index, bit7),
                );
                let low = _mm512_mask_blend_epi16(high6, quarter(0), quarter(1));
                let high = _mm512_mask_blend_epi16(high6, quarter(2), quarter(3));
                let entry = _mm512_mask_blend_epi16(high7, low, high);
                let b =
                    _mm512_maskz_mov_epi32(m, _mm512_cvtepu16_epi32(_mm512_castsi512_si256(entry)));
                // No branch on the looked-up opacities (a `keep == 0` test
                // had waited on each gather, a fifth of the kernel's time
                // on the CT head). Nothing kept stores nothing.
                let keep = _mm512_mask_cmpneq_epi32_mask(m, b, zero);
                let a = _mm512_add_epi32(_mm512_set1_epi32(x0 as i32), iota);
                let low = _mm512_or_si512(a, _mm512_slli_epi32::<16>(b));
                let high = _mm512_or_si512(shades, _mm512_slli_epi32::<16>(greys));
                let (v0, v1) = (
                    _mm512_permutex2var_epi32(low, first, high),
                    _mm512_permutex2var_epi32(low, second, high),
                );
                let (k0, k1) = (keep as u8, (keep >> 8) as u8);
                // SAFETY: each store writes popcount(k) voxels at out[n..];
                // n never exceeds the candidates so far, at most nx ≤ out.len().
                unsafe {
                    _mm512_mask_compressstoreu_epi64(out.as_mut_ptr().add(n) as *mut _, k0, v0);
                    n += k0.count_ones() as usize;
                    _mm512_mask_compressstoreu_epi64(out.as_mut_ptr().add(n) as *mut _, k1, v1);
                    n += k1.count_ones() as usize;
                }
                keep_word |= (keep as u64) << (16 * j);
            }
            *kept = keep_word;
        }
        n
    }

    /// [`super::separable_chunks`] on AVX-512. The caller has checked that
    /// every row holds 16·(j + 2) columns for each chunk j.
    #[target_feature(enable = "avx512f,avx512bw,avx512cd,avx512dq,avx512vl")]
    pub unsafe fn separable_chunks_avx512(
        sz: [&[i32]; 5],
        dz: [&[i32]; 5],
        chunks: &[u32],
        weights: super::SeparableWeights,
        format: Option<IndexFormat>,
        mut out: impl FnMut(usize, &[[i32; 16]; 3], Option<&[u16; 16]>),
    ) {
        let [s0, s1, s2] = weights.smoothing.map(|w| _mm512_set1_epi32(w));
        let [d3, d4] = weights.derivative.map(|w| _mm512_set1_epi32(w));
        let half = _mm512_set1_epi32((1i32 << weights.shift) >> 1);
        let count = _mm_cvtsi32_si128(weights.shift as i32);
        let zero = _mm512_setzero_si512();
        // s2·v2 + s1·(v1 + v3) + s0·(v0 + v4), and d3·(v3 − v1) + d4·(v4 − v0).
        macro_rules! smooth {
            ($v:expr) => {{
                let v = $v;
                _mm512_add_epi32(
                    _mm512_mullo_epi32(s2, v[2]),
                    _mm512_add_epi32(
                        _mm512_mullo_epi32(s1, _mm512_add_epi32(v[1], v[3])),
                        _mm512_mullo_epi32(s0, _mm512_add_epi32(v[0], v[4])),
                    ),
                )
            }};
        }
        macro_rules! derive {
            ($v:expr) => {{
                let v = $v;
                _mm512_add_epi32(
                    _mm512_mullo_epi32(d3, _mm512_sub_epi32(v[3], v[1])),
                    _mm512_mullo_epi32(d4, _mm512_sub_epi32(v[4], v[0])),
                )
            }};
        }
        // Block b's row sums SySz, DySz, SyDz (bordered columns 16b ..).
        macro_rules! row_sums {
            ($b:expr) => {{
                let at = 16 * $b;
                // SAFETY: the caller checked every row holds 16·(j + 2)
                // columns, and b ≤ j + 1.
                let t =
                    sz.map(|row| unsafe { _mm512_loadu_si512(row.as_ptr().add(at) as *const _) });
                let u =
                    dz.map(|row| unsafe { _mm512_loadu_si512(row.as_ptr().add(at) as *const _) });
                [smooth!(t), derive!(t), smooth!(u)]
            }};
        }
        // The five taps along x of voxels 16j ..: columns 16j + k .. of
        // the two blocks, k = 0..=4.
        macro_rules! taps {
            ($lo:expr, $hi:expr) => {{
                let (lo, hi) = ($lo, $hi);
                [
                    lo,
                    _mm512_alignr_epi32::<1>(hi, lo),
                    _mm512_alignr_epi32::<2>(hi, lo),
                    _mm512_alignr_epi32::<3>(hi, lo),
                    _mm512_alignr_epi32::<4>(hi, lo),
                ]
            }};
        }
        // Half away from zero: the magnitude rounded, the sign kept.
        macro_rules! round {
            ($v:expr) => {{
                let v = $v;
                let m = _mm512_sra_epi32(_mm512_add_epi32(_mm512_abs_epi32(v), half), count);
                _mm512_mask_sub_epi32(m, _mm512_cmplt_epi32_mask(v, zero), zero, m)
            }};
        }
        let mut carried: Option<(usize, [__m512i; 3])> = None;
        for &j in chunks {
            let j = j as usize;
            let lo = match carried {
                Some((b, sums)) if b == j => sums,
                _ => row_sums!(j),
            };
            let hi = row_sums!(j + 1);
            carried = Some((j + 1, hi));
            let gx = derive!(taps!(lo[0], hi[0]));
            let gy = smooth!(taps!(lo[1], hi[1]));
            let gz = smooth!(taps!(lo[2], hi[2]));
            let (gx, gy, gz) = (round!(gx), round!(gy), round!(gz));
            let mut g = [[0i32; 16]; 3];
            for (lanes, v) in g.iter_mut().zip([gx, gy, gz]) {
                // SAFETY: each lane array holds 16 i32s.
                unsafe { _mm512_storeu_si512(lanes.as_mut_ptr() as *mut _, v) };
            }
            let index = format.and_then(|f| table_indices_avx512(gx, gy, gz, f));
            out(j, &g, index.as_ref());
        }
    }

    /// [`super::table_indices`] on AVX-512, from the components' lanes.
    #[target_feature(enable = "avx512f,avx512bw,avx512cd,avx512dq,avx512vl")]
    pub unsafe fn table_indices_of_lanes_avx512(
        c: &[[i32; 16]; 3],
        format: IndexFormat,
    ) -> Option<[u16; 16]> {
        // SAFETY: each lane array holds 16 i32s.
        let [x, y, z] = c.map(|lanes| unsafe { _mm512_loadu_si512(lanes.as_ptr() as *const _) });
        table_indices_avx512(x, y, z, format)
    }

    /// `format`'s indices of the gradients in one AVX-512 register of each
    /// component: `IndexFormat::index_lanes`' arithmetic (the
    /// block-float shift from a lane-wise leading-zero count), or the cube
    /// map's ([`cube_indices_avx512`], none where it is not exact).
    #[target_feature(enable = "avx512f,avx512bw,avx512cd,avx512dq,avx512vl")]
    fn table_indices_avx512(
        x: __m512i,
        y: __m512i,
        z: __m512i,
        format: IndexFormat,
    ) -> Option<[u16; 16]> {
        let index = match format.index {
            TableIndex::CubeMap => {
                let k = format.cube_bits();
                return if (1..=22).contains(&k) {
                    cube_indices_avx512(x, y, z, k)
                } else {
                    None
                };
            }
            TableIndex::MostSignificantBits => _mm512_setzero_si512(),
            TableIndex::BlockFloatingPoint => {
                // W − 1 − bit length of the or of the magnitudes (v ^ v >> 31), at least 0.
                let magnitude = |v: __m512i| _mm512_xor_si512(v, _mm512_srai_epi32::<31>(v));
                let combined =
                    _mm512_or_si512(magnitude(x), _mm512_or_si512(magnitude(y), magnitude(z)));
                let length = _mm512_sub_epi32(_mm512_set1_epi32(32), _mm512_lzcnt_epi32(combined));
                let top = _mm512_set1_epi32(format.register_bits as i32 - 1);
                _mm512_max_epi32(_mm512_sub_epi32(top, length), _mm512_setzero_si512())
            }
        };
        let shift = index;
        let b = format.bits;
        let drop = _mm_cvtsi32_si128((format.register_bits - b) as i32);
        let mask = _mm512_set1_epi32((1i32 << b) - 1);
        let code = |v: __m512i| {
            _mm512_and_si512(_mm512_sra_epi32(_mm512_sllv_epi32(v, shift), drop), mask)
        };
        let index = _mm512_or_si512(
            _mm512_or_si512(
                _mm512_sll_epi32(code(x), _mm_cvtsi32_si128(2 * b as i32)),
                _mm512_sll_epi32(code(y), _mm_cvtsi32_si128(b as i32)),
            ),
            code(z),
        );
        let mut out = [0u16; 16];
        // SAFETY: `out` holds 32 bytes.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr() as *mut _, _mm512_cvtepi32_epi16(index)) };
        Some(out)
    }

    /// [`super::cube_indices`]' arithmetic on one AVX-512 register of each
    /// component (k in 1..=22): none where a magnitude reaches 2^(23 − k).
    #[target_feature(enable = "avx512f,avx512bw,avx512cd,avx512dq,avx512vl")]
    fn cube_indices_avx512(x: __m512i, y: __m512i, z: __m512i, k: u32) -> Option<[u16; 16]> {
        let (ax, ay, az) = (
            _mm512_abs_epi32(x),
            _mm512_abs_epi32(y),
            _mm512_abs_epi32(z),
        );
        let large = _mm512_set1_epi32(!((1i32 << (23 - k)) - 1));
        if _mm512_test_epi32_mask(_mm512_or_si512(ax, _mm512_or_si512(ay, az)), large) != 0 {
            return None;
        }
        let shift_k = _mm_cvtsi32_si128(k as i32);
        let shift_2k = _mm_cvtsi32_si128(2 * k as i32);
        let top = _mm512_set1_epi32((1 << k) - 1);
        let (zero, one) = (_mm512_setzero_si512(), _mm512_set1_epi32(1));
        // The largest component's axis, ties to the lower one.
        let on_x = !(_mm512_cmpgt_epi32_mask(ay, ax) | _mm512_cmpgt_epi32_mask(az, ax));
        let on_y = !on_x & !_mm512_cmpgt_epi32_mask(az, ay);
        let pick = |a: __m512i, b: __m512i, c: __m512i| {
            _mm512_mask_blend_epi32(on_x, _mm512_mask_blend_epi32(on_y, c, b), a)
        };
        let m = pick(ax, ay, az);
        let negative = _mm512_srli_epi32::<31>(pick(x, y, z));
        let face = _mm512_add_epi32(
            pick(zero, _mm512_set1_epi32(2), _mm512_set1_epi32(4)),
            negative,
        );
        let den = _mm512_cvtepi32_ps(_mm512_max_epi32(_mm512_add_epi32(m, m), one));
        let code = |v: __m512i| {
            let num = _mm512_cvtepi32_ps(_mm512_sll_epi32(_mm512_add_epi32(v, m), shift_k));
            _mm512_min_epi32(_mm512_cvttps_epi32(_mm512_div_ps(num, den)), top)
        };
        let (first, second) = (code(pick(y, z, x)), code(pick(z, x, y)));
        let index = _mm512_or_si512(
            _mm512_or_si512(
                _mm512_sll_epi32(face, shift_2k),
                _mm512_sll_epi32(first, shift_k),
            ),
            second,
        );
        let index = _mm512_maskz_mov_epi32(_mm512_cmpneq_epi32_mask(m, zero), index);
        let mut out = [0u16; 16];
        // SAFETY: `out` holds 32 bytes.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr() as *mut _, _mm512_cvtepi32_epi16(index)) };
        Some(out)
    }

    /// [`super::cube_indices`] on AVX2: eight gradients a register, the
    /// face by blends, each ratio a truncated f32 quotient (exact for the
    /// magnitudes the caller admits), packed to u16.
    #[target_feature(enable = "avx2")]
    pub unsafe fn cube_indices_avx2(c: &[[i32; 16]; 3], k: u32) -> [u16; 16] {
        let shift_k = _mm_cvtsi32_si128(k as i32);
        let shift_2k = _mm_cvtsi32_si128(2 * k as i32);
        let top = _mm256_set1_epi32((1 << k) - 1);
        let (zero, one) = (_mm256_setzero_si256(), _mm256_set1_epi32(1));
        let mut halves = [_mm256_setzero_si256(); 2];
        for (h, half) in halves.iter_mut().enumerate() {
            // SAFETY: each lane array holds 16 i32s; 8h..8h+8 are in it.
            let [x, y, z] =
                c.map(|lanes| unsafe { _mm256_loadu_si256(lanes.as_ptr().add(8 * h) as *const _) });
            let (ax, ay, az) = (
                _mm256_abs_epi32(x),
                _mm256_abs_epi32(y),
                _mm256_abs_epi32(z),
            );
            // The largest component's axis, ties to the lower one.
            let on_x = _mm256_andnot_si256(
                _mm256_or_si256(_mm256_cmpgt_epi32(ay, ax), _mm256_cmpgt_epi32(az, ax)),
                _mm256_set1_epi32(-1),
            );
            let on_y = _mm256_andnot_si256(
                on_x,
                _mm256_andnot_si256(_mm256_cmpgt_epi32(az, ay), _mm256_set1_epi32(-1)),
            );
            let pick = |a: __m256i, b: __m256i, c: __m256i| {
                _mm256_blendv_epi8(_mm256_blendv_epi8(c, b, on_y), a, on_x)
            };
            let m = pick(ax, ay, az);
            let negative = _mm256_srli_epi32::<31>(pick(x, y, z));
            let face = _mm256_add_epi32(
                pick(zero, _mm256_set1_epi32(2), _mm256_set1_epi32(4)),
                negative,
            );
            let den = _mm256_cvtepi32_ps(_mm256_max_epi32(_mm256_add_epi32(m, m), one));
            let code = |v: __m256i| {
                let num = _mm256_cvtepi32_ps(_mm256_sll_epi32(_mm256_add_epi32(v, m), shift_k));
                _mm256_min_epi32(_mm256_cvttps_epi32(_mm256_div_ps(num, den)), top)
            };
            let (first, second) = (code(pick(y, z, x)), code(pick(z, x, y)));
            let index = _mm256_or_si256(
                _mm256_or_si256(
                    _mm256_sll_epi32(face, shift_2k),
                    _mm256_sll_epi32(first, shift_k),
                ),
                second,
            );
            *half = _mm256_andnot_si256(_mm256_cmpeq_epi32(m, zero), index);
        }
        // Sixteen u16s in order: the packing interleaves 128-bit lanes.
        let packed = _mm256_permute4x64_epi64::<0xD8>(_mm256_packus_epi32(halves[0], halves[1]));
        let mut out = [0u16; 16];
        // SAFETY: `out` holds 32 bytes.
        unsafe { _mm256_storeu_si256(out.as_mut_ptr() as *mut _, packed) };
        out
    }

    /// Fewer candidates than this in a byte of the mask are kept one at a
    /// time: the vector path's gather and two stores cost more.
    const SPARSE_BYTE: u32 = 3;

    /// For each of 16 four-bit masks, the `vpermd` indices that move the
    /// masked 64-bit lanes of a 256-bit vector to its front, in order.
    const COMPRESS_PAIRS: [[i32; 8]; 16] = {
        let mut table = [[0i32; 8]; 16];
        let mut m = 0;
        while m < 16 {
            let (mut lane, mut to) = (0i32, 0usize);
            while lane < 4 {
                if m >> lane & 1 == 1 {
                    table[m][2 * to] = 2 * lane;
                    table[m][2 * to + 1] = 2 * lane + 1;
                    to += 1;
                }
                lane += 1;
            }
            m += 1;
        }
        table
    };

    /// [`super::keep_candidates`] on AVX2: per 8 voxels with any candidate
    /// (a byte of the mask), their greys and shade indices loaded and
    /// widened, a masked gather of base opacities, and each half's kept
    /// voxels, packed, moved to the front by a `vpermd` from a table of
    /// sixteen and stored whole (the lanes past the kept ones are scratch
    /// the next store overwrites). A row's last voxels short of 8, and a
    /// byte with fewer than [`SPARSE_BYTE`] candidates, go one at a time,
    /// as the reference.
    #[target_feature(enable = "avx2")]
    pub unsafe fn keep_candidates_avx2(
        row: &[u8],
        masks: &[u64],
        base: &[u32; 256],
        normals: &[u16],
        out: &mut [u64],
        kept: &mut [u64],
    ) -> usize {
        let nx = row.len();
        let zero = _mm256_setzero_si256();
        let iota = _mm256_set_epi32(7, 6, 5, 4, 3, 2, 1, 0);
        let lane_bits = _mm256_set_epi32(128, 64, 32, 16, 8, 4, 2, 1);
        let mut n = 0usize;
        for (w, (&word, kept)) in masks.iter().zip(kept.iter_mut()).enumerate() {
            let mut keep_word = 0u64;
            for j in 0..8 {
                let x0 = w * 64 + 8 * j;
                if x0 >= nx {
                    break;
                }
                let m = (word >> (8 * j)) as u8;
                if m == 0 {
                    continue;
                }
                if x0 + 8 > nx || m.count_ones() < SPARSE_BYTE {
                    // The row's last few voxels, or a byte of only one or
                    // two candidates (a CT's bone edge), one at a time.
                    let keep = super::keep_bits(row, x0, m as u64, base, normals, out, &mut n);
                    keep_word |= keep << (8 * j);
                    continue;
                }
                // SAFETY: x0 + 8 ≤ nx: the loads read the row's 8 voxels
                // from x0 and `normals`' 8 indices (it holds at least nx).
                let (greys, shades) = unsafe {
                    (
                        _mm256_cvtepu8_epi32(_mm_loadl_epi64(row.as_ptr().add(x0) as *const _)),
                        _mm256_cvtepu16_epi32(
                            _mm_loadu_si128(normals.as_ptr().add(x0) as *const _),
                        ),
                    )
                };
                let wanted = _mm256_cmpeq_epi32(
                    _mm256_and_si256(_mm256_set1_epi32(m as i32), lane_bits),
                    lane_bits,
                );
                // SAFETY: greys are 0..=255, each an index into `base`.
                let b = unsafe {
                    _mm256_mask_i32gather_epi32::<4>(
                        zero,
                        base.as_ptr() as *const i32,
                        greys,
                        wanted,
                    )
                };
                let taken = _mm256_andnot_si256(_mm256_cmpeq_epi32(b, zero), wanted);
                let keep = _mm256_movemask_ps(_mm256_castsi256_ps(taken)) as u8;
                if keep == 0 {
                    continue;
                }
                let a = _mm256_add_epi32(_mm256_set1_epi32(x0 as i32), iota);
                let low = _mm256_or_si256(a, _mm256_slli_epi32::<16>(b));
                let high = _mm256_or_si256(shades, _mm256_slli_epi32::<16>(greys));
                // Voxels 0, 1 | 4, 5 and 2, 3 | 6, 7 as (low, high) pairs,
                // then voxels 0..4 and 4..8.
                let (p, q) = (
                    _mm256_unpacklo_epi32(low, high),
                    _mm256_unpackhi_epi32(low, high),
                );
                let halves = [
                    _mm256_permute2x128_si256::<0x20>(p, q),
                    _mm256_permute2x128_si256::<0x31>(p, q),
                ];
                for (h, v) in halves.into_iter().enumerate() {
                    let k = (keep >> (4 * h)) & 0xF;
                    // SAFETY: the table entry is 8 i32s.
                    let order = unsafe {
                        _mm256_loadu_si256(COMPRESS_PAIRS[k as usize].as_ptr() as *const _)
                    };
                    // SAFETY: out[n..n + 4] lies within `out`: n counts the
                    // voxels kept before x0 + 4h, at most x0 + 4h, and
                    // x0 + 8 ≤ nx ≤ out.len().
                    unsafe {
                        _mm256_storeu_si256(
                            out.as_mut_ptr().add(n) as *mut _,
                            _mm256_permutevar8x32_epi32(v, order),
                        );
                    }
                    n += k.count_ones() as usize;
                }
                keep_word |= (keep as u64) << (8 * j);
            }
            *kept = keep_word;
        }
        n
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

/// The portable lanes of the table index, the reference every vector
/// level is held to, beside the kernels that replace them.
impl IndexFormat {
    /// The indices of 16 gradients given as their three components' lanes,
    /// each as [`IndexFormat::index_of`] gives it: in vector lanes when
    /// inlined into a vector level's build (`level`, at most what the CPU
    /// runs; the cube map by [`cube_indices`] on AVX2 and up).
    #[inline(always)]
    pub fn index_lanes(&self, level: CpuLevel, c: &[[i32; 16]; 3]) -> [u16; 16] {
        if let Some(index) = table_indices(level, c, *self) {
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
    /// [`cube_indices`], held to these lanes by the tests.
    #[inline(always)]
    fn index_cube_lanes(&self, level: CpuLevel, c: &[[i32; 16]; 3]) -> [u16; 16] {
        let k = self.cube_bits();
        if let Some(index) = cube_indices(level, c, k) {
            return index;
        }
        if k > 22 || magnitude_bits(c) >= 1 << (23 - k) {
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
    fn every_level_keeps_the_candidates_the_reference_keeps() {
        let mut rng = SplitMix64(11);
        // Every grey its own opacity (or none), so each table entry is checked.
        let narrow: [u16; 256] = std::array::from_fn(|g| match g % 5 {
            0 => 0,
            _ => (rng.next_u64() % 4097) as u16,
        });
        let opacities = BaseOpacities::new(&narrow);
        let base = opacities.wide;
        for len in [1usize, 15, 16, 17, 47, 63, 64, 65, 100, 128, 200, 257] {
            for density in [1u64, 2, 8] {
                let row: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
                let normals: Vec<u16> = (0..len).map(|_| rng.next_u64() as u16).collect();
                let mut masks = vec![0u64; mask_words(len)];
                for x in 0..len {
                    if rng.next_u64().is_multiple_of(density) {
                        masks[x / 64] |= 1 << (x % 64);
                    }
                }
                // Stray bits past the row's end are ignored at every level.
                if len % 64 != 0 && density == 2 {
                    *masks.last_mut().unwrap() |= u64::MAX << (len % 64);
                }
                let (mut want, mut want_kept) = (vec![7u64; len], vec![3u64; masks.len()]);
                let n = keep_candidates_scalar(
                    &row,
                    &masks,
                    &base,
                    &normals,
                    &mut want,
                    &mut want_kept,
                );
                // The reference, independently: each candidate in the row
                // with a base opacity.
                let expect: Vec<u64> = (0..len)
                    .filter(|&x| masks[x / 64] >> (x % 64) & 1 == 1 && base[row[x] as usize] > 0)
                    .map(|x| pack_voxel(x as u16, base[row[x] as usize] as u16, normals[x], row[x]))
                    .collect();
                assert_eq!(&want[..n], &expect[..], "{len} voxels");
                for level in CpuLevel::available() {
                    let (mut got, mut got_kept) = (vec![9u64; len], vec![5u64; masks.len()]);
                    let m = keep_candidates(
                        level,
                        &row,
                        &masks,
                        &opacities,
                        &normals,
                        &mut got,
                        &mut got_kept,
                    );
                    assert_eq!(m, n, "{level:?}, {len} voxels");
                    assert_eq!(&got[..m], &want[..n], "{level:?}, {len} voxels");
                    assert_eq!(got_kept, want_kept, "{level:?}, {len} voxels");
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
