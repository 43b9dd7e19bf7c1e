//! Sort-last: the paper's processing elements in processes of their own.
//!
//! The paper gives each processing element a slab of planes and merges the
//! elements' images in the control unit. Within one process the elements
//! are threads (`processing_elements`) that share the volume; here each is
//! a process (an MPI rank, in `volshade-mpi`) that holds only its slab, as
//! a [`Volume::slab`] with the ghost planes its gradient window reads
//! beyond it, so that together they render volumes no one memory holds.
//!
//! ```text
//! element k: Volume::slab(own planes ± ghosts) ─▶ prepare_element (planes inserted, if the plan does)
//!    ├─ column_segment ──(all elements' segments, in plane order)─▶ ColumnSegment::combine ─▶ ColumnExtents (±z shadows)
//!    └─ element_keys: visibility (own planes) ─▶ merge ─▶ ElementKeys
//! ElementKeys of every element ──minimum key──▶ which element won each pixel
//!    ─▶ shade_won (each element its won pixels, with the columns) ─▶ shades ─▶ finish_frame ─▶ Frame
//! ```

//!
//! The stages are the frame pipeline's own (`visibility::stream_pass`,
//! `control_unit::merge_keys`, `shading::shading_pass`,
//! `render::finish`); what differs is where the merge falls. One process
//! merges the keys, then shades each pixel's winner once; separate
//! elements each shade their own winners and merge (key, shade) pairs by
//! the key. A pixel's shade is a function of its winner alone — the
//! winner's neighbourhood (held: the ghost planes), its plane's shadow
//! extents (held: a plane is never split) and its column's ±z extents,
//! which [`ColumnSegment::combine`] makes exact from every element's
//! summary — so the merged image is byte for byte the one-process frame,
//! for any number of elements and any split.
//!
//! Intensity projections (MIP, MinIP) merge the same way: each sample of
//! the shear-warp is a blend within one plane along the view's principal
//! axis, taken by exactly one element (its own planes along z, or, when z
//! lies within the planes, the samples whose upper z tap is its own), so
//! the elements' images merged by maximum (minimum) are the whole frame's
//! before its warp (`project_element`, `merge_projection`,
//! `finish_projection`). Compositing's "over" of f32 colours would not
//! give one process's bytes if regrouped, so its elements take turns
//! along the rays instead: each classifies its planes (at once), then
//! composites its samples over the accumulators the element before it left
//! (`composite_order`, `classify_composite`, `composite_turn`,
//! `finish_composite_frame`).

use crate::control_unit::{merge_keys, EMPTY};
use crate::error::Error;
use crate::frame::{finish, Frame, StageTimings};
use crate::frame_plan::{BlendStage, FramePlan, Lights, SurfaceStage};
use crate::image_resampling::CoveredImage;
use crate::lights_and_shadows::{ColumnExtents, PlaneExtents};
use crate::shading::{shading_pass, Winners};
use crate::visibility::stream_keys;
use crate::volume::Volume;
use std::ops::Range;
use std::time::Instant;

/// The planes beyond its own an element must hold: the gradient window's
/// radius (and the occlusion proof's one plane); for compositing one more,
/// since its samples blend its own planes with the one either side, which
/// it classifies through the window too.
pub fn ghost_planes(plan: &FramePlan) -> usize {
    let window = plan.estimator.radius().max(1);
    match plan.blend {
        BlendStage::Composite(_) => window + 1,
        _ => window,
    }
}

/// The stored planes beyond its own an element reads, before the frame is
/// planned: the window's ghosts, and two more for the Catmull–Rom blends
/// of inserted planes (see [`prepare_element`]).
pub fn ghosts_to_read(estimator: &crate::gradient_calculator::GradientEstimator) -> usize {
    estimator.radius().max(1) + 2
}

/// An element's planes of the grid the frame renders: the stored planes
/// it owns (`own`, of a slab holding them with [`ghosts_to_read`] ghosts)
/// and, when the plan inserts planes along z, the planes of the finer
/// grid they stand for (a stored plane and the inserted ones after it; the
/// last stored plane alone), blended from the stored planes it holds.
/// Returns the grid slab and the element's own grid planes.
pub fn prepare_element(
    slab: &Volume,
    plan: &FramePlan,
    own: Range<usize>,
) -> Result<(Volume, Range<usize>), Error> {
    let Some(resample) = plan.resample else {
        return Ok((slab.clone(), own));
    };
    let stored_nz = slab.dims()[2];
    let grid_nz = plan.dims[2];
    let grid_own = if resample.axis == 2 {
        let f = resample.factor;
        own.start * f..if own.end == stored_nz {
            grid_nz
        } else {
            own.end * f
        }
    } else {
        own.clone()
    };
    let ghosts = ghost_planes(plan);
    let grid_held = grid_own.start.saturating_sub(ghosts)..(grid_own.end + ghosts).min(grid_nz);
    let need = if resample.axis == 2 {
        let f = resample.factor;
        (grid_held.start / f).saturating_sub(1)..((grid_held.end - 1) / f + 3).min(stored_nz)
    } else {
        grid_held.clone()
    };
    let held = slab.held_planes();
    if need.start < held.start || need.end > held.end {
        return Err(Error::Planes {
            planes: need,
            nz: stored_nz,
        });
    }
    let grid = resample.apply_planes(slab, grid_held, plan.threads)?;
    Ok((grid, grid_own))
}

pub use crate::processing_elements::element_planes;

/// What an element may render: a surface frame of planes of the frame's
/// grid (after [`prepare_element`]) it holds with their ghosts.
fn check(volume: &Volume, plan: &FramePlan, own: &Range<usize>) -> Result<(), Error> {
    if plan.blend != BlendStage::Surface(SurfaceStage::Voxel) {
        return Err(blend_refused(plan));
    }
    check_planes(volume, plan, own)
}

/// The blend an element does not render.
fn blend_refused(plan: &FramePlan) -> Error {
    Error::OutOfRange {
        name: "blend",
        value: match &plan.blend {
            BlendStage::Composite(_) => "composite",
            BlendStage::Projection(p) => p.reduction.name(),
            BlendStage::Surface(SurfaceStage::Voxel) => "surface",
            BlendStage::Surface(SurfaceStage::SubVoxel(_)) => "surface with sub-voxel surfaces",
        }
        .into(),
        range: "surface (voxel surfaces), mip, minip or composite (separate processing elements do not refine surfaces between voxels or average along rays)",
    }
}

/// A pre-integrated composite, which separate elements do not draw: a
/// segment crosses their boundary.
fn pre_integration_refused() -> Error {
    Error::OutOfRange {
        name: "integration",
        value: "pre-integrated".into(),
        range: "pre-classified (separate processing elements composite the voxels classified before resampling)",
    }
}

/// An element holds the planes it renders with their ghosts, of the plan's grid.
fn check_planes(volume: &Volume, plan: &FramePlan, own: &Range<usize>) -> Result<(), Error> {
    let held = volume.held_planes();
    if volume.dims() != plan.dims {
        return Err(Error::Planes {
            planes: held,
            nz: plan.dims[2],
        });
    }
    let need = own.start.saturating_sub(ghost_planes(plan))
        ..(own.end + ghost_planes(plan)).min(plan.dims[2]);
    if own.is_empty() || need.start < held.start || need.end > held.end {
        return Err(Error::Planes {
            planes: need,
            nz: plan.dims[2],
        });
    }
    Ok(())
}

/// One element's part of the ±z shadow extents: per (x, y) column of its
/// own planes, the first opaque run's end and the last run's start within
/// them, and whether the column is opaque at their two ends (which decides
/// whether those runs continue into the neighbours' planes).
#[derive(Clone, Debug, PartialEq)]
pub struct ColumnSegment {
    pub planes: Range<usize>,
    /// The first opaque-to-transparent step inside the planes (a plane
    /// index), or `planes.end` for none.
    pub first_fall: Vec<i32>,
    /// The last transparent-to-opaque step, counting an opaque first plane
    /// as one (a plane index), or -1 for none.
    pub last_rise: Vec<i32>,
    /// Bit 0: the column's voxel in the first plane is opaque; bit 1: in the last.
    pub ends: Vec<u8>,
}

/// Whether a frame needs the ±z column extents (an axis light with shadows on z).
pub fn needs_columns(plan: &FramePlan) -> bool {
    matches!(&plan.lights, Lights::Axis(a) if a.shadows_on(2))
}

/// The element's [`ColumnSegment`] of its own planes `own`, `None` when
/// the frame has no ±z shadows.
pub fn column_segment(
    volume: &Volume,
    plan: &FramePlan,
    own: Range<usize>,
) -> Option<ColumnSegment> {
    if !needs_columns(plan) {
        return None;
    }
    let [nx, ny, _] = plan.dims;
    let cut = plan.cut();
    let classify = |z: usize, y: usize, row: &mut [u64]| {
        let voxels = &volume.plane(z)[nx * y..nx * (y + 1)];
        crate::simd::opaque_mask(plan.cpu, voxels, plan.threshold, row);
        if let Some(cut) = cut {
            cut.clear_removed(y, z, nx, row);
        }
    };
    let local =
        ColumnExtents::compute_from_masks([nx, ny, own.len()], plan.threads, |z, y, row| {
            classify(own.start + z, y, row)
        });
    let start = own.start as i32;
    let mut ends = vec![0u8; nx * ny];
    let words = nx.div_ceil(64);
    let mut row = vec![0u64; words];
    for (bit, z) in [(1u8, own.start), (2u8, own.end - 1)] {
        for y in 0..ny {
            classify(z, y, &mut row);
            for x in 0..nx {
                if row[x / 64] >> (x % 64) & 1 == 1 {
                    ends[x + nx * y] |= bit;
                }
            }
        }
    }
    Some(ColumnSegment {
        first_fall: local.first_run_end.iter().map(|&f| f + start).collect(),
        last_rise: local
            .last_run_start
            .iter()
            .map(|&l| if l < 0 { -1 } else { l + start })
            .collect(),
        ends,
        planes: own,
    })
}

impl ColumnSegment {
    /// The whole volume's column extents from every element's segment, in
    /// plane order (they must tile `0..nz`): exactly what one pass over the
    /// whole volume gives. A step at a boundary between two segments is
    /// decided by the lower segment's last voxel and the upper's first.
    pub fn combine(segments: &[ColumnSegment], nz: usize) -> Result<ColumnExtents, Error> {
        let tiled = segments.first().is_some_and(|s| s.planes.start == 0)
            && segments.last().is_some_and(|s| s.planes.end == nz)
            && segments
                .windows(2)
                .all(|w| w[0].planes.end == w[1].planes.start);
        let columns = segments.first().map_or(0, |s| s.ends.len());
        if !tiled
            || segments.iter().any(|s| {
                s.planes.is_empty()
                    || [s.first_fall.len(), s.last_rise.len(), s.ends.len()] != [columns; 3]
            })
        {
            return Err(Error::Planes {
                planes: segments.first().map_or(0, |s| s.planes.start)
                    ..segments.last().map_or(0, |s| s.planes.end),
                nz,
            });
        }
        let mut first_run_end = vec![nz as i32; columns];
        let mut last_run_start = vec![-1i32; columns];
        for c in 0..columns {
            let (mut previous_opaque, mut fall) = (false, None::<i32>);
            let mut rise = -1i32;
            for s in segments {
                let start = s.planes.start as i32;
                let first_opaque = s.ends[c] & 1 != 0;
                if first_opaque && !previous_opaque {
                    rise = start;
                }
                if !first_opaque && previous_opaque {
                    fall = fall.or(Some(start));
                }
                if s.last_rise[c] > start {
                    rise = s.last_rise[c];
                }
                if s.first_fall[c] < s.planes.end as i32 {
                    fall = fall.or(Some(s.first_fall[c]));
                }
                previous_opaque = s.ends[c] & 2 != 0;
            }
            first_run_end[c] = fall.unwrap_or(nz as i32);
            last_run_start[c] = rise;
        }
        Ok(ColumnExtents {
            first_run_end,
            last_run_start,
        })
    }
}

/// One element's key image: each base pixel's smallest key among its own
/// voxels ([`EMPTY`] where none reached), and what shading its winners
/// needs of the visibility pass (its planes' shadow extents).
#[derive(Clone, Debug, PartialEq)]
pub struct ElementKeys {
    pub width: usize,
    pub height: usize,
    pub keys: Vec<u64>,
    /// Shadow extents by plane index (defaults below the element's planes).
    extents: Vec<PlaneExtents>,
    pub timings: StageTimings,
}

/// The visibility pass of element `own`'s share of a surface frame (on the
/// plan's threads, slabs of its planes) and the merge of their keys.
pub fn element_keys(
    volume: &Volume,
    plan: &FramePlan,
    own: Range<usize>,
) -> Result<ElementKeys, Error> {
    check(volume, plan, &own)?;
    let mut timings = StageTimings::default();
    let started = Instant::now();
    let (key_images, own_extents) = stream_keys(volume, plan, own.clone());
    timings.visibility_ms = ms(started);
    let started = Instant::now();
    let keys = merge_keys(key_images, plan.base_size[0], plan.threads);
    timings.merge_ms = ms(started);
    // The shading pass finds a plane's extents by its index.
    let extents: Vec<PlaneExtents> = if own_extents.is_empty() {
        Vec::new()
    } else {
        (0..own.start)
            .map(|_| PlaneExtents::default())
            .chain(own_extents)
            .collect()
    };
    let [width, height] = plan.base_size;
    Ok(ElementKeys {
        width,
        height,
        keys,
        extents,
        timings,
    })
}

/// The shades of the element's winners that `won` marks, 0 elsewhere, with the
/// whole volume's ±z column extents when the frame has those shadows. Sort-
/// last with deferred shading marks only the pixels whose merged winner is
/// this element's, so each pixel is shaded once whatever the rank count.
pub fn shade_won(
    volume: &Volume,
    plan: &FramePlan,
    element: &ElementKeys,
    won: &[bool],
    columns: Option<&ColumnExtents>,
) -> Result<Vec<u8>, Error> {
    if needs_columns(plan) && columns.is_none() {
        return Err(Error::OutOfRange {
            name: "columns",
            value: "none".into(),
            range: "the combined column extents of a frame with ±z shadows",
        });
    }
    let keys: Vec<u64> = element
        .keys
        .iter()
        .zip(won)
        .map(|(&k, &w)| if w { k } else { EMPTY })
        .collect();
    let winners = Winners::Stream {
        volume,
        extents: &element.extents,
        columns,
    };
    Ok(shading_pass(plan, &winners, &keys).pixels)
}

/// A projection frame's (MIP's or MinIP's) intermediate image of the
/// samples element `own` takes (see `compositing::project`): per pixel of
/// the shear-warp's intermediate image, the largest (smallest) sample and
/// whether any was taken.
pub fn project_element(
    volume: &Volume,
    plan: &FramePlan,
    own: Range<usize>,
) -> Result<Vec<(f32, bool)>, Error> {
    let p = match &plan.blend {
        BlendStage::Projection(p) if p.reduction.merges_across_elements() => p,
        _ => return Err(blend_refused(plan)),
    };
    check_planes(volume, plan, &own)?;
    Ok(crate::projection::project(plan, p, volume, own))
}

/// Merge another element's projection image into `into`: the larger
/// (smaller, for MinIP) of two taken samples; a pixel either took. The
/// order of merging does not matter.
pub fn merge_projection(plan: &FramePlan, into: &mut [(f32, bool)], other: &[(f32, bool)]) {
    if let BlendStage::Projection(p) = &plan.blend {
        crate::projection::merge(p.reduction, into, other);
    }
}

/// The frame of a merged projection image: the pipeline's warp, and colour.
pub fn finish_projection(plan: &FramePlan, intermediate: &[(f32, bool)]) -> Result<Frame, Error> {
    let p = match &plan.blend {
        BlendStage::Projection(p) => p,
        _ => return Err(blend_refused(plan)),
    };
    let started = Instant::now();
    let warped = crate::warp::warp_projection(plan, p, intermediate);
    Ok(warped_frame(plan, warped, started))
}

/// A frame of a warped intermediate image (grey and colour), timed from `started`.
fn warped_frame(
    plan: &FramePlan,
    (image, colour): (CoveredImage, Option<Vec<[u8; 3]>>),
    started: Instant,
) -> Frame {
    Frame {
        image,
        colour,
        plan: plan.clone(),
        timings: StageTimings {
            resampling_ms: ms(started),
            ..StageTimings::default()
        },
    }
}

/// The order in which elements of `elements` (slabs of z planes in rank
/// order) composite along the rays of this frame: the slab nearest the
/// viewer first. Every ray meets the slabs' samples in this order, since a
/// sample's owner follows its upper z tap, which moves monotonically along
/// the ray (not at all when the shear along z is zero).
pub fn composite_order(plan: &FramePlan, elements: usize) -> Result<Vec<usize>, Error> {
    let BlendStage::Composite(c) = &plan.blend else {
        return Err(blend_refused(plan));
    };
    let sw = &c.shear_warp;
    let ascending = if sw.principal == 2 {
        sw.forward
    } else {
        let shear = if sw.a == 2 { sw.shear[0] } else { sw.shear[1] };
        shear == 0.0 || (shear > 0.0) == sw.forward
    };
    Ok(if ascending {
        (0..elements).collect()
    } else {
        (0..elements).rev().collect()
    })
}

/// Classify element `own`'s planes for a composite frame (on a slab
/// holding them with the window's ghosts, after [`prepare_element`]):
/// what its turn along the rays composites.
pub fn classify_composite(
    volume: &Volume,
    plan: &FramePlan,
    own: Range<usize>,
) -> Result<crate::compositing::ElementClassification, Error> {
    let BlendStage::Composite(c) = &plan.blend else {
        return Err(blend_refused(plan));
    };
    if c.pre_integration.is_some() {
        return Err(pre_integration_refused());
    }
    check_planes(volume, plan, &own)?;
    Ok(crate::compositing::classify_element(plan, c, volume, own))
}

/// Element `own`'s turn along the rays on intermediate rows `rows`: its
/// samples composited front to back over `accumulators` (those rows, whole)
/// — zeros for the first element of [`composite_order`], else what the
/// element before it left. The last element's accumulators are the whole
/// frame's, byte for byte: each ray's samples are composited once, in the
/// one process's order. Rows are independent, so the turns can be
/// pipelined a band of rows at a time.
pub fn composite_turn(
    plan: &FramePlan,
    element: &crate::compositing::ElementClassification,
    own: Range<usize>,
    rows: Range<usize>,
    accumulators: &mut [crate::shear_warp::Accumulator],
) -> Result<(), Error> {
    let BlendStage::Composite(c) = &plan.blend else {
        return Err(blend_refused(plan));
    };
    if c.pre_integration.is_some() {
        return Err(pre_integration_refused());
    }
    let [w, h] = c.shear_warp.size;
    if rows.end > h || accumulators.len() != w * rows.len() {
        return Err(Error::DataLength {
            expected: w * rows.len().min(h),
            actual: accumulators.len(),
        });
    }
    crate::compositing::composite_element(plan, c, element, accumulators, rows.start, own);
    Ok(())
}

/// The intermediate image of a composite frame, `[width, height]`; its
/// accumulators start at zero.
pub fn composite_size(plan: &FramePlan) -> Result<[usize; 2], Error> {
    let BlendStage::Composite(c) = &plan.blend else {
        return Err(blend_refused(plan));
    };
    Ok(c.shear_warp.size)
}

/// The frame of the last element's accumulators: the pipeline's warp.
pub fn finish_composite_frame(
    plan: &FramePlan,
    accumulators: &[crate::shear_warp::Accumulator],
) -> Result<Frame, Error> {
    let BlendStage::Composite(c) = &plan.blend else {
        return Err(blend_refused(plan));
    };
    let started = Instant::now();
    let warped = crate::compositing::warp_accumulators(plan, c, accumulators);
    Ok(warped_frame(plan, warped, started))
}

/// Which pixels of a merged key image some voxel reached.
pub fn coverage(keys: &[u64]) -> Vec<bool> {
    keys.iter().map(|&k| k != EMPTY).collect()
}

/// The frame of the merged base image (its coverage, see [`coverage`], and
/// shades), magnified as the pipeline's final step does.
pub fn finish_frame(
    plan: &FramePlan,
    covered: Vec<bool>,
    shades: Vec<u8>,
    timings: StageTimings,
) -> Frame {
    let [width, height] = plan.base_size;
    let base = CoveredImage {
        width,
        height,
        covered,
        pixels: shades,
    };
    let started = Instant::now();
    let image = finish(plan, base);
    Frame {
        image,
        colour: None,
        plan: plan.clone(),
        timings: StageTimings {
            resampling_ms: ms(started),
            ..timings
        },
    }
}

/// A frame of `elements` separate elements in one process, with one
/// element's slab in memory at a time: a volume larger than the memory
/// renders from its file. `slab(r, previous)` gives element r's stored
/// planes (`element_planes(nz, elements, r, ghosts_to_read(estimator))` of
/// the stored grid), as a [`Volume::slab`]; `previous` is the slab it gave
/// last, done with, whose memory it may read the next into. The plan is
/// the frame's, planned on any of the slabs.
///
/// - Surfaces (voxel surfaces): the slabs nearest the viewer first; each
///   slab's keys are merged into the frame's as they come, and the pixels
///   its voxels won so far are shaded at once, while its planes are held.
///   A later slab that wins a pixel shades it again, so the image is the
///   merge by key of [`element_keys`] and [`shade_won`] — the one-process
///   frame. A frame with ±z shadows reads every slab once more before, for
///   its column extents.
/// - MIP and MinIP: each slab's projection merged (`merge_projection`).
/// - Composites (pre-classified): the slabs in [`composite_order`], each
///   compositing its turn over the whole intermediate image.
///
/// Each slab is asked for once (twice with ±z shadows) and dropped before
/// the next.
pub fn render_in_slabs<E: From<Error>>(
    plan: &FramePlan,
    elements: usize,
    mut slab: impl FnMut(usize, Option<Volume>) -> Result<Volume, E>,
) -> Result<Frame, E> {
    let stored_nz = match plan.resample {
        Some(r) if r.axis == 2 => (plan.dims[2] - 1) / r.factor + 1,
        _ => plan.dims[2],
    };
    if elements == 0 || elements > stored_nz {
        return Err(Error::OutOfRange {
            name: "slabs",
            value: elements.to_string(),
            range: "1 to the volume's planes along z",
        }
        .into());
    }
    let own = |r: usize| element_planes(stored_nz, elements, r, 0).0;
    // The stored slab last given, kept until the next is asked for.
    let mut previous: Option<Volume> = None;
    let mut grid_of = |r: usize| -> Result<(Volume, Range<usize>), E> {
        let stored = slab(r, previous.take())?;
        let (grid, grid_own) = prepare_element(&stored, plan, own(r))?;
        previous = Some(stored);
        Ok((grid, grid_own))
    };
    match &plan.blend {
        BlendStage::Surface(SurfaceStage::Voxel) => {
            let columns = if needs_columns(plan) {
                let mut segments = Vec::with_capacity(elements);
                for r in 0..elements {
                    let (grid, grid_own) = grid_of(r)?;
                    segments.extend(column_segment(&grid, plan, grid_own));
                }
                Some(ColumnSegment::combine(&segments, plan.dims[2])?)
            } else {
                None
            };
            // Nearest first: a later slab then rarely wins a pixel again.
            let ascending = plan.projection.step[2][2] >= 0;
            let order: Vec<usize> = if ascending {
                (0..elements).collect()
            } else {
                (0..elements).rev().collect()
            };
            let [width, height] = plan.base_size;
            let mut best = vec![EMPTY; width * height];
            let mut shades = vec![0u8; width * height];
            let mut timings = StageTimings::default();
            for r in order {
                let (grid, grid_own) = grid_of(r)?;
                let keys = element_keys(&grid, plan, grid_own)?;
                timings.visibility_ms += keys.timings.visibility_ms;
                timings.merge_ms += keys.timings.merge_ms;
                let won: Vec<bool> = keys.keys.iter().zip(&best).map(|(k, b)| k < b).collect();
                if won.contains(&true) {
                    let started = Instant::now();
                    let mine = shade_won(&grid, plan, &keys, &won, columns.as_ref())?;
                    timings.shading_ms += ms(started);
                    for (i, _) in won.iter().enumerate().filter(|(_, &w)| w) {
                        best[i] = keys.keys[i];
                        shades[i] = mine[i];
                    }
                }
            }
            Ok(finish_frame(plan, coverage(&best), shades, timings))
        }
        BlendStage::Projection(_) => {
            let mut merged: Option<Vec<(f32, bool)>> = None;
            let mut projection_ms = 0.0;
            for r in 0..elements {
                let (grid, grid_own) = grid_of(r)?;
                let started = Instant::now();
                let image = project_element(&grid, plan, grid_own)?;
                match &mut merged {
                    Some(m) => merge_projection(plan, m, &image),
                    None => merged = Some(image),
                }
                projection_ms += ms(started);
            }
            let mut frame = finish_projection(plan, &merged.expect("at least one element"))?;
            frame.timings.compositing_ms = projection_ms;
            Ok(frame)
        }
        BlendStage::Composite(_) => {
            let [width, height] = composite_size(plan)?;
            let mut accumulators = vec![[0f32; 4]; width * height];
            let (mut classification_ms, mut compositing_ms) = (0.0, 0.0);
            for r in composite_order(plan, elements)? {
                let (grid, grid_own) = grid_of(r)?;
                let started = Instant::now();
                let classified = classify_composite(&grid, plan, grid_own.clone())?;
                classification_ms += ms(started);
                let started = Instant::now();
                composite_turn(plan, &classified, grid_own, 0..height, &mut accumulators)?;
                compositing_ms += ms(started);
            }
            let mut frame = finish_composite_frame(plan, &accumulators)?;
            frame.timings.classification_ms = classification_ms;
            frame.timings.compositing_ms = compositing_ms;
            Ok(frame)
        }
        BlendStage::Surface(SurfaceStage::SubVoxel(_)) => Err(blend_refused(plan).into()),
    }
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests;
