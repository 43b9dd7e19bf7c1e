//! Shading: the shade of each pixel's winning voxel.
//!
//! The visibility pass leaves, for each base-image pixel, the key of the
//! voxel it sees; its low 32 bits name the voxel (a stream index, or a place
//! in static mode's surface list). This pass, per band of image rows on the
//! processing elements, reads each winner back with its 26 neighbours (the
//! plane buffer's sea-of-zeros border, the cut volume on a lit frame),
//! computes its gradient by the cubic window's own arithmetic, and shades
//! it with the frame's [`Shader`]. Neighbouring pixels that share a winner
//! share the work.
//!
//! The shade of a voxel depends only on the volume and the frame, never on
//! which voxels went before it, so this equals the paper's order (every
//! opaque voxel shaded as it streams, `reference`) byte for byte.
//!
//! The one dispatch: [`Shader`] is the closed set of shading stages (one
//! light by table, in double precision, or from exact normals; axis lights
//! by table or in double precision); [`shading_pass`] matches it once per
//! band, and the winners' source (streamed volume, cut or not, by estimator;
//! or the surface list) once more, and then runs [`band`], a loop that
//! branches only on data.

use crate::classification::SurfaceList;
use crate::control_unit::EMPTY;
use crate::cut_away::CutAway;
use crate::frame_plan::{AxisLighting, Cuts, FramePlan, Lights, ShadingStage};
use crate::gradient_calculator::{
    cut_gradient, gradient_at, Kernel, CENTRAL, CUBIC, SEPARABLE, SIDES,
};
use crate::image_resampling::CoveredImage;
use crate::lighting::Lighting;
use crate::lights_and_shadows::{in_shadow, AxisLight, ColumnExtents, PlaneExtents};
use crate::processing_elements;
use crate::shading_table::{LazyShadingTable, TableIndex};
use crate::volume::Volume;
use crate::voxeliser::Shape;

/// One shading stage's arithmetic: the shade of a voxel from its integer
/// gradient, its place, and which of the frame's axis lights are blocked
/// (bit k: light k in shadow). Implemented by each [`Shader`] variant.
pub(crate) trait Shade {
    fn shade(&mut self, gradient: [i32; 3], voxel: [usize; 3], shadowed: u8) -> u8;
}

/// The frame's shading stage, made from the plan for one band (each band
/// owns its tables, filled on demand).
pub(crate) enum Shader<'a> {
    OneTableMsb(OneTable<'a, MSB>),
    OneTableBlockFloat(OneTable<'a, BLOCK_FLOAT>),
    OneTableCube(OneTable<'a, CUBE>),
    OneDouble(OneDouble<'a>),
    OneExact(OneExact<'a>),
    AxisTableMsb(AxisTable<'a, MSB>),
    AxisTableBlockFloat(AxisTable<'a, BLOCK_FLOAT>),
    AxisTableCube(AxisTable<'a, CUBE>),
    AxisDouble(AxisDouble<'a>),
}

impl<'a> Shader<'a> {
    pub(crate) fn new(plan: &'a FramePlan) -> Self {
        let spacing = plan.spacing;
        match (&plan.lights, plan.shading) {
            (Lights::One(lighting), ShadingStage::Table(format)) => {
                let table = LazyShadingTable::new(format, lighting, spacing);
                match format.index {
                    TableIndex::MostSignificantBits => Shader::OneTableMsb(OneTable(table)),
                    TableIndex::BlockFloatingPoint => Shader::OneTableBlockFloat(OneTable(table)),
                    TableIndex::CubeMap => Shader::OneTableCube(OneTable(table)),
                }
            }
            (Lights::One(lighting), ShadingStage::DoublePrecision) => {
                Shader::OneDouble(OneDouble { lighting, spacing })
            }
            (Lights::One(lighting), ShadingStage::ExactNormals(shape)) => {
                Shader::OneExact(OneExact {
                    lighting,
                    spacing,
                    shape,
                })
            }
            (Lights::Axis(axis), ShadingStage::Table(format)) => {
                let tables = || {
                    axis.tables
                        .iter()
                        .map(|l| LazyShadingTable::new(format, l, spacing))
                        .collect()
                };
                let ambient = (axis.ambient.clamp(0.0, 1.0) * 255.0).round() as u32;
                match format.index {
                    TableIndex::MostSignificantBits => Shader::AxisTableMsb(AxisTable {
                        tables: tables(),
                        axis,
                        ambient,
                    }),
                    TableIndex::BlockFloatingPoint => Shader::AxisTableBlockFloat(AxisTable {
                        tables: tables(),
                        axis,
                        ambient,
                    }),
                    TableIndex::CubeMap => Shader::AxisTableCube(AxisTable {
                        tables: tables(),
                        axis,
                        ambient,
                    }),
                }
            }
            (Lights::Axis(axis), stage) => Shader::AxisDouble(AxisDouble {
                axis,
                spacing,
                exact: match stage {
                    ShadingStage::ExactNormals(shape) => Some(shape),
                    _ => None,
                },
            }),
        }
    }
}

/// Const-generic identifiers of the table index, so each shading loop is
/// specialised.
const MSB: u8 = 0;
const BLOCK_FLOAT: u8 = 1;
const CUBE: u8 = 2;

#[inline(always)]
fn table_index<const INDEX: u8>(table: &LazyShadingTable<'_>, g: [i32; 3]) -> usize {
    match INDEX {
        BLOCK_FLOAT => table.format().index_block_float(g),
        CUBE => table.format().index_cube(g),
        _ => table.format().index_msb(g),
    }
}

/// One light through the table (the hardware path).
pub(crate) struct OneTable<'a, const INDEX: u8>(LazyShadingTable<'a>);

impl<const INDEX: u8> Shade for OneTable<'_, INDEX> {
    #[inline(always)]
    fn shade(&mut self, g: [i32; 3], _: [usize; 3], _: u8) -> u8 {
        let index = table_index::<INDEX>(&self.0, g);
        self.0.shade(index)
    }
}

/// One light, the integer gradient lit in double precision.
pub(crate) struct OneDouble<'a> {
    lighting: &'a Lighting,
    spacing: [f64; 3],
}

impl Shade for OneDouble<'_> {
    #[inline(always)]
    fn shade(&mut self, g: [i32; 3], _: [usize; 3], _: u8) -> u8 {
        self.lighting
            .shade_gradient(g.map(|v| v as f64), self.spacing)
    }
}

/// One light, the solid's exact normal at the voxel centre.
pub(crate) struct OneExact<'a> {
    lighting: &'a Lighting,
    spacing: [f64; 3],
    shape: Shape,
}

impl Shade for OneExact<'_> {
    #[inline(always)]
    fn shade(&mut self, _: [i32; 3], [x, y, z]: [usize; 3], _: u8) -> u8 {
        let n = self.shape.normal([x as f64, y as f64, z as f64]);
        self.lighting.shade_index_normal(n, self.spacing)
    }
}

/// Axis lights through diffuse tables, summed over the ambient term (section 3.3).
pub(crate) struct AxisTable<'a, const INDEX: u8> {
    tables: Vec<LazyShadingTable<'a>>,
    axis: &'a AxisLighting,
    ambient: u32,
}

impl<const INDEX: u8> Shade for AxisTable<'_, INDEX> {
    #[inline(always)]
    fn shade(&mut self, g: [i32; 3], _: [usize; 3], shadowed: u8) -> u8 {
        let mut sum = self.ambient;
        for (k, light) in self.axis.lights.iter().enumerate() {
            if shadowed & (1 << k) != 0 {
                continue;
            }
            let (table, g) = if self.axis.shared_table {
                (&mut self.tables[0], light.rearrange(g))
            } else {
                (&mut self.tables[k], g)
            };
            let index = table_index::<INDEX>(table, g);
            sum += table.shade(index) as u32;
        }
        sum.min(255) as u8
    }
}

/// Axis lights in double precision, from the gradient or the exact normal.
pub(crate) struct AxisDouble<'a> {
    axis: &'a AxisLighting,
    spacing: [f64; 3],
    exact: Option<Shape>,
}

impl Shade for AxisDouble<'_> {
    #[inline(always)]
    fn shade(&mut self, g: [i32; 3], [x, y, z]: [usize; 3], shadowed: u8) -> u8 {
        // The outward normal in the physical frame.
        let raw = match &self.exact {
            Some(shape) => shape.normal([x as f64, y as f64, z as f64]).map(|v| -v),
            None => g.map(|v| v as f64),
        };
        let n = [0, 1, 2].map(|i| -raw[i] / self.spacing[i]);
        let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        let mut intensity = self.axis.ambient;
        if length > 0.0 {
            for (k, l) in self.axis.lights.iter().enumerate() {
                if shadowed & (1 << k) == 0 {
                    let n_dot_l = if l.positive { n[l.axis] } else { -n[l.axis] } / length;
                    intensity += self.axis.diffuse * n_dot_l.max(0.0);
                }
            }
        }
        (intensity.clamp(0.0, 1.0) * 255.0).round() as u8
    }
}

/// Where the winners of a frame come from.
pub(crate) enum Winners<'a> {
    /// A streamed volume: keys name stream indices. On a lit frame, the
    /// visibility pass's shadow extents (one per plane, or none) and the ±z
    /// column extents.
    Stream {
        volume: &'a Volume,
        extents: &'a [PlaneExtents],
        columns: Option<&'a ColumnExtents>,
    },
    /// Static mode's surface list: keys name list places.
    List(&'a SurfaceList),
}

/// What a winner is drawn with.
enum Winner {
    /// A cut face in grey mode: its own grey value.
    Grey(u8),
    Shaded {
        gradient: [i32; 3],
        voxel: [usize; 3],
        shadowed: u8,
    },
}

trait Resolve {
    fn resolve(&self, index: u64) -> Winner;
}

/// A streamed volume's winner: gradient by estimator `E`; `LIT` adds cut
/// faces, the cut volume's gradient and shadow bits.
struct Streamed<'a, const E: u8, const LIT: bool> {
    volume: &'a Volume,
    kernel: &'a Kernel,
    radius: usize,
    cut: Option<&'a CutAway>,
    grey_faces: bool,
    lights: &'a [AxisLight],
    shadows: bool,
    extents: &'a [PlaneExtents],
    columns: &'a ColumnExtents,
    no_extents: PlaneExtents,
}

impl<const E: u8, const LIT: bool> Resolve for Streamed<'_, E, LIT> {
    #[inline(always)]
    fn resolve(&self, index: u64) -> Winner {
        let volume = self.volume;
        let [nx, ny, _] = volume.dims();
        let i = index as usize;
        let voxel = [i % nx, (i / nx) % ny, i / (nx * ny)];
        if !LIT {
            return Winner::Shaded {
                gradient: gradient_at::<E>(volume, self.kernel, voxel),
                voxel,
                shadowed: 0,
            };
        }
        let [x, y, z] = voxel;
        let mut gradient = None;
        if let Some(cut) = self.cut {
            let grey = volume.voxels()[i - volume.held_offset()];
            if self.grey_faces && grey >= cut.grey_floor && cut.is_face(x, y, z, volume.dims()) {
                return Winner::Grey(grey);
            }
            if cut.near_block_within(x, y, z, self.radius) {
                gradient = Some(cut_gradient::<E>(volume, self.kernel, cut, voxel));
            }
        }
        let mut shadowed = 0u8;
        if self.shadows {
            let plane = self.extents.get(z).unwrap_or(&self.no_extents);
            for (k, &light) in self.lights.iter().enumerate() {
                if in_shadow(light, voxel, nx, plane, self.columns) {
                    shadowed |= 1 << k;
                }
            }
        }
        Winner::Shaded {
            gradient: gradient.unwrap_or_else(|| gradient_at::<E>(volume, self.kernel, voxel)),
            voxel,
            shadowed,
        }
    }
}

impl Resolve for SurfaceList {
    #[inline(always)]
    fn resolve(&self, index: u64) -> Winner {
        let listed = self.listed[index as usize];
        Winner::Shaded {
            gradient: listed.gradient.map(i32::from),
            voxel: listed.voxel.map(usize::from),
            shadowed: 0,
        }
    }
}

/// The shading pass: the base image of the merged `keys`, one band of rows
/// per processing element, coverage read from the keys.
pub(crate) fn shading_pass(plan: &FramePlan, winners: &Winners<'_>, keys: &[u64]) -> CoveredImage {
    let [width, height] = plan.base_size;
    let mut pixels = vec![0u8; width * height];
    processing_elements::for_each_band(plan.threads, &mut pixels, width, |first_row, shades| {
        let keys = &keys[first_row * width..][..shades.len()];
        match Shader::new(plan) {
            Shader::OneTableMsb(mut s) => {
                by_winners(&mut s, plan, winners, first_row, keys, shades)
            }
            Shader::OneTableBlockFloat(mut s) => {
                by_winners(&mut s, plan, winners, first_row, keys, shades)
            }
            Shader::OneTableCube(mut s) => {
                by_winners(&mut s, plan, winners, first_row, keys, shades)
            }
            Shader::OneDouble(mut s) => by_winners(&mut s, plan, winners, first_row, keys, shades),
            Shader::OneExact(mut s) => by_winners(&mut s, plan, winners, first_row, keys, shades),
            Shader::AxisTableMsb(mut s) => {
                by_winners(&mut s, plan, winners, first_row, keys, shades)
            }
            Shader::AxisTableBlockFloat(mut s) => {
                by_winners(&mut s, plan, winners, first_row, keys, shades)
            }
            Shader::AxisTableCube(mut s) => {
                by_winners(&mut s, plan, winners, first_row, keys, shades)
            }
            Shader::AxisDouble(mut s) => by_winners(&mut s, plan, winners, first_row, keys, shades),
        }
    });
    CoveredImage {
        width,
        height,
        covered: keys.iter().map(|&k| k != EMPTY).collect(),
        pixels,
    }
}

fn by_winners<S: Shade>(
    shader: &mut S,
    plan: &FramePlan,
    winners: &Winners<'_>,
    first_row: usize,
    keys: &[u64],
    shades: &mut [u8],
) {
    let width = plan.base_size[0];
    let (volume, extents, columns) = match winners {
        // A list's keys hold the entry's place in the list.
        Winners::List(list) => {
            return band(shader, *list, keys, shades, width, |key, _| {
                key & 0xFFFF_FFFF
            })
        }
        Winners::Stream {
            volume,
            extents,
            columns,
        } => (*volume, *extents, *columns),
    };
    let empty = ColumnExtents::default();
    // A streamed winner's key holds its stream index's low 32 bits.
    let wide = plan.wide_index;
    let stream_index = |key: u64, i: usize| match &wide {
        None => key & 0xFFFF_FFFF,
        Some(w) => w.index(key, i % width, first_row + i / width),
    };
    let (lights, shadows): (&[AxisLight], bool) = match &plan.lights {
        Lights::Axis(a) => (&a.lights, a.shadows),
        Lights::One(_) => (&[], false),
    };
    let (cut, grey_faces) = match &plan.cuts {
        Cuts::Active { cut, grey_faces } => (Some(cut), *grey_faces),
        Cuts::None => (None, false),
    };
    macro_rules! streamed {
        ($e:expr, $lit:expr) => {
            band(
                shader,
                &Streamed::<{ $e }, { $lit }> {
                    volume,
                    kernel: &plan.kernel,
                    radius: plan.estimator.radius(),
                    cut,
                    grey_faces,
                    lights,
                    shadows,
                    extents,
                    columns: columns.unwrap_or(&empty),
                    no_extents: PlaneExtents::default(),
                },
                keys,
                shades,
                width,
                stream_index,
            )
        };
    }
    match (plan.estimator.id(), plan.is_lit()) {
        (CENTRAL, false) => streamed!(CENTRAL, false),
        (CUBIC, false) => streamed!(CUBIC, false),
        (SIDES, false) => streamed!(SIDES, false),
        (_, false) => streamed!(SEPARABLE, false),
        (CENTRAL, true) => streamed!(CENTRAL, true),
        (CUBIC, true) => streamed!(CUBIC, true),
        (SIDES, true) => streamed!(SIDES, true),
        (_, true) => streamed!(SEPARABLE, true),
    }
}

/// The loop of the shading pass: each covered pixel's winner resolved and
/// shaded, once per run of equal winners.
fn band<S: Shade, R: Resolve>(
    shader: &mut S,
    winners: &R,
    keys: &[u64],
    shades: &mut [u8],
    width: usize,
    index: impl Fn(u64, usize) -> u64,
) {
    shade_winners(keys, shades, width, index, |index| {
        match winners.resolve(index) {
            Winner::Grey(grey) => grey,
            Winner::Shaded {
                gradient,
                voxel,
                shadowed,
            } => shader.shade(gradient, voxel, shadowed),
        }
    });
}

/// Fill `shades` with `shade(winner)` for each covered key of a band of
/// whole image rows `width` wide, computing each winner once per run of
/// equal neighbours: a voxel's footprint covers up to 2×2 pixels, so the
/// pixel to the left or above usually holds the same winner.
/// `index(key, i)` is the winner of key `key` at pixel i of the band.
#[inline]
fn shade_winners(
    keys: &[u64],
    shades: &mut [u8],
    width: usize,
    index: impl Fn(u64, usize) -> u64,
    mut shade: impl FnMut(u64) -> u8,
) {
    let mut last: Option<(u64, u8)> = None;
    for i in 0..keys.len() {
        let key = keys[i];
        if key == EMPTY {
            shades[i] = 0;
            continue;
        }
        let index = index(key, i);
        let s = match last {
            Some((j, s)) if j == index => s,
            _ if i >= width && keys[i - width] == key => shades[i - width],
            _ => shade(index),
        };
        last = Some((index, s));
        shades[i] = s;
    }
}
