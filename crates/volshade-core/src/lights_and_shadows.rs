//! Lights at infinity on the axes, with shadows computed as the volume
//! streams (section 3.3), and several lights through one shading table.
//!
//! # Axis lights
//! Up to all six axis directions (the paper allows three; volshade all six),
//! each named by the direction *toward* the light in the volume's frame:
//! `+x` is a light far out along +x. A voxel is in shadow from a light when
//! an opaque voxel lies between it and the light on the same axis line:
//! for `+x`, an opaque voxel at a larger x on the same scanline; for `−z`,
//! one in an earlier plane of the same (x, y) column. Opaque voxels of the
//! voxel's own run (contiguous along that line) do not count: they are its
//! own object, and counting them would shadow every surface that meets the
//! light at a grazing angle by its own staircase. Shadowed voxels keep the
//! ambient term.
//!
//! # When the occluder is known
//! * `−z`: every earlier plane has already streamed past: a little state
//!   per (x, y) column (in a run, first run ended) suffices (the paper's case).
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
//! would. The diffuse term is first divided by √m, m the number of axes
//! that carry a light: a unit normal meets at most one light of an axis,
//! and its lit terms then sum to at most √m, so several lights together
//! never give more than one light at full strength (ambient + diffuse ≤ 1
//! never saturates). Specular needs the viewer's direction, which a rearrangement does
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
                .ok_or_else(|| Error::Spec {
                    spec: text.to_string(),
                    reason: format!("'{name}' is not an axis light; use +x, -x, +y, -y, +z or -z"),
                })?;
            if mask & (1 << k) != 0 {
                return Err(Error::Spec {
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

/// The runs of opaque voxels along a line, as far as shadows need them:
/// where the first run ends and where the last run starts. A voxel lit from
/// the line's low end is shadowed when it lies beyond the first run; lit
/// from the high end, when it lies before the last run. Voxels of the run a
/// voxel belongs to are its own object, not occluders, so a surface is
/// never shadowed by the staircase of its own voxels ("shadow acne").
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Runs {
    first_run_end: i32,
    last_run_start: i32,
    previous: bool,
    first_closed: bool,
}

impl Runs {
    fn new(length: usize) -> Self {
        Runs {
            first_run_end: length as i32,
            last_run_start: -1,
            previous: false,
            first_closed: false,
        }
    }

    /// The next element of the line, at position `at`.
    #[inline(always)]
    fn push(&mut self, at: usize, opaque: bool) {
        if opaque && !self.previous {
            self.last_run_start = at as i32;
        }
        if !opaque && self.previous && !self.first_closed {
            self.first_run_end = at as i32;
            self.first_closed = true;
        }
        self.previous = opaque;
    }
}

/// Per-(x, y) column along z: where the first opaque run ends and the last
/// begins, for the ±z shadows. The default (empty) serves frames without them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ColumnExtents {
    pub first_run_end: Vec<i32>,
    pub last_run_start: Vec<i32>,
}

impl ColumnExtents {
    /// One pass over the volume: `opaque_row(z, y, row)` classifies
    /// scanline (y, z). The columns are split by scanline among `threads`
    /// threads (each walks every plane, for its own rows), so no merge is
    /// needed and the result does not depend on the thread count.
    pub fn compute(
        [nx, ny, nz]: [usize; 3],
        threads: usize,
        opaque_row: impl Fn(usize, usize, &mut [bool]) + Sync,
    ) -> Self {
        let bands = crate::processing_elements::slab_ranges(ny, threads);
        let parts: Vec<Vec<Runs>> = crate::processing_elements::map(threads, &bands, |rows| {
            let mut runs = vec![Runs::new(nz); nx * rows.len()];
            let mut row = vec![false; nx];
            for z in 0..nz {
                for (k, y) in rows.clone().enumerate() {
                    opaque_row(z, y, &mut row);
                    for (r, &o) in runs[nx * k..nx * (k + 1)].iter_mut().zip(&row) {
                        r.push(z, o);
                    }
                }
            }
            runs
        });
        let runs: Vec<Runs> = parts.into_iter().flatten().collect();
        ColumnExtents {
            first_run_end: runs.iter().map(|r| r.first_run_end).collect(),
            last_run_start: runs.iter().map(|r| r.last_run_start).collect(),
        }
    }
}

impl ColumnExtents {
    /// [`ColumnExtents::compute`] from opaque bit masks: `opaque_row(z, y,
    /// words)` fills scanline (y, z) as words of 64 voxels (0 past the end).
    /// Each thread owns a band of scanlines and advances the run states of
    /// 64 columns per word operation, plane by plane; the same result.
    pub fn compute_from_masks(
        [nx, ny, nz]: [usize; 3],
        threads: usize,
        opaque_row: impl Fn(usize, usize, &mut [u64]) + Sync,
    ) -> Self {
        let words = nx.div_ceil(64);
        let bands = crate::processing_elements::slab_ranges(ny, threads);
        let parts: Vec<(Vec<i32>, Vec<i32>)> =
            crate::processing_elements::map(threads, &bands, |rows| {
                let n = nx * rows.len();
                let (mut first_end, mut last_start) = (vec![nz as i32; n], vec![-1i32; n]);
                let mut previous = vec![0u64; words * rows.len()];
                let mut closed = vec![0u64; words * rows.len()];
                let mut row = vec![0u64; words];
                for z in 0..nz {
                    for (k, y) in rows.clone().enumerate() {
                        opaque_row(z, y, &mut row);
                        let states = k * words..(k + 1) * words;
                        let lines = nx * k..nx * (k + 1);
                        push_words(
                            &row,
                            &mut previous[states.clone()],
                            &mut closed[states],
                            z as i32,
                            &mut first_end[lines.clone()],
                            &mut last_start[lines],
                        );
                    }
                }
                (first_end, last_start)
            });
        let mut c = ColumnExtents {
            first_run_end: Vec::with_capacity(nx * ny),
            last_run_start: Vec::with_capacity(nx * ny),
        };
        for (f, l) in parts {
            c.first_run_end.extend(f);
            c.last_run_start.extend(l);
        }
        c
    }
}

/// Within one plane, the same for each scanline (along x) and each column
/// (along y).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PlaneExtents {
    pub line_first_run_end: Vec<i32>,
    pub line_last_run_start: Vec<i32>,
    pub column_first_run_end: Vec<i32>,
    pub column_last_run_start: Vec<i32>,
}

impl PlaneExtents {
    /// Fill from a plane: `row(y)` gives scanline y's grey values (nx of
    /// them), opaque where ≥ `threshold`. The scanline runs if `lines` (for
    /// ±x lights), the column runs if `columns` (±y). Each line is searched
    /// from its ends for the run boundaries, so most voxels are never read.
    pub fn compute<'r>(
        &mut self,
        row: impl Fn(usize) -> &'r [u8],
        [nx, ny]: [usize; 2],
        threshold: u8,
        lines: bool,
        columns: bool,
    ) {
        self.line_first_run_end.clear();
        self.line_last_run_start.clear();
        if lines {
            for y in 0..ny {
                let (first, last) = runs_of(nx, |x| row(y)[x] >= threshold);
                self.line_first_run_end.push(first);
                self.line_last_run_start.push(last);
            }
        }
        if columns {
            self.column_first_run_end.clear();
            self.column_last_run_start.clear();
            for x in 0..nx {
                let (first, last) = runs_of(ny, |y| row(y)[x] >= threshold);
                self.column_first_run_end.push(first);
                self.column_last_run_start.push(last);
            }
        }
    }
}

impl PlaneExtents {
    /// The same extents from the plane's opacity as bit masks: `row(y)`
    /// gives scanline y as words of 64 voxels (bit x % 64 of word x / 64, as
    /// `simd::opaque_mask` makes them, 0 past the end). Lines are searched
    /// a word at a time; columns advance all their run states a word of 64
    /// columns at a time, row by row, touching only the run boundaries.
    pub fn compute_from_masks<'r>(
        &mut self,
        row: impl Fn(usize) -> &'r [u64],
        [nx, ny]: [usize; 2],
        lines: bool,
        columns: bool,
    ) {
        self.line_first_run_end.clear();
        self.line_last_run_start.clear();
        if lines {
            for y in 0..ny {
                let (first, last) = runs_of_mask(row(y), nx);
                self.line_first_run_end.push(first);
                self.line_last_run_start.push(last);
            }
        }
        if columns {
            self.column_first_run_end.clear();
            self.column_first_run_end.resize(nx, ny as i32);
            self.column_last_run_start.clear();
            self.column_last_run_start.resize(nx, -1);
            let words = nx.div_ceil(64);
            let (mut previous, mut closed) = (vec![0u64; words], vec![0u64; words]);
            for y in 0..ny {
                push_words(
                    &row(y)[..words],
                    &mut previous,
                    &mut closed,
                    y as i32,
                    &mut self.column_first_run_end,
                    &mut self.column_last_run_start,
                );
            }
        }
    }
}

/// Advance the run states of 64 lines per word by one element, at position
/// `at`: `row` holds the lines' opacity there (bit b of word w is line 64w +
/// b), `previous` and `closed` the states (the opacity one step back, and
/// whether the first run has ended), `first_end` and `last_start` the
/// extents, indexed by line. The word form of `Runs::push`.
#[inline]
fn push_words(
    row: &[u64],
    previous: &mut [u64],
    closed: &mut [u64],
    at: i32,
    first_end: &mut [i32],
    last_start: &mut [i32],
) {
    for (w, &r) in row.iter().enumerate() {
        let mut starts = r & !previous[w];
        while starts != 0 {
            last_start[64 * w + starts.trailing_zeros() as usize] = at;
            starts &= starts - 1;
        }
        let mut ends = previous[w] & !r & !closed[w];
        closed[w] |= ends;
        while ends != 0 {
            first_end[64 * w + ends.trailing_zeros() as usize] = at;
            ends &= ends - 1;
        }
        previous[w] = r;
    }
}

/// [`runs_of`] for a line given as opaque bit masks of `n` voxels.
fn runs_of_mask(words: &[u64], n: usize) -> (i32, i32) {
    let bit = |x: usize| words[x / 64] >> (x % 64) & 1 == 1;
    let Some(first) = first_set(words, 0, false) else {
        return (n as i32, -1);
    };
    let first_end = first_set(words, first, true).unwrap_or(n).min(n);
    let last = (0..words.len())
        .rev()
        .find(|&w| words[w] != 0)
        .map(|w| 64 * w + 63 - words[w].leading_zeros() as usize)
        .unwrap_or(first);
    // The last transparent voxel at or before `last`, word by word from the top.
    let mut last_start = 0;
    let mut x = last;
    loop {
        let w = x / 64;
        let below = if x % 64 == 63 {
            u64::MAX
        } else {
            (1u64 << (x % 64 + 1)) - 1
        };
        let clear = !words[w] & below;
        if clear != 0 {
            last_start = 64 * w + 63 - clear.leading_zeros() as usize + 1;
            break;
        }
        if w == 0 {
            break;
        }
        x = 64 * w - 1;
    }
    debug_assert!(bit(last) && (last_start == 0 || !bit(last_start - 1)));
    (first_end as i32, last_start as i32)
}

/// The first voxel at or after `from` that is opaque (`transparent`
/// false) or transparent (true), within the words.
fn first_set(words: &[u64], from: usize, transparent: bool) -> Option<usize> {
    let mut w = from / 64;
    let mut mask = u64::MAX << (from % 64);
    while w < words.len() {
        let v = if transparent { !words[w] } else { words[w] } & mask;
        if v != 0 {
            return Some(64 * w + v.trailing_zeros() as usize);
        }
        w += 1;
        mask = u64::MAX;
    }
    None
}

/// (end of the first opaque run, start of the last) of a line of `n`
/// elements; (n, −1) when none is opaque.
#[inline(always)]
fn runs_of(n: usize, opaque: impl Fn(usize) -> bool) -> (i32, i32) {
    let Some(first) = (0..n).find(|&i| opaque(i)) else {
        return (n as i32, -1);
    };
    let first_end = (first..n).find(|&i| !opaque(i)).unwrap_or(n);
    let last = (0..n).rev().find(|&i| opaque(i)).unwrap_or(first);
    let last_start = (0..=last).rev().find(|&i| !opaque(i)).map_or(0, |i| i + 1);
    (first_end as i32, last_start as i32)
}

/// Whether the opaque voxel (x, y, z) is in shadow from `light`: an opaque
/// voxel of another run lies between it and the light.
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
        (0, true) => xi < plane.line_last_run_start[y],
        (0, false) => xi >= plane.line_first_run_end[y],
        (1, true) => yi < plane.column_last_run_start[x],
        (1, false) => yi >= plane.column_first_run_end[x],
        (_, true) => zi < columns.last_run_start[x + nx * y],
        (_, false) => zi >= columns.first_run_end[x + nx * y],
    }
}

/// Which voxels are in shadow from `light`: the same extents and test the
/// renderer uses, for the whole volume at once (for tests and tools).
/// `opaque(x, y, z)` classifies.
pub fn shadow_mask(
    dims: [usize; 3],
    light: AxisLight,
    opaque: impl Fn(usize, usize, usize) -> bool + Sync,
) -> Vec<bool> {
    let [nx, ny, nz] = dims;
    let columns = ColumnExtents::compute(dims, 1, |z, y, row| {
        for (x, o) in row.iter_mut().enumerate() {
            *o = opaque(x, y, z);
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
        let grey: Vec<u8> = plane.iter().map(|&o| o as u8).collect();
        extents.compute(|y| &grey[nx * y..nx * (y + 1)], [nx, ny], 1, true, true);
        for y in 0..ny {
            for x in 0..nx {
                mask[x + nx * (y + ny * z)] = in_shadow(light, [x, y, z], nx, &extents, &columns);
            }
        }
    }
    mask
}

#[cfg(test)]
mod mask_tests {
    use super::*;
    use crate::test_support::SplitMix64;

    #[test]
    fn extents_from_masks_equal_extents_from_grey_values() {
        let mut rng = SplitMix64(17);
        for (nx, ny) in [
            (1usize, 1usize),
            (5, 3),
            (64, 7),
            (65, 9),
            (130, 33),
            (200, 2),
        ] {
            for density in [0u64, 3, 6, 9] {
                let plane: Vec<u8> = (0..nx * ny)
                    .map(|_| {
                        if rng.next_u64() % 10 < density {
                            200
                        } else {
                            0
                        }
                    })
                    .collect();
                let words = nx.div_ceil(64);
                let mut masks = vec![0u64; words * ny];
                for (i, &g) in plane.iter().enumerate() {
                    if g >= 100 {
                        let (x, y) = (i % nx, i / nx);
                        masks[y * words + x / 64] |= 1 << (x % 64);
                    }
                }
                let mut a = PlaneExtents::default();
                a.compute(|y| &plane[nx * y..nx * (y + 1)], [nx, ny], 100, true, true);
                let mut b = PlaneExtents::default();
                b.compute_from_masks(|y| &masks[y * words..(y + 1) * words], [nx, ny], true, true);
                assert_eq!(a, b, "{nx}x{ny}, density {density}");
                // The same plane as a column volume of depth ny (z = y here).
                let dims = [nx, 2, ny];
                let grey = |x: usize, y: usize, z: usize| {
                    if y == 0 {
                        plane[x + nx * z]
                    } else {
                        plane[(nx - 1 - x) + nx * z]
                    }
                };
                let columns = ColumnExtents::compute(dims, 2, |z, y, row| {
                    for (x, o) in row.iter_mut().enumerate() {
                        *o = grey(x, y, z) >= 100;
                    }
                });
                let from_masks = ColumnExtents::compute_from_masks(dims, 3, |z, y, row| {
                    row.fill(0);
                    for x in 0..nx {
                        if grey(x, y, z) >= 100 {
                            row[x / 64] |= 1 << (x % 64);
                        }
                    }
                });
                assert_eq!(
                    columns, from_masks,
                    "{nx}x{ny} as columns, density {density}"
                );
            }
        }
    }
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
    fn runs_are_found_from_the_line_ends() {
        let line = |s: &str| s.bytes().map(|b| (b == b'#') as u8).collect::<Vec<u8>>();
        for (text, want) in [
            ("..##..#.##.", (4, 8)),
            ("...........", (11, -1)),
            ("###", (3, 0)),
            ("#..#", (1, 3)),
            (".#.", (2, 1)),
        ] {
            let l = line(text);
            assert_eq!(runs_of(l.len(), |i| l[i] == 1), want, "{text}");
        }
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
