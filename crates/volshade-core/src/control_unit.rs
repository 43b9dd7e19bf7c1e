//! The control unit (section 3): it merges the shading subsystem's shade and
//! the rotation subsystem's position of every opaque voxel into the image,
//! keeping for each pixel the voxel nearest the viewer.
//!
//! # Visibility
//! A voxel is *opaque* when its grey value is at least the threshold. Each
//! opaque voxel offers its shade to the pixels of its footprint with a 64-bit
//! key: the depth (fixed point, 8 fraction bits, biased to unsigned) in the
//! high 32 bits and the voxel's stream index in the low 32. The smallest key
//! wins, so a depth tie goes to the voxel earlier in the stream. Keys are
//! unique per voxel, so the winner of a pixel is a function of the volume and
//! the view alone: it does not depend on the order in which voxels arrive, on
//! how the volume is cut into slabs, or on the number of threads.
//!
//! # Volumes of more than 2³² voxels
//! The key keeps the stream index's low 32 bits (the hardware's register).
//! Voxels that tie at a pixel lie within a few planes of each other, far
//! fewer than 2³² stream positions apart, so their low bits still differ
//! and the key stays unique where it matters. The shading stage recovers
//! the whole index from where the voxel projects ([`WideIndex`]): the
//! pixel and depth place its plane within a known reach, and one index of
//! those planes has the key's low bits.
//!
//! # Slabs
//! The paper's parallel processing elements each render a subvolume (a slab
//! of planes) into their own depth image; [`DepthImage::merge`] combines two
//! images by the same key comparison, so any number of slabs merged in any
//! order gives the same bytes as one element rendering the whole volume.
//!
//! # Footprints
//! A voxel offers itself either to the one pixel its centre falls in, or to
//! the 2×2 pixels whose centres lie within one pixel (on each axis) of its
//! projected centre. The renderer chooses per frame (see `render`); the 2×2
//! footprint covers the whole projected voxel cell whenever the cell's
//! half-diagonal projects to at most one pixel, so a solid has no holes.

use crate::axonometric_projection::FRACTION_BITS;

/// Key of a pixel no voxel reached.
pub const EMPTY: u64 = u64::MAX;

/// The visibility key of a voxel at fixed-point depth `depth` with stream index `index`.
#[inline(always)]
pub fn visibility_key(depth: i64, index: usize) -> u64 {
    let coarse = (depth >> (FRACTION_BITS - 8)) + (1i64 << 31);
    let coarse = coarse.clamp(0, u32::MAX as i64) as u64;
    (coarse << 32) | (index as u64 & 0xFFFF_FFFF)
}

/// How a frame of a volume past 2³² voxels recovers a winner's stream
/// index from its key's low 32 bits, its pixel and its depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WideIndex {
    /// ∂z/∂(X, Y, D) of the projection inverted, and z at X = Y = D = 0.
    per: [f64; 3],
    at_origin: f64,
    /// How many planes the voxel's can lie from the estimate: its centre
    /// within a pixel of the pixel's centre, its depth within 1/256 pixel.
    reach: f64,
    /// Voxels a plane.
    plane: u64,
}

impl WideIndex {
    /// The recovery for a frame of `projection` over a grid of `dims`: none
    /// when every stream index fits 32 bits; refused when a plane times the
    /// planes the estimate spans could reach 2³² stream positions.
    pub fn of(
        projection: &crate::axonometric_projection::AxonometricProjection,
        dims: [usize; 3],
    ) -> Result<Option<Self>, crate::Error> {
        let voxels = dims.iter().map(|&d| d as u128).product::<u128>();
        if voxels <= 1 << 32 {
            return Ok(None);
        }
        let one = crate::axonometric_projection::ONE as f64;
        // m[out][axis] = ∂out/∂axis, and its inverse's row for z.
        let m: [[f64; 3]; 3] = std::array::from_fn(|out| {
            std::array::from_fn(|axis| projection.step[axis][out] as f64 / one)
        });
        let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
        let per = [
            (m[1][0] * m[2][1] - m[1][1] * m[2][0]) / det,
            (m[0][1] * m[2][0] - m[0][0] * m[2][1]) / det,
            (m[0][0] * m[1][1] - m[0][1] * m[1][0]) / det,
        ];
        let o = projection.origin.map(|v| v as f64 / one);
        let at_origin = -(per[0] * o[0] + per[1] * o[1] + per[2] * o[2]);
        let reach = per[0].abs() + per[1].abs() + per[2].abs() / 256.0 + 1e-3;
        let plane = (dims[0] * dims[1]) as u64;
        let span = plane as f64 * (2.0 * reach + 2.0);
        if !det.is_normal() || span > (1u64 << 32) as f64 {
            return Err(crate::Error::OutOfRange {
                name: "a plane of a volume past 2^32 voxels",
                value: format!("{} x {} voxels at this view", dims[0], dims[1]),
                range: "planes x (2 x planes a pixel spans + 2) under 2^32 voxels",
            });
        }
        Ok(Some(WideIndex {
            per,
            at_origin,
            reach,
            plane,
        }))
    }

    /// The stream index of the voxel whose key won base pixel (x, y).
    #[inline]
    pub fn index(&self, key: u64, x: usize, y: usize) -> u64 {
        let depth = ((key >> 32) as f64 - (1u64 << 31) as f64) / 256.0;
        let z = self.at_origin
            + self.per[0] * (x as f64 + 0.5)
            + self.per[1] * (y as f64 + 0.5)
            + self.per[2] * depth;
        let first = (z - self.reach).floor().max(0.0) as u64 * self.plane;
        // The one index from `first` on whose low 32 bits are the key's.
        first + ((key & 0xFFFF_FFFF).wrapping_sub(first) & 0xFFFF_FFFF)
    }
}

/// The pixels a voxel projected at fixed-point (X, Y) offers itself to,
/// as indices into a `width × height` image (pixels outside it are left
/// out): `FOOTPRINT` 1 is the pixel containing the centre, 2 the 2×2 pixels
/// whose centres lie within one pixel of it on each axis. The one footprint
/// of the library: the depth image, the key image and the reference all
/// splat through it.
#[inline(always)]
pub fn footprint<const FOOTPRINT: usize>(
    x: i64,
    y: i64,
    width: usize,
    height: usize,
    mut pixel: impl FnMut(usize),
) {
    let inside = |px: i64, py: i64| px >= 0 && py >= 0 && px < width as i64 && py < height as i64;
    if FOOTPRINT == 1 {
        let (px, py) = (x >> FRACTION_BITS, y >> FRACTION_BITS);
        if inside(px, py) {
            pixel(px as usize + width * py as usize);
        }
    } else {
        let half = 1i64 << (FRACTION_BITS - 1);
        let px = (x - half) >> FRACTION_BITS;
        let py = (y - half) >> FRACTION_BITS;
        if px >= 0 && py >= 0 && px + 1 < width as i64 && py + 1 < height as i64 {
            // The whole 2×2 footprint is inside: no per-pixel checks.
            let i = px as usize + width * py as usize;
            for j in [i, i + 1, i + width, i + width + 1] {
                pixel(j);
            }
        } else {
            for (qx, qy) in [(px, py), (px + 1, py), (px, py + 1), (px + 1, py + 1)] {
                if inside(qx, qy) {
                    pixel(qx as usize + width * qy as usize);
                }
            }
        }
    }
}

/// The visibility pass's image, or a band of its rows owned by one
/// processing element: for each pixel the smallest key offered so far, no
/// shade (the shading pass shades each pixel's winner afterwards). Offers
/// to pixels outside the band are dropped, so elements that share one
/// image by rows need no merge.
pub(crate) struct KeyBand<'a> {
    pub(crate) keys: &'a mut [u64],
    pub(crate) width: usize,
    /// The band's first row in the whole image, and its number of rows.
    pub(crate) first_row: usize,
    pub(crate) rows: usize,
    /// The first row's fixed-point Y.
    y_offset: i64,
}

impl<'a> KeyBand<'a> {
    /// Rows `first_row..` of an image `width` wide: as many as `keys` holds.
    pub(crate) fn new(keys: &'a mut [u64], width: usize, first_row: usize) -> Self {
        let rows = keys.len() / width.max(1);
        KeyBand {
            keys,
            width,
            first_row,
            rows,
            y_offset: (first_row as i64) << FRACTION_BITS,
        }
    }

    #[inline(always)]
    pub(crate) fn splat<const FOOTPRINT: usize>(&mut self, x: i64, y: i64, key: u64) {
        let keys = &mut *self.keys;
        // Branch-free: whether a key wins is data the predictor cannot learn.
        footprint::<FOOTPRINT>(x, y - self.y_offset, self.width, self.rows, |i| {
            keys[i] = keys[i].min(key)
        });
    }
}

/// Merge the processing elements' key images (`width` wide) by minimum,
/// in bands of rows on `threads` elements: the same for any order of
/// images and any split. Precondition: equal sizes.
pub(crate) fn merge_keys(images: Vec<Vec<u64>>, width: usize, threads: usize) -> Vec<u64> {
    let mut images = images.into_iter();
    let mut merged = images.next().unwrap_or_default();
    let others: Vec<Vec<u64>> = images.collect();
    if others.is_empty() {
        return merged;
    }
    crate::processing_elements::for_each_band(threads, &mut merged, width, |row, band| {
        let rows = row * width..row * width + band.len();
        for other in &others {
            for (m, &k) in band.iter_mut().zip(&other[rows.clone()]) {
                *m = (*m).min(k);
            }
        }
    });
    merged
}

/// A depth image: for each pixel the key and shade of the nearest voxel so far.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthImage {
    width: usize,
    height: usize,
    keys: Vec<u64>,
    shades: Vec<u8>,
}

impl DepthImage {
    /// An empty image (every key [`EMPTY`], every shade 0).
    pub fn new(width: usize, height: usize) -> Self {
        DepthImage {
            width,
            height,
            keys: vec![EMPTY; width * height],
            shades: vec![0; width * height],
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    pub fn shades(&self) -> &[u8] {
        &self.shades
    }

    pub fn keys(&self) -> &[u64] {
        &self.keys
    }

    /// Whether pixel i was reached by any voxel.
    pub fn is_covered(&self, i: usize) -> bool {
        self.keys[i] != EMPTY
    }

    /// Offer a shade to pixel (px, py); pixels outside the image are ignored.
    #[inline(always)]
    pub fn offer(&mut self, px: i64, py: i64, key: u64, shade: u8) {
        if px < 0 || py < 0 || px >= self.width as i64 || py >= self.height as i64 {
            return;
        }
        self.offer_at(px as usize + self.width * py as usize, key, shade);
    }

    #[inline(always)]
    fn offer_at(&mut self, i: usize, key: u64, shade: u8) {
        if key < self.keys[i] {
            self.keys[i] = key;
            self.shades[i] = shade;
        }
    }

    /// Offer a voxel projected at fixed-point (X, Y) to its [`footprint`].
    #[inline(always)]
    pub fn splat<const FOOTPRINT: usize>(&mut self, x: i64, y: i64, key: u64, shade: u8) {
        footprint::<FOOTPRINT>(x, y, self.width, self.height, |i| {
            self.offer_at(i, key, shade)
        });
    }

    /// Merge another processing element's image (same size) by depth.
    /// Precondition: equal dimensions.
    pub fn merge(&mut self, other: &DepthImage) {
        for ((key, shade), (&k, &s)) in self
            .keys
            .iter_mut()
            .zip(self.shades.iter_mut())
            .zip(other.keys.iter().zip(other.shades.iter()))
        {
            if k < *key {
                *key = k;
                *shade = s;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Past 2³² voxels: for voxels anywhere in a 2048 × 2048 × 1100 grid
    /// (and a 4095 × 4095 × 300 one), at random views, scales and
    /// footprints, every pixel a voxel's footprint offers its key to
    /// recovers its whole stream index from the key's low 32 bits, the
    /// pixel and the depth; a grid whose planes are too large for that is
    /// refused, and a grid of at most 2³² voxels needs no recovery.
    #[test]
    fn past_2_32_voxels_every_footprint_pixel_recovers_the_whole_stream_index() {
        use crate::axonometric_projection::{rotation_from_degrees, AxonometricProjection};
        let mut rng = crate::test_support::SplitMix64(29);
        let mut checked = 0;
        for dims in [[2048, 2048, 1100], [4095, 4095, 300]] {
            let [nx, ny, nz] = dims;
            assert!((nx * ny * nz) as u64 > 1 << 32);
            for _ in 0..40 {
                let degrees = [0, 1, 2].map(|_| 360.0 * rng.next_f64() - 180.0);
                let spacing = [1.0, 1.0, 0.5 + 2.0 * rng.next_f64()];
                let scale = 0.2 + rng.next_f64();
                let pivot = dims.map(|d| d as f64 / 2.0);
                let projection = AxonometricProjection::new(
                    &rotation_from_degrees(degrees),
                    spacing,
                    scale,
                    pivot,
                    [1000.0, 1000.0],
                );
                let wide = WideIndex::of(&projection, dims).unwrap().unwrap();
                for _ in 0..200 {
                    let q = dims.map(|d| (rng.next_u64() % d as u64) as usize);
                    let at: [i64; 3] = std::array::from_fn(|out| {
                        projection.origin[out]
                            + (0..3)
                                .map(|a| projection.step[a][out] * q[a] as i64)
                                .sum::<i64>()
                    });
                    let index = q[0] + nx * (q[1] + ny * q[2]);
                    let key = visibility_key(at[2], index);
                    let mut check = |i: usize| {
                        let (x, y) = (i % 4000, i / 4000);
                        assert_eq!(
                            wide.index(key, x, y),
                            index as u64,
                            "{q:?} at ({x}, {y}), {degrees:?}"
                        );
                        checked += 1;
                    };
                    footprint::<1>(at[0], at[1], 4000, 4000, &mut check);
                    footprint::<2>(at[0], at[1], 4000, 4000, &mut check);
                }
            }
        }
        assert!(checked > 30_000, "{checked} pixels checked");
        let flat = AxonometricProjection::new(
            &rotation_from_degrees([0.0; 3]),
            [1.0; 3],
            1.0,
            [0.0; 3],
            [0.0; 2],
        );
        assert_eq!(WideIndex::of(&flat, [2048, 2048, 1024]).unwrap(), None);
        let e = WideIndex::of(&flat, [65535, 65535, 2]).unwrap_err();
        assert!(e.to_string().contains("65535 x 65535"), "{e}");
    }

    #[test]
    fn nearer_voxel_wins_and_ties_go_to_the_earlier_stream_index() {
        let mut img = DepthImage::new(2, 1);
        img.offer(0, 0, visibility_key(5 << 16, 9), 10);
        img.offer(0, 0, visibility_key(-3 << 16, 20), 20);
        assert_eq!(img.shades()[0], 20);
        img.offer(0, 0, visibility_key(-3 << 16, 4), 30);
        assert_eq!(img.shades()[0], 30);
        img.offer(0, 0, visibility_key(-3 << 16, 5), 40);
        assert_eq!(img.shades()[0], 30);
        assert!(!img.is_covered(1));
        img.offer(7, 0, 0, 1); // outside: ignored
    }

    #[test]
    fn merge_is_order_independent() {
        let mut a = DepthImage::new(3, 1);
        let mut b = DepthImage::new(3, 1);
        a.offer(0, 0, visibility_key(1 << 16, 1), 1);
        b.offer(0, 0, visibility_key(0, 2), 2);
        b.offer(2, 0, visibility_key(9, 3), 3);
        let mut ab = a.clone();
        ab.merge(&b);
        let mut ba = b.clone();
        ba.merge(&a);
        assert_eq!(ab, ba);
        assert_eq!(ab.shades(), &[2, 0, 3]);
    }

    #[test]
    fn two_by_two_footprint_claims_pixels_within_one_pixel() {
        let mut img = DepthImage::new(4, 4);
        // Centre at (1.75, 2.25) pixels: pixels 1..=2 in x, 1..=2 in y.
        img.splat::<2>(7 << 14, 9 << 14, 0, 9);
        let covered: Vec<usize> = (0..16).filter(|&i| img.is_covered(i)).collect();
        assert_eq!(covered, vec![5, 6, 9, 10]);
    }
}
