//! Cut-aways (section 6, Figure 9): regions of the volume made transparent,
//! and the faces of those regions, where the original grey data passes
//! through to the image instead of the shaded surface.
//!
//! A cut removes voxels by their centre, in voxel index coordinates:
//! * `Box { min, max }` removes voxels with `min ≤ (x, y, z) ≤ max` on every axis;
//! * `HalfSpace { normal, offset }` removes voxels with `normal · (x, y, z) > offset`.
//!
//! Removed voxels read as zero *before* the plane buffer, so the rest of
//! the pipeline (gradients, shadows, visibility) sees the cut volume: with
//! [`CutShows::Surface`] the cut face is a shaded surface like any other.
//! With [`CutShows::Grey`], the voxels of the cut face — kept voxels with a
//! removed face neighbour — whose grey value is at least `grey_floor` are
//! drawn whatever the threshold, with their own grey value as the pixel: the
//! scan itself, unshaded. (`grey_floor`, default 1, keeps the air around an
//! object transparent on the face.)

use crate::error::{out_of_range, Error};

/// One cut, in voxel index coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cut {
    Box { min: [f64; 3], max: [f64; 3] },
    HalfSpace { normal: [f64; 3], offset: f64 },
}

/// The form [`Cut::parse`] reads, with each number as Rust prints it (the
/// shortest that reads back to the same value).
impl std::fmt::Display for Cut {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Cut::Box { min, max } => write!(
                f,
                "box:{},{},{},{},{},{}",
                min[0], min[1], min[2], max[0], max[1], max[2]
            ),
            Cut::HalfSpace { normal, offset } => write!(
                f,
                "halfspace:{},{},{},{offset}",
                normal[0], normal[1], normal[2]
            ),
        }
    }
}

impl Cut {
    /// The same region on a grid `factor` times finer along `axis` (the
    /// plane interpolator's): index coordinates there are `factor` times
    /// larger.
    pub fn scaled(&self, axis: usize, factor: f64) -> Cut {
        match *self {
            Cut::Box { mut min, mut max } => {
                // An edge at stored index e is at e · factor on the finer
                // grid: the stored planes keep their fate, and the inserted
                // planes between them follow the same box.
                min[axis] *= factor;
                max[axis] *= factor;
                Cut::Box { min, max }
            }
            Cut::HalfSpace { mut normal, offset } => {
                normal[axis] /= factor;
                Cut::HalfSpace { normal, offset }
            }
        }
    }

    /// Whether the voxel centred at p is removed.
    #[inline(always)]
    pub fn removes(&self, p: [f64; 3]) -> bool {
        match *self {
            Cut::Box { min, max } => (0..3).all(|k| min[k] <= p[k] && p[k] <= max[k]),
            Cut::HalfSpace { normal, offset } => {
                normal[0] * p[0] + normal[1] * p[1] + normal[2] * p[2] > offset
            }
        }
    }

    /// Whether some voxel within one step (on any axis) of p can be removed:
    /// a cheap test before the six neighbour tests.
    #[inline(always)]
    fn near(&self, p: [f64; 3]) -> bool {
        match *self {
            Cut::Box { min, max } => (0..3).all(|k| min[k] - 1.0 <= p[k] && p[k] <= max[k] + 1.0),
            Cut::HalfSpace { normal, offset } => {
                let reach = normal[0].abs().max(normal[1].abs()).max(normal[2].abs());
                normal[0] * p[0] + normal[1] * p[1] + normal[2] * p[2] + reach > offset
            }
        }
    }

    /// Whether some voxel of the block of voxels within `radius` steps on
    /// every axis of p (the 3×3×3 block at radius 1, the 5×5×5 at 2) can be
    /// removed.
    #[inline(always)]
    fn near_block(&self, p: [f64; 3], radius: f64) -> bool {
        match *self {
            Cut::Box { min, max } => {
                (0..3).all(|k| min[k] - radius <= p[k] && p[k] <= max[k] + radius)
            }
            Cut::HalfSpace { normal, offset } => {
                let reach = radius * (normal[0].abs() + normal[1].abs() + normal[2].abs());
                normal[0] * p[0] + normal[1] * p[1] + normal[2] * p[2] + reach > offset
            }
        }
    }

    /// Parse `box:X0,Y0,Z0,X1,Y1,Z1` or `halfspace:A,B,C,D`.
    pub fn parse(text: &str) -> Result<Self, Error> {
        let fail = |reason: &str| Error::Spec {
            spec: text.to_string(),
            reason: reason.to_string(),
        };
        let (kind, values) = text
            .split_once(':')
            .ok_or_else(|| fail("expected box:X0,Y0,Z0,X1,Y1,Z1 or halfspace:A,B,C,D"))?;
        let v: Vec<f64> = values
            .split(',')
            .map(|t| t.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<_>>()
            .ok_or_else(|| fail("every value must be a finite number"))?;
        match (kind, v.len()) {
            ("box", 6) => {
                let (min, max) = ([v[0], v[1], v[2]], [v[3], v[4], v[5]]);
                if (0..3).any(|k| min[k] > max[k]) {
                    return Err(fail(
                        "box corners must satisfy X0 <= X1, Y0 <= Y1, Z0 <= Z1",
                    ));
                }
                Ok(Cut::Box { min, max })
            }
            ("halfspace", 4) => {
                if v[..3].iter().all(|&x| x == 0.0) {
                    return Err(fail("the half-space normal A,B,C must not be zero"));
                }
                Ok(Cut::HalfSpace {
                    normal: [v[0], v[1], v[2]],
                    offset: v[3],
                })
            }
            ("box", _) => Err(fail("box takes six numbers X0,Y0,Z0,X1,Y1,Z1")),
            ("halfspace", _) => Err(fail(
                "halfspace takes four numbers A,B,C,D (removes A·x+B·y+C·z > D)",
            )),
            _ => Err(fail(
                "unknown cut; box:X0,Y0,Z0,X1,Y1,Z1 or halfspace:A,B,C,D",
            )),
        }
    }
}

/// What a cut face shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CutShows {
    /// The original grey values (the paper's Figure 9).
    Grey,
    /// The shaded surface of the cut volume.
    Surface,
}

/// Most cuts in one frame.
pub const MAX_CUTS: usize = 4;

/// Apply `f(word, bits)` to each word of `row` holding bits a..b (bit x %
/// 64 of word x / 64), with the bits of the range in that word.
fn bit_range(row: &mut [u64], a: usize, b: usize, mut f: impl FnMut(&mut u64, u64)) {
    let mut x = a;
    while x < b {
        let w = x / 64;
        let (lo, hi) = (x % 64, (b - 64 * w).min(64));
        let bits = if hi - lo == 64 {
            u64::MAX
        } else {
            ((1u64 << (hi - lo)) - 1) << lo
        };
        f(&mut row[w], bits);
        x = 64 * w + hi;
    }
}

/// The cuts of one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutAway {
    pub cuts: [Option<Cut>; MAX_CUTS],
    pub shows: CutShows,
    /// Face voxels below this grey value stay transparent (Grey mode).
    pub grey_floor: u8,
}

impl Default for CutAway {
    fn default() -> Self {
        CutAway {
            cuts: [None; MAX_CUTS],
            shows: CutShows::Grey,
            grey_floor: 1,
        }
    }
}

impl CutAway {
    /// Cuts from a list (at most [`MAX_CUTS`]).
    pub fn new(cuts: &[Cut], shows: CutShows) -> Result<Self, Error> {
        if cuts.len() > MAX_CUTS {
            return Err(out_of_range("cuts", cuts.len(), "0..=4"));
        }
        let mut c = CutAway {
            shows,
            ..CutAway::default()
        };
        for (slot, cut) in c.cuts.iter_mut().zip(cuts) {
            *slot = Some(*cut);
        }
        Ok(c)
    }

    pub fn is_active(&self) -> bool {
        self.cuts.iter().any(Option::is_some)
    }

    /// The cut-away on a grid `factor` times finer along `axis`.
    pub fn scaled(&self, axis: usize, factor: f64) -> CutAway {
        CutAway {
            cuts: self.cuts.map(|c| c.map(|c| c.scaled(axis, factor))),
            ..*self
        }
    }

    /// Whether voxel (x, y, z) is removed by any cut. Decided by the same
    /// scanline runs the pipeline uses, so the two never disagree at a
    /// boundary by a rounding.
    #[inline(always)]
    pub fn removes(&self, x: usize, y: usize, z: usize) -> bool {
        self.removed_runs(y, z, usize::MAX / 2)
            .iter()
            .any(|&(a, b)| a <= x && x < b)
    }

    /// Whether voxel (x, y, z) is on a cut face: kept, with a removed face
    /// neighbour inside the grid of `dims`.
    #[inline(always)]
    pub fn is_face(&self, x: usize, y: usize, z: usize, dims: [usize; 3]) -> bool {
        let p = [x as f64, y as f64, z as f64];
        if !self.cuts.iter().flatten().any(|c| c.near(p)) || self.removes(x, y, z) {
            return false;
        }
        let [nx, ny, nz] = dims;
        (x > 0 && self.removes(x - 1, y, z))
            || (x + 1 < nx && self.removes(x + 1, y, z))
            || (y > 0 && self.removes(x, y - 1, z))
            || (y + 1 < ny && self.removes(x, y + 1, z))
            || (z > 0 && self.removes(x, y, z - 1))
            || (z + 1 < nz && self.removes(x, y, z + 1))
    }

    /// The removed voxels of scanline (y, z) as half-open x intervals
    /// (at most one per cut; empty ones are `(0, 0)`): the cut decided once
    /// per scanline, not per voxel. Agrees with [`Self::removes`].
    pub fn removed_runs(&self, y: usize, z: usize, nx: usize) -> [(usize, usize); MAX_CUTS] {
        let mut runs = [(0usize, 0usize); MAX_CUTS];
        let (yf, zf, n) = (y as f64, z as f64, nx as f64);
        let clamp = |v: f64| v.clamp(0.0, n) as usize;
        for (run, cut) in runs.iter_mut().zip(self.cuts.iter()) {
            *run = match cut {
                None => (0, 0),
                Some(Cut::Box { min, max })
                    if min[1] <= yf && yf <= max[1] && min[2] <= zf && zf <= max[2] =>
                {
                    (clamp(min[0].ceil()), clamp(max[0].floor() + 1.0))
                }
                Some(Cut::Box { .. }) => (0, 0),
                Some(Cut::HalfSpace { normal, offset }) => {
                    // normal.x · x > offset − normal.y · y − normal.z · z =: r
                    let r = offset - normal[1] * yf - normal[2] * zf;
                    if normal[0] > 0.0 {
                        (clamp((r / normal[0]).floor() + 1.0), nx)
                    } else if normal[0] < 0.0 {
                        (0, clamp((r / normal[0]).ceil()))
                    } else if 0.0 > r {
                        (0, nx)
                    } else {
                        (0, 0)
                    }
                }
            };
        }
        runs
    }

    /// Whether some cut can remove a voxel within `radius` steps on every
    /// axis of (x, y, z): when not, the estimator's window (3×3×3 at radius
    /// 1, 5×5×5 at 2) is untouched by the cut.
    pub fn near_block_within(&self, x: usize, y: usize, z: usize, radius: usize) -> bool {
        let p = [x as f64, y as f64, z as f64];
        self.cuts
            .iter()
            .flatten()
            .any(|c| c.near_block(p, radius as f64))
    }

    /// The removed voxels of scanline (y, z) as bit masks (bit x % 64 of
    /// word x / 64), into `row`.
    pub fn removed_mask(&self, y: usize, z: usize, nx: usize, row: &mut [u64]) {
        row.fill(0);
        for (a, b) in self.removed_runs(y, z, nx) {
            bit_range(row, a, b.min(nx), |w, m| *w |= m);
        }
    }

    /// Clear the removed voxels of scanline (y, z) from opaque masks `row`.
    pub fn clear_removed(&self, y: usize, z: usize, nx: usize, row: &mut [u64]) {
        for (a, b) in self.removed_runs(y, z, nx) {
            bit_range(row, a, b.min(nx), |w, m| *w &= !m);
        }
    }

    /// The cut-face voxels of plane z (see [`Self::is_face`]) as bit masks,
    /// a row of `nx.div_ceil(64)` words per scanline (bit x % 64 of word
    /// x / 64), from the removed runs of the plane and its neighbours: once
    /// per plane, 64 voxels per word operation.
    pub fn face_masks(&self, z: usize, [nx, ny, nz]: [usize; 3], face: &mut Vec<u64>) {
        let words = nx.div_ceil(64);
        face.clear();
        face.resize(words * ny, 0);
        let empty = |runs: &[(usize, usize); MAX_CUTS]| runs.iter().all(|&(a, b)| a >= b);
        let mut here = vec![0u64; words];
        let mut other = vec![0u64; words];
        for y in 0..ny {
            let neighbours = [
                (y > 0).then(|| (y - 1, z)),
                (y + 1 < ny).then(|| (y + 1, z)),
                (z > 0).then(|| (y, z - 1)),
                (z + 1 < nz).then(|| (y, z + 1)),
            ];
            let quiet = empty(&self.removed_runs(y, z, nx))
                && neighbours
                    .iter()
                    .flatten()
                    .all(|&(yy, zz)| empty(&self.removed_runs(yy, zz, nx)));
            if quiet {
                continue;
            }
            self.removed_mask(y, z, nx, &mut here);
            let row = &mut face[words * y..words * (y + 1)];
            for w in 0..words {
                let left = (here[w] << 1) | if w > 0 { here[w - 1] >> 63 } else { 0 };
                let right = (here[w] >> 1) | if w + 1 < words { here[w + 1] << 63 } else { 0 };
                row[w] = left | right;
            }
            for (yy, zz) in neighbours.into_iter().flatten() {
                self.removed_mask(yy, zz, nx, &mut other);
                for (r, &o) in row.iter_mut().zip(&other) {
                    *r |= o;
                }
            }
            // Faces are not removed themselves; nothing past the row's end.
            for (w, r) in row.iter_mut().enumerate() {
                *r &= !here[w];
                if 64 * (w + 1) > nx {
                    *r &= (1u64 << (nx - 64 * w)) - 1;
                }
            }
        }
    }

    /// Plane z with removed voxels set to zero, into `out`.
    pub fn cut_plane(&self, plane: &[u8], [nx, ny]: [usize; 2], z: usize, out: &mut Vec<u8>) {
        out.clear();
        out.extend_from_slice(plane);
        for y in 0..ny {
            for (a, b) in self.removed_runs(y, z, nx) {
                if a < b {
                    out[nx * y + a..nx * y + b].fill(0);
                }
            }
        }
    }
}

#[cfg(test)]
mod mask_tests {
    use super::*;

    #[test]
    fn face_masks_mark_exactly_the_cut_faces() {
        let dims = [70, 11, 9];
        let cuts = [
            Cut::Box {
                min: [3.0, -1.0, 2.0],
                max: [66.5, 6.0, 5.0],
            },
            Cut::HalfSpace {
                normal: [-1.0, 0.5, 0.25],
                offset: -20.0,
            },
        ];
        let cut = CutAway::new(&cuts, CutShows::Grey).unwrap();
        let mut masks = Vec::new();
        let words = 2;
        for z in 0..dims[2] {
            cut.face_masks(z, dims, &mut masks);
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let bit = masks[words * y + x / 64] >> (x % 64) & 1 == 1;
                    assert_eq!(bit, cut.is_face(x, y, z, dims), "voxel {x},{y},{z}");
                }
                assert_eq!(
                    masks[words * y + 1] >> (dims[0] - 64),
                    0,
                    "no bits past the row"
                );
            }
        }
        // near_block_within(.., 1) is never false where the 3×3×3 block holds a removed voxel.
        for z in 1..dims[2] - 1 {
            for y in 1..dims[1] - 1 {
                for x in 1..dims[0] - 1 {
                    let touched = (0..27)
                        .any(|k| cut.removes(x + k % 3 - 1, y + k / 3 % 3 - 1, z + k / 9 - 1));
                    assert!(
                        !touched || cut.near_block_within(x, y, z, 1),
                        "voxel {x},{y},{z}"
                    );
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cut_prints_as_it_parses() {
        for text in ["box:-1,0.5,2,3,4.25,5", "halfspace:1,-0.5,0.333,12.5"] {
            let cut = Cut::parse(text).unwrap();
            assert_eq!(cut.to_string(), text);
            assert_eq!(Cut::parse(&cut.to_string()).unwrap(), cut);
        }
        let third = Cut::HalfSpace {
            normal: [1.0 / 3.0, 0.0, 1.0],
            offset: 2.0 / 3.0,
        };
        assert_eq!(Cut::parse(&third.to_string()).unwrap(), third);
    }

    #[test]
    fn parsing_and_geometry() {
        let b = Cut::parse("box:1,2,3,4,5,6").unwrap();
        assert!(b.removes([1.0, 5.0, 3.0]) && !b.removes([0.0, 5.0, 3.0]));
        let h = Cut::parse("halfspace:1,0,0,10").unwrap();
        assert!(h.removes([11.0, 0.0, 0.0]) && !h.removes([10.0, 0.0, 0.0]));
        for bad in [
            "box:1,2,3",
            "box:5,0,0,1,1,1",
            "halfspace:0,0,0,1",
            "ball:1,2",
            "box:a,b,c,d,e,f",
            "box",
        ] {
            assert!(Cut::parse(bad).is_err(), "{bad}");
        }
        let c = CutAway::new(&[h], CutShows::Grey).unwrap();
        assert!(c.is_face(10, 3, 3, [20, 20, 20]));
        assert!(!c.is_face(9, 3, 3, [20, 20, 20]));
        assert!(!c.is_face(11, 3, 3, [20, 20, 20]));
        let mut out = Vec::new();
        c.cut_plane(&[7; 20 * 2], [20, 2], 0, &mut out);
        assert_eq!(&out[9..13], &[7, 7, 0, 0]);
        assert!(CutAway::new(&[h; 5], CutShows::Grey).is_err());
    }

    #[test]
    fn scanline_runs_and_face_planes_agree_with_the_per_voxel_definitions() {
        let dims = [13, 11, 9];
        let cuts = [
            Cut::parse("box:2.5,1,0,8,7.2,4").unwrap(),
            Cut::parse("halfspace:0.7,-0.3,0.2,3.1").unwrap(),
            Cut::parse("halfspace:-1,0.5,0,-6").unwrap(),
            Cut::parse("halfspace:0,1,-1,2").unwrap(),
        ];
        for n in 1..=cuts.len() {
            let c = CutAway::new(&cuts[..n], CutShows::Grey).unwrap();
            let mut face = Vec::new();
            let mut plane = Vec::new();
            for z in 0..dims[2] {
                c.face_masks(z, dims, &mut face);
                c.cut_plane(
                    &vec![9; dims[0] * dims[1]],
                    [dims[0], dims[1]],
                    z,
                    &mut plane,
                );
                for y in 0..dims[1] {
                    for x in 0..dims[0] {
                        let i = x + dims[0] * y;
                        assert_eq!(
                            face[y * dims[0].div_ceil(64) + x / 64] >> (x % 64) & 1 == 1,
                            c.is_face(x, y, z, dims),
                            "{n} cuts, face ({x},{y},{z})"
                        );
                        assert_eq!(
                            plane[i] == 0,
                            c.removes(x, y, z),
                            "{n} cuts, removed ({x},{y},{z})"
                        );
                    }
                }
            }
        }
    }
}
