//! The paper's processing elements: the one place work is shared among threads.
//!
//! The paper gives each processing element a slab of the volume's planes,
//! streams every slab through its own plane buffer at once, and merges the
//! elements' images in the control unit. Here the elements are scoped
//! threads: a fan-out cuts its work into as many contiguous groups as
//! threads, runs one group on the calling thread and one on each thread it
//! starts, and joins them before it returns. (A persistent pool was built
//! and measured first — rayon-core's, one per thread count, whole frames
//! run on it — and was slower on this kind of 2-core machine in every mode,
//! 1 thread and 2, interleaved in one run: ARCHITECTURE.md has the table.)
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
//! No other module starts a thread. Whatever the thread count, every job
//! computes the same bytes: the split changes only who computes them.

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
/// the items in contiguous groups, one group on the calling thread. A panic
/// in a job is raised again on the caller.
pub fn for_each<T: Send>(threads: usize, items: Vec<T>, job: impl Fn(T) + Sync) {
    let threads = threads.min(items.len());
    if threads <= 1 {
        return items.into_iter().for_each(job);
    }
    let per_group = items.len().div_ceil(threads);
    let mut items = items.into_iter();
    let groups: Vec<Vec<T>> = (0..threads)
        .map(|_| items.by_ref().take(per_group).collect())
        .filter(|g: &Vec<T>| !g.is_empty())
        .collect();
    let job = &job;
    std::thread::scope(|scope| {
        let mut groups = groups.into_iter();
        let own = groups.next();
        for group in groups {
            scope.spawn(move || group.into_iter().for_each(job));
        }
        own.into_iter().flatten().for_each(job);
    });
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
    let rows = out.len() / width.max(1);
    let cuts = weighted_bands(threads, rows, weights);
    let mut bands = Vec::with_capacity(cuts.len());
    let mut rest = out;
    for band_rows in cuts {
        let (band, tail) = rest.split_at_mut(band_rows.len() * width.max(1));
        if !band.is_empty() {
            bands.push((band_rows.start, band));
        }
        rest = tail;
    }
    for_each(threads, bands, |(first, band)| job(first, band));
}

/// The bands of [`for_each_weighted_band`]: up to `threads` contiguous
/// ranges of `rows` of near-equal total weight (for a [`map`] whose jobs
/// build their band's rows themselves).
pub fn weighted_bands(threads: usize, rows: usize, weights: &[u64]) -> Vec<Range<usize>> {
    let threads = threads.clamp(1, rows.max(1));
    let total: u64 = weights.iter().take(rows).sum();
    // Row cuts: band t ends at the first row where the running weight
    // reaches t/threads of the total.
    let mut cuts = Vec::with_capacity(threads + 1);
    cuts.push(0);
    let mut running = 0u64;
    let mut row = 0;
    for t in 1..threads {
        let goal = (total as u128 * t as u128 / threads as u128) as u64;
        while row < rows && running < goal {
            running += weights.get(row).copied().unwrap_or(0);
            row += 1;
        }
        cuts.push(row);
    }
    cuts.push(rows);
    cuts.windows(2).map(|pair| pair[0]..pair[1]).collect()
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
