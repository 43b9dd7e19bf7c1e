use super::*;
use crate::frame_plan::{Blend, Compositing, RenderSettings, Shading};
use crate::gradient_calculator::{CENTRAL, CUBIC, SIDES};
use crate::lighting::LightingModel;
use crate::plane_interpolator::Interpolation;
use crate::processing_elements::slab_ranges;
use crate::projection::*;
use crate::render::render;
use crate::runs::*;
use crate::shear_warp::*;
use crate::test_support::SplitMix64;
use crate::transfer_function::{ColourMap, TransferFunction};
use crate::translucent_classification::*;
use crate::warp::*;

/// Smooth random values: a few random blobs summed, 0..=255.
fn smooth_volume(dims: [usize; 3], spacing: [f64; 3], seed: u64) -> Volume {
    let mut rng = SplitMix64(seed);
    let blobs: Vec<([f64; 3], f64, f64)> = (0..6)
        .map(|_| {
            let c = [0, 1, 2].map(|k| rng.next_f64() * dims[k] as f64);
            (c, 3.0 + 6.0 * rng.next_f64(), 80.0 + 120.0 * rng.next_f64())
        })
        .collect();
    Volume::from_fn(dims, spacing, |x, y, z| {
        let p = [x as f64, y as f64, z as f64];
        let v: f64 = blobs
            .iter()
            .map(|(c, r, h)| {
                let d2: f64 = (0..3).map(|k| (p[k] - c[k]).powi(2)).sum();
                h * (-d2 / (2.0 * r * r)).exp()
            })
            .sum();
        v.round().clamp(0.0, 255.0) as u8
    })
    .unwrap()
}

fn unshaded() -> LightingModel {
    LightingModel {
        ambient: 1.0,
        diffuse: 0.0,
        specular: 0.0,
        ..LightingModel::default()
    }
}

fn composite_settings(transfer: TransferFunction, termination: f32) -> RenderSettings {
    RenderSettings {
        blend: Blend::Composite(Compositing {
            transfer,
            termination,
            background: [0; 3],
            ..Compositing::default()
        }),
        lighting: unshaded(),
        interpolation: Interpolation::None,
        ..RenderSettings::default()
    }
}

fn ramp(text: &str) -> TransferFunction {
    TransferFunction {
        opacity: TransferFunction::parse_opacity(text).unwrap(),
        ..TransferFunction::default()
    }
}

#[test]
fn at_rotation_zero_unshaded_composite_is_each_columns_front_to_back_over() {
    let dims = [40, 32, 24];
    let volume = smooth_volume(dims, [1.0; 3], 7);
    let transfer = ramp("20:0,120:0.3,255:0.9");
    let s = RenderSettings {
        image_size: [40, 32],
        zoom: Some(1.0),
        ..composite_settings(transfer, 1.0)
    };
    let frame = render(&volume, &s).unwrap();
    assert!(frame.colour.is_none(), "grey stays grey");
    let mut worst = 0i32;
    let mut lit = 0;
    for y in 0..32 {
        for x in 0..40 {
            // Double precision, nearest plane (z = 0) first.
            let (mut c, mut a) = (0f64, 0f64);
            for z in 0..24 {
                let v = volume.get(x, y, z).unwrap() as f64;
                let alpha = transfer.opacity.at(v as f32) as f64;
                c += (1.0 - a) * alpha * v / 255.0;
                a += (1.0 - a) * alpha;
            }
            let want = (c * 255.0).round() as i32;
            let got = frame.image.pixels[y * 40 + x] as i32;
            worst = worst.max((got - want).abs());
            lit += (want > 20) as usize;
        }
    }
    assert!(worst <= 2, "worst {worst} grey levels");
    assert!(lit > 100, "the volume shows: {lit} pixels");
}

#[test]
fn at_rotation_zero_mip_is_the_column_maximum_and_minip_the_minimum() {
    let dims = [36, 30, 20];
    let volume = smooth_volume(dims, [1.0; 3], 11);
    for (blend, pick) in [
        (
            Blend::Projection(Reduction::Maximum, ColourMap::default()),
            true,
        ),
        (
            Blend::Projection(Reduction::Minimum, ColourMap::default()),
            false,
        ),
    ] {
        let s = RenderSettings {
            image_size: [36, 30],
            zoom: Some(1.0),
            blend,
            ..RenderSettings::default()
        };
        let frame = render(&volume, &s).unwrap();
        for y in 0..30 {
            for x in 0..36 {
                let column = (0..20).map(|z| volume.get(x, y, z).unwrap());
                let want = if pick { column.max() } else { column.min() }.unwrap();
                assert_eq!(frame.image.pixels[y * 36 + x], want, "({x}, {y}) {blend:?}");
                assert!(frame.image.covered[y * 36 + x]);
            }
        }
    }
}

/// Issue 35 (9): the average intensity projection at rotation 0 is each
/// column's mean, computed here in double precision, on every thread count
/// and CPU level.
#[test]
fn at_rotation_zero_the_average_is_the_column_mean() {
    let dims = [36, 30, 20];
    let mut rng = SplitMix64(5);
    let volume = Volume::from_fn(dims, [1.0; 3], |_, _, _| (rng.next_u64() % 256) as u8).unwrap();
    let mut frames = Vec::new();
    for (threads, cpu) in [
        (1, None),
        (3, None),
        (2, Some(crate::simd::CpuLevel::Scalar)),
    ] {
        let s = RenderSettings {
            image_size: [36, 30],
            zoom: Some(1.0),
            blend: Blend::Projection(Reduction::Average, ColourMap::default()),
            threads,
            cpu,
            ..RenderSettings::default()
        };
        let frame = render(&volume, &s).unwrap();
        for y in 0..30 {
            for x in 0..36 {
                let sum: f64 = (0..20).map(|z| volume.get(x, y, z).unwrap() as f64).sum();
                let want = (sum / 20.0).round() as u8;
                assert_eq!(frame.image.pixels[y * 36 + x], want, "({x}, {y})");
                assert!(frame.image.covered[y * 36 + x]);
            }
        }
        frames.push(frame.image);
    }
    assert!(frames.windows(2).all(|w| w[0] == w[1]));
}

/// An independent reading of the module's definitions in double
/// precision: each intermediate ray takes plane k at in-plane position
/// (u − offset_a(k), v − offset_b(k)), four taps, front to back, from the
/// transfer function itself; then the warp.
fn reference_composite(volume: &Volume, s: &RenderSettings) -> Vec<u8> {
    let plan = crate::frame_plan::plan(volume, s).unwrap();
    let BlendStage::Composite(c) = &plan.blend else {
        panic!("a composite plan")
    };
    let sw = c.shear_warp;
    let Blend::Composite(settings) = s.blend else {
        unreachable!()
    };
    let tf = settings.transfer;
    let dims = volume.dims();
    let (np, na, nb) = (dims[sw.principal], dims[sw.a], dims[sw.b]);
    let [iw, ih] = sw.size;
    let exponent = sw.sample_mm;
    let voxel = |a: isize, b: isize, k: usize| -> Option<f64> {
        if a < 0 || b < 0 || a >= na as isize || b >= nb as isize {
            return None;
        }
        let mut p = [0usize; 3];
        p[sw.a] = a as usize;
        p[sw.b] = b as usize;
        p[sw.principal] = k;
        Some(volume.get(p[0], p[1], p[2]).unwrap() as f64)
    };
    let mut intermediate = vec![[0f64; 2]; iw * ih];
    for v in 0..ih {
        for u in 0..iw {
            let (mut c, mut a) = (0f64, 0f64);
            let order: Vec<usize> = if sw.forward {
                (0..np).collect()
            } else {
                (0..np).rev().collect()
            };
            for k in order {
                let oa = sw.offset[0] - sw.shear[0] * k as f64;
                let ob = sw.offset[1] - sw.shear[1] * k as f64;
                let (pa, pb) = (u as f64 - oa, v as f64 - ob);
                let (a0, b0) = (pa.floor(), pb.floor());
                let (fa, fb) = (pa - a0, pb - b0);
                let (mut sc, mut sa) = (0f64, 0f64);
                for (da, db, w) in [
                    (0, 0, (1.0 - fa) * (1.0 - fb)),
                    (1, 0, fa * (1.0 - fb)),
                    (0, 1, (1.0 - fa) * fb),
                    (1, 1, fa * fb),
                ] {
                    if let Some(g) = voxel(a0 as isize + da, b0 as isize + db, k) {
                        let alpha0 = tf.opacity.at(g as f32) as f64;
                        let alpha = 1.0 - (1.0 - alpha0).powf(exponent);
                        sc += w * alpha * g / 255.0;
                        sa += w * alpha;
                    }
                }
                c += (1.0 - a) * sc;
                a += (1.0 - a) * sa;
            }
            intermediate[v * iw + u] = [c, a];
        }
    }
    let [w, h] = s.image_size;
    let m = sw.to_intermediate;
    let mut out = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            let u = m[0][0] * px + m[0][1] * py + m[0][2];
            let v = m[1][0] * px + m[1][1] * py + m[1][2];
            let (u0, v0) = (u.floor(), v.floor());
            let (fu, fv) = (u - u0, v - v0);
            let mut c = 0.0;
            for (du, dv, wt) in [
                (0, 0, (1.0 - fu) * (1.0 - fv)),
                (1, 0, fu * (1.0 - fv)),
                (0, 1, (1.0 - fu) * fv),
                (1, 1, fu * fv),
            ] {
                let (uu, vv) = (u0 as isize + du, v0 as isize + dv);
                if uu >= 0 && vv >= 0 && (uu as usize) < iw && (vv as usize) < ih {
                    c += wt * intermediate[vv as usize * iw + uu as usize][0];
                }
            }
            out[y * w + x] = (c * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    out
}

#[test]
fn rotated_composites_equal_a_double_precision_reading_of_the_same_samples() {
    let volume = smooth_volume([30, 26, 22], [1.0, 1.2, 1.5], 3);
    for rotation in [
        [20.0, 35.0, 0.0],
        [-60.0, 10.0, 30.0],
        [90.0, 0.0, 0.0],
        [10.0, 100.0, -20.0],
    ] {
        let s = RenderSettings {
            rotation_degrees: rotation,
            image_size: [64, 56],
            ..composite_settings(ramp("30:0,150:0.25,255:0.8"), 1.0)
        };
        let frame = render(&volume, &s).unwrap();
        let want = reference_composite(&volume, &s);
        let worst = frame
            .image
            .pixels
            .iter()
            .zip(&want)
            .map(|(a, b)| (*a as i32 - *b as i32).abs())
            .max()
            .unwrap();
        assert!(worst <= 2, "{rotation:?}: worst {worst}");
        assert!(
            want.iter().filter(|&&p| p > 10).count() > 200,
            "{rotation:?}: something shows"
        );
    }
}

/// An independent reading of a projection in double precision: each
/// intermediate ray takes plane k's bilinear sample at (u − offset_a(k),
/// v − offset_b(k)) — its inside taps' weighted mean, none if they weigh
/// under one half — and keeps the largest (or smallest); then the warp's
/// bilinear mean of the intermediate samples met, under the same rule.
fn reference_projection(volume: &Volume, s: &RenderSettings, maximum: bool) -> Vec<Option<u8>> {
    let plan = crate::frame_plan::plan(volume, s).unwrap();
    let BlendStage::Projection(p) = &plan.blend else {
        panic!("a projection plan")
    };
    let sw = p.shear_warp;
    // A magnified frame's intermediate image has m pixels a voxel.
    let m = p.density as f64;
    let dims = volume.dims();
    let (np, na, nb) = (dims[sw.principal], dims[sw.a], dims[sw.b]);
    let [iw, ih] = [0, 1].map(|i| (sw.size[i] - 1) * p.density + 1);
    // The weighted mean of the taps inside, if they weigh at least a half.
    let mean = |taps: &mut dyn Iterator<Item = (Option<f64>, f64)>| -> Option<f64> {
        let (mut sum, mut weight) = (0.0, 0.0);
        for (value, w) in taps {
            if let (Some(value), true) = (value, w > 0.0) {
                sum += w * value;
                weight += w;
            }
        }
        (weight >= 0.5).then(|| sum / weight)
    };
    let bilinear = |pa: f64, pb: f64, at: &dyn Fn(isize, isize) -> Option<f64>| {
        let (a0, b0) = (pa.floor(), pb.floor());
        let (fa, fb) = (pa - a0, pb - b0);
        let (a0, b0) = (a0 as isize, b0 as isize);
        mean(
            &mut [
                (at(a0, b0), (1.0 - fa) * (1.0 - fb)),
                (at(a0 + 1, b0), fa * (1.0 - fb)),
                (at(a0, b0 + 1), (1.0 - fa) * fb),
                (at(a0 + 1, b0 + 1), fa * fb),
            ]
            .into_iter(),
        )
    };
    let mut intermediate = vec![None::<f64>; iw * ih];
    for v in 0..ih {
        for u in 0..iw {
            for k in 0..np {
                let voxel = |a: isize, b: isize| -> Option<f64> {
                    if a < 0 || b < 0 || a >= na as isize || b >= nb as isize {
                        return None;
                    }
                    let mut q = [0usize; 3];
                    (q[sw.a], q[sw.b], q[sw.principal]) = (a as usize, b as usize, k);
                    Some(volume.get(q[0], q[1], q[2]).unwrap() as f64)
                };
                let pa = u as f64 / m - (sw.offset[0] - sw.shear[0] * k as f64);
                let pb = v as f64 / m - (sw.offset[1] - sw.shear[1] * k as f64);
                if let Some(sample) = bilinear(pa, pb, &voxel) {
                    let best = &mut intermediate[v * iw + u];
                    let better = best.is_none_or(|b| if maximum { sample > b } else { sample < b });
                    if better {
                        *best = Some(sample);
                    }
                }
            }
        }
    }
    let [w, h] = s.image_size;
    let t = sw.to_intermediate.map(|row| row.map(|x| x * m));
    let mut out = vec![None; w * h];
    for y in 0..h {
        for x in 0..w {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            let u = t[0][0] * px + t[0][1] * py + t[0][2];
            let v = t[1][0] * px + t[1][1] * py + t[1][2];
            let at = |u: isize, v: isize| -> Option<f64> {
                if u < 0 || v < 0 || u >= iw as isize || v >= ih as isize {
                    return None;
                }
                intermediate[v as usize * iw + u as usize]
            };
            out[y * w + x] = bilinear(u, v, &at).map(|g| g.round().clamp(0.0, 255.0) as u8);
        }
    }
    out
}

#[test]
fn rotated_projections_equal_a_double_precision_reading_of_the_same_samples() {
    let volume = smooth_volume([30, 26, 22], [1.0, 1.2, 1.5], 8);
    let mut principals = std::collections::BTreeSet::new();
    let mut densities = std::collections::BTreeSet::new();
    for rotation in [
        [20.0, 35.0, 0.0],
        [-60.0, 10.0, 30.0],
        [90.0, 0.0, 0.0],
        [10.0, 100.0, -20.0],
        [-15.0, -80.0, 40.0],
        [10.0, -15.0, 5.0],
    ] {
        for (blend, maximum) in [
            (
                Blend::Projection(Reduction::Maximum, ColourMap::default()),
                true,
            ),
            (
                Blend::Projection(Reduction::Minimum, ColourMap::default()),
                false,
            ),
        ] {
            // Fitted (one intermediate pixel a voxel) and magnified (the
            // intermediate image at 2 and 3 pixels a voxel).
            for (threads, zoom) in [(1, None), (2, None), (2, Some(2.2)), (1, Some(3.4))] {
                let s = RenderSettings {
                    rotation_degrees: rotation,
                    image_size: [64, 56],
                    zoom,
                    blend,
                    threads,
                    ..RenderSettings::default()
                };
                let plan = crate::frame_plan::plan(&volume, &s).unwrap();
                let BlendStage::Projection(p) = &plan.blend else {
                    panic!("a projection plan")
                };
                principals.insert(p.shear_warp.principal);
                densities.insert(p.density);
                let frame = render(&volume, &s).unwrap();
                let want = reference_projection(&volume, &s, maximum);
                // f32 against f64: a grey level apart at most, but where a
                // tap's weight sum sits on the one-half rule's edge.
                let (mut far, mut shown) = (0, 0);
                for (i, want) in want.iter().enumerate() {
                    let got = frame.image.covered[i].then_some(frame.image.pixels[i]);
                    shown += want.is_some_and(|g| g > 10) as usize;
                    match (got, want) {
                        (Some(a), Some(b)) if a.abs_diff(*b) <= 1 => {}
                        (None, None) => {}
                        _ => far += 1,
                    }
                }
                assert!(far <= 6, "{rotation:?} {blend:?}: {far} pixels apart");
                assert!(shown > 500, "{rotation:?}: {shown} pixels show");
            }
        }
    }
    assert_eq!(
        principals.len(),
        3,
        "views along every axis: {principals:?}"
    );
    assert!(densities.len() >= 3, "densities {densities:?}");
}

/// A composite frame's plan of a 12×9×7 anisotropic grid at a random
/// view, and its shear-warp.
fn random_view(rng: &mut SplitMix64, image_size: [usize; 2]) -> (crate::FramePlan, ShearWarp) {
    let s = RenderSettings {
        rotation_degrees: [0, 1, 2].map(|_| 360.0 * rng.next_f64() - 180.0),
        image_size,
        ..composite_settings(TransferFunction::default(), 1.0)
    };
    let volume = Volume::from_fn([12, 9, 7], [1.0, 0.8, 2.0], |_, _, _| 0).unwrap();
    let plan = crate::frame_plan::plan(&volume, &s).unwrap();
    let BlendStage::Composite(c) = &plan.blend else {
        unreachable!("a composite plan")
    };
    let sw = c.shear_warp;
    (plan, sw)
}

#[test]
fn the_warp_maps_each_voxel_centre_to_its_projected_pixel() {
    // Geometry, independently: a voxel's image position by the projection
    // equations, taken to the intermediate image, is the in-plane position
    // of that voxel shifted by its plane's offset.
    let mut rng = SplitMix64(5);
    for _ in 0..20 {
        let (plan, sw) = random_view(&mut rng, [100, 80]);
        let r = plan.rotation;
        for _ in 0..10 {
            let p = [12.0, 9.0, 7.0].map(|n: f64| (rng.next_f64() * (n - 1.0)).round());
            let image = [0, 1].map(|row| {
                plan.image_centre[row]
                    + plan.scale
                        * (0..3)
                            .map(|k| r[row][k] * plan.spacing[k] * (p[k] - plan.pivot[k]))
                            .sum::<f64>()
            });
            let m = sw.to_intermediate;
            let u = m[0][0] * image[0] + m[0][1] * image[1] + m[0][2];
            let v = m[1][0] * image[0] + m[1][1] * image[1] + m[1][2];
            let k = p[sw.principal];
            let want_u = p[sw.a] + sw.offset[0] - sw.shear[0] * k;
            let want_v = p[sw.b] + sw.offset[1] - sw.shear[1] * k;
            assert!(
                (u - want_u).abs() < 1e-9 && (v - want_v).abs() < 1e-9,
                "rotation {r:?} {p:?}: ({u}, {v}) against ({want_u}, {want_v})"
            );
            assert!(u >= 0.0 && v >= 0.0 && u < sw.size[0] as f64 && v < sw.size[1] as f64);
        }
    }
}

#[test]
fn a_composite_is_the_same_bytes_whatever_speeds_the_elements_were_measured_at() {
    // Speeds skewed either way move the slabs' and the bands' cuts (the
    // test below checks where); the bytes stay those of one thread.
    let volume = smooth_volume([40, 36, 30], [1.0, 1.0, 1.2], 5);
    let s = RenderSettings {
        rotation_degrees: [70.0, 20.0, 0.0],
        image_size: [80, 60],
        lighting: LightingModel::default(),
        ..composite_settings(ramp("30:0,255:0.6"), 0.99)
    };
    let one = render(&volume, &RenderSettings { threads: 1, ..s }).unwrap();
    for seconds in [[1.0, 4.0], [4.0, 1.0], [1.0, 1.0]] {
        for speeds in [&SLAB_SPEEDS, &BAND_SPEEDS] {
            speeds.forget();
            speeds.record(&[1000, 1000], &seconds);
        }
        let two = render(&volume, &RenderSettings { threads: 2, ..s }).unwrap();
        assert_eq!(one.image, two.image, "speeds {seconds:?}");
    }
}

#[test]
fn composite_and_projections_are_the_same_bytes_on_any_thread_count() {
    let volume = smooth_volume([48, 40, 36], [1.0, 1.0, 1.3], 21);
    let tf = TransferFunction {
        opacity: TransferFunction::parse_opacity("30:0,140:0.2,255:0.7").unwrap(),
        colour: ColourMap::parse("viridis").unwrap(),
        gradient: Some(TransferFunction::parse_gradient("0:0.2,15:1").unwrap()),
    };
    let shaded = RenderSettings {
        estimator: crate::GradientEstimator::Cubic,
        rotation_degrees: [25.0, -40.0, 10.0],
        image_size: [90, 70],
        lighting: LightingModel::default(),
        shading: Shading::Table {
            bits: 7,
            index: crate::shading_table::TableIndex::BlockFloatingPoint,
        },
        interpolation: Interpolation::Linear,
        ..composite_settings(tf, 0.99)
    };
    let mip = RenderSettings {
        blend: Blend::Projection(Reduction::Maximum, ColourMap::parse("hot").unwrap()),
        ..shaded
    };
    // The 5×5×5 window's slabs need two border planes each side.
    let wide = RenderSettings {
        estimator: crate::GradientEstimator::Farid5,
        ..shaded
    };
    let sides = RenderSettings {
        estimator: crate::GradientEstimator::Scharr,
        ..shaded
    };
    for s in [shaded, mip, wide, sides] {
        let one = render(&volume, &RenderSettings { threads: 1, ..s }).unwrap();
        assert!(one.colour.is_some(), "a colour map gives colour");
        for threads in [2, 7] {
            let many = render(&volume, &RenderSettings { threads, ..s }).unwrap();
            assert_eq!(one.image, many.image, "{threads} threads");
            assert_eq!(one.colour, many.colour, "{threads} threads");
        }
    }
    let (a, b) = (
        render(&volume, &shaded).unwrap(),
        render(&volume, &wide).unwrap(),
    );
    assert_ne!(a.image, b.image, "the estimator shades the composite");
}

#[test]
fn early_termination_changes_no_pixel_by_more_than_its_bound() {
    let volume = smooth_volume([40, 40, 40], [1.0; 3], 9);
    let tf = ramp("10:0,100:0.6,255:1");
    for rotation in [[0.0, 0.0, 0.0], [30.0, 50.0, 0.0]] {
        let full = RenderSettings {
            rotation_degrees: rotation,
            image_size: [80, 80],
            lighting: LightingModel::default(),
            ..composite_settings(tf, 1.0)
        };
        let exact = render(&volume, &full).unwrap();
        let early = render(
            &volume,
            &RenderSettings {
                blend: Blend::Composite(Compositing {
                    transfer: tf,
                    termination: 0.99,
                    background: [0; 3],
                    ..Compositing::default()
                }),
                ..full
            },
        )
        .unwrap();
        let worst = exact
            .image
            .pixels
            .iter()
            .zip(&early.image.pixels)
            .map(|(a, b)| (*a as i32 - *b as i32).abs())
            .max()
            .unwrap();
        // What a terminated pixel still lacks is at most (1 − 0.99) of full
        // scale, 2.55 grey levels, plus rounding.
        assert!(worst <= 3, "{rotation:?}: {worst}");
        // And termination does stop rays: at 0.5 many pixels lose much more.
        let half = render(
            &volume,
            &RenderSettings {
                blend: Blend::Composite(Compositing {
                    transfer: tf,
                    termination: 0.5,
                    background: [0; 3],
                    ..Compositing::default()
                }),
                ..full
            },
        )
        .unwrap();
        let changed = exact
            .image
            .pixels
            .iter()
            .zip(&half.image.pixels)
            .filter(|(a, b)| (**a as i32 - **b as i32).abs() > 3)
            .count();
        assert!(
            changed > 100,
            "{rotation:?}: {changed} pixels stopped early"
        );
    }
}

#[test]
fn opacity_is_corrected_for_the_sample_distance() {
    // The same slab sampled on planes 1 mm and 0.5 mm apart composites to
    // nearly the same opacity: each finer sample is corrected down.
    let coarse = Volume::from_fn([24, 24, 12], [1.0; 3], |_, _, z| {
        if (3..9).contains(&z) {
            150
        } else {
            0
        }
    })
    .unwrap();
    let fine = Volume::from_fn([24, 24, 24], [1.0, 1.0, 0.5], |_, _, z| {
        if (6..18).contains(&z) {
            150
        } else {
            0
        }
    })
    .unwrap();
    let tf = ramp("100:0,150:0.2,255:0.2");
    let s = RenderSettings {
        image_size: [24, 24],
        zoom: Some(1.0),
        ..composite_settings(tf, 1.0)
    };
    let a = render(&coarse, &s).unwrap().image.pixels[12 * 24 + 12] as i32;
    let b = render(&fine, &s).unwrap().image.pixels[12 * 24 + 12] as i32;
    // Six samples of 0.2 against twelve corrected ones: 1 − 0.8⁶ of 150.
    let want = (150.0 * (1.0 - 0.8f64.powi(6))).round() as i32;
    assert!(
        (a - want).abs() <= 1 && (b - want).abs() <= 2,
        "{a} {b} against {want}"
    );
}

#[test]
fn in_a_mip_of_the_vessel_phantom_the_vessels_are_the_brightest_pixels() {
    let phantom = crate::voxeliser::vessel_phantom([96, 96, 80], 4, 2).unwrap();
    // The vessels in tissue alone: the phantom with its bone block (and
    // anything else below vessel grey) no brighter than tissue (≤ 105).
    let vessels_only = Volume::from_fn([96, 96, 80], [1.0; 3], |x, y, z| {
        let v = phantom.get(x, y, z).unwrap();
        if v >= 185 {
            v
        } else {
            v.min(105)
        }
    })
    .unwrap();
    for rotation in [[0.0, 90.0, 0.0], [30.0, 60.0, 0.0]] {
        let s = RenderSettings {
            rotation_degrees: rotation,
            image_size: [128, 128],
            blend: Blend::Projection(Reduction::Maximum, ColourMap::default()),
            threads: 2,
            ..RenderSettings::default()
        };
        let mip = render(&phantom, &s).unwrap().image.pixels;
        let mask = render(&vessels_only, &s).unwrap().image.pixels;
        let on_vessel = |i: usize| mask[i] >= 185;
        let vessel_pixels = (0..mip.len()).filter(|&i| on_vessel(i)).count();
        assert!(
            vessel_pixels > 300,
            "{rotation:?}: {vessel_pixels} vessel pixels"
        );
        // Every pixel as bright as a vessel lies on a vessel's projection
        // (or next to one, where a vessel's edge blends with the bone
        // block), and nearly every vessel pixel is that bright.
        let near_vessel = |i: usize| {
            let (x, y) = ((i % 128) as isize, (i / 128) as isize);
            (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    let (u, v) = (x + dx, y + dy);
                    (0..128).contains(&u)
                        && (0..128).contains(&v)
                        && on_vessel((v * 128 + u) as usize)
                })
            })
        };
        let bright_off_vessel = (0..mip.len())
            .filter(|&i| mip[i] >= 185 && !near_vessel(i))
            .count();
        let dim_on_vessel = (0..mip.len())
            .filter(|&i| on_vessel(i) && mip[i] < 185)
            .count();
        assert!(
            bright_off_vessel <= vessel_pixels / 50,
            "{rotation:?}: {bright_off_vessel} bright pixels off the vessels"
        );
        assert!(
            dim_on_vessel <= vessel_pixels / 50,
            "{rotation:?}: {dim_on_vessel} vessel pixels dim"
        );
        // The tissue and the "bone" block stay below the vessels.
        let off: Vec<u8> = (0..mip.len())
            .filter(|&i| !on_vessel(i))
            .map(|i| mip[i])
            .collect();
        assert!(off.iter().any(|&v| v >= 140), "the bone block shows");
        // As a surface at a tissue threshold the vessels are hidden inside.
        let surface = render(
            &phantom,
            &RenderSettings {
                blend: Blend::Surface,
                threshold: 60,
                ..s
            },
        )
        .unwrap()
        .image
        .pixels;
        assert_ne!(surface, mip);
    }
}

#[test]
fn static_translucent_frames_are_the_bytes_of_streaming_ones() {
    use crate::classified_volume::TranslucentVolume;
    use crate::cut_away::{Cut, CutAway, CutShows};
    let volume = smooth_volume([44, 38, 30], [1.0, 1.0, 2.0], 13);
    let tf = TransferFunction {
        opacity: TransferFunction::parse_opacity("25:0,130:0.15,255:0.6").unwrap(),
        colour: ColourMap::parse("bone").unwrap(),
        gradient: Some(TransferFunction::parse_gradient("0:0.3,12:1").unwrap()),
    };
    let corner = Cut::Box {
        min: [-1.0; 3],
        max: [20.0, 18.0, 14.0],
    };
    // Double precision is streaming's alone: static mode indexes a table.
    let double = RenderSettings {
        shading: Shading::DoublePrecision,
        lighting: LightingModel::default(),
        ..composite_settings(tf, 0.99)
    };
    assert!(TranslucentVolume::prepare(&volume, &double).is_err());
    for (shading, cut, interpolation, estimator) in [
        (
            Shading::Table {
                bits: 8,
                index: crate::shading_table::TableIndex::BlockFloatingPoint,
            },
            CutAway::default(),
            Interpolation::None,
            crate::GradientEstimator::Cubic,
        ),
        (
            Shading::Table {
                bits: 6,
                index: crate::shading_table::TableIndex::MostSignificantBits,
            },
            CutAway::new(&[corner], CutShows::Surface).unwrap(),
            Interpolation::Linear,
            crate::GradientEstimator::Cubic,
        ),
        (
            Shading::Table {
                bits: 8,
                index: crate::shading_table::TableIndex::BlockFloatingPoint,
            },
            CutAway::new(&[corner], CutShows::Surface).unwrap(),
            Interpolation::None,
            crate::GradientEstimator::Gaussian5 {
                sigma_hundredths: 120,
            },
        ),
    ] {
        let base = RenderSettings {
            estimator,
            image_size: [80, 72],
            lighting: LightingModel::default(),
            shading,
            cut_away: cut,
            interpolation,
            threads: 2,
            ..composite_settings(tf, 0.99)
        };
        let still = TranslucentVolume::prepare(&volume, &base).unwrap();
        assert!(still.translucent_voxels() > 1000);
        for rotation in [
            [0.0, 0.0, 0.0],
            [35.0, -20.0, 5.0],
            [80.0, 10.0, 0.0],
            [0.0, 95.0, 30.0],
        ] {
            let s = RenderSettings {
                rotation_degrees: rotation,
                ..base
            };
            assert!(still.serves(&s).unwrap());
            let a = still.render(&s).unwrap();
            let b = render(&volume, &s).unwrap();
            assert_eq!(a.image, b.image, "{rotation:?} {shading:?}");
            assert_eq!(a.colour, b.colour, "{rotation:?} {shading:?}");
        }
        // Another transfer function is not served, and streams: the same bytes still.
        let other = RenderSettings {
            blend: Blend::Composite(Compositing {
                transfer: ramp("0:0,255:0.3"),
                ..Compositing::default()
            }),
            ..base
        };
        assert!(!still.serves(&other).unwrap());
        assert_eq!(
            still.render(&other).unwrap().image,
            render(&volume, &other).unwrap().image
        );
    }
}

#[test]
fn the_depth_cue_dims_far_samples_and_zero_is_plain_mip() {
    // Two equally bright voxels, one near the front plane, one near the back.
    let volume = Volume::from_fn([8, 4, 20], [1.0; 3], |x, y, z| match (x, y, z) {
        (1, 1, 2) | (6, 2, 17) => 200,
        _ => 10,
    })
    .unwrap();
    let mip = |cue: f32| {
        render(
            &volume,
            &RenderSettings {
                image_size: [8, 4],
                zoom: Some(1.0),
                blend: Blend::Projection(Reduction::Maximum, ColourMap::default()),
                depth_cue: cue,
                ..RenderSettings::default()
            },
        )
        .unwrap()
        .image
        .pixels
    };
    let (plain, cued) = (mip(0.0), mip(0.5));
    assert_eq!((plain[8 + 1], plain[2 * 8 + 6]), (200, 200));
    // Plane 2 of 20 at 1 − 0.5·2/19, plane 17 at 1 − 0.5·17/19.
    let want = |k: f32| (200.0 * (1.0 - 0.5 * k / 19.0)).round() as u8;
    assert_eq!((cued[8 + 1], cued[2 * 8 + 6]), (want(2.0), want(17.0)));
    assert!(RenderSettings {
        depth_cue: 1.5,
        ..RenderSettings::default()
    }
    .check()
    .is_err());
}

#[test]
fn the_inline_floor_and_roundings_equal_the_standard_ones() {
    // Halves, values a step either side of them, negatives, the clamp's edges.
    let mut values: Vec<f32> = vec![0.0, -0.0, 0.5, 1.5, 254.5, 255.0, 255.5, -0.5, 1e9, -1e9];
    values.extend((0..=2600).map(|i| i as f32 / 10.0 - 2.0));
    for i in 0..=510 {
        let half = i as f32 / 2.0;
        values.extend([
            half,
            f32::from_bits(half.to_bits() + 1),
            f32::from_bits(half.to_bits().saturating_sub(1)),
        ]);
    }
    values.push(0.49999997);
    values.push(f32::NAN);
    for &y in &values {
        assert_eq!(round_to_byte(y), y.round().clamp(0.0, 255.0) as u8, "{y}");
        let v = y / 255.0;
        assert_eq!(
            to_byte(v),
            (v * 255.0).round().clamp(0.0, 255.0) as u8,
            "{v}"
        );
        let x = y as f64 * 1.37 - 3.1;
        if x.is_finite() {
            assert_eq!(floor(x), x.floor(), "{x}");
        }
    }
    for x in [
        -1.0,
        -0.0,
        0.0,
        -1e-300,
        1e-300,
        -2.5,
        2.5,
        4503599627370495.5,
        -4503599627370495.5,
    ] {
        assert_eq!(floor(x), x.floor(), "{x}");
    }
    // The base opacity's rounding: every multiple of 1/8 up
    // to 4096 and the values a step either side.
    for i in 0..=4096 * 8 {
        let x = i as f32 / 8.0;
        for x in [
            x,
            f32::from_bits(x.to_bits() + 1),
            f32::from_bits(x.to_bits().saturating_sub(1)),
        ] {
            if x <= 4096.0 {
                assert_eq!(round_base(x), x.round() as u16, "{x}");
            }
        }
    }
}

#[test]
fn clusters_cover_every_marked_voxel_and_skip_only_wide_gaps() {
    let mut rng = SplitMix64(11);
    for n in [1usize, 63, 64, 65, 130, 300] {
        for density in [1u64, 4, 16, 60] {
            let marked: Vec<bool> = (0..n).map(|_| rng.next_u64() % 64 < density).collect();
            let mut masks = vec![0u64; n.div_ceil(64)];
            for (x, _) in marked.iter().enumerate().filter(|(_, &m)| m) {
                masks[x / 64] |= 1 << (x % 64);
            }
            let mut clusters: Vec<std::ops::Range<usize>> = Vec::new();
            for_each_cluster(&masks, |xs| clusters.push(xs));
            let covered = |x: usize| clusters.iter().any(|c| c.contains(&x));
            for x in 0..n {
                assert!(
                    !marked[x] || covered(x),
                    "{n} {density}: voxel {x} outside {clusters:?}"
                );
            }
            for c in &clusters {
                assert!(
                    marked[c.start] && marked[c.end - 1],
                    "{c:?} not from marked to marked"
                );
            }
            for pair in clusters.windows(2) {
                let gap = pair[1].start - pair[0].end;
                assert!(gap >= CLUSTER_GAP, "{pair:?}: a gap of {gap} not joined");
                assert!((pair[0].end..pair[1].start).all(|x| !marked[x]), "{pair:?}");
            }
            for c in &clusters {
                // Within a cluster no gap of unmarked voxels is as wide as CLUSTER_GAP.
                let mut run = 0;
                for x in c.clone() {
                    run = if marked[x] { 0 } else { run + 1 };
                    assert!(run < CLUSTER_GAP, "{c:?} spans a gap to {x}");
                }
            }
        }
    }
}

/// The classification's slabs of `planes` at equal element speeds: cut by
/// [`plane_weights`] where there are any, else by plane count.
fn slab_cuts(
    plan: &crate::frame_plan::FramePlan,
    c: &CompositePlan,
    v: &Volume,
    planes: std::ops::Range<usize>,
) -> Vec<std::ops::Range<usize>> {
    let offset = |r: std::ops::Range<usize>| planes.start + r.start..planes.start + r.end;
    match plane_weights(plan, c, v, planes.clone()) {
        Some(w) => processing_elements::weighted_bands(plan.threads, planes.len(), &w)
            .into_iter()
            .filter(|r| !r.is_empty())
            .map(offset)
            .collect(),
        None => slab_ranges(planes.len(), plan.threads)
            .into_iter()
            .map(offset)
            .collect(),
    }
}

#[test]
fn the_classifications_slabs_are_cut_where_their_chunks_balance() {
    // Candidates (grey 200, the ramp's opacity from 31) fill the first
    // eight of 32 planes (four chunks of 16 a scanline) and one voxel a
    // scanline after them (one chunk): cut by plane count, the first of
    // two slabs would hold 8·4 + 8 of the 8·4 + 24 chunks' scanlines.
    let dims = [64, 32, 32];
    let v = Volume::from_fn(
        dims,
        [1.0; 3],
        |x, _, z| {
            if z < 8 || x == 5 {
                200
            } else {
                0
            }
        },
    )
    .unwrap();
    let s = composite_settings(ramp("30:0,255:0.6"), 0.99);
    for threads in [1, 2, 3, 7, 40] {
        let plan = crate::frame_plan::plan(&v, &RenderSettings { threads, ..s }).unwrap();
        let BlendStage::Composite(c) = &plan.blend else {
            panic!("a composite plan")
        };
        for planes in [0..32, 3..20] {
            let slabs = slab_cuts(&plan, c, &v, planes.clone());
            assert_eq!(slabs.first().unwrap().start, planes.start, "{threads}");
            assert_eq!(slabs.last().unwrap().end, planes.end, "{threads}");
            assert!(
                slabs.windows(2).all(|w| w[0].end == w[1].start),
                "{slabs:?}"
            );
            assert!(slabs.iter().all(|r| !r.is_empty()), "{slabs:?}");
            assert!(slabs.len() <= threads, "{threads}: {slabs:?}");
            if threads == 2 && planes == (0..32) {
                // Half the weight (chunks and each plane's fixed share)
                // lies in the first seven or eight planes.
                assert!((7..=8).contains(&slabs[0].end), "{slabs:?}");
            }
        }
    }
    // Nothing translucent: plane count alone.
    let clear = composite_settings(ramp("254:0,255:0"), 0.99);
    let plan = crate::frame_plan::plan(
        &v,
        &RenderSettings {
            threads: 2,
            ..clear
        },
    )
    .unwrap();
    let BlendStage::Composite(c) = &plan.blend else {
        panic!("a composite plan")
    };
    assert_eq!(slab_cuts(&plan, c, &v, 0..32), vec![0..16, 16..32]);
}

#[test]
fn every_estimators_classified_voxels_carry_their_one_voxel_gradients_index() {
    use crate::gradient_calculator::{gradient_at, SEPARABLE};
    // Scanlines dense with candidates (one cluster, or two 30 voxels
    // apart) and sparse ones (one voxel in 37: a cluster each), so both of
    // the central difference's routes run, and every route's clusters
    // several to a scanline.
    let dims = [120, 8, 6];
    let mut rng = SplitMix64(31);
    let v = Volume::from_fn(dims, [1.0; 3], |x, y, _| {
        let r = rng.next_u64();
        let candidate = match y % 4 {
            0 => true,
            2 => !(40..70).contains(&x),
            _ => x % 37 == 3,
        };
        if candidate {
            40 + (r % 216) as u8
        } else {
            (r % 20) as u8
        }
    })
    .unwrap();
    for (estimator, gradient_opacity) in [
        (crate::GradientEstimator::Central, false),
        (crate::GradientEstimator::Central, true),
        (crate::GradientEstimator::Cubic, false),
        (crate::GradientEstimator::Sobel, true),
        (crate::GradientEstimator::Scharr, false),
        (crate::GradientEstimator::Farid5, false),
    ] {
        let mut tf = ramp("30:0,255:0.6");
        if gradient_opacity {
            tf.gradient = Some(TransferFunction::parse_gradient("0:0.1,40:1").unwrap());
        }
        let s = RenderSettings {
            estimator,
            lighting: LightingModel::default(),
            ..composite_settings(tf, 0.99)
        };
        let plan = crate::frame_plan::plan(&v, &s).unwrap();
        let BlendStage::Composite(c) = &plan.blend else {
            panic!("a composite plan")
        };
        let normals = c.normals.clone();
        let Normals::Table(format) = normals else {
            panic!("a table's index")
        };
        let classified = classify(&plan, c, &v, &normals);
        let mut count = 0;
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                let mut want = Vec::new();
                for x in 0..dims[0] {
                    let g = match estimator.id() {
                        CENTRAL => gradient_at::<CENTRAL>(&v, &plan.kernel, [x, y, z]),
                        CUBIC => gradient_at::<CUBIC>(&v, &plan.kernel, [x, y, z]),
                        SIDES => gradient_at::<SIDES>(&v, &plan.kernel, [x, y, z]),
                        _ => gradient_at::<SEPARABLE>(&v, &plan.kernel, [x, y, z]),
                    };
                    let grey = v.get(x, y, z).expect("inside");
                    let base = base_alpha(c, grey, Some(g));
                    if base > 0 {
                        let normal = format.index_of(g) as u16;
                        want.push((x as u16, base, normal, grey));
                    }
                }
                let got: Vec<_> = scanline(classified.plane(z), y)
                    .iter()
                    .map(|v| (v.a, v.base, v.normal, v.grey))
                    .collect();
                assert_eq!(
                    got, want,
                    "{estimator} {gradient_opacity} scanline {y} of plane {z}"
                );
                count += got.len();
            }
        }
        assert!(count > 1000, "{estimator}: {count} voxels kept");
    }
}

#[test]
fn every_axis_runs_hold_the_classified_voxels_in_their_rows_and_bits() {
    // A shaded frame (gradients and normal indices), a cut, 1–3 elements,
    // and a processing element's slab of planes (classify_planes).
    let v = smooth_volume([70, 9, 7], [1.0; 3], 5);
    let mut s = composite_settings(ramp("40:0,255:0.6"), 0.99);
    s.lighting = LightingModel::default();
    s.cut_away = crate::cut_away::CutAway::new(
        &[crate::cut_away::Cut::Box {
            min: [-1.0; 3],
            max: [20.0, 4.0, 3.0],
        }],
        crate::cut_away::CutShows::Surface,
    )
    .unwrap();
    for threads in [1, 2, 3] {
        s.threads = threads;
        let plan = crate::frame_plan::plan(&v, &s).unwrap();
        let BlendStage::Composite(c) = &plan.blend else {
            panic!("a composite plan")
        };
        let normals = c.normals.clone();
        for planes in [0..7, 2..5] {
            // Dense, from the classification's own scanlines: (x, y, z) → voxel.
            let mut dense = std::collections::HashMap::new();
            let classified = classify_planes(
                &plan,
                c,
                &v,
                None,
                &normals,
                planes.clone(),
                RowOrder::Scanlines,
            );
            for z in 0..7 {
                for y in 0..9 {
                    for voxel in scanline(classified.plane(z), y) {
                        assert!(planes.contains(&z), "plane {z} was not classified");
                        assert!(c.base[voxel.grey as usize] > 0 && voxel.base > 0);
                        dense.insert([voxel.a as usize, y, z], *voxel);
                    }
                }
            }
            assert!(dense.len() > 100, "{} voxels with opacity", dense.len());
            // Along x and y from slabs regrouped as they finish, along y
            // copied from the scanlines (static mode), along z the scanlines.
            let regrouped = |axis| {
                classify_planes(
                    &plan,
                    c,
                    &v,
                    None,
                    &normals,
                    planes.clone(),
                    RowOrder::Planes(axis),
                )
            };
            let mut runs = vec![
                (0, regrouped(0).into_runs(0, threads)),
                (1, regrouped(1).into_runs(1, threads)),
                (1, Runs::of(&classified, 1, threads)),
            ];
            runs.push((2, classified.into_runs(2, threads)));
            for (principal, runs) in &runs {
                let principal = *principal;
                assert_eq!(runs.len(), dense.len(), "principal {principal}");
                let (a, b) = in_plane(principal);
                let dims = [70, 9, 7];
                for k in 0..dims[principal] {
                    let mut rows = None::<(usize, usize)>;
                    let mut along = None::<(usize, usize)>;
                    for row in 0..dims[b] {
                        let run = runs.row(k, row);
                        let mut p = [0; 3];
                        p[principal] = k;
                        p[b] = row;
                        let want: Vec<(usize, RunVoxel)> = (0..dims[a])
                            .filter_map(|i| {
                                p[a] = i;
                                dense.get(&p).map(|&voxel| {
                                    (
                                        i,
                                        RunVoxel {
                                            a: i as u16,
                                            ..voxel
                                        },
                                    )
                                })
                            })
                            .collect();
                        let got: Vec<(usize, RunVoxel)> =
                            run.iter().map(|v| (v.a as usize, *v)).collect();
                        assert_eq!(got, want, "principal {principal}, plane {k}, row {row}");
                        for start in [-1isize, 0, 5, 63, 64] {
                            let bits = runs.bits_from(k, row, start);
                            for j in 0..64 {
                                let at = start + j;
                                let set = at >= 0 && want.iter().any(|&(i, _)| i as isize == at);
                                assert_eq!(
                                    bits >> j & 1 == 1,
                                    set,
                                    "bit {at} of {principal}/{k}/{row}"
                                );
                            }
                        }
                        if let (Some(first), Some(last)) = (want.first(), want.last()) {
                            rows = Some(rows.map_or((row, row), |(f, _)| (f, row)));
                            along = Some(along.map_or((first.0, last.0), |(lo, hi)| {
                                (lo.min(first.0), hi.max(last.0))
                            }));
                        }
                    }
                    assert_eq!(
                        runs.occupied_rows(k),
                        rows,
                        "principal {principal}, plane {k}"
                    );
                    assert_eq!(
                        runs.occupied[k].map(|b| b.along),
                        along,
                        "principal {principal}, plane {k}"
                    );
                }
            }
        }
    }
}

#[test]
fn the_dense_over_pass_is_the_per_pixel_over_at_every_vector_level() {
    // Random accumulators (some past the termination) under random taps,
    // with zero taps among them, either row missing, spans of any length:
    // `over_span` at each level equals the over loop's per-pixel blend.
    fn per_pixel<const C: usize>(
        accs: &mut [[f32; C]],
        (upper, lower): SampleRows<'_, C>,
        fb: f32,
        gb: f32,
        termination: f32,
    ) -> u64 {
        let mut stopped = 0;
        for (u, acc) in accs.iter_mut().enumerate() {
            let h0 = upper.map_or([0.0; C], |h| h[u]);
            let h1 = lower.map_or([0.0; C], |h| h[u]);
            let t = 1.0 - acc[C - 1];
            for ch in 0..C {
                acc[ch] += t * (fb * h0[ch] + gb * h1[ch]);
            }
            if acc[C - 1] >= termination {
                stopped |= 1 << u;
            }
        }
        stopped
    }
    fn check<const C: usize>(rng: &mut SplitMix64) {
        fn sample<const C: usize>(rng: &mut SplitMix64, zero_one_in: u64) -> [f32; C] {
            if rng.next_u64().is_multiple_of(zero_one_in) {
                return [0.0; C];
            }
            let alpha = rng.next_f64() as f32;
            let mut s = [alpha; C];
            for v in &mut s[..C - 1] {
                *v = alpha * rng.next_f64() as f32;
            }
            s
        }
        for n in [1usize, 7, 16, 33, 64] {
            for rows in 0..4 {
                let accs: Vec<[f32; C]> = (0..n).map(|_| sample(rng, 5)).collect();
                let upper: Vec<[f32; C]> = (0..n).map(|_| sample(rng, 3)).collect();
                let lower: Vec<[f32; C]> = (0..n).map(|_| sample(rng, 3)).collect();
                let taps = (
                    (rows & 1 == 1).then_some(&upper[..]),
                    (rows & 2 == 2).then_some(&lower[..]),
                );
                let fb = rng.next_f64() as f32;
                let mut want = accs.clone();
                let stopped = per_pixel(&mut want, taps, fb, 1.0 - fb, 0.95);
                for level in crate::simd::CpuLevel::available() {
                    let mut got = accs.clone();
                    let s = crate::simd::vectorised(level, || {
                        over_span(&mut got, taps, fb, 1.0 - fb, 0.95)
                    });
                    assert_eq!(s, stopped, "{level:?} C={C} n={n} rows={rows}");
                    for (g, w) in got.iter().zip(&want) {
                        assert_eq!(
                            g.map(f32::to_bits),
                            w.map(f32::to_bits),
                            "{level:?} C={C} n={n}"
                        );
                    }
                }
                if rows == 3 {
                    assert_ne!(want, accs, "the taps changed nothing: a vacuous case");
                }
            }
        }
    }
    let mut rng = SplitMix64(19);
    check::<2>(&mut rng);
    check::<4>(&mut rng);
}

#[test]
fn a_projection_row_is_each_pixels_own_taps_at_every_vector_level() {
    // The interior pass (all four taps inside) against each pixel's taps
    // summed one at a time, inside only: rows that start before, within
    // and past the plane, either slice row missing, MIP and MinIP.
    let mut rng = SplitMix64(23);
    let na = 40;
    let r0: Vec<u8> = (0..na).map(|_| rng.next_u64() as u8).collect();
    let r1: Vec<u8> = (0..na).map(|_| rng.next_u64() as u8).collect();
    let mut interior = 0;
    for case in 0..48 {
        let (fa, fb) = (rng.next_f64() as f32, rng.next_f64() as f32);
        let pp = ProjectedPlane {
            k: 0,
            ia: 0,
            ib: 0,
            weights: [
                fa * fb,
                (1.0 - fa) * fb,
                fa * (1.0 - fb),
                (1.0 - fa) * (1.0 - fb),
            ],
            cue: 1.0 - 0.5 * rng.next_f64() as f32,
        };
        let a_first = (rng.next_u64() % 60) as isize - 10;
        let n = (rng.next_u64() % 50) as usize;
        let source = [
            (case % 4 != 1).then_some(&r0[..]),
            (case % 4 != 2).then_some(&r1[..]),
        ];
        let maximum = case % 2 == 0;
        let start: Vec<(f32, bool)> = (0..n)
            .map(|i| {
                if i % 3 == 0 {
                    (0.0, false)
                } else {
                    (rng.next_f64() as f32 * 255.0, true)
                }
            })
            .collect();
        let mut want = start.clone();
        for (i, out) in want.iter_mut().enumerate() {
            let a1 = a_first + i as isize;
            let (mut sum, mut weight) = (0f32, 0f32);
            for (a, row, w) in [
                (a1 - 1, source[0], pp.weights[0]),
                (a1, source[0], pp.weights[1]),
                (a1 - 1, source[1], pp.weights[2]),
                (a1, source[1], pp.weights[3]),
            ] {
                if let (true, Some(r)) = (w > 0.0 && (0..na as isize).contains(&a), row) {
                    sum += w * r[a as usize] as f32;
                    weight += w;
                }
            }
            if weight >= 0.5 {
                let value = pp.cue * if weight == 1.0 { sum } else { sum / weight };
                if !out.1 || (maximum && value > out.0) || (!maximum && value < out.0) {
                    *out = (value, true);
                }
            }
            interior +=
                (a1 >= 1 && a1 < na as isize && source.iter().all(|s| s.is_some())) as usize;
        }
        // The pass's row: no sample yet is −∞ (MIP) or +∞ (MinIP).
        let none = if maximum {
            f32::NEG_INFINITY
        } else {
            f32::INFINITY
        };
        let bits = |v: &[(f32, bool)]| {
            v.iter()
                .map(|p| p.1.then_some(p.0.to_bits()))
                .collect::<Vec<_>>()
        };
        for level in crate::simd::CpuLevel::available() {
            let mut got: Vec<f32> = start
                .iter()
                .map(|&(v, met)| if met { v } else { none })
                .collect();
            crate::simd::vectorised(level, || {
                if maximum {
                    project_row::<MAXIMUM>(&mut got, &mut [], a_first, &pp, source, na)
                } else {
                    project_row::<MINIMUM>(&mut got, &mut [], a_first, &pp, source, na)
                }
            });
            let got: Vec<(f32, bool)> = got.iter().map(|&v| (v, v != none)).collect();
            assert_eq!(
                bits(&got),
                bits(&want),
                "{level:?} case {case}: a from {a_first}, {n} pixels"
            );
        }
    }
    assert!(
        interior > 300,
        "only {interior} pixels with all four taps inside"
    );
}

#[test]
fn a_warped_row_is_each_pixels_own_taps_at_every_vector_level() {
    // The vector pass's pixels it marks inside sum their four taps as
    // `warp_taps` does, to the bit; the ones it leaves have a tap outside.
    let mut rng = SplitMix64(29);
    let mut inside_pixels = 0;
    for _ in 0..8 {
        let (plan, sw) = random_view(&mut rng, [90, 70]);
        let n = sw.size[0] * sw.size[1];
        let intermediate: Vec<[f32; 2]> = (0..n)
            .map(|_| [rng.next_f64() as f32, rng.next_f64() as f32])
            .collect();
        let [width, height] = plan.image_size;
        for y in 0..height {
            let want: Vec<[f32; 2]> = (0..width)
                .map(|x| warp_taps(&sw, &intermediate, x, y))
                .collect();
            for level in crate::simd::CpuLevel::available() {
                let (mut accs, mut inside) = (vec![[0f32; 2]; width], vec![false; width]);
                crate::simd::vectorised(level, || {
                    warp_row(&sw, &intermediate, y, 0, &mut accs, &mut inside)
                });
                for x in 0..width {
                    let (u0, v0) = (taps(&sw, x, y)[0].0, taps(&sw, x, y)[0].1);
                    let all_in = u0 >= 0
                        && v0 >= 0
                        && u0 + 1 < sw.size[0] as isize
                        && v0 + 1 < sw.size[1] as isize;
                    assert_eq!(inside[x], all_in, "{level:?} ({x}, {y})");
                    if inside[x] {
                        assert_eq!(accs[x].map(f32::to_bits), want[x].map(f32::to_bits));
                        inside_pixels += 1;
                    }
                }
            }
        }
    }
    assert!(inside_pixels > 1000, "only {inside_pixels} pixels inside");
}

#[test]
fn resampled_rows_from_dense_samples_are_the_voxel_by_voxel_blend() {
    // Runs with gaps: each pixel the carry of the voxel before it plus its
    // own share, written voxel by voxel (as the pass was), against the
    // samples laid at their pixels and blended in one pass, every level.
    let mut rng = SplitMix64(37);
    for case in 0..40 {
        let n = 1 + (rng.next_u64() % 70) as usize;
        let fa = if case == 0 {
            0.0
        } else {
            rng.next_f64() as f32
        };
        let (w0, w1) = (1.0 - fa, fa);
        let mut voxels: Vec<(usize, [f32; 2])> = Vec::new();
        for u in 0..n {
            if !rng.next_u64().is_multiple_of(3) {
                let alpha = rng.next_f64() as f32;
                voxels.push((u, [alpha * rng.next_f64() as f32, alpha]));
            }
        }
        let Some(&(first, _)) = voxels.first() else {
            continue;
        };
        let end = voxels.last().unwrap().0 + 2;
        let mut want = vec![[0f32; 2]; end];
        let (mut next, mut carry) = (first, [0f32; 2]);
        for &(u, p) in &voxels {
            if u > next {
                want[next] = carry;
                carry = [0.0; 2];
            }
            want[u] = std::array::from_fn(|ch| carry[ch] + w0 * p[ch]);
            carry = p.map(|p| w1 * p);
            next = u + 1;
        }
        want[next] = carry;
        let mut dense = vec![[0f32; 2]; end + 1 - first];
        for &(u, p) in &voxels {
            dense[u + 1 - first] = p;
        }
        for level in crate::simd::CpuLevel::available() {
            let mut got = vec![[0f32; 2]; end];
            crate::simd::vectorised(level, || blend_samples(&mut got[first..], &dense, w0, w1));
            let bits = |v: &[[f32; 2]]| v.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "{level:?} case {case}");
        }
    }
}

#[test]
fn a_row_resampled_voxel_by_voxel_is_the_same_as_along_its_span() {
    // One after another into the same two rows, so each writing also clears
    // what the last (of either kind) left: runs dense and sparse, short and
    // long, at random offsets; every value bit for bit, zero off the run.
    let width = 150;
    let sample = |v: &RunVoxel| {
        let alpha = v.base as f32 / 4096.0;
        [alpha * v.grey as f32 / 255.0, alpha]
    };
    let mut rng = SplitMix64(41);
    let mut runs: Vec<Vec<RunVoxel>> = Vec::new();
    for case in 0..60 {
        let n = (rng.next_u64() % 100) as usize;
        let keep = 1 + rng.next_u64() % 8;
        let mut run = Vec::new();
        for a in 0..n {
            if rng.next_u64().is_multiple_of(keep) {
                run.push(RunVoxel {
                    a: a as u16,
                    base: 1 + (rng.next_u64() % 4096) as u16,
                    normal: 0,
                    grey: rng.next_u64() as u8,
                });
            }
        }
        runs.push(run);
        if case % 7 == 0 {
            runs.push(Vec::new());
        }
    }
    let mut dense = vec![[0f32; 2]; width + 1];
    let (mut by_voxel, mut along) = (Resampled::<2>::new(width), Resampled::<2>::new(width));
    let (mut voxel_rows, mut span_rows) = (0, 0);
    for (case, run) in runs.iter().enumerate() {
        let ia = (rng.next_u64() % 48) as isize;
        let fa = if case == 1 {
            0.0
        } else {
            rng.next_f64() as f32
        };
        if Resampled::<2>::by_voxel(run) {
            voxel_rows += 1;
        } else if !run.is_empty() {
            span_rows += 1;
        }
        let level = crate::simd::CpuLevel::current();
        by_voxel.write(run, (ia, fa), true, &mut dense, level, sample);
        along.write(run, (ia, fa), false, &mut dense, level, sample);
        let bits = |r: &Resampled<2>| {
            r.values
                .iter()
                .map(|p| p.map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&by_voxel), bits(&along), "case {case}");
        let on_run = |u: usize| {
            run.iter()
                .any(|v| u == v.a as usize + ia as usize || u == v.a as usize + ia as usize + 1)
        };
        for (u, p) in by_voxel.values.iter().enumerate() {
            assert!(
                on_run(u) || *p == [0.0; 2],
                "case {case}: pixel {u} left {p:?}"
            );
        }
    }
    assert!(
        voxel_rows > 10 && span_rows > 10,
        "{voxel_rows} rows by voxel, {span_rows} along"
    );
}

/// A colour volume composites its own colours: opacity and shade from the
/// luminance, colour from the voxel. The reference is the grey volume
/// composited through a colour map (the path without per-voxel colour):
/// when each channel is the map's channel of the luminance, the frames are
/// one, shaded, magnified and at an oblique view, on any thread count.
#[test]
fn a_colour_volume_composites_its_own_colours_as_a_colour_map_would() {
    let dims = [40, 34, 30];
    let volume = smooth_volume(dims, [1.0, 1.0, 1.2], 33);
    let map = ColourMap::parse("viridis").unwrap();
    let table = map.table();
    let channel = |k: usize| -> Vec<u8> {
        volume
            .voxels()
            .iter()
            .map(|&g| table[g as usize][k])
            .collect()
    };
    let coloured = volume
        .clone()
        .with_colour([channel(0), channel(1), channel(2)])
        .unwrap();
    let transfer = |colour: ColourMap| TransferFunction {
        opacity: TransferFunction::parse_opacity("30:0,140:0.3,255:0.8").unwrap(),
        colour,
        gradient: Some(TransferFunction::parse_gradient("0:0.3,12:1").unwrap()),
    };
    for (rotation, zoom) in [([0.0, 0.0, 0.0], 1.0), ([20.0, -35.0, 5.0], 2.5)] {
        let settings = |colour: ColourMap, threads: usize| RenderSettings {
            rotation_degrees: rotation,
            zoom: Some(zoom),
            image_size: [96, 80],
            lighting: LightingModel::default(),
            threads,
            ..composite_settings(transfer(colour), 0.99)
        };
        let want = render(&volume, &settings(map, 1)).unwrap();
        let grey = ColourMap::parse("grey").unwrap();
        for threads in [1, 3] {
            let got = render(&coloured, &settings(grey, threads)).unwrap();
            let (w, g) = (want.colour.as_ref().unwrap(), got.colour.as_ref().unwrap());
            let most = w
                .iter()
                .zip(g)
                .flat_map(|(a, b)| (0..3).map(move |k| (a[k] as i32 - b[k] as i32).abs()))
                .max()
                .unwrap();
            assert!(
                most == 0,
                "{rotation:?} zoom {zoom}, {threads} threads: {most} levels apart"
            );
            assert!(
                w.iter().any(|p| p != &[0, 0, 0]),
                "the frame shows the volume"
            );
        }
    }
    // Surfaces and projections read the luminance alone.
    let mip = RenderSettings {
        blend: Blend::Projection(Reduction::Maximum, ColourMap::default()),
        ..RenderSettings::default()
    };
    assert_eq!(
        render(&volume, &mip).unwrap().image,
        render(&coloured, &mip).unwrap().image
    );
}
