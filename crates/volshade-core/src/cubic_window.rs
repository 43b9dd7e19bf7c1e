//! The cubic window (section 5): the 3×3×3 neighbourhood of the voxel at
//! the centre of the plane buffer, as three zero-bordered planes. The plane
//! buffer makes it; the gradient calculator's estimators read it (their
//! arithmetic is in `gradient_calculator`, on this same type).

/// The 3×3×3 window: three zero-bordered planes (below = z−1, centre = z,
/// above = z+1) of `(nx+2)·(ny+2)` bytes each.
#[derive(Clone, Copy, Debug)]
pub struct CubicWindow<'a> {
    pub(crate) below: &'a [u8],
    pub(crate) centre: &'a [u8],
    pub(crate) above: &'a [u8],
    pub(crate) dims: [usize; 2],
}

impl<'a> CubicWindow<'a> {
    pub(crate) fn new(
        below: &'a [u8],
        centre: &'a [u8],
        above: &'a [u8],
        dims: [usize; 2],
    ) -> Self {
        CubicWindow {
            below,
            centre,
            above,
            dims,
        }
    }

    /// The plane's nx, ny.
    pub fn dims(&self) -> [usize; 2] {
        self.dims
    }

    /// Offset of voxel (x, y) of the centre plane in the padded planes.
    #[inline(always)]
    pub fn padded_index(&self, x: usize, y: usize) -> usize {
        (x + 1) + (y + 1) * (self.dims[0] + 2)
    }

    /// The centre plane's padded scanline for row y: `nx` voxels.
    #[inline(always)]
    pub fn centre_row(&self, y: usize) -> &'a [u8] {
        let start = self.padded_index(0, y);
        &self.centre[start..start + self.dims[0]]
    }

    /// The voxel at offset (dx, dy, dz) ∈ −1..=1 from the window's centre,
    /// which is voxel (0, 0) of the centre plane plus `[dx, dy, dz]` given as
    /// absolute x, y and a plane offset. Used by tests and the viewer, not
    /// the voxel loop.
    pub fn voxel(&self, [x, y, dz]: [isize; 3]) -> u8 {
        let i = (x + 1) as usize + (y + 1) as usize * (self.dims[0] + 2);
        match dz {
            -1 => self.below[i],
            0 => self.centre[i],
            _ => self.above[i],
        }
    }
}
