//! Intensity projections: along each ray of the shear-warp's intermediate
//! image, the resampled grey values reduced to one (the largest for MIP,
//! the smallest for MinIP, the mean for the average intensity projection;
//! no classification, no shading). The reduction is
//! the plan's data ([`Reduction`]), one loop for all of them.
//! The warp and the colour map are [`crate::warp`]'s.

use crate::frame_plan::FramePlan;
use crate::processing_elements;
use crate::shear_warp::{ProjectionPlan, Reduction};
use crate::volume::Volume;

/// The projection pass: the largest (or smallest) resampled grey value of
/// each ray, and whether the ray met the volume — of the samples a
/// processing element owning the stored planes `own` (along z) takes. Each
/// sample is a bilinear blend within one plane along the principal axis:
/// when that axis is z, the element takes its own planes' samples; else
/// each sample whose upper z tap (clamped to the volume) is one of its own
/// planes, reading the tap below from its ghost plane. Every sample is
/// taken by exactly one element, so the elements' images merged by maximum
/// (minimum) and "met" by or are the whole volume's (`sort_last`).
pub(crate) fn project(
    plan: &FramePlan,
    p: &ProjectionPlan,
    volume: &Volume,
    own: std::ops::Range<usize>,
) -> Vec<(f32, bool)> {
    // The reduction picks the specialised pass, once a frame.
    match p.reduction {
        Reduction::Maximum => project_by::<MAXIMUM>(plan, p, volume, own),
        Reduction::Minimum => project_by::<MINIMUM>(plan, p, volume, own),
        Reduction::Average => project_by::<AVERAGE>(plan, p, volume, own),
    }
}

/// [`project`] for the reduction `R`.
fn project_by<const R: u8>(
    plan: &FramePlan,
    p: &ProjectionPlan,
    volume: &Volume,
    own: std::ops::Range<usize>,
) -> Vec<(f32, bool)> {
    let sw = &p.shear_warp;
    let [width, height] = sw.size;
    let reduction = reduction_of::<R>();
    // No sample yet: below (above) every sample, which is finite, so the
    // passes keep the largest (smallest) by `max` (`min`) alone; an
    // average's sum starts at zero.
    let start = match reduction {
        Reduction::Maximum => f32::NEG_INFINITY,
        Reduction::Minimum => f32::INFINITY,
        Reduction::Average => 0.0,
    };
    // An average's rows hold its sums, then its counts of samples: each
    // pixel's sum and count stay with one processing element.
    let stride = match reduction {
        Reduction::Average => 2 * width,
        _ => width,
    };
    let mut image = vec![start; stride * height];
    let (np, na, nb) = (plan.dims[sw.principal], plan.dims[sw.a], plan.dims[sw.b]);
    let [sa, sb, sp] = sw.strides(plan.dims);
    // A slab's voxels start at its first held plane.
    let (voxels, held) = (volume.voxels(), volume.held_offset());
    let far = (np.max(2) - 1) as f32;
    let nz = plan.dims[2] as isize;
    let owns = |z1: isize| own.contains(&(z1.clamp(0, nz - 1) as usize));
    let level = plan.cpu;
    // Each plane's place along the rays, offset and fixed weights.
    let planes: Vec<ProjectedPlane> = sw
        .planes(np)
        .enumerate()
        .filter(|&(_, k)| sw.principal != 2 || own.contains(&k))
        .map(|(order, k)| {
            let [(ia, fa), (ib, fb)] = sw.plane_offset(k);
            ProjectedPlane {
                k,
                ia,
                ib,
                weights: [
                    fa * fb,
                    (1.0 - fa) * fb,
                    fa * (1.0 - fb),
                    (1.0 - fa) * (1.0 - fb),
                ],
                cue: 1.0 - p.depth_cue * order as f32 / far,
            }
        })
        .collect();
    processing_elements::for_each_band(plan.threads, &mut image, stride, |first_row, band| {
        let rows = band.len() / stride;
        // The pixels of intermediate row `r` of the band that plane `pp`'s
        // slice rows b0 and b1 = b0 + 1 (`source`: their voxels along a,
        // none outside the plane) can sample.
        let mut take = |pp: &ProjectedPlane, r: usize, source: [Option<&[u8]>; 2]| {
            let (row, counts) = band[r * stride..(r + 1) * stride].split_at_mut(width);
            let (mut u0, mut u1) = (pp.ia, pp.ia + na as isize + 1);
            if sw.a == 2 {
                // The pixels whose upper tap a1 = u − ia is owned.
                if own.start > 0 {
                    u0 = u0.max(own.start as isize + pp.ia);
                }
                if (own.end as isize) < nz {
                    u1 = u1.min(own.end as isize + pp.ia);
                }
            }
            let (u0, u1) = (u0.max(0) as usize, (u1.max(0) as usize).min(width));
            let row = &mut row[u0..u1];
            let counts = counts.get_mut(u0..u1).unwrap_or_default();
            crate::simd::vectorised(
                level,
                #[inline(always)]
                || project_row::<R>(row, counts, u0 as isize - pp.ia, pp, source, na),
            );
        };
        if sw.principal == 0 {
            // Along x a slice row (x, ·, z) runs across the stream with a
            // stride of a scanline. A projection takes its planes in any
            // order (the largest or smallest sample is the same whichever
            // comes first; an average's sum is taken in this loop's order,
            // the same for every split into bands), so this takes the z
            // planes in turn — each is
            // in the cache while every x plane's column of it is gathered.
            let (mut c0, mut c1) = (vec![0u8; na], vec![0u8; na]);
            let gather = |column: &mut [u8], k: usize, b: isize| -> bool {
                if !(0..nb as isize).contains(&b) {
                    return false;
                }
                let base = k * sp + b as usize * sb - held;
                for (a, out) in column.iter_mut().enumerate() {
                    *out = voxels[base + a * sa];
                }
                true
            };
            // Each plane's last column, kept for the next row's other tap:
            // every column gathered once.
            let mut last: Vec<(isize, bool, Vec<u8>)> = planes
                .iter()
                .map(|_| (isize::MIN, false, vec![0u8; na]))
                .collect();
            for b1 in 0..=nb as isize {
                if sw.b == 2 && !owns(b1) {
                    continue;
                }
                for (pp, (kept_b, kept, column)) in planes.iter().zip(&mut last) {
                    // Intermediate row v takes slice rows b1 = v − ib and b1 − 1.
                    let r = b1 + pp.ib - first_row as isize;
                    if !(0..rows as isize).contains(&r) {
                        continue;
                    }
                    let has0 = if *kept_b == b1 - 1 {
                        std::mem::swap(&mut c0, column);
                        *kept
                    } else {
                        gather(&mut c0, pp.k, b1 - 1)
                    };
                    let has1 = gather(&mut c1, pp.k, b1);
                    let source = [has0.then_some(&c0[..]), has1.then_some(&c1[..])];
                    take(pp, r as usize, source);
                    std::mem::swap(&mut c1, column);
                    (*kept_b, *kept) = (b1, has1);
                }
            }
            return;
        }
        for pp in &planes {
            for r in 0..rows {
                let b1 = (first_row + r) as isize - pp.ib;
                let b0 = b1 - 1;
                if b0 >= nb as isize || b1 < 0 || (sw.b == 2 && !owns(b1)) {
                    continue;
                }
                // Along z or y a slice row is contiguous in the stream.
                let slice = |b: isize| {
                    (0..nb as isize).contains(&b).then(|| {
                        let base = pp.k * sp + b as usize * sb - held;
                        &voxels[base..base + na]
                    })
                };
                take(pp, r, [slice(b0), slice(b1)]);
            }
        }
    });
    if reduction == Reduction::Average {
        return image
            .chunks_exact(stride)
            .flat_map(|row| {
                let (sums, counts) = row.split_at(width);
                sums.iter()
                    .zip(counts)
                    .map(|(&sum, &n)| (if n > 0.0 { sum / n } else { 0.0 }, n > 0.0))
            })
            .collect();
    }
    image.into_iter().map(|v| (v, v != start)).collect()
}

/// Merge another processing element's projection image into `into` by the
/// reduction (of two taken samples the one it keeps; a pixel either took):
/// the same in any order, for the reductions that
/// [merge across elements](Reduction::merges_across_elements).
pub(crate) fn merge(reduction: Reduction, into: &mut [(f32, bool)], other: &[(f32, bool)]) {
    for (a, &b) in into.iter_mut().zip(other) {
        let kept = match reduction {
            Reduction::Maximum => b.0 > a.0,
            Reduction::Minimum => b.0 < a.0,
            // Not merged (see `Reduction::merges_across_elements`).
            Reduction::Average => false,
        };
        if b.1 && (!a.1 || kept) {
            *a = b;
        }
    }
}

/// The reductions as the const parameter of [`project_row`], so each has
/// its own loop with no decision in it.
pub(crate) const MAXIMUM: u8 = 0;
pub(crate) const MINIMUM: u8 = 1;
pub(crate) const AVERAGE: u8 = 2;

/// The reduction a const parameter stands for.
const fn reduction_of<const R: u8>() -> Reduction {
    match R {
        MAXIMUM => Reduction::Maximum,
        MINIMUM => Reduction::Minimum,
        _ => Reduction::Average,
    }
}

/// One plane of a projection: the plane along the principal axis, its
/// whole offsets on the intermediate image, its bilinear weights (taps a0
/// b0, a1 b0, a0 b1, a1 b1) and its depth cue.
pub(crate) struct ProjectedPlane {
    pub(crate) k: usize,
    pub(crate) ia: isize,
    pub(crate) ib: isize,
    pub(crate) weights: [f32; 4],
    pub(crate) cue: f32,
}

/// One intermediate row's pixels from a plane's two slice rows (`source`,
/// b0 and b1: the voxels along a, none outside the plane): pixel i of
/// `row` has taps a1 = `a_first` + i and a0 = a1 − 1, each tap's weight
/// summed only where it lies inside. Where all four taps are inside, the
/// sums need no test (a tap of weight 0 adds 0 to a non-negative sum: the
/// same bytes as skipping it). A pixel with no sample yet holds −∞ (MIP)
/// or +∞ (MinIP); every sample is finite. An average adds each sample to
/// its pixel's sum in `row` and counts it in `counts` (empty for the other
/// reductions).
#[inline(always)]
pub(crate) fn project_row<const R: u8>(
    row: &mut [f32],
    counts: &mut [f32],
    a_first: isize,
    pp: &ProjectedPlane,
    source: [Option<&[u8]>; 2],
    na: usize,
) {
    let reduction = reduction_of::<R>();
    let [w00, w10, w01, w11] = pp.weights;
    let full = pp
        .weights
        .iter()
        .filter(|&&w| w > 0.0)
        .fold(0f32, |s, &w| s + w);
    let put = |out: &mut f32, sum: f32, weight: f32| {
        // A sample more than half outside the plane is no sample.
        if weight < 0.5 {
            return;
        }
        let value = pp.cue * if weight == 1.0 { sum } else { sum / weight };
        *out = match reduction {
            Reduction::Maximum => out.max(value),
            Reduction::Minimum => out.min(value),
            Reduction::Average => *out + value,
        };
    };
    // The pixels all four taps of which are inside (a0 ≥ 0, a1 < na), in
    // one pass over the two rows' voxels that vectorises.
    let n = row.len();
    let lo = ((1 - a_first).max(0) as usize).min(n);
    let hi = ((na as isize - a_first).max(0) as usize).clamp(lo, n);
    let interior = match source {
        [Some(r0), Some(r1)] if lo < hi => {
            let a0 = (a_first + lo as isize - 1) as usize;
            let m = hi - lo;
            let (r0a, r0b) = (&r0[a0..a0 + m], &r0[a0 + 1..a0 + 1 + m]);
            let (r1a, r1b) = (&r1[a0..a0 + m], &r1[a0 + 1..a0 + 1 + m]);
            let outs = &mut row[lo..hi];
            for (i, out) in outs.iter_mut().enumerate() {
                let sum = 0f32
                    + w00 * r0a[i] as f32
                    + w10 * r0b[i] as f32
                    + w01 * r1a[i] as f32
                    + w11 * r1b[i] as f32;
                put(out, sum, full);
            }
            // Every interior pixel's sample has the plane's whole weight.
            if R == AVERAGE && full >= 0.5 {
                for n in counts.get_mut(lo..hi).unwrap_or_default() {
                    *n += 1.0;
                }
            }
            lo..hi
        }
        _ => 0..0,
    };
    for (i, out) in row.iter_mut().enumerate() {
        if interior.contains(&i) {
            continue;
        }
        let a1 = a_first + i as isize;
        let a0 = a1 - 1;
        let (mut sum, mut weight) = (0f32, 0f32);
        for (a, source, w) in [
            (a0, source[0], w00),
            (a1, source[0], w10),
            (a0, source[1], w01),
            (a1, source[1], w11),
        ] {
            if let (true, Some(r)) = (w > 0.0 && (0..na as isize).contains(&a), source) {
                sum += w * r[a as usize] as f32;
                weight += w;
            }
        }
        if let (true, Some(n)) = (R == AVERAGE && weight >= 0.5, counts.get_mut(i)) {
            *n += 1.0;
        }
        put(out, sum, weight);
    }
}
