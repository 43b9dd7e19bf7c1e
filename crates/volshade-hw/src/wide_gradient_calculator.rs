//! The 5×5×5 gradient calculator, beyond the paper, register by register:
//! the separable estimators (binomial, Farid–Simoncelli, derivative of
//! Gaussian) as a systolic pipeline fed by a plane buffer of four planes.
//!
//! # The plane buffer
//! Delay lines of `4·nx·ny + 4·nx + 1` voxels — four planes and four
//! scanlines, the paper's "approximately two adjacent planes" two planes
//! wider — tapped at `j·nx + k·nx·ny` for j, k in 0..5: 25 voxels a clock,
//! the *entering column* of the window (one x, five rows, five planes).
//!
//! # No 125-register window
//! A separable estimator needs no full window. Each clock:
//!
//! | stage | registers | arithmetic |
//! |---|---|---|
//! | 1 | `Sz[j]`, `Dz[j]` for the five rows j | across the five planes of the entering column: smoothing Σ s(k)·v and derivative Σ d(k)·v, gated by the border unit (the symmetric taps pre-added: `s₂(v₋₂+v₊₂) + s₁(v₋₁+v₊₁) + s₀v₀`) |
//! | 2 | `SzSy`, `DzSy`, `SzDy` | across the five rows: Σ s(j)·Sz[j], Σ s(j)·Dz[j], Σ d(j)·Sz[j] |
//! | shift | five columns of the three | along the scanline: the last five entering columns |
//! | 3 | `G` exact | along x, gated at the scanline's ends: G_x = Σ d(i)·SzSy, G_y = Σ s(i)·SzDy, G_z = Σ s(i)·DzSy |
//! | 4 | `G` 16-bit | rounded half away from zero by the estimator's output shift |
//!
//! The order of summation is z, then y, then x; the library's is x, y, z.
//! Integer addition is exact, so the bits are the same (the tests hold
//! every output equal to the library's gradient field). The centre is the
//! column two places down the shift register; its position and the
//! entering column's come from stream counters, as in the 3×3×3 model's
//! border unit, so the zero border costs no clocks.
//!
//! Widths (`WideWidths`): each register holds 255 times the sum of the
//! magnitudes of the weights that reach it, plus a sign for differences.

use crate::gradient_calculator::StreamPosition;
use crate::HwError;
use volshade_core::{GradientEstimator, GradientField, Volume};

/// Delay lines feeding the 25 taps of the entering column.
#[derive(Clone, Debug)]
pub struct WidePlaneBuffer {
    history: Vec<u8>,
    newest: usize,
    /// Tap delays `[j][k]`: j scanlines and k planes back.
    delays: [[usize; 5]; 5],
}

impl WidePlaneBuffer {
    pub fn new(nx: usize, ny: usize) -> Self {
        let plane = nx * ny;
        WidePlaneBuffer {
            history: vec![0; 4 * plane + 4 * nx + 1],
            newest: 0,
            delays: std::array::from_fn(|j| std::array::from_fn(|k| j * nx + k * plane)),
        }
    }

    /// Voxels of storage: four planes, four scanlines and one.
    pub fn storage_voxels(&self) -> usize {
        self.history.len()
    }

    /// Clock in one voxel; returns the 25 taps `[j][k]`.
    #[inline(always)]
    pub fn clock(&mut self, voxel: u8) -> [[u8; 5]; 5] {
        let len = self.history.len();
        self.newest = (self.newest + 1) % len;
        self.history[self.newest] = voxel;
        std::array::from_fn(|j| {
            std::array::from_fn(|k| self.history[(self.newest + len - self.delays[j][k]) % len])
        })
    }
}

/// The three partial sums of one column (stage 2's registers).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ColumnSums {
    pub sz_sy: i32,
    pub dz_sy: i32,
    pub sz_dy: i32,
    /// The column's stream position (its x decides the gating at stage 3).
    pub valid: bool,
}

/// Register widths in bits of a separable 5×5×5 estimator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WideWidths {
    pub sz: u32,
    pub dz: u32,
    pub sz_sy: u32,
    pub dz_sy: u32,
    pub sz_dy: u32,
    pub exact: u32,
    pub output: u32,
}

fn unsigned_bits(max: i64) -> u32 {
    64 - (max as u64).leading_zeros()
}

impl WideWidths {
    pub fn of(estimator: GradientEstimator) -> Option<Self> {
        let (d, s) = estimator.taps()?;
        let s_sum: i64 = s.iter().map(|&v| v as i64).sum();
        let d_half: i64 = (d[3] + d[4]) as i64;
        Some(WideWidths {
            sz: unsigned_bits(255 * s_sum),
            dz: 1 + unsigned_bits(255 * d_half),
            sz_sy: unsigned_bits(255 * s_sum * s_sum),
            dz_sy: 1 + unsigned_bits(255 * d_half * s_sum),
            sz_dy: 1 + unsigned_bits(255 * d_half * s_sum),
            exact: estimator.exact_bits(),
            output: estimator.component_bits(),
        })
    }
}

/// The 5×5×5 calculator: plane buffer, border unit, four stages.
#[derive(Clone, Debug)]
pub struct WideGradientCalculator {
    dims: [usize; 3],
    derivative: [i32; 5],
    smoothing: [i32; 5],
    shift: u32,
    pub plane_buffer: WidePlaneBuffer,
    /// Stream position of the column entering stage 1.
    pub entering: StreamPosition,
    /// Stage 1: `Sz[j]`, `Dz[j]`, and the column's position.
    pub stage1: ([i32; 5], [i32; 5], StreamPosition),
    /// Stage 2: the column's three sums and its position.
    pub stage2: (ColumnSums, StreamPosition),
    /// The shift register along x: index 0 the newest column.
    pub columns: [(ColumnSums, StreamPosition); 5],
    /// Stage 3: the exact gradient of the centre and its position.
    pub stage3: ([i32; 3], StreamPosition, bool),
    /// Stage 4: the output register.
    pub stage4: ([i16; 3], StreamPosition, bool),
}

impl WideGradientCalculator {
    /// Clocks from a voxel entering the buffer to its column entering stage 1.
    pub fn tap_delay(dims: [usize; 3]) -> usize {
        2 * dims[0] + 2 * dims[0] * dims[1]
    }

    /// Clocks from voxel 0 entering to its gradient leaving stage 4: the
    /// tap delay, two more columns (x + 2 enters before x is the centre),
    /// and the stages (1, 2, shift, 3, 4).
    pub fn latency(dims: [usize; 3]) -> u64 {
        (Self::tap_delay(dims) + 2 + 4) as u64
    }

    pub fn new(dims: [usize; 3], estimator: GradientEstimator) -> Result<Self, HwError> {
        let (derivative, smoothing) = estimator
            .taps()
            .ok_or(HwError::UnsupportedEstimator(estimator))?;
        let before = StreamPosition::starting_at(i64::MIN / 2);
        Ok(WideGradientCalculator {
            dims,
            derivative,
            smoothing,
            shift: estimator.output_shift(),
            plane_buffer: WidePlaneBuffer::new(dims[0], dims[1]),
            // After clock edge t the entering column is stream position
            // t − (2·nx + 2·nx·ny): the taps' centre row and plane.
            entering: StreamPosition::starting_at(-(Self::tap_delay(dims) as i64) - 1),
            stage1: ([0; 5], [0; 5], before),
            stage2: (ColumnSums::default(), before),
            columns: [(ColumnSums::default(), before); 5],
            stage3: ([0; 3], before, false),
            stage4: ([0; 3], before, false),
        })
    }

    fn inside(&self, p: &StreamPosition) -> bool {
        p.index >= 0 && (p.index as usize) < self.dims.iter().product()
    }

    /// One clock edge: every register takes its next value from the
    /// previous stage's current one. Returns the stream index and gradient
    /// leaving stage 4, if a voxel of the volume leaves.
    pub fn clock(&mut self, voxel_in: u8) -> Option<(u64, [i16; 3])> {
        let [nx, ny, nz] = self.dims;
        let (d, s) = (self.derivative, self.smoothing);
        // Stage 4 from stage 3: the output register.
        let (g, p, valid) = self.stage3;
        let shift = self.shift;
        let round = |v: i32| -> i16 {
            if shift == 0 {
                return v as i16;
            }
            let m = (v.abs() + (1 << (shift - 1))) >> shift;
            (if v < 0 { -m } else { m }) as i16
        };
        self.stage4 = (g.map(round), p, valid);
        // Stage 3 from the shift register: the centre is column 2; column
        // i holds x_centre + 2 − i, gated at the scanline's ends.
        let (_, centre) = self.columns[2];
        let mut g = [0i32; 3];
        for (i, (c, _)) in self.columns.iter().enumerate() {
            let dx = 2 - i as i64;
            let x = centre.x as i64 + dx;
            if c.valid && (0..nx as i64).contains(&x) {
                let t = (dx + 2) as usize;
                g[0] += d[t] * c.sz_sy;
                g[1] += s[t] * c.sz_dy;
                g[2] += s[t] * c.dz_sy;
            }
        }
        self.stage3 = (g, centre, self.inside(&centre));
        // The shift register takes stage 2's column.
        self.columns.rotate_right(1);
        self.columns[0] = self.stage2;
        // Stage 2 from stage 1: across the five rows.
        let (sz, dz, p1) = self.stage1;
        let mut sums = ColumnSums {
            valid: true,
            ..ColumnSums::default()
        };
        for j in 0..5 {
            sums.sz_sy += s[j] * sz[j];
            sums.dz_sy += s[j] * dz[j];
            sums.sz_dy += d[j] * sz[j];
        }
        self.stage2 = (sums, p1);
        // Stage 1 from the taps: across the five planes, gated by the
        // border unit (row and plane of each tap inside the volume).
        let taps = self.plane_buffer.clock(voxel_in);
        self.entering.advance(self.dims);
        let e = self.entering;
        let (mut sz, mut dz) = ([0i32; 5], [0i32; 5]);
        if e.index >= 0 {
            for (j, row) in taps.iter().enumerate() {
                // Tap j is 2 − j rows from the entering column (row index t = 4 − j ↔ dy = t − 2).
                let dy = 2 - j as i64;
                let y = e.y as i64 + dy;
                if !(0..ny as i64).contains(&y) {
                    continue;
                }
                let t_y = (dy + 2) as usize;
                for (k, &v) in row.iter().enumerate() {
                    let dz_off = 2 - k as i64;
                    let z = e.z as i64 + dz_off;
                    if (0..nz as i64).contains(&z) {
                        let t_z = (dz_off + 2) as usize;
                        sz[t_y] += s[t_z] * v as i32;
                        dz[t_y] += d[t_z] * v as i32;
                    }
                }
            }
        }
        self.stage1 = (sz, dz, e);
        let (g, p, valid) = self.stage4;
        valid.then_some((p.index as u64, g))
    }
}

/// What a run of the 5×5×5 model measured, and how it compared.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WideVerification {
    pub voxels: u64,
    /// Clock edges until the last gradient left.
    pub cycles: u64,
    /// The clock edge at which voxel 0's gradient left.
    pub latency_cycles: u64,
    /// Voxels whose gradient differs from the library's, or that never left.
    pub mismatches: u64,
    pub first_mismatch: Option<u64>,
}

/// Stream `volume` through the 5×5×5 model and compare every gradient with
/// the library's gradient field (`volshade-core`'s wide window).
pub fn verify_wide(
    volume: &Volume,
    estimator: GradientEstimator,
    threads: usize,
) -> Result<WideVerification, HwError> {
    let dims = volume.dims();
    let mut model = WideGradientCalculator::new(dims, estimator)?;
    let field = GradientField::compute(volume, estimator, threads);
    let [nx, ny, _] = dims;
    let voxels = volume.voxel_count() as u64;
    let total = voxels + WideGradientCalculator::latency(dims);
    let mut seen = vec![false; volume.voxel_count()];
    let (mut mismatches, mut first_mismatch) = (0u64, None);
    let (mut first, mut last) = (None, 0u64);
    let stream = volume.voxels();
    for t in 0..total {
        let voxel_in = stream.get(t as usize).copied().unwrap_or(0);
        if let Some((i, g)) = model.clock(voxel_in) {
            first.get_or_insert(t);
            last = t;
            let i = i as usize;
            let want = field.at(i % nx, (i / nx) % ny, i / (nx * ny));
            if seen[i] || g.map(|v| v as i32) != want {
                mismatches += 1;
                first_mismatch.get_or_insert(i as u64);
            }
            seen[i] = true;
        }
    }
    let missing = seen.iter().filter(|&&s| !s).count() as u64;
    if missing > 0 && first_mismatch.is_none() {
        first_mismatch = seen.iter().position(|&s| !s).map(|i| i as u64);
    }
    Ok(WideVerification {
        voxels,
        cycles: last + 1,
        latency_cycles: first.unwrap_or(0),
        mismatches: mismatches + missing,
        first_mismatch,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn separable() -> Vec<GradientEstimator> {
        vec![
            GradientEstimator::Binomial5,
            GradientEstimator::Farid5,
            GradientEstimator::Gaussian5 {
                sigma_hundredths: 100,
            },
            GradientEstimator::Gaussian5 {
                sigma_hundredths: 200,
            },
        ]
    }

    #[test]
    fn the_wide_model_equals_the_library_bit_for_bit_on_volumes_of_many_shapes() {
        for volume in crate::test_support::volumes_of_many_shapes() {
            for e in separable() {
                let v = verify_wide(&volume, e, 2).unwrap();
                assert_eq!(
                    v.mismatches,
                    0,
                    "{:?} {e}: first at {:?}",
                    volume.dims(),
                    v.first_mismatch
                );
                // One gradient a clock: no stall after the latency.
                assert_eq!(
                    v.latency_cycles,
                    WideGradientCalculator::latency(volume.dims())
                );
                assert_eq!(v.cycles, v.latency_cycles + v.voxels, "{:?}", volume.dims());
            }
        }
    }

    #[test]
    fn the_plane_buffer_holds_four_planes_and_four_scanlines() {
        let (nx, ny) = (5, 4);
        let mut b = WidePlaneBuffer::new(nx, ny);
        assert_eq!(b.storage_voxels(), 4 * 20 + 4 * 5 + 1);
        for t in 0..300u32 {
            let taps = b.clock(t as u8);
            for j in 0..5 {
                for k in 0..5 {
                    let d = (j * nx + k * nx * ny) as i64;
                    let want = if t as i64 >= d {
                        (t as i64 - d) as u8
                    } else {
                        0
                    };
                    assert_eq!(taps[j][k], want, "t {t} j {j} k {k}");
                }
            }
        }
    }

    #[test]
    fn the_widths_hold_the_extremes_and_other_estimators_are_refused() {
        let w = WideWidths::of(GradientEstimator::Binomial5).unwrap();
        // Sz ≤ 255·16, Dz ≤ ±255·3, SzSy ≤ 255·256, exact ≤ ±255·3·256.
        assert_eq!(
            (w.sz, w.dz, w.sz_sy, w.exact, w.output),
            (12, 11, 16, 19, 16)
        );
        let f = WideWidths::of(GradientEstimator::Farid5).unwrap();
        assert_eq!((f.exact, f.output), (27, 16));
        assert!(WideGradientCalculator::new([3, 3, 3], GradientEstimator::Cubic).is_err());
        assert!(WideWidths::of(GradientEstimator::Sobel).is_none());
    }
}
