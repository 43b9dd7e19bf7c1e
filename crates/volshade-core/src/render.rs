//! The frame pipeline: plan, visibility, merge, shading, magnification.
//!
//! ```text
//! settings ─▶ frame_plan ─▶ FramePlan (every decision, once)
//!                               │
//! Volume ─(slabs on the processing elements)─▶ visibility ─▶ control_unit ─▶ shading ─▶ image_resampling ─▶ Frame
//! or the surface list ─(runs)─────────────────▶ (keys)       (merge keys)    (bands)    (final 2-D step)
//! ```
//!
//! One pipeline renders every frame: plain, lit (axis lights, shadows),
//! cut, streaming ([`render`]) and static
//! ([`ClassifiedVolume::render`](crate::classified_volume::ClassifiedVolume::render)).
//! The modes differ only in where the visibility pass reads its voxels (the
//! streamed volume, or the classified surface list) and in what the plan
//! switches on in the stages. The paper's own order — every opaque voxel
//! shaded as it streams — is [`crate::reference`], which tests hold this
//! pipeline equal to byte for byte.
//!
//! The bytes do not depend on the thread count: each processing element's
//! key image is merged by the control unit's key (see `control_unit`), and
//! the shading pass's bands compute the same shade for each pixel whoever
//! computes it.

use crate::classification::SurfaceList;
use crate::compositing::finish_composite;
use crate::control_unit::merge_keys;
use crate::error::Error;
use crate::frame::ms;
use crate::frame_plan::{BlendStage, Lights, SurfaceStage};
use crate::lights_and_shadows::{ColumnExtents, PlaneExtents};
use crate::processing_elements;
use crate::projection::project;
use crate::runs::{RowOrder, Runs};
use crate::shading::{shading_pass, Winners};
use crate::shear_warp::CompositePlan;
use crate::translucent_classification::classify_planes;
use crate::translucent_shading::Normals;
use crate::visibility::list_pass;
use crate::volume::Volume;
use crate::warp::warp_projection;
use std::time::Instant;

pub use crate::frame_plan::{
    plan, Blend, Compositing, Fit, FramePlan, Framing, Integration, Light, Reduction,
    RenderSettings, Shading, SurfaceDetail, DEFAULT_VIEW_LIGHT, MAX_IMAGE_EDGE, MAX_THREADS,
    MAX_ZOOM, MIN_ZOOM,
};

pub use crate::frame::{finish, Frame, StageTimings};

/// Render one frame of `volume`, streaming it (with the planes the plan
/// inserts, if any).
pub fn render(volume: &Volume, settings: &RenderSettings) -> Result<Frame, Error> {
    let plan = plan(volume, settings)?;
    if let (BlendStage::Composite(c), Some(channels)) = (&plan.blend, volume.colour()) {
        return colour_composite(&plan, c, volume, channels);
    }
    let started = Instant::now();
    let Some(resample) = plan.resample else {
        return Ok(run(&plan, Source::Stream(volume)));
    };
    let grid = resample.apply(volume, plan.threads)?;
    let interpolation_ms = ms(started);
    let mut frame = run(&plan, Source::Stream(&grid));
    frame.timings.interpolation_ms = interpolation_ms;
    Ok(frame)
}

/// A colour volume's composite: each voxel's opacity (and shade) from the
/// luminance through the transfer function, as for a grey volume, and its
/// colour its own. One pass a channel: the classification of the luminance
/// with each kept voxel's grey replaced by the channel's, composited
/// through a grey colour map over the background's channel; the three
/// images are the frame's red, green and blue.
fn colour_composite(
    plan: &FramePlan,
    c: &CompositePlan,
    volume: &Volume,
    channels: &[Volume; 3],
) -> Result<Frame, Error> {
    let started = Instant::now();
    let grid = |v: &Volume| -> Result<Volume, Error> {
        match plan.resample {
            Some(r) => r.apply(v, plan.threads),
            None => Ok(v.clone()),
        }
    };
    let luminance = grid(volume)?;
    let mut timings = StageTimings {
        interpolation_ms: ms(started),
        ..StageTimings::default()
    };
    let mut passes = Vec::with_capacity(3);
    for (k, channel) in channels.iter().enumerate() {
        let channel = grid(channel)?;
        let mut pass = plan.clone();
        let BlendStage::Composite(pc) = &mut pass.blend else {
            unreachable!("a composite plan")
        };
        pc.colour = std::array::from_fn(|g| [g as u8; 3]);
        pc.grey = true;
        pc.background = [c.background[k]; 3];
        let BlendStage::Composite(pc) = &pass.blend else {
            unreachable!("a composite plan")
        };
        let started = Instant::now();
        let principal = pc.shear_warp.principal;
        let normals = pc.normals.clone();
        let classified = classify_planes(
            &pass,
            pc,
            &luminance,
            Some(&channel),
            &normals,
            0..pass.dims[2],
            RowOrder::of(principal),
        );
        let runs = classified.into_runs(principal, pass.threads);
        timings.classification_ms += ms(started);
        let frame = finish_composite(&pass, &runs, &normals, &luminance, StageTimings::default());
        timings.compositing_ms += frame.timings.compositing_ms;
        timings.resampling_ms += frame.timings.resampling_ms;
        passes.push(frame.image);
    }
    let [r, g, b] = [&passes[0], &passes[1], &passes[2]];
    let rgb: Vec<[u8; 3]> = (0..r.pixels.len())
        .map(|i| [r.pixels[i], g.pixels[i], b.pixels[i]])
        .collect();
    let mut image = passes[0].clone();
    image.pixels = rgb
        .iter()
        .map(|p| (0.299 * p[0] as f64 + 0.587 * p[1] as f64 + 0.114 * p[2] as f64).round() as u8)
        .collect();
    Ok(Frame {
        image,
        colour: Some(rgb),
        plan: plan.clone(),
        timings,
    })
}

/// Where a frame's voxels come from.
pub(crate) enum Source<'a> {
    /// The volume (the frame's grid), plane by plane: slabs of planes are
    /// the processing elements' work. Every blend streams.
    Stream(&'a Volume),
    /// Static mode's surface list (a surface frame): runs of the list are;
    /// with the frame's grid, which sub-voxel surfaces sample.
    List(&'a SurfaceList, &'a Volume),
    /// Static translucent mode's classified runs along the frame's
    /// principal axis, with the normals they were classified with (a
    /// composite frame); with the frame's grid, which pre-integrated
    /// frames resample.
    Runs(&'a Runs, &'a Normals, &'a Volume),
}

/// The one frame driver: any plan, from any source its blend reads. The
/// blend's stages, in the order the data flows:
///
/// - surface: (shadow extents) → visibility → merge of the keys → shading
///   of each pixel's winner → magnification;
/// - composite: classification into runs → the frame's tables → "over"
///   along the rays → warp;
/// - projection: the reduction along the rays → warp.
pub(crate) fn run(plan: &FramePlan, source: Source<'_>) -> Frame {
    match &plan.blend {
        BlendStage::Surface(stage) => surface(plan, stage, source),
        BlendStage::Composite(c) => {
            let mut timings = StageTimings::default();
            let started = Instant::now();
            let (runs, normals) = match source {
                Source::Runs(runs, normals, grid) => {
                    return finish_composite(plan, runs, normals, grid, timings);
                }
                Source::Stream(volume) => {
                    let normals = c.normals.clone();
                    // The frame's own axis only: along x or y each slab's
                    // voxels regrouped into its plane order as the slab
                    // finishes, and the rows read where the slabs left them.
                    let principal = c.shear_warp.principal;
                    let order = RowOrder::of(principal);
                    let classified =
                        classify_planes(plan, c, volume, None, &normals, 0..plan.dims[2], order);
                    (classified.into_runs(principal, plan.threads), normals)
                }
                Source::List(..) => unreachable!("the surface list serves surface frames only"),
            };
            timings.classification_ms = ms(started);
            let Source::Stream(grid) = source else {
                unreachable!("classified runs returned above")
            };
            finish_composite(plan, &runs, &normals, grid, timings)
        }
        BlendStage::Projection(p) => {
            let Source::Stream(volume) = source else {
                unreachable!("projections stream")
            };
            let mut timings = StageTimings::default();
            let started = Instant::now();
            let intermediate = project(plan, p, volume, 0..plan.dims[2]);
            timings.compositing_ms = ms(started);
            let started = Instant::now();
            let (image, colour) = warp_projection(plan, p, &intermediate);
            timings.resampling_ms = ms(started);
            Frame {
                image,
                colour,
                plan: plan.clone(),
                timings,
            }
        }
    }
}

/// A surface frame's stages.
fn surface(plan: &FramePlan, stage: &SurfaceStage, source: Source<'_>) -> Frame {
    let mut timings = StageTimings::default();
    let threads = plan.threads;

    let started = Instant::now();
    let columns = match source {
        Source::Stream(volume) => column_extents(volume, plan),
        _ => None,
    };
    timings.preparation_ms = ms(started);

    let started = Instant::now();
    let (key_images, extents): (Vec<Vec<u64>>, Vec<PlaneExtents>) = match source {
        Source::Stream(volume) => crate::visibility::stream_keys(volume, plan, 0..plan.dims[2]),
        Source::List(list, _) => {
            // One key image shared by rows: each element keys its band.
            let mut keys = vec![crate::control_unit::EMPTY; plan.base_size[0] * plan.base_size[1]];
            processing_elements::for_each_band(
                threads,
                &mut keys,
                plan.base_size[0],
                |row, band| list_pass(list, plan, row, band),
            );
            (vec![keys], Vec::new())
        }
        Source::Runs(..) => unreachable!("classified runs serve composite frames only"),
    };
    timings.visibility_ms = ms(started);

    let started = Instant::now();
    let keys = merge_keys(key_images, plan.base_size[0], threads);
    timings.merge_ms = ms(started);

    let started = Instant::now();
    if let SurfaceStage::SubVoxel(rays) = stage {
        let grid = match source {
            Source::Stream(volume) | Source::List(_, volume) => volume,
            Source::Runs(..) => unreachable!("classified runs serve composite frames only"),
        };
        let image = crate::sub_voxel_surface::surface_pass(plan, rays, grid, &keys);
        timings.shading_ms = ms(started);
        return Frame {
            image,
            colour: None,
            plan: plan.clone(),
            timings,
        };
    }
    let winners = match source {
        Source::Stream(volume) => Winners::Stream {
            volume,
            extents: &extents,
            columns: columns.as_ref(),
        },
        Source::List(list, _) => Winners::List(list),
        Source::Runs(..) => unreachable!("classified runs serve composite frames only"),
    };
    let base = shading_pass(plan, &winners, &keys);
    timings.shading_ms = ms(started);

    let started = Instant::now();
    let image = finish(plan, base);
    timings.resampling_ms = ms(started);
    Frame {
        image,
        colour: None,
        plan: plan.clone(),
        timings,
    }
}

/// The ±z shadow extents of a lit frame: one pass over the (cut) volume's
/// opacity before the frame, when a shadowing light lies on z.
fn column_extents(volume: &Volume, plan: &FramePlan) -> Option<ColumnExtents> {
    let Lights::Axis(axis) = &plan.lights else {
        return None;
    };
    if !axis.shadows_on(2) {
        return None;
    }
    let nx = plan.dims[0];
    let cut = plan.cut();
    Some(ColumnExtents::compute_from_masks(
        plan.dims,
        plan.threads,
        |z, y, row| {
            let voxels = &volume.plane(z)[nx * y..nx * (y + 1)];
            crate::simd::opaque_mask(plan.cpu, voxels, plan.threshold, row);
            if let Some(cut) = cut {
                cut.clear_removed(y, z, nx, row);
            }
        },
    ))
}

#[cfg(test)]
mod matrix;
#[cfg(test)]
mod tests;
