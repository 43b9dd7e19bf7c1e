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
