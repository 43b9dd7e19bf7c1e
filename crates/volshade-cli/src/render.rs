//! `volshade render`.

use crate::args::RenderCommand;
use crate::input;
use anyhow::Result;
use std::time::Instant;
use volshade_core::render::render;
use volshade_formats::OutputPolicy;
pub use volshade_settings::settings::*;
use volshade_settings::slab_input::SlabInput;

pub fn run(command: RenderCommand, policy: &OutputPolicy) -> Result<()> {
    let RenderCommand {
        render: args,
        memory,
    } = command;
    let started = Instant::now();
    let threads = args.input.threads();
    // Flags first, then the output, then the input: nothing is read before
    // every flag is known to be good.
    check_flags(&args.flags)?;
    check_json_output(args.json, &args.output)?;
    let mut output = open_png_output(&args.output, policy)?;

    let loaded_at = Instant::now();
    let mut file = volshade_settings::settings::file_args_for(&args.flags.blend, &args.input.file);
    let mut flags = args.flags.clone();
    let spec = args.input.input.as_deref();
    // An OME-Zarr pyramid: the level the zoom asks for.
    let level = volshade_settings::input::choose_level(spec, &mut file, &mut flags)?;
    let frames_of = (&flags.estimator, &blend(&flags.blend)?, flags.size);
    let (frame, settings, input, volume_ms) = match SlabInput::open(
        spec, &file, &memory, frames_of, threads,
    )? {
        Some(slabs) => {
            output
                .refuse_inputs(&slabs.sources)
                .map_err(|e| anyhow::anyhow!("-o: {e}"))?;
            let settings = slabs.settings(&flags, threads)?;
            let volume_ms = loaded_at.elapsed().as_secs_f64() * 1e3;
            let frame = render_slabs(&slabs, &settings)?;
            let described = Described::of_slabs(&slabs);
            (frame, settings, described, volume_ms)
        }
        None => {
            // The memory limit caps what is read whole, before it is allocated.
            let file = match memory.memory_limit {
                Some(limit) => volshade_settings::flags::FileArgs {
                    max_input_bytes: file.max_input_bytes.min(limit),
                    ..file
                },
                None => file,
            };
            let input = input::load(spec, &file, threads).map_err(|e| match memory.memory_limit {
                    Some(limit) if limit < args.input.file.max_input_bytes => e.context(format!(
                        "--memory-limit {limit} (a compressed file is read whole; convert it to .nii to render it a slab at a time)"
                    )),
                    _ => e,
                })?;
            output
                .refuse_inputs(&input.sources)
                .map_err(|e| anyhow::anyhow!("-o: {e}"))?;
            let volume_ms = loaded_at.elapsed().as_secs_f64() * 1e3;
            let settings = settings(&flags, &input, threads)?;
            let frame = render(&input.volume, &settings)?;
            (frame, settings, Described::of_input(&input), volume_ms)
        }
    };
    let threshold = settings.threshold;
    if let Some(note) = volshade_settings::settings::interpolation_note(&frame.plan, &input.grid) {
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
            "volume": input.grid.dims(),
            "spacing": input.grid.spacing(),
            // Rendered one slab of planes at a time: how many.
            "slabs": input.slabs,
            // An OME-Zarr pyramid's level read, of how many.
            "level": level.map(|(chosen, levels)| serde_json::json!({"chosen": chosen, "levels": levels})),
            "window": input.window,
            "threshold": threshold,
            "threads": threads,
            // A file that states no orientation: what was assumed (null
            // when the file states one, or for a generated volume).
            "assumed_orientation": input.assumed_orientation,
            "zoom": frame.plan.scale * input.grid.spacing().iter().cloned().fold(f64::INFINITY, f64::min),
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
                    input.grid.dims(),
                    input.grid.spacing(),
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

/// What `--json` says of the input besides the frame.
struct Described {
    /// The stored grid (a whole volume, or the slabs' first plane).
    grid: volshade_core::Volume,
    window: Option<[f64; 2]>,
    assumed_orientation: Option<String>,
    slabs: Option<usize>,
}

impl Described {
    fn of_input(input: &input::Input) -> Self {
        Described {
            grid: input.volume.clone(),
            window: input.window,
            assumed_orientation: match input.generated {
                Some(_) => None,
                None => input.frame.assumed_code().map(|c| c.name()),
            },
            slabs: None,
        }
    }

    fn of_slabs(slabs: &SlabInput) -> Self {
        Described {
            grid: slabs.head.clone(),
            window: slabs.window,
            assumed_orientation: match slabs.generated {
                Some(_) => None,
                None => slabs.frame.assumed_code().map(|c| c.name()),
            },
            slabs: Some(slabs.elements),
        }
    }
}

/// A frame of `slabs` with `settings`: planned on its grid, rendered one
/// slab at a time (`sort_last::render_in_slabs`), with a progress line on
/// a terminal.
pub fn render_slabs(
    slabs: &SlabInput,
    settings: &volshade_core::render::RenderSettings,
) -> Result<volshade_core::render::Frame> {
    use std::io::IsTerminal;
    let plan = volshade_core::render::plan(&slabs.head, settings)?;
    let progress = std::io::stderr().is_terminal() && slabs.elements > 1;
    let mut asked = 0;
    let frame = volshade_core::sort_last::render_in_slabs::<anyhow::Error>(
        &plan,
        slabs.elements,
        |r, previous| {
            asked += 1;
            if progress {
                eprint!("\rslab {asked} of {}", slabs.elements);
            }
            slabs.slab(r, previous)
        },
    );
    if progress {
        eprint!("\r\x1b[K");
    }
    frame
}
