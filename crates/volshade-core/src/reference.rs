//! The paper's order, kept as the reference the pipeline is held to.
//!
//! Section 3's processing element shades *every* opaque voxel as it streams
//! through the plane buffer, and its control unit keeps, per pixel, the
//! nearest one so far: gradient from the cubic window, shade, projection
//! by the incremental adders (`advance`, the rotation subsystem's own
//! arithmetic), depth test — one voxel after another, each slab into its
//! own depth image, the images merged at the end. This module does exactly
//! that, simply and slowly: no classification masks, no occlusion proof,
//! no deferred shading, one shade per opaque voxel.
//!
//! Its shading is its own too, the equations written out once per voxel:
//! the full shading table (`ShadingTable::build`) read at
//! `IndexFormat::index_of`, or `Lighting` in double precision, the axis
//! lights summed as section 3.3 says. Nothing of the pipeline's `Shader`
//! dispatch is shared, so a wrong decision there shows as a difference.
//!
//! It is not a product path. Tests hold [`crate::render::render`] and
//! static mode equal to it byte for byte over the test matrix, and `volshade
//! bench --paper-order` times it to show what the pipeline's order saves.

use crate::axonometric_projection::advance;
use crate::control_unit::DepthImage;
use crate::error::Error;
use crate::frame_plan::ShadingStage;
use crate::frame_plan::{plan, Cuts, Footprint, FramePlan, Lights, RenderSettings};
use crate::gradient_calculator::stream_slab_for;
use crate::image_resampling::CoveredImage;
use crate::lights_and_shadows::{in_shadow, ColumnExtents, PlaneExtents};
use crate::processing_elements::{self, slab_ranges};
use crate::render::{finish, Frame, StageTimings};
use crate::shading_table::ShadingTable;
use crate::volume::Volume;
use std::ops::Range;

/// Render one frame in the paper's order: a slab per processing element,
/// each into its own depth image, merged by depth.
pub fn render(volume: &Volume, settings: &RenderSettings) -> Result<Frame, Error> {
    let started = std::time::Instant::now();
    let plan = plan(volume, settings)?;
    // The paper's order on the stream the plane interpolator delivers.
    let grid = match plan.resample {
        Some(r) => Some(r.apply(volume, plan.threads)?),
        None => None,
    };
    let volume = grid.as_ref().unwrap_or(volume);
    let columns = column_extents(volume, &plan);
    let [bw, bh] = plan.base_size;
    let slabs = slab_ranges(plan.dims[2], plan.threads);
    let images = processing_elements::map(plan.threads, &slabs, |planes| {
        element(volume, &plan, planes, &columns)
    });
    let mut merged = DepthImage::new(bw, bh);
    for image in &images {
        merged.merge(image);
    }
    let base = CoveredImage {
        width: bw,
        height: bh,
        covered: (0..bw * bh).map(|i| merged.is_covered(i)).collect(),
        pixels: merged.shades().to_vec(),
    };
    let image = finish(&plan, base);
    let timings = StageTimings {
        visibility_ms: started.elapsed().as_secs_f64() * 1e3,
        ..StageTimings::default()
    };
    Ok(Frame {
        image,
        colour: None,
        plan,
        timings,
    })
}

/// One processing element: stream `planes` of the (cut) volume and offer
/// every drawn voxel's shade to its footprint.
pub fn element(
    volume: &Volume,
    plan: &FramePlan,
    planes: Range<usize>,
    columns: &ColumnExtents,
) -> DepthImage {
    let dims = volume.dims();
    let [nx, ny, _] = dims;
    let [bw, bh] = plan.base_size;
    let mut image = DepthImage::new(bw, bh);
    let shading = Shading::new(plan);
    let (cut, grey_faces) = match &plan.cuts {
        Cuts::Active { cut, grey_faces } => (Some(cut), *grey_faces),
        Cuts::None => (None, false),
    };
    let (lights, lines, rows) = match &plan.lights {
        Lights::Axis(a) if a.shadows => (&a.lights[..], a.shadows_on(0), a.shadows_on(1)),
        _ => (&[][..], false, false),
    };
    let mut extents = PlaneExtents::default();
    let mut faces = Vec::new();
    let [step_x, step_y, step_z] = plan.projection.step;
    let mut plane_start = plan.projection.at(0, 0, planes.start);
    stream_slab_for(plan.estimator, volume, planes, cut, |z, window| {
        extents.compute(
            |y| window.centre_row(y),
            [nx, ny],
            plan.threshold,
            lines,
            rows,
        );
        if let (Some(cut), true) = (cut, grey_faces) {
            cut.face_masks(z, dims, &mut faces);
        }
        let mut line_start = plane_start;
        for y in 0..ny {
            let row = window.centre_row(y);
            let mut position = line_start;
            for (x, &grey) in row.iter().enumerate() {
                let removed = cut.is_some_and(|c| c.removes(x, y, z));
                let face = grey_faces
                    && cut.is_some_and(|c| grey >= c.grey_floor)
                    && faces[nx.div_ceil(64) * y + x / 64] >> (x % 64) & 1 == 1;
                if !removed && (face || grey >= plan.threshold) {
                    let shade = if face {
                        grey
                    } else {
                        let gradient = window.gradient(plan.estimator, &plan.kernel, x, y);
                        let mut shadowed = 0u8;
                        for (k, &light) in lights.iter().enumerate() {
                            if in_shadow(light, [x, y, z], nx, &extents, columns) {
                                shadowed |= 1 << k;
                            }
                        }
                        shading.shade(plan, gradient, [x, y, z], shadowed)
                    };
                    let key =
                        crate::control_unit::visibility_key(position[2], x + nx * (y + ny * z));
                    match plan.footprint {
                        Footprint::One => image.splat::<1>(position[0], position[1], key, shade),
                        Footprint::Two => image.splat::<2>(position[0], position[1], key, shade),
                    }
                }
                advance(&mut position, &step_x);
            }
            advance(&mut line_start, &step_y);
        }
        advance(&mut plane_start, &step_z);
    });
    image
}

/// The ±z shadow extents from the cut volume's grey values, one voxel at a time.
pub fn column_extents(volume: &Volume, plan: &FramePlan) -> ColumnExtents {
    match &plan.lights {
        Lights::Axis(a) if a.shadows_on(2) => {
            let nx = plan.dims[0];
            ColumnExtents::compute(plan.dims, 1, |z, y, row| {
                for (x, o) in row.iter_mut().enumerate() {
                    let removed = plan.cut().is_some_and(|c| c.removes(x, y, z));
                    *o = !removed && volume.plane(z)[x + nx * y] >= plan.threshold;
                }
            })
        }
        _ => ColumnExtents::default(),
    }
}

/// The reference's shading: full tables, built before the voxels flow.
struct Shading {
    /// One table for the view's light, or the axis lights' tables.
    tables: Vec<ShadingTable>,
}

impl Shading {
    fn new(plan: &FramePlan) -> Self {
        let ShadingStage::Table(format) = plan.shading else {
            return Shading { tables: Vec::new() };
        };
        let lightings: Vec<_> = match &plan.lights {
            Lights::One(l) => vec![*l],
            Lights::Axis(a) => a.tables.clone(),
        };
        Shading {
            tables: lightings
                .iter()
                .map(|l| ShadingTable::build(format, l, plan.spacing, 1))
                .collect(),
        }
    }

    fn shade(&self, plan: &FramePlan, g: [i32; 3], [x, y, z]: [usize; 3], shadowed: u8) -> u8 {
        let spacing = plan.spacing;
        let exact = match plan.shading {
            ShadingStage::ExactNormals(shape) => Some(shape.normal([x as f64, y as f64, z as f64])),
            _ => None,
        };
        let read = |t: &ShadingTable, g: [i32; 3]| t.shade(t.format().index_of(g));
        match &plan.lights {
            Lights::One(lighting) => match (plan.shading, exact) {
                (ShadingStage::Table(_), _) => read(&self.tables[0], g),
                (_, Some(n)) => lighting.shade_index_normal(n, spacing),
                _ => lighting.shade_gradient(g.map(f64::from), spacing),
            },
            Lights::Axis(axis) => {
                if let ShadingStage::Table(_) = plan.shading {
                    let mut sum = (axis.ambient.clamp(0.0, 1.0) * 255.0).round() as u32;
                    for (k, light) in axis.lights.iter().enumerate() {
                        if shadowed >> k & 1 == 0 {
                            sum += u32::from(if axis.shared_table {
                                read(&self.tables[0], light.rearrange(g))
                            } else {
                                read(&self.tables[k], g)
                            });
                        }
                    }
                    return sum.min(255) as u8;
                }
                // The outward normal in the physical frame.
                let outward = match exact {
                    Some(n) => n,
                    None => g.map(|v| -f64::from(v)),
                };
                let n = [0, 1, 2].map(|i| outward[i] / spacing[i]);
                let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                let mut intensity = axis.ambient;
                for (k, light) in axis.lights.iter().enumerate() {
                    if length > 0.0 && shadowed >> k & 1 == 0 {
                        let along = n[light.axis] / length;
                        let n_dot_l = if light.positive { along } else { -along };
                        intensity += axis.diffuse * n_dot_l.max(0.0);
                    }
                }
                (intensity.clamp(0.0, 1.0) * 255.0).round() as u8
            }
        }
    }
}
