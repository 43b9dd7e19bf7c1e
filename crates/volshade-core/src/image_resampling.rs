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
    // Each column's base x, weights and which of its two base columns lie
    // inside the base image, once: they depend on fx alone.
    let columns: Vec<Column> = (0..width)
        .map(|fx| {
            let sx = sample(fx as f64, bw, width as f64);
            let x0 = sx.floor();
            let tx = sx - x0;
            let inside = |x: f64| x >= 0.0 && x < bw;
            Column {
                x0: x0.max(0.0) as usize,
                weights: [1.0 - tx, tx],
                inside: [inside(x0), inside(x0 + 1.0)],
                first_outside: x0 < 0.0,
            }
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

/// A column of the output: its base columns x0 and x0 + 1, their bilinear
/// weights, and whether each lies inside the base image.
struct Column {
    /// The first base column inside the image (x0, or 0 when x0 is −1).
    x0: usize,
    weights: [f64; 2],
    inside: [bool; 2],
    /// x0 is −1: only x0 + 1 (stored in `x0`) can be read.
    first_outside: bool,
}

/// One output row: for each column, the covered-weighted bilinear mean of
/// the four base pixels around its sample position (weights multiplied
/// and summed in the same order for every pixel, so the bytes are those of
/// the direct formula).
fn magnify_row(
    base: &CoveredImage,
    columns: &[Column],
    y0: i64,
    ty: f64,
    pixels: &mut [u8],
    covered: &mut [bool],
) {
    let row = |y: i64| -> Option<(&[bool], &[u8])> {
        (y >= 0 && y < base.height as i64).then(|| {
            let start = y as usize * base.width;
            (
                &base.covered[start..][..base.width],
                &base.pixels[start..][..base.width],
            )
        })
    };
    let rows = [row(y0), row(y0 + 1)]
        .map(|r| r.filter(|(covered, _)| covered.contains(&true)));
    if rows.iter().all(Option::is_none) {
        return; // nothing covered in either base row: the output row stays background
    }
    let row_weights = [1.0 - ty, ty];
    for (fx, c) in columns.iter().enumerate() {
        let mut weight = 0.0;
        let mut sum = 0.0;
        for (r, &wy) in rows.iter().zip(&row_weights) {
            let Some((row_covered, row_pixels)) = r else {
                continue;
            };
            for dx in 0..2 {
                if !c.inside[dx] {
                    continue;
                }
                let x = if c.first_outside { c.x0 } else { c.x0 + dx };
                if row_covered[x] {
                    let w = c.weights[dx] * wy;
                    weight += w;
                    sum += w * row_pixels[x] as f64;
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
