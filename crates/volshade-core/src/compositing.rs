//! Compositing (the paper's future work, "translucency by compositing"),
//! and maximum and minimum intensity projection: the blends beside the
//! paper's first opaque voxel, as stages of the same frame.
//!
//! ```text
//! Volume ─(slabs: plane buffer, cubic window)─▶ classification ─▶ compositing ─▶ warp ─▶ Frame
//!          gradient_calculator, shading table     (opacity, shade   (row bands of the   (2-D affine,
//!          as for surfaces                         per voxel)        intermediate image) bilinear)
//! ```
//!
//! **Order.** Samples are taken plane by plane along the volume's principal
//! axis for the view — the stored axis most nearly along the ray, in voxel
//! units — nearest plane first, so every ray meets the planes front to
//! back and each plane once. This is the shear-warp factorisation (Lacroute
//! and Levoy, as VolPack renders): the planes are sheared onto an
//! intermediate image with one pixel per voxel of the plane, where ray
//! (u, v) meets plane k at in-plane voxel coordinates
//! `(u − offset_a(k), v − offset_b(k))`, `offset(k) = offset(0) − shear·k`.
//! The fractional part of the offset is the same for the whole plane, so
//! each plane is resampled with four bilinear weights fixed for the plane.
//! The intermediate image is then warped (a 2-D affine map, bilinear) to
//! the final one. At rotation 0 the principal axis is z, the shear is zero
//! and ray (x, y) takes exactly the voxels of column (x, y).
//!
//! **Classification** (per voxel, before resampling, as VolPack does): the
//! opacity of the grey value through the transfer function, times the
//! gradient-magnitude factor if one is given, corrected for the frame's
//! sample distance Δ (the distance between planes along the ray,
//! `spacing_p / |cos θ_p|`, in mm) against the transfer function's unit
//! of 1 mm: `α' = 1 − (1 − α)^Δ` (a transfer function's opacity is that of
//! a 1 mm layer, so a finer grid or a slanted view gives the same picture); and the shade I of the voxel's gradient
//! through the same shading table (or double-precision lighting) as
//! surface mode, so the colour of a sample is `colour(grey) · I / 255`.
//! `--ambient 1 --diffuse 0 --specular 0` is I = 255: unshaded compositing.
//!
//! **Over.** Premultiplied, front to back, in f32: C += (1 − A)·α·c,
//! A += (1 − A)·α; a pixel takes no more samples once A reaches the
//! termination threshold (default 0.99: what it would still gain is at
//! most 1 − A of the full scale, 1 %). The background shows through the
//! rest: `C + (1 − A)·background`.
//!
//! **Processing elements** own bands of intermediate-image rows and take
//! every plane for their rows, in the same front-to-back order; each pixel
//! is composited by one element in one order, so the bytes do not depend
//! on the thread count (tests hold 1, 2 and 7 threads equal). The
//! classification pass runs on slabs of planes, each voxel a pure function
//! of its neighbourhood.
//!
//! **MIP and MinIP** take the largest or smallest resampled grey value
//! along the ray (no classification, no shading), through the colour map.

use crate::frame::{ms, Frame, StageTimings};
use crate::frame_plan::{BlendStage, FramePlan};
use crate::image_resampling::CoveredImage;
use crate::processing_elements;
use crate::runs::{bits_from, RowOrder, RunVoxel, Runs};
use crate::shear_warp::{Accumulator, CompositePlan};
use crate::simd::CpuLevel;
use crate::translucent_classification::classify_planes;
use crate::translucent_shading::{FrameShades, Normals};
use crate::volume::Volume;
use crate::warp::warp_composite;
use std::time::Instant;

/// The stages after classification: composite, warp, the frame (`runs`
/// those of the frame's principal axis).
pub(crate) fn finish_composite(
    plan: &FramePlan,
    runs: &Runs,
    normals: &Normals,
    grid: &Volume,
    mut timings: StageTimings,
) -> Frame {
    let BlendStage::Composite(c) = &plan.blend else {
        unreachable!("composite frames only")
    };
    let started = Instant::now();
    let tables = FrameShades::of(plan, c, normals);
    timings.shading_ms = ms(started);
    // A grey frame's accumulators hold grey and opacity only: half the
    // bytes of colour's for every pixel composited and warped.
    pub(crate) fn passes<const C: usize>(
        plan: &FramePlan,
        c: &CompositePlan,
        runs: &Runs,
        grid: &Volume,
        tables: &FrameShades,
        timings: &mut StageTimings,
    ) -> (CoveredImage, Option<Vec<[u8; 3]>>) {
        let started = Instant::now();
        // A pre-integrated frame's intermediate image is at its density.
        let sw = c.shear_warp.at_density(c.density);
        let mut intermediate = vec![[0f32; C]; sw.size[0] * sw.size[1]];
        let reach = runs.reach(&c.shear_warp);
        let reach = match &c.pre_integration {
            Some(pre) => {
                let reach = pre_integrated::fine_reach(plan, &sw, reach, c.density);
                let inputs = pre_integrated::Inputs {
                    plan,
                    c,
                    pre,
                    runs,
                    grid,
                    tables,
                };
                pre_integrated::composite(&inputs, &mut intermediate, reach);
                reach
            }
            None => {
                composite(plan, c, runs, tables, &mut intermediate, 0, 0..plan.dims[2]);
                reach
            }
        };
        timings.compositing_ms = ms(started);
        let started = Instant::now();
        let out = warp_composite(plan, c, &sw, &intermediate, reach);
        timings.resampling_ms = ms(started);
        out
    }
    let (image, colour) = if c.grey {
        passes::<2>(plan, c, runs, grid, &tables, &mut timings)
    } else {
        passes::<4>(plan, c, runs, grid, &tables, &mut timings)
    };
    Frame {
        image,
        colour,
        plan: plan.clone(),
        timings,
    }
}

/// A processing element's part of a composite frame before its turn
/// along the rays: its planes classified (its own and one either side, the
/// samples' other taps), their occupancy, the view's tables.
pub struct ElementClassification {
    pub(crate) runs: Runs,
    pub(crate) tables: FrameShades,
}

/// Classify an element's planes for a composite frame (`own`, of a volume
/// or slab holding them with the estimator's ghosts and one more).
pub(crate) fn classify_element(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    own: std::ops::Range<usize>,
) -> ElementClassification {
    let normals = c.normals.clone();
    let nz = plan.dims[2];
    let planes = own.start.saturating_sub(1)..(own.end + 1).min(nz);
    let principal = c.shear_warp.principal;
    let order = RowOrder::of(principal);
    let classified = classify_planes(plan, c, volume, None, &normals, planes, order);
    let runs = classified.into_runs(principal, plan.threads);
    let tables = FrameShades::of(plan, c, &normals);
    ElementClassification { runs, tables }
}

/// The element's turn on some rows: its samples composited over the
/// accumulators the elements before it along the rays left (`rows`: whole
/// intermediate rows from `first_row`).
pub(crate) fn composite_element(
    plan: &FramePlan,
    c: &CompositePlan,
    element: &ElementClassification,
    rows: &mut [Accumulator],
    first_row: usize,
    own: std::ops::Range<usize>,
) {
    composite(
        plan,
        c,
        &element.runs,
        &element.tables,
        rows,
        first_row,
        own,
    )
}

/// The warp of composited accumulators into the frame.
pub(crate) fn warp_accumulators(
    plan: &FramePlan,
    c: &CompositePlan,
    intermediate: &[Accumulator],
) -> (CoveredImage, Option<Vec<[u8; 3]>>) {
    // Every element's samples are in them: the whole intermediate image.
    warp_composite(
        plan,
        c,
        &c.shear_warp,
        intermediate,
        ([0, 0], c.shear_warp.size),
    )
}

/// The compositing pass: bands of intermediate rows, every plane front to
/// back for each, over the accumulators `image` holds (rows from
/// `first_row`; zero for a whole frame) — of the samples a processing element owning the stored planes
/// `own` (along z) takes, as `project` takes them. The elements compositing
/// in turn along the rays, each over the accumulators the one before it
/// left, give the whole frame's accumulators (`sort_last`).
pub(crate) fn composite<const C: usize>(
    plan: &FramePlan,
    c: &CompositePlan,
    runs: &Runs,
    tables: &FrameShades,
    image: &mut [[f32; C]],
    first_row: usize,
    own: std::ops::Range<usize>,
) {
    let width = c.shear_warp.size[0];
    let threads = plan.threads;
    let weights = if threads > 1 {
        row_weights(plan, c, runs, first_row, image.len() / width.max(1), &own)
    } else {
        Vec::new()
    };
    let own = &own;
    processing_elements::for_each_balanced_band(
        threads,
        &BAND_SPEEDS,
        image,
        width,
        &weights,
        |band_row, band| {
            let first_row = first_row + band_row;
            composite_band(plan, c, runs, tables, first_row, band, own)
        },
    );
}

/// The processing elements' speeds at compositing bands of rows, for the
/// next frame's bands.
pub(crate) static BAND_SPEEDS: processing_elements::ElementSpeeds =
    processing_elements::ElementSpeeds::new();

/// The work each intermediate row of `rows` from `first_row` takes: the
/// voxels with opacity of the slice rows it samples, over the planes
/// (each slice row feeds the two intermediate rows it lies between), and
/// one for each plane's visit — so the processing elements' bands of rows
/// balance the work, not the row count.
pub(crate) fn row_weights(
    plan: &FramePlan,
    c: &CompositePlan,
    runs: &Runs,
    first_row: usize,
    rows: usize,
    own: &std::ops::Range<usize>,
) -> Vec<u64> {
    let sw = &c.shear_warp;
    let np = plan.dims[sw.principal];
    let mut weights = vec![np as u64; rows];
    for k in 0..np {
        if sw.principal == 2 && !own.contains(&k) {
            continue;
        }
        let [_, (ib, _)] = sw.plane_offset(k);
        runs.for_each_row_length(k, |b, n| {
            let n = n as u64;
            // Slice row b is row b1 of v = b + ib and row b0 of v + 1.
            let r = b as isize + ib - first_row as isize;
            if (0..rows as isize).contains(&r) {
                weights[r as usize] += n;
            }
            if (-1..rows as isize - 1).contains(&r) {
                weights[(r + 1) as usize] += n;
            }
        });
    }
    weights
}

/// [`composite`]'s work on one band of rows, its accumulators of `C`
/// channels: premultiplied grey and opacity (2), or colour and opacity (4).
pub(crate) fn composite_band<'r, const C: usize>(
    plan: &FramePlan,
    c: &CompositePlan,
    runs: &'r Runs,
    tables: &FrameShades,
    first_row: usize,
    band: &mut [[f32; C]],
    own: &std::ops::Range<usize>,
) {
    const { assert!(C == 2 || C == 4) };
    let opacity = C - 1;
    let sw = &c.shear_warp;
    let width = sw.size[0];
    let rows = band.len() / width;
    let (np, nb) = (plan.dims[sw.principal], plan.dims[sw.b]);
    let nz = plan.dims[2] as isize;
    let owns = |z1: isize| own.contains(&(z1.clamp(0, nz - 1) as usize));
    // colour / 255 per channel, premultiplied by the sample's α·I below.
    let colour: [[f32; 3]; 256] = c.colour.map(|rgb| rgb.map(|v| v as f32 / 255.0));
    let termination = c.termination;
    let level = plan.cpu;
    // Per row, a bit for each pixel whose opacity reached the termination.
    let words = width.div_ceil(64);
    let mut done = vec![0u64; rows * words];
    // Accumulators another element left: those past the termination stay.
    for (i, acc) in band.iter().enumerate() {
        if acc[opacity] >= termination {
            done[(i / width) * words + (i % width) / 64] |= 1 << ((i % width) % 64);
        }
    }
    let mut dense = vec![[0f32; C]; width + 1];
    // A voxel's premultiplied grey (or red, green, blue), then opacity.
    let sample = |v: &RunVoxel| {
        let alpha = tables.correction[v.base as usize];
        let lit = alpha * tables.shades[v.normal as usize];
        let rgb = &colour[v.grey as usize];
        std::array::from_fn(|ch| if ch < C - 1 { lit * rgb[ch] } else { alpha })
    };
    let mut resample =
        |run: &'r [RunVoxel], b: isize, ia: isize, fa: f32, out: &mut Resampled<'r, C>| {
            out.row = b;
            let by_voxel = Resampled::<C>::by_voxel(run);
            out.write(run, (ia, fa), by_voxel, &mut dense, level, sample);
        };
    let mut upper = Resampled::new(width);
    let mut lower = Resampled::new(width);
    // A plane's slice rows the band samples, each found once (not at each
    // of its several reads), from slice row `sliced` on.
    let mut slices: Vec<(&'r [RunVoxel], &'r [u64])> = Vec::new();
    for k in sw.planes(np) {
        if sw.principal == 2 && !own.contains(&k) {
            continue;
        }
        let [(ia, fa), (ib, fb)] = sw.plane_offset(k);
        upper.row = isize::MIN;
        lower.row = isize::MIN;
        // With z along a: the pixels whose upper tap a1 = u − ia is owned.
        let (own_u0, own_u1) = if sw.a == 2 {
            (
                if own.start == 0 {
                    isize::MIN
                } else {
                    own.start as isize + ia
                },
                if own.end as isize == nz {
                    isize::MAX
                } else {
                    own.end as isize + ia
                },
            )
        } else {
            (isize::MIN, isize::MAX)
        };
        // Only the intermediate rows v that sample an occupied slice row
        // (b1 = v − ib or b0 = v − ib − 1).
        let Some((b_first, b_last)) = runs.occupied_rows(k) else {
            continue;
        };
        let r_first = (b_first as isize + ib - first_row as isize).max(0) as usize;
        let r_end =
            (b_last as isize + ib + 2 - first_row as isize).clamp(0, rows as isize) as usize;
        // Slice rows b0 of the first row to b1 of the last, within the occupied.
        let sliced = ((first_row + r_first) as isize - ib - 1).max(b_first as isize);
        let last = ((first_row + r_end) as isize - ib - 1).min(b_last as isize);
        slices.clear();
        if let Some(plane) = runs.plane(k) {
            slices.extend((sliced..=last).map(|b| plane.slice_row(b as usize)));
        }
        let slice = |b: isize| -> (&'r [RunVoxel], &'r [u64]) {
            match slices.get(b.wrapping_sub(sliced) as usize) {
                Some(&found) => found,
                None => (&[], &[]),
            }
        };
        for r in r_first..r_end {
            let v = (first_row + r) as isize;
            // Slice rows b1 = v − ib (weight 1 − fb) and b0 = b1 − 1 (weight fb).
            let b1 = v - ib;
            let b0 = b1 - 1;
            if sw.b == 2 && !owns(b1) {
                continue;
            }
            let row_ok = |b: isize| (0..nb as isize).contains(&b);
            let (ok0, ok1) = (row_ok(b0) && fb > 0.0, row_ok(b1));
            if !ok0 && !ok1 {
                continue;
            }
            // The span of u where some tap has opacity.
            let mut span: Option<(isize, isize)> = None;
            for (ok, b) in [(ok0, b0), (ok1, b1)] {
                if ok {
                    let run = slice(b).0;
                    if let (Some(first), Some(last)) = (run.first(), run.last()) {
                        let s = (first.a as isize + ia, last.a as isize + 1 + ia + 1);
                        span = Some(match span {
                            None => s,
                            Some((x, y)) => (x.min(s.0), y.max(s.1)),
                        });
                    }
                }
            }
            let Some((u0, u1)) = span else { continue };
            let (u0, u1) = (u0.max(own_u0), u1.min(own_u1));
            let (u0, u1) = (u0.max(0) as usize, (u1.max(0) as usize).min(width));
            // A row whose pixels there have all stopped takes nothing more.
            let row_done = &done[r * words..(r + 1) * words];
            if u0 >= u1 || (u0 / 64..=(u1 - 1) / 64).all(|w| row_done[w] == u64::MAX) {
                continue;
            }
            // The resampled rows: the last row's lower one is this row's upper.
            if ok0 && upper.row != b0 {
                if lower.row == b0 {
                    std::mem::swap(&mut upper, &mut lower);
                } else {
                    resample(slice(b0).0, b0, ia, fa, &mut upper);
                }
            }
            if ok1 && lower.row != b1 {
                resample(slice(b1).0, b1, ia, fa, &mut lower);
            }
            let row = &mut band[r * width..(r + 1) * width];
            let row_done = &mut done[r * words..(r + 1) * words];
            // The two slice rows' occupancy (none where a tap is not taken).
            let occupancy = |ok: bool, b: isize| if ok { slice(b).1 } else { &[] };
            let (bits0, bits1) = (occupancy(ok0, b0), occupancy(ok1, b1));
            let gb = 1.0 - fb;
            for block in u0 / 64..=(u1 - 1) / 64 {
                // These 64 pixels: those some tap of which has opacity (the
                // occupancy of both rows at a − 1 and a, a = u − ia), within
                // u0..u1, that have not stopped.
                let lo = block * 64;
                let first_a = lo as isize - ia;
                let mut wanted = 0u64;
                for bits in [bits0, bits1] {
                    wanted |= bits_from(bits, first_a) | bits_from(bits, first_a - 1);
                }
                wanted &= !row_done[block];
                if lo < u0 {
                    wanted &= u64::MAX << (u0 - lo);
                }
                if u1 - lo < 64 {
                    wanted &= (1u64 << (u1 - lo)) - 1;
                }
                let mut stopped = 0u64;
                if row_done[block] == 0 && wanted.count_ones() >= DENSE_PIXELS {
                    // Most of the block: every pixel of it within u0..u1
                    // in one pass (the others add an exact 0).
                    let (from, to) = (lo.max(u0), (lo + 64).min(u1));
                    let taps = (
                        ok0.then(|| &upper.values[from..to]),
                        ok1.then(|| &lower.values[from..to]),
                    );
                    let accs = &mut row[from..to];
                    let stopped = crate::simd::vectorised(
                        level,
                        #[inline(always)]
                        || over_span(accs, taps, fb, gb, termination),
                    );
                    row_done[block] |= stopped << (from - lo);
                    continue;
                }
                while wanted != 0 {
                    let bit = wanted.trailing_zeros();
                    wanted &= wanted - 1;
                    let u = lo + bit as usize;
                    let (h0, h1) = (
                        if ok0 { upper.values[u] } else { [0.0; C] },
                        if ok1 { lower.values[u] } else { [0.0; C] },
                    );
                    // A sample of no opacity has no colour (premultiplied):
                    // adding it changes nothing, so no branch on it.
                    let acc = &mut row[u];
                    let t = 1.0 - acc[opacity];
                    for ch in 0..C {
                        acc[ch] += t * (fb * h0[ch] + gb * h1[ch]);
                    }
                    if acc[opacity] >= termination {
                        stopped |= 1 << bit;
                    }
                }
                row_done[block] |= stopped;
            }
        }
    }
}

/// A slice row resampled along a for one plane: premultiplied colour and
/// opacity at every intermediate pixel u of the row, `values[u]`, from the
/// row's run of voxels with opacity; zero outside `written`, which holds
/// the run's pixels (the plane's offset keeps them within the row: ia ≥ 0,
/// and a + ia + 1 < width). Each serves the two intermediate rows it lies
/// between.
pub(crate) struct Resampled<'r, const C: usize> {
    /// The slice row b it holds (`isize::MIN`: none yet this plane).
    pub(crate) row: isize,
    pub(crate) written: std::ops::Range<usize>,
    /// When the row was written voxel by voxel: its run and offset ia,
    /// whose two pixels per voxel are all it wrote within `written`.
    pub(crate) sparse: Option<(&'r [RunVoxel], usize)>,
    pub(crate) values: Vec<[f32; C]>,
}

impl<'r, const C: usize> Resampled<'r, C> {
    pub(crate) fn new(width: usize) -> Self {
        Resampled {
            row: isize::MIN,
            written: 0..0,
            sparse: None,
            values: vec![[0.0; C]; width],
        }
    }

    /// Whether a run is resampled voxel by voxel: fewer than one voxel in
    /// [`SPARSE_SPAN`] along its span.
    pub(crate) fn by_voxel(run: &[RunVoxel]) -> bool {
        match (run.first(), run.last()) {
            (Some(first), Some(last)) => run.len() * SPARSE_SPAN < (last.a - first.a) as usize + 2,
            _ => false,
        }
    }

    /// The row resampled from `run`, whose voxel a lands on pixels a + ia
    /// (weight 1 − fa) and a + ia + 1 (fa): pixel u takes fa of voxel
    /// u − ia − 1, then 1 − fa of voxel u − ia. `by_voxel` or along the
    /// span through `dense` (`width + 1` samples), the same sums either way.
    pub(crate) fn write(
        &mut self,
        run: &'r [RunVoxel],
        (ia, fa): (isize, f32),
        by_voxel: bool,
        dense: &mut [[f32; C]],
        level: CpuLevel,
        sample: impl Fn(&RunVoxel) -> [f32; C],
    ) {
        let old = std::mem::replace(&mut self.written, 0..0);
        let old_sparse = self.sparse.take();
        let (Some(first), Some(last)) = (run.first(), run.last()) else {
            clear(&mut self.values, old, old_sparse, 0..0);
            return;
        };
        let ia = ia as usize;
        let (start, end) = (first.a as usize + ia, last.a as usize + ia + 2);
        self.written = start..end;
        let (w0, w1) = (1.0 - fa, fa);
        if by_voxel {
            // Each voxel's two pixels: a pixel with one voxel takes its one
            // product, with two w1·before + w0·own — the pass's sums below.
            clear(&mut self.values, old, old_sparse, 0..0);
            self.sparse = Some((run, ia));
            // `carry`: w1 of the voxel before, at pixel `next` (0 + x is
            // exactly x, so a pixel with no voxel before takes w0·own).
            let values = &mut self.values;
            let (mut next, mut carry) = (usize::MAX, [0f32; C]);
            for v in run {
                let p = sample(v);
                let u = v.a as usize + ia;
                let before = if u == next { carry } else { [0.0; C] };
                values[u] = std::array::from_fn(|ch| before[ch] + w0 * p[ch]);
                carry = p.map(|x| w1 * x);
                values[u + 1] = carry;
                next = u + 1;
            }
            return;
        }
        // Only the last row's pixels this one does not overwrite are cleared.
        clear(&mut self.values, old, old_sparse, start..end);
        // The run's samples at their pixels (`dense[u + 1]`, zeros
        // between), then each pixel u the blend w1·sample(u − 1) +
        // w0·sample(u) in one pass that vectorises: where a pixel has no
        // voxel its sample is an exact 0, so each sum is the one voxel by voxel.
        let dense = &mut dense[start..end + 1];
        dense.fill([0.0; C]);
        for v in run {
            dense[v.a as usize + ia + 1 - start] = sample(v);
        }
        let values = &mut self.values[start..end];
        crate::simd::vectorised(
            level,
            #[inline(always)]
            || blend_samples(values, dense, w0, w1),
        );
    }
}

/// A resampled row's pixels from its samples at their pixels (`dense`,
/// one more than `values`: `dense[u + 1]` the sample at pixel u, an exact
/// 0 where no voxel lands): pixel u takes `w1` of the sample before it and
/// `w0` of its own.
#[inline(always)]
pub(crate) fn blend_samples<const C: usize>(
    values: &mut [[f32; C]],
    dense: &[[f32; C]],
    w0: f32,
    w1: f32,
) {
    for (value, pair) in values.iter_mut().zip(dense.windows(2)) {
        *value = std::array::from_fn(|ch| w1 * pair[0][ch] + w0 * pair[1][ch]);
    }
}

/// Voxels along a slice row's span fewer than one in this many: the row is
/// resampled voxel by voxel ([`Resampled::write`]), not along its whole span.
pub(crate) const SPARSE_SPAN: usize = 4;

/// A resampled row's pixels zeroed where its last writing left values
/// (`old`, or only its voxels' pixels when it was written voxel by voxel),
/// except those in `keep`, which the next writing overwrites.
#[inline(always)]
pub(crate) fn clear<const C: usize>(
    values: &mut [[f32; C]],
    old: std::ops::Range<usize>,
    sparse: Option<(&[RunVoxel], usize)>,
    keep: std::ops::Range<usize>,
) {
    match sparse {
        Some((run, ia)) => {
            for v in run {
                let u = v.a as usize + ia;
                values[u] = [0.0; C];
                values[u + 1] = [0.0; C];
            }
        }
        None => {
            values[old.start..old.end.min(keep.start).max(old.start)].fill([0.0; C]);
            values[old.start.max(keep.end).min(old.end)..old.end].fill([0.0; C]);
        }
    }
}

/// Set bits of a block of 64 pixels past which the over loop takes every
/// pixel of the block's span, not only those a tap of which has opacity.
pub(crate) const DENSE_PIXELS: u32 = 16;

/// The two resampled rows a row of samples blends (none: a row not taken).
pub(crate) type SampleRows<'a, const C: usize> = (Option<&'a [[f32; C]]>, Option<&'a [[f32; C]]>);

/// Samples blended from two resampled rows' taps (`fb` of the upper, `gb`
/// of the lower; a row not taken adds nothing) composited under the
/// accumulators `accs`, as the over loop composites each pixel — in one
/// pass that vectorises. The bits of the pixels whose opacity reached
/// `termination`.
#[inline(always)]
pub(crate) fn over_span<const C: usize>(
    accs: &mut [[f32; C]],
    (upper, lower): SampleRows<'_, C>,
    fb: f32,
    gb: f32,
    termination: f32,
) -> u64 {
    let opacity = C - 1;
    let zero = [0f32; C];
    let n = accs.len();
    match (upper, lower) {
        (Some(h0), Some(h1)) => {
            for ((acc, h0), h1) in accs.iter_mut().zip(&h0[..n]).zip(&h1[..n]) {
                let t = 1.0 - acc[opacity];
                for ch in 0..C {
                    acc[ch] += t * (fb * h0[ch] + gb * h1[ch]);
                }
            }
        }
        (Some(h0), None) => {
            for (acc, h0) in accs.iter_mut().zip(&h0[..n]) {
                let t = 1.0 - acc[opacity];
                for ch in 0..C {
                    acc[ch] += t * (fb * h0[ch] + gb * zero[ch]);
                }
            }
        }
        (None, Some(h1)) => {
            for (acc, h1) in accs.iter_mut().zip(&h1[..n]) {
                let t = 1.0 - acc[opacity];
                for ch in 0..C {
                    acc[ch] += t * (fb * zero[ch] + gb * h1[ch]);
                }
            }
        }
        (None, None) => {}
    }
    let mut stopped = 0u64;
    for (i, acc) in accs.iter().enumerate() {
        stopped |= ((acc[opacity] >= termination) as u64) << i;
    }
    stopped
}

pub(crate) mod pre_integrated;

#[cfg(test)]
mod tests;
