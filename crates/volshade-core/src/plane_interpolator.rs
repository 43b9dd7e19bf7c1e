//! The plane interpolator: planes inserted between the stored ones along a
//! coarse axis, so that a thick-slice scan is rendered at its in-plane
//! resolution.
//!
//! The base image's pixel follows the voxel cell's longest diagonal (a
//! footprint must cover the cell), so a 0.86 × 0.86 × 7 mm series would
//! otherwise be drawn on a grid of 7 mm pixels in every direction. With
//! `k − 1` planes inserted between each stored pair along the coarse axis,
//! the cell is `k` times thinner there, and every later stage — the plane
//! buffer, the estimators, the table, the projection — works on the finer
//! grid unchanged: it is the stream the paper's element would see if the
//! scanner had delivered thinner slices.
//!
//! Linear interpolation in integers: inserted plane j of k between stored
//! grey values a and b holds ⌊(a·(k − j) + b·j + ⌊k/2⌋) / k⌋, a function
//! of the two planes alone, so the bytes do not depend on how the planes
//! are shared among the processing elements. The stored planes pass
//! unchanged (j = 0). In hardware the interpolator is a plane of delay
//! ahead of the plane buffer, an adder and a multiplier per voxel of
//! bandwidth, and a divider by k (a multiplier by a constant reciprocal
//! when k is fixed for a frame): see ARCHITECTURE.md.

use crate::error::Error;
use crate::processing_elements;
use crate::volume::{check_dimensions, Volume};

/// Whether planes are inserted along a coarse axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Interpolation {
    /// Render the stored grid as it is.
    None,
    /// Insert linearly interpolated planes along the coarsest axis when its
    /// spacing exceeds 1.5 × the finest (the default).
    #[default]
    Linear,
    /// The same planes by Catmull–Rom cubic convolution of four stored
    /// planes: smoother curvature across the slices, at three more planes
    /// of buffering.
    Cubic,
}

impl Interpolation {
    pub fn name(self) -> &'static str {
        match self {
            Interpolation::None => "none",
            Interpolation::Linear => "linear",
            Interpolation::Cubic => "cubic",
        }
    }
}

/// How an inserted plane is made from the stored ones.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// From the two stored planes around it.
    Linear,
    /// From the four nearest stored planes (Catmull–Rom; the first and last
    /// stored planes repeat beyond the volume's ends).
    Cubic,
}

/// A spacing ratio up to this renders the stored grid.
pub const MIN_RATIO: f64 = 1.5;
/// At most this many planes per stored plane.
pub const MAX_FACTOR: usize = 16;

/// The planes a frame inserts: along `axis`, `factor` planes per stored
/// step (factor − 1 of them new).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Resample {
    pub axis: usize,
    pub factor: usize,
    pub kernel: Kernel,
}

/// Most voxels a grid with inserted planes may hold (2²⁸: 256 MB of
/// samples, and what the stages keep per voxel on top).
pub const MAX_GRID_VOXELS: u64 = 1 << 28;

impl Resample {
    /// The planes per slice the spacing asks (the coarsest axis's ratio to
    /// the finest, whole, at most `MAX_FACTOR`), if it asks for any; the
    /// plan may insert fewer ([`Resample::decide`]).
    pub fn asked(dims: [usize; 3], spacing: [f64; 3]) -> Option<usize> {
        let finest = spacing.iter().cloned().fold(f64::INFINITY, f64::min);
        let axis = (0..3).max_by(|&a, &b| spacing[a].total_cmp(&spacing[b]))?;
        let ratio = spacing[axis] / finest;
        (ratio > MIN_RATIO && dims[axis] >= 2)
            .then(|| (ratio.round() as usize).clamp(2, MAX_FACTOR))
    }

    /// The resampling `interpolation` asks of a grid of `dims` and
    /// `spacing`, if any: the coarsest axis, a whole factor near its ratio
    /// to the finest spacing, cut so the grid stays within the volume limits
    /// and within [`MAX_GRID_VOXELS`] (the stages' buffers grow with the
    /// grid: a small file declaring thin planes and thick slices must not
    /// ask for gigabytes).
    pub fn decide(
        interpolation: Interpolation,
        dims: [usize; 3],
        spacing: [f64; 3],
    ) -> Option<Resample> {
        Self::decide_within(interpolation, dims, spacing, MAX_GRID_VOXELS)
    }

    /// [`Resample::decide`] with the grid held within `max_voxels` (a
    /// composite frame's runs bound it further: `frame_plan`).
    pub fn decide_within(
        interpolation: Interpolation,
        dims: [usize; 3],
        spacing: [f64; 3],
        max_voxels: u64,
    ) -> Option<Resample> {
        let kernel = match interpolation {
            Interpolation::None => return None,
            Interpolation::Linear => Kernel::Linear,
            Interpolation::Cubic => Kernel::Cubic,
        };
        let finest = spacing.iter().cloned().fold(f64::INFINITY, f64::min);
        let axis = (0..3).max_by(|&a, &b| spacing[a].total_cmp(&spacing[b]))?;
        let ratio = spacing[axis] / finest;
        if ratio <= MIN_RATIO || dims[axis] < 2 {
            return None;
        }
        let mut factor = (ratio.round() as usize).clamp(2, MAX_FACTOR);
        let too_big = |factor: usize| {
            let grid = Resample {
                axis,
                factor,
                kernel,
            }
            .dims(dims);
            check_dimensions(grid).is_err()
                || grid.iter().map(|&d| d as u64).product::<u64>() > max_voxels.min(MAX_GRID_VOXELS)
        };
        while factor > 1 && too_big(factor) {
            factor -= 1;
        }
        (factor > 1).then_some(Resample {
            axis,
            factor,
            kernel,
        })
    }

    /// The dimensions of the resampled grid.
    pub fn dims(&self, mut dims: [usize; 3]) -> [usize; 3] {
        dims[self.axis] = (dims[self.axis] - 1) * self.factor + 1;
        dims
    }

    /// The spacing of the resampled grid.
    pub fn spacing(&self, mut spacing: [f64; 3]) -> [f64; 3] {
        spacing[self.axis] /= self.factor as f64;
        spacing
    }

    /// A coordinate along the axis on the resampled grid, from the stored one.
    pub fn scale(&self, p: [f64; 3]) -> [f64; 3] {
        let mut p = p;
        p[self.axis] *= self.factor as f64;
        p
    }

    /// The resampled volume: stored planes kept, planes between them
    /// interpolated, on `threads` processing elements.
    pub fn apply(&self, volume: &Volume, threads: usize) -> Result<Volume, Error> {
        let planes = 0..self.dims(volume.dims())[2];
        self.apply_planes(volume, planes, threads)
    }

    /// Planes `planes` of the resampled grid alone, as a [`Volume::slab`]
    /// (all of them: the whole grid), from a volume or a slab holding the
    /// stored planes they blend (a processing element in a process of its
    /// own: see `sort_last`).
    pub fn apply_planes(
        &self,
        volume: &Volume,
        planes: std::ops::Range<usize>,
        threads: usize,
    ) -> Result<Volume, Error> {
        let dims = volume.dims();
        let out_dims = self.dims(dims);
        check_dimensions(out_dims)?;
        if planes.start >= planes.end || planes.end > out_dims[2] {
            return Err(Error::Planes {
                planes,
                nz: out_dims[2],
            });
        }
        let out = if self.kernel == Kernel::Cubic {
            self.apply_cubic(volume, out_dims, planes.clone(), threads)
        } else {
            self.apply_linear(volume, out_dims, planes.clone(), threads)
        };
        if planes == (0..out_dims[2]) {
            Volume::new(out_dims, self.spacing(volume.spacing()), out)
        } else {
            Volume::slab(out_dims, self.spacing(volume.spacing()), planes, out)
        }
    }

    /// Linear blends, in integers.
    fn apply_linear(
        &self,
        volume: &Volume,
        out_dims: [usize; 3],
        out_planes: std::ops::Range<usize>,
        threads: usize,
    ) -> Vec<u8> {
        let dims = volume.dims();
        let k = self.factor;
        // Strides of the stored volume: x fastest.
        let stride = [1, dims[0], dims[0] * dims[1]];
        let (axis, step) = (self.axis, stride[self.axis]);
        let plane = out_dims[0] * out_dims[1];
        let mut out = vec![0u8; plane * out_planes.len()];
        // n / k for every blend n (at most 255 · k + k / 2): a table, so the
        // loops below are a multiply-add and a load a voxel.
        let quotient: Vec<u8> = (0..=255 * k + k / 2).map(|n| (n / k) as u8).collect();
        let blend =
            |a: u8, b: u8, j: usize| quotient[a as usize * (k - j) + b as usize * j + k / 2];
        let planes = numbered_planes(&mut out, plane, out_planes.start);
        processing_elements::for_each(threads, planes, |(z, plane)| {
            if axis == 2 {
                // Thick slices: whole planes, copied or blended.
                let (stored, j) = (z / k, z % k);
                let a = volume.plane(stored);
                if j == 0 {
                    plane.copy_from_slice(a);
                } else {
                    let b = volume.plane(stored + 1);
                    for ((o, &a), &b) in plane.iter_mut().zip(a).zip(b) {
                        *o = blend(a, b, j);
                    }
                }
                return;
            }
            // Along x or y: within the plane.
            let src = volume.plane(z);
            for y in 0..out_dims[1] {
                for x in 0..out_dims[0] {
                    let q = [x, y, z];
                    let (stored, j) = (q[axis] / k, q[axis] % k);
                    let mut p = q;
                    p[axis] = stored;
                    let i = p[0] + stride[1] * p[1];
                    plane[x + out_dims[0] * y] = if j == 0 {
                        src[i]
                    } else {
                        blend(src[i], src[i + step], j)
                    };
                }
            }
        });
        out
    }

    /// Catmull–Rom in integers. At t = j/k the weights of the stored planes
    /// s − 1, s, s + 1, s + 2, times 2k³, are
    /// −j³ + 2j²k − jk², 3j³ − 5j²k + 2k³, −3j³ + 4j²k + jk², j³ − j²k
    /// (they sum to 2k³); the value is the weighted sum divided by 2k³,
    /// rounded half up and clamped to 0..=255. Stored planes pass as they are.
    fn apply_cubic(
        &self,
        volume: &Volume,
        out_dims: [usize; 3],
        out_planes: std::ops::Range<usize>,
        threads: usize,
    ) -> Vec<u8> {
        let dims = volume.dims();
        let k = self.factor as i64;
        let (k2, k3) = (k * k, k * k * k);
        let weights: Vec<[i64; 4]> = (0..k)
            .map(|j| {
                let (j2, j3) = (j * j, j * j * j);
                [
                    -j3 + 2 * j2 * k - j * k2,
                    3 * j3 - 5 * j2 * k + 2 * k3,
                    -3 * j3 + 4 * j2 * k + j * k2,
                    j3 - j2 * k,
                ]
            })
            .collect();
        let denominator = 2 * k3;
        let last = dims[self.axis] - 1;
        let stride = [1, dims[0], dims[0] * dims[1]];
        let (axis, factor) = (self.axis, self.factor);
        let plane = out_dims[0] * out_dims[1];
        let mut out = vec![0u8; plane * out_planes.len()];
        let planes = numbered_planes(&mut out, plane, out_planes.start);
        let blend = |w: &[i64; 4], p: [u8; 4]| {
            let sum: i64 = (0..4).map(|t| w[t] * p[t] as i64).sum();
            (sum + k3).div_euclid(denominator).clamp(0, 255) as u8
        };
        processing_elements::for_each(threads, planes, |(z, plane)| {
            if axis == 2 {
                // Thick slices: whole planes, copied or blended from four.
                let (stored, j) = (z / factor, z % factor);
                if j == 0 {
                    plane.copy_from_slice(volume.plane(stored));
                    return;
                }
                let [a, b, c, d] = [
                    stored.saturating_sub(1),
                    stored,
                    (stored + 1).min(last),
                    (stored + 2).min(last),
                ]
                .map(|t| volume.plane(t));
                let w = &weights[j];
                for (i, o) in plane.iter_mut().enumerate() {
                    *o = blend(w, [a[i], b[i], c[i], d[i]]);
                }
                return;
            }
            // Along x or y: within the plane.
            let src = volume.plane(z);
            for y in 0..out_dims[1] {
                for x in 0..out_dims[0] {
                    let q = [x, y, z];
                    let (stored, j) = (q[axis] / factor, q[axis] % factor);
                    let mut p = q;
                    p[axis] = stored;
                    let at = |c: usize| {
                        let mut p = p;
                        p[axis] = c;
                        src[p[0] + stride[1] * p[1]]
                    };
                    plane[x + out_dims[0] * y] = if j == 0 {
                        at(stored)
                    } else {
                        let taps = [
                            stored.saturating_sub(1),
                            stored,
                            (stored + 1).min(last),
                            (stored + 2).min(last),
                        ];
                        blend(&weights[j], taps.map(at))
                    };
                }
            }
        });
        out
    }
}

/// The planes of `out` (`plane` bytes each) with their grid indices from `first`.
fn numbered_planes(out: &mut [u8], plane: usize, first: usize) -> Vec<(usize, &mut [u8])> {
    out.chunks_mut(plane)
        .enumerate()
        .map(|(k, p)| (first + k, p))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_that_would_pass_the_budget_gets_fewer_planes_and_says_what_was_asked() {
        // A small file may declare 1024 × 1024 × 64 with 16 mm slices:
        // sixteen planes a slice would make a 1 G voxel grid.
        let (dims, spacing) = ([1024, 1024, 64], [1.0, 1.0, 16.0]);
        assert_eq!(Resample::asked(dims, spacing), Some(16));
        let r = Resample::decide(Interpolation::Linear, dims, spacing).unwrap();
        let grid: u64 = r.dims(dims).iter().map(|&d| d as u64).product();
        assert!(grid <= MAX_GRID_VOXELS, "{grid}");
        assert_eq!(r.factor, 4, "the largest factor within the budget");
        // Within the budget the spacing's factor stands.
        let r = Resample::decide(Interpolation::Linear, [256, 256, 20], [1.0, 1.0, 8.0]).unwrap();
        assert_eq!(
            (r.factor, Resample::asked([256, 256, 20], [1.0, 1.0, 8.0])),
            (8, Some(8))
        );
    }

    #[test]
    fn only_a_coarse_axis_is_resampled_and_by_a_whole_factor() {
        let d = [256, 256, 20];
        assert_eq!(
            Resample::decide(Interpolation::Linear, d, [0.86, 0.86, 6.97]),
            Some(Resample {
                axis: 2,
                factor: 8,
                kernel: Kernel::Linear
            })
        );
        assert_eq!(
            Resample::decide(Interpolation::Linear, d, [1.0, 1.0, 1.4]),
            None
        );
        assert_eq!(
            Resample::decide(Interpolation::None, d, [0.86, 0.86, 6.97]),
            None
        );
        assert_eq!(
            Resample::decide(Interpolation::Linear, [30, 40, 50], [3.0, 1.0, 1.0]),
            Some(Resample {
                axis: 0,
                factor: 3,
                kernel: Kernel::Linear
            })
        );
        // Never more than 16 planes a step, and never past the grid budget.
        assert_eq!(
            Resample::decide(Interpolation::Linear, d, [1.0, 1.0, 100.0])
                .unwrap()
                .factor,
            16
        );
        let huge =
            Resample::decide(Interpolation::Linear, [1024, 1024, 60], [1.0, 1.0, 8.0]).unwrap();
        assert!(check_dimensions(huge.dims([1024, 1024, 60])).is_ok());
        assert!((2..8).contains(&huge.factor), "{huge:?}");
        // No factor fits (the stored grid alone is past the budget): the
        // stored grid.
        assert_eq!(
            Resample::decide(Interpolation::Linear, [4096, 4096, 200], [1.0, 1.0, 8.0]),
            None
        );
    }

    #[test]
    fn stored_planes_pass_and_inserted_ones_are_the_integer_blend() {
        let v = crate::test_support::random_volume([5, 4, 3], 9)
            .with_spacing([1.0, 1.0, 3.0])
            .unwrap();
        let r = Resample {
            axis: 2,
            factor: 3,
            kernel: Kernel::Linear,
        };
        let out = r.apply(&v, 1).unwrap();
        assert_eq!(out.dims(), [5, 4, 7]);
        assert_eq!(out.spacing(), [1.0, 1.0, 1.0]);
        for z in 0..7 {
            for y in 0..4 {
                for x in 0..5 {
                    let (s, j) = (z / 3, z % 3);
                    let a = v.get(x, y, s).unwrap() as usize;
                    let want = if j == 0 {
                        a
                    } else {
                        let b = v.get(x, y, s + 1).unwrap() as usize;
                        (a * (3 - j) + b * j + 1) / 3
                    };
                    assert_eq!(out.get(x, y, z).unwrap() as usize, want, "{x},{y},{z}");
                }
            }
        }
        // Along x too, and the same bytes on any number of threads.
        let vx = v.with_spacing([4.0, 1.0, 1.0]).unwrap();
        let rx = Resample::decide(Interpolation::Linear, vx.dims(), vx.spacing()).unwrap();
        assert_eq!(
            rx,
            Resample {
                axis: 0,
                factor: 4,
                kernel: Kernel::Linear
            }
        );
        let one = rx.apply(&vx, 1).unwrap();
        assert_eq!(one.dims(), [17, 4, 3]);
        assert_eq!(one, rx.apply(&vx, 5).unwrap());
        assert_eq!(one.get(4, 2, 1), vx.get(1, 2, 1));
    }

    #[test]
    fn cubic_planes_are_catmull_rom_and_keep_the_stored_planes() {
        let v = crate::test_support::random_volume([6, 5, 5], 3)
            .with_spacing([1.0, 1.0, 4.0])
            .unwrap();
        let r = Resample::decide(Interpolation::Cubic, v.dims(), v.spacing()).unwrap();
        assert_eq!((r.axis, r.factor, r.kernel), (2, 4, Kernel::Cubic));
        let out = r.apply(&v, 1).unwrap();
        assert_eq!(out.dims(), [6, 5, 17]);
        // Double-precision Catmull–Rom, ends repeated.
        let cr = |p: [f64; 4], t: f64| {
            0.5 * (2.0 * p[1]
                + (-p[0] + p[2]) * t
                + (2.0 * p[0] - 5.0 * p[1] + 4.0 * p[2] - p[3]) * t * t
                + (-p[0] + 3.0 * p[1] - 3.0 * p[2] + p[3]) * t * t * t)
        };
        for z in 0..17 {
            for y in 0..5 {
                for x in 0..6 {
                    let (s, j) = (z / 4, z % 4);
                    let got = out.get(x, y, z).unwrap() as f64;
                    let g = |c: i64| v.get(x, y, c.clamp(0, 4) as usize).unwrap() as f64;
                    let s = s as i64;
                    let want = if j == 0 {
                        g(s)
                    } else {
                        cr([g(s - 1), g(s), g(s + 1), g(s + 2)], j as f64 / 4.0).clamp(0.0, 255.0)
                    };
                    assert!(
                        (got - want).abs() <= 0.5 + 1e-9,
                        "{x},{y},{z}: {got} vs {want}"
                    );
                }
            }
        }
        // A straight ramp stays straight; threads change no byte.
        let ramp = Volume::from_fn([2, 2, 6], [1.0, 1.0, 3.0], |_, _, z| 30 * z as u8).unwrap();
        let rr = Resample::decide(Interpolation::Cubic, ramp.dims(), ramp.spacing()).unwrap();
        let line = rr.apply(&ramp, 3).unwrap();
        for z in 3..13 {
            assert_eq!(line.get(0, 0, z).unwrap(), 10 * z as u8, "z {z}");
        }
        assert_eq!(out, r.apply(&v, 4).unwrap());
    }
}
