//! The warp (the shear-warp factorisation's second half): the intermediate
//! image mapped to the final one by a 2-D affine map, bilinear; for
//! compositing the accumulators over the background, for the projections
//! the values through the colour map; then the frame's grey image (the
//! luminance of a colour frame).

use crate::frame_plan::FramePlan;
use crate::image_resampling::CoveredImage;
use crate::processing_elements;
use crate::shear_warp::{CompositePlan, ProjectionPlan, ShearWarp};

/// `x.floor()` for |x| < 2⁶³, inline: the baseline x86-64 target has no
/// rounding instruction, and `floor` there is a call into libm.
#[inline(always)]
pub(crate) fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// `(v · 255).round().clamp(0, 255) as u8`, inline (see [`floor`]).
#[inline(always)]
pub(crate) fn to_byte(v: f32) -> u8 {
    round_to_byte(v * 255.0)
}

/// `y.round().clamp(0, 255) as u8`, inline (see [`floor`]): for
/// 0 < y < 255 the sum y + 0.5 is exact in f64, so its truncation is y
/// rounded half away from zero.
#[inline(always)]
pub(crate) fn round_to_byte(y: f32) -> u8 {
    if y > 0.0 && y < 255.0 {
        (y as f64 + 0.5) as u8
    } else if y >= 255.0 {
        255
    } else {
        // Not above 0, or NaN.
        0
    }
}

/// Final pixel (x, y)'s centre on the intermediate image: the four
/// intermediate pixels around it and their bilinear weights.
#[inline(always)]
pub(crate) fn taps(sw: &ShearWarp, x: usize, y: usize) -> [(isize, isize, f32); 4] {
    let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
    let m = &sw.to_intermediate;
    let u = m[0][0] * px + m[0][1] * py + m[0][2];
    let v = m[1][0] * px + m[1][1] * py + m[1][2];
    let (u0, v0) = (floor(u), floor(v));
    let (fu, fv) = ((u - u0) as f32, (v - v0) as f32);
    let (u0, v0) = (u0 as isize, v0 as isize);
    [
        (u0, v0, (1.0 - fu) * (1.0 - fv)),
        (u0 + 1, v0, fu * (1.0 - fv)),
        (u0, v0 + 1, (1.0 - fu) * fv),
        (u0 + 1, v0 + 1, fu * fv),
    ]
}

/// The warp of a composited intermediate image: premultiplied colour and
/// opacity resampled, the background under the rest.
pub(crate) fn warp_composite<const C: usize>(
    plan: &FramePlan,
    c: &CompositePlan,
    sw: &ShearWarp,
    intermediate: &[[f32; C]],
    reach: ([usize; 2], [usize; 2]),
) -> (CoveredImage, Option<Vec<[u8; 3]>>) {
    assert!(
        c.grey || C == 4,
        "a colour frame's accumulators hold colour"
    );
    let [width, height] = plan.image_size;
    let background = c.background.map(|v| v as f32 / 255.0);
    // A pixel no tap of which is inside: nothing over the background.
    let empty = (
        if c.grey {
            [to_byte(background[0]); 3]
        } else {
            background.map(to_byte)
        },
        false,
    );
    // Each row's work is its tapped span: the bands balance those. Each
    // element builds its band's rows of the frame's grey pixels, coverage
    // and (for colour) RGB, joined in band order.
    let spans: Vec<std::ops::Range<usize>> = (0..height)
        .map(|y| tapped_span(sw, y, width, reach))
        .collect();
    let weights: Vec<u64> = spans.iter().map(|xs| xs.len() as u64 + 1).collect();
    let bands = processing_elements::weighted_bands(plan.threads, height, &weights);
    let parts = processing_elements::map(plan.threads, &bands, |rows| {
        let n = rows.len() * width;
        let grey_of = |rgb: [u8; 3]| {
            if c.grey {
                rgb[0]
            } else {
                round_to_byte(
                    0.2126 * rgb[0] as f32 + 0.7152 * rgb[1] as f32 + 0.0722 * rgb[2] as f32,
                )
            }
        };
        let mut pixels = vec![grey_of(empty.0); n];
        let mut covered = vec![false; n];
        let mut colour = (!c.grey).then(|| vec![empty.0; n]);
        let (mut accs, mut inside) = (vec![[0f32; C]; width], vec![false; width]);
        let level = plan.cpu;
        for (r, y) in rows.enumerate() {
            let xs = spans[y].clone();
            let (accs, inside) = (&mut accs[..xs.len()], &mut inside[..xs.len()]);
            crate::simd::vectorised(
                level,
                #[inline(always)]
                || warp_row(sw, intermediate, y, xs.start, accs, inside),
            );
            for ((x, acc), &inside) in xs.clone().zip(accs.iter_mut()).zip(inside.iter()) {
                if !inside {
                    *acc = warp_taps(sw, intermediate, x, y);
                }
            }
            if c.grey {
                // Grey over the background, in one pass that vectorises.
                let at = r * width + xs.start;
                let pixels = &mut pixels[at..at + xs.len()];
                let covered = &mut covered[at..at + xs.len()];
                let accs = &*accs;
                crate::simd::vectorised(
                    level,
                    #[inline(always)]
                    || {
                        for ((p, cov), acc) in pixels.iter_mut().zip(covered).zip(accs) {
                            *p = to_byte(acc[0] + (1.0 - acc[C - 1]) * background[0]);
                            *cov = acc[C - 1] > 0.0;
                        }
                    },
                );
                continue;
            }
            for (x, acc) in xs.zip(accs.iter()) {
                let acc = *acc;
                let rest = 1.0 - acc[C - 1];
                let rgb = if c.grey {
                    [to_byte(acc[0] + rest * background[0]); 3]
                } else {
                    [0, 1, 2].map(|ch| to_byte(acc[ch] + rest * background[ch]))
                };
                let i = r * width + x;
                pixels[i] = grey_of(rgb);
                covered[i] = acc[C - 1] > 0.0;
                if let Some(colour) = &mut colour {
                    colour[i] = rgb;
                }
            }
        }
        (pixels, covered, colour)
    });
    let mut image = CoveredImage {
        width,
        height,
        pixels: Vec::with_capacity(width * height),
        covered: Vec::with_capacity(width * height),
    };
    let mut colour = (!c.grey).then(|| Vec::with_capacity(width * height));
    for (pixels, covered, rgb) in parts {
        image.pixels.extend_from_slice(&pixels);
        image.covered.extend_from_slice(&covered);
        if let (Some(all), Some(rgb)) = (&mut colour, rgb) {
            all.extend_from_slice(&rgb);
        }
    }
    (image, colour)
}

/// [`warp_taps`] of final row y's pixels from `x0` on, one per entry of
/// `accs`, for those all four taps of which are inside (`inside`): in one
/// pass that vectorises, each tap's index clamped so that every pixel's
/// reads are in the image (the others' sums are not used).
#[inline(always)]
pub(crate) fn warp_row<const C: usize>(
    sw: &ShearWarp,
    intermediate: &[[f32; C]],
    y: usize,
    x0: usize,
    accs: &mut [[f32; C]],
    inside: &mut [bool],
) {
    let [iw, ih] = sw.size;
    if iw < 2 || ih < 2 {
        return inside.fill(false);
    }
    let (last_u, last_v) = (iw as isize - 2, ih as isize - 2);
    for (j, (acc, inside)) in accs.iter_mut().zip(inside.iter_mut()).enumerate() {
        let taps = taps(sw, x0 + j, y);
        let (u0, v0) = (taps[0].0, taps[0].1);
        *inside = u0 >= 0 && v0 >= 0 && u0 <= last_u && v0 <= last_v;
        let at = v0.clamp(0, last_v) as usize * iw + u0.clamp(0, last_u) as usize;
        let mut sum = [0f32; C];
        for ((_, _, w), i) in taps.into_iter().zip([at, at + 1, at + iw, at + iw + 1]) {
            let s = &intermediate[i];
            for ch in 0..C {
                sum[ch] += w * s[ch];
            }
        }
        *acc = sum;
    }
}

/// Final pixel (x, y)'s bilinear sum of the intermediate accumulators, of
/// `C` channels (grey or colour, then opacity; each channel summed alike,
/// so a grey frame's bytes do not depend on which it is stored in).
#[inline(always)]
pub(crate) fn warp_taps<const C: usize>(
    sw: &ShearWarp,
    intermediate: &[[f32; C]],
    x: usize,
    y: usize,
) -> [f32; C] {
    let [iw, ih] = sw.size;
    let mut acc = [0f32; C];
    let taps = taps(sw, x, y);
    let (u0, v0) = (taps[0].0, taps[0].1);
    if u0 >= 0 && v0 >= 0 && u0 + 1 < iw as isize && v0 + 1 < ih as isize {
        // All four taps inside. A tap of weight 0 adds 0 to a finite sum:
        // the same bytes as skipping it.
        for (u, v, w) in taps {
            let s = &intermediate[v as usize * iw + u as usize];
            for ch in 0..C {
                acc[ch] += w * s[ch];
            }
        }
    } else {
        for (u, v, w) in taps {
            if w > 0.0 && (0..iw as isize).contains(&u) && (0..ih as isize).contains(&v) {
                let s = &intermediate[v as usize * iw + u as usize];
                for ch in 0..C {
                    acc[ch] += w * s[ch];
                }
            }
        }
    }
    acc
}

/// The pixels of final row y some tap of which may lie in the
/// intermediate pixels `reach` ((u, v) from, to; the image, or the part
/// the samples reached: u in from − 1..to, v alike): outside them, every
/// tap is outside. Solved along the row from the linear map and widened
/// by two pixels, so rounding never drops a pixel.
pub(crate) fn tapped_span(
    sw: &ShearWarp,
    y: usize,
    width: usize,
    (from, to): ([usize; 2], [usize; 2]),
) -> std::ops::Range<usize> {
    let py = y as f64 + 0.5;
    let mut lo = f64::NEG_INFINITY;
    let mut hi = f64::INFINITY;
    if (0..2).any(|i| from[i] >= to[i]) {
        return 0..0;
    }
    for (i, m) in sw.to_intermediate.iter().enumerate() {
        // u(px) = m[0]·px + (m[1]·py + m[2]), wanted in [from − 1, to).
        let (slope, at0) = (m[0], m[1] * py + m[2]);
        let (a, b) = (from[i] as f64 - 1.0 - at0, to[i] as f64 - at0);
        if slope.abs() < 1e-12 {
            if a > 1e-6 || b < -1e-6 {
                return 0..0;
            }
            continue;
        }
        let (p0, p1) = (a / slope, b / slope);
        lo = lo.max(p0.min(p1));
        hi = hi.min(p0.max(p1));
    }
    if lo.is_nan() || hi.is_nan() || lo > hi {
        return 0..0;
    }
    // px = x + 0.5.
    let start = (lo - 0.5 - 2.0).floor().max(0.0).min(width as f64) as usize;
    let end = (hi - 0.5 + 3.0).ceil().max(0.0).min(width as f64) as usize;
    start..end.max(start)
}

/// The warp of a projection: values resampled where the rays met the
/// volume (weighted by coverage), then the colour map.
pub(crate) fn warp_projection(
    plan: &FramePlan,
    p: &ProjectionPlan,
    intermediate: &[(f32, bool)],
) -> (CoveredImage, Option<Vec<[u8; 3]>>) {
    let sw = &p.shear_warp.at_density(p.density);
    let [width, height] = plan.image_size;
    let [iw, ih] = sw.size;
    let mut out = vec![([0u8; 3], false); width * height];
    processing_elements::for_each_band(plan.threads, &mut out, width, |first_row, band| {
        for (r, row) in band.chunks_mut(width).enumerate() {
            let y = first_row + r;
            // Outside the span no tap is inside: no sample.
            let xs = tapped_span(sw, y, width, ([0, 0], sw.size));
            for (x, pixel) in row.iter_mut().enumerate().take(xs.end).skip(xs.start) {
                let (mut sum, mut weight) = (0f32, 0f32);
                for (u, v, w) in taps(sw, x, y) {
                    if w > 0.0 && (0..iw as isize).contains(&u) && (0..ih as isize).contains(&v) {
                        let (value, met) = intermediate[v as usize * iw + u as usize];
                        if met {
                            sum += w * value;
                            weight += w;
                        }
                    }
                }
                *pixel = if weight >= 0.5 {
                    let value = if weight == 1.0 { sum } else { sum / weight };
                    (p.colour[round_to_byte(value) as usize], true)
                } else {
                    ([0; 3], false)
                };
            }
        }
    });
    finish_colour(width, height, &out, p.grey)
}

/// The frame's grey image (the colour's luminance, Rec. 709 weights, for a
/// colour frame) and, for a colour frame, its RGB.
pub(crate) fn finish_colour(
    width: usize,
    height: usize,
    out: &[([u8; 3], bool)],
    grey: bool,
) -> (CoveredImage, Option<Vec<[u8; 3]>>) {
    let pixels = out
        .iter()
        .map(|(rgb, _)| {
            if grey {
                rgb[0]
            } else {
                round_to_byte(
                    0.2126 * rgb[0] as f32 + 0.7152 * rgb[1] as f32 + 0.0722 * rgb[2] as f32,
                )
            }
        })
        .collect();
    let image = CoveredImage {
        width,
        height,
        pixels,
        covered: out.iter().map(|p| p.1).collect(),
    };
    let colour = (!grey).then(|| out.iter().map(|p| p.0).collect());
    (image, colour)
}
