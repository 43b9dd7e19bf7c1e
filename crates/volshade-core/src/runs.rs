//! A frame's classified voxels as rows of run-length storage: each
//! classified z plane's scanlines compacted to the voxels with any opacity
//! and their occupancy bits, regrouped (per slab, on the processing element
//! that classified it) into the rows of the view's principal axis, so the
//! compositing pass reads each plane's rows front to back.

use crate::buffer_pool::BufferPool;
use crate::processing_elements::{self, slab_ranges};
use crate::shear_warp::ShearWarp;

/// A frame's classification, compacted as the stream produces it: each
/// classified z plane's scanlines, only their voxels with any opacity
/// (opacity before the view, in 4096ths, a 1 mm layer's, gradient factor
/// in; the shade's index into the frame's [`FrameShades`]; the grey
/// value), with their occupancy bits — or, in [`RowOrder::Planes`], each
/// slab's rows regrouped into the plane order of x or y. Each processing
/// element's slab is one part, in plane order. The scanlines are the
/// slice rows of principal axis z already, so a frame along z takes them
/// as they are; along x or y the slabs' regrouped rows are read in place
/// (static mode's rows of y are copied from scanlines, [`Runs::of`]).
/// Nothing dense is allocated: a frame touches memory in proportion to its
/// translucent voxels, not to the volume.
pub(crate) struct Classified {
    /// The volume's or slab's dims (all z planes of the grid).
    pub(crate) dims: [usize; 3],
    /// The z planes held (all of them, or a processing element's slab):
    /// the runs have rows for these, empty where a plane was not classified.
    pub(crate) held: std::ops::Range<usize>,
    /// Runs along z, a segment per slab of classified planes.
    pub(crate) parts: Vec<Segment>,
    /// How each plane's voxels lie in the parts.
    pub(crate) order: RowOrder,
}

/// The order of each slab's voxels in its part: by scanline (rows of z),
/// or regrouped as the slab finishes into the plane order of principal
/// axis x (0: its columns, in order of y, a voxel's `a` its y) or y (1:
/// its scanlines), each slab's rows plane by plane along that axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum RowOrder {
    Scanlines,
    Planes(usize),
}

impl RowOrder {
    /// The order a frame along `principal` classifies in: its own rows.
    pub(crate) fn of(principal: usize) -> RowOrder {
        match principal {
            2 => RowOrder::Scanlines,
            axis => RowOrder::Planes(axis),
        }
    }
}

impl Classified {
    /// Plane z's scanline starts and the voxels they index; none where z
    /// was not classified (in [`RowOrder::Scanlines`]; for tests).
    #[cfg(test)]
    pub(crate) fn plane(&self, z: usize) -> Option<ClassifiedPlane<'_>> {
        assert_eq!(
            self.order,
            RowOrder::Scanlines,
            "scanlines of regrouped slabs"
        );
        let ny = self.dims[1];
        let words = self.dims[0].div_ceil(64);
        let part = self.parts.iter().find(|p| p.planes.contains(&z))?;
        let r0 = (z - part.planes.start) * ny;
        Some((
            &part.starts[r0..r0 + ny + 1],
            &part.voxels[..],
            &part.bits[r0 * words..(r0 + ny) * words],
        ))
    }

    /// The runs of `principal`, nothing copied: along z the scanlines' own
    /// segments, along x or y the slabs as they regrouped themselves
    /// ([`RowOrder::Planes`]); along y from scanlines, the rows copied
    /// into plane order ([`Runs::of`]).
    pub(crate) fn into_runs(self, principal: usize, threads: usize) -> Runs {
        match self.order {
            RowOrder::Scanlines if principal == 2 => {
                Runs::assemble(2, self.dims, self.held, self.parts, Layout::Planes)
            }
            RowOrder::Scanlines => Runs::of(&self, principal, threads),
            RowOrder::Planes(axis) => {
                assert_eq!(
                    axis, principal,
                    "runs along {principal} from another axis's"
                );
                Runs::assemble(axis, self.dims, self.held, self.parts, Layout::Slabs)
            }
        }
    }
}

/// A classified z plane: its scanlines' starts, the voxels they index and
/// the scanlines' occupancy words.
#[cfg(test)]
pub(crate) type ClassifiedPlane<'a> = (&'a [usize], &'a [RunVoxel], &'a [u64]);

/// The voxels of scanline y of a plane from [`Classified::plane`].
#[cfg(test)]
pub(crate) fn scanline<'a>(plane: Option<ClassifiedPlane<'a>>, y: usize) -> &'a [RunVoxel] {
    match plane {
        Some((starts, voxels, _)) => &voxels[starts[y]..starts[y + 1]],
        None => &[],
    }
}

/// A classified voxel with any opacity in its row's run: where it lies
/// along the row, its base opacity, shade index and grey value (for the
/// colour) — eight bytes, read in row order by the compositing pass.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[repr(C)]
pub(crate) struct RunVoxel {
    pub a: u16,
    pub base: u16,
    pub normal: u16,
    pub grey: u8,
}

impl RunVoxel {
    /// The voxel [`crate::simd::pack_voxel`] packed.
    #[inline(always)]
    pub(crate) fn unpack(p: u64) -> RunVoxel {
        RunVoxel {
            a: p as u16,
            base: (p >> 16) as u16,
            normal: (p >> 32) as u16,
            grey: (p >> 48) as u8,
        }
    }
}

/// A classification's voxels with any opacity, compacted into the slice
/// rows of one principal axis, in the order the compositing pass visits
/// them — plane by plane along the axis, row by row — as VolPack keeps a
/// run-length copy of its classified volume per axis: each slice row is
/// resampled from its run read in order, and the frame's reads stream
/// through memory instead of striding across the dense classification.
/// Beside each row, a bit per voxel along it (the row's occupancy), so the
/// pass skips transparent pixels 64 at a time. The rows are held in
/// segments, one per processing element that built them (a range of
/// planes each), so no element waits for another's memory.
#[derive(Clone, Debug)]
pub(crate) struct Runs {
    pub(crate) principal: usize,
    /// How the segments divide the rows.
    pub(crate) layout: Layout,
    /// The held z planes (a processing element's slab, or all).
    pub(crate) held: std::ops::Range<usize>,
    /// Rows per plane along the principal axis: dims[b] for z, else the
    /// held planes (b is z).
    pub(crate) per_plane: usize,
    /// 64-bit words of occupancy a row.
    pub(crate) words: usize,
    pub(crate) segments: Vec<Segment>,
    /// In [`Layout::Planes`], per plane along the principal axis, its
    /// segment; in [`Layout::Slabs`], per held z plane (`NO_SEGMENT`: none).
    pub(crate) segment_of: Vec<usize>,
    /// Per plane along the principal axis (one entry a plane), the box of
    /// its voxels: first and last slice rows (b) and first and last voxels along a; none if
    /// it has none.
    pub(crate) occupied: Vec<Option<PlaneBox>>,
}

pub(crate) const NO_SEGMENT: usize = usize::MAX;

/// How a [`Runs`]' segments divide its rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Layout {
    /// Each segment a range of planes along the principal axis, with all
    /// their rows, plane by plane (along z: each slab's scanlines; along y
    /// from scanlines: [`Runs::of`]'s).
    Planes,
    /// Each segment a slab of z planes, with every plane along x or y but
    /// only the slab's rows of each (b its z planes), plane by plane:
    /// plane k's row b is the segment's row k·(slab planes) + b − slab start.
    Slabs,
}

/// One plane's slice rows, as [`Runs::plane`] finds them once for all the
/// rows a frame takes from it.
#[derive(Clone, Copy)]
pub(crate) struct PlaneRows<'a> {
    /// The slice row the first row is (the first held z plane along x or y).
    pub(crate) first_b: usize,
    /// Rows of the plane.
    pub(crate) rows: usize,
    /// `words` words of occupancy a row.
    pub(crate) words: usize,
    pub(crate) rows_of: RowsOf<'a>,
}

/// Where a plane's rows lie: in [`Runs`]' plane order, or where the
/// classification left them (the source [`Runs::of`] copies).
#[derive(Clone, Copy)]
pub(crate) enum RowsOf<'a> {
    /// Row r is `voxels[starts[r]..starts[r + 1]]`, its bits `bits[r·words..]`.
    Packed {
        starts: &'a [usize],
        voxels: &'a [RunVoxel],
        bits: &'a [u64],
    },
    /// Row r is row `k·(slab planes) + first_b + r − slab start` of its
    /// slab `segment_of[r]` ([`Layout::Slabs`]).
    Slabs {
        segments: &'a [Segment],
        segment_of: &'a [usize],
        k: usize,
    },
    /// Row r is row `(first_b + r − part start)·stride + k` of its z
    /// plane's part `segment_of[r]`.
    InPlace {
        segments: &'a [Segment],
        segment_of: &'a [usize],
        stride: usize,
        k: usize,
    },
}

impl<'a> PlaneRows<'a> {
    #[inline(always)]
    pub(crate) fn index(&self, b: usize) -> Option<usize> {
        let r = b.wrapping_sub(self.first_b);
        (r < self.rows).then_some(r)
    }

    /// Row r's voxels and occupancy words (r below `rows`).
    #[inline(always)]
    pub(crate) fn nth(&self, r: usize) -> (&'a [RunVoxel], &'a [u64]) {
        let w = self.words;
        match self.rows_of {
            RowsOf::Packed {
                starts,
                voxels,
                bits,
            } => (&voxels[starts[r]..starts[r + 1]], &bits[r * w..(r + 1) * w]),
            RowsOf::Slabs {
                segments,
                segment_of,
                k,
            } => match segments.get(segment_of[r]) {
                Some(s) => {
                    let i = k * s.planes.len() + self.first_b + r - s.planes.start;
                    (
                        &s.voxels[s.starts[i]..s.starts[i + 1]],
                        &s.bits[i * w..(i + 1) * w],
                    )
                }
                None => (&[], &[]),
            },
            RowsOf::InPlace {
                segments,
                segment_of,
                stride,
                k,
            } => match segments.get(segment_of[r]) {
                Some(s) => {
                    let i = (self.first_b + r - s.planes.start) * stride + k;
                    (
                        &s.voxels[s.starts[i]..s.starts[i + 1]],
                        &s.bits[i * w..(i + 1) * w],
                    )
                }
                None => (&[], &[]),
            },
        }
    }

    /// Slice row b's voxels and occupancy words (none if not held).
    #[inline(always)]
    pub(crate) fn slice_row(&self, b: usize) -> (&'a [RunVoxel], &'a [u64]) {
        match self.index(b) {
            Some(r) => self.nth(r),
            None => (&[], &[]),
        }
    }
}

/// 64 occupancy bits of a row's `words` from voxel `start` on (bit j:
/// voxel start + j), zero beyond the row's ends.
#[inline(always)]
pub(crate) fn bits_from(words: &[u64], start: isize) -> u64 {
    let word = |w: isize| -> u64 {
        if w < 0 || w as usize >= words.len() {
            0
        } else {
            words[w as usize]
        }
    };
    let (w, o) = (start.div_euclid(64), start.rem_euclid(64) as u32);
    if o == 0 {
        word(w)
    } else {
        (word(w) >> o) | (word(w + 1) << (64 - o))
    }
}

/// The runs one processing element built: of a range of planes along a
/// principal axis ([`Layout::Planes`]), or of a slab of z planes
/// ([`Layout::Slabs`]). Its buffers go back to the pools when it is
/// dropped, for the next frame's segments ([`crate::buffer_pool`]).
#[derive(Clone, Debug, Default)]
pub(crate) struct Segment {
    /// The planes along the principal axis, or the slab's z planes.
    pub(crate) planes: std::ops::Range<usize>,
    /// Row r (of plane `planes.start + r / per_plane`, its (r % per_plane)-th
    /// slice row; in a slab, of plane r / planes.len(), its slice row
    /// planes.start + r % planes.len()) is `voxels[starts[r]..starts[r + 1]]`.
    pub(crate) starts: Vec<usize>,
    pub(crate) voxels: Vec<RunVoxel>,
    /// `words` words of occupancy a row.
    pub(crate) bits: Vec<u64>,
    /// Each of its planes' box of voxels ([`Segment::plane_boxes`]).
    pub(crate) boxes: Vec<Option<PlaneBox>>,
}

impl Segment {
    /// The box of each plane of the segment's rows, `rows` rows a plane,
    /// its first row slice row `first_b`: computed by the processing
    /// element that built the segment, so no element waits on a serial pass.
    pub(crate) fn plane_boxes(&self, rows: usize, first_b: usize) -> Vec<Option<PlaneBox>> {
        let planes = (self.starts.len() - 1).checked_div(rows).unwrap_or(0);
        (0..planes)
            .map(|p| {
                let mut planebox: Option<PlaneBox> = None;
                for r in 0..rows {
                    let run =
                        &self.voxels[self.starts[p * rows + r]..self.starts[p * rows + r + 1]];
                    let (Some(first), Some(last)) = (run.first(), run.last()) else {
                        continue;
                    };
                    let (b, lo, hi) = (first_b + r, first.a as usize, last.a as usize);
                    planebox = Some(match planebox {
                        None => PlaneBox {
                            rows: (b, b),
                            along: (lo, hi),
                        },
                        Some(pb) => PlaneBox {
                            rows: (pb.rows.0, b),
                            along: (pb.along.0.min(lo), pb.along.1.max(hi)),
                        },
                    });
                }
                planebox
            })
            .collect()
    }
}

pub(crate) static RUN_VOXELS: BufferPool<RunVoxel> = BufferPool::new();
pub(crate) static OCCUPANCY: BufferPool<u64> = BufferPool::new();
pub(crate) static ROW_STARTS: BufferPool<usize> = BufferPool::new();

/// `n` zero words of occupancy, in a kept buffer.
pub(crate) fn occupancy_words(n: usize) -> Vec<u64> {
    let mut bits = OCCUPANCY.take(n);
    bits.resize(n, 0);
    bits
}

impl Drop for Segment {
    fn drop(&mut self) {
        RUN_VOXELS.give(std::mem::take(&mut self.voxels));
        OCCUPANCY.give(std::mem::take(&mut self.bits));
        ROW_STARTS.give(std::mem::take(&mut self.starts));
    }
}

/// One processing element's slab of a classification: its scanlines' runs
/// (a segment of runs along z) and, per plane, how many of its voxels lie
/// in each column x — the lengths of the rows along x, counted as the
/// voxels are appended, so regrouping the slab into columns needs no
/// counting pass.
pub(crate) struct SlabClassification {
    pub(crate) runs: Segment,
    /// Plane z's column x: `columns[(z − planes.start)·nx + x]`.
    pub(crate) columns: Vec<u32>,
    /// Scanlines a plane (ny).
    pub(crate) ny: usize,
    /// In [`RowOrder::Planes`], the axis whose plane order the slab's rows
    /// take when it finishes.
    pub(crate) regroup: Option<usize>,
}

impl SlabClassification {
    /// Close the scanline just classified: the next one's voxels start here.
    pub(crate) fn end_scanline(&mut self) {
        self.runs.starts.push(self.runs.voxels.len());
    }

    /// The slab classified (of a grid of `dims`): in [`RowOrder::Planes`]
    /// its rows regrouped into that axis's plane order, by the processing
    /// element that classified them while they are in its cache; and each
    /// plane's box.
    pub(crate) fn finish(&mut self, [nx, ny, _]: [usize; 3]) {
        let slab = self.runs.planes.len();
        match self.regroup {
            None => self.runs.boxes = self.runs.plane_boxes(ny, 0),
            Some(axis) => {
                if axis == 0 {
                    self.regroup_columns(nx, ny, slab);
                } else {
                    self.regroup_rows_of_y(nx, ny, slab);
                }
                self.runs.boxes = self.runs.plane_boxes(slab, self.runs.planes.start);
            }
        }
    }

    /// Rows along x: row x·slab + z − slab start is column x of plane z,
    /// in order of y. Each plane is sorted by column in cache (a counting
    /// sort, the counts the classification kept, each column's occupancy
    /// words set as it goes), then each column copied whole to its row.
    /// Scattered straight to the rows, each voxel would land in another
    /// column's pages: on the 256³ phantom (38 MB of voxels) that made the
    /// 1-thread frame 1.8× slower.
    pub(crate) fn regroup_columns(&mut self, nx: usize, ny: usize, slab: usize) {
        let words = ny.div_ceil(64);
        let rows = nx * slab;
        let mut starts = ROW_STARTS.take(rows + 1);
        let mut at = 0;
        for x in 0..nx {
            for z in 0..slab {
                starts.push(at);
                at += self.columns[z * nx + x] as usize;
            }
        }
        starts.push(at);
        debug_assert_eq!(
            at,
            self.runs.voxels.len(),
            "the columns' counts are the slab's voxels"
        );
        // Every entry is copied to once below: what the buffer held is overwritten.
        let mut voxels = RUN_VOXELS.take_filled(at, RunVoxel::default());
        let mut bits = occupancy_words(rows * words);
        let source = &self.runs;
        let (mut sorted, mut column_bits) = (Vec::new(), vec![0u64; nx * words]);
        let mut cursor = vec![0usize; nx];
        for z in 0..slab {
            let counts = &self.columns[z * nx..(z + 1) * nx];
            let plane = source.starts[z * ny]..source.starts[(z + 1) * ny];
            // Grown to the largest plane, never cleared: the sort writes
            // every entry it copies out.
            if sorted.len() < plane.len() {
                sorted.resize(plane.len(), RunVoxel::default());
            }
            let mut local = 0;
            for (x, &n) in counts.iter().enumerate() {
                cursor[x] = local;
                local += n as usize;
            }
            column_bits.fill(0);
            for y in 0..ny {
                let r = z * ny + y;
                let (word, bit) = (y / 64, 1u64 << (y % 64));
                for v in &source.voxels[source.starts[r]..source.starts[r + 1]] {
                    let x = v.a as usize;
                    sorted[cursor[x]] = RunVoxel { a: y as u16, ..*v };
                    cursor[x] += 1;
                    column_bits[x * words + word] |= bit;
                }
            }
            let mut local = 0;
            for (x, &n) in counts.iter().enumerate() {
                let (n, i) = (n as usize, x * slab + z);
                voxels[starts[i]..starts[i] + n].copy_from_slice(&sorted[local..local + n]);
                bits[i * words..(i + 1) * words]
                    .copy_from_slice(&column_bits[x * words..(x + 1) * words]);
                local += n;
            }
        }
        self.replace_rows(starts, voxels, bits);
    }

    /// Rows along y: row y·slab + z − slab start is scanline y of plane z,
    /// copied whole with its occupancy words.
    pub(crate) fn regroup_rows_of_y(&mut self, nx: usize, ny: usize, slab: usize) {
        let words = nx.div_ceil(64);
        let rows = ny * slab;
        let source = &self.runs;
        let mut starts = ROW_STARTS.take(rows + 1);
        let mut at = 0;
        starts.push(at);
        for y in 0..ny {
            for z in 0..slab {
                let r = z * ny + y;
                at += source.starts[r + 1] - source.starts[r];
                starts.push(at);
            }
        }
        let mut voxels = RUN_VOXELS.take(at);
        let mut bits = OCCUPANCY.take(rows * words);
        for y in 0..ny {
            for z in 0..slab {
                let r = z * ny + y;
                voxels.extend_from_slice(&source.voxels[source.starts[r]..source.starts[r + 1]]);
                bits.extend_from_slice(&source.bits[r * words..(r + 1) * words]);
            }
        }
        self.replace_rows(starts, voxels, bits);
    }

    /// The slab's rows now `starts`, `voxels` and `bits`; the old ones
    /// back to their pools.
    pub(crate) fn replace_rows(
        &mut self,
        starts: Vec<usize>,
        voxels: Vec<RunVoxel>,
        bits: Vec<u64>,
    ) {
        ROW_STARTS.give(std::mem::replace(&mut self.runs.starts, starts));
        RUN_VOXELS.give(std::mem::replace(&mut self.runs.voxels, voxels));
        OCCUPANCY.give(std::mem::replace(&mut self.runs.bits, bits));
    }
}

/// The box of one plane's voxels with any opacity (inclusive bounds).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct PlaneBox {
    pub(crate) rows: (usize, usize),
    pub(crate) along: (usize, usize),
}

/// The in-plane axes (a, b) of a principal axis.
pub(crate) fn in_plane(principal: usize) -> (usize, usize) {
    match principal {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

impl Runs {
    /// Regroup `classified`'s scanlines into the slice rows of principal
    /// axis y, in plane order, on the processing elements (each a range of
    /// planes along it): row z of plane k is scanline k of z plane z,
    /// copied in turn. Each row is whole where the classification left it,
    /// so the copies append. (Static mode, whose one classification in
    /// scanlines serves y and z; a frame's own axis regroups its slabs as
    /// they finish, [`RowOrder::Planes`].)
    pub(crate) fn of(classified: &Classified, principal: usize, threads: usize) -> Runs {
        assert_eq!(principal, 1, "only the rows of y are copied from scanlines");
        assert_eq!(
            classified.order,
            RowOrder::Scanlines,
            "runs along y from regrouped slabs"
        );
        let dims = classified.dims;
        let held = classified.held.clone();
        let per_plane = held.len();
        let words = dims[in_plane(principal).0].div_ceil(64);
        let segment_of: Vec<usize> = held
            .clone()
            .map(|z| {
                let parts = &classified.parts;
                parts
                    .iter()
                    .position(|s| s.planes.contains(&z))
                    .unwrap_or(NO_SEGMENT)
            })
            .collect();
        let source = |k: usize| PlaneRows {
            first_b: held.start,
            rows: per_plane,
            words,
            rows_of: RowsOf::InPlace {
                segments: &classified.parts,
                segment_of: &segment_of,
                stride: dims[principal],
                k,
            },
        };
        let jobs = slab_ranges(dims[principal], threads);
        let segments = processing_elements::map(threads, &jobs, |ks| {
            let rows = ks.len() * per_plane;
            let planes: Vec<PlaneRows<'_>> = ks.clone().map(source).collect();
            // Plane by plane, row by row (no division a row).
            let mut starts = ROW_STARTS.take(rows + 1);
            let mut at = 0;
            starts.push(at);
            for p in &planes {
                for r in 0..per_plane {
                    at += p.nth(r).0.len();
                    starts.push(at);
                }
            }
            let mut voxels = RUN_VOXELS.take(at);
            let mut bits = OCCUPANCY.take(rows * words);
            for p in &planes {
                for r in 0..per_plane {
                    let (run, occupancy) = p.nth(r);
                    voxels.extend_from_slice(run);
                    match occupancy.len() {
                        0 => bits.resize(bits.len() + words, 0),
                        _ => bits.extend_from_slice(occupancy),
                    }
                }
            }
            let mut segment = Segment {
                planes: ks,
                starts,
                voxels,
                bits,
                boxes: Vec::new(),
            };
            segment.boxes = segment.plane_boxes(per_plane, held.start);
            segment
        });
        Runs::assemble(principal, dims, held, segments, Layout::Planes)
    }

    /// The runs of `principal` from its segments (of the grid of `dims`,
    /// holding z planes `held`, laid out as `layout`): each plane's
    /// segment, and its box from the segments' own.
    pub(crate) fn assemble(
        principal: usize,
        dims: [usize; 3],
        held: std::ops::Range<usize>,
        segments: Vec<Segment>,
        layout: Layout,
    ) -> Runs {
        let (a_axis, b_axis) = in_plane(principal);
        let per_plane = if principal == 2 {
            dims[b_axis]
        } else {
            held.len()
        };
        let planes = dims[principal];
        let (mut segment_of, mut occupied) = match layout {
            Layout::Planes => (vec![NO_SEGMENT; planes], vec![None; planes]),
            Layout::Slabs => (vec![NO_SEGMENT; held.len()], vec![None; planes]),
        };
        for (i, s) in segments.iter().enumerate() {
            match layout {
                Layout::Planes => {
                    segment_of[s.planes.clone()].fill(i);
                    occupied[s.planes.clone()].copy_from_slice(&s.boxes);
                }
                Layout::Slabs => {
                    segment_of[s.planes.start - held.start..s.planes.end - held.start].fill(i);
                    for (planebox, own) in occupied.iter_mut().zip(&s.boxes) {
                        *planebox = match (*planebox, *own) {
                            (Some(pb), Some(o)) => Some(PlaneBox {
                                rows: (pb.rows.0.min(o.rows.0), pb.rows.1.max(o.rows.1)),
                                along: (pb.along.0.min(o.along.0), pb.along.1.max(o.along.1)),
                            }),
                            (pb, o) => pb.or(o),
                        };
                    }
                }
            }
        }
        Runs {
            principal,
            layout,
            held,
            per_plane,
            words: dims[a_axis].div_ceil(64),
            segments,
            segment_of,
            occupied,
        }
    }

    /// `each(b, voxels)` for each slice row b of plane k (b below the
    /// plane's rows), straight from the segments' row starts.
    pub(crate) fn for_each_row_length(&self, k: usize, mut each: impl FnMut(usize, usize)) {
        let starts_of = |s: &Segment,
                         r0: usize,
                         n: usize,
                         first_b: usize,
                         each: &mut dyn FnMut(usize, usize)| {
            for (i, pair) in s.starts[r0..=r0 + n].windows(2).enumerate() {
                each(first_b + i, pair[1] - pair[0]);
            }
        };
        match self.layout {
            Layout::Slabs if k < self.occupied.len() => {
                for s in &self.segments {
                    let n = s.planes.len();
                    starts_of(s, k * n, n, s.planes.start, &mut each);
                }
            }
            Layout::Slabs => {}
            Layout::Planes => {
                let first_b = if self.principal == 2 {
                    0
                } else {
                    self.held.start
                };
                if let Some(s) = self.segment_of.get(k).and_then(|&i| self.segments.get(i)) {
                    let r0 = (k - s.planes.start) * self.per_plane;
                    starts_of(s, r0, self.per_plane, first_b, &mut each);
                }
            }
        }
    }

    /// Plane k's first and last slice rows with any voxel.
    #[inline(always)]
    pub(crate) fn occupied_rows(&self, k: usize) -> Option<(usize, usize)> {
        Some(self.occupied.get(k).copied().flatten()?.rows)
    }

    /// The intermediate pixels a frame's samples can reach, (u, v) from
    /// (inclusive) to (exclusive): each plane's box shifted by its offset,
    /// one pixel more each way for the bilinear taps. Outside it every
    /// accumulator stays zero.
    pub(crate) fn reach(&self, sw: &ShearWarp) -> ([usize; 2], [usize; 2]) {
        let (mut low, mut high) = ([usize::MAX; 2], [0usize; 2]);
        for (k, planebox) in self.occupied.iter().enumerate() {
            let Some(pb) = planebox else { continue };
            let [(ia, _), (ib, _)] = sw.plane_offset(k);
            // Voxel a lands on pixels a + ia and a + ia + 1; slice row b
            // feeds intermediate rows b + ib and b + ib + 1.
            let (ia, ib) = (ia.max(0) as usize, ib.max(0) as usize);
            low = [low[0].min(pb.along.0 + ia), low[1].min(pb.rows.0 + ib)];
            high = [
                high[0].max(pb.along.1 + ia + 2),
                high[1].max(pb.rows.1 + ib + 2),
            ];
        }
        let high = [high[0].min(sw.size[0]), high[1].min(sw.size[1])];
        (low, high)
    }

    /// Plane k's rows (none if plane k has no segment).
    #[inline(always)]
    pub(crate) fn plane(&self, k: usize) -> Option<PlaneRows<'_>> {
        let first_b = if self.principal == 2 {
            0
        } else {
            self.held.start
        };
        if self.layout == Layout::Slabs {
            return (k < self.occupied.len()).then_some(PlaneRows {
                first_b,
                rows: self.per_plane,
                words: self.words,
                rows_of: RowsOf::Slabs {
                    segments: &self.segments,
                    segment_of: &self.segment_of,
                    k,
                },
            });
        }
        let s = self.segments.get(*self.segment_of.get(k)?)?;
        let r0 = (k - s.planes.start) * self.per_plane;
        let rows_of = RowsOf::Packed {
            starts: &s.starts[r0..r0 + self.per_plane + 1],
            voxels: &s.voxels,
            bits: &s.bits[r0 * self.words..(r0 + self.per_plane) * self.words],
        };
        Some(PlaneRows {
            first_b,
            rows: self.per_plane,
            words: self.words,
            rows_of,
        })
    }

    /// Slice row b of plane k: its voxels with any opacity, in order along it.
    #[cfg(test)]
    pub(crate) fn row(&self, k: usize, b: usize) -> &[RunVoxel] {
        self.plane(k).map_or(&[], |p| p.slice_row(b).0)
    }

    /// 64 occupancy bits of slice row b of plane k from voxel `start` on
    /// (bit j: voxel start + j), zero beyond the row's ends.
    #[cfg(test)]
    pub(crate) fn bits_from(&self, k: usize, b: usize, start: isize) -> u64 {
        bits_from(self.plane(k).map_or(&[], |p| p.slice_row(b).1), start)
    }

    /// Voxels with any opacity.
    pub(crate) fn len(&self) -> usize {
        self.segments.iter().map(|s| s.voxels.len()).sum()
    }
}
