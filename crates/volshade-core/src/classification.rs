//! Classification: which voxels are opaque, as bit masks 64 voxels a word.
//!
//! [`OpaquePlanes`] classifies the planes around the plane being streamed
//! (threshold by the plan's CPU level, the cut-away's removed voxels
//! transparent) for the visibility pass. [`SurfaceList`] is static mode's
//! classification, made once for a volume that does not change between
//! frames: the opaque voxels with a transparent voxel among their 26
//! neighbours, in stream order, each with its gradient and which of its
//! neighbours are opaque. A voxel not on the list has a fully opaque 3×3×3
//! block, which hides it from every view the frame's occlusion proof holds
//! for; a frame whose proof fails is streamed instead.

use crate::cut_away::CutAway;
use crate::gradient_calculator::{
    gradient_at, neighbourhood, GradientEstimator, CENTRAL, CUBIC, SEPARABLE, SIDES,
};
use crate::processing_elements::{self, slab_ranges};
use crate::simd::{mask_words, opaque_mask, CpuLevel};
use crate::volume::Volume;

/// Static mode's classification of a volume at one threshold and estimator.
///
/// Laid out for the two passes that read it: the visibility pass streams
/// `scanlines` and `packed` (8 bytes a voxel, in order), the shading pass
/// reads one `Listed` (12 bytes) per pixel's winner.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SurfaceList {
    /// The scanlines that hold listed voxels, in stream order: y, z, and
    /// the list place one past the scanline's last voxel.
    pub(crate) scanlines: Vec<[u32; 3]>,
    /// Per listed voxel: x in the low 32 bits; above them, which of its
    /// 27-voxel neighbourhood is opaque (bit (dz+1)·9 + (dy+1)·3 + (dx+1)),
    /// for the per-frame occlusion test.
    pub(crate) packed: Vec<u64>,
    /// Per listed voxel: its place and integer gradient.
    pub(crate) listed: Vec<Listed>,
    /// Opaque voxels in the volume (listed or not).
    pub(crate) opaque: usize,
}

/// A listed voxel as the shading pass reads it (dimensions are at most
/// 65 535 and gradient components fit in 16 bits).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Listed {
    pub(crate) voxel: [u16; 3],
    pub(crate) gradient: [i16; 3],
}

impl SurfaceList {
    /// Classify `volume` at `threshold` and compute the listed voxels'
    /// gradients with `estimator`, one slab per processing element.
    pub fn classify(
        volume: &Volume,
        threshold: u8,
        estimator: GradientEstimator,
        level: CpuLevel,
        threads: usize,
    ) -> Self {
        let [nx, ny, nz] = volume.dims();
        let kernel = estimator.kernel();
        let slabs = slab_ranges(nz, threads);
        let parts = processing_elements::map(threads, &slabs, |planes| {
            let mut masks = OpaquePlanes::build(volume, None, threshold, level, planes.start);
            let mut inside = vec![0u64; mask_words(nx)];
            let mut part = SurfaceList::default();
            for z in planes {
                masks.advance_to(z);
                for y in 0..ny {
                    masks.inside_block(y, &mut inside);
                    let before = part.packed.len();
                    for (word, (&o, &i)) in masks.row(y).iter().zip(&inside).enumerate() {
                        part.opaque += o.count_ones() as usize;
                        let mut bits = o & !i;
                        while bits != 0 {
                            let x = word * 64 + bits.trailing_zeros() as usize;
                            bits &= bits - 1;
                            let voxel = [x, y, z];
                            let n = neighbourhood(volume, voxel);
                            let mask = n
                                .iter()
                                .enumerate()
                                .fold(0u64, |m, (k, &g)| m | ((g >= threshold) as u64) << k);
                            part.packed.push(x as u64 | mask << 32);
                            let gradient = match estimator.id() {
                                CENTRAL => gradient_at::<CENTRAL>(volume, &kernel, voxel),
                                CUBIC => gradient_at::<CUBIC>(volume, &kernel, voxel),
                                SIDES => gradient_at::<SIDES>(volume, &kernel, voxel),
                                _ => gradient_at::<SEPARABLE>(volume, &kernel, voxel),
                            };
                            part.listed.push(Listed {
                                voxel: voxel.map(|v| v as u16),
                                gradient: gradient.map(|g| g as i16),
                            });
                        }
                    }
                    if part.packed.len() > before {
                        part.scanlines
                            .push([y as u32, z as u32, part.packed.len() as u32]);
                    }
                }
            }
            part
        });
        let mut list = SurfaceList::default();
        for part in parts {
            let offset = list.packed.len() as u32;
            list.scanlines.extend(
                part.scanlines
                    .iter()
                    .map(|&[y, z, end]| [y, z, end + offset]),
            );
            list.packed.extend(part.packed);
            list.listed.extend(part.listed);
            list.opaque += part.opaque;
        }
        list
    }

    /// Voxels on the list.
    pub fn len(&self) -> usize {
        self.packed.len()
    }

    pub fn is_empty(&self) -> bool {
        self.packed.is_empty()
    }

    /// Opaque voxels in the volume.
    pub fn opaque_voxels(&self) -> usize {
        self.opaque
    }
}

/// The opaque masks of planes z − 1, z, z + 1 (outside the grid: all
/// transparent, as in the plane buffer), and per scanline the voxels whose
/// given neighbours are all opaque, 64 voxels a word.
pub(crate) struct OpaquePlanes<'a> {
    volume: &'a Volume,
    /// Cut-away voxels read as transparent, as in `stream_slab_cut`.
    cut: Option<&'a CutAway>,
    threshold: u8,
    level: CpuLevel,
    words: usize,
    /// Planes z − 1, z, z + 1.
    planes: [Vec<u64>; 3],
    /// The same planes with each voxel kept only if its x − 1 and x + 1
    /// neighbours are opaque too: the first step of the separable block test.
    triples: [Vec<u64>; 3],
    centre: isize,
}

impl<'a> OpaquePlanes<'a> {
    /// The masks from plane `first` on; with a cut-away, the voxels it
    /// removes read as transparent (as in `plane_buffer::stream_slab_cut`).
    pub(crate) fn build(
        volume: &'a Volume,
        cut: Option<&'a CutAway>,
        threshold: u8,
        level: CpuLevel,
        first: usize,
    ) -> Self {
        let [nx, ny, _] = volume.dims();
        let words = mask_words(nx);
        let mut p = OpaquePlanes {
            volume,
            cut,
            threshold,
            level,
            words,
            planes: [
                vec![0; words * ny],
                vec![0; words * ny],
                vec![0; words * ny],
            ],
            triples: [
                vec![0; words * ny],
                vec![0; words * ny],
                vec![0; words * ny],
            ],
            centre: first as isize - 1,
        };
        p.load(1, first as isize - 1);
        p.load(2, first as isize);
        p
    }

    /// Fill slot `slot` with plane z and its triples.
    fn load(&mut self, slot: usize, z: isize) {
        let mut plane = std::mem::take(&mut self.planes[slot]);
        self.fill(z, &mut plane);
        let words = self.words;
        let triples = &mut self.triples[slot];
        for (t, row) in triples
            .chunks_exact_mut(words)
            .zip(plane.chunks_exact(words))
        {
            for w in 0..words {
                let left = (row[w] << 1) | if w > 0 { row[w - 1] >> 63 } else { 0 };
                let right = (row[w] >> 1) | if w + 1 < words { row[w + 1] << 63 } else { 0 };
                t[w] = row[w] & left & right;
            }
        }
        self.planes[slot] = plane;
    }

    fn fill(&self, z: isize, out: &mut [u64]) {
        let [nx, ny, nz] = self.volume.dims();
        if z < 0 || z as usize >= nz {
            out.fill(0);
            return;
        }
        let plane = self.volume.plane(z as usize);
        for y in 0..ny {
            let row = &mut out[y * self.words..][..self.words];
            opaque_mask(
                self.level,
                &plane[nx * y..nx * (y + 1)],
                self.threshold,
                row,
            );
            if let Some(cut) = self.cut {
                cut.clear_removed(y, z as usize, nx, row);
            }
        }
    }

    /// Make plane z the centre (z increases by one each call, from `first`).
    pub(crate) fn advance_to(&mut self, z: usize) {
        debug_assert_eq!(z as isize, self.centre + 1);
        self.planes.rotate_left(1);
        self.triples.rotate_left(1);
        self.load(2, z as isize + 1);
        self.centre = z as isize;
    }

    /// Into `out`: for scanline y of the centre plane, the voxels whose whole
    /// 3×3×3 block is opaque (nine ANDs of precomputed triples per word).
    pub(crate) fn inside_block(&self, y: usize, out: &mut [u64]) {
        let (words, ny) = (self.words, self.volume.dims()[1]);
        if y == 0 || y + 1 >= ny {
            out.fill(0);
            return;
        }
        out.fill(u64::MAX);
        for plane in &self.triples {
            for row_y in y - 1..=y + 1 {
                for (o, &t) in out.iter_mut().zip(&plane[row_y * words..][..words]) {
                    *o &= t;
                }
            }
        }
    }

    /// Opaque masks of scanline y of the centre plane.
    pub(crate) fn row(&self, y: usize) -> &[u64] {
        &self.planes[1][y * self.words..][..self.words]
    }

    /// Into `out`: for scanline y of the centre plane, the voxels whose
    /// neighbours at all of `offsets` are opaque (all 0 for no offsets).
    /// The direct form of [`OpaquePlanes::inside_block`], for tests.
    #[cfg(test)]
    pub(crate) fn all_opaque(&self, y: usize, offsets: &[[i64; 3]], out: &mut [u64]) {
        let words = self.words;
        let ny = self.volume.dims()[1] as i64;
        if offsets.is_empty() {
            out.fill(0);
            return;
        }
        out.fill(u64::MAX);
        for &[dx, dy, dz] in offsets {
            let row_y = y as i64 + dy;
            if row_y < 0 || row_y >= ny {
                out.fill(0);
                return;
            }
            let row = &self.planes[(dz + 1) as usize][row_y as usize * words..][..words];
            for (w, o) in out.iter_mut().enumerate() {
                // Bit x of the result is bit x + dx of the row.
                let m = match dx {
                    0 => row[w],
                    1 => (row[w] >> 1) | if w + 1 < words { row[w + 1] << 63 } else { 0 },
                    _ => (row[w] << 1) | if w > 0 { row[w - 1] >> 63 } else { 0 },
                };
                *o &= m;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::occlusion::all_neighbours;
    use crate::test_support::random_volume;

    #[test]
    fn neighbour_masks_equal_a_direct_test_of_the_neighbours() {
        let offsets_sets = [
            all_neighbours(),
            vec![[1, 0, 0]],
            vec![[-1, 1, -1], [0, -1, 1]],
            Vec::new(),
        ];
        for (dims, threshold) in [([70, 9, 8], 40u8), ([130, 7, 9], 30), ([5, 5, 5], 0)] {
            let volume = random_volume(dims, threshold as u64 + 3);
            let [nx, ny, nz] = dims;
            for offsets in &offsets_sets {
                let mut planes =
                    OpaquePlanes::build(&volume, None, threshold, CpuLevel::current(), 0);
                let mut out = vec![0u64; mask_words(nx)];
                for z in 0..nz {
                    planes.advance_to(z);
                    for y in 0..ny {
                        planes.all_opaque(y, offsets, &mut out);
                        for x in 0..nx {
                            let opaque = |[dx, dy, dz]: [i64; 3]| {
                                volume
                                    .get_signed(x as i64 + dx, y as i64 + dy, z as i64 + dz)
                                    .is_some_and(|g| g >= threshold)
                            };
                            let expected =
                                !offsets.is_empty() && offsets.iter().all(|&a| opaque(a));
                            assert_eq!(
                                out[x / 64] >> (x % 64) & 1 == 1,
                                expected,
                                "{dims:?} {offsets:?} voxel {x},{y},{z}"
                            );
                            assert_eq!(
                                planes.row(y)[x / 64] >> (x % 64) & 1 == 1,
                                opaque([0, 0, 0])
                            );
                        }
                        if offsets.len() == 26 {
                            let mut block = vec![0u64; mask_words(nx)];
                            planes.inside_block(y, &mut block);
                            // The block includes the voxel itself.
                            let with_centre: Vec<u64> =
                                out.iter().zip(planes.row(y)).map(|(a, b)| a & b).collect();
                            assert_eq!(
                                block, with_centre,
                                "separable block test, row {y} plane {z}"
                            );
                        }
                    }
                }
            }
        }
    }
}
