//! Pre-integrated compositing against a reference computed here, not by
//! the pipeline: the emission–absorption integral of the analytic field
//! sampled finely along each output pixel's ray; and the equivalences
//! every stage keeps (threads, CPU levels, static = streaming).

use crate::classified_volume::TranslucentVolume;
use crate::frame_plan::{plan, Blend, Compositing, Integration, RenderSettings};
use crate::lighting::LightingModel;
use crate::render::render;
use crate::simd::CpuLevel;
use crate::transfer_function::{ColourMap, TransferFunction};
use crate::volume::Volume;

/// A Gaussian blob off the grid: grey 230 at its centre, σ 7 voxels, in a
/// 48³ grid (the centre between voxels on every axis).
const CENTRE: [f64; 3] = [23.3, 24.6, 23.8];
const SIGMA: f64 = 7.0;
const N: usize = 48;

fn blob_at(q: [f64; 3]) -> f64 {
    let r2: f64 = (0..3).map(|c| (q[c] - CENTRE[c]).powi(2)).sum();
    230.0 * (-r2 / (2.0 * SIGMA * SIGMA)).exp()
}

fn blob() -> Volume {
    Volume::from_fn([N; 3], [1.0; 3], |x, y, z| {
        blob_at([x as f64, y as f64, z as f64]).round() as u8
    })
    .unwrap()
}

/// An iso-shell: opacity 0 at grey 120 up to 0.9 at 124 and back to 0 at
/// 128, so both crossings of the shell show.
fn steep(g: f64) -> f64 {
    (0.9 * (1.0 - (g - 124.0).abs() / 4.0)).max(0.0)
}

fn settings(integration: Integration, zoom: f64, degrees: [f64; 3]) -> RenderSettings {
    RenderSettings {
        blend: Blend::Composite(Compositing {
            transfer: TransferFunction {
                opacity: TransferFunction::parse_opacity("0:0,120:0,124:0.9,128:0,255:0").unwrap(),
                colour: ColourMap::parse("grey").unwrap(),
                ..TransferFunction::default()
            },
            // Every sample counts: the reference does not stop.
            termination: 1.0,
            integration,
            ..Compositing::default()
        }),
        // Unshaded: the colour is the grey value's.
        lighting: LightingModel {
            ambient: 1.0,
            diffuse: 0.0,
            specular: 0.0,
            ..LightingModel::default()
        },
        rotation_degrees: degrees,
        zoom: Some(zoom),
        image_size: [160, 160],
        threads: 2,
        ..RenderSettings::default()
    }
}

/// PSNR (dB) of the frame against the emission–absorption integral of the
/// analytic blob along each pixel's ray, sampled every 1/50 voxel.
fn psnr(integration: Integration, zoom: f64, degrees: [f64; 3]) -> f64 {
    let volume = blob();
    let s = settings(integration, zoom, degrees);
    let frame = render(&volume, &s).unwrap();
    let p = plan(&volume, &s).unwrap();
    let [w, h] = p.image_size;
    let step = 0.02;
    let mut squared = 0.0;
    for y in 0..h {
        for x in 0..w {
            let (origin, per_mm) = crate::test_support::pixel_ray(&p, x, y);
            let at = |t: f64| -> [f64; 3] { std::array::from_fn(|c| origin[c] + t * per_mm[c]) };
            // Only where the ray passes within 8.5 voxels of the centre
            // (grey ≥ 120 lies within 7.8): the chord about its nearest point.
            let (start, end) = (at(0.0), at(1.0));
            let d: [f64; 3] = std::array::from_fn(|c| end[c] - start[c]);
            let dd: f64 = d.iter().map(|x| x * x).sum();
            let nearest = (0..3).map(|c| (CENTRE[c] - start[c]) * d[c]).sum::<f64>() / dd;
            let miss: f64 = (0..3)
                .map(|c| (start[c] + nearest * d[c] - CENTRE[c]).powi(2))
                .sum();
            let (mut colour, mut opacity) = (0.0, 0.0);
            let half = (8.5f64.powi(2) - miss).max(0.0).sqrt() / dd.sqrt();
            let mut t = nearest - half;
            while t < nearest + half {
                let g = blob_at(at(t));
                let alpha = 1.0 - (1.0 - steep(g)).powf(step);
                colour += (1.0 - opacity) * alpha * g / 255.0;
                opacity += (1.0 - opacity) * alpha;
                t += step;
            }
            let want = 255.0 * colour;
            let got = frame.image.pixels[x + w * y] as f64;
            squared += (got - want).powi(2);
        }
    }
    let mse = squared / (w * h) as f64;
    10.0 * (255.0f64 * 255.0 / mse).log10()
}

/// From every view, at zoom 1 and magnified 3× (an intermediate image of
/// 3 × 3 pixels a voxel), the frame is within 38 dB of the integral;
/// pre-classification misses the thin shell's crossings.
#[test]
fn a_steep_ramp_matches_the_integral_at_every_view() {
    for degrees in [[0.0, 0.0, 0.0], [0.0, 30.0, 0.0], [45.0, 45.0, 0.0]] {
        for zoom in [1.0, 3.0] {
            let pre_integrated = psnr(Integration::PreIntegrated, zoom, degrees);
            let pre_classified = psnr(Integration::PreClassified, zoom, degrees);
            eprintln!(
                "zoom {zoom} view {degrees:?}: pre-integrated {pre_integrated:.1} dB, pre-classified {pre_classified:.1} dB"
            );
            assert!(
                pre_integrated >= 38.0 && pre_integrated > pre_classified + 3.0,
                "zoom {zoom} view {degrees:?}: {pre_integrated:.1} dB (pre-classified {pre_classified:.1})"
            );
        }
    }
}

#[test]
fn threads_cpu_levels_and_static_mode_give_the_same_bytes() {
    let volume = blob();
    // Grey and unshaded; colour, shaded, with a gradient factor.
    let coloured = Blend::Composite(Compositing {
        transfer: TransferFunction {
            opacity: TransferFunction::parse_opacity("0:0,100:0,130:0.6,255:0.8").unwrap(),
            colour: ColourMap::parse("bone").unwrap(),
            gradient: Some(TransferFunction::parse_gradient("0:0,4:0.2,20:1").unwrap()),
        },
        integration: Integration::PreIntegrated,
        ..Compositing::default()
    });
    let views = [[0.0, 0.0, 0.0], [20.0, 35.0, 0.0], [0.0, 80.0, 10.0]];
    for (degrees, lit) in views.into_iter().flat_map(|d| [(d, false), (d, true)]) {
        let plain = settings(Integration::PreIntegrated, 2.0, degrees);
        let s = RenderSettings {
            lighting: if lit {
                LightingModel::default()
            } else {
                plain.lighting
            },
            blend: if lit { coloured } else { plain.blend },
            threads: 1,
            cpu: Some(CpuLevel::Scalar),
            ..plain
        };
        let one = render(&volume, &s).unwrap();
        for threads in [2, 3, 7] {
            for cpu in CpuLevel::available() {
                let other = RenderSettings {
                    threads,
                    cpu: Some(cpu),
                    ..s
                };
                let frame = render(&volume, &other).unwrap();
                assert!(
                    frame.image.pixels == one.image.pixels && frame.colour == one.colour,
                    "{threads} threads at {cpu:?}, view {degrees:?}"
                );
            }
        }
        let prepared = TranslucentVolume::prepare(&volume, &s).unwrap();
        let frame = prepared.render(&s).unwrap();
        assert!(
            frame.image.pixels == one.image.pixels && frame.colour == one.colour,
            "static, view {degrees:?}"
        );
        assert!(one.image.pixels.iter().any(|&p| p > 40), "something drawn");
    }
}
