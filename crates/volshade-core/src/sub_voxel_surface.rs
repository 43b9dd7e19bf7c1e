//! Sub-voxel surfaces: each output pixel's ray meets the surface between
//! the voxels, at the output's resolution.
//!
//! The paper's pipeline draws each visible voxel as a footprint of the
//! base image, which the last stage magnifies, so at a zoom of several
//! pixels per voxel silhouettes follow the voxel grid and a sphere shows
//! facets. This stage replaces the shading pass and the magnification for
//! frames that ask for it (`SurfaceDetail::SubVoxel`), and keeps what
//! visibility found: the merged key image says which voxel is in front at
//! each base pixel, and so bounds where each ray can first meet the
//! surface.
//!
//! For an output pixel the ray is the line of its (X, Y) through the
//! projection inverted ([`SurfaceRays`]). Where the trilinear
//! interpolation of the samples reaches the threshold, some corner of the
//! cell is opaque; that corner projects within `reach` base pixels of the
//! ray, and the front voxel of its pixel is at most as deep as it, so the
//! first crossing is no nearer than the shallowest front within reach less
//! the cell's depth `margin`, and no deeper than the deepest front plus
//! it. The ray marches that interval in half-voxel steps, starting a
//! cell's depth before the pixel's own front (from the interval's start
//! when the pixel has no front, or when the ray is already inside there:
//! a thin structure nearer than the own front, within reach, can be
//! missed; the sphere tests bound what that costs at silhouettes). The
//! crossing is bisected three times and the field taken as linear over
//! the last 1/16 voxel; the field's crossing at threshold − ½ is the
//! continuous form of "value ≥ threshold". The point is shaded with
//! the estimator's gradients of the cell's eight voxels interpolated
//! trilinearly, through the frame's own shading stage (table or double
//! precision), so the light, the table and the estimator are the frame's.
//! On a thick-slice grid the gradients are the stored grid's, interpolated
//! across the slices (the inserted planes' own differences step at every
//! slice: terraces).
//!
//! Silhouettes: a pixel whose centre ray's hit or miss differs from a
//! neighbour's is covered by the fraction of a 3 × 3 grid of sub-pixel
//! rays that hit, its shade their mean over the black background, so edges
//! are anti-aliased curves rather than voxel steps.
//!
//! The work grows with the output pixels covered, not the voxels. Every
//! pixel is a function of the volume, the plan and the key image alone,
//! computed in one order of floating-point operations, so the bytes are the
//! same for any thread count, CPU level and mode (streamed or static).

use crate::control_unit::EMPTY;
use crate::frame_plan::{FramePlan, SurfaceRays};
use crate::gradient_calculator::{
    gradient_at, gradient_at_spaced, Kernel, CENTRAL, CUBIC, SEPARABLE, SIDES,
};
use crate::image_resampling::CoveredImage;
use crate::processing_elements;
use crate::shading::{Shade, Shader};
use crate::volume::Volume;

/// Sub-pixel rays per axis of a silhouette pixel (odd: the middle one is
/// the centre ray pass 1 traced).
const EDGE_SAMPLES: usize = 3;
/// Bisection steps once the march brackets the crossing (to half a voxel
/// / 2³), before the last step interpolates the field linearly.
const REFINEMENTS: u32 = 3;
/// A centre ray that met nothing.
const MISS: u16 = u16::MAX;

/// The frame's shader, specialised: `$body` runs with `$s` bound to it.
/// The plan refines only frames shaded by one light from the gradient.
macro_rules! by_shader {
    ($plan:expr, |$s:ident| $body:expr) => {
        match Shader::new($plan) {
            Shader::OneTableMsb(mut $s) => $body,
            Shader::OneTableBlockFloat(mut $s) => $body,
            Shader::OneTableCube(mut $s) => $body,
            Shader::OneDouble(mut $s) => $body,
            _ => unreachable!("sub-voxel surfaces are planned for one light's gradient shading"),
        }
    };
}

/// The frame's output image from the merged `keys` of the base image:
/// every pixel's ray refined against `grid`, the frame's grid.
pub(crate) fn surface_pass(
    plan: &FramePlan,
    rays: &SurfaceRays,
    grid: &Volume,
    keys: &[u64],
) -> CoveredImage {
    let [width, height] = plan.image_size;
    let tracer = Tracer::new(plan, rays, grid, keys);
    // Pass 1: one ray through each pixel's centre.
    let mut centres = vec![MISS; width * height];
    processing_elements::for_each_band(plan.threads, &mut centres, width, |first, band| {
        by_shader!(plan, |s| tracer.centres(&mut s, first, band))
    });
    // Pass 2: silhouette pixels sampled 3 × 3, the others as their centre.
    let mut pixels = vec![[0u8; 2]; width * height];
    processing_elements::for_each_band(plan.threads, &mut pixels, width, |first, band| {
        by_shader!(plan, |s| tracer.finals(&mut s, &centres, first, band))
    });
    CoveredImage {
        width,
        height,
        covered: pixels.iter().map(|p| p[1] != 0).collect(),
        pixels: pixels.iter().map(|p| p[0]).collect(),
    }
}

/// A direct-mapped cache of the estimator's gradients at voxels: the
/// pixels of a magnified frame share the cells their rays end in.
struct GradientCache {
    tags: Vec<usize>,
    gradients: Vec<[i32; 3]>,
}

impl GradientCache {
    const BITS: u32 = 14;
    const SIZE: usize = 1 << Self::BITS;

    /// The slot of a voxel's stream index: a multiplicative hash, so that
    /// voxels a plane apart do not share slots.
    fn slot(index: usize) -> usize {
        ((index as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - Self::BITS)) as usize
    }

    fn new() -> Self {
        GradientCache {
            tags: vec![usize::MAX; Self::SIZE],
            gradients: vec![[0; 3]; Self::SIZE],
        }
    }
}

/// One frame's rays: what every pixel reads.
struct Tracer<'a> {
    plan: &'a FramePlan,
    rays: &'a SurfaceRays,
    grid: &'a Volume,
    /// Per base pixel, the shallowest and deepest front depth within
    /// reach (base pixels), or NaN where no voxel is within reach; and
    /// the pixel's own front's.
    fronts: Vec<[f64; 3]>,
    gradient: fn(&Volume, &Kernel, [usize; 3]) -> [i32; 3],
    /// A thick-slice grid's inserted planes: the axis, the planes per
    /// stored slice, and the estimator on the stored grid.
    thick: Option<(usize, usize, SpacedGradient)>,
}

/// The estimator's gradient on the stored grid of a resampled one.
type SpacedGradient = fn(&Volume, &Kernel, [usize; 3], usize, usize) -> [i32; 3];

impl<'a> Tracer<'a> {
    fn new(plan: &'a FramePlan, rays: &'a SurfaceRays, grid: &'a Volume, keys: &[u64]) -> Self {
        type Gradient = fn(&Volume, &Kernel, [usize; 3]) -> [i32; 3];
        let (gradient, spaced): (Gradient, SpacedGradient) = match plan.estimator.id() {
            CENTRAL => (gradient_at::<CENTRAL>, gradient_at_spaced::<CENTRAL>),
            CUBIC => (gradient_at::<CUBIC>, gradient_at_spaced::<CUBIC>),
            SIDES => (gradient_at::<SIDES>, gradient_at_spaced::<SIDES>),
            _ => (gradient_at::<SEPARABLE>, gradient_at_spaced::<SEPARABLE>),
        };
        Tracer {
            plan,
            rays,
            grid,
            fronts: fronts(plan.base_size, rays.reach, keys),
            gradient,
            thick: plan.resample.map(|r| (r.axis, r.factor, spaced)),
        }
    }

    /// Pass 1 over a band of whole rows from row `first`: each pixel's
    /// centre ray, its shade or [`MISS`].
    fn centres<S: Shade>(&self, shader: &mut S, first: usize, band: &mut [u16]) {
        let width = self.plan.image_size[0];
        let mut cache = GradientCache::new();
        for (i, out) in band.iter_mut().enumerate() {
            let (fx, fy) = (i % width, first + i / width);
            *out = self
                .trace(shader, &mut cache, fx as f64 + 0.5, fy as f64 + 0.5)
                .map_or(MISS, u16::from);
        }
    }

    /// Pass 2: each pixel's shade and whether it is covered; a pixel whose
    /// centre's hit differs from a neighbour's is sampled 3 × 3 (its centre
    /// ray among them).
    fn finals<S: Shade>(
        &self,
        shader: &mut S,
        centres: &[u16],
        first: usize,
        band: &mut [[u8; 2]],
    ) {
        let [width, height] = self.plan.image_size;
        let mut cache = GradientCache::new();
        for (k, out) in band.iter_mut().enumerate() {
            let (fx, fy) = (k % width, first + k / width);
            let i = fx + width * fy;
            let hit = centres[i] != MISS;
            let differs = |j: usize| (centres[j] != MISS) != hit;
            let edge = (fx > 0 && differs(i - 1))
                || (fx + 1 < width && differs(i + 1))
                || (fy > 0 && differs(i - width))
                || (fy + 1 < height && differs(i + width));
            *out = if edge {
                let (mut sum, mut hits) = match hit {
                    true => (centres[i] as u32, 1u32),
                    false => (0, 0),
                };
                for sy in 0..EDGE_SAMPLES {
                    for sx in 0..EDGE_SAMPLES {
                        if 2 * sx + 1 == EDGE_SAMPLES && 2 * sy + 1 == EDGE_SAMPLES {
                            continue;
                        }
                        let at =
                            |f: usize, s: usize| f as f64 + (s as f64 + 0.5) / EDGE_SAMPLES as f64;
                        if let Some(shade) = self.trace(shader, &mut cache, at(fx, sx), at(fy, sy))
                        {
                            sum += shade as u32;
                            hits += 1;
                        }
                    }
                }
                let n = (EDGE_SAMPLES * EDGE_SAMPLES) as u32;
                [((sum + n / 2) / n) as u8, (hits > 0) as u8]
            } else if hit {
                [centres[i] as u8, 1]
            } else {
                [0, 0]
            };
        }
    }

    /// The shade where the ray through output position (`x`, `y`) (pixels
    /// from the image's top left corner) first meets the surface, if it
    /// does within the bounds the fronts give.
    fn trace<S: Shade>(
        &self,
        shader: &mut S,
        cache: &mut GradientCache,
        x: f64,
        y: f64,
    ) -> Option<u8> {
        let plan = self.plan;
        let rays = self.rays;
        let [bw, bh] = plan.base_size;
        let [w, h] = plan.image_size;
        let m = plan.magnification;
        // The base image's continuous coordinate (pixel i spans [i, i+1)).
        let bx = bw as f64 / 2.0 + (x - w as f64 / 2.0) / m;
        let by = bh as f64 / 2.0 + (y - h as f64 / 2.0) / m;
        if !(bx >= 0.0 && by >= 0.0 && bx < bw as f64 && by < bh as f64) {
            return None;
        }
        let [near, far, own] = self.fronts[bx as usize + bw * by as usize];
        if near.is_nan() {
            return None;
        }
        let start: [f64; 3] =
            std::array::from_fn(|a| rays.origin[a] + bx * rays.per_x[a] + by * rays.per_y[a]);
        let at = |d: f64| -> [f64; 3] { std::array::from_fn(|a| start[a] + d * rays.per_depth[a]) };
        let (bound, last) = (near - rays.margin, far + rays.margin);
        let level = rays.level;
        // From a cell's depth before the pixel's own front; from the bound
        // when it has none, or when the ray is already inside there.
        let mut first = if own.is_nan() {
            bound
        } else {
            (own - rays.margin).max(bound)
        };
        let mut high = self.field(at(first));
        if high >= level && first > bound {
            first = bound;
            high = self.field(at(first));
        }
        let (mut below, mut above) = (first, first);
        let mut low = 0.0f32;
        while high < level {
            if above > last {
                return None;
            }
            (below, low) = (above, high);
            above += rays.step;
            high = self.field(at(above));
        }
        if above > below {
            for _ in 0..REFINEMENTS {
                let mid = 0.5 * (below + above);
                let value = self.field(at(mid));
                if value >= level {
                    (above, high) = (mid, value);
                } else {
                    (below, low) = (mid, value);
                }
            }
        }
        // The field is nearly linear over 1/16 voxel: its crossing there.
        let t = ((level - low) / (high - low).max(f32::MIN_POSITIVE)).clamp(0.0, 1.0) as f64;
        let point = at(below + t * (above - below));
        Some(self.shade(shader, cache, point))
    }

    /// The trilinear interpolation of the grid at `p` (voxel index
    /// units), 0 outside it.
    #[inline]
    fn field(&self, p: [f64; 3]) -> f32 {
        let [nx, ny, nz] = self.grid.dims();
        let voxels = self.grid.voxels();
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        if p[0] >= 0.0 && p[1] >= 0.0 && p[2] >= 0.0 {
            // Truncation is the floor here.
            let [x0, y0, z0] = p.map(|v| v as usize);
            if x0 + 1 < nx && y0 + 1 < ny && z0 + 1 < nz {
                // Inside: the eight samples with no checks of their own.
                let t = [
                    (p[0] - x0 as f64) as f32,
                    (p[1] - y0 as f64) as f32,
                    (p[2] - z0 as f64) as f32,
                ];
                let i = x0 + nx * (y0 + ny * z0);
                let cell = &voxels[i..=i + nx * ny + nx + 1];
                let v = |k: usize| cell[k] as f32;
                let plane = |i: usize| {
                    lerp(
                        lerp(v(i), v(i + 1), t[0]),
                        lerp(v(i + nx), v(i + nx + 1), t[0]),
                        t[1],
                    )
                };
                return lerp(plane(0), plane(nx * ny), t[2]);
            }
        }
        let base = p.map(f64::floor);
        let t = [0, 1, 2].map(|a| (p[a] - base[a]) as f32);
        let [x0, y0, z0] = base.map(|b| b as i64);
        let fetch = |x: i64, y: i64, z: i64| -> f32 {
            if x < 0 || y < 0 || z < 0 || x >= nx as i64 || y >= ny as i64 || z >= nz as i64 {
                0.0
            } else {
                voxels[x as usize + nx * (y as usize + ny * z as usize)] as f32
            }
        };
        let plane = |z: i64| {
            lerp(
                lerp(fetch(x0, y0, z), fetch(x0 + 1, y0, z), t[0]),
                lerp(fetch(x0, y0 + 1, z), fetch(x0 + 1, y0 + 1, z), t[0]),
                t[1],
            )
        };
        lerp(plane(z0), plane(z0 + 1), t[2])
    }

    /// The shade at surface point `p`: the cell's eight gradients
    /// interpolated trilinearly, through the frame's shader. On a grid with
    /// inserted planes the cell is the stored grid's (its corners on the
    /// stored slices either side, the estimator's gradients there on the
    /// stored grid), so the shade varies smoothly across the slices rather
    /// than stepping at each: the estimator on the inserted planes would
    /// difference linear blends, a gradient constant between two slices
    /// that jumps at every slice.
    fn shade<S: Shade>(&self, shader: &mut S, cache: &mut GradientCache, p: [f64; 3]) -> u8 {
        let dims = self.grid.dims();
        let mut base = p.map(f64::floor);
        // The corners' distance along each axis (the gradient's scale).
        let mut side = [1usize; 3];
        if let Some((axis, k, _)) = self.thick {
            let slices = (dims[axis] - 1) / k;
            let j = (p[axis] / k as f64)
                .floor()
                .clamp(0.0, slices.saturating_sub(1) as f64);
            base[axis] = j * k as f64;
            side[axis] = k;
        }
        let t = [0, 1, 2].map(|a| (p[a] - base[a]) / side[a] as f64);
        let b = base.map(|v| v as i64);
        let mut g = [0.0f64; 3];
        for corner in 0..8 {
            let c: [i64; 3] = std::array::from_fn(|a| b[a] + ((corner >> a) & 1) * side[a] as i64);
            let weight: f64 = (0..3)
                .map(|a| {
                    if (corner >> a) & 1 == 1 {
                        t[a]
                    } else {
                        1.0 - t[a]
                    }
                })
                .product();
            if weight == 0.0 || (0..3).any(|a| c[a] < 0 || c[a] >= dims[a] as i64) {
                continue;
            }
            let voxel = c.map(|v| v as usize);
            let index = voxel[0] + dims[0] * (voxel[1] + dims[1] * voxel[2]);
            let slot = GradientCache::slot(index);
            if cache.tags[slot] != index {
                cache.tags[slot] = index;
                cache.gradients[slot] = match self.thick {
                    Some((axis, k, spaced)) => spaced(self.grid, &self.plan.kernel, voxel, axis, k),
                    None => (self.gradient)(self.grid, &self.plan.kernel, voxel),
                };
            }
            for a in 0..3 {
                g[a] += weight * cache.gradients[slot][a] as f64 / side[a] as f64;
            }
        }
        let nearest: [usize; 3] = std::array::from_fn(|a| {
            (p[a].round().max(0.0) as usize).min(dims[a].saturating_sub(1))
        });
        shader.shade(g.map(|v| v.round() as i32), nearest, 0)
    }
}

/// Per base pixel, the shallowest and deepest front depth (base pixels)
/// among the covered pixels within `reach` on each axis (NaN if none), and
/// its own front's (NaN if uncovered).
fn fronts([width, height]: [usize; 2], reach: usize, keys: &[u64]) -> Vec<[f64; 3]> {
    let depth = |key: u64| ((key >> 32) as i64 - (1i64 << 31)) as f64 / 256.0;
    let none = [f64::INFINITY, f64::NEG_INFINITY];
    let widen = |a: [f64; 2], b: [f64; 2]| [a[0].min(b[0]), a[1].max(b[1])];
    let mut rows = vec![none; width * height];
    for y in 0..height {
        for x in 0..width {
            let mut bound = none;
            for k in
                &keys[y * width + x.saturating_sub(reach)..=y * width + (x + reach).min(width - 1)]
            {
                if *k != EMPTY {
                    let d = depth(*k);
                    bound = widen(bound, [d, d]);
                }
            }
            rows[y * width + x] = bound;
        }
    }
    let mut out = vec![[f64::NAN; 3]; width * height];
    for y in 0..height {
        for x in 0..width {
            let mut bound = none;
            for yy in y.saturating_sub(reach)..=(y + reach).min(height - 1) {
                bound = widen(bound, rows[yy * width + x]);
            }
            let key = keys[y * width + x];
            let own = if key == EMPTY { f64::NAN } else { depth(key) };
            if bound[0] <= bound[1] {
                out[y * width + x] = [bound[0], bound[1], own];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests;
