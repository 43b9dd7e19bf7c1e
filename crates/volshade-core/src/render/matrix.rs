//! The one test matrix: every decision of the frame plan crossed pairwise
//! with every other — volume, estimator, shading stage (table sizes, msb,
//! block-float and cube index, double precision, exact normals), footprint
//! and zoom, lights (the view's, a fixed one, axis lights), shadows, cuts,
//! lighting model, threads, CPU level (pinned per frame), plane
//! interpolation, framing and blend (surface three times as often as each
//! of composite, MIP, MinIP and average) — and for each frame of it: a
//! surface frame equals the paper's order ([`crate::reference`]) byte for
//! byte, static mode ([`StaticVolume`]) equals streaming, and every frame
//! equals itself on one thread at the scalar CPU level. Its size is what
//! `pairwise` makes of these factors (the tests print it and bound it).

use super::*;
use crate::classified_volume::StaticVolume;
use crate::cut_away::{Cut, CutAway, CutShows};
use crate::gradient_calculator::GradientEstimator;
use crate::lighting::{LightingModel, SpecularModel};
use crate::lights_and_shadows::AxisLights;
use crate::plane_interpolator::Interpolation;
use crate::shading_table::TableIndex;
use crate::shear_warp::Reduction;
use crate::simd::CpuLevel;
use crate::test_support::{pairwise, SplitMix64};
use crate::transfer_function::{ColourMap, TransferFunction};
use crate::voxeliser::{GeneratedVolume, Shape};

/// One frame of the matrix, and the volume it is of.
pub(crate) struct Case {
    pub(crate) volume: usize,
    pub(crate) settings: RenderSettings,
}

/// The matrix's volumes: a voxelised torus, random grey values (ties,
/// thin walls and pockets everywhere), an anisotropic ellipsoid.
pub(crate) fn volumes() -> Vec<(Volume, Shape, u8)> {
    let solid = |spec: &str| {
        let g = GeneratedVolume::parse(spec).unwrap();
        (g.voxelise(2).unwrap(), g.shape)
    };
    let (torus, torus_shape) = solid("torus:size=34,30,26,supersample=2");
    let (sphere, sphere_shape) = solid("ellipsoid:size=28,26,22,supersample=2");
    vec![
        (torus, torus_shape, 128),
        (
            crate::test_support::random_volume([23, 19, 17], 7),
            sphere_shape,
            110,
        ),
        (
            sphere.with_spacing([0.8, 1.0, 2.5]).unwrap(),
            sphere_shape,
            128,
        ),
    ]
}

/// The frames of the pairwise matrix.
pub(crate) fn cases(volumes: &[(Volume, Shape, u8)]) -> Vec<Case> {
    let levels = CpuLevel::available();
    let shadings = |shape: Shape| {
        let table = |bits, index| Shading::Table { bits, index };
        [
            table(5, TableIndex::MostSignificantBits),
            table(7, TableIndex::BlockFloatingPoint),
            table(8, TableIndex::MostSignificantBits),
            table(4, TableIndex::BlockFloatingPoint),
            table(7, TableIndex::CubeMap),
            Shading::DoublePrecision,
            Shading::ExactNormals(shape),
        ]
    };
    let zooms = [Some(0.4), Some(1.0), Some(2.5), None];
    // The view's light and a fixed light twice as often as each set of
    // axis lights, and no cut as often as the three cuts together, so that
    // a fair share of frames is plain (static mode serves only those).
    let lights = [
        None,
        Some("fixed"),
        None,
        Some("+x"),
        Some("+x,-y,-z"),
        Some("+x,-x,+y,-y,+z,-z"),
    ];
    let threads = [1, 2, 3, 5];
    let factors = [
        volumes.len(),
        GradientEstimator::ALL.len(),
        7, // shading stages
        zooms.len(),
        lights.len(),
        2, // shadows
        6, // cuts: none three times, then three cuts
        2, // lighting model
        threads.len(),
        levels.len(),
        3, // interpolation: linear (planes inserted into the anisotropic volume), none, cubic
        3, // framing: the volume; the opaque bounds at this view; the bounds at every view, panned
        7, // blend: surface three times, composite, MIP, MinIP, average
    ];
    let mut rng = SplitMix64(2026);
    pairwise(&factors, 12)
        .into_iter()
        .map(|row| {
            let (volume, shape, threshold) = &volumes[row[0]];
            let [nx, ny, nz] = volume.dims().map(|d| d as f64);
            let (light, axis_lights) = match lights[row[4]] {
                None => (Light::default(), AxisLights::default()),
                Some("fixed") => (Light::Volume([1.0, -1.0, 0.5]), AxisLights::default()),
                Some(axes) => (
                    Light::default(),
                    AxisLights::parse(axes, row[5] == 1).unwrap(),
                ),
            };
            let cut_away = match row[6] {
                0..=2 => CutAway::default(),
                3 => {
                    let corner = Cut::Box {
                        min: [-1.0; 3],
                        max: [nx / 2.0, ny / 2.0, nz / 2.0],
                    };
                    CutAway {
                        grey_floor: 1,
                        ..CutAway::new(&[corner], CutShows::Grey).unwrap()
                    }
                }
                4 => {
                    let half = Cut::HalfSpace {
                        normal: [1.0, 0.5, -0.25],
                        offset: nx / 2.0,
                    };
                    CutAway::new(&[half], CutShows::Surface).unwrap()
                }
                _ => {
                    let slab = Cut::Box {
                        min: [-1.0, ny / 3.0, -1.0],
                        max: [nx, ny / 2.0, nz],
                    };
                    CutAway {
                        grey_floor: 40,
                        ..CutAway::new(&[slab], CutShows::Grey).unwrap()
                    }
                }
            };
            let lighting = if row[7] == 0 {
                LightingModel::default()
            } else {
                LightingModel {
                    ambient: 0.05,
                    diffuse: 0.6,
                    specular: 0.5,
                    shininess: 40.0,
                    specular_model: SpecularModel::BlinnPhong,
                }
            };
            let rotation_degrees = [0, 1, 2].map(|_| 360.0 * rng.next_f64());
            let bounds = volume
                .opaque_bounds(*threshold)
                .map(|[low, high]| [low.map(|v| v as f64), high.map(|v| v as f64)]);
            let (framing, pan) = match row[11] {
                0 => (Framing::default(), [0.0; 2]),
                1 => (
                    Framing {
                        region: bounds,
                        fit: Fit::ThisView,
                    },
                    [0.0; 2],
                ),
                _ => (
                    Framing {
                        region: bounds,
                        fit: Fit::EveryView,
                    },
                    [7.5, -11.0],
                ),
            };
            let blend = match row[12] {
                0..=2 => Blend::Surface,
                3 => Blend::Composite(Compositing {
                    transfer: TransferFunction {
                        opacity: TransferFunction::parse_opacity("60:0,200:0.4").unwrap(),
                        colour: ColourMap::parse("bone").unwrap(),
                        ..TransferFunction::default()
                    },
                    ..Compositing::default()
                }),
                4 => Blend::Projection(Reduction::Maximum, ColourMap::default()),
                5 => Blend::Projection(Reduction::Minimum, ColourMap::parse("hot").unwrap()),
                _ => Blend::Projection(Reduction::Average, ColourMap::default()),
            };
            // The translucent blends take one light and their own shading:
            // axis lights and exact normals are the surface's.
            let surface = blend == Blend::Surface;
            let (shading, axis_lights) = match (surface, shadings(*shape)[row[2]]) {
                (true, shading) => (shading, axis_lights),
                (false, Shading::ExactNormals(_)) => {
                    (Shading::DoublePrecision, AxisLights::default())
                }
                (false, shading) => (shading, AxisLights::default()),
            };
            Case {
                volume: row[0],
                settings: RenderSettings {
                    blend,
                    estimator: GradientEstimator::ALL[row[1]],
                    shading,
                    threshold: *threshold,
                    rotation_degrees,
                    zoom: zooms[row[3]],
                    image_size: [88, 72],
                    light,
                    lighting,
                    axis_lights,
                    cut_away,
                    threads: threads[row[8]],
                    cpu: Some(levels[row[9]]),
                    interpolation: [
                        Interpolation::Linear,
                        Interpolation::None,
                        Interpolation::Cubic,
                    ][row[10]],
                    framing,
                    pan,
                    ..RenderSettings::default()
                },
            }
        })
        .collect()
}

fn same(a: &Frame, b: &Frame) -> bool {
    a.image == b.image && a.colour == b.colour
}

#[test]
fn the_pipeline_equals_the_papers_order_on_every_frame_of_the_matrix() {
    let volumes = volumes();
    let cases = cases(&volumes);
    let surfaces: Vec<&Case> = cases
        .iter()
        .filter(|c| c.settings.blend == Blend::Surface)
        .collect();
    eprintln!(
        "{} frames, {} of them surface frames",
        cases.len(),
        surfaces.len()
    );
    assert!((60..=120).contains(&cases.len()), "{} frames", cases.len());
    assert!(surfaces.len() >= 30, "{} surface frames", surfaces.len());
    let (mut lit, mut covered, mut interpolated) = (0, 0, 0);
    let cases = surfaces;
    for (k, case) in cases.iter().enumerate() {
        let volume = &volumes[case.volume].0;
        let s = &case.settings;
        let pipeline = render(volume, s).unwrap();
        let reference = crate::reference::render(volume, s).unwrap();
        assert!(same(&pipeline, &reference), "frame {k}: {s:?}");
        lit += pipeline.plan.is_lit() as usize;
        interpolated += pipeline.plan.resample.is_some() as usize;
        covered += (pipeline.covered_pixels() > 20) as usize;
    }
    // The matrix drew something, and lit frames as well as plain ones.
    assert!(
        covered * 10 >= cases.len() * 9,
        "{covered} of {} frames drew",
        cases.len()
    );
    assert!(
        lit > 5 && lit + 5 < cases.len(),
        "{lit} lit of {}",
        cases.len()
    );
    assert!(
        interpolated >= 3,
        "{interpolated} frames with planes inserted"
    );
}

#[test]
fn static_mode_equals_streaming_on_every_frame_of_the_matrix() {
    let volumes = volumes();
    let cases = cases(&volumes);
    let (mut served, mut plain, mut translucent) = (0, 0, 0);
    for (k, case) in cases.iter().enumerate() {
        let volume = &volumes[case.volume].0;
        let Some(prepared) = StaticVolume::prepare(volume, &case.settings).unwrap() else {
            // A projection, or a composite lit in double precision: streams.
            assert!(
                !matches!(case.settings.blend, Blend::Surface),
                "frame {k}: every surface frame has a static mode"
            );
            continue;
        };
        translucent += matches!(prepared, StaticVolume::Translucent(_)) as usize;
        // The frame itself (lit frames stream back), and the same frame
        // without axis lights and cuts, which the classification can serve.
        let without = RenderSettings {
            axis_lights: AxisLights::default(),
            cut_away: CutAway::default(),
            ..case.settings
        };
        for s in [&case.settings, &without] {
            let serves = prepared.serves(s).unwrap();
            served += serves as usize;
            plain += (!render(volume, s).unwrap().plan.is_lit()) as usize;
            assert!(
                same(&prepared.render(s).unwrap(), &render(volume, s).unwrap()),
                "frame {k} (served from the classification: {serves}): {s:?}"
            );
        }
    }
    // Static mode drew most plain frames from its classification, not by
    // streaming; composite frames were among them.
    assert!(
        served * 3 >= plain * 2,
        "{served} of {plain} plain frames served"
    );
    assert!(translucent >= 3, "{translucent} translucent static frames");
}

#[test]
fn threads_and_cpu_level_change_no_byte_on_the_matrix() {
    let volumes = volumes();
    for (k, case) in cases(&volumes).iter().enumerate() {
        let volume = &volumes[case.volume].0;
        let s = &case.settings;
        let one_scalar = RenderSettings {
            threads: 1,
            cpu: Some(CpuLevel::Scalar),
            ..*s
        };
        assert!(
            same(
                &render(volume, s).unwrap(),
                &render(volume, &one_scalar).unwrap()
            ),
            "frame {k}: {s:?}"
        );
    }
}

#[test]
fn a_cpu_level_this_machine_lacks_is_refused_by_name() {
    let volume = &volumes()[0].0;
    let best = CpuLevel::detect();
    match CpuLevel::ALL.into_iter().find(|&l| l > best) {
        Some(beyond) => {
            let s = RenderSettings {
                cpu: Some(beyond),
                ..RenderSettings::default()
            };
            let e = render(volume, &s).unwrap_err().to_string();
            assert!(e.contains("cpu") && e.contains(beyond.name()), "{e}");
        }
        None => {
            // This CPU runs every level: each is accepted.
            for level in CpuLevel::ALL {
                let s = RenderSettings {
                    cpu: Some(level),
                    image_size: [32, 32],
                    ..RenderSettings::default()
                };
                assert!(render(volume, &s).is_ok());
            }
        }
    }
}
