//! The paper's processing elements: the one place work is shared among threads.
//!
//! The paper gives each processing element a slab of the volume's planes,
//! streams every slab through its own plane buffer at once, and merges the
//! elements' images in the control unit. Here a fan-out cuts its work into
//! as many contiguous groups as threads, runs one group on the calling
//! thread and lends each other group to one of the pool's workers, and
//! waits for them before it returns. The workers are started when first
//! needed and kept: an idle one spins for 50 µs, then sleeps on its own
//! condition variable, so it costs nothing between frames and takes no
//! work it was not lent (no stealing, no global queue). A fan-out that
//! finds no idle worker — from inside another's job, or from several
//! callers at once — starts one, so none ever waits for another's.
//! (Scoped threads, started by every fan-out, came before, and before them
//! rayon-core's pool, whose idle workers kept competing with the serial
//! steps: ARCHITECTURE.md has both measurements.)
//! Work comes in two shapes, and every stage of the library uses one:
//!
//! - [`map`]: one job per range (slabs of planes, runs of a list), results
//!   returned in range order, so a merge that depends on order is still
//!   deterministic;
//! - [`for_each`]: one job per item of owned work, typically disjoint
//!   `&mut` bands of an output (image rows, table entries, volume planes);
//!   [`for_each_band`] cuts an image into bands of equal rows,
//!   [`for_each_weighted_band`] into bands of equal expected work.
//!
//! Where work is cut by weight, [`map_balanced`] and
//! [`for_each_balanced_band`] also give each element a share by its
//! measured speed ([`ElementSpeeds`]): elements on one host need not run
//! at one speed.
//!
//! No other module starts a thread. Whatever the thread count, every job
//! computes the same bytes: the split changes only who computes them. A
//! panic in any group is raised again on the caller, with its own message,
//! once every group has finished.

use std::ops::Range;

/// Cut `items` into `parts` contiguous ranges of near-equal size (at least
/// one, at most `items`; one empty range for no items).
pub fn slab_ranges(items: usize, parts: usize) -> Vec<Range<usize>> {
    let parts = parts.clamp(1, items.max(1));
    (0..parts)
        .map(|s| (s * items / parts)..((s + 1) * items / parts))
        .collect()
}

/// Run `element(range)` for every range on up to `threads` processing
/// elements and return the results in range order. One range, or one
/// thread, runs on the calling thread.
pub fn map<R: Send>(
    threads: usize,
    ranges: &[Range<usize>],
    element: impl Fn(Range<usize>) -> R + Sync,
) -> Vec<R> {
    let mut results: Vec<Option<R>> = ranges.iter().map(|_| None).collect();
    let jobs: Vec<(Range<usize>, &mut Option<R>)> =
        ranges.iter().cloned().zip(&mut results).collect();
    for_each(threads, jobs, |(range, slot)| *slot = Some(element(range)));
    results
        .into_iter()
        .map(|r| r.expect("every processing element ran"))
        .collect()
}

/// Run `job(item)` for every item on up to `threads` processing elements:
/// the items in contiguous groups, one group on the calling thread and the
/// others on the pool's workers. A panic in a job is raised again on the
/// caller, after every group has finished.
pub fn for_each<T: Send>(threads: usize, items: Vec<T>, job: impl Fn(T) + Sync) {
    let threads = threads.min(items.len());
    if threads <= 1 {
        return items.into_iter().for_each(job);
    }
    let per_group = items.len().div_ceil(threads);
    let mut items = items.into_iter();
    let groups: Vec<std::sync::Mutex<Option<Vec<T>>>> = (0..threads)
        .map(|_| items.by_ref().take(per_group).collect::<Vec<T>>())
        .filter(|g| !g.is_empty())
        .map(|g| std::sync::Mutex::new(Some(g)))
        .collect();
    let group = |k: usize| {
        let items = groups[k]
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
            .take();
        items.into_iter().flatten().for_each(&job);
    };
    pool::run(groups.len(), &group);
}

/// The processing elements' threads, started once and kept: a fan-out lends
/// each of its groups but the caller's to an idle worker (starting one only
/// when none is idle) and waits for them. Starting a thread took 60–250 µs
/// on this kind of virtual machine, several times a wake-up; a frame fans
/// out four to six times.
mod pool {
    #![allow(unsafe_code)]

    use std::any::Any;
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    use std::sync::{Arc, Condvar, Mutex, MutexGuard};
    use std::time::{Duration, Instant};

    /// How long a worker, and a caller waiting for its workers, spins
    /// before it sleeps: a frame's next fan-out usually comes sooner.
    const SPIN: Duration = Duration::from_micros(50);

    /// Idle workers kept; one finishing with this many idle ends.
    const KEPT: usize = 64;

    fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
        m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Spin on `ready` for [`SPIN`], then sleep on `cv` under `m` until it.
    fn wait_for<'a, T>(
        m: &'a Mutex<T>,
        cv: &Condvar,
        ready: impl Fn(&T) -> bool,
        quick: impl Fn() -> bool,
    ) -> MutexGuard<'a, T> {
        let started = Instant::now();
        while !quick() && started.elapsed() < SPIN {
            std::hint::spin_loop();
        }
        let mut guard = lock(m);
        while !ready(&guard) {
            guard = cv
                .wait(guard)
                .unwrap_or_else(|poisoned| poisoned.into_inner());
        }
        guard
    }

    /// One fan-out's count of lent groups not yet done, and the first panic.
    struct Latch {
        remaining: AtomicUsize,
        panic: Mutex<Option<Box<dyn Any + Send>>>,
        lock: Mutex<()>,
        done: Condvar,
    }

    impl Latch {
        fn count_down(&self) {
            if self.remaining.fetch_sub(1, Ordering::AcqRel) == 1 {
                let _guard = lock(&self.lock);
                self.done.notify_all();
            }
        }

        fn wait(&self) {
            let quick = || self.remaining.load(Ordering::Acquire) == 0;
            drop(wait_for(&self.lock, &self.done, |_| quick(), quick));
        }
    }

    /// A group lent to a worker: `job(group)`, then the latch counted down.
    struct Lent {
        job: &'static (dyn Fn(usize) + Sync),
        group: usize,
        latch: Arc<Latch>,
    }

    impl Lent {
        fn run(self) {
            let result =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (self.job)(self.group)));
            if let Err(payload) = result {
                lock(&self.latch.panic).get_or_insert(payload);
            }
            // The job is not touched after this: its caller may return.
            self.latch.count_down();
        }
    }

    struct Worker {
        task: Mutex<Option<Lent>>,
        posted: AtomicBool,
        arrived: Condvar,
    }

    static IDLE: Mutex<Vec<Arc<Worker>>> = Mutex::new(Vec::new());

    impl Worker {
        fn post(&self, task: Lent) {
            *lock(&self.task) = Some(task);
            self.posted.store(true, Ordering::Release);
            self.arrived.notify_one();
        }

        fn work(self: Arc<Self>, mut task: Lent) {
            loop {
                task.run();
                {
                    let mut idle = lock(&IDLE);
                    if idle.len() >= KEPT {
                        return;
                    }
                    idle.push(self.clone());
                }
                let quick = || self.posted.load(Ordering::Acquire);
                let mut slot = wait_for(&self.task, &self.arrived, |t| t.is_some(), quick);
                self.posted.store(false, Ordering::Relaxed);
                task = slot.take().expect("a posted task");
            }
        }
    }

    /// Give `task` to an idle worker, or a new one; if no thread can be
    /// started, run it here.
    fn lend(task: Lent) {
        let idle = lock(&IDLE).pop();
        if let Some(worker) = idle {
            return worker.post(task);
        }
        let worker = Arc::new(Worker {
            task: Mutex::new(None),
            posted: AtomicBool::new(false),
            arrived: Condvar::new(),
        });
        let first = Arc::new(Mutex::new(Some(task)));
        let handed = first.clone();
        let started = std::thread::Builder::new()
            .name("volshade-pe".into())
            .spawn(move || {
                let task = lock(&handed).take();
                if let Some(task) = task {
                    worker.work(task);
                }
            });
        if started.is_err() {
            if let Some(task) = lock(&first).take() {
                task.run();
            }
        }
    }

    /// Waits for a fan-out's lent groups when dropped, on return or unwind.
    struct Join(Arc<Latch>);

    impl Drop for Join {
        fn drop(&mut self) {
            self.0.wait();
        }
    }

    /// `job(k)` for k in 0..groups: 0 on the caller, the others lent; back
    /// when all are done, with the first lent group's panic raised again.
    pub(super) fn run(groups: usize, job: &(dyn Fn(usize) + Sync)) {
        let latch = Arc::new(Latch {
            remaining: AtomicUsize::new(groups.saturating_sub(1)),
            panic: Mutex::new(None),
            lock: Mutex::new(()),
            done: Condvar::new(),
        });
        let join = Join(latch.clone());
        // SAFETY: only the lifetime is erased. Every copy of this reference
        // is in a `Lent` that calls it, then counts the latch down, and
        // never touches it again; `join` waits, on return and on unwind
        // alike, until the count is zero, so no call outlives `job`'s borrow.
        let lent: &'static (dyn Fn(usize) + Sync) = unsafe { std::mem::transmute(job) };
        for group in 1..groups {
            lend(Lent {
                job: lent,
                group,
                latch: latch.clone(),
            });
        }
        if groups > 0 {
            job(0);
        }
        drop(join);
        let panic = lock(&latch.panic).take();
        if let Some(payload) = panic {
            std::panic::resume_unwind(payload);
        }
    }
}

/// `for_each` over bands of `rows` rows of `width` items of `out`: `job(first_row, band)`.
pub fn for_each_band<T: Send>(
    threads: usize,
    out: &mut [T],
    width: usize,
    job: impl Fn(usize, &mut [T]) + Sync,
) {
    let rows = out.len() / width.max(1);
    let per_band = rows.div_ceil(threads.max(1)).max(1);
    let bands: Vec<(usize, &mut [T])> = out
        .chunks_mut(per_band * width.max(1))
        .enumerate()
        .map(|(b, band)| (b * per_band, band))
        .collect();
    for_each(threads, bands, |(first, band)| job(first, band));
}

/// [`map`] over contiguous ranges of `weights.len()` items (planes, rows),
/// one range an element, cut where the items' `weights` (the work each is
/// expected to take) balance at the elements' measured `speeds`; each
/// element's time and work are recorded into `speeds` for the next
/// fan-out. Empty ranges are left out. Where the cuts fall changes only
/// who computes an item, never its bytes.
pub fn map_balanced<R: Send>(
    threads: usize,
    speeds: &ElementSpeeds,
    weights: &[u64],
    element: impl Fn(Range<usize>) -> R + Sync,
) -> Vec<R> {
    let cuts: Vec<Range<usize>> = shared_bands(weights.len(), weights, &speeds.shares(threads))
        .into_iter()
        .filter(|r| !r.is_empty())
        .collect();
    let timed = map(threads, &cuts, |range| {
        let started = std::time::Instant::now();
        let result = element(range);
        (result, started.elapsed().as_secs_f64())
    });
    if timed.len() > 1 {
        let work: Vec<u64> = cuts
            .iter()
            .map(|r| weights[r.clone()].iter().sum())
            .collect();
        let seconds: Vec<f64> = timed.iter().map(|&(_, s)| s).collect();
        speeds.record(&work, &seconds);
    }
    timed.into_iter().map(|(result, _)| result).collect()
}

/// [`for_each_weighted_band`] with each band's share of the weight set
/// by the elements' measured `speeds` ([`map_balanced`]'s cuts), its time
/// recorded into them.
pub fn for_each_balanced_band<T: Send>(
    threads: usize,
    speeds: &ElementSpeeds,
    out: &mut [T],
    width: usize,
    weights: &[u64],
    job: impl Fn(usize, &mut [T]) + Sync,
) {
    let rows = out.len() / width.max(1);
    let cuts = shared_bands(rows, weights, &speeds.shares(threads));
    let mut bands = Vec::with_capacity(cuts.len());
    let mut rest = out;
    for band_rows in &cuts {
        let (band, tail) = rest.split_at_mut(band_rows.len() * width.max(1));
        if !band.is_empty() {
            bands.push((band_rows.clone(), band));
        }
        rest = tail;
    }
    let work: Vec<u64> = bands
        .iter()
        .map(|(r, _)| {
            weights[r.start.min(weights.len())..r.end.min(weights.len())]
                .iter()
                .sum()
        })
        .collect();
    let mut seconds = vec![0f64; bands.len()];
    let jobs: Vec<_> = bands.into_iter().zip(seconds.iter_mut()).collect();
    for_each(threads, jobs, |((rows, band), seconds)| {
        let started = std::time::Instant::now();
        job(rows.start, band);
        *seconds = started.elapsed().as_secs_f64();
    });
    if seconds.len() > 1 {
        speeds.record(&work, &seconds);
    }
}

/// `for_each_band` with the bands cut where the rows' `weights` (the work
/// each row is expected to take) balance: up to `threads` contiguous bands
/// of near-equal total weight. Where the cuts fall changes only who
/// computes a row, never its bytes.
pub fn for_each_weighted_band<T: Send>(
    threads: usize,
    out: &mut [T],
    width: usize,
    weights: &[u64],
    job: impl Fn(usize, &mut [T]) + Sync,
) {
    // Speeds never measured give equal shares.
    for_each_balanced_band(threads, &ElementSpeeds::new(), out, width, weights, job);
}

/// The bands of [`for_each_weighted_band`]: up to `threads` contiguous
/// ranges of `rows` of near-equal total weight (for a [`map`] whose jobs
/// build their band's rows themselves).
pub fn weighted_bands(threads: usize, rows: usize, weights: &[u64]) -> Vec<Range<usize>> {
    shared_bands(rows, weights, &vec![1; threads.max(1)])
}

/// [`weighted_bands`] with band t's share of the total weight
/// `shares[t] / Σ shares` (one band a share; at most `rows` bands): for
/// processing elements that do not all run at one speed
/// ([`ElementSpeeds`]).
pub fn shared_bands(rows: usize, weights: &[u64], shares: &[u64]) -> Vec<Range<usize>> {
    let threads = shares.len().clamp(1, rows.max(1));
    let shares = &shares[..threads.min(shares.len())];
    let total: u64 = weights.iter().take(rows).sum();
    let all: u64 = shares.iter().sum::<u64>().max(1);
    // Row cuts: band t ends at the first row where the running weight
    // reaches the first t shares of the total.
    let mut cuts = Vec::with_capacity(threads + 1);
    cuts.push(0);
    let (mut running, mut row, mut before) = (0u64, 0, 0u64);
    for t in 1..threads {
        before += shares.get(t - 1).copied().unwrap_or(1);
        let goal = (total as u128 * before as u128 / all as u128) as u64;
        while row < rows && running < goal {
            running += weights.get(row).copied().unwrap_or(0);
            row += 1;
        }
        cuts.push(row);
    }
    cuts.push(rows);
    cuts.windows(2).map(|pair| pair[0]..pair[1]).collect()
}

/// Each processing element's speed at one kind of work, measured over the
/// last fan-outs, so the next one's cuts give a slower element less.
/// Elements do not all run at one speed: on a shared host one core may
/// share its physical core with another guest for minutes at a time (on
/// the CT head, the element on that core took 68 µs a plane where the
/// other took 47), and hybrid CPUs mix fast and slow cores. Element t is
/// the fan-out's group t ([`for_each`]: group 0 is the calling thread).
/// Where the cuts fall changes only who computes what, never the bytes.
pub struct ElementSpeeds {
    /// Work done per second by each element, smoothed.
    speeds: std::sync::Mutex<Vec<f64>>,
}

/// An element's share of a fan-out is at least the fastest one's over
/// this: one slow measure (a preempted thread) moves the cuts only so far.
const SPEED_RANGE: f64 = 2.0;

impl ElementSpeeds {
    pub const fn new() -> Self {
        ElementSpeeds {
            speeds: std::sync::Mutex::new(Vec::new()),
        }
    }

    /// The shares of `threads` elements in the next fan-out ([`shared_bands`]):
    /// in proportion to their measured speeds, equal until each is measured.
    pub fn shares(&self, threads: usize) -> Vec<u64> {
        let speeds = self.speeds.lock().unwrap_or_else(|p| p.into_inner());
        let measured = &speeds[..threads.min(speeds.len())];
        if threads < 2 || measured.len() < threads || !measured.iter().all(|&s| positive(s)) {
            return vec![1; threads.max(1)];
        }
        let fastest = measured.iter().fold(0f64, |a, &s| a.max(s));
        measured
            .iter()
            .map(|&s| (1024.0 * (s / fastest).max(1.0 / SPEED_RANGE)) as u64)
            .collect()
    }

    /// What each element did in a fan-out: `work[t]` (in the shares'
    /// weights) in `seconds[t]`. Each speed moves halfway to the new one.
    pub fn record(&self, work: &[u64], seconds: &[f64]) {
        let mut speeds = self.speeds.lock().unwrap_or_else(|p| p.into_inner());
        if speeds.len() < work.len() {
            speeds.resize(work.len(), 0.0);
        }
        for (speed, (&w, &t)) in speeds.iter_mut().zip(work.iter().zip(seconds)) {
            if w == 0 || !positive(t) {
                continue;
            }
            let now = w as f64 / t;
            *speed = if *speed > 0.0 {
                0.5 * (*speed + now)
            } else {
                now
            };
        }
    }

    /// Forget every measure (the next fan-out cuts equal shares).
    pub fn forget(&self) {
        self.speeds
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clear();
    }
}

fn positive(x: f64) -> bool {
    x.is_finite() && x > 0.0
}

impl Default for ElementSpeeds {
    fn default() -> Self {
        Self::new()
    }
}

/// The planes element `rank` of `elements` owns, and the planes it must
/// hold (its own with their ghosts, clamped to the volume), for a volume
/// of `nz` planes rendered with `ghosts` ghost planes. Contiguous, in
/// plane order, near-equal.
pub fn element_planes(
    nz: usize,
    elements: usize,
    rank: usize,
    ghosts: usize,
) -> (Range<usize>, Range<usize>) {
    let own = slab_ranges(nz, elements)
        .get(rank)
        .cloned()
        .unwrap_or(nz..nz);
    let held = own.start.saturating_sub(ghosts)..(own.end + ghosts).min(nz);
    (own, held)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slabs_cover_every_item_once_in_order() {
        for items in [0, 1, 5, 64, 257] {
            for parts in [1, 2, 3, 8, 300] {
                let r = slab_ranges(items, parts);
                assert_eq!(r.first().unwrap().start, 0);
                assert_eq!(r.last().unwrap().end, items);
                assert!(r.windows(2).all(|w| w[0].end == w[1].start));
                assert!(r.len() <= items.max(1));
            }
        }
    }

    #[test]
    fn results_come_back_in_range_order_for_any_thread_count() {
        let ranges = slab_ranges(1000, 7);
        let expected: Vec<usize> = ranges.iter().map(|r| r.clone().sum()).collect();
        for threads in [1, 2, 3, 7, 16] {
            assert_eq!(map(threads, &ranges, |r| r.sum::<usize>()), expected);
        }
    }

    #[test]
    fn weighted_bands_fill_every_row_once_and_balance_the_weight() {
        for threads in [1, 2, 3, 8] {
            // Work only in the last rows: the cuts follow it.
            let weights: Vec<u64> = (0..40).map(|r| if r >= 30 { 10 } else { 0 }).collect();
            let mut out = vec![0usize; 40 * 3];
            let firsts = std::sync::Mutex::new(Vec::new());
            for_each_weighted_band(threads, &mut out, 3, &weights, |first, band| {
                firsts.lock().unwrap().push((first, band.len() / 3));
                for (i, v) in band.iter_mut().enumerate() {
                    *v = first * 3 + i + 1;
                }
            });
            assert_eq!(out, (1..=40 * 3).collect::<Vec<_>>());
            let mut bands = firsts.into_inner().unwrap();
            bands.sort();
            assert_eq!(bands.len(), threads.min(40));
            if threads > 1 {
                // Every band but the first holds some of the weighted rows.
                let weight = |(first, rows): (usize, usize)| -> u64 {
                    weights[first..first + rows].iter().sum()
                };
                let per = 100 / threads as u64;
                assert!(
                    bands.iter().all(|&b| weight(b).abs_diff(per) <= 10),
                    "{bands:?}"
                );
            }
        }
    }

    #[test]
    fn shared_bands_give_each_element_its_share_of_the_weight() {
        let weights: Vec<u64> = (0..100).map(|i| 1 + i % 7).collect();
        let total: u64 = weights.iter().sum();
        for shares in [vec![1, 1], vec![3, 1], vec![1, 3], vec![2, 1, 1], vec![5]] {
            let bands = shared_bands(100, &weights, &shares);
            assert_eq!(bands.len(), shares.len());
            assert_eq!((bands[0].start, bands.last().unwrap().end), (0, 100));
            assert!(bands.windows(2).all(|w| w[0].end == w[1].start));
            let all: u64 = shares.iter().sum();
            for (band, &share) in bands.iter().zip(&shares) {
                let got: u64 = weights[band.clone()].iter().sum();
                let want = total * share / all;
                // Within one row's weight of its share.
                assert!(
                    got.abs_diff(want) <= 7,
                    "{shares:?}: {band:?} {got} vs {want}"
                );
            }
        }
        // Equal shares are `weighted_bands`.
        assert_eq!(
            shared_bands(100, &weights, &[1; 3]),
            weighted_bands(3, 100, &weights)
        );
    }

    #[test]
    fn element_speeds_share_work_by_measured_speed_within_bounds() {
        let speeds = ElementSpeeds::new();
        assert_eq!(speeds.shares(2), vec![1, 1], "unmeasured: equal");
        assert_eq!(speeds.shares(1), vec![1]);
        // Element 1 did the same work in 1.5× the time.
        speeds.record(&[600, 600], &[1.0, 1.5]);
        let shares = speeds.shares(2);
        let ratio = shares[0] as f64 / shares[1] as f64;
        assert!((ratio - 1.5).abs() < 0.01, "{shares:?}");
        // Halfway to a new measure: equal again gives 1.25.
        speeds.record(&[600, 600], &[1.0, 1.0]);
        let shares = speeds.shares(2);
        let ratio = shares[0] as f64 / shares[1] as f64;
        assert!(ratio > 1.1 && ratio < 1.3, "{shares:?}");
        // A stalled element keeps at least half the fastest one's share.
        speeds.forget();
        speeds.record(&[600, 600], &[1.0, 100.0]);
        assert_eq!(speeds.shares(2), vec![1024, 512]);
        // More elements than measured: equal.
        assert_eq!(speeds.shares(3), vec![1, 1, 1]);
        speeds.forget();
        assert_eq!(speeds.shares(2), vec![1, 1]);
    }

    #[test]
    fn balanced_maps_cover_every_item_once_in_order_and_measure_the_elements() {
        let speeds = ElementSpeeds::new();
        let weights: Vec<u64> = (0..50).map(|i| (i % 5) as u64 + 1).collect();
        for threads in [1, 2, 3, 7] {
            for round in 0..3 {
                let ranges = map_balanced(threads, &speeds, &weights, |r| r);
                assert_eq!(ranges.first().unwrap().start, 0);
                assert_eq!(ranges.last().unwrap().end, 50);
                assert!(
                    ranges.windows(2).all(|w| w[0].end == w[1].start),
                    "{threads}/{round}"
                );
                assert!(ranges.len() <= threads && ranges.iter().all(|r| !r.is_empty()));
            }
        }
        assert!(speeds.shares(2).iter().all(|&s| s > 0));
        // Bands: every row once, whatever the speeds.
        let mut out = vec![0u32; 40 * 3];
        speeds.record(&[10, 10], &[1.0, 3.0]);
        for_each_balanced_band(2, &speeds, &mut out, 3, &[1; 40], |first, band| {
            for (i, v) in band.iter_mut().enumerate() {
                *v += (first * 3 + i) as u32 + 1;
            }
        });
        assert_eq!(out, (1..=120).collect::<Vec<u32>>());
    }

    #[test]
    fn a_panic_in_any_group_is_raised_on_the_caller_after_every_group_ran() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        for panicking in [0, 3, 6] {
            let ran = AtomicUsize::new(0);
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                for_each(7, (0..7).collect(), |k: usize| {
                    std::thread::sleep(std::time::Duration::from_millis(2));
                    ran.fetch_add(1, Ordering::SeqCst);
                    assert_ne!(k, panicking, "group {k} fails");
                });
            }));
            let message = result.expect_err("the panic reaches the caller");
            let text = message
                .downcast_ref::<String>()
                .cloned()
                .unwrap_or_default();
            assert!(text.contains(&format!("group {panicking} fails")), "{text}");
            // Every group had finished (none still borrowing `ran`).
            assert_eq!(ran.load(Ordering::SeqCst), 7);
        }
        // The pool still works after the panics.
        assert_eq!(map(3, &slab_ranges(9, 3), |r| r.len()), vec![3, 3, 3]);
    }

    #[test]
    fn fan_outs_from_many_threads_and_from_inside_jobs_all_complete() {
        let expected: Vec<usize> = (0..6).map(|k| (k * 100..(k + 1) * 100).sum()).collect();
        std::thread::scope(|scope| {
            for _ in 0..4 {
                scope.spawn(|| {
                    for _ in 0..25 {
                        // A fan-out whose jobs fan out again.
                        let sums = map(3, &slab_ranges(600, 6), |r| {
                            map(2, &slab_ranges(r.len(), 2), |s| {
                                (r.start + s.start..r.start + s.end).sum::<usize>()
                            })
                            .into_iter()
                            .sum::<usize>()
                        });
                        assert_eq!(sums, expected);
                    }
                });
            }
        });
    }

    #[test]
    fn the_workers_are_kept_for_the_next_fan_out() {
        use std::collections::HashSet;
        let (caller, mut workers) = (std::thread::current().id(), HashSet::new());
        for _ in 0..20 {
            let ids = map(2, &slab_ranges(2, 2), |_| std::thread::current().id());
            assert_eq!(ids[0], caller, "the first group runs on the caller");
            assert_ne!(ids[1], caller);
            workers.insert(ids[1]);
        }
        assert!(workers.len() < 20, "a new thread for every fan-out");
    }

    #[test]
    fn bands_fill_every_row_once() {
        for threads in [1, 2, 5] {
            let mut out = vec![0usize; 13 * 7];
            for_each_band(threads, &mut out, 7, |first, band| {
                for (i, v) in band.iter_mut().enumerate() {
                    *v = first * 7 + i + 1;
                }
            });
            assert_eq!(out, (1..=13 * 7).collect::<Vec<_>>());
        }
    }
}
