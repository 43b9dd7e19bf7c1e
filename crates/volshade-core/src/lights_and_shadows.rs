//! Lights at infinity on the axes, with shadows computed as the volume
//! streams (section 3.3), and several lights through one shading table.
//!
//! # Axis lights
//! Up to all six axis directions (the paper allows three; volshade all six),
//! each named by the direction *toward* the light in the volume's frame:
//! `+x` is a light far out along +x. A voxel is in shadow from a light when
//! an opaque voxel lies between it and the light on the same axis line:
//! for `+x`, an opaque voxel at a larger x on the same scanline; for `−z`,
//! one in an earlier plane of the same (x, y) column. Shadowed voxels keep
//! the ambient term.
//!
//! # When the occluder is known
//! * `−z`: every earlier plane has already streamed past: one bit per (x, y)
//!   column remembers whether an opaque voxel was seen (the paper's case).
//! * `±x`, `±y`: the plane buffer holds the whole plane, so the first and
//!   last opaque voxel of each scanline and of each column in the plane are
//!   found before the plane's voxels are shaded.
//! * `+z`: the occluder comes in a *later* plane. Hardware would stream the
//!   volume in reverse, or twice; volshade computes, before the frame, the
//!   last opaque plane of every (x, y) column (one pass, `nx·ny` numbers).
//!   For the same reason the `−z` bits are computed in that pass too, so
//!   that every processing element knows them at the start of its slab.
//!
//! # One table for every light (section 3.3)
//! The table is filled for one light, toward −z, with the diffuse term alone:
//! `255 · diffuse · max(0, N·L)`. For a light toward ±axis a, the shade is
//! the table's entry at the index of the *rearranged* gradient
//! `g' = (g_b, g_c, ∓g_a)` (b, c the other two axes): N·L for the real light
//! equals N'·(−z) for the rearranged gradient. Contributions of the lit
//! lights add to the ambient term, saturating at 255, as an 8-bit adder
//! would. Specular needs the viewer's direction, which a rearrangement does
//! not preserve, so axis lights are diffuse. The rearrangement also mixes
//! axes, so it is exact for isotropic voxels; for anisotropic spacing one
//! table per light axis is filled instead (the same index, no
//! rearrangement): a decision made once per frame.

use crate::error::Error;

/// A light at infinity on an axis: the direction toward it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct AxisLight {
    /// 0, 1, 2 for x, y, z.
    pub axis: usize,
    /// Toward +axis (true) or −axis (false).
    pub positive: bool,
}

impl AxisLight {
    /// All six, in the order of [`AxisLights`]' bits: +x, −x, +y, −y, +z, −z.
    pub const ALL: [AxisLight; 6] = [
        AxisLight {
            axis: 0,
            positive: true,
        },
        AxisLight {
            axis: 0,
            positive: false,
        },
        AxisLight {
            axis: 1,
            positive: true,
        },
        AxisLight {
            axis: 1,
            positive: false,
        },
        AxisLight {
            axis: 2,
            positive: true,
        },
        AxisLight {
            axis: 2,
            positive: false,
        },
    ];

    pub fn name(self) -> &'static str {
        ["+x", "-x", "+y", "-y", "+z", "-z"][self.bit()]
    }

    fn bit(self) -> usize {
        2 * self.axis + (!self.positive) as usize
    }

    /// The unit direction toward the light.
    pub fn direction(self) -> [f64; 3] {
        let mut d = [0.0; 3];
        d[self.axis] = if self.positive { 1.0 } else { -1.0 };
        d
    }

    /// The gradient rearranged so that this light becomes the table's −z
    /// light: `(g_b, g_c, ∓g_a)`. Components stay within their register
    /// (every estimator's range is symmetric).
    #[inline(always)]
    pub fn rearrange(self, g: [i32; 3]) -> [i32; 3] {
        let (b, c) = match self.axis {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        // N = −G/|G|; N·(±e_a) = ∓G_a/|G|; the table's light −z gives N'·(−z) = G'_z/|G'|.
        let z = if self.positive {
            -g[self.axis]
        } else {
            g[self.axis]
        };
        [g[b], g[c], z]
    }
}

/// The set of axis lights of a frame, and whether they cast shadows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AxisLights {
    /// Bit k set: [`AxisLight::ALL`]`[k]` is on.
    pub mask: u8,
    pub shadows: bool,
}

impl AxisLights {
    /// Parse a comma list such as `+x,-z` (any of ±x, ±y, ±z, each once).
    pub fn parse(text: &str, shadows: bool) -> Result<Self, Error> {
        let mut mask = 0u8;
        for name in text.split(',').map(str::trim) {
            let k = AxisLight::ALL
                .iter()
                .position(|l| l.name() == name)
                .ok_or_else(|| Error::ShapeSpec {
                    spec: text.to_string(),
                    reason: format!("'{name}' is not an axis light; use +x, -x, +y, -y, +z or -z"),
                })?;
            if mask & (1 << k) != 0 {
                return Err(Error::ShapeSpec {
                    spec: text.to_string(),
                    reason: format!("{name} is named twice"),
                });
            }
            mask |= 1 << k;
        }
        Ok(AxisLights { mask, shadows })
    }

    pub fn is_active(&self) -> bool {
        self.mask != 0
    }

    /// The lights that are on, in bit order.
    pub fn lights(&self) -> impl Iterator<Item = AxisLight> + '_ {
        AxisLight::ALL
            .into_iter()
            .filter(|l| self.mask & (1 << l.bit()) != 0)
    }
}

/// Per-(x, y) column: the first and last plane holding an opaque voxel
/// (`nz` and −1 when none), for the ±z shadows.
#[derive(Clone, Debug, PartialEq)]
pub struct ColumnExtents {
    pub first: Vec<i32>,
    pub last: Vec<i32>,
}

impl ColumnExtents {
    /// The extents of two sets of planes together.
    pub fn merge(mut self, other: &ColumnExtents) -> Self {
        for (a, b) in self.first.iter_mut().zip(&other.first) {
            *a = (*a).min(*b);
        }
        for (a, b) in self.last.iter_mut().zip(&other.last) {
            *a = (*a).max(*b);
        }
        self
    }

    /// One pass over the volume: `opaque(x, y, z)` decides.
    pub fn compute(dims: [usize; 3], opaque_plane: impl FnMut(usize, &mut [bool])) -> Self {
        Self::compute_planes(dims, 0..dims[2], opaque_plane)
    }

    /// The extents over planes `planes` only (for a slab; merge the slabs).
    pub fn compute_planes(
        [nx, ny, nz]: [usize; 3],
        planes: std::ops::Range<usize>,
        mut opaque_plane: impl FnMut(usize, &mut [bool]),
    ) -> Self {
        let mut first = vec![nz as i32; nx * ny];
        let mut last = vec![-1i32; nx * ny];
        let mut row = vec![false; nx * ny];
        for z in planes {
            opaque_plane(z, &mut row);
            for (i, &o) in row.iter().enumerate() {
                if o {
                    if first[i] == nz as i32 {
                        first[i] = z as i32;
                    }
                    last[i] = z as i32;
                }
            }
        }
        ColumnExtents { first, last }
    }
}

/// Within one plane: first and last opaque x of each scanline, first and
/// last opaque y of each column (−1 / n when none).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlaneExtents {
    pub line_first: Vec<i32>,
    pub line_last: Vec<i32>,
    pub column_first: Vec<i32>,
    pub column_last: Vec<i32>,
}

impl PlaneExtents {
    /// Fill from a plane's opacity (`nx·ny`, x fastest).
    pub fn compute(&mut self, opaque: &[bool], [nx, ny]: [usize; 2]) {
        self.line_first.clear();
        self.line_first.resize(ny, nx as i32);
        self.line_last.clear();
        self.line_last.resize(ny, -1);
        self.column_first.clear();
        self.column_first.resize(nx, ny as i32);
        self.column_last.clear();
        self.column_last.resize(nx, -1);
        for y in 0..ny {
            for x in 0..nx {
                if opaque[x + nx * y] {
                    let (xi, yi) = (x as i32, y as i32);
                    self.line_first[y] = self.line_first[y].min(xi);
                    self.line_last[y] = self.line_last[y].max(xi);
                    self.column_first[x] = self.column_first[x].min(yi);
                    self.column_last[x] = self.column_last[x].max(yi);
                }
            }
        }
    }
}

/// Whether voxel (x, y, z) is in shadow from `light`.
#[inline(always)]
pub fn in_shadow(
    light: AxisLight,
    [x, y, z]: [usize; 3],
    nx: usize,
    plane: &PlaneExtents,
    columns: &ColumnExtents,
) -> bool {
    let (xi, yi, zi) = (x as i32, y as i32, z as i32);
    match (light.axis, light.positive) {
        (0, true) => plane.line_last[y] > xi,
        (0, false) => plane.line_first[y] < xi,
        (1, true) => plane.column_last[x] > yi,
        (1, false) => plane.column_first[x] < yi,
        (_, true) => columns.last[x + nx * y] > zi,
        (_, false) => columns.first[x + nx * y] < zi,
    }
}

/// Which voxels are in shadow from `light`: the same extents and test the
/// renderer uses, for the whole volume at once (for tests and tools).
/// `opaque(x, y, z)` classifies.
pub fn shadow_mask(
    dims: [usize; 3],
    light: AxisLight,
    opaque: impl Fn(usize, usize, usize) -> bool,
) -> Vec<bool> {
    let [nx, ny, nz] = dims;
    let columns = ColumnExtents::compute(dims, |z, row| {
        for y in 0..ny {
            for x in 0..nx {
                row[x + nx * y] = opaque(x, y, z);
            }
        }
    });
    let mut mask = vec![false; nx * ny * nz];
    let mut plane = vec![false; nx * ny];
    let mut extents = PlaneExtents::default();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                plane[x + nx * y] = opaque(x, y, z);
            }
        }
        extents.compute(&plane, [nx, ny]);
        for y in 0..ny {
            for x in 0..nx {
                mask[x + nx * (y + ny * z)] = in_shadow(light, [x, y, z], nx, &extents, &columns);
            }
        }
    }
    mask
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plate across axis `a` and a box between it and the light: the
    /// plate's lit face is shadowed exactly under the box.
    #[test]
    fn a_box_over_a_plate_casts_an_exact_shadow_for_every_axis_light() {
        let n = 40;
        for light in AxisLight::ALL {
            let a = light.axis;
            let (b, c) = match a {
                0 => (1, 2),
                1 => (0, 2),
                _ => (0, 1),
            };
            // Along a: the light is at +∞ for `positive`, so the box sits at
            // larger a than the plate.
            let (plate, boxed) = if light.positive {
                (6..10, 24..30)
            } else {
                (30..34, 10..16)
            };
            let (box_b, box_c) = (12..20, 15..27);
            let solid = |p: [usize; 3]| {
                let in_plate =
                    plate.contains(&p[a]) && (3..37).contains(&p[b]) && (3..37).contains(&p[c]);
                let in_box =
                    boxed.contains(&p[a]) && box_b.contains(&p[b]) && box_c.contains(&p[c]);
                in_plate || in_box
            };
            let mask = shadow_mask([n; 3], light, |x, y, z| solid([x, y, z]));
            // The plate's face toward the light.
            let face = if light.positive {
                plate.end - 1
            } else {
                plate.start
            };
            for u in 3..37 {
                for v in 3..37 {
                    let mut p = [0usize; 3];
                    p[a] = face;
                    p[b] = u;
                    p[c] = v;
                    let shadowed = mask[p[0] + n * (p[1] + n * p[2])];
                    let under_box = box_b.contains(&u) && box_c.contains(&v);
                    assert_eq!(shadowed, under_box, "light {} at {p:?}", light.name());
                }
            }
            // The box itself is lit on its face toward the light.
            let mut top = [0usize; 3];
            top[a] = if light.positive {
                boxed.end - 1
            } else {
                boxed.start
            };
            top[b] = 15;
            top[c] = 20;
            assert!(
                !mask[top[0] + n * (top[1] + n * top[2])],
                "{}",
                light.name()
            );
        }
    }

    #[test]
    fn parse_names_and_order() {
        let l = AxisLights::parse("-z,+x", true).unwrap();
        assert_eq!(
            l.lights().map(|l| l.name()).collect::<Vec<_>>(),
            vec!["+x", "-z"]
        );
        assert!(AxisLights::parse("+w", false).is_err());
        assert!(AxisLights::parse("+x,+x", false).is_err());
        assert_eq!(
            AxisLights::parse("+x,-x,+y,-y,+z,-z", true).unwrap().mask,
            0b11_1111
        );
    }

    #[test]
    fn rearranged_gradient_lights_like_the_real_light() {
        // For every axis light, N·L of the real light equals N'·(−z).
        for light in AxisLight::ALL {
            for g in [[3, -7, 11], [-20, 4, 1], [0, 0, 9]] {
                let gf = g.map(|v| v as f64);
                let len = (gf[0] * gf[0] + gf[1] * gf[1] + gf[2] * gf[2]).sqrt();
                let n = gf.map(|v| -v / len);
                let d = light.direction();
                let real = n[0] * d[0] + n[1] * d[1] + n[2] * d[2];
                let r = light.rearrange(g).map(|v| v as f64);
                let canonical = r[2] / len; // N'·(−z) = −(−G'_z)/|G'|
                assert!((real - canonical).abs() < 1e-12, "{} {g:?}", light.name());
            }
        }
    }
}
