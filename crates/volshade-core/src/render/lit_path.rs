//! The lit path: the voxel loop for frames with axis lights, shadows or
//! cut-aways (see `lights_and_shadows` and `cut_away`). Chosen once per
//! frame in [`super::render`]; the plain loop in the parent module is the
//! one-light path, untouched by any of this.

use super::*;

/// What a frame with axis lights or cut-aways prepares before the voxels
/// flow: the axis lights' tables and the ±z shadow extents.
pub struct LitFrame {
    lights: [AxisLight; 6],
    count: usize,
    /// One table for every light (isotropic voxels: index of the rearranged
    /// gradient), or one per light (anisotropic voxels: plain index).
    tables: Vec<ShadingTable>,
    shared_table: bool,
    columns: Option<ColumnExtents>,
}

impl LitFrame {
    /// Tables and shadow extents for one frame.
    pub fn prepare(volume: &Volume, settings: &RenderSettings) -> Result<Self, Error> {
        let mut lights = [AxisLight::ALL[0]; 6];
        let mut count = 0;
        for l in settings.axis_lights.lights() {
            lights[count] = l;
            count += 1;
        }
        let spacing = volume.spacing();
        let shared_table = spacing[0] == spacing[1] && spacing[1] == spacing[2];
        let diffuse_only = LightingModel {
            ambient: 0.0,
            specular: 0.0,
            ..settings.lighting
        };
        let mut tables = Vec::new();
        if let (Shading::Table { bits, index }, true) = (settings.shading, count > 0) {
            let format = IndexFormat::new(bits, settings.estimator, index)?;
            let directions: Vec<[f64; 3]> = if shared_table {
                vec![[0.0, 0.0, -1.0]]
            } else {
                lights[..count].iter().map(|l| l.direction()).collect()
            };
            for d in directions {
                let lighting = Lighting::new(diffuse_only, d, d)?;
                tables.push(ShadingTable::build(
                    format,
                    &lighting,
                    spacing,
                    settings.threads,
                ));
            }
        }
        let needs_z = settings.axis_lights.shadows && lights[..count].iter().any(|l| l.axis == 2);
        // The ±z runs: one pass over the (cut) volume before the frame.
        let columns = needs_z.then(|| {
            let nx = volume.dims()[0];
            let cut = &settings.cut_away;
            let threshold = settings.threshold;
            ColumnExtents::compute(volume.dims(), settings.threads, |z, y, row| {
                let voxels = &volume.plane(z)[nx * y..nx * (y + 1)];
                for (o, &g) in row.iter_mut().zip(voxels) {
                    *o = g >= threshold;
                }
                if cut.is_active() {
                    for (a, b) in cut.removed_runs(y, z, nx) {
                        if a < b {
                            row[a..b].fill(false);
                        }
                    }
                }
            })
        });
        Ok(LitFrame {
            lights,
            count,
            tables,
            shared_table,
            columns,
        })
    }
}

/// Shading on the lit path: `shadowed` has bit k set when the frame's k-th
/// axis light is blocked.
trait LitShader {
    fn shade(&self, gradient: [i32; 3], voxel: [usize; 3], shadowed: u8) -> u8;
}

/// One light in any direction, no shadows: the plain path's stage.
struct SingleLight<'a, S: ShadeStage>(&'a S);

impl<S: ShadeStage> LitShader for SingleLight<'_, S> {
    #[inline(always)]
    fn shade(&self, g: [i32; 3], voxel: [usize; 3], _: u8) -> u8 {
        self.0.shade(g, voxel)
    }
}

/// Axis lights through the table (section 3.3).
struct AxisTableShader<'a, const BLOCK_FLOAT: bool> {
    lit: &'a LitFrame,
    ambient: u32,
}

impl<const BLOCK_FLOAT: bool> LitShader for AxisTableShader<'_, BLOCK_FLOAT> {
    #[inline(always)]
    fn shade(&self, g: [i32; 3], _: [usize; 3], shadowed: u8) -> u8 {
        let lit = self.lit;
        let mut sum = self.ambient;
        for k in 0..lit.count {
            if shadowed & (1 << k) != 0 {
                continue;
            }
            let (table, g) = if lit.shared_table {
                (&lit.tables[0], lit.lights[k].rearrange(g))
            } else {
                (&lit.tables[k], g)
            };
            let format = table.format();
            let index = if BLOCK_FLOAT {
                format.index_block_float(g)
            } else {
                format.index_msb(g)
            };
            sum += table.shade(index) as u32;
        }
        sum.min(255) as u8
    }
}

/// Axis lights in double precision, from the gradient or the exact normal.
struct AxisDoubleShader<'a> {
    lit: &'a LitFrame,
    ambient: f64,
    diffuse: f64,
    spacing: [f64; 3],
    exact: Option<Shape>,
}

impl LitShader for AxisDoubleShader<'_> {
    #[inline(always)]
    fn shade(&self, g: [i32; 3], [x, y, z]: [usize; 3], shadowed: u8) -> u8 {
        // The outward normal in the physical frame.
        let raw = match &self.exact {
            Some(shape) => shape.normal([x as f64, y as f64, z as f64]).map(|v| -v),
            None => g.map(|v| v as f64),
        };
        let n = [
            -raw[0] / self.spacing[0],
            -raw[1] / self.spacing[1],
            -raw[2] / self.spacing[2],
        ];
        let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let mut intensity = self.ambient;
        if length > 0.0 {
            for k in 0..self.lit.count {
                if shadowed & (1 << k) == 0 {
                    let l = self.lit.lights[k];
                    let n_dot_l = if l.positive { n[l.axis] } else { -n[l.axis] } / length;
                    intensity += self.diffuse * n_dot_l.max(0.0);
                }
            }
        }
        (intensity.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}

/// One processing element on the lit path (axis lights, shadows, cuts).
pub fn render_slab_lit(
    volume: &Volume,
    planes: Range<usize>,
    settings: &RenderSettings,
    plan: &FramePlan,
    table: Option<&ShadingTable>,
    lit: &LitFrame,
    image: &mut DepthImage,
) {
    let spacing = volume.spacing();
    let lighting = plan.lighting;
    let m = &settings.lighting;
    let axis = lit.count > 0;
    let exact = match settings.shading {
        Shading::ExactNormals(shape) => Some(shape),
        _ => None,
    };
    match (axis, settings.shading, table) {
        (
            true,
            Shading::Table {
                index: TableIndex::MostSignificantBits,
                ..
            },
            _,
        ) => lit_dispatch(
            volume,
            planes,
            settings,
            plan,
            lit,
            &AxisTableShader::<false> {
                lit,
                ambient: ambient8(m),
            },
            image,
        ),
        (
            true,
            Shading::Table {
                index: TableIndex::BlockFloatingPoint,
                ..
            },
            _,
        ) => lit_dispatch(
            volume,
            planes,
            settings,
            plan,
            lit,
            &AxisTableShader::<true> {
                lit,
                ambient: ambient8(m),
            },
            image,
        ),
        (true, _, _) => lit_dispatch(
            volume,
            planes,
            settings,
            plan,
            lit,
            &AxisDoubleShader {
                lit,
                ambient: m.ambient,
                diffuse: m.diffuse,
                spacing,
                exact,
            },
            image,
        ),
        (
            false,
            Shading::Table {
                index: TableIndex::MostSignificantBits,
                ..
            },
            Some(table),
        ) => lit_dispatch(
            volume,
            planes,
            settings,
            plan,
            lit,
            &SingleLight(&TableStage::<false>(table)),
            image,
        ),
        (false, Shading::Table { .. }, Some(table)) => lit_dispatch(
            volume,
            planes,
            settings,
            plan,
            lit,
            &SingleLight(&TableStage::<true>(table)),
            image,
        ),
        (false, Shading::ExactNormals(shape), _) => lit_dispatch(
            volume,
            planes,
            settings,
            plan,
            lit,
            &SingleLight(&ExactNormalStage {
                lighting,
                spacing,
                shape,
            }),
            image,
        ),
        (false, _, _) => lit_dispatch(
            volume,
            planes,
            settings,
            plan,
            lit,
            &SingleLight(&DoublePrecisionStage { lighting, spacing }),
            image,
        ),
    }
}

fn ambient8(m: &LightingModel) -> u32 {
    (m.ambient.clamp(0.0, 1.0) * 255.0).round() as u32
}

fn lit_dispatch<L: LitShader>(
    volume: &Volume,
    planes: Range<usize>,
    settings: &RenderSettings,
    plan: &FramePlan,
    lit: &LitFrame,
    shader: &L,
    image: &mut DepthImage,
) {
    let p = &plan.projection;
    specialised!(
        settings.estimator.id(),
        plan.footprint,
        lit_voxel_loop::<L>(volume, planes, settings, p, lit, shader, image)
    )
}

/// The lit voxel loop: the plain loop plus, per plane, the shadow extents
/// of the (cut) plane, and per voxel the shadow bits and the cut face.
fn lit_voxel_loop<const ESTIMATOR: u8, const FOOTPRINT: usize, L: LitShader>(
    volume: &Volume,
    planes: Range<usize>,
    settings: &RenderSettings,
    projection: &AxonometricProjection,
    lit: &LitFrame,
    shader: &L,
    image: &mut DepthImage,
) {
    let dims = volume.dims();
    let [nx, ny, _] = dims;
    let threshold = settings.threshold;
    let cut = &settings.cut_away;
    let grey_faces = cut.is_active() && cut.shows == CutShows::Grey;
    let shadows = settings.axis_lights.shadows && lit.count > 0;
    let lights = &lit.lights[..lit.count];
    let need_lines = shadows && lights.iter().any(|l| l.axis == 0);
    let need_columns = shadows && lights.iter().any(|l| l.axis == 1);
    let empty_columns = ColumnExtents {
        first_run_end: Vec::new(),
        last_run_start: Vec::new(),
    };
    let columns = lit.columns.as_ref().unwrap_or(&empty_columns);
    let mut extents = PlaneExtents::default();
    let mut faces = Vec::new();
    let [step_x, step_y, step_z] = projection.step;
    let mut plane_start = projection.at(0, 0, planes.start);
    stream_slab_cut(volume, planes, Some(cut), |z, window| {
        if need_lines || need_columns {
            extents.compute(
                |y| window.centre_row(y),
                [nx, ny],
                threshold,
                need_lines,
                need_columns,
            );
        }
        if grey_faces {
            cut.face_plane(z, dims, &mut faces);
        }
        let mut line_start = plane_start;
        for y in 0..ny {
            let row = window.centre_row(y);
            let first = window.padded_index(0, y);
            let stream_base = nx * (y + ny * z);
            let mut position = line_start;
            for (x, &grey) in row.iter().enumerate() {
                let face = grey_faces && grey >= cut.grey_floor && faces[x + nx * y];
                if face || grey >= threshold {
                    let shade = if face {
                        grey
                    } else {
                        let gradient = window.gradient::<ESTIMATOR>(first + x);
                        let mut shadowed = 0u8;
                        if shadows {
                            for k in 0..lit.count {
                                if in_shadow(lit.lights[k], [x, y, z], nx, &extents, columns) {
                                    shadowed |= 1 << k;
                                }
                            }
                        }
                        shader.shade(gradient, [x, y, z], shadowed)
                    };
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
