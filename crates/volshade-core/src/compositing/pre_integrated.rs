//! Pre-integrated compositing (Engel, Kraus and Ertl 2001): the over
//! loop of a frame whose plan says `Integration::PreIntegrated`, beside
//! the pre-classified one of [`super`]; the segment tables are
//! [`PreIntegration`]'s.
//!
//! **Why.** Classified per voxel and then resampled (VolPack's order), a
//! steep ramp of the transfer function is met only where a voxel happens
//! to fall: an iso-shell a few grey levels wide aliases into bands parallel
//! to the slices ("wood grain"), whatever the resampling.
//!
//! **What.** Here the grey values are resampled onto the rays — each
//! plane's sample of intermediate pixel (u, v) bilinear in the plane, from
//! the frame's grid itself — and the transfer function is applied to the
//! *segment* between a ray's successive samples s_f (front) and s_b
//! (back), Δ mm long, as if the value varied linearly along it. With the
//! extinction τ(s) = −ln(1 − α(s)) of a 1 mm layer (α the transfer
//! function's opacity, linear between grey levels) and its integrals
//! T(s) = ∫₀ˢ τ and K(s) = ∫₀ˢ c·τ (c the colour map, the product linear
//! between grey levels), the segment takes
//!
//! ```text
//! opacity  α_seg = 1 − exp(−Δ · f · (T(s_b) − T(s_f)) / (s_b − s_f))
//! colour   c_seg = α_seg · I · (K(s_b) − K(s_f)) / (T(s_b) − T(s_f))
//! ```
//!
//! — the exact opacity of the linear segment, and its colour as the
//! extinction-weighted mean colour over the segment (Engel's integral
//! tables; exact when the colour is constant over it, and never more than
//! the opacity allows). A segment of nearly one value takes τ and c there.
//! The first plane's segment starts from 0 (outside the volume).
//!
//! **Shade and gradient factor.** I (the shade, through the frame's
//! table or unshaded) and f (the gradient-magnitude factor of the
//! opacity, 1 without one) are the classified voxels' own, interpolated
//! over the segment's eight taps that are classified (those at least the
//! least grey with opacity) with the bilinear weights: f-weighted for I.
//! The classification keeps every such voxel, its factor in `base`.
//!
//! **Which samples.** A sample whose four taps are all below the least
//! grey with opacity (less one: τ is linear between levels) is below it
//! too, so a segment is taken only where a tap of its front or back sample
//! is classified: the occupancy bits of both planes' slice rows. A pixel's
//! front sample is the one it took at the plane before, or, when it took
//! none there, its value computed then — a pure function of the grid, so
//! the bytes do not depend on the bands or threads.
//!
//! One process draws the whole frame: processing elements that own slabs
//! of planes composite pre-classified (a segment crosses their boundary),
//! and so do cut-aways (the grid does not know what a cut removed).

use super::{row_weights, Resampled, BAND_SPEEDS};
use crate::frame_plan::FramePlan;
use crate::processing_elements;
use crate::runs::{bits_from, RunVoxel, Runs};
use crate::shear_warp::CompositePlan;
use crate::transfer_function::{exp_negative, PreIntegration};
use crate::translucent_shading::FrameShades;
use crate::volume::Volume;

/// The grey value of plane k at intermediate pixel (u, v), bilinear from
/// the grid (`strides` of axes a, b, p), planes offset by
/// `[(ia, fa), (ib, fb)]`: voxel a1 = u − ia takes 1 − fa and a1 − 1 takes
/// fa, likewise along b; taps outside the grid are 0.
#[inline(always)]
fn grey_at(
    voxels: &[u8],
    extent: [usize; 2],
    strides: [usize; 3],
    k: usize,
    [(ia, fa), (ib, fb)]: [(isize, f32); 2],
    u: usize,
    v: usize,
) -> f32 {
    let (a1, b1) = (u as isize - ia, v as isize - ib);
    let plane = k * strides[2];
    // Inside the grid, the four taps directly (the sums below, with every tap).
    if a1 >= 1 && b1 >= 1 && (a1 as usize) < extent[0] && (b1 as usize) < extent[1] {
        let own = plane + a1 as usize * strides[0] + b1 as usize * strides[1];
        let (before_a, before_b) = (own - strides[0], own - strides[1]);
        let at = |i: usize| voxels[i] as f32;
        let lower = (1.0 - fa) * at(own) + fa * at(before_a);
        let upper = (1.0 - fa) * at(before_b) + fa * at(before_b - strides[0]);
        return (1.0 - fb) * lower + fb * upper;
    }
    let tap = |a: isize, b: isize| -> f32 {
        if a < 0 || b < 0 || a as usize >= extent[0] || b as usize >= extent[1] {
            0.0
        } else {
            voxels[plane + a as usize * strides[0] + b as usize * strides[1]] as f32
        }
    };
    let row = |b: isize| (1.0 - fa) * tap(a1, b) + fa * tap(a1 - 1, b);
    (1.0 - fb) * row(b1) + fb * row(b1 - 1)
}

/// The pre-integrated compositing pass over the whole intermediate image
/// (`image`, accumulators of `C` channels: grey and opacity, or colour and
/// opacity): bands of rows on the processing elements, every plane front
/// to back for each.
pub(crate) fn composite<const C: usize>(
    plan: &FramePlan,
    c: &CompositePlan,
    pre: &PreIntegration,
    runs: &Runs,
    grid: &Volume,
    tables: &FrameShades,
    image: &mut [[f32; C]],
) {
    let width = c.shear_warp.size[0];
    let threads = plan.threads;
    let rows = image.len() / width.max(1);
    let weights = if threads > 1 {
        row_weights(plan, c, runs, 0, rows, &(0..plan.dims[2]))
    } else {
        Vec::new()
    };
    processing_elements::for_each_balanced_band(
        threads,
        &BAND_SPEEDS,
        image,
        width,
        &weights,
        |band_row, band| composite_band(plan, c, pre, runs, grid, tables, band_row, band),
    );
}

/// A plane's taps of one intermediate row: its whole pixels ia, its slice
/// rows b0 and b1 (runs and occupancy), and whether each is taken.
type PlaneTaps<'r> = (isize, [(&'r [RunVoxel], &'r [u64]); 2], [bool; 2]);

/// A block of 64 pixels' segments with opacity: the pixel's bit, its
/// optical depth L·f·τ̄, its opacity, and its colour times shade.
struct Batch {
    pixel: [u8; 64],
    depth: [f64; 64],
    opacity: [f64; 64],
    tint: [[f32; 3]; 64],
}

/// A band's per-pixel memory of the sample it took at the step before.
struct Taken {
    /// The step (plane order, from 1) of its last sample; 0: none yet.
    step: Vec<u32>,
    grey: Vec<f32>,
    /// Its taps' sums: Σ w·f·I, Σ w·f, Σ w over its classified taps.
    sums: Vec<[f32; 3]>,
}

/// [`composite`]'s work on the band of rows from `first_row`.
#[allow(clippy::too_many_arguments)]
fn composite_band<const C: usize>(
    plan: &FramePlan,
    c: &CompositePlan,
    pre: &PreIntegration,
    runs: &Runs,
    grid: &Volume,
    tables: &FrameShades,
    first_row: usize,
    band: &mut [[f32; C]],
) {
    const { assert!(C == 2 || C == 4) };
    let opacity = C - 1;
    let sw = &c.shear_warp;
    let width = sw.size[0];
    let rows = band.len() / width;
    let dims = plan.dims;
    let (np, na, nb) = (dims[sw.principal], dims[sw.a], dims[sw.b]);
    let strides = sw.strides(dims);
    let voxels = grid.voxels();
    let extent = [na, nb];
    let termination = c.termination;
    let level = plan.cpu;
    let length = sw.sample_mm as f32;
    let graded = c.gradient.is_some();
    let words = width.div_ceil(64);
    let mut done = vec![0u64; rows * words];
    let mut taken = Taken {
        step: vec![0; band.len()],
        grey: vec![0.0; band.len()],
        sums: vec![[0.0; 3]; band.len()],
    };
    let mut dense = vec![[0f32; 3]; width + 1];
    let mut batch = Batch {
        pixel: [0; 64],
        depth: [0.0; 64],
        opacity: [0.0; 64],
        tint: [[0.0; 3]; 64],
    };
    // A classified voxel's factor times shade, factor, and weight 1.
    let sample = |v: &RunVoxel| {
        let f = v.base as f32 / crate::shear_warp::CORRECTION_STEPS as f32;
        [f * tables.shades[v.normal as usize], f, 1.0]
    };
    let mut upper = Resampled::<3>::new(width);
    let mut lower = Resampled::<3>::new(width);
    let order: Vec<usize> = sw.planes(np).collect();
    let row_ok = |b: isize| (0..nb as isize).contains(&b);
    for (i, &k) in order.iter().enumerate() {
        let step = i as u32 + 1;
        let before = i.checked_sub(1).map(|j| order[j]);
        let here = sw.plane_offset(k);
        let there = before.map(|kp| sw.plane_offset(kp));
        let [(ia, fa), (ib, fb)] = here;
        upper.row = isize::MIN;
        lower.row = isize::MIN;
        // The rows sampling an occupied slice row of this plane or the one before.
        let mut range: Option<(usize, usize)> = None;
        let planes = [Some((k, here)), before.zip(there)];
        for (plane, [_, (ib, _)]) in planes.iter().flatten() {
            if let Some((b_first, b_last)) = runs.occupied_rows(*plane) {
                let r0 = (b_first as isize + ib - first_row as isize).max(0) as usize;
                let r1 = (b_last as isize + ib + 2 - first_row as isize).clamp(0, rows as isize)
                    as usize;
                range = Some(match range {
                    None => (r0, r1),
                    Some((x, y)) => (x.min(r0), y.max(r1)),
                });
            }
        }
        let Some((r_first, r_end)) = range else {
            continue;
        };
        let rows_here = runs.plane(k);
        let rows_there = before.and_then(|kp| runs.plane(kp));
        for r in r_first..r_end {
            let v = (first_row + r) as isize;
            // Each plane's two slice rows (b0 weight fb, b1 weight 1 − fb),
            // their runs and occupancy, and the whole pixels ia.
            let mut taps: [Option<PlaneTaps>; 2] = [None; 2];
            for (n, (plane_rows, offsets)) in [(rows_here, Some(here)), (rows_there, there)]
                .into_iter()
                .enumerate()
            {
                let (Some(plane_rows), Some([(ia, _), (ib, fb)])) = (plane_rows, offsets) else {
                    continue;
                };
                let b1 = v - ib;
                let b0 = b1 - 1;
                let ok = [row_ok(b0) && fb > 0.0, row_ok(b1)];
                let row_of = |ok: bool, b: isize| {
                    if ok {
                        plane_rows.slice_row(b as usize)
                    } else {
                        (&[][..], &[][..])
                    }
                };
                taps[n] = Some((ia, [row_of(ok[0], b0), row_of(ok[1], b1)], ok));
            }
            // The span of u where a tap of either plane is classified.
            let mut span: Option<(isize, isize)> = None;
            for (ia, rows_of, _) in taps.iter().flatten() {
                for (run, _) in rows_of {
                    if let (Some(first), Some(last)) = (run.first(), run.last()) {
                        let s = (first.a as isize + ia, last.a as isize + ia + 2);
                        span = Some(match span {
                            None => s,
                            Some((x, y)) => (x.min(s.0), y.max(s.1)),
                        });
                    }
                }
            }
            let Some((u0, u1)) = span else { continue };
            let (u0, u1) = (u0.max(0) as usize, (u1.max(0) as usize).min(width));
            let row_done = &done[r * words..(r + 1) * words];
            if u0 >= u1 || (u0 / 64..=(u1 - 1) / 64).all(|w| row_done[w] == u64::MAX) {
                continue;
            }
            // This plane's rows resampled (the last row's lower is this one's upper).
            let (b1, b0) = (v - ib, v - ib - 1);
            let ok_here = taps[0].map_or([false; 2], |t| t.2);
            if let Some((_, [(run0, _), (run1, _)], [ok0, ok1])) = taps[0] {
                if ok0 && upper.row != b0 {
                    if lower.row == b0 {
                        std::mem::swap(&mut upper, &mut lower);
                    } else {
                        upper.row = b0;
                        let by_voxel = Resampled::<3>::by_voxel(run0);
                        upper.write(run0, (ia, fa), by_voxel, &mut dense, level, sample);
                    }
                }
                if ok1 && lower.row != b1 {
                    lower.row = b1;
                    let by_voxel = Resampled::<3>::by_voxel(run1);
                    lower.write(run1, (ia, fa), by_voxel, &mut dense, level, sample);
                }
            }
            let gb = 1.0 - fb;
            let row = &mut band[r * width..(r + 1) * width];
            let row_done = &mut done[r * words..(r + 1) * words];
            for block in u0 / 64..=(u1 - 1) / 64 {
                let lo = block * 64;
                let mut wanted = 0u64;
                for (ia, rows_of, _) in taps.iter().flatten() {
                    let first_a = lo as isize - ia;
                    for (_, bits) in rows_of {
                        wanted |= bits_from(bits, first_a) | bits_from(bits, first_a - 1);
                    }
                }
                wanted &= !row_done[block];
                if lo < u0 {
                    wanted &= u64::MAX << (u0 - lo);
                }
                if u1 - lo < 64 {
                    wanted &= (1u64 << (u1 - lo)) - 1;
                }
                // The block's segments with opacity: pixel, optical depth, tint.
                let mut n = 0;
                while wanted != 0 {
                    let bit = wanted.trailing_zeros();
                    wanted &= wanted - 1;
                    let u = lo + bit as usize;
                    let p = r * width + u;
                    let back = grey_at(voxels, extent, strides, k, here, u, v as usize);
                    let h0 = if ok_here[0] {
                        upper.values[u]
                    } else {
                        [0.0; 3]
                    };
                    let h1 = if ok_here[1] {
                        lower.values[u]
                    } else {
                        [0.0; 3]
                    };
                    let sums: [f32; 3] = std::array::from_fn(|n| fb * h0[n] + gb * h1[n]);
                    let (front, front_sums) = if taken.step[p] == step - 1 && step > 1 {
                        (taken.grey[p], taken.sums[p])
                    } else {
                        match (before, there) {
                            (Some(kp), Some(offsets)) => (
                                grey_at(voxels, extent, strides, kp, offsets, u, v as usize),
                                [0.0; 3],
                            ),
                            _ => (0.0, [0.0; 3]),
                        }
                    };
                    taken.step[p] = step;
                    taken.grey[p] = back;
                    taken.sums[p] = sums;
                    let total: [f32; 3] = std::array::from_fn(|n| front_sums[n] + sums[n]);
                    if total[1] <= 0.0 || total[2] <= 0.0 {
                        continue;
                    }
                    // Without a gradient factor every voxel's is 1 (and the sums equal).
                    let factor = if graded { total[1] / total[2] } else { 1.0 };
                    let shade = total[0] / total[1];
                    let (tau, colour) = pre.segment(front, back, C - 1);
                    if tau <= 0.0 {
                        continue;
                    }
                    batch.pixel[n] = bit as u8;
                    batch.depth[n] = (length * factor) as f64 * tau;
                    batch.tint[n] = colour.map(|c| c * shade);
                    n += 1;
                }
                // Their opacities in one pass that vectorises.
                let (depth, opacities) = (&batch.depth[..n], &mut batch.opacity[..n]);
                crate::simd::vectorised(
                    level,
                    #[inline(always)]
                    || {
                        for (a, &x) in opacities.iter_mut().zip(depth) {
                            *a = 1.0 - exp_negative(x);
                        }
                    },
                );
                let mut stopped = 0u64;
                for i in 0..n {
                    let bit = batch.pixel[i];
                    let alpha = batch.opacity[i] as f32;
                    let acc = &mut row[lo + bit as usize];
                    let t = 1.0 - acc[opacity];
                    for ch in 0..C - 1 {
                        acc[ch] += t * alpha * batch.tint[i][ch];
                    }
                    acc[opacity] += t * alpha;
                    if acc[opacity] >= termination {
                        stopped |= 1 << bit;
                    }
                }
                row_done[block] |= stopped;
            }
        }
    }
}

#[cfg(test)]
mod tests;
