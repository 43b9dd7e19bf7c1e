//! `volshade-mpi`: volshade's frame pipeline with the paper's processing
//! elements as MPI ranks.
//!
//! `mpirun -np N volshade-mpi render INPUT [render's flags] -o out.png`
//! (and `animate`, `bench`). Each rank holds a slab of the volume's planes
//! with the ghost planes its gradient window reads, renders its part of
//! the frame with the one frame pipeline (`volshade_core::sort_last`), and
//! the images are composited sort-last by the visibility key; rank 0
//! writes the file. The bytes are `volshade render`'s for any rank count.

#![forbid(unsafe_code)]

mod element;
mod ranks;

use anyhow::{anyhow, bail, Result};
use clap::{Args, Parser, Subcommand};
use element::{describe, Element, FrameTimes};
use ranks::{Failed, Ranks};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};
use volshade_formats::animation::{AnimationFormat, AnimationWriter};
use volshade_formats::output::PendingOutput;
use volshade_formats::OutputPolicy;
use volshade_settings::flags::{InputArgs, RenderArgs, RenderFlags};
use volshade_settings::settings::{check_flags, check_json_output, open_png_output};

#[derive(Parser, Debug)]
#[command(
    name = "volshade-mpi",
    version,
    about = "volshade on MPI ranks: each rank a processing element holding a slab of the volume, images composited sort-last (run under mpirun)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// An output that is a symbolic link: write the regular file it leads to.
    #[arg(long, global = true)]
    follow_symlinks: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a volume to a PNG: the same bytes as `volshade render` with the same flags.
    Render(MpiRender),
    /// Render a turntable to APNG or GIF.
    Animate(MpiAnimate),
    /// Time frames: each rank's element, the compositing, the gather.
    Bench(MpiBench),
}

#[derive(Args, Debug, Clone, Copy)]
struct Distribution {
    /// Most bytes of voxels one rank may hold (its slab with ghost planes,
    /// and the planes inserted in it), 1..=2^40: a volume larger than one
    /// rank's limit renders on more ranks.
    #[arg(long, value_name = "BYTES", default_value_t = 8 << 30, value_parser = clap::value_parser!(u64).range(1..=1 << 40))]
    memory_limit: u64,
    /// Seconds after which a rank still running ends the run (a rank that
    /// died, hangs, or a volume that needs longer), 1..=86400.
    #[arg(long, value_name = "SECONDS", default_value_t = 3600, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    timeout: u64,
}

#[derive(Args, Debug)]
struct MpiRender {
    #[command(flatten)]
    render: RenderArgs,
    #[command(flatten)]
    distribution: Distribution,
}

#[derive(Args, Debug)]
struct MpiAnimate {
    #[command(flatten)]
    input: InputArgs,
    /// Output: .png or .apng (animated PNG) or .gif.
    #[arg(short, long, value_name = "FILE")]
    output: PathBuf,
    /// Turn the volume this many degrees about the vertical axis over the animation (-3600..=3600).
    #[arg(
        long,
        value_name = "DEGREES",
        allow_negative_numbers = true,
        default_value_t = 360.0
    )]
    turntable: f64,
    /// Frames, 1..=3600.
    #[arg(long, value_name = "N", default_value_t = 36, value_parser = clap::value_parser!(u32).range(1..=3600))]
    frames: u32,
    /// Frames per second, 1..=100.
    #[arg(long, value_name = "N", default_value_t = 25, value_parser = clap::value_parser!(u32).range(1..=100))]
    fps: u32,
    #[command(flatten)]
    flags: RenderFlags,
    /// Print one line of JSON.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    distribution: Distribution,
}

#[derive(Args, Debug)]
struct MpiBench {
    #[command(flatten)]
    input: InputArgs,
    /// Frames timed (each from a new view, a turn about the vertical axis), 1..=1000; medians are reported.
    #[arg(long, value_name = "N", default_value_t = 9, value_parser = clap::value_parser!(u32).range(1..=1000))]
    frames: u32,
    #[command(flatten)]
    flags: RenderFlags,
    #[command(flatten)]
    distribution: Distribution,
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            // Every rank parsed the same words: rank 0 alone says so.
            let rank0 = std::env::var("OMPI_COMM_WORLD_RANK").map_or(true, |r| r == "0");
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                if rank0 {
                    let _ = e.print();
                }
                return ExitCode::SUCCESS;
            }
            if rank0 {
                eprintln!(
                    "volshade-mpi: {}",
                    volshade_settings::flags::one_line(&e.render().to_string())
                );
            }
            return ExitCode::from(2);
        }
    };
    let Some(universe) = mpi::initialize() else {
        eprintln!("volshade-mpi: MPI could not be initialised (run it under mpirun)");
        return ExitCode::FAILURE;
    };
    let ranks = Ranks::new(universe.world());
    let policy = OutputPolicy {
        follow_symlinks: cli.follow_symlinks,
        inputs: Vec::new(),
    };
    let distribution = match &cli.command {
        Command::Render(a) => a.distribution,
        Command::Animate(a) => a.distribution,
        Command::Bench(a) => a.distribution,
    };
    watchdog(ranks.rank, distribution.timeout);
    let result = match cli.command {
        Command::Render(a) => render(&ranks, a, &policy),
        Command::Animate(a) => animate(&ranks, a, &policy),
        Command::Bench(a) => bench(&ranks, a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(failed) => {
            volshade_formats::output::remove_pending();
            if ranks.rank == 0 {
                eprintln!("volshade-mpi: {}", describe(&failed));
            }
            // Returning drops the universe: MPI is finalised on every rank.
            ExitCode::FAILURE
        }
    }
}

/// End this rank after `seconds` whatever it is waiting for: a rank that
/// died mid-collective leaves the others blocked, and mpirun ends the job
/// when one of its ranks exits with a failure.
fn watchdog(rank: usize, seconds: u64) {
    std::thread::spawn(move || {
        std::thread::sleep(Duration::from_secs(seconds));
        volshade_formats::output::remove_pending();
        eprintln!(
            "volshade-mpi: rank {rank}: no result after --timeout {seconds} s (a rank died or hangs); ending the run"
        );
        std::process::exit(3);
    });
}

/// Rank 0's output, opened before anything is read (a collective).
/// mpirun forwards a rank's standard output through a terminal of its own,
/// which would rewrite an image's bytes: `-o -` is refused, naming why.
fn refuse_standard_output(path: &std::path::Path) -> Result<()> {
    if path == std::path::Path::new("-") {
        bail!("-o -: standard output is not available under mpirun (it forwards the ranks' output through a terminal); name a file");
    }
    Ok(())
}

fn open_on_rank0(
    ranks: &Ranks,
    path: &std::path::Path,
    open: impl FnOnce() -> Result<PendingOutput>,
) -> Result<Option<PendingOutput>, Failed> {
    ranks.agree(refuse_standard_output(path))?;
    ranks.agree(if ranks.rank == 0 {
        open().map(Some)
    } else {
        Ok(None)
    })
}

fn refuse_inputs(
    ranks: &Ranks,
    output: &mut Option<PendingOutput>,
    element: &Element,
) -> Result<(), Failed> {
    ranks.agree(match output {
        Some(out) => out
            .refuse_inputs(&element.sources)
            .map_err(|e| anyhow!("-o: {e}")),
        None => Ok(()),
    })
}

fn render(ranks: &Ranks, args: MpiRender, policy: &OutputPolicy) -> Result<(), Failed> {
    let started = Instant::now();
    let a = &args.render;
    let limit = args.distribution.memory_limit;
    let threads = a.input.threads();
    ranks.agree(check_flags(&a.flags))?;
    ranks.agree(check_json_output(a.json, &a.output))?;
    let mut output = open_on_rank0(ranks, &a.output, || open_png_output(&a.output, policy))?;
    let loaded_at = Instant::now();
    let element = element::load(ranks, &a.input, &a.flags, limit)?;
    refuse_inputs(ranks, &mut output, &element)?;
    let load_ms = ranks::ms(loaded_at);
    let settings = element::settings(ranks, &element, &a.flags, threads)?;
    let (frame, times) = element::frame(ranks, &element, &settings, limit)?;
    let element_ms = extremes(ranks, times.element_ms);
    let encoded_at = Instant::now();
    ranks.agree(match (frame.as_ref(), output.take()) {
        (Some(frame), Some(mut out)) => (|| {
            let image = &frame.image;
            match &frame.colour {
                Some(rgb) => {
                    volshade_formats::png::encode_rgb(&mut out, image.width, image.height, rgb)?
                }
                None => volshade_formats::png::encode_grey(
                    &mut out,
                    image.width,
                    image.height,
                    &image.pixels,
                )?,
            }
            out.commit()?;
            Ok(())
        })(),
        _ => Ok(()),
    })?;
    if let (true, Some(frame)) = (a.json, &frame) {
        let line = serde_json::json!({
            "command": "render",
            "output": a.output.display().to_string(),
            "ranks": ranks.size,
            "threads": threads,
            "delivery": element.delivery,
            "width": frame.image.width,
            "height": frame.image.height,
            "pixels_covered": frame.covered_pixels(),
            "volume": element.slab.dims(),
            "grid": frame.plan.dims,
            "window": element.window,
            "threshold": settings.threshold,
            "ms": {
                "load": load_ms,
                "element_max": element_ms[1],
                "element_min": element_ms[0],
                "exchange": times.composite.exchange_ms,
                "merge": times.composite.merge_ms,
                "gather": times.composite.gather_ms,
                "finish": times.finish_ms,
                "encode": ranks::ms(encoded_at),
                "total": ranks::ms(started),
            },
        });
        println!("{line}");
    }
    Ok(())
}

/// The smallest and largest of every rank's `ms` (a collective).
fn extremes(ranks: &Ranks, ms: f64) -> [f64; 2] {
    let micros = [(ms * 1e3) as i64];
    [ranks.min(&micros)[0], ranks.max(&micros)[0]].map(|v| v as f64 / 1e3)
}

fn animate(ranks: &Ranks, args: MpiAnimate, policy: &OutputPolicy) -> Result<(), Failed> {
    let started = Instant::now();
    let limit = args.distribution.memory_limit;
    let threads = args.input.threads();
    let format = ranks.agree((|| {
        refuse_standard_output(&args.output)?;
        let format = AnimationFormat::from_path(&args.output).map_err(|e| anyhow!("-o: {e}"))?;
        if format == AnimationFormat::Mp4 {
            bail!(
                "-o {}: volshade-mpi writes .png (APNG) or .gif",
                args.output.display()
            );
        }
        check_flags(&args.flags)?;
        Ok(format)
    })())?;
    let mut output = open_on_rank0(ranks, &args.output, || {
        PendingOutput::create(&args.output, policy).map_err(|e| anyhow!("-o: {e}"))
    })?;
    let element = element::load(ranks, &args.input, &args.flags, limit)?;
    refuse_inputs(ranks, &mut output, &element)?;
    let mut base = element::settings(ranks, &element, &args.flags, threads)?;
    if args.flags.fit.is_none() {
        base.framing.fit = volshade_core::render::Fit::EveryView;
    }
    let colour = base.blend.colour().is_some_and(|c| !c.is_grey());
    let mut render_ms = 0.0;
    {
        let mut writer = ranks.agree(match output.as_mut() {
            Some(out) => {
                AnimationWriter::new(out, format, base.image_size, args.frames, args.fps, colour)
                    .map(Some)
                    .map_err(anyhow::Error::from)
            }
            None => Ok(None),
        })?;
        for k in 0..args.frames {
            let mut settings = base;
            settings.rotation_degrees[1] += args.turntable * k as f64 / args.frames as f64;
            let at = Instant::now();
            let (frame, _) = element::frame(ranks, &element, &settings, limit)?;
            render_ms += ranks::ms(at);
            ranks.agree(match (frame, writer.as_mut()) {
                (Some(frame), Some(w)) => w.push(&frame.image.pixels).map_err(anyhow::Error::from),
                _ => Ok(()),
            })?;
        }
        ranks.agree(match writer {
            Some(w) => w.finish().map_err(anyhow::Error::from),
            None => Ok(()),
        })?;
    }
    ranks.agree(match output {
        Some(out) => out.commit().map_err(anyhow::Error::from),
        None => Ok(()),
    })?;
    if args.json && ranks.rank == 0 {
        let [w, h] = base.image_size;
        println!(
            "{}",
            serde_json::json!({
                "command": "animate",
                "output": args.output.display().to_string(),
                "ranks": ranks.size,
                "frames": args.frames,
                "width": w,
                "height": h,
                "ms_per_frame": render_ms / args.frames as f64,
                "ms_total": ranks::ms(started),
            })
        );
    }
    Ok(())
}

fn bench(ranks: &Ranks, args: MpiBench) -> Result<(), Failed> {
    let limit = args.distribution.memory_limit;
    let threads = args.input.threads();
    ranks.agree(check_flags(&args.flags))?;
    let loaded_at = Instant::now();
    let element = element::load(ranks, &args.input, &args.flags, limit)?;
    let load_ms = extremes(ranks, ranks::ms(loaded_at))[1];
    let base = element::settings(ranks, &element, &args.flags, threads)?;
    let mut rows: Vec<(f64, FrameTimes)> = Vec::new();
    let mut covered = Vec::new();
    for k in 0..args.frames {
        let mut settings = base;
        settings.rotation_degrees[1] += 360.0 * k as f64 / args.frames as f64;
        let at = Instant::now();
        let (frame, times) = element::frame(ranks, &element, &settings, limit)?;
        rows.push((ranks::ms(at), times));
        if let Some(f) = frame {
            let [w, h] = f.plan.base_size;
            covered.push((f.image.covered.iter().filter(|&&c| c).count(), w * h));
        }
    }
    // The exchange alone, on an image's worth of bytes (10 a base pixel).
    let base_pixels = covered.first().map_or(0, |c| c.1) as u64;
    let base_pixels = ranks.max(&[base_pixels as i64])[0] as usize;
    let (all_to_all_ms, barrier_ms) = ranks.exchange_calibration(10 * base_pixels, 7);
    // Medians over frames of each rank's times, then the slowest rank's.
    let median = |f: &dyn Fn(&(f64, FrameTimes)) -> f64| {
        let mut v: Vec<f64> = rows.iter().map(f).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let frame_ms = extremes(ranks, median(&|r| r.0))[1];
    let element_ms = extremes(ranks, median(&|r| r.1.element_ms));
    let visibility_ms = extremes(ranks, median(&|r| r.1.visibility_ms))[1];
    let shading_ms = extremes(ranks, median(&|r| r.1.shading_ms))[1];
    let exchange_ms = extremes(ranks, median(&|r| r.1.composite.exchange_ms))[1];
    let merge_ms = extremes(ranks, median(&|r| r.1.composite.merge_ms))[1];
    let gather_ms = extremes(ranks, median(&|r| r.1.composite.gather_ms))[1];
    let finish_ms = median(&|r| r.1.finish_ms);
    let bytes = ranks.sum(&[rows[0].1.composite.bytes_sent])[0];
    if ranks.rank == 0 {
        let dims = element.slab.dims();
        let mut counts: Vec<usize> = covered.iter().map(|c| c.0).collect();
        counts.sort_unstable();
        let covered_median = counts[counts.len() / 2];
        println!(
            "{}",
            serde_json::json!({
                "command": "bench",
                "input": args.input.input.as_deref().unwrap_or("sphere"),
                "ranks": ranks.size,
                "threads": threads,
                "delivery": element.delivery,
                "volume": dims,
                "image": base.image_size,
                "frames": args.frames,
                "load_ms": load_ms,
                "frame_ms": frame_ms,
                "element_ms_max": element_ms[1],
                "element_ms_min": element_ms[0],
                "visibility_ms_max": visibility_ms,
                "shading_ms_max": shading_ms,
                "exchange_ms": exchange_ms,
                "merge_ms": merge_ms,
                "gather_ms": gather_ms,
                "finish_ms": finish_ms,
                "bytes_sent_per_frame": bytes,
                "base_pixels": base_pixels,
                "pixels_covered_median": covered_median,
                "all_to_all_ms": all_to_all_ms,
                "barrier_ms": barrier_ms,
            })
        );
    }
    Ok(())
}
