//! The gradient calculator (sections 4 and 5.1): the cubic window and the two
//! gradient estimators, in the integer arithmetic the hardware uses.
//!
//! The cubic window is the 3×3×3 neighbourhood of the centre voxel, read from
//! the three planes of the plane buffer. Two estimators read it:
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
use crate::plane_buffer::stream_slab;
use crate::volume::Volume;

/// How the surface normal is estimated from the cubic window.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum GradientEstimator {
    /// The grey-level gradient: six neighbours (section 4).
    Central,
    /// Cubic shading: differences of side totals, 26 neighbours (section 5).
    Cubic,
    /// Beyond the paper: the 3-D Sobel operator, each side weighted
    /// 1 2 1 / 2 4 2 / 1 2 1 (centre heaviest). Components to ±4080: 13 bits.
    Sobel,
    /// Beyond the paper: Zucker and Hummel's operator, each side weighted by
    /// the inverse distance of its voxel from the axis (1, 1/√2, 1/√3), here
    /// in integers ×16: 16 on the axis, 11 on edges, 9 in corners.
    /// Components to ±24480: 16 bits.
    ZuckerHummel,
}

/// Const-generic identifiers, so the voxel loop is specialised per estimator.
pub(crate) const CENTRAL: u8 = 0;
pub(crate) const CUBIC: u8 = 1;
pub(crate) const SOBEL: u8 = 2;
pub(crate) const ZUCKER_HUMMEL: u8 = 3;

/// Side weights `[row][column]` of the weighted 3×3 operators.
const SOBEL_WEIGHTS: [[i32; 3]; 3] = [[1, 2, 1], [2, 4, 2], [1, 2, 1]];
const ZUCKER_HUMMEL_WEIGHTS: [[i32; 3]; 3] = [[9, 11, 9], [11, 16, 11], [9, 11, 9]];

impl GradientEstimator {
    /// All estimators, for sweeps and help text.
    pub const ALL: [GradientEstimator; 4] = [
        GradientEstimator::Central,
        GradientEstimator::Cubic,
        GradientEstimator::Sobel,
        GradientEstimator::ZuckerHummel,
    ];

    /// The paper's two estimators, which the hardware model implements.
    pub const PAPER: [GradientEstimator; 2] =
        [GradientEstimator::Central, GradientEstimator::Cubic];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            GradientEstimator::Central => "central",
            GradientEstimator::Cubic => "cubic",
            GradientEstimator::Sobel => "sobel",
            GradientEstimator::ZuckerHummel => "zucker-hummel",
        }
    }

    /// Parse a command-line name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|e| e.name() == name)
    }

    /// The largest component magnitude the estimator can produce.
    pub fn max_magnitude(self) -> i32 {
        let sum = |w: &[[i32; 3]; 3]| w.iter().flatten().sum::<i32>();
        match self {
            GradientEstimator::Central => 255,
            GradientEstimator::Cubic => 9 * 255,
            GradientEstimator::Sobel => sum(&SOBEL_WEIGHTS) * 255,
            GradientEstimator::ZuckerHummel => sum(&ZUCKER_HUMMEL_WEIGHTS) * 255,
        }
    }

    /// Width of each signed component register, in bits (9 or 13).
    pub fn component_bits(self) -> u32 {
        let m = self.max_magnitude() as u32;
        // Smallest two's complement width holding −m..=m.
        33 - m.leading_zeros()
    }

    pub(crate) fn id(self) -> u8 {
        match self {
            GradientEstimator::Central => CENTRAL,
            GradientEstimator::Cubic => CUBIC,
            GradientEstimator::Sobel => SOBEL,
            GradientEstimator::ZuckerHummel => ZUCKER_HUMMEL,
        }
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
    /// a and b the other two axes' offsets (in x, y, z order).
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

    /// The 3-D Sobel gradient at padded index i.
    #[inline(always)]
    pub fn sobel(&self, i: usize) -> [i32; 3] {
        self.weighted(i, &SOBEL_WEIGHTS)
    }

    /// The Zucker–Hummel gradient at padded index i.
    #[inline(always)]
    pub fn zucker_hummel(&self, i: usize) -> [i32; 3] {
        self.weighted(i, &ZUCKER_HUMMEL_WEIGHTS)
    }

    /// The gradient by a const-generic estimator id, for specialised loops.
    #[inline(always)]
    pub(crate) fn gradient<const E: u8>(&self, i: usize) -> [i32; 3] {
        match E {
            CENTRAL => self.central(i),
            CUBIC => self.cubic(i),
            SOBEL => self.sobel(i),
            _ => self.zucker_hummel(i),
        }
    }

    /// The gradient by estimator, for callers outside the voxel loop.
    pub fn gradient_by(&self, estimator: GradientEstimator, i: usize) -> [i32; 3] {
        match estimator {
            GradientEstimator::Central => self.central(i),
            GradientEstimator::Cubic => self.cubic(i),
            GradientEstimator::Sobel => self.sobel(i),
            GradientEstimator::ZuckerHummel => self.zucker_hummel(i),
        }
    }
}

/// The integer gradient of every voxel, as three component volumes in stream
/// order. Components fit in i16 for both estimators.
#[derive(Clone, Debug, PartialEq)]
pub struct GradientField {
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub estimator: GradientEstimator,
    /// G_x, G_y, G_z, each `nx·ny·nz` values in stream order.
    pub components: [Vec<i16>; 3],
}

impl GradientField {
    /// Stream the whole volume through the plane buffer and cubic window, on
    /// up to `threads` threads each owning a slab of planes.
    pub fn compute(volume: &Volume, estimator: GradientEstimator, threads: usize) -> Self {
        let [nx, ny, nz] = volume.dims();
        let plane = nx * ny;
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
            stream_slab(volume, z0..z1, |z, window| {
                let base = (z - z0) * plane;
                for y in 0..ny {
                    for x in 0..nx {
                        let g = window.gradient_by(estimator, window.padded_index(x, y));
                        let o = base + x + nx * y;
                        gx[o] = g[0] as i16;
                        gy[o] = g[1] as i16;
                        gz[o] = g[2] as i16;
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

/// The gradient of one voxel by the cubic window's own arithmetic, on a
/// window of one voxel's plane read straight from the volume.
#[inline]
pub(crate) fn gradient_at<const ESTIMATOR: u8>(volume: &Volume, voxel: [usize; 3]) -> [i32; 3] {
    gradient_of::<ESTIMATOR>(&neighbourhood(volume, voxel))
}

#[inline(always)]
pub(crate) fn gradient_of<const ESTIMATOR: u8>(n: &[u8; 27]) -> [i32; 3] {
    let window = CubicWindow::new(&n[0..9], &n[9..18], &n[18..27], [1, 1]);
    // The centre of a 1×1 padded plane is at padded index 4.
    window.gradient::<ESTIMATOR>(4)
}

/// The gradient of a voxel with the cut-away's removed voxels read as 0,
/// as the plane buffer sees them when the cut volume streams.
pub(crate) fn cut_gradient<const ESTIMATOR: u8>(
    volume: &Volume,
    cut: &CutAway,
    [x, y, z]: [usize; 3],
) -> [i32; 3] {
    let mut n = neighbourhood(volume, [x, y, z]);
    let [nx, ny, nz] = volume.dims();
    for dz in 0..3 {
        for dy in 0..3 {
            for dx in 0..3 {
                let (vx, vy, vz) = (x + dx, y + dy, z + dz);
                if (1..=nx).contains(&vx)
                    && (1..=ny).contains(&vy)
                    && (1..=nz).contains(&vz)
                    && cut.removes(vx - 1, vy - 1, vz - 1)
                {
                    n[9 * dz + 3 * dy + dx] = 0;
                }
            }
        }
    }
    gradient_of::<ESTIMATOR>(&n)
}

/// The 27 voxels around `voxel` as three zero-bordered 3×3 planes (below,
/// centre, above), x fastest: the cubic window of a one-voxel plane.
#[inline]
pub(crate) fn neighbourhood(volume: &Volume, [x, y, z]: [usize; 3]) -> [u8; 27] {
    let [nx, ny, nz] = volume.dims();
    let voxels = volume.voxels();
    let mut n = [0u8; 27];
    if x > 0 && y > 0 && z > 0 && x + 1 < nx && y + 1 < ny && z + 1 < nz {
        for dz in 0..3 {
            for dy in 0..3 {
                let start = (x - 1) + nx * ((y + dy - 1) + ny * (z + dz - 1));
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
                            voxels[(vx - 1) + nx * ((vy - 1) + ny * (vz - 1))];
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

    /// The estimators' definitions, written directly from the paper's
    /// equations with the zero border policy: no plane buffer, no window.
    fn direct(v: &Volume, e: GradientEstimator, x: usize, y: usize, z: usize) -> [i32; 3] {
        let g = |x: isize, y: isize, z: isize| -> i32 {
            if x < 0 || y < 0 || z < 0 {
                return 0;
            }
            v.get(x as usize, y as usize, z as usize)
                .map_or(0, |g| g as i32)
        };
        let (x, y, z) = (x as isize, y as isize, z as isize);
        match e {
            GradientEstimator::Central => [
                g(x + 1, y, z) - g(x - 1, y, z),
                g(x, y + 1, z) - g(x, y - 1, z),
                g(x, y, z + 1) - g(x, y, z - 1),
            ],
            GradientEstimator::Cubic
            | GradientEstimator::Sobel
            | GradientEstimator::ZuckerHummel => {
                // Weight of a side voxel by how many of its two other
                // offsets are non-zero: on the axis, on an edge, in a corner.
                let weight = |a: isize, b: isize| {
                    let off = (a != 0) as usize + (b != 0) as usize;
                    match e {
                        GradientEstimator::Cubic => 1,
                        GradientEstimator::Sobel => [4, 2, 1][off],
                        _ => [16, 11, 9][off],
                    }
                };
                let mut s = [0i32; 3];
                for a in -1..=1 {
                    for b in -1..=1 {
                        let w = weight(a, b);
                        s[0] += w * (g(x + 1, y + a, z + b) - g(x - 1, y + a, z + b));
                        s[1] += w * (g(x + a, y + 1, z + b) - g(x + a, y - 1, z + b));
                        s[2] += w * (g(x + a, y + b, z + 1) - g(x + a, y + b, z - 1));
                    }
                }
                s
            }
        }
    }

    #[test]
    fn both_estimators_equal_their_direct_definition_bit_for_bit() {
        for (seed, dims) in [
            (1, [7, 5, 3]),
            (2, [1, 1, 1]),
            (3, [9, 1, 4]),
            (4, [3, 11, 13]),
            (5, [1, 7, 1]),
            (6, [15, 9, 5]),
        ] {
            let v = random_volume(dims, seed);
            for e in GradientEstimator::ALL {
                for threads in [1, 3] {
                    let field = GradientField::compute(&v, e, threads);
                    for z in 0..dims[2] {
                        for y in 0..dims[1] {
                            for x in 0..dims[0] {
                                assert_eq!(
                                    field.at(x, y, z),
                                    direct(&v, e, x, y, z),
                                    "{e:?} {dims:?} ({x},{y},{z})"
                                );
                            }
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
        assert_eq!(GradientEstimator::Central.component_bits(), 9);
        assert_eq!(GradientEstimator::Cubic.component_bits(), 13);
        assert_eq!(GradientEstimator::Sobel.component_bits(), 13);
        assert_eq!(GradientEstimator::ZuckerHummel.component_bits(), 16);
        assert_eq!(GradientEstimator::ZuckerHummel.max_magnitude(), 24_480);
        // A step from 0 to 255 across x gives the extreme cubic component.
        let v =
            Volume::from_fn([3, 3, 3], [1.0; 3], |x, _, _| if x == 2 { 255 } else { 0 }).unwrap();
        let f = GradientField::compute(&v, GradientEstimator::Cubic, 1);
        assert_eq!(f.at(1, 1, 1), [2295, 0, 0]);
        let f = GradientField::compute(&v, GradientEstimator::Central, 1);
        assert_eq!(f.at(1, 1, 1), [255, 0, 0]);
    }
}
