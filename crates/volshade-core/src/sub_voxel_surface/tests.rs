//! Sub-voxel surfaces against references computed here, not by the
//! pipeline: the analytic sphere's exact silhouette (each pixel's covered
//! fraction of the exact disc, 16 × 16 points) and its shade from the exact
//! normal through the frame's lighting model; and the equivalences every
//! stage keeps (threads, CPU levels, static = streaming).

use crate::classified_volume::ClassifiedVolume;
use crate::frame_plan::{
    plan, BlendStage, Light, Lights, RenderSettings, SurfaceDetail, SurfaceStage,
};
use crate::lighting::LightingModel;
use crate::render::render;
use crate::simd::CpuLevel;
use crate::volume::Volume;
use crate::voxeliser::GeneratedVolume;

/// The light: `--light view:-0.4,0.5,1 --ambient 0.1 --diffuse 0.75
/// --specular 0.25 --shininess 24`.
fn lit(surface: SurfaceDetail) -> RenderSettings {
    RenderSettings {
        light: Light::View([-0.4, 0.5, 1.0]),
        lighting: LightingModel {
            ambient: 0.1,
            diffuse: 0.75,
            specular: 0.25,
            shininess: 24.0,
            ..LightingModel::default()
        },
        image_size: [512, 512],
        threads: 2,
        surface,
        ..RenderSettings::default()
    }
}

/// (mean silhouette error in voxels, mean shading error in grey levels
/// inside the silhouette) of a sphere of `radius` voxels centred in a
/// `size`³ grid, rendered at `zoom` from the front.
fn sphere_errors(size: usize, radius: f64, zoom: f64, surface: SurfaceDetail) -> (f64, f64) {
    let volume = GeneratedVolume::parse(&format!("sphere:size={size},radius={radius}"))
        .unwrap()
        .voxelise(2)
        .unwrap();
    let settings = RenderSettings {
        zoom: Some(zoom),
        ..lit(surface)
    };
    let centre = [(size as f64 - 1.0) / 2.0; 3];
    let (silhouette, shading, _) = errors(&volume, centre, radius, &settings);
    (silhouette, shading)
}

/// `settings` with every hit shaded 255: its coverage alone.
fn unlit(settings: &RenderSettings) -> RenderSettings {
    RenderSettings {
        lighting: LightingModel {
            ambient: 1.0,
            diffuse: 0.0,
            specular: 0.0,
            ..settings.lighting
        },
        ..*settings
    }
}

/// (mean silhouette error in mm, mean shading error in grey levels inside
/// the silhouette, and its banding: the RMS over the image's rows of each
/// row's mean signed error) of `settings`' frame of a sphere of `radius`
/// mm whose centre is voxel `centre` (indices of `volume`'s stored grid).
fn errors(
    volume: &Volume,
    centre: [f64; 3],
    radius: f64,
    settings: &RenderSettings,
) -> (f64, f64, f64) {
    let zoom = settings.zoom.unwrap();
    let frame = render(volume, settings).unwrap();
    let flat = unlit(settings);
    let coverage = render(volume, &flat).unwrap();
    let p = plan(volume, settings).unwrap();
    let Lights::One(lighting) = &p.lights else {
        panic!("one light")
    };
    // Where the centre lands in the output image (the plan's grid may hold
    // inserted planes), and pixels per mm.
    let centre = p.resample.map_or(centre, |r| r.scale(centre));
    let one = crate::axonometric_projection::ONE as f64;
    let base: Vec<f64> = (0..2)
        .map(|out| {
            (p.projection.origin[out] as f64
                + (0..3)
                    .map(|a| p.projection.step[a][out] as f64 * centre[a])
                    .sum::<f64>())
                / one
        })
        .collect();
    let [w, h] = p.image_size;
    let cx = w as f64 / 2.0 + (base[0] - p.base_size[0] as f64 / 2.0) * p.magnification;
    let cy = h as f64 / 2.0 + (base[1] - p.base_size[1] as f64 / 2.0) * p.magnification;
    assert!((p.scale - zoom).abs() < 1e-9);
    let r = radius * zoom;
    let (mut area_error, mut shade_error, mut inside) = (0.0, 0.0, 0usize);
    let mut rows = vec![(0.0, 0usize); h];
    for y in 0..h {
        for x in 0..w {
            let i = x + w * y;
            let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
            let exact = {
                let n = 16;
                let mut hits = 0;
                for sy in 0..n {
                    for sx in 0..n {
                        let ox = dx - 0.5 + (sx as f64 + 0.5) / n as f64;
                        let oy = dy - 0.5 + (sy as f64 + 0.5) / n as f64;
                        hits += (ox * ox + oy * oy < r * r) as usize;
                    }
                }
                hits as f64 / (n * n) as f64
            };
            area_error += (coverage.image.pixels[i] as f64 / 255.0 - exact).abs();
            // Shading, two pixels or more inside the silhouette.
            let d = (dx * dx + dy * dy).sqrt();
            if d + 2.0 < r {
                let (u, v) = (dx / zoom, dy / zoom);
                // The normal in view coordinates, then in the volume's
                // (view = R · physical), where the frame's lighting is.
                let view = [
                    u / radius,
                    v / radius,
                    -(radius * radius - u * u - v * v).sqrt() / radius,
                ];
                let r = p.rotation;
                let normal: [f64; 3] =
                    std::array::from_fn(|c| (0..3).map(|k| r[k][c] * view[k]).sum());
                let want = lighting.shade_normal(normal) as f64;
                shade_error += (frame.image.pixels[i] as f64 - want).abs();
                rows[y].0 += frame.image.pixels[i] as f64 - want;
                rows[y].1 += 1;
                inside += 1;
            }
        }
    }
    let perimeter = 2.0 * std::f64::consts::PI * r;
    let rows: Vec<f64> = rows
        .iter()
        .filter(|r| r.1 >= 20)
        .map(|r| r.0 / r.1 as f64)
        .collect();
    let banding = (rows.iter().map(|m| m * m).sum::<f64>() / rows.len() as f64).sqrt();
    (
        area_error / perimeter / zoom,
        shade_error / inside as f64,
        banding,
    )
}

#[test]
fn the_sphere_at_zoom_9_6_has_its_exact_silhouette_and_shading() {
    let (silhouette, shading) = sphere_errors(64, 24.0, 9.6, SurfaceDetail::SubVoxel);
    assert!(silhouette <= 0.15, "silhouette error {silhouette:.3} voxel");
    assert!(shading <= 1.5, "shading error {shading:.2} grey levels");
    // The paper's voxel surface, for contrast: facets a voxel wide.
    let (voxel_silhouette, voxel_shading) = sphere_errors(64, 24.0, 9.6, SurfaceDetail::Voxel);
    assert!(
        voxel_silhouette > 2.0 * silhouette,
        "{voxel_silhouette} vs {silhouette}"
    );
    assert!(voxel_shading > shading, "{voxel_shading} vs {shading}");
}

#[test]
fn the_sphere_at_zoom_4_6_has_its_exact_silhouette_and_shading() {
    let (silhouette, shading) = sphere_errors(128, 50.0, 4.6, SurfaceDetail::SubVoxel);
    assert!(silhouette <= 0.15, "silhouette error {silhouette:.3} voxel");
    assert!(shading <= 1.5, "shading error {shading:.2} grey levels");
}

/// A sphere of radius 20 mm as a scanner with 1 × 1 × `slice` mm voxels
/// records it: each voxel's grey the fraction of its box inside the sphere
/// (4 × 4 × 8 points), its centre off the grid.
fn thick_sphere(slice: f64) -> (Volume, [f64; 3]) {
    let n = 56;
    let nz = (n as f64 / slice).ceil() as usize;
    let centre_mm = [27.3, 27.6, 27.9];
    let volume = Volume::from_fn([n, n, nz], [1.0, 1.0, slice], |x, y, z| {
        let mut inside = 0;
        for i in 0..4 * 4 * 8 {
            let offset = [
                (i % 4) as f64 / 4.0,
                (i / 4 % 4) as f64 / 4.0,
                (i / 16) as f64 / 8.0,
            ];
            let q = [
                x as f64 - 0.375 + offset[0],
                y as f64 - 0.375 + offset[1],
                (z as f64 - 0.4375 + offset[2]) * slice,
            ];
            let r2: f64 = (0..3).map(|a| (q[a] - centre_mm[a]).powi(2)).sum();
            inside += (r2 < 400.0) as u32;
        }
        (255.0 * inside as f64 / 128.0).round() as u8
    })
    .unwrap();
    let centre = [centre_mm[0], centre_mm[1], centre_mm[2] / slice];
    (volume, centre)
}

/// Thick slices, seen from the side with the slices along the image's rows
/// (and turned 35° in the image): the planes the interpolator inserts are
/// shaded from the stored grid's gradients interpolated across the slices,
/// so the shade keeps no terraces. Measured: mean errors 0.29–0.72 grey
/// levels and banding (the RMS of each row's mean error) 1.3 and 2.5 at 3
/// and 5 mm slices; the estimator on the inserted planes, which stepped at
/// every slice, gave 0.85–3.0 and 3.9.
#[test]
fn thick_slices_shade_without_terraces_at_every_slice() {
    let settings = |rotation: [f64; 3]| RenderSettings {
        zoom: Some(6.0),
        threshold: 128,
        rotation_degrees: rotation,
        ..lit(SurfaceDetail::SubVoxel)
    };
    for slice in [1.0, 3.0, 5.0] {
        let (volume, centre) = thick_sphere(slice);
        for rotation in [[90.0, 0.0, 0.0], [90.0, 0.0, 35.0]] {
            let s = settings(rotation);
            let p = plan(&volume, &s).unwrap();
            let asked = (slice > 1.0).then_some((2, slice as usize));
            assert_eq!(p.resample.map(|r| (r.axis, r.factor)), asked);
            let (silhouette, shading, banding) = errors(&volume, centre, 20.0, &s);
            eprintln!(
                "{slice} mm slices, {rotation:?}: silhouette {silhouette:.3} mm, shading {shading:.2}, banding {banding:.2}"
            );
            assert!(
                silhouette <= 0.05 * slice.max(3.0),
                "{slice} mm: silhouette {silhouette:.3} mm"
            );
            // Banding where the rows run along the slices.
            let rows_along_slices = rotation[2] == 0.0;
            assert!(
                shading <= 0.16 * slice && (!rows_along_slices || banding <= 0.6 * slice),
                "{slice} mm slices, {rotation:?}: shading error {shading:.2}, banding {banding:.2}"
            );
        }
    }
}

#[test]
fn sub_voxel_frames_are_the_same_bytes_on_any_thread_count_cpu_level_and_mode() {
    let volume = GeneratedVolume::parse("torus:size=40,supersample=4")
        .unwrap()
        .voxelise(2)
        .unwrap();
    for rotation in [[0.0, 0.0, 0.0], [60.0, 20.0, 0.0], [-35.0, 140.0, 75.0]] {
        for zoom in [None, Some(1.0), Some(7.5)] {
            let settings = RenderSettings {
                rotation_degrees: rotation,
                zoom,
                image_size: [160, 120],
                surface: SurfaceDetail::SubVoxel,
                ..RenderSettings::default()
            };
            let p = plan(&volume, &settings).unwrap();
            assert!(matches!(
                p.blend,
                BlendStage::Surface(SurfaceStage::SubVoxel(_))
            ));
            let one = render(
                &volume,
                &RenderSettings {
                    threads: 1,
                    ..settings
                },
            )
            .unwrap();
            assert!(one.covered_pixels() > 0);
            for threads in [2, 3, 7] {
                let many = render(
                    &volume,
                    &RenderSettings {
                        threads,
                        ..settings
                    },
                )
                .unwrap();
                assert_eq!(
                    one.image, many.image,
                    "{threads} threads, {rotation:?} {zoom:?}"
                );
            }
            for level in CpuLevel::available() {
                let at = render(
                    &volume,
                    &RenderSettings {
                        cpu: Some(level),
                        ..settings
                    },
                )
                .unwrap();
                assert_eq!(one.image, at.image, "{level:?}");
            }
            let classified = ClassifiedVolume::prepare(
                &volume,
                settings.threshold,
                settings.estimator,
                settings.interpolation,
                2,
            )
            .unwrap();
            assert_eq!(
                one.image,
                classified.render(&settings).unwrap().image,
                "static"
            );
        }
    }
}

#[test]
fn frames_the_stage_cannot_shade_keep_the_voxel_surface() {
    let volume = GeneratedVolume::parse("sphere:size=32")
        .unwrap()
        .voxelise(1)
        .unwrap();
    let lit = RenderSettings {
        axis_lights: crate::lights_and_shadows::AxisLights::parse("+x", true).unwrap(),
        surface: SurfaceDetail::SubVoxel,
        ..RenderSettings::default()
    };
    let p = plan(&volume, &lit).unwrap();
    assert_eq!(p.blend, BlendStage::Surface(SurfaceStage::Voxel));
    let voxel = render(
        &volume,
        &RenderSettings {
            surface: SurfaceDetail::Voxel,
            ..lit
        },
    )
    .unwrap();
    assert_eq!(render(&volume, &lit).unwrap().image, voxel.image);
}

/// (mean silhouette error in voxels, mean shading error in grey levels two
/// pixels or more inside the silhouette) of a frame of the generated
/// `solid` (spacing 1) against the solid itself: each output pixel's ray
/// (the plan's projection inverted here) meets the exact surface by sphere
/// tracing its exact distance; a pixel's exact coverage is the fraction of
/// 4 × 4 sub-pixel rays that meet it (traced only near the silhouette), and
/// its shade the lighting of the exact normal there. The silhouette's length
/// is the sub-pixel hit grids' transitions × π/4 (its mean over
/// orientations) / 3 (the gaps within a pixel's row of four): on the sphere
/// this gives the analytic disc's errors to 2 %.
fn solid_errors(spec: &str, settings: &RenderSettings) -> (f64, f64) {
    let generated = GeneratedVolume::parse(spec).unwrap();
    let volume = generated.voxelise(2).unwrap();
    let frame = render(&volume, settings).unwrap();
    let flat = unlit(settings);
    let coverage = render(&volume, &flat).unwrap();
    let p = plan(&volume, settings).unwrap();
    let Lights::One(lighting) = &p.lights else {
        panic!("one light")
    };
    let one = crate::axonometric_projection::ONE as f64;
    // (X, Y, D) = o + M·q: the projection of voxel q, inverted.
    let m: [[f64; 3]; 3] =
        std::array::from_fn(|out| std::array::from_fn(|a| p.projection.step[a][out] as f64 / one));
    let o = p.projection.origin.map(|v| v as f64 / one);
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let inverse: [[f64; 3]; 3] = std::array::from_fn(|a| {
        std::array::from_fn(|out| {
            let (r1, r2) = ((out + 1) % 3, (out + 2) % 3);
            let (k1, k2) = ((a + 1) % 3, (a + 2) % 3);
            (m[r1][k1] * m[r2][k2] - m[r1][k2] * m[r2][k1]) / det
        })
    });
    let [w, h] = p.image_size;
    let [bw, bh] = p.base_size.map(|v| v as f64);
    let mag = p.magnification;
    let shape = generated.shape;
    let dims = volume.dims();
    // The first point where the ray through output position (x, y) meets
    // the solid, if it does.
    let hit = |x: f64, y: f64| -> Option<[f64; 3]> {
        let out = [
            bw / 2.0 + (x - w as f64 / 2.0) / mag,
            bh / 2.0 + (y - h as f64 / 2.0) / mag,
        ];
        let at = |d: f64| -> [f64; 3] {
            let v = [out[0] - o[0], out[1] - o[1], d - o[2]];
            std::array::from_fn(|a| (0..3).map(|k| inverse[a][k] * v[k]).sum())
        };
        // One unit of depth moves the point this far (voxels).
        let per_depth = (0..3).map(|a| inverse[a][2].powi(2)).sum::<f64>().sqrt();
        let span = dims.iter().map(|&n| n as f64).sum::<f64>() / per_depth;
        let mut d = -span;
        while d < span {
            let q = at(d);
            let distance = shape.distance_bound(q);
            if distance < 1e-7 {
                return Some(q);
            }
            d += distance / per_depth;
        }
        None
    };
    let (mut shade_error, mut inside) = (0.0, 0usize);
    let centres: Vec<Option<[f64; 3]>> = (0..w * h)
        .map(|i| hit((i % w) as f64 + 0.5, (i / w) as f64 + 0.5))
        .collect();
    let (mut area_error, mut transitions) = (0.0, 0usize);
    let near_edge = |x: usize, y: usize, reach: usize| {
        let here = centres[x + w * y].is_some();
        (y.saturating_sub(reach)..(y + reach + 1).min(h)).any(|yy| {
            (x.saturating_sub(reach)..(x + reach + 1).min(w))
                .any(|xx| centres[xx + w * yy].is_some() != here)
        })
    };
    for y in 0..h {
        for x in 0..w {
            let i = x + w * y;
            let exact = if near_edge(x, y, 1) {
                let n = 4;
                let grid: Vec<bool> = (0..n * n)
                    .map(|s| {
                        let sx = x as f64 + ((s % n) as f64 + 0.5) / n as f64;
                        let sy = y as f64 + ((s / n) as f64 + 0.5) / n as f64;
                        hit(sx, sy).is_some()
                    })
                    .collect();
                for s in 0..n * n {
                    if s % n + 1 < n && grid[s] != grid[s + 1] {
                        transitions += 1;
                    }
                    if s + n < n * n && grid[s] != grid[s + n] {
                        transitions += 1;
                    }
                }
                grid.iter().filter(|&&g| g).count() as f64 / (n * n) as f64
            } else if centres[i].is_some() {
                1.0
            } else {
                0.0
            };
            area_error += (coverage.image.pixels[i] as f64 / 255.0 - exact).abs();
            if let (Some(q), false) = (centres[i], near_edge(x, y, 2)) {
                let want = lighting.shade_normal(shape.normal(q)) as f64;
                shade_error += (frame.image.pixels[i] as f64 - want).abs();
                inside += 1;
            }
        }
    }
    assert!(inside > 1000, "{inside} pixels inside");
    // A row of 4 sub-pixel rays has 3 of the 4 gaps a curve can cross.
    let length = transitions as f64 * std::f64::consts::FRAC_PI_4 / 3.0;
    (area_error / length / p.scale, shade_error / inside as f64)
}

/// The analytic torus at two zooms and three views (face on, turned, edge
/// on), against its exact silhouette and shading: within the sphere's goal
/// of 0.15 voxel and 1.5 grey levels, where the paper's voxel surfaces are
/// voxel facets.
#[test]
fn the_torus_has_its_exact_silhouette_and_shading_at_every_zoom_and_view() {
    let spec = "torus:size=64,major=20,minor=8";
    for zoom in [4.0, 8.5] {
        for rotation in [[0.0, 0.0, 0.0], [55.0, 25.0, 0.0], [90.0, 0.0, 10.0]] {
            let settings = RenderSettings {
                zoom: Some(zoom),
                rotation_degrees: rotation,
                image_size: [256, 256],
                ..lit(SurfaceDetail::SubVoxel)
            };
            let (silhouette, shading) = solid_errors(spec, &settings);
            let voxel = RenderSettings {
                surface: SurfaceDetail::Voxel,
                ..settings
            };
            let (voxel_silhouette, voxel_shading) = solid_errors(spec, &voxel);
            eprintln!(
                "zoom {zoom}, {rotation:?}: silhouette {silhouette:.3} voxel, shading {shading:.2} (voxel surfaces {voxel_silhouette:.3}, {voxel_shading:.2})"
            );
            assert!(
                silhouette <= 0.15 && shading <= 1.5,
                "zoom {zoom}, {rotation:?}: silhouette {silhouette:.3} voxel, shading {shading:.2}"
            );
            assert!(voxel_silhouette > silhouette && voxel_shading > shading);
        }
    }
}
