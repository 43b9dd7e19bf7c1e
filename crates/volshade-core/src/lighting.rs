//! The lighting calculations of section 4.1: what one surface normal, one
//! light at infinity and one viewer at infinity make of a voxel.
//!
//! ```text
//! I = ka·Ia + Ip·[kd·(N·L) + ks·S]      clamped to 0..=1, stored as round(255·I)
//! ```
//!
//! `ambient` is ka·Ia, `diffuse` is kd·Ip and `specular` is ks·Ip. The paper
//! writes the specular term (R·H)ⁿ, which mixes two models; volshade offers
//! both and says which it computes:
//! * `Phong` — S = (R·V)ⁿ with R = 2(N·L)N − L, the mirror direction of the light;
//! * `BlinnPhong` — S = (N·H)ⁿ with H = (L + V)/|L + V|, the halfway vector.
//!
//! Both are zero where N·L ≤ 0 (the surface faces away from the light). The
//! paper's diffuse-only table is `ambient = specular = 0`.
//!
//! Directions live in the volume's *physical* frame (millimetres, not voxel
//! indices). A gradient measured in index units is turned into a physical
//! normal by dividing each component by the voxel spacing along its axis (a
//! difference over a longer step is a smaller slope). N = −G/|G|: the
//! gradient points into the object; the normal points out. A zero gradient
//! has no direction and gets the ambient term alone.

use crate::error::{out_of_range, Error};

/// Which specular model the table stores.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SpecularModel {
    /// (R·V)ⁿ, R the reflected light direction.
    Phong,
    /// (N·H)ⁿ, H the halfway vector between light and viewer.
    BlinnPhong,
}

impl SpecularModel {
    pub fn name(self) -> &'static str {
        match self {
            SpecularModel::Phong => "phong",
            SpecularModel::BlinnPhong => "blinn",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        [SpecularModel::Phong, SpecularModel::BlinnPhong]
            .into_iter()
            .find(|m| m.name() == name)
    }
}

/// The material and light coefficients, each 0..=1; shininess n 1..=1000.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightingModel {
    pub ambient: f64,
    pub diffuse: f64,
    pub specular: f64,
    pub shininess: f64,
    pub specular_model: SpecularModel,
}

impl Default for LightingModel {
    fn default() -> Self {
        LightingModel {
            ambient: 0.1,
            diffuse: 0.75,
            specular: 0.25,
            shininess: 24.0,
            specular_model: SpecularModel::BlinnPhong,
        }
    }
}

impl LightingModel {
    /// The paper's first equation, I = Ip·kd·(G·L), with kd·Ip = 1.
    pub fn diffuse_only() -> Self {
        LightingModel {
            ambient: 0.0,
            diffuse: 1.0,
            specular: 0.0,
            ..Self::default()
        }
    }

    /// Check every coefficient's range.
    pub fn check(&self) -> Result<(), Error> {
        for (name, v) in [
            ("ambient", self.ambient),
            ("diffuse", self.diffuse),
            ("specular", self.specular),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(out_of_range(name, v, "0..=1"));
            }
        }
        if !(1.0..=1000.0).contains(&self.shininess) {
            return Err(out_of_range("shininess", self.shininess, "1..=1000"));
        }
        Ok(())
    }
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A unit vector, or an error naming `what` if v is zero or not finite.
pub fn unit(v: [f64; 3], what: &'static str) -> Result<[f64; 3], Error> {
    // Scaled by the largest component first, so that huge (1e308) and tiny
    // (1e-308) finite vectors normalise without overflow or underflow.
    let m = v.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if !(m.is_finite() && m > 0.0) {
        return Err(out_of_range(
            what,
            format!("{:e},{:e},{:e}", v[0], v[1], v[2]),
            "any finite non-zero vector",
        ));
    }
    let s = [v[0] / m, v[1] / m, v[2] / m];
    let l = dot(s, s).sqrt();
    Ok([s[0] / l, s[1] / l, s[2] / l])
}

/// A lighting model with its light and viewer directions fixed for one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    model: LightingModel,
    /// Unit vector toward the light, physical volume frame.
    light: [f64; 3],
    /// Unit vector toward the viewer, physical volume frame.
    viewer: [f64; 3],
    /// Unit halfway vector (L + V)/|L + V|, or V if L = −V.
    halfway: [f64; 3],
}

impl Lighting {
    /// Fix directions (any length; normalised here) for one frame.
    pub fn new(model: LightingModel, light: [f64; 3], viewer: [f64; 3]) -> Result<Self, Error> {
        model.check()?;
        let light = unit(light, "light")?;
        let viewer = unit(viewer, "viewer")?;
        let halfway = unit(
            [
                light[0] + viewer[0],
                light[1] + viewer[1],
                light[2] + viewer[2],
            ],
            "halfway",
        )
        .unwrap_or(viewer);
        Ok(Lighting {
            model,
            light,
            viewer,
            halfway,
        })
    }

    pub fn model(&self) -> &LightingModel {
        &self.model
    }

    pub fn light(&self) -> [f64; 3] {
        self.light
    }

    pub fn viewer(&self) -> [f64; 3] {
        self.viewer
    }

    /// The intensity 0..=1 for a unit outward normal n (physical frame).
    pub fn intensity(&self, n: [f64; 3]) -> f64 {
        let m = &self.model;
        let n_dot_l = dot(n, self.light);
        let mut i = m.ambient;
        if n_dot_l > 0.0 {
            i += m.diffuse * n_dot_l;
            if m.specular > 0.0 {
                let s = match m.specular_model {
                    SpecularModel::Phong => {
                        let r = [
                            2.0 * n_dot_l * n[0] - self.light[0],
                            2.0 * n_dot_l * n[1] - self.light[1],
                            2.0 * n_dot_l * n[2] - self.light[2],
                        ];
                        dot(r, self.viewer)
                    }
                    SpecularModel::BlinnPhong => dot(n, self.halfway),
                };
                if s > 0.0 {
                    // Whole exponents (the usual case) by repeated squaring:
                    // several times faster than powf, within an ulp of it.
                    let power = if m.shininess.fract() == 0.0 {
                        s.powi(m.shininess as i32)
                    } else {
                        s.powf(m.shininess)
                    };
                    i += m.specular * power;
                }
            }
        }
        i.clamp(0.0, 1.0)
    }

    /// The 8-bit shade of a unit outward normal.
    pub fn shade_normal(&self, n: [f64; 3]) -> u8 {
        to_byte(self.intensity(n))
    }

    /// The 8-bit shade of a gradient measured in voxel index units on a grid
    /// with the given spacing: N = −(G/spacing)/|G/spacing|. Zero → ambient.
    pub fn shade_gradient(&self, g: [f64; 3], spacing: [f64; 3]) -> u8 {
        // Dividing by a spacing of exactly 1 is the identity: skipping it
        // changes no bit and saves the divider a third of its work.
        let p = if spacing == [1.0; 3] {
            g.map(|v| -v)
        } else {
            [-g[0] / spacing[0], -g[1] / spacing[1], -g[2] / spacing[2]]
        };
        let l = dot(p, p).sqrt();
        if l == 0.0 {
            return to_byte(self.model.ambient.clamp(0.0, 1.0));
        }
        self.shade_normal([p[0] / l, p[1] / l, p[2] / l])
    }

    /// [`Lighting::shade_gradient`] of every gradient of `gradients` into
    /// `out`, eight at a time in the vector lanes of `level` (at most what
    /// the CPU runs): the same operations in the same order on each lane —
    /// the square root and divisions are correctly rounded at every width,
    /// a whole shininess is raised by the same multiplications as `powi` —
    /// so every byte is the one-at-a-time shade (the tests hold them equal).
    pub fn shade_gradients(
        &self,
        level: crate::simd::CpuLevel,
        gradients: &[[f64; 3]],
        spacing: [f64; 3],
        out: &mut [u8],
    ) {
        crate::simd::vectorised(
            level,
            #[inline(always)]
            || self.shade_lanes(gradients, spacing, out),
        )
    }

    #[inline(always)]
    fn shade_lanes(&self, gradients: &[[f64; 3]], spacing: [f64; 3], out: &mut [u8]) {
        const LANES: usize = 8;
        let m = &self.model;
        let unit_spacing = spacing == [1.0; 3];
        // powi's multiplications: on each set bit of the exponent, squaring between.
        let whole = m.shininess.fract() == 0.0 && m.shininess >= 0.0;
        let exponent = m.shininess as i32;
        let (light, viewer, halfway) = (self.light, self.viewer, self.halfway);
        for (g, out) in gradients.chunks(LANES).zip(out.chunks_mut(LANES)) {
            if g.len() < LANES || (m.specular > 0.0 && !whole) {
                for (g, out) in g.iter().zip(out.iter_mut()) {
                    *out = self.shade_gradient(*g, spacing);
                }
                continue;
            }
            let g: &[[f64; 3]; LANES] = g.try_into().expect("a whole chunk");
            let mut p = [[0f64; LANES]; 3];
            for (c, p) in p.iter_mut().enumerate() {
                for l in 0..LANES {
                    p[l] = if unit_spacing {
                        -g[l][c]
                    } else {
                        -g[l][c] / spacing[c]
                    };
                }
            }
            let mut length = [0f64; LANES];
            for l in 0..LANES {
                length[l] = (p[0][l] * p[0][l] + p[1][l] * p[1][l] + p[2][l] * p[2][l]).sqrt();
            }
            let mut n = [[0f64; LANES]; 3];
            for c in 0..3 {
                for l in 0..LANES {
                    n[c][l] = p[c][l] / length[l];
                }
            }
            let mut n_dot_l = [0f64; LANES];
            let mut i = [m.ambient; LANES];
            for l in 0..LANES {
                n_dot_l[l] = n[0][l] * light[0] + n[1][l] * light[1] + n[2][l] * light[2];
                // i ≥ 0 is never −0, so adding 0 leaves its bits: the
                // scalar equation's branch, as a select the lanes can take.
                i[l] += if n_dot_l[l] > 0.0 {
                    m.diffuse * n_dot_l[l]
                } else {
                    0.0
                };
            }
            if m.specular > 0.0 {
                let mut s = [0f64; LANES];
                match m.specular_model {
                    SpecularModel::Phong => {
                        for l in 0..LANES {
                            let r = [0, 1, 2].map(|c| 2.0 * n_dot_l[l] * n[c][l] - light[c]);
                            s[l] = r[0] * viewer[0] + r[1] * viewer[1] + r[2] * viewer[2];
                        }
                    }
                    SpecularModel::BlinnPhong => {
                        for l in 0..LANES {
                            s[l] =
                                n[0][l] * halfway[0] + n[1][l] * halfway[1] + n[2][l] * halfway[2];
                        }
                    }
                }
                let (mut a, mut power, mut bits) = (s, [1f64; LANES], exponent as u32);
                loop {
                    if bits & 1 != 0 {
                        for l in 0..LANES {
                            power[l] *= a[l];
                        }
                    }
                    bits >>= 1;
                    if bits == 0 {
                        break;
                    }
                    for l in 0..LANES {
                        a[l] *= a[l];
                    }
                }
                for l in 0..LANES {
                    i[l] += if n_dot_l[l] > 0.0 && s[l] > 0.0 {
                        m.specular * power[l]
                    } else {
                        0.0
                    };
                }
            }
            // `to_byte` lane by lane, kept in f64 until the last step.
            let flat = m.ambient.clamp(0.0, 1.0);
            let mut rounded = [0f64; LANES];
            for l in 0..LANES {
                let x = if length[l] == 0.0 {
                    flat
                } else {
                    i[l].clamp(0.0, 1.0)
                } * 255.0;
                let whole = x as u32 as f64;
                rounded[l] = if x - whole >= 0.5 { whole + 1.0 } else { whole };
            }
            for l in 0..LANES {
                out[l] = rounded[l] as u8;
            }
        }
    }

    /// The 8-bit shade of an outward normal given in voxel index units (as
    /// the voxeliser's exact normals are), on a grid with the given spacing.
    pub fn shade_index_normal(&self, n: [f64; 3], spacing: [f64; 3]) -> u8 {
        self.shade_gradient([-n[0], -n[1], -n[2]], spacing)
    }
}

/// `(i · 255).round()` for an intensity i in 0..=1, as a byte: the same
/// value as `f64::round` (half away from zero), without its library call.
#[inline]
fn to_byte(i: f64) -> u8 {
    let x = i * 255.0;
    let whole = x as u32 as f64; // x ≥ 0: truncation, exact
    (if x - whole >= 0.5 { whole + 1.0 } else { whole }) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shades_in_vector_lanes_are_the_one_at_a_time_shades() {
        let mut rng = crate::test_support::SplitMix64(23);
        let mut gradients: Vec<[f64; 3]> = (0..1000)
            .map(|_| [0; 3].map(|_| (rng.next_f64() - 0.5) * 2000.0))
            .collect();
        // Zero (the ambient shade), axis-aligned, small and half-integer ones.
        gradients.extend([
            [0.0; 3],
            [1.0, 0.0, 0.0],
            [0.0, -3.0, 0.0],
            [0.5, 0.5, -0.5],
            [1e-9, 0.0, 0.0],
        ]);
        gradients.extend((0..40).map(|k| [k as f64 - 20.0, 7.0, -(k as f64)]));
        for (specular, shininess, model) in [
            (0.0, 24.0, SpecularModel::Phong),
            (0.6, 24.0, SpecularModel::Phong),
            (0.6, 1.0, SpecularModel::BlinnPhong),
            (1.0, 1000.0, SpecularModel::Phong),
            (0.4, 7.5, SpecularModel::BlinnPhong),
        ] {
            let m = LightingModel {
                ambient: 0.15,
                diffuse: 0.7,
                specular,
                shininess,
                specular_model: model,
            };
            for (light, viewer) in [
                ([0.3, -0.2, 1.0], [0.0, 0.0, 1.0]),
                ([-1.0, 0.4, 0.1], [0.2, 0.9, -0.3]),
            ] {
                let lighting = Lighting::new(m, light, viewer).unwrap();
                for spacing in [[1.0; 3], [0.5, 0.9, 2.5]] {
                    let want: Vec<u8> = gradients
                        .iter()
                        .map(|&g| lighting.shade_gradient(g, spacing))
                        .collect();
                    assert!(want.iter().any(|&v| v != want[0]), "shades vary");
                    for level in crate::simd::CpuLevel::available() {
                        let mut got = vec![0u8; gradients.len()];
                        lighting.shade_gradients(level, &gradients, spacing, &mut got);
                        assert_eq!(
                            got, want,
                            "{level:?} {specular} {shininess} {model:?} {spacing:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn to_byte_rounds_exactly_as_f64_round() {
        let mut rng = crate::test_support::SplitMix64(17);
        let mut values: Vec<f64> = (0..200_000).map(|_| rng.next_f64()).collect();
        // Halves, and the neighbours of halves, in 255ths.
        for k in 0..=510 {
            let x = k as f64 / 510.0;
            values.extend([
                x,
                f64::from_bits(x.to_bits() + 1),
                f64::from_bits(x.to_bits().saturating_sub(1)),
            ]);
        }
        values.extend([0.0, 1.0, 0.5 / 255.0, 0.49999999999999994 / 255.0]);
        for i in values.into_iter().filter(|i| (0.0..=1.0).contains(i)) {
            assert_eq!(to_byte(i), (i * 255.0).round() as u8, "{i:e}");
        }
    }

    #[test]
    fn diffuse_follows_the_cosine_law_and_faces_away_are_dark() {
        let l = Lighting::new(
            LightingModel::diffuse_only(),
            [0.0, 0.0, -1.0],
            [0.0, 0.0, -1.0],
        )
        .unwrap();
        assert_eq!(l.shade_normal([0.0, 0.0, -1.0]), 255);
        let c = (60f64).to_radians();
        assert!((l.intensity([c.sin(), 0.0, -c.cos()]) - 0.5).abs() < 1e-12);
        assert_eq!(l.shade_normal([0.0, 0.0, 1.0]), 0);
        // The gradient points inward: a gradient along +z is a normal along −z.
        assert_eq!(l.shade_gradient([0.0, 0.0, 100.0], [1.0; 3]), 255);
    }

    #[test]
    fn phong_and_blinn_differ_off_the_mirror_direction_and_agree_on_it() {
        let base = LightingModel {
            ambient: 0.0,
            diffuse: 0.0,
            specular: 1.0,
            shininess: 10.0,
            specular_model: SpecularModel::Phong,
        };
        let light = [1.0, 0.0, -1.0];
        let viewer = [-1.0, 0.0, -1.0];
        let phong = Lighting::new(base, light, viewer).unwrap();
        let blinn = Lighting::new(
            LightingModel {
                specular_model: SpecularModel::BlinnPhong,
                ..base
            },
            light,
            viewer,
        )
        .unwrap();
        // N along −z is the mirror normal: both give the full highlight.
        assert!((phong.intensity([0.0, 0.0, -1.0]) - 1.0).abs() < 1e-12);
        assert!((blinn.intensity([0.0, 0.0, -1.0]) - 1.0).abs() < 1e-12);
        // Tilted 10°: Phong's R·V falls with twice the angle, Blinn's N·H with the angle.
        let t = 10f64.to_radians();
        let n = [t.sin(), 0.0, -t.cos()];
        assert!((phong.intensity(n) - (2.0 * t).cos().powf(10.0)).abs() < 1e-12);
        assert!((blinn.intensity(n) - t.cos().powf(10.0)).abs() < 1e-12);
    }

    #[test]
    fn spacing_tilts_the_normal_of_an_anisotropic_gradient() {
        let l = Lighting::new(
            LightingModel::diffuse_only(),
            [-1.0, 0.0, -1.0],
            [0.0, 0.0, -1.0],
        )
        .unwrap();
        // Equal index gradients in x and z: with 2 mm steps along z the
        // physical slope along z halves, so the normal tips toward x.
        let iso = l.intensity([-(0.5f64).sqrt(), 0.0, -(0.5f64).sqrt()]);
        assert_eq!(
            l.shade_gradient([1.0, 0.0, 1.0], [1.0; 3]),
            (iso * 255.0).round() as u8
        );
        let n = unit([-1.0, 0.0, -0.5], "n").unwrap();
        assert_eq!(
            l.shade_gradient([1.0, 0.0, 1.0], [1.0, 1.0, 2.0]),
            l.shade_normal(n)
        );
    }

    #[test]
    fn coefficients_out_of_range_are_refused() {
        let bad = LightingModel {
            ambient: 1.5,
            ..LightingModel::default()
        };
        assert_eq!(
            bad.check().unwrap_err().to_string(),
            "ambient is 1.5; valid range 0..=1"
        );
        assert!(Lighting::new(LightingModel::default(), [0.0; 3], [0.0, 0.0, 1.0]).is_err());
    }
}
