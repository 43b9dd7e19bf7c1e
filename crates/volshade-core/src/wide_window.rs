//! The 5×5×5 window, beyond the paper: the cubic window two planes wider.
//! Its plane buffer keeps four planes and the arriving one — the paper's
//! structure (section 5) with a border of two voxels — so every voxel is
//! still read from the source once, and the window sees the 124 voxels
//! around its centre. The separable 5×5×5 estimators read it (their
//! arithmetic is in `gradient_calculator`, on this same type).
//!
//! # Border policy
//! The cubic window's: every voxel outside the grid reads as grey value 0,
//! in x, y and z alike (here two voxels deep, two zero planes before the
//! first and after the last).

use crate::cut_away::CutAway;
use crate::kernel::Kernel;
use crate::plane_buffer::streamed_plane;
use crate::simd::CpuLevel;
use crate::table_index::IndexFormat;
use crate::volume::Volume;
use std::ops::Range;

/// Planes in the ring: the four the buffer keeps and the arriving one.
pub const PLANES: usize = 5;
/// Zero border around each padded plane.
pub const BORDER: usize = 2;

/// The columns [`FilteredPlanes`]' passes take at a time: 16 i32 lanes,
/// one AVX-512 vector or two AVX2 ones. A row's z sums are computed a block
/// of these bordered columns at a time, the first time a span needs one of
/// them, so a short span costs little more than its own columns.
pub(crate) const LANES: usize = 16;

/// Bordered rows of z sums [`FilteredPlanes`] keeps: the five a scanline
/// reads, rounded up to a power of two.
const RING: usize = 8;

/// The 5×5×5 window: five zero-bordered planes, z−2 ..= z+2, of
/// `(nx+4)·(ny+4)` bytes each.
#[derive(Clone, Copy, Debug)]
pub struct WideWindow<'a> {
    pub(crate) planes: [&'a [u8]; PLANES],
    pub(crate) dims: [usize; 2],
}

impl<'a> WideWindow<'a> {
    pub(crate) fn new(planes: [&'a [u8]; PLANES], dims: [usize; 2]) -> Self {
        WideWindow { planes, dims }
    }

    /// The plane's nx, ny.
    pub fn dims(&self) -> [usize; 2] {
        self.dims
    }

    /// Voxels per scanline of the padded planes (nx + 4).
    #[inline(always)]
    pub fn padded_width(&self) -> usize {
        self.dims[0] + 2 * BORDER
    }

    /// Offset of voxel (x, y) of the centre plane in the padded planes.
    #[inline(always)]
    pub fn padded_index(&self, x: usize, y: usize) -> usize {
        (x + BORDER) + (y + BORDER) * self.padded_width()
    }

    /// The centre plane's scanline y: `nx` voxels.
    #[inline(always)]
    pub fn centre_row(&self, y: usize) -> &'a [u8] {
        let start = self.padded_index(0, y);
        &self.planes[BORDER][start..start + self.dims[0]]
    }

    /// The voxel at (x, y) of the plane `dz` (−2..=2) from the centre, x
    /// and y in −2..nx+2 and −2..ny+2. For tests, not the voxel loop.
    pub fn voxel(&self, [x, y, dz]: [isize; 3]) -> u8 {
        let b = BORDER as isize;
        let i = (x + b) as usize + (y + b) as usize * self.padded_width();
        self.planes[(dz + b) as usize][i]
    }
}

/// A ring of five zero-bordered planes feeding the 5×5×5 window.
#[derive(Clone, Debug)]
pub struct WidePlaneBuffer {
    nx: usize,
    ny: usize,
    planes: [Vec<u8>; PLANES],
    /// Slot holding the oldest plane; the next push overwrites it.
    oldest: usize,
}

impl WidePlaneBuffer {
    /// An empty buffer: every plane reads as zero, as the border policy
    /// requires before the first plane.
    pub fn new(nx: usize, ny: usize) -> Self {
        let padded = (nx + 2 * BORDER) * (ny + 2 * BORDER);
        WidePlaneBuffer {
            nx,
            ny,
            planes: std::array::from_fn(|_| vec![0; padded]),
            oldest: 0,
        }
    }

    /// Take the next plane of the stream: `nx · ny` voxels, x fastest. A
    /// plane of the wrong length is a caller's bug.
    pub fn push_plane(&mut self, plane: &[u8]) {
        assert_eq!(plane.len(), self.nx * self.ny, "plane length");
        let width = self.nx + 2 * BORDER;
        let slot = &mut self.planes[self.oldest];
        for (y, row) in plane.chunks_exact(self.nx).enumerate() {
            let start = (y + BORDER) * width + BORDER;
            slot[start..start + self.nx].copy_from_slice(row);
        }
        self.oldest = (self.oldest + 1) % PLANES;
    }

    /// Take a plane of zeros: the border beyond the first or last plane.
    pub fn push_zero_plane(&mut self) {
        self.planes[self.oldest].fill(0);
        self.oldest = (self.oldest + 1) % PLANES;
    }

    /// The window over the five buffered planes, centred on the middle one
    /// (the plane that arrived two pushes earlier).
    pub fn window(&self) -> WideWindow<'_> {
        WideWindow::new(
            std::array::from_fn(|k| &self.planes[(self.oldest + k) % PLANES][..]),
            [self.nx, self.ny],
        )
    }
}

/// Stream planes `planes.start − 2 ..= planes.end + 1` of `volume` (zero
/// planes outside the grid, cut-away voxels as zero) through a fresh wide
/// plane buffer, calling `each(z, window)` for every centre plane z in
/// `planes`, in order: one processing element's slab with its two border
/// planes each side. Precondition: `planes` lies within `0..nz`.
pub fn stream_slab_wide(
    volume: &Volume,
    planes: Range<usize>,
    cut: Option<&CutAway>,
    mut each: impl FnMut(usize, &WideWindow<'_>),
) {
    let [nx, ny, _] = volume.dims();
    if planes.is_empty() {
        return;
    }
    let mut buffer = WidePlaneBuffer::new(nx, ny);
    let cut = cut.filter(|c| c.is_active());
    let mut scratch = Vec::new();
    let mut push =
        |buffer: &mut WidePlaneBuffer, z: isize| match streamed_plane(volume, cut, z, &mut scratch)
        {
            Some(plane) => buffer.push_plane(plane),
            None => buffer.push_zero_plane(),
        };
    let first = planes.start as isize;
    for z in first - 2..first + 2 {
        push(&mut buffer, z);
    }
    for z in planes {
        push(&mut buffer, z as isize + 2);
        each(z, &buffer.window());
    }
}

/// The separable estimators plane by plane, for streams that need the
/// gradients of many voxels (the compositing pass's classification, the
/// gradient field), z first: for the window's centre plane, the sums
/// across its five planes (`Sz`, `Dz`: the smoothing and the derivative
/// of five voxels along z, over the zero-bordered plane), then across five
/// rows (`SySz`, `DySz`, `SyDz`), then along five voxels of the scanline:
/// G_x = Dx·SySz, G_y = Sx·DySz, G_z = Sx·SyDz. About 40 multiply-adds a
/// voxel instead of the 5×5×5 window's 350, and the same integers (the
/// sums are exact), which the tests hold equal to
/// [`WideWindow::separable`]. Everything is computed only where asked: a
/// scanline's three row sums when its gradients are, each bordered row's
/// z sums the first time a scanline needs it — so a plane with few voxels
/// of interest costs little — and in the CPU's vector lanes along x.
#[derive(Clone, Debug)]
pub struct FilteredPlanes {
    nx: usize,
    ny: usize,
    kernel: Kernel,
    /// The centre plane's z sums `Sz` and `Dz` of the last [`RING`]
    /// bordered rows a span needed, bordered row r in slot `r % RING` of
    /// `stride` (the `nx + 4` bordered columns in whole blocks of
    /// [`LANES`]), its blocks valid where their bits are set in `summed`
    /// (`block_words` words a slot, a bit a block); `ring` the row
    /// each slot holds. A scanline's span reads five consecutive rows, so
    /// scanlines in order keep the z sums a few kilobytes in cache, not a
    /// whole plane's.
    stride: usize,
    sz: Vec<i32>,
    dz: Vec<i32>,
    summed: Vec<u64>,
    block_words: usize,
    /// A scanline's blocks asked for, a bit each.
    wanted: Vec<u64>,
    ring: [usize; RING],
    /// One scanline's row sums `SySz`, `DySz`, `SyDz` over bordered columns.
    rows: [Vec<i32>; 3],
    /// [`FilteredPlanes::marked`]'s chunks of a scanline with a voxel asked for.
    chunks: Vec<u32>,
    /// With a table format, the one the gradients' indices are into.
    index: Option<IndexFormat>,
}

impl FilteredPlanes {
    pub fn new(nx: usize, ny: usize, kernel: Kernel) -> Self {
        let w = nx + 2 * BORDER;
        // The blocks of a bordered row: those of its nx + 4 columns, and
        // the two each chunk of LANES voxels from x = 16j reads, j and
        // j + 1 (one block past the columns' where nx % 16 is 1..=12).
        let stride = (nx.div_ceil(LANES) + 1) * LANES;
        debug_assert!(stride >= w);
        FilteredPlanes {
            nx,
            ny,
            kernel,
            // Each padded by two chunks: a span's last chunk reads past its row.
            stride,
            sz: vec![0; stride * RING + 2 * LANES],
            dz: vec![0; stride * RING + 2 * LANES],
            summed: vec![0; RING * (stride / LANES).div_ceil(64)],
            block_words: (stride / LANES).div_ceil(64),
            wanted: vec![0; (stride / LANES).div_ceil(64)],
            ring: [usize::MAX; RING],
            rows: std::array::from_fn(|_| vec![0; w + 2 * LANES]),
            chunks: Vec::with_capacity(nx.div_ceil(LANES)),
            index: None,
        }
    }

    /// Planes that also give each gradient's index in `format`'s table
    /// ([`IndexFormat::index_of`]), computed in the same vector lanes.
    pub fn with_index(mut self, format: IndexFormat) -> Self {
        self.index = Some(format);
        self
    }

    /// A new centre plane: forget the last one's sums.
    pub fn next_plane(&mut self) {
        self.ring = [usize::MAX; RING];
    }

    /// The gradients of voxels `xs` of scanline y of `window`'s centre
    /// plane, each as [`WideWindow::separable`] gives it, into `out` (one
    /// per voxel of `xs`), at the vector level `level` (at most what the
    /// CPU runs; the same integers at every level). Call
    /// [`FilteredPlanes::next_plane`] when the window moves.
    pub fn gradient_row(
        &mut self,
        level: CpuLevel,
        window: &WideWindow<'_>,
        y: usize,
        xs: Range<usize>,
        out: &mut [[i32; 3]],
    ) {
        debug_assert_eq!(window.dims(), [self.nx, self.ny], "window of another grid");
        crate::simd::vectorised(
            level,
            #[inline(always)]
            || self.sums::<true>(level, window, y, xs, Some(out), None),
        )
    }

    /// [`FilteredPlanes::gradient_row`] of each of a scanline's `spans`,
    /// in one dispatch: the gradients into `gradients[x]` when given, and
    /// with a table format ([`FilteredPlanes::with_index`]) the indices
    /// into `indices[x]` when given, x along the whole scanline. Asked for
    /// indices alone, the gradients never leave the registers. Each span is
    /// written a whole chunk of [`LANES`] at a time where the output has
    /// room (a scanline's scratch, [`LANES`] longer than it): the entries
    /// past a span's end up to its last chunk's are then scratch too (the
    /// gap to the next span, which overwrites them when it is reached).
    pub fn spans(
        &mut self,
        level: CpuLevel,
        window: &WideWindow<'_>,
        y: usize,
        spans: &[Range<usize>],
        mut gradients: Option<&mut [[i32; 3]]>,
        mut indices: Option<&mut [u16]>,
    ) {
        debug_assert_eq!(window.dims(), [self.nx, self.ny], "window of another grid");
        debug_assert!(
            indices.is_none() || self.index.is_some(),
            "planes without a table format"
        );
        crate::simd::vectorised(
            level,
            #[inline(always)]
            || {
                for xs in spans {
                    let i = indices.as_deref_mut().map(|i| &mut i[xs.start..]);
                    match gradients.as_deref_mut() {
                        Some(out) => {
                            let g = Some(&mut out[xs.start..]);
                            self.sums::<true>(level, window, y, xs.clone(), g, i)
                        }
                        None => self.sums::<false>(level, window, y, xs.clone(), None, i),
                    }
                }
            },
        )
    }

    /// [`FilteredPlanes::spans`] for every voxel marked in `masks` (a bit
    /// a voxel of scanline y, [`crate::simd::mask_words`] words): on
    /// AVX-512 ([`crate::simd::separable_chunks`]) a whole aligned chunk
    /// of [`LANES`] voxels at a time, each chunk with a marked voxel, the
    /// gradients into `gradients[x]` and indices into `indices[x]` for x
    /// over the chunk (both must hold the scanline's voxels rounded up to
    /// a whole chunk); elsewhere [`FilteredPlanes::spans`] of `spans`,
    /// which must cover the marked voxels. A chunk's unmarked voxels get
    /// their gradients too: what is asked of a marked one is the same.
    #[allow(clippy::too_many_arguments)]
    pub fn marked(
        &mut self,
        level: CpuLevel,
        window: &WideWindow<'_>,
        y: usize,
        masks: &[u64],
        spans: &[Range<usize>],
        mut gradients: Option<&mut [[i32; 3]]>,
        mut indices: Option<&mut [u16]>,
    ) {
        if !crate::simd::separable_chunks_run(level) {
            return self.spans(level, window, y, spans, gradients, indices);
        }
        debug_assert_eq!(window.dims(), [self.nx, self.ny], "window of another grid");
        let mut chunks = std::mem::take(&mut self.chunks);
        chunks.clear();
        let last = self.nx.div_ceil(LANES);
        for (w, &word) in masks.iter().enumerate() {
            let mut quads = crate::simd::chunk_bits(word);
            while quads != 0 {
                let j = 4 * w + quads.trailing_zeros() as usize;
                quads &= quads - 1;
                if j < last {
                    chunks.push(j as u32);
                }
            }
        }
        // Each chunk j's blocks j and j + 1.
        self.wanted.fill(0);
        for &j in &chunks {
            let j = j as usize;
            self.wanted[j / 64] |= 1 << (j % 64);
            self.wanted[(j + 1) / 64] |= 1 << ((j + 1) % 64);
        }
        crate::simd::vectorised(
            level,
            #[inline(always)]
            || self.sum_blocks(window, y),
        );
        let ws = self.stride;
        let at = |i: usize| (y + i) % RING * ws..((y + i) % RING + 1) * ws;
        let sz: [&[i32]; 5] = std::array::from_fn(|i| &self.sz[at(i)]);
        let dz: [&[i32]; 5] = std::array::from_fn(|i| &self.dz[at(i)]);
        let (d, s) = (self.kernel.derivative, self.kernel.smoothing);
        let weights = crate::simd::SeparableWeights {
            smoothing: [s[0], s[1], s[2]],
            derivative: [d[3], d[4]],
            shift: self.kernel.shift,
        };
        // The indices in the kernel's own registers.
        let format = self.index.filter(|_| indices.is_some());
        let nx = self.nx;
        let out = |j: usize, r: &[[i32; LANES]; 3], index: Option<&[u16; LANES]>| {
            let o = j * LANES;
            let n = (nx - o).min(LANES);
            if let Some(out) = gradients.as_deref_mut() {
                let g: [[i32; 3]; LANES] = std::array::from_fn(|l| [r[0][l], r[1][l], r[2][l]]);
                put(out, o, n, &g);
            }
            if let Some((format, out)) = format.as_ref().zip(indices.as_deref_mut()) {
                match index {
                    Some(index) => put(out, o, n, index),
                    None => put(out, o, n, &format.index_lanes(level, r)),
                }
            }
        };
        crate::simd::separable_chunks(level, sz, dz, &chunks, weights, format, out);
        self.chunks = chunks;
    }

    /// Across the planes: bordered rows y .. y + 4 (scanlines y − 2 ..=
    /// y + 2), the z sums of each of their blocks set in `self.wanted` not
    /// yet summed (a block of LANES bordered columns from 16b: the five
    /// planes' bytes there, past the plane's end zeros), into its ring slot.
    #[inline(always)]
    fn sum_blocks(&mut self, window: &WideWindow<'_>, y: usize) {
        let w = self.nx + 2 * BORDER;
        let (d, s) = (self.kernel.derivative, self.kernel.smoothing);
        let (words, ws) = (self.block_words, self.stride);
        for r in y..y + 5 {
            let slot = r % RING;
            let summed = &mut self.summed[slot * words..][..words];
            if std::mem::replace(&mut self.ring[slot], r) != r {
                summed.fill(0);
            }
            for (i, (summed, &wanted)) in summed.iter_mut().zip(&self.wanted).enumerate() {
                let mut todo = wanted & !*summed;
                *summed |= wanted;
                while todo != 0 {
                    let b = 64 * i + todo.trailing_zeros() as usize;
                    todo &= todo - 1;
                    let at = r * w + b * LANES;
                    let load = |k: usize| -> [i32; LANES] {
                        let plane = window.planes[k];
                        match plane.get(at..at + LANES) {
                            Some(bytes) => {
                                let bytes: &[u8; LANES] = bytes.try_into().expect("a block");
                                bytes.map(i32::from)
                            }
                            None => {
                                let mut v = [0i32; LANES];
                                for (v, &b) in v.iter_mut().zip(plane.get(at..).unwrap_or(&[])) {
                                    *v = b as i32;
                                }
                                v
                            }
                        }
                    };
                    let (v0, v1, v2, v3, v4) = (load(0), load(1), load(2), load(3), load(4));
                    let (mut zs, mut zd) = ([0i32; LANES], [0i32; LANES]);
                    for l in 0..LANES {
                        zs[l] = s[2] * v2[l] + s[1] * (v1[l] + v3[l]) + s[0] * (v0[l] + v4[l]);
                        zd[l] = d[3] * (v3[l] - v1[l]) + d[4] * (v4[l] - v0[l]);
                    }
                    *lanes_mut(&mut self.sz, slot * ws + b * LANES) = zs;
                    *lanes_mut(&mut self.dz, slot * ws + b * LANES) = zd;
                }
            }
        }
    }

    /// Ask for blocks `blocks` alone.
    #[inline(always)]
    fn want_blocks(&mut self, blocks: Range<usize>) {
        self.wanted.fill(0);
        for b in blocks {
            self.wanted[b / 64] |= 1 << (b % 64);
        }
    }

    /// The three passes for one scanline's span, written over fixed chunks
    /// of [`LANES`] with their inputs copied out, so that each target
    /// feature's build vectorises them over x: the span's gradients into
    /// `gradients` and their table indices into `indices`, each from the
    /// span's first voxel on (whole chunks where they have room).
    #[inline(always)]
    fn sums<const GRADIENTS: bool>(
        &mut self,
        level: CpuLevel,
        window: &WideWindow<'_>,
        y: usize,
        xs: Range<usize>,
        mut gradients: Option<&mut [[i32; 3]]>,
        mut indices: Option<&mut [u16]>,
    ) {
        let (d, s) = (self.kernel.derivative, self.kernel.smoothing);
        // Across the planes: the blocks of the span's bordered columns.
        let cols = xs.start..xs.end + 2 * BORDER;
        let ws = self.stride;
        self.want_blocks(cols.start / LANES..cols.end.div_ceil(LANES));
        self.sum_blocks(window, y);
        // Across the rows, over the span's bordered columns, and along the
        // scanline: both in whole chunks of LANES (a short span is then
        // still a vector at a time, not the compiler's scalar remainder).
        // The last chunk's lanes past the span compute from z sums beyond
        // it — stale or zero, bounded like any sums — and are not returned.
        let chunks = xs.len().div_ceil(LANES);
        // The row sums the span's taps read: its bordered columns' chunks.
        let row_chunks = (xs.len() + 2 * BORDER).div_ceil(LANES);
        let [sy_sz, dy_sz, sy_dz] = &mut self.rows;
        for o in (0..row_chunks * LANES).step_by(LANES) {
            // Copied out, so the compiler knows the stores below touch none of them.
            let [t0, t1, t2, t3, t4] =
                std::array::from_fn(|j| *lanes(&self.sz, (y + j) % RING * ws + cols.start + o));
            let [u0, u1, u2, u3, u4] =
                std::array::from_fn(|j| *lanes(&self.dz, (y + j) % RING * ws + cols.start + o));
            let a = lanes_mut(sy_sz, o);
            for l in 0..LANES {
                a[l] = s[2] * t2[l] + s[1] * (t1[l] + t3[l]) + s[0] * (t0[l] + t4[l]);
            }
            let b = lanes_mut(dy_sz, o);
            for l in 0..LANES {
                b[l] = d[3] * (t3[l] - t1[l]) + d[4] * (t4[l] - t0[l]);
            }
            let c = lanes_mut(sy_dz, o);
            for l in 0..LANES {
                c[l] = s[2] * u2[l] + s[1] * (u1[l] + u3[l]) + s[0] * (u0[l] + u4[l]);
            }
        }
        // Rounded to the output register (half away from zero, as
        // `Kernel::round`: the magnitude rounded, the sign kept).
        let (shift, half) = (self.kernel.shift, (1i32 << self.kernel.shift) >> 1);
        let round = |v: i32| {
            let m = (v.abs() + half) >> shift;
            if v < 0 {
                -m
            } else {
                m
            }
        };
        for o in (0..chunks * LANES).step_by(LANES) {
            let a: [&[i32; LANES]; 5] = std::array::from_fn(|k| lanes(sy_sz, o + k));
            let b: [&[i32; LANES]; 5] = std::array::from_fn(|k| lanes(dy_sz, o + k));
            let c: [&[i32; LANES]; 5] = std::array::from_fn(|k| lanes(sy_dz, o + k));
            let mut g = [[0i32; 3]; LANES];
            let mut r = [[0i32; LANES]; 3];
            for l in 0..LANES {
                let gx = d[3] * (a[3][l] - a[1][l]) + d[4] * (a[4][l] - a[0][l]);
                let gy = s[2] * b[2][l] + s[1] * (b[1][l] + b[3][l]) + s[0] * (b[0][l] + b[4][l]);
                let gz = s[2] * c[2][l] + s[1] * (c[1][l] + c[3][l]) + s[0] * (c[0][l] + c[4][l]);
                (r[0][l], r[1][l], r[2][l]) = (round(gx), round(gy), round(gz));
                if GRADIENTS {
                    g[l] = [r[0][l], r[1][l], r[2][l]];
                }
            }
            let n = (xs.len() - o).min(LANES);
            if let Some(out) = gradients.as_deref_mut().filter(|_| GRADIENTS) {
                put(out, o, n, &g);
            }
            // The table indices of the chunk's gradients, while in registers.
            if let Some((format, out)) = self.index.as_ref().zip(indices.as_deref_mut()) {
                put(out, o, n, &format.index_lanes(level, &r));
            }
        }
    }
}

/// A chunk's outputs from `o`: whole where `out` has room, else its first n.
#[inline(always)]
fn put<T: Copy>(out: &mut [T], o: usize, n: usize, chunk: &[T; LANES]) {
    match out.get_mut(o..o + LANES) {
        Some(whole) => whole.copy_from_slice(chunk),
        None => out[o..o + n].copy_from_slice(&chunk[..n]),
    }
}

/// The i32 lanes of one chunk of [`FilteredPlanes`]' sums from `at`.
#[inline(always)]
fn lanes(a: &[i32], at: usize) -> &[i32; LANES] {
    a[at..at + LANES].try_into().expect("a chunk")
}

#[inline(always)]
fn lanes_mut(a: &mut [i32], at: usize) -> &mut [i32; LANES] {
    (&mut a[at..at + LANES]).try_into().expect("a chunk")
}

/// [`stream_slab_wide`] with the separable sums: `each(z, window,
/// filtered)`, the window for the grey values and `filtered` for the
/// gradients of its centre plane's voxels ([`FilteredPlanes::gradient_row`]),
/// and with `index` their indices in that table format too.
pub fn stream_slab_filtered(
    volume: &Volume,
    planes: Range<usize>,
    cut: Option<&CutAway>,
    kernel: Kernel,
    index: Option<IndexFormat>,
    mut each: impl FnMut(usize, &WideWindow<'_>, &mut FilteredPlanes),
) {
    let [nx, ny, _] = volume.dims();
    let mut filtered = FilteredPlanes::new(nx, ny, kernel);
    if let Some(format) = index {
        filtered = filtered.with_index(format);
    }
    stream_slab_wide(volume, planes, cut, |z, window| {
        filtered.next_plane();
        each(z, window, &mut filtered);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_is_centred_two_pushes_late_with_a_zero_border_two_deep() {
        let v =
            Volume::from_fn([3, 2, 6], [1.0; 3], |x, y, z| (1 + x + 3 * y + 6 * z) as u8).unwrap();
        let mut seen = Vec::new();
        stream_slab_wide(&v, 1..5, None, |z, w| {
            for dz in -2isize..=2 {
                for y in -2isize..4 {
                    for x in -2isize..5 {
                        let want = v.get_signed(x as i64, y as i64, z as i64 + dz as i64);
                        assert_eq!(w.voxel([x, y, dz]), want.unwrap_or(0), "{x},{y},{z}+{dz}");
                    }
                }
            }
            assert_eq!(w.centre_row(1), &v.plane(z)[3..6]);
            seen.push(z);
        });
        assert_eq!(seen, vec![1, 2, 3, 4]);
    }

    #[test]
    fn every_vector_level_and_span_gives_the_windows_gradients() {
        use crate::GradientEstimator;
        // Widths around the lane counts (4, 8, 16 i32s) and their blocks;
        // spans of every start and length on the narrow ones.
        for (seed, dims) in [
            (1, [1, 1, 1]),
            (2, [7, 3, 4]),
            (3, [16, 5, 5]),
            (4, [33, 9, 3]),
            (5, [70, 4, 6]),
        ] {
            let v = crate::test_support::random_volume(dims, seed);
            for e in [GradientEstimator::Farid5, GradientEstimator::Binomial5] {
                let k = e.kernel();
                // With a table format, so each gradient's index is checked too.
                let format = crate::IndexFormat::new(
                    5,
                    e,
                    crate::shading_table::TableIndex::BlockFloatingPoint,
                )
                .unwrap();
                let mut filtered = FilteredPlanes::new(dims[0], dims[1], k).with_index(format);
                let mut out = vec![[0; 3]; dims[0]];
                stream_slab_wide(&v, 0..dims[2], None, |z, w| {
                    for level in CpuLevel::available() {
                        filtered.next_plane();
                        for y in (0..dims[1]).rev() {
                            let spans: Vec<Range<usize>> = if dims[0] <= 16 {
                                (0..dims[0])
                                    .flat_map(|a| (a + 1..=dims[0]).map(move |b| a..b))
                                    .collect()
                            } else {
                                // Short spans first, so each row's z sums are
                                // computed a block at a time, out of order.
                                let n = dims[0];
                                vec![n / 2..n / 2 + 3, n - 1..n, 3..10, 0..n, 3..n - 5]
                            };
                            for xs in spans {
                                // The indices alone first (the z sums then
                                // computed by it), then with the gradients.
                                let one = std::slice::from_ref(&xs);
                                let mut alone = vec![0u16; dims[0]];
                                filtered.spans(level, w, y, one, None, Some(&mut alone));
                                let mut indices = vec![0u16; dims[0]];
                                let (g, i) = (Some(&mut out[..]), Some(&mut indices[..]));
                                filtered.spans(level, w, y, one, g, i);
                                assert_eq!(alone, indices, "{level:?} {e} {dims:?} {xs:?}");
                                for x in xs.clone() {
                                    let want = w.separable(w.padded_index(x, y), &k);
                                    assert_eq!(
                                        out[x], want,
                                        "{level:?} {e} {dims:?} ({x}, {y}, {z}) of {xs:?}"
                                    );
                                    assert_eq!(indices[x] as usize, format.index_of(want));
                                }
                            }
                        }
                    }
                });
            }
        }
    }

    #[test]
    fn every_level_gives_the_marked_voxels_the_windows_gradients() {
        use crate::shading_table::TableIndex;
        use crate::GradientEstimator;
        // Widths on both sides of the chunks of 16 (nx % 16 of 1..=12 reads
        // a block past the bordered columns), marks sparse, dense and whole.
        let mut rng = crate::test_support::SplitMix64(11);
        for (seed, dims) in [
            (1, [1, 1, 1]),
            (2, [12, 3, 4]),
            (3, [16, 5, 5]),
            (4, [29, 4, 3]),
            (5, [45, 6, 4]),
            (6, [64, 3, 3]),
            (7, [70, 4, 6]),
        ] {
            let v = crate::test_support::random_volume(dims, seed);
            for (e, table) in [
                (GradientEstimator::Farid5, TableIndex::CubeMap),
                (GradientEstimator::Binomial5, TableIndex::BlockFloatingPoint),
            ] {
                let k = e.kernel();
                let format = crate::IndexFormat::new(5, e, table).unwrap();
                let mut filtered = FilteredPlanes::new(dims[0], dims[1], k).with_index(format);
                let room = dims[0].next_multiple_of(LANES);
                stream_slab_wide(&v, 0..dims[2], None, |z, w| {
                    for level in CpuLevel::available() {
                        filtered.next_plane();
                        for y in 0..dims[1] {
                            for density in [0u64, 1, 4, 8] {
                                let mut masks = vec![0u64; crate::simd::mask_words(dims[0])];
                                for x in 0..dims[0] {
                                    let marked = density == 8 || rng.next_u64() % 8 < density;
                                    masks[x / 64] |= (marked as u64) << (x % 64);
                                }
                                // The runs of marks, as the clusters cover them.
                                let mut spans: Vec<Range<usize>> = Vec::new();
                                for x in (0..dims[0]).filter(|x| masks[x / 64] >> (x % 64) & 1 == 1)
                                {
                                    match spans.last_mut() {
                                        Some(r) if r.end == x => r.end = x + 1,
                                        _ => spans.push(x..x + 1),
                                    }
                                }
                                let mut alone = vec![0u16; room];
                                filtered.marked(
                                    level,
                                    w,
                                    y,
                                    &masks,
                                    &spans,
                                    None,
                                    Some(&mut alone),
                                );
                                let (mut g, mut i) = (vec![[0; 3]; room], vec![0u16; room]);
                                let both = (Some(&mut g[..]), Some(&mut i[..]));
                                filtered.marked(level, w, y, &masks, &spans, both.0, both.1);
                                for x in spans.iter().flat_map(|r| r.clone()) {
                                    let want = w.separable(w.padded_index(x, y), &k);
                                    let at = format!("{level:?} {e} {dims:?} ({x}, {y}, {z})");
                                    assert_eq!(g[x], want, "{at}");
                                    assert_eq!(i[x] as usize, format.index_of(want), "{at}");
                                    assert_eq!(alone[x], i[x], "{at} indices alone");
                                }
                            }
                        }
                    }
                });
            }
        }
    }

    #[test]
    fn the_filtered_planes_give_the_windows_gradients_bit_for_bit() {
        use crate::cut_away::{Cut, CutShows};
        use crate::GradientEstimator;
        let cut = CutAway::new(
            &[Cut::parse("halfspace:1,-1,1,6").unwrap()],
            CutShows::Surface,
        )
        .unwrap();
        for (seed, dims) in [
            (1, [9, 7, 8]),
            (2, [1, 1, 1]),
            (3, [3, 12, 2]),
            (4, [17, 2, 5]),
        ] {
            let v = crate::test_support::random_volume(dims, seed);
            for e in [
                GradientEstimator::Binomial5,
                GradientEstimator::Farid5,
                GradientEstimator::Gaussian5 {
                    sigma_hundredths: 200,
                },
            ] {
                let k = e.kernel();
                for cut in [None, Some(&cut)] {
                    let mut windows = Vec::new();
                    stream_slab_wide(&v, 0..dims[2], cut, |z, w| {
                        for y in 0..dims[1] {
                            for x in 0..dims[0] {
                                windows.push((z, w.separable(w.padded_index(x, y), &k)));
                            }
                        }
                    });
                    let mut filtered = Vec::new();
                    for start in [0, dims[2] / 2] {
                        stream_slab_filtered(&v, start..dims[2], cut, k, None, |z, w, f| {
                            assert_eq!(
                                w.centre_row(0),
                                &v.plane(z)[..dims[0]]
                                    .iter()
                                    .enumerate()
                                    .map(|(x, &g)| if cut.is_some_and(|c| c.removes(x, 0, z)) {
                                        0
                                    } else {
                                        g
                                    })
                                    .collect::<Vec<_>>()[..]
                            );
                            let mut row = vec![[0; 3]; dims[0]];
                            for y in 0..dims[1] {
                                f.gradient_row(CpuLevel::current(), w, y, 0..dims[0], &mut row);
                                filtered.extend(row.iter().map(|&g| (z, g)));
                            }
                        });
                    }
                    let n = windows.len();
                    assert_eq!(&filtered[..n], &windows[..], "{e} {dims:?}");
                    assert_eq!(
                        &filtered[n..],
                        &windows[n - filtered[n..].len()..],
                        "{e} {dims:?} second slab"
                    );
                }
            }
        }
    }
}
