//! `volshade render`.

use crate::args::RenderArgs;
use crate::input;
use anyhow::Result;
use std::time::Instant;
use volshade_core::render::render;
use volshade_formats::OutputPolicy;
pub use volshade_settings::settings::*;

pub fn run(args: RenderArgs, policy: &OutputPolicy) -> Result<()> {
    let started = Instant::now();
    let threads = args.input.threads();
    // Flags first, then the output, then the input: nothing is read before
    // every flag is known to be good.
    check_flags(&args.flags)?;
    check_json_output(args.json, &args.output)?;
    let mut output = open_png_output(&args.output, policy)?;

    let loaded_at = Instant::now();
    let file = volshade_settings::settings::file_args_for(&args.flags.blend, &args.input.file);
    let input = input::load(args.input.input.as_deref(), &file, threads)?;
    output
        .refuse_inputs(&input.sources)
        .map_err(|e| anyhow::anyhow!("-o: {e}"))?;
    let volume_ms = loaded_at.elapsed().as_secs_f64() * 1e3;

    let settings = settings(&args.flags, &input, threads)?;
    let threshold = settings.threshold;
    let frame = render(&input.volume, &settings)?;
    if let Some(note) = volshade_settings::settings::interpolation_note(&frame.plan, &input.volume)
    {
        eprintln!("{note}");
    }

    let encoded_at = Instant::now();
    let image = &frame.image;
    match &frame.colour {
        Some(rgb) => {
            volshade_formats::png::encode_rgb(&mut output, image.width, image.height, rgb)?
        }
        None => volshade_formats::png::encode_grey(
            &mut output,
            image.width,
            image.height,
            &image.pixels,
        )?,
    }
    output.commit()?;
    let encode_ms = encoded_at.elapsed().as_secs_f64() * 1e3;

    if args.json {
        let t = frame.timings;
        let [bw, bh] = frame.plan.base_size;
        let line = serde_json::json!({
            "command": "render",
            "output": args.output.display().to_string(),
            "width": image.width,
            "height": image.height,
            "pixels_covered": frame.covered_pixels(),
            "volume": input.volume.dims(),
            "spacing": input.volume.spacing(),
            "window": input.window,
            "threshold": threshold,
            "threads": threads,
            // A file that states no orientation: what was assumed (null
            // when the file states one, or for a generated volume).
            "assumed_orientation": match input.generated {
                Some(_) => None,
                None => input.frame.assumed_code().map(|c| c.name()),
            },
            "zoom": frame.plan.scale * input.volume.spacing().iter().cloned().fold(f64::INFINITY, f64::min),
            "base_image": [bw, bh],
            "base_pixel_mm": 1.0 / frame.plan.base_scale,
            "framing": {
                "region": settings.framing.region,
                "fit": match settings.framing.fit {
                    volshade_core::render::Fit::ThisView => "this-view",
                    volshade_core::render::Fit::EveryView => "every-view",
                },
                "pan": settings.pan,
            },
            "footprint": frame.plan.footprint.pixels(),
            "interpolation": settings.interpolation.name(),
            "blend": settings.blend.name(),
            // The surface the frame drew (cut-aways, axis lights and exact
            // normals draw voxel surfaces whatever was asked).
            "surface": match &frame.plan.blend {
                volshade_core::frame_plan::BlendStage::Surface(s) => Some(s.detail().name()),
                _ => None,
            },
            // How the composite applied its transfer function (cut-aways
            // composite pre-classified whatever was asked).
            "integration": match &frame.plan.blend {
                volshade_core::frame_plan::BlendStage::Composite(c) => Some(if c.pre_integration.is_some() {
                    "pre-integrated"
                } else {
                    "pre-classified"
                }),
                _ => None,
            },
            "colour": settings.blend.colour().map(|c| c.describe()),
            "interpolated": frame.plan.resample.map(|r| serde_json::json!({
                "axis": (["x", "y", "z"][r.axis]), "planes_per_slice": r.factor, "grid": frame.plan.dims,
                "planes_asked": volshade_core::plane_interpolator::Resample::asked(
                    input.volume.dims(),
                    input.volume.spacing(),
                ),
            })),
            "ms": serde_json::Value::Null,
        });
        // The stages this blend ran, each under its own name.
        let mut ms = serde_json::Map::new();
        ms.insert("volume".into(), volume_ms.into());
        for (stage, t) in t.by_stage(&frame.plan.blend) {
            ms.insert(stage.into(), t.into());
        }
        ms.insert("encode".into(), encode_ms.into());
        ms.insert(
            "total".into(),
            (started.elapsed().as_secs_f64() * 1e3).into(),
        );
        let mut line = line;
        line["ms"] = serde_json::Value::Object(ms);
        out!("{line}");
    }
    Ok(())
}
