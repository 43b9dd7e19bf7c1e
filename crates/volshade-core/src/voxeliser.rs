//! The voxeliser (section 6 of the paper): analytic solids turned into grey
//! volumes by partial-volume supersampling.
//!
//! Each voxel is divided into S×S×S sub-points placed at the centres of a
//! regular sub-grid; the voxel's value is the number of sub-points inside the
//! solid, reduced to 8 bits as `round(count · 255 / S³)`, so a voxel wholly
//! inside is 255 and one wholly outside is 0. The paper's sphere is 64³ voxels
//! with S = 16.
//!
//! Coordinates are in voxel index units: voxel (i, j, k) has its centre at
//! (i, j, k) and covers the unit cube around it. The default centre of every
//! solid is the centre of the grid, ((nx−1)/2, (ny−1)/2, (nz−1)/2).
//!
//! Only voxels the surface can pass through are supersampled: each solid has a
//! 1-Lipschitz bound on its signed distance, and a voxel whose centre is
//! farther than the voxel half-diagonal (√3/2) from the surface by that bound
//! is wholly inside or wholly outside. This is exact, not an approximation:
//! the sub-point count of such a voxel is 0 or S³ by construction.
//!
//! Every solid also knows its exact outward normal, so tests and the paper's
//! Figure 10 can shade a voxel with the normal its surface really has.

use crate::error::{out_of_range, Error};
use crate::volume::{check_dimensions, Volume};
use std::ops::Range;

/// An analytic solid in voxel index coordinates. Cylinders and tori have their
/// axis along z; boxes are axis-aligned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    Sphere {
        centre: [f64; 3],
        radius: f64,
    },
    Ellipsoid {
        centre: [f64; 3],
        radii: [f64; 3],
    },
    Box {
        centre: [f64; 3],
        half_extents: [f64; 3],
    },
    Cylinder {
        centre: [f64; 3],
        radius: f64,
        half_length: f64,
    },
    Torus {
        centre: [f64; 3],
        major_radius: f64,
        minor_radius: f64,
    },
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn length(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn normalised(a: [f64; 3]) -> [f64; 3] {
    let l = length(a);
    if l > 0.0 {
        [a[0] / l, a[1] / l, a[2] / l]
    } else {
        [0.0, 0.0, 0.0]
    }
}

impl Shape {
    /// The solid's centre.
    pub fn centre(&self) -> [f64; 3] {
        match *self {
            Shape::Sphere { centre, .. }
            | Shape::Ellipsoid { centre, .. }
            | Shape::Box { centre, .. }
            | Shape::Cylinder { centre, .. }
            | Shape::Torus { centre, .. } => centre,
        }
    }

    /// Whether the point p lies inside (the boundary counts as inside).
    pub fn contains(&self, p: [f64; 3]) -> bool {
        let d = sub(p, self.centre());
        match *self {
            Shape::Sphere { radius, .. } => {
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2] <= radius * radius
            }
            Shape::Ellipsoid { radii, .. } => {
                let q = [d[0] / radii[0], d[1] / radii[1], d[2] / radii[2]];
                q[0] * q[0] + q[1] * q[1] + q[2] * q[2] <= 1.0
            }
            Shape::Box { half_extents, .. } => {
                d[0].abs() <= half_extents[0]
                    && d[1].abs() <= half_extents[1]
                    && d[2].abs() <= half_extents[2]
            }
            Shape::Cylinder {
                radius,
                half_length,
                ..
            } => d[0] * d[0] + d[1] * d[1] <= radius * radius && d[2].abs() <= half_length,
            Shape::Torus {
                major_radius,
                minor_radius,
                ..
            } => {
                let ring = (d[0] * d[0] + d[1] * d[1]).sqrt() - major_radius;
                ring * ring + d[2] * d[2] <= minor_radius * minor_radius
            }
        }
    }

    /// A signed distance bound: negative inside, positive outside, and
    /// 1-Lipschitz, so |bound(p)| never exceeds the true distance to the surface.
    pub fn distance_bound(&self, p: [f64; 3]) -> f64 {
        let d = sub(p, self.centre());
        match *self {
            Shape::Sphere { radius, .. } => length(d) - radius,
            Shape::Ellipsoid { radii, .. } => {
                // |d/r| has gradient at most 1/min(r): scaled by min(r) it is 1-Lipschitz.
                let q = [d[0] / radii[0], d[1] / radii[1], d[2] / radii[2]];
                let min_r = radii[0].min(radii[1]).min(radii[2]);
                (length(q) - 1.0) * min_r
            }
            Shape::Box { half_extents, .. } => {
                let q = [
                    d[0].abs() - half_extents[0],
                    d[1].abs() - half_extents[1],
                    d[2].abs() - half_extents[2],
                ];
                let outside = length([q[0].max(0.0), q[1].max(0.0), q[2].max(0.0)]);
                outside + q[0].max(q[1]).max(q[2]).min(0.0)
            }
            Shape::Cylinder {
                radius,
                half_length,
                ..
            } => {
                let q = [
                    (d[0] * d[0] + d[1] * d[1]).sqrt() - radius,
                    d[2].abs() - half_length,
                ];
                let outside = (q[0].max(0.0).powi(2) + q[1].max(0.0).powi(2)).sqrt();
                outside + q[0].max(q[1]).min(0.0)
            }
            Shape::Torus {
                major_radius,
                minor_radius,
                ..
            } => {
                let ring = (d[0] * d[0] + d[1] * d[1]).sqrt() - major_radius;
                (ring * ring + d[2] * d[2]).sqrt() - minor_radius
            }
        }
    }

    /// The exact outward unit normal of the surface point nearest p (for the
    /// ellipsoid: the surface point on the ray from the centre through p). At
    /// the centre of a sphere, or on the axis of a torus, the normal is
    /// undefined and (0, 0, 0) is returned.
    pub fn normal(&self, p: [f64; 3]) -> [f64; 3] {
        let d = sub(p, self.centre());
        match *self {
            Shape::Sphere { .. } => normalised(d),
            Shape::Ellipsoid { radii, .. } => {
                let q = [d[0] / radii[0], d[1] / radii[1], d[2] / radii[2]];
                let s = length(q);
                if s == 0.0 {
                    return [0.0; 3];
                }
                // On the surface point d/s the implicit gradient is (d/s)/r².
                normalised([
                    d[0] / (radii[0] * radii[0]),
                    d[1] / (radii[1] * radii[1]),
                    d[2] / (radii[2] * radii[2]),
                ])
            }
            Shape::Box { half_extents, .. } => {
                let q = [
                    d[0].abs() - half_extents[0],
                    d[1].abs() - half_extents[1],
                    d[2].abs() - half_extents[2],
                ];
                let axis = if q[0] >= q[1] && q[0] >= q[2] {
                    0
                } else if q[1] >= q[2] {
                    1
                } else {
                    2
                };
                let mut n = [0.0; 3];
                n[axis] = if d[axis] < 0.0 { -1.0 } else { 1.0 };
                n
            }
            Shape::Cylinder {
                radius,
                half_length,
                ..
            } => {
                let r = (d[0] * d[0] + d[1] * d[1]).sqrt();
                if r - radius >= d[2].abs() - half_length && r > 0.0 {
                    [d[0] / r, d[1] / r, 0.0]
                } else {
                    [0.0, 0.0, if d[2] < 0.0 { -1.0 } else { 1.0 }]
                }
            }
            Shape::Torus { major_radius, .. } => {
                let r = (d[0] * d[0] + d[1] * d[1]).sqrt();
                if r == 0.0 {
                    return [0.0; 3];
                }
                let ring = [d[0] / r * major_radius, d[1] / r * major_radius, 0.0];
                normalised(sub(d, ring))
            }
        }
    }
}

/// A generated volume: a solid, the grid it is voxelised into and the
/// supersampling factor. Named on the command line where a file would be,
/// for example `sphere` or `sphere:size=64,radius=24,supersample=16`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeneratedVolume {
    pub shape: Shape,
    pub dims: [usize; 3],
    /// Sub-points per voxel edge, 1..=64.
    pub supersample: u32,
}

/// The largest supersampling factor: 64³ sub-points per voxel.
pub const MAX_SUPERSAMPLE: u32 = 64;
/// The largest generated grid edge: generated volumes stay under 1 GiB.
pub const MAX_GENERATED_DIMENSION: usize = 1024;

/// Names accepted by [`GeneratedVolume::parse`].
pub const SHAPE_NAMES: [&str; 5] = ["sphere", "ellipsoid", "box", "cylinder", "torus"];

impl GeneratedVolume {
    /// The paper's sphere: 64³ voxels, 16³ sub-points, radius 24, centred.
    pub fn paper_sphere() -> Self {
        GeneratedVolume::parse("sphere").expect("the default sphere specification is valid")
    }

    /// Whether `text` names a generated volume (as opposed to a file).
    pub fn is_spec(text: &str) -> bool {
        let name = text.split(':').next().unwrap_or("");
        SHAPE_NAMES.contains(&name)
    }

    /// Parse `NAME[:key=value,...]`. Keys: `size` (N or X,Y,Z), `supersample`,
    /// `centre` (X,Y,Z) and per solid `radius` (sphere, cylinder), `radii`
    /// (ellipsoid, A,B,C), `half` (box half-extents, X,Y,Z), `length`
    /// (cylinder, full length), `major` and `minor` (torus). A value with
    /// commas simply continues until the next `key=`. Defaults scale with the
    /// smallest dimension m: sphere radius 3m/8 (24 at 64), ellipsoid radii
    /// 0.42m, 0.32m, 0.22m, box half-extents 0.3m, 0.22m, 0.15m, cylinder radius
    /// 0.25m and length 0.7m, torus radii 0.28m and 0.11m.
    pub fn parse(text: &str) -> Result<Self, Error> {
        let fail = |reason: String| Error::ShapeSpec {
            spec: text.to_string(),
            reason,
        };
        let (name, rest) = match text.split_once(':') {
            Some((n, r)) => (n, r),
            None => (text, ""),
        };
        if !SHAPE_NAMES.contains(&name) {
            return Err(fail(format!(
                "unknown solid '{name}'; one of {}",
                SHAPE_NAMES.join(", ")
            )));
        }
        // Split into key=value pairs, letting bare tokens extend the last value.
        let mut pairs: Vec<(String, Vec<f64>)> = Vec::new();
        for token in rest.split(',').filter(|t| !t.is_empty()) {
            let (key, value) = match token.split_once('=') {
                Some((k, v)) => (Some(k.trim()), v.trim()),
                None => (None, token.trim()),
            };
            let number: f64 = value
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    fail(format!(
                        "'{}' is not a finite number",
                        crate::error::shown(value)
                    ))
                })?;
            match key {
                Some(k) => pairs.push((k.to_string(), vec![number])),
                None => match pairs.last_mut() {
                    Some(last) => last.1.push(number),
                    None => {
                        return Err(fail(format!(
                            "'{}' has no key; write key=value",
                            crate::error::shown(token)
                        )))
                    }
                },
            }
        }
        let allowed: &[&str] = match name {
            "sphere" => &["size", "supersample", "centre", "radius"],
            "ellipsoid" => &["size", "supersample", "centre", "radii"],
            "box" => &["size", "supersample", "centre", "half"],
            "cylinder" => &["size", "supersample", "centre", "radius", "length"],
            _ => &["size", "supersample", "centre", "major", "minor"],
        };
        for (key, _) in &pairs {
            if !allowed.contains(&key.as_str()) {
                return Err(fail(format!(
                    "unknown key '{key}' for {name}; keys: {}",
                    allowed.join(", ")
                )));
            }
        }
        let get = |key: &str| {
            pairs
                .iter()
                .rev()
                .find(|(k, _)| k == key)
                .map(|(_, v)| v.clone())
        };
        let triple = |key: &str, values: Vec<f64>| -> Result<[f64; 3], Error> {
            match values.as_slice() {
                [v] => Ok([*v; 3]),
                [a, b, c] => Ok([*a, *b, *c]),
                _ => Err(fail(format!("{key} takes one or three numbers"))),
            }
        };
        let scalar = |key: &str, values: Vec<f64>| -> Result<f64, Error> {
            match values.as_slice() {
                [v] => Ok(*v),
                _ => Err(fail(format!("{key} takes one number"))),
            }
        };

        let dims = match get("size") {
            None => [64; 3],
            Some(v) => {
                let t = triple("size", v)?;
                let mut dims = [0usize; 3];
                for (d, s) in dims.iter_mut().zip(t) {
                    if s.fract() != 0.0 || !(1.0..=MAX_GENERATED_DIMENSION as f64).contains(&s) {
                        return Err(fail(format!(
                            "size {} is outside 1..={MAX_GENERATED_DIMENSION} or not a whole number",
                            crate::error::number(s)
                        )));
                    }
                    *d = s as usize;
                }
                dims
            }
        };
        check_dimensions(dims)?;
        let supersample = match get("supersample") {
            None => 16,
            Some(v) => {
                let s = scalar("supersample", v)?;
                if s.fract() != 0.0 || !(1.0..=MAX_SUPERSAMPLE as f64).contains(&s) {
                    return Err(fail(format!(
                        "supersample {} is outside 1..={MAX_SUPERSAMPLE} or not a whole number",
                        crate::error::number(s)
                    )));
                }
                s as u32
            }
        };
        let centre = match get("centre") {
            None => dims.map(|d| (d as f64 - 1.0) / 2.0),
            Some(v) => triple("centre", v)?,
        };
        let m = dims[0].min(dims[1]).min(dims[2]) as f64;
        let positive = |key: &str, v: f64| -> Result<f64, Error> {
            if v > 0.0 {
                Ok(v)
            } else {
                Err(fail(format!(
                    "{key} is {}; it must be greater than 0",
                    crate::error::number(v)
                )))
            }
        };
        let positive3 = |key: &str, v: [f64; 3]| -> Result<[f64; 3], Error> {
            for x in v {
                positive(key, x)?;
            }
            Ok(v)
        };
        let shape = match name {
            "sphere" => Shape::Sphere {
                centre,
                radius: positive(
                    "radius",
                    get("radius").map_or(Ok(0.375 * m), |v| scalar("radius", v))?,
                )?,
            },
            "ellipsoid" => Shape::Ellipsoid {
                centre,
                radii: positive3(
                    "radii",
                    get("radii")
                        .map_or(Ok([0.42 * m, 0.32 * m, 0.22 * m]), |v| triple("radii", v))?,
                )?,
            },
            "box" => Shape::Box {
                centre,
                half_extents: positive3(
                    "half",
                    get("half").map_or(Ok([0.3 * m, 0.22 * m, 0.15 * m]), |v| triple("half", v))?,
                )?,
            },
            "cylinder" => Shape::Cylinder {
                centre,
                radius: positive(
                    "radius",
                    get("radius").map_or(Ok(0.25 * m), |v| scalar("radius", v))?,
                )?,
                half_length: positive(
                    "length",
                    get("length").map_or(Ok(0.7 * m), |v| scalar("length", v))?,
                )? / 2.0,
            },
            _ => {
                let major = positive(
                    "major",
                    get("major").map_or(Ok(0.28 * m), |v| scalar("major", v))?,
                )?;
                let minor = positive(
                    "minor",
                    get("minor").map_or(Ok(0.11 * m), |v| scalar("minor", v))?,
                )?;
                if minor >= major {
                    return Err(fail(format!(
                        "minor radius {} must be smaller than major radius {}",
                        crate::error::number(minor),
                        crate::error::number(major)
                    )));
                }
                Shape::Torus {
                    centre,
                    major_radius: major,
                    minor_radius: minor,
                }
            }
        };
        let generated = GeneratedVolume {
            shape,
            dims,
            supersample,
        };
        generated.check_cost().map_err(fail)?;
        Ok(generated)
    }

    /// The sub-points voxelising tests, about: the voxels within a
    /// half-diagonal of the surface (its area times √3, at most the grid)
    /// times supersample³.
    pub fn sub_points(&self) -> f64 {
        let area = match self.shape {
            Shape::Sphere { radius, .. } => 4.0 * std::f64::consts::PI * radius * radius,
            Shape::Ellipsoid { radii, .. } => {
                let r = radii.iter().cloned().fold(0.0, f64::max);
                4.0 * std::f64::consts::PI * r * r
            }
            Shape::Box {
                half_extents: h, ..
            } => 8.0 * (h[0] * h[1] + h[1] * h[2] + h[0] * h[2]),
            Shape::Cylinder {
                radius,
                half_length,
                ..
            } => 2.0 * std::f64::consts::PI * radius * (2.0 * half_length + radius),
            Shape::Torus {
                major_radius,
                minor_radius,
                ..
            } => 4.0 * std::f64::consts::PI.powi(2) * major_radius * minor_radius,
        };
        let voxels = self.dims.iter().map(|&d| d as f64).product::<f64>();
        (area * 3f64.sqrt()).min(voxels) * (self.supersample as f64).powi(3)
    }

    /// Refuse parameters that combine into minutes of voxelising.
    fn check_cost(&self) -> Result<(), String> {
        let cost = self.sub_points();
        if cost <= MAX_SUB_POINTS {
            return Ok(());
        }
        let most = (1..self.supersample)
            .rev()
            .find(|&s| {
                GeneratedVolume {
                    supersample: s,
                    ..*self
                }
                .sub_points()
                    <= MAX_SUB_POINTS
            })
            .unwrap_or(1);
        Err(format!(
            "supersample {} at this size tests about {cost:.1e} sub-points, minutes of work (at most {MAX_SUB_POINTS:.1e}); supersample {most} or less here",
            self.supersample
        ))
    }

    /// Voxelise with up to `threads` threads (the result does not depend on it).
    pub fn voxelise(&self, threads: usize) -> Result<Volume, Error> {
        voxelise(&self.shape, self.dims, self.supersample, threads)
    }

    /// Voxelise planes `planes` only: a [`Volume::slab`] equal to those
    /// planes of [`GeneratedVolume::voxelise`] (each plane is a function of
    /// its position alone), so processing elements in other processes make
    /// their own shares of a volume none of them could hold whole.
    pub fn voxelise_planes(&self, planes: Range<usize>, threads: usize) -> Result<Volume, Error> {
        voxelise_planes(&self.shape, self.dims, self.supersample, planes, threads)
    }
}

/// Most sub-points a generated volume may cost (about ten seconds on two
/// cores).
pub const MAX_SUB_POINTS: f64 = (1u64 << 34) as f64;

/// Voxelise `shape` into a grid of `dims` voxels with `supersample`³
/// sub-points per voxel, on up to `threads` threads (each owns a slab of
/// planes; the bytes do not depend on the thread count).
pub fn voxelise(
    shape: &Shape,
    dims: [usize; 3],
    supersample: u32,
    threads: usize,
) -> Result<Volume, Error> {
    voxelise_planes(shape, dims, supersample, 0..dims[2], threads)
}

/// [`voxelise`] of planes `planes` alone, as a [`Volume::slab`] (the whole
/// volume when `planes` is all of them).
pub fn voxelise_planes(
    shape: &Shape,
    dims: [usize; 3],
    supersample: u32,
    planes: Range<usize>,
    threads: usize,
) -> Result<Volume, Error> {
    check_dimensions(dims)?;
    if !(1..=MAX_SUPERSAMPLE).contains(&supersample) {
        return Err(out_of_range("supersample", supersample, "1..=64"));
    }
    let [nx, ny, _] = dims;
    planes_of(dims, planes, threads, |z, plane_voxels| {
        voxelise_plane(shape, [nx, ny], z, supersample, plane_voxels)
    })
}

/// A volume (or a slab of one: `planes`) whose plane z is `fill(z, plane)`,
/// planes on `threads` processing elements.
fn planes_of(
    dims: [usize; 3],
    planes: Range<usize>,
    threads: usize,
    fill: impl Fn(usize, &mut [u8]) + Sync,
) -> Result<Volume, Error> {
    check_dimensions(dims)?;
    if planes.start >= planes.end || planes.end > dims[2] {
        return Err(Error::Planes {
            planes,
            nz: dims[2],
        });
    }
    let [nx, ny, _] = dims;
    let mut voxels = vec![0u8; nx * ny * planes.len()];
    let jobs: Vec<(usize, &mut [u8])> = voxels
        .chunks_mut(nx * ny)
        .enumerate()
        .map(|(k, plane)| (planes.start + k, plane))
        .collect();
    crate::processing_elements::for_each(threads, jobs, |(z, plane)| fill(z, plane));
    if planes == (0..dims[2]) {
        Volume::new(dims, [1.0; 3], voxels)
    } else {
        Volume::slab(dims, [1.0; 3], planes, voxels)
    }
}

/// A generated volume of unit spacing, every voxel `value(x, y, z)`,
/// planes on `threads` processing elements (the bytes do not depend on it).
fn voxel_field(
    dims: [usize; 3],
    planes: Range<usize>,
    threads: usize,
    value: impl Fn(usize, usize, usize) -> u8 + Sync,
) -> Result<Volume, Error> {
    let [nx, ny, _] = dims;
    planes_of(dims, planes, threads, |z, plane| {
        for y in 0..ny {
            for x in 0..nx {
                plane[x + nx * y] = value(x, y, z);
            }
        }
    })
}

/// A uniform number in 0..1 from a seed, a position and a stream k: the
/// phantoms' noise, a function of these alone (so of no thread count).
fn position_hash(seed: u64, position: [i64; 3], k: u64) -> f64 {
    let mut h = seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    for c in position {
        h = (h ^ c as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        h ^= h >> 31;
    }
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// A noisy head phantom, the hard case for a surface renderer: soft tissue
/// whose grey values stay below 128 but vary smoothly (value noise, 8-voxel
/// cells) with fine noise on top, a thin bright shell around it (a skull,
/// two to three voxels thick), 48 small bright spheres inside, and faint
/// noise in the air. At threshold 128 the shell and the spheres are the
/// surface; every voxel is a function of its position and `seed` alone, so
/// the bytes do not depend on the thread count.
pub fn noisy_phantom(dims: [usize; 3], seed: u64, threads: usize) -> Result<Volume, Error> {
    noisy_phantom_planes(dims, seed, 0..dims[2], threads)
}

/// Planes `planes` of [`noisy_phantom`], as a [`Volume::slab`].
pub fn noisy_phantom_planes(
    dims: [usize; 3],
    seed: u64,
    planes: Range<usize>,
    threads: usize,
) -> Result<Volume, Error> {
    check_dimensions(dims)?;
    let [nx, ny, nz] = dims;
    let hash = |x: i64, y: i64, z: i64, k: u64| position_hash(seed, [x, y, z], k);
    let half = [nx, ny, nz].map(|n| n as f64 / 2.0);
    let radii = [0.85, 0.75, 0.9];
    let shell = 2.5 / half[0].min(half[1]).min(half[2]);
    let spheres: Vec<([f64; 3], f64, f64)> = (0..48)
        .map(|k| {
            let u = [0, 1, 2].map(|a| hash(k, a, -1, 7) * 2.0 - 1.0);
            let centre = [0, 1, 2].map(|a| half[a] + 0.55 * radii[a] * u[a] * half[a]);
            (
                centre,
                2.0 + 5.0 * hash(k, 3, -1, 7),
                150.0 + 100.0 * hash(k, 4, -1, 7),
            )
        })
        .collect();
    let smooth = |x: f64, y: f64, z: f64| -> f64 {
        let cell = 8.0;
        let (gx, gy, gz) = (x / cell, y / cell, z / cell);
        let (ix, iy, iz) = (gx.floor(), gy.floor(), gz.floor());
        let f = |t: f64| t * t * (3.0 - 2.0 * t);
        let (tx, ty, tz) = (f(gx - ix), f(gy - iy), f(gz - iz));
        let mut v = 0.0;
        for (dz, wz) in [(0, 1.0 - tz), (1, tz)] {
            for (dy, wy) in [(0, 1.0 - ty), (1, ty)] {
                for (dx, wx) in [(0, 1.0 - tx), (1, tx)] {
                    let h = hash(ix as i64 + dx, iy as i64 + dy, iz as i64 + dz, 1);
                    v += wx * wy * wz * h;
                }
            }
        }
        v
    };
    voxel_field(dims, planes, threads, |x, y, z| {
        let (xf, yf, zf) = (x as f64, y as f64, z as f64);
        let p = [xf, yf, zf];
        let r = (0..3)
            .map(|a| ((p[a] - half[a]) / (radii[a] * half[a])).powi(2))
            .sum::<f64>()
            .sqrt();
        let fine = hash(x as i64, y as i64, z as i64, 2);
        let value = if r < 1.0 - shell {
            let inside = spheres.iter().find(|(c, radius, _)| {
                (0..3).map(|a| (p[a] - c[a]).powi(2)).sum::<f64>() < radius * radius
            });
            match inside {
                Some((_, _, grey)) => grey - 20.0 * fine,
                None => 40.0 + 60.0 * smooth(xf, yf, zf) + 15.0 * fine,
            }
        } else if r < 1.0 {
            190.0 + 40.0 * smooth(xf + 100.0, yf, zf) + 20.0 * fine
        } else {
            12.0 * fine
        };
        value.clamp(0.0, 255.0) as u8
    })
}

/// A CT-angiogram-like test volume: a soft-tissue cylinder (grey about
/// 90, with smooth and fine noise) holding contrast-filled vessels — a
/// trunk along z and branches winding around it, each a tube of radius 1.5
/// to 4 voxels at grey 200 to 240 — and one denser, larger but dimmer
/// "bone" block (grey 150) that is bright to a surface but not the
/// brightest along any ray. In a maximum intensity projection the vessels
/// are the brightest pixels; as a surface at a soft-tissue threshold they
/// are hidden. Every voxel is a function of its position and `seed`.
pub fn vessel_phantom(dims: [usize; 3], seed: u64, threads: usize) -> Result<Volume, Error> {
    vessel_phantom_planes(dims, seed, 0..dims[2], threads)
}

/// Planes `planes` of [`vessel_phantom`], as a [`Volume::slab`].
pub fn vessel_phantom_planes(
    dims: [usize; 3],
    seed: u64,
    planes: Range<usize>,
    threads: usize,
) -> Result<Volume, Error> {
    check_dimensions(dims)?;
    let [nx, ny, nz] = dims;
    let hash = |x: i64, y: i64, z: i64, k: u64| position_hash(seed, [x, y, z], k);
    let (cx, cy) = (nx as f64 / 2.0, ny as f64 / 2.0);
    let body = 0.45 * nx.min(ny) as f64;
    // Vessels as polylines of points along z: (x(z), y(z), radius, grey).
    let vessels: Vec<(Vec<[f64; 2]>, f64, f64)> = (0..7)
        .map(|k| {
            let (phase, turns, reach) = (
                hash(k, 0, -3, 9) * std::f64::consts::TAU,
                0.5 + 1.5 * hash(k, 1, -3, 9),
                if k == 0 {
                    0.0
                } else {
                    0.25 + 0.5 * hash(k, 2, -3, 9)
                },
            );
            let path = (0..nz)
                .map(|z| {
                    let t = z as f64 / nz.max(2) as f64;
                    let angle = phase + turns * std::f64::consts::TAU * t;
                    [
                        cx + reach * body * angle.cos(),
                        cy + reach * body * angle.sin(),
                    ]
                })
                .collect();
            let radius = if k == 0 {
                4.0
            } else {
                1.5 + 1.5 * hash(k, 3, -3, 9)
            };
            (path, radius, 200.0 + 40.0 * hash(k, 4, -3, 9))
        })
        .collect();
    let bone = (
        [cx + 0.55 * body, cy - 0.2 * body, nz as f64 * 0.5],
        [0.12 * body, 0.3 * body, nz as f64 * 0.3],
    );
    voxel_field(dims, planes, threads, |x, y, z| {
        let (xf, yf, zf) = (x as f64, y as f64, z as f64);
        let fine = hash(x as i64, y as i64, z as i64, 2);
        let r = ((xf - cx).powi(2) + (yf - cy).powi(2)).sqrt();
        let mut value = if r < body {
            80.0 + 15.0 * (0.15 * xf + 0.11 * yf + 0.07 * zf).sin() + 10.0 * fine
        } else {
            8.0 * fine
        };
        let (bc, bh) = bone;
        if (0..3).all(|a| ([xf, yf, zf][a] - bc[a]).abs() < bh[a]) {
            value = 150.0 + 10.0 * fine;
        }
        for (path, radius, grey) in &vessels {
            let [vx, vy] = path[z];
            let d = ((xf - vx).powi(2) + (yf - vy).powi(2)).sqrt();
            if d < *radius {
                value = grey - 10.0 * fine;
            }
        }
        value.clamp(0.0, 255.0) as u8
    })
}

fn voxelise_plane(shape: &Shape, [nx, ny]: [usize; 2], z: usize, supersample: u32, out: &mut [u8]) {
    const HALF_DIAGONAL: f64 = 0.866_025_403_784_438_6 + 1e-9;
    let s = supersample as usize;
    let total = (s * s * s) as u64;
    let offsets: Vec<f64> = (0..s).map(|i| (i as f64 + 0.5) / s as f64 - 0.5).collect();
    for y in 0..ny {
        for x in 0..nx {
            let centre = [x as f64, y as f64, z as f64];
            let bound = shape.distance_bound(centre);
            out[x + nx * y] = if bound > HALF_DIAGONAL {
                0
            } else if bound < -HALF_DIAGONAL {
                255
            } else {
                let mut inside = 0u64;
                for &oz in &offsets {
                    for &oy in &offsets {
                        for &ox in &offsets {
                            inside +=
                                shape.contains([centre[0] + ox, centre[1] + oy, centre[2] + oz])
                                    as u64;
                        }
                    }
                }
                ((inside * 255 + total / 2) / total) as u8
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_volumes_that_would_take_minutes_are_refused_naming_what_fits() {
        let e = GeneratedVolume::parse("sphere:size=1024,supersample=64")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("supersample 64") && e.contains("supersample 17 or less"),
            "{e}"
        );
        let ok = GeneratedVolume::parse("sphere:size=1024,supersample=17").unwrap();
        assert!(ok.sub_points() <= MAX_SUB_POINTS);
        // The paper's sphere, and every default, stays well inside.
        for spec in [
            "sphere",
            "sphere:size=64,supersample=16",
            "torus",
            "box",
            "cylinder",
            "ellipsoid",
        ] {
            let g = GeneratedVolume::parse(spec).unwrap();
            assert!(
                g.sub_points() < MAX_SUB_POINTS / 10.0,
                "{spec}: {}",
                g.sub_points()
            );
        }
    }

    fn brute_force(shape: &Shape, dims: [usize; 3], s: u32) -> Vec<u8> {
        let total = (s * s * s) as u64;
        let mut out = Vec::new();
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let mut inside = 0u64;
                    for k in 0..s {
                        for j in 0..s {
                            for i in 0..s {
                                let o = |a: u32| (a as f64 + 0.5) / s as f64 - 0.5;
                                let p = [x as f64 + o(i), y as f64 + o(j), z as f64 + o(k)];
                                inside += shape.contains(p) as u64;
                            }
                        }
                    }
                    out.push(((inside * 255 + total / 2) / total) as u8);
                }
            }
        }
        out
    }

    #[test]
    fn uniform_voxel_shortcut_equals_supersampling_every_voxel() {
        for spec in [
            "sphere:size=20,radius=7.3,supersample=4",
            "ellipsoid:size=19,18,17,radii=8,5,3.5,supersample=4",
            "box:size=16,half=5.2,3.7,2.1,supersample=5",
            "cylinder:size=18,radius=5.5,length=9,supersample=4",
            "torus:size=21,major=6,minor=2.5,supersample=4",
        ] {
            let g = GeneratedVolume::parse(spec).unwrap();
            let v = g.voxelise(3).unwrap();
            assert_eq!(
                v.voxels(),
                brute_force(&g.shape, g.dims, g.supersample).as_slice(),
                "{spec}"
            );
        }
    }

    #[test]
    fn paper_sphere_defaults_and_volume_fraction() {
        let g = GeneratedVolume::paper_sphere();
        assert_eq!(g.dims, [64; 3]);
        assert_eq!(g.supersample, 16);
        assert_eq!(
            g.shape,
            Shape::Sphere {
                centre: [31.5; 3],
                radius: 24.0
            }
        );
        let v = g.voxelise(2).unwrap();
        // The sum of partial volumes approximates the sphere's volume.
        let volume: f64 = v.voxels().iter().map(|&g| g as f64 / 255.0).sum();
        let exact = 4.0 / 3.0 * std::f64::consts::PI * 24.0f64.powi(3);
        assert!((volume / exact - 1.0).abs() < 2e-3, "{volume} vs {exact}");
        assert_eq!(v.get(31, 31, 31), Some(255));
        assert_eq!(v.get(0, 0, 0), Some(0));
    }

    #[test]
    fn thread_count_does_not_change_bytes() {
        let g = GeneratedVolume::parse("torus:size=24,20,16,supersample=3").unwrap();
        assert_eq!(g.voxelise(1).unwrap(), g.voxelise(5).unwrap());
        let p = noisy_phantom([40, 36, 30], 3, 1).unwrap();
        assert_eq!(p, noisy_phantom([40, 36, 30], 3, 4).unwrap());
        assert_ne!(
            p,
            noisy_phantom([40, 36, 30], 4, 1).unwrap(),
            "the seed matters"
        );
    }

    #[test]
    fn the_phantom_has_soft_tissue_below_the_threshold_a_shell_and_spheres() {
        let p = noisy_phantom([96, 96, 96], 1, 2).unwrap();
        let centre = p.get(48, 48, 48).unwrap();
        let count = |f: &dyn Fn(u8) -> bool| p.voxels().iter().filter(|&&g| f(g)).count();
        let soft = count(&|g| (30..128).contains(&g));
        let opaque = count(&|g| g >= 128);
        let total = p.voxel_count();
        // Mostly soft tissue and air, a thin opaque surface.
        assert!(soft * 5 > total, "soft tissue {soft} of {total}");
        assert!(
            opaque * 8 < total && opaque * 50 > total,
            "opaque {opaque} of {total}"
        );
        // The shell: on the x axis through the centre, the last opaque run
        // before the air is two or three voxels thick.
        let row: Vec<bool> = (0..96).map(|x| p.get(x, 48, 48).unwrap() >= 128).collect();
        let last = row.iter().rposition(|&o| o).unwrap();
        let start = (0..=last).rev().find(|&x| !row[x]).unwrap() + 1;
        assert!(
            (2..=4).contains(&(last + 1 - start)),
            "shell {start}..={last}"
        );
        assert!(centre < 255);
    }

    #[test]
    fn spec_parsing_accepts_vectors_and_rejects_nonsense() {
        let g = GeneratedVolume::parse("sphere:size=32,centre=10,11,12,radius=5").unwrap();
        assert_eq!(
            g.shape,
            Shape::Sphere {
                centre: [10.0, 11.0, 12.0],
                radius: 5.0
            }
        );
        assert_eq!(g.dims, [32; 3]);
        for bad in [
            "cube",
            "sphere:size=0",
            "sphere:size=2000",
            "sphere:radius=-1",
            "sphere:radius=abc",
            "sphere:radii=1,2,3",
            "sphere:supersample=100",
            "torus:major=2,minor=3",
            "sphere:size=4,5",
            "sphere:1",
        ] {
            assert!(GeneratedVolume::parse(bad).is_err(), "{bad}");
        }
        assert!(GeneratedVolume::is_spec("torus:size=8"));
        assert!(!GeneratedVolume::is_spec("head.nii.gz"));
    }

    #[test]
    fn exact_normals_point_outward_and_are_unit() {
        let shapes = [
            Shape::Sphere {
                centre: [0.0; 3],
                radius: 5.0,
            },
            Shape::Ellipsoid {
                centre: [0.0; 3],
                radii: [6.0, 4.0, 2.0],
            },
            Shape::Torus {
                centre: [0.0; 3],
                major_radius: 6.0,
                minor_radius: 2.0,
            },
        ];
        for shape in shapes {
            for p in [[5.0, 1.0, 0.5], [-3.0, 4.0, 1.0], [1.0, -6.5, -1.0]] {
                let n = shape.normal(p);
                assert!((length(n) - 1.0).abs() < 1e-12);
                // Stepping along the normal leaves the solid (or stays outside).
                let c = shape.distance_bound(p);
                let q = [p[0] + 0.1 * n[0], p[1] + 0.1 * n[1], p[2] + 0.1 * n[2]];
                assert!(shape.distance_bound(q) > c, "{shape:?} {p:?}");
            }
        }
        let b = Shape::Box {
            centre: [0.0; 3],
            half_extents: [3.0, 2.0, 1.0],
        };
        assert_eq!(b.normal([0.5, 0.2, 1.1]), [0.0, 0.0, 1.0]);
        assert_eq!(b.normal([-3.2, 0.2, 0.1]), [-1.0, 0.0, 0.0]);
    }
}
