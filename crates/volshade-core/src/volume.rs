//! The volume: a 3-D grid of 8-bit grey values with a voxel spacing.
//!
//! Voxels are stored as the paper streams them: plane by plane (z), each plane
//! scanline by scanline (y), each scanline voxel by voxel (x fastest). The
//! linear *stream index* of voxel (x, y, z) is `x + nx·(y + ny·z)`; the control
//! unit uses it to break depth ties, so it is part of the image definition.
//!
//! Spacing is in millimetres (or any one length unit) per voxel along x, y, z.
//! The rotation subsystem scales by it so anisotropic voxels keep their
//! physical shape, and the shading table absorbs it so that the integer
//! gradient hardware stays unchanged (see `shading_table`).

use crate::error::Error;

/// The largest extent along any axis: 16-bit dimension registers.
pub const MAX_DIMENSION: usize = 65_535;
/// The largest voxel count (a TiB of 8-bit voxels; memory and the
/// readers' byte limits bound it first). The hardware's stream index is a
/// 32-bit register; past 2³² voxels the library recovers a winner's index
/// from its key's low bits (`control_unit::WideIndex`).
pub const MAX_VOXELS: u64 = 1 << 40;

/// A checked triple of dimensions, in voxels.
pub fn check_dimensions(dims: [usize; 3]) -> Result<usize, Error> {
    for (axis, &value) in ['x', 'y', 'z'].iter().zip(dims.iter()) {
        if value == 0 || value > MAX_DIMENSION {
            return Err(Error::Dimension {
                axis: *axis,
                value,
                max: MAX_DIMENSION,
            });
        }
    }
    let count = dims.iter().map(|&d| d as u128).product::<u128>();
    if count > MAX_VOXELS as u128 {
        return Err(Error::TooManyVoxels {
            count,
            max: MAX_VOXELS,
        });
    }
    Ok(count as usize)
}

/// The voxel spacings, in mm, a volume may have: a nanometre to a
/// kilometre. Outside it a spacing is a broken header, not a scan, and the
/// projection's fixed-point scale would underflow or overflow.
pub const SPACING_RANGE: std::ops::RangeInclusive<f64> = 1e-6..=1e6;

/// A checked voxel spacing: each in [`SPACING_RANGE`].
pub fn check_spacing(spacing: [f64; 3]) -> Result<(), Error> {
    for (axis, &value) in ['x', 'y', 'z'].iter().zip(spacing.iter()) {
        if !SPACING_RANGE.contains(&value) {
            return Err(Error::Spacing { axis: *axis, value });
        }
    }
    Ok(())
}

/// A 3-D grid of 8-bit grey values. Construct with [`Volume::new`] or
/// [`Volume::from_fn`]; both validate, so every `Volume` has 1..=65535 voxels
/// per axis and a positive spacing.
#[derive(Clone)]
pub struct Volume {
    dims: [usize; 3],
    spacing: [f64; 3],
    voxels: Voxels,
    /// The first plane held: 0 for a whole volume; a slab's first plane
    /// (see [`Volume::slab`]).
    first_plane: usize,
    /// A colour volume's red, green and blue, each a volume of the same
    /// grid, of which the voxels are the luminance ([`Volume::with_colour`]).
    colour: Option<std::sync::Arc<[Volume; 3]>>,
}

/// Where a volume's bytes live: owned, shared between clones.
#[derive(Clone)]
struct Voxels(std::sync::Arc<Vec<u8>>);

impl Voxels {
    #[inline(always)]
    fn bytes(&self) -> &[u8] {
        &self.0
    }
}

impl PartialEq for Volume {
    fn eq(&self, other: &Self) -> bool {
        self.dims == other.dims
            && self.spacing == other.spacing
            && self.first_plane == other.first_plane
            && self.voxels() == other.voxels()
            && self.colour == other.colour
    }
}

impl std::fmt::Debug for Volume {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Volume")
            .field("dims", &self.dims)
            .field("spacing", &self.spacing)
            .field("voxels", &self.voxel_count())
            .field("planes", &self.held_planes())
            .finish()
    }
}

impl Volume {
    /// A volume from its voxels in stream order (x fastest, then y, then z).
    pub fn new(dims: [usize; 3], spacing: [f64; 3], voxels: Vec<u8>) -> Result<Self, Error> {
        check_dimensions(dims)?;
        Self::slab(dims, spacing, 0..dims[2], voxels)
    }

    /// A slab of a volume: planes `planes` of a grid of `dims` voxels, the
    /// voxels of those planes in stream order. A processing element in
    /// another process (an MPI rank) holds its share of a volume larger
    /// than one memory this way, with the ghost planes its gradient window
    /// reads beyond it. Positions, stream indices and [`Volume::plane`]
    /// stay the whole grid's; reading a plane it does not hold panics.
    pub fn slab(
        dims: [usize; 3],
        spacing: [f64; 3],
        planes: std::ops::Range<usize>,
        voxels: Vec<u8>,
    ) -> Result<Self, Error> {
        check_dimensions(dims)?;
        check_spacing(spacing)?;
        if planes.start >= planes.end || planes.end > dims[2] {
            return Err(Error::Planes {
                planes,
                nz: dims[2],
            });
        }
        let count = dims[0] * dims[1] * planes.len();
        if voxels.len() != count {
            return Err(Error::DataLength {
                expected: count,
                actual: voxels.len(),
            });
        }
        Ok(Volume {
            dims,
            spacing,
            voxels: Voxels(std::sync::Arc::new(voxels)),
            first_plane: planes.start,
            colour: None,
        })
    }

    /// The volume with a colour per voxel: `channels` (red, green, blue)
    /// in stream order, each as many voxels as it holds. Surfaces, MIP and
    /// the gradient keep reading the voxels (the luminance); a composite
    /// takes each voxel's opacity from them and its colour from these.
    pub fn with_colour(mut self, channels: [Vec<u8>; 3]) -> Result<Self, Error> {
        let planes = self.held_planes();
        let [r, g, b] = channels.map(|c| Volume::slab(self.dims, self.spacing, planes.clone(), c));
        self.colour = Some(std::sync::Arc::new([r?, g?, b?]));
        Ok(self)
    }

    /// A colour volume's red, green and blue volumes.
    pub fn colour(&self) -> Option<&[Volume; 3]> {
        self.colour.as_deref()
    }

    /// The voxels' buffer, if no clone of the volume shares it (a colour
    /// volume's channels are dropped): for the next slab read into it.
    pub fn into_voxels(self) -> Option<Vec<u8>> {
        std::sync::Arc::try_unwrap(self.voxels.0).ok()
    }

    /// The planes this volume holds: all of them, or a slab's.
    pub fn held_planes(&self) -> std::ops::Range<usize> {
        let n = (self.dims[0] * self.dims[1]).max(1);
        self.first_plane..self.first_plane + self.voxels().len() / n
    }

    /// Whether every plane is held (not a [`Volume::slab`] of part of them).
    pub fn is_whole(&self) -> bool {
        self.held_planes() == (0..self.dims[2])
    }

    /// A volume whose voxel (x, y, z) is `f(x, y, z)`, filled in stream order.
    pub fn from_fn(
        dims: [usize; 3],
        spacing: [f64; 3],
        mut f: impl FnMut(usize, usize, usize) -> u8,
    ) -> Result<Self, Error> {
        let count = check_dimensions(dims)?;
        check_spacing(spacing)?;
        let mut voxels = Vec::with_capacity(count);
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    voxels.push(f(x, y, z));
                }
            }
        }
        Ok(Volume {
            dims,
            spacing,
            voxels: Voxels(std::sync::Arc::new(voxels)),
            first_plane: 0,
            colour: None,
        })
    }

    /// Voxels along x, y, z.
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }

    /// Millimetres per voxel along x, y, z.
    pub fn spacing(&self) -> [f64; 3] {
        self.spacing
    }

    /// A copy with another spacing.
    pub fn with_spacing(mut self, spacing: [f64; 3]) -> Result<Self, Error> {
        check_spacing(spacing)?;
        self.spacing = spacing;
        if let Some(c) = self.colour.take() {
            let [r, g, b] = (*c).clone().map(|v| v.with_spacing(spacing));
            self.colour = Some(std::sync::Arc::new([r?, g?, b?]));
        }
        Ok(self)
    }

    /// The held voxels in stream order: all of them, or a slab's planes
    /// (from stream index [`Volume::held_offset`]).
    #[inline(always)]
    pub fn voxels(&self) -> &[u8] {
        self.voxels.bytes()
    }

    /// Number of voxels.
    pub fn voxel_count(&self) -> usize {
        self.voxels().len()
    }

    /// One plain read of every voxel, a slab of planes per processing
    /// element, returning the sum of the grey values (the same for any
    /// thread count): the memory limit that a streaming frame, which must
    /// read every voxel too, is measured against.
    pub fn read_pass(&self, threads: usize) -> u64 {
        let [nx, ny, _] = self.dims;
        let slabs = crate::processing_elements::slab_ranges(self.held_planes().len(), threads);
        crate::processing_elements::map(threads, &slabs, |planes| {
            let bytes = &self.voxels()[planes.start * nx * ny..planes.end * nx * ny];
            // Bytes summed in 16-bit lanes of 64-bit words, 128 words at a
            // time (at most 128 · 2 · 255 < 2¹⁶ a lane), then into the total.
            const LANES: u64 = 0x00FF_00FF_00FF_00FF;
            let blocks = bytes.chunks_exact(8 * 128);
            let tail: u64 = blocks.remainder().iter().map(|&b| b as u64).sum();
            blocks.fold(tail, |total, block| {
                let lanes = block.chunks_exact(8).fold(0u64, |lanes, w| {
                    let w = u64::from_le_bytes(w.try_into().expect("8 bytes"));
                    lanes + (w & LANES) + ((w >> 8) & LANES)
                });
                total + (0..4).map(|k| (lanes >> (16 * k)) & 0xFFFF).sum::<u64>()
            })
        })
        .into_iter()
        .sum()
    }

    /// Voxels in one scanline plane: `nx · ny` bytes, x fastest.
    /// Precondition: `z < dims[2]`.
    pub fn plane(&self, z: usize) -> &[u8] {
        let n = self.dims[0] * self.dims[1];
        let z = z - self.first_plane;
        &self.voxels()[z * n..(z + 1) * n]
    }

    /// Where the held voxels start in the stream: `voxels()[i - offset]`
    /// is the voxel of stream index `i` (0 for a whole volume).
    #[inline(always)]
    pub fn held_offset(&self) -> usize {
        self.first_plane * self.dims[0] * self.dims[1]
    }

    /// The grey value at (x, y, z), or `None` outside the grid.
    pub fn get(&self, x: usize, y: usize, z: usize) -> Option<u8> {
        let [nx, ny, nz] = self.dims;
        (x < nx && y < ny && z < nz)
            .then(|| self.voxels()[x + nx * (y + ny * z) - self.held_offset()])
    }

    /// The voxel at a signed position: `None` outside the grid (the sea of
    /// zeros the window reads there, as an option).
    pub fn get_signed(&self, x: i64, y: i64, z: i64) -> Option<u8> {
        let index = |v: i64| usize::try_from(v).ok();
        self.get(index(x)?, index(y)?, index(z)?)
    }

    /// The stream index of (x, y, z).
    pub fn stream_index(&self, x: usize, y: usize, z: usize) -> usize {
        x + self.dims[0] * (y + self.dims[1] * z)
    }

    /// How many voxels hold each grey value.
    pub fn histogram(&self) -> [u64; 256] {
        self.histogram_of(self.held_planes())
    }

    /// [`Volume::histogram`] of some held planes (a processing element's
    /// own planes, without its ghosts).
    pub fn histogram_of(&self, planes: std::ops::Range<usize>) -> [u64; 256] {
        let mut h = [0u64; 256];
        for z in planes {
            for &g in self.plane(z) {
                h[g as usize] += 1;
            }
        }
        h
    }

    /// Otsu's threshold: the grey value T that best splits the histogram into
    /// two classes (below T, and T and above) by maximising the between-class
    /// variance. The default opacity threshold for scans, whose surfaces lie
    /// wherever their tissue contrast puts them. A constant volume gives 128.
    pub fn otsu_threshold(&self) -> u8 {
        otsu_threshold(&self.histogram())
    }

    /// The smallest box of voxel indices, `[low, high]` inclusive, holding
    /// every voxel with grey value ≥ `threshold`; `None` if none is. One
    /// pass, each row cut short once its ends are known.
    pub fn opaque_bounds(&self, threshold: u8) -> Option<[[usize; 3]; 2]> {
        self.opaque_bounds_of(threshold, self.held_planes())
    }

    /// [`Volume::opaque_bounds`] within some held planes.
    pub fn opaque_bounds_of(
        &self,
        threshold: u8,
        planes: std::ops::Range<usize>,
    ) -> Option<[[usize; 3]; 2]> {
        let [nx, ny, _] = self.dims;
        let mut low = [usize::MAX; 3];
        let mut high = [0usize; 3];
        for z in planes {
            let plane = self.plane(z);
            for y in 0..ny {
                let row = &plane[y * nx..][..nx];
                let Some(first) = row.iter().position(|&v| v >= threshold) else {
                    continue;
                };
                let last = row.iter().rposition(|&v| v >= threshold).unwrap_or(first);
                low = [low[0].min(first), low[1].min(y), low[2].min(z)];
                high = [high[0].max(last), high[1].max(y), high[2].max(z)];
            }
        }
        (low[0] != usize::MAX).then_some([low, high])
    }

    /// The physical size of the grid of voxel centres plus one voxel, in mm.
    pub fn physical_extent(&self) -> [f64; 3] {
        [
            self.dims[0] as f64 * self.spacing[0],
            self.dims[1] as f64 * self.spacing[1],
            self.dims[2] as f64 * self.spacing[2],
        ]
    }
}

/// Otsu's threshold of a histogram (see [`Volume::otsu_threshold`]): a
/// histogram summed over processing elements gives the whole volume's.
pub fn otsu_threshold(h: &[u64; 256]) -> u8 {
    let total: f64 = h.iter().map(|&n| n as f64).sum();
    let sum_all: f64 = h
        .iter()
        .enumerate()
        .map(|(g, &n)| g as f64 * n as f64)
        .sum();
    let (mut below, mut sum_below) = (0.0, 0.0);
    let (mut best, mut best_t) = (0.0, 128u8);
    for t in 1..256 {
        below += h[t - 1] as f64;
        sum_below += (t - 1) as f64 * h[t - 1] as f64;
        let above = total - below;
        if below == 0.0 || above == 0.0 {
            continue;
        }
        let (m0, m1) = (sum_below / below, (sum_all - sum_below) / above);
        let between = below * above * (m0 - m1) * (m0 - m1);
        if between > best {
            best = between;
            best_t = t as u8;
        }
    }
    best_t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_read_pass_sums_every_voxel_for_any_thread_count() {
        for dims in [[1, 1, 1], [7, 5, 3], [64, 33, 17], [300, 7, 9]] {
            let v = crate::test_support::random_volume(dims, 4);
            let sum: u64 = v.voxels().iter().map(|&b| b as u64).sum();
            for threads in [1, 2, 3, 8] {
                assert_eq!(v.read_pass(threads), sum, "{dims:?} on {threads}");
            }
        }
    }

    #[test]
    fn opaque_bounds_are_the_smallest_box_of_every_opaque_voxel() {
        let v = Volume::from_fn([9, 7, 5], [1.0; 3], |x, y, z| match (x, y, z) {
            (2, 3, 1) | (6, 1, 3) => 200,
            (4, 5, 2) => 130,
            _ => 40,
        })
        .unwrap();
        assert_eq!(v.opaque_bounds(128), Some([[2, 1, 1], [6, 5, 3]]));
        assert_eq!(v.opaque_bounds(150), Some([[2, 1, 1], [6, 3, 3]]));
        assert_eq!(v.opaque_bounds(0), Some([[0, 0, 0], [8, 6, 4]]));
        assert_eq!(v.opaque_bounds(201), None);
        // The same as the brute force on a random volume.
        let r = crate::test_support::random_volume([17, 11, 13], 9);
        for t in [0u8, 100, 250, 255] {
            let mut want: Option<[[usize; 3]; 2]> = None;
            for z in 0..13 {
                for y in 0..11 {
                    for x in 0..17 {
                        if r.get(x, y, z).unwrap() >= t {
                            let b = want.get_or_insert([[x, y, z], [x, y, z]]);
                            for (k, c) in [x, y, z].into_iter().enumerate() {
                                b[0][k] = b[0][k].min(c);
                                b[1][k] = b[1][k].max(c);
                            }
                        }
                    }
                }
            }
            assert_eq!(r.opaque_bounds(t), want, "threshold {t}");
        }
    }

    #[test]
    fn stream_order_is_x_fastest_then_y_then_z() {
        let v =
            Volume::from_fn([3, 2, 2], [1.0; 3], |x, y, z| (x + 10 * y + 100 * z) as u8).unwrap();
        assert_eq!(&v.voxels()[..4], &[0, 1, 2, 10]);
        assert_eq!(v.plane(1)[0], 100);
        assert_eq!(v.get(2, 1, 1), Some(112));
        assert_eq!(v.get(3, 0, 0), None);
        assert_eq!(v.stream_index(2, 1, 1), 11);
    }

    #[test]
    fn otsu_splits_two_populations_between_them() {
        let v = Volume::from_fn([10, 10, 1], [1.0; 3], |x, _, _| {
            if x < 4 {
                20 + x as u8
            } else {
                200 + x as u8
            }
        })
        .unwrap();
        let t = v.otsu_threshold();
        assert!((24..=204).contains(&t), "{t}");
        let flat = Volume::from_fn([3, 3, 3], [1.0; 3], |_, _, _| 7).unwrap();
        assert_eq!(flat.otsu_threshold(), 128);
        assert_eq!(v.histogram()[20], 10);
    }

    #[test]
    fn refuses_empty_huge_and_mismatched_volumes() {
        assert!(matches!(
            Volume::new([0, 4, 4], [1.0; 3], vec![]),
            Err(Error::Dimension {
                axis: 'x',
                value: 0,
                ..
            })
        ));
        // Past 2³² voxels is a volume; past 2⁴⁰ is not.
        assert_eq!(
            check_dimensions([65_535, 65_535, 2]),
            Ok(65_535 * 65_535 * 2)
        );
        assert!(matches!(
            check_dimensions([65_535, 65_535, 65_535]),
            Err(Error::TooManyVoxels { .. })
        ));
        assert!(matches!(
            Volume::new([2, 2, 2], [1.0; 3], vec![0; 7]),
            Err(Error::DataLength {
                expected: 8,
                actual: 7
            })
        ));
        assert!(matches!(
            Volume::new([1, 1, 1], [1.0, -1.0, 1.0], vec![0]),
            Err(Error::Spacing { axis: 'y', .. })
        ));
        let msg = check_dimensions([70_000, 1, 1]).unwrap_err().to_string();
        assert_eq!(
            msg,
            "volume dimension x is 70000; each dimension must be 1..=65535"
        );
    }
}
