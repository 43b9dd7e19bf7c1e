//! `volshade render`.

use crate::args::{CutShowsArg, Index, InterpolateArg, RenderArgs, RenderFlags, Specular};
use crate::input;
use anyhow::{bail, Result};
use std::time::Instant;
use volshade_core::cut_away::{Cut, CutAway, CutShows, MAX_CUTS};
use volshade_core::lights_and_shadows::AxisLights;
use volshade_core::plane_interpolator::Interpolation;
use volshade_core::render::{render, RenderSettings, Shading};
use volshade_core::{LightingModel, SpecularModel, TableIndex};
use volshade_formats::output::{check_extension, PendingOutput};
use volshade_formats::OutputPolicy;

/// Check the output's name and open it before any work: a wrong name or an
/// unusable destination fails at once, and nothing is read first.
pub fn open_png_output(path: &std::path::Path, policy: &OutputPolicy) -> Result<PendingOutput> {
    if path != std::path::Path::new("-") {
        check_extension(
            path,
            &[".png"],
            ".png (render writes PNG images; - is standard output)",
        )
        .map_err(|e| anyhow::anyhow!("-o: {e}"))?;
    }
    PendingOutput::create_or_stdout(path, policy).map_err(|e| anyhow::anyhow!("-o: {e}"))
}

pub fn run(args: RenderArgs, policy: &OutputPolicy) -> Result<()> {
    let started = Instant::now();
    let threads = args.input.threads();
    // Flags first, then the output, then the input: nothing is read before
    // every flag is known to be good.
    check_flags(&args.flags)?;
    let mut output = open_png_output(&args.output, policy)?;

    let loaded_at = Instant::now();
    let input = input::load(args.input.input.as_deref(), &args.input.file, threads)?;
    output
        .refuse_inputs(&input.sources)
        .map_err(|e| anyhow::anyhow!("-o: {e}"))?;
    let volume_ms = loaded_at.elapsed().as_secs_f64() * 1e3;

    let settings = settings(&args.flags, &input, threads)?;
    let threshold = settings.threshold;
    let frame = render(&input.volume, &settings)?;

    let encoded_at = Instant::now();
    let image = &frame.image;
    volshade_formats::png::encode_grey(&mut output, image.width, image.height, &image.pixels)?;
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
            "zoom": frame.plan.scale * input.volume.spacing().iter().cloned().fold(f64::INFINITY, f64::min),
            "base_image": [bw, bh],
            "footprint": frame.plan.footprint.pixels(),
            "interpolation": settings.interpolation.name(),
            "interpolated": frame.plan.resample.map(|r| serde_json::json!({
                "axis": (["x", "y", "z"][r.axis]), "planes_per_slice": r.factor, "grid": frame.plan.dims,
            })),
            "ms": {
                "volume": volume_ms,
                "interpolation": t.interpolation_ms,
                "preparation": t.preparation_ms,
                "visibility": t.visibility_ms,
                "merge": t.merge_ms,
                "shading": t.shading_ms,
                "resampling": t.resampling_ms,
                "encode": encode_ms,
                "total": started.elapsed().as_secs_f64() * 1e3,
            },
        });
        out!("{line}");
    }
    Ok(())
}

/// Check every rendering flag that needs more than its own value parser
/// (axis lights with shadows, cuts), before any file is read.
pub fn check_flags(flags: &RenderFlags) -> Result<()> {
    lights_and_cuts(flags).map(|_| ())
}

/// The axis lights and the cut-away the flags describe.
fn lights_and_cuts(flags: &RenderFlags) -> Result<(AxisLights, CutAway)> {
    let axis_lights = match &flags.axis_lights {
        Some(list) => AxisLights::parse(list, flags.shadows)
            .map_err(|e| anyhow::anyhow!("--axis-lights: {e}"))?,
        None => AxisLights::default(),
    };
    if flags.cut.len() > MAX_CUTS {
        bail!("--cut: {} cuts given; at most {MAX_CUTS}", flags.cut.len());
    }
    let cuts = flags
        .cut
        .iter()
        .map(|c| Cut::parse(c).map_err(|e| anyhow::anyhow!("--cut: {e}")))
        .collect::<Result<Vec<_>>>()?;
    let shows = match flags.cut_shows {
        CutShowsArg::Grey => CutShows::Grey,
        CutShowsArg::Surface => CutShows::Surface,
    };
    let cut_away = CutAway {
        grey_floor: flags.cut_floor,
        ..CutAway::new(&cuts, shows).map_err(|e| anyhow::anyhow!("--cut: {e}"))?
    };
    Ok((axis_lights, cut_away))
}

/// The frame settings the rendering flags describe, for this input.
pub fn settings(
    flags: &RenderFlags,
    input: &input::Input,
    threads: usize,
) -> Result<RenderSettings> {
    let index = match flags.index {
        Index::Msb => TableIndex::MostSignificantBits,
        Index::BlockFloat => TableIndex::BlockFloatingPoint,
    };
    let shading = if flags.exact_normals {
        match input.generated {
            Some(g) => Shading::ExactNormals(g.shape),
            None => bail!("--exact-normals: only a generated volume has exact normals"),
        }
    } else {
        match (flags.lut_bits, flags.lut) {
            (Some(bits), _) => Shading::Table { bits, index },
            (None, Some(0)) => Shading::DoublePrecision,
            (None, Some(index_bits)) => Shading::Table {
                bits: index_bits / 3,
                index,
            },
            (None, None) => Shading::DoublePrecision,
        }
    };
    let threshold = match (flags.threshold.0, input.generated) {
        (Some(t), _) => t,
        (None, Some(_)) => 128,
        (None, None) => input.volume.otsu_threshold(),
    };
    let (axis_lights, cut_away) = lights_and_cuts(flags)?;
    let settings = RenderSettings {
        estimator: flags.estimator.into(),
        shading,
        threshold,
        rotation_degrees: flags.view.unwrap_or(flags.rotate),
        orientation: input.orientation,
        zoom: flags.zoom,
        image_size: flags.size,
        light: flags.light,
        lighting: LightingModel {
            ambient: flags.ambient,
            diffuse: flags.diffuse,
            specular: flags.specular,
            shininess: flags.shininess,
            specular_model: match flags.specular_model {
                Specular::Phong => SpecularModel::Phong,
                Specular::Blinn => SpecularModel::BlinnPhong,
            },
        },
        axis_lights,
        cut_away,
        threads,
        cpu: flags.cpu.map(Into::into),
        interpolation: match flags.interpolate {
            InterpolateArg::None => Interpolation::None,
            InterpolateArg::Linear => Interpolation::Linear,
        },
    };
    Ok(settings)
}
