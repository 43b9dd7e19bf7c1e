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
//!
//! [`TranslucentVolume`] is static mode for composited frames: every voxel
//! the transfer function gives any opacity is classified once — its
//! opacity before the view and its gradient — with each principal axis's
//! row extents; a frame corrects the opacities for its sample distance,
//! shades the gradients with its light and runs the same compositing and
//! warp as streaming. A frame with another transfer function, estimator,
//! planes or cut streams instead. VolPack's `vpClassifyVolume` is the peer.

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
    /// The grid with those planes, which sub-voxel surfaces sample.
    grid: Option<Volume>,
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
            grid,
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
            && matches!(plan.blend, crate::frame_plan::BlendStage::Surface(_))
    }

    /// Render one frame: the same bytes as [`crate::render::render`] of the volume.
    pub fn render(&self, settings: &RenderSettings) -> Result<Frame, Error> {
        let plan = plan(&self.volume, settings)?;
        if self.serves_plan(&plan) {
            let grid = self.grid.as_ref().unwrap_or(&self.volume);
            Ok(run(&plan, Source::List(&self.list, grid)))
        } else {
            crate::render::render(&self.volume, settings)
        }
    }
}

/// A volume classified once for composited frames (see the module docs).
pub struct TranslucentVolume {
    volume: Volume,
    /// The streamed grid when planes are inserted (else the volume is),
    /// which pre-integrated frames resample.
    grid: Option<Volume>,
    /// The streamed grid's dims (the volume's, or with planes inserted).
    grid_dims: [usize; 3],
    key: TranslucentKey,
    /// The voxels with any opacity in the slice rows of each principal axis.
    runs: [crate::runs::Runs; 3],
}

impl std::fmt::Debug for TranslucentVolume {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TranslucentVolume")
            .field("dims", &self.grid_dims)
            .field("key", &self.key)
            .field("translucent", &self.translucent_voxels())
            .finish()
    }
}

/// What the classification depends on.
#[derive(Clone, Debug, PartialEq)]
struct TranslucentKey {
    /// The base opacity by grey value (of a 1 mm layer).
    opacity: [f32; 256],
    gradient: Option<crate::transfer_function::Ramp>,
    estimator: GradientEstimator,
    resample: Option<Resample>,
    cuts: crate::frame_plan::Cuts,
    normals: crate::shear_warp::Normals,
    /// Pre-integrated frames keep every candidate, their gradient factor as
    /// the base opacity.
    pre_integrated: bool,
}

impl TranslucentVolume {
    /// Classify `volume` for frames like `settings` (whose blend must be
    /// composite, shaded through a table or unshaded): the opacity of every
    /// voxel and its gradient's table index.
    pub fn prepare(volume: &Volume, settings: &RenderSettings) -> Result<Self, Error> {
        let plan = plan(volume, settings)?;
        let key = Self::key_of(&plan).ok_or_else(|| {
            crate::error::out_of_range(
                "blend",
                plan.blend.name(),
                "composite through a shading table (static translucent mode)",
            )
        })?;
        let grid = match plan.resample {
            Some(r) => r.apply(volume, plan.threads)?,
            None => volume.clone(),
        };
        let crate::frame_plan::BlendStage::Composite(c) = &plan.blend else {
            unreachable!("key_of took a composite plan")
        };
        // Classified twice: with each slab regrouped into columns for the
        // runs along x, in scanlines for those along y and z.
        use crate::runs::{RowOrder, Runs};
        use crate::translucent_classification::classify_planes;
        let planes = 0..plan.dims[2];
        let columns = classify_planes(
            &plan,
            c,
            &grid,
            None,
            &key.normals,
            planes,
            RowOrder::Planes(0),
        );
        let along_x = columns.into_runs(0, plan.threads);
        let classified = crate::translucent_classification::classify(&plan, c, &grid, &key.normals);
        let along_y = Runs::of(&classified, 1, plan.threads);
        let runs = [along_x, along_y, classified.into_runs(2, plan.threads)];
        Ok(TranslucentVolume {
            volume: volume.clone(),
            grid_dims: grid.dims(),
            grid: plan.resample.is_some().then_some(grid),
            key,
            runs,
        })
    }

    fn key_of(plan: &FramePlan) -> Option<TranslucentKey> {
        match &plan.blend {
            crate::frame_plan::BlendStage::Composite(c)
                if matches!(c.normals, crate::shear_warp::Normals::Table(_)) =>
            {
                Some(TranslucentKey {
                    opacity: c.opacity,
                    gradient: c.gradient,
                    estimator: plan.estimator,
                    resample: plan.resample,
                    cuts: plan.cuts,
                    normals: c.normals.clone(),
                    pre_integrated: c.pre_integration.is_some(),
                })
            }
            _ => None,
        }
    }

    /// Voxels with any opacity.
    pub fn translucent_voxels(&self) -> usize {
        // Every copy holds them all.
        self.runs[0].len()
    }

    pub fn volume(&self) -> &Volume {
        &self.volume
    }

    /// Whether `settings` can be drawn from this classification (else a frame streams).
    pub fn serves(&self, settings: &RenderSettings) -> Result<bool, Error> {
        let plan = plan(&self.volume, settings)?;
        Ok(Self::key_of(&plan).as_ref() == Some(&self.key))
    }

    /// Render one frame: the same bytes as [`crate::render::render`] of the volume.
    pub fn render(&self, settings: &RenderSettings) -> Result<Frame, Error> {
        let plan = plan(&self.volume, settings)?;
        if Self::key_of(&plan).as_ref() == Some(&self.key) {
            let crate::frame_plan::BlendStage::Composite(c) = &plan.blend else {
                unreachable!("key_of took a composite plan")
            };
            let principal = c.shear_warp.principal;
            let grid = self.grid.as_ref().unwrap_or(&self.volume);
            Ok(run(
                &plan,
                Source::Runs(&self.runs[principal], &self.key.normals, grid),
            ))
        } else {
            crate::render::render(&self.volume, settings)
        }
    }
}

/// Static mode, chosen in one place: a volume classified once for frames
/// like the settings it was prepared for — the surface list of a surface
/// frame, or the translucent classification of a composite frame shaded
/// through a table. Every front end (animate, bench, the viewer, the Python
/// binding) asks [`StaticVolume::prepare`]; a frame it cannot serve streams,
/// so the bytes are streaming's either way.
#[derive(Debug)]
pub enum StaticVolume {
    Surface(Box<ClassifiedVolume>),
    Translucent(Box<TranslucentVolume>),
}

impl StaticVolume {
    /// The static mode for frames like `settings`, or `None` when such
    /// frames stream: projections (a pass over the volume is all they
    /// cost), and composites lit in double precision (the classification
    /// stores table indices).
    pub fn prepare(volume: &Volume, settings: &RenderSettings) -> Result<Option<Self>, Error> {
        let frame_plan = plan(volume, settings)?;
        Ok(match &frame_plan.blend {
            crate::frame_plan::BlendStage::Surface(_) => {
                Some(StaticVolume::Surface(Box::new(ClassifiedVolume::prepare(
                    volume,
                    settings.threshold,
                    settings.estimator,
                    settings.interpolation,
                    settings.threads,
                )?)))
            }
            // A colour volume's composite classifies each channel: it streams.
            crate::frame_plan::BlendStage::Composite(_)
                if TranslucentVolume::key_of(&frame_plan).is_some()
                    && volume.colour().is_none() =>
            {
                Some(StaticVolume::Translucent(Box::new(
                    TranslucentVolume::prepare(volume, settings)?,
                )))
            }
            _ => None,
        })
    }

    /// Whether `settings` is drawn from this classification (else it streams).
    pub fn serves(&self, settings: &RenderSettings) -> Result<bool, Error> {
        match self {
            StaticVolume::Surface(c) => c.serves(settings),
            StaticVolume::Translucent(t) => t.serves(settings),
        }
    }

    /// One frame: the bytes of [`crate::render::render`] of the volume.
    pub fn render(&self, settings: &RenderSettings) -> Result<Frame, Error> {
        match self {
            StaticVolume::Surface(c) => c.render(settings),
            StaticVolume::Translucent(t) => t.render(settings),
        }
    }

    /// The volume it classified.
    pub fn volume(&self) -> &Volume {
        match self {
            StaticVolume::Surface(c) => c.volume(),
            StaticVolume::Translucent(t) => t.volume(),
        }
    }
}
