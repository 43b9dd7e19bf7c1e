//! The lit path: frames with axis lights, shadows or cut-aways (see
//! `lights_and_shadows` and `cut_away`), in both orders: the per-voxel lit
//! loop (the paper's order, the reference) and `lit_visibility_first`.
//! Chosen once per frame in [`super::render`]; the plain passes in the
//! parent module are the one-light path, untouched by any of this.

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
    /// Decided once for the frame, for both orders: cut faces drawn with
    /// their grey values; shadows on; ±x (lines) or ±y (columns) shadow
    /// extents needed within each plane.
    grey_faces: bool,
    shadows: bool,
    need_lines: bool,
    need_columns: bool,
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
            let level = crate::simd::CpuLevel::current();
            ColumnExtents::compute_from_masks(volume.dims(), settings.threads, |z, y, row| {
                let voxels = &volume.plane(z)[nx * y..nx * (y + 1)];
                crate::simd::opaque_mask(level, voxels, threshold, row);
                if cut.is_active() {
                    cut.clear_removed(y, z, nx, row);
                }
            })
        });
        let cut = &settings.cut_away;
        let shadows = settings.axis_lights.shadows && count > 0;
        let on_axis = |axis| shadows && lights[..count].iter().any(|l| l.axis == axis);
        Ok(LitFrame {
            lights,
            count,
            tables,
            shared_table,
            columns,
            grey_faces: cut.is_active() && cut.shows == CutShows::Grey,
            shadows,
            need_lines: on_axis(0),
            need_columns: on_axis(1),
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

/// Bind `$shader` to the lit path's shader for the frame (axis lights
/// through the table or in double precision, or the single light's stage)
/// and evaluate `$body`: the one place it is chosen, for both orders.
macro_rules! with_lit_shader {
    ($volume:expr, $settings:expr, $plan:expr, $table:expr, $lit:expr, |$shader:ident| $body:expr) => {{
        let spacing = $volume.spacing();
        let lighting = $plan.lighting;
        let m = &$settings.lighting;
        let axis = $lit.count > 0;
        let exact = match $settings.shading {
            Shading::ExactNormals(shape) => Some(shape),
            _ => None,
        };
        match (axis, $settings.shading, $table) {
            (
                true,
                Shading::Table {
                    index: TableIndex::MostSignificantBits,
                    ..
                },
                _,
            ) => {
                let $shader = &AxisTableShader::<false> {
                    lit: $lit,
                    ambient: ambient8(m),
                };
                $body
            }
            (
                true,
                Shading::Table {
                    index: TableIndex::BlockFloatingPoint,
                    ..
                },
                _,
            ) => {
                let $shader = &AxisTableShader::<true> {
                    lit: $lit,
                    ambient: ambient8(m),
                };
                $body
            }
            (true, _, _) => {
                let $shader = &AxisDoubleShader {
                    lit: $lit,
                    ambient: m.ambient,
                    diffuse: m.diffuse,
                    spacing,
                    exact,
                };
                $body
            }
            (
                false,
                Shading::Table {
                    index: TableIndex::MostSignificantBits,
                    ..
                },
                Some(table),
            ) => {
                let $shader = &SingleLight(&TableStage::<false>(table));
                $body
            }
            (false, Shading::Table { .. }, Some(table)) => {
                let $shader = &SingleLight(&TableStage::<true>(table));
                $body
            }
            (false, Shading::ExactNormals(shape), _) => {
                let $shader = &SingleLight(&ExactNormalStage {
                    lighting,
                    spacing,
                    shape,
                });
                $body
            }
            (false, _, _) => {
                let $shader = &SingleLight(&DoublePrecisionStage { lighting, spacing });
                $body
            }
        }
    }};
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
    with_lit_shader!(volume, settings, plan, table, lit, |shader| lit_dispatch(
        volume, planes, settings, plan, lit, shader, image
    ))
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
    let (grey_faces, shadows) = (lit.grey_faces, lit.shadows);
    let (need_lines, need_columns) = (lit.need_lines, lit.need_columns);
    let empty_columns = ColumnExtents::default();
    let columns = lit.columns.as_ref().unwrap_or(&empty_columns);
    let mut extents = PlaneExtents::default();
    let mut faces = Vec::new();
    let face_words = nx.div_ceil(64);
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
            cut.face_masks(z, dims, &mut faces);
        }
        let mut line_start = plane_start;
        for y in 0..ny {
            let row = window.centre_row(y);
            let first = window.padded_index(0, y);
            let stream_base = nx * (y + ny * z);
            let mut position = line_start;
            for (x, &grey) in row.iter().enumerate() {
                let face = grey_faces
                    && grey >= cut.grey_floor
                    && faces[face_words * y + x / 64] >> (x % 64) & 1 == 1;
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

/// The lit path in the visibility-first order (see `deferred_shading`):
/// the visibility pass classifies the cut volume (removed voxels
/// transparent, cut-face voxels drawn when grey mode shows them), keeps
/// each plane's shadow extents, and keys the drawn voxels; the shading pass
/// gives each pixel's winner what the per-voxel lit loop would: its grey
/// value on a cut face, else the lit shader of its gradient (read from the
/// cut volume) and shadow bits. Tests hold the two orders equal.
pub(crate) fn lit_visibility_first(
    volume: &Volume,
    settings: &RenderSettings,
    plan: &FramePlan,
    table: Option<&ShadingTable>,
    lit: &LitFrame,
    slabs: &[Range<usize>],
    timings: &mut StageTimings,
) -> CoveredImage {
    use super::deferred_shading::{
        gradient_at, merge_keys, shade_winners, KeyImage, Occlusion, OpaquePlanes,
    };
    let started = Instant::now();
    let dims = volume.dims();
    let [nx, ny, _] = dims;
    let [bw, bh] = plan.base_size;
    let threshold = settings.threshold;
    let cut = &settings.cut_away;
    let (grey_faces, shadows) = (lit.grey_faces, lit.shadows);
    let (need_lines, need_columns) = (lit.need_lines, lit.need_columns);
    let lights = &lit.lights[..lit.count];
    let level = crate::simd::CpuLevel::current();
    let proven = Occlusion::of(&plan.projection, plan.footprint).is_some();
    let projection = &plan.projection;
    let step_x = projection.step[0];

    let slab_results: Vec<(Vec<u64>, Vec<PlaneExtents>)> =
        on_processing_elements(slabs, |planes| {
            let mut keys = vec![crate::control_unit::EMPTY; bw * bh];
            let mut image = KeyImage {
                keys: &mut keys,
                width: bw,
                height: bh,
            };
            let mut extents = Vec::with_capacity(planes.len());
            let mut masks = OpaquePlanes::with_cut(volume, threshold, level, planes.start, cut);
            let words = crate::simd::mask_words(nx);
            let (mut hidden, mut drawn) = (vec![0u64; words], vec![0u64; words]);
            let mut floor = vec![0u64; words];
            let (mut scratch, mut faces) = (Vec::new(), Vec::new());
            for z in planes {
                masks.advance_to(z);
                let plane: &[u8] = if cut.is_active() {
                    cut.cut_plane(volume.plane(z), [nx, ny], z, &mut scratch);
                    &scratch
                } else {
                    volume.plane(z)
                };
                let mut e = PlaneExtents::default();
                if need_lines || need_columns {
                    // From the cut plane's opaque masks: the same extents as the grey values give.
                    e.compute_from_masks(|y| masks.row(y), [nx, ny], need_lines, need_columns);
                }
                extents.push(e);
                if grey_faces {
                    cut.face_masks(z, dims, &mut faces);
                }
                for y in 0..ny {
                    if proven {
                        masks.inside_block(y, &mut hidden);
                    }
                    for ((d, &o), &h) in drawn.iter_mut().zip(masks.row(y)).zip(&hidden) {
                        *d = o & !h;
                    }
                    if grey_faces {
                        let face = &faces[words * y..words * (y + 1)];
                        if face.iter().any(|&f| f != 0) {
                            // Faces whose grey value reaches the floor are drawn.
                            let row = &plane[nx * y..nx * (y + 1)];
                            crate::simd::opaque_mask(level, row, cut.grey_floor, &mut floor);
                            for ((d, &f), &g) in drawn.iter_mut().zip(face).zip(&floor) {
                                *d |= f & g;
                            }
                        }
                    }
                    let stream_base = nx * (y + ny * z);
                    let line_start = projection.at(0, y, z);
                    for (word, &bits) in drawn.iter().enumerate() {
                        let mut bits = bits;
                        while bits != 0 {
                            let x = word * 64 + bits.trailing_zeros() as usize;
                            bits &= bits - 1;
                            let xi = x as i64;
                            let key = crate::control_unit::visibility_key(
                                line_start[2] + step_x[2] * xi,
                                stream_base + x,
                            );
                            if plan.footprint == 1 {
                                image.splat::<1>(
                                    line_start[0] + step_x[0] * xi,
                                    line_start[1] + step_x[1] * xi,
                                    key,
                                );
                            } else {
                                image.splat::<2>(
                                    line_start[0] + step_x[0] * xi,
                                    line_start[1] + step_x[1] * xi,
                                    key,
                                );
                            }
                        }
                    }
                }
                hidden.fill(0);
            }
            (keys, extents)
        });
    timings.pipeline_ms = ms(started);

    let started = Instant::now();
    let (key_images, extents): (Vec<Vec<u64>>, Vec<Vec<PlaneExtents>>) =
        slab_results.into_iter().unzip();
    let keys = merge_keys(key_images);
    // Slabs are contiguous from plane 0, so their extents concatenate into one per plane.
    let extents: Vec<PlaneExtents> = extents.into_iter().flatten().collect();
    timings.merge_ms = ms(started);

    let started = Instant::now();
    let empty_columns = ColumnExtents::default();
    let columns = lit.columns.as_ref().unwrap_or(&empty_columns);
    let estimator = settings.estimator.id();
    let extents = &extents;
    let image = shade_in_bands(&keys, plan.base_size, slabs.len(), |keys, shades| {
        with_lit_shader!(volume, settings, plan, table, lit, |shader| {
            shade_winners(keys, shades, Some(bw), |index| {
                let i = index as usize;
                let voxel = [i % nx, (i / nx) % ny, i / (nx * ny)];
                let [x, y, z] = voxel;
                let grey = volume.voxels()[i];
                if grey_faces && grey >= cut.grey_floor && cut.is_face(x, y, z, dims) {
                    return grey;
                }
                let gradient = if cut.is_active() && cut.near_block(x, y, z) {
                    cut_gradient(volume, cut, voxel, estimator)
                } else {
                    match estimator {
                        CENTRAL => gradient_at::<CENTRAL>(volume, voxel),
                        CUBIC => gradient_at::<CUBIC>(volume, voxel),
                        SOBEL => gradient_at::<SOBEL>(volume, voxel),
                        _ => gradient_at::<ZUCKER_HUMMEL>(volume, voxel),
                    }
                };
                let mut shadowed = 0u8;
                if shadows {
                    for (k, &light) in lights.iter().enumerate() {
                        if in_shadow(light, voxel, nx, &extents[z], columns) {
                            shadowed |= 1 << k;
                        }
                    }
                }
                shader.shade(gradient, voxel, shadowed)
            })
        })
    });
    timings.shading_ms = ms(started);
    image
}

/// The gradient of a voxel with the cut-away's removed voxels read as 0,
/// as the plane buffer sees them when the cut volume streams.
fn cut_gradient(volume: &Volume, cut: &CutAway, [x, y, z]: [usize; 3], estimator: u8) -> [i32; 3] {
    let mut n = super::deferred_shading::neighbourhood(volume, [x, y, z]);
    let [nx, ny, nz] = volume.dims();
    for dz in 0..3 {
        for dy in 0..3 {
            for dx in 0..3 {
                let (vx, vy, vz) = (x + dx, y + dy, z + dz);
                if (1..=nx).contains(&vx)
                    && (1..=ny).contains(&vy)
                    && (1..=nz).contains(&vz)
                    && cut.removes(vx - 1, vy - 1, vz - 1)
                {
                    n[9 * dz + 3 * dy + dx] = 0;
                }
            }
        }
    }
    let window =
        crate::gradient_calculator::CubicWindow::new(&n[0..9], &n[9..18], &n[18..27], [1, 1]);
    window.gradient_by(
        match estimator {
            CENTRAL => GradientEstimator::Central,
            CUBIC => GradientEstimator::Cubic,
            SOBEL => GradientEstimator::Sobel,
            _ => GradientEstimator::ZuckerHummel,
        },
        4,
    )
}
