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
//! **At the output's density.** Magnified, the intermediate image has m
//! pixels per voxel along each in-plane axis (m the whole part of the
//! warp's magnification, at most [`MAX_DENSITY`]; the plan's
//! `CompositePlan::density`), so zoom shows the field between the voxels
//! rather than a voxel-sized image blurred: pixel (U, V) meets plane k at
//! in-plane voxel coordinates (U / m − offset_a(k), V / m − offset_b(k)),
//! its four taps and weights its own. Only the pixels the output's warp
//! reads are composited.
//!
//! One process draws the whole frame: processing elements that own slabs
//! of planes composite pre-classified (a segment crosses their boundary),
//! and so do cut-aways (the grid does not know what a cut removed).

use super::BAND_SPEEDS;
use crate::frame_plan::FramePlan;
use crate::processing_elements;
use crate::runs::{bits_from, RunVoxel, Runs};
#[cfg(doc)]
use crate::shear_warp::MAX_DENSITY;
use crate::shear_warp::{Along, CompositePlan, ShearWarp};
use crate::transfer_function::{exp_negative, PreIntegration};
use crate::translucent_shading::FrameShades;
use crate::volume::Volume;

/// The fine pixels a pre-integrated frame composites: those a sample can
/// reach (`coarse`, the runs' reach at one pixel a voxel, scaled) that the
/// output's warp reads.
pub(crate) fn fine_reach(
    plan: &FramePlan,
    sw: &ShearWarp,
    (low, high): ([usize; 2], [usize; 2]),
    m: usize,
) -> ([usize; 2], [usize; 2]) {
    let (read_low, read_high) = sw.read_by(plan.image_size);
    let low = [(low[0] * m).max(read_low[0]), (low[1] * m).max(read_low[1])];
    let high = [
        (high[0] * m + 1).min(sw.size[0]).min(read_high[0]),
        (high[1] * m + 1).min(sw.size[1]).min(read_high[1]),
    ];
    (low, [high[0].max(low[0]), high[1].max(low[1])])
}

/// The grey value of plane k at taps `(corner, weights)`, bilinear from the
/// grid (`strides` of axes a, b, p); taps outside the grid are 0.
#[inline(always)]
fn grey_at(
    voxels: &[u8],
    extent: [usize; 2],
    strides: [usize; 3],
    k: usize,
    ([a0, b0], [wa, wb]): ([isize; 2], [f32; 2]),
) -> f32 {
    let plane = k * strides[2];
    // Inside the grid, the four taps directly (the sums below, with every tap).
    if a0 >= 0 && b0 >= 0 && ((a0 + 1) as usize) < extent[0] && ((b0 + 1) as usize) < extent[1] {
        let at = plane + a0 as usize * strides[0] + b0 as usize * strides[1];
        let g = |i: usize| voxels[i] as f32;
        let lower = (1.0 - wa) * g(at) + wa * g(at + strides[0]);
        let upper = (1.0 - wa) * g(at + strides[1]) + wa * g(at + strides[0] + strides[1]);
        return (1.0 - wb) * lower + wb * upper;
    }
    let tap = |a: isize, b: isize| -> f32 {
        if a < 0 || b < 0 || a as usize >= extent[0] || b as usize >= extent[1] {
            0.0
        } else {
            voxels[plane + a as usize * strides[0] + b as usize * strides[1]] as f32
        }
    };
    let row = |b: isize| (1.0 - wa) * tap(a0, b) + wa * tap(a0 + 1, b);
    (1.0 - wb) * row(b0) + wb * row(b0 + 1)
}

/// What a pre-integrated frame's segments read: the plan and its composite
/// stage, the segment tables, the classified runs, the frame's grid and the
/// shades.
#[derive(Clone, Copy)]
pub(crate) struct Inputs<'a> {
    pub(crate) plan: &'a FramePlan,
    pub(crate) c: &'a CompositePlan,
    pub(crate) pre: &'a PreIntegration,
    pub(crate) runs: &'a Runs,
    pub(crate) grid: &'a Volume,
    pub(crate) tables: &'a FrameShades,
}

/// The pre-integrated compositing pass over the fine intermediate image
/// (`image`, [`fine`]'s size, accumulators of `C` channels: grey and
/// opacity, or colour and opacity): bands of rows on the processing
/// elements, every plane front to back for each, within `reach` (the
/// pixels the warp reads that a sample can reach).
pub(crate) fn composite<const C: usize>(
    inputs: &Inputs<'_>,
    image: &mut [[f32; C]],
    reach: ([usize; 2], [usize; 2]),
) {
    let Inputs { plan, c, .. } = *inputs;
    let width = c.shear_warp.at_density(c.density).size[0];
    let rows = image.len() / width.max(1);
    // Each row's work: its reach's width, the same for every row inside.
    let weights: Vec<u64> = (0..rows)
        .map(|v| {
            if (reach.0[1]..reach.1[1]).contains(&v) {
                (reach.1[0] - reach.0[0]) as u64 + 1
            } else {
                1
            }
        })
        .collect();
    processing_elements::for_each_balanced_band(
        plan.threads,
        &BAND_SPEEDS,
        image,
        width,
        &weights,
        |band_row, band| composite_band(inputs, band_row, band, reach),
    );
}

/// A band's per-pixel memory of the sample it took at the step before.
struct Taken {
    /// The step (plane order, from 1) of its last sample; 0: none yet.
    step: Vec<u32>,
    grey: Vec<f32>,
    /// Its taps' sums: Σ w·f·I, Σ w·f, Σ w over its classified taps.
    sums: Vec<[f32; 3]>,
}

/// A block of 64 pixels' segments with opacity: the pixel's bit, its
/// optical depth L·f·τ̄, its opacity, and its colour times shade.
struct Batch {
    pixel: [u8; 64],
    depth: [f64; 64],
    opacity: [f64; 64],
    tint: [[f32; 3]; 64],
}

/// A slice row of a plane with its classified voxels spread along a: each
/// voxel's (f·I, f, 1), zero elsewhere (`written`: the span to clear).
struct DenseRow {
    row: isize,
    values: Vec<[f32; 3]>,
    written: std::ops::Range<usize>,
}

impl DenseRow {
    fn new(n: usize) -> Self {
        DenseRow {
            row: isize::MIN,
            values: vec![[0.0; 3]; n],
            written: 0..0,
        }
    }

    fn fill(&mut self, b: isize, run: &[RunVoxel], sample: impl Fn(&RunVoxel) -> [f32; 3]) {
        self.values[self.written.clone()].fill([0.0; 3]);
        self.row = b;
        self.written = match (run.first(), run.last()) {
            (Some(first), Some(last)) => first.a as usize..last.a as usize + 1,
            _ => 0..0,
        };
        for v in run {
            self.values[v.a as usize] = sample(v);
        }
    }

    #[inline(always)]
    fn at(&self, a: isize) -> [f32; 3] {
        if a < 0 {
            return [0.0; 3];
        }
        self.values.get(a as usize).copied().unwrap_or([0.0; 3])
    }
}

/// Whether voxel a or a + 1 of a slice row's occupancy `bits` is set.
#[inline(always)]
fn occupied(bits: &[u64], a: isize) -> bool {
    let bit = |a: isize| {
        a >= 0
            && bits
                .get(a as usize / 64)
                .is_some_and(|w| w >> (a as usize % 64) & 1 == 1)
    };
    bit(a) || bit(a + 1)
}

/// [`composite`]'s work on the band of rows from `first_row`.
fn composite_band<const C: usize>(
    inputs: &Inputs<'_>,
    first_row: usize,
    band: &mut [[f32; C]],
    reach: ([usize; 2], [usize; 2]),
) {
    let Inputs {
        plan,
        c,
        pre,
        runs,
        grid,
        tables,
    } = *inputs;
    const { assert!(C == 2 || C == 4) };
    let opacity = C - 1;
    let sw = &c.shear_warp;
    let m = c.density;
    let scale = m as f64;
    let width = sw.at_density(m).size[0];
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
    let mut dense = [DenseRow::new(na + 1), DenseRow::new(na + 1)];
    let order: Vec<usize> = sw.planes(np).collect();
    let offset = |k: usize| [0, 1].map(|i| sw.offset[i] - sw.shear[i] * k as f64);
    let row_ok = |b: isize| (0..nb as isize).contains(&b);
    let (v_reach, u_reach) = (
        reach.0[1].max(first_row)..reach.1[1].min(first_row + rows),
        reach.0[0]..reach.1[0].min(width),
    );
    // The fine pixels along one axis whose taps touch voxels first..=last
    // of a plane offset by o: U / m − o in [first − 1, last + 1).
    let pixels = |first: usize, last: usize, o: f64| -> (usize, usize) {
        let low = (scale * (first as f64 - 1.0 + o)).ceil().max(0.0) as usize;
        let high = (scale * (last as f64 + 1.0 + o)).ceil().max(0.0) as usize;
        (low, high)
    };
    for (i, &k) in order.iter().enumerate() {
        let step = i as u32 + 1;
        let before = i.checked_sub(1).map(|j| order[j]);
        let here = offset(k);
        let there = before.map(offset);
        // This plane and the one before (its segments close here).
        let planes: Vec<(usize, [f64; 2])> = std::iter::once((k, here))
            .chain(before.zip(there))
            .collect();
        let mut range: Option<(usize, usize)> = None;
        for &(plane, o) in &planes {
            if let Some((b_first, b_last)) = runs.occupied_rows(plane) {
                let (v0, v1) = pixels(b_first, b_last, o[1]);
                range = Some(match range {
                    None => (v0, v1),
                    Some((x, y)) => (x.min(v0), y.max(v1)),
                });
            }
        }
        let Some((v0, v1)) = range else { continue };
        let (v0, v1) = (v0.max(v_reach.start), v1.min(v_reach.end));
        let slices: Vec<_> = planes.iter().map(|&(plane, _)| runs.plane(plane)).collect();
        dense[0].row = isize::MIN;
        dense[1].row = isize::MIN;
        let along_a: Vec<Along> = planes.iter().map(|&(_, o)| Along::new(o[0], m)).collect();
        let along_b: Vec<Along> = planes.iter().map(|&(_, o)| Along::new(o[1], m)).collect();
        for v in v0..v1 {
            let r = v - first_row;
            // Each plane's slice rows b0 and b0 + 1 at this row.
            let mut rows_of: [[(&[RunVoxel], &[u64]); 2]; 2] = [[(&[], &[]); 2]; 2];
            let mut b0s = [(0isize, 0f32); 2];
            for n in 0..planes.len() {
                let (b0, wb) = along_b[n].at(v);
                b0s[n] = (b0, wb);
                if let Some(plane_rows) = &slices[n] {
                    for (j, b) in [b0, b0 + 1].into_iter().enumerate() {
                        if row_ok(b) {
                            rows_of[n][j] = plane_rows.slice_row(b as usize);
                        }
                    }
                }
            }
            // The span of U where a tap of either plane is classified.
            let mut span: Option<(usize, usize)> = None;
            for (n, &(_, o)) in planes.iter().enumerate() {
                for (run, _) in rows_of[n] {
                    if let (Some(first), Some(last)) = (run.first(), run.last()) {
                        let (u0, u1) = pixels(first.a as usize, last.a as usize, o[0]);
                        span = Some(match span {
                            None => (u0, u1),
                            Some((x, y)) => (x.min(u0), y.max(u1)),
                        });
                    }
                }
            }
            let Some((u0, u1)) = span else { continue };
            let (u0, u1) = (u0.max(u_reach.start), u1.min(u_reach.end));
            let row_done = &done[r * words..(r + 1) * words];
            if u0 >= u1 || (u0 / 64..=(u1 - 1) / 64).all(|w| row_done[w] == u64::MAX) {
                continue;
            }
            // This plane's two slice rows spread along a.
            let b0 = b0s[0].0;
            for (j, b) in [b0, b0 + 1].into_iter().enumerate() {
                if dense[j].row != b {
                    if dense[1 - j].row == b {
                        dense.swap(0, 1);
                    } else {
                        let run = if row_ok(b) { rows_of[0][j].0 } else { &[] };
                        dense[j].fill(b, run, sample);
                    }
                }
            }
            let row = &mut band[r * width..(r + 1) * width];
            let row_done = &mut done[r * words..(r + 1) * words];
            for block in u0 / 64..=(u1 - 1) / 64 {
                let lo = block * 64;
                // The block's pixels a tap of either plane's rows holds.
                let mut wanted = 0u64;
                if m == 1 {
                    for (n, along) in along_a.iter().enumerate() {
                        for (_, bits) in rows_of[n] {
                            let first = lo as isize + along.whole;
                            wanted |= bits_from(bits, first) | bits_from(bits, first + 1);
                        }
                    }
                } else {
                    for u in lo.max(u0)..(lo + 64).min(u1) {
                        let hit = (0..planes.len()).any(|n| {
                            let a0 = along_a[n].at(u).0;
                            rows_of[n].iter().any(|(_, bits)| occupied(bits, a0))
                        });
                        wanted |= (hit as u64) << (u - lo);
                    }
                }
                wanted &= !row_done[block];
                if lo < u0 {
                    wanted &= u64::MAX << (u0 - lo);
                }
                if u1 - lo < 64 {
                    wanted &= (1u64 << (u1 - lo)) - 1;
                }
                let mut n = 0;
                while wanted != 0 {
                    let bit = wanted.trailing_zeros() as usize;
                    wanted &= wanted - 1;
                    let u = lo + bit;
                    let (a0, wa) = along_a[0].at(u);
                    let at_here = ([a0, b0s[0].0], [wa, b0s[0].1]);
                    let p = r * width + u;
                    let back = grey_at(voxels, extent, strides, k, at_here);
                    let ([a0, _], [wa, wb]) = at_here;
                    let lerp = |d: &DenseRow| {
                        let (x, y) = (d.at(a0), d.at(a0 + 1));
                        [0, 1, 2].map(|n| (1.0 - wa) * x[n] + wa * y[n])
                    };
                    let (lower, upper) = (lerp(&dense[0]), lerp(&dense[1]));
                    let sums: [f32; 3] =
                        std::array::from_fn(|n| (1.0 - wb) * lower[n] + wb * upper[n]);
                    let (front, front_sums) = if taken.step[p] == step - 1 && step > 1 {
                        (taken.grey[p], taken.sums[p])
                    } else {
                        // Not taken at the plane before: its value there
                        // (none before the first plane), its taps unclassified.
                        match before {
                            Some(kp) => {
                                let (a0, wa) = along_a[1].at(u);
                                let at = ([a0, b0s[1].0], [wa, b0s[1].1]);
                                (grey_at(voxels, extent, strides, kp, at), [0.0; 3])
                            }
                            None => (0.0, [0.0; 3]),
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
