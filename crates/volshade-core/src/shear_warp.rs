//! The shear-warp factorisation (Lacroute and Levoy, as VolPack renders),
//! and the plans of the blends that take it: compositing and the intensity
//! projections. A leaf below [`crate::frame_plan`], which embeds these plans;
//! the stages that run them are [`crate::runs`] (the classified voxels as
//! rows of each plane), [`crate::translucent_classification`],
//! [`crate::translucent_shading`], [`crate::compositing`],
//! [`crate::projection`] and [`crate::warp`].
//!
//! **Order.** Samples are taken plane by plane along the volume's principal
//! axis for the view — the stored axis most nearly along the ray, in voxel
//! units — nearest plane first, so every ray meets the planes front to
//! back and each plane once. This is the shear-warp factorisation (Lacroute
//! and Levoy, as VolPack renders): the planes are sheared onto an
//! intermediate image with one pixel per voxel of the plane, where ray
//! (u, v) meets plane k at in-plane voxel coordinates
//! `(u − offset_a(k), v − offset_b(k))`, `offset(k) = offset(0) − shear·k`.
//! The fractional part of the offset is the same for the whole plane, so
//! each plane is resampled with four bilinear weights fixed for the plane.
//! The intermediate image is then warped (a 2-D affine map, bilinear) to
//! the final one. At rotation 0 the principal axis is z, the shear is zero
//! and ray (x, y) takes exactly the voxels of column (x, y).

use crate::table_index::IndexFormat;
use crate::transfer_function::Ramp;

/// The shear-warp geometry of one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShearWarp {
    /// The principal axis p (planes along it) and the in-plane axes a, b.
    pub principal: usize,
    pub a: usize,
    pub b: usize,
    /// Plane 0 is nearest the viewer (else the last plane is).
    pub forward: bool,
    /// In-plane voxels per plane along the ray: (d_a / d_p, d_b / d_p).
    pub shear: [f64; 2],
    /// Offset of plane 0 on the intermediate image.
    pub offset: [f64; 2],
    /// Intermediate image width (along a) and height (along b).
    pub size: [usize; 2],
    /// Final pixel position → intermediate (u, v): u = m[0]·(X, Y, 1), v = m[1]·(X, Y, 1).
    pub to_intermediate: [[f64; 3]; 2],
    /// Distance between successive samples along a ray, mm.
    pub sample_mm: f64,
}

impl ShearWarp {
    /// The factorisation for a rotation (view = R · physical), the
    /// streamed grid's dims and spacing, the final scale (pixels per mm),
    /// the pivot (voxel indices) and where it lands (final pixels).
    pub fn new(
        rotation: &[[f64; 3]; 3],
        dims: [usize; 3],
        spacing: [f64; 3],
        scale: f64,
        pivot: [f64; 3],
        image_centre: [f64; 2],
    ) -> Self {
        // The ray's direction in voxel index units (away from the viewer).
        let d = [0, 1, 2].map(|c| rotation[2][c] / spacing[c]);
        let principal = (0..3)
            .max_by(|&x, &y| d[x].abs().total_cmp(&d[y].abs()))
            .unwrap_or(2);
        let (a, b) = match principal {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        let p = principal;
        let shear = [d[a] / d[p], d[b] / d[p]];
        let last = dims[p] as f64 - 1.0;
        // u = a − shear_a·k + offset_a stays ≥ 0 for every plane.
        let offset = [0, 1].map(|i| (shear[i] * last).max(0.0));
        let size = [
            (dims[a] as f64 + (shear[0] * last).abs()).ceil() as usize + 1,
            (dims[b] as f64 + (shear[1] * last).abs()).ceil() as usize + 1,
        ];
        // Image position of intermediate (u, v): plane 0's voxel (u − off_a, v − off_b).
        let row = |r: usize| {
            let ku = scale * rotation[r][a] * spacing[a];
            let kv = scale * rotation[r][b] * spacing[b];
            let constant = image_centre[r]
                - ku * (offset[0] + pivot[a])
                - kv * (offset[1] + pivot[b])
                - scale * rotation[r][p] * spacing[p] * pivot[p];
            (ku, kv, constant)
        };
        let (xu, xv, xc) = row(0);
        let (yu, yv, yc) = row(1);
        let det = xu * yv - xv * yu;
        let to_intermediate = [
            [yv / det, -xv / det, (xv * yc - yv * xc) / det],
            [-yu / det, xu / det, (yu * xc - xu * yc) / det],
        ];
        ShearWarp {
            principal,
            a,
            b,
            forward: d[p] > 0.0,
            shear,
            offset,
            size,
            to_intermediate,
            sample_mm: 1.0 / d[p].abs(),
        }
    }

    /// The planes front to back.
    pub fn planes(&self, n: usize) -> impl Iterator<Item = usize> {
        let forward = self.forward;
        (0..n).map(move |i| if forward { i } else { n - 1 - i })
    }

    /// Strides of stored axes a, b, p in a grid of `dims`.
    pub(crate) fn strides(&self, dims: [usize; 3]) -> [usize; 3] {
        let [nx, ny, _] = dims;
        let stride = [1, nx, nx * ny];
        [stride[self.a], stride[self.b], stride[self.principal]]
    }

    /// The intermediate image at density m: m pixels a voxel along each
    /// in-plane axis (what a magnified frame's warp reads), the same rays.
    pub fn at_density(&self, m: usize) -> ShearWarp {
        let scale = m as f64;
        ShearWarp {
            size: [(self.size[0] - 1) * m + 1, (self.size[1] - 1) * m + 1],
            to_intermediate: self.to_intermediate.map(|row| row.map(|x| x * scale)),
            ..*self
        }
    }

    /// The density a magnified frame's intermediate image takes: the
    /// warp's output pixels per intermediate pixel (along each axis),
    /// whole, from 1 to [`MAX_DENSITY`].
    pub fn output_density(&self) -> usize {
        let m = &self.to_intermediate;
        let det = (m[0][0] * m[1][1] - m[0][1] * m[1][0]).abs();
        let magnification = (1.0 / det).sqrt();
        (magnification + 1e-6)
            .floor()
            .clamp(1.0, MAX_DENSITY as f64) as usize
    }

    /// The intermediate pixels the warp of an `image_size` output reads
    /// (its corners mapped onto this image, and a pixel either side for the
    /// bilinear taps): the low and high (exclusive) corner.
    pub(crate) fn read_by(&self, image_size: [usize; 2]) -> ([usize; 2], [usize; 2]) {
        let [w, h] = image_size.map(|d| d as f64);
        let t = &self.to_intermediate;
        let corners = [[0.0, 0.0], [w, 0.0], [0.0, h], [w, h]]
            .map(|[x, y]| [0, 1].map(|i| t[i][0] * x + t[i][1] * y + t[i][2]));
        let read = |i: usize| {
            let lo = corners.iter().map(|c| c[i]).fold(f64::INFINITY, f64::min);
            let hi = corners
                .iter()
                .map(|c| c[i])
                .fold(f64::NEG_INFINITY, f64::max);
            (
                (lo.floor() - 1.0).clamp(0.0, self.size[i] as f64) as usize,
                (hi.ceil() + 2.0).clamp(0.0, self.size[i] as f64) as usize,
            )
        };
        let (a, b) = (read(0), read(1));
        ([a.0, b.0], [a.1.max(a.0), b.1.max(b.0)])
    }

    /// Plane k's offset on the intermediate image: (whole pixels, fraction).
    pub fn plane_offset(&self, k: usize) -> [(isize, f32); 2] {
        [0, 1].map(|i| {
            let o = self.offset[i] - self.shear[i] * k as f64;
            let whole = o.floor();
            (whole as isize, (o - whole) as f32)
        })
    }
}

/// Where the fine pixels along one axis meet a plane offset by `o`
/// voxels (its `offset(k)`): pixel U's lower tap U / m − o, floored, and
/// the weight of the tap after it. At density 1 the plane's whole shift and
/// fraction serve every pixel (the occupancy masks then shift whole words).
#[derive(Clone, Copy)]
pub(crate) struct Along {
    m: usize,
    inverse: f64,
    o: f64,
    pub(crate) whole: isize,
    fraction: f32,
}

impl Along {
    pub(crate) fn new(o: f64, m: usize) -> Self {
        let whole = (-o).floor();
        Along {
            m,
            inverse: 1.0 / m as f64,
            o,
            whole: whole as isize,
            fraction: (-o - whole) as f32,
        }
    }

    #[inline(always)]
    pub(crate) fn at(&self, u: usize) -> (isize, f32) {
        if self.m == 1 {
            return (u as isize + self.whole, self.fraction);
        }
        let x = u as f64 * self.inverse - self.o;
        let low = x.floor();
        (low as isize, (x - low) as f32)
    }
}

/// A composited frame's stage, decided once.
#[derive(Clone, Debug, PartialEq)]
pub struct CompositePlan {
    pub shear_warp: ShearWarp,
    /// How the voxels get their shade (decided from the frame's shading).
    pub normals: Normals,
    /// Opacity by grey value, of a 1 mm layer.
    pub opacity: [f32; 256],
    /// The least grey value with any opacity (none: every voxel is
    /// transparent): every voxel with opacity is at least this grey, so the
    /// classification searches a scanline for them 64 voxels at a time.
    pub least_translucent: Option<u8>,
    /// Each grey value's opacity before the view in 4096ths (its base
    /// opacity without a gradient factor; 0: transparent, whatever the
    /// gradient, as the factor is at most 1).
    pub base: [u16; 256],
    /// Δ in mm: the exponent of the sample-distance correction.
    pub correction: f32,
    pub colour: [[u8; 3]; 256],
    pub grey: bool,
    pub gradient: Option<Ramp>,
    /// Per axis, the estimator's gain on a unit ramp times the spacing:
    /// the integer gradient over it is grey levels per mm.
    pub gradient_scale: [f64; 3],
    pub termination: f32,
    pub background: [u8; 3],
    /// The segment tables of a pre-integrated frame (none: the voxels are
    /// classified before resampling). A pre-integrated frame classifies
    /// every voxel at least `least_translucent` (one grey level below the
    /// least with opacity) with its gradient factor as `base`.
    pub pre_integration: Option<Box<crate::transfer_function::PreIntegration>>,
    /// Intermediate pixels per voxel along each in-plane axis: 1, or for a
    /// pre-integrated frame [`ShearWarp::output_density`].
    pub density: usize,
}

/// The most intermediate pixels per voxel (along each axis) a
/// pre-integrated frame or a projection takes: its work grows with their
/// square.
pub const MAX_DENSITY: usize = 4;

/// How an intensity projection reduces the resampled samples along a ray
/// to one value: its data, so that the projection stage is one loop for
/// every reduction ([`crate::projection`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Reduction {
    /// The largest sample: maximum intensity projection (MIP).
    Maximum,
    /// The smallest sample: minimum intensity projection (MinIP).
    Minimum,
    /// The mean of the samples: average intensity projection, the
    /// radiograph's look.
    Average,
}

impl Reduction {
    /// Every reduction, in the order the command line lists them.
    pub const ALL: &'static [Reduction] =
        &[Reduction::Maximum, Reduction::Minimum, Reduction::Average];

    /// The name the command line and the bindings use (`--blend NAME`).
    pub fn name(self) -> &'static str {
        match self {
            Reduction::Maximum => "mip",
            Reduction::Minimum => "minip",
            Reduction::Average => "average",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|r| r.name() == name)
    }

    /// Whether separate processing elements' projection images merge into
    /// the whole frame's by this reduction alone, in any order
    /// (`sort_last::merge_projection`).
    pub fn merges_across_elements(self) -> bool {
        match self {
            Reduction::Maximum | Reduction::Minimum => true,
            // A mean needs every element's sum and count, which the
            // projection image of (value, met) does not carry.
            Reduction::Average => false,
        }
    }
}

/// Most bits per gradient component a translucent frame's table takes:
/// 15-bit indices, the paper's table. A composited frame shades millions of
/// voxels, not one a pixel, so its table is built whole every frame (32768
/// entries, under a millisecond) rather than filled on demand; a 21-bit
/// table would cost 64 times that.
pub const TRANSLUCENT_TABLE_BITS: u32 = 5;

/// How a translucent frame's voxels get their shade, decided once a frame:
/// the index each voxel stores, and the shades it indexes.
#[derive(Clone, Debug, PartialEq)]
pub enum Normals {
    /// A gradient index of this format (the shades: the frame's table, or
    /// the ambient shade in every entry when there is no diffuse or specular term).
    Table(IndexFormat),
    /// The shade itself, lit in double precision (streaming only).
    Double,
}

/// An intensity projection's stage.
#[derive(Clone, Debug, PartialEq)]
pub struct ProjectionPlan {
    pub shear_warp: ShearWarp,
    pub reduction: Reduction,
    pub colour: [[u8; 3]; 256],
    pub grey: bool,
    /// MIP's depth cue (0: none): sample values scaled by 1 − cue · t.
    pub depth_cue: f32,
    /// Intermediate pixels per voxel along each in-plane axis
    /// ([`ShearWarp::output_density`]): a magnified projection reduces
    /// samples interpolated at the output's density, not a voxel-sized
    /// image blurred by the warp.
    pub density: usize,
}

/// One intermediate pixel: premultiplied colour (grey in [0]) and opacity.
pub type Accumulator = [f32; 4];

/// Entries of the sample-distance correction table: base opacities are
/// corrected at 12 bits (1/4096; the image moves by far less than a grey
/// level).
pub(crate) const CORRECTION_STEPS: usize = 4096;

/// `x.round() as u16` for x in 0..=4096 (NaN: 0), inline (see [`round_to_byte`]).
#[inline(always)]
pub(crate) fn round_base(x: f32) -> u16 {
    (x as f64 + 0.5) as u16
}
