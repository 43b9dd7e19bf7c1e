//! Classification for compositing (per voxel, before resampling, as
//! VolPack does): the opacity of the grey value through the transfer
//! function, times the gradient-magnitude factor if one is given, and the
//! index of its shade, on slabs of z planes streamed through the plane
//! buffer and the cubic (or wide) window on the processing elements. The
//! sample-distance correction is applied later, per frame, by
//! [`crate::translucent_shading::FrameShades`].

use crate::frame_plan::FramePlan;
use crate::gradient_calculator::{CENTRAL, CUBIC, SIDES, SPAN_LANES};
use crate::plane_buffer::stream_slab_cut;
use crate::processing_elements;
use crate::runs::{
    occupancy_words, Classified, RowOrder, RunVoxel, Segment, SlabClassification, ROW_STARTS,
    RUN_VOXELS,
};
use crate::shading_table::IndexFormat;
use crate::shear_warp::{round_base, CompositePlan, CORRECTION_STEPS};
use crate::simd::{mask_words, opaque_mask, CpuLevel};
use crate::translucent_shading::Normals;
use crate::volume::Volume;
use crate::wide_window::stream_slab_filtered;

/// A voxel's opacity before the view (in 4096ths): the grey value's, times
/// the gradient factor when the transfer function has one. A
/// pre-integrated frame's voxel keeps its gradient factor alone (the
/// segment's opacity is the tables'), and is kept when it is 0.
#[inline(always)]
pub(crate) fn base_alpha(c: &CompositePlan, grey: u8, gradient: Option<[i32; 3]>) -> u16 {
    let pre_integrated = c.pre_integration.is_some();
    let a0 = if pre_integrated {
        1.0
    } else {
        c.opacity[grey as usize]
    };
    let factor = match (&c.gradient, gradient) {
        (Some(ramp), Some(g)) => {
            let m: f64 = (0..3)
                .map(|k| (g[k] as f64 / c.gradient_scale[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            ramp.at(m as f32).clamp(0.0, 1.0)
        }
        _ => 1.0,
    };
    round_base((a0 * factor).clamp(0.0, 1.0) * CORRECTION_STEPS as f32)
}

/// Whether the classification reads gradients (for the transfer function,
/// or for shading).
pub(crate) fn needs_gradient(plan: &FramePlan, c: &CompositePlan) -> bool {
    let m = plan.lighting.model();
    c.gradient.is_some() || m.diffuse > 0.0 || m.specular > 0.0
}

/// The classification pass: slabs of z planes on the processing elements,
/// each through its plane buffer and cubic window. Streaming runs it every
/// frame; static mode once (with `normals` a table format).
pub(crate) fn classify(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    normals: &Normals,
) -> Classified {
    classify_planes(
        plan,
        c,
        volume,
        None,
        normals,
        0..plan.dims[2],
        RowOrder::Scanlines,
    )
}

/// [`classify`] of planes `planes` of a volume or slab, its other held
/// planes left transparent: a processing element's own planes and the one
/// plane either side its samples blend with; each plane's voxels in `order`.
/// With `recolour` (a volume of the same grid), each kept voxel's grey is
/// replaced by that volume's at its place after its opacity is taken: a
/// colour volume's channel, composited through a grey colour map.
pub(crate) fn classify_planes(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    recolour: Option<&Volume>,
    normals: &Normals,
    planes: std::ops::Range<usize>,
    order: RowOrder,
) -> Classified {
    // One dispatch on the estimator per slab; the voxel loop is specialised.
    let words = plan.dims[0].div_ceil(64);
    let element = |planes: std::ops::Range<usize>| {
        let scanlines = planes.len() * plan.dims[1];
        let mut slab = SlabClassification {
            runs: Segment {
                starts: ROW_STARTS.take(scanlines + 1),
                voxels: RUN_VOXELS.take_largest(),
                bits: occupancy_words(scanlines * words),
                planes: planes.clone(),
                boxes: Vec::new(),
            },
            columns: vec![0; planes.len() * plan.dims[0]],
            ny: plan.dims[1],
            regroup: match order {
                RowOrder::Scanlines => None,
                RowOrder::Planes(axis) => Some(axis),
            },
        };
        slab.runs.starts.push(0);
        let (v, n, p, r) = (volume, normals, planes, recolour);
        match plan.estimator.id() {
            CENTRAL => classify_slab::<CENTRAL>(plan, c, v, r, n, p, &mut slab),
            CUBIC => classify_slab::<CUBIC>(plan, c, v, r, n, p, &mut slab),
            SIDES => classify_slab::<SIDES>(plan, c, v, r, n, p, &mut slab),
            _ => classify_wide_slab(plan, c, v, r, n, p, &mut slab),
        }
        slab.finish(plan.dims);
        slab
    };
    // Without weights (one element, or nothing translucent), by plane count.
    let weights = plane_weights(plan, c, volume, planes.clone());
    let unmeasured = processing_elements::ElementSpeeds::new();
    let (weights, speeds) = match &weights {
        Some(w) => (&w[..], &SLAB_SPEEDS),
        None => (&vec![1; planes.len()][..], &unmeasured),
    };
    let slabs = processing_elements::map_balanced(plan.threads, speeds, weights, |r| {
        element(planes.start + r.start..planes.start + r.end)
    });
    Classified {
        dims: plan.dims,
        held: volume.held_planes(),
        parts: slabs.into_iter().map(|s| s.runs).collect(),
        order,
    }
}

/// A plane's scanlines [`plane_weights`] samples: one in this many.
pub(crate) const WEIGHT_SAMPLING: usize = 8;

/// A plane's fixed weight in [`plane_weights`], in chunks of 16 voxels
/// holding candidates: one for this many of its chunks. On the CT head a
/// plane took 10.7 µs and 0.059 µs more for each chunk with a candidate
/// (a least-squares fit over its 108 planes on one thread; that fit's
/// error, 4.0 µs a plane, was half the one by the candidates' clusters'
/// voxels), so a plane's streaming and marking weigh as much as 181 of
/// its 4096 chunks.
pub(crate) const PLANE_CHUNKS_A_FIXED_CHUNK: usize = 22;

/// The expected work of classifying each of `planes`, by which the
/// classification's slabs are cut (one a processing element,
/// [`processing_elements::map_balanced`]), rather than by plane count: a
/// plane's weight is its chunks of 16 voxels holding a candidate (the
/// 5×5×5 gradients are computed a chunk at a time; the others' clusters
/// follow them), counted on one scanline in [`WEIGHT_SAMPLING`], and its
/// fixed cost ([`PLANE_CHUNKS_A_FIXED_CHUNK`]). Cut by plane count, the CT
/// head's two slabs took 3.5 and 2.3 ms (its lower half holds 58% of the
/// candidates' clusters). None on one processing element (nothing is
/// read), or with nothing translucent.
pub(crate) fn plane_weights(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    planes: std::ops::Range<usize>,
) -> Option<Vec<u64>> {
    let least = c
        .least_translucent
        .filter(|_| plan.threads > 1 && planes.len() > 1)?;
    let [nx, ny, _] = plan.dims;
    let level = plan.cpu;
    let fixed = (nx.div_ceil(16) * ny / PLANE_CHUNKS_A_FIXED_CHUNK) as u64;
    let mut masks = vec![0u64; mask_words(nx)];
    let weights = planes
        .map(|z| {
            let plane = volume.plane(z);
            let mut chunks = 0u32;
            for y in (0..ny).step_by(WEIGHT_SAMPLING) {
                opaque_mask(level, &plane[y * nx..][..nx], least, &mut masks);
                for &w in &masks {
                    chunks += crate::simd::chunk_bits(w).count_ones();
                }
            }
            fixed + chunks as u64 * WEIGHT_SAMPLING as u64
        })
        .collect();
    Some(weights)
}

/// The processing elements' speeds at classifying slabs, for the next
/// frame's cuts ([`plane_weights`]).
pub(crate) static SLAB_SPEEDS: processing_elements::ElementSpeeds =
    processing_elements::ElementSpeeds::new();

/// One processing element's slab of the classification pass, through the
/// plane buffer and cubic window (`E`: central, cubic or weighted sides).
/// The side operators' gradients are taken for a scanline's clusters in
/// vector lanes; the central difference's, six bytes a voxel, so too on a
/// scanline dense with candidates, but one candidate at a time on a sparse
/// one ([`RowScratch::sparse`]: there a cluster's gaps and a chunk's
/// unused lanes cost more than the lanes save — in lanes throughout, the
/// CT head's preparation took 11–18% longer, paired runs; one at a time
/// throughout, the noisy phantom's took longer than Farid's 5×5×5).
pub(crate) fn classify_slab<const E: u8>(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    recolour: Option<&Volume>,
    normals: &Normals,
    planes: std::ops::Range<usize>,
    slab: &mut SlabClassification,
) {
    let mut scratch = RowScratch::new(plan, c, normals);
    let level = plan.cpu;
    let format = normals.format();
    stream_slab_cut(volume, planes, plan.cut(), |z, window| {
        for y in 0..plan.dims[1] {
            let kept = slab.runs.voxels.len();
            let row = window.centre_row(y);
            let candidates = scratch.candidates(c, row);
            if candidates && E == CENTRAL && scratch.sparse() {
                let gradient = |x: usize| window.central(window.padded_index(x, y));
                let normal = |_: usize, g: [i32; 3]| normals.index(plan, g);
                let gradients = scratch.reads != Reads::Nothing;
                classify_candidates(c, gradients, row, gradient, normal, &mut scratch, slab);
            } else if candidates {
                let span = |_: &[u64],
                            xs: &[_],
                            g: Option<&mut [[i32; 3]]>,
                            indices: Option<&mut [u16]>| {
                    let indices = format.as_ref().zip(indices);
                    window.gradient_spans::<E>(level, y, xs, &plan.kernel, g, indices);
                };
                classify_scanline(plan, c, normals, row, &mut scratch, slab, span);
            }
            recolour_scanline(recolour, z, y, &mut slab.runs.voxels[kept..]);
            slab.end_scanline();
        }
    });
}

/// The grey of a scanline's kept voxels from `recolour`'s row at (y, z)
/// (see [`classify_planes`]); nothing without one.
#[inline(always)]
fn recolour_scanline(recolour: Option<&Volume>, z: usize, y: usize, voxels: &mut [RunVoxel]) {
    if let Some(channel) = recolour {
        let nx = channel.dims()[0];
        let row = &channel.plane(z)[y * nx..(y + 1) * nx];
        for v in voxels {
            v.grey = row[v.a as usize];
        }
    }
}

/// [`classify_slab`] through the wide plane buffer and the 5×5×5 window;
/// the gradients from the planes filtered as they arrive (the separable
/// sums, computed once a plane), or none when the frame needs none.
pub(crate) fn classify_wide_slab(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    recolour: Option<&Volume>,
    normals: &Normals,
    planes: std::ops::Range<usize>,
    slab: &mut SlabClassification,
) {
    if Reads::of(plan, c, normals) == Reads::Nothing {
        // No gradient read: the cubic window's stream gives the same bytes.
        return classify_slab::<CENTRAL>(plan, c, volume, recolour, normals, planes, slab);
    }
    let mut scratch = RowScratch::new(plan, c, normals);
    let level = plan.cpu;
    scratch.clustered = !crate::simd::separable_chunks_run(level);
    let format = normals.format();
    stream_slab_filtered(
        volume,
        planes,
        plan.cut(),
        plan.kernel,
        format,
        |z, window, filtered| {
            for y in 0..plan.dims[1] {
                let kept = slab.runs.voxels.len();
                let row = window.centre_row(y);
                if scratch.candidates(c, row) {
                    type Out<'a, T> = Option<&'a mut [T]>;
                    let spans = |masks: &[u64], xs: &[_], g: Out<[i32; 3]>, i: Out<u16>| {
                        filtered.marked(level, window, y, masks, xs, g, i)
                    };
                    classify_scanline(plan, c, normals, row, &mut scratch, slab, spans);
                }
                recolour_scanline(recolour, z, y, &mut slab.runs.voxels[kept..]);
                slab.end_scanline();
            }
        },
    );
}

/// What a frame's classification reads of each candidate's gradient,
/// decided once a slab.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Reads {
    /// Nothing: no shading, no gradient opacity, no table.
    Nothing,
    /// Its table index alone (the gradients stay in registers).
    Index,
    /// The gradient itself, for the transfer function's magnitude or the
    /// double-precision shade (and its index, with a table).
    Gradient,
}

impl Reads {
    pub(crate) fn of(plan: &FramePlan, c: &CompositePlan, normals: &Normals) -> Reads {
        let table = matches!(normals, Normals::Table(_));
        if !(needs_gradient(plan, c) || table) {
            Reads::Nothing
        } else if table && c.gradient.is_none() {
            Reads::Index
        } else {
            Reads::Gradient
        }
    }
}

/// One scanline of a slab's classification, its candidates marked
/// ([`RowScratch::candidates`], some). When the frame reads gradients,
/// `spans` computes them for the scanline's clusters of candidates (not
/// for the gaps between them), a vector at a time and in one dispatch:
/// into the scanline's gradients, where a voxel keeps more of its gradient
/// than a table index, and into its table indices, where it keeps one.
/// Then the candidates are kept and appended to the slab.
#[inline(always)]
pub(crate) fn classify_scanline(
    plan: &FramePlan,
    c: &CompositePlan,
    normals: &Normals,
    row: &[u8],
    scratch: &mut RowScratch,
    slab: &mut SlabClassification,
    mut spans: impl FnMut(
        &[u64],
        &[std::ops::Range<usize>],
        Option<&mut [[i32; 3]]>,
        Option<&mut [u16]>,
    ),
) {
    if scratch.reads == Reads::Nothing {
        let normal = |_: usize, g: [i32; 3]| normals.index(plan, g);
        return classify_candidates(c, false, row, |_| [0; 3], normal, scratch, slab);
    }
    let format = scratch.format;
    let read_gradients = scratch.reads == Reads::Gradient;
    let mut grads = std::mem::take(&mut scratch.gradients);
    let mut indices = std::mem::take(&mut scratch.indices);
    let clusters = &mut scratch.clusters;
    clusters.clear();
    if scratch.clustered {
        for_each_cluster(&scratch.masks, |xs| clusters.push(xs));
    }
    let wanted = format.is_some().then_some(&mut indices[..]);
    spans(
        &scratch.masks,
        clusters,
        read_gradients.then_some(&mut grads[..]),
        wanted,
    );
    if read_gradients {
        let gradient = |x: usize| grads[x];
        let normal = |x: usize, g: [i32; 3]| match format {
            Some(_) => indices[x],
            None => normals.index(plan, g),
        };
        classify_candidates(c, true, row, gradient, normal, scratch, slab);
    } else {
        let level = plan.cpu;
        keep_indexed_candidates(level, row, &indices, scratch, slab);
    }
    (scratch.gradients, scratch.indices) = (grads, indices);
}

/// [`classify_candidates`] where a voxel keeps a table index and its
/// opacity does not depend on its gradient: the candidates with a base
/// opacity kept by [`crate::simd::keep_candidates`] (sixteen at a time on
/// AVX-512), packed, and appended to the slab.
#[inline(always)]
pub(crate) fn keep_indexed_candidates(
    level: CpuLevel,
    row: &[u8],
    indices: &[u16],
    scratch: &mut RowScratch,
    slab: &mut SlabClassification,
) {
    let r = slab.runs.starts.len() - 1;
    let (nx, words) = (row.len(), scratch.masks.len());
    let occupancy = &mut slab.runs.bits[r * words..][..words];
    let RowScratch {
        masks,
        packed,
        base,
        ..
    } = scratch;
    let n = crate::simd::keep_candidates(level, row, masks, base, indices, packed, occupancy);
    slab.runs
        .voxels
        .extend(packed[..n].iter().map(|&p| RunVoxel::unpack(p)));
    if slab.regroup == Some(0) {
        let columns = &mut slab.columns[r / slab.ny * nx..][..nx];
        for v in &slab.runs.voxels[slab.runs.voxels.len() - n..] {
            columns[v.a as usize] += 1;
        }
    }
}

/// Candidates closer than this along a scanline share one gradient call
/// (the voxels between them computed too); farther apart, the gap is skipped.
pub(crate) const CLUSTER_GAP: usize = 16;

/// The clusters of a scanline's marked voxels (`masks`, a bit a voxel):
/// each run of them, runs less than [`CLUSTER_GAP`] apart joined, in order.
pub(crate) fn for_each_cluster(masks: &[u64], mut each: impl FnMut(std::ops::Range<usize>)) {
    let mut current: Option<std::ops::Range<usize>> = None;
    for (w, &word) in masks.iter().enumerate() {
        let mut bits = word;
        while bits != 0 {
            let first = bits.trailing_zeros();
            let end = first + (bits >> first).trailing_ones();
            bits = if end == 64 { 0 } else { bits & (!0u64 << end) };
            let run = w * 64 + first as usize..w * 64 + end as usize;
            match &mut current {
                Some(c) if run.start - c.end < CLUSTER_GAP => c.end = run.end,
                _ => {
                    if let Some(c) = current.replace(run) {
                        each(c);
                    }
                }
            }
        }
    }
    if let Some(c) = current {
        each(c);
    }
}

/// One scanline's candidates (`scratch.masks`, from
/// [`RowScratch::candidates`]: the voxels at least the least grey value
/// with opacity, found a word of 64 at a time) classified — the other
/// transparent ones skipped before their gradient — and appended to the
/// slab with their base opacities and normal indices.
#[inline(always)]
pub(crate) fn classify_candidates(
    c: &CompositePlan,
    gradients: bool,
    row: &[u8],
    gradient: impl Fn(usize) -> [i32; 3],
    normal: impl Fn(usize, [i32; 3]) -> u16,
    scratch: &mut RowScratch,
    slab: &mut SlabClassification,
) {
    let RowScratch { masks, line, .. } = scratch;
    let r = slab.runs.starts.len() - 1;
    let nx = row.len();
    let columns = &mut slab.columns[r / slab.ny * nx..][..nx];
    let occupancy = &mut slab.runs.bits[r * masks.len()..][..masks.len()];
    let mut n = 0;
    for (w, (&word, occupied)) in masks.iter().zip(occupancy.iter_mut()).enumerate() {
        // The word's voxels kept, in a register: one store a word.
        let (mut bits, mut kept) = (word, 0u64);
        while bits != 0 {
            let bit = bits.trailing_zeros();
            let x = w * 64 + bit as usize;
            bits &= bits - 1;
            let grey = row[x];
            let mut base = c.base[grey as usize];
            if base == 0 {
                continue;
            }
            let g = if gradients { gradient(x) } else { [0; 3] };
            if c.gradient.is_some() {
                base = base_alpha(c, grey, gradients.then_some(g));
                // A pre-integrated frame keeps every candidate: its weight
                // counts where its factor is 0.
                if base == 0 && c.pre_integration.is_none() {
                    continue;
                }
            }
            line[n] = RunVoxel {
                a: x as u16,
                base,
                normal: normal(x, g),
                grey,
            };
            n += 1;
            kept |= 1 << bit;
            columns[x] += 1;
        }
        *occupied = kept;
    }
    slab.runs.voxels.extend_from_slice(&line[..n]);
}

/// A scanline with fewer candidates than one voxel in this many is sparse:
/// the central difference takes its gradients one candidate at a time.
pub(crate) const SPARSE_CANDIDATES: usize = 4;

/// A processing element's scratch for one scanline: its words of
/// candidate voxels, the candidates' gradients and their table indices
/// (written a chunk of lanes at a time, so a chunk's worth longer than the
/// scanline), and its voxels with any opacity before they are appended;
/// the base opacities in the keep kernel's lanes.
pub(crate) struct RowScratch {
    /// The plan's CPU level, for the candidates' masks.
    pub(crate) level: CpuLevel,
    pub(crate) masks: Vec<u64>,
    pub(crate) gradients: Vec<[i32; 3]>,
    pub(crate) indices: Vec<u16>,
    pub(crate) line: Vec<RunVoxel>,
    /// [`keep_indexed_candidates`]' voxels, packed.
    pub(crate) packed: Vec<u64>,
    pub(crate) base: crate::simd::BaseOpacities,
    /// The scanline's clusters of candidates ([`for_each_cluster`]), found
    /// where the gradients are taken by them (`clustered`; the 5×5×5 sums
    /// on AVX-512 take the candidates' chunks instead).
    pub(crate) clusters: Vec<std::ops::Range<usize>>,
    pub(crate) clustered: bool,
    /// The frame's: what a candidate's gradient is read for, and the
    /// format of the index a voxel stores.
    pub(crate) reads: Reads,
    pub(crate) format: Option<IndexFormat>,
}

impl RowScratch {
    pub(crate) fn new(plan: &FramePlan, c: &CompositePlan, normals: &Normals) -> Self {
        // The 5×5×5 spans write whole chunks only where a chunk's room is
        // left past the scanline (else a part a chunk, slower).
        const { assert!(crate::wide_window::LANES <= SPAN_LANES) };
        let nx = plan.dims[0];
        RowScratch {
            level: plan.cpu,
            reads: Reads::of(plan, c, normals),
            format: normals.format(),
            masks: vec![0; mask_words(nx)],
            gradients: vec![[0; 3]; nx + SPAN_LANES],
            indices: vec![0; nx + SPAN_LANES],
            line: vec![RunVoxel::default(); nx],
            packed: vec![0; nx],
            base: crate::simd::BaseOpacities::new(&c.base),
            clusters: Vec::with_capacity(nx / 2 + 1),
            clustered: true,
        }
    }

    /// Whether the last marked scanline has fewer candidates than one
    /// voxel in [`SPARSE_CANDIDATES`] (of its words' 64 voxels each).
    pub(crate) fn sparse(&self) -> bool {
        let n: u32 = self.masks.iter().map(|w| w.count_ones()).sum();
        (n as usize) * SPARSE_CANDIDATES < self.masks.len() * 64
    }

    /// Mark the scanline's voxels at least the least translucent grey (the
    /// only ones that can have opacity); whether there are any.
    #[inline(always)]
    pub(crate) fn candidates(&mut self, c: &CompositePlan, row: &[u8]) -> bool {
        let Some(least) = c.least_translucent else {
            return false;
        };
        opaque_mask(self.level, row, least, &mut self.masks);
        self.masks.iter().any(|&w| w != 0)
    }
}
