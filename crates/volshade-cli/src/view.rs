//! `volshade view`: load the input, then hand it to the viewer.

use crate::args::ViewArgs;
use crate::input::Series;
use crate::render::settings;
use anyhow::Result;
use std::sync::Arc;
use volshade_core::render::Shading;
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
    let series = Arc::new(Series::load(
        args.input.input.as_deref(),
        &args.input.file,
        threads,
    )?);
    let settings = settings(&args.flags, &series.first, threads)?;
    let loader = {
        let series = Arc::clone(&series);
        Box::new(move |t: usize| series.volume_at(t).map_err(|e| format!("{e:#}")))
    };
    let title = args.input.input.clone().unwrap_or_else(|| "sphere".into());
    let config = ViewerConfig {
        title,
        first: series.first.volume.clone(),
        first_time_point: args.input.file.time,
        time_points: series.time_points(),
        load_time_point: loader,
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
                "ms": shot.frame.milliseconds,
            })
        );
    }
    Ok(())
}
