use super::*;
use crate::cut_away::{Cut, CutAway, CutShows};
use crate::gradient_calculator::GradientEstimator;
use crate::lights_and_shadows::AxisLights;
use crate::plane_interpolator::Interpolation;
use crate::render::{plan, render, RenderSettings};
use crate::shear_warp::Reduction;
use crate::test_support::{random_volume, SplitMix64};
use crate::voxeliser::GeneratedVolume;

/// The slab element `rank` of `elements` holds: its planes with their ghosts.
fn slab_of(
    volume: &Volume,
    plan: &FramePlan,
    elements: usize,
    rank: usize,
) -> (Range<usize>, Volume) {
    let [nx, ny, nz] = volume.dims();
    let (own, held) = element_planes(nz, elements, rank, ghosts_to_read(&plan.estimator));
    let voxels = volume.voxels()[held.start * nx * ny..held.end * nx * ny].to_vec();
    (
        own,
        Volume::slab(volume.dims(), volume.spacing(), held, voxels).unwrap(),
    )
}

/// Each element's own grid planes and its grid slab.
type Slabs = Vec<(Range<usize>, Volume)>;

/// The plan, each element's prepared slab and the combined column extents.
fn elements_of(
    volume: &Volume,
    settings: &RenderSettings,
    elements: usize,
) -> (FramePlan, Slabs, Option<ColumnExtents>) {
    let plan = plan(volume, settings).unwrap();
    let slabs: Vec<(Range<usize>, Volume)> = (0..elements)
        .map(|r| {
            let (own, slab) = slab_of(volume, &plan, elements, r);
            let (grid, grid_own) = prepare_element(&slab, &plan, own).unwrap();
            (grid_own, grid)
        })
        .collect();
    let segments: Option<Vec<ColumnSegment>> = slabs
        .iter()
        .map(|(own, slab)| column_segment(slab, &plan, own.clone()))
        .collect();
    let columns = segments.map(|s| ColumnSegment::combine(&s, plan.dims[2]).unwrap());
    (plan, slabs, columns)
}

/// Render `volume` as `elements` separate elements, each holding only its
/// slab: keys merged first, then each element shades only the pixels it
/// won (the MPI ranks' order).
fn deferred_frame(volume: &Volume, settings: &RenderSettings, elements: usize) -> Frame {
    let (plan, slabs, columns) = elements_of(volume, settings, elements);
    let keys: Vec<ElementKeys> = slabs
        .iter()
        .map(|(own, grid)| element_keys(grid, &plan, own.clone()).unwrap())
        .collect();
    let n = keys[0].keys.len();
    let winner: Vec<Option<usize>> = (0..n)
        .map(|i| {
            (0..elements)
                .min_by_key(|&r| keys[r].keys[i])
                .filter(|&r| keys[r].keys[i] != EMPTY)
        })
        .collect();
    let mut shades = vec![0u8; n];
    for (r, (_, grid)) in slabs.iter().enumerate() {
        let won: Vec<bool> = winner.iter().map(|&w| w == Some(r)).collect();
        let mine = shade_won(grid, &plan, &keys[r], &won, columns.as_ref()).unwrap();
        for i in (0..n).filter(|&i| won[i]) {
            shades[i] = mine[i];
        }
    }
    finish_frame(
        &plan,
        winner.iter().map(Option::is_some).collect(),
        shades,
        StageTimings::default(),
    )
}

/// Render `volume` by [`render_in_slabs`], one slab of `elements` made at
/// a time; each slab is asked for once (twice with ±z shadows).
fn in_slabs(volume: &Volume, settings: &RenderSettings, elements: usize) -> Frame {
    let p = plan(volume, settings).unwrap();
    let mut asked = vec![0; elements];
    let mut last: Option<Range<usize>> = None;
    let frame = render_in_slabs::<Error>(&p, elements, |r, previous| {
        asked[r] += 1;
        // The slab given last comes back, done with.
        assert_eq!(previous.map(|v| v.held_planes()), last.take());
        let slab = slab_of(volume, &p, elements, r).1;
        last = Some(slab.held_planes());
        Ok(slab)
    })
    .unwrap();
    let reads = if needs_columns(&p) { 2 } else { 1 };
    assert_eq!(asked, vec![reads; elements], "each slab asked for {reads}×");
    frame
}

#[test]
fn column_segments_combine_to_the_whole_volumes_extents() {
    let mut rng = SplitMix64(7);
    for case in 0..40 {
        let nz = 1 + (rng.next_u64() % 23) as usize;
        let dims = [1 + (rng.next_u64() % 70) as usize, 3, nz];
        // Sparse, dense and striped columns: runs of every length.
        let density = rng.next_f64();
        let volume = Volume::from_fn(dims, [1.0; 3], |x, y, z| {
            let h = (x * 31 + y * 17 + z * 7 + case * 13) % 11;
            if (h as f64) < density * 11.0 {
                200
            } else {
                10
            }
        })
        .unwrap();
        let mut s = RenderSettings {
            threshold: 128,
            image_size: [32, 32],
            ..RenderSettings::default()
        };
        s.axis_lights = AxisLights::parse("+z,-z", true).unwrap();
        let p = plan(&volume, &s).unwrap();
        let whole = ColumnExtents::compute([dims[0], dims[1], nz], 1, |z, y, row| {
            for (x, o) in row.iter_mut().enumerate() {
                *o = volume.get(x, y, z).unwrap() >= 128;
            }
        });
        for elements in [1, 2, 3, 5, nz].map(|e| e.min(nz)) {
            let segments: Vec<ColumnSegment> = (0..elements)
                .map(|r| {
                    let (own, _) = element_planes(nz, elements, r, 0);
                    column_segment(&volume, &p, own).unwrap()
                })
                .collect();
            assert_eq!(
                ColumnSegment::combine(&segments, nz).unwrap(),
                whole,
                "case {case}, dims {dims:?}, {elements} elements"
            );
        }
    }
}

#[test]
fn segments_that_do_not_tile_the_volume_are_refused() {
    let volume = random_volume([8, 8, 8], 3);
    let s = RenderSettings {
        axis_lights: AxisLights::parse("+z", true).unwrap(),
        ..RenderSettings::default()
    };
    let p = plan(&volume, &s).unwrap();
    let a = column_segment(&volume, &p, 0..3).unwrap();
    let b = column_segment(&volume, &p, 4..8).unwrap();
    assert!(
        ColumnSegment::combine(&[a.clone(), b.clone()], 8).is_err(),
        "a gap"
    );
    assert!(ColumnSegment::combine(&[b, a], 8).is_err(), "out of order");
}

#[test]
fn separate_elements_merged_sort_last_equal_one_process() {
    let ellipsoid = GeneratedVolume::parse("ellipsoid:size=41,37,35,supersample=2")
        .unwrap()
        .voxelise(2)
        .unwrap();
    let noisy = random_volume([30, 26, 33], 11);
    let cut = CutAway::new(&[Cut::parse("box:0,0,0,20,18,16").unwrap()], CutShows::Grey).unwrap();
    let surface_cut = CutAway::new(
        &[Cut::parse("halfspace:1,0.5,0,18").unwrap()],
        CutShows::Surface,
    )
    .unwrap();
    let mut cases = Vec::new();
    for (name, volume, threshold) in [("ellipsoid", &ellipsoid, 128u8), ("noise", &noisy, 140)] {
        for (estimator, rotate, zoom, lights, cut) in [
            ("cubic", [0.0, 0.0, 0.0], Some(1.0), "", None),
            ("central", [30.0, -40.0, 10.0], Some(2.5), "+z", Some(&cut)),
            ("farid5", [100.0, 20.0, -60.0], None, "-z,+x", None),
            (
                "sobel",
                [-170.0, 75.0, 5.0],
                Some(0.7),
                "+z,-z,-y",
                Some(&surface_cut),
            ),
            (
                "binomial5",
                [45.0, 45.0, 45.0],
                Some(1.3),
                "-x,+y,-z",
                Some(&cut),
            ),
        ] {
            let mut s = RenderSettings {
                estimator: GradientEstimator::parse(estimator).unwrap(),
                rotation_degrees: rotate,
                zoom,
                threshold,
                image_size: [96, 80],
                threads: 2,
                ..RenderSettings::default()
            };
            if !lights.is_empty() {
                s.axis_lights = AxisLights::parse(lights, true).unwrap();
            }
            if let Some(c) = cut {
                s.cut_away = *c;
            }
            cases.push((name, volume, s));
        }
    }
    // Thick slices: planes inserted along z (linear, cubic) and along x.
    let thick = random_volume([24, 22, 13], 4)
        .with_spacing([0.8, 0.8, 3.1])
        .unwrap();
    let thick_x = random_volume([9, 20, 18], 6)
        .with_spacing([2.9, 1.0, 1.0])
        .unwrap();
    for (name, volume, interpolation, lights) in [
        ("thick linear", &thick, Interpolation::Linear, "+z"),
        ("thick cubic", &thick, Interpolation::Cubic, "-z,+x"),
        ("thick along x", &thick_x, Interpolation::Cubic, "+z,-y"),
    ] {
        let s = RenderSettings {
            estimator: GradientEstimator::parse("farid5").unwrap(),
            rotation_degrees: [20.0, 35.0, -10.0],
            interpolation,
            threshold: 140,
            image_size: [90, 90],
            axis_lights: AxisLights::parse(lights, true).unwrap(),
            threads: 2,
            ..RenderSettings::default()
        };
        assert!(
            plan(volume, &s).unwrap().resample.is_some(),
            "{name} inserts planes"
        );
        cases.push((name, volume, s));
    }
    for (name, volume, s) in &cases {
        let one = render(volume, s).unwrap();
        assert!(
            one.covered_pixels() > 50,
            "{name}, {:?}: the case draws something ({} pixels)",
            s.estimator,
            one.covered_pixels()
        );
        for elements in [1, 2, 3, 4, 7] {
            let deferred = deferred_frame(volume, s, elements);
            assert_eq!(
                deferred.image, one.image,
                "{name}, {:?}, {elements} elements, deferred shading",
                s.estimator
            );
            assert_eq!(
                in_slabs(volume, s, elements).image,
                one.image,
                "{name}, {:?}, {elements} elements, one slab at a time",
                s.estimator
            );
        }
    }
}

#[test]
fn an_element_without_its_ghost_planes_or_with_another_blend_is_refused() {
    let volume = random_volume([16, 16, 16], 5);
    let s = RenderSettings::default();
    let p = plan(&volume, &s).unwrap();
    // Planes 4..8 without the ghosts the 5×5×5 default needs.
    let voxels = volume.voxels()[4 * 256..8 * 256].to_vec();
    let bare = Volume::slab([16; 3], [1.0; 3], 4..8, voxels).unwrap();
    let e = element_keys(&bare, &p, 4..8).unwrap_err();
    assert!(e.to_string().contains("slab planes 2..10"), "{e}");
    let mip = RenderSettings {
        blend: crate::render::Blend::Projection(
            crate::render::Reduction::Maximum,
            Default::default(),
        ),
        ..s
    };
    let p = plan(&volume, &mip).unwrap();
    let e = element_keys(&volume, &p, 0..16).unwrap_err();
    assert!(e.to_string().contains("blend is mip"), "{e}");
}

#[test]
fn a_slab_reads_its_own_planes_by_their_whole_volume_positions() {
    let volume = random_volume([5, 4, 9], 2);
    let slab = Volume::slab([5, 4, 9], [1.0; 3], 3..6, volume.voxels()[60..120].to_vec()).unwrap();
    assert_eq!(slab.held_planes(), 3..6);
    assert!(!slab.is_whole() && volume.is_whole());
    assert_eq!(slab.plane(4), volume.plane(4));
    assert_eq!(slab.get(2, 3, 5), volume.get(2, 3, 5));
    assert_eq!(slab.histogram_of(3..6), volume.histogram_of(3..6));
    assert!(Volume::slab([5, 4, 9], [1.0; 3], 6..6, Vec::new()).is_err());
    assert!(Volume::slab([5, 4, 9], [1.0; 3], 8..10, vec![0; 40]).is_err());
    assert!(Volume::slab([5, 4, 9], [1.0; 3], 3..6, vec![0; 59]).is_err());
}

#[test]
fn generated_planes_equal_those_planes_of_the_whole_volume() {
    let g = GeneratedVolume::parse("torus:size=30,28,26").unwrap();
    let whole = g.voxelise(1).unwrap();
    let part = g.voxelise_planes(7..19, 2).unwrap();
    assert_eq!(part.held_planes(), 7..19);
    assert_eq!(part.voxels(), &whole.voxels()[7 * 840..19 * 840]);
    let phantom = crate::voxeliser::noisy_phantom([20, 18, 16], 3, 1).unwrap();
    let part = crate::voxeliser::noisy_phantom_planes([20, 18, 16], 3, 5..16, 2).unwrap();
    assert_eq!(part.voxels(), &phantom.voxels()[5 * 360..]);
    let vessels = crate::voxeliser::vessel_phantom([20, 18, 16], 3, 1).unwrap();
    let part = crate::voxeliser::vessel_phantom_planes([20, 18, 16], 3, 0..4, 2).unwrap();
    assert_eq!(part.voxels(), &vessels.voxels()[..4 * 360]);
}

/// A projection frame of `elements` elements, each projecting its slab
/// (one held at a time), merged last element first.
#[test]
fn projections_of_separate_elements_merged_equal_one_process() {
    use crate::render::Blend;
    use crate::transfer_function::ColourMap;
    let vessels = crate::voxeliser::vessel_phantom([36, 30, 40], 2, 2).unwrap();
    let thick = random_volume([20, 18, 11], 8)
        .with_spacing([0.9, 0.9, 2.8])
        .unwrap();
    // Views whose principal axis is z, x and y (the a or b axis is then z).
    let views = [
        [10.0, 5.0, 0.0],
        [0.0, 80.0, 10.0],
        [75.0, 0.0, 20.0],
        [30.0, 130.0, -40.0],
    ];
    let mut checked = 0;
    for (volume, interpolation) in [
        (&vessels, Interpolation::None),
        (&thick, Interpolation::Linear),
    ] {
        for (v, rotation) in views.iter().enumerate() {
            for (blend, depth_cue) in [
                (
                    Blend::Projection(Reduction::Maximum, ColourMap::default()),
                    0.0,
                ),
                (
                    Blend::Projection(Reduction::Maximum, ColourMap::parse("hot").unwrap()),
                    0.4,
                ),
                (
                    Blend::Projection(Reduction::Minimum, ColourMap::default()),
                    0.0,
                ),
            ] {
                // Fitted, and magnified: the intermediate image at 2 or more pixels a voxel.
                for zoom in [None, Some(3.0)] {
                    let s = RenderSettings {
                        rotation_degrees: *rotation,
                        blend,
                        depth_cue,
                        interpolation,
                        image_size: [70, 60],
                        zoom,
                        threads: 1 + v % 2,
                        ..RenderSettings::default()
                    };
                    let one = render(volume, &s).unwrap();
                    let p = plan(volume, &s).unwrap();
                    if let (Some(_), BlendStage::Projection(pp)) = (zoom, &p.blend) {
                        assert!(pp.density >= 2, "view {rotation:?}: density {}", pp.density);
                    }
                    for elements in [1, 2, 3, 5] {
                        let frame = in_slabs(volume, &s, elements);
                        assert_eq!(
                        (frame.image, frame.colour),
                        (one.image.clone(), one.colour.clone()),
                        "view {rotation:?}, {elements} elements, cue {depth_cue}, zoom {zoom:?}"
                    );
                        checked += 1;
                    }
                }
            }
        }
    }
    assert_eq!(checked, 2 * 4 * 3 * 2 * 4);
    let composite = RenderSettings {
        blend: Blend::Composite(Default::default()),
        ..RenderSettings::default()
    };
    let p = plan(&vessels, &composite).unwrap();
    let e = project_element(&vessels, &p, 0..40).unwrap_err();
    assert!(e.to_string().contains("blend is composite"), "{e}");
}

#[test]
fn composites_of_elements_in_turn_along_the_rays_equal_one_process() {
    use crate::render::{Blend, Compositing};
    use crate::transfer_function::{ColourMap, TransferFunction};
    let vessels = crate::voxeliser::vessel_phantom([34, 30, 38], 3, 2).unwrap();
    let thick = random_volume([20, 18, 11], 9)
        .with_spacing([0.9, 0.9, 2.8])
        .unwrap();
    let views = [
        [10.0, 5.0, 0.0],
        [170.0, -10.0, 5.0],
        [0.0, 80.0, 10.0],
        [0.0, -100.0, -10.0],
        [75.0, 0.0, 20.0],
        [-110.0, 5.0, -20.0],
        [30.0, 130.0, -40.0],
    ];
    let ramp = |text: &str| TransferFunction::parse_opacity(text).unwrap();
    let mut checked = 0;
    for (volume, interpolation) in [
        (&vessels, Interpolation::None),
        (&thick, Interpolation::Linear),
    ] {
        for (v, rotation) in views.iter().enumerate() {
            for (transfer, termination) in [
                (
                    TransferFunction {
                        opacity: ramp("60:0,160:0.4,255:0.9"),
                        ..TransferFunction::default()
                    },
                    0.99,
                ),
                (
                    TransferFunction {
                        opacity: ramp("40:0,120:1"),
                        colour: ColourMap::parse("hot").unwrap(),
                        gradient: Some(TransferFunction::parse_gradient("0:0.2,40:1").unwrap()),
                    },
                    0.9,
                ),
            ] {
                let s = RenderSettings {
                    rotation_degrees: *rotation,
                    blend: Blend::Composite(Compositing {
                        transfer,
                        termination,
                        ..Compositing::default()
                    }),
                    interpolation,
                    image_size: [64, 56],
                    threads: 1 + v % 2,
                    ..RenderSettings::default()
                };
                let one = render(volume, &s).unwrap();
                let p = plan(volume, &s).unwrap();
                for elements in [1, 2, 3, 4] {
                    let order = composite_order(&p, elements).unwrap();
                    let [w, h] = composite_size(&p).unwrap();
                    let mut acc = vec![[0f32; 4]; w * h];
                    for &r in &order {
                        let (own, slab) = slab_of(volume, &p, elements, r);
                        let (grid, grid_own) = prepare_element(&slab, &p, own).unwrap();
                        let element = classify_composite(&grid, &p, grid_own.clone()).unwrap();
                        // Turns a band of rows at a time (as the ranks pipeline them).
                        for rows in crate::processing_elements::slab_ranges(h, elements + 1) {
                            let band = &mut acc[rows.start * w..rows.end * w];
                            composite_turn(&p, &element, grid_own.clone(), rows, band).unwrap();
                        }
                    }
                    let frame = finish_composite_frame(&p, &acc).unwrap();
                    assert_eq!(
                        (frame.image, frame.colour),
                        (one.image.clone(), one.colour.clone()),
                        "view {rotation:?}, {elements} elements, termination {termination}"
                    );
                    checked += 1;
                }
            }
        }
    }
    assert_eq!(checked, 2 * 7 * 2 * 4);
}

/// Past 2³² voxels (2048 × 2048 × 1100, 4.6 GB; planes 1024 on past
/// 2³²): one process renders the surface, MIP and composite, each equal
/// byte for byte to the same volume as separate elements (slabs with their
/// ghost planes, merged sort-last: the MPI ranks' path). Winners past 2³²
/// show, and each recovered winner is an opaque voxel whose footprint holds
/// its pixel. Four elements, one slab held at a time: about 7 GB of
/// memory and two minutes.
#[test]
#[ignore = "needs 7 GB of memory and VOLSHADE_BIG=1; run with --run-ignored all"]
fn past_2_32_voxels_one_process_equals_separate_elements() {
    use crate::render::{Blend, Compositing};
    use crate::transfer_function::{ColourMap, TransferFunction};
    assert!(
        std::env::var_os("VOLSHADE_BIG").is_some(),
        "needs 7 GB of memory: set VOLSHADE_BIG=1"
    );
    const ELEMENTS: usize = 4;
    let dims = [2048, 2048, 1100];
    assert!(dims.iter().product::<usize>() as u64 > 1 << 32);
    // Spheres whose grey falls off from the centre, in planes across the stream.
    let volume = Volume::from_fn(dims, [1.0; 3], |x, y, z| {
        let r2 = |c: [f64; 3]| {
            (x as f64 - c[0]).powi(2) + (y as f64 - c[1]).powi(2) + (z as f64 - c[2]).powi(2)
        };
        let near = r2([700.0, 900.0, 300.0]).min(r2([1400.0, 1200.0, 1000.0]));
        (255.0 - near.sqrt() * 0.4).clamp(0.0, 255.0) as u8
    })
    .unwrap();
    // Seen from the far planes' side and from across them.
    let views = [[160.0, 30.0, 0.0], [-70.0, 15.0, 40.0]];
    for rotation in views {
        let base = RenderSettings {
            rotation_degrees: rotation,
            image_size: [256, 256],
            threshold: 128,
            threads: 2,
            surface: crate::render::SurfaceDetail::Voxel,
            ..RenderSettings::default()
        };
        let p = plan(&volume, &base).unwrap();
        let wide = p.wide_index.unwrap();
        // Every winner recovered: opaque, its footprint holding its pixel.
        let keys = element_keys(&volume, &p, 0..dims[2]).unwrap();
        let (mut past, mut won) = (0, 0);
        for (i, &key) in keys.keys.iter().enumerate() {
            if key == EMPTY {
                continue;
            }
            let (x, y) = (i % keys.width, i / keys.width);
            let index = wide.index(key, x, y) as usize;
            let q = [index % 2048, index / 2048 % 2048, index / (2048 * 2048)];
            assert!(q[2] < dims[2] && volume.get(q[0], q[1], q[2]).unwrap() >= 128);
            let at: [i64; 3] = std::array::from_fn(|out| {
                p.projection.origin[out]
                    + (0..3)
                        .map(|a| p.projection.step[a][out] * q[a] as i64)
                        .sum::<i64>()
            });
            assert_eq!(crate::control_unit::visibility_key(at[2], index), key);
            let mut holds = false;
            let [w, h] = p.base_size;
            match p.footprint.pixels() {
                1 => crate::control_unit::footprint::<1>(at[0], at[1], w, h, |j| holds |= j == i),
                _ => crate::control_unit::footprint::<2>(at[0], at[1], w, h, |j| holds |= j == i),
            }
            assert!(holds, "pixel ({x}, {y}): voxel {q:?}");
            past += (index as u64 >= 1 << 32) as usize;
            won += 1;
        }
        eprintln!("{rotation:?}: {won} pixels won, {past} by voxels past 2^32");
        assert!(past > 100, "{rotation:?}: {past} winners past 2^32");
        let one = render(&volume, &base).unwrap();
        assert!(
            one.covered_pixels() > 1000,
            "{rotation:?}: the spheres show"
        );
        // One slab in memory at a time.
        let elements = in_slabs(&volume, &base, ELEMENTS);
        assert_eq!(one.image, elements.image, "surface, {rotation:?}");
        eprintln!("surface {rotation:?}: equal");

        let mip = RenderSettings {
            blend: Blend::Projection(Reduction::Maximum, ColourMap::default()),
            ..base
        };
        let one = render(&volume, &mip).unwrap();
        let frame = in_slabs(&volume, &mip, ELEMENTS);
        assert_eq!(one.image, frame.image, "MIP, {rotation:?}");
        eprintln!("MIP {rotation:?}: equal");

        let composite = RenderSettings {
            blend: Blend::Composite(Compositing {
                transfer: TransferFunction {
                    opacity: TransferFunction::parse_opacity("200:0,255:0.6").unwrap(),
                    ..TransferFunction::default()
                },
                ..Compositing::default()
            }),
            ..base
        };
        let one = render(&volume, &composite).unwrap();
        let frame = in_slabs(&volume, &composite, ELEMENTS);
        assert_eq!(one.image, frame.image, "composite, {rotation:?}");
        eprintln!("composite {rotation:?}: equal");
    }
}
