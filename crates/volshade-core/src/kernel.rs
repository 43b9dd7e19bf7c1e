//! An estimator's arithmetic as data: the weights the gradient calculator's
//! loops multiply by and the shift to its output register, decided once per
//! frame by [`crate::gradient_calculator::GradientEstimator::kernel`]. A
//! leaf, so that both windows' loops take it without importing the
//! calculator.

/// An estimator's arithmetic, decided once per frame: the weights the
/// voxel loop multiplies by and the output shift.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Kernel {
    /// The 3×3 side weights (`SIDES`).
    pub side: [[i32; 3]; 3],
    /// The 5-tap derivative, antisymmetric (`SEPARABLE`).
    pub derivative: [i32; 5],
    /// The 5-tap smoothing, symmetric (`SEPARABLE`).
    pub smoothing: [i32; 5],
    /// Right shift, rounding half away from zero, to the output register.
    pub shift: u32,
}

impl Kernel {
    /// The exact sum rounded to the output register.
    #[inline(always)]
    pub fn round(&self, g: [i32; 3]) -> [i32; 3] {
        if self.shift == 0 {
            return g;
        }
        let half = 1 << (self.shift - 1);
        g.map(|v| {
            let m = (v.abs() + half) >> self.shift;
            if v < 0 {
                -m
            } else {
                m
            }
        })
    }
}
