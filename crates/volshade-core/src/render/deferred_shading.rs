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
//! ([`super::render_slab`]) and as the order the lit path (axis lights,
//! shadows, cut-aways) still uses.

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
    let radius = occlusion_radius(projection, FOOTPRINT);
    let mut interior = InteriorMasks::new(volume, threshold, radius, level, planes.start);
    let mut visible = vec![0u64; words];
    for z in planes {
        interior.advance_to(z);
        for y in 0..ny {
            let stream_base = nx * (y + ny * z);
            let (opaque, inside) = interior.row(y);
            for ((v, &o), &i) in visible.iter_mut().zip(opaque).zip(inside) {
                *v = o & !i;
            }
            // The incremental projection's position of voxel (0, y, z): the
            // adders' running sums are exact integers, so this equals them.
            let line_start = projection.at(0, y, z);
            for (word, &bits) in visible.iter().enumerate() {
                let mut bits = bits;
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

/// Largest block radius tried by [`occlusion_radius`].
pub(crate) const MAX_OCCLUSION_RADIUS: usize = 2;

/// The smallest radius r (1 or 2) for which this frame lets the visibility
/// pass skip every voxel whose whole (2r+1)³ block is opaque, or `None`.
///
/// # Why skipping such a voxel cannot change a pixel
/// Let v be such a voxel and p a pixel of its footprint. Suppose some voxel
/// u = v + a of the block (a ≠ 0) is nearer by at least one step of the
/// key's depth (ΔD(a) ≤ −256 in 16-bit fixed point) and also has p in its
/// footprint. u is opaque (the block is), so either u offers p a smaller key
/// than v's, or u is skipped too, and the same holds for u with a strictly
/// smaller key: by induction some voxel that is not skipped offers p a key
/// below v's, and v never wins p. Whether such a u exists depends only on
/// the fixed-point steps ΔX(a), ΔY(a) of the frame and on the fraction of
/// v's position within a pixel (f ∈ [0, 2¹⁶) per axis), because the pixel
/// of u is v's plus ⌊(f + ΔX) / 2¹⁶⌋. So the check sweeps every interval of
/// f between the break points −ΔX(a) mod 2¹⁶ on each axis, and every pixel
/// of the footprint, and asks for such an a: a few thousand operations a
/// frame, exact, with no rounding anywhere.
pub(crate) fn occlusion_radius(
    projection: &AxonometricProjection,
    footprint: usize,
) -> Option<usize> {
    (1..=MAX_OCCLUSION_RADIUS).find(|&r| every_footprint_pixel_is_covered(projection, footprint, r))
}

pub(crate) fn every_footprint_pixel_is_covered(
    projection: &AxonometricProjection,
    footprint: usize,
    radius: usize,
) -> bool {
    const ONE: i64 = 1 << FRACTION_BITS;
    let r = radius as i64;
    let [sx, sy, sz] = projection.step;
    // (ΔX, ΔY) of each block offset at least one key depth step nearer.
    let mut nearer = Vec::new();
    for a in -r..=r {
        for b in -r..=r {
            for c in -r..=r {
                let d = a * sx[2] + b * sy[2] + c * sz[2];
                if d <= -(1 << (FRACTION_BITS - 8)) {
                    nearer.push([
                        a * sx[0] + b * sy[0] + c * sz[0],
                        a * sx[1] + b * sy[1] + c * sz[1],
                    ]);
                }
            }
        }
    }
    if nearer.is_empty() || nearer.len() > 128 {
        return false;
    }
    // For each axis: per interval of the fraction f, the set of offsets whose
    // pixel shift ⌊(f + Δ)/2¹⁶⌋ covers each footprint pixel k (0 or 0..=1).
    let shifts_covering = |axis: usize| -> Vec<[u128; 2]> {
        let mut starts: Vec<i64> = std::iter::once(0)
            .chain(nearer.iter().map(|d| (-d[axis]).rem_euclid(ONE)))
            .collect();
        starts.sort_unstable();
        starts.dedup();
        starts
            .iter()
            .map(|&f| {
                let mut covers = [0u128; 2];
                for (bit, d) in nearer.iter().enumerate() {
                    let shift = (f + d[axis]).div_euclid(ONE);
                    for (k, cover) in covers.iter_mut().enumerate().take(footprint) {
                        // A footprint of 2 covers pixels shift and shift + 1.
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
    let (xs, ys) = (shifts_covering(0), shifts_covering(1));
    xs.iter().all(|x| {
        ys.iter()
            .all(|y| (0..footprint).all(|i| (0..footprint).all(|j| x[i] & y[j] != 0)))
    })
}

/// For the planes of a slab, the opaque masks of each scanline and the
/// masks of voxels whose whole (2r+1)³ block is opaque, computed by
/// separable erosion (along x by shifts, then y, then z) of the opaque
/// masks. Outside the grid reads transparent, as in the plane buffer.
pub(crate) struct InteriorMasks<'a> {
    volume: &'a Volume,
    threshold: u8,
    radius: Option<usize>,
    level: CpuLevel,
    words: usize,
    /// Opaque masks of plane `centre`.
    opaque: Vec<u64>,
    /// x- and y-eroded masks of planes centre − r ..= centre + r, oldest first.
    eroded: std::collections::VecDeque<(isize, Vec<u64>)>,
    /// The z-eroded (interior) masks of plane `centre`.
    interior: Vec<u64>,
    centre: isize,
}

impl<'a> InteriorMasks<'a> {
    pub(crate) fn new(
        volume: &'a Volume,
        threshold: u8,
        radius: Option<usize>,
        level: CpuLevel,
        first: usize,
    ) -> Self {
        let [nx, ny, _] = volume.dims();
        let words = mask_words(nx);
        InteriorMasks {
            volume,
            threshold,
            radius,
            level,
            words,
            opaque: vec![0; words * ny],
            eroded: std::collections::VecDeque::new(),
            interior: vec![0; words * ny],
            centre: first as isize - 1,
        }
    }

    fn opaque_plane(&self, z: isize, out: &mut [u64]) {
        let [nx, ny, nz] = self.volume.dims();
        if z < 0 || z as usize >= nz {
            out.fill(0);
            return;
        }
        let voxels = self.volume.voxels();
        for y in 0..ny {
            let start = nx * (y + ny * z as usize);
            opaque_mask(
                self.level,
                &voxels[start..start + nx],
                self.threshold,
                &mut out[y * self.words..][..self.words],
            );
        }
    }

    /// The plane's opaque masks eroded along x and y by `r`.
    fn eroded_plane(&self, z: isize, r: usize) -> Vec<u64> {
        let [_, ny, _] = self.volume.dims();
        let words = self.words;
        let mut opaque = vec![0u64; words * ny];
        self.opaque_plane(z, &mut opaque);
        let mut along_x = vec![0u64; words * ny];
        for (out, row) in along_x
            .chunks_exact_mut(words)
            .zip(opaque.chunks_exact(words))
        {
            for w in 0..words {
                let mut m = row[w];
                for k in 1..=r {
                    // Voxel x is kept if x − k and x + k are opaque too.
                    let left = (row[w] << k) | if w > 0 { row[w - 1] >> (64 - k) } else { 0 };
                    let right = (row[w] >> k)
                        | if w + 1 < words {
                            row[w + 1] << (64 - k)
                        } else {
                            0
                        };
                    m &= left & right;
                }
                out[w] = m;
            }
        }
        let mut eroded = vec![0u64; words * ny];
        for y in 0..ny {
            let out = &mut eroded[y * words..][..words];
            if y < r || y + r >= ny {
                continue; // a neighbour row lies outside the grid
            }
            out.copy_from_slice(&along_x[y * words..][..words]);
            for dy in 1..=r {
                let (above, below) = (
                    &along_x[(y - dy) * words..][..words],
                    &along_x[(y + dy) * words..][..words],
                );
                for ((o, &a), &b) in out.iter_mut().zip(above).zip(below) {
                    *o &= a & b;
                }
            }
        }
        eroded
    }

    /// Make plane z the current one (z increases by one each call).
    pub(crate) fn advance_to(&mut self, z: usize) {
        let z = z as isize;
        let mut opaque = std::mem::take(&mut self.opaque);
        self.opaque_plane(z, &mut opaque);
        self.opaque = opaque;
        self.centre = z;
        let Some(r) = self.radius else { return };
        let r_i = r as isize;
        while self.eroded.front().is_some_and(|(pz, _)| *pz < z - r_i) {
            self.eroded.pop_front();
        }
        let next = self.eroded.back().map_or(z - r_i, |(pz, _)| pz + 1);
        for pz in next..=z + r_i {
            let plane = self.eroded_plane(pz, r);
            self.eroded.push_back((pz, plane));
        }
        let nz = self.volume.dims()[2] as isize;
        if z < r_i || z + r_i >= nz {
            self.interior.fill(0);
            return;
        }
        self.interior.fill(u64::MAX);
        for (_, plane) in &self.eroded {
            for (i, &e) in self.interior.iter_mut().zip(plane) {
                *i &= e;
            }
        }
    }

    /// Scanline y of the current plane: (opaque masks, interior masks).
    pub(crate) fn row(&self, y: usize) -> (&[u64], &[u64]) {
        let w = self.words;
        (&self.opaque[y * w..][..w], &self.interior[y * w..][..w])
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
) {
    match estimator {
        CENTRAL => shade_pixels::<CENTRAL, S>(volume, stage, keys, shades),
        CUBIC => shade_pixels::<CUBIC, S>(volume, stage, keys, shades),
        SOBEL => shade_pixels::<SOBEL, S>(volume, stage, keys, shades),
        _ => shade_pixels::<ZUCKER_HUMMEL, S>(volume, stage, keys, shades),
    }
}

fn shade_pixels<const ESTIMATOR: u8, S: ShadeStage>(
    volume: &Volume,
    stage: &S,
    keys: &[u64],
    shades: &mut [u8],
) {
    let [nx, ny, _] = volume.dims();
    let mut last: Option<(u64, u8)> = None;
    for (shade, &key) in shades.iter_mut().zip(keys) {
        if key == EMPTY {
            *shade = 0;
            continue;
        }
        let index = key & 0xFFFF_FFFF;
        *shade = match last {
            Some((i, s)) if i == index => s,
            _ => {
                let i = index as usize;
                let voxel = [i % nx, (i / nx) % ny, i / (nx * ny)];
                let s = stage.shade(gradient_at::<ESTIMATOR>(volume, voxel), voxel);
                last = Some((index, s));
                s
            }
        };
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
fn neighbourhood(volume: &Volume, [x, y, z]: [usize; 3]) -> [u8; 27] {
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
    fn interior_masks_equal_a_direct_test_of_every_block() {
        for (dims, threshold) in [([70, 9, 8], 40u8), ([130, 7, 9], 30), ([5, 5, 5], 0)] {
            let volume = random_volume(dims, threshold as u64 + 3);
            let [nx, ny, nz] = dims;
            for radius in [1usize, 2] {
                let mut masks =
                    InteriorMasks::new(&volume, threshold, Some(radius), CpuLevel::current(), 0);
                for z in 0..nz {
                    masks.advance_to(z);
                    for y in 0..ny {
                        let (opaque, inside) = masks.row(y);
                        for x in 0..nx {
                            let r = radius as isize;
                            let expected = (-r..=r).all(|c| {
                                (-r..=r).all(|b| {
                                    (-r..=r).all(|a| {
                                        let (px, py, pz) =
                                            (x as isize + a, y as isize + b, z as isize + c);
                                        px >= 0
                                            && py >= 0
                                            && pz >= 0
                                            && volume
                                                .get(px as usize, py as usize, pz as usize)
                                                .is_some_and(|g| g >= threshold)
                                    })
                                })
                            });
                            assert_eq!(
                                inside[x / 64] >> (x % 64) & 1 == 1,
                                expected,
                                "{dims:?} r{radius} voxel {x},{y},{z}"
                            );
                            let opaque_here = volume.get(x, y, z).unwrap() >= threshold;
                            assert_eq!(opaque[x / 64] >> (x % 64) & 1 == 1, opaque_here);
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
        assert_eq!(occlusion_radius(&straight, 1), Some(1));
        assert_eq!(occlusion_radius(&straight, 2), Some(1));
        // Nothing is ever nearer: no proof, no skipping.
        let flat = projection([ONE, 0, 0], [0, ONE, 0], [0, 0, 0]);
        assert_eq!(occlusion_radius(&flat, 2), None);
        // Only voxels two pixels to the right are nearer: they never cover v's pixel.
        let sheared = projection([2 * ONE, 0, -ONE], [0, ONE, 0], [0, 0, 0]);
        assert_eq!(occlusion_radius(&sheared, 1), None);
    }
}
