//! The per-frame occlusion proof: which of a voxel's 26 neighbours, when
//! all opaque, hide it from this view whatever its grey value (see
//! [`Occlusion`]). A function of the projection's fixed-point steps and the
//! footprint alone, so it is decided once per frame in `frame_plan`, and
//! both the streaming visibility pass (a whole opaque 3×3×3 block) and the
//! static mode (the nearer neighbours exactly) skip what it proves hidden.

use crate::axonometric_projection::{AxonometricProjection, FRACTION_BITS};

/// An offset (dx, dy, dz) ∈ {−1, 0, 1}³ to a neighbour, and its bit in a
/// 27-bit neighbourhood mask: (dz+1)·9 + (dy+1)·3 + (dx+1).
pub(crate) fn neighbour_bit([dx, dy, dz]: [i64; 3]) -> u32 {
    ((dz + 1) * 9 + (dy + 1) * 3 + (dx + 1)) as u32
}

/// The 26 neighbours of a voxel.
pub(crate) fn all_neighbours() -> Vec<[i64; 3]> {
    let mut v = Vec::with_capacity(26);
    for dz in -1..=1 {
        for dy in -1..=1 {
            for dx in -1..=1 {
                if [dx, dy, dz] != [0, 0, 0] {
                    v.push([dx, dy, dz]);
                }
            }
        }
    }
    v
}

/// A frame's proof that a voxel is hidden when a fixed set of its
/// neighbours, those nearer the viewer, are all opaque.
///
/// # Why such a voxel cannot change a pixel
/// Let v be an opaque voxel whose *nearer* neighbours are all opaque: the
/// u = v + a (a ∈ {−1, 0, 1}³) at least one step of the key's depth nearer
/// (ΔD(a) ≤ −256 in 16-bit fixed point, so u's key is smaller whatever the
/// stream indices). Take any pixel p of v's footprint. If some nearer u has
/// p in its footprint too, then u (opaque) offers p a smaller key than v's —
/// or u is skipped for the same reason, and the argument repeats for u with
/// a strictly smaller key, until a voxel that is not skipped offers p a key
/// below v's. So v never wins p. Whether such a u exists depends only on the
/// frame's fixed-point steps ΔX(a), ΔY(a) and on where v's position falls
/// within its pixel (a fraction f ∈ [0, 2¹⁶) per axis), because u's pixel is
/// v's plus ⌊(f + ΔX) / 2¹⁶⌋. [`Occlusion::of`] sweeps every interval of f
/// between the break points −ΔX(a) mod 2¹⁶ on each axis and every pixel of
/// the footprint: a few thousand integer operations a frame, no rounding.
/// When the sweep fails, the frame skips nothing.
///
/// The classic special case: a voxel inside an opaque 3×3×3 block is hidden
/// from every view the sweep proves. With only the nearer half needed, the
/// back-facing side of a surface is skipped as well.
#[derive(Clone, Debug, PartialEq)]
pub struct Occlusion {
    nearer: Vec<[i64; 3]>,
}

impl Occlusion {
    /// The proof for this frame's projection and footprint, if it holds.
    pub fn of(projection: &AxonometricProjection, footprint: usize) -> Option<Occlusion> {
        let [sx, sy, sz] = projection.step;
        let nearer: Vec<[i64; 3]> = all_neighbours()
            .into_iter()
            .filter(|&[a, b, c]| a * sx[2] + b * sy[2] + c * sz[2] <= -(1 << (FRACTION_BITS - 8)))
            .collect();
        let shifts: Vec<[i64; 2]> = nearer
            .iter()
            .map(|&[a, b, c]| {
                [
                    a * sx[0] + b * sy[0] + c * sz[0],
                    a * sx[1] + b * sy[1] + c * sz[1],
                ]
            })
            .collect();
        (!shifts.is_empty() && every_footprint_pixel_is_covered(&shifts, footprint))
            .then_some(Occlusion { nearer })
    }

    /// The nearer neighbours as a 27-bit neighbourhood mask.
    pub fn mask(&self) -> u32 {
        self.nearer
            .iter()
            .fold(0, |m, &a| m | 1 << neighbour_bit(a))
    }
}

/// Whether, for every fraction of a voxel's position within its pixel and
/// every pixel of its footprint, one of the (ΔX, ΔY) `shifts` moves the
/// footprint onto that pixel too.
fn every_footprint_pixel_is_covered(shifts: &[[i64; 2]], footprint: usize) -> bool {
    const ONE: i64 = 1 << FRACTION_BITS;
    debug_assert!(shifts.len() <= 26);
    // Per axis and interval of the fraction f: which shifts cover footprint pixel k.
    let covering = |axis: usize| -> Vec<[u32; 2]> {
        let mut starts: Vec<i64> = std::iter::once(0)
            .chain(shifts.iter().map(|d| (-d[axis]).rem_euclid(ONE)))
            .collect();
        starts.sort_unstable();
        starts.dedup();
        starts
            .iter()
            .map(|&f| {
                let mut covers = [0u32; 2];
                for (bit, d) in shifts.iter().enumerate() {
                    let shift = (f + d[axis]).div_euclid(ONE);
                    for (k, cover) in covers.iter_mut().enumerate().take(footprint) {
                        // A footprint of 2 covers pixels shift and shift + 1;
                        // of 1, pixel shift.
                        let covered = if footprint == 1 {
                            shift == 0
                        } else {
                            shift == k as i64 || shift + 1 == k as i64
                        };
                        if covered {
                            *cover |= 1 << bit;
                        }
                    }
                }
                covers
            })
            .collect()
    };
    let (xs, ys) = (covering(0), covering(1));
    xs.iter().all(|x| {
        ys.iter()
            .all(|y| (0..footprint).all(|i| (0..footprint).all(|j| x[i] & y[j] != 0)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn projection(sx: [i64; 3], sy: [i64; 3], sz: [i64; 3]) -> AxonometricProjection {
        AxonometricProjection {
            step: [sx, sy, sz],
            origin: [0; 3],
        }
    }

    #[test]
    fn the_occlusion_check_refuses_views_it_cannot_prove() {
        const ONE: i64 = 1 << FRACTION_BITS;
        // Looking straight down z: the voxel in front has the same footprint.
        let straight = projection([ONE, 0, 0], [0, ONE, 0], [0, 0, ONE]);
        let o = Occlusion::of(&straight, 2).unwrap();
        assert_eq!(o.nearer.len(), 9, "the plane in front");
        assert!(o.nearer.iter().all(|a| a[2] == -1));
        assert_eq!(o.mask(), 0b111_111_111, "bits 0..9: the plane dz = -1");
        assert!(Occlusion::of(&straight, 1).is_some());
        // Nothing is ever nearer: no proof, no skipping.
        let flat = projection([ONE, 0, 0], [0, ONE, 0], [0, 0, 0]);
        assert_eq!(Occlusion::of(&flat, 2), None);
        // Only voxels two pixels to the side are nearer: they never cover v's pixel.
        let sheared = projection([2 * ONE, 0, -ONE], [0, ONE, 0], [0, 0, 0]);
        assert_eq!(Occlusion::of(&sheared, 1), None);
    }
}
