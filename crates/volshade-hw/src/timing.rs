//! Frame time and frame rate for a clock period and a number of processing
//! elements (section 6.2).
//!
//! Each element streams an equal slab of planes (as `volshade_core::render`
//! cuts them) plus the border planes it must also read: the plane before its
//! slab (if there is one) so that its first plane has a −z neighbour, and the
//! plane after it, which is what brings its last plane to the window centre
//! (the last slab streams zeros instead, the same number of clocks). An
//! element with a leading border plane streams `(planes + 2)·nx·ny` voxels;
//! the first `(planes + 1)·nx·ny`; each then needs `nx + 1` more clocks to
//! bring its last voxel to the centre and the pipeline's five stages to
//! finish it. The frame time is that of the slowest element.

use crate::STAGES_AFTER_WINDOW;
use volshade_core::processing_elements::slab_ranges;

/// Timing of one configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct Timing {
    pub clock_ns: f64,
    pub processing_elements: usize,
    /// Clocks of the slowest element.
    pub cycles: u64,
    pub frame_ms: f64,
    pub fps: f64,
    /// Average time per voxel of the whole frame: the interval at which a
    /// single element would have to produce results to match.
    pub ns_per_voxel: f64,
}

/// Clocks for one element streaming `planes` planes, with or without a
/// leading border plane.
pub fn element_cycles([nx, ny, _]: [usize; 3], planes: usize, leading_border: bool) -> u64 {
    let plane = (nx * ny) as u64;
    let fed = planes as u64 + 1 + leading_border as u64;
    fed * plane + nx as u64 + 1 + STAGES_AFTER_WINDOW as u64
}

/// Timing for `pes` elements at `clock_ns` per clock.
/// Preconditions: clock_ns > 0, 1 ≤ pes.
pub fn timing(dims: [usize; 3], clock_ns: f64, pes: usize) -> Timing {
    let slabs = slab_ranges(dims[2], pes);
    let cycles = slabs
        .iter()
        .map(|r| element_cycles(dims, r.len(), r.start > 0))
        .max()
        .unwrap_or(0);
    let frame_ns = cycles as f64 * clock_ns;
    let voxels = dims.iter().product::<usize>() as f64;
    Timing {
        clock_ns,
        processing_elements: slabs.len(),
        cycles,
        frame_ms: frame_ns / 1e6,
        fps: 1e9 / frame_ns,
        ns_per_voxel: frame_ns / voxels,
    }
}

/// The clock period a single element would need for `fps` frames a second.
pub fn required_clock_ns(dims: [usize; 3], fps: f64) -> f64 {
    1e9 / (fps * dims.iter().product::<usize>() as f64)
}

/// One element's clocks agree with the streaming model: the same count the
/// full pipeline takes (checked in tests).
pub fn single_element_cycles(dims: [usize; 3]) -> u64 {
    element_cycles(dims, dims[2], false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_the_papers_arithmetic() {
        let dims = [256; 3];
        // "256 × 256 × 256 at 20 frames per second requires each subsystem
        // to produce a result every 3 ns."
        let needed = required_clock_ns(dims, 20.0);
        assert!((needed - 2.98).abs() < 0.01, "{needed}");
        // One element at the TIA's 8 ns: about 7.5 frames a second.
        let one = timing(dims, 8.0, 1);
        assert!((one.fps - 7.45).abs() < 0.05, "{}", one.fps);
        assert_eq!(one.processing_elements, 1);
        // Three elements pass 20 fps; the speed-up is nearly linear but
        // each slab pays for its border planes.
        let three = timing(dims, 8.0, 3);
        assert!(
            three.fps > 20.0 && three.fps < 3.0 * one.fps,
            "{}",
            three.fps
        );
        let eight = timing(dims, 8.0, 8);
        let speedup = eight.fps / one.fps;
        assert!(speedup > 7.0 && speedup < 8.0, "{speedup}");
        // 32 planes per element plus two border planes.
        assert_eq!(eight.cycles, (32 + 2) * 65536 + 257 + 5);
    }

    #[test]
    fn one_element_takes_as_many_clocks_as_the_pipeline() {
        for dims in [[5, 4, 3], [1, 1, 1], [17, 2, 9]] {
            assert_eq!(
                single_element_cycles(dims),
                crate::Pipeline::cycles_per_volume(dims)
            );
            assert_eq!(
                crate::Pipeline::latency(dims),
                crate::gradient_calculator::GradientCalculator::centre_delay(dims) as u64 + 5
            );
        }
    }
}
