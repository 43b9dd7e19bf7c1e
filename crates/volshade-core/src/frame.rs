//! What a frame pipeline hands back: the image, its colour, the plan that
//! made it and the wall-clock time of each stage; and the pipeline's last
//! step, the base image magnified to the image size. A leaf below every
//! stage, so that the one-process driver ([`crate::render`]) and the
//! separate processing elements ([`crate::sort_last`]) make frames alike.

use crate::frame_plan::FramePlan;
use crate::image_resampling::{magnify_on, CoveredImage};

/// Wall-clock milliseconds spent in each stage of one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimings {
    /// The plane interpolator: planes inserted along a coarse axis.
    pub interpolation_ms: f64,
    /// Before the voxels flow: the ±z shadow extents of a lit frame.
    pub preparation_ms: f64,
    /// Compositing's classification: every voxel's opacity and shade
    /// index, as runs along the principal axis.
    pub classification_ms: f64,
    /// The visibility pass, all processing elements.
    pub visibility_ms: f64,
    /// Merging the processing elements' key images.
    pub merge_ms: f64,
    /// Gradient and shade of each pixel's winner; compositing's tables for
    /// the frame's light and sample distance.
    pub shading_ms: f64,
    /// The pass along the rays of a translucent or projection frame:
    /// "over", or the reduction.
    pub compositing_ms: f64,
    /// The final 2-D step: the magnification, or the shear-warp's warp.
    pub resampling_ms: f64,
}

impl StageTimings {
    /// The stages a frame of `blend` runs, named as `--json` and `bench`
    /// report them, in the order the data flows.
    pub fn by_stage(&self, blend: &crate::frame_plan::BlendStage) -> Vec<(&'static str, f64)> {
        use crate::frame_plan::{BlendStage, SurfaceStage};
        let mut stages = vec![("interpolation", self.interpolation_ms)];
        stages.extend(match blend {
            BlendStage::Surface(SurfaceStage::Voxel) => vec![
                ("preparation", self.preparation_ms),
                ("visibility", self.visibility_ms),
                ("merge", self.merge_ms),
                ("shading", self.shading_ms),
                ("resampling", self.resampling_ms),
            ],
            BlendStage::Surface(SurfaceStage::SubVoxel(_)) => vec![
                ("preparation", self.preparation_ms),
                ("visibility", self.visibility_ms),
                ("merge", self.merge_ms),
                ("sub-voxel surface", self.shading_ms),
            ],
            BlendStage::Composite(_) => vec![
                ("classification", self.classification_ms),
                ("shading", self.shading_ms),
                ("compositing", self.compositing_ms),
                ("warp", self.resampling_ms),
            ],
            BlendStage::Projection(_) => vec![
                ("projection", self.compositing_ms),
                ("warp", self.resampling_ms),
            ],
        });
        stages
    }
}

/// One rendered frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// The grey image (a colour frame's luminance) and which pixels some
    /// voxel reached.
    pub image: CoveredImage,
    /// A colour frame's RGB (composite, MIP or MinIP through a colour map
    /// that is not grey), row by row, the background already under it.
    pub colour: Option<Vec<[u8; 3]>>,
    pub plan: FramePlan,
    pub timings: StageTimings,
}

impl Frame {
    /// Pixels some voxel reached.
    pub fn covered_pixels(&self) -> usize {
        self.image.covered.iter().filter(|&&c| c).count()
    }
}

/// The final 2-D step: the base image magnified to the image size, if it differs.
pub fn finish(plan: &FramePlan, base: CoveredImage) -> CoveredImage {
    let [width, height] = plan.image_size;
    if plan.base_size == plan.image_size {
        base
    } else {
        magnify_on(&base, width, height, plan.magnification, plan.threads)
    }
}

/// Milliseconds since `since`, for the stage timings.
pub(crate) fn ms(since: std::time::Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}
