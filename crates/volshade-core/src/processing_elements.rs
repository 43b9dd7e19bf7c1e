//! The paper's processing elements: the one place work is shared among threads.
//!
//! The paper gives each processing element a slab of the volume's planes,
//! streams every slab through its own plane buffer at once, and merges the
//! elements' images in the control unit. Here the elements are the threads
//! of one persistent pool per thread count (rayon-core's `ThreadPool`,
//! started the first time a frame asks for that many threads and kept for
//! the life of the process), so a frame costs no thread start. Work comes in
//! two shapes, and every stage of the library uses one of them:
//!
//! - [`map`]: one job per range (slabs of planes, runs of a list), results
//!   returned in range order, so a merge that depends on order is still
//!   deterministic;
//! - [`for_each`]: one job per item of owned work, typically disjoint
//!   `&mut` bands of an output (image rows, table entries, volume planes).
//!
//! No other module starts a thread. Whatever the thread count, every job
//! computes the same bytes: the split changes only who computes them.

use rayon_core::{ThreadPool, ThreadPoolBuilder};
use std::ops::Range;
use std::sync::{Arc, Mutex};

/// Cut `items` into `parts` contiguous ranges of near-equal size (at least
/// one, at most `items`; one empty range for no items).
pub fn slab_ranges(items: usize, parts: usize) -> Vec<Range<usize>> {
    let parts = parts.clamp(1, items.max(1));
    (0..parts)
        .map(|s| (s * items / parts)..((s + 1) * items / parts))
        .collect()
}

/// The pool of `threads` processing elements, made on first use. `None` if
/// the system refuses the threads: the work then runs on the caller.
fn pool(threads: usize) -> Option<Arc<ThreadPool>> {
    static POOLS: Mutex<Vec<(usize, Arc<ThreadPool>)>> = Mutex::new(Vec::new());
    let mut pools = POOLS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, p)) = pools.iter().find(|(n, _)| *n == threads) {
        return Some(p.clone());
    }
    let p = Arc::new(
        ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("volshade-pe-{i}"))
            .build()
            .ok()?,
    );
    pools.push((threads, p.clone()));
    Some(p)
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

/// Run `whole` — a frame, a preparation — on the pool of `threads`
/// elements, so that its parallel stages fan out from a worker of that pool
/// and its serial stages (merges) run on one: no thread sits blocked while
/// the pool's idle workers compete with it for the cores.
pub fn on_pool<R: Send>(threads: usize, whole: impl FnOnce() -> R + Send) -> R {
    match (threads > 1).then(|| pool(threads)).flatten() {
        Some(pool) if !in_pool_of(threads) => pool.install(whole),
        _ => whole(),
    }
}

/// Whether the calling thread is a worker of a pool of `threads` elements.
fn in_pool_of(threads: usize) -> bool {
    rayon_core::current_thread_index().is_some() && rayon_core::current_num_threads() == threads
}

/// Run `job(item)` for every item on up to `threads` processing elements.
/// A panic in a job is raised again on the caller.
pub fn for_each<T: Send>(threads: usize, items: Vec<T>, job: impl Fn(T) + Sync) {
    let pool = match threads.min(items.len()) {
        0 | 1 => None,
        _ if in_pool_of(threads) => return rayon_core::scope(|s| spawn_all(s, items, &job)),
        _ => pool(threads),
    };
    match pool {
        Some(pool) => pool.scope(|s| spawn_all(s, items, &job)),
        None => items.into_iter().for_each(job),
    }
}

fn spawn_all<'s, T: Send + 's, F: Fn(T) + Sync>(
    scope: &rayon_core::Scope<'s>,
    items: Vec<T>,
    job: &'s F,
) {
    for item in items {
        scope.spawn(move |_| job(item));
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

    #[test]
    fn the_pool_is_kept_between_calls() {
        let a = pool(3).unwrap();
        let b = pool(3).unwrap();
        assert!(Arc::ptr_eq(&a, &b));
    }
}
