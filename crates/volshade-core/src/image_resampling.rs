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
    let mut pixels = vec![0u8; width * height];
    let mut covered = vec![false; width * height];
    let (bw, bh) = (base.width as f64, base.height as f64);
    let sample = |coordinate: f64, base_size: f64, final_size: f64| {
        base_size / 2.0 + (coordinate + 0.5 - final_size / 2.0) / factor - 0.5
    };
    for fy in 0..height {
        let sy = sample(fy as f64, bh, height as f64);
        let y0 = sy.floor();
        let ty = sy - y0;
        for fx in 0..width {
            let sx = sample(fx as f64, bw, width as f64);
            let x0 = sx.floor();
            let tx = sx - x0;
            let mut weight = 0.0;
            let mut sum = 0.0;
            for (dy, wy) in [(0, 1.0 - ty), (1, ty)] {
                for (dx, wx) in [(0, 1.0 - tx), (1, tx)] {
                    let (x, y) = (x0 as i64 + dx, y0 as i64 + dy);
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
                let o = fx + width * fy;
                covered[o] = true;
                pixels[o] = (sum / weight).round() as u8;
            }
        }
    }
    CoveredImage {
        width,
        height,
        pixels,
        covered,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
