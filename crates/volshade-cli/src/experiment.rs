//! `volshade experiment`: the paper's Table 1 and the normal-accuracy table.

use crate::args::{Index, NormalsArgs, SphereArgs};
use anyhow::{Context, Result};
use volshade_core::quantitative_analysis::{
    normal_study, sphere_experiment, Edge, NormalPath, SphereExperiment, PAPER_TABLE_1,
};
use volshade_core::{GradientEstimator, GradientField, TableIndex};

fn threads(t: Option<u32>) -> usize {
    t.map(|t| t as usize)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

fn table_index(i: Index) -> TableIndex {
    match i {
        Index::Msb => TableIndex::MostSignificantBits,
        Index::BlockFloat => TableIndex::BlockFloatingPoint,
        Index::Cube => TableIndex::CubeMap,
    }
}

/// The paper's row names.
fn row_name(estimator: GradientEstimator, table: bool) -> &'static str {
    match (estimator, table) {
        (GradientEstimator::Central, false) => "Gradient_Shaded_Sphere",
        (GradientEstimator::Cubic, false) => "Cubic_Shaded_Sphere",
        (GradientEstimator::Central, true) => "Gradient_Shaded_using_LUT",
        _ => "Cubic_Shaded_using_LUT",
    }
}

pub fn sphere(args: SphereArgs, policy: &volshade_formats::OutputPolicy) -> Result<()> {
    let e = SphereExperiment {
        size: args.size as usize,
        supersample: args.supersample,
        radius: args.radius,
        threshold: args.threshold,
        light: args.light,
        ambient: args.ambient,
        diffuse: args.diffuse,
        lut_bits: args.lut_bits,
        index: table_index(args.index),
        zoom: args.zoom,
        threads: threads(args.threads),
    };
    if let Some(dir) = &args.out_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("--out-dir {}", dir.display()))?;
    }
    let r = sphere_experiment(&e)?;
    if let Some(dir) = &args.out_dir {
        let write = |name: &str, pixels: &[u8]| -> Result<()> {
            let img = &r.reference.image;
            volshade_formats::png::write_grey(
                &dir.join(name),
                policy,
                img.width,
                img.height,
                pixels,
            )
            .with_context(|| format!("--out-dir {}", dir.display()))?;
            Ok(())
        };
        write("figure10-exact-normals.png", &r.reference.image.pixels)?;
        for row in &r.rows {
            let table = row
                .lut_index_bits
                .map(|b| format!("-lut{b}"))
                .unwrap_or_default();
            let method = if row.estimator == GradientEstimator::Central {
                "gradient"
            } else {
                "cubic"
            };
            write(
                &format!("figure6-{method}{table}.png"),
                &row.frame.image.pixels,
            )?;
            // Differences: 128 + 2·(method − reference) over covered pixels, 0 elsewhere.
            let diff: Vec<u8> = (0..row.frame.image.pixels.len())
                .map(|i| {
                    if r.reference.image.covered[i] {
                        let d =
                            row.frame.image.pixels[i] as f64 - r.reference.image.pixels[i] as f64;
                        (128.0 + 2.0 * d).clamp(1.0, 255.0) as u8
                    } else {
                        0
                    }
                })
                .collect();
            write(&format!("difference-{method}{table}.png"), &diff)?;
        }
    }
    if args.json {
        let rows: Vec<serde_json::Value> = r
            .rows
            .iter()
            .map(|row| {
                serde_json::json!({
                    "method": if row.estimator == GradientEstimator::Central { "gradient" } else { "cubic" },
                    "lut_bits": row.lut_index_bits,
                    "mean": row.statistics.mean,
                    "variance": row.statistics.variance,
                    "mean_square": row.statistics.mean_square,
                    "pixels": row.statistics.pixels,
                })
            })
            .collect();
        out!("{}", serde_json::Value::Array(rows));
    } else {
        out!("Table 1: difference from the exact-normal sphere (ours / paper), over the {} pixels the sphere covers", r.rows[0].statistics.pixels);
        out!(
            "{:<28} {:>16} {:>18} {:>18}",
            "Original image",
            "x̄",
            "s²",
            "x²"
        );
        for (row, paper) in r.rows.iter().zip(PAPER_TABLE_1) {
            let s = row.statistics;
            out!(
                "{:<28} {:>7.1} / {:>6.1} {:>8.1} / {:>7.1} {:>8.1} / {:>7.1}",
                row_name(row.estimator, row.lut_index_bits.is_some()),
                s.mean,
                paper.0,
                s.variance,
                paper.1,
                s.mean_square,
                paper.2
            );
        }
        out!("(table: {} bits, {} index)", 3 * e.lut_bits, e.index.name());
    }
    Ok(())
}

/// The normal study's paths: double precision, then the tables.
fn study_paths() -> Vec<(String, NormalPath)> {
    std::iter::once(("double".to_string(), NormalPath::DoublePrecision))
        .chain(
            [
                (5, TableIndex::MostSignificantBits),
                (7, TableIndex::MostSignificantBits),
                (5, TableIndex::BlockFloatingPoint),
                (7, TableIndex::BlockFloatingPoint),
                (8, TableIndex::BlockFloatingPoint),
                (5, TableIndex::CubeMap),
                (8, TableIndex::CubeMap),
            ]
            .into_iter()
            .map(|(bits, index)| {
                (
                    format!("{}-bit {}", 3 * bits, index.name()),
                    NormalPath::Table { bits, index },
                )
            }),
        )
        .collect()
}

/// Nanoseconds per voxel of an estimator's gradient field on one thread,
/// the median of three runs on a 128³ noisy phantom.
fn cost_per_voxel(estimator: GradientEstimator) -> Result<f64> {
    let volume = volshade_core::voxeliser::noisy_phantom([128; 3], 1, 2)?;
    let mut runs: Vec<f64> = (0..3)
        .map(|_| {
            let t = std::time::Instant::now();
            let field = GradientField::compute(&volume, estimator, 1);
            std::hint::black_box(&field);
            t.elapsed().as_secs_f64() * 1e9 / volume.voxel_count() as f64
        })
        .collect();
    runs.sort_by(f64::total_cmp);
    Ok(runs[1])
}

pub fn normals(args: NormalsArgs) -> Result<()> {
    let threads = threads(args.threads);
    let paths = study_paths();
    let estimators = match args.estimators.is_empty() {
        true => GradientEstimator::ALL.to_vec(),
        false => args.estimators.clone(),
    };
    let edges = [
        Edge::Box {
            supersample: args.supersample,
        },
        Edge::Gaussian {
            sigma: args.edge_sigma,
        },
    ];
    let path_list: Vec<NormalPath> = paths.iter().map(|p| p.1).collect();
    let rows = normal_study(&edges, &estimators, &path_list, args.threshold, threads)?;
    let costs = match args.cost {
        true => Some(
            estimators
                .iter()
                .map(|&e| Ok((e, cost_per_voxel(e)?)))
                .collect::<Result<Vec<_>>>()?,
        ),
        false => None,
    };
    let cost_of = |e: GradientEstimator| {
        costs
            .as_ref()
            .and_then(|c| c.iter().find(|(k, _)| *k == e).map(|c| c.1))
    };
    let path_name = |p: NormalPath| paths.iter().find(|q| q.1 == p).map_or("", |q| &q.0[..]);
    if args.json {
        let out: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| {
                let (bits, index) = match r.path {
                    NormalPath::DoublePrecision => (None, None),
                    NormalPath::Table { bits, index } => (Some(3 * bits), Some(index.name())),
                };
                let a = r.error;
                serde_json::json!({"edge": r.edge.name(), "estimator": r.estimator.name(),
                    "window": r.estimator.window_size(), "register_bits": r.estimator.component_bits(),
                    "lut_bits": bits, "index": index,
                    "mean_degrees": a.mean, "p95_degrees": a.p95, "max_degrees": a.max, "voxels": a.voxels,
                    "table_mean_degrees": r.table_error.map(|t| t.mean),
                    "table_max_degrees": r.table_error.map(|t| t.max),
                    "ns_per_voxel": cost_of(r.estimator)})
            })
            .collect();
        out!("{}", serde_json::Value::Array(out));
        return Ok(());
    }
    out!("Angular error of the shading normal against the exact normal, over surface voxels (degrees),");
    out!(
        "pooled over spheres of radius 8, 14.5 and 24 voxels, centred on the grid and off it by (0.3, 0.1, 0.7);"
    );
    out!("'table' is the table cell's normal against the same estimator in double precision.");
    out!(
        "{:<16} {:<16} {:>6} {:<14} {:>6} {:>6} {:>6} {:>11} {:>7}",
        "edge",
        "estimator",
        "window",
        "normal",
        "mean",
        "p95",
        "max",
        "table mean",
        "ns/voxel"
    );
    for r in &rows {
        let a = r.error;
        out!(
            "{:<16} {:<16} {:>6} {:<14} {:>6.2} {:>6.2} {:>6.2} {:>11} {:>7}",
            r.edge.name(),
            r.estimator.name(),
            format!("{0}³", r.estimator.window_size()),
            path_name(r.path),
            a.mean,
            a.p95,
            a.max,
            r.table_error
                .map_or("".to_string(), |t| format!("{:.3}", t.mean)),
            cost_of(r.estimator).map_or("".to_string(), |c| format!("{c:.1}")),
        );
    }
    Ok(())
}
