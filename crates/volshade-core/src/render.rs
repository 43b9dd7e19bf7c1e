//! The whole pipeline for one frame: check, plan, stream, merge, magnify.
//!
//! ```text
//! Volume ─▶ plane_buffer ─▶ gradient_calculator ─▶ shading_table ─┐
//!   (slab per                (cubic window)          (index, read) ├─▶ control_unit ─▶ image_resampling ─▶ Frame
//!    processing element) ─▶ axonometric_projection ───────────────┘    (depth merge)     (final 2-D step)
//! ```
//!
//! Everything configurable is decided here, once per frame, before a voxel
//! flows: the settings are checked ([`RenderSettings::check`]), the view is
//! planned ([`plan`]: scale, base image, footprint, lighting), and one
//! specialised loop is picked by estimator, footprint and shading stage
//! (const generics and a private trait used only for static dispatch, never
//! as a trait object). The loops branch only on data (is this voxel opaque?).
//!
//! Two orders give the same bytes ([`PipelineOrder`]): the paper's, every
//! opaque voxel shaded as it streams (`render_slab`, `render_slab_lit`, the
//! reference), and the default, visibility first (`deferred_shading`): keys
//! for the opaque voxels a per-frame proof cannot rule out, then one shade
//! per covered pixel from a shading table filled on demand. Frames with axis
//! lights or cut-aways use `lit_path`'s version of either order.
//!
//! Threads are the paper's processing elements: the planes are cut into as
//! many slabs as threads, each slab is streamed through its own plane buffer
//! (reading one border plane each side) into its own depth image, and the
//! images are merged by visibility key. The bytes do not depend on the thread
//! count (see `control_unit`).

use crate::axonometric_projection::{
    advance, multiply, rotation_from_degrees, to_volume_frame, AxonometricProjection, Rotation,
    IDENTITY,
};
use crate::control_unit::DepthImage;
use crate::cut_away::{CutAway, CutShows};
use crate::error::{out_of_range, Error};
use crate::gradient_calculator::{GradientEstimator, CENTRAL, CUBIC, SOBEL, ZUCKER_HUMMEL};
use crate::image_resampling::{magnify_on, CoveredImage};
use crate::lighting::{unit, Lighting, LightingModel};
use crate::lights_and_shadows::{in_shadow, AxisLight, AxisLights, ColumnExtents, PlaneExtents};
use crate::plane_buffer::{stream_slab, stream_slab_cut};
use crate::shading_table::{IndexFormat, LazyShadingTable, ShadingTable, TableIndex};
use crate::volume::Volume;
use crate::voxeliser::Shape;
use std::ops::Range;
use std::time::Instant;

/// The one table of specialisations: call `$loop::<ESTIMATOR, FOOTPRINT, $shader>`
/// for the frame's estimator and footprint, so that the voxel loop itself
/// never branches on either. Both voxel loops (plain and lit) use it.
macro_rules! specialised {
    ($estimator:expr, $footprint:expr, $loop:ident::<$shader:ty>($($arg:expr),* $(,)?)) => {
        match ($estimator, $footprint) {
            (CENTRAL, 1) => $loop::<CENTRAL, 1, $shader>($($arg),*),
            (CENTRAL, _) => $loop::<CENTRAL, 2, $shader>($($arg),*),
            (CUBIC, 1) => $loop::<CUBIC, 1, $shader>($($arg),*),
            (CUBIC, _) => $loop::<CUBIC, 2, $shader>($($arg),*),
            (SOBEL, 1) => $loop::<SOBEL, 1, $shader>($($arg),*),
            (SOBEL, _) => $loop::<SOBEL, 2, $shader>($($arg),*),
            (ZUCKER_HUMMEL, 1) => $loop::<ZUCKER_HUMMEL, 1, $shader>($($arg),*),
            _ => $loop::<ZUCKER_HUMMEL, 2, $shader>($($arg),*),
        }
    };
}

/// Bind `$stage` to the frame's shading stage (table with msb or
/// block-float index, double precision, exact normals) and evaluate `$body`
/// with it: the one place the stage is chosen, for both pipeline orders.
macro_rules! with_shade_stage {
    ($settings:expr, $plan:expr, $table:expr, $volume:expr, |$stage:ident| $body:expr) => {{
        let spacing = $volume.spacing();
        let lighting = $plan.lighting;
        match ($settings.shading, $table) {
            (Shading::Table { index, .. }, Some(table)) => match index {
                TableIndex::MostSignificantBits => {
                    let $stage = &TableStage::<false>(table);
                    $body
                }
                TableIndex::BlockFloatingPoint => {
                    let $stage = &TableStage::<true>(table);
                    $body
                }
            },
            (Shading::ExactNormals(shape), _) => {
                let $stage = &ExactNormalStage {
                    lighting,
                    spacing,
                    shape,
                };
                $body
            }
            _ => {
                let $stage = &DoublePrecisionStage { lighting, spacing };
                $body
            }
        }
    }};
}

/// As [`with_shade_stage!`], with the table filled on demand
/// ([`LazyShadingTable`]): the stage of the visibility-first order, which
/// reads the table only for each pixel's winner. One stage per thread.
macro_rules! with_lazy_shade_stage {
    ($settings:expr, $plan:expr, $volume:expr, |$stage:ident| $body:expr) => {{
        let spacing = $volume.spacing();
        let lighting = $plan.lighting;
        match $settings.shading {
            Shading::Table { bits, index } => {
                let format = IndexFormat::new(bits, $settings.estimator, index)
                    .expect("the check pass accepted the table size");
                let table =
                    std::cell::RefCell::new(LazyShadingTable::new(format, &lighting, spacing));
                match index {
                    TableIndex::MostSignificantBits => {
                        let $stage = &LazyTableStage::<false>(table);
                        $body
                    }
                    TableIndex::BlockFloatingPoint => {
                        let $stage = &LazyTableStage::<true>(table);
                        $body
                    }
                }
            }
            Shading::ExactNormals(shape) => {
                let $stage = &ExactNormalStage {
                    lighting,
                    spacing,
                    shape,
                };
                $body
            }
            Shading::DoublePrecision => {
                let $stage = &DoublePrecisionStage { lighting, spacing };
                $body
            }
        }
    }};
}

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
    /// Pixels per voxel of the finest spacing; `None` fits the volume's
    /// bounding box diagonal into 90% of the smaller image edge.
    pub zoom: Option<f64>,
    /// Image width and height in pixels, 1..=16384 each.
    pub image_size: [usize; 2],
    /// Direction toward the light in the volume's frame; `None` is a light
    /// from the viewer's upper left that turns with the view.
    pub light: Option<[f64; 3]>,
    pub lighting: LightingModel,
    /// Lights at infinity on the axes, with or without shadows (section
    /// 3.3). When any is on, they replace `light` and are diffuse only.
    pub axis_lights: AxisLights,
    /// Transparent regions and what their faces show (Figure 9).
    pub cut_away: CutAway,
    /// Processing elements (threads), 1..=256. Does not change the image.
    pub threads: usize,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            estimator: GradientEstimator::Cubic,
            shading: Shading::Table {
                bits: 7,
                index: TableIndex::BlockFloatingPoint,
            },
            threshold: 128,
            rotation_degrees: [0.0; 3],
            orientation: IDENTITY,
            zoom: None,
            image_size: [512, 512],
            light: None,
            lighting: LightingModel::default(),
            axis_lights: AxisLights::default(),
            cut_away: CutAway::default(),
            threads: 1,
        }
    }
}

/// The default light, in the view frame: from the upper left, toward the viewer.
pub const DEFAULT_VIEW_LIGHT: [f64; 3] = [-0.4, -0.5, -1.0];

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
        if let Some(l) = self.light {
            unit(l, "light")?;
        }
        if let Shading::Table { bits, index } = self.shading {
            IndexFormat::new(bits, self.estimator, index)?;
        }
        self.lighting.check()
    }
}

/// Decisions made once per frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FramePlan {
    pub rotation: Rotation,
    /// Final scale, pixels per millimetre.
    pub scale: f64,
    /// Scale of the base image the voxels are projected into.
    pub base_scale: f64,
    pub base_size: [usize; 2],
    /// 1 or 2: pixels per side each voxel offers itself to.
    pub footprint: usize,
    /// Base-to-final magnification (1 when the base image is the final one).
    pub magnification: f64,
    pub projection: AxonometricProjection,
    pub lighting: Lighting,
}

/// Plan a frame: scale, base image, footprint and lighting.
pub fn plan(volume: &Volume, settings: &RenderSettings) -> Result<FramePlan, Error> {
    settings.check()?;
    let dims = volume.dims();
    let spacing = volume.spacing();
    let [width, height] = settings.image_size;
    let rotation = multiply(
        &rotation_from_degrees(settings.rotation_degrees),
        &settings.orientation,
    );
    let finest = spacing[0].min(spacing[1]).min(spacing[2]);
    let scale = match settings.zoom {
        Some(z) => z / finest,
        None => {
            let e = volume.physical_extent();
            let diagonal = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
            0.9 * width.min(height) as f64 / diagonal
        }
    };
    // The projected radius of a voxel cell is at most its half-diagonal.
    let half_diagonal = 0.5 * (spacing[0].powi(2) + spacing[1].powi(2) + spacing[2].powi(2)).sqrt();
    let cell_radius = half_diagonal * scale;
    let (footprint, base_scale, base_size) = if cell_radius <= 0.5 {
        (1, scale, [width, height])
    } else if cell_radius <= 1.0 {
        (2, scale, [width, height])
    } else {
        let base_scale = 1.0 / half_diagonal;
        let m = scale / base_scale;
        (
            2,
            base_scale,
            [
                (width as f64 / m).ceil() as usize + 4,
                (height as f64 / m).ceil() as usize + 4,
            ],
        )
    };
    let pivot = dims.map(|n| (n as f64 - 1.0) / 2.0);
    let projection = AxonometricProjection::new(
        &rotation,
        spacing,
        base_scale,
        pivot,
        [base_size[0] as f64 / 2.0, base_size[1] as f64 / 2.0],
    );
    let light = settings
        .light
        .unwrap_or_else(|| to_volume_frame(&rotation, DEFAULT_VIEW_LIGHT));
    let viewer = to_volume_frame(&rotation, [0.0, 0.0, -1.0]);
    let lighting = Lighting::new(settings.lighting, light, viewer)?;
    Ok(FramePlan {
        rotation,
        scale,
        base_scale,
        base_size,
        footprint,
        magnification: scale / base_scale,
        projection,
        lighting,
    })
}

/// Wall-clock milliseconds spent in each stage of one frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimings {
    /// Filling the shading table.
    pub shading_table_ms: f64,
    /// Streaming: gradient, shade, projection and visibility, all slabs.
    pub pipeline_ms: f64,
    /// Merging the processing elements' depth images.
    pub merge_ms: f64,
    /// Visibility-first order: gradient and shade of each pixel's winner.
    pub shading_ms: f64,
    /// The final 2-D magnification.
    pub resampling_ms: f64,
}

/// One rendered frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    pub image: CoveredImage,
    pub plan: FramePlan,
    pub timings: StageTimings,
}

impl Frame {
    /// Pixels some voxel reached.
    pub fn covered_pixels(&self) -> usize {
        self.image.covered.iter().filter(|&&c| c).count()
    }
}

/// The order in which a frame's opaque voxels are shaded and tested. Both
/// give the same bytes (see `deferred_shading`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PipelineOrder {
    /// The paper's: every opaque voxel is shaded as it streams, then depth tested.
    ShadeEveryVoxel,
    /// Depth test every opaque voxel first, then shade only each pixel's winner.
    VisibilityFirst,
}

/// Render one frame of `volume` (visibility first, the fast order).
pub fn render(volume: &Volume, settings: &RenderSettings) -> Result<Frame, Error> {
    render_in_order(volume, settings, PipelineOrder::VisibilityFirst)
}

/// Render one frame in the given order (the same bytes either way). Frames
/// with axis lights or cut-aways take the lit path's version of the order.
pub fn render_in_order(
    volume: &Volume,
    settings: &RenderSettings,
    order: PipelineOrder,
) -> Result<Frame, Error> {
    let plan = plan(volume, settings)?;
    let mut timings = StageTimings::default();
    let threads = settings.threads.min(volume.dims()[2]);

    let started = Instant::now();
    // Axis lights use their own diffuse table (see LitFrame).
    let lit_frame = settings.axis_lights.is_active() || settings.cut_away.is_active();
    let visibility_first_order = order == PipelineOrder::VisibilityFirst;
    // The full table: the per-voxel orders read it for every voxel; the
    // visibility-first plain path fills its own on demand.
    let table = match settings.shading {
        Shading::Table { bits, index }
            if !settings.axis_lights.is_active() && (!visibility_first_order || lit_frame) =>
        {
            let format = IndexFormat::new(bits, settings.estimator, index)?;
            Some(ShadingTable::build(
                format,
                &plan.lighting,
                volume.spacing(),
                settings.threads,
            ))
        }
        _ => None,
    };
    let lit = if settings.axis_lights.is_active() || settings.cut_away.is_active() {
        Some(LitFrame::prepare(volume, settings)?)
    } else {
        None
    };
    timings.shading_table_ms = ms(started);

    let slabs = slab_ranges(volume.dims()[2], threads);
    let base = if let (true, Some(lit)) = (visibility_first_order, lit.as_ref()) {
        lit_path::lit_visibility_first(
            volume,
            settings,
            &plan,
            table.as_ref(),
            lit,
            &slabs,
            &mut timings,
        )
    } else if visibility_first_order {
        visibility_first(volume, settings, &plan, &slabs, &mut timings)
    } else {
        shade_every_voxel(
            volume,
            settings,
            &plan,
            table.as_ref(),
            lit.as_ref(),
            &slabs,
            &mut timings,
        )
    };

    let started = Instant::now();
    let [width, height] = settings.image_size;
    let image = if plan.base_size == settings.image_size {
        base
    } else {
        magnify_on(&base, width, height, plan.magnification, settings.threads)
    };
    timings.resampling_ms = ms(started);
    Ok(Frame {
        image,
        plan,
        timings,
    })
}

/// The visibility-first order: keys per slab, merged, then one shade per covered pixel.
fn visibility_first(
    volume: &Volume,
    settings: &RenderSettings,
    plan: &FramePlan,
    slabs: &[Range<usize>],
    timings: &mut StageTimings,
) -> CoveredImage {
    use deferred_shading::{merge_keys, shading_pass, visibility_pass};
    let started = Instant::now();
    let level = crate::simd::CpuLevel::current();
    let bw = plan.base_size[0];
    let key_images: Vec<Vec<u64>> = on_processing_elements(slabs, |planes| {
        visibility_pass(
            volume,
            planes,
            settings.threshold,
            &plan.projection,
            plan.footprint,
            plan.base_size,
            level,
        )
    });
    timings.pipeline_ms = ms(started);

    let started = Instant::now();
    let keys = merge_keys(key_images);
    timings.merge_ms = ms(started);

    let started = Instant::now();
    let estimator = settings.estimator.id();
    let image = shade_in_bands(&keys, plan.base_size, slabs.len(), |keys, shades| {
        with_lazy_shade_stage!(settings, plan, volume, |stage| shading_pass(
            volume, estimator, stage, keys, shades, bw
        ))
    });
    timings.shading_ms = ms(started);
    image
}

/// The paper's order: every opaque voxel shaded as it streams, depth images merged.
fn shade_every_voxel(
    volume: &Volume,
    settings: &RenderSettings,
    plan: &FramePlan,
    table: Option<&ShadingTable>,
    lit: Option<&LitFrame>,
    slabs: &[Range<usize>],
    timings: &mut StageTimings,
) -> CoveredImage {
    let started = Instant::now();
    let [bw, bh] = plan.base_size;
    let images: Vec<DepthImage> = on_processing_elements(slabs, |planes| {
        let mut image = DepthImage::new(bw, bh);
        match lit {
            Some(lit) => render_slab_lit(volume, planes, settings, plan, table, lit, &mut image),
            None => render_slab(volume, planes, settings, plan, table, &mut image),
        }
        image
    });
    timings.pipeline_ms = ms(started);

    let started = Instant::now();
    let mut images = images.into_iter();
    let mut merged = images.next().unwrap_or_else(|| DepthImage::new(bw, bh));
    for image in images {
        merged.merge(&image);
    }
    let base = CoveredImage {
        width: bw,
        height: bh,
        covered: (0..bw * bh).map(|i| merged.is_covered(i)).collect(),
        pixels: merged.shades().to_vec(),
    };
    timings.merge_ms = ms(started);
    base
}

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// Run `element` once per range, each on its own thread (the paper's
/// processing elements; one range runs on the calling thread), and return
/// the results in range order.
pub(crate) fn on_processing_elements<R: Send>(
    ranges: &[Range<usize>],
    element: impl Fn(Range<usize>) -> R + Sync,
) -> Vec<R> {
    if let [only] = ranges {
        return vec![element(only.clone())];
    }
    std::thread::scope(|scope| {
        let handles: Vec<_> = ranges
            .iter()
            .map(|range| {
                let (range, element) = (range.clone(), &element);
                scope.spawn(move || element(range))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a processing element panicked"))
            .collect()
    })
}

/// The shading pass's frame: the base image of `keys` (`width × height`),
/// its rows cut into one band per thread, `shade_band(keys, shades)` run on
/// each band on its own thread, coverage read from the keys.
pub(crate) fn shade_in_bands(
    keys: &[u64],
    [width, height]: [usize; 2],
    threads: usize,
    shade_band: impl Fn(&[u64], &mut [u8]) + Sync,
) -> CoveredImage {
    let mut shades = vec![0u8; width * height];
    let band = (height.div_ceil(threads.max(1)) * width).max(1);
    if threads <= 1 {
        shade_band(keys, &mut shades);
    } else {
        std::thread::scope(|scope| {
            for (shades, keys) in shades.chunks_mut(band).zip(keys.chunks(band)) {
                let shade_band = &shade_band;
                scope.spawn(move || shade_band(keys, shades));
            }
        });
    }
    CoveredImage {
        width,
        height,
        covered: keys
            .iter()
            .map(|&k| k != crate::control_unit::EMPTY)
            .collect(),
        pixels: shades,
    }
}

/// Cut `planes` planes into `slabs` contiguous ranges of near-equal size.
pub fn slab_ranges(planes: usize, slabs: usize) -> Vec<Range<usize>> {
    let slabs = slabs.clamp(1, planes.max(1));
    (0..slabs)
        .map(|s| (s * planes / slabs)..((s + 1) * planes / slabs))
        .collect()
}

/// One processing element: stream `planes` of the volume into `image`.
/// Public so that tests and the hardware model can render any slab.
pub fn render_slab(
    volume: &Volume,
    planes: Range<usize>,
    settings: &RenderSettings,
    plan: &FramePlan,
    table: Option<&ShadingTable>,
    image: &mut DepthImage,
) {
    with_shade_stage!(settings, plan, table, volume, |stage| dispatch(
        volume, planes, settings, plan, stage, image
    ))
}

/// The shading stage's per-voxel work, chosen once per frame. A private
/// trait for static dispatch only: each implementation gives its own
/// monomorphised voxel loop.
trait ShadeStage {
    fn shade(&self, gradient: [i32; 3], voxel: [usize; 3]) -> u8;
}

struct TableStage<'a, const BLOCK_FLOAT: bool>(&'a ShadingTable);

impl<const BLOCK_FLOAT: bool> ShadeStage for TableStage<'_, BLOCK_FLOAT> {
    #[inline(always)]
    fn shade(&self, g: [i32; 3], _: [usize; 3]) -> u8 {
        let format = self.0.format();
        let index = if BLOCK_FLOAT {
            format.index_block_float(g)
        } else {
            format.index_msb(g)
        };
        self.0.shade(index)
    }
}

/// The table stage with the table filled on demand (visibility-first order).
struct LazyTableStage<'a, const BLOCK_FLOAT: bool>(std::cell::RefCell<LazyShadingTable<'a>>);

impl<const BLOCK_FLOAT: bool> ShadeStage for LazyTableStage<'_, BLOCK_FLOAT> {
    #[inline(always)]
    fn shade(&self, g: [i32; 3], _: [usize; 3]) -> u8 {
        let mut table = self.0.borrow_mut();
        let format = table.format();
        let index = if BLOCK_FLOAT {
            format.index_block_float(g)
        } else {
            format.index_msb(g)
        };
        table.shade(index)
    }
}

struct DoublePrecisionStage {
    lighting: Lighting,
    spacing: [f64; 3],
}

impl ShadeStage for DoublePrecisionStage {
    #[inline(always)]
    fn shade(&self, g: [i32; 3], _: [usize; 3]) -> u8 {
        self.lighting
            .shade_gradient(g.map(|v| v as f64), self.spacing)
    }
}

struct ExactNormalStage {
    lighting: Lighting,
    spacing: [f64; 3],
    shape: Shape,
}

impl ShadeStage for ExactNormalStage {
    #[inline(always)]
    fn shade(&self, _: [i32; 3], [x, y, z]: [usize; 3]) -> u8 {
        let n = self.shape.normal([x as f64, y as f64, z as f64]);
        self.lighting.shade_index_normal(n, self.spacing)
    }
}

fn dispatch<S: ShadeStage>(
    volume: &Volume,
    planes: Range<usize>,
    settings: &RenderSettings,
    plan: &FramePlan,
    stage: &S,
    image: &mut DepthImage,
) {
    let t = settings.threshold;
    let p = &plan.projection;
    specialised!(
        settings.estimator.id(),
        plan.footprint,
        voxel_loop::<S>(volume, planes, t, p, stage, image)
    )
}

/// The specialised voxel loop: for every opaque voxel of the slab, gradient,
/// shade, incremental projection and visibility.
fn voxel_loop<const ESTIMATOR: u8, const FOOTPRINT: usize, S: ShadeStage>(
    volume: &Volume,
    planes: Range<usize>,
    threshold: u8,
    projection: &AxonometricProjection,
    stage: &S,
    image: &mut DepthImage,
) {
    let [nx, ny, _] = volume.dims();
    let [step_x, step_y, step_z] = projection.step;
    let mut plane_start = projection.at(0, 0, planes.start);
    stream_slab(volume, planes, |z, window| {
        let mut line_start = plane_start;
        for y in 0..ny {
            let row = window.centre_row(y);
            let first = window.padded_index(0, y);
            let stream_base = nx * (y + ny * z);
            let mut position = line_start;
            for (x, &grey) in row.iter().enumerate() {
                if grey >= threshold {
                    let gradient = window.gradient::<ESTIMATOR>(first + x);
                    let shade = stage.shade(gradient, [x, y, z]);
                    let key = crate::control_unit::visibility_key(position[2], stream_base + x);
                    image.splat::<FOOTPRINT>(position[0], position[1], key, shade);
                }
                advance(&mut position, &step_x);
            }
            advance(&mut line_start, &step_y);
        }
        advance(&mut plane_start, &step_z);
    });
}

mod classified_volume;
mod deferred_shading;
mod lit_path;
pub use classified_volume::ClassifiedVolume;
pub use lit_path::{render_slab_lit, LitFrame};

#[cfg(test)]
mod tests;
