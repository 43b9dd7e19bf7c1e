//! Magnified projections against a reference computed here, not by the
//! pipeline: a ray caster's, the largest (smallest) value along each
//! output pixel's ray of the trilinear interpolation of the same voxels,
//! sampled every 1/10 voxel; and the equivalences the dense pass keeps
//! (threads; the elements' merge is `sort_last`'s test).

use crate::frame_plan::{plan, Blend, BlendStage, RenderSettings};
use crate::image_resampling::CoveredImage;
use crate::render::{render, run, Source};
use crate::shear_warp::Reduction;
use crate::simd::CpuLevel;
use crate::transfer_function::ColourMap;
use crate::volume::Volume;

/// A thin ring off the grid: grey 220 on a circle of radius 13 voxels, a
/// Gaussian cross-section of σ 1.1 voxels, tilted, in a 48³ grid — a
/// vessel a couple of voxels wide, whose maxima lie between the voxels.
const N: usize = 48;
const CENTRE: [f64; 3] = [23.4, 24.3, 23.7];
const RADIUS: f64 = 13.0;
const SIGMA: f64 = 1.1;

fn ring_at(q: [f64; 3]) -> f64 {
    // The ring's plane has normal (0.3, 0.2, 1) normalised.
    let n = {
        let v: [f64; 3] = [0.3, 0.2, 1.0];
        let l = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
        v.map(|x| x / l.sqrt())
    };
    let d: [f64; 3] = std::array::from_fn(|c| q[c] - CENTRE[c]);
    let along = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
    let within = (d.iter().map(|x| x * x).sum::<f64>() - along * along)
        .max(0.0)
        .sqrt();
    let r2 = (within - RADIUS).powi(2) + along * along;
    220.0 * (-r2 / (2.0 * SIGMA * SIGMA)).exp()
}

fn ring(dark: bool) -> Volume {
    Volume::from_fn([N; 3], [1.0; 3], |x, y, z| {
        let g = ring_at([x as f64, y as f64, z as f64]);
        (if dark { 255.0 - g } else { g }).round() as u8
    })
    .unwrap()
}

fn settings(reduction: Reduction, zoom: f64, degrees: [f64; 3]) -> RenderSettings {
    RenderSettings {
        blend: Blend::Projection(reduction, ColourMap::default()),
        rotation_degrees: degrees,
        zoom: Some(zoom),
        image_size: [120, 120],
        threads: 2,
        ..RenderSettings::default()
    }
}

/// The trilinear interpolation of `volume` at `q` (voxel units), if `q`
/// lies within the grid.
fn trilinear(volume: &Volume, q: [f64; 3]) -> Option<f64> {
    let dims = volume.dims();
    if (0..3).any(|c| q[c] < 0.0 || q[c] > (dims[c] - 1) as f64) {
        return None;
    }
    let base = q.map(|v| (v.floor() as usize).min(N - 2));
    let t: [f64; 3] = std::array::from_fn(|c| q[c] - base[c] as f64);
    let mut sum = 0.0;
    for corner in 0..8 {
        let mut weight = 1.0;
        let mut at = base;
        for c in 0..3 {
            if (corner >> c) & 1 == 1 {
                weight *= t[c];
                at[c] += 1;
            } else {
                weight *= 1.0 - t[c];
            }
        }
        sum += weight * volume.get(at[0], at[1], at[2]).unwrap() as f64;
    }
    Some(sum)
}

/// PSNR (dB) of `frame` against a ray caster's: the largest (for MinIP,
/// smallest) trilinear value along each pixel's ray of `s`'s frame, every
/// 1/10 voxel; over the pixels whose ray meets the grid, and the frame
/// covers every one of those.
fn psnr(volume: &Volume, s: &RenderSettings, frame: &CoveredImage) -> f64 {
    let p = plan(volume, s).unwrap();
    let dark = matches!(s.blend, Blend::Projection(Reduction::Minimum, _));
    let [w, h] = p.image_size;
    let (mut squared, mut met) = (0.0, 0);
    for y in 0..h {
        for x in 0..w {
            let (origin, per_mm) = crate::test_support::pixel_ray(&p, x, y);
            let at = |t: f64| -> [f64; 3] { std::array::from_fn(|c| origin[c] + t * per_mm[c]) };
            let (start, end) = (at(0.0), at(1.0));
            let d: [f64; 3] = std::array::from_fn(|c| end[c] - start[c]);
            let dd: f64 = d.iter().map(|x| x * x).sum();
            // The chord of the ray within the grid (slabs along each axis).
            let (mut low, mut high) = (f64::NEG_INFINITY, f64::INFINITY);
            for c in 0..3 {
                if d[c].abs() > 1e-12 {
                    let (a, b) = ((0.0 - start[c]) / d[c], ((N - 1) as f64 - start[c]) / d[c]);
                    (low, high) = (low.max(a.min(b)), high.min(a.max(b)));
                } else if !(0.0..=(N - 1) as f64).contains(&start[c]) {
                    (low, high) = (1.0, 0.0);
                }
            }
            let step = 0.1 / dd.sqrt();
            let mut best: Option<f64> = None;
            let mut t = low;
            while t <= high {
                if let Some(v) = trilinear(volume, at(t)) {
                    best = Some(match best {
                        None => v,
                        Some(b) if dark => b.min(v),
                        Some(b) => b.max(v),
                    });
                }
                t += step;
            }
            // A ray that grazes a corner of the grid: the frame's one-half
            // rule of the taps may or may not take it.
            let i = x + w * y;
            let Some(want) = best else { continue };
            if !frame.covered[i] {
                continue;
            }
            squared += (frame.pixels[i] as f64 - want).powi(2);
            met += 1;
        }
    }
    assert!(met > w * h / 3, "{met} pixels meet the grid");
    let mse = squared / met as f64;
    10.0 * (255.0f64 * 255.0 / mse).log10()
}

/// The frame of `s` with the intermediate image at one pixel a voxel
/// (what a magnified projection was before it took the output's density).
fn at_one_pixel_a_voxel(volume: &Volume, s: &RenderSettings) -> CoveredImage {
    let mut p = plan(volume, s).unwrap();
    let BlendStage::Projection(pp) = &mut p.blend else {
        panic!("a projection plan")
    };
    pp.density = 1;
    run(&p, Source::Stream(volume)).image
}

/// Magnified 2.5 and 4.5 times, from three views, MIP of the thin ring and
/// MinIP of its negative are within 36 dB of a ray caster's, and more than
/// 3 dB nearer it than the voxel-sized intermediate image.
#[test]
fn magnified_projections_take_the_fields_extremes_between_the_voxels() {
    for reduction in [Reduction::Maximum, Reduction::Minimum] {
        let volume = ring(reduction == Reduction::Minimum);
        for degrees in [[0.0, 0.0, 0.0], [0.0, 30.0, 0.0], [45.0, 45.0, 0.0]] {
            for zoom in [2.5, 4.5] {
                let s = settings(reduction, zoom, degrees);
                let BlendStage::Projection(pp) = &plan(&volume, &s).unwrap().blend else {
                    panic!("a projection plan")
                };
                assert!(pp.density >= 2, "zoom {zoom}: density {}", pp.density);
                let dense = psnr(&volume, &s, &render(&volume, &s).unwrap().image);
                let coarse = psnr(&volume, &s, &at_one_pixel_a_voxel(&volume, &s));
                eprintln!(
                    "{} zoom {zoom} view {degrees:?}: density {} {dense:.1} dB, one pixel a voxel {coarse:.1} dB",
                    reduction.name(),
                    pp.density
                );
                assert!(
                    dense >= 36.0 && dense > coarse + 3.0,
                    "{} zoom {zoom} view {degrees:?}: {dense:.1} dB (one pixel a voxel {coarse:.1})",
                    reduction.name()
                );
            }
        }
    }
}

/// The dense pass gives the scalar build's bytes on any thread count and
/// at every CPU level, for every reduction and every principal axis.
#[test]
fn dense_projections_are_the_same_bytes_on_any_thread_count_and_cpu_level() {
    let volume = ring(false);
    for reduction in Reduction::ALL {
        for degrees in [[10.0, 5.0, 0.0], [0.0, 80.0, 10.0], [75.0, 0.0, 20.0]] {
            let s = RenderSettings {
                image_size: [90, 70],
                threads: 1,
                cpu: Some(CpuLevel::Scalar),
                ..settings(*reduction, 3.5, degrees)
            };
            let one = render(&volume, &s).unwrap();
            for threads in [1, 2, 3, 7] {
                for cpu in CpuLevel::available() {
                    let s = RenderSettings {
                        threads,
                        cpu: Some(cpu),
                        ..s
                    };
                    let many = render(&volume, &s).unwrap();
                    assert_eq!(
                        one.image, many.image,
                        "{reduction:?} {degrees:?} {threads} threads at {cpu:?}"
                    );
                }
            }
        }
    }
}
