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
//!
//! The weights are fixed point, 16 fraction bits per axis, so a pixel's
//! four products sum to exactly 2³² when all four taps are covered and its
//! shade is a shift, not a division; only silhouette pixels divide. The
//! direct formula in floating point is kept in the tests, which hold this
//! within one grey level of it.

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
    // Each column's two base columns (clamped into the image) and their
    // weights (0 for a column outside it), once: they depend on fx alone.
    let columns: Vec<Taps> = (0..width)
        .map(|fx| Taps::new(sample(fx as f64, bw, width as f64), base.width))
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
            let rows = Taps::new(
                sample((first_row + r) as f64, bh, height as f64),
                base.height,
            );
            magnify_row(base, &columns, &rows, pixels, covered);
        }
    });
    CoveredImage {
        width,
        height,
        pixels,
        covered,
    }
}

/// One output coordinate's two base samples along an axis: indices (clamped
/// into the base image) and fixed-point weights summing to 2¹⁶ (a sample
/// outside the base image weighs 0).
struct Taps {
    index: [usize; 2],
    weight: [u64; 2],
}

impl Taps {
    const ONE: u64 = 1 << 16;

    fn new(position: f64, size: usize) -> Taps {
        let p0 = position.floor();
        let t = ((position - p0) * Self::ONE as f64).round() as u64;
        let weight = [Self::ONE - t, t];
        let mut taps = Taps {
            index: [0; 2],
            weight: [0; 2],
        };
        for k in 0..2 {
            let p = p0 + k as f64;
            if p >= 0.0 && p < size as f64 {
                taps.index[k] = p as usize;
                taps.weight[k] = weight[k];
            }
        }
        taps
    }
}

/// One output row: for each column, the covered-weighted bilinear mean of
/// the four base pixels around its sample position.
fn magnify_row(
    base: &CoveredImage,
    columns: &[Taps],
    rows: &Taps,
    pixels: &mut [u8],
    covered: &mut [bool],
) {
    let w = base.width;
    let row = |k: usize| {
        let start = rows.index[k] * w;
        (
            &base.covered[start..start + w],
            &base.pixels[start..start + w],
            rows.weight[k],
        )
    };
    let (c0, p0, wy0) = row(0);
    let (c1, p1, wy1) = row(1);
    let live = |c: &[bool], wy: u64| wy > 0 && c.contains(&true);
    if !live(c0, wy0) && !live(c1, wy1) {
        return; // nothing covered in either base row: the output row stays background
    }
    const ALL: u64 = 1 << 32;
    for (fx, t) in columns.iter().enumerate() {
        let [xa, xb] = t.index;
        let [wa, wb] = t.weight;
        // Each tap's weight, 0 where it is uncovered.
        let taps = [
            (wa * wy0 * c0[xa] as u64, p0[xa]),
            (wb * wy0 * c0[xb] as u64, p0[xb]),
            (wa * wy1 * c1[xa] as u64, p1[xa]),
            (wb * wy1 * c1[xb] as u64, p1[xb]),
        ];
        let weight: u64 = taps.iter().map(|t| t.0).sum();
        if weight < ALL / 2 {
            continue;
        }
        let sum: u64 = taps.iter().map(|&(w, p)| w * p as u64).sum();
        covered[fx] = true;
        pixels[fx] = if weight == ALL {
            ((sum + ALL / 2) >> 32) as u8
        } else {
            ((sum + weight / 2) / weight) as u8
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The direct formula in floating point: the definition.
    fn magnify_direct(
        base: &CoveredImage,
        width: usize,
        height: usize,
        factor: f64,
    ) -> CoveredImage {
        let mut out = CoveredImage {
            width,
            height,
            pixels: vec![0; width * height],
            covered: vec![false; width * height],
        };
        let sample =
            |c: f64, b: usize, f: usize| b as f64 / 2.0 + (c + 0.5 - f as f64 / 2.0) / factor - 0.5;
        for fy in 0..height {
            for fx in 0..width {
                let (sx, sy) = (
                    sample(fx as f64, base.width, width),
                    sample(fy as f64, base.height, height),
                );
                let (x0, y0) = (sx.floor(), sy.floor());
                let (tx, ty) = (sx - x0, sy - y0);
                let (mut weight, mut sum) = (0.0, 0.0);
                for (dy, wy) in [(0.0, 1.0 - ty), (1.0, ty)] {
                    for (dx, wx) in [(0.0, 1.0 - tx), (1.0, tx)] {
                        let (x, y) = (x0 + dx, y0 + dy);
                        if x < 0.0 || y < 0.0 || x >= base.width as f64 || y >= base.height as f64 {
                            continue;
                        }
                        let i = x as usize + base.width * y as usize;
                        if base.covered[i] {
                            weight += wx * wy;
                            sum += wx * wy * base.pixels[i] as f64;
                        }
                    }
                }
                if weight >= 0.5 {
                    out.covered[fx + width * fy] = true;
                    out.pixels[fx + width * fy] = (sum / weight).round() as u8;
                }
            }
        }
        out
    }

    #[test]
    fn fixed_point_weights_stay_within_one_grey_level_of_the_direct_formula() {
        let mut rng = crate::test_support::SplitMix64(9);
        for (bw, bh, factor) in [(40, 31, 1.05), (17, 23, 3.7), (64, 64, 1.5), (9, 5, 7.3)] {
            let base = CoveredImage {
                width: bw,
                height: bh,
                pixels: (0..bw * bh).map(|_| rng.next_u64() as u8).collect(),
                covered: (0..bw * bh)
                    .map(|_| !rng.next_u64().is_multiple_of(5))
                    .collect(),
            };
            let (w, h) = ((bw as f64 * factor) as usize, (bh as f64 * factor) as usize);
            let fast = magnify(&base, w, h, factor);
            let direct = magnify_direct(&base, w, h, factor);
            let mut coverage_differs = 0;
            for i in 0..w * h {
                if fast.covered[i] != direct.covered[i] {
                    coverage_differs += 1; // a weight within 2⁻¹⁶ of ½
                } else if fast.covered[i] {
                    let d = (fast.pixels[i] as i32 - direct.pixels[i] as i32).abs();
                    assert!(
                        d <= 1,
                        "{bw}x{bh} ×{factor}: pixel {i} {} vs {}",
                        fast.pixels[i],
                        direct.pixels[i]
                    );
                }
            }
            assert!(
                coverage_differs * 1000 <= w * h,
                "{coverage_differs} of {}",
                w * h
            );
        }
    }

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
