//! The final 2-D step: magnifying the base image to the requested zoom.
//!
//! The voxel pipeline projects one sample per voxel, so it cannot by itself
//! fill an image in which voxels are many pixels apart: splatting bigger
//! footprints would give blocks, points would give a scatter of dots. Instead
//! the renderer draws a *base image* at a scale where every voxel cell covers
//! at most about a pixel, then this stage magnifies it by bilinear
//! interpolation, as shear-warp renderers finish with a 2-D warp.
//!
//! Coverage is interpolated with the shades: a final pixel is covered when the
//! bilinear weights of its covered base pixels sum to at least ½, and its shade
//! is the weighted mean of those covered base pixels alone, so silhouettes are
//! smooth curves and the background never darkens an edge. Inside a solid's
//! silhouette every base pixel is covered, so no final pixel there is empty.

/// A shaded image with a coverage flag per pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct CoveredImage {
    pub width: usize,
    pub height: usize,
    /// Shades, row-major, 0 where uncovered.
    pub pixels: Vec<u8>,
    pub covered: Vec<bool>,
}

/// Magnify `base` into a `width × height` image where final pixel centre
/// (fx + ½, fy + ½) samples base position
/// `(base_centre + (f + ½ − final_centre) / factor)` in base pixel units.
pub fn magnify(base: &CoveredImage, width: usize, height: usize, factor: f64) -> CoveredImage {
    magnify_on(base, width, height, factor, 1)
}

/// [`magnify`] with the rows shared among `threads` threads: the same bytes.
pub fn magnify_on(
    base: &CoveredImage,
    width: usize,
    height: usize,
    factor: f64,
    threads: usize,
) -> CoveredImage {
    let mut pixels = vec![0u8; width * height];
    let mut covered = vec![false; width * height];
    let (bw, bh) = (base.width as f64, base.height as f64);
    let sample = |coordinate: f64, base_size: f64, final_size: f64| {
        base_size / 2.0 + (coordinate + 0.5 - final_size / 2.0) / factor - 0.5
    };
    // Each column's base x and weight, once: sx depends on fx alone.
    let columns: Vec<(f64, f64)> = (0..width)
        .map(|fx| {
            let sx = sample(fx as f64, bw, width as f64);
            let x0 = sx.floor();
            (x0, sx - x0)
        })
        .collect();
    let rows_per_band = height.div_ceil(threads.clamp(1, 64)).max(16);
    let bands: Vec<_> = pixels
        .chunks_mut(rows_per_band * width)
        .zip(covered.chunks_mut(rows_per_band * width))
        .enumerate()
        .collect();
    crate::processing_elements::for_each(threads, bands, |(band, (pixels, covered))| {
        let first_row = band * rows_per_band;
        for (r, (pixels, covered)) in pixels
            .chunks_mut(width)
            .zip(covered.chunks_mut(width))
            .enumerate()
        {
            let sy = sample((first_row + r) as f64, bh, height as f64);
            let y0 = sy.floor();
            let ty = sy - y0;
            magnify_row(base, &columns, y0 as i64, ty, pixels, covered);
        }
    });
    CoveredImage {
        width,
        height,
        pixels,
        covered,
    }
}

/// One output row: for each column, the covered-weighted bilinear mean of
/// the four base pixels around its sample position.
fn magnify_row(
    base: &CoveredImage,
    columns: &[(f64, f64)],
    y0: i64,
    ty: f64,
    pixels: &mut [u8],
    covered: &mut [bool],
) {
    let row_covered = |y: i64| -> Option<&[bool]> {
        (y >= 0 && y < base.height as i64)
            .then(|| &base.covered[y as usize * base.width..][..base.width])
    };
    let (above, below) = (row_covered(y0), row_covered(y0 + 1));
    if above.is_none_or(|r| !r.contains(&true)) && below.is_none_or(|r| !r.contains(&true)) {
        return; // nothing covered in either base row: the output row stays background
    }
    for (fx, &(x0, tx)) in columns.iter().enumerate() {
        let mut weight = 0.0;
        let mut sum = 0.0;
        for (dy, wy) in [(0, 1.0 - ty), (1, ty)] {
            for (dx, wx) in [(0, 1.0 - tx), (1, tx)] {
                let (x, y) = (x0 as i64 + dx, y0 + dy);
                if x < 0 || y < 0 || x >= base.width as i64 || y >= base.height as i64 {
                    continue;
                }
                let i = x as usize + base.width * y as usize;
                if base.covered[i] {
                    let w = wx * wy;
                    weight += w;
                    sum += w * base.pixels[i] as f64;
                }
            }
        }
        if weight >= 0.5 {
            covered[fx] = true;
            pixels[fx] = (sum / weight).round() as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threads_do_not_change_a_byte() {
        let mut rng = crate::test_support::SplitMix64(4);
        let (w, h) = (37, 23);
        let base = CoveredImage {
            width: w,
            height: h,
            pixels: (0..w * h).map(|_| rng.next_u64() as u8).collect(),
            covered: (0..w * h).map(|i| (i / 7) % 3 != 0 && i > 60).collect(),
        };
        let one = magnify_on(&base, 150, 97, 3.7, 1);
        for threads in [2, 3, 8] {
            assert_eq!(
                magnify_on(&base, 150, 97, 3.7, threads),
                one,
                "{threads} threads"
            );
        }
        assert_eq!(magnify(&base, 150, 97, 3.7), one);
    }

    #[test]
    fn a_fully_covered_base_magnifies_without_holes_and_interpolates() {
        let base = CoveredImage {
            width: 2,
            height: 1,
            pixels: vec![0, 200],
            covered: vec![true, true],
        };
        let out = magnify(&base, 8, 4, 4.0);
        // Rows: final y centres sample base y −0.375..0.375 → covered weight ≥ ½ on the middle rows.
        assert!(out.covered[8..16].iter().all(|&c| c));
        // Shades rise monotonically from left to right, from 0 to 200.
        let row: Vec<u8> = out.pixels[8..16].to_vec();
        assert!(row.windows(2).all(|w| w[0] <= w[1]), "{row:?}");
        assert_eq!((row[0], row[7]), (0, 200));
    }

    #[test]
    fn uncovered_neighbours_do_not_darken_the_edge() {
        let base = CoveredImage {
            width: 3,
            height: 3,
            pixels: vec![0, 0, 0, 0, 100, 0, 0, 0, 0],
            covered: vec![false, false, false, false, true, false, false, false, false],
        };
        let out = magnify(&base, 12, 12, 4.0);
        for (p, c) in out.pixels.iter().zip(&out.covered) {
            assert_eq!(*p, if *c { 100 } else { 0 });
        }
        assert!(out.covered.iter().filter(|&&c| c).count() > 4);
    }
}
