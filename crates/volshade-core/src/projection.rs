//! Intensity projections: along each ray of the shear-warp's intermediate
//! image, the resampled grey values reduced to one (the largest for MIP,
//! the smallest for MinIP, the mean for the average intensity projection;
//! no classification, no shading). The reduction is
//! the plan's data ([`Reduction`]), one loop for all of them.
//! The warp and the colour map are [`crate::warp`]'s.
//!
//! **At the output's density.** Magnified, a projection's intermediate
//! image has m pixels a voxel along each in-plane axis (the plan's
//! `ProjectionPlan::density`, [`ShearWarp::output_density`]), each pixel's
//! ray sampling every plane at its own place: the maxima of the field
//! between the voxels, rather than a voxel-sized image of maxima the warp
//! blurs into blocks and diamonds. Only the pixels the output's warp reads
//! are sampled.

use crate::frame_plan::FramePlan;
use crate::processing_elements;
use crate::shear_warp::{Along, ProjectionPlan, Reduction, ShearWarp};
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
    // The reduction and the density pick the specialised pass, once a frame.
    match (p.reduction, p.density > 1) {
        (Reduction::Maximum, false) => project_by::<MAXIMUM>(plan, p, volume, own),
        (Reduction::Minimum, false) => project_by::<MINIMUM>(plan, p, volume, own),
        (Reduction::Average, false) => project_by::<AVERAGE>(plan, p, volume, own),
        (Reduction::Maximum, true) => project_dense::<MAXIMUM>(plan, p, volume, own),
        (Reduction::Minimum, true) => project_dense::<MINIMUM>(plan, p, volume, own),
        (Reduction::Average, true) => project_dense::<AVERAGE>(plan, p, volume, own),
    }
}

/// The value a pass starts each pixel with (no sample yet): below (above)
/// every sample, which is finite, so the passes keep the largest
/// (smallest) by `max` (`min`) alone; an average's sum starts at zero.
fn no_sample(reduction: Reduction) -> f32 {
    match reduction {
        Reduction::Maximum => f32::NEG_INFINITY,
        Reduction::Minimum => f32::INFINITY,
        Reduction::Average => 0.0,
    }
}

/// A pass's image before any sample, and its row stride: an average's
/// rows hold its sums, then its counts of samples (each pixel's sum and
/// count stay with one processing element).
fn no_samples(reduction: Reduction, [width, height]: [usize; 2]) -> (usize, Vec<f32>) {
    let stride = match reduction {
        Reduction::Average => 2 * width,
        _ => width,
    };
    (stride, vec![no_sample(reduction); stride * height])
}

/// The passes' images as (value, met): an average's rows hold its sums,
/// then its counts of samples.
fn finish(reduction: Reduction, image: Vec<f32>, width: usize) -> Vec<(f32, bool)> {
    let start = no_sample(reduction);
    if reduction == Reduction::Average {
        return image
            .chunks_exact(2 * width)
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

/// What both passes read of the frame's grid: its voxels (a slab's from
/// its first held plane), the strides and extents of axes a, b and p, and
/// the z planes the processing element owns.
struct Planes<'v> {
    voxels: &'v [u8],
    held: usize,
    strides: [usize; 3],
    extents: [usize; 3],
    nz: isize,
    own: std::ops::Range<usize>,
}

impl<'v> Planes<'v> {
    fn of(
        plan: &FramePlan,
        sw: &ShearWarp,
        volume: &'v Volume,
        own: std::ops::Range<usize>,
    ) -> Self {
        Planes {
            voxels: volume.voxels(),
            held: volume.held_offset(),
            strides: sw.strides(plan.dims),
            extents: [plan.dims[sw.a], plan.dims[sw.b], plan.dims[sw.principal]],
            nz: plan.dims[2] as isize,
            own,
        }
    }

    /// Whether the element owns the samples whose upper z tap is `z1`
    /// (clamped to the volume).
    fn owns(&self, z1: isize) -> bool {
        self.own.contains(&(z1.clamp(0, self.nz - 1) as usize))
    }

    /// Plane k's slice row b along a, if the plane has it: contiguous in
    /// the stream when a is x.
    fn row(&self, k: usize, b: isize) -> Option<&'v [u8]> {
        let [sa, sb, sp] = self.strides;
        debug_assert_eq!(sa, 1);
        (0..self.extents[1] as isize).contains(&b).then(|| {
            let base = k * sp + b as usize * sb - self.held;
            &self.voxels[base..base + self.extents[0]]
        })
    }

    /// Plane k's slice row b gathered into `column` (along x a slice row
    /// runs across the stream with a scanline's stride): false if the
    /// plane has no row b.
    fn gather(&self, column: &mut [u8], k: usize, b: isize) -> bool {
        let [sa, sb, sp] = self.strides;
        if !(0..self.extents[1] as isize).contains(&b) {
            return false;
        }
        let base = k * sp + b as usize * sb - self.held;
        for (a, out) in column.iter_mut().enumerate() {
            *out = self.voxels[base + a * sa];
        }
        true
    }
}

/// One plane of a projection at density m: its place along each in-plane
/// axis, its depth cue, and the fine columns U of the intermediate image
/// that take one of its samples: those with some tap inside the plane (and
/// the upper z tap owned, when the a axis is z), from `first` on.
struct DensePlane {
    k: usize,
    along_a: Periodic,
    along_b: Along,
    cue: f32,
    first: usize,
    columns: usize,
}

/// A plane's taps along a at density m, periodic by construction: column
/// U = `low` + r + m·t has lower tap a0(r) + t and the weight of r, where
/// (a0(r), weight) is [`Along`]'s for the first m columns. So every m-th
/// column reads the next voxel of the same pair of weights.
struct Periodic {
    low: usize,
    residues: Vec<(isize, f32)>,
}

impl Periodic {
    fn new(along: Along, low: usize, m: usize) -> Self {
        Periodic {
            low,
            residues: (low..low + m).map(|u| along.at(u)).collect(),
        }
    }

    #[inline]
    fn at(&self, u: usize) -> (isize, f32) {
        let m = self.residues.len();
        let (t, r) = ((u - self.low) / m, (u - self.low) % m);
        let (a0, w) = self.residues[r];
        (a0 + t as isize, w)
    }
}

/// A plane's taps along a for its fine columns, from its first: per
/// residue of the density, the first column's lower tap (in a row padded
/// by a zero either end) and the two weights; per column, the weights of
/// its taps inside the plane (exactly 1 where both are).
#[derive(Default)]
struct ColumnTaps {
    residues: Vec<(usize, [f32; 2])>,
    total: Vec<f32>,
}

impl ColumnTaps {
    fn of(&mut self, pp: &DensePlane, na: usize) {
        let m = pp.along_a.residues.len();
        let span = pp.first..pp.first + pp.columns;
        self.residues.clear();
        self.total.clear();
        for u in span.clone().take(m) {
            let (a0, wa) = pp.along_a.at(u);
            // a0 ≥ −1 in the span: a0 + 1 is its place in the padded row.
            self.residues.push(((a0 + 1) as usize, [1.0 - wa, wa]));
        }
        let inside = |a: isize| (0..na as isize).contains(&a);
        self.total.extend(span.map(|u| {
            let (a0, wa) = pp.along_a.at(u);
            match (inside(a0), inside(a0 + 1)) {
                (true, true) => 1.0,
                (true, false) => 1.0 - wa,
                (false, true) => wa,
                (false, false) => 0.0,
            }
        }));
    }

    /// Slice row `source` resampled at the plane's fine columns (its taps'
    /// weighted sum, a tap outside the plane 0; zeros for a row outside
    /// it): per residue, contiguous voxels into every m-th column
    /// (`padded`: scratch for the row padded by a zero either end).
    fn resample(&self, source: Option<&[u8]>, out: &mut Vec<f32>, padded: &mut Vec<f32>) {
        let n = self.total.len();
        out.clear();
        out.resize(n, 0.0);
        let Some(row) = source else { return };
        padded.clear();
        padded.push(0.0);
        padded.extend(row.iter().map(|&v| v as f32));
        padded.push(0.0);
        let m = self.residues.len();
        for (r, &(base, [w0, w1])) in self.residues.iter().enumerate() {
            let count = (n - r).div_ceil(m);
            let (lower, upper) = (
                &padded[base..base + count],
                &padded[base + 1..base + 1 + count],
            );
            for (t, (&a, &b)) in lower.iter().zip(upper).enumerate() {
                out[r + m * t] = w0 * a + w1 * b;
            }
        }
    }
}

/// A plane's two slice rows b0 and b0 + 1, resampled at its fine columns,
/// kept while the fine rows between them are taken.
struct SliceRows {
    lower_b: isize,
    has: [bool; 2],
    rows: [Vec<f32>; 2],
}

impl SliceRows {
    fn new() -> Self {
        SliceRows {
            lower_b: isize::MIN,
            has: [false; 2],
            rows: [Vec::new(), Vec::new()],
        }
    }

    /// Hold rows b0 and b0 + 1 (`fill(b, row)`: slice row b resampled
    /// into `row`, false if the plane has no row b): moving on by one row
    /// resamples only the new one.
    fn hold(&mut self, b0: isize, mut fill: impl FnMut(isize, &mut Vec<f32>) -> bool) {
        if self.lower_b == b0 {
            return;
        }
        if self.lower_b == b0 - 1 {
            self.rows.swap(0, 1);
            self.has[0] = self.has[1];
        } else {
            self.has[0] = fill(b0, &mut self.rows[0]);
        }
        self.has[1] = fill(b0 + 1, &mut self.rows[1]);
        self.lower_b = b0;
    }
}

/// [`project_by`] at density m > 1: fine pixel (U, V) meets plane k at
/// in-plane voxel coordinates (U / m − offset_a(k), V / m − offset_b(k)),
/// its four taps and weights its own; the same rule of taps inside, of
/// ownership and of the reduction as at one pixel a voxel. Bilinear is
/// separable: each slice row is resampled once at the plane's fine columns
/// and each fine row blends two of those, with one weight for the row, in
/// a pass that vectorises.
fn project_dense<const R: u8>(
    plan: &FramePlan,
    p: &ProjectionPlan,
    volume: &Volume,
    own: std::ops::Range<usize>,
) -> Vec<(f32, bool)> {
    let coarse: &ShearWarp = &p.shear_warp;
    let m = p.density;
    let sw = coarse.at_density(m);
    let [width, height] = sw.size;
    let reduction = reduction_of::<R>();
    let (stride, mut image) = no_samples(reduction, [width, height]);
    let (read_low, read_high) = sw.read_by(plan.image_size);
    let grid = Planes::of(plan, coarse, volume, own.clone());
    let [na, nb, np] = grid.extents;
    let far = (np.max(2) - 1) as f32;
    let owns = |z1: isize| grid.owns(z1);
    let level = plan.cpu;
    let planes: Vec<DensePlane> = coarse
        .planes(np)
        .enumerate()
        .filter(|&(_, k)| coarse.principal != 2 || own.contains(&k))
        .map(|(order, k)| {
            let o = [0, 1].map(|i| coarse.offset[i] - coarse.shear[i] * k as f64);
            let along_a = Periodic::new(Along::new(o[0], m), read_low[0], m);
            // a0 grows with U: the columns that take a sample are a run.
            let takes = |u: usize| {
                let (a0, _) = along_a.at(u);
                (-1..na as isize).contains(&a0) && (coarse.a != 2 || owns(a0 + 1))
            };
            let first = (read_low[0]..read_high[0])
                .find(|&u| takes(u))
                .unwrap_or(read_high[0]);
            let columns = (first..read_high[0]).take_while(|&u| takes(u)).count();
            DensePlane {
                k,
                along_a,
                along_b: Along::new(o[1], m),
                cue: 1.0 - p.depth_cue * order as f32 / far,
                first,
                columns,
            }
        })
        .collect();
    let rows = &mut image[read_low[1] * stride..read_high[1] * stride];
    processing_elements::for_each_band(plan.threads, rows, stride, |first_row, band| {
        let first_row = first_row + read_low[1];
        let band_rows = band.len() / stride;
        // The slice rows fine row V of plane pp samples, if it samples the
        // plane: its lower tap b0 and the weight of b0 + 1.
        let rows_of = |pp: &DensePlane, v: usize| -> Option<(isize, f32)> {
            let (b0, wb) = pp.along_b.at(v);
            ((-1..nb as isize).contains(&b0) && (coarse.b != 2 || owns(b0 + 1))).then_some((b0, wb))
        };
        // Fine row r of the band from plane pp's two held slice rows.
        let mut take = |pp: &DensePlane, r: usize, wb: f32, held: &SliceRows, taps: &ColumnTaps| {
            let c = [
                if held.has[0] { 1.0 - wb } else { 0.0 },
                if held.has[1] { wb } else { 0.0 },
            ];
            let row_weight = if held.has == [true; 2] {
                1.0
            } else {
                c[0] + c[1]
            };
            let line = &mut band[r * stride..(r + 1) * stride];
            let (row, counts) = line.split_at_mut(width);
            let span = pp.first..pp.first + pp.columns;
            let counts = counts.get_mut(span.clone()).unwrap_or_default();
            crate::simd::vectorised(
                level,
                #[inline(always)]
                || {
                    reduce_row::<R>(
                        &mut row[span],
                        counts,
                        [&held.rows[0], &held.rows[1]],
                        c,
                        &taps.total,
                        row_weight,
                        pp.cue,
                    )
                },
            );
        };
        let mut taps = ColumnTaps::default();
        let mut padded = Vec::with_capacity(na + 2);
        if coarse.principal == 0 {
            // Along x a slice row (x, ·, z) runs across the stream with a
            // stride of a scanline: the z planes in turn (as at one pixel a
            // voxel), each plane's rows b1 − 1 and b1 held while its fine
            // rows between them are taken.
            let all_taps: Vec<ColumnTaps> = planes
                .iter()
                .map(|pp| {
                    let mut t = ColumnTaps::default();
                    t.of(pp, na);
                    t
                })
                .collect();
            let mut state: Vec<(usize, SliceRows)> =
                planes.iter().map(|_| (0, SliceRows::new())).collect();
            let mut column = vec![0u8; na];
            for b1 in 0..=nb as isize {
                for ((pp, taps), (next, held)) in planes.iter().zip(&all_taps).zip(&mut state) {
                    while *next < band_rows {
                        let v = first_row + *next;
                        let (b0, wb) = pp.along_b.at(v);
                        if b0 >= b1 {
                            break;
                        }
                        if b0 == b1 - 1 && rows_of(pp, v).is_some() {
                            held.hold(b0, |b, row| {
                                let has = grid.gather(&mut column, pp.k, b);
                                taps.resample(has.then_some(&column[..]), row, &mut padded);
                                has
                            });
                            take(pp, *next, wb, held, taps);
                        }
                        *next += 1;
                    }
                }
            }
            return;
        }
        let mut kept = SliceRows::new();
        for pp in &planes {
            taps.of(pp, na);
            kept.lower_b = isize::MIN;
            // Along z or y a slice row is contiguous in the stream.
            let mut fill = |b: isize, row: &mut Vec<f32>| {
                let source = grid.row(pp.k, b);
                taps.resample(source, row, &mut padded);
                source.is_some()
            };
            for r in 0..band_rows {
                let Some((b0, wb)) = rows_of(pp, first_row + r) else {
                    continue;
                };
                kept.hold(b0, &mut fill);
                take(pp, r, wb, &kept, &taps);
            }
        }
    });
    finish(reduction, image, width)
}

/// One fine row's samples of a plane (`rows`: its two slice rows resampled
/// at the row's columns, blended by `c`; `total`: each column's weight
/// along a, `row_weight` the row's along b) reduced into `row` (and an
/// average's `counts`): a sample whose taps inside weigh less than a half
/// is none; one whose taps are all inside is the blend itself.
#[inline(always)]
fn reduce_row<const R: u8>(
    row: &mut [f32],
    counts: &mut [f32],
    rows: [&[f32]; 2],
    c: [f32; 2],
    total: &[f32],
    row_weight: f32,
    cue: f32,
) {
    let reduction = reduction_of::<R>();
    let n = row.len();
    let (lower, upper, total) = (&rows[0][..n], &rows[1][..n], &total[..n]);
    for i in 0..n {
        let sum = c[0] * lower[i] + c[1] * upper[i];
        let weight = total[i] * row_weight;
        let value = cue * if weight == 1.0 { sum } else { sum / weight };
        if weight >= 0.5 {
            let out = &mut row[i];
            match reduction {
                Reduction::Maximum => {
                    if value > *out {
                        *out = value
                    }
                }
                Reduction::Minimum => {
                    if value < *out {
                        *out = value
                    }
                }
                Reduction::Average => *out += value,
            }
        }
    }
    if R == AVERAGE {
        for ((n, &t), _) in counts.iter_mut().zip(total).zip(0..n) {
            if t * row_weight >= 0.5 {
                *n += 1.0;
            }
        }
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
    let (stride, mut image) = no_samples(reduction, [width, height]);
    let grid = Planes::of(plan, sw, volume, own.clone());
    let [na, nb, np] = grid.extents;
    let far = (np.max(2) - 1) as f32;
    let nz = grid.nz;
    let owns = |z1: isize| grid.owns(z1);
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
            let gather = |column: &mut [u8], k: usize, b: isize| grid.gather(column, k, b);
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
                take(pp, r, [grid.row(pp.k, b0), grid.row(pp.k, b1)]);
            }
        }
    });
    finish(reduction, image, width)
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

#[cfg(test)]
mod tests;
