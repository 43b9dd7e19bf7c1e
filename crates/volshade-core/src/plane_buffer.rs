//! The plane buffer (section 5): the memory that lets every voxel be read from
//! the source once while the cubic window sees all 26 of its neighbours.
//!
//! The hardware holds "approximately two adjacent planes" as delay lines; here
//! the buffer is a ring of three *padded* planes, each (nx+2)×(ny+2) bytes with
//! a one-voxel border that is always zero. When a new plane arrives it
//! overwrites the oldest, and the window is then centred on the middle plane:
//! the plane that arrived one push earlier. So a stream of planes
//! 0, 1, …, nz−1 followed by one zero plane yields windows centred on planes
//! 0, 1, …, nz−1 in order, one push late. This is all the pipeline keeps of
//! the volume, so a live source (a scanner, a network) can feed it plane by
//! plane without the whole volume ever existing in memory.
//!
//! # Border policy
//! The volume sits in a sea of zeros: every neighbour outside the grid reads
//! as grey value 0, in x, y and z alike. An object touching the edge of the
//! grid therefore has a closed surface there with an outward gradient, which
//! is what a renderer wants when a scan is cut by its field of view. The
//! hardware model uses the same policy (zero planes, scanlines and voxels
//! injected at the borders).

use crate::cubic_window::CubicWindow;
use crate::cut_away::CutAway;
use crate::error::Error;
use crate::volume::Volume;
use std::ops::Range;

/// A ring of three zero-bordered planes feeding the cubic window.
#[derive(Clone, Debug)]
pub struct PlaneBuffer {
    nx: usize,
    ny: usize,
    planes: [Vec<u8>; 3],
    /// Slot holding the oldest plane; the next push overwrites it.
    oldest: usize,
}

impl PlaneBuffer {
    /// An empty buffer for planes of nx × ny voxels: all three planes read as
    /// zero, as the border policy requires before the first plane.
    pub fn new(nx: usize, ny: usize) -> Self {
        let padded = (nx + 2) * (ny + 2);
        PlaneBuffer {
            nx,
            ny,
            planes: [vec![0; padded], vec![0; padded], vec![0; padded]],
            oldest: 0,
        }
    }

    /// Voxels per scanline of the padded planes (nx + 2).
    pub fn padded_width(&self) -> usize {
        self.nx + 2
    }

    /// Take the next plane of the stream: `nx · ny` voxels, x fastest.
    pub fn push_plane(&mut self, plane: &[u8]) -> Result<(), Error> {
        if plane.len() != self.nx * self.ny {
            return Err(Error::DataLength {
                expected: self.nx * self.ny,
                actual: plane.len(),
            });
        }
        let width = self.nx + 2;
        let slot = &mut self.planes[self.oldest];
        for (y, row) in plane.chunks_exact(self.nx).enumerate() {
            let start = (y + 1) * width + 1;
            slot[start..start + self.nx].copy_from_slice(row);
        }
        self.oldest = (self.oldest + 1) % 3;
        Ok(())
    }

    /// Take a plane of zeros: the border beyond the first or last plane.
    pub fn push_zero_plane(&mut self) {
        self.planes[self.oldest].fill(0);
        self.oldest = (self.oldest + 1) % 3;
    }

    /// The cubic window over the three buffered planes, centred on the middle one.
    pub fn window(&self) -> CubicWindow<'_> {
        CubicWindow::new(
            &self.planes[self.oldest],
            &self.planes[(self.oldest + 1) % 3],
            &self.planes[(self.oldest + 2) % 3],
            [self.nx, self.ny],
        )
    }
}

/// Stream planes `planes.start − 1 ..= planes.end` of `volume` (zero planes
/// outside the grid) through a fresh plane buffer, calling `each(z, window)`
/// for every centre plane z in `planes`, in order. This is how one processing
/// element reads its slab: its own planes plus one border plane each side.
/// Precondition: `planes` lies within `0..nz`.
pub fn stream_slab(
    volume: &Volume,
    planes: Range<usize>,
    each: impl FnMut(usize, &CubicWindow<'_>),
) {
    stream_slab_cut(volume, planes, None, each)
}

/// [`stream_slab`] with cut-away voxels read as zero as they enter the buffer.
pub fn stream_slab_cut(
    volume: &Volume,
    planes: Range<usize>,
    cut: Option<&CutAway>,
    mut each: impl FnMut(usize, &CubicWindow<'_>),
) {
    let [nx, ny, _] = volume.dims();
    if planes.is_empty() {
        return;
    }
    let mut buffer = PlaneBuffer::new(nx, ny);
    let cut = cut.filter(|c| c.is_active());
    let mut scratch = Vec::new();
    let mut push =
        |buffer: &mut PlaneBuffer, z: isize| match streamed_plane(volume, cut, z, &mut scratch) {
            // The length always matches: the plane comes from the volume itself.
            Some(plane) => {
                let _ = buffer.push_plane(plane);
            }
            None => buffer.push_zero_plane(),
        };
    push(&mut buffer, planes.start as isize - 1);
    push(&mut buffer, planes.start as isize);
    for z in planes {
        push(&mut buffer, z as isize + 1);
        each(z, &buffer.window());
    }
}

/// Plane z of the stream as a plane buffer takes it: the volume's plane,
/// with the cut-away's removed voxels as zeros (in `scratch`), or `None`
/// outside the grid (a zero plane of the border).
pub(crate) fn streamed_plane<'a>(
    volume: &'a Volume,
    cut: Option<&CutAway>,
    z: isize,
    scratch: &'a mut Vec<u8>,
) -> Option<&'a [u8]> {
    let [nx, ny, nz] = volume.dims();
    if z < 0 || z as usize >= nz {
        return None;
    }
    let plane = volume.plane(z as usize);
    Some(match cut {
        Some(c) => {
            c.cut_plane(plane, [nx, ny], z as usize, scratch);
            scratch
        }
        None => plane,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_is_centred_one_push_late_with_zero_border() {
        let mut b = PlaneBuffer::new(2, 1);
        b.push_plane(&[1, 2]).unwrap();
        b.push_plane(&[3, 4]).unwrap();
        let w = b.window();
        // Centre plane is [1, 2]; below is zero, above is [3, 4].
        assert_eq!(w.voxel([0, 0, 0]), 1);
        assert_eq!(w.voxel([1, 0, 1]), 4);
        assert_eq!(w.voxel([0, 0, -1]), 0);
        b.push_zero_plane();
        let w = b.window();
        assert_eq!(w.voxel([0, 0, 0]), 3);
        assert_eq!(w.voxel([0, 0, 1]), 0);
        assert_eq!(w.voxel([0, 0, -1]), 1);
        assert!(b.push_plane(&[1, 2, 3]).is_err());
    }

    #[test]
    fn stream_slab_visits_each_plane_once_in_order() {
        let v = Volume::from_fn([3, 2, 5], [1.0; 3], |x, y, z| (x + y + z) as u8).unwrap();
        let mut seen = Vec::new();
        stream_slab(&v, 1..4, |z, w| {
            assert_eq!(w.voxel([0, 0, 0]), v.get(0, 0, z).unwrap());
            assert_eq!(w.voxel([0, 0, -1]), v.get(0, 0, z - 1).unwrap());
            seen.push(z);
        });
        assert_eq!(seen, vec![1, 2, 3]);
    }
}
