//! `volshade bench`: frames per second, ns per voxel and per-stage times of
//! the two modes, with 1 thread and with all.
//!
//! - **streaming**: a new volume every frame (the paper's case: a scanner
//!   delivering volumes): classification, gradient, table shading,
//!   projection and visibility all from raw voxels, nothing kept between
//!   frames but the code.
//! - **static**: the same volume from a new view every frame; the volume is
//!   classified once (`StaticVolume::prepare`, timed on its own) and
//!   each frame draws from its surface list (or, composited, its runs).
//! - **paper order** (`--paper-order`): `volshade_core::reference`, every
//!   opaque voxel shaded as it streams, the order of the paper's hardware:
//!   the baseline the pipeline's visibility-first order is measured against.
//! - **read pass** (always): one plain read of every voxel on the same
//!   threads, the memory limit of a streaming frame. Each row's `×read` is
//!   its time over the read pass's at the same thread count.
//! - **lit** (`--lit`): streaming with three shadowed axis lights and a
//!   corner cut-away (the lit path, visibility first).
//!
//! Every frame is from a new view: frame k turns (17 + 7k, 29 + 11k, 3k)
//! degrees about x, y, z, the sequence `bench/peers/volpack_peer.c` uses.
//! Each row reports the median frame; rows of one input are timed
//! interleaved (one frame of each row in turn) so machine noise falls on
//! all of them alike.

use crate::args::{BenchArgs, BenchMode};
use crate::input;
use anyhow::Result;
use std::time::Instant;
use volshade_core::cut_away::{Cut, CutAway, CutShows};
use volshade_core::lights_and_shadows::AxisLights;
use volshade_core::render::{render, RenderSettings, Shading, SurfaceDetail};
use volshade_core::{StaticVolume, TableIndex, Volume};
use volshade_settings::slab_input::{for_separate_elements, SlabInput};

/// The view of frame k, in degrees about x, y, z.
pub fn view(k: u32) -> [f64; 3] {
    let k = k as f64;
    [17.0 + 7.0 * k, 29.0 + 11.0 * k, 3.0 * k]
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    /// One plain read of the volume: the baseline of the other modes.
    ReadPass,
    Streaming,
    Static,
    PaperOrder,
    /// Streaming with shadowed axis lights and a cut-away (the lit path).
    Lit,
    /// Streaming and static surface frames with sub-voxel surfaces (the
    /// front ends' default; the rows above draw the paper's voxels).
    SubVoxelStreaming,
    SubVoxelStatic,
    /// From the file (`--slabs`, `--memory-limit`): one sequential read of
    /// the file's bytes, the baseline of the rows below.
    FileRead,
    /// Every slab read and windowed to grey values, nothing rendered.
    SlabRead,
    /// A frame rendered one slab at a time (`sort_last::render_in_slabs`).
    FromFile,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::ReadPass => "read-pass",
            Mode::Streaming => "streaming",
            Mode::Static => "static",
            Mode::PaperOrder => "paper-order",
            Mode::Lit => "lit",
            Mode::SubVoxelStreaming => "sub-voxel streaming",
            Mode::SubVoxelStatic => "sub-voxel static",
            Mode::FileRead => "file-read",
            Mode::SlabRead => "slab-read",
            Mode::FromFile => "from-file",
        }
    }
}

struct Row {
    input: String,
    mode: Mode,
    voxels: usize,
    threads: usize,
    frames_ms: Vec<f64>,
    /// Each timed frame's stages, by name (`StageTimings::by_stage`).
    stages: Vec<Vec<(&'static str, f64)>>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

impl Row {
    fn ms(&self) -> f64 {
        median(self.frames_ms.clone())
    }

    /// The median of each stage the frames ran, by name.
    fn stages(&self) -> Vec<(&'static str, f64)> {
        let Some(first) = self.stages.first() else {
            return Vec::new();
        };
        first
            .iter()
            .enumerate()
            .map(|(k, &(name, _))| (name, median(self.stages.iter().map(|s| s[k].1).collect())))
            .collect()
    }
}

pub fn run(args: BenchArgs) -> Result<()> {
    let all = std::thread::available_parallelism().map_or(1, |n| n.get());
    let inputs: Vec<String> = match &args.input {
        Some(i) => vec![i.clone()],
        None => [64, 128, 256, 512]
            .iter()
            .map(|n| format!("sphere:size={n},supersample=1"))
            .collect(),
    };
    let mut modes = match args.mode {
        BenchMode::Streaming => vec![Mode::Streaming],
        BenchMode::Static => vec![Mode::Static],
        BenchMode::Both => vec![Mode::Streaming, Mode::Static],
    };
    if args.paper_order {
        modes.insert(0, Mode::PaperOrder);
    }
    modes.insert(0, Mode::ReadPass);
    if args.lit {
        modes.push(Mode::Lit);
    }
    if crate::render::blend(&args.blend)? == volshade_core::render::Blend::Surface {
        if modes.contains(&Mode::Streaming) {
            modes.push(Mode::SubVoxelStreaming);
        }
        if modes.contains(&Mode::Static) {
            modes.push(Mode::SubVoxelStatic);
        }
    }
    let mut thread_counts = vec![1];
    if all > 1 {
        thread_counts.push(all);
    }
    let shading = if args.lut == 0 {
        Shading::DoublePrecision
    } else {
        Shading::Table {
            bits: args.lut / 3,
            index: TableIndex::BlockFloatingPoint,
        }
    };

    let mut rows: Vec<Row> = Vec::new();
    let mut prepared: Vec<serde_json::Value> = Vec::new();
    for spec in &inputs {
        let frames_of = (
            &args.estimator,
            &crate::render::blend(&args.blend)?,
            args.size,
        );
        if let Some(slabs) = SlabInput::open(Some(spec), &args.file, &args.memory, frames_of, all)?
        {
            let threshold = match (args.threshold.0, slabs.generated) {
                (Some(t), _) => t,
                (None, Some(_)) => 128,
                (None, None) => slabs.otsu_threshold()?,
            };
            let plain = for_separate_elements(RenderSettings {
                estimator: args.estimator,
                shading,
                threshold,
                orientation: slabs.orientation,
                image_size: args.size,
                zoom: args.zoom,
                threads: all,
                blend: crate::render::blend(&args.blend)?,
                ..RenderSettings::default()
            });
            let first = rows.len();
            // A generated volume has no file: its slabs made are the baseline.
            let modes = match slabs.sources.is_empty() {
                true => &[Mode::SlabRead, Mode::FromFile][..],
                false => &[Mode::FileRead, Mode::SlabRead, Mode::FromFile][..],
            };
            for &mode in modes {
                rows.push(Row {
                    input: spec.clone(),
                    mode,
                    voxels: slabs.head.dims().iter().product(),
                    threads: all,
                    frames_ms: Vec::new(),
                    stages: Vec::new(),
                });
            }
            for frame in 0..=args.frames {
                for row in &mut rows[first..] {
                    let settings = RenderSettings {
                        rotation_degrees: view(frame.saturating_sub(1)),
                        ..plain
                    };
                    let started = Instant::now();
                    let timings = match row.mode {
                        Mode::FileRead => {
                            for source in &slabs.sources {
                                std::hint::black_box(read_file(source)?);
                            }
                            Vec::new()
                        }
                        Mode::SlabRead => {
                            let mut previous = None;
                            for r in 0..slabs.elements {
                                let slab = slabs.slab(r, previous.take())?;
                                std::hint::black_box(slab.voxels()[0]);
                                previous = Some(slab);
                            }
                            Vec::new()
                        }
                        _ => {
                            let f = crate::render::render_slabs(&slabs, &settings)?;
                            f.timings.by_stage(&f.plan.blend)
                        }
                    };
                    if frame > 0 {
                        row.frames_ms.push(started.elapsed().as_secs_f64() * 1e3);
                        row.stages.push(timings);
                    }
                }
            }
            prepared.push(serde_json::json!({
                "volume": spec, "slabs": slabs.elements, "threshold": threshold,
                "memory_limit": args.memory.memory_limit,
                "file_bytes": slabs.sources.iter().map(|s| std::fs::metadata(s).map_or(0, |m| m.len())).sum::<u64>(),
            }));
            continue;
        }
        let loaded = input::load(Some(spec), &args.file, all)?;
        let volume: &Volume = &loaded.volume;
        let threshold = match (args.threshold.0, loaded.generated) {
            (Some(t), _) => t,
            (None, Some(_)) => 128,
            (None, None) => volume.otsu_threshold(),
        };
        let estimator = args.estimator;
        let blend = crate::render::blend(&args.blend)?;
        let plain = RenderSettings {
            estimator,
            shading,
            threshold,
            orientation: loaded.orientation,
            image_size: args.size,
            zoom: args.zoom,
            threads: all,
            blend,
            ..RenderSettings::default()
        };
        // Static mode as every front end chooses it; projections stream.
        let prepared_volume = match modes.contains(&Mode::Static) {
            true => {
                let started = Instant::now();
                let p = StaticVolume::prepare(volume, &plain)?;
                let prepare_ms = started.elapsed().as_secs_f64() * 1e3;
                match &p {
                    Some(StaticVolume::Surface(c)) => prepared.push(serde_json::json!({
                        "volume": spec, "threshold": threshold, "prepare_ms": prepare_ms,
                        "surface_voxels": c.surface_voxels(), "opaque_voxels": c.opaque_voxels(),
                    })),
                    Some(StaticVolume::Translucent(t)) => prepared.push(serde_json::json!({
                        "volume": spec, "blend": "composite", "prepare_ms": prepare_ms,
                        "translucent_voxels": t.translucent_voxels(),
                    })),
                    None => {}
                }
                p
            }
            false => None,
        };
        let first = rows.len();
        for &mode in &modes {
            for &threads in &thread_counts {
                rows.push(Row {
                    input: spec.clone(),
                    mode,
                    voxels: volume.voxel_count(),
                    threads,
                    frames_ms: Vec::new(),
                    stages: Vec::new(),
                });
            }
        }
        // One warm-up frame per row, then the timed frames interleaved.
        for frame in 0..=args.frames {
            for row in &mut rows[first..] {
                let mut settings = RenderSettings {
                    rotation_degrees: view(frame.saturating_sub(1)),
                    threads: row.threads,
                    ..plain
                };
                if matches!(row.mode, Mode::SubVoxelStreaming | Mode::SubVoxelStatic) {
                    settings.surface = SurfaceDetail::SubVoxel;
                }
                if row.mode == Mode::Lit {
                    let [nx, ny, nz] = volume.dims().map(|d| d as f64);
                    settings.axis_lights = AxisLights::parse("+x,-y,-z", true)?;
                    let corner = Cut::Box {
                        min: [-1.0; 3],
                        max: [nx / 2.0, ny / 2.0, nz / 2.0],
                    };
                    settings.cut_away = CutAway::new(&[corner], CutShows::Grey)?;
                }
                let started = Instant::now();
                let by_stage = |f: volshade_core::Frame| f.timings.by_stage(&f.plan.blend);
                let timings = match (row.mode, &prepared_volume) {
                    (Mode::ReadPass, _) => {
                        std::hint::black_box(volume.read_pass(row.threads));
                        Vec::new()
                    }
                    (Mode::Static | Mode::SubVoxelStatic, Some(p)) => {
                        by_stage(p.render(&settings)?)
                    }
                    (Mode::PaperOrder, _) => {
                        by_stage(volshade_core::reference::render(volume, &settings)?)
                    }
                    _ => by_stage(render(volume, &settings)?),
                };
                let elapsed = started.elapsed().as_secs_f64() * 1e3;
                if frame > 0 {
                    row.frames_ms.push(elapsed);
                    row.stages.push(timings);
                }
            }
        }
    }

    let blend_name = crate::render::blend(&args.blend)?.name();
    let read_ms = |r: &Row| {
        let baseline = match r.mode {
            Mode::FileRead | Mode::SlabRead | Mode::FromFile => Mode::FileRead,
            _ => Mode::ReadPass,
        };
        let row = |mode| {
            rows.iter()
                .find(|q| q.input == r.input && q.threads == r.threads && q.mode == mode)
        };
        row(baseline)
            .or_else(|| {
                (baseline == Mode::FileRead)
                    .then(|| row(Mode::SlabRead))
                    .flatten()
            })
            .map_or(f64::NAN, Row::ms)
    };
    let peak_rss = peak_resident_bytes();
    let [w, h] = args.size;
    if args.json {
        let out: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| {
                let ms = r.ms();
                serde_json::json!({
                    "mode": r.mode.name(),
                    "volume": r.input,
                    "voxels": r.voxels,
                    "image": [w, h],
                    "threads": r.threads,
                    "frames": r.frames_ms.len(),
                    "ms_per_frame": ms,
                    "fps": 1e3 / ms,
                    "ns_per_voxel": ms * 1e6 / r.voxels as f64,
                    "read_pass_ratio": ms / read_ms(r),
                    "stages_ms": r
                        .stages()
                        .into_iter()
                        .map(|(name, t)| (name.to_string(), serde_json::Value::from(t)))
                        .collect::<serde_json::Map<_, _>>(),
                    "cpu": volshade_core::simd::CpuLevel::current().name(),
                    "blend": blend_name,
                })
            })
            .collect();
        out!(
            "{}",
            serde_json::json!({ "rows": out, "prepared": prepared, "peak_rss_bytes": peak_rss })
        );
        return Ok(());
    }
    out!(
        "{w}x{h}, blend {blend_name}, median of {} frames each from a new view; SIMD level {}",
        args.frames,
        volshade_core::simd::CpuLevel::current().name()
    );
    out!(
        "{:<32} {:<11} {:>10} {:>3} {:>9} {:>7} {:>7} {:>6}  stages, ms",
        "volume",
        "mode",
        "voxels",
        "thr",
        "ms/frame",
        "fps",
        "ns/vox",
        "×read",
    );
    for r in &rows {
        let ms = r.ms();
        let stages: Vec<String> = r
            .stages()
            .into_iter()
            .filter(|&(name, _)| name != "interpolation")
            .map(|(name, t)| format!("{name} {t:.2}"))
            .collect();
        out!(
            "{:<32} {:<11} {:>10} {:>3} {:>9.2} {:>7.1} {:>7.3} {:>6.2}  {}",
            r.input,
            r.mode.name(),
            r.voxels,
            r.threads,
            ms,
            1e3 / ms,
            ms * 1e6 / r.voxels as f64,
            ms / read_ms(r),
            stages.join(", "),
        );
    }
    if let Some(peak) = peak_rss {
        out!(
            "peak resident memory: {:.1} MiB",
            peak as f64 / (1 << 20) as f64
        );
    }
    for p in &prepared {
        if p.get("slabs").is_some() {
            out!(
                "from the file, {}: {} slabs (--memory-limit {}), threshold {}, {} bytes read",
                p["volume"].as_str().unwrap_or(""),
                p["slabs"],
                p["memory_limit"],
                p["threshold"],
                p["file_bytes"]
            );
            continue;
        }
        if p["blend"] == "composite" {
            out!(
                "static composite, {}: classified in {:.1} ms; {} translucent voxels",
                p["volume"].as_str().unwrap_or(""),
                p["prepare_ms"].as_f64().unwrap_or(0.0),
                p["translucent_voxels"]
            );
            continue;
        }
        out!(
            "static mode, {}: prepared in {:.1} ms; surface list {} of {} opaque voxels",
            p["volume"].as_str().unwrap_or(""),
            p["prepare_ms"].as_f64().unwrap_or(0.0),
            p["surface_voxels"],
            p["opaque_voxels"]
        );
    }
    Ok(())
}

/// One sequential read of a file's bytes, 8 MiB at a time: the rate the
/// file can be delivered (from the page cache, when it is warm). Returns
/// the sum of one byte in each 4 KiB, so the reads are not optimised away.
fn read_file(path: &std::path::Path) -> Result<u64> {
    use std::io::Read;
    let mut file = std::fs::File::open(path)?;
    let mut buffer = vec![0u8; 8 << 20];
    let mut sum = 0u64;
    loop {
        let n = file.read(&mut buffer)?;
        if n == 0 {
            return Ok(sum);
        }
        sum += buffer[..n]
            .iter()
            .step_by(4096)
            .map(|&b| b as u64)
            .sum::<u64>();
    }
}

/// This process's peak resident memory so far (Linux: `VmHWM`), in bytes.
fn peak_resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib << 10)
}
