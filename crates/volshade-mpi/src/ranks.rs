//! The ranks: every message that crosses between processes, and nothing else.
//!
//! The frame pipeline (`volshade_core::sort_last`) decides what each
//! processing element computes; this module moves the results between
//! them: the failures every rank must agree on, the sums and extremes a
//! volume's automatic settings need, the column summaries of ±z shadows,
//! the planes rank 0 scatters when a file cannot be read a slab at a time,
//! and the sort-last compositing of the elements' images (direct-send,
//! then a gather on rank 0; ARCHITECTURE.md has the choice and its cost).

use mpi::collective::SystemOperation;
use mpi::datatype::{Partition, PartitionMut};
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use mpi::Count;
use std::time::Instant;
use volshade_core::control_unit::EMPTY;
use volshade_core::processing_elements::slab_ranges;
use volshade_core::sort_last::coverage;

/// A run ended by a failure on some rank: the first failing rank and its
/// one-line message, known to every rank.
#[derive(Debug)]
pub struct Failed {
    pub rank: usize,
    pub message: String,
}

/// The world's ranks, as the processing elements of one frame.
pub struct Ranks {
    world: SimpleCommunicator,
    pub rank: usize,
    pub size: usize,
}

/// Where a composited frame's time went, on one rank.
#[derive(Clone, Copy, Debug, Default)]
pub struct CompositeTimes {
    /// The direct-send exchanges of image bands (keys, masks, shades).
    pub exchange_ms: f64,
    /// Merging the bands this rank owns.
    pub merge_ms: f64,
    /// Shading the pixels this rank's voxels won.
    pub shade_ms: f64,
    /// Gathering the merged bands on rank 0.
    pub gather_ms: f64,
    /// Bytes this rank sent.
    pub bytes_sent: u64,
}

/// A merged base image: which pixels are covered, and their shades.
pub type MergedImage = (Vec<bool>, Vec<u8>);

/// Largest message: MPI counts are 32-bit.
const CHUNK: usize = 1 << 30;

impl Ranks {
    pub fn new(world: SimpleCommunicator) -> Self {
        let (rank, size) = (world.rank() as usize, world.size() as usize);
        Ranks { world, rank, size }
    }

    /// Every rank's `result`, agreed: `Ok` on every rank only if it is `Ok`
    /// on every rank; otherwise every rank returns the first failing
    /// rank's error. A collective: every rank calls it at the same step.
    pub fn agree<T>(&self, result: anyhow::Result<T>) -> Result<T, Failed> {
        let mine = result.is_err() as i32;
        let mut all = vec![0i32; self.size];
        self.world.all_gather_into(&mine, &mut all[..]);
        let Some(first) = all.iter().position(|&s| s != 0) else {
            return result.map_err(|_| unreachable_failure());
        };
        let mut text = match &result {
            Err(e) if self.rank == first => format!("{e:#}").replace('\n', " ").into_bytes(),
            _ => Vec::new(),
        };
        let root = self.world.process_at_rank(first as i32);
        let mut length = text.len() as u64;
        root.broadcast_into(&mut length);
        text.resize(length as usize, 0);
        root.broadcast_into(&mut text[..]);
        Err(Failed {
            rank: first,
            message: String::from_utf8_lossy(&text).into_owned(),
        })
    }

    /// The element-wise sum over ranks.
    pub fn sum(&self, values: &[u64]) -> Vec<u64> {
        let mut total = vec![0u64; values.len()];
        self.world
            .all_reduce_into(values, &mut total[..], SystemOperation::sum());
        total
    }

    /// The element-wise minimum over ranks.
    pub fn min(&self, values: &[i64]) -> Vec<i64> {
        let mut out = vec![0i64; values.len()];
        self.world
            .all_reduce_into(values, &mut out[..], SystemOperation::min());
        out
    }

    /// The element-wise maximum over ranks.
    pub fn max(&self, values: &[i64]) -> Vec<i64> {
        let mut out = vec![0i64; values.len()];
        self.world
            .all_reduce_into(values, &mut out[..], SystemOperation::max());
        out
    }

    /// Every rank's values, one after another in rank order, on every rank.
    pub fn gather_all<T: Equivalence + Default + Clone>(&self, values: &[T]) -> Vec<T> {
        let count = values.len() as Count;
        let mut counts = vec![0 as Count; self.size];
        self.world.all_gather_into(&count, &mut counts[..]);
        let displs = offsets(&counts);
        let total = counts.iter().map(|&c| c as usize).sum();
        let mut out = vec![T::default(); total];
        {
            let mut partition = PartitionMut::new(&mut out[..], &counts[..], &displs[..]);
            self.world.all_gather_varcount_into(values, &mut partition);
        }
        out
    }

    /// `values` of rank `root` on every rank (the same length everywhere).
    pub fn broadcast<T: Equivalence>(&self, root: usize, values: &mut [T]) {
        self.world
            .process_at_rank(root as i32)
            .broadcast_into(values);
    }

    /// Send `values` to rank `to`, in messages MPI's counts can hold.
    pub fn send_values<T: Equivalence>(&self, to: usize, values: &[T]) {
        let process = self.world.process_at_rank(to as i32);
        for chunk in values.chunks(CHUNK) {
            process.send(chunk);
        }
    }

    /// Receive `length` values that rank `from` sends with `send_values`.
    pub fn receive_values<T: Equivalence + Default + Clone>(
        &self,
        from: usize,
        length: usize,
    ) -> Vec<T> {
        let mut values = vec![T::default(); length];
        self.receive_into(from, &mut values);
        values
    }

    /// Receive into `values` what rank `from` sends with `send_values`.
    pub fn receive_into<T: Equivalence>(&self, from: usize, values: &mut [T]) {
        let process = self.world.process_at_rank(from as i32);
        for chunk in values.chunks_mut(CHUNK) {
            process.receive_into(chunk);
        }
    }

    /// Sort-last compositing with deferred shading of the elements' key
    /// images (`keys`, `width × height`, rows in order), by direct-send:
    ///
    /// 1. the image is cut into one band of rows per rank; each rank sends
    ///    every other rank that rank's band of its keys (8 bytes a pixel);
    /// 2. each rank merges the bands it received by key and sends every
    ///    rank a mask of the band's pixels that rank won (1 byte a pixel);
    /// 3. each rank shades the pixels it won (`shade`, given the mask over
    ///    the whole image) and sends each band's shades to its owner;
    /// 4. the owners take each pixel's shade from its winner, and rank 0
    ///    gathers the bands' shades and coverage (2 bytes a pixel).
    ///
    /// Each pixel is shaded once, by the rank that holds its winner. Rank 0
    /// gets the merged image; the others `None`. One rank exchanges nothing.
    pub fn composite(
        &self,
        keys: &[u64],
        width: usize,
        height: usize,
        shade: impl FnOnce(&[bool]) -> Vec<u8>,
    ) -> (Option<MergedImage>, CompositeTimes) {
        let mut times = CompositeTimes::default();
        if self.size == 1 {
            let covered = coverage(keys);
            let started = Instant::now();
            let shades = shade(&covered);
            times.shade_ms = ms(started);
            return (Some((covered, shades)), times);
        }
        let n = self.size;
        let bands = slab_ranges(height, n);
        // A rank beyond the image's rows owns an empty band.
        let band_of = |r: usize| bands.get(r).cloned().unwrap_or(height..height);
        let counts: Vec<Count> = (0..n)
            .map(|r| (band_of(r).len() * width) as Count)
            .collect();
        let displs: Vec<Count> = (0..n)
            .map(|r| (band_of(r).start * width) as Count)
            .collect();
        let mine = band_of(self.rank).len() * width;
        let band_counts = vec![mine as Count; n];
        let band_displs: Vec<Count> = (0..n).map(|r| (r * mine) as Count).collect();
        // Image-wide arrays out by band, bands of every rank in.
        let scatter = |to_bands: bool| {
            if to_bands {
                ((&counts, &displs), (&band_counts, &band_displs))
            } else {
                ((&band_counts, &band_displs), (&counts, &displs))
            }
        };

        // 1. Keys to the bands' owners.
        let started = Instant::now();
        let mut band_keys = vec![EMPTY; mine * n];
        {
            let ((sc, sd), (rc, rd)) = scatter(true);
            let send = Partition::new(keys, &sc[..], &sd[..]);
            let mut receive = PartitionMut::new(&mut band_keys[..], &rc[..], &rd[..]);
            self.world.all_to_all_varcount_into(&send, &mut receive);
        }
        times.exchange_ms = ms(started);

        // 2. Merge: each pixel's smallest key and the rank that sent it.
        let started = Instant::now();
        let mut best = vec![EMPTY; mine];
        let mut winner = vec![u32::MAX; mine];
        for r in 0..n {
            for ((b, w), &k) in best
                .iter_mut()
                .zip(&mut winner)
                .zip(&band_keys[r * mine..(r + 1) * mine])
            {
                if k < *b {
                    *b = k;
                    *w = r as u32;
                }
            }
        }
        let masks: Vec<u8> = (0..n)
            .flat_map(|r| winner.iter().map(move |&w| (w == r as u32) as u8))
            .collect();
        times.merge_ms = ms(started);

        let started = Instant::now();
        let mut won = vec![0u8; width * height];
        {
            let ((sc, sd), (rc, rd)) = scatter(false);
            let send = Partition::new(&masks[..], &sc[..], &sd[..]);
            let mut receive = PartitionMut::new(&mut won[..], &rc[..], &rd[..]);
            self.world.all_to_all_varcount_into(&send, &mut receive);
        }
        times.exchange_ms += ms(started);

        // 3. Shade the won pixels; their shades to the bands' owners.
        let started = Instant::now();
        let won: Vec<bool> = won.iter().map(|&w| w != 0).collect();
        let shades = shade(&won);
        times.shade_ms = ms(started);
        let started = Instant::now();
        let mut band_shades = vec![0u8; mine * n];
        {
            let ((sc, sd), (rc, rd)) = scatter(true);
            let send = Partition::new(&shades[..], &sc[..], &sd[..]);
            let mut receive = PartitionMut::new(&mut band_shades[..], &rc[..], &rd[..]);
            self.world.all_to_all_varcount_into(&send, &mut receive);
        }
        times.exchange_ms += ms(started);
        times.bytes_sent = (width * height - mine) as u64 * 9 + (mine * (n - 1)) as u64;

        // 4. Each pixel's shade from its winner; rank 0 gathers.
        let started = Instant::now();
        let merged_shades: Vec<u8> = (0..mine)
            .map(|i| match winner[i] {
                u32::MAX => 0,
                r => band_shades[r as usize * mine + i],
            })
            .collect();
        let covered: Vec<u8> = winner.iter().map(|&w| (w != u32::MAX) as u8).collect();
        let root = self.world.process_at_rank(0);
        let result = if self.rank == 0 {
            let (mut all_covered, mut all_shades) =
                (vec![0u8; width * height], vec![0u8; width * height]);
            for (part, all) in [
                (&covered, &mut all_covered),
                (&merged_shades, &mut all_shades),
            ] {
                let mut partition = PartitionMut::new(&mut all[..], &counts[..], &displs[..]);
                root.gather_varcount_into_root(&part[..], &mut partition);
            }
            Some((all_covered.iter().map(|&c| c != 0).collect(), all_shades))
        } else {
            root.gather_varcount_into(&covered[..]);
            root.gather_varcount_into(&merged_shades[..]);
            times.bytes_sent += mine as u64 * 2;
            None
        };
        times.gather_ms = ms(started);
        (result, times)
    }
}

impl Ranks {
    /// A projection frame's intermediate images merged on rank 0: the
    /// largest (smallest, for `maximum` false) of every rank's value and
    /// whether any rank took a sample, per pixel. Rank 0 gets the merged
    /// image; the others `None`.
    pub fn reduce_projection(
        &self,
        image: &[(f32, bool)],
        maximum: bool,
    ) -> (Option<Vec<(f32, bool)>>, f64) {
        let started = Instant::now();
        let values: Vec<f32> = image.iter().map(|p| p.0).collect();
        let met: Vec<u8> = image.iter().map(|p| p.1 as u8).collect();
        let root = self.world.process_at_rank(0);
        let result = if self.rank == 0 {
            let (mut v, mut m) = (vec![0f32; values.len()], vec![0u8; met.len()]);
            if maximum {
                root.reduce_into_root(&values[..], &mut v[..], SystemOperation::max());
            } else {
                root.reduce_into_root(&values[..], &mut v[..], SystemOperation::min());
            }
            root.reduce_into_root(&met[..], &mut m[..], SystemOperation::max());
            Some(v.into_iter().zip(m).map(|(v, m)| (v, m != 0)).collect())
        } else {
            if maximum {
                root.reduce_into(&values[..], SystemOperation::max());
            } else {
                root.reduce_into(&values[..], SystemOperation::min());
            }
            root.reduce_into(&met[..], SystemOperation::max());
            None
        };
        (result, ms(started))
    }

    /// The machine's exchange alone, for the scaling model: after a
    /// barrier, the median time of `rounds` all-to-alls of `bytes` bytes a
    /// rank (cut evenly among the ranks), and of `rounds` barriers.
    pub fn exchange_calibration(&self, bytes: usize, rounds: usize) -> (f64, f64) {
        let n = self.size;
        let per = bytes / n;
        let send = vec![1u8; per * n];
        let mut receive = vec![0u8; per * n];
        let mut all_to_all = Vec::new();
        let mut barrier = Vec::new();
        for _ in 0..rounds {
            self.world.barrier();
            let started = Instant::now();
            self.world.all_to_all_into(&send[..], &mut receive[..]);
            all_to_all.push(ms(started));
            let started = Instant::now();
            self.world.barrier();
            barrier.push(ms(started));
        }
        let median = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        (median(all_to_all), median(barrier))
    }
}

/// `agree` found no failing rank but this rank's result is an error: not
/// possible, as this rank reported it.
fn unreachable_failure() -> Failed {
    Failed {
        rank: usize::MAX,
        message: "internal error: ranks disagree on a failure".into(),
    }
}

fn offsets(counts: &[Count]) -> Vec<Count> {
    counts
        .iter()
        .scan(0, |sum, &c| {
            let at = *sum;
            *sum += c;
            Some(at)
        })
        .collect()
}

pub fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}
