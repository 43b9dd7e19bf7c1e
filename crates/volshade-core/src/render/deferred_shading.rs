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

struct KeyImage<'a> {
    keys: &'a mut [u64],
    width: usize,
    height: usize,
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
    fn splat<const FOOTPRINT: usize>(&mut self, x: i64, y: i64, key: u64) {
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
    let mut masks = vec![0u64; mask_words(nx)];
    let voxels = volume.voxels();
    for z in planes {
        for y in 0..ny {
            let stream_base = nx * (y + ny * z);
            opaque_mask(
                level,
                &voxels[stream_base..stream_base + nx],
                threshold,
                &mut masks,
            );
            // The incremental projection's position of voxel (0, y, z): the
            // adders' running sums are exact integers, so this equals them.
            let line_start = projection.at(0, y, z);
            for (word, &bits) in masks.iter().enumerate() {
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
                let neighbourhood = neighbourhood(volume, voxel);
                let window = CubicWindow::new(
                    &neighbourhood[0..9],
                    &neighbourhood[9..18],
                    &neighbourhood[18..27],
                    [1, 1],
                );
                // The centre of a 1×1 padded plane is at padded index 4.
                let s = stage.shade(window.gradient::<ESTIMATOR>(4), voxel);
                last = Some((index, s));
                s
            }
        };
    }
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
