//! The frame plan: the one place the settings are read.
//!
//! [`plan`] checks a frame's [`RenderSettings`] and turns them, with the
//! volume's dimensions and spacing, into a [`FramePlan`]: the view (scale,
//! base image, incremental projection), and every choice the stages below
//! will make, each as a closed enum — estimator, [`Footprint`],
//! [`ShadingStage`], [`Lights`] (with shadows), [`Cuts`], the occlusion
//! proof and the [`CpuLevel`]. Nothing downstream looks at the settings
//! again: the visibility and shading passes match on the plan once per
//! frame (or once per band) and then run a loop that branches only on data.

use crate::axonometric_projection::{
    multiply, rotation_from_degrees, to_volume_frame, AxonometricProjection, Rotation, IDENTITY,
    ONE,
};
use crate::cut_away::{CutAway, CutShows};
use crate::error::{out_of_range, Error};
use crate::gradient_calculator::{GradientEstimator, Kernel};
use crate::lighting::{unit, Lighting, LightingModel};
use crate::lights_and_shadows::{AxisLight, AxisLights};
use crate::occlusion::Occlusion;
use crate::plane_interpolator::{Interpolation, Resample};
use crate::shading_table::{IndexFormat, TableIndex};
pub use crate::shear_warp::Reduction;
use crate::shear_warp::{
    round_base, CompositePlan, Normals, ProjectionPlan, ShearWarp, CORRECTION_STEPS,
    TRANSLUCENT_TABLE_BITS,
};
use crate::simd::CpuLevel;
use crate::transfer_function::{ColourMap, PreIntegration, TransferFunction};
use crate::volume::Volume;
use crate::voxeliser::Shape;

/// Where each visible voxel's shade comes from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shading {
    /// The hardware path: the quantised gradient indexes a precomputed table.
    Table { bits: u32, index: TableIndex },
    /// The paper's floating-point reference: the integer gradient normalised
    /// and lit in double precision, no table.
    DoublePrecision,
    /// The paper's Figure 10: the solid's exact normal at the voxel centre,
    /// lit in double precision. Only meaningful for a voxelised solid.
    ExactNormals(Shape),
}

/// Largest image edge, in pixels.
pub const MAX_IMAGE_EDGE: usize = 16_384;
/// Most threads (processing elements) a frame may use.
pub const MAX_THREADS: usize = 256;
/// Zoom range, pixels per voxel of the finest spacing.
pub const MIN_ZOOM: f64 = 0.01;
pub const MAX_ZOOM: f64 = 64.0;

/// Everything that defines one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    pub estimator: GradientEstimator,
    pub shading: Shading,
    /// Voxels with grey value ≥ threshold are opaque.
    pub threshold: u8,
    /// Degrees about the volume's x, then y, then z axis (after `orientation`).
    pub rotation_degrees: [f64; 3],
    /// The rotation that takes the volume's physical frame to its display
    /// frame before `rotation_degrees` applies: identity for generated and
    /// unoriented data; for scans, the file's orientation turned so that
    /// rotation 0 is an upright frontal view (see volshade-formats).
    pub orientation: Rotation,
    /// Pixels per voxel of the finest spacing; `None` fits the framed
    /// region into 90% of the image (see [`Framing`]).
    pub zoom: Option<f64>,
    /// What the view centres on and, without `zoom`, fits.
    pub framing: Framing,
    /// The picture moved this many pixels right and down (after framing).
    pub pan: [f64; 2],
    /// Image width and height in pixels, 1..=16384 each.
    pub image_size: [usize; 2],
    /// Direction toward the light.
    pub light: Light,
    pub lighting: LightingModel,
    /// Lights at infinity on the axes, with or without shadows (section
    /// 3.3). When any is on, they replace `light` and are diffuse only.
    pub axis_lights: AxisLights,
    /// Transparent regions and what their faces show (Figure 9).
    pub cut_away: CutAway,
    /// Processing elements (threads), 1..=256. Does not change the image.
    pub threads: usize,
    /// The vector instructions for this frame; `None` is the best this CPU
    /// runs ([`CpuLevel::current`]). Does not change the image.
    pub cpu: Option<CpuLevel>,
    /// Planes inserted along a coarse axis (thick slices); see
    /// `plane_interpolator`. Cut-aways stay in the stored grid's indices.
    pub interpolation: Interpolation,
    /// How the samples along a ray become a pixel: the first opaque voxel
    /// (the paper's), or compositing, maximum or minimum intensity.
    pub blend: Blend,
    /// With `Blend::Maximum`: each sample's value is scaled by 1 − cue · t,
    /// t from 0 at the nearest plane to 1 at the farthest, so nearer
    /// structures win and read brighter; 0..=1, 0 is plain MIP.
    pub depth_cue: f32,
    /// With `Blend::Surface`: the paper's voxel surfaces (the default of
    /// the library, what the hardware computes) or surfaces found between
    /// the voxels at the output's resolution (the front ends' default).
    pub surface: SurfaceDetail,
}

/// How a surface frame finds and shades its surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum SurfaceDetail {
    /// The paper's: the nearest opaque voxel of each base-image pixel,
    /// shaded with its own gradient, the base image magnified. What
    /// `hwsim` and the RTL compute.
    #[default]
    Voxel,
    /// Each output pixel's ray meets the trilinearly interpolated field at
    /// the threshold near the voxel the paper's pipeline found there, is
    /// shaded with the gradient interpolated at that point, and silhouette
    /// pixels are covered by the fraction the surface covers.
    SubVoxel,
}

impl SurfaceDetail {
    pub const ALL: [SurfaceDetail; 2] = [SurfaceDetail::Voxel, SurfaceDetail::SubVoxel];

    /// The name `--surface` takes.
    pub fn name(self) -> &'static str {
        match self {
            SurfaceDetail::Voxel => "voxel",
            SurfaceDetail::SubVoxel => "sub-voxel",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// How the voxels along each ray become a pixel. One per frame, part of
/// the `Copy` settings: the variants' sizes cost nothing worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Blend {
    /// The nearest voxel at or above the threshold, shaded (the paper's
    /// pipeline; the default).
    #[default]
    Surface,
    /// Front-to-back "over" of classified, shaded samples (see `compositing`).
    Composite(Compositing),
    /// An intensity projection: the samples along the ray reduced to one
    /// value (the largest, the smallest, …), through a colour map.
    Projection(Reduction, ColourMap),
}

/// A composited frame's settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Compositing {
    pub transfer: TransferFunction,
    /// A pixel stops taking samples once its opacity reaches this, 0.5..=1
    /// (1: never; the default 0.99 changes no pixel by more than 1 % of
    /// full scale, about 2.6 grey levels).
    pub termination: f32,
    /// What shows through where the rays are not opaque, sRGB.
    pub background: [u8; 3],
    /// Where the transfer function is applied: to the voxels before
    /// resampling (VolPack's, the library's default), or to the segment
    /// between successive resampled samples (the front ends' default).
    pub integration: Integration,
}

impl Default for Compositing {
    fn default() -> Self {
        Compositing {
            transfer: TransferFunction::default(),
            termination: 0.99,
            background: [0; 3],
            integration: Integration::PreClassified,
        }
    }
}

/// How a composited frame applies its transfer function.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Integration {
    /// Each voxel classified and shaded, then the colours resampled onto
    /// the rays (VolPack's order): a steep transfer function aliases into
    /// slice-parallel bands ("wood grain").
    #[default]
    PreClassified,
    /// The grey values resampled onto the rays, and each segment between
    /// two successive samples classified whole, as if the value varied
    /// linearly along it (pre-integration: Engel, Kraus and Ertl 2001), so
    /// a steep ramp is right at one sample per plane (see
    /// [`crate::pre_integration`]).
    PreIntegrated,
}

impl Integration {
    pub const ALL: [Integration; 2] = [Integration::PreClassified, Integration::PreIntegrated];

    /// The name `--integration` takes.
    pub fn name(self) -> &'static str {
        match self {
            Integration::PreClassified => "pre-classified",
            Integration::PreIntegrated => "pre-integrated",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

impl Blend {
    pub fn name(&self) -> &'static str {
        match self {
            Blend::Surface => "surface",
            Blend::Composite(_) => "composite",
            Blend::Projection(r, _) => r.name(),
        }
    }

    /// The colour map of a translucent or projection frame.
    pub fn colour(&self) -> Option<&ColourMap> {
        match self {
            Blend::Surface => None,
            Blend::Composite(c) => Some(&c.transfer.colour),
            Blend::Projection(_, c) => Some(c),
        }
    }
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            estimator: GradientEstimator::Farid5,
            shading: Shading::Table {
                bits: 7,
                index: TableIndex::CubeMap,
            },
            threshold: 128,
            rotation_degrees: [0.0; 3],
            orientation: IDENTITY,
            zoom: None,
            framing: Framing::default(),
            pan: [0.0; 2],
            image_size: [512, 512],
            light: Light::default(),
            lighting: LightingModel::default(),
            axis_lights: AxisLights::default(),
            cut_away: CutAway::default(),
            threads: 1,
            cpu: None,
            interpolation: Interpolation::Linear,
            blend: Blend::Surface,
            depth_cue: 0.0,
            surface: SurfaceDetail::Voxel,
        }
    }
}

/// What a frame centres on and fits into 90 % of the image.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Framing {
    /// A box of stored voxel indices, `[low, high]` inclusive (the opaque
    /// voxels' bounds, [`Volume::opaque_bounds`]); `None` is the whole
    /// volume. Its cells are what is fitted, its centre what the view turns
    /// about.
    pub region: Option<[[f64; 3]; 2]>,
    pub fit: Fit,
}

/// How the framed region's size sets the scale when no zoom is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Fit {
    /// The region's diagonal into 90 % of the smaller image edge: the same
    /// scale at every rotation, so a turntable or a drag does not pulse
    /// (the default).
    #[default]
    EveryView,
    /// The region's box as this view projects it into 90 % of the image's
    /// width and height: the tightest framing of a still.
    ThisView,
}

impl Framing {
    /// The region's cell box in stored index coordinates, `[low, high]`
    /// (voxel centres ± ½), clamped to the volume.
    fn cells(&self, dims: [usize; 3]) -> [[f64; 3]; 2] {
        let whole = [[-0.5; 3], dims.map(|n| n as f64 - 0.5)];
        match self.region {
            None => whole,
            Some([low, high]) => [
                [0, 1, 2].map(|k| (low[k] - 0.5).max(whole[0][k])),
                [0, 1, 2].map(|k| (high[k] + 0.5).min(whole[1][k]).max(whole[0][k] + 1.0)),
            ],
        }
    }
}

/// The default light, in the view frame: from the upper left, toward the viewer.
pub const DEFAULT_VIEW_LIGHT: [f64; 3] = [-0.4, -0.5, -1.0];

/// The direction toward the one light at infinity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// In the view frame (x right, y down, depth away from the viewer): the
    /// light turns with the view. The default is [`DEFAULT_VIEW_LIGHT`].
    View([f64; 3]),
    /// In the volume's physical frame (along the stored axes): the light
    /// stays with the volume as it turns.
    Volume([f64; 3]),
}

impl Default for Light {
    fn default() -> Self {
        Light::View(DEFAULT_VIEW_LIGHT)
    }
}

impl RenderSettings {
    /// The check pass: every setting in range, before any voxel work.
    pub fn check(&self) -> Result<(), Error> {
        for (name, edge) in [
            ("image width", self.image_size[0]),
            ("image height", self.image_size[1]),
        ] {
            if !(1..=MAX_IMAGE_EDGE).contains(&edge) {
                return Err(out_of_range(name, edge, "1..=16384"));
            }
        }
        if let Some(z) = self.zoom {
            if !(z.is_finite() && (MIN_ZOOM..=MAX_ZOOM).contains(&z)) {
                return Err(out_of_range("zoom", z, "0.01..=64"));
            }
        }
        if self
            .pan
            .iter()
            .any(|p| !(p.is_finite() && p.abs() <= 4.0 * MAX_IMAGE_EDGE as f64))
        {
            let p = self.pan;
            return Err(out_of_range(
                "pan",
                format!("{},{}", p[0], p[1]),
                "pixels within ±65536",
            ));
        }
        if let Some([low, high]) = self.framing.region {
            if (0..3).any(|k| !(low[k].is_finite() && high[k].is_finite() && low[k] <= high[k])) {
                return Err(out_of_range(
                    "framing region",
                    format!("{low:?}..{high:?}"),
                    "finite voxel indices, low <= high",
                ));
            }
        }
        if !(1..=MAX_THREADS).contains(&self.threads) {
            return Err(out_of_range("threads", self.threads, "1..=256"));
        }
        if self.rotation_degrees.iter().any(|a| !a.is_finite()) {
            let r = self.rotation_degrees;
            return Err(out_of_range(
                "rotate",
                format!("{},{},{}", r[0], r[1], r[2]),
                "finite degrees",
            ));
        }
        let o = &self.orientation;
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| o[i][k] * o[j][k]).sum();
                if (dot - if i == j { 1.0 } else { 0.0 }).abs() > 1e-6 {
                    return Err(out_of_range(
                        "orientation",
                        format!("{o:?}"),
                        "an orthonormal rotation",
                    ));
                }
            }
        }
        match self.light {
            Light::View(l) | Light::Volume(l) => unit(l, "light")?,
        };
        if let Shading::Table { bits, index } = self.shading {
            IndexFormat::new(bits, self.estimator, index)?;
        }
        if self.blend != Blend::Surface {
            if self.axis_lights.is_active() {
                return Err(out_of_range(
                    "axis lights",
                    "on",
                    "off with blend composite, mip or minip (one light shades translucent frames)",
                ));
            }
            if matches!(self.shading, Shading::ExactNormals(_)) {
                return Err(out_of_range(
                    "exact normals",
                    "on",
                    "off with blend composite, mip or minip",
                ));
            }
        }
        if !(self.depth_cue.is_finite() && (0.0..=1.0).contains(&self.depth_cue)) {
            return Err(out_of_range("depth cue", self.depth_cue, "0..=1"));
        }
        if let Blend::Composite(c) = &self.blend {
            if !(c.termination.is_finite() && (0.5..=1.0).contains(&c.termination)) {
                return Err(out_of_range("termination", c.termination, "0.5..=1"));
            }
        }
        if let Some(level) = self.cpu {
            if level > CpuLevel::detect() {
                let valid = match CpuLevel::detect() {
                    CpuLevel::Scalar => "scalar (this CPU's only level)",
                    CpuLevel::Sse2 => "scalar, sse2 (this CPU's levels)",
                    CpuLevel::Avx2 => "scalar, sse2, avx2 (this CPU's levels)",
                    CpuLevel::Avx512 => "scalar, sse2, avx2, avx512",
                };
                return Err(out_of_range("cpu", level.name(), valid));
            }
        }
        self.lighting.check()
    }
}

/// How many base-image pixels a voxel offers itself to (section 3.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Footprint {
    /// The pixel its centre falls in: cells project to at most one pixel.
    One,
    /// The 2×2 pixels around its centre: cells up to two pixels across.
    Two,
}

impl Footprint {
    /// Pixels per side.
    pub fn pixels(self) -> usize {
        match self {
            Footprint::One => 1,
            Footprint::Two => 2,
        }
    }
}

/// Where the shade of each visible voxel comes from, with the table's format resolved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ShadingStage {
    /// The quantised gradient indexes a table (section 4.1, 5.1).
    Table(IndexFormat),
    /// The integer gradient normalised and lit in double precision.
    DoublePrecision,
    /// The solid's exact normal at the voxel centre (Figure 10).
    ExactNormals(Shape),
}

/// The frame's lights.
#[derive(Clone, Debug, PartialEq)]
pub enum Lights {
    /// One light at infinity with the whole lighting model (section 4.1).
    One(Lighting),
    /// Lights at infinity on the axes, diffuse only, summed over the ambient
    /// term, each blocked where the frame casts shadows (section 3.3).
    Axis(AxisLighting),
}

/// The axis lights of a frame.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisLighting {
    pub lights: Vec<AxisLight>,
    pub shadows: bool,
    pub ambient: f64,
    pub diffuse: f64,
    /// Isotropic voxels: one table serves every light, read at the light's
    /// rearranged gradient; otherwise one table per light.
    pub shared_table: bool,
    /// The lighting of each table (one, or one per light): diffuse only.
    pub tables: Vec<Lighting>,
}

impl AxisLighting {
    /// Whether some shadowing light lies on `axis`.
    pub fn shadows_on(&self, axis: usize) -> bool {
        self.shadows && self.lights.iter().any(|l| l.axis == axis)
    }
}

/// The frame's cut-aways (Figure 9). One per frame, so the size of the
/// active variant costs nothing worth a box.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cuts {
    None,
    /// Voxels in the cut regions are transparent; `grey_faces` draws the
    /// cut faces with their grey values.
    Active {
        cut: CutAway,
        grey_faces: bool,
    },
}

/// Every decision of one frame, made once before a voxel flows.
#[derive(Clone, Debug, PartialEq)]
pub struct FramePlan {
    /// The planes inserted before the stream, if any; `dims` and `spacing`
    /// are those of the grid that then streams.
    pub resample: Option<Resample>,
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    pub rotation: Rotation,
    /// Final scale, pixels per millimetre.
    pub scale: f64,
    /// Scale of the base image the voxels are projected into.
    pub base_scale: f64,
    pub base_size: [usize; 2],
    pub image_size: [usize; 2],
    pub footprint: Footprint,
    /// Base-to-final magnification (1 when the base image is the final one).
    pub magnification: f64,
    pub projection: AxonometricProjection,
    /// How a winner's stream index is recovered from its key, for a grid
    /// past 2³² voxels (`control_unit`).
    pub wide_index: Option<crate::control_unit::WideIndex>,
    /// The view's light (with `Lights::One`, the light that shades).
    pub lighting: Lighting,
    pub threshold: u8,
    pub estimator: GradientEstimator,
    /// The estimator's weights and output shift, for the voxel loops.
    pub kernel: Kernel,
    pub shading: ShadingStage,
    pub lights: Lights,
    pub cuts: Cuts,
    /// The proof that voxels with their nearer neighbours all opaque are
    /// hidden, if it holds for this view and footprint.
    pub occlusion: Option<Occlusion>,
    pub cpu: CpuLevel,
    pub threads: usize,
    /// The volume point (streamed grid's indices) the view turns about,
    /// and where it lands in the final image (pan included).
    pub pivot: [f64; 3],
    pub image_centre: [f64; 2],
    /// How rays become pixels; for the translucent and projection blends,
    /// the shear-warp geometry and the frame's tables.
    pub blend: BlendStage,
}

/// The blend of a frame, with everything its stage needs decided.
#[derive(Clone, Debug, PartialEq)]
pub enum BlendStage {
    Surface(SurfaceStage),
    Composite(Box<CompositePlan>),
    Projection(Box<ProjectionPlan>),
}

impl BlendStage {
    /// The blend's name, as `--blend` takes it.
    pub fn name(&self) -> &'static str {
        match self {
            BlendStage::Surface(_) => "surface",
            BlendStage::Composite(_) => "composite",
            BlendStage::Projection(p) => p.reduction.name(),
        }
    }
}

/// A surface frame's last stages, decided once for the frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SurfaceStage {
    /// Shading of each base pixel's winner, then magnification.
    Voxel,
    /// The output pixels' rays refined between the voxels
    /// (`sub_voxel_surface`).
    SubVoxel(SurfaceRays),
}

impl SurfaceStage {
    pub fn detail(&self) -> SurfaceDetail {
        match self {
            SurfaceStage::Voxel => SurfaceDetail::Voxel,
            SurfaceStage::SubVoxel(_) => SurfaceDetail::SubVoxel,
        }
    }
}

/// The rays of a sub-voxel surface frame, from the frame's projection
/// inverted: the grid point (voxel index units) at base-image position
/// (X, Y) and depth D (base pixels, as the projection's registers hold
/// them) is `origin + X·per_x + Y·per_y + D·per_depth`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceRays {
    pub origin: [f64; 3],
    pub per_x: [f64; 3],
    pub per_y: [f64; 3],
    pub per_depth: [f64; 3],
    /// How far in depth a point of a cell can lie from the cell's nearest
    /// corner: Σ |∂D/∂axis|. No point where the interpolated field reaches
    /// the threshold is nearer than the front voxel of some pixel within
    /// `reach` pixels, less this.
    pub margin: f64,
    /// Base pixels around a pixel whose front voxels bound its ray's
    /// search: ⌈Σ |∂X/∂axis|, Σ |∂Y/∂axis|⌉ (a cell's corner projects that
    /// near its points, and every footprint holds the corner's own pixel).
    pub reach: usize,
    /// The depth step of the march: half a voxel along every axis.
    pub step: f64,
    /// The iso-level: a voxel is opaque at value ≥ threshold, so the
    /// continuous surface is where the field crosses threshold − ½.
    pub level: f32,
}

impl SurfaceRays {
    /// The rays of `projection` (None if it cannot be inverted, which a
    /// rotation of positive spacings never is).
    pub fn of(projection: &AxonometricProjection, threshold: u8) -> Option<Self> {
        let one = ONE as f64;
        // m[out][axis] = ∂out/∂axis.
        let m: [[f64; 3]; 3] = std::array::from_fn(|out| {
            std::array::from_fn(|axis| projection.step[axis][out] as f64 / one)
        });
        let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
        if !det.is_normal() {
            return None;
        }
        // inverse[axis][out] = ∂axis/∂out.
        let c = |r: usize, k: usize| {
            let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
            let (k1, k2) = ((k + 1) % 3, (k + 2) % 3);
            m[r1][k1] * m[r2][k2] - m[r1][k2] * m[r2][k1]
        };
        let inverse: [[f64; 3]; 3] =
            std::array::from_fn(|axis| std::array::from_fn(|out| c(out, axis) / det));
        let o = projection.origin.map(|v| v as f64 / one);
        let column = |out: usize| std::array::from_fn(|axis| inverse[axis][out]);
        let origin =
            std::array::from_fn(|axis| -(0..3).map(|out| inverse[axis][out] * o[out]).sum::<f64>());
        let per_depth: [f64; 3] = column(2);
        let sum_abs = |out: usize| (0..3).map(|axis| m[out][axis].abs()).sum::<f64>();
        let largest = per_depth.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        Some(SurfaceRays {
            origin,
            per_x: column(0),
            per_y: column(1),
            per_depth,
            margin: sum_abs(2) + 1.0 / 128.0,
            reach: sum_abs(0).max(sum_abs(1)).ceil() as usize,
            step: 0.5 / largest,
            level: threshold as f32 - 0.5,
        })
    }
}

impl FramePlan {
    /// Whether the frame changes opacity or shading per voxel beyond the
    /// threshold and one light: axis lights, shadows or cut-aways.
    pub fn is_lit(&self) -> bool {
        matches!(self.lights, Lights::Axis(_)) || self.cuts != Cuts::None
    }

    /// The cut-away, when one is active.
    pub fn cut(&self) -> Option<&CutAway> {
        match &self.cuts {
            Cuts::Active { cut, .. } => Some(cut),
            Cuts::None => None,
        }
    }
}

/// Check the settings and plan a frame of `volume`.
pub fn plan(volume: &Volume, settings: &RenderSettings) -> Result<FramePlan, Error> {
    settings.check()?;
    if let Some([low, high]) = settings.framing.region {
        let dims = volume.dims();
        if (0..3).any(|k| high[k] < 0.0 || low[k] > (dims[k] - 1) as f64) {
            return Err(Error::FramingOutside { low, high, dims });
        }
    }
    // Exact normals are the solid's at the stored voxel centres: no planes
    // are inserted for them.
    let interpolation = match settings.shading {
        Shading::ExactNormals(_) => Interpolation::None,
        _ => settings.interpolation,
    };
    // The grid the slices ask for; a composite frame's runs may bound it.
    let asked = Resample::decide(interpolation, volume.dims(), volume.spacing());
    let resample = match composite_grid_budget(&settings.blend, volume, asked)? {
        u64::MAX => asked,
        budget => Resample::decide_within(interpolation, volume.dims(), volume.spacing(), budget),
    };
    let stored_spacing = volume.spacing();
    let (dims, spacing) = match resample {
        Some(r) => (r.dims(volume.dims()), r.spacing(stored_spacing)),
        None => (volume.dims(), stored_spacing),
    };
    let [width, height] = settings.image_size;
    let rotation = multiply(
        &rotation_from_degrees(settings.rotation_degrees),
        &settings.orientation,
    );
    // Zoom is in pixels per stored voxel of the finest spacing.
    let finest = stored_spacing[0]
        .min(stored_spacing[1])
        .min(stored_spacing[2]);
    let [cells_low, cells_high] = settings.framing.cells(volume.dims());
    let edges = [0, 1, 2].map(|k| (cells_high[k] - cells_low[k]) * stored_spacing[k]);
    let scale = match (settings.zoom, settings.framing.fit) {
        (Some(z), _) => z / finest,
        (None, Fit::EveryView) => {
            let e = edges;
            let diagonal = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
            0.9 * width.min(height) as f64 / diagonal
        }
        (None, Fit::ThisView) => {
            // The half-widths of the box's projection: |R| times the half edges.
            let half = [0, 1].map(|out| {
                (0..3)
                    .map(|k| rotation[out][k].abs() * edges[k] / 2.0)
                    .sum::<f64>()
            });
            (0.9 * width as f64 / (2.0 * half[0])).min(0.9 * height as f64 / (2.0 * half[1]))
        }
    };
    // The projected radius of a voxel cell is at most its half-diagonal.
    let half_diagonal = 0.5 * (spacing[0].powi(2) + spacing[1].powi(2) + spacing[2].powi(2)).sqrt();
    let cell_radius = half_diagonal * scale;
    let (footprint, base_scale, base_size) = if cell_radius <= 0.5 {
        (Footprint::One, scale, [width, height])
    } else if cell_radius <= 1.0 {
        (Footprint::Two, scale, [width, height])
    } else {
        let base_scale = 1.0 / half_diagonal;
        let m = scale / base_scale;
        (
            Footprint::Two,
            base_scale,
            [
                (width as f64 / m).ceil() as usize + 4,
                (height as f64 / m).ceil() as usize + 4,
            ],
        )
    };
    // The view turns about the framed region's centre, on the streamed grid.
    let centre = [0, 1, 2].map(|k| (cells_low[k] + cells_high[k]) / 2.0);
    let pivot = match resample {
        Some(r) => r.scale(centre),
        None => centre,
    };
    let magnification = scale / base_scale;
    let projection = AxonometricProjection::new(
        &rotation,
        spacing,
        base_scale,
        pivot,
        [
            base_size[0] as f64 / 2.0 + settings.pan[0] / magnification,
            base_size[1] as f64 / 2.0 + settings.pan[1] / magnification,
        ],
    );
    let image_centre = [
        width as f64 / 2.0 + settings.pan[0],
        height as f64 / 2.0 + settings.pan[1],
    ];
    let light = match settings.light {
        Light::View(l) => to_volume_frame(&rotation, l),
        Light::Volume(l) => l,
    };
    let viewer = to_volume_frame(&rotation, [0.0, 0.0, -1.0]);
    let lighting = Lighting::new(settings.lighting, light, viewer)?;
    let shading = match settings.shading {
        Shading::Table { bits, index } => {
            ShadingStage::Table(IndexFormat::new(bits, settings.estimator, index)?)
        }
        Shading::DoublePrecision => ShadingStage::DoublePrecision,
        Shading::ExactNormals(shape) => ShadingStage::ExactNormals(shape),
    };
    let lights = if settings.axis_lights.is_active() {
        Lights::Axis(axis_lighting(
            &settings.axis_lights,
            settings.lighting,
            spacing,
        )?)
    } else {
        Lights::One(lighting)
    };
    let cut = match resample {
        Some(r) => settings.cut_away.scaled(r.axis, r.factor as f64),
        None => settings.cut_away,
    };
    let cuts = if cut.is_active() {
        Cuts::Active {
            cut,
            grey_faces: cut.shows == CutShows::Grey,
        }
    } else {
        Cuts::None
    };
    // Sub-voxel surfaces where their stage shades what the frame asks: one
    // light, no cut-away, normals from the gradient, and a threshold above
    // 0 (at 0 every voxel is opaque, zeros too, which no level of the
    // interpolated field separates from the zeros outside the grid). Other
    // frames keep the voxel surface.
    let surface = match settings.surface {
        SurfaceDetail::SubVoxel
            if settings.threshold > 0
                && matches!(lights, Lights::One(_))
                && cuts == Cuts::None
                && !matches!(shading, ShadingStage::ExactNormals(_)) =>
        {
            SurfaceRays::of(&projection, settings.threshold)
                .map_or(SurfaceStage::Voxel, SurfaceStage::SubVoxel)
        }
        _ => SurfaceStage::Voxel,
    };
    Ok(FramePlan {
        resample,
        dims,
        spacing,
        rotation,
        scale,
        base_scale,
        base_size,
        image_size: settings.image_size,
        footprint,
        magnification,
        occlusion: Occlusion::of(&projection, footprint.pixels()),
        wide_index: crate::control_unit::WideIndex::of(&projection, dims)?,
        projection,
        lighting,
        threshold: settings.threshold,
        estimator: settings.estimator,
        kernel: settings.estimator.kernel(),
        shading,
        lights,
        cuts,
        cpu: settings.cpu.unwrap_or_else(CpuLevel::current),
        threads: settings.threads,
        blend: plan_blend(
            &settings.blend,
            // Pre-classified where the classification alone knows the
            // voxels: a cut-away's removed ones, a colour volume's colours.
            cuts != Cuts::None || volume.colour().is_some(),
            surface,
            || ShearWarp::new(&rotation, dims, spacing, scale, pivot, image_centre),
            spacing,
            settings.estimator,
            &shading,
            settings.depth_cue,
        ),
        pivot,
        image_centre,
    })
}

/// Bytes a composite frame's classified runs may take: 2 GiB (8 bytes a
/// kept voxel in [`crate::runs`], and as much again while a slab's are
/// regrouped into the frame's rows).
pub const MAX_RUN_BYTES: u64 = 1 << 31;

/// The most grid voxels a composite frame may stream so that its runs stay
/// within [`MAX_RUN_BYTES`]: the runs keep the voxels at least the least
/// grey with opacity (less one, pre-integrated), a fraction of the stored
/// volume's the inserted planes keep too. Counted (a histogram pass) only
/// when the grid the slices ask for (`asked`, else the stored one) could
/// pass the budget; a stored volume already past it is refused. `u64::MAX`:
/// no bound.
fn composite_grid_budget(
    blend: &Blend,
    volume: &Volume,
    asked: Option<Resample>,
) -> Result<u64, Error> {
    const RUN_VOXEL_BYTES: u64 = 16;
    let Blend::Composite(c) = blend else {
        return Ok(u64::MAX);
    };
    let stored = volume.voxel_count() as u64;
    let most = MAX_RUN_BYTES / RUN_VOXEL_BYTES;
    let grid = match asked {
        Some(r) => r.dims(volume.dims()).iter().map(|&d| d as u64).product(),
        None => stored,
    };
    if grid <= most {
        return Ok(u64::MAX);
    }
    let opacity = c.transfer.opacity_table();
    let Some(least) = (0..256).find(|&g| opacity[g] > 0.0) else {
        return Ok(u64::MAX);
    };
    let least = match c.integration {
        Integration::PreIntegrated => least.saturating_sub(1),
        Integration::PreClassified => least,
    };
    let kept: u64 = volume.histogram()[least..].iter().sum();
    if kept > most {
        return Err(Error::OutOfRange {
            name: "composite",
            value: format!("{kept} voxels with opacity (16 bytes each as runs)"),
            range:
                "at most 2^27 voxels with opacity (2 GiB of runs): raise the opacity ramp's start",
        });
    }
    // The grid's voxels scale as the kept ones do.
    Ok(((most as f64) * stored as f64 / kept.max(1) as f64) as u64)
}

/// The blend stage for a frame's settings; `geometry` makes the frame's
/// shear-warp factorisation (only a translucent or projection blend asks).
#[allow(clippy::too_many_arguments)]
fn plan_blend(
    blend: &Blend,
    pre_classified: bool,
    surface: SurfaceStage,
    geometry: impl Fn() -> ShearWarp,
    spacing: [f64; 3],
    estimator: GradientEstimator,
    shading: &ShadingStage,
    depth_cue: f32,
) -> BlendStage {
    let projection = |reduction: Reduction, colour: &crate::transfer_function::ColourMap| {
        let shear_warp = geometry();
        ProjectionPlan {
            shear_warp,
            density: shear_warp.output_density(),
            reduction,
            colour: colour.table(),
            grey: colour.is_grey(),
            // The depth cue is MIP's alone.
            depth_cue: if reduction == Reduction::Maximum {
                depth_cue
            } else {
                0.0
            },
        }
    };
    match blend {
        Blend::Surface => BlendStage::Surface(surface),
        Blend::Projection(r, c) => BlendStage::Projection(Box::new(projection(*r, c))),
        Blend::Composite(c) => {
            let shear_warp = geometry();
            let opacity = c.transfer.opacity_table();
            let gain = 2.0 * estimator.max_magnitude() as f64 / 255.0;
            // The voxels' shades: through a table of at most
            // TRANSLUCENT_TABLE_BITS a component (a composite frame shades
            // every voxel, so its table is built whole), else in double
            // precision.
            let normals = match shading {
                ShadingStage::Table(format) => Normals::Table(
                    IndexFormat::new(
                        format.bits.min(TRANSLUCENT_TABLE_BITS),
                        estimator,
                        format.index,
                    )
                    .unwrap_or(*format),
                ),
                _ => Normals::Double,
            };
            let least = (0..=255u8).find(|&g| opacity[g as usize] > 0.0);
            let colour = c.transfer.colour.table();
            // Pre-integrated where the grid is what the frame shows.
            let pre_integration = (c.integration == Integration::PreIntegrated && !pre_classified)
                .then(|| Box::new(PreIntegration::new(&opacity, &colour)));
            let (least_translucent, base) = match (&pre_integration, least) {
                // Every voxel a segment with opacity can touch, factor 1.
                (Some(_), Some(least)) => {
                    let least = least.saturating_sub(1);
                    let full = CORRECTION_STEPS as u16;
                    (
                        Some(least),
                        std::array::from_fn(|g| if g >= least as usize { full } else { 0 }),
                    )
                }
                _ => (
                    least,
                    std::array::from_fn(|g| {
                        round_base(opacity[g].clamp(0.0, 1.0) * CORRECTION_STEPS as f32)
                    }),
                ),
            };
            BlendStage::Composite(Box::new(CompositePlan {
                shear_warp,
                normals,
                opacity,
                least_translucent,
                base,
                correction: shear_warp.sample_mm as f32,
                colour,
                grey: c.transfer.colour.is_grey(),
                gradient: c.transfer.gradient,
                gradient_scale: spacing.map(|s| gain * s),
                termination: c.termination,
                background: c.background,
                density: match &pre_integration {
                    // The warp's pixels per intermediate pixel, whole.
                    Some(_) => shear_warp.output_density(),
                    None => 1,
                },
                pre_integration,
            }))
        }
    }
}

fn axis_lighting(
    axis: &AxisLights,
    model: LightingModel,
    spacing: [f64; 3],
) -> Result<AxisLighting, Error> {
    let lights: Vec<AxisLight> = axis.lights().collect();
    let shared_table = spacing[0] == spacing[1] && spacing[1] == spacing[2];
    // Normalised so the lights' sum never exceeds one light's: a unit
    // normal n meets at most one of the two lights on an axis, and the
    // lit terms sum to Σ|n_axis| ≤ √m over the m axes that carry a light,
    // so each light gives diffuse / √m (one light, or two opposed ones, is
    // unchanged).
    let axes = (0..3)
        .filter(|&a| lights.iter().any(|l| l.axis == a))
        .count()
        .max(1);
    let diffuse = model.diffuse / (axes as f64).sqrt();
    let diffuse_only = LightingModel {
        ambient: 0.0,
        specular: 0.0,
        diffuse,
        ..model
    };
    let directions: Vec<[f64; 3]> = if shared_table {
        vec![[0.0, 0.0, -1.0]]
    } else {
        lights.iter().map(|l| l.direction()).collect()
    };
    let tables = directions
        .into_iter()
        .map(|d| Lighting::new(diffuse_only, d, d))
        .collect::<Result<_, _>>()?;
    Ok(AxisLighting {
        shadows: axis.shadows,
        lights,
        ambient: model.ambient,
        diffuse,
        shared_table,
        tables,
    })
}
