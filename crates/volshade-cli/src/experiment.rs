//! `volshade experiment`: the paper's Table 1 and the normal-accuracy table.

use crate::args::{Index, NormalsArgs, SphereArgs};
use anyhow::{Context, Result};
use volshade_core::quantitative_analysis::{
    normal_accuracy, sphere_experiment, NormalPath, SphereExperiment, PAPER_TABLE_1,
};
use volshade_core::{GeneratedVolume, GradientEstimator, TableIndex};

fn threads(t: Option<u32>) -> usize {
    t.map(|t| t as usize)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

fn table_index(i: Index) -> TableIndex {
    match i {
        Index::Msb => TableIndex::MostSignificantBits,
        Index::BlockFloat => TableIndex::BlockFloatingPoint,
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

pub fn normals(args: NormalsArgs) -> Result<()> {
    let threads = threads(args.threads);
    let paths: Vec<(String, NormalPath)> =
        std::iter::once(("double".to_string(), NormalPath::DoublePrecision))
            .chain(
                [
                    (5, TableIndex::MostSignificantBits),
                    (7, TableIndex::MostSignificantBits),
                    (5, TableIndex::BlockFloatingPoint),
                    (7, TableIndex::BlockFloatingPoint),
                    (8, TableIndex::BlockFloatingPoint),
                ]
                .into_iter()
                .map(|(bits, index)| {
                    (
                        format!("{}-bit {}", 3 * bits, index.name()),
                        NormalPath::Table { bits, index },
                    )
                }),
            )
            .collect();
    let mut rows = Vec::new();
    for solid in ["sphere", "ellipsoid", "torus"] {
        let g = GeneratedVolume::parse(&format!(
            "{solid}:size={},supersample={}",
            args.size, args.supersample
        ))?;
        let volume = g.voxelise(threads)?;
        for estimator in GradientEstimator::ALL {
            for (name, path) in &paths {
                let a =
                    normal_accuracy(&volume, &g.shape, estimator, *path, args.threshold, threads)?;
                rows.push((solid, estimator, name.clone(), *path, a));
            }
        }
    }
    if args.json {
        let out: Vec<serde_json::Value> = rows
            .iter()
            .map(|(solid, estimator, _, path, a)| {
                let (bits, index) = match path {
                    NormalPath::DoublePrecision => (None, None),
                    NormalPath::Table { bits, index } => (Some(3 * bits), Some(index.name())),
                };
                serde_json::json!({"solid": solid, "estimator": estimator.name(), "lut_bits": bits, "index": index,
                    "mean_degrees": a.mean, "p95_degrees": a.p95, "max_degrees": a.max, "voxels": a.voxels})
            })
            .collect();
        out!("{}", serde_json::Value::Array(out));
    } else {
        out!("Angular error of the shading normal against the exact normal, over surface voxels (degrees)");
        out!(
            "{:<10} {:<14} {:<18} {:>7} {:>7} {:>7} {:>7}",
            "solid",
            "estimator",
            "normal",
            "mean",
            "p95",
            "max",
            "voxels"
        );
        for (solid, estimator, name, _, a) in &rows {
            out!(
                "{:<10} {:<14} {:<18} {:>7.2} {:>7.2} {:>7.2} {:>7}",
                solid,
                estimator.name(),
                name,
                a.mean,
                a.p95,
                a.max,
                a.voxels
            );
        }
    }
    Ok(())
}
