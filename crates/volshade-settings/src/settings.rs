//! The flags turned into the core's `RenderSettings`: the one function
//! every front end calls (`settings`, or `settings_from` for a volume split
//! among processes), with the checks that need more than one flag, and the
//! PNG output every renderer opens the same way.

use crate::flags::{
    BlendArg, BlendFlags, CutShowsArg, CutUnits, FitArg, FramingArg, Index, InterpolateArg,
    LightArg, RenderFlags, Specular,
};
use crate::input;
use anyhow::{bail, Result};
use volshade_core::cut_away::{Cut, CutAway, CutShows, MAX_CUTS};
use volshade_core::lights_and_shadows::AxisLights;
use volshade_core::plane_interpolator::Interpolation;
use volshade_core::render::{
    Blend, Compositing, Fit, Framing, Light, Reduction, RenderSettings, Shading,
};
use volshade_core::transfer_function::{ColourMap, TransferFunction};
use volshade_core::{LightingModel, SpecularModel, TableIndex};
use volshade_formats::output::{check_extension, PendingOutput};
use volshade_formats::patient_frame::{PatientFrame, DIRECTION_NAMES};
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

/// `--json` prints to standard output, so it cannot share it with the
/// image (`-o -`): the JSON line would end up inside the PNG stream.
pub fn check_json_output(json: bool, output: &std::path::Path) -> Result<()> {
    if json && output == std::path::Path::new("-") {
        bail!("--json: standard output carries the image (-o -); write the image to a file, or leave out --json");
    }
    Ok(())
}

/// Check every rendering flag that needs more than its own value parser
/// (axis lights with shadows, cuts), before any file is read.
pub fn check_flags(flags: &RenderFlags) -> Result<()> {
    blend(&flags.blend)?;
    let stored = PatientFrame::stored([1; 3], [1.0; 3]);
    let (lights, _) = lights_and_cuts(flags, &stored)?;
    if lights.is_active() && flags.light.is_some() {
        bail!("--light: axis lights (--axis-lights) replace the one light; give one or the other");
    }
    Ok(())
}

/// `--axis-lights` with every direction name turned into the stored axis
/// nearest it (`anterior` on an LPS scan is `-y`).
fn axis_light_names(list: &str, frame: &PatientFrame) -> String {
    list.split(',')
        .map(|name| {
            let name = name.trim();
            match DIRECTION_NAMES.iter().find(|(n, _)| *n == name) {
                Some((_, ras)) => {
                    let (axis, positive) = frame.nearest_axis(*ras);
                    format!(
                        "{}{}",
                        if positive { '+' } else { '-' },
                        ["x", "y", "z"][axis]
                    )
                }
                None => name.to_string(),
            }
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// A cut given in the patient's RAS millimetres, in voxel indices.
fn cut_in_voxels(cut: Cut, spec: &str, frame: &PatientFrame) -> Result<Cut> {
    match cut {
        Cut::Box { min, max } => {
            if !frame.is_axis_aligned() {
                bail!(
                    "--cut {spec}: a box in mm needs a scan whose axes lie along the patient's; this one is oblique (use halfspace cuts, or --cut-units voxels)"
                );
            }
            let (a, b) = (frame.index_of(min), frame.index_of(max));
            Ok(Cut::Box {
                min: [0, 1, 2].map(|k| a[k].min(b[k])),
                max: [0, 1, 2].map(|k| a[k].max(b[k])),
            })
        }
        Cut::HalfSpace { normal, offset } => {
            // A·p > D with p = origin + Σ axis_c · spacing_c · i_c.
            let dot = |u: [f64; 3], v: [f64; 3]| u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
            Ok(Cut::HalfSpace {
                normal: [0, 1, 2].map(|c| dot(normal, frame.axes[c]) * frame.spacing[c]),
                offset: offset - dot(normal, frame.origin),
            })
        }
    }
}

/// The axis lights and the cut-away the flags describe, in the stored
/// axes of a volume placed by `frame`.
fn lights_and_cuts(flags: &RenderFlags, frame: &PatientFrame) -> Result<(AxisLights, CutAway)> {
    let axis_lights = match &flags.axis_lights {
        Some(list) => {
            AxisLights::parse(&axis_light_names(list, frame), flags.shadows).map_err(|e| {
                anyhow::anyhow!(
                    "--axis-lights: {e} (or anterior, posterior, left, right, superior, inferior)"
                )
            })?
        }
        None => AxisLights::default(),
    };
    if flags.cut.len() > MAX_CUTS {
        bail!("--cut: {} cuts given; at most {MAX_CUTS}", flags.cut.len());
    }
    let cuts = flags
        .cut
        .iter()
        .map(|c| {
            let cut = Cut::parse(c).map_err(|e| anyhow::anyhow!("--cut: {e}"))?;
            match flags.cut_units {
                CutUnits::Voxels => Ok(cut),
                CutUnits::Mm => cut_in_voxels(cut, c, frame),
            }
        })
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

/// The blend the flags describe: composite with the preset's (or the
/// default) transfer function and any flags over it, or a projection.
pub fn blend(flags: &BlendFlags) -> Result<Blend> {
    let chosen = flags.blend.unwrap_or(match flags.preset {
        Some(_) => BlendArg::Composite,
        None => BlendArg::Surface,
    });
    let colour = || -> Result<Option<ColourMap>> {
        flags
            .colour
            .as_deref()
            .map(|c| ColourMap::parse(c).map_err(|e| anyhow::anyhow!("--colour: {e}")))
            .transpose()
    };
    let composite_only = [
        ("--opacity", flags.opacity.is_some()),
        ("--opacity-gradient", flags.opacity_gradient.is_some()),
        ("--preset", flags.preset.is_some()),
        // Given other than their defaults (a default cannot be told apart).
        ("--termination", flags.termination != 0.99),
        ("--background", flags.background != [0; 3]),
        (
            "--integration",
            flags.integration != crate::flags::IntegrationArg::PreIntegrated,
        ),
    ];
    if flags.depth_cue != 0.0 && chosen != BlendArg::Projection(Reduction::Maximum) {
        bail!(
            "--depth-cue: only with --blend mip (the blend is {})",
            chosen.name()
        );
    }
    if chosen != BlendArg::Composite {
        if let Some((flag, _)) = composite_only.iter().find(|(_, given)| *given) {
            bail!(
                "{flag}: only with --blend composite (the blend is {})",
                chosen.name()
            );
        }
    }
    Ok(match chosen {
        BlendArg::Surface => {
            if flags.colour.is_some() {
                bail!("--colour: only with --blend composite or a projection");
            }
            Blend::Surface
        }
        BlendArg::Projection(r) => Blend::Projection(r, colour()?.unwrap_or_default()),
        BlendArg::Composite => {
            let mut transfer = match &flags.preset {
                Some(name) => {
                    TransferFunction::preset(name).map_err(|e| anyhow::anyhow!("--preset: {e}"))?
                }
                None => TransferFunction::default(),
            };
            if let Some(text) = &flags.opacity {
                transfer.opacity = TransferFunction::parse_opacity(text)
                    .map_err(|e| anyhow::anyhow!("--opacity: {e}"))?;
            }
            if let Some(text) = &flags.opacity_gradient {
                transfer.gradient = Some(
                    TransferFunction::parse_gradient(text)
                        .map_err(|e| anyhow::anyhow!("--opacity-gradient: {e}"))?,
                );
            }
            if let Some(map) = colour()? {
                transfer.colour = map;
            }
            Blend::Composite(Compositing {
                transfer,
                termination: flags.termination,
                background: flags.background,
                integration: flags.integration.into(),
            })
        }
    })
}

/// The grey value from which voxels count for framing: the surface's
/// threshold, the first grey value a composite gives any opacity, or any
/// non-zero voxel for a projection.
fn framed_from(blend: &Blend, threshold: u8) -> u8 {
    match blend {
        Blend::Surface => threshold,
        Blend::Composite(c) => (1..=255u8)
            .find(|&v| c.transfer.opacity.at(v as f32) > 0.0)
            .unwrap_or(255),
        Blend::Projection(..) => 1,
    }
}

/// The frame settings the rendering flags describe, for this input.
pub fn settings(
    flags: &RenderFlags,
    input: &input::Input,
    threads: usize,
) -> Result<RenderSettings> {
    let placed = Placement {
        generated: input.generated,
        frame: &input.frame,
        orientation: input.orientation,
    };
    settings_from(
        flags,
        &placed,
        threads,
        || input.volume.otsu_threshold(),
        |t| input.volume.opaque_bounds(t),
    )
}

/// What the settings take from an input besides its voxels.
pub struct Placement<'a> {
    /// The generated solid, if the input is one.
    pub generated: Option<volshade_core::GeneratedVolume>,
    pub frame: &'a PatientFrame,
    pub orientation: volshade_core::axonometric_projection::Rotation,
}

/// [`settings`] with the two facts it needs of the voxels given as
/// functions: Otsu's threshold (asked only when `--threshold auto` on a
/// file) and the opaque bounds at a grey value (asked only for `--framing
/// opaque`). A volume split among processes reduces both over them.
pub fn settings_from(
    flags: &RenderFlags,
    input: &Placement<'_>,
    threads: usize,
    otsu: impl FnOnce() -> u8,
    opaque_bounds: impl FnOnce(u8) -> Option<[[usize; 3]; 2]>,
) -> Result<RenderSettings> {
    let index = match flags.index {
        Index::Msb => TableIndex::MostSignificantBits,
        Index::BlockFloat => TableIndex::BlockFloatingPoint,
        Index::Cube => TableIndex::CubeMap,
    };
    let shading = if flags.exact_normals {
        match input.generated {
            Some(g) => Shading::ExactNormals(g.shape),
            None => bail!(
                "--exact-normals: only the generated solids (sphere, ellipsoid, box, cylinder, torus) have exact normals"
            ),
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
        (None, None) => otsu(),
    };
    let (axis_lights, cut_away) = lights_and_cuts(flags, input.frame)?;
    let blend = blend(&flags.blend)?;
    let framing = match flags.framing {
        FramingArg::Volume => Framing::default(),
        FramingArg::Box(region) => Framing {
            region: Some(region),
            fit: Fit::ThisView,
        },
        FramingArg::Opaque => Framing {
            region: opaque_bounds(framed_from(&blend, threshold))
                .map(|[low, high]| [low.map(|v| v as f64), high.map(|v| v as f64)]),
            fit: Fit::ThisView,
        },
    };
    let framing = Framing {
        fit: match flags.fit {
            Some(FitArg::ThisView) => Fit::ThisView,
            Some(FitArg::EveryView) => Fit::EveryView,
            None => framing.fit,
        },
        ..framing
    };
    let light = match flags.light {
        None => Light::default(),
        Some(LightArg::View(v)) => Light::View(v),
        Some(LightArg::Patient(ras)) => Light::Volume(input.frame.direction_in_volume(ras)),
    };
    let settings = RenderSettings {
        estimator: flags.estimator,
        shading,
        threshold,
        rotation_degrees: flags.view.unwrap_or(flags.rotate),
        orientation: input.orientation,
        zoom: flags.zoom,
        framing,
        pan: flags.pan,
        image_size: flags.size,
        light,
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
            InterpolateArg::Cubic => Interpolation::Cubic,
        },
        blend,
        depth_cue: flags.blend.depth_cue,
        surface: flags.surface.into(),
    };
    Ok(settings)
}

/// The reading flags with the window `--preset` assumes (a CT preset's
/// Hounsfield window, used for a CT file read with `--window auto`): what
/// every front end passes to [`crate::input::load`] for a rendering.
pub fn file_args_for(blend: &BlendFlags, file: &crate::flags::FileArgs) -> crate::flags::FileArgs {
    crate::flags::FileArgs {
        preset_window: blend
            .preset
            .as_deref()
            .and_then(volshade_core::transfer_function::preset_window),
        ..file.clone()
    }
}

/// One line when the plan inserted fewer planes per slice than the spacing
/// asks (the grid would have passed `MAX_GRID_VOXELS`), for the front end
/// to print.
pub fn interpolation_note(
    plan: &volshade_core::render::FramePlan,
    volume: &volshade_core::Volume,
) -> Option<String> {
    use volshade_core::plane_interpolator::{Resample, MAX_GRID_VOXELS};
    let inserted = plan.resample?;
    let asked = Resample::asked(volume.dims(), volume.spacing())?;
    (asked > inserted.factor).then(|| {
        format!(
            "note: the slices ask for {asked} planes per slice; {} are inserted, keeping the grid ({}) and its buffers within budget ({MAX_GRID_VOXELS} voxels; a composite's runs 2 GiB) (--interpolate none draws the stored slices)",
            inserted.factor,
            volshade_formats::error::dims_text(&plan.dims)
        )
    })
}
