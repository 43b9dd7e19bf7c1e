//! Visibility first, shading second: the software order of the pipeline.
//!
//! The paper's processing element shades every opaque voxel as it streams
//! past, because in hardware the gradient, the table read and the depth test
//! run side by side in one clock whether or not the voxel will be seen. On a
//! CPU each of those costs time, and of the opaque voxels of a solid only
//! the few on its visible surface survive the depth test. So the frame runs
//! in two passes that give the *same bytes*:
//!
//! 1. **Visibility** (per processing element, over its slab): classify each
//!    scanline with one vector compare per 64 voxels ([`crate::simd`]), and
//!    for each opaque voxel only project it (the rotation subsystem's fixed
//!    point position) and offer its visibility key to its footprint. The
//!    key (depth, stream index) is the control unit's, so the winner of
//!    every pixel is the voxel the paper's order would have left there.
//! 2. **Shading** (per band of image rows): the slabs' key images are merged
//!    by minimum, and for each covered pixel the winning voxel — its stream
//!    index is the key's low 32 bits — is read back with its 26 neighbours
//!    (the same sea-of-zeros border), its gradient computed by the same
//!    estimator code as the cubic window, and its shade looked up by the
//!    same stage. Neighbouring pixels that share a voxel share the work.
//!
//! The shade of a voxel depends only on the volume and the frame, never on
//! which voxels went before it, so the two orders agree pixel for pixel;
//! tests hold them equal for every estimator, footprint, shading stage and
//! thread count. The per-voxel order stays as the reference
//! ([`super::render_slab`], [`super::render_slab_lit`]); frames with axis
//! lights, shadows or cut-aways take the same two passes in
//! `lit_path::lit_visibility_first`.

use super::{ShadeStage, CENTRAL, CUBIC, SOBEL, ZUCKER_HUMMEL};
use crate::axonometric_projection::{AxonometricProjection, FRACTION_BITS};
use crate::control_unit::{visibility_key, EMPTY};
use crate::gradient_calculator::CubicWindow;
use crate::simd::{mask_words, opaque_mask, CpuLevel};
use crate::volume::Volume;
use std::ops::Range;

/// Pass 1 for the planes of one slab: the visibility key of the nearest
/// opaque voxel for each pixel of a `width × height` base image.
pub(crate) fn visibility_pass(
    volume: &Volume,
    planes: Range<usize>,
    threshold: u8,
    projection: &AxonometricProjection,
    footprint: usize,
    [width, height]: [usize; 2],
    level: CpuLevel,
) -> Vec<u64> {
    let mut keys = vec![EMPTY; width * height];
    let image = KeyImage {
        keys: &mut keys,
        width,
        height,
    };
    if footprint == 1 {
        visibility_loop::<1>(volume, planes, threshold, projection, image, level);
    } else {
        visibility_loop::<2>(volume, planes, threshold, projection, image, level);
    }
    keys
}

pub(crate) struct KeyImage<'a> {
    pub(crate) keys: &'a mut [u64],
    pub(crate) width: usize,
    pub(crate) height: usize,
}

impl KeyImage<'_> {
    #[inline(always)]
    fn offer(&mut self, px: i64, py: i64, key: u64) {
        if px < 0 || py < 0 || px >= self.width as i64 || py >= self.height as i64 {
            return;
        }
        let slot = &mut self.keys[px as usize + self.width * py as usize];
        if key < *slot {
            *slot = key;
        }
    }

    /// The footprints of `DepthImage::splat`, keys only.
    #[inline(always)]
    pub(crate) fn splat<const FOOTPRINT: usize>(&mut self, x: i64, y: i64, key: u64) {
        if FOOTPRINT == 1 {
            self.offer(x >> FRACTION_BITS, y >> FRACTION_BITS, key);
        } else {
            let half = 1i64 << (FRACTION_BITS - 1);
            let px = (x - half) >> FRACTION_BITS;
            let py = (y - half) >> FRACTION_BITS;
            if px >= 0 && py >= 0 && px + 1 < self.width as i64 && py + 1 < self.height as i64 {
                // The whole 2×2 footprint is inside: no per-pixel checks.
                let i = px as usize + self.width * py as usize;
                let w = self.width;
                for j in [i, i + 1, i + w, i + w + 1] {
                    let slot = &mut self.keys[j];
                    if key < *slot {
                        *slot = key;
                    }
                }
            } else {
                self.offer(px, py, key);
                self.offer(px + 1, py, key);
                self.offer(px, py + 1, key);
                self.offer(px + 1, py + 1, key);
            }
        }
    }
}

fn visibility_loop<const FOOTPRINT: usize>(
    volume: &Volume,
    planes: Range<usize>,
    threshold: u8,
    projection: &AxonometricProjection,
    mut image: KeyImage<'_>,
    level: CpuLevel,
) {
    let [nx, ny, _] = volume.dims();
    let [step_x, _, _] = projection.step;
    let words = mask_words(nx);
    // With the frame's proof, a voxel inside an opaque 3×3×3 block is hidden
    // (its nearer neighbours are among the 26). Streaming tests the whole
    // block, which separable masks make cheap; static mode, with the
    // neighbourhoods precomputed, tests just the nearer ones.
    let proven = Occlusion::of(projection, FOOTPRINT).is_some();
    let mut masks = OpaquePlanes::new(volume, threshold, level, planes.start);
    let mut hidden = vec![0u64; words];
    for z in planes {
        masks.advance_to(z);
        for y in 0..ny {
            let stream_base = nx * (y + ny * z);
            if proven {
                masks.inside_block(y, &mut hidden);
            }
            // The incremental projection's position of voxel (0, y, z): the
            // adders' running sums are exact integers, so this equals them.
            let line_start = projection.at(0, y, z);
            for (word, (&opaque, &hidden)) in masks.row(y).iter().zip(&hidden).enumerate() {
                let mut bits = opaque & !hidden;
                while bits != 0 {
                    let x = word * 64 + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    let xi = x as i64;
                    let key = visibility_key(line_start[2] + step_x[2] * xi, stream_base + x);
                    image.splat::<FOOTPRINT>(
                        line_start[0] + step_x[0] * xi,
                        line_start[1] + step_x[1] * xi,
                        key,
                    );
                }
            }
        }
    }
}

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
pub(crate) struct Occlusion {
    nearer: Vec<[i64; 3]>,
}

impl Occlusion {
    /// The proof for this frame's projection and footprint, if it holds.
    pub(crate) fn of(projection: &AxonometricProjection, footprint: usize) -> Option<Occlusion> {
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
    pub(crate) fn mask(&self) -> u32 {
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

/// The opaque masks of planes z − 1, z, z + 1 (outside the grid: all
/// transparent, as in the plane buffer), and per scanline the voxels whose
/// given neighbours are all opaque, 64 voxels a word.
pub(crate) struct OpaquePlanes<'a> {
    volume: &'a Volume,
    /// Cut-away voxels read as transparent, as in `stream_slab_cut`.
    cut: Option<&'a crate::cut_away::CutAway>,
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
    pub(crate) fn new(volume: &'a Volume, threshold: u8, level: CpuLevel, first: usize) -> Self {
        Self::build(volume, None, threshold, level, first)
    }

    /// The same with the voxels an active cut-away removes read as transparent.
    pub(crate) fn with_cut(
        volume: &'a Volume,
        threshold: u8,
        level: CpuLevel,
        first: usize,
        cut: &'a crate::cut_away::CutAway,
    ) -> Self {
        Self::build(
            volume,
            Some(cut).filter(|c| c.is_active()),
            threshold,
            level,
            first,
        )
    }

    fn build(
        volume: &'a Volume,
        cut: Option<&'a crate::cut_away::CutAway>,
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
        let voxels = self.volume.voxels();
        for y in 0..ny {
            let start = nx * (y + ny * z as usize);
            let row = &mut out[y * self.words..][..self.words];
            opaque_mask(self.level, &voxels[start..start + nx], self.threshold, row);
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

/// Merge key images by minimum into the first.
pub(crate) fn merge_keys(images: Vec<Vec<u64>>) -> Vec<u64> {
    let mut images = images.into_iter();
    let mut merged = images.next().unwrap_or_default();
    for image in images {
        for (m, k) in merged.iter_mut().zip(image) {
            *m = (*m).min(k);
        }
    }
    merged
}

/// Pass 2: the shade of each pixel's winning voxel, for the rows of
/// `keys` (a band of the merged image, `width` wide).
pub(crate) fn shading_pass<S: ShadeStage>(
    volume: &Volume,
    estimator: u8,
    stage: &S,
    keys: &[u64],
    shades: &mut [u8],
    width: usize,
) {
    match estimator {
        CENTRAL => shade_pixels::<CENTRAL, S>(volume, stage, keys, shades, width),
        CUBIC => shade_pixels::<CUBIC, S>(volume, stage, keys, shades, width),
        SOBEL => shade_pixels::<SOBEL, S>(volume, stage, keys, shades, width),
        _ => shade_pixels::<ZUCKER_HUMMEL, S>(volume, stage, keys, shades, width),
    }
}

fn shade_pixels<const ESTIMATOR: u8, S: ShadeStage>(
    volume: &Volume,
    stage: &S,
    keys: &[u64],
    shades: &mut [u8],
    width: usize,
) {
    let [nx, ny, _] = volume.dims();
    shade_winners(keys, shades, Some(width), |index| {
        let i = index as usize;
        let voxel = [i % nx, (i / nx) % ny, i / (nx * ny)];
        stage.shade(gradient_at::<ESTIMATOR>(volume, voxel), voxel)
    });
}

/// Fill `shades` with `shade(winner)` for each covered key of a band of
/// whole image rows (`width` wide, when known), computing each winner once
/// per run of equal neighbours: a voxel's footprint covers up to 2×2 pixels,
/// so the pixel to the left or above usually holds the same winner.
#[inline]
pub(crate) fn shade_winners(
    keys: &[u64],
    shades: &mut [u8],
    width: Option<usize>,
    mut shade: impl FnMut(u64) -> u8,
) {
    let mut last: Option<(u64, u8)> = None;
    for i in 0..keys.len() {
        let key = keys[i];
        if key == EMPTY {
            shades[i] = 0;
            continue;
        }
        let index = key & 0xFFFF_FFFF;
        let s = match (last, width) {
            (Some((j, s)), _) if j == index => s,
            (_, Some(w)) if i >= w && keys[i - w] == key => shades[i - w],
            _ => shade(index),
        };
        last = Some((index, s));
        shades[i] = s;
    }
}

/// The gradient of one voxel by the cubic window's own arithmetic, on a
/// window of one voxel's plane read straight from the volume.
#[inline]
pub(crate) fn gradient_at<const ESTIMATOR: u8>(volume: &Volume, voxel: [usize; 3]) -> [i32; 3] {
    let neighbourhood = neighbourhood(volume, voxel);
    let window = CubicWindow::new(
        &neighbourhood[0..9],
        &neighbourhood[9..18],
        &neighbourhood[18..27],
        [1, 1],
    );
    // The centre of a 1×1 padded plane is at padded index 4.
    window.gradient::<ESTIMATOR>(4)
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
                let mut planes = OpaquePlanes::new(&volume, threshold, CpuLevel::current(), 0);
                let mut out = vec![0u64; mask_words(nx)];
                for z in 0..nz {
                    planes.advance_to(z);
                    for y in 0..ny {
                        planes.all_opaque(y, offsets, &mut out);
                        for x in 0..nx {
                            let opaque = |[dx, dy, dz]: [i64; 3]| {
                                let (px, py, pz) = (x as i64 + dx, y as i64 + dy, z as i64 + dz);
                                px >= 0
                                    && py >= 0
                                    && pz >= 0
                                    && volume
                                        .get(px as usize, py as usize, pz as usize)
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
