//! `volshade view`: load the input, then hand it to the viewer.

use crate::args::ViewArgs;
use crate::input::Series;
use crate::render::settings;
use anyhow::Result;
use std::sync::Arc;
use volshade_core::cut_away::CutShows;
use volshade_core::render::{Blend, Fit, Light, Reduction, Shading};
use volshade_viewer::{script, ViewerConfig};

pub fn run(args: ViewArgs, policy: &volshade_formats::OutputPolicy) -> Result<()> {
    let threads = args.input.threads();
    crate::render::check_flags(&args.flags)?;
    if let Some(path) = &args.screenshot {
        volshade_formats::output::check_extension(path, &[".png"], ".png")
            .map_err(|e| anyhow::anyhow!("--screenshot: {e}"))?;
    }
    // The script is read first: a bad line fails before any loading.
    let steps = match &args.script {
        Some(path) => Some(script::read(path)?),
        None => None,
    };
    let file = volshade_settings::settings::file_args_for(&args.flags.blend, &args.input.file);
    let series = Arc::new(Series::load(args.input.input.as_deref(), &file, threads)?);
    let mut settings = settings(&args.flags, &series.first, threads)?;
    // One scale as the view turns: the framed region's diagonal.
    if args.flags.fit.is_none() {
        settings.framing.fit = volshade_core::render::Fit::EveryView;
    }
    let loader = {
        let series = Arc::clone(&series);
        Box::new(move |t: usize, window: Option<[f64; 2]>| {
            series
                .volume_at_window(t, window.or(series.first.window))
                .map_err(|e| format!("{e:#}"))
        })
    };
    let mut title = args.input.input.clone().unwrap_or_else(|| "sphere".into());
    if series.first.generated.is_none() {
        if let Some(code) = series.first.frame.assumed_code() {
            title = format!("{title} (orientation assumed {})", code.name());
        }
    }
    let config = ViewerConfig {
        title,
        first: series.first.volume.clone(),
        first_time_point: args.input.file.time,
        time_points: series.time_points(),
        window: series.first.window,
        load: loader,
        settings,
        script: steps,
        screenshot: args.screenshot.clone(),
        playback_fps: args.fps,
        output_policy: policy.with_inputs(&series.first.sources),
    };
    for shot in volshade_viewer::run(config)? {
        let s = &shot.frame.settings;
        let (lut, index) = match s.shading {
            Shading::Table { bits, index } => (Some(3 * bits), Some(index.name())),
            _ => (None, None),
        };
        out!(
            "{}",
            serde_json::json!({
                "screenshot": shot.path.display().to_string(),
                "width": shot.frame.width,
                "height": shot.frame.height,
                "rotate": s.rotation_degrees,
                "zoom": shot.frame.zoom,
                "zoom_set": s.zoom.is_some(),
                "estimator": s.estimator.name(),
                "lut": lut,
                "index": index,
                "threshold": s.threshold,
                "time": shot.frame.time_point,
                "axis_lights": s.axis_lights.lights().map(|l| l.name()).collect::<Vec<_>>(),
                "shadows": s.axis_lights.shadows,
                "cut_active": s.cut_away.is_active(),
                "cuts": s.cut_away.cuts.iter().flatten().map(|c| c.to_string()).collect::<Vec<_>>(),
                "window": shot.frame.window,
                "light": light_flag(s.light),
                "framing": s.framing.region,
                "pan": s.pan,
                "blend": s.blend.name(),
                "render_args": render_args(&shot.frame),
                "ms": shot.frame.milliseconds,
            })
        );
    }
    Ok(())
}

/// A ramp as `--opacity` and `--opacity-gradient` read it.
fn ramp_flag(ramp: &volshade_core::transfer_function::Ramp) -> String {
    ramp.points()
        .iter()
        .map(|(x, y)| format!("{x}:{y}"))
        .collect::<Vec<_>>()
        .join(",")
}

/// `--light` for a light in the picture's terms (the viewer's light keys
/// make one); `None` for a light fixed to the volume, which came from the
/// command line as it is.
fn light_flag(light: Light) -> Option<String> {
    match light {
        // The renderer's view frame has y down and depth away; the flag's y is up, z toward the viewer.
        Light::View(v) => Some(format!("view:{},{},{}", v[0], -v[1], -v[2])),
        Light::Volume(_) => None,
    }
}

/// The `volshade render` flags that reproduce a screenshot, added to the
/// `view` command's INPUT and its lighting flags: everything the viewer
/// can change, and the framing it fixed when it started.
fn render_args(frame: &volshade_viewer::Rendered) -> Vec<String> {
    let s = &frame.settings;
    let mut args: Vec<String> = Vec::new();
    let mut flag = |name: &str, value: String| {
        args.push(name.to_string());
        args.push(value);
    };
    let [w, h] = s.image_size;
    flag("--size", format!("{w}x{h}"));
    let [rx, ry, rz] = s.rotation_degrees;
    flag("--rotate", format!("{rx},{ry},{rz}"));
    if s.zoom.is_some() {
        flag("--zoom", frame.zoom.to_string());
    }
    flag("--estimator", s.estimator.name().to_string());
    match s.shading {
        Shading::Table { bits, index } => {
            flag("--lut", (3 * bits).to_string());
            flag("--index", index.name().to_string());
        }
        Shading::DoublePrecision => flag("--lut", "off".into()),
        Shading::ExactNormals(_) => {}
    }
    flag("--threshold", s.threshold.to_string());
    if let Some([low, high]) = frame.window {
        flag("--window", format!("{low}:{high}"));
    }
    flag("--time", frame.time_point.to_string());
    match s.framing.region {
        Some([l, h]) => flag(
            "--framing",
            format!("{},{},{},{},{},{}", l[0], l[1], l[2], h[0], h[1], h[2]),
        ),
        None => flag("--framing", "volume".into()),
    }
    flag(
        "--fit",
        match s.framing.fit {
            Fit::ThisView => "this-view",
            Fit::EveryView => "every-view",
        }
        .into(),
    );
    if s.pan != [0.0; 2] {
        flag("--pan", format!("{},{}", s.pan[0], s.pan[1]));
    }
    // Axis lights replace the one light; the default needs no flag.
    if !s.axis_lights.is_active() && s.light != Light::default() {
        if let Some(light) = light_flag(s.light) {
            flag("--light", light);
        }
    }
    if s.axis_lights.is_active() {
        let names: Vec<&str> = s.axis_lights.lights().map(|l| l.name()).collect();
        flag("--axis-lights", names.join(","));
    }
    if s.axis_lights.is_active() && s.axis_lights.shadows {
        args.push("--shadows".into());
    }
    match &s.blend {
        Blend::Surface => {}
        Blend::Projection(reduction, colour) => {
            args.push("--blend".into());
            args.push(s.blend.name().into());
            args.push("--colour".into());
            args.push(colour.describe());
            if s.depth_cue != 0.0 && *reduction == Reduction::Maximum {
                args.push("--depth-cue".into());
                args.push(s.depth_cue.to_string());
            }
        }
        Blend::Composite(c) => {
            args.push("--blend".into());
            args.push("composite".into());
            args.push("--opacity".into());
            args.push(ramp_flag(&c.transfer.opacity));
            args.push("--colour".into());
            args.push(c.transfer.colour.describe());
            if let Some(g) = &c.transfer.gradient {
                args.push("--opacity-gradient".into());
                args.push(ramp_flag(g));
            }
            args.push("--termination".into());
            args.push(c.termination.to_string());
            let [r, g, b] = c.background;
            args.push("--background".into());
            args.push(format!("#{r:02x}{g:02x}{b:02x}"));
            args.push("--integration".into());
            args.push(c.integration.name().into());
        }
    }
    let cuts: Vec<String> = s
        .cut_away
        .cuts
        .iter()
        .flatten()
        .map(|c| c.to_string())
        .collect();
    if !cuts.is_empty() {
        for cut in cuts {
            args.push("--cut".into());
            args.push(cut);
        }
        args.extend([
            "--cut-units".into(),
            "voxels".into(),
            "--cut-shows".into(),
            match s.cut_away.shows {
                CutShows::Grey => "grey".into(),
                CutShows::Surface => "surface".into(),
            },
            "--cut-floor".into(),
            s.cut_away.grey_floor.to_string(),
        ]);
    }
    args
}
