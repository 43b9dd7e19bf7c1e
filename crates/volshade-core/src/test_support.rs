//! Deterministic test volumes (no external random crate).

use crate::volume::Volume;

/// SplitMix64: a small, well-mixed, reproducible generator.
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A volume of uniformly random grey values.
pub fn random_volume(dims: [usize; 3], seed: u64) -> Volume {
    let mut rng = SplitMix64(seed);
    Volume::from_fn(dims, [1.0; 3], |_, _, _| rng.next_u64() as u8)
        .expect("test dimensions are valid")
}

/// The rows of a pairwise test matrix over factors with `levels[f]` levels
/// each: every pair of levels of every two factors meets in some row, and
/// no two choices are always coupled. Greedy (each row the best of 64
/// random candidates built around a pair not yet covered), deterministic
/// for a seed.
pub fn pairwise(levels: &[usize], seed: u64) -> Vec<Vec<usize>> {
    use std::collections::BTreeSet;
    /// Factors i < j at levels a, b.
    type Pair = (usize, usize, usize, usize);
    let n = levels.len();
    let mut uncovered = BTreeSet::new();
    for i in 0..n {
        for j in i + 1..n {
            for a in 0..levels[i] {
                for b in 0..levels[j] {
                    uncovered.insert((i, j, a, b));
                }
            }
        }
    }
    let covers = |row: &[usize], set: &BTreeSet<Pair>| {
        let mut c = Vec::new();
        for i in 0..n {
            for j in i + 1..n {
                if set.contains(&(i, j, row[i], row[j])) {
                    c.push((i, j, row[i], row[j]));
                }
            }
        }
        c
    };
    let mut rng = SplitMix64(seed);
    let mut rows = Vec::new();
    while let Some(&(i, j, a, b)) = uncovered.iter().next() {
        let mut best: Option<(Vec<usize>, Vec<Pair>)> = None;
        for _ in 0..64 {
            let mut row: Vec<usize> = levels
                .iter()
                .map(|&l| (rng.next_u64() % l as u64) as usize)
                .collect();
            row[i] = a;
            row[j] = b;
            let c = covers(&row, &uncovered);
            if best.as_ref().is_none_or(|(_, bc)| c.len() > bc.len()) {
                best = Some((row, c));
            }
        }
        let (row, c) = best.expect("64 candidates");
        for p in c {
            uncovered.remove(&p);
        }
        rows.push(row);
    }
    rows
}

/// The ray of output pixel (x, y)'s centre in a frame of `plan` (the
/// shear-warp's geometry: physical offset Rᵀ·(X, Y, t) from the pivot), in
/// voxel index units: its point at depth t = 0 mm and its step per mm.
pub fn pixel_ray(plan: &crate::FramePlan, x: usize, y: usize) -> ([f64; 3], [f64; 3]) {
    let r = plan.rotation;
    let ox = (x as f64 + 0.5 - plan.image_centre[0]) / plan.scale;
    let oy = (y as f64 + 0.5 - plan.image_centre[1]) / plan.scale;
    let start =
        std::array::from_fn(|c| plan.pivot[c] + (r[0][c] * ox + r[1][c] * oy) / plan.spacing[c]);
    let step = std::array::from_fn(|c| r[2][c] / plan.spacing[c]);
    (start, step)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairwise_rows_cover_every_pair_of_levels() {
        let levels = [3, 4, 6, 2, 5];
        let rows = pairwise(&levels, 1);
        for i in 0..levels.len() {
            for j in i + 1..levels.len() {
                for a in 0..levels[i] {
                    for b in 0..levels[j] {
                        assert!(
                            rows.iter().any(|r| r[i] == a && r[j] == b),
                            "factors {i},{j} levels {a},{b}"
                        );
                    }
                }
            }
        }
        // Far fewer rows than the full product (720), at least the largest pair (30).
        assert!((30..=60).contains(&rows.len()), "{} rows", rows.len());
        assert_eq!(rows, pairwise(&levels, 1), "deterministic");
    }
}
