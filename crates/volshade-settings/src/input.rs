//! Turning the INPUT argument into a volume.

use crate::flags::{Endian, FileArgs, Orient, RawType};
use anyhow::{bail, Context, Result};
use std::path::Path;
use volshade_core::axonometric_projection::{Rotation, IDENTITY};
use volshade_core::voxeliser::SHAPE_NAMES;
use volshade_core::{GeneratedVolume, Volume};
use volshade_formats::patient_frame::PatientFrame;
use volshade_formats::raw::RawLayout;
use volshade_formats::{ReadOptions, ScalarVolume, VoxelType};

/// The volume an INPUT names, ready for the pipeline.
pub struct Input {
    pub volume: Volume,
    /// The generated solid, if INPUT named one.
    pub generated: Option<GeneratedVolume>,
    /// The renderer's orientation: the patient frame's upright frontal
    /// view, or identity (generated volumes, `--orient none`).
    pub orientation: Rotation,
    /// Where the voxels lie in the patient's RAS frame: lights, axis lights
    /// and cuts in mm are given there.
    pub frame: PatientFrame,
    /// The window applied to a file's values.
    pub window: Option<[f64; 2]>,
    /// The files read (header, data file, DICOM slices): no output may
    /// replace them. Empty for a generated volume.
    pub sources: Vec<std::path::PathBuf>,
}

/// How to read a file, from the flags.
pub fn read_options(file: &FileArgs) -> ReadOptions {
    let raw = file.raw_dims.map(|dims| RawLayout {
        dims,
        voxel_type: match file.raw_type {
            RawType::U8 => VoxelType::U8,
            RawType::I16 => VoxelType::I16,
            RawType::U16 => VoxelType::U16,
            RawType::F32 => VoxelType::F32,
        },
        big_endian: file.raw_endian == Endian::Big,
        skip: file.raw_skip,
        spacing: file.raw_spacing,
    });
    let defaults = volshade_formats::Limits::default();
    ReadOptions {
        slab: None,
        level: file.level.map(|l| l as usize),
        raw,
        series: file.series.clone(),
        limits: volshade_formats::Limits {
            max_bytes: file.max_input_bytes,
            max_voxels: defaults.max_voxels.min(file.max_input_bytes),
        },
    }
}

pub(crate) fn not_found(spec: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "INPUT {spec}: no such file or directory, and not a generated volume (one of {}, phantom, vessels, e.g. sphere:size=64,radius=24)",
        SHAPE_NAMES.join(", ")
    )
}

/// A volume INPUT generates instead of reading: a solid, the noisy head
/// phantom or the vessel phantom. Every plane is a function of its
/// position alone, so a slab of planes can be made on its own.
#[derive(Clone, Copy, Debug)]
pub enum Generator {
    Solid(GeneratedVolume),
    /// `voxeliser::noisy_phantom`.
    Phantom {
        dims: [usize; 3],
        seed: u64,
    },
    /// `voxeliser::vessel_phantom`.
    Vessels {
        dims: [usize; 3],
        seed: u64,
    },
}

impl Generator {
    /// The generator INPUT names, if it names one and no such file exists.
    pub fn of(spec: &str) -> Result<Option<Generator>> {
        if let Some(g) = phantom(spec) {
            return g.map(Some);
        }
        if !GeneratedVolume::is_spec(spec) || Path::new(spec).exists() {
            return Ok(None);
        }
        Ok(Some(Generator::Solid(
            GeneratedVolume::parse(spec).context("INPUT")?,
        )))
    }

    /// Voxels along x, y, z.
    pub fn dims(&self) -> [usize; 3] {
        match self {
            Generator::Solid(g) => g.dims,
            Generator::Phantom { dims, .. } | Generator::Vessels { dims, .. } => *dims,
        }
    }

    /// The solid, for exact normals.
    pub fn solid(&self) -> Option<GeneratedVolume> {
        match self {
            Generator::Solid(g) => Some(*g),
            _ => None,
        }
    }

    /// Planes `planes` of the volume (all of them: the whole volume), on
    /// up to `threads` threads.
    pub fn planes(&self, planes: std::ops::Range<usize>, threads: usize) -> Result<Volume> {
        use volshade_core::voxeliser::{noisy_phantom_planes, vessel_phantom_planes};
        match *self {
            Generator::Solid(g) => g.voxelise_planes(planes, threads),
            Generator::Phantom { dims, seed } => noisy_phantom_planes(dims, seed, planes, threads),
            Generator::Vessels { dims, seed } => vessel_phantom_planes(dims, seed, planes, threads),
        }
        .context("INPUT")
    }

    /// The whole volume.
    pub fn volume(&self, threads: usize) -> Result<Volume> {
        self.planes(0..self.dims()[2], threads)
    }
}

/// `phantom[:size=N|X,Y,Z][,seed=S]`, the noisy head phantom
/// (`voxeliser::noisy_phantom`; default 256³, seed 1), or `vessels[:…]`, the
/// CT-angiogram-like vessel phantom (`voxeliser::vessel_phantom`), if INPUT
/// names it and no such file exists.
fn phantom(spec: &str) -> Option<Result<Generator>> {
    let (kind, rest) = match spec.split_once(':') {
        Some((kind @ ("phantom" | "vessels"), rest)) => (kind, rest),
        None if spec == "phantom" || spec == "vessels" => (spec, ""),
        _ => return None,
    };
    if Path::new(spec).exists() {
        return None;
    }
    let parse = || -> Result<Generator> {
        let (mut dims, mut seed) = ([256usize; 3], 1u64);
        let mut key = "";
        let mut sizes = Vec::new();
        for token in rest.split(',').filter(|t| !t.is_empty()) {
            let value = match token.split_once('=') {
                Some((k, v)) => {
                    key = k.trim();
                    v
                }
                None => token,
            };
            let bad = || {
                anyhow::anyhow!(
                    "INPUT {spec}: '{token}' is not size=N (1..=1024, one or three) or seed=N"
                )
            };
            match key {
                "size" => sizes.push(value.trim().parse::<usize>().map_err(|_| bad())?),
                "seed" => seed = value.trim().parse().map_err(|_| bad())?,
                _ => return Err(bad()),
            }
        }
        match sizes.as_slice() {
            [] => {}
            [n] => dims = [*n; 3],
            [x, y, z] => dims = [*x, *y, *z],
            _ => bail!("INPUT {spec}: size takes one or three numbers"),
        }
        let max = volshade_core::voxeliser::MAX_GENERATED_DIMENSION;
        if dims.iter().any(|&n| !(1..=max).contains(&n)) {
            bail!("INPUT {spec}: size must be 1..={max} voxels on each axis");
        }
        Ok(match kind {
            "vessels" => Generator::Vessels { dims, seed },
            _ => Generator::Phantom { dims, seed },
        })
    };
    Some(parse())
}

/// A generated volume INPUT names (a solid, with the solid, or the
/// phantom), if it names one and no such file exists.
fn generated(spec: &str, threads: usize) -> Result<Option<(Volume, Option<GeneratedVolume>)>> {
    match Generator::of(spec)? {
        Some(g) => Ok(Some((g.volume(threads)?, g.solid()))),
        None => Ok(None),
    }
}

/// Read a file as stored (no windowing); generated volumes come back as u8.
pub fn load_scalar(spec: &str, file: &FileArgs, threads: usize) -> Result<ScalarVolume> {
    let generated = generated(spec, threads)?.map(|(volume, _)| volume);
    if let Some(v) = generated {
        if file.assume_orientation.is_some() {
            bail!("--assume-orientation: INPUT {spec} is a generated volume, in its stored axes");
        }
        return Ok(ScalarVolume {
            notes: Vec::new(),
            dims: v.dims(),
            time_points: 1,
            spacing: v.spacing(),
            voxel_type: VoxelType::U8,
            data: v.voxels().to_vec(),
            rescale: volshade_formats::Rescale::IDENTITY,
            direction: volshade_formats::scalar_volume::IDENTITY_DIRECTION,
            origin: [0.0; 3],
            oriented: false,
            format: volshade_formats::Format::Generated,
            sources: Vec::new(),
            nifti: None,
            colour: None,
            part: None,
        });
    }
    let path = Path::new(spec);
    if !path.exists() {
        return Err(not_found(spec));
    }
    let scalar = volshade_formats::open(path, &read_options(file))?;
    check_assumption(path, &scalar, file)?;
    print_notes(path, &scalar);
    Ok(scalar)
}

/// What the reader assumed where the file is silent, a line each on
/// standard error.
fn print_notes(path: &Path, scalar: &ScalarVolume) {
    for note in &scalar.notes {
        eprintln!("note: {}: {note}", path.display());
    }
}

/// The window a file is read with: `--window`, else for a file in
/// Hounsfield units the window its CT preset assumes
/// (`window::preset_or_auto`), else `auto`.
fn window_for(file: &FileArgs, scalar: &ScalarVolume) -> volshade_formats::Window {
    use volshade_formats::window::{auto_window, preset_or_auto};
    use volshade_formats::Window;
    match (file.window, file.preset_window) {
        (Window::Auto, Some(preset)) => {
            let [low, high] = preset_or_auto(auto_window(scalar, file.time), Some(preset));
            Window::Range { low, high }
        }
        (window, _) => window,
    }
}

/// One line on standard error when the window leaves every voxel black:
/// the window and the data's range, so the fix is in sight.
fn warn_if_black(path: &Path, volume: &Volume, window: [f64; 2], scalar: &ScalarVolume) {
    if volume.histogram()[0] != volume.voxel_count() as u64 {
        return;
    }
    let range = scalar
        .value_range()
        .map_or("no finite values".to_string(), |[lo, hi]| {
            format!("values {lo}..{hi}")
        });
    eprintln!(
        "warning: {}: the window {}:{} leaves every voxel at grey 0 (the file's {range}); nothing is opaque",
        path.display(),
        window[0],
        window[1]
    );
}

/// `--assume-orientation` states what a file does not: one that states its
/// own is refused rather than silently overridden.
pub fn check_assumption(path: &Path, scalar: &ScalarVolume, file: &FileArgs) -> Result<()> {
    if scalar.oriented && file.assume_orientation.is_some() {
        bail!(
            "--assume-orientation: {} states its orientation ({}); --orient none reads its stored axes instead",
            path.display(),
            scalar.orientation_code()
        );
    }
    Ok(())
}

/// Resolve INPUT: nothing is the paper's sphere; a solid's name (with
/// parameters) is voxelised; anything else is read as a file and windowed.
pub fn load(input: Option<&str>, file: &FileArgs, threads: usize) -> Result<Input> {
    Ok(Series::load(input, file, threads)?.first)
}

/// An INPUT with all of its time points: the first is loaded as [`Input`],
/// the others are windowed on demand with the first one's window, so that
/// grey values (and the automatic threshold) do not flicker over time.
pub struct Series {
    /// Time point 0 (or `--time`), as `load` gives it.
    pub first: Input,
    /// The stored samples of a 4-D file; `None` for a generated volume.
    scalar: Option<(std::path::PathBuf, ScalarVolume)>,
}

impl Series {
    /// Load INPUT, keeping every time point of a file.
    pub fn load(input: Option<&str>, file: &FileArgs, threads: usize) -> Result<Series> {
        let spec = input.unwrap_or("sphere");
        if let Some((volume, generated)) = generated(spec, threads)? {
            check_generated(spec, file)?;
            let first = Input {
                frame: PatientFrame::stored(volume.dims(), volume.spacing()),
                volume,
                generated,
                orientation: IDENTITY,
                window: None,
                sources: Vec::new(),
            };
            return Ok(Series {
                first,
                scalar: None,
            });
        }
        let path = Path::new(spec);
        if !path.exists() {
            return Err(not_found(spec));
        }
        let scalar = volshade_formats::open(path, &read_options(file))?;
        print_notes(path, &scalar);
        let chosen = window_for(file, &scalar);
        let (volume, window) = volshade_formats::window::to_grey(path, &scalar, file.time, chosen)?;
        warn_if_black(path, &volume, window, &scalar);
        check_placement(path, &scalar, file)?;
        let (frame, orientation) = placed(&scalar, file);
        Ok(Series {
            first: Input {
                volume,
                generated: None,
                orientation,
                frame,
                window: Some(window),
                sources: scalar.sources.clone(),
            },
            scalar: Some((path.to_path_buf(), scalar)),
        })
    }

    /// Number of time points (1 for a 3-D volume).
    pub fn time_points(&self) -> usize {
        self.scalar.as_ref().map_or(1, |(_, s)| s.time_points)
    }

    /// The file's stated orientation (LPS direction columns, origin, and
    /// the NIfTI sform_code that says what they mean), if any.
    pub fn geometry(&self) -> Option<([[f64; 3]; 3], [f64; 3], i16)> {
        let (_, s) = self.scalar.as_ref()?;
        s.oriented.then(|| {
            (
                s.direction,
                s.origin,
                volshade_formats::nifti::sform_code_of(s),
            )
        })
    }

    /// Time point `t` (0..time_points) windowed like the first.
    pub fn volume_at(&self, t: usize) -> Result<Volume> {
        self.volume_at_window(t, self.first.window)
    }

    /// Time point `t` windowed with `window` (LO:HI in the file's units;
    /// a generated volume has none and comes back as it is).
    pub fn volume_at_window(&self, t: usize, window: Option<[f64; 2]>) -> Result<Volume> {
        match (&self.scalar, window) {
            (Some((path, scalar)), Some([low, high])) => {
                let window = volshade_formats::Window::Range { low, high };
                Ok(volshade_formats::window::to_grey(path, scalar, t, window)?.0)
            }
            _ => Ok(self.first.volume.clone()),
        }
    }
}

/// An OME-Zarr pyramid's level for a frame of `flags`: `--level`, or the
/// coarsest whose voxels are no larger than an output pixel (of `--zoom`,
/// or of the whole volume fitted into 90 % of the image). `--zoom` is in
/// pixels per voxel of the finest spacing of the level read, so it is
/// rescaled to keep the picture's size. Sets `file.level`; returns (the
/// level, the levels) for `--json`, `None` for any other INPUT.
pub fn choose_level(
    spec: Option<&str>,
    file: &mut FileArgs,
    flags: &mut crate::flags::RenderFlags,
) -> Result<Option<(usize, usize)>> {
    let Some(path) = spec
        .map(Path::new)
        .filter(|p| volshade_formats::zarr::is_zarr(p))
    else {
        return Ok(None);
    };
    let pyramid = volshade_formats::zarr::pyramid(path)?;
    let finest = |k: usize| {
        pyramid.levels[k]
            .spacing
            .iter()
            .cloned()
            .fold(f64::INFINITY, f64::min)
    };
    let level = match file.level {
        Some(k) if k as usize >= pyramid.levels.len() => bail!(
            "--level {k}: {} has levels 0..={}",
            path.display(),
            pyramid.levels.len() - 1
        ),
        Some(k) => k as usize,
        None => {
            let pixel_mm = match flags.zoom {
                Some(zoom) => finest(0) / zoom,
                None => {
                    let l = &pyramid.levels[0];
                    let extent = (0..3)
                        .map(|a| (l.dims[a] as f64 * l.spacing[a]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    extent / (0.9 * flags.size[0].min(flags.size[1]) as f64)
                }
            };
            volshade_formats::zarr::level_for(&pyramid, pixel_mm)
        }
    };
    if let Some(zoom) = flags.zoom {
        flags.zoom = Some(zoom * finest(level) / finest(0));
    }
    file.level = Some(level as u32);
    Ok(Some((level, pyramid.levels.len())))
}

/// The flags a generated volume refuses: it is 8-bit grey values, of one
/// time point, in its stored axes.
pub fn check_generated(spec: &str, file: &FileArgs) -> Result<()> {
    if file.time != 0 {
        bail!("--time: INPUT {spec} is a generated volume, of one time point");
    }
    if !matches!(file.window, volshade_formats::Window::Auto) {
        bail!("--window: INPUT {spec} is a generated volume, already 8-bit grey values");
    }
    if file.series.is_some() {
        bail!("--series: INPUT {spec} is a generated volume, not a DICOM folder");
    }
    if file.raw_dims.is_some() {
        bail!("--raw-dims: INPUT {spec} is a generated volume, not a raw file");
    }
    if file.assume_orientation.is_some() {
        bail!("--assume-orientation: INPUT {spec} is a generated volume, in its stored axes");
    }
    if file.orient != crate::flags::Orient::Auto {
        bail!("--orient: INPUT {spec} is a generated volume, in its stored axes");
    }
    Ok(())
}

/// What the flags ask of a file's placement, checked: `--assume-orientation`
/// only for a file that states none, and a placed file's axes orthogonal.
pub fn check_placement(path: &Path, scalar: &ScalarVolume, file: &FileArgs) -> Result<()> {
    check_assumption(path, scalar, file)?;
    if file.orient == Orient::Auto {
        volshade_formats::patient_frame::check_orthogonal(scalar)?;
    }
    Ok(())
}

/// Where a file's voxels lie in the patient's frame, and the renderer's
/// orientation: its upright frontal view, or stored axes (`--orient none`).
/// A slab's placement is its whole volume's.
pub fn placed(scalar: &ScalarVolume, file: &FileArgs) -> (PatientFrame, Rotation) {
    match file.orient {
        Orient::Auto => {
            let frame = PatientFrame::of_assuming(scalar, file.assume_orientation);
            (frame, frame.display())
        }
        Orient::None => {
            let dims = scalar.part.as_ref().map_or(scalar.dims, |p| p.dims);
            (PatientFrame::stored(dims, scalar.spacing), IDENTITY)
        }
    }
}

/// Samples held in memory (the Python binding's arrays), x fastest.
pub enum Samples {
    /// 8-bit grey values with the automatic window: rendered as they are
    /// (a u8 file's automatic window maps each value to itself), with no copy.
    Grey(Volume),
    /// Typed samples, little-endian, windowed as a file's would be.
    Typed {
        voxel_type: VoxelType,
        data: Vec<u8>,
    },
}

/// An in-memory volume as `load` would give it had it been read from an
/// unoriented file named `name`: the same window (`window`, for typed
/// samples), the same patient frame (taken as RAS, shown from the front,
/// or stored axes with `Orient::None`).
pub fn from_memory(
    name: &str,
    dims: [usize; 3],
    spacing: [f64; 3],
    samples: Samples,
    window: volshade_formats::Window,
    orient: Orient,
) -> Result<Input> {
    volshade_core::volume::check_dimensions(dims)?;
    volshade_core::volume::check_spacing(spacing)?;
    let frame = PatientFrame::stored(dims, spacing);
    let orientation = match orient {
        Orient::Auto => frame.display(),
        Orient::None => IDENTITY,
    };
    let (volume, window) = match samples {
        Samples::Grey(volume) => (volume, [0.0, 255.0]),
        Samples::Typed { voxel_type, data } => {
            let scalar = ScalarVolume {
                notes: Vec::new(),
                dims,
                time_points: 1,
                spacing,
                voxel_type,
                data,
                rescale: volshade_formats::Rescale::IDENTITY,
                direction: volshade_formats::scalar_volume::IDENTITY_DIRECTION,
                origin: [0.0; 3],
                oriented: false,
                format: volshade_formats::Format::Raw,
                sources: Vec::new(),
                nifti: None,
                colour: None,
                part: None,
            };
            volshade_formats::window::to_grey(Path::new(name), &scalar, 0, window)?
        }
    };
    Ok(Input {
        volume,
        generated: None,
        orientation,
        frame,
        window: Some(window),
        sources: Vec::new(),
    })
}
