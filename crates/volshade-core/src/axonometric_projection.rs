//! The rotation subsystem (section 3.2): an axonometric orthographic
//! projection computed incrementally, in fixed point, as the voxels stream.
//!
//! For the voxel at index (x, y, z) the view position is
//!
//! ```text
//! X = X₀ + a·x + b·y + c·z      (image column, pixels)
//! Y = Y₀ + d·x + e·y + f·z      (image row, pixels, downward)
//! D = D₀ + g·x + h·y + i·z      (depth, pixels, away from the viewer)
//! ```
//!
//! where the nine coefficients are the rotation matrix times the voxel
//! spacing times the scale (pixels per millimetre), so anisotropic voxels are
//! projected at their physical shape. Because voxels arrive plane by plane and
//! scanline by scanline, the hardware never multiplies: along a scanline it
//! adds (a, d, g) per voxel; at the start of a scanline it re-bases from the
//! start of the previous one by adding (b, e, h); at the start of a plane it
//! adds (c, f, i) to the previous plane's start.
//!
//! All quantities are fixed point with [`FRACTION_BITS`] fraction bits in
//! 64-bit registers. Integer addition is exact, so the incremental value is
//! bit for bit equal to the direct `X₀ + a·x + b·y + c·z` computed with the
//! same rounded coefficients; a processing element that starts at plane z₀
//! computes its first plane start by one multiply and gets identical bits.
//! The rounding error of a coefficient is at most 2^−17 pixel, so after 65 535
//! additions the position is off by at most half a pixel from the exact real
//! projection, and by ~0.01 pixel for a 512-voxel scanline.
//!
//! View frame: X to the right, Y down, D into the screen; the viewer looks
//! along +D. The rotation takes the volume's physical frame to the view frame:
//! `R = Rz(γ)·Ry(β)·Rx(α)`, so the volume is turned about its own x axis by α
//! first, then about y by β, then about z by γ. With no rotation the viewer
//! sees plane z = 0 in front, x to the right and y downward, as a slice
//! viewer shows the first slice.

/// Fraction bits of every fixed-point register of the rotation subsystem.
pub const FRACTION_BITS: u32 = 16;
/// One pixel in fixed point.
pub const ONE: i64 = 1 << FRACTION_BITS;

/// A 3×3 rotation, row-major: `view = R · volume`.
pub type Rotation = [[f64; 3]; 3];

/// The identity rotation.
pub const IDENTITY: Rotation = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// The product `a · b` (apply b first).
pub fn multiply(a: &Rotation, b: &Rotation) -> Rotation {
    let mut m = [[0.0; 3]; 3];
    for (r, row) in m.iter_mut().enumerate() {
        for (c, value) in row.iter_mut().enumerate() {
            *value = (0..3).map(|k| a[r][k] * b[k][c]).sum();
        }
    }
    m
}

/// `Rz(γ)·Ry(β)·Rx(α)` for angles in degrees about the volume's x, y, z.
pub fn rotation_from_degrees([alpha, beta, gamma]: [f64; 3]) -> Rotation {
    let (sa, ca) = alpha.to_radians().sin_cos();
    let (sb, cb) = beta.to_radians().sin_cos();
    let (sg, cg) = gamma.to_radians().sin_cos();
    let rx = [[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]];
    let ry = [[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]];
    let rz = [[cg, -sg, 0.0], [sg, cg, 0.0], [0.0, 0.0, 1.0]];
    multiply(&rz, &multiply(&ry, &rx))
}

/// `Rᵀ · v`: a view-frame direction expressed in the volume's frame.
pub fn to_volume_frame(r: &Rotation, v: [f64; 3]) -> [f64; 3] {
    [
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    ]
}

fn fixed(v: f64) -> i64 {
    (v * ONE as f64).round() as i64
}

/// The projection's fixed-point registers for one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AxonometricProjection {
    /// `step[axis]` = (ΔX, ΔY, ΔD) for one voxel step along x, y or z.
    pub step: [[i64; 3]; 3],
    /// (X, Y, D) of voxel (0, 0, 0).
    pub origin: [i64; 3],
}

impl AxonometricProjection {
    /// The projection that puts the volume point `pivot` (voxel index units)
    /// at image position `image_centre` (pixels) and depth 0, rotating by
    /// `rotation` and scaling physical millimetres by `scale` pixels.
    pub fn new(
        rotation: &Rotation,
        spacing: [f64; 3],
        scale: f64,
        pivot: [f64; 3],
        image_centre: [f64; 2],
    ) -> Self {
        let mut step = [[0i64; 3]; 3];
        let mut origin = [0.0f64; 3];
        for axis in 0..3 {
            for out in 0..3 {
                let coefficient = rotation[out][axis] * spacing[axis] * scale;
                step[axis][out] = fixed(coefficient);
                origin[out] -= coefficient * pivot[axis];
            }
        }
        origin[0] += image_centre[0];
        origin[1] += image_centre[1];
        AxonometricProjection {
            step,
            origin: origin.map(fixed),
        }
    }

    /// (X, Y, D) of voxel (x, y, z) by direct multiplication: the value the
    /// incremental adders hold when they reach that voxel.
    pub fn at(&self, x: usize, y: usize, z: usize) -> [i64; 3] {
        let mut p = self.origin;
        for (out, value) in p.iter_mut().enumerate() {
            *value += self.step[0][out] * x as i64
                + self.step[1][out] * y as i64
                + self.step[2][out] * z as i64;
        }
        p
    }
}

/// Add a step to a position register.
#[inline(always)]
pub fn advance(p: &mut [i64; 3], step: &[i64; 3]) {
    p[0] += step[0];
    p[1] += step[1];
    p[2] += step[2];
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn incremental_traversal_equals_direct_multiplication_bit_for_bit() {
        let r = rotation_from_degrees([33.0, -71.5, 200.25]);
        let p =
            AxonometricProjection::new(&r, [0.9, 1.1, 2.5], 3.7, [10.0, 8.0, 5.0], [200.0, 150.0]);
        let dims = [37, 23, 11];
        let mut plane = p.origin;
        for z in 0..dims[2] {
            let mut line = plane;
            for y in 0..dims[1] {
                let mut v = line;
                for x in 0..dims[0] {
                    assert_eq!(v, p.at(x, y, z));
                    advance(&mut v, &p.step[0]);
                }
                advance(&mut line, &p.step[1]);
            }
            advance(&mut plane, &p.step[2]);
        }
    }

    #[test]
    fn fixed_point_matches_the_real_projection_within_rounding() {
        let r = rotation_from_degrees([10.0, 20.0, 30.0]);
        let spacing = [1.0, 1.0, 1.5];
        let p = AxonometricProjection::new(&r, spacing, 2.0, [100.0, 100.0, 50.0], [256.0, 256.0]);
        let (x, y, z) = (511usize, 300usize, 200usize);
        let q = [
            (x as f64 - 100.0) * spacing[0],
            (y as f64 - 100.0) * spacing[1],
            (z as f64 - 50.0) * spacing[2],
        ];
        let exact: Vec<f64> = (0..3)
            .map(|o| (0..3).map(|k| r[o][k] * q[k] * 2.0).sum::<f64>())
            .collect();
        let got = p.at(x, y, z);
        let px = [
            got[0] as f64 / ONE as f64 - 256.0,
            got[1] as f64 / ONE as f64 - 256.0,
            got[2] as f64 / ONE as f64,
        ];
        for k in 0..3 {
            assert!(
                (px[k] - exact[k]).abs() < 0.02,
                "{k}: {} vs {}",
                px[k],
                exact[k]
            );
        }
    }

    #[test]
    fn rotations_are_orthonormal_and_compose_in_the_stated_order() {
        let r = rotation_from_degrees([0.0, 90.0, 0.0]);
        // Turning about y by 90° takes the volume's +x axis to view −D (toward the viewer).
        let x_axis = [r[0][0], r[1][0], r[2][0]];
        assert!((x_axis[2] + 1.0).abs() < 1e-12 && x_axis[0].abs() < 1e-12);
        let r = rotation_from_degrees([90.0, 0.0, 90.0]);
        // x first: volume +y goes to view +D; then z-rotation leaves D alone.
        assert!((r[2][1] - 1.0).abs() < 1e-12);
        let m = multiply(
            &r,
            &[
                [r[0][0], r[1][0], r[2][0]],
                [r[0][1], r[1][1], r[2][1]],
                [r[0][2], r[1][2], r[2][2]],
            ],
        );
        for (i, row) in m.iter().enumerate() {
            for (j, v) in row.iter().enumerate() {
                assert!((v - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
    }
}
