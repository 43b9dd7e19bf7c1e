//! The 5×5×5 window, beyond the paper: the cubic window two planes wider.
//! Its plane buffer keeps four planes and the arriving one — the paper's
//! structure (section 5) with a border of two voxels — so every voxel is
//! still read from the source once, and the window sees the 124 voxels
//! around its centre. The separable 5×5×5 estimators read it (their
//! arithmetic is in `gradient_calculator`, on this same type).
//!
//! # Border policy
//! The cubic window's: every voxel outside the grid reads as grey value 0,
//! in x, y and z alike (here two voxels deep, two zero planes before the
//! first and after the last).

use crate::cut_away::CutAway;
use crate::gradient_calculator::Kernel;
use crate::plane_buffer::streamed_plane;
use crate::simd::CpuLevel;
use crate::volume::Volume;
use std::ops::Range;

/// Planes in the ring: the four the buffer keeps and the arriving one.
pub const PLANES: usize = 5;
/// Zero border around each padded plane.
pub const BORDER: usize = 2;

/// The 5×5×5 window: five zero-bordered planes, z−2 ..= z+2, of
/// `(nx+4)·(ny+4)` bytes each.
#[derive(Clone, Copy, Debug)]
pub struct WideWindow<'a> {
    pub(crate) planes: [&'a [u8]; PLANES],
    pub(crate) dims: [usize; 2],
}

impl<'a> WideWindow<'a> {
    pub(crate) fn new(planes: [&'a [u8]; PLANES], dims: [usize; 2]) -> Self {
        WideWindow { planes, dims }
    }

    /// The plane's nx, ny.
    pub fn dims(&self) -> [usize; 2] {
        self.dims
    }

    /// Voxels per scanline of the padded planes (nx + 4).
    #[inline(always)]
    pub fn padded_width(&self) -> usize {
        self.dims[0] + 2 * BORDER
    }

    /// Offset of voxel (x, y) of the centre plane in the padded planes.
    #[inline(always)]
    pub fn padded_index(&self, x: usize, y: usize) -> usize {
        (x + BORDER) + (y + BORDER) * self.padded_width()
    }

    /// The centre plane's scanline y: `nx` voxels.
    #[inline(always)]
    pub fn centre_row(&self, y: usize) -> &'a [u8] {
        let start = self.padded_index(0, y);
        &self.planes[BORDER][start..start + self.dims[0]]
    }

    /// The voxel at (x, y) of the plane `dz` (−2..=2) from the centre, x
    /// and y in −2..nx+2 and −2..ny+2. For tests, not the voxel loop.
    pub fn voxel(&self, [x, y, dz]: [isize; 3]) -> u8 {
        let b = BORDER as isize;
        let i = (x + b) as usize + (y + b) as usize * self.padded_width();
        self.planes[(dz + b) as usize][i]
    }
}

/// A ring of five zero-bordered planes feeding the 5×5×5 window.
#[derive(Clone, Debug)]
pub struct WidePlaneBuffer {
    nx: usize,
    ny: usize,
    planes: [Vec<u8>; PLANES],
    /// Slot holding the oldest plane; the next push overwrites it.
    oldest: usize,
}

impl WidePlaneBuffer {
    /// An empty buffer: every plane reads as zero, as the border policy
    /// requires before the first plane.
    pub fn new(nx: usize, ny: usize) -> Self {
        let padded = (nx + 2 * BORDER) * (ny + 2 * BORDER);
        WidePlaneBuffer {
            nx,
            ny,
            planes: std::array::from_fn(|_| vec![0; padded]),
            oldest: 0,
        }
    }

    /// Take the next plane of the stream: `nx · ny` voxels, x fastest. A
    /// plane of the wrong length is a caller's bug.
    pub fn push_plane(&mut self, plane: &[u8]) {
        assert_eq!(plane.len(), self.nx * self.ny, "plane length");
        let width = self.nx + 2 * BORDER;
        let slot = &mut self.planes[self.oldest];
        for (y, row) in plane.chunks_exact(self.nx).enumerate() {
            let start = (y + BORDER) * width + BORDER;
            slot[start..start + self.nx].copy_from_slice(row);
        }
        self.oldest = (self.oldest + 1) % PLANES;
    }

    /// Take a plane of zeros: the border beyond the first or last plane.
    pub fn push_zero_plane(&mut self) {
        self.planes[self.oldest].fill(0);
        self.oldest = (self.oldest + 1) % PLANES;
    }

    /// The window over the five buffered planes, centred on the middle one
    /// (the plane that arrived two pushes earlier).
    pub fn window(&self) -> WideWindow<'_> {
        WideWindow::new(
            std::array::from_fn(|k| &self.planes[(self.oldest + k) % PLANES][..]),
            [self.nx, self.ny],
        )
    }
}

/// Stream planes `planes.start − 2 ..= planes.end + 1` of `volume` (zero
/// planes outside the grid, cut-away voxels as zero) through a fresh wide
/// plane buffer, calling `each(z, window)` for every centre plane z in
/// `planes`, in order: one processing element's slab with its two border
/// planes each side. Precondition: `planes` lies within `0..nz`.
pub fn stream_slab_wide(
    volume: &Volume,
    planes: Range<usize>,
    cut: Option<&CutAway>,
    mut each: impl FnMut(usize, &WideWindow<'_>),
) {
    let [nx, ny, _] = volume.dims();
    if planes.is_empty() {
        return;
    }
    let mut buffer = WidePlaneBuffer::new(nx, ny);
    let cut = cut.filter(|c| c.is_active());
    let mut scratch = Vec::new();
    let mut push =
        |buffer: &mut WidePlaneBuffer, z: isize| match streamed_plane(volume, cut, z, &mut scratch)
        {
            Some(plane) => buffer.push_plane(plane),
            None => buffer.push_zero_plane(),
        };
    let first = planes.start as isize;
    for z in first - 2..first + 2 {
        push(&mut buffer, z);
    }
    for z in planes {
        push(&mut buffer, z as isize + 2);
        each(z, &buffer.window());
    }
}

/// The separable estimators plane by plane, for streams that need every
/// voxel's gradient (the compositing pass's classification, the gradient
/// field): as each plane arrives, its scanline pass (the derivative and the
/// smoothing of five voxels along x) and its row pass (across five rows)
/// are computed once, giving three filtered planes — `DxSy`, `SxDy`,
/// `SxSy`; the ring keeps five of them, and a voxel's gradient is the
/// five-tap sums across planes: G_x = Σ s(k)·DxSy, G_y = Σ s(k)·SxDy, G_z =
/// Σ d(k)·SxSy. About 40 multiply-adds a voxel instead of the 5×5×5
/// window's 350, and the same integers (addition is exact), which the tests
/// hold equal to [`WideWindow::separable`].
#[derive(Clone, Debug)]
pub struct FilteredPlanes {
    nx: usize,
    ny: usize,
    kernel: Kernel,
    /// Per slot: DxSy, SxDy, SxSy, each `nx·ny`.
    filtered: [[Vec<i32>; 3]; PLANES],
    /// The scanline pass of the arriving plane: Dx and Sx over `ny + 4` rows.
    dx: Vec<i32>,
    sx: Vec<i32>,
    oldest: usize,
}

impl FilteredPlanes {
    pub fn new(nx: usize, ny: usize, kernel: Kernel) -> Self {
        let plane = nx * ny;
        FilteredPlanes {
            nx,
            ny,
            kernel,
            filtered: std::array::from_fn(|_| std::array::from_fn(|_| vec![0; plane])),
            dx: vec![0; nx * (ny + 2 * BORDER)],
            sx: vec![0; nx * (ny + 2 * BORDER)],
            oldest: 0,
        }
    }

    /// Filter the next plane, given zero-bordered (`nx + 4` by `ny + 4`),
    /// at the renderer's vector level ([`CpuLevel::current`]).
    pub fn push_padded(&mut self, padded: &[u8]) {
        self.push_padded_at(CpuLevel::current(), padded);
    }

    /// [`FilteredPlanes::push_padded`] at `level` (at most what the CPU
    /// runs; a higher one runs the best available). Every level computes
    /// the same integers: the sums are exact, only the width of the lanes
    /// differs.
    pub fn push_padded_at(&mut self, level: CpuLevel, padded: &[u8]) {
        crate::simd::vectorised(
            level,
            #[inline(always)]
            || self.filter(padded),
        );
        self.oldest = (self.oldest + 1) % PLANES;
    }

    /// The two passes into the oldest slot, written as zips of equal
    /// slices so that each target feature's build vectorises them over x.
    #[inline(always)]
    fn filter(&mut self, padded: &[u8]) {
        let (nx, ny) = (self.nx, self.ny);
        let w = nx + 2 * BORDER;
        let (d, s) = (self.kernel.derivative, self.kernel.smoothing);
        // The scanline pass over every padded row.
        for ((row, dx), sx) in padded
            .chunks_exact(w)
            .take(ny + 2 * BORDER)
            .zip(self.dx.chunks_exact_mut(nx))
            .zip(self.sx.chunks_exact_mut(nx))
        {
            let v: [&[u8]; 5] = std::array::from_fn(|t| &row[t..t + nx]);
            for (x, (dx, sx)) in dx.iter_mut().zip(sx.iter_mut()).enumerate() {
                let v = |t: usize| v[t][x] as i32;
                *dx = d[3] * (v(3) - v(1)) + d[4] * (v(4) - v(0));
                *sx = s[2] * v(2) + s[1] * (v(1) + v(3)) + s[0] * (v(0) + v(4));
            }
        }
        // The row pass into the oldest slot.
        let (dxs, sxs) = (&self.dx, &self.sx);
        let [dx_sy, sx_dy, sx_sy] = &mut self.filtered[self.oldest];
        fn rows(a: &[i32], y: usize, nx: usize) -> [&[i32]; 5] {
            std::array::from_fn(|j| &a[(y + j) * nx..][..nx])
        }
        for (y, ((a, b), c)) in dx_sy
            .chunks_exact_mut(nx)
            .zip(sx_dy.chunks_exact_mut(nx))
            .zip(sx_sy.chunks_exact_mut(nx))
            .take(ny)
            .enumerate()
        {
            let [d0, d1, d2, d3, d4] = rows(dxs, y, nx);
            let [s0, s1, s2, s3, s4] = rows(sxs, y, nx);
            for x in 0..nx {
                a[x] = s[2] * d2[x] + s[1] * (d1[x] + d3[x]) + s[0] * (d0[x] + d4[x]);
                b[x] = d[3] * (s3[x] - s1[x]) + d[4] * (s4[x] - s0[x]);
                c[x] = s[2] * s2[x] + s[1] * (s1[x] + s3[x]) + s[0] * (s0[x] + s4[x]);
            }
        }
    }

    /// A plane of zeros (beyond the grid): all its sums are zero.
    pub fn push_zero(&mut self) {
        for f in &mut self.filtered[self.oldest] {
            f.fill(0);
        }
        self.oldest = (self.oldest + 1) % PLANES;
    }

    /// The gradient of voxel i (`x + nx·y`) of the centre plane (the plane
    /// pushed two pushes earlier), rounded to the output register.
    #[inline(always)]
    pub fn gradient(&self, i: usize) -> [i32; 3] {
        let (d, s) = (&self.kernel.derivative, &self.kernel.smoothing);
        let slot = |k: usize| &self.filtered[(self.oldest + k) % PLANES];
        let mut g = [0i32; 3];
        for k in 0..PLANES {
            let [a, b, c] = slot(k);
            g[0] += s[k] * a[i];
            g[1] += s[k] * b[i];
            g[2] += d[k] * c[i];
        }
        self.kernel.round(g)
    }
}

/// [`stream_slab_wide`] with the plane-by-plane separable sums: `each(z,
/// window, filtered)`, the window for the grey values and `filtered` for
/// every voxel's gradient.
pub fn stream_slab_filtered(
    volume: &Volume,
    planes: Range<usize>,
    cut: Option<&CutAway>,
    kernel: Kernel,
    mut each: impl FnMut(usize, &WideWindow<'_>, &FilteredPlanes),
) {
    let [nx, ny, _] = volume.dims();
    if planes.is_empty() {
        return;
    }
    let mut buffer = WidePlaneBuffer::new(nx, ny);
    let mut filtered = FilteredPlanes::new(nx, ny, kernel);
    let cut = cut.filter(|c| c.is_active());
    let mut scratch = Vec::new();
    let mut push = |buffer: &mut WidePlaneBuffer, filtered: &mut FilteredPlanes, z: isize| {
        match streamed_plane(volume, cut, z, &mut scratch) {
            Some(plane) => {
                buffer.push_plane(plane);
                // The plane just pushed is the newest of the window's five.
                filtered.push_padded(buffer.window().planes[PLANES - 1]);
            }
            None => {
                buffer.push_zero_plane();
                filtered.push_zero();
            }
        }
    };
    let first = planes.start as isize;
    for z in first - 2..first + 2 {
        push(&mut buffer, &mut filtered, z);
    }
    for z in planes {
        push(&mut buffer, &mut filtered, z as isize + 2);
        each(z, &buffer.window(), &filtered);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_is_centred_two_pushes_late_with_a_zero_border_two_deep() {
        let v =
            Volume::from_fn([3, 2, 6], [1.0; 3], |x, y, z| (1 + x + 3 * y + 6 * z) as u8).unwrap();
        let mut seen = Vec::new();
        stream_slab_wide(&v, 1..5, None, |z, w| {
            for dz in -2isize..=2 {
                for y in -2isize..4 {
                    for x in -2isize..5 {
                        let want = v.get_signed(x as i64, y as i64, z as i64 + dz as i64);
                        assert_eq!(w.voxel([x, y, dz]), want.unwrap_or(0), "{x},{y},{z}+{dz}");
                    }
                }
            }
            assert_eq!(w.centre_row(1), &v.plane(z)[3..6]);
            seen.push(z);
        });
        assert_eq!(seen, vec![1, 2, 3, 4]);
    }

    #[test]
    fn every_vector_level_filters_the_same_integers() {
        use crate::GradientEstimator;
        // Widths around the lane counts (4, 8, 16 i32s) and their tails.
        for (seed, [nx, ny]) in [
            (1, [1, 1]),
            (2, [7, 3]),
            (3, [16, 5]),
            (4, [33, 9]),
            (5, [70, 4]),
        ] {
            let v = crate::test_support::random_volume([nx + 4, ny + 4, 1], seed);
            let padded = v.plane(0);
            for e in [GradientEstimator::Farid5, GradientEstimator::Binomial5] {
                let mut reference = FilteredPlanes::new(nx, ny, e.kernel());
                reference.push_padded_at(CpuLevel::Scalar, padded);
                for level in CpuLevel::available() {
                    let mut f = FilteredPlanes::new(nx, ny, e.kernel());
                    f.push_padded_at(level, padded);
                    assert_eq!(f.filtered, reference.filtered, "{level:?} {e} {nx}x{ny}");
                    assert!(f.filtered[0].iter().all(|p| p.len() == nx * ny));
                }
                // And the reference is the direct sum: voxel (x, y)'s DxSy.
                let (d, s) = (e.kernel().derivative, e.kernel().smoothing);
                for y in 0..ny {
                    for x in 0..nx {
                        let mut want = 0;
                        for j in 0..5 {
                            for t in 0..5 {
                                want += s[j] * d[t] * padded[(y + j) * (nx + 4) + x + t] as i32;
                            }
                        }
                        assert_eq!(reference.filtered[0][0][y * nx + x], want, "{e} ({x}, {y})");
                    }
                }
            }
        }
    }

    #[test]
    fn the_filtered_planes_give_the_windows_gradients_bit_for_bit() {
        use crate::cut_away::{Cut, CutShows};
        use crate::GradientEstimator;
        let cut = CutAway::new(
            &[Cut::parse("halfspace:1,-1,1,6").unwrap()],
            CutShows::Surface,
        )
        .unwrap();
        for (seed, dims) in [
            (1, [9, 7, 8]),
            (2, [1, 1, 1]),
            (3, [3, 12, 2]),
            (4, [17, 2, 5]),
        ] {
            let v = crate::test_support::random_volume(dims, seed);
            for e in [
                GradientEstimator::Binomial5,
                GradientEstimator::Farid5,
                GradientEstimator::Gaussian5 {
                    sigma_hundredths: 200,
                },
            ] {
                let k = e.kernel();
                for cut in [None, Some(&cut)] {
                    let mut windows = Vec::new();
                    stream_slab_wide(&v, 0..dims[2], cut, |z, w| {
                        for y in 0..dims[1] {
                            for x in 0..dims[0] {
                                windows.push((z, w.separable(w.padded_index(x, y), &k)));
                            }
                        }
                    });
                    let mut filtered = Vec::new();
                    for start in [0, dims[2] / 2] {
                        stream_slab_filtered(&v, start..dims[2], cut, k, |z, w, f| {
                            assert_eq!(
                                w.centre_row(0),
                                &v.plane(z)[..dims[0]]
                                    .iter()
                                    .enumerate()
                                    .map(|(x, &g)| if cut.is_some_and(|c| c.removes(x, 0, z)) {
                                        0
                                    } else {
                                        g
                                    })
                                    .collect::<Vec<_>>()[..]
                            );
                            for i in 0..dims[0] * dims[1] {
                                filtered.push((z, f.gradient(i)));
                            }
                        });
                    }
                    let n = windows.len();
                    assert_eq!(&filtered[..n], &windows[..], "{e} {dims:?}");
                    assert_eq!(
                        &filtered[n..],
                        &windows[n - filtered[n..].len()..],
                        "{e} {dims:?} second slab"
                    );
                }
            }
        }
    }
}
