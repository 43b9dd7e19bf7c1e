//! Large buffers kept from one frame for the next.
//!
//! A streaming composite frame fills tens of megabytes of runs (the
//! classification's voxels, their regrouping along x or y, occupancy words)
//! and drops them when the frame is done. Freed, buffers that size go back
//! to the kernel, and the next frame's first touch of every page faults
//! again: on the 256³ phantom that was 5 000 page faults a frame and a
//! sixth of the frame's time. So a dropped buffer is kept here and the
//! next frame's stage takes it instead of allocating. What a pool holds is
//! bounded ([`KEPT`] buffers, [`KEPT_BYTES`] in all). Contents are never
//! carried over into what a frame reads — a buffer is taken empty, or, by
//! a stage that writes every entry before it reads any, taken filled with
//! stale values ([`BufferPool::take_filled`], so the stage need not zero
//! megabytes first) — so the bytes of a frame do not depend on what ran
//! before it.

use std::sync::Mutex;

/// Buffers a pool keeps at most, the largest first.
pub const KEPT: usize = 8;
/// Bytes a pool keeps at most.
pub const KEPT_BYTES: usize = 1 << 29;

/// Vectors of `T` given back, to be filled again (plain values: a kept
/// vector keeps its last length until it is taken).
pub struct BufferPool<T: Copy> {
    free: Mutex<Vec<Vec<T>>>,
}

impl<T: Copy> BufferPool<T> {
    pub const fn new() -> Self {
        BufferPool {
            free: Mutex::new(Vec::new()),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<Vec<T>>> {
        // A panic elsewhere cannot leave the list inconsistent: recover it.
        self.free
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// An empty vector with room for at least `capacity` elements: the
    /// smallest kept one that has it, else a new one.
    pub fn take(&self, capacity: usize) -> Vec<T> {
        let mut buffer = self.smallest_fitting(capacity);
        buffer.clear();
        buffer
    }

    /// The smallest kept vector with room for `capacity` elements, as it
    /// was given back; else a new one.
    fn smallest_fitting(&self, capacity: usize) -> Vec<T> {
        let mut free = self.lock();
        let fits = (0..free.len())
            .filter(|&i| free[i].capacity() >= capacity)
            .min_by_key(|&i| free[i].capacity());
        match fits {
            Some(i) => free.swap_remove(i),
            None => Vec::with_capacity(capacity),
        }
    }

    /// A vector of exactly `len` entries whose values are unspecified
    /// (what a kept buffer last held, or `fill`): for a stage that writes
    /// every entry before it reads any, without a pass that clears them.
    pub fn take_filled(&self, len: usize, fill: T) -> Vec<T> {
        let mut buffer = self.smallest_fitting(len);
        // Only entries past the buffer's last length are written here.
        buffer.resize(len, fill);
        buffer
    }

    /// The largest kept vector, empty (a new one if none is kept): for a
    /// buffer that grows as it is filled.
    pub fn take_largest(&self) -> Vec<T> {
        let mut free = self.lock();
        let largest = (0..free.len()).max_by_key(|&i| free[i].capacity());
        let mut buffer = largest.map_or_else(Vec::new, |i| free.swap_remove(i));
        buffer.clear();
        buffer
    }

    /// Keep `buffer` for a later [`BufferPool::take`] (its values kept for
    /// [`BufferPool::take_filled`]), if it is among the largest within the
    /// bounds.
    pub fn give(&self, buffer: Vec<T>) {
        if buffer.capacity() == 0 {
            return;
        }
        let mut free = self.lock();
        free.push(buffer);
        free.sort_by_key(|v| std::cmp::Reverse(v.capacity()));
        let mut bytes = 0;
        let mut kept = 0;
        for v in free.iter() {
            bytes += v.capacity() * std::mem::size_of::<T>();
            if kept == KEPT || bytes > KEPT_BYTES {
                break;
            }
            kept += 1;
        }
        free.truncate(kept);
    }
}

impl<T: Copy> Default for BufferPool<T> {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_given_back_is_taken_again_empty_and_the_pool_stays_bounded() {
        let pool = BufferPool::<u64>::new();
        let mut v = pool.take(1000);
        assert!(v.capacity() >= 1000 && v.is_empty());
        v.extend(0..1000);
        let at = v.as_ptr();
        pool.give(v);
        // The smallest kept buffer that fits: the same allocation, emptied.
        let again = pool.take(10);
        assert_eq!((again.as_ptr(), again.len()), (at, 0));
        assert!(again.capacity() >= 1000);
        // None fits: a new one; the kept one stays.
        pool.give(again);
        let big = pool.take(5000);
        assert!(big.capacity() >= 5000);
        assert_ne!(big.as_ptr(), at);
        let largest = pool.take_largest();
        assert_eq!(largest.as_ptr(), at);
        // At most KEPT, the largest.
        for n in 1..=KEPT + 4 {
            pool.give(Vec::with_capacity(n * 10));
        }
        let kept: Vec<usize> = std::iter::from_fn(|| {
            let v = pool.take_largest();
            (v.capacity() > 0).then_some(v.capacity())
        })
        .collect();
        assert_eq!(kept.len(), KEPT);
        assert!(kept.iter().all(|&c| c >= 50), "{kept:?}");
    }

    #[test]
    fn a_buffer_taken_filled_has_exactly_its_length_and_new_entries_are_the_fill() {
        let pool = BufferPool::<u32>::new();
        // None kept: a new buffer, every entry the fill.
        let mut v = pool.take_filled(300, 7);
        assert_eq!(v, vec![7; 300]);
        v[..100].fill(1);
        v.truncate(100);
        let at = v.as_ptr();
        pool.give(v);
        // The same allocation: its 100 entries as they were, 150 more filled.
        let again = pool.take_filled(250, 9);
        assert_eq!(again.as_ptr(), at);
        assert_eq!(again.len(), 250);
        assert!(again[100..].iter().all(|&x| x == 9));
        pool.give(again);
        // Shorter than it was: cut to the length asked; taken empty by `take`.
        assert_eq!(pool.take_filled(40, 0).len(), 40);
        pool.give(vec![5; 60]);
        assert!(pool.take(10).is_empty());
    }

    #[test]
    fn a_pool_keeps_no_more_than_its_bytes() {
        let pool = BufferPool::<u8>::new();
        pool.give(Vec::with_capacity(KEPT_BYTES / 2 + 1));
        pool.give(Vec::with_capacity(KEPT_BYTES / 2 + 1));
        assert!(pool.take_largest().capacity() > KEPT_BYTES / 2);
        assert_eq!(pool.take_largest().capacity(), 0);
    }
}
