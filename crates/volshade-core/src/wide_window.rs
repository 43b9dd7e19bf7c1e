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
    let [nx, ny, nz] = volume.dims();
    if planes.is_empty() {
        return;
    }
    let mut buffer = WidePlaneBuffer::new(nx, ny);
    let cut = cut.filter(|c| c.is_active());
    let mut scratch = Vec::new();
    let mut push = |buffer: &mut WidePlaneBuffer, z: isize| {
        if z >= 0 && (z as usize) < nz {
            let plane = volume.plane(z as usize);
            match cut {
                Some(c) => {
                    c.cut_plane(plane, [nx, ny], z as usize, &mut scratch);
                    buffer.push_plane(&scratch)
                }
                None => buffer.push_plane(plane),
            }
        } else {
            buffer.push_zero_plane();
        }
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
}
