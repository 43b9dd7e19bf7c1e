//! Static mode: the same volume seen from a new view every frame.
//!
//! When the volume does not change between frames, the work that depends
//! only on the volume is done once, as VolPack does with its pre-classified
//! volume: classification, the occlusion test at radius 1, and the gradient
//! of every voxel that is left — the [`SurfaceList`]. A frame then runs the
//! same pipeline as streaming ([`crate::render`]) with the list as the
//! visibility pass's source: one projection and key per listed voxel and
//! one shade per covered pixel, a cost that grows with the surface, not the
//! volume.
//!
//! A frame the list cannot serve — another threshold or estimator, axis
//! lights or cut-aways (they change opacity or shading per frame), or a view
//! the occlusion proof does not hold for — streams the volume instead, so
//! the bytes never differ from streaming; tests hold the two equal.

use crate::classification::SurfaceList;
use crate::error::Error;
use crate::frame_plan::{plan, FramePlan, RenderSettings};
use crate::gradient_calculator::GradientEstimator;
use crate::plane_interpolator::{Interpolation, Resample};
use crate::render::{run, Frame, Source};
use crate::simd::CpuLevel;
use crate::volume::Volume;

/// A volume prepared for static mode at one threshold and estimator.
#[derive(Clone, Debug)]
pub struct ClassifiedVolume {
    volume: Volume,
    threshold: u8,
    estimator: GradientEstimator,
    interpolation: Interpolation,
    /// The planes inserted before classifying (a thick-slice scan's).
    resample: Option<Resample>,
    list: SurfaceList,
}

impl ClassifiedVolume {
    /// Classify `volume` at `threshold` (with the planes `interpolation`
    /// inserts, as a frame with those settings would) and compute the
    /// surface list's gradients with `estimator`, on `threads` processing
    /// elements.
    pub fn prepare(
        volume: &Volume,
        threshold: u8,
        estimator: GradientEstimator,
        interpolation: Interpolation,
        threads: usize,
    ) -> Result<Self, Error> {
        let threads = threads.clamp(1, crate::frame_plan::MAX_THREADS);
        let resample = Resample::decide(interpolation, volume.dims(), volume.spacing());
        let grid = match resample {
            Some(r) => Some(r.apply(volume, threads)?),
            None => None,
        };
        let level = CpuLevel::current();
        Ok(ClassifiedVolume {
            volume: volume.clone(),
            threshold,
            estimator,
            interpolation,
            resample,
            list: SurfaceList::classify(
                grid.as_ref().unwrap_or(volume),
                threshold,
                estimator,
                level,
                threads,
            ),
        })
    }

    /// Voxels in the surface list.
    pub fn surface_voxels(&self) -> usize {
        self.list.len()
    }

    /// Opaque voxels in the volume.
    pub fn opaque_voxels(&self) -> usize {
        self.list.opaque_voxels()
    }

    pub fn volume(&self) -> &Volume {
        &self.volume
    }

    pub fn threshold(&self) -> u8 {
        self.threshold
    }

    pub fn estimator(&self) -> GradientEstimator {
        self.estimator
    }

    /// The interpolation it was classified for (whether planes were
    /// inserted depends on the spacing too).
    pub fn interpolation(&self) -> Interpolation {
        self.interpolation
    }

    /// Whether `settings` can be drawn from the surface list (else a frame streams the volume).
    pub fn serves(&self, settings: &RenderSettings) -> Result<bool, Error> {
        Ok(self.serves_plan(&plan(&self.volume, settings)?))
    }

    fn serves_plan(&self, plan: &FramePlan) -> bool {
        plan.threshold == self.threshold
            && plan.estimator == self.estimator
            && plan.resample == self.resample
            && !plan.is_lit()
            && plan.occlusion.is_some()
            && plan.blend == crate::frame_plan::BlendStage::Surface
    }

    /// Render one frame: the same bytes as [`crate::render::render`] of the volume.
    pub fn render(&self, settings: &RenderSettings) -> Result<Frame, Error> {
        let plan = plan(&self.volume, settings)?;
        if self.serves_plan(&plan) {
            Ok(run(&plan, Source::List(&self.list)))
        } else {
            crate::render::render(&self.volume, settings)
        }
    }
}
