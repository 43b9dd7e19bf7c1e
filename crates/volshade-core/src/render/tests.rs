use super::*;
use crate::axonometric_projection::rotation_from_degrees;
use crate::classified_volume::ClassifiedVolume;
use crate::control_unit::DepthImage;
use crate::gradient_calculator::GradientEstimator;
use crate::image_resampling::CoveredImage;
use crate::lighting::LightingModel;
use crate::shading_table::TableIndex;
use crate::test_support::SplitMix64;
use crate::voxeliser::GeneratedVolume;
use crate::voxeliser::Shape;

fn solid(spec: &str) -> (Volume, Shape) {
    let g = GeneratedVolume::parse(spec).unwrap();
    (g.voxelise(2).unwrap(), g.shape)
}

/// Pixels whose shade or coverage differ between two frames of one size.
fn differing_pixels(a: &CoveredImage, b: &CoveredImage) -> usize {
    assert_eq!((a.width, a.height), (b.width, b.height));
    (a.pixels.iter().zip(&b.pixels))
        .zip(a.covered.iter().zip(&b.covered))
        .filter(|((p, q), (c, d))| p != q || c != d)
        .count()
}

fn settings(rotation: [f64; 3], zoom: Option<f64>, size: usize) -> RenderSettings {
    RenderSettings {
        rotation_degrees: rotation,
        zoom,
        image_size: [size, size],
        ..RenderSettings::default()
    }
}

#[test]
fn same_bytes_for_one_thread_and_several() {
    let (volume, _) = solid("torus:size=40,36,30,supersample=4");
    for zoom in [Some(0.5), Some(1.0), None] {
        for shading in [
            Shading::DoublePrecision,
            Shading::Table {
                bits: 5,
                index: TableIndex::MostSignificantBits,
            },
        ] {
            let mut s = settings([30.0, -40.0, 10.0], zoom, 200);
            s.shading = shading;
            let one = render(&volume, &RenderSettings { threads: 1, ..s }).unwrap();
            for threads in [2, 3, 8, 64] {
                let many = render(&volume, &RenderSettings { threads, ..s }).unwrap();
                assert_eq!(one.image, many.image, "threads {threads}, zoom {zoom:?}");
            }
        }
    }
}

#[test]
fn slabs_merged_in_any_order_equal_one_processing_element() {
    let (volume, _) = solid("ellipsoid:size=33,29,31,supersample=3");
    let s = settings([10.0, 70.0, -20.0], Some(1.0), 120);
    let p = plan(&volume, &s).unwrap();
    let [bw, bh] = p.base_size;
    let none = crate::lights_and_shadows::ColumnExtents::default();
    let whole = crate::reference::element(&volume, &p, 0..31, &none);
    let cuts = [0, 1, 2, 9, 17, 18, 30, 31];
    let mut merged = DepthImage::new(bw, bh);
    for w in cuts.windows(2).rev() {
        merged.merge(&crate::reference::element(&volume, &p, w[0]..w[1], &none));
    }
    assert_eq!(whole, merged);
    assert!(
        whole
            .keys()
            .iter()
            .filter(|&&k| k != crate::control_unit::EMPTY)
            .count()
            > 150
    );
}

/// Andrew's monotone chain: the convex hull, counter-clockwise.
fn convex_hull(mut points: Vec<[f64; 2]>) -> Vec<[f64; 2]> {
    points.sort_by(|a, b| a.partial_cmp(b).unwrap());
    points.dedup();
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in iter {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Signed distance of p inside a counter-clockwise convex polygon (positive inside).
fn inside_distance(hull: &[[f64; 2]], p: [f64; 2]) -> f64 {
    let mut d = f64::INFINITY;
    for i in 0..hull.len() {
        let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let len = (ex * ex + ey * ey).sqrt();
        d = d.min((ex * (p[1] - a[1]) - ey * (p[0] - a[0])) / len);
    }
    d
}

/// Where the projection puts the centre of voxel (x, y, z), in final pixels.
fn final_position(volume: &Volume, s: &RenderSettings, p: &FramePlan, v: [usize; 3]) -> [f64; 2] {
    let r = rotation_from_degrees(s.rotation_degrees);
    let dims = volume.dims();
    let spacing = volume.spacing();
    let q: Vec<f64> = (0..3)
        .map(|k| (v[k] as f64 - (dims[k] as f64 - 1.0) / 2.0) * spacing[k])
        .collect();
    let view = |row: usize| (0..3).map(|k| r[row][k] * q[k]).sum::<f64>();
    [
        s.image_size[0] as f64 / 2.0 + view(0) * p.scale,
        s.image_size[1] as f64 / 2.0 + view(1) * p.scale,
    ]
}

/// Render `volume` and check that every pixel inside the projected convex
/// hull of its opaque voxel centres (less a margin) is covered, and that
/// nothing is covered far outside it. Returns the number of holes.
fn holes(volume: &Volume, s: &RenderSettings) -> usize {
    let frame = render(volume, s).unwrap();
    let p = &frame.plan;
    let [nx, ny, nz] = volume.dims();
    let mut centres = Vec::new();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                if volume.get(x, y, z).unwrap() >= s.threshold {
                    centres.push(final_position(volume, s, p, [x, y, z]));
                }
            }
        }
    }
    let hull = convex_hull(centres);
    let [w, h] = s.image_size;
    // A base pixel spans `magnification` final pixels; coverage is decided
    // per base pixel, so the covered edge may wander by one base pixel.
    let margin_in = 0.75 + p.magnification;
    let margin_out = 1.5 + p.magnification + p.scale * 0.87;
    let mut count = 0;
    for py in 0..h {
        for px in 0..w {
            let d = inside_distance(&hull, [px as f64 + 0.5, py as f64 + 0.5]);
            let covered = frame.image.covered[px + w * py];
            if d > margin_in && !covered {
                count += 1;
            }
            assert!(
                !(covered && d < -margin_out),
                "covered pixel ({px},{py}) {d:.2} px outside the silhouette"
            );
        }
    }
    count
}

#[test]
fn no_holes_in_solids_at_any_rotation_and_zoom() {
    let mut rng = SplitMix64(2024);
    let shapes = [
        "sphere:size=24,supersample=4",
        "box:size=24,20,16,supersample=4",
        "ellipsoid:size=26,22,18,supersample=4",
        "cylinder:size=22,supersample=4",
    ];
    let volumes: Vec<Volume> = shapes.iter().map(|s| solid(s).0).collect();
    for case in 0..120 {
        let volume = &volumes[case % volumes.len()];
        let rotation = [
            rng.next_f64() * 360.0,
            rng.next_f64() * 360.0,
            rng.next_f64() * 360.0,
        ];
        // Log-uniform zoom in 0.25..=8, plus the two ends exactly.
        let zoom = match case {
            0 => 0.25,
            1 => 8.0,
            _ => 0.25 * 32f64.powf(rng.next_f64()),
        };
        let size = (26.0 * 1.8 * zoom) as usize + 12;
        let mut s = settings(rotation, Some(zoom), size);
        s.estimator = if case % 2 == 0 {
            GradientEstimator::Cubic
        } else {
            GradientEstimator::Central
        };
        let n = holes(volume, &s);
        assert_eq!(
            n,
            0,
            "{} at rotation {rotation:?} zoom {zoom}: {n} holes",
            shapes[case % shapes.len()]
        );
    }
}

#[test]
fn anisotropic_spacing_projects_at_physical_shape() {
    // A cube of voxels with 1 × 1 × 3 mm spacing, seen from the side (turned
    // about y by 90°), is three times as tall in z as it is wide.
    let volume = Volume::from_fn([20, 20, 20], [1.0, 1.0, 3.0], |x, y, z| {
        if (4..16).contains(&x) && (4..16).contains(&y) && (4..16).contains(&z) {
            255
        } else {
            0
        }
    })
    .unwrap();
    let s = settings([0.0, 90.0, 0.0], Some(2.0), 160);
    let frame = render(&volume, &s).unwrap();
    let (mut xs, mut ys) = (Vec::new(), Vec::new());
    for py in 0..160 {
        for px in 0..160 {
            if frame.image.covered[px + 160 * py] {
                xs.push(px);
                ys.push(py);
            }
        }
    }
    let width = (xs.iter().max().unwrap() - xs.iter().min().unwrap() + 1) as f64;
    let height = (ys.iter().max().unwrap() - ys.iter().min().unwrap() + 1) as f64;
    // Seen along x: the image's horizontal axis is z, its vertical axis y.
    // The twelve voxel centres span 11 × 3 mm × 2 px = 66 px in z and
    // 11 × 1 mm × 2 px = 22 px in y; each edge then grows by the footprint,
    // one base pixel (`magnification` final pixels) each side at most.
    let m = frame.plan.magnification;
    assert!(
        ((width - height) - 44.0).abs() <= 2.0 * m + 1.0,
        "{width} × {height}, m {m}"
    );
    assert!(width > 2.0 * height, "{width} × {height}");
}

/// Mean absolute difference over pixels covered in both images.
fn mean_abs_difference(a: &Frame, b: &Frame) -> f64 {
    let mut sum = 0.0;
    let mut n = 0usize;
    for i in 0..a.image.pixels.len() {
        if a.image.covered[i] && b.image.covered[i] {
            sum += (a.image.pixels[i] as f64 - b.image.pixels[i] as f64).abs();
            n += 1;
        }
    }
    assert!(n > 100);
    sum / n as f64
}

#[test]
fn shading_from_gradients_agrees_with_exact_normals() {
    // Mean |difference| in grey levels over all covered pixels, measured
    // when this test was written (two views each): sphere cubic 7.2 / 6.8,
    // central 14.5 / 12.3; ellipsoid cubic 7.0 / 6.6; box cubic 14.3 / 12.2
    // (its edges and corners have no single normal). The paper's Table 1
    // has root mean squares of 10 (cubic) and 16 (gradient). The bounds
    // allow about 20% drift, not a broken stage: a wrong sign or axis swap
    // costs tens of grey levels.
    let cases = [
        (
            "sphere:size=64,supersample=8",
            GradientEstimator::Cubic,
            8.5,
        ),
        (
            "sphere:size=64,supersample=8",
            GradientEstimator::Central,
            17.0,
        ),
        (
            "ellipsoid:size=64,supersample=8",
            GradientEstimator::Cubic,
            8.5,
        ),
        ("box:size=48,supersample=8", GradientEstimator::Cubic, 17.0),
    ];
    for (spec, estimator, bound) in cases {
        let (volume, shape) = solid(spec);
        for rotation in [[0.0, 0.0, 0.0], [25.0, -35.0, 5.0]] {
            let mut s = settings(rotation, Some(3.0), 256);
            s.estimator = estimator;
            s.lighting = LightingModel::diffuse_only();
            s.light = Light::Volume([-0.3, -0.4, -1.0]);
            s.shading = Shading::ExactNormals(shape);
            let exact = render(&volume, &s).unwrap();
            s.shading = Shading::DoublePrecision;
            let estimated = render(&volume, &s).unwrap();
            let error = mean_abs_difference(&exact, &estimated);
            assert!(
                error < bound,
                "{spec} {estimator:?} {rotation:?}: {error:.2} ≥ {bound}"
            );
            // Identical visibility: only the shading differs.
            assert_eq!(exact.image.covered, estimated.image.covered);
        }
    }
}

#[test]
fn cubic_shading_is_closer_to_the_exact_sphere_than_grey_level_gradient_shading() {
    let (volume, shape) = solid("sphere:size=64,supersample=8");
    let mut s = settings([0.0; 3], Some(4.0), 300);
    s.lighting = LightingModel::diffuse_only();
    s.light = Light::Volume([0.0, 0.0, -1.0]);
    s.shading = Shading::ExactNormals(shape);
    let exact = render(&volume, &s).unwrap();
    s.shading = Shading::DoublePrecision;
    let errors: Vec<f64> = GradientEstimator::PAPER
        .iter()
        .map(|&estimator| {
            mean_abs_difference(
                &exact,
                &render(&volume, &RenderSettings { estimator, ..s }).unwrap(),
            )
        })
        .collect();
    assert!(
        errors[1] < errors[0],
        "cubic {} vs central {}",
        errors[1],
        errors[0]
    );
}

#[test]
fn table_shading_converges_to_double_precision_as_bits_grow() {
    let (volume, _) = solid("torus:size=48,supersample=6");
    let mut s = settings([40.0, 10.0, 0.0], Some(3.0), 200);
    s.shading = Shading::DoublePrecision;
    let reference = render(&volume, &s).unwrap();
    for index in [
        TableIndex::MostSignificantBits,
        TableIndex::BlockFloatingPoint,
    ] {
        let error = |bits| {
            let frame = render(
                &volume,
                &RenderSettings {
                    shading: Shading::Table { bits, index },
                    ..s
                },
            )
            .unwrap();
            mean_abs_difference(&reference, &frame)
        };
        let (e3, e5, e8) = (error(3), error(5), error(8));
        assert!(e8 < e5 && e5 < e3, "{index:?}: {e3:.2} {e5:.2} {e8:.2}");
        assert!(
            e8 < 1.5,
            "{index:?}: 24-bit table {e8:.2} grey levels from double precision"
        );
    }
}

#[test]
fn block_float_index_beats_msb_at_the_paper_table_size() {
    let (volume, _) = solid("sphere:size=64,supersample=8");
    let mut s = settings([0.0; 3], Some(3.0), 256);
    s.shading = Shading::DoublePrecision;
    let reference = render(&volume, &s).unwrap();
    for estimator in GradientEstimator::PAPER {
        let s = RenderSettings { estimator, ..s };
        let reference = render(&volume, &s).unwrap();
        let err = |index| {
            mean_abs_difference(
                &reference,
                &render(
                    &volume,
                    &RenderSettings {
                        shading: Shading::Table { bits: 5, index },
                        ..s
                    },
                )
                .unwrap(),
            )
        };
        let (msb, block) = (
            err(TableIndex::MostSignificantBits),
            err(TableIndex::BlockFloatingPoint),
        );
        // Central gradients on a sharp surface already fill their 9-bit
        // registers (shift 0), so there the two indexes coincide; cubic side
        // totals rarely reach the top of their 13 bits.
        match estimator {
            GradientEstimator::Cubic => assert!(
                block < 0.7 * msb,
                "cubic: block-float {block:.2} vs msb {msb:.2}"
            ),
            _ => assert!(
                block <= msb,
                "central: block-float {block:.2} vs msb {msb:.2}"
            ),
        }
    }
    drop(reference);
}

#[test]
fn check_pass_refuses_out_of_range_settings() {
    let (volume, _) = solid("sphere:size=8,supersample=1");
    let bad = [
        RenderSettings {
            image_size: [0, 10],
            ..RenderSettings::default()
        },
        RenderSettings {
            image_size: [10, 20_000],
            ..RenderSettings::default()
        },
        RenderSettings {
            zoom: Some(0.0),
            ..RenderSettings::default()
        },
        RenderSettings {
            zoom: Some(f64::NAN),
            ..RenderSettings::default()
        },
        RenderSettings {
            threads: 0,
            ..RenderSettings::default()
        },
        RenderSettings {
            light: Light::Volume([0.0; 3]),
            ..RenderSettings::default()
        },
        RenderSettings {
            shading: Shading::Table {
                bits: 9,
                index: TableIndex::MostSignificantBits,
            },
            ..RenderSettings::default()
        },
        RenderSettings {
            rotation_degrees: [f64::INFINITY, 0.0, 0.0],
            ..RenderSettings::default()
        },
        RenderSettings {
            lighting: LightingModel {
                shininess: 0.0,
                ..LightingModel::default()
            },
            ..RenderSettings::default()
        },
    ];
    for s in bad {
        assert!(render(&volume, &s).is_err(), "{s:?}");
    }
    let e = render(
        &volume,
        &RenderSettings {
            threads: 300,
            ..RenderSettings::default()
        },
    )
    .unwrap_err();
    assert_eq!(e.to_string(), "threads is 300; valid range 1..=256");
}

mod lights_and_cuts {
    use super::*;
    use crate::cut_away::{Cut, CutAway, CutShows};
    use crate::lights_and_shadows::AxisLights;

    fn diffuse(ambient: f64) -> LightingModel {
        LightingModel {
            ambient,
            diffuse: 1.0 - ambient,
            specular: 0.0,
            ..LightingModel::default()
        }
    }

    #[test]
    fn several_axis_lights_through_one_table_equal_each_light_on_its_own() {
        let (volume, _) = solid("sphere:size=48,supersample=4");
        for index in [
            TableIndex::MostSignificantBits,
            TableIndex::BlockFloatingPoint,
        ] {
            let mut s = settings([20.0, 30.0, 0.0], Some(3.0), 180);
            s.shading = Shading::Table { bits: 6, index };
            s.lighting = diffuse(0.0);
            s.lighting.diffuse = 0.5;
            let names = ["+x", "-z", "-y"];
            s.axis_lights = AxisLights::parse(&names.join(","), false).unwrap();
            let together = render(&volume, &s).unwrap();
            // Each light alone, through a table filled for its own direction
            // with the normalised diffuse term: three axes lit, diffuse/√3.
            let mut sum = vec![0u32; together.image.pixels.len()];
            for name in names {
                let light = AxisLights::parse(name, false)
                    .unwrap()
                    .lights()
                    .next()
                    .unwrap();
                let mut alone = RenderSettings {
                    axis_lights: AxisLights::default(),
                    light: Light::Volume(light.direction()),
                    ..s
                };
                alone.lighting.diffuse = 0.5 / 3f64.sqrt();
                let frame = render(&volume, &alone).unwrap();
                assert_eq!(frame.image.covered, together.image.covered);
                for (acc, &p) in sum.iter_mut().zip(&frame.image.pixels) {
                    *acc += p as u32;
                }
            }
            let (mut worst, mut total, mut n) = (0i32, 0i64, 0i64);
            for i in 0..sum.len() {
                if together.image.covered[i] {
                    let d = (together.image.pixels[i] as i32 - sum[i].min(255) as i32).abs();
                    worst = worst.max(d);
                    total += d as i64;
                    n += 1;
                }
            }
            let mean = total as f64 / n as f64;
            // The rearranged index meets the cell boundaries from the other
            // side when a component is negated: a few grey levels.
            assert!(
                mean < 1.5 && worst <= 12,
                "{index:?}: mean {mean:.2}, worst {worst}"
            );
        }
    }

    #[test]
    fn shadowed_voxels_keep_the_ambient_term() {
        // A plate and a box over it, light from −z (the viewer's side), seen
        // at an angle: the box's shadow on the plate is visible and is
        // exactly the ambient shade.
        let volume = Volume::from_fn([40, 40, 40], [1.0; 3], |x, y, z| {
            let plate = (30..34).contains(&z) && (3..37).contains(&x) && (3..37).contains(&y);
            let boxed = (10..16).contains(&z) && (12..20).contains(&x) && (15..27).contains(&y);
            if plate || boxed {
                255
            } else {
                0
            }
        })
        .unwrap();
        let mut s = settings([0.0, 35.0, 0.0], Some(3.0), 200);
        s.shading = Shading::DoublePrecision;
        s.lighting = diffuse(0.2);
        s.axis_lights = AxisLights::parse("-z", true).unwrap();
        let ambient = (0.2f64 * 255.0).round() as u8;
        let shadowed = render(&volume, &s).unwrap();
        let count = |f: &Frame| {
            f.image
                .pixels
                .iter()
                .zip(&f.image.covered)
                .filter(|(&p, &c)| c && p == ambient)
                .count()
        };
        let lit = render(
            &volume,
            &RenderSettings {
                axis_lights: AxisLights {
                    shadows: false,
                    ..s.axis_lights
                },
                ..s
            },
        )
        .unwrap();
        assert!(
            count(&shadowed) > count(&lit) + 200,
            "{} vs {}",
            count(&shadowed),
            count(&lit)
        );
        // Determinism with shadows and several threads.
        assert_eq!(
            shadowed.image,
            render(&volume, &RenderSettings { threads: 4, ..s })
                .unwrap()
                .image
        );
    }

    #[test]
    fn a_cut_through_the_sphere_shows_the_voxel_values_on_the_cut_face_exactly() {
        // A sphere whose inside holds varied grey values.
        let g = GeneratedVolume::parse("sphere:size=64,supersample=2").unwrap();
        let sphere = g.voxelise(2).unwrap();
        let mut rng = SplitMix64(7);
        let volume = Volume::from_fn([64; 3], [1.0; 3], |x, y, z| {
            let v = sphere.get(x, y, z).unwrap();
            if v == 255 {
                128 + (rng.next_u64() % 128) as u8
            } else {
                v
            }
        })
        .unwrap();
        // Remove z < 20 and look at the face z = 20 from the front, one
        // pixel per 2×2 voxels so that each pixel shows one voxel.
        let cut = CutAway::new(
            &[Cut::parse("halfspace:0,0,-1,-20").unwrap()],
            CutShows::Grey,
        )
        .unwrap();
        let mut s = settings([0.0; 3], Some(0.5), 40);
        s.cut_away = cut;
        let frame = render(&volume, &s).unwrap();
        assert_eq!(frame.plan.footprint, crate::frame_plan::Footprint::One);
        let (mut checked, w) = (Vec::new(), 40);
        for q in 0..40usize {
            for p in 0..40usize {
                // Pixel p holds voxel centres x with floor(4.25 + x/2) = p;
                // the first in the stream wins ties: x = 2(p − 4).
                let (x, y) = (2 * p as isize - 8, 2 * q as isize - 8);
                if !(0..63).contains(&x) || !(0..63).contains(&y) {
                    continue;
                }
                let (x, y) = (x as usize, y as usize);
                let block_inside =
                    (0..2).all(|dy| (0..2).all(|dx| sphere.get(x + dx, y + dy, 20) == Some(255)));
                if block_inside {
                    assert_eq!(
                        frame.image.pixels[p + w * q],
                        volume.get(x, y, 20).unwrap(),
                        "pixel ({p},{q})"
                    );
                    checked.push(p + w * q);
                }
            }
        }
        assert!(checked.len() > 150, "{}", checked.len());
        // Showing the surface instead shades the face: the grey values are gone.
        let surface = render(
            &volume,
            &RenderSettings {
                cut_away: CutAway {
                    shows: CutShows::Surface,
                    ..cut
                },
                ..s
            },
        )
        .unwrap();
        let same = checked
            .iter()
            .filter(|&&i| surface.image.pixels[i] == frame.image.pixels[i])
            .count();
        assert!(
            same * 10 < checked.len(),
            "{same} of {} face pixels unchanged",
            checked.len()
        );
    }
}

/// The two pipeline orders give the same frame: every estimator, footprint,
/// shading stage, CPU level and thread count, on solids and random grey
/// volumes (whose many ties and borders stress the keys and the zero border).
#[test]
fn visibility_first_equals_the_papers_order_bit_for_bit() {
    let (torus, shape) = solid("torus:size=36,30,26,supersample=2");
    let mut rng = SplitMix64(11);
    let random = crate::test_support::random_volume([23, 17, 13], 5);
    let volumes = [(torus, Some(shape)), (random, None)];
    let mut frames = 0;
    for (volume, shape) in &volumes {
        for estimator in GradientEstimator::ALL {
            for zoom in [Some(0.4), Some(1.0), Some(3.0), None] {
                let shadings = [
                    Shading::Table {
                        bits: 5,
                        index: TableIndex::MostSignificantBits,
                    },
                    Shading::Table {
                        bits: 7,
                        index: TableIndex::BlockFloatingPoint,
                    },
                    Shading::Table {
                        bits: 6,
                        index: TableIndex::CubeMap,
                    },
                    Shading::DoublePrecision,
                ];
                for shading in shadings.into_iter().chain(shape.map(Shading::ExactNormals)) {
                    let rotation = [
                        360.0 * rng.next_f64(),
                        360.0 * rng.next_f64(),
                        360.0 * rng.next_f64(),
                    ];
                    let s = RenderSettings {
                        estimator,
                        shading,
                        threshold: if shape.is_some() { 128 } else { 100 },
                        threads: 1 + (rng.next_u64() % 4) as usize,
                        ..settings(rotation, zoom, 96)
                    };
                    let reference = crate::reference::render(volume, &s).unwrap();
                    let fast = render(volume, &s).unwrap();
                    assert_eq!(reference.plan.footprint, fast.plan.footprint);
                    let differing = differing_pixels(&reference.image, &fast.image);
                    assert_eq!(
                        differing, 0,
                        "{estimator:?} {shading:?} zoom {zoom:?} rotation {rotation:?}: pixels differ"
                    );
                    frames += 1;
                }
            }
        }
    }
    let estimators = GradientEstimator::ALL.len();
    assert_eq!(frames, estimators * 4 * 5 + estimators * 4 * 4);
}

/// Skipping voxels inside opaque blocks leaves every frame as the paper's
/// order draws it: solids at many views and zooms (both footprints), and
/// random volumes, whose thin walls and pockets are the hard case.
#[test]
fn skipping_occluded_voxels_changes_no_pixel() {
    let mut rng = SplitMix64(99);
    let mut cases: Vec<(Volume, u8)> = [
        "sphere:size=40,supersample=2",
        "box:size=36,supersample=2",
        "torus:size=40,supersample=2",
        "cylinder:size=36,supersample=2",
    ]
    .iter()
    .map(|spec| (solid(spec).0, 128))
    .collect();
    for threshold in [60u8, 128, 200] {
        cases.push((
            crate::test_support::random_volume([26, 22, 20], threshold as u64),
            threshold,
        ));
    }
    let mut proven = [0; 2];
    for (volume, threshold) in &cases {
        for k in 0..14 {
            let zoom = [0.3, 0.5, 0.6, 0.8, 1.0, 1.1, 2.0][k % 7];
            let rotation = [
                360.0 * rng.next_f64(),
                360.0 * rng.next_f64(),
                360.0 * rng.next_f64(),
            ];
            let s = RenderSettings {
                threshold: *threshold,
                threads: 1 + k % 3,
                ..settings(rotation, Some(zoom), 96)
            };
            let p = plan(volume, &s).unwrap();
            proven[p.occlusion.is_some() as usize] += 1;
            let a = crate::reference::render(volume, &s).unwrap();
            let b = render(volume, &s).unwrap();
            let differing = differing_pixels(&a.image, &b.image);
            assert_eq!(
                differing, 0,
                "threshold {threshold} zoom {zoom} rotation {rotation:?}"
            );
            assert_eq!(a.image.covered, b.image.covered);
        }
    }
    // The skip was in force for these frames (else the test proves nothing).
    assert!(
        proven[0] < proven[1],
        "frames without, with a proof: {proven:?}"
    );
}

/// Static mode draws every frame as streaming mode does, for every shading
/// stage and estimator, including the frames it hands back to streaming.
#[test]
fn static_mode_equals_streaming_mode() {
    let mut rng = SplitMix64(3);
    let (torus, shape) = solid("torus:size=40,34,30,supersample=2");
    let random = crate::test_support::random_volume([24, 20, 18], 8);
    for (volume, threshold, exact) in [(&torus, 128u8, Some(shape)), (&random, 90, None)] {
        for estimator in GradientEstimator::ALL {
            let classified =
                ClassifiedVolume::prepare(volume, threshold, estimator, Default::default(), 2)
                    .unwrap();
            assert!(classified.surface_voxels() <= classified.opaque_voxels());
            if exact.is_some() {
                assert!(
                    classified.surface_voxels() < classified.opaque_voxels(),
                    "{} of {}",
                    classified.surface_voxels(),
                    classified.opaque_voxels()
                );
            }
            for k in 0..6 {
                let shading = match k % 3 {
                    0 => Shading::Table {
                        bits: 5,
                        index: TableIndex::MostSignificantBits,
                    },
                    1 => Shading::Table {
                        bits: 7,
                        index: TableIndex::BlockFloatingPoint,
                    },
                    _ => exact.map_or(Shading::DoublePrecision, Shading::ExactNormals),
                };
                let zoom = [Some(0.4), Some(1.0), None, Some(2.5)][k % 4];
                let rotation = [
                    360.0 * rng.next_f64(),
                    360.0 * rng.next_f64(),
                    360.0 * rng.next_f64(),
                ];
                let s = RenderSettings {
                    estimator,
                    shading,
                    threshold,
                    threads: 1 + k % 3,
                    ..settings(rotation, zoom, 90)
                };
                let streamed = render(volume, &s).unwrap();
                let from_list = classified.render(&s).unwrap();
                assert_eq!(
                    streamed.image.covered, from_list.image.covered,
                    "{estimator:?} {shading:?} {zoom:?}"
                );
                let differing = differing_pixels(&streamed.image, &from_list.image);
                assert_eq!(
                    differing, 0,
                    "{estimator:?} {shading:?} {zoom:?} {rotation:?}"
                );
            }
        }
    }
    // Settings the list was not made for are streamed, with the same result.
    let classified =
        ClassifiedVolume::prepare(&torus, 128, GradientEstimator::Cubic, Default::default(), 1)
            .unwrap();
    let mut other = settings([10.0, 20.0, 30.0], None, 64);
    other.threshold = 100;
    assert!(!classified.serves(&other).unwrap());
    assert_eq!(
        classified.render(&other).unwrap().image,
        render(&torus, &other).unwrap().image
    );
    other.threshold = 128;
    other.axis_lights = crate::lights_and_shadows::AxisLights::parse("+x", true).unwrap();
    assert!(!classified.serves(&other).unwrap());
    assert_eq!(
        classified.render(&other).unwrap().image,
        render(&torus, &other).unwrap().image
    );
}

/// Lights, shadows and cut-aways in the visibility-first order draw every
/// frame as the per-voxel lit loop does.
#[test]
fn lit_frames_are_the_same_in_both_orders() {
    use crate::cut_away::{Cut, CutAway, CutShows};
    use crate::lights_and_shadows::AxisLights;
    let mut rng = SplitMix64(21);
    let (torus, shape) = solid("torus:size=36,30,28,supersample=2");
    let aniso = solid("sphere:size=30,supersample=2")
        .0
        .with_spacing([1.0, 1.0, 2.5])
        .unwrap();
    let random = crate::test_support::random_volume([22, 19, 17], 13);
    let lights = ["+x", "-y", "+z,-x", "+x,-x,+y,-y,+z,-z", "-z,+y"];
    let mut frames = 0;
    for (volume, threshold, exact) in [
        (&torus, 128u8, Some(shape)),
        (&aniso, 128, None),
        (&random, 110, None),
    ] {
        let [nx, ny, nz] = volume.dims().map(|d| d as f64);
        for k in 0..16 {
            let axis_lights = if k % 4 == 3 {
                AxisLights::default()
            } else {
                AxisLights::parse(lights[k % lights.len()], k % 2 == 0).unwrap()
            };
            let cuts = match k % 3 {
                0 => vec![],
                1 => vec![Cut::Box {
                    min: [-1.0; 3],
                    max: [nx / 2.0, ny / 2.0, nz / 2.0],
                }],
                _ => vec![Cut::HalfSpace {
                    normal: [1.0, 0.5, -0.25],
                    offset: nx / 2.0,
                }],
            };
            let shows = if k % 5 < 3 {
                CutShows::Grey
            } else {
                CutShows::Surface
            };
            let cut_away = CutAway {
                grey_floor: [1, 40, 0][k % 3],
                ..CutAway::new(&cuts, shows).unwrap()
            };
            if !axis_lights.is_active() && !cut_away.is_active() {
                continue;
            }
            let shading = match k % 4 {
                0 => Shading::Table {
                    bits: 5,
                    index: TableIndex::MostSignificantBits,
                },
                1 => Shading::Table {
                    bits: 6,
                    index: TableIndex::BlockFloatingPoint,
                },
                2 => exact.map_or(Shading::DoublePrecision, Shading::ExactNormals),
                _ => Shading::DoublePrecision,
            };
            let rotation = [
                360.0 * rng.next_f64(),
                360.0 * rng.next_f64(),
                360.0 * rng.next_f64(),
            ];
            let s = RenderSettings {
                estimator: GradientEstimator::ALL[k % 4],
                shading,
                threshold,
                axis_lights,
                cut_away,
                threads: 1 + k % 3,
                ..settings(rotation, [Some(0.5), Some(1.0), None, Some(2.0)][k % 4], 80)
            };
            let a = crate::reference::render(volume, &s).unwrap();
            let b = render(volume, &s).unwrap();
            assert_eq!(differing_pixels(&a.image, &b.image), 0, "frame {k}: {s:?}");
            frames += 1;
        }
    }
    assert!(frames >= 30, "{frames}");
}

/// A thick-slice scan made by averaging an isotropic volume four planes at
/// a time renders, with planes interpolated, like the isotropic volume:
/// silhouettes (intersection over union of the covered pixels) and shading
/// (correlation over the pixels both cover) from three views, each better
/// than the stored thick grid, and the base image at the in-plane size.
#[test]
fn a_thick_slice_volume_renders_like_the_isotropic_one_it_was_averaged_from() {
    use crate::plane_interpolator::Interpolation;
    let (iso, _) = solid("ellipsoid:size=64,supersample=4");
    let [nx, ny, nz] = iso.dims();
    let thick = Volume::from_fn([nx, ny, nz / 4], [1.0, 1.0, 4.0], |x, y, z| {
        let sum: u32 = (0..4)
            .map(|d| iso.get(x, y, 4 * z + d).unwrap() as u32)
            .sum();
        ((sum + 2) / 4) as u8
    })
    .unwrap();
    let iou = |a: &CoveredImage, b: &CoveredImage| {
        let both = a
            .covered
            .iter()
            .zip(&b.covered)
            .filter(|(p, q)| **p && **q)
            .count();
        let either = a
            .covered
            .iter()
            .zip(&b.covered)
            .filter(|(p, q)| **p || **q)
            .count();
        both as f64 / either as f64
    };
    let correlation = |a: &CoveredImage, b: &CoveredImage| {
        let pairs: Vec<(f64, f64)> = (0..a.pixels.len())
            .filter(|&i| a.covered[i] && b.covered[i])
            .map(|i| (a.pixels[i] as f64, b.pixels[i] as f64))
            .collect();
        let n = pairs.len() as f64;
        let (ma, mb) = (
            pairs.iter().map(|p| p.0).sum::<f64>() / n,
            pairs.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let cov: f64 = pairs.iter().map(|p| (p.0 - ma) * (p.1 - mb)).sum();
        let va: f64 = pairs.iter().map(|p| (p.0 - ma).powi(2)).sum();
        let vb: f64 = pairs.iter().map(|p| (p.1 - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    };
    for rotation in [[0.0, 0.0, 0.0], [30.0, 40.0, 0.0], [-70.0, 20.0, 10.0]] {
        let s = RenderSettings {
            threads: 2,
            ..settings(rotation, None, 160)
        };
        let want = render(&iso, &s).unwrap();
        let linear = render(&thick, &s).unwrap();
        let stored = render(
            &thick,
            &RenderSettings {
                interpolation: Interpolation::None,
                ..s
            },
        )
        .unwrap();
        let (iou_linear, iou_stored) = (
            iou(&want.image, &linear.image),
            iou(&want.image, &stored.image),
        );
        let (r_linear, r_stored) = (
            correlation(&want.image, &linear.image),
            correlation(&want.image, &stored.image),
        );
        eprintln!("{rotation:?}: IoU {iou_linear:.4} vs {iou_stored:.4}, r {r_linear:.3} vs {r_stored:.3}, base {:?} vs {:?}", linear.plan.base_size, stored.plan.base_size);
        // The same thick volume resampled outside the pipeline, in floating
        // point, and rendered as an isotropic volume: what a user would do.
        let copy = Volume::from_fn([nx, ny, (nz / 4 - 1) * 4 + 1], [1.0; 3], |x, y, z| {
            let (t, f) = (z / 4, (z % 4) as f64 / 4.0);
            let a = thick.get(x, y, t).unwrap() as f64;
            let b = thick.get(x, y, (t + 1).min(nz / 4 - 1)).unwrap() as f64;
            (a + (b - a) * f).round() as u8
        })
        .unwrap();
        let cubic = render(
            &thick,
            &RenderSettings {
                interpolation: Interpolation::Cubic,
                ..s
            },
        )
        .unwrap();
        eprintln!(
            "  cubic: IoU {:.4} r {:.3}",
            iou(&want.image, &cubic.image),
            correlation(&want.image, &cubic.image)
        );
        // At the same scale: its grid is 61 planes, not 64 mm, so its own fit differs.
        let copied = render(
            &copy,
            &RenderSettings {
                zoom: Some(want.plan.scale),
                ..s
            },
        )
        .unwrap();
        let r_copy = correlation(&want.image, &copied.image);
        let iou_copy = iou(&want.image, &copied.image);
        eprintln!("  copy: IoU {iou_copy:.4} r {r_copy:.3}");
        // The silhouettes miss 0.99 by what averaging four planes removed:
        // the copy resampled in floating point outside the pipeline has
        // the same IoU (measured 0.980, 0.986, 0.983 at these views), and
        // cubic planes gain a little at the first (0.985).
        assert!(iou_linear >= 0.97, "{rotation:?}: IoU {iou_linear}");
        assert!(
            iou_linear >= iou_copy - 0.002,
            "{rotation:?}: IoU {iou_linear} against the copy's {iou_copy}"
        );
        let iou_cubic = iou(&want.image, &cubic.image);
        assert!(
            iou_cubic >= iou_linear - 0.002,
            "{rotation:?}: cubic IoU {iou_cubic} against linear {iou_linear}"
        );
        assert!(
            iou_linear > iou_stored,
            "{rotation:?}: {iou_linear} against {iou_stored}"
        );
        assert!(
            r_linear >= r_copy - 0.005,
            "{rotation:?}: r {r_linear} against the copy's {r_copy}"
        );
        assert_eq!(
            linear.plan.base_size, want.plan.base_size,
            "in-plane resolution"
        );
        assert!(stored.plan.base_size[0] * 2 < want.plan.base_size[0]);
    }
}

/// The sign conventions the README gives for `--rotate`: on screen X is
/// right, Y down, and a smaller depth is nearer the viewer.
#[test]
fn rotate_signs_are_as_the_readme_says() {
    let (volume, _) = solid("box:size=16");
    let steps = |rotation: [f64; 3]| {
        let p = plan(&volume, &settings(rotation, Some(1.0), 64)).unwrap();
        p.projection.step.map(|s| s.map(|c| c.signum()))
    };
    let [_, y, _] = steps([90.0, 0.0, 0.0]);
    assert_eq!(
        y[2], 1,
        "+X: going down the volume goes away, so its top comes toward the viewer"
    );
    let [x, _, z] = steps([0.0, 90.0, 0.0]);
    assert_eq!(x[2], -1, "+Y: the right side comes toward the viewer");
    assert_eq!(
        z[0], 1,
        "+Y: the front face turns to the left (the back lies to the right)"
    );
    let [x, y, _] = steps([0.0, 0.0, 90.0]);
    assert_eq!(
        (x[1], y[0]),
        (1, -1),
        "+Z: right turns to down, down to left: clockwise"
    );
}

/// The bounding box of the covered pixels: [x0, y0, x1, y1] inclusive.
fn covered_box(frame: &Frame) -> [usize; 4] {
    let w = frame.image.width;
    let mut b = [usize::MAX, usize::MAX, 0, 0];
    for (i, _) in frame.image.covered.iter().enumerate().filter(|(_, &c)| c) {
        let (x, y) = (i % w, i / w);
        b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
    }
    b
}

#[test]
fn framing_fits_the_opaque_bounds_into_ninety_percent_of_the_image() {
    // A small off-centre box in a large empty volume.
    let volume = Volume::from_fn([96, 64, 48], [1.0, 1.0, 2.0], |x, y, z| {
        if (60..80).contains(&x) && (10..30).contains(&y) && (5..15).contains(&z) {
            200
        } else {
            0
        }
    })
    .unwrap();
    let [low, high] = volume.opaque_bounds(128).unwrap();
    assert_eq!([low, high], [[60, 10, 5], [79, 29, 14]]);
    let region = Some([low.map(|v| v as f64), high.map(|v| v as f64)]);
    let base = RenderSettings {
        image_size: [320, 200],
        ..RenderSettings::default()
    };
    let whole = render(&volume, &base).unwrap();
    for rotation in [[0.0, 0.0, 0.0], [20.0, 30.0, 0.0], [0.0, 90.0, 0.0]] {
        let s = RenderSettings {
            rotation_degrees: rotation,
            framing: Framing {
                region,
                fit: Fit::ThisView,
            },
            ..base
        };
        let frame = render(&volume, &s).unwrap();
        let [x0, y0, x1, y1] = covered_box(&frame);
        let (w, h) = ((x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64);
        // The limiting edge is filled to 90 % (within the voxel staircase),
        // the other no more, and the picture is centred.
        let fill = (w / 320.0).max(h / 200.0);
        assert!(
            (0.86..=0.96).contains(&fill),
            "{rotation:?}: fill {fill:.3}"
        );
        let centre = [(x0 + x1 + 1) as f64 / 2.0, (y0 + y1 + 1) as f64 / 2.0];
        assert!(
            (centre[0] - 160.0).abs() < 4.0 && (centre[1] - 100.0).abs() < 4.0,
            "{rotation:?}: centre {centre:?}"
        );
    }
    // The whole volume's diagonal leaves the box small.
    let [x0, _, x1, _] = covered_box(&whole);
    assert!(((x1 - x0 + 1) as f64) < 0.3 * 320.0);
}

#[test]
fn pan_moves_the_picture_by_whole_pixels() {
    let (volume, _) = solid("torus:size=48");
    let base = RenderSettings {
        rotation_degrees: [30.0, 20.0, 0.0],
        // Footprint two, no magnification: base pixels are final pixels.
        zoom: Some(1.0),
        image_size: [128, 112],
        ..RenderSettings::default()
    };
    let still = render(&volume, &base).unwrap();
    let (dx, dy) = (9usize, 5usize);
    let panned = render(
        &volume,
        &RenderSettings {
            pan: [dx as f64, -(dy as f64)],
            ..base
        },
    )
    .unwrap();
    assert!(still.covered_pixels() > 500, "{}", still.covered_pixels());
    assert_eq!(still.covered_pixels(), panned.covered_pixels());
    for y in dy..112 {
        for x in 0..128 - dx {
            assert_eq!(
                still.image.pixels[y * 128 + x],
                panned.image.pixels[(y - dy) * 128 + x + dx],
                "({x}, {y})"
            );
        }
    }
    assert!(RenderSettings {
        pan: [f64::NAN, 0.0],
        ..base
    }
    .check()
    .is_err());
}

#[test]
fn six_axis_lights_never_saturate() {
    // Every axis lit from both sides: the normalised sum of a unit
    // normal's lit terms is at most one light's, so nothing clips (without
    // the normalisation the brightest would be √3 · 0.8 + 0.1, clipped).
    let (volume, _) = solid("sphere:size=48,supersample=4");
    for shading in [
        Shading::DoublePrecision,
        Shading::Table {
            bits: 7,
            index: TableIndex::BlockFloatingPoint,
        },
    ] {
        let s = RenderSettings {
            rotation_degrees: [20.0, 30.0, 0.0],
            shading,
            lighting: LightingModel {
                ambient: 0.1,
                diffuse: 0.8,
                ..LightingModel::default()
            },
            axis_lights: crate::lights_and_shadows::AxisLights::parse("+x,-x,+y,-y,+z,-z", false)
                .unwrap(),
            ..RenderSettings::default()
        };
        let frame = render(&volume, &s).unwrap();
        let lit: Vec<u8> = (0..frame.image.pixels.len())
            .filter(|&i| frame.image.covered[i])
            .map(|i| frame.image.pixels[i])
            .collect();
        // At most (ambient + diffuse) · 255 = 229.5, and close to it where
        // the normal points between three lights.
        let over = lit.iter().filter(|&&p| p > 230).count();
        let brightest = *lit.iter().max().unwrap();
        assert!(
            over == 0 && brightest >= 215,
            "{shading:?}: {over} of {} over one light's most, brightest {brightest}",
            lit.len()
        );
    }
}

/// Issue 37, item 9: a composite frame's runs stay within their budget. A
/// thin-slice volume whose every voxel has opacity gets fewer planes than
/// the grid budget alone allows, and one whose transfer function keeps few
/// voxels gets them all.
#[test]
fn a_composite_frames_runs_bound_the_planes_it_inserts() {
    use crate::frame_plan::{Blend, Compositing, MAX_RUN_BYTES};
    use crate::transfer_function::TransferFunction;
    let mut voxels = vec![0u8; 512 * 512 * 64];
    voxels[..512 * 512 * 8].fill(200);
    let volume = Volume::new([512, 512, 64], [1.0, 1.0, 16.0], voxels).unwrap();
    let composite = |opacity: &str| RenderSettings {
        blend: Blend::Composite(Compositing {
            transfer: TransferFunction {
                opacity: TransferFunction::parse_opacity(opacity).unwrap(),
                ..TransferFunction::default()
            },
            ..Compositing::default()
        }),
        image_size: [16, 16],
        ..RenderSettings::default()
    };
    let factor = |s: &RenderSettings| plan(&volume, s).unwrap().resample.unwrap().factor;
    // Only the 2 M voxels at 200 have opacity: the grid budget alone.
    assert_eq!(factor(&composite("100:0,255:0.5")), 16);
    // Every voxel: 16 bytes each as runs, within 2 GiB.
    let all = composite("0:0.1,255:0.5");
    let f = factor(&all);
    let grid: u64 = plan(&volume, &all)
        .unwrap()
        .dims
        .iter()
        .map(|&d| d as u64)
        .product();
    assert!(
        f < 16 && grid * 16 <= MAX_RUN_BYTES,
        "factor {f}, grid {grid}"
    );
    // One more plane a slice would not fit.
    assert!(
        (grid + 512 * 512 * 63) * 16 > MAX_RUN_BYTES,
        "the most planes that fit: {f}"
    );
}
