//! `volshade animate`: a turntable, or the time points of a 4-D volume, as
//! one animated file. Frames are rendered one at a time with every flag of
//! `render` and encoded as they come (see `volshade_formats::animation`).

use crate::args::AnimateArgs;
use crate::input::Series;
use crate::render::{check_flags, settings};
use anyhow::{bail, Result};
use std::io::{IsTerminal, Write};
use std::time::Instant;
use volshade_formats::animation::{AnimationFormat, AnimationWriter};
use volshade_formats::output::PendingOutput;
use volshade_formats::OutputPolicy;
use volshade_settings::slab_input::SlabInput;

/// What an animation's frames are rendered from.
enum Loaded {
    /// A volume read a slab at a time for every frame (one time point).
    Slabs(SlabInput),
    /// A volume loaded once, with its time points.
    Series(Series),
}

/// Frames of a turntable when --frames is not given.
const DEFAULT_TURNTABLE_FRAMES: u32 = 36;

/// The most frames an animation has (the range of --frames).
const MAX_FRAMES: u32 = 3600;

pub fn run(args: AnimateArgs, policy: &OutputPolicy) -> Result<()> {
    let started = Instant::now();
    let threads = args.input.threads();
    let to_stdout = args.output == std::path::Path::new("-");
    let format = if to_stdout {
        AnimationFormat::Apng
    } else {
        AnimationFormat::from_path(&args.output).map_err(|e| anyhow::anyhow!("-o: {e}"))?
    };
    check_flags(&args.flags)?;
    crate::render::check_json_output(args.json, &args.output)?;
    if format == AnimationFormat::Mp4 && !volshade_formats::animation::ffmpeg_available() {
        bail!(
            "-o {}: MP4 output needs ffmpeg on PATH; write .png (APNG) or .gif instead",
            args.output.display()
        );
    }
    let mut file = volshade_settings::settings::file_args_for(&args.flags.blend, &args.input.file);
    let mut flags = args.flags.clone();
    // An OME-Zarr pyramid: the level the zoom asks for.
    volshade_settings::input::choose_level(args.input.input.as_deref(), &mut file, &mut flags)?;
    let spec = args.input.input.as_deref();
    let frames_of = (
        &flags.estimator,
        &crate::render::blend(&flags.blend)?,
        flags.size,
    );
    // A volume over --memory-limit (or with --slabs) is read a slab at a
    // time for every frame; any other is loaded once.
    let loaded = match SlabInput::open(spec, &file, &args.memory, frames_of, threads)? {
        Some(slabs) => Loaded::Slabs(slabs),
        None => Loaded::Series(Series::load(spec, &file, threads)?),
    };
    let time_points = match &loaded {
        Loaded::Slabs(_) => 1,
        Loaded::Series(series) => series.time_points(),
    };
    let first_time = args.input.file.time;
    let frames = match (args.turntable, args.frames, time_points) {
        (_, Some(n), _) => n,
        (Some(_), None, _) => DEFAULT_TURNTABLE_FRAMES,
        (None, None, t) if t > 1 => {
            let remaining = t - first_time;
            if remaining > MAX_FRAMES as usize {
                bail!(
                    "--frames: INPUT has {remaining} time points from --time {first_time}; an animation has at most {MAX_FRAMES} frames (give --frames N, or a later --time)"
                );
            }
            remaining as u32
        }
        (None, None, _) => bail!(
            "--turntable: nothing to animate: INPUT has one time point; give --turntable DEGREES (and --frames N)"
        ),
    };
    let (mut base, sources) = match &loaded {
        Loaded::Slabs(s) => (s.settings(&flags, threads)?, &s.sources),
        Loaded::Series(series) => (
            settings(&flags, &series.first, threads)?,
            &series.first.sources,
        ),
    };
    // One scale for every frame: the framed region's diagonal.
    if flags.fit.is_none() {
        base.framing.fit = volshade_core::render::Fit::EveryView;
    }
    base.check()?;

    // Open the output only now: bad flags above leave nothing behind.
    let mut output = PendingOutput::create_or_stdout(&args.output, policy)
        .map_err(|e| anyhow::anyhow!("-o: {e}"))?;
    output
        .refuse_inputs(sources)
        .map_err(|e| anyhow::anyhow!("-o: {e}"))?;
    let colour = base.blend.colour().is_some_and(|c| !c.is_grey());
    let mut writer = AnimationWriter::new(
        &mut output,
        format,
        base.image_size,
        frames,
        args.fps,
        colour,
    )?;
    let progress = std::io::stderr().is_terminal();
    let mut render_ms = 0.0;
    // A turntable of one volume is static mode's case: the volume is
    // classified once and every frame drawn from its classification (the
    // same bytes as streaming it). Other time points stream.
    let first_frames = (0..frames)
        .filter(|&k| (first_time + k as usize) % time_points == first_time)
        .count();
    let prepared = match (first_frames > 1, &loaded) {
        (true, Loaded::Series(series)) => {
            volshade_core::StaticVolume::prepare(&series.first.volume, &base)?
        }
        _ => None,
    };
    for k in 0..frames {
        let mut frame_settings = base;
        if let Some(degrees) = args.turntable {
            frame_settings.rotation_degrees[1] += degrees * k as f64 / frames as f64;
        }
        let t = (first_time + k as usize) % time_points;
        let rendered_at = Instant::now();
        let frame = match &loaded {
            Loaded::Slabs(s) => crate::render::render_slabs(s, &frame_settings)?,
            Loaded::Series(series) => {
                if let (true, Some(c)) = (t == first_time, &prepared) {
                    c.render(&frame_settings)?
                } else if t == first_time {
                    volshade_core::render::render(&series.first.volume, &frame_settings)?
                } else {
                    volshade_core::render::render(&series.volume_at(t)?, &frame_settings)?
                }
            }
        };
        render_ms += rendered_at.elapsed().as_secs_f64() * 1e3;
        match &frame.colour {
            Some(rgb) if colour => writer.push(rgb.as_flattened())?,
            _ => writer.push(&frame.image.pixels)?,
        }
        if progress {
            progress_bar(k + 1, frames, started);
        }
    }
    writer.finish()?;
    output.commit()?;
    if progress {
        eprintln!();
    }
    if args.json {
        let [w, h] = base.image_size;
        out!(
            "{}",
            serde_json::json!({
                "command": "animate",
                "output": args.output.display().to_string(),
                "format": format!("{format:?}").to_lowercase(),
                "frames": frames,
                "width": w,
                "height": h,
                "fps": args.fps,
                "time_points": time_points,
                "turntable_degrees": args.turntable,
                "ms_per_frame": render_ms / frames as f64,
                "ms_total": started.elapsed().as_secs_f64() * 1e3,
            })
        );
    }
    Ok(())
}

/// `frame 12/36 [=========>          ] 1.2 s` on one rewritten line.
fn progress_bar(done: u32, total: u32, started: Instant) {
    const WIDTH: usize = 30;
    let filled = (done as usize * WIDTH) / total as usize;
    let bar: String = (0..WIDTH)
        .map(|i| if i < filled { '=' } else { ' ' })
        .collect();
    let mut err = std::io::stderr();
    let _ = write!(
        err,
        "\rframe {done}/{total} [{bar}] {:.1} s",
        started.elapsed().as_secs_f64()
    );
    let _ = err.flush();
}
