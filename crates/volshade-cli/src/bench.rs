//! `volshade bench`: time the streaming pipeline (a new view every frame,
//! everything from raw voxels: gradient, table shading, projection,
//! visibility, resampling) and report the median of several frames.
//!
//! This measures the paper's own case. A static mode with precomputation
//! (issue 7) is not built yet.

use crate::args::BenchArgs;
use crate::input;
use anyhow::Result;
use std::time::Instant;
use volshade_core::render::{render, RenderSettings, Shading};
use volshade_core::{TableIndex, Volume};

struct Row {
    name: String,
    voxels: usize,
    threads: usize,
    ms: f64,
    stages: [f64; 4],
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn time(
    volume: &Volume,
    orientation: volshade_core::axonometric_projection::Rotation,
    args: &BenchArgs,
    threads: usize,
) -> Result<(f64, [f64; 4])> {
    let shading = if args.lut == 0 {
        Shading::DoublePrecision
    } else {
        Shading::Table {
            bits: args.lut / 3,
            index: TableIndex::BlockFloatingPoint,
        }
    };
    let mut totals = Vec::new();
    let mut stages = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
    for frame in 0..args.frames {
        let settings = RenderSettings {
            shading,
            threshold: volume.otsu_threshold(),
            rotation_degrees: [
                17.0 + 7.0 * frame as f64,
                29.0 + 11.0 * frame as f64,
                3.0 * frame as f64,
            ],
            orientation,
            image_size: args.size,
            threads,
            ..RenderSettings::default()
        };
        let started = Instant::now();
        let f = render(volume, &settings)?;
        totals.push(started.elapsed().as_secs_f64() * 1e3);
        let t = f.timings;
        for (s, v) in stages.iter_mut().zip([
            t.shading_table_ms,
            t.pipeline_ms,
            t.merge_ms,
            t.resampling_ms,
        ]) {
            s.push(v);
        }
    }
    Ok((median(totals), stages.map(median)))
}

pub fn run(args: BenchArgs) -> Result<()> {
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let inputs: Vec<String> = match &args.input {
        Some(i) => vec![i.clone()],
        None => vec![
            "sphere:size=64,supersample=4".into(),
            "sphere:size=128,supersample=2".into(),
            "sphere:size=256,supersample=1".into(),
        ],
    };
    let mut rows = Vec::new();
    for spec in &inputs {
        let loaded = input::load(Some(spec), &args.file, all)?;
        let mut counts = vec![1];
        if all > 1 {
            counts.push(all);
        }
        for threads in counts {
            let (ms, stages) = time(&loaded.volume, loaded.orientation, &args, threads)?;
            rows.push(Row {
                name: spec.clone(),
                voxels: loaded.volume.voxel_count(),
                threads,
                ms,
                stages,
            });
        }
    }
    let [w, h] = args.size;
    if args.json {
        let out: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "mode": "streaming",
                    "volume": r.name,
                    "voxels": r.voxels,
                    "image": [w, h],
                    "threads": r.threads,
                    "ms_per_frame": r.ms,
                    "fps": 1e3 / r.ms,
                    "ns_per_voxel": r.ms * 1e6 / r.voxels as f64,
                    "stages_ms": {"shading_table": r.stages[0], "pipeline": r.stages[1], "merge": r.stages[2], "resampling": r.stages[3]},
                })
            })
            .collect();
        out!("{}", serde_json::Value::Array(out));
    } else {
        out!(
            "streaming mode, {w}x{h}, median of {} frames each from a new view",
            args.frames
        );
        out!(
            "{:<34} {:>10} {:>8} {:>10} {:>8} {:>8}",
            "volume",
            "voxels",
            "threads",
            "ms/frame",
            "fps",
            "ns/vox"
        );
        for r in &rows {
            out!(
                "{:<34} {:>10} {:>8} {:>10.2} {:>8.1} {:>8.2}",
                r.name,
                r.voxels,
                r.threads,
                r.ms,
                1e3 / r.ms,
                r.ms * 1e6 / r.voxels as f64
            );
        }
    }
    Ok(())
}
