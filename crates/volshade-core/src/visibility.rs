//! Visibility: which opaque voxel each base-image pixel sees.
//!
//! The paper's processing element shades every opaque voxel as it streams
//! past, because in hardware the gradient, the table read and the depth
//! test run side by side in one clock whether or not the voxel will be
//! seen. On a CPU each costs time, and of the opaque voxels of a solid only
//! those on its visible surface survive the depth test. So the frame's
//! first pass finds, per processing element, the visibility key of the
//! nearest voxel of each pixel, and only the shading pass (`shading`)
//! shades, once per covered pixel. The key (depth, stream index) is the
//! control unit's, so each pixel's winner is the voxel the paper's order
//! (`reference`) leaves there, and the two give the same bytes.
//!
//! The pass classifies each scanline with one vector compare per 64 voxels
//! ([`crate::simd`], at the plan's CPU level), drops the voxels the frame's
//! [`Occlusion`] proof hides (those inside an opaque 3×3×3 block), and for
//! the rest only projects and offers its key to its footprint. A lit frame
//! reads the cut volume (removed voxels transparent), adds the cut-face
//! voxels grey mode draws, and keeps each plane's shadow extents for the
//! shading pass. Static mode's surface list has a pass of its own
//! ([`list_pass`]): its voxels are listed in stream order with their
//! neighbourhoods, so the per-voxel work is the same projection and key.

use crate::axonometric_projection::FRACTION_BITS;
use crate::classification::{OpaquePlanes, SurfaceList};
use crate::control_unit::{visibility_key, KeyBand, EMPTY};
use crate::frame_plan::{Cuts, Footprint, FramePlan, Lights};
use crate::lights_and_shadows::PlaneExtents;
use crate::simd::{mask_words, opaque_mask};
use crate::volume::Volume;
use std::ops::Range;

/// One processing element's result: its key image, and for a lit frame
/// the shadow extents of each of its planes (empty otherwise).
pub(crate) struct SlabVisibility {
    pub(crate) keys: Vec<u64>,
    pub(crate) extents: Vec<PlaneExtents>,
}

/// The visibility pass over the planes of one slab of a streamed volume.
pub(crate) fn stream_pass(
    volume: &Volume,
    plan: &FramePlan,
    planes: Range<usize>,
) -> SlabVisibility {
    match (plan.footprint, plan.is_lit()) {
        (Footprint::One, false) => stream::<1, false>(volume, plan, planes),
        (Footprint::Two, false) => stream::<2, false>(volume, plan, planes),
        (Footprint::One, true) => stream::<1, true>(volume, plan, planes),
        (Footprint::Two, true) => stream::<2, true>(volume, plan, planes),
    }
}

/// The streaming visibility loop, specialised on the footprint and on
/// whether the frame is lit (cut volume, cut faces, shadow extents).
fn stream<const FOOTPRINT: usize, const LIT: bool>(
    volume: &Volume,
    plan: &FramePlan,
    planes: Range<usize>,
) -> SlabVisibility {
    let dims = volume.dims();
    let [nx, ny, _] = dims;
    let projection = &plan.projection;
    let step_x = projection.step[0];
    let words = mask_words(nx);
    let (cut, grey_faces) = match (LIT, &plan.cuts) {
        (true, Cuts::Active { cut, grey_faces }) => (Some(cut), *grey_faces),
        _ => (None, false),
    };
    let (need_lines, need_columns) = match (LIT, &plan.lights) {
        (true, Lights::Axis(a)) => (a.shadows_on(0), a.shadows_on(1)),
        _ => (false, false),
    };
    let proven = plan.occlusion.is_some();
    let [width, height] = plan.base_size;
    let mut keys = vec![EMPTY; width * height];
    let mut image = KeyBand::new(&mut keys, width, 0);
    let mut extents = Vec::new();
    let mut masks = OpaquePlanes::build(volume, cut, plan.threshold, plan.cpu, planes.start);
    let mut hidden = vec![0u64; words];
    // Grey mode: the cut-face voxels of the row whose grey value reaches the floor.
    let (mut faces, mut face_row, mut floor, mut scratch) =
        (Vec::new(), vec![0u64; words], vec![0u64; words], Vec::new());
    for z in planes {
        masks.advance_to(z);
        if LIT {
            if need_lines || need_columns {
                // From the cut plane's opaque masks: the extents its grey values give.
                let mut e = PlaneExtents::default();
                e.compute_from_masks(|y| masks.row(y), [nx, ny], need_lines, need_columns);
                extents.push(e);
            }
            if let (true, Some(cut)) = (grey_faces, cut) {
                cut.face_masks(z, dims, &mut faces);
                cut.cut_plane(volume.plane(z), [nx, ny], z, &mut scratch);
            }
        }
        for y in 0..ny {
            let stream_base = nx * (y + ny * z);
            if proven {
                masks.inside_block(y, &mut hidden);
            }
            let mut with_faces = false;
            if let (true, true, Some(cut)) = (LIT, grey_faces, cut) {
                let face = &faces[words * y..words * (y + 1)];
                if face.iter().any(|&f| f != 0) {
                    opaque_mask(
                        plan.cpu,
                        &scratch[nx * y..nx * (y + 1)],
                        cut.grey_floor,
                        &mut floor,
                    );
                    for ((d, &f), &g) in face_row.iter_mut().zip(face).zip(&floor) {
                        *d = f & g;
                    }
                    with_faces = true;
                }
            }
            // The incremental projection's position of voxel (0, y, z): the
            // adders' running sums are exact integers, so this equals them.
            let line_start = projection.at(0, y, z);
            for (word, (&opaque, &hidden)) in masks.row(y).iter().zip(&hidden).enumerate() {
                let mut bits = opaque & !hidden;
                if LIT && with_faces {
                    bits |= face_row[word];
                }
                while bits != 0 {
                    let x = word * 64 + bits.trailing_zeros() as usize;
                    bits &= bits - 1;
                    let xi = x as i64;
                    let key = visibility_key(line_start[2] + step_x[2] * xi, stream_base + x);
                    image.splat::<FOOTPRINT>(
                        line_start[0] + step_x[0] * xi,
                        line_start[1] + step_x[1] * xi,
                        key,
                    );
                }
            }
        }
    }
    SlabVisibility { keys, extents }
}

/// The visibility pass over static mode's surface list for one band of
/// image rows (`keys`, whole rows from `first_row`): every listed voxel
/// whose footprint meets the band offers its key there. The same keys as
/// streaming, with the list place in place of the stream index (the list is
/// in stream order, so every comparison comes out the same). The proof is
/// tested on the listed nearer neighbours directly.
pub(crate) fn list_pass(list: &SurfaceList, plan: &FramePlan, first_row: usize, keys: &mut [u64]) {
    let band = KeyBand::new(keys, plan.base_size[0], first_row);
    match plan.footprint {
        Footprint::One => listed::<1>(list, plan, band),
        Footprint::Two => listed::<2>(list, plan, band),
    }
}

fn listed<const FOOTPRINT: usize>(list: &SurfaceList, plan: &FramePlan, mut band: KeyBand<'_>) {
    let hidden_by = plan.occlusion.as_ref().map_or(u32::MAX, |o| o.mask());
    let p = &plan.projection;
    let [step_x, step_y, step_z] = p.step;
    // The fixed-point Y a voxel may have and still reach the band (one
    // pixel of margin each side covers either footprint).
    let low = (band.first_row as i64 - 1) << FRACTION_BITS;
    let high = (band.first_row + band.rows + 1) as i64 * (1 << FRACTION_BITS);
    // The list is in stream order, scanline by scanline: the position of
    // each scanline's voxel 0 is computed once, and each voxel's is that
    // plus x steps of x — the adders' exact integers, as
    // `AxonometricProjection::at` gives them.
    let mut k = 0;
    for &[y, z, end] in &list.scanlines {
        let (start, end) = (k, end as usize);
        k = end;
        let (y, z) = (y as i64, z as i64);
        let line_start = [0, 1, 2].map(|i| p.origin[i] + step_y[i] * y + step_z[i] * z);
        // Along a scanline Y is linear in x: only the voxels of an interval
        // of x can reach the band; the entries are in x order.
        let Some((x_min, x_max)) = band_interval(line_start[1], step_x[1], low, high) else {
            continue;
        };
        let entries = &list.packed[start..end];
        let x_of = |e: &u64| (e & 0xFFFF_FFFF) as i64;
        let (Some(head), Some(tail)) = (entries.first(), entries.last()) else {
            continue;
        };
        if x_of(tail) < x_min || x_of(head) > x_max {
            continue; // the whole scanline misses the band
        }
        // Most scanlines lie wholly in one band: search only the others.
        let first = match x_of(head) >= x_min {
            true => 0,
            false => entries.partition_point(|e| x_of(e) < x_min),
        };
        let last = match x_of(tail) <= x_max {
            true => entries.len(),
            false => entries.partition_point(|e| x_of(e) <= x_max),
        };
        for (place, &entry) in (start + first..).zip(&entries[first..last.max(first)]) {
            if (entry >> 32) as u32 & hidden_by == hidden_by {
                continue; // its nearer neighbours are all opaque
            }
            let x = x_of(&entry);
            let at = [0, 1, 2].map(|i| line_start[i] + step_x[i] * x);
            band.splat::<FOOTPRINT>(at[0], at[1], visibility_key(at[2], place));
        }
    }
}

/// The x (a superset, never fewer) for which `start + step · x` lies in
/// `low..high`, or `None` if no x does.
fn band_interval(start: i64, step: i64, low: i64, high: i64) -> Option<(i64, i64)> {
    if step == 0 {
        return (low..high).contains(&start).then_some((i64::MIN, i64::MAX));
    }
    // start + step·x ∈ [low, high)  ⇔  x between (low − start)/step and (high − start)/step.
    let (a, b) = (
        (low - start).div_euclid(step),
        (high - start).div_euclid(step),
    );
    let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
    Some((lo - 1, hi + 1))
}

/// The visibility pass over `planes` of a streamed volume, a slab of them
/// per thread: each slab's key image, and the planes' shadow extents in
/// plane order (empty for a frame without x or y shadows).
pub(crate) fn stream_keys(
    volume: &Volume,
    plan: &FramePlan,
    planes: Range<usize>,
) -> (Vec<Vec<u64>>, Vec<PlaneExtents>) {
    let slabs: Vec<Range<usize>> =
        crate::processing_elements::slab_ranges(planes.len(), plan.threads)
            .into_iter()
            .map(|r| planes.start + r.start..planes.start + r.end)
            .collect();
    let slabs = crate::processing_elements::map(plan.threads, &slabs, |planes| {
        stream_pass(volume, plan, planes)
    });
    let mut extents = Vec::new();
    let keys = slabs
        .into_iter()
        .map(|s| {
            // Slabs are contiguous: their extents concatenate, one per plane.
            extents.extend(s.extents);
            s.keys
        })
        .collect();
    (keys, extents)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_band_interval_holds_every_x_that_reaches_the_band() {
        let (low, high) = (-100, 900);
        for (start, step) in [(0i64, 3i64), (1000, -7), (-500, 11), (42, 0), (5, 1 << 16)] {
            let interval = band_interval(start, step, low, high);
            for x in -2000..2000 {
                if (low..high).contains(&(start + step * x)) {
                    let (a, b) = interval.expect("an x reaches the band");
                    assert!(a <= x && x <= b, "{start} {step}: x {x} outside {a}..={b}");
                }
            }
        }
        assert_eq!(band_interval(5000, 0, 0, 10), None);
        // A steep scanline reaches a narrow band over few x.
        let (a, b) = band_interval(0, 1 << 16, 10 << 16, 12 << 16).unwrap();
        assert!(b - a <= 4, "{a}..={b}");
    }
}
