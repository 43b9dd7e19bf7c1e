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

use crate::buffer_pool::BufferPool;
use crate::frame::{Frame, StageTimings};
use crate::frame_plan::ShadingStage;
use crate::frame_plan::{Blend, BlendStage, FramePlan};
use crate::gradient_calculator::{GradientEstimator, CENTRAL, CUBIC, SIDES, SPAN_LANES};
use crate::image_resampling::CoveredImage;
use crate::plane_buffer::stream_slab_cut;
use crate::processing_elements::{self, slab_ranges};
use crate::shading_table::{IndexFormat, ShadingTable};
use crate::simd::{mask_words, opaque_mask, CpuLevel};
use crate::transfer_function::Ramp;
use crate::volume::Volume;
use crate::wide_window::stream_slab_filtered;
use std::time::Instant;

/// The shear-warp geometry of one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShearWarp {
    /// The principal axis p (planes along it) and the in-plane axes a, b.
    pub principal: usize,
    pub a: usize,
    pub b: usize,
    /// Plane 0 is nearest the viewer (else the last plane is).
    pub forward: bool,
    /// In-plane voxels per plane along the ray: (d_a / d_p, d_b / d_p).
    pub shear: [f64; 2],
    /// Offset of plane 0 on the intermediate image.
    pub offset: [f64; 2],
    /// Intermediate image width (along a) and height (along b).
    pub size: [usize; 2],
    /// Final pixel position → intermediate (u, v): u = m[0]·(X, Y, 1), v = m[1]·(X, Y, 1).
    pub to_intermediate: [[f64; 3]; 2],
    /// Distance between successive samples along a ray, mm.
    pub sample_mm: f64,
}

impl ShearWarp {
    /// The factorisation for a rotation (view = R · physical), the
    /// streamed grid's dims and spacing, the final scale (pixels per mm),
    /// the pivot (voxel indices) and where it lands (final pixels).
    pub fn new(
        rotation: &[[f64; 3]; 3],
        dims: [usize; 3],
        spacing: [f64; 3],
        scale: f64,
        pivot: [f64; 3],
        image_centre: [f64; 2],
    ) -> Self {
        // The ray's direction in voxel index units (away from the viewer).
        let d = [0, 1, 2].map(|c| rotation[2][c] / spacing[c]);
        let principal = (0..3)
            .max_by(|&x, &y| d[x].abs().total_cmp(&d[y].abs()))
            .unwrap_or(2);
        let (a, b) = match principal {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let p = principal;
        let shear = [d[a] / d[p], d[b] / d[p]];
        let last = dims[p] as f64 - 1.0;
        // u = a − shear_a·k + offset_a stays ≥ 0 for every plane.
        let offset = [0, 1].map(|i| (shear[i] * last).max(0.0));
        let size = [
            (dims[a] as f64 + (shear[0] * last).abs()).ceil() as usize + 1,
            (dims[b] as f64 + (shear[1] * last).abs()).ceil() as usize + 1,
        ];
        // Image position of intermediate (u, v): plane 0's voxel (u − off_a, v − off_b).
        let row = |r: usize| {
            let ku = scale * rotation[r][a] * spacing[a];
            let kv = scale * rotation[r][b] * spacing[b];
            let constant = image_centre[r]
                - ku * (offset[0] + pivot[a])
                - kv * (offset[1] + pivot[b])
                - scale * rotation[r][p] * spacing[p] * pivot[p];
            (ku, kv, constant)
        };
        let (xu, xv, xc) = row(0);
        let (yu, yv, yc) = row(1);
        let det = xu * yv - xv * yu;
        let to_intermediate = [
            [yv / det, -xv / det, (xv * yc - yv * xc) / det],
            [-yu / det, xu / det, (yu * xc - xu * yc) / det],
        ];
        ShearWarp {
            principal,
            a,
            b,
            forward: d[p] > 0.0,
            shear,
            offset,
            size,
            to_intermediate,
            sample_mm: 1.0 / d[p].abs(),
        }
    }

    /// The planes front to back.
    pub fn planes(&self, n: usize) -> impl Iterator<Item = usize> {
        let forward = self.forward;
        (0..n).map(move |i| if forward { i } else { n - 1 - i })
    }

    /// Plane k's offset on the intermediate image: (whole pixels, fraction).
    pub fn plane_offset(&self, k: usize) -> [(isize, f32); 2] {
        [0, 1].map(|i| {
            let o = self.offset[i] - self.shear[i] * k as f64;
            let whole = o.floor();
            (whole as isize, (o - whole) as f32)
        })
    }
}

/// A composited frame's stage, decided once.
#[derive(Clone, Debug, PartialEq)]
pub struct CompositePlan {
    pub shear_warp: ShearWarp,
    /// Opacity by grey value, of a 1 mm layer.
    pub opacity: [f32; 256],
    /// The least grey value with any opacity (none: every voxel is
    /// transparent): every voxel with opacity is at least this grey, so the
    /// classification searches a scanline for them 64 voxels at a time.
    pub least_translucent: Option<u8>,
    /// Each grey value's opacity before the view in 4096ths (its base
    /// opacity without a gradient factor; 0: transparent, whatever the
    /// gradient, as the factor is at most 1).
    pub base: [u16; 256],
    /// Δ in mm: the exponent of the sample-distance correction.
    pub correction: f32,
    pub colour: [[u8; 3]; 256],
    pub grey: bool,
    pub gradient: Option<Ramp>,
    /// Per axis, the estimator's gain on a unit ramp times the spacing:
    /// the integer gradient over it is grey levels per mm.
    pub gradient_scale: [f64; 3],
    pub termination: f32,
    pub background: [u8; 3],
}

/// A maximum or minimum intensity projection's stage.
#[derive(Clone, Debug, PartialEq)]
pub struct ProjectionPlan {
    pub shear_warp: ShearWarp,
    pub colour: [[u8; 3]; 256],
    pub grey: bool,
    /// MIP's depth cue (0: none): sample values scaled by 1 − cue · t.
    pub depth_cue: f32,
}

/// The blend stage for a frame's settings; `geometry` makes the frame's
/// shear-warp factorisation (only a translucent or projection blend asks).
pub(crate) fn plan_blend(
    blend: &Blend,
    geometry: impl Fn() -> ShearWarp,
    spacing: [f64; 3],
    estimator: GradientEstimator,
    depth_cue: f32,
) -> BlendStage {
    let projection =
        |colour: &crate::transfer_function::ColourMap, depth_cue: f32| ProjectionPlan {
            shear_warp: geometry(),
            colour: colour.table(),
            grey: colour.is_grey(),
            depth_cue,
        };
    match blend {
        Blend::Surface => BlendStage::Surface,
        Blend::Maximum(c) => BlendStage::Maximum(Box::new(projection(c, depth_cue))),
        Blend::Minimum(c) => BlendStage::Minimum(Box::new(projection(c, 0.0))),
        Blend::Composite(c) => {
            let shear_warp = geometry();
            let opacity = c.transfer.opacity_table();
            let gain = 2.0 * estimator.max_magnitude() as f64 / 255.0;
            BlendStage::Composite(Box::new(CompositePlan {
                shear_warp,
                opacity,
                least_translucent: (0..=255u8).find(|&g| opacity[g as usize] > 0.0),
                base: std::array::from_fn(|g| {
                    round_base(opacity[g].clamp(0.0, 1.0) * CORRECTION_STEPS as f32)
                }),
                correction: shear_warp.sample_mm as f32,
                colour: c.transfer.colour.table(),
                grey: c.transfer.colour.is_grey(),
                gradient: c.transfer.gradient,
                gradient_scale: spacing.map(|s| gain * s),
                termination: c.termination,
                background: c.background,
            }))
        }
    }
}

/// Run a translucent or projection frame on `volume` (the streamed grid).
pub(crate) fn run(plan: &FramePlan, volume: &Volume) -> Frame {
    let mut timings = StageTimings::default();
    let (image, colour) = match &plan.blend {
        BlendStage::Surface => unreachable!("surface frames run the visibility pipeline"),
        BlendStage::Composite(c) => {
            let started = Instant::now();
            let normals = Normals::of(plan);
            // The frame's own axis only: along x or y each slab's voxels
            // regrouped into its plane order as the slab finishes, and the
            // rows read where the slabs left them.
            let principal = c.shear_warp.principal;
            let order = RowOrder::of(principal);
            let classified = classify_planes(plan, c, volume, &normals, 0..plan.dims[2], order);
            let runs = classified.into_runs(principal, plan.threads);
            timings.preparation_ms = ms(started);
            return finish_composite(plan, &runs, &normals, timings);
        }
        BlendStage::Maximum(p) | BlendStage::Minimum(p) => {
            let maximum = matches!(plan.blend, BlendStage::Maximum(_));
            let started = Instant::now();
            let intermediate = project(plan, p, volume, maximum, 0..plan.dims[2]);
            timings.visibility_ms = ms(started);
            let started = Instant::now();
            let out = warp_projection(plan, p, &intermediate);
            timings.resampling_ms = ms(started);
            out
        }
    };
    Frame {
        image,
        colour,
        plan: plan.clone(),
        timings,
    }
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// Strides of stored axes a, b, p.
fn strides(plan: &FramePlan, sw: &ShearWarp) -> [usize; 3] {
    let [nx, ny, _] = plan.dims;
    let stride = [1, nx, nx * ny];
    [stride[sw.a], stride[sw.b], stride[sw.principal]]
}

/// A frame's classification, compacted as the stream produces it: each
/// classified z plane's scanlines, only their voxels with any opacity
/// (opacity before the view, in 4096ths, a 1 mm layer's, gradient factor
/// in; the shade's index into the frame's [`FrameShades`]; the grey
/// value), with their occupancy bits — or, in [`RowOrder::Planes`], each
/// slab's rows regrouped into the plane order of x or y. Each processing
/// element's slab is one part, in plane order. The scanlines are the
/// slice rows of principal axis z already, so a frame along z takes them
/// as they are; along x or y the slabs' regrouped rows are read in place
/// (static mode's rows of y are copied from scanlines, [`Runs::of`]).
/// Nothing dense is allocated: a frame touches memory in proportion to its
/// translucent voxels, not to the volume.
pub(crate) struct Classified {
    /// The volume's or slab's dims (all z planes of the grid).
    dims: [usize; 3],
    /// The z planes held (all of them, or a processing element's slab):
    /// the runs have rows for these, empty where a plane was not classified.
    held: std::ops::Range<usize>,
    /// Runs along z, a segment per slab of classified planes.
    parts: Vec<Segment>,
    /// How each plane's voxels lie in the parts.
    order: RowOrder,
}

/// The order of each slab's voxels in its part: by scanline (rows of z),
/// or regrouped as the slab finishes into the plane order of principal
/// axis x (0: its columns, in order of y, a voxel's `a` its y) or y (1:
/// its scanlines), each slab's rows plane by plane along that axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RowOrder {
    Scanlines,
    Planes(usize),
}

impl RowOrder {
    /// The order a frame along `principal` classifies in: its own rows.
    pub(crate) fn of(principal: usize) -> RowOrder {
        match principal {
            2 => RowOrder::Scanlines,
            axis => RowOrder::Planes(axis),
        }
    }
}

impl Classified {
    /// Plane z's scanline starts and the voxels they index; none where z
    /// was not classified (in [`RowOrder::Scanlines`]; for tests).
    #[cfg(test)]
    fn plane(&self, z: usize) -> Option<ClassifiedPlane<'_>> {
        assert_eq!(
            self.order,
            RowOrder::Scanlines,
            "scanlines of regrouped slabs"
        );
        let ny = self.dims[1];
        let words = self.dims[0].div_ceil(64);
        let part = self.parts.iter().find(|p| p.planes.contains(&z))?;
        let r0 = (z - part.planes.start) * ny;
        Some((
            &part.starts[r0..r0 + ny + 1],
            &part.voxels[..],
            &part.bits[r0 * words..(r0 + ny) * words],
        ))
    }

    /// The runs of `principal`, nothing copied: along z the scanlines' own
    /// segments, along x or y the slabs as they regrouped themselves
    /// ([`RowOrder::Planes`]); along y from scanlines, the rows copied
    /// into plane order ([`Runs::of`]).
    pub(crate) fn into_runs(self, principal: usize, threads: usize) -> Runs {
        match self.order {
            RowOrder::Scanlines if principal == 2 => {
                Runs::assemble(2, self.dims, self.held, self.parts, Layout::Planes)
            }
            RowOrder::Scanlines => Runs::of(&self, principal, threads),
            RowOrder::Planes(axis) => {
                assert_eq!(
                    axis, principal,
                    "runs along {principal} from another axis's"
                );
                Runs::assemble(axis, self.dims, self.held, self.parts, Layout::Slabs)
            }
        }
    }
}

/// A classified z plane: its scanlines' starts, the voxels they index and
/// the scanlines' occupancy words.
#[cfg(test)]
type ClassifiedPlane<'a> = (&'a [usize], &'a [RunVoxel], &'a [u64]);

/// The voxels of scanline y of a plane from [`Classified::plane`].
#[cfg(test)]
fn scanline<'a>(plane: Option<ClassifiedPlane<'a>>, y: usize) -> &'a [RunVoxel] {
    match plane {
        Some((starts, voxels, _)) => &voxels[starts[y]..starts[y + 1]],
        None => &[],
    }
}

/// A classified voxel with any opacity in its row's run: where it lies
/// along the row, its base opacity, shade index and grey value (for the
/// colour) — eight bytes, read in row order by the compositing pass.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub(crate) struct RunVoxel {
    pub a: u16,
    pub base: u16,
    pub normal: u16,
    pub grey: u8,
}

impl RunVoxel {
    /// The voxel [`crate::simd::pack_voxel`] packed.
    #[inline(always)]
    fn unpack(p: u64) -> RunVoxel {
        RunVoxel {
            a: p as u16,
            base: (p >> 16) as u16,
            normal: (p >> 32) as u16,
            grey: (p >> 48) as u8,
        }
    }
}

/// A classification's voxels with any opacity, compacted into the slice
/// rows of one principal axis, in the order the compositing pass visits
/// them — plane by plane along the axis, row by row — as VolPack keeps a
/// run-length copy of its classified volume per axis: each slice row is
/// resampled from its run read in order, and the frame's reads stream
/// through memory instead of striding across the dense classification.
/// Beside each row, a bit per voxel along it (the row's occupancy), so the
/// pass skips transparent pixels 64 at a time. The rows are held in
/// segments, one per processing element that built them (a range of
/// planes each), so no element waits for another's memory.
#[derive(Clone, Debug)]
pub(crate) struct Runs {
    principal: usize,
    /// How the segments divide the rows.
    layout: Layout,
    /// The held z planes (a processing element's slab, or all).
    held: std::ops::Range<usize>,
    /// Rows per plane along the principal axis: dims[b] for z, else the
    /// held planes (b is z).
    per_plane: usize,
    /// 64-bit words of occupancy a row.
    words: usize,
    segments: Vec<Segment>,
    /// In [`Layout::Planes`], per plane along the principal axis, its
    /// segment; in [`Layout::Slabs`], per held z plane (`NO_SEGMENT`: none).
    segment_of: Vec<usize>,
    /// Per plane along the principal axis (one entry a plane), the box of
    /// its voxels: first and last slice rows (b) and first and last voxels along a; none if
    /// it has none.
    occupied: Vec<Option<PlaneBox>>,
}

const NO_SEGMENT: usize = usize::MAX;

/// How a [`Runs`]' segments divide its rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Layout {
    /// Each segment a range of planes along the principal axis, with all
    /// their rows, plane by plane (along z: each slab's scanlines; along y
    /// from scanlines: [`Runs::of`]'s).
    Planes,
    /// Each segment a slab of z planes, with every plane along x or y but
    /// only the slab's rows of each (b its z planes), plane by plane:
    /// plane k's row b is the segment's row k·(slab planes) + b − slab start.
    Slabs,
}

/// One plane's slice rows, as [`Runs::plane`] finds them once for all the
/// rows a frame takes from it.
#[derive(Clone, Copy)]
struct PlaneRows<'a> {
    /// The slice row the first row is (the first held z plane along x or y).
    first_b: usize,
    /// Rows of the plane.
    rows: usize,
    /// `words` words of occupancy a row.
    words: usize,
    rows_of: RowsOf<'a>,
}

/// Where a plane's rows lie: in [`Runs`]' plane order, or where the
/// classification left them (the source [`Runs::of`] copies).
#[derive(Clone, Copy)]
enum RowsOf<'a> {
    /// Row r is `voxels[starts[r]..starts[r + 1]]`, its bits `bits[r·words..]`.
    Packed {
        starts: &'a [usize],
        voxels: &'a [RunVoxel],
        bits: &'a [u64],
    },
    /// Row r is row `k·(slab planes) + first_b + r − slab start` of its
    /// slab `segment_of[r]` ([`Layout::Slabs`]).
    Slabs {
        segments: &'a [Segment],
        segment_of: &'a [usize],
        k: usize,
    },
    /// Row r is row `(first_b + r − part start)·stride + k` of its z
    /// plane's part `segment_of[r]`.
    InPlace {
        segments: &'a [Segment],
        segment_of: &'a [usize],
        stride: usize,
        k: usize,
    },
}

impl<'a> PlaneRows<'a> {
    #[inline(always)]
    fn index(&self, b: usize) -> Option<usize> {
        let r = b.wrapping_sub(self.first_b);
        (r < self.rows).then_some(r)
    }

    /// Row r's voxels and occupancy words (r below `rows`).
    #[inline(always)]
    fn nth(&self, r: usize) -> (&'a [RunVoxel], &'a [u64]) {
        let w = self.words;
        match self.rows_of {
            RowsOf::Packed {
                starts,
                voxels,
                bits,
            } => (&voxels[starts[r]..starts[r + 1]], &bits[r * w..(r + 1) * w]),
            RowsOf::Slabs {
                segments,
                segment_of,
                k,
            } => match segments.get(segment_of[r]) {
                Some(s) => {
                    let i = k * s.planes.len() + self.first_b + r - s.planes.start;
                    (
                        &s.voxels[s.starts[i]..s.starts[i + 1]],
                        &s.bits[i * w..(i + 1) * w],
                    )
                }
                None => (&[], &[]),
            },
            RowsOf::InPlace {
                segments,
                segment_of,
                stride,
                k,
            } => match segments.get(segment_of[r]) {
                Some(s) => {
                    let i = (self.first_b + r - s.planes.start) * stride + k;
                    (
                        &s.voxels[s.starts[i]..s.starts[i + 1]],
                        &s.bits[i * w..(i + 1) * w],
                    )
                }
                None => (&[], &[]),
            },
        }
    }

    /// Slice row b's voxels and occupancy words (none if not held).
    #[inline(always)]
    fn slice_row(&self, b: usize) -> (&'a [RunVoxel], &'a [u64]) {
        match self.index(b) {
            Some(r) => self.nth(r),
            None => (&[], &[]),
        }
    }
}

/// 64 occupancy bits of a row's `words` from voxel `start` on (bit j:
/// voxel start + j), zero beyond the row's ends.
#[inline(always)]
fn bits_from(words: &[u64], start: isize) -> u64 {
    let word = |w: isize| -> u64 {
        if w < 0 || w as usize >= words.len() {
            0
        } else {
            words[w as usize]
        }
    };
    let (w, o) = (start.div_euclid(64), start.rem_euclid(64) as u32);
    if o == 0 {
        word(w)
    } else {
        (word(w) >> o) | (word(w + 1) << (64 - o))
    }
}

/// The runs one processing element built: of a range of planes along a
/// principal axis ([`Layout::Planes`]), or of a slab of z planes
/// ([`Layout::Slabs`]). Its buffers go back to the pools when it is
/// dropped, for the next frame's segments ([`crate::buffer_pool`]).
#[derive(Clone, Debug, Default)]
pub(crate) struct Segment {
    /// The planes along the principal axis, or the slab's z planes.
    planes: std::ops::Range<usize>,
    /// Row r (of plane `planes.start + r / per_plane`, its (r % per_plane)-th
    /// slice row; in a slab, of plane r / planes.len(), its slice row
    /// planes.start + r % planes.len()) is `voxels[starts[r]..starts[r + 1]]`.
    starts: Vec<usize>,
    voxels: Vec<RunVoxel>,
    /// `words` words of occupancy a row.
    bits: Vec<u64>,
    /// Each of its planes' box of voxels ([`Segment::plane_boxes`]).
    boxes: Vec<Option<PlaneBox>>,
}

impl Segment {
    /// The box of each plane of the segment's rows, `rows` rows a plane,
    /// its first row slice row `first_b`: computed by the processing
    /// element that built the segment, so no element waits on a serial pass.
    fn plane_boxes(&self, rows: usize, first_b: usize) -> Vec<Option<PlaneBox>> {
        let planes = (self.starts.len() - 1).checked_div(rows).unwrap_or(0);
        (0..planes)
            .map(|p| {
                let mut planebox: Option<PlaneBox> = None;
                for r in 0..rows {
                    let run =
                        &self.voxels[self.starts[p * rows + r]..self.starts[p * rows + r + 1]];
                    let (Some(first), Some(last)) = (run.first(), run.last()) else {
                        continue;
                    };
                    let (b, lo, hi) = (first_b + r, first.a as usize, last.a as usize);
                    planebox = Some(match planebox {
                        None => PlaneBox {
                            rows: (b, b),
                            along: (lo, hi),
                        },
                        Some(pb) => PlaneBox {
                            rows: (pb.rows.0, b),
                            along: (pb.along.0.min(lo), pb.along.1.max(hi)),
                        },
                    });
                }
                planebox
            })
            .collect()
    }
}

static RUN_VOXELS: BufferPool<RunVoxel> = BufferPool::new();
static OCCUPANCY: BufferPool<u64> = BufferPool::new();
static ROW_STARTS: BufferPool<usize> = BufferPool::new();

/// `n` zero words of occupancy, in a kept buffer.
fn occupancy_words(n: usize) -> Vec<u64> {
    let mut bits = OCCUPANCY.take(n);
    bits.resize(n, 0);
    bits
}

impl Drop for Segment {
    fn drop(&mut self) {
        RUN_VOXELS.give(std::mem::take(&mut self.voxels));
        OCCUPANCY.give(std::mem::take(&mut self.bits));
        ROW_STARTS.give(std::mem::take(&mut self.starts));
    }
}

/// One processing element's slab of a classification: its scanlines' runs
/// (a segment of runs along z) and, per plane, how many of its voxels lie
/// in each column x — the lengths of the rows along x, counted as the
/// voxels are appended, so regrouping the slab into columns needs no
/// counting pass.
struct SlabClassification {
    runs: Segment,
    /// Plane z's column x: `columns[(z − planes.start)·nx + x]`.
    columns: Vec<u32>,
    /// Scanlines a plane (ny).
    ny: usize,
    /// In [`RowOrder::Planes`], the axis whose plane order the slab's rows
    /// take when it finishes.
    regroup: Option<usize>,
}

impl SlabClassification {
    /// Close the scanline just classified: the next one's voxels start here.
    fn end_scanline(&mut self) {
        self.runs.starts.push(self.runs.voxels.len());
    }

    /// The slab classified (of a grid of `dims`): in [`RowOrder::Planes`]
    /// its rows regrouped into that axis's plane order, by the processing
    /// element that classified them while they are in its cache; and each
    /// plane's box.
    fn finish(&mut self, [nx, ny, _]: [usize; 3]) {
        let slab = self.runs.planes.len();
        match self.regroup {
            None => self.runs.boxes = self.runs.plane_boxes(ny, 0),
            Some(axis) => {
                if axis == 0 {
                    self.regroup_columns(nx, ny, slab);
                } else {
                    self.regroup_rows_of_y(nx, ny, slab);
                }
                self.runs.boxes = self.runs.plane_boxes(slab, self.runs.planes.start);
            }
        }
    }

    /// Rows along x: row x·slab + z − slab start is column x of plane z,
    /// in order of y. Each plane is sorted by column in cache (a counting
    /// sort, the counts the classification kept, each column's occupancy
    /// words set as it goes), then each column copied whole to its row.
    /// Scattered straight to the rows, each voxel would land in another
    /// column's pages: on the 256³ phantom (38 MB of voxels) that made the
    /// 1-thread frame 1.8× slower.
    fn regroup_columns(&mut self, nx: usize, ny: usize, slab: usize) {
        let words = ny.div_ceil(64);
        let rows = nx * slab;
        let mut starts = ROW_STARTS.take(rows + 1);
        let mut at = 0;
        for x in 0..nx {
            for z in 0..slab {
                starts.push(at);
                at += self.columns[z * nx + x] as usize;
            }
        }
        starts.push(at);
        debug_assert_eq!(
            at,
            self.runs.voxels.len(),
            "the columns' counts are the slab's voxels"
        );
        // Every entry is copied to once below: what the buffer held is overwritten.
        let mut voxels = RUN_VOXELS.take_filled(at, RunVoxel::default());
        let mut bits = occupancy_words(rows * words);
        let source = &self.runs;
        let (mut sorted, mut column_bits) = (Vec::new(), vec![0u64; nx * words]);
        let mut cursor = vec![0usize; nx];
        for z in 0..slab {
            let counts = &self.columns[z * nx..(z + 1) * nx];
            let plane = source.starts[z * ny]..source.starts[(z + 1) * ny];
            // Grown to the largest plane, never cleared: the sort writes
            // every entry it copies out.
            if sorted.len() < plane.len() {
                sorted.resize(plane.len(), RunVoxel::default());
            }
            let mut local = 0;
            for (x, &n) in counts.iter().enumerate() {
                cursor[x] = local;
                local += n as usize;
            }
            column_bits.fill(0);
            for y in 0..ny {
                let r = z * ny + y;
                let (word, bit) = (y / 64, 1u64 << (y % 64));
                for v in &source.voxels[source.starts[r]..source.starts[r + 1]] {
                    let x = v.a as usize;
                    sorted[cursor[x]] = RunVoxel { a: y as u16, ..*v };
                    cursor[x] += 1;
                    column_bits[x * words + word] |= bit;
                }
            }
            let mut local = 0;
            for (x, &n) in counts.iter().enumerate() {
                let (n, i) = (n as usize, x * slab + z);
                voxels[starts[i]..starts[i] + n].copy_from_slice(&sorted[local..local + n]);
                bits[i * words..(i + 1) * words]
                    .copy_from_slice(&column_bits[x * words..(x + 1) * words]);
                local += n;
            }
        }
        self.replace_rows(starts, voxels, bits);
    }

    /// Rows along y: row y·slab + z − slab start is scanline y of plane z,
    /// copied whole with its occupancy words.
    fn regroup_rows_of_y(&mut self, nx: usize, ny: usize, slab: usize) {
        let words = nx.div_ceil(64);
        let rows = ny * slab;
        let source = &self.runs;
        let mut starts = ROW_STARTS.take(rows + 1);
        let mut at = 0;
        starts.push(at);
        for y in 0..ny {
            for z in 0..slab {
                let r = z * ny + y;
                at += source.starts[r + 1] - source.starts[r];
                starts.push(at);
            }
        }
        let mut voxels = RUN_VOXELS.take(at);
        let mut bits = OCCUPANCY.take(rows * words);
        for y in 0..ny {
            for z in 0..slab {
                let r = z * ny + y;
                voxels.extend_from_slice(&source.voxels[source.starts[r]..source.starts[r + 1]]);
                bits.extend_from_slice(&source.bits[r * words..(r + 1) * words]);
            }
        }
        self.replace_rows(starts, voxels, bits);
    }

    /// The slab's rows now `starts`, `voxels` and `bits`; the old ones
    /// back to their pools.
    fn replace_rows(&mut self, starts: Vec<usize>, voxels: Vec<RunVoxel>, bits: Vec<u64>) {
        ROW_STARTS.give(std::mem::replace(&mut self.runs.starts, starts));
        RUN_VOXELS.give(std::mem::replace(&mut self.runs.voxels, voxels));
        OCCUPANCY.give(std::mem::replace(&mut self.runs.bits, bits));
    }
}

/// The box of one plane's voxels with any opacity (inclusive bounds).
#[derive(Clone, Copy, Debug, PartialEq)]
struct PlaneBox {
    rows: (usize, usize),
    along: (usize, usize),
}

/// The in-plane axes (a, b) of a principal axis.
fn in_plane(principal: usize) -> (usize, usize) {
    match principal {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

impl Runs {
    /// Regroup `classified`'s scanlines into the slice rows of principal
    /// axis y, in plane order, on the processing elements (each a range of
    /// planes along it): row z of plane k is scanline k of z plane z,
    /// copied in turn. Each row is whole where the classification left it,
    /// so the copies append. (Static mode, whose one classification in
    /// scanlines serves y and z; a frame's own axis regroups its slabs as
    /// they finish, [`RowOrder::Planes`].)
    pub(crate) fn of(classified: &Classified, principal: usize, threads: usize) -> Runs {
        assert_eq!(principal, 1, "only the rows of y are copied from scanlines");
        assert_eq!(
            classified.order,
            RowOrder::Scanlines,
            "runs along y from regrouped slabs"
        );
        let dims = classified.dims;
        let held = classified.held.clone();
        let per_plane = held.len();
        let words = dims[in_plane(principal).0].div_ceil(64);
        let segment_of: Vec<usize> = held
            .clone()
            .map(|z| {
                let parts = &classified.parts;
                parts
                    .iter()
                    .position(|s| s.planes.contains(&z))
                    .unwrap_or(NO_SEGMENT)
            })
            .collect();
        let source = |k: usize| PlaneRows {
            first_b: held.start,
            rows: per_plane,
            words,
            rows_of: RowsOf::InPlace {
                segments: &classified.parts,
                segment_of: &segment_of,
                stride: dims[principal],
                k,
            },
        };
        let jobs = slab_ranges(dims[principal], threads);
        let segments = processing_elements::map(threads, &jobs, |ks| {
            let rows = ks.len() * per_plane;
            let planes: Vec<PlaneRows<'_>> = ks.clone().map(source).collect();
            // Plane by plane, row by row (no division a row).
            let mut starts = ROW_STARTS.take(rows + 1);
            let mut at = 0;
            starts.push(at);
            for p in &planes {
                for r in 0..per_plane {
                    at += p.nth(r).0.len();
                    starts.push(at);
                }
            }
            let mut voxels = RUN_VOXELS.take(at);
            let mut bits = OCCUPANCY.take(rows * words);
            for p in &planes {
                for r in 0..per_plane {
                    let (run, occupancy) = p.nth(r);
                    voxels.extend_from_slice(run);
                    match occupancy.len() {
                        0 => bits.resize(bits.len() + words, 0),
                        _ => bits.extend_from_slice(occupancy),
                    }
                }
            }
            let mut segment = Segment {
                planes: ks,
                starts,
                voxels,
                bits,
                boxes: Vec::new(),
            };
            segment.boxes = segment.plane_boxes(per_plane, held.start);
            segment
        });
        Runs::assemble(principal, dims, held, segments, Layout::Planes)
    }

    /// The runs of `principal` from its segments (of the grid of `dims`,
    /// holding z planes `held`, laid out as `layout`): each plane's
    /// segment, and its box from the segments' own.
    fn assemble(
        principal: usize,
        dims: [usize; 3],
        held: std::ops::Range<usize>,
        segments: Vec<Segment>,
        layout: Layout,
    ) -> Runs {
        let (a_axis, b_axis) = in_plane(principal);
        let per_plane = if principal == 2 {
            dims[b_axis]
        } else {
            held.len()
        };
        let planes = dims[principal];
        let (mut segment_of, mut occupied) = match layout {
            Layout::Planes => (vec![NO_SEGMENT; planes], vec![None; planes]),
            Layout::Slabs => (vec![NO_SEGMENT; held.len()], vec![None; planes]),
        };
        for (i, s) in segments.iter().enumerate() {
            match layout {
                Layout::Planes => {
                    segment_of[s.planes.clone()].fill(i);
                    occupied[s.planes.clone()].copy_from_slice(&s.boxes);
                }
                Layout::Slabs => {
                    segment_of[s.planes.start - held.start..s.planes.end - held.start].fill(i);
                    for (planebox, own) in occupied.iter_mut().zip(&s.boxes) {
                        *planebox = match (*planebox, *own) {
                            (Some(pb), Some(o)) => Some(PlaneBox {
                                rows: (pb.rows.0.min(o.rows.0), pb.rows.1.max(o.rows.1)),
                                along: (pb.along.0.min(o.along.0), pb.along.1.max(o.along.1)),
                            }),
                            (pb, o) => pb.or(o),
                        };
                    }
                }
            }
        }
        Runs {
            principal,
            layout,
            held,
            per_plane,
            words: dims[a_axis].div_ceil(64),
            segments,
            segment_of,
            occupied,
        }
    }

    /// `each(b, voxels)` for each slice row b of plane k (b below the
    /// plane's rows), straight from the segments' row starts.
    fn for_each_row_length(&self, k: usize, mut each: impl FnMut(usize, usize)) {
        let starts_of = |s: &Segment,
                         r0: usize,
                         n: usize,
                         first_b: usize,
                         each: &mut dyn FnMut(usize, usize)| {
            for (i, pair) in s.starts[r0..=r0 + n].windows(2).enumerate() {
                each(first_b + i, pair[1] - pair[0]);
            }
        };
        match self.layout {
            Layout::Slabs if k < self.occupied.len() => {
                for s in &self.segments {
                    let n = s.planes.len();
                    starts_of(s, k * n, n, s.planes.start, &mut each);
                }
            }
            Layout::Slabs => {}
            Layout::Planes => {
                let first_b = if self.principal == 2 {
                    0
                } else {
                    self.held.start
                };
                if let Some(s) = self.segment_of.get(k).and_then(|&i| self.segments.get(i)) {
                    let r0 = (k - s.planes.start) * self.per_plane;
                    starts_of(s, r0, self.per_plane, first_b, &mut each);
                }
            }
        }
    }

    /// Plane k's first and last slice rows with any voxel.
    #[inline(always)]
    fn occupied_rows(&self, k: usize) -> Option<(usize, usize)> {
        Some(self.occupied.get(k).copied().flatten()?.rows)
    }

    /// The intermediate pixels a frame's samples can reach, (u, v) from
    /// (inclusive) to (exclusive): each plane's box shifted by its offset,
    /// one pixel more each way for the bilinear taps. Outside it every
    /// accumulator stays zero.
    fn reach(&self, sw: &ShearWarp) -> ([usize; 2], [usize; 2]) {
        let (mut low, mut high) = ([usize::MAX; 2], [0usize; 2]);
        for (k, planebox) in self.occupied.iter().enumerate() {
            let Some(pb) = planebox else { continue };
            let [(ia, _), (ib, _)] = sw.plane_offset(k);
            // Voxel a lands on pixels a + ia and a + ia + 1; slice row b
            // feeds intermediate rows b + ib and b + ib + 1.
            let (ia, ib) = (ia.max(0) as usize, ib.max(0) as usize);
            low = [low[0].min(pb.along.0 + ia), low[1].min(pb.rows.0 + ib)];
            high = [
                high[0].max(pb.along.1 + ia + 2),
                high[1].max(pb.rows.1 + ib + 2),
            ];
        }
        let high = [high[0].min(sw.size[0]), high[1].min(sw.size[1])];
        (low, high)
    }

    /// Plane k's rows (none if plane k has no segment).
    #[inline(always)]
    fn plane(&self, k: usize) -> Option<PlaneRows<'_>> {
        let first_b = if self.principal == 2 {
            0
        } else {
            self.held.start
        };
        if self.layout == Layout::Slabs {
            return (k < self.occupied.len()).then_some(PlaneRows {
                first_b,
                rows: self.per_plane,
                words: self.words,
                rows_of: RowsOf::Slabs {
                    segments: &self.segments,
                    segment_of: &self.segment_of,
                    k,
                },
            });
        }
        let s = self.segments.get(*self.segment_of.get(k)?)?;
        let r0 = (k - s.planes.start) * self.per_plane;
        let rows_of = RowsOf::Packed {
            starts: &s.starts[r0..r0 + self.per_plane + 1],
            voxels: &s.voxels,
            bits: &s.bits[r0 * self.words..(r0 + self.per_plane) * self.words],
        };
        Some(PlaneRows {
            first_b,
            rows: self.per_plane,
            words: self.words,
            rows_of,
        })
    }

    /// Slice row b of plane k: its voxels with any opacity, in order along it.
    #[cfg(test)]
    pub(crate) fn row(&self, k: usize, b: usize) -> &[RunVoxel] {
        self.plane(k).map_or(&[], |p| p.slice_row(b).0)
    }

    /// 64 occupancy bits of slice row b of plane k from voxel `start` on
    /// (bit j: voxel start + j), zero beyond the row's ends.
    #[cfg(test)]
    fn bits_from(&self, k: usize, b: usize, start: isize) -> u64 {
        bits_from(self.plane(k).map_or(&[], |p| p.slice_row(b).1), start)
    }

    /// Voxels with any opacity.
    pub(crate) fn len(&self) -> usize {
        self.segments.iter().map(|s| s.voxels.len()).sum()
    }
}

/// Entries of the sample-distance correction table: base opacities are
/// corrected at 12 bits (1/4096; the image moves by far less than a grey
/// level).
const CORRECTION_STEPS: usize = 4096;

/// `table[i]` = the opacity of a sample Δ mm long whose 1 mm opacity is
/// i / 4096: `1 − (1 − α)^Δ`.
fn correction_table(correction: f32) -> Vec<f32> {
    (0..=CORRECTION_STEPS)
        .map(|i| {
            let alpha = i as f32 / CORRECTION_STEPS as f32;
            if correction == 1.0 || alpha >= 1.0 {
                alpha
            } else {
                1.0 - (1.0 - alpha).powf(correction)
            }
        })
        .collect()
}

/// A voxel's opacity before the view (in 4096ths): the grey value's, times
/// the gradient factor when the transfer function has one.
#[inline(always)]
fn base_alpha(c: &CompositePlan, grey: u8, gradient: Option<[i32; 3]>) -> u16 {
    let a0 = c.opacity[grey as usize];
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

/// `x.round() as u16` for x in 0..=4096 (NaN: 0), inline (see [`round_to_byte`]).
#[inline(always)]
fn round_base(x: f32) -> u16 {
    (x as f64 + 0.5) as u16
}

/// Whether the classification reads gradients (for the transfer function,
/// or for shading).
fn needs_gradient(plan: &FramePlan, c: &CompositePlan) -> bool {
    let m = plan.lighting.model();
    c.gradient.is_some() || m.diffuse > 0.0 || m.specular > 0.0
}

/// Most bits per gradient component a translucent frame's table takes:
/// 15-bit indices, the paper's table. A composited frame shades millions of
/// voxels, not one a pixel, so its table is built whole every frame (32768
/// entries, under a millisecond) rather than filled on demand; a 21-bit
/// table would cost 64 times that.
pub const TRANSLUCENT_TABLE_BITS: u32 = 5;

/// How a translucent frame's voxels get their shade, decided once a frame:
/// the index each voxel stores, and the shades it indexes.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Normals {
    /// A gradient index of this format (the shades: the frame's table, or
    /// the ambient shade in every entry when there is no diffuse or specular term).
    Table(IndexFormat),
    /// The shade itself, lit in double precision (streaming only).
    Double,
}

impl Normals {
    pub(crate) fn of(plan: &FramePlan) -> Self {
        match plan.shading {
            ShadingStage::Table(format) => {
                let bits = format.bits.min(TRANSLUCENT_TABLE_BITS);
                Normals::Table(
                    IndexFormat::new(bits, plan.estimator, format.index).unwrap_or(format),
                )
            }
            _ => Normals::Double,
        }
    }

    /// The table format a voxel's index is in; none when it stores its shade.
    fn format(&self) -> Option<IndexFormat> {
        match self {
            Normals::Table(format) => Some(*format),
            Normals::Double => None,
        }
    }

    /// The value a voxel with gradient `g` stores.
    #[inline(always)]
    fn index(&self, plan: &FramePlan, g: [i32; 3]) -> u16 {
        match self {
            Normals::Table(format) => format.index_of(g) as u16,
            Normals::Double => {
                plan.lighting
                    .shade_gradient(g.map(|v| v as f64), plan.spacing) as u16
            }
        }
    }
}

/// The frame's shades by stored index.
fn frame_shades(plan: &FramePlan, normals: &Normals) -> Vec<u8> {
    let m = plan.lighting.model();
    let flat = !(m.diffuse > 0.0 || m.specular > 0.0);
    match normals {
        Normals::Table(format) if flat => {
            vec![plan.lighting.shade_gradient([1.0, 0.0, 0.0], plan.spacing); format.entries()]
        }
        Normals::Table(format) => {
            ShadingTable::build(*format, &plan.lighting, plan.spacing, plan.threads)
                .shades()
                .to_vec()
        }
        Normals::Double => (0..=255).collect(),
    }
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
        normals,
        0..plan.dims[2],
        RowOrder::Scanlines,
    )
}

/// [`classify`] of planes `planes` of a volume or slab, its other held
/// planes left transparent: a processing element's own planes and the one
/// plane either side its samples blend with; each plane's voxels in `order`.
pub(crate) fn classify_planes(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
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
        match plan.estimator.id() {
            CENTRAL => classify_slab::<CENTRAL>(plan, c, volume, normals, planes, &mut slab),
            CUBIC => classify_slab::<CUBIC>(plan, c, volume, normals, planes, &mut slab),
            SIDES => classify_slab::<SIDES>(plan, c, volume, normals, planes, &mut slab),
            _ => classify_wide_slab(plan, c, volume, normals, planes, &mut slab),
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
const WEIGHT_SAMPLING: usize = 8;

/// A plane's fixed weight in [`plane_weights`], in chunks of 16 voxels
/// holding candidates: one for this many of its chunks. On the CT head a
/// plane took 10.7 µs and 0.059 µs more for each chunk with a candidate
/// (a least-squares fit over its 108 planes on one thread; that fit's
/// error, 4.0 µs a plane, was half the one by the candidates' clusters'
/// voxels), so a plane's streaming and marking weigh as much as 181 of
/// its 4096 chunks.
const PLANE_CHUNKS_A_FIXED_CHUNK: usize = 22;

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
fn plane_weights(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    planes: std::ops::Range<usize>,
) -> Option<Vec<u64>> {
    let least = c
        .least_translucent
        .filter(|_| plan.threads > 1 && planes.len() > 1)?;
    let [nx, ny, _] = plan.dims;
    let level = CpuLevel::current();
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
static SLAB_SPEEDS: processing_elements::ElementSpeeds = processing_elements::ElementSpeeds::new();

/// One processing element's slab of the classification pass, through the
/// plane buffer and cubic window (`E`: central, cubic or weighted sides).
/// The side operators' gradients are taken for a scanline's clusters in
/// vector lanes; the central difference's, six bytes a voxel, so too on a
/// scanline dense with candidates, but one candidate at a time on a sparse
/// one ([`RowScratch::sparse`]: there a cluster's gaps and a chunk's
/// unused lanes cost more than the lanes save — in lanes throughout, the
/// CT head's preparation took 11–18% longer, paired runs; one at a time
/// throughout, the noisy phantom's took longer than Farid's 5×5×5).
fn classify_slab<const E: u8>(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    normals: &Normals,
    planes: std::ops::Range<usize>,
    slab: &mut SlabClassification,
) {
    let mut scratch = RowScratch::new(plan, c, normals);
    let level = CpuLevel::current();
    let format = normals.format();
    stream_slab_cut(volume, planes, plan.cut(), |_, window| {
        for y in 0..plan.dims[1] {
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
            slab.end_scanline();
        }
    });
}

/// [`classify_slab`] through the wide plane buffer and the 5×5×5 window;
/// the gradients from the planes filtered as they arrive (the separable
/// sums, computed once a plane), or none when the frame needs none.
fn classify_wide_slab(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    normals: &Normals,
    planes: std::ops::Range<usize>,
    slab: &mut SlabClassification,
) {
    if Reads::of(plan, c, normals) == Reads::Nothing {
        // No gradient read: the cubic window's stream gives the same bytes.
        return classify_slab::<CENTRAL>(plan, c, volume, normals, planes, slab);
    }
    let mut scratch = RowScratch::new(plan, c, normals);
    let level = CpuLevel::current();
    scratch.clustered = !crate::simd::separable_chunks_run(level);
    let format = normals.format();
    stream_slab_filtered(
        volume,
        planes,
        plan.cut(),
        plan.kernel,
        format,
        |_, window, filtered| {
            for y in 0..plan.dims[1] {
                let row = window.centre_row(y);
                if scratch.candidates(c, row) {
                    type Out<'a, T> = Option<&'a mut [T]>;
                    let spans = |masks: &[u64], xs: &[_], g: Out<[i32; 3]>, i: Out<u16>| {
                        filtered.marked(level, window, y, masks, xs, g, i)
                    };
                    classify_scanline(plan, c, normals, row, &mut scratch, slab, spans);
                }
                slab.end_scanline();
            }
        },
    );
}

/// What a frame's classification reads of each candidate's gradient,
/// decided once a slab.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Reads {
    /// Nothing: no shading, no gradient opacity, no table.
    Nothing,
    /// Its table index alone (the gradients stay in registers).
    Index,
    /// The gradient itself, for the transfer function's magnitude or the
    /// double-precision shade (and its index, with a table).
    Gradient,
}

impl Reads {
    fn of(plan: &FramePlan, c: &CompositePlan, normals: &Normals) -> Reads {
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
fn classify_scanline(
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
        let level = CpuLevel::current();
        keep_indexed_candidates(level, row, &indices, scratch, slab);
    }
    (scratch.gradients, scratch.indices) = (grads, indices);
}

/// [`classify_candidates`] where a voxel keeps a table index and its
/// opacity does not depend on its gradient: the candidates with a base
/// opacity kept by [`crate::simd::keep_candidates`] (sixteen at a time on
/// AVX-512), packed, and appended to the slab.
#[inline(always)]
fn keep_indexed_candidates(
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
const CLUSTER_GAP: usize = 16;

/// The clusters of a scanline's marked voxels (`masks`, a bit a voxel):
/// each run of them, runs less than [`CLUSTER_GAP`] apart joined, in order.
fn for_each_cluster(masks: &[u64], mut each: impl FnMut(std::ops::Range<usize>)) {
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
fn classify_candidates(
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
                if base == 0 {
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
const SPARSE_CANDIDATES: usize = 4;

/// A processing element's scratch for one scanline: its words of
/// candidate voxels, the candidates' gradients and their table indices
/// (written a chunk of lanes at a time, so a chunk's worth longer than the
/// scanline), and its voxels with any opacity before they are appended;
/// the base opacities in the keep kernel's lanes.
struct RowScratch {
    masks: Vec<u64>,
    gradients: Vec<[i32; 3]>,
    indices: Vec<u16>,
    line: Vec<RunVoxel>,
    /// [`keep_indexed_candidates`]' voxels, packed.
    packed: Vec<u64>,
    base: crate::simd::BaseOpacities,
    /// The scanline's clusters of candidates ([`for_each_cluster`]), found
    /// where the gradients are taken by them (`clustered`; the 5×5×5 sums
    /// on AVX-512 take the candidates' chunks instead).
    clusters: Vec<std::ops::Range<usize>>,
    clustered: bool,
    /// The frame's: what a candidate's gradient is read for, and the
    /// format of the index a voxel stores.
    reads: Reads,
    format: Option<IndexFormat>,
}

impl RowScratch {
    fn new(plan: &FramePlan, c: &CompositePlan, normals: &Normals) -> Self {
        // The 5×5×5 spans write whole chunks only where a chunk's room is
        // left past the scanline (else a part a chunk, slower).
        const { assert!(crate::wide_window::LANES <= SPAN_LANES) };
        let nx = plan.dims[0];
        RowScratch {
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
    fn sparse(&self) -> bool {
        let n: u32 = self.masks.iter().map(|w| w.count_ones()).sum();
        (n as usize) * SPARSE_CANDIDATES < self.masks.len() * 64
    }

    /// Mark the scanline's voxels at least the least translucent grey (the
    /// only ones that can have opacity); whether there are any.
    #[inline(always)]
    fn candidates(&mut self, c: &CompositePlan, row: &[u8]) -> bool {
        let Some(least) = c.least_translucent else {
            return false;
        };
        opaque_mask(CpuLevel::current(), row, least, &mut self.masks);
        self.masks.iter().any(|&w| w != 0)
    }
}

/// The view's tables: correction by base opacity, shade by stored index.
/// Both are indexed by a stored u16 (a base opacity, a shade index), so
/// they hold an entry for every u16 and the compositing pass reads them
/// with no bounds check; the entries past the correction's 4097 and the
/// format's shades are never stored in a voxel.
pub(crate) struct FrameShades {
    correction: Box<[f32; 1 << 16]>,
    shades: Box<[f32; 1 << 16]>,
}

impl FrameShades {
    fn of(plan: &FramePlan, c: &CompositePlan, normals: &Normals) -> FrameShades {
        let table = |values: &mut dyn Iterator<Item = f32>| -> Box<[f32; 1 << 16]> {
            let mut t: Box<[f32; 1 << 16]> = vec![0f32; 1 << 16]
                .into_boxed_slice()
                .try_into()
                .expect("65536 entries");
            for (entry, v) in t.iter_mut().zip(values) {
                *entry = v;
            }
            t
        };
        FrameShades {
            correction: table(&mut correction_table(c.correction).into_iter()),
            shades: table(
                &mut frame_shades(plan, normals)
                    .into_iter()
                    .map(|s| s as f32 / 255.0),
            ),
        }
    }
}

/// The stages after classification: composite, warp, the frame (`runs`
/// those of the frame's principal axis).
pub(crate) fn finish_composite(
    plan: &FramePlan,
    runs: &Runs,
    normals: &Normals,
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
    fn passes<const C: usize>(
        plan: &FramePlan,
        c: &CompositePlan,
        runs: &Runs,
        tables: &FrameShades,
        timings: &mut StageTimings,
    ) -> (CoveredImage, Option<Vec<[u8; 3]>>) {
        let started = Instant::now();
        let mut intermediate = vec![[0f32; C]; c.shear_warp.size[0] * c.shear_warp.size[1]];
        composite(plan, c, runs, tables, &mut intermediate, 0, 0..plan.dims[2]);
        timings.visibility_ms = ms(started);
        let started = Instant::now();
        let out = warp_composite(plan, c, &intermediate, runs.reach(&c.shear_warp));
        timings.resampling_ms = ms(started);
        out
    }
    let (image, colour) = if c.grey {
        passes::<2>(plan, c, runs, &tables, &mut timings)
    } else {
        passes::<4>(plan, c, runs, &tables, &mut timings)
    };
    Frame {
        image,
        colour,
        plan: plan.clone(),
        timings,
    }
}

/// One intermediate pixel: premultiplied colour (grey in [0]) and opacity.
pub type Accumulator = [f32; 4];

/// A processing element's part of a composite frame before its turn
/// along the rays: its planes classified (its own and one either side, the
/// samples' other taps), their occupancy, the view's tables.
pub struct ElementClassification {
    runs: Runs,
    tables: FrameShades,
}

/// Classify an element's planes for a composite frame (`own`, of a volume
/// or slab holding them with the estimator's ghosts and one more).
pub(crate) fn classify_element(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    own: std::ops::Range<usize>,
) -> ElementClassification {
    let normals = Normals::of(plan);
    let nz = plan.dims[2];
    let planes = own.start.saturating_sub(1)..(own.end + 1).min(nz);
    let principal = c.shear_warp.principal;
    let order = RowOrder::of(principal);
    let classified = classify_planes(plan, c, volume, &normals, planes, order);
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
    warp_composite(plan, c, intermediate, ([0, 0], c.shear_warp.size))
}

/// The compositing pass: bands of intermediate rows, every plane front to
/// back for each, over the accumulators `image` holds (rows from
/// `first_row`; zero for a whole frame) — of the samples a processing element owning the stored planes
/// `own` (along z) takes, as `project` takes them. The elements compositing
/// in turn along the rays, each over the accumulators the one before it
/// left, give the whole frame's accumulators (`sort_last`).
fn composite<const C: usize>(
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
static BAND_SPEEDS: processing_elements::ElementSpeeds = processing_elements::ElementSpeeds::new();

/// The work each intermediate row of `rows` from `first_row` takes: the
/// voxels with opacity of the slice rows it samples, over the planes
/// (each slice row feeds the two intermediate rows it lies between), and
/// one for each plane's visit — so the processing elements' bands of rows
/// balance the work, not the row count.
fn row_weights(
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
fn composite_band<'r, const C: usize>(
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
    let level = CpuLevel::current();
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
struct Resampled<'r, const C: usize> {
    /// The slice row b it holds (`isize::MIN`: none yet this plane).
    row: isize,
    written: std::ops::Range<usize>,
    /// When the row was written voxel by voxel: its run and offset ia,
    /// whose two pixels per voxel are all it wrote within `written`.
    sparse: Option<(&'r [RunVoxel], usize)>,
    values: Vec<[f32; C]>,
}

impl<'r, const C: usize> Resampled<'r, C> {
    fn new(width: usize) -> Self {
        Resampled {
            row: isize::MIN,
            written: 0..0,
            sparse: None,
            values: vec![[0.0; C]; width],
        }
    }

    /// Whether a run is resampled voxel by voxel: fewer than one voxel in
    /// [`SPARSE_SPAN`] along its span.
    fn by_voxel(run: &[RunVoxel]) -> bool {
        match (run.first(), run.last()) {
            (Some(first), Some(last)) => run.len() * SPARSE_SPAN < (last.a - first.a) as usize + 2,
            _ => false,
        }
    }

    /// The row resampled from `run`, whose voxel a lands on pixels a + ia
    /// (weight 1 − fa) and a + ia + 1 (fa): pixel u takes fa of voxel
    /// u − ia − 1, then 1 − fa of voxel u − ia. `by_voxel` or along the
    /// span through `dense` (`width + 1` samples), the same sums either way.
    fn write(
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
fn blend_samples<const C: usize>(values: &mut [[f32; C]], dense: &[[f32; C]], w0: f32, w1: f32) {
    for (value, pair) in values.iter_mut().zip(dense.windows(2)) {
        *value = std::array::from_fn(|ch| w1 * pair[0][ch] + w0 * pair[1][ch]);
    }
}

/// Voxels along a slice row's span fewer than one in this many: the row is
/// resampled voxel by voxel ([`Resampled::write`]), not along its whole span.
const SPARSE_SPAN: usize = 4;

/// A resampled row's pixels zeroed where its last writing left values
/// (`old`, or only its voxels' pixels when it was written voxel by voxel),
/// except those in `keep`, which the next writing overwrites.
#[inline(always)]
fn clear<const C: usize>(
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
const DENSE_PIXELS: u32 = 16;

/// The two resampled rows a row of samples blends (none: a row not taken).
type SampleRows<'a, const C: usize> = (Option<&'a [[f32; C]]>, Option<&'a [[f32; C]]>);

/// Samples blended from two resampled rows' taps (`fb` of the upper, `gb`
/// of the lower; a row not taken adds nothing) composited under the
/// accumulators `accs`, as the over loop composites each pixel — in one
/// pass that vectorises. The bits of the pixels whose opacity reached
/// `termination`.
#[inline(always)]
fn over_span<const C: usize>(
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
    maximum: bool,
    own: std::ops::Range<usize>,
) -> Vec<(f32, bool)> {
    let sw = &p.shear_warp;
    let [width, height] = sw.size;
    // No sample yet: below (above) every sample, which is finite, so the
    // passes keep the largest (smallest) by `max` (`min`) alone.
    let start = if maximum {
        f32::NEG_INFINITY
    } else {
        f32::INFINITY
    };
    let mut image = vec![start; width * height];
    let (np, na, nb) = (plan.dims[sw.principal], plan.dims[sw.a], plan.dims[sw.b]);
    let [sa, sb, sp] = strides(plan, sw);
    // A slab's voxels start at its first held plane.
    let (voxels, held) = (volume.voxels(), volume.held_offset());
    let far = (np.max(2) - 1) as f32;
    let nz = plan.dims[2] as isize;
    let owns = |z1: isize| own.contains(&(z1.clamp(0, nz - 1) as usize));
    let level = CpuLevel::current();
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
    processing_elements::for_each_band(plan.threads, &mut image, width, |first_row, band| {
        let rows = band.len() / width;
        // The pixels of intermediate row `r` of the band that plane `pp`'s
        // slice rows b0 and b1 = b0 + 1 (`source`: their voxels along a,
        // none outside the plane) can sample.
        let mut take = |pp: &ProjectedPlane, r: usize, source: [Option<&[u8]>; 2]| {
            let row = &mut band[r * width..(r + 1) * width];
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
            crate::simd::vectorised(
                level,
                #[inline(always)]
                || project_row(row, u0 as isize - pp.ia, pp, source, na, maximum),
            );
        };
        if sw.principal == 0 {
            // Along x a slice row (x, ·, z) runs across the stream with a
            // stride of a scanline. A projection takes its planes in any
            // order (the largest or smallest sample is the same whichever
            // comes first), so this takes the z planes in turn — each is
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
    image.into_iter().map(|v| (v, v != start)).collect()
}

/// One plane of a projection: the plane along the principal axis, its
/// whole offsets on the intermediate image, its bilinear weights (taps a0
/// b0, a1 b0, a0 b1, a1 b1) and its depth cue.
struct ProjectedPlane {
    k: usize,
    ia: isize,
    ib: isize,
    weights: [f32; 4],
    cue: f32,
}

/// One intermediate row's pixels from a plane's two slice rows (`source`,
/// b0 and b1: the voxels along a, none outside the plane): pixel i of
/// `row` has taps a1 = `a_first` + i and a0 = a1 − 1, each tap's weight
/// summed only where it lies inside. Where all four taps are inside, the
/// sums need no test (a tap of weight 0 adds 0 to a non-negative sum: the
/// same bytes as skipping it). A pixel with no sample yet holds −∞ (MIP)
/// or +∞ (MinIP); every sample is finite.
#[inline(always)]
fn project_row(
    row: &mut [f32],
    a_first: isize,
    pp: &ProjectedPlane,
    source: [Option<&[u8]>; 2],
    na: usize,
    maximum: bool,
) {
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
        *out = if maximum {
            out.max(value)
        } else {
            out.min(value)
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
        put(out, sum, weight);
    }
}

/// `x.floor()` for |x| < 2⁶³, inline: the baseline x86-64 target has no
/// rounding instruction, and `floor` there is a call into libm.
#[inline(always)]
fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// `(v · 255).round().clamp(0, 255) as u8`, inline (see [`floor`]).
#[inline(always)]
fn to_byte(v: f32) -> u8 {
    round_to_byte(v * 255.0)
}

/// `y.round().clamp(0, 255) as u8`, inline (see [`floor`]): for
/// 0 < y < 255 the sum y + 0.5 is exact in f64, so its truncation is y
/// rounded half away from zero.
#[inline(always)]
fn round_to_byte(y: f32) -> u8 {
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
fn taps(sw: &ShearWarp, x: usize, y: usize) -> [(isize, isize, f32); 4] {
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
fn warp_composite<const C: usize>(
    plan: &FramePlan,
    c: &CompositePlan,
    intermediate: &[[f32; C]],
    reach: ([usize; 2], [usize; 2]),
) -> (CoveredImage, Option<Vec<[u8; 3]>>) {
    assert!(
        c.grey || C == 4,
        "a colour frame's accumulators hold colour"
    );
    let sw = &c.shear_warp;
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
        let level = CpuLevel::current();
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
fn warp_row<const C: usize>(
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
fn warp_taps<const C: usize>(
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
fn tapped_span(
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
    let sw = &p.shear_warp;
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
fn finish_colour(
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

#[cfg(test)]
mod tests;
