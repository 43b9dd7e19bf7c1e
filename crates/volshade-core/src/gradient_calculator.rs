//! The gradient calculator (sections 4 and 5.1): the cubic window and the
//! gradient estimators, in the integer arithmetic the hardware uses.
//!
//! The cubic window is the 3×3×3 neighbourhood of the centre voxel, read from
//! the three planes of the plane buffer. The paper's two estimators read it:
//!
//! * `Central` — the grey-level gradient of section 4, six neighbours:
//!   `G_x = g(x+1) − g(x−1)` and likewise in y and z. Components lie in
//!   −255..=255: 9-bit two's complement registers.
//! * `Cubic` — the paper's cubic shading of section 5, all 26 neighbours: each
//!   component is the difference of two *side totals*, the sums of the 3×3
//!   sides of the window at +1 and −1 along that axis. Components lie in
//!   −2295..=2295 (9 · 255): 13-bit registers. On the interior this is the
//!   3-D Prewitt operator.
//!
//! Beyond the paper, two families:
//!
//! * Weighted sides on the same window ([`SideWeights`]): each side voxel
//!   weighted by its place on the 3×3 side — on the axis, on an edge, in a
//!   corner. Sobel is 4, 2, 1; Scharr 100, 30, 9 (the outer product of its
//!   1-D smoothing 3, 10, 3); Zucker–Hummel 16, 11, 9; `weights:A,E,C` any.
//!   A separable 1-D smoothing (s₁, s₀, s₁) is the weights s₀², s₀s₁, s₁².
//! * Separable 5×5×5 estimators on the wide window (`wide_window`: a plane
//!   buffer of four planes and the arriving one): `G_x = Σ d(i) s(j) s(k)
//!   g(x+i, y+j, z+k)` over i, j, k in −2..=2, with an antisymmetric
//!   derivative d and a symmetric smoothing s, in integers: the
//!   multiplier-free binomial d = (−1, −2, 0, 2, 1), s = (1, 4, 6, 4, 1);
//!   Farid and Simoncelli's rotation-optimised 5-tap pair scaled to 32
//!   (d = (−13, −32, 0, 32, 13), s = (3, 19, 32, 19, 3)); and a derivative of
//!   Gaussian of standard deviation σ, its taps rounded at the same scale:
//!   s(i) = round(32·e^(−i²/2σ²)), d(i) = round(32·i·e^(−i²/2σ²) / max_j
//!   j·e^(−j²/2σ²)).
//!
//! **Bit growth and the output register.** The exact sum of a component lies
//! within ±255·W, W the sum of the positive weights (`exact_magnitude`): 9
//! bits for central, 13 for cubic and Sobel, 16 for Zucker–Hummel, 17 for
//! Scharr, 19 for the binomial, 27 for Farid's. Every estimator's output
//! register is at most 16 bits (i16, what the gradient field, the surface
//! list and the shading table's index take): a wider sum is rounded to 16
//! bits by a right shift with rounding half away from zero, symmetric so a
//! mirrored volume gets mirrored normals (`output_shift`). The shading
//! table's index width follows from the output register (`component_bits`).
//!
//! Computed as the hardware does it: *column totals* (sums of three voxels
//! along the scanline, x, the direction in which data moves through the
//! window's columns) give the y and z side totals; the x component is the
//! difference of the side entering the window and the side leaving it. In the
//! paper's figure the window's z axis is this scanline direction; in volshade
//! every name uses the volume's axes, so `G_x` is always the x+1 side minus the
//! x−1 side. Integer addition is exact, so any order of summation gives the
//! same bits; the hardware model reproduces the paper's exact order.
//!
//! Sign: the gradient points toward brighter voxels, i.e. into an object. The
//! shading stage uses −G as the outward surface normal.

use crate::cubic_window::CubicWindow;
use crate::cut_away::CutAway;
use crate::error::{out_of_range, Error};
use crate::simd::CpuLevel;
use crate::table_index::IndexFormat;
use crate::volume::Volume;
use crate::wide_window::{stream_slab_wide, WideWindow};

/// Weights of a 3×3×3 side-difference operator by a side voxel's place on
/// its 3×3 side: on the axis (the centre of the side), on an edge, in a
/// corner. Each 0..=255, not all zero.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct SideWeights {
    pub axis: u16,
    pub edge: u16,
    pub corner: u16,
}

impl SideWeights {
    /// The weights as a 3×3 side, `[row][column]`.
    pub fn side(self) -> [[i32; 3]; 3] {
        let (a, e, c) = (self.axis as i32, self.edge as i32, self.corner as i32);
        [[c, e, c], [e, a, e], [c, e, c]]
    }
}

/// How the surface normal is estimated from the voxels around it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GradientEstimator {
    /// The grey-level gradient: six neighbours (section 4).
    Central,
    /// Cubic shading: differences of side totals, 26 neighbours (section 5);
    /// the 3-D Prewitt operator.
    Cubic,
    /// Beyond the paper: the 3-D Sobel operator, each side weighted
    /// 1 2 1 / 2 4 2 / 1 2 1 (centre heaviest). Components to ±4080: 13 bits.
    Sobel,
    /// Beyond the paper: Scharr's smoothing 3, 10, 3 in both side axes
    /// (weights 100, 30, 9). Exact sums to ±65280, rounded to 16 bits.
    Scharr,
    /// Beyond the paper: Zucker and Hummel's operator, each side weighted by
    /// the inverse distance of its voxel from the axis (1, 1/√2, 1/√3), here
    /// in integers ×16: 16 on the axis, 11 on edges, 9 in corners.
    /// Components to ±24480: 16 bits.
    ZuckerHummel,
    /// Any side weights on the cubic window (`weights:A,E,C`).
    Weights(SideWeights),
    /// 5×5×5, multiplier-free: derivative (−1, −2, 0, 2, 1), smoothing
    /// (1, 4, 6, 4, 1) in the two other axes.
    Binomial5,
    /// 5×5×5: Farid and Simoncelli's rotation-optimised 5-tap derivative and
    /// smoothing, scaled to 32 and rounded.
    Farid5,
    /// 5×5×5: a derivative of Gaussian, σ in hundredths of a voxel (50..=200).
    Gaussian5 { sigma_hundredths: u16 },
}

/// Const-generic identifiers of the window arithmetic, so the voxel loop is
/// specialised per kind of estimator; the weights are the frame's data.
pub(crate) const CENTRAL: u8 = 0;
pub(crate) const CUBIC: u8 = 1;
pub(crate) const SIDES: u8 = 2;
pub(crate) const SEPARABLE: u8 = 3;

/// Side weights `[row][column]` of the named weighted 3×3 operators.
const SOBEL: SideWeights = SideWeights {
    axis: 4,
    edge: 2,
    corner: 1,
};
const SCHARR: SideWeights = SideWeights {
    axis: 100,
    edge: 30,
    corner: 9,
};
const ZUCKER_HUMMEL: SideWeights = SideWeights {
    axis: 16,
    edge: 11,
    corner: 9,
};

/// The σ range of the derivative of Gaussian, in hundredths.
pub const GAUSSIAN_SIGMA_RANGE: std::ops::RangeInclusive<u16> = 50..=200;
/// The default σ of `gaussian5`, in hundredths.
pub const GAUSSIAN_DEFAULT_SIGMA: u16 = 100;

/// The widest output register: every estimator's components fit i16.
pub const OUTPUT_BITS: u32 = 16;

pub use crate::kernel::Kernel;

impl GradientEstimator {
    /// The named estimators, for sweeps and help text.
    pub const ALL: [GradientEstimator; 8] = [
        GradientEstimator::Central,
        GradientEstimator::Cubic,
        GradientEstimator::Sobel,
        GradientEstimator::Scharr,
        GradientEstimator::ZuckerHummel,
        GradientEstimator::Binomial5,
        GradientEstimator::Farid5,
        GradientEstimator::Gaussian5 {
            sigma_hundredths: GAUSSIAN_DEFAULT_SIGMA,
        },
    ];

    /// The paper's two estimators, which the hardware model implements.
    pub const PAPER: [GradientEstimator; 2] =
        [GradientEstimator::Central, GradientEstimator::Cubic];

    /// The valid names, for error messages.
    pub const NAMES: &'static str = "central, cubic (prewitt), sobel, scharr, zucker-hummel, \
         weights:A,E,C (each 0..=255), binomial5, farid5, gaussian5[:SIGMA] (SIGMA 0.5..=2)";

    /// The command-line name (parsed back by [`Self::parse`]).
    pub fn name(self) -> String {
        match self {
            GradientEstimator::Central => "central".into(),
            GradientEstimator::Cubic => "cubic".into(),
            GradientEstimator::Sobel => "sobel".into(),
            GradientEstimator::Scharr => "scharr".into(),
            GradientEstimator::ZuckerHummel => "zucker-hummel".into(),
            GradientEstimator::Weights(w) => format!("weights:{},{},{}", w.axis, w.edge, w.corner),
            GradientEstimator::Binomial5 => "binomial5".into(),
            GradientEstimator::Farid5 => "farid5".into(),
            GradientEstimator::Gaussian5 { sigma_hundredths } => {
                format!("gaussian5:{}", sigma_hundredths as f64 / 100.0)
            }
        }
    }

    /// Parse a command-line name (a named estimator, `weights:A,E,C` or
    /// `gaussian5:SIGMA`), with an error naming the valid range.
    pub fn parse(text: &str) -> Result<Self, Error> {
        let bad = || Error::UnknownName {
            what: "estimator",
            value: text.to_string(),
            valid: Self::NAMES,
        };
        let (kind, value) = match text.split_once(':') {
            Some((k, v)) => (k, Some(v)),
            None => (text, None),
        };
        match (kind, value) {
            ("prewitt", None) => Ok(GradientEstimator::Cubic),
            ("gaussian5", None) => Ok(GradientEstimator::Gaussian5 {
                sigma_hundredths: GAUSSIAN_DEFAULT_SIGMA,
            }),
            ("gaussian5", Some(v)) => {
                let sigma: f64 = v.trim().parse().map_err(|_| bad())?;
                let h = (sigma * 100.0).round();
                if !(sigma.is_finite() && (50.0..=200.0).contains(&h)) {
                    return Err(out_of_range("gaussian5 sigma", v, "0.5..=2"));
                }
                Ok(GradientEstimator::Gaussian5 {
                    sigma_hundredths: h as u16,
                })
            }
            ("weights", Some(v)) => {
                let w: Vec<u16> = v
                    .split(',')
                    .map(|t| t.trim().parse::<u16>().ok().filter(|&w| w <= 255))
                    .collect::<Option<_>>()
                    .ok_or_else(|| out_of_range("estimator weights", v, "three of 0..=255"))?;
                match w[..] {
                    [axis, edge, corner] if axis + edge + corner > 0 => {
                        Ok(GradientEstimator::Weights(SideWeights {
                            axis,
                            edge,
                            corner,
                        }))
                    }
                    _ => Err(out_of_range(
                        "estimator weights",
                        v,
                        "three of 0..=255, not all 0",
                    )),
                }
            }
            (_, None) => Self::ALL
                .into_iter()
                .find(|e| e.name() == kind)
                .ok_or_else(bad),
            _ => Err(bad()),
        }
    }

    /// Half the window's width: 1 for the cubic window, 2 for the 5×5×5.
    pub fn radius(self) -> usize {
        match self.id() {
            SEPARABLE => 2,
            _ => 1,
        }
    }

    /// The window's edge in voxels: 3 or 5.
    pub fn window_size(self) -> usize {
        2 * self.radius() + 1
    }

    /// The side weights of a weighted 3×3×3 operator.
    fn side_weights(self) -> Option<SideWeights> {
        match self {
            GradientEstimator::Sobel => Some(SOBEL),
            GradientEstimator::Scharr => Some(SCHARR),
            GradientEstimator::ZuckerHummel => Some(ZUCKER_HUMMEL),
            GradientEstimator::Weights(w) => Some(w),
            _ => None,
        }
    }

    /// The 5-tap derivative and smoothing of a separable 5×5×5 estimator.
    pub fn taps(self) -> Option<([i32; 5], [i32; 5])> {
        let full = |d: [i32; 2], s: [i32; 3]| {
            (
                [-d[1], -d[0], 0, d[0], d[1]],
                [s[2], s[1], s[0], s[1], s[2]],
            )
        };
        match self {
            GradientEstimator::Binomial5 => Some(full([2, 1], [6, 4, 1])),
            GradientEstimator::Farid5 => Some(full([32, 13], [32, 19, 3])),
            GradientEstimator::Gaussian5 { sigma_hundredths } => {
                let sigma = sigma_hundredths as f64 / 100.0;
                let g = |i: f64| (-i * i / (2.0 * sigma * sigma)).exp();
                let scale = 32.0;
                let peak = (1.0 * g(1.0)).max(2.0 * g(2.0));
                let d = [1.0, 2.0].map(|i| (scale * i * g(i) / peak).round() as i32);
                let s = [0.0, 1.0, 2.0].map(|i| (scale * g(i)).round() as i32);
                Some(full(d, s))
            }
            _ => None,
        }
    }

    /// The largest magnitude of a component's exact sum, before the output
    /// register: 255 times the sum of the positive weights.
    pub fn exact_magnitude(self) -> i64 {
        if let Some(w) = self.side_weights() {
            return 255 * w.side().iter().flatten().map(|&v| v as i64).sum::<i64>();
        }
        if let Some((d, s)) = self.taps() {
            let s: i64 = s.iter().map(|&v| v as i64).sum();
            return 255 * (d[3] + d[4]) as i64 * s * s;
        }
        match self {
            GradientEstimator::Central => 255,
            _ => 9 * 255,
        }
    }

    /// The right shift that rounds the exact sum into the 16-bit output
    /// register: 0 for the paper's estimators, Sobel and Zucker–Hummel.
    pub fn output_shift(self) -> u32 {
        let m = self.exact_magnitude();
        (0..40)
            .find(|&s| {
                let half = if s == 0 { 0 } else { 1i64 << (s - 1) };
                (m + half) >> s < 1 << (OUTPUT_BITS - 1)
            })
            .unwrap_or(40)
    }

    /// The largest component magnitude the estimator can produce (after the
    /// output register's rounding).
    pub fn max_magnitude(self) -> i32 {
        let s = self.output_shift();
        let half = if s == 0 { 0 } else { 1i64 << (s - 1) };
        ((self.exact_magnitude() + half) >> s) as i32
    }

    /// Width of each signed component register, in bits (9 to 16).
    pub fn component_bits(self) -> u32 {
        let m = self.max_magnitude() as u32;
        // Smallest two's complement width holding −m..=m.
        33 - m.leading_zeros()
    }

    /// Bits of the exact sum before the output register.
    pub fn exact_bits(self) -> u32 {
        65 - (self.exact_magnitude() as u64).leading_zeros()
    }

    /// The frame's arithmetic: weights and output shift.
    pub fn kernel(self) -> Kernel {
        let (derivative, smoothing) = self.taps().unwrap_or(([0; 5], [0; 5]));
        Kernel {
            side: self.side_weights().map_or([[0; 3]; 3], SideWeights::side),
            derivative,
            smoothing,
            shift: self.output_shift(),
        }
    }

    pub(crate) fn id(self) -> u8 {
        match self {
            GradientEstimator::Central => CENTRAL,
            GradientEstimator::Cubic => CUBIC,
            GradientEstimator::Sobel
            | GradientEstimator::Scharr
            | GradientEstimator::ZuckerHummel
            | GradientEstimator::Weights(_) => SIDES,
            GradientEstimator::Binomial5
            | GradientEstimator::Farid5
            | GradientEstimator::Gaussian5 { .. } => SEPARABLE,
        }
    }
}

impl std::fmt::Display for GradientEstimator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

impl CubicWindow<'_> {
    /// The grey-level gradient at padded index i (section 4).
    #[inline(always)]
    pub fn central(&self, i: usize) -> [i32; 3] {
        let w = self.dims[0] + 2;
        let c = self.centre;
        [
            c[i + 1] as i32 - c[i - 1] as i32,
            c[i + w] as i32 - c[i - w] as i32,
            self.above[i] as i32 - self.below[i] as i32,
        ]
    }

    /// The cubic gradient at padded index i (section 5): each component the
    /// difference of two 3×3 side totals.
    #[inline(always)]
    pub fn cubic(&self, i: usize) -> [i32; 3] {
        let w = self.dims[0] + 2;
        // Column totals: three voxels along the scanline, for the nine
        // scanlines (plane below/centre/above × row y−1/y/y+1).
        let column = |p: &[u8], j: usize| p[j - 1] as i32 + p[j] as i32 + p[j + 1] as i32;
        let planes = [self.below, self.centre, self.above];
        let mut column_total = [[0i32; 3]; 3]; // [plane][row]
        for (totals, p) in column_total.iter_mut().zip(planes) {
            *totals = [column(p, i - w), column(p, i), column(p, i + w)];
        }
        // Side totals across y and z from the column totals.
        let side_y_minus = column_total[0][0] + column_total[1][0] + column_total[2][0];
        let side_y_plus = column_total[0][2] + column_total[1][2] + column_total[2][2];
        let side_z_minus = column_total[0][0] + column_total[0][1] + column_total[0][2];
        let side_z_plus = column_total[2][0] + column_total[2][1] + column_total[2][2];
        // Side totals across x: the 3×3 side entering the window and leaving it.
        let side = |offset: usize| {
            planes
                .iter()
                .map(|p| p[offset - w] as i32 + p[offset] as i32 + p[offset + w] as i32)
                .sum::<i32>()
        };
        let side_x_plus = side(i + 1);
        let side_x_minus = side(i - 1);
        [
            side_x_plus - side_x_minus,
            side_y_plus - side_y_minus,
            side_z_plus - side_z_minus,
        ]
    }

    /// A weighted side-difference operator at padded index i: each
    /// component is Σ w[a][b]·(g(+1 side) − g(−1 side)) over the 3×3 sides,
    /// a and b the other two axes' offsets (in x, y, z order): the exact sum,
    /// before the output register.
    #[inline(always)]
    pub fn weighted(&self, i: usize, w: &[[i32; 3]; 3]) -> [i32; 3] {
        let row = self.dims[0] + 2;
        let planes = [self.below, self.centre, self.above];
        let at = |dx: isize, dy: isize, dz: isize| -> i32 {
            let j = (i as isize + dx + dy * row as isize) as usize;
            planes[(dz + 1) as usize][j] as i32
        };
        let mut g = [0i32; 3];
        for a in -1isize..=1 {
            for b in -1isize..=1 {
                let weight = w[(a + 1) as usize][(b + 1) as usize];
                g[0] += weight * (at(1, a, b) - at(-1, a, b));
                g[1] += weight * (at(a, 1, b) - at(a, -1, b));
                g[2] += weight * (at(a, b, 1) - at(a, b, -1));
            }
        }
        g
    }

    /// The gradient by a const-generic estimator kind (`CENTRAL`, `CUBIC`
    /// or `SIDES`), for specialised loops; `kernel` holds the frame's weights.
    #[inline(always)]
    pub(crate) fn gradient<const E: u8>(&self, i: usize, kernel: &Kernel) -> [i32; 3] {
        match E {
            CENTRAL => self.central(i),
            CUBIC => self.cubic(i),
            _ => kernel.round(self.weighted(i, &kernel.side)),
        }
    }

    /// [`CubicWindow::gradient`] of the voxels of each of `spans` of
    /// scanline y (in increasing order), [`SPAN_LANES`] at a time along x
    /// in the vector lanes of `level` (at most what the CPU runs; the same
    /// integers at every level, the sums being exact), in one dispatch:
    /// into `gradients[x]` when given, and each one's index in a format's
    /// table into `indices[x]` when given. Both hold at least
    /// `SPAN_LANES − 1` entries past the last span's end: a chunk's lanes
    /// past its span are written with the gradients of voxels beyond it
    /// (the zero border, or the next scanline's), which a later span
    /// overwrites where they are its own, and callers do not read.
    pub(crate) fn gradient_spans<const E: u8>(
        &self,
        level: CpuLevel,
        y: usize,
        spans: &[std::ops::Range<usize>],
        kernel: &Kernel,
        mut gradients: Option<&mut [[i32; 3]]>,
        mut indices: Option<(&IndexFormat, &mut [u16])>,
    ) {
        crate::simd::vectorised(
            level,
            #[inline(always)]
            || {
                for xs in spans {
                    let mut x = xs.start;
                    while x < xs.end {
                        let g = self.gradient_lanes::<E>(x, y, kernel);
                        if let Some(out) = gradients.as_deref_mut() {
                            for (l, out) in out[x..x + SPAN_LANES].iter_mut().enumerate() {
                                *out = [g[0][l], g[1][l], g[2][l]];
                            }
                        }
                        if let Some((format, out)) = indices.as_mut() {
                            out[x..x + SPAN_LANES].copy_from_slice(&format.index_lanes(level, &g));
                        }
                        x += SPAN_LANES;
                    }
                }
            },
        )
    }

    /// The gradients of voxels x .. x + [`SPAN_LANES`] of scanline y, as
    /// component lanes: from the window's nine bordered scanlines (three
    /// rows of three planes) around them, copied out a segment at a time.
    #[inline(always)]
    fn gradient_lanes<const E: u8>(
        &self,
        x: usize,
        y: usize,
        kernel: &Kernel,
    ) -> [[i32; SPAN_LANES]; 3] {
        const N: usize = SPAN_LANES;
        let w = self.dims[0] + 2;
        // Plane z − 1 + p.
        let planes = [self.below, self.centre, self.above];
        // Bordered columns x .. x + N + 2 (voxels x − 1 ..= x + N) of
        // bordered row y + r (scanline y − 1 + r) of plane p, read where
        // they lie; the last scanline's last chunk, which runs past the
        // plane's end, from a copy with zeros beyond it.
        let mut spill = [[[0u8; N + 2]; 3]; 3];
        let segments: [[&[u8; N + 2]; 3]; 3] = if (y + 2) * w + x + N + 2 <= self.centre.len() {
            std::array::from_fn(|p| {
                std::array::from_fn(|r| {
                    let at = (y + r) * w + x;
                    planes[p][at..at + N + 2].try_into().expect("a segment")
                })
            })
        } else {
            for (spill, plane) in spill.iter_mut().zip(planes) {
                for (r, spill) in spill.iter_mut().enumerate() {
                    let at = ((y + r) * w + x).min(plane.len());
                    for (v, &b) in spill.iter_mut().zip(&plane[at..]) {
                        *v = b;
                    }
                }
            }
            std::array::from_fn(|p| std::array::from_fn(|r| &spill[p][r]))
        };
        // Voxels x − 1 + d .. x − 1 + d + N of scanline y − 1 + r of plane
        // p, widened straight from the bytes. (Not read shifted from a
        // wider copy on the stack: a load straddling two fresh stores stalls.)
        // A loop, not `array::from_fn`: the compiler once left that call
        // out of line here, and the central difference's preparation on
        // the phantom took 1.7× as long.
        let view = |p: usize, r: usize, d: usize| -> [i32; N] {
            let (segment, mut v) = (segments[p][r], [0i32; N]);
            for (l, v) in v.iter_mut().enumerate() {
                *v = segment[l + d] as i32;
            }
            v
        };
        let mut g = [[0i32; N]; 3];
        if E == CENTRAL {
            let (right, left) = (view(1, 1, 2), view(1, 1, 0));
            let (next, last) = (view(1, 2, 1), view(1, 0, 1));
            let (above, below) = (view(2, 1, 1), view(0, 1, 1));
            for l in 0..N {
                g[0][l] = right[l] - left[l];
                g[1][l] = next[l] - last[l];
                g[2][l] = above[l] - below[l];
            }
            return g;
        }
        // The side weights, indexed by the other two axes' offsets in x, y,
        // z order (as `weighted`); the cubic operator's are all one.
        let weight = if E == CUBIC { [[1; 3]; 3] } else { kernel.side };
        for a in 0..3 {
            for b in 0..3 {
                let k = weight[a][b];
                // G_x: rows a, planes b; G_y: columns a, planes b;
                // G_z: columns a, rows b.
                let (x1, x0) = (view(b, a, 2), view(b, a, 0));
                let (y1, y0) = (view(b, 2, a), view(b, 0, a));
                let (z1, z0) = (view(2, b, a), view(0, b, a));
                for l in 0..N {
                    g[0][l] += k * (x1[l] - x0[l]);
                    g[1][l] += k * (y1[l] - y0[l]);
                    g[2][l] += k * (z1[l] - z0[l]);
                }
            }
        }
        if E == SIDES && kernel.shift > 0 {
            let (shift, half) = (kernel.shift, 1i32 << (kernel.shift - 1));
            for c in &mut g {
                for v in c.iter_mut() {
                    let m = (v.abs() + half) >> shift;
                    *v = if *v < 0 { -m } else { m };
                }
            }
        }
        g
    }
}

/// Voxels per chunk of [`CubicWindow::gradient_spans`].
pub(crate) const SPAN_LANES: usize = 16;

impl WideWindow<'_> {
    /// A separable 5×5×5 estimator at padded index i: along each scanline
    /// (x) the derivative and the smoothing of five voxels, then across the
    /// five rows (y) of each plane, then across the five planes (z), in
    /// integers, rounded to the output register.
    #[inline(always)]
    pub fn separable(&self, i: usize, kernel: &Kernel) -> [i32; 3] {
        let w = self.padded_width();
        let (d, s) = (&kernel.derivative, &kernel.smoothing);
        let mut g = [0i32; 3];
        for (k, plane) in self.planes.iter().enumerate() {
            // Per plane: Σ_j s_j·Dx(row j), Σ_j d_j·Sx(row j), Σ_j s_j·Sx(row j).
            let (mut dx_sy, mut sx_dy, mut sx_sy) = (0i32, 0i32, 0i32);
            for j in 0..5 {
                let r = &plane[i + j * w - 2 * w - 2..][..5];
                let v = |t: usize| r[t] as i32;
                let dx = d[3] * (v(3) - v(1)) + d[4] * (v(4) - v(0));
                let sx = s[2] * v(2) + s[1] * (v(1) + v(3)) + s[0] * (v(0) + v(4));
                dx_sy += s[j] * dx;
                sx_dy += d[j] * sx;
                sx_sy += s[j] * sx;
            }
            g[0] += s[k] * dx_sy;
            g[1] += s[k] * sx_dy;
            g[2] += d[k] * sx_sy;
        }
        kernel.round(g)
    }
}

/// The window an estimator reads: the cubic window or the 5×5×5, for
/// callers outside the product's voxel loops (the gradient field, the
/// reference), which match on it per voxel.
#[derive(Clone, Copy, Debug)]
pub enum Window<'a> {
    Cubic(CubicWindow<'a>),
    Wide(WideWindow<'a>),
}

impl<'a> Window<'a> {
    /// The centre plane's scanline y.
    pub fn centre_row(&self, y: usize) -> &'a [u8] {
        match self {
            Window::Cubic(w) => w.centre_row(y),
            Window::Wide(w) => w.centre_row(y),
        }
    }

    /// The gradient of voxel (x, y) of the centre plane.
    pub fn gradient(
        &self,
        estimator: GradientEstimator,
        kernel: &Kernel,
        x: usize,
        y: usize,
    ) -> [i32; 3] {
        match self {
            Window::Cubic(w) => {
                let i = w.padded_index(x, y);
                match estimator.id() {
                    CENTRAL => w.central(i),
                    CUBIC => w.cubic(i),
                    _ => kernel.round(w.weighted(i, &kernel.side)),
                }
            }
            Window::Wide(w) => w.separable(w.padded_index(x, y), kernel),
        }
    }
}

/// Stream planes of `volume` through the estimator's window (the plane
/// buffer and cubic window, or the wide buffer and 5×5×5 window), cut-away
/// voxels read as zero, calling `each(z, window)` per centre plane in order.
pub fn stream_slab_for(
    estimator: GradientEstimator,
    volume: &Volume,
    planes: std::ops::Range<usize>,
    cut: Option<&CutAway>,
    mut each: impl FnMut(usize, &Window<'_>),
) {
    match estimator.radius() {
        1 => crate::plane_buffer::stream_slab_cut(volume, planes, cut, |z, w| {
            each(z, &Window::Cubic(*w))
        }),
        _ => stream_slab_wide(volume, planes, cut, |z, w| each(z, &Window::Wide(*w))),
    }
}

/// The integer gradient of every voxel, as three component volumes in stream
/// order. Components fit in i16 for every estimator (the output register).
#[derive(Clone, Debug, PartialEq)]
pub struct GradientField {
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub estimator: GradientEstimator,
    /// G_x, G_y, G_z, each `nx·ny·nz` values in stream order.
    pub components: [Vec<i16>; 3],
}

impl GradientField {
    /// Stream the whole volume through the estimator's window, on up to
    /// `threads` threads each owning a slab of planes.
    pub fn compute(volume: &Volume, estimator: GradientEstimator, threads: usize) -> Self {
        let [nx, ny, nz] = volume.dims();
        let plane = nx * ny;
        let kernel = estimator.kernel();
        let mut components = [
            vec![0i16; volume.voxel_count()],
            vec![0i16; volume.voxel_count()],
            vec![0i16; volume.voxel_count()],
        ];
        let threads = threads.clamp(1, nz);
        let per_slab = nz.div_ceil(threads);
        let [cx, cy, cz] = &mut components;
        let slabs: Vec<_> = cx
            .chunks_mut(per_slab * plane)
            .zip(cy.chunks_mut(per_slab * plane))
            .zip(cz.chunks_mut(per_slab * plane))
            .enumerate()
            .collect();
        crate::processing_elements::for_each(threads, slabs, |(slab, ((gx, gy), gz))| {
            let z0 = slab * per_slab;
            let z1 = (z0 + per_slab).min(nz);
            let mut store = |z: usize, i: usize, g: [i32; 3]| {
                let o = (z - z0) * plane + i;
                gx[o] = g[0] as i16;
                gy[o] = g[1] as i16;
                gz[o] = g[2] as i16;
            };
            if estimator.id() == SEPARABLE {
                // The separable sums plane by plane (`wide_window::FilteredPlanes`).
                crate::wide_window::stream_slab_filtered(
                    volume,
                    z0..z1,
                    None,
                    kernel,
                    None,
                    |z, window, f| {
                        let mut row = vec![[0; 3]; nx];
                        let level = crate::simd::CpuLevel::current();
                        for y in 0..ny {
                            f.gradient_row(level, window, y, 0..nx, &mut row);
                            for (x, &g) in row.iter().enumerate() {
                                store(z, x + nx * y, g);
                            }
                        }
                    },
                );
                return;
            }
            stream_slab_for(estimator, volume, z0..z1, None, |z, window| {
                for y in 0..ny {
                    for x in 0..nx {
                        store(z, x + nx * y, window.gradient(estimator, &kernel, x, y));
                    }
                }
            });
        });
        GradientField {
            dims: volume.dims(),
            spacing: volume.spacing(),
            estimator,
            components,
        }
    }

    /// The gradient of voxel (x, y, z).
    pub fn at(&self, x: usize, y: usize, z: usize) -> [i32; 3] {
        let i = x + self.dims[0] * (y + self.dims[1] * z);
        [
            self.components[0][i] as i32,
            self.components[1][i] as i32,
            self.components[2][i] as i32,
        ]
    }
}

/// The gradient of one voxel by the window's own arithmetic, on a window of
/// one voxel's plane read straight from the volume: the 3×3×3 or 5×5×5
/// neighbourhood, zero outside the grid.
#[inline]
pub(crate) fn gradient_at<const E: u8>(
    volume: &Volume,
    kernel: &Kernel,
    voxel: [usize; 3],
) -> [i32; 3] {
    if E == SEPARABLE {
        separable_of(&neighbourhood_wide(volume, voxel), kernel)
    } else {
        gradient_of::<E>(&neighbourhood(volume, voxel), kernel)
    }
}

/// [`gradient_at`] on the stored grid of a thick-slice volume: the
/// neighbours along `axis` `step` voxels away (the stored planes either
/// side of a stored voxel of the resampled grid, `step` its planes per
/// slice), the others adjacent; zero outside the grid. The component along
/// the axis is per `step` voxels of the resampled grid.
pub(crate) fn gradient_at_spaced<const E: u8>(
    volume: &Volume,
    kernel: &Kernel,
    voxel: [usize; 3],
    axis: usize,
    step: usize,
) -> [i32; 3] {
    if E == SEPARABLE {
        let mut n = [0u8; 125];
        spaced_neighbourhood(volume, voxel, axis, step, &mut n);
        separable_of(&n, kernel)
    } else {
        let mut n = [0u8; 27];
        spaced_neighbourhood(volume, voxel, axis, step, &mut n);
        gradient_of::<E>(&n, kernel)
    }
}

/// The (2r + 1)³ voxels around `voxel` (`out`'s length says r), x fastest,
/// with neighbours `step` voxels apart along `axis`; zero outside the grid.
#[inline]
fn spaced_neighbourhood(
    volume: &Volume,
    voxel: [usize; 3],
    axis: usize,
    step: usize,
    out: &mut [u8],
) {
    let dims = volume.dims();
    let (voxels, o) = (volume.voxels(), volume.held_offset());
    let side = if out.len() == 125 { 5 } else { 3 };
    let r = (side / 2) as isize;
    let mut spacing = [1isize; 3];
    spacing[axis] = step as isize;
    let inside = (0..3).all(|a| {
        let reach = (r * spacing[a]) as usize;
        voxel[a] >= reach && voxel[a] + reach < dims[a]
    });
    if inside {
        // By strides from the voxel, no check a neighbour.
        let stride = [1, dims[0] as isize, (dims[0] * dims[1]) as isize];
        let s: [isize; 3] = std::array::from_fn(|a| stride[a] * spacing[a]);
        let centre = (voxel[0] + dims[0] * (voxel[1] + dims[1] * voxel[2]) - o) as isize;
        let mut i = 0;
        for dz in -r..=r {
            for dy in -r..=r {
                let row = centre + dz * s[2] + dy * s[1];
                for dx in -r..=r {
                    out[i] = voxels[(row + dx * s[0]) as usize];
                    i += 1;
                }
            }
        }
        return;
    }
    let mut i = 0;
    for dz in -r..=r {
        for dy in -r..=r {
            for dx in -r..=r {
                let d = [dx, dy, dz];
                let c: [isize; 3] = std::array::from_fn(|a| voxel[a] as isize + d[a] * spacing[a]);
                out[i] = if (0..3).all(|a| (0..dims[a] as isize).contains(&c[a])) {
                    let [x, y, z] = c.map(|v| v as usize);
                    voxels[x + dims[0] * (y + dims[1] * z) - o]
                } else {
                    0
                };
                i += 1;
            }
        }
    }
}

#[inline(always)]
pub(crate) fn gradient_of<const E: u8>(n: &[u8; 27], kernel: &Kernel) -> [i32; 3] {
    let window = CubicWindow::new(&n[0..9], &n[9..18], &n[18..27], [1, 1]);
    // The centre of a 1×1 padded plane is at padded index 4.
    window.gradient::<E>(4, kernel)
}

#[inline(always)]
fn separable_of(n: &[u8; 125], kernel: &Kernel) -> [i32; 3] {
    let window = WideWindow::new(std::array::from_fn(|k| &n[25 * k..25 * k + 25]), [1, 1]);
    // The centre of a 1×1 plane padded by two is at index 2 + 2·5.
    window.separable(12, kernel)
}

/// The gradient of a voxel with the cut-away's removed voxels read as 0,
/// as the plane buffer sees them when the cut volume streams.
pub(crate) fn cut_gradient<const E: u8>(
    volume: &Volume,
    kernel: &Kernel,
    cut: &CutAway,
    [x, y, z]: [usize; 3],
) -> [i32; 3] {
    let [nx, ny, nz] = volume.dims();
    let removed = |dx: usize, dy: usize, dz: usize, r: usize| {
        let (vx, vy, vz) = (x + dx, y + dy, z + dz);
        (r..nx + r).contains(&vx)
            && (r..ny + r).contains(&vy)
            && (r..nz + r).contains(&vz)
            && cut.removes(vx - r, vy - r, vz - r)
    };
    if E == SEPARABLE {
        let mut n = neighbourhood_wide(volume, [x, y, z]);
        for dz in 0..5 {
            for dy in 0..5 {
                for dx in 0..5 {
                    if removed(dx, dy, dz, 2) {
                        n[25 * dz + 5 * dy + dx] = 0;
                    }
                }
            }
        }
        return separable_of(&n, kernel);
    }
    let mut n = neighbourhood(volume, [x, y, z]);
    for dz in 0..3 {
        for dy in 0..3 {
            for dx in 0..3 {
                if removed(dx, dy, dz, 1) {
                    n[9 * dz + 3 * dy + dx] = 0;
                }
            }
        }
    }
    gradient_of::<E>(&n, kernel)
}

/// The 27 voxels around `voxel` as three zero-bordered 3×3 planes (below,
/// centre, above), x fastest: the cubic window of a one-voxel plane.
#[inline]
pub(crate) fn neighbourhood(volume: &Volume, [x, y, z]: [usize; 3]) -> [u8; 27] {
    let [nx, ny, nz] = volume.dims();
    // A slab's voxels start at its first plane: ghost planes hold z ± 1.
    let voxels = volume.voxels();
    let o = volume.held_offset();
    let mut n = [0u8; 27];
    if x > 0 && y > 0 && z > 0 && x + 1 < nx && y + 1 < ny && z + 1 < nz {
        for dz in 0..3 {
            for dy in 0..3 {
                let start = (x - 1) + nx * ((y + dy - 1) + ny * (z + dz - 1)) - o;
                n[9 * dz + 3 * dy..][..3].copy_from_slice(&voxels[start..start + 3]);
            }
        }
    } else {
        for dz in 0..3 {
            for dy in 0..3 {
                for dx in 0..3 {
                    let (vx, vy, vz) = (x + dx, y + dy, z + dz);
                    if (1..=nx).contains(&vx) && (1..=ny).contains(&vy) && (1..=nz).contains(&vz) {
                        n[9 * dz + 3 * dy + dx] =
                            voxels[(vx - 1) + nx * ((vy - 1) + ny * (vz - 1)) - o];
                    }
                }
            }
        }
    }
    n
}

/// The 125 voxels around `voxel` as five zero-bordered 5×5 planes, x
/// fastest: the 5×5×5 window of a one-voxel plane.
#[inline]
pub(crate) fn neighbourhood_wide(volume: &Volume, [x, y, z]: [usize; 3]) -> [u8; 125] {
    let [nx, ny, nz] = volume.dims();
    let voxels = volume.voxels();
    let o = volume.held_offset();
    let mut n = [0u8; 125];
    if x > 1 && y > 1 && z > 1 && x + 2 < nx && y + 2 < ny && z + 2 < nz {
        for dz in 0..5 {
            for dy in 0..5 {
                let start = (x - 2) + nx * ((y + dy - 2) + ny * (z + dz - 2)) - o;
                n[25 * dz + 5 * dy..][..5].copy_from_slice(&voxels[start..start + 5]);
            }
        }
    } else {
        for dz in 0..5 {
            for dy in 0..5 {
                for dx in 0..5 {
                    let (vx, vy, vz) = (x + dx, y + dy, z + dz);
                    if (2..nx + 2).contains(&vx)
                        && (2..ny + 2).contains(&vy)
                        && (2..nz + 2).contains(&vz)
                    {
                        n[25 * dz + 5 * dy + dx] =
                            voxels[(vx - 2) + nx * ((vy - 2) + ny * (vz - 2)) - o];
                    }
                }
            }
        }
    }
    n
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::random_volume;

    /// Rounding half away from zero by a right shift, written out.
    fn rounded(v: i64, shift: u32) -> i32 {
        if shift == 0 {
            return v as i32;
        }
        let q = (v.abs() as f64 / (1u64 << shift) as f64 + 0.5).floor() as i64;
        (v.signum() * q) as i32
    }

    /// The estimators' definitions, written directly (sum of weights ×
    /// voxels) with the zero border policy: no plane buffer, no window.
    fn direct(v: &Volume, e: GradientEstimator, x: usize, y: usize, z: usize) -> [i32; 3] {
        let g = |x: isize, y: isize, z: isize| -> i64 {
            v.get_signed(x as i64, y as i64, z as i64)
                .map_or(0, |g| g as i64)
        };
        let (x, y, z) = (x as isize, y as isize, z as isize);
        // The separable estimators' taps, as the module's documentation states them.
        let taps: Option<([i64; 5], [i64; 5])> = match e {
            GradientEstimator::Binomial5 => Some(([-1, -2, 0, 2, 1], [1, 4, 6, 4, 1])),
            GradientEstimator::Farid5 => Some(([-13, -32, 0, 32, 13], [3, 19, 32, 19, 3])),
            GradientEstimator::Gaussian5 { sigma_hundredths } => {
                let sigma = sigma_hundredths as f64 / 100.0;
                let gauss = |i: f64| (-i * i / (2.0 * sigma * sigma)).exp();
                let peak = gauss(1.0).max(2.0 * gauss(2.0));
                let d =
                    |i: f64| (32.0 * i.abs() * gauss(i) / peak).round() as i64 * i.signum() as i64;
                let s = |i: f64| (32.0 * gauss(i)).round() as i64;
                Some((
                    [-2.0, -1.0, 0.0, 1.0, 2.0].map(d),
                    [-2.0, -1.0, 0.0, 1.0, 2.0].map(s),
                ))
            }
            _ => None,
        };
        if let Some((d, s)) = taps {
            let mut sum = [0i64; 3];
            for i in -2..=2isize {
                for j in -2..=2isize {
                    for k in -2..=2isize {
                        let (a, b, c) = ((i + 2) as usize, (j + 2) as usize, (k + 2) as usize);
                        sum[0] += d[a] * s[b] * s[c] * g(x + i, y + j, z + k);
                        sum[1] += s[a] * d[b] * s[c] * g(x + i, y + j, z + k);
                        sum[2] += s[a] * s[b] * d[c] * g(x + i, y + j, z + k);
                    }
                }
            }
            return sum.map(|v| rounded(v, e.output_shift()));
        }
        if e == GradientEstimator::Central {
            return [
                g(x + 1, y, z) - g(x - 1, y, z),
                g(x, y + 1, z) - g(x, y - 1, z),
                g(x, y, z + 1) - g(x, y, z - 1),
            ]
            .map(|v| v as i32);
        }
        // Weight of a side voxel by how many of its two other offsets are
        // non-zero: on the axis, on an edge, in a corner.
        let class: [i64; 3] = match e {
            GradientEstimator::Cubic => [1, 1, 1],
            GradientEstimator::Sobel => [4, 2, 1],
            GradientEstimator::Scharr => [100, 30, 9],
            GradientEstimator::ZuckerHummel => [16, 11, 9],
            GradientEstimator::Weights(w) => [w.axis, w.edge, w.corner].map(i64::from),
            _ => unreachable!(),
        };
        let mut s = [0i64; 3];
        for a in -1..=1 {
            for b in -1..=1 {
                let w = class[(a != 0) as usize + (b != 0) as usize];
                s[0] += w * (g(x + 1, y + a, z + b) - g(x - 1, y + a, z + b));
                s[1] += w * (g(x + a, y + 1, z + b) - g(x + a, y - 1, z + b));
                s[2] += w * (g(x + a, y + b, z + 1) - g(x + a, y + b, z - 1));
            }
        }
        s.map(|v| rounded(v, e.output_shift()))
    }

    fn every_estimator() -> Vec<GradientEstimator> {
        let mut all = GradientEstimator::ALL.to_vec();
        all.extend([
            GradientEstimator::parse("weights:7,0,255").unwrap(),
            GradientEstimator::parse("weights:1,0,0").unwrap(),
            GradientEstimator::parse("gaussian5:0.5").unwrap(),
            GradientEstimator::parse("gaussian5:2").unwrap(),
            GradientEstimator::parse("gaussian5:1.37").unwrap(),
        ]);
        all
    }

    #[test]
    fn every_estimator_equals_its_direct_definition_bit_for_bit() {
        for (seed, dims) in [
            (1, [7, 5, 3]),
            (2, [1, 1, 1]),
            (3, [9, 1, 4]),
            (4, [3, 11, 13]),
            (5, [1, 7, 1]),
            (6, [15, 9, 5]),
            (7, [2, 6, 2]),
        ] {
            let v = random_volume(dims, seed);
            for e in every_estimator() {
                let kernel = e.kernel();
                for threads in [1, 3] {
                    let field = GradientField::compute(&v, e, threads);
                    for z in 0..dims[2] {
                        for y in 0..dims[1] {
                            for x in 0..dims[0] {
                                let want = direct(&v, e, x, y, z);
                                assert_eq!(field.at(x, y, z), want, "{e} {dims:?} ({x},{y},{z})");
                                // The one-voxel window the shading pass reads.
                                let at = match e.id() {
                                    CENTRAL => gradient_at::<CENTRAL>(&v, &kernel, [x, y, z]),
                                    CUBIC => gradient_at::<CUBIC>(&v, &kernel, [x, y, z]),
                                    SIDES => gradient_at::<SIDES>(&v, &kernel, [x, y, z]),
                                    _ => gradient_at::<SEPARABLE>(&v, &kernel, [x, y, z]),
                                };
                                assert_eq!(at, want, "{e} {dims:?} ({x},{y},{z}) one voxel");
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn the_cubic_windows_spans_of_lanes_equal_the_direct_definition_at_every_level() {
        use crate::shading_table::TableIndex;
        let three: Vec<GradientEstimator> = every_estimator()
            .into_iter()
            .filter(|e| e.radius() == 1)
            .collect();
        assert_eq!(three.len(), 7, "central, cubic, four weighted, weights:…");
        // A row shorter than a chunk, one a chunk and a voxel long, and
        // widths whose last chunk runs past the plane's end.
        for (seed, dims) in [(11, [5, 4, 3]), (12, [17, 3, 4]), (13, [40, 6, 2])] {
            let v = random_volume(dims, seed);
            for &e in &three {
                let kernel = e.kernel();
                let formats = [
                    TableIndex::MostSignificantBits,
                    TableIndex::BlockFloatingPoint,
                    TableIndex::CubeMap,
                ]
                .map(|index| IndexFormat::new(5, e, index).unwrap());
                for level in CpuLevel::available() {
                    crate::plane_buffer::stream_slab(&v, 0..dims[2], |z, window| {
                        for y in 0..dims[1] {
                            // The whole scanline, then spans starting inside it.
                            for xs in [0..dims[0], dims[0] / 3..dims[0], 1..2.min(dims[0])] {
                                for format in &formats {
                                    let n = dims[0] + SPAN_LANES;
                                    let (mut g, mut i) = (vec![[0; 3]; n], vec![0u16; n]);
                                    let span = |g, i| match e.id() {
                                        CENTRAL => window.gradient_spans::<CENTRAL>(
                                            level,
                                            y,
                                            std::slice::from_ref(&xs),
                                            &kernel,
                                            g,
                                            i,
                                        ),
                                        CUBIC => window.gradient_spans::<CUBIC>(
                                            level,
                                            y,
                                            std::slice::from_ref(&xs),
                                            &kernel,
                                            g,
                                            i,
                                        ),
                                        _ => window.gradient_spans::<SIDES>(
                                            level,
                                            y,
                                            std::slice::from_ref(&xs),
                                            &kernel,
                                            g,
                                            i,
                                        ),
                                    };
                                    span(Some(&mut g), Some((format, &mut i)));
                                    let mut only = vec![0u16; n];
                                    span(None, Some((format, &mut only)));
                                    for x in xs.clone() {
                                        let want = direct(&v, e, x, y, z);
                                        let at = format!("{e} {level:?} {dims:?} ({x},{y},{z})");
                                        assert_eq!(g[x], want, "{at}");
                                        assert_eq!(i[x] as usize, format.index_of(want), "{at}");
                                        assert_eq!(only[x], i[x], "{at} indices only");
                                    }
                                }
                            }
                        }
                    });
                }
            }
        }
    }

    #[test]
    fn a_cut_reads_as_zero_in_both_windows() {
        let v = random_volume([9, 8, 7], 11);
        let cuts = [
            crate::cut_away::Cut::parse("box:2,2,2,5,4,3").unwrap(),
            crate::cut_away::Cut::parse("halfspace:1,1,0,13").unwrap(),
        ];
        let cut = CutAway::new(&cuts, crate::cut_away::CutShows::Surface).unwrap();
        let cut_volume = Volume::from_fn(v.dims(), [1.0; 3], |x, y, z| {
            if cut.removes(x, y, z) {
                0
            } else {
                v.get(x, y, z).unwrap()
            }
        })
        .unwrap();
        for e in [GradientEstimator::Sobel, GradientEstimator::Farid5] {
            let k = e.kernel();
            for z in 0..7 {
                for y in 0..8 {
                    for x in 0..9 {
                        let got = match e.id() {
                            SIDES => cut_gradient::<SIDES>(&v, &k, &cut, [x, y, z]),
                            _ => cut_gradient::<SEPARABLE>(&v, &k, &cut, [x, y, z]),
                        };
                        assert_eq!(got, direct(&cut_volume, e, x, y, z), "{e} ({x},{y},{z})");
                        let near = cut.near_block_within(x, y, z, e.radius());
                        if !near {
                            assert_eq!(got, direct(&v, e, x, y, z), "{e} ({x},{y},{z}) far");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn cubic_equals_separable_prewitt_on_the_interior() {
        // 3-D Prewitt: derivative kernel [-1, 0, 1] along the axis, smoothing
        // kernel [1, 1, 1] along the other two, applied as three separable
        // 1-D convolutions in float.
        let dims = [11, 9, 7];
        let v = random_volume(dims, 42);
        let field = GradientField::compute(&v, GradientEstimator::Cubic, 2);
        let f = |x: usize, y: usize, z: usize| v.get(x, y, z).unwrap() as f64;
        for axis in 0..3 {
            for z in 1..dims[2] - 1 {
                for y in 1..dims[1] - 1 {
                    for x in 1..dims[0] - 1 {
                        let mut acc = 0.0;
                        for a in -1i32..=1 {
                            for b in -1i32..=1 {
                                for c in -1i32..=1 {
                                    let kernel = [a, b, c];
                                    let weight = kernel[axis] as f64; // derivative along axis, 1 elsewhere
                                    acc += weight
                                        * f(
                                            (x as i32 + a) as usize,
                                            (y as i32 + b) as usize,
                                            (z as i32 + c) as usize,
                                        );
                                }
                            }
                        }
                        assert_eq!(field.at(x, y, z)[axis] as f64, acc);
                    }
                }
            }
        }
    }

    #[test]
    fn extreme_values_fit_the_stated_register_widths() {
        let bits = |e: GradientEstimator| (e.exact_bits(), e.output_shift(), e.component_bits());
        assert_eq!(bits(GradientEstimator::Central), (9, 0, 9));
        assert_eq!(bits(GradientEstimator::Cubic), (13, 0, 13));
        assert_eq!(bits(GradientEstimator::Sobel), (13, 0, 13));
        assert_eq!(bits(GradientEstimator::ZuckerHummel), (16, 0, 16));
        assert_eq!(bits(GradientEstimator::Scharr), (17, 1, 16));
        assert_eq!(bits(GradientEstimator::Binomial5), (19, 3, 16));
        assert_eq!(bits(GradientEstimator::Farid5), (27, 11, 16));
        assert_eq!(GradientEstimator::ZuckerHummel.max_magnitude(), 24_480);
        assert_eq!(
            GradientEstimator::Binomial5.exact_magnitude(),
            255 * 3 * 256
        );
        // Every estimator's extreme (a step from 0 to 255 across x, all of
        // the positive side bright) reaches its stated magnitude and fits.
        for e in every_estimator() {
            let r = e.radius();
            let n = 2 * r + 1;
            let v = Volume::from_fn([n, n, n], [1.0; 3], |x, _, _| if x > r { 255 } else { 0 })
                .unwrap();
            let f = GradientField::compute(&v, e, 1);
            assert_eq!(f.at(r, r, r), [e.max_magnitude(), 0, 0], "{e}");
            assert!(
                e.max_magnitude() <= i16::MAX as i32 && e.component_bits() <= 16,
                "{e}"
            );
        }
    }

    #[test]
    fn names_round_trip_and_bad_names_say_what_is_valid() {
        for e in every_estimator() {
            assert_eq!(GradientEstimator::parse(&e.name()), Ok(e));
        }
        assert_eq!(
            GradientEstimator::parse("prewitt"),
            Ok(GradientEstimator::Cubic)
        );
        assert_eq!(
            GradientEstimator::parse("gaussian5"),
            Ok(GradientEstimator::Gaussian5 {
                sigma_hundredths: 100
            })
        );
        for bad in [
            "foo",
            "weights:1,2",
            "weights:0,0,0",
            "weights:256,1,1",
            "gaussian5:3",
            "gaussian5:x",
            "sobel:2",
        ] {
            let e = GradientEstimator::parse(bad).unwrap_err().to_string();
            assert!(!e.contains('\n') && (e.contains("valid")), "{bad}: {e}");
        }
    }

    #[test]
    fn the_rounding_keeps_mirrored_volumes_mirrored() {
        let v = random_volume([9, 9, 9], 5);
        let m =
            Volume::from_fn([9, 9, 9], [1.0; 3], |x, y, z| v.get(8 - x, y, z).unwrap()).unwrap();
        for e in [GradientEstimator::Farid5, GradientEstimator::Scharr] {
            let (a, b) = (
                GradientField::compute(&v, e, 1),
                GradientField::compute(&m, e, 1),
            );
            for z in 0..9 {
                for y in 0..9 {
                    for x in 0..9 {
                        let (g, h) = (a.at(x, y, z), b.at(8 - x, y, z));
                        assert_eq!([g[0], g[1], g[2]], [-h[0], h[1], h[2]], "{e}");
                    }
                }
            }
        }
    }
}
