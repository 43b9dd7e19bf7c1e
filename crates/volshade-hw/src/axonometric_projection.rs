//! The rotation subsystem's incremental adders, running beside the shading
//! pipeline.
//!
//! Three position registers (X, Y, D) plus a line-start and a plane-start
//! copy of each, all fixed point as in `volshade_core::axonometric_projection`.
//! Each clock whose window centre is a voxel, exactly one addition happens
//! per register: along the scanline the position adds the x step; at the
//! start of a scanline the line start adds the y step and is copied into the
//! position; at the start of a plane the plane start adds the z step and is
//! copied into both. No multiplier exists.

use volshade_core::axonometric_projection::AxonometricProjection;

/// The rotation subsystem's registers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RotationSubsystem {
    step: [[i64; 3]; 3],
    origin: [i64; 3],
    plane_start: [i64; 3],
    line_start: [i64; 3],
    pub position: [i64; 3],
    started: bool,
}

impl RotationSubsystem {
    pub fn new(projection: &AxonometricProjection) -> Self {
        RotationSubsystem {
            step: projection.step,
            origin: projection.origin,
            plane_start: projection.origin,
            line_start: projection.origin,
            position: projection.origin,
            started: false,
        }
    }

    /// Advance to the next voxel at (x, y): the first voxel loads the origin.
    #[inline(always)]
    pub fn advance(&mut self, x: usize, y: usize) {
        let add = |r: &mut [i64; 3], s: &[i64; 3]| {
            r[0] += s[0];
            r[1] += s[1];
            r[2] += s[2];
        };
        if !self.started {
            self.started = true;
            self.plane_start = self.origin;
            self.line_start = self.origin;
            self.position = self.origin;
        } else if x == 0 && y == 0 {
            add(&mut self.plane_start, &self.step[2]);
            self.line_start = self.plane_start;
            self.position = self.plane_start;
        } else if x == 0 {
            add(&mut self.line_start, &self.step[1]);
            self.position = self.line_start;
        } else {
            add(&mut self.position, &self.step[0]);
        }
    }
}
