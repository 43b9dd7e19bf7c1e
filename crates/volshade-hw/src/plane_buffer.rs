//! The plane buffer as hardware builds it: delay lines that give the cubic
//! window its nine column inputs from one voxel stream.
//!
//! The window's column (j, k) must receive the voxel that entered
//! `j·nx + k·nx·ny` clocks ago (j, k ∈ 0..=2): the same scanline, one and two
//! scanlines back, in this plane, one and two planes back. The model keeps
//! one circular history of the last `2·nx·ny + 2·nx + 1` voxels and taps it
//! at those nine delays; in silicon that is two plane-long and two
//! line-long FIFOs chained, "approximately two adjacent planes" as the
//! paper says. Storage: [`PlaneBuffer::storage_voxels`] bytes.
//!
//! The history starts as zeros, which is the border policy's zero planes
//! before the first one.

/// Delay lines feeding the nine window columns.
#[derive(Clone, Debug)]
pub struct PlaneBuffer {
    history: Vec<u8>,
    /// Slot of the newest voxel.
    newest: usize,
    /// The nine tap delays, `[j][k]`.
    delays: [[usize; 3]; 3],
}

impl PlaneBuffer {
    /// Delay lines for planes of nx × ny voxels.
    pub fn new(nx: usize, ny: usize) -> Self {
        let plane = nx * ny;
        let mut delays = [[0usize; 3]; 3];
        for (j, row) in delays.iter_mut().enumerate() {
            for (k, d) in row.iter_mut().enumerate() {
                *d = j * nx + k * plane;
            }
        }
        PlaneBuffer {
            history: vec![0; 2 * plane + 2 * nx + 1],
            newest: 0,
            delays,
        }
    }

    /// Voxels of storage (the longest delay plus the newest voxel).
    pub fn storage_voxels(&self) -> usize {
        self.history.len()
    }

    /// Clock in one voxel; returns the nine column inputs `[j][k]`.
    #[inline(always)]
    pub fn clock(&mut self, voxel: u8) -> [[u8; 3]; 3] {
        let len = self.history.len();
        self.newest = if self.newest + 1 == len {
            0
        } else {
            self.newest + 1
        };
        self.history[self.newest] = voxel;
        let mut taps = [[0u8; 3]; 3];
        for j in 0..3 {
            for k in 0..3 {
                let d = self.delays[j][k];
                let slot = if self.newest >= d {
                    self.newest - d
                } else {
                    self.newest + len - d
                };
                taps[j][k] = self.history[slot];
            }
        }
        taps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taps_are_the_stream_delayed_by_lines_and_planes() {
        let (nx, ny) = (4, 3);
        let mut b = PlaneBuffer::new(nx, ny);
        let mut last = [[0u8; 3]; 3];
        for t in 0..100u32 {
            last = b.clock(t as u8);
            for j in 0..3 {
                for k in 0..3 {
                    let d = (j * nx + k * nx * ny) as i64;
                    let want = if t as i64 >= d {
                        (t as i64 - d) as u8
                    } else {
                        0
                    };
                    assert_eq!(last[j][k], want, "t {t} j {j} k {k}");
                }
            }
        }
        assert_eq!(last[0][0], 99);
        assert_eq!(b.storage_voxels(), 2 * 12 + 8 + 1);
    }
}
