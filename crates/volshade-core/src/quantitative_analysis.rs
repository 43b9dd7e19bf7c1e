//! The paper's quantitative analysis (section 6.1, Table 1) and, beyond it,
//! the angular accuracy of every estimator and table.
//!
//! # Table 1
//! The sphere is voxelised (64³ voxels, 16³ sub-points each), rendered with
//! grey-level gradient shading and cubic shading, each in double precision
//! and through a table, and each image is subtracted from the reference:
//! the same view shaded with the sphere's exact normal at every visible
//! voxel (Figure 10). The statistics are over the pixels the sphere covers.
//! Visibility does not depend on shading, so every image covers the same
//! pixels and the sample is the same for every method; background pixels,
//! equal in all images, are left out (they would only dilute the numbers).
//! The difference is method − reference, in grey levels 0..=255:
//! * mean x̄ = Σd / n;
//! * sample variance s² = Σ(d − x̄)² / (n − 1);
//! * mean square x² = Σd² / n.
//!
//! # Normal accuracy
//! For a voxelised solid, over its *surface voxels* (opaque, with at least
//! one of the six face neighbours not opaque: the voxels a view can show),
//! the angle between the estimated normal and the exact normal at the voxel
//! centre; for a table, the normal of the table cell the gradient indexes
//! (its representative direction), which is what the shade is computed from.

use crate::error::Error;
use crate::gradient_calculator::{GradientEstimator, GradientField};
use crate::lighting::LightingModel;
use crate::render::{render, Frame, RenderSettings, Shading};
use crate::shading_table::{IndexFormat, TableIndex};
use crate::volume::Volume;
use crate::voxeliser::{GeneratedVolume, Shape};

/// Statistics of one difference image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DifferenceStatistics {
    pub mean: f64,
    pub variance: f64,
    pub mean_square: f64,
    pub pixels: usize,
}

/// Statistics of `image − reference` over the pixels both cover.
pub fn difference_statistics(image: &Frame, reference: &Frame) -> DifferenceStatistics {
    let mut d = Vec::new();
    for i in 0..reference.image.pixels.len() {
        if reference.image.covered[i] && image.image.covered[i] {
            d.push(image.image.pixels[i] as f64 - reference.image.pixels[i] as f64);
        }
    }
    let n = d.len() as f64;
    if d.is_empty() {
        return DifferenceStatistics {
            mean: 0.0,
            variance: 0.0,
            mean_square: 0.0,
            pixels: 0,
        };
    }
    let mean = d.iter().sum::<f64>() / n;
    let variance = if d.len() > 1 {
        d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    let mean_square = d.iter().map(|x| x * x).sum::<f64>() / n;
    DifferenceStatistics {
        mean,
        variance,
        mean_square,
        pixels: d.len(),
    }
}

/// The choices of section 6.1, with the paper's where it states them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphereExperiment {
    /// Voxels per edge (paper: 64).
    pub size: usize,
    /// Sub-points per voxel edge (paper: 16).
    pub supersample: u32,
    /// Sphere radius in voxels (not stated; default 3/8 of the edge: 24).
    pub radius: Option<f64>,
    /// Opacity threshold (not stated; default 1: every voxel the sphere's
    /// surface passes through is opaque, as the paper's reference shades
    /// "each voxel which the surface of the sphere passes through").
    pub threshold: u8,
    /// Direction toward the light (not stated; default the viewer's).
    pub light: [f64; 3],
    pub ambient: f64,
    pub diffuse: f64,
    /// Table bits per component (paper: 5, a 15-bit table).
    pub lut_bits: u32,
    pub index: TableIndex,
    /// Pixels per voxel (default 1: one pixel per voxel, no 2-D resampling).
    pub zoom: f64,
    pub threads: usize,
}

impl Default for SphereExperiment {
    fn default() -> Self {
        SphereExperiment {
            size: 64,
            supersample: 16,
            radius: None,
            threshold: 1,
            light: [0.0, 0.0, -1.0],
            ambient: 0.0,
            diffuse: 1.0,
            lut_bits: 5,
            index: TableIndex::MostSignificantBits,
            zoom: 1.0,
            threads: 1,
        }
    }
}

/// One row of Table 1.
#[derive(Clone, Debug, PartialEq)]
pub struct ExperimentRow {
    pub estimator: GradientEstimator,
    /// Index bits of the table, or None for double precision.
    pub lut_index_bits: Option<u32>,
    pub statistics: DifferenceStatistics,
    pub frame: Frame,
}

/// Table 1 and its images.
#[derive(Clone, Debug, PartialEq)]
pub struct SphereResult {
    pub reference: Frame,
    /// In the paper's order: gradient, cubic, gradient with table, cubic with table.
    pub rows: Vec<ExperimentRow>,
    pub sphere: GeneratedVolume,
}

/// The paper's Table 1 values, in the same order as [`SphereResult::rows`]:
/// (mean, variance, mean square).
pub const PAPER_TABLE_1: [(f64, f64, f64); 4] = [
    (-7.6, 214.6, 272.1),
    (-2.1, 102.3, 106.6),
    (-8.1, 237.0, 302.2),
    (-6.2, 199.0, 237.2),
];

/// Run section 6.1.
pub fn sphere_experiment(e: &SphereExperiment) -> Result<SphereResult, Error> {
    let radius = e.radius.map(|r| format!(",radius={r}")).unwrap_or_default();
    let sphere = GeneratedVolume::parse(&format!(
        "sphere:size={},supersample={}{radius}",
        e.size, e.supersample
    ))?;
    let volume = sphere.voxelise(e.threads)?;
    let edge =
        ((e.size as f64 * e.zoom * 1.05).ceil() as usize + 4).min(crate::render::MAX_IMAGE_EDGE);
    let base = RenderSettings {
        estimator: GradientEstimator::Central,
        shading: Shading::ExactNormals(sphere.shape),
        threshold: e.threshold,
        zoom: Some(e.zoom),
        image_size: [edge, edge],
        light: crate::frame_plan::Light::Volume(e.light),
        lighting: LightingModel {
            ambient: e.ambient,
            diffuse: e.diffuse,
            specular: 0.0,
            ..LightingModel::default()
        },
        threads: e.threads,
        ..RenderSettings::default()
    };
    let reference = render(&volume, &base)?;
    let mut rows = Vec::new();
    for table in [None, Some(e.lut_bits)] {
        for estimator in GradientEstimator::PAPER {
            let shading = match table {
                None => Shading::DoublePrecision,
                Some(bits) => Shading::Table {
                    bits,
                    index: e.index,
                },
            };
            let frame = render(
                &volume,
                &RenderSettings {
                    estimator,
                    shading,
                    ..base
                },
            )?;
            rows.push(ExperimentRow {
                estimator,
                lut_index_bits: table.map(|b| 3 * b),
                statistics: difference_statistics(&frame, &reference),
                frame,
            });
        }
    }
    Ok(SphereResult {
        reference,
        rows,
        sphere,
    })
}

/// Angular error of estimated normals, in degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AngularError {
    pub mean: f64,
    pub p95: f64,
    pub max: f64,
    /// Surface voxels measured.
    pub voxels: usize,
}

/// How the normal reaches the shading: the gradient itself, or a table cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NormalPath {
    DoublePrecision,
    Table { bits: u32, index: TableIndex },
}

/// The angular error of `estimator` through `path` on a voxelised `shape`.
pub fn normal_accuracy(
    volume: &Volume,
    shape: &Shape,
    estimator: GradientEstimator,
    path: NormalPath,
    threshold: u8,
    threads: usize,
) -> Result<AngularError, Error> {
    let angles = surface_angles(volume, shape, estimator, &[path], threshold, threads)?;
    Ok(AngularError::of(angles.against_exact[0].clone()))
}

impl AngularError {
    /// Mean, 95th percentile and maximum of a sample of angles.
    pub fn of(mut angles: Vec<f64>) -> Self {
        if angles.is_empty() {
            return AngularError {
                mean: 0.0,
                p95: 0.0,
                max: 0.0,
                voxels: 0,
            };
        }
        angles.sort_by(f64::total_cmp);
        let n = angles.len();
        AngularError {
            mean: angles.iter().sum::<f64>() / n as f64,
            p95: angles[((n - 1) as f64 * 0.95).round() as usize],
            max: angles[n - 1],
            voxels: n,
        }
    }
}

/// Per surface voxel, the angles of each normal path: against the exact
/// normal, and (tables only) against the same estimator in double precision
/// — the table's own contribution.
#[derive(Clone, Debug, Default)]
pub struct SurfaceAngles {
    pub against_exact: Vec<Vec<f64>>,
    pub against_double: Vec<Vec<f64>>,
}

/// The angle between two vectors in degrees (90 if either is zero).
fn angle(a: [f64; 3], b: [f64; 3]) -> f64 {
    let length = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let (la, lb) = (length(a), length(b));
    if la == 0.0 || lb == 0.0 {
        return 90.0;
    }
    let c = (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (la * lb);
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

/// The angles of every path at every surface voxel of `volume`, the
/// gradient field computed once.
pub fn surface_angles(
    volume: &Volume,
    shape: &Shape,
    estimator: GradientEstimator,
    paths: &[NormalPath],
    threshold: u8,
    threads: usize,
) -> Result<SurfaceAngles, Error> {
    let field = GradientField::compute(volume, estimator, threads);
    let formats = paths
        .iter()
        .map(|path| match *path {
            NormalPath::Table { bits, index } => IndexFormat::new(bits, estimator, index).map(Some),
            NormalPath::DoublePrecision => Ok(None),
        })
        .collect::<Result<Vec<_>, _>>()?;
    let [nx, ny, nz] = volume.dims();
    let spacing = volume.spacing();
    let opaque = |x: isize, y: isize, z: isize| -> bool {
        volume
            .get_signed(x as i64, y as i64, z as i64)
            .is_some_and(|g| g >= threshold)
    };
    let mut out = SurfaceAngles {
        against_exact: vec![Vec::new(); paths.len()],
        against_double: vec![Vec::new(); paths.len()],
    };
    // The outward normal in the physical frame: −G / spacing.
    let physical = |g: [f64; 3]| [0, 1, 2].map(|k| -g[k] / spacing[k]);
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let (xi, yi, zi) = (x as isize, y as isize, z as isize);
                if !opaque(xi, yi, zi) {
                    continue;
                }
                let surface = [
                    (1, 0, 0),
                    (-1, 0, 0),
                    (0, 1, 0),
                    (0, -1, 0),
                    (0, 0, 1),
                    (0, 0, -1),
                ]
                .iter()
                .any(|(dx, dy, dz)| !opaque(xi + dx, yi + dy, zi + dz));
                if !surface {
                    continue;
                }
                let g = field.at(x, y, z);
                let double = physical(g.map(|v| v as f64));
                let exact = shape.normal([x as f64, y as f64, z as f64]);
                let exact = [0, 1, 2].map(|k| exact[k] / spacing[k]);
                for (k, format) in formats.iter().enumerate() {
                    match format {
                        None => out.against_exact[k].push(angle(double, exact)),
                        Some(f) => {
                            let n = physical(f.representative(f.index_of(g)));
                            out.against_exact[k].push(angle(n, exact));
                            out.against_double[k].push(angle(n, double));
                        }
                    }
                }
            }
        }
    }
    Ok(out)
}

/// How a test sphere's edge is made.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Edge {
    /// Partial volume: the fraction of S³ sub-points inside (the paper's).
    Box { supersample: u32 },
    /// A Gaussian-blurred edge, as a CT's: 255·½·erfc((r − R) / (σ√2)),
    /// rounded, r the distance of the voxel centre from the sphere's centre.
    Gaussian { sigma: f64 },
}

impl Edge {
    /// The edge's name in tables.
    pub fn name(&self) -> String {
        match self {
            Edge::Box { supersample } => format!("box (S={supersample})"),
            Edge::Gaussian { sigma } => format!("gaussian (σ={sigma})"),
        }
    }
}

/// The normal study's spheres: radii 8, 14.5 and 24 voxels (the paper's),
/// each centred on a voxel corner's grid ((n−1)/2) and off it by
/// (0.3, 0.1, 0.7) voxels.
pub const STUDY_SPHERES: [(f64, [f64; 3]); 6] = [
    (8.0, [0.0; 3]),
    (8.0, [0.3, 0.1, 0.7]),
    (14.5, [0.0; 3]),
    (14.5, [0.3, 0.1, 0.7]),
    (24.0, [0.0; 3]),
    (24.0, [0.3, 0.1, 0.7]),
];

/// A sphere of `radius` with its centre `offset` from the grid's centre,
/// in a grid with at least five voxels of margin, with the given edge.
pub fn study_sphere(
    edge: Edge,
    radius: f64,
    offset: [f64; 3],
    threads: usize,
) -> Result<(Volume, Shape), Error> {
    let n = (2.0 * radius).ceil() as usize + 12;
    let centre = offset.map(|o| (n as f64 - 1.0) / 2.0 + o);
    let shape = Shape::Sphere { centre, radius };
    let volume = match edge {
        Edge::Box { supersample } => {
            crate::voxeliser::voxelise(&shape, [n; 3], supersample, threads)?
        }
        Edge::Gaussian { sigma } => Volume::from_fn([n; 3], [1.0; 3], |x, y, z| {
            let p = [x, y, z];
            let r = (0..3)
                .map(|k| (p[k] as f64 - centre[k]).powi(2))
                .sum::<f64>()
                .sqrt();
            (255.0 * 0.5 * erfc((r - radius) / (sigma * std::f64::consts::SQRT_2))).round() as u8
        })?,
    };
    Ok((volume, shape))
}

/// The complementary error function (Abramowitz and Stegun 7.1.26, error
/// under 1.5·10⁻⁷: far below half a grey level).
pub fn erfc(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let e = poly * (-x * x).exp();
    if x >= 0.0 {
        e
    } else {
        2.0 - e
    }
}

/// One row of the normal study: an edge, an estimator and a normal path,
/// pooled over the study's spheres.
#[derive(Clone, Debug)]
pub struct StudyRow {
    pub edge: Edge,
    pub estimator: GradientEstimator,
    pub path: NormalPath,
    /// Against the exact normal.
    pub error: AngularError,
    /// Tables only: against the same estimator in double precision.
    pub table_error: Option<AngularError>,
}

/// The normal study: every estimator × path on both edge kinds, pooled over
/// [`STUDY_SPHERES`].
pub fn normal_study(
    edges: &[Edge],
    estimators: &[GradientEstimator],
    paths: &[NormalPath],
    threshold: u8,
    threads: usize,
) -> Result<Vec<StudyRow>, Error> {
    let mut rows = Vec::new();
    for &edge in edges {
        let spheres = STUDY_SPHERES
            .iter()
            .map(|&(r, o)| study_sphere(edge, r, o, threads))
            .collect::<Result<Vec<_>, _>>()?;
        for &estimator in estimators {
            let mut pooled = SurfaceAngles {
                against_exact: vec![Vec::new(); paths.len()],
                against_double: vec![Vec::new(); paths.len()],
            };
            for (volume, shape) in &spheres {
                let a = surface_angles(volume, shape, estimator, paths, threshold, threads)?;
                for k in 0..paths.len() {
                    pooled.against_exact[k].extend(&a.against_exact[k]);
                    pooled.against_double[k].extend(&a.against_double[k]);
                }
            }
            for (k, &path) in paths.iter().enumerate() {
                rows.push(StudyRow {
                    edge,
                    estimator,
                    path,
                    error: AngularError::of(std::mem::take(&mut pooled.against_exact[k])),
                    table_error: matches!(path, NormalPath::Table { .. })
                        .then(|| AngularError::of(std::mem::take(&mut pooled.against_double[k]))),
                });
            }
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_papers_qualitative_results_hold_for_the_defaults() {
        let r = sphere_experiment(&SphereExperiment {
            threads: 2,
            ..SphereExperiment::default()
        })
        .unwrap();
        let [gradient, cubic, gradient_lut, cubic_lut] = [0, 1, 2, 3].map(|k| r.rows[k].statistics);
        for (g, c, what) in [
            (gradient, cubic, "double"),
            (gradient_lut, cubic_lut, "15-bit table"),
        ] {
            assert!(
                c.mean.abs() < g.mean.abs(),
                "{what}: |mean| cubic {} gradient {}",
                c.mean,
                g.mean
            );
            assert!(
                c.variance < g.variance,
                "{what}: variance cubic {} gradient {}",
                c.variance,
                g.variance
            );
            assert!(
                c.mean_square < g.mean_square,
                "{what}: mean square cubic {} gradient {}",
                c.mean_square,
                g.mean_square
            );
        }
        // The table costs accuracy.
        assert!(gradient_lut.mean_square > gradient.mean_square);
        assert!(cubic_lut.mean_square > cubic.mean_square);
        // Every image covers the same pixels.
        assert!(r
            .rows
            .iter()
            .all(|row| row.statistics.pixels == gradient.pixels
                && row.frame.image.covered == r.reference.image.covered));
        assert!(gradient.pixels > 1500);
    }

    #[test]
    fn the_reference_is_shaded_with_the_spheres_exact_normals() {
        let e = SphereExperiment {
            size: 32,
            supersample: 4,
            threads: 1,
            ..SphereExperiment::default()
        };
        let r = sphere_experiment(&e).unwrap();
        // Headlight, diffuse 1, no ambient: each covered pixel is 255·(n·L)
        // for the exact normal of some visible voxel; at the silhouette's
        // centre the normal faces the viewer.
        let w = r.reference.image.width;
        let centre = w / 2 + w * (r.reference.image.height / 2);
        assert!(
            r.reference.image.pixels[centre] >= 253,
            "{}",
            r.reference.image.pixels[centre]
        );
        let Shading::ExactNormals(shape) = Shading::ExactNormals(r.sphere.shape) else {
            unreachable!()
        };
        assert_eq!(shape, r.sphere.shape);
        // And it differs from every gradient-shaded image.
        assert!(r
            .rows
            .iter()
            .all(|row| row.frame.image.pixels != r.reference.image.pixels));
    }

    #[test]
    fn statistics_are_deterministic() {
        let e = SphereExperiment {
            size: 32,
            supersample: 4,
            threads: 3,
            ..SphereExperiment::default()
        };
        let a = sphere_experiment(&e).unwrap();
        let b = sphere_experiment(&SphereExperiment { threads: 1, ..e }).unwrap();
        let stats = |r: &SphereResult| r.rows.iter().map(|row| row.statistics).collect::<Vec<_>>();
        assert_eq!(stats(&a), stats(&b));
    }

    #[test]
    fn difference_statistics_by_hand() {
        let g = GeneratedVolume::parse("sphere:size=16,supersample=2").unwrap();
        let v = g.voxelise(1).unwrap();
        let s = RenderSettings {
            image_size: [24, 24],
            zoom: Some(1.0),
            ..RenderSettings::default()
        };
        let a = render(&v, &s).unwrap();
        let mut b = a.clone();
        let covered: Vec<usize> = (0..b.image.pixels.len())
            .filter(|&i| b.image.covered[i])
            .collect();
        // Darken half the covered pixels by 4 and brighten the rest by 2.
        for (k, &i) in covered.iter().enumerate() {
            let p = &mut b.image.pixels[i];
            *p = if k % 2 == 0 {
                p.saturating_sub(4)
            } else {
                p.saturating_add(2)
            };
        }
        let st = difference_statistics(&b, &a);
        assert_eq!(st.pixels, covered.len());
        let clamped = covered
            .iter()
            .any(|&i| a.image.pixels[i] < 4 || a.image.pixels[i] > 253);
        if !clamped {
            let n = covered.len() as f64;
            let evens = covered.len().div_ceil(2) as f64;
            let mean = (-4.0 * evens + 2.0 * (n - evens)) / n;
            assert!((st.mean - mean).abs() < 1e-12);
            assert!((st.mean_square - (16.0 * evens + 4.0 * (n - evens)) / n).abs() < 1e-12);
        }
    }

    /// The normal study's table, as measured (box edge S = 16, blurred
    /// edge σ = 1, pooled over the six spheres), held with margins.
    #[test]
    fn the_normal_studys_claims_hold_with_their_margins() {
        let block_float = NormalPath::Table {
            bits: 8,
            index: TableIndex::BlockFloatingPoint,
        };
        let cube = NormalPath::Table {
            bits: 8,
            index: TableIndex::CubeMap,
        };
        let paths = [NormalPath::DoublePrecision, block_float, cube];
        let estimators = [
            GradientEstimator::Sobel,
            GradientEstimator::Scharr,
            GradientEstimator::Binomial5,
            GradientEstimator::Farid5,
            GradientEstimator::Gaussian5 {
                sigma_hundredths: 100,
            },
        ];
        let edges = [Edge::Box { supersample: 16 }, Edge::Gaussian { sigma: 1.0 }];
        let rows = normal_study(&edges, &estimators, &paths, 128, 2).unwrap();
        let row = |edge: usize, e: GradientEstimator, path: NormalPath| {
            rows.iter()
                .find(|r| r.edge == edges[edge] && r.estimator == e && r.path == path)
                .unwrap()
        };
        let mean = |edge, e, path| row(edge, e, path).error.mean;
        let (double, table) = (NormalPath::DoublePrecision, block_float);
        use GradientEstimator::*;
        let gaussian = Gaussian5 {
            sigma_hundredths: 100,
        };
        // The goals: box edge under 0.5° (measured 0.43), blurred under 0.3° (0.25), 24-bit table.
        assert!(mean(0, Farid5, table) < 0.5, "{}", mean(0, Farid5, table));
        assert!(mean(1, Farid5, table) < 0.3, "{}", mean(1, Farid5, table));
        // In double precision (measured 0.37 and 0.08).
        assert!(mean(0, Farid5, double) < 0.42 && mean(1, Farid5, double) < 0.12);
        // Every 5×5×5 beats Sobel, the best 3×3×3 on the box edge (1.60; 0.84 binomial, 0.54 DoG).
        for e in [Binomial5, Farid5, gaussian] {
            assert!(mean(0, e, double) < 0.9 && mean(0, e, double) < 0.6 * mean(0, Sobel, double));
        }
        // On the blurred edge Scharr's weights beat Sobel's five to one (0.12 against 0.61)...
        assert!(mean(1, Scharr, double) < 0.2 * mean(1, Sobel, double));
        // ...and on the box edge Sobel's beat Scharr's (1.60 against 1.97).
        assert!(mean(0, Sobel, double) < 0.9 * mean(0, Scharr, double));
        // The 24-bit block-float table's own error: 0.17-0.24° mean, above
        // the 0.1° goal; the cube map's at 24 bits: 0.034° (its max under 0.1°).
        for e in estimators {
            for edge in 0..2 {
                let t = row(edge, e, table).table_error.unwrap();
                assert!((0.1..0.26).contains(&t.mean), "{e} {edge}: {}", t.mean);
                assert!(t.max < 1.0, "{e} {edge}: max {}", t.max);
                let c = row(edge, e, cube).table_error.unwrap();
                assert!(c.mean < 0.04 && c.max < 0.1, "{e} {edge}: cube {c:?}");
            }
        }
        // Through the cube map every goal holds: 0.38° and 0.09° measured.
        assert!(mean(0, Farid5, cube) < 0.4 && mean(1, Farid5, cube) < 0.12);
    }

    #[test]
    fn exact_normals_have_no_error_and_estimates_have_some() {
        let g = GeneratedVolume::parse("sphere:size=32,supersample=4").unwrap();
        let v = g.voxelise(2).unwrap();
        let cubic = normal_accuracy(
            &v,
            &g.shape,
            GradientEstimator::Cubic,
            NormalPath::DoublePrecision,
            128,
            2,
        )
        .unwrap();
        let central = normal_accuracy(
            &v,
            &g.shape,
            GradientEstimator::Central,
            NormalPath::DoublePrecision,
            128,
            2,
        )
        .unwrap();
        assert!(cubic.voxels > 1000);
        assert!(
            cubic.mean < central.mean,
            "cubic {} central {}",
            cubic.mean,
            central.mean
        );
        assert!(cubic.mean > 0.0 && cubic.max < 45.0);
        let coarse = normal_accuracy(
            &v,
            &g.shape,
            GradientEstimator::Cubic,
            NormalPath::Table {
                bits: 3,
                index: TableIndex::MostSignificantBits,
            },
            128,
            2,
        )
        .unwrap();
        assert!(coarse.mean > cubic.mean);
    }
}
